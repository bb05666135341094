"""Exercise 04, calibration (§2.2, eq. (4), App. C): the DLT system, its solution, unpacking it, the LM residual, Jacobian and step.

The DLT references are written here, step by step as in App. C, because the
library's :func:`camcourse.calibration.linear_calibration` goes from points to
a camera in one call while the exercise asks for the intermediate objects
(``Q``, ``q``, and the unpacking of ``B`` and ``a``). Residual and Jacobian use
:class:`camcourse.camera.Camera` for the model ``c(W; p)`` of eq. (3) and the
analytic :func:`camcourse.calibration.projection_jacobian`; the hidden cases
include a point very close to the camera, where the model curves so sharply
that finite differences miss the derivative by far more than the tolerance
(the exercise asks for the analytic Jacobian). The damped step is the one
:func:`camcourse.calibration.calibrate` takes (Marquardt's scaling by the
diagonal of ``J^T J``).
"""

from __future__ import annotations

import numpy as np

from ..compare import Case, _rodrigues, close_message, compare_close, compare_homogeneous
from ..registry import Question, WrittenQuestion, choice_question, library_reference, register_exercise

EXERCISE = "04-calibration"
SHEET = register_exercise(EXERCISE, "Calibration: the linear (DLT) start and the nonlinear refinement")


# --- references (App. C) --------------------------------------------------------


def dlt_matrix_reference(W, xi):
    """``Q`` (2N, 12): rows ``[w, 0, -xi1 w]`` and ``[0, w, -xi2 w]`` per point, interleaved."""
    W = np.asarray(W, dtype=float)
    xi = np.asarray(xi, dtype=float)
    w = np.hstack([W, np.ones((len(W), 1))])
    Q = np.zeros((len(W), 2, 12))
    Q[:, 0, 0:4] = w
    Q[:, 0, 8:12] = -xi[:, :1] * w
    Q[:, 1, 4:8] = w
    Q[:, 1, 8:12] = -xi[:, 1:] * w
    return Q.reshape(-1, 12)


def dlt_solve_reference(Q):
    """Unit vector ``q`` minimizing ``|Q q|``: the last right singular vector."""
    return np.linalg.svd(np.asarray(Q, dtype=float), full_matrices=False)[2][-1]


def unpack_reference(q):
    """App. C: normalize by ``|q(9:11)|``, read off pi, s, A, solve for R and t, fix det, orthogonalize."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q[8:11])
    for sign in (1.0, -1.0):
        B = sign * np.vstack([q[0:3], q[4:7], q[8:11]])
        a = sign * q[[3, 7, 11]]
        pi = B[:2] @ B[2]
        C = B[:2] @ B[:2].T
        s = np.sqrt(np.diag(C) - pi**2)
        M = np.array([[s[0], 0.0, pi[0]], [0.0, s[1], pi[1]], [0.0, 0.0, 1.0]])
        R = np.linalg.solve(M, B)
        t = np.linalg.solve(-B, a)
        if np.linalg.det(R) > 0:
            break
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt, t, pi, s


def residual_reference(p, W, xi):
    """``c(W_n; p) - xi_n`` for every point, flattened to ``[u1, v1, u2, v2, ...]`` (2N,)."""
    from camcourse.camera import Camera

    return (Camera.from_vector(p).project(W) - np.asarray(xi, dtype=float)).ravel()


def jacobian_reference(p, W, xi):
    """d residual / d p (2N, 12): the library's analytic projection Jacobian, rows as in the residual."""
    from camcourse.calibration import projection_jacobian
    from camcourse.camera import Camera

    return projection_jacobian(Camera.from_vector(p), W).reshape(-1, 12)


def lm_step_reference(J, e, lam):
    """The damped Gauss-Newton step of :func:`camcourse.calibration.calibrate`: (A + lam diag A) d = -J^T e."""
    J = np.asarray(J, dtype=float)
    A = J.T @ J
    return np.linalg.solve(A + lam * np.diag(np.diag(A)), -J.T @ np.asarray(e, dtype=float))


