"""The book's figures: their style and size, checks that a reader can read them, and an
animation player that needs no network.

:func:`use_book_style` gives a chapter's figures the book's size and type and
checks each one when it is shown (:func:`check_figure`: text large enough at
the book's column width, axes labelled with their units, legends off the
data); :func:`legend_outside` puts a legend beside the axes; and
:func:`offline_jshtml` makes an animation of :func:`asap.plots.animate` play in
a book read without a network. The figures of a rod or a run themselves are
:mod:`asap.plots`.
"""

from __future__ import annotations

import re

import matplotlib as mpl
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation
from matplotlib.axes import Axes
from matplotlib.cbook import STEP_LOOKUP_MAP
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.text import Text
from matplotlib.transforms import Bbox, ScaledTranslation

from asap.plots import FIGURE_WIDTH_IN

__all__ = [
    "BOOK_STYLE",
    "BOOK_WIDTH_IN",
    "FIGURE_WIDTH_IN",
    "MIN_FONT_PT",
    "FigureCheckError",
    "check_figure",
    "figure_problems",
    "legend_outside",
    "offline_jshtml",
    "use_book_style",
]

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
#: 7.04 in at the 96 CSS pixels per inch of a browser (``tests/book/test_book_render.py`` measures it).
BOOK_WIDTH_IN = 7.0
# FIGURE_WIDTH_IN, the width to draw a figure at, is asap.plots' default width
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

# an axis label names its unit in square brackets, ``[m]``, ``[rad/s]``, ``[%]`` (``[–]``: none)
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
