"""Running one submission in a fresh, limited, isolated kernel, and asking it for outputs on hidden inputs.

The grader side of the sandbox; the kernel side is :mod:`._launcher` and the
files of ``camcourse/grading/_kernel`` (a boot script and a stub ``camcourse``).
The threat model, and the test behind each defence, is ``docs/grading.md``.

For one submission:

1. :func:`select_mode` has decided, once per batch, how kernels are confined.
   In mode ``"bwrap"`` (the grader is root) each kernel runs under bubblewrap in
   its own PID, network, IPC, UTS and mount namespaces, as an unprivileged user
   of its own: the file system is read-only but for the kernel's folder and a
   private, size-limited ``/tmp`` and ``/dev/shm``; the submissions, the
   grader's outputs and state, the other kernels' folders and the camcourse
   sources are not mounted at all; everything it starts dies with it; there is
   no network (the grader talks to it over Unix sockets in its folder). Mode
   ``"bwrap-userns"`` is the same confinement for a grader that is not root
   (the kernel keeps the grader's uid, inside a user namespace). Mode
   ``"unsafe"`` has none of it and must be asked for;
2. the kernel's Python is started with ``-I -S`` and an explicit ``sys.path``
   (standard library, the environment's third-party packages, the stub): no
   ``.pth`` file, no editable finder, so ``camcourse`` can only be the stub;
   the environment is scrubbed (no inherited variable reaches the kernel);
3. the launcher sets address-space, file-size, CPU-time and process limits;
4. every code cell runs with a wall-clock timeout. An exception in a cell is
   reported and the notebook goes on. A cell that times out, or kills the
   kernel, stops the notebook there by default (only what ran before it
   counts, as a TA's Restart & Run All would show): ``stopped_at`` says which;
   with ``keep_going`` the cell is skipped (a fresh kernel replays the others
   if needed, at most ``MAX_KERNELS``) and the rest is graded;
5. per question, the grader writes the hidden inputs into the kernel's folder,
   runs the stub's harvesting code on the student's function and reads the
   outputs back defensively (:func:`read_outputs`): uncompressed ``.npy``
   members only, header checked before any data is read, a cap on the number
   of elements, real floating or integer dtypes only.

Nothing is compared here: the outputs go back to the grader's process, which
holds the reference answers (:mod:`camcourse.grading.batch`).

This module runs the kernels; how they are confined is :mod:`.sandbox_mode`
(which mode) and :mod:`.confine` (the bubblewrap command), their limits and
users :mod:`.kernel_limits`, the inputs and outputs :mod:`.exchange`. The names
of those modules' public API are re-exported here.
"""

from __future__ import annotations

import asyncio
import atexit
import copy
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._paths import kernel_files_path
from .confine import SandboxMode, kernel_command, kernel_environment
from .exchange import DEFAULT_MAX_ELEMENTS, QuestionRun, read_outputs, write_inputs
from .kernel_limits import (
    MAX_KERNELS,
    KernelLimits,
    is_root,
    kill_all,
    kill_group,
    kill_user_processes,
    slot_user,
    track_group,
)
from .sandbox_mode import SandboxUnavailable, can_drop_privileges, legacy_drop_possible, select_mode

__all__ = [
    "KernelLimits",
    "QuestionRun",
    "SandboxReport",
    "SandboxMode",
    "SandboxUnavailable",
    "select_mode",
    "run_submission",
    "read_outputs",
    "write_inputs",
    "kill_all",
    "slot_user",
    "kill_user_processes",
    "can_drop_privileges",
    "MAX_KERNELS",
    "DEFAULT_MAX_ELEMENTS",
]

#: Seconds a kernel gets to come back after an interrupt before it is killed.
INTERRUPT_GRACE = 3.0


