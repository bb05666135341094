"""Exercise 06, targets and features (§3, Figure 7, App. C): a plane's homography, the circle-centre bias, a saddle point.

A planar target maps to the image by a homography ``H`` (3 x 3, up to scale):
plane coordinates ``(a, b)`` go to pixels ``xi ~ H (a, b, 1)``. The questions:
estimate ``H`` from point pairs (the normalized DLT, the first step of Zhang's
method), the offset between the centre of a circle's image (an ellipse) and the
image of its centre, and the sub-pixel position of a checkerboard corner as the
stationary point of a quadratic fitted to the image around it (the idea behind
:func:`camcourse.features.refine_corners`). References are written here, as the
exercise's signatures are smaller than the library's; the tests cross-check them
against :func:`camcourse.features.ellipse_centre_bias` and
:func:`camcourse.calibration.hartley_normalization`.
"""

from __future__ import annotations

import numpy as np

from ..compare import Case, _rodrigues, close_message, compare_homogeneous
from ..registry import Question, WrittenQuestion, choice_question, register_exercise

EXERCISE = "06-targets-features"
SHEET = register_exercise(EXERCISE, "Targets and features: homographies, circle centres, corners")


# --- references -------------------------------------------------------------------------


def _normalize(P):
    """Hartley: centroid to the origin, mean distance sqrt(2); returns (normalized points, T)."""
    c = P.mean(axis=0)
    a = np.sqrt(2.0) / np.linalg.norm(P - c, axis=1).mean()
    T = np.array([[a, 0.0, -a * c[0]], [0.0, a, -a * c[1]], [0.0, 0.0, 1.0]])
    return a * (P - c), T


def homography_reference(ab, xi):
    """Normalized DLT: H (3, 3) with xi ~ H [a, b, 1], scaled to unit Frobenius norm."""
    ab, xi = np.asarray(ab, dtype=float), np.asarray(xi, dtype=float)
    u, Tu = _normalize(ab)
    x, Tx = _normalize(xi)
    w = np.hstack([u, np.ones((len(u), 1))])
    M = np.zeros((len(u), 2, 9))
    M[:, 0, 0:3] = w
    M[:, 0, 6:9] = -x[:, :1] * w
    M[:, 1, 3:6] = w
    M[:, 1, 6:9] = -x[:, 1:] * w
    M = M.reshape(-1, 9)
    # Zero rows keep the solution and make the thin SVD hold all 9 right singular vectors (N = 4).
    M = np.vstack([M, np.zeros((max(0, 9 - len(M)), 9))])
    Hn = np.linalg.svd(M, full_matrices=False)[2][-1].reshape(3, 3)
    H = np.linalg.solve(Tx, Hn @ Tu)
    return H / np.linalg.norm(H)


def circle_bias_reference(H, radius):
    """Centre of the image of the circle a^2 + b^2 = radius^2 minus the image of (0, 0), pixels (2,)."""
    H = np.asarray(H, dtype=float)
    Hinv = np.linalg.inv(H)
    C = Hinv.T @ np.diag([1.0, 1.0, -(radius**2)]) @ Hinv
    centre = -np.linalg.solve(C[:2, :2], C[:2, 2])
    return centre - H[:2, 2] / H[2, 2]


def saddle_reference(patch):
    """Stationary point (x, y) = (column, row) offset from the patch centre of the least-squares quadratic."""
    patch = np.asarray(patch, dtype=float)
    h = patch.shape[0] // 2
    y, x = np.mgrid[-h : h + 1, -h : h + 1].astype(float)
    A = np.column_stack([x.ravel() ** 2, x.ravel() * y.ravel(), y.ravel() ** 2, x.ravel(), y.ravel(), np.ones(x.size)])
    a, b, c, d, e, _ = np.linalg.lstsq(A, patch.ravel(), rcond=None)[0]
    return np.linalg.solve(np.array([[2 * a, b], [b, 2 * c]]), -np.array([d, e]))


# --- synthetic views of a plane ----------------------------------------------------------


def plane_homography(rng, tilt=None):
    """H = K [r1, r2, -R t] of a camera about 10 units from the plane z = 0, tilted by up to ``tilt``."""
    if tilt is None:
        tilt = 0.8
    axis = rng.normal(size=3)
    axis[2] = 0.0
    axis /= np.linalg.norm(axis)
    R = _rodrigues(axis * rng.uniform(0, tilt)) @ _rodrigues(np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)]))
    R = R.T  # rows: camera axes in world coordinates
    t = -10.0 * R[2] + np.append(rng.normal(size=2), 0.0)
    K = np.array(
        [
            [rng.uniform(700, 1000), 0.0, rng.uniform(300, 340)],
            [0.0, rng.uniform(700, 1000), rng.uniform(220, 260)],
            [0.0, 0.0, 1.0],
        ]
    )
    return K @ np.column_stack([R[:, 0], R[:, 1], -R @ t]), K


def _map(H, ab):
    p = np.hstack([ab, np.ones((len(ab), 1))]) @ H.T
    return p[:, :2] / p[:, 2:]


def _homography_cases(rng, hidden):
    cases = []
    grid = np.stack(np.meshgrid(np.arange(-4.0, 5.0), np.arange(-3.0, 4.0)), axis=-1).reshape(-1, 2)
    H = np.diag([100.0, 100.0, 1.0])
    H[:2, 2] = [320.0, 240.0]
    cases.append(Case((grid[:4] * 2, _map(H, grid[:4] * 2)), "four points, a pure scale and shift"))
    for i in range(6 if hidden else 2):
        H, _ = plane_homography(rng)
        ab = grid if hidden and i % 2 == 0 else rng.uniform(-4, 4, size=(int(rng.integers(5, 30)), 2))
        noise = 0.0 if i == 0 else 0.5
        xi = _map(H, ab) + rng.normal(scale=noise, size=(len(ab), 2))
        label = f"{len(ab)} points, " + ("exact" if noise == 0 else "0.5 px noise")
        cases.append(Case((ab, xi), label))
    return cases


