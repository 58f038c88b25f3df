"""MuJoCo's rod in space as a plant: a discrete elastic rod in 3-D, settled quasi-statically.

The 3-D counterpart of :class:`asap.plants.MujocoRod`, to close the loop of
laws (11) and (13) in space (:class:`asap.space.ShapeController3D`) on a rod that
none of the package's own code computes. The plant is no equation of the
paper: it is the rod the paper's assumptions describe (Sect. II: the shape
"always remains stable (i.e., in quasi-static equilibrium)", with constant
external forces on the nodes that are not gripped, "zero, or equal to the
gravity force", the premise of eqs. (7)-(9)), made of MuJoCo's elastic rod. It
needs the optional dependency ``mujoco`` (``pip install asap[mujoco]``);
``import asap.space`` does not import this module.

The model is the planar plant's, lifted to space (:attr:`MujocoRod3D.xml` is
the MJCF it compiles):

* one body per node, at the rest position: the ``(n, 3)`` rest shape is
  MuJoCo's reference configuration ``qpos0``, so a curved rest (a helix arc) is
  stress free. A free node's body has three slide joints, x, y and z (the
  layout MuJoCo's Newton solver assembles as 3 x 3 vertex blocks); a
  constrained node's body (held or anchored) is a mocap body whose position is
  set from the constrained positions;
* a ``<flex dim="1">`` over these bodies with ``<elasticity young="E"
  poisson="nu">`` and a circular section of radius ``r``: bending with
  ``E = EI / (pi r^4 / 4)`` exactly as the planar plant (MuJoCo's
  ``EI / (l_0 + l_1) |kappa b - kappa b_0|^2`` per interior node, with the
  rest curvature ``kappa b_0`` kept in the edges' material frames), and
  torsion ``GJ / (l_0 + l_1) (twist - rest twist)^2`` with the shear modulus
  ``G = E / (2 (1 + nu))`` and the section's torsional constant
  ``J = pi r^4 / 2``, so ``GJ = EI / (1 + nu)``: ``GJ = EI`` for the default
  ``poisson = 0`` (the planar plant's value, where twist plays no part);
* per-edge twist bodies with one hinge joint each, named as ``<flexcomp>``
  names them (``rod_twist_0`` ... ``rod_twist``): the angle of edge ``e``'s
  material frame about its tangent, relative to a reference frame MuJoCo
  carries along in time (parallel transport, kept in ``mjData.plastic``);
* one spatial tendon per edge with stiffness ``EA / l`` and spring length
  ``l``: the stretching energy ``1/2 EA (|e| - l)^2 / l`` (MuJoCo's rod
  elasticity has none);
* ``<option integrator="discrete" solver="Newton" timestep="1">``, MuJoCo's
  gravity and contacts off;
* optionally the rod's weight, ``weight`` [N/m] per unit rest length along
  ``-z``, as constant nodal loads ``weight * lbar_i`` on the free nodes
  (``lbar_i`` the node's Voronoi length; a constrained node's share goes to
  whatever holds it), as :class:`asap.ElasticRod` lumps it in the plane. Not
  MuJoCo's gravity: the vertex masses are the settle's regularisation, not the
  rod's mass.

**The spin about a gripper's axis.** A pose gripper in space holds two
consecutive nodes, and its spin about the line through them moves neither:
placing the positions of the nodes, as :meth:`MujocoRod3D.equilibrium` does,
does not hold it. The twist joint of the gripped edge is then free, and the rod
turns about the gripper's axis at no cost to the gripper: a curved rod held by
one pose gripper and nothing else swings about that axis, and a straight rod
gripped at both ends cannot be twisted by its grippers. With
``hold_twist=True`` the material frame of every edge whose two nodes are both
constrained is held as well: its twist joint gets an armature so large that
MuJoCo's step does not move it (so the other joints take the step of the rod
with that angle fixed), and its angle is set back after every step. The angle
held is the edge's spin ``spin`` [rad] (0 unless given to
:meth:`MujocoRod3D.equilibrium`) relative to MuJoCo's reference frame, which
MuJoCo carries from step to step by the smallest rotation that turns the
old tangent into the new one. That is the frame of a gripper whose angular
velocity has no component along its axis (the twist that law (13) commands:
:mod:`asap.space.control`): a rotation about an axis orthogonal to the old
tangent that turns it into the new one is that smallest rotation. A gripper
that also spins about its axis passes its accumulated spin.

Settling, as the planar plant's. The velocities are set to zero before each
``mj_step``, so the implicit ``discrete`` step solves ``(M / h^2 + K) dq = f``:
a regularised Newton step on the rod's energy. The regularisation ``M / h^2`` of
a free node is ``regularization`` [N/m] plus ``lbar T^2 / (4 EI)`` (``T`` the
larger tension of its edges: the geometric stiffness that MuJoCo's ``K`` lacks,
see :class:`asap.plants.MujocoRod`), refreshed as vertex masses when it changes
by more than a factor of two. A settle starts from the current shape moved by
the 3-D ASAP model's linear response to the motion of the constrained nodes
(the equilibrium behind eq. (9), :mod:`asap.space.model`; with the model's
twist term, so that a curved rod's folds are pinned, and a vanishing
regularisation, so that a grasp that leaves a rotation free still has one) and
stops when, in the last step, no node moved more than ``tol`` [m] and no
free edge's material frame turned by more than ``tol / L`` (``L`` the rest
length: the angle that moves a point at the rod's length by ``tol``; a straight
rod's twist does not show in its nodes, and MuJoCo's first step leaves it a
little short of its equilibrium). It is converged if, besides, the largest net
force on a free node (MuJoCo's elastic forces plus the weight) is at most
``force_tol`` and no edge collapsed: the planar plant's test, with the same
constants (``FORCE_MARGIN``, ``ROUNDOFF``, ``COLLAPSED``). MuJoCo's warnings of an unstable simulation (after which it
silently resets the state to ``qpos0``) raise :class:`asap.PlantError`.

What is taken from the planar module and what is not. Its constants and its
small module-level helpers (``_num``, ``_step_count``, ``_optional_positive``)
are imported. Its methods are not: they belong to a class built on the planar
plant base (``(n, 2)`` shapes, two slides per node, lengths by ``np.hypot``),
and its force evaluation in a second ``MjData`` starts from that data's own
reference frames, which is right in the plane (frames carried within the plane
all agree) but not in space, where the frames of the settled rod must be
copied first (``MujocoRod3D._forces``). The planar plant's cached MuJoCo
Jacobian warm start, its equilibrium Jacobian and its saddle test are not
carried over: a straight rod pushed end to end stays on its saddle here too,
and nothing tells it.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray

from .._checks import (
    Checked,
    Fixed,
    as_finite_number,
    as_flag,
    as_nodes,
    as_positive,
    frozen,
    keeps_read_only,
)
from ..plants.base import PlantError
from ..plants.stiffness import EA as _EA
from ..plants.stiffness import EI as _EI
from .model import ASAPModel3D, _as_points3, _as_rest3

__all__ = ["HOLD_ARMATURE", "MujocoRod3D"]

_INSTALL = (
    "asap.space.MujocoRod3D needs MuJoCo, which is not installed: pip install asap[mujoco] "
    "(or pip install mujoco)"
)

try:
    import mujoco

    from ..plants.mujoco_rod import (
        _EPS,
        COLLAPSED,
        FORCE_MARGIN,
        ROUNDOFF,
        _num,
        _optional_positive,
        _step_count,
    )
except ImportError as exc:
    raise ImportError(_INSTALL) from exc

#: A held twist joint's armature is this many times the stiffest torsional and bending
#: coupling of one edge, ``(GJ + EI) / l_min`` [N m / rad]: MuJoCo's step then moves the
#: joint by this fraction of what it would move it free, and the other joints take the
#: step of the rod with that angle fixed (the angle is also set back after every step).
HOLD_ARMATURE = 1e10

#: The 3-D ASAP model's twist weight used for the warm start (pins a curved rod's folds).
_WARM_TWIST = 1.0


def _dofs3(nodes: Sequence[int] | NDArray[np.int_]) -> NDArray[np.int_]:
    idx = np.asarray(list(nodes), dtype=int)
    return (3 * idx[:, None] + np.arange(3)).ravel()


def _as_poisson(value: Any, name: str) -> float:
    nu = as_finite_number(value, name)
    if not 0.0 <= nu <= 0.5:
        raise ValueError(
            f"{name} is Poisson's ratio of the rod's material, in [0, 0.5] (it sets the torsional "
            f"stiffness GJ = EI / (1 + poisson)), got {value!r}"
        )
    return nu


@keeps_read_only
class MujocoRod3D:
    """MuJoCo's discrete elastic rod in space (bending and twist by flex elasticity, stretching
    by tendons), settled quasi-statically: a plant for laws (11) and (13) in 3-D.

    The plant the paper's assumptions describe (Sect. II, eqs. (7)-(9): a rod
    in quasi-static equilibrium under its grippers and constant loads), not an
    equation of the paper; see the module docstring for the MJCF model, the
    settle and what is shared with :class:`asap.plants.MujocoRod`, whose API
    and meaning of ``EI`` and ``EA`` it follows with ``(n, 3)`` shapes.
    ``steps`` and ``settle_time`` (seconds) give the cost of the last
    :meth:`equilibrium`; ``converged``, ``residual`` [N] and ``last_move`` [m]
    its outcome.

    Converged means in equilibrium: the last step moved no node by more than
    ``tol`` and turned no free edge's material frame by more than ``tol / L``
    (``last_move`` is the larger of the two, the angle times ``L``) *and* the
    largest net force on a free node (``residual``) is at most ``force_tol``
    (by default ``FORCE_MARGIN tol (EI / L**3 + T / L)``, ``L`` the rest length
    and ``T`` the largest edge tension; never below the round-off of MuJoCo's
    forces) *and* no edge has collapsed (shorter than ``COLLAPSED`` of its rest
    length).

    **Limitation: the spin about a pose gripper's axis.** The constrained nodes
    are placed by their positions only, so a pose gripper (two consecutive
    nodes) does not hold the rod's spin about the line through its nodes: with
    ``hold_twist=False`` (the default) the gripped edge's material frame is
    free and the rod may turn about that axis at no cost (a curved rod held by
    one pose gripper alone swings about it; a straight rod cannot be twisted
    by its grippers). ``hold_twist=True`` holds the material frame of every
    edge both of whose nodes are constrained (:attr:`held_edges`), at the spin
    given to :meth:`equilibrium` (0 by default) relative to the frame MuJoCo
    carries along without spin, the frame of a gripper that does not spin
    about its own axis (module docstring).

    Parameters
    ----------
    rest : array_like
        ``(n, 3)`` rest shape [m] (stress free; may be curved), ``n >= 3``.
    constrained : sequence of int
        The held and anchored nodes, in the order :meth:`equilibrium` takes
        their positions. At least two at distinct rest positions.
    EI : float, optional
        Bending stiffness [N m^2].
    EA : float, optional
        Stretching stiffness [N].
    radius : float, optional
        Radius of the circular section [m]; only sets Young's modulus
        ``E = EI / (pi r^4 / 4)`` (contacts are off).
    poisson : float, optional
        Poisson's ratio in ``[0, 0.5]``: the torsional stiffness is
        ``GJ = EI / (1 + poisson)`` (MuJoCo's ``G = E / (2 (1 + nu))``,
        ``J = pi r^4 / 2``). The default 0 gives ``GJ = EI``, the planar
        plant's setting.
    weight : float, optional
        The rod's weight per unit rest length [N/m], pulling along ``-z`` (a
        negative value pulls along ``+z``); 0 (the default) is gravity off.
    hold_twist : bool, optional
        Whether the material frame of every edge with both nodes constrained
        (a pose gripper's, a clamp's) is held too (see above).
    tol : float, optional
        A settle ends when no node moved more than this in one step [m] (and no
        edge's material frame turned by more than ``tol / L``).
    max_steps : int, optional
        Step cap of one settle.
    regularization : float, optional
        Base regularising stiffness per node, ``M / h^2`` [N/m].
    timestep : float, optional
        MuJoCo's time step [s] (with the velocities reset every step only
        ``M / h^2`` matters; kept at 1 so the vertex mass is that stiffness).
    strict : bool, optional
        Whether a settle that is not converged raises :class:`asap.PlantError`
        (default), or returns with ``converged`` False.
    force_tol : float or None, optional
        The largest net force [N] a converged settle may leave on a free node;
        ``None``: ``FORCE_MARGIN tol (EI / L**3 + T / L)`` at the settled shape.

    Raises
    ------
    ValueError
        If the rest shape is not a finite ``(n, 3)`` array of ``n >= 3``
        points with distinct consecutive nodes, a constrained node is invalid
        or repeated, fewer than two constrained nodes at distinct rest
        positions are given, a stiffness, the radius, ``tol``,
        ``regularization``, ``timestep`` or ``force_tol`` is not positive and
        finite, ``poisson`` is outside ``[0, 0.5]``, ``weight`` is not finite,
        ``max_steps`` is not an integer of at least 1, a flag is not a bool,
        ``regularization * timestep**2`` (the vertex mass) is below 1e-12, or
        ``hold_twist`` is True but no edge has both its nodes constrained.
    ImportError
        If MuJoCo is not installed (when this module is imported).

    Notes
    -----
    ``EI``, ``EA``, ``radius``, ``poisson``, ``weight``, ``hold_twist``,
    ``regularization`` and ``timestep`` are compiled into MuJoCo's model:
    assigning them later is refused. ``tol``, ``max_steps``, ``strict`` and
    ``force_tol`` are checked when set and apply from the next settle. Besides
    :attr:`shape`, MuJoCo's state carries the edges' twist angles and
    reference frames from one settle to the next; setting :attr:`shape` moves
    the nodes only.

    Examples
    --------
    >>> import numpy as np
    >>> from asap.space.mujoco_rod_3d import MujocoRod3D
    >>> rest = np.c_[np.linspace(0.0, 0.8, 21), np.zeros(21), np.zeros(21)]
    >>> rod = MujocoRod3D(rest, [0, 1, 20])
    >>> moved = [[0, 0, 0], [0, 0, 0], [-0.05, 0.02, 0.1]]  # the far end, in space
    >>> q = rod.equilibrium(rest[[0, 1, 20]] + moved)
    >>> rod.converged, q.shape
    (True, (21, 3))
    """

    rest = Fixed("MuJoCo's model was built from it")
    free = Fixed("MuJoCo's model was built for these free nodes")
    _constrained = Fixed("MuJoCo's model was built for these constrained nodes")
    EI = Fixed("it is compiled into MuJoCo's model, as Young's modulus of the flex")
    EA = Fixed("it is compiled into MuJoCo's model, as the tendons' stiffness")
    radius = Fixed("it is compiled into MuJoCo's model")
    poisson = Fixed("it is compiled into MuJoCo's model, as the flex's Poisson ratio")
    weight = Fixed("the nodal loads were computed from it")
    hold_twist = Fixed("the held twist joints are compiled into MuJoCo's model")
    regularization = Fixed("it is compiled into MuJoCo's model, as the vertex masses")
    timestep = Fixed("it is compiled into MuJoCo's model")
    tol = Checked(as_positive)
    max_steps = Checked(_step_count)
    strict = Checked(as_flag)
    force_tol = Checked(_optional_positive)

    def __init__(
        self,
        rest: ArrayLike,
        constrained: Sequence[int],
        *,
        EI: float = _EI,
        EA: float = _EA,
        radius: float = 0.005,
        poisson: float = 0.0,
        weight: float = 0.0,
        hold_twist: bool = False,
        tol: float = 1e-6,
        max_steps: int = 5000,
        regularization: float = 1.0,
        timestep: float = 1.0,
        strict: bool = True,
        force_tol: float | None = None,
    ) -> None:
        c = _as_rest3(rest)
        n = len(c)
        cons = as_nodes(constrained, "constrained", n)
        if len({tuple(c[k]) for k in cons}) < 2:
            raise ValueError(
                f"the constrained nodes {cons} do not pin the rod: place at least two nodes at "
                "distinct rest positions (with one, the whole rod turns about it at no cost)"
            )
        self.rest = frozen(c)
        self._constrained = tuple(cons)
        mask = np.ones(n, dtype=bool)
        mask[cons] = False
        self.free = frozen(np.flatnonzero(mask))
        self.EI = as_positive(EI, "EI")
        self.EA = as_positive(EA, "EA")
        self.radius = as_positive(radius, "radius")
        self.poisson = _as_poisson(poisson, "poisson")
        self.weight = as_finite_number(weight, "weight (per unit length, N/m)")
        self.hold_twist = as_flag(hold_twist, "hold_twist")
        self.tol = tol
        self.max_steps = max_steps
        self.strict = as_flag(strict, "strict")
        self.force_tol = force_tol
        self.regularization = as_positive(regularization, "regularization")
        self.timestep = as_positive(timestep, "timestep")
        if self.regularization * self.timestep**2 < 1e-12:
            raise ValueError(
                "regularization * timestep**2 is the vertex mass MuJoCo integrates and must be at "
                f"least 1e-12 kg, got {self.regularization * self.timestep**2:g}"
            )
        both = [e for e in range(n - 1) if not mask[e] and not mask[e + 1]]
        if self.hold_twist and not both:
            raise ValueError(
                "hold_twist=True but no edge has both its nodes constrained: a pose gripper or a "
                "clamp holds two consecutive nodes (i, i + 1), and it is their edge's twist that "
                "is held"
            )
        self._held = tuple(both) if self.hold_twist else ()

        self._l = np.linalg.norm(np.diff(c, axis=0), axis=1)
        lbar = np.zeros(n)
        lbar[:-1] += 0.5 * self._l
        lbar[1:] += 0.5 * self._l
        self._lbar = lbar[self.free]
        self._xml = self._mjcf()
        self._model = mujoco.MjModel.from_xml_string(self._xml)
        self._data = mujoco.MjData(self._model)
        self._probe = mujoco.MjData(self._model)
        m = self._model
        self._free_body = np.array([m.body(f"v{k}").id for k in self.free], dtype=int)
        self._qadr = np.array([m.jnt_qposadr[m.body_jntadr[b]] for b in self._free_body], dtype=int)
        # the x, y and z slides of each free node, in the order of free (their positions in
        # qpos, and their degrees of freedom in the forces)
        self._slides = (self._qadr[:, None] + np.arange(3)).ravel()
        dofadr = np.array([m.jnt_dofadr[m.body_jntadr[b]] for b in self._free_body], dtype=int)
        self._slide_dofs = (dofadr[:, None] + np.arange(3)).ravel()
        self._origin = c[self.free].copy()
        mocap_of_node = {k: int(m.body_mocapid[m.body(f"v{k}").id]) for k in cons}
        self._mocap = np.array([mocap_of_node[k] for k in cons], dtype=int)
        twist = [m.joint(name) for name in self._twist_names()]
        self._twist_qadr = np.array([j.qposadr[0] for j in twist], dtype=int)
        self._held_qadr = self._twist_qadr[list(self._held)]
        self._turning = np.delete(self._twist_qadr, list(self._held))  # the free twist joints
        self._spin = np.zeros(len(self._held))
        self._loads = np.zeros(m.nv)  # the weight, as generalised forces on the z slides
        self._loads[self._slide_dofs[2::3]] = -self.weight * self._lbar
        if not np.all(np.isfinite(self._loads)):
            raise ValueError("weight: the nodal loads overflow")
        self._warnings = [
            mujoco.mjtWarning.mjWARN_BADQACC,
            mujoco.mjtWarning.mjWARN_BADQPOS,
            mujoco.mjtWarning.mjWARN_BADQVEL,
        ]
        self._warm = self._asap_response()
        self._mu = np.zeros(self.free.size)
        self._shape = c.copy()
        self.reset()
        self.steps, self.settle_time, self.last_move = 0, 0.0, 0.0
        self.converged, self.residual = True, 0.0

    def __copy__(self) -> MujocoRod3D:
        """A shallow copy with a simulation of its own (MuJoCo's model and data are copied)."""
        new = type(self).__new__(type(self))
        new.__setstate__(self.__getstate__())
        new._model, new._data, new._probe = copy.deepcopy((self._model, self._data, self._probe))
        return new

    # -- what it is -----------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of nodes."""
        return len(self.rest)

    @property
    def closed(self) -> bool:
        """Always False: MuJoCo gives only open rods the twist joints this model relies on."""
        return False

    @property
    def constrained(self) -> list[int]:
        """The held and anchored nodes, in the order :meth:`equilibrium` takes their positions
        (a new list at every read)."""
        return list(self._constrained)

    @property
    def held_edges(self) -> list[tuple[int, int]]:
        """The edges ``(i, i + 1)`` whose material frame is held (empty unless ``hold_twist``)."""
        return [(e, e + 1) for e in self._held]

    @property
    def spin(self) -> NDArray[np.float64]:
        """The held edges' spins [rad], in the order of :attr:`held_edges` (a copy)."""
        return self._spin.copy()

    @property
    def material_angles(self) -> NDArray[np.float64]:
        """MuJoCo's twist angle of each edge's material frame [rad], ``(n - 1,)`` (a copy):
        relative to the reference frame MuJoCo carries along, at the last settle."""
        return self._data.qpos[self._twist_qadr].copy()

    @property
    def shape(self) -> NDArray[np.float64]:
        """The current shape ``(n, 3)`` [m] (the warm start of the next settle), read-only."""
        view = self._shape.view()
        view.flags.writeable = False
        return view

    @shape.setter
    def shape(self, q: ArrayLike) -> None:
        self._shape = _as_points3(q, "shape", n=self.n)

    @property
    def xml(self) -> str:
        """The MJCF model this plant compiled (a string)."""
        return self._xml

    @property
    def model(self) -> Any:
        """The compiled ``mujoco.MjModel``."""
        return self._model

    def length(self) -> float:
        """Length of the current shape's polyline [m]."""
        return float(np.linalg.norm(np.diff(self._shape, axis=0), axis=1).sum())

    def rest_length(self) -> float:
        """Length of the rest shape's polyline [m]."""
        return float(self._l.sum())

    # -- the model -------------------------------------------------------------------------
    def _twist_names(self) -> list[str]:
        """The twist joints of the edges, in the order of the edges, as ``<flexcomp>`` names them."""
        return [f"rod_twist_{k}" for k in range(self.n - 2)] + ["rod_twist"]

    def _mjcf(self) -> str:
        n, rest = self.n, self.rest
        held = set(self._constrained)
        mass = _num(self.regularization * self.timestep**2)
        inertia = 1e-9  # of the slide bodies' rotation: they have no rotational joint
        bodies = []
        for k, p in enumerate(rest):
            pos = 'pos="{} {} {}"'.format(*(_num(v) for v in p))
            if k in held:
                bodies.append(f'<body name="v{k}" mocap="true" {pos}><site name="s{k}"/></body>')
            else:
                bodies.append(
                    f'<body name="v{k}" {pos}>'
                    f'<inertial pos="0 0 0" mass="{mass}" '
                    f'diaginertia="{inertia} {inertia} {inertia}"/>'
                    f'<joint name="x{k}" type="slide" axis="1 0 0"/>'
                    f'<joint name="y{k}" type="slide" axis="0 1 0"/>'
                    f'<joint name="z{k}" type="slide" axis="0 0 1"/>'
                    f'<site name="s{k}"/></body>'
                )
        gj = self.EI / (1.0 + self.poisson)
        armature = HOLD_ARMATURE * (gj + self.EI) / float(self._l.min())
        for e, name in enumerate(self._twist_names()):
            hold = f' armature="{_num(armature)}"' if e in self._held else ""
            bodies.append(
                f'<body name="{name}"><inertial pos="0 0 0" mass="1e-09" '
                f'diaginertia="2.5e-07 2.5e-07 2.5e-07"/>'
                f'<joint name="{name}" axis="1 0 0"{hold}/></body>'
            )
        tendons = "".join(
            f'<spatial stiffness="{_num(self.EA / l)}" springlength="{_num(l)}">'
            f'<site site="s{k}"/><site site="s{k + 1}"/></spatial>'
            for k, l in enumerate(self._l)
        )
        young = self.EI / (np.pi * self.radius**4 / 4.0)
        names = " ".join(f"v{k}" for k in range(n))
        zeros = " ".join("0 0 0" for _ in range(n))
        elements = " ".join(f"{k} {k + 1}" for k in range(n - 1))
        return (
            '<mujoco model="asap rod in space">\n'
            '  <option timestep="' + _num(self.timestep) + '" gravity="0 0 0" '
            'integrator="discrete" solver="Newton" jacobian="sparse">\n'
            '    <flag contact="disable" gravity="disable" actuation="disable"/>\n'
            "  </option>\n"
            "  <worldbody>\n    " + "\n    ".join(bodies) + "\n  </worldbody>\n"
            "  <tendon>" + tendons + "</tendon>\n"
            "  <deformable>\n"
            f'    <flex name="rod" dim="1" radius="{_num(self.radius)}" body="{names}" '
            f'vertex="{zeros}" element="{elements}">\n'
            '      <contact contype="0" conaffinity="0"/>\n'
            f'      <elasticity young="{_num(young)}" poisson="{_num(self.poisson)}"/>\n'
            "    </flex>\n"
            "  </deformable>\n"
            "</mujoco>\n"
        )

    def _asap_response(self) -> NDArray[np.float64] | None:
        """The warm start's linear map, ``(3 n_free, 3 n_c)``: the 3-D ASAP equilibrium
        ``q_u = -A_uu^-1 A_ug q_g`` (eq. (9)'s), with ``A_uu`` shifted by 1e-10 of its
        largest diagonal entry so that a motion a grasp leaves free is not moved."""
        if not self.free.size:
            return None
        A = ASAPModel3D(self.rest, twist=_WARM_TWIST).A
        u, g = _dofs3(self.free), _dofs3(self._constrained)
        Auu = A[u][:, u]
        shift = 1e-10 * float(np.abs(Auu.diagonal()).max())
        K = (-Auu + shift * sp.identity(u.size, format="csr")).tocsc()
        return spla.splu(K).solve(A[u][:, g].toarray())

    # -- settling --------------------------------------------------------------------------
    def _set_regularization(self, mu: NDArray[np.float64]) -> None:
        """Vertex masses ``mu h^2``, and the constants of ``mujoco.mj_setConst`` that depend on
        them (a free node's body is a child of the world with three slides, so its subtree
        mass and its joints' ``dof_M0`` are its mass; the model has no constraints)."""
        m = self._model
        w = mu * self.timestep**2
        m.body_mass[self._free_body] = w
        m.body_subtreemass[self._free_body] = w
        m.body_subtreemass[0] = m.body_mass.sum()
        m.dof_M0[self._slide_dofs] = np.repeat(w, 3)
        self._mu = mu.copy()

    def _tensions(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.EA * (np.linalg.norm(np.diff(q, axis=0), axis=1) - self._l) / self._l

    def _tension_stiffness(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per free node: ``regularization`` plus ``lbar T^2 / (4 EI)`` for its edges' largest
        tension T (as the planar plant)."""
        t = np.maximum(self._tensions(q), 0.0)
        node = np.zeros(self.n)
        np.maximum(node[:-1], t, out=node[:-1])
        np.maximum(node[1:], t, out=node[1:])
        return self.regularization + self._lbar * node[self.free] ** 2 / (4.0 * self.EI)

    def _warning_count(self) -> int:
        return sum(int(self._data.warning[w].number) for w in self._warnings)

    def _forces(self) -> NDArray[np.float64]:
        """The net generalised forces at MuJoCo's current state: elastic plus the weight.

        Evaluated in a second ``MjData`` with the settled state's reference frames
        (``mjData.plastic``) copied into it: the elastic forces of a rod in space depend on
        them (a fresh copy's frames are those of the rest shape).
        """
        m, d, pr = self._model, self._data, self._probe
        pr.qpos[:] = d.qpos
        pr.qvel[:] = 0.0
        pr.mocap_pos[:] = d.mocap_pos
        pr.plastic[:] = d.plastic
        mujoco.mj_forward(m, pr)
        return pr.qfrc_passive + self._loads

    def _as_spin(self, spin: ArrayLike | None) -> NDArray[np.float64]:
        if spin is None:
            return self._spin
        if not self._held:
            raise ValueError(
                "spin was given, but no edge's twist is held: build the rod with hold_twist=True "
                "(and a pose gripper or clamp, two consecutive constrained nodes)"
            )
        s = np.array(spin, dtype=float).reshape(-1) if np.ndim(spin) <= 1 else None
        if s is None or s.size != len(self._held) or not np.all(np.isfinite(s)):
            raise ValueError(
                f"spin must be {len(self._held)} finite angle(s) [rad], one per held edge "
                f"{self.held_edges}, got {spin!r:.80}"
            )
        return s

    def equilibrium(self, placed: ArrayLike, spin: ArrayLike | None = None) -> NDArray[np.float64]:
        """The ``(n, 3)`` quasi-static shape with the constrained nodes placed (Sect. II).

        Warm-started from the current :attr:`shape` moved by the 3-D ASAP
        model's response to the motion of the constrained nodes; then MuJoCo
        steps with the velocities zeroed before each step until no node moves
        more than ``tol`` (and no edge turns by more than ``tol / L``) in a step
        (module docstring). ``converged`` tells whether the force balance holds
        (eq. (7): the net force on every free node is zero) and no edge
        collapsed.

        Parameters
        ----------
        placed : array_like
            ``(len(constrained), 3)`` positions [m], in the order of ``constrained``.
        spin : array_like, optional
            With ``hold_twist``: the spin [rad] of each held edge's material frame
            about the edge (one per :attr:`held_edges`), relative to the frame
            MuJoCo carries along without spin; kept from the last settle if
            omitted (0 after :meth:`reset`).

        Returns
        -------
        numpy.ndarray
            ``(n, 3)`` shape [m] (also stored as :attr:`shape`).

        Raises
        ------
        ValueError
            If ``placed`` is not ``(len(constrained), 3)`` finite numbers, or
            ``spin`` is given without held edges or is not one finite angle per
            held edge.
        asap.PlantError
            If MuJoCo's simulation became unstable (MuJoCo resets it to the rest
            shape; the shape before the settle is kept), or, with ``strict``,
            if the settle is not converged (the shape reached is kept).
        """
        t0 = time.perf_counter()
        p = _as_points3(
            placed, "placed (the constrained nodes' positions)", n=len(self._constrained)
        )
        spins = self._as_spin(spin)
        m, d = self._model, self._data
        prev = self._shape
        cons = list(self._constrained)
        guess = prev.copy()
        if self._warm is not None:
            motion = (p - prev[cons]).ravel()
            guess[self.free] += (self._warm @ motion).reshape(-1, 3)
        guess[cons] = p
        d.mocap_pos[self._mocap] = p
        x = (guess[self.free] - self._origin).ravel()
        d.qpos[self._slides] = x
        d.qpos[self._held_qadr] = spins
        d.qfrc_applied[:] = self._loads  # (MuJoCo's reset after an instability clears them)
        warned = self._warning_count()
        q = guess
        angles = d.qpos[self._turning]
        length = self.rest_length()
        converged, move, steps = False, np.inf, 0
        if not self._slides.size:  # every node held: the shape is where the nodes are put
            converged, move = True, 0.0
        while steps < self.max_steps and not converged:
            steps += 1
            mu = self._tension_stiffness(q)
            if np.any((mu > 2.0 * self._mu) | (mu < 0.5 * self._mu)):
                self._set_regularization(mu)
            d.qvel[:] = 0.0
            mujoco.mj_step(m, d)
            d.qpos[self._held_qadr] = spins
            new = d.qpos[self._slides]
            move = float(np.linalg.norm((new - x).reshape(-1, 3), axis=1).max(initial=0.0))
            turned = d.qpos[self._turning]
            move = max(move, length * float(np.abs(turned - angles).max(initial=0.0)))
            x, angles = new, turned
            q[self.free] = self._origin + x.reshape(-1, 3)
            if move <= self.tol:
                converged = True
            elif move != move:  # NaN: MuJoCo will not recover
                break
        if self._warning_count() != warned or not np.all(np.isfinite(q)):
            self._shape = prev
            self.converged, self.steps = False, steps
            self.settle_time = time.perf_counter() - t0
            raise PlantError(
                f"MuJoCo's simulation of the rod became unstable in a settle of {steps} steps "
                "(MuJoCo silently reset it to the rest shape): the stiffness, the time step or "
                "the motion of the constrained nodes is too large"
            )
        self._shape = q
        self._spin = spins.copy()
        self.steps, self.last_move = steps, move
        problem = self._judge(q)
        if not converged:
            problem = "steps"
        self.converged = problem is None
        self.settle_time = time.perf_counter() - t0
        if problem is not None and self.strict:
            raise PlantError(self._failure(problem, move, q))
        return q.copy()

    def _force_bound(self, q: NDArray[np.float64]) -> float:
        """The largest net force a converged settle may leave on a free node [N]: ``force_tol``,
        or ``FORCE_MARGIN tol (EI / L^3 + T / L)``, or the round-off floor of MuJoCo's forces
        (a position known to one unit in the last place, through the stiffest edge) if larger."""
        length = self.rest_length()
        if self.force_tol is not None:
            bound = float(self.force_tol)
        else:
            tension = max(float(self._tensions(q).max()), 0.0)
            bound = FORCE_MARGIN * self.tol * (self.EI / length**3 + tension / length)
        lmin = float(self._l.min())
        stiffest = self.EA / lmin + self.EI / lmin**3
        floor = ROUNDOFF * _EPS * max(float(np.abs(q).max()), length) * stiffest
        return max(bound, floor)

    def _judge(self, q: NDArray[np.float64]) -> str | None:
        """Why a settle that stopped on a small step is not an equilibrium, or None; sets
        :attr:`residual` (the largest net force on a free node [N])."""
        f = self._forces()[self._slide_dofs].reshape(-1, 3)
        self.residual = float(np.linalg.norm(f, axis=1).max()) if f.size else 0.0
        ratio = np.linalg.norm(np.diff(q, axis=0), axis=1) / self._l
        if float(ratio.min()) < COLLAPSED:
            return "collapsed"
        if not self.residual <= self._force_bound(q):
            return "forces"
        return None

    def _failure(self, problem: str, move: float, q: NDArray[np.float64]) -> str:
        """The strict plant's sentence for a settle that is no equilibrium."""
        if problem == "steps":
            return (
                f"MuJoCo's rod did not settle in {self.max_steps} steps (the last step still "
                f"moved a node by {move:.3g} m > tol = {self.tol:g} m): raise max_steps or "
                "regularization, or move the constrained nodes by less"
            )
        if problem == "collapsed":
            ratio = np.linalg.norm(np.diff(q, axis=0), axis=1) / self._l
            k = int(np.argmin(ratio))
            return (
                f"MuJoCo's rod settled with edge {k} (nodes {k} and {k + 1}) collapsed to "
                f"{ratio[k]:.3g} of its rest length: its tendon has no direction there and "
                "exerts no force, so the shape is no equilibrium of the rod. Move the "
                "constrained nodes in smaller steps (or build the plant with strict=False)"
            )
        return (
            f"MuJoCo's rod stopped on a small step ({move:.3g} m <= tol = {self.tol:g} m) "
            f"but is not in equilibrium: a net force of {self.residual:.3g} N remains on a "
            f"free node, more than the force balance allows ({self._force_bound(q):.3g} N). "
            "Its steps are small because the regularization is large against the rod's "
            "stiffness: lower regularization or tol (or build the plant with strict=False)"
        )

    def reset(self) -> None:
        """Return to the rest shape: MuJoCo's state too (twist angles, reference frames, the
        held spins back to 0); the next settle starts there."""
        self._shape = self.rest.copy()
        self._spin = np.zeros(len(self._held))
        mujoco.mj_resetData(self._model, self._data)
        self._set_regularization(np.full(self.free.size, self.regularization))
        self._data.qfrc_applied[:] = self._loads

    def __repr__(self) -> str:
        extra = f", weight={self.weight:g}" if self.weight else ""
        extra += ", hold_twist=True" if self.hold_twist else ""
        return (
            f"MujocoRod3D(n={self.n}, constrained={list(self._constrained)}, EI={self.EI:g}, "
            f"EA={self.EA:g}{extra})"
        )