def harvest_cell(spec_name: str) -> str:
    """The code of the cell that harvests one question's outputs (``_kernel/harvest_cell.py``).

    The file's docstring is left out and its spec line names ``spec_name``,
    the question's spec file in the kernel's folder.
    """
    import ast

    text = (kernel_files_path() / "harvest_cell.py").read_text(encoding="utf-8")
    body = text.splitlines(keepends=True)[ast.parse(text).body[0].end_lineno :]
    code = "".join(body).lstrip("\n")
    marker = '__camcourse_spec = "SPEC"'
    if marker not in code:
        raise RuntimeError(f"{kernel_files_path() / 'harvest_cell.py'} lost its spec line {marker!r}")
    return code.replace(marker, f"__camcourse_spec = {spec_name!r}")


@dataclass
class SandboxReport:
    """Everything the grader learns from running a submission.

    ``stopped_at`` is ``(cell_index, reason)`` (0-based index into the
    notebook's cells; reason ``"timed out"``, ``"killed the kernel"``,
    ``"ignored the interrupt"`` or ``"was not reached within the time budget"``)
    for the cell at which the notebook stopped, ``None`` when every cell ran (or,
    with ``keep_going``, the offending cells were skipped: see ``incidents``).
    """

    runs: dict = field(default_factory=dict)  # question id -> QuestionRun
    log: list = field(default_factory=list)  # execution notes for the feedback
    kernels: int = 0
    started: bool = False  # did any kernel come up at all?
    seconds: float = 0.0
    output_bytes: int = 0
    stopped_at: tuple | None = None
    incidents: list = field(default_factory=list)  # every (cell_index, reason), in order
    skipped_cells: list = field(default_factory=list)  # code cells that did not run
    mode: str = ""


# ---------------------------------------------------------------------------
# Running the kernel
# ---------------------------------------------------------------------------


def _make_client_class():
    from nbclient import NotebookClient

    class QuietClient(NotebookClient):
        """Drops every output (megabytes of prints cost nothing) but counts them.

        It also remembers its output-polling tasks: nbclient leaves the one of a
        timed-out cell running, and that task would then swallow the messages
        of the cells after it.
        """

        async def _async_poll_output_msg(self, parent_msg_id, cell, cell_index):
            self.camcourse_tasks = getattr(self, "camcourse_tasks", [])
            self.camcourse_tasks.append(asyncio.current_task())
            return await super()._async_poll_output_msg(parent_msg_id, cell, cell_index)

        def cancel_stale_tasks(self):
            for task in getattr(self, "camcourse_tasks", []):
                if not task.done():
                    task.cancel()
            self.camcourse_tasks = []

        def output(self, outs, msg, display_id, cell_index):
            content = msg.get("content", {})
            size = len(content.get("text", "") or "")
            for value in (content.get("data") or {}).values():
                size += len(value) if isinstance(value, str) else 64
            self.camcourse_output_bytes = getattr(self, "camcourse_output_bytes", 0) + size
            return None

    return QuietClient


def _log_tail(path: Path) -> str:
    try:
        with open(path, "rb") as fh:
            fh.seek(max(0, path.stat().st_size - 400))
            tail = fh.read().decode("utf-8", "replace").strip().splitlines()
    except OSError:
        return ""
    return f" (kernel log: {tail[-1][:200]})" if tail else ""


async def _run_cell(client, cell, index: int, timeout: float, log: list, label: str) -> str:
    """Execute one cell: "ok", "error", "timeout" (interrupted, kernel fine), "dead" or "hung"."""
    from nbclient.exceptions import CellTimeoutError, DeadKernelError

    errors = []
    client.on_cell_error = lambda cell, cell_index, execute_reply: errors.append(execute_reply["content"])
    client.timeout = max(1, int(np.ceil(timeout)))
    try:
        await client.async_execute_cell(cell, index, store_history=False)
    except CellTimeoutError:
        log.append(f"{label} did not finish within {client.timeout} s and was interrupted")
        client.cancel_stale_tasks()
        try:
            await client.km.interrupt_kernel()
            await asyncio.wait_for(_ping(client), INTERRUPT_GRACE + 2)
        except Exception:
            log.append(f"the kernel ignored the interrupt after {label}; it was killed")
            return "hung"
        return "timeout"
    except DeadKernelError:
        log.append(f"the kernel died while running {label} (os._exit, exit() or a crash?)")
        return "dead"
    if errors:
        e = errors[-1]
        ename, evalue = e.get("ename", "Error"), str(e.get("evalue", ""))[:300]
        if ename == "MemoryError" or "Unable to allocate" in evalue:
            log.append(f"{label} ran out of memory ({ename}: {evalue})")
        else:
            log.append(f"{label} raised {ename}: {evalue}")
        return "error"
    return "ok"


