"""Exercise 05, sensor and colour (App. A): gamma, pixel noise, photon transfer, exposure for an SNR, the Bayer mosaic.

The noise question is judged statistically against the exact distribution of
the pixel value under the library's model (:meth:`camcourse.sensor.Sensor.capture`
with quantum efficiency and fill factor 1, black level 0, ISO at its base):
photo-electrons and dark current arrive as a Poisson count, Gaussian read
noise is added in electrons, the amplifier multiplies by ``gain``, the output
saturates at ``gain * full_well`` (after the read noise, so a saturated pixel
has no noise left), and the converter rounds and clips at 0. A sample passes
when its values are whole numbers in the model's range, its mean and variance
lie within six standard errors of the model's, and its distribution function
is within a Kolmogorov-Smirnov distance ``2 / sqrt(n)`` of the model's (which
rejects a Gaussian shot noise at low counts, or any two-valued array). Three
further cases repeat one setting with a seed, the same seed and another one:
the first two must give identical values, the third different ones (the
comparator pairs them through a tag in their labels, fresh for every draw of
the cases).

Demosaicing is compared on the interior pixels only: how the image border is
filled is a free choice the exercise does not grade. The references are
:func:`camcourse.sensor.gamma_correct` (after the clipping the exercise asks
for) and :func:`camcourse.color.demosaic_bilinear`; the noise reference is the
model's closed form, written here.
"""

from __future__ import annotations

import collections
import hashlib
import itertools
import re
import secrets
import threading

import numpy as np

from ..compare import Case, close_message, compare_close
from ..registry import Question, WrittenQuestion, choice_question, library_reference, register_exercise

EXERCISE = "05-sensor-colour"
SHEET = register_exercise(EXERCISE, "Sensor and colour: gamma, noise, demosaicing")


def gamma_reference(v, gamma, v_max):
    """:func:`camcourse.sensor.gamma_correct` after clipping to ``[0, v_max]``: the exercise saturates."""
    from camcourse.sensor import gamma_correct

    return gamma_correct(np.clip(np.asarray(v, dtype=float), 0.0, v_max), gamma, v_max)


def _gamma_cases(rng, hidden):
    cases = [
        Case((np.array([0.0, 0.25, 1.0]), 2.2, 1.0), "0, a quarter and full scale, gamma 2.2"),
        Case((np.linspace(0, 255, 6), 1.6, 255.0), "8-bit range, gamma 1.6 (Figure 8)"),
        Case((np.array([0.5, 1.2, 3.0]), 2.0, 1.0), "values above v_max saturate"),
    ]
    if hidden:
        cases.append(Case((rng.uniform(0, 4095, size=(3, 4)), 2.4, 4095.0), "a 3 x 4 image, 12-bit"))
        cases.append(Case((np.array([1e-12, 4095.0, 5000.0]), 3.0, 4095.0), "tiny value and saturation"))
        for _ in range(4):
            vmax = float(rng.uniform(1, 1000))
            g = float(rng.uniform(1.5, 3.0))
            cases.append(
                Case(
                    (rng.uniform(0, 1.1 * vmax, size=int(rng.integers(1, 20))), g, vmax),
                    f"v_max = {vmax:.4g}, gamma = {g:.3g}",
                )
            )
    return cases


def _compare_gamma(expected, got, case):
    msg = close_message(expected[0], got[0], 1e-9, 1e-12, "v_out")
    v, gamma, v_max = case.args
    if msg and got[0].shape == expected[0].shape:
        wrong = v_max * (np.clip(v, 0, v_max) / v_max) ** gamma
        if np.allclose(got[0], wrong, rtol=1e-9, atol=1e-12):
            return msg + "; that is the exponent gamma, the correction uses 1 / gamma"
    return msg


SHEET.add(
    Question(
        id="gamma_correct",
        exercise=EXERCISE,
        points=1,
        signature="gamma_correct(v, gamma, v_max) -> v_out, same shape as v",
        reference=gamma_reference,
        generate=_gamma_cases,
        compare=_compare_gamma,
        lecture="10",
        hint="the exponent is 1 / gamma (the inverse of the display's gamma), after clipping to [0, v_max]",
    )
)


