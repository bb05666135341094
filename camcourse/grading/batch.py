"""``camcourse grade``: grade a batch of submitted notebooks, outside the students' reach.

For every submission (found recursively, any case of ``.ipynb``; see
:func:`~camcourse.grading.submissions.collect_submissions` for how the student
id is read from the path):

1. the file is read once, before any student code runs, and parsed; a file
   that is not a notebook scores zero with the reason;
2. the exercise is read from the notebook's metadata (``camcourse.exercise``,
   written by ``camcourse release``), or guessed from its ``check`` calls;
3. the code is read statically (:mod:`.static`): a forbidden import zeroes the
   questions concerned; code that cannot be proven harmless, and near-copies
   of the library (:mod:`.copycheck`), flag the row for a TA's review;
4. hidden inputs are drawn in this process from a seed derived from a secret
   per-run key (kept in the grader's private state, never shown; the feedback
   names the run id), and every expected output is computed *before* the
   kernel starts. The notebook runs in a sandboxed kernel (:mod:`.sandbox`)
   which returns the functions' outputs on those inputs; they are judged
   here (:mod:`.judge`);
5. the result is signed and stored in the grader's private state
   (:mod:`.state`); the grades CSV and the feedback files (:mod:`.report`),
   the written-answer review files and the gradebook (:mod:`.gradebook`) are
   rendered from that state, so a re-run skips exactly the submissions the
   grader itself recorded with the same SHA-256, whatever was written into
   the CSV meanwhile.

A cell that times out or kills the kernel stops the run there by default (the
row's status says ``incomplete: cell 7 timed out``; only what ran before it
counts, as Restart & Run All would show); ``keep_going`` grades the rest.
Submissions run ``jobs`` at a time; a progress bar shows the batch; Ctrl-C and
SIGTERM stop it with every finished grade saved.

This module is the orchestration; each step lives in its own module
(:mod:`.submissions`, :mod:`.judge`, :mod:`.redact`, :mod:`.report`,
:mod:`.sandbox`, :mod:`.gradebook`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import queue
import shutil
import signal
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from .. import _validate as v
from . import sandbox
from ._files import csv_safe
from ._files import fmt_number as _num
from .gradebook import load_policy, render_gradebook
from .grades import FINAL_STATUSES, QuestionGrade, SubmissionGrade
from .judge import expected_outputs, is_degenerate, judge_question
from .redact import TEXT_LIMIT, Redactor
from .registry import migrate_record, questions_for
from .report import ReportWriter, feedback_markdown
from .state import GraderState, StateError
from .static import analyze_notebook, forbidden_reasons, review_reasons
from .submissions import Submission, collect_submissions, guess_exercise, written_answers

__all__ = [
    "QuestionGrade",
    "SubmissionGrade",
    "GradeResults",
    "grade_submissions",
    "grade_main",
    "collect_submissions",
    "feedback_markdown",
    "csv_safe",
    "is_degenerate",
]


class GradeResults(dict):
    """Student id to :class:`SubmissionGrade`; ``outputs`` lists the files written, ``missing`` the roster gaps."""

    outputs: list = []
    missing: dict = {}


class Terminated(KeyboardInterrupt):
    """SIGTERM during a batch: handled exactly like Ctrl-C (finished grades kept, kernels killed)."""


# ---------------------------------------------------------------------------
# One submission
# ---------------------------------------------------------------------------


def _read_notebook(sub: Submission, grade: SubmissionGrade):
    """The parsed notebook and its exercise, or ``None`` with ``grade`` made final (status and reason)."""
    import nbformat

    try:
        text = sub.data.decode("utf-8")
        nb = nbformat.reads(text, as_version=4)
        if not isinstance(nb.get("cells"), list):
            raise ValueError("no cells")
    except Exception as exc:
        grade.status = "invalid notebook"
        grade.notes.append(
            f"the file is not a readable Jupyter notebook ({type(exc).__name__}: "
            f"{' '.join(str(exc).split())[:200]}); nothing could be graded"
        )
        return None
    exercise = guess_exercise(nb)
    if exercise is None:
        grade.status = "unknown exercise"
        grade.notes.append(
            "the notebook does not say which exercise it answers (no camcourse metadata "
            "and no recognizable check(...) calls)"
        )
        return None
    grade.exercise = exercise
    return nb


def _prepare(sub: Submission, secret: bytes):
    """Parse and check a submission; returns (grade, prepared) with prepared None for a final grade."""
    grade = SubmissionGrade(
        sub.student, sub.sha256, source=sub.source, submitted=sub.submitted, late_flag=sub.late_flag
    )
    nb = _read_notebook(sub, grade)
    if nb is None:
        return grade, None
    exercise = grade.exercise
    questions = questions_for(exercise)
    cases = {
        q.id: q.cases(hidden=True, seed=GraderState.derive_seed(secret, sub.student, exercise, q.id)) for q in questions
    }
    # Every expected output exists before the kernel starts: nothing the kernel does can change it.
    expected = {q.id: expected_outputs(q, cases[q.id]) for q in questions}
    findings, problems = analyze_notebook(nb)
    grade.notes += problems
    static = {q.id: forbidden_reasons(findings, q.forbidden) for q in questions}
    grade.review += ["static check: " + r for r in review_reasons(findings)]
    try:
        from .copycheck import copy_flags

        grade.review += ["copy check: " + f for f in copy_flags(nb, questions)]
    except Exception as exc:  # pragma: no cover - a flag is never worth a lost grade
        grade.notes.append(f"(the copy check could not run: {type(exc).__name__})")
    grade.written = written_answers(nb)
    # Cells never need outputs or widget state to run; dropping them keeps the kernel's input small.
    for cell in nb.cells:
        if cell.get("cell_type") == "code":
            cell["outputs"] = []
            cell["execution_count"] = None
    return grade, (nb, questions, cases, expected, static)


def _call_sandbox(nb, tmp, questions, cases, limits, aborted, mode, keep_going):
    # One seam for tests that stand in for the kernel.
    return sandbox.run_submission(nb, tmp, questions, cases, limits, aborted, mode=mode, keep_going=keep_going)


def _stop_status(grade: SubmissionGrade, report, keep_going: bool) -> None:
    """The row's status and note when a cell timed out or killed the kernel."""
    if grade.status != "graded":
        return
    if keep_going and not report.stopped_at and report.incidents:
        index, reason = report.incidents[0]
        grade.status = f"incomplete: cell {int(index) + 1} {reason} (later cells run: --keep-going)"
    elif report.stopped_at:
        index, reason = report.stopped_at
        grade.status = f"incomplete: cell {int(index) + 1} {reason}"
        grade.notes.append(
            f"cell {int(index) + 1} {reason}: "
            + (
                "the cells after it were run anyway (--keep-going)"
                if keep_going
                else "the notebook was graded as it stood before that cell (later cells were not run), "
                "as Restart & Run All would show"
            )
        )


