"""Fisheye lenses by design (§2.1, Figure 5): angle-based projections against the radial polynomial.

The notes' camera divides by depth, ``x = X[:2] / X3``, so a ray at angle
``theta`` from the optical axis lands at canonical radius ``tan(theta)``: it
cannot show a ray at 90 degrees or beyond, and it stretches the edges of a
wide view enormously.  A fisheye lens is *designed* to map the angle to a
radius that stays finite, e.g.

* equidistant: ``rho = theta`` (OpenCV's ``cv2.fisheye`` with zero
  coefficients, Kannala and Brandt's model to first order);
* equisolid angle: ``rho = 2 sin(theta / 2)`` (equal solid angles get equal
  image areas);
* stereographic: ``rho = 2 tan(theta / 2)``; orthographic: ``rho = sin(theta)``;

all in canonical units (multiply by ``S`` and add ``pi`` for pixels, as in
eq. (2)).  The notes' radial polynomial ``g(r) = r (1 + k1 r^2 + k2 r^4)``
applied to ``r = tan(theta)`` can imitate such a lens only over a limited
field: ``tan`` diverges at 90 degrees, and a polynomial that bends the curve
down enough eventually folds (``distortion.max_radius``), past which it sends
wider rays to *smaller* radii.  ``fit_radial_polynomial`` measures that.

References
----------
J. Kannala and S. S. Brandt, A generic camera model and calibration method for
conventional, wide-angle, and fish-eye lenses, IEEE TPAMI 28(8), 2006.
C. Tomasi, *Real Cameras and their Calibration*, §2.1 and Figure 5.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import distortion
from ._validate import as_float_array, as_points

__all__ = ["MODELS", "radius", "angle", "project", "polynomial_radius", "fit_radial_polynomial"]

#: Projections by name: image radius as a function of the off-axis angle.
MODELS = ("perspective", "equidistant", "equisolid", "stereographic", "orthographic")

# Largest angle each model can represent one to one (radians).
_LIMIT = {
    "perspective": np.pi / 2,
    "equidistant": np.pi,
    "equisolid": np.pi,
    "stereographic": np.pi,
    "orthographic": np.pi / 2,
}


# Largest canonical radius each model reaches (the inverse's domain).
_RHO_LIMIT = {
    "perspective": np.inf,
    "equidistant": np.inf,
    "equisolid": 2.0,
    "stereographic": np.inf,
    "orthographic": 1.0,
}

_Map = Callable[[np.ndarray], np.ndarray]
# Each model's rho(theta) and its inverse theta(rho), side by side so that a
# model is added (or corrected) in one place.
_MAPS: dict[str, tuple[_Map, _Map]] = {
    "perspective": (np.tan, np.arctan),
    "equidistant": (lambda a: a, lambda p: p),
    "equisolid": (lambda a: 2.0 * np.sin(a / 2.0), lambda p: 2.0 * np.arcsin(p / 2.0)),
    "stereographic": (lambda a: 2.0 * np.tan(a / 2.0), lambda p: 2.0 * np.arctan(p / 2.0)),
    "orthographic": (np.sin, np.arcsin),
}


def _scalar_or_array(a: np.ndarray) -> float | NDArray[np.float64]:
    return float(a) if np.ndim(a) == 0 else a


def _check_model(model):
    if model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")


def _in_range(values, name, limits, model):
    """``values`` as a float array, checked to lie in ``[0, limits[model])``."""
    _check_model(model)
    a = as_float_array(values, name)
    top = limits[model]
    if np.any(a < 0) or np.any(a >= top):
        raise ValueError(
            f"{name} must be in [0, {top:.6g}) for the {model} model, got values from {a.min():.6g} to {a.max():.6g}"
        )
    return a


def radius(theta: ArrayLike, model: str = "equidistant") -> float | NDArray[np.float64]:
    """Canonical image radius ``rho(theta)`` of a ray ``theta`` radians off the axis (§2.1, Figure 5).

    Parameters
    ----------
    theta : float or array, in [0, limit)
        Angle between the ray and the optical axis; the limit is pi/2 for
        ``"perspective"`` and ``"orthographic"``, pi for the others.
    model : str
        One of ``MODELS``.

    Returns
    -------
    rho : float or array
        ``tan(theta)``, ``theta``, ``2 sin(theta/2)``, ``2 tan(theta/2)`` or
        ``sin(theta)``.

    Examples
    --------
    >>> print(np.round(radius(np.radians([30, 60, 89]), "perspective"), 3))
    [ 0.577  1.732 57.29 ]
    >>> print(np.round(radius(np.radians([30, 60, 89]), "equidistant"), 3))
    [0.524 1.047 1.553]
    """
    t = _in_range(theta, "theta", _LIMIT, model)
    return _scalar_or_array(_MAPS[model][0](t))


def angle(rho: ArrayLike, model: str = "equidistant") -> float | NDArray[np.float64]:
    """Off-axis angle of the ray seen at canonical radius ``rho``: the inverse of :func:`radius`.

    Parameters
    ----------
    rho : float or array, >= 0
        Canonical image radius (below 2 for ``"equisolid"``, below 1 for
        ``"orthographic"``).
    model : str
        One of ``MODELS``.

    Returns
    -------
    theta : float or array, radians

    Examples
    --------
    >>> round(float(np.degrees(angle(1.0, "equisolid"))), 6)        # 2 asin(1/2)
    60.0
    """
    r = _in_range(rho, "rho", _RHO_LIMIT, model)
    return _scalar_or_array(_MAPS[model][1](r))


def project(X: ArrayLike, model: str = "equidistant") -> NDArray[np.float64]:
    """Canonical image points of camera-frame points ``X`` through a fisheye lens (§2.1).

    The direction of ``X`` from the optical axis is kept, as in radial
    distortion; the radius is ``radius(theta, model)`` with ``theta`` the angle
    between ``X`` and the axis, computed with ``arctan2`` so that rays at and
    beyond 90 degrees (``X3 <= 0``) are handled by the models that allow them.

    Parameters
    ----------
    X : (..., 3) array_like
        Points in the camera frame (not at the camera centre).
    model : str
        One of ``MODELS``.

    Returns
    -------
    y : (..., 2) ndarray
        Canonical image points; pixels are ``S y + pi`` (eq. (2)).

    Examples
    --------
    A ray at 90 degrees, along X1, lands at radius pi/2 on an equidistant fisheye:

    >>> print(np.round(project([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]]), 4))
    [[1.5708 0.    ]
     [0.     0.7854]]
    """
    X = as_points(X, "X", 3)
    side = np.hypot(X[..., 0], X[..., 1])
    theta = np.arctan2(side, X[..., 2])
    if np.any((side == 0) & (X[..., 2] <= 0)):
        raise ValueError(
            "X must not contain the camera centre or points straight behind it "
            "(their direction from the axis is undefined)"
        )
    rho = np.asarray(radius(theta, model))
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(side > 0, rho / np.where(side > 0, side, 1.0), 0.0)
    return X[..., :2] * scale[..., None]


def polynomial_radius(theta: ArrayLike, k: ArrayLike) -> float | NDArray[np.float64]:
    """Radius the notes' model gives a ray at ``theta``: ``g(tan theta)``, ``g(r) = r (1 + k1 r^2 + k2 r^4)``.

    Parameters
    ----------
    theta : float or array, in [0, pi/2)
    k : (2,) array_like
        ``(k1, k2)``.

    Returns
    -------
    rho : float or array

    Examples
    --------
    >>> round(polynomial_radius(np.radians(45), (-0.2, 0.0)), 6)          # 1 - 0.2
    0.8
    """
    r = np.asarray(radius(theta, "perspective"))
    out = distortion.radial_factor(r, k) * r
    return _scalar_or_array(out)


def fit_radial_polynomial(
    theta_max: float, model: str = "equidistant", samples: int = 200
) -> tuple[NDArray[np.float64], float, float]:
    """Least-squares ``(k1, k2)`` making ``polynomial_radius`` imitate a fisheye up to ``theta_max``.

    ``g(tan theta) = tan theta + k1 tan^3 theta + k2 tan^5 theta`` is linear
    in ``(k1, k2)``, so the best fit to ``radius(theta, model)`` on
    ``samples`` angles in ``[0, theta_max]`` is one linear least-squares
    solve.  The fitted model's fold (``distortion.max_radius``) is converted
    back to an angle: rays wider than it would be drawn *inside* narrower ones.

    Parameters
    ----------
    theta_max : float, in (0, pi/2)
        Half field of view to fit, radians.
    model : str
        The fisheye model to imitate (not ``"perspective"``).
    samples : int
        Number of angles fitted.

    Returns
    -------
    k : (2,) ndarray
        Fitted ``(k1, k2)``.
    max_error : float
        Largest ``|polynomial_radius - radius|`` over the fitted angles,
        canonical units.
    fold_angle : float
        Angle (radians) of the fold of the fitted polynomial, ``inf`` if it
        has none.

    Examples
    --------
    >>> k, err, fold = fit_radial_polynomial(np.radians(40))          # a 80-degree field
    >>> bool(err < 2e-3), bool(fold > np.radians(40))
    (True, True)
    """
    _check_model(model)
    if model == "perspective":
        raise ValueError("model must be a fisheye model, not 'perspective' (which needs k = 0)")
    t_max = float(theta_max)
    if not 0 < t_max < np.pi / 2:
        raise ValueError(f"theta_max must be in (0, pi/2) radians, got {t_max:g}")
    theta = np.linspace(0.0, t_max, int(samples))
    r = np.tan(theta)
    target = np.asarray(radius(theta, model)) - r
    A = np.column_stack([r**3, r**5])
    k, *_ = np.linalg.lstsq(A, target, rcond=None)
    err = float(np.max(np.abs(A @ k - target)))
    r_fold = distortion.max_radius(k)
    fold = float(np.arctan(r_fold)) if np.isfinite(r_fold) else np.inf
    return k, err, fold
