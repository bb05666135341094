"""Several views sharing one set of intrinsics: :func:`calibrate_views` (§2.2, eq. (4), beyond the notes).

The total reprojection error of eq. (4) over all views is minimized over the
shared ``(pi, s, k)`` and every view's six extrinsics, starting from Zhang's
closed form (:mod:`.zhang`) for planar views and from Appendix C
(:mod:`.linear`) for the others. The normal matrix has block-arrow structure,
solved by :class:`._lm._ArrowNormal`.
"""

from __future__ import annotations

import numpy as np

from .._validate import DegenerateConfigurationError, as_bool, as_points
from ..camera import Camera
from ..rotation import canonical_rotvec, rotvec_to_matrix
from ._checks import _fit_options, _resize_k
from ._lm import _ArrowNormal, _levenberg_marquardt
from .model import _project_jac
from .results import ConvergenceError, MultiViewResult, _frozen
from .uncertainty import _covariance, _sigma2
from .zhang import _initial_views

__all__ = ["calibrate_views"]


def _as_views(W_views, xi_views):
    """Lists of (N_v, 3) and (N_v, 2) arrays; a single 2-D W is shared by all views."""
    if (isinstance(xi_views, np.ndarray) and xi_views.ndim == 3) or isinstance(xi_views, (list, tuple)):
        xi_list = list(xi_views)
    else:
        shape = getattr(np.asarray(xi_views, dtype=object), "shape", ())
        raise ValueError(
            "xi_views must be a sequence of (N_v, 2) arrays or a (V, N, 2) array, "
            f"got {type(xi_views).__name__} of shape {shape}"
        )
    V = len(xi_list)
    if V == 0:
        raise ValueError("xi_views must contain at least one view, got 0")
    xi_list = [as_points(x, f"xi_views[{v}]", 2, batch=False) for v, x in enumerate(xi_list)]
    if isinstance(W_views, np.ndarray) and W_views.ndim == 2:
        W_list = [W_views] * V
    elif (isinstance(W_views, np.ndarray) and W_views.ndim == 3) or isinstance(W_views, (list, tuple)):
        W_list = list(W_views)
    else:
        raise ValueError(
            "W_views must be an (N, 3) array shared by all views, a (V, N, 3) array "
            f"or a sequence of (N_v, 3) arrays, got {type(W_views).__name__}"
        )
    if len(W_list) != V:
        raise ValueError(f"W_views and xi_views must have the same number of views, got {len(W_list)} and {V}")
    W_list = [as_points(w, f"W_views[{v}]", 3, batch=False) for v, w in enumerate(W_list)]
    for v, (w, x) in enumerate(zip(W_list, xi_list)):
        if w.shape[0] != x.shape[0]:
            raise ValueError(
                f"W_views[{v}] and xi_views[{v}] must have the same number of points, got {w.shape[0]} and {x.shape[0]}"
            )
        if w.shape[0] < 4:
            raise DegenerateConfigurationError(
                f"view {v} has {w.shape[0]} points; a view needs at least 4 (planar target) or 6 (non-coplanar target)"
            )
    return W_list, xi_list


