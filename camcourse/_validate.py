"""Input checks shared by every public function (one place, one message style).

Each helper names the offending argument, says what was expected and what came
in, so that a student sees ``ValueError: W must have shape (N, 3) with N >= 6,
got (5, 3)`` instead of a numpy traceback from deep inside a computation.
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = [
    "DegenerateConfigurationError",
    "as_float_array",
    "as_points",
    "as_matrices",
    "as_positive",
    "as_finite_scalar",
    "as_rng",
    "as_camera",
    "as_int_pair",
    "as_int_in_range",
    "as_int_at_least",
    "as_positive_scalar",
    "as_vector",
    "as_bool",
    "as_scalar_in_range",
    "broadcast_shape",
]


class DegenerateConfigurationError(ValueError):
    """The data cannot determine the answer (e.g. coplanar points for a one-view calibration)."""


def _shape_str(shape) -> str:
    return "(" + ", ".join(str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def as_float_array(a, name: str, *, finite: bool = True, ndim: int | None = None) -> np.ndarray:
    """Convert ``a`` to a float array, rejecting non-numeric, NaN or inf entries."""
    try:
        arr = np.asarray(a)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"{name} must be a numeric array, could not convert: {exc}") from None
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ValueError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if np.iscomplexobj(arr):
        raise ValueError(f"{name} must be real, got a complex array")
    if not np.issubdtype(arr.dtype, np.floating):
        arr = arr.astype(np.float64)
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be a {ndim}-D array, got shape {_shape_str(arr.shape)}")
    if finite and not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise ValueError(f"{name} must be finite, got {bad} NaN or inf value(s)")
    return arr


def as_points(a, name: str, dim: int, *, min_count: int | None = None, batch: bool = True) -> np.ndarray:
    """Check an array of points with last axis ``dim``.

    ``batch=True`` accepts any leading axes ``(..., dim)``; ``batch=False``
    requires exactly ``(N, dim)``. ``min_count`` bounds N from below.
    """
    arr = as_float_array(a, name)
    ok = arr.ndim >= 1 and arr.shape[-1] == dim
    if not batch:
        ok = ok and arr.ndim == 2
    if min_count is not None:
        ok = ok and arr.ndim == 2 and arr.shape[0] >= min_count
    if not ok:
        want = f"(..., {dim})" if batch and min_count is None else f"(N, {dim})"
        if min_count is not None:
            want += f" with N >= {min_count}"
        raise ValueError(f"{name} must have shape {want}, got {_shape_str(arr.shape)}")
    return arr


def as_matrices(a, name: str, rows: int, cols: int) -> np.ndarray:
    """Check an array of matrices of shape ``(..., rows, cols)``."""
    arr = as_float_array(a, name)
    if arr.ndim < 2 or arr.shape[-2:] != (rows, cols):
        raise ValueError(f"{name} must have shape (..., {rows}, {cols}), got {_shape_str(arr.shape)}")
    return arr


def as_positive(a, name: str, *, allow_zero: bool = False, allow_inf: bool = False) -> np.ndarray | float:
    """Check that every entry of ``a`` is > 0 (or >= 0); return a float or float array."""
    arr = as_float_array(a, name, finite=not allow_inf)
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name} must not be NaN")
    bad = arr < 0 if allow_zero else arr <= 0
    if np.any(bad):
        rel = ">= 0" if allow_zero else "> 0"
        first = arr[bad].flat[0]
        raise ValueError(f"{name} must be {rel}, got {first:g}")
    return float(arr) if arr.ndim == 0 else arr


def as_finite_scalar(a, name: str) -> float:
    """Check a single finite real number."""
    if isinstance(a, bool) or not isinstance(a, (numbers.Real, np.ndarray, np.generic)):
        raise ValueError(f"{name} must be a real number, got {type(a).__name__}")
    arr = as_float_array(a, name)
    if arr.ndim != 0:
        raise ValueError(f"{name} must be a scalar, got shape {_shape_str(arr.shape)}")
    return float(arr)


def as_positive_scalar(a, name: str, *, allow_zero: bool = False) -> float:
    """Check a single finite real number that is > 0 (or >= 0 with ``allow_zero``).

    One call for the check that a length, a tolerance or an exposure time
    needs: a real scalar (not a bool, not a string, not an array), finite,
    and positive.

    Parameters
    ----------
    a : object
        The value to check.
    name : str
        The argument's name, used in the error message.
    allow_zero : bool, optional
        Accept 0 as well (for quantities such as a dark current or a margin).

    Returns
    -------
    float
        ``a`` as a Python float.

    Raises
    ------
    ValueError
        If ``a`` is not a real scalar, is NaN or inf, or is not positive.

    Examples
    --------
    >>> as_positive_scalar(2, "tol")
    2.0
    >>> as_positive_scalar(0.0, "margin", allow_zero=True)
    0.0
    >>> as_positive_scalar(-1.5, "tol")
    Traceback (most recent call last):
        ...
    ValueError: tol must be > 0, got -1.5
    """
    return float(as_positive(as_finite_scalar(a, name), name, allow_zero=allow_zero))


def _is_integer(a) -> bool:
    # bool is an Integral in Python, but True is never meant as a count
    return isinstance(a, (numbers.Integral, np.integer)) and not isinstance(a, (bool, np.bool_))


def as_int_at_least(a, minimum: int, name: str) -> int:
    """Check an integer (not a bool, not a float) with ``a >= minimum``.

    The rule is the one :func:`as_int_in_range` and :func:`as_int_pair`
    apply: Python and numpy integers pass; ``True``, ``2.0`` and ``2.5`` do
    not, since a float count is nearly always a slip (a division that should
    have been ``//``).

    Parameters
    ----------
    a : object
        The value to check.
    minimum : int
        The smallest value accepted.
    name : str
        The argument's name, used in the error message.

    Returns
    -------
    int
        ``a`` as a Python int.

    Raises
    ------
    ValueError
        If ``a`` is not an integer or is below ``minimum``.

    Examples
    --------
    >>> as_int_at_least(np.int64(20), 1, "max_iterations")
    20
    >>> as_int_at_least(True, 1, "max_iterations")
    Traceback (most recent call last):
        ...
    ValueError: max_iterations must be an integer >= 1, got True
    """
    if not _is_integer(a) or a < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {a!r}")
    return int(a)


def as_vector(a, n: int, name: str) -> np.ndarray:
    """Check a finite real vector of exactly ``n`` entries, shape ``(n,)``.

    Parameters
    ----------
    a : array_like
        The value to check, e.g. a rotation vector (``n = 3``) or the
        distortion coefficients ``(k1, k2)`` (``n = 2``).
    n : int
        The required length.
    name : str
        The argument's name, used in the error message.

    Returns
    -------
    (n,) ndarray of float
        A float copy or view of ``a``.

    Raises
    ------
    ValueError
        If ``a`` is not numeric, not finite, or not of shape ``(n,)``.

    Examples
    --------
    >>> as_vector([1, 2, 3], 3, "rotvec")
    array([1., 2., 3.])
    >>> as_vector([[1, 2, 3]], 3, "rotvec")
    Traceback (most recent call last):
        ...
    ValueError: rotvec must have shape (3,), got (1, 3)
    """
    arr = as_float_array(a, name)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {_shape_str(arr.shape)}")
    return arr


def as_bool(a, name: str) -> bool:
    """Check a flag: a Python ``bool`` or a numpy bool, nothing else.

    ``0``, ``1``, ``"yes"`` and ``None`` are refused, because a flag passed in
    the wrong position (``f(x, 0.5)`` for ``f(x, flag)``) must not pass as
    "true".

    Parameters
    ----------
    a : object
        The value to check.
    name : str
        The argument's name, used in the error message.

    Returns
    -------
    bool
        ``a`` as a Python bool.

    Raises
    ------
    ValueError
        If ``a`` is not a bool.

    Examples
    --------
    >>> as_bool(np.bool_(True), "return_jacobian")
    True
    >>> as_bool(1, "return_jacobian")
    Traceback (most recent call last):
        ...
    ValueError: return_jacobian must be True or False, got 1
    """
    if not isinstance(a, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {a!r}")
    return bool(a)


def as_rng(rng) -> np.random.Generator:
    """Accept a Generator, an int seed or None (fresh entropy), as the design's convention."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (numbers.Integral, np.integer)):
        return np.random.default_rng(rng)
    raise ValueError(f"rng must be a numpy.random.Generator, an int seed or None, got {type(rng).__name__}")


def as_int_in_range(a, name: str, lo: int, hi: int) -> int:
    """Check an integer (not a bool, not a float) with ``lo <= a <= hi``."""
    if not _is_integer(a) or not lo <= a <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {a!r}")
    return int(a)


def as_scalar_in_range(a, name: str, lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False) -> float:
    """Check a finite real number in the interval from ``lo`` to ``hi`` (closed unless ``*_open``)."""
    x = as_finite_scalar(a, name)
    if (x <= lo if lo_open else x < lo) or (x >= hi if hi_open else x > hi):
        interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise ValueError(f"{name} must be in {interval}, got {x:g}")
    return x


def broadcast_shape(shapes: dict, *, what: str = "") -> tuple:
    """The common shape of named array shapes; the error names them (numpy's does not).

    ``shapes`` maps argument names to shapes; ``what`` adds a note to the
    message, e.g. which axes take part.
    """
    try:
        return np.broadcast_shapes(*shapes.values())
    except ValueError:
        names = list(shapes)
        joined = ", ".join(names[:-1]) + f" and {names[-1]}" if len(names) > 1 else names[0]
        got = ", ".join(f"{name} {_shape_str(shape)}" for name, shape in shapes.items())
        raise ValueError(f"{joined} must broadcast against each other (numpy rules{what}), got shapes {got}") from None


def as_int_pair(
    value, name: str, labels: str = "(cols, rows)", minimum: int = 1, kind: str | None = None
) -> tuple[int, int]:
    """Check a pair of integers ``>= minimum``, such as a grid size or an image size.

    ``kind`` replaces the words ``integers >= minimum`` in the message.
    """
    ok = isinstance(value, (tuple, list, np.ndarray)) and len(value) == 2 and all(_is_integer(v) for v in value)
    if not ok or min(int(v) for v in value) < minimum:
        raise ValueError(f"{name} must be a pair {labels} of {kind or f'integers >= {minimum}'}, got {value!r}")
    return int(value[0]), int(value[1])


def as_camera(camera, name: str = "camera"):
    """Check that ``camera`` is a :class:`camcourse.camera.Camera` (or a subclass).

    The class is recognised by its module and name along the MRO instead of
    by ``isinstance``, so that this module imports nothing from the package:
    ``camera`` depends on ``_validate``, and an import the other way would
    close a cycle.

    Parameters
    ----------
    camera : object
        The value to check.
    name : str, optional
        The argument's name, used in the error message.

    Returns
    -------
    Camera
        ``camera`` itself.

    Raises
    ------
    ValueError
        If ``camera`` is not a Camera.

    Examples
    --------
    >>> as_camera("pinhole")
    Traceback (most recent call last):
        ...
    ValueError: camera must be a camcourse.camera.Camera, got str
    """
    if not any(cls.__module__ == "camcourse.camera" and cls.__qualname__ == "Camera" for cls in type(camera).__mro__):
        raise ValueError(f"{name} must be a camcourse.camera.Camera, got {type(camera).__name__}")
    return camera
