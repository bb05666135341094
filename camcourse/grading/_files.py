"""Small helpers for the files the grader writes: spreadsheet-safe fields, safe names, atomic writes.

A leaf of the grading package (it imports nothing from camcourse), shared by
the batch grader, its reports and the TA's gradebook. None of this is the
notes' mathematics: it is the bookkeeping of grading the exercises.
"""

from __future__ import annotations

import re
from pathlib import Path

from .state import _write_private

__all__ = ["csv_safe", "safe_name", "atomic_write", "fmt_number"]


def fmt_number(x: float) -> str:
    """A score as the CSV and the feedback show it (``2``, ``1.5``)."""
    return f"{x:g}"


def csv_safe(value) -> str:
    """A text field made inert for spreadsheets: a leading ``= + - @`` (or tab/CR) gets a quote.

    Spreadsheets evaluate a cell starting with those characters as a formula
    (``=HYPERLINK(...)`` in a student id); the leading apostrophe is the usual
    way to keep it text.

    Examples
    --------
    >>> csv_safe("=1+2"), csv_safe("alice"), csv_safe("@SUM(A1)")
    ("'=1+2", 'alice', "'@SUM(A1)")
    """
    text = "" if value is None else str(value)
    return "'" + text if text[:1] in ("=", "+", "-", "@", "\t", "\r") else text


def safe_name(text: str) -> str:
    """A student or exercise id as a file name: odd characters become ``_``, never a hidden file.

    Examples
    --------
    >>> safe_name("../etc/passwd"), safe_name("Ann Lee")
    ('_.._etc_passwd', 'Ann Lee')
    """
    name = re.sub(r"[^A-Za-z0-9._@+=, -]", "_", text)[:100] or "_"
    return "_" + name if name.startswith(".") else name


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, readable by the grader's user only (folders created)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_private(path, text.encode("utf-8"))
