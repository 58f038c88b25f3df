"""A campaign of bad and extreme inputs to the library, one table, each case saying what it checks.

Every case is a call on the public API and what it must do: refuse with an
exception of a given type whose sentence holds given words (``Refuse``), or
return something a check accepts (``Accept``), within a time limit. A case that
misbehaves does so in one of these ways, the classes the table of the campaign
counts by:

* **silently wrong**: a refusal was due and the call returned, or it returned a
  wrong answer;
* **unhelpful crash**: it raised something else (an IndexError, NumPy's own
  message, a KeyError, a refusal that does not say what is wrong);
* **false refusal**: a valid input was refused;
* **slow**: it took longer than its limit (the search was not bounded);
* **memory**: its peak allocation, measured, went beyond its bound (a case marked
  ``fails_as="memory"``), or it ran out of memory;
* **hang**: counted when the campaign runs each case in its own process with a
  time cap (a case that would otherwise not end); here, in-process, it shows as
  slow.

The cases are grouped by area (geometry and model, rig and features, control,
plants, loop, grasp and prediction), with a comment per group. The book's files,
runner and statistics have their own table in ``tests/asapbook/test_file_schema.py``.
"""

from __future__ import annotations

import copy
import pickle
import tracemalloc

import numpy as np
import pytest

import asap
from asap.plants import MujocoRod, PlantError
from tests.campaign import Accept, Case, Refuse, misbehaviour

# ---------------------------------------------------------------------------------------
# shapes, grasps and helpers the cases share
# ---------------------------------------------------------------------------------------

N = 20
REST = asap.straight_rod(N, 1.0)
BENT = asap.imperfect_rest(REST)  # a micrometre off straight, so that pushed rods buckle
ARC = asap.arc_rod(N, 1.0, 1.0)
RING = asap.ring_rod(N, 1.0)
RIG = asap.Rig.both_ends(N)
POSE = asap.Rig.clamped(N)
MODEL = asap.ASAPModel(ARC)
A = MODEL.A
FOLD = np.array([[0, 0], [1, 0], [0, 0.0], [1, 0.5], [2, 0.5]])  # folds back at node 1
REPEAT = REST.copy()
REPEAT[6] = REPEAT[5]
GOAL = BENT[[0, N - 1]] + [[0.0, 0.0], [-0.1, 0.1]]  # the ends brought together by 0.1 m
FLAGS = ("False", "True", 1, None)  # not bools: each must be refused, never read as truthy


def _copy(obj, how: str):
    return {
        "copy": copy.copy,
        "deepcopy": copy.deepcopy,
        "pickle": lambda o: pickle.loads(pickle.dumps(o)),
    }[how](obj)


def _set(obj, name: str, value):
    setattr(obj, name, value)
    return obj


def _write(a, value=5.0):
    a[0] = value
    return a


def law11(**kw):
    return asap.ShapeController(ARC, [10], RIG, **kw)


def law13(**kw):
    return asap.ShapeController(ARC, [10], POSE, **kw)


def _settled(make):
    """A plant moved once, so that its shape is an equilibrium other than the rest."""
    p = make()
    p.equilibrium(
        p.rest[p.constrained] + np.array([[0.0, 0.0], [-0.05, 0.05]])[: len(p.constrained)]
    )
    return p


def _iterations_after_tol(value):
    p = asap.ARAPRod(ARC, RIG)
    p.tol = value
    p.equilibrium(ARC[[0, N - 1]] + [[0.0, 0.0], [0.05, 0.2]])  # a bend, no compression
    return p.iterations


def _held_constrained_list():
    p = asap.ARAPRod(BENT, RIG)
    p.constrained.append(5)  # the caller's copy: the plant's own list must not change
    return p.constrained


def _every_node_held(cls, **kw):
    p = cls(BENT, list(range(N)), **kw)
    return p.equilibrium(BENT + [0.0, 1e-3])


def _adaptive_without_motion():
    ctrl = asap.make_controller("asap-adaptive", ARC, [10], RIG, min_step=0.0)
    for _ in range(3):
        ctrl.observe(ARC, ARC[[0, N - 1]])  # no motion at all, three times
    return ctrl.jacobian()


def _oracle_on(plant_rest, plant_rig):
    plant = asap.ARAPRod(plant_rest, plant_rig)
    return asap.make_controller("oracle", ARC, [10], RIG, plant=plant)


def _simulate_ring_with_open_controller():
    ring_rig = asap.Rig(gripped=(0, 10), closed=True)
    plant = asap.ARAPRod(RING, ring_rig)
    ctrl = asap.ShapeController(RING, [5], asap.Rig(gripped=(0, 10)))
    return asap.simulate(ctrl, plant, RING[[5]] + 0.01, steps=3)


def _simulate_oracle_of_another_plant():
    mine, other = asap.ARAPRod(ARC, RIG), asap.ARAPRod(ARC, RIG)
    ctrl = asap.make_controller("oracle", ARC, [10], RIG, plant=other)
    return asap.simulate(ctrl, mine, ARC[[10]] + 0.01, steps=3)


def _fd(plant=None, **kw):
    plant = asap.ARAPRod(ARC, RIG) if plant is None else plant
    args = dict(
        plant=plant, shape=ARC, x=ARC[[0, N - 1]].ravel(),
        positions=lambda x: x.reshape(-1, 2), measure=lambda q: q[10],
    )  # fmt: skip
    args.update(kw)
    return asap.fd_equilibrium_jacobian(**args)


def _mujoco_unconverged():
    rod = MujocoRod(BENT, [0, N - 1], regularization=1e4, strict=False)
    rod.equilibrium([[0, 0], [0.9, 0.1]])
    return rod.converged


def _mujoco_jacobian_1000():
    n = 1000
    rod = MujocoRod(asap.imperfect_rest(asap.straight_rod(n, 1.0)), asap.Rig.both_ends(n))
    rod.equilibrium([[0.0, 0.0], [0.95, 0.1]])
    return rod.equilibrium_jacobian()


