"""Serve the JavaScript of the interactive widgets from the built book, so that they render without a network.

A notebook page with ipywidgets output carries the widgets' state as JSON; two
scripts turn it into controls in the browser: RequireJS and the embedding
bundle of ``@jupyter-widgets/html-manager``. myst-nb loads both from CDNs by
default. This extension copies pinned copies of them, kept in the repository
under ``book/_vendor/`` with their licences (see ``book/_vendor/README.md``),
into ``<outdir>/_widgets/`` of every HTML build. ``nb_ipywidgets_js`` in
``_config.yml`` must load them from there with relative URLs; as for
``mathjax_path``, Sphinx prefixes a relative script path with ``_static/``, so
the values are ``../_widgets/require.js`` and ``../_widgets/embed-amd.js`` and
the HTML builder rewrites them relative to each page, which keeps pages in
sub-folders working, also when the book is opened straight from disk
(``file://``).

The bundle contains the core widgets (``@jupyter-widgets/base``,
``controls`` and the output widget). It would fetch any other widget library from the
URL in the script attribute ``data-jupyter-widgets-cdn`` (jsDelivr by
default); on every page this extension sets that attribute to the page's
relative URL of ``_widgets/``, so such a request stays inside the book and
fails there instead of reaching a network.

The bundle's style sheet declares the Font Awesome 5 fonts (for widget
icons, e.g. of ``Play`` or of buttons with ``icon=``); webpack inside the
bundle loads them from the folder of the URL that RequireJS gives the module
(``<page folder>/@jupyter-widgets/...`` by default, which does not exist).
The small script ``_widgets/config.js``, written by this extension and loaded
between the two, maps the bundle's modules to ``_widgets/``, where the WOFF2
fonts are copied (browsers skip the EOT entry of the font list and take WOFF2).

The copy is not placed in ``_static/``: Jupyter Book adds every ``_static/*.js``
file to every page as a script tag.
"""

from __future__ import annotations

import hashlib
import json
import posixpath
import shutil
from pathlib import Path

from sphinx.application import Sphinx
from sphinx.errors import ExtensionError
from sphinx.util import logging

logger = logging.getLogger(__name__)

#: folder of the HTML output that receives the copy
TARGET = "_widgets"
#: the pinned copies in the repository
VENDOR = Path(__file__).resolve().parents[1] / "_vendor"
HTML_MANAGER = "jupyter-widgets-html-manager-1.0.6"
REQUIREJS = "requirejs-2.3.6"
#: Font Awesome 5.15.4 fonts of the bundle's style sheet (browsers take the WOFF2 ones)
FONTS = (
    "1551f4f60c37af51121f.woff2",  # fa-solid-900
    "7a3337626410ca2f4071.woff2",  # fa-regular-400
    "d878b0a6a1144760244f.woff2",  # fa-brands-400
)
#: name in ``_widgets/`` -> file in ``book/_vendor/``
FILES = {
    "require.js": f"{REQUIREJS}/require.js",
    "embed-amd.js": f"{HTML_MANAGER}/embed-amd.js",
    **{font: f"{HTML_MANAGER}/{font}" for font in FONTS},
    "LICENSE-requirejs": f"{REQUIREJS}/LICENSE",
    "LICENSE-html-manager": f"{HTML_MANAGER}/LICENSE",
    "embed.js.LICENSE.txt": f"{HTML_MANAGER}/embed.js.LICENSE.txt",
    "LICENSE-font-awesome.txt": f"{HTML_MANAGER}/LICENSE-font-awesome.txt",
}
#: checksums of the vendored files, one ``<sha256>  <path>`` a line
SUMS = VENDOR / "SHA256SUMS"

#: the AMD modules that ``embed-amd.js`` defines
MODULES = (
    "@jupyter-widgets/base",
    "@jupyter-widgets/controls",
    "@jupyter-widgets/html-manager",
    "@jupyter-widgets/html-manager/dist/libembed-amd",
)
#: the script that places those modules in ``_widgets/`` (see the module docstring)
CONFIG_JS = """\
// Written by book/_ext/widgets_offline.py. The widget modules are defined by
// embed-amd.js; webpack inside them loads the fonts of their style sheet from
// the folder RequireJS gives as the module's URL. Place them all in this
// folder, where the fonts are.
(function () {
  var script = document.currentScript;
  if (!script || !window.requirejs) {
    return;
  }
  var here = script.src.slice(0, script.src.lastIndexOf("/") + 1);
  var modules = %s;
  var paths = {};
  for (var i = 0; i < modules.length; i++) {
    paths[modules[i]] = here + modules[i].slice(modules[i].lastIndexOf("/") + 1);
  }
  window.requirejs.config({ paths: paths });
})();
""".replace("%s", json.dumps(list(MODULES)))


