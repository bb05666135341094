"""The question registry: what each exercise asks for, and how an answer is judged.

Every graded question of the exercise notebooks (``exercises/``) is one
:class:`Question`: an id, which is the name of the function the student
defines (``check("undistort_newton", undistort_newton)``; ``Question.function``
is the id, by construction), its points, a reference implementation (a camcourse function, or a small one
written here when the exercise's signature differs from the library's), a
generator of inputs from a seed, a comparator with its tolerances, and the
modules the answer may not use.

The same registry serves both consumers:

* :func:`camcourse.grading.check` (instant feedback) draws the *public* cases
  with a fixed seed and runs them in the student's kernel;
* ``camcourse grade`` (:mod:`camcourse.grading.batch`) draws *hidden* cases from
  a fresh seed in the grader's process, ships only the inputs to the sandboxed
  kernel, and compares the returned outputs with the reference here, outside
  the student's reach.

Comparators return ``None`` when an output is accepted, or a sentence saying
what is wrong with it (wrong shape, transposed, wrong sign, how far off and
where), which both the instant checks and the feedback files show verbatim.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "Case",
    "Question",
    "WrittenQuestion",
    "WRITTEN",
    "register_written",
    "set_order",
    "points_by_lecture",
    "written_for",
    "choice_question",
    "compare_choice",
    "Exercise",
    "QUESTIONS",
    "EXERCISES",
    "register",
    "register_exercise",
    "get_question",
    "questions_for",
    "OutputFormatError",
    "normalize_output",
    "compare_close",
    "compare_rotvec",
    "compare_homogeneous",
    "library_reference",
    "DEFAULT_FORBIDDEN",
    "ROTATION_FORBIDDEN",
    "PUBLIC_SEED",
    "RENAMED_IDS",
    "canonical_id",
    "migrate_record",
]

#: Seed of the public cases: the same every time a student runs ``check``.
PUBLIC_SEED = 20210322

#: Modules no answer may import: the library that holds the reference answers,
#: and OpenCV, which has a ready-made function for most questions.
#: ``camcourse.grading`` itself (for ``check``) is allowed.
DEFAULT_FORBIDDEN = ("camcourse", "cv2")
#: Rotation answers additionally may not lean on SciPy's rotation class.
ROTATION_FORBIDDEN = DEFAULT_FORBIDDEN + ("scipy.spatial.transform",)


@dataclass(frozen=True)
class Case:
    """One input to a student's function.

    ``args`` are passed positionally: Python floats/ints/str or float arrays.
    ``label`` names the case in feedback ("angle pi about (1, 2, 3)/sqrt(14)").
    """

    args: tuple
    label: str


@dataclass(frozen=True)
class Question:
    """One graded question (see the module docstring)."""

    id: str
    exercise: str
    points: float
    signature: str
    reference: Callable[..., Any]
    generate: Callable[[np.random.Generator, bool], list]
    compare: Callable[[tuple, tuple, Case], str | None]
    n_outputs: int = 1
    output_names: tuple = ("result",)
    forbidden: tuple = DEFAULT_FORBIDDEN
    hint: str = ""
    #: The lecture notebook the question belongs to ("01" ... "11"), for the course map.
    lecture: str = ""
    #: What the instant ``check`` uses instead of ``compare`` (``None``: ``compare``). Multiple-choice
    #: questions set it to a format check, so that ``check`` cannot be used to try the choices.
    public_compare: Callable[[tuple, tuple, Case], str | None] | None = None

    @property
    def function(self) -> str:
        """The name of the function the student defines: the question's id (see :func:`register`)."""
        return self.id

    def cases(self, hidden: bool, seed: int | None = None) -> list:
        """Public cases (fixed seed) or hidden cases (``seed`` required)."""
        rng = np.random.default_rng(PUBLIC_SEED if not hidden else seed)
        return list(self.generate(rng, hidden))

    def expected(self, case: Case) -> tuple:
        """Reference outputs for a case, as a tuple of float arrays."""
        return normalize_output(self.reference(*case.args), self.n_outputs, self.output_names)


