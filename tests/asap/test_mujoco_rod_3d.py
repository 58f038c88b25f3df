"""Tests of MuJoCo's rod in space as a plant (asap.space.mujoco_rod_3d.MujocoRod3D).

Stress-free rests, the planar reduction to asap.plants.MujocoRod, invariance under rigid
motions, a cantilever's sag against Euler-Bernoulli, the small-motion response against the
3-D model's servo Jacobian (eq. (9)), the spin about a gripper's axis (free, or held), and
bad input.
"""

import importlib
import importlib.util
import subprocess
import sys

import numpy as np
import pytest

import asap

HAS_MUJOCO = importlib.util.find_spec("mujoco") is not None
needs_mujoco = pytest.mark.skipif(
    not HAS_MUJOCO, reason="MuJoCo is not installed (pip install asap[mujoco])"
)

N, L = 21, 0.5


def straight(n=N, length=L):
    return np.c_[np.linspace(0.0, length, n), np.zeros(n), np.zeros(n)]


def helix_arc(n=N, radius=0.15, pitch=0.1, turning=2.0):
    """An arc of a helix (curvature and torsion both nonzero), turning ``turning`` rad."""
    a = np.linspace(0.0, turning, n)
    return np.c_[radius * np.cos(a), radius * np.sin(a), pitch * a / (2.0 * np.pi)]


def planar_arc(n=N, length=L, phi=1.5):
    """Regular polygon of n - 1 sides of length length / (n - 1) turning phi in all (z = 0)."""
    l = length / (n - 1)
    ang = phi / (n - 2) * np.arange(n - 1)
    return np.vstack([[0.0, 0.0], np.cumsum(l * np.c_[np.cos(ang), np.sin(ang)], axis=0)])


def cross_matrix(v):
    """``[v]_x`` with ``[v]_x p = v x p``."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotation(rotvec):
    """Rodrigues' rotation matrix of a rotation vector."""
    v = np.asarray(rotvec, dtype=float)
    angle = float(np.linalg.norm(v))
    K = cross_matrix(v / angle)
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def smallest_rotation(a, b):
    """The rotation about a x b that turns the unit vector a into the unit vector b."""
    K = cross_matrix(np.cross(a, b))
    return np.eye(3) + K + K @ K / (1.0 + float(a @ b))


def angle_about(S, u):
    """The angle of a rotation S that leaves the unit vector u in place, about u."""
    axis = np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]]) / 2.0
    return float(np.arctan2(u @ axis, (np.trace(S) - 1.0) / 2.0))


def rod3d(*args, **kwargs):
    from asap.space.mujoco_rod_3d import MujocoRod3D

    return MujocoRod3D(*args, **kwargs)


# -- import behaviour -------------------------------------------------------------------------
def test_import_asap_space_does_not_import_mujoco():
    code = "import sys, asap, asap.space; assert 'mujoco' not in sys.modules, 'imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_missing_mujoco_gives_an_import_error_naming_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # makes "import mujoco" fail
    monkeypatch.delitem(sys.modules, "asap.space.mujoco_rod_3d", raising=False)
    monkeypatch.delitem(sys.modules, "asap.plants.mujoco_rod", raising=False)
    with pytest.raises(ImportError, match=r"MujocoRod3D needs MuJoCo.*pip install asap\[mujoco\]"):
        importlib.import_module("asap.space.mujoco_rod_3d")


# -- the rest shape is MuJoCo's reference configuration -------------------------------------
@needs_mujoco
@pytest.mark.parametrize("shape", ["straight", "helix"])
@pytest.mark.parametrize("grasp", [[0, N - 1], [0, 1, N - 1], [0, 1, N - 2, N - 1]])
def test_a_rest_shape_left_where_it_is_stays_put(shape, grasp):
    rest = straight() if shape == "straight" else helix_arc()
    rod = rod3d(rest, grasp)
    q = rod.equilibrium(rest[grasp])
    # stress free: MuJoCo keeps the rest curvature (and the helix's torsion) in qpos0
    assert np.abs(q - rest).max() <= 1e-6
    assert rod.converged and rod.residual <= 1e-9


