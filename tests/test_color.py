"""Tests for camcourse.color (App. A: 3-sensor versus Bayer, demosaicing).

References: colour-demosaicing (independent implementation, test-only),
scipy.ndimage convolutions with the published kernels written out below,
scikit-image's PSNR, and closed forms (flat fields, linear ramps, averaging
of independent noise).
"""

import warnings

import cv2
import numpy as np
import pytest
import scipy.ndimage as ndi
from hypothesis import given, settings
from hypothesis import strategies as st

# colour-demosaicing (and colour) switch NumPy to legacy 1.13 array printing on
# import, which would break every array doctest collected after this file:
# put the print options back.
_printoptions = np.get_printoptions()
with warnings.catch_warnings():
    # colour-demosaicing imports scipy.ndimage.filters, deprecated in SciPy 1.8+
    warnings.simplefilter("ignore", DeprecationWarning)
    from colour_demosaicing import (
        demosaicing_CFA_Bayer_bilinear,
        demosaicing_CFA_Bayer_Malvar2004,
        masks_CFA_Bayer,
        mosaicing_CFA_Bayer,
    )
np.set_printoptions(**_printoptions)
# imported after the print options are restored (colour-demosaicing changes them on import)
from skimage import data  # noqa: E402
from skimage.metrics import peak_signal_noise_ratio  # noqa: E402

from camcourse.color import (  # noqa: E402
    PATTERNS,
    bayer_capture,
    bayer_masks,
    bayer_mosaic,
    demosaic_bilinear,
    demosaic_malvar,
    psnr,
    three_sensor_capture,
)
from camcourse.sensor import Sensor  # noqa: E402

DEMOSAICERS = [demosaic_bilinear, demosaic_malvar]
SHAPES = [(24, 30), (23, 31), (2, 2), (3, 5)]


def integer_mosaic(shape, seed=0):
    # integer values keep every kernel sum exact in float64, so results must be bit-equal
    return np.random.default_rng(seed).integers(0, 4096, shape).astype(np.float64)


@pytest.fixture(scope="module")
def astronaut():
    return data.astronaut().astype(np.float64) / 255.0


