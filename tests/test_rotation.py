"""Tests of camcourse.rotation (notes App. B and Table 1).

Independent references: ``np.cross`` for the cross-product matrix,
``scipy.spatial.transform.Rotation`` and ``cv2.Rodrigues`` (test-only) for
Rodrigues' formula and its inverse, scipy's ``Rotation.align_vectors`` for the
nearest rotation, and the S_1/2 rule of Table 1 re-implemented here. Angles
between two rotations are measured by scipy (``(A^-1 B).magnitude()``), not by
the code under test.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from camcourse.rotation import (
    canonical_rotvec,
    matrix_to_rotvec,
    nearest_rotation,
    rotvec_to_matrix,
    skew,
)

FAST = settings(max_examples=80, deadline=None)
PI = np.pi

# Axes along coordinate axes, off-axis, with zero components, and with negative
# first non-zero coordinates (so that S_1/2 has to flip them).
AXES = [
    (1, 0, 0),
    (0, 1, 0),
    (0, 0, 1),
    (-1, 0, 0),
    (0, -1, 0),
    (0, 0, -1),
    (1, 2, 3),
    (-1, 2, -3),
    (1, -2, 3),
    (0, 1, -1),
    (0, -1, 1),
    (0, -1, -1),
    (1, -1, 0),
    (-1, 0, 1),
    (1, 1, 1),
    (3, 0, -4),
]
UNIT_AXES = [np.array(a, float) / np.linalg.norm(a) for a in AXES]
AXIS_IDS = [str(a) for a in AXES]


def rotation_distance(r_a, r_b):
    """Angle (rad) of the rotation taking rotvec r_a to rotvec r_b, measured by scipy."""
    return (Rotation.from_rotvec(r_a).inv() * Rotation.from_rotvec(r_b)).magnitude()


def half_ball_representative(u):
    """Table 1's S_1/2 applied to u * pi, written out case by case (u a unit vector)."""
    r = np.asarray(u, float) * PI
    if r[0] < 0 or (r[0] == 0 and r[1] < 0) or (r[0] == 0 and r[1] == 0 and r[2] < 0):
        return -r
    return r


def half_turn_matrix(u):
    """The exact half-turn matrix 2 u u^T - I (no antisymmetric part at all)."""
    u = np.asarray(u, float)
    return 2 * np.outer(u, u) - np.eye(3)


unit_vectors = (
    st.tuples(*[st.floats(-1, 1)] * 3)
    .map(np.array)
    .filter(lambda v: np.linalg.norm(v) > 1e-3)
    .map(lambda v: v / np.linalg.norm(v))
)


def rotvecs(max_angle):
    return st.builds(lambda u, th: u * th, unit_vectors, st.floats(0, max_angle))


# ------------------------------------------------------------------------- skew


def test_skew_matches_cross_product():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, 50, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", skew(a), b), np.cross(a, b), rtol=0, atol=1e-14)


