"""Instant feedback for exercise notebooks: ``check("rodrigues", rodrigues)``.

The public checks run the student's function on a handful of fixed inputs
(the registry's public cases, edge cases among them), compare with the
reference, and explain the first failure specifically: which input, what was
wrong (shape, transposition, sign, NaN, size of the error). They run in the
student's own kernel and are only a guide: the grade comes from hidden checks
on fresh inputs that ``camcourse grade`` runs outside the notebook.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np

from .registry import OutputFormatError, canonical_id, get_question, normalize_output

__all__ = ["check", "run_checks", "CheckResult"]

HIDDEN_NOTE = (
    "These were the public checks only: at grading time hidden checks run your function on "
    "other inputs (edge cases included), so passing here does not guarantee full marks."
)


@dataclass
class CheckResult:
    """Outcome of the public checks of one question.

    What :func:`run_checks` returns and :func:`check` prints. The questions
    exercise the notes part by part (§1.1, App. B and Table 1, §2 eq. (1)-(3),
    §2.2 and App. C, App. A; see :mod:`camcourse.grading`).

    Parameters
    ----------
    question_id : str
        The registry id of the question, e.g. ``"rodrigues"``.
    passed : int
        Number of public cases the function passed.
    total : int
        Number of public cases run.
    failures : list of (str, str)
        ``(case label, explanation)`` for every failing case, in the order run.
    seconds : float
        Wall time of the checks.

    Attributes
    ----------
    ok : bool
        True when at least one case ran and all passed.

    Examples
    --------
    >>> res = CheckResult("f_number", passed=3, total=4, failures=[("f = 50, a = 0", "wrong sign")])
    >>> res.ok
    False
    >>> print(res.message().splitlines()[0])
    ✗ f_number: 3 of 4 public checks passed.
    >>> CheckResult("f_number", passed=4, total=4).ok
    True
    """

    question_id: str
    passed: int
    total: int
    failures: list = field(default_factory=list)  # (case label, message)
    seconds: float = 0.0
    format_only: bool = False  # multiple choice: only the form was checked

    @property
    def ok(self) -> bool:
        return self.total > 0 and self.passed == self.total

    def message(self) -> str:
        """The text ``check`` prints."""
        q = self.question_id
        if self.ok and self.format_only:
            return (
                f"\u2713 {q}: the answer has the right form. Whether it is the right choice is "
                "graded only when you hand in."
            )
        if self.ok:
            head = f"\u2713 {q}: all {self.total} public checks passed."
        else:
            head = f"\u2717 {q}: {self.passed} of {self.total} public checks passed."
        lines = [head]
        for label, msg in self.failures[:3]:
            lines.append(f"  - input: {label}\n    {msg}")
        if len(self.failures) > 3:
            lines.append(f"  ... and {len(self.failures) - 3} more failing input(s).")
        lines.append(HIDDEN_NOTE)
        return "\n".join(lines)


def _describe_args(args) -> str:
    parts = []
    for a in args:
        if isinstance(a, np.ndarray):
            parts.append(np.array2string(a, precision=4, threshold=12, max_line_width=80).replace("\n", " "))
        else:
            parts.append(repr(a))
    text = ", ".join(parts)
    return text if len(text) < 300 else text[:297] + "..."


def run_checks(question_id: str, func) -> CheckResult:
    """Run the public checks of ``question_id`` on ``func`` and return the outcome.

    :func:`check` without the printing. Each question is a formula or
    algorithm of the notes: ``"exposure_ratio"`` is the area ratio of §1.1,
    ``"rodrigues"`` Rodrigues' formula of App. B (Table 1), ``"dlt_matrix"``
    the system of App. C, and so on (:mod:`camcourse.grading` lists them).

    Parameters
    ----------
    question_id : str
        A registry id, e.g. ``"rodrigues"``; an unknown id raises ``ValueError``.
    func : callable
        The student's function, called with the question's public inputs.

    Returns
    -------
    CheckResult
        How many public cases passed, and an explanation for each failure (an
        exception raised by ``func`` counts as a failure, it is not re-raised).

    Examples
    --------
    >>> res = run_checks("exposure_ratio", lambda n_from, n_to: (n_to / n_from) ** 2)
    >>> res.ok, res.passed == res.total
    (True, True)
    >>> run_checks("exposure_ratio", lambda n_from, n_to: n_to / n_from).ok
    False
    """
    question = get_question(question_id)
    question_id = question.id  # an old id (``"gamma"``) reports under today's
    start = time.perf_counter()
    result = CheckResult(question_id, 0, 0, format_only=question.public_compare is not None)
    if not callable(func):
        result.total = 1
        result.failures.append(
            (
                "(none)",
                f"check needs the function itself as second argument, "
                f"got {type(func).__name__}: write check({question_id!r}, "
                f"{question.function})",
            )
        )
        return result
    for case in question.cases(hidden=False):
        result.total += 1
        expected = question.expected(case)
        label = f"{case.label}  [args: {_describe_args(case.args)}]"
        try:
            out = func(*copy.deepcopy(case.args))
        except NotImplementedError:
            result.failures.append(
                (label, f"{question.function} is not implemented yet (it raises NotImplementedError)")
            )
            break
        except Exception as exc:  # a student's bug: report it, do not crash the check
            result.failures.append((label, f"raised {type(exc).__name__}: {exc}"))
            continue
        try:
            got = normalize_output(out, question.n_outputs, question.output_names)
        except OutputFormatError as exc:
            result.failures.append((label, f"{question.function} {exc}"))
            continue
        compare = question.public_compare or question.compare
        msg = compare(expected, got, case)
        if msg is None:
            result.passed += 1
        else:
            if question.hint and question.public_compare is None:
                msg += f" (hint: {question.hint})"
            result.failures.append((label, msg))
    result.seconds = time.perf_counter() - start
    return result


def check(question_id: str, func) -> None:
    """Run the public checks of one question and print what passed and what did not.

    The instant feedback of the exercise notebooks, which exercise the notes
    part by part (e.g. ``"skew"``: the cross-product matrix of App. B;
    ``"f_number"``: ``n = f / a`` of §1.1). Only the public cases run here;
    hidden cases run at grading time (``camcourse grade``).

    Parameters
    ----------
    question_id : str
        The question's id, as written in the exercise notebook (e.g. ``"skew"``).
    func : callable
        Your function.

    Returns
    -------
    None
        The outcome is printed (:meth:`CheckResult.message`); use
        :func:`run_checks` to get it as a :class:`CheckResult`.

    Examples
    --------
    >>> import numpy as np
    >>> check("f_number", lambda focal_length, aperture_diameter: focal_length / aperture_diameter)
    ... # doctest: +ELLIPSIS
    ✓ f_number: all 4 public checks passed.
    These were the public checks only: ...
    """
    result = run_checks(question_id, func)
    if isinstance(question_id, str) and canonical_id(question_id) != question_id:
        print(
            f"(question {question_id!r} is now called {result.question_id!r}, the name of the function: "
            f"write check({result.question_id!r}, {result.question_id}))"
        )
    print(result.message())
