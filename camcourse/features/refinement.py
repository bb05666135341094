"""Step 4 of the checkerboard detector (§2.2, Imaging): sub-pixel corner refinement."""

from __future__ import annotations

import functools

import numpy as np
from scipy import ndimage
from skimage.filters import gaussian

from .._validate import as_int_in_range, as_points, as_positive_scalar
from ._image import _as_image, _sample

__all__ = ["refine_corners"]


def refine_corners(image, xi, window=5, *, sigma=1.5, max_iterations=20, tol=1e-3):
    """Sub-pixel corner positions from the gradient-orthogonality condition (step 4).

    The last step of measuring checkerboard features (§2.2, Imaging), where the
    notes fit lines or curves to the cell boundaries; this condition uses the same
    gradient information, locally around each corner (see References).
    Near a corner where straight edges meet at ``q``, the gradient ``g_p`` at
    any pixel ``p`` on an edge is perpendicular to the edge, hence to
    ``q - p``; where the gradient is small the condition holds trivially.
    Weighting every sample with a Gaussian of the distance to ``q`` and
    minimizing ``sum w (g_p . (q - p))^2`` gives the 2 x 2 linear system
    ``(sum w g g^T) q = sum w g g^T p``. The window is sampled symmetrically
    around the current ``q`` (cubic-spline interpolation of the gradient) and the
    solve is repeated until ``q`` moves less than ``tol`` pixels. Because the
    four cells around a checkerboard corner are point-symmetric, the true
    corner is a fixed point of this iteration for any symmetric blur.

    Parameters
    ----------
    image : (H, W) array_like
        Grey image, indexed ``image[row, column]``.
    xi : (N, 2) array_like
        Initial corner estimates ``(col, row)``, within about ``window / 2`` pixels.
    window : int or (N,) array of int, >= 2
        Half-width of the square window, pixels; keep it below about 0.45 of the
        distance to the neighbouring corners.
    sigma : float, > 0
        Smoothing before differentiation, pixels.
    max_iterations : int
        Largest number of solves per corner.
    tol : float
        Convergence threshold on the update, pixels.

    Returns
    -------
    xi : (N, 2) ndarray
        Refined corners ``(col, row)``, pixels. A corner whose update would
        leave its window keeps its previous estimate.

    References
    ----------
    .. [1] W. Förstner and E. Gülch. A fast operator for detection and precise
       location of distinct points, corners and centres of circular features.
       ISPRS Intercommission Conference on Fast Processing of Photogrammetric
       Data, Interlaken, 1987, pp. 281-305.

    Examples
    --------
    >>> yy, xx = np.mgrid[0:31, 0:31]
    >>> img = ((xx <= 14) ^ (yy <= 16)).astype(float)  # cell corner between pixels: (14.5, 16.5)
    >>> refine_corners(img, [[15.0, 15.0]], 6).round(3).tolist()
    [[14.5, 16.5]]
    """
    img = _as_image(image)
    q = as_points(xi, "xi", 2, batch=False).copy()
    h = np.asarray(window)
    if h.ndim > 1 or (h.ndim == 1 and len(h) != len(q)):
        raise ValueError(f"window must be one integer or one per corner ({len(q)}), got shape {h.shape}")
    h = np.broadcast_to(h, (len(q),))
    if not (np.issubdtype(h.dtype, np.integer) and np.all(h >= 2)):
        raise ValueError(f"window must be an integer >= 2 (or one per corner), got {window!r}")
    sigma = as_positive_scalar(sigma, "sigma")
    max_iterations = as_int_in_range(max_iterations, "max_iterations", 1, 10_000)
    tol = as_positive_scalar(tol, "tol")
    if len(q) == 0:
        return q
    return _refine(_gradient_splines(img, sigma), q, h, max_iterations, tol)


