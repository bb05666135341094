"""Lens optics of §1.1 (focusing) and the field of view of App. A.

Aperture and f-number, the exposure cost of stopping down, the thin lens,
the circle of confusion, depth of field, field of view, and the pillbox blur
that defocus produces (footnote 4 of §1.1).  Also the two blurs the notes
name without equations: diffraction (footnotes 2 and 4 of §1.1: the Airy
disk, its combination with defocus, the diffraction-aware depth of field, the
pinhole's blur-against-dimness trade-off of the introduction) and motion blur
(§1.1, the reason sports photography wants wide apertures).

Thin-lens conventions
---------------------
* All distances are measured from the centre of the lens along the optical
  axis, as in §1.1, and all are positive: the object distance ``z_o`` in front
  of the lens, the image distance (the notes' *focal distance*, lens to image
  plane) ``z_i`` behind it.
* ``focal_length`` ``f`` is the rear focal length: the image distance that
  focuses objects at infinity.  Object and image distances obey the thin-lens
  equation ``1/f = 1/z_o + 1/z_i``.
* The aperture is a circular stop of diameter ``a`` at the lens; its f-number is
  ``n = f / a`` (§1.1), so a large aperture has a small f-number.
* Lengths are in one unit of the caller's choice, used for every length
  argument (the examples use millimetres); angles are in radians.
  ``pillbox_kernel`` and ``defocus`` work in pixels; ``blur_by_depth`` converts
  a circle of confusion to pixels with the sensor's ``pixel_pitch``.
* Distances of objects and of the focused plane may be ``numpy.inf``.
* The lens functions (all but the last three) broadcast their arguments
  against each other (numpy rules) and return a float for all-scalar input.

Geometry of the blur circle (used by ``circle_of_confusion``,
``hyperfocal_distance`` and ``depth_of_field``, which are therefore exactly
consistent with each other): with the image plane at ``v = z_i(s)`` to focus
the plane at distance ``s``, the rays from an axial point at distance ``d``
pass through the aperture of diameter ``a`` and converge toward ``z_i(d)``.
By similar triangles they cut the image plane in a disc of diameter
``c = a |1 - v / z_i(d)|`` (with ``1 / z_i(d) = 1/f - 1/d``, this also holds
for ``d <= f``, where the rays leave the lens diverging); substituting the
thin-lens equation gives

    c(d) = a f |1/s - 1/d| / (1 - f/s) = f^2 |d - s| / (n d (s - f)).

See ``docs/conventions.md`` for the notation of the whole package.

References
----------
C. Tomasi, *Real Cameras and their Calibration*, lecture notes, Duke
University, March 22, 2021: §1.1 (focusing, f-number, exposure), §1.2 and
App. A (sensor size and field of view).

M. Born and E. Wolf, *Principles of Optics*, Pergamon, 1975 (the notes'
reference [1]): Fraunhofer diffraction at a circular aperture, behind every
``airy_*`` function and the diffraction half of :func:`sharpest_f_number`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sfft
from scipy import ndimage, signal, special

from ._validate import (
    as_finite_scalar,
    as_float_array,
    as_int_at_least,
    as_positive,
    as_positive_scalar,
    broadcast_shape,
)

__all__ = [
    "f_number",
    "aperture_diameter",
    "exposure_ratio",
    "image_distance",
    "circle_of_confusion",
    "hyperfocal_distance",
    "depth_of_field",
    "field_of_view",
    "pillbox_kernel",
    "defocus",
    "blur_by_depth",
    "airy_diameter",
    "airy_pattern",
    "combined_blur",
    "diffraction_limit_f_number",
    "sharpest_f_number",
    "pinhole_blur",
    "best_pinhole_diameter",
    "motion_blur_length",
    "motion_blur",
]

#: Mid-visible (green) wavelength, 550 nm, in millimetres: the unit the
#: lecture notebooks use for every length.
GREEN_WAVELENGTH_MM = 550e-6

# First zero of the Bessel function J1 (x = 3.8317...): the Airy pattern's first
# dark ring sits at radius x / pi * lambda * n, so its diameter is
# 2 x / pi = 2.4394 lambda n (the "2.44 lambda n" of photography tables).
_J1_FIRST_ZERO = 3.8317059702075125
_AIRY_FACTOR = 2.0 * _J1_FIRST_ZERO / np.pi

# Kernel side from which ``defocus`` uses FFT instead of direct convolution
# (measured on a 512 x 512 image: equal at 9 pixels, FFT 15x faster at 41).
_FFT_MIN_SIDE = 9
# Kernels at least this wide are applied from _DepthLayers' kept spectra (narrower ones directly).
_SPECTRAL_MIN_SIDE = 5


def _out(x: ArrayLike) -> float | NDArray[np.float64]:
    """Return a Python float for 0-d results, the array otherwise."""
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


def _check_broadcast(**named):
    broadcast_shape({name: np.shape(value) for name, value in named.items()})


def _require_beyond_focal_length(distance, focal_length, name):
    d, f = np.broadcast_arrays(np.asarray(distance), np.asarray(focal_length))
    bad = ~(d > f)
    if np.any(bad):
        raise ValueError(
            f"{name} must be greater than focal_length (a plane at or inside the "
            f"focal length has no real image), got {name}={d[bad].flat[0]:g} "
            f"with focal_length={f[bad].flat[0]:g}"
        )


def f_number(focal_length: ArrayLike, aperture_diameter: ArrayLike) -> float | NDArray[np.float64]:
    """F-number ``n = f / a`` of an aperture (§1.1).

    Parameters
    ----------
    focal_length : float or array, > 0
        Focal length ``f`` (length unit).
    aperture_diameter : float or array, > 0
        Aperture diameter ``a`` (same unit).

    Returns
    -------
    n : float or array
        The f-number (dimensionless), broadcast shape of the inputs.

    Examples
    --------
    >>> f_number(50.0, 12.5)
    4.0
    """
    f = as_positive(focal_length, "focal_length")
    a = as_positive(aperture_diameter, "aperture_diameter")
    _check_broadcast(focal_length=f, aperture_diameter=a)
    return _out(np.divide(f, a))


def aperture_diameter(focal_length: ArrayLike, f_number: ArrayLike) -> float | NDArray[np.float64]:
    """Aperture diameter ``a = f / n`` for the stop written ``f/n`` (§1.1).

    Parameters
    ----------
    focal_length : float or array, > 0
        Focal length ``f`` (length unit).
    f_number : float or array, > 0
        The f-number ``n``.

    Returns
    -------
    a : float or array
        Aperture diameter, same unit as ``focal_length``.

    Examples
    --------
    >>> round(aperture_diameter(35.0, 4.2), 3)   # f/4.2 at 35 mm
    8.333
    """
    f = as_positive(focal_length, "focal_length")
    n = as_positive(f_number, "f_number")
    _check_broadcast(focal_length=f, f_number=n)
    return _out(np.divide(f, n))


def exposure_ratio(n_from: ArrayLike, n_to: ArrayLike) -> float | NDArray[np.float64]:
    """How many times longer the exposure at ``f/n_to`` must be than at ``f/n_from``.

    The light reaching a small patch of the image is proportional to the
    aperture area, ``pi a^2 / 4 = pi f^2 / (4 n^2)``, so gathering the same
    light at f-number ``n_to`` as at ``n_from`` takes ``(n_to / n_from)^2``
    times the exposure (§1.1: f/4.2 against f/29 is about 48 times, which the
    notes compare with the 1/8 s and 5 s, forty times, of Figure 1(b) and (c)).
    A ratio below 1 means the exposure can be shorter.

    Parameters
    ----------
    n_from, n_to : float or array, > 0
        The two f-numbers.

    Returns
    -------
    ratio : float or array
        ``(n_to / n_from) ** 2``.

    Examples
    --------
    >>> round(exposure_ratio(4.2, 29), 1)
    47.7
    >>> exposure_ratio(8, 4)     # one stop is a factor of 2 in area; two stops, 4
    0.25
    """
    n0 = as_positive(n_from, "n_from")
    n1 = as_positive(n_to, "n_to")
    _check_broadcast(n_from=n0, n_to=n1)
    return _out(np.square(np.divide(n1, n0)))


def image_distance(focal_length: ArrayLike, object_distance: ArrayLike) -> float | NDArray[np.float64]:
    """Image distance that focuses a plane at ``object_distance`` (thin lens).

    Solves ``1/f = 1/z_o + 1/z_i`` for ``z_i = f z_o / (z_o - f)``: the notes'
    *focal distance* (§1.1), the lens-to-image-plane distance a photographer
    selects.  It tends to ``f`` as the object recedes to infinity and grows
    without bound as the object approaches the focal length.

    Parameters
    ----------
    focal_length : float or array, > 0
        Focal length ``f``.
    object_distance : float or array, > focal_length, may be inf
        Distance ``z_o`` of the object plane in front of the lens.

    Returns
    -------
    z_i : float or array
        Image distance behind the lens, same unit.

    Raises
    ------
    ValueError
        If an object distance is at or inside the focal length, where a thin
        lens forms no real image.

    Examples
    --------
    >>> image_distance(50.0, np.inf)
    50.0
    >>> image_distance(50.0, 100.0)      # unit magnification: 2f in front, 2f behind
    100.0
    """
    f = as_positive(focal_length, "focal_length")
    zo = as_positive(object_distance, "object_distance", allow_inf=True)
    _check_broadcast(focal_length=f, object_distance=zo)
    _require_beyond_focal_length(zo, f, "object_distance")
    # f / (1 - f/z_o) is the same quantity as f z_o / (z_o - f) but is finite at z_o = inf.
    return _out(f / (1.0 - np.divide(f, zo)))


def circle_of_confusion(
    focal_length: ArrayLike, f_number: ArrayLike, focus_distance: ArrayLike, object_distance: ArrayLike
) -> float | NDArray[np.float64]:
    """Diameter of the blur circle of a point at ``object_distance`` (thin lens, §1.1).

    The image plane sits at ``image_distance(f, focus_distance)``; the cone
    of rays from the point through the aperture ``a = f/n`` cuts that plane in
    a disc of diameter (derivation in the module docstring)

        c = (f / n) f |1/s - 1/d| / (1 - f/s),

    with ``s`` the focus distance and ``d`` the object distance.  It is zero on
    the focused plane, grows without bound as ``d -> 0``, and tends to
    ``f^2 / (n (s - f))`` as ``d -> inf``: for the same ``|d - s|`` the blur is
    larger in front of the focused plane than behind it, the asymmetry the
    notes point out in Figure 1(b).

    Parameters
    ----------
    focal_length : float or array, > 0
        Focal length ``f``.
    f_number : float or array, > 0
        F-number ``n``.
    focus_distance : float or array, > focal_length, may be inf
        Distance ``s`` of the plane in focus.
    object_distance : float or array, > 0, may be inf
        Distance ``d`` of the point.  Points at or inside the focal length are
        allowed (the rays leave the lens diverging and the formula still holds;
        at ``d = f`` the blur equals the aperture diameter).

    Returns
    -------
    c : float or array
        Blur-circle diameter on the sensor, same unit as ``focal_length``;
        broadcast shape of the inputs.

    Examples
    --------
    >>> circle_of_confusion(50.0, 2.0, 1000.0, 1000.0)
    0.0
    >>> c = circle_of_confusion(50.0, 2.0, 1000.0, [500.0, 2000.0, np.inf])
    >>> print(np.round(c, 4))      # nearer points blur more than farther ones
    [1.3158 0.6579 1.3158]
    """
    f = as_positive(focal_length, "focal_length")
    n = as_positive(f_number, "f_number")
    s = as_positive(focus_distance, "focus_distance", allow_inf=True)
    d = as_positive(object_distance, "object_distance", allow_inf=True)
    _check_broadcast(focal_length=f, f_number=n, focus_distance=s, object_distance=d)
    _require_beyond_focal_length(s, f, "focus_distance")
    # Written in inverse distances so that s = inf and d = inf need no special case
    # and the only subtraction is the defocus itself, 1/s - 1/d.
    inv_s = 1.0 / np.asarray(s)
    inv_d = 1.0 / np.asarray(d)
    c = (f / n) * f * np.abs(inv_s - inv_d) / (1.0 - f * inv_s)
    return _out(c)


def _defocus_budget(f_number, coc, wavelength):
    """Blur budget left for defocus once diffraction has taken its share.

    With the quadrature rule of ``combined_blur``, a total blur of at most
    ``coc`` leaves ``sqrt(coc^2 - airy^2)`` for the circle of confusion; NaN
    where the Airy disk alone is already as large as ``coc``.
    """
    if wavelength is None:
        return coc
    lam = as_positive(wavelength, "wavelength")
    airy = _AIRY_FACTOR * np.asarray(lam) * np.asarray(f_number)
    left = np.square(coc) - np.square(airy)
    with np.errstate(invalid="ignore"):
        return np.where(left > 0, np.sqrt(np.where(left > 0, left, 1.0)), np.nan)


def hyperfocal_distance(
    focal_length: ArrayLike, f_number: ArrayLike, coc: ArrayLike, *, wavelength: ArrayLike | None = None
) -> float | NDArray[np.float64]:
    """Hyperfocal distance ``H = f^2 / (n c) + f`` (thin lens, exact; §1.1).

    Focusing at ``H`` makes the blur of a point at infinity exactly ``c``:
    setting ``d = inf`` in the blur formula of ``circle_of_confusion`` gives
    ``f^2 / (n (s - f)) = c``, hence ``s = f^2 / (n c) + f``.  Everything from
    exactly ``H / 2`` (the near limit of ``depth_of_field`` at ``s = H``) to
    infinity is then acceptably sharp.  Photographic tables often quote the approximation
    ``f^2 / (n c)``, which differs by ``f``; this module uses the exact thin-lens
    value throughout so that ``depth_of_field`` agrees with
    ``circle_of_confusion``.

    Parameters
    ----------
    focal_length : float or array, > 0
        Focal length ``f``.
    f_number : float or array, > 0
        F-number ``n``.
    coc : float or array, > 0
        Largest acceptable blur-circle diameter ``c`` on the sensor (same unit
        as ``f``; about 0.02-0.03 mm is customary for a 24 x 16 mm sensor).

    wavelength : float, > 0, optional
        If given (same unit as ``f``, e.g. ``GREEN_WAVELENGTH_MM``), the
        Airy disk takes its share of ``coc`` first (``combined_blur``) and only
        ``sqrt(coc^2 - airy^2)`` is left for defocus; NaN where the Airy disk
        alone reaches ``coc`` (no distance is then sharp, footnote 2).

    Returns
    -------
    H : float or array
        Hyperfocal distance, same unit.

    Examples
    --------
    >>> hyperfocal_distance(50.0, 4.0, 0.025)
    25050.0
    >>> float(circle_of_confusion(50.0, 4.0, 25050.0, np.inf))
    0.025
    >>> hyperfocal_distance(50.0, 29, 0.02, wavelength=GREEN_WAVELENGTH_MM)  # diffraction wins
    nan
    """
    f = as_positive(focal_length, "focal_length")
    n = as_positive(f_number, "f_number")
    c = as_positive(coc, "coc")
    _check_broadcast(focal_length=f, f_number=n, coc=c)
    c = _defocus_budget(n, c, wavelength)
    return _out(f * f / (n * c) + f)


def depth_of_field(
    focal_length: ArrayLike,
    f_number: ArrayLike,
    focus_distance: ArrayLike,
    coc: ArrayLike,
    *,
    wavelength: ArrayLike | None = None,
) -> tuple[float | NDArray[np.float64], float | NDArray[np.float64]]:
    """Nearest and farthest distances whose blur circle is at most ``coc`` (§1.1).

    Solving ``circle_of_confusion(f, n, s, d) = c`` for ``d`` on either side of
    the focus distance ``s`` gives, with ``H = hyperfocal_distance(f, n, c)``,

        near = s (H - f) / (H + s - 2 f),
        far  = s (H - f) / (H - s)        for s < H,   far = inf for s >= H.

    (Put ``K = n c (s - f) / f^2 = (s - f) / (H - f)``; the blur formula reads
    ``|d - s| = K d``, so ``near = s / (1 + K)`` and ``far = s / (1 - K)`` when
    ``K < 1``.)  Focused at infinity, ``near = H - f = f^2 / (n c)``.  The
    depth of field ``far - near`` grows with the f-number: a smaller aperture,
    a deeper zone of sharpness, as Figure 1(b) and (c) show.

    Parameters
    ----------
    focal_length : float or array, > 0
        Focal length ``f``.
    f_number : float or array, > 0
        F-number ``n``.
    focus_distance : float or array, > focal_length, may be inf
        Distance ``s`` of the plane in focus.
    coc : float or array, > 0
        Largest acceptable blur-circle diameter on the sensor.
    wavelength : float, > 0, optional
        If given, diffraction is accounted for: the defocus blur may only use
        ``sqrt(coc^2 - airy_diameter(n, wavelength)^2)`` (``combined_blur``),
        so stopping down stops helping once the Airy disk nears ``coc``.

    Returns
    -------
    near, far : float or array
        Limits of the zone of acceptable sharpness, same unit; ``far`` is
        ``inf`` at or beyond the hyperfocal distance.  With ``wavelength``,
        both are NaN where the Airy disk alone is at least ``coc``: no
        distance, not even the focused one, is then sharp.

    Examples
    --------
    >>> near, far = depth_of_field(50.0, 4.0, 3000.0, 0.025)
    >>> round(near), round(far)
    (2683, 3401)
    >>> near, far = depth_of_field(50.0, 4.0, 25050.0, 0.025)   # focused at H
    >>> round(near, 6), far                                    # from H/2 to infinity
    (12525.0, inf)

    At f/29 the notes' lens cannot reach a 0.02 mm tolerance at all; at f/11
    diffraction eats part of it:

    >>> depth_of_field(50.0, 29, 1500.0, 0.02, wavelength=GREEN_WAVELENGTH_MM)
    (nan, nan)
    >>> print(np.round(depth_of_field(50.0, 11, 1500.0, 0.02, wavelength=GREEN_WAVELENGTH_MM)))
    [1381. 1641.]
    """
    f = as_positive(focal_length, "focal_length")
    n = as_positive(f_number, "f_number")
    s = as_positive(focus_distance, "focus_distance", allow_inf=True)
    c = as_positive(coc, "coc")
    _check_broadcast(focal_length=f, f_number=n, focus_distance=s, coc=c)
    _require_beyond_focal_length(s, f, "focus_distance")
    c = _defocus_budget(n, c, wavelength)
    f, n, s, c = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (f, n, s, c)))
    # K = (s - f) / (H - f) in inverse-distance form, finite at s = inf; near = s/(1+K)
    # and far = s/(1-K) rewritten as 1 / (1/s + (1 - f/s)/(H - f)) and likewise.
    h_minus_f = f * f / (n * c)
    inv_s = 1.0 / s
    k_over_s = (1.0 - f * inv_s) / h_minus_f
    near = 1.0 / (inv_s + k_over_s)
    beyond = s >= h_minus_f + f
    with np.errstate(divide="ignore"):
        far = np.where(beyond, np.inf, 1.0 / np.where(beyond, 1.0, inv_s - k_over_s))
    return _out(near), _out(far)


def field_of_view(sensor_size: ArrayLike, focal_length: ArrayLike) -> float | NDArray[np.float64]:
    """Full angle of view ``2 atan(size / (2 f))`` across a sensor side (App. A).

    A pinhole at the lens centre sees the sensor, ``f`` behind it, under this
    angle.  Pass the width, the height or the diagonal (``numpy.hypot``) of
    the sensor, or all of them as an array.  For a lens focused close by, the
    sensor sits at the image distance rather than at ``f``: pass
    ``image_distance(f, s)`` as ``focal_length`` to get the (slightly smaller)
    working angle.

    Parameters
    ----------
    sensor_size : float or array, > 0
        Sensor side length(s), same unit as ``focal_length``.
    focal_length : float or array, > 0
        Focal length (or lens-to-sensor distance).

    Returns
    -------
    angle : float or array
        Full field of view in radians, broadcast shape of the inputs.

    Examples
    --------
    The Nikon D200 of §1.2 (23.6 x 15.8 mm) against a "1/2 inch" sensor
    (6.4 x 4.8 mm), both behind an 18 mm lens:

    >>> print(np.round(np.degrees(field_of_view([23.6, 15.8], 18.0)), 1))
    [66.5 47.4]
    >>> print(np.round(np.degrees(field_of_view([6.4, 4.8], 18.0)), 1))
    [20.2 15.2]
    """
    size = as_positive(sensor_size, "sensor_size")
    f = as_positive(focal_length, "focal_length")
    _check_broadcast(sensor_size=size, focal_length=f)
    return _out(2.0 * np.arctan(np.divide(size, 2.0 * np.asarray(f))))


def _check_diameter(diameter):
    d = as_finite_scalar(diameter, "diameter")
    if d < 0:
        raise ValueError(f"diameter must be >= 0 (pixels), got {d:g}")
    return d


def _disc_corner_area(x, y, r):
    """Area of the disc of radius r (centre 0) inside [0, x] x [0, y], for x, y >= 0.

    Below the height y the disc spans 0 <= t <= t* = sqrt(r^2 - y^2) at full
    height; past t* its boundary h(t) = sqrt(r^2 - t^2) is the ceiling, whose
    integral is G(t) = (t h(t) + r^2 asin(t / r)) / 2.  So the area is x y when
    the corner (x, y) is inside the disc, and y t* + G(x) - G(t*) otherwise.
    """
    x = np.minimum(x, r)
    y = np.minimum(y, r)
    t_star = np.sqrt(np.maximum(r * r - y * y, 0.0))
    t_end = np.maximum(x, t_star)  # only used where the corner is outside

    def prim(t):
        return 0.5 * (t * np.sqrt(np.maximum(r * r - t * t, 0.0)) + r * r * np.arcsin(np.minimum(t / r, 1.0)))

    outside = y * t_star + prim(t_end) - prim(t_star)
    return np.where(x * x + y * y <= r * r, x * y, outside)


def pillbox_kernel(diameter: float) -> NDArray[np.float64]:
    """Normalized pillbox (uniform disc) kernel: the blur of defocus (§1.1, footnote 4).

    Each pixel of the kernel holds the fraction of its unit square covered by
    a disc of the given diameter centred on the middle pixel, so the edge is
    anti-aliased and the kernel changes continuously with the diameter.  The
    covered areas are exact, the limit of supersampling the pixel: each is
    combined from areas of the disc inside axis-aligned corner rectangles,
    which have a closed form (see ``_disc_corner_area``).  One quadrant is
    computed, symmetrized about its diagonal and mirrored, so the kernel is
    exactly symmetric under flips and transposition.

    Parameters
    ----------
    diameter : float, >= 0
        Disc diameter in pixels.  A diameter of at most 1 fits inside the
        central pixel and gives the 1 x 1 kernel ``[[1.0]]`` (no blur).

    Returns
    -------
    kernel : (K, K) float64 array
        ``K = 2 ceil(diameter/2 - 1/2) + 1`` (odd), entries >= 0 summing to 1.

    Examples
    --------
    >>> pillbox_kernel(0.8)
    array([[1.]])
    >>> k = pillbox_kernel(6.5)
    >>> k.shape, round(float(k.sum()), 12), bool(np.array_equal(k, k.T))
    ((7, 7), 1.0, True)
    >>> bool(np.isclose(1 / k[3, 3], np.pi * 3.25 ** 2))   # centre weight: 1 / disc area
    True
    """
    return _pillbox_kernels([diameter])[0]


def _pillbox_kernels(diameters):
    """:func:`pillbox_kernel` of each diameter, with the corner areas of all of them in one call.

    The same numbers as one kernel at a time (the same operations on each
    entry): the aperture explorer builds a kernel per layer on every slider
    move, and a dozen small array operations per kernel cost more than the
    arithmetic.
    """
    radii = [_check_diameter(d) / 2.0 for d in diameters]
    halves = [int(np.ceil(r - 0.5)) if r > 0.5 else 0 for r in radii]
    kernels = [np.ones((1, 1)) for _ in radii]
    wide = [i for i, h in enumerate(halves) if h > 0]
    if not wide:
        return kernels
    # Quadrant i, j >= 0: pixel (i, j) spans rows [i - 1/2, i + 1/2] and columns
    # [j - 1/2, j + 1/2]; its area is an inclusion-exclusion of corner areas,
    # with the corner area extended oddly to negative edges (only the centre
    # row and column reach them). The edges do not depend on the radius: one
    # grid, as wide as the widest kernel, serves every kernel.
    top = max(halves)
    lo = np.arange(top + 1) - 0.5
    hi = lo + 1.0
    # corner[k, a, b] is kernel k's corner at column edge (lo, hi)[a], row edge (lo, hi)[b].
    edges = np.stack([lo, hi])
    shape = (len(wide), 2, 2, top + 1, top + 1)
    x = np.broadcast_to(edges[None, :, None, None, :], shape).copy()
    y = np.broadcast_to(edges[None, None, :, :, None], shape).copy()
    r = np.broadcast_to(np.array([radii[i] for i in wide])[:, None, None, None, None], shape).copy()
    corner = np.sign(x) * np.sign(y) * _disc_corner_area(np.abs(x), np.abs(y), r)
    for row, i in enumerate(wide):
        r, half = radii[i], halves[i]
        c = corner[row, :, :, : half + 1, : half + 1]
        quad = c[1, 1] - c[0, 1] - c[1, 0] + c[0, 0]
        l, h = lo[: half + 1], hi[: half + 1]
        # Whole pixels inside or outside the disc get exact 1 and 0 (no rounding residue).
        near2 = np.maximum(l, 0.0)[:, None] ** 2 + np.maximum(l, 0.0)[None, :] ** 2
        far2 = h[:, None] ** 2 + h[None, :] ** 2
        quad = np.where(far2 <= r * r, 1.0, np.where(near2 >= r * r, 0.0, np.clip(quad, 0.0, 1.0)))
        quad = 0.5 * (quad + quad.T)
        idx = np.abs(np.arange(-half, half + 1))
        cover = quad[idx[:, None], idx[None, :]]
        kernels[i] = cover / cover.sum()
    return kernels


def _convolve2d(plane, kernel, method):
    """Convolve a (H, W) float plane, borders reflected (d c b a | a b c d)."""
    if kernel.shape == (1, 1):
        return plane * kernel[0, 0]
    if method == "direct":
        return ndimage.convolve(plane, kernel, mode="reflect")
    h = kernel.shape[0] // 2
    # numpy's "symmetric" padding is the same half-sample reflection as ndimage's "reflect".
    padded = np.pad(plane, h, mode="symmetric")
    return signal.fftconvolve(padded, kernel, mode="valid")


def defocus(image: ArrayLike, diameter: float, *, method: str = "auto") -> NDArray[np.floating]:
    """Blur an image with the pillbox of a circle of confusion (§1.1, footnote 4).

    Every point of a fronto-parallel scene out of focus spreads into a
    uniform disc, so the blurred image is the sharp one convolved with
    ``pillbox_kernel(diameter)``.  Borders are handled by half-sample
    reflection (``scipy.ndimage`` mode ``"reflect"``), so the mean of a
    constant image is preserved exactly up to rounding.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array
        Sharp image; colour channels are blurred independently.
    diameter : float, >= 0
        Blur-circle diameter in pixels (see ``blur_by_depth`` for the
        conversion from a circle of confusion on the sensor).
    method : {"auto", "direct", "fft"}, optional
        ``"direct"`` uses ``scipy.ndimage.convolve``, ``"fft"`` uses
        ``scipy.signal.fftconvolve`` on a reflected padding; ``"auto"`` picks
        FFT for kernels 9 pixels wide or more.  They agree to rounding.

    Returns
    -------
    blurred : array, same shape as ``image``
        Floating point: the input's float dtype, float64 for integer input.

    Examples
    --------
    >>> img = np.zeros((9, 9)); img[4, 4] = 1.0
    >>> out = defocus(img, 3.0)
    >>> bool(np.allclose(out[3:6, 3:6], pillbox_kernel(3.0))), round(float(out.sum()), 12)
    (True, 1.0)
    """
    img = as_float_array(image, "image")
    if img.ndim not in (2, 3) or min(img.shape) < 1:
        raise ValueError(f"image must have shape (H, W) or (H, W, C), got {tuple(img.shape)}")
    if method not in ("auto", "direct", "fft"):
        raise ValueError(f"method must be 'auto', 'direct' or 'fft', got {method!r}")
    out = _convolve_channels(img.astype(np.float64, copy=False), pillbox_kernel(diameter), method)
    return out.astype(img.dtype, copy=False)


def _convolve_channels(work, kernel, method="auto"):
    """Convolve an (H, W) or (H, W, C) float image channel by channel; ``"auto"`` picks FFT for wide kernels."""
    if method == "auto":
        method = "fft" if kernel.shape[0] >= _FFT_MIN_SIDE else "direct"
    if work.ndim == 2:
        return _convolve2d(work, kernel, method)
    return np.stack([_convolve2d(work[..., ch], kernel, method) for ch in range(work.shape[2])], axis=-1)


def blur_by_depth(
    image: ArrayLike,
    depth: ArrayLike,
    focal_length: float,
    f_number: float,
    focus_distance: float,
    pixel_pitch: float,
    *,
    max_layers: int = 64,
) -> NDArray[np.float64]:
    """Render the defocus of a scene made of flat layers at different depths.

    A teaching model of Figure 1(b) and (c): each distinct value of ``depth``
    marks a fronto-parallel layer; the layer's pixels are blurred by the pillbox
    of its circle of confusion, ``circle_of_confusion(f, n, s, depth) /
    pixel_pitch`` pixels wide, together with its coverage mask, and the layers
    are composited back to front (premultiplied "over": a nearer layer's
    blurred edge spreads over what is behind it).  The image hides whatever
    lies behind nearer layers, so the back layers have holes there; the
    composite is divided by its total coverage to fill them from their
    surroundings instead of darkening the edges.  A scene of a single depth
    gives exactly ``defocus(image, c / pixel_pitch)``.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array
        Sharp (all-in-focus) image.
    depth : (H, W) array, > 0, may be inf
        Object distance of each pixel, same unit as ``focal_length``; its
        distinct values are the layers (quantize a continuous depth map first).
    focal_length, f_number : float, > 0
        Lens settings.
    focus_distance : float, > focal_length, may be inf
        Distance of the plane in focus.
    pixel_pitch : float, > 0
        Pixel spacing on the sensor, same unit as ``focal_length``.
    max_layers : int, optional
        Largest number of distinct depths accepted (each costs one convolution).

    Returns
    -------
    blurred : (H, W) or (H, W, C) float64 array

    Examples
    --------
    Two layers, in focus at 1 m: the far half (4 m) blurs, the near half stays sharp.

    >>> img = np.tile(np.arange(16.0) % 2, (16, 1))        # vertical stripes
    >>> depth = np.where(np.arange(16) < 8, 1000.0, 4000.0)[None, :].repeat(16, 0)
    >>> out = blur_by_depth(img, depth, 50.0, 2.0, 1000.0, pixel_pitch=0.01)
    >>> bool(np.array_equal(out[:, :4], img[:, :4])), bool(out[:, 12:].std() < 0.2)
    (True, True)
    """
    img, z = _scene(image, depth)
    f = as_finite_scalar(focal_length, "focal_length")
    n = as_finite_scalar(f_number, "f_number")
    pitch = as_positive_scalar(pixel_pitch, "pixel_pitch")
    levels = _levels(z, max_layers)
    diameters = np.atleast_1d(circle_of_confusion(f, n, focus_distance, levels)) / pitch
    work = img.astype(np.float64, copy=False)
    planes = work[..., None] if work.ndim == 2 else work
    # Each layer's premultiplied channels and its coverage blurred together, with one kernel.
    blurred = (
        _convolve_channels(_layer_stack(planes, z == level), pillbox_kernel(diam))
        for level, diam in zip(levels[::-1], diameters[::-1])  # far to near
    )
    colour = _composite(blurred, planes.shape)
    return colour[..., 0] if work.ndim == 2 else colour


def _scene(image, depth):
    """:func:`blur_by_depth`'s ``image`` and ``depth`` checked: (float image, depth array of its rows and columns)."""
    img = as_float_array(image, "image")
    if img.ndim not in (2, 3) or min(img.shape[:2]) < 1:
        raise ValueError(f"image must have shape (H, W) or (H, W, C), got {tuple(img.shape)}")
    z = np.asarray(as_positive(depth, "depth", allow_inf=True))
    if z.shape != img.shape[:2]:
        raise ValueError(
            f"depth must have shape {tuple(img.shape[:2])} (the image's rows and columns), got {tuple(z.shape)}"
        )
    return img, z


