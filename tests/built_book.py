"""Where the built book is, and the browser that the book tests open it in."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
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


def dump_dom(url: str, resolver_rules: str = "MAP * ~NOTFOUND") -> str:
    """The DOM of ``url`` after its scripts ran, from headless Chromium with no network.

    ``resolver_rules`` (Chromium's ``--host-resolver-rules``) make every host
    name fail to resolve, so anything fetched from the network fails.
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
            "--virtual-time-budget=15000",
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
