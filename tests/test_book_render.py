"""The built book typesets its equations in a browser, without a network.

These tests read the HTML produced by ``jupyter-book build -W -n --keep-going .``
(``_build/html``, or the folder named by the environment variable
``ASAP_BOOK_HTML``). The static checks make sure that MathJax is loaded from the
copy inside the book and never from a CDN; the browser checks open pages in
headless Chromium (Debian package ``chromium``), with every host name made
unresolvable, and check in the resulting DOM that MathJax typeset every
equation: ``<mjx-container>`` elements are present, MathJax reported no TeX
error, and no raw TeX (``$$``, ``\\begin{``, ...) is left in the text.

Without a build the tests are skipped, except when the environment variable
``CI`` is ``true``: there a missing build is a failure. Without Chromium the
browser tests are skipped.
"""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import urlsplit

import pytest
from built_book import HTML, dump_dom
from built_book import require_build as _require_build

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
