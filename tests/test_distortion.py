"""Tests of camcourse.distortion (notes §1.2, §2.1, §2.3).

References: the closed form ``y = x (1 + k1 r^2 + k2 r^4)`` written out here,
the closed-form radius where ``r delta(r)`` turns over (quadratic formula in
``r^2``), the notes' geometric description of pincushion and barrel
distortion, and OpenCV's ``cv2.undistortPoints`` (test-only).
"""

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from camcourse.distortion import distort, max_radius, radial_factor, undistort

FAST = settings(max_examples=80, deadline=None)
K_STRONG = (-0.35, 0.12)  # strong barrel distortion, monotonic at every radius


def closed_form_distort(x, k1, k2):
    x = np.asarray(x, float)
    r2 = x[..., 0] ** 2 + x[..., 1] ** 2
    return x * (1 + k1 * r2 + k2 * r2 * r2)[..., None]


def closed_form_max_radius(k1, k2):
    """Smallest r > 0 with 1 + 3 k1 r^2 + 5 k2 r^4 = 0: the textbook quadratic formula in u = r^2.

    For well-scaled k only (the formula cancels when k2 is tiny); see
    ``scanned_max_radius`` for a version that does not care.
    """
    if k2 == 0:
        return 1 / math.sqrt(-3 * k1) if k1 < 0 else math.inf
    disc = 9 * k1 * k1 - 20 * k2
    if disc < 0:
        return math.inf
    roots = [(-3 * k1 + sgn * math.sqrt(disc)) / (10 * k2) for sgn in (-1, 1)]
    positive = [u for u in roots if u > 0]
    return math.sqrt(min(positive)) if positive else math.inf


def scanned_max_radius(k1, k2, r_top):
    """The first zero of g'(r) = 1 + 3 k1 r^2 + 5 k2 r^4 in [0, r_top], by a grid scan and brentq."""
    r = np.linspace(0, r_top, 2001)
    dg = 1 + 3 * k1 * r**2 + 5 * k2 * r**4
    below = np.flatnonzero(dg <= 0)
    if below.size == 0:
        return math.inf
    i = below[0]
    return brentq(lambda t: 1 + 3 * k1 * t**2 + 5 * k2 * t**4, r[i - 1], r[i], xtol=1e-15)


# ------------------------------------------------------------------ the forward map


def test_radial_factor_closed_form():
    r = np.linspace(0, 2, 21)
    np.testing.assert_allclose(radial_factor(r, (0.1, -0.02)), 1 + 0.1 * r**2 - 0.02 * r**4, rtol=1e-15)
    assert radial_factor(0.5, (0.1, 0.0)) == pytest.approx(1.025, abs=1e-15)
    assert radial_factor(np.zeros((2, 3)), K_STRONG).shape == (2, 3)


@pytest.mark.parametrize("k", [(0.1, 0.0), (-0.35, 0.12), (0.0, -0.05), (0.25, 0.07)])
def test_distort_closed_form(k):
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (500, 2))
    np.testing.assert_allclose(distort(x, k), closed_form_distort(x, *k), rtol=1e-15, atol=1e-16)
    # Hand-computed value: r = 0.5, k1 = 0.1 gives delta = 1.025.
    np.testing.assert_allclose(distort([[0.0, -0.5]], (0.1, 0.0)), [[0.0, -0.5125]], rtol=1e-15)


@pytest.mark.parametrize("k1, moves_out", [(0.2, True), (0.05, True), (-0.2, False), (-0.05, False)])
def test_pincushion_moves_away_barrel_moves_toward_the_centre(k1, moves_out):
    rng = np.random.default_rng(1)
    x = rng.uniform(-0.9, 0.9, (300, 2))
    y = distort(x, (k1, 0.0))
    r, rho = np.linalg.norm(x, axis=1), np.linalg.norm(y, axis=1)
    # Radial: y stays on the ray from the principal point through x.
    np.testing.assert_allclose(x[:, 0] * y[:, 1] - x[:, 1] * y[:, 0], 0, atol=1e-15)
    assert np.all(np.einsum("ni,ni->n", x, y) > 0)
    assert np.all(rho > r) if moves_out else np.all(rho < r)
    # The displacement grows with the square of the distance times the distance: k1 r^3 (§1.2).
    np.testing.assert_allclose(rho - r, k1 * r**3, rtol=1e-12, atol=1e-15)