# -------------------------------------------------------------- masks, mosaic
class TestMasksAndMosaic:
    @pytest.mark.parametrize("pattern", PATTERNS)
    @pytest.mark.parametrize("shape", SHAPES)
    def test_masks_match_colour(self, pattern, shape):
        m = bayer_masks(shape, pattern)
        assert m.shape == shape + (3,) and m.dtype == bool
        for c, ref in enumerate(masks_CFA_Bayer(shape, pattern)):
            np.testing.assert_array_equal(m[..., c], ref)
        np.testing.assert_array_equal(m.sum(axis=2), 1)  # one filter per pixel

    @pytest.mark.parametrize("pattern", PATTERNS)
    def test_tile_layout(self, pattern):
        m = bayer_masks((2, 2), pattern)
        names = "".join("RGB"[int(np.argmax(m[i, j]))] for i in (0, 1) for j in (0, 1))
        assert names == pattern
        big = bayer_masks((40, 60), pattern)
        assert big[..., 1].mean() == 0.5 and big[..., 0].mean() == big[..., 2].mean() == 0.25

    def test_lower_case_pattern(self):
        np.testing.assert_array_equal(bayer_masks((4, 4), "bggr"), bayer_masks((4, 4), "BGGR"))

    @pytest.mark.parametrize("pattern", PATTERNS)
    @pytest.mark.parametrize("shape", SHAPES)
    def test_mosaic_matches_colour(self, pattern, shape):
        rgb = np.random.default_rng(1).random(shape + (3,))
        raw = bayer_mosaic(rgb, pattern)
        np.testing.assert_array_equal(raw, mosaicing_CFA_Bayer(rgb, pattern))
        np.testing.assert_array_equal(raw, (rgb * bayer_masks(shape, pattern)).sum(axis=2))

    def test_mosaic_dtype(self):
        assert bayer_mosaic(np.zeros((4, 4, 3), np.float32)).dtype == np.float32
        assert bayer_mosaic(np.zeros((4, 4, 3), np.uint8)).dtype == np.float64

    @pytest.mark.parametrize(
        "shape, match",
        [
            ((4,), r"shape must be \(H, W\), got \(4,\)"),
            ((4, 4, 3), r"shape must be \(H, W\), got \(4, 4, 3\)"),
            ((4, -1), r"shape must be an integer in \[0, "),
            ((4, 2.5), r"shape must be an integer in \[0, "),
        ],
    )
    def test_bad_shape(self, shape, match):
        with pytest.raises(ValueError, match=match):
            bayer_masks(shape)

    @pytest.mark.parametrize("pattern", ["RGBG", "XYZW", "", "RGGBB", None, 3])
    def test_bad_pattern(self, pattern):
        with pytest.raises(ValueError, match="pattern must be one of RGGB, BGGR, GRBG, GBRG, got"):
            bayer_masks((4, 4), pattern)
        with pytest.raises(ValueError, match="pattern must be one of"):
            bayer_mosaic(np.zeros((4, 4, 3)), pattern)
        for f in DEMOSAICERS:
            with pytest.raises(ValueError, match="pattern must be one of"):
                f(np.zeros((4, 4)), pattern)

    @pytest.mark.parametrize(
        "rgb, match",
        [
            (np.zeros((4, 4)), r"rgb must have shape \(H, W, 3\), got \(4, 4\)"),
            (np.zeros((4, 4, 4)), r"rgb must have shape \(H, W, 3\), got \(4, 4, 4\)"),
            (np.array([["r"]]), "rgb must be a numeric array"),
            (np.full((2, 2, 3), np.nan), "rgb must be finite"),
        ],
    )
    def test_bad_rgb(self, rgb, match):
        with pytest.raises(ValueError, match=match):
            bayer_mosaic(rgb)


# ----------------------------------------------------------------- demosaic
def _mirror_bilinear(raw, pattern):
    """Normalized convolution with the bilinear kernels, whole-sample mirror borders (scipy)."""
    k_g = np.array([[0, 1, 0], [1, 4, 1], [0, 1, 0]]) / 4.0
    k_rb = np.array([[1, 2, 1], [2, 4, 2], [1, 2, 1]]) / 4.0
    m = bayer_masks(raw.shape, pattern)
    return np.stack([ndi.convolve(raw * m[..., c], k, mode="mirror") for c, k in enumerate((k_rb, k_g, k_rb))], axis=-1)


def _mirror_malvar(raw, pattern):
    """The paper's four 5x5 filters (Malvar, He, Cutler 2004, Fig. 2), mirror borders (scipy)."""
    g_at_rb = np.array([[0, 0, -1, 0, 0], [0, 0, 2, 0, 0], [-1, 2, 4, 2, -1], [0, 0, 2, 0, 0], [0, 0, -1, 0, 0]]) / 8.0
    rb_at_g_row = (
        np.array([[0, 0, 0.5, 0, 0], [0, -1, 0, -1, 0], [-1, 4, 5, 4, -1], [0, -1, 0, -1, 0], [0, 0, 0.5, 0, 0]]) / 8.0
    )  # colour beside, in the row
    rb_at_g_col = rb_at_g_row.T
    rb_at_br = (
        np.array([[0, 0, -1.5, 0, 0], [0, 2, 0, 2, 0], [-1.5, 0, 6, 0, -1.5], [0, 2, 0, 2, 0], [0, 0, -1.5, 0, 0]])
        / 8.0
    )
    f = {
        name: ndi.convolve(raw, k, mode="mirror")
        for name, k in [("g", g_at_rb), ("row", rb_at_g_row), ("col", rb_at_g_col), ("diag", rb_at_br)]
    }
    m = bayer_masks(raw.shape, pattern)
    rows = np.arange(raw.shape[0])[:, None] % 2
    cols = np.arange(raw.shape[1])[None, :] % 2
    ry, rx = divmod(pattern.index("R"), 2)
    red_row, red_col = np.broadcast_to(rows == ry, raw.shape), np.broadcast_to(cols == rx, raw.shape)
    out = np.empty(raw.shape + (3,))
    out[..., 1] = np.where(m[..., 1], raw, f["g"])
    for c, own_row, own_col in ((0, red_row, red_col), (2, ~red_row, ~red_col)):
        val = np.where(m[..., c], raw, f["diag"])
        val = np.where(m[..., 1] & own_row, f["row"], val)  # green in this colour's rows
        val = np.where(m[..., 1] & own_col, f["col"], val)  # green in this colour's columns
        out[..., c] = val
    return out


