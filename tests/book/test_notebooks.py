"""The chapters' notebooks as the book shows them: what a reader sees of each code cell.

The book hides the input of a cell tagged ``remove-input`` (its output, if
any, is still shown) and collapses the input of a cell tagged ``hide-input`` (a
reader can open it). These tests read the stored notebooks, so they need no
build:

* every chapter is stored without outputs, shows no cell that only checks
  (``assert`` statements and nothing for the reader), and prints no
  Markdown table (myst-nb renders Markdown output as CommonMark, which has no
  tables: ``asapbook.report.Table`` renders everywhere);
* the chapters 2-13 go further: no shown cell has a top-level
  ``assert`` (the checks are in hidden cells right after), hidden cells
  print nothing, the first code cell installs the figure check
  (``asapbook.figures.use_book_style``), every cell that shows a figure gives it a
  caption and a name for ``{numref}`` (cell metadata ``mystnb.figure``), no
  cell reports the notebook's run time, and no code line is longer than 88
  characters; a cell that only formats a figure or a table is collapsed
  (``hide-input``), and no other cell is.
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
#: the chapters whose every cell follows the book's conventions
STRICT = {"02", "03", "04", "05", "06", "07", "08", "09", "10", "11", "12", "13"}
#: a cell tagged so shows the reader no code (``hide-input`` only collapses it: it is shown)
HIDDEN_TAGS = {"remove-input", "remove-cell"}
#: calls that put something in front of the reader
SHOWS = {"print", "display", "show", "HTML", "draw"}
#: the source of a code line may run to this many characters (ruff formats at 88)
LINE = 88


def _cells(path: Path) -> list[dict]:
    return json.loads(path.read_text(encoding="utf-8"))["cells"]


def _code(cell: dict) -> str:
    """A code cell's source as Python: IPython magics (``%...``) commented out."""
    src = "".join(cell["source"])
    return "\n".join("# " + ln if ln.lstrip().startswith("%") else ln for ln in src.split("\n"))


def _hidden(cell: dict) -> bool:
    return bool(HIDDEN_TAGS & set(cell.get("metadata", {}).get("tags", [])))


def _call_names(node: ast.AST) -> set[str]:
    out = set()
    for n in ast.walk(node):
        if isinstance(n, ast.Call):
            f = n.func
            out.add(f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", ""))
    return out


def _is_check(stmt: ast.stmt) -> bool:
    """An ``assert``, or a loop or branch that holds only checks."""
    if isinstance(stmt, ast.Assert):
        return True
    if isinstance(stmt, (ast.For, ast.While, ast.If, ast.With)):
        body = [*stmt.body, *getattr(stmt, "orelse", [])]
        return bool(body) and all(_is_check(s) or isinstance(s, ast.Pass) for s in body)
    return False


def top_level_asserts(source: str) -> int:
    """Number of ``assert`` statements outside function and class definitions."""
    tree = ast.parse(source)
    skip = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)

    def count(node) -> int:
        if isinstance(node, skip):
            return 0
        return isinstance(node, ast.Assert) + sum(count(c) for c in ast.iter_child_nodes(node))

    return count(tree)


def only_checks(source: str) -> bool:
    """True if the cell checks and shows the reader nothing.

    It has checks (``assert``, also in loops and branches), and apart from them
    only assignments and definitions: no call that prints, displays or draws,
    and no last expression whose value the notebook would show.
    """
    tree = ast.parse(source)
    body = tree.body
    if not any(_is_check(s) for s in body) and not top_level_asserts(source):
        return False
    if body and isinstance(body[-1], ast.Expr) and not isinstance(body[-1].value, ast.Constant):
        if not isinstance(body[-1].value, ast.Call) or _call_names(body[-1]) & SHOWS:
            return False  # a shown value
    return not (_call_names(tree) & SHOWS)


