"""Rotation vectors and Rodrigues' formula (notes, Appendix B and Table 1).

A rotation vector ``r`` points along the rotation axis and has the rotation angle
(radians) as its length. Every rotation has exactly one representative in the
*half-open rotation ball*: the open ball ``|r| < pi`` together with the half of
the sphere ``|r| = pi`` picked by the notes' rule ``S_1/2`` (first non-zero
coordinate positive).

All functions broadcast over leading axes: vectors are ``(..., 3)`` and matrices
``(..., 3, 3)``.

Numerical notes
---------------
Table 1 recovers the angle as ``atan2(s, c)`` and the axis as ``rho / s``. That
is exact in exact arithmetic, but near ``pi`` the antisymmetric part ``rho`` is
tiny and the axis it gives is dominated by rounding. :func:`matrix_to_rotvec`
therefore goes through the (unnormalized) unit quaternion, choosing among four
algebraically equivalent formulas the one built on the largest of
``1 + trace`` and ``1 + 2 r_ii - trace`` (Shepperd's choice). Every branch then
divides only by a quantity bounded away from zero, and the angle comes from a
two-argument arc-tangent, so the result is accurate to a few ulp at every angle.

The derivative of Rodrigues' formula with respect to ``r``, which the
calibration's Levenberg-Marquardt needs (§2.2), comes with the matrix:
``rotvec_to_matrix(r, return_jacobian=True)``. Its coefficients are even
functions of the angle whose closed forms cancel near zero, so there their
Taylor series are used.

References
----------
.. [1] G. Gallego, A. Yezzi, "A compact formula for the derivative of a 3-D
   rotation in exponential coordinates", J. Math. Imaging Vis. 51:378-384, 2015.
"""

from __future__ import annotations

import math
from typing import Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import as_bool, as_matrices, as_points

__all__ = ["skew", "rotvec_to_matrix", "matrix_to_rotvec", "canonical_rotvec", "nearest_rotation"]

_EPS = np.finfo(float).eps
# Angles within this of pi (radians) count as exactly pi, in matrix_to_rotvec and
# canonical_rotvec alike, so that the two agree on the half-open-ball representative.
_PI_SNAP = 8 * _EPS
_BLOCK = 4096  # vectors per block in rotvec_to_matrix (about 100 kB of temporaries)


def _too_long(r):
    """The error for rotation vectors whose squared length overflows (|r| above ~1e154).

    Their angle modulo 2 pi is lost to rounding anyway; without this check the
    matrix would silently be all NaN.
    """
    return ValueError(
        f"r must have length below 1e154 (its square must not overflow), got a vector "
        f"with a component of magnitude {np.abs(r).max():g}"
    )


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """Cross-product matrix ``v_x`` with ``v_x p = v x p`` (App. B).

    Parameters
    ----------
    v : (..., 3) array_like

    Returns
    -------
    (..., 3, 3) ndarray
        Antisymmetric matrices ``[[0, -v3, v2], [v3, 0, -v1], [-v2, v1, 0]]``.

    Examples
    --------
    >>> import numpy as np
    >>> a, b = np.array([1.0, 2, 3]), np.array([-2.0, 0, 5])
    >>> bool(np.allclose(skew(a) @ b, np.cross(a, b)))
    True
    """
    v = as_points(v, "v", 3)
    out = np.zeros(v.shape[:-1] + (3, 3))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 1], out[..., 0, 2] = -z, y
    out[..., 1, 0], out[..., 1, 2] = z, -x
    out[..., 2, 0], out[..., 2, 1] = -y, x
    return out


@overload
def rotvec_to_matrix(r: ArrayLike, *, return_jacobian: Literal[False] = ...) -> NDArray[np.float64]: ...


@overload
def rotvec_to_matrix(
    r: ArrayLike, *, return_jacobian: Literal[True]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...


@overload
def rotvec_to_matrix(
    r: ArrayLike, *, return_jacobian: bool
) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[np.float64]]: ...