def calibrate_views(
    W_views,
    xi_views,
    initial=None,
    distortion=True,
    max_iterations=100,
    *,
    ftol=1e-12,
    xtol=1e-10,
    gtol=1e-10,
    strict=True,
    model="radial",
    fix_k3=False,
):
    """Calibrate one camera from several views sharing its intrinsics.

    Beyond the notes, which calibrate from one view of a non-coplanar target (§2.2, App. C):
    with a planar target (a printed checkerboard) one view cannot determine
    the camera, but several views at different tilts can [2]_.

    Initialization (distortion zero): for each planar view the homography
    ``H`` from the plane to the image (normalized DLT); from all of them
    Zhang's closed form for ``K`` with zero skew (two linear equations in
    ``B = K^-T K^-1`` per view); then each view's ``R, t`` from ``K^-1 H``.
    Non-planar views use :func:`linear_calibration` (with fewer than two
    planar views, the starting intrinsics are the median of theirs).

    Refinement: Levenberg-Marquardt on the shared ``(pi, s, k)`` and the six
    extrinsics of every view, minimizing the total squared reprojection
    error. The normal matrix has block-arrow structure (intrinsics couple
    with everything, views only with themselves), and is assembled block by
    block without forming the full Jacobian.

    Views may hold different subsets of the target's points (partial views:
    a board cut by the frame's edge or partly covered), each as its own
    ``W_views[v]`` and ``xi_views[v]`` of the same length, for instance
    ``W[index]`` with the ``index`` that
    ``find_checkerboard_corners(..., partial=True)`` returns.

    Parameters
    ----------
    W_views : (N, 3) array_like, (V, N, 3) array_like or sequence of (N_v, 3)
        Target points per view; one 2-D array means the same target in every view.
    xi_views : (V, N, 2) array_like or sequence of (N_v, 2)
        Measured pixels per view.
    initial : Camera or sequence of V Cameras, optional
        A single camera supplies the starting intrinsics (extrinsics are then
        computed); a sequence supplies every view's start (intrinsics from
        the first).
    distortion : bool
        If False, ``k`` is held at 0.
    max_iterations, ftol, xtol, gtol, strict
        As in :func:`calibrate`.
    model : {"radial", "opencv5"}
        ``"radial"`` (default): the notes' ``(k1, k2)``, like OpenCV's
        ``calibrateCamera`` with ``CALIB_ZERO_TANGENT_DIST | CALIB_FIX_K3``.
        ``"opencv5"``: ``(k1, k2, p1, p2, k3)``, like OpenCV's default flags.
    fix_k3 : bool
        With ``model="opencv5"``, hold ``k3`` at its starting value (0 unless
        ``initial`` says otherwise), like ``CALIB_FIX_K3`` and Bouguet's
        toolbox default.

    Returns
    -------
    MultiViewResult

    Raises
    ------
    ValueError
        Bad shapes, NaN/inf, mismatched view counts or lengths.
    DegenerateConfigurationError
        Too few views or points, parallel target planes, collinear points.
    ConvergenceError
        If the refinement does not converge (and ``strict``).

    Examples
    --------
    >>> import numpy as np
    >>> from camcourse.camera import Camera
    >>> g = np.arange(8.0)
    >>> a, b = [m.ravel() for m in np.meshgrid(g, g[:6])]
    >>> board = np.c_[a, b, 0 * a]                      # 8 x 6 corners on z = 0
    >>> views = [Camera(rotvec=[np.pi + rx, ry, 0.1], t=[3.5, 2.5, 12.0] + np.r_[tx, 0, 0],
    ...                 pi=[320, 240], s=[800, 800], k=[-0.1, 0.0])
    ...          for rx, ry, tx in [(0.3, 0.0, 0), (-0.2, 0.3, 2), (0.1, -0.35, -2), (0.25, 0.25, 1)]]
    >>> xi = [c.project(board) for c in views]
    >>> res = calibrate_views(board, xi)
    >>> np.round(res.s, 6), np.round(res.pi, 6), round(res.rms, 9)
    (array([800., 800.]), array([320., 240.]), 0.0)
    """
    W_list, xi_list = _as_views(W_views, xi_views)
    opts = _fit_options(max_iterations, ftol, xtol, gtol, strict, distortion, model)
    if as_bool(fix_k3, "fix_k3") and opts.nk != 5:
        raise ValueError("fix_k3 applies to model='opencv5' only (the radial model has no k3)")
    problem = _Views(W_list, xi_list, _initial_views(W_list, xi_list, initial), opts, fix_k3)
    fit = _levenberg_marquardt(
        problem.evaluate, problem.p0, problem.M, opts.max_iterations, opts.ftol, opts.xtol, opts.gtol
    )
    if not fit.converged and opts.strict:
        raise ConvergenceError(
            f"calibrate_views: {fit.message} (mean squared error went from "
            f"{fit.history[0]:.6g} to {fit.history[-1]:.6g} px^2)"
        )
    return _views_result(problem, fit, opts)