def _wide_warm_start_map() -> int:
    """The peak of NumPy's allocations [bytes] while a rod of 16000 nodes holding 8001 is built."""
    n = 16000
    tracemalloc.start()
    try:
        rod = asap.ARAPRod(asap.straight_rod(n, 1.0), list(range(n // 2)) + [n - 1])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert rod.n == n
    return peak


def _grasp(**kw):
    args = dict(rest=REST, servoed=[10], targets=[[0.5, 0.05]], settings=None)
    args.update(kw)
    return asap.choose_grasp(**args)


def _read_only(a) -> bool:
    return isinstance(a, np.ndarray) and not a.flags.writeable


def _finite(a) -> bool:
    return bool(np.all(np.isfinite(np.asarray(a, dtype=float))))


CASES: list[Case] = []


def add(area: str, what: str, make, expect, limit: float = 10.0, fails_as=None) -> None:
    CASES.append(Case(area, what, make, expect, limit, fails_as))


# ---------------------------------------------------------------------------------------
# geometry and model
# ---------------------------------------------------------------------------------------
G = "geometry/model"

# a flag is a bool: "False", "True", 1 and None are refused, never read by their truthiness
for flag in FLAGS:
    for name, call in {
        "ASAPModel": lambda f: asap.ASAPModel(ARC, closed=f),
        "asap_matrix": lambda f: asap.asap_matrix(ARC, closed=f),
        "asap_factor": lambda f: asap.asap_factor(ARC, closed=f),
        "null_space_basis": lambda f: asap.null_space_basis(ARC, closed=f),
        "check_pinned": lambda f: asap.check_pinned(ARC, [0, N - 1], closed=f),
        "rod_length": lambda f: asap.rod_length(ARC, closed=f),
        "triads": lambda f: asap.triads(N, closed=f),
        "edge_strain": lambda f: asap.edge_strain(ARC, ARC, closed=f),
        "asap_energy": lambda f: asap.asap_energy(ARC, ARC, closed=f),
        "arap_gradient": lambda f: asap.arap_gradient(ARC, ARC, closed=f),
        "triad_scales": lambda f: asap.triad_scales(ARC, ARC, closed=f),
        "arap_hessian": lambda f: asap.arap_hessian(ARC, ARC, closed=f),
    }.items():
        add(
            G,
            f"{name}(closed={flag!r}) is refused",
            lambda c=call, f=flag: c(f),
            Refuse("closed must be True or False"),
        )

# real arrays: complex, object, string and sparse inputs are refused, not cast with a warning
add(
    G,
    "schur_servo_jacobian of a complex dense A",
    lambda: asap.schur_servo_jacobian(A.toarray() + 1j, [0, N - 1], [10]),
    Refuse("complex"),
)
add(
    G,
    "schur_servo_jacobian of a complex sparse A",
    lambda: asap.schur_servo_jacobian(A * 1j, [0, N - 1], [10]),
    Refuse("real matrix"),
)
add(
    G,
    "schur_servo_jacobian of an object array",
    lambda: asap.schur_servo_jacobian(A.toarray().astype(object), [0, N - 1], [10]),
    Refuse("array of numbers"),
)
add(
    G,
    "schur_servo_jacobian of a string",
    lambda: asap.schur_servo_jacobian("A", [0, N - 1], [10]),
    Refuse("string"),
)
add(
    G,
    "schur_servo_jacobian of a real matrix works",
    lambda: asap.schur_servo_jacobian(A, [0, N - 1], [10]),
    Accept(lambda J: J.shape == (2, 4)),
)
add(
    G,
    "straight_rod origin given as a string",
    lambda: asap.straight_rod(5, 1.0, origin="ab"),
    Refuse("origin"),
)
add(
    G,
    "straight_rod origin with a complex entry",
    lambda: asap.straight_rod(5, 1.0, origin=[1j, 0]),
    Refuse("origin .*complex"),
)
add(
    G,
    "straight_rod origin as a NumPy pair works",
    lambda: asap.straight_rod(3, 1.0, origin=np.array([1.0, 2.0])),
    Accept(lambda q: q[0].tolist() == [1.0, 2.0]),
)
add(
    G,
    "points_at of a string position",
    lambda: asap.points_at(REST, "ab"),
    Refuse("fractional node indices"),
)
add(G, "points_at of a complex position", lambda: asap.points_at(REST, [1.5j]), Refuse("complex"))
add(
    G, "rod_points of a complex position", lambda: asap.rod_points([0.5 + 1j], N), Refuse("complex")
)
add(
    G,
    "points_at of a NumPy float works",
    lambda: asap.points_at(REST, np.float64(2.5)),
    Accept(lambda p: np.allclose(p, 0.5 * (REST[2] + REST[3]))),
)
add(G, "rod_length of a complex shape", lambda: asap.rod_length(REST + 1j), Refuse("complex"))
add(
    G,
    "wrap_angle of a masked array",
    lambda: asap.wrap_angle(np.ma.masked_array([1.0], mask=[True])),
    Refuse("masked"),
)
add(
    G,
    "gripper_pose of a complex node",
    lambda: asap.gripper_pose([0, 1j], [1, 1]),
    Refuse("complex"),
)
# integers: NumPy integers are integers, floats and bools are not
add(
    G,
    "straight_rod of np.int64 nodes works",
    lambda: asap.straight_rod(np.int64(5), 1.0),
    Accept(lambda q: q.shape == (5, 2)),
)
add(
    G,
    "triads of np.int32 nodes works",
    lambda: asap.triads(np.int32(5)),
    Accept(lambda t: t.shape == (3, 3)),
)
add(G, "ring_rod of 5.0 nodes", lambda: asap.ring_rod(5.0, 1.0), Refuse("integer"))
add(G, "triads of True nodes", lambda: asap.triads(True), Refuse("integer"))
add(
    G,
    "servo_jacobian with a NumPy array of nodes works",
    lambda: asap.servo_jacobian(MODEL, np.array([0, N - 1]), np.array([10])),
    Accept(lambda J: J.shape == (2, 4)),
)
add(
    G,
    "servo_jacobian with np.int64 nodes works",
    lambda: asap.servo_jacobian(MODEL, [np.int64(0), np.int64(N - 1)], [np.int64(10)]),
    Accept(lambda J: J.shape == (2, 4)),
)
add(
    G,
    "servo_jacobian with a string node list",
    lambda: asap.servo_jacobian(MODEL, "019", [10]),
    Refuse("string"),
)
add(
    G,
    "check_pinned with a string node list",
    lambda: asap.check_pinned(ARC, "01"),
    Refuse("string"),
)
# imperfect rest shapes: folded, repeated nodes, bad seeds
add(
    G,
    "imperfect_rest of a rod folded back on itself is finite",
    lambda: asap.imperfect_rest(FOLD, 1e-3),
    Accept(_finite),
)
add(
    G,
    "imperfect_rest of a fold moves the fold node sideways, not by NaN",
    lambda: asap.imperfect_rest(FOLD, 1e-3)[2],
    Accept(lambda p: _finite(p) and np.hypot(*(p - FOLD[2])) < 1e-2),
)
add(
    G,
    "imperfect_rest of a rod with two nodes at one place",
    lambda: asap.imperfect_rest(REPEAT),
    Refuse("same place"),
)
add(
    G,
    "imperfect_rest with a fractional seed",
    lambda: asap.imperfect_rest(REST, seed=1.5),
    Refuse("seed must be a whole number"),
)
add(
    G,
    "imperfect_rest with a string seed",
    lambda: asap.imperfect_rest(REST, seed="a"),
    Refuse("seed must be an integer"),
)
add(
    G,
    "imperfect_rest with a NumPy seed works",
    lambda: asap.imperfect_rest(REST, seed=np.int64(3)),
    Accept(lambda q: np.array_equal(q, asap.imperfect_rest(REST, seed=3))),
)
add(
    G,
    "imperfect_rest with a negative amplitude",
    lambda: asap.imperfect_rest(REST, -1e-6),
    Refuse("amplitude"),
)
add(
    G,
    "imperfect_rest of 2 nodes is a copy",
    lambda: asap.imperfect_rest(REST[:2]),
    Accept(lambda q: np.array_equal(q, REST[:2])),
)
# extreme but valid: tiny and huge rods, far away
add(
    G,
    "ASAPModel of a nanometre rod pins with two nodes",
    lambda: asap.servo_jacobian(asap.ASAPModel(1e-9 * ARC), [0, N - 1], [10]),
    Accept(_finite),
)
add(
    G,
    "ASAPModel of a rod 1e5 m away works",
    lambda: asap.servo_jacobian(asap.ASAPModel(ARC + 1e5), [0, N - 1], [10]),
    Accept(_finite),
)
add(G, "arc_rod with a NaN turning", lambda: asap.arc_rod(10, 1.0, np.nan), Refuse("turning"))
add(
    G,
    "edge_strain of shapes of different sizes",
    lambda: asap.edge_strain(REST[:5], REST),
    Refuse("must hold"),
)
add(
    G,
    "asap_energy of a folded rest is finite",
    lambda: asap.asap_energy(FOLD, FOLD),
    Accept(lambda e: e == 0.0),
)
# what an ASAPModel keeps stays read-only, in it and in its copies
for how in ("copy", "deepcopy", "pickle"):
    add(
        G,
        f"ASAPModel rest read-only after {how}",
        lambda h=how: _copy(MODEL, h).rest,
        Accept(_read_only),
    )
    add(
        G,
        f"ASAPModel A read-only after {how}",
        lambda h=how: _copy(MODEL, h).A.data,
        Accept(_read_only),
    )
add(G, "writing into ASAPModel.rest is refused", lambda: _write(MODEL.rest), Refuse("read-only"))


# ---------------------------------------------------------------------------------------
# rig and features
# ---------------------------------------------------------------------------------------
R = "rig/features"

# a shape shorter than the rod the rig holds is refused with a sentence, not an IndexError
add(
    R,
    "Rig.state of a shape shorter than the rod",
    lambda: RIG.state(REST[:10]),
    Refuse("whole rod"),
)
add(
    R,
    "Rig.grip_lengths of a shorter shape",
    lambda: POSE.grip_lengths(REST[:10]),
    Refuse("whole rod"),
)
add(
    R,
    "Rig.positions of a shorter shape",
    lambda: RIG.positions(RIG.state(REST), REST[:10]),
    Refuse("whole rod"),
)
add(
    R,
    "Rig.positions with a negative grip length",
    lambda: POSE.positions(POSE.state(REST), REST, grip_lengths=[-1.0]),
    Refuse("grip_length"),
)
add(
    R,
    "Rig.positions with two grip lengths for one gripper",
    lambda: POSE.positions(POSE.state(REST), REST, grip_lengths=[0.05, 0.05]),
    Refuse("grip_lengths must be"),
)
add(
    R,
    "Rig.positions with the right grip length works",
    lambda: POSE.positions(POSE.state(REST), REST, grip_lengths=POSE.grip_lengths(REST)),
    Accept(lambda p: np.allclose(p, REST[list(POSE.constrained)])),
)
add(
    R,
    "Rig.order_for of a string node",
    lambda: RIG.order_for(["a", 0]),
    Refuse("constrained nodes"),
)
add(R, "Rig.order_for of other nodes", lambda: RIG.order_for([0, 5]), Refuse("same nodes"))
add(
    R,
    "Rig.ring with more grippers than nodes",
    lambda: asap.Rig.ring(10, count=20),
    Refuse("cannot hold"),
)
add(
    R,
    "Rig.ring with more pose grippers than node pairs",
    lambda: asap.Rig.ring(10, count=6, pose=True),
    Refuse("cannot hold"),
)
add(
    R,
    "Rig.ring with a NumPy count works",
    lambda: asap.Rig.ring(10, count=np.int64(2)),
    Accept(lambda r: r.gripped == (0, 5)),
)
add(
    R,
    "Rig.both_ends of np.int64 nodes works",
    lambda: asap.Rig.both_ends(np.int64(N)),
    Accept(lambda r: r.gripped == (0, N - 1)),
)
add(
    R,
    "Rig closed='False' is refused",
    lambda: asap.Rig(gripped=(0, 5), closed="False"),
    Refuse("closed must be True or False"),
)
add(
    R,
    "Rig.ring pose='yes' is refused",
    lambda: asap.Rig.ring(10, pose="yes"),
    Refuse("pose must be True or False"),
)
add(
    R,
    "Rig.clamped with an unknown end",
    lambda: asap.Rig.clamped(N, end="middle"),
    Refuse("end must be"),
)
add(
    R,
    "a Rig refuses to be changed",
    lambda: _set(RIG, "gripped", (1, 2)),
    Refuse("cannot assign", AttributeError),
)
add(
    R,
    "Rig gripped nodes as integral floats work",
    lambda: asap.Rig(gripped=(0, 5.0)),
    Accept(lambda r: r.gripped == (0, 5)),
)
add(R, "Rig gripped a nested list", lambda: asap.Rig(gripped=[[0, 5]]), Refuse("integer"))
add(R, "Rig.check of a servoed node held", lambda: RIG.check(REST, servoed=[N - 1]), Refuse("also"))
add(
    R,
    "Rig.check of a ring rig on an open rest that repeats its first node",
    lambda: asap.Rig.ring(N).check(np.vstack([RING, RING[:1]])),
    Refuse("same place"),
)
# features: counts are integers, weights are fixed with the Jacobian built from them
add(R, "Positions of a string count", lambda: asap.Positions("3"), Refuse("n_servoed"))
add(R, "Positions of no servoed node", lambda: asap.Positions(0), Refuse("n_servoed"))
add(
    R,
    "Positions of a NumPy count works",
    lambda: asap.Positions(np.int64(2)),
    Accept(lambda f: f.size == 4),
)
add(
    R,
    "Points of a fractional count",
    lambda: asap.Points([[1.0, 0.0]], 2.5),
    Refuse(r"n_servoed|\(p, 2.5\)"),
)
add(
    R,
    "Points weights changed after construction",
    lambda: _set(asap.Points([[1.0, 0.0]], 2), "weights", np.array([[0.0, 1.0]])),
    Refuse("fixed at construction"),
)
add(
    R,
    "Points weights are read-only",
    lambda: _write(asap.Points([[1.0, 0.0]], 2).weights),
    Refuse("read-only"),
)
for how in ("deepcopy", "pickle"):
    add(
        R,
        f"Points weights read-only after {how}",
        lambda h=how: _copy(asap.Points([[0.5, 0.5]], 2), h).weights,
        Accept(_read_only),
    )
add(
    R,
    "Pose target of a string",
    lambda: asap.features.Pose().check_target("abc"),
    Refuse("pose target"),
)
add(
    R,
    "a pose feature of nodes that are not adjacent",
    lambda: asap.ShapeController(ARC, [3, 5], RIG, feature="pose"),
    Refuse("adjacent"),
)
add(R, "a feature named by a list", lambda: law11(feature=["position"]), Refuse("feature"))


# ---------------------------------------------------------------------------------------
# control
# ---------------------------------------------------------------------------------------
C = "control"

# copies keep the read-only promises: the gain, J_sg and the law's constant step
for how in ("copy", "deepcopy", "pickle"):
    add(
        C,
        f"the gain stays read-only after {how}",
        lambda h=how: _copy(law11(gain=2.0), h).gain,
        Accept(_read_only),
    )
    add(
        C,
        f"J_sg stays read-only after {how}",
        lambda h=how: _copy(law11(), h).J_sg,
        Accept(_read_only),
    )
    add(
        C,
        f"the rest stays read-only after {how}",
        lambda h=how: _copy(law13(), h).rest,
        Accept(_read_only),
    )
add(
    C,
    "writing into a deep copy's gain is refused",
    lambda: _write(copy.deepcopy(law11()).gain[0]),
    Refuse("read-only"),
)
add(
    C,
    "a pickled controller commands what the original does",
    lambda: pickle.loads(pickle.dumps(law11(gain=0.5))).velocity(ARC[[10]] + 0.01, ARC[[10]]),
    Accept(lambda v: np.array_equal(v, law11(gain=0.5).velocity(ARC[[10]] + 0.01, ARC[[10]]))),
)
add(
    C,
    "the gain cannot be reassigned",
    lambda: _set(law11(), "gain", 10.0),
    Refuse("no setter", AttributeError),
)
# a source is checked: its kind, its model, its settings
add(
    C,
    "a string as the Jacobian source",
    lambda: law11(source="asap"),
    Refuse("source must be a Jacobian source"),
)
add(
    C,
    "OfflineASAP with a model of another rest",
    lambda: asap.OfflineASAP(ARC, RIG, [10], model=asap.ASAPModel(REST)),
    Refuse("model was built for another rod"),
)
add(
    C,
    "OfflineASAP with a model of a ring",
    lambda: asap.OfflineASAP(
        RING, asap.Rig(gripped=(0, 10)), [5], model=asap.ASAPModel(RING, closed=True)
    ),
    Refuse("another rod"),
)
add(
    C,
    "OfflineASAP with a string model",
    lambda: asap.OfflineASAP(ARC, RIG, [10], model="asap"),
    Refuse("ASAPModel"),
)
add(
    C,
    "OfflineASAP with its own model works",
    lambda: asap.OfflineASAP(ARC, RIG, [10], model=MODEL),
    Accept(lambda s: s.J_sg.shape == (2, 4)),
)
add(
    C,
    "the oracle on a plant of another size",
    lambda: _oracle_on(asap.arc_rod(N + 5, 1.0, 1.0), RIG),
    Refuse("oracle's plant"),
)
add(
    C,
    "the oracle on a string",
    lambda: asap.make_controller("oracle", ARC, [10], RIG, plant="rod"),
    Refuse("oracle's plant must be a simulated rod"),
)
add(C, "the oracle on its plant works", lambda: _oracle_on(ARC, RIG), Accept(lambda c: c.law == 11))
add(
    C,
    "DR decay changed after construction",
    lambda: _set(asap.make_controller("dr", ARC, [10], RIG).source, "k", 1.0),
    Refuse("fixed at construction"),
)
add(
    C,
    "Broyden rate set out of range",
    lambda: _set(asap.make_controller("broyden", ARC, [10], RIG).source, "alpha", 5.0),
    Refuse("alpha must be in"),
)
add(
    C,
    "Broyden rate set in range applies",
    lambda: _set(asap.make_controller("broyden", ARC, [10], RIG).source, "alpha", 0.25).alpha,
    Accept(lambda a: a == 0.25),
)
add(
    C,
    "adaptive ASAP window set to 0",
    lambda: _set(asap.make_controller("asap-adaptive", ARC, [10], RIG).source, "window", 0),
    Refuse("window must be >= 1"),
)
add(
    C,
    "adaptive ASAP trust set to a string",
    lambda: _set(asap.make_controller("asap-adaptive", ARC, [10], RIG).source, "trust", "x"),
    Refuse("trust must be a number"),
)
add(
    C,
    "the oracle's step set to 0",
    lambda: _set(_oracle_on(ARC, RIG).source, "eps", 0.0),
    Refuse("eps must be a positive"),
)
add(
    C,
    "a source's rig cannot be replaced",
    lambda: _set(asap.OfflineASAP(ARC, RIG, [10]), "rig", POSE),
    Refuse("fixed at construction"),
)
add(
    C,
    "adaptive ASAP with min_step 0 and no motion stays finite",
    _adaptive_without_motion,
    Accept(_finite),
)
# options by type
add(
    C,
    "make_controller with a NumPy array of servoed nodes works",
    lambda: asap.make_controller("asap", ARC, np.array([10]), RIG),
    Accept(lambda c: c.servoed == [10]),
)
add(
    C,
    "make_controller dr with a NumPy decay works",
    lambda: asap.make_controller("dr", ARC, [10], RIG, k=np.int64(2)),
    Accept(lambda c: c.source.k == 2.0),
)
add(
    C,
    "make_controller broyden with a bool rate",
    lambda: asap.make_controller("broyden", ARC, [10], RIG, alpha=True),
    Refuse("alpha"),
)
add(
    C,
    "make_controller adaptive with a NumPy window works",
    lambda: asap.make_controller("asap-adaptive", ARC, [10], RIG, window=np.int64(5)),
    Accept(lambda c: c.source.window == 5),
)
add(
    C,
    "make_controller adaptive with a fractional window",
    lambda: asap.make_controller("asap-adaptive", ARC, [10], RIG, window=5.5),
    Refuse("window"),
)
add(
    C,
    "make_controller with an unknown name",
    lambda: asap.make_controller("fem", ARC, [10], RIG),
    Refuse("unknown controller"),
)
add(
    C,
    "make_controller with an unknown option",
    lambda: asap.make_controller("asap", ARC, [10], RIG, colour=1),
    Refuse("unknown option"),
)
add(C, "a damping of True", lambda: law11(damping=True), Refuse("damping"))
add(C, "a damping of 1", lambda: law11(damping=1.0), Refuse("damping"))
add(
    C,
    "a NumPy speed limit works",
    lambda: law11(max_speed=np.float64(0.1)).velocity(ARC[[10]] + 1.0, ARC[[10]]),
    Accept(lambda v: np.hypot(*v.T).max() <= 0.1 + 1e-12),
)
add(C, "a complex gain matrix", lambda: law11(gain=np.eye(4) * (1 + 0j)), Refuse("complex"))
# the law's inputs
add(
    C,
    "velocity of a complex q_s",
    lambda: law11().velocity(ARC[[10]] + 1j, ARC[[10]]),
    Refuse("complex"),
)
add(
    C,
    "velocity with targets of another count",
    lambda: law11().velocity(ARC[[10]], ARC[[10, 11]]),
    Refuse("must hold 1 points"),
)
add(
    C,
    "law (13) without gripper poses",
    lambda: law13().velocity(ARC[[10]], ARC[[10]]),
    Refuse("gripper_poses"),
)
add(
    C,
    "law (13) with complex gripper poses",
    lambda: law13().velocity(ARC[[10]], ARC[[10]], [[0, 0, 1j]]),
    Refuse("complex"),
)
add(
    C,
    "DR jacobian of law (13) with a string state",
    lambda: asap.DiminishingRigidity(ARC, POSE, [10]).jacobian(None, "abc"),
    Refuse("gripper_state"),
)
add(
    C,
    "Broyden observing a NaN state",
    lambda: asap.Broyden(ARC, RIG, [10]).observe(ARC, [[np.nan, 0], [1, 0]]),
    Refuse("NaN"),
)
add(
    C,
    "limit_command of a list works",
    lambda: asap.control.limit_command([[1.0, 0.0]], 0.5, None),
    Accept(lambda v: np.allclose(v, [[0.5, 0.0]])),
)
add(
    C,
    "limit_command with a negative speed",
    lambda: asap.control.limit_command(np.ones((1, 2)), -1.0, None),
    Refuse("max_speed must be a positive"),
)
add(
    C,
    "limit_command with a string rate",
    lambda: asap.control.limit_command(np.ones((1, 3)), None, "fast"),
    Refuse("max_rate"),
)
add(
    C,
    "limit_command of a 3-d array",
    lambda: asap.control.limit_command(np.ones((1, 2, 2)), 1.0, None),
    Refuse("command v"),
)


# ---------------------------------------------------------------------------------------
# plants
# ---------------------------------------------------------------------------------------
P = "plants"

# MuJoCo's rod says converged only in equilibrium: force balance, no collapse, no saddle
add(
    P,
    "MuJoCo with a huge regularization stops on a small step: not converged",
    lambda: MujocoRod(BENT, [0, N - 1], regularization=1e4).equilibrium([[0, 0], [0.9, 0.1]]),
    Refuse("not in equilibrium", PlantError),
)
add(
    P,
    "MuJoCo, not strict, reports it unconverged",
    _mujoco_unconverged,
    Accept(lambda c: c is False),
)
add(
    P,
    "MuJoCo's rod with both ends at one point collapses: refused",
    lambda: MujocoRod(BENT, [0, N - 1]).equilibrium([[0, 0], [0, 0]]),
    Refuse("collapsed", PlantError),
)
add(
    P,
    "a straight MuJoCo rod pushed end to end stands on a saddle: refused",
    lambda: MujocoRod(REST, [0, N - 1]).equilibrium([[0, 0], [0.9, 0]]),
    Refuse("saddle", PlantError),
)
add(
    P,
    "a bent MuJoCo rod pushed end to end buckles and converges",
    lambda: MujocoRod(BENT, [0, N - 1]).equilibrium([[0, 0], [0.9, 0.1]]),
    Accept(lambda q: np.ptp(q[:, 1]) > 0.05),
)
add(
    P,
    "MuJoCo's rod with every node held",
    lambda: _every_node_held(MujocoRod),
    Accept(lambda q: np.allclose(q, BENT + [0, 1e-3])),
)
add(
    P,
    "MuJoCo's max_steps of np.int64 works",
    lambda: MujocoRod(BENT, RIG, max_steps=np.int64(50)).max_steps,
    Accept(lambda m: m == 50),
)
add(
    P,
    "MuJoCo's EI changed after construction",
    lambda: _set(MujocoRod(BENT, RIG), "EI", 5.0),
    Refuse("fixed at construction"),
)
add(
    P,
    "MuJoCo's tol set to a string",
    lambda: _set(MujocoRod(BENT, RIG), "tol", "x"),
    Refuse("tol must be a number"),
)
add(
    P,
    "MuJoCo's strict set to 'no'",
    lambda: _set(MujocoRod(BENT, RIG), "strict", "no"),
    Refuse("strict must be True or False"),
)
add(
    P,
    "MuJoCo's equilibrium Jacobian at 1000 nodes is quick",
    _mujoco_jacobian_1000,
    Accept(lambda J: J.shape == (2000, 4) and _finite(J)),
    limit=3.0,
)
add(
    P,
    "a pickled MuJoCo rod settles as the original",
    lambda: pickle.loads(pickle.dumps(_settled(lambda: MujocoRod(BENT, RIG)))).equilibrium(GOAL),
    Accept(lambda q: np.array_equal(q, _settled(lambda: MujocoRod(BENT, RIG)).equilibrium(GOAL))),
)
# every node held: nothing to solve, no zero-size or reshape message
for cls in (asap.ASAPRod, asap.ARAPRod, asap.ElasticRod):
    add(
        P,
        f"{cls.__name__} with every node held",
        lambda c=cls: _every_node_held(c),
        Accept(lambda q: np.allclose(q, BENT + [0, 1e-3])),
    )
    add(
        P,
        f"{cls.__name__} with every node held has an equilibrium Jacobian",
        lambda c=cls: c(BENT, list(range(N))).equilibrium_jacobian(),
        Accept(lambda J: np.array_equal(J, np.eye(2 * N))),
    )
# the shape is read-only; settings are applied or refused; fixed parts stay fixed
for cls in (asap.ASAPRod, asap.ARAPRod, asap.ElasticRod, MujocoRod):
    name = cls.__name__
    add(
        P,
        f"writing into {name}.shape is refused",
        lambda c=cls: _write(c(BENT, RIG).shape),
        Refuse("read-only"),
    )
    add(
        P,
        f"{name}.rest cannot be replaced",
        lambda c=cls: _set(c(BENT, RIG), "rest", REST),
        Refuse("fixed at construction"),
    )
    add(
        P,
        f"{name}.constrained cannot be changed through the list it returns",
        lambda c=cls: (lambda p: (p.constrained.append(5), p.constrained)[1])(c(BENT, RIG)),
        Accept(lambda cs: cs == [0, N - 1]),
    )
    add(
        P,
        f"writing into {name}.free is refused",
        lambda c=cls: _write(c(BENT, RIG).free, 3),
        Refuse("read-only"),
    )
    for how in ("deepcopy", "pickle"):
        add(
            P,
            f"{name}.rest read-only after {how}",
            lambda c=cls, h=how: _copy(c(BENT, RIG), h).rest,
            Accept(_read_only),
        )
add(
    P,
    "ARAPRod.tol set after construction applies",
    lambda: _iterations_after_tol(1e-2),
    Accept(lambda it: it < _iterations_after_tol(1e-10)),
)
add(
    P,
    "ARAPRod.tol reads back what was set",
    lambda: _set(asap.ARAPRod(ARC, RIG), "tol", 1e-3).tol,
    Accept(lambda t: abs(t - 1e-3) < 1e-15),
)
add(
    P,
    "ARAPRod.tol set to -1",
    lambda: _set(asap.ARAPRod(BENT, RIG), "tol", -1.0),
    Refuse("tol must be a positive"),
)
add(
    P,
    "ElasticRod.max_iter set to 0",
    lambda: _set(asap.ElasticRod(BENT, RIG), "max_iter", 0),
    Refuse("max_iter must be >= 1"),
)
add(
    P,
    "ARAPRod.strict set to 'yes'",
    lambda: _set(asap.ARAPRod(BENT, RIG), "strict", "yes"),
    Refuse("strict must be True or False"),
)
add(
    P,
    "ElasticRod.EA changed after construction",
    lambda: _set(asap.ElasticRod(BENT, RIG), "EA", 5.0),
    Refuse("fixed at construction"),
)
add(
    P,
    "ElasticRod.weight changed after construction",
    lambda: _set(asap.ElasticRod(BENT, RIG), "weight", 5.0),
    Refuse("fixed at construction"),
)
add(
    P,
    "a plant's shape set to a shape of another size",
    lambda: _set(asap.ARAPRod(BENT, RIG), "shape", REST[:5]),
    Refuse("must hold 20 points"),
)
# finite differences of any plant
add(P, "fd_equilibrium_jacobian with h = 0", lambda: _fd(h=0.0), Refuse("finite-difference step h"))
add(
    P,
    "fd_equilibrium_jacobian with h below round-off",
    lambda: _fd(h=1e-300),
    Refuse("x \\+ h equals x"),
)
add(
    P,
    "fd_equilibrium_jacobian of a string plant",
    lambda: _fd(plant="rod"),
    Refuse("plant must be a simulated rod"),
)
add(P, "fd_equilibrium_jacobian of no coordinate", lambda: _fd(x=[]), Refuse("is empty"))
add(
    P,
    "fd_equilibrium_jacobian of a complex x",
    lambda: _fd(x=ARC[[0, N - 1]].ravel() + 1j),
    Refuse("complex"),
)
add(
    P,
    "fd_equilibrium_jacobian with a string measure",
    lambda: _fd(measure="q"),
    Refuse("measure must be a function"),
)
add(
    P,
    "fd_equilibrium_jacobian of a shape of another size",
    lambda: _fd(shape=REST[:5]),
    Refuse("must hold 20 points"),
)
add(
    P,
    "fd_equilibrium_jacobian works and restores the shape",
    lambda: (lambda p: (_fd(plant=p), p.shape)[1])(asap.ARAPRod(ARC, RIG)),
    Accept(lambda q: np.array_equal(q, ARC)),
)
# linear memory: a wide warm-start map is never formed
add(
    P,
    "ARAPRod of 16000 nodes holding 8001 builds in linear memory",
    _wide_warm_start_map,
    Accept(lambda peak: peak < 2**28),  # 256 MB: the dense map alone would take 2 GB
    limit=8.0,
    fails_as="memory",
)
# flags, integers and other parameters by type
for cls in (asap.ASAPRod, asap.ARAPRod, asap.ElasticRod):
    add(
        P,
        f"{cls.__name__}(closed='False')",
        lambda c=cls: c(ARC, [0, N - 1], closed="False"),
        Refuse("closed must be True or False"),
    )
add(
    P,
    "ARAPRod max_iter of np.int64 works",
    lambda: asap.ARAPRod(BENT, RIG, max_iter=np.int64(5)).max_iter,
    Accept(lambda m: m == 5),
)
add(
    P,
    "ElasticRod forces of a complex array",
    lambda: asap.ElasticRod(BENT, RIG, forces=np.zeros((N, 2)) + 1j),
    Refuse("complex"),
)
add(
    P,
    "ElasticRod weight of a string",
    lambda: asap.ElasticRod(BENT, RIG, weight="heavy"),
    Refuse("weight"),
)
add(
    P,
    "make_plant of an unknown parameter",
    lambda: asap.plants.make_plant("arap", BENT, RIG, EA=1.0),
    Refuse("unknown parameter"),
)
add(
    P,
    "a plant of a ring rig on an open rest",
    lambda: asap.ARAPRod(ARC, RIG, closed=True),
    Refuse("closed=True but the rig is open"),
)
add(
    P,
    "ASAPRod with its ends 1e308 m apart stays finite",
    lambda: asap.ASAPRod(ARC, RIG).equilibrium([[0, 0], [1e308, 1e308]]),
    Accept(_finite),
)
add(
    P,
    "ARAPRod positions farther than floating point resolves",
    lambda: asap.ARAPRod(ARC, RIG).equilibrium([[0, 0], [1e300, 0.0]]),
    Refuse("floating point cannot"),
)
add(
    P,
    "ARAPRod solve ending on an unescaped saddle: a strict plant says so",
    lambda: _set(asap.ARAPRod(BENT, RIG), "tol", 1e3).equilibrium(GOAL),
    Refuse("saddle", PlantError),
)


# ---------------------------------------------------------------------------------------
# loop
# ---------------------------------------------------------------------------------------
L = "loop"

# the controller and the plant must be for the same rod
add(
    L,
    "an open-rod controller on a ring plant",
    _simulate_ring_with_open_controller,
    Refuse("closed ring"),
)
add(
    L,
    "the oracle of another plant than the one simulated",
    _simulate_oracle_of_another_plant,
    Refuse("another plant"),
)
add(
    L,
    "a plant of another size",
    lambda: asap.simulate(law11(), asap.ARAPRod(asap.arc_rod(N + 1, 1.0, 1.0), RIG), ARC[[10]]),
    Refuse("rod of 20 nodes"),
)
add(
    L,
    "the oracle of the plant simulated works",
    lambda: (
        lambda p: asap.simulate(
            asap.make_controller("oracle", ARC, [10], RIG, plant=p),
            p,
            ARC[[10]] + [0, 0.01],
            steps=5,
        )
    )(asap.ARAPRod(ARC, RIG)),
    Accept(lambda r: r.steps <= 5),
)
# targets, settings and starts
add(
    L,
    "a NaN target",
    lambda: asap.simulate(law11(), asap.ARAPRod(ARC, RIG), [[np.nan, 0.0]]),
    Refuse("NaN"),
)
add(
    L,
    "a target of two points for one servoed node",
    lambda: asap.simulate(law11(), asap.ARAPRod(ARC, RIG), ARC[[10, 11]]),
    Refuse("must hold 1 points"),
)
add(
    L,
    "a pose target for a position feature",
    lambda: asap.simulate(law11(), asap.ARAPRod(ARC, RIG), [0.5, 0.1, 0.0]),
    Refuse("shape"),
)
add(
    L,
    "an initial shape of another size",
    lambda: asap.simulate(law11(), asap.ARAPRod(ARC, RIG), ARC[[10]], initial=ARC[:5]),
    Refuse("initial shape must hold"),
)
add(
    L,
    "a string dt override",
    lambda: asap.simulate(law11(), asap.ARAPRod(ARC, RIG), ARC[[10]], dt="0.1"),
    Refuse("dt"),
)
add(
    L,
    "an unknown override",
    lambda: asap.simulate(law11(), asap.ARAPRod(ARC, RIG), ARC[[10]], speed=1),
    Refuse("unknown loop setting"),
)
add(
    L,
    "np.int64 steps work",
    lambda: asap.simulate(law11(), asap.ARAPRod(ARC, RIG), ARC[[10]] + 0.01, steps=np.int64(3)),
    Accept(lambda r: r.steps == 3),
)
add(L, "a fractional step budget", lambda: asap.LoopSettings(steps=2.5), Refuse("whole number"))
add(
    L,
    "a string on_divergence",
    lambda: asap.LoopSettings(on_divergence="ignore"),
    Refuse("on_divergence"),
)
add(
    L,
    "a dict as the settings",
    lambda: asap.simulate(law11(), asap.ARAPRod(ARC, RIG), ARC[[10]], {}),
    Refuse("settings must be"),
)
add(
    L,
    "a plant without equilibrium",
    lambda: asap.simulate(law11(), object(), ARC[[10]]),
    Refuse("plant must be a simulated rod"),
)
add(
    L,
    "a controller without a rig",
    lambda: asap.simulate(object(), asap.ARAPRod(ARC, RIG), ARC[[10]]),
    Refuse("controller must be"),
)
add(
    L,
    "MuJoCo in the loop reports unsettled steps, never a wrong convergence",
    lambda: asap.simulate(
        law11(), MujocoRod(ARC, RIG, strict=False, max_steps=1), ARC[[10]] + [0, 0.01], steps=3
    ),
    Accept(lambda r: not r.plant_converged.all()),
)
add(
    L,
    "the record's targets are read-only",
    lambda: asap.simulate(law11(), asap.ARAPRod(ARC, RIG), ARC[[10]] + 0.01, steps=2).targets,
    Accept(_read_only),
)
add(
    L,
    "LoopSettings survive pickling",
    lambda: pickle.loads(pickle.dumps(asap.LoopSettings(dt=0.2, seed=(1, 2)))),
    Accept(lambda s: s == asap.LoopSettings(dt=0.2, seed=(1, 2))),
)
add(
    L,
    "LoopSettings refuse to be changed",
    lambda: _set(asap.LoopSettings(), "dt", 1.0),
    Refuse("cannot assign", AttributeError),
)


# ---------------------------------------------------------------------------------------
# grasp and prediction
# ---------------------------------------------------------------------------------------
S = "grasp/predict"

# the search is bounded up front, with the count and the cap
add(
    S,
    "choose_grasp of four grippers at every node: refused with the count",
    lambda: _grasp(count=4, stride=1),
    Refuse("would score up to"),
    limit=2.0,
)
add(
    S,
    "choose_grasp of six grippers on 40 nodes: refused at once",
    lambda: _grasp(rest=asap.straight_rod(40, 1.0), servoed=[20], count=6, stride=1),
    Refuse("would score up to"),
    limit=2.0,
)
add(
    S,
    "choose_grasp of three grippers with a wide neighbourhood: refused",
    lambda: _grasp(rest=asap.straight_rod(40, 1.0), servoed=[20], count=3, stride=6),
    Refuse("neighbours"),
    limit=2.0,
)
# candidates are grasps
add(
    S,
    "choose_grasp with candidates given as node tuples",
    lambda: _grasp(candidates=[(0, N - 1)]),
    Refuse("must be an asap.Rig"),
)
add(
    S,
    "choose_grasp with one Rig, not a list",
    lambda: _grasp(candidates=RIG),
    Refuse("candidates must be a list"),
)
add(
    S,
    "choose_grasp with a ring candidate on an open rod",
    lambda: _grasp(candidates=[asap.Rig(gripped=(0, 10), closed=True)]),
    Refuse("ring"),
)
add(
    S,
    "choose_grasp among given candidates works",
    lambda: _grasp(candidates=[RIG]),
    Accept(lambda r: r == RIG),
    limit=20.0,
)
add(
    S,
    "score_grasps with candidates given as node tuples",
    lambda: asap.grasp.score_grasps(REST, [10], [[0.5, 0.05]], [(0, N - 1)]),
    Refuse("must be an asap.Rig"),
)
# the other arguments
add(
    S,
    "choose_grasp closed='False'",
    lambda: _grasp(closed="False"),
    Refuse("closed must be True or False"),
)
add(S, "choose_grasp kind as a list", lambda: _grasp(kind=["position"]), Refuse("kind"))
add(S, "choose_grasp with an unknown kind", lambda: _grasp(kind="magnetic"), Refuse("kind"))
add(S, "choose_grasp with a NaN target", lambda: _grasp(targets=[[np.nan, 0.0]]), Refuse("NaN"))
add(
    S,
    "choose_grasp with targets for two nodes",
    lambda: _grasp(targets=[[0.5, 0.05], [0.6, 0.0]]),
    Refuse("must hold 1 points"),
)
add(
    S,
    "choose_grasp with a negative strain limit",
    lambda: _grasp(max_strain=-0.1),
    Refuse("max_strain"),
)
add(S, "choose_grasp with stride 0", lambda: _grasp(stride=0), Refuse("stride must be >= 1"))
add(
    S, "choose_grasp with keep 2.5", lambda: _grasp(keep=2.5), Refuse("keep must be a whole number")
)
add(S, "choose_grasp with a number as the model rod", lambda: _grasp(model=5), Refuse("model"))
add(
    S,
    "choose_grasp with a dict as the loop",
    lambda: _grasp(settings={}),
    Refuse("settings must be"),
)
add(
    S,
    "predict with an unknown model rod",
    lambda: asap.predict(REST, RIG, [10], [[0.5, 0.05]], model="fem"),
    Refuse("unknown model kind"),
)
add(
    S,
    "predict with targets of another count",
    lambda: asap.predict(REST, RIG, [10], [[0.5, 0.05], [0.2, 0.0]]),
    Refuse("must hold 1 points"),
)
add(
    S,
    "convergence_rates of a complex Jacobian",
    lambda: asap.convergence_rates(np.eye(2) + 1j, np.eye(2)),
    Refuse("complex"),
)


CASE_IDS = [f"{c.area}: {c.what}" for c in CASES]


def test_the_campaign_has_its_size_and_covers_every_area():
    assert len(CASES) >= 200  # with the book's table (tests/asapbook/test_file_schema.py) >= 300
    assert len(set(CASE_IDS)) == len(CASE_IDS), "every case says what it checks, once"
    assert {c.area for c in CASES} == {G, R, C, P, L, S}


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_bad_and_extreme_input(case):
    failure, detail = misbehaviour(case)
    assert failure is None, f"{failure}: {detail}"
