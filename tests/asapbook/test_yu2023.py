"""Yu et al.'s Obi rods: the vendored files, their layout, the frame conversions, malformed files
refused, and the statistics and predictions of chapter 13."""

from __future__ import annotations

import hashlib
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import asap
from asapbook.datasets import yu2023 as Y
from asapbook.experiments import obi_prediction as OP

ROOT = Path(__file__).resolve().parents[2]
FOLDER = ROOT / "data" / "external" / "yu2023"


@pytest.fixture(scope="module")
def raw() -> dict[int, np.ndarray]:
    with np.load(Y.ARCHIVE) as z:
        return {k: z[f"state_{k}"] for k in Y.DLOS}


@pytest.fixture(scope="module")
def run3() -> Y.Run:
    return Y.load(3)


# ------------------------------------------------------------------ the vendored files


def test_the_archive_holds_the_original_files_byte_for_byte():
    with zipfile.ZipFile(Y.ARCHIVE) as z:
        names = sorted(z.namelist())
        digests = {n: hashlib.sha256(z.read(n)).hexdigest() for n in names}
    assert names == sorted(
        [f"state_{k}.npy" for k in (1, 2, 3, 4, 5)]
        + ["desired_positions_2D.npy", "desired_positions_3D.npy"]
    )
    # the checksums of the source's files, as computed when they were taken
    assert digests["state_1.npy"] == (
        "688e55d942e66554ea711673d4c578ad78a0e88c3591871b96d42dfc0aac3d23"
    )
    assert digests["desired_positions_3D.npy"] == (
        "8888ea363a88443b99ce23ab567e693d7446b1aaadf476457db7fd0d23ae657a"
    )
    assert Y.archive_checksums() == Y.SHA256
    assert 5e6 < Y.ARCHIVE.stat().st_size < 8e6  # compressed


def test_the_readme_gives_source_commit_licence_and_every_checksum():
    text = (FOLDER / "README.md").read_text(encoding="utf-8")
    assert Y.SOURCE in text and Y.COMMIT in text
    for original, digest in Y.SHA256.items():
        assert original in text and digest in text
    licence = (FOLDER / "LICENSE").read_text(encoding="utf-8")
    assert licence.startswith("MIT License") and "Mingrui Yu" in licence


def test_no_held_out_rod_is_vendored():
    with zipfile.ZipFile(Y.ARCHIVE) as z:
        names = z.namelist()
    assert not any(re.search(r"state_(0|[6-9]|10)\b", n) for n in names)
    for dlo in (6, 7, 8, 9, 10):
        with pytest.raises(ValueError, match="held-out"):
            Y.load(dlo)
    for bad in (0, 11, 2.0, True, "1"):
        with pytest.raises(ValueError, match="vendored rods"):
            Y.load(bad)


# ------------------------------------------------------------------ the layout


def test_each_state_file_is_six_thousand_rows_of_117_floats(raw):
    for k, a in raw.items():
        assert a.shape == (6000, 117) and a.dtype == np.float32
        # nominal lengths 0.3 ... 0.7 m for DLOs 1 ... 5 (Yu et al.'s table of rods)
        assert np.all(a[:, 0] == np.float32(0.2 + 0.1 * k))


def test_features_0_and_9_sit_on_the_end_effectors(raw):
    for a in raw.values():
        f = a[:, 1:31].reshape(-1, 10, 3)
        assert np.abs(f[:, 0] - a[:, 31:34]).max() < 3e-3
        assert np.abs(f[:, 9] - a[:, 38:41]).max() < 3e-3
        assert np.abs(f[:, :, 2]).max() < 7e-3 and np.all(a[:, [33, 40]] == 0)