# --- synthetic data ---------------------------------------------------------------


def _camera(rng, rotvec=None, k=(0.0, 0.0)):
    r = rng.normal(size=3) * 0.25 if rotvec is None else np.asarray(rotvec, dtype=float)
    R = _rodrigues(r)
    t = -12.0 * R[2] + rng.normal(size=3)  # camera centre, about 12 units from the target
    pi = rng.uniform([300, 220], [340, 260])
    s = rng.uniform(700, 1000, size=2)
    return r, R, t, pi, s, np.asarray(k, dtype=float)


def _target(rng, n):
    # A non-planar cloud of target points (App. C needs them off any single plane).
    return rng.uniform([-3, -3, -2], [3, 3, 2], size=(n, 3))


def _pixels(R, t, pi, s, W, k=(0.0, 0.0)):
    X = (W - t) @ R.T
    x = X[:, :2] / X[:, 2:]
    r2 = np.sum(x**2, axis=1, keepdims=True)
    y = x * (1 + k[0] * r2 + k[1] * r2**2)
    return y * s + pi


def _true_q(R, t, pi, s):
    A = np.array([[s[0], 0.0, pi[0]], [0.0, s[1], pi[1]]])
    B = np.vstack([A @ R, R[2]])
    a = -B @ t
    return np.concatenate([B[0], [a[0]], B[1], [a[1]], B[2], [a[2]]])


# --- questions ------------------------------------------------------------------------


def _dlt_matrix_cases(rng, hidden):
    cases = [
        Case(
            (np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]), np.array([[320.0, 240.0], [10.0, -5.0]])),
            "two points, the first at the world origin",
        )
    ]
    for i in range(5 if hidden else 1):
        _, R, t, pi, s, _ = _camera(rng)
        W = _target(rng, int(rng.integers(6, 15)))
        cases.append(Case((W, _pixels(R, t, pi, s, W)), f"random target {i + 1} ({len(W)} points)"))
    return cases


def _compare_dlt_matrix(expected, got, case):
    exp, g = expected[0], got[0]
    if g.shape == exp.shape and not np.allclose(g, exp, rtol=1e-10, atol=1e-9):
        grouped = np.vstack([exp[0::2], exp[1::2]])
        if np.allclose(g, grouped, rtol=1e-10, atol=1e-9):
            return (
                "the rows are grouped (all first equations, then all second ones); "
                "stack Q_1, Q_2, ... so that rows 2n and 2n+1 belong to point n"
            )
    return close_message(exp, g, 1e-10, 1e-9, "Q")


SHEET.add(
    Question(
        id="dlt_matrix",
        exercise=EXERCISE,
        points=2,
        signature="dlt_matrix(W, xi) -> Q, W (N, 3), xi (N, 2) pixels, Q (2N, 12)",
        reference=dlt_matrix_reference,
        generate=_dlt_matrix_cases,
        compare=_compare_dlt_matrix,
        lecture="05",
    )
)


def _dlt_solve_cases(rng, hidden):
    cases = []
    for i in range(5 if hidden else 2):
        _, R, t, pi, s, _ = _camera(rng)
        W = _target(rng, int(rng.integers(8, 30)))
        noise = 0.0 if i == 0 else 0.5
        xi = _pixels(R, t, pi, s, W) + rng.normal(scale=noise, size=(len(W), 2))
        label = "exact pixels (Q has a null vector)" if noise == 0 else f"{len(W)} points, 0.5 px noise"
        cases.append(Case((dlt_matrix_reference(W, xi),), label))
    return cases


SHEET.add(
    Question(
        id="dlt_solve",
        exercise=EXERCISE,
        points=1,
        signature="dlt_solve(Q) -> q, Q (2N, 12), q (12,) with |q| = 1 minimizing |Q q|",
        reference=dlt_solve_reference,
        generate=_dlt_solve_cases,
        compare=compare_homogeneous(atol=1e-6, name="q"),
        lecture="05",
    )
)


