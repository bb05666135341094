"""The hidden checks reject plausible wrong answers, and the exercises agree with the library.

For every graded question, :data:`WRONG` lists the mistakes students make
(transposed, wrong sign, a step left out, a constant, an approximation,
(row, column) swapped, gamma for 1/gamma, H without + f, finite differences
for an analytic Jacobian, ...), each written as a small function, most of them
the instructor's solution with one thing changed. Each must fail at least one
hidden case for two different seeds, while the instructor's solution passes
every hidden case. Multiple-choice questions must reject every other choice
and every malformed answer, and their instant check must not tell which
choice is right.

The second half checks the exercises against the library they teach: the
pixel model of exercise 5 against :class:`camcourse.sensor.Sensor`, the
references written in the question modules against the library's own
functions (Hartley normalization, the ellipse-centre bias, Zhang's
intrinsics, the damped step).
"""

from __future__ import annotations

from pathlib import Path

import nbformat
import numpy as np
import pytest
from exercise_sources import source_namespace

from camcourse.grading import registry, run_checks
from camcourse.grading.registry import EXERCISES, QUESTIONS, WRITTEN, Case, normalize_output, questions_for, written_for
from camcourse.grading.release import WRITTEN_PLACEHOLDER

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ROOT / "exercises" / "source"
STUDENT = ROOT / "exercises"
SEEDS = (101, 202)


source = source_namespace


def sol(qid: str):
    q = QUESTIONS[qid]
    return source(q.exercise)[q.function]


def hidden_failures(qid: str, func, seed: int) -> list:
    """Labels of the hidden cases (of one seed) that ``func`` fails, with the first message."""
    q = QUESTIONS[qid]
    failed = []
    for case in q.cases(True, seed):
        try:
            got = normalize_output(
                func(*[a.copy() if isinstance(a, np.ndarray) else a for a in case.args]), q.n_outputs, q.output_names
            )
        except Exception as exc:  # a wrong answer may also crash: that is a failure too
            failed.append((case.label, f"raised {type(exc).__name__}: {exc}"))
            continue
        msg = q.compare(q.expected(case), got, case)
        if msg is not None:
            failed.append((case.label, msg))
    return failed


# --- the wrong answers ----------------------------------------------------------------------------------