def test_row_t_plus_1_holds_the_velocities_from_t_to_t_plus_1(raw):
    a = raw[2].astype(float)
    for pos, lin in ((31, 75), (38, 81)):
        step = np.diff(a[:, pos : pos + 3], axis=0)
        assert np.abs(a[1:, lin : lin + 3] * 0.1 - step).max() < 1e-6
        assert np.abs(a[:-1, lin : lin + 3] * 0.1 - step).max() > 1e-3  # not row t's
    # the stored feature velocities are the steps of the features, nearly: to a median 0.7 %
    step = np.diff(a[:, 1:31], axis=0)
    off = np.linalg.norm(a[1:, 45:75] * 0.1 - step, axis=1) / np.linalg.norm(step, axis=1)
    assert np.median(off) < 0.01 and np.mean(off > 0.05) < 0.1
    early = np.linalg.norm(a[:-1, 45:75] * 0.1 - step, axis=1) / np.linalg.norm(step, axis=1)
    assert np.median(early) > 3 * np.median(off)  # not row t's


def test_angular_velocities_are_in_units_of_two_pi_rad_per_s(raw):
    a = raw[4].astype(float)
    yaw = np.unwrap(Rotation.from_quat(a[:, 34:38]).as_euler("xyz")[:, 2])
    turn = np.diff(yaw)
    w = a[1:, 80]  # the left end effector's stored w_z
    assert np.abs(2 * np.pi * w * 0.1 - turn).max() < 5e-3
    assert np.abs(w * 0.1 - turn).max() > 5e-3  # not rad/s


def test_forty_constant_actions_of_150_rows(raw):
    for a in raw.values():
        vel = a[:, 75:87]
        change = np.flatnonzero(np.abs(np.diff(vel, axis=0)).max(axis=1) > 0) + 1
        assert change.tolist() == [1 + 150 * b for b in range(40)]
        assert np.all(vel[0] == 0)


def test_action_blocks():
    b = Y.action_blocks(301)
    assert b[0] == -1 and np.all(b[1:151] == 0) and np.all(b[151:] == 1)
    with pytest.raises(ValueError):
        Y.action_blocks(0)


def test_a_loaded_run(run3):
    assert run3.rows == 6000 and run3.actions == 40 and run3.length == pytest.approx(0.5)
    assert run3.features.shape == (6000, 10, 2) and run3.poses.shape == (6000, 2, 3)
    assert 0 < run3.off_plane < 0.01
    # row 0: straight along +y from (0, -0.25) to (0, 0.25), both tangents along +y
    assert np.allclose(run3.poses[0, :, :2], [[0, -0.25], [0, 0.25]], atol=1e-6)
    assert np.allclose(run3.poses[0, :, 2], np.pi / 2)
    assert np.all(run3.twists[0] == 0)


def test_the_desired_shapes():
    d2, d3 = Y.desired_shapes("2D"), Y.desired_shapes("3D")
    assert d2.shape == d3.shape == (100, 10, 3)
    assert np.abs(d2[:, :, 2]).max() < 2e-3 and np.abs(d3[:, :, 2]).max() > 0.1
    with pytest.raises(ValueError):
        Y.desired_shapes("4D")


# ------------------------------------------------------------------ the frames


def test_gripper_angle_is_the_turn_plus_a_quarter():
    # a turn psi about z carries +y to (-sin psi, cos psi): at angle psi + pi/2
    for psi, beta in (
        (0.0, np.pi / 2),
        (np.pi / 2, -np.pi),
        (-np.pi / 2, 0.0),
        (1.0, 1.0 + np.pi / 2),
    ):
        q = Rotation.from_euler("z", psi).as_quat()  # (x, y, z, w)
        assert np.isclose(np.cos(Y.gripper_angle(q) - beta), 1.0)
    qs = Rotation.from_euler("z", [[0.1], [0.2], [0.3]]).as_quat().reshape(3, 1, 4)
    assert Y.gripper_angle(qs).shape == (3, 1)


def test_gripper_angle_refuses_what_is_not_a_planar_turn():
    with pytest.raises(ValueError, match="not a unit quaternion"):
        Y.gripper_angle([0.0, 0.0, 0.0, 2.0])
    with pytest.raises(ValueError, match="not a unit quaternion turning about z"):
        Y.gripper_angle(Rotation.from_euler("x", 0.2).as_quat())
    with pytest.raises(ValueError):
        Y.gripper_angle([0.0, 0.0, 1.0])


