"""Step 3 of the checkerboard detector (§2.2, Imaging): growing the lattice of corners, trimming, checking and ordering it.

All positions here are level pixels (see :mod:`.candidates`); every tolerance is a
fraction of the local corner spacing, so none depends on the picture's size.
"""

from __future__ import annotations

import numpy as np

from ._image import _bilinear, _bilinear_at

__all__: list[str] = []

#: A predicted neighbour is accepted if a candidate lies within this fraction of the
#: step (perspective changes the spacing by far less from one corner to the next).
SNAP_TOLERANCE = 0.3
#: The edge test: two corners are lattice neighbours only if, across the midpoint of
#: the segment joining them, the intensity at +-EDGE_OFFSET of its length differs by at
#: least EDGE_FRACTION of the seed's contrast (one side is a dark cell, the other a light
#: one). A two-cell step has a corner at its midpoint, a diagonal step a cell centre,
#: and a step off the board lands on the uniform margin: none passes.
EDGE_OFFSET = 0.25
EDGE_FRACTION = 1.0
#: A corner is checked against the homography fitted to its lattice neighbours within
#: this many rows and columns (a 5 x 5 block absorbs perspective and local distortion).
CHECK_RADIUS = 2
#: ... and must lie within this fraction of the local spacing of that prediction. A
#: corner snapped to the wrong candidate is off by a third of the spacing or more; lens
#: distortion bends a 5 x 5 block by a few hundredths.
CHECK_TOLERANCE = 0.12
#: A homography has 8 degrees of freedom (4 points); a prediction needs one neighbour more,
#: so that a single wrong neighbour shows as a misfit instead of being fitted exactly.
MIN_NEIGHBOURS = 5
#: The seed's lattice directions: among its INITIAL_NEIGHBOURS nearest candidates that pass
#: the edge test, the nearest, and the nearest one at least asin(STEP_MIN_SINE) = 30 degrees
#: away from it and less than STEP_LENGTH_RATIO times as long (perspective rarely does more).
INITIAL_NEIGHBOURS = 8
STEP_MIN_SINE = 0.5
STEP_LENGTH_RATIO = 2.0
#: Orientations whose light-minus-dark contrast is within this fraction of the largest
#: contrast are tied (the colours cannot tell them apart: a symmetric board).
COLOUR_TIE = 0.25


def _edge_ok(smooth, a, b, amp):
    """The edge test (``EDGE_OFFSET``, ``EDGE_FRACTION``) for segments ``a -> b``, ``(N, 2)`` each."""
    v = b - a
    m = 0.5 * (a + b)
    # The points m +- EDGE_OFFSET n, n = (-v_row, v_col) the segment's normal, written
    # per coordinate (the same roundings): both sides in one sampler call, few numpy calls
    # (the growth runs this on a dozen points per front).
    dc, dr = EDGE_OFFSET * v[..., 1], EDGE_OFFSET * v[..., 0]
    mc, mr = m[..., 0], m[..., 1]
    s = _bilinear_at(smooth, np.concatenate([mc - dc, mc + dc]), np.concatenate([mr + dr, mr - dr]))
    n = len(mc)
    return np.abs(s[:n] - s[n:]) > EDGE_FRACTION * amp


def _initial_steps(P, k, tree, smooth, amp):
    """Two lattice vectors at candidate ``k``: the nearest neighbours that pass the edge test.

    Returns ``(a, b)`` or None.
    """
    m = min(INITIAL_NEIGHBOURS + 1, len(P))  # the query returns the seed itself first
    _, nb = tree.query(P[k], m)
    nb = np.atleast_1d(nb)[1:]
    nb = nb[nb < len(P)]
    if len(nb) < 2:
        return None
    V = P[nb] - P[k]
    V = V[_edge_ok(smooth, np.broadcast_to(P[k], V.shape), P[nb], amp)]
    if len(V) < 2:
        return None
    L = np.linalg.norm(V, axis=1)
    order = np.argsort(L)
    V, L = V[order], L[order]
    a = V[0]
    sin = (a[0] * V[:, 1] - a[1] * V[:, 0]) / (L * L[0])
    # Near perpendicular and of similar length: the lattice's second direction.
    cand = np.flatnonzero((np.abs(sin) > STEP_MIN_SINE) & (L < STEP_LENGTH_RATIO * L[0]))
    if not len(cand):
        return None
    return a, V[cand[0]]


