"""The Jacobian sources the ASAP Jacobian is compared with (:mod:`asap.control.sources`).

Each controller is run in closed loop on both simulated rods (the ARAP rod of
Sect. V-A and the elastic rod) with law (11) and law (13), towards targets
that the plant itself reached, and each one's Jacobian is checked against a
computation that does not share its code: the Schur complement of the ARAP
Hessian through :func:`asap.servo_jacobian`, finite differences of the
plant's equilibrium, the closed form of diminishing rigidity, and the secant
condition of Broyden's update.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import asap
from asap import CONTROLLERS, Broyden, DiminishingRigidity, OnlineARAP, Oracle, make_controller
from asap import arc_rod as rest_shape

N = 20
#: a nearly inextensible elastic rod (the book's stiffness); plants report a solve that does
#: not settle instead of raising
PLANT_OPTIONS = {"arap": {"strict": False}, "elastic": {"EA": 4e5, "EI": 1.0, "strict": False}}


def make_plant(kind, rest, constrained):
    return asap.plants.make_plant(kind, rest, constrained, **PLANT_OPTIONS[kind])


S = np.array([[0.0, -1.0], [1.0, 0.0]])

# the two set-ups of the paper: position grippers at both ends (law 11), and a pose
# gripper at one end with the other end anchored (law 13)
SETUPS = {
    "ends": dict(gripped=[0, N - 1], grippers=None, anchored=[], servoed=[6, 13]),
    "pose": dict(gripped=None, grippers=[(N - 2, N - 1)], anchored=[0, 1], servoed=[10]),
}


def constrained(setup) -> list[int]:
    held = (
        setup["gripped"] if setup["grippers"] is None else [i for p in setup["grippers"] for i in p]
    )
    return list(held) + list(setup["anchored"])


def grip_length(rest, setup) -> float:
    i, j = setup["grippers"][0]
    return float(np.hypot(*(rest[j] - rest[i])))


def held_positions(rest, setup, state, anchors) -> np.ndarray:
    """Constrained-node positions (plant order) for a gripper state: gripped positions or a pose."""
    if setup["grippers"] is None:
        held = np.asarray(state, float).reshape(-1, 2)
    else:
        held = asap.gripped_nodes_from_pose(np.ravel(state), grip_length(rest, setup))
    return np.vstack([held, anchors]) if len(anchors) else held


def start_state(rest, setup) -> np.ndarray:
    if setup["grippers"] is None:
        return rest[setup["gripped"]].copy()
    i, j = setup["grippers"][0]
    return asap.gripper_pose(rest[i], rest[j])[None]


GOAL_MOVE = {
    "ends": np.array([[0.0, 0.05], [-0.03, -0.04]]),
    "pose": np.array([[-0.04, 0.05, 0.3]]),
}


def reachable(plant_kind: str, family: str, curvature: float = 1.0, moves: int = 10):
    """A target the plant reaches: its grippers driven in ``moves`` small steps to a
    nearby configuration, the servoed positions recorded there. Returns
    ``(rest, setup, target, deformed_plant)``."""
    setup = SETUPS[family]
    rest = rest_shape(N, 1.0, curvature)
    plant = make_plant(plant_kind, rest, constrained(setup))
    start = start_state(rest, setup)
    goal = start + GOAL_MOVE[family]
    anchors = rest[setup["anchored"]]
    for s in np.linspace(0.0, 1.0, moves + 1)[1:]:
        q = plant.equilibrium(held_positions(rest, setup, (1 - s) * start + s * goal, anchors))
        assert getattr(plant, "converged", True)
    return rest, setup, q[setup["servoed"]].copy(), plant


def controller(name, rest, setup, plant=None, **kw):
    rig = asap.Rig(
        gripped=setup["gripped"] or (), grippers=setup["grippers"] or (), anchored=setup["anchored"]
    )
    if name == "oracle":
        kw["plant"] = plant
    return make_controller(name, rest, setup["servoed"], rig, **kw)


def run(name, plant_kind, family, curvature=1.0):
    rest, setup, target, _ = reachable(plant_kind, family, curvature)
    plant = make_plant(plant_kind, rest, constrained(setup))  # a fresh plant, at rest
    ctrl = controller(name, rest, setup, plant)
    rec = asap.simulate(
        ctrl,
        plant,
        target,
        dt=0.2,
        steps=200,
        tol=1e-4,
        max_speed=0.1,
        max_rate=0.5 if family == "pose" else None,
        max_strain=0.02,
    )
    return ctrl, rec


# --------------------------------------------------------------------------
# closed loop
# --------------------------------------------------------------------------


@pytest.mark.parametrize("plant_kind", ["arap", "elastic"])
@pytest.mark.parametrize("family", ["ends", "pose"])
@pytest.mark.parametrize("name", CONTROLLERS)
def test_every_controller_runs_on_both_plants_and_laws(name, plant_kind, family):
    ctrl, rec = run(name, plant_kind, family)
    assert ctrl.law == (11 if family == "ends" else 13)
    assert np.all(np.isfinite(rec.shapes)) and np.all(np.isfinite(rec.velocities))
    assert rec.plant_converged.all() and not rec.blocked
    assert rec.error_norm[0] > 0.02  # a real task: the servoed points must move by centimetres
    if (name in ("oracle", "arap") and plant_kind == "arap") or name == "asap":
        # the exact Jacobian (oracle; online ARAP is exact on the ARAP rod), and ASAP on a
        # mild, fully actuated task (law 11: 4 features, 4 inputs; law 13: 2 features, 3 inputs)
        assert rec.converged, (name, rec.residual)
    else:
        # no guarantee for the other Jacobians: they must at least make good progress
        assert rec.residual < 0.01 * rec.error_norm[0], (name, rec.residual)


@pytest.mark.parametrize("family", ["ends", "pose"])
def test_online_arap_equals_the_oracle_on_the_arap_rod(family):
    """On the ARAP rod, clean sensing, the online ARAP Jacobian is the plant's own:
    the two closed loops are the same run."""
    _, a = run("arap", "arap", family)
    _, o = run("oracle", "arap", family)
    assert a.steps == o.steps
    assert np.allclose(a.shapes, o.shapes, atol=1e-9)


# --------------------------------------------------------------------------
# Jacobians against independent computations
# --------------------------------------------------------------------------


@pytest.mark.parametrize("family", ["ends", "pose"])
def test_online_arap_jacobian_is_the_schur_complement_of_the_arap_hessian(family):
    rest, setup, _, plant = reachable("elastic", family)  # any deformed shape will do
    shape = plant.shape.copy()
    ctrl = controller("arap", rest, setup)
    assert isinstance(ctrl.source, OnlineARAP)
    ctrl.observe(shape, None)
    # independent route: eq. (9) applied to -H (H the sparse ARAP Hessian at the shape),
    # through the generic Schur-complement branch of servo_jacobian
    H = asap.arap_hessian(shape, rest)
    Jsg = asap.schur_servo_jacobian(sp.csr_matrix(-H), ctrl.gripped + ctrl.anchored, ctrl.servoed)
    Jsg = Jsg[:, : 2 * len(ctrl.gripped)]
    if family == "ends":
        J = ctrl.jacobian()
    else:
        i, j = setup["grippers"][0]
        poses = asap.gripper_pose(shape[i], shape[j])[None]
        J = ctrl.jacobian(poses)
        Jgp = asap.gripper_jacobian(poses[0, 2], grip_length(rest, setup))  # eq. (12)
        Jsg = Jsg @ Jgp
    assert np.allclose(J, Jsg, rtol=1e-8, atol=1e-10 * np.abs(Jsg).max())
    # and it is not the offline ASAP Jacobian: the shape is deformed
    assert not np.allclose(ctrl.source._Jg, controller("asap", rest, setup).J_sg, atol=1e-3)


def test_a_singular_hessian_is_refused_by_the_plant_and_skipped_by_online_arap(monkeypatch):
    rest, setup, _, plant = reachable("elastic", "ends")
    shape = plant.shape.copy()
    ctrl = controller("arap", rest, setup)
    ctrl.observe(shape, None)
    J = ctrl.jacobian().copy()
    model = ctrl.source._model
    # a Hessian of zeros: singular, so neither the Cholesky nor the pivoted LU solve succeeds
    real = model._asm.assemble
    monkeypatch.setattr(model._asm, "assemble", lambda blocks: 0.0 * real(blocks))
    with pytest.raises(asap.PlantError, match="singular"):
        model.equilibrium_jacobian()
    ctrl.observe(rest, None)  # the Jacobian at rest would differ from the one at `shape`
    assert ctrl.source.kept == 1
    assert np.array_equal(ctrl.jacobian(), J)
    monkeypatch.setattr(model._asm, "assemble", real)
    ctrl.observe(rest, None)
    assert ctrl.source.kept == 1
    assert not np.allclose(ctrl.jacobian(), J, atol=1e-6)


def plant_fd_jacobian(plant, rest, setup, state, eps=1e-6) -> np.ndarray:
    """d(servoed positions)/d(gripper state) by central differences of the plant's equilibrium."""
    saved = plant.shape.copy()
    anchors = saved[setup["anchored"]]
    flat = np.asarray(state, float).ravel()
    cols = []
    for j in range(flat.size):
        out = []
        for sgn in (1.0, -1.0):
            st = flat.copy()
            st[j] += sgn * eps
            plant.shape = saved.copy()
            q = plant.equilibrium(held_positions(rest, setup, st, anchors))
            out.append(q[setup["servoed"]].ravel())
        cols.append((out[0] - out[1]) / (2 * eps))
    plant.shape = saved
    return np.array(cols).T