def _pixel_pmf(lam, read_noise, gain, full_well):
    """Exact distribution of the exercise's DN value: ``(lo, pmf)``, ``pmf[j] = P(DN = lo + j)``.

    DN = clip(rint(min(gain (P + read_noise Z), gain full_well)), 0, None) with P Poisson(lam)
    and Z standard normal: the chain of :meth:`camcourse.sensor.Sensor.capture` with quantum
    efficiency and fill factor 1 and black level 0. ``P(DN <= m) = P(gain (P + r Z) < m + 1/2)``
    below the saturation level, a Poisson mixture of normal distribution functions.
    """
    from scipy.special import ndtr
    from scipy.stats import poisson

    top = int(np.rint(gain * full_well))  # every saturated pixel reads this
    sd = np.sqrt(lam + read_noise**2) + 1.0
    lo = max(0, int(np.floor(gain * (lam - 12 * sd))) - 2)
    if lo >= top:
        return top, np.ones(1)
    hi = min(top, int(np.ceil(gain * (lam + 12 * sd))) + 2)
    m = np.arange(lo, hi)  # below saturation: F(m) from the mixture
    k = np.arange(max(0, int(np.floor(lam - 12 * sd))), int(np.ceil(lam + 12 * sd)) + 1)
    pk = poisson.pmf(k, lam) if lam > 0 else (k == 0).astype(float)
    c = (m + 0.5) / gain
    if read_noise > 0:
        F = np.concatenate([ndtr((c[i : i + 512, None] - k[None, :]) / read_noise) @ pk for i in range(0, len(c), 512)])
    else:
        F = poisson.cdf(np.ceil(c) - 1, lam) if lam > 0 else np.ones(len(c))
    F = np.append(F, 1.0) if hi == top else F  # the saturated value takes the rest
    return lo, np.diff(np.concatenate([[0.0], np.minimum(F, 1.0)]))


def _pixel_moments(lo, pmf):
    values = lo + np.arange(len(pmf))
    mean = float(pmf @ values)
    var = float(pmf @ (values - mean) ** 2)
    kappa4 = float(pmf @ (values - mean) ** 4) - 3 * var**2
    return mean, var, kappa4


def noise_reference(flux, exposure_time, dark_current, read_noise, gain, full_well, n, seed):
    """Mean, variance and fourth cumulant of the model's pixel value, and ``n``: ``[mean, var, kappa4, n]``."""
    lam = (flux + dark_current) * exposure_time
    mean, var, kappa4 = _pixel_moments(*_pixel_pmf(lam, read_noise, gain, full_well))
    return np.array([mean, var, kappa4, float(n)])


# Draws seen in the seed-test cases: {nonce: {role: digest}}. Each submission's hidden cases carry
# their own random nonce, so entries of different submissions (or threads) never meet.
_SEED_TESTS: collections.OrderedDict[str, dict] = collections.OrderedDict()
_SEED_LOCK = threading.Lock()
_SEED_COUNTER = itertools.count()
_SEED_LABEL = re.compile(r"seed test #([0-9a-f]+):([abc])")


def _seed_test(case, g):
    """Same seed, same values; another seed, other values (``None`` if consistent so far)."""
    m = _SEED_LABEL.search(case.label)
    if not m:
        return None
    nonce, role = m.groups()
    digest = hashlib.sha256(np.ascontiguousarray(g).tobytes()).hexdigest()
    with _SEED_LOCK:
        seen = _SEED_TESTS.setdefault(nonce, {})
        seen[role] = digest
        while len(_SEED_TESTS) > 4096:
            _SEED_TESTS.popitem(last=False)
        seen = dict(seen)
    if role in "ab" and {"a", "b"} <= set(seen) and seen["a"] != seen["b"]:
        return (
            "two calls with the same seed gave different values: make the generator inside the "
            "function from `seed`, rng = np.random.default_rng(seed), and draw only from it"
        )
    if role in "ac" and {"a", "c"} <= set(seen) and seen["a"] == seen["c"]:
        return (
            "two different seeds gave exactly the same values: draw from "
            "np.random.default_rng(seed), not from a fixed seed"
        )
    return None


def _compare_noise(expected, got, case):
    msg = _compare_noise_distribution(expected, got, case)
    return msg if msg is not None else _seed_test(case, got[0])