def _gradient_splines(img, sigma, smooth=None):
    """Cubic-spline coefficients of the smoothed image's gradient ``(d/dcol, d/drow)``.

    ``smooth``, if given, is ``img`` already smoothed at ``sigma`` (saves a pass).
    """
    if smooth is None:
        smooth = gaussian(img, sigma=sigma, mode="nearest", preserve_range=True)
    # Cubic-spline interpolation keeps the window's samples close to symmetric about q,
    # which is what makes the true corner a fixed point (bilinear costs about 0.01 px).
    g_row, g_col = (ndimage.spline_filter(g, order=3, mode="nearest") for g in np.gradient(smooth))
    return g_col, g_row


def _refine(splines, q, h, max_iterations=20, tol=1e-3):
    """The iteration of :func:`refine_corners` on precomputed gradient splines."""
    g_col, g_row = splines
    q = q.copy()
    hmax = int(h.max())
    off = np.arange(-hmax, hmax + 1, dtype=float)
    oc, orow = np.meshgrid(off, off)
    offsets = np.stack([oc.ravel(), orow.ravel()], axis=-1)  # (K, 2)
    inside = np.abs(offsets[None, :, :]).max(axis=-1) <= h[:, None]  # (N, K)
    w = np.exp(-(offsets**2).sum(-1)[None, :] / (2 * (0.5 * h[:, None]) ** 2)) * inside
    active = np.ones(len(q), bool)
    for _ in range(max_iterations):
        p = q[active, None, :] + offsets[None, :, :]  # (n, K, 2)
        g = np.stack([_sample(g_col, p, 3, True), _sample(g_row, p, 3, True)], axis=-1)  # (n, K, 2)
        wa = w[active]
        wg = wa[..., None] * g
        A = np.matmul(wg.transpose(0, 2, 1), g)  # sum w g g^T
        b = (wg * (g * p).sum(-1, keepdims=True)).sum(1)  # sum w g g^T p
        det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] ** 2
        ok = det > 1e-12 * np.maximum(A[:, 0, 0] + A[:, 1, 1], 1e-300) ** 2
        new = q[active].copy()
        new[ok] = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]
        step = np.linalg.norm(new - q[active], axis=1)
        # A corner that wanders off its window is not a corner: keep its start.
        stray = step > h[active]
        new[stray] = q[active][stray]
        q[active] = new
        still = (step > tol) & ~stray & ok
        idx = np.flatnonzero(active)
        active[idx[~still]] = False
        if not active.any():
            break
    return q


#: Half-width of the refinement window as a fraction of the corner's distance to its
#: nearest lattice neighbour: large enough to average noise and blur, small enough that
#: no neighbouring corner's edges enter (0.4 let corners run away under blur or gamma).
WINDOW_FRACTION = 0.3
#: Bounds of that half-width, pixels of the image refined.
WINDOW_MIN, WINDOW_MAX = 5, 15
#: Samples per half-width at most: a larger window is sampled every ``ceil(h /
#: WINDOW_SAMPLES)`` pixels. The sample set stays point-symmetric about ``q``, so a
#: symmetric corner is still a fixed point; a 15-pixel window costs a quarter as much.
WINDOW_SAMPLES = 8
#: Standard deviation of the Gaussian weight, as a fraction of the half-width.
WEIGHT_FRACTION = 0.7
#: Smoothing before differentiation, pixels (noise and JPEG blocks; a corner stays a
#: fixed point of the iteration under any symmetric blur).
PRESMOOTH_SIGMA = 1.0
#: Iterations and convergence threshold (pixels).
MAX_ITERATIONS, TOLERANCE = 15, 1e-3


def _patches(img, base, size):
    """``(N, size, size)`` crops of ``img`` with top-left corners ``base = (col, row)`` (clamped)."""
    return _crops(img, base, (size, size))


def _crops(img, base, shape):
    """``(N, rows, cols)`` crops of ``img`` of ``shape`` with top-left corners ``base = (col, row)``.

    Pixels beyond the picture repeat its edge (the filters' ``"nearest"`` mode).
    """
    H, W = img.shape
    R, C = shape
    if len(base) and base.min() >= 0 and base[:, 1].max() + R <= H and base[:, 0].max() + C <= W:
        # All inside: whole rows of each crop are copied at once.
        return np.lib.stride_tricks.sliding_window_view(img, shape)[base[:, 1], base[:, 0]]
    rows = np.clip(base[:, 1, None] + np.arange(R), 0, H - 1)
    cols = np.clip(base[:, 0, None] + np.arange(C), 0, W - 1)
    return img[rows[:, :, None], cols[:, None, :]]