@dataclass(frozen=True)
class Exercise:
    """An exercise notebook: its id (also the notebook's file stem) and title."""

    id: str
    title: str
    questions: tuple = field(default_factory=tuple)


@dataclass(frozen=True)
class WrittenQuestion:
    """A written answer read by a TA, not by the grader.

    In the notebook it is the markdown cell whose metadata is
    ``{"camcourse": {"written": id, "points": points}}``; the batch grader
    collects those cells for the TA. The instructor source holds a model
    answer there, which ``camcourse release`` replaces by a placeholder.
    """

    id: str
    exercise: str
    points: float
    prompt: str
    lecture: str = ""


#: Question ids of earlier releases that differed from the function the student writes, and
#: their ids now. An old notebook's ``check("gamma", ...)`` still works (with a note), and a
#: TA's grader state keeps its points: records are read with the ids of today
#: (:func:`migrate_record`), so no score is lost or shown twice in the CSV.
RENAMED_IDS = {
    "hyperfocal": "hyperfocal_distance",
    "undistort": "undistort_newton",
    "gamma": "gamma_correct",
    "pixel_noise": "simulate_pixel",
    "demosaic": "demosaic_bilinear",
    "circle_bias": "circle_centre_bias",
}

QUESTIONS: dict[str, Question] = {}
EXERCISES: dict[str, Exercise] = {}
WRITTEN: dict[str, WrittenQuestion] = {}


def register_exercise(exercise_id: str, title: str) -> None:
    """Declare an exercise; its questions are added by :func:`register`."""
    EXERCISES[exercise_id] = Exercise(exercise_id, title, ())


def register(question: Question) -> Question:
    """Add a question to the registry.

    Ids are unique across all exercises, and an id is the name of the function
    the student defines, so that the exercise, ``check`` and the grades CSV
    all say the same word.
    """
    if not (isinstance(question.id, str) and question.id.isidentifier()):
        raise ValueError(f"question id {question.id!r} must be the name of the function the student writes "
                         "(a Python identifier)")
    if question.id in RENAMED_IDS:
        raise ValueError(f"question id {question.id!r} is an old id (of {RENAMED_IDS[question.id]!r})")
    if question.id in QUESTIONS:
        raise ValueError(f"question id {question.id!r} is registered twice")
    if question.exercise not in EXERCISES:
        raise ValueError(f"question {question.id!r} names unknown exercise {question.exercise!r}")
    QUESTIONS[question.id] = question
    ex = EXERCISES[question.exercise]
    EXERCISES[question.exercise] = Exercise(ex.id, ex.title, ex.questions + (question.id,))
    return question


def set_order(exercise_id: str, question_ids) -> None:
    """Put an exercise's questions in notebook order (the order of feedback and grade columns)."""
    ex = EXERCISES[exercise_id]
    ids = tuple(question_ids)
    if sorted(ids) != sorted(ex.questions):
        raise ValueError(f"set_order({exercise_id!r}) must list exactly the questions {sorted(ex.questions)}, "
                         f"got {sorted(ids)}")
    EXERCISES[exercise_id] = Exercise(ex.id, ex.title, ids)


def register_written(question: WrittenQuestion) -> WrittenQuestion:
    """Add a written-answer question (ids start with ``w_`` and are unique)."""
    if question.id in WRITTEN or question.id in QUESTIONS:
        raise ValueError(f"question id {question.id!r} is registered twice")
    if not question.id.startswith("w_"):
        raise ValueError(f"written question ids start with 'w_', got {question.id!r}")
    if question.exercise not in EXERCISES:
        raise ValueError(f"question {question.id!r} names unknown exercise {question.exercise!r}")
    WRITTEN[question.id] = question
    return question


def written_for(exercise_id: str) -> list:
    """The written-answer questions of one exercise, in notebook order."""
    return [w for w in WRITTEN.values() if w.exercise == exercise_id]


