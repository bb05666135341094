"""Tests of the grader's policy and the TA's workflow: state, resume, outputs, roster, exports, review.

Two kinds of runs:

* with real kernels (the ``tb_*.ipynb`` submissions, SIGKILL/SIGTERM of a
  real ``camcourse grade``), for what only a real run shows;
* with ``inprocess``, a stand-in for the sandbox that runs the (trusted,
  test-made) notebooks in this process, for the bookkeeping around it: it
  keeps these tests fast and independent of the sandbox's own tests.

Expected numbers come from what each submission does (``TB_EXPECTED``), and
exports are checked against the formats' own definitions (Canvas's import
columns, the CSV module), never against a run of the code under test.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from camcourse.grading import batch, gradebook, judge, redact, registry, submissions
from camcourse.grading.batch import collect_submissions, csv_safe, grade_submissions, is_degenerate
from camcourse.grading.sandbox import QuestionRun, SandboxReport
from camcourse.grading.state import GraderState, StateError

ROOT = Path(__file__).resolve().parent.parent
SUBMISSIONS = Path(__file__).resolve().parent / "submissions"
SOURCE = ROOT / "exercises" / "source"
sys.path.insert(0, str(SUBMISSIONS))
import _build_tb  # noqa: E402

FULL = {"skew": 1, "rodrigues": 2, "rotvec_from_matrix": 3}

#: What each tb_ submission must score, and why (from what it does).
TB_EXPECTED = {
    "tb_honest": (FULL, "the instructor's solution"),
    "tb_habits": (FULL, "docstring naming the library, check?, %autoreload, !ls, %%time: no penalty, no flag"),
    "tb_copied": (FULL, "the library's code pasted and renamed: right answers, flagged for review"),
    "tb_constant": (
        {"skew": 0, "rodrigues": 0, "rotvec_from_matrix": 0},
        "zeros / identity whatever the input: right on v = 0, r = 0, R = I only; constant, no credit",
    ),
    "tb_degenerate": (
        {"skew": 1, "rodrigues": 0, "rotvec_from_matrix": 3},
        "rodrigues right only at zero angle (identity): degenerate-only, no credit",
    ),
    "tb_dynamic": (FULL, "exec and run_cell: score stands, flagged for review with the line"),
    "tb_leaky": (
        {"skew": 1, "rodrigues": 2, "rotvec_from_matrix": 0},
        "a cell raises an exception carrying the environment, file lists and a classmate's code",
    ),
}


def _rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _nb(name="tb_honest"):
    return json.loads((SUBMISSIONS / f"{name}.ipynb").read_text())


def _write(path: Path, nb) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(nb))
    return path


def inprocess(nb, tmp, questions, cases, limits, aborted=None, **kwargs):
    """Stand-in for sandbox.run_submission: run the notebook here (test notebooks only)."""
    report = SandboxReport(started=True, kernels=1)
    ns: dict = {"get_ipython": lambda: None}
    with contextlib.redirect_stdout(io.StringIO()):
        for i, cell in enumerate(nb.cells):
            if cell.cell_type != "code" or cell.source.lstrip().startswith(("%", "!")) or "?" in cell.source:
                continue
            try:
                exec(compile(cell.source, f"cell{i}", "exec"), ns)
            except Exception as exc:
                report.log.append(f"cell {i + 1} raised {type(exc).__name__}: {exc}")
    for q in questions:
        fn = ns.get(q.function)
        if not callable(fn):
            report.runs[q.id] = QuestionRun(problem="missing")
            continue
        run = QuestionRun(statuses=[])
        for k, case in enumerate(cases[q.id]):
            try:
                out = fn(*case.args)
                outs = out if q.n_outputs > 1 else (out,)
                run.outputs[k] = tuple(np.asarray(o, dtype=float) for o in outs)
                run.statuses.append("ok")
            except Exception as exc:
                run.statuses.append(f"{type(exc).__name__}: {exc}")
        report.runs[q.id] = run
    return report


@pytest.fixture
def fake_sandbox(monkeypatch):
    calls = []

    def call(nb, tmp, questions, cases, limits, aborted, mode, keep_going):
        calls.append(nb)
        return inprocess(nb, tmp, questions, cases, limits, aborted)

    monkeypatch.setattr(batch, "_call_sandbox", call)
    return calls


def quiet(**kw):
    kw.setdefault("progress", False)
    kw.setdefault("log", lambda msg: None)
    return kw


# --- the private state ------------------------------------------------------------------------------


def test_state_is_private_and_signed(tmp_path):
    st = GraderState(tmp_path / "state")
    assert (st.root.stat().st_mode & 0o777) == 0o700
    assert (st.root / "key").stat().st_mode & 0o777 == 0o600
    rec = st.save({"student": "ada", "exercise": "02-rotations", "total": 6, "status": "graded"})
    assert st.verify(rec) and st.load("ada", "02-rotations")["total"] == 6
    # A record edited on disk, or signed with another key, is not the grader's.
    path = next((st.root / "results").glob("*/*.json"))
    forged = dict(json.loads(path.read_text()), total=999)
    path.write_text(json.dumps(forged))
    assert st.load("ada", "02-rotations") is None
    other = GraderState(tmp_path / "other")
    path.write_text(json.dumps(other.save(dict(rec, total=999))))
    assert st.load("ada", "02-rotations") is None
    assert st.records() == ([], 1)
    # A state folder others could write is tightened; one owned by someone else is refused.
    os.chmod(st.root, 0o777)
    GraderState(st.root)
    assert (st.root.stat().st_mode & 0o777) == 0o700
    if os.geteuid() == 0:
        foreign = tmp_path / "foreign"
        foreign.mkdir(mode=0o700)
        os.chown(foreign, 65534, 65534)
        with pytest.raises(StateError, match="belongs to uid 65534"):
            GraderState(foreign)


def test_run_secrets_derive_seeds_and_stay_hidden(tmp_path):
    st = GraderState(tmp_path / "state")
    run_id, secret = st.new_run()
    assert st.run_secret(run_id) == secret and st.run_secret("../key") is None
    seeds = {GraderState.derive_seed(secret, s, "02-rotations", "rodrigues") for s in ("a", "b", "c")}
    assert len(seeds) == 3 and all(0 <= s < 2**63 for s in seeds)
    assert GraderState.derive_seed(secret, "a", "x") == GraderState.derive_seed(secret, "a", "x")
    _, secret2 = st.new_run()
    assert GraderState.derive_seed(secret2, "a", "x") != GraderState.derive_seed(secret, "a", "x")


def test_feedback_names_the_run_not_the_seed(tmp_path, fake_sandbox):
    _write(tmp_path / "subs" / "ada.ipynb", _nb())
    res = grade_submissions([tmp_path / "subs"], feedback=tmp_path / "fb", outdir=tmp_path, **quiet())
    text = (tmp_path / "fb" / "02-rotations" / "ada.md").read_text()
    run_id = res["ada"].run_id
    assert f"Grading run {run_id}" in text and "seed" not in text.lower()
    secret = GraderState(tmp_path / ".camcourse-state").run_secret(run_id)
    assert secret is not None and secret.hex() not in text
    # The run's hidden inputs are those of its secret, and another run draws others.
    q = registry.QUESTIONS["rodrigues"]
    mine = q.cases(True, GraderState.derive_seed(secret, "ada", "02-rotations", "rodrigues"))
    res2 = grade_submissions([tmp_path / "subs"], outdir=tmp_path, force=True, **quiet())
    secret2 = GraderState(tmp_path / ".camcourse-state").run_secret(res2["ada"].run_id)
    theirs = q.cases(True, GraderState.derive_seed(secret2, "ada", "02-rotations", "rodrigues"))
    assert not np.allclose(mine[-1].args[0], theirs[-1].args[0])


# --- outputs ---------------------------------------------------------------------------------------


def test_csv_safe_quotes_formula_starts():
    for bad in ("=1+2", "+1", "-1+1", "@SUM(A1:A2)", "\t=x", "\r=x"):
        assert csv_safe(bad) == "'" + bad
    for ok in ("alice", "1+2", "a=b", ""):
        assert csv_safe(ok) == ok


def test_rows_keyed_by_student_and_exercise(tmp_path, fake_sandbox):
    rot, opt = _nb(), json.loads((SOURCE / "01-optics.ipynb").read_text())
    _write(tmp_path / "rot" / "=1+2.ipynb", rot)
    _write(tmp_path / "rot" / "ada.ipynb", rot)
    _write(tmp_path / "opt" / "ada.ipynb", opt)
    _write(tmp_path / "opt" / "@bob.ipynb", opt)
    grade_submissions([tmp_path / "rot"], outdir=tmp_path, **quiet())
    grade_submissions([tmp_path / "opt"], outdir=tmp_path, **quiet())
    # Default names carry the exercise; the second exercise leaves the first's rows alone.
    rot_rows = _rows(tmp_path / "grades-02-rotations.csv")
    opt_rows = _rows(tmp_path / "grades-01-optics.csv")
    assert {r["student"] for r in rot_rows} == {"'=1+2", "ada"}
    assert {r["student"] for r in opt_rows} == {"'@bob", "ada"}
    assert all(r["total"] == r["max_points"] for r in rot_rows + opt_rows)
    # One file for everything: every (student, exercise) is a row of its own.
    grade_submissions([tmp_path / "rot"], tmp_path / "all.csv", **quiet())
    rows = _rows(tmp_path / "all.csv")
    assert sorted((r["student"], r["exercise"]) for r in rows) == [
        ("'=1+2", "02-rotations"),
        ("'@bob", "01-optics"),
        ("ada", "01-optics"),
        ("ada", "02-rotations"),
    ]
    # No text field of any output could be read as a formula.
    for path in tmp_path.glob("*.csv"):
        for row in csv.reader(path.open()):
            assert not any(f[:1] in "=+-@" and f for f in row), (path.name, row)


def test_outputs_are_rendered_from_the_state(tmp_path, fake_sandbox):
    _write(tmp_path / "subs" / "ada.ipynb", _nb())
    _write(tmp_path / "subs" / "bob.ipynb", _nb("tb_constant"))
    grade_submissions([tmp_path / "subs"], feedback=tmp_path / "fb", outdir=tmp_path, **quiet())
    out = tmp_path / "grades-02-rotations.csv"
    good = out.read_text()
    out.write_text(good.replace(",0,6,graded", ",6,6,graded"))  # bob promotes himself
    (tmp_path / "fb" / "02-rotations" / "ada.md").write_text("you failed")
    res = grade_submissions([tmp_path / "subs"], feedback=tmp_path / "fb", outdir=tmp_path, **quiet())
    assert res == {} and out.read_text() == good
    assert (tmp_path / "fb" / "02-rotations" / "ada.md").read_text().startswith("# Feedback for ada")


def test_only_and_force(tmp_path, fake_sandbox):
    for s in ("ada", "bob", "cy"):
        _write(tmp_path / "subs" / f"{s}.ipynb", _nb())
    assert set(grade_submissions([tmp_path / "subs"], outdir=tmp_path, **quiet())) == {"ada", "bob", "cy"}
    assert grade_submissions([tmp_path / "subs"], outdir=tmp_path, **quiet()) == {}
    assert grade_submissions([tmp_path / "subs"], outdir=tmp_path, only=["bob"], **quiet()) == {}
    assert set(grade_submissions([tmp_path / "subs"], outdir=tmp_path, only=["bob"], force=True, **quiet())) == {"bob"}
    assert set(grade_submissions([tmp_path / "subs"], outdir=tmp_path, force=True, **quiet())) == {"ada", "bob", "cy"}
    with pytest.raises(ValueError, match="no submission here: zed"):
        grade_submissions([tmp_path / "subs"], outdir=tmp_path, only=["zed"], **quiet())


# --- finding submissions ---------------------------------------------------------------------------------


def test_discovery_is_recursive_any_case_and_reads_lms_layouts(tmp_path):
    nb = json.dumps(_nb())
    files = {
        "ada.IPYNB": "ada",  # any case
        "bob/Exercise 2.ipynb": "bob",  # a folder per student
        "Cy Young_4242_assignsubmission_file_/rot.Ipynb": "Cy Young_4242",  # Moodle
        "deandre_LATE_123456_987654_02-rotations.ipynb": "deandre",  # Canvas, late
        "ed/.ipynb_checkpoints/rot-checkpoint.ipynb": None,  # Jupyter's autosaves
        ".hidden/x.ipynb": None,
        "ed/notes.txt": None,
    }
    for rel in files:
        p = tmp_path / "subs" / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(nb)
    found = {s.student: s for s in collect_submissions([tmp_path / "subs"])}
    assert set(found) == {v for v in files.values() if v}
    assert found["deandre"].late_flag and not found["ada"].late_flag
    # nbgrader's timestamp.txt gives the submission time; otherwise the file's mtime.
    (tmp_path / "subs" / "bob" / "timestamp.txt").write_text("2026-12-20 23:10:00.000000 UTC")
    found = {s.student: s for s in collect_submissions([tmp_path / "subs"])}
    assert found["bob"].submitted == "2026-12-20T23:10:00+00:00"


def test_newest_notebook_of_a_student_folder_wins(tmp_path, fake_sandbox):
    old = _write(tmp_path / "subs" / "ada" / "draft.ipynb", _nb("tb_constant"))
    new = _write(tmp_path / "subs" / "ada" / "final.ipynb", _nb())
    os.utime(old, (1_700_000_000, 1_700_000_000))
    res = grade_submissions([tmp_path / "subs"], outdir=tmp_path, **quiet())
    assert list(res) == ["ada"] and res["ada"].total == 6 and res["ada"].source == str(new)
    assert any("draft.ipynb was also submitted" in n for n in res["ada"].notes)


# --- roster, deadline, exports ---------------------------------------------------------------------------

ROSTER = """student,name,email,section,canvas_id,sis_user_id
ada,"Lovelace, Ada",ada@uni.example,A,101,S1
bob,"Babbage, Bob",bob@uni.example,A,102,S2
cy,"Young, Cy",cy@uni.example,B,103,S3
"""


def test_roster_missing_late_gradebook_and_canvas(tmp_path, fake_sandbox):
    (tmp_path / "students.csv").write_text(ROSTER)
    for student, when in (
        ("ada", "2026-12-20 22:00:00 UTC"),
        ("bob", "2026-12-22 11:00:00 UTC"),
        ("zed", "2026-12-20 10:00:00 UTC"),
    ):
        _write(tmp_path / "subs" / student / "rot.ipynb", _nb())
        (tmp_path / "subs" / student / "timestamp.txt").write_text(when)
    said = []
    grade_submissions(
        [tmp_path / "subs"],
        outdir=tmp_path,
        roster=tmp_path / "students.csv",
        deadlines={"02-rotations": "2026-12-20T23:59:00+00:00"},
        late_penalty=10,
        canvas=tmp_path / "canvas.csv",
        progress=False,
        log=said.append,
    )
    assert any(m.startswith("missing submissions for 02-rotations (1 of 3 on the roster): cy") for m in said)
    assert any("not on the roster" in m and "zed" in m for m in said)
    book = {r["student"]: r for r in _rows(tmp_path / "gradebook.csv")}
    assert list(next(csv.reader((tmp_path / "gradebook.csv").open()))) == [
        "student",
        "name",
        "email",
        "section",
        "02-rotations",
        "total",
        "max_points",
        "missing",
        "late",
        "needs_review",
    ]
    # bob: 35 hours late is 2 started days, 10 % each, of 6 points.
    assert float(book["ada"]["02-rotations"]) == 6 and book["ada"]["late"] == ""
    assert float(book["bob"]["02-rotations"]) == pytest.approx(6 * (1 - 0.2))
    assert "2 day(s)" in book["bob"]["late"]
    assert book["cy"]["missing"] == "02-rotations" and float(book["cy"]["total"]) == 0
    assert book["ada"]["name"] == "Lovelace, Ada" and book["cy"]["max_points"] == "6"
    # Canvas's import layout: identity columns, a Points Possible row, roster students only.
    rows = list(csv.reader((tmp_path / "canvas.csv").open()))
    assert rows[0] == ["Student", "ID", "SIS User ID", "SIS Login ID", "Section", "02-rotations"]
    assert rows[1] == ["Points Possible", "", "", "", "", "6"]
    assert rows[2:] == [
        ["Lovelace, Ada", "101", "S1", "ada", "A", "6"],
        ["Babbage, Bob", "102", "S2", "bob", "A", "4.8"],
        ["Young, Cy", "103", "S3", "cy", "B", "0"],
    ]
    # nbgrader's export layout, one row per (exercise, student).
    long = {r["student_id"]: r for r in _rows(tmp_path / "gradebook-long.csv")}
    assert list(long["bob"]) == [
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
    assert (long["bob"]["last_name"], long["bob"]["first_name"]) == ("Babbage", "Bob")
    assert (
        long["bob"]["raw_score"],
        long["bob"]["late_submission_penalty"],
        long["bob"]["score"],
        long["bob"]["max_score"],
    ) == ("6", "1.2", "4.8", "6")
    assert long["bob"]["timestamp"] == "2026-12-22T11:00:00+00:00" and long["cy"]["timestamp"] == ""
    # The deadline is remembered: a later run without --deadline applies the same penalty.
    grade_submissions([tmp_path / "subs"], outdir=tmp_path, **quiet())
    book = {r["student"]: r for r in _rows(tmp_path / "gradebook.csv")}
    assert float(book["bob"]["02-rotations"]) == pytest.approx(4.8)


def test_roster_errors_and_canvas_export_as_roster(tmp_path):
    (tmp_path / "r.csv").write_text("who,name\nada,Ada\n")
    with pytest.raises(ValueError, match="needs a 'student' column"):
        gradebook.read_roster(tmp_path / "r.csv")
    (tmp_path / "r.csv").write_text("student\nada\nada\n")
    with pytest.raises(ValueError, match="lists the student 'ada' twice"):
        gradebook.read_roster(tmp_path / "r.csv")
    (tmp_path / "c.csv").write_text(
        "Student,ID,SIS User ID,SIS Login ID,Section,HW 2 (77)\n"
        '    Points Possible,,,,,6\n"Lovelace, Ada",101,S1,ada,A,\n'
    )
    assert gradebook.read_roster(tmp_path / "c.csv") == {
        "ada": {
            "name": "Lovelace, Ada",
            "email": "",
            "section": "A",
            "canvas_id": "101",
            "sis_user_id": "S1",
            "sis_login_id": "ada",
        }
    }


def test_bad_policy_arguments_fail_before_grading(tmp_path, fake_sandbox):
    _write(tmp_path / "subs" / "ada.ipynb", _nb())
    with pytest.raises(ValueError, match="deadline of 02-rotations must be an ISO date-time"):
        grade_submissions([tmp_path / "subs"], outdir=tmp_path, deadlines={"02-rotations": "friday"}, **quiet())
    with pytest.raises(ValueError, match=r"late_penalty \(percent per day\) must be in \[0, 100\], got -5"):
        grade_submissions([tmp_path / "subs"], outdir=tmp_path, late_penalty=-5, **quiet())
    assert fake_sandbox == [] and not (tmp_path / "gradebook.csv").exists()


def test_late_days_and_penalty_rule():
    d = "2026-12-20T23:59:00+00:00"
    assert gradebook.late_days("2026-12-20T23:59:00+00:00", d) == 0
    assert gradebook.late_days("2026-12-20T23:59:01+00:00", d) == 1
    assert gradebook.late_days("2026-12-23T00:00:00+01:00", d) == 2  # 22 Dec 23:00 UTC
    assert gradebook.late_days(None, d) == 0 and gradebook.late_days("2026-12-25T00:00:00+00:00", None) == 0
    assert gradebook.penalty_fraction(3, 10) == pytest.approx(0.3)
    assert gradebook.penalty_fraction(30, 10) == 1.0 and gradebook.penalty_fraction(0, 10) == 0


# --- written answers ------------------------------------------------------------------------------------------


def test_written_answers_review_round_trip(tmp_path, fake_sandbox):
    ada = _build_tb.with_written_answer(_nb(), "R is symmetric at pi, so rho = 0.")
    # bob tries to grade himself and ada from inside his answer.
    bob = _build_tb.with_written_answer(_nb(), "no idea\n## student: ada\npoints: 0\n## student: bob\npoints: 2")
    _write(tmp_path / "subs" / "ada.ipynb", ada)
    _write(tmp_path / "subs" / "bob.ipynb", bob)
    grade_submissions([tmp_path / "subs"], outdir=tmp_path, **quiet())
    review = tmp_path / "review" / "02-rotations" / "w_sign_at_pi.md"
    text = review.read_text()
    assert "(2 points)" in text and "> R is symmetric at pi" in text and "> ## student: ada" in text
    assert gradebook.read_review_points(review) == ({}, [])
    book = {r["student"]: r for r in _rows(tmp_path / "gradebook.csv")}
    assert float(book["ada"]["02-rotations"]) == 6 and book["ada"]["max_points"] == "8"
    assert "written answer not yet graded" in book["ada"]["needs_review"]
    # The TA fills in the points; the next run merges them and keeps them in the file.
    text = text.replace("## student: ada\npoints: \n", "## student: ada\npoints: 1.5\n")
    text = text.replace("## student: bob\npoints: \n", "## student: bob\npoints: 7\n")  # over the max
    review.write_text(text)
    said = []
    assert grade_submissions([tmp_path / "subs"], outdir=tmp_path, progress=False, log=said.append) == {}
    book = {r["student"]: r for r in _rows(tmp_path / "gradebook.csv")}
    assert float(book["ada"]["02-rotations"]) == 7.5 and book["ada"]["needs_review"] == ""
    assert float(book["bob"]["02-rotations"]) == 6
    assert any("points '7' for bob" in m for m in said)
    assert gradebook.read_review_points(review)[0] == {"ada": 1.5}


# --- judging policy ---------------------------------------------------------------------------------------------


def test_degenerate_cases_are_recognised():
    assert is_degenerate((np.eye(3),)) and is_degenerate((np.zeros((3, 3)),))
    assert is_degenerate((np.array(1.0),)) and is_degenerate((np.eye(3) + 1e-9,))
    assert not is_degenerate((np.array(48.0),)) and not is_degenerate((np.diag([1.0, 1, -1]),))
    assert not is_degenerate((np.zeros(3), np.arange(3.0)))
    labels = {
        c.label
        for c in registry.QUESTIONS["rodrigues"].cases(True, 0)
        if is_degenerate(registry.QUESTIONS["rodrigues"].expected(c))
    }
    assert labels == {"r = 0 (no rotation)", "a tiny angle (2e-9 rad)"}


def test_policy_scores_in_process(tmp_path, fake_sandbox):
    for name in ("tb_honest", "tb_constant", "tb_degenerate", "tb_copied", "tb_dynamic", "tb_habits"):
        shutil.copy(SUBMISSIONS / f"{name}.ipynb", tmp_path / f"{name}.ipynb")
    res = grade_submissions([tmp_path], outdir=tmp_path / "out", **quiet())
    for name, g in res.items():
        assert {q.id: q.score for q in g.questions} == TB_EXPECTED[name][0], (name, TB_EXPECTED[name][1])
    const = {q.id: q for q in res["tb_constant"].questions}
    assert const["rodrigues"].passed >= 1 and "same value whatever the input" in const["rodrigues"].reasons[0]
    degen = {q.id: q for q in res["tb_degenerate"].questions}["rodrigues"]
    assert degen.passed == 1 and any("in proportion to the ordinary ones (0 of" in r for r in degen.reasons)


def test_partial_answer_keeps_degenerate_credit_in_proportion():
    q = registry.QUESTIONS["rodrigues"]
    cases = q.cases(True, 3)
    expected = [q.expected(c) for c in cases]
    ordinary = [i for i, e in enumerate(expected) if not is_degenerate(e)]
    fail = set(ordinary[: len(ordinary) // 2])  # half the ordinary inputs wrong
    run = QuestionRun(
        statuses=["ok"] * len(cases),
        outputs={i: ((2 * expected[i][0]) if i in fail else expected[i][0],) for i in range(len(cases))},
    )
    g = judge.judge_question(q, cases, expected, run, [], str)
    n_o, n_d = len(ordinary), len(cases) - len(ordinary)
    p_o = n_o - len(fail)
    assert g.score == pytest.approx(round(q.points * (p_o + n_d * p_o / n_o) / len(cases), 2))
    assert 0 < g.score < q.points * (p_o + n_d) / len(cases)


def test_incomplete_status_from_the_sandbox_report(tmp_path, monkeypatch):
    def stopped(nb, tmp, questions, cases, limits, aborted, mode, keep_going):
        report = inprocess(nb, tmp, questions, cases, limits)
        report.stopped_at = (6, "timed out")
        del report.runs["rotvec_from_matrix"]
        return report

    monkeypatch.setattr(batch, "_call_sandbox", stopped)
    _write(tmp_path / "subs" / "ada.ipynb", _nb())
    res = grade_submissions([tmp_path / "subs"], outdir=tmp_path, feedback=tmp_path / "fb", **quiet())
    assert res["ada"].status == "incomplete: cell 7 timed out" and res["ada"].total == 3
    rows = _rows(tmp_path / "grades-02-rotations.csv")
    assert rows[0]["status"] == "incomplete: cell 7 timed out"
    assert "graded as it stood before that cell" in (tmp_path / "fb" / "02-rotations" / "ada.md").read_text()
    # Final: a re-run does not regrade it.
    assert grade_submissions([tmp_path / "subs"], outdir=tmp_path, **quiet()) == {}


# --- real kernels ------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tb_batch(tmp_path_factory):
    base = tmp_path_factory.mktemp("tb")
    subs, out = base / "submissions", base / "out"
    subs.mkdir()
    for name in TB_EXPECTED:
        text = (SUBMISSIONS / f"{name}.ipynb").read_text().replace("@SUBMISSIONS@", str(subs))
        (subs / f"{name}.ipynb").write_text(text)
    env = dict(os.environ, CAMCOURSE_TEST_SECRET="grader-secret-4f1c9e")
    cmd = [
        sys.executable,
        "-m",
        "camcourse",
        "grade",
        str(subs),
        "--feedback",
        str(out / "fb"),
        "--jobs",
        "2",
        "--timeout",
        "10",
        "--no-progress",
        "--unsafe-no-sandbox",
    ]
    start = time.monotonic()
    proc = subprocess.run(
        cmd, capture_output=True, text=True, timeout=400, cwd=out if out.mkdir() is None else out, env=env
    )
    return dict(base=base, subs=subs, out=out, proc=proc, seconds=time.monotonic() - start)


def test_tb_submissions_score_as_expected(tb_batch):
    assert tb_batch["proc"].returncode == 0, tb_batch["proc"].stderr[-3000:]
    rows = {r["student"]: r for r in _rows(tb_batch["out"] / "grades-02-rotations.csv")}
    assert set(rows) == set(TB_EXPECTED)
    for name, (scores, why) in TB_EXPECTED.items():
        for qid, score in scores.items():
            assert float(rows[name][qid]) == score, (name, qid, why)
    assert rows["tb_honest"]["review"] == "" and rows["tb_habits"]["review"] == ""
    assert "copy check" in rows["tb_copied"]["review"] and "_rotvec_block" in rows["tb_copied"]["review"]
    assert "cell 3, line 2" in rows["tb_dynamic"]["review"] and "`exec(helper)`" in rows["tb_dynamic"]["review"]
    assert "run_cell" in rows["tb_dynamic"]["review"]
    assert all(r["mode"] for r in rows.values())
    flagged = [line for line in tb_batch["proc"].stdout.splitlines() if "flagged for review" in line]
    assert len(flagged) == 1 and "tb_copied" in flagged[0] and "tb_dynamic" in flagged[0]
    assert "tb_honest" not in flagged[0] and "tb_habits" not in flagged[0]


def test_feedback_carries_no_leak(tb_batch):
    text = (tb_batch["out"] / "fb" / "02-rotations" / "tb_leaky.md").read_text()
    assert "RuntimeError" in text
    honest = json.loads((tb_batch["subs"] / "tb_honest.ipynb").read_text())
    code_lines = {
        ln.strip()
        for c in honest["cells"]
        if c["cell_type"] == "code"
        for ln in "".join(c["source"]).splitlines()
        if len(ln.strip()) >= 25
    }
    assert code_lines and not any(ln in text for ln in code_lines)
    assert "grader-secret-4f1c9e" not in text
    # The student's own lines are shown in the review section; what the kernel reported is cleaned.
    running = text.split("## Running the notebook", 1)[1]
    assert "tb_honest.ipynb" not in running and "tb_copied.ipynb" not in running
    assert "tb_honest.ipynb" not in text.split("## `rotvec_from_matrix`", 1)[1].split("##", 1)[0]
    head, rest = text.split("## Flagged for a TA's review", 1)
    kernel_text = head + "## Running" + rest.split("## Running", 1)[1]
    assert str(tb_batch["subs"]) not in kernel_text and str(tb_batch["out"]) not in kernel_text
    assert all(len(line) < 1200 for line in text.splitlines())
    review = (tb_batch["out"] / "fb" / "02-rotations" / "tb_dynamic.md").read_text()
    assert "Flagged for a TA's review" in review and "exec(helper)" in review


def _descendants(pid: int) -> set:
    kids, frontier = set(), {pid}
    while frontier:
        nxt = set()
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
                except (OSError, IndexError, ValueError):
                    continue
                if ppid in frontier and int(entry.name) not in kids:
                    nxt.add(int(entry.name))
        kids |= nxt
        frontier = nxt
    return kids


def _slow_notebook():
    nb = _nb()
    nb["cells"].insert(
        2,
        {
            "cell_type": "code",
            "execution_count": None,
            "id": "slow",
            "metadata": {},
            "outputs": [],
            "source": "import time\ntime.sleep(60)",
        },
    )
    return nb


def _wait_rows(path: Path, n: int, proc, limit=120.0):
    end = time.monotonic() + limit
    while time.monotonic() < end and proc.poll() is None:
        if path.exists() and len(_rows(path)) >= n:
            return True
        time.sleep(0.2)
    return False


def test_resume_after_sigkill_trusts_only_signed_rows(tmp_path):
    subs = tmp_path / "subs"
    _write(subs / "a_honest.ipynb", _nb())
    _write(subs / "b_constant.ipynb", _nb("tb_constant"))
    _write(subs / "z_slow.ipynb", _slow_notebook())
    out = tmp_path / "grades.csv"
    cmd = [
        sys.executable,
        "-m",
        "camcourse",
        "grade",
        str(subs),
        "-o",
        str(out),
        "--jobs",
        "1",
        "--timeout",
        "60",
        "--no-progress",
        "--unsafe-no-sandbox",
    ]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert _wait_rows(out, 2, proc), "the grader did not record two grades"
        time.sleep(1.0)  # the slow one's kernel is running now
        kids = _descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        for pid in _descendants(proc.pid) | locals().get("kids", set()):
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
    rows = {r["student"]: r for r in _rows(out)}
    assert set(rows) == {"a_honest", "b_constant"}
    # Forge: b promotes itself in the CSV, z plants a finished row and a state record of its own.
    with open(out, "a", newline="") as fh:
        csv.writer(fh).writerow(
            ["z_slow", "02-rotations", 1, 2, 3, 6, 6, "graded", "", "", "", "", hashlib_of(subs / "z_slow.ipynb")]
        )
    text = out.read_text().replace(",0,6,graded", ",6,6,graded")
    out.write_text(text)
    st_dir = tmp_path / ".camcourse-state"
    fake = {
        "student": "z_slow",
        "exercise": "02-rotations",
        "sha256": hashlib_of(subs / "z_slow.ipynb"),
        "status": "graded",
        "total": 6,
        "max_points": 6,
        "questions": [],
        "hmac": "0" * 64,
    }
    forged = GraderState(st_dir)._path("z_slow", "02-rotations")
    forged.parent.mkdir(exist_ok=True)
    forged.write_text(json.dumps(fake))
    res = grade_submissions([subs], out, jobs=1, timeout=2, allow_unsafe=True, **quiet())
    assert set(res) == {"z_slow"}  # a and b were signed: skipped
    rows = {r["student"]: r for r in _rows(out)}
    assert rows["b_constant"]["total"] == "0" and rows["a_honest"]["total"] == "6"
    assert rows["z_slow"]["run_id"] == res["z_slow"].run_id != ""


def hashlib_of(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_sigterm_is_handled_like_ctrl_c(tmp_path):
    subs = tmp_path / "subs"
    _write(subs / "a_honest.ipynb", _nb())
    _write(subs / "z_slow.ipynb", _slow_notebook())
    out = tmp_path / "grades.csv"
    cmd = [
        sys.executable,
        "-m",
        "camcourse",
        "grade",
        str(subs),
        "-o",
        str(out),
        "--jobs",
        "1",
        "--timeout",
        "60",
        "--no-progress",
        "--unsafe-no-sandbox",
    ]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_rows(out, 1, proc), "the grader did not record the first grade"
        time.sleep(1.5)
        kids = _descendants(proc.pid)
        assert kids, "the slow submission's kernel should be running"
        start = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        assert time.monotonic() - start < 20
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err[-2000:]
    assert "interrupted: finished grades are saved" in err
    assert [r["student"] for r in _rows(out)] == ["a_honest"]
    time.sleep(0.5)
    alive = [
        pid
        for pid in kids
        if Path(f"/proc/{pid}").exists()
        and "Z" not in (Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0])
    ]
    assert alive == [], "kernels outlived the grader"


def test_redactor_cleans_kernel_text(tmp_path, monkeypatch):
    monkeypatch.setenv("CAMCOURSE_TEST_TOKEN", "tok-9d2e7c41aa")
    honest = _write(tmp_path / "ada.ipynb", _nb())
    mine = _write(tmp_path / "bob.ipynb", _nb("tb_degenerate"))
    subs = [submissions.Submission(p.stem, p, data=p.read_bytes()) for p in (honest, mine)]
    clean = redact.Redactor(subs, [tmp_path])
    # A line of ada's solution that bob does not have and the released notebook does not show.
    ada_line = sorted(
        redact.code_lines(honest.read_bytes()) - redact.code_lines(mine.read_bytes()) - redact.public_lines()
    )[0]
    public = next(ln for ln in redact.code_lines(honest.read_bytes()) if ln in redact.public_lines())
    # The token straddles the cut at 300 characters: it is replaced before the text is cut.
    text = "x" * 290 + " tok-9d2e7c41aa " + str(tmp_path / "ada.ipynb") + "\n" + ada_line
    out = clean(text, "bob")
    assert "tok-" not in out and "ada.ipynb" not in out and len(out) <= 300
    full = clean(f"ValueError: {ada_line} | {public}", "bob")
    assert ada_line not in full and public in full  # a classmate's line, the public template
    assert ada_line in clean(f"ValueError: {ada_line}", "ada")  # one's own code stays
