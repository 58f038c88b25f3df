"""Data the book did not make: other simulators' rods, vendored under ``data/external/``.

* :mod:`asapbook.datasets.yu2023`: Yu et al.'s Obi rods (T-RO 2023), the planar
  training data of DLOs 1-5 and their desired shapes, read into the book's frames.
"""

__all__ = ["yu2023"]

from . import yu2023
