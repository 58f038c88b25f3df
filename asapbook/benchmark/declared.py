"""The benchmark's second analysis, declared before its runs.

The first benchmark (the stored ``data/benchmark/results.json``) scores a run a
success at the first step whose true error is below 1 mm, tests its pairs in two
families corrected apart, and tunes the controllers with unequal numbers of
runs. Its next run is analysed as written here, fixed before a single run of it
is made; the chapter asserts that its tables use exactly these choices.

Scoring
    A run arrives when the true ``||e_s||`` stays within the benchmark's tolerance
    (``asapbook.benchmark.SUCCESS_TOL``, 1 mm) for
    :data:`SETTLE_STEPS` consecutive control steps (2 s at dt = 0.1 s):
    ``asap.LoopSettings(settle=SETTLE_STEPS)``. The same rule gives the budget
    curves, and the tolerance sweep :data:`SWEEP` (2 and 3 mm: two and three
    times the noise's standard deviation of 1 mm; 1 mm is the tolerance itself).

Controllers
    The seven of the first benchmark, the guarded Broyden (``"broyden-safe"``:
    adaptive ASAP's three safeguards on Broyden's starting Jacobian, so that the
    start is the only difference) and :data:`DEPLOYED`, the controller a user
    would deploy: ASAP where :func:`asap.predict` says that it arrives, adaptive
    ASAP otherwise (:func:`asap.choose_controller`).

Tuning
    Every controller gets :data:`TUNING_EVALUATIONS` grid values (one parameter at
    a time, in the order given, the others at their best so far), each run on
    every tuning task under each tuning condition: the same number of tuning runs
    for every controller (:data:`EQUAL_GRIDS`).

Tests
    One primary family (:data:`PRIMARY`), Holm over all of it at
    :data:`ALPHA`, with pairs whose outcomes agree on every task counted once
    (:func:`asapbook.stats.declared_family`):

    * the deployed controller against ASAP alone, clean and under noise, on each
      rod (exact McNemar, two-sided);
    * the deployed controller not worse than adaptive ASAP, the guarded Broyden
      and the oracle by more than :data:`MARGIN` (Tango's paired non-inferiority
      test, one-sided), clean and under noise, on each rod;
    * adaptive ASAP against the guarded Broyden (the starting Jacobian's effect),
      clean and under noise, on each rod (exact McNemar).

    Every other comparison the chapter shows is secondary and labelled so.

What is run (an amendment for cost, fixed before the run and argued from cost alone)
    The whole of the above, made as first declared, needs about 33 000 core-seconds
    (timed on samples), some 4.6 h on two cores: Yu et al.'s shapes are half of it
    (nearly every run on them goes the full budget), and the arrival rule makes noisy
    runs that hover go the full budget too. The run is cut to fit 45 minutes on two
    cores, each cut leaving every primary test as declared:

    * the controllers run are :data:`RUN_CONTROLLERS`: those of the primary tests and
      both Broyden variants. ARAP at rest, online ARAP and diminishing rigidity are not
      re-run (they are secondary; their rows stay in the first benchmark, scored at the
      first crossing). Both Broyden variants then start from diminishing rigidity with
      its default decay (``asapbook.benchmark.protocol.DEFAULTS["k"]``) instead of a
      tuned one;
    * the test conditions are :data:`RUN_CONDITIONS`, those of the primary tests (the
      delay stays in the first benchmark);
    * :data:`TUNING_TASKS` tuning tasks per rod instead of 20 (every controller still
      gets the same number of tuning runs);
    * Yu et al.'s shapes run with :data:`EXTERNAL_CONTROLLERS` under
      :data:`EXTERNAL_CONDITIONS`, with a budget of :data:`EXTERNAL_STEPS` steps (their
      runs are secondary);
    * the deployed controller's runs are not made again: each is its chosen part's run
      on the same task and condition, which it equals bit for bit (the loop, the seed and
      the parameters are the same), relabelled (``run_suite``).

A second amendment for cost (fixed before the third run, argued from cost alone)
    The run of the first amendment took 81 minutes on two cores (162 core-minutes: 107
    in test runs, 27 in predictions, 21 in tuning). Runs that never arrive made most of
    it: 66 % of the test runs' steps were spent by the 1 437 runs that failed, most of
    them going the full 1 200 steps, under noise still moving, at an error they no
    longer improved on. Three cuts bring it under 45 minutes:

    * the no-progress rule :data:`PATIENCE` (``asap.LoopSettings(patience=...)``): a run
      ends, failed, once for :data:`PATIENCE` steps (10 s) it has neither been within the
      tolerance nor improved on its best error by :data:`PATIENCE_DROP`. It is part of
      the scoring from now on: "arrived" means within 1 mm for 2 s, within 120 s, with
      no 10 s stretch of no progress on the way. Its window was chosen on the tuning
      tasks (never the test tasks): run to the full budget with the first amendment's
      gains, a 100-step window cut 47 % of their steps and ended 11 of their 220
      arrivals early; 150 and 200 steps cut 39 % and 32 % and ended 10 and 8. The
      deployed controller's prediction keeps its own loop (:func:`prediction_loop`);
    * :data:`TEST_TASKS` test tasks per rod, the first of the same test suite;
    * Yu et al.'s shapes run with ASAP and the oracle only (:data:`EXTERNAL_CONTROLLERS`),
      so that they need no prediction: in the first amendment's run the deployed
      controller's prediction on them cost 17.6 core-minutes, and no run on them arrived.
"""

