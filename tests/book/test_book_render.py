"""The built book typesets its equations in a browser, without a network.

These tests read the HTML produced by ``jupyter-book build -W -n --keep-going .``
(``_build/html``, or the folder named by the environment variable
``ASAP_BOOK_HTML``). The static checks make sure that MathJax is loaded from the
copy inside the book and never from a CDN; the browser checks open pages in
headless Chromium (Debian package ``chromium``), with every host name made
unresolvable, and check in the resulting DOM that MathJax typeset every
equation: ``<mjx-container>`` elements are present, MathJax reported no TeX
error, and no raw TeX (``$$``, ``\\begin{``, ...) is left in the text.

A second browser check lays out every built page in a window of 1280 x 1000
pixels (all pages in one browser run, served on ``localhost``, see
``built_book.measure_pages``) and measures in its DOM what a reader would see
wrong: a paragraph that starts with a table pipe (a Markdown table that was
not rendered), a MathJax error, a traceback or stderr output, and a code
line, output line or equation wider than its box (a horizontal scrollbar). It
also checks that the content column is as wide as the figures of
``asap.plots`` assume and that a code line of 88 characters fits it. A static
check makes sure that the API reference documents every public name.

Without a build the tests are skipped, except when the environment variable
``CI`` is ``true``: there a missing build is a failure. Without Chromium the
browser tests are skipped.
"""

from __future__ import annotations

import importlib
import re
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import urlsplit

import pytest

from asapbook.figures import BOOK_WIDTH_IN
from tests.book.built_book import HTML, WINDOW, dump_dom, measure_pages
from tests.book.built_book import require_build as _require_build

#: pages that must exist and contain display math: a prose chapter and a notebook
REQUIRED_PAGES = ("book/problem.html", "notebooks/02_asap_energy.html")

#: where the book serves MathJax from (see book/_ext/mathjax_offline.py)
MATHJAX_DIR = "_mathjax"


#: TeX that must not survive typesetting in the visible text
RAW_TEX = ("$$", "\\begin{", "\\end{", "\\[", "\\]", "\\(", "\\)")

#: the elements MathJax is asked to typeset (myst-parser marks them so)
MATH_CLASSES = {"math", "notranslate"}


def _pages_with_math() -> list[str]:
    """Built pages that contain math, plus the required ones (known at collection)."""
    found = set(REQUIRED_PAGES)
    if HTML.is_dir():
        for page in HTML.rglob("*.html"):
            rel = page.relative_to(HTML).as_posix()
            if rel.startswith(("_", ".")):
                continue
            if 'class="math notranslate' in page.read_text(encoding="utf-8", errors="replace"):
                found.add(rel)
    return sorted(found)


def _all_pages() -> list[Path]:
    return sorted(
        p for p in HTML.rglob("*.html") if not p.relative_to(HTML).as_posix().startswith("_")
    )


class _Page(HTMLParser):
    """Collects script sources, math elements and visible text of an HTML page."""

    SKIP_TEXT = {"script", "style", "pre", "code", "textarea", "mjx-assistive-mml"}
    VOID = {
        "area",
        "base",
        "br",
        "col",
        "embed",
        "hr",
        "img",
        "input",
        "link",
        "meta",
        "source",
        "track",
        "wbr",
    }

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.scripts: list[str] = []
        self.styles: list[str] = []
        self.math_elements = 0
        self.containers = 0
        self.display_containers = 0
        self.errors = 0
        self.red = 0
        self.text: list[str] = []
        self._stack: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "script" and a.get("src"):
            self.scripts.append(a["src"])
        rel = set((a.get("rel") or "").lower().split())
        if tag == "link" and a.get("href") and rel & {"stylesheet", "preload", "modulepreload"}:
            self.styles.append(a["href"])
        if MATH_CLASSES <= set((a.get("class") or "").split()):
            self.math_elements += 1
        if tag == "mjx-container":
            self.containers += 1
            self.display_containers += a.get("display") == "true"
        if tag == "mjx-merror" or a.get("data-mjx-error") is not None:
            self.errors += 1
        if (a.get("mathcolor") or "").lower() == "red":  # \undefined macros (noundefined)
            self.red += 1
        if tag not in self.VOID:
            self._stack.append(tag)

    def handle_endtag(self, tag):
        if tag in self._stack:
            while self._stack and self._stack.pop() != tag:
                pass

    def handle_data(self, data):
        if not self.SKIP_TEXT.intersection(self._stack):
            self.text.append(data)


def _parse(html: str) -> _Page:
    page = _Page()
    page.feed(html)
    page.close()
    return page


def _dump_dom(page: Path) -> str:
    """The DOM of ``page`` after its scripts ran, from headless Chromium, offline."""
    return dump_dom(page.as_uri())


# ---------------------------------------------------------------- static checks


def test_required_pages_are_built_and_contain_math():
    _require_build(*REQUIRED_PAGES)
    for rel in REQUIRED_PAGES:
        page = _parse((HTML / rel).read_text(encoding="utf-8"))
        assert page.math_elements > 0, f"{rel} has no math for MathJax to typeset"


