"""The camera model of the notes, §2, equations (1)-(3).

``X = R (W - t)``, ``x = p(X) = (X1, X2) / X3``, ``y = d(x)``, ``xi = S y + pi``.

Twelve numbers describe a camera: the rotation vector ``rotvec`` (3) and the
camera centre ``t`` (3) are the extrinsic parameters; the principal point
``pi`` (2), the scale factors ``s = (s1, s2)`` of ``S = diag(s1, s2)`` (2) and
the distortion coefficients ``k = (k1, k2)`` (2) are the intrinsic ones. The
focal distance ``f`` never appears on its own: only the products
``s_i = f s~_i`` can be measured (eq. (2)).

Beyond the notes, a camera may carry OpenCV's and Bouguet's five distortion
coefficients ``k = (k1, k2, p1, p2, k3)`` instead of ``(k1, k2)`` (the
"opencv5" model, :mod:`camcourse.distortion`); its parameter vector then has
15 entries, the notes' 12 followed by ``p1, p2, k3``.

See ``docs/conventions.md`` for shapes, units and the relation to OpenCV.
"""

from __future__ import annotations

import dataclasses
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import as_float_array, as_matrices, as_points, as_vector
from .distortion import _distort, _distort5, _undistort, _undistort5
from .rotation import matrix_to_rotvec, rotvec_to_matrix

__all__ = ["perspective", "Camera"]


def _behind_message(name, X3):
    bad = np.flatnonzero(np.ravel(X3) <= 0)
    return (
        f"{name} has {bad.size} point(s) at or behind the camera (X3 <= 0), first at flat index "
        f"{bad[0]}; the perspective projection is undefined there"
    )


def perspective(X: ArrayLike) -> NDArray[np.float64]:
    """The canonical perspective projection ``x = p(X) = (X1 / X3, X2 / X3)`` (eq. (1)).

    Parameters
    ----------
    X : (..., 3) array_like
        Points in the camera reference frame.

    Returns
    -------
    (..., 2) ndarray
        Canonical image points (an ideal camera with unit focal distance).

    Raises
    ------
    ValueError
        If any point has ``X3 <= 0`` (at or behind the camera).

    Examples
    --------
    >>> perspective([[2.0, 1.0, 4.0]])
    array([[0.5 , 0.25]])
    """
    X = as_points(X, "X", 3)
    if np.any(X[..., 2] <= 0):
        raise ValueError(_behind_message("X", X[..., 2]))
    return X[..., :2] / X[..., 2:3]


def _vector(value, name, n):
    arr = as_vector(value, n, name).astype(float, copy=True)
    arr.setflags(write=False)
    return arr


# Lengths of a distortion vector OpenCV accepts: (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, tx, ty]]]]).
_OPENCV_DIST_SIZES = (4, 5, 8, 12, 14)
_MODELS = {2: "radial", 5: "opencv5"}