from __future__ import annotations

from dataclasses import replace

from .protocol import CONTROLLERS
from .tasks import PLANTS, SETTINGS, Settings

__all__ = [
    "ALPHA",
    "CONTROLLERS_V2",
    "DECLARED_SETTINGS",
    "DEPLOYED",
    "DEPLOYED_PARTS",
    "EQUAL_GRIDS",
    "EXTERNAL_CONDITIONS",
    "EXTERNAL_CONTROLLERS",
    "EXTERNAL_FIRST_ID",
    "EXTERNAL_STEPS",
    "MARGIN",
    "PATIENCE",
    "PATIENCE_DROP",
    "PRIMARY",
    "PRIMARY_CONDITIONS",
    "RUN_CONDITIONS",
    "RUN_CONTROLLERS",
    "SETTLE_STEPS",
    "SWEEP",
    "TEST_TASKS",
    "TUNING_EVALUATIONS",
    "TUNING_TASKS",
    "tuning_evaluations",
]

#: Consecutive control steps within the tolerance that make an arrival (2 s at dt = 0.1 s).
SETTLE_STEPS = 20
#: Tolerances [m] watched besides the benchmark's 1 mm: two and three times the noise's
#: standard deviation (1 mm).
SWEEP = (0.002, 0.003)
#: The deployed controller's name in the benchmark: ASAP where the offline prediction says it
#: arrives, adaptive ASAP otherwise.
DEPLOYED = "asap-deployed"
#: The controllers of the second benchmark, in the order it reports them.
CONTROLLERS_V2 = (*CONTROLLERS, "broyden-safe", DEPLOYED)
#: Non-inferiority margin: a success rate at most this much (a fraction) below the reference's.
MARGIN = 0.05
#: Family-wise error rate of the primary family (Holm).
ALPHA = 0.05
#: The sensing conditions of the primary tests (delay is secondary).
PRIMARY_CONDITIONS = ("clean", "noise")
#: Grid values each controller is tuned over (the sum over its parameters).
TUNING_EVALUATIONS = 9
#: The tuning grids of the second benchmark: every controller :data:`TUNING_EVALUATIONS`
#: values in all; the deployed controller is tuned as its two parts are (it has no grid).
EQUAL_GRIDS: dict[str, dict[str, tuple]] = {
    "asap": {"gain": (0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0)},
    "arap-rest": {"gain": (0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0)},
    "asap-adaptive": {
        "gain": (0.5, 1.0, 2.0),
        "alpha": (0.2, 0.5, 1.0),
        "min_step": (0.002, 0.01, 0.03),
    },
    "dr": {"gain": (0.5, 1.0, 2.0), "k": (0.5, 1.0, 2.0, 5.0, 10.0, 20.0)},
    "broyden": {"gain": (0.5, 1.0, 2.0), "alpha": (0.05, 0.1, 0.2, 0.3, 0.6, 1.0)},
    "arap": {"gain": (0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0)},
    "oracle": {"gain": (0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0)},
    "broyden-safe": {
        "gain": (0.5, 1.0, 2.0),
        "alpha": (0.2, 0.5, 1.0),
        "min_step": (0.002, 0.01, 0.03),
    },
}

