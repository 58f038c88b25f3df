"""Chapter 8 works live in JupyterLab: ``jupyter lab notebooks/``, run all, move a slider.

The static check: the widget front-end of JupyterLab (the lab extension
``@jupyter-widgets/jupyterlab-manager``, from the package
``jupyterlab_widgets``) is installed in the version that ipywidgets asks for,
and JupyterLab lists it as enabled. The browser check starts JupyterLab on a
free port of 127.0.0.1 in a temporary copy of the chapter (so that nothing is
written into the repository: JupyterLab saves checkpoints and may autosave),
opens the notebook in headless Chromium with no network, runs all cells,
checks that no cell failed and that the controls were drawn as widgets, then
drags the gain slider and checks that the plot was redrawn. The time from the
release of the mouse to the new plot is printed. The server is stopped by its
process id.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import subprocess
import sys
from importlib.metadata import requires, version
from pathlib import Path

from packaging.requirements import Requirement

from tests.book.built_book import ROOT
from tests.book.live_server import browser_page, free_port, move, serve

CHAPTER = ROOT / "notebooks" / "08_explore_sliders.ipynb"
MANAGER = "@jupyter-widgets/jupyterlab-manager"
#: true once every code cell of the open notebook has an execution count: JupyterLab sets it
#: from the kernel's reply, so the last cell has then finished
EVERY_CELL_RAN = """() => {
  const cells = window.jupyterapp?.shell.currentWidget?.content?.model?.cells;
  if (!cells || cells.length === 0) return false;
  for (let i = 0; i < cells.length; i++) {
    const cell = cells.get(i);
    if (cell.type === "code" && cell.executionCount == null) return false;
  }
  return true;
}"""


def test_the_widget_front_end_is_the_one_ipywidgets_asks_for():
    wanted = {r.name: r for r in map(Requirement, requires("ipywidgets") or []) if r.marker is None}
    assert "jupyterlab_widgets" in wanted, "ipywidgets no longer names its JupyterLab front-end"
    installed = version("jupyterlab_widgets")
    assert wanted["jupyterlab_widgets"].specifier.contains(installed), (
        f"jupyterlab_widgets {installed} does not match ipywidgets {version('ipywidgets')}: "
        f"it needs {wanted['jupyterlab_widgets']}"
    )
    # JupyterLab finds the extension in the environment and enables it
    listing = subprocess.run(
        [sys.executable, "-m", "jupyterlab.labextensions", "list"],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "NO_COLOR": "1"},
    )
    text = re.sub(r"\x1b\[[0-9;]*m", "", listing.stdout + listing.stderr)
    line = next((ln for ln in text.splitlines() if MANAGER in ln), "")
    assert "enabled" in line and "OK" in line and "jupyterlab_widgets" in line, text


def test_chapter_8_runs_and_redraws_live_in_jupyterlab(tmp_path: Path, capsys):
    work = tmp_path / "notebooks"
    work.mkdir()
    shutil.copy(CHAPTER, work / CHAPTER.name)
    for folder in ("settings", "workspaces", "runtime"):
        (tmp_path / folder).mkdir()
    # no question about news in a corner of the page (and nothing fetched for it)
    notification = tmp_path / "settings" / "@jupyterlab" / "apputils-extension"
    notification.mkdir(parents=True)
    (notification / "notification.jupyterlab-settings").write_text(
        json.dumps({"fetchNews": "false", "checkForUpdates": False}), encoding="utf-8"
    )
    port, token = free_port(), secrets.token_hex(16)
    args = [
        sys.executable,
        "-m",
        "jupyterlab",
        str(work),
        "--no-browser",
        f"--port={port}",
        "--ServerApp.ip=127.0.0.1",
        "--ServerApp.port_retries=0",
        f"--IdentityProvider.token={token}",
        # window.jupyterapp, to run all cells as the Run menu would
        "--LabApp.expose_app_in_browser=True",
        "--LabApp.news_url=",
        "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
        f"--LabApp.user_settings_dir={tmp_path / 'settings'}",
        f"--LabApp.workspaces_dir={tmp_path / 'workspaces'}",
    ]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        args.append("--allow-root")  # JupyterLab refuses to run as root without it
    env = {**os.environ, "JUPYTER_RUNTIME_DIR": str(tmp_path / "runtime")}
    kernel = "window.jupyterapp?.shell.currentWidget?.sessionContext?.session?.kernel"
    with serve(args, port, cwd=tmp_path, env=env), browser_page() as page:
        page.goto(f"http://127.0.0.1:{port}/lab/tree/{CHAPTER.name}?token={token}")
        page.wait_for_function(f"() => {kernel}?.status === 'idle'")
        page.evaluate("() => window.jupyterapp.commands.execute('notebook:run-all-cells')")
        page.wait_for_function(EVERY_CELL_RAN)
        notebook = page.locator(".jp-Notebook")
        errors = notebook.locator('[data-mime-type="application/vnd.jupyter.error"]')
        assert errors.count() == 0, errors.all_inner_texts()
        # the controls are widgets drawn by the front-end, not their text repr
        assert notebook.locator(".widget-slider").count() == 8
        assert notebook.locator(".widget-toggle-buttons button").count() == 2
        assert notebook.locator(".jupyter-widgets-error-widget").count() == 0
        output = notebook.locator(".widget-output").first
        label = page.locator(".widget-label", has_text=re.compile("^gain k$"))
        gain = notebook.locator(".widget-slider", has=label)
        gain.scroll_into_view_if_needed()
        t, before, after = move(page, output, gain, dx=30)
        assert before and after != before, "the plot did not change"
        assert gain.locator(".widget-readout").inner_text() == "2.00"
        assert notebook.locator(".jupyter-widgets-error-widget").count() == 0
    with capsys.disabled():
        print(f"\nJupyterLab, chapter 8, n = 60: gain k 1.00 -> 2.00, new plot after {t:.2f} s")