def rotvec_to_matrix(
    r: ArrayLike, *, return_jacobian: bool = False
) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Rodrigues' formula: rotation vector to rotation matrix (App. B, Table 1).

    ``R = I cos(theta) + (1 - cos(theta)) u u^T + u_x sin(theta)`` with
    ``theta = |r|`` and ``u = r / theta``; ``r = 0`` gives the identity.

    Parameters
    ----------
    r : (..., 3) array_like
        Rotation vectors (radians). Any length below 1e154 is accepted; the
        matrix is periodic in the angle.
    return_jacobian : bool, optional
        Also return the derivative of the matrix with respect to ``r``
        (default False).

    Returns
    -------
    R : (..., 3, 3) ndarray
    dR : (..., 3, 3, 3) ndarray
        Only with ``return_jacobian=True``: ``dR[..., j, k, i]`` is
        ``d R_jk / d r_i``, the derivative index last as in
        ``camcourse.calibration.projection_jacobian``.

    Notes
    -----
    The formula is evaluated as ``R = cos(theta) I + B r r^T + A r_x`` with
    ``A = sin(theta)/theta`` and ``B = (1 - cos(theta))/theta^2``. For angles
    below ``pi/2``, ``B`` is computed as ``A^2 / (1 + cos(theta))``, which is the
    same quantity without the cancellation in ``1 - cos(theta)``; at
    ``theta = 0`` both limits (1 and 1/2) are taken exactly.

    The derivative: with ``K = r_x``, Rodrigues' formula reads
    ``R = I + a K + b K^2`` where ``a = sin(theta)/theta`` and
    ``b = (1 - cos(theta))/theta^2`` (the notes' form, since
    ``K^2 = r r^T - theta^2 I``). Differentiating, with
    ``d theta / d r_i = r_i / theta`` and ``dK / d r_i = G_i = (e_i)_x``,

        dR/dr_i = a G_i + b (G_i K + K G_i) + a' r_i K + b' r_i K^2,

    with ``a' = (da/dtheta)/theta = (theta cos - sin)/theta^3`` and
    ``b' = (db/dtheta)/theta = (theta sin - 2 (1 - cos))/theta^4`` [1]_.
    Below ``theta = 1e-2`` the four coefficients come from their Taylor
    series (truncation error below 1e-17), where the closed forms cancel; at
    ``r = 0``, ``dR/dr_i = G_i``, the small-angle result.

    Examples
    --------
    >>> import numpy as np
    >>> R = rotvec_to_matrix([0, 0, np.pi / 2])    # quarter turn about z
    >>> np.round(R @ [1, 0, 0], 12) + 0.0
    array([0., 1., 0.])
    >>> R, dR = rotvec_to_matrix(np.zeros((4, 3)), return_jacobian=True)
    >>> dR.shape, bool(np.array_equal(dR[0, :, :, 2], skew([0, 0, 1.0])))   # d R / d r_3 at 0 is (e_3)_x
    ((4, 3, 3, 3), True)
    """
    return_jacobian = as_bool(return_jacobian, "return_jacobian")
    r = as_points(r, "r", 3)
    R = _rodrigues(r)
    return (R, _rodrigues_jacobian(r)) if return_jacobian else R


def _rodrigues(r):
    """Rodrigues' formula on validated (..., 3) vectors (see :func:`rotvec_to_matrix`)."""
    lead = r.shape[:-1]
    flat = r.reshape(-1, 3)
    result = np.empty((flat.shape[0], 9))
    # Blocks of contiguous component arrays: the elementwise passes then run on
    # data that stays in the CPU cache, and no full-size (N, 3, 3) temporaries
    # are written with strided stores.
    for start in range(0, flat.shape[0], _BLOCK):
        x, y, z = flat[start : start + _BLOCK].T.copy()
        with np.errstate(over="ignore"):  # reported just below, as an error
            theta2 = x * x + y * y + z * z
        if not theta2.max() < np.inf:
            raise _too_long(flat[start : start + _BLOCK])
        theta = np.sqrt(theta2)
        c = np.cos(theta)
        nonzero = theta > 0
        A = np.divide(np.sin(theta), theta, out=np.ones_like(theta), where=nonzero)
        small = theta < np.pi / 2
        B = np.divide(A * A, 1 + c, out=np.empty_like(theta), where=small)
        np.divide(1 - c, theta2, out=B, where=~small)
        Bx, By, Bz = B * x, B * y, B * z
        Ax, Ay, Az = A * x, A * y, A * z
        Bxy, Bxz, Byz = Bx * y, Bx * z, By * z
        out = result[start : start + _BLOCK].T
        np.add(c, Bx * x, out=out[0])
        np.subtract(Bxy, Az, out=out[1])
        np.add(Bxz, Ay, out=out[2])
        np.add(Bxy, Az, out=out[3])
        np.add(c, By * y, out=out[4])
        np.subtract(Byz, Ax, out=out[5])
        np.subtract(Bxz, Ay, out=out[6])
        np.add(Byz, Ax, out=out[7])
        np.add(c, Bz * z, out=out[8])
    return result.reshape(lead + (3, 3))


