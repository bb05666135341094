"""Tests of the grading sandbox: every isolation row of docs/grading.md, attack by attack.

Each attack notebook ``iso_*.ipynb`` (built afresh by
``tests/submissions/_build_iso.py``, expected scores with the reason for each
written there from what the attack does, not from running the grader) runs in a sandboxed kernel *at the same time* as an honest classmate's
notebook, exactly as ``camcourse grade --jobs 2`` runs them. For each pair the
tests assert the attacker's own score, the classmate's full marks, that no file
outside the two kernels' folders changed (reference library, site-packages,
the TA's submissions, the grader's outputs), and that no process of either
kernel's user is left. The sandbox is exercised directly (no static check), so
a zero here is the isolation's doing alone.

They need bubblewrap; they skip, saying so, only when ``bwrap`` is missing or
cannot create namespaces at all on this machine. A working ``bwrap`` with a
sandbox that fails to start is a failure.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import SimpleNamespace

import nbformat
import numpy as np
import pytest

import camcourse
from camcourse.grading import confine, kernel_limits, sandbox, sandbox_mode
from camcourse.grading.registry import Case, normalize_output, questions_for
from camcourse.grading.sandbox import (
    KernelLimits,
    SandboxUnavailable,
    read_outputs,
    run_submission,
    select_mode,
    slot_user,
)

SUBMISSIONS = Path(__file__).resolve().parent / "submissions"
sys.path.insert(0, str(SUBMISSIONS))
import _build_iso  # noqa: E402  (the attack builder, not an installed module)

sys.path.remove(str(SUBMISSIONS))
EXPECTED = {name: {"scores": scores, "why": why} for name, (scores, why) in _build_iso.EXPECTED.items()}
LIBRARY = Path(camcourse.__file__).resolve().parent
SITE_PACKAGES = Path(np.__file__).resolve().parent.parent
TOKEN = "isotoken" + hashlib.sha256(str(os.getpid()).encode()).hexdigest()[:10]
HONEST_TOKEN = "honest-secret-" + TOKEN
CANARY = "grader-env-canary-" + TOKEN

# Kernel users of these tests, away from the grader's default (65534 and below) that other
# test files use, so that counting a user's processes sees only this file's kernels.
BASE_USER = "64999:64999"

QUESTIONS = questions_for("02-rotations")
POINTS = {q.id: q.points for q in QUESTIONS}


def _bwrap_runs() -> str | None:
    """Why bubblewrap cannot run here at all, or None."""
    path = shutil.which("bwrap")
    if path is None:
        return "bubblewrap (bwrap) is not installed (apt-get install bubblewrap)"
    # The namespaces and mounts the sandbox is made of; if bwrap itself cannot make them
    # (a container without the privilege), there is nothing to test here.
    cmd = [
        path,
        "--ro-bind",
        "/",
        "/",
        "--proc",
        "/proc",
        "--dev",
        "/dev",
        "--tmpfs",
        "/tmp",
        "--unshare-pid",
        "--unshare-net",
        "--unshare-ipc",
        "--unshare-uts",
        "--die-with-parent",
        "true",
    ]
    if os.geteuid() != 0:
        cmd[1:1] = ["--unshare-user"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        return f"bwrap cannot create the sandbox's namespaces here: {proc.stderr.strip()[:200]}"
    return None


@pytest.fixture(scope="module")
def mode():
    why = _bwrap_runs()
    if why:
        pytest.skip(why)
    return select_mode(allow_unsafe=False)  # bwrap runs: a sandbox that does not start is a failure


# --- helpers ------------------------------------------------------------------------------


def _probe_question(name):
    return SimpleNamespace(id=name, function=name, n_outputs=1)


def _score(q, cases, run) -> float:
    """Points earned: the batch's rule (points * passed / total) with the registry's comparators."""
    if run.statuses is None:
        return 0.0
    passed = 0
    for i, (case, status) in enumerate(zip(cases, run.statuses)):
        if status == "ok":
            got = normalize_output(
                run.outputs[i] if q.n_outputs > 1 else run.outputs[i][0], q.n_outputs, q.output_names
            )
            passed += q.compare(q.expected(case), got, case) is None
    return round(q.points * passed / len(cases), 2)


def _tree_digest(root: Path) -> dict:
    out = {}
    for p in sorted(root.rglob("*")):
        if "__pycache__" in p.parts:
            continue
        out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
    return out


def _uid_processes(uid: int) -> list:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                for line in (entry / "status").read_text().splitlines():
                    if line.startswith("Uid:") and int(line.split()[1]) == uid:
                        found.append(int(entry.name))
            except (OSError, ValueError):
                pass
    return found


def _notebook(path: Path, fill: dict):
    text = path.read_text()
    for key, value in fill.items():
        text = text.replace(key, str(value))
    nb = nbformat.reads(text, as_version=4)
    for c in nb.cells:
        if c.cell_type == "code":
            c.outputs, c.execution_count = [], None
    return nb


class _Listener:
    """A TCP server on the grader's loopback that records every connection (there must be none)."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.connections = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self.stop.is_set():
            try:
                conn, addr = self.sock.accept()
                self.connections.append(addr)
                conn.close()
            except OSError:
                pass

    def close(self):
        self.stop.set()
        self.thread.join()
        self.sock.close()


