"""The controller with sliders: one closed-loop run per choice of the controls, and its figure.

Chapter 8 of the book and the stand-alone app ``app/sliders.ipynb`` (served
with ``voila app/sliders.ipynb``) share this module. Every change of a control
builds a new :class:`asap.ShapeController` from the straight rest shape (its
J_sg of eq. (9)) and runs it, with :func:`asap.simulate`, on a new simulated
:class:`asap.ARAPRod` started from the straight shape. Two grasps are offered:

* ``"ends"``: position grippers at the two end nodes, law (11);
* ``"pose"``: nodes 0 and 1 anchored, a pose gripper on nodes n-2 and n-1,
  law (13) with J_gp of eq. (12).

The simulated robot has limits (:data:`LOOP`), so that every run ends, and
ends soon, whatever the sliders ask for. :func:`run` and :func:`draw` need
matplotlib (``pip install asap[plots]``); :class:`Sliders` also needs
ipywidgets. ``import asap`` imports neither.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, NullLocator
from numpy.typing import ArrayLike

from asap import plots
from asap.control import ShapeController
from asap.geometry import straight_rod
from asap.loop import LoopSettings, Record, simulate
from asap.plants import ARAPRod
from asap.rig import Rig

__all__ = [
    "FIGSIZE",
    "GRASPS",
    "LENGTH",
    "LOOP",
    "NODES",
    "TARGETS",
    "Sliders",
    "draw",
    "node_at_same_place",
    "outcome",
    "png",
    "run",
]

#: rest length of the rod [m]
LENGTH = 1.0

#: the simulated robot's limits: a 0.2 s control step and at most 100 steps
#: (20 s), a stop at ``||e_s|| <= 1 mm``, at most 0.5 m/s per gripper and
#: 1 rad/s for the pose gripper, and never more than 2 % of stretch
LOOP = LoopSettings(dt=0.2, steps=100, tol=1e-3, max_speed=0.5, max_rate=1.0, max_strain=0.02)

#: the default servoed nodes (0-based) of a rod of 60 nodes ...
NODES = (19, 40)
#: ... and their targets [m]
TARGETS = ((0.22, 0.195), (0.542, 0.287))

#: size of the figure of :func:`draw` [in]: saved at 100 dpi and uncropped (:func:`png`), it is
#: 680 pixels wide, the width of the book's column (:data:`asap.plots.FIGURE_WIDTH_IN`)
FIGSIZE = (plots.FIGURE_WIDTH_IN, 3.0)
#: font sizes of that figure [pt]: at least :data:`asapbook.figures.MIN_FONT_PT` as the book shows it
_TEXT = dict(title=9.5, label=10.0, ticks=9.5)

#: the grasps a reader can choose, and how the controls name them
GRASPS = {
    "ends": "two end grippers, law (11)",
    "pose": "anchored end + pose gripper, law (13)",
}


def _grasp(grippers: str) -> str:
    if not isinstance(grippers, str) or grippers not in GRASPS:
        raise ValueError(f"grippers must be one of {sorted(GRASPS)}, got {grippers!r}")
    return grippers


def run(
    n: int,
    gain: float,
    grippers: str,
    servoed: Sequence[int],
    targets: ArrayLike,
    *,
    length: float = LENGTH,
    loop: LoopSettings = LOOP,
) -> tuple[Record, ShapeController]:
    """The closed loop for one choice of the controls.

    Builds the straight rest shape, the grasp, the offline controller (its
    J_sg of eq. (9); law (11) with two end grippers, law (13) with the pose
    gripper) and a simulated ARAP rod, and runs :func:`asap.simulate` from
    the rest shape.

    Parameters
    ----------
    n : int
        Number of nodes of the rod (at least 6, so that two nodes are free
        between the anchored and the gripped ones).
    gain : float
        The gain k_g of law (11) or k_p of law (13) [1/s], positive.
    grippers : str
        ``"ends"``: position grippers at nodes 0 and n-1, law (11);
        ``"pose"``: nodes 0 and 1 anchored, a pose gripper on nodes n-2 and
        n-1, law (13).
    servoed : sequence of int
        The servoed nodes (0-based).
    targets : array_like
        ``(len(servoed), 2)`` their targets [m].
    length : float, optional
        Rest length of the rod [m] (default :data:`LENGTH`).
    loop : LoopSettings, optional
        Step, budget, tolerance and limits of the robot (default :data:`LOOP`).

    Returns
    -------
    record : Record
        What the run produced.
    controller : ShapeController
        The controller that drove it.

    Raises
    ------
    ValueError
        If ``grippers`` is not ``"ends"`` or ``"pose"``, ``n`` is too small,
        or the controller rejects the set-up (e.g. the same node servoed
        twice, a servoed node that is gripped or anchored, or ``targets`` of
        the wrong shape).
    """
    grippers = _grasp(grippers)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 6:
        raise ValueError(f"n must be an integer of at least 6 nodes, got {n!r}")
    rest = straight_rod(int(n), length)
    rig = Rig.both_ends(int(n)) if grippers == "ends" else Rig.clamped(int(n))
    ctrl = ShapeController(rest, servoed, rig, gain=gain)
    return simulate(ctrl, ARAPRod(rest, rig), targets, loop), ctrl


def outcome(record: Record) -> str:
    """How a run ended, in words: converged, stopped at the stretch limit, or out of steps.

    Parameters
    ----------
    record : Record
        A run of :func:`run` (or of :func:`asap.simulate`).

    Returns
    -------
    str
        For example ``"converged after 7.4 s"``.

    Raises
    ------
    ValueError
        If ``record`` is not a :class:`asap.Record`.
    """
    if not isinstance(record, Record):
        raise ValueError(f"record must be an asap.Record, got {type(record).__name__}")
    settings = record.settings
    if record.converged:
        return f"converged after {record.t[-1]:.1f} s"
    if record.steps < settings.steps:  # the robot stopped: any motion would over-stretch
        return f"stopped after {record.t[-1]:.1f} s at the stretch limit"
    return f"not converged in {settings.steps * settings.dt:.0f} s"


def draw(record: Record, controller: ShapeController, fig: Figure | None = None) -> Figure:
    """The figure of one run: the final shape with its targets, and each servoed node's error.

    On the left the rod at the start (grey) and at the end, with its grippers,
    servoed nodes and targets, and a dotted red line from each servoed node to
    its target (what is left of the error); on the right ``error_l`` of
    eq. (17) of each servoed node over time, on a logarithmic axis, with the
    tolerance. By default the figure is made without pyplot, so it is never
    shown twice and needs no closing; display it, or turn it into PNG bytes
    with :func:`png`. Its layout is fixed (no second draw) and fills the
    figure, so that saved uncropped at 100 dpi it is as wide as the book's
    column and its text is as large as the book's figures' (9.5 pt and more).

    Parameters
    ----------
    record : Record
        The run (from :func:`run`).
    controller : ShapeController
        The controller that drove it (its law and gain go into the title).
    fig : matplotlib.figure.Figure, optional
        An empty figure to draw into (e.g. one of ``pyplot``, to show it inline);
        default: a new one of :data:`FIGSIZE`.

    Returns
    -------
    matplotlib.figure.Figure
        :data:`FIGSIZE` inches (or the size of ``fig``), two axes.

    Raises
    ------
    ValueError
        If ``record`` is not a :class:`asap.Record`, ``controller`` not a
        :class:`asap.ShapeController`, or ``fig`` not an empty matplotlib figure.
    """
    if not isinstance(controller, ShapeController):
        raise ValueError(
            f"controller must be an asap.ShapeController, got {type(controller).__name__}"
        )
    title = outcome(record)  # also checks the record
    if fig is None:
        fig = Figure(figsize=FIGSIZE, dpi=100)
    elif not isinstance(fig, Figure) or fig.axes:
        raise ValueError("fig must be an empty matplotlib Figure")
    ax, ax_e = fig.subplots(1, 2, gridspec_kw=dict(width_ratios=[1.2, 1]))
    plots.plot_state(ax, record, 0, color="0.8", roles=False)  # the start
    plots.plot_state(ax, record, -1)
    reached = record.shapes[-1][list(controller.servoed)]
    for p, q in zip(reached, np.atleast_2d(record.targets)):  # the residual
        ax.plot([p[0], q[0]], [p[1], q[1]], ":", color="red", lw=1.2)
    ax.grid(alpha=0.3)
    ax.set_title(
        f"{title}\nresidual $\\|e_s\\|$ = {1e3 * record.residual:.1f} mm",
        fontsize=_TEXT["title"],
    )
    plots.plot_error(ax_e, record, per_point=True, log=True)
    # fewer ticks and plain tick labels: a faster redraw
    ax_e.yaxis.set_minor_locator(NullLocator())
    ax_e.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    k = float(np.asarray(controller.gain)[0, 0])
    ax_e.set_title(
        f"law ({controller.law}), n = {len(record.shapes[0])}, k = {k:.2g}",
        fontsize=_TEXT["title"],
    )
    for a in (ax, ax_e):  # the sizes do not depend on the caller's rcParams
        a.tick_params(labelsize=_TEXT["ticks"])
        a.xaxis.label.set_fontsize(_TEXT["label"])
        a.yaxis.label.set_fontsize(_TEXT["label"])
    # a fixed layout: faster than tight_layout
    fig.subplots_adjust(left=0.1, right=0.985, bottom=0.16, top=0.85, wspace=0.38)
    return fig


def png(fig: Figure, dpi: float = 100.0) -> bytes:
    """The figure as PNG bytes, drawn once (no "tight" bounding box, so no second draw).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (e.g. from :func:`draw`).
    dpi : float, optional
        Pixels per inch (default 100: the figure of :func:`draw` is 680 x 300 pixels).

    Returns
    -------
    bytes
        The PNG file.

    Raises
    ------
    ValueError
        If ``fig`` is not a matplotlib figure or ``dpi`` is not positive.
    """
    if not isinstance(fig, Figure):
        raise ValueError(f"fig must be a matplotlib Figure, got {type(fig).__name__}")
    if not np.isfinite(dpi) or dpi <= 0:
        raise ValueError(f"dpi must be a positive number, got {dpi!r}")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def node_at_same_place(node: int, n_old: int, n_new: int) -> int:
    """The node of a rod of ``n_new`` nodes at the place of ``node`` on a rod of ``n_old`` nodes.

    The place along the rod is kept (rounded to the nearest node) and kept
    off the first two and the last two nodes, which the grasps of this
    module hold: the result lies in ``[2, n_new - 3]``.

    Parameters
    ----------
    node : int
        A node of the old rod (0-based).
    n_old, n_new : int
        The numbers of nodes of the old and the new rod (at least 6).

    Returns
    -------
    int
        The node of the new rod.

    Raises
    ------
    ValueError
        If a rod has fewer than 6 nodes or ``node`` is not a node of the old rod.
    """
    for name, value in (("n_old", n_old), ("n_new", n_new)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 6:
            raise ValueError(f"{name} must be an integer of at least 6 nodes, got {value!r}")
    if isinstance(node, bool) or not isinstance(node, (int, np.integer)) or not 0 <= node < n_old:
        raise ValueError(f"node must be a node of the old rod, in [0, {n_old - 1}], got {node!r}")
    place = node / (n_old - 1)
    return int(np.clip(round(place * (n_new - 1)), 2, n_new - 3))


class Sliders:
    """The controls of chapter 8 and the plot they drive: each change reruns :func:`run`.

    A toggle chooses the grasp (:data:`GRASPS`); sliders set the number of
    nodes ``n`` (12 to 80), the gain ``k`` (0.2 to 4 1/s), the two servoed
    nodes and their targets [m]. Sliders act when released. When ``n``
    changes, the servoed nodes keep their places along the rod
    (:func:`node_at_same_place`) and the loop runs once. With the pose
    gripper only the second node is servoed, and the first node's controls
    are greyed out. A set-up the controller does not accept (the same node
    twice) is reported in words instead of a plot.

    Display the object (or :attr:`widget`) in a notebook; the default run is
    drawn when it is made.

    Parameters
    ----------
    n : int, optional
        Number of nodes at the start (default 60).
    gain : float, optional
        Gain at the start [1/s] (default 1).
    grippers : str, optional
        The grasp at the start, a key of :data:`GRASPS` (default ``"ends"``).
    nodes : (int, int), optional
        The servoed nodes at the start (default :data:`NODES`).
    targets : array_like, optional
        ``(2, 2)`` their targets [m] (default :data:`TARGETS`).
    loop : LoopSettings, optional
        The robot's limits (default :data:`LOOP`).

    Attributes
    ----------
    n, gain : ipywidgets.IntSlider, ipywidgets.FloatSlider
        The number of nodes and the gain.
    grippers : ipywidgets.ToggleButtons
        The grasp.
    nodes, x, y : list of ipywidgets.IntSlider or ipywidgets.FloatSlider
        The two servoed nodes and the coordinates of their targets [m].
    output : ipywidgets.Output
        Where the plot (or the message) is drawn.
    widget : ipywidgets.VBox
        The controls and the plot, to display.
    record : Record or None
        The last run (None if the last set-up was rejected).
    controller : ShapeController or None
        Its controller.
    message : str
        Why the last set-up was rejected ("" if it was not).
    updates : int
        How many times the loop was run.

    Raises
    ------
    ValueError
        If ``grippers`` is not a key of :data:`GRASPS`, ``nodes`` or
        ``targets`` do not hold two nodes and two points, or a start value
        lies outside its slider's range.
    ImportError
        If ipywidgets is not installed.
    """

    def __init__(
        self,
        n: int = 60,
        gain: float = 1.0,
        grippers: str = "ends",
        nodes: Sequence[int] = NODES,
        targets: ArrayLike = TARGETS,
        *,
        loop: LoopSettings = LOOP,
    ) -> None:
        try:
            import ipywidgets as widgets
        except ImportError as exc:  # pragma: no cover - ipywidgets is in requirements.txt
            raise ImportError(
                "asapbook.explore.Sliders needs ipywidgets: pip install ipywidgets"
            ) from exc
        grippers = _grasp(grippers)
        nodes = list(nodes)
        targets = np.asarray(targets, dtype=float)
        if len(nodes) != 2 or targets.shape != (2, 2):
            raise ValueError(
                f"nodes and targets must hold two nodes and two (x, y) points, got {nodes!r} "
                f"and an array of shape {targets.shape}"
            )
        ranges = {
            "n": (n, 12, 80),
            "gain": (gain, 0.2, 4.0),
            **{f"nodes[{j}]": (nodes[j], 2, n - 3) for j in (0, 1)},
            **{f"targets[{j}][0]": (targets[j, 0], -0.3, 1.3) for j in (0, 1)},
            **{f"targets[{j}][1]": (targets[j, 1], -0.6, 0.6) for j in (0, 1)},
        }
        for name, (value, lo, hi) in ranges.items():
            if not lo <= value <= hi:
                raise ValueError(f"{name} must lie in [{lo}, {hi}], got {value!r}")
        self.loop = loop

        def slider(kind, value, lo, hi, label, **kw):
            return kind(
                value,
                min=lo,
                max=hi,
                description=label,
                continuous_update=False,
                style={"description_width": "80px"},
                layout=widgets.Layout(width="290px"),
                **kw,
            )

        self.n = slider(widgets.IntSlider, n, 12, 80, "n")
        self.gain = slider(widgets.FloatSlider, gain, 0.2, 4.0, "gain k", step=0.1)
        self.nodes = [
            slider(widgets.IntSlider, nodes[j], 2, n - 3, f"node {j + 1}") for j in (0, 1)
        ]
        self.x = [
            slider(widgets.FloatSlider, targets[j, 0], -0.3, 1.3, f"target x{j + 1}", step=0.01)
            for j in (0, 1)
        ]
        self.y = [
            slider(widgets.FloatSlider, targets[j, 1], -0.6, 0.6, f"target y{j + 1}", step=0.01)
            for j in (0, 1)
        ]
        self.grippers = widgets.ToggleButtons(
            options=[(label, key) for key, label in GRASPS.items()],
            value=grippers,
            icons=["arrows-alt-h", "anchor"],
            description="grippers",
            style={"button_width": "auto"},
        )
        self.output = widgets.Output()
        controls = widgets.VBox(
            [
                self.grippers,
                widgets.HBox([self.n, self.gain]),
                widgets.HBox(
                    [
                        widgets.VBox([self.nodes[0], self.x[0], self.y[0]]),
                        widgets.VBox([self.nodes[1], self.x[1], self.y[1]]),
                    ]
                ),
            ]
        )
        self.widget = widgets.VBox([controls, self.output])
        self.record: Record | None = None
        self.controller: ShapeController | None = None
        self.message = ""
        self.updates = 0
        self._paused = False  # True while a change of n moves the node sliders along

        self.n.observe(self._follow_n, names="value")
        self.grippers.observe(self._follow_grippers, names="value")
        for w in (self.gain, *self.nodes, *self.x, *self.y):
            w.observe(self._changed, names="value")
        self._grey_out()
        self.update()

    def values(self) -> dict[str, Any]:
        """The arguments of :func:`run` that the controls set now.

        Returns
        -------
        dict
            ``n``, ``gain``, ``grippers``, ``servoed`` and ``targets``
            (with the pose gripper only the second node and its target).
        """
        servoed = [w.value for w in self.nodes]
        targets = [[self.x[j].value, self.y[j].value] for j in (0, 1)]
        if self.grippers.value == "pose":
            servoed, targets = servoed[1:], targets[1:]
        return dict(
            n=self.n.value,
            gain=self.gain.value,
            grippers=self.grippers.value,
            servoed=servoed,
            targets=targets,
        )

    def update(self) -> Record | None:
        """Rerun the closed loop for the controls' values and redraw the plot.

        Returns
        -------
        Record or None
            The run, or None if the controller rejected the set-up (then
            :attr:`message` says why and the plot area shows it).
        """
        self.updates += 1
        from IPython.display import Image, clear_output, display

        try:
            record, ctrl = run(**self.values(), loop=self.loop)
        except ValueError as err:
            self.record, self.controller, self.message = None, None, str(err)
            with self.output:
                clear_output(wait=True)
                print(f"This set-up is not possible: {err}.")
            return None
        self.record, self.controller, self.message = record, ctrl, ""
        image = png(draw(record, ctrl))
        with self.output:
            clear_output(wait=True)
            display(Image(data=image, format="png"))
        return record

    def _changed(self, change) -> None:
        if not self._paused:
            self.update()

    def _follow_n(self, change) -> None:
        # keep the servoed nodes at their places along the rod, then run once
        self._paused = True
        try:
            for w in self.nodes:
                node = node_at_same_place(w.value, change.old, change.new)
                w.max = change.new - 3
                w.value = node
        finally:
            self._paused = False
        self.update()

    def _follow_grippers(self, change) -> None:
        self._grey_out()
        self.update()

    def _grey_out(self) -> None:
        for w in (self.nodes[0], self.x[0], self.y[0]):
            w.disabled = self.grippers.value == "pose"

    def _ipython_display_(self) -> None:
        from IPython.display import display

        display(self.widget)
