"""Tests for camcourse.sensor (App. A: pixel model, noise, gain, quantizer, gamma).

Expected values come from closed forms written out here (Poisson mean = variance,
gain scaling, the gamma formula of the notes), from Monte Carlo experiments,
and from independent reference computations (skimage block means, scipy.stats).
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from skimage.measure import block_reduce

from camcourse.sensor import (
    PhotonTransferCurve,
    Sensor,
    gamma_correct,
    gamma_expand,
    integrate_pixels,
    photon_transfer_curve,
)


def mean_electrons(s, flux, t):
    """lambda of the notes' model, written out independently of the module."""
    return flux * t * s.fill_factor * s.quantum_efficiency + s.dark_current * t


# --------------------------------------------------------------------- gamma
class TestGamma:
    def test_notes_curve_gamma_1_6(self):
        # Figure 8: the normalized curve for gamma = 1.6
        v = np.linspace(0, 1, 11)
        expected = [math.pow(x, 1 / 1.6) for x in v]
        np.testing.assert_allclose(gamma_correct(v, 1.6), expected, rtol=1e-14)
        out = gamma_correct(v, 1.6)
        assert out[0] == 0 and out[-1] == 1
        assert np.all(out[1:-1] > v[1:-1])  # above the diagonal
        assert np.all(np.diff(out, 2) < 0)  # concave

    def test_v_max_scaling(self):
        np.testing.assert_allclose(
            gamma_correct(2048.0, 2.2, v_max=4095.0), 4095.0 * (2048.0 / 4095.0) ** (1 / 2.2), rtol=1e-14
        )

    def test_float32_preserved(self):
        v = np.linspace(0, 1, 5, dtype=np.float32)
        assert gamma_correct(v, 1.6).dtype == np.float32
        assert gamma_expand(v, 1.6).dtype == np.float32

    @settings(max_examples=60, deadline=None)
    @given(v=st.floats(0, 1), gamma=st.floats(0.3, 4.0), v_max=st.floats(1e-3, 1e4))
    def test_round_trip(self, v, gamma, v_max):
        x = v * v_max
        np.testing.assert_allclose(
            gamma_expand(gamma_correct(x, gamma, v_max), gamma, v_max), x, rtol=1e-9, atol=1e-12 * v_max
        )
        np.testing.assert_allclose(
            gamma_correct(gamma_expand(x, gamma, v_max), gamma, v_max), x, rtol=1e-9, atol=1e-12 * v_max
        )

    @pytest.mark.parametrize("func", [gamma_correct, gamma_expand])
    def test_bad_input(self, func):
        with pytest.raises(ValueError, match=r"v must lie in \[0, v_max\]"):
            func(-0.1, 1.6)
        with pytest.raises(ValueError, match=r"v must lie in \[0, v_max\]"):
            func(1.5, 1.6)
        with pytest.raises(ValueError, match="gamma must be > 0, got -1"):
            func(0.5, -1.0)
        with pytest.raises(ValueError, match="v_max must be > 0"):
            func(0.5, 1.6, v_max=0)
        with pytest.raises(ValueError, match="v must be finite"):
            func([0.5, np.nan], 1.6)
        with pytest.raises(ValueError, match="v must be a numeric array"):
            func(["a"], 1.6)


