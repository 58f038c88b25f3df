"""A notebook server started for one test, and a headless Chromium page that drives it.

:func:`serve` starts a server (Voilà, JupyterLab) on a free port of
127.0.0.1, waits until it listens and, whatever happens, stops it by its
process id (SIGTERM, then SIGKILL), and any process it left in its process
group (its kernels). :func:`browser_page` opens a page in the Debian
Chromium (``/usr/bin/chromium``) through Playwright, with a fresh profile and
no network: every host name but 127.0.0.1 fails to resolve. :func:`move`
moves a control as a reader would, and measures in the page how long the
plot took to change.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from tests.book.built_book import chromium

#: Chromium's switches: headless as root, no GPU, nothing fetched in the background
CHROMIUM_ARGS = (
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-dev-shm-usage",
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
)

#: how long a loaded two-core machine may take to start a server or run a notebook [s]
START_TIMEOUT = 180.0


def _need(what: str) -> None:
    """Skip, or with ``CI=true`` fail: the requirements install everything these tests use."""
    message = f"{what}; install the pinned requirements: pip install -r requirements.txt"
    if os.environ.get("CI") == "true":
        pytest.fail(message)
    pytest.skip(message)


def free_port() -> int:
    """A TCP port of 127.0.0.1 that nothing listens on (now)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(1.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


def stop(proc: subprocess.Popen) -> None:
    """Stop a server started by :func:`serve`: SIGTERM to its id, then SIGKILL; then its group."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=30)
    # the server shuts its kernels down; whatever of its process group is left goes too
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


@contextmanager
def serve(
    args: list[str], port: int, cwd: Path, env: dict[str, str] | None = None
) -> Iterator[subprocess.Popen]:
    """Run ``args`` (a server that listens on ``port``) until the block ends.

    The server runs in its own session (so that its kernels can be found by
    its process group) with its output in a temporary file, which a failure
    to start shows.
    """
    with tempfile.TemporaryFile(mode="w+") as log:
        proc = subprocess.Popen(
            args,
            cwd=cwd,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        try:
            deadline = time.monotonic() + START_TIMEOUT
            while not _listening(port):
                if proc.poll() is not None or time.monotonic() > deadline:
                    log.seek(0)
                    pytest.fail(
                        f"{' '.join(args[:3])} did not start on port {port} "
                        f"(exit code {proc.poll()}):\n{log.read()[-3000:]}"
                    )
                time.sleep(0.2)
            yield proc
        finally:
            stop(proc)


@contextmanager
def browser_page(width: int = 1300, height: int = 1000):
    """A Playwright page of headless Chromium with a fresh profile and no network."""
    browser = chromium()
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need("the Python package playwright is not installed")
    with (
        tempfile.TemporaryDirectory(prefix="asap-chromium-") as profile,
        sync_playwright() as pw,
    ):
        context = pw.chromium.launch_persistent_context(
            profile,
            executable_path=browser,
            headless=True,
            args=list(CHROMIUM_ARGS),
            viewport={"width": width, "height": height},
        )
        try:
            page = context.new_page()
            page.set_default_timeout(START_TIMEOUT * 1000)
            yield page
        finally:
            context.close()


#: records, in the page, when the pointer was released and when the plot's image changed
_WATCH_PLOT = """(output) => {
  const img = () => output.querySelector('img');
  const t = {before: img() ? img().src : null, released: null, changed: null};
  window.__plot = t;
  document.addEventListener('pointerup', () => { t.released = performance.now(); }, true);
  new MutationObserver(() => {
    const now = img();
    if (t.released !== null && t.changed === null && now && now.src !== t.before) {
      t.changed = performance.now();
      t.after = now.src;
    }
  }).observe(output, {subtree: true, childList: true, attributes: true});
}"""


#: how long the page must stay still before a control is moved, and how often it is looked at [s]
SETTLE, POLL = 1.0, 0.25


def _settled(page, handle, output) -> None:
    """Wait until ``handle`` has not moved and the plot in ``output`` has not changed for
    :data:`SETTLE` seconds.

    After "run all" JupyterLab is still drawing outputs (images decode, cells above change
    height); a pointer pressed at where the handle was a moment ago misses it, and a plot
    drawn late by the first run would look like the answer to the move.
    """
    look = "(o) => { const i = o.querySelector('img'); return i ? i.src : null; }"
    last, still = None, 0.0
    deadline = time.monotonic() + START_TIMEOUT
    while still < SETTLE:
        if time.monotonic() > deadline:
            pytest.fail(f"the page did not settle within {START_TIMEOUT:.0f} s")
        now = (handle.bounding_box(), output.evaluate(look))
        still = still + POLL if now == last and now[0] is not None else 0.0
        last = now
        time.sleep(POLL)


def _drag(page, handle, dx: float) -> None:
    box = handle.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + dx, y, steps=5)
    page.mouse.up()


def move(page, output, control, dx: float | None = None) -> tuple[float, str, str]:
    """Drag the handle of slider ``control`` by ``dx`` pixels (or click ``control``).

    Waits until the page is still, moves the control, and waits until the image in
    ``output`` (the widget's plot) is replaced.
    Returns the time from the release of the pointer to the new image [s],
    measured in the page, and the ``src`` of the image before and after.
    """
    handle = control if dx is None else control.locator(".noUi-handle")
    _settled(page, handle, output)
    output.evaluate(_WATCH_PLOT)
    if dx is None:
        control.click()
    else:
        _drag(page, handle, dx)
    page.wait_for_function("() => window.__plot.changed !== null", timeout=60_000)
    t = page.evaluate("() => window.__plot")
    return (t["changed"] - t["released"]) / 1e3, t["before"], t["after"]
