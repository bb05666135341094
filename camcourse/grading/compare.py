"""How an answer is judged: a case, the normalization of outputs, and the comparators.

A comparator takes the expected outputs, the student's outputs and the case,
and returns ``None`` when the answer is accepted, or a sentence saying what is
wrong (wrong shape, transposed, wrong sign, how far off and where), which
both the instant checks and the feedback files show verbatim. Rotation
vectors are compared as the rotations they represent (App. B), homogeneous
vectors up to scale (§2.2, App. C). A leaf of the grading package; the
:mod:`.registry` re-exports these names.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Case",
    "OutputFormatError",
    "normalize_output",
    "close_message",
    "compare_close",
    "compare_rotvec",
    "compare_homogeneous",
    "compare_choice",
]


@dataclass(frozen=True)
class Case:
    """One input to a student's function.

    ``args`` are passed positionally: Python floats/ints/str or float arrays.
    ``label`` names the case in feedback ("angle pi about (1, 2, 3)/sqrt(14)").
    """

    args: tuple
    label: str


# ---------------------------------------------------------------------------
# Output normalization
# ---------------------------------------------------------------------------


class OutputFormatError(ValueError):
    """The student's function returned something that is not the documented kind."""


def _as_float(value, what: str) -> np.ndarray:
    if value is None:
        raise OutputFormatError(f"{what} is None: did the function forget to `return` it?")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise OutputFormatError(f"{what} must be a number or an array of numbers, got {type(value).__name__}") from None
    return arr


def normalize_output(value, n_outputs: int = 1, names: Sequence[str] = ("result",)) -> tuple:
    """Turn a function's return value into a tuple of ``n_outputs`` float arrays."""
    if n_outputs == 1:
        return (_as_float(value, "the returned value"),)
    if not isinstance(value, (tuple, list)) or len(value) != n_outputs:
        got = (
            f"a {type(value).__name__} of length {len(value)}"
            if isinstance(value, (tuple, list))
            else f"a single {type(value).__name__}"
        )
        raise OutputFormatError(f"must return {n_outputs} values ({', '.join(names)}) as a tuple, got {got}")
    return tuple(_as_float(v, f"returned value {name!r}") for v, name in zip(value, names))


# ---------------------------------------------------------------------------
# Comparators
# ---------------------------------------------------------------------------


def _shape(a) -> str:
    return "(" + ", ".join(str(s) for s in a.shape) + (",)" if a.ndim == 1 else ")")


def _fmt(x) -> str:
    return np.array2string(
        np.asarray(x, dtype=float), precision=6, suppress_small=False, max_line_width=100, threshold=12
    )


def close_message(exp: np.ndarray, got: np.ndarray, rtol: float, atol, name: str) -> str | None:
    """Compare one output; ``None`` if accepted, otherwise a specific explanation."""
    if got.shape != exp.shape:
        if (
            got.size == exp.size
            and got.ndim >= 1
            and got.reshape(exp.shape).shape == exp.shape
            and np.allclose(got.reshape(exp.shape), exp, rtol=rtol, atol=atol)
        ):
            return (
                f"{name} has the right numbers but the wrong shape: expected {_shape(exp)}, "
                f"got {_shape(got)} (reshape it)"
            )
        if exp.ndim == 2 and got.shape == exp.T.shape and np.allclose(got.T, exp, rtol=rtol, atol=atol):
            return f"{name} is transposed: expected shape {_shape(exp)}, got {_shape(got)}"
        return f"{name} has the wrong shape: expected {_shape(exp)}, got {_shape(got)}"
    bad_nan = ~np.isfinite(got) & np.isfinite(exp)
    if np.any(bad_nan):
        idx = tuple(int(i) for i in np.argwhere(bad_nan)[0])
        kind = "NaN" if np.isnan(got[idx]) else "inf"
        return (
            f"{name} contains {kind} where a finite value is expected (first at index {idx}; "
            f"expected {exp[idx]:.6g}): a division by zero at this input?"
        )
    ok = np.isclose(got, exp, rtol=rtol, atol=atol)
    if np.all(ok):
        return None
    if exp.ndim == 2 and exp.shape[0] == exp.shape[1] and np.allclose(got.T, exp, rtol=rtol, atol=atol):
        return f"{name} is the transpose of the expected matrix"
    if np.any(np.abs(exp) > atol) and np.allclose(-got, exp, rtol=rtol, atol=atol):
        return f"{name} has the wrong sign (it is the negative of the expected value)"
    finite = np.isfinite(exp) & np.isfinite(got)
    err = np.where(finite, np.abs(got - exp), np.where(got == exp, 0.0, np.inf))
    idx = tuple(int(i) for i in np.unravel_index(int(np.argmax(err)), err.shape)) if err.ndim else ()
    where = f" at index {idx}" if idx else ""
    n_bad = int(np.count_nonzero(~ok))
    tol = f"rtol={rtol:g}, atol={np.max(atol):g}"
    if ok.size == 1:
        return f"{name} is {float(got[idx]):.10g}, expected {float(exp[idx]):.10g} ({tol})"
    return (
        f"{name} is off by up to {float(err[idx]):.3g}{where} "
        f"(expected {float(exp[idx]):.10g}, got {float(got[idx]):.10g}); "
        f"{n_bad} of {ok.size} entries outside the tolerance ({tol})"
    )


