"""The linear (DLT) initialization of Appendix C.

With distortion set to zero the camera model becomes linear in the twelve
entries of ``q = [b1; a1; b2; a2; b3; a3]``. :func:`dlt_matrix` stacks the two
equations per point into the ``2N x 12`` homogeneous system ``Q q = 0``; its
least-squares solution is the right singular vector of the smallest singular
value; :func:`unpack_q` recovers ``pi``, ``S``, ``R`` and ``t`` from it.
:func:`linear_calibration` does both after normalizing the data
(:func:`hartley_normalization`, Hartley [1]_). The result is the starting
point ``p0`` of the nonlinear fit of §2.2.

References
----------
.. [1] R. I. Hartley, "In defense of the eight-point algorithm", IEEE Trans.
   PAMI 19(6):580-593, 1997. doi:10.1109/34.601246 (data normalization).
"""

from __future__ import annotations

import numpy as np

from .._validate import DegenerateConfigurationError, as_float_array
from ..camera import Camera
from ..rotation import matrix_to_rotvec, nearest_rotation
from ._checks import _check_pair

__all__ = ["dlt_matrix", "hartley_normalization", "linear_calibration", "unpack_q"]

# Relative tolerance below which the smallest singular value of the centred
# world points counts as zero, i.e. the points lie on a plane.
_PLANAR_RTOL = 1e-6
# Relative tolerance below which the second-smallest singular value of the
# (normalized) DLT matrix counts as zero: the null space is more than a line.
# Singular values come from the eigenvalues of Q^T Q (see _smallest_singular),
# whose rounding floor is about sqrt(eps) ~ 1e-8 relative; a well-posed,
# normalized problem has a ratio of order 0.1.
_RANK_RTOL = 1e-6


def _smallest_singular(Q):
    """Singular values (descending) and right singular vectors (rows) of a tall Q.

    They are the square roots of the eigenvalues, and the eigenvectors, of
    the small symmetric matrix ``Q^T Q``. Forming ``Q^T Q`` squares the
    condition number, which is harmless here because every caller has
    normalized its data first (Hartley): the ratio of the largest to the
    second-smallest singular value is then of order 10, and the null vector
    comes out to ~1e-15. The tall SVD would give the same numbers, but is
    several times slower and, with a multithreaded LAPACK on a busy machine,
    erratically so.
    """
    ev, U = np.linalg.eigh(Q.T @ Q)
    return np.sqrt(np.clip(ev[::-1], 0.0, None)), U[:, ::-1].T


def _plane_singular_values(W):
    """Singular values of the centred points: the third is ~0 for a plane."""
    Wc = W - W.mean(axis=0)
    return np.sqrt(np.clip(np.linalg.eigvalsh(Wc.T @ Wc)[::-1], 0.0, None))


def _is_planar(W):
    sv = _plane_singular_values(W)
    return sv[2] <= _PLANAR_RTOL * sv[0]


def hartley_normalization(points):
    """Similarity that centres points and scales them to mean distance sqrt(d).

    Hartley's normalization [1]_, the conditioning step before the linear system of
    Appendix C: translate the centroid to the origin and scale
    isotropically so that the mean distance from it is ``sqrt(d)``, making every
    coordinate of order one.

    Parameters
    ----------
    points : (N, d) array_like
        N >= 2 points of dimension d (2 for pixels, 3 for world points).

    Returns
    -------
    normalized : (N, d) ndarray
    T : (d + 1, d + 1) ndarray
        The homogeneous transform with ``[normalized, 1]^T = T [points, 1]^T``.

    Raises
    ------
    DegenerateConfigurationError
        If all points coincide (no scale can be defined).

    Examples
    --------
    >>> import numpy as np
    >>> n, T = hartley_normalization([[0.0, 0], [4, 0], [4, 4], [0, 4]])
    >>> round(float(np.linalg.norm(n, axis=1).mean()), 12), np.round(n.mean(axis=0), 12) + 0.0
    (1.414213562373, array([0., 0.]))
    >>> np.round(T @ [4, 4, 1], 12)            # the corner (4, 4) in normalized coordinates
    array([1., 1., 1.])
    """
    P = as_float_array(points, "points", ndim=2)
    if P.shape[0] < 2:
        raise ValueError(f"points must have shape (N, d) with N >= 2, got {P.shape}")
    d = P.shape[1]
    c = P.mean(axis=0)
    mean_dist = np.linalg.norm(P - c, axis=1).mean()
    if not mean_dist > 0:
        raise DegenerateConfigurationError("the points all coincide; they carry no geometric information")
    a = np.sqrt(d) / mean_dist
    T = np.eye(d + 1)
    T[:d, :d] *= a
    T[:d, d] = -a * c
    return a * (P - c), T