def _hat(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rodrigues(r):
    r = np.asarray(r, dtype=float)
    th = np.linalg.norm(r)
    if th == 0:
        return np.eye(3)
    u = r / th
    return np.cos(th) * np.eye(3) + (1 - np.cos(th)) * np.outer(u, u) + np.sin(th) * _hat(u)


def _fd_jacobian(h, central=True, relative=True):
    def jac(p, W, xi):
        res = sol("residual")
        cols = []
        for j in range(12):
            step = h * max(1.0, abs(p[j])) if relative else h
            d = np.zeros(12)
            d[j] = step
            if central:
                cols.append((res(p + d, W, xi) - res(p - d, W, xi)) / (2 * step))
            else:
                cols.append((res(p + d, W, xi) - res(p, W, xi)) / step)
        return np.column_stack(cols)

    return jac


def _unpack_no_orthogonalization(q):
    q = np.asarray(q, dtype=float) / np.linalg.norm(q[8:11])
    for sign in (1.0, -1.0):
        B, a = sign * q.reshape(3, 4)[:, :3], sign * q.reshape(3, 4)[:, 3]
        pi = B[:2] @ B[2]
        s = np.sqrt(np.diag(B[:2] @ B[:2].T) - pi**2)
        R = np.linalg.solve(np.array([[s[0], 0, pi[0]], [0, s[1], pi[1]], [0, 0, 1.0]]), B)
        if np.linalg.det(R) > 0:
            return R, np.linalg.solve(-B, a), pi, s
    raise AssertionError


def _unpack_no_sign_fix(q):
    q = np.asarray(q, dtype=float) / np.linalg.norm(q[8:11])
    B, a = q.reshape(3, 4)[:, :3], q.reshape(3, 4)[:, 3]
    pi = B[:2] @ B[2]
    s = np.sqrt(np.diag(B[:2] @ B[:2].T) - pi**2)
    R = np.linalg.solve(np.array([[s[0], 0, pi[0]], [0, s[1], pi[1]], [0, 0, 1.0]]), B)
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt, np.linalg.solve(-B, a), pi, s


def _pixel(poisson=True, clip_before_noise=False, rounding=True, fixed_seed=False, two_valued=False, no_dark=False):
    def simulate(flux, t, dark, read_noise, gain, full_well, n, seed):
        rng = np.random.default_rng(0 if fixed_seed else seed)
        lam = (flux + (0.0 if no_dark else dark)) * t
        if two_valued:
            # Deterministic values with the model's mean and variance (the hole of the old check).
            mean, var, _, _ = QUESTIONS["simulate_pixel"].reference(flux, t, dark, read_noise, gain, full_well, n, seed)
            return np.rint(mean + np.sqrt(var) * np.where(np.arange(n) % 2 == 0, 1.0, -1.0))
        e = rng.poisson(lam, size=n).astype(float) if poisson else rng.normal(lam, np.sqrt(lam), size=n)
        if clip_before_noise:
            e = np.minimum(e, full_well)
        e = e + rng.normal(0.0, read_noise, size=n)
        dn = gain * e if clip_before_noise else np.minimum(gain * e, gain * full_well)
        return np.maximum(np.rint(dn), 0.0) if rounding else dn

    return simulate


def _pixel_global():
    def simulate(flux, t, dark, read_noise, gain, full_well, n, seed):
        e = np.random.poisson((flux + dark) * t, size=n) + np.random.normal(0.0, read_noise, size=n)
        return np.maximum(np.rint(np.minimum(gain * e, gain * full_well)), 0.0)

    return simulate


def _homography_unnormalized(ab, xi):
    w = np.column_stack([ab, np.ones(len(ab))])
    Q = np.zeros((2 * len(ab), 9))
    Q[0::2, 0:3], Q[0::2, 6:9] = w, -xi[:, :1] * w
    Q[1::2, 3:6], Q[1::2, 6:9] = w, -xi[:, 1:] * w
    return np.linalg.svd(Q)[2][-1].reshape(3, 3)


def _bias_wrong_conic(H, radius):
    C = H @ np.diag([1.0, 1.0, -(radius**2)]) @ H.T  # transforms a conic like a dual conic
    return -np.linalg.solve(C[:2, :2], C[:2, 2]) - H[:2, 2] / H[2, 2]


def _bias_not_dehomogenized(H, radius):
    Hinv = np.linalg.inv(H)
    C = Hinv.T @ np.diag([1.0, 1.0, -(radius**2)]) @ Hinv
    return -np.linalg.solve(C[:2, :2], C[:2, 2]) - H[:2, 2]


def _saddle_no_cross_term(patch):
    h = patch.shape[0] // 2
    y, x = np.mgrid[-h : h + 1, -h : h + 1]
    x, y = x.ravel().astype(float), y.ravel().astype(float)
    a, c, d, e, _ = np.linalg.lstsq(np.column_stack([x * x, y * y, x, y, np.ones_like(x)]), patch.ravel(), rcond=None)[
        0
    ]
    return np.array([-d / (2 * a), -e / (2 * c)])


def _zhang_rows_of_H(Hs):
    return sol("zhang_intrinsics")(np.transpose(np.asarray(Hs), (0, 2, 1)))


def _zhang_s_squared(Hs):
    pi, s = sol("zhang_intrinsics")(Hs)
    return pi, s**2


def _canonical_always_flip(r):
    r = np.asarray(r, dtype=float)
    th = np.linalg.norm(r)
    if th < np.pi - 1e-9:
        return r
    u = r / th
    th = th % (2 * np.pi)
    if th > np.pi + 1e-9:
        th, u = 2 * np.pi - th, -u
    return -th * u if abs(th - np.pi) <= 1e-9 else th * u


def _canonical_no_axis_flip(r):
    r = np.asarray(r, dtype=float)
    th = np.linalg.norm(r)
    if th <= np.pi:
        return r
    u = r / th
    th = th % (2 * np.pi)
    return (2 * np.pi - th) * u if th > np.pi else th * u  # the angle wrapped, the axis not flipped


def _mosaic_column_major(rgb, pattern):
    return sol("bayer_mosaic")(rgb, pattern[0] + pattern[2] + pattern[1] + pattern[3])


def _masked(raw, pattern):
    out = np.zeros(raw.shape + (3,))
    for k, colour in enumerate(pattern):
        i, j = divmod(k, 2)
        out[i::2, j::2, "RGB".index(colour)] = raw[i::2, j::2]
    return out


def _gamma_exponent_gamma(v, gamma, v_max):
    v = np.clip(np.asarray(v, dtype=float), 0, v_max)
    return v_max * (v / v_max) ** gamma


def _dof_approx_H(f, n, s, c):
    H = f * f / (n * c)
    near = s * H / (H + s)
    far = s * H / (H - s) if s < H else np.inf
    return near, far


WRONG = {
    "f_number": {"a / f": lambda f, a: a / f, "f * a": lambda f, a: f * a, "constant 4": lambda f, a: 4.0},
    "exposure_ratio": {
        "ratio of f-numbers, not areas": lambda a, b: b / a,
        "inverted": lambda a, b: (a / b) ** 2,
        "stops, not a ratio": lambda a, b: 2 * np.log2(b / a),
    },
    "circle_of_confusion": {
        "no abs (negative in front)": lambda f, n, s, d: (f / n) * (1 - (1 / (1 / f - 1 / s)) / (1 / (1 / f - 1 / d))),
        "aperture f*n": lambda f, n, s, d: sol("circle_of_confusion")(f, 1 / n, s, d),
        "far-object approximation f^2/(n s) |d-s|/d": lambda f, n, s, d: f * f / (n * s) * abs(d - s) / d,
    },
    "depth_of_field": {
        "H without + f": _dof_approx_H,
        "near and far swapped": lambda *a: sol("depth_of_field")(*a)[::-1],
    },
    "hyperfocal_distance": {
        "H without + f": lambda f, n, c: f * f / (n * c),
        "H = f^2 / (n c) - f": lambda f, n, c: f * f / (n * c) - f,
        "H = f / (n c)": lambda f, n, c: f / (n * c),
    },
    "airy_diameter": {
        "radius 1.22 lambda n": lambda n, lam: 1.22 * lam * n,
        "wavelength taken as nm": lambda n, lam: 2.44 * lam * 1e-6 * n,
        "1.22 lambda / n": lambda n, lam: 1.22 * lam / n,
    },
    "skew": {"transposed": lambda v: _hat(v).T, "I + [v]x": lambda v: np.eye(3) + _hat(v)},
    "rodrigues": {
        "transposed": lambda r: _rodrigues(r).T,
        "minus sin": lambda r: _rodrigues(-np.asarray(r)),
        "no (1 - cos) u u^T": lambda r: (
            _rodrigues(r) - (1 - np.cos(np.linalg.norm(r))) * (np.outer(r, r) / max(np.linalg.norm(r), 1e-300) ** 2)
        ),
    },
    "rotvec_from_matrix": {
        "arccos without the sign": lambda R: (
            np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)) * np.array([1.0, 0.0, 0.0])
        ),
        "negated": lambda R: -sol("rotvec_from_matrix")(R),
        "from R^T": lambda R: sol("rotvec_from_matrix")(R.T),
    },
    "project": {
        "(W + t)": lambda W, R, t, pi, s, k: sol("project")(W, R, -t, pi, s, k),
        "R^T": lambda W, R, t, pi, s, k: sol("project")(W, R.T, t, pi, s, k),
        "no distortion": lambda W, R, t, pi, s, k: sol("project")(W, R, t, pi, s, np.zeros(2)),
        "(row, col) swapped": lambda W, R, t, pi, s, k: sol("project")(W, R, t, pi, s, k)[:, ::-1],
    },
    "opencv_tvec": {
        "the camera centre": lambda R, t: np.asarray(t, dtype=float),
        "-R^T t": lambda R, t: -R.T @ t,
        "+R t": lambda R, t: R @ t,
    },
    "distort": {
        "k1 r + k2 r^2 (radius, not squared)": lambda x, k: (
            x * (1 + k[0] * np.linalg.norm(x, axis=1)[:, None] + k[1] * np.linalg.norm(x, axis=1)[:, None] ** 2)
        ),
        "divides": lambda x, k: x / (1 + k[0] * np.sum(x**2, 1)[:, None] + k[1] * np.sum(x**2, 1)[:, None] ** 2),
    },
    "undistort_newton": {
        "one fixed-point step": lambda y, k: (
            y / (1 + k[0] * np.sum(y**2, 1)[:, None] + k[1] * np.sum(y**2, 1)[:, None] ** 2)
        ),
        "distort instead": lambda y, k: sol("distort")(y, k),
        "first-order inverse y (1 - k1 r^2)": lambda y, k: y * (1 - k[0] * np.sum(y**2, 1)[:, None]),
    },
    "fold_radius": {
        "root of 1 + k1 r^2 (collapse, not fold)": lambda k1, k2: 1 / np.sqrt(-k1) if k1 < 0 else np.inf,
        "ignores k2": lambda k1, k2: 1 / np.sqrt(-3 * k1) if k1 < 0 else np.inf,
        "returns r^2": lambda k1, k2: sol("fold_radius")(k1, k2) ** 2,
        "constant 1": lambda k1, k2: 1.0,
    },
    "to_canonical": {
        "divide then subtract": lambda xi, pi, s, k: sol("undistort_newton")(xi / s - pi, k),
        "no undistortion": lambda xi, pi, s, k: (xi - pi) / s,
        "distorts": lambda xi, pi, s, k: sol("distort")((xi - pi) / s, k),
        "(row, col) swapped": lambda xi, pi, s, k: sol("to_canonical")(xi[:, ::-1], pi, s, k),
    },
    "dlt_matrix": {
        "rows grouped": lambda W, xi: np.vstack([sol("dlt_matrix")(W, xi)[0::2], sol("dlt_matrix")(W, xi)[1::2]]),
        "+xi instead of -xi": lambda W, xi: np.abs(sol("dlt_matrix")(W, xi)),
        "transposed": lambda W, xi: sol("dlt_matrix")(W, xi).T,
    },
    "dlt_solve": {
        "largest singular value": lambda Q: np.linalg.svd(Q)[2][0],
        "left singular vector": lambda Q: np.linalg.svd(Q)[0][:12, -1],
        "eigenvector of Q^T Q, first": lambda Q: np.linalg.eigh(Q.T @ Q)[1][:, -1],
    },
    "unpack_dlt": {
        "no SVD orthogonalization": _unpack_no_orthogonalization,
        "no det R sign fix": _unpack_no_sign_fix,
        "R transposed": lambda q: (sol("unpack_dlt")(q)[0].T,) + tuple(sol("unpack_dlt")(q)[1:]),
        "t = -R t (the translation, not the centre)": lambda q: (
            sol("unpack_dlt")(q)[0],
            -sol("unpack_dlt")(q)[0] @ sol("unpack_dlt")(q)[1],
            sol("unpack_dlt")(q)[2],
            sol("unpack_dlt")(q)[3],
        ),
    },
    "residual": {
        "measurement minus model": lambda p, W, xi: -sol("residual")(p, W, xi),
        "grouped u then v": lambda p, W, xi: sol("residual")(p, W, xi).reshape(-1, 2).T.ravel(),
        "squared": lambda p, W, xi: sol("residual")(p, W, xi) ** 2,
    },
    "jacobian": {
        "central differences, h = 1e-6 |p|": _fd_jacobian(1e-6),
        "central differences, h = 1e-7": _fd_jacobian(1e-7, relative=False),
        "central differences, h = 1e-5 |p|": _fd_jacobian(1e-5),
        "forward differences, h = 1e-8": _fd_jacobian(1e-8, central=False, relative=False),
        "wrong sign": lambda p, W, xi: -sol("jacobian")(p, W, xi),
        "no distortion in d/dt": lambda p, W, xi: sol("jacobian")(np.r_[p[:10], 0.0, 0.0], W, xi),
    },
    "lm_step": {
        "lam * I (Levenberg)": lambda J, e, lam: np.linalg.solve(J.T @ J + lam * np.eye(12), -J.T @ e),
        "uphill (+J^T e)": lambda J, e, lam: -sol("lm_step")(J, e, lam),
        "no damping": lambda J, e, lam: sol("lm_step")(J, e, 0.0),
        "gradient step": lambda J, e, lam: -J.T @ e / (1 + lam),
    },
    "canonical_rotvec": {
        "-r at |r| = pi always": _canonical_always_flip,
        "angle wrapped, axis not flipped": _canonical_no_axis_flip,
        "unchanged": lambda r: np.asarray(r, dtype=float),
    },
    "gamma_correct": {
        "gamma instead of 1/gamma": _gamma_exponent_gamma,
        "no clipping": lambda v, g, vm: vm * (np.asarray(v) / vm) ** (1 / g),
        "not scaled by v_max": lambda v, g, vm: np.clip(v, 0, vm) ** (1 / g),
    },
    "simulate_pixel": {
        "Gaussian shot noise": _pixel(poisson=False),
        "clips electrons before the read noise": _pixel(clip_before_noise=True),
        "no rounding": _pixel(rounding=False),
        "two-valued array with the model's moments": _pixel(two_valued=True),
        "no dark current": _pixel(no_dark=True),
        "ignores the seed (fixed seed 0)": _pixel(fixed_seed=True),
        "global np.random state, not the seed": _pixel_global(),
    },
    "ptc_gain": {
        "mean against variance (1/K)": lambda m, v: (np.polyfit(v, m, 1)[0], 1.0),
        "line through the origin": lambda m, v: (m @ v / (m @ m), 0.0),
        "average of var/mean": lambda m, v: (np.mean(v / m), 0.0),
        "read noise in DN": lambda m, v: (np.polyfit(m, v, 1)[0], np.sqrt(np.polyfit(m, v, 1)[1])),
    },
    "exposure_for_snr": {
        "no read noise": lambda snr, F, D, r: snr**2 * (F + D) / F**2,
        "dark current as signal": lambda snr, F, D, r: sol("exposure_for_snr")(snr, F + D, 0.0, r),
        "SNR not squared": lambda snr, F, D, r: snr * (F + D) / F**2,
        "the other root": lambda snr, F, D, r: abs(
            (snr**2 * (F + D) - np.sqrt((snr**2 * (F + D)) ** 2 + 4 * F**2 * snr**2 * r**2)) / (2 * F**2)
        ),
    },
    "bayer_mosaic": {
        "pattern read column by column": _mosaic_column_major,
        "B, G, R channel order": lambda rgb, p: sol("bayer_mosaic")(rgb[..., ::-1], p),
        "grey average": lambda rgb, p: rgb.mean(axis=2),
    },
    "demosaic_bilinear": {
        "missing samples left at zero": lambda raw, p: (
            sol("bayer_mosaic")(np.ones(raw.shape + (3,)), p)[..., None] * 0 + _masked(raw, p)
        ),
        "channels first": lambda raw, p: np.moveaxis(sol("demosaic_bilinear")(raw, p), 2, 0),
        "pattern transposed": lambda raw, p: sol("demosaic_bilinear")(raw, p[0] + p[2] + p[1] + p[3]),
    },
    "homography": {
        "no normalization": _homography_unnormalized,
        "transposed": lambda ab, xi: sol("homography")(ab, xi).T,
        "inverse (image to plane)": lambda ab, xi: np.linalg.inv(sol("homography")(ab, xi)),
    },
    "circle_centre_bias": {
        "H C H^T": _bias_wrong_conic,
        "not dehomogenized": _bias_not_dehomogenized,
        "projected minus ellipse": lambda H, r: -sol("circle_centre_bias")(H, r),
        "zero (no bias)": lambda H, r: np.zeros(2),
    },
    "saddle_point": {
        "(row, col) swapped": lambda p: sol("saddle_point")(p)[::-1],
        "no cross term": _saddle_no_cross_term,
        "the brightest pixel": lambda p: (
            np.array(np.unravel_index(np.argmax(p), p.shape)[::-1], float) - p.shape[0] // 2
        ),
    },
    "zhang_intrinsics": {
        "rows of H instead of columns": _zhang_rows_of_H,
        "s squared": _zhang_s_squared,
        "pi swapped": lambda Hs: (sol("zhang_intrinsics")(Hs)[0][::-1], sol("zhang_intrinsics")(Hs)[1]),
    },
}