def _grow(P, seed, steps, tree, smooth, amp):
    """Growth of the corner lattice from ``seed`` (step 3), one ring of new corners at a time.

    Each corner predicts its four neighbours (extrapolating the last step where
    there is one, which follows perspective) and the nearest candidate within
    ``SNAP_TOLERANCE`` of the step that passes the edge test is taken. The
    predictions of a whole front are matched at once. Returns a dict
    ``(i, j) -> candidate index``.
    """
    # The per-corner bookkeeping runs on Python floats (the same IEEE operations as on
    # numpy's 2-vectors, without their per-call set-up); the matching stays in numpy.
    Pl = P.tolist()
    grid = {(0, 0): seed}
    at = {seed: (0, 0)}
    local = {(0, 0): (tuple(float(x) for x in steps[0]), tuple(float(x) for x in steps[1]))}
    front = [(0, 0)]
    dirs = ((1, 0), (-1, 0), (0, 1), (0, -1))
    while front:
        src, dst, pred, psrc = [], [], [], []
        for i, j in front:
            px, py = p = Pl[grid[i, j]]
            (ax, ay), (bx, by) = local[i, j]
            for di, dj in dirs:
                nij = (i + di, j + dj)
                if nij in grid:
                    continue
                back = (i - di, j - dj)
                if back in grid:
                    qx, qy = Pl[grid[back]]
                    pred.append((2 * px - qx, 2 * py - qy))
                else:
                    pred.append((px + di * ax + dj * bx, py + di * ay + dj * by))
                psrc.append(p)
                src.append((i, j))
                dst.append((di, dj))
        if not pred:
            break
        pred, psrc = np.array(pred), np.array(psrc)
        dist, k = tree.query(pred)
        d = pred - psrc
        # The step's length as np.linalg.norm computes it (the sum of the two squares), without its set-up.
        ok = (k < len(P)) & (dist < SNAP_TOLERANCE * np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]))
        kk = np.minimum(k, len(P) - 1)
        ok &= _edge_ok(smooth, psrc, P[kk], amp)
        front = []
        for n, c in zip(np.flatnonzero(ok).tolist(), k[ok].tolist()):
            (i, j), (di, dj) = src[n], dst[n]
            nij = (i + di, j + dj)
            if nij in grid or c in at:
                continue
            grid[nij] = c
            at[c] = nij
            (cx, cy), (sx, sy) = Pl[c], Pl[grid[i, j]]
            va, vb = local[i, j]
            local[nij] = ((di * (cx - sx), di * (cy - sy)), vb) if di else (va, (dj * (cx - sx), dj * (cy - sy)))
            front.append(nij)
    return grid


def _grid_array(grid):
    """A dict ``(i, j) -> index`` as an ``(ni, nj)`` array with -1 where there is no corner."""
    ij = np.array(list(grid.keys()))
    i0, j0 = ij.min(axis=0)
    ni, nj = ij.max(axis=0) - (i0, j0) + 1
    G = np.full((ni, nj), -1)
    G[ij[:, 0] - i0, ij[:, 1] - j0] = list(grid.values())
    return G


def _window_counts(valid, a, b):
    """Number of True in every ``a x b`` window of ``valid`` (2-D cumulative sums), shape ``(ni-a+1, nj-b+1)``."""
    c = np.pad(np.cumsum(np.cumsum(valid.astype(int), 0), 1), ((1, 0), (1, 0)))
    return c[a:, b:] - c[:-a, b:] - c[a:, :-b] + c[:-a, :-b]


