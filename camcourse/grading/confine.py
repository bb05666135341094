"""The bubblewrap command line that confines one kernel, and the kernel's environment.

What a kernel can see: the system and the interpreter's environment read-only,
camcourse's own files masked, its own folder writable, a private ``/tmp`` and
``/dev/shm``; its own PID, network, IPC and UTS namespaces; an environment
made from scratch. Which of these applies is decided once per batch by
:mod:`.sandbox_mode`; the limits come from :mod:`.kernel_limits`. Threat
model: ``docs/grading.md``.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

from ._paths import kernel_files_path, launcher_path
from .kernel_limits import MAX_PROCESSES, SHM_BYTES, TMPFS_BYTES, KernelLimits, is_root

__all__ = ["SandboxMode", "kernel_command", "kernel_environment", "bwrap_prefix"]

# Where the kernel-side files appear inside the sandbox.
_KERNEL_MOUNT = "/opt/camcourse-kernel"
_LAUNCHER_MOUNT = "/opt/camcourse-launcher.py"


@dataclass(frozen=True)
class SandboxMode:
    """How kernels are confined: ``name`` for the CSV, ``summary`` for the start of a run.

    ``warning`` is the text to print loudly in unsafe mode (``None`` otherwise).
    """

    name: str
    summary: str
    bwrap: str | None = None
    warning: str | None = None

    @property
    def sandboxed(self) -> bool:
        return self.bwrap is not None


def _site_dirs() -> list:
    """The grader's third-party package folders (they become the kernel's, minus camcourse)."""
    out = []
    for p in sys.path:
        if p and Path(p).name in ("site-packages", "dist-packages") and os.path.isdir(p):
            rp = os.path.realpath(p)
            if rp not in out:
                out.append(rp)
    return out


def _stdlib_dirs() -> list:
    """Folders of the standard library as a ``-I -S`` interpreter sees them (``sys.path`` of such a child)."""
    import sysconfig

    out = []
    for key in ("stdlib", "platstdlib"):
        p = sysconfig.get_paths().get(key)
        if p and os.path.isdir(p) and os.path.realpath(p) not in out:
            out.append(os.path.realpath(p))
    return out


def _read_only_trees() -> list:
    """Host folders the kernel needs, bound read-only at the same place: system, interpreter, environment."""
    roots = ["/usr"]
    for top in ("/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32"):
        if os.path.isdir(top) and not os.path.islink(top):
            roots.append(top)
    candidates = [
        sys.base_prefix,
        sys.prefix,
        os.path.dirname(os.path.realpath(sys.executable)),
        *_stdlib_dirs(),
        *_site_dirs(),
    ]
    for c in candidates:
        c = os.path.realpath(c)
        if os.path.isdir(c) and not any(c == r or c.startswith(r.rstrip("/") + "/") for r in roots):
            # A new tree swallows the ones below it.
            roots = [r for r in roots if not r.startswith(c.rstrip("/") + "/")] + [c]
    return roots


def _library_traces(trees) -> list:
    """Paths inside ``trees`` through which the reference camcourse could be found or read.

    The package itself (a regular install), the editable install's finder and
    ``.pth``, its metadata, and the source tree of the running grader: all are
    masked in the kernel's mount namespace, whatever ``sys.path`` the student's
    code builds for itself.
    """
    import camcourse

    def inside(p):
        return any(p == t or p.startswith(t.rstrip("/") + "/") for t in trees)

    found = []
    package = os.path.realpath(os.path.dirname(camcourse.__file__))
    folders = {os.path.dirname(package), *_site_dirs()}
    for p in sys.path:
        if p and os.path.isdir(p):
            folders.add(os.path.realpath(p))
    for folder in sorted(folders):
        if not inside(folder):
            continue
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        for name in names:
            low = name.lower()
            if low == "camcourse" or low.startswith(
                ("camcourse.", "camcourse-", "__editable__.camcourse", "__editable___camcourse")
            ):
                found.append(os.path.join(folder, name))
    if inside(package) and package not in found:
        found.append(package)
    return sorted(set(found))


def _etc_files() -> list:
    names = [
        "ld.so.cache",
        "ld.so.conf",
        "ld.so.conf.d",
        "localtime",
        "nsswitch.conf",
        "passwd",
        "group",
        "hosts",
        "mime.types",
    ]
    return [f"/etc/{n}" for n in names if os.path.exists(f"/etc/{n}")]


def bwrap_prefix(bwrap: str, tmp: Path, *, as_root: bool) -> list:
    """The bubblewrap command line that confines a kernel working in ``tmp``."""
    tmp = os.path.realpath(tmp)
    trees = _read_only_trees()
    args = [
        bwrap,
        "--die-with-parent",
        "--unshare-pid",
        "--unshare-net",
        "--unshare-ipc",
        "--unshare-uts",
        "--unshare-cgroup-try",
        "--hostname",
        "sandbox",
        "--clearenv",
    ]
    if not as_root:
        args += ["--unshare-user", "--disable-userns"]
    for top in ("/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32"):
        if os.path.islink(top):
            args += ["--symlink", os.readlink(top), top]
    # The private /tmp comes first: a checkout (and its .venv) may itself live under
    # /tmp, and a tmpfs mounted after the read-only binds would hide them.
    args += ["--perms", "1777", "--size", str(TMPFS_BYTES), "--tmpfs", "/tmp"]
    # bwrap would create the missing parents of a mount point with mode 0700, out of
    # the unprivileged user's reach: create them searchable first.
    args += _parent_dirs(trees + [_KERNEL_MOUNT], trees, exact=("/tmp",))
    for t in trees:
        args += ["--ro-bind", t, t]
    for f in _etc_files():
        args += ["--ro-bind", f, f]
    for trace in _library_traces(trees):
        if os.path.isdir(trace):
            args += ["--tmpfs", trace, "--remount-ro", trace]
        else:
            args += ["--ro-bind", "/dev/null", trace]
    args += [
        "--ro-bind",
        str(kernel_files_path()),
        _KERNEL_MOUNT,
        "--ro-bind",
        str(launcher_path()),
        _LAUNCHER_MOUNT,
        "--proc",
        "/proc",
        "--dev",
        "/dev",
        "--perms",
        "1777",
        "--size",
        str(SHM_BYTES),
        "--tmpfs",
        "/dev/shm",
        *_parent_dirs([tmp], trees, exact=("/tmp",)),
        "--bind",
        tmp,
        tmp,
        "--chdir",
        tmp,
    ]
    return args


def _parent_dirs(paths, existing, exact=()) -> list:
    """``--perms 0755 --dir P`` for every parent of ``paths`` not inside ``existing`` (nor ``/``, ``exact``)."""

    def covered(p):
        return p in exact or any(p == e or p.startswith(e.rstrip("/") + "/") for e in existing)

    parents = []
    for path in paths:
        for parent in reversed(Path(path).parents):
            p = str(parent)
            if p != "/" and not covered(p) and p not in parents:
                parents.append(p)
    out = []
    for p in parents:
        out += ["--perms", "0755", "--dir", p]
    return out


def _kernel_python_args(sandboxed: bool) -> list:
    """``python -I -S boot.py --path ...``: the kernel's interpreter and its whole import path."""
    kernel_dir = _KERNEL_MOUNT if sandboxed else str(kernel_files_path())
    args = [sys.executable, "-I", "-S", f"{kernel_dir}/boot.py", "--path", f"{kernel_dir}/stub"]
    for d in _site_dirs():
        args += ["--path", d]
    return args + ["--"]