class TestDemosaicBilinear:
    @pytest.mark.parametrize("pattern", PATTERNS)
    @pytest.mark.parametrize("shape", [(24, 30), (23, 31), (7, 6)])
    def test_equals_colour_demosaicing_on_interior(self, pattern, shape):
        raw = integer_mosaic(shape)
        ours = demosaic_bilinear(raw, pattern)
        ref = demosaicing_CFA_Bayer_bilinear(raw, pattern)
        np.testing.assert_array_equal(ours[1:-1, 1:-1], ref[1:-1, 1:-1])

    @pytest.mark.parametrize("pattern", PATTERNS)
    def test_random_floats_close_to_colour(self, pattern):
        raw = np.random.default_rng(3).random((20, 26))
        np.testing.assert_allclose(
            demosaic_bilinear(raw, pattern)[1:-1, 1:-1],
            demosaicing_CFA_Bayer_bilinear(raw, pattern)[1:-1, 1:-1],
            rtol=1e-14,
            atol=1e-15,
        )

    @pytest.mark.parametrize("pattern", PATTERNS)
    @pytest.mark.parametrize("shape", SHAPES)
    def test_whole_image_equals_mirror_convolution(self, pattern, shape):
        raw = integer_mosaic(shape, seed=4)
        np.testing.assert_array_equal(demosaic_bilinear(raw, pattern), _mirror_bilinear(raw, pattern))

    # OpenCV names a Bayer layout by the tile that starts at (1, 1), one pixel in
    OPENCV_CODE = {
        "RGGB": "COLOR_BayerBG2RGB",
        "BGGR": "COLOR_BayerRG2RGB",
        "GRBG": "COLOR_BayerGB2RGB",
        "GBRG": "COLOR_BayerGR2RGB",
    }

    @pytest.mark.parametrize("pattern", PATTERNS)
    def test_close_to_opencv_on_interior(self, pattern):
        # OpenCV works in uint16 and rounds each interpolated value: within 0.5 DN
        raw = integer_mosaic((30, 40), seed=12).astype(np.uint16)
        ref = cv2.cvtColor(raw, getattr(cv2, self.OPENCV_CODE[pattern])).astype(np.float64)
        ours = demosaic_bilinear(raw, pattern)
        assert np.abs(ours - ref)[2:-2, 2:-2].max() <= 0.5
        np.testing.assert_array_equal(np.floor(ours[2:-2, 2:-2] + 0.5), ref[2:-2, 2:-2])

    @pytest.mark.parametrize("pattern", PATTERNS)
    def test_measured_values_kept(self, pattern):
        raw = integer_mosaic((11, 14), seed=5)
        out = demosaic_bilinear(raw, pattern)
        m = bayer_masks(raw.shape, pattern)
        np.testing.assert_array_equal(out[m], np.repeat(raw[..., None], 3, axis=2)[m])

    def test_tall_image_spans_strips(self):
        raw = integer_mosaic((101, 9), seed=6)  # many strips, odd last strip
        np.testing.assert_array_equal(demosaic_bilinear(raw, "GBRG"), _mirror_bilinear(raw, "GBRG"))


