"""The second benchmark's declared analysis is complete and consistent with the code."""

from __future__ import annotations

import math

import asap
from asapbook import benchmark as B
from asapbook.benchmark import declared as D
from asapbook.benchmark.protocol import CONDITIONS, GRIDS


def test_every_controller_but_the_deployed_one_is_a_library_controller_with_an_equal_grid():
    assert D.CONTROLLERS_V2[: len(B.CONTROLLERS)] == B.CONTROLLERS
    assert len(set(D.CONTROLLERS_V2)) == len(D.CONTROLLERS_V2) == 9
    tuned = [c for c in D.CONTROLLERS_V2 if c != D.DEPLOYED]
    assert set(tuned) <= set(asap.CONTROLLERS) and D.DEPLOYED not in asap.CONTROLLERS
    assert set(D.EQUAL_GRIDS) == set(tuned)
    counts = D.tuning_evaluations(D.EQUAL_GRIDS)
    assert set(counts.values()) == {D.TUNING_EVALUATIONS}
    # the first benchmark's grids were unequal: 3 to 9 values
    assert sorted(set(D.tuning_evaluations(GRIDS).values())) == [3, 6, 7, 9]


def test_the_equal_grids_tune_the_same_parameters_and_keep_the_old_values():
    for name, grid in D.EQUAL_GRIDS.items():
        assert list(grid) == list(GRIDS[name]), name  # same parameters, same order
        for param, values in grid.items():
            assert list(values) == sorted(set(values)) and all(v > 0 for v in values)
            assert set(GRIDS[name][param]) <= set(values), (name, param)


def test_the_settling_window_and_the_sweep_are_what_the_declaration_says():
    dt = B.SETTINGS.loop.dt
    assert math.isclose(D.SETTLE_STEPS * dt, 2.0)  # 2 s of control
    sigma = CONDITIONS["noise"]["noise"]
    assert B.SUCCESS_TOL == sigma  # 1 mm: one standard deviation of the noise
    assert all(math.isclose(t, m * sigma) for t, m in zip(D.SWEEP, (2, 3), strict=True))
    # the loop takes them
    loop = asap.LoopSettings(dt=dt, steps=10, tol=B.SUCCESS_TOL, settle=D.SETTLE_STEPS,
                             sweep=D.SWEEP)  # fmt: skip
    assert loop.settle == D.SETTLE_STEPS and tuple(loop.sweep) == D.SWEEP


def test_the_primary_family_is_thirty_distinct_valid_tests():
    assert len(D.PRIMARY) == len(set(D.PRIMARY)) == 30
    for plant, cond, kind, a, b in D.PRIMARY:
        assert plant in B.PLANTS and cond in D.PRIMARY_CONDITIONS and cond in CONDITIONS
        assert kind in ("difference", "non-inferiority")
        assert a in D.CONTROLLERS_V2 and b in D.CONTROLLERS_V2 and a != b
    kinds = [k for _, _, k, _, _ in D.PRIMARY]
    assert kinds.count("non-inferiority") == 18
    assert 0 < D.MARGIN < 0.2 and 0 < D.ALPHA < 0.1


def test_the_run_keeps_every_primary_test_and_both_broyden_variants():
    # the amendment for cost may drop secondary controllers and conditions, never a primary one
    named = {c for _, _, _, a, b in D.PRIMARY for c in (a, b)}
    assert named | {"broyden", "broyden-safe"} == set(D.RUN_CONTROLLERS)
    assert list(D.RUN_CONTROLLERS) == [c for c in D.CONTROLLERS_V2 if c in D.RUN_CONTROLLERS]
    assert D.RUN_CONDITIONS == D.PRIMARY_CONDITIONS
    assert {cond for _, cond, *_ in D.PRIMARY} == set(D.RUN_CONDITIONS)
    # Yu et al.'s runs: some of the run's controllers, the deployed one with its parts
    assert set(D.EXTERNAL_CONTROLLERS) <= set(D.RUN_CONTROLLERS)
    if D.DEPLOYED in D.EXTERNAL_CONTROLLERS:
        assert set(D.DEPLOYED_PARTS) <= set(D.EXTERNAL_CONTROLLERS)
    # the second amendment: no prediction is needed on Yu et al.'s shapes
    assert D.DEPLOYED not in D.EXTERNAL_CONTROLLERS
    assert set(D.EXTERNAL_CONDITIONS) <= set(D.RUN_CONDITIONS)
    assert D.EXTERNAL_STEPS in B.BUDGETS and D.EXTERNAL_STEPS <= D.DECLARED_SETTINGS.loop.steps
    assert 1 <= D.TUNING_TASKS <= 20
    # the no-progress rule is in the declared loop, and the test suite a prefix of the first's
    loop = D.DECLARED_SETTINGS.loop
    assert (loop.patience, loop.patience_drop) == (D.PATIENCE, D.PATIENCE_DROP)
    assert 1 < D.PATIENCE < loop.steps and 0 < D.PATIENCE_DROP < 1
    assert D.PATIENCE > D.SETTLE_STEPS  # a run at the tolerance settles before it is stopped
    assert 1 <= D.TEST_TASKS <= 200 and D.TEST_TASKS % len(B.FAMILIES) == 0