def _patch_bilinear(stack, xi):
    """Bilinear samples of a stack of patches ``(N, S, S)`` at ``xi : (N, K, 2)`` (patch coordinates)."""
    N, S, _ = stack.shape
    c = np.clip(xi[..., 0], 0, S - 1.000001)
    r = np.clip(xi[..., 1], 0, S - 1.000001)
    c0, r0 = np.floor(c).astype(np.intp), np.floor(r).astype(np.intp)
    fc, fr = c - c0, r - r0
    i = np.arange(N)[:, None] * S * S + r0 * S + c0
    flat = stack.ravel()
    top = flat[i] * (1 - fc) + flat[i + 1] * fc
    bottom = flat[i + S] * (1 - fc) + flat[i + S + 1] * fc
    return top * (1 - fr) + bottom * fr


def _spline_patches(img, q0, reach, presmooth):
    """``(base, coef, idx)``: cubic-spline coefficients of the smoothed picture around ``q0``.

    Either one crop ``(S, S)``, ``S = 2 reach + 2``, per corner, starting at ``base[k] =
    floor(q0[k]) - reach`` ``(col, row)``, or, where the corners are close enough for
    that to be fewer pixels, one crop around them all (``coef : (1, R, C)``, every
    ``base`` its top-left corner). ``coef[idx[k]]`` is corner ``k``'s crop. The crops
    are filtered in place, one array for the whole stack.
    """
    base = np.floor(q0).astype(int) - reach
    size = 2 * reach + 2
    lo, hi = base.min(axis=0), base.max(axis=0) + size
    if np.prod(hi - lo) < len(base) * size**2:
        coef = _crops(img, lo[None], tuple((hi - lo)[::-1])).astype(np.float32)
        base, idx = np.broadcast_to(lo, base.shape), np.zeros(len(base), np.intp)
    else:
        coef, idx = _crops(img, base, (size, size)).astype(np.float32), np.arange(len(base))
    for axis in (1, 2):
        if presmooth > 0:
            ndimage.gaussian_filter1d(coef, presmooth, axis=axis, mode="nearest", truncate=3.0, output=coef)
    for axis in (1, 2):
        ndimage.spline_filter1d(coef, 3, axis=axis, mode="nearest", output=coef)
    return base, coef, idx


#: Cubic B-spline weights of the coefficients at -1, 0, 1, 2 as polynomials in the
#: fractional part t: row a holds the coefficients of 1, t, t^2, t^3 (times 6).
_CUBIC = np.array([[1.0, -3.0, 3.0, -1.0], [4.0, 0.0, -6.0, 3.0], [1.0, 3.0, 3.0, -3.0], [0.0, 0.0, 0.0, 1.0]]) / 6.0
#: ... and those of the central difference of the coefficients, on the coefficients at
#: -2 .. 3: the spline of ``(c[j + 1] - c[j - 1]) / 2`` weighs ``c[b]`` by ``(w[b - 1] - w[b + 1]) / 2``.
_CUBIC_D = 0.5 * (np.pad(_CUBIC, ((2, 0), (0, 0))) - np.pad(_CUBIC, ((0, 2), (0, 0))))


