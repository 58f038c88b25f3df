"""The book's code is a package of its own: listed whole in its project file, no import cycle,
and no matplotlib behind the modules that compute."""

from __future__ import annotations

import subprocess
import sys
import tomllib

from tests.import_graph import ROOT, cycles, graph, modules


def test_the_book_code_has_no_import_cycle():
    g = graph("asapbook")
    assert len(g) > 15 and "asapbook.benchmark.results" in g["asapbook.benchmark.run"]
    assert cycles(g) == []


def test_its_project_file_lists_every_folder_of_the_package():
    project = tomllib.loads((ROOT / "asapbook" / "pyproject.toml").read_text())
    listed = set(project["tool"]["setuptools"]["packages"])
    folders = {m for m, p in modules("asapbook").items() if p.name == "__init__.py"}
    assert listed == folders


def test_the_librarys_wheel_leaves_the_book_code_out():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert project["tool"]["setuptools"]["packages"]["find"]["include"] == ["asap", "asap.*"]


def test_the_computing_modules_do_not_import_matplotlib():
    code = (
        "import sys, asapbook.benchmark, asapbook.experiments.table1, asapbook.stats, "
        "asapbook.runner; print('matplotlib' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
