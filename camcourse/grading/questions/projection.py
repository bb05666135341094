"""Exercise 03, projection and distortion (§2, eq. (1)-(3), §2.1, §2.3).

Project world points to pixels, apply radial distortion, and invert it with
Newton's method. Edge cases: a point on the optical axis (it lands on the
principal point), no distortion (k = 0), strong barrel distortion near the
largest invertible radius. The references are :class:`camcourse.camera.Camera`
and :mod:`camcourse.distortion`.
"""

from __future__ import annotations

import numpy as np

from ..compare import Case, _rodrigues, close_message, compare_close
from ..registry import Question, choice_question, library_reference, register_exercise

EXERCISE = "03-projection"
SHEET = register_exercise(EXERCISE, "Projection and radial distortion")


def _project_reference(W, R, t, pi, s, k):
    from camcourse.camera import Camera

    return Camera.from_matrix(R, t, pi, s, k).project(W)


def _random_camera(rng, k=None):
    """A camera looking at the origin from about 10 units away, and points around the origin."""
    r = rng.normal(size=3) * 0.3
    R = _rodrigues(r)
    # t is the camera centre: 10 units back along the optical axis (third row of R).
    t = -10.0 * R[2] + rng.normal(size=3) * 0.5
    pi = rng.uniform([300, 200], [340, 280])
    s = rng.uniform(700, 900, size=2)
    if k is None:
        k = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1)])
    return R, t, pi, s, np.asarray(k, dtype=float)


def _project_cases(rng, hidden):
    cases = []
    R, t, pi, s, k = (
        np.eye(3),
        np.array([0.0, 0.0, -10.0]),
        np.array([320.0, 240.0]),
        np.array([800.0, 800.0]),
        np.zeros(2),
    )
    W = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, -2.0, 5.0]])
    cases.append(Case((W, R, t, pi, s, k), "identity rotation, no distortion, first point on the axis"))
    R, t, pi, s, k = _random_camera(rng)
    axis_point = t + 7.0 * R[2]  # on the optical axis, 7 units in front
    W = np.vstack([axis_point, rng.uniform(-2, 2, size=(4, 3))])
    cases.append(Case((W, R, t, pi, s, k), "a rotated camera with distortion, first point on the optical axis"))
    for i in range(6 if hidden else 1):
        R, t, pi, s, k = _random_camera(rng, k=np.zeros(2) if i == 0 else None)
        W = rng.uniform(-2, 2, size=(int(rng.integers(1, 12)), 3))
        cases.append(
            Case((W, R, t, pi, s, k), f"random camera {i + 1}, k = {np.round(k, 3).tolist()}, {len(W)} point(s)")
        )
    return cases


SHEET.add(
    Question(
        id="project",
        exercise=EXERCISE,
        points=3,
        signature="project(W, R, t, pi, s, k) -> xi, W (N, 3), xi (N, 2) pixels",
        reference=_project_reference,
        generate=_project_cases,
        compare=compare_close(rtol=1e-9, atol=1e-7, names=("xi",)),
        lecture="03",
    )
)


def _canonical_points(rng, n, r_max=0.7):
    rho = r_max * np.sqrt(rng.uniform(0, 1, n))
    phi = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi)])


def _distort_cases(rng, hidden):
    cases = [
        Case(
            (np.array([[0.0, 0.0], [0.5, 0.0], [0.0, -0.5]]), np.array([0.1, 0.0])),
            "the centre and two points on the axes, k = (0.1, 0)",
        ),
        Case((_canonical_points(rng, 5), np.zeros(2)), "no distortion (k = 0)"),
    ]
    for _ in range(6 if hidden else 1):
        k = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.2, 0.2)])
        cases.append(Case((_canonical_points(rng, int(rng.integers(1, 10))), k), f"k = {np.round(k, 3).tolist()}"))
    return cases


SHEET.add(
    Question(
        id="distort",
        exercise=EXERCISE,
        points=2,
        signature="distort(x, k) -> y, x and y (N, 2) canonical, k = (k1, k2)",
        reference=library_reference("distortion", "distort"),
        generate=_distort_cases,
        compare=compare_close(rtol=1e-10, atol=1e-12, names=("y",)),
        lecture="02",
    )
)