async def _ping(client) -> None:
    from nbformat.v4 import new_code_cell

    saved = client.timeout
    client.timeout = int(INTERRUPT_GRACE)
    try:
        await client.async_execute_cell(new_code_cell("pass"), len(client.nb.cells) - 1, store_history=False)
    finally:
        client.timeout = saved


def _make_manager(argv, interrupt_mode: str):
    from jupyter_client.kernelspec import KernelSpec
    from jupyter_client.manager import AsyncKernelManager

    class SandboxKernelManager(AsyncKernelManager):
        """A kernel manager whose kernel command is the sandbox launcher."""

        @property
        def kernel_spec(self):
            if self._kernel_spec is None:
                self._kernel_spec = KernelSpec(
                    argv=list(argv),
                    display_name="camcourse sandbox",
                    language="python",
                    interrupt_mode=interrupt_mode,
                    env={},
                    metadata={},
                )
            return self._kernel_spec

    return SandboxKernelManager()


class _Aborted(Exception):
    pass


_STOP_REASONS = {"timeout": "timed out", "dead": "killed the kernel", "hung": "ignored the interrupt"}


class _State:
    """What carries over from one kernel to the next for one submission."""

    def __init__(self, keep_going: bool):
        self.keep_going = keep_going
        self.skip: set = set()  # cells never to run again (keep_going)
        self.limit: int | None = None  # run only cells before this index (default policy)


@dataclass(frozen=True)
class KernelJob:
    """What stays the same for every kernel one submission may need (see :func:`run_submission`)."""

    nb: object  # the notebook (nbformat node); never modified
    tmp: Path  # the kernel's own folder
    argv: tuple  # the kernel's command line
    env: dict  # its whole environment
    limits: KernelLimits
    questions: tuple
    cases: dict  # question id -> hidden cases
    caps: dict  # question id -> output elements read back at most
    deadline: float  # time.monotonic() at which the submission's budget ends
    interrupt_mode: str  # "message" inside the sandbox, "signal" outside
    aborted: threading.Event | None = None

    def check_aborted(self) -> None:
        if self.aborted is not None and self.aborted.is_set():
            raise _Aborted


def _make_client(job: KernelJob):
    """A kernel manager and a quiet nbclient on a copy of the notebook with one scratch cell at the end."""
    from nbformat.v4 import new_code_cell

    km = _make_manager(job.argv, job.interrupt_mode)
    km.connection_file = str(job.tmp / "kernel.json")
    # Unix sockets inside the kernel's own folder: there is no shared network.
    km.transport = "ipc"
    km.ip = str(job.tmp / "kernel-ipc")
    # nbclient stores every executed cell back into its notebook by index: give it a copy
    # with one scratch cell at the end for the grader's own cells (pings, harvesting).
    run_nb = copy.deepcopy(job.nb)
    run_nb.cells.append(new_code_cell(""))
    client = _make_client_class()(
        run_nb,
        km=km,
        timeout=int(job.limits.timeout),
        allow_errors=True,
        shutdown_kernel="immediate",
        startup_timeout=60,
        iopub_timeout=2,
        kernel_name="python3",
    )
    client.reset_execution_trackers()
    return km, client


