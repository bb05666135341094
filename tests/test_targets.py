"""Tests for camcourse.targets: the world points W of §2.2 and the faces a renderer draws."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camcourse.targets import (
    CheckerPlane,
    CirclePlane,
    Target,
    TargetPlane,
    checkerboard,
    circle_grid,
    two_plane_target,
)

# --- checkerboard -----------------------------------------------------------------------


def test_checkerboard_matches_opencv_object_points_idiom():
    # The idiom of OpenCV's calibration tutorial, an independent statement of its order.
    cols, rows, square = 9, 6, 25.0
    objp = np.zeros((cols * rows, 3))
    objp[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    np.testing.assert_array_equal(checkerboard((cols, rows), square), objp)


def test_checkerboard_index_is_row_major():
    W = checkerboard((4, 3), 2.0)
    for row in range(3):
        for col in range(4):
            assert W[row * 4 + col].tolist() == [col * 2.0, row * 2.0, 0.0]


@pytest.mark.parametrize(
    "bad, match",
    [
        ((0, 3), r"inner_corners must be a pair \(cols, rows\) of integers >= 1, got \(0, 3\)"),
        ((2.5, 3), "inner_corners must be a pair"),
        ((3,), "inner_corners must be a pair"),
        ("93", "inner_corners must be a pair"),
        ((True, 3), "inner_corners must be a pair"),
    ],
)
def test_checkerboard_bad_inner_corners(bad, match):
    with pytest.raises(ValueError, match=match):
        checkerboard(bad)


@pytest.mark.parametrize(
    "bad, match",
    [
        (0.0, "square must be > 0, got 0"),
        (-1.0, "square must be > 0"),
        (np.nan, "square must be finite"),
        ("1", "square must be a real"),
    ],
)
def test_checkerboard_bad_square(bad, match):
    with pytest.raises(ValueError, match=match):
        checkerboard((3, 3), bad)


# --- two-plane target ----------------------------------------------------------------------


def test_two_plane_faces_and_no_duplicates():
    cols, rows, s = 5, 4, 3.0
    W = two_plane_target((cols, rows), s)
    assert W.shape == (2 * cols * rows, 3)
    face0, face1 = W[: cols * rows], W[cols * rows :]
    np.testing.assert_array_equal(face0, checkerboard((cols, rows), s) + [s, 0, 0])
    assert np.all(face0[:, 2] == 0) and np.all(face0[:, 0] > 0)
    assert np.all(face1[:, 0] == 0) and np.all(face1[:, 2] < 0)
    assert len(np.unique(W, axis=0)) == len(W)
    assert np.linalg.matrix_rank(W - W.mean(axis=0)) == 3  # not coplanar


def test_two_plane_is_a_folded_checkerboard():
    # Unfolding face 1 about the y axis, (0, y, z) -> (z, y, 0), must give the flat
    # sheet's corners left of the fold: a checkerboard of 2 cols + 1 columns minus the fold column.
    cols, rows, s = 4, 3, 1.5
    W = two_plane_target((cols, rows), s)
    face1 = W[cols * rows :]
    unfolded = np.stack([face1[:, 2], face1[:, 1], np.zeros(len(face1))], axis=-1)
    sheet = checkerboard((2 * cols + 1, rows), s) - [cols * s, 0, 0]
    off_fold = sheet[sheet[:, 0] != 0]
    flat = np.concatenate([unfolded, W[: cols * rows]])
    assert sorted(map(tuple, flat)) == sorted(map(tuple, off_fold))


def test_two_plane_target_object_describes_the_points():
    t = Target.two_plane((5, 4), 2.0)
    np.testing.assert_array_equal(t.points, two_plane_target((5, 4), 2.0))
    viewer = np.array([20.0, 4.0, -20.0])  # inside the fold
    for face, plane in enumerate(t.planes):
        pts = t.points[face * 20 : (face + 1) * 20]
        ab = plane.to_plane(pts)
        np.testing.assert_allclose(plane.to_world(ab), pts, atol=1e-12)  # on the plane
        assert np.all(plane.on_sheet(ab[:, 0], ab[:, 1]))
        assert plane.normal @ (viewer - plane.origin) < 0  # printed side faces the viewer
        # Every corner has dark cells on one diagonal and light on the other.
        eps = 1e-3
        shades = [
            plane.is_dark(ab[:, 0] + da, ab[:, 1] + db)
            for da, db in ((eps, eps), (-eps, -eps), (eps, -eps), (-eps, eps))
        ]
        assert np.all(shades[0] == shades[1]) and np.all(shades[2] == shades[3])
        assert np.all(shades[0] != shades[2])


def test_checkerboard_target_colours():
    t = Target.checkerboard((9, 6), 10.0)
    (plane,) = t.planes
    assert plane.squares == (10, 7)
    ab = plane.to_plane(t.points)
    # The cell diagonally outside corner 0 is dark (the ordering rule of features relies on it).
    assert plane.is_dark(ab[0, 0] - 5, ab[0, 1] - 5)
    assert not plane.is_dark(ab[0, 0] + 5, ab[0, 1] - 5)
    # Outside the cells the sheet is blank, and the margin is one square.
    assert not plane.is_dark(ab[0, 0] - 15, ab[0, 1] - 15)
    assert plane.on_sheet(ab[0, 0] - 19, ab[0, 1]) and not plane.on_sheet(ab[0, 0] - 21, ab[0, 1])


# --- circle grid -----------------------------------------------------------------------------


def test_circle_grid():
    centres, r = circle_grid((4, 3), spacing=5.0, radius=1.0)
    assert r == 1.0 and centres.shape == (12, 3)
    np.testing.assert_array_equal(centres, checkerboard((4, 3), 5.0))
    t = Target.circle_grid((4, 3), 5.0, 1.0)
    (plane,) = t.planes
    ab = plane.to_plane(centres)
    assert np.all(plane.is_dark(ab[:, 0], ab[:, 1]))
    assert np.all(plane.is_dark(ab[:, 0] + 0.99, ab[:, 1]))
    assert not np.any(plane.is_dark(ab[:, 0] + 1.01, ab[:, 1]))
    assert not np.any(plane.is_dark(ab[:, 0] + 2.5, ab[:, 1] + 2.5))


@pytest.mark.parametrize(
    "radius, match",
    [(0.5, r"radius must be < spacing / 2 = 0.5"), (0.0, "radius must be > 0"), (np.inf, "radius must be finite")],
)
def test_circle_grid_bad_radius(radius, match):
    with pytest.raises(ValueError, match=match):
        circle_grid((3, 3), 1.0, radius)


# --- plane objects ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(u=(2.0, 0, 0)), "u must be a unit vector, got norm 2"),
        (dict(v=(1.0, 0, 0)), "u and v must be orthogonal"),
        (dict(origin=(0.0, 0.0)), r"origin must have shape \(3,\)"),
        (dict(extent=(1.0, 0.0, 0.0, 1.0)), "extent must be"),
        (dict(squares=(0, 2)), "squares must be a pair"),
    ],
)
def test_plane_validation(kwargs, match):
    base = dict(origin=(0.0, 0, 0), u=(1.0, 0, 0), v=(0, 1.0, 0), extent=(0.0, 3, 0, 3), squares=(3, 3), square=1.0)
    with pytest.raises(ValueError, match=match):
        CheckerPlane(**{**base, **kwargs})


def test_plane_base_class_has_no_pattern():
    p = TargetPlane(origin=(0.0, 0, 0), u=(1.0, 0, 0), v=(0, 1.0, 0), extent=(0.0, 1, 0, 1))
    with pytest.raises(NotImplementedError):
        p.is_dark(0.5, 0.5)
    with pytest.raises(ValueError, match="radius must be < spacing / 2"):
        CirclePlane(
            origin=(0.0, 0, 0),
            u=(1.0, 0, 0),
            v=(0, 1.0, 0),
            extent=(0.0, 1, 0, 1),
            grid=(2, 2),
            spacing=1.0,
            radius=0.6,
        )


def test_target_validation():
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\)"):
        Target(np.zeros((4, 2)), Target.checkerboard((2, 2)).planes, "checkerboard", (2, 2))
    with pytest.raises(ValueError, match="planes must be a non-empty sequence of TargetPlane"):
        Target(np.zeros((4, 3)), (), "checkerboard", (2, 2))


def test_fields_are_read_only():
    t = Target.checkerboard((3, 3))
    with pytest.raises(ValueError):
        t.points[0, 0] = 1.0
    with pytest.raises(ValueError):
        t.planes[0].origin[0] = 1.0


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.99, 0.99), st.floats(-np.pi, np.pi), st.lists(st.floats(-100, 100), min_size=2, max_size=2))
def test_plane_coordinates_round_trip(z, phi, ab):
    # Any orthonormal pair: u from spherical angles, v perpendicular in a fixed way.
    u = np.array([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z])
    v = np.cross(u, [0.0, 0.0, 1.0] if abs(z) < 0.9 else [1.0, 0.0, 0.0])
    v /= np.linalg.norm(v)
    p = TargetPlane(origin=(1.0, -2.0, 3.0), u=u, v=v, extent=(-1.0, 1, -1, 1))
    np.testing.assert_allclose(p.to_plane(p.to_world(ab)), ab, atol=1e-9)
