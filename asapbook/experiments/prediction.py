"""The offline predictor (:func:`asap.predict`) checked where users' tasks are.

Two sources of tasks, each with a development part (where the predictor was
shaped) and a test part (scored once, after :data:`GOALS` were fixed):

* the **benchmark's tasks** (chapter 12) on its three rods, the ARAP rod, the
  elastic rod and MuJoCo's rod, both laws, straight and curved rests: the
  outcome predicted is that of the offline ASAP law, clean, at the benchmark's
  tuned gain and budget (:data:`asapbook.benchmark.STEP_BUDGET`); development: the 20
  tuning tasks per rod (their outcomes are run here); test: the 200 test tasks per
  rod (their outcomes are the stored runs);
* the **cases of chapter 9** (:mod:`asapbook.experiments.validity_map`): ends,
  clamp, interior grips and rings with position and pose grippers, on the ARAP
  and the elastic rod (the elastic rod under its weight gives the same outcome on
  every case, so it is not a rod of its own here); development: the first and
  second draws; test: the third.

The predictor gets the **nominal** rest shape (the arc of the task, not its
micrometre of imperfection; a ring's circle), the rig, the servoed nodes, the
targets and the gain. Its model rod is :class:`asap.ModelRod`'s default, a nearly
inextensible elastic rod (``EA L^2 / EI = 1e6``): another class than the ARAP rod
and MuJoCo's rod, another stiffness than the elastic rod (``4e5``). It never sees
the rod it is scored on.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

import asap
from asap.geometry import arc_rod, ring_rod, straight_rod
from asap.plants import PlantError
from asapbook import benchmark as B
from asapbook import stats

from . import validity_map as V

__all__ = [
    "GOALS",
    "LOOP_CONFIRMS",
    "benchmark_job",
    "goal_verdicts",
    "metrics",
    "nominal_rest",
    "plant_criterion",
    "reason_counts",
    "validity_job",
]

#: The goals, fixed before the test runs were made: on every rod, agreement of the
#: prediction with the loop of at least 90 % and significantly better than "always
#: arrives" (exact McNemar, Holm over the rods, 5 %); for each law, balanced accuracy of
#: at least 0.85.
GOALS = {"agreement": 0.90, "balanced_accuracy": 0.85, "alpha": 0.05}


def nominal_rest(source: str, spec) -> np.ndarray:
    """The nominal rest shape of a task: a benchmark task's arc, or a case's straight rod or
    circle, without the imperfection the rod itself has."""
    if source == "benchmark":
        s = B.SETTINGS
        return arc_rod(s.n, s.length, spec.curvature)
    setup = V.SETUPS[spec.setup]
    if setup.closed:
        return ring_rod(V.N, radius=V.LENGTH / (2 * np.pi))
    return straight_rod(V.N, V.LENGTH)


def _prediction_fields(p: asap.Prediction, seconds: float) -> dict:
    return {
        "predicted": p.arrives,
        "reason": p.reason,
        "score": p.score,
        "predicted_steps": p.steps,
        "predicted_error": p.final_error,
        "predicted_stretch": p.max_stretch,
        "side": p.side,
        "end_rate": p.end_rate,
        "predict_time_s": seconds,
    }


def benchmark_job(job: tuple) -> dict:
    """Predict one benchmark task, and (for a tuning task) run its loop on the rod.

    ``job = (plant, task as a dict, gain, stored outcome or None)``; a stored outcome is
    the stored clean ASAP run (a test task), None makes the run here (a tuning task).
    """
    plant_kind, task_d, gain, stored = job
    task = B.Task(**task_d)
    started = time.process_time()
    p = asap.predict(
        nominal_rest("benchmark", task), task.rig, task.servoed, task.targets,
        gain=gain, settings=B.SETTINGS.loop,
    )  # fmt: skip
    seconds = time.process_time() - started
    if stored is None:
        r = B.run_one(task, "asap", "clean", B.SETTINGS, params={"gain": gain})
        stored = {"success": r.success, "steps": r.steps, "final_error": r.final_error,
                  "blocked": r.blocked}  # fmt: skip
    return {
        "source": "benchmark",
        "plant": plant_kind,
        "id": task.id,
        "split": task.split,
        "family": task.family,
        "law": task.rig.law,
        "curvature": task.curvature,
        "servoed": len(task.servoed),
        "arrived": bool(stored["success"]),
        "steps": int(stored["steps"]),
        "final_error": float(stored["final_error"]),
        "blocked": bool(stored["blocked"]),
        "plant_criterion": plant_criterion(plant_kind, task, gain),
        **_prediction_fields(p, seconds),
    }


def plant_criterion(plant_kind: str, task: B.Task, gain: float) -> bool | None:
    """Chapter 9's criterion on the rod itself (an oracle: it runs the rod it is scored on):
    with position grippers and fewer features than gripper coordinates, the plant-based
    slice (:func:`asap.validity.slice_path`) arrives; otherwise the rates at the gripper
    state that made the targets are positive. None if the rod does not settle."""
    rest = task.rest(B.SETTINGS)
    rig = task.rig
    ctrl = asap.ShapeController(rest, task.servoed, rig, gain=gain)
    plant = B.make_plant(plant_kind, rest, task.constrained, B.SETTINGS)
    loop = B.SETTINGS.loop
    try:
        if rig.law == 11 and 2 * len(task.servoed) < rig.state_size:
            rig.settle(plant, rig.state(rest), rest[list(rig.anchored)], ctrl.grip_lengths)
            rep = asap.validity.slice_path(plant, ctrl, np.asarray(task.targets))
            return rep.arrives(loop.max_strain, loop.tol)
        anchors = rest[list(rig.anchored)]
        start = rig.state(rest)
        for w in task.waypoints:  # the drive that made the targets, leg by leg
            goal = np.asarray(w, dtype=float)
            for s in np.linspace(0.0, 1.0, 6)[1:]:
                rig.settle(plant, (1 - s) * start + s * goal, anchors, ctrl.grip_lengths)
            start = goal
        Jp = asap.validity.plant_jacobian(plant, ctrl, start if rig.law == 13 else None)
        Jm = ctrl.jacobian(start if rig.law == 13 else None, plant.shape[list(task.servoed)])
        return bool(asap.convergence_rates(Jp, Jm, gain).real.min() > 0)
    except (PlantError, np.linalg.LinAlgError):
        return None


def validity_job(job: tuple) -> dict:
    """Predict one case of chapter 9 (``job = (stored case row, draw)``)."""
    row, draw = job
    case = V.Case(row["id"], row["setup"], tuple(row["servoed"]), row["u"], row["v"])
    cell = V.map_cell(row["plant"], case.setup, case.servoed, case.u, case.v)
    setup = V.SETUPS[case.setup]
    started = time.process_time()
    p = asap.predict(
        nominal_rest("validity", case), setup.rig, list(case.servoed), cell["targets"],
        settings=V.LOOP,
    )  # fmt: skip
    seconds = time.process_time() - started
    return {
        "source": "validity",
        "plant": row["plant"],
        "id": row["id"],
        "split": draw,
        "family": case.setup,
        "law": setup.rig.law,
        "curvature": 0.0,
        "servoed": len(case.servoed),
        "arrived": bool(row["converged"]),
        "steps": int(row["steps"]),
        "final_error": float(row["final_error"]),
        "blocked": bool(row["blocked"]),
        "plant_criterion": bool(V.predicts_on_slice(row)),
        **_prediction_fields(p, seconds),
    }


def _auc(scores: Sequence[float], positive: Sequence[bool]) -> float:
    """Area under the ROC curve of ``scores`` for ``positive``: the Mann-Whitney probability
    that an arrival scores above a failure (ties count one half); NaN without both."""
    s = np.asarray(scores, dtype=float)
    y = np.asarray(positive, dtype=bool)
    pos, neg = s[y], s[~y]
    if not pos.size or not neg.size:
        return float("nan")
    greater = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return float(greater / (pos.size * neg.size))


def metrics(rows: Sequence[dict]) -> dict:
    """Agreement of the predictions with the loops, and the paired tests against the baselines.

    An undecided prediction counts as a miss in the agreement (it decided nothing);
    ``undecided`` says how many there were.

    Returns
    -------
    dict
        ``n``, ``agree`` and its 95 % Wilson interval, sensitivity (arrivals predicted
        among the loops that arrived), specificity (failures predicted among those that
        did not), balanced accuracy, the ROC AUC of the score, the agreement of "always
        arrives" and of the plant criterion, and the exact McNemar p-values of the
        prediction against each (on the same tasks; the plant criterion where it is
        defined).
    """
    rows = list(rows)
    n = len(rows)
    truth = np.array([r["arrived"] for r in rows], dtype=bool)
    pred = np.array([r["predicted"] is True for r in rows], dtype=bool)
    decided = np.array([r["predicted"] is not None for r in rows], dtype=bool)
    hit = (pred == truth) & decided
    always = truth.copy()
    crit_rows = [i for i, r in enumerate(rows) if r["plant_criterion"] is not None]
    crit = np.array([rows[i]["plant_criterion"] == rows[i]["arrived"] for i in crit_rows])
    sens = float(hit[truth].mean()) if truth.any() else float("nan")
    spec = float(hit[~truth].mean()) if (~truth).any() else float("nan")
    lo, hi = stats.wilson_interval(int(hit.sum()), n) if n else (float("nan"),) * 2
    return {
        "n": n,
        "arrived": int(truth.sum()),
        "agree": int(hit.sum()),
        "agreement": float(hit.mean()) if n else float("nan"),
        "agreement_ci": (lo, hi),
        "sensitivity": sens,
        "specificity": spec,
        "balanced_accuracy": 0.5 * (sens + spec),
        "auc": _auc([r["score"] for r in rows], truth),
        "undecided": int((~decided).sum()),
        "always_agree": int(always.sum()),
        "vs_always": stats.mcnemar(hit, always) if n else None,
        "criterion_n": len(crit_rows),
        "criterion_agree": int(crit.sum()),
        "vs_criterion": stats.mcnemar(hit[crit_rows], crit) if crit_rows else None,
    }


def goal_verdicts(rows: Sequence[dict]) -> dict:
    """The goals of :data:`GOALS` judged on ``rows`` (the test part).

    Per rod (both sources pooled): the metrics, the one-sided exact test that the
    agreement exceeds 90 % (:func:`asapbook.stats.above`), and the McNemar test against
    "always arrives" with Holm's correction over the rods; the rod meets the goal when its
    agreement is at least 90 % and the prediction agrees on more tasks than "always
    arrives" with a Holm-adjusted p below ``GOALS["alpha"]``. Per law: the balanced
    accuracy against ``GOALS["balanced_accuracy"]``.

    Returns
    -------
    dict
        ``{"rods": {plant: {...}}, "laws": {law: {...}}, "met": bool}``.
    """
    plants = sorted({r["plant"] for r in rows}, key=["arap", "elastic", "mujoco"].index)
    rods = {p: metrics([r for r in rows if r["plant"] == p]) for p in plants}
    adjusted = stats.holm([m["vs_always"]["p"] for m in rods.values()])
    for m, adj in zip(rods.values(), adjusted):
        m["p_above_goal"] = stats.above(m["agree"], m["n"], GOALS["agreement"])
        m["p_vs_always_holm"] = float(adj)
        better = m["vs_always"]["b10"] > m["vs_always"]["b01"] and adj < GOALS["alpha"]
        m["met"] = bool(m["agreement"] >= GOALS["agreement"] and better)
    laws = {}
    for law in sorted({r["law"] for r in rows}):
        m = metrics([r for r in rows if r["law"] == law])
        m["met"] = bool(m["balanced_accuracy"] >= GOALS["balanced_accuracy"])
        laws[law] = m
    met = all(m["met"] for m in rods.values()) and all(m["met"] for m in laws.values())
    return {"rods": rods, "laws": laws, "met": met}


#: For each reason a prediction gives, the loop outcomes on the rod that bear it out: a
#: predicted arrival by an arrival; the strain limit by a robot it stopped; a stall, slowness,
#: the other branch or instability by a loop that did not arrive and was not stopped.
LOOP_CONFIRMS = {
    "arrives": lambda r: r["arrived"],
    "strain": lambda r: r["blocked"],
    "stalls": lambda r: not r["arrived"] and not r["blocked"],
    "slow": lambda r: not r["arrived"] and not r["blocked"],
    "branch": lambda r: not r["arrived"] and not r["blocked"],
    "unstable": lambda r: not r["arrived"] and not r["blocked"],
}


def reason_counts(rows: Sequence[dict]) -> list[dict]:
    """How often each reason is given, how often the loop bears it out
    (:data:`LOOP_CONFIRMS`), and how often it is given on tasks where prediction and loop
    agree on the outcome (a reason that comes with most agreements distinguishes nothing)."""
    agreed = [
        r for r in rows if (r["predicted"] is True) == r["arrived"] and r["predicted"] is not None
    ]
    out = []
    for reason in asap.prediction.REASONS:
        given = [r for r in rows if r["reason"] == reason]
        confirm = LOOP_CONFIRMS.get(reason)
        out.append(
            {
                "reason": reason,
                "given": len(given),
                "confirmed": sum(bool(confirm(r)) for r in given) if confirm else 0,
                "of_agreements": sum(r["reason"] == reason for r in agreed) / max(len(agreed), 1),
            }
        )
    return out