def _plt_show(node: ast.AST) -> bool:
    """Whether ``node`` calls ``plt.show()``."""
    return any(
        isinstance(n, ast.Call)
        and isinstance(n.func, ast.Attribute)
        and n.func.attr == "show"
        and getattr(n.func.value, "id", None) == "plt"
        for n in ast.walk(node)
    )


def figure_functions(cells: list[dict]) -> set[str]:
    """Functions a notebook defines that show a figure (they call ``plt.show``)."""
    names = set()
    for cell in cells:
        if cell["cell_type"] != "code":
            continue
        for node in ast.walk(ast.parse(_code(cell))):
            if isinstance(node, ast.FunctionDef) and _plt_show(node):
                names.add(node.name)
    return names


def shows_figure(source: str, helpers: set[str]) -> bool:
    """Whether the cell itself (not a function it defines) shows a figure or an animation."""
    tree = ast.parse(source)
    for stmt in tree.body:
        if isinstance(stmt, (ast.FunctionDef, ast.ClassDef)):
            continue
        names = _call_names(stmt)
        if _plt_show(stmt) or names & helpers or "offline_jshtml" in names:
            return True
    return False


def _chapter(path: Path) -> str:
    return path.name[:2]


@pytest.fixture(params=NOTEBOOKS, ids=lambda p: p.name)
def notebook(request) -> Path:
    return request.param


# ------------------------------------------------------------------ every chapter


def test_there_are_chapters():
    assert {_chapter(p) for p in NOTEBOOKS} >= STRICT


def test_stored_without_outputs(notebook):
    for i, cell in enumerate(_cells(notebook)):
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None, (
                f"{notebook.name}, cell {i}: stored with outputs (strip them)"
            )


def test_no_shown_cell_only_checks(notebook):
    for i, cell in enumerate(_cells(notebook)):
        if cell["cell_type"] == "code" and not _hidden(cell):
            assert not only_checks(_code(cell)), (
                f"{notebook.name}, cell {i} only checks: tag it remove-input"
            )


def test_no_markdown_tables_are_printed(notebook):
    for i, cell in enumerate(_cells(notebook)):
        src = "".join(cell["source"])
        if cell["cell_type"] == "code":
            assert "Markdown(" not in src and "import Markdown" not in src, (
                f"{notebook.name}, cell {i}: a Markdown output renders without tables in the "
                "book; display an asapbook.report.Table"
            )
            assert cell.get("metadata", {}).get("mystnb", {}).get("markdown_format") is None


# ------------------------------------------------- the chapters held to every rule


def strict(notebook: Path) -> list[dict]:
    if _chapter(notebook) not in STRICT:
        pytest.skip(f"{notebook.name} is held to the rules of every chapter only")
    return _cells(notebook)


def test_checks_are_in_hidden_cells(notebook):
    for i, cell in enumerate(strict(notebook)):
        if cell["cell_type"] == "code" and not _hidden(cell):
            n = top_level_asserts(_code(cell))
            assert n == 0, (
                f"{notebook.name}, cell {i} is shown and has {n} assert(s): move them to a "
                "hidden cell after it"
            )


def test_hidden_cells_print_nothing(notebook):
    for i, cell in enumerate(strict(notebook)):
        if cell["cell_type"] == "code" and _hidden(cell):
            shown = _call_names(ast.parse(_code(cell))) & {"print", "display", "show"}
            assert not shown, f"{notebook.name}, hidden cell {i} shows output: {shown}"


def test_the_first_code_cell_installs_the_figure_check(notebook):
    first = next(c for c in strict(notebook) if c["cell_type"] == "code")
    assert "figures.use_book_style()" in _code(first), (
        f"{notebook.name}: its first code cell must call asapbook.figures.use_book_style()"
    )