async def _run_cells(client, job: KernelJob, *, state: _State, report: SandboxReport) -> bool:
    """The notebook's code cells, as far as ``state`` allows; False when the kernel is gone."""
    for index, cell in enumerate(client.nb.cells[:-1]):
        if cell.cell_type != "code" or not cell.source.strip():
            continue
        if index in state.skip or (state.limit is not None and index >= state.limit):
            continue
        remaining = job.deadline - time.monotonic()
        if remaining <= 1:
            report.log.append(
                f"time budget for the submission used up before cell {index + 1}; the remaining cells were not run"
            )
            report.incidents.append((index, "was not reached within the time budget"))
            if report.stopped_at is None:
                report.stopped_at = (index, "was not reached within the time budget")
            state.limit = index
            break
        outcome = await _run_cell(
            client, cell, index, min(job.limits.timeout, remaining), report.log, f"cell {index + 1}"
        )
        job.check_aborted()
        if outcome in _STOP_REASONS:
            report.incidents.append((index, _STOP_REASONS[outcome]))
            if state.keep_going:
                state.skip.add(index)
            else:
                state.limit = index
                report.stopped_at = (index, _STOP_REASONS[outcome])
                report.log.append(
                    f"the cells after cell {index + 1} were not run (what a "
                    "Restart & Run All would show); only the cells before it count"
                )
            if outcome in ("dead", "hung"):
                return False
            if not state.keep_going:
                break
    return True


async def _harvest(client, job: KernelJob, *, report: SandboxReport) -> bool:
    """Each question not yet answered, called on its hidden inputs; False when the kernel is gone."""
    from nbformat.v4 import new_code_cell

    tmp, timeout = job.tmp, job.limits.timeout
    for q in job.questions:
        if q.id in report.runs:
            continue
        spec = write_inputs(tmp, q.id, q.function, q.n_outputs, job.cases[q.id], max_elements=job.caps[q.id])
        for stale in (tmp / f"answers_{q.id}.json", tmp / f"answers_{q.id}.npz"):
            stale.unlink(missing_ok=True)
        outcome = await _run_cell(
            client,
            new_code_cell(harvest_cell(spec.name)),
            len(client.nb.cells) - 1,
            timeout,
            report.log,
            f"`{q.function}` on the hidden inputs",
        )
        if outcome in ("ok", "error"):
            run = read_outputs(tmp, q.id, len(job.cases[q.id]), q.n_outputs, max_elements=job.caps[q.id])
            if run.problem is None and outcome == "error":
                run.problem = "the function could not be called on the hidden inputs"
            report.runs[q.id] = run
        else:
            report.runs[q.id] = QuestionRun(
                problem={
                    "timeout": f"`{q.function}` did not finish within {timeout:g} s on the hidden inputs",
                    "hung": f"`{q.function}` did not finish within {timeout:g} s and ignored the interrupt",
                    "dead": f"the kernel died while `{q.function}` ran on the hidden inputs",
                }[outcome]
            )
            if outcome in ("dead", "hung"):
                return False
        job.check_aborted()
    return True


async def _one_kernel(job: KernelJob, *, state: _State, report: SandboxReport) -> bool:
    """Run the notebook (as far as ``state`` allows) and harvest pending questions in one kernel.

    Returns True when done, False when the kernel died and another should be tried.
    """
    job.check_aborted()
    km, client = _make_client(job)
    report.kernels += 1
    pgid = None
    log_file = None
    try:
        log_file = open(job.tmp / "kernel.log", "ab")
        async with client.async_setup_kernel(
            cwd=str(job.tmp), env=job.env, cleanup_kc=True, stdout=log_file, stderr=log_file
        ):
            pgid = getattr(km.provisioner, "pgid", None)
            track_group(pgid, running=True)
            report.started = True
            if not await _run_cells(client, job, state=state, report=report):
                return False
            return await _harvest(client, job, report=report)
    finally:
        report.output_bytes += getattr(client, "camcourse_output_bytes", 0)
        client.cancel_stale_tasks()
        kill_group(pgid)
        # Forget the group once it is dead: the kernel can reuse its id for an unrelated
        # process, which kill_all (Ctrl-C on a batch) would otherwise SIGKILL.
        track_group(pgid, running=False)
        if log_file is not None:
            log_file.close()
        # nbclient registers an exit hook before starting the kernel and removes it only
        # if the start succeeded; a kernel that dies on start-up would leave it behind.
        atexit.unregister(client._cleanup_kernel)


