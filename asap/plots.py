"""Figures of a rod and of a run: shapes, errors, gripper velocities and an animation, in
the style of the paper's Fig. 3 (Sect. V-A) and Figs 5-10 (Sect. V-B).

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

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ._checks import as_points
from .geometry import points_at
from .loop.record import Record, StagedRecord, concat_records

#: Width to draw a figure at [in], the default width of :func:`plot_snapshots`. With the
#: 0.1 in margins of a tight bounding box it fills the book's 7 in content column.
FIGURE_WIDTH_IN = 6.8

SERVOED = dict(marker="o", ls="none", color="tab:green", ms=5, zorder=4)
TARGET = dict(marker="o", ls="none", mfc="none", mec="red", mew=1.3, ms=8, zorder=5)
GRIPPED = dict(marker="o", ls="none", mfc="none", mec="black", mew=1.5, ms=14, zorder=3)
ANCHORED = dict(marker="s", ls="none", color="black", ms=6, zorder=3)

__all__ = [
    "FIGURE_WIDTH_IN",
    "StagedRecord",
    "animate",
    "concat_records",
    "plot_error",
    "plot_shape",
    "plot_snapshots",
    "plot_state",
    "plot_velocities",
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
