"""Zhang's closed-form initialization of a camera from views of a plane (beyond §2.2 and App. C).

The notes calibrate from one view of a non-coplanar target. A printed
checkerboard is flat, and one view of a plane determines only a homography;
several views at different tilts determine the intrinsics in closed form
(Zhang [1]_), and then each view's pose. :mod:`.multiview` starts its joint
refinement from here.

References
----------
.. [1] Z. Zhang, "A flexible new technique for camera calibration", IEEE Trans.
   PAMI 22(11):1330-1334, 2000. doi:10.1109/34.888718.
"""

from __future__ import annotations

import numpy as np

from .._validate import DegenerateConfigurationError, as_camera
from ..camera import Camera
from ..rotation import nearest_rotation
from .linear import (
    _RANK_RTOL,
    _dlt_rows,
    _is_planar,
    _smallest_singular,
    hartley_normalization,
    linear_calibration,
)


def _initial_views(W_list, xi_list, initial):
    """Starting intrinsics ``(pi, s, k)`` and the starting camera of every view.

    From ``initial`` when given (a Camera: its intrinsics, with each view's
    pose computed; a sequence: every view's camera); otherwise Zhang's
    closed form from the planar views, or the median of the non-planar
    views' linear calibrations (App. C). Every view's points must be in
    front of its starting camera.
    """
    K, starts, k0 = _from_initial(initial, len(W_list))
    if starts is None:
        K, starts = _computed_starts(W_list, xi_list, K)
    for v, cam in enumerate(starts):
        behind = int(np.count_nonzero(~cam.in_front(W_list[v])))
        if behind and isinstance(initial, (list, tuple)):
            raise ValueError(
                f"initial: view {v} has {behind} of {W_list[v].shape[0]} points behind its starting camera (X3 <= 0)"
            )
        if behind:
            raise DegenerateConfigurationError(
                f"the initialization places {behind} of {W_list[v].shape[0]} points of view {v} behind "
                "the camera; the correspondences of that view are probably wrong"
            )
    return np.array([K[0, 2], K[1, 2]]), np.array([K[0, 0], K[1, 1]]), k0, starts


def _from_initial(initial, V):
    """``(K, starts, k0)`` from the user's ``initial``: None, a Camera or V Cameras."""
    if initial is None:
        return None, None, np.zeros(2)
    if isinstance(initial, Camera):
        first, starts = initial, None
    elif isinstance(initial, (list, tuple)):
        if len(initial) != V:
            raise ValueError(f"initial must have one Camera per view ({V}), got {len(initial)}")
        starts = [as_camera(c, f"initial[{v}]") for v, c in enumerate(initial)]
        first = starts[0]
    else:
        raise ValueError(f"initial must be None, a Camera or a sequence of Cameras, got {type(initial).__name__}")
    pi0, s0 = first.pi, first.s
    return np.array([[s0[0], 0, pi0[0]], [0, s0[1], pi0[1]], [0, 0, 1.0]]), starts, first.k


def _computed_starts(W_list, xi_list, K):
    """Every view's starting camera; ``K`` from Zhang's closed form or App. C when None."""
    V = len(W_list)
    planar = [_is_planar(w) for w in W_list]
    homographies = {}
    for v in range(V):
        if planar[v]:
            c, E = _plane_frame(W_list[v])
            uv = (W_list[v] - c) @ E[:2].T
            homographies[v] = (_homography(uv, xi_list[v], f"view {v}"), c, E)
    linear = {}
    if K is None:
        K, linear = _starting_intrinsics(homographies, W_list, xi_list, planar)
    starts = []
    for v in range(V):
        if planar[v]:
            R, t = _extrinsics_from_homography(homographies[v][0], K, *homographies[v][1:])
            starts.append(Camera.from_matrix(R, t, K[:2, 2], (K[0, 0], K[1, 1])))
        else:
            starts.append(linear[v] if v in linear else _linear_view(W_list[v], xi_list[v], v))
    return K, starts


def _starting_intrinsics(homographies, W_list, xi_list, planar):
    """K from two or more plane homographies (Zhang), else the median of the 3-D views' linear K."""
    if len(homographies) >= 2:
        return _zhang_intrinsics(
            [h[0] for h in homographies.values()], np.concatenate([xi_list[v] for v in homographies])
        ), {}
    if len(homographies) < len(W_list):
        linear = {v: _linear_view(W_list[v], xi_list[v], v) for v in range(len(W_list)) if not planar[v]}
        return np.median(np.stack([c.K for c in linear.values()]), axis=0), linear
    raise DegenerateConfigurationError(
        "one view of a planar target cannot determine the intrinsics; give at least two "
        "views (three or more recommended) at different tilts, or a non-coplanar target"
    )


def _linear_view(W, xi, v):
    """linear_calibration of one view, with the view named in any error."""
    try:
        return linear_calibration(W, xi)
    except DegenerateConfigurationError as exc:
        raise DegenerateConfigurationError(f"view {v}: {exc}") from None