def _fit_homographies(U, X, w):
    """Batched DLT: homographies ``H`` with ``X ~ H U`` from weighted correspondences.

    ``U, X : (N, K, 2)``, ``w : (N, K)`` (0 drops a pair). Returns ``(N, 3, 3)``.
    """
    N, K = w.shape
    one, zero = np.ones((N, K)), np.zeros((N, K))
    u, v, x, y = U[..., 0], U[..., 1], X[..., 0], X[..., 1]
    r1 = np.stack([u, v, one, zero, zero, zero, -x * u, -x * v, -x], -1)
    r2 = np.stack([zero, zero, zero, u, v, one, -y * u, -y * v, -y], -1)
    A = np.concatenate([r1, r2], axis=1) * np.concatenate([w, w], axis=1)[..., None]
    M = np.matmul(A.transpose(0, 2, 1), A)
    # The least-squares solution is the eigenvector of M = A^T A with the smallest
    # eigenvalue. U is centred on the target and X on its neighbours' centroid, so H[2, 2]
    # is about 1, never near 0: the solution with H[2, 2] = 1 (the 8 x 8 normal equations)
    # is within the misfit of that eigenvector, and one step of inverse iteration from it
    # reaches the eigenvector to rounding (the smallest eigenvalue, the squared misfit, is
    # orders of magnitude below the next). Two batched solves cost a fifth of a 9 x 9 eigh
    # per fit. Fits with fewer than 5 pairs (singular) or whose solve fails keep the eigh.
    few = (w > 0).sum(axis=1) < 5
    Ms = np.where(few[:, None, None], np.eye(9), M)
    try:
        h = np.linalg.solve(Ms[:, :8, :8], -Ms[:, :8, 8:])[..., 0]
        h = np.concatenate([h, np.ones((N, 1))], axis=1)
        g = np.linalg.solve(Ms, h[..., None])[..., 0]
    except np.linalg.LinAlgError:
        g = np.full((N, 9), np.nan)
    with np.errstate(invalid="ignore", over="ignore"):
        g /= np.linalg.norm(g, axis=1, keepdims=True)
    bad = few | ~np.isfinite(g).all(axis=1)
    if bad.any():
        g[bad] = np.linalg.eigh(M[bad])[1][..., 0]
    return g.reshape(N, 3, 3)


def _neighbour_predictions(X, valid, targets, radius=CHECK_RADIUS):
    """Each target node's position predicted by a homography from its valid neighbours.

    ``X : (ni, nj, 2)`` positions (anything where not ``valid``), ``targets : (M, 2)``
    lattice indices. Returns ``(pred, spacing, count)``: ``(M, 2)`` predictions (NaN
    with fewer than ``MIN_NEIGHBOURS`` neighbours), the neighbours' mean spacing and their number.
    """
    ni, nj = valid.shape
    d = np.arange(-radius, radius + 1)
    di, dj = (a.ravel() for a in np.meshgrid(d, d, indexing="ij"))
    off = (di != 0) | (dj != 0)
    di, dj = di[off], dj[off]
    I, J = targets[:, :1] + di, targets[:, 1:] + dj  # (M, K)
    inside = (I >= 0) & (I < ni) & (J >= 0) & (J < nj)
    Ic, Jc = np.clip(I, 0, ni - 1), np.clip(J, 0, nj - 1)
    w = (inside & valid[Ic, Jc]).astype(float)
    Xn = np.where(w[..., None] > 0, X[Ic, Jc], 0.0)
    count = w.sum(1)
    centre = (Xn * w[..., None]).sum(1) / np.maximum(count, 1)[:, None]
    # Spacing: mean distance between valid row- or column-adjacent nodes around the target.
    spacing = _local_spacing(X, valid, targets, radius)
    scale = np.where(spacing > 0, spacing, 1.0)
    U = np.stack([np.broadcast_to(di, I.shape), np.broadcast_to(dj, I.shape)], -1).astype(float)
    H = _fit_homographies(U, (Xn - centre[:, None]) / scale[:, None, None], w)
    with np.errstate(divide="ignore", invalid="ignore"):
        pred = H[:, :2, 2] / H[:, 2:, 2] * scale[:, None] + centre
    pred[count < MIN_NEIGHBOURS] = np.nan
    return pred, spacing, count


