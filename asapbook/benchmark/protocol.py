"""What the benchmark runs besides its tasks: the sensing conditions and the tuning protocol."""

from __future__ import annotations

__all__ = ["CONDITIONS", "CONTROLLERS", "DEFAULTS", "GRIDS", "TUNING_CONDITIONS", "TUNING_STEPS"]

#: The controllers the benchmark runs unless told otherwise, in the order the book reports
#: them: the seven of the stored results. Any other name of :data:`asap.CONTROLLERS` (each
#: has a grid in :data:`GRIDS`) runs when asked for.
CONTROLLERS = ("asap", "arap-rest", "asap-adaptive", "dr", "broyden", "arap", "oracle")

#: The sensing conditions: overrides of the loop's settings.
CONDITIONS = {
    "clean": dict(noise=0.0, delay=0),
    "noise": dict(noise=1e-3, delay=0),
    "delay": dict(noise=0.0, delay=3),
}
#: The conditions the parameters are tuned on (their mean success).
TUNING_CONDITIONS = ("clean", "noise")
#: Step budget of the tuning runs (the headline's first budget).
TUNING_STEPS = 300
#: The tuning grids: for each controller its parameters, in the order they are tuned, and the
#: values tried (one parameter at a time, the others at their best so far). The guarded
#: Broyden's grid is adaptive ASAP's: the two differ only in their starting Jacobian.
GRIDS: dict[str, dict[str, tuple]] = {
    "asap": {"gain": (0.5, 1.0, 2.0)},
    "arap-rest": {"gain": (0.5, 1.0, 2.0)},
    "asap-adaptive": {
        "gain": (0.5, 1.0, 2.0),
        "alpha": (0.2, 0.5, 1.0),
        "min_step": (0.002, 0.01, 0.03),
    },
    "dr": {"gain": (0.5, 1.0, 2.0), "k": (1.0, 2.0, 5.0, 10.0)},
    "broyden": {"gain": (0.5, 1.0, 2.0), "alpha": (0.1, 0.3, 0.6)},
    "arap": {"gain": (0.5, 1.0, 2.0)},
    "oracle": {"gain": (0.5, 1.0, 2.0)},
    "broyden-safe": {
        "gain": (0.5, 1.0, 2.0),
        "alpha": (0.2, 0.5, 1.0),
        "min_step": (0.002, 0.01, 0.03),
    },
}
#: Starting values of the tuning (the defaults of asap.make_controller).
DEFAULTS = {"gain": 1.0, "k": 5.0, "alpha": 0.5, "min_step": 5e-3}