CHOICE_QUESTIONS = sorted(q.id for q in QUESTIONS.values() if q.public_compare is not None)
FUNCTION_QUESTIONS = sorted(set(QUESTIONS) - set(CHOICE_QUESTIONS))


def test_every_function_question_has_wrong_answers():
    assert set(WRONG) == set(FUNCTION_QUESTIONS)
    assert all(len(w) >= 2 for w in WRONG.values())


@pytest.mark.parametrize("qid, name", [(q, n) for q in sorted(WRONG) for n in WRONG[q]])
def test_hidden_checks_reject_wrong_answer(qid, name):
    func = WRONG[qid][name]
    for seed in SEEDS:
        assert hidden_failures(qid, func, seed), f"{qid}: '{name}' passes every hidden case of seed {seed}"


@pytest.mark.parametrize("qid", FUNCTION_QUESTIONS)
def test_reference_solution_passes_every_hidden_case(qid):
    for seed in SEEDS:
        assert hidden_failures(qid, sol(qid), seed) == [], qid


@pytest.mark.parametrize("qid", CHOICE_QUESTIONS)
def test_choice_questions_reject_every_other_choice(qid):
    q = QUESTIONS[qid]
    right = int(q.reference()[0])
    n_choices = 5 if qid == "mc_diffraction" else 4
    case = q.cases(True, 0)[0]
    assert q.compare(q.expected(case), (np.array(float(right)),), case) is None
    for wrong in [c for c in range(1, n_choices + 1) if c != right] + [0, n_choices + 1]:
        assert q.compare(q.expected(case), (np.array(float(wrong)),), case), (qid, wrong)
    assert "whole numbers" in q.compare(q.expected(case), (np.array(right + 0.5),), case)
    assert q.compare(q.expected(case), (np.array([right, right % n_choices + 1.0]),), case)
    # The instant check accepts any well-formed choice: it must not reveal the right one.
    for choice in range(1, n_choices + 1):
        res = run_checks(qid, lambda c=choice: c)
        assert res.ok and "graded only when you hand in" in res.message()
    assert not run_checks(qid, lambda: n_choices + 1).ok


