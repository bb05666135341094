"""The checkerboard detector's driver (§2.2, Imaging): pyramid level, candidates, lattice, refinement.

The picture is first averaged over ``f x f`` blocks to a level of about
``LEVEL_SIZE`` pixels (``f = 1`` for small pictures), so that the candidate search
sees the board at about the same scale in a 640 x 480 and in a 12 MP photograph;
a coarser and a finer level are tried if that fails (heavy blur; small squares).
Candidates and the lattice live on the level; the refinement runs on the full
picture, on crops around the corners.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from .._validate import as_bool, as_int_at_least, as_int_pair, as_positive_scalar
from . import lattice
from ._image import _as_image, _bilinear, _block_mean, _to_full
from .candidates import RING_RADIUS, SMOOTH_SIGMA, _best_ring_scores, _candidates, _normalise, _ring_scores
from .refinement import PRESMOOTH_SIGMA, WINDOW_MAX, WINDOW_MIN, _refine_saddle, _windows

__all__ = ["find_checkerboard_corners"]

#: Larger side of the pyramid level the candidates are searched on, pixels.
LEVEL_SIZE = 1000
#: Smallest side of a level worth searching, pixels.
LEVEL_MIN = 64
#: Seeds (strongest candidates not yet in a lattice) tried per level before giving up.
MAX_SEEDS = 12
#: Candidates kept per expected corner (the strongest saddles), plus a few for small
#: boards in clutter; clutter rarely needs more.
CANDIDATES_PER_CORNER = 12
CANDIDATES_EXTRA = 200
#: Missing corners a lattice may have and still be completed from its neighbours (a
#: twentieth of the board, at least 2: glare, a speck, a blurred patch).
FILL_FRACTION = 0.1
#: A filled-in corner must pass the corner tests at its refined position: a looser
#: symmetry bound than a candidate's (the lattice vouches for the position) ...
HOLE_ODD_MAX = 0.7
#: ... a contrast of at least this fraction of the lattice's median ...
HOLE_CONTRAST = 0.4
#: ... and a move from the homography's prediction below this fraction of the local spacing.
HOLE_MOVE = 0.15
#: The refinement may move a corner at most ``CAP_PIXELS`` level pixels plus
#: ``CAP_FRACTION`` of its spacing from the lattice's estimate (accurate to about a
#: level pixel): a corner that wants to go further has locked onto something else.
CAP_PIXELS = 1.5
CAP_FRACTION = 0.05
#: Half-width bounds (level pixels) of the refinement windows on a pyramid level (hole
#: filling, the pass before full resolution): the level is already smoothed, so a smaller
#: floor than full resolution's keeps the windows inside small cells.
LEVEL_WINDOW = (3, 12)
#: Smallest distance (pixels) of a corner from the picture's border for the final
#: refinement: its window must have room for a half-width of at least 2.
BORDER_ROOM = 2
#: After the final refinement, a corner on the board's outer ring that fails the 5 x 5
#: neighbour check gets a second opinion from the 7 x 7 block around it (this radius), at
#: the same tolerance: a heavy blur pulls a whole edge row of corners by a pixel or two
#: towards the board's border, and the 5 x 5 block's one-sided extrapolation to the
#: outermost corner magnifies that (Bouguet's Image7 at blur 3: 0.16 of the spacing with
#: 5 x 5, 0.10 with 7 x 7). Interior corners keep the strict check, the lattice stage keeps
#: it everywhere, and the displacement cap bounds how far the refinement moved any corner.
SECOND_RADIUS = 3
#: Refinement methods (step 4).
REFINE_METHODS = ("saddle", "lines")


def _levels(shape):
    """Block-averaging factors to try, best first: the one giving about ``LEVEL_SIZE``, then coarser, then finer."""
    f = max(1, int(round(max(shape) / LEVEL_SIZE)))
    out = [f, 2 * f] + ([f // 2] if f > 1 else [])
    return [g for g in dict.fromkeys(out) if min(shape) // g >= LEVEL_MIN]


def _spacing(X):
    """Distance of each node of a complete ``(a, b, 2)`` grid to its nearest row or column neighbour."""
    d = np.full(X.shape[:2], np.inf)
    dc = np.linalg.norm(X[:, 1:] - X[:, :-1], axis=-1)
    dr = np.linalg.norm(X[1:] - X[:-1], axis=-1)
    d[:, 1:] = np.minimum(d[:, 1:], dc)
    d[:, :-1] = np.minimum(d[:, :-1], dc)
    d[1:] = np.minimum(d[1:], dr)
    d[:-1] = np.minimum(d[:-1], dr)
    return d


class _Miss(Exception):
    """One level or one lattice did not give a board; the message says what was seen."""


def find_checkerboard_corners(
    image,
    inner_corners,
    partial=False,
    *,
    mask=None,
    sigma=SMOOTH_SIGMA,
    window=None,
    refine="saddle",
    refine_sigma=PRESMOOTH_SIGMA,
    max_seeds=MAX_SEEDS,
):
    """Find the inner corners of a checkerboard, sub-pixel, in :func:`~camcourse.targets.checkerboard` order.

    §2.2 (Imaging): the ``xi_n`` must be listed in the order of the ``W_n``.
    The stages and the ordering rule (OpenCV's classic detector's) are described in
    :mod:`camcourse.features`. A board is returned only when every corner's identity
    is certain; otherwise a ``ValueError`` says what was seen at each pyramid level.

    Parameters
    ----------
    image : (H, W) array
        Grey image of any size; integer images are scaled by their dtype's maximum.
    inner_corners : (int, int)
        ``(cols, rows)`` inner corners, as for
        :func:`camcourse.targets.checkerboard` (OpenCV's ``patternSize``).
    partial : bool
        If True, a board that is only partly visible (cut by the frame, occluded
        by a finger or a band) is accepted where the indexing of its visible
        corners is unambiguous, and ``(xi, index)`` is returned.
    mask : (H, W) bool array or None
        Look for corners only where ``mask`` is True, e.g. on one face of a
        two-plane target (:func:`camcourse.imaging.visible_face`); corners
        within ``2 sigma`` level pixels of the mask's border are ignored, so the
        fold between faces is not mistaken for a row of corners.
    sigma : float, > 0
        Smoothing scale of the candidate search, in pixels of the pyramid level
        (the picture averaged to about 1000 pixels; the picture's own pixels
        below that); raise it for very noisy images.
    window : int or None
        Half-width of the refinement window, full-resolution pixels; default
        0.3 of each corner's distance to its nearest lattice neighbour, clipped
        to [5, 15].
    refine : {"saddle", "lines"}
        Step 4: the gradient-orthogonality condition (:func:`refine_corners`), or
        the notes' method of intersecting lines fitted to the corner's two edges.
    refine_sigma : float, > 0
        Smoothing before the refinement's derivatives, full-resolution pixels.
    max_seeds : int
        How many seed corners to try per pyramid level before giving up.

    Returns
    -------
    xi : (cols * rows, 2) ndarray
        Corner positions ``(col, row)`` in pixels (``partial=False``).
    (xi, index) : ((M, 2) ndarray, (M,) int ndarray)
        With ``partial=True``: the visible corners and their indices into
        ``targets.checkerboard(inner_corners)``, so that ``W[index]`` matches ``xi``.

    Raises
    ------
    ValueError
        If no complete ``cols x rows`` lattice of corners is found with every
        corner certain (board absent, partly outside the picture or occluded, a
        wrong ``inner_corners``), or with ``partial=True`` if the visible part
        cannot be indexed; the message says what was found.

    Examples
    --------
    >>> from camcourse.imaging import look_at, render_checkerboard
    >>> from camcourse.targets import checkerboard
    >>> cam = look_at([5, 3, -12], [4, 2.5, 0], pi=(160, 120), s=(300, 300))
    >>> img = render_checkerboard(cam, (9, 6), 1.0, (320, 240))
    >>> xi = find_checkerboard_corners(img, (9, 6))
    >>> xi.shape, bool(np.abs(xi - cam.project(checkerboard((9, 6)))).max() < 0.1)
    ((54, 2), True)
    """
    img = _as_image(image, scratch=True)  # used only within this call
    cols, rows = as_int_pair(inner_corners, "inner_corners", "(cols, rows)", 2)
    partial = as_bool(partial, "partial")
    opts = _options(img, mask, sigma, window, refine, refine_sigma, max_seeds)
    seen = []
    found = _search_full(img, cols, rows, opts, seen)
    if found is not None:
        return (found, np.arange(cols * rows)) if partial else found
    if partial:
        found = _search_partial(img, cols, rows, opts, seen)
        if found is not None:
            return found
    if not seen:
        raise ValueError(f"image {img.shape} is too small to search for a {cols} x {rows} checkerboard")
    raise ValueError(
        f"checkerboard not found or only partly visible (expected {cols} x {rows} = {cols * rows} "
        f"inner corners): " + "; ".join(seen)
    )


def _options(img, mask, sigma, window, refine, refine_sigma, max_seeds):
    """The keyword arguments of :func:`find_checkerboard_corners`, checked, as a dict."""
    if refine not in REFINE_METHODS:
        raise ValueError(f"refine must be one of {REFINE_METHODS}, got {refine!r}")
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != img.shape or mask.dtype != bool:
            raise ValueError(
                f"mask must be a boolean array of the image's shape {img.shape}, got "
                f"{mask.dtype} array of shape {mask.shape}"
            )
    return dict(
        mask=mask,
        sigma=as_positive_scalar(sigma, "sigma"),
        window=None if window is None else as_int_at_least(window, 2, "window"),
        refine=refine,
        refine_sigma=as_positive_scalar(refine_sigma, "refine_sigma"),
        max_seeds=as_int_at_least(max_seeds, 1, "max_seeds"),
    )


def _search_full(img, cols, rows, opts, seen):
    """The complete board, refined, from the first pyramid level that gives one; else None.

    What each level saw is appended to ``seen``.
    """
    for f in _levels(img.shape):
        where = f"at 1/{f} scale" if f > 1 else "at full scale"
        try:
            # Each complete lattice on the level in turn (another 9 x 6 board on a monitor
            # in the background may come first and fail the refinement).
            for xi_level, smooth in _detect_on_level(
                img, f, cols, rows, opts["mask"], opts["sigma"], opts["max_seeds"]
            ):
                try:
                    return _refine_board(
                        img, smooth, f, xi_level, rows, cols, opts["window"], opts["refine"], opts["refine_sigma"]
                    )
                except _Miss as miss:
                    seen.append(f"{where}: {miss}")
        except _Miss as miss:
            seen.append(f"{where}: {miss}")
    return None


def _search_partial(img, cols, rows, opts, seen):
    """``(xi, index)`` of the visible part of the board from the first level that indexes it; else None."""
    for f in _levels(img.shape):
        try:
            xi_level, index, smooth = _detect_partial(
                img, f, cols, rows, opts["mask"], opts["sigma"], opts["max_seeds"]
            )
            return _refine_partial(img, smooth, f, xi_level, index, cols, rows, opts["window"], opts["refine_sigma"])
        except _Miss as miss:
            seen.append(f"as a partial view at 1/{f} scale: {miss}")
    return None


def _level_candidates(img, f, n, mask, sigma):
    """The level of factor ``f``, its normalised copy, the ring radius on it and the corner candidates
    for a board of ``n`` corners: ``(level, smooth, radius, P, contrast, odd)``."""
    level = _block_mean(img, f)
    smooth = _normalise(level, sigma)
    radius = RING_RADIUS * sigma / SMOOTH_SIGMA
    lmask = None
    if mask is not None:
        m = _block_mean(mask.astype(float), f) > 0.999
        lmask = ndimage.binary_erosion(m, iterations=max(1, int(round(2 * sigma))))
    P, contrast, odd = _candidates(smooth, CANDIDATES_PER_CORNER * n + CANDIDATES_EXTRA, lmask, radius)
    return level, smooth, radius, P, contrast, odd


def _grown_lattices(P, contrast, odd, smooth, max_seeds):
    """Yields the lattice grown from each of the strongest candidates (at most ``max_seeds``), a seed
    already taken into an earlier lattice being skipped."""
    tree = cKDTree(P)
    tried, seeds = set(), 0
    for seed in np.argsort(-contrast * (1 - odd)):
        if seeds >= max_seeds:
            break
        if int(seed) in tried:
            continue
        seeds += 1
        tried.add(int(seed))
        steps = lattice._initial_steps(P, int(seed), tree, smooth, contrast[seed])
        if steps is None:
            continue
        grid = lattice._grow(P, int(seed), steps, tree, smooth, contrast[seed])
        tried.update(grid.values())
        yield grid


def _detect_on_level(img, f, cols, rows, mask, sigma, max_seeds):
    """Candidates and lattice on the level of factor ``f``: yields each complete board's corners in order
    (level pixels) with the normalised level; raises ``_Miss`` if there is none."""
    n = cols * rows
    level, smooth, radius, P, contrast, odd = _level_candidates(img, f, n, mask, sigma)
    fillable = max(2, int(FILL_FRACTION * n))
    if len(P) < max(4, n - fillable):
        raise _Miss(f"only {len(P)} corner-like points")
    best, last = 0, "no lattice of corners was found"
    yielded = False
    for grid in _grown_lattices(P, contrast, odd, smooth, max_seeds):
        if len(grid) < 4:
            continue
        G = lattice._grid_array(grid)
        try:
            X = _complete_board(G, P, contrast, smooth, cols, rows, fillable, radius)
        except _Miss as miss:
            if len(grid) >= best:
                best, last = len(grid), str(miss)
            continue
        # Colours from the level itself: the normalisation flattens the inside of large cells.
        order = lattice._orient(X.reshape(-1, 2), np.arange(n).reshape(X.shape[:2]), cols, rows, level)
        yielded = True
        yield X.reshape(-1, 2)[order.ravel()], smooth
    if not yielded:
        raise _Miss(f"{len(P)} corner-like points; {last}")


def _complete_board(G, P, contrast, smooth, cols, rows, fillable, radius):
    """The ``cols x rows`` window of a grown lattice, holes filled and every corner checked.

    Returns ``X : (a, b, 2)`` (``(a, b)`` is ``(cols, rows)`` or ``(rows, cols)``).
    """
    n = cols * rows
    what = f"the largest lattice has {int((G >= 0).sum())} corners spanning {G.shape[0]} x {G.shape[1]}"
    valid = G >= 0
    options = []
    for a, b in dict.fromkeys([(cols, rows), (rows, cols)]):
        if G.shape[0] >= a and G.shape[1] >= b:
            counts = lattice._window_counts(valid, a, b)
            options += [(int(c), (i, j, a, b)) for (i, j), c in np.ndenumerate(counts)]
    if not options:
        raise _Miss(what)
    top = max(c for c, _ in options)
    if top < n - fillable:
        raise _Miss(f"{what}, {n - top} corners short")
    wins = [w for c, w in options if c == top]
    if len(wins) > 1:
        # Cutting the window elsewhere gives as many corners: the board is not where the
        # lattice ends, so which corner is which is not certain.
        raise _Miss(f"{what}: more than one {cols} x {rows} window fits it (is inner_corners right?)")
    i, j, a, b = wins[0]
    W = G[i : i + a, j : j + b]
    ok = W >= 0
    X = np.where(ok[..., None], P[np.maximum(W, 0)], np.nan)
    if not ok.all():
        X = _fill_holes(X, ok, contrast[W[ok]], smooth, radius, what)
    bad, res = lattice._inconsistent(X, np.ones(X.shape[:2], bool))
    if len(bad):
        raise _Miss(
            f"{what}; {len(bad)} of its corners disagree with their neighbours "
            f"(by up to {np.nanmax(res):.2f} of the spacing)"
        )
    return X


def _fill_holes(X, ok, contrast, smooth, radius, what):
    """Corners the candidate search missed, predicted from their neighbours' homography and tested."""
    from .refinement import _refine_saddle

    ok = ok.copy()
    med = np.median(contrast)
    for _ in range(int((~ok).sum()) + 1):
        holes = np.argwhere(~ok)
        if not len(holes):
            return X
        pred, spacing, count = lattice._neighbour_predictions(X, ok, holes)
        go = np.isfinite(pred[:, 0])
        if not go.any():
            break
        # The best-surrounded holes first: in a cluster of holes (a patch of JPEG blocks or
        # glare) the inner ones are predicted from the filled outer ones.
        go &= count >= count[go].max()
        holes, pred, spacing = holes[go], pred[go], spacing[go]
        new, runaway = _refine_saddle(smooth, pred, _windows(spacing, *LEVEL_WINDOW), HOLE_MOVE * spacing, 0.0)
        (odd, con, _, _), _ = _best_ring_scores(smooth, new, radius)
        good = ~runaway & (odd < HOLE_ODD_MAX) & (con > HOLE_CONTRAST * med)
        if not good.all():
            k = int(np.argmin(good))
            raise _Miss(
                f"{what}; the missing corner at lattice position {tuple(holes[k])} is not a "
                f"corner (occluded or off the board)"
            )
        X[holes[:, 0], holes[:, 1]] = new
        ok[holes[:, 0], holes[:, 1]] = True
    raise _Miss(f"{what}; {int((~ok).sum())} missing corners have too few neighbours to be predicted")


def _refine_board(img, smooth, f, xi_level, rows, cols, window, refine, refine_sigma):
    """Step 4 at full resolution (after a pass on the level when ``f > 1``); checks every corner again."""
    if f > 1:
        xi_level = _refine_capped(smooth, xi_level, rows, cols, None, 0.0, LEVEL_WINDOW, 1.0, "on the level")
    xi = _to_full(xi_level, f)
    room = np.floor(np.minimum(xi, np.array(img.shape[::-1]) - 1 - xi).min(axis=1)).astype(int) - 1
    if np.any(room < BORDER_ROOM):
        raise _Miss(
            f"{int(np.sum(room < BORDER_ROOM))} of its corners are within {BORDER_ROOM + 1} pixels of the image border"
        )
    if refine == "saddle":
        # The level's estimate is within about a level pixel: a full-resolution move of more
        # than about f pixels is a corner locking onto something else.
        out = _refine_capped(
            img,
            xi,
            rows,
            cols,
            window,
            refine_sigma,
            (WINDOW_MIN, WINDOW_MAX),
            float(f),
            "in the final refinement",
            room,
        )
    else:
        from .refinement import _refine_lines

        D, height = _directions(xi, rows, cols)
        sp = _spacing(xi.reshape(rows, cols, 2)).ravel()
        out, runaway = _refine_lines(img, xi, D, sp, height, CAP_PIXELS * f + CAP_FRACTION * sp, refine_sigma)
        if runaway.any():
            raise _Miss(f"{int(runaway.sum())} corners ran away in the final refinement")
    bad, res = lattice._inconsistent(out.reshape(rows, cols, 2), np.ones((rows, cols), bool))
    if len(bad) and refine == "saddle":
        # Same remedy as for a runaway: the corner's own edges only.
        k = bad[:, 0] * cols + bad[:, 1]
        sp = _spacing(xi.reshape(rows, cols, 2)).ravel()[k]
        D, height = _directions(xi, rows, cols)
        h = _windows(sp) if window is None else np.full(len(k), window)
        h = np.maximum(np.minimum(h, room[k]), 2)
        out[k], runaway = _refine_saddle(
            img, xi[k], h, CAP_PIXELS * f + CAP_FRACTION * sp, refine_sigma, D[k], height[k]
        )
        bad, res = lattice._inconsistent(out.reshape(rows, cols, 2), np.ones((rows, cols), bool))
        if runaway.any():
            raise _Miss(f"{int(runaway.sum())} corners ran away in the final refinement")
    if len(bad):
        bad = _second_opinion(out.reshape(rows, cols, 2), bad)
    if len(bad):
        raise _Miss(
            f"after refinement {len(bad)} corners disagree with their neighbours "
            f"(by up to {np.nanmax(res):.2f} of the spacing)"
        )
    return out


def _second_opinion(X, bad):
    """The corners of ``bad`` (lattice indices ``(M, 2)`` into the complete grid ``X (a, b, 2)``) that
    still disagree: the interior ones, and those of the outer ring that the ``SECOND_RADIUS``
    block's prediction refuses too (``lattice.CHECK_TOLERANCE``)."""
    a, b = X.shape[:2]
    outer = (bad[:, 0] == 0) | (bad[:, 0] == a - 1) | (bad[:, 1] == 0) | (bad[:, 1] == b - 1)
    if not outer.any():
        return bad
    edge = bad[outer]
    pred, spacing, _ = lattice._neighbour_predictions(X, np.ones((a, b), bool), edge, SECOND_RADIUS)
    with np.errstate(invalid="ignore", divide="ignore"):
        res = np.linalg.norm(pred - X[edge[:, 0], edge[:, 1]], axis=1) / spacing
    still = np.ones(len(bad), bool)
    still[np.flatnonzero(outer)[res <= lattice.CHECK_TOLERANCE]] = False
    return bad[still]


def _refine_capped(img, xi, rows, cols, window, presmooth, bounds, unit, where, room=None):
    """Saddle refinement with the displacement cap; corners that hit it are tried again with edge bands.

    ``unit`` is the size of a level pixel in ``img``'s pixels (the accuracy of ``xi``);
    """
    sp = _spacing(xi.reshape(rows, cols, 2)).ravel()
    h = _windows(sp, *bounds) if window is None else np.full(len(xi), window)
    if room is not None:
        h = np.maximum(np.minimum(h, room), 2)
    cap = CAP_PIXELS * unit + CAP_FRACTION * sp
    out, runaway = _refine_saddle(img, xi, h, cap, presmooth)
    if runaway.any():
        # A neighbouring edge (the board's border on an oblique view, under blur) pulls the
        # corner: keep to the pixels on the corner's own two edges.
        D, height = _directions(xi, rows, cols)
        k = np.flatnonzero(runaway)
        out[k], runaway[k] = _refine_saddle(img, xi[k], h[k], cap[k], presmooth, D[k], height[k])
    if runaway.any():
        raise _Miss(f"{int(runaway.sum())} corners ran away {where}")
    return out


def _directions(xi, rows, cols):
    """Unit directions along the rows and the columns at each corner of a complete grid, ``(N, 2, 2)``,
    and each corner's smallest cell height (the lattice's area per corner over its longer step), ``(N,)``."""
    X = xi.reshape(rows, cols, 2)
    along = np.gradient(X, axis=1).reshape(-1, 2)
    down = np.gradient(X, axis=0).reshape(-1, 2)
    la, ld = np.linalg.norm(along, axis=1), np.linalg.norm(down, axis=1)
    height = np.abs(along[:, 0] * down[:, 1] - along[:, 1] * down[:, 0]) / np.maximum(la, ld)
    D = np.stack([along / la[:, None], down / ld[:, None]], axis=-2)
    return D, height


# --- partial boards ---------------------------------------------------------------------

#: A partial view must show at least this many corners, spanning two rows and two columns.
PARTIAL_MIN = 6
#: In a partial view a corner is kept only if the intensity on a ring of PARTIAL_RING of
#: its spacing is point-symmetric to within PARTIAL_ODD_MAX (odd over even rms): a corner
#: half covered by the occluder fails (0.4-0.7), a clear one scores below 0.1 on
#: rendered boards and below 0.25 on 99 % of the real photographs' corners.
PARTIAL_RING = 0.4
PARTIAL_ODD_MAX = 0.3
#: A hole of a partial lattice is filled only when at least this many of the 24 nodes
#: around it are known: at the lattice's open sides a prediction from one side only
#: extrapolates into the occluder.
PARTIAL_HOLE_NEIGHBOURS = 8
#: The cells of a partial lattice must alternate dark and light in at least this
#: fraction of its complete cells (a lattice grown onto the occluder does not).
PARTIAL_COLOUR_AGREEMENT = 0.9
#: The board's edge test on a side of a partial lattice: the cells just beyond the side
#: must alternate dark and light (the board's outer squares), each differing from the
#: mid-level by at least this fraction of the lattice's cell contrast ...
EDGE_CELL_FRACTION = 0.3
#: ... and the cells one further out (the margin) must all be light, within this
#: fraction of the contrast of the light cells' level.
MARGIN_FRACTION = 0.5


def _detect_partial(img, f, cols, rows, mask, sigma, max_seeds):
    """The largest lattice on the level, its visible corners indexed into the board, or ``_Miss``.

    Returns ``(xi_level, index, smooth)``.
    """
    level, smooth, radius, P, contrast, odd = _level_candidates(img, f, cols * rows, mask, sigma)
    if len(P) < PARTIAL_MIN:
        raise _Miss(f"only {len(P)} corner-like points")
    best = {}
    for grid in _grown_lattices(P, contrast, odd, smooth, max_seeds):
        if len(grid) > len(best):
            best = grid
    if len(best) < PARTIAL_MIN:
        raise _Miss(f"{len(P)} corner-like points; the largest lattice has {len(best)} corners")
    G = lattice._grid_array(best)
    what = f"the largest lattice has {len(best)} corners spanning {G.shape[0]} x {G.shape[1]}"
    if sorted(G.shape) > sorted((cols, rows)) or max(G.shape) > max(cols, rows) or min(G.shape) > min(cols, rows):
        raise _Miss(f"{what}, more than the board's {cols} x {rows}")
    ok = G >= 0
    X = np.where(ok[..., None], P[np.maximum(G, 0)], np.nan)
    X, ok = _fill_verified_holes(X, ok, contrast[G[ok]], smooth, radius)
    bad, res = lattice._inconsistent(X, ok)
    unverified = np.isnan(res)
    if np.any(~unverified & (res > lattice.CHECK_TOLERANCE)):
        raise _Miss(
            f"{what}; {int(np.sum(res > lattice.CHECK_TOLERANCE))} of its corners disagree with their neighbours"
        )
    drop = np.argwhere(ok)[unverified]
    ok[drop[:, 0], drop[:, 1]] = False
    keep_r, keep_c = ok.any(axis=1), ok.any(axis=0)
    X, ok = X[keep_r][:, keep_c], ok[keep_r][:, keep_c]
    if ok.sum() < PARTIAL_MIN or min(ok.shape) < 2:
        raise _Miss(f"{what}; too few of its corners can be checked against their neighbours")
    index = _index_partial(X, ok, level, cols, rows, what)
    return X[ok], index[ok], smooth


def _fill_verified_holes(X, ok, contrast, smooth, radius):
    """Holes with enough neighbours that pass the corner tests are filled; the others stay holes."""
    med = np.median(contrast)
    holes = np.argwhere(~ok)
    if not len(holes):
        return X, ok
    pred, spacing, count = lattice._neighbour_predictions(X, ok, holes)
    go = np.isfinite(pred[:, 0]) & (count >= PARTIAL_HOLE_NEIGHBOURS)
    if not go.any():
        return X, ok
    holes, pred, spacing = holes[go], pred[go], spacing[go]
    new, runaway = _refine_saddle(smooth, pred, _windows(spacing, *LEVEL_WINDOW), HOLE_MOVE * spacing, 0.0)
    (odd, con, _, _), _ = _best_ring_scores(smooth, new, radius)
    good = ~runaway & (odd < HOLE_ODD_MAX) & (con > HOLE_CONTRAST * med)
    X, ok = X.copy(), ok.copy()
    X[holes[good, 0], holes[good, 1]] = new[good]
    ok[holes[good, 0], holes[good, 1]] = True
    return X, ok


def _cell_shades(smooth, X, ok):
    """Shade at the centre of every cell of the lattice whose four corners are known (NaN elsewhere)."""
    quad = ok[:-1, :-1] & ok[1:, :-1] & ok[:-1, 1:] & ok[1:, 1:]
    C = 0.25 * (X[:-1, :-1] + X[1:, :-1] + X[:-1, 1:] + X[1:, 1:])
    shade = np.full(quad.shape, np.nan)
    shade[quad] = _bilinear(smooth, C[quad])
    return shade


def _index_partial(X, ok, smooth, cols, rows, what):
    """Board indices of the lattice's nodes, ``(a, b)`` int array, if exactly one placement fits."""
    a, b = ok.shape
    shade = _cell_shades(smooth, X, ok)
    known = np.isfinite(shade)
    if known.sum() < 2:
        raise _Miss(f"{what}; too few complete cells to tell dark from light")
    parity = np.add.outer(np.arange(a - 1), np.arange(b - 1)) % 2
    m0, m1 = np.nanmean(np.where(parity == 0, shade, np.nan)), np.nanmean(np.where(parity == 1, shade, np.nan))
    dark = 0 if m0 < m1 else 1  # parity of the dark cells
    mid, amp = 0.5 * (m0 + m1), 0.5 * abs(m1 - m0)
    agree = ((shade < mid) == (parity == dark))[known]
    if not np.isfinite(amp) or amp <= 0 or agree.mean() < PARTIAL_COLOUR_AGREEMENT:
        raise _Miss(f"{what}; its cells do not alternate dark and light")
    edges = _board_edges(X, ok, smooth, dark, mid, amp)  # top, bottom, left, right
    placements = []
    for T in (False, True):
        Y, Yok, E = (X, ok, edges) if not T else (X.transpose(1, 0, 2), ok.T, edges[2:] + edges[:2])
        dk = dark
        A, B = Yok.shape
        if A > rows or B > cols:
            continue
        for fr in (1, -1):
            for fc in (1, -1):
                Z = Y[::fr, ::fc]
                top, bottom = (E[0], E[1]) if fr == 1 else (E[1], E[0])
                left, right = (E[2], E[3]) if fc == 1 else (E[3], E[2])
                # Flipping an odd number of cells along an axis moves the dark parity.
                d = (dk + (A - 2 if fr == -1 else 0) + (B - 2 if fc == -1 else 0)) % 2
                along = np.nanmean((Z[:, 1:] - Z[:, :-1]).reshape(-1, 2), axis=0)
                down = np.nanmean((Z[1:] - Z[:-1]).reshape(-1, 2), axis=0)
                if along[0] * down[1] - along[1] * down[0] <= 0:  # OpenCV's handedness
                    continue
                for r0 in range(rows - A + 1):
                    for c0 in range(cols - B + 1):
                        if (d + r0 + c0) % 2:  # board cell (0, 0) is dark
                            continue
                        if (
                            (top and r0 != 0)
                            or (bottom and r0 + A != rows)
                            or (left and c0 != 0)
                            or (right and c0 + B != cols)
                        ):
                            continue
                        r, c = np.mgrid[0:A, 0:B]
                        idx = (r0 + r) * cols + (c0 + c)
                        # Back to the lattice's own layout.
                        idx = idx[::fr, ::fc]
                        placements.append((idx.T if T else idx, down))
    if not placements:
        raise _Miss(f"{what}; no placement on the {cols} x {rows} board fits its colours and edges")
    n = cols * rows
    first = placements[0][0][ok]

    def same(p):
        q = p[ok]
        if np.array_equal(q, first) or np.array_equal(q, n - 1 - first):
            return True
        if cols == rows:
            r, c = np.divmod(first, cols)
            return any(np.array_equal(q, g) for g in (c * cols + (cols - 1 - r), (cols - 1 - c) * cols + r))
        return False

    if not all(same(p) for p, _ in placements):
        raise _Miss(
            f"{what}; its place on the board is ambiguous ({len(placements)} placements fit: the "
            f"visible part touches no recognisable edge of the board)"
        )
    # Equivalent under the board's own symmetry: the rule of full boards (rows top to bottom).
    downs = [d[1] / max(np.linalg.norm(d), 1e-12) for _, d in placements]
    return placements[int(np.argmax(downs))][0]


def _board_edges(X, ok, smooth, dark, mid, amp):
    """For each side of the lattice (top, bottom, left, right): is it provably the board's edge?

    Beyond the last row of inner corners lie the board's outer squares (alternating
    dark and light) and then the light margin; an occluder or the frame shows neither.
    """
    out = []
    H, W = smooth.shape
    for axis, end in ((0, 0), (0, -1), (1, 0), (1, -1)):
        Y, Yok = (X, ok) if axis == 0 else (X.transpose(1, 0, 2), ok.T)
        if end == -1:
            Y, Yok = Y[::-1], Yok[::-1]
        if len(Y) < 2:
            out.append(False)
            continue
        e, inner_row = Y[0], Y[1]
        valid = Yok[0] & Yok[1]
        y1 = 2 * e - inner_row  # the board's outer corners, if it ends here
        y2 = 3 * e - 2 * inner_row
        pair = valid[:-1] & valid[1:]
        if pair.sum() < 2:
            out.append(False)
            continue
        cells = 0.25 * (e[:-1] + e[1:] + y1[:-1] + y1[1:])[pair]
        margin = 0.25 * (y1[:-1] + y1[1:] + y2[:-1] + y2[1:])[pair]
        pts = np.concatenate([cells, margin])
        if not (np.all(pts >= 1) and np.all(pts[:, 0] <= W - 2) and np.all(pts[:, 1] <= H - 2)):
            out.append(False)
            continue
        j = np.flatnonzero(pair)
        # Lattice cell (0, j) of this side has parity j (row 0); the outer cell is row -1.
        par = (j - 1) % 2  # the same on the transposed sides
        if end == -1:
            n_rows = Yok.shape[0]
            par = (j + n_rows - 1) % 2
        want_dark = par == dark
        if want_dark.all() or not want_dark.any():
            out.append(False)
            continue
        s_cells = _bilinear(smooth, cells)
        s_margin = _bilinear(smooth, margin)
        # Levels of this side's own outer cells (illumination varies across a board).
        lo, hi = s_cells[want_dark].max(), s_cells[~want_dark].min()
        alternate = hi - lo > 2 * EDGE_CELL_FRACTION * amp
        light = np.all(s_margin > hi - MARGIN_FRACTION * (hi - lo))
        out.append(bool(alternate and light))
    return out


def _refine_partial(img, smooth, f, xi_level, index, cols, rows, window, refine_sigma):
    """Step 4 for the visible corners of a partial view; corners that run away are left out."""
    order = np.argsort(index)
    xi_level, index = xi_level[order], index[order]
    n = cols * rows
    X = np.full((n, 2), np.nan)
    X[index] = xi_level
    X = X.reshape(rows, cols, 2)
    d = np.full((rows, cols), np.inf)
    dc = np.linalg.norm(X[:, 1:] - X[:, :-1], axis=-1)
    dr = np.linalg.norm(X[1:] - X[:-1], axis=-1)
    for D, sl_a, sl_b in ((dc, np.s_[:, 1:], np.s_[:, :-1]), (dr, np.s_[1:], np.s_[:-1])):
        D = np.where(np.isfinite(D), D, np.inf)
        d[sl_a] = np.minimum(d[sl_a], D)
        d[sl_b] = np.minimum(d[sl_b], D)
    sp = d.reshape(-1)[index]
    if f > 1:
        xi_level, run = _refine_saddle(
            smooth, xi_level, _windows(sp, *LEVEL_WINDOW), CAP_PIXELS + CAP_FRACTION * sp, 0.0
        )
        xi_level[run] = np.nan
    xi = _to_full(xi_level, f)
    sp = sp * f
    room = np.floor(np.minimum(xi, np.array(img.shape[::-1]) - 1 - xi).min(axis=1)) - 1
    keep = np.isfinite(xi[:, 0]) & (np.nan_to_num(room, nan=-1) >= 2)
    xi, index, sp, room = xi[keep], index[keep], sp[keep], room[keep].astype(int)
    h = _windows(sp) if window is None else np.full(len(xi), window)
    h = np.maximum(np.minimum(h, room), 2)
    out, run = _refine_saddle(img, xi, h, CAP_PIXELS * f + CAP_FRACTION * sp, refine_sigma)
    # A corner half hidden by the occluder refines to a wrong place: its wider
    # neighbourhood is not point-symmetric.
    odd = _ring_scores(smooth, (out - 0.5 * (f - 1)) / f, np.maximum(RING_RADIUS, PARTIAL_RING * sp / f))[0]
    keep = ~run & (odd < PARTIAL_ODD_MAX)
    out, index = out[keep], index[keep]
    Y = np.full((n, 2), np.nan)
    Y[index] = out
    valid = np.zeros(n, bool)
    valid[index] = True
    bad, res = lattice._inconsistent(Y.reshape(rows, cols, 2), valid.reshape(rows, cols))
    if np.any(res > lattice.CHECK_TOLERANCE):
        raise _Miss(
            f"after refinement {int(np.sum(res > lattice.CHECK_TOLERANCE))} corners disagree with their neighbours"
        )
    if len(index) < PARTIAL_MIN:
        raise _Miss(f"only {len(index)} corners survive the refinement")
    return out, index
