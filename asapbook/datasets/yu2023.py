"""Yu et al.'s Obi rods: the planar training data of their T-RO 2023 paper, in the book's frames.

M. Yu, K. Lv, H. Zhong, S. Song and X. Li, "Global model learning for large
deformation control of elastic deformable linear objects: an efficient and
adaptive approach", IEEE Transactions on Robotics, 2023, published their
training data with the code (``github.com/Mingrui-Yu/shape_control_DLO_2``, MIT
licence). Each file is one continuous run, recorded at 10 Hz in Unity with the
Obi rod simulator, of a rod lying in the x-y plane whose two ends are held by
end effectors moved at random: 40 constant actions of 150 rows each. The book
vendors the planar runs of DLOs 1-5 and the 100 planar and 100 3-D desired
shapes in ``data/external/yu2023/`` (see its README); DLOs 6-10 are left out.

A row of a file is a state of 117 values (Yu et al.'s layout, checked against
the data):

======== ==================================================================
columns  content
======== ==================================================================
0        the rod's nominal length [m]
1-30     10 features (x, y, z) [m], uniform along the rod; 0 and 9 on the ends
31-37    left end effector: position (3) [m], quaternion (x, y, z, w)
38-44    right end effector: position, quaternion
45-74    feature velocities [m/s]: row t+1 holds (f[t+1] - f[t]) / 0.1
75-80    left end effector: linear [m/s], angular velocity [2 pi rad/s]
81-86    right end effector: linear, angular velocity
87-116   desired positions of the 10 features [m]
======== ==================================================================

The book's frames (:func:`gripper_angle`, :func:`planar_twist`,
:func:`shift_twist`, :func:`gripper_state`, :func:`gripper_velocity`): an end
effector turned by ``psi`` about z (quaternion ``(0, 0, sin psi/2, cos psi/2)``)
carries its local +y axis, the rod's tangent, to ``(-sin psi, cos psi) =
(cos(psi + pi/2), sin(psi + pi/2))``, so the book's gripper angle, the direction
of the gripped pair of nodes (eq. (12)), is ``beta = psi + pi/2``; both end
effectors' +y axes point the way the features are numbered. A stored angular
velocity ``w`` is ``omega / (2 pi)``. The twist ``(v, omega)`` is that of the end
effector's point, the rod's end; a point ``p`` it carries moves at ``v + omega S
(p - p_ee)``, ``S`` the quarter turn of Sect. III.

The stored feature velocities are the simulator's own: they agree with the
differences of the stored positions to a median 0.1-0.7 % but differ by more
than 5 % on 3-12 % of the rows, most of all while the rod snaps. The book's
predictions are compared with the differences of positions, the motion a
camera would see.
"""

from __future__ import annotations

import hashlib
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "ANGULAR_UNIT",
    "ARCHIVE",
    "BLOCK",
    "COMMIT",
    "DLOS",
    "DT",
    "HELD_OUT",
    "N_FEATURES",
    "SHA256",
    "SOURCE",
    "WIDTH",
    "Run",
    "action_blocks",
    "archive_checksums",
    "desired_shapes",
    "gripper_angle",
    "gripper_state",
    "gripper_velocity",
    "load",
    "parse_states",
    "planar_twist",
    "read_states",
    "shift_twist",
]