def test_messages_name_the_usual_mistake():
    def first(qid, func):
        return " ".join(m for _, m in hidden_failures(qid, func, SEEDS[0]))

    assert "adds f" in first("hyperfocal_distance", WRONG["hyperfocal_distance"]["H without + f"])
    assert "1 / gamma" in first("gamma_correct", _gamma_exponent_gamma)
    assert "(row, column) swapped" in first("saddle_point", WRONG["saddle_point"]["(row, col) swapped"])
    assert "ROW by row" in first("bayer_mosaic", _mosaic_column_major)
    assert "not a rotation" in first("unpack_dlt", _unpack_no_orthogonalization)
    assert "finite differences" in first("jacobian", _fd_jacobian(1e-6))
    assert "Marquardt" in first("lm_step", WRONG["lm_step"]["lam * I (Levenberg)"])
    assert "no noise left" in first("simulate_pixel", _pixel(clip_before_noise=True))
    assert "Poisson" in first("simulate_pixel", _pixel(poisson=False))
    assert "whole numbers" in first("simulate_pixel", _pixel(rounding=False))
    assert "different seeds gave exactly the same values" in first("simulate_pixel", _pixel(fixed_seed=True))
    assert "same seed gave different values" in first("simulate_pixel", _pixel_global())
    assert "DERIVATIVE" in first("fold_radius", WRONG["fold_radius"]["root of 1 + k1 r^2 (collapse, not fold)"])
    assert "1 / K" in first("ptc_gain", WRONG["ptc_gain"]["mean against variance (1/K)"])
    assert "intercept" in first("ptc_gain", WRONG["ptc_gain"]["line through the origin"])
    assert "read noise is missing" in first("exposure_for_snr", WRONG["exposure_for_snr"]["no read noise"])
    assert "first non-zero coordinate" in first("canonical_rotvec", _canonical_always_flip)
    assert "Normalize" in first("homography", _homography_unnormalized)