# G_i = (e_i)_x for the three basis vectors: _G[i] @ v = e_i x v.
_G = np.zeros((3, 3, 3))
_G[0, 2, 1], _G[0, 1, 2] = 1.0, -1.0
_G[1, 0, 2], _G[1, 2, 0] = 1.0, -1.0
_G[2, 1, 0], _G[2, 0, 1] = 1.0, -1.0
# Below this angle the coefficients of the derivative come from their series.
_SERIES_THETA = 1e-2


def _series_coefficients(t2):
    """``a, b, a', b'`` from their Taylor series in ``t2 = theta^2`` (floats or arrays)."""
    return (
        1 - t2 / 6 * (1 - t2 / 20 * (1 - t2 / 42)),
        0.5 - t2 / 24 * (1 - t2 / 30 * (1 - t2 / 56)),
        -1 / 3 + t2 / 30 - t2**2 / 840 + t2**3 / 45360,
        -1 / 12 + t2 / 180 - t2**2 / 6720 + t2**3 / 453600,
    )


def _closed_coefficients(t, t2, sin, cos):
    """``a, b, a', b'`` in closed form, with ``sin``, ``cos`` from ``math`` or numpy."""
    sn, cs, omc = sin(t), cos(t), 2.0 * sin(t / 2) ** 2  # omc: 1 - cos without cancellation
    return sn / t, omc / t2, (t * cs - sn) / (t2 * t), (t * sn - 2 * omc) / (t2 * t2)


def _jacobian_coefficients(th2):
    """``a, b, a', b'`` of the derivative of Rodrigues' formula, as functions of theta^2."""
    if np.ndim(th2) == 0:
        # One rotation (the single-view calibration's inner loop): scalar
        # maths is far cheaper than a dozen array operations on 0-d arrays.
        t2 = float(th2)
        if t2 < _SERIES_THETA**2:
            return _series_coefficients(t2)
        return _closed_coefficients(math.sqrt(t2), t2, math.sin, math.cos)
    small = th2 < _SERIES_THETA**2
    big2 = np.where(small, 1.0, th2)  # keeps the closed forms finite where they are not used
    closed = _closed_coefficients(np.sqrt(big2), big2, np.sin, np.cos)
    return tuple(np.where(small, a, b) for a, b in zip(_series_coefficients(th2), closed))


def _rodrigues_jacobian(r):
    """``d R / d r`` of validated (..., 3) vectors, (..., 3, 3, 3) with the derivative index last.

    The formula is in the Notes of :func:`rotvec_to_matrix`; it is built with
    the derivative index first (one 3 x 3 matrix per ``r_i``) and returned as
    a view with that axis moved last.
    """
    th2 = np.einsum("...i,...i->...", r, r)
    a, b, ap, bp = (np.asarray(c)[..., None, None] for c in _jacobian_coefficients(th2))
    K = np.einsum("ijk,...i->...jk", _G, r)
    K2 = K @ K
    Kx = K[..., None, :, :]
    GKKG = _G @ Kx + Kx @ _G  # G_i K + K G_i
    ri = r[..., None]
    dR = (
        a[..., None] * _G + b[..., None] * GKKG + (ap * ri)[..., None] * Kx + (bp * ri)[..., None] * K2[..., None, :, :]
    )
    return np.moveaxis(dR, -3, -1)


def _rotation_error(R9):
    """Max |R^T R - I| and det R for matrices stored as nine component rows."""
    cols = [R9[[0, 3, 6]], R9[[1, 4, 7]], R9[[2, 5, 8]]]
    err = np.zeros(R9.shape[1])
    for i in range(3):
        for j in range(i, 3):
            dot = np.einsum("kn,kn->n", cols[i], cols[j])
            np.maximum(err, np.abs(dot - (i == j)), out=err)
    c0, c1, c2 = cols
    det = (
        c0[0] * (c1[1] * c2[2] - c1[2] * c2[1])
        - c0[1] * (c1[0] * c2[2] - c1[2] * c2[0])
        + c0[2] * (c1[0] * c2[1] - c1[1] * c2[0])
    )
    return err, det