def _levels(z, max_layers):
    """The distinct depths of ``z``, the layers, refused when there are more than ``max_layers``."""
    max_layers = as_int_at_least(max_layers, 1, "max_layers")
    levels = np.unique(z)
    if levels.size > max_layers:
        raise ValueError(
            f"depth must have at most max_layers={max_layers} distinct values, got "
            f"{levels.size}; quantize the depth map into layers first"
        )
    return levels


def _layer_stack(planes, where):
    """A layer's premultiplied channels and its coverage, (H, W, C + 1), for one convolution."""
    mask = where.astype(float)
    return np.concatenate([planes * mask[..., None], mask[..., None]], axis=-1)


def _composite(blurred, shape):
    """Premultiplied "over" of blurred layer stacks given far to near, divided by the total coverage."""
    colour = np.zeros(shape)
    alpha = np.zeros(shape[:2])
    for layer in blurred:
        a = np.clip(layer[..., -1], 0.0, 1.0)
        keep = 1.0 - a
        colour = layer[..., :-1] + keep[..., None] * colour
        alpha = a + keep * alpha
    # Every pixel belongs to some layer, whose own blurred coverage there is > 0,
    # so alpha is strictly positive; dividing restores full opacity at occlusions.
    colour /= alpha[..., None]
    return colour