def _grade_one(
    sub, prepared, grade, limits, aborted, tmp_root, mode=None, keep_going=False, clean=None
) -> SubmissionGrade:
    nb, questions, cases, expected, static = prepared
    clean = clean or (lambda text, student=None: " ".join(str(text).split())[:TEXT_LIMIT])
    tmp = Path(tempfile.mkdtemp(prefix=f"k{hashlib.sha256(sub.student.encode()).hexdigest()[:6]}-", dir=tmp_root))
    try:
        # Questions zeroed statically are still run (their outputs are ignored), so that the
        # notebook's behaviour is reported in full.
        report = _call_sandbox(nb, tmp, questions, cases, limits, aborted, mode, keep_going)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    grade.notes += [clean(n, sub.student) for n in report.log]
    if not report.started:
        # The sandbox itself failed (not the student's code): leave it to be re-run.
        grade.status = "not run"
    _stop_status(grade, report, keep_going)
    if report.output_bytes > 2**20:
        grade.notes.append(
            f"the notebook printed {report.output_bytes / 2**20:.1f} MB of output (ignored by the grader)"
        )
    if report.kernels > 1:
        grade.notes.append(f"{report.kernels} kernels were needed (a fresh one after each death)")
    grade.questions = [
        judge_question(
            q, cases[q.id], expected[q.id], report.runs.get(q.id), static[q.id], lambda t: clean(t, sub.student)
        )
        for q in questions
    ]
    return grade