def test_skew_is_antisymmetric_with_the_notes_layout():
    S = skew([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(S, [[0, -3, 2], [3, 0, -1], [-2, 1, 0]])
    np.testing.assert_array_equal(S, -S.T)


# ------------------------------------------------------------- Rodrigues' formula


def test_rotvec_to_matrix_matches_scipy_on_random_vectors():
    rng = np.random.default_rng(1)
    u = rng.normal(size=(2000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    # Angles over [0, 2 pi] plus a few beyond: the matrix is periodic in the angle.
    theta = np.concatenate([rng.uniform(0, 2 * PI, 1900), rng.uniform(2 * PI, 20, 100)])
    r = u * theta[:, None]
    np.testing.assert_allclose(rotvec_to_matrix(r), Rotation.from_rotvec(r).as_matrix(), rtol=0, atol=2e-15)


@pytest.mark.cv2
def test_rotvec_to_matrix_matches_cv2_rodrigues():
    import cv2

    rng = np.random.default_rng(2)
    r = rng.normal(size=(300, 3))
    r *= (rng.uniform(1e-3, PI, 300) / np.linalg.norm(r, axis=1))[:, None]
    ours = rotvec_to_matrix(r)
    # cv2.Rodrigues converts a single vector per call.
    theirs = np.stack([cv2.Rodrigues(v)[0] for v in r])
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=2e-15)


def test_rotvec_to_matrix_known_values():
    np.testing.assert_array_equal(rotvec_to_matrix([0.0, 0.0, 0.0]), np.eye(3))
    # Quarter turn about z sends x to y, y to -x (counter-clockwise, App. B).
    R = rotvec_to_matrix([0, 0, PI / 2])
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-16)
    # Half turn about u: R = 2 u u^T - I (App. B, the sin = 0, cos = -1 case).
    for u in UNIT_AXES:
        np.testing.assert_allclose(rotvec_to_matrix(u * PI), half_turn_matrix(u), atol=1e-15)


@FAST
@given(rotvecs(4 * PI))
def test_rotvec_to_matrix_is_a_rotation_fixing_its_axis(r):
    R = rotvec_to_matrix(r)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=4e-15)
    assert abs(np.linalg.det(R) - 1) < 4e-15
    np.testing.assert_allclose(R @ r, r, atol=4e-15 * max(1.0, np.linalg.norm(r)))


@pytest.mark.parametrize("theta", [1e-5, 1e-8, 1e-12, 1e-100, 1e-200, 1e-300, 0.0])
def test_rotvec_to_matrix_small_angles(theta):
    # R = I + r_x + r r^T / 2 - |r|^2 I / 2 + O(theta^3): compare with that series.
    r = np.array([1.0, 2.0, 3.0]) / np.sqrt(14) * theta
    series = np.eye(3) + skew(r) + (np.outer(r, r) - theta**2 * np.eye(3)) / 2
    np.testing.assert_allclose(rotvec_to_matrix(r), series, rtol=0, atol=1e-16 + theta**3)
    # The rotation is kept even when it is far below eps: R - R^T = 2 sin(theta) u_x.
    R = rotvec_to_matrix(r)
    np.testing.assert_allclose(R - R.T, 2 * skew(r), rtol=1e-15 + theta**2 / 6, atol=0)


# ----------------------------------------------------------------- broadcasting


@pytest.mark.parametrize("lead", [(), (1,), (7,), (2, 5), (3, 1, 2), (0,), (4, 0), (0, 3)])
def test_broadcasting_over_leading_axes(lead):
    rng = np.random.default_rng(3)
    r = rng.normal(size=lead + (3,))
    R = rotvec_to_matrix(r)
    assert R.shape == lead + (3, 3)
    assert skew(r).shape == lead + (3, 3)
    assert matrix_to_rotvec(R).shape == lead + (3,)
    assert canonical_rotvec(r).shape == lead + (3,)
    assert nearest_rotation(R).shape == lead + (3, 3)
    # Each slice equals the unbatched computation.
    for idx in np.ndindex(*lead):
        np.testing.assert_array_equal(R[idx], rotvec_to_matrix(r[idx]))
        np.testing.assert_array_equal(matrix_to_rotvec(R)[idx], matrix_to_rotvec(R[idx]))
        np.testing.assert_array_equal(canonical_rotvec(r)[idx], canonical_rotvec(r[idx]))
        np.testing.assert_array_equal(skew(r)[idx], skew(r[idx]))


def test_batch_larger_than_one_block():
    # rotvec_to_matrix works in blocks; a batch spanning several must match scipy everywhere.
    rng = np.random.default_rng(4)
    r = rng.normal(size=(3, 5000, 3))
    np.testing.assert_allclose(
        rotvec_to_matrix(r).reshape(-1, 3, 3), Rotation.from_rotvec(r.reshape(-1, 3)).as_matrix(), rtol=0, atol=2e-15
    )


# ------------------------------------------------------------------ the inverse


def _open_ball_rotations():
    rng = np.random.default_rng(5)
    r = rng.normal(size=(500, 3))
    r *= (rng.uniform(0.01, PI - 0.01, 500) / np.linalg.norm(r, axis=1))[:, None]
    return r, Rotation.from_rotvec(r).as_matrix()  # matrices built by scipy, not by us


def test_matrix_to_rotvec_matches_scipy_in_the_open_ball():
    r, R = _open_ball_rotations()
    ours = matrix_to_rotvec(R)
    np.testing.assert_allclose(ours, Rotation.from_matrix(R).as_rotvec(), rtol=0, atol=1e-14)
    np.testing.assert_allclose(ours, r, rtol=0, atol=1e-14)


@pytest.mark.cv2
def test_matrix_to_rotvec_matches_cv2_in_the_open_ball():
    import cv2

    _, R = _open_ball_rotations()
    cv = np.stack([cv2.Rodrigues(M)[0].ravel() for M in R[:200]])
    np.testing.assert_allclose(matrix_to_rotvec(R[:200]), cv, rtol=0, atol=1e-12)


@FAST
@given(rotvecs(PI - 1e-13))
def test_round_trip_rotvec_matrix_rotvec(r):
    # Inside the open ball the representative is r itself: compare as vectors.
    out = matrix_to_rotvec(rotvec_to_matrix(r))
    np.testing.assert_allclose(out, r, rtol=0, atol=1e-14)


@FAST
@given(rotvecs(PI))
def test_round_trip_any_angle_as_rotations(r):
    out = matrix_to_rotvec(rotvec_to_matrix(r))
    assert np.linalg.norm(out) <= PI * (1 + 4e-16)
    assert rotation_distance(r, out) < 1e-14


def test_round_trip_matrix_rotvec_matrix():
    R = Rotation.random(2000, rng=np.random.default_rng(6)).as_matrix()
    np.testing.assert_allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, rtol=0, atol=4e-15)


