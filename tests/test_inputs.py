"""Every bad input raises ValueError with a sentence naming the problem.

Never a NaN result, a LinAlgError or an IndexError: ``pytest.raises(ValueError)``
lets any other exception fail the test.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import asap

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
    return asap.ShapeController(ARC, [3], gripped=[0, N - 1])


def law13():
    return asap.ShapeController(ARC, [3], grippers=[(N - 2, N - 1)], anchored=[0])


def pose_ctrl():
    return asap.ShapeController(ARC, [3, 4], gripped=[0, N - 1], feature="pose")


POSE = asap.gripper_pose(ARC[N - 2], ARC[N - 1])

CASES = {
    # ---- array shapes -------------------------------------------------------
    "rest with 3 columns": (lambda: asap.asap_matrix(np.zeros((5, 3))), "shape"),
    "rest of odd flat length": (lambda: asap.asap_matrix(np.arange(5.0)), "shape"),
    "rest not numeric": (lambda: asap.asap_matrix("abc"), "2D points"),
    "rest ragged": (lambda: asap.asap_matrix([[0, 0], [1]]), "2D points"),
    "controller rest with 3 columns": (
        lambda: asap.ShapeController(np.zeros((5, 3)), [2], gripped=[0, 4]),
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
        lambda: asap.ShapeController(NAN_REST, [3], gripped=[0, 7]),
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
        lambda: asap.ShapeController([[0, 0], [1, 0]], [0], gripped=[1]),
        "at least 3 nodes",
    ),
    "length of 1 node": (lambda: asap.rod_length([[0, 0]]), "at least 2 nodes"),
    "zero rod length": (lambda: asap.straight_rod(5, 0.0), "length"),
    # ---- coincident consecutive rest nodes -------------------------------------
    "repeated rest node": (lambda: asap.asap_matrix(REPEATED), "same place"),
    "repeated rest node (energy)": (lambda: asap.asap_energy(C, REPEATED), "same place"),
    "repeated rest node (null space)": (lambda: asap.null_space_basis(REPEATED), "same place"),
    "repeated rest node (controller)": (
        lambda: asap.ShapeController(REPEATED, [2], gripped=[0, 7]),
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
        lambda: asap.ShapeController(RING_CLOSED_TWICE, [2], gripped=[0, 4], closed=True),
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
    "nested node list": (lambda: asap.ShapeController(ARC, [3], gripped=[[0, 7]]), "integer"),
    "controller node out of range": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, N]),
        "out of range",
    ),
    "controller negative anchor": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], anchored=[-2]),
        "out of range",
    ),
    "controller non-integer servoed": (
        lambda: asap.ShapeController(ARC, [2.5], gripped=[0, 7]),
        "integer",
    ),
    "controller repeated servoed": (
        lambda: asap.ShapeController(ARC, [3, 3], gripped=[0, 7]),
        "listed twice",
    ),
    "plant node out of range": (lambda: asap.ASAPRod(ARC, [0, N]), "out of range"),
    "plant repeated node": (lambda: asap.ASAPRod(ARC, [0, 0, 7]), "listed twice"),
    "plant negative node": (lambda: asap.ASAPRod(ARC, [-1, 0]), "out of range"),
    "gripper node out of range": (
        lambda: asap.ShapeController(ARC, [3], grippers=[(N - 1, N)]),
        "out of range",
    ),
    # ---- roles ------------------------------------------------------------------
    "gripped and servoed": (lambda: asap.servo_jacobian(M, [0, 7], [7]), "also"),
    "gripped and servoed (partition)": (lambda: asap.partition(N, [0, 7], [0]), "one role"),
    "gripped and servoed (controller)": (
        lambda: asap.ShapeController(ARC, [7], gripped=[0, 7]),
        "also servoed",
    ),
    "anchored and gripped": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], anchored=[7]),
        "also gripped",
    ),
    "anchored and servoed": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], anchored=[3]),
        "also servoed",
    ),
    "anchored and pose-gripped": (
        lambda: asap.ShapeController(ARC, [3], grippers=[(6, 7)], anchored=[6]),
        "also gripped",
    ),
    "servoed and pose-gripped": (
        lambda: asap.ShapeController(ARC, [6], grippers=[(6, 7)], anchored=[0]),
        "also",
    ),
    "a node in two grippers": (
        lambda: asap.ShapeController(ARC, [3], grippers=[(5, 6), (6, 7)]),
        "node 6",
    ),
    "no servoed node": (lambda: asap.ShapeController(ARC, [], gripped=[0, 7]), "servoed"),
    "servoed None": (lambda: asap.ShapeController(ARC, None, gripped=[0, 7]), "servoed"),
    "no servoed node (jacobian)": (lambda: asap.servo_jacobian(M, [0, 7], []), "servoed"),
    "no gripped node (jacobian)": (lambda: asap.servo_jacobian(M, [], [3]), "gripped"),
    "no constrained node (plant)": (lambda: asap.ASAPRod(ARC, []), "constrained"),
    # ---- gripping that does not pin the shape -----------------------------------
    "one gripped node (controller)": (lambda: asap.ShapeController(ARC, [3], gripped=[0]), "pin"),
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
        lambda: asap.ShapeController(LOOP, [2], gripped=[0, 4]),
        "pin",
    ),
    "two anchors at one place (plant)": (lambda: asap.ASAPRod(LOOP, [0, 4]), "pin"),
    "one node (pinning)": (lambda: asap.check_pinned(ARC, [3]), "pin"),
    # ---- grippers -----------------------------------------------------------
    "gripper pair not adjacent": (
        lambda: asap.ShapeController(ARC, [3], grippers=[(5, 7)]),
        "adjacent",
    ),
    "gripper of three nodes": (
        lambda: asap.ShapeController(ARC, [3], grippers=[(5, 6, 7)]),
        "two adjacent",
    ),
    "gripper of one node twice": (
        lambda: asap.ShapeController(ARC, [3], grippers=[(6, 6)]),
        "twice",
    ),
    "gripper not a pair": (lambda: asap.ShapeController(ARC, [3], grippers=[6]), "pairs"),
    "no gripper": (lambda: asap.ShapeController(ARC, [3], grippers=[]), "no gripper"),
    "both gripped and grippers": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], grippers=[(5, 6)]),
        "exactly one",
    ),
    "neither gripped nor grippers": (lambda: asap.ShapeController(ARC, [3]), "exactly one"),
    "gripped length zero": (lambda: asap.gripper_jacobian(0.3, 0.0), "length"),
    "gripped length negative": (lambda: asap.gripped_nodes_from_pose([0, 0, 0], -1.0), "length"),
    "gripped nodes at one place": (lambda: asap.gripper_pose([1, 1], [1, 1]), "same place"),
    # ---- gains ----------------------------------------------------------------
    "negative gain": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], gain=-1.0),
        "positive",
    ),
    "zero gain": (lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], gain=0), "positive"),
    "NaN gain": (lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], gain=np.nan), "positive"),
    "gain matrix of wrong size": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], gain=np.eye(3)),
        "4x4",
    ),
    "gain diagonal of wrong size": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], gain=[1, 2, 3]),
        "4x4",
    ),
    "gain matrix of wrong size (law 13)": (
        lambda: asap.ShapeController(ARC, [3], grippers=[(6, 7)], anchored=[0], gain=np.eye(4)),
        "3x3",
    ),
    "gain not positive definite": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], gain=np.diag([1, 1, -1, 1.0])),
        "positive definite",
    ),
    "gain diagonal with a zero (law 13)": (
        lambda: asap.ShapeController(ARC, [3], grippers=[(6, 7)], anchored=[0], gain=[1, 1, 0]),
        "positive definite",
    ),
    "gain skew part only": (
        lambda: asap.ShapeController(
            ARC, [3], gripped=[0, 7], gain=np.eye(4, k=1) - np.eye(4, k=-1)
        ),
        "positive definite",
    ),
    "NaN in gain matrix": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], gain=np.diag([1, 1, np.nan, 1.0])),
        "NaN",
    ),
    # ---- pose feature -------------------------------------------------------------
    "unknown feature": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], feature="curvature"),
        "feature",
    ),
    "pose feature of non-adjacent nodes": (
        lambda: asap.ShapeController(ARC, [2, 4], gripped=[0, 7], feature="pose"),
        "adjacent",
    ),
    "pose feature of one node": (
        lambda: asap.ShapeController(ARC, [3], gripped=[0, 7], feature="pose"),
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
        asap.ShapeController(ARC, [3], gripped=[0])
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
    ctrl = asap.ShapeController(ring, [3], grippers=[(N - 1, 0)], anchored=[5], closed=True)
    assert ctrl.gripped == [N - 1, 0]


def test_two_grippers_sharing_a_node_are_rejected():
    rest = asap.straight_rod(10, 1.0)
    with pytest.raises(ValueError, match="held by two grippers"):
        asap.ShapeController(rest, [3], grippers=[(5, 6), (6, 7)])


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
