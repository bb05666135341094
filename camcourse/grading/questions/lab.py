"""Exercise 07, the calibration lab (§3, Zhang's method): intrinsics from homographies of a plane.

Each view of a planar target gives a homography ``H = lambda K [r1, r2, t']``;
orthonormality of ``r1, r2`` gives two linear equations in the symmetric
``B = K^-T K^-1`` per view, so two views fix a skew-free ``K`` (four unknowns)
and one view cannot. The reference is written here step by step; the tests
check it against the true ``K`` of synthetic views and against
:func:`camcourse.calibration.calibrate_views`. Calibrating real detected
corners with the library is the written part of the lab (a TA reads it).
"""

from __future__ import annotations

import numpy as np

from ..compare import Case, close_message
from ..registry import Question, WrittenQuestion, choice_question, register_exercise
from .targets import plane_homography

EXERCISE = "07-calibration-lab"
SHEET = register_exercise(EXERCISE, "Calibration lab: intrinsics from several views of a plane")


def zhang_reference(Hs):
    """(pi, s) of a skew-free K from V >= 2 homographies (V, 3, 3), Zhang's closed form."""
    Hs = np.asarray(Hs, dtype=float)
    Hs = Hs / np.linalg.norm(Hs, axis=(1, 2), keepdims=True)
    h1, h2 = Hs[:, :, 0], Hs[:, :, 1]

    def v(p, q):  # coefficients of p^T B q in b = (B11, B22, B13, B23, B33), B12 = 0
        return np.column_stack(
            [
                p[:, 0] * q[:, 0],
                p[:, 1] * q[:, 1],
                p[:, 0] * q[:, 2] + p[:, 2] * q[:, 0],
                p[:, 1] * q[:, 2] + p[:, 2] * q[:, 1],
                p[:, 2] * q[:, 2],
            ]
        )

    V = np.vstack([v(h1, h2), v(h1, h1) - v(h2, h2), np.zeros((1, 5))])  # the zero row: two views give 4 rows
    b = np.linalg.svd(V, full_matrices=False)[2][-1]
    b = b if b[0] > 0 else -b
    B11, B22, B13, B23, B33 = b
    pi = np.array([-B13 / B11, -B23 / B22])
    lam = B33 - B13**2 / B11 - B23**2 / B22
    s = np.sqrt(np.abs(lam) / np.array([B11, B22]))
    return pi, s


def _zhang_cases(rng, hidden):
    cases = []
    for i, v in enumerate([2, 3, 5] + ([2, 4, 8, 12] if hidden else [])):
        Hs = []
        K = None
        for _ in range(v):
            H, K_v = plane_homography(rng, tilt=1.0)
            K = K_v if K is None else K
            H = K @ np.linalg.solve(K_v, H)  # the same camera in every view
            Hs.append(H * float(rng.choice([-1, 1]) * np.exp(rng.uniform(-4, 4))))
        cases.append(Case((np.array(Hs),), f"{v} views, homographies of arbitrary scale and sign"))
    return cases


def _compare_zhang(expected, got, case):
    msg = None
    for e, g, name in zip(expected, got, ("pi", "s")):
        msg = msg or close_message(e, g, 1e-6, 1e-6, name)
    if msg and got[1].shape == (2,) and np.allclose(got[1], expected[1] ** 2, rtol=1e-4):
        msg += "; s came out squared: B holds 1 / s^2"
    if msg and got[0].shape == (2,) and np.allclose(got[0], expected[0][::-1], rtol=1e-6):
        msg += "; pi1 and pi2 swapped"
    return msg


SHEET.add(
    Question(
        id="zhang_intrinsics",
        exercise=EXERCISE,
        points=3,
        signature="zhang_intrinsics(Hs) -> (pi, s), Hs (V, 3, 3) homographies of V >= 2 views, pi (2,), s (2,)",
        reference=zhang_reference,
        generate=_zhang_cases,
        compare=_compare_zhang,
        lecture="09",
        n_outputs=2,
        output_names=("pi", "s"),
        hint="use the COLUMNS h1, h2 of each H: h1^T B h2 = 0 and h1^T B h1 = h2^T B h2",
    )
)

SHEET.add(
    choice_question(
        "mc_planar_one_view",
        EXERCISE,
        1,
        answer=1,
        n_choices=4,
        lecture="09",
        hint="look at the columns of Q that multiply w3 when every point has w3 = 0",
    )
)
SHEET.add(
    choice_question(
        "mc_zhang_views",
        EXERCISE,
        1,
        answer=2,
        n_choices=4,
        lecture="09",
        hint="count unknowns of a skew-free K and equations per view",
    )
)
SHEET.add_written(
    WrittenQuestion(
        "w_lab",
        EXERCISE,
        3,
        lecture="09",
        prompt="Calibrate the lab's detected corners with calibrate_views and report s, pi with error bars",
    )
)

SHEET.set_order(["mc_planar_one_view", "mc_zhang_views", "zhang_intrinsics"])
