"""Colour sensors: 3-sensor cameras versus the Bayer mosaic, and demosaicing (Appendix A, "Color Sensors", Figure 11).

A photodetector reports brightness, not colour. A 3-sensor camera splits the
light with a prism onto three sensors, one per band, so every pixel gets red,
green and blue. A Bayer camera instead puts one colour filter on each pixel of
a single sensor, in a repeating 2 x 2 tile with two greens (half the pixels),
one red and one blue; the two missing colours of every pixel must then be
interpolated from neighbours (*demosaicing*). This module provides:

- :func:`bayer_masks`, :func:`bayer_mosaic`: the filter layout and the raw mosaic.
- :func:`demosaic_bilinear`: the interpolation the notes describe, each
  missing colour the mean of its nearest neighbours of that colour.
- :func:`demosaic_malvar`: Malvar, He and Cutler's (2004) gradient-corrected
  linear interpolation, beyond the notes, to show what a better interpolator buys.
- :func:`three_sensor_capture`, :func:`bayer_capture`: one scene through both
  kinds of camera with the same :class:`camcourse.sensor.Sensor`.
- :func:`psnr`: the peak signal-to-noise ratio used to compare them.

Patterns are named by the colours of the top-left 2 x 2 tile read row by row:
``"RGGB"`` has red at pixel (row 0, column 0), green at (0, 1) and (1, 0), blue
at (1, 1); ``"BGGR"``, ``"GRBG"`` and ``"GBRG"`` are the other three. Images
are indexed ``[row, column, channel]`` with channels in R, G, B order
(``docs/conventions.md``).
"""

from __future__ import annotations

import numpy as np

from ._validate import as_float_array, as_int_in_range, as_positive, as_positive_scalar
from .sensor import Sensor

__all__ = [
    "PATTERNS",
    "bayer_masks",
    "bayer_mosaic",
    "demosaic_bilinear",
    "demosaic_malvar",
    "three_sensor_capture",
    "bayer_capture",
    "psnr",
]

PATTERNS = ("RGGB", "BGGR", "GRBG", "GBRG")
_CHANNEL = {"R": 0, "G": 1, "B": 2}
# Output rows per strip in the demosaicers (even, so every strip starts on the
# same tile phase); a strip of a 4000-wide float32 frame and its temporaries
# stay in cache.
_STRIP_ROWS = 32


def _check_pattern(pattern) -> str:
    if not isinstance(pattern, str) or pattern.upper() not in PATTERNS:
        raise ValueError(f"pattern must be one of {', '.join(PATTERNS)}, got {pattern!r}")
    return pattern.upper()


