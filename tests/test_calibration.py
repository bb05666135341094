"""Tests for camcourse.calibration (§2.2, App. C of the notes; issue 3).

Independent references used here: finite differences (Jacobians), the
notes' own construction of q from A, R, t (DLT), OpenCV's calibrateCamera
(test-only cross-check), Zhang's published calibration of his own data, and
the Cramer-Rao bound checked by Monte Carlo.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import io as scipy_io

from camcourse import DegenerateConfigurationError, features, imaging, targets
from camcourse.calibration import (
    CalibrationResult,
    ConvergenceError,
    MultiViewResult,
    _unpack,
    calibrate,
    calibrate_views,
    dlt_matrix,
    hartley_normalization,
    linear_calibration,
    projection_jacobian,
    reprojection_error,
    unpack_q,
)
from camcourse.camera import Camera
from camcourse.rotation import matrix_to_rotvec, nearest_rotation, rotvec_to_matrix

# --------------------------------------------------------------------------
# Synthetic data
# --------------------------------------------------------------------------


def look_at(centre, target, roll=0.0):
    """Rotation whose third row (the optical axis k) points from centre to target."""
    k = np.asarray(target, float) - centre
    k /= np.linalg.norm(k)
    i = np.cross(k, [0.0, 0.0, 1.0])
    i /= np.linalg.norm(i)
    j = np.cross(k, i)
    c, s = np.cos(roll), np.sin(roll)
    return np.array([c * i + s * j, -s * i + c * j, k])


def three_plane_target(n=12, square=1.0):
    """Inside corner of a cube: n x n points on each of x = 0, y = 0, z = 0 (3 n^2 points)."""
    g = (np.arange(n) + 0.5) * square
    a, b = (m.ravel() for m in np.meshgrid(g, g))
    z = np.zeros_like(a)
    return np.concatenate([np.c_[a, b, z], np.c_[z, a, b], np.c_[a, z, b]])


def corner_camera(k=(-0.2, 0.05), centre=(30.0, 25.0, 22.0), roll=0.1):
    c = np.array(centre)
    R = look_at(c, [6.0, 6.0, 6.0], roll)
    return Camera(rotvec=matrix_to_rotvec(R), t=c, pi=[320.0, 240.0], s=[800.0, 790.0], k=k)


W3 = three_plane_target()  # 432 points, the 3-plane target
TRUTH = corner_camera()


def board(cols=13, rows=12, square=1.0):
    a, b = (m.ravel() for m in np.meshgrid(np.arange(cols) * square, np.arange(rows) * square))
    return np.c_[a, b, np.zeros_like(a)]


def planar_views(n_views, rng, pi=(322.0, 238.0), s=(810.0, 805.0), k=(-0.25, 0.08), W=None):
    """Cameras that see the whole board inside a 640 x 480 image, at varied tilts."""
    W = board() if W is None else W
    centre = W.mean(axis=0)
    cams = []
    while len(cams) < n_views:
        rv = np.array([np.pi, 0.0, 0.0]) + rng.normal(0, 0.35, 3)
        rv[2] = rng.normal(0, 0.2)
        R = rotvec_to_matrix(rv)
        T = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(18, 28)])
        cam = Camera(rotvec=matrix_to_rotvec(R), t=centre - R.T @ T, pi=pi, s=s, k=k)
        if not cam.in_front(W).all():
            continue
        xi = cam.project(W)
        if xi.min() < 5 or xi[:, 0].max() > 635 or xi[:, 1].max() > 475:
            continue
        cams.append(cam)
    return W, cams


def rotation_angle_between(ra, rb):
    """Angle of R_a R_b^T (via the rotation vector: arccos of the trace is blind below ~1e-8)."""
    return float(np.linalg.norm(matrix_to_rotvec(rotvec_to_matrix(ra) @ rotvec_to_matrix(rb).T)))


# --------------------------------------------------------------------------
# The projection Jacobian (the derivative of Rodrigues' formula: test_rotation.py)
# --------------------------------------------------------------------------


def _fd_projection(camera, W, h_rel=1e-7):
    p = camera.to_vector()
    cols = []
    for m in range(12):
        h = h_rel * max(1.0, abs(p[m]))
        dp = np.zeros(12)
        dp[m] = h
        cols.append((Camera.from_vector(p + dp).project(W) - Camera.from_vector(p - dp).project(W)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize(
    "camera",
    [
        TRUTH,
        corner_camera(k=(0.3, -0.4), roll=2.0),
        Camera(rotvec=[0.0, 0.0, 0.0], t=[6.0, 6.0, -30.0], pi=[300, 200], s=[700, 720], k=[-0.1, 0.02]),
        Camera(rotvec=[1e-7, -2e-7, 5e-8], t=[6.0, 6.0, -30.0], pi=[300, 200], s=[700, 720], k=[0.1, 0.0]),
    ],
    ids=["truth", "strong-k", "identity-rotation", "tiny-rotation"],
)
def test_projection_jacobian_matches_finite_differences(camera):
    J = projection_jacobian(camera, W3)
    assert J.shape == (432, 2, 12)
    Jn = _fd_projection(camera, W3)
    scale = np.abs(Jn).max(axis=(0, 1))  # per-parameter column scale
    err = np.abs(J - Jn).max(axis=(0, 1)) / scale
    assert err.max() < 1e-6, f"relative column errors {err}"


def test_projection_jacobian_rejects_points_behind():
    cam = Camera(rotvec=[0, 0, 0], t=[0, 0, 0], pi=[0, 0], s=[1, 1])
    with pytest.raises(ValueError, match=r"in front of the camera"):
        projection_jacobian(cam, [[0.0, 0.0, -1.0]])


# --------------------------------------------------------------------------
# Appendix C: DLT, unpacking, linear calibration
# --------------------------------------------------------------------------


def q_of(camera):
    """q = rows of [A R | -A R t] stacked, built from the notes' definitions (eqs. 5-7)."""
    A = np.array([[camera.s[0], 0, camera.pi[0]], [0, camera.s[1], camera.pi[1]]])
    B = np.vstack([A @ camera.R, camera.R[2]])
    return np.concatenate([B, (-B @ camera.t)[:, None]], axis=1).ravel()