def _undistort_cases(rng, hidden):
    def case(x, k, label):
        k = np.asarray(k, dtype=float)
        r2 = np.sum(x**2, axis=1, keepdims=True)
        return Case((x * (1 + k[0] * r2 + k[1] * r2**2), k), label)

    cases = [
        case(np.array([[0.0, 0.0], [0.3, 0.4]]), (-0.2, 0.05), "the centre (y = 0) and one point, barrel"),
        case(_canonical_points(rng, 4), (0.0, 0.0), "no distortion (k = 0): x = y"),
        case(_canonical_points(rng, 6), (0.25, 0.05), "pincushion"),
    ]
    if hidden:
        # Barrel distortion with k1 = -0.3: invertible up to r = 1/sqrt(0.9) ~ 1.054;
        # points out to 0.95 of that make Newton's derivative small.
        cases.append(case(_canonical_points(rng, 8, r_max=1.0), (-0.3, 0.0), "strong barrel, out to r = 1"))
        cases.append(case(np.array([[0.0, 1e-9], [-1e-7, 0.0]]), (0.2, -0.05), "points within 1e-7 of the centre"))
        for _ in range(5):
            k = np.array([rng.uniform(-0.25, 0.3), rng.uniform(-0.05, 0.1)])
            cases.append(
                case(_canonical_points(rng, int(rng.integers(1, 10)), r_max=0.6), k, f"k = {np.round(k, 3).tolist()}")
            )
    return cases


SHEET.add(
    Question(
        id="undistort_newton",
        exercise=EXERCISE,
        points=2,
        signature="undistort_newton(y, k) -> x, y and x (N, 2) canonical, k = (k1, k2)",
        reference=library_reference("distortion", "undistort"),
        generate=_undistort_cases,
        compare=compare_close(rtol=1e-8, atol=1e-10, names=("x",)),
        hint="iterate on the radius r: solve r (1 + k1 r^2 + k2 r^4) = |y|, then scale y",
        lecture="07",
    )
)


# --- the fold of the radial polynomial (lecture 02) -------------------------------


def fold_reference(k1, k2):
    """:func:`camcourse.distortion.max_radius` with the exercise's two-argument signature."""
    from camcourse.distortion import max_radius

    return max_radius((k1, k2))


def _fold_cases(rng, hidden):
    cases = [
        Case((-0.3, 0.0), "barrel, k2 = 0"),
        Case((0.2, 0.05), "pincushion (no fold)"),
        Case((-0.3, 0.1), "barrel with k2 > 0 that removes the fold"),
    ]
    if hidden:
        cases += [
            Case((0.0, -0.02), "k1 = 0, k2 < 0"),
            Case((0.1, -0.05), "pincushion turning over (k2 < 0)"),
            Case((0.0, 0.0), "no distortion"),
        ]
        for _ in range(5):
            k = (float(rng.uniform(-0.5, 0.3)), float(rng.uniform(-0.1, 0.1)))
            cases.append(Case(k, f"k = ({k[0]:.3g}, {k[1]:.3g})"))
    return cases


def _compare_fold(expected, got, case):
    msg = close_message(expected[0], got[0], 1e-9, 0.0, "the radius")
    if msg and got[0].shape == () and np.isfinite(got[0]) and got[0] > 0:
        k1, k2 = case.args
        r2 = float(got[0]) ** 2
        if abs(1 + k1 * r2 + k2 * r2 * r2) < 1e-6:
            msg += (
                "; there the factor 1 + k1 r^2 + k2 r^4 is zero, but the map folds earlier, "
                "where the DERIVATIVE of r (1 + k1 r^2 + k2 r^4) is zero"
            )
    return msg


SHEET.add(
    Question(
        id="fold_radius",
        exercise=EXERCISE,
        points=2,
        signature="fold_radius(k1, k2) -> r_max (inf if the distortion never folds)",
        reference=fold_reference,
        generate=_fold_cases,
        compare=_compare_fold,
        lecture="02",
        hint="the smallest positive root r of 1 + 3 k1 r^2 + 5 k2 r^4 = 0 (a quadratic in r^2), inf if none",
    )
)

SHEET.add(
    choice_question(
        "mc_even_powers",
        EXERCISE,
        1,
        answer=2,
        n_choices=4,
        lecture="02",
        hint="what must d do to x and -x, and what does r = |x| need?",
    )
)

SHEET.add(
    choice_question(
        "mc_barrel",
        EXERCISE,
        1,
        answer=3,
        n_choices=4,
        lecture="07",
        hint="look at where r (1 + k1 r^2) stops increasing",
    )
)

