"""The student edition: what a class receives, without the solutions or the grader.

The repository is the instructor edition: it holds the worked solutions of the
exercises (``exercises/source/``), the grader's test submissions (``tests/``)
and the batch grader. The student edition keeps what a student works with:

- the lectures (``notebooks/``, the course map among them), the student
  exercises (``exercises/*.ipynb``, released from the sources with every
  solution block replaced by ``raise NotImplementedError``), the figures and
  ``docs/`` (the conventions);
- with ``library=True``, the library: every module of ``camcourse`` but the
  grader's own (the modules of :mod:`camcourse.grading` that the instant
  checks do not import: the batch grader that draws the hidden inputs, the
  sandbox, the grade state), plus what installs it (``pyproject.toml``, the lab
  lock, ``binder/``) and the licence files.

Nothing of the notes' mathematics is withheld: the library implements every
equation and is public. Graded work is judged on hidden inputs, drawn afresh
by the grader for each run, in an isolated kernel that cannot import
``camcourse``; copies of library code are flagged.

This module uses the standard library only: it runs at wheel-build time
(``setup.py`` ships the course without the library as package data, for
``camcourse init``) and in a bare install.
"""

from __future__ import annotations

import ast
import fnmatch
import os
import shutil
from pathlib import Path
from typing import Union

PathLike = Union[str, "os.PathLike[str]"]

__all__ = ["build_student_edition", "course_files", "grader_only_modules", "packaged_course", "STUDENT_README"]

#: Course material copied into every edition, as globs relative to the repository root.
COURSE_GLOBS = ("notebooks/*.ipynb", "exercises/*.ipynb", "figures/*.png", "figures/*.svg", "docs/*.md")
#: What installs the library in a full edition (missing ones are skipped).
LIBRARY_FILES = (
    "pyproject.toml",
    "setup.py",
    "MANIFEST.in",
    "locks/build.txt",
    "locks/lab.txt",
    "binder/requirements.txt",
    "binder/runtime.txt",
    "binder/postBuild",
)
LICENCE_FILES = ("LICENSE", "LICENSE-content", "CITATION.cff", "CHANGELOG.md")
#: Never in an edition, wherever they sit: instructor material and grader output.
EXCLUDED = ("*instructor*", "docs/grading*", "*solution*", "*/source/*", ".camcourse-state*", "grades*.csv", "*.pyc")

STUDENT_README = """\
# camcourse: Real Cameras and their Calibration (student edition)

The lectures of the course are in `notebooks/` (start with the course map), the exercises in
`exercises/`. Start JupyterLab on this folder with

```sh
camcourse lab .
```

or, without the `camcourse` command installed yet, from this folder:

```sh
python -m venv .venv                  # Windows: py -m venv .venv
.venv/bin/pip install -r locks/lab.txt   # Windows: .venv\\Scripts\\pip ...
.venv/bin/pip install --no-deps .
.venv/bin/camcourse lab .
```

In an exercise, write each function where it says `raise NotImplementedError`, then run the
`check(...)` cell below it: it runs the public checks at once and says what is wrong. Your grade
comes from hidden checks on fresh inputs, run in a kernel that cannot import `camcourse`, so
answers that call or copy the library do not count. Hand in the `.ipynb` file, named after
yourself.

The course follows the lecture notes *Real Cameras and their Calibration* by Carlo Tomasi. The
notebooks, exercises and figures are licensed under CC BY 4.0 (`LICENSE-content`), the code under
the MIT licence (`LICENSE`).
"""

_STUDENT_MAKEFILE = """\
# Student edition: `make lab` sets up .venv from locks/lab.txt and starts JupyterLab here.
PYTHON ?= python3
PY := .venv/bin/python

.venv/.lab-stamp: locks/build.txt locks/lab.txt pyproject.toml
\ttest -x $(PY) || $(PYTHON) -m venv .venv
\t$(PY) -m pip install --quiet --require-hashes -r locks/build.txt
\t$(PY) -m pip install --quiet --require-hashes -r locks/lab.txt
\t$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
\ttouch $@

lab: .venv/.lab-stamp
\t.venv/bin/camcourse lab .
.PHONY: lab
"""


def _excluded(rel: str) -> bool:
    return any(
        fnmatch.fnmatch(rel.lower(), pattern) or fnmatch.fnmatch("/" + rel.lower(), pattern) for pattern in EXCLUDED
    )


def course_files(root: PathLike) -> list[str]:
    """The course material of the repository at ``root``, as sorted relative paths.

    Examples
    --------
    >>> files = course_files(Path(__file__).resolve().parent.parent)
    >>> any(f.startswith("notebooks/") for f in files), any("source" in f for f in files)
    (True, False)
    """
    root = Path(root)
    found = {p.relative_to(root).as_posix() for g in COURSE_GLOBS for p in root.glob(g) if p.is_file()}
    return sorted(f for f in found if not _excluded(f))