@functools.lru_cache(maxsize=64)
def _band_polynomials(size, L, stride, m):
    """Banded sampling matrices as polynomials in the window's fractional position, cached.

    A window of ``2 m + 1`` samples, ``stride`` apart, centred in a block of ``size``
    lines and in ``L`` sample slots: sample ``l`` reads lines ``J0 + stride l + (0 ..
    5)`` with the derivative taps and the middle four of those with the plain ones.
    ``cols[p]`` ``(size, 2 L)`` (derivative, then plain samples) and ``rows[p]`` ``(2,
    L, size)`` (plain, then derivative) are the parts multiplying ``t^p``, so that the
    matrices of a window at fractional part ``t`` are ``sum_p t^p cols[p]``: one matrix
    product for a whole batch of windows.
    """
    J0 = (size - (2 * stride * m + 6)) // 2
    slot = (L - 1) // 2 - m + np.arange(2 * m + 1)  # the samples' slots
    line = J0 + stride * np.arange(2 * m + 1)  # each sample's first line
    cols = np.zeros((4, size, 2 * L))
    rows = np.zeros((4, 2, L, size))
    for t in range(6):
        cols[:, line + t, slot] = _CUBIC_D[t][:, None]
        rows[:, 1, slot, line + t] = _CUBIC_D[t][:, None]
    for t in range(4):
        cols[:, line + t + 1, L + slot] = _CUBIC[t][:, None]
        rows[:, 0, slot, line + t + 1] = _CUBIC[t][:, None]
    return cols.reshape(4, -1).astype(np.float32), rows.reshape(4, -1).astype(np.float32)


