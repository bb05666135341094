"""Tests of camcourse.optics (notes §1.1, App. A).

Reference values come from closed forms worked out here by hand, from an
independent paraxial ray trace, from numerical integration of the disc area
(scipy.integrate.quad), or from the notes' own numbers; none is computed by the
code under test.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, ndimage

from camcourse import optics
from camcourse.optics import (
    aperture_diameter,
    blur_by_depth,
    circle_of_confusion,
    defocus,
    depth_of_field,
    exposure_ratio,
    f_number,
    field_of_view,
    hyperfocal_distance,
    image_distance,
    pillbox_kernel,
)

FAST = settings(max_examples=60, deadline=None)


# ---------------------------------------------------------------- f-number, exposure


def test_f_number_and_aperture_closed_form():
    assert f_number(50.0, 12.5) == 4.0
    assert aperture_diameter(58.0, 2.0) == 29.0
    # a = f/n and n = f/a are inverses, elementwise over arrays.
    f = np.array([18.0, 35.0, 135.0])
    n = np.array([4.2, 8.0, 29.0])
    np.testing.assert_allclose(f_number(f, aperture_diameter(f, n)), n, rtol=1e-15)
    assert f_number(f[:, None], np.ones(4)).shape == (3, 4)


def test_scalar_input_gives_python_float():
    assert type(f_number(50, 25)) is float
    assert type(exposure_ratio(2, 4)) is float
    assert type(circle_of_confusion(50, 2, 1000, 500)) is float
    near, far = depth_of_field(50, 2, 1000, 0.03)
    assert type(near) is float and type(far) is float


def test_exposure_ratio_notes_figure_48():
    # §1.1: the areas of f/4.2 and f/29 differ by (29/4.2)^2, "about 48".
    r = exposure_ratio(4.2, 29)
    assert r == pytest.approx(841 / 17.64, rel=1e-14)
    assert round(r) == 48


def test_exposure_ratio_consistent_with_observed_40x():
    # Figure 1(b) at 1/8 s and (c) at 5 s: forty times; the notes call the
    # predicted 48 "more or less consistent" with it -- within 25 %.
    observed = 5.0 / (1.0 / 8.0)
    assert observed == 40.0
    predicted = exposure_ratio(4.2, 29)
    assert abs(math.log(predicted / observed)) < math.log(1.25)


def test_exposure_ratio_stops_and_inverse():
    # Each full stop (factor sqrt 2 in n) doubles the exposure.
    stops = np.sqrt(2.0) ** np.arange(8)
    np.testing.assert_allclose(exposure_ratio(1.0, stops), 2.0 ** np.arange(8), rtol=1e-14)
    assert exposure_ratio(4, 8) * exposure_ratio(8, 4) == pytest.approx(1.0, rel=1e-15)


# ---------------------------------------------------------------- thin lens


def test_image_distance_closed_forms():
    assert image_distance(50.0, np.inf) == 50.0  # infinity focuses at f
    assert image_distance(50.0, 100.0) == pytest.approx(100.0, rel=1e-15)  # 2f - 2f
    assert image_distance(50.0, 150.0) == pytest.approx(75.0, rel=1e-15)  # 50*150/100
    assert image_distance(10.0, 1e12) == pytest.approx(10.0, rel=1e-10)


@FAST
@given(st.floats(1.0, 500.0), st.floats(1.0001, 1e6))
def test_image_distance_satisfies_thin_lens_equation(f, ratio):
    zo = f * ratio
    zi = image_distance(f, zo)
    assert zi > f
    assert 1.0 / zo + 1.0 / zi == pytest.approx(1.0 / f, rel=1e-12)


def test_image_distance_farther_object_shorter_focal_distance():
    # §1.1: the further the point, the shorter the focal distance.
    zi = image_distance(50.0, np.array([60.0, 100.0, 1e3, 1e4, np.inf]))
    assert np.all(np.diff(zi) < 0)


@pytest.mark.parametrize("zo", [50.0, 49.0, 1.0])
def test_image_distance_at_or_inside_focal_length_raises(zo):
    with pytest.raises(
        ValueError,
        match=r"object_distance must be greater than focal_length.*"
        r"no real image.*object_distance=.*focal_length=50",
    ):
        image_distance(50.0, zo)


def test_image_distance_array_reports_offending_entry():
    with pytest.raises(ValueError, match=r"object_distance=30 with focal_length=50"):
        image_distance(50.0, [100.0, 30.0, 200.0])


# ---------------------------------------------------------------- circle of confusion


def _coc_similar_triangles(f, n, s, d):
    """Hand geometry: cone of base a at the lens converging to v_d, cut at v."""
    a = f / n
    v = f if np.isinf(s) else f * s / (s - f)
    v_d = f if np.isinf(d) else f * d / (d - f)
    return a * abs(v - v_d) / v_d


def _coc_ray_trace(f, n, s, d):
    """Paraxial trace of the marginal ray (an implementation independent of the formula).

    The ray leaves the axial object point, reaches the aperture rim at height
    h = a/2, is bent by the thin lens (slope change -h/f) and travels to the
    image plane at v.  The blur diameter is twice its height there.
    """
    h = f / n / 2.0
    v = f if np.isinf(s) else f * s / (s - f)
    slope_in = 0.0 if np.isinf(d) else h / d
    return 2.0 * abs(h + v * (slope_in - h / f))


@pytest.mark.parametrize(
    "f, n, s, d",
    [
        (50.0, 2.0, 1000.0, 500.0),
        (50.0, 2.0, 1000.0, 2000.0),
        (18.0, 4.2, 800.0, 3000.0),
        (135.0, 29.0, 5000.0, 300.0),
        (50.0, 1.4, 400.0, 51.0),
    ],
)
def test_circle_of_confusion_matches_similar_triangles(f, n, s, d):
    c = circle_of_confusion(f, n, s, d)
    assert c == pytest.approx(_coc_similar_triangles(f, n, s, d), rel=1e-12)


@FAST
@given(f=st.floats(5.0, 200.0), n=st.floats(1.0, 32.0), s_ratio=st.floats(1.01, 1e4), d_ratio=st.floats(0.01, 1e4))
def test_circle_of_confusion_matches_ray_trace(f, n, s_ratio, d_ratio):
    # Includes points inside the focal length (d_ratio < 1), where rays diverge.
    s, d = f * s_ratio, f * d_ratio
    ref = _coc_ray_trace(f, n, s, d)
    assert circle_of_confusion(f, n, s, d) == pytest.approx(ref, rel=1e-9, abs=1e-12 * f / n)


def test_circle_of_confusion_limits():
    f, n, s = 50.0, 2.0, 1000.0
    assert circle_of_confusion(f, n, s, s) == 0.0
    # Point at infinity: f^2 / (n (s - f)) = 2500 / 1900.
    assert circle_of_confusion(f, n, s, np.inf) == pytest.approx(2500.0 / 1900.0, rel=1e-14)
    # Focused at infinity: the image plane is at f and c = a f / d = f^2 / (n d).
    assert circle_of_confusion(f, n, np.inf, 2000.0) == pytest.approx(2500.0 / 4000.0, rel=1e-14)
    assert circle_of_confusion(f, n, np.inf, np.inf) == 0.0
    # A point at the focal length sends a parallel beam: blur = aperture diameter.
    assert circle_of_confusion(f, n, s, f) == pytest.approx(f / n, rel=1e-14)


def test_circle_of_confusion_asymmetric_about_focus():
    # §1.1: at equal |d - s| nearer points blur more than farther ones.
    f, n, s = 50.0, 4.0, 2000.0
    for delta in [100.0, 500.0, 1500.0]:
        assert circle_of_confusion(f, n, s, s - delta) > circle_of_confusion(f, n, s, s + delta)


def test_circle_of_confusion_smaller_aperture_smaller_blur():
    # §1.1: closing the aperture narrows the cone and shrinks the blur, in proportion to 1/n.
    c = circle_of_confusion(35.0, np.array([4.2, 8.0, 29.0]), 1500.0, 600.0)
    np.testing.assert_allclose(c * np.array([4.2, 8.0, 29.0]), c[0] * 4.2, rtol=1e-14)
    assert np.all(np.diff(c) < 0)


def test_circle_of_confusion_vectorized_broadcast():
    d = np.array([300.0, 1000.0, 4000.0, np.inf])
    n = np.array([[2.0], [8.0]])
    c = circle_of_confusion(50.0, n, 1000.0, d)
    assert c.shape == (2, 4)
    for i in range(2):
        for j in range(4):
            assert c[i, j] == pytest.approx(_coc_similar_triangles(50.0, n[i, 0], 1000.0, d[j]), rel=1e-12, abs=0)


# ---------------------------------------------------------------- hyperfocal, depth of field


def test_hyperfocal_closed_form_and_definition():
    f, n, c = 50.0, 4.0, 0.025
    H = hyperfocal_distance(f, n, c)
    assert H == pytest.approx(2500.0 / 0.1 + 50.0, rel=1e-15)
    # Definition: focused at H, a point at infinity blurs exactly to c.
    assert circle_of_confusion(f, n, H, np.inf) == pytest.approx(c, rel=1e-13)


def test_depth_of_field_hand_example():
    # f = 50, n = 4, c = 0.025 -> H = 25050; s = 3000:
    # near = s (H - f) / (H + s - 2f) = 75e6 / 27950, far = 75e6 / 22050.
    near, far = depth_of_field(50.0, 4.0, 3000.0, 0.025)
    assert near == pytest.approx(75e6 / 27950.0, rel=1e-13)
    assert far == pytest.approx(75e6 / 22050.0, rel=1e-13)


@FAST
@given(f=st.floats(5.0, 200.0), n=st.floats(1.0, 32.0), c=st.floats(0.002, 0.1), s_frac=st.floats(0.001, 0.999))
def test_near_far_are_where_blur_equals_coc(f, n, c, s_frac):
    H = f * f / (n * c) + f
    s = f + s_frac * (H - f)  # every focus distance between f and H
    near, far = depth_of_field(f, n, s, c)
    assert 0 < near < s < far < np.inf
    assert circle_of_confusion(f, n, s, near) == pytest.approx(c, rel=1e-9)
    assert circle_of_confusion(f, n, s, far) == pytest.approx(c, rel=1e-9)


def test_blur_within_limits_is_acceptable_and_outside_is_not():
    f, n, c, s = 35.0, 8.0, 0.03, 2000.0
    near, far = depth_of_field(f, n, s, c)
    inside = np.linspace(near, far, 101)[1:-1]
    outside = np.concatenate([np.linspace(f, near, 50)[:-1], np.linspace(far, 10 * far, 50)[1:]])
    assert np.all(circle_of_confusion(f, n, s, inside) < c)
    assert np.all(circle_of_confusion(f, n, s, outside) > c)


def test_far_is_infinite_at_and_past_hyperfocal():
    f, n, c = 50.0, 4.0, 0.025
    H = hyperfocal_distance(f, n, c)
    near_h, far_h = depth_of_field(f, n, H, c)
    assert far_h == np.inf
    assert near_h == pytest.approx(H / 2, rel=1e-13)  # s (H-f) / (2H - 2f) at s = H
    near, far = depth_of_field(f, n, np.array([H * (1 - 1e-9), H * 1.5, H * 10]), c)
    assert np.isfinite(far[0]) and far[0] > 1e6 * H
    assert np.all(far[1:] == np.inf)
    assert np.all(np.diff(near) > 0)


def test_focused_at_infinity():
    f, n, c = 50.0, 4.0, 0.025
    near, far = depth_of_field(f, n, np.inf, c)
    assert far == np.inf
    # Blur a f / d = c at d = f^2 / (n c) = H - f.
    assert near == pytest.approx(2500.0 / 0.1, rel=1e-14)
    assert circle_of_confusion(f, n, np.inf, near) == pytest.approx(c, rel=1e-13)


@FAST
@given(
    f=st.floats(10.0, 200.0),
    c=st.floats(0.005, 0.05),
    s_mult=st.floats(1.5, 200.0),
    n1=st.floats(1.0, 30.0),
    factor=st.floats(1.01, 3.0),
)
def test_depth_of_field_grows_with_f_number(f, c, s_mult, n1, factor):
    # §1.1: stopping down (larger n) deepens the zone of sharpness.
    s = f * s_mult
    n2 = n1 * factor
    near1, far1 = depth_of_field(f, n1, s, c)
    near2, far2 = depth_of_field(f, n2, s, c)
    assert near2 < near1
    assert far2 >= far1
    if np.isfinite(far2):
        assert far2 - near2 > far1 - near1
    else:  # past the hyperfocal distance of n2 the zone is unbounded
        assert s >= hyperfocal_distance(f, n2, c)


def test_depth_of_field_vectorized():
    n = np.array([2.0, 4.0, 8.0, 16.0])
    near, far = depth_of_field(50.0, n, 3000.0, 0.03)
    assert near.shape == far.shape == (4,)
    for i, ni in enumerate(n):
        H = 2500.0 / (ni * 0.03) + 50.0
        assert near[i] == pytest.approx(3000.0 * (H - 50) / (H + 3000 - 100), rel=1e-13)
        expected_far = 3000.0 * (H - 50) / (H - 3000) if H > 3000 else np.inf
        assert far[i] == pytest.approx(expected_far, rel=1e-13)


# ---------------------------------------------------------------- field of view


def test_field_of_view_closed_forms():
    assert field_of_view(2.0, 1.0) == pytest.approx(math.pi / 2, rel=1e-15)  # 90 degrees
    assert field_of_view(2 * math.sqrt(3), 1.0) == pytest.approx(2 * math.pi / 3, rel=1e-15)
    np.testing.assert_allclose(field_of_view(np.array([36.0, 24.0]), 50.0), 2 * np.arctan([0.36, 0.24]), rtol=1e-15)


def test_field_of_view_small_sensor_narrows_view():
    # §1.2 / App. A: the same lens on a "1/2 inch" sensor (6.4 x 4.8 mm) sees much
    # less than on the D200's 23.6 x 15.8 mm sensor.
    big = field_of_view(np.array([23.6, 15.8]), 18.0)
    small = field_of_view(np.array([6.4, 4.8]), 18.0)
    assert np.all(small < big / 2.5)
    # Longer focal length, narrower view.
    assert np.all(np.diff(field_of_view(23.6, np.array([18.0, 35.0, 135.0]))) < 0)
    # Close focus puts the sensor at the image distance: a slightly narrower angle.
    assert field_of_view(23.6, image_distance(18.0, 300.0)) < field_of_view(23.6, 18.0)


# ---------------------------------------------------------------- pillbox kernel


def _disc_square_area(r, x0, x1, y0, y1):
    """Area of {x^2 + y^2 <= r^2} within a rectangle, by quadrature of chord lengths."""

    def chord(x):
        h = math.sqrt(max(r * r - x * x, 0.0))
        return max(0.0, min(y1, h) - max(y0, -h))

    lo, hi = max(x0, -r), min(x1, r)
    if hi <= lo:
        return 0.0
    # Tell quad where the chord has kinks (the disc edge meets y0 or y1).
    kinks = [sgn * math.sqrt(r * r - yy * yy) for yy in (y0, y1) if abs(yy) < r for sgn in (1, -1)]
    kinks = [p for p in kinks if lo < p < hi] or None
    return integrate.quad(chord, lo, hi, points=kinks, epsabs=1e-14, epsrel=1e-13, limit=200)[0]


@pytest.mark.parametrize("diameter", [1.05, 1.7, 3.0, 5.3, 8.0, 13.9])
def test_pillbox_matches_exact_area_coverage(diameter):
    k = pillbox_kernel(diameter)
    half = k.shape[0] // 2
    r = diameter / 2
    exact = np.array(
        [
            [_disc_square_area(r, j - 0.5, j + 0.5, i - 0.5, i + 0.5) for j in range(-half, half + 1)]
            for i in range(-half, half + 1)
        ]
    )
    # Total area is pi r^2: confirms the quadrature reference itself.
    assert exact.sum() == pytest.approx(math.pi * r * r, rel=1e-11)
    np.testing.assert_allclose(k, exact / exact.sum(), rtol=0, atol=1e-10 * k.max())


@pytest.mark.parametrize("diameter", [1.01, 2.0, 2.5, 4.9, 7.0, 12.3, 31.0])
def test_pillbox_normalized_odd_symmetric(diameter):
    k = pillbox_kernel(diameter)
    assert k.dtype == np.float64
    assert k.ndim == 2 and k.shape[0] == k.shape[1] and k.shape[0] % 2 == 1
    assert k.sum() == pytest.approx(1.0, abs=1e-14)
    assert np.all(k >= 0)
    # Radial symmetry on the pixel grid: the 8 symmetries of the square, exactly.
    for sym in (k.T, k[::-1], k[:, ::-1], np.rot90(k)):
        assert np.array_equal(k, sym)
    # No wasted border: the outer ring is touched by the disc.
    assert k[0].max() > 0
    # Centre of mass at the centre.
    idx = np.arange(k.shape[0]) - k.shape[0] // 2
    assert abs((k.sum(1) * idx).sum()) < 1e-14


@pytest.mark.parametrize("diameter", [0.0, 0.3, 1.0])
def test_pillbox_small_diameter_is_delta(diameter):
    assert np.array_equal(pillbox_kernel(diameter), np.ones((1, 1)))


def test_pillbox_interior_value_and_second_moment():
    d = 41.0
    r = d / 2
    k = pillbox_kernel(d)
    # An interior pixel is fully covered: its weight is 1 / (pi r^2).
    assert k[k.shape[0] // 2, k.shape[0] // 2] == pytest.approx(1 / (math.pi * r * r), rel=1e-12)
    # Variance along x of a uniform disc is r^2 / 4 (plus 1/12 for the pixel box).
    idx = np.arange(k.shape[0]) - k.shape[0] // 2
    var = (k.sum(0) * idx**2).sum()
    assert var == pytest.approx(r * r / 4 + 1 / 12, rel=2e-3)


def test_pillbox_changes_continuously_with_diameter():
    # Anti-aliasing: a small change of diameter gives a small change of kernel.
    a = pillbox_kernel(6.00)
    b = pillbox_kernel(6.02)
    assert a.shape == b.shape
    assert np.abs(a - b).max() < 0.01 * a.max()


# ---------------------------------------------------------------- defocus


def test_defocus_preserves_constant_image():
    img = np.full((40, 50), 0.37)
    for d in [0.5, 3.0, 9.5, 25.0]:
        out = defocus(img, d)
        assert out.shape == img.shape
        np.testing.assert_allclose(out, 0.37, rtol=1e-13)
        assert out.mean() == pytest.approx(0.37, rel=1e-14)


@pytest.mark.parametrize("diameter", [2.5, 7.0, 21.0])
def test_defocus_of_point_is_kernel(diameter):
    k = pillbox_kernel(diameter)
    h = k.shape[0] // 2
    img = np.zeros((2 * h + 21, 2 * h + 17))
    img[h + 10, h + 8] = 1.0
    out = defocus(img, diameter)
    np.testing.assert_allclose(out[10 : 10 + 2 * h + 1, 8 : 8 + 2 * h + 1], k, atol=1e-15)
    assert out.sum() == pytest.approx(1.0, abs=1e-13)


def test_defocus_direct_and_fft_agree_and_match_scipy():
    rng = np.random.default_rng(2)
    img = rng.random((37, 45))
    for d in [3.3, 14.0]:
        k = pillbox_kernel(d)
        ref = ndimage.correlate(img, k[::-1, ::-1], mode="reflect")  # scipy reference
        for method in ["direct", "fft", "auto"]:
            np.testing.assert_allclose(defocus(img, d, method=method), ref, atol=1e-12)


def test_defocus_colour_channels_independent_and_dtypes():
    rng = np.random.default_rng(3)
    rgb = rng.random((20, 24, 3))
    out = defocus(rgb, 5.0)
    assert out.shape == rgb.shape
    for ch in range(3):
        np.testing.assert_allclose(out[..., ch], defocus(rgb[..., ch], 5.0), atol=1e-15)
    u8 = (rgb * 255).astype(np.uint8)
    assert defocus(u8, 5.0).dtype == np.float64
    assert defocus(rgb.astype(np.float32), 5.0).dtype == np.float32
    # Zero diameter is an exact copy (in float).
    np.testing.assert_array_equal(defocus(u8, 0.0), u8.astype(float))


def test_defocus_reduces_contrast_more_for_larger_blur():
    stripes = np.tile((np.arange(64) // 4) % 2, (32, 1)).astype(float)
    stds = [defocus(stripes, d)[:, 16:48].std() for d in [0.0, 3.0, 6.0]]
    assert stds[0] > stds[1] > stds[2]


# ---------------------------------------------------------------- blur_by_depth


def test_blur_by_depth_single_layer_equals_defocus():
    rng = np.random.default_rng(4)
    img = rng.random((30, 30))
    depth = np.full((30, 30), 600.0)
    f, n, s, pitch = 50.0, 2.0, 1500.0, 0.006
    c = circle_of_confusion(f, n, s, 600.0)
    np.testing.assert_allclose(blur_by_depth(img, depth, f, n, s, pitch), defocus(img, c / pitch), atol=1e-12)


def test_blur_by_depth_focused_layer_stays_sharp():
    rng = np.random.default_rng(5)
    img = rng.random((32, 40, 3))
    depth = np.full((32, 40), 1000.0)
    depth[:, 20:] = np.inf  # background far away, out of focus
    out = blur_by_depth(img, depth, 50.0, 2.0, 1000.0, 0.01)
    assert out.shape == img.shape
    # Front layer in focus: unchanged (nothing is in front of it).
    np.testing.assert_array_equal(out[:, :20], img[:, :20])
    # Far layer blurred: far from the edge it equals plain defocus of the image.
    d_px = circle_of_confusion(50.0, 2.0, 1000.0, np.inf) / 0.01
    h = pillbox_kernel(d_px).shape[0] // 2
    ref = defocus(img[:, 20:], d_px)
    np.testing.assert_allclose(out[:, 20 + h :], ref[:, h:], atol=1e-12)


def test_blur_by_depth_constant_image_stays_constant():
    # Normalizing by coverage leaves no dark halo at occlusion edges.
    img = np.full((24, 24), 0.6)
    depth = np.where(np.arange(24)[None, :] < 12, 500.0, 3000.0).repeat(24, 0)
    out = blur_by_depth(img, depth, 50.0, 1.4, 1200.0, 0.01)
    np.testing.assert_allclose(out, 0.6, rtol=1e-12)


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: f_number(0.0, 10.0), r"focal_length must be > 0, got 0"),
        (lambda: f_number(50.0, -1.0), r"aperture_diameter must be > 0, got -1"),
        (lambda: f_number(np.nan, 1.0), r"focal_length must be finite"),
        (lambda: aperture_diameter(-5.0, 2.0), r"focal_length must be > 0, got -5"),
        (lambda: aperture_diameter(50.0, 0.0), r"f_number must be > 0, got 0"),
        (lambda: aperture_diameter(50.0, "f/4"), r"f_number must be a numeric array"),
        (lambda: exposure_ratio(0.0, 4.0), r"n_from must be > 0, got 0"),
        (lambda: exposure_ratio(4.0, [8.0, -2.0]), r"n_to must be > 0, got -2"),
        (lambda: image_distance(0.0, 100.0), r"focal_length must be > 0"),
        (lambda: image_distance(50.0, -100.0), r"object_distance must be > 0, got -100"),
        (lambda: image_distance(np.inf, 100.0), r"focal_length must be finite"),
        (lambda: circle_of_confusion(-1.0, 2.0, 1000.0, 500.0), r"focal_length must be > 0"),
        (lambda: circle_of_confusion(50.0, 0.0, 1000.0, 500.0), r"f_number must be > 0"),
        (lambda: circle_of_confusion(50.0, 2.0, 0.0, 500.0), r"focus_distance must be > 0"),
        (
            lambda: circle_of_confusion(50.0, 2.0, 40.0, 500.0),
            r"focus_distance must be greater than focal_length.*got focus_distance=40",
        ),
        (lambda: circle_of_confusion(50.0, 2.0, 1000.0, 0.0), r"object_distance must be > 0"),
        (lambda: circle_of_confusion(50.0, 2.0, 1000.0, [1.0, np.nan]), r"object_distance must not be NaN"),
        (lambda: hyperfocal_distance(0.0, 2.0, 0.03), r"focal_length must be > 0"),
        (lambda: hyperfocal_distance(50.0, -2.0, 0.03), r"f_number must be > 0"),
        (lambda: hyperfocal_distance(50.0, 2.0, 0.0), r"coc must be > 0, got 0"),
        (lambda: depth_of_field(50.0, 2.0, 1000.0, -0.03), r"coc must be > 0, got -0.03"),
        (lambda: depth_of_field(50.0, 2.0, 50.0, 0.03), r"focus_distance must be greater than focal_length"),
        (lambda: depth_of_field(50.0, 0.0, 1000.0, 0.03), r"f_number must be > 0"),
        (lambda: depth_of_field(0.0, 2.0, 1000.0, 0.03), r"focal_length must be > 0"),
        (lambda: field_of_view(0.0, 50.0), r"sensor_size must be > 0, got 0"),
        (lambda: field_of_view(36.0, -50.0), r"focal_length must be > 0, got -50"),
        (lambda: pillbox_kernel(-1.0), r"diameter must be >= 0 \(pixels\), got -1"),
        (lambda: pillbox_kernel(np.inf), r"diameter must be finite"),
        (lambda: pillbox_kernel([3.0, 4.0]), r"diameter must be a real number, got list"),
        (lambda: pillbox_kernel(np.array([3.0, 4.0])), r"diameter must be a scalar, got shape \(2,\)"),
        (lambda: defocus(np.zeros(5), 3.0), r"image must have shape \(H, W\) or \(H, W, C\), got \(5,\)"),
        (lambda: defocus(np.zeros((4, 4)), -3.0), r"diameter must be >= 0"),
        (lambda: defocus(np.full((4, 4), np.nan), 3.0), r"image must be finite"),
        (lambda: defocus(np.zeros((4, 4)), 3.0, method="spline"), r"method must be 'auto', 'direct' or 'fft'"),
        (
            lambda: blur_by_depth(np.zeros((4, 4)), np.ones((4, 5)), 50.0, 2.0, 1e3, 0.01),
            r"depth must have shape \(4, 4\).*got \(4, 5\)",
        ),
        (lambda: blur_by_depth(np.zeros((4, 4)), np.zeros((4, 4)), 50.0, 2.0, 1e3, 0.01), r"depth must be > 0, got 0"),
        (
            lambda: blur_by_depth(np.zeros((4, 4)), np.ones((4, 4)), 50.0, 2.0, 1e3, 0.0),
            r"pixel_pitch must be > 0, got 0",
        ),
        (
            lambda: blur_by_depth(np.zeros((4, 4)), np.ones((4, 4)), 50.0, 2.0, 30.0, 0.01),
            r"focus_distance must be greater than focal_length",
        ),
        (
            lambda: blur_by_depth(
                np.zeros((4, 4)), np.arange(1.0, 17.0).reshape(4, 4), 50.0, 2.0, 1e3, 0.01, max_layers=8
            ),
            r"at most max_layers=8 distinct values, got 16; quantize",
        ),
        (
            lambda: blur_by_depth(np.zeros((4, 4)), np.ones((4, 4)), 50.0, 2.0, 1e3, 0.01, max_layers=8.0),
            r"max_layers must be an integer >= 1, got 8\.0",
        ),
        (
            lambda: blur_by_depth(np.zeros((4, 4)), np.ones((4, 4)), 50.0, 2.0, 1e3, 0.01, max_layers=True),
            r"max_layers must be an integer >= 1, got True",
        ),
        (lambda: blur_by_depth(np.zeros(4), np.ones(4), 50.0, 2.0, 1e3, 0.01), r"image must have shape"),
    ],
)
def test_bad_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_all_public_names_documented_with_examples():
    for name in optics.__all__:
        doc = getattr(optics, name).__doc__
        assert doc and "Examples" in doc and "Parameters" in doc, name


# ---------------------------------------------------------------- diffraction (footnotes 2, 4)

from scipy import optimize, special  # noqa: E402


def test_airy_diameter_is_twice_the_first_zero_of_j1():
    # Independent: the first dark ring of (2 J1(x)/x)^2 is at x = j_{1,1} = pi r / (lambda n).
    j11 = special.jn_zeros(1, 1)[0]
    lam, n = 550e-6, np.array([2.8, 8.0, 16.0, 29.0])
    np.testing.assert_allclose(optics.airy_diameter(n, lam), 2 * j11 / np.pi * lam * n, rtol=1e-12)
    # The "2.44 lambda n" of the issue, and its numbers at 550 nm.
    assert optics.airy_diameter(1.0, 1.0) == pytest.approx(2.44, abs=1e-3)
    assert round(optics.airy_diameter(16), 3) == 0.021
    assert round(optics.airy_diameter(29), 3) == 0.039


def test_airy_pattern_matches_the_fraunhofer_integral():
    # Amplitude of a uniform circular pupil: 2 * int_0^1 J0(x rho) rho drho, by quadrature.
    lam, n = 550e-6, 11.0
    r = np.array([0.0, 0.002, 0.005, 0.0074, 0.012])
    x = np.pi * r / (lam * n)
    amp = [2 * integrate.quad(lambda rho, xx=xx: special.j0(xx * rho) * rho, 0, 1)[0] for xx in x]
    np.testing.assert_allclose(optics.airy_pattern(r, n, lam), np.square(amp), atol=1e-10)
    assert optics.airy_pattern(optics.airy_diameter(n, lam) / 2, n, lam) < 1e-20


def test_combined_blur_is_the_quadrature_sum():
    a, b = np.array([0.0, 0.03, 0.01]), np.array([0.02, 0.04, 0.0])
    np.testing.assert_allclose(optics.combined_blur(a, b), np.hypot(a, b), rtol=1e-15)
    assert optics.combined_blur(0.01, 0.01, 0.01) == pytest.approx(0.01 * math.sqrt(3))
    with pytest.raises(ValueError, match="at least one"):
        optics.combined_blur()
    with pytest.raises(ValueError, match=r"diameters\[1\]"):
        optics.combined_blur(0.01, -0.02)


def test_depth_of_field_with_diffraction_limits_meet_the_tolerance():
    f, s, c, lam = 50.0, 1500.0, 0.02, 550e-6
    for n in (4.2, 8.0, 11.0, 14.0):
        near, far = depth_of_field(f, n, s, c, wavelength=lam)
        airy = 2 * special.jn_zeros(1, 1)[0] / np.pi * lam * n
        for d in (near, far):
            total = math.hypot(circle_of_confusion(f, n, s, d), airy)
            assert total == pytest.approx(c, rel=1e-9), (n, d)
        # Diffraction only ever narrows the zone.
        near0, far0 = depth_of_field(f, n, s, c)
        assert near0 < near < s < far < far0
    # Notebook 01's f/29 at 0.02 mm (issue 12): the Airy disk alone is 0.039 mm, nothing is sharp.
    near, far = depth_of_field(f, 29.0, s, c, wavelength=lam)
    assert math.isnan(near) and math.isnan(far)
    assert math.isnan(hyperfocal_distance(f, 29.0, c, wavelength=lam))
    H = hyperfocal_distance(f, 8.0, c, wavelength=lam)
    airy8 = 2 * special.jn_zeros(1, 1)[0] / np.pi * lam * 8.0
    assert math.hypot(circle_of_confusion(f, 8.0, H, np.inf), airy8) == pytest.approx(c, rel=1e-12)


def test_diffraction_limit_f_number_inverts_the_airy_diameter():
    n = optics.diffraction_limit_f_number(0.02)
    assert optics.airy_diameter(n) == pytest.approx(0.02, rel=1e-12)
    assert 14.5 < n < 15.5  # f/16 is already past a 0.02 mm tolerance


def test_sharpest_f_number_against_a_numerical_minimum():
    f, s, lam = 50.0, 1500.0, 550e-6
    for d in (600.0, 1122.0, 3000.0, np.inf):

        def total(n, d=d):
            return math.hypot(circle_of_confusion(f, n, s, d), 2 * special.jn_zeros(1, 1)[0] / np.pi * lam * n)

        res = optimize.minimize_scalar(total, bounds=(0.5, 200.0), method="bounded", options={"xatol": 1e-8})
        n_best, blur = optics.sharpest_f_number(f, s, d, lam)
        assert n_best == pytest.approx(res.x, rel=1e-5) and blur == pytest.approx(res.fun, rel=1e-9)
    with pytest.raises(ValueError, match="object_distance must differ"):
        optics.sharpest_f_number(f, s, s)


def test_pinhole_blur_geometry_and_best_diameter():
    # Independent ray: from a point at distance d on the axis through the hole's edge a/2,
    # the ray reaches the sensor (v behind) at height a/2 + (a/2) v / d.
    a, v, d = 0.4, 100.0, 2000.0
    geometric, diffraction, total = optics.pinhole_blur(a, v, 550e-6, d)
    assert geometric == pytest.approx(2 * (a / 2 + a / 2 * v / d), rel=1e-14)
    assert diffraction == pytest.approx(optics.airy_diameter(v / a, 550e-6), rel=1e-14)
    assert total == pytest.approx(math.hypot(geometric, diffraction))
    # The best hole by brute force over a fine grid, and the two blurs are equal there.
    grid = np.linspace(0.05, 1.5, 200001)
    best_grid = grid[np.argmin(optics.pinhole_blur(grid, v, 550e-6, d)[2])]
    best = optics.best_pinhole_diameter(v, 550e-6, d)
    assert best == pytest.approx(best_grid, abs=2e-5)
    g, df, _ = optics.pinhole_blur(best, v, 550e-6, d)
    assert g == pytest.approx(df, rel=1e-12)


def test_motion_blur_length_is_the_magnified_travel():
    speed, t, d, f = 10_000.0, 1 / 500, 20_000.0, 200.0
    expected = speed * t * image_distance(f, d) / d  # travel times magnification z_i / d
    assert optics.motion_blur_length(speed, t, d, f) == pytest.approx(expected, rel=1e-14)
    with pytest.raises(ValueError, match="object_distance must be greater than focal_length"):
        optics.motion_blur_length(1.0, 1.0, 100.0, 200.0)


def test_motion_blur_spreads_a_point_along_its_direction():
    img = np.zeros((41, 41))
    img[20, 20] = 1.0
    L = 10.0
    out = optics.motion_blur(img, L)
    assert out.sum() == pytest.approx(1.0) and np.all(out[:19] == 0) and np.all(out[22:] == 0)
    cols = np.arange(41) - 20
    profile = out.sum(axis=0)
    # A uniform segment of length L has variance L^2 / 12; bilinear spreading adds at most 1/6.
    var = float(np.sum(profile * cols**2))
    assert L**2 / 12 * (1 - 1e-3) <= var <= L**2 / 12 + 1 / 6 + 1e-9
    # 90 degrees is the same streak, vertical.
    np.testing.assert_allclose(optics.motion_blur(img, L, np.pi / 2), out.T, atol=1e-12)
    np.testing.assert_array_equal(optics.motion_blur(img, 0.0), img)
    with pytest.raises(ValueError, match="length must be >= 0"):
        optics.motion_blur(img, -1.0)


def _layered_reference(img, depth, f, n, s, pitch):
    """Defocus by layers written out directly: per depth, far to near, ndimage's convolution and "over"."""
    planes = img[..., None] if img.ndim == 2 else img
    colour, alpha = np.zeros(planes.shape), np.zeros(depth.shape)
    for level in np.unique(depth)[::-1]:
        k = pillbox_kernel(circle_of_confusion(f, n, s, level) / pitch)
        mask = (depth == level).astype(float)
        blur = [ndimage.convolve(planes[..., c] * mask, k, mode="reflect") for c in range(planes.shape[2])]
        cover = np.clip(ndimage.convolve(mask, k, mode="reflect"), 0, 1)
        colour = np.stack(blur, axis=-1) + (1 - cover)[..., None] * colour
        alpha = cover + (1 - cover) * alpha
    out = colour / alpha[..., None]
    return out[..., 0] if img.ndim == 2 else out


