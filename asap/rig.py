"""Who holds the rod, and how: the grippers, the anchors and the gripper state.

A :class:`Rig` is the paper's gripped set (Sect. III, before eq. (6)) made
explicit. It says which nodes position grippers hold (law (11)), which
adjacent node pairs pose grippers hold (law (13), eq. (12)), which nodes are
anchored, and whether the rod is a closed ring. Controllers, plants, the
closed loop, the plots and the benchmark all read the roles from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_array, as_count, as_flag, as_nodes, as_points, as_rest, disjoint
from .geometry import gripped_nodes_from_pose, gripper_pose
from .model import check_pinned

__all__ = ["Rig"]


def _node_tuple(nodes: object, name: str) -> tuple[int, ...]:
    # structural checks that need no rod: integers, not negative, no repeats
    return tuple(as_nodes(nodes, name, n=2**62, allow_empty=True))


def _node_count(n: object) -> int:
    # the rod size a factory is given: a whole number of at least 3 nodes
    return as_count(n, "n (the number of nodes of the rod)", minimum=3)


def _pair_tuple(grippers: object) -> tuple[tuple[int, int], ...]:
    if grippers is None:
        return ()
    if isinstance(grippers, (str, bytes)):
        raise ValueError(f"grippers must be a list of node pairs (i, i+1), got {grippers!r}")
    try:
        pairs = [tuple(p) for p in grippers]  # type: ignore[union-attr]
    except TypeError as exc:
        raise ValueError(
            f"grippers must be a list of node pairs (i, i+1), got {grippers!r}"
        ) from exc
    out: list[tuple[int, int]] = []
    for p in pairs:
        if len(p) != 2:
            raise ValueError(f"gripper {p!r} must hold exactly two adjacent nodes (i, i+1)")
        i, j = as_nodes(p, "gripper", n=2**62)
        for k in (i, j):
            if any(k in q for q in out):
                raise ValueError(f"node {k} is held by two grippers")
        out.append((i, j))
    return tuple(out)


@dataclass(frozen=True)
class Rig:
    """The grasp: which nodes the robots hold (and how) and which are anchored.

    Exactly one kind of gripper is used: ``gripped`` nodes held by position
    grippers (the robot sets their positions; law (11)), or ``grippers``, pairs
    of adjacent nodes ``(i, i+1)`` each held by a pose gripper that also sets
    its orientation (law (13), with J_gp of eq. (12)). ``anchored`` nodes are
    fixed in place: they belong to the paper's gripped set with zero velocity.

    Parameters
    ----------
    gripped : sequence of int, optional
        Nodes held by position grippers.
    grippers : sequence of (int, int), optional
        Node pairs held by pose grippers.
    anchored : sequence of int, optional
        Nodes fixed in place.
    closed : bool, optional
        Whether the rod is a closed ring (a pose gripper may then hold the
        pair ``(n - 1, 0)`` across the seam).

    Raises
    ------
    ValueError
        If both or neither kind of gripper is given, a node is listed twice or
        in two roles, or a pose gripper does not hold two nodes.

    Examples
    --------
    >>> import asap
    >>> rig = asap.Rig.clamped(50)      # nodes 0, 1 clamped, a pose gripper at (48, 49)
    >>> rig.law, rig.constrained
    (13, (48, 49, 0, 1))
    """

    gripped: tuple[int, ...] = ()
    grippers: tuple[tuple[int, int], ...] = ()
    anchored: tuple[int, ...] = ()
    closed: bool = False

    def __post_init__(self) -> None:
        gripped = _node_tuple(self.gripped, "gripped")
        grippers = _pair_tuple(self.grippers)
        anchored = _node_tuple(self.anchored, "anchored")
        if bool(gripped) == bool(grippers):
            raise ValueError(
                "give exactly one of gripped= (position-only grippers, law (11)) or "
                "grippers= (pose grippers holding node pairs, law (13))"
            )
        disjoint(gripped=gripped + tuple(i for p in grippers for i in p), anchored=anchored)
        object.__setattr__(self, "gripped", gripped)
        object.__setattr__(self, "grippers", grippers)
        object.__setattr__(self, "anchored", anchored)
        object.__setattr__(self, "closed", as_flag(self.closed, "closed"))

    # -- factories ---------------------------------------------------------------------
    @classmethod
    def both_ends(cls, n: int) -> Rig:
        """Position grippers at the two end nodes, law (11): the paper's simulation (Sect. V-A)."""
        n = _node_count(n)
        return cls(gripped=(0, n - 1))

    @classmethod
    def clamped(cls, n: int, end: str = "first") -> Rig:
        """One clamped end and a pose gripper at the other, law (13): the paper's robot (Sect. V-B).

        ``end="first"`` clamps nodes (0, 1) and grips (n-2, n-1); ``"last"`` the reverse.
        """
        n = _node_count(n)
        if end == "first":
            return cls(grippers=((n - 2, n - 1),), anchored=(0, 1))
        if end == "last":
            return cls(grippers=((0, 1),), anchored=(n - 1, n - 2))
        raise ValueError(f"end must be 'first' or 'last', got {end!r}")

    @classmethod
    def pose_ends(cls, n: int) -> Rig:
        """Two pose grippers, one at each end: (0, 1) and (n-2, n-1), law (13)."""
        n = _node_count(n)
        return cls(grippers=((0, 1), (n - 2, n - 1)))

    @classmethod
    def ring(cls, n: int, count: int = 2, pose: bool = False) -> Rig:
        """``count`` grippers evenly spaced on a closed ring of ``n`` nodes.

        Position grippers at nodes ``round(k n / count)``, or (with ``pose``) pose
        grippers holding those nodes and their successors.
        """
        n = _node_count(n)
        count = as_count(count, "count (the number of grippers)", minimum=1)
        pose = as_flag(pose, "pose")
        if (2 if pose else 1) * count > n:
            raise ValueError(
                f"a ring of {n} nodes cannot hold {count} {'pose ' if pose else ''}grippers "
                f"({'two nodes' if pose else 'one node'} each, no node held twice)"
            )
        at = [int(round(k * n / count)) % n for k in range(count)]
        if pose:
            return cls(grippers=tuple((i, (i + 1) % n) for i in at), closed=True)
        return cls(gripped=tuple(at), closed=True)

    # -- what it knows -------------------------------------------------------------------
    @property
    def law(self) -> int:
        """11 for position grippers, 13 for pose grippers."""
        return 13 if self.grippers else 11

    @property
    def held(self) -> tuple[int, ...]:
        """The nodes the grippers hold, gripper by gripper (a pair per pose gripper)."""
        if self.grippers:
            return tuple(i for p in self.grippers for i in p)
        return self.gripped

    @property
    def constrained(self) -> tuple[int, ...]:
        """Every node whose position is imposed, in the plants' order: held, then anchored."""
        return self.held + self.anchored

    @property
    def n_grippers(self) -> int:
        return len(self.grippers) if self.grippers else len(self.gripped)

    @property
    def gripper_dof(self) -> int:
        """Coordinates a gripper's state has: 2 ``[x, y]`` (law (11)) or 3 ``[x, y, beta]`` (13)."""
        return 3 if self.grippers else 2

    @property
    def state_size(self) -> int:
        """Length of the stacked gripper velocity of law (11) or (13)."""
        return self.n_grippers * self.gripper_dof

    def check(self, rest: ArrayLike, servoed: Sequence[int] | None = None) -> NDArray[np.float64]:
        """Validate the rig against a rest shape; return the validated rest shape (a copy).

        Checks every node is on the rod, that a pose gripper's nodes are adjacent
        (across the seam for a ring), that no servoed node is also held or
        anchored, and that the held and anchored nodes pin the shape
        (:func:`asap.check_pinned`: eq. (9) exists).

        Parameters
        ----------
        rest : array_like
            ``(n, 2)`` rest shape.
        servoed : sequence of int, optional
            Servoed nodes to check against the rig's roles.

        Returns
        -------
        numpy.ndarray
            The rest shape as a float ``(n, 2)`` array.

        Raises
        ------
        ValueError
            With a sentence naming the node and the problem.
        """
        c = as_rest(rest, self.closed)
        n = len(c)
        as_nodes(self.gripped, "gripped", n, allow_empty=True)
        as_nodes(self.anchored, "anchored", n, allow_empty=True)
        for i, j in self.grippers:
            as_nodes((i, j), "gripper", n)
            if not (abs(i - j) == 1 or (self.closed and abs(i - j) == n - 1)):
                raise ValueError(
                    f"gripper ({i}, {j}) does not hold two adjacent nodes: a pose gripper "
                    "holds a pair (i, i+1)"
                )
        if servoed is not None:
            sv = as_nodes(servoed, "servoed", n)
            disjoint(servoed=sv, gripped=self.held, anchored=self.anchored)
        check_pinned(c, self.constrained, closed=self.closed)
        return c

    def order_for(self, constrained: Sequence[int]) -> NDArray[np.int_] | None:
        """Indices that reorder :attr:`constrained` positions into a plant's ``constrained`` order.

        None when the orders agree. Raises ValueError if the plant constrains other nodes
        (or they are not node numbers).
        """
        pc = as_nodes(constrained, "the plant's constrained nodes", n=2**62)
        rc = list(self.constrained)
        if sorted(pc) != sorted(rc):
            raise ValueError(
                f"the plant constrains nodes {sorted(pc)} but the rig holds {list(self.held)} "
                f"and anchors {list(self.anchored)}: they must be the same nodes"
            )
        if pc == rc:
            return None
        where = {node: k for k, node in enumerate(rc)}
        return np.array([where[node] for node in pc])

    def _whole_rod(self, shape: object, name: str) -> NDArray[np.float64]:
        """``shape`` as ``(n, 2)`` points, refused if the rig holds or anchors a node beyond it."""
        q = as_points(shape, name)
        nodes = self.held + self.anchored
        if nodes and max(nodes) >= len(q):
            raise ValueError(
                f"{name} has {len(q)} nodes, but the rig holds or anchors node {max(nodes)}: "
                "give the shape of the whole rod"
            )
        return q

    def grip_lengths(self, shape: ArrayLike) -> NDArray[np.float64]:
        """Distance between the two nodes of each pose gripper in ``shape`` (empty for law (11)).

        Raises ValueError if ``shape`` is not a finite ``(n, 2)`` array holding every node
        the rig holds or anchors.
        """
        q = self._whole_rod(shape, "shape")
        return np.array([float(np.hypot(*(q[j] - q[i]))) for i, j in self.grippers])

    def state(self, q: ArrayLike) -> NDArray[np.float64]:
        """The grippers' state in the shape ``q``.

        Parameters
        ----------
        q : array_like
            ``(n, 2)`` shape.

        Returns
        -------
        numpy.ndarray
            ``(n_g, 2)`` gripped-node positions (law (11)) or ``(n_e, 3)`` gripper poses
            ``[x, y, beta]`` (law (13), :func:`asap.gripper_pose`).

        Raises
        ------
        ValueError
            If ``q`` is not a finite ``(n, 2)`` array holding every node the rig holds
            or anchors, or a pose gripper's two nodes coincide.
        """
        x = self._whole_rod(q, "shape q")
        if self.grippers:
            return np.array([gripper_pose(x[i], x[j]) for i, j in self.grippers])
        return x[list(self.gripped)].copy()

    def positions(
        self, state: ArrayLike, shape: ArrayLike, grip_lengths: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """Positions of the :attr:`constrained` nodes for a gripper state.

        Held nodes come from ``state`` (a pose gripper places its two nodes with
        :func:`asap.gripped_nodes_from_pose`, the map whose derivative is eq. (12));
        anchored nodes stay where they are in ``shape`` (the rest shape or the
        current one).

        Parameters
        ----------
        state : array_like
            ``(n_g, 2)`` or ``(n_e, 3)`` gripper state, as :meth:`state` returns.
        shape : array_like
            ``(n, 2)`` shape giving the anchored nodes' positions.
        grip_lengths : array_like, optional
            Distances between each pose gripper's two nodes; default: measured in ``shape``.

        Returns
        -------
        numpy.ndarray
            ``(len(constrained), 2)`` positions, in the order of :attr:`constrained`.

        Raises
        ------
        ValueError
            If ``shape`` does not hold every node the rig holds or anchors, ``state``
            is not ``(n_grippers, gripper_dof)`` finite numbers, or ``grip_lengths`` is
            not one positive distance per pose gripper.
        """
        q = self._whole_rod(shape, "shape")
        st = as_array(state, "gripper state")
        if st.shape != (self.n_grippers, self.gripper_dof):
            raise ValueError(
                f"the gripper state must have shape ({self.n_grippers}, {self.gripper_dof}), "
                f"got {np.shape(state)}"
            )
        if grip_lengths is None:
            lengths = self.grip_lengths(q)
        else:
            lengths = as_array(grip_lengths, "grip_lengths").ravel()
            if lengths.shape != (len(self.grippers),) or np.any(lengths <= 0):
                raise ValueError(
                    f"grip_lengths must be {len(self.grippers)} positive distances, one per pose "
                    f"gripper, got {np.shape(grip_lengths)} {lengths.tolist()[:6]}"
                )
        return self.place(st, q[list(self.anchored)], lengths)

    def place(
        self, state: NDArray[np.float64], anchors: NDArray[np.float64], lengths: Sequence[float]
    ) -> NDArray[np.float64]:
        """:meth:`positions` for validated arrays: the loop's per-step form (no checks)."""
        if self.grippers:
            held = np.concatenate(
                [gripped_nodes_from_pose(state[h], lengths[h]) for h in range(len(state))]
            )
        else:
            held = state
        return np.vstack([held, anchors]) if len(anchors) else np.array(held, dtype=float)

    def settle(
        self,
        plant,
        state: NDArray[np.float64],
        anchors: NDArray[np.float64],
        lengths: Sequence[float],
    ) -> NDArray[np.float64]:
        """The plant's equilibrium with its held nodes where the grippers' ``state`` puts them.

        :meth:`place` (eq. (12) for pose grippers), reordered into the plant's
        ``constrained`` order (:meth:`order_for`), then ``plant.equilibrium``.

        Parameters
        ----------
        plant : Plant
            A plant constraining this rig's nodes.
        state : numpy.ndarray
            ``(n_g, 2)`` gripped-node positions or ``(n_e, 3)`` gripper poses.
        anchors : numpy.ndarray
            ``(n_a, 2)`` positions of the anchored nodes.
        lengths : sequence of float
            Rest distance between each pose gripper's two nodes (empty for law (11)).

        Returns
        -------
        numpy.ndarray
            ``(n, 2)`` the plant's new shape.
        """
        placed = self.place(state, anchors, lengths)
        perm = self.order_for(plant.constrained)
        return plant.equilibrium(placed if perm is None else placed[perm])
