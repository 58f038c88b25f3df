"""MuJoCo's rod as a plant: a planar discrete elastic rod simulated by MuJoCo, settled quasi-statically.

A plant none of the package's own code computes: the bending energy is
MuJoCo's 1-D flex elasticity (a discrete elastic rod with bending and twist),
the stretching energy MuJoCo's tendon springs, and every settle is a run of
``mujoco.mj_step``. It needs the optional dependency ``mujoco``
(``pip install asap[mujoco]``); ``import asap`` does not import it, and
``asap.plants.MujocoRod`` imports this module (and MuJoCo) on first use.

The model (:attr:`MujocoRod.xml` is the MJCF it compiles):

* one body per node, at the rest position (the rest shape is MuJoCo's
  reference configuration ``qpos0``, so a curved rest is stress free); a free
  node's body has two slide joints, x and y, so the rod stays in the plane;
  a constrained node's body is a mocap body whose position is set from the
  constrained positions, so held and anchored nodes are exactly where they are
  put (a pose gripper's two nodes and a clamp need nothing special);
* a ``<flex dim="1">`` over these bodies with ``<elasticity young="E">`` and a
  circular section of radius ``r``, ``E = EI / (pi r^4 / 4)``: MuJoCo's
  bending energy ``EI / (l_0 + l_1) |kappa b - kappa b_0|^2`` per interior
  node, with ``|kappa b| = 2 tan(phi / 2)`` for a turning angle ``phi``,
  is ``1/2 EI phi^2 / lbar`` to leading order, the bending energy of
  :class:`asap.ElasticRod`;
* one spatial tendon per edge with stiffness ``EA / l`` and spring length
  ``l`` (the rest length): the stretching energy ``1/2 EA (|e| - l)^2 / l`` of
  :class:`asap.ElasticRod` (MuJoCo's rod elasticity has no stretching);
* per-edge twist bodies with a hinge joint each, named as ``<flexcomp>`` names
  them (``rod_twist_0`` ... ``rod_twist``): with them MuJoCo keeps a rod's
  rest curvature in the edges' material frames, and a curved rest rotated in
  the plane stays stress free;
* ``<option integrator="discrete" solver="Newton" timestep="1">``, gravity and
  contacts off.

Settling. The ``discrete`` integrator is implicit in position: with the
velocities set to zero before each step, one ``mj_step`` solves
``(M / h^2 + K) dq = f`` for the step ``dq``, with ``f`` the elastic forces and
``K`` MuJoCo's positive semidefinite approximation of their stiffness: a
regularised Newton step on the rod's energy (kinetic energy is removed after
every step, "kinetic damping"). ``K`` lacks the geometric stiffness of a
tendon under tension ``T`` (``T / |e|`` across the edge), so a rod pulled
taut overshoots and oscillates between two shapes. The geometric stiffness
``T k^2`` of a bending wave of wavenumber ``k`` exceeds its bending stiffness
``EI k^4`` by at most ``T^2 / (4 EI)`` per unit length, so the regularisation
``M / h^2`` of a node is ``regularization`` [N/m] plus ``lbar T^2 / (4 EI)``
(``lbar`` its Voronoi length, ``T`` the larger tension of its edges),
refreshed (as vertex masses, with ``mujoco.mj_setConst``) when it changes by
more than a factor of two. A settle stops when no node moved
more than ``tol`` [m] in the last step. Near a buckling point, or with the
rod pulled taut, the softest mode is far softer than that regularisation: the
steps then shrink slowly, and a settle can stop (a step moved less than
``tol``) well before the shape is at its equilibrium. So a settle is called
converged only if its force balance holds too (the largest net force on a free
node at most ``force_tol``) and no edge collapsed; and
a rod that stopped on a saddle (a straight rod pushed end to end: MuJoCo's
steps keep it straight) is told by the sign of MuJoCo's stiffness
(:attr:`MujocoRod.saddle`, :meth:`MujocoRod.is_saddle`). Neither test changes
the shape a settle reaches.

Warm start. A settle starts from the current shape moved by a linear response
to the motion of the constrained nodes: ASAP's (the equilibrium behind eq. (9)),
or, after a slow settle, MuJoCo's own. A settle that took more than
``refresh_after`` steps caches :meth:`MujocoRod.equilibrium_jacobian` at its
end (for a rod of 40 nodes it costs about as much as 30 steps); the next settles start from that
Jacobian's prediction, until one of them takes more than ``keep_within`` steps
(the cached Jacobian no longer predicts well) and ASAP's response is used
again. :meth:`MujocoRod.reset` drops the cache; setting :attr:`shape` does not
(the robot's strain limit sets the shape back and settles again from nearby).
Where the rod is taut, ASAP (which does not resist stretching) predicts badly
and the settles from it are long; from MuJoCo's Jacobian they take a few
steps and end closer to the equilibrium.

Jacobian. :meth:`MujocoRod.equilibrium_jacobian` differentiates the
equilibrium implicitly, as the Newton-solved rods do: ``dq/dq_c = -H^-1 B``
with ``H`` and ``B`` the central differences of MuJoCo's forces at the
current shape over the joints and the constrained positions (no settle is
run, so it does not inherit the settles' ``tol``). A joint's force depends
only on the joints of nearby nodes, so joints far enough apart are moved
together in one difference (about 30 groups of the 111 joints of a 40-node
rod), found once per plant: up to ``DENSE_JOINTS`` joints from one full
difference at a generic shape and solved densely, beyond from strided
differences and solved as a sparse matrix, in time and memory linear in the
number of nodes.

Failures. MuJoCo answers an unstable simulation (a non-finite or huge
acceleration, position or velocity) with a warning and silently resets the
state to ``qpos0``, the rest shape (it also prints the warning and appends it
to ``MUJOCO_LOG.TXT`` in the working directory). Every settle watches MuJoCo's warning
counters and raises :class:`asap.PlantError` instead. A settle that reaches
``max_steps``, whose force balance does not hold, in which an edge collapsed or
that ends on a saddle raises :class:`asap.PlantError` too, saying which, or,
with ``strict=False``, returns the shape with ``converged`` False (or
``saddle`` True).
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
    as_count,
    as_flag,
    as_optional_count,
    as_positive,
    dofs,
)
from ..rig import Rig
from .asap_rod import ASAPRod
from .base import PlantError, _as_flag, _Plant
from .stiffness import EA as _EA
from .stiffness import EI as _EI

__all__ = ["COLLAPSED", "DENSE_JOINTS", "FORCE_MARGIN", "ROUNDOFF", "MujocoRod"]

#: The default force tolerance of a settle is ``FORCE_MARGIN tol (EI / L^3 + T / L)`` [N]: the
#: force that moves the rod by ``FORCE_MARGIN tol`` against its bending stiffness (``EI / L^3``)
#: and the geometric stiffness of its largest tension ``T`` (see :class:`MujocoRod`'s
#: ``force_tol``). Settles to ``tol`` of the book's rods (10 to 40 nodes, ``tol`` from 1e-11 to
#: 1e-4 m, slack, buckled or taut) leave at most a ninth of it; a settle that stopped because
#: its regularization dwarfs the rod's stiffness (``regularization = 1e4`` on a 1 m rod) leaves
#: five times it.
FORCE_MARGIN = 5000.0

#: An edge shorter than this fraction of its rest length has collapsed: MuJoCo's tendon has
#: no direction there and exerts no force, so the settle is no equilibrium of the rod.
COLLAPSED = 1e-3

#: Up to this many joints MuJoCo's stiffness is a dense matrix (the differences found joint by
#: joint, a dense solve); beyond it a sparse one, found with strided differences and solved
#: by a sparse LU, so that :meth:`MujocoRod.equilibrium_jacobian` takes time and memory
#: linear in the number of nodes.
DENSE_JOINTS = 600

_EPS = float(np.finfo(float).eps)

#: The force balance is not asked below ``ROUNDOFF eps |q| k``, the force a position error of a
#: few units in the last place makes through the stiffest edge (``k = EA / l + EI / l^3``).
ROUNDOFF = 32.0

_INSTALL = (
    "asap.plants.MujocoRod needs MuJoCo, which is not installed: pip install asap[mujoco] "
    "(or pip install mujoco)"
)

try:
    import mujoco
except ImportError as exc:
    raise ImportError(_INSTALL) from exc


def _num(x: float) -> str:
    return f"{float(x):.17g}"


def _banded_positive_definite(ab: NDArray[np.float64]) -> bool:
    """Whether the symmetric banded matrix in LAPACK's upper storage ``ab`` (``(bw + 1, n)``,
    ``ab[bw + i - j, j] = A[i, j]`` for ``i <= j``) has a Cholesky factor.

    The factorisation ``A = U^T U`` column by column in NumPy, O(n bw^2): LAPACK's banded
    Cholesky runs the same arithmetic, but through a threaded BLAS, whose threads can
    wait on each other for seconds on a busy machine.
    """
    bw, n = ab.shape[0] - 1, ab.shape[1]
    U = np.array(ab, dtype=float)
    for j in range(n):
        k0 = max(0, j - bw)
        col = U[bw - (j - k0) : bw, j]  # U[k, j] for k = k0 .. j-1
        d = U[bw, j] - float(col @ col)
        if not d > 0.0:
            return False
        U[bw, j] = np.sqrt(d)
        m = min(bw, n - 1 - j)
        if not m:
            continue
        cols = np.arange(j + 1, j + 1 + m)
        ks = np.arange(k0, j)
        rows = bw + ks[:, None] - cols[None, :]  # U[k, c] in band storage
        inside = rows >= 0
        Ukc = np.where(inside, U[np.where(inside, rows, 0), cols[None, :]], 0.0)
        U[bw + j - cols, cols] = (U[bw + j - cols, cols] - col @ Ukc) / U[bw, j]
    return True


def _step_count(value: Any, name: str) -> int:
    return as_count(value, f"{name} (a number of MuJoCo steps)", minimum=1)


def _optional_positive(value: Any, name: str) -> float | None:
    return None if value is None else as_positive(value, name)


def _optional_flag(value: Any, name: str) -> bool | None:
    return None if value is None else as_flag(value, name)


class MujocoRod(_Plant):
    """MuJoCo's planar discrete elastic rod (bending by flex elasticity, stretching by tendons).

    Follows :class:`asap.Plant` like :class:`asap.ElasticRod`, with the same
    meaning of ``EI`` and ``EA``; see the module docstring for the MJCF model
    and the settling scheme. ``steps`` and ``settle_time`` (seconds) give the
    cost of the last :meth:`equilibrium`; ``converged``, ``residual``,
    ``saddle`` and ``last_move`` its outcome.

    Converged means in equilibrium: the last step moved no node by more than
    ``tol`` *and* the force balance holds, the largest net force on a free node
    (``residual`` [N]) being at most ``force_tol`` (by default
    ``FORCE_MARGIN tol (EI / L**3 + T / L)``, ``L`` the rest length and ``T`` the
    largest edge tension, 0 if no edge is stretched; never below the round-off
    of MuJoCo's forces, see ``ROUNDOFF``), *and* no edge has collapsed (shorter than
    ``COLLAPSED`` of its rest length). A settle can stop on a small step
    far from its equilibrium (a large ``regularization`` makes every step
    small); the force balance tells.

    A saddle (an equilibrium that is not stable, such as a straight rod pushed
    end to end, which MuJoCo's steps do not make buckle) is told by the
    stiffness: with ``saddle_check`` on, a converged settle of a rod in which
    some edge carries a compression above ``pi**2 EI / (4 L**2)`` (Euler's load of
    the whole rod as a cantilever: with less compression everywhere a rod does
    not buckle) is tested for a negative eigenvalue of MuJoCo's stiffness
    (central differences of its forces, as :meth:`equilibrium_jacobian` takes
    them: about as much as 30 steps), and ``saddle`` says whether it stands on
    one. The plant does not leave a saddle by itself; a strict one raises.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape (stress free; may be curved).
    constrained : sequence of int or Rig
        The held and anchored nodes, in the order :meth:`equilibrium` takes
        their positions (or a rig: its ``constrained`` order).
    closed : bool, optional
        A closed ring. Not supported: MuJoCo creates twist joints only for open
        rods, and without them a curved rest is not kept when it rotates.
    EI : float, optional
        Bending stiffness [N m^2].
    EA : float, optional
        Stretching stiffness [N].
    radius : float, optional
        Radius of the circular section [m]; only sets Young's modulus
        ``E = EI / (pi r^4 / 4)`` (contacts are off).
    tol : float, optional
        A settle ends when no node moved more than this in one step [m].
    max_steps : int, optional
        Step cap of one settle.
    regularization : float, optional
        Base regularising stiffness per node, ``M / h^2`` [N/m].
    timestep : float, optional
        MuJoCo's time step [s] (with the velocities reset every step only
        ``M / h^2`` matters; kept at 1 so the vertex mass is that stiffness).
    strict : bool, optional
        Whether a settle that is not converged (it reached ``max_steps``, its
        force balance does not hold, or an edge collapsed) or that ends on a
        saddle raises :class:`asap.PlantError` (default), or returns with
        ``converged`` False (``saddle`` True).
    refresh_after : int or None, optional
        A settle that takes more than this many steps caches MuJoCo's
        equilibrium Jacobian to warm-start the next settles (see the module
        docstring); ``None`` always warm-starts from ASAP's response.
    keep_within : int, optional
        A settle warm-started from the cached Jacobian that takes more steps
        than this (and no more than ``refresh_after``) drops the cache.
    force_tol : float or None, optional
        The largest net force [N] a converged settle may leave on a free node.
        ``None``: ``FORCE_MARGIN tol (EI / L**3 + T / L)`` at the settled shape
        (see ``FORCE_MARGIN``), which follows ``tol``: a settle to a looser
        ``tol`` is held to a looser balance.
    saddle_check : bool or None, optional
        Whether converged settles are tested for a saddle (see above); ``None``
        (the default): when ``strict``. Without the test ``saddle`` is None
        after a settle; :meth:`is_saddle` tests the current shape on request.

    Raises
    ------
    ValueError
        If a stiffness, the radius, ``tol``, ``regularization``, ``timestep`` or
        ``force_tol`` is not positive and finite, a step count (``max_steps``,
        ``refresh_after``, ``keep_within``) is not an integer of at least 1, a
        flag is not a bool, if ``regularization * timestep**2`` (the vertex mass)
        is below 1e-12, for a closed rod, or if the constrained nodes do not pin
        the rod.
    ImportError
        If MuJoCo is not installed.

    Notes
    -----
    ``EI``, ``EA``, ``radius``, ``regularization`` and ``timestep`` are compiled
    into MuJoCo's model: assigning them later is refused. ``tol``, ``max_steps``,
    ``strict``, ``refresh_after``, ``keep_within``, ``force_tol`` and
    ``saddle_check`` are checked when set and apply from the next settle.

    Examples
    --------
    >>> import asap
    >>> rest = asap.imperfect_rest(asap.straight_rod(40, 0.8))  # 1e-6 m off straight
    >>> rod = asap.plants.MujocoRod(rest, asap.Rig.both_ends(40))
    >>> q = rod.equilibrium([[0.0, 0.0], [0.7, 0.1]])
    >>> rod.converged, rod.saddle
    (True, False)
    """

    EI = Fixed("it is compiled into MuJoCo's model, as Young's modulus of the flex")
    EA = Fixed("it is compiled into MuJoCo's model, as the tendons' stiffness")
    radius = Fixed("it is compiled into MuJoCo's model")
    regularization = Fixed("it is compiled into MuJoCo's model, as the vertex masses")
    timestep = Fixed("it is compiled into MuJoCo's model")
    tol = Checked(as_positive)
    max_steps = Checked(_step_count)
    keep_within = Checked(_step_count)
    refresh_after = Checked(lambda v, name: as_optional_count(v, name, minimum=1))
    strict = Checked(as_flag)
    force_tol = Checked(_optional_positive)
    saddle_check = Checked(_optional_flag)

    def __init__(
        self,
        rest: ArrayLike,
        constrained: Sequence[int] | Rig,
        closed: bool = False,
        *,
        EI: float = _EI,
        EA: float = _EA,
        radius: float = 0.005,
        tol: float = 1e-6,
        max_steps: int = 5000,
        regularization: float = 1.0,
        timestep: float = 1.0,
        strict: bool = True,
        refresh_after: int | None = 100,
        keep_within: int = 15,
        force_tol: float | None = None,
        saddle_check: bool | None = None,
    ) -> None:
        super().__init__(rest, constrained, closed)
        if self.closed:
            raise ValueError(
                "closed=True is not supported by MujocoRod: MuJoCo gives only open rods the twist "
                "joints that keep a curved rest shape when it rotates; use asap.ElasticRod for a ring"
            )
        self.EI = as_positive(EI, "EI")
        self.EA = as_positive(EA, "EA")
        self.radius = as_positive(radius, "radius")
        self.tol = tol
        self.regularization = as_positive(regularization, "regularization")
        self.timestep = as_positive(timestep, "timestep")
        self.max_steps = max_steps
        self.refresh_after = refresh_after
        self.keep_within = keep_within
        self.strict = _as_flag(strict, "strict")
        self.force_tol = force_tol
        self.saddle_check = saddle_check
        if self.regularization * self.timestep**2 < 1e-12:
            raise ValueError(
                "regularization * timestep**2 is the vertex mass MuJoCo integrates and must be at "
                f"least 1e-12 kg, got {self.regularization * self.timestep**2:g}"
            )

        n = self.n
        i = np.arange(n - 1)
        e = self.rest[i + 1] - self.rest[i]
        self._l = np.hypot(e[:, 0], e[:, 1])
        lbar = np.zeros(n)
        lbar[:-1] += 0.5 * self._l
        lbar[1:] += 0.5 * self._l
        self._lbar = lbar[self.free]
        self._xml = self._mjcf()
        self._model = mujoco.MjModel.from_xml_string(self._xml)
        self._data = mujoco.MjData(self._model)
        self._probe = mujoco.MjData(self._model)
        m = self._model
        # where each free node's two slide joints and each constrained node's mocap body are
        self._free_body = np.array([m.body(f"v{k}").id for k in self.free], dtype=int)
        self._qadr = np.array([m.jnt_qposadr[m.body_jntadr[b]] for b in self._free_body], dtype=int)
        self._origin = self.rest[self.free].copy()
        # the x and y slides of each free node, in the order of free
        self._slides = np.column_stack([self._qadr, self._qadr + 1]).ravel()
        mocap_of_node = {k: int(m.body_mocapid[m.body(f"v{k}").id]) for k in self.constrained}
        self._mocap = np.array([mocap_of_node[k] for k in self.constrained], dtype=int)
        self._warnings = [
            mujoco.mjtWarning.mjWARN_BADQACC,
            mujoco.mjtWarning.mjWARN_BADQPOS,
            mujoco.mjtWarning.mjWARN_BADQVEL,
        ]
        self._asap = ASAPRod(self.rest, self.constrained, self.closed)
        self._warm: NDArray[np.float64] | None = None  # cached equilibrium Jacobian (warm start)
        self._groups: list | None = None  # of the central differences (_fd_groups)
        self._mu = np.zeros(self.free.size)
        self._set_regularization(np.full(self.free.size, self.regularization))
        self.steps, self.settle_time, self.last_move = 0, 0.0, 0.0
        self.converged, self.residual, self.saddle = True, 0.0, False

    def __copy__(self) -> MujocoRod:
        """A shallow copy with a simulation of its own: MuJoCo's model and data are copied
        (a settle writes into them), everything else is shared as a shallow copy shares."""
        new = type(self).__new__(type(self))
        new.__setstate__(self.__getstate__())
        new._model, new._data, new._probe = copy.deepcopy((self._model, self._data, self._probe))
        return new

    # -- the model -----------------------------------------------------------------------
    @property
    def xml(self) -> str:
        """The MJCF model this plant compiled (a string)."""
        return self._xml

    @property
    def model(self) -> Any:
        """The compiled ``mujoco.MjModel``."""
        return self._model

    def _mjcf(self) -> str:
        n, rest = self.n, self.rest
        held = set(self.constrained)
        inertia = 1e-9  # of the slide bodies' rotation: they have no rotational joint
        bodies = []
        for k, (x, y) in enumerate(rest):
            pos = f'pos="{_num(x)} {_num(y)} 0"'
            if k in held:
                bodies.append(f'<body name="v{k}" mocap="true" {pos}><site name="s{k}"/></body>')
            else:
                bodies.append(
                    f'<body name="v{k}" {pos}>'
                    f'<inertial pos="0 0 0" mass="{_num(self.regularization * self.timestep**2)}" '
                    f'diaginertia="{inertia} {inertia} {inertia}"/>'
                    '<joint name="x{0}" type="slide" axis="1 0 0"/>'
                    '<joint name="y{0}" type="slide" axis="0 1 0"/>'
                    f'<site name="s{k}"/></body>'.format(k)
                )
        # per-edge twist bodies, as <flexcomp> makes them for an open elastic rod
        twist = [f"rod_twist_{k}" for k in range(n - 2)] + ["rod_twist"]
        for name in twist:
            bodies.append(
                f'<body name="{name}"><inertial pos="0 0 0" mass="1e-09" '
                f'diaginertia="2.5e-07 2.5e-07 2.5e-07"/><joint name="{name}" axis="1 0 0"/></body>'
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
            '<mujoco model="asap rod">\n'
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
            f'      <elasticity young="{_num(young)}" poisson="0"/>\n'
            "    </flex>\n"
            "  </deformable>\n"
            "</mujoco>\n"
        )

    # -- settling ------------------------------------------------------------------------
    def _set_regularization(self, mu: NDArray[np.float64]) -> None:
        """Vertex masses ``mu h^2``, and the constants of ``mujoco.mj_setConst`` that depend on them.

        A free node's body is a child of the world with two slide joints, so
        its subtree mass and the diagonal ``dof_M0`` of its joints are its mass
        (the world's subtree mass is the total). The constants ``mj_setConst``
        also recomputes (the ``invweight0`` fields) only scale constraints,
        and the model has none.
        """
        m = self._model
        w = mu * self.timestep**2
        m.body_mass[self._free_body] = w
        m.body_subtreemass[self._free_body] = w
        m.body_subtreemass[0] = m.body_mass.sum()
        m.dof_M0[self._qadr] = w
        m.dof_M0[self._qadr + 1] = w
        self._mu = mu.copy()

    def _tension_stiffness(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per free node: ``regularization`` plus ``lbar T^2 / (4 EI)`` for its edges' largest tension T."""
        e = q[1:] - q[:-1]
        le = np.hypot(e[:, 0], e[:, 1])
        t = np.maximum(self.EA * (le - self._l) / self._l, 0.0)
        node = np.zeros(self.n)
        np.maximum(node[:-1], t, out=node[:-1])
        np.maximum(node[1:], t, out=node[1:])
        return self.regularization + self._lbar * node[self.free] ** 2 / (4.0 * self.EI)

    def _warning_count(self) -> int:
        return sum(int(self._data.warning[w].number) for w in self._warnings)

    def equilibrium(self, constrained_positions: ArrayLike) -> NDArray[np.float64]:
        """The ``(n, 2)`` quasi-static shape with the constrained nodes held at the given positions.

        Warm-started from the current ``shape`` moved by a linear response
        to the new constrained positions (ASAP's, or MuJoCo's cached
        equilibrium Jacobian after a slow settle: see the module docstring);
        then MuJoCo steps with the velocities zeroed before each step until no
        node moves more than ``tol`` in a step. The settle is then judged (see
        the class): ``converged`` if its force balance holds and no edge
        collapsed, ``residual`` the largest net force on a free node [N], and,
        with ``saddle_check``, ``saddle``.

        Parameters
        ----------
        constrained_positions : array_like
            ``(len(constrained), 2)`` positions, in the order of ``constrained``.

        Returns
        -------
        numpy.ndarray
            ``(n, 2)`` shape (also stored as ``shape``).

        Raises
        ------
        ValueError
            If the positions are not ``(len(constrained), 2)`` finite numbers.
        asap.PlantError
            If MuJoCo's simulation became unstable (MuJoCo would reset it), or, with
            ``strict``, if the settle is not converged (it reached ``max_steps``,
            its force balance does not hold or an edge collapsed) or ends on a
            saddle; the message says which. The shape reached is kept.
        """
        t0 = time.perf_counter()
        p = self._positions(constrained_positions)
        m, d = self._model, self._data
        prev = self._shape
        motion = p - prev[self.constrained]
        warm = self._warm
        if warm is None:
            guess = self._asap._settle(motion) + prev
        else:
            guess = (warm @ motion.ravel()).reshape(-1, 2) + prev
        guess[self.constrained] = p
        d.mocap_pos[self._mocap, 0] = p[:, 0]
        d.mocap_pos[self._mocap, 1] = p[:, 1]
        slides = self._slides
        x = (guess[self.free] - self._origin).ravel()
        d.qpos[slides] = x
        warned = self._warning_count()
        q = guess
        converged, move, steps = False, np.inf, 0
        if not slides.size:  # every node held: the shape is where the nodes are put
            converged, move = True, 0.0
        while steps < self.max_steps and not converged:
            steps += 1
            mu = self._tension_stiffness(q)
            if np.any((mu > 2.0 * self._mu) | (mu < 0.5 * self._mu)):
                self._set_regularization(mu)
            d.qvel[:] = 0.0
            mujoco.mj_step(m, d)
            new = d.qpos[slides]
            move = float(np.abs(new - x).max())
            x = new
            q[self.free] = self._origin + x.reshape(-1, 2)
            if move <= self.tol:
                converged = True
                break
            if move != move:  # NaN: MuJoCo will not recover
                break
        # MuJoCo resets an unstable simulation to qpos0 and goes on: its warnings tell
        if self._warning_count() != warned or not np.all(np.isfinite(q)):
            self._shape = prev
            self._warm = None
            self.converged, self.steps, self.saddle = False, steps, None
            self.settle_time = time.perf_counter() - t0
            raise PlantError(
                f"MuJoCo's simulation of the rod became unstable in a settle of {steps} steps "
                "(MuJoCo silently reset it to the rest shape): the stiffness, the time step or "
                "the motion of the constrained nodes is too large"
            )
        self._shape = q
        self.steps, self.last_move = steps, move
        if self.refresh_after is not None and steps > self.refresh_after:
            try:
                self._warm = self.equilibrium_jacobian()
            except PlantError:
                self._warm = None
        elif warm is not None and steps > self.keep_within:
            self._warm = None
        problem = self._judge(q)
        if not converged:
            problem = "steps"
        self.converged = problem is None
        self.saddle = None
        check = self.strict if self.saddle_check is None else self.saddle_check
        if self.converged and check:
            self.saddle = self._compressed(q) and self.is_saddle()
            if self.saddle:
                problem = "saddle"
        self.settle_time = time.perf_counter() - t0
        if problem is not None and self.strict:
            raise PlantError(self._failure(problem, move, q))
        return q.copy()

    def _force_tolerance(self, q: NDArray[np.float64]) -> float:
        """``force_tol``, or its default ``FORCE_MARGIN tol (EI / L^3 + T / L)`` at ``q`` [N]."""
        if self.force_tol is not None:
            return float(self.force_tol)
        e = q[1:] - q[:-1]
        tension = self.EA * (np.hypot(e[:, 0], e[:, 1]) - self._l) / self._l
        length = self.rest_length()
        stiffness = self.EI / length**3 + max(float(tension.max()), 0.0) / length
        return FORCE_MARGIN * self.tol * stiffness

    def _judge(self, q: NDArray[np.float64]) -> str | None:
        """Why a settle that stopped on a small step is not an equilibrium, or None.

        Sets :attr:`residual`. ``"collapsed"``: an edge shorter than
        ``COLLAPSED`` of its rest length; ``"forces"``: the force balance
        does not hold.
        """
        e = q[1:] - q[:-1]
        ratio = np.hypot(e[:, 0], e[:, 1]) / self._l
        f = self._forces(self._data.qpos.copy(), self._data.mocap_pos.copy())
        self.residual = float(np.abs(f[self._slides]).max()) if self._slides.size else 0.0
        if float(ratio.min()) < COLLAPSED:
            return "collapsed"
        if not self.residual <= self._force_bound(q):
            return "forces"
        return None

    def _force_bound(self, q: NDArray[np.float64]) -> float:
        """The largest net force a converged settle may leave on a free node [N]: ``force_tol``
        of the force scale, or the round-off floor of MuJoCo's forces if that is larger (a
        position known to one unit in the last place, through the stiffest edge)."""
        lmin = float(self._l.min())
        stiffest = self.EA / lmin + self.EI / lmin**3
        floor = ROUNDOFF * _EPS * max(float(np.abs(q).max()), self.rest_length()) * stiffest
        return max(self._force_tolerance(q), floor)

    def _compressed(self, q: NDArray[np.float64]) -> bool:
        """Whether some edge carries a compression above ``pi^2 EI / (4 L^2)`` (a saddle is possible)."""
        e = q[1:] - q[:-1]
        tension = self.EA * (np.hypot(e[:, 0], e[:, 1]) - self._l) / self._l
        return float(-tension.min()) > np.pi**2 * self.EI / (4.0 * self.rest_length() ** 2)

    def _failure(self, problem: str, move: float, q: NDArray[np.float64]) -> str:
        """The strict plant's sentence for a settle that is no (stable) equilibrium."""
        if problem == "steps":
            return (
                f"MuJoCo's rod did not settle in {self.max_steps} steps (the last step still "
                f"moved a node by {move:.3g} m > tol = {self.tol:g} m): raise max_steps or "
                "regularization, or move the constrained nodes by less"
            )
        if problem == "collapsed":
            e = q[1:] - q[:-1]
            ratio = np.hypot(e[:, 0], e[:, 1]) / self._l
            k = int(np.argmin(ratio))
            return (
                f"MuJoCo's rod settled with edge {k} (nodes {k} and {k + 1}) collapsed to "
                f"{ratio[k]:.3g} of its rest length: its tendon has no direction there and "
                "exerts no force, so the shape is no equilibrium of the rod. ASAP's warm "
                "start shrinks the rod when its held nodes close in: move them in smaller "
                "steps (or build the plant with strict=False)"
            )
        if problem == "forces":
            bound = self._force_bound(q)
            return (
                f"MuJoCo's rod stopped on a small step ({move:.3g} m <= tol = {self.tol:g} m) "
                f"but is not in equilibrium: a net force of {self.residual:.3g} N remains on a "
                f"free node, more than the force balance allows ({bound:.3g} N, "
                f"{'force_tol' if self.force_tol is not None else 'the default force_tol'}). "
                "Its steps are small "
                "because the regularization is large against the rod's stiffness: lower "
                "regularization or tol (or build the plant with strict=False)"
            )
        return (
            "MuJoCo's rod settled on a saddle: in equilibrium, but unstable (MuJoCo's "
            "stiffness has a negative eigenvalue there), as a straight rod pushed end to end "
            "is; MuJoCo's steps do not make it buckle. Perturb the rest shape "
            "(asap.imperfect_rest with a larger amplitude), approach the held positions in "
            "smaller steps, or use asap.ElasticRod, which leaves a saddle along its negative "
            "curvature (or build the plant with strict=False)"
        )

    # -- MuJoCo's stiffness ---------------------------------------------------------------
    def _forces(self, qpos: NDArray[np.float64], mocap: NDArray[np.float64]) -> NDArray[np.float64]:
        """MuJoCo's passive (elastic) joint forces at a configuration, at rest (in a probe MjData)."""
        m, pr = self._model, self._probe
        pr.qpos[:] = qpos
        pr.qvel[:] = 0.0
        pr.mocap_pos[:] = mocap
        # the stages of mj_forward that the passive forces need (a quarter of its cost)
        mujoco.mj_kinematics(m, pr)
        mujoco.mj_comPos(m, pr)
        mujoco.mj_flex(m, pr)
        mujoco.mj_tendon(m, pr)
        mujoco.mj_passive(m, pr)
        return pr.qfrc_passive.copy()

    def _fd_steps(self) -> NDArray[np.float64]:
        """Central-difference step of each joint: 1e-6 of the rod's length (slides), 1e-6 rad (hinges)."""
        h = np.full(self._model.nv, 1e-6)
        h[self._qadr] = h[self._qadr + 1] = 1e-6 * self.rest_length()
        return h

    def _joint_positions(self) -> NDArray[np.float64]:
        """Where along the rod each joint sits: a node's index for its slides, an edge's
        ``k + 1/2`` for its twist joint (the order of the strided differences)."""
        m = self._model
        pos = np.zeros(m.nv)
        twist = 0.0
        for j in range(m.njnt):
            name = m.body(int(m.jnt_bodyid[j])).name
            adr = int(m.jnt_dofadr[j])
            if name.startswith("v"):
                pos[adr] = float(name[1:])
            else:  # the twist joints, one per edge in the order of the edges
                pos[adr] = twist + 0.5
                twist += 1.0
        return pos

    def _fd_groups(self) -> list[tuple[NDArray[np.int_], list[NDArray[np.int_]]]]:
        """Joints whose central differences can share force evaluations, with the rows each one sets.

        A joint's force depends only on the joints of nearby nodes and edges, so
        joints whose columns of ``H`` share no row are perturbed together
        (Curtis, Powell and Reid's compression of a sparse Jacobian). The
        pattern is found once per plant, on first use, at a generic shape (the
        rest with every joint moved by a seeded random amount), and taken
        symmetric. Up to ``DENSE_JOINTS`` joints it is that of one full
        central difference, joint by joint (every row a joint changes, even by
        round-off); beyond, of strided differences at a shape a hundredth of a
        segment from the rest: the joints of one kind (x, y, twist) every 24
        positions along the rod moved together, each row that changes by more
        than the round-off of its own force given to the nearest moved joint,
        in O(n) force evaluations, and every pair of joints within three
        positions of each other (the forces are local). The greedy colouring of
        the columns is the same either way.
        """
        if self._groups is None:
            m = self._model
            nv = m.nv
            h = self._fd_steps()
            rng = np.random.default_rng(0)
            generic = m.qpos0 + rng.uniform(-1.0, 1.0, nv) * 1e4 * h  # 1 % of L, 0.01 rad
            mocap = np.zeros((m.nmocap, 3))
            mocap[self._mocap, :2] = self.rest[self.constrained]
            if nv <= DENSE_JOINTS:
                every_row = np.arange(nv)
                one_at_a_time = [(np.array([j]), [every_row]) for j in range(nv)]
                dense = self._differences(generic, mocap, one_at_a_time) != 0.0
                rows, cols = np.nonzero(dense)
            else:  # a generic shape a hundredth of a segment from the rest (1 % of L is many)
                seg = float(self._l.mean())
                generic = m.qpos0 + rng.uniform(-1.0, 1.0, nv) * np.where(
                    h < 1e-6, 0.01, 0.01 * seg
                )
                generic[~np.isin(np.arange(nv), self._slides)] = (
                    m.qpos0 + rng.uniform(-1.0, 1.0, nv) * 0.01
                )[~np.isin(np.arange(nv), self._slides)]
                rows, cols = self._strided_pattern(generic, mocap, h)
            pattern = sp.coo_matrix(
                (np.ones(rows.size, dtype=bool), (rows, cols)), shape=(nv, nv)
            ).tocsc()
            pattern = (pattern + pattern.T + sp.identity(nv, dtype=bool, format="csc")).tocsc()
            pattern.sort_indices()
            touched = [
                pattern.indices[pattern.indptr[j] : pattern.indptr[j + 1]] for j in range(nv)
            ]
            groups: list[list[int]] = []
            covered: list[NDArray[np.bool_]] = []
            for j in range(nv):  # greedy colouring: the first group none of whose rows j touches
                for g, cov in zip(groups, covered):
                    if not cov[touched[j]].any():
                        g.append(j)
                        cov[touched[j]] = True
                        break
                else:
                    groups.append([j])
                    cov = np.zeros(nv, dtype=bool)
                    cov[touched[j]] = True
                    covered.append(cov)
            self._groups = [(np.array(g), [touched[j] for j in g]) for g in groups]
        return self._groups

    def _strided_pattern(self, qpos, mocap, h) -> tuple[NDArray[np.int_], NDArray[np.int_]]:
        """The sparsity pattern of ``H`` from strided central differences (see :meth:`_fd_groups`)."""
        pos = self._joint_positions()
        kind = np.zeros(pos.size, dtype=int)
        kind[self._qadr + 1] = 1
        twist = np.ones(pos.size, dtype=bool)
        twist[self._slides] = False
        kind[twist] = 2
        stride = 24
        rows_out, cols_out = [], []
        x = qpos.copy()
        slot = np.floor(pos).astype(int) % stride
        for k in range(3):
            for r in range(stride):
                cols = np.flatnonzero((kind == k) & (slot == r))
                if not cols.size:
                    continue
                x[cols] = qpos[cols] + h[cols]
                fp = self._forces(x, mocap)
                x[cols] = qpos[cols] - h[cols]
                fm = self._forces(x, mocap)
                x[cols] = qpos[cols]
                # a change above the round-off of the row's own force is a coupling
                change = np.abs(fp - fm)
                rows = np.flatnonzero(change > 1e3 * _EPS * np.maximum(np.abs(fp), np.abs(fm)))
                if not len(rows):
                    continue
                # each changed row to the nearest moved joint along the rod
                order = np.argsort(pos[cols])
                sorted_pos = pos[cols][order]
                at = np.clip(np.searchsorted(sorted_pos, pos[rows]), 1, max(cols.size - 1, 1))
                left = np.clip(at - 1, 0, cols.size - 1)
                right = np.clip(at, 0, cols.size - 1)
                pick = np.where(
                    np.abs(sorted_pos[left] - pos[rows]) <= np.abs(sorted_pos[right] - pos[rows]),
                    left,
                    right,
                )
                rows_out.append(np.asarray(rows))
                cols_out.append(cols[order][pick])
        # and every pair of joints within 3 positions of each other (a node's force depends on
        # the nodes and edges next to it, whatever the shape)
        order = np.argsort(pos, kind="stable")
        ps = pos[order]
        reach = int((np.searchsorted(ps, ps + 3.0, side="right") - np.arange(ps.size)).max())
        for shift in range(1, reach):
            a, b = order[:-shift], order[shift:]
            near = np.abs(pos[a] - pos[b]) <= 3.0
            rows_out += [a[near], b[near]]
            cols_out += [b[near], a[near]]
        return np.concatenate(rows_out), np.concatenate(cols_out)

    def _differences(self, qpos, mocap, groups) -> NDArray[np.float64] | sp.csc_matrix:
        """``-df/dqpos`` by central differences, the joints of each group moved together.

        ``groups`` pairs the joints moved together with the rows each one sets
        (see :meth:`_fd_groups`); other entries are zero. Dense up to
        ``DENSE_JOINTS`` joints (and for the joint-by-joint pattern itself),
        sparse beyond.
        """
        nv = self._model.nv
        h = self._fd_steps()
        dense = nv <= DENSE_JOINTS or len(groups) == nv
        H = np.zeros((nv, nv)) if dense else None
        I, J, V = [], [], []
        x = qpos.copy()
        for cols, rows in groups:
            x[cols] = qpos[cols] + h[cols]
            fp = self._forces(x, mocap)
            x[cols] = qpos[cols] - h[cols]
            fm = self._forces(x, mocap)
            x[cols] = qpos[cols]
            for j, r in zip(cols, rows):
                if dense:
                    H[r, j] = (fm[r] - fp[r]) / (2.0 * h[j])
                else:
                    I.append(r)
                    J.append(np.full(len(r), j))
                    V.append((fm[r] - fp[r]) / (2.0 * h[j]))
        if dense:
            return H
        return sp.csc_matrix(
            (np.concatenate(V), (np.concatenate(I), np.concatenate(J))), shape=(nv, nv)
        )

    def _stiffness(self) -> tuple[NDArray[np.float64] | sp.csc_matrix, NDArray[np.float64]]:
        """``H = -df/dqpos`` (symmetrised) and ``B = df/d(constrained positions)`` at MuJoCo's state.

        Central differences of :meth:`_forces` (every joint is one degree of
        freedom, so ``qpos`` and the forces share their indices), the joints of
        one of :meth:`_fd_groups` moved together: each column is the one a
        difference of that joint alone gives, at a fifth of the evaluations.
        ``H`` is dense up to ``DENSE_JOINTS`` joints, sparse beyond.
        """
        d = self._data
        qpos, mocap = d.qpos.copy(), d.mocap_pos.copy()
        nv = self._model.nv
        H = self._differences(qpos, mocap, self._fd_groups())
        step = 1e-6 * self.rest_length()
        B = np.empty((nv, 2 * len(self.constrained)))
        for k, body in enumerate(self._mocap):
            for axis in (0, 1):
                mocap[body, axis] += step
                fp = self._forces(qpos, mocap)
                mocap[body, axis] -= 2.0 * step
                fm = self._forces(qpos, mocap)
                mocap[body, axis] += step
                B[:, 2 * k + axis] = (fp - fm) / (2.0 * step)
        return 0.5 * (H + H.T), B

    def equilibrium_jacobian(self) -> NDArray[np.float64]:
        """Derivative of the equilibrium shape with respect to the constrained positions, ``(2n, 2n_c)``.

        By implicit differentiation of MuJoCo's force balance ``f(q, q_c) = 0``
        at the current (settled) shape: ``dq_f/dq_c = H^-1 B`` with ``H =
        -df/dq`` and ``B = df/dq_c`` central differences of MuJoCo's passive
        forces (no settle is run). Rows of the constrained nodes are the
        identity; columns follow ``constrained`` (x then y of each node). The
        counterpart of eq. (9) for MuJoCo's rod, as
        :meth:`asap.ElasticRod.equilibrium_jacobian` is for the elastic rod.

        Cost: ``H`` takes two force evaluations per group of joints moved
        together (about 35 groups, whatever the rod's length) and ``B`` four per
        constrained node, each evaluation a quarter of a MuJoCo step: about as
        much as 30 steps for a rod of 40 nodes held at two. The first call also
        finds the groups: up to ``DENSE_JOINTS`` joints (about 200 nodes)
        one difference per joint and a dense solve (time quadratic and cubic in
        the number of joints, memory quadratic), beyond it strided differences
        and a sparse solve, linear in the number of nodes in time and memory
        (besides the ``2n x 2n_c`` result).

        Returns
        -------
        numpy.ndarray
            ``(2n, 2 len(constrained))`` Jacobian (unit-free).

        Raises
        ------
        PlantError
            If MuJoCo's stiffness at the current shape is singular.
        """
        if not self.free.size:
            return self._response(dofs(self.free), np.empty((0, 2 * len(self.constrained))))
        H, B = self._stiffness()
        if sp.issparse(H):
            try:
                X = spla.splu(sp.csc_matrix(H)).solve(B)
            except RuntimeError as exc:
                raise PlantError(
                    "MuJoCo's stiffness is singular at the rod's current shape"
                ) from exc
            if not np.all(np.isfinite(X)):
                raise PlantError("MuJoCo's stiffness is singular at the rod's current shape")
        else:
            try:
                X = np.linalg.solve(H, B)
            except np.linalg.LinAlgError as exc:
                raise PlantError(
                    "MuJoCo's stiffness is singular at the rod's current shape"
                ) from exc
        return self._response(dofs(self.free), X[self._slides])

    def is_saddle(self) -> bool:
        """Whether the current shape is a saddle: MuJoCo's stiffness there has a negative eigenvalue.

        ``H`` as :meth:`equilibrium_jacobian` takes it (so it costs about as much
        as 30 steps); an eigenvalue below ``-1e-9`` of its largest diagonal entry
        counts (the twist joints of a planar rod leave a zero one). Tested by a
        Cholesky factorisation of ``H`` shifted by that threshold, of the matrix
        in reverse Cuthill-McKee order as a banded one: linear in the number of
        nodes.

        Returns
        -------
        bool
            True if the rod stands on a saddle.
        """
        if not self.free.size:
            return False
        H, _ = self._stiffness()
        H = sp.csr_matrix(H)
        shift = 1e-9 * max(float(np.abs(H.diagonal()).max()), np.finfo(float).tiny)
        order = np.argsort(self._joint_positions(), kind="stable")  # along the rod: banded
        P = (H[order][:, order] + shift * sp.identity(H.shape[0], format="csr")).tocoo()
        bw = int(np.max(P.col - P.row)) if P.nnz else 0
        ab = np.zeros((bw + 1, P.shape[0]))
        upper = P.col >= P.row
        ab[bw + P.row[upper] - P.col[upper], P.col[upper]] = P.data[upper]
        return not _banded_positive_definite(ab)

    def reset(self) -> None:
        """Return to the rest shape (MuJoCo's state too; the next settle starts there)."""
        super().reset()
        self._warm = None
        mujoco.mj_resetData(self._model, self._data)
        self._set_regularization(np.full(self.free.size, self.regularization))