#: The primary family: ``(plant, condition, kind, a, b)``, ``kind`` "difference" (exact
#: McNemar, two-sided) or "non-inferiority" (a not worse than b by more than :data:`MARGIN`).
PRIMARY: tuple[tuple[str, str, str, str, str], ...] = tuple(
    [
        (plant, cond, "difference", DEPLOYED, "asap")
        for plant in PLANTS
        for cond in PRIMARY_CONDITIONS
    ]
    + [
        (plant, cond, "non-inferiority", DEPLOYED, ref)
        for plant in PLANTS
        for cond in PRIMARY_CONDITIONS
        for ref in ("asap-adaptive", "broyden-safe", "oracle")
    ]
    + [
        (plant, cond, "difference", "asap-adaptive", "broyden-safe")
        for plant in PLANTS
        for cond in PRIMARY_CONDITIONS
    ]
)


def tuning_evaluations(grids: dict[str, dict[str, tuple]]) -> dict[str, int]:
    """The number of grid values each controller is tuned over.

    Tuning is one parameter at a time (:func:`asapbook.benchmark.tune`), so a
    controller's tuning runs are this number times the tuning tasks times the
    tuning conditions.

    Parameters
    ----------
    grids : dict
        Controller name to its grid (parameter name to the values tried).

    Returns
    -------
    dict
        Controller name to the sum of its grids' lengths.
    """
    return {name: sum(len(values) for values in grid.values()) for name, grid in grids.items()}


# ---------------------------------------------------------------------------------------
# How the declared benchmark is run (none of these changes a choice above)
# ---------------------------------------------------------------------------------------

#: The deployed controller's two parts: the controller it deploys where the offline
#: prediction says the offline law arrives, and the one it deploys wherever it does not.
#: Each part keeps its own tuned parameters.
DEPLOYED_PARTS = ("asap", "asap-adaptive")
#: The no-progress rule of the second amendment: a run ends, failed, after this many steps
#: (10 s) neither within the tolerance nor better than its best by :data:`PATIENCE_DROP`.
PATIENCE = 100
#: The relative improvement on a run's best error that counts as progress.
PATIENCE_DROP = 0.05
#: The benchmark's settings with the declared arrival rule, tolerance sweep and no-progress
#: rule: the rods and the robot of the first benchmark, ``settle`` = :data:`SETTLE_STEPS`,
#: ``sweep`` = :data:`SWEEP`, ``patience`` = :data:`PATIENCE`.
DECLARED_SETTINGS: Settings = replace(
    SETTINGS,
    loop=SETTINGS.loop.replace(
        settle=SETTLE_STEPS, sweep=SWEEP, patience=PATIENCE, patience_drop=PATIENCE_DROP
    ),
)
#: The id of the first of Yu et al.'s tasks on a rod (task ``k`` has id ``EXTERNAL_FIRST_ID + k``),
#: above every id of the generated test suite, so that no two test tasks of a rod share one.
EXTERNAL_FIRST_ID = 1000

# ---------------------------------------------------------------------------------------
# What is run: the amendment for cost (see the module's docstring)
# ---------------------------------------------------------------------------------------

#: The controllers the declared benchmark runs: those of the primary tests and both Broyden
#: variants, in the order of :data:`CONTROLLERS_V2`.
RUN_CONTROLLERS = ("asap", "asap-adaptive", "broyden", "oracle", "broyden-safe", DEPLOYED)
#: The sensing conditions of the test runs: those of the primary tests.
RUN_CONDITIONS = PRIMARY_CONDITIONS
#: Tuning tasks per rod (the first benchmark had 20).
TUNING_TASKS = 10
#: Test tasks per rod (the first of the test suite; the first benchmark had 200).
TEST_TASKS = 150
#: The controllers Yu et al.'s tasks are run with: the offline law and the oracle (first
#: declared: also adaptive ASAP and the deployed controller; cut for cost).
EXTERNAL_CONTROLLERS = ("asap", "oracle")
#: The sensing condition Yu et al.'s tasks are run under (first declared: clean and noise;
#: cut for cost).
EXTERNAL_CONDITIONS = ("clean",)
#: The step budget of the runs on Yu et al.'s tasks (the benchmark's first budget), which
#: the deployed controller's prediction on them gets too.
EXTERNAL_STEPS = 300