def test_finite_differences_fail_only_near_the_camera():
    """The Jacobian's hidden checks reject differences because of the near point, not by luck."""
    q = QUESTIONS["jacobian"]
    fd = _fd_jacobian(1e-6)
    for case in q.cases(True, SEEDS[0]):
        p, W, xi = case.args
        got = normalize_output(fd(p, W, xi))
        msg = q.compare(q.expected(case), got, case)
        if "in front of the camera" in case.label:
            assert msg is not None, case.label
            # Away from that point the differences are as good as the tolerance of the old check.
            far = (fd(p, W[:-1], xi[:-1]), q.expected(Case((p, W[:-1], xi[:-1]), ""))[0])
            assert np.max(np.abs(far[0] - far[1])) < 1e-4 * np.max(np.abs(far[1]))


# --- the course's structure -------------------------------------------------------------------------------


def test_every_lecture_has_graded_questions():
    points: dict = {}
    for q in QUESTIONS.values():
        points[q.lecture] = points.get(q.lecture, 0) + q.points
    for w in WRITTEN.values():
        points[w.lecture] = points.get(w.lecture, 0) + w.points
    assert sorted(points) == [f"{i:02d}" for i in range(1, 12)], sorted(points)
    assert len(QUESTIONS) >= 30
    # In proportion to the lectures: the broadest (01, focus, aperture and diffraction) carries at
    # most about twice the points of the narrowest.
    assert max(points.values()) <= 2.5 * min(points.values()), points


