"""One view, nonlinear refinement: :func:`calibrate` minimizes ``e(p)`` of eq. (4) (§2.2).

Starting from the linear solution of Appendix C (:mod:`.linear`), the twelve
parameters ``p = [r, t, pi, s1, s2, k1, k2]`` are refined by
Levenberg-Marquardt (:mod:`._lm`) with the analytic Jacobian of
:mod:`.model`, and the covariance of the estimate is reported.
"""

from __future__ import annotations

import numpy as np

from .._validate import DegenerateConfigurationError, as_camera
from ..camera import Camera
from ..rotation import canonical_rotvec, rotvec_to_matrix
from ._checks import _check_pair, _fit_options, _resize_k
from ._lm import _DenseNormal, _levenberg_marquardt
from .linear import _is_planar, linear_calibration
from .model import _project_jac
from .results import CalibrationResult, ConvergenceError, _frozen
from .uncertainty import _covariance, _sigma2

__all__ = ["calibrate"]


def calibrate(
    W,
    xi,
    initial=None,
    distortion=True,
    max_iterations=100,
    *,
    ftol=1e-12,
    xtol=1e-10,
    gtol=1e-10,
    strict=True,
    model="radial",
):
    """Calibrate one camera from one view of a non-coplanar target (§2.2, eq. (4)).

    Minimizes ``e(p) = (1/N) sum |c(W_n; p) - xi_n|^2`` over
    ``p = [r, t, pi, s1, s2, k1, k2]`` by Levenberg-Marquardt, starting from
    :func:`linear_calibration` (``p0`` of the notes, ``k = 0``) or from
    ``initial``. With ``e`` the (2N,) residual vector and ``J`` its analytic
    Jacobian (:func:`projection_jacobian`), each iteration:

    1. solves ``(J^T J + lam D) delta = -J^T e`` with ``D = diag(J^T J)``
       (Marquardt's scaling: the step does not depend on the units of each
       parameter, pixels for ``pi`` and ``s``, radians for ``r``);
    2. compares the actual decrease of ``|e|^2`` at ``p + delta`` with the
       decrease predicted by the linearized model; their ratio ``rho``
       decides: ``rho > 0`` accepts the step and shrinks ``lam`` (by up to
       3x, Nielsen's rule [3]_), ``rho <= 0`` (or a step that puts a point
       behind the camera) rejects it and raises ``lam`` (2x, 4x, 8x, ...),
       moving towards a short gradient-descent step;
    3. stops when the relative decrease of the cost (actual and predicted)
       is below ``ftol``, the scaled step is below ``xtol`` relative to the
       scaled parameters, or the scaled gradient is below ``gtol``.

    The covariance of the estimate is ``sigma^2 (J^T J)^-1`` at the optimum
    with ``sigma^2 = |e|^2 / (2N - n_params)`` the residual variance: for
    independent Gaussian pixel noise this is, to first order, the
    Cramer-Rao bound (the tests check it by Monte Carlo).

    Parameters
    ----------
    W : (N, 3) array_like
        World points, N >= 6, not all on one plane.
    xi : (N, 2) array_like
        Measured pixels.
    initial : Camera, optional
        Starting camera; all points must be in front of it.
    distortion : bool
        If False, ``k`` is held at 0 and only the other 10 parameters are
        estimated; the ``k`` rows and columns of the covariance are then 0.
    max_iterations : int
    ftol, xtol, gtol : float
        Convergence tolerances (relative cost decrease, relative scaled step,
        scaled gradient).
    strict : bool
        If True (default) failure to converge raises :class:`ConvergenceError`;
        if False the result is returned with ``converged=False``.
    model : {"radial", "opencv5"}
        ``"radial"`` (default): the notes' ``k = (k1, k2)``. ``"opencv5"``:
        OpenCV's ``(k1, k2, p1, p2, k3)``; ``p`` then has 15 entries and the
        covariance is (15, 15).

    Returns
    -------
    CalibrationResult

    Raises
    ------
    ValueError
        Bad shapes, NaN/inf, mismatched lengths, points behind ``initial``, unknown ``model``.
    DegenerateConfigurationError
        From :func:`linear_calibration`, or when ``J^T J`` is singular.
    ConvergenceError
        A RuntimeError: ``max_iterations`` reached without convergence.

    Examples
    --------
    >>> import numpy as np
    >>> from camcourse.camera import Camera
    >>> g = np.arange(6.0)
    >>> a, b = [m.ravel() for m in np.meshgrid(g, g)]
    >>> W = np.concatenate([np.c_[a, b, 0 * a], np.c_[0 * a, b, a + 1]])
    >>> truth = Camera(rotvec=[2.0, 0.6, -0.5], t=[10.0, 4.0, 8.0], pi=[320, 240],
    ...                s=[800, 790], k=[-0.2, 0.05])
    >>> xi = truth.project(W) + np.random.default_rng(0).normal(0, 0.1, (len(W), 2))
    >>> res = calibrate(W, xi)
    >>> res.converged, bool(res.rms < 0.15), bool(np.all(np.abs(res.camera.s - truth.s) < 4 * res.std[8:10]))
    (True, True, True)
    """
    W, xi = _check_pair(W, xi)
    opts = _fit_options(max_iterations, ftol, xtol, gtol, strict, distortion, model)
    problem = _OneView(W, xi, _starting_camera(W, xi, initial), opts)
    fit = _levenberg_marquardt(
        problem.evaluate, problem.p0, problem.N, opts.max_iterations, opts.ftol, opts.xtol, opts.gtol
    )
    if not fit.converged and opts.strict:
        raise ConvergenceError(
            f"calibrate: {fit.message} (e(p) went from {fit.history[0]:.6g} to "
            f"{fit.history[-1]:.6g} px^2); try a better initial camera or more iterations"
        )
    return _one_view_result(problem, fit)