def _unpack_cases(rng, hidden):
    cases = []
    specs = [(np.zeros(3), 1.0, "R = I, q scaled by 1"), (None, -3.7, "q with a negative scale (det R < 0 at first)")]
    if hidden:
        specs += [
            (None, 1e-3, "q scaled by 1e-3"),
            (None, -250.0, "q scaled by -250"),
            (np.array([0.0, np.pi, 0.0]), 2.0, "camera turned by pi about y"),
        ]
        specs += [(None, float(rng.choice([-1, 1]) * rng.uniform(0.1, 10)), f"random camera {i}") for i in range(4)]
    for rotvec, scale, label in specs:
        _, R, t, pi, s, _ = _camera(rng, rotvec=rotvec)
        q = scale * _true_q(R, t, pi, s)
        q = q * (1 + 1e-12 * rng.normal(size=12))  # a DLT solution is never exactly consistent
        cases.append(Case((q,), label))
    # q from noisy pixels has 11 degrees of freedom for 10 camera parameters: the R read off it
    # is visibly not orthogonal, and only the orthogonalization step makes it a rotation.
    for i in range(3 if hidden else 1):
        _, R, t, pi, s, _ = _camera(rng)
        W = _target(rng, 30)
        xi = _pixels(R, t, pi, s, W) + rng.normal(scale=1.0, size=(30, 2))
        q = dlt_solve_reference(dlt_matrix_reference(W, xi)) * float(rng.choice([-1.0, 1.0]))
        cases.append(Case((q,), f"q from 30 points with 1 px noise ({i + 1})"))
    return cases


def _compare_unpack(expected, got, case):
    msg = compare_close(rtol=1e-6, atol=1e-6, names=("R", "t", "pi", "s"))(expected, got, case)
    if msg and got[0].shape == (3, 3):
        R = got[0]
        off = float(np.max(np.abs(R @ R.T - np.eye(3))))
        if off > 1e-9:
            msg += (
                f"; your R is not a rotation (|R R^T - I| = {off:.2g}): with noisy data the "
                "R solved from B is only nearly orthogonal, replace it by U V^T of its SVD"
            )
        elif np.linalg.det(R) < 0:
            msg += "; det R < 0: flip the sign of q (of B and a) when det R comes out negative"
    return msg


SHEET.add(
    Question(
        id="unpack_dlt",
        exercise=EXERCISE,
        points=3,
        signature="unpack_dlt(q) -> (R, t, pi, s), q (12,), R (3, 3), t (3,), pi (2,), s (2,)",
        reference=unpack_reference,
        generate=_unpack_cases,
        compare=_compare_unpack,
        lecture="05",
        n_outputs=4,
        output_names=("R", "t", "pi", "s"),
    )
)


def _lm_cases(rng, hidden, *, jac):
    cases = []
    for i in range(5 if hidden else 2):
        rotvec = np.zeros(3) if i == 0 else None
        k = (0.0, 0.0) if i == 1 else (rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1))
        r, R, t, pi, s, k = _camera(rng, rotvec=rotvec, k=k)
        W = _target(rng, int(rng.integers(3, 12)))
        xi = _pixels(R, t, pi, s, W, k) + rng.normal(scale=1.0, size=(len(W), 2))
        p = np.concatenate([r, t, pi, s, k])
        # Evaluate away from the optimum too, as LM does in its first iterations.
        p_eval = p + (
            np.concatenate(
                [
                    rng.normal(scale=0.01, size=3),
                    rng.normal(scale=0.1, size=3),
                    rng.normal(scale=2, size=4),
                    rng.normal(scale=0.01, size=2),
                ]
            )
            if i >= 2
            else 0.0
        )
        if i == 0:
            p_eval[:3] = 0.0
        if jac and i >= 1:
            # A point 1e-4 in front of the (evaluated) camera centre: derivatives with respect
            # to t are 1e4 times larger there, and so steeply curved that finite differences fail.
            near = p_eval[3:6] + _rodrigues(p_eval[:3]).T @ np.array([5e-5, -2.5e-5, 1e-4])
            W = np.vstack([W, near])
            xi = np.vstack([xi, pi])
        label = ["rotation vector exactly 0", "no distortion (k = 0)"][i] if i < 2 else f"random camera {i - 1}"
        if jac and i >= 1:
            label += ", the last point 1e-4 in front of the camera"
        cases.append(Case((p_eval, W, xi), f"{label}, {len(W)} points"))
    return cases


