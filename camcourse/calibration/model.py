"""The projection ``c(W; p)`` of eq. (3), its analytic Jacobian and the error ``e(p)`` of eq. (4).

:func:`projection_jacobian` differentiates the pixels with respect to the
twelve parameters ``p = [r, t, pi, s1, s2, k1, k2]`` (§2.1-2.2) by the chain
rule; :func:`reprojection_error` evaluates eq. (4). The private
:func:`_project_jac` is the vectorized inner loop every optimization here runs:
pixels and Jacobian of several views at once.
"""

from __future__ import annotations

import numpy as np

from .._validate import as_camera, as_points
from ..distortion import _distort5_jac
from ..rotation import rotvec_to_matrix
from ._checks import _check_pair

__all__ = ["projection_jacobian", "reprojection_error"]


def _project_jac(W, R, dR, t, pi, s, k, jac=True):
    """Pixels of W and their derivatives w.r.t. r, t, pi, s, k, for V views at once.

    ``W`` (V, n, 3), ``R`` (V, 3, 3) and ``dR`` (V, 3, 3, 3) from
    ``rotvec_to_matrix(r, return_jacobian=True)``, ``t`` (V, 3);
    ``pi``, ``s`` (2,) and ``k`` (2,) or (5,) shared. Returns ``xi`` (V, n, 2), ``X3``
    (V, n) and, with ``jac``, ``J`` (V, n, 2, 12) in the order of ``p``
    (V, n, 2, 15) with the five-coefficient ``k``.
    Written with whole-array operations per view (matmul over the n points)
    because this is the inner loop of every optimization.
    """
    Vp = W - t[:, None, :]
    X = Vp @ np.swapaxes(R, -1, -2)
    X3 = X[..., 2]
    inv = 1.0 / X3
    x0, x1 = X[..., 0] * inv, X[..., 1] * inv
    if len(k) == 5:
        return _project_jac5(W, R, dR, Vp, X, X3, inv, x0, x1, pi, s, k, jac)
    r2 = x0 * x0 + x1 * x1
    k1, k2 = k
    delta = 1.0 + r2 * (k1 + k2 * r2)
    y0, y1 = x0 * delta, x1 * delta
    xi = np.empty(X.shape[:-1] + (2,))
    xi[..., 0] = s[0] * y0 + pi[0]
    xi[..., 1] = s[1] * y1 + pi[1]
    if not jac:
        return xi, X3, None
    # dy/dx = delta I + 2 (k1 + 2 k2 r2) x x^T and dx/dX = [I | -x] / X3, so
    # dxi/dX = S (dy/dx) [I | -x] / X3.
    g = 2.0 * (k1 + 2.0 * k2 * r2)
    d00 = (delta + g * x0 * x0) * inv
    d01 = g * x0 * x1 * inv
    d11 = (delta + g * x1 * x1) * inv
    JX = np.empty(X.shape[:-1] + (2, 3))
    JX[..., 0, 0] = s[0] * d00
    JX[..., 0, 1] = s[0] * d01
    JX[..., 0, 2] = -s[0] * (d00 * x0 + d01 * x1)
    JX[..., 1, 0] = s[1] * d01
    JX[..., 1, 1] = s[1] * d11
    JX[..., 1, 2] = -s[1] * (d01 * x0 + d11 * x1)
    nv, n = X.shape[0], X.shape[1]
    J = np.empty((nv, n, 2, 12))
    # dX/dr_i = (dR/dr_i)(W - t): one (n, 3) @ (3, 9) product per view gives
    # all three columns, laid out as dXdr[v, n, a, i].
    T = np.ascontiguousarray(np.transpose(dR, (0, 2, 1, 3))).reshape(nv, 3, 9)
    dXdr = (Vp @ T).reshape(nv, n, 3, 3)
    J[..., 0:3] = JX @ dXdr
    J[..., 3:6] = -(JX.reshape(nv, 2 * n, 3) @ R).reshape(nv, n, 2, 3)
    J[..., 6:10] = 0.0
    J[..., 0, 6] = 1.0
    J[..., 1, 7] = 1.0
    J[..., 0, 8] = y0
    J[..., 1, 9] = y1
    r4 = r2 * r2
    J[..., 0, 10] = s[0] * x0 * r2
    J[..., 1, 10] = s[1] * x1 * r2
    J[..., 0, 11] = s[0] * x0 * r4
    J[..., 1, 11] = s[1] * x1 * r4
    return xi, X3, J


