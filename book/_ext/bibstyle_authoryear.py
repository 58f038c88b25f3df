"""Author-year labels in the bibliography, to match the author-year citations of the text.

The text cites as ``[Aghajanzadeh et al., 2022]`` (``bibtex_reference_style:
author_year``), but sphinxcontrib-bibtex labels the entries of the
bibliography with its default ``alpha`` style (``[ALLN+22]``-like keys). This
extension registers a pybtex formatting style ``authoryear`` (select it with
``bibtex_default_style``) whose labels are the same author-year text as the
citations, and whose entries are sorted by author, year and title:

* one author: ``Berenson, 2013``;
* two authors: ``Sorkine and Alexa, 2007``;
* three or more: ``Aghajanzadeh et al., 2022``;
* the same label twice gets ``a``, ``b``, ... after the year.
"""

from __future__ import annotations

from collections import Counter

from pybtex.plugin import register_plugin
from pybtex.richtext import Text
from pybtex.style.formatting.unsrt import Style as UnsrtStyle
from pybtex.style.labels import BaseLabelStyle
from sphinx.application import Sphinx


def _plain(latex: str) -> str:
    """``L{\\'o}pez-Nicol{\\'a}s`` -> ``López-Nicolás``."""
    return Text.from_latex(latex).render_as("text")


def _surname(person) -> str:
    return " ".join(_plain(part) for part in person.prelast_names + person.last_names)


def author_year(entry) -> str:
    """The author-year label of one bibliography entry (without a disambiguating letter)."""
    people = entry.persons.get("author") or entry.persons.get("editor") or []
    names = [_surname(p) for p in people]
    if not names:
        who = _plain(entry.fields.get("title", entry.key))
    elif len(names) == 1:
        who = names[0]
    elif len(names) == 2:
        who = f"{names[0]} and {names[1]}"
    else:
        who = f"{names[0]} et al."
    return f"{who}, {entry.fields.get('year', 'n.d.')}"


class AuthorYearLabelStyle(BaseLabelStyle):
    """Labels ``Surname, year``, ``Surname and Surname, year`` or ``Surname et al., year``."""

    def format_labels(self, sorted_entries):
        entries = list(sorted_entries)
        labels = [author_year(e) for e in entries]
        repeated = Counter(labels)
        seen: Counter = Counter()
        for label in labels:
            if repeated[label] > 1:
                seen[label] += 1
                label = f"{label}{chr(ord('a') + seen[label] - 1)}"
            yield label


class AuthorYearStyle(UnsrtStyle):
    """pybtex's ``unsrt`` entries, with author-year labels, sorted by author, year and title."""

    default_label_style = AuthorYearLabelStyle
    default_sorting_style = "author_year_title"


def setup(app: Sphinx) -> dict:
    register_plugin("pybtex.style.labels", "authoryear", AuthorYearLabelStyle)
    register_plugin("pybtex.style.formatting", "authoryear", AuthorYearStyle)
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}
