"""Figures shared by the book's chapters: the paper's Fig. 3 (Sect. V-A) and Figs 5-10 (Sect. V-B).

Every function draws on matplotlib axes it is given (or makes its own
figure) and returns them, so a chapter can restyle the result. The
conventions are the paper's (caption of Fig. 3): targets are small red
hollow circles, servoed nodes small solid green circles, gripped nodes big
black hollow circles; anchored nodes are black squares, and a target angle
(Figs 5-7) is a short red segment through its target.

The figures of a run take its :class:`asap.Record` and nothing else about
roles: the record carries the rig (gripped and anchored nodes), the servoed
nodes (or points between nodes) and the targets. A run made of several
control stages (Fig. 3 has two) is joined with :func:`asap.concat_records`
and each stage is drawn with its own servoed nodes and targets.

matplotlib is needed here only: ``pip install asap[plots]``.

Each drawn marker set carries a ``gid`` (``"rod"``, ``"nodes"``,
``"servoed"``, ``"targets"``, ``"target_angles"``, ``"gripped"``,
``"anchored"``, ``"tol"``, ``"stage_switch"``) so that it can be found again
with ``[a for a in ax.get_children() if a.get_gid() == "targets"]``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import matplotlib as mpl
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation
from matplotlib.axes import Axes
from matplotlib.cbook import STEP_LOOKUP_MAP
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.text import Text
from matplotlib.transforms import Bbox, ScaledTranslation

from ._checks import as_points
from .geometry import points_at
from .loop.record import Record, StagedRecord, concat_records

SERVOED = dict(marker="o", ls="none", color="tab:green", ms=5, zorder=4)
TARGET = dict(marker="o", ls="none", mfc="none", mec="red", mew=1.3, ms=8, zorder=5)
GRIPPED = dict(marker="o", ls="none", mfc="none", mec="black", mew=1.5, ms=14, zorder=3)
ANCHORED = dict(marker="s", ls="none", color="black", ms=6, zorder=3)

__all__ = [
    "BOOK_STYLE",
    "BOOK_WIDTH_IN",
    "FIGURE_WIDTH_IN",
    "MIN_FONT_PT",
    "FigureCheckError",
    "StagedRecord",
    "animate",
    "check_figure",
    "concat_records",
    "figure_problems",
    "legend_outside",
    "offline_jshtml",
    "plot_error",
    "plot_shape",
    "plot_snapshots",
    "plot_state",
    "plot_velocities",
    "use_book_style",
]


def _stages(record: Record) -> np.ndarray:
    """Stage number of every sample (all zeros for a one-stage record)."""
    st = getattr(record, "stage", None)
    if st is None or len(st) != len(record.t):
        return np.zeros(len(record.t), dtype=int)
    return np.asarray(st, dtype=int)


def _velocity_times(record: Record) -> np.ndarray:
    """Start time of each control step: every sample but the last one of each stage."""
    st = _stages(record)
    last = np.append(st[1:] != st[:-1], True)
    return np.asarray(record.t)[~last]


def _servoed_points(q: np.ndarray, servoed) -> np.ndarray:
    """The servoed nodes, or the rod points at fractional node indices (:func:`asap.points_at`)."""
    return points_at(q, servoed)


def _stage_targets(record: Record) -> list:
    """The target of each stage (one entry for a one-stage record)."""
    if isinstance(record, StagedRecord) and record.stage_targets:
        return list(record.stage_targets)
    return [record.targets]


def _split_targets(targets, target_angles):
    """Targets as (k, 2) points and their angles (or None); a pose target [x, y, beta] gives both."""
    if targets is None:
        return None, None
    a = np.asarray(targets, dtype=float)
    if a.ndim == 1 and a.size == 3:
        pts = a[:2].reshape(1, 2)
        if target_angles is None:
            target_angles = a[2:3]
    else:
        pts = as_points(a, "targets")
    if target_angles is not None:
        ang = np.atleast_1d(np.asarray(target_angles, dtype=float))
        if ang.shape != (len(pts),):
            raise ValueError(
                f"target_angles must give one angle per target: {len(pts)} targets, {ang.size} angles"
            )
        target_angles = ang
    return pts, target_angles


# ----------------------------------------------------------------------------
# one shape
# ----------------------------------------------------------------------------


def plot_shape(
    ax: Axes,
    shape,
    *,
    servoed: Sequence[float] | None = None,
    targets=None,
    target_angles=None,
    gripped: Sequence[int] | None = None,
    anchored: Sequence[int] | None = None,
    color="0.3",
    label: str | None = None,
    alpha: float = 1.0,
    show_nodes: bool = False,
) -> Axes:
    """Draw one rod shape with its servoed, gripped and anchored nodes and the targets.

    The xy panels of Fig. 3 (Sect. V-A) and Figs 5-10 (Sect. V-B): the rod as a
    polyline; servoed nodes (or points at fractional node indices, see
    :func:`asap.points_at`) as small solid green circles; ``targets``
    (``(k, 2)``, the flat stacking ``[x1, y1, ...]``, or a pose target
    ``[x, y, beta]``) as small red hollow circles; ``target_angles`` (one per
    target, radians) as a short red segment through each target (Figs 5-7);
    gripped nodes as big black hollow circles; anchored nodes as black squares.
    ``show_nodes`` marks every node with a dot. Sets an equal aspect ratio and
    axis labels in metres; returns ``ax``. For a state of a run, see
    :func:`plot_state`.
    """
    q = as_points(shape, "shape")
    pts = None if servoed is None or not len(servoed) else _servoed_points(q, servoed)
    return _draw(
        ax, q, pts, targets, target_angles, gripped, anchored, color, label, alpha, show_nodes
    )


def plot_state(ax: Axes, record: Record, i: int = -1, **style) -> Axes:
    """Draw the rod of a run at sample ``i`` with the run's own roles and targets.

    The rig of the record gives the gripped and anchored nodes, its servoed
    nodes (or points between nodes) and its targets the rest (for a
    :class:`asap.StagedRecord`, those of the stage the sample belongs to).
    ``style`` is passed to :func:`plot_shape` (``color``, ``label``, ``alpha``,
    ``show_nodes``); ``roles=False`` draws the bare rod (e.g. a start shape in grey).
    """
    roles = style.pop("roles", True)
    k = int(_stages(record)[i])
    q = record.shapes[i]
    if not roles:
        return _draw(ax, q, None, None, None, None, None, **_style(style))
    rig = record.rig
    return _draw(
        ax,
        q,
        record.points(i),
        _stage_targets(record)[k],
        None,
        rig.held,
        rig.anchored,
        **_style(style),
    )


def _style(style: dict) -> dict:
    out = dict(color="0.3", label=None, alpha=1.0, show_nodes=False)
    unknown = set(style) - set(out)
    if unknown:
        raise ValueError(f"unknown style keyword(s) {sorted(unknown)}: use {', '.join(out)}")
    out.update(style)
    return out


def _draw(
    ax, q, points, targets, target_angles, gripped, anchored, color, label, alpha, show_nodes
) -> Axes:
    line = ax.plot(q[:, 0], q[:, 1], "-", color=color, lw=2, label=label, alpha=alpha, zorder=2)[0]
    line.set_gid("rod")
    if show_nodes:
        ax.plot(q[:, 0], q[:, 1], ".", color=color, ms=3, alpha=alpha, zorder=2)[0].set_gid("nodes")
    if anchored is not None and len(anchored):
        ax.plot(*q[list(anchored)].T, alpha=alpha, **ANCHORED)[0].set_gid("anchored")
    if gripped is not None and len(gripped):
        ax.plot(*q[list(gripped)].T, alpha=alpha, **GRIPPED)[0].set_gid("gripped")
    if points is not None and len(points):
        ax.plot(*np.asarray(points).T, alpha=alpha, **SERVOED)[0].set_gid("servoed")
    pts, ang = _split_targets(targets, target_angles)
    if pts is not None:
        ax.plot(pts[:, 0], pts[:, 1], alpha=alpha, **TARGET)[0].set_gid("targets")
        if ang is not None:
            seg = np.diff(q, axis=0)
            half = 0.06 * max(float(np.hypot(seg[:, 0], seg[:, 1]).sum()), 1e-12)
            d = half * np.stack([np.cos(ang), np.sin(ang)], axis=1)
            segments = np.stack([pts - d, pts + d], axis=1)
            lc = LineCollection(segments, colors="red", linewidths=1.5, alpha=alpha, zorder=5)
            lc.set_gid("target_angles")
            ax.add_collection(lc)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return ax


def _legend_handles(has_anchored: bool, has_angles: bool) -> list[Line2D]:
    h = [
        Line2D([], [], color="0.3", lw=2, label="rod"),
        Line2D([], [], label="servoed nodes", **SERVOED),
        Line2D([], [], label="targets", **TARGET),
        Line2D([], [], label="gripped nodes", **GRIPPED),
    ]
    if has_anchored:
        h.append(Line2D([], [], label="anchored nodes", **ANCHORED))
    if has_angles:
        h.append(Line2D([], [], color="red", lw=1.5, label="target angle"))
    return h


def _limits(points: np.ndarray, margin: float = 0.08):
    lo, hi = points.min(axis=0), points.max(axis=0)
    pad = margin * max(float((hi - lo).max()), 1e-9)
    return (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad)


# ----------------------------------------------------------------------------
# a run
# ----------------------------------------------------------------------------


def _default_indices(record: Record, total: int) -> list[int]:
    """Per stage: its first and last samples and, between them, the samples where
    ``||e_s||`` first covers equal fractions of the stage's decrease."""
    st = _stages(record)
    norm = record.error_norm
    n_st = int(st.max()) + 1
    per = max(2, int(round(total / n_st)))
    out: list[int] = []
    for k in range(n_st):
        idx = np.flatnonzero(st == k)
        e = norm[idx]
        picks = [int(idx[0])]
        for frac in np.arange(1, per - 1) / (per - 1):
            level = e[0] - frac * (e[0] - e[-1])
            j = int(np.argmax(e <= level)) if np.any(e <= level) else len(e) - 1
            picks.append(int(idx[j]))
        picks.append(int(idx[-1]))
        out.extend(picks)
    return out