# -- the planar reduction -------------------------------------------------------------------
@needs_mujoco
def test_a_planar_rod_moved_in_its_plane_is_the_planar_plant():
    # Same EA, EI and section: the energy restricted to the plane is the planar plant's (the
    # z forces vanish by symmetry, no edge twists), the warm start is the same (the 3-D ASAP
    # model's in-plane block is the planar A exactly) and so are MuJoCo's regularised Newton
    # steps. Only round-off and the stop rule (a node's move in norm here, per coordinate
    # there) differ, and either settle ends within about tol of the other's: 10 tol.
    rest2 = planar_arc()
    rest3 = np.c_[rest2, np.zeros(N)]
    grasp = [0, 1, N - 1]
    tol = 1e-9
    flat = asap.plants.MujocoRod(rest2, grasp, EA=2e4, EI=0.5, tol=tol)
    space = rod3d(rest3, grasp, EA=2e4, EI=0.5, tol=tol)
    worst, worst_z = 0.0, 0.0
    for s in np.linspace(0.1, 1.0, 10):
        c, si = np.cos(0.3 * s), np.sin(0.3 * s)  # the clamp turns in the plane about node 0
        p = rest2[grasp].copy()
        p[1] = p[0] + np.array([[c, -si], [si, c]]) @ (rest2[1] - rest2[0])
        p[2] += s * np.array([-0.15, 0.1])
        q2 = flat.equilibrium(p)
        q3 = space.equilibrium(np.c_[p, np.zeros(3)])
        assert space.converged
        worst = max(worst, float(np.abs(q3[:, :2] - q2).max()))
        worst_z = max(worst_z, float(np.abs(q3[:, 2]).max()))
    assert worst <= 10 * tol
    assert worst_z <= 1e-12
    assert np.abs(space.shape[:, :2] - rest2).max() > 0.05  # bent, not a trivial case


# -- rigid motions ----------------------------------------------------------------------------
@needs_mujoco
def test_rotating_rest_and_placed_positions_rotates_the_equilibrium():
    # MuJoCo's energy and the ASAP warm start are invariant under a rigid motion and the stop
    # rule uses norms, so the two runs take the same steps: they differ by round-off (about
    # 1e-11 m here) amplified by the settle, well within 10 tol.
    rest = helix_arc()
    R = rotation([0.4, -1.1, 0.7])
    shift = np.array([0.1, -0.2, 0.3])
    grasp = [0, 1, N - 1]
    tol = 1e-9
    here = rod3d(rest, grasp, tol=tol)
    there = rod3d(rest @ R.T + shift, grasp, tol=tol)
    worst = 0.0
    for s in np.linspace(0.25, 1.0, 4):
        p = rest[grasp].copy()
        p[2] += s * np.array([-0.05, 0.08, 0.06])
        q = here.equilibrium(p)
        worst = max(
            worst, float(np.abs(q @ R.T + shift - there.equilibrium(p @ R.T + shift)).max())
        )
        assert here.steps == there.steps
    assert worst <= 10 * tol
    assert np.abs(here.shape - rest).max() > 0.05


# -- gravity ---------------------------------------------------------------------------------
@needs_mujoco
def test_a_cantilever_sags_by_euler_bernoulli_under_its_weight_and_not_without():
    # A clamp of two nodes holds the rod at the middle of edge 0: node 1's bending energy is
    # spread over its Voronoi cell [s/2, 3s/2] (MuJoCo's documentation of the rod's clamp says
    # the same), so the span is L - s/2 (with L itself the formula is 10 % off at 21 nodes).
    # Discretisation (lumped loads, the node-by-node curvature) is O((s/L)^2) and the sag is
    # L/1000, so the geometric nonlinearity is O(1e-6): 2 % leaves room to both.
    rest = straight()
    s = L / (N - 1)
    span = L - s / 2.0
    EI = 0.8
    w = 8.0 * EI * (span / 1000.0) / span**4  # a tip sag of span / 1000
    rod = rod3d(rest, [0, 1], EI=EI, weight=w, tol=1e-10)
    q = rod.equilibrium(rest[[0, 1]])
    assert rod.converged
    sag = -q[-1, 2]
    assert sag == pytest.approx(w * span**4 / (8.0 * EI), rel=0.02)
    assert np.all(q[2:, 2] < 0.0) and np.all(np.diff(q[:, 2]) <= 0.0)  # down, more at the tip
    assert np.abs(q[:, 1]).max() == 0.0  # the weight has no sideways part
    off = rod3d(rest, [0, 1], EI=EI, weight=0.0, tol=1e-10)
    assert np.abs(off.equilibrium(rest[[0, 1]]) - rest).max() <= 1e-12