def test_distort_centre_and_zero_k():
    np.testing.assert_array_equal(distort([0.0, 0.0], K_STRONG), [0.0, 0.0])
    x = np.array([[0.3, -0.7], [1.5, 2.0]])
    np.testing.assert_array_equal(distort(x, (0.0, 0.0)), x)


# ------------------------------------------------------------------------ the inverse


@st.composite
def lens_and_points(draw):
    k1 = draw(st.floats(-0.5, 0.5))
    k2 = draw(st.floats(-0.2, 0.2))
    r_limit = min(0.9 * scanned_max_radius(k1, k2, 1.7), 1.5)
    n = draw(st.integers(1, 20))
    frac = np.array(draw(st.lists(st.floats(0, 1), min_size=n, max_size=n)))
    angle = np.array(draw(st.lists(st.floats(-np.pi, np.pi), min_size=n, max_size=n)))
    x = (r_limit * frac)[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return (k1, k2), x


@FAST
@given(lens_and_points())
def test_undistort_inverts_distort(case):
    k, x = case
    y = closed_form_distort(x, *k)
    np.testing.assert_allclose(undistort(y, k), x, rtol=0, atol=1e-14)
    np.testing.assert_allclose(distort(undistort(y, k), k), y, rtol=0, atol=1e-14)


@settings(max_examples=25, deadline=None)
@given(lens_and_points())
def test_newton_and_brent_agree(case):
    k, x = case
    y = closed_form_distort(x, *k)
    newton, brent = undistort(y, k, method="newton"), undistort(y, k, method="brent")
    np.testing.assert_allclose(newton, brent, rtol=0, atol=1e-14)
    np.testing.assert_allclose(brent, x, rtol=0, atol=1e-14)


def test_undistort_large_batch_strong_distortion():
    # More points than one Newton block, out to the corners of a wide image.
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, (100_000, 2)) * [1.0, 0.75]
    err = np.abs(undistort(closed_form_distort(x, *K_STRONG), K_STRONG) - x).max()
    assert err < 1e-14


