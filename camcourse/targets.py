"""Calibration targets: the world points ``W`` of §2.2 (Setup) and Figure 6.

A target is a rigid object with printed features whose coordinates are known in
a frame attached to the object: the origin is a designated corner and the axes
run along the target's edges. Three kinds are provided:

- :func:`checkerboard`: one flat checkerboard, the features are the inner cell
  corners (what OpenCV and most users calibrate with, several views at a time);
- :func:`two_plane_target`: two checkerboards at a right angle, the classic
  non-coplanar lab target (Figure 6, right) that a single view can calibrate;
- :func:`circle_grid`: dark circles whose centres are the features (Figure 6,
  left); §2.2 explains why their image is biased (see
  :func:`camcourse.features.ellipse_centre_bias`).

The contract functions return arrays of points. The :class:`Target` objects
(``Target.checkerboard(...)`` and friends) add what a renderer needs to draw the
target: one :class:`CheckerPlane` or :class:`CirclePlane` per flat face, each
with its origin, in-plane axes and the extent of its sheet of paper.

Shapes and symbols follow ``docs/conventions.md``: points are rows, ``W`` is
``(N, 3)`` in target units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import as_float_array, as_int_pair, as_points, as_positive_scalar, as_vector

__all__ = [
    "checkerboard",
    "two_plane_target",
    "circle_grid",
    "Target",
    "TargetPlane",
    "CheckerPlane",
    "CirclePlane",
]


def _grid_size(value, name: str, minimum: int = 1) -> tuple[int, int]:
    return as_int_pair(value, name, "(cols, rows)", minimum)


def _margin(margin, default: float) -> float:
    """The blank border of a sheet: ``default`` for None, else a finite value >= 0."""
    if margin is None:
        return default
    return as_positive_scalar(margin, "margin", allow_zero=True)


def _unit(v, name: str) -> np.ndarray:
    v = as_vector(v, 3, name)
    n = np.linalg.norm(v)
    if not abs(n - 1.0) < 1e-9:
        raise ValueError(f"{name} must be a unit vector, got norm {n:.6g}")
    return v


def _lattice(cols: int, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """Column and row index of every point, row-major (index ``row * cols + col``)."""
    row, col = np.divmod(np.arange(cols * rows), cols)
    return col.astype(float), row.astype(float)


# --- the planes a renderer draws ------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TargetPlane:
    """One flat face of a target: a sheet of paper printed with a pattern.

    §2.2 (Setup): the features are printed on a sheet glued to a flat face of
    the target, whose frame has its origin at a corner and its axes along the
    edges (Figure 6). This base class holds the geometry of the face;
    :class:`CheckerPlane` and :class:`CirclePlane` say what is printed on it.
    A point with plane coordinates ``(a, b)`` is the world point
    ``W = origin + a u + b v``. The sheet covers
    ``extent[0] <= a <= extent[1]`` and ``extent[2] <= b <= extent[3]``.
    ``u x v`` (the :attr:`normal`) points away from the printed side, i.e. away
    from a camera that sees the pattern (as for OpenCV's boards, whose z axis
    points away from the camera).

    Parameters
    ----------
    origin : (3,) array
        World point of plane coordinates ``(0, 0)``.
    u, v : (3,) arrays
        Orthonormal in-plane axes.
    extent : (4,) array
        ``(a_min, a_max, b_min, b_max)`` of the sheet, in target units.

    Examples
    --------
    >>> face = TargetPlane(origin=(0.0, 0.0, 5.0), u=(1.0, 0, 0), v=(0, 1.0, 0),
    ...                    extent=(0.0, 4.0, 0.0, 3.0))
    >>> face.normal.tolist()
    [0.0, 0.0, 1.0]
    >>> face.to_world([[2.0, 1.0]]).tolist(), face.to_plane([[2.0, 1.0, 5.0]]).tolist()
    ([[2.0, 1.0, 5.0]], [[2.0, 1.0]])
    >>> bool(face.on_sheet(4.5, 1.0))
    False
    """

    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    extent: np.ndarray

    def __post_init__(self):
        set_ = object.__setattr__
        origin = as_vector(self.origin, 3, "origin")
        u, v = _unit(self.u, "u"), _unit(self.v, "v")
        if abs(u @ v) > 1e-9:
            raise ValueError(f"u and v must be orthogonal, got u . v = {u @ v:.3g}")
        extent = as_float_array(self.extent, "extent")
        if extent.shape != (4,) or extent[1] <= extent[0] or extent[3] <= extent[2]:
            raise ValueError(
                f"extent must be (a_min, a_max, b_min, b_max) with a_min < a_max and "
                f"b_min < b_max, got {extent.tolist()}"
            )
        for name, arr in (("origin", origin), ("u", u), ("v", v), ("extent", extent)):
            arr = arr.copy()
            arr.setflags(write=False)
            set_(self, name, arr)

    @property
    def normal(self) -> np.ndarray:
        """(3,) unit normal ``u x v``, pointing away from the printed side."""
        return np.cross(self.u, self.v)

    def to_world(self, ab) -> np.ndarray:
        """Plane coordinates ``(..., 2)`` to world points ``(..., 3)``."""
        ab = as_points(ab, "ab", 2)
        return self.origin + ab[..., :1] * self.u + ab[..., 1:] * self.v

    def to_plane(self, W) -> np.ndarray:
        """World points ``(..., 3)`` (on the plane) to plane coordinates ``(..., 2)``."""
        W = as_points(W, "W", 3)
        d = W - self.origin
        return np.stack([d @ self.u, d @ self.v], axis=-1)

    def on_sheet(self, a, b) -> np.ndarray:
        """Boolean mask: is plane point ``(a, b)`` on the sheet of paper?"""
        e = self.extent
        return (a >= e[0]) & (a <= e[1]) & (b >= e[2]) & (b <= e[3])

    def is_dark(self, a, b) -> np.ndarray:
        """Boolean mask: is plane point ``(a, b)`` printed dark? (Defined by subclasses.)"""
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class CheckerPlane(TargetPlane):
    """A checkerboard face: ``squares = (n_u, n_v)`` cells of side ``square``.

    The checkerboard of §2.2 (Setup, Figure 6 right), whose features are the
    cell corners. Cell ``(i, j)`` covers ``i square <= a <= (i + 1) square`` and
    ``j square <= b <= (j + 1) square``; it is dark when ``i + j`` is even, so
    the cell at the plane origin is dark. Outside the cells the sheet is blank
    (a white margin, which detectors need to see the board's border).

    Parameters
    ----------
    origin, u, v, extent
        The face's geometry, as for :class:`TargetPlane`.
    squares : (int, int)
        ``(n_u, n_v)``: number of cells along ``u`` and along ``v``, each >= 1.
    square : float, > 0
        Side of a cell, in target units.

    Attributes
    ----------
    normal : (3,) ndarray
        ``u x v``, pointing away from the printed side.

    Examples
    --------
    >>> face = CheckerPlane(origin=(0.0, 0.0, 0.0), u=(1.0, 0, 0), v=(0, 1.0, 0),
    ...                     extent=(-1.0, 7.0, -1.0, 5.0), squares=(3, 2), square=2.0)
    >>> face.is_dark([1.0, 3.0, 3.0], [1.0, 1.0, 3.0]).tolist()   # cells (0, 0), (1, 0), (1, 1)
    [True, False, True]
    >>> bool(face.is_dark(6.5, 1.0)), bool(face.on_sheet(6.5, 1.0))   # blank margin
    (False, True)
    """

    squares: tuple[int, int] = (2, 2)
    square: float = 1.0

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "squares", _grid_size(self.squares, "squares"))
        object.__setattr__(self, "square", as_positive_scalar(self.square, "square"))

    def is_dark(self, a, b):
        i = np.floor(np.asarray(a) / self.square)
        j = np.floor(np.asarray(b) / self.square)
        inside = (i >= 0) & (i < self.squares[0]) & (j >= 0) & (j < self.squares[1])
        return inside & ((i + j) % 2 == 0)


@dataclass(frozen=True, eq=False)
class CirclePlane(TargetPlane):
    """A face with a ``grid = (cols, rows)`` of dark discs of ``radius``, centres ``spacing`` apart.

    The circle target of §2.2 (Setup, Figure 6 left), whose features are the
    circle centres (biased in the image, Figure 7). Disc ``(i, j)`` is centred
    at plane coordinates ``(i spacing, j spacing)``; ``radius < spacing / 2`` so
    that discs do not touch.

    Parameters
    ----------
    origin, u, v, extent
        The face's geometry, as for :class:`TargetPlane`.
    grid : (int, int)
        ``(cols, rows)`` discs along ``u`` and along ``v``, each >= 1.
    spacing : float, > 0
        Distance between neighbouring centres, in target units.
    radius : float, 0 < radius < spacing / 2
        Disc radius, in target units.

    Attributes
    ----------
    normal : (3,) ndarray
        ``u x v``, pointing away from the printed side.

    Examples
    --------
    >>> face = CirclePlane(origin=(0.0, 0.0, 0.0), u=(1.0, 0, 0), v=(0, 1.0, 0),
    ...                    extent=(-1.0, 3.0, -1.0, 2.0), grid=(3, 2), spacing=1.0, radius=0.25)
    >>> face.is_dark([2.0, 2.2, 2.5], [1.0, 1.0, 1.0]).tolist()   # centre, inside, between discs
    [True, True, False]
    """

    grid: tuple[int, int] = (1, 1)
    spacing: float = 1.0
    radius: float = 0.3

    def __post_init__(self):
        super().__post_init__()
        set_ = object.__setattr__
        set_(self, "grid", _grid_size(self.grid, "grid"))
        set_(self, "spacing", as_positive_scalar(self.spacing, "spacing"))
        set_(self, "radius", as_positive_scalar(self.radius, "radius"))
        if not self.radius < self.spacing / 2:
            raise ValueError(
                f"radius must be < spacing / 2 = {self.spacing / 2:g} so that circles do not touch, got {self.radius:g}"
            )

    def is_dark(self, a, b):
        a, b = np.asarray(a), np.asarray(b)
        # Discs are disjoint, so only the nearest grid centre can contain the point.
        i = np.clip(np.round(a / self.spacing), 0, self.grid[0] - 1)
        j = np.clip(np.round(b / self.spacing), 0, self.grid[1] - 1)
        return (a - i * self.spacing) ** 2 + (b - j * self.spacing) ** 2 <= self.radius**2


@dataclass(frozen=True, eq=False)
class Target:
    """A calibration target: its feature points and the faces to draw.

    Parameters
    ----------
    points : (N, 3) array
        Feature points ``W`` in the target's frame, in the order their images
        are listed (§2.2: the two files must correspond).
    planes : tuple of TargetPlane
        The flat faces, for rendering (:mod:`camcourse.imaging`).
    kind : str
        ``"checkerboard"``, ``"two_plane"`` or ``"circle_grid"``.
    grid : (int, int)
        ``(cols, rows)`` of features on each face.

    Examples
    --------
    >>> t = Target.two_plane((4, 3), square=2.0)
    >>> t.points.shape, len(t.planes), t.grid
    ((24, 3), 2, (4, 3))
    """

    points: np.ndarray
    planes: tuple
    kind: str
    grid: tuple[int, int]

    def __post_init__(self):
        pts = as_points(self.points, "points", 3, batch=False).copy()
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "planes", tuple(self.planes))
        if not self.planes or not all(isinstance(p, TargetPlane) for p in self.planes):
            raise ValueError(f"planes must be a non-empty sequence of TargetPlane, got {self.planes!r}")

    @classmethod
    def checkerboard(cls, inner_corners=(9, 6), square=1.0, margin=None) -> Target:
        """A flat checkerboard; ``points`` is :func:`checkerboard`.

        The board has ``(cols + 1) x (rows + 1)`` cells; the cell diagonally
        outside the first corner ``W = (0, 0, 0)`` is dark. ``margin`` (default:
        one square) is the blank border of the sheet around the cells.

        Parameters
        ----------
        inner_corners : (int, int)
            ``(cols, rows)`` inner corners, as for :func:`checkerboard`.
        square : float, > 0
            Side of a cell, in target units.
        margin : float, >= 0, or None
            Blank border of the sheet around the cells, target units; None for
            one square.

        Returns
        -------
        Target
            ``kind == "checkerboard"``, ``points`` of shape ``(cols * rows, 3)``
            and one :class:`CheckerPlane` on ``z = 0``.

        Examples
        --------
        >>> t = Target.checkerboard((9, 6), square=25.0)
        >>> t.points.shape, t.planes[0].squares, t.planes[0].extent.tolist()
        ((54, 3), (10, 7), [-25.0, 275.0, -25.0, 200.0])
        """
        cols, rows = _grid_size(inner_corners, "inner_corners")
        square = as_positive_scalar(square, "square")
        m = _margin(margin, square)
        plane = CheckerPlane(
            origin=(-square, -square, 0.0),
            u=(1.0, 0, 0),
            v=(0, 1.0, 0),
            extent=(-m, (cols + 1) * square + m, -m, (rows + 1) * square + m),
            squares=(cols + 1, rows + 1),
            square=square,
        )
        return cls(checkerboard((cols, rows), square), (plane,), "checkerboard", (cols, rows))

    @classmethod
    def two_plane(cls, inner_corners=(9, 6), square=1.0, margin=None) -> Target:
        """Two checkerboards at a right angle; ``points`` is :func:`two_plane_target`.

        Face 0 (``z = 0``) and face 1 (``x = 0``) meet along the y axis with no
        margin there; both normals point out of the fold.

        Parameters
        ----------
        inner_corners : (int, int)
            ``(cols, rows)`` inner corners on each face, as for
            :func:`two_plane_target`.
        square : float, > 0
            Side of a cell, in target units.
        margin : float, >= 0, or None
            Blank border of each sheet away from the fold, target units; None
            for one square.

        Returns
        -------
        Target
            ``kind == "two_plane"``, ``points`` of shape ``(2 * cols * rows, 3)``
            and two :class:`CheckerPlane` faces.

        Examples
        --------
        >>> t = Target.two_plane((4, 3))
        >>> [p.normal.tolist() for p in t.planes]
        [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]]
        """
        cols, rows = _grid_size(inner_corners, "inner_corners")
        square = as_positive_scalar(square, "square")
        m = _margin(margin, square)
        n_u, n_v = cols + 1, rows + 1
        # No margin along the fold: the two sheets meet there.
        floor = CheckerPlane(
            origin=(0.0, -square, 0.0),
            u=(1.0, 0, 0),
            v=(0, 1.0, 0),
            extent=(0.0, n_u * square + m, -m, n_v * square + m),
            squares=(n_u, n_v),
            square=square,
        )
        wall = CheckerPlane(
            origin=(0.0, -square, -n_u * square),
            u=(0, 0, 1.0),
            v=(0, 1.0, 0),
            extent=(-m, n_u * square, -m, n_v * square + m),
            squares=(n_u, n_v),
            square=square,
        )
        return cls(two_plane_target((cols, rows), square), (floor, wall), "two_plane", (cols, rows))

    @classmethod
    def circle_grid(cls, grid=(7, 5), spacing=1.0, radius=0.3, margin=None) -> Target:
        """A flat grid of dark circles; ``points`` are the centres of :func:`circle_grid`.

        Parameters
        ----------
        grid : (int, int)
            ``(cols, rows)`` circles.
        spacing : float, > 0
            Distance between neighbouring centres, in target units.
        radius : float, 0 < radius < spacing / 2
            Circle radius, in target units.
        margin : float, >= 0, or None
            How far the sheet reaches beyond the outer circle centres, target
            units; None for one spacing.

        Returns
        -------
        Target
            ``kind == "circle_grid"``, ``points`` of shape ``(cols * rows, 3)``
            and one :class:`CirclePlane` on ``z = 0``.

        Examples
        --------
        >>> t = Target.circle_grid((4, 3), spacing=2.0, radius=0.5)
        >>> t.planes[0].radius, bool(t.planes[0].is_dark(2.0, 2.3)), bool(t.planes[0].is_dark(3.0, 3.0))
        (0.5, True, False)
        """
        cols, rows = _grid_size(grid, "grid")
        centres, radius = circle_grid((cols, rows), spacing, radius)
        spacing = float(spacing)
        m = _margin(margin, spacing)
        plane = CirclePlane(
            origin=(0.0, 0.0, 0.0),
            u=(1.0, 0, 0),
            v=(0, 1.0, 0),
            extent=(-m, (cols - 1) * spacing + m, -m, (rows - 1) * spacing + m),
            grid=(cols, rows),
            spacing=spacing,
            radius=radius,
        )
        return cls(centres, (plane,), "circle_grid", (cols, rows))


# --- the contract functions --------------------------------------------------------------


def checkerboard(inner_corners=(9, 6), square=1.0):
    """Inner corners of a flat checkerboard, in OpenCV's order (§2.2, Setup).

    Corner ``(col, row)`` is ``W = (col * square, row * square, 0)`` and has
    index ``row * cols + col``: rows are listed one after the other, each from
    its first column to its last. The board lies on the plane ``z = 0``; a
    camera sees its printed side from ``z < 0`` (OpenCV's convention, the board's
    z axis points away from the camera). See :meth:`Target.checkerboard` for
    the cells around the corners.

    Parameters
    ----------
    inner_corners : (int, int)
        ``(cols, rows)``: corners per row and number of rows (OpenCV's
        ``patternSize``); a 9 x 6 board has 10 x 7 cells.
    square : float, > 0
        Side of a cell, in target units (e.g. mm).

    Returns
    -------
    W : (cols * rows, 3) ndarray

    Examples
    --------
    >>> W = checkerboard((3, 2), square=10.0)
    >>> W.shape
    (6, 3)
    >>> W[[0, 1, 3]].tolist()       # first corner, its right neighbour, first of row 1
    [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]]
    """
    cols, rows = _grid_size(inner_corners, "inner_corners")
    square = as_positive_scalar(square, "square")
    col, row = _lattice(cols, rows)
    return np.stack([col * square, row * square, np.zeros_like(col)], axis=-1)


def two_plane_target(inner_corners=(9, 6), square=1.0):
    """Inner corners of two checkerboards at a right angle, the classic 3-D target (§2.2, Figure 6).

    Picture one checkerboard sheet of ``2 (cols + 1) x (rows + 1)`` cells folded
    by 90 degrees along its middle cell boundary, the printed side inside the
    fold. The fold is the world y axis. Two faces result:

    - face 0, the plane ``z = 0`` with ``x > 0``: corner ``(col, row)`` at
      ``((col + 1) square, row square, 0)``, i.e. :func:`checkerboard` moved by
      one square along x;
    - face 1, the plane ``x = 0`` with ``z < 0``: corner ``(col, row)`` at
      ``(0, row square, (col - cols) square)``.

    Each face's corners are listed row-major as in :func:`checkerboard`, face 0
    first (indices ``0 .. cols rows - 1``), then face 1. The corners on the fold
    itself are left out (they are not clean X-junctions in an image), so no
    point is shared by the faces. A camera sees both faces from inside the fold
    (``x > 0``, ``z < 0``); on each face the corner order then has the same
    handedness as OpenCV's, so each face can be detected as a checkerboard.

    Parameters
    ----------
    inner_corners : (int, int)
        ``(cols, rows)`` inner corners on each face.
    square : float, > 0
        Side of a cell, in target units.

    Returns
    -------
    W : (2 * cols * rows, 3) ndarray
        Not coplanar, so one view suffices for :func:`camcourse.calibration.calibrate`.

    Examples
    --------
    >>> W = two_plane_target((3, 2), square=1.0)
    >>> W.shape
    (12, 3)
    >>> W[0].tolist(), W[6].tolist()          # first corner of each face
    ([1.0, 0.0, 0.0], [0.0, 0.0, -3.0])
    >>> int(np.linalg.matrix_rank(W - W.mean(axis=0)))   # spans 3-D space
    3
    """
    cols, rows = _grid_size(inner_corners, "inner_corners")
    square = as_positive_scalar(square, "square")
    col, row = _lattice(cols, rows)
    zero = np.zeros_like(col)
    face0 = np.stack([(col + 1) * square, row * square, zero], axis=-1)
    face1 = np.stack([zero, row * square, (col - cols) * square], axis=-1)
    return np.concatenate([face0, face1])


def circle_grid(grid=(7, 5), spacing=1.0, radius=0.3):
    """Centres of a flat grid of circles (§2.2, Figure 6 left) and their radius.

    Centre ``(col, row)`` is ``(col * spacing, row * spacing, 0)`` with index
    ``row * cols + col``, like :func:`checkerboard`.

    Parameters
    ----------
    grid : (int, int)
        ``(cols, rows)`` circles.
    spacing : float, > 0
        Distance between neighbouring centres, in target units.
    radius : float, 0 < radius < spacing / 2

    Returns
    -------
    centres : (cols * rows, 3) ndarray
    radius : float

    Examples
    --------
    >>> centres, r = circle_grid((4, 3), spacing=2.0, radius=0.5)
    >>> centres.shape, r, centres[5].tolist()
    ((12, 3), 0.5, [2.0, 2.0, 0.0])
    """
    cols, rows = _grid_size(grid, "grid")
    spacing = as_positive_scalar(spacing, "spacing")
    radius = as_positive_scalar(radius, "radius")
    if not radius < spacing / 2:
        raise ValueError(f"radius must be < spacing / 2 = {spacing / 2:g} so that circles do not touch, got {radius:g}")
    col, row = _lattice(cols, rows)
    return np.stack([col * spacing, row * spacing, np.zeros_like(col)], axis=-1), radius