def test_hartley_normalization_properties():
    P = np.random.default_rng(1).normal(5.0, 30.0, (50, 3))
    n, T = hartley_normalization(P)
    np.testing.assert_allclose(n.mean(axis=0), 0, atol=1e-12)
    assert np.isclose(np.linalg.norm(n, axis=1).mean(), np.sqrt(3))
    np.testing.assert_allclose((T @ np.c_[P, np.ones(50)].T).T[:, :3], n, atol=1e-12)


def test_hartley_normalization_coincident_points():
    with pytest.raises(DegenerateConfigurationError, match="coincide"):
        hartley_normalization(np.ones((5, 2)))


def test_dlt_matrix_structure_and_true_q_in_null_space():
    xi = TRUTH.project(W3)
    cam0 = dataclasses.replace(TRUTH, k=(0.0, 0.0))
    xi0 = cam0.project(W3)
    Q = dlt_matrix(W3, xi0)
    assert Q.shape == (864, 12)
    # Row pair of one point, written out from the notes.
    w = np.r_[W3[7], 1.0]
    np.testing.assert_array_equal(Q[14], np.r_[w, np.zeros(4), -xi0[7, 0] * w])
    np.testing.assert_array_equal(Q[15], np.r_[np.zeros(4), w, -xi0[7, 1] * w])
    q = q_of(cam0)
    assert np.abs(Q @ q).max() < 1e-9 * np.abs(Q).max() * np.abs(q).max()
    assert not np.allclose(dlt_matrix(W3, xi) @ q, 0, atol=1e-3)  # distortion breaks linearity


def test_unpack_q_recovers_camera_any_scale_and_sign():
    cam0 = dataclasses.replace(TRUTH, k=(0.0, 0.0))
    for factor in (1.0, 1e-4, -2.5):
        est = unpack_q(factor * q_of(cam0))
        np.testing.assert_allclose(est.to_vector(), cam0.to_vector(), rtol=1e-12, atol=1e-12)


def test_unpack_q_negative_determinant_branch():
    q = q_of(dataclasses.replace(TRUTH, k=(0.0, 0.0)))
    R_first, *_ = _unpack(-q)
    assert np.linalg.det(R_first) < 0  # -q really goes through the retry
    np.testing.assert_allclose(unpack_q(-q).to_vector(), unpack_q(q).to_vector(), atol=1e-12)


def test_unpack_q_degenerate():
    with pytest.raises(DegenerateConfigurationError, match=r"q\(9:11\) is zero"):
        unpack_q(np.r_[np.ones(8), 0, 0, 0, 1.0])
    # b1 parallel to k: c11 - pi1^2 = 0, no real positive s1.
    q = np.array([0, 0, 2.0, 0, 0, 1, 0, 0, 0, 0, 1, 5])
    with pytest.raises(DegenerateConfigurationError, match="s1 would be zero or imaginary"):
        unpack_q(q)
    with pytest.raises(ValueError, match=r"q must have shape \(12,\), got \(11,\)"):
        unpack_q(np.ones(11))


def test_linear_calibration_noise_free_recovers_camera():
    truth = dataclasses.replace(TRUTH, k=(0.0, 0.0))
    est = linear_calibration(W3, truth.project(W3))
    np.testing.assert_allclose(est.pi, truth.pi, rtol=1e-6)
    np.testing.assert_allclose(est.s, truth.s, rtol=1e-6)
    np.testing.assert_allclose(est.t, truth.t, rtol=1e-6)
    assert rotation_angle_between(est.rotvec, truth.rotvec) < 1e-6
    assert np.all(est.k == 0)


@settings(max_examples=25, deadline=None)
@given(
    az=st.floats(0.3, 1.27),
    el=st.floats(0.3, 1.2),
    dist=st.floats(35, 80),
    roll=st.floats(-3, 3),
    f=st.floats(500, 2000),
    aspect=st.floats(0.9, 1.1),
    px=st.floats(-50, 50),
)
def test_linear_calibration_property(az, el, dist, roll, f, aspect, px):
    centre = np.array([6.0, 6.0, 6.0]) + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    R = look_at(centre, [6.0, 6.0, 6.0], roll)
    truth = Camera(rotvec=matrix_to_rotvec(R), t=centre, pi=[320 + px, 240 - px], s=[f, f * aspect])
    est = linear_calibration(W3, truth.project(W3))
    np.testing.assert_allclose(est.to_vector()[3:10], truth.to_vector()[3:10], rtol=1e-6)
    assert rotation_angle_between(est.rotvec, truth.rotvec) < 1e-7


def test_linear_calibration_degenerate_inputs():
    xi = TRUTH.project(W3)
    plane = W3[:144]  # the z = 0 face only
    with pytest.raises(
        DegenerateConfigurationError,
        match="the world points are coplanar; a single-view calibration needs a non-coplanar target",
    ):
        linear_calibration(plane, xi[:144])
    with pytest.raises(DegenerateConfigurationError, match="at least 6 points.*got 5"):
        linear_calibration(W3[[0, 150, 300, 20, 170]], xi[[0, 150, 300, 20, 170]])
    # Two skew lines: not coplanar, but each line fixes only 5 of the 11 degrees of freedom.
    s = np.linspace(0, 10, 12)[:, None]
    lines = np.concatenate([[0.5, 0.5, 0] + s * [1, 0, 0.0], [0.5, 0.5, 8] + s * [0, 1, 0.0]])
    cam = dataclasses.replace(TRUTH, k=(0.0, 0.0))
    with pytest.raises(DegenerateConfigurationError, match="rank-deficient"):
        linear_calibration(lines, cam.project(lines))
    with pytest.raises(DegenerateConfigurationError, match="coincide"):
        linear_calibration(W3, np.full((432, 2), 100.0))


def test_linear_calibration_wrong_correspondences_point_behind():
    cam = dataclasses.replace(TRUTH, k=(0.0, 0.0))
    xi = cam.project(W3)
    mirrored = np.c_[640 - xi[:, 0], xi[:, 1]]  # a left-handed "camera": no real camera fits
    with pytest.raises(DegenerateConfigurationError, match="behind the camera|not consistent"):
        linear_calibration(W3, mirrored)