def test_every_figure_has_a_caption_and_a_name(notebook):
    cells = strict(notebook)
    helpers = figure_functions(cells)
    for i, cell in enumerate(cells):
        if cell["cell_type"] != "code":
            continue
        figure = cell.get("metadata", {}).get("mystnb", {}).get("figure")
        if shows_figure(_code(cell), helpers):
            assert figure and figure.get("caption") and figure.get("name"), (
                f"{notebook.name}, cell {i} shows a figure without a caption and a name "
                "(cell metadata mystnb.figure)"
            )
            assert figure["name"].startswith("fig-"), figure["name"]
        else:
            assert not figure, f"{notebook.name}, cell {i} has a caption but shows no figure"


def test_figure_names_are_unique_in_the_book():
    names = []
    for path in NOTEBOOKS:
        for cell in _cells(path):
            figure = cell.get("metadata", {}).get("mystnb", {}).get("figure")
            if figure:
                names.append(figure["name"])
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)


def test_no_run_time_line(notebook):
    for i, cell in enumerate(strict(notebook)):
        src = "".join(cell["source"])
        found = re.search(r"t_start|_t0\b|notebook run time|chapter (computed|executed) in", src)
        assert not found, f"{notebook.name}, cell {i} reports the notebook's run time"


def test_code_lines_fit_the_column(notebook):
    for i, cell in enumerate(strict(notebook)):
        if cell["cell_type"] == "code":
            for line in "".join(cell["source"]).split("\n"):
                assert len(line) <= LINE, f"{notebook.name}, cell {i}: {len(line)} > {LINE}"


# ------------------------------------------------------------- the rules themselves


@pytest.mark.parametrize(
    "source, checks",
    [
        ("assert x == 1", True),
        ("y = f(x)\nassert y > 0\nfor v in vs:\n    assert v < 1", True),
        ("for v in vs:\n    assert v < 1  # a loop of checks", True),
        ("y = f(x)\nprint(y)\nassert y > 0", False),
        ("fig = plt.figure()\nplt.show()\nassert ok", False),
        ("display(Table(rows, header))\nassert rows", False),
        ("assert ok\nresult", False),  # the last expression is shown
        ("y = f(x)", False),  # no check
        ("def f():\n    assert x", False),  # a definition, not a check
    ],
)
def test_only_checks(source, checks):
    assert only_checks(source) is checks


def test_top_level_asserts_skips_definitions():
    src = "def f(x):\n    assert x\n    return x\n\nfor v in vs:\n    assert f(v)\nassert y"
    assert top_level_asserts(src) == 2


def test_shows_figure_finds_plt_show_and_helpers():
    cells = [{"cell_type": "code", "source": ["def draw_it(k):\n", "    plt.show()\n"]}]
    helpers = figure_functions(cells)
    assert helpers == {"draw_it"}
    assert shows_figure("fig, ax = plt.subplots()\nplt.show()", helpers)
    assert shows_figure("draw_it(3)", helpers)
    assert shows_figure("HTML(figures.offline_jshtml(anim))", helpers)
    assert not shows_figure("def draw_it(k):\n    plt.show()", helpers)
    assert not shows_figure("display(Table(rows, header))", helpers)
    assert not shows_figure("def show(m):\n    return m\n\nshow(3)", helpers)


# ------------------------------------- cells that only present a table or a figure


def _bound(tree: ast.Module) -> set[str]:
    """Names a cell binds at its top level (assignments, loops, imports, definitions)."""
    out: set[str] = set()
    for stmt in tree.body:
        if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(stmt.name)
            continue
        if isinstance(stmt, (ast.Import, ast.ImportFrom)):
            out |= {(a.asname or a.name).split(".")[0] for a in stmt.names}
            continue
        for n in ast.walk(stmt):
            if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
                out.add(n.id)
    return out


def _loaded(tree: ast.Module) -> set[str]:
    return {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)}


def _presents(tree: ast.Module, helpers: set[str]) -> bool:
    """The cell puts a figure or a table in front of the reader."""
    names = _call_names(tree)
    if _plt_show(tree) or names & helpers or names & {"display", "HTML", "offline_jshtml"}:
        return True
    last = tree.body[-1] if tree.body else None
    return isinstance(last, ast.Expr) and "Table" in _call_names(last)