@pytest.mark.parametrize("u", UNIT_AXES, ids=AXIS_IDS)
@pytest.mark.parametrize("d", [1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13, 1e-14])
def test_inverse_just_below_pi(u, d):
    # pi - d with d >= 1e-14 is still inside the open ball: the answer is r itself,
    # whichever sign the axis has.
    for r in (u * (PI - d), -u * (PI - d)):
        out = matrix_to_rotvec(rotvec_to_matrix(r))
        np.testing.assert_allclose(out, r, rtol=0, atol=1e-14, err_msg=f"axis {u}, pi - {d:g}")
        assert rotation_distance(r, out) < 1e-14


@pytest.mark.parametrize("u", UNIT_AXES, ids=AXIS_IDS)
def test_inverse_exactly_pi_gives_the_half_ball_representative(u):
    expected = half_ball_representative(u)
    candidates = {
        "2uu^T - I": half_turn_matrix(u),
        "R(u pi)": rotvec_to_matrix(u * PI),
        "R(-u pi)": rotvec_to_matrix(-u * PI),
    }
    for name, R in candidates.items():
        out = matrix_to_rotvec(R)
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-14, err_msg=f"{name}, axis {u}")
        # Zero components stay exactly zero, so the S_1/2 case distinction is real.
        np.testing.assert_array_equal(out == 0, expected == 0)
        first = out[np.flatnonzero(out)[0]]
        assert first > 0, f"{name}: first non-zero coordinate must be positive, got {out}"
    # r and -r are the same half turn and must map to the very same representative.
    np.testing.assert_allclose(
        matrix_to_rotvec(candidates["R(u pi)"]), matrix_to_rotvec(candidates["R(-u pi)"]), rtol=0, atol=1e-15
    )


def test_inverse_pi_with_tiny_first_component():
    # First coordinate 1e-20 > 0: the open hemisphere r1 > 0 must be chosen, not r2 > 0.
    u = np.array([1e-20, -1.0, 0.0])
    for R in (half_turn_matrix(u), half_turn_matrix(-u)):
        out = matrix_to_rotvec(R)
        assert out[0] > 0 and out[1] < 0
        np.testing.assert_allclose(out, u * PI, rtol=1e-15, atol=0)


@pytest.mark.parametrize("u", UNIT_AXES[:9], ids=AXIS_IDS[:9])
@pytest.mark.parametrize("d", [2e-15, 1e-15, 4e-16])
def test_inverse_within_rounding_of_pi_as_rotations(u, d):
    # Closer to pi than the rounding of R itself, u (pi - d) and -u pi are the
    # same matrix to working precision: only the rotation is well defined.
    for r in (u * (PI - d), -u * (PI - d)):
        out = matrix_to_rotvec(rotvec_to_matrix(r))
        assert np.linalg.norm(out) <= PI * (1 + 4e-16)
        assert rotation_distance(r, out) < 1e-14


