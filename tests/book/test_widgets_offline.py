"""The widgets of the built book render in a browser without a network.

A notebook page with ipywidgets output carries the widgets' state as JSON and
loads RequireJS and the ``@jupyter-widgets/html-manager`` bundle, which turn
the state into controls. ``book/_ext/widgets_offline.py`` copies pinned copies
of both (``book/_vendor/``) into ``_build/html/_widgets/``. These tests read
the HTML produced by ``jupyter-book build -W -n --keep-going .``
(``_build/html``, or the folder named by the environment variable
``ASAP_BOOK_HTML``).

The static checks: the vendored files match their checksums, the build holds
byte-identical copies, and every page with widgets loads exactly those copies
through relative URLs, never a CDN. The browser checks open the widget pages
in headless Chromium (Debian package ``chromium``) with every host name but
``localhost`` unresolvable, and check in the DOM after the scripts ran that
real widgets were drawn: one slider with its handle per slider of the saved
state, showing the saved value, and no error widget. One check serves the
book on ``localhost`` and lists the files the browser requested: every file
of ``_widgets/`` it asked for exists.

Without a build the tests are skipped, except when the environment variable
``CI`` is ``true``: there a missing build is a failure. Without Chromium the
browser tests are skipped.
"""

from __future__ import annotations

import hashlib
import json
import re
import threading
from functools import partial
from html.parser import HTMLParser
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

from tests.book.built_book import HTML, ROOT, dump_dom
from tests.book.built_book import chromium as _chromium
from tests.book.built_book import require_build as _require_build

VENDOR = ROOT / "book" / "_vendor"


#: a page that must exist and hold sliders (ipywidgets.interactive)
REQUIRED_PAGES = ("notebooks/08_explore_sliders.html",)
#: where the book serves the widget scripts from (see book/_ext/widgets_offline.py)
WIDGETS_DIR = "_widgets"
#: the scripts every widget page loads, in this order
SCRIPTS = ("require.js", "config.js", "embed-amd.js")
STATE_TYPE = "application/vnd.jupyter.widget-state+json"
SLIDER_MODELS = {"IntSliderModel", "FloatSliderModel"}
#: no host name resolves, except localhost (for the served check)
OFFLINE = "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE localhost"


def _widget_pages() -> list[str]:
    """Built pages that embed widget state, plus the required ones (known at collection)."""
    found = set(REQUIRED_PAGES)
    if HTML.is_dir():
        for page in HTML.rglob("*.html"):
            rel = page.relative_to(HTML).as_posix()
            if not rel.startswith(("_", ".")) and STATE_TYPE in page.read_text(
                encoding="utf-8", errors="replace"
            ):
                found.add(rel)
    return sorted(found)