# ------------------------------------------------------------- Sensor fields
class TestSensorFields:
    def test_defaults(self):
        s = Sensor()
        assert s.quantum_efficiency == 0.7  # the notes' "approximately 70 percent"
        assert s.max_dn == 4095
        assert s.system_gain == s.gain

    @pytest.mark.parametrize("iso", [50, 100, 200, 400, 1600, 6400])
    def test_iso_linear_in_gain(self, iso):
        s = Sensor(gain=0.25, base_iso=100)
        assert dataclasses.replace(s, iso=iso).system_gain == pytest.approx(0.25 * iso / 100)
        # doubling the ISO doubles the gain
        assert dataclasses.replace(s, iso=2 * iso).system_gain == pytest.approx(
            2 * dataclasses.replace(s, iso=iso).system_gain
        )

    def test_frozen(self):
        with pytest.raises(dataclasses.FrozenInstanceError):
            Sensor().iso = 800

    def test_saturation_dn(self):
        s = Sensor()  # full well reached before the ADC top
        assert s.saturation_dn == s.black_level + s.gain * s.full_well
        assert dataclasses.replace(s, iso=1600).saturation_dn == 4095

    def test_flux_from_irradiance(self):
        assert Sensor(pixel_area=2.5).flux_from_irradiance(4.0) == 10.0
        with pytest.raises(ValueError, match="irradiance must be >= 0"):
            Sensor().flux_from_irradiance(-1.0)

    @pytest.mark.parametrize(
        "field, value, match",
        [
            ("bits", 0, r"bits must be an integer in \[1, 16\], got 0"),
            ("bits", 17, r"bits must be an integer in \[1, 16\], got 17"),
            ("bits", 12.5, r"bits must be an integer in \[1, 16\], got 12.5"),
            ("bits", True, r"bits must be an integer in \[1, 16\]"),
            ("quantum_efficiency", 1.2, r"quantum_efficiency must be in \(0, 1\], got 1.2"),
            ("quantum_efficiency", 0.0, r"quantum_efficiency must be in \(0, 1\], got 0"),
            ("fill_factor", -0.1, r"fill_factor must be in \(0, 1\]"),
            ("pixel_area", 0.0, "pixel_area must be > 0"),
            ("full_well", -5.0, "full_well must be > 0"),
            ("dark_current", -1.0, "dark_current must be >= 0"),
            ("read_noise", -1.0, "read_noise must be >= 0"),
            ("gain", 0.0, "gain must be > 0"),
            ("iso", -100.0, "iso must be > 0"),
            ("iso", "fast", "iso must be a real number, got str"),
            ("iso", np.nan, "iso must be finite"),
            ("base_iso", 0.0, "base_iso must be > 0"),
            ("gamma", 0.0, "gamma must be > 0"),
            ("black_level", -1.0, r"black_level must be in \[0, 4095\), got -1"),
            ("black_level", 4095.0, r"black_level must be in \[0, 4095\), got 4095"),
        ],
    )
    def test_replace_validates(self, field, value, match):
        with pytest.raises(ValueError, match=match):
            dataclasses.replace(Sensor(), **{field: value})

    def test_black_level_checked_against_bits(self):
        with pytest.raises(ValueError, match=r"black_level must be in \[0, 255\), got 300"):
            Sensor(bits=8, black_level=300)


