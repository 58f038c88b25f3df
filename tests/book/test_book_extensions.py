"""The book's Sphinx extensions in book/_ext that are pure functions: bibliography labels, names."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from pybtex.database import Entry, Person, parse_file

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "book" / "_ext"))

import asap_api
import bibstyle_authoryear as bib


@pytest.fixture(scope="module")
def references():
    return parse_file(str(ROOT / "book" / "references.bib")).entries


@pytest.mark.parametrize(
    "key, label",
    [
        ("aghajanzadeh2022", "Aghajanzadeh et al., 2022"),
        ("sorkine2007arap", "Sorkine and Alexa, 2007"),
        ("berenson2013manipulation", "Berenson, 2013"),
        ("shetabbushehri2022arap", "Shetab-Bushehri et al., 2022"),
        ("navarroalarcon2016automatic", "Navarro-Alarcon et al., 2016"),
    ],
)
def test_author_year_labels_of_the_references(references, key, label):
    assert bib.author_year(references[key]) == label


def test_accents_are_decoded_and_equal_labels_get_letters():
    def entry(title):
        e = Entry("article", fields={"title": title, "year": "2020"})
        e.persons["author"] = [Person("L{\\'o}pez-Nicol{\\'a}s, Gonzalo")]
        return e

    assert bib.author_year(entry("a")) == "López-Nicolás, 2020"
    labels = list(bib.AuthorYearLabelStyle().format_labels([entry("a"), entry("b")]))
    assert labels == ["López-Nicolás, 2020a", "López-Nicolás, 2020b"]


def test_the_style_sorts_by_author_and_labels_by_author_year():
    style = bib.AuthorYearStyle()
    assert style.label_style.__class__ is bib.AuthorYearLabelStyle
    assert style.sorting_style.__class__.__name__ == "SortingStyle"  # author_year_title


def test_common_prefix_of_dotted_names():
    assert asap_api._common("asapbook.benchmark.replay", "asapbook.benchmark.run") == 2
    assert asap_api._common("asap.ASAPRod", "asap.plants.arap.ARAPRod") == 1
    assert asap_api._common("asap", "numpy") == 0
