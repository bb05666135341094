"""The grades CSV and the per-student feedback, always rendered from the grader's signed state.

:class:`ReportWriter` turns the state's records into ``grades-<exercise>.csv``
(or one CSV) and ``<exercise>/<student>.md`` feedback files; whatever anyone
wrote over those files meanwhile is replaced by the grader's own rendering.
Part of the exercises' grading, not of the notes' mathematics.
"""

from __future__ import annotations

import csv
import io
import threading
from pathlib import Path

from ._files import atomic_write, csv_safe, safe_name
from ._files import fmt_number as _num
from .grades import SubmissionGrade
from .registry import EXERCISES, QUESTIONS

__all__ = ["csv_text", "feedback_markdown", "feedback_path", "ReportWriter"]


def csv_text(records: list) -> str:
    """The grades CSV of ``records``: one row per (student, exercise), one column per question, fields made inert."""
    order = list(QUESTIONS)
    present = {q["id"] for r in records for q in r.get("questions", [])}
    qcols = [q for q in order if q in present] + sorted(present - set(order))
    head = (
        ["student", "exercise"]
        + qcols
        + ["total", "max_points", "status", "review", "mode", "run_id", "submitted", "sha256"]
    )
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(head)
    for r in sorted(records, key=lambda r: (r["student"], r.get("exercise") or "")):
        scores = {q["id"]: _num(q["score"]) for q in r.get("questions", [])}
        row = [csv_safe(r["student"]), csv_safe(r.get("exercise", ""))]
        row += [scores.get(q, "") for q in qcols]
        row += [
            _num(r.get("total", 0)),
            _num(r.get("max_points", 0)),
            csv_safe(r.get("status", "")),
            csv_safe("needs review: " + " | ".join(r["review"]) if r.get("review") else ""),
            csv_safe(r.get("mode", "")),
            csv_safe(r.get("run_id", "")),
            csv_safe(r.get("submitted") or ""),
            r.get("sha256", ""),
        ]
        writer.writerow(row)
    return buf.getvalue()


def _section(title: str, items, intro: str | None = None) -> list:
    """A feedback section: heading, optional sentence, one bullet per item; nothing when there are none."""
    if not items:
        return []
    return [f"## {title}"] + ([intro] if intro else []) + [f"- {item}" for item in items] + [""]


def feedback_markdown(grade: SubmissionGrade) -> str:
    """The per-student feedback file."""
    title = EXERCISES[grade.exercise].title if grade.exercise in EXERCISES else "(unknown exercise)"
    lines = [
        f"# Feedback for {grade.student}",
        "",
        f"Exercise: **{grade.exercise or '?'}**, {title}",
        "",
        f"**Score: {_num(grade.total)} / {_num(grade.max_points)}**"
        + (f" ({grade.status})" if grade.status != "graded" else ""),
        "",
    ]
    if grade.questions:
        lines += ["| question | score | points | hidden checks passed |", "|---|---|---|---|"]
        for q in grade.questions:
            lines.append(f"| `{q.id}` | {_num(q.score)} | {_num(q.points)} | {q.passed} / {q.total} |")
        lines.append("")
        for q in grade.questions:
            if q.reasons:
                lines.append(f"## `{q.id}`: {_num(q.score)} / {_num(q.points)}")
                lines += [f"- {r}" for r in q.reasons]
                lines.append("")
    lines += _section(
        "Written answers", [f"`{w['id']}` ({_num(w['points'])} points) is graded by a TA" for w in grade.written]
    )
    lines += _section(
        "Flagged for a TA's review",
        grade.review,
        "The score above stands unless a TA decides otherwise after looking at:",
    )
    lines += _section("Running the notebook", grade.notes)
    lines.append(
        "The hidden checks call your functions on inputs drawn afresh for this grading run "
        "(edge cases included) and compare the results with the reference outside your notebook."
    )
    if grade.run_id:
        lines.append(f"Grading run {grade.run_id}; graded in {grade.seconds:.1f} s.")
    return "\n".join(lines) + "\n"


def feedback_path(feedback_dir: Path, rec: dict) -> Path:
    """Where a record's feedback goes: ``<feedback_dir>/<exercise>/<student>.md``, names made safe."""
    return feedback_dir / safe_name(rec.get("exercise") or "unknown-exercise") / f"{safe_name(rec['student'])}.md"


class ReportWriter:
    """Renders the grades CSV(s) and the feedback files from the state's records.

    ``output`` is one CSV for every row, or ``None`` for one
    ``grades-<exercise>.csv`` per exercise in ``outdir``; ``feedback_dir`` is
    where the Markdown feedback goes (``None``: none). ``written`` collects
    the paths written, for the end-of-run summary. Thread-safe: parallel jobs
    render as they finish.
    """

    def __init__(self, output: Path | None, outdir: Path, feedback_dir: Path | None):
        self.output = output
        self.outdir = outdir
        self.feedback_dir = feedback_dir
        self.lock = threading.Lock()
        self.written: set = set()

    def csv_paths(self, records) -> dict:
        if self.output is not None:
            return {self.output: records}
        by_ex: dict = {}
        for r in records:
            by_ex.setdefault(r.get("exercise") or "unknown-exercise", []).append(r)
        return {self.outdir / f"grades-{safe_name(ex)}.csv": rs for ex, rs in by_ex.items()}

    def render(self, records, only: dict | None = None) -> None:
        with self.lock:
            for path, rs in self.csv_paths(records).items():
                atomic_write(path, csv_text(rs))
                self.written.add(path)
            if self.feedback_dir is not None:
                for rec in records if only is None else [only]:
                    atomic_write(
                        feedback_path(self.feedback_dir, rec), feedback_markdown(SubmissionGrade.from_record(rec))
                    )