# ------------------------------------------------------------------- capture
class TestCapture:
    def test_shape_dtype_integer_range(self):
        s = Sensor()
        flux = np.random.default_rng(0).uniform(0, 60000, (40, 30))
        y = s.capture(flux, 1.0, rng=1)
        assert y.shape == (40, 30) and y.dtype == np.float32
        assert np.all(y == np.round(y))
        assert y.min() >= 0 and y.max() <= s.max_dn

    def test_scalar_and_shape(self):
        s = Sensor()
        assert s.capture(10.0, 1.0, rng=0).shape == ()
        assert s.capture(10.0, 1.0, rng=0, shape=(3, 4)).shape == (3, 4)
        assert s.capture(np.ones(4), 1.0, rng=0, shape=(2, 4)).shape == (2, 4)
        with pytest.raises(ValueError, match="shape must be a tuple of ints broadcastable"):
            s.capture(np.ones(4), 1.0, rng=0, shape=(2, 3))

    def test_deterministic(self):
        s = Sensor()
        flux = np.linspace(0, 5000, 200).reshape(10, 20)
        a = s.capture(flux, 0.1, rng=7)
        b = s.capture(flux, 0.1, rng=np.random.default_rng(7))
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, s.capture(flux, 0.1, rng=8))

    def test_is_the_literal_chain(self):
        # the notes' chain drawn literally: Poisson electrons, then N(0, read_noise^2)
        s = Sensor()
        flux = np.linspace(200, 40000, 600).reshape(20, 30)
        default = s.capture(flux, 1.0, rng=3)
        gen = np.random.default_rng(3)
        lam = (flux * s.fill_factor * s.quantum_efficiency + s.dark_current).astype(np.float32)
        e = gen.poisson(lam) + s.read_noise * gen.standard_normal(lam.shape, dtype=np.float32)
        ref = np.clip(np.round(np.minimum(s.black_level + s.system_gain * e, s.saturation_dn)), 0, s.max_dn)
        np.testing.assert_allclose(default, ref, atol=1.0)  # float32 vs float64 rounding ties
        assert np.mean(default == ref) > 0.99

    def test_saturation(self):
        s = Sensor()
        np.testing.assert_array_equal(s.capture(1e8, 1.0, rng=0, shape=(5, 5)), s.black_level + s.gain * s.full_well)
        hi = dataclasses.replace(s, iso=1600)
        np.testing.assert_array_equal(hi.capture(1e8, 1.0, rng=0, shape=(5, 5)), 4095)

    def test_clip_at_zero(self):
        s = Sensor(black_level=0.0, read_noise=5.0, dark_current=0.0)
        y = s.capture(0.0, 1.0, rng=0, shape=(100, 100))
        assert y.min() == 0 and np.mean(y == 0) > 0.4  # half the noise is below zero

    def test_bits(self):
        s = Sensor(bits=8, black_level=0.0, gain=0.1)  # full well at 2000 DN > 255
        y = s.capture(1e6, 1.0, rng=0, shape=(10, 10))
        assert y.max() == 255

    def test_gamma_stage(self):
        # gamma acts after quantization, so the same seed gives the same linear frame
        lin = Sensor()
        gam = dataclasses.replace(lin, gamma=2.2)
        flux = np.random.default_rng(0).uniform(0, 40000, (50, 50))
        y_lin = lin.capture(flux, 1.0, rng=3).astype(np.float64)
        y_gam = gam.capture(flux, 1.0, rng=3).astype(np.float64)
        v_max = lin.max_dn - lin.black_level
        expected = lin.black_level + np.round(gamma_correct(np.clip(y_lin - lin.black_level, 0, v_max), 2.2, v_max))
        np.testing.assert_allclose(y_gam, expected, atol=1.0)  # float32 vs float64 rounding ties
        assert np.mean(y_gam == expected) > 0.99

    @pytest.mark.parametrize(
        "bad, match",
        [
            (-1.0, "photon_flux must be >= 0, got -1"),
            (np.array([[1.0, -2.0]]), "photon_flux must be >= 0, got -2"),
            (np.array([np.nan]), "photon_flux must be finite"),
            (np.array(["bright"]), "photon_flux must be a numeric array"),
            (np.array([1 + 2j]), "photon_flux must be real"),
        ],
    )
    def test_bad_flux(self, bad, match):
        with pytest.raises(ValueError, match=match):
            Sensor().capture(bad, 1.0, rng=0)

    @pytest.mark.parametrize(
        "bad, match",
        [
            (-0.5, "exposure_time must be >= 0, got -0.5"),
            (np.inf, "exposure_time must be finite"),
            ([1.0, 2.0], "exposure_time must be a real number, got list"),
        ],
    )
    def test_bad_exposure(self, bad, match):
        with pytest.raises(ValueError, match=match):
            Sensor().capture(10.0, bad, rng=0)
        with pytest.raises(ValueError, match=match):
            Sensor().expected(10.0, bad)

    def test_bad_rng(self):
        with pytest.raises(ValueError, match="rng must be a numpy.random.Generator"):
            Sensor().capture(10.0, 1.0, rng="seed")