def test_written_answers_are_marked_and_released_blank():
    assert len(WRITTEN) >= 4
    for exercise in EXERCISES:
        src = nbformat.read(SOURCES / f"{exercise}.ipynb", as_version=4)
        stu = nbformat.read(STUDENT / f"{exercise}.ipynb", as_version=4)
        marks = lambda nb: {
            c.metadata["camcourse"]["written"]: (c.metadata["camcourse"]["points"], c.source)
            for c in nb.cells
            if c.cell_type == "markdown" and "written" in c.metadata.get("camcourse", {})
        }
        wanted = {w.id: w.points for w in written_for(exercise)}
        assert {k: v[0] for k, v in marks(src).items()} == wanted, exercise
        assert {k: v[0] for k, v in marks(stu).items()} == wanted, exercise
        assert all(v[1] == WRITTEN_PLACEHOLDER for v in marks(stu).values())
        assert all("Model answer" in v[1] for v in marks(src).values())


def test_every_question_is_in_its_notebook_with_its_points():
    for exercise in EXERCISES:
        text = "\n".join(c.source for c in nbformat.read(SOURCES / f"{exercise}.ipynb", as_version=4).cells)
        headers = [line for line in text.splitlines() if line.startswith("## ")]
        for q in questions_for(exercise):
            assert f'check("{q.id}", {q.function})' in text, q.id
            if q.public_compare is None:
                header = next(h for h in headers if f"`{q.function}`" in h)
                assert f"({q.points:g} point" in header, (q.id, header)