def test_the_gripper_angle_is_the_rods_tangent_in_the_data(run3):
    t = run3.features[:, 1] - run3.features[:, 0]
    cos = np.cos(np.arctan2(t[:, 1], t[:, 0]) - run3.poses[:, 0, 2])
    assert np.quantile(cos, 0.01) > 0.8  # the chord to the next feature, not the tangent itself
    t = run3.features[:, 9] - run3.features[:, 8]
    cos = np.cos(np.arctan2(t[:, 1], t[:, 0]) - run3.poses[:, 1, 2])
    assert np.quantile(cos, 0.01) > 0.8  # also at the right end: the way features are numbered


def test_planar_twist():
    tw = Y.planar_twist([0.1, -0.2, 0.0], [0.0, 0.0, 0.5])
    assert np.allclose(tw, [0.1, -0.2, np.pi])
    with pytest.raises(ValueError, match="x-y plane"):
        Y.planar_twist([0.1, 0.0, 0.01], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="x-y plane"):
        Y.planar_twist([0.1, 0.0, 0.0], [0.01, 0.0, 0.0])
    with pytest.raises(ValueError):
        Y.planar_twist([0.1, 0.0], [0.0, 0.0, 0.0])


def test_shift_twist_by_hand():
    # turning at 1 rad/s about the origin: the point (1, 0) moves at (0, 1), (0, 2) at (-2, 0)
    assert np.allclose(Y.shift_twist([0, 0, 1], [0, 0], [1, 0]), [0, 1, 1])
    assert np.allclose(Y.shift_twist([0, 0, 1], [0, 0], [0, 2]), [-2, 0, 1])
    # a translation is the same everywhere
    assert np.allclose(Y.shift_twist([0.3, -0.1, 0], [0, 0], [5, 7]), [0.3, -0.1, 0])
    # and shifting there and back is the identity
    rng = np.random.default_rng(0)
    t, a, b = rng.standard_normal(3), rng.standard_normal(2), rng.standard_normal(2)
    assert np.allclose(Y.shift_twist(Y.shift_twist(t, a, b), b, a), t)


def test_gripper_state_puts_the_end_node_on_the_end_effector():
    lg = 0.02
    pose = np.array([0.3, -0.1, 0.7])
    left = Y.gripper_state(pose, lg, "left")
    right = Y.gripper_state(pose, lg, "right")
    assert np.isclose(left[2], 0.7) and np.isclose(right[2], 0.7)
    # the library's own map from a gripper pose to its two nodes (i, i+1)
    assert np.allclose(asap.gripped_nodes_from_pose(left, lg)[0], pose[:2])  # node 0
    assert np.allclose(asap.gripped_nodes_from_pose(right, lg)[1], pose[:2])  # node n-1
    with pytest.raises(ValueError, match="left"):
        Y.gripper_state(pose, lg, "middle")
    with pytest.raises(ValueError, match="grip_length"):
        Y.gripper_state(pose, 0.0, "left")


def test_gripper_velocity_moves_the_end_node_as_the_end_effector():
    rng = np.random.default_rng(1)
    lg = 0.03
    for end, node in (("left", 0), ("right", 1)):
        pose = np.array([*rng.standard_normal(2), rng.uniform(-np.pi, np.pi)])
        twist = rng.standard_normal(3)
        u = Y.gripper_velocity(twist, pose, lg, end)
        # eq. (12): the velocities of the gripper's two nodes
        nodes = asap.gripper_jacobian(Y.gripper_state(pose, lg, end)[2], lg) @ u
        assert np.allclose(nodes.reshape(2, 2)[node], twist[:2])
        # and by finite differences: move the end effector rigidly, map to the gripper state
        h = 1e-7
        moved = pose + h * twist
        diff = (Y.gripper_state(moved, lg, end) - Y.gripper_state(pose, lg, end)) / h
        assert np.allclose(diff, u, atol=1e-6)


# ------------------------------------------------------------------ malformed files


def _write(tmp_path: Path, a: np.ndarray, name: str = "state_x.npy") -> Path:
    path = tmp_path / name
    np.save(path, a)
    return path


