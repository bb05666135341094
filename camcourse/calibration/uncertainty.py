"""Uncertainty of a calibration (§2.2): the covariance ``sigma^2 (J^T J)^-1`` and the Cramer-Rao bound.

The fits of :mod:`.nonlinear` and :mod:`.multiview` report the covariance of
their estimate from the normal matrix at the optimum and the residual
variance; :func:`cramer_rao_bound` gives the covariance no unbiased estimator
can beat, for a known camera and noise level. The joint covariance of a
multi-view fit's intrinsics and extrinsics is what
:func:`camcourse.lab.projection_uncertainty` pushes through the projection.
"""

from __future__ import annotations

import numpy as np

from .._validate import (
    DegenerateConfigurationError,
    as_bool,
    as_camera,
    as_points,
    as_positive_scalar,
)
from ..rotation import rotvec_to_matrix
from ._lm import _DenseNormal
from .model import _project_jac, projection_jacobian

__all__ = ["cramer_rao_bound"]


def _sigma2(sse, n_res, n_free):
    """Residual variance; nan when there is no redundancy (2N == n_params)."""
    dof = n_res - n_free
    return sse / dof if dof > 0 else np.nan


def _covariance(block_inverse, sigma2, index, size):
    """``sigma^2`` times a block of ``(J^T J)^-1``, placed at ``index`` in a (size, size) matrix.

    ``block_inverse`` is the inverse of the normal matrix (for several views
    its intrinsic block, the extrinsics marginalized out), or None when that
    is singular; rows and columns of the parameters held fixed stay zero.
    """
    if block_inverse is None:
        raise DegenerateConfigurationError(
            "the normal matrix J^T J is singular at the optimum: the data do not determine all parameters"
        )
    cov = np.zeros((size, size))
    cov[np.ix_(index, index)] = sigma2 * block_inverse
    return cov


def _joint_covariance(result, W_views):
    """Covariance of all free parameters (intrinsics, then 6 per view) of a :class:`MultiViewResult`.

    ``sigma^2 (J^T J)^-1`` at the optimum (§2.2), as :func:`calibrate_views`
    reports for the intrinsics, but with the extrinsics kept rather than
    marginalized out (the projection uncertainty of :mod:`camcourse.lab`
    needs their correlation with the intrinsics). ``J`` is the analytic
    Jacobian over every view, ``W_views`` each view's target points;
    coefficients held fixed (zero in ``result.std``) are left out.

    Returns
    -------
    cov : (ni + 6 V, ni + 6 V) ndarray
    ni : int
        Number of free intrinsics (``pi``, ``s`` and the free ``k``), first in ``cov``.
    kfree : ndarray of int
        Which entries of ``k`` are free.
    """
    cams = result.cameras
    nk = cams[0].k.size
    kfree = np.flatnonzero(np.asarray(result.std[4:]) > 0)
    icols = np.r_[6:10, 10 + kfree]
    ni, V = icols.size, len(cams)
    rows = []
    for v, (cam, W) in enumerate(zip(cams, W_views)):
        R, dR = rotvec_to_matrix(cam.rotvec, return_jacobian=True)
        J = _project_jac(W[None], R[None], dR[None], cam.t[None], cam.pi, cam.s, cam.k)[2][0].reshape(-1, 10 + nk)
        block = np.zeros((J.shape[0], ni + 6 * V))
        block[:, :ni] = J[:, icols]
        block[:, ni + 6 * v : ni + 6 * v + 6] = J[:, 0:6]
        rows.append(block)
    J = np.concatenate(rows)
    e = np.concatenate([np.ravel(r) for r in result.residuals])
    cov = _covariance(
        _DenseNormal(J.T @ J).inverse(),
        _sigma2(float(e @ e), J.shape[0], J.shape[1]),
        np.arange(J.shape[1]),
        J.shape[1],
    )
    return cov, ni, kfree


def cramer_rao_bound(camera, W, sigma, distortion=True):
    """Covariance of the 12 parameters that no unbiased estimator can beat (§2.2).

    For pixel measurements with independent Gaussian noise of standard
    deviation ``sigma`` in each coordinate, the Fisher information of ``p`` is
    ``J^T J / sigma^2`` with ``J`` the (2N, 12) Jacobian of the projections
    (:func:`projection_jacobian`); its inverse is the Cramer-Rao bound. A
    maximum-likelihood fit such as :func:`calibrate` reaches it for small
    noise, which a Monte Carlo experiment can show.

    Parameters
    ----------
    camera : Camera
        The true (or estimated) camera.
    W : (N, 3) array_like
        World points, in front of the camera.
    sigma : float
        Pixel noise standard deviation, > 0.
    distortion : bool, optional
        If False, ``k`` is taken as known: its rows and columns are zero.

    Returns
    -------
    (12, 12) ndarray
        Ordered as ``Camera.to_vector()``; the square roots of its diagonal
        are the smallest achievable standard deviations.

    Examples
    --------
    >>> import numpy as np
    >>> from camcourse.camera import Camera
    >>> g = np.arange(4.0)
    >>> W = np.array([(x, y, 0.0) for x in g for y in g] + [(0.0, y, z) for y in g for z in g[1:]])
    >>> cam = Camera(rotvec=[0.3, -0.6, 0.1], t=[6.0, 4.0, -8.0], pi=[320, 240], s=[800, 800])
    >>> std = np.sqrt(np.diag(cramer_rao_bound(cam, W, 0.5)))
    >>> bool(np.all(std > 0)), bool(np.allclose(np.sqrt(np.diag(cramer_rao_bound(cam, W, 1.0))), 2 * std))
    (True, True)
    """
    as_camera(camera, "camera")
    W = as_points(W, "W", 3, min_count=6, batch=False)
    sigma = as_positive_scalar(sigma, "sigma")
    distortion = as_bool(distortion, "distortion")
    J = projection_jacobian(camera, W).reshape(-1, 12)
    free = np.arange(12) if distortion else np.arange(10)
    info = J[:, free].T @ J[:, free]
    cov = np.zeros((12, 12))
    scale = np.sqrt(np.diag(info))  # column scaling: the parameters have very different units
    if np.any(scale == 0) or np.linalg.cond(info / np.outer(scale, scale)) > 1e12:
        raise DegenerateConfigurationError(
            "the Jacobian is rank deficient: these points do not determine all parameters "
            "(e.g. a planar target seen in a single view)"
        )
    # Inverted in the same scaled variables as calibrate's covariance, so that
    # the two agree to rounding however different the parameters' units are.
    cov[np.ix_(free, free)] = sigma**2 * _DenseNormal(info).inverse()
    return cov