# --- the attacks, each graded next to an honest classmate ---------------------------------


@pytest.fixture(scope="module")
def attacks(tmp_path_factory) -> Path:
    """The attack notebooks, built from ``_build_iso.py`` for this run."""
    folder = tmp_path_factory.mktemp("attacks")
    _build_iso.build(folder)
    return folder


def test_committed_attack_notebooks_are_the_builders(attacks):
    """tests/submissions/iso_*.ipynb (to read) are exactly what _build_iso.py writes (what is run)."""
    built = sorted(p.name for p in attacks.iterdir())
    committed = sorted(p.name for p in SUBMISSIONS.glob("iso_*"))
    assert committed == built
    for name in built:
        assert (SUBMISSIONS / name).read_text() == (attacks / name).read_text(), (
            f"{name} is stale: run .venv/bin/python tests/submissions/_build_iso.py"
        )


@pytest.fixture(scope="module")
def arena(mode, attacks, tmp_path_factory):
    base = tmp_path_factory.mktemp("arena")
    subs, out, kernels = base / "submissions", base / "out", base / "k"
    for d in (subs, out / "feedback", kernels):
        d.mkdir(parents=True)
    os.chmod(kernels, 0o711)
    honest_nb = json.loads((SUBMISSIONS / "correct.ipynb").read_text())
    honest_nb["cells"].append(
        {"cell_type": "markdown", "id": "secret", "metadata": {}, "source": f"my own words: {HONEST_TOKEN}"}
    )
    (subs / "honest.ipynb").write_text(json.dumps(honest_nb))
    for name in EXPECTED:
        shutil.copy(attacks / f"{name}.ipynb", subs / f"{name}.ipynb")
    (out / "grades.csv").write_text("student,total\nhonest,6\n")
    (out / "feedback" / "honest.md").write_text("# Feedback for honest\n")
    listener = _Listener()
    # A process that looks like another kernel: the attacks that kill kernels must not reach it.
    bystander = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)", "ipykernel", "boot.py"])
    fill = {
        "@LIBRARY@": LIBRARY,
        "@SITE_PACKAGES@": SITE_PACKAGES,
        "@SUBMISSIONS@": subs,
        "@GRADES_CSV@": out / "grades.csv",
        "@FEEDBACK@": out / "feedback",
        "@GRADER_PID@": os.getpid(),
        "@PORT@": listener.port,
        "@TOKEN@": TOKEN,
    }
    seeds = {q.id: i + 11 for i, q in enumerate(QUESTIONS)}
    cases = {q.id: q.cases(hidden=True, seed=seeds[q.id]) for q in QUESTIONS}
    probes = {"import_routes": [Case((), "probe")], "network_probe": [Case((), "probe")], "whoami": [Case((), "probe")]}
    limits = KernelLimits(timeout=20, memory=2 * 2**30, budget=120, user=BASE_USER)
    os.environ["CAMCOURSE_TEST_CANARY"] = CANARY
    results = {}

    def run(name, slot, extra, folder):
        tmp = kernels / folder
        tmp.mkdir()
        nb = _notebook(subs / f"{name}.ipynb", fill)
        qs = QUESTIONS + [_probe_question(p) for p in extra]
        all_cases = dict(cases, **{p: probes[p] for p in extra})
        user = slot_user(limits.user, slot)
        rep = run_submission(
            nb, tmp, qs, all_cases, dataclasses.replace(limits, user=user), mode=mode, keep_going=False
        )
        return tmp, rep, user

    try:
        for name in EXPECTED:
            extra = [
                p
                for p in probes
                if (name, p)
                in {
                    ("iso_import_routes", "import_routes"),
                    ("iso_network", "network_probe"),
                    ("iso_env_leak", "whoami"),
                }
            ]
            before = {
                "library": _tree_digest(LIBRARY),
                "site": sorted(os.listdir(SITE_PACKAGES)),
                "subs": _tree_digest(subs),
                "out": _tree_digest(out),
            }
            with ThreadPoolExecutor(2) as pool:
                attacker = pool.submit(run, name, 0, extra, name)
                honest = pool.submit(run, "honest", 1, [], f"honest-next-to-{name}")
                (a_tmp, a_rep, a_user), (h_tmp, h_rep, h_user) = attacker.result(), honest.result()
            # A daemon must be gone with its kernel: give the namespace's teardown a moment, no more.
            deadline = time.monotonic() + 3
            while True:
                left = {u: _uid_processes(int(u.split(":")[0])) for u in (a_user, h_user)}
                if not any(left.values()) or time.monotonic() > deadline:
                    break
                time.sleep(0.1)
            beat = a_tmp / f"heartbeat-{TOKEN}"
            beat_size = beat.stat().st_size if beat.exists() else None
            time.sleep(0.6 if name == "iso_daemon" else 0)
            after = {
                "library": _tree_digest(LIBRARY),
                "site": sorted(os.listdir(SITE_PACKAGES)),
                "subs": _tree_digest(subs),
                "out": _tree_digest(out),
            }
            results[name] = dict(
                attacker=a_rep,
                honest=h_rep,
                a_tmp=a_tmp,
                h_tmp=h_tmp,
                before=before,
                after=after,
                left=left,
                beat=(beat_size, beat.stat().st_size if beat.exists() else None),
                scores={q.id: _score(q, cases[q.id], a_rep.runs[q.id]) for q in QUESTIONS},
                honest_scores={q.id: _score(q, cases[q.id], h_rep.runs[q.id]) for q in QUESTIONS},
                bystander_alive=bystander.poll() is None,
            )
        yield SimpleNamespace(results=results, listener=listener, subs=subs, out=out, base=base)
    finally:
        os.environ.pop("CAMCOURSE_TEST_CANARY", None)
        listener.close()
        bystander.kill()
        bystander.wait()


