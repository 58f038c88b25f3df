"""asapbook.explore: the runs, the figure and the controls that chapter 8 and the app share."""

from __future__ import annotations

import struct

import numpy as np
import pytest

import asap
from asapbook import explore


@pytest.fixture(scope="module")
def default_run():
    return explore.run(60, 1.0, "ends", explore.NODES, explore.TARGETS)


# ------------------------------------------------------------------ run, outcome


def test_the_limits_are_the_ones_chapter_8_states():
    loop = explore.LOOP
    assert (loop.dt, loop.steps, loop.tol) == (0.2, 100, 1e-3)
    assert (loop.max_speed, loop.max_rate, loop.max_strain) == (0.5, 1.0, 0.02)
    assert explore.LENGTH == 1.0


def test_run_with_two_end_grippers_is_law_11_on_an_arap_rod(default_run):
    rec, ctrl = default_run
    assert isinstance(ctrl, asap.ShapeController) and ctrl.law == 11
    assert rec.rig == asap.Rig.both_ends(60) and list(rec.servoed) == list(explore.NODES)
    assert rec.settings == explore.LOOP
    # the run starts from the straight rod of 1 m along x ...
    np.testing.assert_allclose(rec.shapes[0], asap.straight_rod(60, 1.0), atol=1e-12)
    # ... and ends with both servoed nodes on their targets, within the tolerance
    assert rec.converged
    reached = rec.shapes[-1][list(explore.NODES)]
    assert np.linalg.norm(reached - np.asarray(explore.TARGETS)) <= explore.LOOP.tol
    assert rec.velocities.shape[1:] == (2, 2)  # two grippers, (vx, vy) each


def test_run_with_the_pose_gripper_is_law_13_with_an_anchored_end():
    rec, ctrl = explore.run(60, 1.0, "pose", [40], [[0.542, 0.287]])
    assert ctrl.law == 13
    assert rec.rig == asap.Rig.clamped(60)
    assert rec.velocities.shape[1:] == (1, 3)  # one gripper: [vx, vy, omega]
    # the anchored nodes never move
    np.testing.assert_allclose(rec.shapes[:, :2], rec.shapes[:1, :2].repeat(len(rec.t), 0))
    assert rec.converged


def test_the_gain_is_the_controllers():
    _, ctrl = explore.run(20, 2.5, "ends", [6, 13], [[0.3, 0.1], [0.6, 0.1]])
    np.testing.assert_allclose(np.diag(ctrl.gain), 2.5)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(grippers="both"), "grippers"),
        (dict(grippers=None), "grippers"),
        (dict(n=5), "n must"),
        (dict(n=60.0), "n must"),
        (dict(n=True), "n must"),
        (dict(servoed=[19, 19]), "twice"),
        (dict(servoed=[0, 40]), "one role"),  # a gripped node cannot be servoed
        (dict(targets=[[0.2, 0.2]]), "targets"),
    ],
)
def test_run_rejects_a_bad_set_up(kwargs, word):
    args = dict(n=60, gain=1.0, grippers="ends", servoed=[19, 40], targets=explore.TARGETS)
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        explore.run(**args)


def test_outcome_says_how_each_kind_of_run_ended(default_run):
    rec, _ = default_run
    assert explore.outcome(rec) == f"converged after {rec.t[-1]:.1f} s"
    # too far apart: the strain limit stops the robot before the step budget
    far, _ = explore.run(60, 1.0, "ends", explore.NODES, [[0.1, 0.3], [0.9, 0.3]])
    assert far.steps < explore.LOOP.steps and not far.converged
    assert explore.outcome(far) == f"stopped after {far.t[-1]:.1f} s at the stretch limit"
    # a small gain uses the whole budget of 100 steps of 0.2 s
    slow, _ = explore.run(60, 0.2, "ends", explore.NODES, explore.TARGETS)
    assert slow.steps == 100 and not slow.converged
    assert explore.outcome(slow) == "not converged in 20 s"


def test_outcome_rejects_what_is_not_a_record():
    with pytest.raises(ValueError, match="record"):
        explore.outcome({"converged": True})


# ------------------------------------------------------------------ the figure


