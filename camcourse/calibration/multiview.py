"""Several views sharing one set of intrinsics: :func:`calibrate_views` (§2.2, eq. (4), beyond the notes).

The total reprojection error of eq. (4) over all views is minimized over the
shared ``(pi, s, k)`` and every view's six extrinsics, starting from Zhang's
closed form (:mod:`.zhang`) for planar views and from Appendix C
(:mod:`.linear`) for the others. The normal matrix has block-arrow structure,
solved by :class:`._lm._ArrowNormal`.
"""

from __future__ import annotations

import numpy as np

from .._validate import DegenerateConfigurationError, as_points
from ..camera import Camera
from ..rotation import canonical_rotvec, rotvec_to_matrix
from ._checks import _check_camera, _check_flag, _check_iterations, _check_model, _check_tol, _resize_k
from ._lm import _ArrowNormal, _levenberg_marquardt
from .linear import _is_planar
from .model import _project_jac
from .results import ConvergenceError, MultiViewResult, _frozen
from .uncertainty import _sigma2, _singular_at_optimum
from .zhang import _extrinsics_from_homography, _homography, _linear_view, _plane_frame, _zhang_intrinsics

__all__ = ["calibrate_views"]


def _as_views(W_views, xi_views):
    """Lists of (N_v, 3) and (N_v, 2) arrays; a single 2-D W is shared by all views."""
    if isinstance(xi_views, np.ndarray) and xi_views.ndim == 3:
        xi_list = list(xi_views)
    elif isinstance(xi_views, (list, tuple)):
        xi_list = list(xi_views)
    else:
        shape = getattr(np.asarray(xi_views, dtype=object), "shape", ())
        raise ValueError("xi_views must be a sequence of (N_v, 2) arrays or a (V, N, 2) array, "
                         f"got {type(xi_views).__name__} of shape {shape}")
    V = len(xi_list)
    if V == 0:
        raise ValueError("xi_views must contain at least one view, got 0")
    xi_list = [as_points(x, f"xi_views[{v}]", 2, batch=False) for v, x in enumerate(xi_list)]
    if isinstance(W_views, np.ndarray) and W_views.ndim == 2:
        W_list = [W_views] * V
    elif isinstance(W_views, np.ndarray) and W_views.ndim == 3:
        W_list = list(W_views)
    elif isinstance(W_views, (list, tuple)):
        W_list = list(W_views)
    else:
        raise ValueError("W_views must be an (N, 3) array shared by all views, a (V, N, 3) array "
                         f"or a sequence of (N_v, 3) arrays, got {type(W_views).__name__}")
    if len(W_list) != V:
        raise ValueError("W_views and xi_views must have the same number of views, "
                         f"got {len(W_list)} and {V}")
    W_list = [as_points(w, f"W_views[{v}]", 3, batch=False) for v, w in enumerate(W_list)]
    for v, (w, x) in enumerate(zip(W_list, xi_list)):
        if w.shape[0] != x.shape[0]:
            raise ValueError(f"W_views[{v}] and xi_views[{v}] must have the same number of points, "
                             f"got {w.shape[0]} and {x.shape[0]}")
        if w.shape[0] < 4:
            raise DegenerateConfigurationError(
                f"view {v} has {w.shape[0]} points; a view needs at least 4 (planar target) "
                "or 6 (non-coplanar target)")
    return W_list, xi_list