def _window_gradients(coef, idx, q, stride, m, L=None, size=None, blocks=None):
    """Gradient ``(d/dcol, d/drow)`` of crops ``idx`` at ``q + stride * (dc, dr)``, ``|dc|, |dr| <= m``.

    ``coef : (N, R, C)`` are the crops' spline coefficients (:func:`_spline_patches`),
    ``q : (n, 2)`` the window centres ``(col, row)`` in crop coordinates, ``stride, m``
    one integer or one per window. The gradient is the cubic spline of the central
    differences of the smoothed crop, evaluated as central differences of its
    coefficients (both are linear and shift-invariant, so they commute): one spline per
    crop instead of one per gradient component. Every sample of a window has the same
    fractional part, so the spline is a separable filter of 4 taps (6 along the
    differentiated axis) on one integer block around the window: two banded matrices
    per window (:func:`_band_polynomials`), applied as batched matrix products.
    Windows of different strides share one batch, each centred in ``L`` sample slots
    (default: the largest ``2 m + 1``) and a block of ``size`` lines (default: the largest
    ``2 stride m + 6``). Returns ``(g_col, g_row)``, ``(n, L * L)`` each, rows outer and
    columns inner as in ``np.meshgrid(off, off)`` raveled; slots beyond a window's own
    ``2 m + 1`` hold zeros.
    """
    n = len(idx)
    if np.ndim(stride) == 0 and np.ndim(m) == 0:
        groups = [(None, int(stride), int(m))]
        L = 2 * int(m) + 1 if L is None else L
        size = 2 * int(stride) * int(m) + 6 if size is None else size
    else:
        kinds = stride * 1024 + m
        groups = [(np.flatnonzero(kinds == k), int(k // 1024), int(k % 1024)) for k in np.unique(kinds)]
        L = int(2 * np.max(m) + 1) if L is None else L
        size = int(np.max(2 * stride * m) + 6) if size is None else size
    i0 = np.floor(q).astype(np.intp)
    powers = (q - i0).T.astype(np.float32)[..., None] ** np.arange(4, dtype=np.float32)  # (2, n, 4)
    # A window centred within ~1e-7 px of a pixel has powers (and weights) below float32's
    # normal range, and subnormal numbers slow the matrix products a hundredfold: their
    # share of the weights (< 1e-20) is dropped.
    powers[powers < 1e-20] = 0.0
    cols = np.empty((n, size * 2 * L), np.float32)
    rows = np.empty((n, 2 * L * size), np.float32)
    for k, st, mk in groups:
        pc, pr = _band_polynomials(size, L, st, mk)
        if k is None or len(groups) == 1:
            np.matmul(powers[0], pc, out=cols)
            np.matmul(powers[1], pr, out=rows)
        else:
            cols[k], rows[k] = powers[0, k] @ pc, powers[1, k] @ pr
    lo = i0 - ((size - 6) // 2 + 2)
    if lo.min() < 0 or lo[:, 0].max() + size > coef.shape[2] or lo[:, 1].max() + size > coef.shape[1]:
        raise ValueError("window outside its crop")  # a bug, not bad input: crops are sized for the windows
    blocks = _coef_blocks(coef, size) if blocks is None else blocks
    block = blocks[idx, lo[:, 1], lo[:, 0]]  # (n, size rows, size cols)
    by_col = block @ cols.reshape(n, size, 2 * L)  # (n, rows, [d/dcol | plain] x L)
    rows = rows.reshape(n, 2, L, size)
    g_col = rows[:, 0] @ by_col[:, :, :L]
    g_row = rows[:, 1] @ by_col[:, :, L:]
    return g_col.reshape(n, -1).astype(float), g_row.reshape(n, -1).astype(float)


def _coef_blocks(coef, size):
    """The view ``(N, R - size + 1, C - size + 1, size, size)`` of every ``size x size`` block of ``coef``."""
    return np.lib.stride_tricks.sliding_window_view(coef, (size, size), axis=(1, 2))


def _windows(spacing, lo=WINDOW_MIN, hi=WINDOW_MAX):
    """Half-widths ``WINDOW_FRACTION`` of each corner's spacing, clipped to ``[lo, hi]``."""
    return np.clip(np.round(WINDOW_FRACTION * spacing), lo, hi).astype(int)


#: With the lattice's directions known, only samples whose gradient is within this angle
#: (degrees) of the normal of one of the corner's two edges, and that lie within
#: EDGE_BAND of that edge's line, enter the solve (libcbdetect's rule): the board's border
#: and the next cells' edges stay out of the window even on a very oblique view.
EDGE_ANGLE = 25.0
#: Half-width of the band around each edge line, as a fraction of the cell's smallest
#: height (the distance from the corner to the nearest parallel edge is one height).
EDGE_BAND = 0.4


def _refine_saddle(img, q, h, cap, presmooth=PRESMOOTH_SIGMA, dirs=None, height=None):
    """Gradient-orthogonality refinement on per-corner crops (what the detector runs).

    The same condition as :func:`refine_corners`, with the window's Gaussian weight
    ``WEIGHT_FRACTION * h`` and gradients of bilinearly sampled crops, so that the cost
    follows the number of corners and not the picture's size. A corner may move at
    most ``cap`` pixels (``(N,)``) from ``q``; one that tries to go further is
    reported in the returned mask ``runaway`` and left where it was. ``dirs``
    ``(N, 2, 2)``, the unit directions of the two edges at each corner, and ``height``
    ``(N,)``, the cells' smallest height, switch on the edge-band selection
    (``EDGE_ANGLE``, ``EDGE_BAND``).

    Returns ``(xi, runaway)``.
    """
    q0 = np.asarray(q, float)
    if len(q0) == 0:
        return q0.copy(), np.zeros(0, bool)
    h = np.asarray(h)
    # One set of crops for every corner, sized for the largest window and cap; the 6 taps
    # of the differentiated axis reach 3 pixels beyond a window's outermost sample.
    margin = int(np.ceil(3 * presmooth)) + 3
    reach = int(h.max()) + int(np.ceil(cap.max())) + margin
    base, coef, crop = _spline_patches(img, q0, reach, presmooth)
    # Cubic splines keep the window's samples symmetric about q (the true corner's fixed
    # point); bilinear sampling costs about 0.01 px. Each crop is its own 2-D spline.
    # (The central differences' extra smoothing matters: the spline's own derivative moved
    # a border corner of right05.jpg by 2 px.)
    xi, runaway = _iterate_saddle(coef, q0 - base, crop, h, cap, dirs, height)
    return xi + base, runaway


def _iterate_saddle(coef, start, idx, h, cap, dirs, height):
    """The iteration of :func:`_refine_saddle`, in crop coordinates.

    Each corner is sampled at its own window's stride (a small window near the frame
    must not be thinned out because a large one elsewhere is), all in one batch.
    """
    stride = -(-h // WINDOW_SAMPLES)
    # The windows of one stride all have the sample grid of that stride's largest window.
    m = np.zeros_like(h)
    for st in np.unique(stride):
        m[stride == st] = h[stride == st].max() // st
    L, size = int(2 * m.max() + 1), int((2 * stride * m).max() + 6)
    blocks = _coef_blocks(coef, size)
    uniform = stride.min() == stride.max()
    slots = np.arange(L) - (L - 1) / 2
    sc, sr = (a.ravel() for a in np.meshgrid(slots, slots))  # (K,) sample slots; offsets are stride * slots
    oc, orow = stride[:, None] * sc, stride[:, None] * sr
    inside = np.maximum(np.abs(oc), np.abs(orow)) <= h[:, None]
    w = np.exp(-(oc**2 + orow**2) / (2 * (WEIGHT_FRACTION * h[:, None]) ** 2)) * inside
    q = start.copy()
    active = np.ones(len(q), bool)
    runaway = np.zeros(len(q), bool)
    for _ in range(MAX_ITERATIONS):
        a = np.flatnonzero(active)
        st, mm = (stride[0], m[0]) if uniform else (stride[a], m[a])
        gc, gr = _window_gradients(coef, idx[a], q[a], st, mm, L, size, blocks)
        wi = w[a]
        if dirs is not None:
            wi = wi * _edge_band(gc, gr, oc[a], orow[a], dirs[a], height[a])
        # The offsets are stride * slots: solved on the slots, the move scales by the stride.
        move, ok = _solve_orthogonality(wi, gc, gr, sc, sr)
        move *= stride[a, None]
        far = np.linalg.norm(q[a] + move - start[a], axis=1) > cap[a]
        runaway[a[far]] = True
        move[far] = 0.0
        q[a] += move
        active[a[(np.linalg.norm(move, axis=1) <= TOLERANCE) | far | ~ok]] = False
        if not active.any():
            break
    return q, runaway


def _solve_orthogonality(w, gc, gr, oc, orow):
    """The move ``x - q`` solving ``(sum w g g^T) x = sum w g g^T p`` in each window, in closed form.

    ``w, gc, gr : (n, K)`` weights and gradient components at the samples ``p = q +
    (oc, orow)`` (offsets ``(K,)`` each). Written with the offsets, ``x = q + (sum w g
    g^T)^-1 sum w g (g . (p - q))``, so that no sample positions are formed. Returns
    ``(move, ok)``; where the system is singular (no edges in the window) the move is 0
    and ``ok`` False. Written out rather than with ``np.matmul``/``np.linalg.solve``: on
    batches of 2 x 2 systems those spend their time in set-up, not in arithmetic.
    """
    dot = np.einsum  # one pass per sum, no product array
    wgc, wgr = w * gc, w * gr
    go = gc * oc + gr * orow
    wcc, wcr, wrr = dot("nk,nk->n", wgc, gc), dot("nk,nk->n", wgc, gr), dot("nk,nk->n", wgr, gr)
    bc, br = dot("nk,nk->n", wgc, go), dot("nk,nk->n", wgr, go)
    det = wcc * wrr - wcr**2
    ok = det > 1e-12 * np.maximum(wcc + wrr, 1e-300) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        move = np.stack([(wrr * bc - wcr * br) / det, (wcc * br - wcr * bc) / det], -1)
    return np.where(ok[:, None], move, 0.0), ok


def _edge_band(gc, gr, oc, orow, dirs, height):
    """0/1 weights: gradient ``g`` normal to edge ``e`` and offset ``(oc, orow)`` within the band of ``e``'s line."""
    gn = np.hypot(gc, gr) + 1e-300
    cos_min = np.cos(np.radians(90.0 - EDGE_ANGLE))
    keep = np.zeros(gc.shape, bool)
    for k in range(2):
        ec, er = dirs[:, k, 0, None], dirs[:, k, 1, None]  # (n, 1) each
        along = np.abs(gc * ec + gr * er) / gn  # |cos| gradient vs edge
        off = np.abs(oc * er - orow * ec)  # distance to the line
        keep |= (along < cos_min) & (off < EDGE_BAND * height[:, None])
    return keep


#: The notes' own method (``refine="lines"``): along each of the corner's two edges,
#: LINE_SAMPLES points per side between LINE_RANGE fractions of the spacing (away from
#: the blurred corner itself and from the next corner) ...
LINE_SAMPLES = 8
LINE_RANGE = (0.15, 0.45)
#: ... each located on a profile across the edge (half-length a fraction of the cell's
#: height, at most PROFILE_MAX of the spacing) at the centroid of the squared derivative;
PROFILE_FRACTION = 0.35
PROFILE_MAX = 0.3
PROFILE_SAMPLES = 15
#: then a straight line fitted to each edge's points and the two lines intersected.
LINE_ITERATIONS = 4
#: Two edge lines meeting at less than asin(LINES_MIN_SINE), about 12 degrees, give no
#: reliable intersection; the corner keeps its estimate.
LINES_MIN_SINE = 0.2


def _refine_lines(img, q, dirs, spacing, height, cap, presmooth=PRESMOOTH_SIGMA):
    """Fit a line to each of a corner's two edges and intersect them (the notes' method, §2.2).

    Vectorized over corners: ``q (N, 2)``, ``dirs (N, 2, 2)`` unit directions of the
    two edges, ``spacing, height, cap (N,)``. Returns ``(xi, runaway)`` as
    :func:`_refine_saddle`.
    """
    q0 = np.asarray(q, float)
    N = len(q0)
    w = np.minimum(PROFILE_FRACTION * height, PROFILE_MAX * spacing)
    margin = int(np.ceil(3 * presmooth)) + 2
    reach = int(np.ceil((LINE_RANGE[1] * spacing + w + cap).max())) + margin
    base = np.floor(q0).astype(int) - reach
    stack = _patches(img, base, 2 * reach + 2)
    if presmooth > 0:
        stack = ndimage.gaussian_filter(stack, (0, presmooth, presmooth), mode="nearest", truncate=3.0)
    t = np.linspace(*LINE_RANGE, LINE_SAMPLES)
    t = np.concatenate([-t[::-1], t])[None] * spacing[:, None]  # (N, T)
    s = np.linspace(-1, 1, PROFILE_SAMPLES)[None] * w[:, None]  # (N, S)
    q = q0 - base
    D = dirs.copy()
    for _ in range(LINE_ITERATIONS):
        lines = []
        for k in range(2):
            e = D[:, k]
            n = np.stack([-e[:, 1], e[:, 0]], -1)
            pts = (
                q[:, None, None] + t[:, :, None, None] * e[:, None, None] + s[:, None, :, None] * n[:, None, None]
            )  # (N, T, S, 2)
            v = _patch_bilinear(stack, pts.reshape(N, -1, 2)).reshape(pts.shape[:3])
            g = np.gradient(v, axis=2) ** 2
            g = np.maximum(g - g.min(axis=2, keepdims=True), 0)
            sw = g.sum(2)
            off = (g * s[:, None, :]).sum(2) / np.maximum(sw, 1e-300)  # (N, T)
            P = q[:, None] + t[..., None] * e[:, None] + off[..., None] * n[:, None]
            wt = (sw > 1e-12 * sw.max(axis=1, keepdims=True)).astype(float)
            c = (P * wt[..., None]).sum(1) / np.maximum(wt.sum(1), 1)[:, None]
            d = (P - c[:, None]) * wt[..., None]
            C = np.einsum("nti,ntj->nij", d, d)
            _, vec = np.linalg.eigh(C)
            lines.append((c, vec[..., -1]))  # point, direction
        (c1, d1), (c2, d2) = lines
        # Intersection: c1 + a d1 = c2 + b d2.
        A = np.stack([d1, -d2], axis=-1)
        det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
        ok = np.abs(det) > LINES_MIN_SINE
        ab = np.zeros((N, 2))
        ab[ok] = np.linalg.solve(A[ok], (c2 - c1)[ok][..., None])[..., 0]
        new = np.where(ok[:, None], c1 + ab[:, :1] * d1, q)
        D = np.stack(
            [d1 * np.sign((d1 * D[:, 0]).sum(-1))[:, None], d2 * np.sign((d2 * D[:, 1]).sum(-1))[:, None]], axis=1
        )
        q = new
    xi = q + base
    runaway = np.linalg.norm(xi - q0, axis=1) > cap
    xi[runaway] = q0[runaway]
    return xi, runaway