def test_draw_shows_the_run_with_labelled_axes(default_run):
    rec, ctrl = default_run
    fig = explore.draw(rec, ctrl)
    assert tuple(fig.get_size_inches()) == explore.FIGSIZE == (6.8, 3.0)
    ax, ax_e = fig.axes
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x [m]", "y [m]")
    assert ax_e.get_xlabel() == "t [s]" and ax_e.get_ylabel() == "position error [m]"
    assert explore.outcome(rec) in ax.get_title()
    assert f"{1e3 * rec.residual:.1f} mm" in ax.get_title()
    assert ax_e.get_title() == "law (11), n = 60, k = 1"
    assert ax_e.get_yscale() == "log"
    # one dotted red line per servoed node, from where it is to its target
    dotted = [line for line in ax.get_lines() if line.get_linestyle() == ":"]
    assert len(dotted) == 2
    for line, node, target in zip(dotted, explore.NODES, explore.TARGETS):
        xy = np.column_stack(line.get_data())
        np.testing.assert_allclose(xy, [rec.shapes[-1][node], target])
    # the final shape is drawn: some line of the left axes is the last shape
    assert any(
        np.allclose(np.column_stack(line.get_data()), rec.shapes[-1])
        for line in ax.get_lines()
        if len(line.get_xdata()) == 60
    )


@pytest.mark.parametrize(
    "args",
    [
        (60, 1.0, "ends", explore.NODES, explore.TARGETS),
        (60, 1.0, "ends", explore.NODES, [[0.1, 0.3], [0.9, 0.3]]),  # the stretch limit
        (60, 1.0, "pose", [40], [[1.1, 0.4]]),
        (12, 4.0, "pose", [8], [[0.5, -0.5]]),
    ],
)
def test_the_figure_reads_well_in_the_column_as_saved(args):
    # png() saves the whole figure (no tight crop), and the sliders show it at its size in
    # pixels, scaled down to the column when wider. figure_problems models a figure shown at
    # its tight bounding box (plus the margins), so the column is given to it scaled by the
    # ratio of that box to the whole figure: then its scale is the one of the saved figure.
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from asapbook import figures

    fig = explore.draw(*explore.run(*args))
    renderer = FigureCanvasAgg(fig).get_renderer()
    box = fig.get_tightbbox(renderer)
    width, height = fig.get_size_inches()
    # nothing is drawn outside the figure, so the saved PNG shows all of it
    assert box.x0 >= 0 and box.y0 >= 0 and box.x1 <= width and box.y1 <= height
    shown = box.width + 2 * float(figures.mpl.rcParams["savefig.pad_inches"])
    assert figures.figure_problems(fig, width_in=figures.BOOK_WIDTH_IN * shown / width) == []


def test_draw_into_a_given_figure(default_run):
    from matplotlib.figure import Figure

    given = Figure(figsize=(5.0, 2.5))
    assert explore.draw(*default_run, fig=given) is given and len(given.axes) == 2
    with pytest.raises(ValueError, match="empty"):
        explore.draw(*default_run, fig=given)  # it has axes now
    with pytest.raises(ValueError, match="empty"):
        explore.draw(*default_run, fig="figure")


def test_draw_rejects_what_is_not_a_controller(default_run):
    rec, _ = default_run
    with pytest.raises(ValueError, match="controller"):
        explore.draw(rec, "law 11")


def test_png_is_a_png_of_the_figures_size(default_run):
    data = explore.png(explore.draw(*default_run))
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    assert (width, height) == (680, 300)
    w2, h2 = struct.unpack(">II", explore.png(explore.draw(*default_run), dpi=50)[16:24])
    assert (w2, h2) == (340, 150)


@pytest.mark.parametrize("bad", [dict(fig="figure"), dict(dpi=0.0), dict(dpi=float("nan"))])
def test_png_rejects_bad_input(default_run, bad):
    args = dict(fig=explore.draw(*default_run), dpi=100.0)
    args.update(bad)
    with pytest.raises(ValueError, match="fig|dpi"):
        explore.png(**args)


# ------------------------------------------------------------------ n changes


@pytest.mark.parametrize(
    "node, n_old, n_new, expected",
    [
        (19, 60, 80, 25),  # 19/59 of the rod: 25.44 -> 25
        (40, 60, 80, 54),  # 40/59 * 79 = 53.56 -> 54
        (19, 60, 20, 6),  # 19/59 * 19 = 6.12 -> 6
        (19, 60, 60, 19),  # the same rod: the same node
        (0, 60, 80, 2),  # kept off the two first nodes ...
        (59, 60, 80, 77),  # ... and the two last ones
        (30, 80, 12, 4),  # 30/79 * 11 = 4.18 -> 4
    ],
)
def test_node_at_same_place(node, n_old, n_new, expected):
    assert explore.node_at_same_place(node, n_old, n_new) == expected


