"""The figure check of the book (asapbook.figures.figure_problems) and the package's own figures.

The check must pass the figures that ``asap.plots`` draws, drawn with the
book's style, and must fail each kind of unreadable figure: text that the
book's column shrinks below 9 pt, an axis without a unit, a legend over the
data or over a label. ``use_book_style`` puts the check on ``pyplot.show``.
"""

from __future__ import annotations

import re
import warnings

import matplotlib

matplotlib.use("Agg")

import matplotlib as mpl
import matplotlib.pyplot as plt
import numpy as np
import pytest

import asap
from asap import plots
from asapbook import figures

N = 12


@pytest.fixture(autouse=True)
def _book_style():
    with mpl.rc_context(figures.BOOK_STYLE):
        yield
    plt.close("all")


@pytest.fixture(scope="module")
def runs():
    """A law (11) run, a two-stage run and a law (13) pose run on the linear ASAP rod."""
    rest = asap.straight_rod(N, 1.0)
    rig = asap.Rig.both_ends(N)
    ctrl = asap.ShapeController(rest, [3, 8], rig=rig, gain=1.0)
    loop = asap.LoopSettings(dt=0.1, steps=30, tol=1e-6)
    one = asap.simulate(ctrl, asap.ASAPRod(rest, rig), [[0.3, 0.1], [0.75, 0.12]], loop)
    plant = asap.ASAPRod(rest, rig)
    plant.shape = one.shapes[-1].copy()
    ctrl2 = asap.ShapeController(rest, [2, 9], rig=rig, gain=1.0)
    two = asap.simulate(ctrl2, plant, [[0.2, 0.15], [0.7, 0.18]], loop)
    pose_rig = asap.Rig.clamped(N)
    pose_ctrl = asap.ShapeController(rest, [5, 6], rig=pose_rig, feature="pose", gain=1.0)
    pose = asap.simulate(
        pose_ctrl, asap.ASAPRod(rest, pose_rig), [0.5, 0.05, 0.2], asap.LoopSettings(0.1, 15)
    )
    return one, asap.concat_records([one, two]), pose


def labelled(fig_w=plots.FIGURE_WIDTH_IN, fig_h=3.0, **kw):
    fig, ax = plt.subplots(figsize=(fig_w, fig_h), **kw)
    ax.plot([0.0, 1.0], [0.0, 1.0], label="a line")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error [m]")
    return fig, ax


# --------------------------------------------------------------------------
# the package's figures pass
# --------------------------------------------------------------------------


def test_snapshots_of_one_and_two_stages_pass(runs):
    one, staged, pose = runs
    for rec, labels in ((one, None), (staged, ["stage 1", "stage 2"]), (pose, None)):
        fig = plots.plot_snapshots(rec, stage_labels=labels)
        assert figures.figure_problems(fig) == []


def test_error_and_velocity_plots_pass(runs):
    one, staged, pose = runs
    for rec in (one, staged, pose):
        fig, axs = plt.subplots(1, 2, figsize=(plots.FIGURE_WIDTH_IN, 2.8))
        plots.plot_error(axs[0], rec, log=True)
        plots.plot_error(axs[1], rec, per_point=True, log=True)
        for ax in axs:
            figures.legend_outside(ax, "below")
        fig.tight_layout()
        assert figures.figure_problems(fig) == [], rec
    fig, axs = plt.subplots(1, 2, figsize=(plots.FIGURE_WIDTH_IN, 2.8), layout="constrained")
    plots.plot_velocities(axs, one)
    for ax in axs:
        figures.legend_outside(ax, "below", ncol=2)
    assert figures.figure_problems(fig) == []
    fig, ax = plt.subplots(figsize=(5.0, 3.0), layout="constrained")
    plots.plot_velocities(ax, pose, labels=["g"])
    figures.legend_outside(ax, "right")
    assert figures.figure_problems(fig) == []


def test_a_state_and_the_animation_pass(runs):
    one, staged, _ = runs
    fig, ax = plt.subplots(figsize=(5.0, 3.0), layout="constrained")
    plots.plot_state(ax, staged, 0, color="0.7", roles=False)
    plots.plot_state(ax, staged, -1)
    assert figures.figure_problems(fig) == []
    # the player shows every frame at the figure's own pixel size
    anim = plots.animate(staged, frames=4)
    fig = anim._fig
    assert tuple(fig.get_size_inches() * fig.dpi) == (480, 336)
    assert figures.figure_problems(fig) == []


# --------------------------------------------------------------------------
# ... and it fails unreadable figures
# --------------------------------------------------------------------------


def test_a_good_figure_passes_and_check_figure_returns_none():
    fig, ax = labelled()
    ax.legend(loc="upper left")
    assert figures.figure_problems(fig) == []
    assert figures.check_figure(fig) is None


def test_text_shrunk_by_a_wide_figure_fails():
    fig, _ = labelled(fig_w=11.0, layout="constrained")
    (problem,) = figures.figure_problems(fig)
    # 9.5 pt tick labels in a figure about 11 in wide, shown in a column of 7 in: about 6 pt
    shown = float(re.search(r"9.5 pt is shown at ([0-9.]+) pt", problem).group(1))
    assert 5.8 < shown < 6.2 and "column of 7 in" in problem
    with pytest.raises(figures.FigureCheckError, match="9.5 pt is shown at"):
        figures.check_figure(fig)
    # the same figure passes in a column wide enough for it
    assert figures.figure_problems(fig, width_in=11.5) == []