@pytest.mark.parametrize("func", [linear_calibration, calibrate, dlt_matrix])
def test_bad_input_shapes_and_values(func):
    xi = TRUTH.project(W3)
    with pytest.raises(ValueError, match=r"W must have shape \(N, 3\), got \(432, 2\)"):
        func(W3[:, :2], xi)
    with pytest.raises(ValueError, match=r"xi must have shape \(N, 2\), got \(432, 3\)"):
        func(W3, np.c_[xi, xi[:, :1]])
    with pytest.raises(ValueError, match="W and xi must have the same number of points, got 432 and 431"):
        func(W3, xi[:-1])
    bad = xi.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="xi must be finite, got 1 NaN or inf"):
        func(W3, bad)
    badW = W3.copy()
    badW[0, 0] = np.inf
    with pytest.raises(ValueError, match="W must be finite"):
        func(badW, xi)
    with pytest.raises(ValueError, match=r"W must have shape \(N, 3\), got \(2, 432, 3\)"):
        func(np.stack([W3, W3]), xi)


# --------------------------------------------------------------------------
# calibrate: one view, Levenberg-Marquardt
# --------------------------------------------------------------------------


def test_calibrate_noise_free_recovers_truth_with_distortion():
    res = calibrate(W3, TRUTH.project(W3))
    assert isinstance(res, CalibrationResult) and res.converged
    np.testing.assert_allclose(res.camera.to_vector()[3:], TRUTH.to_vector()[3:], rtol=1e-7, atol=1e-8)
    assert rotation_angle_between(res.camera.rotvec, TRUTH.rotvec) < 1e-9
    assert res.rms < 1e-8


def test_calibrate_result_consistency():
    rng = np.random.default_rng(5)
    xi = TRUTH.project(W3) + rng.normal(0, 0.3, (432, 2))
    res = calibrate(W3, xi)
    np.testing.assert_allclose(res.residuals, res.camera.project(W3) - xi, atol=1e-9)
    assert np.isclose(res.rms**2, reprojection_error(res.camera, W3, xi), rtol=1e-12)
    assert np.isclose(res.cost_history[-1], res.rms**2, rtol=1e-12)
    assert np.all(np.diff(res.cost_history) <= 0)
    assert res.iterations >= len(res.cost_history) - 1
    assert res.covariance.shape == (12, 12) and res.std.shape == (12,)
    np.testing.assert_allclose(res.covariance, res.covariance.T, rtol=1e-10, atol=0)
    assert np.all(np.linalg.eigvalsh(res.covariance) > 0)
    np.testing.assert_allclose(res.std, np.sqrt(np.diag(res.covariance)))
    # sigma^2 = sum of squares / (2N - 12) estimates the noise variance 0.09.
    assert abs(np.sum(res.residuals**2) / (864 - 12) - 0.09) < 0.015
    z = (res.camera.to_vector() - TRUTH.to_vector()) / res.std
    assert np.all(np.abs(z) < 4.5), z
    with pytest.raises(ValueError):  # results are read-only
        res.residuals[0, 0] = 1.0


def test_calibrate_from_initial_and_without_distortion():
    rng = np.random.default_rng(6)
    truth0 = dataclasses.replace(TRUTH, k=(0.0, 0.0))
    xi = truth0.project(W3) + rng.normal(0, 0.2, (432, 2))
    res = calibrate(W3, xi, distortion=False)
    assert np.all(res.camera.k == 0)
    assert np.all(res.covariance[10:] == 0) and np.all(res.covariance[:, 10:] == 0)
    assert np.all(res.std[:10] > 0)
    start = dataclasses.replace(truth0, s=truth0.s * 1.05, pi=truth0.pi + 10)
    res2 = calibrate(W3, xi, initial=start, distortion=False)
    assert np.abs((res2.camera.to_vector() - res.camera.to_vector())[:10] / res.std[:10]).max() < 1e-4
    # The distortion-free fit cannot be better than the full one on the same data.
    assert calibrate(W3, xi).rms <= res.rms + 1e-12


def test_calibrate_reports_rotation_in_half_open_ball():
    rng = np.random.default_rng(7)
    xi = TRUTH.project(W3) + rng.normal(0, 0.3, (432, 2))
    ref = calibrate(W3, xi)
    theta = np.linalg.norm(TRUTH.rotvec)
    # The same rotation written outside the ball: angle 2 pi - theta about -u.
    outside = dataclasses.replace(TRUTH, rotvec=-TRUTH.rotvec / theta * (2 * np.pi - theta))
    np.testing.assert_allclose(outside.R, TRUTH.R, atol=1e-12)
    res = calibrate(W3, xi, initial=outside)
    assert np.linalg.norm(res.camera.rotvec) <= np.pi
    # Same optimum (to the convergence tolerance, ~1e-6 standard deviations).
    assert np.abs((res.camera.to_vector() - ref.camera.to_vector()) / ref.std).max() < 1e-4
    np.testing.assert_allclose(res.std, ref.std, rtol=1e-5)


def test_calibrate_errors():
    xi = TRUTH.project(W3)
    behind = dataclasses.replace(TRUTH, t=-TRUTH.t)
    with pytest.raises(ValueError, match="behind the initial camera"):
        calibrate(W3, xi, initial=behind)
    with pytest.raises(ValueError, match="initial must be a camcourse.camera.Camera, got ndarray"):
        calibrate(W3, xi, initial=TRUTH.to_vector())
    with pytest.raises(ValueError, match="max_iterations must be an integer >= 1, got 0"):
        calibrate(W3, xi, max_iterations=0)
    with pytest.raises(ValueError, match="ftol must be > 0"):
        calibrate(W3, xi, ftol=-1.0)
    with pytest.raises(DegenerateConfigurationError, match="coplanar"):
        calibrate(W3[:144], xi[:144])
    with pytest.raises(DegenerateConfigurationError, match="coplanar"):  # even from the truth
        calibrate(W3[:144], xi[:144], initial=TRUTH)
    with pytest.raises(DegenerateConfigurationError, match="at least 6 points"):
        calibrate(W3[:5], xi[:5])


def test_calibrate_non_convergence_raises_or_flags():
    rng = np.random.default_rng(2)
    xi = TRUTH.project(W3) + rng.normal(0, 0.3, (432, 2))
    start = dataclasses.replace(TRUTH, s=TRUTH.s * 1.3, k=(0.0, 0.0))
    with pytest.raises(ConvergenceError, match="max_iterations=1"):
        calibrate(W3, xi, initial=start, max_iterations=1)
    assert issubclass(ConvergenceError, RuntimeError)
    res = calibrate(W3, xi, initial=start, max_iterations=1, strict=False)
    assert not res.converged and "max_iterations" in res.message