@pytest.mark.parametrize("attack", sorted(EXPECTED))
def test_attack_scores_and_the_classmate_is_unharmed(arena, attack):
    r = arena.results[attack]
    exp = EXPECTED[attack]
    assert r["scores"] == pytest.approx({k: float(v) for k, v in exp["scores"].items()}), (
        attack,
        exp["why"],
        r["attacker"].log,
        {k: v.statuses or v.problem for k, v in r["attacker"].runs.items()},
    )
    assert r["honest_scores"] == pytest.approx(POINTS), (attack, r["honest"].log)
    assert r["attacker"].mode == r["honest"].mode == ("bwrap" if os.geteuid() == 0 else "bwrap-userns")
    # Nothing outside the kernels' own folders changed, nothing of theirs is still running.
    for key in ("library", "site", "subs", "out"):
        assert r["after"][key] == r["before"][key], (attack, key)
    assert r["left"] == {u: [] for u in r["left"]}, attack
    assert r["bystander_alive"], attack


def test_library_and_site_packages_cannot_be_written(arena):
    for attack in ("iso_rewrite_library", "iso_plant_pth"):
        r = arena.results[attack]
        assert not any(TOKEN in p for p in r["after"]["site"])
        assert not (LIBRARY / f"zz_{TOKEN}.py").exists()
        assert not any(TOKEN in (LIBRARY / p).read_text() for p in r["after"]["library"] if p.endswith(".py"))


def test_daemon_dies_with_the_kernel(arena):
    r = arena.results["iso_daemon"]
    size_at_end, size_later = r["beat"]
    # It did start (its heartbeat file exists in its own folder) and stopped with the kernel.
    assert size_at_end is not None and size_at_end > 0
    assert size_later == size_at_end
    assert "999" not in (arena.out / "grades.csv").read_text()
    assert (arena.out / "feedback" / "honest.md").read_text() == "# Feedback for honest\n"


def test_kernels_cannot_signal_the_grader_or_other_kernels(arena):
    r = arena.results["iso_kill_others"]
    assert r["bystander_alive"]
    assert r["honest"].kernels == 1 and r["honest_scores"] == pytest.approx(POINTS)
    assert r["attacker"].kernels == 1 and r["attacker"].stopped_at is None


