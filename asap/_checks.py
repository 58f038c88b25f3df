"""Input checks shared by the package's public functions.

Every bad input becomes a ``ValueError`` with a sentence that names the
argument and what is wrong with it. Validation happens once, at the public
boundary; private functions take validated arrays.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import NDArray


def _plain_array(x: object, name: str, what: str = "numbers") -> np.ndarray:
    """``x`` as a fresh float ndarray; complex values and masked arrays are refused."""
    if isinstance(x, np.ma.MaskedArray):
        raise ValueError(
            f"{name} is a masked array; fill or drop the masked entries first "
            "(numpy.ma.filled or .compressed)"
        )
    if isinstance(x, (str, bytes)):
        raise ValueError(f"{name} must be an array of {what}, got the string {x!r}")
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of {what}, got {type(x).__name__}") from exc
    if np.iscomplexobj(raw):
        raise ValueError(f"{name} has complex entries; positions and gains are real numbers")
    if raw.dtype == object or raw.dtype.kind in "USV":
        raise ValueError(f"{name} must be an array of {what}, got {x!r}")
    try:
        return np.array(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of {what}, got {type(x).__name__}") from exc


def as_array(x: object, name: str) -> NDArray[np.float64]:
    """``x`` as a finite float array (a copy); raise ValueError naming ``name`` otherwise."""
    a = _plain_array(x, name)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains a NaN or infinite value")
    return a


def as_points(
    x: object, name: str, n: int | None = None, min_nodes: int = 1
) -> NDArray[np.float64]:
    """Return ``x`` as a finite float ``(k, 2)`` array (a copy) or raise ValueError.

    A flat array of even length ``2k`` (the paper's stacking
    ``[x1, y1, x2, y2, ...]``) is accepted and reshaped.
    """
    if x is None:
        raise ValueError(f"{name} is missing: give an array of 2D points")
    a = _plain_array(x, name, "2D points")
    if a.ndim == 1 and a.size % 2 == 0 and a.size > 0:
        a = a.reshape(-1, 2)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(
            f"{name} must have shape (k, 2) (one row [x, y] per node) or be a flat "
            f"stacking [x1, y1, x2, y2, ...]; got shape {np.shape(x)}"
        )
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} must hold {n} points, got {a.shape[0]}")
    if a.shape[0] < min_nodes:
        raise ValueError(f"{name} needs at least {min_nodes} nodes, got {a.shape[0]}")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"{name} contains a NaN or infinite value (row {bad[0]}, column {bad[1]})")
    return a


def frozen(a: np.ndarray) -> np.ndarray:
    """``a`` marked read-only (for arrays an object keeps)."""
    a.flags.writeable = False
    return a


def as_rest(rest: object, closed: bool = False) -> NDArray[np.float64]:
    """Validate a rest shape: finite ``(n, 2)``, n >= 3, no zero-length segment (a copy).

    The zero-length test is relative to the rest shape's own size (its
    longest segment), so it does not depend on units or on where the rod is.
    """
    c = as_points(rest, "rest shape", min_nodes=3)
    seg = np.diff(c, axis=0, append=c[:1]) if closed else np.diff(c, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    zero = np.flatnonzero(lengths <= 1e-12 * float(lengths.max()))
    if zero.size:
        i = int(zero[0])
        j = (i + 1) % len(c)
        raise ValueError(
            f"rest nodes {i} and {j} are at the same place (a zero-length segment); "
            "consecutive rest nodes must be distinct, otherwise the triad has no "
            "shape to preserve and eq. (3) divides by zero"
        )
    return c


def as_number(x: object, name: str) -> float:
    """A real number (not a bool, string, complex or array) as a float."""
    if isinstance(x, (bool, np.bool_)) or isinstance(x, (str, bytes)):
        raise ValueError(f"{name} must be a number, got {x!r}")
    if isinstance(x, (complex, np.complexfloating)):
        raise ValueError(f"{name} must be a real number, got {x!r}")
    if isinstance(x, np.ndarray) and x.ndim == 0:
        x = x.item()
    if not isinstance(x, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {type(x).__name__} {x!r}")
    return float(x)


def as_finite_number(x: object, name: str) -> float:
    """A finite real number."""
    v = as_number(x, name)
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return v


def as_positive(x: object, name: str, allow_zero: bool = False) -> float:
    """A positive (or, with ``allow_zero``, non-negative) finite real number."""
    v = as_number(x, name)
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        what = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name} must be a {what} finite number, got {x!r}")
    return v


def as_optional_positive(x: object, name: str) -> float | None:
    """``None`` or a positive finite number."""
    return None if x is None else as_positive(x, name)


def as_flag(x: object, name: str) -> bool:
    """``x`` as a bool; anything but a bool (or numpy bool) is refused with a ValueError."""
    if not isinstance(x, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {x!r}")
    return bool(x)


def as_count(x: object, name: str, minimum: int = 0) -> int:
    """An integer >= ``minimum``; floats are refused rather than truncated."""
    if isinstance(x, (bool, np.bool_)):
        raise ValueError(f"{name} must be an integer, got {x!r}")
    if isinstance(x, (float, np.floating)):
        raise ValueError(f"{name} must be a whole number (an int), got {x!r}")
    if not isinstance(x, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {type(x).__name__} {x!r}")
    if x < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {x}")
    return int(x)


def as_nodes(nodes: object, name: str, n: int, allow_empty: bool = False) -> list[int]:
    """Validate a list of node indices: integers in range, no repeats."""
    if nodes is None:
        nodes = []
    if isinstance(nodes, (int, np.integer)) and not isinstance(nodes, (bool, np.bool_)):
        nodes = [nodes]
    if isinstance(nodes, (str, bytes)):
        raise ValueError(f"{name} must be a list of node indices, got the string {nodes!r}")
    try:
        lst = list(nodes)  # type: ignore[call-overload]
    except TypeError as exc:
        raise ValueError(f"{name} must be a list of node indices, got {nodes!r}") from exc
    out: list[int] = []
    seen: set[int] = set()
    for v in lst:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
            if isinstance(v, (float, np.floating)) and float(v).is_integer():
                v = int(v)
            else:
                raise ValueError(f"{name} must hold integer node indices, got {v!r}")
        v = int(v)
        if not 0 <= v < n:
            raise ValueError(f"{name} node {v} is out of range: the rod has nodes 0..{n - 1}")
        if v in seen:
            raise ValueError(f"{name} node {v} is listed twice")
        seen.add(v)
        out.append(v)
    if not out and not allow_empty:
        raise ValueError(f"no {name} node given: list at least one")
    return out


def disjoint(**roles: Sequence[int]) -> None:
    """Raise if a node appears in two roles (e.g. gripped and servoed)."""
    seen: dict[int, str] = {}
    for role, nodes in roles.items():
        for v in nodes:
            if v in seen:
                raise ValueError(
                    f"{role} node {v} is also {seen[v]}: a node can play only one role"
                )
            seen[v] = role


def dofs(nodes: Iterable[int]) -> NDArray[np.int_]:
    """Indices of the x, y coordinates of ``nodes`` in the stacking [x1, y1, ...]."""
    idx = np.asarray(list(nodes), dtype=int)
    return np.stack([2 * idx, 2 * idx + 1], axis=1).ravel()


def as_gain(gain: object, size: int, what: str) -> NDArray[np.float64]:
    """The gain K of the law ``v = -K J^+ e`` (eqs. (11), (13)) as a ``size x size`` matrix.

    One rule for the law and for its convergence rates: a positive finite
    number k (``k I``), a length-``size`` positive diagonal, or a ``size x size``
    matrix whose symmetric part is positive definite. ``what`` names the vector
    the gain multiplies, for the error message.
    """
    if isinstance(gain, (str, bytes)) or gain is None:
        raise ValueError(
            f"the gain must be a positive number or a {size}x{size} matrix, got {gain!r}"
        )
    g = as_array(gain, "the gain") if np.ndim(gain) else None
    if g is None:
        try:
            k = float(gain)  # type: ignore[arg-type]
        except (TypeError, ValueError) as exc:
            raise ValueError(f"the gain must be a positive finite number, got {gain!r}") from exc
        if (
            isinstance(gain, (bool, np.bool_, complex, np.complexfloating))
            or not np.isfinite(k)
            or k <= 0
        ):
            raise ValueError(f"the gain must be a positive finite number, got {gain!r}")
        return k * np.eye(size)
    if g.ndim == 1 and g.shape == (size,):
        g = np.diag(g)
    if g.shape != (size, size):
        raise ValueError(
            f"a gain matrix for {what} must be {size}x{size} (or a length-{size} diagonal), "
            f"got shape {np.shape(gain)}"
        )
    if np.linalg.eigvalsh(0.5 * (g + g.T)).min() <= 0:
        raise ValueError(
            "the gain matrix must be positive definite (its symmetric part has an eigenvalue <= 0)"
        )
    return g
