"""What a grade is: one question's score with its reasons, one submission's grade.

Plain records shared by the judge (:mod:`.judge`), the batch grader
(:mod:`.batch`), the reports rendered from the signed state (:mod:`.report`)
and the resume logic; a leaf of the grading package.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

__all__ = ["QuestionGrade", "SubmissionGrade", "FINAL_STATUSES"]

#: Statuses a re-run keeps; anything else ("not run", "grader error") is graded again.
FINAL_STATUSES = ("graded", "invalid notebook", "unknown exercise")


@dataclass
class QuestionGrade:
    """Score of one question with the reasons shown in the feedback."""

    id: str
    points: float
    score: float = 0.0
    passed: int = 0
    total: int = 0
    reasons: list = field(default_factory=list)


@dataclass
class SubmissionGrade:
    """Grade of one submission (one student, one exercise)."""

    student: str
    sha256: str
    exercise: str = ""
    status: str = "graded"
    questions: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    review: list = field(default_factory=list)
    written: list = field(default_factory=list)
    seconds: float = 0.0
    run_id: str = ""
    mode: str = ""
    source: str = ""
    submitted: str | None = None
    late_flag: bool = False

    @property
    def total(self) -> float:
        return round(sum(q.score for q in self.questions), 2)

    @property
    def max_points(self) -> float:
        return float(sum(q.points for q in self.questions))

    def record(self) -> dict:
        """The JSON record stored (signed) in the grader's state."""
        d = dataclasses.asdict(self)
        d["total"], d["max_points"] = self.total, self.max_points
        return d

    @classmethod
    def from_record(cls, rec: dict) -> SubmissionGrade:
        names = {f.name for f in dataclasses.fields(cls)}
        g = cls(**{k: v for k, v in rec.items() if k in names and k != "questions"})
        g.questions = [QuestionGrade(**q) for q in rec.get("questions", [])]
        return g