@pytest.fixture(scope="module")
def short(raw) -> np.ndarray:
    return raw[1][:301].copy()  # row 0 and two actions


def test_a_short_good_file_reads(tmp_path, short):
    run = Y.read_states(_write(tmp_path, short))
    assert run.rows == 301 and run.actions == 2


@pytest.mark.parametrize(
    "break_it, message",
    [
        (lambda a: a[:, :116], r"117 values.*\(301, 116\)"),
        (lambda a: a[:1], r"at least two rows"),
        (
            lambda a: _set(a, 12, 40, np.nan),
            r"row 12, column 40 \(the right end effector's position \(z\)\)",
        ),
        (lambda a: _set(a, 7, 0, 0.31), r"row 7, column 0 \(the rod's length\).*differs"),
        (lambda a: _set(a, 30, 15, 0.05), r"row 30, column 15 \(feature 4's z\).*x-y plane"),
        (
            lambda a: _set(a, 9, 35, 0.3),
            r"row 9, columns 34-37 \(the left end effector's quaternion\)",
        ),
        (lambda a: _set(a, 44, 79, 0.01), r"row 44, column 79.*leaves the x-y plane"),
        (
            lambda a: _add(a, 100, slice(1, 3), 0.05),
            r"row 100, columns 1-3 \(feature 0\).*left end effector",
        ),
        (lambda a: _roll_velocities(a), r"column 75 .*linear velocity.*row t\+1"),
        (lambda a: _add(a, 200, 86, 0.02), r"row 200, column 86 .*angular velocity"),
    ],
)
def test_a_malformed_file_is_refused_with_its_row_and_column(tmp_path, short, break_it, message):
    path = _write(tmp_path, break_it(short.copy()))
    with pytest.raises(ValueError, match=message) as err:
        Y.read_states(path)
    assert str(path) in str(err.value)


def test_an_action_that_changes_inside_a_block_is_refused(short):
    # a consistent run (positions follow the velocities) whose action changes at row 100
    a = short.astype(np.float64)
    a[100:151, 75] += 0.01
    a[100:, 31] += 0.001 * np.arange(1, len(a) - 99).clip(max=51)
    a[100:, 1] = a[100:, 31]
    with pytest.raises(ValueError, match=r"action changes inside block 0 \(rows 1-150\)"):
        Y.parse_states(a, "made.npy")


def test_what_is_not_a_state_file_is_refused(tmp_path):
    path = tmp_path / "notes.npy"
    path.write_text("not an array")
    with pytest.raises(ValueError, match="not a NumPy"):
        Y.read_states(path)
    npz = tmp_path / "two.npz"
    np.savez(npz, a=np.zeros(3), b=np.zeros(3))
    with pytest.raises(ValueError, match="several arrays"):
        Y.read_states(npz)
    with pytest.raises(FileNotFoundError):
        Y.read_states(tmp_path / "absent.npy")
    with pytest.raises(FileNotFoundError):
        Y.load(1, archive=tmp_path / "absent.npz")
    with pytest.raises(ValueError, match="real numbers"):
        Y.parse_states(np.full((3, 117), "x"))


def _set(a, r, c, value):
    a[r, c] = value
    return a


def _add(a, r, c, value):
    a[r, c] += value
    return a


def _roll_velocities(a):
    a[:-1, 75:87] = a[1:, 75:87]  # velocities one row early
    return a


# ------------------------------------------------------------------ statistics


def _brute_force_block_bootstrap(values, groups, resamples, seed):
    members = [values[groups == g] for g in np.unique(groups)]
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(members), size=(resamples, len(members)))
    meds = [np.median(np.concatenate([members[i] for i in row])) for row in picks]
    return np.median(values), *np.quantile(meds, [0.025, 0.975])


def test_block_bootstrap_is_the_median_of_resampled_blocks():
    rng = np.random.default_rng(3)
    groups = np.repeat(np.arange(12), rng.integers(3, 9, size=12))  # unequal blocks
    values = rng.standard_normal(groups.size) + 0.5 * groups
    got = OP.block_bootstrap_median(values, groups, resamples=500, seed=4)
    assert np.allclose(got, _brute_force_block_bootstrap(values, groups, 500, 4))
    assert got == OP.block_bootstrap_median(values, groups, resamples=500, seed=4)