SHEET.add(
    Question(
        id="residual",
        exercise=EXERCISE,
        points=2,
        signature="residual(p, W, xi) -> e, p (12,), W (N, 3), xi (N, 2), e (2N,) = c(W_n; p) - xi_n",
        reference=residual_reference,
        generate=lambda rng, hidden: _lm_cases(rng, hidden, jac=False),
        compare=compare_close(rtol=1e-8, atol=1e-7, names=("e",)),
        lecture="06",
    )
)


def _compare_jacobian(expected, got, case):
    exp, g = expected[0], got[0]
    # Per-column scale: columns differ by orders of magnitude (pixels per radian
    # against pixels per pixel), and finite differences are only that accurate.
    # (pixels per radian against pixels per pixel); an analytic Jacobian matches to rounding.
    atol = 1e-10 * np.max(np.abs(exp), axis=0, keepdims=True) + 1e-9 if exp.ndim == 2 else 1e-9
    msg = close_message(exp, g, 1e-8, atol, "J")
    if msg and g.shape == exp.shape:
        bad = np.where(~np.all(np.isclose(g, exp, rtol=1e-8, atol=atol), axis=0))[0]
        names = ["r1", "r2", "r3", "t1", "t2", "t3", "pi1", "pi2", "s1", "s2", "k1", "k2"]
        msg += "; wrong column(s): " + ", ".join(f"d/d{names[j]}" for j in bad)
        rel = float(np.max(np.abs(g - exp)) / np.max(np.abs(exp)))
        if rel < 1e-3:
            msg += (
                "; the error is small but above rounding: finite differences? They are not "
                "accurate enough near the camera, the question asks for the chain rule"
            )
    return msg


SHEET.add(
    Question(
        id="jacobian",
        exercise=EXERCISE,
        points=3,
        signature="jacobian(p, W, xi) -> J, J (2N, 12) = d residual / d p",
        reference=jacobian_reference,
        generate=lambda rng, hidden: _lm_cases(rng, hidden, jac=True),
        compare=_compare_jacobian,
        lecture="06",
    )
)


# --- the damped step (lecture 06) ---------------------------------------------------


def _lm_step_cases(rng, hidden):
    cases = []
    lams = [0.0, 1e-3, 10.0] + ([1e-8, 1.0, 1e4, 1e-2] if hidden else [])
    for i, lam in enumerate(lams):
        n = int(rng.integers(8, 20))
        # Columns of very different size, as a calibration's are (radians against pixels).
        J = rng.normal(size=(2 * n, 12)) * np.exp(rng.uniform(-3, 6, size=12))
        e = rng.normal(scale=3.0, size=2 * n)
        label = "lam = 0 (a Gauss-Newton step)" if lam == 0 else f"lam = {lam:g}, {2 * n} residuals"
        cases.append(Case((J, e, float(lam)), label))
    return cases


def _compare_lm_step(expected, got, case):
    msg = close_message(expected[0], got[0], 1e-7, 1e-12, "delta")
    J, e, lam = case.args
    if msg and lam > 0 and got[0].shape == expected[0].shape:
        A = J.T @ J
        plain = np.linalg.solve(A + lam * np.eye(12), -J.T @ e)
        if np.allclose(got[0], plain, rtol=1e-6):
            msg += (
                "; that is lam * I damping: this step scales the damping by the diagonal "
                "of J^T J (Marquardt), so that it does not depend on the units of each parameter"
            )
    return msg