@pytest.mark.parametrize("plant_kind", ["arap", "elastic"])
@pytest.mark.parametrize("family", ["ends", "pose"])
def test_oracle_jacobian_is_the_derivative_of_the_plant_equilibrium(plant_kind, family):
    rest, setup, _, plant = reachable(plant_kind, family)
    if family == "ends":
        state = plant.shape[setup["gripped"]].copy()
    else:
        i, j = setup["grippers"][0]
        state = asap.gripper_pose(plant.shape[i], plant.shape[j])[None]
    ctrl = controller("oracle", rest, setup, plant)
    assert isinstance(ctrl.source, Oracle)
    ctrl.observe(plant.shape, state)
    J = ctrl.jacobian(state if family == "pose" else None)
    Jfd = plant_fd_jacobian(plant, rest, setup, state)
    assert np.allclose(J, Jfd, rtol=1e-5, atol=1e-6 * np.abs(Jfd).max())


def test_oracle_finite_differences_on_the_linear_asap_plant():
    """A plant without an analytic Jacobian (the linear ASAP rod) takes the oracle's
    finite-difference route; there the exact answer is the constant J_sg of eq. (9)."""
    rest = rest_shape(N, 1.0, 1.0)
    for family in ("ends", "pose"):
        setup = SETUPS[family]
        plant = asap.ASAPRod(rest, constrained(setup))
        state = start_state(rest, setup) + (GOAL_MOVE[family])
        plant.equilibrium(held_positions(rest, setup, state, rest[setup["anchored"]]))
        oracle = controller("oracle", rest, setup, plant)
        oracle.observe(plant.shape, state)
        exact = controller("asap", rest, setup)
        poses = state if family == "pose" else None
        assert np.allclose(oracle.jacobian(poses), exact.jacobian(poses), atol=1e-7)


