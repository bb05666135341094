"""Steps 1-2 of the checkerboard detector (§2.2, Imaging): saddle candidates and their verification.

The candidates are found on a pyramid level (see :mod:`.detector`) whose pixels
are the unit of every constant below, so the tests follow the board's size in the
picture rather than fixed full-resolution pixel counts.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy import ndimage
from skimage.feature import hessian_matrix

from .._validate import as_positive_scalar
from ._image import _as_image, _block_mean, _scratch

__all__ = ["saddle_response"]

_RING_SAMPLES = 32  # even, so that every ring sample has its opposite

#: Smoothing of the level before the Hessian, level pixels: enough to merge the two
#: diagonal edge responses of a sharp corner into one saddle, small beside a cell of
#: the smallest board worth finding (about 8 level pixels).
SMOOTH_SIGMA = 1.5
#: Local contrast normalisation: mean and spread over a Gaussian of this fraction of
#: the level's larger side (a few cells), so that a spotlight, an illumination ramp or a
#: gamma curve leave every cell corner with about the same contrast (CLAHE's role for
#: mrgingham, CALIB_CB_NORMALIZE_IMAGE for OpenCV).
NORMALISE_FRACTION = 0.02
NORMALISE_MIN_SIGMA = 8.0
#: Floor of the local spread, as a fraction of its 90th percentile, so that flat walls
#: and the board's margin are not blown up to full contrast noise.
SPREAD_FLOOR = 0.2
SPREAD_PERCENTILE = 90
#: Non-maximum suppression radius of the saddle response, level pixels.
PEAK_RADIUS = 2
#: Saddle responses below this fraction of the strongest (its 99.5th percentile, so
#: that one sharp outlier cannot set the scale) are not candidates.
RESPONSE_FRACTION = 0.01
RESPONSE_PERCENTILE = 99.5
#: Radius of the ring on which point symmetry is tested, level pixels: outside the
#: smoothed core of the corner, inside the four cells around it.
RING_RADIUS = 3.5
#: The ring's centre is moved by up to this much (level pixels) and the best symmetry
#: kept: a candidate at an integer peak can be 0.7 px from the corner, where the odd
#: part of a sharp corner is already large.
RING_SHIFT = 0.5
#: Largest rms odd part over rms even part of a cell corner (0 for an ideal one; an
#: L-shaped border corner or an edge scores about 1).
ODD_MAX = 0.5
#: Fraction of ring samples below the ring mean (1/2 for four cells).
BALANCE_RANGE = (0.3, 0.7)
#: Largest distance of the centre value from the ring mean, in units of contrast
#: (loose: sharpened cameras draw a dark undershoot through the corner).
CENTRE_MAX = 1.2
#: Smallest contrast, as a fraction of the 90th percentile of the symmetric
#: candidates' contrast.
CONTRAST_FRACTION = 0.15
CONTRAST_PERCENTILE = 90
#: A first look at the unshifted ring drops the clear non-corners before the nine-shift
#: test: it allows PRESCREEN_ODD times ODD_MAX and BALANCE_SLACK around BALANCE_RANGE
#: (an unshifted ring 0.7 px off the corner scores up to about twice the shifted one).
PRESCREEN_ODD = 2.0
BALANCE_SLACK = 0.1


def saddle_response(image, sigma=1.5):
    """Saddle strength ``max(0, -det H)`` of the Gaussian-smoothed image (step 1 of the detector).

    Part of measuring the ``xi_n`` of a checkerboard (§2.2, Imaging): the cell
    corners are the features, and this map is where the search for them starts.
    ``H`` is the Hessian of the image smoothed at scale ``sigma``; it is
    positive at X-shaped cell corners, where the intensity curves up along
    one diagonal and down along the other, and about four times weaker at
    the L-shaped corners of the board's border.

    Parameters
    ----------
    image : (H, W) array_like
        Grey image, indexed ``image[row, column]`` (integer images are scaled
        to [0, 1] by their dtype's maximum).
    sigma : float, > 0
        Smoothing scale in pixels.

    Returns
    -------
    response : (H, W) ndarray, >= 0
        ``max(0, -det H)`` at every pixel; zero where the intensity is not a saddle.

    Examples
    --------
    >>> img = np.zeros((21, 21)); img[:10, :10] = img[10:, 10:] = 1.0   # corner at (9.5, 9.5)
    >>> r = saddle_response(img, 1.5)
    >>> np.unravel_index(np.argmax(r), r.shape) in [(9, 9), (9, 10), (10, 9), (10, 10)]
    True
    """
    img = _as_image(image)
    sigma = as_positive_scalar(sigma, "sigma")
    Hrr, Hrc, Hcc = hessian_matrix(img, sigma=sigma, order="rc", mode="nearest", use_gaussian_derivatives=False)
    return np.maximum(Hrc * Hrc - Hrr * Hcc, 0.0)


_UNIT = np.stack(
    [
        np.cos(2 * np.pi * np.arange(_RING_SAMPLES) / _RING_SAMPLES),
        np.sin(2 * np.pi * np.arange(_RING_SAMPLES) / _RING_SAMPLES),
    ],
    axis=-1,
)  # (K, 2) directions of the ring samples
_SHIFTS = np.stack(np.meshgrid(*[RING_SHIFT * np.array([-1.0, 0.0, 1.0])] * 2), -1).reshape(-1, 2)  # (9, 2)
_UNSHIFTED = 4  # _SHIFTS[4] is (0, 0)
_MOVED = np.delete(np.arange(len(_SHIFTS)), _UNSHIFTED)


def _ring_scores(smooth, xi, radius=RING_RADIUS, with_mean=False):
    """Point symmetry, contrast and balance of the intensity on a ring around each point.

    Returns ``(odd_ratio, contrast, balance, centre_offset)``: the rms of the
    odd part over the rms of the even part (about 0 at a cell corner), the rms of
    the even part, the fraction of ring samples below the ring mean (about 1/2),
    and how far the centre value is from the ring mean, in units of contrast;
    ``with_mean=True`` adds the ring mean. ``xi`` is ``(N, 2)``; ``radius`` a scalar
    or ``(N,)``.
    """
    xi = np.asarray(xi, float)
    radius = np.broadcast_to(np.asarray(radius, float), (len(xi),))[:, None]
    out = np.empty((5, len(xi)))
    for sl in _point_blocks(len(xi), _RING_SAMPLES):
        x, rad = xi[sl], radius[sl]
        v = _ring_samples(smooth, x[:, :1] + rad * _UNIT[:, 0], x[:, 1:] + rad * _UNIT[:, 1])
        mean, contrast, odd_rms = _symmetry(v)
        with np.errstate(divide="ignore", invalid="ignore"):
            out[0, sl] = np.where(contrast > 0, odd_rms / contrast, np.inf)
            out[3, sl] = np.abs(_ring_samples(smooth, x[:, 0], x[:, 1]) - mean) / contrast
        out[1, sl] = contrast
        out[2, sl] = (v < mean[:, None]).mean(axis=1)
        out[4, sl] = mean
    return tuple(out if with_mean else out[:4])


def _best_ring_scores(smooth, xi, radius=RING_RADIUS, unshifted=None):
    """:func:`_ring_scores` at the most symmetric of 3 x 3 shifts of the ring's centre (by ``RING_SHIFT``).

    Returns the scores and the shifted points. The scores are taken from the nine
    rings already sampled (not from a tenth look at the best one), with the ring
    coordinates summed in :func:`_ring_scores`' order, so that they are the same numbers.
    ``unshifted``, the odd ratio, mean, contrast and balance of the rings at ``xi`` itself
    (from :func:`_ring_scores`), saves sampling those again: the same numbers.
    """
    xi = np.asarray(xi, float)
    radius = np.broadcast_to(np.asarray(radius, float), (len(xi),))
    # Per point and shift: odd ratio, mean, contrast, balance.
    scores = np.empty((4, len(xi), len(_SHIFTS)))
    shifts = np.arange(len(_SHIFTS))
    if unshifted is not None:
        scores[:, :, _UNSHIFTED] = unshifted
        shifts = _MOVED
    for sl in _point_blocks(len(xi), len(shifts) * _RING_SAMPLES):
        x, rad = xi[sl], radius[sl, None]
        # (n, shifts, K): the ring around each point moved by each shift, as (point + shift) + ring.
        c = (x[:, None, :1] + _SHIFTS[shifts, :1]) + (rad * _UNIT[:, 0])[:, None, :]
        r = (x[:, None, 1:] + _SHIFTS[shifts, 1:]) + (rad * _UNIT[:, 1])[:, None, :]
        v = _ring_samples(smooth, c, r)
        mean, contrast, odd_rms = _symmetry(v)
        with np.errstate(divide="ignore", invalid="ignore"):
            scores[0, sl][:, shifts] = np.where(contrast > 0, odd_rms / contrast, np.inf)
        scores[1, sl][:, shifts], scores[2, sl][:, shifts] = mean, contrast
        scores[3, sl][:, shifts] = (v < mean[..., None]).mean(axis=-1)
    n = np.arange(len(xi))
    best = np.argmin(scores[0], axis=1)
    odd, mean, contrast, balance = scores[:, n, best]
    pts = xi + _SHIFTS[best]
    mean, contrast = mean.astype(smooth.dtype), contrast.astype(smooth.dtype)  # exact: as they were computed
    with np.errstate(divide="ignore", invalid="ignore"):
        centre = np.abs(_ring_samples(smooth, pts[:, 0], pts[:, 1]) - mean) / contrast
    return (odd, contrast, balance, centre), pts


#: Ring samples per block of the ring tests. A level's candidates take some 10^5 samples;
#: as one set of arrays, each temporary is a fresh mapping of the allocator, whose page
#: faults cost more than the arithmetic; in small blocks, numpy's per-call overhead
#: dominates. Blocks of about this many samples (float64 temporaries of 128 kB) were the
#: fastest measured on OpenCV's 640 x 480 samples (8192: 31 ms a photo, 32768: 29 ms,
#: 65536: 33 ms; with the level's buffers kept from call to call, 16384 left the ring
#: tests some 300 page faults a photo fewer than 32768, about 0.5 ms).
_BLOCK_SAMPLES = 16384


def _point_blocks(n, per_point):
    """Slices of ``range(n)`` of about ``_BLOCK_SAMPLES / per_point`` points each."""
    step = max(1, _BLOCK_SAMPLES // per_point)
    return [slice(a, a + step) for a in range(0, n, step)]


def _ring_samples(smooth, c, r):
    """Bilinear samples of ``smooth`` at columns ``c`` and rows ``r`` (float arrays of one shape), clamped
    at the border; in the precision of ``smooth``.

    The ring tests' sampler: :func:`._image._bilinear` with the index arithmetic done once
    and the four neighbours taken from shifted views of the flat image, which matters for
    the 10^5 samples of a level's candidates.
    """
    H, W = smooth.shape
    c = np.clip(c, 0, W - 1.000001)
    r = np.clip(r, 0, H - 1.000001)
    c0, r0 = c.astype(np.intp), r.astype(np.intp)  # truncation is the floor: both are >= 0
    fc = np.subtract(c, c0, out=c).astype(smooth.dtype)
    fr = np.subtract(r, r0, out=r).astype(smooth.dtype)
    i = np.multiply(r0, W, out=r0)
    i += c0
    flat = smooth.ravel()
    top, right = np.take(flat, i), np.take(flat[1:], i)
    bottom, corner = np.take(flat[W:], i), np.take(flat[W + 1 :], i)
    # top + fc (right - top), and the same below, then the blend of the two rows; in place.
    right -= top
    right *= fc
    top += right
    corner -= bottom
    corner *= fc
    bottom += corner
    bottom -= top
    bottom *= fr
    top += bottom
    return top


def _symmetry(v):
    """Ring mean, contrast (rms of the even part) and rms of the odd part of ring samples ``(..., K)``.

    The even and odd parts pair each sample with its opposite, half a ring on: each
    pair is counted once (both halves of the ring give the same squares).
    """
    h = v.shape[-1] // 2
    s = v[..., :h] + v[..., h:]  # twice the even part plus twice the mean
    d = v[..., :h] - v[..., h:]  # twice the odd part
    mean = 0.5 * s.mean(axis=-1)
    s *= 0.5
    s -= mean[..., None]
    contrast = np.sqrt(np.einsum("...k,...k->...", s, s) / h)
    odd_rms = 0.5 * np.sqrt(np.einsum("...k,...k->...", d, d) / h)
    return mean, contrast, odd_rms


def _normalise(level, sigma=SMOOTH_SIGMA):
    """Local contrast normalisation of a pyramid level (``NORMALISE_FRACTION``), then ``sigma`` smoothing.

    Returns a float32 array of the level's shape: the ``"level"`` buffer of
    :func:`._image._scratch`, valid until the next call.
    """
    s = max(NORMALISE_MIN_SIGMA, NORMALISE_FRACTION * max(level.shape))
    # Single precision is plenty here and halves the traffic. Two full-size buffers are
    # worked on in place throughout, both kept from call to call: fresh full-size
    # temporaries cost page faults as well as passes.
    dev = _scratch("level", level.shape)
    np.copyto(dev, level, casting="same_kind")
    work = _wide_blur(dev, s, out=_scratch("work", level.shape))
    # The elementwise steps a chunk of rows at a time, so that each chunk's several
    # passes run in cache.
    for c in _row_chunks(dev.shape):
        dev[c] -= work[c]
        np.multiply(dev[c], dev[c], out=work[c])
    spread = _wide_blur(work, s, out=work)
    floor = SPREAD_FLOOR * np.percentile(np.sqrt(np.maximum(spread[::4, ::4], 0)), SPREAD_PERCENTILE) + 1e-12
    for c in _row_chunks(dev.shape):
        sp = spread[c]
        np.sqrt(np.maximum(sp, 0, out=sp), out=sp)
        np.maximum(sp, floor, out=sp)
        np.divide(dev[c], sp, out=dev[c])
    # Kept in single precision: the saddle response and the ring tests need no more.
    return _gaussian(dev, sigma, work)


def _row_chunks(shape):
    """Slices of the rows of an image of ``shape``, about ``4 _CHUNK`` pixels each (about 0.5 MB in float32)."""
    step = max(1, _CHUNK * 4 // shape[1])
    return [slice(a, a + step) for a in range(0, shape[0], step)]


def _gaussian(img, sigma, work):
    """``scipy.ndimage.gaussian_filter(img, sigma, mode="nearest", truncate=3.0)``, into ``img``; ``work`` is
    a scratch buffer of the same shape and type.

    scipy filters along the rows; along the columns its line-by-line loop is about
    twice as slow, so that pass is numpy's, on chunks of rows that stay in cache (each
    output row the weighted sum of its edge-clamped neighbours above and below).
    """
    r = int(3.0 * sigma + 0.5)  # scipy's radius for truncate=3.0
    w = np.exp(-0.5 * (np.arange(r + 1) / sigma) ** 2)
    w = (w / (2 * w.sum() - w[0])).astype(img.dtype)
    ndimage.gaussian_filter1d(img, sigma, axis=1, mode="nearest", truncate=3.0, output=work)
    H, W = img.shape
    rows = np.clip(np.arange(-r, H + r), 0, H - 1)
    chunks = _row_chunks(img.shape)
    step = chunks[0].stop
    for c in chunks:
        o = img[c]
        n = len(o)
        # The chunk's rows and r more on each side: a view of ``work`` inside the image, a
        # copy with the edge rows repeated at its top and bottom.
        if c.start >= r and c.start + n + r <= H:
            block = work[c.start - r : c.start + n + r]
        else:
            near = rows[c.start : c.start + n + 2 * r]
            block = np.take(work, near, axis=0, out=_scratch("rows", (step + 2 * r, W), img.dtype)[: n + 2 * r])
        pair = _scratch("chunk", (step, W), img.dtype)[:n]
        np.multiply(block[r : r + n], w[0], out=o)
        for k in range(1, r + 1):
            np.add(block[r - k : r - k + n], block[r + k : r + k + n], out=pair)
            pair *= w[k]
            o += pair
    return img


def _wide_blur(img, s, out=None):
    """A Gaussian blur of large ``s``, computed on a block mean of step ``s / 4`` and interpolated back.

    Local statistics over several cells need no pixel accuracy, and this is an
    order of magnitude cheaper than the full-resolution filter. ``out`` (of
    ``img``'s shape and type) may be ``img`` itself: it is read only at the start.
    """
    b = max(1, int(s // 4))
    H, W = img.shape
    small = ndimage.gaussian_filter(_block_mean_edge(img, b), s / b, mode="nearest", truncate=3.0)
    # Columns first, on the small array (no gathers: strided runs, see _upsample_linear).
    cols = _upsample_linear(small, W, b, 1, _scratch("upsampled", (small.shape[0], W)))
    return _upsample_linear(cols, H, b, 0, out)


def _block_mean_edge(img, b):
    """:func:`._image._block_mean` of ``img`` padded with its edge values to whole blocks.

    Only the strips of partial blocks are padded (a padded copy of the whole level
    would cost a full pass and its page faults); the sums are those of the padded image.
    """
    H, W = img.shape
    if H % b == 0 and W % b == 0:
        return _block_mean(img, b)
    out = np.empty((-(-H // b), -(-W // b)), img.dtype)
    H0, W0 = H - H % b, W - W % b
    pad = ((0, -H % b), (0, -W % b))
    out[: H0 // b, : W0 // b] = _block_mean(img, b)
    if W % b:
        out[:, -1:] = _block_mean(np.pad(img[:, W0:], pad, mode="edge"), b)
    if H % b:
        out[-1:, :] = _block_mean(np.pad(img[H0:, :], pad, mode="edge"), b)
    return out


#: A quarter of the pixels per row chunk of the level's full-size passes (normalisation,
#: Gaussian columns, saddles, peaks): each chunk's temporaries stay small, and few
#: enough chunks that numpy's per-call overhead stays small (measured when the linear
#: upsampling was chunked too, on OpenCV's 640 x 480 samples: 16384 and 24576 about
#: 0.7 ms a photo slower, 65536 about 2 ms slower).
_CHUNK = 32768


def _upsample_linear(a, n, b, axis, out=None):
    """Linear interpolation of ``a`` along ``axis`` from block centres of step ``b`` to ``n`` pixels.

    ``lo + fx (hi - lo)`` with ``hi - lo`` taken from the differences of ``a``, written
    into ``out`` (not a matrix product, which hands a 640 x 480 level to multithreaded
    BLAS and then waits for it on a busy machine). Every ``b``-th output row (or
    column) has the same weight and the next source row (:func:`_upsampling_runs`),
    so each such run is two passes over slices, with no gathered copies.
    """
    m = a.shape[axis]
    shape = list(a.shape)
    shape[axis] = n
    out = np.empty(shape, a.dtype) if out is None else out
    if m == 1:
        out[...] = a
        return out
    d = np.diff(a, axis=axis)  # a[x0 + 1] - a[x0] for every x0 <= m - 2
    for dst, src, f in _upsampling_runs(n, m, b, a.dtype):
        at, of = (dst, src) if axis == 0 else (np.s_[:, dst], np.s_[:, src])
        o = out[at]
        np.multiply(d[of], f, out=o)
        o += a[of]
    return out


def _upsampling_weights(n, m, b, dtype):
    """Source index ``x0`` (into ``m`` block centres of step ``b``) and weight ``fx`` of each of ``n`` pixels."""
    x = np.clip((np.arange(n) - 0.5 * (b - 1)) / b, 0, m - 1)
    x0 = np.minimum(np.floor(x).astype(np.intp), max(m - 2, 0))
    return x0, (x - x0).astype(dtype)


@functools.lru_cache(maxsize=32)
def _upsampling_runs(n, m, b, dtype):
    """:func:`_upsampling_weights` as runs ``(out_slice, src_slice, weight)``, covering every output pixel once.

    A run is a slice of output pixels ``b`` apart with one weight and source indices
    going up by one (the interior of each of the ``b`` phases; a few short runs at the
    ends, where the positions are clamped), so that ``d[src] * weight + a[src]`` is that
    run's output, the same numbers as pixel by pixel.
    """
    x0, fx = _upsampling_weights(n, m, b, dtype)
    runs = []
    for p in range(min(b, n)):
        i = np.arange(p, n, b)
        k, f = x0[i], fx[i]
        cut = np.flatnonzero((np.diff(k) != 1) | (f[1:] != f[:-1])) + 1
        for s, e in zip([0, *cut.tolist()], [*cut.tolist(), len(i)]):
            runs.append((slice(int(i[s]), int(i[e - 1]) + 1, b), slice(int(k[s]), int(k[s]) + e - s), f[s]))
    return tuple(runs)


def _saddles(smooth):
    """``max(0, -det H)`` of an already smoothed image, with central differences (cheap, and enough here).

    Computed a chunk of rows at a time (each chunk's passes run in cache), the
    operations in the order of the plain expressions ``Hrc * Hrc - Hrr * Hcc``; zero on
    the border, where a difference lacks a neighbour. The result is the ``"saddles"``
    buffer of :func:`._image._scratch`, valid until the next call.
    """
    s = smooth
    R = _scratch("saddles", s.shape, s.dtype)
    R[0], R[-1], R[:, 0], R[:, -1] = 0, 0, 0, 0
    H, W = s.shape
    chunks = _row_chunks(s.shape)
    step = chunks[0].stop
    for c in chunks:
        a, b = max(c.start, 1), min(c.stop, H - 1)
        if a >= b:
            continue
        up, mid, down = s[a - 1 : b - 1], s[a:b], s[a + 1 : b + 1]
        # Hrr = s[r+1] - 2 s[r] + s[r-1], then Hrr * Hcc; Hcc on the inner columns.
        A = np.multiply(mid, -2, out=_scratch("chunk", (step, W), s.dtype)[: b - a])
        A += down
        A += up
        B = np.multiply(mid[:, 1:-1], -2, out=_scratch("inner chunk", (step, W - 2), s.dtype)[: b - a])
        B += mid[:, 2:]
        B += mid[:, :-2]
        A[:, 1:-1] *= B
        # Hrc on the inner columns, into B.
        np.subtract(down[:, 2:], down[:, :-2], out=B)
        B -= up[:, 2:]
        B += up[:, :-2]
        B *= 0.25
        B *= B
        B -= A[:, 1:-1]
        np.maximum(B, 0.0, out=R[a:b, 1:-1])
    return R


def _max_filter(R, r, out=None, work=None):
    """The maximum of ``R >= 0`` over ``(2 r + 1)^2`` squares (zero outside), by shifted slices.

    The same as ``ndimage.maximum_filter(R, 2 * r + 1, mode="constant")``, about three
    times faster for the small radius used here. ``out`` and ``work``, arrays of
    ``R``'s shape and type, take the result and the pass along the columns (fresh ones
    if not given).
    """
    src = R
    for axis, acc in ((0, np.empty_like(R) if work is None else work), (1, np.empty_like(R) if out is None else out)):
        np.copyto(acc, src)
        a, b = np.moveaxis(acc, axis, 0), np.moveaxis(src, axis, 0)
        for k in range(1, r + 1):
            np.maximum(a[k:], b[:-k], out=a[k:])
            np.maximum(a[:-k], b[k:], out=a[:-k])
        src = acc
    return src


def _peaks(R, r):
    """``(R == _max_filter(R, r)) & (R > 0)``, a chunk of rows at a time (with ``r`` rows more on each side
    for the filter), so that no full-size copy of ``R`` is made. The result is the ``"peaks"`` buffer
    of :func:`._image._scratch`, valid until the next call."""
    H, W = R.shape
    peak = _scratch("peaks", R.shape, bool)
    chunks = _row_chunks(R.shape)
    size = (chunks[0].stop + 2 * r, W)
    for c in chunks:
        lo, hi = max(c.start - r, 0), min(c.stop + r, H)
        Rc = R[c]
        out, work = _scratch("maxima", size, R.dtype)[: hi - lo], _scratch("column maxima", size, R.dtype)[: hi - lo]
        M = _max_filter(R[lo:hi], r, out, work)[c.start - lo : c.start - lo + len(Rc)]
        np.equal(Rc, M, out=peak[c])
        peak[c] &= np.greater(Rc, 0, out=_scratch("positive", size, bool)[: len(Rc)])
    return peak


def _candidates(smooth, max_candidates, mask=None, radius=RING_RADIUS):
    """Verified corner candidates on a normalised, smoothed level.

    Returns ``(P, contrast, odd)``: points ``(col, row)`` in level pixels (sub-pixel
    peaks of the saddle response, *not* refined: the lattice is built on these and
    the refinement runs once at the end), their ring contrast and odd ratio.
    """
    R = _saddles(smooth)
    peak = _peaks(R, PEAK_RADIUS)
    b = PEAK_RADIUS + 1
    peak[:b], peak[-b:], peak[:, :b], peak[:, -b:] = False, False, False, False
    if mask is not None:
        peak &= mask
    # Flat indices, then rows and columns: a quarter of the time of np.nonzero on the mask.
    at = np.flatnonzero(peak)
    rr, cc = np.divmod(at, peak.shape[1])
    val = R.ravel()[at]
    if not len(val):
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0)
    keep = val > RESPONSE_FRACTION * np.percentile(val, RESPONSE_PERCENTILE)
    rr, cc, val = rr[keep], cc[keep], val[keep]
    if len(val) > max_candidates:
        top = np.argpartition(-val, max_candidates)[:max_candidates]
        rr, cc = rr[top], cc[top]
    # Quadratic peak interpolation: positions within about 0.3 px, good for the lattice.
    c0, cm, cp = (R[rr, cc + k].astype(float) for k in (0, -1, 1))
    rm, rp = (R[rr + k, cc].astype(float) for k in (-1, 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        dc = np.clip(np.nan_to_num(0.5 * (cm - cp) / (cm - 2 * c0 + cp)), -0.5, 0.5)
        dr = np.clip(np.nan_to_num(0.5 * (rm - rp) / (rm - 2 * c0 + rp)), -0.5, 0.5)
    P = np.stack([cc + dc, rr + dr], axis=-1).astype(float)
    # A cheap first look at the ring, unshifted, drops the clear non-corners.
    odd0, contrast0, bal0, _, mean0 = _ring_scores(smooth, P, radius, with_mean=True)
    near = (
        (odd0 < PRESCREEN_ODD * ODD_MAX)
        & (bal0 > BALANCE_RANGE[0] - BALANCE_SLACK)
        & (bal0 < BALANCE_RANGE[1] + BALANCE_SLACK)
    )
    P = P[near]
    # The unshifted rings are one of the nine of the full test.
    unshifted = (odd0[near], mean0[near], contrast0[near], bal0[near])
    (odd, contrast, balance, centre), _ = _best_ring_scores(smooth, P, radius, unshifted)
    good = (odd < ODD_MAX) & (balance > BALANCE_RANGE[0]) & (balance < BALANCE_RANGE[1]) & (centre < CENTRE_MAX)
    if good.any():
        good &= contrast >= CONTRAST_FRACTION * np.percentile(contrast[good], CONTRAST_PERCENTILE)
    return P[good], contrast[good], odd[good]