@dataclasses.dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated camera: the 12 parameters of eq. (3).

    Parameters
    ----------
    rotvec : (3,) array_like
        Rotation vector of ``R`` (App. B), world to camera.
    t : (3,) array_like
        Camera centre in world coordinates (``X = R (W - t)``).
    pi : (2,) array_like
        Principal point in pixels.
    s : (2,) array_like
        ``(s1, s2)``, the diagonal of ``S``, in pixels per canonical unit; both > 0.
    k : (2,) or (5,) array_like, optional
        Radial distortion ``(k1, k2)`` (§2.1); default no distortion. Five
        numbers ``(k1, k2, p1, p2, k3)`` select OpenCV's and Bouguet's model
        with tangential terms (:attr:`model` ``"opencv5"``).

    Notes
    -----
    The object is immutable; change one parameter with
    ``dataclasses.replace(camera, k=(0.1, 0))``. The fields are read-only
    float arrays.

    Examples
    --------
    >>> import numpy as np
    >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800])
    >>> cam.project([[1.0, 0.0, 0.0]])           # 10 units in front, 1 to the right
    array([[400., 240.]])
    >>> bool(np.allclose(cam.to_canonical(cam.project([[1.0, 0.5, 0.0]])), [[0.1, 0.05]]))
    True
    """

    rotvec: np.ndarray
    t: np.ndarray
    pi: np.ndarray
    s: np.ndarray
    # The fields take any array_like; __post_init__ stores them as float arrays.
    k: np.ndarray = (0.0, 0.0)  # type: ignore[assignment]

    if TYPE_CHECKING:
        # What the generated __init__ accepts, for type checkers only (the runtime
        # __init__ is still the one dataclasses writes).
        def __init__(
            self, rotvec: ArrayLike, t: ArrayLike, pi: ArrayLike, s: ArrayLike, k: ArrayLike = (0.0, 0.0)
        ) -> None: ...

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "rotvec", _vector(self.rotvec, "rotvec", 3))
        set_(self, "t", _vector(self.t, "t", 3))
        set_(self, "pi", _vector(self.pi, "pi", 2))
        set_(self, "s", _vector(self.s, "s", 2))
        k = as_float_array(self.k, "k")
        if k.shape not in ((2,), (5,)):
            raise ValueError(f"k must have shape (2,) as (k1, k2) or (5,) as (k1, k2, p1, p2, k3), got {k.shape}")
        set_(self, "k", _vector(k, "k", k.size))
        if np.any(self.s <= 0):
            raise ValueError(f"s must be positive (pixels per canonical unit), got {self.s.tolist()}")

    # --- derived quantities ---------------------------------------------------------
    @property
    def model(self) -> str:
        """``"radial"`` (``k = (k1, k2)``, §2.1) or ``"opencv5"`` (``k = (k1, k2, p1, p2, k3)``)."""
        return _MODELS[self.k.size]

    @cached_property
    def R(self) -> np.ndarray:
        """(3, 3) rotation matrix, world to camera (Rodrigues of ``rotvec``)."""
        R = rotvec_to_matrix(self.rotvec)
        R.setflags(write=False)
        return R

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix ``[[s1, 0, pi1], [0, s2, pi2], [0, 0, 1]]`` (OpenCV's camera matrix)."""
        return np.array([[self.s[0], 0.0, self.pi[0]], [0.0, self.s[1], self.pi[1]], [0.0, 0.0, 1.0]])

    # --- the model --------------------------------------------------------------------
    def world_to_camera(self, W: ArrayLike) -> NDArray[np.float64]:
        """``X = R (W - t)`` (eq. (1)): world points in the camera's reference frame.

        Parameters
        ----------
        W : (..., 3) array_like
            World points, target units.

        Returns
        -------
        X : (..., 3) ndarray
            The same points in the camera frame; ``X3`` is the depth along the
            optical axis.

        Examples
        --------
        >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800])
        >>> cam.world_to_camera([[1.0, 2.0, 0.0]]).tolist()
        [[1.0, 2.0, 10.0]]
        """
        W = as_points(W, "W", 3)
        return (W - self.t) @ self.R.T

    def in_front(self, W: ArrayLike) -> NDArray[np.bool_]:
        """Boolean mask ``X3 > 0`` of the world points that are in front of the camera.

        Only those can be projected: ``p(X)`` of eq. (1) divides by ``X3``.

        Parameters
        ----------
        W : (..., 3) array_like
            World points, target units.

        Returns
        -------
        mask : (...,) bool ndarray
            True where ``X3 = k . (W - t) > 0``.

        Examples
        --------
        >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800])
        >>> cam.in_front([[0.0, 0.0, 0.0], [0.0, 0.0, -20.0]]).tolist()
        [True, False]
        """
        return self.world_to_camera(W)[..., 2] > 0

    def project(self, W: ArrayLike) -> NDArray[np.float64]:
        """Pixel coordinates ``xi = c(W; p)`` of world points (eq. (3)).

        ``X = R (W - t)``, ``x = p(X)``, ``y = d(x)`` (§2.1), ``xi = S y + pi``.

        Parameters
        ----------
        W : (..., 3) array_like
            World points, target units.

        Returns
        -------
        xi : (..., 2) ndarray
            ``xi = (column, row)`` in pixels.

        Raises
        ------
        ValueError
            If any point is at or behind the camera; use :meth:`in_front` to
            select the visible ones first.

        Examples
        --------
        >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800])
        >>> cam.project([[0.0, 0.0, 0.0], [1.0, 0.5, 0.0]]).tolist()
        [[320.0, 240.0], [400.0, 280.0]]
        """
        X = self.world_to_camera(W)
        if np.any(X[..., 2] <= 0):
            raise ValueError(_behind_message("W", X[..., 2]))
        return self._pixels(X[..., :2] / X[..., 2:3])

    def to_pixels(self, x: ArrayLike) -> NDArray[np.float64]:
        """Canonical (undistorted) points to pixels: ``xi = S d(x) + pi`` (§2.1, eq. (2)).

        Parameters
        ----------
        x : (..., 2) array_like
            Canonical image points (unit focal distance, origin on the optical axis).

        Returns
        -------
        xi : (..., 2) ndarray
            Pixel coordinates ``(column, row)``.

        Examples
        --------
        >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 790], k=[0.1, 0])
        >>> cam.to_pixels([[0.0, 0.0], [0.5, 0.0]]).tolist()      # d(x) = 1.025 x at |x| = 0.5
        [[320.0, 240.0], [730.0, 240.0]]
        """
        return self._pixels(as_points(x, "x", 2))

    def _pixels(self, x):
        # Shared by to_pixels and project, which has checked W already: on
        # 1e6 points a second finite-check pass would cost a tenth of the call.
        if not np.any(self.k):
            y = x
        elif self.k.size == 5:
            y = _distort5(x, self.k)
        else:
            y = _distort(x, *self.k)
        return y * self.s + self.pi

    def to_canonical(self, xi: ArrayLike, method: str = "newton") -> NDArray[np.float64]:
        """Pixels to canonical (undistorted) coordinates: ``x = d^-1(S^-1 (xi - pi))`` (§2.3).

        Parameters
        ----------
        xi : (..., 2) array_like
            Pixel coordinates ``(column, row)``.
        method : {"newton", "brent"}
            Passed to :func:`camcourse.distortion.undistort` (``"brent"`` is the
            root finder §2.3 names).

        Returns
        -------
        x : (..., 2) ndarray
            Canonical (undistorted) image points.

        Raises
        ------
        ValueError
            If a point lies beyond the image circle of the distortion model,
            where ``d`` cannot be inverted.

        Examples
        --------
        >>> cam = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 790], k=[0.1, 0])
        >>> cam.to_canonical([[730.0, 240.0]]).round(12).tolist()     # inverse of to_pixels
        [[0.5, 0.0]]
        """
        xi = as_points(xi, "xi", 2)
        # Checked here too: without distortion undistort is skipped and would not see it.
        if method not in ("newton", "brent"):
            raise ValueError(f"method must be 'newton' or 'brent', got {method!r}")
        y = (xi - self.pi) / self.s
        if not np.any(self.k):
            return y
        if self.k.size == 5 and method == "brent":
            raise ValueError(
                "method='brent' inverts the radial model only; this camera has the "
                "five-coefficient model, inverted with method='newton'"
            )
        try:
            # The private entry points: xi, hence y, and k are checked already.
            if self.k.size == 5:
                return _undistort5(y, self.k)
            return _undistort(y, self.k, method)
        except ValueError as exc:  # the only one left: y outside the invertible range
            raise ValueError(
                f"xi has points outside the image circle of the lens model, where "
                f"y = S^-1 (xi - pi) cannot be undistorted: {exc}"
            ) from None

    # --- parameter vector and OpenCV --------------------------------------------------
    def to_vector(self) -> np.ndarray:
        """The 12-vector ``p = [r1, r2, r3, t1, t2, t3, pi1, pi2, s1, s2, k1, k2]`` (§2.1, eq. (3)).

        Returns
        -------
        p : (12,) or (15,) ndarray
            A new (writeable) array, in the order of the notes; a camera of
            the ``"opencv5"`` model appends ``p1, p2, k3``.

        Examples
        --------
        >>> cam = Camera(rotvec=[0.1, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 790], k=[-0.1, 0.01])
        >>> cam.to_vector().tolist()
        [0.1, 0.0, 0.0, 0.0, 0.0, -10.0, 320.0, 240.0, 800.0, 790.0, -0.1, 0.01]
        """
        return np.concatenate([self.rotvec, self.t, self.pi, self.s, self.k])

    @classmethod
    def from_vector(cls, p: ArrayLike) -> Camera:
        """Inverse of :meth:`to_vector`: the camera of a 12-vector ``p`` (§2.1, eq. (3)).

        Parameters
        ----------
        p : (12,) or (15,) array_like
            ``[r1, r2, r3, t1, t2, t3, pi1, pi2, s1, s2, k1, k2]``; ``s1, s2 > 0``;
            15 entries add ``p1, p2, k3`` (the ``"opencv5"`` model).

        Returns
        -------
        Camera

        Examples
        --------
        >>> p = [0.1, 0, 0, 0, 0, -10, 320, 240, 800, 790, -0.1, 0.01]
        >>> cam = Camera.from_vector(p)
        >>> cam.s.tolist(), bool(np.array_equal(cam.to_vector(), p))
        ([800.0, 790.0], True)
        """
        p = as_float_array(p, "p")
        if p.shape not in ((12,), (15,)):
            raise ValueError(
                "p must have shape (12,) as [r(3), t(3), pi(2), s(2), k(2)] or (15,) with "
                f"p1, p2, k3 appended, got {p.shape}"
            )
        return cls(rotvec=p[0:3], t=p[3:6], pi=p[6:8], s=p[8:10], k=p[10:])

    def to_opencv(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """OpenCV's ``(K, dist, rvec, tvec)`` for this camera.

        OpenCV's pinhole model with ``k1, k2`` only is the notes' model of §2.1
        (eq. (3)) written with a different translation; see References. A
        camera of the ``"opencv5"`` model gives its five coefficients as they are.

        Returns
        -------
        K : (3, 3) ndarray
            ``[[s1, 0, pi1], [0, s2, pi2], [0, 0, 1]]``.
        dist : (5,) ndarray
            ``(k1, k2, 0, 0, 0)`` (no tangential terms, no ``k3``), or
            ``(k1, k2, p1, p2, k3)`` for the ``"opencv5"`` model.
        rvec : (3,) ndarray
            Same rotation vector (OpenCV also maps world to camera).
        tvec : (3,) ndarray
            ``-R t``, because OpenCV writes ``X = R W + tvec``.

        References
        ----------
        .. [1] OpenCV, "Camera Calibration and 3D Reconstruction" (module
           ``calib3d``), https://docs.opencv.org/4.x/d9/d0c/group__calib3d.html

        Examples
        --------
        >>> cam = Camera(rotvec=[0, 0, 0], t=[1.0, 2.0, -10.0], pi=[320, 240], s=[800, 790], k=[-0.1, 0.01])
        >>> K, dist, rvec, tvec = cam.to_opencv()
        >>> K[:2].tolist(), dist.tolist(), tvec.tolist()
        ([[800.0, 0.0, 320.0], [0.0, 790.0, 240.0]], [-0.1, 0.01, 0.0, 0.0, 0.0], [-1.0, -2.0, 10.0])
        """
        dist = np.zeros(5)
        dist[: self.k.size] = self.k
        return self.K, dist, self.rotvec.copy(), -self.R @ self.t

    @classmethod
    def from_opencv(cls, K: ArrayLike, dist: ArrayLike | None, rvec: ArrayLike, tvec: ArrayLike) -> Camera:
        """Build a camera from OpenCV's ``(K, dist, rvec, tvec)``.

        Parameters
        ----------
        K : (3, 3) array_like
            Camera matrix with zero skew.
        dist : array_like or None
            OpenCV distortion coefficients ``(k1, k2, p1, p2[, k3[, k4, k5, k6
            [, s1, s2, s3, s4[, tx, ty]]]])``, validated as OpenCV does: a
            vector of shape (n,), (1, n) or (n, 1) with n in {4, 5, 8, 12, 14};
            ``None`` or an empty array means no distortion. The rational,
            thin-prism and tilt terms beyond ``k3`` must be zero (not modelled).
        rvec, tvec : (3,) array_like
            OpenCV's extrinsics (any of the shapes OpenCV returns, e.g. (3, 1));
            ``X = R(rvec) W + tvec``.

        Returns
        -------
        Camera
            With ``rotvec = rvec``, ``t = -R^T tvec``, ``pi = (cx, cy)``,
            ``s = (fx, fy)``; ``k = dist[:2]`` (the model of eq. (3)) when
            ``p1 = p2 = k3 = 0``, else the five ``(k1, k2, p1, p2, k3)``
            (model ``"opencv5"``).

        Examples
        --------
        >>> K = [[800.0, 0, 320], [0, 790, 240], [0, 0, 1]]
        >>> cam = Camera.from_opencv(K, [-0.1, 0.01, 0, 0, 0], [0, 0, 0], [-1.0, -2.0, 10.0])
        >>> cam.t.tolist(), cam.pi.tolist(), cam.k.tolist()
        ([1.0, 2.0, -10.0], [320.0, 240.0], [-0.1, 0.01])
        >>> Camera.from_opencv(K, None, [0, 0, 0], [0, 0, 10.0]).k.tolist()     # None: no distortion
        [0.0, 0.0]
        >>> Camera.from_opencv(K, [[-0.1, 0.01, 1e-3, 0, 0.02]], [0, 0, 0], [0, 0, 10.0]).model
        'opencv5'
        """
        K = as_matrices(K, "K", 3, 3)
        if abs(K[0, 1]) > 1e-12 * abs(K[0, 0]) or np.any(K[2] != [0, 0, 1]) or K[1, 0] != 0:
            raise ValueError(f"K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got {K.tolist()}")
        dist = _opencv_dist(dist)
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise ValueError(
                f"K must have positive fx = K[0, 0] and fy = K[1, 1] (they become "
                f"s = (s1, s2), and s must be positive), got {K[0, 0]:g} and {K[1, 1]:g}"
            )
        rvec = as_float_array(rvec, "rvec").ravel()
        tvec = as_float_array(tvec, "tvec").ravel()
        if rvec.shape != (3,) or tvec.shape != (3,):
            raise ValueError(f"rvec and tvec must have 3 entries, got {rvec.size} and {tvec.size}")
        R = rotvec_to_matrix(rvec)
        k = dist if np.any(dist[2:]) else dist[:2]
        return cls(rotvec=rvec, t=-R.T @ tvec, pi=K[:2, 2], s=(K[0, 0], K[1, 1]), k=k)

    @classmethod
    def from_matrix(cls, R: ArrayLike, t: ArrayLike, pi: ArrayLike, s: ArrayLike, k: ArrayLike = (0.0, 0.0)) -> Camera:
        """Build a camera from a rotation matrix instead of a rotation vector.

        ``R`` is converted with :func:`camcourse.rotation.matrix_to_rotvec`
        (App. B, Table 1), so ``rotvec`` lies in the half-open ball.

        Parameters
        ----------
        R : (3, 3) array_like
            Rotation matrix, world to camera (rows ``i, j, k`` of §2).
        t : (3,) array_like
            Camera centre in world coordinates.
        pi : (2,) array_like
            Principal point, pixels.
        s : (2,) array_like
            ``(s1, s2)``, both > 0.
        k : (2,) or (5,) array_like, optional
            Radial distortion ``(k1, k2)``, or ``(k1, k2, p1, p2, k3)``.

        Returns
        -------
        Camera

        Examples
        --------
        >>> R = [[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]       # a quarter turn about the optical axis
        >>> cam = Camera.from_matrix(R, t=[0, 0, -10], pi=[320, 240], s=[800, 800])
        >>> (cam.rotvec / np.pi).round(12).tolist(), bool(np.allclose(cam.R, R))
        ([0.0, 0.0, 0.5], True)
        """
        return cls(rotvec=matrix_to_rotvec(R), t=t, pi=pi, s=s, k=k)

    # --- niceties -------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Camera):
            return NotImplemented
        return bool(np.array_equal(self.to_vector(), other.to_vector()))

    def __hash__(self) -> int:
        # + 0.0 maps -0.0 to 0.0: __eq__ counts them equal, so their hashes must agree.
        return hash((self.to_vector() + 0.0).tobytes())

    def __repr__(self) -> str:
        def f(a):
            return "(" + ", ".join(f"{v:.6g}" for v in a) + ")"

        return f"Camera(rotvec={f(self.rotvec)}, t={f(self.t)}, pi={f(self.pi)}, s={f(self.s)}, k={f(self.k)})"


def _opencv_dist(dist) -> np.ndarray:
    """OpenCV's distortion argument as the five ``(k1, k2, p1, p2, k3)``, checked as OpenCV checks it.

    ``cv2.projectPoints`` and friends take ``None`` or an empty array as no
    distortion, and otherwise a vector (n,), (1, n) or (n, 1) with n one of
    4, 5, 8, 12, 14; any other size is an error there too.
    """
    if dist is None:
        return np.zeros(5)
    arr = as_float_array(dist, "dist")
    if arr.size == 0:
        return np.zeros(5)
    if not (arr.ndim == 1 or (arr.ndim == 2 and 1 in arr.shape)):
        raise ValueError(
            f"dist must be a vector of shape (n,), (1, n) or (n, 1) as OpenCV takes it, got shape {arr.shape}"
        )
    arr = arr.ravel()
    if arr.size not in _OPENCV_DIST_SIZES:
        raise ValueError(
            f"dist must have 4, 5, 8, 12 or 14 coefficients (OpenCV's lengths: k1, k2, p1, p2"
            f"[, k3[, k4, k5, k6[, s1..s4[, tx, ty]]]]), or be None or empty for no "
            f"distortion; got {arr.size}: {arr.tolist()}"
        )
    if np.any(arr[5:] != 0):
        raise ValueError(
            "dist has nonzero rational, thin-prism or tilt terms (entries 5 and on, after "
            "k1, k2, p1, p2, k3), which camcourse does not model; got "
            f"{arr.tolist()}"
        )
    out = np.zeros(5)
    out[: min(arr.size, 5)] = arr[:5]
    return out