@pytest.mark.parametrize("u", UNIT_AXES[:9], ids=AXIS_IDS[:9])
@pytest.mark.parametrize("theta", [1e-5, 1e-7, 1e-9, 1e-12, 1e-20, 1e-50, 1e-100, 1e-160, 1e-170, 1e-200, 1e-300])
def test_inverse_near_zero_is_relatively_accurate(u, theta):
    r = u * theta
    out = matrix_to_rotvec(rotvec_to_matrix(r))
    np.testing.assert_allclose(out, r, rtol=1e-14, atol=0, err_msg=f"theta = {theta:g}")


def test_inverse_of_identity_is_exact_zero():
    out = matrix_to_rotvec(np.eye(3))
    np.testing.assert_array_equal(out, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(matrix_to_rotvec(rotvec_to_matrix([0.0, 0.0, 0.0])), np.zeros(3))


def test_naive_acos_of_trace_loses_accuracy_near_pi_ours_does_not():
    """Both errors are measured on the same matrices against the known angle."""
    u = np.array([1.0, 2.0, 3.0]) / np.sqrt(14)
    rows = []
    for d in [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12]:
        theta = PI - d
        R = rotvec_to_matrix(u * theta)
        naive = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
        ours = np.linalg.norm(matrix_to_rotvec(R))
        rows.append((d, abs(naive - theta), abs(ours - theta)))
    bad_for_acos = [row for row in rows if row[1] > 1e-9]
    assert len(bad_for_acos) >= 3, rows  # acos really does lose it near pi ...
    for d, naive_err, ours_err in bad_for_acos:
        assert ours_err < 1e-13, (d, naive_err, ours_err)  # ... and ours does not
    assert max(row[2] for row in rows) < 1e-13


# ------------------------------------------------------------- canonical_rotvec


def test_canonical_rotvec_open_ball_unchanged():
    rng = np.random.default_rng(7)
    r = rng.normal(size=(200, 3))
    r *= (rng.uniform(0, PI - 1e-9, 200) / np.linalg.norm(r, axis=1))[:, None]
    np.testing.assert_array_equal(canonical_rotvec(r), r)


@pytest.mark.parametrize(
    "r, expected",
    [
        # open hemisphere r1 > 0: kept; its antipode flipped onto it
        ((PI * 0.6, PI * 0.8, 0.0), (PI * 0.6, PI * 0.8, 0.0)),
        ((-PI * 0.6, PI * 0.8, 0.0), (PI * 0.6, -PI * 0.8, 0.0)),
        ((-PI * 0.6, 0.0, -PI * 0.8), (PI * 0.6, 0.0, PI * 0.8)),
        ((-PI, 0.0, 0.0), (PI, 0.0, 0.0)),
        # open half-equator r1 = 0, r2 > 0
        ((0.0, PI * 0.6, -PI * 0.8), (0.0, PI * 0.6, -PI * 0.8)),
        ((0.0, -PI * 0.6, PI * 0.8), (0.0, PI * 0.6, -PI * 0.8)),
        ((0.0, -PI, 0.0), (0.0, PI, 0.0)),
        # the single point (0, 0, pi)
        ((0.0, 0.0, PI), (0.0, 0.0, PI)),
        ((0.0, 0.0, -PI), (0.0, 0.0, PI)),
    ],
)
def test_canonical_rotvec_on_each_piece_of_the_half_open_ball(r, expected):
    np.testing.assert_allclose(canonical_rotvec(r), expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(canonical_rotvec(r) == 0, np.asarray(expected) == 0)


@pytest.mark.parametrize("u", UNIT_AXES, ids=AXIS_IDS)
def test_canonical_rotvec_agrees_with_table_1_rule_at_pi(u):
    for r in (u * PI, -u * PI):
        np.testing.assert_allclose(canonical_rotvec(r), half_ball_representative(u), rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    "theta, expected_angle",
    [
        (1.5 * PI, -0.5 * PI),  # angle 3 pi / 2 about u is pi / 2 about -u
        (2 * PI, 0.0),
        (2 * PI + 0.25, 0.25),
        (3 * PI, PI),  # a half turn: representative on the half sphere
        (-3 * PI, PI),
        (-PI - 0.3, PI - 0.3),  # |r| = pi + 0.3 about -x: pi - 0.3 about +x
        (100.0, 100.0 - 32 * PI),  # 16 full turns
    ],
)
def test_canonical_rotvec_wraps_long_vectors(theta, expected_angle):
    out = canonical_rotvec([theta, 0.0, 0.0])
    np.testing.assert_allclose(out, [expected_angle, 0.0, 0.0], rtol=0, atol=1e-13)


@FAST
@given(rotvecs(30.0))
def test_canonical_rotvec_same_rotation_in_the_ball_idempotent(r):
    out = canonical_rotvec(r)
    assert np.linalg.norm(out) <= PI * (1 + 4e-16)
    assert rotation_distance(r, out) < 1e-13
    np.testing.assert_allclose(canonical_rotvec(out), out, rtol=0, atol=1e-15)
    # The same representative as the inverse of Rodrigues (up to rounding of the angle).
    # Within rounding of pi the two functions may snap differently: compare rotations there.
    back = matrix_to_rotvec(rotvec_to_matrix(r))
    if abs(np.linalg.norm(out) - PI) > 1e-12:
        np.testing.assert_allclose(back, out, rtol=0, atol=1e-12)
    else:
        assert rotation_distance(back, out) < 1e-13


# --------------------------------------------------------------- nearest_rotation


def test_nearest_rotation_is_identity_on_rotations():
    R = Rotation.random(500, rng=np.random.default_rng(8)).as_matrix()
    np.testing.assert_allclose(nearest_rotation(R), R, rtol=0, atol=2e-15)


def _random_matrices(rng, n, det_sign):
    U = Rotation.random(n, rng=rng).as_matrix()
    V = Rotation.random(n, rng=rng).as_matrix()
    sigma = np.sort(rng.uniform(0.2, 3.0, (n, 3)), axis=1)[:, ::-1]
    sigma[:, 2] *= det_sign
    return np.einsum("nij,nj,nkj->nik", U, sigma, V)


@pytest.mark.parametrize("det_sign", [1.0, -1.0])
def test_nearest_rotation_matches_scipy_align_vectors(det_sign):
    rng = np.random.default_rng(9)
    M = _random_matrices(rng, 100, det_sign)
    assert np.all(np.sign(np.linalg.det(M)) == det_sign)
    R = nearest_rotation(M)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=2e-15)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=2e-15)
    # min ||M - R||_F over rotations is scipy's Wahba problem with a_i = M e_i, b_i = e_i.
    for m, r in zip(M, R):
        ref, _ = Rotation.align_vectors(m.T, np.eye(3))
        np.testing.assert_allclose(r, ref.as_matrix(), rtol=0, atol=1e-12)