# ---------------------------------------------------------------------------
# The batch
# ---------------------------------------------------------------------------


def _default_secret(seed):
    return hashlib.sha256(f"camcourse fixed seed {int(seed)}".encode()).digest()


def _check_options(jobs, timeout, memory_gb, late_penalty, deadlines, flags: dict) -> tuple:
    """The numeric options checked (``(jobs, timeout, memory_gb, late_penalty)``), before any grading."""
    checked = (
        v.as_int_at_least(jobs, 1, "jobs"),
        v.as_positive_scalar(timeout, "timeout"),
        v.as_positive_scalar(memory_gb, "memory_gb"),
        v.as_scalar_in_range(late_penalty, "late_penalty (percent per day)", 0, 100),
    )
    for name, value in flags.items():
        v.as_bool(value, name)
    if deadlines:
        load_policy(None, deadlines)  # a malformed deadline fails before any grading
    return checked


def _read_submissions(paths, only) -> tuple:
    """``(everyone, to_consider)``: every submission found, read and hashed, and those ``only`` names."""
    everyone = collect_submissions(paths)
    subs = everyone
    if only:
        wanted = set(only)
        unknown = wanted - {s.student for s in subs}
        if unknown:
            raise ValueError(f"only names students with no submission here: {', '.join(sorted(unknown))}")
        subs = [s for s in subs if s.student in wanted]
    # Every file is read once, before any student code runs; the others too with --only,
    # so that their code is recognised if a kernel's message quotes it.
    for s in everyone:
        s.data = s.path.read_bytes()
        s.sha256 = hashlib.sha256(s.data).hexdigest()
    return everyone, subs


def _signed_records(state: GraderState) -> tuple:
    """The state's signed records, with today's question ids (an old state keeps its points), and the rejected count."""
    records, rejected = state.records()
    return [migrate_record(r) for r in records], rejected


def _still_to_grade(state: GraderState, subs, force: bool, say) -> tuple:
    """``(records, todo)``: the state's signed records, and the submissions no final record covers."""
    records, rejected = _signed_records(state)
    if rejected:
        say(
            f"ignored {rejected} result file(s) in {state.root} not signed by this grader; "
            "those submissions are graded again"
        )
    done = {
        (r["student"], r.get("sha256"))
        for r in records
        if r.get("status") in FINAL_STATUSES or str(r.get("status", "")).startswith("incomplete:")
    }
    return records, [s for s in subs if force or (s.student, s.sha256) not in done]


def _select_mode(allow_unsafe: bool, say):
    mode = sandbox.select_mode(allow_unsafe)  # raises with a clear message
    say(mode.summary)
    if mode.warning:
        say(mode.warning)
    return mode


def _prepare_all(todo, secret: bytes, run_id: str, mode_name: str) -> list:
    prepared = []
    for sub in todo:
        try:
            grade, prep = _prepare(sub, secret)
        except Exception as exc:  # a grader bug must not lose the rest of the batch
            grade, prep = SubmissionGrade(sub.student, sub.sha256, status="grader error", source=sub.source), None
            grade.notes.append(f"internal grader error: {type(exc).__name__}: {exc}")
        grade.run_id, grade.mode = run_id, mode_name
        prepared.append((sub, grade, prep))
    return prepared