def test_mathjax_copy_is_in_the_book():
    _require_build(*REQUIRED_PAGES)
    copy = HTML / MATHJAX_DIR
    entry = copy / "tex-chtml.js"
    assert entry.is_file(), f"{entry} is missing: the mathjax_offline extension did not run"
    assert 'VERSION="3.2.2"' in entry.read_text(encoding="utf-8", errors="replace")
    # the pieces tex-chtml.js loads on demand
    assert (copy / "output/chtml/fonts/woff-v2").is_dir()
    assert (copy / "input/tex/extensions").is_dir()
    assert (copy / "ui/menu.js").is_file() and (copy / "a11y/assistive-mml.js").is_file()
    # nothing of it in _static/, where every .js would become a script tag
    assert not list((HTML / "_static").rglob("tex-chtml*.js"))


def test_no_page_loads_a_script_or_a_style_from_the_network():
    """Every script and style sheet of every page comes from the book (math and the rest)."""
    _require_build(*REQUIRED_PAGES)
    remote = {}
    for page in _all_pages():
        parsed = _parse(page.read_text(encoding="utf-8", errors="replace"))
        bad = [
            u for u in parsed.scripts + parsed.styles if urlsplit(u).scheme or u.startswith("//")
        ]
        if bad:
            remote[page.relative_to(HTML).as_posix()] = bad
    assert not remote, f"pages load files from the network: {remote}"


@pytest.mark.parametrize("rel", _pages_with_math())
def test_mathjax_script_resolves_to_the_local_copy(rel):
    """The relative mathjax_path works from the top level and from sub-folders alike."""
    _require_build(rel)
    page = HTML / rel
    scripts = _parse(page.read_text(encoding="utf-8")).scripts
    mathjax = [s for s in scripts if "mathjax" in s.lower()]
    assert len(mathjax) == 1, f"{rel}: expected one MathJax script tag, found {mathjax}"
    target = (page.parent / urlsplit(mathjax[0]).path).resolve()
    assert target == (HTML / MATHJAX_DIR / "tex-chtml.js").resolve(), (
        f"{rel}: MathJax script {mathjax[0]!r} resolves to {target}"
    )
    assert target.is_file()


# --------------------------------------------------------------- browser checks


@pytest.mark.parametrize("rel", _pages_with_math())
def test_mathjax_typesets_every_equation_offline(rel):
    _require_build(rel)
    source = _parse((HTML / rel).read_text(encoding="utf-8"))
    dom = _parse(_dump_dom(HTML / rel))

    assert dom.containers > 0, f"{rel}: MathJax produced no <mjx-container>; did it load?"
    assert dom.containers >= source.math_elements, (
        f"{rel}: {source.math_elements} math elements but only {dom.containers} typeset"
    )
    if re.search(r'<div class="[^"]*\bmath\b', (HTML / rel).read_text(encoding="utf-8")):
        assert dom.display_containers > 0, f"{rel}: display math was not typeset as display math"
    assert dom.errors == 0, f"{rel}: MathJax reported {dom.errors} TeX error(s)"
    assert dom.red == 0, f"{rel}: MathJax met {dom.red} undefined TeX macro(s)"

    text = "".join(dom.text)
    left = {tex: text.count(tex) for tex in RAW_TEX if tex in text}
    assert not left, f"{rel}: raw TeX left in the typeset page: {left}"


# ----------------------------------------------------- every page, laid out in a browser

#: a code line of this many characters must fit the column (ruff formats the notebooks at 88)
CODE_CHARS = 88


def _is_redirect(page: Path) -> bool:
    return 'http-equiv="Refresh"' in page.read_text(encoding="utf-8", errors="replace")[:2000]


def _content_pages() -> list[str]:
    """Every built page a reader opens (not the redirecting index), known at collection."""
    found = set(REQUIRED_PAGES)
    if HTML.is_dir():
        found |= {
            p.relative_to(HTML).as_posix()
            for p in HTML.rglob("*.html")
            if not p.relative_to(HTML).as_posix().startswith(("_", ".")) and not _is_redirect(p)
        }
    return sorted(found)


@pytest.fixture(scope="module")
def measured() -> dict[str, dict]:
    _require_build(*REQUIRED_PAGES)
    return measure_pages(_content_pages())


#: pages with lines too long that are edited elsewhere: expected to fail until they are fixed
#: (strict: the day they pass, the test says so and the entry must go)
KNOWN_WIDE: dict[str, str] = {}


def _measured(measured, rel) -> dict:
    m = measured.get(rel)
    assert m is not None and "error" not in m, f"{rel}: not measured: {m}"
    return m


@pytest.mark.parametrize("rel", _content_pages())
def test_page_reads_well_in_a_browser(rel, measured):
    m = _measured(measured, rel)
    assert not m["pipes"], f"{rel}: paragraphs start with a table pipe (a raw table): {m['pipes']}"
    assert m["math_errors"] == 0, f"{rel}: MathJax reported {m['math_errors']} error(s)"
    assert not m["tracebacks"], f"{rel}: a traceback is shown: {m['tracebacks']}"
    assert not m["stderr"], f"{rel}: stderr output is shown: {m['stderr']}"


