"""Tests of camcourse.camera (notes §2, equations (1)-(3)).

References: OpenCV's ``cv2.projectPoints`` and ``cv2.solvePnP`` (test-only),
scipy's ``Rotation`` for ``R``, and the model ``X = R (W - t)``,
``x = X[:2] / X3``, ``y = x (1 + k1 r^2 + k2 r^4)``, ``xi = S y + pi`` written
out here step by step.
"""

import dataclasses

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from camcourse.camera import Camera, perspective

FAST = settings(max_examples=60, deadline=None)


def make_camera(k=(-0.35, 0.12)):
    return Camera(rotvec=[0.1, -0.2, 0.3], t=[0.5, -0.3, -8.0], pi=[320.0, 240.0], s=[800.0, 790.0], k=k)


def reference_project(cam, W):
    """Eq. (1)-(3) step by step, with scipy's rotation."""
    X = Rotation.from_rotvec(np.array(cam.rotvec)).apply(np.asarray(W, float) - cam.t)
    x = X[:, :2] / X[:, 2:3]
    r2 = (x**2).sum(axis=1, keepdims=True)
    y = x * (1 + cam.k[0] * r2 + cam.k[1] * r2**2)
    return y * cam.s + cam.pi


def points_in_front(cam, n, rng, half_width=0.6):
    """World points whose canonical projections lie within +-half_width, at depths 2 to 40."""
    x = rng.uniform(-half_width, half_width, (n, 2))
    z = rng.uniform(2.0, 40.0, n)
    X = np.column_stack([x * z[:, None], z])
    return Rotation.from_rotvec(np.array(cam.rotvec)).inv().apply(X) + cam.t, x


# ----------------------------------------------------------------------- perspective


def test_perspective_known_values_and_closed_form():
    np.testing.assert_array_equal(perspective([[2.0, 1.0, 4.0]]), [[0.5, 0.25]])
    rng = np.random.default_rng(0)
    X = rng.uniform(-5, 5, (100, 3))
    X[:, 2] = rng.uniform(0.1, 10, 100)
    np.testing.assert_allclose(perspective(X), X[:, :2] / X[:, 2:], rtol=1e-15)


@pytest.mark.parametrize("lead", [(), (5,), (2, 3), (0,)])
def test_perspective_broadcasts(lead):
    X = np.ones(lead + (3,)) * [0.2, -0.4, 2.0]
    out = perspective(X)
    assert out.shape == lead + (2,)
    np.testing.assert_allclose(out, np.broadcast_to([0.1, -0.2], lead + (2,)))


@pytest.mark.parametrize(
    "X, match",
    [
        ([[1.0, 2.0, 0.0]], r"X has 1 point\(s\) at or behind the camera \(X3 <= 0\), first at flat index 0"),
        (
            [[1.0, 2.0, 3.0], [0.0, 0.0, -1.0], [1.0, 1.0, -2.0]],
            r"X has 2 point\(s\) at or behind the camera \(X3 <= 0\), first at flat index 1",
        ),
        ([1.0, 2.0], r"X must have shape \(\.\.\., 3\), got \(2,\)"),
        (np.zeros((4, 2)), r"X must have shape \(\.\.\., 3\), got \(4, 2\)"),
        ([[1.0, np.nan, 3.0]], r"X must be finite, got 1 NaN or inf"),
        ([[1.0, 2.0, np.inf]], r"X must be finite"),
        ("abc", r"X must be a numeric array"),
    ],
)
def test_perspective_errors(X, match):
    with pytest.raises(ValueError, match=match):
        perspective(X)


# ------------------------------------------------------------------- the camera model


def test_project_matches_the_model_written_out():
    cam = make_camera()
    W, _ = points_in_front(cam, 500, np.random.default_rng(1))
    np.testing.assert_allclose(cam.project(W), reference_project(cam, W), rtol=0, atol=1e-9)


def test_world_to_camera_and_R_match_scipy():
    cam = make_camera()
    np.testing.assert_allclose(cam.R, Rotation.from_rotvec(np.array(cam.rotvec)).as_matrix(), atol=2e-16)
    W = np.random.default_rng(2).normal(size=(50, 3))
    np.testing.assert_allclose(
        cam.world_to_camera(W), Rotation.from_rotvec(np.array(cam.rotvec)).apply(W - cam.t), rtol=0, atol=1e-14
    )
    # t is the camera centre: it maps to the origin of the camera frame.
    np.testing.assert_allclose(cam.world_to_camera(cam.t), [0, 0, 0], atol=1e-15)


