"""Tables that render the same in a notebook, in the book and in Markdown (:mod:`asapbook.report`)."""

from __future__ import annotations

import pytest

from asapbook.report import Table, markdown_table


def test_markdown_table_text():
    text = markdown_table([["a", "1"], ["bb", "22"]], ["name", "value"], "lr")
    assert text == "| name | value |\n| :-- | --: |\n| a | 1 |\n| bb | 22 |"
    with pytest.raises(ValueError, match="one entry per column"):
        markdown_table([["a"]], ["name", "value"])
    with pytest.raises(ValueError, match="one entry per column"):
        markdown_table([["a", "1"]], ["name", "value"], "l")
    with pytest.raises(ValueError, match="l, r or c"):
        markdown_table([["a", "1"]], ["name", "value"], "lx")


def test_table_html_has_one_cell_per_entry_escaped_and_aligned():
    t = Table([["a<b", 1.5], ["c", "2 %"]], ["name", "value"], "lr", caption="two rows")
    html = t.to_html()
    assert html.count("<tr>") == 3 and html.count("<td") == 4 and html.count("<th ") == 2
    assert "a&lt;b" in html and "<caption>two rows</caption>" in html
    assert html.count("text-align: right") == 3  # the header cell and two data cells
    assert t._repr_html_() == html
    assert (
        str(t)
        == t.to_markdown()
        == markdown_table([["a<b", "1.5"], ["c", "2 %"]], ["name", "value"], "lr")
    )
    with pytest.raises(ValueError, match="one entry per column"):
        Table([["a"]], ["name", "value"])
