"""Every bad input raises ValueError with a sentence naming the problem.

Never a NaN result, a LinAlgError or an IndexError: ``pytest.raises(ValueError)``
lets any other exception fail the test.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import asap
from asap import _checks
from asap.plants import mujoco_rod

N = 8
C = asap.straight_rod(N, 1.0)
ARC = np.stack([np.sin(np.linspace(0, 2, N)), 1 - np.cos(np.linspace(0, 2, N))], axis=1)
M = asap.ASAPModel(ARC)
A = M.A


def _with(c, row, col, value):
    c = np.array(c, dtype=float)
    c[row, col] = value
    return c


NAN_REST = _with(C, 3, 1, np.nan)
INF_REST = _with(C, 2, 0, np.inf)
REPEATED = C.copy()
REPEATED[4] = REPEATED[3]
# a ring whose last node repeats the first: the closing segment has zero length
PHI = np.linspace(0, 2 * np.pi, N)
RING_CLOSED_TWICE = np.stack([np.cos(PHI), np.sin(PHI)], axis=1)
# an open rod whose path comes back to its start: nodes 0 and 4 share a rest position
LOOP = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0], [-1, 0]], dtype=float)


def law11():
    return asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, N - 1]))


def law13():
    return asap.ShapeController(ARC, [3], asap.Rig(grippers=[(N - 2, N - 1)], anchored=[0]))


def pose_ctrl():
    return asap.ShapeController(ARC, [3, 4], asap.Rig(gripped=[0, N - 1]), feature="pose")


POSE = asap.gripper_pose(ARC[N - 2], ARC[N - 1])

CASES = {
    # ---- array shapes -------------------------------------------------------
    "rest with 3 columns": (lambda: asap.asap_matrix(np.zeros((5, 3))), "shape"),
    "rest of odd flat length": (lambda: asap.asap_matrix(np.arange(5.0)), "shape"),
    "rest not numeric": (lambda: asap.asap_matrix("abc"), "2D points"),
    "rest ragged": (lambda: asap.asap_matrix([[0, 0], [1]]), "2D points"),
    "controller rest with 3 columns": (
        lambda: asap.ShapeController(np.zeros((5, 3)), [2], asap.Rig(gripped=[0, 4])),
        "shape",
    ),
    "plant rest with 3 columns": (lambda: asap.ASAPRod(np.zeros((5, 3)), [0, 4]), "shape"),
    "q of wrong length (energy)": (lambda: asap.asap_energy(C[:-1], C), "8 points"),
    "q of wrong length (arap energy)": (lambda: asap.arap_energy(np.zeros(10), C), "8 points"),
    "q of wrong length (gradient)": (lambda: asap.asap_gradient(C[:-1], C), "8 points"),
    "q of wrong length (arap gradient)": (lambda: asap.arap_gradient(C[:5], C), "8 points"),
    "q of wrong length (scales)": (lambda: asap.triad_scales(C[:5], C), "8 points"),
    "q with 3 columns (length)": (lambda: asap.rod_length(np.zeros((3, 3))), "shape"),
    "q_s with wrong rows": (
        lambda: law11().velocity(ARC[[3, 4]], ARC[[3]]),
        "q_s must hold 1 points",
    ),
    "q_sd with wrong rows": (
        lambda: law11().velocity(ARC[[3]], ARC[[3, 4]]),
        "q_sd must hold 1 points",
    ),
    "q_s with 3 columns": (lambda: law11().velocity(np.zeros((1, 3)), ARC[[3]]), "shape"),
    "gripper_poses with 2 columns": (
        lambda: law13().velocity(ARC[[3]], ARC[[3]], gripper_poses=[[0, 0]]),
        "shape",
    ),
    "gripper_poses with wrong rows": (
        lambda: law13().velocity(ARC[[3]], ARC[[3]], gripper_poses=np.zeros((2, 3))),
        "shape",
    ),
    "plant positions with wrong rows": (
        lambda: asap.ASAPRod(ARC, [0, N - 1]).equilibrium(ARC[[0]]),
        "2 points",
    ),
    "A not square": (lambda: asap.schur_servo_jacobian(np.zeros((4, 6)), [0], [1]), "square"),
    "A of odd size": (lambda: asap.schur_servo_jacobian(np.zeros((5, 5)), [0], [1]), "2n x 2n"),
    "A one-dimensional": (lambda: asap.schur_servo_jacobian(np.zeros(16), [0, 7], [1]), "square"),
    "gripper pose of length 2": (lambda: asap.gripped_nodes_from_pose([1, 2], 1.0), "pose"),
    "straight rod origin of length 3": (
        lambda: asap.straight_rod(5, 1.0, origin=(0, 0, 0)),
        "origin",
    ),
    # ---- NaN and infinity -------------------------------------------------------
    "NaN in rest": (lambda: asap.asap_matrix(NAN_REST), "NaN"),
    "inf in rest": (lambda: asap.asap_matrix(INF_REST), "infinite"),
    "NaN in rest (factor)": (lambda: asap.asap_factor(NAN_REST), "NaN"),
    "NaN in rest (controller)": (
        lambda: asap.ShapeController(NAN_REST, [3], asap.Rig(gripped=[0, 7])),
        "NaN",
    ),
    "NaN in rest (plant)": (lambda: asap.ASAPRod(INF_REST, [0, 7]), "NaN"),
    "NaN in rest (pinning)": (lambda: asap.check_pinned(NAN_REST, [0, 7]), "NaN"),
    "NaN in q": (lambda: asap.asap_energy(NAN_REST, C), "NaN"),
    "inf in q": (lambda: asap.arap_gradient(np.full((N, 2), np.inf), C), "infinite"),
    "NaN in q_s": (lambda: law11().velocity([[np.nan, 0.0]], ARC[[3]]), "NaN"),
    "inf in q_sd": (lambda: law11().velocity(ARC[[3]], [[0.0, np.inf]]), "infinite"),
    "NaN in gripper_poses": (
        lambda: law13().velocity(ARC[[3]], ARC[[3]], gripper_poses=[[np.nan, 0, 0]]),
        "NaN",
    ),
    "inf in gripper_poses": (
        lambda: law13().velocity(ARC[[3]], ARC[[3]], gripper_poses=[[0, 0, np.inf]]),
        "infinite",
    ),
    "NaN in plant positions": (
        lambda: asap.ASAPRod(ARC, [0, 7]).equilibrium([[0, 0], [np.nan, 1]]),
        "NaN",
    ),
    "NaN in A": (lambda: asap.schur_servo_jacobian(np.full((16, 16), np.nan), [0, 7], [1]), "NaN"),
    "NaN gripper angle": (lambda: asap.gripper_jacobian(np.nan, 1.0), "finite"),
    "NaN gripper pose": (lambda: asap.gripped_nodes_from_pose([0, np.nan, 0], 1.0), "finite"),
    "NaN gripped node": (lambda: asap.gripper_pose([1, np.nan], [1, 1]), "NaN"),
    "NaN rod length": (lambda: asap.straight_rod(5, np.nan), "length"),
    "NaN rod angle": (lambda: asap.straight_rod(5, 1.0, angle=np.inf), "angle"),
    # ---- complex and masked arrays: refused, not cast with a warning (case 4) -----------
    "complex rest": (lambda: asap.asap_matrix(C + 1e-3j), "rest shape has complex entries"),
    "complex rest (plant)": (lambda: asap.ARAPRod(C + 1e-3j, [0, 7]), "rest shape has complex"),
    "complex q_s": (lambda: law11().velocity(ARC[[3]] + 1j, ARC[[3]]), "q_s has complex"),
    "complex plant positions": (
        lambda: asap.ARAPRod(ARC, [0, 7]).equilibrium(ARC[[0, 7]] + 1j),
        "constrained_positions has complex",
    ),
    "complex gain": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7]), gain=1 + 1j),
        "gain must be a positive",
    ),
    "masked rest": (
        lambda: asap.ShapeController(
            np.ma.masked_array(ARC, mask=ARC < 0.1), [3], asap.Rig(gripped=[0, 7])
        ),
        "rest shape is a masked array",
    ),
    "masked q_s": (
        lambda: law11().velocity(np.ma.masked_array(ARC[[3]], mask=[[1, 0]]), ARC[[3]]),
        "q_s is a masked array",
    ),
    "masked plant positions": (
        lambda: asap.ARAPRod(ARC, [0, 7]).equilibrium(
            np.ma.masked_array(ARC[[0, 7]], mask=[[1, 0], [0, 0]])
        ),
        "constrained_positions is a masked array",
    ),
    # ---- too few nodes ----------------------------------------------------------
    "straight rod of 2 nodes": (lambda: asap.straight_rod(2, 1.0), "at least 3 nodes"),
    "straight rod of 2.5 nodes": (lambda: asap.straight_rod(2.5, 1.0), "integer"),
    "asap_matrix of 2 points": (lambda: asap.asap_matrix([[0, 0], [1, 0]]), "at least 3 nodes"),
    "asap_factor of 2 points": (lambda: asap.asap_factor([[0, 0], [1, 0]]), "at least 3 nodes"),
    "energy of 2 points": (
        lambda: asap.asap_energy([[0, 0], [1, 0]], [[0, 0], [1, 0]]),
        "at least 3 nodes",
    ),
    "ring of 2 points": (
        lambda: asap.asap_matrix([[0, 0], [1, 0]], closed=True),
        "at least 3 nodes",
    ),
    "triads of 2 nodes": (lambda: asap.triads(2), "at least 3 nodes"),
    "controller of 2 nodes": (
        lambda: asap.ShapeController([[0, 0], [1, 0]], [0], asap.Rig(gripped=[1])),
        "at least 3 nodes",
    ),
    "length of 1 node": (lambda: asap.rod_length([[0, 0]]), "at least 2 nodes"),
    "zero rod length": (lambda: asap.straight_rod(5, 0.0), "length"),
    # ---- coincident consecutive rest nodes -------------------------------------
    "repeated rest node": (lambda: asap.asap_matrix(REPEATED), "same place"),
    "repeated rest node (energy)": (lambda: asap.asap_energy(C, REPEATED), "same place"),
    "repeated rest node (null space)": (lambda: asap.null_space_basis(REPEATED), "same place"),
    "repeated rest node (controller)": (
        lambda: asap.ShapeController(REPEATED, [2], asap.Rig(gripped=[0, 7])),
        "same place",
    ),
    "ring closing segment of zero length": (
        lambda: asap.asap_matrix(RING_CLOSED_TWICE, closed=True),
        "nodes 7 and 0",
    ),
    "ring closing segment (factor)": (
        lambda: asap.asap_factor(RING_CLOSED_TWICE, closed=True),
        "same place",
    ),
    "ring closing segment (plant)": (
        lambda: asap.ASAPRod(RING_CLOSED_TWICE, [0, 3], closed=True),
        "same place",
    ),
    "ring closing segment (controller)": (
        lambda: asap.ShapeController(RING_CLOSED_TWICE, [2], asap.Rig(gripped=[0, 4], closed=True)),
        "same place",
    ),
    # ---- node indices -----------------------------------------------------------
    "gripped node out of range": (lambda: asap.servo_jacobian(M, [0, N], [3]), "out of range"),
    "servoed node out of range": (lambda: asap.servo_jacobian(M, [0, 7], [99]), "out of range"),
    "negative node": (lambda: asap.servo_jacobian(M, [0, -1], [3]), "out of range"),
    "repeated gripped node": (lambda: asap.servo_jacobian(M, [0, 0, 7], [3]), "listed twice"),
    "repeated servoed node": (lambda: asap.partition(N, [0, 7], [3, 3]), "listed twice"),
    "non-integer node": (lambda: asap.servo_jacobian(M, [0, 1.5], [3]), "integer"),
    "string node": (lambda: asap.servo_jacobian(M, [0, "a"], [3]), "integer"),
    "boolean node": (lambda: asap.servo_jacobian(M, [0, True], [3]), "integer"),
    "nested node list": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[[0, 7]])),
        "integer",
    ),
    "controller node out of range": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, N])),
        "out of range",
    ),
    "controller negative anchor": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7], anchored=[-2])),
        "out of range",
    ),
    "controller non-integer servoed": (
        lambda: asap.ShapeController(ARC, [2.5], asap.Rig(gripped=[0, 7])),
        "integer",
    ),
    "controller repeated servoed": (
        lambda: asap.ShapeController(ARC, [3, 3], asap.Rig(gripped=[0, 7])),
        "listed twice",
    ),
    "plant node out of range": (lambda: asap.ASAPRod(ARC, [0, N]), "out of range"),
    "plant repeated node": (lambda: asap.ASAPRod(ARC, [0, 0, 7]), "listed twice"),
    "plant negative node": (lambda: asap.ASAPRod(ARC, [-1, 0]), "out of range"),
    "gripper node out of range": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(grippers=[(N - 1, N)])),
        "out of range",
    ),
    # ---- roles ------------------------------------------------------------------
    "gripped and servoed": (lambda: asap.servo_jacobian(M, [0, 7], [7]), "also"),
    "gripped and servoed (partition)": (lambda: asap.partition(N, [0, 7], [0]), "one role"),
    "gripped and servoed (controller)": (
        lambda: asap.ShapeController(ARC, [7], asap.Rig(gripped=[0, 7])),
        "also servoed",
    ),
    "anchored and gripped": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7], anchored=[7])),
        "also gripped",
    ),
    "anchored and servoed": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7], anchored=[3])),
        "also servoed",
    ),
    "anchored and pose-gripped": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(grippers=[(6, 7)], anchored=[6])),
        "also gripped",
    ),
    "servoed and pose-gripped": (
        lambda: asap.ShapeController(ARC, [6], asap.Rig(grippers=[(6, 7)], anchored=[0])),
        "also",
    ),
    "a node in two grippers": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(grippers=[(5, 6), (6, 7)])),
        "node 6",
    ),
    "no servoed node": (lambda: asap.ShapeController(ARC, [], asap.Rig(gripped=[0, 7])), "servoed"),
    "servoed None": (lambda: asap.ShapeController(ARC, None, asap.Rig(gripped=[0, 7])), "servoed"),
    "no servoed node (jacobian)": (lambda: asap.servo_jacobian(M, [0, 7], []), "servoed"),
    "no gripped node (jacobian)": (lambda: asap.servo_jacobian(M, [], [3]), "gripped"),
    "no constrained node (plant)": (lambda: asap.ASAPRod(ARC, []), "constrained"),
    # ---- gripping that does not pin the shape -----------------------------------
    "one gripped node (controller)": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0])),
        "pin",
    ),
    "one gripped node (plant)": (lambda: asap.ASAPRod(ARC, [5]), "pin"),
    "one gripped node (model)": (lambda: asap.servo_jacobian(M, [0], [3]), "pin"),
    "plain matrix to servo_jacobian": (lambda: asap.servo_jacobian(A, [0, 7], [3]), "ASAPModel"),
    "one gripped node (dense matrix)": (
        lambda: asap.schur_servo_jacobian(A.toarray(), [0], [3]),
        "pin",
    ),
    "one gripped node (plain sparse matrix)": (
        lambda: asap.schur_servo_jacobian(sp.csr_matrix(A), [0], [3]),
        "pin",
    ),
    "one interior gripped node, all servoed (dense)": (
        lambda: asap.schur_servo_jacobian(A.toarray(), [2], [0, 1, 3, 4, 5, 6, 7]),
        "pin",
    ),
    "one gripped node (ring, dense)": (
        lambda: asap.schur_servo_jacobian(
            asap.asap_matrix(RING_CLOSED_TWICE[:-1], closed=True).toarray(), [0], [3]
        ),
        "pin",
    ),
    "two gripped nodes at one place (asap_matrix)": (
        lambda: asap.servo_jacobian(asap.ASAPModel(LOOP), [0, 4], [2]),
        "pin",
    ),
    "two gripped nodes at one place (dense)": (
        lambda: asap.schur_servo_jacobian(asap.asap_matrix(LOOP).toarray(), [0, 4], [2]),
        "pin",
    ),
    "two gripped nodes at one place (controller)": (
        lambda: asap.ShapeController(LOOP, [2], asap.Rig(gripped=[0, 4])),
        "pin",
    ),
    "two anchors at one place (plant)": (lambda: asap.ASAPRod(LOOP, [0, 4]), "pin"),
    "one node (pinning)": (lambda: asap.check_pinned(ARC, [3]), "pin"),
    # ---- grippers -----------------------------------------------------------
    "gripper pair not adjacent": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(grippers=[(5, 7)])),
        "adjacent",
    ),
    "gripper of three nodes": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(grippers=[(5, 6, 7)])),
        "two adjacent",
    ),
    "gripper of one node twice": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(grippers=[(6, 6)])),
        "twice",
    ),
    "gripper not a pair": (lambda: asap.ShapeController(ARC, [3], asap.Rig(grippers=[6])), "pairs"),
    "no gripper": (lambda: asap.ShapeController(ARC, [3], asap.Rig(grippers=[])), "exactly one of"),
    "both gripped and grippers": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7], grippers=[(5, 6)])),
        "exactly one",
    ),
    "a node list for a rig": (
        lambda: asap.ShapeController(ARC, [3], [0, 7]),
        r"rig must be an asap.Rig \(e.g. asap.Rig\(gripped=\[0, 19\]\)",
    ),
    "neither gripped nor grippers": (lambda: asap.Rig(), "exactly one"),
    "gripped length zero": (lambda: asap.gripper_jacobian(0.3, 0.0), "length"),
    "gripped length negative": (lambda: asap.gripped_nodes_from_pose([0, 0, 0], -1.0), "length"),
    "gripped nodes at one place": (lambda: asap.gripper_pose([1, 1], [1, 1]), "same place"),
    # ---- gains ----------------------------------------------------------------
    "negative gain": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7]), gain=-1.0),
        "positive",
    ),
    "zero gain": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7]), gain=0),
        "positive",
    ),
    "NaN gain": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7]), gain=np.nan),
        "positive",
    ),
    "gain matrix of wrong size": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7]), gain=np.eye(3)),
        "4x4",
    ),
    "gain diagonal of wrong size": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7]), gain=[1, 2, 3]),
        "4x4",
    ),
    "gain matrix of wrong size (law 13)": (
        lambda: asap.ShapeController(
            ARC, [3], asap.Rig(grippers=[(6, 7)], anchored=[0]), gain=np.eye(4)
        ),
        "3x3",
    ),
    "gain not positive definite": (
        lambda: asap.ShapeController(
            ARC, [3], asap.Rig(gripped=[0, 7]), gain=np.diag([1, 1, -1, 1.0])
        ),
        "positive definite",
    ),
    "gain diagonal with a zero (law 13)": (
        lambda: asap.ShapeController(
            ARC, [3], asap.Rig(grippers=[(6, 7)], anchored=[0]), gain=[1, 1, 0]
        ),
        "positive definite",
    ),
    "gain skew part only": (
        lambda: asap.ShapeController(
            ARC, [3], asap.Rig(gripped=[0, 7]), gain=np.eye(4, k=1) - np.eye(4, k=-1)
        ),
        "positive definite",
    ),
    "NaN in gain matrix": (
        lambda: asap.ShapeController(
            ARC, [3], asap.Rig(gripped=[0, 7]), gain=np.diag([1, 1, np.nan, 1.0])
        ),
        "NaN",
    ),
    # ---- pose feature -------------------------------------------------------------
    "unknown feature": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7]), feature="curvature"),
        "feature",
    ),
    "pose feature of non-adjacent nodes": (
        lambda: asap.ShapeController(ARC, [2, 4], asap.Rig(gripped=[0, 7]), feature="pose"),
        "adjacent",
    ),
    "pose feature of one node": (
        lambda: asap.ShapeController(ARC, [3], asap.Rig(gripped=[0, 7]), feature="pose"),
        "adjacent",
    ),
    "pose target of length 2": (
        lambda: pose_ctrl().velocity(ARC[[3, 4]], [0.0, 0.0]),
        "pose target",
    ),
    "NaN in pose target": (lambda: pose_ctrl().velocity(ARC[[3, 4]], [0.0, np.nan, 0.0]), "finite"),
    "NaN in pose-feature q_s": (
        lambda: pose_ctrl().velocity([[0, 0], [np.nan, 1]], [0, 0, 0]),
        "NaN",
    ),
    "pose Jacobian without q_s": (lambda: pose_ctrl().jacobian(), "q_s"),
    "point pose of one place": (lambda: asap.point_pose_jacobian([1, 2], [1, 2]), "same place"),
    # ---- law (13) ---------------------------------------------------------------
    "law 13 velocity without gripper_poses": (
        lambda: law13().velocity(ARC[[3]], ARC[[3]]),
        "gripper_poses",
    ),
    "law 13 jacobian without gripper_poses": (lambda: law13().jacobian(), "gripper_poses"),
    "gripper poses on a law 11 controller": (
        lambda: law11().gripper_poses_jacobian([POSE]),
        "law \\(13\\)",
    ),
}


@pytest.mark.parametrize("make, word", list(CASES.values()), ids=list(CASES))
def test_bad_input_raises_a_readable_value_error(make, word):
    with pytest.raises(ValueError, match=word) as info:
        make()
    message = str(info.value)
    assert len(message.split()) >= 4, f"the message should be a sentence, got {message!r}"


def test_an_open_rod_may_end_where_it_starts():
    # only consecutive nodes must differ: the same points as an open rod are fine
    A_open = asap.asap_matrix(RING_CLOSED_TWICE)
    assert A_open.shape == (2 * N, 2 * N)


def test_integer_valued_floats_are_accepted_as_nodes():
    J = asap.servo_jacobian(M, [0, 7.0], [np.int64(3)])
    np.testing.assert_allclose(J, asap.servo_jacobian(M, [0, 7], [3]))


def test_unpinned_message_names_the_remedy():
    with pytest.raises(ValueError) as info:
        asap.ShapeController(ARC, [3], asap.Rig(gripped=[0]))
    assert "anchor" in str(info.value) and "two" in str(info.value)


# ---- node lists of check_pinned, rings, shared nodes, asymmetric and oversized matrices ----


@pytest.mark.parametrize(
    "nodes", [[0, N], [-1, 0], [0.5, 3]], ids=["out of range", "negative", "non-integer"]
)
def test_check_pinned_rejects_bad_node_indices(nodes):
    try:
        asap.check_pinned(ARC, nodes)
    except ValueError:
        return
    raise AssertionError(f"check_pinned accepted the node list {nodes}")


def test_pose_gripper_across_the_seam_of_a_ring():
    phi = 2 * np.pi * np.arange(N) / N
    ring = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    ctrl = asap.ShapeController(
        ring, [3], asap.Rig(grippers=[(N - 1, 0)], anchored=[5], closed=True)
    )
    assert ctrl.gripped == [N - 1, 0]


def test_two_grippers_sharing_a_node_are_rejected():
    rest = asap.straight_rod(10, 1.0)
    with pytest.raises(ValueError, match="held by two grippers"):
        asap.ShapeController(rest, [3], asap.Rig(grippers=[(5, 6), (6, 7)]))


def test_asymmetric_matrix_is_rejected():
    A = asap.asap_matrix(asap.straight_rod(8, 1.0)).toarray()
    A[0, 3] += 0.1
    with pytest.raises(ValueError, match="symmetric"):
        asap.schur_servo_jacobian(A, [0, 7], [3])


def test_plain_matrix_with_too_many_servoed_nodes_is_rejected_not_exhausting_memory():

    n = 2100
    A = asap.asap_matrix(asap.straight_rod(n, 1.0))  # a plain matrix: the Schur route
    with pytest.raises(ValueError, match="too many"):
        asap.schur_servo_jacobian(A, [0, n - 1], list(range(1, n - 1)))


# ---- arrays are copied on the way in and kept read-only -----------------------------------


@pytest.mark.parametrize("plant", [asap.ASAPRod, asap.ARAPRod, asap.ElasticRod])
def test_a_plants_rest_is_its_own_read_only_copy(plant):
    r = asap.straight_rod(10, 1.0)
    rod = plant(r, [0, 9])
    r *= 3  # the caller's array changes; the plant's rest must not
    rod.reset()
    np.testing.assert_array_equal(rod.rest, asap.straight_rod(10, 1.0))
    np.testing.assert_array_equal(rod.shape, asap.straight_rod(10, 1.0))
    assert not rod.rest.flags.writeable
    if hasattr(rod, "energy"):
        assert rod.energy() == 0.0


def test_a_controllers_rest_is_its_own_read_only_copy():
    r = asap.straight_rod(12, 1.0)
    ctrl = asap.ShapeController(r, [5], asap.Rig(gripped=[0, 11]))
    v0 = ctrl.velocity(r[[5]] + 0.01, r[[5]])
    r *= 3
    np.testing.assert_array_equal(ctrl.rest, asap.straight_rod(12, 1.0))
    assert not ctrl.rest.flags.writeable
    np.testing.assert_array_equal(
        ctrl.velocity(asap.straight_rod(12, 1.0)[[5]] + 0.01, r[[5]] / 3), v0
    )


def test_simulate_keeps_a_read_only_copy_of_the_target():
    c = asap.straight_rod(12, 1.0)
    target = c[[5]] + [[0.0, 0.02]]
    rec = asap.simulate(
        asap.ShapeController(c, [5], asap.Rig(gripped=[0, 11])),
        asap.ARAPRod(c, [0, 11]),
        target,
        steps=5,
    )
    kept = rec.targets.copy()
    target += 5.0
    np.testing.assert_array_equal(rec.targets, kept)
    assert not rec.targets.flags.writeable


def test_a_stored_measurement_is_not_the_callers_array():
    # Broyden keeps the previous measurement: editing the caller's arrays must not change it
    c = asap.straight_rod(12, 1.0)
    ctrl = asap.make_controller("broyden", c, [5], asap.Rig.both_ends(12))
    shape, state = c.copy(), c[[0, 11]].copy()
    ctrl.observe(shape, state)
    J0 = ctrl.jacobian().copy()
    ctrl.observe(shape, state)  # no motion: no update
    shape += 1.0
    state += 1.0
    ctrl.observe(c, c[[0, 11]])  # the same values as stored: still no update
    np.testing.assert_array_equal(ctrl.jacobian(), J0)


# ---- numeric inputs of the loop: complex, masked, fractional --------------------------------


def _loop():
    c = asap.straight_rod(12, 1.0)
    return c, asap.ShapeController(c, [5], asap.Rig(gripped=[0, 11])), asap.ARAPRod(c, [0, 11])


@pytest.mark.parametrize(
    "target, word",
    [
        (lambda c: c[[5]] + 1e-3j, "target has complex entries"),
        (lambda c: np.ma.masked_array(c[[5]], mask=[[True, False]]), "target is a masked array"),
        (lambda c: "far", "target must be an array"),
        (lambda c: None, "target must be an array"),
        (lambda c: np.zeros((2, 2)), "targets q_sd must hold 1 points"),
    ],
    ids=["complex", "masked", "string", "None", "two rows"],
)
def test_simulate_refuses_a_bad_target_by_name(target, word):
    c, ctrl, plant = _loop()
    with pytest.raises(ValueError, match=word):
        asap.simulate(ctrl, plant, target(c), steps=2)


def test_a_pose_target_that_is_complex_or_masked_is_refused():
    c = asap.straight_rod(12, 1.0)
    ctrl = asap.ShapeController(c, [5, 6], asap.Rig(gripped=[0, 11]), feature="pose")
    with pytest.raises(ValueError, match="pose target has complex entries"):
        ctrl.error(c[[5, 6]], [0.5, 0.0, 1j])
    with pytest.raises(ValueError, match="pose target is a masked array"):
        ctrl.error(c[[5, 6]], np.ma.masked_array([0.5, 0.0, 0.0], mask=[0, 1, 0]))


# ---- check_pinned: free of units and of where the rod lies (case 5) ---------------------------


@pytest.mark.parametrize(
    "scale, offset",
    [(1.0, 1e5), (1e9, 0.0), (1e-9, 0.0), (1e-12, 0.0), (1e12, 0.0), (1e12, 1e14), (1e-9, 1e-4)],
    ids=["1 m at 1e5 m", "in nanometres", "1 nm", "1 pm", "1e12 m", "1e12 m far", "1 nm at 0.1 mm"],
)
def test_check_pinned_is_free_of_units_and_offset(scale, offset):
    c = scale * ARC + offset
    asap.check_pinned(c, [0, N - 1])  # two distinct nodes pin the shape at any scale
    asap.ShapeController(c, [3], asap.Rig(gripped=[0, N - 1]))
    asap.ARAPRod(c, [0, N - 1])
    with pytest.raises(ValueError, match="do not pin"):
        asap.check_pinned(c, [3])
    # two nodes at one rest place do not pin it, at any scale or offset; a third one does
    loop = scale * LOOP + offset
    with pytest.raises(ValueError, match="do not pin"):
        asap.check_pinned(loop, [0, 4])
    asap.check_pinned(loop, [0, 1, 4])


# ---- the loop names what is wrong: sizes differ, the loop diverged (case 6) ------------------


def test_simulate_with_a_plant_of_another_size_says_so():
    c, ctrl, _ = _loop()
    other = asap.ARAPRod(asap.straight_rod(15, 1.0), [0, 11])
    with pytest.raises(ValueError, match="rod of 12 nodes but the plant has 15"):
        asap.simulate(ctrl, other, c[[5]] + 0.01, steps=3)


@pytest.mark.parametrize("plant", [asap.ASAPRod, asap.ARAPRod, asap.ElasticRod])
@pytest.mark.parametrize("gain, at", [(2000.0, 2), (50.0, 28)], ids=["k dt = 100", "k dt = 2.5"])
def test_an_unstable_loop_says_it_diverged_with_the_step_and_gain_dt(plant, gain, at):
    c = asap.straight_rod(12, 1.0)
    ctrl = asap.ShapeController(c, [5], asap.Rig(gripped=[0, 11]), gain=gain)
    with pytest.raises(asap.LoopDiverged) as info:
        asap.simulate(ctrl, plant(c, [0, 11]), c[[5]] + [[0.0, 0.01]], dt=0.05, steps=400)
    msg = str(info.value)
    assert f"diverged at step {at}" in msg
    assert f"gain * dt = {gain * 0.05:.3g}" in msg and "lower the gain or dt" in msg
    assert "constrained_positions" not in msg  # no internal name


# ---- wrong types name the argument (case 7) --------------------------------------------------

C12 = asap.straight_rod(12, 1.0)

TYPE_CASES = {
    "straight_rod length None": (lambda: asap.straight_rod(5, None), "length"),
    "straight_rod n string": (lambda: asap.straight_rod("5", 1.0), "number of nodes n"),
    "gripper_jacobian array": (lambda: asap.gripper_jacobian(np.array([0.1, 0.2]), 1.0), "beta"),
    "gripper_jacobian length string": (lambda: asap.gripper_jacobian(0.1, "a"), "grip_length"),
    "string gain": (
        lambda: asap.ShapeController(C12, [5], asap.Rig(gripped=[0, 11]), gain="fast"),
        "gain",
    ),
    "unknown feature": (
        lambda: asap.ShapeController(C12, [5], asap.Rig(gripped=[0, 11]), feature="foggy"),
        "feature must be",
    ),
    "unknown controller": (
        lambda: asap.make_controller("foggy", C12, [5], asap.Rig.both_ends(12)),
        "unknown controller 'foggy'",
    ),
    "pose of coinciding servoed nodes": (
        lambda: asap.ShapeController(
            C12, [5, 6], asap.Rig(gripped=[0, 11]), feature="pose"
        ).velocity([[1, 1], [1, 1]], [0, 0, 0]),
        "two servoed nodes",
    ),
    "Rig.both_ends string": (lambda: asap.Rig.both_ends("foggy"), "n \\(the number of nodes"),
    "Rig.pose_ends None": (lambda: asap.Rig.pose_ends(None), "n \\(the number of nodes"),
    "Rig.clamped 2.5": (lambda: asap.Rig.clamped(2.5), "n \\(the number of nodes"),
    "Rig.ring string count": (lambda: asap.Rig.ring(10, count="a"), "count"),
    "Rig.ring no gripper": (lambda: asap.Rig.ring(10, count=0), "count"),
    "Rig closed string": (lambda: asap.Rig(gripped=[0, 5], closed="no"), "closed"),
    "controller closed string": (
        lambda: asap.ShapeController(C12, [5], asap.Rig(gripped=[0, 11], closed="no")),
        "closed",
    ),
    "wrap_angle string": (lambda: asap.wrap_angle("a"), "angles to wrap"),
    "wrap_angle None": (lambda: asap.wrap_angle(None), "angles to wrap"),
    "wrap_angle complex": (lambda: asap.wrap_angle(1j), "angles to wrap"),
    "gripper_pose None": (lambda: asap.gripper_pose(None, [1, 1]), "g1"),
    "gripper_pose three numbers": (lambda: asap.gripper_pose([1, 1], [1, 2, 3]), "g2"),
    "point_pose complex": (lambda: asap.point_pose([0, 1j], [1, 1]), "q_i"),
    "point_pose_jacobian string": (lambda: asap.point_pose_jacobian([0, 0], "ab"), "q_j"),
    "gripped_nodes_from_pose string": (lambda: asap.gripped_nodes_from_pose("abc", 1.0), "pose"),
    "gripped_nodes_from_pose complex": (
        lambda: asap.gripped_nodes_from_pose([0, 0, 1j], 1.0),
        "pose",
    ),
    "gripped_nodes_from_pose length None": (
        lambda: asap.gripped_nodes_from_pose([0, 0, 0], None),
        "grip_length",
    ),
    "simulate a string plant": (
        lambda: asap.simulate(
            asap.ShapeController(C12, [5], asap.Rig(gripped=[0, 11])), "rod", C12[[5]]
        ),
        "plant must be a simulated rod",
    ),
    "simulate a string controller": (
        lambda: asap.simulate("ctrl", asap.ARAPRod(C12, [0, 11]), C12[[5]]),
        "controller must be a shape controller",
    ),
    "simulate settings a dict": (
        lambda: asap.simulate(
            asap.ShapeController(C12, [5], asap.Rig(gripped=[0, 11])),
            asap.ARAPRod(C12, [0, 11]),
            C12[[5]],
            {},
        ),
        "settings must be an asap.LoopSettings",
    ),
}


@pytest.mark.parametrize("make, word", list(TYPE_CASES.values()), ids=list(TYPE_CASES))
def test_a_wrong_type_names_the_argument(make, word):
    with pytest.raises(ValueError, match=word) as info:
        make()
    assert len(str(info.value).split()) >= 4, str(info.value)


# ---- round two: one check per kind, settings after construction, bounded work ---------------


def test_a_fixed_setting_is_refused_as_an_attribute_and_a_value_error():
    rod = asap.ElasticRod(asap.imperfect_rest(C), [0, N - 1])
    with pytest.raises(_checks.FixedSetting, match="ElasticRod.EA is fixed at construction"):
        rod.EA = 1.0
    assert issubclass(_checks.FixedSetting, AttributeError)
    assert issubclass(_checks.FixedSetting, ValueError)
    assert rod.EA == asap.plants.EA  # unchanged


@pytest.mark.parametrize(
    "make, word",
    [
        (lambda: _checks.as_names("asap", "controllers", ("asap", "dr")), "the string 'asap'"),
        (lambda: _checks.as_names(["asap", "asap"], "controllers", ("asap",)), "more than once"),
        (lambda: _checks.as_names([], "controllers", ("asap",)), "is empty"),
        (lambda: _checks.as_names(5, "controllers", ("asap",)), "list of names"),
        (lambda: _checks.as_choice(["a"], "kind", ("a", "b")), "unknown kind"),
        (lambda: _checks.as_optional_count(2.0, "steps"), "whole number"),
        (lambda: _checks.as_count(7, "count", maximum=5), "<= 5"),
        (lambda: _checks.as_real_array(sp.eye(2), "A"), "sparse matrix"),
        (lambda: _checks.as_real_array(np.array(["2020-01-01"], dtype="M8[D]"), "t"), "array of"),
        (lambda: _checks.as_flag(np.array(1), "closed"), "True or False"),
    ],
)
def test_the_one_checks_refuse_with_a_sentence(make, word):
    with pytest.raises(ValueError, match=word):
        make()


def test_the_one_checks_accept_numpy_integers_and_flags():
    assert (
        _checks.as_count(np.int32(3), "n") == 3 and type(_checks.as_count(np.int64(3), "n")) is int
    )
    assert _checks.as_count(np.array(4), "n") == 4
    assert _checks.as_flag(np.bool_(True), "closed") is True
    assert _checks.as_flag(np.array(False), "closed") is False
    assert _checks.as_optional_count(None, "steps") is None
    assert _checks.as_names(("dr", "asap"), "controllers", ("asap", "dr")) == ("dr", "asap")


def test_a_checked_setting_applies_from_the_next_solve():
    plant = asap.ARAPRod(ARC, [0, N - 1])
    goal = ARC[[0, N - 1]] + [[0.0, 0.0], [0.02, 0.1]]
    plant.equilibrium(goal)
    tight = plant.iterations
    plant.reset()
    plant.tol = 1e-3
    assert plant.tol == 1e-3
    plant.equilibrium(goal)
    assert plant.iterations < tight
    with pytest.raises(ValueError, match="ARAPRod.tol must be a positive"):
        plant.tol = 0.0
    assert plant.tol == 1e-3  # a refused value changes nothing


def test_mujoco_converged_means_the_force_balance_holds():
    rest = asap.imperfect_rest(asap.straight_rod(20, 1.0))
    good = asap.plants.MujocoRod(rest, [0, 19])
    good.equilibrium([[0, 0], [0.9, 0.1]])
    assert good.converged and good.residual < 1e-4
    loose = asap.plants.MujocoRod(rest, [0, 19], regularization=1e4, strict=False)
    loose.equilibrium([[0, 0], [0.9, 0.1]])
    assert loose.steps == 1 and not loose.converged and loose.residual > 1e-2
    # a looser force balance, stated, accepts the same settle
    lenient = asap.plants.MujocoRod(rest, [0, 19], regularization=1e4, force_tol=1.0, strict=False)
    lenient.equilibrium([[0, 0], [0.9, 0.1]])
    assert lenient.converged
    with pytest.raises(ValueError, match="force_tol must be a positive"):
        lenient.force_tol = -1.0


def test_mujoco_says_when_it_stands_on_a_saddle():
    rod = asap.plants.MujocoRod(
        asap.straight_rod(20, 1.0), [0, 19], strict=False, saddle_check=True
    )
    q = rod.equilibrium([[0, 0], [0.9, 0]])
    assert rod.converged and rod.saddle is True and np.ptp(q[:, 1]) == 0.0  # straight, pushed
    assert rod.is_saddle()
    rod.equilibrium([[0, 0], [1.0, 0.05]])  # pulled, no longer pushed end to end
    assert rod.saddle is False
    unchecked = asap.plants.MujocoRod(asap.straight_rod(20, 1.0), [0, 19], strict=False)
    unchecked.equilibrium([[0, 0], [0.9, 0]])
    assert unchecked.saddle is None and unchecked.is_saddle()  # on request


def test_mujoco_refuses_a_collapsed_rod_and_holds_every_node():
    rest = asap.imperfect_rest(asap.straight_rod(20, 1.0))
    rod = asap.plants.MujocoRod(rest, [0, 19], strict=False)
    rod.equilibrium([[0, 0], [0, 0]])
    assert not rod.converged
    held = asap.plants.MujocoRod(rest, list(range(20)))
    q = held.equilibrium(rest + 0.01)
    assert np.array_equal(q, rest + 0.01) and held.converged and held.steps == 0


def test_the_sparse_stiffness_is_the_dense_one(monkeypatch):
    rest = asap.imperfect_rest(asap.arc_rod(30, 1.0, 1.0))
    rig = asap.Rig.clamped(30)
    p = rig.positions(rig.state(rest) + [-0.1, 0.1, 0.5], rest)
    dense = asap.plants.MujocoRod(rest, rig, EA=4e5)
    dense.equilibrium(p)
    Hd, _ = dense._stiffness()
    Jd, saddle = dense.equilibrium_jacobian(), dense.is_saddle()
    monkeypatch.setattr(mujoco_rod, "DENSE_JOINTS", 10)
    sparse = asap.plants.MujocoRod(rest, rig, EA=4e5)
    sparse.equilibrium(p)
    Hs, _ = sparse._stiffness()
    assert sp.issparse(Hs) and not sp.issparse(Hd)
    assert np.abs(Hs.toarray() - Hd).max() <= 1e-9 * np.abs(Hd).max()
    Js = sparse.equilibrium_jacobian()
    assert np.abs(Js - Jd).max() <= 1e-8 * np.abs(Jd).max()
    assert saddle is sparse.is_saddle() is False


def test_the_banded_positive_definite_test_agrees_with_the_eigenvalues():
    rng = np.random.default_rng(0)
    for _ in range(100):
        n, bw = int(rng.integers(1, 30)), int(rng.integers(0, 5))
        A = np.zeros((n, n))
        for i in range(n):
            for j in range(i, min(n, i + bw + 1)):
                A[i, j] = A[j, i] = rng.normal()
        A += rng.uniform(-1.0, 5.0) * np.eye(n)
        ab = np.zeros((bw + 1, n))
        for j in range(n):
            for i in range(max(0, j - bw), j + 1):
                ab[bw + i - j, j] = A[i, j]
        assert mujoco_rod._banded_positive_definite(ab) == (np.linalg.eigvalsh(A).min() > 0)


def test_a_newton_plant_says_when_it_ends_on_a_saddle():
    rest = asap.imperfect_rest(asap.straight_rod(20, 1.0))
    plant = asap.ARAPRod(rest, [0, 19], tol=1e3, strict=False)  # every iterate "converges"
    plant.equilibrium([[0, 0], [0.9, 0.1]])
    assert plant.converged and plant.saddle
    strict = asap.ARAPRod(rest, [0, 19])
    strict.equilibrium([[0, 0], [0.9, 0.1]])
    assert strict.converged and not strict.saddle


def test_the_asap_map_through_its_factor_is_the_dense_map(monkeypatch):
    from asap.plants import asap_rod

    rest = asap.arc_rod(30, 1.0, 1.2)
    cons = [0, 1, 14, 29]
    p = rest[cons] + np.array([[0, 0], [0, 0.01], [0.02, 0.03], [-0.05, 0.04]])
    dense = asap.ASAPRod(rest, cons)
    monkeypatch.setattr(asap_rod, "MAX_DENSE_MAP_BYTES", 0)
    factor = asap.ASAPRod(rest, cons)
    assert isinstance(dense._map, np.ndarray) and not isinstance(factor._map, np.ndarray)
    assert np.abs(factor.equilibrium(p) - dense.equilibrium(p)).max() < 1e-12
    assert np.abs(factor.equilibrium_jacobian() - dense.equilibrium_jacobian()).max() < 1e-12


def test_choose_grasp_counts_before_it_scores_and_reports_progress():
    rest = asap.straight_rod(20, 1.0)
    with pytest.raises(ValueError, match=r"would score up to \d+ grasps .*max_candidates = 10"):
        asap.choose_grasp(rest, [10], [[0.5, 0.05]], count=2, stride=1, max_candidates=10)
    seen = []
    rig = asap.choose_grasp(
        rest, [10], [[0.5, 0.05]], candidates=[asap.Rig.both_ends(20)], settings=None,
        progress=lambda stage, done, total: seen.append((stage, done, total)),
    )  # fmt: skip
    assert rig == asap.Rig.both_ends(20)
    assert seen == [("coarse", 1, 1), ("refine", 1, 1)]
    with pytest.raises(ValueError, match="progress must be a function"):
        asap.choose_grasp(rest, [10], [[0.5, 0.05]], progress="yes")