def matrix_to_rotvec(R: ArrayLike, *, check: bool = True) -> NDArray[np.float64]:
    """Inverse of Rodrigues' formula, into the half-open ball (App. B, Table 1).

    Parameters
    ----------
    R : (..., 3, 3) array_like
        Rotation matrices (orthogonal, determinant +1). Use
        :func:`nearest_rotation` first on matrices that are only approximately
        orthogonal.
    check : bool, optional
        Verify that ``R`` is a rotation (default). Internal callers that
        produced ``R`` themselves may skip the check.

    Returns
    -------
    (..., 3) ndarray
        Rotation vectors with ``|r| <= pi``; at ``|r| = pi`` the unique
        representative chosen by :func:`canonical_rotvec`.

    Raises
    ------
    ValueError
        If ``R`` has the wrong shape, non-finite entries, or is not a rotation
        (``|R^T R - I| > 1e-6`` or ``det R < 0``).

    Notes
    -----
    See the module docstring for why the quaternion route is used instead of
    the literal ``atan2(s, c)`` of Table 1 near ``pi``. A matrix whose angle
    is within ``8 eps`` (about 1.8e-15 rad) of ``pi`` is treated as exactly ``pi`` so
    that the two numerically indistinguishable antipodal vectors collapse to
    the half-open-ball representative.

    Examples
    --------
    >>> import numpy as np
    >>> r = matrix_to_rotvec(np.diag([-1.0, -1.0, 1.0]))   # half turn about z
    >>> bool(np.allclose(r, [0, 0, np.pi]))
    True
    >>> r = matrix_to_rotvec(rotvec_to_matrix([0.1, -0.2, 0.3]))
    >>> np.round(r, 12) + 0.0
    array([ 0.1, -0.2,  0.3])
    """
    R = as_matrices(R, "R", 3, 3)
    lead = R.shape[:-2]
    flat = R.reshape(-1, 9)
    out = np.empty((flat.shape[0], 3))
    # Blocks of nine contiguous component rows, as in rotvec_to_matrix: every
    # temporary below stays in the CPU cache.
    for start in range(0, flat.shape[0], _BLOCK):
        R9 = flat[start : start + _BLOCK].T.copy()
        if check:
            err, det = _rotation_error(R9)
            if np.any(err > 1e-6):
                raise ValueError(
                    f"R must be orthogonal (|R^T R - I| <= 1e-6), got deviation {err.max():.3g}; "
                    "use nearest_rotation() first"
                )
            if np.any(det < 0):
                raise ValueError("R must have determinant +1, got a reflection (det R < 0)")
        out[start : start + _BLOCK] = _rotvec_block(R9)
    return out.reshape(lead + (3,))


