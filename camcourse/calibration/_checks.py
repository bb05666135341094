"""Argument checks shared by the calibration routines of §2.2 and App. C.

Thin wrappers around :mod:`camcourse._validate` for the arguments only the
calibration code takes: correspondences ``(W, xi)``, iteration counts,
tolerances, flags and the distortion model's name.
"""

from __future__ import annotations

import numbers

import numpy as np

from .._validate import as_camera, as_finite_scalar, as_points

def _check_pair(W, xi, wname="W", xname="xi"):
    W = as_points(W, wname, 3, batch=False)
    xi = as_points(xi, xname, 2, batch=False)
    if W.shape[0] != xi.shape[0]:
        raise ValueError(f"{wname} and {xname} must have the same number of points, "
                         f"got {W.shape[0]} and {xi.shape[0]}")
    return W, xi


def _check_camera(camera, name):
    return as_camera(camera, name)


def _check_iterations(n):
    if isinstance(n, bool) or not isinstance(n, (numbers.Integral, np.integer)) or n < 1:
        raise ValueError(f"max_iterations must be a positive integer, got {n!r}")
    return int(n)


def _check_flag(v, name):
    # A string such as "no" or None would otherwise be taken by its truth value.
    if not isinstance(v, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {v!r}")
    return bool(v)


_MODEL_SIZES = {"radial": 2, "opencv5": 5}


def _check_model(model):
    """Number of distortion coefficients of a model name."""
    if not isinstance(model, str) or model not in _MODEL_SIZES:
        raise ValueError(f"model must be 'radial' (k1, k2, the notes') or 'opencv5' (k1, k2, p1, p2, k3, "
                         f"OpenCV's and Bouguet's), got {model!r}")
    return _MODEL_SIZES[model]


def _resize_k(k, nk):
    """A starting ``k`` for a model of ``nk`` coefficients (extra terms start at 0)."""
    out = np.zeros(nk)
    out[:min(nk, len(k))] = np.asarray(k, float)[:nk]
    return out


def _check_tol(v, name):
    v = as_finite_scalar(v, name)
    if not v > 0:
        raise ValueError(f"{name} must be > 0, got {v:g}")
    return v