# ------------------------------------------------- theory against simulation
class TestMomentsMonteCarlo:
    """Predicted mean/variance against the sample statistics of many pixels."""

    N = 250_000

    @pytest.mark.parametrize("iso", [100, 1600])
    @pytest.mark.parametrize("fraction", [0.0, 0.002, 0.02, 0.3, 0.8, 0.98, 1.02, 3.0])
    def test_mean_and_variance(self, iso, fraction):
        s = Sensor(iso=iso)
        # flux giving `fraction` of the saturation signal (dark, exact-Poisson region,
        # linear region, near the clip and beyond it)
        flux = fraction * (s.saturation_dn - s.black_level) / s.system_gain / (s.fill_factor * s.quantum_efficiency)
        y = s.capture(flux, 1.0, rng=11, shape=(self.N,)).astype(np.float64)
        mean, var = float(s.expected(flux, 1.0)), float(s.variance(flux, 1.0))
        se_mean = math.sqrt(max(var, 1e-12) / self.N)
        assert abs(y.mean() - mean) < 5 * se_mean + 0.02, (y.mean(), mean)
        if var == 0:
            assert y.var() == 0
        else:
            # standard error of a sample variance: sqrt((m4 - var^2) / N), which is
            # large when only a few pixels escape the clip
            d2 = (y - y.mean()) ** 2
            se_var = math.sqrt(max(np.mean(d2**2) - np.mean(d2) ** 2, 0.0) / self.N)
            assert abs(y.var() - var) < 5 * se_var + 0.01 * var, (y.var(), var, se_var)

    @pytest.mark.parametrize("iso", [100, 400, 3200])
    def test_closed_form_in_linear_range(self, iso):
        # unclipped: mean = black + K lambda, variance = K^2 (lambda + read^2) + 1/12
        s = Sensor(iso=iso)
        flux, t = 700.0, 0.8
        lam = mean_electrons(s, flux, t)
        K = 0.2 * iso / 100
        assert float(s.expected(flux, t)) == pytest.approx(64 + K * lam, rel=1e-9)
        assert float(s.variance(flux, t)) == pytest.approx(K**2 * (lam + 9) + 1 / 12, rel=1e-6)

    def test_dark_frame(self):
        s = Sensor(dark_current=50.0, quantum_efficiency=0.7)
        y = s.capture(0.0, 2.0, rng=5, shape=(200, 200)).astype(np.float64)
        assert y.mean() == pytest.approx(64 + 0.2 * 100, abs=0.02)  # dark electrons only

    def test_variance_rolls_off(self):
        s = Sensor()
        flux = np.linspace(0, 60000, 200)
        var = s.variance(flux, 1.0)
        k = np.argmax(var)
        assert 0 < k < len(flux) - 1
        assert var[-1] == 0.0
        assert np.all(np.diff(var[k:]) <= 1e-12)

    def test_vectorized(self):
        s = Sensor()
        flux = np.array([[0.0, 100.0], [1e4, 1e6]])
        m = s.expected(flux, 1.0)
        assert m.shape == (2, 2)
        assert m[1, 1] == s.saturation_dn
        np.testing.assert_allclose(m[0], [float(s.expected(f, 1.0)) for f in flux[0]])

    @pytest.mark.parametrize("gamma", [1.6, 2.2])
    @pytest.mark.parametrize("iso", [100, 1600])
    @pytest.mark.parametrize(
        "flux, t", [(0.0, 0.0), (100.0, 1.0), (1000.0, 1.0), (15000.0, 1.0), (31500.0, 1.0), (1e6, 1.0)]
    )
    def test_gamma_moments(self, gamma, iso, flux, t):
        # the steep start of the gamma curve makes a bias frame (flux 0) far noisier
        # in DN than the linear output: the theory must follow it level by level
        s = Sensor(gamma=gamma, iso=iso)
        y = s.capture(flux, t, rng=2, shape=(200_000,)).astype(np.float64)
        var = float(s.variance(flux, t))
        assert y.mean() == pytest.approx(float(s.expected(flux, t)), abs=0.5)
        assert y.var() == pytest.approx(var, rel=0.03, abs=1e-9)

    def test_gamma_lifts_dark_noise(self):
        lin, gam = Sensor(), Sensor(gamma=2.2)
        assert float(gam.variance(0.0, 0.0)) > 100 * float(lin.variance(0.0, 0.0))
        assert float(gam.variance(15000.0, 1.0)) < float(lin.variance(15000.0, 1.0))