def arc_length_reference(rest, i, j) -> float:
    lo, hi = sorted((i, j))
    return float(sum(np.hypot(*(rest[k + 1] - rest[k])) for k in range(lo, hi)))


@pytest.mark.parametrize("k", [0.0, 1.5, 5.0])
def test_diminishing_rigidity_closed_form_law_11(k):
    rest = rest_shape(N, 1.0, 1.0)
    setup = SETUPS["ends"]
    ctrl = controller("dr", rest, setup, k=k)
    assert isinstance(ctrl.source, DiminishingRigidity)
    J = ctrl.jacobian()
    for a, s in enumerate(setup["servoed"]):
        for h, g in enumerate(setup["gripped"]):
            block = J[2 * a : 2 * a + 2, 2 * h : 2 * h + 2]
            assert np.allclose(
                block, np.exp(-k * arc_length_reference(rest, s, g)) * np.eye(2), atol=1e-14
            )
    if k == 0.0:  # rigid: every block is the identity
        assert np.allclose(J, np.kron(np.ones((2, 2)), np.eye(2)))


@pytest.mark.parametrize("k", [0.0, 2.0])
def test_diminishing_rigidity_closed_form_law_13(k):
    rest = rest_shape(N, 1.0, 1.0)
    setup = SETUPS["pose"]
    ctrl = controller("dr", rest, setup, k=k)
    i, j = setup["grippers"][0]
    pose = asap.gripper_pose(rest[i], rest[j]) + np.array([0.02, -0.01, 0.1])
    q_s = rest[setup["servoed"]] + 0.01
    J = ctrl.jacobian(pose[None], q_s)  # the rotation column uses the sensed points
    s = setup["servoed"][0]
    w = np.exp(-k * min(arc_length_reference(rest, s, i), arc_length_reference(rest, s, j)))
    assert np.allclose(J[:, :2], w * np.eye(2))

    # the rotation column: a rigid rotation of the point about the gripper centre,
    # differentiated numerically, weighted by exp(-k d)
    def rigid(beta):
        c, sn = np.cos(beta - pose[2]), np.sin(beta - pose[2])
        return pose[:2] + np.array([[c, -sn], [sn, c]]) @ (q_s[0] - pose[:2])

    eps = 1e-6
    col = (rigid(pose[2] + eps) - rigid(pose[2] - eps)) / (2 * eps)
    assert np.allclose(J[:, 2], w * col, atol=1e-9)