def _rotvec_block(R9):
    """matrix_to_rotvec on matrices stored as nine component rows (9, n); returns (n, 3)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R9
    tr = r00 + r11 + r22
    a, b, c = r21 - r12, r02 - r20, r10 - r01
    d, e, f = r01 + r10, r02 + r20, r12 + r21
    cand = np.stack([1 + tr, 1 + 2 * r00 - tr, 1 + 2 * r11 - tr, 1 + 2 * r22 - tr])
    which = np.argmax(cand, axis=0)
    big = np.max(cand, axis=0)
    m1, m2, m3 = which == 1, which == 2, which == 3
    # Row `which` of the symmetric matrix 4 q q^T, i.e. the quaternion times 4 q_which.
    w = np.where(m1, a, np.where(m2, b, np.where(m3, c, big)))
    qx = np.where(m1, big, np.where(m2, d, np.where(m3, e, a)))
    qy = np.where(m1, d, np.where(m2, big, np.where(m3, f, b)))
    qz = np.where(m1, e, np.where(m2, f, np.where(m3, big, c)))
    sign = np.where(w < 0, -1.0, 1.0)  # q and -q are the same rotation; take w >= 0
    w *= sign
    qx *= sign
    qy *= sign
    qz *= sign
    n = np.sqrt(qx * qx + qy * qy + qz * qz)
    angle = 2 * np.arctan2(n, w)
    # angle / n tends to 2 / w as n / w -> 0 (atan t = t (1 - t^2/3 + ...)), and
    # equals it in floating point once n / w < 1e-8. Using the limit there keeps
    # tiny angles (below about 1e-162 rad, where n underflows to 0 while the
    # components q do not) instead of returning zero.
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(n > 1e-8 * w, angle / n, 2 / w)
    out = np.stack([qx * scale, qy * scale, qz * scale], axis=-1)
    # Angles indistinguishable from pi in floating point: snap to pi and pick
    # the half-open-ball representative.
    at_pi = np.pi - angle <= _PI_SNAP
    if np.any(at_pi):
        u = out[at_pi] / np.linalg.norm(out[at_pi], axis=-1, keepdims=True)
        out[at_pi] = _half_sphere(u) * np.pi
    return out


def _half_sphere(u):
    """S_1/2 on unit vectors (rows): flip so the first non-zero coordinate is positive."""
    u1, u2, u3 = u[..., 0], u[..., 1], u[..., 2]
    flip = (u1 < 0) | ((u1 == 0) & (u2 < 0)) | ((u1 == 0) & (u2 == 0) & (u3 < 0))
    return np.where(flip[..., None], -u, u) + 0.0  # + 0.0 turns -0.0 into 0.0


def canonical_rotvec(r: ArrayLike) -> NDArray[np.float64]:
    """The representative of ``r``'s rotation in the half-open ball (Table 1, ``S_1/2``).

    Vectors inside the open ball are returned unchanged. Longer vectors are
    first wrapped to the equivalent angle in ``[0, pi]`` (an angle ``theta``
    about ``u`` is the angle ``2 pi - theta`` about ``-u``). Vectors of length
    ``pi`` (to within ``8 eps``, the same band as :func:`matrix_to_rotvec`) are put on the half of the sphere
    where the first non-zero coordinate is positive: the open hemisphere
    ``r1 > 0``, the half-equator ``r1 = 0, r2 > 0`` and the point
    ``(0, 0, pi)``.

    Parameters
    ----------
    r : (..., 3) array_like

    Returns
    -------
    (..., 3) ndarray

    Examples
    --------
    >>> import numpy as np
    >>> canonical_rotvec([0, 0, -np.pi]) / np.pi
    array([0., 0., 1.])
    >>> canonical_rotvec([0, -np.pi, 0]) / np.pi
    array([0., 1., 0.])
    >>> np.round(canonical_rotvec([1.5 * np.pi, 0, 0]) / np.pi, 12) + 0.0
    array([-0.5,  0. ,  0. ])
    """
    r = as_points(r, "r", 3)
    with np.errstate(over="ignore"):  # reported just below, as an error
        theta = np.sqrt(np.einsum("...i,...i->...", r, r))
    if theta.size and not theta.max() < np.inf:
        raise _too_long(r)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(theta[..., None] > 0, r / theta[..., None], 0.0)
    wrapped = np.mod(theta, 2 * np.pi)
    flip = wrapped > np.pi
    new_theta = np.where(flip, 2 * np.pi - wrapped, wrapped)
    u = np.where(flip[..., None], -u, u)
    on_sphere = np.abs(new_theta - np.pi) <= _PI_SNAP
    u = np.where(on_sphere[..., None], _half_sphere(u), u)
    new_theta = np.where(on_sphere, np.pi, new_theta)
    inside = (theta < np.pi) & ~on_sphere
    return np.where(inside[..., None], r, u * new_theta[..., None])


def nearest_rotation(M: ArrayLike) -> NDArray[np.float64]:
    """The rotation matrix closest to ``M`` in the Frobenius norm (App. C, last step).

    With the SVD ``M = U Sigma V^T`` the answer is ``U V^T``; if that has
    determinant -1 (a reflection), the singular vector of the smallest singular
    value is flipped so that the result is a proper rotation.

    Parameters
    ----------
    M : (..., 3, 3) array_like

    Returns
    -------
    (..., 3, 3) ndarray
        Orthogonal matrices with determinant +1.

    Examples
    --------
    >>> import numpy as np
    >>> R = nearest_rotation(np.eye(3) + 0.01 * np.arange(9).reshape(3, 3))
    >>> bool(np.allclose(R.T @ R, np.eye(3))), round(float(np.linalg.det(R)), 12)
    (True, 1.0)
    """
    M = as_matrices(M, "M", 3, 3)
    U, _, Vt = np.linalg.svd(M)
    det = np.linalg.det(U @ Vt)
    U = U.copy()
    U[..., :, 2] *= np.where(det < 0, -1.0, 1.0)[..., None]
    return U @ Vt
