"""Where the built book is, and the browser that the book tests open it in."""

from __future__ import annotations

import html
import json
import os
import shutil
import subprocess
import tempfile
import threading
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BUILD_COMMAND = "jupyter-book build -W -n --keep-going ."


def html_dir() -> Path:
    """The built HTML: ``$ASAP_BOOK_HTML`` (absolute, or relative to the repository) or ``_build/html``."""
    path = Path(os.environ.get("ASAP_BOOK_HTML", "_build/html"))
    return path if path.is_absolute() else ROOT / path


HTML = html_dir()


def require_build(*pages: str) -> None:
    """Skip (or, when ``CI=true``, fail) unless the book and ``pages`` are built."""
    missing = [p for p in pages if not (HTML / p).is_file()]
    if not HTML.is_dir() or missing:
        what = HTML if not HTML.is_dir() else ", ".join(str(HTML / p) for p in missing)
        message = f"the book is not built ({what} missing); build it first with `{BUILD_COMMAND}`"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)


def chromium() -> str:
    """Path of a Chromium browser, or skip the test."""
    for name in (os.environ.get("CHROMIUM"), "chromium", "chromium-browser"):
        if name and (path := shutil.which(name)):
            return path
    pytest.skip(
        "no Chromium browser found: install the Debian package `chromium` to run the browser tests"
    )


def dump_dom(
    url: str,
    resolver_rules: str = "MAP * ~NOTFOUND",
    window: tuple[int, int] | None = None,
    budget_ms: int = 15000,
) -> str:
    """The DOM of ``url`` after its scripts ran, from headless Chromium with no network.

    ``resolver_rules`` (Chromium's ``--host-resolver-rules``) make every host
    name fail to resolve, so anything fetched from the network fails.
    ``window`` is the window size in pixels, ``budget_ms`` the virtual time
    the page's scripts get.
    """
    browser = chromium()
    with tempfile.TemporaryDirectory(prefix="asap-chromium-") as profile:
        cmd = [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-dev-shm-usage",
            f"--host-resolver-rules={resolver_rules}",
            f"--user-data-dir={profile}",
            f"--virtual-time-budget={int(budget_ms)}",
            *([f"--window-size={window[0]},{window[1]}"] if window else []),
            "--dump-dom",
            url,
        ]
        try:
            run = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
        except subprocess.TimeoutExpired:
            pytest.fail(f"Chromium did not finish loading {url} within 240 s")
    assert run.returncode == 0 and "<html" in run.stdout, (
        f"Chromium failed on {url} (exit code {run.returncode}):\n{run.stderr[-2000:]}"
    )
    return run.stdout


# ---------------------------------------------------------------- every page, measured

#: width of the browser window the layout is measured in [px]: a common laptop screen, where
#: the book's content column is 676 px wide (asapbook.figures.BOOK_WIDTH_IN is derived from it)
WINDOW = (1280, 1000)

#: measures one page in an iframe (same origin: the book is served on localhost) and returns
#: what a reader would see wrong; numbers are CSS pixels
MEASURE_JS = r"""
function measurePage(doc) {
  var win = doc.defaultView;
  var art = doc.querySelector("article.bd-article") || doc.querySelector("main") || doc.body;
  var cs = win.getComputedStyle(art);
  var out = {
    column: art.clientWidth - parseFloat(cs.paddingLeft) - parseFloat(cs.paddingRight),
    pipes: [], math_errors: 0, tracebacks: [], stderr: [], wide: [], code_font_px: null,
    char_px: null
  };
  var short = function (t) { return (t || "").trim().split("\n")[0].slice(0, 100); };
  art.querySelectorAll("p").forEach(function (p) {
    // a Markdown table that was not rendered: "| a | b |" rows, "|---|---|" rules
    var t = (p.textContent || "").trim();
    if (/^\|[\s:\u2014-]/.test(t) && t.split("|").length > 3) out.pipes.push(t.slice(0, 100));
  });
  out.math_errors = art.querySelectorAll("mjx-merror, [data-mjx-error]").length;
  art.querySelectorAll("div.output.traceback, div.output.error, pre").forEach(function (el) {
    var t = el.textContent || "";
    if (/Traceback \(most recent call last\)|^\S*(Error|Exception): /m.test(t)
        && (el.closest("div.output") || el.matches("div.output"))) {
      out.tracebacks.push(short(t));
    }
  });
  art.querySelectorAll("div.output.stderr").forEach(function (el) {
    out.stderr.push(short(el.textContent));
  });
  var wide = function (el, kind) {
    if (el.scrollWidth > el.clientWidth + 1) {
      var lines = (el.textContent || "").split("\n");
      var longest = lines.reduce(function (a, b) { return b.length > a.length ? b : a; }, "");
      out.wide.push({kind: kind, scroll: el.scrollWidth, client: el.clientWidth,
                     line: longest.slice(0, 120), chars: longest.length});
    }
  };
  art.querySelectorAll("div.highlight pre").forEach(function (el) {
    var inOutput = !!el.closest("div.cell_output");
    wide(el, inOutput ? "output line" : "code line");
  });
  art.querySelectorAll('mjx-container[display="true"]').forEach(function (el) {
    wide(el, "equation");
  });
  art.querySelectorAll("div.cell_output div.output, div.cell_output table").forEach(function (el) {
    if (el.getBoundingClientRect().width > out.column + 1) {
      out.wide.push({kind: "output", scroll: Math.round(el.getBoundingClientRect().width),
                     client: out.column, line: short(el.textContent), chars: 0});
    }
  });
  var pre = art.querySelector("div.cell_input div.highlight pre");
  if (pre) {
    out.code_font_px = parseFloat(win.getComputedStyle(pre).fontSize);
    var span = doc.createElement("span");
    span.textContent = "x".repeat(100);
    pre.appendChild(span);
    out.char_px = span.getBoundingClientRect().width / 100;
    span.remove();
    var pcs = win.getComputedStyle(pre);
    out.code_px = pre.clientWidth - parseFloat(pcs.paddingLeft) - parseFloat(pcs.paddingRight);
  }
  return out;
}
"""