class TestDemosaicMalvar:
    @pytest.mark.parametrize("pattern", PATTERNS)
    @pytest.mark.parametrize("shape", [(24, 30), (23, 31), (9, 10)])
    def test_equals_colour_demosaicing_on_interior(self, pattern, shape):
        raw = integer_mosaic(shape, seed=7)
        ours = demosaic_malvar(raw, pattern)
        ref = demosaicing_CFA_Bayer_Malvar2004(raw, pattern)
        np.testing.assert_array_equal(ours[2:-2, 2:-2], ref[2:-2, 2:-2])

    @pytest.mark.parametrize("pattern", PATTERNS)
    @pytest.mark.parametrize("shape", SHAPES + [(101, 9)])
    def test_whole_image_equals_paper_kernels(self, pattern, shape):
        raw = integer_mosaic(shape, seed=8)
        np.testing.assert_array_equal(demosaic_malvar(raw, pattern), _mirror_malvar(raw, pattern))

    @pytest.mark.parametrize("pattern", PATTERNS)
    def test_linear_ramps_exact_inside(self, pattern):
        yy, xx = np.mgrid[0:16, 0:20].astype(float)
        rgb = np.stack([0.3 * xx + 0.1 * yy, 0.2 * xx - 0.4 * yy, 7 - 0.5 * yy], axis=-1)
        for f in DEMOSAICERS:
            out = f(bayer_mosaic(rgb, pattern), pattern)
            np.testing.assert_allclose(out[2:-2, 2:-2], rgb[2:-2, 2:-2], atol=1e-12)


class TestDemosaicCommon:
    @settings(max_examples=40, deadline=None)
    @given(
        h=st.integers(2, 11),
        w=st.integers(2, 11),
        pattern=st.sampled_from(PATTERNS),
        seed=st.integers(0, 2**32 - 1),
        a=st.integers(-8, 8),
        b=st.integers(-8, 8),
    )
    def test_property_any_shape(self, h, w, pattern, seed, a, b):
        # every size down to one tile matches the reference convolutions, and both
        # demosaicers are linear in the mosaic
        x = integer_mosaic((h, w), seed)
        y = integer_mosaic((h, w), seed + 1)
        np.testing.assert_array_equal(demosaic_bilinear(x, pattern), _mirror_bilinear(x, pattern))
        np.testing.assert_array_equal(demosaic_malvar(x, pattern), _mirror_malvar(x, pattern))
        for f in DEMOSAICERS:
            np.testing.assert_array_equal(f(a * x + b * y, pattern), a * f(x, pattern) + b * f(y, pattern))

    @pytest.mark.parametrize("f", DEMOSAICERS)
    @pytest.mark.parametrize("pattern", PATTERNS)
    @pytest.mark.parametrize("shape", SHAPES)
    def test_flat_colour_everywhere(self, f, pattern, shape):
        rgb = np.broadcast_to([0.25, 0.5, 0.75], shape + (3,))
        np.testing.assert_allclose(f(bayer_mosaic(rgb, pattern), pattern), rgb, atol=1e-15)

    @pytest.mark.parametrize("f", DEMOSAICERS)
    def test_dtypes(self, f):
        raw64 = np.random.default_rng(9).random((12, 16))
        out32 = f(raw64.astype(np.float32))
        assert out32.dtype == np.float32 and out32.shape == (12, 16, 3)
        np.testing.assert_allclose(out32, f(raw64), atol=1e-5)
        assert f(raw64.astype(np.float16)).dtype == np.float32
        assert f((raw64 * 4095).astype(np.uint16)).dtype == np.float64

    @pytest.mark.parametrize("f", DEMOSAICERS)
    def test_does_not_modify_input(self, f):
        raw = integer_mosaic((8, 8))
        copy = raw.copy()
        f(raw)
        np.testing.assert_array_equal(raw, copy)

    @pytest.mark.parametrize("f", DEMOSAICERS)
    @pytest.mark.parametrize(
        "raw, match",
        [
            (np.zeros((8, 8, 3)), r"raw must be a 2-D Bayer mosaic of shape \(H, W\), got shape \(8, 8, 3\)"),
            (np.zeros(8), r"raw must be a 2-D Bayer mosaic of shape \(H, W\), got shape \(8,\)"),
            (np.zeros((1, 8)), r"raw must be at least 2 x 2"),
            (np.array([["a", "b"], ["c", "d"]]), "raw must be a numeric array, got dtype <U1"),
            (np.zeros((4, 4), complex), "raw must be real"),
            (np.full((4, 4), np.inf), "raw must be finite"),
            (np.zeros((4, 4), object), "raw must be a numeric array, got dtype object"),
        ],
    )
    def test_bad_raw(self, f, raw, match):
        with pytest.raises(ValueError, match=match):
            f(raw)