def _plane_frame(W):
    """Centroid c and a rotation E whose first two rows span the plane of W."""
    c = W.mean(axis=0)
    _, U = np.linalg.eigh((W - c).T @ (W - c))
    E = np.array([U[:, 2], U[:, 1], np.cross(U[:, 2], U[:, 1])])
    return c, E


def _homography(uv, xi, name):
    """Normalized DLT for ``xi ~ H [uv; 1]``: 2N x 9 system, smallest singular vector."""
    if uv.shape[0] < 4:
        raise DegenerateConfigurationError(f"{name}: a planar view needs at least 4 points, got {uv.shape[0]}")
    try:
        un, Tu = hartley_normalization(uv)
    except DegenerateConfigurationError:
        raise DegenerateConfigurationError(
            f"{name}: its target points (W_views) all coincide; they cannot determine a homography"
        ) from None
    try:
        xn, Tx = hartley_normalization(xi)
    except DegenerateConfigurationError:
        raise DegenerateConfigurationError(
            f"{name}: its pixel points (xi_views) all coincide; they cannot determine a homography"
        ) from None
    sing, Vt = _smallest_singular(_dlt_rows(un, xn))
    if sing[-2] <= _RANK_RTOL * sing[0]:
        raise DegenerateConfigurationError(
            f"{name}: the homography is not determined (the target points are collinear)"
        )
    return np.linalg.solve(Tx, Vt[-1].reshape(3, 3) @ Tu)


def _zhang_row(H, i, j):
    """``h_i^T B h_j`` as a row acting on ``b = (B11, B22, B13, B23, B33)`` (zero skew)."""
    hi, hj = H[:, i], H[:, j]
    return np.array(
        [hi[0] * hj[0], hi[1] * hj[1], hi[2] * hj[0] + hi[0] * hj[2], hi[2] * hj[1] + hi[1] * hj[2], hi[2] * hj[2]]
    )


def _zhang_intrinsics(Hs, xi_all):
    """Zhang's closed form for K (zero skew) from plane homographies.

    Each homography ``H = lambda K [r1 r2 T]`` gives two linear equations in
    ``B = K^-T K^-1`` because ``r1`` and ``r2`` are orthonormal:
    ``h1^T B h2 = 0`` and ``h1^T B h1 = h2^T B h2``. With zero skew
    ``B12 = 0`` and ``b = (B11, B22, B13, B23, B33)`` is the null vector of
    the stacked equations; K follows in closed form.
    """
    # Pixels of order 1000 make the products h_i h_j span six orders of
    # magnitude; a similarity on the pixels (which keeps K zero-skew upper
    # triangular) conditions the system, and is undone on K.
    _, Nx = hartley_normalization(xi_all)
    rows = []
    for H in Hs:
        Hn = Nx @ H
        Hn = Hn / np.linalg.norm(Hn)
        rows += [_zhang_row(Hn, 0, 1), _zhang_row(Hn, 0, 0) - _zhang_row(Hn, 1, 1)]
    _, sing, Vt = np.linalg.svd(np.array(rows))
    if sing[-2] <= 1e-9 * sing[0]:
        raise DegenerateConfigurationError(
            "the planar views do not determine the intrinsics (their planes are parallel or the "
            "views are too few); tilt the target differently in each view"
        )
    b = Vt[-1]
    if b[0] < 0:
        b = -b
    B11, B22, B13, B23, B33 = b
    cx, cy = -B13 / B11, -B23 / B22
    lam = B33 - B13**2 / B11 - B23**2 / B22
    if not (B11 > 0 and B22 > 0 and lam > 0):
        raise DegenerateConfigurationError(
            "Zhang's closed form gives no real focal lengths: the homographies are not consistent "
            "with a zero-skew camera (check the correspondences, or add views at more varied tilts: "
            "nearly parallel target planes leave the intrinsics undetermined)"
        )
    Kn = np.array([[np.sqrt(lam / B11), 0, cx], [0, np.sqrt(lam / B22), cy], [0, 0, 1.0]])
    K = np.linalg.solve(Nx, Kn)
    return K / K[2, 2]


def _extrinsics_from_homography(H, K, c, E):
    """R, t of a view from ``H = lambda K [r1 r2 T]`` in the plane frame (c, E)."""
    M = np.linalg.solve(K, H)
    lam = 2.0 / (np.linalg.norm(M[:, 0]) + np.linalg.norm(M[:, 1]))
    r1, r2, T = lam * M[:, 0], lam * M[:, 1], lam * M[:, 2]
    if T[2] < 0:  # H is known only up to sign: the target must be in front
        r1, r2, T = -r1, -r2, -T
    Rp = nearest_rotation(np.column_stack([r1, r2, np.cross(r1, r2)]))
    R = Rp @ E  # X = Rp E (W - c) + T = R (W - t)
    return R, c - R.T @ T