#: The repository the data come from, and the commit the vendored files were taken at.
SOURCE = "https://github.com/Mingrui-Yu/shape_control_DLO_2"
COMMIT = "a70e16aa39b8388a75d0147afe80bf69c2c53993"
#: The planar rods vendored (``data/train_data/2D/state_<k>.npy``).
DLOS = (1, 2, 3, 4, 5)
#: The planar rods of the source left out of the book, as a held-out check.
HELD_OUT = (6, 7, 8, 9, 10)
#: Values per state row.
WIDTH = 117
#: Feature points along the rod (0 and 9 on the end effectors).
N_FEATURES = 10
#: Time between rows [s] (10 Hz).
DT = 0.1
#: Rows per constant action.
BLOCK = 150
#: A stored angular velocity is in units of this many rad/s.
ANGULAR_UNIT = 2 * np.pi
#: The vendored archive: one ``.npy`` member per original file, byte for byte.
ARCHIVE = Path(__file__).resolve().parents[2] / "data" / "external" / "yu2023" / "yu2023.npz"
#: SHA-256 of each original file (path in the source repository), = of its archive member.
SHA256 = {
    "data/train_data/2D/state_1.npy": (
        "688e55d942e66554ea711673d4c578ad78a0e88c3591871b96d42dfc0aac3d23"
    ),
    "data/train_data/2D/state_2.npy": (
        "855bdbe57bd5b185363c2af8e590f31c84ebf795733fd102ee02a89f1a92cd25"
    ),
    "data/train_data/2D/state_3.npy": (
        "fa3b07827217ecd4bb40d18dfe3d40d68fc289eef57123182b70c166cdeaaa12"
    ),
    "data/train_data/2D/state_4.npy": (
        "fad185f1b61ac7e70730dbe511390fe53b42d5e384989f1d1a133543fb9b09ad"
    ),
    "data/train_data/2D/state_5.npy": (
        "5232779217b477b9d456bb14a1a980d26f56e5aaf87e8cc8596d1822f4c1b448"
    ),
    "env_dlo/env_2D_Data/StreamingAssets/desired_shape/2D/desired_positions.npy": (
        "4debbe578ccab4e5e3d5700d960fffe115602f9e673f061d3e48ef94918afd65"
    ),
    "env_dlo/env_2D_Data/StreamingAssets/desired_shape/3D/desired_positions.npy": (
        "8888ea363a88443b99ce23ab567e693d7446b1aaadf476457db7fd0d23ae657a"
    ),
}
#: Archive member of each original file.
MEMBERS = {
    **{f"data/train_data/2D/state_{k}.npy": f"state_{k}.npy" for k in DLOS},
    **{
        f"env_dlo/env_2D_Data/StreamingAssets/desired_shape/{d}/desired_positions.npy": (
            f"desired_positions_{d}.npy"
        )
        for d in ("2D", "3D")
    },
}

# the columns of a state row
_LENGTH = 0
_FEATURES = slice(1, 31)
_POSITION = (slice(31, 34), slice(38, 41))
_QUATERNION = (slice(34, 38), slice(41, 45))
_FEATURE_VELOCITY = slice(45, 75)
_LINEAR = (slice(75, 78), slice(81, 84))
_ANGULAR = (slice(78, 81), slice(84, 87))
_DESIRED = slice(87, 117)
_SIDES = ("left", "right")

#: Largest distance of a point from the x-y plane [m] in a planar file.
PLANE_TOL = 0.01
#: Largest distance of feature 0 (9) from the left (right) end effector [m].
END_TOL = 0.01
#: Largest deviation of a quaternion's norm from 1, and of its tilt out of the plane.
QUATERNION_TOL = 1e-4
#: Largest difference [m] between a row's linear velocity times DT and the last position step.
STEP_TOL = 1e-5
#: Largest difference [rad] between a row's angular velocity times DT and the last turn.
TURN_TOL = 5e-3
#: Largest change of an end effector's twist inside an action block.
ACTION_TOL = 1e-6

_S = np.array([[0.0, -1.0], [1.0, 0.0]])


def _field(column: int) -> str:
    """What column ``column`` of a state row holds, in words."""
    if column == _LENGTH:
        return "the rod's length"
    if column < _FEATURES.stop:
        i, c = divmod(column - 1, 3)
        return f"feature {i}'s {'xyz'[c]}"
    for side, pos, quat, lin, ang in zip(_SIDES, _POSITION, _QUATERNION, _LINEAR, _ANGULAR):
        for sl, what in (
            (pos, "position"),
            (quat, "quaternion"),
            (lin, "linear velocity"),
            (ang, "angular velocity"),
        ):
            if sl.start <= column < sl.stop:
                comp = "xyzw"[column - sl.start]
                return f"the {side} end effector's {what} ({comp})"
    if column < _FEATURE_VELOCITY.stop:
        i, c = divmod(column - _FEATURE_VELOCITY.start, 3)
        return f"feature {i}'s velocity ({'xyz'[c]})"
    i, c = divmod(column - _DESIRED.start, 3)
    return f"feature {i}'s desired position ({'xyz'[c]})"