def calibrate_views(W_views, xi_views, initial=None, distortion=True, max_iterations=100, *,
                    ftol=1e-12, xtol=1e-10, gtol=1e-10, strict=True, model="radial", fix_k3=False):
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
    max_iterations = _check_iterations(max_iterations)
    distortion = _check_flag(distortion, "distortion")
    nk = _check_model(model)
    fix_k3 = _check_flag(fix_k3, "fix_k3")
    if fix_k3 and nk != 5:
        raise ValueError("fix_k3 applies to model='opencv5' only (the radial model has no k3)")
    ftol, xtol, gtol = (_check_tol(v, n) for v, n in ((ftol, "ftol"), (xtol, "xtol"), (gtol, "gtol")))
    V = len(W_list)
    planar = [_is_planar(w) for w in W_list]

    starts = None
    if initial is not None:
        if isinstance(initial, Camera):
            pi0, s0, k0 = initial.pi, initial.s, initial.k
        elif isinstance(initial, (list, tuple)):
            if len(initial) != V:
                raise ValueError(f"initial must have one Camera per view ({V}), got {len(initial)}")
            starts = [_check_camera(c, f"initial[{v}]") for v, c in enumerate(initial)]
            pi0, s0, k0 = starts[0].pi, starts[0].s, starts[0].k
        else:
            raise ValueError("initial must be None, a Camera or a sequence of Cameras, "
                             f"got {type(initial).__name__}")
        K = np.array([[s0[0], 0, pi0[0]], [0, s0[1], pi0[1]], [0, 0, 1.0]])
    else:
        k0 = np.zeros(2)
    homographies, linear = {}, {}
    for v in range(V if starts is None else 0):
        if planar[v]:
            c, E = _plane_frame(W_list[v])
            uv = (W_list[v] - c) @ E[:2].T
            homographies[v] = (_homography(uv, xi_list[v], f"view {v}"), c, E)
    if initial is None:
        if len(homographies) >= 2:
            K = _zhang_intrinsics([h[0] for h in homographies.values()],
                                  np.concatenate([xi_list[v] for v in homographies]))
        elif len(homographies) < V:
            for v in range(V):
                if not planar[v]:
                    linear[v] = _linear_view(W_list[v], xi_list[v], v)
            K = np.median(np.stack([c.K for c in linear.values()]), axis=0)
        else:
            raise DegenerateConfigurationError(
                "one view of a planar target cannot determine the intrinsics; give at least two "
                "views (three or more recommended) at different tilts, or a non-coplanar target")
    if starts is None:
        starts = []
        for v in range(V):
            if planar[v]:
                R, t = _extrinsics_from_homography(homographies[v][0], K, *homographies[v][1:])
                starts.append(Camera.from_matrix(R, t, K[:2, 2], (K[0, 0], K[1, 1])))
            else:
                if v not in linear:
                    linear[v] = _linear_view(W_list[v], xi_list[v], v)
                starts.append(linear[v])
    for v, cam in enumerate(starts):
        behind = int(np.count_nonzero(~cam.in_front(W_list[v])))
        if behind and isinstance(initial, (list, tuple)):
            raise ValueError(f"initial: view {v} has {behind} of {W_list[v].shape[0]} points behind its "
                             "starting camera (X3 <= 0)")
        if behind:
            raise DegenerateConfigurationError(
                f"the initialization places {behind} of {W_list[v].shape[0]} points of view {v} behind "
                "the camera; the correspondences of that view are probably wrong")

    # Pad views to a common length so the model runs as (V, n) arrays;
    # padded rows get zero residual and zero Jacobian.
    counts = np.array([w.shape[0] for w in W_list])
    n = int(counts.max())
    mask = np.arange(n)[None, :] < counts[:, None]
    Wp = np.empty((V, n, 3))
    xip = np.zeros((V, n, 2))
    for v in range(V):
        Wp[v] = W_list[v][0]
        Wp[v, :counts[v]] = W_list[v]
        xip[v, :counts[v]] = xi_list[v]
    M = int(counts.sum())
    k_init = _resize_k(k0, nk) if distortion else np.zeros(nk)
    kfree = (np.arange(4 if fix_k3 else nk) if distortion else np.arange(0)).astype(int)
    ni = 4 + kfree.size
    # Columns of the projection Jacobian for the free intrinsics: pi, s, then k in the order of k.
    icols = np.r_[6:10, 10 + kfree]
    p0 = np.concatenate([[K[0, 2], K[1, 2], K[0, 0], K[1, 1]], k_init[kfree],
                         np.concatenate([np.r_[c.rotvec, c.t] for c in starts])])
    n_par = p0.size
    maskf = mask[..., None].astype(float)

    def unpack(p):
        k = k_init.copy()
        k[kfree] = p[4:ni]
        ext = p[ni:].reshape(V, 6)
        return p[0:2], p[2:4], k, ext

    def evaluate(p, jac):
        pi, s, k, ext = unpack(p)
        if not np.all(s > 0):
            return None
        R, dR = rotvec_to_matrix(ext[:, :3], return_jacobian=True)
        proj, X3, J = _project_jac(Wp, R, dR, ext[:, 3:], pi, s, k, jac)
        if not np.all(X3[mask] > 0):
            return None
        e = (proj - xip) * maskf
        if not jac:
            return e.ravel()
        J *= maskf[..., None]
        Ji = J[..., icols].reshape(V, 2 * n, ni)
        Je = J[..., 0:6].reshape(V, 2 * n, 6)
        ev = e.reshape(V, 2 * n, 1)
        JiT = np.swapaxes(Ji, 1, 2)
        JeT = np.swapaxes(Je, 1, 2)
        A = _ArrowNormal((JiT @ Ji).sum(axis=0), JiT @ Je, JeT @ Je)
        g = np.concatenate([(JiT @ ev).sum(axis=0)[:, 0], (JeT @ ev)[:, :, 0].ravel()])
        return e.ravel(), A, g

    p, e, A, history, iterations, converged, message = _levenberg_marquardt(
        evaluate, p0, M, max_iterations, ftol, xtol, gtol)
    if not converged and strict:
        raise ConvergenceError(f"calibrate_views: {message} (mean squared error went from "
                               f"{history[0]:.6g} to {history[-1]:.6g} px^2)")
    ext = p[ni:].reshape(V, 6)
    r_canon = canonical_rotvec(ext[:, :3])
    if not np.array_equal(r_canon, ext[:, :3]):
        p = p.copy()
        p[ni:] = np.concatenate([r_canon, ext[:, 3:]], axis=1).ravel()
        e, A, _ = evaluate(p, True)
    pi, s, k, ext = unpack(p)
    cameras = tuple(Camera(rotvec=ext[v, :3], t=ext[v, 3:], pi=pi, s=s, k=k) for v in range(V))
    sse = float(e @ e)
    Sinv = A.intrinsic_inverse()
    if Sinv is None:
        raise _singular_at_optimum()
    cov = np.zeros((4 + nk, 4 + nk))
    iidx = np.r_[0:4, 4 + kfree]
    cov[np.ix_(iidx, iidx)] = _sigma2(sse, 2 * M, n_par) * Sinv
    e3 = e.reshape(V, n, 2)
    per_view = np.sqrt(np.einsum("vni,vni->v", e3, e3) / counts)
    return MultiViewResult(
        pi=_frozen(pi), s=_frozen(s), k=_frozen(k), cameras=cameras,
        rms=float(np.sqrt(sse / M)), per_view_rms=_frozen(per_view),
        covariance=_frozen(cov), std=_frozen(np.sqrt(np.diag(cov))),
        iterations=iterations, cost_history=_frozen(history), converged=converged,
        message=message, residuals=tuple(_frozen(e3[v, :counts[v]]) for v in range(V)),
        model=model,
    )