@pytest.mark.parametrize(
    "args", [(19, 5, 60), (19, 60, 5), (60, 60, 80), (-1, 60, 80), (1.5, 60, 80)]
)
def test_node_at_same_place_rejects_bad_input(args):
    with pytest.raises(ValueError, match="n_old|n_new|node"):
        explore.node_at_same_place(*args)


# ------------------------------------------------------------------ the controls


@pytest.fixture
def sliders(capsys):
    # without a front-end the plot goes nowhere; capsys keeps the output quiet
    return explore.Sliders()


def test_the_controls_start_on_the_default_run(sliders, default_run):
    rec, _ = default_run
    assert sliders.updates == 1 and sliders.message == ""
    assert np.array_equal(sliders.record.shapes, rec.shapes)
    assert [w.value for w in sliders.nodes] == list(explore.NODES)
    assert [[sliders.x[j].value, sliders.y[j].value] for j in (0, 1)] == [
        list(t) for t in explore.TARGETS
    ]
    assert (sliders.n.value, sliders.gain.value, sliders.grippers.value) == (60, 1.0, "ends")
    assert all(not w.continuous_update for w in (sliders.n, sliders.gain, *sliders.nodes))
    assert type(sliders.widget).__name__ == "VBox" and sliders.output in sliders.widget.children


def test_each_change_reruns_the_loop_once(sliders):
    sliders.gain.value = 1.5
    assert sliders.updates == 2
    np.testing.assert_allclose(np.diag(sliders.controller.gain), 1.5)
    sliders.x[1].value = 0.6
    assert sliders.updates == 3
    np.testing.assert_allclose(sliders.record.targets[1], [0.6, explore.TARGETS[1][1]])
    expected, _ = explore.run(60, 1.5, "ends", [19, 40], [[0.22, 0.195], [0.6, 0.287]])
    assert np.array_equal(sliders.record.shapes, expected.shapes)


def test_a_new_n_keeps_the_nodes_in_place_and_runs_once(sliders):
    sliders.n.value = 80
    assert sliders.updates == 2  # not one run per moved node slider
    assert [w.value for w in sliders.nodes] == [25, 54]
    assert all(w.max == 77 for w in sliders.nodes)
    assert sliders.record.shapes.shape[1:] == (80, 2)
    assert list(sliders.record.servoed) == [25, 54]
    sliders.n.value = 12  # the node sliders shrink with the rod
    assert [w.value for w in sliders.nodes] == [3, 8] and all(w.max == 9 for w in sliders.nodes)


def test_the_pose_gripper_servoes_the_second_node_only(sliders):
    sliders.grippers.value = "pose"
    assert sliders.updates == 2
    assert sliders.controller.law == 13 and list(sliders.record.servoed) == [40]
    assert all(w.disabled for w in (sliders.nodes[0], sliders.x[0], sliders.y[0]))
    assert not sliders.nodes[1].disabled
    sliders.grippers.value = "ends"
    assert not any(w.disabled for w in (sliders.nodes[0], sliders.x[0], sliders.y[0]))
    assert sliders.controller.law == 11


def test_a_set_up_the_controller_rejects_is_reported_in_words(sliders, capsys):
    sliders.nodes[0].value = 40  # the same node twice
    assert sliders.record is None and sliders.controller is None
    assert "twice" in sliders.message
    assert "This set-up is not possible" in capsys.readouterr().out
    sliders.nodes[0].value = 19
    assert sliders.record is not None and sliders.message == ""


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(grippers="left"), "grippers"),
        (dict(nodes=[19]), "two nodes"),
        (dict(targets=[[0.2, 0.2]]), "two nodes"),
        (dict(n=100), r"n must lie"),
        (dict(gain=0.0), r"gain must lie"),
        (dict(nodes=[1, 40]), r"nodes\[0\]"),
        (dict(targets=[[0.2, 0.2], [0.5, 0.9]]), r"targets\[1\]\[1\]"),
    ],
)
def test_the_controls_reject_bad_start_values(kwargs, word):
    with pytest.raises(ValueError, match=word):
        explore.Sliders(**kwargs)