def kernel_environment(tmp: Path, sandboxed: bool = True) -> dict:
    """The kernel's whole environment (nothing is inherited from the grader)."""
    tmp = Path(os.path.realpath(tmp))
    venv_bin = str(Path(sys.executable).parent)
    return {
        "PATH": f"{venv_bin}:/usr/local/bin:/usr/bin:/bin",
        "HOME": str(tmp),
        "TMPDIR": "/tmp" if sandboxed else str(tmp),
        "USER": "student",
        "LOGNAME": "student",
        "LANG": "C.UTF-8",
        "LC_ALL": "C.UTF-8",
        "PYTHONNOUSERSITE": "1",
        "PYTHONDONTWRITEBYTECODE": "1",
        "MPLBACKEND": "Agg",
        "MPLCONFIGDIR": str(tmp / ".config" / "matplotlib"),
        "IPYTHONDIR": str(tmp / ".ipython"),
        "JUPYTER_CONFIG_DIR": str(tmp / ".jupyter"),
        "JUPYTER_DATA_DIR": str(tmp / ".local" / "jupyter"),
        "JUPYTER_RUNTIME_DIR": str(tmp / ".local" / "runtime"),
        "JUPYTER_PLATFORM_DIRS": "1",
        "PYDEVD_DISABLE_FILE_VALIDATION": "1",
        # One thread per library: fair timing on a shared machine, and glibc's
        # per-thread arenas would otherwise eat the address-space limit.
        "OPENBLAS_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "NUMEXPR_NUM_THREADS": "1",
        "MALLOC_ARENA_MAX": "2",
    }


def kernel_command(mode: SandboxMode, tmp: Path, limits: KernelLimits, user: str | None, env: dict) -> list:
    """The kernel's full command line (``{connection_file}`` is filled in by jupyter_client)."""
    budget = limits.budget if limits.budget is not None else 10 * limits.timeout + 30
    launcher = _LAUNCHER_MOUNT if mode.sandboxed else str(launcher_path())
    core = [
        sys.executable,
        "-I",
        "-S",
        launcher,
        "--memory",
        str(int(limits.memory)),
        "--fsize",
        str(int(limits.fsize)),
        "--cpu",
        str(int(budget) + 5),
        "--nproc",
        str(MAX_PROCESSES),
        "--connection-file",
        "{connection_file}",
    ]
    if user and is_root():
        core += ["--user", user]
    core += ["--"] + _kernel_python_args(mode.sandboxed) + ["-f", "{connection_file}", "--HistoryManager.enabled=False"]
    if not mode.sandboxed:
        return core
    prefix = bwrap_prefix(mode.bwrap, tmp, as_root=is_root())
    for key, value in env.items():
        prefix += ["--setenv", key, value]
    return prefix + ["--"] + core