def test_ours_converges_where_opencv_default_stops_early():
    """cv2.undistortPoints runs 5 iterations by default; both errors measured on the same points."""
    rng = np.random.default_rng(3)
    # A 640 x 480 image with 500 px focal distance: canonical x within +-0.64 x +-0.48.
    K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
    x = rng.uniform(-1, 1, (5000, 2)) * [0.64, 0.48]
    y = closed_form_distort(x, *K_STRONG)
    xi = y * 500 + [320, 240]
    dist = np.array([K_STRONG[0], K_STRONG[1], 0.0, 0.0, 0.0])
    cv_default = cv2.undistortPoints(xi.reshape(-1, 1, 2), K, dist).reshape(-1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    cv_iterated = cv2.undistortPoints(xi.reshape(-1, 1, 2), K, dist, None, None, None, criteria).reshape(-1, 2)
    ours = undistort((xi - [320, 240]) / 500, K_STRONG)
    err_cv = np.abs(cv_default - x).max()
    err_cv_iterated = np.abs(cv_iterated - x).max()
    err_ours = np.abs(ours - x).max()
    assert 1e-4 < err_cv < 1e-3, err_cv  # ~2.7e-4 canonical units, ~0.13 px here
    assert err_cv_iterated < 1e-14, err_cv_iterated  # the same problem, iterated: no setup error
    assert err_ours < 1e-14, err_ours


def test_undistort_points_at_the_centre():
    for method in ("newton", "brent"):
        np.testing.assert_array_equal(undistort([0.0, 0.0], K_STRONG, method=method), [0.0, 0.0])
        out = undistort([[0.0, 0.0], [0.1, 0.0], [0.0, 0.0]], (-0.3, 0.0), method=method)
        np.testing.assert_array_equal(out[[0, 2]], 0.0)
        assert np.all(np.isfinite(out))


def test_undistort_tiny_radius_is_relatively_accurate():
    x = np.array([[1e-300, -2e-300], [3e-160, 1e-160], [1e-8, 0.0]])
    for method in ("newton", "brent"):
        np.testing.assert_allclose(
            undistort(closed_form_distort(x, *K_STRONG), K_STRONG, method=method), x, rtol=1e-15, atol=0
        )


def test_undistort_no_distortion_is_identity():
    y = np.array([[0.3, -0.4], [5.0, 7.0]])
    out = undistort(y, (0.0, 0.0))
    np.testing.assert_array_equal(out, y)
    assert out is not y


@pytest.mark.parametrize("lead", [(), (1,), (6,), (2, 3), (0,), (3, 0)])
@pytest.mark.parametrize("method", ["newton", "brent"])
def test_broadcasting(lead, method):
    rng = np.random.default_rng(4)
    x = rng.uniform(-0.5, 0.5, lead + (2,))
    y = distort(x, K_STRONG)
    assert y.shape == lead + (2,)
    out = undistort(y, K_STRONG, method=method)
    assert out.shape == lead + (2,)
    np.testing.assert_allclose(out, x, rtol=0, atol=1e-14)
    for idx in np.ndindex(*lead):
        np.testing.assert_array_equal(y[idx], distort(x[idx], K_STRONG))


# --------------------------------------------------------- where the inverse is unique


@pytest.mark.parametrize("k1", [-0.05, -0.2, -0.3, -1 / 3, -0.5, -1.0])
def test_max_radius_closed_form_k2_zero(k1):
    assert max_radius((k1, 0.0)) == pytest.approx(1 / math.sqrt(-3 * k1), rel=1e-14)


@pytest.mark.parametrize("k", [(0.2, -0.05), (-0.2, -0.1), (0.0, -0.1), (-0.5, 0.1), (-0.6, 0.15), (0.05, -0.3)])
def test_max_radius_closed_form_k2_nonzero(k):
    r_max = max_radius(k)
    assert r_max == pytest.approx(closed_form_max_radius(*k), rel=1e-12)
    # g'(r) = 1 + 3 k1 r^2 + 5 k2 r^4 vanishes there and is positive below.
    k1, k2 = k
    assert 1 + 3 * k1 * r_max**2 + 5 * k2 * r_max**4 == pytest.approx(0, abs=1e-12)
    r = np.linspace(0, r_max, 1000)[:-1]
    assert np.all(1 + 3 * k1 * r**2 + 5 * k2 * r**4 > 0)


@pytest.mark.parametrize(
    "k, expected",
    [
        ((-0.5, 5e-324), 1 / math.sqrt(1.5)),  # k2 subnormal: as if k2 = 0
        ((-0.5, 1e-300), 1 / math.sqrt(1.5)),
        ((-0.5, -1e-300), 1 / math.sqrt(1.5)),
        ((-1e-300, 0.0), 1 / math.sqrt(3e-300)),  # a huge but finite radius
        ((0.0, -1e300), (1 / 5e300) ** 0.25),
        ((0.5, 1e-300), math.inf),
    ],
)
def test_max_radius_extreme_coefficients(k, expected):
    assert max_radius(k) == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize("k", [(0.2, -0.05), (-0.2, -0.1), (-0.6, 0.15), (0.05, -0.3), (-0.5, 1e-9)])
def test_max_radius_matches_a_scan_of_the_derivative(k):
    assert max_radius(k) == pytest.approx(scanned_max_radius(*k, 3.0), rel=1e-13)


def test_max_radius_known_values():
    # (-0.5, 0.1): 0.5 u^2 - 1.5 u + 1 = 0 has roots u = 1, 2, so r_max = 1.
    assert max_radius((-0.5, 0.1)) == pytest.approx(1.0, rel=1e-14)
    # (0, -0.1): 1 - 0.5 r^4 = 0 at r = 2^(1/4).
    assert max_radius((0.0, -0.1)) == pytest.approx(2**0.25, rel=1e-14)


@pytest.mark.parametrize("k", [(0.0, 0.0), (0.2, 0.0), (0.2, 0.05), (0.0, 0.1), K_STRONG, (-0.5, 0.3)])
def test_max_radius_infinite_when_always_monotonic(k):
    assert max_radius(k) == math.inf
    assert closed_form_max_radius(*k) == math.inf


@pytest.mark.parametrize("k", [(-0.3, 0.0), (0.2, -0.05), (-0.5, 0.1)])
@pytest.mark.parametrize("method", ["newton", "brent"])
def test_undistort_beyond_monotonic_radius_raises(k, method):
    k1, k2 = k
    r_max = closed_form_max_radius(k1, k2)
    rho_max = r_max * (1 + k1 * r_max**2 + k2 * r_max**4)
    # Just inside: a point at 0.98 r_max comes back, with the radius below r_max.
    x = np.array([[0.98 * r_max, 0.0], [0.0, -0.5 * r_max]])
    np.testing.assert_allclose(undistort(closed_form_distort(x, k1, k2), k, method=method), x, atol=1e-13)
    # Exactly at the limit: the root is r_max itself (a double root, so only ~sqrt(eps) accurate).
    np.testing.assert_allclose(undistort([rho_max, 0.0], k, method=method), [r_max, 0.0], atol=1e-6)
    # Beyond: no unique inverse.
    for rho in (rho_max * 1.001, rho_max * 1.5):
        y = np.array([[0.1, 0.0], [0.0, rho]])
        with pytest.raises(ValueError, match=r"y has radius up to .* beyond .*not unique"):
            undistort(y, k, method=method)


def test_beyond_limit_message_gives_the_valid_radius():
    # k1 = -0.3: r_max = 1/sqrt(0.9) = 1.05409, g(r_max) = 2/3 r_max = 0.702728.
    with pytest.raises(ValueError, match=r"beyond 0\.702728.*undistorted radius 1\.05409.*not unique"):
        undistort([[0.8, 0.0]], (-0.3, 0.0))


# ------------------------------------------------------------------------ bad input


@pytest.mark.parametrize("func", [distort, undistort])
@pytest.mark.parametrize(
    "k, match",
    [
        ((0.1,), r"k must have shape \(2,\) as \(k1, k2\) or \(5,\) as \(k1, k2, p1, p2, k3\), got \(1,\)"),
        ((0.1, 0.0, 0.0), r"k must have shape \(2,\) as \(k1, k2\) or \(5,\) as \(k1, k2, p1, p2, k3\), got \(3,\)"),
        (0.1, r"k must have shape \(2,\) as \(k1, k2\) or \(5,\) as \(k1, k2, p1, p2, k3\), got \(\)"),
        ([[0.1, 0.0]], r"k must have shape \(2,\) as \(k1, k2\) or \(5,\) as \(k1, k2, p1, p2, k3\), got \(1, 2\)"),
        ((np.nan, 0.0), r"k must be finite"),
        (("a", "b"), r"k must be a numeric array"),
    ],
)
def test_bad_k(func, k, match):
    with pytest.raises(ValueError, match=match):
        func([[0.1, 0.2]], k)


def test_bad_k_in_radial_factor_and_max_radius():
    with pytest.raises(ValueError, match=r"k must have shape \(2,\)"):
        radial_factor(0.5, (0.1,))
    with pytest.raises(ValueError, match=r"k must have shape \(2,\)"):
        max_radius((0.1, 0.2, 0.3))
    with pytest.raises(ValueError, match=r"r must be finite"):
        radial_factor([0.5, np.inf], (0.1, 0.0))


@pytest.mark.parametrize("func, name", [(distort, "x"), (undistort, "y")])
@pytest.mark.parametrize(
    "points, match",
    [
        ([0.1, 0.2, 0.3], r"must have shape \(\.\.\., 2\), got \(3,\)"),
        (np.zeros((4, 3)), r"must have shape \(\.\.\., 2\), got \(4, 3\)"),
        (0.5, r"must have shape \(\.\.\., 2\), got \(\)"),
        ([[0.1, np.nan]], r"must be finite, got 1 NaN or inf"),
        ([["a", "b"]], r"must be a numeric array"),
    ],
)
def test_bad_points(func, name, points, match):
    with pytest.raises(ValueError, match=rf"^{name} {match}"):
        func(points, K_STRONG)


@pytest.mark.parametrize("method", ["secant", "Newton", "", None])
def test_bad_method_name(method):
    with pytest.raises(ValueError, match=r"method must be 'newton' or 'brent', got"):
        undistort([[0.1, 0.2]], K_STRONG, method=method)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"tol": 0.0}, r"tol must be > 0"),
        ({"tol": -1e-3}, r"tol must be > 0"),
        ({"tol": np.nan}, r"tol must be finite"),
        ({"max_iterations": 0}, r"max_iterations must be an integer >= 1, got 0"),
        ({"max_iterations": 2.5}, r"max_iterations must be an integer >= 1, got 2\.5"),
    ],
)
def test_bad_tolerances(kwargs, match):
    with pytest.raises(ValueError, match=match):
        undistort([[0.1, 0.2]], K_STRONG, **kwargs)


