"""What bounds one kernel: its limits, its unprivileged user, and killing what it leaves behind.

Leaf of the grader's sandbox (:mod:`.sandbox`): the numbers the bubblewrap
command (:mod:`.confine`) and the kernel runner share, the per-slot users of
parallel jobs, and the process groups of running kernels (so Ctrl-C on a batch
kills them all). Threat model: ``docs/grading.md``.
"""

from __future__ import annotations

import os
import signal
import threading
from dataclasses import dataclass
from pathlib import Path

from .. import _validate as v

__all__ = [
    "KernelLimits",
    "MAX_KERNELS",
    "TMPFS_BYTES",
    "SHM_BYTES",
    "MAX_PROCESSES",
    "is_root",
    "slot_user",
    "kill_user_processes",
    "kill_all",
    "track_group",
    "kill_group",
]

# Process groups of the kernels running now, so that an interrupted batch can stop them at once.
_ACTIVE: set = set()
_ACTIVE_LOCK = threading.Lock()

#: Fresh kernels one submission may use (the first plus restarts after deaths).
MAX_KERNELS = 3
#: Sizes of the kernel's private ``/tmp`` and ``/dev/shm`` (memory-backed, so bounded).
TMPFS_BYTES = 256 * 2**20
SHM_BYTES = 64 * 2**20
#: Processes and threads one kernel's user may have.
MAX_PROCESSES = 256


@dataclass(frozen=True)
class KernelLimits:
    """Limits of one kernel: per-cell wall time (s), address space (bytes), file size (bytes)."""

    timeout: float = 60.0
    memory: int = 2 * 2**30
    fsize: int = 256 * 2**20
    user: str | None = "65534:65534"  # used only when the grader runs as root
    budget: float | None = None  # wall time for the whole submission (default 10 x timeout + 30)


def is_root() -> bool:
    """Whether the grader runs as root (kernels then get an unprivileged uid of their own)."""
    return hasattr(os, "geteuid") and os.geteuid() == 0


def kill_all() -> None:
    """Kill every kernel this process is running (Ctrl-C on a batch)."""
    with _ACTIVE_LOCK:
        groups = list(_ACTIVE)
    for pgid in groups:
        kill_group(pgid)


def slot_user(base: str | None, slot: int) -> str | None:
    """The unprivileged ``uid:gid`` of parallel job ``slot``: ``base`` minus the slot number.

    Two kernels that share a user can signal each other and, through
    ``/proc/<pid>/cwd``, rewrite each other's answer files; one user per slot
    rules that out (Linux accepts ids with no ``/etc/passwd`` entry).

    Examples
    --------
    >>> slot_user("65534:65534", 0), slot_user("65534:65534", 2), slot_user(None, 1)
    ('65534:65534', '65532:65532', None)
    """
    if base is None:
        return None
    uid, gid = (int(part) for part in base.split(":"))
    slot = v.as_int_at_least(slot, 0, "slot")
    if uid - slot <= 0 or gid - slot <= 0:
        raise ValueError(f"slot must leave an unprivileged id below {base}, got {slot}")
    return f"{uid - slot}:{gid - slot}"


def kill_user_processes(user: str | None) -> int:
    """SIGKILL every process running as ``user`` (``"uid:gid"``); returns how many.

    Run after each submission whose kernels ran as a slot's own user, so that
    nothing it left behind (a daemon outside the kernel's process group) lives
    on to meddle with the next submission graded under the same user. Never
    touches root or the grader's own user.
    """
    if user is None:
        return 0
    uid = int(user.split(":")[0])
    if uid == 0 or uid == os.geteuid():
        return 0
    killed = 0
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            for line in (entry / "status").read_text().splitlines():
                if line.startswith("Uid:"):
                    if int(line.split()[1]) == uid:
                        os.kill(int(entry.name), signal.SIGKILL)
                        killed += 1
                    break
        except (OSError, ValueError):
            continue
    return killed


def kill_group(pgid) -> None:
    """SIGKILL a kernel's process group (gone already: nothing to do)."""
    if pgid:
        try:
            os.killpg(pgid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def track_group(pgid, running: bool) -> None:
    """Remember (``running``) or forget a kernel's process group for :func:`kill_all`."""
    if not pgid:
        return
    with _ACTIVE_LOCK:
        if running:
            _ACTIVE.add(pgid)
        else:
            _ACTIVE.discard(pgid)