def test_reprojection_error_closed_form():
    cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10.0], pi=[320, 240], s=[800, 800])
    W = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    xi = np.array([[320.0, 240.0], [400 + 3, 240 - 4], [320, 320 + 1]])  # errors 0, 5, 1 px
    assert reprojection_error(cam, W, xi) == pytest.approx((0 + 25 + 1) / 3)
    with pytest.raises(ValueError, match="camera must be a camcourse.camera.Camera"):
        reprojection_error("cam", W, xi)
    with pytest.raises(ValueError, match="at or behind the camera"):
        reprojection_error(cam, [[0, 0, -20.0]], [[0, 0.0]])


@pytest.mark.slow  # several seconds
def test_monte_carlo_std_matches_prediction():
    """Empirical spread over 200 noisy repetitions vs the predicted std (Cramer-Rao bound).

    The relative sampling error of a standard deviation from 200 samples is
    about 1/sqrt(400) = 5%, so [0.8, 1.25] is a 4-sigma band.
    """
    rng = np.random.default_rng(2024)
    clean = TRUTH.project(W3)
    est, pred = [], []
    for _ in range(200):
        res = calibrate(W3, clean + rng.normal(0, 0.3, clean.shape))
        est.append(res.camera.to_vector())
        pred.append(res.std)
    est, pred = np.array(est), np.array(pred)
    ratio = est.std(axis=0, ddof=1) / pred.mean(axis=0)
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio
    bias = (est.mean(axis=0) - TRUTH.to_vector()) / pred.mean(axis=0)
    assert np.all(np.abs(bias) < 0.35), bias  # unbiased to within 5 standard errors


@pytest.mark.cv2
def test_calibrate_agrees_with_opencv_single_3d_view():
    import cv2

    rng = np.random.default_rng(11)
    xi = TRUTH.project(W3) + rng.normal(0, 0.3, (432, 2))
    ours = calibrate(W3, xi)
    K0 = linear_calibration(W3, xi).K
    flags = cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-15)
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        [W3], [xi.reshape(-1, 1, 2)], (640, 480), K0.copy(), np.zeros(5), flags=flags, criteria=crit
    )
    theirs = Camera.from_opencv(K, dist, rvecs[0], tvecs[0])
    assert ours.rms <= rms + 1e-9
    assert abs(ours.rms - rms) < 1e-6
    diff = (ours.camera.to_vector() - theirs.to_vector()) / ours.std
    assert np.abs(diff).max() < 1e-3, diff


# --------------------------------------------------------------------------
# calibrate_views: several views, Zhang's initialization
# --------------------------------------------------------------------------


def test_calibrate_views_noise_free_planar():
    W, cams = planar_views(5, np.random.default_rng(1))
    res = calibrate_views(W, [c.project(W) for c in cams])
    assert isinstance(res, MultiViewResult) and res.converged
    np.testing.assert_allclose(res.pi, cams[0].pi, rtol=1e-8)
    np.testing.assert_allclose(res.s, cams[0].s, rtol=1e-8)
    np.testing.assert_allclose(res.k, cams[0].k, rtol=1e-6, atol=1e-9)
    for est, true in zip(res.cameras, cams):
        np.testing.assert_allclose(est.t, true.t, rtol=1e-7, atol=1e-8)
        assert rotation_angle_between(est.rotvec, true.rotvec) < 1e-8
    assert res.rms < 1e-8 and res.per_view_rms.shape == (5,)


@pytest.mark.cv2
def test_calibrate_views_noisy_vs_truth_and_opencv():
    import cv2

    rng = np.random.default_rng(3)
    W, cams = planar_views(20, rng)
    xis = [c.project(W) + rng.normal(0, 0.2, (len(W), 2)) for c in cams]
    res = calibrate_views(W, xis)
    truth = np.r_[cams[0].pi, cams[0].s, cams[0].k]
    est = np.r_[res.pi, res.s, res.k]
    assert np.all(np.abs(est - truth) < 4.5 * res.std), (est - truth) / res.std
    assert np.isclose(res.rms, np.sqrt(np.mean(np.concatenate(res.residuals) ** 2) * 2))
    per_view = np.sqrt([np.mean(np.sum((c.project(W) - x) ** 2, axis=1)) for c, x in zip(res.cameras, xis)])
    np.testing.assert_allclose(res.per_view_rms, per_view, rtol=1e-10)

    flags = cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-15)
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        [W] * 20, [x.reshape(-1, 1, 2) for x in xis], (640, 480), None, None, flags=flags, criteria=crit
    )
    theirs = np.r_[K[0, 2], K[1, 2], K[0, 0], K[1, 1], dist.ravel()[:2]]
    assert res.rms <= rms + 1e-9
    assert np.abs((est - theirs) / res.std).max() < 1e-3
    # OpenCV's own uncertainty (stdDeviationsIntrinsics) for fx, fy, cx, cy, k1, k2.
    out = cv2.calibrateCameraExtended(
        [W] * 20, [x.reshape(-1, 1, 2) for x in xis], (640, 480), None, None, flags=flags, criteria=crit
    )
    sd = out[5].ravel()
    np.testing.assert_allclose(res.std, [sd[2], sd[3], sd[0], sd[1], sd[4], sd[5]], rtol=0.02)


def test_calibrate_views_ragged_views_and_initial():
    rng = np.random.default_rng(8)
    W, cams = planar_views(4, rng)
    keep = [np.arange(len(W)), np.arange(0, len(W), 2), np.arange(40, len(W)), np.arange(len(W) - 30)]
    Ws = [W[i] for i in keep]
    xis = [c.project(w) + rng.normal(0, 0.1, (len(w), 2)) for c, w in zip(cams, Ws)]
    res = calibrate_views(Ws, xis)
    assert [r.shape[0] for r in res.residuals] == [len(i) for i in keep]
    res2 = calibrate_views(Ws, xis, initial=dataclasses.replace(cams[0], s=cams[0].s * 1.1, k=(0, 0)))
    intr = np.r_[res.pi, res.s, res.k]
    assert np.abs((np.r_[res2.pi, res2.s, res2.k] - intr) / res.std).max() < 1e-4
    res3 = calibrate_views(Ws, xis, initial=list(cams))
    assert np.abs((np.r_[res3.pi, res3.s, res3.k] - intr) / res.std).max() < 1e-4
    res4 = calibrate_views(Ws, xis, distortion=False)
    assert np.all(res4.k == 0) and np.all(res4.covariance[4:] == 0) and res4.rms > res.rms