#: loads every page in turn into an iframe of the window's size and collects the measurements
HARNESS = """<!DOCTYPE html><html><head><meta charset="utf-8"><title>measure</title></head>
<body style="margin:0"><script>%(measure)s
var pages = %(pages)s, results = {}, i = 0;
function done() {
  var pre = document.createElement("pre");
  pre.id = "asap-" + "results";
  pre.textContent = JSON.stringify(results);
  document.body.appendChild(pre);
}
function next() {
  if (i >= pages.length) { done(); return; }
  var rel = pages[i++], frame = document.createElement("iframe");
  frame.style.width = "%(width)dpx"; frame.style.height = "%(height)dpx"; frame.style.border = "0";
  frame.onload = function () {
    var w = frame.contentWindow, settle = function () {
      setTimeout(function () {
        try { results[rel] = measurePage(frame.contentDocument); }
        catch (err) { results[rel] = {error: String(err)}; }
        frame.remove(); next();
      }, 300);
    };
    if (w.MathJax && w.MathJax.startup && w.MathJax.startup.promise) {
      w.MathJax.startup.promise.then(settle, settle);
    } else { settle(); }
  };
  frame.src = rel;
  document.body.appendChild(frame);
}
window.addEventListener("load", next);
</script></body></html>
"""


class _BookServer(SimpleHTTPRequestHandler):
    """Serves the built book, and the measuring page at ``/__measure.html``."""

    page = b""

    def do_GET(self):
        if self.path.split("?")[0] == "/__measure.html":
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(self.page)))
            self.end_headers()
            self.wfile.write(self.page)
            return
        super().do_GET()

    def log_message(self, format, *args):  # quiet
        pass


def measure_pages(pages: list[str], window: tuple[int, int] = WINDOW) -> dict[str, dict]:
    """Lay out each built page at ``window`` in headless Chromium and measure it (``MEASURE_JS``).

    The book is served on ``localhost`` (every other host name is made
    unresolvable), so that one browser run can read the pages' DOM through
    iframes of the window's size. Returns, per page (a path relative to the
    book), the measurements: the content column's width, paragraphs that
    start with a table pipe, MathJax errors, tracebacks and stderr outputs,
    and every code line, output or equation wider than its box.
    """
    page = HARNESS % {
        "measure": MEASURE_JS,
        "pages": json.dumps(["/" + p for p in pages]),
        "width": window[0],
        "height": window[1],
    }
    handler = partial(
        type("Handler", (_BookServer,), {"page": page.encode("utf-8")}), directory=str(HTML)
    )
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        dom = dump_dom(
            f"http://localhost:{server.server_address[1]}/__measure.html",
            resolver_rules="MAP * ~NOTFOUND, EXCLUDE localhost",
            window=(window[0] + 40, window[1] + 40),
            budget_ms=8000 * len(pages) + 10000,
        )
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=10)
    start = dom.find('<pre id="asap-results">')
    assert start >= 0, "the measuring page did not finish: " + dom[-1500:]
    end = dom.index("</pre>", start)
    results = json.loads(html.unescape(dom[start + len('<pre id="asap-results">') : end]))
    return {p.lstrip("/"): r for p, r in results.items()}
