"""Keeping kernel text out of reach of other students' data before it reaches a feedback file.

A submission controls its own exception messages; :class:`Redactor` cuts them
to one short line and blanks anything of the grader's environment, its paths,
other submissions' file names and lines of their code. Part of the exercises'
grading (threat model: ``docs/grading.md``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["Redactor", "code_lines", "public_lines", "TEXT_LIMIT"]

#: Characters of kernel text a feedback line keeps.
TEXT_LIMIT = 300


class Redactor:
    """Cleans text that came from a kernel before it reaches a feedback file.

    A submission controls its exception messages; with the sandbox it sees
    nothing of the grader's, but as a second line the text is cut to one
    short line and anything of the grader's environment, its paths, the other
    submissions' file names and lines of their code is replaced by ``[...]``.
    """

    def __init__(self, subs, extra_paths=()):
        secrets_ = {v for v in os.environ.values() if len(v) >= 8}
        for p in extra_paths:
            if p:
                secrets_.add(str(p))
        secrets_ |= {str(Path.home())} if len(str(Path.home())) > 1 else set()
        self.common = sorted(secrets_, key=len, reverse=True)
        public = public_lines()
        self.owned: dict = {}  # text -> set of students it belongs to
        for s in subs:
            for t in (s.path.name, str(s.path), str(s.path.parent)):
                self.owned.setdefault(t, set()).add(s.student)
            for line in code_lines(s.data) - public:
                self.owned.setdefault(line, set()).add(s.student)

    def __call__(self, text, student: str) -> str:
        # Redact before cutting: a secret split by the cut would otherwise leak its start.
        text = " ".join(str(text)[:20000].split())
        text = "".join(ch for ch in text if ch.isprintable())
        for s in self.common:
            if s in text:
                text = text.replace(s, "[...]")
        for s, owners in self.owned.items():
            if owners != {student} and s in text:
                text = text.replace(s, "[...]")
        if len(text) > TEXT_LIMIT:
            text = text[: TEXT_LIMIT - 3] + "..."
        return text


def code_lines(data: bytes) -> set:
    """Lines of 25 characters or more of a notebook's code cells, whitespace normalised."""
    try:
        cells = json.loads(data.decode("utf-8", "replace")).get("cells", [])
    except (ValueError, AttributeError):
        return set()
    out = set()
    for cell in cells if isinstance(cells, list) else []:
        if not isinstance(cell, dict) or cell.get("cell_type") != "code":
            continue
        src = cell.get("source", "")
        src = "".join(src) if isinstance(src, list) else str(src)
        for line in src.splitlines():
            line = " ".join(line.split())
            if len(line) >= 25:
                out.add(line)
    return out


_PUBLIC: set | None = None


def public_lines() -> set:
    """Code lines of the released student notebooks: public, so never worth redacting."""
    global _PUBLIC
    if _PUBLIC is None:
        folder = Path(__file__).resolve().parents[2] / "exercises"
        _PUBLIC = set()
        for p in sorted(folder.glob("*.ipynb")) if folder.is_dir() else []:
            try:
                _PUBLIC |= code_lines(p.read_bytes())
            except OSError:
                pass
    return _PUBLIC
