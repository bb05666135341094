"""The TA's side of grading: roster, late penalties, written-answer review, gradebook and Canvas export.

Everything here is rendered from the grader's signed records
(:mod:`camcourse.grading.state`) at the end of every ``camcourse grade`` run:

* ``--roster students.csv``: who should have submitted. Roster students with
  no submission for an exercise are listed at the end of the run and in the
  gradebook's ``missing`` column; submissions from ids not on the roster are
  named too;
* ``--deadline [EXERCISE=]2026-12-20T23:59`` and ``--late-penalty 10``: a
  submission ``d`` started days late (its time from nbgrader's
  ``timestamp.txt`` next to it, else the file's modification time) loses
  ``min(100, 10 d)`` percent of its points. Deadlines are remembered in the
  state, so later runs apply the same rule;
* written answers (markdown cells tagged ``camcourse.written``) are collected
  into one review file per question, ``review/<exercise>/<answer id>.md``; the
  TA fills in each ``points:`` line, and the next run merges the points into
  the gradebook (the file is rewritten with the points kept);
* ``gradebook.csv``: one row per student, one column per exercise (automatic
  points + written points - late penalty), the total, what is missing, what
  was late and what needs review;
* ``gradebook-long.csv``: one row per (exercise, student) with the columns
  of nbgrader's CSV export (raw score, late penalty, score, max score);
* ``--canvas canvas.csv``: Canvas's grade-import layout (``Student, ID, SIS
  User ID, SIS Login ID, Section``, one column per exercise, a ``Points
  Possible`` row), IDs taken from the roster.

Nothing of the notes is computed here; this is the course's bookkeeping.
"""

from __future__ import annotations

import csv
import datetime as _dt
import io
import json
import math
import re
from pathlib import Path

from ._files import atomic_write, csv_safe, safe_name
from .state import _write_private

__all__ = [
    "read_roster",
    "late_days",
    "penalty_fraction",
    "read_review_points",
    "review_markdown",
    "render_gradebook",
    "gradebook_rows",
    "canvas_csv",
    "long_csv",
]

_ID_COLUMNS = ("student", "username", "login", "sis_login_id", "SIS Login ID", "email", "ID", "id")
_ALIASES = {
    "name": ("name", "Student", "full_name"),
    "email": ("email", "Email"),
    "section": ("section", "Section"),
    "canvas_id": ("canvas_id", "ID"),
    "sis_user_id": ("sis_user_id", "SIS User ID"),
    "sis_login_id": ("sis_login_id", "SIS Login ID"),
}


def _num(x) -> str:
    return f"{round(float(x), 2):g}"


