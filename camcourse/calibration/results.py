"""What a calibration returns: the result records of §2.2's fits (eq. (4)).

:class:`CalibrationResult` holds one view's optimum ``p*`` of the
reprojection error ``e(p)`` (eq. (4)) with its residuals and the covariance
``sigma^2 (J^T J)^-1``; :class:`MultiViewResult` the same for several views
sharing one set of intrinsics. :class:`ConvergenceError` is raised when
Levenberg-Marquardt stops before a convergence test is met.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import Camera

__all__ = ["CalibrationResult", "ConvergenceError", "MultiViewResult"]


class ConvergenceError(RuntimeError):
    """Levenberg-Marquardt stopped before meeting its convergence tests.

    Raised by :func:`calibrate` and :func:`calibrate_views` (unless
    ``strict=False``) so that no half-optimized camera is returned silently.
    """


def _frozen(a):
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class CalibrationResult:
    """Outcome of :func:`calibrate` (one view, eq. (4), §2.2).

    Attributes
    ----------
    camera : Camera
        The calibrated camera ``p*``.
    rms : float
        ``sqrt(e(p*))`` in pixels: the root of the mean over points of the
        squared residual norm (OpenCV's ``calibrateCamera`` return value).
    residuals : (N, 2) ndarray
        ``c(W_n; p*) - xi_n`` in pixels.
    covariance : (12, 12) ndarray
        ``sigma^2 (J^T J)^-1`` in the order of ``p`` (``Camera.to_vector``;
        (15, 15) with ``model="opencv5"``),
        ``sigma^2 = sum of squared residuals / (2N - n_params)``. Rows and
        columns of parameters held fixed (``k`` when ``distortion=False``)
        are zero; all entries are nan when ``2N == n_params`` (no redundancy
        left to estimate the noise).
    std : (12,) ndarray
        Square roots of the diagonal of ``covariance``.
    iterations : int
        Levenberg-Marquardt iterations (linear solves) taken.
    cost_history : (iterations_accepted + 1,) ndarray
        ``e(p)`` at the start and after each accepted step (non-increasing).
    converged : bool
        Whether a convergence test was met (always True unless ``strict=False``).
    message : str
        Which test stopped the iteration.

    Examples
    --------
    >>> import numpy as np
    >>> from camcourse.calibration import calibrate
    >>> from camcourse.camera import Camera
    >>> g = np.arange(5.0)
    >>> a, b = [m.ravel() for m in np.meshgrid(g, g)]
    >>> W = np.concatenate([np.c_[a, b, 0 * a], np.c_[0 * a, b, a + 1]])   # two walls
    >>> truth = Camera(rotvec=[2.0, 0.6, -0.5], t=[9.0, 3.0, 7.0], pi=[320, 240], s=[800, 790])
    >>> res = calibrate(W, truth.project(W), distortion=False)
    >>> res.residuals.shape, res.covariance.shape, res.std.shape, bool(res.rms < 1e-6)
    ((50, 2), (12, 12), (12,), True)
    """

    camera: Camera
    rms: float
    residuals: np.ndarray
    covariance: np.ndarray
    std: np.ndarray
    iterations: int
    cost_history: np.ndarray
    converged: bool = True
    message: str = ""


@dataclass(frozen=True)
class MultiViewResult:
    """Outcome of :func:`calibrate_views` (several views, shared intrinsics; §2.2, eq. (4)).

    Attributes
    ----------
    pi, s : (2,) ndarray
        Shared intrinsics.
    k : (2,) or (5,) ndarray
        Shared distortion, ``(k1, k2)`` or ``(k1, k2, p1, p2, k3)`` (``model``).
    cameras : tuple of Camera
        One camera per view (same intrinsics, own extrinsics).
    rms : float
        ``sqrt`` of the mean over all points of all views of the squared
        residual norm (OpenCV's definition).
    per_view_rms : (V,) ndarray
    covariance : (6, 6) or (9, 9) ndarray
        Covariance of ``(pi1, pi2, s1, s2, k1, k2[, p1, p2, k3])`` from the
        joint normal matrix (extrinsics marginalized out); zero rows/columns
        for the coefficients held fixed (all of ``k`` when ``distortion=False``).
    std : (6,) or (9,) ndarray
    iterations : int
    cost_history : ndarray
        Mean squared reprojection error over all points, after each accepted step.
    converged : bool
    message : str
    residuals : tuple of (N_v, 2) ndarray
        Per view, projected minus measured pixels.
    model : str
        ``"radial"`` or ``"opencv5"``.

    Examples
    --------
    >>> import numpy as np
    >>> from camcourse.calibration import calibrate_views
    >>> from camcourse.camera import Camera
    >>> g = np.arange(6.0)
    >>> a, b = [m.ravel() for m in np.meshgrid(g, g[:5])]
    >>> board = np.c_[a, b, 0 * a]                        # 6 x 5 corners on z = 0
    >>> views = [Camera(rotvec=[np.pi + rx, ry, 0.0], t=[2.5, 2.0, 10.0], pi=[320, 240], s=[800, 800])
    ...          for rx, ry in [(0.3, 0.0), (-0.2, 0.3), (0.1, -0.35)]]
    >>> res = calibrate_views(board, [c.project(board) for c in views], distortion=False)
    >>> len(res.cameras), res.per_view_rms.shape, res.covariance.shape, np.round(res.s, 6)
    (3, (3,), (6, 6), array([800., 800.]))
    """

    pi: np.ndarray
    s: np.ndarray
    k: np.ndarray
    cameras: tuple
    rms: float
    per_view_rms: np.ndarray
    covariance: np.ndarray
    std: np.ndarray
    iterations: int
    cost_history: np.ndarray
    converged: bool = True
    message: str = ""
    residuals: tuple = ()
    model: str = "radial"