def dlt_matrix(W, xi):
    """The ``2N x 12`` homogeneous system ``Q q = 0`` of Appendix C.

    For each point ``w_n = [W_n; 1]`` the two rows are
    ``[w_n^T, 0_4^T, -xi_n1 w_n^T]`` and ``[0_4^T, w_n^T, -xi_n2 w_n^T]``, and
    ``q = [b1; a1; b2; a2; b3; a3]`` stacks the rows of ``[B | a]`` with
    ``B = [A R; k^T]`` and ``a = -B t``.

    Parameters
    ----------
    W : (N, 3) array_like
        World points.
    xi : (N, 2) array_like
        Their pixel coordinates.

    Returns
    -------
    Q : (2N, 12) ndarray
        Row ``2n`` and ``2n + 1`` belong to point ``n``.

    Examples
    --------
    >>> import numpy as np
    >>> Q = dlt_matrix([[1.0, 2, 3]], [[10.0, 20]])
    >>> Q.astype(int)
    array([[  1,   2,   3,   1,   0,   0,   0,   0, -10, -20, -30, -10],
           [  0,   0,   0,   0,   1,   2,   3,   1, -20, -40, -60, -20]])
    """
    W, xi = _check_pair(W, xi)
    return _dlt_rows(W, xi)


def _dlt_rows(P, xi):
    """The two rows ``[w^T, 0^T, -xi_1 w^T]``, ``[0^T, w^T, -xi_2 w^T]`` per point, ``w = [P_n; 1]``.

    ``P`` (N, d): world points for the camera matrix of Appendix C (d = 3,
    12 columns), plane coordinates for a homography (d = 2, 9 columns).
    """
    N, m = P.shape[0], P.shape[1] + 1
    w = np.concatenate([P, np.ones((N, 1))], axis=1)
    Q = np.zeros((N, 2, 3 * m))
    Q[:, 0, 0:m] = w
    Q[:, 1, m : 2 * m] = w
    Q[:, :, 2 * m :] = -xi[:, :, None] * w[:, None, :]
    return Q.reshape(2 * N, 3 * m)


def _unpack(q):
    """Appendix C unpacking of a unit-norm-free q; returns (R_raw, t, pi, s) or raises."""
    scale = np.linalg.norm(q[8:11])
    if not scale > 0:
        raise DegenerateConfigurationError(
            "q(9:11) is zero, so it cannot be normalized to the unit vector k; the solution does not describe a camera"
        )
    q = q / scale
    B = q.reshape(3, 4)[:, :3]
    a = q.reshape(3, 4)[:, 3]
    Bt, k = B[:2], B[2]
    pi = Bt @ k
    C = Bt @ Bt.T
    s_sq = np.array([C[0, 0] - pi[0] ** 2, C[1, 1] - pi[1] ** 2])
    if np.any(s_sq <= 0):
        j = int(np.argmax(s_sq <= 0))
        raise DegenerateConfigurationError(
            f"c{j + 1}{j + 1} - pi{j + 1}^2 = {s_sq[j]:.3g} is not positive, so s{j + 1} would be "
            f"zero or imaginary (row b{j + 1} of B is parallel to k); the points and pixels are not "
            "consistent with a camera (check the correspondences)"
        )
    s = np.sqrt(s_sq)
    M = np.array([[s[0], 0.0, pi[0]], [0.0, s[1], pi[1]], [0.0, 0.0, 1.0]])  # [A; 0 0 1]
    R = np.linalg.solve(M, B)
    try:
        t = -np.linalg.solve(B, a)
    except np.linalg.LinAlgError:
        raise DegenerateConfigurationError("B is singular, so -B t = a has no unique solution t") from None
    return R, t, pi, s