def test_tol_must_be_a_scalar():
    # An array tol used to pass the check and then fail (or broadcast) inside Newton.
    with pytest.raises(ValueError, match=r"^tol must be a scalar, got shape \(2,\)"):
        undistort([[0.1, 0.2]], K_STRONG, tol=np.array([1e-14, 1e-14]))


# ------------------------------------------------------------------------ the fold, to the ulp


def test_undistort_accepts_points_distorted_from_just_inside_the_fold():
    # max_radius((-0.5, 0.1)) is exactly 1; distort() just inside it rounds to within ulps of g(1).
    k = (-0.5, 0.1)
    y = distort([[0.99999999, 0.0]], k)
    x = undistort(y, k)
    assert x[0, 0] <= max_radius(k)
    # g is flat at the fold, so x is only determined to about cbrt(eps): check the forward map instead.
    np.testing.assert_allclose(distort(x, k), y, rtol=4 * np.finfo(float).eps)
    for method in ("newton", "brent"):
        rho = np.linalg.norm(distort([[0.0, 1.0 - 1e-12], [1.0, 0.0]], k), axis=1)
        out = undistort(np.c_[np.zeros(2), rho], k, method=method)
        assert np.all(np.isfinite(out)) and np.all(np.abs(out[:, 1]) <= 1.0)


