"""Judging one question: the kernel's outputs on the hidden inputs against the reference's.

A question scores ``points * credit / total`` over its hidden inputs, where
degenerate inputs (zero angle, the identity) count only in proportion to the
ordinary ones passed, and an answer that is the same whatever the input
scores zero. Nothing here runs student code: the outputs were read back from
the sandbox (:mod:`.sandbox`) and the expected values computed beforehand in
the grader's process.
"""

from __future__ import annotations

import numpy as np

from .grades import QuestionGrade
from .registry import OutputFormatError, normalize_output

__all__ = ["is_degenerate", "judge_question", "expected_outputs"]


def is_degenerate(expected: tuple) -> bool:
    """A case whose right answer is trivial: every output all zeros, all ones or the identity (1e-6).

    Examples
    --------
    >>> import numpy as np
    >>> is_degenerate((np.eye(3),)), is_degenerate((np.zeros(3),)), is_degenerate((np.arange(3.0),))
    (True, True, False)
    """
    for e in expected:
        e = np.asarray(e, dtype=float)
        trivial = [np.zeros_like(e), np.ones_like(e)]
        if e.ndim == 2 and e.shape[0] == e.shape[1]:
            trivial.append(np.eye(e.shape[0]))
        if not any(e.shape == t.shape and np.allclose(e, t, rtol=0, atol=1e-6, equal_nan=False) for t in trivial):
            return False
    return True


def _same_output(outputs: list) -> bool:
    first = outputs[0]
    return all(
        len(o) == len(first)
        and all(a.shape == b.shape and np.array_equal(a, b, equal_nan=True) for a, b in zip(o, first))
        for o in outputs[1:]
    )


def _status_failure(question, status: str, clean) -> str:
    """What the feedback says about an input on which the student's function did not return normally."""
    if status.startswith("NotImplementedError"):
        return "not implemented (raises NotImplementedError)"
    if status.startswith("TypeError: format: "):
        return f"`{question.function}` " + clean(status[len("TypeError: format: ") :])
    return f"raised {clean(status)}"


def _check_cases(question, cases, expected, run, clean) -> tuple:
    """Each hidden input judged: ``(failures, passed, outputs)``.

    ``(label, why)`` per failed input, ``(index, degenerate)`` per passed one,
    and the well-formed outputs by input index.
    """
    failures = []
    passed = []
    outputs = {}
    for i, (case, status) in enumerate(zip(cases, run.statuses)):
        if isinstance(expected[i], Exception):
            failures.append((case.label, "the grader could not compute the reference for this input"))
            continue
        if status != "ok":
            failures.append((case.label, _status_failure(question, status, clean)))
            continue
        try:
            got = normalize_output(
                run.outputs[i] if question.n_outputs > 1 else run.outputs[i][0],
                question.n_outputs,
                question.output_names,
            )
        except (OutputFormatError, KeyError) as exc:
            failures.append((case.label, clean(str(exc))))
            continue
        outputs[i] = got
        msg = question.compare(expected[i], got, case)
        if msg is None:
            passed.append((i, is_degenerate(expected[i])))
        else:
            failures.append((case.label, clean(msg)))
    return failures, passed, outputs


def judge_question(question, cases, expected, run, static_reasons, clean) -> QuestionGrade:
    """The grade of one question from the kernel's run (``None``: no answer) and the expected outputs.

    ``static_reasons`` (from the static check) zero the question whatever ran;
    ``clean`` redacts any text that came from the kernel.
    """
    g = QuestionGrade(question.id, float(question.points), total=len(cases))
    if static_reasons:
        g.reasons = ["scored zero because the notebook " + r for r in static_reasons]
        return g
    if run is None or run.statuses is None:
        problem = None if run is None else run.problem
        if problem == "missing" or problem is None:
            problem = (
                f"the function `{question.function}` is not defined when the notebook has run "
                "(renamed, or its cell failed?)"
            )
        g.reasons = [clean(problem)]
        return g
    failures, passed, outputs = _check_cases(question, cases, expected, run, clean)
    degenerate = [i for i, e in enumerate(expected) if not isinstance(e, Exception) and is_degenerate(e)]
    n_ordinary = len(cases) - len(degenerate)
    p_ordinary = sum(1 for _, d in passed if not d)
    p_degenerate = sum(1 for _, d in passed if d)
    g.passed = len(passed)
    # Degenerate inputs (zero angle, the identity) are right for many wrong answers:
    # they earn credit only in proportion to the ordinary inputs passed.
    credit = p_ordinary + (p_degenerate * p_ordinary / n_ordinary if n_ordinary else p_degenerate)
    constant = False
    ok_outputs = [outputs[i] for i in sorted(outputs)]
    distinct_expected = [expected[i] for i in sorted(outputs)]
    if (
        passed
        and len(ok_outputs) >= 3
        and _same_output(ok_outputs)
        and not _same_output([tuple(np.asarray(x, float) for x in e) for e in distinct_expected])
    ):
        constant = True
        credit = 0.0
    g.score = round(question.points * credit / max(1, g.total), 2)
    if constant:
        g.reasons = [
            f"`{question.function}` returns the same value whatever the input, so it earns no "
            f"credit (it matched {g.passed} of {g.total} hidden checks by coincidence)"
        ]
        return g
    if failures:
        g.reasons = [f"{len(failures)} of {g.total} hidden checks failed"]
        g.reasons += [f'input "{label}": {msg}' for label, msg in failures[:3]]
        if all(m.startswith("not implemented") for _, m in failures):
            g.reasons = ["not implemented (raises NotImplementedError)"]
        elif p_degenerate and n_ordinary and p_ordinary < n_ordinary:
            g.reasons.append(
                f"the {p_degenerate} degenerate input(s) passed (zero angle, identity, ...) "
                f"count in proportion to the ordinary ones ({p_ordinary} of {n_ordinary})"
            )
    return g


def expected_outputs(question, cases) -> list:
    """The reference outputs of each case, or the exception the reference raised (never the student's loss)."""
    out = []
    for case in cases:
        try:
            out.append(question.expected(case))
        except Exception as exc:  # a reference bug must not cost the student
            out.append(exc)
    return out