class _Views:
    """Several views packed for the solver: ``p = [pi, s, free k, (r, t) per view]`` and ``evaluate``.

    Views are padded to a common length so that the model runs on (V, n)
    arrays; padded rows get zero residual and zero Jacobian.
    """

    def __init__(self, W_list, xi_list, initial_views, opts, fix_k3):
        pi0, s0, k0, starts = initial_views
        self.V = V = len(W_list)
        self.counts = np.array([w.shape[0] for w in W_list])
        n = int(self.counts.max())
        self.mask = np.arange(n)[None, :] < self.counts[:, None]
        self.Wp = np.empty((V, n, 3))
        self.xip = np.zeros((V, n, 2))
        for v in range(V):
            self.Wp[v] = W_list[v][0]
            self.Wp[v, : self.counts[v]] = W_list[v]
            self.xip[v, : self.counts[v]] = xi_list[v]
        self.M = int(self.counts.sum())
        self.k_init = _resize_k(k0, opts.nk) if opts.distortion else np.zeros(opts.nk)
        nfree = (4 if fix_k3 else opts.nk) if opts.distortion else 0
        self.kfree = np.arange(nfree).astype(int)
        self.ni = 4 + self.kfree.size
        # Columns of the projection Jacobian for the free intrinsics: pi, s, then k in the order of k.
        self.icols = np.r_[6:10, 10 + self.kfree]
        self.p0 = np.concatenate(
            [pi0, s0, self.k_init[self.kfree], np.concatenate([np.r_[c.rotvec, c.t] for c in starts])]
        )
        self.maskf = self.mask[..., None].astype(float)

    def unpack(self, p):
        """``pi, s, k`` and the (V, 6) extrinsics ``[r, t]`` of a parameter vector."""
        k = self.k_init.copy()
        k[self.kfree] = p[4 : self.ni]
        return p[0:2], p[2:4], k, p[self.ni :].reshape(self.V, 6)

    def evaluate(self, p, jac):
        """Residuals, or ``(e, block-arrow J^T J, J^T e)``; None outside the model's domain."""
        pi, s, k, ext = self.unpack(p)
        if not np.all(s > 0):
            return None
        R, dR = rotvec_to_matrix(ext[:, :3], return_jacobian=True)
        proj, X3, J = _project_jac(self.Wp, R, dR, ext[:, 3:], pi, s, k, jac)
        if not np.all(X3[self.mask] > 0):
            return None
        e = (proj - self.xip) * self.maskf
        if not jac:
            return e.ravel()
        J *= self.maskf[..., None]
        V, n2 = self.V, 2 * self.Wp.shape[1]
        Ji = J[..., self.icols].reshape(V, n2, self.ni)
        Je = J[..., 0:6].reshape(V, n2, 6)
        ev = e.reshape(V, n2, 1)
        JiT = np.swapaxes(Ji, 1, 2)
        JeT = np.swapaxes(Je, 1, 2)
        A = _ArrowNormal((JiT @ Ji).sum(axis=0), JiT @ Je, JeT @ Je)
        g = np.concatenate([(JiT @ ev).sum(axis=0)[:, 0], (JeT @ ev)[:, :, 0].ravel()])
        return e.ravel(), A, g


def _views_result(problem, fit, opts):
    """The :class:`MultiViewResult` at the solver's optimum (rotations in the half-open ball)."""
    p, e, A = fit.p, fit.e, fit.A
    ni, V = problem.ni, problem.V
    ext = p[ni:].reshape(V, 6)
    r_canon = canonical_rotvec(ext[:, :3])
    if not np.array_equal(r_canon, ext[:, :3]):
        p = p.copy()
        p[ni:] = np.concatenate([r_canon, ext[:, 3:]], axis=1).ravel()
        e, A, _ = problem.evaluate(p, True)
    pi, s, k, ext = problem.unpack(p)
    cameras = tuple(Camera(rotvec=ext[v, :3], t=ext[v, 3:], pi=pi, s=s, k=k) for v in range(V))
    sse, M, counts = float(e @ e), problem.M, problem.counts
    cov = _covariance(A.intrinsic_inverse(), _sigma2(sse, 2 * M, p.size), np.r_[0:4, 4 + problem.kfree], 4 + opts.nk)
    e3 = e.reshape(V, -1, 2)
    per_view = np.sqrt(np.einsum("vni,vni->v", e3, e3) / counts)
    return MultiViewResult(
        pi=_frozen(pi),
        s=_frozen(s),
        k=_frozen(k),
        cameras=cameras,
        rms=float(np.sqrt(sse / M)),
        per_view_rms=_frozen(per_view),
        covariance=_frozen(cov),
        std=_frozen(np.sqrt(np.diag(cov))),
        iterations=fit.iterations,
        cost_history=_frozen(fit.history),
        converged=fit.converged,
        message=fit.message,
        residuals=tuple(_frozen(e3[v, : counts[v]]) for v in range(V)),
        model=opts.model,
    )