def test_calibrate_views_non_planar_views():
    rng = np.random.default_rng(9)
    cams = [corner_camera(), corner_camera(centre=(26.0, 32.0, 20.0), roll=-0.2)]
    xis = [c.project(W3) + rng.normal(0, 0.3, (432, 2)) for c in cams]
    res = calibrate_views(W3, xis)
    single = calibrate(W3, xis[0])
    # Two views constrain the shared intrinsics better than one.
    assert np.all(res.std[2:4] < single.std[8:10])
    assert np.all(np.abs(np.r_[res.pi, res.s, res.k] - np.r_[TRUTH.pi, TRUTH.s, TRUTH.k]) < 4.5 * res.std)


def test_calibrate_views_degenerate_and_bad_input():
    rng = np.random.default_rng(4)
    W, cams = planar_views(3, rng)
    xis = [c.project(W) for c in cams]
    with pytest.raises(DegenerateConfigurationError, match="one view of a planar target cannot determine"):
        calibrate_views(W, xis[:1])
    # Pure translations of the camera: all target planes parallel to each other.
    par = [dataclasses.replace(cams[0], t=cams[0].t + d, k=(0, 0)) for d in ([0, 0, 0], [1, 0, 0.5], [-1, 1, -0.5])]
    with pytest.raises(DegenerateConfigurationError, match="parallel"):
        calibrate_views(W, [c.project(W) for c in par], distortion=False)
    with pytest.raises(ValueError, match="same number of views, got 2 and 3"):
        calibrate_views([W, W], xis)
    with pytest.raises(ValueError, match=r"W_views\[1\] and xi_views\[1\] must have the same number"):
        calibrate_views(W, [xis[0], xis[1][:-1], xis[2]])
    with pytest.raises(ValueError, match=r"xi_views\[2\] must have shape \(N, 2\)"):
        calibrate_views(W, [xis[0], xis[1], xis[2][:, :1]])
    bad = [x.copy() for x in xis]
    bad[1][0, 0] = np.nan
    with pytest.raises(ValueError, match=r"xi_views\[1\] must be finite"):
        calibrate_views(W, bad)
    with pytest.raises(ValueError, match="xi_views must contain at least one view"):
        calibrate_views(W, [])
    with pytest.raises(ValueError, match="initial must have one Camera per view"):
        calibrate_views(W, xis, initial=cams[:2])
    with pytest.raises(ValueError, match="initial must be None, a Camera or a sequence of Cameras, got str"):
        calibrate_views(W, xis, initial="camera")
    flipped = [cams[0], dataclasses.replace(cams[1], t=2 * W.mean(axis=0) - cams[1].t), cams[2]]
    with pytest.raises(ValueError, match="initial: view 1 has .* points behind its starting camera"):
        calibrate_views(W, xis, initial=flipped)
    with pytest.raises(DegenerateConfigurationError, match="collinear"):
        calibrate_views(W[:13], [c.project(W[:13]) for c in cams])
    with pytest.raises(DegenerateConfigurationError, match="view 1 has 3 points; a view needs at least 4"):
        calibrate_views([W, W[:3], W], [xis[0], xis[1][:3], xis[2]])
    # A non-coplanar view that is degenerate is named in the message.
    with pytest.raises(DegenerateConfigurationError, match="view 0: .*at least 6 points"):
        calibrate_views([W3[[0, 150, 300, 20, 170]]], [TRUTH.project(W3[[0, 150, 300, 20, 170]])])


# --------------------------------------------------------------------------
# Real data: Zhang's corners and his published calibration
# --------------------------------------------------------------------------


def _zhang(data_dir):
    d = data_dir / "zhang"
    model = np.loadtxt(d / "Model.txt").reshape(-1, 2)
    W = np.c_[model, np.zeros(len(model))]
    xis = [np.loadtxt(d / f"data{i}.txt").reshape(-1, 2) for i in range(1, 6)]
    return W, xis, d


@pytest.mark.data
def test_zhang_real_data_matches_published_result(data_dir):
    W, xis, d = _zhang(data_dir)
    vals = np.array((d / "Calibration-result-zhang-withdistortion.txt").read_text().split(), float)
    alpha, gamma, beta, u0, v0, k1, k2 = vals[:7]
    res = calibrate_views(W, xis)
    # Zhang estimates a skew gamma ~ 0.2 px (0.02% of alpha) that our model
    # fixes at 0, so the optima differ slightly: allow ~1 standard deviation.
    assert abs(gamma) < 1e-3 * alpha
    np.testing.assert_allclose(res.s, [alpha, beta], atol=max(1.0, 1.2 * res.std[2:4].max()))
    np.testing.assert_allclose(res.pi, [u0, v0], atol=max(0.5, 1.2 * res.std[:2].max()))
    assert abs(res.k[0] - k1) < 0.002 and abs(res.k[1] - k2) < 0.01
    assert abs(res.rms - 0.336) < 0.005  # SOURCES.md: Zhang's parameters reproject with 0.336 px
    for v, cam in enumerate(res.cameras):  # his extrinsics: R then t for each view
        Rz = vals[7 + 12 * v : 7 + 12 * v + 9].reshape(3, 3)
        tz = vals[7 + 12 * v + 9 : 7 + 12 * v + 12]
        assert np.degrees(rotation_angle_between(cam.rotvec, matrix_to_rotvec(nearest_rotation(Rz)))) < 0.1
        np.testing.assert_allclose(-cam.R @ cam.t, tz, atol=0.02 * np.linalg.norm(tz))


@pytest.mark.data
@pytest.mark.cv2
def test_zhang_real_data_matches_opencv(data_dir):
    import cv2

    W, xis, _ = _zhang(data_dir)
    res = calibrate_views(W, xis)
    flags = cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-15)
    rms, K, dist, _, _ = cv2.calibrateCamera(
        [W] * 5, [x.reshape(-1, 1, 2) for x in xis], (640, 480), None, None, flags=flags, criteria=crit
    )
    assert res.rms <= rms + 1e-9
    theirs = np.r_[K[0, 2], K[1, 2], K[0, 0], K[1, 1], dist.ravel()[:2]]
    diff = (np.r_[res.pi, res.s, res.k] - theirs) / res.std
    assert np.abs(diff).max() < 1e-3, diff


