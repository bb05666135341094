"""Argument checks shared by the calibration routines of §2.2 and App. C.

The arguments only the calibration code takes: correspondences ``(W, xi)``,
the distortion model's name, and the solver's options (iteration count,
tolerances, flags), each checked with the helpers of :mod:`camcourse._validate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_bool, as_int_at_least, as_points, as_positive_scalar


def _check_pair(W, xi, wname="W", xname="xi"):
    W = as_points(W, wname, 3, batch=False)
    xi = as_points(xi, xname, 2, batch=False)
    if W.shape[0] != xi.shape[0]:
        raise ValueError(f"{wname} and {xname} must have the same number of points, got {W.shape[0]} and {xi.shape[0]}")
    return W, xi


_MODEL_SIZES = {"radial": 2, "opencv5": 5}


def _check_model(model):
    """Number of distortion coefficients of a model name."""
    if not isinstance(model, str) or model not in _MODEL_SIZES:
        raise ValueError(
            f"model must be 'radial' (k1, k2, the notes') or 'opencv5' (k1, k2, p1, p2, k3, "
            f"OpenCV's and Bouguet's), got {model!r}"
        )
    return _MODEL_SIZES[model]


def _resize_k(k, nk):
    """A starting ``k`` for a model of ``nk`` coefficients (extra terms start at 0)."""
    out = np.zeros(nk)
    out[: min(nk, len(k))] = np.asarray(k, float)[:nk]
    return out


@dataclass(frozen=True)
class _FitOptions:
    """The checked options of :func:`calibrate` and :func:`calibrate_views`."""

    max_iterations: int
    ftol: float
    xtol: float
    gtol: float
    strict: bool
    distortion: bool
    model: str
    nk: int  # number of distortion coefficients of the model


def _fit_options(max_iterations, ftol, xtol, gtol, strict, distortion, model):
    """Check the options common to both fits; a ValueError names the bad one."""
    max_iterations = as_int_at_least(max_iterations, 1, "max_iterations")
    distortion = as_bool(distortion, "distortion")
    nk = _check_model(model)
    ftol, xtol, gtol = (as_positive_scalar(v, n) for v, n in ((ftol, "ftol"), (xtol, "xtol"), (gtol, "gtol")))
    return _FitOptions(max_iterations, ftol, xtol, gtol, as_bool(strict, "strict"), distortion, model, nk)