# -- the linear response against the constant 3-D model --------------------------------------
@needs_mujoco
def test_a_small_gripper_motion_moves_the_free_nodes_as_servo_jacobian_3d_says():
    # Both are linear responses of a straight rod clamped at nodes 0, 1 with its end node
    # gripped. Across the rod, ASAP's energy of a straight rod is the sum of the squared
    # offsets of each triad's middle node from its fit line (squared second differences),
    # a discrete beam with uniform EI as MuJoCo's rod: cosine similarity 1 to O(1e-3). Along
    # the rod MuJoCo's rod stretches uniformly (a ramp from the clamp) while ASAP, which has
    # no stretching stiffness of its own, spreads the motion as a bending (a clamped cubic):
    # the cosine of a ramp and (3 x^2 - x^3) / 2 on [0, 1] is 0.98. So every column is above
    # 0.9, the across ones above 0.999.
    from asap.space import ASAPModel3D, servo_jacobian_3d

    rest = straight()
    grasp = [0, 1, N - 1]
    free = [k for k in range(N) if k not in grasp]
    J = servo_jacobian_3d(ASAPModel3D(rest), grasp, free)
    rod = rod3d(rest, grasp, tol=1e-12)
    h = 1e-3
    cosines = []
    for axis in range(3):
        rod.reset()
        p = rest[grasp].copy()
        p[2, axis] += h
        response = ((rod.equilibrium(p) - rest)[free] / h).ravel()
        column = J[:, 3 * 2 + axis]
        cosines.append(response @ column / np.linalg.norm(response) / np.linalg.norm(column))
    assert min(cosines) > 0.9
    assert cosines[0] == pytest.approx(0.98, abs=0.01)
    assert min(cosines[1:]) > 0.999


# -- the spin about a gripper's axis ------------------------------------------------------------
@needs_mujoco
def test_positions_alone_do_not_hold_the_spin_about_a_clamp():
    # A curved rod clamped at one end by two nodes, under its weight: placed by positions only,
    # it swings about the clamp's axis (x) until it hangs in the vertical plane through it;
    # with the clamp's twist held it only sags.
    rest = np.c_[planar_arc(), np.zeros(N)]
    free = rod3d(rest, [0, 1], weight=2.0, max_steps=20000)
    q = free.equilibrium(rest[[0, 1]])
    assert free.converged
    assert abs(q[-1, 1]) < 1e-3 and q[-1, 2] < -0.25  # hanging below the axis
    held = rod3d(rest, [0, 1], weight=2.0, hold_twist=True)
    q = held.equilibrium(rest[[0, 1]])
    assert held.converged and held.held_edges == [(0, 1)]
    assert np.abs(q[:, :2] - rest[:, :2]).max() < 1e-3 and -0.03 < q[-1, 2] < 0.0