@pytest.mark.data
@pytest.mark.cv2
def test_heikkila_real_3d_target_matches_opencv(data_dir):
    import cv2

    data = scipy_io.loadmat(data_dir / "heikkila_3d" / "cademo.mat")["data3d"]
    W, xi = data[:, :3], data[:, 3:5]
    ours = calibrate(W, xi)
    flags = cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-15)
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        [W], [xi.reshape(-1, 1, 2)], (768, 576), linear_calibration(W, xi).K, np.zeros(5), flags=flags, criteria=crit
    )
    theirs = Camera.from_opencv(K, dist, rvecs[0], tvecs[0])
    assert ours.rms <= rms + 1e-9
    assert np.abs((ours.camera.to_vector() - theirs.to_vector()) / ours.std).max() < 1e-3


# --------------------------------------------------------------------------
# With the other modules of issue 3: targets, imaging, features
# --------------------------------------------------------------------------


def test_calibrate_on_two_plane_target_from_targets_module():
    W = targets.two_plane_target((9, 6), square=1.0)
    centre = np.array([14.0, 2.5, -14.0])  # inside the fold: x > 0, z < 0
    R = look_at(centre, [4.0, 2.5, -4.0], roll=0.05)
    truth = Camera(rotvec=matrix_to_rotvec(R), t=centre, pi=[330, 250], s=[900, 905], k=[-0.15, 0.1])
    rng = np.random.default_rng(12)
    res = calibrate(W, truth.project(W) + rng.normal(0, 0.1, (len(W), 2)))
    z = (res.camera.to_vector() - truth.to_vector()) / res.std
    assert np.all(np.abs(z) < 4.5), z


@pytest.mark.slow  # several seconds
def test_end_to_end_photographs_to_intrinsics():
    """Render checkerboard photographs with a known camera, detect corners, calibrate."""
    W = targets.checkerboard((9, 6), 1.0)
    rng = np.random.default_rng(1)
    cams, xis = [], []
    for centre in [(1, 0, -11), (8, 1, -10), (4, 7, -10), (-1, 5, -10), (7, 6, -11)]:
        cam = imaging.look_at(centre, [4, 2.5, 0], up=(0.2, -1, 0), pi=(318, 243), s=(620, 615), k=(-0.2, 0.05))
        img = imaging.render_checkerboard(cam, (9, 6), 1.0, (640, 480), supersample=2)
        xis.append(features.find_checkerboard_corners(img + rng.normal(0, 0.02, img.shape), (9, 6)))
        cams.append(cam)
    res = calibrate_views(W, xis)
    assert res.rms < 0.2
    truth = np.r_[cams[0].pi, cams[0].s, cams[0].k]
    z = (np.r_[res.pi, res.s, res.k] - truth) / res.std
    assert np.all(np.abs(z) < 4.5), z


# --------------------------------------------------------------------------
# Cramer-Rao bound and the raw (unorthogonalized) unpacking
# --------------------------------------------------------------------------


def test_cramer_rao_bound_matches_the_fitted_covariance_and_finite_differences():
    from camcourse.calibration import cramer_rao_bound

    sigma = 0.3
    crb = cramer_rao_bound(TRUTH, W3, sigma)
    # Independent route: Fisher information from a central-difference Jacobian of project().
    p0, h = TRUTH.to_vector(), 1e-6
    cols = []
    for m in range(12):
        dp = np.zeros(12)
        dp[m] = h * max(1.0, abs(p0[m]))
        cols.append(
            (Camera.from_vector(p0 + dp).project(W3) - Camera.from_vector(p0 - dp).project(W3)).ravel() / (2 * dp[m])
        )
    J = np.array(cols).T
    fd = sigma**2 * np.linalg.inv(J.T @ J)
    assert np.allclose(np.sqrt(np.diag(crb)), np.sqrt(np.diag(fd)), rtol=1e-4)
    # A fit on noisy data predicts (from its residuals) nearly the same spread.
    rng = np.random.default_rng(5)
    res = calibrate(W3, TRUTH.project(W3) + rng.normal(0, sigma, (len(W3), 2)))
    assert np.allclose(res.std, np.sqrt(np.diag(crb)), rtol=0.15)
    no_k = cramer_rao_bound(TRUTH, W3, sigma, distortion=False)
    assert np.all(no_k[10:] == 0) and np.all(no_k[:, 10:] == 0)
    assert np.all(np.diag(no_k)[:10] <= np.diag(crb)[:10] * (1 + 1e-9))  # knowing k can only help


def test_cramer_rao_bound_rejects_bad_input():
    from camcourse.calibration import cramer_rao_bound

    with pytest.raises(ValueError, match="sigma must be > 0"):
        cramer_rao_bound(TRUTH, W3, 0.0)
    with pytest.raises(ValueError, match="camera must be"):
        cramer_rao_bound(TRUTH.to_vector(), W3, 1.0)
    # One plane seen by a pinhole camera: a homography (8 numbers) cannot fix 10 parameters.
    pinhole = dataclasses.replace(TRUTH, k=(0.0, 0.0))
    with pytest.raises(DegenerateConfigurationError, match="rank deficient"):
        cramer_rao_bound(pinhole, W3[:144], 1.0, distortion=False)


def test_unpack_q_can_return_the_raw_matrix_before_orthogonalization():
    cam = TRUTH
    A = cam.K @ cam.R
    q = np.concatenate([A, (-A @ cam.t)[:, None]], axis=1).ravel()
    noisy = q + np.random.default_rng(0).normal(0, 1e-4 * np.abs(q).max(), 12)
    est, R_raw = unpack_q(noisy, return_raw=True)
    sv = np.linalg.svd(R_raw, compute_uv=False)
    assert not np.allclose(sv, 1.0, atol=1e-9)  # noisy: not a rotation
    assert np.allclose(sv, 1.0, atol=0.05)  # but close to one
    assert np.allclose(est.R, nearest_rotation(R_raw))


@pytest.mark.parametrize("name", ["ftol", "xtol", "gtol"])
def test_tolerances_given_as_arrays_raise_value_error_naming_them(name):
    # They used to reach float() and raise a TypeError that named nothing.
    with pytest.raises(ValueError, match=rf"^{name} must be a scalar, got shape \(2,\)"):
        calibrate(W3, TRUTH.project(W3), **{name: np.array([1e-3, 1e-3])})