@pytest.mark.parametrize(
    "rel",
    [
        pytest.param(rel, marks=pytest.mark.xfail(strict=True, reason=KNOWN_WIDE[rel]))
        if rel in KNOWN_WIDE
        else rel
        for rel in _content_pages()
    ],
)
def test_no_line_is_wider_than_the_column(rel, measured):
    m = _measured(measured, rel)
    wide = [
        f"{w['kind']} {w['scroll']} px in {w['client']} px ({w['chars']} characters): {w['line']!r}"
        for w in m["wide"]
    ]
    assert not wide, f"{rel}: wider than the column at {WINDOW[0]} px:\n  " + "\n  ".join(wide)


def test_the_column_is_as_wide_as_the_figures_and_the_code_assume(measured):
    columns = {rel: m["column"] for rel, m in measured.items() if "column" in m}
    assert len(columns) == len(measured), "some pages were not measured"
    narrow = {rel: c for rel, c in columns.items() if c < 96 * BOOK_WIDTH_IN}
    assert not narrow, (
        f"at {WINDOW[0]} px the content column is narrower than the {BOOK_WIDTH_IN} in "
        f"(= {96 * BOOK_WIDTH_IN:.0f} px) asap.plots draws for: {narrow}"
    )
    code = [m for m in measured.values() if m.get("code_px")]
    assert code, "no page with a code cell was measured"
    for m in code:
        assert CODE_CHARS * m["char_px"] <= m["code_px"], (
            f"a code line of {CODE_CHARS} characters needs {CODE_CHARS * m['char_px']:.0f} px; "
            f"the code box is {m['code_px']:.0f} px wide ({m['code_font_px']} px type)"
        )


# --------------------------------------------------------------- the API reference


#: the modules the API chapter covers; a name may be documented at the top level instead
API_MODULES = (
    "asap",
    "asap.control",
    "asap.plants",
    "asap.loop",
    "asapbook.benchmark",
    "asapbook.benchmark.yu_tasks",
    "asapbook.benchmark.declared",
    "asapbook.report",
    "asap.plots",
    "asapbook.experiments.fig3",
    "asapbook.experiments.table1",
    "asapbook.experiments.claims",
    "asapbook.experiments.validity_map",
    "asapbook.experiments.grasp_selection",
    "asapbook.experiments.mujoco_validation",
    "asap.validity",
    "asap.grasp",
    "asap.space",
    "asapbook.stats",
)


def _documented() -> set[str]:
    ids: set[str] = set()
    for page in (HTML / "book" / "api").glob("*.html"):
        ids |= set(re.findall(r'<dt class="sig sig-object py" id="([^"]+)"', page.read_text()))
    return ids


def test_the_api_reference_documents_every_public_name():
    _require_build("book/api.html", "book/api/top.html")
    ids = _documented()
    missing = []
    for name in API_MODULES:
        module = importlib.import_module(name)
        public = getattr(module, "__all__", None) or [
            k for k, v in vars(module).items() if not k.startswith("_") and not _is_module(v)
        ]
        for attr in public:
            obj = getattr(module, attr)
            if _is_module(obj) or getattr(obj, "__module__", "").startswith("typing"):
                continue
            if f"{name}.{attr}" not in ids and f"asap.{attr}" not in ids:
                missing.append(f"{name}.{attr}")
    assert not missing, f"the API reference does not document: {missing}"


def _is_module(obj) -> bool:
    return type(obj).__name__ == "module"


# --------------------------------------------------------------- the bibliography


def test_bibliography_labels_are_the_citations_of_the_text():
    """Each citation in the text reads like the label of the entry it links to."""
    _require_build("book/bibliography.html")
    bib = (HTML / "book" / "bibliography.html").read_text(encoding="utf-8")
    labels = {
        ident: re.sub(r"<[^>]+>", "", label)
        for ident, label in re.findall(
            r'<div class="citation" id="([^"]+)"[^>]*>\s*<span class="label">'
            r'<span class="fn-bracket">\[</span>(.*?)<span class="fn-bracket">\]</span>',
            bib,
        )
    }
    assert labels, "no labelled entries in the bibliography"
    assert set(labels.values()) >= {"Aghajanzadeh et al., 2022", "Sorkine and Alexa, 2007"}
    cited = 0
    for page in _all_pages():
        text = page.read_text(encoding="utf-8", errors="replace")
        for ident, link in re.findall(
            r'<a class="reference internal" href="[^"]*bibliography\.html#([^"]+)"[^>]*>(.*?)</a>',
            text,
        ):
            words = re.findall(r"[\w-]+", re.sub(r"<[^>]+>", "", link))
            label = labels.get(ident, "")
            assert words and all(w in label for w in words), (
                f"{page.name}: the citation {' '.join(words)!r} links to the label {label!r}"
            )
            cited += 1
    assert cited > 10