class _DepthLayers:
    """:func:`blur_by_depth` of one fixed scene for changing lens settings, from kept layer spectra.

    Course machinery for the aperture explorer (§1.1), which blurs the same
    bookshelf on every slider move: the layers, reflected at the borders by
    ``max_diameter``'s kernel radius, are Fourier transformed once here, so that
    a call transforms only each layer's pillbox kernel, multiplies and
    transforms back (a third of the transforms; kernels narrower than
    ``_SPECTRAL_MIN_SIDE`` are applied directly, as :func:`blur_by_depth`
    does, which is quicker for them). The border handling is that of
    :func:`defocus`: a kernel of half-width ``h <= P`` (the padding) reads the
    padded layer only within ``h`` of the image, where the padding by ``P``
    equals the padding by ``h``, and the circular convolution on the padded
    grid never wraps into that region. So the result is :func:`blur_by_depth`'s
    (tests/test_optics.py) up to FFT rounding, about 1e-15; wider kernels take
    :func:`blur_by_depth`'s own convolution.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array
        Sharp image.
    depth : (H, W) array, > 0, may be inf
        Object distance of each pixel; its distinct values are the layers.
    max_diameter : float, >= 0
        Widest blur circle, pixels, served from the kept spectra.
    max_layers : int, optional
        As for :func:`blur_by_depth`.
    """

    def __init__(self, image, depth, max_diameter, *, max_layers=64):
        img, z = _scene(image, depth)
        self.levels = _levels(z, max_layers)
        self.grey = img.ndim == 2
        work = img.astype(np.float64, copy=False)
        self.planes = work[..., None] if self.grey else work
        self.pad = pillbox_kernel(max_diameter).shape[0] // 2
        H, W = img.shape[:2]
        P = self.pad
        self.shape = tuple(sfft.next_fast_len(m + 2 * P, real=True) for m in (H, W))
        # Per layer, near to far (np.unique's order): its stack in the image and the
        # spectra of its padded channels, (layer, channel, row, column) for contiguous transforms.
        self.stacks = [_layer_stack(self.planes, z == level) for level in self.levels]
        padded = np.stack([np.pad(s, ((P, P), (P, P), (0, 0)), mode="symmetric") for s in self.stacks])
        self.spectra = sfft.rfft2(np.ascontiguousarray(padded.transpose(0, 3, 1, 2)), s=self.shape)

    def blur(self, focal_length, f_number, focus_distance, pixel_pitch, *, near=0.0, far=np.inf):
        """:func:`blur_by_depth` of the scene with every depth clipped to [``near``, ``far``] first.

        Layers that the clipping brings to one depth are one layer, as
        :func:`blur_by_depth` of the clipped depth map sees them.
        """
        f = as_finite_scalar(focal_length, "focal_length")
        n = as_finite_scalar(f_number, "f_number")
        pitch = as_positive_scalar(pixel_pitch, "pixel_pitch")
        clipped = np.clip(self.levels, near, far)
        levels, group = np.unique(clipped, return_inverse=True)
        diameters = np.atleast_1d(circle_of_confusion(f, n, focus_distance, levels)) / pitch
        P = self.pad
        H, W = self.planes.shape[:2]
        blurred = []
        for g, k in enumerate(_pillbox_kernels(diameters)):
            members = np.flatnonzero(group == g)
            if _SPECTRAL_MIN_SIDE <= k.shape[0] <= 2 * P + 1:
                # The kernel centred on the origin of the padded grid, wrapped around.
                h = k.shape[0] // 2
                wrapped = np.zeros(self.shape)
                at, src = np.r_[0 : h + 1, -h:0], np.r_[h : 2 * h + 1, 0:h]
                wrapped[np.ix_(at, at)] = k[np.ix_(src, src)]
                spectra = self.spectra[members[0]] if members.size == 1 else self.spectra[members].sum(axis=0)
                out = sfft.irfft2(spectra * sfft.rfft2(wrapped), s=self.shape)
                blurred.append(out[:, P : P + H, P : P + W].transpose(1, 2, 0))
            else:
                stack = self._merged(members)
                blurred.append(stack * k[0, 0] if k.shape == (1, 1) else _convolve_channels(stack, k))
        colour = _composite(blurred[::-1], self.planes.shape)  # far to near
        return colour[..., 0] if self.grey else colour

    def _merged(self, members):
        """The stack of the layers ``members`` as one (disjoint coverages: the sum is exact)."""
        if members.size == 1:
            return self.stacks[members[0]]
        return np.sum([self.stacks[i] for i in members], axis=0)


