"""Which confinement kernels run under here: chosen once per batch, probed with a real sandbox.

``bwrap`` (a root grader: namespaces and an unprivileged uid per job),
``bwrap-userns`` (a grader that is not root: the same inside a user
namespace), or ``unsafe`` (no sandbox: only when asked for, and said loudly).
Threat model: ``docs/grading.md``.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

from ._paths import kernel_files_path, launcher_path
from .confine import SandboxMode, kernel_command, kernel_environment
from .kernel_limits import KernelLimits, is_root

__all__ = ["SandboxUnavailable", "select_mode", "can_drop_privileges", "legacy_drop_possible", "UNSAFE_WARNING"]


class SandboxUnavailable(RuntimeError):
    """No sandbox can be built on this machine and unsafe grading was not asked for."""


UNSAFE_WARNING = """\
WARNING: grading WITHOUT A SANDBOX (--unsafe-no-sandbox).
Every submission's code runs {who}, with only resource limits. It can read and
write whatever that user can: the reference library and its sources (so it can
import the answers), the other submissions, grades.csv and the feedback, the
grader's state; it can keep processes running after the batch, signal the
grader and the other kernels, and use the network. Only grade code you trust
this way; install bubblewrap (apt-get install bubblewrap) to grade a class."""

_PROBES: dict = {}
_PROBE_LOCK = threading.Lock()


def _find_bwrap(bwrap: str | None) -> str | None:
    candidate = bwrap or os.environ.get("CAMCOURSE_BWRAP") or shutil.which("bwrap")
    if candidate and os.path.isfile(candidate) and os.access(candidate, os.X_OK):
        return candidate
    return None


def select_mode(allow_unsafe: bool = False, *, bwrap: str | None = None) -> SandboxMode:
    """The confinement kernels will run under; call once at the start of a batch.

    Parameters
    ----------
    allow_unsafe : bool
        Fall back to running kernels without a sandbox (``--unsafe-no-sandbox``)
        when none can be built, instead of raising.
    bwrap : str, optional
        The bubblewrap program (default ``$CAMCOURSE_BWRAP`` or ``bwrap`` on ``PATH``).

    Returns
    -------
    SandboxMode
        ``"bwrap"`` (root grader: namespaces and an unprivileged uid),
        ``"bwrap-userns"`` (non-root grader: namespaces in a user namespace) or
        ``"unsafe"``.

    Raises
    ------
    SandboxUnavailable
        When no sandbox works here and ``allow_unsafe`` is false; the message
        says what failed and how to fix it.
    """
    path = _find_bwrap(bwrap)
    problem = None
    if path is None:
        problem = "bubblewrap (bwrap) was not found" + (f" at {bwrap!r}" if bwrap else " on PATH")
    else:
        with _PROBE_LOCK:
            if path not in _PROBES:
                _PROBES[path] = _probe(path)
            problem = _PROBES[path]
    if problem is None:
        if is_root():
            return SandboxMode(
                "bwrap",
                "sandbox: bubblewrap namespaces (pid, net, mount, ipc), read-only file "
                "system, an unprivileged uid per job, resource limits",
                bwrap=path,
            )
        return SandboxMode(
            "bwrap-userns",
            "sandbox: bubblewrap namespaces in a user namespace (pid, net, mount, "
            "ipc), read-only file system, resource limits",
            bwrap=path,
        )
    if not allow_unsafe:
        raise SandboxUnavailable(
            f"cannot build a sandbox for the kernels: {problem}. Install bubblewrap "
            "(Debian/Ubuntu: apt-get install bubblewrap) and check that `bwrap --ro-bind / / true` runs "
            "here, or pass --unsafe-no-sandbox to grade without isolation (only for code you trust)."
        )
    drop = is_root() and legacy_drop_possible()
    who = (
        "as the unprivileged user nobody"
        if drop
        else f"as the grader's own user ({'root' if is_root() else os.environ.get('USER', 'you')})"
    )
    return SandboxMode(
        "unsafe",
        f"NO SANDBOX: kernels run {who} with resource limits only ({problem})",
        warning=UNSAFE_WARNING.format(who=who),
    )


def _world_usable(path: Path) -> bool:
    """True if an unprivileged user can reach ``path`` (every parent searchable, the file readable)."""
    path = Path(os.path.realpath(path))
    try:
        for parent in path.parents:
            if not parent.stat().st_mode & stat.S_IXOTH:
                return False
        return bool(path.stat().st_mode & stat.S_IROTH)
    except OSError:
        return False


def legacy_drop_possible() -> bool:
    """Whether an unprivileged user can run this Python and read what a kernel needs (unsafe mode's uid drop)."""
    import ipykernel

    needed = [
        Path(sys.executable),
        Path(np.__file__),
        Path(ipykernel.__file__),
        launcher_path(),
        kernel_files_path() / "boot.py",
    ]
    return all(_world_usable(p) for p in needed)


def can_drop_privileges() -> bool:
    """Whether kernels run *without a sandbox* can be given an unprivileged user here.

    Only as root, and only if that user can run this Python and read its
    libraries (a Python under a ``0700`` home cannot). Inside the bubblewrap
    sandbox the kernel always runs as the job's unprivileged user, and its PID
    namespace kills whatever it leaves behind, so a batch needs
    :func:`kill_user_processes` only when this is true and the mode is ``"unsafe"``.
    """
    return is_root() and legacy_drop_possible()


def _probe(bwrap: str) -> str | None:
    """Start the real kernel command's first half in a scratch sandbox: ``None`` if it works, else why not."""
    work = Path(tempfile.mkdtemp(prefix="camcourse-probe-"))
    try:
        os.chmod(work, 0o711)
        tmp = work / "k"
        tmp.mkdir()
        (tmp / "conn.json").write_text("{}")
        mode = SandboxMode("probe", "", bwrap=bwrap)
        env = kernel_environment(tmp)
        cmd = kernel_command(mode, tmp, KernelLimits(), "65534:65534", env)
        cmd = [str(tmp / "conn.json") if a == "{connection_file}" else a for a in cmd]
        # Replace ipykernel by an import check of what a kernel needs.
        cut = cmd.index("-f", len(cmd) - 4)
        cmd = cmd[:cut] + ["--probe"]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=env)
        if proc.returncode != 0 or "camcourse-probe-ok" not in proc.stdout:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
            hint = ""
            if is_root() and "Permission" in tail[0]:
                hint = (
                    "; kernels run as an unprivileged user, so the interpreter and every package of "
                    f"{sys.prefix} must be readable by others (chmod -R o+rX)"
                )
            return f"a test sandbox failed (exit {proc.returncode}: {tail[0][:300]}){hint}"
        return None
    except (OSError, subprocess.SubprocessError) as exc:
        return f"a test sandbox could not be started ({type(exc).__name__}: {exc})"
    finally:
        shutil.rmtree(work, ignore_errors=True)