def read_roster(path) -> dict:
    """Students of a roster CSV: id -> dict of ``name, email, section, canvas_id, sis_user_id, sis_login_id``.

    The id is the first present of the columns ``student``, ``username``,
    ``login``, ``sis_login_id``/``SIS Login ID``, ``email``, ``ID`` (a Canvas
    gradebook export works as a roster as it is).

    Raises ``ValueError`` naming the file when it has no id column or repeats an id.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ValueError(f"roster {str(path)!r} cannot be read: {exc.strerror}") from None
    reader = csv.DictReader(io.StringIO(text))
    fields = reader.fieldnames or []
    id_col = next((c for c in _ID_COLUMNS if c in fields), None)
    if id_col is None:
        raise ValueError(
            f"roster {str(path)!r} needs a 'student' column (or a Canvas export's "
            f"'SIS Login ID'); its columns are {fields}"
        )
    roster = {}
    for row in reader:
        sid = (row.get(id_col) or "").strip()
        name = (row.get("Student") or "").strip()
        if not sid or name.startswith("Points Possible") or sid.startswith("Points Possible"):
            continue
        if sid in roster:
            raise ValueError(f"roster {str(path)!r} lists the student {sid!r} twice")
        roster[sid] = {
            k: next(((row.get(c) or "").strip() for c in cols if row.get(c)), "") for k, cols in _ALIASES.items()
        }
    return roster


def _parse_time(text: str) -> _dt.datetime:
    t = _dt.datetime.fromisoformat(str(text).strip().replace("Z", "+00:00").replace(" UTC", "+00:00"))
    if t.tzinfo is None:
        t = t.astimezone()  # a deadline without zone is the TA's local time
    return t


def late_days(submitted, deadline) -> int:
    """Whole days started after the deadline (0 when on time or unknown).

    Examples
    --------
    >>> late_days("2026-12-21T00:30:00+00:00", "2026-12-20T23:59:00+00:00")
    1
    >>> late_days("2026-12-22T23:59:01+00:00", "2026-12-20T23:59:00+00:00")
    3
    >>> late_days("2026-12-20T12:00:00+00:00", "2026-12-20T23:59:00+00:00")
    0
    """
    if not submitted or not deadline:
        return 0
    delta = (_parse_time(submitted) - _parse_time(deadline)).total_seconds()
    return max(0, math.ceil(delta / 86400.0))


def penalty_fraction(days: int, percent_per_day: float) -> float:
    """Share of the points lost for ``days`` days late: ``min(1, days * percent / 100)``."""
    return min(1.0, max(0, days) * max(0.0, percent_per_day) / 100.0)


# ---------------------------------------------------------------------------
# Written-answer review files
# ---------------------------------------------------------------------------

_SECTION = re.compile(r"^## student: (?P<student>.+?)\s*$")
_POINTS = re.compile(r"^points:[ \t]*(?P<value>[^\s#]*)")


def read_review_points(path) -> tuple:
    """TA points in a review file: ``({student: points}, [problems])``; unfilled lines are skipped."""
    points, problems = {}, []
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError:
        return points, problems
    maximum = None
    m = re.search(r"\((?P<max>[0-9.]+) points?\)", lines[0]) if lines else None
    if m:
        maximum = float(m.group("max"))
    student = None
    for line in lines:
        s = _SECTION.match(line)
        if s:
            student = json.loads(s.group("student")) if s.group("student").startswith('"') else s.group("student")
            continue
        p = _POINTS.match(line)
        if p and student is not None:
            value = p.group("value")
            if value:
                try:
                    v = float(value)
                    if not math.isfinite(v) or v < 0 or (maximum is not None and v > maximum):
                        raise ValueError
                    points[student] = v
                except ValueError:
                    problems.append(
                        f"{Path(path).name}: points {value!r} for {student} is not a number "
                        f"between 0 and {_num(maximum) if maximum is not None else 'the maximum'}"
                    )
            student = None
    return points, problems


def review_markdown(exercise: str, answer_id: str, max_points: float, answers: dict, points: dict) -> str:
    """One review file: every student's answer (quoted, so it cannot fake a section) and a points line."""
    lines = [
        f"# Written answer `{answer_id}` of {exercise} ({_num(max_points)} points)",
        "",
        f"Write each student's points after `points:` (0 to {_num(max_points)}), save, and run "
        "`camcourse grade` again: the points are merged into the gradebook. Keep the "
        "`## student:` lines as they are.",
        "",
    ]
    for student in sorted(answers):
        shown = json.dumps(student) if (student != student.strip() or student.startswith('"')) else student
        lines.append(f"## student: {shown}")
        lines.append(f"points: {_num(points[student]) if student in points else ''}")
        lines.append("")
        text = answers[student].strip() or "(empty)"
        lines += ["> " + ln for ln in text.splitlines()]
        lines.append("")
    return "\n".join(lines) + "\n"


def _review(records, review_dir: Path, say) -> dict:
    """Write the review files, keeping the TA's points; returns {(student, exercise): (points, max)}."""
    by_answer: dict = {}
    for r in records:
        for w in r.get("written") or []:
            key = (r.get("exercise") or "", w["id"])
            entry = by_answer.setdefault(key, {"max": float(w.get("points") or 0), "answers": {}})
            entry["answers"][r["student"]] = w.get("text", "")
            entry["max"] = max(entry["max"], float(w.get("points") or 0))
    merged: dict = {}
    for (exercise, wid), entry in sorted(by_answer.items()):
        path = review_dir / safe_name(exercise) / f"{safe_name(wid)}.md"
        points, problems = read_review_points(path)
        for p in problems:
            say(f"review: {p} (ignored)")
        atomic_write(path, review_markdown(exercise, wid, entry["max"], entry["answers"], points))
        for student in entry["answers"]:
            got, mx = merged.get((student, exercise), (0.0, 0.0))
            merged[(student, exercise)] = (got + points.get(student, 0.0), mx + entry["max"])
            if student not in points:
                merged.setdefault(("__pending__", exercise), set()).add(student)
    return merged


# ---------------------------------------------------------------------------
# Gradebook and exports
# ---------------------------------------------------------------------------