def _starting_camera(W, xi, initial):
    """``p0``: :func:`linear_calibration`, or ``initial`` once checked to see every point."""
    N = W.shape[0]
    if N < 6:
        raise DegenerateConfigurationError(
            f"calibration needs at least 6 points (2 equations each for 12 parameters), got {N}"
        )
    if _is_planar(W):
        # A plane's image is a homography (8 numbers), fewer than the 10
        # parameters of a distortion-free camera: no start can fix that.
        raise DegenerateConfigurationError(
            "the world points are coplanar; a single-view calibration needs a non-coplanar "
            "target (or use calibrate_views with several views of the plane)"
        )
    if initial is None:
        return linear_calibration(W, xi)
    start = as_camera(initial, "initial")
    behind = int(np.count_nonzero(~start.in_front(W)))
    if behind:
        raise ValueError(
            f"initial: {behind} of {N} world points are behind the initial camera "
            "(X3 <= 0); give a camera that sees the target"
        )
    return start


class _OneView:
    """One view's problem packed for the solver: the free entries of ``p`` and ``evaluate``.

    ``p`` is ordered as ``Camera.to_vector()`` (12 entries, 15 with the
    five-coefficient model); with ``distortion=False`` only the first 10 are
    free and ``k`` stays 0.
    """

    def __init__(self, W, xi, start, opts):
        self.W1, self.xi_flat, self.N = W[None], xi.ravel(), W.shape[0]
        self.p_full = np.concatenate([start.to_vector()[:10], _resize_k(start.k, opts.nk)])
        if not opts.distortion:
            self.p_full[10:] = 0.0
        self.free = np.arange(self.p_full.size) if opts.distortion else np.arange(10)
        self.p0 = self.p_full[self.free]

    def full(self, pf):
        """All of ``p`` from its free entries."""
        pp = self.p_full.copy()
        pp[self.free] = pf
        return pp

    def evaluate(self, pf, jac):
        """Residuals, or ``(e, J^T J, J^T e)``; None outside the model's domain (the solver's contract)."""
        pp = self.full(pf)
        R, dR = rotvec_to_matrix(pp[0:3], return_jacobian=True)
        proj, X3, J = _project_jac(self.W1, R[None], dR[None], pp[None, 3:6], pp[6:8], pp[8:10], pp[10:], jac)
        if not (np.all(X3 > 0) and np.all(pp[8:10] > 0)):
            return None
        e = proj.ravel() - self.xi_flat
        if not jac:
            return e
        J = J.reshape(2 * self.N, pp.size)[:, self.free]
        return e, _DenseNormal(J.T @ J), J.T @ e


def _one_view_result(problem, fit):
    """The :class:`CalibrationResult` at the solver's optimum."""
    p_full = problem.full(fit.p)
    e, A = fit.e, fit.A
    # Report the rotation in the half-open ball; if that changed the vector,
    # the Jacobian (and so the covariance) must be taken at the new one.
    r_canon = canonical_rotvec(p_full[:3])
    if not np.array_equal(r_canon, p_full[:3]):
        p_full[:3] = r_canon
        e, A, _ = problem.evaluate(p_full[problem.free], True)
    sse, N, free = float(e @ e), problem.N, problem.free
    cov = _covariance(A.inverse(), _sigma2(sse, 2 * N, free.size), free, p_full.size)
    return CalibrationResult(
        camera=Camera.from_vector(p_full),
        rms=float(np.sqrt(sse / N)),
        residuals=_frozen(e.reshape(N, 2)),
        covariance=_frozen(cov),
        std=_frozen(np.sqrt(np.diag(cov))),
        iterations=fit.iterations,
        cost_history=_frozen(fit.history),
        converged=fit.converged,
        message=fit.message,
    )