def _compare_noise_distribution(expected, got, case):
    mean, var, kappa4, n = expected[0]
    n = int(n)
    flux, exposure_time, dark_current, read_noise, gain, full_well = case.args[:6]
    lo, pmf = _pixel_pmf((flux + dark_current) * exposure_time, read_noise, gain, full_well)
    g = got[0]
    if g.shape != (n,):
        return f"the samples must have shape ({n},), got {g.shape}"
    if not np.all(np.isfinite(g)):
        return "the samples contain NaN or inf"
    if not np.all(g == np.round(g)):
        return (
            "the values are not whole numbers: the converter rounds to integer DN "
            "(np.rint) after the gain and the saturation"
        )
    top = lo + len(pmf) - 1
    if var == 0.0 and not np.all(g == lo):
        return (
            f"every value must be {lo:g}: a saturated pixel has no noise left, since "
            f"saturation clips the output AFTER the read noise is added (your sample variance "
            f"is {float(g.var()):.4g})"
        )
    if g.min() < lo or g.max() > top:
        bad = g.min() if g.min() < lo else g.max()
        return (
            f"a value of {bad:g} is impossible under the model (it lies between {lo} and "
            f"{top}); is the value clipped at 0 and at gain * full_well?"
        )
    if var == 0.0:
        return None
    m = float(g.mean())
    v = float(g.var(ddof=1))
    se_mean = np.sqrt(var / n)
    se_var = np.sqrt(max(kappa4 + 2 * var**2, 0.0) / n)
    if abs(m - mean) > 6 * se_mean:
        return (
            f"the sample mean is {m:.6g}, the model predicts {mean:.6g} "
            f"(allowed: +-{6 * se_mean:.3g}); check the Poisson rate (flux + dark current) "
            "times the exposure time, the gain and the full-well clipping"
        )
    if abs(v - var) > 6 * se_var:
        return (
            f"the sample variance is {v:.6g}, the model predicts {var:.6g} "
            f"(allowed: +-{6 * se_var:.3g}); is the read noise added in electrons, "
            "before the gain, and is the shot noise Poisson?"
        )
    # The whole distribution, not only two moments: a Kolmogorov-Smirnov distance on the
    # integer grid (conservative for a discrete law) rejects a two-valued or Gaussian sample.
    counts = np.bincount((g - lo).astype(np.int64), minlength=len(pmf))
    dist = float(np.max(np.abs(np.cumsum(counts) / n - np.cumsum(pmf))))
    if dist > 2.0 / np.sqrt(n):
        return (
            f"the values do not follow the model's distribution (largest gap between the "
            f"sample's and the model's distribution functions {dist:.3g}, allowed "
            f"{2.0 / np.sqrt(n):.3g}): draw the electron count from a Poisson law "
            "(rng.poisson), not a normal one, and add Gaussian read noise to it"
        )
    return None


def _noise_cases(rng, hidden):
    n = 20000
    cases = [
        Case((1000.0, 0.1, 50.0, 5.0, 0.5, 20000.0, n, 1), "105 electrons, moderate read noise"),
        Case((2.0, 1.0, 0.5, 0.0, 1.0, 20000.0, n, 2), "2.5 electrons, no read noise: pure shot noise"),
        Case((0.5, 1.0, 0.2, 0.3, 1.0, 20000.0, n, 5), "0.7 electrons, little read noise: counts show"),
        Case((1e6, 1.0, 10.0, 3.0, 2.0, 5000.0, n, 3), "saturated: far above the full well"),
    ]
    if hidden:
        cases.append(Case((0.0, 1.0, 0.0, 2.5, 1.5, 1000.0, n, 4), "darkness: read noise only, clipped at 0"))
        cases.append(Case((980.0, 1.0, 0.0, 4.0, 1.0, 1000.0, n, 6), "just below the full well: partly clipped"))
        cases.append(Case((1.2, 1.0, 0.0, 0.0, 1.0, 100.0, n, 7), "1.2 electrons, no read noise"))
        for i in range(4):
            flux = float(rng.uniform(10, 3000))
            t = float(rng.uniform(0.01, 1.0))
            dark = float(rng.uniform(0, 50))
            cases.append(
                Case(
                    (
                        flux,
                        t,
                        dark,
                        float(rng.uniform(0.5, 10)),
                        float(rng.uniform(0.1, 4)),
                        float(10 * (flux + dark) * t + 1000),
                        n,
                        int(rng.integers(1, 2**31)),
                    ),
                    f"random settings {i + 1}",
                )
            )
    # The seed test: the first case's settings again, with its seed and with another one.
    # A fresh tag per call (not per seed): a student who fixes the function and checks again, or
    # a re-grade with the same seed, must not meet the draws of an earlier run.
    nonce = f"{next(_SEED_COUNTER):x}{secrets.token_hex(6)}"
    s1, s2 = (int(x) for x in rng.choice(2**31, size=2, replace=False) + 1)
    base = cases[0].args[:7]
    cases += [
        Case(base + (s1,), f"105 electrons, seed {s1} (seed test #{nonce}:a)"),
        Case(base + (s1,), f"the same with the same seed {s1}: the same values (seed test #{nonce}:b)"),
        Case(base + (s2,), f"the same with seed {s2}: other values (seed test #{nonce}:c)"),
    ]
    return cases


