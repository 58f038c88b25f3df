"""Tables for the book's chapters and for a reader's notebook: one helper, rendered everywhere.

:class:`Table` displays as HTML (which both JupyterLab and the built book
render as a table) and converts to Markdown (GFM) for files and terminals.
"""

from __future__ import annotations

import html
from collections.abc import Sequence

__all__ = ["Table", "markdown_table"]

_RULE = {"l": ":--", "r": "--:", "c": ":-:"}
_CSS = {"l": "left", "r": "right", "c": "center"}


def _checked(rows: Sequence[Sequence], header: Sequence[str], align: str | None):
    header = [str(h) for h in header]
    align = align or "l" * len(header)
    if len(align) != len(header) or any(len(r) != len(header) for r in rows):
        raise ValueError("every row and the alignment must have one entry per column of the header")
    if set(align) - set(_RULE):
        raise ValueError(f"alignment letters must be l, r or c, got {align!r}")
    return [[str(c) for c in r] for r in rows], header, align


def markdown_table(
    rows: Sequence[Sequence], header: Sequence[str], align: str | None = None
) -> str:
    """A Markdown (GFM/MyST) table of already formatted cells.

    Parameters
    ----------
    rows : sequence of sequences
        The cells, row by row (converted with ``str``).
    header : sequence of str
        Column titles.
    align : str, optional
        One letter per column: ``l``, ``r`` or ``c`` (default all ``l``).

    Returns
    -------
    str
        The table, one line per row.
    """
    cells, header, align = _checked(rows, header, align)
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(_RULE[a] for a in align) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in cells]
    return "\n".join(lines)


class Table:
    """A table of formatted cells that displays as HTML in notebooks and in the book.

    Parameters
    ----------
    rows : sequence of sequences
        The cells (converted with ``str``; inline HTML is escaped).
    header : sequence of str
        Column titles.
    align : str, optional
        One letter per column: ``l``, ``r`` or ``c``.
    caption : str, optional
        A caption above the table.

    Examples
    --------
    >>> from asapbook.report import Table
    >>> print(Table([["a", 1]], ["name", "value"], "lr").to_markdown())
    | name | value |
    | :-- | --: |
    | a | 1 |
    """

    def __init__(
        self,
        rows: Sequence[Sequence],
        header: Sequence[str],
        align: str | None = None,
        caption: str | None = None,
    ) -> None:
        self.rows, self.header, self.align = _checked(rows, header, align)
        self.caption = caption

    def to_markdown(self) -> str:
        """The table as Markdown (GFM)."""
        return markdown_table(self.rows, self.header, self.align)

    def to_html(self) -> str:
        """The table as an HTML ``<table>``."""

        def cell(tag: str, text: str, a: str) -> str:
            return f'<{tag} style="text-align: {_CSS[a]}">{html.escape(text)}</{tag}>'

        out = ['<table class="asap-table">']
        if self.caption:
            out.append(f"<caption>{html.escape(self.caption)}</caption>")
        out.append(
            "<thead><tr>"
            + "".join(cell("th", h, a) for h, a in zip(self.header, self.align))
            + "</tr></thead>"
        )
        out.append("<tbody>")
        for r in self.rows:
            out.append("<tr>" + "".join(cell("td", c, a) for c, a in zip(r, self.align)) + "</tr>")
        out.append("</tbody></table>")
        return "\n".join(out)

    def _repr_html_(self) -> str:
        return self.to_html()

    def __str__(self) -> str:
        return self.to_markdown()

    def __repr__(self) -> str:
        return self.to_markdown()
