"""Start an IPython kernel with an explicit ``sys.path`` (run as ``python -I -S boot.py``).

``-I -S`` keeps the interpreter from reading ``PYTHON*`` variables, the user's
site folder and every ``.pth`` file (an editable install's finder is one), so
the kernel's import path is exactly the folders named here:

    python -I -S boot.py --path DIR [--path DIR ...] -- -f CONNECTION_FILE [kernel options]
"""

import sys


def _probe():
    """What the grader runs once before a batch: can a kernel start here, and is camcourse the stub?"""
    import os

    import ipykernel.kernelapp  # noqa: F401
    import numpy  # noqa: F401

    import camcourse

    if hasattr(camcourse, "rotation") or "stub" not in (camcourse.__file__ or ""):
        raise SystemExit(f"camcourse is not the stub here: {camcourse.__file__}")
    print(f"camcourse-probe-ok uid={os.getuid()}")


def main(argv):
    split = argv.index("--")
    opts, rest = argv[:split], argv[split + 1 :]
    extra = [value for flag, value in zip(opts[0::2], opts[1::2]) if flag == "--path"]
    # The stub comes first so that ``camcourse`` resolves to it; the standard
    # library keeps its place; third-party folders come last.
    sys.path[:] = extra[:1] + [p for p in sys.path if p] + extra[1:]
    if rest == ["--probe"]:
        _probe()
        return
    sys.argv = ["ipykernel_launcher"] + rest
    from ipykernel import kernelapp

    kernelapp.launch_new_instance()


if __name__ == "__main__":
    main(sys.argv[1:])