# --------------------------------------------------------------------------------------
# Diffraction (footnotes 2 and 4 of §1.1) and the pinhole's trade-off (introduction)
# --------------------------------------------------------------------------------------


def airy_diameter(f_number: ArrayLike, wavelength: ArrayLike = GREEN_WAVELENGTH_MM) -> float | NDArray[np.float64]:
    """Diameter of the Airy disk, ``2.44 lambda n``: the blur of diffraction (footnote 2).

    A perfect lens does not focus a point to a point: light passing a circular
    aperture spreads into the Airy pattern (``airy_pattern``), whose central
    bright disk ends at the first dark ring, of radius ``1.22 lambda n``
    (``1.22 = x1 / pi`` with ``x1`` the first zero of the Bessel function
    ``J1``).  Unlike the circle of confusion it *grows* with the f-number,
    so stopping down trades defocus blur for diffraction blur.

    Parameters
    ----------
    f_number : float or array, > 0
        F-number ``n`` (for an image plane far from ``f``, the working
        f-number ``z_i / a``).
    wavelength : float or array, > 0, optional
        Wavelength of the light, same length unit as the result (default
        550 nm written in millimetres, ``GREEN_WAVELENGTH_MM``).

    Returns
    -------
    diameter : float or array
        First-dark-ring diameter, same unit as ``wavelength``.

    References
    ----------
    Born and Wolf (1975), in the module's References; notes §1.1, footnotes 2 and 4.

    Examples
    --------
    The numbers of issue 12: 0.021 mm at f/16 and 0.039 mm at f/29.

    >>> round(airy_diameter(16), 4), round(airy_diameter(29), 4)
    (0.0215, 0.0389)
    """
    n = as_positive(f_number, "f_number")
    lam = as_positive(wavelength, "wavelength")
    _check_broadcast(f_number=n, wavelength=lam)
    return _out(_AIRY_FACTOR * np.asarray(lam) * np.asarray(n))


