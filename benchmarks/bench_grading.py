"""Speed of ``camcourse grade``: seconds per submission, alone and in a batch of 50 with ``--jobs 2``.

The peer is plain ``nbclient`` executing the same notebook in an ordinary
kernel (no sandbox, no hidden checks): the ratio is what the sandbox, the
static check, the hidden inputs and the comparison cost on top of simply
running the notebook. The target of the issue is at most 2 s per submission.

Run: ``.venv/bin/python benchmarks/bench_grading.py`` (about a minute).
"""

from __future__ import annotations

import shutil
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ROOT / "exercises" / "source"
BATCH = 50
JOBS = 2


def _plain_nbclient(path: Path) -> float:
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    start = time.perf_counter()
    NotebookClient(
        nb, timeout=60, kernel_name="python3", allow_errors=True, resources={"metadata": {"path": str(path.parent)}}
    ).execute()
    return time.perf_counter() - start


def _grade(paths, out: Path, jobs: int) -> float:
    from camcourse.grading.batch import grade_submissions

    start = time.perf_counter()
    grades = grade_submissions(
        paths, out / "grades.csv", out / "feedback", jobs=jobs, timeout=60, progress=False, log=lambda msg: None
    )
    seconds = time.perf_counter() - start
    bad = [g.student for g in grades.values() if g.total != g.max_points]
    if bad:
        raise SystemExit(f"benchmark submissions lost points: {bad}")
    return seconds


def _grader_side(sources, work: Path) -> tuple:
    """Seconds of the grader's own work per submission (no kernel), and per record rendered."""
    from camcourse.grading import batch, report, submissions
    from camcourse.grading.state import GraderState

    subs = []
    for src in sources:
        data = src.read_bytes()
        subs.append(submissions.Submission(src.stem, src, data=data, sha256="x", source=str(src)))
    batch._prepare(subs[0], b"k" * 32)  # imports (IPython's transformer) once
    start = time.perf_counter()
    reps = 3
    for _ in range(reps):
        for sub in subs:
            batch._prepare(sub, b"k" * 32)
    prepare = (time.perf_counter() - start) / (reps * len(subs))
    st = GraderState(work / "state")
    recs = []
    for i in range(200):
        g = batch.SubmissionGrade(
            f"student{i:03d}", "0" * 64, exercise="02-rotations", questions=[batch.QuestionGrade("skew", 1, 1, 8, 8)]
        )
        recs.append(st.save(g.record()))
    out = report.ReportWriter(None, work / "render", work / "render" / "fb")
    start = time.perf_counter()
    records, _ = st.records()
    out.render(records)
    render = (time.perf_counter() - start) / len(recs)
    return prepare, render


def main() -> None:
    sources = sorted(SOURCES.glob("*.ipynb"))
    work = Path(tempfile.mkdtemp(prefix="bench-grading-"))
    try:
        # Warm-up: imports of the grader and first kernel start-up are not what is measured.
        _grade([sources[0]], work / "warm", 1)

        # Three exercises alone (optics, rotations, calibration: the smallest and the largest).
        picked = [sources[0], sources[1], sources[3]]
        single = [_grade([src], work / f"single{i}", 1) for i, src in enumerate(picked)]
        peer = [_plain_nbclient(src) for src in picked[:2]]

        batch_dir = work / "batch"
        batch_dir.mkdir()
        for i in range(BATCH):
            shutil.copy(sources[i % len(sources)], batch_dir / f"student{i:03d}.ipynb")
        batch = _grade([batch_dir], work / "batch-out", JOBS)
        t1 = statistics.median(single)
        tp = statistics.median(peer)
        rows = [
            ("one submission alone (median of 3 exercises), s", t1, tp),
            (f"batch of {BATCH}, --jobs {JOBS}: total, s", batch, tp * BATCH / JOBS),
            (f"batch of {BATCH}, --jobs {JOBS}: per submission, s", batch / BATCH, tp / JOBS),
        ]
        print(f"{'name':58s} {'camcourse':>10s} {'peer':>10s} {'ratio':>7s}")
        for name, ours, theirs in rows:
            print(f"{name:58s} {ours:10.2f} {theirs:10.2f} {ours / theirs:7.2f}")
        print(
            "peer: plain nbclient running the same notebook (batch figures: peer time scaled to "
            f"{BATCH} notebooks on {JOBS} jobs); target: <= 2 s per submission"
        )
        from camcourse.grading.sandbox import select_mode

        print(f"sandbox mode: {select_mode(True).name}")
        prepare, render = _grader_side(sources, work)
        print(
            f"{'grader side per submission (parse, static + copy check, inputs, expected), ms':58s} "
            f"{1000 * prepare:10.1f}"
        )
        print(f"{'state + CSV + feedback rendered per record (200 records), ms':58s} {1000 * render:10.2f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