def _project_jac5(W, R, dR, Vp, X, X3, inv, x0, x1, pi, s, k, jac):
    """:func:`_project_jac` for the five-coefficient model: J has 15 columns, ``p1, p2, k3`` last."""
    out = _distort5_jac(x0, x1, k, jac)
    y = out if not jac else out[0]
    xi = y * s + pi
    if not jac:
        return xi, X3, None
    _, (d00, d01, d10, d11), dk = out
    # dxi/dX = S (dy/dx) [I | -x] / X3, dy/dx no longer symmetric.
    JX = np.empty(X.shape[:-1] + (2, 3))
    for row, (a, b) in enumerate(((d00, d01), (d10, d11))):
        JX[..., row, 0] = s[row] * a * inv
        JX[..., row, 1] = s[row] * b * inv
        JX[..., row, 2] = -s[row] * (a * x0 + b * x1) * inv
    nv, n = X.shape[0], X.shape[1]
    J = np.zeros((nv, n, 2, 15))
    T = np.ascontiguousarray(np.transpose(dR, (0, 2, 1, 3))).reshape(nv, 3, 9)
    J[..., 0:3] = JX @ (Vp @ T).reshape(nv, n, 3, 3)
    J[..., 3:6] = -(JX.reshape(nv, 2 * n, 3) @ R).reshape(nv, n, 2, 3)
    J[..., 0, 6] = 1.0
    J[..., 1, 7] = 1.0
    J[..., 0, 8] = y[..., 0]
    J[..., 1, 9] = y[..., 1]
    dk = dk * np.asarray(s)[:, None]
    J[..., 10:12] = dk[..., 0:2]  # k1, k2 where the notes put them
    J[..., 12:14] = dk[..., 2:4]  # p1, p2
    J[..., 14] = dk[..., 4]  # k3
    return xi, X3, J


def projection_jacobian(camera, W):
    """Analytic derivative of ``camera.project(W)`` w.r.t. the 12 parameters ``p``.

    With ``X = R(r) (W - t)``, ``x = X[:2]/X3``, ``y = x (1 + k1 r^2 + k2 r^4)``
    and ``xi = S y + pi`` (§2.1, eq. (3)), the chain rule gives
    ``dxi/dX = S (delta I + 2 (k1 + 2 k2 r^2) x x^T) [I | -x] / X3``,
    ``dX/dt = -R``, ``dX/dr_i = (dR/dr_i)(W - t)`` (derivative of Rodrigues'
    formula, valid at and near ``r = 0``), ``dxi/dpi = I``,
    ``dxi/ds = diag(y)`` and ``dxi/dk = S x [r^2, r^4]``.

    Parameters
    ----------
    camera : Camera
    W : (N, 3) array_like
        World points in front of the camera.

    Returns
    -------
    J : (N, 2, 12) ndarray
        ``J[n, j, m] = d xi_nj / d p_m``, ``p`` ordered as ``Camera.to_vector()``;
        (N, 2, 15) for a camera of the ``"opencv5"`` model.

    Examples
    --------
    >>> import numpy as np
    >>> from camcourse.camera import Camera
    >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -5.0], pi=[320, 240], s=[800, 800])
    >>> J = projection_jacobian(cam, [[1.0, 0.5, 0.0]])
    >>> J.shape, np.round(J[0, :, 6:10], 6) + 0.0        # d xi / d(pi, s) = [I, diag(x)]
    ((1, 2, 12), array([[1. , 0. , 0.2, 0. ],
           [0. , 1. , 0. , 0.1]]))
    """
    as_camera(camera, "camera")
    W = as_points(W, "W", 3, batch=False)
    R, dR = rotvec_to_matrix(camera.rotvec, return_jacobian=True)
    _, X3, J = _project_jac(W[None], R[None], dR[None], camera.t[None], camera.pi, camera.s, camera.k)
    if np.any(X3 <= 0):
        raise ValueError(f"W must be in front of the camera (X3 > 0), got {int(np.sum(X3 <= 0))} point(s) with X3 <= 0")
    return J[0]


def reprojection_error(camera, W, xi):
    """Mean squared reprojection error ``e(p)`` of eq. (4), in pixels squared.

    ``e(p) = (1/N) sum_n |c(W_n; p) - xi_n|^2``; its square root is the rms
    error that OpenCV reports.

    Parameters
    ----------
    camera : Camera
    W : (N, 3) array_like
        World points (in front of the camera).
    xi : (N, 2) array_like
        Measured pixels.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from camcourse.camera import Camera
    >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -5.0], pi=[320, 240], s=[800, 800])
    >>> W = np.array([[0.0, 0, 0], [1, 1, 0]])
    >>> reprojection_error(cam, W, cam.project(W) + [[3.0, 4.0], [0, 0]])  # (25 + 0) / 2
    12.5
    """
    as_camera(camera, "camera")
    W, xi = _check_pair(W, xi)
    if W.shape[0] == 0:
        raise ValueError("W must have shape (N, 3) with N >= 1, got (0, 3)")
    d = camera.project(W) - xi
    return float(np.mean(np.einsum("ni,ni->n", d, d)))