class TestPSNR:
    def test_against_skimage(self):
        rng = np.random.default_rng(10)
        a = rng.random((30, 40, 3))
        b = np.clip(a + rng.normal(0, 0.05, a.shape), 0, 1)
        assert psnr(a, b, 1.0) == pytest.approx(peak_signal_noise_ratio(a, b, data_range=1.0), rel=1e-12)
        assert psnr(a * 255, b * 255, 255) == pytest.approx(psnr(a, b, 1.0), rel=1e-12)

    def test_identical_is_inf(self):
        assert psnr(np.ones(5), np.ones(5), 1.0) == np.inf

    def test_bad_input(self):
        with pytest.raises(ValueError, match=r"a and b must have the same shape, got \(3,\) and \(4,\)"):
            psnr(np.ones(3), np.ones(4), 1.0)
        with pytest.raises(ValueError, match="data_range must be > 0, got 0"):
            psnr(np.ones(3), np.ones(3), 0.0)
        with pytest.raises(ValueError, match="b must be finite"):
            psnr(np.ones(3), [1, np.nan, 1], 1.0)
        with pytest.raises(ValueError, match="must not be empty"):
            psnr([], [], 1.0)

    def test_malvar_beats_bilinear_on_natural_image(self, astronaut):
        # the issue measured 30.5 dB (bilinear) and 34.2 dB (Malvar) on a natural image
        for pattern in ("RGGB", "GBRG"):
            raw = bayer_mosaic(astronaut, pattern)
            p_bil = psnr(astronaut, demosaic_bilinear(raw, pattern), 1.0)
            p_mal = psnr(astronaut, demosaic_malvar(raw, pattern), 1.0)
            # colour-demosaicing's Malvar agrees away from the border
            ref = demosaicing_CFA_Bayer_Malvar2004(raw, pattern)
            np.testing.assert_allclose(demosaic_malvar(raw, pattern)[2:-2, 2:-2], ref[2:-2, 2:-2], atol=1e-12)
            assert 29.5 < p_bil < 31.5
            assert 33.5 < p_mal < 35.5
            assert p_mal > p_bil + 3.0