def _compare_homography(expected, got, case):
    msg = compare_homogeneous(atol=1e-7, name="H")(expected, got, case)
    if msg and got[0].shape == (3, 3) and np.all(np.isfinite(got[0])):
        if compare_homogeneous(atol=1e-7)((expected[0].T,), got, case) is None:
            return msg + "; it is the transpose: xi ~ H [a, b, 1]^T, rows of Q are built from [a, b, 1]"
        if "noise" in case.label:
            msg += (
                "; exact points pass but noisy ones do not? Normalize both point sets first "
                "(centroid at 0, mean distance sqrt(2)) and undo it: H = T_xi^-1 H_n T_ab"
            )
    return msg


SHEET.add(
    Question(
        id="homography",
        exercise=EXERCISE,
        points=3,
        signature="homography(ab, xi) -> H, ab (N, 2) plane coordinates, xi (N, 2) pixels, H (3, 3)",
        reference=homography_reference,
        generate=_homography_cases,
        compare=_compare_homography,
        lecture="08",
        hint="Hartley-normalize both point sets, solve Q h = 0 by SVD, then undo the normalization",
    )
)


def _bias_cases(rng, hidden):
    cases = [Case((np.array([[800.0, 0, 320], [0, 800, 240], [0, 0, 0.1]]), 0.5), "fronto-parallel plane: no bias")]
    for i in range(6 if hidden else 2):
        H, _ = plane_homography(rng, tilt=1.2)
        scale = float(rng.choice([-1, 1]) * np.exp(rng.uniform(-3, 3))) if i else 1.0
        radius = float(rng.uniform(0.1, 1.0))
        cases.append(
            Case(
                (scale * H, radius),
                f"tilted plane {i + 1}, radius {radius:.3g}" + (f", H scaled by {scale:.3g}" if i else ""),
            )
        )
    return cases


def _compare_bias(expected, got, case):
    msg = close_message(expected[0], got[0], 1e-7, 1e-9, "the bias")
    if msg and got[0].shape == (2,):
        if np.allclose(-got[0], expected[0], rtol=1e-7, atol=1e-9):
            return msg + "; it is ellipse centre MINUS projected centre"
        if np.linalg.norm(expected[0]) > 1e-6:
            msg += (
                "; the image conic is H^-T C H^-1 (points transform with H, conics with its "
                "inverse), its centre -A^-1 d, and the projected centre is H[:2, 2] / H[2, 2]"
            )
    return msg


SHEET.add(
    Question(
        id="circle_centre_bias",
        exercise=EXERCISE,
        points=2,
        signature="circle_centre_bias(H, radius) -> (2,) pixels, H (3, 3) plane -> image",
        reference=circle_bias_reference,
        generate=_bias_cases,
        compare=_compare_bias,
        lecture="08",
    )
)


def _saddle_cases(rng, hidden):
    def patch(h, x0, y0, angle, noise, label):
        y, x = np.mgrid[-h : h + 1, -h : h + 1].astype(float)
        u = np.cos(angle) * (x - x0) + np.sin(angle) * (y - y0)
        v = -np.sin(angle) * (x - x0) + np.cos(angle) * (y - y0)
        img = 0.5 + 0.02 * u * v * rng.uniform(0.5, 2) + rng.normal(scale=noise, size=x.shape)
        return Case((img,), label)

    cases = [
        patch(2, 0.3, -0.2, 0.0, 0.0, "exact saddle at x = 0.3, y = -0.2 (5 x 5)"),
        patch(3, -0.4, 0.1, 0.5, 0.001, "noisy 7 x 7, turned by 0.5 rad"),
    ]
    for i in range(6 if hidden else 1):
        h = int(rng.integers(2, 6))
        cases.append(
            patch(
                h,
                float(rng.uniform(-0.5, 0.5)),
                float(rng.uniform(-0.5, 0.5)),
                float(rng.uniform(0, np.pi)),
                float(rng.uniform(0, 0.003)),
                f"random {2 * h + 1} x {2 * h + 1} patch {i + 1}",
            )
        )
    return cases


def _compare_saddle(expected, got, case):
    msg = close_message(expected[0], got[0], 1e-7, 1e-9, "(x, y)")
    if msg and got[0].shape == (2,) and np.allclose(got[0][::-1], expected[0], rtol=1e-7, atol=1e-9):
        return msg + "; (row, column) swapped: x is the column offset, y the row offset"
    return msg


SHEET.add(
    Question(
        id="saddle_point",
        exercise=EXERCISE,
        points=2,
        signature="saddle_point(patch) -> (x, y), patch (2h+1, 2h+1), x column and y row offset from its centre",
        reference=saddle_reference,
        generate=_saddle_cases,
        compare=_compare_saddle,
        lecture="08",
        hint="fit a x^2 + b x y + c y^2 + d x + e y + g by least squares, then solve grad = 0",
    )
)

SHEET.add(
    choice_question(
        "mc_circle_bias",
        EXERCISE,
        1,
        answer=2,
        n_choices=4,
        lecture="08",
        hint="what is the image of a circle on a plane parallel to the image plane?",
    )
)
SHEET.add_written(
    WrittenQuestion(
        "w_circle_vs_corner",
        EXERCISE,
        2,
        lecture="08",
        prompt="When the circle-centre bias matters compared with the corner localization error",
    )
)