def test_nearest_rotation_fixes_reflections_and_noisy_rotations():
    rng = np.random.default_rng(10)
    R0 = Rotation.random(50, rng=rng).as_matrix()
    reflected = R0 @ np.diag([1.0, 1.0, -1.0]) @ np.diag([1.0, 1.0, 0.5])  # det < 0
    noisy = R0 + 1e-3 * rng.normal(size=R0.shape)
    for M in (reflected, noisy):
        R = nearest_rotation(M)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=2e-15)
        np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=2e-15)
        # ... and matrix_to_rotvec then accepts the result.
        matrix_to_rotvec(R)
    # A slightly noisy rotation is brought back close to where it came from.
    np.testing.assert_allclose(nearest_rotation(noisy), R0, atol=5e-3)


# --------------------------------------------------------------------- bad input


@pytest.mark.parametrize("func, name", [(skew, "v"), (rotvec_to_matrix, "r"), (canonical_rotvec, "r")])
@pytest.mark.parametrize(
    "bad, match",
    [
        ([1.0, 2.0], r"must have shape \(\.\.\., 3\), got \(2,\)"),
        (np.zeros((4, 2)), r"must have shape \(\.\.\., 3\), got \(4, 2\)"),
        (1.0, r"must have shape \(\.\.\., 3\), got \(\)"),
        ([1.0, np.nan, 0.0], r"must be finite, got 1 NaN or inf"),
        ([np.inf, 0.0, 0.0], r"must be finite"),
        (["a", "b", "c"], r"must be a numeric array"),
        ([1j, 0, 0], r"must be real"),
        ([[1.0, 2.0, 3.0], [1.0, 2.0]], r"must be a numeric array"),
    ],
)
def test_vector_functions_reject_bad_input(func, name, bad, match):
    with pytest.raises(ValueError, match=rf"^{name} {match}"):
        func(bad)