def _free(tree: ast.Module) -> set[str]:
    """Names a cell uses that it does not bind itself anywhere (at its top level, in a
    function, a comprehension or as a parameter): what it takes from earlier cells."""
    local = {
        n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)
    }
    local |= {a.arg for a in ast.walk(tree) if isinstance(a, ast.arg)}
    return _loaded(tree) - _bound(tree) - local


def _draws_only(tree: ast.Module, helpers: set[str]) -> bool:
    """Every top-level statement defines a function that shows a figure."""
    return bool(tree.body) and all(
        isinstance(s, ast.FunctionDef) and s.name in helpers for s in tree.body
    )


#: a cell of fewer lines than this that presents (a call such as ``show_maps("ends")``) stays
#: open: it says what is shown and has nothing to collapse
SHORT = 3


def presenting_cells(cells: list[dict]) -> list[int]:
    """Indices of the code cells that only format a figure or a table: they show one and
    nothing they bind is used by a later cell, or they only define functions that draw.
    Cells of fewer than :data:`SHORT` lines do not count."""
    code = [(i, ast.parse(_code(c))) for i, c in enumerate(cells) if c["cell_type"] == "code"]
    helpers = figure_functions(cells)
    out = []
    for k, (i, tree) in enumerate(code):
        lines = [
            ln
            for ln in _code(cells[i]).split("\n")
            if ln.strip() and not ln.lstrip().startswith("#")
        ]
        if len(lines) < SHORT or top_level_asserts(_code(cells[i])):
            continue
        later = set().union(*(_free(t) for _, t in code[k + 1 :]))
        if _draws_only(tree, helpers) or (_presents(tree, helpers) and not _bound(tree) & later):
            out.append(i)
    return out


def test_presenting_cells_finds_a_cell_that_only_draws():
    cells = [
        {"cell_type": "code", "source": ["x = compute()\n"]},
        {
            "cell_type": "code",
            "source": ["fig, ax = plt.subplots()\n", "ax.plot(x)\n", "plt.show()\n"],
        },
        {"cell_type": "code", "source": ["y = 2 * x\n", "plt.plot(y)\n", "plt.show()\n"]},
        {
            "cell_type": "code",
            "source": ["rows = []\n", "rows.append([y])\n", "Table(rows, ['y'])\n"],
        },
        {
            "cell_type": "code",
            "source": ["rows = [[x]]\n", "rows.append([1])\n", "Table(rows, ['x'])\n"],
        },
        {
            "cell_type": "code",
            "source": ["def draw(k):\n", "    plt.plot(k)\n", "    plt.show()\n"],
        },
        {"cell_type": "code", "source": ["draw(y)\n"]},
        {"cell_type": "code", "source": ["print(y)\n"]},
    ]
    # cell 2 computes y, which later cells use: it stays open; cell 4 binds rows anew, so
    # cell 3's rows are its own; cell 5 only defines a function that draws; cell 6 is one line
    assert presenting_cells(cells) == [1, 3, 4, 5]


def test_cells_that_only_present_are_collapsed_and_only_they(notebook):
    cells = strict(notebook)
    presenting = set(presenting_cells(cells))
    for i, cell in enumerate(cells):
        if cell["cell_type"] != "code":
            continue
        tags = set(cell.get("metadata", {}).get("tags", []))
        if i in presenting and not tags & {"remove-input", "remove-cell"}:
            assert "hide-input" in tags, (
                f"{notebook.name}, cell {i} only formats a figure or a table: tag it hide-input"
            )
        if "hide-input" in tags:
            assert i in presenting, (
                f"{notebook.name}, cell {i} is collapsed but computes what a later cell uses: "
                "show it, or split what it computes into a cell of its own"
            )