def unpack_q(q, *, return_raw=False):
    """Camera parameters from a DLT solution ``q`` (Appendix C, the unpacking).

    The steps of the notes: ``q <- q / |q(9:11)|``; ``B = [b1 b2 b3]^T``,
    ``a = [a1 a2 a3]``; ``pi = B~ k`` with ``B~ = B(1:2, :)`` and
    ``k = B(3, :)``; ``C = B~ B~^T`` gives ``s1 = sqrt(c11 - pi1^2)`` and
    ``s2 = sqrt(c22 - pi2^2)``; ``R`` solves ``[A; 0 0 1] R = B`` and ``t``
    solves ``-B t = a``. If ``det R < 0`` the unpacking is repeated with
    ``-q``; finally ``R`` is replaced by the nearest rotation (SVD). The
    overall sign and scale of ``q`` are therefore irrelevant.

    Parameters
    ----------
    q : (12,) array_like
        ``[b1; a1; b2; a2; b3; a3]``, any nonzero scale or sign.

    return_raw : bool, optional
        Also return the matrix ``R`` as the linear solve gives it, before
        orthogonalization (for teaching: it is close to, but not exactly, a
        rotation when the data are noisy).

    Returns
    -------
    Camera
        With ``k = (0, 0)``.
    R_raw : (3, 3) ndarray
        Only with ``return_raw=True``.

    Raises
    ------
    DegenerateConfigurationError
        If ``q(9:11) = 0``, ``s1`` or ``s2`` would be imaginary, or ``B`` is singular.

    Examples
    --------
    >>> import numpy as np
    >>> from camcourse.camera import Camera
    >>> cam = Camera(rotvec=[0.1, -0.2, 0.05], t=[0.5, -1.0, -10.0], pi=[320, 240], s=[800, 780])
    >>> A = np.array([[800, 0, 320], [0, 780, 240], [0, 0, 1.0]]) @ cam.R
    >>> q = -3.0 * np.concatenate([A, (-A @ cam.t)[:, None]], axis=1).ravel()
    >>> est = unpack_q(q)                        # sign and scale do not matter
    >>> np.round(est.s, 6), np.round(est.t, 6)
    (array([800., 780.]), array([  0.5,  -1. , -10. ]))
    """
    q = as_float_array(q, "q")
    if q.shape != (12,):
        raise ValueError(f"q must have shape (12,), got {q.shape}")
    R, t, pi, s = _unpack(q)
    if np.linalg.det(R) < 0:
        # -q leaves pi, C, S and t unchanged and flips the sign of R.
        R, t, pi, s = _unpack(-q)
    camera = Camera(rotvec=matrix_to_rotvec(nearest_rotation(R)), t=t, pi=pi, s=s, k=(0.0, 0.0))
    return (camera, R) if return_raw else camera