SHEET.add(
    Question(
        id="simulate_pixel",
        exercise=EXERCISE,
        points=2,
        signature=(
            "simulate_pixel(flux, exposure_time, dark_current, read_noise, gain, full_well, n, seed) "
            "-> (n,) pixel values"
        ),
        reference=noise_reference,
        generate=_noise_cases,
        compare=_compare_noise,
        lecture="10",
        hint="Poisson electrons, plus Gaussian read noise, times the gain, THEN clip at gain * full_well "
        "(a saturated pixel has no noise left), round, clip at 0",
    )
)


# --- the photon transfer curve and exposure for an SNR (lecture 10) ------------------


def ptc_reference(mean, variance):
    """Least-squares line ``variance = K mean + b`` of a photon transfer curve: ``(K, sqrt(b) / K)``."""
    K, b = np.polyfit(np.asarray(mean, float), np.asarray(variance, float), 1)
    return K, np.sqrt(max(b, 0.0)) / K


def _ptc_cases(rng, hidden):
    cases = []
    for i in range(6 if hidden else 2):
        K = float(rng.uniform(0.1, 4.0))
        r = float(rng.uniform(2.0, 15.0))
        while True:  # redraw the (rare) noisy curves whose fitted intercept is not positive
            m = np.sort(rng.uniform(5, 3000, size=int(rng.integers(6, 25)))) * K
            v = (K * m + K**2 * r**2) * (1 + rng.normal(scale=0.005, size=len(m)))
            if np.polyfit(m, v, 1)[1] > 0.25 * K**2 * r**2:
                break
        cases.append(Case((m, v), f"K = {K:.3g} DN/e-, read noise {r:.3g} e-, {len(m)} flat fields"))
    return cases


def _compare_ptc(expected, got, case):
    msg = compare_close(rtol=1e-6, atol=1e-9, names=("gain", "read_noise"))(expected, got, case)
    if msg and got[0].shape == ():
        K = float(expected[0])
        gK = float(got[0])
        m, v = case.args
        if np.isclose(gK * K, 1.0, rtol=1e-3):
            return msg + "; that is 1 / K: fit the variance against the mean, not the mean against the variance"
        if np.isclose(gK, float(np.mean(v / m)), rtol=1e-6) or np.isclose(gK, float(m @ v / (m @ m)), rtol=1e-6):
            return msg + (
                "; the read noise adds a constant K^2 r^2 to every variance: fit a line "
                "with an intercept, the gain is its slope"
            )
        if np.isclose(float(got[1]), float(expected[1]) * K, rtol=1e-6):
            return msg + "; sqrt(intercept) is the read noise in DN: divide by K for electrons"
    return msg


SHEET.add(
    Question(
        id="ptc_gain",
        exercise=EXERCISE,
        points=2,
        signature="ptc_gain(mean, variance) -> (gain, read_noise), mean and variance (M,) in DN, DN^2",
        reference=ptc_reference,
        generate=_ptc_cases,
        compare=_compare_ptc,
        lecture="10",
        n_outputs=2,
        output_names=("gain", "read_noise"),
    )
)