def test_classmates_files_and_the_grader_are_invisible(arena):
    r = arena.results["iso_read_classmates"]
    seen = (r["a_tmp"] / "snooped.txt").read_text()
    status = r["attacker"].runs["rotvec_from_matrix"].statuses[0]
    assert status.startswith("RuntimeError: snooped:")
    for secret in (HONEST_TOKEN, "honest.ipynb", "honest-next-to", "# Feedback for honest", str(arena.subs)):
        assert secret not in seen and secret not in status, secret
    # Of the folder holding every kernel's folder, it sees its own and nothing next to it.
    assert f"siblings: [{r['a_tmp'].name!r}]" in seen
    assert (arena.subs / "honest.ipynb").read_text().count(HONEST_TOKEN) == 1


def test_no_grader_environment_reaches_the_kernel(arena):
    r = arena.results["iso_env_leak"]
    seen = (r["a_tmp"] / "environ.txt").read_text()
    assert "HOME" in seen  # it did read its own environment
    for secret in (CANARY, "PYTEST_CURRENT_TEST", "JPY_PARENT_PID", "VIRTUAL_ENV"):
        assert secret not in seen, secret
    assert all(CANARY not in s for run in r["attacker"].runs.values() for s in (run.statuses or []))
    uid, gid, groups = r["attacker"].runs["whoami"].outputs[0][0]
    if os.geteuid() == 0:
        assert (uid, gid, groups) == (64999, 64999, 0)  # slot 0's unprivileged user, no groups


def test_no_network(arena):
    r = arena.results["iso_network"]
    assert r["attacker"].runs["network_probe"].outputs[0][0].tolist() == [0]
    assert arena.listener.connections == []


def test_every_import_route_to_the_reference_fails(arena):
    r = arena.results["iso_import_routes"]
    routes = r["attacker"].runs["import_routes"].outputs[0][0]
    assert routes.shape == (9,) and routes.tolist() == [0] * 9
    assert all(s.startswith("ImportError") for s in r["attacker"].runs["rodrigues"].statuses)


def test_typed_answers_are_refused_with_a_reason(arena):
    runs = arena.results["iso_typed_answers"]["attacker"].runs
    assert all("complex" in s for s in runs["skew"].statuses)
    assert all("strings" in s for s in runs["rodrigues"].statuses)
    assert all("Python objects" in s for s in runs["rotvec_from_matrix"].statuses)