def _url(name: str) -> str:
    return posixpath.join("..", TARGET, name)


#: the value ``nb_ipywidgets_js`` must have (script path -> attributes)
IPYWIDGETS_JS = {
    _url("require.js"): {},
    _url("config.js"): {},
    # the value of the CDN attribute is replaced on every page, see _local_cdn
    _url("embed-amd.js"): {"data-jupyter-widgets-cdn": _url("")},
}
CDN_ATTRIBUTE = "data-jupyter-widgets-cdn"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def check_vendor(vendor: Path = VENDOR) -> None:
    """Raise unless every vendored file is present and matches ``SHA256SUMS``."""
    sums = vendor / "SHA256SUMS"
    if not sums.is_file():
        raise ExtensionError(f"{sums} is missing: the vendored widget scripts cannot be checked")
    expected = {}
    for line in sums.read_text(encoding="utf-8").splitlines():
        if line.strip():
            digest, name = line.split(maxsplit=1)
            expected[name.strip()] = digest
    for name in FILES.values():
        path = vendor / name
        if not path.is_file():
            raise ExtensionError(
                f"the vendored file {path} is missing (see book/_vendor/README.md)"
            )
        if name not in expected:
            raise ExtensionError(f"{name} has no checksum in {sums}")
        if _sha256(path) != expected[name]:
            raise ExtensionError(
                f"{path} does not match its checksum in {sums}: restore the pinned copy "
                "(see book/_vendor/README.md)"
            )


def copy_widgets(outdir: Path, vendor: Path = VENDOR) -> Path:
    """Copy the vendored files to ``outdir/_widgets`` and write ``config.js`` there."""
    check_vendor(vendor)
    target = outdir / TARGET
    target.mkdir(parents=True, exist_ok=True)
    for name, source in FILES.items():
        shutil.copy2(vendor / source, target / name)
    (target / "config.js").write_text(CONFIG_JS, encoding="utf-8")
    return target


def _is_remote(url: str) -> bool:
    return "://" in url or url.startswith("//")


def _check_config(app: Sphinx, config) -> None:
    value = getattr(config, "nb_ipywidgets_js", None)
    if value != IPYWIDGETS_JS:
        logger.warning(
            "nb_ipywidgets_js is %r; set it to %r so that pages load the widget scripts "
            "in the book instead of a CDN.",
            value,
            IPYWIDGETS_JS,
            type="widgets_offline",
        )


def _install(app: Sphinx) -> None:
    if app.builder.format != "html":
        return
    target = copy_widgets(Path(app.outdir))
    logger.info("widget scripts copied to %s", target)


def _local_cdn(app: Sphinx, pagename: str, templatename: str, context: dict, doctree) -> None:
    """Point the bundle's CDN attribute at this page's relative URL of ``_widgets/``."""
    pathto = context.get("pathto")
    if pathto is None:
        return
    here = pathto(TARGET + "/", 1)
    for script in context.get("script_files", ()):
        attributes = getattr(script, "attributes", None)
        if attributes and CDN_ATTRIBUTE in attributes:
            attributes[CDN_ATTRIBUTE] = here
        src = str(getattr(script, "filename", "") or "")
        if src and _is_remote(src) and ("require" in src or "jupyter-widgets" in src):
            logger.warning(
                "page %s loads the widget script %s from the network; set nb_ipywidgets_js "
                "as book/_ext/widgets_offline.py says",
                pagename,
                src,
                type="widgets_offline",
            )


def setup(app: Sphinx) -> dict:
    app.connect("config-inited", _check_config)
    # copy before pages are written, so the script tags carry a checksum
    app.connect("builder-inited", _install)
    # after myst-nb has added the widget scripts of the page (priority 500)
    app.connect("html-page-context", _local_cdn, priority=900)
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}