# ---------------------------------------------------------- Figure 9 lesson
class TestFigure9:
    """ISO 100 for 1 s against ISO 1600 for 1/15 s: same brightness, lower SNR at high ISO."""

    def test_snr_ordering_and_ratio(self):
        low = Sensor(iso=100)
        high = dataclasses.replace(low, iso=1600)
        flux = 4000.0
        a = low.capture(flux, 1.0, rng=1, shape=(300, 300)).astype(np.float64)
        b = high.capture(flux, 1 / 15, rng=2, shape=(300, 300)).astype(np.float64)
        sig_a, sig_b = a.mean() - 64, b.mean() - 64
        # nearly the same brightness: 16x the gain, 1/15 of the light
        assert sig_b / sig_a == pytest.approx(16 / 15, rel=0.01)
        snr_a, snr_b = sig_a / a.std(), sig_b / b.std()
        assert snr_a > 3 * snr_b

        # closed form in electrons: SNR = lam / sqrt(lam + read^2 + (1/12)/K^2)
        def snr(lam, K):
            return lam / math.sqrt(lam + 9 + 1 / 12 / K**2)

        predicted = snr(mean_electrons(low, flux, 1.0), 0.2) / snr(mean_electrons(high, flux, 1 / 15), 3.2)
        assert float(low.snr(flux, 1.0) / high.snr(flux, 1 / 15)) == pytest.approx(predicted, rel=1e-6)
        assert snr_a / snr_b == pytest.approx(predicted, rel=0.03)
        # shot-noise limit: sqrt(15); read noise makes the high-ISO frame a bit worse still
        assert predicted > math.sqrt(15)


# ------------------------------------------------------- photon transfer curve
class TestPhotonTransferCurve:
    LEVELS = np.linspace(0, 50000, 21)

    @pytest.mark.parametrize("iso", [100, 800])
    def test_fitted_gain(self, iso):
        s = Sensor(iso=iso)
        ptc = photon_transfer_curve(s, self.LEVELS / (iso / 100), 1.0, rng=3)
        assert isinstance(ptc, PhotonTransferCurve)
        assert ptc.gain == pytest.approx(s.system_gain, rel=0.03)
        assert ptc.mean.shape == ptc.variance.shape == (21,)

    def test_roll_off_at_saturation(self):
        s = Sensor()
        ptc = photon_transfer_curve(s, self.LEVELS, 1.0, rng=4)
        assert ptc.variance[-1] < 0.05 * ptc.variance.max()
        assert ptc.mean[-1] == pytest.approx(s.saturation_dn)
        k = int(np.argmax(ptc.variance))
        assert not ptc.in_fit[k:].any()  # saturated levels are not fitted
        assert ptc.in_fit.sum() >= 8
        # dark pair: K^2 (dark + read^2) + 1/12
        assert ptc.dark_variance == pytest.approx(0.04 * (1 + 9) + 1 / 12, rel=0.05)

    def test_fixed_pattern_cancels(self):
        # var(A - B) / 2 ignores any offset common to both frames; the mean does not
        s = Sensor()
        ptc = photon_transfer_curve(s, [1000.0, 5000.0, 9000.0], 1.0, rng=5, shape=(128, 128))
        np.testing.assert_allclose(ptc.variance, s.variance(np.array([1000.0, 5000.0, 9000.0]), 1.0), rtol=0.05)

    def test_bad_input(self):
        s = Sensor()
        with pytest.raises(ValueError, match="sensor must be a camcourse.sensor.Sensor"):
            photon_transfer_curve("nikon", self.LEVELS, 1.0)
        with pytest.raises(ValueError, match="sensor.gamma must be 1"):
            photon_transfer_curve(Sensor(gamma=2.2), self.LEVELS, 1.0)
        with pytest.raises(ValueError, match="flux_levels must be a 1-D array"):
            photon_transfer_curve(s, np.ones((2, 3)), 1.0)
        with pytest.raises(ValueError, match="flux_levels must be >= 0"):
            photon_transfer_curve(s, [-1.0, 2.0], 1.0)
        with pytest.raises(ValueError, match="exposure_time must be > 0"):
            photon_transfer_curve(s, self.LEVELS, 0.0)
        with pytest.raises(ValueError, match="at least 2 levels"):
            photon_transfer_curve(s, [0.0, 1e6], 1.0, rng=0, shape=(16, 16))
        with pytest.raises(ValueError, match=r"shape must be a tuple of integers >= 1 \(the flat-frame size\)"):
            photon_transfer_curve(s, self.LEVELS, 1.0, shape=16)
        with pytest.raises(ValueError, match=r"shape\[1\] must be an integer >= 1, got 16\.0"):
            photon_transfer_curve(s, self.LEVELS, 1.0, shape=(16, 16.0))
        with pytest.raises(ValueError, match=r"shape\[0\] must be an integer >= 1, got True"):
            photon_transfer_curve(s, self.LEVELS, 1.0, shape=(True, 16))