def _one_per_exercise(prepared: list) -> list:
    """One submission per (student, exercise): in a student's folder the newest notebook wins."""
    by_key: dict = {}
    for item in prepared:
        sub, grade, _ = item
        key = (grade.student, grade.exercise)
        if grade.exercise and key in by_key:
            other = by_key[key]
            keep, drop = (item, other) if (sub.submitted or "") >= (other[0].submitted or "") else (other, item)
            by_key[key] = keep
            keep[1].notes.append(
                f"{drop[0].path.name} was also submitted for this exercise; the newer {keep[0].path.name} was graded"
            )
        else:
            by_key.setdefault(key if grade.exercise else (grade.student, str(sub.path)), item)
    return list(by_key.values())


@dataclasses.dataclass(frozen=True)
class _BatchSettings:
    """What every job of a batch shares."""

    limits: sandbox.KernelLimits
    mode: sandbox.SandboxMode
    keep_going: bool
    jobs: int
    redact: Redactor
    tmp_root: str


class _Batch:
    """The running batch: parallel jobs, one unprivileged user per job slot, results recorded as they finish."""

    def __init__(self, settings: _BatchSettings, state: GraderState, records: list, out: ReportWriter):
        self.settings = settings
        self.state = state
        self.out = out
        self.results = GradeResults()
        self.aborted = threading.Event()
        self.current = {(r["student"], r.get("exercise") or ""): r for r in records}
        limits = settings.limits
        # Inside a sandbox everything a kernel starts dies with its PID namespace; killing by uid
        # is only for unsandboxed kernels (it would also hit other batches' kernels of that uid).
        self.dropping = limits.user is not None and not settings.mode.sandboxed and sandbox.can_drop_privileges()
        self.slots = queue.SimpleQueue()
        for slot in range(settings.jobs):
            self.slots.put(slot)

    def work(self, item) -> SubmissionGrade:
        sub, grade, prep = item
        start = time.monotonic()
        if prep is None:
            return grade
        s = self.settings
        slot = self.slots.get()
        slot_limits = dataclasses.replace(s.limits, user=sandbox.slot_user(s.limits.user, slot))
        try:
            grade = _grade_one(sub, prep, grade, slot_limits, self.aborted, s.tmp_root, s.mode, s.keep_going, s.redact)
        finally:
            if self.dropping:
                sandbox.kill_user_processes(slot_limits.user)
            self.slots.put(slot)
        grade.seconds = time.monotonic() - start
        return grade

    def record(self, grade: SubmissionGrade) -> None:
        # A changed file of the same student replaces what that file gave before.
        for key, r in list(self.current.items()):
            if (
                r["student"] == grade.student
                and r.get("source") == grade.source
                and (r.get("exercise") or "") != (grade.exercise or "")
            ):
                self.state.delete(r["student"], r.get("exercise") or "")
                del self.current[key]
        rec = self.state.save(grade.record())
        self.current[(grade.student, grade.exercise or "")] = rec
        key = grade.student if grade.student not in self.results else f"{grade.student} ({grade.exercise})"
        self.results[key] = grade
        self.out.render(list(self.current.values()), only=rec)

    def run(self, jobs_list: list, bar, say) -> None:
        """Grade ``jobs_list`` in parallel; Ctrl-C (or SIGTERM) kills every kernel and re-raises."""
        pool = ThreadPoolExecutor(max_workers=self.settings.jobs)
        try:
            futures = {pool.submit(self.work, item): item for item in jobs_list}
            for fut in as_completed(futures):
                sub, pre_grade, _ = futures[fut]
                try:
                    grade = fut.result()
                except Exception as exc:  # a grader bug must not lose the rest of the batch
                    grade = pre_grade
                    grade.status = "grader error"
                    grade.notes.append(f"internal grader error: {type(exc).__name__}: {exc}")
                self.record(grade)
                bar.set_postfix_str(f"{grade.student}: {_num(grade.total)}/{_num(grade.max_points)}")
                bar.update(1)
        except KeyboardInterrupt:
            self.aborted.set()
            pool.shutdown(wait=False, cancel_futures=True)
            sandbox.kill_all()
            say("interrupted: finished grades are saved; run again to grade the rest")
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _on_sigterm(signum, frame):
    raise Terminated


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM handled like Ctrl-C while the batch runs (only the main thread may set it)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old_term = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old_term)