def _local_spacing(X, valid, targets, radius):
    """Mean distance between adjacent valid nodes within ``radius`` of each target."""
    ni, nj = valid.shape
    dc = np.linalg.norm(X[:, 1:] - X[:, :-1], axis=-1)
    dr = np.linalg.norm(X[1:] - X[:-1], axis=-1)
    vc, vr = valid[:, 1:] & valid[:, :-1], valid[1:] & valid[:-1]
    sums = np.zeros((ni, nj))
    cnt = np.zeros((ni, nj))
    sums[:, :-1] += np.where(vc, dc, 0)
    cnt[:, :-1] += vc
    sums[:-1] += np.where(vr, dr, 0)
    cnt[:-1] += vr
    S, C = _box_sums(np.stack([sums, cnt]), radius)
    s = S[targets[:, 0], targets[:, 1]]
    c = C[targets[:, 0], targets[:, 1]]
    return np.where(c > 0, s / np.maximum(c, 1), 0.0)


def _box_sums(a, r):
    """Sums of ``a : (..., ni, nj)`` over the ``(2 r + 1)``-square around each node (zeros beyond), same shape.

    Summed-area tables of the zero-padded array, built in one buffer (no ``np.pad``:
    its set-up costs more than the sums on a lattice-sized array).
    """
    *lead, ni, nj = a.shape
    k = 2 * r + 1
    c = np.zeros((*lead, ni + k, nj + k))
    c[..., r + 1 : r + 1 + ni, r + 1 : r + 1 + nj] = a
    np.cumsum(c, axis=-2, out=c)
    np.cumsum(c, axis=-1, out=c)
    return c[..., k:, k:] - c[..., :-k, k:] - c[..., k:, :-k] + c[..., :-k, :-k]


def _inconsistent(X, valid):
    """Lattice indices ``(M, 2)`` of valid nodes that disagree with their neighbours' homography.

    Also returns the residuals in units of local spacing (NaN where too few neighbours).
    """
    targets = np.argwhere(valid)
    pred, spacing, _ = _neighbour_predictions(X, valid, targets)
    with np.errstate(invalid="ignore", divide="ignore"):
        res = np.linalg.norm(pred - X[valid], axis=1) / spacing
    bad = ~(res <= CHECK_TOLERANCE)
    return targets[bad], res


def _orient(P, G, cols, rows, smooth):
    """Put a complete lattice of corner indices in :func:`checkerboard` order (module docstring rule)."""
    options = []
    base = [G.T] if G.shape == (rows, cols) else []  # G[i, j]: i runs along a row
    if G.shape == (cols, rows):
        base.append(G)
    for B in base:
        B = B.T if B.shape == (cols, rows) else B  # now (rows, cols): B[row, col]
        for fr in (1, -1):
            for fc in (1, -1):
                options.append(B[::fr, ::fc])
    if cols == rows:
        options += [O.T for O in options]
    keep, downs = [], []
    for O in options:
        X = P[O]  # (rows, cols, 2)
        along = (X[:, 1:] - X[:, :-1]).mean(axis=(0, 1))
        down = (X[1:] - X[:-1]).mean(axis=(0, 1))
        if along[0] * down[1] - along[1] * down[0] <= 0:  # OpenCV's handedness
            continue
        centres = 0.25 * (X[:-1, :-1] + X[1:, 1:] + X[:-1, 1:] + X[1:, :-1])
        shade = _bilinear(smooth, centres)
        parity = np.add.outer(np.arange(rows - 1), np.arange(cols - 1)) % 2
        # Light minus dark if the rule holds; a 2 x 2 board has one inner cell only, and is
        # compared with the mid-grey at its corners instead.
        light = shade[parity == 1].mean() if parity.any() else _bilinear(smooth, X).mean()
        contrast = light - shade[parity == 0].mean()
        first_col = X[-1, 0] - X[0, 0]
        keep.append((O, contrast))
        downs.append(first_col[1] / max(np.linalg.norm(first_col), 1e-12))
    if not keep:
        raise ValueError("checkerboard not found: the corner lattice has no consistent orientation")
    contrasts = np.array([c for _, c in keep])
    # Colours decide when they differ; ties (symmetric boards) go to the top-to-bottom rule.
    best = contrasts.max()
    spread = np.abs(contrasts).max()
    tied = np.flatnonzero(contrasts >= best - COLOUR_TIE * spread)
    winner = tied[np.argmax(np.array(downs)[tied])]
    return keep[winner][0]