def points_by_lecture() -> dict:
    """``{lecture: (n_auto, n_written, points)}`` over every exercise, lectures in order.

    The schedule a course map prints: how many automatically graded and
    written questions each lecture notebook has, and their points.

    Examples
    --------
    >>> table = points_by_lecture()
    >>> sorted(table)[:3]
    ['01', '02', '03']
    >>> n_auto, n_written, points = table["04"]
    >>> n_auto >= 3 and points >= 6
    True
    """
    table: dict = {}
    for q in QUESTIONS.values():
        a, w, p = table.get(q.lecture, (0, 0, 0.0))
        table[q.lecture] = (a + 1, w, p + q.points)
    for q in WRITTEN.values():
        a, w, p = table.get(q.lecture, (0, 0, 0.0))
        table[q.lecture] = (a, w + 1, p + q.points)
    return dict(sorted(table.items()))


def canonical_id(question_id: str) -> str:
    """Today's id of a question: an old id (:data:`RENAMED_IDS`) mapped, any other returned as it is.

    Examples
    --------
    >>> canonical_id("gamma"), canonical_id("skew")
    ('gamma_correct', 'skew')
    """
    return RENAMED_IDS.get(question_id, question_id)


def migrate_record(record: dict) -> dict:
    """A grade record (the grader's state) with the question ids of today; other fields untouched.

    Records are signed as they were written; they are migrated after the
    signature has been checked, when read, and never rewritten.
    """
    questions = record.get("questions")
    if not isinstance(questions, list) or not any(
            isinstance(q, dict) and q.get("id") in RENAMED_IDS for q in questions):
        return record
    out = dict(record)
    out["questions"] = [dict(q, id=RENAMED_IDS[q["id"]]) if isinstance(q, dict) and q.get("id") in RENAMED_IDS
                        else q for q in questions]
    return out


def get_question(question_id: str) -> Question:
    """Look up a question (an old id is accepted: :data:`RENAMED_IDS`), with the valid ids in the error."""
    if not isinstance(question_id, str):
        raise ValueError(f"question_id must be a string such as 'skew', got {type(question_id).__name__}")
    try:
        return QUESTIONS[canonical_id(question_id)]
    except KeyError:
        raise ValueError(
            f"question_id must be one of {sorted(QUESTIONS)}, got {question_id!r}"
        ) from None


def questions_for(exercise_id: str) -> list:
    """The questions of one exercise, in notebook order."""
    return [QUESTIONS[q] for q in EXERCISES[exercise_id].questions]


def library_reference(module: str, name: str) -> Callable:
    """A lazy reference to ``camcourse.<module>.<name>``: the function is looked up when first called.

    Resolving late means the registry imports even if one library module is
    broken, and only the questions that use it fail.
    """

    def call(*args, **kwargs):
        return getattr(importlib.import_module(f"camcourse.{module}"), name)(*args, **kwargs)

    call.__name__ = f"camcourse.{module}.{name}"
    call.__qualname__ = call.__name__
    return call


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
        raise OutputFormatError(
            f"{what} must be a number or an array of numbers, got {type(value).__name__}"
        ) from None
    return arr


def normalize_output(value, n_outputs: int = 1, names: Sequence[str] = ("result",)) -> tuple:
    """Turn a function's return value into a tuple of ``n_outputs`` float arrays."""
    if n_outputs == 1:
        return (_as_float(value, "the returned value"),)
    if not isinstance(value, (tuple, list)) or len(value) != n_outputs:
        got = (f"a {type(value).__name__} of length {len(value)}"
               if isinstance(value, (tuple, list)) else f"a single {type(value).__name__}")
        raise OutputFormatError(
            f"must return {n_outputs} values ({', '.join(names)}) as a tuple, got {got}"
        )
    return tuple(_as_float(v, f"returned value {name!r}") for v, name in zip(value, names))


# ---------------------------------------------------------------------------
# Comparators
# ---------------------------------------------------------------------------

def _shape(a) -> str:
    return "(" + ", ".join(str(s) for s in a.shape) + (",)" if a.ndim == 1 else ")")


def _fmt(x) -> str:
    return np.array2string(np.asarray(x, dtype=float), precision=6, suppress_small=False,
                           max_line_width=100, threshold=12)