def test_block_bootstrap_resamples_blocks_not_steps():
    # every block constant: the interval is that of the block means' median, much wider than
    # a step bootstrap that treats the 40 x 150 values as independent would give
    rng = np.random.default_rng(5)
    means = rng.standard_normal(40)
    groups = np.repeat(np.arange(40), 150)
    values = means[groups]
    med, lo, hi = OP.block_bootstrap_median(values, groups, resamples=1000, seed=0)
    assert lo < med < hi
    assert hi - lo > 0.3  # ~ 2 x 1.96 x 1.25 / sqrt(40) for the median of 40 normals
    same = OP.block_bootstrap_median(np.ones(60), np.repeat(np.arange(6), 10))
    assert same == (1.0, 1.0, 1.0)
    with_nan = np.r_[values, np.nan]
    assert OP.block_bootstrap_median(with_nan, np.r_[groups, 0], resamples=1000)[0] == med
    with pytest.raises(ValueError):
        OP.block_bootstrap_median([], [])
    with pytest.raises(ValueError):
        OP.block_bootstrap_median([1.0, 2.0], [0])


def test_paired_block_test():
    groups = np.repeat(np.arange(10), 5)
    rng = np.random.default_rng(6)
    b = rng.random(50)
    a = b - 0.1  # lower in every block
    out = OP.paired_block_test(a, b, groups)
    # Wilcoxon's exact two-sided p for 10 pairs all of one sign: 2 / 2^10
    assert out["n"] == 10 and out["a_lower"] == 10
    assert out["p"] == pytest.approx(2 / 1024)
    assert out["median_difference"] == pytest.approx(-0.1)
    assert OP.paired_block_test(b, b, groups)["p"] == 1.0
    with pytest.raises(ValueError):
        OP.paired_block_test(a[:10], b, groups)


def test_block_medians():
    assert OP.block_medians([1, 2, 3, 10, 20], [1, 1, 1, 0, 0]).tolist() == [15, 2]


# ------------------------------------------------------------------ the predictions


def test_scores_by_hand():
    a = np.array([[1.0, 0.0], [0.0, 2.0], [3.0, 4.0]])
    cos, rel = OP.scores(a, a)
    assert np.allclose(cos, 1) and np.allclose(rel, 0)
    cos, rel = OP.scores(-a, a)
    assert np.allclose(cos, -1) and np.allclose(rel, 2)
    cos, rel = OP.scores(np.zeros_like(a), a)
    assert np.all(np.isnan(cos)) and np.allclose(rel, 1)
    cos, rel = OP.scores([[0.0, 1.0]], [[1.0, 0.0]])
    assert cos[0] == pytest.approx(0) and rel[0] == pytest.approx(np.sqrt(2))
    with pytest.raises(ValueError, match="without motion"):
        OP.scores([[1.0, 0.0]], [[0.0, 0.0]])


