"""Radial lens distortion and its inverse (notes §1.2, §2.1 and §2.3).

The distortion ``y = d(x) = delta(r) x`` with ``r = |x|`` and
``delta(r) = 1 + k1 r^2 + k2 r^4`` acts on canonical image coordinates, whose
origin is the principal point. ``k1 > 0`` pushes points outwards (pincushion),
``k1 < 0`` pulls them inwards (barrel).

Because ``d`` only rescales ``x``, inverting it is a one-dimensional problem:
find the undistorted radius ``r`` with ``g(r) = r delta(r) = |y|`` and scale
``y`` by ``r / |y|``. The inverse exists and is unique only while ``g`` is
increasing, that is for undistorted radii below :func:`max_radius` (where
``g'(r) = 1 + 3 k1 r^2 + 5 k2 r^4`` first vanishes); distorted radii above
``g(max_radius)`` are rejected: they are reached by no point, or only by
points beyond that fold, where the model no longer describes a lens.

Beyond the notes, ``distort`` and ``undistort`` also take OpenCV's and
Bouguet's five-coefficient model ``k = (k1, k2, p1, p2, k3)`` (the "opencv5"
model; References): the radial factor gains a ``k3 r^6`` term and a
tangential part (lens elements slightly off the axis) is added,

    y1 = x1 delta(r) + 2 p1 x1 x2 + p2 (r^2 + 2 x1^2)
    y2 = x2 delta(r) + p1 (r^2 + 2 x2^2) + 2 p2 x1 x2,

``delta(r) = 1 + k1 r^2 + k2 r^4 + k3 r^6``. That map no longer only rescales
``x``, so its inverse is a two-dimensional Newton iteration, valid where the
map's Jacobian stays positive (inside its fold).

References
----------
.. [1] D. C. Brown, "Decentering distortion of lenses", Photogrammetric
   Engineering 32(3):444-462, 1966 (the tangential terms).
.. [2] OpenCV, "Camera Calibration and 3D Reconstruction",
   https://docs.opencv.org/4.x/d9/d0c/group__calib3d.html (the coefficient order).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from ._validate import as_float_array, as_int_at_least, as_points, as_positive_scalar

__all__ = ["radial_factor", "distort", "undistort", "max_radius"]

# A distorted radius may exceed the fold's by this many relative ulps and still
# be inverted (to the fold radius): distort() evaluated just inside the fold
# rounds to within a few ulps of g(max_radius), on either side.
_FOLD_ULPS = 8


def _as_k(k) -> np.ndarray:
    k = as_float_array(k, "k")
    if k.shape != (2,):
        raise ValueError(f"k must have shape (2,) as (k1, k2), got {k.shape}")
    return k


def _as_dist(k) -> np.ndarray:
    """``(k1, k2)`` (the notes' radial model) or ``(k1, k2, p1, p2, k3)`` (OpenCV's five)."""
    k = as_float_array(k, "k")
    if k.shape not in ((2,), (5,)):
        raise ValueError(f"k must have shape (2,) as (k1, k2) or (5,) as (k1, k2, p1, p2, k3), got {k.shape}")
    return k


def radial_factor(r: ArrayLike, k: ArrayLike) -> NDArray[np.float64]:
    """The radial distortion function ``delta(r) = 1 + k1 r^2 + k2 r^4`` (§2.1).

    Parameters
    ----------
    r : array_like
        Undistorted radii in canonical units (any shape).
    k : (2,) array_like
        ``(k1, k2)``.

    Returns
    -------
    ndarray, same shape as ``r``

    Examples
    --------
    >>> float(radial_factor(0.5, (0.1, 0.0)))
    1.025
    """
    r = as_float_array(r, "r")
    k1, k2 = _as_k(k)
    r2 = r * r
    return 1 + r2 * (k1 + k2 * r2)


def distort(x: ArrayLike, k: ArrayLike) -> NDArray[np.float64]:
    """Apply radial distortion, ``y = x (1 + k1 |x|^2 + k2 |x|^4)`` (§2.1).

    Parameters
    ----------
    x : (..., 2) array_like
        Undistorted canonical image points.
    k : (2,) or (5,) array_like
        ``(k1, k2)``, or OpenCV's ``(k1, k2, p1, p2, k3)`` (module docstring).

    Returns
    -------
    (..., 2) ndarray
        Distorted canonical points ``y``.

    Examples
    --------
    >>> distort([[0.5, 0.0], [0.0, -0.5]], (0.1, 0.0))
    array([[ 0.5125,  0.    ],
           [ 0.    , -0.5125]])
    >>> distort([[0.5, 0.0]], (0.1, 0.0, 0.0, 0.01, 0.0))     # p2 adds p2 (r^2 + 2 x1^2) = 0.0075
    array([[0.52, 0.  ]])
    """
    x = as_points(x, "x", 2)
    k = _as_dist(k)
    if k.size == 5:
        return _distort5(x, k)
    return _distort(x, *k)


def _distort(x, k1, k2):
    """:func:`distort` on checked input (callers that validated ``x`` already)."""
    r2 = x[..., 0] ** 2 + x[..., 1] ** 2
    return x * (1 + r2 * (k1 + k2 * r2))[..., None]


def max_radius(k: ArrayLike) -> float:
    """Largest undistorted radius up to which ``d`` is invertible (the limit of §2.3's inverse).

    The radius where ``r delta(r)`` stops increasing: the smallest positive
    root ``r`` of ``1 + 3 k1 r^2 + 5 k2 r^4 = 0``, or ``inf`` if there is none.

    Parameters
    ----------
    k : (2,) array_like

    Returns
    -------
    float

    Examples
    --------
    >>> round(max_radius((-0.3, 0.0)), 6)       # barrel: 1 / sqrt(0.9)
    1.054093
    >>> max_radius((0.2, 0.05))                 # pincushion: always invertible
    inf
    """
    k1, k2 = _as_k(k)
    # Roots in u = r^2 of a u^2 + b u + 1 with a = 5 k2, b = 3 k1, written as
    # q / a and 1 / q with q = -(b + sign(b) sqrt(b^2 - 4a)) / 2: no cancellation,
    # and no overflow or loss when k2 is tiny or zero (then q / a is simply huge).
    a, b = 5 * k2, 3 * k1
    if a == 0 and b == 0:
        return float("inf")
    # The discriminant b^2 - 4a, scaled by m^2 so that it neither under- nor overflows.
    m = max(abs(b), np.sqrt(4 * abs(a)))
    disc = (b / m) ** 2 - (4 * a / m) / m
    if disc < 0:  # g' has no real root: r delta(r) increases everywhere
        return float("inf")
    q = -0.5 * (b + np.copysign(m * np.sqrt(disc), b))
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        u = np.array([q / a if a != 0 else np.inf, 1 / q if q != 0 else np.inf])
    u = u[np.isfinite(u) & (u > 0)]
    return float(np.sqrt(u.min())) if u.size else float("inf")


def _distorted_limit(k, r_max):
    if not np.isfinite(r_max):
        return np.inf
    k1, k2 = k
    r2 = np.float64(r_max) ** 2
    with np.errstate(over="ignore"):  # Horner form: r_max**4 alone can overflow for tiny k2
        return float(r_max * (1 + r2 * (k1 + k2 * r2)))


# Defaults of undistort, also used by Camera.to_canonical through _undistort.
_TOL = 1e-14
_MAX_ITERATIONS = 100


def undistort(
    y: ArrayLike, k: ArrayLike, method: str = "newton", *, tol: float = _TOL, max_iterations: int = _MAX_ITERATIONS
) -> NDArray[np.float64]:
    """Invert radial distortion: find ``x`` with ``d(x) = y`` (§2.3).

    Parameters
    ----------
    y : (..., 2) array_like
        Distorted canonical image points, ``y = S^-1 (xi - pi)``.
    k : (2,) or (5,) array_like
        ``(k1, k2)``, or OpenCV's ``(k1, k2, p1, p2, k3)``; the latter is
        inverted by a two-dimensional Newton iteration (``method="newton"`` only).
    method : {"newton", "brent"}
        ``"newton"`` (default) runs a vectorized, bracketed Newton iteration on
        the radius of every point until the relative change is below ``tol``.
        ``"brent"`` follows the notes literally with
        :func:`scipy.optimize.brentq` per point: slow, for teaching and
        cross-checking.
    tol : float
        Relative tolerance on the radius.
    max_iterations : int
        Safety bound for Newton; the iteration normally stops after 3 to 8 steps.

    Returns
    -------
    (..., 2) ndarray
        Undistorted canonical points ``x``.

    Raises
    ------
    ValueError
        If some ``|y|`` exceeds the largest distorted radius the model
        reaches, ``g(max_radius(k))`` (give or take a few ulps of rounding):
        there the inverse does not exist or is not unique; with five
        coefficients, where Newton finds no solution with a positive
        Jacobian. Also for an unknown ``method``, a ``tol`` that is not a scalar > 0 or
        ``max_iterations < 1``.

    Examples
    --------
    >>> import numpy as np
    >>> k = (-0.35, 0.12)
    >>> x = np.array([[0.3, -0.2], [0.0, 0.0], [0.6, 0.4]])
    >>> bool(np.abs(undistort(distort(x, k), k) - x).max() < 1e-15)
    True
    >>> bool(np.allclose(undistort(distort(x, k), k, method="brent"), x))
    True
    """
    y = as_points(y, "y", 2)
    k = _as_dist(k)
    if method not in ("newton", "brent"):
        raise ValueError(f"method must be 'newton' or 'brent', got {method!r}")
    tol = as_positive_scalar(tol, "tol")
    max_iterations = as_int_at_least(max_iterations, 1, "max_iterations")
    if k.size == 5:
        if method == "brent":
            raise ValueError(
                "method='brent' inverts the radial model (k of shape (2,)) only; "
                "the five-coefficient model is inverted with method='newton'"
            )
        return _undistort5(y, k, tol, max_iterations)
    return _undistort(y, k, method, tol, max_iterations)


def _undistort(y, k, method="newton", tol=_TOL, max_iterations=_MAX_ITERATIONS):
    """:func:`undistort` on checked arguments (``k`` a (2,) float array)."""
    k1, k2 = k
    if k1 == 0 and k2 == 0:
        return y.copy()
    rho = np.sqrt(y[..., 0] ** 2 + y[..., 1] ** 2)
    r_max = max_radius(k)
    rho_max = _distorted_limit(k, r_max)
    # A few ulps of slack: distort() of a point just inside the fold can round past g(r_max).
    if rho.size and rho.max() > rho_max * (1 + _FOLD_ULPS * np.finfo(float).eps):
        raise ValueError(
            f"y has radius up to {rho.max():.6g}, beyond {rho_max:.6g}, the distorted radius at the fold of "
            f"k = ({k1:g}, {k2:g}) (undistorted radius {r_max:.6g}, where r (1 + k1 r^2 + k2 r^4) stops "
            "increasing); past the fold the inverse of the distortion does not exist or is not unique, "
            "so undistort only inverts the part of the image inside it"
        )
    if method == "brent":
        r = _radius_brent(rho.ravel(), k1, k2, r_max).reshape(rho.shape)
    else:
        r = _radius_newton(rho, k1, k2, r_max, tol, max_iterations)
    r = np.minimum(r, r_max)  # points in the rounding slack past the fold go to the fold
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(rho > 0, r / rho, 1.0)
    return y * scale[..., None]


def _distort5(x, k):
    """The five-coefficient map on checked input (module docstring)."""
    return _distort5_jac(x[..., 0], x[..., 1], k, jac=False)


def _distort5_jac(x0, x1, k, jac=True):
    """``y`` of the five-coefficient model and, with ``jac``, its derivatives.

    Returns ``y`` (..., 2) and then ``dy/dx`` as the four arrays
    ``(d00, d01, d10, d11)`` (``dij = d y_i / d x_j``) and ``dy/dk``
    (..., 2, 5) in the order ``(k1, k2, p1, p2, k3)``. With
    ``delta' = d delta / d(r^2) = k1 + 2 k2 r^2 + 3 k3 r^4``:
    ``d y1/d x1 = delta + 2 x1^2 delta' + 2 p1 x2 + 6 p2 x1``,
    ``d y1/d x2 = 2 x1 x2 delta' + 2 p1 x1 + 2 p2 x2`` and symmetrically for ``y2``.
    """
    k1, k2, p1, p2, k3 = k
    r2 = x0 * x0 + x1 * x1
    delta = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy = x0 * x1
    y = np.empty(np.shape(x0) + (2,))
    y[..., 0] = x0 * delta + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x0 * x0)
    y[..., 1] = x1 * delta + p1 * (r2 + 2.0 * x1 * x1) + 2.0 * p2 * xy
    if not jac:
        return y
    dd = 2.0 * (k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2))  # 2 delta'
    d00 = delta + dd * x0 * x0 + 2.0 * p1 * x1 + 6.0 * p2 * x0
    d11 = delta + dd * x1 * x1 + 6.0 * p1 * x1 + 2.0 * p2 * x0
    d01 = dd * xy + 2.0 * p1 * x0 + 2.0 * p2 * x1
    d10 = d01
    dk = np.empty(np.shape(x0) + (2, 5))
    r4 = r2 * r2
    dk[..., 0, 0], dk[..., 1, 0] = x0 * r2, x1 * r2
    dk[..., 0, 1], dk[..., 1, 1] = x0 * r4, x1 * r4
    dk[..., 0, 2], dk[..., 1, 2] = 2.0 * xy, r2 + 2.0 * x1 * x1
    dk[..., 0, 3], dk[..., 1, 3] = r2 + 2.0 * x0 * x0, 2.0 * xy
    dk[..., 0, 4], dk[..., 1, 4] = x0 * r4 * r2, x1 * r4 * r2
    return y, (d00, d01, d10, d11), dk


def _radial_fold_u(k1, k2, k3):
    """Smallest positive ``u = r^2`` where ``d/dr [r delta(r)] = 1 + 3 k1 u + 5 k2 u^2 + 7 k3 u^3`` vanishes."""
    coeffs = np.trim_zeros(np.array([7 * k3, 5 * k2, 3 * k1, 1.0]), "f")
    roots = np.roots(coeffs) if len(coeffs) > 1 else np.array([])
    real = roots[np.abs(roots.imag) <= 1e-12 * np.maximum(1.0, np.abs(roots.real))].real
    real = real[real > 0]
    return float(real.min()) if real.size else np.inf


def _undistort5(y, k, tol=_TOL, max_iterations=_MAX_ITERATIONS):
    """Invert the five-coefficient map by Newton's method in two dimensions.

    Starts from one fixed-point step ``x = y / delta(|y|)`` and solves
    ``d(x) = y`` with the 2 x 2 Jacobian of :func:`_distort5_jac`. A solution
    is accepted where it converged and the Jacobian's determinant is positive
    there (the map is locally one-to-one and keeps orientation: the sheet that
    contains the image centre, inside the fold).
    """
    k1, k2, p1, p2, k3 = k
    if not np.any(k):
        return y.copy()
    shape = y.shape
    yf = y.reshape(-1, 2)
    r2 = np.einsum("ni,ni->n", yf, yf)
    x = yf / np.maximum(1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)), 1e-3)[:, None]
    active = np.arange(x.shape[0])
    done = np.zeros(x.shape[0], bool)
    for _ in range(max_iterations):
        xa = x[active]
        f, (d00, d01, d10, d11), _ = _distort5_jac(xa[:, 0], xa[:, 1], k)
        f -= yf[active]
        det = d00 * d11 - d01 * d10
        with np.errstate(invalid="ignore", divide="ignore"):
            s0 = (d11 * f[:, 0] - d01 * f[:, 1]) / det
            s1 = (d00 * f[:, 1] - d10 * f[:, 0]) / det
        xa[:, 0] -= s0
        xa[:, 1] -= s1
        x[active] = xa
        step = np.hypot(s0, s1)
        conv = step <= tol * np.maximum(np.hypot(xa[:, 0], xa[:, 1]), 1e-300)
        conv |= (f[:, 0] == 0) & (f[:, 1] == 0)
        done[active[conv]] = True
        active = active[~conv & np.isfinite(step)]
        if active.size == 0:
            break
    _, (d00, d01, d10, d11), _ = _distort5_jac(x[:, 0], x[:, 1], k)
    ok = done & np.all(np.isfinite(x), axis=1) & (d00 * d11 - d01 * d10 > 0)
    # The central sheet only: a strong barrel folds back and rises again, and Newton may
    # land past the fold of the radial part, where the Jacobian is positive once more.
    ok &= np.einsum("ni,ni->n", x, x) <= _radial_fold_u(k1, k2, k3) * (1 + 1e-12)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        raise ValueError(
            f"y has {bad.size} point(s) (first at flat index {bad[0]}, {yf[bad[0]].tolist()}) that the "
            f"five-coefficient distortion k = {k.tolist()} does not reach from inside its fold (Newton "
            "found no solution with a positive Jacobian); past the fold the inverse of the distortion "
            "does not exist or is not unique"
        )
    return x.reshape(shape)


_CHUNK = 16384  # points per block: keeps the Newton temporaries in the CPU cache


def _radius_newton(rho, k1, k2, r_max, tol, max_iterations):
    """Solve r (1 + k1 r^2 + k2 r^4) = rho elementwise by Newton's method.

    Runs plain Newton block by block (about 4 steps to 1e-16 for usual
    lenses); points that do not converge within 12 steps or leave
    ``[0, r_max]`` are solved again by the bracketed routine.
    """
    shape = rho.shape
    rho = rho.ravel()
    out = np.empty_like(rho)
    retry = []
    c3, c5 = 3 * k1, 5 * k2
    for start in range(0, rho.size, _CHUNK):
        p = rho[start : start + _CHUNK]
        r = p / np.maximum(1 + p * p * (k1 + k2 * p * p), 1e-3)
        for _ in range(12):
            r2 = r * r
            g = k2 * r2
            g += k1
            g *= r2
            g += 1
            g *= r
            g -= p
            dg = c5 * r2
            dg += c3
            dg *= r2
            dg += 1
            with np.errstate(invalid="ignore", divide="ignore"):
                g /= dg
            r -= g
            np.abs(g, out=g)
            if np.all(g <= tol * r):
                break
        bad = ~((g <= tol * r) & (r >= 0) & (r <= r_max))
        out[start : start + _CHUNK] = r
        if bad.any():
            retry.append(start + np.flatnonzero(bad))
    if retry:
        idx = np.concatenate(retry)
        out[idx] = _radius_bracketed(rho[idx], k1, k2, r_max, tol, max_iterations)
    return out.reshape(shape)


def _radius_bracketed(rho, k1, k2, r_max, tol, max_iterations):
    """Solve r (1 + k1 r^2 + k2 r^4) = rho elementwise, Newton kept inside a bracket.

    The safe but slower fallback for points where plain Newton misbehaves
    (close to ``max_radius``, where ``g'`` vanishes)."""
    lo = np.zeros_like(rho)
    # A finite upper bracket: r_max where g turns over, else a radius where g >= rho.
    hi = np.full_like(rho, r_max) if np.isfinite(r_max) else np.maximum(rho, 1.0) * 2
    if not np.isfinite(r_max):
        # g grows without bound here; double until it passes rho (rarely more than once).
        while True:
            short = hi * (1 + k1 * hi**2 + k2 * hi**4) < rho
            if not short.any():
                break
            hi[short] *= 2
    # First guess: one fixed-point step x ~ y / delta(|y|), clipped into the bracket.
    r = np.clip(rho / np.maximum(1 + k1 * rho**2 + k2 * rho**4, 1e-3), lo, hi)
    idx = None
    for _ in range(max_iterations):
        rr = r if idx is None else r[idx]
        p = rho if idx is None else rho[idx]
        r2 = rr * rr
        g = rr * (1 + r2 * (k1 + k2 * r2)) - p
        dg = 1 + r2 * (3 * k1 + 5 * k2 * r2)
        with np.errstate(invalid="ignore", divide="ignore"):
            new = rr - g / dg
        l_ = lo if idx is None else lo[idx]
        h_ = hi if idx is None else hi[idx]
        # Keep the bracket: g < 0 below the root and g > 0 above it.
        l_ = np.where(g < 0, rr, l_)
        h_ = np.where(g > 0, rr, h_)
        outside = ~((new > l_) & (new < h_))
        new = np.where(outside, 0.5 * (l_ + h_), new)
        step = np.abs(new - rr)
        done = (step <= tol * np.maximum(new, 1e-300)) | (g == 0)
        if idx is None:
            r, lo, hi = new, l_, h_
            if done.all():
                return r
            idx = np.flatnonzero(~done.ravel())
            r, lo, hi, rho = r.ravel().copy(), lo.ravel().copy(), hi.ravel().copy(), rho.ravel()
            shape = new.shape
        else:
            r[idx], lo[idx], hi[idx] = new, l_, h_
            idx = idx[~done]
            if idx.size == 0:
                return r.reshape(shape)
    raise RuntimeError(f"undistort: Newton did not converge in {max_iterations} iterations")


def _radius_brent(rho, k1, k2, r_max):
    """The notes' route: Brent's method on each point's radius separately."""

    def g(r, target):
        r2 = r * r  # Horner form, the same expression as the limit check in undistort
        return r * (1 + r2 * (k1 + k2 * r2)) - target

    out = np.empty_like(rho)
    for i, target in enumerate(rho):
        if target == 0:
            out[i] = 0.0
            continue
        # Bracket [0, hi] with g(hi) >= 0; g increases up to r_max, and
        # undistort has checked that target <= g(r_max).
        hi = max(target, 1.0)
        while hi < r_max and g(hi, target) < 0:
            hi *= 2
        hi = min(hi, r_max)
        if g(hi, target) <= 0:  # at the fold, within undistort's rounding slack
            out[i] = hi
            continue
        out[i] = brentq(g, 0.0, hi, args=(target,), xtol=1e-16 * target, rtol=4 * np.finfo(float).eps, maxiter=1000)
    return out