def close_message(exp: np.ndarray, got: np.ndarray, rtol: float, atol, name: str) -> str | None:
    """Compare one output; ``None`` if accepted, otherwise a specific explanation."""
    if got.shape != exp.shape:
        if got.size == exp.size and got.ndim >= 1 and got.reshape(exp.shape).shape == exp.shape \
                and np.allclose(got.reshape(exp.shape), exp, rtol=rtol, atol=atol):
            return (f"{name} has the right numbers but the wrong shape: expected {_shape(exp)}, "
                    f"got {_shape(got)} (reshape it)")
        if exp.ndim == 2 and got.shape == exp.T.shape and np.allclose(got.T, exp, rtol=rtol, atol=atol):
            return f"{name} is transposed: expected shape {_shape(exp)}, got {_shape(got)}"
        return f"{name} has the wrong shape: expected {_shape(exp)}, got {_shape(got)}"
    bad_nan = ~np.isfinite(got) & np.isfinite(exp)
    if np.any(bad_nan):
        idx = tuple(int(i) for i in np.argwhere(bad_nan)[0])
        kind = "NaN" if np.isnan(got[idx]) else "inf"
        return (f"{name} contains {kind} where a finite value is expected (first at index {idx}; "
                f"expected {exp[idx]:.6g}): a division by zero at this input?")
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
    return (f"{name} is off by up to {float(err[idx]):.3g}{where} "
            f"(expected {float(exp[idx]):.10g}, got {float(got[idx]):.10g}); "
            f"{n_bad} of {ok.size} entries outside the tolerance ({tol})")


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
            return ("the rotation vector contains NaN or inf: near angle 0 or pi, s = |rho| is "
                    "(almost) zero and dividing by it breaks down; treat those cases separately")
        theta_g, theta_e = float(np.linalg.norm(g)), float(np.linalg.norm(exp))
        if theta_g > np.pi * (1 + 1e-9):
            return (f"|r| = {theta_g:.6g} is larger than pi: the angle must be in [0, pi] "
                    "(use arctan2(s, c) with s >= 0)")
        err = float(np.max(np.abs(_rodrigues(g) - _rodrigues(exp))))
        if err <= atol:
            return None
        if np.max(np.abs(_rodrigues(-g) - _rodrigues(exp))) <= atol:
            if theta_e > np.pi - 0.01:
                return ("wrong sign near pi: your vector is the negative of the right one "
                        f"(angle {theta_e:.9f}, just below pi, so r and -r are different "
                        "rotations); the R + I column method loses the sign of the axis, "
                        "take it from rho unless s is really tiny")
            return ("your vector is the negative of the right one: the axis direction "
                    "follows rho = (a32, a13, a21) of A = (R - R^T)/2, check its signs")
        return (f"the rotation is wrong: expected r = {_fmt(exp)} (angle {theta_e:.6g}), "
                f"got {_fmt(g)} (angle {theta_g:.6g}); the rotation matrices differ by up to {err:.3g}")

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
        return (f"{name} is not parallel to the expected vector: after scaling both to unit norm "
                f"they differ by up to {err:.3g} (is it the right singular vector of the "
                "smallest singular value?)")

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


def choice_question(id: str, exercise: str, points: float, answer, n_choices: int, *,
                    lecture: str = "", hint: str = "", several: bool = False) -> Question:
    """A multiple-choice question answered by a function ``id()`` returning the choice number(s).

    ``answer`` is the right choice (an int) or, with ``several=True``, the set of
    right choices (the student returns a list, e.g. ``[1, 3]``, and must name
    exactly that set). The instant ``check`` only verifies the format; the
    choice itself is judged by the grader. ``hint`` is shown with a wrong
    choice at grading time (name the misconception, not the answer).
    """
    right = np.array(sorted(answer) if several else [answer], dtype=float)

    def reference():
        return right

    return Question(
        id=id, exercise=exercise, points=points,
        signature=f"{id}() -> " + ("list of choice numbers" if several else "choice number"),
        reference=reference, generate=lambda rng, hidden: [Case((), "your choice")],
        compare=compare_choice(n_choices, hint), lecture=lecture,
        public_compare=_choice_format(n_choices, several),
    )