def airy_pattern(
    radius: ArrayLike, f_number: ArrayLike, wavelength: ArrayLike = GREEN_WAVELENGTH_MM
) -> float | NDArray[np.float64]:
    """Relative intensity ``(2 J1(x) / x)^2``, ``x = pi r / (lambda n)``, of the Airy pattern.

    The image of a point through a perfect circular aperture (Fraunhofer
    diffraction), normalized to 1 at the centre.  Its first zero is at
    ``radius = airy_diameter(n, wavelength) / 2``.

    Parameters
    ----------
    radius : float or array, >= 0
        Distance from the centre of the pattern on the sensor.
    f_number : float or array, > 0
    wavelength : float or array, > 0, optional
        Same unit as ``radius`` (default 550 nm in mm).

    Returns
    -------
    intensity : float or array in [0, 1]

    References
    ----------
    Born and Wolf (1975), in the module's References; notes §1.1, footnotes 2 and 4.

    Examples
    --------
    >>> airy_pattern(0.0, 8)
    1.0
    >>> bool(airy_pattern(airy_diameter(8) / 2, 8) < 1e-20)       # the first dark ring
    True
    """
    r = as_positive(radius, "radius", allow_zero=True)
    n = as_positive(f_number, "f_number")
    lam = as_positive(wavelength, "wavelength")
    _check_broadcast(radius=r, f_number=n, wavelength=lam)
    x = np.pi * np.asarray(r, dtype=float) / (np.asarray(lam) * np.asarray(n))
    safe = np.where(x == 0, 1.0, x)
    # 2 J1(x) / x -> 1 as x -> 0 (J1(x) ~ x / 2).
    amp = np.where(x == 0, 1.0, 2.0 * special.j1(safe) / safe)
    return _out(amp * amp)