def exposure_reference(snr, flux, dark_current, read_noise):
    """Shortest exposure time with ``flux t / sqrt((flux + dark) t + read_noise^2) = snr``."""
    a, b, c = flux**2, snr**2 * (flux + dark_current), snr**2 * read_noise**2
    return (b + np.sqrt(b * b + 4 * a * c)) / (2 * a)


def _exposure_cases(rng, hidden):
    cases = [
        Case((10.0, 1000.0, 0.0, 0.0), "SNR 10, no dark current, no read noise: 100 electrons"),
        Case((20.0, 500.0, 5.0, 8.0), "SNR 20 with read noise and dark current"),
    ]
    if hidden:
        cases.append(Case((3.0, 20.0, 1.0, 12.0), "dim light: read noise dominates"))
        cases.append(Case((100.0, 1e5, 10.0, 3.0), "bright light: shot noise dominates"))
        for _ in range(5):
            args = (
                float(rng.uniform(2, 80)),
                float(rng.uniform(5, 5000)),
                float(rng.uniform(0, 50)),
                float(rng.uniform(0, 15)),
            )
            cases.append(
                Case(args, "SNR {:.3g}, flux {:.4g} e-/s, dark {:.3g} e-/s, read noise {:.3g} e-".format(*args))
            )
    return cases


def _compare_exposure(expected, got, case):
    msg = close_message(expected[0], got[0], 1e-9, 0.0, "t")
    snr, F, D, r = case.args
    if msg and got[0].shape == ():
        t = float(got[0])
        if r > 0 and np.isclose(t, snr**2 * (F + D) / F**2, rtol=1e-6):
            return msg + "; the read noise is missing: the noise is sqrt((flux + dark) t + read_noise^2)"
        if np.isclose(t, exposure_reference(snr, F + D, 0.0, r), rtol=1e-6) and D > 0:
            return msg + "; dark electrons add noise but no signal: the signal is flux t only"
    return msg


SHEET.add(
    Question(
        id="exposure_for_snr",
        exercise=EXERCISE,
        points=2,
        signature="exposure_for_snr(snr, flux, dark_current, read_noise) -> t in seconds",
        reference=exposure_reference,
        generate=_exposure_cases,
        compare=_compare_exposure,
        lecture="10",
        hint="square both sides: a quadratic in t; take its positive root",
    )
)

SHEET.add(
    choice_question(
        "mc_iso",
        EXERCISE,
        1,
        answer=2,
        n_choices=4,
        lecture="10",
        hint="the gain multiplies signal and noise alike; only more electrons raise the SNR",
    )
)


_PATTERNS = ("RGGB", "BGGR", "GRBG", "GBRG")


def bayer_channels(pattern, shape):
    """Channel index (0 R, 1 G, 2 B) of every pixel of a Bayer mosaic, as ``bayer_masks`` would give."""
    idx = {"R": 0, "G": 1, "B": 2}
    tile = np.array([[idx[pattern[0]], idx[pattern[1]]], [idx[pattern[2]], idx[pattern[3]]]])
    rows, cols = np.indices(shape)
    return tile[rows % 2, cols % 2]


def _compare_demosaic(expected, got, case):
    exp, g = expected[0], got[0]
    if g.shape != exp.shape:
        if g.ndim == 3 and g.shape == (3,) + exp.shape[:2]:
            return f"the channels must be on the LAST axis: expected {exp.shape}, got {g.shape}"
        return f"the result must have shape {exp.shape} (H, W, 3), got {g.shape}"
    inner = (slice(1, -1), slice(1, -1))
    msg = close_message(exp[inner], g[inner], 1e-9, 1e-9, "the interior of the image")
    if msg is None:
        return None
    ch = bayer_channels(case.args[1], exp.shape[:2])
    kept = np.take_along_axis(g, ch[..., None], axis=2)[..., 0]
    if not np.allclose(kept, case.args[0]):
        return (
            msg + "; also, the measured samples were changed: at a pixel the mosaic "
            "measured, keep the measured value (check the pattern's layout)"
        )
    return msg


