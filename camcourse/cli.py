"""The ``camcourse`` command: start the course, regenerate figures, release and grade exercises.

Sub-commands, each a thin wrapper over the library:

- ``camcourse lab [FOLDER]``: JupyterLab on the course (§1 to App. C of the notes);
- ``camcourse init DEST``: copy the student edition of the course into ``DEST``
  (:mod:`camcourse.edition`), so that a bare ``pip install camcourse`` can teach;
- ``camcourse figures``: regenerate the notes' figures, Figure 1(a) to Figure 13
  (:func:`camcourse.figures.save_all`);
- ``camcourse release``: student notebooks from the instructor sources of the
  exercises (:mod:`camcourse.grading.release`), ``--check`` that the committed
  ones are current, ``--edition student`` the whole student edition;
- ``camcourse grade``: grade a folder of submissions in fresh, limited kernels
  (:mod:`camcourse.grading.batch`).

Every sub-command reports a bad argument or a failed step the same way, as
``camcourse NAME: error: what went wrong`` on stderr with exit status 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from . import __version__

__all__ = ["main", "build_parser", "lab_command", "CommandError"]


class CommandError(Exception):
    """A sub-command cannot do what it was asked; ``main`` prints it as ``camcourse NAME: error: ...``."""


def _repo_root() -> Path:
    return Path(__file__).resolve().parent.parent


def _checkout() -> Path | None:
    """The repository checkout this package runs from (editable install, source tree), if any."""
    root = _repo_root()
    return root if (root / "notebooks").is_dir() and (root / "pyproject.toml").is_file() else None


def lab_command(args: argparse.Namespace, environ: Mapping[str, str] | None = None) -> list[str]:
    """The ``jupyter lab`` command line that ``camcourse lab`` runs.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed ``lab`` arguments (``dir``, ``no_browser``, ``extra``). The
        first of ``extra``, if it does not start with ``-``, is the course
        folder; the rest goes to ``jupyter lab``.
    environ : mapping, optional
        Environment to read ``DISPLAY`` / ``WAYLAND_DISPLAY`` from; default
        ``os.environ``. Without a display on Linux, ``--no-browser`` is added.

    Returns
    -------
    list of str
        The command, starting with the running Python interpreter. Its fourth
        item is ``--ServerApp.root_dir=FOLDER``: the folder given, else the
        checkout this package runs from.

    Raises
    ------
    CommandError
        If no folder is given outside a checkout (a wheel install: ``camcourse
        init`` makes one), or the folder does not exist.

    Examples
    --------
    >>> cmd = lab_command(build_parser().parse_args(["lab", "--no-browser"]), environ={})
    >>> cmd[1:3], "--no-browser" in cmd
    (['-m', 'jupyterlab'], True)
    """
    environ = os.environ if environ is None else environ
    extra = list(args.extra)
    folder = args.dir
    if extra and not extra[0].startswith("-"):
        folder = folder or extra.pop(0)
    if "--" in extra:
        extra.remove("--")  # what follows it is jupyter's
    if folder is None:
        folder = _checkout()
        if folder is None:
            raise CommandError(
                "no course folder given and none next to the package: "
                "run `camcourse init course`, then `camcourse lab course`"
            )
    folder = Path(folder).resolve()
    if not folder.is_dir():
        raise CommandError(f"folder {str(folder)!r} does not exist (make one with `camcourse init {folder.name}`)")
    cmd = [sys.executable, "-m", "jupyterlab", f"--ServerApp.root_dir={folder}"]
    if (folder / "notebooks").is_dir():
        # Open on the lectures; the exercises sit next to them in the file browser.
        cmd.append("--LabApp.default_url=/lab/tree/notebooks")
    headless = sys.platform.startswith("linux") and not (environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))
    if headless or args.no_browser:
        # Nothing to open a browser on: Jupyter prints the URL with its token instead.
        cmd.append("--no-browser")
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-root")  # Jupyter refuses to run as root otherwise (containers, CI)
    return cmd + extra


def _cmd_lab(args) -> int:
    import importlib.util

    cmd = lab_command(args)
    if importlib.util.find_spec("jupyterlab") is None:
        raise CommandError("JupyterLab is not installed here: pip install 'camcourse[lab]' (or -r locks/lab.txt)")
    print("Starting JupyterLab on", cmd[3].split("=", 1)[1], flush=True)
    os.execv(sys.executable, cmd)
    return 0  # pragma: no cover


def _cmd_init(args) -> int:
    from .edition import build_student_edition, packaged_course

    course = packaged_course()
    if course is None:
        raise CommandError("this installation carries no course: reinstall camcourse from a wheel or a checkout")
    try:
        written = build_student_edition(course, args.dest, library=False)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    print(f"Wrote the course ({len(written)} files) to {args.dest}; start it with: camcourse lab {args.dest}")
    return 0


def _cmd_figures(args) -> int:
    from .figures import save_all

    for path in save_all(args.output):
        print(path)
    return 0


def _cmd_release(args) -> int:
    if args.edition:
        return _release_edition(args)
    from .grading.release import out_of_sync, release_folder

    source = Path(args.source or "exercises/source")
    output = Path(args.output or "exercises")
    if not args.check:
        for path in release_folder(source, output):
            print(path)
        return 0
    stale, orphans, n_released = out_of_sync(source, output)
    for name in stale:
        print(f"{output / name}: out of date with {source / name}", file=sys.stderr)
    for name in orphans:
        print(f"{output / name}: has no instructor source in {source}", file=sys.stderr)
    if stale or orphans:
        print(f"run `camcourse release {source} -o {output}` and commit the result", file=sys.stderr)
        return 1
    print(f"{n_released} student notebooks in {output} match their sources")
    return 0


def _release_edition(args) -> int:
    from .edition import build_student_edition, packaged_course

    if args.output is None:
        raise CommandError("--edition student needs -o DIR, the folder to write the edition to")
    if args.source or args.check:
        raise CommandError("--edition takes no SOURCE and no --check: it releases the whole course")
    root = _checkout() or packaged_course()
    if root is None:
        raise CommandError("no course to release: run from a checkout of the repository")
    written = build_student_edition(root, args.output, library=True)
    print(f"Wrote the student edition ({len(written)} files) to {args.output}")
    return 0


def _cmd_grade(args) -> int:
    from .grading.batch import grade_main

    return grade_main(args)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``camcourse`` and its four sub-commands.

    Returns
    -------
    argparse.ArgumentParser
        Each sub-command's namespace carries its handler as ``func``.

    Examples
    --------
    >>> args = build_parser().parse_args(["grade", "submissions", "--jobs", "2"])
    >>> args.command, args.submissions, args.jobs, args.output
    ('grade', ['submissions'], 2, None)
    """
    # The summary paragraph only: the list of sub-commands is for readers of the code.
    parser = argparse.ArgumentParser(prog="camcourse", description=__doc__.split("\n\n", 1)[0])
    parser.add_argument("--version", action="version", version=f"camcourse {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser(
        "lab", help="start JupyterLab on the course", usage="%(prog)s [FOLDER] [options] [-- jupyter options]"
    )
    p.add_argument("--dir", help="course folder to serve (default: FOLDER, else the repository checkout)")
    p.add_argument("--no-browser", action="store_true", help="do not try to open a browser")
    p.add_argument(
        "extra",
        nargs=argparse.REMAINDER,
        metavar="FOLDER ...",
        help="the course folder (from `camcourse init`), then options passed to jupyter lab",
    )
    p.set_defaults(func=_cmd_lab)

    p = sub.add_parser("init", help="copy the course (student edition) into a new folder")
    p.add_argument("dest", help="folder to create, e.g. course")
    p.set_defaults(func=_cmd_init)

    p = sub.add_parser("figures", help="regenerate the notes' figures")
    p.add_argument("-o", "--output", default="figures", help="output folder (default: figures/)")
    p.set_defaults(func=_cmd_figures)

    p = sub.add_parser("release", help="write student notebooks from instructor sources, or the student edition")
    p.add_argument("source", nargs="?", help="folder of instructor notebooks (default: exercises/source)")
    p.add_argument("-o", "--output", help="output folder (default: exercises/; the edition's folder with --edition)")
    p.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 if the student notebooks differ from a fresh release (for CI)",
    )
    p.add_argument(
        "--edition",
        choices=["student"],
        help="write the whole student edition (lectures, exercises, library, no solutions) to -o",
    )
    p.set_defaults(func=_cmd_release)

    p = sub.add_parser("grade", help="grade a folder (or list) of submitted notebooks")
    p.add_argument("submissions", nargs="+", help="submitted .ipynb files or folders of them")
    p.add_argument("-o", "--output", help="one CSV for all exercises (default: grades-<exercise>.csv each)")
    p.add_argument("--feedback", help="folder for per-student Markdown feedback (<exercise>/<student>.md)")
    p.add_argument("--jobs", type=int, default=1, help="submissions graded in parallel (default: 1)")
    p.add_argument("--timeout", type=float, default=60.0, help="seconds per cell (default: 60)")
    p.add_argument("--memory-gb", type=float, default=2.0, help="memory cap per kernel in GB (default: 2)")
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    p.add_argument("--seed", type=int, help="fix the hidden inputs (default: a secret key per run)")
    p.add_argument("--state", help="grader's private state folder (default: .camcourse-state next to the grades)")
    p.add_argument("--only", action="append", metavar="STUDENT", help="grade only this student (repeatable)")
    p.add_argument("--force", action="store_true", help="regrade submissions already graded")
    p.add_argument(
        "--keep-going",
        action="store_true",
        help="run the cells after one that timed out or killed the kernel (default: stop there)",
    )
    p.add_argument(
        "--unsafe-no-sandbox",
        action="store_true",
        help="grade even when no sandbox can be built (kernels then see the grader's files)",
    )
    p.add_argument("--roster", help="CSV of the students expected to submit (column 'student')")
    p.add_argument(
        "--deadline",
        action="append",
        metavar="[EXERCISE=]WHEN",
        help="deadline, ISO date-time (repeatable, one per exercise)",
    )
    p.add_argument(
        "--late-penalty",
        type=float,
        default=10.0,
        metavar="PERCENT",
        help="percent of the points lost per day started late (default: 10)",
    )
    p.add_argument("--review-dir", help="folder of the written-answer review files (default: review/)")
    p.add_argument("--gradebook", help="gradebook across exercises (default: gradebook.csv)")
    p.add_argument("--canvas", help="also write a Canvas grade-import CSV here")
    p.set_defaults(func=_cmd_grade)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``camcourse`` with the command-line arguments ``argv``.

    Parameters
    ----------
    argv : list of str, optional
        Arguments after the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit status of the sub-command: 0 on success, 1 when it ran but
        found a problem (``release --check``: stale notebooks; ``grade``: a
        submission hit a grader error), 2 when it could not run (the message
        ``camcourse NAME: error: ...`` on stderr). ``--help``, ``--version``
        and malformed arguments exit through ``SystemExit``, as argparse does.

    Examples
    --------
    >>> import contextlib, io
    >>> out = io.StringIO()
    >>> with contextlib.redirect_stdout(out):
    ...     try:
    ...         main(["--version"])
    ...     except SystemExit as exc:
    ...         status = exc.code
    >>> status, out.getvalue().startswith("camcourse ")
    (0, True)
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ImportError as exc:
        # A role's install without this command's packages, or the student edition (no grader).
        missing = exc.name or str(exc)
        hint = (
            "the student edition has no grader"
            if missing.startswith("camcourse.")
            else "install the role that provides it: pip install 'camcourse[grade]' (release, grade) "
            "or 'camcourse[lab]' (lab); see the README, Installs"
        )
        print(f"{parser.prog} {args.command}: error: {missing} is not installed here; {hint}", file=sys.stderr)
        return 2
    except (CommandError, ValueError, OSError) as exc:
        # The message names the argument and what is wrong with it; a traceback adds nothing.
        print(f"{parser.prog} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog} {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