def _job(nb, tmp, questions, cases, limits, aborted, mode, max_elements) -> KernelJob:
    budget = limits.budget if limits.budget is not None else 10 * limits.timeout + 30
    env = kernel_environment(tmp, mode.sandboxed)
    user = limits.user if (limits.user and is_root() and (mode.sandboxed or legacy_drop_possible())) else None
    # Inside the sandbox the kernel is not a direct child of the grader: it interrupts
    # itself on request (ipykernel's control thread) instead of receiving a signal.
    return KernelJob(
        nb=nb,
        tmp=tmp,
        argv=tuple(kernel_command(mode, tmp, limits, user, env)),
        env=env,
        limits=limits,
        questions=tuple(questions),
        cases=cases,
        caps={q.id: int((max_elements or {}).get(q.id, DEFAULT_MAX_ELEMENTS)) for q in questions},
        deadline=time.monotonic() + budget,
        interrupt_mode="message" if mode.sandboxed else "signal",
        aborted=aborted,
    )


async def _run_async(job: KernelJob, *, mode: SandboxMode, keep_going: bool) -> SandboxReport:
    report = SandboxReport(mode=mode.name)
    start = time.monotonic()
    state = _State(keep_going)
    done = False
    for _ in range(MAX_KERNELS):
        try:
            done = await _one_kernel(job, state=state, report=report)
        except _Aborted:
            report.log.append("grading was interrupted")
            break
        except Exception as exc:  # kernel failed to start, or died during start-up
            report.log.append(
                f"the kernel could not be run: {type(exc).__name__}: {str(exc)[:200]}"
                + _log_tail(job.tmp / "kernel.log")
            )
        if done or time.monotonic() > job.deadline:
            break
    if not done:
        for q in job.questions:
            report.runs.setdefault(
                q.id,
                QuestionRun(
                    problem="the notebook could not be run to the end "
                    f"in {MAX_KERNELS} kernel(s) within the time budget"
                ),
            )
    code = [i for i, c in enumerate(job.nb.cells) if c.cell_type == "code" and c.source.strip()]
    report.skipped_cells = [i for i in code if i in state.skip or (state.limit is not None and i >= state.limit)]
    report.seconds = time.monotonic() - start
    return report


def run_submission(
    nb,
    tmp: Path,
    questions,
    cases: dict,
    limits: KernelLimits,
    aborted=None,
    *,
    mode: SandboxMode | None = None,
    keep_going: bool = False,
    max_elements: dict | None = None,
) -> SandboxReport:
    """Execute notebook ``nb`` in folder ``tmp`` and collect outputs for ``questions`` on ``cases``.

    Parameters
    ----------
    nb : nbformat.NotebookNode
        The submission (outputs may be stripped; they are never used).
    tmp : Path
        The kernel's own folder (its working directory and ``HOME``); the only
        host folder the kernel can write, and the only one of the grader's it sees.
    questions : list of Question
        What to harvest; ``cases`` maps question id to its hidden
        :class:`~camcourse.grading.registry.Case` list.
    limits : KernelLimits
        Timeouts, memory, file size and the kernel's unprivileged ``uid:gid``.
    aborted : threading.Event, optional
        Stops the run between cells when set.
    mode : SandboxMode, optional
        From :func:`select_mode`; default ``select_mode(allow_unsafe=True)``.
    keep_going : bool
        After a cell that times out or kills the kernel, run the rest of the
        notebook (True) or stop there, so that only the cells before it count
        (False: ``report.stopped_at`` names the cell).
    max_elements : dict, optional
        Question id to the most output numbers read back over its hidden
        inputs (default :data:`DEFAULT_MAX_ELEMENTS`).

    Returns
    -------
    SandboxReport
    """
    tmp = Path(os.path.realpath(tmp))
    if mode is None:
        mode = select_mode(allow_unsafe=True)
    job = _job(nb, tmp, questions, cases, limits, aborted, mode, max_elements)
    return asyncio.run(_run_async(job, mode=mode, keep_going=keep_going))
