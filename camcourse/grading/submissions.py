"""Finding the submissions of a batch and reading what a notebook says about itself.

:func:`collect_submissions` walks the folders a TA names (any case of
``.ipynb``, LMS bulk-download layouts) and gives each notebook its student
id; :func:`guess_exercise` reads which exercise a notebook answers and
:func:`written_answers` collects its written-answer cells for the TA. Part of
the exercises' grading, not of the notes' mathematics.
"""

from __future__ import annotations

import datetime as _dt
import os
import re
from dataclasses import dataclass
from pathlib import Path

from . import registry
from .registry import EXERCISES, QUESTIONS, canonical_id

__all__ = ["Submission", "collect_submissions", "guess_exercise", "written_answers"]

_SKIP_DIRS = {".ipynb_checkpoints", "__MACOSX", "__pycache__"}
# Canvas bulk downloads: ``name[_LATE]_userid_attachmentid_original.ipynb``.
_CANVAS = re.compile(r"^(?P<name>[^_]+?)(?P<late>_LATE)?_(?P<uid>\d+)_(?P<aid>\d+)_(?P<orig>.+)$")
# Moodle bulk downloads: a folder ``Full Name_12345_assignsubmission_file_`` per student.
_MOODLE = re.compile(r"_assignsubmission_\w*?_?$")


@dataclass
class Submission:
    """One submitted notebook: who, where, and (once read) its bytes and hash."""

    student: str
    path: Path
    data: bytes = b""
    sha256: str = ""
    source: str = ""
    submitted: str | None = None
    late_flag: bool = False
    in_folder: bool = False


def _student_from_name(stem: str) -> tuple:
    m = _CANVAS.match(stem)
    if m:
        return m.group("name"), bool(m.group("late"))
    return stem, False


def _submitted_time(path: Path) -> str | None:
    # nbgrader's convention: a timestamp.txt next to the notebook; otherwise the file's mtime.
    stamp = path.parent / "timestamp.txt"
    if stamp.is_file() and not stamp.is_symlink():
        try:
            text = stamp.read_text(encoding="utf-8")[:100].strip().replace(" UTC", "+00:00")
            t = _dt.datetime.fromisoformat(text)
            if t.tzinfo is None:
                t = t.replace(tzinfo=_dt.UTC)
            return t.isoformat(timespec="seconds")
        except (OSError, ValueError):
            pass
    try:
        return _dt.datetime.fromtimestamp(path.stat().st_mtime, _dt.UTC).isoformat(timespec="seconds")
    except OSError:
        return None


def _walk(root: Path):
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        dirnames[:] = sorted(d for d in dirnames if d not in _SKIP_DIRS and not d.startswith("."))
        for name in sorted(filenames):
            if name.lower().endswith(".ipynb") and not name.startswith("."):
                p = Path(dirpath) / name
                if p.is_file() and not p.is_symlink():
                    yield p


def collect_submissions(paths) -> list:
    """Notebooks named on the command line or found, recursively, in folders.

    Any case of ``.ipynb`` counts; hidden folders and ``.ipynb_checkpoints``
    are skipped. The student id is

    * the file stem for a notebook directly in a given folder (or given
      itself), except that a Canvas bulk-download name
      ``name[_LATE]_userid_fileid_original.ipynb`` gives ``name`` (``_LATE``
      is remembered);
    * the name of the first folder below the given one for a notebook in a
      subfolder (an LMS layout with one folder per student; Moodle's
      ``_assignsubmission_file_`` suffix is dropped).

    Raises ``ValueError`` when nothing is found, a path does not exist, or two
    top-level files give the same student id.
    """
    found = []
    for p in map(Path, paths):
        if p.is_dir():
            for f in _walk(p):
                rel = f.relative_to(p)
                if len(rel.parts) == 1:
                    student, late = _student_from_name(f.stem)
                    found.append(Submission(student, f, late_flag=late, source=str(f)))
                else:
                    folder = _MOODLE.sub("", rel.parts[0]) or rel.parts[0]
                    found.append(
                        Submission(folder, f, source=str(f), in_folder=True, late_flag="_LATE" in rel.parts[0])
                    )
        elif p.is_file():
            student, late = _student_from_name(p.stem)
            found.append(Submission(student, p, late_flag=late, source=str(p)))
        else:
            raise ValueError(f"submissions must be .ipynb files or folders, {str(p)!r} does not exist")
    if not found:
        raise ValueError(f"no .ipynb submissions found in {', '.join(map(str, paths))}")
    seen = {}
    out = []
    for s in found:
        key = (s.student, s.in_folder)
        if not s.in_folder and key in seen and seen[key].path.resolve() != s.path.resolve():
            raise ValueError(
                f"two submissions have the student id {s.student!r} (the file stem): "
                f"{seen[key].path} and {s.path}; rename one"
            )
        if key in seen and seen[key].path.resolve() == s.path.resolve():
            continue
        seen[key] = s
        out.append(s)
    for s in out:
        s.submitted = _submitted_time(s.path)
    return out


def guess_exercise(nb) -> str | None:
    """The exercise a notebook answers (``None`` when nothing matches).

    Its ``camcourse.exercise`` metadata, else the best match of its ``check``
    calls (old question ids included) and ``def`` names.
    """
    meta = (nb.get("metadata") or {}).get("camcourse") or {}
    if isinstance(meta, dict) and meta.get("exercise") in EXERCISES:
        return meta["exercise"]
    code = "\n".join(
        c.get("source", "") if isinstance(c.get("source", ""), str) else "".join(c["source"])
        for c in nb.get("cells", [])
        if c.get("cell_type") == "code"
    )
    ids = {canonical_id(i) for i in re.findall(r"check\(\s*['\"]([A-Za-z0-9_]+)['\"]", code)}
    defs = set(re.findall(r"^\s*def\s+([A-Za-z_][A-Za-z0-9_]*)", code, flags=re.M))
    best, score = None, 0
    for ex in EXERCISES.values():
        s = 2 * len(ids & set(ex.questions)) + len(defs & {QUESTIONS[q].function for q in ex.questions})
        if s > score:
            best, score = ex.id, s
    return best


def written_answers(nb) -> list:
    """Written-answer cells: markdown cells tagged ``camcourse.written`` (or nbgrader's manual grading)."""
    out = []
    for cell in nb.get("cells", []):
        if cell.get("cell_type") != "markdown":
            continue
        meta = cell.get("metadata") or {}
        cc, ng = meta.get("camcourse") or {}, meta.get("nbgrader") or {}
        wid, points = None, None
        if isinstance(cc, dict) and isinstance(cc.get("written"), str):
            wid, points = cc["written"], cc.get("points")
        elif isinstance(ng, dict) and ng.get("solution") and isinstance(ng.get("grade_id"), str):
            wid, points = ng["grade_id"], ng.get("points")
        if wid is None or not re.fullmatch(r"[A-Za-z0-9_.-]{1,60}", wid):
            continue
        written = getattr(registry, "WRITTEN", {})
        if wid in written:
            points = written[wid].points
        try:
            points = float(points)
        except (TypeError, ValueError):
            points = 0.0
        src = cell.get("source", "")
        src = "".join(src) if isinstance(src, list) else str(src)
        out.append({"id": wid, "points": points, "text": src[:20000]})
    return out