class _Page(HTMLParser):
    """Script tags, the widget state, and the widget elements of an HTML page."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.scripts: list[dict] = []  # attributes of <script src=...>
        self.loads: list[str] = []  # every src/href that a browser fetches
        self.state_json: list[str] = []
        self.classes: list[set[str]] = []
        self.readouts: list[str] = []
        self._in_state = False
        self._in_readout = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "script" and a.get("src"):
            self.scripts.append(a)
        if tag == "script" and a.get("type") == STATE_TYPE:
            self._in_state = True
            self.state_json.append("")
        if tag in ("script", "img", "iframe", "source", "embed") and a.get("src"):
            self.loads.append(a["src"])
        rel = set((a.get("rel") or "").lower().split())
        if (
            tag == "link"
            and a.get("href")
            and rel & {"stylesheet", "preload", "modulepreload", "icon"}
        ):
            self.loads.append(a["href"])
        classes = set((a.get("class") or "").split())
        self.classes.append(classes)
        if "widget-readout" in classes:
            self._in_readout = True
            self.readouts.append(a.get("value", ""))

    def handle_endtag(self, tag):
        if tag == "script":
            self._in_state = False
        self._in_readout = False

    def handle_data(self, data):
        if self._in_state:
            self.state_json[-1] += data
        if self._in_readout:
            self.readouts[-1] += data.strip()

    def count(self, *classes: str) -> int:
        return sum(1 for c in self.classes if set(classes) <= c)


def _parse(html: str) -> _Page:
    page = _Page()
    page.feed(html)
    page.close()
    return page


def _state(rel: str) -> dict:
    """The widget models saved in a built page: model id -> {model_name, state}."""
    page = _parse((HTML / rel).read_text(encoding="utf-8"))
    assert len(page.state_json) == 1, (
        f"{rel}: expected one widget-state script, found {len(page.state_json)}"
    )
    return json.loads(page.state_json[0])["state"]


def _sums() -> dict[str, str]:
    out = {}
    for line in (VENDOR / "SHA256SUMS").read_text(encoding="utf-8").splitlines():
        if line.strip():
            digest, name = line.split(maxsplit=1)
            out[name.strip()] = digest
    return out


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _is_remote(url: str) -> bool:
    """A URL that a browser would fetch from another host (data:, blob:, file: and localhost are local)."""
    parts = urlsplit(url)
    if url.startswith("//"):
        return True
    if parts.scheme in ("", "data", "blob", "file", "about", "javascript"):
        return False
    return parts.hostname not in ("localhost", "127.0.0.1")


def _chromium_dom(url: str) -> str:
    """The DOM of ``url`` after its scripts ran, from headless Chromium, offline."""
    return dump_dom(url, OFFLINE.split("=", 1)[1])


def _check_widgets_drawn(rel: str, dom_html: str) -> None:
    """The DOM holds one drawn slider per saved slider, with its saved value, and no error."""
    state = _state(rel)
    sliders = [m["state"] for m in state.values() if m["model_name"] in SLIDER_MODELS]
    dom = _parse(dom_html)
    assert dom.count("jupyter-widgets") > 0, (
        f"{rel}: no widget was drawn (did the widget scripts load?)"
    )
    assert dom.count("jupyter-widgets-error-widget") == 0, f"{rel}: a widget failed to render"
    assert dom.count("widget-slider") >= len(sliders), (
        f"{rel}: {len(sliders)} sliders in the saved state, {dom.count('widget-slider')} drawn"
    )
    # each slider is a noUiSlider with a handle, and shows its value in a readout
    assert dom.count("noUi-handle") >= len(sliders)
    shown = []
    for r in dom.readouts:
        try:
            shown.append(float(r))
        except ValueError:
            pass
    for s in sliders:
        digits = re.search(r"\.(\d+)f", s.get("readout_format") or "")
        half = 0.5 * 10.0 ** -int(digits.group(1)) if digits else 0.0
        assert any(abs(v - s["value"]) <= half + 1e-9 for v in shown), (
            f"{rel}: no slider shows its saved value {s['value']} (readouts: {dom.readouts})"
        )
    remote = [u for u in dom.loads if _is_remote(u)]
    assert not remote, f"{rel}: after the scripts ran the page fetches {remote}"


# ---------------------------------------------------------------- static checks


def test_vendored_files_match_their_checksums():
    sums = _sums()
    assert {"requirejs-2.3.6/require.js", "jupyter-widgets-html-manager-1.0.6/embed-amd.js"} <= set(
        sums
    )
    for name, digest in sums.items():
        assert _sha256(VENDOR / name) == digest, f"book/_vendor/{name} differs from its pinned copy"
    files = [p for p in VENDOR.rglob("*") if p.is_file()]
    for p in files:
        rel = p.relative_to(VENDOR).as_posix()
        assert rel in sums or rel in {"SHA256SUMS", "README.md", ".gitattributes"}, (
            f"{rel} has no checksum"
        )
    # every vendored folder carries its licence
    for folder in {name.split("/")[0] for name in sums}:
        assert list((VENDOR / folder).glob("LICENSE*")), (
            f"book/_vendor/{folder} has no LICENSE file"
        )
    total = sum(p.stat().st_size for p in files)
    assert total < 5e6, f"the vendored files take {total / 1e6:.2f} MB"


def test_the_copies_in_the_build_are_the_vendored_files():
    _require_build(*REQUIRED_PAGES)
    target = HTML / WIDGETS_DIR
    for script in SCRIPTS:
        assert (target / script).is_file(), (
            f"{target / script} is missing: the widgets_offline extension did not run"
        )
    sums = _sums()
    for name in ("requirejs-2.3.6/require.js", "jupyter-widgets-html-manager-1.0.6/embed-amd.js"):
        copy = target / name.split("/")[-1]
        assert _sha256(copy) == sums[name]
    head = (target / "embed-amd.js").read_text(encoding="utf-8", errors="replace")[:200]
    assert 'define("@jupyter-widgets/base"' in head
    assert "version = '2.3.6'" in (target / "require.js").read_text(encoding="utf-8")
    # nothing of it in _static/, where every .js would become a script tag
    assert not list((HTML / "_static").rglob("embed-amd*.js"))
    assert not list((HTML / "_static").rglob("require*.js"))


@pytest.mark.parametrize("rel", _widget_pages())
def test_widget_pages_load_the_local_scripts(rel):
    """The three scripts resolve to the copies in _widgets/ from any folder; no CDN."""
    _require_build(rel)
    page = HTML / rel
    parsed = _parse(page.read_text(encoding="utf-8"))
    assert len(parsed.state_json) == 1, f"{rel} has no widget state"
    widget_scripts = [
        s
        for s in parsed.scripts
        if WIDGETS_DIR in s["src"]
        or "require" in s["src"]
        or "jupyter-widgets" in s["src"]
        or "embed" in s["src"]
    ]
    names = [urlsplit(s["src"]).path.rsplit("/", 1)[-1] for s in widget_scripts]
    assert names == list(SCRIPTS), f"{rel}: widget scripts {[s['src'] for s in widget_scripts]}"
    for s in widget_scripts:
        assert not _is_remote(s["src"]), f"{rel} loads {s['src']} from the network"
        target = (page.parent / unquote(urlsplit(s["src"]).path)).resolve()
        assert target.parent == (HTML / WIDGETS_DIR).resolve() and target.is_file(), (
            f"{rel}: {s['src']} -> {target}"
        )
    cdn = widget_scripts[-1].get("data-jupyter-widgets-cdn")
    assert cdn is not None and not _is_remote(cdn), f"{rel}: data-jupyter-widgets-cdn is {cdn!r}"
    assert (page.parent / cdn).resolve() == (HTML / WIDGETS_DIR).resolve(), (
        f"{rel}: CDN attribute {cdn!r}"
    )


def test_the_explore_page_saves_its_sliders():
    _require_build(*REQUIRED_PAGES)
    state = _state(REQUIRED_PAGES[0])
    names = [m["model_name"] for m in state.values()]
    # n, gain, two servoed nodes and four target coordinates; the gripper switch; the plot
    assert sum(n in SLIDER_MODELS for n in names) >= 8
    assert "ToggleButtonsModel" in names and "OutputModel" in names
    outputs = [
        m["state"].get("outputs", []) for m in state.values() if m["model_name"] == "OutputModel"
    ]
    assert any("image/png" in o.get("data", {}) for out in outputs for o in out), (
        "the plot of the default run is not saved"
    )


# --------------------------------------------------------------- browser checks


@pytest.mark.parametrize("rel", _widget_pages())
def test_widgets_render_offline_from_disk(rel):
    """Opened from disk (file://) with no network, the page draws its widgets."""
    _require_build(rel)
    _check_widgets_drawn(rel, _chromium_dom((HTML / rel).as_uri()))


class _Recorder(SimpleHTTPRequestHandler):
    """Serves the book and records (path, status) of every request."""

    requests: list[tuple[str, int]]

    def log_request(self, code="-", size="-"):
        self.requests.append((urlsplit(self.path).path, int(code) if str(code).isdigit() else 0))

    def log_message(self, format, *args):  # quiet
        pass


def test_every_widget_file_the_browser_asks_for_is_in_the_book():
    """Served on localhost (the only host that resolves), the page gets every file it asks for."""
    _require_build(*REQUIRED_PAGES)
    _chromium()
    requests: list[tuple[str, int]] = []
    handler = partial(type("Handler", (_Recorder,), {"requests": requests}), directory=str(HTML))
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        rel = REQUIRED_PAGES[0]
        dom = _chromium_dom(f"http://localhost:{server.server_address[1]}/{rel}")
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=10)
    _check_widgets_drawn(rel, dom)
    asked = {path: code for path, code in requests}
    for script in SCRIPTS:
        assert asked.get(f"/{WIDGETS_DIR}/{script}") == 200, (
            f"{script} was not loaded: {sorted(asked)}"
        )
    missing = {p: c for p, c in asked.items() if c != 200 and p != "/favicon.ico"}
    assert not missing, f"the page asked for files the book does not have: {missing}"
    # the icons of the gripper switch use the bundle's fonts, which must come from _widgets/
    fonts = [
        p
        for p in asked
        if p.endswith((".woff2", ".woff", ".ttf", ".eot", ".svg")) and "jupyter-widgets" in p
    ]
    assert not fonts, f"fonts requested outside {WIDGETS_DIR}/: {fonts}"
    assert any(p.startswith(f"/{WIDGETS_DIR}/") and p.endswith(".woff2") for p in asked), (
        "the widget icons' font was not loaded from _widgets/"
    )