def test_undistort_still_refuses_points_clearly_past_the_fold():
    k = (-0.5, 0.1)
    rho_fold = float(distort([[1.0, 0.0]], k)[0, 0])
    with pytest.raises(ValueError, match="beyond .* the distorted radius at the fold"):
        undistort([[rho_fold * (1 + 1e-12), 0.0]], k)


# ------------------------------------------------------------------------ OpenCV's five coefficients

K5 = (-0.28, 0.09, 1.2e-3, -8e-4, -0.015)


def reference_distort5(x, k):
    """The five-coefficient map written out from OpenCV's documented formula, one point at a time."""
    k1, k2, p1, p2, k3 = k
    out = []
    for a, b in np.asarray(x, float):
        r2 = a * a + b * b
        radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
        out.append(
            [a * radial + 2 * p1 * a * b + p2 * (r2 + 2 * a * a), b * radial + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b]
        )
    return np.array(out)


def test_distort5_matches_the_written_out_formula_and_cv2():
    x = np.random.default_rng(0).uniform(-0.7, 0.7, (300, 2))
    np.testing.assert_allclose(distort(x, K5), reference_distort5(x, K5), rtol=1e-14, atol=1e-16)
    # OpenCV: identity camera matrix, points on the z = 1 plane.
    xi, _ = cv2.projectPoints(np.c_[x, np.ones(len(x))], np.zeros(3), np.zeros(3), np.eye(3), np.array(K5))
    np.testing.assert_allclose(distort(x, K5), xi.reshape(-1, 2), atol=1e-12)


def test_distort5_with_zero_extra_terms_is_the_radial_model():
    x = np.random.default_rng(1).uniform(-0.7, 0.7, (50, 2))
    np.testing.assert_array_equal(distort(x, (-0.3, 0.1, 0.0, 0.0, 0.0)), distort(x, (-0.3, 0.1)))


def test_undistort5_round_trip_and_jacobian():
    from camcourse.distortion import _distort5_jac

    rng = np.random.default_rng(2)
    x = rng.uniform(-0.6, 0.6, (2000, 2))
    back = undistort(distort(x, K5), K5)
    assert np.abs(back - x).max() < 1e-13
    # Finite differences of dy/dx and dy/dk.
    y, (d00, d01, d10, d11), dk = _distort5_jac(x[:5, 0], x[:5, 1], np.array(K5))
    h = 1e-7
    for j, col in enumerate(((d00, d10), (d01, d11))):
        dx = np.zeros(2)
        dx[j] = h
        fd = (distort(x[:5] + dx, K5) - distort(x[:5] - dx, K5)) / (2 * h)
        np.testing.assert_allclose(fd, np.c_[col], atol=1e-7)
    for m in range(5):
        kp, km = np.array(K5), np.array(K5)
        kp[m] += h
        km[m] -= h
        fd = (distort(x[:5], kp) - distort(x[:5], km)) / (2 * h)
        np.testing.assert_allclose(fd, dk[..., m], atol=1e-8)


def test_undistort5_batch_shape_and_errors():
    x = np.random.default_rng(3).uniform(-0.5, 0.5, (4, 3, 2))
    assert undistort(distort(x, K5), K5).shape == (4, 3, 2)
    with pytest.raises(ValueError, match="method='brent' inverts the radial model"):
        undistort(x, K5, method="brent")
    # Strong barrel: the image of the fold is a closed curve; far outside it there is no inverse.
    with pytest.raises(ValueError, match="does not reach from inside its fold"):
        undistort([[5.0, 0.0]], (-0.5, 0.1, 1e-3, 0.0, 0.0))
