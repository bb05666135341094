"""Step 4 of the checkerboard detector (§2.2, Imaging): sub-pixel corner refinement."""

from __future__ import annotations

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
    H, W = img.shape
    ar = np.arange(size)
    rows = np.clip(base[:, 1, None] + ar, 0, H - 1)
    cols = np.clip(base[:, 0, None] + ar, 0, W - 1)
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


def _cubic_weights(t):
    """Cubic B-spline weights ``(n, 4)`` of the coefficients at ``-1, 0, 1, 2`` for fractional parts ``t``."""
    t = t[:, None]
    u = 1.0 - t
    return np.concatenate([u**3, 3 * t**3 - 6 * t**2 + 4, 3 * u**3 - 6 * u**2 + 4, t**3], axis=1) / 6.0


def _window_samples(coefT, idx, q, hmax, stride=1):
    """Cubic-spline samples of patches ``idx`` at ``q + stride * (dc, dr)``, ``|dc|, |dr| <= hmax // stride``.

    ``coefT : (N, S, S, C)`` holds 2-D spline coefficients of each patch (``C``
    channels), transposed: ``coefT[k, col, row]``. ``q : (n, 2)`` are the window
    centres ``(col, row)`` in patch coordinates. Every sample of a window has the
    same fractional part, so the spline reduces to one separable 4-tap filter per
    window applied to integer crops: 8 taps a sample instead of the 16 (or 64 on a
    stack) of ``map_coordinates``, and the crops are whole lines picked with
    ``np.take`` (a fancy-indexed 2-D crop per window costs several times more).
    Returns ``(n, L * L, C)`` (``L = 2 (hmax // stride) + 1``) in the order of
    ``np.meshgrid(off, off)`` raveled (rows outer, columns inner).
    """
    n, S = len(idx), coefT.shape[1]
    i0 = np.floor(q).astype(np.intp)  # (n, 2)
    wc, wr = _cubic_weights(q[:, 0] - i0[:, 0]), _cubic_weights(q[:, 1] - i0[:, 1])
    m = hmax // stride
    L = 2 * m + 1
    taps = stride * np.arange(-m, m + 1)[None, :] + np.arange(-1, 3)[:, None]  # (4, L)
    cols = np.clip(i0[:, 0, None, None] + taps, 0, S - 1).reshape(n, 4 * L)
    rows = np.clip(i0[:, 1, None, None] + taps, 0, S - 1).reshape(n, 4 * L)
    lines = np.take(coefT.reshape(-1, *coefT.shape[2:]), idx[:, None] * S + cols, axis=0)
    lines = lines.reshape(n, 4, L, *coefT.shape[2:])  # (n, 4, L, S rows, C)
    bycol = sum(wc[:, b, None, None, None] * lines[:, b] for b in range(4))  # (n, L cols, S rows, C)
    byrow = np.ascontiguousarray(bycol.transpose(0, 2, 1, 3)).reshape(n * S, L, -1)
    picked = np.take(byrow, np.arange(n)[:, None] * S + rows, axis=0).reshape(n, 4, L, L, -1)
    out = sum(wr[:, a, None, None, None] * picked[:, a] for a in range(4))  # (n, L rows, L cols, C)
    return out.reshape(n, L * L, -1)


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
    N = len(q0)
    strides = -(-np.asarray(h) // WINDOW_SAMPLES)
    if N and strides.min() != strides.max():
        # Each corner is sampled at its own window's stride (a small window near the frame
        # must not be thinned out because a large one elsewhere is): one batch per stride.
        out, runaway = np.empty_like(q0), np.zeros(N, bool)
        for st in np.unique(strides):
            k = strides == st
            out[k], runaway[k] = _refine_saddle(
                img,
                q0[k],
                h[k],
                cap[k],
                presmooth,
                None if dirs is None else dirs[k],
                None if height is None else height[k],
            )
        return out, runaway
    hmax = int(h.max())
    margin = int(np.ceil(3 * presmooth)) + 2
    reach = hmax + int(np.ceil(cap.max())) + margin
    base = np.floor(q0).astype(int) - reach
    stack = _patches(img, base, 2 * reach + 2)
    if presmooth > 0:
        stack = ndimage.gaussian_filter(stack, (0, presmooth, presmooth), mode="nearest", truncate=3.0)
    # Cubic splines keep the window's samples symmetric about q (the true corner's fixed
    # point); bilinear sampling costs about 0.01 px. Each patch is its own 2-D spline.
    # (The central differences' extra smoothing matters: the spline's own derivative moved
    # a border corner of right05.jpg by 2 px.)
    coefT = _gradient_coefT(stack)
    stride = -(-hmax // WINDOW_SAMPLES)
    off = stride * np.arange(-(hmax // stride), hmax // stride + 1, dtype=float)
    oc, orow = np.meshgrid(off, off)
    offsets = np.stack([oc.ravel(), orow.ravel()], axis=-1)  # (K, 2)
    inside = np.abs(offsets[None]).max(axis=-1) <= h[:, None]
    w = np.exp(-(offsets**2).sum(-1)[None] / (2 * (WEIGHT_FRACTION * h[:, None]) ** 2)) * inside
    q = q0 - base  # patch coordinates
    start = q.copy()
    active = np.ones(N, bool)
    runaway = np.zeros(N, bool)
    for _ in range(MAX_ITERATIONS):
        idx = np.flatnonzero(active)
        p = q[idx, None, :] + offsets[None]
        g = _window_samples(coefT, idx, q[idx], hmax, stride)
        wi = w[idx]
        if dirs is not None:
            wi = wi * _edge_band(g, p - q[idx, None, :], dirs[idx], height[idx])
        new, ok = _solve_orthogonality(wi, g[..., 0], g[..., 1], p, q[idx])
        far = np.linalg.norm(new - start[idx], axis=1) > cap[idx]
        runaway[idx[far]] = True
        new[far] = q[idx][far]
        step = np.linalg.norm(new - q[idx], axis=1)
        q[idx] = new
        active[idx[(step <= TOLERANCE) | far | ~ok]] = False
        if not active.any():
            break
    return q + base, runaway


def _gradient_coefT(stack):
    """Cubic-spline coefficients of the gradient ``(d/dcol, d/drow)`` of each patch of ``stack (N, S, S)``.

    Returned transposed, ``(N, S cols, S rows, 2)``, the layout :func:`_window_samples`
    reads. Each component is filtered as its own contiguous stack and written straight
    into that layout: the same numbers as filtering an interleaved ``(N, S, S, 2)`` stack,
    without its strided lines and a transposed copy (about 1.5 times faster).
    """
    g_row, g_col = np.gradient(stack, axis=(1, 2))
    N, S = stack.shape[:2]
    out = np.empty((N, stack.shape[2], S, 2))
    for k, g in enumerate((g_col, g_row)):
        c = ndimage.spline_filter1d(g, 3, axis=1, mode="nearest")
        out[..., k] = ndimage.spline_filter1d(c, 3, axis=2, mode="nearest").transpose(0, 2, 1)
    return out


def _solve_orthogonality(w, gc, gr, p, q):
    """The 2 x 2 system ``(sum w g g^T) x = sum w g g^T p`` of each window, solved in closed form.

    ``w, gc, gr : (n, K)`` weights and gradient components, ``p : (n, K, 2)`` sample
    positions. Returns ``(x, ok)``; where the system is singular (no edges in the
    window) ``x`` is ``q`` and ``ok`` False. Written out rather than with
    ``np.matmul``/``np.linalg.solve``: on batches of 2 x 2 systems those spend their
    time in set-up (and BLAS threads), not in arithmetic.
    """
    wcc, wcr, wrr = (w * gc * gc).sum(1), (w * gc * gr).sum(1), (w * gr * gr).sum(1)
    gp = gc * p[..., 0] + gr * p[..., 1]
    bc, br = (w * gc * gp).sum(1), (w * gr * gp).sum(1)
    det = wcc * wrr - wcr**2
    ok = det > 1e-12 * np.maximum(wcc + wrr, 1e-300) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.stack([(wrr * bc - wcr * br) / det, (wcc * br - wcr * bc) / det], -1)
    return np.where(ok[:, None], x, q), ok


def _edge_band(g, d, dirs, height):
    """0/1 weights: gradient ``g`` normal to edge ``e`` and offset ``d`` within the band of ``e``'s line."""
    gn = np.linalg.norm(g, axis=-1) + 1e-300
    cos_min = np.cos(np.radians(90.0 - EDGE_ANGLE))
    keep = np.zeros(g.shape[:2], bool)
    for k in range(2):
        e = dirs[:, None, k, :]  # (n, 1, 2)
        along = np.abs((g * e).sum(-1)) / gn  # |cos| gradient vs edge
        off = np.abs(d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0])  # distance to the line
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