def test_small_text_fails_and_the_limit_is_the_shown_size():
    fig, ax = labelled()
    ax.set_title("a title", fontsize=8)
    (problem,) = figures.figure_problems(fig)
    assert "8 pt" in problem and "a title" in problem
    # at 9 pt it passes, and a figure saved at 72 dpi shows 10 pt text at 7.5 pt
    ax.set_title("a title", fontsize=9)
    assert figures.figure_problems(fig) == []
    fig72, _ = labelled(fig_w=4.0, dpi=72)
    assert any("shown at 7.1 pt" in p for p in figures.figure_problems(fig72))


def test_axes_without_labels_or_units_fail():
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot([0, 1], [0, 1])
    problems = figures.figure_problems(fig)
    assert problems == [
        "axes 1 of 1: the x axis has tick labels but no label",
        "axes 1 of 1: the y axis has tick labels but no label",
    ]
    ax.set_xlabel("time")
    ax.set_ylabel("s [–]")
    ax.set_title("spectrum")
    (problem,) = figures.figure_problems(fig)
    assert "axes 1 of 1 ('spectrum'): the x label 'time' names no unit" in problem


def test_hidden_tick_labels_need_no_label_but_a_twin_axis_does():
    fig, axs = plt.subplots(2, 2, figsize=(6, 4), sharex=True, sharey=True)
    for ax in axs.ravel():
        ax.plot([0, 1], [1, 2])
    for ax in axs[1]:
        ax.set_xlabel("t [s]")
    for ax in axs[:, 0]:
        ax.set_ylabel("y [m]")
    assert figures.figure_problems(fig) == []  # inner panels show no tick labels
    twin = axs[0, 1].twinx()
    twin.plot([0, 1], [5, 6])
    assert figures.figure_problems(fig) == ["axes 5 of 5: the y axis has tick labels but no label"]
    twin.set_ylabel("angle [rad]")
    fig.tight_layout()
    assert figures.figure_problems(fig) == []
    off = fig.add_axes((0.0, 0.0, 0.1, 0.1))
    off.axis("off")
    assert figures.figure_problems(fig) == []


def test_a_legend_over_the_data_fails():
    fig, ax = plt.subplots(figsize=(5, 3))
    x = np.linspace(0, 1, 200)
    ax.plot(x, 0.5 + 0.0 * x, label="a flat line through the middle")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="center")
    (problem,) = figures.figure_problems(fig)
    assert "the legend of axes 1 of 1 covers the data of axes 1 of 1" in problem
    assert "a flat line through the middle" in problem
    # two vertices far apart: the segment between them crosses the legend
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot([0, 1], [0, 1], label="diagonal")
    ax.set(xlabel="x [m]", ylabel="y [m]")
    ax.legend(loc="center")
    assert any("'diagonal'" in p for p in figures.figure_problems(fig))
    # markers only, and a bar
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot([0.4], [0.5], "o", label="a point")
    ax.bar([2.0], [1.0], label="a bar")
    ax.set(xlabel="x [m]", ylabel="y [m]", xlim=(0.0, 3.0), ylim=(0.0, 1.1))
    ax.legend(loc="center left", bbox_to_anchor=(0.05, 0.5))
    assert any("a point" in p for p in figures.figure_problems(fig))
    ax.legend(loc="center right", bbox_to_anchor=(0.95, 0.5))
    assert any("covers the data" in p and "rectangle" in p for p in figures.figure_problems(fig))


def test_a_legend_over_an_axis_label_fails():
    """The defect of the control-law chapter: a legend under the axes covered "x [m]"."""
    fig, ax = labelled(fig_h=3.0)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08))
    fig.tight_layout()
    problems = figures.figure_problems(fig)
    assert any("covers the text" in p for p in problems), problems


@pytest.mark.parametrize("side", ["right", "below", "above"])
def test_legend_outside_clears_the_data_and_the_labels(side):
    fig, ax = plt.subplots(figsize=(5.5, 3.0))
    x = np.linspace(0, 1, 50)
    for j in range(3):
        ax.plot(x, x**j, label=f"x^{j}")
    ax.set(xlabel="x [m]", ylabel="y [m]", title="three curves")
    twin = ax.twinx()
    twin.plot(x, -x, "k:", label="twin")
    twin.set_ylabel("z [rad]")
    ax.legend(loc="center")
    assert figures.figure_problems(fig) != []
    leg = figures.legend_outside(ax, side, ncol=2)
    assert [t.get_text() for t in leg.get_texts()] == ["x^0", "x^1", "x^2", "twin"]
    assert twin.get_legend() is None
    fig.tight_layout()
    assert figures.figure_problems(fig) == []
    with pytest.raises(ValueError, match="side must be"):
        figures.legend_outside(ax, "left")


def test_use_book_style_checks_every_figure_on_show():
    with mpl.rc_context():
        figures.use_book_style()
        try:
            assert mpl.rcParams["legend.fontsize"] == 9
            shown = plt.show
            figures.use_book_style()  # a second call does not wrap show again
            assert plt.show is shown
            fig, _ = labelled()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # Agg cannot show: it says so
                plt.show()
            bad, ax = plt.subplots(figsize=(5, 3))
            ax.plot([0, 1], [0, 1])
            with pytest.raises(figures.FigureCheckError, match="no label"):
                plt.show()
            assert not plt.fignum_exists(bad.number)  # the failed figure is not shown
        finally:
            figures.use_book_style(check=False)
    assert plt.show is not figures._checked_show
