"""The book's elastic rod: the stiffness every chapter beyond the paper gives its elastic rods.

A 1 m rod of 40 nodes with ``EA = 4e5 N`` and ``EI = 1 N m^2`` barely stretches
(``EA L^2 / EI = 4e5``): the inextensible rods of the paper's experiments. The
library's own defaults (:data:`asap.plants.EA`, :data:`asap.plants.EI`) are a
softer rod; the chapters pass these.
"""

__all__ = ["EA", "EI"]

#: Stretching stiffness [N] of the book's elastic rods (the benchmark's, the maps', chapter 10's).
EA = 4e5
#: Bending stiffness [N m^2] of the book's elastic rods.
EI = 1.0