def load_policy(state, deadlines) -> dict:
    """The deadlines in force: those signed into the state, updated by ``deadlines`` (checked, then saved)."""
    policy = {}
    if state is not None:
        path = state.root / "policy.json"
        try:
            rec = json.loads(path.read_text())
            if state.verify(rec):
                policy = rec.get("deadlines", {})
        except (OSError, ValueError):
            pass
    if deadlines:
        for ex, when in deadlines.items():
            try:
                _parse_time(when)
            except (TypeError, ValueError):
                raise ValueError(
                    f"deadline{'' if ex == '*' else ' of ' + ex} must be an ISO date-time such as "
                    f"2026-12-20T23:59 (optionally with a zone, +01:00), got {when!r}"
                ) from None
        policy.update(deadlines)
        if state is not None:
            rec = {"deadlines": policy}
            rec["hmac"] = state.sign(rec)
            _write_private(state.root / "policy.json", json.dumps(rec).encode())
    return policy


def gradebook_rows(records, roster=None, deadlines=None, late_penalty: float = 10.0, written=None) -> tuple:
    """The gradebook as ``(exercises, rows)``; each row a dict (see the module docstring)."""
    written = written or {}
    deadlines = deadlines or {}
    exercises = sorted({r.get("exercise") for r in records if r.get("exercise")})
    by_student: dict = {}
    for r in records:
        if r.get("exercise"):
            by_student.setdefault(r["student"], {})[r["exercise"]] = r
    max_points = {}
    for r in records:
        if r.get("exercise"):
            w = written.get((r["student"], r["exercise"]), (0.0, 0.0))[1]
            max_points[r["exercise"]] = max(max_points.get(r["exercise"], 0.0), float(r.get("max_points", 0)) + w)
    students = sorted(set(by_student) | set(roster or {}))
    rows = []
    for s in students:
        info = (roster or {}).get(s, {})
        row = {
            "student": s,
            "name": info.get("name", ""),
            "email": info.get("email", ""),
            "section": info.get("section", ""),
            "scores": {},
            "missing": [],
            "late": [],
            "review": [],
        }
        for ex in exercises:
            r = by_student.get(s, {}).get(ex)
            if r is None:
                row["missing"].append(ex)
                row["scores"][ex] = 0.0
                continue
            raw = float(r.get("total", 0)) + written.get((s, ex), (0.0, 0.0))[0]
            days = late_days(r.get("submitted"), deadlines.get(ex) or deadlines.get("*"))
            frac = penalty_fraction(days, late_penalty)
            if days:
                row["late"].append(f"{ex}: {days} day(s), -{100 * frac:g}%")
            elif r.get("late_flag") and not (deadlines.get(ex) or deadlines.get("*")):
                row["late"].append(f"{ex}: marked late by the LMS (no deadline given)")
            row["scores"][ex] = round(raw * (1 - frac), 2)
            row.setdefault("detail", {})[ex] = {
                "raw": round(raw, 2),
                "penalty": round(raw * frac, 2),
                "submitted": r.get("submitted") or "",
                "deadline": deadlines.get(ex) or deadlines.get("*") or "",
            }
            if r.get("review"):
                row["review"].append(ex)
            if s in written.get(("__pending__", ex), set()):
                row["review"].append(f"{ex} (written answer not yet graded)")
        row["total"] = round(sum(row["scores"].values()), 2)
        row["max_points"] = round(sum(max_points.get(ex, 0.0) for ex in exercises), 2)
        row["on_roster"] = roster is None or s in roster
        rows.append(row)
    return exercises, rows, max_points


def _gradebook_csv(exercises, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        ["student", "name", "email", "section"] + exercises + ["total", "max_points", "missing", "late", "needs_review"]
    )
    for r in rows:
        w.writerow(
            [csv_safe(r["student"]), csv_safe(r["name"]), csv_safe(r["email"]), csv_safe(r["section"])]
            + [_num(r["scores"][ex]) for ex in exercises]
            + [
                _num(r["total"]),
                _num(r["max_points"]),
                csv_safe("; ".join(r["missing"])),
                csv_safe("; ".join(r["late"])),
                csv_safe("; ".join(r["review"])),
            ]
        )
    return buf.getvalue()