def grade_submissions(
    paths,
    output=None,
    feedback=None,
    *,
    jobs: int = 1,
    timeout: float = 60.0,
    memory_gb: float = 2.0,
    progress: bool = True,
    seed: int | None = None,
    budget: float | None = None,
    state=None,
    only=None,
    force: bool = False,
    keep_going: bool = False,
    allow_unsafe: bool = True,
    roster=None,
    deadlines=None,
    late_penalty: float = 10.0,
    review_dir=None,
    gradebook=None,
    canvas=None,
    outdir=None,
    log=None,
) -> dict:
    """Grade notebooks; write the grades CSV, feedback, review files and gradebook from the signed state.

    Parameters
    ----------
    paths : list of str or Path
        Submitted notebooks, or folders searched recursively (see :func:`~camcourse.grading.submissions.collect_submissions`).
    output : str or Path, optional
        One CSV for every (student, exercise) row of the state. Default: one
        ``grades-<exercise>.csv`` per exercise in ``outdir``.
    feedback : str or Path, optional
        Folder for the per-student Markdown feedback, ``<exercise>/<student>.md``.
    jobs : int
        Submissions graded in parallel.
    timeout : float
        Wall-clock seconds per cell (and per question's hidden run).
    memory_gb : float
        Memory cap of each kernel.
    progress : bool
        Show a progress bar on stderr.
    seed : int, optional
        Fix the hidden inputs (tests, reproducing a run); default: a secret per run.
    budget : float, optional
        Wall-clock seconds for a whole submission (default ``10 * timeout + 30``).
    state : str or Path, optional
        The grader's private state directory (default ``<outdir>/.camcourse-state``).
    only : list of str, optional
        Grade only these students.
    force : bool
        Regrade even submissions already recorded with the same content.
    keep_going : bool
        Run the cells after one that timed out or killed the kernel (default: stop there).
    allow_unsafe : bool
        Grade without a sandbox when none can be built (``--unsafe-no-sandbox``).
    roster, deadlines, late_penalty, review_dir, gradebook, canvas
        The TA's gradebook options (:func:`camcourse.grading.gradebook.render_gradebook`).
    outdir : str or Path, optional
        Folder of the default outputs (default: that of ``output``, else the current one).
    log : callable, optional
        Where messages for the TA go (default: ``print`` to stderr).

    Returns
    -------
    dict
        Student id (``student (exercise)`` for a second exercise of the same student) to
        :class:`SubmissionGrade`, for the submissions graded in this run.
    """
    from tqdm.auto import tqdm

    say = log or (lambda msg: tqdm.write(msg, file=sys.stderr))
    jobs, timeout, memory_gb, late_penalty = _check_options(
        jobs,
        timeout,
        memory_gb,
        late_penalty,
        deadlines,
        {"progress": progress, "force": force, "keep_going": keep_going, "allow_unsafe": allow_unsafe},
    )
    budget = None if budget is None else v.as_positive_scalar(budget, "budget")
    output = Path(output).absolute() if output else None
    outdir = Path(outdir).absolute() if outdir else (output.parent if output else Path.cwd())
    feedback_dir = Path(feedback).absolute() if feedback else None
    state = GraderState(Path(state) if state else outdir / ".camcourse-state")
    everyone, subs = _read_submissions(paths, only)
    mode = _select_mode(allow_unsafe, say)

    records, todo = _still_to_grade(state, subs, force, say)
    if len(todo) < len(subs):
        say(f"skipping {len(subs) - len(todo)} submission(s) already graded (recorded in {state.root})")
    run_id, secret = state.new_run() if todo else ("", b"")
    if seed is not None:
        secret = _default_secret(seed)
    jobs_list = _one_per_exercise(_prepare_all(todo, secret, run_id, mode.name))
    bar = tqdm(total=len(jobs_list), disable=not progress, unit="notebook", desc="grading", file=sys.stderr)

    tmp_root = tempfile.mkdtemp(prefix="cg-")
    os.chmod(tmp_root, 0o711)  # kernels running as another user must reach their own folder
    hidden = [state.root, outdir, feedback_dir, review_dir] + [str(Path(p).absolute()) for p in paths]
    redact = Redactor(everyone, hidden)
    limits = sandbox.KernelLimits(timeout=float(timeout), memory=int(memory_gb * 2**30), budget=budget)
    settings = _BatchSettings(limits, mode, keep_going, jobs, redact, tmp_root)
    out = ReportWriter(output, outdir, feedback_dir)
    batch = _Batch(settings, state, records, out)
    try:
        with _sigterm_as_interrupt():
            batch.run(jobs_list, bar, say)
    finally:
        # Render everything once more from the signed records: whatever anyone wrote over
        # these files meanwhile is replaced by the grader's own.
        final, _ = _signed_records(state)
        out.render(final)
        bar.close()
        shutil.rmtree(tmp_root, ignore_errors=True)
    book = dict(outdir=outdir, roster=roster, deadlines=deadlines, late_penalty=late_penalty, review_dir=review_dir)
    book.update(gradebook=gradebook, canvas=canvas, state=state, say=say)
    summary = render_gradebook(final, submitted_students={s.student for s in everyone}, **book)
    return _results(batch, out, summary)