# --- one pixel model: the exercise against the library ------------------------------------------------


def _sensor(read_noise, gain, full_well, dark):
    from camcourse.sensor import Sensor

    return Sensor(
        quantum_efficiency=1.0,
        fill_factor=1.0,
        full_well=full_well,
        dark_current=dark,
        read_noise=read_noise,
        gain=gain,
        iso=100,
        base_iso=100,
        bits=16,
        black_level=0.0,
    )


PIXEL_CASES = [
    (1000.0, 0.1, 50.0, 5.0, 0.5, 20000.0),
    (2.0, 1.0, 0.5, 0.0, 1.0, 20000.0),
    (0.5, 1.0, 0.2, 0.3, 1.0, 20000.0),
    (1e6, 1.0, 10.0, 3.0, 2.0, 5000.0),
    (0.0, 1.0, 0.0, 2.5, 1.5, 1000.0),
    (980.0, 1.0, 0.0, 4.0, 1.0, 1000.0),
    (3000.0, 0.5, 20.0, 8.0, 2.5, 20000.0),
]


@pytest.mark.parametrize("flux, t, dark, r, gain, fw", PIXEL_CASES)
def test_library_sensor_passes_the_exercise_pixel_check(flux, t, dark, r, gain, fw):
    """Frames from ``Sensor.capture`` are samples of the exercise's model, saturation included."""
    q = QUESTIONS["simulate_pixel"]
    n = 20000
    frame = _sensor(r, gain, fw, dark).capture(flux, t, rng=7, shape=(n,)).astype(float)
    case = Case((flux, t, dark, r, gain, fw, n, 7), "library")
    assert q.compare(q.expected(case), (frame,), case) is None


@pytest.mark.parametrize("flux, t, dark, r, gain, fw", PIXEL_CASES)
def test_exercise_pixel_and_library_draw_the_same_distribution(flux, t, dark, r, gain, fw):
    from scipy.stats import ks_2samp

    n = 20000
    ours = sol("simulate_pixel")(flux, t, dark, r, gain, fw, n, 3)
    lib = _sensor(r, gain, fw, dark).capture(flux, t, rng=4, shape=(n,)).astype(float)
    if np.all(ours == ours[0]):
        assert np.all(lib == ours[0])  # saturated: both read gain * full_well, no noise
        assert ours[0] == gain * fw
    else:
        assert ks_2samp(ours, lib).pvalue > 1e-4


def test_exercise_pixel_moments_match_the_library_theory():
    """Where the library's moment formula is exact enough (read noise of several DN), they agree."""
    q = QUESTIONS["simulate_pixel"]
    for flux, t, dark, r, gain, fw in [
        (1000.0, 0.1, 50.0, 5.0, 0.5, 20000.0),
        (3000.0, 0.5, 20.0, 8.0, 2.5, 20000.0),
        (1e6, 1.0, 10.0, 3.0, 2.0, 5000.0),
        (980.0, 1.0, 0.0, 4.0, 1.0, 1000.0),
    ]:
        mean, var, _, _ = q.reference(flux, t, dark, r, gain, fw, 1, 0)
        s = _sensor(r, gain, fw, dark)
        assert mean == pytest.approx(float(s.expected(flux, t)), rel=1e-3, abs=1e-3)
        assert var == pytest.approx(float(s.variance(flux, t)), rel=2e-2, abs=1e-3)


def test_saturated_pixel_has_no_noise_in_both():
    ours = sol("simulate_pixel")(1e6, 1.0, 10.0, 3.0, 2.0, 5000.0, 1000, 0)
    lib = _sensor(3.0, 2.0, 5000.0, 10.0).capture(1e6, 1.0, rng=0, shape=(1000,))
    assert ours.var() == 0 and float(lib.var()) == 0 and ours[0] == float(lib[0]) == 10000.0


