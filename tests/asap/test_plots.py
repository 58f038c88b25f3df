"""The shared figure functions (asap.plots) and concat_records, on small runs with the Agg backend."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.animation import FuncAnimation
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

import asap
from asap import plots

N = 12
GRIPPED = [0, N - 1]


def by_gid(ax, gid):
    return [a for a in ax.get_children() if a.get_gid() == gid]


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def run(servoed, target, steps=40, dt=0.1, start=None):
    """A law (11) run on the linear ASAP plant (fast and exactly convergent)."""
    rest = asap.straight_rod(N, 1.0)
    plant = asap.ASAPRod(rest, GRIPPED)
    if start is not None:
        plant.shape = np.array(start, dtype=float)
    ctrl = asap.ShapeController(rest, servoed, asap.Rig(gripped=GRIPPED), gain=1.0)
    return asap.simulate(ctrl, plant, target, dt=dt, steps=steps, tol=1e-6)


@pytest.fixture(scope="module")
def two_stages():
    r1 = run([3, 8], [[0.3, 0.1], [0.75, 0.1]], steps=30)
    r2 = run([2, 6, 9], [[0.2, 0.15], [0.5, 0.2], [0.7, 0.15]], steps=20, start=r1.shapes[-1])
    return r1, r2


@pytest.fixture(scope="module")
def pose_record():
    """Law (13) with a pose feature: one gripper holding nodes (N-2, N-1), nodes 0, 1 anchored."""
    rest = asap.straight_rod(N, 1.0)
    pair, anchored, servoed = (N - 2, N - 1), [0, 1], [5, 6]
    plant = asap.ASAPRod(rest, [N - 2, N - 1] + anchored)
    ctrl = asap.ShapeController(
        rest, servoed, asap.Rig(grippers=[pair], anchored=anchored), feature="pose", gain=1.0
    )
    return asap.simulate(ctrl, plant, [0.5, 0.05, 0.2], dt=0.1, steps=15, tol=1e-9)


# --------------------------------------------------------------------------
# concat_records
# --------------------------------------------------------------------------


def test_concat_records_times_continuous_and_arrays_joined(two_stages):
    r1, r2 = two_stages
    # the second stage has more error components: concat needs equal sizes
    with pytest.raises(ValueError, match="same number of features"):
        plots.concat_records([r1, r2])
    r2b = run([2, 9], [[0.2, 0.15], [0.7, 0.15]], steps=20, start=r1.shapes[-1])
    rec = plots.concat_records([r1, r2b])
    K1, K2 = len(r1.t), len(r2b.t)
    assert len(rec.t) == K1 + K2
    # stage 2 starts at the time stage 1 ended, then advances by dt
    assert rec.t[K1] == pytest.approx(r1.t[-1])
    np.testing.assert_allclose(rec.t[K1:], r1.t[-1] + r2b.t, atol=1e-12)
    np.testing.assert_allclose(rec.t[:K1], r1.t)
    assert np.all(np.diff(rec.t) >= 0)
    np.testing.assert_array_equal(rec.shapes[:K1], r1.shapes)
    np.testing.assert_array_equal(rec.shapes[K1:], r2b.shapes)
    np.testing.assert_array_equal(rec.errors[K1:], r2b.errors)
    np.testing.assert_array_equal(rec.velocities, np.concatenate([r1.velocities, r2b.velocities]))
    assert rec.steps == r1.steps + r2b.steps
    np.testing.assert_array_equal(rec.stage, [0] * K1 + [1] * K2)
    assert rec.n_stages == 2
    assert rec.stage_slices() == [slice(0, K1), slice(K1, K1 + K2)]
    np.testing.assert_allclose(rec.stage_residuals, [r1.residual, r2b.residual])
    np.testing.assert_array_equal(rec.targets, r2b.targets)
    assert rec.converged == (r1.converged and r2b.converged)
    # one velocity per control step, timed at the step's start
    vt = plots._velocity_times(rec)
    assert len(vt) == len(rec.velocities)
    np.testing.assert_allclose(vt, np.concatenate([r1.t[:-1], r1.t[-1] + r2b.t[:-1]]))
    # the record methods work on the joined record
    assert rec.point_errors().shape == (K1 + K2, 2)


def test_concat_records_rejects_bad_input(two_stages, pose_record):
    with pytest.raises(ValueError, match="at least one"):
        plots.concat_records([])
    with pytest.raises(ValueError, match="not an asap.Record"):
        plots.concat_records([two_stages[0], "x"])
    with pytest.raises(ValueError):
        plots.concat_records([two_stages[0], pose_record])


# --------------------------------------------------------------------------
# plot_shape
# --------------------------------------------------------------------------


def test_plot_shape_markers_and_target_angles():
    q = asap.straight_rod(N, 1.0)
    targets = np.array([[0.2, 0.1], [0.5, 0.2], [0.8, -0.1]])
    angles = np.array([0.0, np.pi / 2, -0.4])
    fig, ax = plt.subplots()
    out = plots.plot_shape(
        ax,
        q,
        servoed=[2, 5, 8],
        targets=targets,
        target_angles=angles,
        gripped=[N - 1],
        anchored=[0, 1],
        show_nodes=True,
    )
    assert out is ax
    assert ax.get_aspect() == 1.0
    (rod,) = by_gid(ax, "rod")
    np.testing.assert_array_equal(rod.get_xydata(), q)
    (sv,) = by_gid(ax, "servoed")
    np.testing.assert_array_equal(sv.get_xydata(), q[[2, 5, 8]])
    assert sv.get_markerfacecolor() != "none"
    (tg,) = by_gid(ax, "targets")
    np.testing.assert_array_equal(tg.get_xydata(), targets)  # three target circles
    assert tg.get_markerfacecolor() == "none"
    (gr,) = by_gid(ax, "gripped")
    assert len(gr.get_xdata()) == 1 and gr.get_markersize() > sv.get_markersize()
    (an,) = by_gid(ax, "anchored")
    assert an.get_marker() == "s" and len(an.get_xdata()) == 2
    assert len(by_gid(ax, "nodes")) == 1
    (lc,) = by_gid(ax, "target_angles")
    assert isinstance(lc, LineCollection)
    segs = lc.get_segments()
    assert len(segs) == 3
    for seg, p, a in zip(segs, targets, angles):
        np.testing.assert_allclose(seg.mean(axis=0), p, atol=1e-12)  # centred on its target
        d = seg[1] - seg[0]
        assert abs(np.cos(a) * d[1] - np.sin(a) * d[0]) < 1e-12 * np.linalg.norm(
            d
        )  # along the angle


def test_plot_shape_pose_target_and_minimal_call():
    q = asap.straight_rod(N, 1.0)
    fig, ax = plt.subplots()
    plots.plot_shape(ax, q, targets=[0.4, 0.1, 0.3])  # a pose target [x, y, beta]
    (tg,) = by_gid(ax, "targets")
    np.testing.assert_array_equal(tg.get_xydata(), [[0.4, 0.1]])
    (lc,) = by_gid(ax, "target_angles")
    d = np.diff(lc.get_segments()[0], axis=0)[0]
    assert np.arctan2(d[1], d[0]) == pytest.approx(0.3)
    fig, ax = plt.subplots()
    plots.plot_shape(ax, q.ravel())  # flat stacking accepted, nothing but the rod drawn
    assert len(ax.lines) == 1 and not ax.collections
    with pytest.raises(ValueError, match="one angle per target"):
        plots.plot_shape(ax, q, targets=[[0, 0], [1, 1]], target_angles=[0.1])


# --------------------------------------------------------------------------
# plot_snapshots
# --------------------------------------------------------------------------


def test_plot_snapshots_one_stage(two_stages):
    r1, _ = two_stages
    fig = plots.plot_snapshots(r1)
    assert isinstance(fig, Figure)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == 6
    for ax in panels:
        assert len(by_gid(ax, "targets")[0].get_xdata()) == 2
        assert len(by_gid(ax, "servoed")[0].get_xdata()) == 2
        assert len(by_gid(ax, "gripped")[0].get_xdata()) == 2
        assert ax.get_xlim() == panels[0].get_xlim() and ax.get_ylim() == panels[0].get_ylim()
        assert ax.get_title().startswith("t = ")
    # the first and last panels are the first and last samples
    np.testing.assert_array_equal(by_gid(panels[0], "rod")[0].get_xydata(), r1.shapes[0])
    np.testing.assert_array_equal(by_gid(panels[-1], "rod")[0].get_xydata(), r1.shapes[-1])
    assert panels[-1].get_title() == f"t = {r1.t[-1]:.1f} s"
    # every shape and target lies inside the shared limits
    x0, x1 = panels[0].get_xlim()
    y0, y1 = panels[0].get_ylim()
    pts = np.concatenate([r1.shapes.reshape(-1, 2), r1.targets])
    assert (
        pts[:, 0].min() > x0
        and pts[:, 0].max() < x1
        and pts[:, 1].min() > y0
        and pts[:, 1].max() < y1
    )


def test_plot_snapshots_two_stages_per_stage_targets(two_stages):
    r1, _ = two_stages
    r2 = run([2, 9], [[0.2, 0.15], [0.7, 0.15]], steps=20, start=r1.shapes[-1])
    rec = plots.concat_records([r1, r2])
    fig = plots.plot_snapshots(rec, stage_labels=["stage 1", "stage 2"])
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == 6
    for k, ax in enumerate(panels):
        stage = k // 3  # three panels per stage, a row each
        np.testing.assert_array_equal(
            by_gid(ax, "targets")[0].get_xydata(), [r1.targets, r2.targets][stage]
        )
        assert ax.get_title().startswith(f"stage {stage + 1}, t = ")
    # explicit indices into existing axes
    fig2, axs = plt.subplots(1, 2)
    out = plots.plot_snapshots(rec, indices=[0, -1], axes=axs)
    assert out is fig2
    np.testing.assert_array_equal(by_gid(axs[1], "servoed")[0].get_xydata(), r2.shapes[-1][[2, 9]])
    with pytest.raises(ValueError, match="outside"):
        plots.plot_snapshots(rec, indices=[10_000])
    with pytest.raises(ValueError, match="need 3 axes"):
        plots.plot_snapshots(rec, indices=[0, 1, 2], axes=axs)


# --------------------------------------------------------------------------
# plot_error, plot_velocities
# --------------------------------------------------------------------------


def test_plot_error_norm_and_per_point(two_stages):
    r1, _ = two_stages
    fig, ax = plt.subplots()
    assert plots.plot_error(ax, r1, log=True) is ax
    (line,) = [ln for ln in ax.lines if ln.get_gid() is None]
    expected = np.linalg.norm(
        r1.shapes[:, [3, 8]].reshape(len(r1.t), -1) - r1.targets.ravel(), axis=1
    )
    np.testing.assert_allclose(line.get_ydata(), expected, rtol=1e-12)
    np.testing.assert_array_equal(line.get_xdata(), r1.t)
    (tol,) = by_gid(ax, "tol")
    assert tol.get_ydata()[0] == r1.tol and tol.get_linestyle() == "--"
    assert ax.get_yscale() == "log"
    fig, ax = plt.subplots()
    plots.plot_error(ax, r1, per_point=True, labels=["a", "b"])
    lines = [ln for ln in ax.lines if ln.get_gid() is None]
    assert [ln.get_label() for ln in lines] == ["a", "b"]
    for j, ln in enumerate(lines):  # eq. (17), by hand
        expected = np.linalg.norm(r1.shapes[:, [3, 8][j]] - r1.targets[j], axis=1)
        np.testing.assert_allclose(ln.get_ydata(), expected, rtol=1e-12)
    with pytest.raises(ValueError, match="name 2"):
        plots.plot_error(ax, r1, per_point=True, labels=["a"])


def test_plot_error_pose_feature_twin_axis(pose_record):
    fig, ax = plt.subplots()
    plots.plot_error(ax, pose_record, per_point=True)
    assert len(fig.axes) == 2  # |error_beta| on a twin axis
    twin = fig.axes[1]
    np.testing.assert_allclose(twin.lines[0].get_ydata(), np.abs(pose_record.errors[:, 2]))
    pos = [ln for ln in ax.lines if ln.get_gid() is None]
    assert len(pos) == 1
    np.testing.assert_allclose(
        pos[0].get_ydata(), np.hypot(pose_record.errors[:, 0], pose_record.errors[:, 1])
    )
    assert "beta" in twin.get_ylabel()


def test_plot_error_marks_stage_switch(two_stages):
    r1, _ = two_stages
    r2 = run([2, 9], [[0.2, 0.15], [0.7, 0.15]], steps=20, start=r1.shapes[-1])
    rec = plots.concat_records([r1, r2])
    fig, ax = plt.subplots()
    plots.plot_error(ax, rec)
    (sw,) = by_gid(ax, "stage_switch")
    assert sw.get_xdata()[0] == pytest.approx(r1.t[-1])


def test_plot_velocities_law11_and_law13(two_stages, pose_record):
    r1, _ = two_stages
    fig, axs = plt.subplots(1, 2)
    plots.plot_velocities(axs, r1)
    for c, ax in enumerate(axs):
        lines = ax.lines
        assert len(lines) == 2  # left and right gripper
        assert [ln.get_label() for ln in lines] == [f"$v_{{{'xy'[c]},l}}$", f"$v_{{{'xy'[c]},r}}$"]
        for g, ln in enumerate(lines):
            # a step line: the command v_k holds from t_k to t_{k+1}
            x, y = ln.get_xdata(), ln.get_ydata()
            np.testing.assert_allclose(np.asarray(x)[: r1.steps], r1.t[:-1])
            np.testing.assert_allclose(np.asarray(y)[: r1.steps], r1.velocities[:, g, c])
    fig, axs = plt.subplots(1, 3)
    plots.plot_velocities(axs, pose_record, labels=["g"])
    assert [len(ax.lines) for ax in axs] == [1, 1, 1]
    omega = np.asarray(axs[2].lines[0].get_ydata())[: pose_record.steps]
    np.testing.assert_allclose(omega, pose_record.velocities[:, 0, 2])
    assert "omega" in axs[2].lines[0].get_label()
    fig, ax = plt.subplots()
    plots.plot_velocities(ax, r1)  # one axes for all four curves
    assert len(ax.lines) == 4
    with pytest.raises(ValueError, match="give 3 axes"):
        plots.plot_velocities(axs[:2], pose_record)
    with pytest.raises(ValueError, match="name the 2 grippers"):
        plots.plot_velocities(ax, r1, labels=["only"])


# --------------------------------------------------------------------------
# animate
# --------------------------------------------------------------------------


def test_animate_frames_and_html(two_stages, pose_record):
    r1, _ = two_stages
    anim = plots.animate(r1, frames=5, interval=50)
    assert isinstance(anim, FuncAnimation)
    html = anim.to_jshtml()
    assert html.count("frames[") >= 5  # five embedded frames
    ax = anim._fig.axes[0]
    # after the run the axes shows the last frame: the final shape and its targets
    np.testing.assert_array_equal(by_gid(ax, "rod")[0].get_xydata(), r1.shapes[-1])
    assert len(by_gid(ax, "targets")[0].get_xdata()) == 2
    # a pose target brings its angle segment
    anim = plots.animate(pose_record, frames=2)
    anim.to_jshtml()
    ax = anim._fig.axes[0]
    assert len(by_gid(ax, "target_angles")[0].get_segments()) == 1
    assert len(by_gid(ax, "anchored")[0].get_xdata()) == 2
    with pytest.raises(ValueError, match="frames"):
        plots.animate(r1, frames=0)
