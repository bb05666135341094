"""Re-execute the course's notebooks deterministically and store them in canonical form (``make notebooks``).

The lecture notebooks are committed with their outputs (strict nbval compares them
on every test run, and the website shows them). Regenerating those outputs must
give the same bytes whenever the code and the pinned environment are the same, so
that a diff shows a change of behaviour and nothing else. This script:

* runs each notebook top to bottom in a fresh kernel of this interpreter (the
  venv's, whatever ``python`` is on ``PATH``), with ``PYTHONHASHSEED=0``,
  ``MPLBACKEND=Agg`` (what nbval sees in ``make test``), ``TZ=UTC`` and
  ``SOURCE_DATE_EPOCH=0``; the notebooks seed their own random generators;
* keeps the notebook's kernel name (``python3``) and its cell ids;
* writes it in canonical form: validated and normalized by nbformat, keys sorted,
  one-space indent; consecutive prints to the same stream joined into one output
  (the kernel splits them by timing); no execution timestamps (nbclient's timing metadata is not
  recorded and old ``execution`` entries are dropped); the random ids of the
  explorers' widget models replaced by ids derived from the notebook's name and
  the models' order, everywhere they are referenced.

Exercise notebooks are stored without outputs and are left alone unless they
carry some. Usage::

    python tools/notebooks.py                    # every lecture notebook, in place
    python tools/notebooks.py notebooks/03-*.ipynb
    python tools/notebooks.py --check            # run, compare, write nothing; exit 1 on a difference
    python tools/notebooks.py --canonical-only   # rewrite in canonical form without executing
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import os
import re
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ENV = {"PYTHONHASHSEED": "0", "MPLBACKEND": "Agg", "TZ": "UTC", "SOURCE_DATE_EPOCH": "0"}
# Cell metadata that only records when and how long a cell ran.
TIMING_KEYS = ("execution", "ExecuteTime", "collapsed_timing")
WIDGET_STATE = "application/vnd.jupyter.widget-state+json"
MODEL_ID = re.compile(r"\b[0-9a-f]{32}\b")


def default_notebooks() -> list[Path]:
    """The lecture notebooks, and the exercise notebooks that are stored with outputs."""
    lectures = sorted((REPO / "notebooks").glob("*.ipynb"))
    exercises = [p for p in sorted((REPO / "exercises").glob("*.ipynb")) if _has_outputs(json.loads(p.read_text()))]
    return lectures + exercises


def _has_outputs(nb: dict) -> bool:
    return any(c.get("outputs") or c.get("execution_count") for c in nb["cells"] if c["cell_type"] == "code")


def _stable_id(stem: str, kind: str, index: int, length: int) -> str:
    return hashlib.sha1(f"camcourse:{stem}:{kind}:{index}".encode()).hexdigest()[:length]


def _coalesce_streams(outputs):
    """Join consecutive stdout (or stderr) outputs: how prints are split into messages depends on
    the kernel's flush timing, not on the code."""
    merged = []
    for out in outputs:
        prev = merged[-1] if merged else None
        if (
            out.get("output_type") == "stream"
            and prev is not None
            and prev.get("output_type") == "stream"
            and prev.get("name") == out.get("name")
        ):
            prev["text"] = _text(prev["text"]) + _text(out["text"])
        else:
            merged.append(out)
    return merged


def _text(text) -> str:
    return "".join(text) if isinstance(text, list) else text


def canonical(nb, stem: str):
    """``nb`` (an nbformat NotebookNode) in canonical form; a new object, ``nb`` is not changed."""
    import nbformat

    nb = copy.deepcopy(nb)
    for index, cell in enumerate(nb.cells):
        for key in TIMING_KEYS:
            cell.metadata.pop(key, None)
        if not cell.get("id"):
            cell["id"] = _stable_id(stem, "cell", index, 8)
        if cell.cell_type == "code":
            cell.outputs = _coalesce_streams(cell.outputs)
    # Widget models get random uuids at every run: number them in the order the kernel made
    # them (the order of the stored state), then in the order outputs mention the rest.
    text = json.dumps(nb, sort_keys=False)
    state = nb.metadata.get("widgets", {}).get(WIDGET_STATE, {}).get("state", {})
    order = list(state)
    for found in MODEL_ID.findall(text):
        if found not in order and f'"model_id": "{found}"' in text:
            order.append(found)
    stable = [_stable_id(stem, "widget", index, 32) for index in range(len(order))]
    if set(order) != set(stable):  # already canonical (stored sorted): keep the names
        for old, new in zip(order, stable):
            text = text.replace(old, new)
    nb = nbformat.from_dict(json.loads(text))
    _, nb = nbformat.validator.normalize(nb)
    nb = nbformat.from_dict(nb)
    nbformat.validate(nb)
    return nb


def serialize(nb) -> str:
    import nbformat

    return nbformat.writes(nb) + "\n"  # nbformat: sorted keys, indent 1; git wants the newline


def execute(nb, folder: Path, timeout: int):
    """Run ``nb`` in a fresh kernel of this interpreter, working directory ``folder``."""
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient

    name = nb.metadata.get("kernelspec", {}).get("name", "python3")
    km = KernelManager(kernel_name=name)
    # The kernelspec says "python": pin it to this interpreter, so that the venv's packages
    # (the pinned environment) run the notebook whatever PATH says.
    km.kernel_spec.argv[0] = sys.executable
    client = NotebookClient(
        nb,
        km=km,
        timeout=timeout,
        record_timing=False,
        store_widget_state=True,
        resources={"metadata": {"path": str(folder)}},
    )
    client.execute()
    return nb


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("paths", nargs="*", type=Path, help="notebooks (default: the lecture notebooks)")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if a notebook would change")
    parser.add_argument("--canonical-only", action="store_true", help="rewrite in canonical form, do not execute")
    parser.add_argument("--timeout", type=int, default=600, help="seconds a cell may take (default 600)")
    args = parser.parse_args(argv)

    import nbformat

    os.environ.update(ENV)  # inherited by every kernel started below
    paths = [p.resolve() for p in args.paths] or default_notebooks()
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        parser.error(f"no such notebook: {', '.join(missing)}")
    changed = []
    for path in paths:
        before = path.read_text(encoding="utf-8")
        nb = nbformat.reads(before, as_version=4)
        start = time.perf_counter()
        if not args.canonical_only:
            execute(nb, path.parent, args.timeout)
        after = serialize(canonical(nb, path.stem))
        state = "unchanged" if after == before else "changed"
        rel = path.relative_to(REPO) if path.is_relative_to(REPO) else path
        print(f"{rel}: {state} ({time.perf_counter() - start:.1f} s, {len(after.encode()) / 1e6:.2f} MB)", flush=True)
        if after != before:
            changed.append(rel)
            if not args.check:
                path.write_text(after, encoding="utf-8")
    if args.check and changed:
        print(f"{len(changed)} notebook(s) would change: {', '.join(map(str, changed))}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