@pytest.mark.parametrize("family", ["ends", "pose"])
@pytest.mark.parametrize("alpha", [1.0, 0.5])
def test_broyden_update_satisfies_the_secant_condition(family, alpha):
    rest, setup, _, plant = reachable("arap", family, moves=3)
    ctrl = controller("broyden", rest, setup, alpha=alpha)
    assert isinstance(ctrl.source, Broyden)
    rng = np.random.default_rng(7)

    def state_of(q):
        if family == "ends":
            return q[setup["gripped"]].copy()
        i, j = setup["grippers"][0]
        return asap.gripper_pose(q[i], q[j])[None]

    q0 = plant.shape.copy()
    g0 = state_of(q0)
    ctrl.observe(q0, g0)
    J0 = ctrl.jacobian(g0 if family == "pose" else None).copy()
    dq = rng.normal(0.0, 0.01, g0.shape)
    q1 = plant.equilibrium(held_positions(rest, setup, g0 + dq, q0[setup["anchored"]]))
    g1 = state_of(q1)
    ctrl.observe(q1, g1)
    J1 = ctrl.jacobian(g1 if family == "pose" else None)
    dx = (q1 - q0)[setup["servoed"]].ravel()
    d = (g1 - g0).ravel()
    # J_new dq = alpha dx + (1 - alpha) J_old dq; for alpha = 1 the secant condition J_new dq = dx
    assert np.allclose(J1 @ d, alpha * dx + (1 - alpha) * (J0 @ d), atol=1e-12)
    # a rank-one change: directions orthogonal to dq are mapped as before
    v = rng.normal(size=d.size)
    v -= (v @ d) / (d @ d) * d
    assert np.allclose(J1 @ v, J0 @ v, atol=1e-12)
    # a negligible motion leaves J alone
    ctrl.observe(q1, g1)
    assert np.array_equal(ctrl.jacobian(g1 if family == "pose" else None), J1)


def test_broyden_starts_from_diminishing_rigidity():
    rest = rest_shape(N, 1.0, 0.5)
    setup = SETUPS["ends"]
    b = controller("broyden", rest, setup, k=3.0)
    d = controller("dr", rest, setup, k=3.0)
    assert np.array_equal(b.jacobian(), d.jacobian())
    b.observe(rest, rest[setup["gripped"]])
    assert np.array_equal(b.jacobian(), d.jacobian())
    assert isinstance(b.source.start, DiminishingRigidity)


def test_sensed_nodes():
    rest = rest_shape(N, 1.0, 0.5)
    setup = SETUPS["ends"]
    plant = make_plant("arap", rest, constrained(setup))
    ns = len(setup["servoed"])
    assert controller("dr", rest, setup).sensed_nodes == ns
    assert controller("broyden", rest, setup).sensed_nodes == ns
    assert controller("arap", rest, setup).sensed_nodes == N
    assert controller("oracle", rest, setup, plant).sensed_nodes == N


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------


def test_bad_names_and_parameters_raise():
    rest = rest_shape(N, 1.0, 0.5)
    setup = SETUPS["ends"]
    with pytest.raises(ValueError, match="unknown controller"):
        controller("fem", rest, setup)
    with pytest.raises(ValueError, match="plant"):
        controller("oracle", rest, setup)  # no plant
    for k in (-1.0, np.nan, np.inf):
        with pytest.raises(ValueError):
            controller("dr", rest, setup, k=k)
        with pytest.raises(ValueError):
            controller("broyden", rest, setup, k=k)
    for alpha in (0.0, -0.5, 2.5, np.nan):
        with pytest.raises(ValueError):
            controller("broyden", rest, setup, alpha=alpha)
    wrong = make_plant("arap", rest, [0, N - 2])  # not the controller's nodes
    with pytest.raises(ValueError):
        controller("oracle", rest, setup, wrong)
    plant = make_plant("arap", rest, constrained(setup))
    oracle = controller("oracle", rest, setup, plant)
    with pytest.raises(ValueError, match="observed"):
        oracle.velocity(rest[setup["servoed"]], rest[setup["servoed"]])
    for name in ("asap", "dr", "broyden", "arap"):
        with pytest.raises(ValueError):
            controller(name, rest, setup, gain=-1.0)
        with pytest.raises(ValueError):
            make_controller(
                name, rest, [6], asap.Rig(gripped=[0, N - 1], grippers=[(N - 2, N - 1)])
            )
    pose = controller("dr", rest, SETUPS["pose"])
    with pytest.raises(ValueError):
        pose.jacobian(np.zeros((2, 3)))  # one gripper, two poses
