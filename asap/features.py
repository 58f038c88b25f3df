"""What a controller servoes: a feature of the servoed nodes, its error and its Jacobian.

Three features, one interface (:class:`Feature`):

* :class:`Positions`: the positions of the servoed nodes; the error of eq. (10);
* :class:`Points`: points that are fixed linear combinations of the servoed nodes
  (markers between two nodes, :func:`asap.rod_points`);
* :class:`Pose`: the pose ``[x, y, beta]`` of the point between two adjacent
  servoed nodes (the paper's experiments 1-3, Sect. V-B).

A feature's Jacobian is with respect to the servoed nodes' coordinates; the
control law composes it with the servo Jacobian (9).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import (
    Fixed,
    _plain_array,
    as_array,
    as_count,
    as_points,
    frozen,
    keeps_read_only,
)
from .geometry import point_pose, wrap_angle
from .jacobian import point_pose_jacobian

__all__ = ["Feature", "Points", "Pose", "Positions", "make_feature"]


@runtime_checkable
class Feature(Protocol):
    """A function of the servoed node positions that a controller drives to a target."""

    #: ``"position"`` or ``"pose"``
    kind: str

    @property
    def size(self) -> int:
        """Length of the error vector."""

    def check_target(self, target: ArrayLike) -> NDArray[np.float64]:
        """The target validated and shaped for :meth:`error`."""

    def error(self, q_s: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
        """The error vector at the servoed positions ``q_s`` ``(n_s, 2)``."""

    def jacobian(self, q_s: NDArray[np.float64] | None) -> NDArray[np.float64] | None:
        """Derivative of the feature w.r.t. the stacked servoed coordinates (None: identity)."""

    def points(self, q_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """The servoed points ``(p, 2)`` to draw."""


class Positions:
    """The servoed nodes' positions: eq. (10), ``e_s = q_s - q_sd`` (flattened).

    Parameters
    ----------
    n_servoed : int
        Number of servoed nodes, at least 1 (fixed at construction).
    """

    kind = "position"
    n_servoed = Fixed("the error's size follows it")

    def __init__(self, n_servoed: int) -> None:
        self.n_servoed = as_count(n_servoed, "n_servoed (the number of servoed nodes)", minimum=1)

    @property
    def size(self) -> int:
        return 2 * self.n_servoed

    def check_target(self, target: ArrayLike) -> NDArray[np.float64]:
        return as_points(target, "targets q_sd", n=self.n_servoed)

    def error(self, q_s: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
        return (q_s - target).ravel()

    def jacobian(self, q_s: NDArray[np.float64] | None) -> None:
        return None

    def points(self, q_s: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array(q_s, dtype=float)


@keeps_read_only
class Points:
    """Points ``W q_s`` that are fixed linear combinations of the servoed nodes.

    The error is ``W q_s - p_d`` and the Jacobian ``W kron I_2`` (composed with
    eq. (9) it gives ``(W kron I_2) J_sg``).

    Parameters
    ----------
    weights : array_like
        ``(p, n_s)`` matrix W, one row per point, no row all zero (kept read-only,
        fixed at construction: the Jacobian is built from it).
    n_servoed : int
        Number of servoed nodes (the columns of W).
    """

    kind = "position"
    weights = Fixed("the feature's Jacobian W kron I_2 was built from it")

    def __init__(self, weights: ArrayLike, n_servoed: int) -> None:
        n_servoed = as_count(n_servoed, "n_servoed (the number of servoed nodes)", minimum=1)
        try:
            W = as_array(weights, "weights")
        except ValueError as exc:
            if "NaN" in str(exc):
                raise ValueError("weights contain a NaN or infinite entry") from exc
            raise ValueError("weights must be a (p, n_s) matrix of numbers") from exc
        if W.ndim != 2 or W.shape[1] != n_servoed or W.shape[0] == 0:
            raise ValueError(
                f"weights must be a (p, {n_servoed}) matrix, one row per servoed point and one "
                f"column per servoed node; got shape {np.shape(weights)}"
            )
        if np.any(~W.any(axis=1)):
            raise ValueError("a row of weights is all zero: that point is not on the rod")
        self.weights = frozen(W)
        self._Wk = frozen(np.kron(W, np.eye(2)))

    @property
    def size(self) -> int:
        return 2 * len(self.weights)

    def check_target(self, target: ArrayLike) -> NDArray[np.float64]:
        return as_points(target, "targets q_sd (one per servoed point)", n=len(self.weights))

    def error(self, q_s: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
        return (self.weights @ q_s - target).ravel()

    def jacobian(self, q_s: NDArray[np.float64] | None) -> NDArray[np.float64]:
        return self._Wk

    def points(self, q_s: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.weights @ q_s


class Pose:
    """The pose ``[x, y, beta]`` of the point between two adjacent servoed nodes (Sect. V-B).

    The error is ``[x - x_d, y - y_d, wrap(beta - beta_d)]`` (error_beta of the
    paper) and the Jacobian :func:`asap.point_pose_jacobian`.
    """

    kind = "pose"
    size = 3

    def check_target(self, target: ArrayLike) -> NDArray[np.float64]:
        try:
            t = _plain_array(target, "the pose target").ravel()
        except ValueError as exc:
            if "complex" in str(exc) or "masked" in str(exc):
                raise
            t = None
        if t is None or t.shape != (3,) or not np.all(np.isfinite(t)):
            raise ValueError(f"a pose target must be a finite [x, y, beta], got {target!r}")
        return t

    def error(self, q_s: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
        e = point_pose(q_s[0], q_s[1]) - target
        e[2] = wrap_angle(e[2])
        return e

    def jacobian(self, q_s: NDArray[np.float64] | None) -> NDArray[np.float64]:
        if q_s is None:
            raise ValueError("a pose feature's Jacobian depends on the servoed positions q_s")
        return point_pose_jacobian(q_s[0], q_s[1])

    def points(self, q_s: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array(q_s, dtype=float)


def make_feature(kind: str, servoed: list[int], weights: ArrayLike | None = None) -> Feature:
    """The feature named ``kind`` (``"position"`` or ``"pose"``) of the servoed nodes.

    Parameters
    ----------
    kind : str
        ``"position"`` (with optional ``weights``: :class:`Points`) or ``"pose"``.
    servoed : list of int
        The servoed nodes (validated).
    weights : array_like, optional
        ``(p, n_s)`` weights of :class:`Points`.

    Returns
    -------
    Feature
    """
    if kind not in ("position", "pose"):
        raise ValueError(f"feature must be 'position' or 'pose', got {kind!r}")
    if kind == "pose":
        if weights is not None:
            raise ValueError(
                "weights combine servoed node positions into points: use them with "
                "feature='position'"
            )
        if len(servoed) != 2 or abs(servoed[0] - servoed[1]) != 1:
            raise ValueError(
                "a pose feature is measured from two adjacent servoed nodes (i, i+1); "
                f"got servoed = {servoed}"
            )
        return Pose()
    if weights is not None:
        return Points(weights, len(servoed))
    return Positions(len(servoed))