def _imports(path: Path, package: str) -> set[str]:
    """Dotted names of the ``camcourse`` modules that ``path`` (a module of ``package``) imports."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            names.add(stem)
            names.update(f"{stem}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return {n for n in names if n == "camcourse" or n.startswith("camcourse.")}


def grader_only_modules(package_dir: PathLike) -> list[str]:
    """Files of ``camcourse/grading`` that the student-side checks never import.

    The instant checks (``from camcourse.grading import check``) need the
    registry and the questions' public cases; everything else in the grading
    package serves the batch grader only. Found by following the imports of
    ``camcourse.grading`` (its ``__init__``), so a grader module added later is
    left out without being listed here.

    Parameters
    ----------
    package_dir : str or Path
        The ``camcourse`` package folder.

    Returns
    -------
    list of str
        Paths relative to ``package_dir`` (``grading/batch.py``, ...), sorted.
    """
    package_dir = Path(package_dir)
    modules: dict[str, tuple[Path, str]] = {}
    for path in package_dir.rglob("*.py"):
        rel = path.relative_to(package_dir).with_suffix("")
        parts = ("camcourse",) + rel.parts
        if parts[-1] == "__init__":
            name, package = ".".join(parts[:-1]), ".".join(parts[:-1])
        else:
            name, package = ".".join(parts), ".".join(parts[:-1])
        modules[name] = (path, package)
    reached: set[str] = set()
    todo = ["camcourse.grading"]
    while todo:
        name = todo.pop()
        if name in reached or name not in modules:
            continue
        reached.add(name)
        # Importing a submodule runs its parent packages' __init__ first.
        parent = name.rsplit(".", 1)[0]
        todo.append(parent)
        todo.extend(_imports(*modules[name]))
    grading = [n for n in modules if n.startswith("camcourse.grading")]
    return sorted(modules[n][0].relative_to(package_dir).as_posix() for n in grading if n not in reached)


def _library_files(root: Path) -> list[str]:
    package = root / "camcourse"
    leave_out = set(grader_only_modules(package))
    files = []
    for path in sorted(package.rglob("*")):
        rel = path.relative_to(package).as_posix()
        if not path.is_file() or "__pycache__" in rel or rel.startswith("_course/") or rel.endswith(".pyc"):
            continue
        if rel in leave_out or any(
            rel.startswith(m[: -len("__init__.py")]) for m in leave_out if m.endswith("/__init__.py")
        ):
            continue
        files.append(f"camcourse/{rel}")
    return files


def build_student_edition(root: PathLike, dest: PathLike, library: bool = True) -> list[Path]:
    """Write the student edition of the course at ``root`` into ``dest``.

    Parameters
    ----------
    root : str or Path
        A checkout of the repository (instructor edition), or a student edition.
    dest : str or Path
        Folder to write; it must not exist yet or be empty, and must not lie in ``root``'s
        ``exercises/`` or ``notebooks/``.
    library : bool, default True
        Also copy the library (without the grader's modules) and what installs it. ``False``
        gives the course alone, as shipped in the wheel for ``camcourse init``.

    Returns
    -------
    list of Path
        The files written, sorted.

    Raises
    ------
    ValueError
        If ``root`` holds no course (no ``notebooks/``), ``dest`` is not empty, or
        ``library`` is not a bool.
    """
    # as _validate.as_bool, spelled out: setup.py loads this file alone, outside the package
    if not isinstance(library, bool):
        raise ValueError(f"library must be True or False, got {library!r}")
    root, dest = Path(root).resolve(), Path(dest)
    if not (root / "notebooks").is_dir():
        raise ValueError(f"root must be a course folder with notebooks/, {str(root)!r} has none")
    if dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
        raise ValueError(f"dest must be a new or empty folder, {str(dest)!r} is not empty")
    files = course_files(root)
    extra = [f for f in LICENCE_FILES if (root / f).is_file()]
    if library:
        extra += [f for f in LIBRARY_FILES if (root / f).is_file()] + _library_files(root)
    dest.mkdir(parents=True, exist_ok=True)
    written = []
    for rel in files + extra:
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, target)
        if rel == "binder/postBuild":
            target.chmod(0o755)
        written.append(target)
    (dest / "README.md").write_text(STUDENT_README, encoding="utf-8")
    written.append(dest / "README.md")
    if library:
        (dest / "Makefile").write_text(_STUDENT_MAKEFILE, encoding="utf-8")
        written.append(dest / "Makefile")
    return sorted(written)


def packaged_course() -> Path | None:
    """The course shipped inside an installed wheel, or the checkout's root; ``None`` if neither.

    Examples
    --------
    >>> (packaged_course() / "notebooks").is_dir()
    True
    """
    here = Path(__file__).resolve().parent
    if (here / "_course" / "notebooks").is_dir():
        return here / "_course"
    if (here.parent / "notebooks").is_dir() and (here.parent / "pyproject.toml").is_file():
        return here.parent  # a checkout (editable install or source tree)
    return None
