"""The pixel: light to electrons to numbers (Appendix A, "A Simple Sensor Model", Figures 8-10).

The notes model a digital sensor as a chain (their Figure 10): light is
integrated over the photosensitive part of each pixel (the *fill factor*),
sampled at the pixel centres, corrupted by noise (shot noise, dark current,
thermal/read noise), amplified by a gain set in ISO units, and finally
quantized to integers; an optional gamma correction (their Figure 8) bends the
output curve. This module simulates that chain and predicts its statistics:

- :func:`gamma_correct` / :func:`gamma_expand`: the gamma curve and its inverse.
- :class:`Sensor`: an immutable pixel model with ``capture`` (a simulated
  exposure, drawn literally) and ``expected`` / ``variance`` / ``snr`` (the
  theory for the same chain).
- :func:`photon_transfer_curve`: the EMVA 1288 way to *measure* the gain from
  pairs of flat frames.
- :func:`integrate_pixels`: the integrator and sampler boxes of Figure 10.

Units: photon fluxes are photons per pixel per second (the mean number of
photons that arrive on the *whole* pixel area), times are seconds, charges are
electrons (e-), outputs are digital numbers (DN). Conventions for arrays are in
``docs/conventions.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from ._validate import (
    as_float_array,
    as_int_at_least,
    as_int_in_range,
    as_positive,
    as_positive_scalar,
    as_rng,
    as_scalar_in_range,
)

__all__ = [
    "gamma_correct",
    "gamma_expand",
    "Sensor",
    "PhotonTransferCurve",
    "photon_transfer_curve",
    "integrate_pixels",
]

# Pixels per piece of the capture chain (see Sensor.capture): 64k float32
# values, 256 KiB per intermediate array, a handful of which fit in L2.
_CHUNK = 1 << 16


def _gamma_args(v, gamma, v_max):
    gamma = as_positive_scalar(gamma, "gamma")
    v_max = as_positive_scalar(v_max, "v_max")
    v = as_float_array(v, "v")
    if v.size and (v.min() < 0 or v.max() > v_max):
        raise ValueError(f"v must lie in [0, v_max] = [0, {v_max:g}], got values in [{v.min():g}, {v.max():g}]")
    return v, gamma, v_max


def gamma_correct(v, gamma, v_max=1.0):
    """Gamma correction ``V_out = V_max (V_in / V_max)^(1/gamma)`` (App. A, Figure 8).

    For ``gamma > 1`` the curve is concave: dark inputs are spread over more
    of the output range, at the expense of bright ones.

    Parameters
    ----------
    v : array_like, any shape
        Input values ``V_in``, in ``[0, v_max]``.
    gamma : float
        The exponent constant, > 0 (the notes quote 1.5 to 3 as typical and
        plot 1.6).
    v_max : float, optional
        The largest possible value ``V_max`` (default 1, the normalized curve).

    Returns
    -------
    ndarray, same shape as ``v``
        ``V_out``, in ``[0, v_max]``; float32 input stays float32.

    See Also
    --------
    gamma_expand : the inverse curve.

    Examples
    --------
    >>> round(float(gamma_correct(0.5, 1.6)), 4)     # 0.5 ** (1 / 1.6)
    0.6484
    >>> bool(gamma_correct(0.2, 1.6) > 0.2)          # concave: lifts the darks
    True
    """
    v, gamma, v_max = _gamma_args(v, gamma, v_max)
    return v_max * (v / v_max) ** (1.0 / gamma)


def gamma_expand(v, gamma, v_max=1.0):
    """Inverse of :func:`gamma_correct`: ``V_in = V_max (V_out / V_max)^gamma`` (App. A, Figure 8).

    Use it to bring gamma-corrected values back to a scale linear in the
    light (e.g. before averaging or fitting a photon transfer curve).

    Parameters
    ----------
    v : array_like, any shape
        Gamma-corrected values ``V_out``, in ``[0, v_max]``.
    gamma : float
        The same constant given to :func:`gamma_correct`, > 0.
    v_max : float, optional
        The largest possible value (default 1).

    Returns
    -------
    ndarray, same shape as ``v``
        The linear values ``V_in``.

    Examples
    --------
    >>> round(float(gamma_expand(gamma_correct(0.3, 2.2), 2.2)), 12)
    0.3
    """
    v, gamma, v_max = _gamma_args(v, gamma, v_max)
    return v_max * (v / v_max) ** gamma


@dataclass(frozen=True)
class Sensor:
    """An immutable model of one pixel type (App. A, "A Simple Sensor Model", Figure 10).

    The defaults describe a plausible modern CMOS pixel of 4 um pitch with a
    12-bit converter. Every field is checked when the object is made, so
    ``dataclasses.replace(sensor, iso=1600)`` (how a notebook changes one
    setting) validates too.

    Parameters
    ----------
    quantum_efficiency : float
        Probability that a photon reaching the photodetector frees an
        electron, in (0, 1]. The notes quote about 0.7.
    fill_factor : float
        Fraction of the pixel area that collects light, in (0, 1]
        (microlenses push it towards 1).
    pixel_area : float
        Pixel area in square micrometres; only used to convert an irradiance
        to a photon flux per pixel (:meth:`flux_from_irradiance`).
    full_well : float
        Electrons a pixel holds before it saturates, > 0.
    dark_current : float
        Mean thermally generated electrons per second, >= 0.
    read_noise : float
        Standard deviation of the Gaussian (thermal, readout) noise, in
        electrons rms, >= 0.
    gain : float
        Conversion gain in DN per electron at ``base_iso``, > 0.
    iso : float
        The ISO setting, > 0. The ISO scale is linear in the gain (notes:
        doubling the ISO doubles the gain), see :attr:`system_gain`.
    base_iso : float
        The ISO at which ``gain`` holds, > 0.
    bits : int
        Converter resolution, 1 to 16; outputs lie in ``[0, 2**bits - 1]``.
    black_level : float
        Offset in DN added before quantization so that noise around zero
        light is not clipped, in ``[0, 2**bits - 1)``.
    gamma : float
        Gamma applied after quantization (1 means a linear, "raw" output).

    Examples
    --------
    >>> import dataclasses
    >>> s = Sensor()
    >>> s.system_gain
    0.2
    >>> dataclasses.replace(s, iso=1600).system_gain   # 16x the ISO, 16x the gain
    3.2
    >>> dataclasses.replace(s, bits=20)
    Traceback (most recent call last):
    ...
    ValueError: bits must be an integer in [1, 16], got 20
    """

    quantum_efficiency: float = 0.7
    fill_factor: float = 0.9
    pixel_area: float = 16.0
    full_well: float = 20000.0
    dark_current: float = 1.0
    read_noise: float = 3.0
    gain: float = 0.2
    iso: float = 100.0
    base_iso: float = 100.0
    bits: int = 12
    black_level: float = 64.0
    gamma: float = 1.0

    def __post_init__(self):
        checked = {
            "quantum_efficiency": as_scalar_in_range(
                self.quantum_efficiency, "quantum_efficiency", 0.0, 1.0, lo_open=True
            ),
            "fill_factor": as_scalar_in_range(self.fill_factor, "fill_factor", 0.0, 1.0, lo_open=True),
            "bits": as_int_in_range(self.bits, "bits", 1, 16),
        }
        for name in ("pixel_area", "full_well", "gain", "iso", "base_iso", "gamma"):
            checked[name] = as_positive_scalar(getattr(self, name), name)
        for name in ("dark_current", "read_noise"):
            checked[name] = as_positive_scalar(getattr(self, name), name, allow_zero=True)
        max_dn = 2 ** checked["bits"] - 1
        checked["black_level"] = as_scalar_in_range(self.black_level, "black_level", 0.0, float(max_dn), hi_open=True)
        # frozen: store the normalized values (plain floats/int) once
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ derived
    @property
    def system_gain(self) -> float:
        """K, the overall gain in DN per electron at the set ISO: ``gain * iso / base_iso``."""
        return self.gain * self.iso / self.base_iso

    @property
    def max_dn(self) -> int:
        """The largest output value, ``2**bits - 1``."""
        return 2**self.bits - 1

    @property
    def saturation_dn(self) -> float:
        """The output of a saturated pixel: the full well or the converter's top, whichever is lower."""
        return float(min(self.black_level + self.system_gain * self.full_well, self.max_dn))

    def flux_from_irradiance(self, irradiance):
        """Photons per pixel per second from an irradiance in photons per um^2 per second.

        Parameters
        ----------
        irradiance : array_like, any shape
            Photon irradiance on the sensor plane, >= 0.

        Returns
        -------
        ndarray or float
            ``irradiance * pixel_area``, the ``photon_flux`` that :meth:`capture` takes.

        Examples
        --------
        >>> Sensor(pixel_area=16.0).flux_from_irradiance(100.0)
        1600.0
        """
        return as_positive(irradiance, "irradiance", allow_zero=True) * self.pixel_area

    # -------------------------------------------------------------- simulation
    def _mean_electrons(self, flux, t):
        # photons on the sensitive area that free an electron, plus dark electrons
        return flux * (t * self.fill_factor * self.quantum_efficiency) + self.dark_current * t

    def capture(self, photon_flux, exposure_time, rng=None, *, shape=None):
        """Simulate one exposure through the chain of Figure 10.

        In order: (1) photons on the pixel times fill factor and quantum
        efficiency give the mean photo-electrons; (2) shot noise: the count is
        Poisson; (3) dark current adds Poisson electrons (drawn together with
        (2): a sum of independent Poisson counts is Poisson with the summed
        mean); (4) Gaussian read noise; (5) gain :attr:`system_gain` and the
        black level turn electrons into DN; (6) saturation: nothing exceeds
        the full-well level ``black_level + K * full_well``; (7) rounding to
        integer DN, clipped to ``[0, 2**bits - 1]``; (8) gamma, if
        ``gamma != 1``, applied to the black-subtracted signal with
        ``V_max = 2**bits - 1 - black_level`` and rounded again.

        The chain is drawn literally: every pixel gets an exact Poisson count
        of shot plus dark electrons, then Gaussian read noise; a 4000 x 3000
        frame takes about half a second.

        Parameters
        ----------
        photon_flux : array_like, any shape, or float
            Mean photons per pixel per second reaching the whole pixel area
            (e.g. an (H, W) image), >= 0.
        exposure_time : float
            Exposure (shutter) time in seconds, >= 0 (0 gives a bias frame).
        rng : numpy.random.Generator, int or None
            Source of randomness.
        shape : tuple of int, optional
            Output shape, broadcast with ``photon_flux`` (e.g. a flat frame
            from a scalar flux).

        Returns
        -------
        ndarray of float32, shape ``broadcast(photon_flux.shape, shape)``
            Integer-valued digital numbers (float32 holds every 16-bit value
            exactly, and frame differences cannot wrap around as uint16 would).

        Examples
        --------
        >>> s = Sensor()
        >>> frame = s.capture(1000.0, 0.5, rng=0, shape=(100, 100))
        >>> frame.shape, frame.dtype
        ((100, 100), dtype('float32'))
        >>> bool(np.all(frame == np.round(frame)))      # quantized
        True
        >>> round(float(frame.mean()))                  # black + K (1000 * 0.5 * 0.9 * 0.7 + 0.5)
        127
        """
        flux = as_positive(photon_flux, "photon_flux", allow_zero=True)
        t = as_positive_scalar(exposure_time, "exposure_time", allow_zero=True)
        gen = as_rng(rng)
        out_shape = np.shape(flux)
        if shape is not None:
            try:
                out_shape = np.broadcast_shapes(out_shape, tuple(shape))
            except (TypeError, ValueError):
                raise ValueError(
                    f"shape must be a tuple of ints broadcastable with photon_flux {np.shape(flux)}, got {shape!r}"
                ) from None

        lam = np.empty(out_shape, np.float32)
        np.multiply(flux, t * self.fill_factor * self.quantum_efficiency, out=lam)
        lam += np.float32(self.dark_current * t)

        # The chain is elementwise: run it on cache-sized pieces of the frame so
        # that the dozen intermediate arrays never leave the CPU cache. The piece
        # size is fixed, so a given seed always gives the same frame.
        y = np.empty(out_shape, np.float32)
        lam_flat, y_flat = lam.reshape(-1), y.reshape(-1)
        for start in range(0, lam_flat.size, _CHUNK):
            piece = slice(start, start + _CHUNK)
            self._electrons(lam_flat[piece], gen, y_flat[piece])
            self._electrons_to_dn(y_flat[piece])
        return y

    def _electrons(self, lam, gen, out):
        """Steps (2)-(4): Poisson shot+dark electrons plus Gaussian read noise."""
        out[...] = gen.poisson(lam)
        if self.read_noise > 0:
            z = gen.standard_normal(lam.shape, dtype=np.float32)
            z *= np.float32(self.read_noise)
            out += z

    def _electrons_to_dn(self, y):
        """Steps (5)-(8) in place: gain and black level, saturation, quantizer, gamma."""
        y *= np.float32(self.system_gain)
        y += np.float32(self.black_level)
        np.minimum(y, np.float32(self.black_level + self.system_gain * self.full_well), out=y)
        np.rint(y, out=y)
        np.clip(y, 0, self.max_dn, out=y)
        if self.gamma != 1.0:
            v_max = self.max_dn - self.black_level
            y -= np.float32(self.black_level)
            np.clip(y, 0, v_max, out=y)
            y /= np.float32(v_max)
            y **= np.float32(1.0 / self.gamma)
            y *= np.float32(v_max)
            y += np.float32(self.black_level)
            np.rint(y, out=y)

    # ------------------------------------------------------------------ theory
    def _moments(self, photon_flux, exposure_time):
        flux = as_positive(photon_flux, "photon_flux", allow_zero=True)
        t = as_positive_scalar(exposure_time, "exposure_time", allow_zero=True)
        lam = np.asarray(self._mean_electrons(np.asarray(flux, np.float64), t))
        K = self.system_gain
        mu = self.black_level + K * lam
        sd = K * np.sqrt(lam + self.read_noise**2)
        if self.gamma != 1.0:
            return self._gamma_moments(mu, sd)
        lo, hi = 0.0, self.saturation_dn
        # censored Gaussian: the mass below lo sits at lo, the mass above hi at hi
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.where(sd > 0, (lo - mu) / sd, np.where(mu >= lo, -np.inf, np.inf))
            b = np.where(sd > 0, (hi - mu) / sd, np.where(mu <= hi, np.inf, -np.inf))
        Fa, Fb = ndtr(a), ndtr(b)
        fa = np.exp(-0.5 * np.where(np.isfinite(a), a, 0.0) ** 2) / math.sqrt(2 * math.pi)
        fb = np.exp(-0.5 * np.where(np.isfinite(b), b, 0.0) ** 2) / math.sqrt(2 * math.pi)
        fa = np.where(np.isfinite(a), fa, 0.0)
        fb = np.where(np.isfinite(b), fb, 0.0)
        with np.errstate(invalid="ignore"):  # inf * 0 where a pixel has no noise at all
            af = np.where(np.isfinite(a), a * fa, 0.0)
            bf = np.where(np.isfinite(b), b * fb, 0.0)
        inside = Fb - Fa
        mean = lo * Fa + hi * (1 - Fb) + mu * inside + sd * (fa - fb)
        second = lo**2 * Fa + hi**2 * (1 - Fb) + (mu**2 + sd**2) * inside + 2 * mu * sd * (fa - fb) + sd**2 * (af - bf)
        var = np.maximum(second - mean**2, 0.0)
        # rounding adds a uniform error of variance 1/12 to every unclipped pixel
        var = var + inside / 12.0
        # A fully clipped pixel has zero variance; the Gaussian tails leave
        # ~1e-200 there, which would turn its SNR into a meaningless 1e92.
        var = np.where(var < 1e-12 * (1.0 + mean**2), 0.0, var)
        return mean, var

    def _gamma_moments(self, mu, sd):
        """Mean and variance after the quantizer and gamma stage, level by level.

        The continuous pre-quantizer signal is taken as Gaussian (mean ``mu``,
        standard deviation ``sd``) and clipped at the full-well level; the
        probability of every integer DN ``k`` follows, and each level is sent
        through exactly the rounding and gamma curve that :meth:`capture`
        applies. Needed because near the black level the gamma curve is so
        steep that neighbouring DN levels land far apart.
        """
        sat = self.black_level + self.system_gain * self.full_well
        top = self.max_dn
        mu = np.asarray(mu, np.float64)
        sd = np.maximum(np.asarray(sd, np.float64), 1e-9)
        k_lo = np.clip(np.floor(np.minimum(mu, sat) - 8 * sd), 0, top)
        k_hi = np.clip(np.ceil(np.minimum(mu + 8 * sd, sat)), 0, top)
        width = int(np.max(k_hi - k_lo)) + 1 if mu.size else 1
        v_max = top - self.black_level
        mean = np.empty(mu.shape)
        var = np.empty(mu.shape)
        mu_f, sd_f, k0_f = mu.reshape(-1), sd.reshape(-1), k_lo.reshape(-1)
        mean_f, var_f = mean.reshape(-1), var.reshape(-1)
        step = max(1, (1 << 21) // width)  # bounds the (pixels, levels) work array
        for start in range(0, mu_f.size, step):
            sl = slice(start, start + step)
            k = k0_f[sl, None] + np.arange(width)
            edges = np.concatenate([k - 0.5, k[:, -1:] + 0.5], axis=1)
            F = ndtr((edges - mu_f[sl, None]) / sd_f[sl, None])
            F = np.where(edges >= sat, 1.0, F)  # nothing is brighter than the full well
            F[:, 0] = np.where(k[:, 0] <= 0, 0.0, F[:, 0])
            F[:, -1] = np.where(k[:, -1] >= top, 1.0, F[:, -1])
            p = np.diff(F, axis=1)
            u = np.clip(k - self.black_level, 0, v_max) / v_max
            g = self.black_level + np.rint(v_max * u ** (1.0 / self.gamma))
            m = np.sum(p * g, axis=1) / np.sum(p, axis=1)
            mean_f[sl] = m
            var_f[sl] = np.maximum(np.sum(p * (g - m[:, None]) ** 2, axis=1) / np.sum(p, axis=1), 0)
        return mean, var

    def expected(self, photon_flux, exposure_time):
        """Predicted mean output in DN of :meth:`capture` (App. A noise model).

        Before clipping, the output is ``black_level + K * lambda`` with
        ``lambda = photon_flux * exposure_time * fill_factor *
        quantum_efficiency + dark_current * exposure_time`` electrons and
        ``K`` = :attr:`system_gain`. Near zero and near saturation the
        clipping is included by treating the pre-clip signal as Gaussian
        (a censored normal), accurate to a fraction of a DN; quantization is
        treated as unbiased, which holds when the noise exceeds about 0.5 DN.
        With ``gamma != 1`` the same Gaussian model is summed over every
        integer DN level, each sent through the exact rounding and gamma of
        :meth:`capture` (cost grows with the noise in DN; meant for curves of
        a few thousand points rather than whole frames).

        Parameters
        ----------
        photon_flux : array_like, any shape, or float
            Photons per pixel per second, >= 0.
        exposure_time : float
            Seconds, >= 0.

        Returns
        -------
        ndarray of float64, same shape as ``photon_flux``
            Mean DN.

        Examples
        --------
        >>> s = Sensor()
        >>> round(float(s.expected(1000.0, 0.5)), 3)   # 64 + 0.2 * (315 + 0.5)
        127.1
        >>> float(s.expected(1e9, 1.0)) == s.saturation_dn
        True
        """
        return self._moments(photon_flux, exposure_time)[0]

    def variance(self, photon_flux, exposure_time):
        """Predicted temporal variance of :meth:`capture` in DN^2 (App. A noise model).

        Before clipping, ``K^2 (lambda + read_noise^2) + 1/12``: Poisson shot
        and dark noise have variance equal to their mean ``lambda`` electrons,
        read noise adds its square, the gain ``K`` scales a variance by
        ``K^2``, and rounding to integers adds a uniform error of variance
        1/12 DN^2. Clipping near zero and at saturation is included as in
        :meth:`expected`, so the variance rolls off to 0 at saturation, as a
        measured photon transfer curve does. With ``gamma != 1`` it is
        computed level by level as in :meth:`expected`; the gamma curve's steep
        start then makes dark pixels noisier in DN than bright ones.

        Parameters
        ----------
        photon_flux : array_like, any shape, or float
            Photons per pixel per second, >= 0.
        exposure_time : float
            Seconds, >= 0.

        Returns
        -------
        ndarray of float64, same shape as ``photon_flux``
            Variance in DN^2.

        Examples
        --------
        >>> s = Sensor(dark_current=0.0)
        >>> round(float(s.variance(0.0, 1.0)), 4)        # K^2 read^2 + 1/12 = 0.36 + 0.0833
        0.4433
        >>> float(s.variance(1e9, 1.0))                   # saturated: no temporal noise left
        0.0
        """
        return self._moments(photon_flux, exposure_time)[1]

    def snr(self, photon_flux, exposure_time):
        """Predicted signal-to-noise ratio: ``(expected - black_level) / sqrt(variance)``.

        This is the quantity behind the notes' Figure 9: brightening a dark
        picture with gain (ISO) scales signal and noise alike, while more
        light raises the signal faster (as ``lambda``) than the shot noise (as
        ``sqrt(lambda)``). ISO 100 at 1 s and ISO 1600 at 1/15 s give nearly the
        same mean DN, but the first collects 15 times the electrons, hence
        about ``sqrt(15)`` (3.9) times the SNR when shot noise dominates.

        Parameters
        ----------
        photon_flux : array_like, any shape, or float
            Photons per pixel per second, >= 0.
        exposure_time : float
            Seconds, >= 0.

        Returns
        -------
        ndarray of float64, same shape as ``photon_flux``
            Dimensionless SNR (``inf`` where the predicted variance is 0).

        Examples
        --------
        >>> import dataclasses
        >>> low = Sensor(iso=100)
        >>> high = dataclasses.replace(low, iso=1600)
        >>> ratio = low.snr(5000.0, 1.0) / high.snr(5000.0, 1 / 15)
        >>> round(float(ratio), 2)
        3.95
        """
        mean, var = self._moments(photon_flux, exposure_time)
        with np.errstate(divide="ignore"):
            return (mean - self.black_level) / np.sqrt(var)


@dataclass(frozen=True)
class PhotonTransferCurve:
    """Result of :func:`photon_transfer_curve` (one entry per flux level; App. A noise model).

    Attributes
    ----------
    flux_levels : (L,) ndarray
        The photon fluxes measured, photons per pixel per second.
    mean : (L,) ndarray
        Mean output of the two flat frames, DN.
    variance : (L,) ndarray
        Temporal variance, half the variance of the difference of the two
        frames (fixed-pattern effects cancel), DN^2.
    dark_mean, dark_variance : float
        The same two numbers for a pair of dark frames (no light, same exposure).
    gain : float
        Fitted system gain K, DN per electron: the slope of
        ``variance - dark_variance`` against ``mean - dark_mean``.
    in_fit : (L,) bool ndarray
        Levels used in the fit (above dark, below 70 % of saturation).

    Examples
    --------
    >>> ptc = photon_transfer_curve(Sensor(), np.linspace(0, 40000, 6), 1.0, rng=0, shape=(64, 64))
    >>> ptc.mean.shape, ptc.in_fit.dtype, bool(abs(ptc.gain / Sensor().system_gain - 1) < 0.1)
    ((6,), dtype('bool'), True)
    """

    flux_levels: np.ndarray
    mean: np.ndarray
    variance: np.ndarray
    dark_mean: float
    dark_variance: float
    gain: float
    in_fit: np.ndarray


def photon_transfer_curve(sensor, flux_levels, exposure_time, rng=None, *, shape=(256, 256)):
    """Measure the photon transfer curve and fit the system gain (EMVA 1288 method).

    For each flux level two flat frames A and B are captured; the mean is
    ``(mean(A) + mean(B)) / 2`` and the temporal variance ``var(A - B) / 2``,
    which is immune to any fixed pattern. A dark pair (zero flux, same
    exposure) gives the offset. For the linear part of the sensor, the App. A
    noise model gives ``variance - dark_variance = K (mean - dark_mean)``:
    each electron adds ``K`` DN to the mean and ``K^2`` DN^2 to the variance
    (Poisson: variance equals mean). The slope ``K`` is fitted by least
    squares through the origin over the levels between dark and 70 % of the
    saturation point (the level of largest variance), as EMVA 1288 does.
    Above saturation the variance collapses.

    Parameters
    ----------
    sensor : Sensor
        The sensor to measure (its ``gamma`` must be 1: the method assumes a
        linear output).
    flux_levels : (L,) array_like
        Photon fluxes, photons per pixel per second, >= 0.
    exposure_time : float
        Seconds, > 0.
    rng : numpy.random.Generator, int or None
        Source of randomness.
    shape : tuple of int, optional
        Size of each flat frame (default 256 x 256: the fitted gain then has a
        relative standard error of a few tenths of a percent).

    Returns
    -------
    PhotonTransferCurve

    References
    ----------
    EMVA Standard 1288, "Standard for Characterization of Image Sensors and
    Cameras", Release 4.0 (2021), European Machine Vision Association.

    Examples
    --------
    >>> s = Sensor()
    >>> ptc = photon_transfer_curve(s, np.linspace(0, 60000, 16), 1.0, rng=1)
    >>> abs(ptc.gain / s.system_gain - 1) < 0.03
    True
    >>> bool(ptc.variance[-1] < 0.1 * ptc.variance.max())   # roll-off at saturation
    True
    """
    if not isinstance(sensor, Sensor):
        raise ValueError(f"sensor must be a camcourse.sensor.Sensor, got {type(sensor).__name__}")
    if sensor.gamma != 1.0:
        raise ValueError(f"sensor.gamma must be 1 for a photon transfer curve (linear output), got {sensor.gamma:g}")
    levels = as_float_array(flux_levels, "flux_levels", ndim=1)
    as_positive(levels, "flux_levels", allow_zero=True)
    if levels.size < 2:
        raise ValueError(f"flux_levels must hold at least 2 levels for a fit, got {levels.size}")
    t = as_positive_scalar(exposure_time, "exposure_time")
    if not isinstance(shape, (tuple, list)) or len(shape) < 1:
        raise ValueError(f"shape must be a tuple of integers >= 1 (the flat-frame size), got {shape!r}")
    shape = tuple(as_int_at_least(n, 1, f"shape[{i}]") for i, n in enumerate(shape))
    gen = as_rng(rng)

    all_levels = np.concatenate([[0.0], levels])
    frames = sensor.capture(
        all_levels.reshape(-1, *(1,) * (len(shape) + 1)), t, gen, shape=(len(all_levels), 2) + shape
    )
    frames = frames.astype(np.float64).reshape(len(all_levels), 2, -1)
    mean = frames.mean(axis=(1, 2))
    diff = frames[:, 0] - frames[:, 1]
    variance = diff.var(axis=1) / 2.0
    dark_mean, dark_variance = float(mean[0]), float(variance[0])
    mean, variance = mean[1:], variance[1:]

    x = mean - dark_mean
    y = variance - dark_variance
    saturation = x[np.argmax(variance)]
    in_fit = (levels > 0) & (x > 0) & (x <= 0.7 * saturation)
    if np.count_nonzero(in_fit) < 2:
        raise ValueError(
            "flux_levels must include at least 2 levels between dark and 70 % of "
            f"saturation, got {np.count_nonzero(in_fit)} (levels {levels.tolist()})"
        )
    gain = float(np.dot(x[in_fit], y[in_fit]) / np.dot(x[in_fit], x[in_fit]))
    return PhotonTransferCurve(
        flux_levels=levels,
        mean=mean,
        variance=variance,
        dark_mean=dark_mean,
        dark_variance=dark_variance,
        gain=gain,
        in_fit=in_fit,
    )


def integrate_pixels(irradiance, fill_factor, oversample):
    """Integrate a finely sampled irradiance over each pixel's sensitive area (Figure 10).

    The integrator and sampler boxes of the notes' sensor model: each pixel
    of the output covers ``oversample x oversample`` input samples, and only
    a centred square of side ``sqrt(fill_factor)`` pixel pitches is
    sensitive. The result is the mean irradiance over that square (samples
    cut by its edge count with the fraction of their area inside), recorded
    at the pixel centre. Light falling on the pixel's circuitry is not seen,
    so a small fill factor lets fine detail alias rather than blur. The
    magnitude lost to the fill factor is applied separately by
    :meth:`Sensor.capture`, which multiplies the flux by ``fill_factor``.

    Parameters
    ----------
    irradiance : (H * oversample, W * oversample) or (H * oversample, W * oversample, C) array_like
        Irradiance on a grid ``oversample`` times finer than the pixels.
    fill_factor : float
        Sensitive fraction of the pixel area, in (0, 1].
    oversample : int
        Samples per pixel along each axis, >= 1.

    Returns
    -------
    (H, W) or (H, W, C) ndarray
        Mean irradiance over each pixel's sensitive area.

    Examples
    --------
    >>> E = np.zeros((4, 4)); E[0, 0] = 1.0           # light on one corner of the pixel
    >>> integrate_pixels(E, 1.0, 4)                    # full fill factor: seen, averaged
    array([[0.0625]])
    >>> integrate_pixels(E, 0.25, 4)                   # sensitive centre only: missed
    array([[0.]])
    """
    ff = as_scalar_in_range(fill_factor, "fill_factor", 0.0, 1.0, lo_open=True)
    o = as_int_in_range(oversample, "oversample", 1, 1 << 16)
    E = as_float_array(irradiance, "irradiance")
    if E.ndim not in (2, 3):
        raise ValueError(f"irradiance must have shape (H*oversample, W*oversample[, C]), got {E.shape}")
    Hs, Ws = E.shape[:2]
    if Hs % o or Ws % o or Hs == 0 or Ws == 0:
        raise ValueError(f"irradiance must have non-empty sides divisible by oversample={o}, got shape {E.shape}")
    # per-axis weights: overlap of each sample [u, u+1) with the sensitive interval
    side = math.sqrt(ff) * o
    lo, hi = (o - side) / 2.0, (o + side) / 2.0
    u = np.arange(o)
    w = np.clip(np.minimum(u + 1, hi) - np.maximum(u, lo), 0.0, None)
    w /= w.sum()
    blocks = E.reshape(Hs // o, o, Ws // o, o, *E.shape[2:])
    return np.einsum("hiwj...,i,j->hw...", blocks, w, w, optimize=True)