@pytest.mark.parametrize("func, name", [(matrix_to_rotvec, "R"), (nearest_rotation, "M")])
@pytest.mark.parametrize(
    "bad, match",
    [
        (np.eye(3)[0], r"must have shape \(\.\.\., 3, 3\), got \(3,\)"),
        (np.zeros((3, 4)), r"must have shape \(\.\.\., 3, 3\), got \(3, 4\)"),
        (np.zeros((2, 2, 3)), r"must have shape \(\.\.\., 3, 3\), got \(2, 2, 3\)"),
        (np.where(np.eye(3) == 1, np.nan, 0.0), r"must be finite, got 3 NaN or inf"),
        ("eye", r"must be a numeric array"),
    ],
)
def test_matrix_functions_reject_bad_input(func, name, bad, match):
    with pytest.raises(ValueError, match=rf"^{name} {match}"):
        func(bad)


def test_matrix_to_rotvec_rejects_non_orthogonal_and_reflections():
    with pytest.raises(ValueError, match=r"R must be orthogonal .*got deviation 0\.21; use nearest_rotation"):
        matrix_to_rotvec(np.diag([1.1, 1.0, 1.0]))
    with pytest.raises(ValueError, match=r"R must be orthogonal"):
        matrix_to_rotvec(np.ones((3, 3)))
    with pytest.raises(ValueError, match=r"R must have determinant \+1, got a reflection"):
        matrix_to_rotvec(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match=r"R must have determinant \+1"):
        matrix_to_rotvec(-rotvec_to_matrix([0.3, -0.2, 0.1]))
    # One bad matrix in a batch is enough.
    batch = rotvec_to_matrix(np.random.default_rng(11).normal(size=(10, 3)))
    batch[7] = batch[7] @ np.diag([1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match=r"determinant \+1"):
        matrix_to_rotvec(batch)


def test_matrix_to_rotvec_tolerance_for_nearly_orthogonal():
    R = rotvec_to_matrix([0.3, -0.2, 0.1])
    matrix_to_rotvec(R + 1e-8)  # within the documented 1e-6
    with pytest.raises(ValueError, match=r"R must be orthogonal"):
        matrix_to_rotvec(R + 1e-5)


def test_inverse_and_canonical_agree_in_the_snap_band_near_pi():
    """Both functions treat angles within 8 eps of pi alike, so their representatives agree."""
    from scipy.spatial.transform import Rotation

    axes = np.array([[1, 2, 3], [-1, 2, 3], [0, -1, 1], [0, 0, -1], [-3, 0.5, 0]], float)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    for d in [0.0, 1e-16, 5e-16, 1e-15, 1.5e-15, 2e-15, 3e-15, 1e-14]:
        for sign in (1.0, -1.0):
            r = sign * axes * (np.pi - d)
            R = Rotation.from_rotvec(r).as_matrix()
            got = matrix_to_rotvec(R)
            assert np.abs(canonical_rotvec(got) - got).max() <= 1e-15


@pytest.mark.parametrize("func", [rotvec_to_matrix, canonical_rotvec])
def test_vectors_whose_squared_length_overflows_are_rejected_not_nan(func):
    # |r|^2 overflows to inf above ~1.3e154; the result used to be all NaN, silently.
    r = np.array([[0.1, 0.2, 0.3], [1e160, 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"^r must have length below 1e154 .*magnitude 1e\+160"):
        func(r)
    assert np.all(np.isfinite(func(np.array([1e150, 0.0, 0.0]))))  # long but representable


# ------------------------------------------------ the derivative of Rodrigues' formula

DERIV_AXES = [
    np.array(a, float) / np.linalg.norm(a) for a in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 2, 3], [-2, 1, 0.5])
]
# Across the switch to the Taylor series at 1e-2, near and at pi, and past it.
DERIV_ANGLES = [0.0, 1e-10, 1e-6, 1e-3, 1e-2 * (1 - 1e-9), 1e-2 * (1 + 1e-9), 0.3, 1.5, PI - 1e-4, PI, 3.5]


def _fd_rotation(r, h=1e-6):
    """Central differences of rotvec_to_matrix, (3, 3, 3) with the derivative index last."""
    return np.stack([(rotvec_to_matrix(r + h * e) - rotvec_to_matrix(r - h * e)) / (2 * h) for e in np.eye(3)], axis=-1)


def _gallego_yezzi(r):
    """dR/dr_i = (r_i r_x + (r x (I - R) e_i)_x) R / |r|^2 (Gallego and Yezzi, 2015), r != 0.

    A different closed form from the one the library uses (no trigonometric
    coefficients at all, only R itself), so an independent check away from 0.
    """
    R = Rotation.from_rotvec(r).as_matrix()
    K = skew(r)
    cols = [(r[i] * K + skew(np.cross(r, (np.eye(3) - R)[:, i]))) @ R / (r @ r) for i in range(3)]
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("axis", DERIV_AXES, ids=lambda a: np.array2string(a, precision=2))
@pytest.mark.parametrize("theta", DERIV_ANGLES)
def test_rodrigues_derivative_matches_finite_differences(axis, theta):
    r = theta * axis
    R, dR = rotvec_to_matrix(r, return_jacobian=True)
    np.testing.assert_array_equal(R, rotvec_to_matrix(r))  # one formula for R, with or without dR
    np.testing.assert_allclose(dR, _fd_rotation(r), atol=2e-9, err_msg=f"axis={axis}, theta={theta}")


@pytest.mark.parametrize("axis", DERIV_AXES, ids=lambda a: np.array2string(a, precision=2))
@pytest.mark.parametrize("theta", [1e-3, 0.3, 1.5, PI - 1e-4, 3.5])
def test_rodrigues_derivative_matches_gallego_yezzi_formula(axis, theta):
    r = theta * axis
    np.testing.assert_allclose(rotvec_to_matrix(r, return_jacobian=True)[1], _gallego_yezzi(r), atol=1e-13)


def test_rodrigues_derivative_at_zero_is_the_generators():
    _, dR = rotvec_to_matrix(np.zeros(3), return_jacobian=True)
    v = np.array([0.3, -1.0, 2.0])
    for i, e in enumerate(np.eye(3)):
        np.testing.assert_allclose(dR[..., i] @ v, np.cross(e, v), atol=0)


def test_rodrigues_derivative_continuous_across_series_switch():
    u = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    _, below = rotvec_to_matrix(1e-2 * (1 - 1e-12) * u, return_jacobian=True)
    _, above = rotvec_to_matrix(1e-2 * (1 + 1e-12) * u, return_jacobian=True)
    np.testing.assert_allclose(below, above, atol=1e-15)


def test_rodrigues_derivative_broadcasts_and_batch_equals_one_by_one():
    r = np.random.default_rng(0).normal(size=(4, 5, 3))
    R, dR = rotvec_to_matrix(r, return_jacobian=True)
    assert R.shape == (4, 5, 3, 3) and dR.shape == (4, 5, 3, 3, 3)
    np.testing.assert_allclose(dR[2, 3], _fd_rotation(r[2, 3]), atol=2e-9)
    # The batched path (array coefficients) and the single-vector path (scalar
    # coefficients) are two codings of the same series and closed forms.
    small = np.r_[r.reshape(-1, 3), 1e-3 * r[0]]
    batch = rotvec_to_matrix(small, return_jacobian=True)[1]
    one = np.stack([rotvec_to_matrix(v, return_jacobian=True)[1] for v in small])
    np.testing.assert_allclose(batch, one, rtol=0, atol=1e-15)


def test_rodrigues_derivative_rejects_a_non_boolean_flag():
    with pytest.raises(ValueError, match="return_jacobian"):
        rotvec_to_matrix([0.1, 0.2, 0.3], return_jacobian="yes")


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-3.5, 3.5), min_size=3, max_size=3))
def test_rodrigues_derivative_property(r):
    r = np.array(r)
    np.testing.assert_allclose(rotvec_to_matrix(r, return_jacobian=True)[1], _fd_rotation(r), atol=5e-9)