def linear_calibration(W, xi):
    """Linear (DLT) calibration of a distortion-free camera (Appendix C).

    Steps: normalize ``W`` and ``xi`` (:func:`hartley_normalization`); build
    ``Q`` (:func:`dlt_matrix`) from the normalized data; take ``q`` as the
    right singular vector of ``Q`` for its smallest singular value (the unit
    vector minimizing ``|Q q|``), computed as the eigenvector of the 12 x 12
    matrix ``Q^T Q`` for its smallest eigenvalue, which is the same vector;
    map ``q`` back to the original coordinates; unpack it
    (:func:`unpack_q`). This minimizes an algebraic error, not ``e(p)``;
    it is the starting point ``p0`` of :func:`calibrate`. The solution is
    unique only if the smallest singular value is strictly below the next
    one, which needs N >= 6 points not on a plane (and not on a few lines).

    Parameters
    ----------
    W : (N, 3) array_like
        World points, N >= 6, not all on one plane.
    xi : (N, 2) array_like
        Their pixel coordinates.

    Returns
    -------
    Camera
        With ``k = (0, 0)``.

    Raises
    ------
    DegenerateConfigurationError
        Fewer than 6 points, coplanar world points, coincident pixels, a
        rank-deficient ``Q`` (null space of dimension > 1), an imaginary
        ``s1`` or ``s2``, or a solution with points behind the camera.
    ValueError
        Wrong shapes, mismatched lengths, NaN or inf.

    Examples
    --------
    >>> import numpy as np
    >>> from camcourse.camera import Camera
    >>> g = np.arange(5.0)
    >>> a, b = [m.ravel() for m in np.meshgrid(g, g)]
    >>> W = np.concatenate([np.c_[a, b, 0 * a], np.c_[0 * a, b, a + 1]])  # two walls
    >>> truth = Camera(rotvec=[2.0, 0.6, -0.5], t=[9.0, 3.0, 7.0], pi=[320, 240], s=[800, 790])
    >>> est = linear_calibration(W, truth.project(W))
    >>> bool(np.allclose(est.to_vector()[:10], truth.to_vector()[:10]))
    True
    """
    W, xi = _check_pair(W, xi)
    N = W.shape[0]
    if N < 6:
        raise DegenerateConfigurationError(
            f"linear calibration needs at least 6 points (11 unknowns, 2 equations per point), got {N}"
        )
    sv = _plane_singular_values(W)
    if sv[2] <= _PLANAR_RTOL * sv[0]:
        raise DegenerateConfigurationError(
            "the world points are coplanar; a single-view calibration needs a non-coplanar "
            "target (or use calibrate_views with several views of the plane)"
        )
    # Why normalize: Q mixes entries of order 1 (the ones in w_n), |W| and
    # |xi| |W| (thousands of pixel-units), so its singular values span many
    # orders of magnitude and the smallest singular vector is swamped by
    # rounding. With points and pixels centred and scaled to order one, the
    # entries of Q are comparable, its singular values lie within a factor of
    # about 10 of each other (bar the smallest), and the null vector is
    # accurate to rounding. The normalization is a change of coordinates
    # (Hartley [1]), so it is undone exactly on q.
    Wn, TW = hartley_normalization(W)
    try:
        xin, Tx = hartley_normalization(xi)
    except DegenerateConfigurationError:
        raise DegenerateConfigurationError("the pixel points xi all coincide; they cannot determine a camera") from None
    Q = dlt_matrix(Wn, xin)
    sing, Vt = _smallest_singular(Q)
    if sing[-2] <= _RANK_RTOL * sing[0] or sing[-2] <= (1 + 1e-6) * sing[-1]:
        raise DegenerateConfigurationError(
            "the DLT matrix Q is rank-deficient (its two smallest singular values "
            f"{sing[-2]:.3g} and {sing[-1]:.3g} are not separated): the points do not determine "
            "a unique camera (e.g. they lie on a few lines or on a twisted cubic)"
        )
    Pn = Vt[-1].reshape(3, 4)
    # Pn maps normalized world to normalized pixels: P = Tx^-1 Pn TW.
    P = np.linalg.solve(Tx, Pn @ TW)
    cam = unpack_q(P.ravel())
    behind = int(np.count_nonzero(cam.world_to_camera(W)[:, 2] <= 0))
    if behind:
        raise DegenerateConfigurationError(
            f"the linear solution places {behind} of {N} world points behind the camera; "
            "the correspondences between W and xi are probably wrong"
        )
    return cam
