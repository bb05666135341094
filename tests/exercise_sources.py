"""The instructor sources of the exercises, run in-process: the model answers the grading tests compare with.

A helper for tests/test_grading.py and tests/test_exercise_checks.py (not a
test module). The exercises cover the notes part by part; see
:mod:`camcourse.grading`.
"""

from __future__ import annotations

import contextlib
import functools
import io
from pathlib import Path

import nbformat

SOURCES = Path(__file__).resolve().parent.parent / "exercises" / "source"


@functools.cache
def source_namespace(exercise: str) -> dict:
    """The namespace of an instructor source after running all its code cells (``check`` output silenced).

    Cached: every caller gets the same dict, so treat it as read-only.
    """
    nb = nbformat.read(SOURCES / f"{exercise}.ipynb", as_version=4)
    ns: dict = {}
    with contextlib.redirect_stdout(io.StringIO()):
        for cell in nb.cells:
            if cell.cell_type == "code":
                exec(compile(cell.source, exercise, "exec"), ns)
    return ns
