"""The README's example of the package used on its own runs and does what it says."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_readme_example_runs_and_converges(capsys):
    (block,) = python_blocks(README.read_text())
    code = [line for line in block.splitlines() if line.strip()]
    assert len(code) <= 10, "the README promises a ten-line example"
    namespace: dict = {}
    exec(compile(block, str(README), "exec"), namespace)
    record = namespace["record"]
    assert record.converged and record.residual <= 1e-4
    assert record.rig == namespace["rig"] and list(record.servoed) == [13, 26]
    out = capsys.readouterr().out
    assert out.startswith("True ") and "mm after" in out