def test_relative_energy_error_by_hand():
    a = np.array([[1.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]])
    p = np.array([[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    assert np.allclose(OP.relative_energy_error(p, a), [0.0, 1.0])


def test_full_shape_puts_features_on_nodes_and_divides_the_chords():
    f = np.c_[np.arange(10.0), np.zeros(10)] ** [1, 1]
    f[:, 1] = np.arange(10.0) ** 2
    q = OP.full_shape(f, 28)
    assert q.shape == (28, 2) and np.allclose(q[::3], f)
    assert np.allclose(q[1], f[0] + (f[1] - f[0]) / 3)
    with pytest.raises(ValueError):
        OP.full_shape(f, 27)


def test_fold_of_takes_contiguous_blocks():
    blocks = np.repeat(np.arange(40), 3)
    assert np.array_equal(OP.fold_of(blocks, 5), blocks // 8)
    with pytest.raises(ValueError):
        OP.fold_of(blocks, 1)


@pytest.fixture(scope="module")
def steps3(run3) -> OP.Steps:
    return OP.steps(run3)


def test_steps_are_the_data_in_the_books_frames(run3, steps3):
    st = steps3
    assert len(st) == 5999
    assert np.allclose(st.motion[10].reshape(8, 2), run3.features[11, 1:9] - run3.features[10, 1:9])
    # eq. (12) moves node 0 with the left end effector and node n-1 with the right one
    assert np.allclose(st.node_motion[:, 0:2], st.twists[:, 0, :2] * 0.1)
    assert np.allclose(st.node_motion[:, 6:8], st.twists[:, 1, :2] * 0.1)
    # and node 0 steps where the left end effector goes
    assert np.abs(st.node_motion[:, 0:2] - np.diff(run3.poses[:, 0, :2], axis=0)).max() < 1e-5
    assert st.first.sum() == 39 and np.all(st.blocks[st.first] == np.arange(1, 40))
    assert 0 < st.deformation.min() and st.deformation.max() < 1.01


def test_fit_constant_recovers_a_constant_jacobian(steps3):
    rng = np.random.default_rng(7)
    J = rng.standard_normal((16, 8))
    fake = OP.Steps(**{**steps3.__dict__, "motion": steps3.node_motion @ J.T})
    assert np.allclose(OP.fit_constant(fake), J, atol=1e-8)
    assert np.allclose(OP.cross_validated_constant(fake), fake.motion, atol=1e-10)


def test_the_frames_against_the_data(steps3):
    # the offline ASAP Jacobian predicts the data's motion; with the turns' sign flipped, worse
    rest, rig, sv = OP.model_rod(steps3)
    rows = np.arange(0, len(steps3), 7)
    src = asap.OfflineASAP(rest, rig, sv)
    rel = np.median(OP.scores(OP.predict(src, steps3, rows=rows), steps3.motion[rows])[1])
    flip = steps3.velocities * [1, 1, -1, 1, 1, -1]
    flipped = OP.Steps(**{**steps3.__dict__, "velocities": flip})
    rel_flip = np.median(OP.scores(OP.predict(src, flipped, rows=rows), steps3.motion[rows])[1])
    assert rel < 0.6 < rel_flip


def test_followed_arap_starts_as_arap_at_rest_and_never_reads_the_shape(steps3):
    rest, rig, sv = OP.model_rod(steps3)
    model = OP.FollowedARAP(rest, rig, sv)
    g = steps3.grippers[0]
    J_rest = asap.RestARAP(rest, rig, sv).jacobian(None, g)
    assert np.allclose(model.jacobian(None, g), J_rest, atol=1e-9)
    g = steps3.grippers[400]
    model.observe(None, g)
    J = model.jacobian(None, g)
    other = OP.FollowedARAP(rest, rig, sv)
    other.observe(np.full((28, 2), 7.0), g)  # any shape: not read
    assert np.allclose(other.jacobian(None, g), J)
    # the model's gripped nodes are where the grippers put them
    held = np.vstack([asap.gripped_nodes_from_pose(g[h], steps3.grip_length) for h in (0, 1)])
    assert np.allclose(model.shape[[0, 1, 26, 27]], held)
    with pytest.raises(ValueError, match="gripper_state"):
        model.observe(None, g[:1])


def test_the_baselines(steps3):
    last = OP.last_motion(steps3)
    assert np.all(last[0] == 0) and np.array_equal(last[5], steps3.motion[4])
    ends = OP.ends_mean(steps3)
    mean = 0.05 * (steps3.twists[:, 0, :2] + steps3.twists[:, 1, :2])
    assert np.allclose(ends.reshape(-1, 8, 2), mean[:, None, :])


def test_arap_diagnostics_of_rest_and_of_a_compressed_rod():
    rest = asap.straight_rod(10, 1.0)
    rig = asap.Rig.pose_ends(10)
    bent = asap.arc_rod(10, 1.0, 1.0)
    squeezed = rest * [0.9, 1.0]  # every triad at scale 0.9
    scale, indefinite = OP.arap_diagnostics(np.stack([rest, bent, squeezed]), rest, rig)
    assert np.allclose(scale[[0, 2]], [1.0, 0.9]) and scale[1] == pytest.approx(1.0, abs=5e-3)
    # the straight rest is a minimum; squeezed straight, it is a saddle (it would buckle)
    assert indefinite.tolist() == [False, False, True]


# ------------------------------------------------------------------ the chapter's computations


@pytest.fixture(scope="module")
def small(raw) -> dict[int, OP.Evaluation]:
    # the first 6 actions of two rods: every method on 900 steps each
    return {k: OP.evaluate(Y.parse_states(raw[k][:901], f"state_{k}")) for k in (2, 4)}


def test_evaluate_predicts_every_step_by_every_method(small):
    for ev in small.values():
        assert set(ev.predictions) == set(OP.METHODS)
        assert all(p.shape == (900, 16) and np.all(np.isfinite(p)) for p in ev.predictions.values())
        assert ev.followed_shapes.shape == (900, OP.NODES, 2)
        assert len(ev.dr_k) == OP.FOLDS and set(ev.dr_k) <= set(OP.K_GRID)
        # least squares in-sample: no larger a mean squared relative error than any constant
        # J_sg of the same form, the offline one and the cross-validated fits among them
        msr = {m: np.mean(ev.scores(m)[1] ** 2) for m in ("ls-in", "ls-cv", "asap")}
        assert msr["ls-in"] <= msr["asap"] and msr["ls-in"] <= msr["ls-cv"]
    with pytest.raises(ValueError, match="unknown method"):
        small[2].scores("oracle")


def test_the_followed_model_is_driven_by_the_grippers_only(small, raw):
    st = small[2].steps
    rest, rig, sv = OP.model_rod(st)
    pred, shapes, _ = OP.follow(OP.FollowedARAP(rest, rig, sv), st)
    assert np.allclose(pred, small[2].predictions["followed-arap"])
    assert np.allclose(shapes, small[2].followed_shapes)
    # with the measured features scrambled, the same predictions: it never reads them
    scrambled = OP.Steps(**{**st.__dict__, "features": st.features[::-1].copy()})
    again, _, _ = OP.follow(OP.FollowedARAP(rest, rig, sv), scrambled)
    assert np.array_equal(again, pred)
    # its first shape is the rest shape, laid where the run starts
    assert np.allclose(shapes[0], rest, atol=1e-9)
    assert np.allclose(rest[0], st.poses[0, 0, :2]) and np.allclose(rest[-1], st.poses[0, 1, :2])


def test_model_rod_and_predict(steps3):
    rest, rig, sv = OP.model_rod(steps3)
    assert rest.shape == (28, 2) and sv == [3, 6, 9, 12, 15, 18, 21, 24]
    assert rig.grippers == ((0, 1), (26, 27))
    assert np.hypot(*(rest[-1] - rest[0])) == pytest.approx(0.5)
    src = asap.OfflineASAP(rest, rig, sv)
    rows = np.array([3, 50, 700])
    got = OP.predict(src, steps3, rows=rows)
    for k, t in enumerate(rows):
        J = src.jacobian(None, steps3.grippers[t])
        assert np.allclose(got[k], J @ steps3.velocities[t] * 0.1)
    with pytest.raises(ValueError, match="multiple of 9"):
        OP.model_rod(steps3, 30)


def test_dr_cross_validated_with_one_decay_is_that_decay(steps3):
    rest, rig, sv = OP.model_rod(steps3)
    rows = np.zeros(len(steps3), dtype=bool)
    rows[:750] = True  # five actions
    short = OP.Steps(
        **{k: v[rows] if isinstance(v, np.ndarray) else v for k, v in steps3.__dict__.items()}
    )
    pred, chosen = OP.dr_cross_validated(short, grid=(2.0,))
    assert chosen == [2.0] * OP.FOLDS
    plain = OP.predict(asap.DiminishingRigidity(rest, rig, sv, k=2.0 / short.length), short)
    assert np.allclose(pred, plain)
    with pytest.raises(ValueError):
        OP.dr_cross_validated(short, every=0)


def test_pooling_and_summaries(small):
    cos, rel, groups = OP.pooled(small, "asap")
    assert cos.shape == rel.shape == groups.shape == (1800,)
    assert np.array_equal(
        np.unique(groups), [200 + b for b in range(6)] + [400 + b for b in range(6)]
    )
    s = OP.summarise(small, ("asap", "last"))
    assert set(s) == {(m, k) for m in ("asap", "last") for k in (2, 4, "all")}
    med, lo, hi = s["asap", "all"]["rel"]
    assert med == pytest.approx(np.median(rel)) and lo <= med <= hi
    assert s["asap", 2]["worse"] == pytest.approx(np.mean(small[2].scores("asap")[1] > 1))
    with pytest.raises(ValueError, match="unknown method"):
        OP.pooled(small, "nothing")


def test_since_change_by_deformation_and_along_rod(small):
    _, rel, _ = OP.pooled(small, "asap")
    into = np.r_[np.arange(900) % 150, np.arange(900) % 150]
    curve = OP.since_change(small, "asap")
    assert curve.shape == (150,) and curve[0] == pytest.approx(np.median(rel[into == 0]))
    bins = OP.by_deformation(small, "asap", (0.0, 0.5, 1.02))
    d = np.r_[small[2].steps.deformation, small[4].steps.deformation]
    assert [b[3] for b in bins] == [int(np.sum(d < 0.5)), int(np.sum(d >= 0.5))]
    assert bins[0][0] == pytest.approx(np.median(rel[d < 0.5]))
    with pytest.raises(ValueError, match="increasing"):
        OP.by_deformation(small, "asap", (0.5, 0.2))
    along = OP.along_rod(small, "asap")
    p = small[2].predictions["asap"].reshape(-1, 8, 2)
    a = small[2].steps.motion.reshape(-1, 8, 2)
    p4 = small[4].predictions["asap"].reshape(-1, 8, 2)
    a4 = small[4].steps.motion.reshape(-1, 8, 2)
    e0 = np.r_[np.linalg.norm(p - a, axis=2)[:, 0] / np.linalg.norm(a, axis=2)[:, 0],
               np.linalg.norm(p4 - a4, axis=2)[:, 0] / np.linalg.norm(a4, axis=2)[:, 0]]  # fmt: skip
    assert len(along) == 8 and along[0][0] == pytest.approx(np.median(e0))


def test_shape_diagnostics(small):
    d = OP.shape_diagnostics(small[2], every=50)
    assert d["measured_scale"] < 0.97 < d["followed_scale"] <= 1.01
    assert d["measured_indefinite"] > 0.5 and d["followed_indefinite"] < 0.5
    assert 0 < d["tracking"] < 0.1


def test_frame_checks_prefer_the_derived_frames(raw):
    c = OP.frame_checks(Y.parse_states(raw[5][:901], "state_5"), every=3)
    assert c["turn"] < 2e-3 and c["chord"] > 0.6
    assert c["derived"] < c["unscaled"] and c["derived"] < c["flipped"]


def test_tracking_gap(small):
    ev = small[4]
    gap = OP.tracking_gap(ev)
    model = ev.followed_shapes[:, 3:25:3]  # nodes 3, 6, ..., 24: the interior features
    by_hand = np.linalg.norm(model - ev.steps.features[:, 1:9], axis=2).mean(axis=1) / 0.6
    assert np.allclose(gap, by_hand, rtol=1e-6)
    assert gap[0] < 0.01  # both start straight at rest (the features within a few mm)


def test_carried_moves_each_feature_with_the_nearer_end(steps3):
    pred = OP.carried(steps3).reshape(-1, 8, 2)
    t = 1234
    for i in range(8):
        h = 0 if i < 4 else 1
        v, w = steps3.twists[t, h, :2], steps3.twists[t, h, 2]
        r = steps3.features[t, i + 1] - steps3.poses[t, h, :2]
        by_hand = (v + w * np.array([-r[1], r[0]])) * 0.1  # omega x r in the plane
        assert np.allclose(pred[t, i], by_hand)
