"""One-step prediction of Yu et al.'s Obi rods by the package's Jacobians (chapter 13).

Each step of a run of :mod:`asapbook.datasets.yu2023` gives the end effectors'
twists and the motion of the 8 interior features over the next 0.1 s. A
Jacobian source predicts that motion as ``J_sp u dt`` (eq. (9) composed with
eq. (12), law (13)), with ``u`` the book's gripper velocities
(:func:`asapbook.datasets.yu2023.gripper_velocity`). The book's model of an Obi
rod is a straight rest shape of the rod's nominal length with :data:`NODES`
nodes, two pose grippers at its ends (:meth:`asap.Rig.pose_ends`) and the
features at every :data:`PER_GAP`-th node.

The sources compared (:func:`evaluate`):

* ``asap``: :class:`asap.OfflineASAP`, the paper's constant J_sg;
* ``arap-rest``: :class:`asap.RestARAP`;
* ``dr``: :class:`asap.DiminishingRigidity`, its decay chosen by cross-validation
  over action blocks from :data:`K_GRID` (in units of 1/L);
* ``online-arap``: :class:`asap.OnlineARAP` at the measured shape (the polyline
  through the features, :func:`full_shape`);
* ``broyden``: :class:`asap.Broyden` run along the data;
* ``ls-in`` / ``ls-cv``: a constant J_sg fitted to the run by least squares on
  relative error (:func:`fit_constant`), in-sample and cross-validated over
  blocks of actions;
* ``followed-arap``: :class:`FollowedARAP`, the ARAP Jacobian at the shape an ARAP
  rod of the rest shape takes where the end effectors are: offline, it never
  reads a measured shape;
* baselines: ``ends`` (every feature moves as the mean of the two ends),
  ``carried`` (every feature moves rigidly with the nearer end effector) and
  ``last`` (the previous step's measured motion repeated).

Statistics over the 40 actions of a run: :func:`block_bootstrap_median` and
:func:`paired_block_test`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from itertools import pairwise

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import wilcoxon

from asap import (
    ARAPRod,
    Broyden,
    DiminishingRigidity,
    OfflineASAP,
    OnlineARAP,
    RestARAP,
    Rig,
    arap_hessian,
    gripper_poses_jacobian,
    straight_rod,
    triad_scales,
)
from asapbook.datasets import yu2023

__all__ = [
    "FOLDS",
    "K_GRID",
    "METHODS",
    "NODES",
    "PER_GAP",
    "Evaluation",
    "FollowedARAP",
    "Steps",
    "along_rod",
    "arap_diagnostics",
    "block_bootstrap_median",
    "block_medians",
    "by_deformation",
    "carried",
    "cross_validated_constant",
    "dr_cross_validated",
    "ends_mean",
    "evaluate",
    "fit_constant",
    "fold_of",
    "follow",
    "frame_checks",
    "full_shape",
    "last_motion",
    "model_rod",
    "paired_block_test",
    "pooled",
    "predict",
    "relative_energy_error",
    "scores",
    "shape_diagnostics",
    "since_change",
    "steps",
    "summarise",
    "tracking_gap",
]

#: Nodes of the book's model of an Obi rod: 9 gaps of PER_GAP segments between the features.
NODES = 28
#: Segments between two neighbouring features.
PER_GAP = (NODES - 1) // (yu2023.N_FEATURES - 1)
#: Diminishing-rigidity decays tried, in units of 1/L (L the rod's length).
K_GRID = (0.5, 1.0, 2.0, 3.0, 5.0, 10.0)
#: Folds of contiguous action blocks for the cross-validated fits.
FOLDS = 5
#: The sources and baselines, by key, with the names the chapter prints.
METHODS = {
    "asap": "offline ASAP",
    "arap-rest": "ARAP at rest",
    "dr": "DR (k by CV)",
    "online-arap": "online ARAP",
    "broyden": "Broyden",
    "ls-in": "LS constant, in-sample",
    "ls-cv": "LS constant, CV",
    "followed-arap": "ARAP followed",
    "ends": "mean of the ends",
    "carried": "carried by the nearer end",
    "last": "last motion repeated",
}


@dataclass(frozen=True)
class Steps:
    """The one-step prediction problems of a run: one per pair of consecutive rows.

    Attributes
    ----------
    name : str
        The run's name.
    length : float
        Nominal rod length [m].
    grip_length : float
        Distance between a gripper's two nodes in the model, ``L / (NODES - 1)`` [m].
    features : numpy.ndarray
        ``(S, 10, 2)`` feature positions at the start of each step [m].
    poses : numpy.ndarray
        ``(S, 2, 3)`` end-effector poses at the start [m, m, rad].
    twists : numpy.ndarray
        ``(S, 2, 3)`` end-effector twists applied during the step.
    grippers : numpy.ndarray
        ``(S, 2, 3)`` the book's gripper states at the start.
    velocities : numpy.ndarray
        ``(S, 6)`` the book's gripper velocities during the step.
    motion : numpy.ndarray
        ``(S, 16)`` the interior features' displacement over the step [m].
    blocks : numpy.ndarray
        ``(S,)`` the action each step belongs to.
    node_motion : numpy.ndarray
        ``(S, 8)`` the gripped nodes' displacements over the step, ``J_gp(beta) u dt``
        (eq. (12)): nodes 0, 1, n-2, n-1 (x, y).
    """

    name: str
    length: float
    grip_length: float
    features: NDArray[np.float64]
    poses: NDArray[np.float64]
    twists: NDArray[np.float64]
    grippers: NDArray[np.float64]
    velocities: NDArray[np.float64]
    motion: NDArray[np.float64]
    blocks: NDArray[np.int_]
    node_motion: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.motion)

    @property
    def first(self) -> NDArray[np.bool_]:
        """Steps that start a new action (the first of each block but the first block)."""
        out = np.zeros(len(self), dtype=bool)
        out[1:] = self.blocks[1:] != self.blocks[:-1]
        return out

    @property
    def deformation(self) -> NDArray[np.float64]:
        """End-to-end distance over the nominal length at the start of each step [–]."""
        return np.linalg.norm(self.features[:, -1] - self.features[:, 0], axis=1) / self.length


def steps(run: yu2023.Run, nodes: int = NODES) -> Steps:
    """The steps of a run, in the frames of a model of ``nodes`` nodes.

    Parameters
    ----------
    run : asapbook.datasets.yu2023.Run
        A loaded run.
    nodes : int, optional
        Nodes of the model rod; ``nodes - 1`` must be a multiple of 9 so that the
        features fall on nodes.

    Returns
    -------
    Steps
        ``run.rows - 1`` steps.
    """
    _check_nodes(nodes)
    lg = run.length / (nodes - 1)
    poses = run.poses[:-1]
    tw = run.twists[1:]
    ends = ("left", "right")
    grippers = np.stack(
        [yu2023.gripper_state(poses[:, h], lg, e) for h, e in enumerate(ends)], axis=1
    )
    vel = np.stack(
        [yu2023.gripper_velocity(tw[:, h], poses[:, h], lg, e) for h, e in enumerate(ends)],
        axis=1,
    )
    motion = (run.features[1:, 1:-1] - run.features[:-1, 1:-1]).reshape(len(tw), -1)
    Jgp = np.stack([gripper_poses_jacobian(g, [lg, lg]) for g in grippers])
    node_motion = np.einsum("tij,tj->ti", Jgp, vel.reshape(len(tw), 6)) * yu2023.DT
    return Steps(
        name=run.name,
        length=run.length,
        grip_length=lg,
        features=run.features[:-1],
        poses=poses,
        twists=tw,
        grippers=grippers,
        velocities=vel.reshape(len(tw), 6),
        motion=motion,
        blocks=run.blocks[1:],
        node_motion=node_motion,
    )


def _check_nodes(nodes: int) -> None:
    gaps = yu2023.N_FEATURES - 1
    if isinstance(nodes, bool) or int(nodes) != nodes or nodes < 10 or (nodes - 1) % gaps:
        raise ValueError(
            f"nodes must be an integer with nodes - 1 a multiple of {gaps} (the features "
            f"then fall on nodes), at least 10; got {nodes!r}"
        )


def model_rod(st: Steps, nodes: int = NODES) -> tuple[NDArray[np.float64], Rig, list[int]]:
    """The book's model of the rod: rest shape, grasp and servoed nodes.

    The rest shape is straight, of the nominal length, laid where the run's
    first state has it (from the left end effector along its gripper angle);
    the grasp is two pose grippers at the ends; the servoed nodes are the
    interior features, every ``(nodes - 1) / 9``-th node.

    Parameters
    ----------
    st : Steps
        The run's steps.
    nodes : int, optional
        Nodes of the model.

    Returns
    -------
    (numpy.ndarray, asap.Rig, list of int)
        Rest shape ``(nodes, 2)``, rig, servoed nodes.
    """
    _check_nodes(nodes)
    per = (nodes - 1) // (yu2023.N_FEATURES - 1)
    x, y, beta = st.poses[0, 0]
    rest = straight_rod(nodes, st.length, angle=float(beta), origin=(float(x), float(y)))
    servoed = [per * i for i in range(1, yu2023.N_FEATURES - 1)]
    return rest, Rig.pose_ends(nodes), servoed


def full_shape(features: ArrayLike, nodes: int = NODES) -> NDArray[np.float64]:
    """A full shape of ``nodes`` nodes through measured features: the polyline, evenly divided.

    Feature ``i`` becomes node ``i (nodes - 1) / 9``; the nodes between two
    features are spaced evenly on the chord between them. This is what a
    method that needs the whole shape sensed gets from the 10 features.

    Parameters
    ----------
    features : array_like
        ``(10, 2)`` feature positions.
    nodes : int, optional
        Nodes of the shape.

    Returns
    -------
    numpy.ndarray
        ``(nodes, 2)`` shape.
    """
    _check_nodes(nodes)
    f = np.asarray(features, dtype=float)
    if f.shape != (yu2023.N_FEATURES, 2):
        raise ValueError(f"features must be ({yu2023.N_FEATURES}, 2), got {f.shape}")
    per = (nodes - 1) // (yu2023.N_FEATURES - 1)
    w = (np.arange(per) / per)[None, :, None]
    inner = f[:-1, None] * (1 - w) + f[1:, None] * w
    return np.vstack([inner.reshape(-1, 2), f[-1:]])


def predict(
    source, st: Steps, observe: bool = False, nodes: int = NODES, rows: ArrayLike | None = None
) -> NDArray[np.float64]:
    """A Jacobian source's one-step predictions ``J_sp u dt`` of the interior features' motion.

    At each step the source sees the state at the step's start: if ``observe``,
    ``source.observe(shape, grippers)`` with the measured full shape
    (:func:`full_shape`); then ``source.jacobian(q_s, grippers)`` with the
    measured interior features ``q_s``.

    Parameters
    ----------
    source : asap.JacobianSource
        A source built on the model of :func:`model_rod`.
    st : Steps
        The steps.
    observe : bool, optional
        Whether the source observes each state (online and adaptive sources).
    nodes : int, optional
        Nodes of the model.
    rows : array_like of int or bool, optional
        Only these steps, in order (default all).

    Returns
    -------
    numpy.ndarray
        ``(len(rows), 16)`` predicted displacements [m].
    """
    idx = np.arange(len(st)) if rows is None else np.arange(len(st))[rows]
    out = np.empty((len(idx), st.motion.shape[1]))
    for k, t in enumerate(idx):
        if observe:
            source.observe(full_shape(st.features[t], nodes), st.grippers[t])
        J = source.jacobian(st.features[t, 1:-1], st.grippers[t])
        out[k] = J @ st.velocities[t] * yu2023.DT
    return out


def scores(pred: ArrayLike, motion: ArrayLike) -> tuple[NDArray, NDArray]:
    """Cosine and relative error of predicted against actual motion, per step.

    ``cos = <p, a> / (|p| |a|)`` (NaN where ``p = 0``: no direction predicted) and
    ``rel = |p - a| / |a|`` (1 for predicting no motion).

    Parameters
    ----------
    pred, motion : array_like
        ``(S, d)`` predicted and actual displacements; every actual one non-zero.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``(S,)`` cosines and relative errors [–].
    """
    p = np.asarray(pred, dtype=float)
    a = np.asarray(motion, dtype=float)
    if p.shape != a.shape or p.ndim != 2:
        raise ValueError(f"pred and motion must be (S, d) of one shape, got {p.shape}, {a.shape}")
    na = np.linalg.norm(a, axis=1)
    if np.any(na == 0):
        raise ValueError("a step without motion has no relative error: leave it out")
    npr = np.linalg.norm(p, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(npr > 0, np.einsum("ij,ij->i", p, a) / (npr * na), np.nan)
    return cos, np.linalg.norm(p - a, axis=1) / na


def relative_energy_error(pred: ArrayLike, motion: ArrayLike) -> NDArray[np.float64]:
    """Per feature, ``sqrt(sum_t |p - a|^2 / sum_t |a|^2)`` over the steps.

    Parameters
    ----------
    pred, motion : array_like
        ``(S, 2 m)`` displacements of ``m`` features (x, y per feature).

    Returns
    -------
    numpy.ndarray
        ``(m,)`` errors [–].
    """
    p = np.asarray(pred, dtype=float)
    a = np.asarray(motion, dtype=float)
    if p.shape != a.shape or p.ndim != 2 or p.shape[1] % 2:
        raise ValueError(f"pred and motion must be (S, 2m) of one shape, got {p.shape}, {a.shape}")
    e = ((p - a) ** 2).reshape(len(p), -1, 2).sum(axis=(0, 2))
    return np.sqrt(e / (a**2).reshape(len(a), -1, 2).sum(axis=(0, 2)))


def fit_constant(st: Steps, rows: ArrayLike | None = None) -> NDArray[np.float64]:
    """A constant J_sg (eq. (9)'s form) fitted by least squares on relative error.

    Minimises ``sum_t |J x_t - a_t|^2 / |a_t|^2`` over the steps ``rows``, with
    ``x_t`` the gripped nodes' displacements (:attr:`Steps.node_motion`) and
    ``a_t`` the interior features' motion: the best constant Jacobian in the
    paper's form, composed with J_gp(beta) at the gripper angles.

    Parameters
    ----------
    st : Steps
        The steps.
    rows : array_like of int or bool, optional
        The steps to fit on (default all).

    Returns
    -------
    numpy.ndarray
        ``(16, 8)`` J_sg.
    """
    X = st.node_motion
    A = st.motion
    idx = np.arange(len(st)) if rows is None else np.arange(len(st))[rows]
    if idx.size < X.shape[1]:
        raise ValueError(f"need at least {X.shape[1]} steps to fit a constant J, got {idx.size}")
    w = 1.0 / np.linalg.norm(A[idx], axis=1)
    sol, *_ = np.linalg.lstsq(X[idx] * w[:, None], A[idx] * w[:, None], rcond=None)
    return sol.T


def fold_of(blocks: ArrayLike, folds: int = FOLDS) -> NDArray[np.int_]:
    """The fold of each step: contiguous groups of action blocks (blocks 0-7 fold 0, ...).

    Parameters
    ----------
    blocks : array_like of int
        Action block of each step.
    folds : int, optional
        Number of folds, at least 2 and at most the number of blocks.

    Returns
    -------
    numpy.ndarray
        ``(S,)`` fold indices.
    """
    b = np.asarray(blocks)
    n = int(b.max()) + 1
    if isinstance(folds, bool) or int(folds) != folds or not 2 <= folds <= n:
        raise ValueError(f"folds must be an integer in [2, {n}] (the blocks), got {folds!r}")
    return (b * int(folds)) // n


def cross_validated_constant(st: Steps, folds: int = FOLDS) -> NDArray[np.float64]:
    """Predictions of :func:`fit_constant` fitted on the other folds (:func:`fold_of`).

    Parameters
    ----------
    st : Steps
        The steps.
    folds : int, optional
        Folds of contiguous action blocks.

    Returns
    -------
    numpy.ndarray
        ``(S, 16)`` predictions, each from a fit that did not see its fold.
    """
    fold = fold_of(st.blocks, folds)
    X = st.node_motion
    out = np.empty_like(st.motion)
    for f in range(int(folds)):
        test = fold == f
        out[test] = X[test] @ fit_constant(st, ~test).T
    return out


def dr_cross_validated(
    st: Steps,
    grid: Sequence[float] = K_GRID,
    folds: int = FOLDS,
    nodes: int = NODES,
    every: int = 3,
) -> tuple[NDArray[np.float64], list[float]]:
    """Diminishing rigidity with its decay chosen on the other folds (median relative error).

    For each fold (:func:`fold_of`) the decay ``k L`` of ``grid`` with the
    lowest median relative error on every ``every``-th step of the other folds
    is chosen, and that fold is predicted with it.

    Parameters
    ----------
    st : Steps
        The steps.
    grid : sequence of float, optional
        Decays ``k L`` tried [–].
    folds : int, optional
        Folds of contiguous action blocks.
    nodes : int, optional
        Nodes of the model.
    every : int, optional
        Step between the steps the choice is made on, at least 1.

    Returns
    -------
    (numpy.ndarray, list of float)
        ``(S, 16)`` predictions and the ``k L`` chosen for each fold.
    """
    if isinstance(every, bool) or int(every) != every or every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    if len(grid) == 0:
        raise ValueError("the grid of decays is empty")
    rest, rig, servoed = model_rod(st, nodes)
    fold = fold_of(st.blocks, folds)
    sub = np.zeros(len(st), dtype=bool)
    sub[:: int(every)] = True

    def source(kl: float) -> DiminishingRigidity:
        return DiminishingRigidity(rest, rig, servoed, k=kl / st.length)

    err = {}
    for kl in grid:
        rel = scores(predict(source(kl), st, rows=sub), st.motion[sub])[1]
        err[kl] = [np.median(rel[fold[sub] != f]) for f in range(int(folds))]
    chosen = [min(grid, key=lambda kl: err[kl][f]) for f in range(int(folds))]
    out = np.empty_like(st.motion)
    for kl in sorted(set(chosen)):
        rows = np.isin(fold, [f for f in range(int(folds)) if chosen[f] == kl])
        out[rows] = predict(source(kl), st, rows=rows)
    return out, [float(k) for k in chosen]


def ends_mean(st: Steps) -> NDArray[np.float64]:
    """Baseline: every interior feature moves as the mean of the two end effectors.

    Parameters
    ----------
    st : Steps
        The steps.

    Returns
    -------
    numpy.ndarray
        ``(S, 16)`` predictions.
    """
    m = 0.5 * (st.twists[:, 0, :2] + st.twists[:, 1, :2]) * yu2023.DT
    return np.tile(m, (1, yu2023.N_FEATURES - 2))


def carried(st: Steps) -> NDArray[np.float64]:
    """Baseline: every interior feature moves rigidly with the nearer end effector.

    Features 1-4 with the left end effector, 5-8 with the right one:
    ``(v_e + omega S (f_i - p_e)) dt`` (:func:`asapbook.datasets.yu2023.shift_twist`).

    Parameters
    ----------
    st : Steps
        The steps.

    Returns
    -------
    numpy.ndarray
        ``(S, 16)`` predictions.
    """
    interior = st.features[:, 1:-1]
    half = interior.shape[1] // 2
    out = np.empty_like(interior)
    for h, sl in ((0, slice(0, half)), (1, slice(half, None))):
        tw = np.broadcast_to(st.twists[:, h, None], interior[:, sl].shape[:2] + (3,))
        p_e = np.broadcast_to(st.poses[:, h, None, :2], interior[:, sl].shape)
        out[:, sl] = yu2023.shift_twist(tw, p_e, interior[:, sl])[..., :2] * yu2023.DT
    return out.reshape(len(st), -1)


def last_motion(st: Steps) -> NDArray[np.float64]:
    """Baseline: the previous step's measured motion repeated (no motion before the first).

    Parameters
    ----------
    st : Steps
        The steps.

    Returns
    -------
    numpy.ndarray
        ``(S, 16)`` predictions.
    """
    out = np.zeros_like(st.motion)
    out[1:] = st.motion[:-1]
    return out


class FollowedARAP:
    """The ARAP Jacobian re-linearised along the path, at the shape the offline model predicts.

    An ARAP rod of the rest shape (:class:`asap.ARAPRod`) is moved to
    wherever the grippers are (their state only: the robot's own poses) and
    settled there, warm-started from its previous shape; the Jacobian is its
    equilibrium Jacobian ``-(H_uu)^-1 H_ug`` there, composed with J_gp of
    eq. (12). It never reads a measured shape of the rod: like the paper's
    J_sg it needs the rest shape and, at run time, the grippers' state; unlike
    it, it follows the shape the rod takes. Its ``observe`` ignores the shape it
    is given, so that it runs behind the same calls as the package's sources.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    rig : asap.Rig
        The grasp.
    servoed : sequence of int
        The servoed nodes.
    max_iter : int, optional
        Newton iterations per settle (the model keeps its best iterate when a
        settle does not converge; ``unconverged`` counts them).
    """

    senses_whole_rod = False
    constant = False

    def __init__(
        self, rest: ArrayLike, rig: Rig, servoed: Sequence[int], max_iter: int = 100
    ) -> None:
        if not isinstance(rig, Rig):
            raise ValueError(f"rig must be an asap.Rig, got {type(rig).__name__}")
        self.plant = ARAPRod(rest, rig, strict=False, max_iter=max_iter)
        self.rest = self.plant.rest
        self.rig = rig
        self.servoed = tuple(int(i) for i in servoed)
        if set(self.servoed) & set(rig.constrained):
            raise ValueError("a servoed node is also held or anchored")
        self.grip_lengths = rig.grip_lengths(self.rest)
        self._anchors = self.rest[list(rig.anchored)]
        self._rows = np.ravel([[2 * i, 2 * i + 1] for i in self.servoed])
        self._cols = np.arange(2 * len(rig.held))
        self.unconverged = 0
        self._J = self._linearise()

    def _linearise(self) -> NDArray[np.float64]:
        return self.plant.equilibrium_jacobian()[self._rows][:, self._cols]

    @property
    def shape(self) -> NDArray[np.float64]:
        """The model's current shape ``(n, 2)``."""
        return self.plant.shape.copy()

    def observe(self, shape: ArrayLike | None, gripper_state: ArrayLike) -> None:
        """Settle the model where the grippers are; ``shape`` is not read.

        Parameters
        ----------
        shape : array_like or None
            Ignored (the model does not sense the rod).
        gripper_state : array_like
            ``(n_e, 3)`` gripper poses (law (13)) or ``(n_g, 2)`` positions (law (11)).
        """
        state = np.asarray(gripper_state, dtype=float)
        if state.shape != (self.rig.n_grippers, self.rig.gripper_dof):
            raise ValueError(
                f"gripper_state must have shape ({self.rig.n_grippers}, {self.rig.gripper_dof}), "
                f"got {state.shape}"
            )
        self.rig.settle(self.plant, state, self._anchors, self.grip_lengths)
        self.unconverged += not self.plant.converged
        self._J = self._linearise()

    def jacobian(self, q_s, gripper_state) -> NDArray[np.float64]:
        """The servoed nodes' Jacobian at the model's shape (composed with eq. (12) for law (13))."""
        if self.rig.law == 11:
            return self._J
        return self._J @ gripper_poses_jacobian(gripper_state, self.grip_lengths)


def follow(model: FollowedARAP, st: Steps) -> tuple[NDArray, NDArray, int]:
    """Run a :class:`FollowedARAP` along the steps: settle, predict, record its shape.

    It is given the grippers' state at each step's start and nothing else.

    Parameters
    ----------
    model : FollowedARAP
        The model, at the shape the run starts from.
    st : Steps
        The steps.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, int)
        ``(S, 16)`` predictions, ``(S, n, 2)`` the model's shapes at the steps'
        starts, and the number of settles that did not converge.
    """
    out = np.empty_like(st.motion)
    shapes = np.empty((len(st), len(model.rest), 2))
    for t in range(len(st)):
        model.observe(None, st.grippers[t])
        shapes[t] = model.shape
        out[t] = model.jacobian(None, st.grippers[t]) @ st.velocities[t] * yu2023.DT
    return out, shapes, model.unconverged


def arap_diagnostics(
    shapes: ArrayLike, rest: ArrayLike, rig: Rig
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Whether shapes are ARAP equilibria one can linearise at: triad scales and Hessian sign.

    Parameters
    ----------
    shapes : array_like
        ``(K, n, 2)`` shapes.
    rest : array_like
        ``(n, 2)`` rest shape.
    rig : asap.Rig
        The grasp (its constrained nodes are left out of the Hessian).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``(K,)`` median triad scale ``s_k`` (eq. (14)) of each shape, and whether
        the ARAP Hessian on its free nodes has a negative eigenvalue.
    """
    q = np.asarray(shapes, dtype=float)
    n = len(rest)
    free = np.setdiff1d(np.arange(n), rig.constrained)
    fd = np.ravel([[2 * i, 2 * i + 1] for i in free])
    scale = np.empty(len(q))
    indefinite = np.empty(len(q), dtype=bool)
    for k, x in enumerate(q):
        scale[k] = np.median(triad_scales(x, rest))
        H = arap_hessian(x, rest).toarray()[np.ix_(fd, fd)]
        indefinite[k] = np.linalg.eigvalsh(H)[0] < -1e-9 * np.abs(H).max()
    return scale, indefinite


def block_medians(values: ArrayLike, groups: ArrayLike) -> NDArray[np.float64]:
    """The median of ``values`` in each group (action block), groups in sorted order.

    Parameters
    ----------
    values : array_like
        ``(S,)`` per-step values.
    groups : array_like
        ``(S,)`` the group of each value.

    Returns
    -------
    numpy.ndarray
        ``(G,)`` medians.
    """
    v = np.asarray(values, dtype=float)
    g = np.asarray(groups)
    if v.shape != g.shape:
        raise ValueError(f"values and groups must have one shape, got {v.shape} and {g.shape}")
    return np.array([np.nanmedian(v[g == u]) for u in np.unique(g)])


def block_bootstrap_median(
    values: ArrayLike,
    groups: ArrayLike,
    confidence: float = 0.95,
    resamples: int = 2000,
    seed: int = 0,
) -> tuple[float, float, float]:
    """The median of ``values`` and a block-bootstrap percentile interval for it (seeded).

    Whole groups (the action blocks) are resampled with replacement and the
    median of the pooled values of each resample is taken: steps of one block
    are not independent, blocks are. A resample that draws group ``b`` ``c_b``
    times holds each of its values ``c_b`` times, so its median is the
    weighted median of the sorted values with weights ``c_b``.

    Parameters
    ----------
    values : array_like
        ``(S,)`` per-step values (NaN values are left out).
    groups : array_like
        ``(S,)`` the group of each value.
    confidence : float, optional
        Coverage in (0, 1).
    resamples : int, optional
        Bootstrap resamples, at least 1.
    seed : int, optional
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    (float, float, float)
        Median, lower bound, upper bound.
    """
    v = np.asarray(values, dtype=float)
    g = np.asarray(groups)
    if v.shape != g.shape or v.ndim != 1:
        raise ValueError(f"values and groups must be (S,) each, got {v.shape} and {g.shape}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if isinstance(resamples, bool) or int(resamples) != resamples or resamples < 1:
        raise ValueError(f"resamples must be a positive integer, got {resamples!r}")
    keep = ~np.isnan(v)
    v, g = v[keep], g[keep]
    if v.size == 0:
        raise ValueError("block_bootstrap_median needs at least one value")
    _, inv = np.unique(g, return_inverse=True)
    n_groups = int(inv.max()) + 1
    order = np.argsort(v, kind="stable")
    v, inv = v[order], inv[order]
    # below[b, j]: how many values of group b are among the j + 1 smallest
    below = np.zeros((n_groups, v.size), dtype=np.int32)
    below[inv, np.arange(v.size)] = 1
    np.cumsum(below, axis=1, out=below)
    size = below[:, -1].astype(np.int64)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, n_groups, size=(int(resamples), n_groups))
    counts = np.zeros((int(resamples), n_groups), dtype=np.int64)
    np.add.at(counts, (np.arange(int(resamples))[:, None], picks), 1)
    total = counts @ size

    def kth(k: NDArray[np.int_]) -> NDArray[np.float64]:
        # the k-th smallest (1-based) pooled value of each resample, by bisection on the index
        lo = np.zeros(len(k), dtype=np.int64)
        hi = np.full(len(k), v.size - 1)
        while np.any(lo < hi):
            mid = (lo + hi) // 2
            pooled = np.einsum("rg,gr->r", counts, below[:, mid])
            right = pooled < k
            lo, hi = np.where(right, mid + 1, lo), np.where(right, hi, mid)
        return v[lo]

    meds = 0.5 * (kth((total + 1) // 2) + kth(total // 2 + 1))
    q = np.quantile(meds, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(np.median(v)), float(q[0]), float(q[1])


def paired_block_test(a: ArrayLike, b: ArrayLike, groups: ArrayLike) -> dict:
    """Do two methods err alike? Wilcoxon's signed-rank test on per-block medians.

    Each action block gives one pair: the medians of ``a`` and of ``b`` over its
    steps. The test is two-sided.

    Parameters
    ----------
    a, b : array_like
        ``(S,)`` per-step errors of two methods on the same steps.
    groups : array_like
        ``(S,)`` the block of each step.

    Returns
    -------
    dict
        ``n`` (blocks), ``median_difference`` (of the per-block ``a - b``),
        ``a_lower`` (blocks where ``a`` is lower), ``p`` (two-sided).
    """
    x = np.asarray(a, dtype=float)
    y = np.asarray(b, dtype=float)
    if x.shape != y.shape:
        raise ValueError(f"a and b must be paired, got shapes {x.shape} and {y.shape}")
    d = block_medians(x, groups) - block_medians(y, groups)
    if d.size < 2:
        raise ValueError("a paired test needs at least two blocks")
    p = 1.0 if np.all(d == 0) else float(wilcoxon(d).pvalue)
    return {
        "n": int(d.size),
        "median_difference": float(np.median(d)),
        "a_lower": int(np.sum(d < 0)),
        "p": p,
    }


@dataclass
class Evaluation:
    """Every method's predictions on one run (:func:`evaluate`).

    Attributes
    ----------
    steps : Steps
        The run's steps.
    predictions : dict
        ``{method key: (S, 16) predictions}`` (keys of :data:`METHODS`).
    dr_k : list of float
        The DR decay ``k L`` chosen on each fold.
    followed_shapes : numpy.ndarray
        ``(S, NODES, 2)`` the followed ARAP model's shape at each step's start.
    followed_unconverged : int
        Settles of the followed model that did not converge.
    """

    steps: Steps
    predictions: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    dr_k: list[float] = field(default_factory=list)
    followed_shapes: NDArray[np.float64] | None = None
    followed_unconverged: int = 0

    def scores(self, method: str) -> tuple[NDArray, NDArray]:
        """Per-step cosine and relative error of a method (:func:`scores`)."""
        _check_method(method)
        return scores(self.predictions[method], self.steps.motion)


def frame_checks(run: yu2023.Run, every: int = 5) -> dict:
    """The frame conversions checked against a run's own data.

    * ``turn``: the largest ``|omega dt - (beta[t+1] - beta[t])|`` [rad], with
      ``beta`` from the quaternions (:func:`asapbook.datasets.yu2023.gripper_angle`)
      and ``omega`` from the stored angular velocities
      (:func:`asapbook.datasets.yu2023.planar_twist`);
    * ``chord``: the 1 % quantile of the cosine between the gripper angle and
      the chord from the end to the next feature, at both ends [–];
    * ``derived``, ``flipped``, ``unscaled``: the median relative error of the
      offline ASAP prediction (every ``every``-th step) with the derived
      gripper velocities, with the turns' sign flipped, and with the angular
      velocity left in the file's units of 2 pi rad/s.

    Parameters
    ----------
    run : asapbook.datasets.yu2023.Run
        A loaded run.
    every : int, optional
        Step between the steps predicted.

    Returns
    -------
    dict
        The five numbers.
    """
    st = steps(run)
    rest, rig, sv = model_rod(st)
    src = OfflineASAP(rest, rig, sv)
    rows = np.arange(0, len(st), int(every))

    def rel(scale: Sequence[float]) -> float:
        alt = replace(st, velocities=st.velocities * np.tile(scale, 2))
        return float(np.median(scores(predict(src, alt, rows=rows), st.motion[rows])[1]))

    dbeta = np.diff(run.poses[:, :, 2], axis=0)
    turn = np.angle(np.exp(1j * (dbeta - run.twists[1:, :, 2] * yu2023.DT)))
    chord = run.features[:, [1, -1]] - run.features[:, [0, -2]]
    cos = np.cos(np.arctan2(chord[..., 1], chord[..., 0]) - run.poses[:, :, 2])
    return {
        "turn": float(np.abs(turn).max()),
        "chord": float(np.quantile(cos, 0.01)),
        "derived": rel([1.0, 1.0, 1.0]),
        "flipped": rel([1.0, 1.0, -1.0]),
        "unscaled": rel([1.0, 1.0, 1.0 / yu2023.ANGULAR_UNIT]),
    }


def pooled(evals: dict[int, Evaluation], method: str) -> tuple[NDArray, NDArray, NDArray]:
    """A method's per-step cosines and relative errors over several runs, with their blocks.

    Parameters
    ----------
    evals : dict
        ``{dlo: Evaluation}``.
    method : str
        A key of :data:`METHODS`.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, numpy.ndarray)
        Cosines, relative errors and groups ``100 dlo + block`` (one per action).
    """
    _check_method(method)
    if not evals:
        raise ValueError("pooled needs at least one evaluation")
    cos, rel, groups = [], [], []
    for dlo, ev in evals.items():
        c, r = ev.scores(method)
        cos.append(c)
        rel.append(r)
        groups.append(100 * int(dlo) + ev.steps.blocks)
    return np.concatenate(cos), np.concatenate(rel), np.concatenate(groups)


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}: the methods are {list(METHODS)}")


def summarise(
    evals: dict[int, Evaluation], methods: Sequence[str] = tuple(METHODS), seed: int = 0
) -> dict:
    """Median cosine and relative error with block-bootstrap intervals, per run and pooled.

    Parameters
    ----------
    evals : dict
        ``{dlo: Evaluation}``.
    methods : sequence of str, optional
        Keys of :data:`METHODS`.
    seed : int, optional
        Seed of every bootstrap.

    Returns
    -------
    dict
        ``{(method, dlo or "all"): {"cos": (median, lo, hi), "rel": (median, lo, hi),
        "worse": share of steps with a relative error above 1}}``.
    """
    out = {}
    for m in methods:
        for dlo, ev in evals.items():
            c, r = ev.scores(m)
            out[m, dlo] = _summary(c, r, ev.steps.blocks, seed)
        c, r, g = pooled(evals, m)
        out[m, "all"] = _summary(c, r, g, seed)
    return out


def _summary(cos, rel, groups, seed) -> dict:
    return {
        "cos": block_bootstrap_median(cos, groups, seed=seed),
        "rel": block_bootstrap_median(rel, groups, seed=seed),
        "worse": float(np.mean(rel > 1)),
    }


def since_change(evals: dict[int, Evaluation], method: str) -> NDArray[np.float64]:
    """Median relative error by the number of steps since the action changed, pooled.

    Returns
    -------
    numpy.ndarray
        ``(BLOCK,)``: entry ``j`` is the median over the steps ``j`` steps into
        their action (``j = 0``: the step on which a new action starts).

    Parameters
    ----------
    evals : dict
        ``{dlo: Evaluation}``.
    method : str
        A key of :data:`METHODS`.
    """
    _, rel, _ = pooled(evals, method)
    into = np.concatenate([np.arange(len(ev.steps)) % yu2023.BLOCK for ev in evals.values()])
    return np.array([np.median(rel[into == j]) for j in range(yu2023.BLOCK)])


def by_deformation(
    evals: dict[int, Evaluation], method: str, edges: Sequence[float], seed: int = 0
) -> list[tuple[float, float, float, int]]:
    """Median relative error by deformation (end-to-end distance / length), pooled.

    Parameters
    ----------
    evals : dict
        ``{dlo: Evaluation}``.
    method : str
        A key of :data:`METHODS`.
    edges : sequence of float
        Bin edges of :attr:`Steps.deformation`, increasing.
    seed : int, optional
        Seed of the block bootstraps.

    Returns
    -------
    list of (float, float, float, int)
        Per bin: median, lower and upper bound (block bootstrap over the
        actions with steps in the bin) and the number of steps.
    """
    e = np.asarray(edges, dtype=float)
    if e.ndim != 1 or e.size < 2 or np.any(np.diff(e) <= 0):
        raise ValueError(f"edges must be at least two increasing numbers, got {edges!r}")
    _, rel, groups = pooled(evals, method)
    d = np.concatenate([ev.steps.deformation for ev in evals.values()])
    out = []
    for lo, hi in pairwise(e):
        inside = (d >= lo) & (d < hi)
        if not inside.any():
            raise ValueError(f"no step has a deformation in [{lo:g}, {hi:g})")
        out.append(
            (*block_bootstrap_median(rel[inside], groups[inside], seed=seed), int(inside.sum()))
        )
    return out


def along_rod(
    evals: dict[int, Evaluation], method: str, seed: int = 0
) -> list[tuple[float, float, float]]:
    """Median relative error of each interior feature, ``|p_i - a_i| / |a_i|``, pooled.

    Parameters
    ----------
    evals : dict
        ``{dlo: Evaluation}``.
    method : str
        A key of :data:`METHODS`.
    seed : int, optional
        Seed of the block bootstraps.

    Returns
    -------
    list of (float, float, float)
        Per interior feature (1 to 8): median and block-bootstrap interval.
    """
    _check_method(method)
    err, groups = [], []
    for dlo, ev in evals.items():
        p = ev.predictions[method].reshape(len(ev.steps), -1, 2)
        a = ev.steps.motion.reshape(len(ev.steps), -1, 2)
        err.append(np.linalg.norm(p - a, axis=2) / np.linalg.norm(a, axis=2))
        groups.append(100 * int(dlo) + ev.steps.blocks)
    e, g = np.concatenate(err), np.concatenate(groups)
    return [block_bootstrap_median(e[:, i], g, seed=seed) for i in range(e.shape[1])]


def tracking_gap(ev: Evaluation) -> NDArray[np.float64]:
    """How far the followed model's interior features are from the measured ones, per step.

    Parameters
    ----------
    ev : Evaluation
        One run's evaluation (with the followed model's shapes).

    Returns
    -------
    numpy.ndarray
        ``(S,)`` mean distance over the 8 interior features, over the rod's length [–].
    """
    if ev.followed_shapes is None:
        raise ValueError("the evaluation has no followed model's shapes")
    nodes = ev.followed_shapes.shape[1]
    per = (nodes - 1) // (yu2023.N_FEATURES - 1)
    model = ev.followed_shapes[:, ::per]
    st = ev.steps
    gap = np.linalg.norm(model[:, 1:-1] - st.features[:, 1:-1], axis=2).mean(axis=1)
    return gap / st.length


def shape_diagnostics(ev: Evaluation, every: int = 20) -> dict:
    """Are the shapes online ARAP and the followed model linearise at ARAP equilibria?

    On every ``every``-th step: :func:`arap_diagnostics` of the measured shape
    (:func:`full_shape`) and of the followed model's shape, and how far the
    model's features are from the measured ones.

    Parameters
    ----------
    ev : Evaluation
        One run's evaluation (with the followed model's shapes).
    every : int, optional
        Step between the steps examined, at least 1.

    Returns
    -------
    dict
        ``measured_scale``, ``followed_scale`` (median triad scales),
        ``measured_indefinite``, ``followed_indefinite`` (shares of the steps
        with an indefinite ARAP Hessian), ``tracking`` (median over the steps of
        the mean distance of the model's interior features from the measured
        ones, over the length [–]).
    """
    st = ev.steps
    rest, rig, _ = model_rod(st, ev.followed_shapes.shape[1])
    rows = np.arange(0, len(st), int(every))
    nodes = ev.followed_shapes.shape[1]
    measured = np.stack([full_shape(st.features[t], nodes) for t in rows])
    s1, i1 = arap_diagnostics(measured, rest, rig)
    s2, i2 = arap_diagnostics(ev.followed_shapes[rows], rest, rig)
    gap = tracking_gap(ev)
    return {
        "measured_scale": float(np.median(s1)),
        "followed_scale": float(np.median(s2)),
        "measured_indefinite": float(np.mean(i1)),
        "followed_indefinite": float(np.mean(i2)),
        "tracking": float(np.median(gap)),
    }


def evaluate(run: yu2023.Run, nodes: int = NODES) -> Evaluation:
    """Every source and baseline of :data:`METHODS` on one run.

    Parameters
    ----------
    run : asapbook.datasets.yu2023.Run
        A loaded run.
    nodes : int, optional
        Nodes of the model rod.

    Returns
    -------
    Evaluation
        Predictions on every step.
    """
    st = steps(run, nodes)
    rest, rig, sv = model_rod(st, nodes)
    ev = Evaluation(steps=st)
    P = ev.predictions
    P["asap"] = predict(OfflineASAP(rest, rig, sv), st)
    P["arap-rest"] = predict(RestARAP(rest, rig, sv), st)
    P["dr"], ev.dr_k = dr_cross_validated(st, nodes=nodes)
    P["online-arap"] = predict(OnlineARAP(rest, rig, sv), st, observe=True, nodes=nodes)
    k = float(np.median(ev.dr_k)) / st.length
    P["broyden"] = predict(Broyden(rest, rig, sv, k=k), st, observe=True, nodes=nodes)
    X = st.node_motion
    P["ls-in"] = X @ fit_constant(st).T
    P["ls-cv"] = cross_validated_constant(st)
    P["followed-arap"], ev.followed_shapes, ev.followed_unconverged = follow(
        FollowedARAP(rest, rig, sv), st
    )
    P["ends"] = ends_mean(st)
    P["carried"] = carried(st)
    P["last"] = last_motion(st)
    return ev