def combined_blur(*diameters: ArrayLike) -> float | NDArray[np.float64]:
    """Total blur of several independent blurs, ``sqrt(sum d_i^2)`` (an approximation).

    Blurring twice convolves the two kernels, and the widths (standard
    deviations) of convolved kernels add in quadrature; treating each blur's
    diameter as proportional to its width gives this rule.  It is a rule of
    thumb, not an identity: a pillbox and an Airy pattern have different
    shapes, so a diameter is not exactly a multiple of a width for both.  It
    keeps the two limits right: whichever blur is much larger dominates.

    Parameters
    ----------
    *diameters : float or array, >= 0
        Blur diameters (e.g. ``circle_of_confusion`` and ``airy_diameter``),
        same unit; they broadcast.

    Returns
    -------
    total : float or array

    References
    ----------
    Born and Wolf (1975), in the module's References; notes §1.1, footnotes 2 and 4.

    Examples
    --------
    >>> combined_blur(0.03, 0.04)
    0.05
    """
    if not diameters:
        raise ValueError("combined_blur needs at least one diameter, got none")
    arrays = [as_positive(d, f"diameters[{i}]", allow_zero=True) for i, d in enumerate(diameters)]
    _check_broadcast(**{f"diameters[{i}]": a for i, a in enumerate(arrays)})
    return _out(np.sqrt(sum(np.square(np.asarray(a, dtype=float)) for a in arrays)))


