"""The paper's scenarios: the simulation of Sect. V-A (Fig. 3) and the robot experiments of Sect. V-B (Table I)."""

__all__ = ["fig3", "table1"]

from . import fig3, table1