@pytest.mark.parametrize("channels", [0, 3])
def test_depth_layers_blur_is_blur_by_depth_of_the_clipped_depth(channels):
    """The aperture explorer's kept-spectra blur: blur_by_depth of the clipped depth map, to FFT rounding.

    Kernels of every kind: none (in focus), narrow (direct), wide (from the
    kept spectra), wider than the padding (blur_by_depth's own route); and
    clipping that merges layers into one.
    """
    rng = np.random.default_rng(11)
    shape = (40, 56) + ((channels,) if channels else ())
    img = rng.random(shape)
    bands = np.array([400.0, 700.0, 1000.0, 1600.0, 3000.0, 8000.0, np.inf])
    depth = bands[(np.arange(56)[None, :] // 8 + np.arange(40)[:, None] // 20) % bands.size]
    layers = optics._DepthLayers(img, depth, max_diameter=9.0)
    f, s, pitch = 50.0, 1000.0, 0.02
    seen = set()
    for n, near, far in [
        (2.0, 0.0, np.inf),
        (1.4, 0.0, np.inf),
        (4.0, 600.0, 2500.0),
        (8.0, 1000.0, 1000.0),
        (16.0, 0.0, 5e3),
        (32.0, 0.0, np.inf),
    ]:
        got = layers.blur(f, n, s, pitch, near=near, far=far)
        clipped = np.clip(depth, near, far)
        np.testing.assert_allclose(got, blur_by_depth(img, clipped, f, n, s, pitch), rtol=0, atol=1e-12)
        np.testing.assert_allclose(got, _layered_reference(img, clipped, f, n, s, pitch), rtol=0, atol=1e-12)
        sides = {pillbox_kernel(d).shape[0] for d in circle_of_confusion(f, n, s, np.unique(clipped)) / pitch}
        seen |= {"none" if k == 1 else "direct" if k < 5 else "spectral" if k <= 9 else "wide" for k in sides}
    assert seen == {"none", "direct", "spectral", "wide"}, seen
    with pytest.raises(ValueError, match="depth must have shape"):
        optics._DepthLayers(img, depth[:, :-1], 9.0)


def test_pillbox_kernels_in_one_batch_are_the_single_kernels():
    """The aperture explorer's batch of kernels: each one exactly pillbox_kernel of its diameter."""
    diameters = [0.0, 0.7, 1.0, 1.01, 2.9, 3.0, 6.5, 17.25, 32.0, 4.4]
    batch = optics._pillbox_kernels(diameters)
    assert len(batch) == len(diameters)
    for d, k in zip(diameters, batch):
        np.testing.assert_array_equal(k, pillbox_kernel(d))
    # Against the covered areas by supersampling, as pillbox_kernel's own tests do.
    k = batch[diameters.index(6.5)]
    fine = (np.arange(7 * 64) + 0.5) / 64 - 3.5
    inside = (fine[:, None] ** 2 + fine[None, :] ** 2 <= 3.25**2).reshape(7, 64, 7, 64).mean(axis=(1, 3))
    np.testing.assert_allclose(k, inside / inside.sum(), atol=2e-4)
    with pytest.raises(ValueError, match="diameter must be >= 0"):
        optics._pillbox_kernels([1.0, -1.0])