def diffraction_limit_f_number(
    blur: ArrayLike, wavelength: ArrayLike = GREEN_WAVELENGTH_MM
) -> float | NDArray[np.float64]:
    """F-number at which the Airy disk alone is ``blur`` wide: ``blur / (2.44 lambda)``.

    Past this f-number stopping down makes every point blurrier than
    ``blur``, whatever the focus.  With ``blur`` the acceptable circle of
    confusion it is the end of the usable apertures; with ``blur`` two pixel
    pitches it is where diffraction starts to cost resolution on the sensor.

    Parameters
    ----------
    blur : float or array, > 0
        Blur diameter, same unit as ``wavelength``.
    wavelength : float or array, > 0, optional

    Returns
    -------
    n : float or array

    References
    ----------
    Born and Wolf (1975), in the module's References; notes §1.1, footnotes 2 and 4.

    Examples
    --------
    >>> round(diffraction_limit_f_number(0.02), 1)      # a 0.02 mm tolerance, green light
    14.9
    """
    b = as_positive(blur, "blur")
    lam = as_positive(wavelength, "wavelength")
    _check_broadcast(blur=b, wavelength=lam)
    return _out(np.asarray(b) / (_AIRY_FACTOR * np.asarray(lam)))


def sharpest_f_number(
    focal_length: ArrayLike,
    focus_distance: ArrayLike,
    object_distance: ArrayLike,
    wavelength: ArrayLike = GREEN_WAVELENGTH_MM,
) -> tuple[float | NDArray[np.float64], float | NDArray[np.float64]]:
    """F-number that makes a point at ``object_distance`` sharpest, defocus and diffraction combined.

    The circle of confusion is ``A / n`` (``A = circle_of_confusion(f, 1, s,
    d)``) and the Airy disk ``B n`` (``B = 2.44 lambda``), so
    ``combined_blur = sqrt(A^2 / n^2 + B^2 n^2)``, smallest at
    ``n = sqrt(A / B)``, where both blurs are equal and the total is
    ``sqrt(2 A B)``.  A wider aperture there is limited by defocus, a
    narrower one by diffraction.

    Parameters
    ----------
    focal_length : float or array, > 0
    focus_distance : float or array, > focal_length, may be inf
    object_distance : float or array, > 0, may be inf, != focus_distance
        A point on the focused plane has no defocus, and the widest aperture
        is sharpest for it.
    wavelength : float or array, > 0, optional
        Same unit as the lengths.

    Returns
    -------
    n, blur : float or array
        The best f-number and the combined blur diameter there.

    References
    ----------
    Born and Wolf (1975), in the module's References; notes §1.1, footnotes 2 and 4.

    Examples
    --------
    50 mm lens focused at 1.5 m, a point at 1.12 m (the f/29 near limit that
    notebook 01 computes without diffraction): no aperture blurs it by less
    than 0.04 mm, twice the 0.02 mm tolerance.

    >>> n, blur = sharpest_f_number(50.0, 1500.0, 1122.0)
    >>> round(n, 1), round(blur, 4)
    (20.8, 0.0395)
    """
    a_unit = np.asarray(circle_of_confusion(focal_length, 1.0, focus_distance, object_distance))
    if np.any(a_unit == 0):
        raise ValueError(
            "object_distance must differ from focus_distance (a point in focus has "
            "no defocus blur: the widest aperture is then the sharpest)"
        )
    lam = as_positive(wavelength, "wavelength")
    b = _AIRY_FACTOR * np.asarray(lam)
    _check_broadcast(blur=a_unit, wavelength=lam)
    return _out(np.sqrt(a_unit / b)), _out(np.sqrt(2.0 * a_unit * b))


def pinhole_blur(
    diameter: ArrayLike,
    distance: ArrayLike,
    wavelength: ArrayLike = GREEN_WAVELENGTH_MM,
    object_distance: ArrayLike = np.inf,
) -> tuple[float | NDArray[np.float64], float | NDArray[np.float64], float | NDArray[np.float64]]:
    """Blur of a pinhole camera: the geometric shadow and diffraction combined (introduction).

    A pinhole of diameter ``a`` with the sensor ``v`` behind it lets a cone of
    rays from a point at distance ``d`` through, which lights a disc of
    diameter ``a (1 + v / d)`` (similar triangles): a large pinhole blurs.  A
    small one diffracts: its Airy disk is ``2.44 lambda v / a`` wide (the
    f-number of a pinhole is ``v / a``).  The total is ``combined_blur`` of
    the two, and the light gathered falls as ``a^2``: no pinhole is both
    sharp and bright, and as ``a -> 0`` the image is lost to diffraction and
    darkness at once (footnote 2).

    Parameters
    ----------
    diameter : float or array, > 0
        Pinhole diameter ``a``.
    distance : float or array, > 0
        Pinhole-to-sensor distance ``v``.
    wavelength : float or array, > 0, optional
    object_distance : float or array, > 0, may be inf, optional
        Distance ``d`` of the scene point (default infinity).

    Returns
    -------
    geometric, diffraction, total : float or array
        The three blur diameters, same unit.

    References
    ----------
    Born and Wolf (1975), in the module's References; notes §1.1, footnotes 2 and 4.

    Examples
    --------
    A shoebox camera, 100 mm deep: a 0.5 mm hole blurs by its size, a 0.05 mm
    hole by diffraction.

    >>> print(np.round(pinhole_blur([0.5, 0.05], 100.0)[2], 3))
    [0.567 2.684]
    """
    a = as_positive(diameter, "diameter")
    v = as_positive(distance, "distance")
    lam = as_positive(wavelength, "wavelength")
    d = as_positive(object_distance, "object_distance", allow_inf=True)
    _check_broadcast(diameter=a, distance=v, wavelength=lam, object_distance=d)
    a, v, lam, d = (np.asarray(x, dtype=float) for x in (a, v, lam, d))
    geometric = a * (1.0 + v / d)
    diffraction = _AIRY_FACTOR * lam * v / a
    return _out(geometric), _out(diffraction), _out(np.hypot(geometric, diffraction))


