"""The closed loop in space: laws (11) and (13) in 3-D run against a quasi-static rod.

The 3-D counterpart of :func:`asap.simulate`, reduced to what a run in space needs.
Each control step senses the servoed nodes of the rod's current shape (the true
positions: no sensing noise or delay), asks the controller
(:class:`asap.space.ShapeController3D`) for the gripper velocities, moves the
grippers by ``dt`` times them and lets the rod settle (``plant.equilibrium``):

* a position gripper (law (11)) moves its node by ``dt * v``;
* a pose gripper (law (13)) moves its two nodes rigidly by its twist
  ``[v, omega]``: the midpoint ``c`` by ``dt * v`` and each node about it by the
  rotation of ``dt * omega`` (Rodrigues' formula), so the grip length is kept;
* anchored nodes stay where they start.

A run arrives, and stops, once the true ``||e_s||`` has been within ``tol`` on
``settle`` consecutive steps (the benchmark's arrival rule; ``settle = 1`` is the first
step within ``tol``), and otherwise ends with its budget, or when the command or the
shape stops being finite. The settle rule is not an equation of the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import as_count, as_positive
from .control import ShapeController3D
from .model import _as_points3

__all__ = ["SpaceRecord", "rotate_about", "simulate_3d"]

#: What can become of a run in space.
OUTCOMES = ("arrived", "out of budget", "diverged")


@dataclass(frozen=True)
class SpaceRecord:
    """One closed-loop run in space (:func:`simulate_3d`).

    Attributes
    ----------
    errors : numpy.ndarray
        ``(K + 1,)`` true ``||e_s||`` [m] after ``k`` control steps, ``k = 0 ... K``.
    shapes : numpy.ndarray
        ``(K + 1, n, 3)`` shapes of the rod [m].
    outcome : str
        One of ``OUTCOMES``: ``"arrived"``, ``"out of budget"``, ``"diverged"``.
    steps : int
        Control steps taken (``K``).
    arrived_at : int or None
        The first of the ``settle`` consecutive steps within ``tol`` that ended the run.
    settle_converged : numpy.ndarray
        ``(K,)`` whether each settle of the rod met its force balance.
    """

    errors: NDArray[np.float64]
    shapes: NDArray[np.float64]
    outcome: str
    steps: int
    arrived_at: int | None
    settle_converged: NDArray[np.bool_]

    @property
    def converged(self) -> bool:
        """Whether the run arrived."""
        return self.outcome == "arrived"


def rotate_about(points: ArrayLike, centre: ArrayLike, rotation: ArrayLike) -> NDArray[np.float64]:
    """Turn ``points`` about ``centre`` by the rotation vector ``rotation`` (Rodrigues).

    The finite motion a pose gripper's twist ``[v, omega]`` of eq. (12) in 3-D makes
    over one control step: ``rotation = dt * omega``.

    Parameters
    ----------
    points : array_like
        ``(m, 3)`` positions [m].
    centre : array_like
        ``(3,)`` the centre of the rotation [m].
    rotation : array_like
        ``(3,)`` rotation vector [rad]: its direction the axis, its norm the angle.

    Returns
    -------
    numpy.ndarray
        ``(m, 3)`` the turned positions [m].

    Examples
    --------
    >>> turn = [0.0, 0.0, np.pi / 2]  # a quarter turn about z
    >>> rotate_about([[1.0, 0.0, 0.0]], np.zeros(3), turn).round(12) + 0.0
    array([[0., 1., 0.]])
    """
    p = _as_points3(points, "points")
    c = _as_points3(centre, "centre", n=1)[0]
    w = _as_points3(rotation, "rotation (a rotation vector [rad])", n=1)[0]
    angle = float(np.linalg.norm(w))
    if angle == 0.0:
        return p.copy()
    k = w / angle
    r = p - c
    cos, sin = np.cos(angle), np.sin(angle)
    turned = r * cos + np.cross(k, r) * sin + np.outer(r @ k, k) * (1.0 - cos)
    return c + turned


def simulate_3d(
    controller: ShapeController3D,
    plant,
    targets: ArrayLike,
    *,
    dt: float = 0.1,
    steps: int = 1200,
    tol: float = 1e-3,
    settle: int = 1,
    initial: ArrayLike | None = None,
) -> SpaceRecord:
    """Run law (11) or law (13) in 3-D against a quasi-static rod until it arrives.

    Parameters
    ----------
    controller : ShapeController3D
        The controller: its ``gripped`` (law (11)) or ``grippers`` (law (13)) and
        ``anchored`` nodes are the rod's constrained nodes.
    plant : object
        A rod in space with ``constrained`` (exactly the controller's held nodes, in
        their order, then its anchored ones), ``shape`` (``(n, 3)``) and
        ``equilibrium(placed)``: :class:`asap.space.ASAPRod3D` or
        :class:`asap.space.mujoco_rod_3d.MujocoRod3D`.
    targets : array_like
        ``(n_s, 3)`` target positions of the servoed nodes [m].
    dt : float, optional
        Control period [s].
    steps : int, optional
        Step budget.
    tol : float, optional
        Tolerance [m] on the true ``||e_s||``.
    settle : int, optional
        Consecutive steps within ``tol`` that make an arrival.
    initial : array_like, optional
        The rod's ``(n, 3)`` shape at the start, an equilibrium of the plant (default:
        ``plant.shape``; :class:`asap.space.ASAPRod3D` keeps none, so give it).

    Returns
    -------
    SpaceRecord

    Raises
    ------
    ValueError
        If ``controller`` is not a :class:`ShapeController3D`, the plant's constrained
        nodes are not the controller's held and anchored nodes in that order, the
        targets are not ``(n_s, 3)`` finite numbers, or a setting is out of range.
    """
    if not isinstance(controller, ShapeController3D):
        raise ValueError(
            f"controller must be an asap.space.ShapeController3D, got {type(controller).__name__}"
        )
    dt = as_positive(dt, "dt")
    steps = as_count(steps, "steps")
    tol = as_positive(tol, "tol", allow_zero=True)
    settle = as_count(settle, "settle (a number of consecutive steps)", minimum=1)
    held, anchored = list(controller.gripped), list(controller.anchored)
    if list(getattr(plant, "constrained", [])) != held + anchored:
        raise ValueError(
            f"the plant's constrained nodes {list(getattr(plant, 'constrained', []))} must be "
            f"the controller's held nodes then its anchored ones, {held + anchored}"
        )
    servoed = list(controller.servoed)
    tgt = _as_points3(targets, "targets", n=len(servoed))
    if initial is None:
        if not hasattr(plant, "shape"):
            raise ValueError(
                "the plant keeps no shape: give initial, the rod's (n, 3) shape at the start"
            )
        initial = plant.shape
    q = _as_points3(initial, "initial (the rod's shape at the start)", n=controller.model.n)
    pairs = None if controller.grippers is None else np.array(controller.grippers)
    held_pos = q[held].copy()
    anchors = q[anchored].copy()
    errors, shapes, settled = [], [q.copy()], []
    run = 0
    outcome, arrived_at = "out of budget", None
    for k in range(steps + 1):
        e = float(np.linalg.norm(q[servoed] - tgt))
        errors.append(e)
        if not np.isfinite(e):
            outcome = "diverged"
            break
        run = run + 1 if e <= tol else 0
        if run >= settle:
            outcome, arrived_at = "arrived", k - settle + 1
            break
        if k == steps:
            break
        if pairs is None:
            v = controller.velocity(q[servoed], tgt)
            held_pos = held_pos + dt * v
        else:
            nodes = held_pos.reshape(-1, 2, 3)
            v = controller.velocity(q[servoed], tgt, nodes)
            moved = [
                rotate_about(pair, pair.mean(axis=0), dt * w[3:]) + dt * w[:3]
                for pair, w in zip(nodes, v, strict=True)
            ]
            held_pos = np.concatenate(moved)
        if not np.all(np.isfinite(held_pos)):
            outcome = "diverged"
            break
        q = plant.equilibrium(np.vstack([held_pos, anchors]) if anchored else held_pos)
        shapes.append(q.copy())
        settled.append(bool(getattr(plant, "converged", True)))
    return SpaceRecord(
        errors=np.array(errors),
        shapes=np.array(shapes),
        outcome=outcome,
        steps=len(errors) - 1,
        arrived_at=arrived_at,
        settle_converged=np.array(settled, dtype=bool),
    )
