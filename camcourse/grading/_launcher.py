"""Kernel launch wrapper used by ``camcourse grade``: apply limits, drop privileges, exec the kernel.

Run as a script by file path with ``python -I -S`` (never imported by the
kernel), before the student's code exists in the process. Inside the
bubblewrap sandbox it is the first program that runs, still as root:

    python -I -S _launcher.py --memory BYTES --fsize BYTES --cpu SECONDS --nproc N \\
        [--user UID:GID] --connection-file PATH -- python -I -S boot.py ...

* ``RLIMIT_AS`` caps the address space, so a 20 GB allocation raises
  ``MemoryError`` in the cell instead of taking the machine down;
* ``RLIMIT_FSIZE`` caps any file the kernel writes, ``RLIMIT_CORE`` = 0;
* ``RLIMIT_CPU`` bounds the CPU seconds of each process (a busy loop in a
  leftover child cannot outlive the submission's time budget);
* ``RLIMIT_NPROC`` bounds the processes and threads of the kernel's user (each
  parallel job has its own user, see :func:`camcourse.grading.sandbox.slot_user`);
* with ``--user`` and root, the kernel's folder and connection file are handed
  to that unprivileged user and the process becomes it for good (real,
  effective and saved ids, no supplementary groups, hence no capabilities).
"""

from __future__ import annotations

import os
import resource
import sys


def _set_limit(which, value):
    soft, hard = resource.getrlimit(which)
    if hard != resource.RLIM_INFINITY:
        value = min(value, hard)
    resource.setrlimit(which, (value, value))


def main(argv):
    split = argv.index("--")
    opts, cmd = argv[:split], argv[split + 1 :]
    args = dict(zip(opts[0::2], opts[1::2]))
    _set_limit(resource.RLIMIT_AS, int(args["--memory"]))
    _set_limit(resource.RLIMIT_FSIZE, int(args["--fsize"]))
    _set_limit(resource.RLIMIT_CORE, 0)
    if "--cpu" in args:
        _set_limit(resource.RLIMIT_CPU, int(args["--cpu"]))
    user = args.get("--user")
    if user and os.geteuid() == 0:
        uid, gid = (int(v) for v in user.split(":"))
        if uid == 0 or gid == 0:
            raise SystemExit("refusing to run a kernel as root")
        os.chown(args["--connection-file"], uid, gid)
        os.chown(os.getcwd(), uid, gid)
        # Threads count against RLIMIT_NPROC on Linux: room for the kernel's own
        # threads, not for a fork bomb.
        _set_limit(resource.RLIMIT_NPROC, int(args.get("--nproc", 256)))
        os.setgroups([])
        os.setresgid(gid, gid, gid)
        os.setresuid(uid, uid, uid)
        if os.geteuid() == 0 or os.getegid() == 0:
            raise SystemExit("could not drop root privileges")
    os.execv(cmd[0], cmd)


if __name__ == "__main__":
    main(sys.argv[1:])