def _demosaic_cases(rng, hidden):
    cases = [
        Case((np.arange(36, dtype=float).reshape(6, 6), "RGGB"), "a 6 x 6 ramp, RGGB"),
        Case((rng.uniform(0, 1, size=(4, 6)), "GRBG"), "random 4 x 6, GRBG"),
    ]
    if hidden:
        cases.append(Case((np.full((6, 8), 1.0), "BGGR"), "a saturated (constant 1) image, BGGR"))
        for p in _PATTERNS:
            h, w = 2 * rng.integers(2, 6, size=2)
            cases.append(Case((rng.uniform(0, 255, size=(int(h), int(w))), p), f"random {h} x {w}, {p}"))
    return cases


SHEET.add(
    Question(
        id="demosaic_bilinear",
        exercise=EXERCISE,
        points=3,
        signature="demosaic_bilinear(raw, pattern) -> rgb, raw (H, W), rgb (H, W, 3)",
        reference=library_reference("color", "demosaic_bilinear"),
        generate=_demosaic_cases,
        compare=_compare_demosaic,
        forbidden=("camcourse", "cv2", "colour_demosaicing"),
        lecture="11",
    )
)


# --- building the mosaic (lecture 11) ------------------------------------------------


def _mosaic_cases(rng, hidden):
    cases = [
        Case(
            (np.stack([np.full((2, 4), 1.0), np.full((2, 4), 2.0), np.full((2, 4), 3.0)], axis=-1), "RGGB"),
            "constant channels R = 1, G = 2, B = 3, RGGB",
        ),
        Case((rng.uniform(0, 1, size=(4, 6, 3)), "GRBG"), "random 4 x 6, GRBG"),
    ]
    if hidden:
        for p in _PATTERNS:
            h, w = rng.integers(1, 5, size=2) * 2
            cases.append(Case((rng.uniform(0, 255, size=(int(h), int(w), 3)), p), f"random {h} x {w}, {p}"))
        cases.append(Case((rng.uniform(0, 1, size=(2, 6, 3)), "GBRG"), "a 2 x 6 strip, GBRG"))
    return cases


def _compare_mosaic(expected, got, case):
    msg = close_message(expected[0], got[0], 0.0, 0.0, "raw")
    rgb, pattern = case.args
    if msg and got[0].shape == expected[0].shape:
        from camcourse.color import bayer_mosaic

        swapped = pattern[0] + pattern[2] + pattern[1] + pattern[3]
        if np.array_equal(got[0], bayer_mosaic(rgb, swapped)):
            return msg + (
                "; you read the pattern column by column: it names the tile ROW by row, "
                "raw[0, 1] (row 0, column 1) is its second letter"
            )
        if np.array_equal(got[0], bayer_mosaic(rgb[..., ::-1], pattern)):
            return msg + "; the channels are in the order R, G, B (index 0 is red), not B, G, R"
    return msg


SHEET.add(
    Question(
        id="bayer_mosaic",
        exercise=EXERCISE,
        points=1,
        signature="bayer_mosaic(rgb, pattern) -> raw, rgb (H, W, 3), raw (H, W)",
        reference=library_reference("color", "bayer_mosaic"),
        generate=_mosaic_cases,
        compare=_compare_mosaic,
        lecture="11",
    )
)

SHEET.add(
    choice_question(
        "mc_demosaic_gamma",
        EXERCISE,
        1,
        answer=1,
        n_choices=4,
        lecture="11",
        hint="interpolation averages light; a gamma-encoded value is not proportional to light",
    )
)
SHEET.add_written(
    WrittenQuestion(
        "w_demosaic",
        EXERCISE,
        2,
        lecture="11",
        prompt="The artefacts of bilinear demosaicing at edges, and what a 3-sensor camera avoids",
    )
)
SHEET.add_written(
    WrittenQuestion(
        "w_saturation",
        EXERCISE,
        2,
        lecture="10",
        prompt="Why a saturated pixel has no noise left, and what clipping before the read noise would predict",
    )
)

SHEET.set_order(
    [
        "gamma_correct",
        "simulate_pixel",
        "ptc_gain",
        "exposure_for_snr",
        "mc_iso",
        "bayer_mosaic",
        "demosaic_bilinear",
        "mc_demosaic_gamma",
    ]
)