SHEET.add(
    Question(
        id="lm_step",
        exercise=EXERCISE,
        points=2,
        signature="lm_step(J, e, lam) -> delta, J (M, 12), e (M,), delta (12,) with (A + lam diag(A)) delta = -J^T e",
        reference=lm_step_reference,
        generate=_lm_step_cases,
        compare=_compare_lm_step,
        lecture="06",
        hint="the step goes DOWNHILL: minus J^T e on the right",
    )
)


# --- the half-open ball (lecture 04, used after every LM step) ----------------------


def _canonical_rotvec_cases(rng, hidden):
    def unit(v):
        v = np.asarray(v, dtype=float)
        return v / np.linalg.norm(v)

    cases = [
        Case((np.array([0.3, -0.2, 0.5]),), "inside the ball: unchanged"),
        Case((np.pi * unit([-1.0, 2.0, 2.0]),), "|r| = pi with r1 < 0"),
        Case((np.array([0.0, -np.pi, 0.0]),), "|r| = pi about -y (r1 = 0, r2 < 0)"),
        Case((1.5 * np.pi * unit([1.0, 1.0, 0.0]),), "|r| = 1.5 pi"),
    ]
    if hidden:
        cases += [
            Case((np.zeros(3),), "r = 0"),
            Case((np.array([0.0, 0.0, -np.pi]),), "(0, 0, -pi)"),
            Case((np.array([0.0, 0.0, np.pi]),), "(0, 0, pi): already canonical"),
            Case((np.pi * unit([1.0, -3.0, 0.5]),), "|r| = pi with r1 > 0: already canonical"),
            Case((np.pi * unit([0.0, 1.0, -1.0]),), "|r| = pi with r1 = 0, r2 > 0: already canonical"),
            Case((2 * np.pi * unit([1.0, 2.0, 3.0]),), "|r| = 2 pi: no rotation"),
            Case((3 * np.pi * unit([-2.0, 1.0, 1.0]),), "|r| = 3 pi: a half turn"),
            Case(((np.pi - 1e-6) * unit([-1.0, 0.5, 0.0]),), "|r| = pi - 1e-6, r1 < 0: inside, unchanged"),
            Case(((np.pi + 1e-6) * unit([1.0, 0.5, 0.0]),), "|r| = pi + 1e-6: just outside"),
        ]
        for _ in range(4):
            v = rng.normal(size=3)
            cases.append(Case((unit(v) * float(rng.uniform(np.pi, 5 * np.pi)),), "a long random vector"))
    return cases


def _compare_canonical_rotvec(expected, got, case):
    msg = close_message(expected[0], got[0], 0.0, 1e-9, "r")
    if msg and got[0].shape == (3,) and np.allclose(-got[0], expected[0], atol=1e-9):
        msg += (
            "; r and -r of length pi are the same rotation, and the half-open ball keeps the one "
            "whose first non-zero coordinate is positive"
        )
    return msg


SHEET.add(
    Question(
        id="canonical_rotvec",
        exercise=EXERCISE,
        points=2,
        signature="canonical_rotvec(r) -> r in the half-open ball, r (3,)",
        reference=library_reference("rotation", "canonical_rotvec"),
        generate=_canonical_rotvec_cases,
        compare=_compare_canonical_rotvec,
        lecture="04",
        hint="an angle theta about u is the angle 2 pi - theta about -u; on |r| = pi pick the half sphere",
    )
)

SHEET.add(
    choice_question(
        "mc_dlt_dof",
        EXERCISE,
        1,
        answer=2,
        n_choices=4,
        lecture="05",
        hint="count: q has 12 entries up to scale, the skew-free camera 10 parameters",
    )
)
SHEET.add(
    choice_question(
        "mc_lm_stop",
        EXERCISE,
        1,
        answer=2,
        n_choices=4,
        lecture="06",
        hint="at a local minimum the gradient vanishes; is it zero where s1 = 0?",
    )
)
SHEET.add_written(
    WrittenQuestion(
        "w_local_min",
        EXERCISE,
        2,
        lecture="06",
        prompt="How to tell a genuine local minimum from a stop at a constraint or on the step-size test",
    )
)