# ------------------------------------------------------- 3-sensor vs Bayer
class TestCaptures:
    SENSOR = Sensor()

    def test_three_sensor_flat_field_statistics(self):
        flux = np.broadcast_to([3000.0, 8000.0, 15000.0], (200, 200, 3))
        out = three_sensor_capture(flux, self.SENSOR, 1.0, rng=0)
        assert out.shape == (200, 200, 3) and out.dtype == np.float32
        out = out.astype(np.float64)
        for c, f in enumerate((3000.0, 8000.0, 15000.0)):
            assert out[..., c].mean() == pytest.approx(float(self.SENSOR.expected(f, 1.0)), abs=0.3)
            assert out[..., c].var() == pytest.approx(float(self.SENSOR.variance(f, 1.0)), rel=0.03)

    @pytest.mark.parametrize("pattern", PATTERNS)
    def test_bayer_flat_field_interpolation_averages_noise(self, pattern):
        # a flat grey: at a red pixel, green is the mean of 4 independent greens (variance / 4)
        # and blue the mean of 4 diagonal blues (variance / 4)
        flux = np.full((300, 300, 3), 10000.0)
        out = bayer_capture(flux, self.SENSOR, 1.0, pattern=pattern, rng=1)
        assert out.dtype == np.float32
        m = bayer_masks(flux.shape[:2], pattern)
        var = float(self.SENSOR.variance(10000.0, 1.0))
        red_sites = m[1:-1, 1:-1, 0]
        inner = out[1:-1, 1:-1].astype(np.float64)
        assert inner[..., 0][red_sites].var() == pytest.approx(var, rel=0.05)
        assert inner[..., 1][red_sites].var() == pytest.approx(var / 4, rel=0.05)
        assert inner[..., 2][red_sites].var() == pytest.approx(var / 4, rel=0.05)
        assert inner.mean() == pytest.approx(float(self.SENSOR.expected(10000.0, 1.0)), abs=0.5)

    def test_three_sensor_resolves_more_than_bayer(self, astronaut):
        flux = 30000.0 * astronaut  # bright: shot noise well below detail
        s = self.SENSOR
        truth = s.expected(flux, 1.0)
        three = three_sensor_capture(flux, s, 1.0, rng=2)
        p3 = psnr(truth, three, s.max_dn)
        pb = psnr(truth, bayer_capture(flux, s, 1.0, method="bilinear", rng=2), s.max_dn)
        pm = psnr(truth, bayer_capture(flux, s, 1.0, method="malvar", rng=2), s.max_dn)
        assert p3 > pm > pb

    def test_same_seed_same_raw(self):
        flux = np.random.default_rng(3).uniform(0, 20000, (10, 12, 3))
        a = bayer_capture(flux, self.SENSOR, 0.5, pattern="BGGR", method="malvar", rng=4)
        raw = self.SENSOR.capture(bayer_mosaic(flux, "BGGR"), 0.5, rng=4)
        np.testing.assert_array_equal(a, demosaic_malvar(raw, "BGGR"))

    def test_captures_pass_the_sensor_chain_through(self):
        # 2000-20000 photons/s for 0.5 s: hundreds of electrons per pixel and channel
        flux = np.random.default_rng(5).uniform(2000, 20000, (10, 12, 3))
        s = self.SENSOR
        np.testing.assert_array_equal(three_sensor_capture(flux, s, 0.5, rng=6), s.capture(flux, 0.5, rng=6))
        raw = s.capture(bayer_mosaic(flux, "RGGB"), 0.5, rng=6)
        np.testing.assert_array_equal(bayer_capture(flux, s, 0.5, rng=6), demosaic_bilinear(raw, "RGGB"))
        with pytest.raises(TypeError):  # the fast path is gone (issue 14)
            three_sensor_capture(flux, s, 0.5, rng=6, exact=False)

    def test_bad_input(self):
        s = self.SENSOR
        ok = np.ones((4, 4, 3))
        for f in (three_sensor_capture, bayer_capture):
            with pytest.raises(ValueError, match=r"rgb_flux must have shape \(H, W, 3\), got \(4, 4\)"):
                f(np.ones((4, 4)), s, 1.0)
            with pytest.raises(ValueError, match="rgb_flux must be >= 0, got -1"):
                f(-ok, s, 1.0)
            with pytest.raises(ValueError, match="sensor must be a camcourse.sensor.Sensor, got dict"):
                f(ok, {}, 1.0)
            with pytest.raises(ValueError, match="exposure_time must be >= 0"):
                f(ok, s, -1.0)
        with pytest.raises(ValueError, match="method must be one of bilinear, malvar, got 'ahd'"):
            bayer_capture(ok, s, 1.0, method="ahd")
        with pytest.raises(ValueError, match="pattern must be one of"):
            bayer_capture(ok, s, 1.0, pattern="RGBW")
