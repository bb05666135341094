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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .compare import (
    Case,
    OutputFormatError,
    _choice_format,
    compare_choice,
    compare_close,
    compare_homogeneous,
    compare_rotvec,
    normalize_output,
)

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
    "ExerciseSheet",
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


class ExerciseSheet:
    """What a question module registers through: one exercise's questions, written answers and order."""

    def __init__(self, exercise_id: str):
        self.id = exercise_id

    def add(self, question: Question) -> Question:
        """:func:`register` a question of this exercise."""
        if question.exercise != self.id:
            raise ValueError(f"question {question.id!r} belongs to {question.exercise!r}, not to {self.id!r}")
        return register(question)

    def add_written(self, question: WrittenQuestion) -> WrittenQuestion:
        """:func:`register_written` a written-answer question of this exercise."""
        if question.exercise != self.id:
            raise ValueError(f"question {question.id!r} belongs to {question.exercise!r}, not to {self.id!r}")
        return register_written(question)

    def set_order(self, question_ids) -> None:
        """:func:`set_order` of this exercise."""
        set_order(self.id, question_ids)


def register_exercise(exercise_id: str, title: str) -> ExerciseSheet:
    """Declare an exercise; returns the :class:`ExerciseSheet` its questions are added through."""
    EXERCISES[exercise_id] = Exercise(exercise_id, title, ())
    return ExerciseSheet(exercise_id)


def register(question: Question) -> Question:
    """Add a question to the registry.

    Ids are unique across all exercises, and an id is the name of the function
    the student defines, so that the exercise, ``check`` and the grades CSV
    all say the same word.
    """
    if not (isinstance(question.id, str) and question.id.isidentifier()):
        raise ValueError(
            f"question id {question.id!r} must be the name of the function the student writes (a Python identifier)"
        )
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
        raise ValueError(
            f"set_order({exercise_id!r}) must list exactly the questions {sorted(ex.questions)}, got {sorted(ids)}"
        )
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
        isinstance(q, dict) and q.get("id") in RENAMED_IDS for q in questions
    ):
        return record
    out = dict(record)
    out["questions"] = [
        dict(q, id=RENAMED_IDS[q["id"]]) if isinstance(q, dict) and q.get("id") in RENAMED_IDS else q for q in questions
    ]
    return out


def get_question(question_id: str) -> Question:
    """Look up a question (an old id is accepted: :data:`RENAMED_IDS`), with the valid ids in the error."""
    if not isinstance(question_id, str):
        raise ValueError(f"question_id must be a string such as 'skew', got {type(question_id).__name__}")
    try:
        return QUESTIONS[canonical_id(question_id)]
    except KeyError:
        raise ValueError(f"question_id must be one of {sorted(QUESTIONS)}, got {question_id!r}") from None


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


def choice_question(
    id: str,
    exercise: str,
    points: float,
    answer,
    n_choices: int,
    *,
    lecture: str = "",
    hint: str = "",
    several: bool = False,
) -> Question:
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
        id=id,
        exercise=exercise,
        points=points,
        signature=f"{id}() -> " + ("list of choice numbers" if several else "choice number"),
        reference=reference,
        generate=lambda rng, hidden: [Case((), "your choice")],
        compare=compare_choice(n_choices, hint),
        lecture=lecture,
        public_compare=_choice_format(n_choices, several),
    )