@needs_mujoco
@pytest.mark.parametrize("shape", ["planar arc", "helix"], ids=lambda s: s.replace(" ", "-"))
def test_a_held_spin_turns_a_curved_cantilever_about_its_clamp(shape):
    rest = np.c_[planar_arc(), np.zeros(N)] if shape == "planar arc" else helix_arc()
    u = (rest[1] - rest[0]) / np.linalg.norm(rest[1] - rest[0])
    rod = rod3d(rest, [0, 1], hold_twist=True, tol=1e-10)
    for alpha in (0.3, -1.0):
        rod.reset()
        q = rod.equilibrium(rest[[0, 1]], spin=[alpha])
        turned = (rest - rest[0]) @ rotation(alpha * u).T + rest[0]
        # the whole rod turns rigidly (stress free) with its clamp: to 1e-8 m (tol 1e-10)
        assert np.abs(q - turned).max() <= 1e-8
        assert rod.material_angles[0] == alpha and rod.spin.tolist() == [alpha]


@needs_mujoco
def test_a_held_clamp_turned_rigidly_carries_the_rod_with_it():
    # The held frame is the spin relative to the smallest rotation of the edge's tangent:
    # a clamp turned by R is that rotation followed by a spin psi about the new tangent.
    rest = helix_arc()
    u = (rest[1] - rest[0]) / np.linalg.norm(rest[1] - rest[0])
    R = rotation([0.3, -0.5, 0.4])
    S = smallest_rotation(u, R @ u).T @ R  # turns about u only
    assert np.allclose(S @ u, u)
    psi = angle_about(S, u)
    moved = (rest - rest[0]) @ R.T + rest[0] + [0.02, -0.01, 0.03]
    rod = rod3d(rest, [0, 1], hold_twist=True, tol=1e-10)
    assert np.abs(rod.equilibrium(moved[[0, 1]], spin=[psi]) - moved).max() <= 1e-8
    rod.reset()
    assert np.abs(rod.equilibrium(moved[[0, 1]]) - moved).max() > 1e-3  # psi matters


@needs_mujoco
def test_a_straight_rod_twisted_by_its_clamps_twists_uniformly():
    rest = straight()
    grasp = [0, 1, N - 2, N - 1]
    rod = rod3d(rest, grasp, hold_twist=True, tol=1e-10)
    assert rod.held_edges == [(0, 1), (N - 2, N - 1)]
    q = rod.equilibrium(rest[grasp], spin=[0.0, 0.8])
    assert np.abs(q - rest).max() == 0.0  # a straight rod's twist does not move its nodes
    # uniform torsion between the clamps: the edges' angles step by 0.8 / (N - 2)
    np.testing.assert_allclose(np.diff(rod.material_angles), 0.8 / (N - 2), atol=1e-9)
    # without the held twist the clamps cannot twist it
    loose = rod3d(rest, grasp, tol=1e-10)
    loose.equilibrium(rest[grasp])
    assert np.abs(loose.material_angles).max() == 0.0


# -- state ---------------------------------------------------------------------------------------
@needs_mujoco
def test_state_reset_and_the_compiled_model():
    import mujoco

    from asap._checks import FixedSetting

    rest = helix_arc()
    grasp = [0, 1, N - 1]
    rod = rod3d(rest, grasp, hold_twist=True)
    q = rod.equilibrium(rest[grasp] + [[0, 0, 0], [0, 0, 0], [0.02, -0.03, 0.05]], spin=[0.2])
    assert rod.converged and rod.steps >= 1
    assert rod.constrained == grasp and rod.free.tolist() == list(range(2, N - 1))
    assert np.array_equal(rod.shape, q) and not rod.shape.flags.writeable
    with pytest.raises(ValueError):
        rod.shape[0, 0] = 1.0
    rod.reset()
    assert np.array_equal(rod.shape, rest)
    assert rod.spin.tolist() == [0.0] and not rod.material_angles.any()
    # three slides per free node and one twist joint per edge, as the MJCF says
    model = mujoco.MjModel.from_xml_string(rod.xml)
    assert model.nq == model.nv == 3 * (N - 3) + (N - 1) and model.nmocap == 3
    with pytest.raises(FixedSetting, match="EI is fixed"):
        rod.EI = 2.0
    rod.tol = 1e-7
    with pytest.raises(ValueError, match="tol"):
        rod.tol = -1.0