def best_pinhole_diameter(
    distance: ArrayLike, wavelength: ArrayLike = GREEN_WAVELENGTH_MM, object_distance: ArrayLike = np.inf
) -> float | NDArray[np.float64]:
    """Pinhole diameter of least total blur, ``sqrt(2.44 lambda v / (1 + v / d))``.

    ``pinhole_blur``'s total ``sqrt((a k)^2 + (B / a)^2)`` with ``k = 1 + v/d``
    and ``B = 2.44 lambda v`` is smallest where both terms are equal,
    ``a = sqrt(B / k)`` (Lord Rayleigh's rule, up to the constant).

    Parameters
    ----------
    distance : float or array, > 0
        Pinhole-to-sensor distance ``v``.
    wavelength : float or array, > 0, optional
    object_distance : float or array, > 0, may be inf, optional

    Returns
    -------
    a : float or array
        Best diameter, same unit.

    References
    ----------
    Born and Wolf (1975), in the module's References; notes §1.1, footnotes 2 and 4.

    Examples
    --------
    >>> round(best_pinhole_diameter(100.0), 3)           # mm, a 100 mm deep box
    0.366
    """
    v = as_positive(distance, "distance")
    lam = as_positive(wavelength, "wavelength")
    d = as_positive(object_distance, "object_distance", allow_inf=True)
    _check_broadcast(distance=v, wavelength=lam, object_distance=d)
    v, lam, d = (np.asarray(x, dtype=float) for x in (v, lam, d))
    return _out(np.sqrt(_AIRY_FACTOR * lam * v / (1.0 + v / d)))


# --------------------------------------------------------------------------------------
# Motion blur (§1.1: why fast subjects need wide apertures and short exposures)
# --------------------------------------------------------------------------------------


def motion_blur_length(
    speed: ArrayLike, exposure_time: ArrayLike, object_distance: ArrayLike, focal_length: ArrayLike
) -> float | NDArray[np.float64]:
    """Length of the streak a moving point draws on the sensor during the exposure (§1.1).

    A point at distance ``d`` moving at ``speed`` parallel to the image plane
    travels ``speed * t`` in the exposure time ``t``; the lens, focused on it,
    magnifies by ``z_i / d = f / (d - f)`` (thin lens), so the streak is
    ``speed * t * f / (d - f)`` long.  Halving the exposure halves the streak
    but needs one stop wider aperture (or twice the gain) for the same image
    brightness: the sports photographer's bargain.

    Parameters
    ----------
    speed : float or array, >= 0
        Speed across the line of sight (length unit per time unit).
    exposure_time : float or array, >= 0
        Exposure, same time unit.
    object_distance : float or array, > focal_length
    focal_length : float or array, > 0

    Returns
    -------
    length : float or array
        Streak length on the sensor, same length unit.

    Examples
    --------
    A runner at 10 m/s, 20 m away, 200 mm lens, 1/500 s: 0.2 mm, about 33
    pixels of 6 micrometres.

    >>> round(motion_blur_length(10_000.0, 1 / 500, 20_000.0, 200.0), 3)
    0.202
    """
    v = as_positive(speed, "speed", allow_zero=True)
    t = as_positive(exposure_time, "exposure_time", allow_zero=True)
    d = as_positive(object_distance, "object_distance")
    f = as_positive(focal_length, "focal_length")
    _check_broadcast(speed=v, exposure_time=t, object_distance=d, focal_length=f)
    _require_beyond_focal_length(d, f, "object_distance")
    v, t, d, f = (np.asarray(x, dtype=float) for x in (v, t, d, f))
    return _out(v * t * f / (d - f))


def motion_blur(image: ArrayLike, length: float, angle: float = 0.0) -> NDArray[np.float64]:
    """Blur an image by straight-line motion of ``length`` pixels at ``angle`` (§1.1).

    Moving at constant speed during the exposure, each scene point spreads
    its light evenly along a segment: the image is convolved with a normalized
    line kernel.  The kernel is drawn by sampling the segment at 8 points per
    pixel and spreading each sample bilinearly, so fractional lengths and any
    angle are handled; the kernel's spread along the motion is that of the
    segment, ``length^2 / 12``, plus at most 1/6 pixel^2 from the bilinear spreading.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array
    length : float, >= 0
        Streak length in pixels (``motion_blur_length / pixel_pitch``);
        0 leaves the image unchanged.
    angle : float, optional
        Direction of motion in radians, counterclockwise from the column
        (``xi_1``) axis as seen on screen (rows grow downward).

    Returns
    -------
    blurred : float64 array, same shape

    Examples
    --------
    >>> img = np.zeros((9, 9)); img[4, 4] = 1.0
    >>> out = motion_blur(img, 4.0)                      # horizontal streak
    >>> bool(np.allclose(out.sum(), 1.0)), bool(np.all(out[[3, 5]] < 1e-12))
    (True, True)
    """
    img = as_float_array(image, "image")
    if img.ndim not in (2, 3) or min(img.shape[:2]) < 1:
        raise ValueError(f"image must have shape (H, W) or (H, W, C), got {tuple(img.shape)}")
    ln = as_finite_scalar(length, "length")
    if ln < 0:
        raise ValueError(f"length must be >= 0 (pixels), got {ln:g}")
    th = as_finite_scalar(angle, "angle")
    if ln == 0:
        return img.astype(np.float64, copy=True)
    half = int(np.ceil(ln / 2)) + 1
    samples = max(int(np.ceil(8 * ln)), 2)
    # Midpoints of equal sub-segments: the samples' spread matches the segment's.
    t = ((np.arange(samples) + 0.5) / samples - 0.5) * ln
    x = half + t * np.cos(th)
    y = half - t * np.sin(th)  # rows grow downward
    kernel = np.zeros((2 * half + 1, 2 * half + 1))
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    for dy, dx, w in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)), (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
        np.add.at(kernel, (y0 + dy, x0 + dx), w)
    kernel /= kernel.sum()
    work = img.astype(np.float64, copy=False)
    if work.ndim == 2:
        return ndimage.convolve(work, kernel, mode="nearest")
    return np.stack([ndimage.convolve(work[..., ch], kernel, mode="nearest") for ch in range(work.shape[2])], axis=-1)
