"""Benchmark: camcourse.calibration against OpenCV's calibrateCamera (issue 3).

Two cases, on the same synthetic data for both libraries:

* ``calibrate``: one view of a 432-point three-plane (non-coplanar) target,
  sigma 0.3 px, against ``cv2.calibrateCamera`` with
  ``CALIB_USE_INTRINSIC_GUESS | CALIB_ZERO_TANGENT_DIST | CALIB_FIX_K3`` and
  the same starting K (our linear result), so both fit the notes' 12
  parameters from the same start.
* ``calibrate_views``: 20 views of a 13 x 12 checkerboard (156 corners),
  sigma 0.2 px, against ``cv2.calibrateCamera`` with
  ``CALIB_ZERO_TANGENT_DIST | CALIB_FIX_K3`` (both do their own Zhang-style
  initialization).

Prints median wall times (camcourse, OpenCV, ratio = camcourse / OpenCV) and
the rms both reach.

A second table answers "why not ``scipy.optimize.least_squares``?" (the
docstring of ``camcourse.calibration._lm`` quotes it): the same two problems,
from the same start and with the same analytic Jacobian, solved by
camcourse's Levenberg-Marquardt and by ``least_squares(method="lm")``
(MINPACK, with its own column scaling ``x_scale="jac"``, the same tolerances).
For 20 views scipy has no way to use the block-arrow structure of ``J^T J``
(MINPACK factorizes the dense 6240 x 126 Jacobian); camcourse eliminates the
views' extrinsics by a Schur complement.

Run: ``.venv/bin/python benchmarks/bench_calibration.py``.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import least_squares

from camcourse.calibration import calibrate, calibrate_views, linear_calibration
from camcourse.calibration.model import _project_jac
from camcourse.calibration.zhang import _initial_views
from camcourse.camera import Camera
from camcourse.rotation import matrix_to_rotvec, rotvec_to_matrix


def _three_plane_case(rng):
    g = np.arange(12) + 0.5
    a, b = (m.ravel() for m in np.meshgrid(g, g))
    z = np.zeros_like(a)
    W = np.concatenate([np.c_[a, b, z], np.c_[z, a, b], np.c_[a, z, b]])
    c = np.array([30.0, 25.0, 22.0])
    k = np.array([6.0, 6.0, 6.0]) - c
    k /= np.linalg.norm(k)
    i = np.cross(k, [0, 0, 1.0])
    i /= np.linalg.norm(i)
    R = np.array([i, np.cross(k, i), k])
    cam = Camera(rotvec=matrix_to_rotvec(R), t=c, pi=[320, 240], s=[800, 790], k=[-0.2, 0.05])
    return W, cam.project(W) + rng.normal(0, 0.3, (len(W), 2))


def _checkerboard_views(rng, n_views=20):
    a, b = (m.ravel() for m in np.meshgrid(np.arange(13.0), np.arange(12.0)))
    W = np.c_[a, b, np.zeros_like(a)]
    centre = W.mean(axis=0)
    xis = []
    while len(xis) < n_views:
        rv = np.array([np.pi, 0, 0]) + rng.normal(0, 0.35, 3)
        rv[2] = rng.normal(0, 0.2)
        R = rotvec_to_matrix(rv)
        T = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(18, 28)])
        cam = Camera(rotvec=matrix_to_rotvec(R), t=centre - R.T @ T, pi=[322, 238], s=[810, 805], k=[-0.25, 0.08])
        if not cam.in_front(W).all():
            continue
        xi = cam.project(W)
        if xi.min() < 5 or xi[:, 0].max() > 635 or xi[:, 1].max() > 475:
            continue
        xis.append(xi + rng.normal(0, 0.2, xi.shape))
    return W, xis


def _median_times(fa, fb, repeats):
    """Median wall times of fa and fb, calls interleaved so that changing
    load from other processes hits both alike."""
    out_a, out_b = fa(), fb()  # warm-up (imports, caches)
    ta, tb = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fa()
        t1 = time.perf_counter()
        fb()
        t2 = time.perf_counter()
        ta.append(t1 - t0)
        tb.append(t2 - t1)
    return float(np.median(ta)), float(np.median(tb)), out_a, out_b


def _scipy_problem(Ws, xis):
    """Residual and Jacobian of the views (shared pi, s, k; one r, t each) for least_squares.

    Parameters are ordered ``pi, s, k, (r, t) per view``, as calibrate_views'
    (one view: ``pi, s, k, r, t`` -- the same numbers as calibrate's ``p`` in
    another order).
    """
    Wp, xip, V = np.stack(Ws), np.stack(xis), len(Ws)

    def model(p, jac):
        ext = p[6:].reshape(V, 6)
        R, dR = rotvec_to_matrix(ext[:, :3], return_jacobian=True)
        return _project_jac(Wp, R, dR, ext[:, 3:], p[0:2], p[2:4], p[4:6], jac)

    def fun(p):
        return (model(p, False)[0] - xip).ravel()

    def jac(p):
        J = model(p, True)[2]  # (V, n, 2, 12)
        out = np.zeros((V, J.shape[1], 2, 6 + 6 * V))
        out[..., :6] = J[..., 6:12]
        for v in range(V):
            out[v, ..., 6 + 6 * v : 12 + 6 * v] = J[v, ..., 0:6]
        return out.reshape(-1, 6 + 6 * V)

    return fun, jac


def _start_vector(cams):
    c = cams[0]
    return np.concatenate([c.pi, c.s, c.k, *[np.r_[c.rotvec, c.t] for c in cams]])


def scipy_comparison(rng):
    """Rows (case, camcourse s, scipy s, camcourse rms, scipy rms, max |parameter difference| / std)."""
    rows = []
    W, xi = _three_plane_case(rng)
    lin = linear_calibration(W, xi)
    fun, jac = _scipy_problem([W], [xi])
    p0 = _start_vector([lin])
    tol = {"ftol": 1e-12, "xtol": 1e-10, "gtol": 1e-10}  # calibrate's defaults
    t_ours, t_sp, res, sp = _median_times(
        lambda: calibrate(W, xi, initial=lin),
        lambda: least_squares(fun, p0, jac, method="lm", x_scale="jac", **tol),
        100,
    )
    ours = _start_vector([res.camera])
    std = np.r_[res.std[6:12], res.std[0:6]]
    rows.append(
        (
            "1 view x 432 pts, from the linear start",
            t_ours,
            t_sp,
            res.rms,
            np.sqrt(2 * sp.cost / len(W)),
            np.max(np.abs(ours - sp.x) / std),
        )
    )

    W, xis = _checkerboard_views(rng)
    start = _initial_views([W] * len(xis), xis, None)[3]  # Zhang's closed form, as calibrate_views'
    fun, jac = _scipy_problem([W] * len(xis), xis)
    p0 = _start_vector(start)
    t_ours, t_sp, res, sp = _median_times(
        lambda: calibrate_views(W, xis, initial=list(start)),
        lambda: least_squares(fun, p0, jac, method="lm", x_scale="jac", **tol),
        5,
    )
    ours = _start_vector(res.cameras)
    rows.append(
        (
            "20 views x 156 corners (dense for scipy)",
            t_ours,
            t_sp,
            res.rms,
            np.sqrt(2 * sp.cost / (len(W) * len(xis))),
            np.max(np.abs(ours[:6] - sp.x[:6]) / res.std),
        )
    )
    return rows


def main():
    import cv2

    rng = np.random.default_rng(0)
    rows = []

    W, xi = _three_plane_case(rng)
    K0 = linear_calibration(W, xi).K
    flags = cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    obj, img = [W], [xi.reshape(-1, 1, 2)]
    t_ours, t_cv, res, out = _median_times(
        lambda: calibrate(W, xi),
        lambda: cv2.calibrateCamera(obj, img, (640, 480), K0.copy(), np.zeros(5), flags=flags),
        200,
    )
    rows.append(("calibrate, 1 view x 432 pts (3-D)", t_ours, t_cv, res.rms, out[0]))

    W, xis = _checkerboard_views(rng)
    flags = cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    obj, img = [W] * len(xis), [x.reshape(-1, 1, 2) for x in xis]
    t_ours, t_cv, res, out = _median_times(
        lambda: calibrate_views(W, xis), lambda: cv2.calibrateCamera(obj, img, (640, 480), None, None, flags=flags), 30
    )
    rows.append(("calibrate_views, 20 views x 156 corners", t_ours, t_cv, res.rms, out[0]))

    print(
        f"{'case':42s} {'camcourse':>12s} {'OpenCV':>12s} {'ratio':>7s} {'rms ours (px)':>16s} {'rms OpenCV (px)':>16s}"
    )
    for name, a, b, ra, rb in rows:
        print(f"{name:42s} {a * 1e3:9.2f} ms {b * 1e3:9.2f} ms {a / b:7.2f} {ra:16.12f} {rb:16.12f}")

    print()
    print(
        f"{'Levenberg-Marquardt, same start and Jacobian':42s} {'camcourse':>12s} {'least_sq lm':>12s} "
        f"{'ratio':>7s} {'rms ours (px)':>16s} {'rms scipy (px)':>16s} {'max |dp|/std':>13s}"
    )
    for name, a, b, ra, rb, dz in scipy_comparison(np.random.default_rng(0)):
        print(f"{name:42s} {a * 1e3:9.2f} ms {b * 1e3:9.2f} ms {a / b:7.2f} {ra:16.12f} {rb:16.12f} {dz:13.2e}")


if __name__ == "__main__":
    main()