@needs_mujoco
def test_an_unsettled_rod_raises_or_reports():
    rest = straight()
    grasp = [0, 1, N - 1]
    p = rest[grasp] + [[0, 0, 0], [0, 0, 0], [-0.1, 0.1, 0.2]]
    with pytest.raises(asap.PlantError, match="did not settle in 1 steps"):
        rod3d(rest, grasp, max_steps=1).equilibrium(p)
    rod = rod3d(rest, grasp, max_steps=1, strict=False)
    q = rod.equilibrium(p)
    assert not rod.converged and rod.steps == 1 and rod.last_move > rod.tol
    assert np.all(np.isfinite(q))


@needs_mujoco
def test_an_unstable_simulation_raises_instead_of_resetting(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warning to MUJOCO_LOG.TXT here
    rest = straight(20, 0.8)
    rod = rod3d(rest, [0, 1], EI=1e30)
    with pytest.raises(asap.PlantError, match="unstable"):
        rod.equilibrium(rest[[0, 1]] + [[0.0, 0.05, 0.1], [0.0, 0.15, 0.4]])
    assert not rod.converged
    np.testing.assert_array_equal(rod.shape, rest)


# -- bad input ----------------------------------------------------------------------------------
@needs_mujoco
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rest": straight()[:, :2]}, "planar points"),
        ({"rest": straight()[:2]}, "at least 3 nodes"),
        ({"rest": np.repeat(straight(), 2, axis=0)}, "same place"),
        ({"constrained": [0]}, "do not pin the rod"),
        ({"constrained": [0, N]}, "out of range"),
        ({"constrained": [0, 0]}, "listed twice"),
        ({"constrained": []}, "no constrained node"),
        ({"EI": 0.0}, "EI must be a positive"),
        ({"EA": float("nan")}, "EA must be a positive"),
        ({"radius": -1.0}, "radius must be a positive"),
        ({"poisson": 0.7}, "Poisson's ratio"),
        ({"weight": float("inf")}, "weight"),
        ({"weight": "heavy"}, "weight"),
        ({"hold_twist": "yes"}, "hold_twist"),
        ({"hold_twist": True, "constrained": [0, N - 1]}, "no edge has both its nodes"),
        ({"tol": 0.0}, "tol must be a positive"),
        ({"max_steps": 0}, "max_steps"),
        ({"regularization": 1e-6, "timestep": 1e-4}, "vertex mass"),
        ({"force_tol": -1.0}, "force_tol"),
    ],
)
def test_bad_construction_is_refused_with_a_sentence(kwargs, match):
    args = {"rest": straight(), "constrained": [0, N - 1], **kwargs}
    with pytest.raises(ValueError, match=match):
        rod3d(args.pop("rest"), args.pop("constrained"), **args)


@needs_mujoco
def test_bad_equilibrium_input_is_refused_with_a_sentence():
    rest = straight()
    rod = rod3d(rest, [0, 1, N - 1])
    with pytest.raises(ValueError, match=r"must hold 3 points"):
        rod.equilibrium(rest[[0, N - 1]])
    with pytest.raises(ValueError, match="planar points"):
        rod.equilibrium(rest[[0, 1, N - 1], :2])
    with pytest.raises(ValueError, match="NaN"):
        rod.equilibrium(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="hold_twist=True"):
        rod.equilibrium(rest[[0, 1, N - 1]], spin=[0.1])
    held = rod3d(rest, [0, 1, N - 1], hold_twist=True)
    with pytest.raises(ValueError, match=r"1 finite angle"):
        held.equilibrium(rest[[0, 1, N - 1]], spin=[0.1, 0.2])
    with pytest.raises(ValueError, match="shape must hold"):
        rod.shape = rest[:-1]


@needs_mujoco
def test_the_plant_is_reached_from_asap_space_on_first_use():
    import asap.space
    from asap.space.mujoco_rod_3d import MujocoRod3D as direct

    assert asap.space.MujocoRod3D is direct
    with pytest.raises(AttributeError, match="no attribute 'MujocoRod4D'"):
        _ = asap.space.MujocoRod4D