def _results(batch: _Batch, out: ReportWriter, summary: dict) -> GradeResults:
    results = batch.results
    results.outputs = sorted(map(str, out.written)) + [
        str(summary[k]) for k in ("gradebook", "long", "canvas") if k in summary
    ]
    results.missing = summary["missing"]
    return results


def _grade_arguments(args) -> dict:
    """``grade_submissions``'s keyword arguments from the parsed command line."""
    deadlines = {}
    for spec in getattr(args, "deadline", None) or []:
        ex, sep, when = spec.rpartition("=") if "=" in spec else ("", "", spec)
        deadlines[ex or "*"] = when
    return dict(
        jobs=args.jobs,
        timeout=args.timeout,
        memory_gb=args.memory_gb,
        progress=not args.no_progress,
        seed=getattr(args, "seed", None),
        state=getattr(args, "state", None),
        only=getattr(args, "only", None),
        force=getattr(args, "force", False),
        keep_going=getattr(args, "keep_going", False),
        allow_unsafe=getattr(args, "unsafe_no_sandbox", False),
        roster=getattr(args, "roster", None),
        deadlines=deadlines or None,
        late_penalty=getattr(args, "late_penalty", 10.0),
        review_dir=getattr(args, "review_dir", None),
        gradebook=getattr(args, "gradebook", None),
        canvas=getattr(args, "canvas", None),
    )


def grade_main(args) -> int:
    """Entry point of ``camcourse grade`` (arguments parsed by :mod:`camcourse.cli`)."""
    try:
        results = grade_submissions(args.submissions, args.output, args.feedback, **_grade_arguments(args))
    except (ValueError, StateError) as exc:
        print(f"camcourse grade: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # no sandbox could be built (see --unsafe-no-sandbox)
        print(f"camcourse grade: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:
        return 143
    except KeyboardInterrupt:
        return 130
    bad = sorted((k, g.status) for k, g in results.items() if g.status != "graded")
    print(f"graded {len(results)} submission(s); wrote " + ", ".join(getattr(results, "outputs", [])))
    if bad:
        print(f"{len(bad)} could not be graded normally:")
        for name, status in bad:
            print(f"  {name}: {status}")
    flagged = sorted(k for k, g in results.items() if g.review)
    if flagged:
        print(f"{len(flagged)} flagged for review (see the review column and their feedback): " + ", ".join(flagged))
    # A grader error is the grader's fault, not the student's: a script (or CI) must notice.
    return 1 if any(status == "grader error" for _, status in bad) else 0
