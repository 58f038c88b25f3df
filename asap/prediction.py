"""Before the robot moves: whether the offline law will bring the servoed points to their targets.

:func:`predict` answers from what a user has before the first motion: the rest
shape, the grasp (the rig), the servoed nodes, their targets and the law's gain.
It never sees the rod the loop will run on. It builds a **model rod** from the
rest shape and nominal parameters (:class:`ModelRod`: by default the elastic rod
of :class:`asap.ElasticRod` at the library's nominal stiffness), runs the
offline law (11) or (13) on it in closed loop, offline, with the robot's own
limits (:class:`asap.LoopSettings`: speed limits, the force limit on stretching,
the step budget), and judges the run:

* the model's loop **arrives**: the rod is predicted to arrive, in about as many
  steps;
* it is **stopped by the strain limit**: the law's way to the targets pulls the
  grippers apart (with position grippers and more gripper coordinates than
  features the law keeps to the slice ``g0 + range(K J^+)`` of the grippers'
  states, which need not hold the state that made the targets);
* it **stalls** at an error floor (an under-actuated task whose targets the
  law's slice does not reach): the floor is the predicted final error;
* it is **unstable**: it diverges, ends farther from the targets than it
  started, or the local convergence rates of the law (:func:`asap.convergence_rates`
  with the law's own damped inverse) have a negative real part where it ends;
* it is **slow**: out of budget with positive rates, the error still falling;
* it ends on the **other branch**: position grippers that cannot flip a
  buckled rod to the side the targets are on;
* **undecided**: out of budget with a rate within :data:`RATE_TOL` of zero,
  whose sign round-off would decide.

``Prediction.score`` is a margin that can be thresholded (for an ROC curve):
positive for a predicted arrival, larger the fewer steps it needs; negative
for a predicted failure, more so the farther from the targets it ends.

:func:`choose_controller` turns the prediction into the controller a user would
deploy: the offline law where it is predicted to arrive, and the offline law with a
guarded Broyden correction (:class:`asap.AdaptiveASAP`) wherever it is not.

The model is not the rod: a real rod has other stiffness, other
discretisation, and a rest shape that is never exactly the nominal one. A
straight nominal rod pushed along its chord would buckle to a side chosen by
round-off; the model rod is instead bent by a micrometre, in its first
buckling mode, towards the side the targets are on (the side a rod must
buckle to for them to be reachable).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_nodes, as_points, as_rest
from .control import ShapeController, make_controller
from .geometry import rod_length
from .loop import LoopSettings, simulate
from .plants import EI, PlantError, make_plant
from .rig import Rig
from .validity import convergence_rates, plant_jacobian

__all__ = [
    "PREDICT_LOOP",
    "RATE_TOL",
    "REASONS",
    "ModelRod",
    "Prediction",
    "choose_controller",
    "predict",
    "toward_targets",
]

#: The reasons a prediction gives, in a fixed set (see the module docstring).
REASONS = ("arrives", "strain", "stalls", "unstable", "slow", "branch", "undecided")
#: A rate (the real part of an eigenvalue of ``J* K J^#``, relative to the largest
#: eigenvalue of the gain K) within this of zero is undecided: its sign is not the model's
#: to call.
RATE_TOL = 1e-3
#: The loop a prediction runs on its model rod unless told otherwise: the book's robot
#: (0.1 s period, 0.1 m/s, 0.5 rad/s, 1 mm, a 2 % strain limit), 1200 steps.
PREDICT_LOOP = LoopSettings(
    dt=0.1, steps=1200, tol=1e-3, max_speed=0.1, max_rate=0.5, max_strain=0.02
)
#: Steps over which a run that makes no progress is called stalled (the model's loop stops).
STALL_WINDOW = 50
#: The imperfection [m] that bends the model rod towards the targets' side.
SEED_AMPLITUDE = 1e-6
#: States along the model's path where the rates are evaluated (the last one included).
RATE_POINTS = 8
#: The options of the law that :func:`choose_controller` refuses: the prediction runs the law
#: without them (the robot's speed limits are the prediction's ``settings``).
_UNPREDICTED_LAW_OPTIONS = ("weights", "damping", "max_speed", "max_rate")
#: The default model rod's stretching over bending stiffness, ``EA L^2 / EI``: nearly
#: inextensible, as cables, wires and tubes are (1e5 to 1e7).
NOMINAL_STRETCH = 1e6


@dataclass(frozen=True)
class ModelRod:
    """The model of the rod a prediction runs on: a plant kind and its nominal parameters.

    Never the rod the loop will run on: it is built anew from the nominal rest
    shape by :func:`asap.plants.make_plant`.

    Parameters
    ----------
    kind : {"elastic", "arap", "asap", "mujoco"}
        The plant kind of :func:`asap.plants.make_plant`.
    params : dict, optional
        Its parameters (e.g. ``{"EA": 4e5, "EI": 1.0}`` for the elastic rod); by default
        the library's nominal ones, but for the elastic rod's stretching stiffness:
        ``EA = NOMINAL_STRETCH EI / L^2`` (L the rest length), a nearly inextensible rod.

    Examples
    --------
    >>> ModelRod("elastic", {"EA": 4e5}).kind
    'elastic'
    """

    kind: str = "elastic"
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from .plants import PLANTS

        if not isinstance(self.kind, str) or self.kind not in PLANTS:
            raise ValueError(f"unknown model kind {self.kind!r}: use one of {', '.join(PLANTS)}")
        if not isinstance(self.params, Mapping):
            raise ValueError(f"model params must be a mapping, got {type(self.params).__name__}")
        if "strict" in self.params:
            raise ValueError("a model rod is never strict: an unsettled solve is a prediction")
        object.__setattr__(self, "params", dict(self.params))

    def build(self, rest: NDArray[np.float64], rig: Rig):
        """The model rod for ``rest`` held by ``rig`` (reports unsettled solves, never raises)."""
        params = dict(self.params)
        if self.kind in ("elastic", "mujoco") and "EA" not in params:
            length = float(rod_length(rest, rig.closed))
            params["EA"] = NOMINAL_STRETCH * float(params.get("EI", EI)) / length**2
        if self.kind != "asap":  # the linear ASAP rod always settles
            params["strict"] = False
        return make_plant(self.kind, rest, rig, **params)


@dataclass(frozen=True)
class Prediction:
    """What :func:`predict` expects of the offline law on the rod.

    Attributes
    ----------
    arrives : bool or None
        Predicted arrival within the step budget (None: undecided).
    reason : str
        One of :data:`REASONS`.
    score : float
        A margin: positive for a predicted arrival (``log10`` of the budget over the
        predicted steps), negative for a predicted failure (minus ``log10`` of the final
        error over the tolerance, at least 0.01 below zero), 0 when undecided.
    final_error : float
        The error norm [m] the model's loop ends at: for a stalled task, the error floor.
    steps : int or None
        The predicted number of steps to arrive (None if it is not predicted to arrive).
    outcome : str
        The model loop's own outcome (:attr:`asap.Record.outcome`).
    states : numpy.ndarray
        ``(p, n_g, 2|3)`` the gripper states along the model's path where the rates
        were evaluated.
    rates : numpy.ndarray
        ``(p, r)`` the local convergence rates there (:func:`asap.convergence_rates`
        with the law's damped inverse).
    stretch : numpy.ndarray
        ``(K+1,)`` the model rod's length over its rest length at every step.
    errors : numpy.ndarray
        ``(K+1,)`` the model loop's error norm at every step [m].
    side : int
        The side an open model rod was bent to (:func:`toward_targets`): +1 the targets'
        side, -1 the other, where only that one arrived (the rod must buckle to it); 0 for
        a ring or a pose feature.
    """

    arrives: bool | None
    reason: str
    score: float
    final_error: float
    steps: int | None
    outcome: str
    states: NDArray[np.float64]
    rates: NDArray[np.complex128]
    stretch: NDArray[np.float64]
    errors: NDArray[np.float64]
    side: int = 1

    @property
    def end_rate(self) -> float:
        """The smallest real part of the rates where the model's loop ends."""
        return float(self.rates[-1].real.min()) if self.rates.size else float("nan")

    @property
    def max_stretch(self) -> float:
        """The longest the model rod gets on the way, over its rest length."""
        return float(self.stretch.max())


def toward_targets(
    rest: NDArray[np.float64],
    servoed: Sequence[int],
    targets: NDArray[np.float64],
    amplitude: float = SEED_AMPLITUDE,
) -> NDArray[np.float64]:
    """The rest shape bent by ``amplitude`` [m] in its first buckling mode, towards the targets.

    The mode is ``sin(pi s / L)`` along the rod's normal (s the arc length); its side
    is the one the servoed targets lie on, measured along the normals at their rest
    positions and weighted by the mode. A nearly straight rod pushed along its chord
    buckles to the side of such an imperfection, as a real rod does to the side of
    its own: for the targets to be reachable it must buckle to theirs. An open rod
    only; the end nodes stay.

    Parameters
    ----------
    rest : numpy.ndarray
        ``(n, 2)`` rest shape.
    servoed : sequence of int
        The servoed nodes.
    targets : numpy.ndarray
        ``(n_s, 2)`` their targets [m].
    amplitude : float, optional
        Largest offset [m]; a negative one bends the rod away from the targets' side.

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` the bent rest shape.
    """
    c = np.asarray(rest, dtype=float)
    seg = np.diff(c, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    tangent = np.gradient(c, axis=0)
    tangent /= np.hypot(tangent[:, 0], tangent[:, 1])[:, None]
    normal = np.c_[-tangent[:, 1], tangent[:, 0]]
    mode = np.sin(np.pi * s / s[-1])
    sv = list(servoed)
    side = float(np.sum(mode[sv] * np.einsum("ij,ij->i", targets - c[sv], normal[sv])))
    sign = 1.0 if side >= 0.0 else -1.0
    out = c + sign * amplitude * mode[:, None] * normal
    out[[0, -1]] = c[[0, -1]]
    return out


def _on_other_branch(rig: Rig, q: NDArray[np.float64], servoed, targets, tol: float) -> bool:
    """Position grippers at the two ends of an open rod, and every servoed point on the other
    side of the grippers' chord than its target (by more than ``tol``)."""
    if rig.law != 11 or rig.closed or len(rig.gripped) != 2 or rig.anchored:
        return False
    a, b = q[rig.gripped[0]], q[rig.gripped[1]]
    d = b - a
    norm = float(np.hypot(*d))
    if norm == 0.0:
        return False
    nrm = np.array([-d[1], d[0]]) / norm
    now = (q[list(servoed)] - a) @ nrm
    want = (np.asarray(targets) - a) @ nrm
    return bool(np.all(np.sign(now) != np.sign(want)) and np.all(np.abs(want) > tol))


def predict(
    rest: ArrayLike,
    rig: Rig,
    servoed: Sequence[int],
    targets: ArrayLike,
    *,
    feature: str = "position",
    gain: float | ArrayLike = 1.0,
    model: str | ModelRod = "elastic",
    settings: LoopSettings | None = None,
) -> Prediction:
    """Predict, offline, whether the offline law (11)/(13) brings the servoed points to the targets.

    Builds the paper's controller (the constant J_sg of eq. (9), with J_gp of eq.
    (12) for pose grippers) and a model rod from the rest shape and nominal
    parameters, runs the law on the model in closed loop with the robot's limits,
    and judges the run (see the module docstring). The rod the robot will hold is
    never an argument.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` nominal rest shape (a ring's with a ring rig).
    rig : Rig
        The grasp: position grippers (law (11)) or pose grippers (law (13)).
    servoed : sequence of int
        The servoed nodes.
    targets : array_like
        Their targets, ``(n_s, 2)`` [m] (``[x, y, beta]`` for a pose feature).
    feature : {"position", "pose"}, optional
        As :class:`asap.ShapeController`.
    gain : float or array_like, optional
        The law's gain K.
    model : str or ModelRod, optional
        The model rod: a plant kind of :func:`asap.plants.make_plant` at its nominal
        parameters, or a :class:`ModelRod` with parameters (default: the elastic rod).
    settings : LoopSettings, optional
        The robot's loop: period, speed limits, strain limit, tolerance and step budget
        (default :data:`asap.prediction.PREDICT_LOOP`). Its stall detector and divergence handling are
        the prediction's own.

    Returns
    -------
    Prediction

    Raises
    ------
    ValueError
        For bad input (as :class:`asap.ShapeController`), an unknown model kind, or
        settings that are not an :class:`asap.LoopSettings`.

    Examples
    --------
    >>> import asap
    >>> rest = asap.straight_rod(20, 1.0)
    >>> rig = asap.Rig.both_ends(20)
    >>> p = asap.predict(rest, rig, [10], [[0.5, 0.05]])
    >>> p.arrives, p.reason
    (True, 'arrives')
    """
    if not isinstance(rig, Rig):
        raise ValueError(f"rig must be an asap.Rig, got {type(rig).__name__}")
    c = as_rest(rest, rig.closed)
    sv = as_nodes(servoed, "servoed", len(c))
    if feature == "position":
        tg = as_points(targets, "targets", n=len(sv))
    else:
        tg = np.asarray(targets, dtype=float)
    if isinstance(model, str):
        model = ModelRod(model)
    elif not isinstance(model, ModelRod):
        raise ValueError(
            f"model must be a plant kind or an asap.ModelRod, got {type(model).__name__}: "
            "a prediction never takes the rod itself"
        )
    if settings is None:
        settings = PREDICT_LOOP
    elif not isinstance(settings, LoopSettings):
        raise ValueError(f"settings must be an asap.LoopSettings, got {type(settings).__name__}")
    ctrl = ShapeController(c, sv, rig, gain=gain, feature=feature)
    loop = settings.replace(stall=STALL_WINDOW, on_divergence="stop")
    if rig.closed or feature != "position":
        plant = model.build(c, rig)
        return replace(_judge(ctrl, plant, simulate(ctrl, plant, tg, loop), tg), side=0)
    # an open rod: bent towards the targets' side, and if its loop does not arrive, to the
    # other (a rod buckles to the side its own imperfection picks, which the targets show
    # only through their being reachable)
    first = None
    for sign in (1.0, -1.0):
        plant = model.build(toward_targets(c, sv, tg, sign * SEED_AMPLITUDE), rig)
        p = _judge(ctrl, plant, simulate(ctrl, plant, tg, loop), tg)
        if p.arrives:
            return p if first is None else replace(p, reason="arrives", side=-1)
        first = first or p
    return first


def _rates_along(ctrl: ShapeController, plant, rec) -> tuple[NDArray, NDArray]:
    """The law's local rates at a few states of the model's run (the last one included)."""
    K = rec.steps
    idx = np.unique(np.linspace(0, K, min(RATE_POINTS, K + 1)).round().astype(int))
    rig = ctrl.rig
    states, rates = [], []
    for i in idx:
        plant.shape = rec.shapes[i]
        state = rec.grippers[i]
        try:
            Jp = plant_jacobian(plant, ctrl, state if rig.law == 13 else None)
        except (PlantError, np.linalg.LinAlgError):
            continue
        Jm = ctrl.jacobian(state if rig.law == 13 else None, rec.shapes[i][list(ctrl.servoed)])
        rates.append(convergence_rates(Jp, Jm, ctrl.gain, damping=ctrl.damping))
        states.append(state)
    m = min((len(r) for r in rates), default=0)
    return np.array(states), np.array([r[:m] for r in rates], dtype=complex).reshape(-1, m)


def _judge(ctrl: ShapeController, plant, rec, targets) -> Prediction:
    states, rates = _rates_along(ctrl, plant, rec)
    k = float(np.abs(np.linalg.eigvals(ctrl.gain)).max())
    end = float(rates[-1].real.min()) if rates.size else float("nan")
    err = rec.error_norm
    tol = rec.tol
    outcome = rec.outcome
    stretch = rec.length / plant.rest_length()
    final = float(err[-1])
    steps: int | None = None
    failing = -max(float(np.log10(max(final, tol) / tol)), 0.01)
    if outcome == "arrived":
        arrives, reason, steps = True, "arrives", rec.steps
        score = float(np.log10(rec.settings.steps / max(rec.steps, 1)))
        score = max(score, 0.01)
    elif outcome == "stopped by the strain limit":
        arrives, reason, score = False, "strain", failing
    elif outcome == "diverged" or final > float(err[0]):
        # it ran away, or ended farther from the targets than it started: the law drives
        # the model away from them (negative rates on the way)
        arrives, reason, score = False, "unstable", failing
    elif outcome == "stalled":
        branch = _on_other_branch(ctrl.rig, rec.shapes[-1], ctrl.servoed, targets, tol)
        arrives, reason, score = False, ("branch" if branch else "stalls"), failing
    elif np.isfinite(end) and abs(end) <= RATE_TOL * k:
        arrives, reason, score = None, "undecided", 0.0
    elif np.isfinite(end) and end < 0.0:
        arrives, reason, score = False, "unstable", failing
    else:
        arrives, reason, score = False, "slow", failing
    return Prediction(
        arrives=arrives,
        reason=reason,
        score=score,
        final_error=final,
        steps=steps,
        outcome=outcome,
        states=states,
        rates=rates,
        stretch=np.asarray(stretch, dtype=float),
        errors=np.asarray(err, dtype=float),
    )


def choose_controller(
    rest: ArrayLike,
    rig: Rig,
    servoed: Sequence[int],
    targets: ArrayLike,
    *,
    feature: str = "position",
    gain: float | ArrayLike = 1.0,
    model: str | ModelRod = "elastic",
    settings: LoopSettings | None = None,
    **options: object,
) -> tuple[ShapeController, Prediction]:
    """The controller to deploy on a task: the offline law where it is predicted to arrive.

    Runs :func:`predict` on the task (the offline law on a model rod, never the rod
    itself) and returns, with the prediction:

    * where the prediction says the offline law arrives (``prediction.arrives`` is
      True), the paper's controller: the law (11) ``v_g = -k_g J_sg^+ e_s`` for
      position grippers, or (13) ``v_p = -k_p J_sp^+ e_s`` with ``J_sp = J_sg J_gp``
      (eq. (12)) for pose grippers, with the constant servo Jacobian J_sg of eq. (9)
      computed once from the rest shape (:class:`asap.OfflineASAP`, the ``"asap"``
      controller of :func:`asap.make_controller`);
    * wherever it does not (a predicted failure, or undecided), the same law on the
      ASAP Jacobian plus a Broyden-updated correction learned from the observed
      motions, behind its safeguards against noise (:class:`asap.AdaptiveASAP`, the
      ``"asap-adaptive"`` controller).

    The decision is the prediction's: the returned controller's source is an
    :class:`asap.OfflineASAP` exactly when ``prediction.arrives is True``. Every
    argument is checked before the prediction runs.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` nominal rest shape (a ring's with a ring rig).
    rig : Rig
        The grasp: position grippers (law (11)) or pose grippers (law (13)).
    servoed : sequence of int
        The servoed nodes.
    targets : array_like
        Their targets, ``(n_s, 2)`` [m] (``[x, y, beta]`` for a pose feature).
    feature : {"position", "pose"}, optional
        As :class:`asap.ShapeController`; the prediction and the controller use it alike.
    gain : float or array_like, optional
        The law's gain K, for the prediction and the controller alike.
    model : str or ModelRod, optional
        The model rod the prediction runs on (as :func:`predict`).
    settings : LoopSettings, optional
        The robot's loop the prediction runs (as :func:`predict`; default
        :data:`asap.prediction.PREDICT_LOOP`).
    **options
        Adaptive ASAP's options (``alpha``, ``min_step``, ``trust``, ``reset``,
        ``window``: :class:`asap.AdaptiveASAP`), used where it is chosen and checked
        either way.

    Returns
    -------
    (ShapeController, Prediction)
        The controller to deploy, and the prediction that chose it.

    Raises
    ------
    ValueError
        For bad input (as :func:`predict` and :func:`asap.make_controller`), an option
        adaptive ASAP does not take, or one of the law's ``weights``, ``damping``,
        ``max_speed`` and ``max_rate``, which the prediction does not run the law with
        (the robot's speed limits belong in ``settings``).

    Examples
    --------
    >>> import asap
    >>> rest = asap.straight_rod(20, 1.0)
    >>> rig = asap.Rig.both_ends(20)
    >>> ctrl, p = asap.choose_controller(rest, rig, [10], [[0.5, 0.05]])
    >>> p.arrives, type(ctrl.source).__name__
    (True, 'OfflineASAP')
    """
    law = [k for k in _UNPREDICTED_LAW_OPTIONS if k in options]
    if law:
        raise ValueError(
            f"choose_controller does not take the law's {', '.join(law)}: the prediction runs "
            "the law without them (give the robot's speed limits in settings)"
        )
    adaptive = make_controller(
        "asap-adaptive", rest, servoed, rig, gain=gain, feature=feature, **options
    )
    offline = ShapeController(
        adaptive.rest, adaptive.servoed, rig, gain=gain, feature=feature,
        source=adaptive.source.offline,
    )  # fmt: skip
    p = predict(
        adaptive.rest, rig, adaptive.servoed, targets, feature=feature, gain=gain,
        model=model, settings=settings,
    )  # fmt: skip
    return (offline if p.arrives is True else adaptive), p