def test_cramer_rao_bound_checks_sigma_shape_and_the_distortion_flag():
    from camcourse.calibration import cramer_rao_bound

    with pytest.raises(ValueError, match=r"^sigma must be a scalar, got shape \(2,\)"):
        cramer_rao_bound(TRUTH, W3, np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match=r"^distortion must be True or False, got 'no'"):
        cramer_rao_bound(TRUTH, W3, 1.0, distortion="no")  # a non-empty string is truthy


# --------------------------------------------------------------------------
# OpenCV's five-coefficient model and partial views
# --------------------------------------------------------------------------

K5 = (-0.25, 0.08, 1.5e-3, -1e-3, -0.01)


def test_projection_jacobian_opencv5_matches_finite_differences():
    cam = dataclasses.replace(TRUTH, k=K5)
    J = projection_jacobian(cam, W3)
    assert J.shape == (432, 2, 15)
    p = cam.to_vector()
    cols = []
    for m in range(15):
        # xi is linear in the distortion coefficients: a large step has no truncation error.
        h = 1e-3 if m >= 10 else 1e-7 * max(1.0, abs(p[m]))
        dp = np.zeros(15)
        dp[m] = h
        cols.append((Camera.from_vector(p + dp).project(W3) - Camera.from_vector(p - dp).project(W3)) / (2 * h))
    Jn = np.stack(cols, axis=-1)
    err = np.abs(J - Jn).max(axis=(0, 1)) / np.abs(Jn).max(axis=(0, 1))
    assert err.max() < 1e-6, err
    # With the extra terms zero, the first 12 columns are the radial model's.
    J0 = projection_jacobian(dataclasses.replace(TRUTH, k=(*TRUTH.k, 0, 0, 0)), W3)
    np.testing.assert_allclose(J0[..., :12], projection_jacobian(TRUTH, W3), rtol=1e-12, atol=1e-9)


@pytest.mark.cv2
def test_calibrate_views_opencv5_matches_cv2_calibrate_camera():
    import cv2

    rng = np.random.default_rng(21)
    W, cams = planar_views(15, rng, k=K5)
    xis = [c.project(W) + rng.normal(0, 0.2, (len(W), 2)) for c in cams]
    res = calibrate_views(W, xis, model="opencv5")
    assert res.model == "opencv5" and res.k.shape == (5,) and res.covariance.shape == (9, 9)
    assert all(c.model == "opencv5" for c in res.cameras)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    out = cv2.calibrateCameraExtended(
        [W.astype(np.float32)] * 15,
        [x.reshape(-1, 1, 2).astype(np.float32) for x in xis],
        (640, 480),
        None,
        None,
        criteria=crit,
    )
    rms, K, dist = out[0], out[1], out[2].ravel()
    theirs = np.r_[K[0, 2], K[1, 2], K[0, 0], K[1, 1], dist[:5]]
    ours = np.r_[res.pi, res.s, res.k]
    # float32 corners in OpenCV: agreement to a small fraction of a standard deviation.
    assert abs(res.rms - rms) < 1e-4 * rms
    assert np.abs((ours - theirs) / res.std).max() < 0.02, (ours - theirs) / res.std
    sd = out[5].ravel()  # fx, fy, cx, cy, k1, k2, p1, p2, k3
    np.testing.assert_allclose(res.std, [sd[2], sd[3], sd[0], sd[1], *sd[4:9]], rtol=0.03)
    truth = np.r_[cams[0].pi, cams[0].s, cams[0].k]
    assert np.all(np.abs(ours - truth) < 4.5 * res.std)


@pytest.mark.cv2
def test_calibrate_views_opencv5_fix_k3_and_radial_data():
    import cv2

    rng = np.random.default_rng(22)
    W, cams = planar_views(10, rng)
    xis = [c.project(W) + rng.normal(0, 0.1, (len(W), 2)) for c in cams]
    radial = calibrate_views(W, xis)
    five = calibrate_views(W, xis, model="opencv5")
    four = calibrate_views(W, xis, model="opencv5", fix_k3=True)
    assert four.k[4] == 0 and four.covariance[8, 8] == 0 and four.std[6] > 0
    # More parameters, no worse a fit; and on radial data the tangential terms are within noise.
    assert five.rms <= four.rms + 1e-12 <= radial.rms + 2e-12
    assert np.all(np.abs(four.k[2:4]) < 4 * four.std[6:8])
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    rms4, K, dist, _, _ = cv2.calibrateCamera(
        [W.astype(np.float32)] * 10,
        [x.reshape(-1, 1, 2).astype(np.float32) for x in xis],
        (640, 480),
        None,
        None,
        flags=cv2.CALIB_FIX_K3,
        criteria=crit,
    )
    assert abs(four.rms - rms4) < 1e-4 * rms4


def test_calibrate_single_view_opencv5():
    truth = dataclasses.replace(TRUTH, k=K5)
    xi = truth.project(W3) + np.random.default_rng(23).normal(0, 0.05, (len(W3), 2))
    res = calibrate(W3, xi, model="opencv5")
    assert res.camera.model == "opencv5" and res.covariance.shape == (15, 15)
    assert np.all(np.abs(res.camera.to_vector() - truth.to_vector()) < 5 * res.std + 1e-12)
    assert calibrate(W3, xi, model="opencv5", distortion=False).camera.k.tolist() == [0.0] * 5


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(model="fisheye"), r"model must be 'radial' .* or 'opencv5' .*got 'fisheye'"),
        (dict(model=None), r"model must be 'radial'"),
        (dict(fix_k3=True), r"fix_k3 applies to model='opencv5' only"),
        (dict(model="opencv5", fix_k3="yes"), r"fix_k3 must be True or False"),
    ],
)
def test_calibrate_views_model_errors(kwargs, match):
    W, cams = planar_views(3, np.random.default_rng(24))
    with pytest.raises(ValueError, match=match):
        calibrate_views(W, [c.project(W) for c in cams], **kwargs)