def plot_snapshots(
    record: Record,
    *,
    indices: Sequence[int] | None = None,
    ncols: int = 3,
    axes=None,
    stage_labels: Sequence[str] | None = None,
) -> Figure:
    """Sequential xy plots of a run, as in the six panels of Fig. 3 (Sect. V-A).

    Each panel shows the rod at one sample (``indices`` into ``record.t``),
    titled with its time, with the run's servoed nodes, targets and gripped
    (and anchored) nodes (:func:`plot_state`) and the same axis limits in
    every panel. By default six samples are chosen, split evenly between the
    stages of a :class:`asap.StagedRecord`: each stage's first and last samples
    and, in between, the samples where ``||e_s||`` has first covered equal
    parts of its decrease. With two stages and ``ncols=3`` each row is one
    stage, as in the paper. ``stage_labels`` prefix the panel titles. ``axes``
    (any shape, at least as many as panels) draws into existing axes. Returns
    the figure.
    """
    st = _stages(record)
    tg = _stage_targets(record)
    idx = _default_indices(record, 6) if indices is None else [int(i) for i in indices]
    K = len(record.t)
    for i in idx:
        if not -K <= i < K:
            raise ValueError(f"snapshot index {i} is outside the run's {K} samples")
    idx = [i % K for i in idx]
    pts = [record.shapes[i] for i in idx]
    pts += [_split_targets(tg[k], None)[0] for k in set(st[idx]) if tg[k] is not None]
    xlim, ylim = _limits(np.concatenate(pts))
    if axes is None:
        nrows = -(-len(idx) // ncols)
        width = min(FIGURE_WIDTH_IN, 2.4 * ncols)
        # panels of equal aspect: as tall as the limits make them, within reason
        aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
        panel = float(np.clip((width / ncols - 0.55) * aspect, 0.5, 2.6))
        fig, ax_grid = plt.subplots(
            nrows,
            ncols,
            figsize=(width, (panel + 0.75) * nrows + 0.6),
            squeeze=False,
            layout="constrained",
        )
        ax_list = list(ax_grid.ravel())
    else:
        ax_list = list(np.ravel(axes))
        fig = ax_list[0].figure
    if len(ax_list) < len(idx):
        raise ValueError(f"{len(idx)} snapshots need {len(idx)} axes, got {len(ax_list)}")
    for ax, i in zip(ax_list, idx):
        k = st[i]
        plot_state(ax, record, i)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        title = f"t = {record.t[i]:.1f} s"
        if stage_labels is not None:
            title = f"{stage_labels[k]}, {title}"
        ax.set_title(title)
        ax.grid(True, alpha=0.25)
    if axes is None:
        for ax in ax_list[len(idx) :]:
            ax.set_visible(False)
        has_angles = any(_split_targets(x, None)[1] is not None for x in tg if x is not None)
        handles = _legend_handles(len(record.rig.anchored) > 0, has_angles)
        ncol = len(handles) if len(handles) <= 4 else -(-len(handles) // 2)
        fig.legend(handles=handles, loc="outside lower center", ncol=ncol, frameon=False)
    return fig


def _stage_switches(ax: Axes, record: Record) -> None:
    st = _stages(record)
    for i in np.flatnonzero(st[1:] != st[:-1]) + 1:
        ax.axvline(record.t[i], color="0.5", ls=":", lw=1).set_gid("stage_switch")


def plot_error(
    ax: Axes, record: Record, *, per_point: bool = False, labels=None, log: bool = False
) -> Axes:
    """Servoing error over time: ``||e_s||`` (Fig. 3, Sect. V-A) or eq. (17) per point (Figs 5-10).

    ``per_point=False`` draws ``||e_s||`` (one line). ``per_point=True``
    draws ``error_l`` of eq. (17) for every servoed point
    (``record.point_errors()``); for a pose feature the position error is on
    ``ax`` and ``|error_beta|`` [rad] on a twin axis at the right (found with
    ``ax.figure.axes``). A dashed line marks the tolerance ``record.tol`` at
    which the run stops; dotted vertical lines mark stage switches. ``labels``
    name the per-point lines (default ``error_1``, ``error_2``, ...), or is
    the label of the single ``||e_s||`` line; ``log`` uses a logarithmic
    error axis. (For a pose feature ``||e_s||`` mixes metres and radians,
    as the controller's error vector does.) Returns ``ax``.
    """
    t = np.asarray(record.t)
    style = dict(lw=1.8)
    if not per_point:
        lab = labels if isinstance(labels, str) else r"$\|e_s\|$"
        ax.plot(t, record.error_norm, color="tab:blue", label=lab, **style)
        ax.set_ylabel(r"$\|e_s\|$ [m, rad]" if record.errors.shape[1] == 3 else r"$\|e_s\|$ [m]")
    else:
        pe = record.point_errors()
        pose = record.errors.shape[1] == 3
        n_pos = 1 if pose else pe.shape[1]
        if labels is None:
            labels = [f"error$_{{{j + 1}}}$" for j in range(n_pos)] + (
                [r"|error$_\beta$|"] if pose else []
            )
        labels = list(labels)
        if len(labels) != pe.shape[1]:
            raise ValueError(f"labels must name {pe.shape[1]} error curves, got {len(labels)}")
        for j in range(n_pos):
            ax.plot(t, pe[:, j], color=f"C{j}", label=labels[j], **style)
        ax.set_ylabel("position error [m]")
        if pose:
            ax2 = ax.twinx()
            ax2.plot(t, pe[:, 1], color="tab:purple", ls="-.", label=labels[1], **style)
            ax2.set_ylabel(r"|error$_\beta$| [rad]", color="tab:purple")
            ax2.tick_params(axis="y", colors="tab:purple")
            if log:
                ax2.set_yscale("log")
            h1, l1 = ax.get_legend_handles_labels()
            h2, l2 = ax2.get_legend_handles_labels()
            ax.legend(h1 + h2, l1 + l2)
    ax.axhline(record.tol, color="k", ls="--", lw=1, label="tolerance").set_gid("tol")
    _stage_switches(ax, record)
    if log:
        ax.set_yscale("log")
    if not (per_point and record.errors.shape[1] == 3):
        ax.legend()
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    return ax


def plot_velocities(axes, record: Record, *, labels: Sequence[str] | None = None):
    """Gripper velocities over time: ``v_x``, ``v_y`` of each gripper (Fig. 3, Sect. V-A), and ``omega`` for law (13).

    ``axes`` is one axes per velocity component (2 for law (11), 3 for law
    (13): ``v_x``, ``v_y``, ``omega``) or a single axes holding them all.
    Each gripper is a line named by ``labels`` (default ``l``, ``r`` for
    two grippers as in the paper's Fig. 3, else ``1``, ``2``, ...), drawn as
    steps because a command holds for one control step. Returns ``axes``.
    """
    v = np.asarray(record.velocities)
    n_g, n_c = v.shape[1], v.shape[2]
    if labels is None:
        labels = ["l", "r"] if n_g == 2 else [str(j + 1) for j in range(n_g)]
    labels = list(labels)
    if len(labels) != n_g:
        raise ValueError(f"labels must name the {n_g} grippers, got {len(labels)}")
    single = isinstance(axes, Axes)
    ax_list = [axes] * n_c if single else list(np.ravel(axes))
    if len(ax_list) < n_c:
        raise ValueError(
            f"the record has {n_c} velocity components per gripper; give {n_c} axes (or one)"
        )
    t = _velocity_times(record)
    symbols = ["v_{{x,{}}}", "v_{{y,{}}}", r"\omega_{{{}}}"]
    ylabels = [r"$v_x$ [m/s]", r"$v_y$ [m/s]", r"$\omega$ [rad/s]"]
    styles = ["-", "--", "-."]
    for c in range(n_c):
        ax = ax_list[c]
        for g in range(n_g):
            ax.step(
                t,
                v[:, g, c],
                where="post",
                color=f"C{g}",
                ls=styles[c] if single else "-",
                lw=1.5,
                label="$" + symbols[c].format(labels[g]) + "$",
            )
        ax.set_xlabel("t [s]")
        unit = "[m/s, rad/s]" if n_c == 3 else "[m/s]"
        ax.set_ylabel(f"gripper velocity {unit}" if single else ylabels[c])
        ax.grid(True, alpha=0.3)
    for ax in ax_list[: 1 if single else n_c]:
        _stage_switches(ax, record)
        ax.legend()
    return axes


def animate(record: Record, *, frames: int = 60, interval: int = 80) -> FuncAnimation:
    """The rod moving over a run, as an animation (the paper's accompanying video; Figs 3, 5-10).

    ``frames`` samples spread evenly over the run (always including the first
    and last); each frame draws the shape as :func:`plot_state` does, titled
    with its time. In a notebook, ``HTML(offline_jshtml(anim))`` gives a player
    whose slider scrubs through the run. The figure is closed from pyplot so it
    is not shown twice.
    """
    if int(frames) < 1:
        raise ValueError(f"frames must be >= 1, got {frames!r}")
    st = _stages(record)
    n_st = int(st.max()) + 1
    tg = _stage_targets(record)
    K = len(record.t)
    idx = np.unique(np.linspace(0, K - 1, min(int(frames), K)).round().astype(int))
    pts = [record.shapes.reshape(-1, 2)] + [_split_targets(x, None)[0] for x in tg if x is not None]
    xlim, ylim = _limits(np.concatenate(pts))
    # 480 x 336 pixels per frame, shown at that size: 96 dpi makes a point of text a point
    fig, ax = plt.subplots(figsize=(5.0, 3.5), dpi=96)
    # the artists are made once and updated per frame (re-creating axes ticks every frame is slow)
    rod = ax.plot([], [], "-", color="0.3", lw=2, zorder=2, gid="rod")[0]
    anc = ax.plot([], [], gid="anchored", **ANCHORED)[0]
    grp = ax.plot([], [], gid="gripped", **GRIPPED)[0]
    srv = ax.plot([], [], gid="servoed", **SERVOED)[0]
    tgt = ax.plot([], [], gid="targets", **TARGET)[0]
    ang = LineCollection([], colors="red", linewidths=1.5, zorder=5)
    ang.set_gid("target_angles")
    ax.add_collection(ang)
    ax.set_aspect("equal")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.25)
    seg = np.diff(record.shapes[0], axis=0)
    half = 0.06 * max(float(np.hypot(seg[:, 0], seg[:, 1]).sum()), 1e-12)
    empty = np.zeros((0, 2))
    anchored = list(record.rig.anchored)
    gripped = list(record.rig.held)

    def draw(j):
        i = idx[j]
        k = st[i]
        q = record.shapes[i]
        rod.set_data(q[:, 0], q[:, 1])
        for line, nodes in ((anc, anchored), (grp, gripped)):
            pts = q[nodes] if len(nodes) else empty
            line.set_data(pts[:, 0], pts[:, 1])
        pts = record.points(i)
        srv.set_data(pts[:, 0], pts[:, 1])
        pts, angles = _split_targets(tg[k], None)
        pts = empty if pts is None else pts
        tgt.set_data(pts[:, 0], pts[:, 1])
        if angles is None:
            ang.set_segments([])
        else:
            d = half * np.stack([np.cos(angles), np.sin(angles)], axis=1)
            ang.set_segments(list(np.stack([pts - d, pts + d], axis=1)))
        stage = f"stage {k + 1}, " if n_st > 1 else ""
        ax.set_title(f"{stage}t = {record.t[i]:.2f} s")
        return rod, anc, grp, srv, tgt, ang

    draw(0)
    anim = FuncAnimation(fig, draw, frames=len(idx), interval=int(interval), blit=False)
    plt.close(fig)
    return anim


# ----------------------------------------------------------------------------
# an animation player that needs no network
# ----------------------------------------------------------------------------

#: inline SVG paths (16 x 16 box) for the Font Awesome 4 icons of matplotlib's player
_PLAYER_ICONS = {
    "fa-minus": "M2 7h12v2H2z",
    "fa-plus": "M7 2h2v5h5v2H9v5H7V9H2V7h5z",
    "fa-play": "M4 2l9 6-9 6z",
    "fa-pause": "M3 2h4v12H3zM9 2h4v12H9z",
    "fa-step-forward": "M3 2l8 6-8 6zM11 2h2v12h-2z",
    "fa-step-backward": "M13 2L5 8l8 6zM3 2h2v12H3z",
    "fa-fast-forward": "M1 2l6 6-6 6zM7 2l6 6-6 6zM13 2h2v12h-2z",
    "fa-fast-backward": "M15 2L9 8l6 6zM9 2L3 8l6 6zM1 2h2v12H1z",
}
_FA_LINK = re.compile(r"<link\b[^>]*font-awesome[^>]*>\s*", re.IGNORECASE | re.DOTALL)
_FA_ICON = re.compile(r'<i\s+class="(fa\b[^"]*)"\s*>\s*</i>')
_REMOTE = re.compile(r"https?://\S*|(?:src|href)\s*=\s*[\"']//[^\"']*", re.IGNORECASE)


def _svg_icon(match: re.Match) -> str:
    classes = match.group(1).split()
    names = [c for c in classes if c in _PLAYER_ICONS]
    if len(names) != 1:
        raise ValueError(
            f"the animation player uses the icon class {match.group(1)!r}, which offline_jshtml "
            "cannot draw; it knows " + ", ".join(sorted(_PLAYER_ICONS))
        )
    path = _PLAYER_ICONS[names[0]]
    flip = ' transform="scale(-1 1) translate(-16 0)"' if "fa-flip-horizontal" in classes else ""
    return (
        '<svg viewBox="0 0 16 16" width="14" height="14" fill="currentColor" '
        'aria-hidden="true" focusable="false" style="vertical-align: -2px">'
        f'<path{flip} d="{path}"/></svg>'
    )


def offline_jshtml(anim: FuncAnimation, **kw) -> str:
    """The HTML player of ``anim`` (``FuncAnimation.to_jshtml``) with nothing to fetch from a network.

    matplotlib's player embeds every frame as a PNG but draws its buttons
    with Font Awesome icons from a CDN: offline the buttons are blank. This
    returns ``anim.to_jshtml(**kw)`` without the CDN ``<link>`` and with each
    ``<i class="fa fa-...">`` icon replaced by an inline SVG drawing of it, so
    the player (frame slider, buttons, repetition mode) works and looks the
    same in a book read without a network. Used for the animations of the
    runs of Figs 3 and 5-10 (see :func:`animate`). Raises ``ValueError`` if
    the player uses an icon this function cannot draw or still refers to a
    web address.
    """
    html = anim.to_jshtml(**kw)
    html = _FA_LINK.sub("", html)
    html = _FA_ICON.sub(_svg_icon, html)
    left = _REMOTE.search(html)
    if left or "font-awesome" in html:
        where = left.group(0) if left else "font-awesome"
        raise ValueError(f"the animation player still refers to {where!r}: it would need a network")
    return html


# ----------------------------------------------------------------------------
# figures fit for the book: size, labels and legends, checked when shown
# ----------------------------------------------------------------------------

#: Width of the book's content column [in]. It is 676 CSS pixels in a 1280-pixel-wide window,
#: 7.04 in at the 96 CSS pixels per inch of a browser (``tests/test_book_render.py`` measures it).
BOOK_WIDTH_IN = 7.0
#: Width to draw a figure of the book at [in]. With the 0.1 in margins of a tight bounding box
#: it fills the column.
FIGURE_WIDTH_IN = 6.8
#: The smallest text a figure of the book may show, at the size it is shown [pt].
MIN_FONT_PT = 9.0
#: The matplotlib settings of the book's figures (``matplotlib.rcParams``): 100 dpi, the
#: figure width, text of 9 pt and more.
BOOK_STYLE = {
    "figure.dpi": 100,
    "savefig.dpi": "figure",
    "figure.figsize": (FIGURE_WIDTH_IN, 3.4),
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 10,
    "xtick.labelsize": 9.5,
    "ytick.labelsize": 9.5,
    "legend.fontsize": 9,
    "legend.title_fontsize": 9,
    "figure.titlesize": 10.5,
}

#: an axis label names its unit in square brackets, ``[m]``, ``[rad/s]``, ``[%]`` (``[–]``: none)
_UNIT = re.compile(r"\[[^\[\]]+\]")


class FigureCheckError(ValueError):
    """A figure that the book would show unreadable: see :func:`figure_problems`."""


def _renderer(fig: Figure):
    canvas = fig.canvas
    if not hasattr(canvas, "get_renderer"):
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        canvas = FigureCanvasAgg(fig)
    return canvas.get_renderer()


def _drawn_texts(fig: Figure, renderer) -> list[tuple[Text, float]]:
    """Every text the figure draws, with its font size [pt], recorded from a draw."""
    drawn: list[tuple[Text, float]] = []
    draw_text = renderer.draw_text

    def record(gc, x, y, s, prop, angle, ismath=False, mtext=None):
        if str(s).strip():
            drawn.append((mtext, float(prop.get_size_in_points())))
        return draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)

    renderer.draw_text = record
    try:
        fig.draw(renderer)
    finally:
        del renderer.draw_text
    return drawn