def compare_close(rtol: float = 1e-7, atol: float = 1e-9, names: Sequence[str] = ("result",)):
    """Entry-wise comparator with ``numpy.isclose`` semantics (inf must match inf)."""

    def compare(expected: tuple, got: tuple, case: Case):
        for exp, g, name in zip(expected, got, names):
            msg = close_message(exp, g, rtol, atol, name)
            if msg:
                return msg
        return None

    return compare


def _rodrigues(r: np.ndarray) -> np.ndarray:
    # The grader's own copy, so judging a rotation never depends on student code
    # or on the library module under test.
    theta = float(np.linalg.norm(r))
    if theta < 1e-300:
        return np.eye(3)
    u = r / theta
    ux = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.cos(theta) * np.eye(3) + (1 - np.cos(theta)) * np.outer(u, u) + np.sin(theta) * ux


def compare_rotvec(atol: float = 1e-6):
    """Rotation vectors compared as the rotations they represent.

    ``r`` and ``-r`` of norm pi are the same rotation and both pass; the vector
    must lie in the closed ball ``|r| <= pi``.
    """

    def compare(expected: tuple, got: tuple, case: Case):
        exp, g = expected[0], got[0]
        if g.shape != (3,):
            return f"the rotation vector must have shape (3,), got {_shape(g)}"
        if not np.all(np.isfinite(g)):
            return (
                "the rotation vector contains NaN or inf: near angle 0 or pi, s = |rho| is "
                "(almost) zero and dividing by it breaks down; treat those cases separately"
            )
        theta_g, theta_e = float(np.linalg.norm(g)), float(np.linalg.norm(exp))
        if theta_g > np.pi * (1 + 1e-9):
            return (
                f"|r| = {theta_g:.6g} is larger than pi: the angle must be in [0, pi] (use arctan2(s, c) with s >= 0)"
            )
        err = float(np.max(np.abs(_rodrigues(g) - _rodrigues(exp))))
        if err <= atol:
            return None
        if np.max(np.abs(_rodrigues(-g) - _rodrigues(exp))) <= atol:
            if theta_e > np.pi - 0.01:
                return (
                    "wrong sign near pi: your vector is the negative of the right one "
                    f"(angle {theta_e:.9f}, just below pi, so r and -r are different "
                    "rotations); the R + I column method loses the sign of the axis, "
                    "take it from rho unless s is really tiny"
                )
            return (
                "your vector is the negative of the right one: the axis direction "
                "follows rho = (a32, a13, a21) of A = (R - R^T)/2, check its signs"
            )
        return (
            f"the rotation is wrong: expected r = {_fmt(exp)} (angle {theta_e:.6g}), "
            f"got {_fmt(g)} (angle {theta_g:.6g}); the rotation matrices differ by up to {err:.3g}"
        )

    return compare


def compare_homogeneous(atol: float = 1e-6, name: str = "q"):
    """Vectors defined up to a non-zero scale (and sign): compared after normalization."""

    def compare(expected: tuple, got: tuple, case: Case):
        exp, g = expected[0].ravel(), got[0]
        if g.shape != expected[0].shape:
            return f"{name} has the wrong shape: expected {_shape(expected[0])}, got {_shape(g)}"
        g = g.ravel()
        if not np.all(np.isfinite(g)):
            return f"{name} contains NaN or inf"
        ng = float(np.linalg.norm(g))
        if ng < 1e-12:
            return f"{name} is (numerically) zero: the trivial solution of Q q = 0 is not wanted"
        e = exp / np.linalg.norm(exp)
        g = g / ng
        g = g * np.sign(np.dot(g, e) or 1.0)
        err = float(np.max(np.abs(g - e)))
        if err <= atol:
            return None
        return (
            f"{name} is not parallel to the expected vector: after scaling both to unit norm "
            f"they differ by up to {err:.3g} (is it the right singular vector of the "
            "smallest singular value?)"
        )

    return compare


# ---------------------------------------------------------------------------
# Multiple-choice questions
# ---------------------------------------------------------------------------


def _choices_of(got: np.ndarray, n_choices: int):
    """The set of choice numbers in an answer, or a sentence saying why it is not one."""
    g = np.atleast_1d(got).ravel()
    if g.size == 0:
        return "no choice given: return the number of your choice (1, 2, ...)"
    if not np.all(np.isfinite(g)) or not np.all(g == np.round(g)):
        return f"choices are whole numbers 1 to {n_choices}, got {_fmt(got)}"
    bad = [int(c) for c in g if not 1 <= c <= n_choices]
    if bad:
        return f"there is no choice {bad[0]}: the choices are numbered 1 to {n_choices}"
    if len(set(g.tolist())) != g.size:
        return "a choice is given twice"
    return set(int(c) for c in g)


def compare_choice(n_choices: int, hint: str = ""):
    """Comparator of a multiple-choice answer: the set of chosen numbers must be the right set."""

    def compare(expected: tuple, got: tuple, case: Case):
        chosen = _choices_of(got[0], n_choices)
        if isinstance(chosen, str):
            return chosen
        right = set(int(c) for c in np.atleast_1d(expected[0]).ravel())
        if chosen == right:
            return None
        many = "; more than one choice is right" if len(right) > 1 else ""
        return f"not the right choice{many}" + (f" ({hint})" if hint else "")

    return compare


def _choice_format(n_choices: int, several: bool):
    def compare(expected: tuple, got: tuple, case: Case):
        chosen = _choices_of(got[0], n_choices)
        if isinstance(chosen, str):
            return chosen
        if not several and len(chosen) != 1:
            return "exactly one choice is right: return one number"
        return None

    return compare