def test_optical_axis_projects_to_the_principal_point():
    cam = make_camera()
    on_axis = cam.t + np.outer([1.0, 5.0, 100.0], cam.R[2])  # t + z k, k the third row of R
    np.testing.assert_allclose(cam.project(on_axis), np.broadcast_to(cam.pi, (3, 2)), rtol=0, atol=1e-10)


@pytest.mark.parametrize("k", [(0.0, 0.0), (-0.35, 0.12), (0.2, -0.05), (-0.1, 0.0)])
def test_project_matches_cv2_project_points(k):
    cam = make_camera(k)
    W, _ = points_in_front(cam, 1000, np.random.default_rng(3))
    K, dist, rvec, tvec = cam.to_opencv()
    xi_cv, _ = cv2.projectPoints(W, rvec, tvec, K, dist)
    np.testing.assert_allclose(cam.project(W), xi_cv.reshape(-1, 2), rtol=0, atol=1e-9)


def test_to_opencv_layout():
    cam = make_camera()
    K, dist, rvec, tvec = cam.to_opencv()
    np.testing.assert_array_equal(K, [[800.0, 0.0, 320.0], [0.0, 790.0, 240.0], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(dist, [-0.35, 0.12, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(rvec, cam.rotvec)
    np.testing.assert_allclose(tvec, -Rotation.from_rotvec(np.array(cam.rotvec)).apply(np.array(cam.t)), rtol=1e-15)


@pytest.mark.parametrize("shape_rvec, dist_len", [((3,), 5), ((3, 1), 4), ((1, 3), 8), ((3, 1), 14)])
def test_from_opencv_round_trip(shape_rvec, dist_len):
    cam = make_camera()
    K, dist, rvec, tvec = cam.to_opencv()
    dist = np.concatenate([dist[:2], np.zeros(dist_len - 2)])
    back = Camera.from_opencv(K, dist.reshape(1, -1), rvec.reshape(shape_rvec), tvec.reshape(shape_rvec))
    np.testing.assert_allclose(back.to_vector(), cam.to_vector(), rtol=1e-15, atol=1e-15)


def test_from_opencv_on_solve_pnp_output():
    # OpenCV estimates the pose of a known camera; from_opencv must give back that camera.
    cam = make_camera()
    W, _ = points_in_front(cam, 40, np.random.default_rng(4), half_width=0.5)
    K, dist, _, _ = cam.to_opencv()
    ok, rvec, tvec = cv2.solvePnP(W, cam.project(W), K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    assert ok and rvec.shape == (3, 1)
    back = Camera.from_opencv(K, dist, rvec, tvec)
    np.testing.assert_allclose(back.rotvec, cam.rotvec, atol=1e-8)
    np.testing.assert_allclose(back.t, cam.t, atol=1e-6)


@FAST
@given(
    rotvec=st.tuples(*[st.floats(-2, 2)] * 3),
    t=st.tuples(*[st.floats(-100, 100)] * 3),
    pi=st.tuples(st.floats(0, 2000), st.floats(0, 2000)),
    s=st.tuples(st.floats(100, 5000), st.floats(100, 5000)),
    k=st.sampled_from([(0.0, 0.0), (-0.35, 0.12), (-0.2, 0.0), (0.15, -0.02), (0.3, 0.1)]),
    seed=st.integers(0, 2**32 - 1),
)
def test_to_canonical_inverts_project(rotvec, t, pi, s, k, seed):
    cam = Camera(rotvec=rotvec, t=t, pi=pi, s=s, k=k)
    W, x = points_in_front(cam, 20, np.random.default_rng(seed), half_width=0.7)
    canonical = cam.to_canonical(cam.project(W))
    np.testing.assert_allclose(canonical, perspective(cam.world_to_camera(W)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(canonical, x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cam.to_canonical(cam.project(W), method="brent")[:3], x[:3], rtol=0, atol=1e-12)


def test_to_pixels_and_to_canonical_are_inverse():
    cam = make_camera()
    x = np.random.default_rng(5).uniform(-0.8, 0.8, (200, 2))
    np.testing.assert_allclose(cam.to_canonical(cam.to_pixels(x)), x, rtol=0, atol=1e-14)
    # Without distortion the map is affine: xi = S x + pi.
    cam0 = make_camera((0.0, 0.0))
    np.testing.assert_allclose(cam0.to_pixels(x), x * [800.0, 790.0] + [320.0, 240.0], rtol=1e-15)


def test_to_canonical_beyond_monotonic_radius_raises():
    cam = make_camera((-0.3, 0.0))  # g turns over at |y| = 0.7027 canonical units
    with pytest.raises(ValueError, match=r"not unique"):
        cam.to_canonical([[320.0 + 800.0 * 0.75, 240.0]])


@pytest.mark.parametrize("lead", [(), (4,), (2, 3), (0,)])
def test_camera_methods_broadcast(lead):
    cam = make_camera()
    W = np.broadcast_to(cam.t + 10 * cam.R[2], lead + (3,))
    assert cam.world_to_camera(W).shape == lead + (3,)
    assert cam.project(W).shape == lead + (2,)
    assert cam.in_front(W).shape == lead
    assert cam.to_canonical(np.zeros(lead + (2,))).shape == lead + (2,)
    assert cam.to_pixels(np.zeros(lead + (2,))).shape == lead + (2,)


# ------------------------------------------------------------- points behind the camera


def test_points_behind_camera_raise_and_in_front_masks_them():
    cam = make_camera()
    rng = np.random.default_rng(6)
    W = cam.t + rng.normal(size=(100, 3)) * 5
    X3 = Rotation.from_rotvec(np.array(cam.rotvec)).apply(W - cam.t)[:, 2]
    mask = cam.in_front(W)
    np.testing.assert_array_equal(mask, X3 > 0)
    assert 0 < mask.sum() < 100
    first_bad = int(np.flatnonzero(~mask)[0])
    with pytest.raises(
        ValueError,
        match=rf"W has {100 - mask.sum()} point\(s\) at or behind the camera "
        rf"\(X3 <= 0\), first at flat index {first_bad}",
    ):
        cam.project(W)
    # The masked points project fine.
    assert np.all(np.isfinite(cam.project(W[mask])))


def test_point_in_the_camera_plane_is_rejected():
    cam = make_camera()
    in_plane = cam.t + 3 * cam.R[0]  # X = (3, 0, 0): X3 = 0 exactly
    assert not cam.in_front(in_plane)
    with pytest.raises(ValueError, match=r"at or behind the camera"):
        cam.project([in_plane])


# ------------------------------------------------------------------ parameter vector


def test_to_vector_order_follows_the_notes():
    cam = Camera(rotvec=[1, 2, 3], t=[4, 5, 6], pi=[7, 8], s=[9, 10], k=[11, 12])
    np.testing.assert_array_equal(cam.to_vector(), np.arange(1, 13))
    assert cam.to_vector().dtype == np.float64


@FAST
@given(st.lists(st.floats(-1e3, 1e3), min_size=12, max_size=12), st.floats(1e-3, 1e4), st.floats(1e-3, 1e4))
def test_to_vector_from_vector_round_trip(p, s1, s2):
    p = np.array(p)
    p[8:10] = s1, s2
    cam = Camera.from_vector(p)
    np.testing.assert_array_equal(cam.to_vector(), p)
    assert Camera.from_vector(cam.to_vector()) == cam
    assert hash(Camera.from_vector(cam.to_vector())) == hash(cam)


def test_from_vector_errors():
    with pytest.raises(
        ValueError,
        match=r"p must have shape \(12,\) as \[r\(3\), t\(3\), pi\(2\), s\(2\), k\(2\)\] or \(15,\) "
        r"with p1, p2, k3 appended, got \(11,\)",
    ):
        Camera.from_vector(np.ones(11))
    with pytest.raises(ValueError, match=r"p must be finite"):
        Camera.from_vector([np.nan] + [1.0] * 11)
    with pytest.raises(ValueError, match=r"s must be positive"):
        Camera.from_vector([0.0] * 8 + [1.0, -1.0, 0.0, 0.0])


def test_equality():
    cam = make_camera()
    assert cam == make_camera()
    assert cam != make_camera((0.0, 0.0))
    assert cam != "a camera"
    assert "Camera(rotvec=(0.1, -0.2, 0.3)" in repr(cam)


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("rotvec", [0.0, 1.0], r"rotvec must have shape \(3,\), got \(2,\)"),
        ("t", [[0.0, 0.0, 1.0]], r"t must have shape \(3,\), got \(1, 3\)"),
        ("pi", [1.0, 2.0, 3.0], r"pi must have shape \(2,\), got \(3,\)"),
        ("s", 800.0, r"s must have shape \(2,\), got \(\)"),
        ("k", [0.1], r"k must have shape \(2,\) as \(k1, k2\) or \(5,\).*, got \(1,\)"),
        ("t", [0.0, np.nan, 1.0], r"t must be finite, got 1 NaN or inf"),
        ("pi", [np.inf, 0.0], r"pi must be finite"),
        ("rotvec", ["a", "b", "c"], r"rotvec must be a numeric array"),
        ("s", [800.0, 0.0], r"s must be positive \(pixels per canonical unit\), got \[800\.0, 0\.0\]"),
        ("s", [-800.0, 800.0], r"s must be positive \(pixels per canonical unit\), got \[-800\.0, 800\.0\]"),
    ],
)
def test_constructor_rejects_bad_fields(field, value, match):
    args = dict(rotvec=[0.0, 0.0, 0.0], t=[0.0, 0.0, 0.0], pi=[320.0, 240.0], s=[800.0, 800.0], k=[0.0, 0.0])
    args[field] = value
    with pytest.raises(ValueError, match=match):
        Camera(**args)


@pytest.mark.parametrize(
    "args, match",
    [
        (dict(K=np.eye(2)), r"K must have shape \(\.\.\., 3, 3\), got \(2, 2\)"),
        (dict(K=[[800.0, 1.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]]), r"K must be .* \(no skew\)"),
        (dict(K=[[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 2.0]]), r"K must be .* \(no skew\)"),
        # OpenCV's own rules: 4, 5, 8, 12 or 14 coefficients as a vector, nothing else.
        (dict(dist=[0.1]), r"dist must have 4, 5, 8, 12 or 14 coefficients .*got 1: \[0\.1\]"),
        (dict(dist=[0.1, 0.0]), r"dist must have 4, 5, 8, 12 or 14 coefficients .*got 2"),
        (dict(dist=[0.1, 0.0, 0.0]), r"dist must have 4, 5, 8, 12 or 14 coefficients .*got 3"),
        (dict(dist=np.zeros(6)), r"dist must have 4, 5, 8, 12 or 14 coefficients .*got 6"),
        (dict(dist=np.zeros((3, 3))), r"dist must be a vector of shape \(n,\), \(1, n\) or \(n, 1\).*\(3, 3\)"),
        (dict(dist=np.zeros((2, 5))), r"dist must be a vector of shape .*\(2, 5\)"),
        (dict(dist=np.zeros((1, 1, 5))), r"dist must be a vector of shape .*\(1, 1, 5\)"),
        (dict(dist=[0.1, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0]), r"dist has nonzero rational, thin-prism or tilt terms"),
        (dict(dist=np.r_[np.zeros(13), 0.01]), r"dist has nonzero rational, thin-prism or tilt terms"),
        (dict(dist=[0.1, np.nan, 0.0, 0.0]), r"dist must be finite"),
        (dict(rvec=[0.1, 0.2]), r"rvec and tvec must have 3 entries, got 2 and 3"),
        (dict(tvec=np.zeros(4)), r"rvec and tvec must have 3 entries, got 3 and 4"),
        (dict(tvec=[0.0, np.nan, 1.0]), r"tvec must be finite"),
        (dict(K=[[-800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]]), r"s must be positive"),
    ],
)
def test_from_opencv_errors(args, match):
    full = dict(K=make_camera().K, dist=np.zeros(5), rvec=np.zeros(3), tvec=np.array([0.0, 0.0, 5.0]))
    full.update(args)
    with pytest.raises(ValueError, match=match):
        Camera.from_opencv(**full)


@pytest.mark.parametrize(
    "method, arg, match",
    [
        ("project", [1.0, 2.0], r"W must have shape \(\.\.\., 3\), got \(2,\)"),
        ("world_to_camera", [[np.nan, 0.0, 0.0]], r"W must be finite"),
        ("in_front", np.zeros((2, 4)), r"W must have shape \(\.\.\., 3\), got \(2, 4\)"),
        ("to_canonical", [1.0, 2.0, 3.0], r"xi must have shape \(\.\.\., 2\), got \(3,\)"),
        ("to_pixels", [[np.inf, 0.0]], r"x must be finite"),
    ],
)
def test_methods_reject_bad_points(method, arg, match):
    with pytest.raises(ValueError, match=match):
        getattr(make_camera(), method)(arg)


# ------------------------------------------------------------ immutability and replace


def test_replace_changes_one_field_and_keeps_the_rest():
    cam = make_camera()
    R = cam.R
    new = dataclasses.replace(cam, k=(0.1, 0.0))
    np.testing.assert_array_equal(new.k, [0.1, 0.0])
    np.testing.assert_array_equal(new.to_vector()[:10], cam.to_vector()[:10])
    np.testing.assert_array_equal(cam.k, [-0.35, 0.12])  # the original is untouched
    # A new rotation gives a new R, not the cached one of the original.
    turned = dataclasses.replace(cam, rotvec=[0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(turned.R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-16)
    np.testing.assert_array_equal(cam.R, R)


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(s=(0.0, 800.0)), r"s must be positive"),
        (dict(k=(0.1, 0.2, 0.3)), r"k must have shape \(2,\) as \(k1, k2\) or \(5,\).*, got \(3,\)"),
        (dict(t=(0.0, np.nan, 0.0)), r"t must be finite"),
    ],
)
def test_replace_revalidates(change, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(make_camera(), **change)


@pytest.mark.parametrize("field", ["rotvec", "t", "pi", "s", "k", "R"])
def test_fields_cannot_be_reassigned(field):
    cam = make_camera()
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(cam, field, np.zeros(3))


@pytest.mark.parametrize("field", ["rotvec", "t", "pi", "s", "k", "R"])
def test_field_arrays_are_read_only(field):
    cam = make_camera()
    arr = getattr(cam, field)
    assert isinstance(arr, np.ndarray) and arr.dtype == np.float64
    with pytest.raises(ValueError, match="read-only"):
        arr[0] = 42.0


def test_camera_does_not_alias_caller_arrays():
    t = np.array([0.5, -0.3, -8.0])
    cam = Camera(rotvec=[0.1, -0.2, 0.3], t=t, pi=[320.0, 240.0], s=[800.0, 790.0])
    t[0] = 99.0
    assert cam.t[0] == 0.5
    p = cam.to_vector()
    p[:] = 0.0  # the returned vector is the caller's to modify
    assert cam.t[0] == 0.5
    K = cam.K
    K[0, 0] = 1.0
    assert cam.K[0, 0] == 800.0
    assert np.array_equal(cam.k, [0.0, 0.0])


def test_equal_cameras_have_equal_hashes_even_with_negative_zero():
    # -0.0 == 0.0, so __eq__ calls these cameras equal; a set must keep only one.
    a = Camera(rotvec=[0.0, 0.0, 0.0], t=[0.0, 0.0, -10.0], pi=[320, 240], s=[800, 800])
    b = Camera(rotvec=[-0.0, 0.0, -0.0], t=[-0.0, 0.0, -10.0], pi=[320, 240], s=[800, 800], k=[-0.0, 0.0])
    assert a == b
    assert hash(a) == hash(b)
    assert len({a, b}) == 1


# ------------------------------------------------------------ OpenCV's five-coefficient model

DIST5 = (-0.28, 0.09, 1.2e-3, -8e-4, -0.015)


@pytest.mark.parametrize("k", [DIST5, (0.0, 0.0, 2e-3, 0.0, 0.0), (0.1, -0.02, 0.0, 1e-3, 0.01)])
def test_opencv5_project_matches_cv2_project_points(k):
    cam = make_camera(k)
    assert cam.model == "opencv5" and cam.to_vector().shape == (15,)
    W, _ = points_in_front(cam, 1000, np.random.default_rng(5))
    K, dist, rvec, tvec = cam.to_opencv()
    np.testing.assert_array_equal(dist, k)
    xi_cv, jac_cv = cv2.projectPoints(W, rvec, tvec, K, dist)
    np.testing.assert_allclose(cam.project(W), xi_cv.reshape(-1, 2), rtol=0, atol=1e-9)


def test_opencv5_to_canonical_inverts_project_and_matches_cv2_undistort_points():
    cam = make_camera(DIST5)
    W, _ = points_in_front(cam, 500, np.random.default_rng(6))
    xi = cam.project(W)
    x_true = cam.world_to_camera(W)
    x_true = x_true[:, :2] / x_true[:, 2:]
    np.testing.assert_allclose(cam.to_canonical(xi), x_true, atol=1e-12)
    # OpenCV's own inverse: a fixed-point iteration, so compared loosely.
    K, dist, _, _ = cam.to_opencv()
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    x_cv = cv2.undistortPoints(xi.reshape(-1, 1, 2), K, dist, None, None, None, crit).reshape(-1, 2)
    np.testing.assert_allclose(cam.to_canonical(xi), x_cv, atol=1e-8)


def test_opencv5_vector_and_opencv_round_trips():
    cam = make_camera(DIST5)
    p = cam.to_vector()
    np.testing.assert_array_equal(p[:12], np.r_[cam.rotvec, cam.t, cam.pi, cam.s, cam.k[:2]])
    np.testing.assert_array_equal(p[12:], DIST5[2:])
    assert Camera.from_vector(p) == cam
    back = Camera.from_opencv(*cam.to_opencv())
    assert back.model == "opencv5"
    np.testing.assert_allclose(back.to_vector(), p, rtol=1e-15, atol=1e-15)
    with pytest.raises(ValueError, match="method='brent' inverts the radial model only"):
        cam.to_canonical([[300.0, 200.0]], method="brent")


@pytest.mark.parametrize("dist", [None, [], np.zeros((0,)), np.zeros((1, 0)), np.zeros((0, 1))])
def test_from_opencv_none_or_empty_means_no_distortion(dist):
    cam = make_camera((0.0, 0.0))
    K, _, rvec, tvec = cam.to_opencv()
    back = Camera.from_opencv(K, dist, rvec, tvec)
    assert back.model == "radial"
    np.testing.assert_array_equal(back.k, [0.0, 0.0])
    # OpenCV agrees: the same None / empty distortion projects as an ideal pinhole.
    W, _ = points_in_front(cam, 20, np.random.default_rng(7))
    xi_cv, _ = cv2.projectPoints(W, rvec, tvec, K, None if dist is None else np.asarray(dist, float))
    np.testing.assert_allclose(back.project(W), xi_cv.reshape(-1, 2), atol=1e-9)


@pytest.mark.parametrize(
    "shape",
    [(1,), (2,), (3,), (4,), (5,), (6,), (8,), (12,), (14,), (15,), (1, 5), (5, 1), (1, 4), (14, 1), (2, 5), (3, 3)],
)
def test_from_opencv_accepts_exactly_the_distortion_shapes_opencv_accepts(shape):
    cam = make_camera((0.0, 0.0))
    K, _, rvec, tvec = cam.to_opencv()
    dist = np.zeros(shape)
    dist.flat[0] = -0.1 if dist.size else 0.0
    W, _ = points_in_front(cam, 5, np.random.default_rng(8))
    try:
        cv2.projectPoints(W, rvec, tvec, K, dist)
        opencv_ok = True
    except cv2.error:
        opencv_ok = False
    try:
        Camera.from_opencv(K, dist, rvec, tvec)
        ours_ok = True
    except ValueError:
        ours_ok = False
    assert ours_ok == opencv_ok, (shape, opencv_ok)


def test_from_opencv_four_coefficients_mean_k3_zero():
    cam = Camera.from_opencv(make_camera().K, [-0.2, 0.05, 1e-3, 2e-3], np.zeros(3), [0.0, 0.0, 5.0])
    np.testing.assert_array_equal(cam.k, [-0.2, 0.05, 1e-3, 2e-3, 0.0])
