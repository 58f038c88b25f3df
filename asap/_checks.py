"""Input checks shared by the package's public functions.

Every bad input becomes a ``ValueError`` with a sentence that names the
argument and what is wrong with it. Validation happens once, at the public
boundary; private functions take validated arrays.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray


def as_real_array(x: object, name: str, what: str = "numbers") -> NDArray[np.float64]:
    """``x`` as a fresh float ndarray (the one check for a real array).

    Complex values (even with a zero imaginary part), masked arrays, strings, dates,
    ragged or nested objects and sparse matrices are refused with a ValueError
    naming ``name``; nothing is cast with a warning.
    NaN and infinity are kept (see :func:`as_array` for a finite array).
    """
    if sp.issparse(x):
        raise ValueError(
            f"{name} is a sparse matrix; give a dense array of {what} (its .toarray())"
        )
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
    if raw.dtype == object or raw.dtype.kind in "USVMm":
        raise ValueError(f"{name} must be an array of {what}, got {_short(x)}")
    try:
        return np.array(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of {what}, got {type(x).__name__}") from exc


_plain_array = as_real_array  # the name the modules used first


def _short(x: object, limit: int = 80) -> str:
    """``repr(x)``, cut to ``limit`` characters (a message must stay a sentence)."""
    text = repr(x)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def as_array(x: object, name: str) -> NDArray[np.float64]:
    """``x`` as a finite float array (a copy); raise ValueError naming ``name`` otherwise."""
    a = _plain_array(x, name)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains a NaN or infinite value")
    return a


def as_points(
    x: object, name: str, n: int | None = None, min_nodes: int = 1, *, dim: int = 2
) -> NDArray[np.float64]:
    """Return ``x`` as a finite float ``(k, dim)`` array (a copy) or raise ValueError.

    A flat array of length ``dim k`` (the paper's stacking
    ``[x1, y1, x2, y2, ...]``, or ``[x1, y1, z1, x2, ...]`` in space) is accepted and
    reshaped.
    """
    axes = "xyz"[:dim]
    if x is None:
        raise ValueError(f"{name} is missing: give an array of {dim}D points")
    a = _plain_array(x, name, f"{dim}D points")
    if a.ndim == 1 and a.size % dim == 0 and a.size > 0:
        a = a.reshape(-1, dim)
    if a.ndim != 2 or a.shape[1] != dim:
        first = ", ".join(f"{c}1" for c in axes)
        stacking = f"{first}, x2, y2, ..." if dim == 2 else f"{first}, x2, ..."
        raise ValueError(
            f"{name} must have shape (k, {dim}) (one row [{', '.join(axes)}] per node) or "
            f"be a flat stacking [{stacking}]; got shape {np.shape(x)}"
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
    closed = as_flag(closed, "closed")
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
    """``x`` as a bool (the one check for a flag).

    Only ``True``, ``False`` and NumPy's bools (also as a 0-d array) are flags: a
    string such as ``"False"``, a number or ``None`` is refused with a ValueError,
    never read by its truthiness.
    """
    if isinstance(x, np.ndarray) and x.ndim == 0 and x.dtype == bool:
        x = x.item()
    if not isinstance(x, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {_short(x)}")
    return bool(x)


def as_count(x: object, name: str, minimum: int = 0, maximum: int | None = None) -> int:
    """An integer in ``[minimum, maximum]`` (the one check for an integer).

    Python and NumPy integers (also as a 0-d integer array) are accepted; bools,
    floats (even integral ones: they are refused rather than truncated), strings
    and anything else are refused with a ValueError naming ``name``.
    """
    if isinstance(x, np.ndarray) and x.ndim == 0 and x.dtype.kind in "iu":
        x = x.item()
    if isinstance(x, (bool, np.bool_)):
        raise ValueError(f"{name} must be an integer, got {x!r}")
    if isinstance(x, (float, np.floating)):
        raise ValueError(f"{name} must be a whole number (an int), got {x!r}")
    if not isinstance(x, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {type(x).__name__} {_short(x)}")
    if x < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {x}")
    if maximum is not None and x > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {x}")
    return int(x)


def as_optional_count(x: object, name: str, minimum: int = 0) -> int | None:
    """``None`` or an integer >= ``minimum`` (:func:`as_count`)."""
    return None if x is None else as_count(x, name, minimum)


def as_choice(x: object, name: str, choices: Sequence[str]) -> str:
    """One of the names ``choices``; anything else is refused with the list of them."""
    if not isinstance(x, str) or x not in choices:
        raise ValueError(f"unknown {name} {_short(x)}: use one of {', '.join(map(repr, choices))}")
    return x


def as_names(x: object, name: str, choices: Sequence[str]) -> tuple[str, ...]:
    """A non-empty sequence of distinct names out of ``choices``, as a tuple.

    A bare string is refused (it would be read letter by letter), as are unknown
    and repeated names.
    """
    if isinstance(x, (str, bytes)):
        raise ValueError(
            f"{name} must be a list of names, got the string {x!r} (write [{x!r}] for one)"
        )
    try:
        names = list(x)  # type: ignore[call-overload]
    except TypeError as exc:
        raise ValueError(f"{name} must be a list of names, got {_short(x)}") from exc
    if not names:
        raise ValueError(f"{name} is empty: give at least one of {', '.join(choices)}")
    for v in names:
        as_choice(v, f"name in {name}", choices)
    repeated = sorted({v for v in names if names.count(v) > 1})
    if repeated:
        raise ValueError(f"{name} lists {', '.join(repeated)} more than once")
    return tuple(names)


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


# -- what an object keeps: read-only arrays, fixed and checked settings ----------------------

_READ_ONLY_KEY = "__read_only__"


def _is_read_only(v: object) -> bool:
    if isinstance(v, np.ndarray):
        return not v.flags.writeable
    if sp.issparse(v):
        data = getattr(v, "data", None)
        return isinstance(data, np.ndarray) and not data.flags.writeable
    return False


def _freeze_copy(v: object) -> None:
    """Mark an array (or a sparse matrix's arrays) read-only again, in place."""
    if isinstance(v, np.ndarray):
        v.flags.writeable = False
    elif sp.issparse(v):
        for name in ("data", "indices", "indptr", "row", "col", "offsets"):
            arr = getattr(v, name, None)
            if isinstance(arr, np.ndarray):
                arr.flags.writeable = False


def _get_state(self: Any) -> dict[str, Any]:
    state = dict(self.__dict__)
    state[_READ_ONLY_KEY] = tuple(k for k, v in self.__dict__.items() if _is_read_only(v))
    return state


def _set_state(self: Any, state: dict[str, Any]) -> None:
    state = dict(state)
    for key in state.pop(_READ_ONLY_KEY, ()):
        _freeze_copy(state[key])
    self.__dict__.update(state)


def keeps_read_only(cls: type) -> type:
    """Class decorator: copies of an object (``copy.copy``, ``copy.deepcopy``, pickle) keep its promises.

    NumPy gives every copy of an array a writeable flag, so a deep copy or a pickle
    round trip would turn the read-only arrays an object keeps (a rest shape, a
    gain, a constant Jacobian) writeable again, and a later ``gain *= 10`` would
    change some of what was built from it but not the rest. The state of an object
    of a decorated class lists the attributes that were read-only, and a copy marks
    them read-only again (dense arrays, and the arrays of a sparse matrix). The
    class keeps its bases; subclasses inherit the two methods.
    """
    cls.__getstate__ = _get_state
    cls.__setstate__ = _set_state
    return cls


class FixedSetting(AttributeError, ValueError):
    """A setting fixed at construction was assigned again: what depends on it was built from it."""


_UNSET = object()


class Fixed:
    """A public attribute set once, at construction; assigning it again is refused.

    For a value that other parts of the object were built from (a stiffness baked
    into a compiled model, a rest shape a matrix was assembled from): changing it
    afterwards would silently change nothing, or only some of it. The refusal is a
    :class:`FixedSetting`, an ``AttributeError`` that is also a ``ValueError``.

    Parameters
    ----------
    why : str
        What was built from it (ends the refusal's sentence).
    default : object, optional
        The value read before the constructor sets it (else an AttributeError).
    """

    def __init__(self, why: str, default: object = _UNSET) -> None:
        self.why, self.default = why, default

    def __set_name__(self, owner: type, name: str) -> None:
        self.name, self.key = name, f"_{name}_"

    def __get__(self, obj: object, objtype: type | None = None) -> Any:
        if obj is None:
            return self
        try:
            return obj.__dict__[self.key]
        except KeyError:
            if self.default is not _UNSET:
                return self.default
            raise AttributeError(
                f"{type(obj).__name__} has no {self.name} yet (it is set by its constructor)"
            ) from None

    def __set__(self, obj: object, value: object) -> None:
        if self.key in obj.__dict__:
            cls = type(obj).__name__
            raise FixedSetting(
                f"{cls}.{self.name} is fixed at construction ({self.why}): build a new "
                f"{cls} with the {self.name} you want"
            )
        obj.__dict__[self.key] = value


class Checked:
    """A public setting validated every time it is set, so that a change applies.

    The object reads the setting where it uses it (a tolerance at the next solve);
    ``check(value, name)`` returns the validated value or raises a ValueError
    naming the setting.
    """

    def __init__(self, check: Callable[[object, str], object]) -> None:
        self.check = check

    def __set_name__(self, owner: type, name: str) -> None:
        self.name, self.key = name, f"_{name}_"

    def __get__(self, obj: object, objtype: type | None = None) -> Any:
        if obj is None:
            return self
        try:
            return obj.__dict__[self.key]
        except KeyError:
            raise AttributeError(
                f"{type(obj).__name__} has no {self.name} yet (it is set by its constructor)"
            ) from None

    def __set__(self, obj: object, value: object) -> None:
        obj.__dict__[self.key] = self.check(value, f"{type(obj).__name__}.{self.name}")