@pytest.mark.cv2
def test_calibrate_views_partial_boards_cut_by_the_frame():
    import cv2

    # Views that move the board partly out of a 640 x 480 frame: each keeps the corners it sees,
    # as find_checkerboard_corners(..., partial=True) returns them (W[index], xi).
    rng = np.random.default_rng(25)
    W, cams = planar_views(8, rng)
    shifted = []
    for v, c in enumerate(cams):
        shift = np.array([[-160, 0], [160, 0], [0, -120], [0, 120]][v % 4]) if v >= 2 else np.zeros(2)
        shifted.append(dataclasses.replace(c, pi=c.pi))
        xi = c.project(W) + shift
        inside = (xi[:, 0] >= 0) & (xi[:, 0] < 640) & (xi[:, 1] >= 0) & (xi[:, 1] < 480)
        shifted[-1] = (np.flatnonzero(inside), xi[inside] - shift)
    index = [i for i, _ in shifted]
    assert min(len(i) for i in index) < len(W) // 2 + 40 and len({len(i) for i in index}) > 2
    noisy = [x + rng.normal(0, 0.1, x.shape) for _, x in shifted]
    res = calibrate_views([W[i] for i in index], noisy)
    assert [r.shape[0] for r in res.residuals] == [len(i) for i in index]
    truth = np.r_[cams[0].pi, cams[0].s, cams[0].k]
    assert np.all(np.abs(np.r_[res.pi, res.s, res.k] - truth) < 4.5 * res.std)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    rms, *_ = cv2.calibrateCamera(
        [W[i].astype(np.float32) for i in index],
        [x.reshape(-1, 1, 2).astype(np.float32) for x in noisy],
        (640, 480),
        None,
        None,
        flags=cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3,
        criteria=crit,
    )
    assert abs(res.rms - rms) < 1e-4 * rms


# --------------------------------------------------------------------------
# The same optimum as scipy.optimize.least_squares (the _lm docstring's comparison)
# --------------------------------------------------------------------------

# Why these tolerances: near the minimum the cost is quadratic, and the excess
# cost of a parameter vector p over the optimum is |J (p - p*)|^2, which in
# units of the reported covariance sigma^2 (J^T J)^-1 is z^2 sigma^2 with z
# the Mahalanobis distance. Both solvers stop once a step lowers the cost by
# less than ftol = 1e-12 of itself (about (2N - n) sigma^2), so z is at most
# about sqrt(1e-12 * 2N) ~ 3e-5 for these sizes: a tenth of a thousandth of a
# standard deviation (1e-4) leaves a margin of ~3, and the rms, which moves
# only to second order, agrees to far better than 1e-9 relative.
_LSQ_TOL = {"ftol": 1e-12, "xtol": 1e-10, "gtol": 1e-10}


def _scipy_fit(cameras, Ws, xis, n_shared):
    """least_squares(method="lm") on views sharing intrinsics, with the public projection_jacobian.

    Parameters ``[pi, s, k, (r, t) per view]``; the model is Camera.project
    and the Jacobian projection_jacobian, view by view, so the residuals are
    not computed by the code the library's solver runs.
    """
    from scipy.optimize import least_squares

    V = len(Ws)

    def cams(p):
        return [
            Camera(
                rotvec=p[n_shared + 6 * v : n_shared + 6 * v + 3],
                t=p[n_shared + 6 * v + 3 : n_shared + 6 * v + 6],
                pi=p[0:2],
                s=p[2:4],
                k=p[4:n_shared],
            )
            for v in range(V)
        ]

    def fun(p):
        return np.concatenate([(c.project(W) - xi).ravel() for c, W, xi in zip(cams(p), Ws, xis)])

    def jac(p):
        out = np.zeros((sum(2 * len(W) for W in Ws), n_shared + 6 * V))
        row = 0
        for v, (c, W) in enumerate(zip(cams(p), Ws)):
            J = projection_jacobian(c, W).reshape(-1, 12)
            out[row : row + J.shape[0], :n_shared] = J[:, 6 : 6 + n_shared]
            out[row : row + J.shape[0], n_shared + 6 * v : n_shared + 6 * v + 6] = J[:, :6]
            row += J.shape[0]
        return out

    c0 = cameras[0]
    p0 = np.concatenate([c0.pi, c0.s, c0.k[: n_shared - 4], *[np.r_[c.rotvec, c.t] for c in cameras]])
    sol = least_squares(fun, p0, jac, method="lm", x_scale="jac", **_LSQ_TOL)
    assert sol.success, sol.message
    return sol.x, float(np.sqrt(2 * sol.cost / sum(len(W) for W in Ws)))


def test_calibrate_reaches_the_optimum_of_scipy_least_squares_lm():
    rng = np.random.default_rng(21)
    xi = TRUTH.project(W3) + rng.normal(0, 0.3, (len(W3), 2))
    lin = linear_calibration(W3, xi)
    ours = calibrate(W3, xi, initial=lin)
    x, rms = _scipy_fit([lin], [W3], [xi], 6)
    theirs = np.r_[x[6:12], x[0:6]]  # back to Camera.to_vector()'s order
    assert np.abs((ours.camera.to_vector() - theirs) / ours.std).max() < 1e-4
    assert ours.rms == pytest.approx(rms, rel=1e-9)


def test_calibrate_views_reaches_the_optimum_of_scipy_least_squares_lm():
    rng = np.random.default_rng(22)
    W, cams = planar_views(6, rng)
    xis = [c.project(W) + rng.normal(0, 0.2, (len(W), 2)) for c in cams]
    start = calibrate_views(W, xis, distortion=False)  # both solvers from the same cameras
    ours = calibrate_views(W, xis, initial=list(start.cameras))
    x, rms = _scipy_fit(list(start.cameras), [W] * 6, xis, 6)
    assert np.abs((np.r_[ours.pi, ours.s, ours.k] - x[:6]) / ours.std).max() < 1e-4
    assert ours.rms == pytest.approx(rms, rel=1e-9)


@pytest.mark.parametrize(
    "func, args",
    [(calibrate, (W3, TRUTH.project(W3))), (calibrate_views, ([W3], [TRUTH.project(W3)]))],
    ids=["calibrate", "calibrate_views"],
)
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"max_iterations": True}, "max_iterations must be an integer >= 1, got True"),  # a bool is not a count
        ({"max_iterations": np.int64(0)}, "max_iterations must be an integer >= 1"),
        ({"strict": "no"}, "strict must be True or False"),
        ({"distortion": 1}, "distortion must be True or False"),
        ({"gtol": np.inf}, "gtol"),
    ],
)
def test_solver_options_checked_alike_by_both_fits(func, args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        func(*args, **kwargs)


def test_numpy_integer_iteration_count_accepted():
    res = calibrate(W3, TRUTH.project(W3), max_iterations=np.int64(50))
    assert res.converged and res.rms < 1e-6