def long_csv(exercises, rows, max_points) -> str:
    """One row per (exercise, student), with the columns of nbgrader's CSV export.

    ``assignment, duedate, timestamp, student_id, last_name, first_name, email,
    raw_score, late_submission_penalty, score, max_score``; names are split
    from a roster's ``"Last, First"``. Missing submissions have an empty
    timestamp and score 0.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        [
            "assignment",
            "duedate",
            "timestamp",
            "student_id",
            "last_name",
            "first_name",
            "email",
            "raw_score",
            "late_submission_penalty",
            "score",
            "max_score",
        ]
    )
    for ex in exercises:
        for r in rows:
            last, _, first = r["name"].partition(",")
            d = r.get("detail", {}).get(ex, {"raw": 0.0, "penalty": 0.0, "submitted": "", "deadline": ""})
            w.writerow(
                [
                    csv_safe(ex),
                    csv_safe(d["deadline"]),
                    csv_safe(d["submitted"]),
                    csv_safe(r["student"]),
                    csv_safe(last.strip()),
                    csv_safe(first.strip()),
                    csv_safe(r["email"]),
                    _num(d["raw"]),
                    _num(d["penalty"]),
                    _num(r["scores"][ex]),
                    _num(max_points.get(ex, 0)),
                ]
            )
    return buf.getvalue()


def canvas_csv(exercises, rows, max_points, roster=None) -> str:
    """Canvas's grade-import CSV: identity columns, one column per exercise, a Points Possible row.

    Rename the exercise headers to the Canvas assignments' names (``Name (id)``)
    if they differ; Canvas matches students on ``ID``, ``SIS User ID`` or ``SIS Login ID``.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["Student", "ID", "SIS User ID", "SIS Login ID", "Section"] + exercises)
    w.writerow(["Points Possible", "", "", "", ""] + [_num(max_points.get(ex, 0)) for ex in exercises])
    for r in rows:
        if not r["on_roster"]:
            continue  # Canvas cannot match an id it does not know
        info = (roster or {}).get(r["student"], {})
        w.writerow(
            [
                csv_safe(r["name"] or r["student"]),
                csv_safe(info.get("canvas_id", "")),
                csv_safe(info.get("sis_user_id", "")),
                csv_safe(info.get("sis_login_id") or r["student"]),
                csv_safe(r["section"]),
            ]
            + [_num(r["scores"][ex]) for ex in exercises]
        )
    return buf.getvalue()


def render_gradebook(
    records,
    *,
    outdir,
    roster=None,
    deadlines=None,
    late_penalty: float = 10.0,
    review_dir=None,
    gradebook=None,
    canvas=None,
    state=None,
    say=print,
    submitted_students=(),
) -> dict:
    """Write the review files, ``gradebook.csv`` and (if asked) the Canvas CSV; report what is missing.

    Returns a summary dict: ``missing`` ({exercise: [students]}), ``not_on_roster``,
    ``gradebook`` and ``canvas`` paths.
    """
    outdir = Path(outdir)
    roster_map = read_roster(roster) if roster else None
    policy = load_policy(state, deadlines)
    written = {}
    if any(r.get("written") for r in records):
        written = _review(records, Path(review_dir) if review_dir else outdir / "review", say)
    exercises, rows, max_points = gradebook_rows(records, roster_map, policy, late_penalty, written)
    gb_path = Path(gradebook) if gradebook else outdir / "gradebook.csv"
    atomic_write(gb_path, _gradebook_csv(exercises, rows))
    long_path = gb_path.with_name(gb_path.stem + "-long.csv")
    atomic_write(long_path, long_csv(exercises, rows, max_points))
    summary = {"gradebook": gb_path, "long": long_path, "missing": {}, "not_on_roster": []}
    if canvas:
        atomic_write(Path(canvas), canvas_csv(exercises, rows, max_points, roster_map))
        summary["canvas"] = Path(canvas)
    if roster_map is not None:
        for ex in exercises:
            miss = [r["student"] for r in rows if ex in r["missing"] and r["on_roster"]]
            if miss:
                summary["missing"][ex] = miss
                say(
                    f"missing submissions for {ex} ({len(miss)} of {len(roster_map)} on the roster): " + ", ".join(miss)
                )
        if not exercises:
            say(f"no graded submissions: all {len(roster_map)} students on the roster are missing")
            summary["missing"]["*"] = sorted(roster_map)
        extra = sorted(s for s in submitted_students if s not in roster_map)
        if extra:
            summary["not_on_roster"] = extra
            say("submissions from students not on the roster (check their ids): " + ", ".join(extra))
    return summary