# ------------------------------------------------------------ pixel integration
class TestIntegratePixels:
    def test_full_fill_factor_is_block_mean(self):
        E = np.random.default_rng(0).random((12, 18))
        np.testing.assert_allclose(integrate_pixels(E, 1.0, 3), block_reduce(E, (3, 3), np.mean), rtol=1e-13)

    def test_quarter_fill_factor_is_centre_mean(self):
        # ff = 1/4 with 4x4 samples: the sensitive square is the central 2x2 samples
        E = np.random.default_rng(1).random((8, 12))
        centre = E.reshape(2, 4, 3, 4)[:, 1:3, :, 1:3].mean(axis=(1, 3))
        np.testing.assert_allclose(integrate_pixels(E, 0.25, 4), centre, rtol=1e-13)

    def test_fractional_coverage(self):
        # ff = 1/4 with 3 samples: side 1.5 samples over [0.75, 2.25]: weights 1/4, 1, 1/4
        E = np.random.default_rng(2).random((3, 3))
        w = np.array([0.25, 1.0, 0.25]) / 1.5
        assert float(integrate_pixels(E, 0.25, 3)[0, 0]) == pytest.approx(w @ E @ w)

    def test_uniform_and_channels(self):
        E = np.full((6, 6, 3), [1.0, 2.0, 3.0])
        out = integrate_pixels(E, 0.3, 2)
        assert out.shape == (3, 3, 3)
        np.testing.assert_allclose(out, np.broadcast_to([1.0, 2.0, 3.0], (3, 3, 3)))

    def test_oversample_one_is_identity(self):
        E = np.random.default_rng(3).random((4, 5))
        np.testing.assert_allclose(integrate_pixels(E, 0.5, 1), E)

    def test_bad_input(self):
        E = np.ones((6, 6))
        with pytest.raises(ValueError, match=r"fill_factor must be in \(0, 1\], got 0"):
            integrate_pixels(E, 0.0, 2)
        with pytest.raises(ValueError, match=r"fill_factor must be in \(0, 1\], got 1.5"):
            integrate_pixels(E, 1.5, 2)
        with pytest.raises(ValueError, match=r"oversample must be an integer in \[1, "):
            integrate_pixels(E, 0.5, 0)
        with pytest.raises(ValueError, match=r"oversample must be an integer"):
            integrate_pixels(E, 0.5, 2.0)
        with pytest.raises(ValueError, match="divisible by oversample=4"):
            integrate_pixels(E, 0.5, 4)
        with pytest.raises(ValueError, match=r"irradiance must have shape \(H\*oversample"):
            integrate_pixels(np.ones(6), 0.5, 2)
        with pytest.raises(ValueError, match="irradiance must be finite"):
            integrate_pixels(np.full((2, 2), np.nan), 0.5, 2)


def test_snr_is_infinite_on_fully_clipped_pixels_and_no_warning_without_noise():
    import warnings

    sensor = Sensor(iso=1600)
    flux = 1e3 * sensor.full_well / (sensor.quantum_efficiency * sensor.fill_factor)  # far past full well
    assert np.isinf(sensor.snr(flux, 1.0))
    assert sensor.variance(flux, 1.0) == 0.0
    quiet = Sensor(read_noise=0.0, dark_current=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.isfinite(quiet.variance(0.0, 1.0))