def _angle(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.arctan2(v[..., 1], v[..., 0])


def _wrap(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _quaternion_error(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per row, how far a quaternion ``(x, y, z, w)`` is from a unit turn about z."""
    norm = np.linalg.norm(q, axis=1)
    ok = norm > 0
    unit = np.where(ok[:, None], q / np.where(ok, norm, 1.0)[:, None], [0.0, 0.0, 0.0, 1.0])
    tilt = np.abs(Rotation.from_quat(unit).apply([0.0, 0.0, 1.0])[:, :2]).max(axis=1)
    return np.where(ok, np.maximum(np.abs(norm - 1), tilt), np.inf)


def gripper_angle(quaternions: ArrayLike) -> NDArray[np.float64]:
    """The book's gripper angle ``beta`` (eq. (12)) of end effectors turned about z.

    The end effector's local +y axis is the rod's tangent; turned by ``psi``
    about z it points at angle ``psi + pi/2``, so ``beta = psi + pi/2``,
    wrapped to ``[-pi, pi)``.

    Parameters
    ----------
    quaternions : array_like
        ``(..., 4)`` unit quaternions ``(x, y, z, w)`` (SciPy's order, the data's).

    Returns
    -------
    numpy.ndarray
        ``(...)`` angles [rad].

    Raises
    ------
    ValueError
        If a quaternion is not of unit norm or turns the end effector out of
        the x-y plane.

    Examples
    --------
    >>> float(gripper_angle([0.0, 0.0, 0.0, 1.0]).round(4))  # +y is the tangent
    1.5708
    """
    q = np.asarray(quaternions, dtype=float)
    if q.shape[-1:] != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"quaternions must be finite (..., 4) arrays (x, y, z, w), got {q.shape}")
    flat = q.reshape(-1, 4)
    err = _quaternion_error(flat)
    bad = np.flatnonzero(err > QUATERNION_TOL)
    if bad.size:
        raise ValueError(
            f"quaternion {bad[0]} ({flat[bad[0]].tolist()}) is not a unit quaternion turning "
            "about z: the planar end effectors only turn in the x-y plane"
        )
    rot = Rotation.from_quat(flat)
    beta = _wrap(_angle(rot.apply([0.0, 1.0, 0.0])))
    return beta.reshape(q.shape[:-1])


def planar_twist(linear: ArrayLike, angular: ArrayLike) -> NDArray[np.float64]:
    """The planar twist ``[v_x, v_y, omega]`` [m/s, m/s, rad/s] of stored velocities.

    ``omega = 2 pi w_z``: the data store angular velocities in units of
    ``2 pi`` rad/s (:data:`ANGULAR_UNIT`).

    Parameters
    ----------
    linear : array_like
        ``(..., 3)`` linear velocities [m/s].
    angular : array_like
        ``(..., 3)`` angular velocities [2 pi rad/s].

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` twists.

    Raises
    ------
    ValueError
        If the shapes differ or a twist leaves the x-y plane (a linear z or an
        angular x or y component above 1e-9).
    """
    v = np.asarray(linear, dtype=float)
    w = np.asarray(angular, dtype=float)
    if v.shape != w.shape or v.shape[-1:] != (3,):
        raise ValueError(
            f"linear and angular velocities must both be (..., 3), got {v.shape} and {w.shape}"
        )
    off = max(np.abs(v[..., 2]).max(initial=0.0), np.abs(w[..., :2]).max(initial=0.0))
    if off > 1e-9:
        raise ValueError(
            f"a twist leaves the x-y plane (an out-of-plane component of {off:.3g}): "
            "the planar data move the end effectors in the plane only"
        )
    return np.concatenate([v[..., :2], ANGULAR_UNIT * w[..., 2:3]], axis=-1)


def shift_twist(twist: ArrayLike, from_point: ArrayLike, to_point: ArrayLike) -> NDArray:
    """A rigid body's planar twist referred from one of its points to another.

    A body turning at ``omega`` whose point ``a`` moves at ``v`` moves its point
    ``b`` at ``v + omega S (b - a)``, ``S`` the quarter turn of Sect. III; the
    angular velocity is the same.

    Parameters
    ----------
    twist : array_like
        ``(..., 3)`` twists ``[v_x, v_y, omega]`` at ``from_point``.
    from_point, to_point : array_like
        ``(..., 2)`` points [m].

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` twists at ``to_point``.
    """
    t = np.asarray(twist, dtype=float)
    a = np.asarray(from_point, dtype=float)
    b = np.asarray(to_point, dtype=float)
    if t.shape[-1:] != (3,) or a.shape[-1:] != (2,) or b.shape[-1:] != (2,):
        raise ValueError(
            f"twist must be (..., 3) and the points (..., 2), got {t.shape}, {a.shape}, {b.shape}"
        )
    v = t[..., :2] + t[..., 2:3] * ((b - a) @ _S.T)
    return np.concatenate([v, np.broadcast_to(t[..., 2:3], v.shape[:-1] + (1,))], axis=-1)


def _side(end: str) -> float:
    if end == "left":
        return 1.0
    if end == "right":
        return -1.0
    raise ValueError(f"end must be 'left' or 'right', got {end!r}")


def gripper_state(pose: ArrayLike, grip_length: float, end: str) -> NDArray[np.float64]:
    """The book's gripper state ``[x_g, y_g, beta]`` of an end effector at the rod's end.

    A pose gripper of the book holds two adjacent nodes ``l_g`` apart and sits at
    their midpoint (Sect. III-A); at the left end it holds nodes 0 and 1, the
    first at the end effector, so its midpoint is ``p + (l_g/2)(cos beta, sin
    beta)``; at the right end it holds nodes n-2 and n-1, the last at the end
    effector: ``p - (l_g/2)(cos beta, sin beta)``.

    Parameters
    ----------
    pose : array_like
        ``(..., 3)`` end-effector poses ``[x, y, beta]`` (position of the rod's end).
    grip_length : float
        Distance between the gripped nodes [m], positive.
    end : {"left", "right"}
        Which end the end effector holds.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` gripper states.
    """
    p = np.asarray(pose, dtype=float)
    if p.shape[-1:] != (3,):
        raise ValueError(f"pose must be (..., 3) [x, y, beta], got {p.shape}")
    if not (np.isfinite(grip_length) and grip_length > 0):
        raise ValueError(f"grip_length must be a positive length [m], got {grip_length!r}")
    t = np.stack([np.cos(p[..., 2]), np.sin(p[..., 2])], axis=-1)
    mid = p[..., :2] + _side(end) * 0.5 * grip_length * t
    return np.concatenate([mid, p[..., 2:3]], axis=-1)


def gripper_velocity(
    twist: ArrayLike, pose: ArrayLike, grip_length: float, end: str
) -> NDArray[np.float64]:
    """The book's gripper velocity ``[v_x, v_y, omega]`` (law (13)) of an end effector's twist.

    The twist of the end effector's point referred to the gripper's midpoint
    (:func:`gripper_state`) by :func:`shift_twist`.

    Parameters
    ----------
    twist : array_like
        ``(..., 3)`` planar twists at the end effector (:func:`planar_twist`).
    pose : array_like
        ``(..., 3)`` end-effector poses ``[x, y, beta]``.
    grip_length : float
        Distance between the gripped nodes [m].
    end : {"left", "right"}
        Which end.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` gripper velocities.
    """
    p = np.asarray(pose, dtype=float)
    mid = gripper_state(p, grip_length, end)
    return shift_twist(twist, p[..., :2], mid[..., :2])


def action_blocks(rows: int, block: int = BLOCK) -> NDArray[np.int_]:
    """The action each row's twist belongs to: ``(row - 1) // block``, and -1 for row 0.

    Row ``t + 1`` holds the twist applied from row ``t`` to ``t + 1``; the first
    action is applied from row 0, so rows 1 to ``block`` hold action 0.

    Parameters
    ----------
    rows : int
        Rows of the file.
    block : int, optional
        Rows per action.

    Returns
    -------
    numpy.ndarray
        ``(rows,)`` action indices.
    """
    if int(rows) != rows or rows < 1 or int(block) != block or block < 1:
        raise ValueError(f"rows and block must be positive integers, got {rows!r}, {block!r}")
    out = (np.arange(int(rows)) - 1) // int(block)
    out[0] = -1
    return out


@dataclass(frozen=True)
class Run:
    """One file of Yu et al.'s planar data in the book's frames (:func:`parse_states`).

    Attributes
    ----------
    name : str
        Where it came from (a file or an archive member).
    length : float
        The rod's nominal length [m].
    features : numpy.ndarray
        ``(T, 10, 2)`` feature positions [m].
    poses : numpy.ndarray
        ``(T, 2, 3)`` left and right end-effector poses ``[x, y, beta]`` [m, m, rad].
    twists : numpy.ndarray
        ``(T, 2, 3)`` their twists ``[v_x, v_y, omega]`` [m/s, m/s, rad/s]; row
        ``t + 1`` holds the twist applied from row ``t`` to ``t + 1`` (row 0: zero).
    feature_velocities : numpy.ndarray
        ``(T, 10, 2)`` the stored feature velocities [m/s].
    desired : numpy.ndarray
        ``(T, 10, 2)`` the stored desired feature positions [m].
    blocks : numpy.ndarray
        ``(T,)`` the action of each row's twist (:func:`action_blocks`).
    off_plane : float
        Largest distance of a feature from the x-y plane [m].
    """

    name: str
    length: float
    features: NDArray[np.float64]
    poses: NDArray[np.float64]
    twists: NDArray[np.float64]
    feature_velocities: NDArray[np.float64]
    desired: NDArray[np.float64]
    blocks: NDArray[np.int_]
    off_plane: float

    @property
    def rows(self) -> int:
        """Number of states."""
        return len(self.features)

    @property
    def actions(self) -> int:
        """Number of constant actions."""
        return int(self.blocks.max()) + 1


def _refuse(source: str, row: int, column: int | tuple[int, int, str], what: str) -> ValueError:
    """The error for a malformed file: which file, row and column(s), and what is wrong."""
    if isinstance(column, tuple):
        lo, hi, label = column
        where = f"columns {lo}-{hi} ({label})"
    else:
        where = f"column {column} ({_field(column)})"
    return ValueError(f"{source}: row {row}, {where}: {what}")


def parse_states(states: ArrayLike, source: str = "the states", block: int = BLOCK) -> Run:
    """Check an array of Yu et al.'s planar states and convert it to the book's frames.

    Parameters
    ----------
    states : array_like
        ``(T, 117)`` state rows (layout in the module's docstring), ``T >= 2``.
    source : str, optional
        Name of the file, for the error messages.
    block : int, optional
        Rows per constant action.

    Returns
    -------
    Run
        Features, end-effector poses (:func:`gripper_angle`) and twists
        (:func:`planar_twist`).

    Raises
    ------
    ValueError
        If the array is not ``(T, 117)`` of at least two rows, holds a value that
        is not finite, the length is not one positive value, a point leaves the
        x-y plane, a quaternion is not a turn about z, feature 0 or 9 is not on
        its end effector, a row's linear or angular velocity is not the step from
        the row before, or an action changes inside a block. The message names
        the file, the row and the column.
    """
    a = np.asarray(states)
    if a.ndim != 2 or a.shape[1] != WIDTH or a.shape[0] < 2:
        raise ValueError(
            f"{source}: expected at least two rows of {WIDTH} values (Yu et al.'s state "
            f"layout), got an array of shape {a.shape}"
        )
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise ValueError(f"{source}: expected real numbers, got values of type {a.dtype}")
    a = a.astype(float)
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        r, c = bad[0]
        raise _refuse(source, int(r), int(c), f"{a[r, c]} is not a finite number")
    length = a[:, _LENGTH]
    if not length[0] > 0:
        raise _refuse(source, 0, _LENGTH, f"{length[0]:.6g} is not a positive length")
    bad = np.flatnonzero(length != length[0])
    if bad.size:
        raise _refuse(
            source,
            int(bad[0]),
            _LENGTH,
            f"{length[bad[0]]:.6g} differs from row 0's {length[0]:.6g}",
        )
    for sl in (_FEATURES, *_POSITION):
        z = a[:, sl][:, 2::3]
        r, c = np.unravel_index(np.argmax(np.abs(z)), z.shape)
        if abs(z[r, c]) > PLANE_TOL:
            raise _refuse(
                source,
                int(r),
                sl.start + 3 * int(c) + 2,
                f"{z[r, c]:.4g} m off the x-y plane (more than {PLANE_TOL} m): not a planar file",
            )
    features = a[:, _FEATURES].reshape(-1, N_FEATURES, 3)
    poses = np.empty((len(a), 2, 3))
    twists = np.empty((len(a), 2, 3))
    for h, side in enumerate(_SIDES):
        q = a[:, _QUATERNION[h]]
        err = _quaternion_error(q)
        r = int(np.argmax(err))
        if err[r] > QUATERNION_TOL:
            raise _refuse(
                source,
                r,
                (
                    _QUATERNION[h].start,
                    _QUATERNION[h].stop - 1,
                    f"the {side} end effector's quaternion",
                ),
                "not a unit quaternion turning about z (the planar end effectors only turn "
                "in the x-y plane)",
            )
        poses[:, h, :2] = a[:, _POSITION[h]][:, :2]
        poses[:, h, 2] = gripper_angle(q)
        lin, ang = a[:, _LINEAR[h]], a[:, _ANGULAR[h]]
        for sl, arr, comps in ((_LINEAR[h], lin, (2,)), (_ANGULAR[h], ang, (0, 1))):
            for c in comps:
                r = int(np.argmax(np.abs(arr[:, c])))
                if abs(arr[r, c]) > 1e-9:
                    raise _refuse(
                        source, r, sl.start + c, f"{arr[r, c]:.3g}: the twist leaves the x-y plane"
                    )
        twists[:, h] = planar_twist(lin, ang)
        end = features[:, 0 if h == 0 else -1, :2]
        first = _FEATURES.start + (0 if h == 0 else 3 * (N_FEATURES - 1))
        gap = np.linalg.norm(end - poses[:, h, :2], axis=1)
        r = int(np.argmax(gap))
        if gap[r] > END_TOL:
            raise _refuse(
                source,
                r,
                (first, first + 2, f"feature {0 if h == 0 else N_FEATURES - 1}"),
                f"{gap[r]:.4g} m from the {side} end effector (more than {END_TOL} m): "
                "features 0 and 9 sit on the end effectors",
            )
        step = np.linalg.norm(twists[1:, h, :2] * DT - np.diff(poses[:, h, :2], axis=0), axis=1)
        r = int(np.argmax(step))
        if step[r] > STEP_TOL:
            raise _refuse(
                source,
                r + 1,
                _LINEAR[h].start,
                f"the {side} end effector's linear velocity times {DT} s differs from its step "
                f"since row {r} by {step[r]:.3g} m: row t+1 must hold the motion from t to t+1",
            )
        turn = np.abs(_wrap(twists[1:, h, 2] * DT - np.diff(poses[:, h, 2])))
        r = int(np.argmax(turn))
        if turn[r] > TURN_TOL:
            raise _refuse(
                source,
                r + 1,
                _ANGULAR[h].start + 2,
                f"the {side} end effector's angular velocity (2 pi rad/s units) times {DT} s "
                f"differs from its turn since row {r} by {turn[r]:.3g} rad",
            )
    blocks = action_blocks(len(a), block)
    flat = twists.reshape(len(a), 6)
    for b in range(int(blocks.max()) + 1):
        rows = np.flatnonzero(blocks == b)
        change = np.abs(flat[rows] - flat[rows[0]]).max(axis=1)
        if change.max() > ACTION_TOL:
            r = int(rows[np.argmax(change)])
            raise _refuse(
                source,
                r,
                (_LINEAR[0].start, _ANGULAR[1].stop - 1, "the end effectors' velocities"),
                f"the action changes inside block {b} (rows {rows[0]}-{rows[-1]}): each block "
                f"of {block} rows holds one constant action",
            )
    return Run(
        name=source,
        length=float(length[0]),
        features=features[:, :, :2].copy(),
        poses=poses,
        twists=twists,
        feature_velocities=a[:, _FEATURE_VELOCITY].reshape(-1, N_FEATURES, 3)[:, :, :2].copy(),
        desired=a[:, _DESIRED].reshape(-1, N_FEATURES, 3)[:, :, :2].copy(),
        blocks=blocks,
        off_plane=float(np.abs(features[:, :, 2]).max()),
    )


def read_states(path: str | Path, block: int = BLOCK) -> Run:
    """Read one of Yu et al.'s planar ``state_<k>.npy`` files (e.g. from the source repository).

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.npy`` file.
    block : int, optional
        Rows per constant action.

    Returns
    -------
    Run
        As :func:`parse_states`.

    Raises
    ------
    ValueError
        If the file is not a NumPy array file or is malformed (:func:`parse_states`).
    """
    path = Path(path)
    try:
        states = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise ValueError(f"{path}: not a NumPy .npy array file ({exc})") from exc
    if not isinstance(states, np.ndarray):
        raise ValueError(f"{path}: holds several arrays (an .npz archive), not one .npy array")
    return parse_states(states, str(path), block)


def _member(archive: Path, name: str) -> NDArray:
    archive = Path(archive)
    if not archive.is_file():
        raise FileNotFoundError(
            f"{archive}: the vendored data of Yu et al. are not there (data/external/yu2023/)"
        )
    with np.load(archive, allow_pickle=False) as z:
        if name not in z.files:
            raise ValueError(f"{archive}: has no member {name!r} (it has {sorted(z.files)})")
        return z[name]


def load(dlo: int, archive: str | Path = ARCHIVE) -> Run:
    """One planar rod of Yu et al.'s data, from the vendored archive.

    Parameters
    ----------
    dlo : int
        The rod, 1-5 (``state_<dlo>.npy`` of the source: lengths 0.3-0.7 m).
    archive : str or pathlib.Path, optional
        The vendored ``.npz`` (:data:`ARCHIVE`).

    Returns
    -------
    Run
        As :func:`parse_states`.

    Raises
    ------
    ValueError
        If ``dlo`` is not one of the vendored rods (DLOs 6-10 are held out), or
        the archive's member is malformed.
    FileNotFoundError
        If the archive is not there.
    """
    if isinstance(dlo, bool) or not isinstance(dlo, (int, np.integer)) or dlo not in DLOS:
        if dlo in HELD_OUT:
            raise ValueError(
                f"DLO {dlo} is not vendored: DLOs 6-10 of Yu et al.'s data are kept out of the "
                "book as a held-out check"
            )
        raise ValueError(f"dlo must be one of the vendored rods {DLOS}, got {dlo!r}")
    name = f"state_{int(dlo)}"
    return parse_states(_member(Path(archive), name), f"{Path(archive).name}:{name}.npy")


def desired_shapes(dimension: str = "2D", archive: str | Path = ARCHIVE) -> NDArray[np.float64]:
    """Yu et al.'s 100 desired shapes: positions of the 10 features [m].

    Parameters
    ----------
    dimension : {"2D", "3D"}
        The planar or the 3-D task set.
    archive : str or pathlib.Path, optional
        The vendored ``.npz``.

    Returns
    -------
    numpy.ndarray
        ``(100, 10, 3)`` positions.
    """
    if dimension not in ("2D", "3D"):
        raise ValueError(f"dimension must be '2D' or '3D', got {dimension!r}")
    flat = _member(Path(archive), f"desired_positions_{dimension}")
    if flat.shape != (100 * N_FEATURES * 3,):
        raise ValueError(
            f"{Path(archive).name}: desired_positions_{dimension} has shape {flat.shape}, "
            f"expected ({100 * N_FEATURES * 3},): 100 shapes of 10 features (x, y, z)"
        )
    return flat.astype(float).reshape(100, N_FEATURES, 3)


def archive_checksums(archive: str | Path = ARCHIVE) -> dict[str, str]:
    """SHA-256 of each archive member, keyed by the original file's path in the source.

    Each member is the original ``.npy`` file byte for byte, so these equal the
    checksums of the source's files (:data:`SHA256`).

    Parameters
    ----------
    archive : str or pathlib.Path, optional
        The vendored ``.npz``.

    Returns
    -------
    dict
        ``{original path: hex digest}`` for the members the archive holds.
    """
    out = {}
    with zipfile.ZipFile(Path(archive)) as z:
        names = set(z.namelist())
        for original, member in MEMBERS.items():
            if member in names:
                out[original] = hashlib.sha256(z.read(member)).hexdigest()
        extra = sorted(n for n in names if n not in MEMBERS.values())
    if extra:
        raise ValueError(f"{archive}: members not from the vendored files: {extra}")
    return out