def _phases(pattern):
    """Tile positions (dy, dx) of R, B, the green in red rows and the green in blue rows."""
    pattern = _check_pattern(pattern)
    where = {}
    for k, ch in enumerate(pattern):
        where.setdefault(ch, []).append((k // 2, k % 2))
    ((ry, rx),) = where["R"]
    return (ry, rx), (1 - ry, 1 - rx), (ry, 1 - rx), (1 - ry, rx)


def _check_shape(shape):
    try:
        shape = tuple(shape)
    except TypeError:
        shape = (shape,)
    if len(shape) != 2:
        raise ValueError(f"shape must be (H, W), got {shape!r}")
    return tuple(as_int_in_range(n, "shape", 0, 1 << 31) for n in shape)


def bayer_masks(shape, pattern="RGGB"):
    """Where each colour filter sits on a Bayer sensor (App. A, Figure 11 (b)).

    Parameters
    ----------
    shape : (H, W) tuple of int
        Size of the sensor (odd sizes are fine: the tile is cut at the edge).
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
        Colours of the top-left 2 x 2 tile, row by row.

    Returns
    -------
    (H, W, 3) bool ndarray
        ``masks[..., c]`` is True where the filter passes channel ``c``
        (0 = R, 1 = G, 2 = B); exactly one channel per pixel.

    Examples
    --------
    >>> m = bayer_masks((2, 4), "RGGB")
    >>> m[..., 0].astype(int)        # red: even rows, even columns
    array([[1, 0, 1, 0],
           [0, 0, 0, 0]])
    >>> m.sum(axis=(0, 1)).tolist()  # half the pixels green, a quarter each red and blue
    [2, 4, 2]
    """
    H, W = _check_shape(shape)
    pattern = _check_pattern(pattern)
    masks = np.zeros((H, W, 3), dtype=bool)
    for k, ch in enumerate(pattern):
        masks[k // 2 :: 2, k % 2 :: 2, _CHANNEL[ch]] = True
    return masks


def bayer_mosaic(rgb, pattern="RGGB"):
    """The raw image a Bayer sensor records from a full-colour image (App. A, Figure 11 (b)).

    Each pixel keeps only the channel its filter passes.

    Parameters
    ----------
    rgb : (H, W, 3) array_like
        Full-colour image (or per-channel photon fluxes).
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
        The filter layout.

    Returns
    -------
    (H, W) ndarray
        The mosaic, in the floating dtype of ``rgb`` (integers become float64).

    Examples
    --------
    >>> rgb = np.zeros((2, 2, 3)); rgb[..., 0] = 1; rgb[..., 1] = 2; rgb[..., 2] = 3
    >>> bayer_mosaic(rgb, "GRBG")
    array([[2., 1.],
           [3., 2.]])
    """
    rgb = as_float_array(rgb, "rgb")
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must have shape (H, W, 3), got {rgb.shape}")
    pattern = _check_pattern(pattern)
    raw = np.empty(rgb.shape[:2], dtype=rgb.dtype)
    for k, ch in enumerate(pattern):
        raw[k // 2 :: 2, k % 2 :: 2] = rgb[k // 2 :: 2, k % 2 :: 2, _CHANNEL[ch]]
    return raw


def _check_raw(raw):
    raw = as_float_array(raw, "raw")
    if raw.ndim != 2:
        raise ValueError(
            f"raw must be a 2-D Bayer mosaic of shape (H, W), got shape {raw.shape}"
            + (" (a colour image? use bayer_mosaic first)" if raw.ndim == 3 else "")
        )
    if min(raw.shape) < 2:
        raise ValueError(f"raw must be at least 2 x 2 (one Bayer tile), got shape {raw.shape}")
    if raw.dtype == np.float16:
        raw = raw.astype(np.float32)
    return raw


def _demosaic(raw, pattern, radius, interpolate_site):
    """Shared driver: pad by mirror reflection, then fill strips of rows tile phase by tile phase.

    The border is extended by whole-sample mirror reflection (``d c b | a b c
    d``), which keeps the Bayer phase: the reflected neighbour of a red
    pixel is a red pixel, so border pixels are interpolated from genuine
    neighbours of the right colour.
    """
    raw = _check_raw(raw)
    phases = _phases(pattern)
    H, W = raw.shape
    r = radius
    padded = np.pad(raw, r, mode="reflect")
    out = np.empty((H, W, 3), dtype=raw.dtype)
    for y0 in range(0, H, _STRIP_ROWS):
        h = min(_STRIP_ROWS, H - y0)
        P = padded[y0 : y0 + h + 2 * r]
        # Split the strip into its four tile phases once, so that every later
        # operation reads contiguous rows instead of every other sample.
        Q = [[np.ascontiguousarray(P[a::2, b::2]) for b in (0, 1)] for a in (0, 1)]
        o = out[y0 : y0 + h]
        for site, (dy, dx) in zip(("R", "B", "Gr", "Gb"), phases):
            rows, cols = (h - dy + 1) // 2, (W - dx + 1) // 2
            if rows <= 0 or cols <= 0:
                continue

            def nb(oy, ox, dy=dy, dx=dx, rows=rows, cols=cols):
                # the neighbour at offset (oy, ox) of every pixel of this phase
                Y, X = dy + oy + r, dx + ox + r
                return Q[Y % 2][X % 2][Y // 2 : Y // 2 + rows, X // 2 : X // 2 + cols]

            interpolate_site(site, nb, o[dy::2, dx::2])
    return out


def _bilinear_site(site, nb, o):
    c = nb(0, 0)
    if site in ("R", "B"):
        own, other = (0, 2) if site == "R" else (2, 0)
        o[..., own] = c
        g = nb(-1, 0) + nb(1, 0)
        g += nb(0, -1)
        g += nb(0, 1)
        np.multiply(g, 0.25, out=o[..., 1])
        d = nb(-1, -1) + nb(-1, 1)
        d += nb(1, -1)
        d += nb(1, 1)
        np.multiply(d, 0.25, out=o[..., other])
    else:
        # green site: the row neighbours are red in a red row, blue in a blue row
        horiz, vert = (0, 2) if site == "Gr" else (2, 0)
        o[..., 1] = c
        np.multiply(nb(0, -1) + nb(0, 1), 0.5, out=o[..., horiz])
        np.multiply(nb(-1, 0) + nb(1, 0), 0.5, out=o[..., vert])


def demosaic_bilinear(raw, pattern="RGGB"):
    """Bilinear demosaicing: each missing colour from its nearest neighbours of that colour (App. A).

    At a red (blue) pixel, green is the mean of the 4 green pixels sharing an
    edge and blue (red) the mean of the 4 diagonal blue (red) pixels; at a
    green pixel, red and blue are each the mean of the 2 pixels of that colour
    beside it (left/right in its row or above/below). These are the standard
    bilinear kernels ``[[0,1,0],[1,4,1],[0,1,0]] / 4`` for green and
    ``[[1,2,1],[2,4,2],[1,2,1]] / 4`` for red and blue applied to the masked
    planes; interior pixels equal ``colour_demosaicing``'s bilinear result.
    Borders use mirror reflection that keeps the Bayer phase (so a flat
    colour is reproduced exactly up to the edges; ``colour_demosaicing``'s
    half-sample reflection mixes colours on the outermost ring).

    Parameters
    ----------
    raw : (H, W) array_like
        The Bayer mosaic, H, W >= 2 (odd sizes are fine).
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
        The filter layout.

    Returns
    -------
    (H, W, 3) ndarray
        R, G, B; float32 for float32 (or float16) input, float64 otherwise.

    Examples
    --------
    >>> rgb = np.broadcast_to([0.2, 0.5, 0.9], (5, 6, 3))
    >>> out = demosaic_bilinear(bayer_mosaic(rgb, "GBRG"), "GBRG")
    >>> bool(np.allclose(out, rgb))                 # a flat colour comes back, borders included
    True
    """
    return _demosaic(raw, pattern, 1, _bilinear_site)


def _malvar_site(site, nb, o):
    c = nb(0, 0)
    d = nb(-1, -1) + nb(-1, 1)
    d += nb(1, -1)
    d += nb(1, 1)
    if site in ("R", "B"):
        own, other = (0, 2) if site == "R" else (2, 0)
        o[..., own] = c
        # lap: how far this pixel stands above the mean of its own colour 2 away;
        # the missing colours are assumed to share that curvature
        lap = nb(-2, 0) + nb(2, 0)
        lap += nb(0, -2)
        lap += nb(0, 2)
        lap *= -0.25
        lap += c
        g = nb(-1, 0) + nb(1, 0)
        g += nb(0, -1)
        g += nb(0, 1)
        g *= 0.25
        g += 0.5 * lap  # alpha = 1/2
        o[..., 1] = g
        d *= 0.25
        d += 0.75 * lap  # gamma = 3/4
        o[..., other] = d
    else:
        horiz, vert = (0, 2) if site == "Gr" else (2, 0)
        o[..., 1] = c
        h2 = nb(0, -2) + nb(0, 2)
        v2 = nb(-2, 0) + nb(2, 0)
        # shared part of the green-site correction, beta = 5/8 on a
        # Laplacian whose shape depends on the direction of the neighbours
        common = 0.625 * c
        d *= 0.125
        common -= d
        a = nb(0, -1) + nb(0, 1)
        a *= 0.5
        a += common
        a -= 0.125 * h2
        a += 0.0625 * v2
        o[..., horiz] = a
        b = nb(-1, 0) + nb(1, 0)
        b *= 0.5
        b += common
        b -= 0.125 * v2
        b += 0.0625 * h2
        o[..., vert] = b


def demosaic_malvar(raw, pattern="RGGB"):
    """Malvar-He-Cutler (2004) gradient-corrected bilinear demosaicing (beyond the notes).

    Bilinear interpolation smears edges because it ignores the colour a pixel
    did measure. Malvar, He and Cutler add to each bilinear estimate a
    multiple of a Laplacian of the measured channel at that pixel: where the
    measured colour curves (an edge), the missing ones are assumed to curve
    alike. The gains, fitted by the authors on Kodak images, are 1/2 for green
    at red or blue pixels, 5/8 for red or blue at green pixels and 3/4 for red
    at blue pixels (and blue at red). Each estimate is a fixed 5 x 5 linear
    filter, so the method is as cheap as bilinear but gives a few dB more
    PSNR on natural images. Interior pixels (2 or more from the edge) equal
    ``colour_demosaicing.demosaicing_CFA_Bayer_Malvar2004``; borders use the
    phase-keeping mirror reflection of :func:`demosaic_bilinear`. The output
    is not clipped, so it may leave the input range slightly near edges.

    Parameters
    ----------
    raw : (H, W) array_like
        The Bayer mosaic, H, W >= 2.
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
        The filter layout.

    Returns
    -------
    (H, W, 3) ndarray
        R, G, B; float32 for float32 (or float16) input, float64 otherwise.

    References
    ----------
    H. S. Malvar, L. He and R. Cutler, "High-quality linear interpolation for
    demosaicing of Bayer-patterned color images", Proc. IEEE ICASSP 2004,
    vol. 3, pp. 485-488. doi:10.1109/ICASSP.2004.1326587

    Examples
    --------
    >>> yy, xx = np.mgrid[0:8, 0:8] / 8.0
    >>> rgb = np.stack([xx, 0.5 * xx + yy, yy], axis=-1)      # linear ramps
    >>> out = demosaic_malvar(bayer_mosaic(rgb, "RGGB"))
    >>> bool(np.allclose(out[2:-2, 2:-2], rgb[2:-2, 2:-2]))  # reproduced exactly inside
    True
    """
    return _demosaic(raw, pattern, 2, _malvar_site)


_DEMOSAIC = {"bilinear": demosaic_bilinear, "malvar": demosaic_malvar}


def _check_rgb_flux(rgb_flux):
    flux = as_float_array(rgb_flux, "rgb_flux")
    if flux.ndim != 3 or flux.shape[2] != 3:
        raise ValueError(f"rgb_flux must have shape (H, W, 3), got {flux.shape}")
    as_positive(flux, "rgb_flux", allow_zero=True)
    return flux


def _check_sensor(sensor):
    if not isinstance(sensor, Sensor):
        raise ValueError(f"sensor must be a camcourse.sensor.Sensor, got {type(sensor).__name__}")
    return sensor


def three_sensor_capture(rgb_flux, sensor, exposure_time, rng=None):
    """Photograph a scene with a 3-sensor camera (App. A, Figure 11 (a)).

    The beam splitter sends each band to its own sensor, so every pixel
    measures all three colours: the result is three independent
    :meth:`Sensor.capture` frames, one per channel, with no interpolation.

    Parameters
    ----------
    rgb_flux : (H, W, 3) array_like
        Photons per pixel per second in each band (after the colour filters), >= 0.
    sensor : Sensor
        The sensor used for all three chips.
    exposure_time : float
        Seconds, >= 0.
    rng : numpy.random.Generator, int or None
        Source of randomness.

    Returns
    -------
    (H, W, 3) float32 ndarray
        Digital numbers per channel.

    Examples
    --------
    >>> flux = np.full((4, 4, 3), 2000.0)
    >>> three_sensor_capture(flux, Sensor(), 0.5, rng=0).shape
    (4, 4, 3)
    """
    flux = _check_rgb_flux(rgb_flux)
    return _check_sensor(sensor).capture(flux, exposure_time, rng)


def bayer_capture(rgb_flux, sensor, exposure_time, pattern="RGGB", method="bilinear", rng=None):
    """Photograph a scene with a single Bayer-mosaic sensor and demosaic it (App. A, Figure 11 (b)).

    Each pixel sees only the band of its filter (:func:`bayer_mosaic`), the
    sensor records that mosaic with its noise (:meth:`Sensor.capture`), and
    the missing colours are interpolated. Compared with
    :func:`three_sensor_capture` of the same scene and sensor, the noise per
    measured value is the same but two thirds of the values are guesses:
    fine detail is lost and edges show zipper patterns and false colour.

    Parameters
    ----------
    rgb_flux : (H, W, 3) array_like
        Photons per pixel per second in each band, >= 0, H, W >= 2.
    sensor : Sensor
        The sensor.
    exposure_time : float
        Seconds, >= 0.
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
        The filter layout.
    method : {"bilinear", "malvar"}
        The demosaicing algorithm (:func:`demosaic_bilinear` or :func:`demosaic_malvar`).
    rng : numpy.random.Generator, int or None
        Source of randomness.

    Returns
    -------
    (H, W, 3) float32 ndarray
        The demosaiced image in digital numbers (not re-quantized; the
        interpolation may leave ``[0, 2**bits - 1]`` slightly with ``"malvar"``).

    Examples
    --------
    >>> flux = np.full((6, 6, 3), 2000.0)
    >>> out = bayer_capture(flux, Sensor(read_noise=0.0), 0.5, rng=0)
    >>> out.shape, out.dtype
    ((6, 6, 3), dtype('float32'))
    """
    flux = _check_rgb_flux(rgb_flux)
    if min(flux.shape[:2]) < 2:
        raise ValueError(f"rgb_flux must be at least 2 x 2 pixels (one Bayer tile), got shape {flux.shape}")
    sensor = _check_sensor(sensor)
    pattern = _check_pattern(pattern)
    if method not in _DEMOSAIC:
        raise ValueError(f"method must be one of {', '.join(_DEMOSAIC)}, got {method!r}")
    raw = sensor.capture(bayer_mosaic(flux, pattern), exposure_time, rng)
    return _DEMOSAIC[method](raw, pattern)


def psnr(a, b, data_range):
    """Peak signal-to-noise ratio ``10 log10(data_range^2 / MSE)`` in decibels.

    The figure of merit used to compare the 3-sensor and Bayer cameras of
    App. A (Figure 11) and the demosaicing methods.

    Parameters
    ----------
    a, b : array_like, same shape
        The two images (e.g. a reference and a demosaiced copy).
    data_range : float
        The span of possible values (1 for images in [0, 1], 255 for 8-bit), > 0.

    Returns
    -------
    float
        PSNR in dB; ``inf`` for identical images.

    Examples
    --------
    >>> a = np.zeros((10, 10)); b = a + 0.1     # MSE = 0.01
    >>> round(psnr(a, b, 1.0), 6)
    20.0
    """
    a = as_float_array(a, "a")
    b = as_float_array(b, "b")
    if a.shape != b.shape:
        raise ValueError(f"a and b must have the same shape, got {a.shape} and {b.shape}")
    if a.size == 0:
        raise ValueError("a and b must not be empty")
    rng_ = as_positive_scalar(data_range, "data_range")
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    if mse == 0.0:
        return float("inf")
    return float(10.0 * np.log10(rng_**2 / mse))
