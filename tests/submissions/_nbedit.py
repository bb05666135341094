"""Turning the instructor's rotations notebook into test submissions: what the ``_build*.py`` scripts share.

Every submission in this folder starts from ``exercises/source/02-rotations.ipynb``
(all three answers correct) and changes it: a function replaced or renamed, a
cell inserted, the public checks dropped. Notebooks are handled as plain JSON
so that the scripts need nothing but the standard library.
"""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCE = HERE.parent.parent / "exercises" / "source" / "02-rotations.ipynb"


def load() -> dict:
    """A fresh copy of the instructor's notebook."""
    return json.loads(SOURCE.read_text())


def source_of(cell: dict) -> str:
    src = cell["source"]
    return "".join(src) if isinstance(src, list) else src


def new_cell(source: str, cell_id: str, cell_type: str = "code", metadata: dict | None = None) -> dict:
    cell = {"cell_type": cell_type, "id": cell_id, "metadata": metadata or {}, "source": source}
    if cell_type == "code":
        cell.update(execution_count=None, outputs=[])
    return cell


def function_cell(nb: dict, name: str) -> int:
    """Index of the code cell that starts with ``def name(``."""
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code" and source_of(cell).startswith(f"def {name}("):
            return i
    raise KeyError(name)


def replace_function(nb: dict, name: str, source: str) -> dict:
    nb["cells"][function_cell(nb, name)]["source"] = source
    return nb


def rename_function(nb: dict, old: str, new: str) -> dict:
    cell = nb["cells"][function_cell(nb, old)]
    cell["source"] = source_of(cell).replace(f"def {old}(", f"def {new}(", 1)
    return nb


def insert(nb: dict, cell: dict, at: int) -> dict:
    nb["cells"].insert(at, cell)
    return nb


def drop_checks(nb: dict) -> dict:
    """Without the ``check(...)`` cells (a public check of a renamed function would fail at run time)."""
    nb["cells"] = [c for c in nb["cells"] if not (c["cell_type"] == "code" and source_of(c).startswith("check("))]
    return nb


def write(folder: Path, notebooks: dict) -> None:
    """Each notebook as ``<name>.ipynb`` in canonical JSON (sorted keys), so a rebuild is byte-identical."""
    for name, nb in notebooks.items():
        (Path(folder) / f"{name}.ipynb").write_text(json.dumps(nb, indent=1, sort_keys=True) + "\n")
