"""The declared benchmark's analysis: outcomes task by task, one family of tests, the
tolerance sweep, and the first benchmark's verdicts set beside the second's.

Everything here reads stored runs (:func:`asapbook.benchmark.load_results`); nothing
runs a rod. The tests are those fixed in :mod:`asapbook.benchmark.declared` before the
runs (:data:`~asapbook.benchmark.declared.PRIMARY`, Holm over all of them at
:data:`~asapbook.benchmark.declared.ALPHA`); :data:`SECONDARY` lists the comparisons the
chapter adds, each labelled secondary and adjusted apart (:func:`asapbook.stats.declared_family`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from asapbook.stats import Comparison, FamilyRow, declared_family, wilson_interval

from .declared import ALPHA, DEPLOYED, MARGIN, PRIMARY, PRIMARY_CONDITIONS, SWEEP
from .results import paired_tests, success_at
from .tasks import FAMILIES, PLANTS, STEP_BUDGET, SUCCESS_TOL

__all__ = [
    "FIRST_PAIRS",
    "SECONDARY",
    "TOLERANCES",
    "comparisons",
    "deployed_goal",
    "ended_without_progress",
    "family_table",
    "outcomes",
    "rule_cost",
    "tolerance_sweep",
    "verdict_changes",
]

#: The tolerances [m] a run is judged at: the benchmark's own (1 mm, one noise standard
#: deviation) and the declared sweep (2 and 3 mm).
TOLERANCES = (SUCCESS_TOL, *SWEEP)
#: The first benchmark's comparisons that the second run repeats: ASAP against adaptive
#: ASAP, Broyden and the oracle, on every rod, clean and under noise (``(plant, condition,
#: a, b)``, the first benchmark's order).
FIRST_PAIRS: tuple[tuple[str, str, str, str], ...] = tuple(
    (plant, cond, "asap", other)
    for plant in PLANTS
    for cond in PRIMARY_CONDITIONS
    for other in ("asap-adaptive", "broyden", "oracle")
)
#: The chapter's secondary tests, ``(plant, condition, kind, a, b)`` as in
#: :data:`~asapbook.benchmark.declared.PRIMARY`: the first benchmark's pairs that were run
#: again (:data:`FIRST_PAIRS`), and the two Broyden variants against each other (the
#: safeguards' effect on the same start).
SECONDARY: tuple[tuple[str, str, str, str, str], ...] = tuple(
    [(plant, cond, "difference", a, b) for plant, cond, a, b in FIRST_PAIRS]
    + [
        (plant, cond, "difference", "broyden-safe", "broyden")
        for plant in PLANTS
        for cond in PRIMARY_CONDITIONS
    ]
)


def ended_without_progress(run: Mapping, budget: int = STEP_BUDGET) -> bool:
    """Whether the declared no-progress rule ended a stored run.

    Under :data:`asapbook.benchmark.declared.DECLARED_SETTINGS` a run ends in one of four
    ways: it arrives, the strain limit stops the robot (``blocked``), the no-progress
    rule stops it (``LoopSettings.patience``, an amendment of the declaration), or its
    budget runs out. The loop raises on divergence and has no stall detector, so a run
    that neither arrived nor was blocked and ended before its budget was ended by the
    rule.

    Parameters
    ----------
    run : mapping
        A stored run (``success``, ``blocked``, ``steps``).
    budget : int, optional
        The run's step budget (Yu et al.'s shapes have their own:
        :func:`asapbook.benchmark.run_budget`).

    Returns
    -------
    bool
    """
    return (not run["success"]) and (not run["blocked"]) and run["steps"] < budget


def rule_cost(
    results: Iterable[Mapping],
    before: Mapping,
    chosen: Mapping[str, Mapping[str, Mapping[str, float]]],
    budget: int = STEP_BUDGET,
) -> list[dict]:
    """What the no-progress rule cost: the same tasks run before it, group by group.

    ``before`` holds the outcome and the steps of runs made with the same settings but
    for the rule (``LoopSettings.patience``). Where a controller was tuned to the same
    parameters in both, a run with the rule is the run without it cut where the rule
    stopped it (the loop, the seed and the parameters are the same), so every arrival
    with the rule is an arrival without it, at the same step; an arrival without the
    rule that the rule stopped is an arrival it cost. The comparison counts both, and
    any run that breaks this (``broken``, which should be 0).

    Parameters
    ----------
    results : iterable of mapping
        Stored runs with the rule (:func:`asapbook.benchmark.load_results`).
    before : mapping
        ``{"fields": [...], "runs": [[...], ...], "chosen": {...}}``: the runs without
        the rule, as rows of ``plant, task, controller, condition, success, steps``,
        and the parameters they were tuned to.
    chosen : mapping
        The parameters tuned with the rule, by plant and controller.
    budget : int, optional
        The runs' step budget.

    Returns
    -------
    list of dict
        One per ``(plant, controller, condition)`` of ``before``: ``plant``,
        ``controller``, ``condition``, ``tasks`` (compared), ``same_params``,
        ``arrived_before``, ``arrived``, ``lost`` (arrivals the rule stopped; None
        where the parameters differ), ``stopped`` (runs the rule ended) and ``broken``.

    Raises
    ------
    ValueError
        If ``before`` does not have the fields named above, or a run of ``before`` has
        no counterpart among ``results``.
    """
    want = ["plant", "task", "controller", "condition", "success", "steps"]
    if not isinstance(before, Mapping) or list(before.get("fields", [])) != want:
        raise ValueError(f"before must list its runs' fields as {want}")
    index = {(r["plant"], r["task"], r["controller"], r["condition"]): r for r in results}
    groups: dict[tuple, dict] = {}
    for plant, task, controller, condition, success, steps in before["runs"]:
        now = index.get((plant, task, controller, condition))
        if now is None:
            raise ValueError(
                f"the run of {controller} on {plant} task {task} ({condition}) before the rule "
                "has no counterpart with it"
            )
        same = dict(before["chosen"][plant][controller]) == dict(chosen[plant][controller])
        g = groups.setdefault(
            (plant, controller, condition),
            {"plant": plant, "controller": controller, "condition": condition, "tasks": 0,
             "same_params": same, "arrived_before": 0, "arrived": 0, "lost": 0, "stopped": 0,
             "broken": 0},
        )  # fmt: skip
        stopped = ended_without_progress(now, budget)
        g["tasks"] += 1
        g["arrived_before"] += bool(success)
        g["arrived"] += bool(now["success"])
        g["stopped"] += stopped
        if same:
            g["lost"] += bool(success) and stopped
            cut_short = stopped and now["steps"] <= steps
            g["broken"] += not (
                (now["success"] and success and now["steps"] == steps)
                or cut_short
                or (not now["success"] and not success and now["steps"] == steps)
            )
    rows = list(groups.values())
    for g in rows:
        if not g["same_params"]:
            g["lost"] = None
    return rows


def outcomes(
    results: Iterable[Mapping],
    plant: str,
    controller: str,
    condition: str,
    budget: int = STEP_BUDGET,
    tol: float | None = None,
    families: Sequence[str] = FAMILIES,
) -> tuple[np.ndarray, np.ndarray]:
    """Success of one controller on a rod's tasks under one condition, task by task.

    A success is an arrival within ``budget`` steps (:func:`asapbook.benchmark.success_at`:
    under the declared rule, the true error within the tolerance on
    ``asapbook.benchmark.declared.SETTLE_STEPS`` consecutive steps, completed by step
    ``budget``), judged at the run's tolerance or at ``tol`` of its sweep.

    Parameters
    ----------
    results : iterable of mapping
        Stored runs.
    plant, controller, condition : str
        Which runs.
    budget : int, optional
        The step budget (default the full 1200).
    tol : float, optional
        A tolerance of the runs' sweep (default: their own, 1 mm).
    families : sequence of str, optional
        The task families counted (default the generated suite's; Yu et al.'s shapes are
        ``("yu2023",)``).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The task ids in increasing order, and a success indicator per task.

    Raises
    ------
    ValueError
        If no run matches, or a task is run twice.
    """
    rows = [
        r
        for r in results
        if r["plant"] == plant
        and r["controller"] == controller
        and r["condition"] == condition
        and r["family"] in families
    ]
    if not rows:
        raise ValueError(f"no run of {controller} on the {plant} rod under {condition}")
    rows.sort(key=lambda r: r["task"])
    ids = np.array([r["task"] for r in rows])
    if len(set(ids.tolist())) != len(ids):
        raise ValueError(f"a task of {controller} on the {plant} rod under {condition} ran twice")
    return ids, np.array([success_at(r, budget, tol) for r in rows], dtype=bool)


def comparisons(
    results: Sequence[Mapping],
    tests: Sequence[tuple[str, str, str, str, str]],
    kind: str = "primary",
    budget: int = STEP_BUDGET,
    margin: float = MARGIN,
    names: Mapping[str, str] | None = None,
) -> list[Comparison]:
    """The paired comparisons of a list of tests, each on the tasks both controllers ran.

    Parameters
    ----------
    results : sequence of mapping
        Stored runs.
    tests : sequence of tuple
        ``(plant, condition, kind, a, b)``: ``kind`` ``"difference"`` (exact McNemar) or
        ``"non-inferiority"`` (``a`` not worse than ``b`` by more than ``margin``), as in
        ``asapbook.benchmark.declared.PRIMARY``.
    kind : str, optional
        ``"primary"`` or ``"secondary"``.
    budget : int, optional
        The step budget of a success.
    margin : float, optional
        The non-inferiority margin (default the declared one).
    names : mapping, optional
        Controller names to the words of the verdicts and labels.

    Returns
    -------
    list of asapbook.stats.Comparison
        Labelled ``"<plant>, <condition>: <a> vs <b>"`` (``"... not worse than ..."`` for a
        non-inferiority test).

    Raises
    ------
    ValueError
        If the two controllers of a test were not run on the same tasks, or a test's kind
        is unknown.
    """
    names = dict(names or {})
    out = []
    for plant, cond, what, a, b in tests:
        ids_a, x = outcomes(results, plant, a, cond, budget)
        ids_b, y = outcomes(results, plant, b, cond, budget)
        if not np.array_equal(ids_a, ids_b):
            raise ValueError(f"{a} and {b} were not run on the same {plant} tasks under {cond}")
        na, nb = names.get(a, a), names.get(b, b)
        if what == "difference":
            label, m = f"{plant}, {cond}: {na} vs {nb}", None
        elif what == "non-inferiority":
            label, m = f"{plant}, {cond}: {na} not worse than {nb}", margin
        else:
            raise ValueError(f"unknown test kind {what!r}: 'difference' or 'non-inferiority'")
        out.append(Comparison(label, tuple(x), tuple(y), kind=kind, margin=m, names=(na, nb)))
    return out


def family_table(
    results: Sequence[Mapping],
    secondary: Sequence[tuple[str, str, str, str, str]] = SECONDARY,
    budget: int = STEP_BUDGET,
    names: Mapping[str, str] | None = None,
) -> list[FamilyRow]:
    """The declared primary family and the chapter's secondary tests, Holm-adjusted apart.

    :data:`asapbook.benchmark.declared.PRIMARY` (30 tests) at
    :data:`asapbook.benchmark.declared.ALPHA`, with pairs whose outcomes agree on every
    task counted once or left out (:func:`asapbook.stats.declared_family`), then
    ``secondary`` on their own.

    Parameters
    ----------
    results : sequence of mapping
        The declared benchmark's stored runs.
    secondary : sequence of tuple, optional
        The secondary tests (default :data:`SECONDARY`).
    budget : int, optional
        The step budget of a success.
    names : mapping, optional
        Controller names to words.

    Returns
    -------
    list of asapbook.stats.FamilyRow
        The primary rows in the declared order, then the secondary ones.
    """
    comps = comparisons(results, PRIMARY, "primary", budget, names=names)
    comps += comparisons(results, secondary, "secondary", budget, names=names)
    return declared_family(comps, alpha=ALPHA)


def deployed_goal(
    rows: Sequence[FamilyRow], names: Mapping[str, str] | None = None
) -> dict[tuple[str, str], dict]:
    """Whether the deployed controller met its goal, per rod and condition.

    The goal (issue of the benchmark's second run): success not significantly below any
    other controller's, and above ASAP's alone. It is judged on the primary family: the
    deployed controller significantly better than ASAP (exact McNemar after Holm), and
    non-inferior (margin :data:`asapbook.benchmark.declared.MARGIN`) to adaptive ASAP,
    the guarded Broyden and the oracle.

    Parameters
    ----------
    rows : sequence of FamilyRow
        :func:`family_table`'s rows (made with the same ``names``).
    names : mapping, optional
        Controller names to words, as given to :func:`family_table`.

    Returns
    -------
    dict
        ``(plant, condition)`` to ``{"above_asap": bool, "non_inferior": {reference:
        bool}, "met": bool}``.
    """
    names = dict(names or {})
    by_label = {r.label: r for r in rows if r.kind == "primary"}
    word = names.get(DEPLOYED, DEPLOYED)
    out = {}
    for plant, cond, what, a, b in PRIMARY:
        if a != DEPLOYED:
            continue
        g = out.setdefault((plant, cond), {"above_asap": False, "non_inferior": {}})
        nb = names.get(b, b)
        if what == "difference":
            row = by_label[f"{plant}, {cond}: {word} vs {nb}"]
            g["above_asap"] = row.verdict == f"{word} succeeds more"
        else:
            row = by_label[f"{plant}, {cond}: {word} not worse than {nb}"]
            g["non_inferior"][b] = row.verdict == f"{word} non-inferior to {nb}"
    for g in out.values():
        g["met"] = g["above_asap"] and all(g["non_inferior"].values())
    return out


def tolerance_sweep(
    results: Sequence[Mapping],
    plant: str,
    controller: str,
    condition: str,
    budget: int = STEP_BUDGET,
) -> list[dict]:
    """Success at each tolerance of :data:`TOLERANCES`, with 95 % Wilson intervals.

    Parameters
    ----------
    results : sequence of mapping
        The declared benchmark's stored runs (they record when each tolerance of the
        sweep settled).
    plant, controller, condition : str
        Which runs.
    budget : int, optional
        The step budget.

    Returns
    -------
    list of dict
        ``{"tol", "successes", "n", "rate", "lo", "hi"}`` per tolerance, in increasing order.
    """
    out = []
    for tol in TOLERANCES:
        _, ok = outcomes(
            results, plant, controller, condition, budget, None if tol == SUCCESS_TOL else tol
        )
        k, n = int(ok.sum()), len(ok)
        lo, hi = wilson_interval(k, n)
        out.append({"tol": tol, "successes": k, "n": n, "rate": k / n, "lo": lo, "hi": hi})
    return out


def verdict_changes(
    first: Sequence[Mapping],
    first_family: Sequence[tuple[str, str, str, str]],
    rows: Sequence[FamilyRow],
    first_chosen: Mapping[str, Mapping[str, Mapping]],
    second_chosen: Mapping[str, Mapping[str, Mapping]],
    pairs: Sequence[tuple[str, str, str, str]] = FIRST_PAIRS,
    names: Mapping[str, str] | None = None,
    budget: int = STEP_BUDGET,
) -> list[dict]:
    """The first benchmark's verdicts on :data:`FIRST_PAIRS` beside the second's.

    The first verdict is the first benchmark's: success at the first step within 1 mm,
    exact McNemar, Holm over its whole family ``first_family`` (as its chapter
    reported it). The second is the declared run's secondary test of the same pair
    (settled scoring, Holm over the secondary tests). Where both controllers of a pair
    were tuned to the same parameters in the two runs, each second run is the first run
    continued past its first crossing (same task, loop, seed and parameters), so a
    change is the scoring's alone; otherwise the tuning differs too.

    Parameters
    ----------
    first : sequence of mapping
        The first benchmark's runs.
    first_family : sequence of tuple
        Its family ``(plant, condition, a, b)`` (Holm over all of it).
    rows : sequence of FamilyRow
        :func:`family_table`'s rows of the second run (made with the same ``names``).
    first_chosen, second_chosen : mapping
        The two runs' tuned parameters (``chosen[plant][controller]``).
    pairs : sequence of tuple, optional
        The pairs to set side by side (default :data:`FIRST_PAIRS`).
    names : mapping, optional
        Controller names to words, as given to :func:`family_table`.
    budget : int, optional
        The step budget of a success.

    Returns
    -------
    list of dict
        Per pair: ``plant``, ``condition``, ``a``, ``b``, ``first`` and ``second`` (the
        verdicts: the controller that succeeds more, or ``"no detectable difference"``),
        ``first_p``, ``second_p`` (Holm p), ``first_rates``, ``second_rates`` ((a, b)),
        ``same_params`` (bool) and ``changed`` (bool).

    Raises
    ------
    ValueError
        If a pair is not in ``first_family`` or has no secondary row.
    """
    names = dict(names or {})
    old = {
        (t["plant"], t["condition"], t["a"], t["b"]): t
        for t in paired_tests(first, first_family, budget=budget)
    }
    new = {r.label: r for r in rows if r.kind == "secondary"}
    out = []
    for plant, cond, a, b in pairs:
        if (plant, cond, a, b) not in old:
            raise ValueError(f"the first family has no test {plant}, {cond}: {a} vs {b}")
        t = old[plant, cond, a, b]
        na, nb = names.get(a, a), names.get(b, b)
        label = f"{plant}, {cond}: {na} vs {nb}"
        if label not in new:
            raise ValueError(f"no secondary test {label!r} in the second run's rows")
        r = new[label]
        if r.verdict == f"{na} succeeds more":
            second = a
        elif r.verdict == f"{nb} succeeds more":
            second = b
        else:
            second = "no detectable difference"
        same = all(dict(first_chosen[plant][c]) == dict(second_chosen[plant][c]) for c in (a, b))
        out.append(
            {
                "plant": plant, "condition": cond, "a": a, "b": b,
                "first": t["verdict"], "second": second,
                "first_p": t["p_holm"], "second_p": r.holm_p,
                "first_rates": (t["rate_a"], t["rate_b"]),
                "second_rates": (r.rate_a, r.rate_b),
                "same_params": same, "changed": t["verdict"] != second,
            }
        )  # fmt: skip
    return out