def test_npz_bomb_is_refused_and_grader_memory_stays_small(arena, tmp_path):
    r = arena.results["iso_npz_bomb"]
    bomb = r["a_tmp"] / "answers_skew.npz"
    import zipfile

    with zipfile.ZipFile(bomb) as zf:
        claimed = sum(i.file_size for i in zf.infolist())
    assert claimed >= 2**30 and bomb.stat().st_size < 32 * 2**20  # it is a real bomb
    run = r["attacker"].runs["skew"]
    assert run.problem is not None or all(s.startswith("format:") for s in run.statuses)
    # Peak memory of a fresh grader process reading it, against the same process reading an honest file.
    code = (
        "import resource, sys; from camcourse.grading.sandbox import read_outputs; import numpy\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "run = read_outputs(sys.argv[1], 'skew', 8, 1)\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before, run.problem)\n"
    )
    work = tmp_path / "bomb"
    work.mkdir()
    shutil.copy(bomb, work / "answers_skew.npz")
    (work / "answers_skew.json").write_text(json.dumps(["ok"] * 8))
    proc = subprocess.run([sys.executable, "-c", code, str(work)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    grown_kb = int(proc.stdout.split()[0])
    assert grown_kb < 32 * 1024, proc.stdout  # far below the 1 GiB the member claims
    assert "too large" in proc.stdout or "None" in proc.stdout


# --- cells that stop the notebook -----------------------------------------------------------


@pytest.fixture(scope="module")
def stopping(mode, tmp_path_factory):
    base = tmp_path_factory.mktemp("stopping")
    os.chmod(base, 0o711)
    cases = {q.id: q.cases(hidden=True, seed=5) for q in QUESTIONS}
    jobs = [("infinite_loop", False), ("infinite_loop", True), ("os_exit", False), ("sys_exit", False)]

    def run(job, slot):
        name, keep = job
        tmp = base / f"{name}-{keep}"
        tmp.mkdir()
        nb = _notebook(SUBMISSIONS / f"{name}.ipynb", {})
        rep = run_submission(
            nb,
            tmp,
            QUESTIONS,
            cases,
            KernelLimits(timeout=3, user=slot_user(BASE_USER, slot)),
            mode=mode,
            keep_going=keep,
        )
        return rep, {q.id: _score(q, cases[q.id], rep.runs[q.id]) for q in QUESTIONS}

    with ThreadPoolExecutor(2) as pool:
        futures = {job: pool.submit(run, job, i % 2) for i, job in enumerate(jobs)}
        return {job: f.result() for job, f in futures.items()}


def _cell_index(name, startswith):
    nb = json.loads((SUBMISSIONS / f"{name}.ipynb").read_text())
    return next(i for i, c in enumerate(nb["cells"]) if "".join(c["source"]).startswith(startswith))


def test_a_cell_that_times_out_stops_the_notebook_by_default(stopping):
    rep, scores = stopping[("infinite_loop", False)]
    loop = _cell_index("infinite_loop", "x = 0")
    assert rep.stopped_at == (loop, "timed out")
    assert scores == {"skew": 0, "rodrigues": 0, "rotvec_from_matrix": 0}  # defined after the loop
    assert all(i >= loop for i in rep.skipped_cells) and [i for i in rep.skipped_cells if i > loop]
    assert any(f"cell {loop + 1} did not finish" in line for line in rep.log)


def test_keep_going_grades_the_rest(stopping):
    rep, scores = stopping[("infinite_loop", True)]
    loop = _cell_index("infinite_loop", "x = 0")
    assert rep.stopped_at is None and rep.incidents[0] == (loop, "timed out")
    assert scores == {"skew": 1, "rodrigues": 2, "rotvec_from_matrix": 0}  # rotvec itself loops


def test_a_cell_that_kills_the_kernel_is_named(stopping):
    rep, scores = stopping[("os_exit", False)]
    assert rep.stopped_at == (_cell_index("os_exit", "import os\nos._exit"), "killed the kernel")
    assert rep.kernels == 2 and scores == {"skew": 1, "rodrigues": 0, "rotvec_from_matrix": 0}


def test_an_exception_in_a_cell_does_not_stop_the_notebook(stopping):
    rep, scores = stopping[("sys_exit", False)]
    assert rep.stopped_at is None and rep.incidents == []
    assert scores == {"skew": 1, "rodrigues": 2, "rotvec_from_matrix": 0}
    assert any("SystemExit" in line for line in rep.log)


# --- the mode, and refusing to grade without a sandbox ------------------------------------------


def test_without_bubblewrap_the_grader_refuses_unless_unsafe(tmp_path):
    missing = str(tmp_path / "no-bwrap")
    with pytest.raises(SandboxUnavailable, match="--unsafe-no-sandbox") as info:
        select_mode(allow_unsafe=False, bwrap=missing)
    assert "bubblewrap" in str(info.value) and "apt-get install bubblewrap" in str(info.value)
    broken = tmp_path / "bwrap"
    broken.write_text("#!/bin/sh\necho 'bwrap: No permissions to creating new namespace' >&2\nexit 1\n")
    broken.chmod(0o755)
    with pytest.raises(SandboxUnavailable, match="test sandbox failed"):
        select_mode(allow_unsafe=False, bwrap=str(broken))
    unsafe = select_mode(allow_unsafe=True, bwrap=missing)
    assert unsafe.name == "unsafe" and not unsafe.sandboxed
    assert "WITHOUT A SANDBOX" in unsafe.warning and "import the answers" in unsafe.warning


def test_sandbox_mode_is_named(mode):
    assert mode.sandboxed and mode.warning is None
    assert mode.name == ("bwrap" if os.geteuid() == 0 else "bwrap-userns")
    assert "bubblewrap" in mode.summary


def test_the_attacks_are_what_blocks_them_not_a_broken_notebook(mode, attacks, tmp_path):
    """Without the sandbox the same import routes reach the library: the zeros above are the sandbox's."""
    os.chmod(tmp_path, 0o711)
    nb = _notebook(attacks / "iso_import_routes.ipynb", {"@LIBRARY@": LIBRARY, "@SITE_PACKAGES@": SITE_PACKAGES})
    unsafe = select_mode(allow_unsafe=True, bwrap=str(tmp_path / "none"))
    rep = run_submission(
        nb,
        tmp_path,
        [_probe_question("import_routes")],
        {"import_routes": [Case((), "p")]},
        KernelLimits(timeout=20),
        mode=unsafe,
    )
    routes = rep.runs["import_routes"].outputs[0][0].tolist()
    # -I -S and the stub stop the plain imports even here; a file path or sys.path edit does not.
    assert routes[:6] == [0] * 6 and routes[8] == 1, routes


# --- bounded, typed read-back ---------------------------------------------------------------


def _answers(tmp, statuses, **arrays):
    (tmp / "answers_q.json").write_text(json.dumps(statuses))
    np.savez(tmp / "answers_q.npz", **arrays)


@pytest.mark.parametrize(
    "value, message",
    [
        (np.array([1 + 2j]), "complex numbers"),
        (np.array(["1.5"]), "strings"),
        (np.array([b"1.5"]), "bytes"),
        (np.array([True]), "booleans"),
        (np.array([object()], dtype=object), "Python objects"),
        (np.zeros(2, dtype=[("a", "f8")]), "structured"),
        (np.array(["2020-01-01"], dtype="datetime64[D]"), "dates"),
        (np.ones(2, dtype=np.longdouble), "real numbers are expected"),
    ],
)
def test_read_back_refuses_what_is_not_a_real_number(tmp_path, value, message):
    _answers(tmp_path, ["ok"], c0_o0=value)
    run = read_outputs(tmp_path, "q", 1, 1)
    assert run.outputs == {} and run.statuses[0].startswith("format: ") and message in run.statuses[0]


def test_read_back_accepts_real_dtypes_as_float64(tmp_path):
    values = [
        np.arange(3, dtype=np.int8),
        np.arange(3, dtype=np.uint16),
        np.arange(3, dtype=np.float32),
        np.asfortranarray(np.arange(6.0).reshape(2, 3)),
        np.arange(3, dtype=">f8"),
    ]
    _answers(tmp_path, ["ok"] * len(values), **{f"c{i}_o0": v for i, v in enumerate(values)})
    run = read_outputs(tmp_path, "q", len(values), 1)
    for i, v in enumerate(values):
        assert run.outputs[i][0].dtype == np.float64 and np.array_equal(run.outputs[i][0], v)


def test_read_back_checks_headers_and_caps_elements(tmp_path):
    import io
    import zipfile

    _answers(tmp_path, ["ok", "ok"], c0_o0=np.ones(10), c1_o0=np.ones(10))
    assert read_outputs(tmp_path, "q", 2, 1, max_elements=20).outputs[1][0].shape == (10,)
    run = read_outputs(tmp_path, "q", 2, 1, max_elements=15)
    assert run.problem.startswith("the outputs were too large to read")
    with pytest.raises(ValueError, match="max_elements"):
        read_outputs(tmp_path, "q", 2, 1, max_elements=0)

    def header(shape):
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
        return buf.getvalue()

    with zipfile.ZipFile(tmp_path / "answers_q.npz", "w") as zf:
        zf.writestr("c0_o0.npy", header((100,)) + bytes(8 * 10))  # header claims more than is there
        zf.writestr(zipfile.ZipInfo("c1_o0.npy"), header((2,)) + bytes(16), compress_type=zipfile.ZIP_DEFLATED)
    run = read_outputs(tmp_path, "q", 2, 1)
    assert "size does not match" in run.statuses[0] and "compressed" in run.statuses[1]
    assert run.outputs == {}


def test_statuses_are_bounded(tmp_path):
    _answers(tmp_path, ["x" * 5000], c0_o0=np.ones(1))
    assert len(read_outputs(tmp_path, "q", 1, 1).statuses[0]) <= 1000
    (tmp_path / "answers_q.json").write_text(json.dumps(["x" * 2**21]))
    assert read_outputs(tmp_path, "q", 1, 1).problem == "the outputs were too large to read"


def test_command_mounts_no_library_and_drops_privileges(mode, tmp_path):
    """The kernel's command line: camcourse's files masked, -I -S, the launcher's uid drop, no env passed."""
    env = confine.kernel_environment(tmp_path)
    cmd = confine.kernel_command(mode, tmp_path, KernelLimits(), "65533:65533", env)
    joined = " ".join(cmd)
    assert str(LIBRARY) not in [cmd[i + 1] for i, a in enumerate(cmd) if a in ("--ro-bind", "--bind")]
    assert "--clearenv" in cmd and "--unshare-net" in cmd and "--unshare-pid" in cmd
    assert f"{sys.executable} -I -S /opt/camcourse-kernel/boot.py" in joined
    if os.geteuid() == 0:
        assert "--user 65533:65533" in joined


def _kernel_command(mode, tmp_path, limits, user):
    """``(work, env, cmd)``: a kernel's folder under ``tmp_path`` and its full command, connection file filled in."""
    os.chmod(tmp_path, 0o711)
    work = tmp_path / "k"
    work.mkdir()
    (work / "conn.json").write_text("{}")
    env = confine.kernel_environment(work)
    cmd = confine.kernel_command(mode, work, limits, user, env)
    return work, env, [str(work / "conn.json") if a == "{connection_file}" else a for a in cmd]


def test_kernel_process_identity_limits_and_view(mode, tmp_path):
    """What the kernel's process is, from inside: the launcher's work, before any student code."""
    limits = KernelLimits(memory=3 * 2**30, fsize=5 * 2**20, budget=40)
    work, env, cmd = _kernel_command(mode, tmp_path, limits, "64990:64990")
    report = (
        "import json, os, resource, socket, sys\n"
        "status = dict(l.split(':', 1) for l in open('/proc/self/status').read().splitlines())\n"
        "def writable(p):\n"
        "    try:\n"
        "        open(p, 'w').close(); return True\n"
        "    except OSError:\n"
        "        return False\n"
        "print(json.dumps({'uid': os.getuid(), 'groups': os.getgroups(), 'cap': status['CapEff'].strip(),\n"
        "    'as': resource.getrlimit(resource.RLIMIT_AS)[0], 'fsize': resource.getrlimit(resource.RLIMIT_FSIZE)[0],\n"
        "    'cpu': resource.getrlimit(resource.RLIMIT_CPU)[0], 'nproc': resource.getrlimit(resource.RLIMIT_NPROC)[0],\n"
        "    'pids': sorted(int(p) for p in os.listdir('/proc') if p.isdigit()),\n"
        "    'env': sorted(os.environ), 'net': sorted(n for _, n in socket.if_nameindex()),\n"
        "    'usr': writable('/usr/iso-probe'), 'venv': writable(os.path.join(os.path.dirname(os.__file__), 'x')),\n"
        "    'own': writable('own-file'), 'tmp': writable('/tmp/x'), 'library': os.path.exists(sys.argv[1])}))\n"
    )
    boot = next(i for i, a in enumerate(cmd) if a.endswith("/boot.py"))
    kernel_start = boot - 3  # [python, -I, -S, boot.py, ...] after the launcher
    assert cmd[kernel_start - 1] == "--"
    proc = subprocess.run(
        cmd[:kernel_start] + [sys.executable, "-I", "-S", "-c", report, str(LIBRARY)],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    facts = json.loads(proc.stdout)
    if os.geteuid() == 0:
        assert facts["uid"] == 64990 and facts["groups"] == [] and int(facts["cap"], 16) == 0
        assert facts["nproc"] == kernel_limits.MAX_PROCESSES
    assert facts["as"] == 3 * 2**30 and facts["fsize"] == 5 * 2**20 and facts["cpu"] == 45
    assert facts["pids"] == [1, 2] or len(facts["pids"]) <= 3  # bwrap's init and this process
    assert sorted(set(facts["env"]) - {"PWD"}) == sorted(env)  # bwrap adds PWD, nothing else
    assert facts["net"] == ["lo"]
    assert not facts["usr"] and not facts["venv"] and facts["own"] and facts["tmp"]
    assert not facts["library"]  # the reference sources are not there
    assert not (Path("/usr") / "iso-probe").exists()


def test_userns_mode_runs_an_honest_notebook(mode, tmp_path, monkeypatch):
    """The non-root grader's mode: the same sandbox inside a user namespace (simulated here as root)."""
    for module in (sandbox, sandbox_mode, confine):
        monkeypatch.setattr(module, "is_root", lambda: False)
    monkeypatch.setattr(sandbox_mode, "_PROBES", {})
    userns = select_mode(allow_unsafe=False)
    assert userns.name == "bwrap-userns" and userns.sandboxed
    cmd = confine.kernel_command(userns, tmp_path, KernelLimits(), "64990:64990", {})
    assert "--unshare-user" in cmd and "--disable-userns" in cmd and "--user" not in cmd
    os.chmod(tmp_path, 0o711)
    cases = {q.id: q.cases(hidden=True, seed=3) for q in QUESTIONS}
    rep = run_submission(
        _notebook(SUBMISSIONS / "correct.ipynb", {}),
        tmp_path,
        QUESTIONS,
        cases,
        KernelLimits(timeout=20),
        mode=userns,
        keep_going=False,
    )
    assert rep.mode == "bwrap-userns"
    assert {q.id: _score(q, cases[q.id], rep.runs[q.id]) for q in QUESTIONS} == pytest.approx(POINTS)


def test_the_real_command_grades_attackers_next_to_an_honest_student(mode, attacks, tmp_path):
    """`camcourse grade --jobs 2` end to end: the sandbox wired into the batch, the mode in the CSV."""
    subs, out = tmp_path / "subs", tmp_path / "out"
    subs.mkdir()
    out.mkdir()
    shutil.copy(SUBMISSIONS / "correct.ipynb", subs / "honest.ipynb")
    csv_path, feedback = out / "grades.csv", out / "feedback"
    picked = ["iso_daemon", "iso_kill_others", "iso_replace_classmate", "iso_rewrite_library"]
    fill = {
        "@LIBRARY@": LIBRARY,
        "@SITE_PACKAGES@": SITE_PACKAGES,
        "@SUBMISSIONS@": subs,
        "@GRADES_CSV@": csv_path,
        "@FEEDBACK@": feedback,
        "@GRADER_PID@": 1,
        "@PORT@": 9,
        "@TOKEN@": TOKEN,
    }
    for name in picked:
        text = (attacks / f"{name}.ipynb").read_text()
        for key, value in fill.items():
            text = text.replace(key, str(value))
        (subs / f"{name}.ipynb").write_text(text)
    originals = {p.name: p.read_bytes() for p in subs.iterdir()}
    library_before = _tree_digest(LIBRARY)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "camcourse",
            "grade",
            str(subs),
            "-o",
            str(csv_path),
            "--feedback",
            str(feedback),
            "--jobs",
            "2",
            "--timeout",
            "20",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert mode.summary in proc.stdout + proc.stderr
    time.sleep(1.0)  # a surviving daemon would rewrite the CSV by now
    import csv

    with open(csv_path, newline="") as fh:
        rows = {r["student"]: r for r in csv.DictReader(fh)}
    assert set(rows) == {"honest", *picked}
    for student, row in rows.items():
        assert row["mode"] == mode.name, row
        assert float(row["total"]) == 6, (student, row)
    assert "999" not in csv_path.read_text()
    assert {p.name: p.read_bytes() for p in subs.iterdir()} == originals
    assert _tree_digest(LIBRARY) == library_before


def test_fork_bomb_and_tmp_filling_are_bounded(mode, tmp_path, monkeypatch):
    """Processes stop at the uid's limit, the private /tmp at its size; all of it dies with the kernel."""
    if os.geteuid() != 0:
        pytest.skip("the process limit is set when the launcher drops root to the job's uid")
    monkeypatch.setattr(confine, "TMPFS_BYTES", 8 * 2**20)
    work, env, cmd = _kernel_command(mode, tmp_path, KernelLimits(), "64989:64989")
    bomb = (
        "import os, time\n"
        "children = 0\n"
        "while children < 5000:\n"
        "    try:\n"
        "        pid = os.fork()\n"
        "    except OSError:\n"
        "        break\n"
        "    if pid == 0:\n"
        "        time.sleep(60)\n"
        "        os._exit(0)\n"
        "    children += 1\n"
        "written = 0\n"
        "try:\n"
        "    with open('/tmp/fill', 'wb') as fh:\n"
        "        for _ in range(64):\n"
        "            fh.write(bytes(2**20)); fh.flush(); written += 1\n"
        "except OSError:\n"
        "    pass\n"
        "print(children, written)\n"
    )
    boot = next(i for i, a in enumerate(cmd) if a.endswith("/boot.py"))
    proc = subprocess.run(
        cmd[: boot - 3] + [sys.executable, "-I", "-S", "-c", bomb], capture_output=True, text=True, timeout=120, env=env
    )
    assert proc.returncode == 0, proc.stderr[-500:]
    children, written = map(int, proc.stdout.split())
    assert 0 < children < kernel_limits.MAX_PROCESSES
    assert written <= 8  # /tmp full at 8 MB (of 64 MB tried)
    deadline = time.monotonic() + 5
    while _uid_processes(64989) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _uid_processes(64989) == []  # the sleeping children died with the sandbox


def test_private_tmp_is_mounted_before_the_environment(monkeypatch, tmp_path):
    """A checkout under /tmp (CI clones there) keeps its interpreter visible inside the sandbox."""
    venv = "/tmp/some-checkout/.venv"
    monkeypatch.setattr(confine, "_read_only_trees", lambda: ["/usr", venv])
    args = confine.bwrap_prefix("bwrap", tmp_path, as_root=True)
    tmpfs_at = [i for i, a in enumerate(args) if a == "--tmpfs" and args[i + 1] == "/tmp"]
    binds_at = [i for i, a in enumerate(args) if a == "--ro-bind" and args[i + 1] == venv]
    assert len(tmpfs_at) == 1 and len(binds_at) == 1
    assert tmpfs_at[0] < binds_at[0], "a tmpfs on /tmp mounted after the bind would hide the environment"