# --- the other references against the library -----------------------------------------------------------


def test_homography_normalization_is_the_library_one():
    from camcourse.calibration import hartley_normalization
    from camcourse.grading.questions import targets

    P = np.random.default_rng(1).uniform(0, 600, size=(20, 2))
    ours, T = targets._normalize(P)
    theirs, T2 = hartley_normalization(P)
    assert np.allclose(ours, theirs) and np.allclose(T, T2)


def test_homography_reference_recovers_the_true_h():
    from camcourse.grading.questions import targets

    rng = np.random.default_rng(3)
    H, _ = targets.plane_homography(rng)
    ab = rng.uniform(-4, 4, size=(15, 2))
    est = targets.homography_reference(ab, targets._map(H, ab))
    assert np.allclose(est * np.sign(est[2, 2]), H / np.linalg.norm(H) * np.sign(H[2, 2]), atol=1e-10)


def test_circle_bias_reference_matches_the_library():
    from camcourse.camera import Camera
    from camcourse.features import ellipse_centre_bias
    from camcourse.grading.questions import targets

    cam = Camera(rotvec=[0.5, -0.3, 0.1], t=[1.0, -2.0, -12.0], pi=[320.0, 240.0], s=[800.0, 780.0])
    centre, normal, radius = np.array([0.5, 0.3, 0.0]), np.array([0.0, 0.0, 1.0]), 0.6
    # The homography of the plane z = 0, with plane coordinates centred on the circle.
    R, K = cam.R, cam.K
    H = K @ np.column_stack([R[:, 0], R[:, 1], R @ (centre - cam.t)])
    ours = targets.circle_bias_reference(H, radius)
    theirs = ellipse_centre_bias(cam, centre, normal, radius)
    assert np.linalg.norm(theirs) > 0.05
    assert np.allclose(ours, theirs, atol=1e-9)


def test_zhang_reference_recovers_the_camera_and_needs_two_views():
    from camcourse.grading.questions import lab, targets

    rng = np.random.default_rng(5)
    Hs, K = [], None
    for _ in range(3):
        H, K_v = targets.plane_homography(rng)
        K = K_v if K is None else K
        Hs.append(-2.5 * K @ np.linalg.solve(K_v, H))
    pi, s = lab.zhang_reference(np.array(Hs))
    assert np.allclose(pi, K[:2, 2], atol=1e-6) and np.allclose(s, np.diag(K)[:2], rtol=1e-9)
    pi2, s2 = lab.zhang_reference(np.array(Hs[:2]))
    assert np.allclose(pi2, K[:2, 2], atol=1e-6)


def test_lm_step_is_the_library_step():
    from camcourse.calibration import _DenseNormal

    rng = np.random.default_rng(2)
    J = rng.normal(size=(30, 12)) * np.exp(rng.uniform(-3, 3, size=12))
    e = rng.normal(size=30)
    A = J.T @ J
    ours = QUESTIONS["lm_step"].reference(J, e, 0.3)
    theirs = _DenseNormal(A).solve_damped(0.3, np.diag(A), -J.T @ e)
    assert np.allclose(ours, theirs, rtol=1e-9)


def test_jacobian_reference_matches_finite_differences_away_from_the_camera():
    q = QUESTIONS["jacobian"]
    case = q.cases(True, 9)[3]
    p, W, xi = case.args
    W, xi = W[:-1], xi[:-1]
    J = q.reference(p, W, xi)
    res = QUESTIONS["residual"].reference
    for j in range(12):
        h = 1e-6 * max(1.0, abs(p[j]))
        d = np.zeros(12)
        d[j] = h
        col = (res(p + d, W, xi) - res(p - d, W, xi)) / (2 * h)
        assert np.allclose(J[:, j], col, rtol=1e-5, atol=1e-5 * np.abs(J[:, j]).max() + 1e-7), j


def test_registry_order_is_the_notebook_order():
    """Feedback and grade columns list the questions in the order the notebook asks them."""
    import re

    for exercise in EXERCISES:
        code = "\n".join(
            c.source for c in nbformat.read(SOURCES / f"{exercise}.ipynb", as_version=4).cells if c.cell_type == "code"
        )
        assert re.findall(r'check\("(\w+)"', code) == list(EXERCISES[exercise].questions), exercise
    with pytest.raises(ValueError, match="must list exactly"):
        registry.set_order("02-rotations", ["skew", "rodrigues"])
