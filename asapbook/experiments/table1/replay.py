"""Replaying a Table I experiment in closed loop: law (13) with the ASAP Jacobian on the ARAP rod."""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from asap.control import ShapeController
from asap.geometry import wrap_angle
from asap.loop import LoopSettings, Record, simulate
from asap.plants import fd_equilibrium_jacobian

from .data import Experiment, experiment
from .setup import GEOMETRIES, Geometry, features

__all__ = ["GAIN", "SETTINGS", "arap_jacobian", "closest_equilibrium", "range_split", "replay"]

#: The closed loop of the replay: time step [s], step budget, stopping tolerance on
#: ``||e||``, the robot's speed limits (linear m/s, angular rad/s; :func:`asap.simulate` scales
#: the whole command, keeping its direction), and the largest stretch of the rod the robot may
#: cause (``max_strain``: a force-limited robot holding a nearly inextensible rod).
SETTINGS = LoopSettings(
    dt=0.05, steps=600, tol=1e-4, max_speed=0.05, max_rate=0.2, max_strain=0.005
)

#: Gain k_p of law (13).
GAIN = 1.0


def replay(
    number: int,
    geometry: Geometry | None = None,
    settings: LoopSettings = SETTINGS,
    gain: float = GAIN,
) -> Record:
    """Replay experiment ``number`` in simulation: law (13) with the ASAP Jacobian drives the ARAP rod.

    The rod starts in the equilibrium of the set-up (:data:`GEOMETRIES`, or
    ``geometry``) and the controller servoes Table I's target: the pose of
    the point between the two servoed nodes (experiments 1-3) or the
    positions of the servoed nodes (4-7). The controller knows only the
    rest shape, the servoed positions and the gripper pose.
    """
    exp = experiment(number)
    geo = GEOMETRIES[number] if geometry is None else geometry
    ctrl = geo.controller(exp.feature, gain)
    plant = geo.plant()
    q0 = geo.shape(plant=plant)
    return simulate(ctrl, plant, exp.target_vector, settings, initial=q0)


def arap_jacobian(geo: Geometry, exp: Experiment, shape, grip, h: float = 1e-6) -> np.ndarray:
    """The true Jacobian of the features with respect to the gripper pose on the ARAP rod,
    by central differences around ``shape`` (warm-started there), ``(n_features, 3)``
    (:func:`asap.plants.fd_equilibrium_jacobian`; the angle difference of a pose is wrapped)."""

    def difference(a, b):
        d = a - b
        if exp.feature == "pose":
            d[2] = wrap_angle(a[2] - b[2])
        return d

    return fd_equilibrium_jacobian(
        geo.plant(),
        shape,
        np.asarray(grip, dtype=float).reshape(3),
        geo.constrained_positions,
        lambda q: features(q, geo.servoed, exp.feature).ravel(),
        h=h,
        difference=difference,
    )


def closest_equilibrium(geo: Geometry, exp: Experiment, shape, grip, max_nfev: int = 100):
    """The gripper pose minimising ``||e||`` on the ARAP rod near a given state (the least-squares optimum).

    ``scipy.optimize.least_squares`` over the gripper pose, every equilibrium
    warm-started from ``shape`` (so it stays on that branch); the residual is
    the error vector of the controller (eq. (10), or the pose error).
    Returns ``(grip, e)``.
    """
    plant = geo.plant()
    tgt = exp.target_array

    def fun(g):
        plant.shape = np.array(shape, dtype=float)
        q = plant.equilibrium(geo.constrained_positions(g))
        r = (features(q, geo.servoed, exp.feature) - tgt).ravel()
        if exp.feature == "pose":
            r[2] = wrap_angle(r[2])
        return r

    sol = least_squares(
        fun, np.asarray(grip, dtype=float), x_scale=np.array([0.01, 0.01, 0.1]), max_nfev=max_nfev
    )
    return sol.x, fun(sol.x)


def range_split(controller: ShapeController, shape, grip, target) -> tuple[np.ndarray, np.ndarray]:
    """Split the error ``e`` at a state into ``P e`` and ``(I - P) e`` with ``P = J J^+``,
    J the ASAP Jacobian law (13) inverts there. Law (13) stops moving the gripper exactly
    when ``P e = 0``: what remains lies outside ``range(J)``."""
    q = np.asarray(shape, dtype=float)
    qs = q[list(controller.servoed)]
    e = controller.error(qs, target)
    J = controller.jacobian(np.atleast_2d(np.asarray(grip, dtype=float)), qs)
    Pe = J @ (np.linalg.pinv(J) @ e)
    return Pe, e - Pe