SHEET.add(
    choice_question(
        "mc_f_and_S",
        EXERCISE,
        1,
        answer=3,
        n_choices=4,
        lecture="03",
        hint="equation (2): only s = f / S enters the projection",
    )
)


# --- talking to OpenCV (lecture 03) ---------------------------------------------------


def opencv_tvec_reference(R, t):
    """OpenCV's tvec of the course's camera: OpenCV writes X = R W + tvec, the notes X = R (W - t)."""
    return -np.asarray(R, dtype=float) @ np.asarray(t, dtype=float)


def _opencv_cases(rng, hidden):
    cases = [Case((np.eye(3), np.array([0.0, 0.0, -10.0])), "R = I, camera 10 units behind the origin")]
    for i in range(6 if hidden else 2):
        R, t, _, _, _ = _random_camera(rng)
        cases.append(Case((R, t), f"random camera {i + 1}"))
    return cases


def _compare_opencv(expected, got, case):
    msg = close_message(expected[0], got[0], 1e-9, 1e-9, "tvec")
    R, t = case.args
    if msg and got[0].shape == (3,):
        if np.allclose(got[0], t, atol=1e-9):
            return msg + "; tvec is not the camera centre t: OpenCV writes X = R W + tvec, the notes X = R (W - t)"
        if np.allclose(got[0], R.T @ t, atol=1e-9) or np.allclose(got[0], -R.T @ t, atol=1e-9):
            return msg + "; tvec = -R t (R, not its transpose)"
    return msg


SHEET.add(
    Question(
        id="opencv_tvec",
        exercise=EXERCISE,
        points=1,
        signature="opencv_tvec(R, t) -> tvec (3,), R (3, 3), t (3,) the camera centre",
        reference=opencv_tvec_reference,
        generate=_opencv_cases,
        compare=_compare_opencv,
        lecture="03",
    )
)


# --- canonical coordinates from pixels (lecture 07) -------------------------------


def to_canonical_reference(xi, pi, s, k):
    """Undo eq. (3) inside the camera: pixels -> distorted canonical -> undistorted canonical (N, 2)."""
    from camcourse.distortion import undistort

    y = (np.asarray(xi, dtype=float) - np.asarray(pi, dtype=float)) / np.asarray(s, dtype=float)
    return undistort(y, k)


def _to_canonical_cases(rng, hidden):
    def case(x, pi, s, k, label):
        k = np.asarray(k, dtype=float)
        r2 = np.sum(x**2, axis=1, keepdims=True)
        xi = x * (1 + k[0] * r2 + k[1] * r2**2) * s + pi
        return Case((xi, np.asarray(pi, float), np.asarray(s, float), k), label)

    cases = [
        case(
            np.array([[0.0, 0.0], [0.2, -0.1]]),
            [320.0, 240.0],
            [800.0, 800.0],
            [-0.2, 0.0],
            "the principal point and one point, barrel",
        ),
        case(_canonical_points(rng, 4, 0.5), [300.0, 250.0], [900.0, 700.0], [0.0, 0.0], "no distortion, s1 != s2"),
    ]
    for i in range(6 if hidden else 1):
        pi = rng.uniform([280, 200], [360, 280])
        s = rng.uniform(600, 1200, size=2)
        k = [rng.uniform(-0.3, 0.3), rng.uniform(-0.05, 0.1)]
        cases.append(
            case(
                _canonical_points(rng, int(rng.integers(1, 9)), 0.6),
                pi,
                s,
                k,
                f"random camera {i + 1}, k = {np.round(k, 3).tolist()}",
            )
        )
    return cases


SHEET.add(
    Question(
        id="to_canonical",
        exercise=EXERCISE,
        points=2,
        signature="to_canonical(xi, pi, s, k) -> x, xi (N, 2) pixels (column u, row v), x (N, 2) canonical",
        reference=to_canonical_reference,
        generate=_to_canonical_cases,
        compare=compare_close(rtol=1e-8, atol=1e-10, names=("x",)),
        lecture="07",
        hint="first y = (xi - pi) / s (subtract, then divide), then undo the distortion of y",
    )
)

SHEET.set_order(
    [
        "project",
        "distort",
        "undistort_newton",
        "mc_f_and_S",
        "opencv_tvec",
        "mc_even_powers",
        "fold_radius",
        "mc_barrel",
        "to_canonical",
    ]
)