def _where(fig: Figure, ax: Axes) -> str:
    title = ax.get_title() or ax.get_title("left") or ax.get_title("right")
    where = f"axes {fig.axes.index(ax) + 1} of {len(fig.axes)}"
    return f"{where} ({title!r})" if title else where


def _label_problems(fig: Figure) -> list[str]:
    """Axes whose x or y axis shows tick labels but has no label naming a unit."""
    out = []
    for ax in fig.axes:
        if not (ax.get_visible() and ax.axison):
            continue
        for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
            ticks = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text().strip()]
            if not axis.get_visible() or not ticks:
                continue  # no tick labels: a shared axis labelled in another panel
            label = axis.get_label_text().strip()
            if not label:
                out.append(f"{_where(fig, ax)}: the {name} axis has tick labels but no label")
            elif not _UNIT.search(label):
                out.append(
                    f"{_where(fig, ax)}: the {name} label {label!r} names no unit in brackets "
                    "(e.g. [m]; [–] for a pure number)"
                )
    return out


def _segments_cross(xy: np.ndarray, box: Bbox) -> bool:
    """Whether the polyline ``xy`` (display coordinates) enters the open box (Liang-Barsky)."""
    p0, d = xy[:-1], np.diff(xy, axis=0)
    t0, t1 = np.zeros(len(d)), np.ones(len(d))
    ok = np.all(np.isfinite(xy[:-1]) & np.isfinite(xy[1:]), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        for p, q in (
            (-d[:, 0], p0[:, 0] - box.x0),
            (d[:, 0], box.x1 - p0[:, 0]),
            (-d[:, 1], p0[:, 1] - box.y0),
            (d[:, 1], box.y1 - p0[:, 1]),
        ):
            ok &= ~((p == 0) & (q <= 0))
            r = q / p
            t0 = np.where(p < 0, np.maximum(t0, r), t0)
            t1 = np.where(p > 0, np.minimum(t1, r), t1)
    return bool(np.any(ok & (t0 < t1)))


def _inside(xy: np.ndarray, box: Bbox) -> bool:
    x, y = xy[:, 0], xy[:, 1]
    return bool(np.any((x > box.x0) & (x < box.x1) & (y > box.y0) & (y < box.y1)))


def _covers_data(ax: Axes, box: Bbox, renderer) -> str | None:
    """The first data artist of ``ax`` with a part inside ``box`` (display coordinates), if any."""
    area = Bbox.intersection(box, ax.bbox)
    if area is None or area.width <= 2 or area.height <= 2:
        return None
    area = area.padded(-1.0)
    for line in ax.lines:
        if not line.get_visible() or len(line.get_xydata()) == 0:
            continue
        xy = line.get_xydata()
        style = line.get_drawstyle()
        if style in STEP_LOOKUP_MAP and style != "default":
            xy = np.column_stack(STEP_LOOKUP_MAP[style](*xy.T))
        xy = line.get_transform().transform(xy)
        markers = line.get_marker() not in (None, "", " ", "None", "none")
        drawn = line.get_linestyle() not in ("None", " ", "", "none")
        if (markers and _inside(xy, area)) or (drawn and len(xy) > 1 and _segments_cross(xy, area)):
            return f"line {line.get_label()!r}"
    for coll in ax.collections:
        if not coll.get_visible():
            continue
        offsets = np.asarray(coll.get_offsets())
        if len(offsets) and _inside(coll.get_offset_transform().transform(offsets), area):
            return f"points of {coll.get_label()!r}"
        transform = coll.get_transform()
        for path in coll.get_paths():
            if len(path.vertices) > 1 and _segments_cross(transform.transform(path.vertices), area):
                return f"collection {coll.get_label()!r}"
    for patch in ax.patches:
        if patch.get_visible() and Bbox.intersection(patch.get_window_extent(renderer), area):
            label = patch.get_label()
            return type(patch).__name__.lower() + ("" if label.startswith("_") else f" {label!r}")
    for image in ax.images:
        if image.get_visible() and Bbox.intersection(image.get_window_extent(renderer), area):
            return "an image"
    return None


def _legend_problems(fig: Figure, renderer, texts: list[Text]) -> list[str]:
    """Legends that cover data or text of any axes."""
    legends = [(ax, ax.get_legend()) for ax in fig.axes if ax.get_legend() is not None]
    legends += [(None, leg) for leg in fig.legends]
    out = []
    for owner, leg in legends:
        if not leg.get_visible():
            continue
        box = leg.get_window_extent(renderer).padded(-1.0)
        name = "the figure's legend" if owner is None else f"the legend of {_where(fig, owner)}"
        for ax in fig.axes:
            if not ax.get_visible():
                continue
            hit = _covers_data(ax, box, renderer)
            if hit:
                out.append(f"{name} covers the data of {_where(fig, ax)}: {hit}")
                break
        for t in texts:
            if _in_legend(t, leg):
                continue
            if Bbox.intersection(t.get_window_extent(renderer), box) is not None:
                out.append(f"{name} covers the text {t.get_text()!r}")
                break
    return out


def _in_legend(t: Text, leg: Legend) -> bool:
    return t in leg.get_texts() or t is leg.get_title()


def figure_problems(
    fig: Figure, *, width_in: float = BOOK_WIDTH_IN, min_pt: float = MIN_FONT_PT
) -> list[str]:
    """What would make ``fig`` hard to read in the book's column; empty when nothing does.

    The figure is drawn once and three things are checked:

    * **text size**: every drawn text (tick labels, axis labels, titles,
      legends, annotations) is at least ``min_pt`` at the size the book shows
      it. The book shows a figure at its tight bounding box (the notebook's
      inline backend crops to it) and at ``dpi`` pixels per inch, scaled down
      to the column of ``width_in`` inches (96 CSS pixels each) when wider, so
      a text of ``s`` pt is shown at ``s * min(dpi / 96, width_in / width)`` pt;
    * **axis labels**: every x or y axis that shows tick labels has a label
      that names its unit in square brackets (``[m]``, ``[rad/s]``, ``[%]``;
      ``[–]`` for a pure number); an axis whose tick labels are hidden (a
      shared axis of a grid) needs none;
    * **legends**: no legend covers a drawn line, point, patch or image of any
      axes, nor an axis label, tick label or title.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure, as it is about to be shown.
    width_in : float, optional
        Width of the column the figure is shown in [in] (default
        :data:`BOOK_WIDTH_IN`).
    min_pt : float, optional
        Smallest font size allowed as shown [pt] (default :data:`MIN_FONT_PT`).

    Returns
    -------
    list of str
        One sentence per problem.
    """
    renderer = _renderer(fig)
    drawn = _drawn_texts(fig, renderer)
    pad = float(mpl.rcParams["savefig.pad_inches"])
    shown = fig.get_tightbbox(renderer).width + 2 * pad
    scale = min(fig.dpi / 96.0, width_in / shown)
    out = []
    small = sorted({size for _, size in drawn if size * scale < min_pt - 1e-9})
    if small:
        examples = [t.get_text() for t, size in drawn if size == small[0] and t is not None][:3]
        out.append(
            f"text of {small[0]:g} pt is shown at {small[0] * scale:.1f} pt (less than {min_pt:g}):"
            f" the figure is {shown:.1f} in wide in a column of {width_in:g} in; e.g. {examples}"
        )
    out += _label_problems(fig)
    texts = [t for t, _ in drawn if t is not None]
    out += _legend_problems(fig, renderer, texts)
    return out


def check_figure(
    fig: Figure, *, width_in: float = BOOK_WIDTH_IN, min_pt: float = MIN_FONT_PT
) -> None:
    """Raise unless ``fig`` is readable in the book's column (:func:`figure_problems`).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to check.
    width_in : float, optional
        Width of the column [in] (default :data:`BOOK_WIDTH_IN`).
    min_pt : float, optional
        Smallest font size allowed as shown [pt] (default :data:`MIN_FONT_PT`).

    Raises
    ------
    FigureCheckError
        With every problem found, one per line.
    """
    problems = figure_problems(fig, width_in=width_in, min_pt=min_pt)
    if problems:
        raise FigureCheckError(
            "this figure would be hard to read in the book:\n  " + "\n  ".join(problems)
        )


_SHOW = {"original": None}


def _checked_show(*args, **kwargs):
    """``pyplot.show`` that first checks every open figure (installed by :func:`use_book_style`)."""
    failed = []
    for num in plt.get_fignums():
        fig = plt.figure(num)
        try:
            check_figure(fig)
        except FigureCheckError as err:
            failed.append(str(err))
            plt.close(fig)
    if failed:
        raise FigureCheckError("\n".join(failed))
    return _SHOW["original"](*args, **kwargs)


def use_book_style(*, check: bool = True) -> None:
    """Give the following figures the book's style, and check each one when it is shown.

    Sets :data:`BOOK_STYLE` in ``matplotlib.rcParams`` and, with ``check``,
    replaces ``matplotlib.pyplot.show`` by a version that runs
    :func:`check_figure` on every open figure first: a chapter that shows an
    unreadable figure (text too small for the book's column, an axis without
    a unit, a legend over the data) fails where it shows it, in the notebook
    and in the book's build. Calling it again does not wrap ``show`` twice.

    Parameters
    ----------
    check : bool, optional
        Install the check on ``pyplot.show`` (default ``True``); ``False``
        removes it.

    Returns
    -------
    None
    """
    mpl.rcParams.update(BOOK_STYLE)
    if check and _SHOW["original"] is None:
        _SHOW["original"] = plt.show
        plt.show = _checked_show
    elif not check and _SHOW["original"] is not None:
        plt.show = _SHOW["original"]
        _SHOW["original"] = None


def legend_outside(ax: Axes, side: str = "right", **kwargs) -> Legend:
    """Move the legend of ``ax`` (or make one) next to the axes, off the data.

    The legend is placed beyond the axes' decorations on that side (tick
    labels, axis label, title, a twin axis), at a distance in inches, so it
    stays clear of them when the layout moves the axes later.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes whose lines are in the legend (with those of its twin axes,
        if any).
    side : {"right", "below", "above"}, optional
        Where: to the right of the axes, under its x label, or above its title.
    **kwargs
        Passed to :meth:`matplotlib.axes.Axes.legend` (e.g. ``ncol``).

    Returns
    -------
    matplotlib.legend.Legend
        The new legend.

    Raises
    ------
    ValueError
        If ``side`` is not one of the three.
    """
    if side not in ("right", "below", "above"):
        raise ValueError(f"side must be 'right', 'below' or 'above', got {side!r}")
    fig = ax.figure
    twins = [a for a in fig.axes if a is not ax and a.bbox.bounds == ax.bbox.bounds]
    handles, labels = [], []
    for a in [ax, *twins]:
        if a.get_legend() is not None:
            a.get_legend().remove()
        h, lab = a.get_legend_handles_labels()
        handles += h
        labels += lab
    renderer = _renderer(fig)
    tight = Bbox.union([a.get_tightbbox(renderer) for a in [ax, *twins]])
    box, gap = ax.get_window_extent(renderer), 4.0  # pixels
    if side == "right":
        anchor, loc, shift = (1.0, 1.0), "upper left", ((tight.x1 - box.x1 + gap), 0.0)
    elif side == "below":
        anchor, loc, shift = (0.5, 0.0), "upper center", (0.0, -(box.y0 - tight.y0 + gap))
    else:
        anchor, loc, shift = (0.5, 1.0), "lower center", (0.0, tight.y1 - box.y1 + gap)
    offset = ScaledTranslation(shift[0] / fig.dpi, shift[1] / fig.dpi, fig.dpi_scale_trans)
    kw = dict(loc=loc, bbox_to_anchor=anchor, bbox_transform=ax.transAxes + offset)
    kw["borderaxespad"] = 0.0
    kw.update(kwargs)
    return ax.legend(handles, labels, **kw)
