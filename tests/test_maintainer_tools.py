"""The maintainer's tools: ``make notebooks``' canonical form, the notebook size budget, pre-commit, ruff.

``tools/notebooks.py`` must give the same bytes for the same notebook (so a diff
shows a change of behaviour): its canonical form is checked here on a notebook
built in the test, with the random parts a kernel run leaves (timestamps, widget
model ids) and without executing anything. The full re-execution is what
``make notebooks`` does (CONTRIBUTING.md).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import uuid
from pathlib import Path

import nbformat
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]

# Switched on by the coordinator once `make format` has been applied to the whole repository
# (after everyone has landed): set RUFF_ENFORCED = True. Until then the repository is not
# ruff-clean (about 80 findings, all but 6 fixed by `make format`), and the test says so.
RUFF_ENFORCED = True


def _load(name):
    spec = importlib.util.spec_from_file_location(f"camcourse_tools_{name}", ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


notebooks_tool = _load("notebooks")
size_tool = _load("notebook_size")


def _executed_notebook(seed):
    """A notebook as a kernel run leaves it: timing metadata and fresh random widget ids."""
    rnd = uuid.UUID(int=seed)  # fixed per seed, different between seeds
    ids = [uuid.uuid5(rnd, str(i)).hex for i in range(3)]
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["widgets"] = {
        notebooks_tool.WIDGET_STATE: {
            "version_major": 2,
            "version_minor": 0,
            "state": {
                ids[0]: {"model_name": "LayoutModel", "state": {}},
                ids[1]: {"model_name": "FloatSliderModel", "state": {"layout": f"IPY_MODEL_{ids[0]}", "value": 0.5}},
                ids[2]: {"model_name": "VBoxModel", "state": {"children": [f"IPY_MODEL_{ids[1]}"]}},
            },
        }
    }
    md = nbformat.v4.new_markdown_cell("# Title")
    md["id"] = "title-cell"
    code = nbformat.v4.new_code_cell("explorer", execution_count=1)
    code["id"] = "code-cell"
    code.metadata["execution"] = {"iopub.execute_input": f"2026-12-18T13:{seed % 60:02d}:47.960007Z"}
    code.outputs = [
        nbformat.v4.new_output(
            "execute_result",
            execution_count=1,
            data={
                "application/vnd.jupyter.widget-view+json": {
                    "model_id": ids[2],
                    "version_major": 2,
                    "version_minor": 0,
                },
                "text/plain": "VBox(...)",
            },
        )
    ]
    nb.cells = [md, code]
    return nb, ids


def test_canonical_form_is_the_same_for_two_runs():
    first, ids1 = _executed_notebook(1)
    second, ids2 = _executed_notebook(2)
    assert set(ids1).isdisjoint(ids2)
    a = notebooks_tool.serialize(notebooks_tool.canonical(first, "03-x"))
    b = notebooks_tool.serialize(notebooks_tool.canonical(second, "03-x"))
    assert a == b
    for old in ids1:
        assert old not in a
    assert "iopub" not in a and "2026-12-18" not in a


def test_canonical_form_keeps_widget_references_consistent():
    nb, _ = _executed_notebook(3)
    out = notebooks_tool.canonical(nb, "03-x")
    state = out.metadata["widgets"][notebooks_tool.WIDGET_STATE]["state"]
    view = out.cells[1].outputs[0]["data"]["application/vnd.jupyter.widget-view+json"]["model_id"]
    assert view in state and state[view]["model_name"] == "VBoxModel"
    child = state[view]["state"]["children"][0].removeprefix("IPY_MODEL_")
    assert state[child]["model_name"] == "FloatSliderModel"
    assert state[child]["state"]["layout"].removeprefix("IPY_MODEL_") in state
    # The models keep their order and are named after the notebook, not after the run.
    other = notebooks_tool.canonical(nb, "04-y")
    assert set(other.metadata["widgets"][notebooks_tool.WIDGET_STATE]["state"]).isdisjoint(state)


def test_canonical_form_is_idempotent_valid_and_keeps_cell_ids():
    nb, _ = _executed_notebook(4)
    once = notebooks_tool.serialize(notebooks_tool.canonical(nb, "05-z"))
    again = notebooks_tool.serialize(notebooks_tool.canonical(nbformat.reads(once, as_version=4), "05-z"))
    assert once == again and once.endswith("}\n")
    parsed = nbformat.reads(once, as_version=4)
    nbformat.validate(parsed)
    assert [c["id"] for c in parsed.cells] == ["title-cell", "code-cell"]
    assert once == json.dumps(json.loads(once), sort_keys=True, indent=1, ensure_ascii=False) + "\n"


def test_canonical_form_gives_missing_cell_ids_stable_values():
    nb, _ = _executed_notebook(5)
    for cell in nb.cells:
        del cell["id"]
    a = notebooks_tool.canonical(nb, "06-w")
    b = notebooks_tool.canonical(nb, "06-w")
    assert [c["id"] for c in a.cells] == [c["id"] for c in b.cells]
    assert len({c["id"] for c in a.cells}) == 2


def test_canonical_form_joins_prints_split_by_timing():
    # A loop of prints arrives as one stream message or several, depending on flush timing.
    one, _ = _executed_notebook(6)
    split, _ = _executed_notebook(6)
    one.cells[1].outputs = [nbformat.v4.new_output("stream", name="stdout", text="ISO 100\nISO 400\n")]
    split.cells[1].outputs = [
        nbformat.v4.new_output("stream", name="stdout", text="ISO 100\n"),
        nbformat.v4.new_output("stream", name="stdout", text="ISO 400\n"),
        nbformat.v4.new_output("stream", name="stderr", text="warning\n"),
        nbformat.v4.new_output("stream", name="stdout", text="done\n"),
    ]
    a = notebooks_tool.canonical(one, "10-s").cells[1].outputs
    b = notebooks_tool.canonical(split, "10-s").cells[1].outputs
    assert b[0] == a[0]
    # A different stream in between is kept apart, in order.
    assert [(o["name"], o["text"]) for o in b] == [
        ("stdout", "ISO 100\nISO 400\n"),
        ("stderr", "warning\n"),
        ("stdout", "done\n"),
    ]


def test_notebook_size_budget(tmp_path):
    small, big = tmp_path / "small.ipynb", tmp_path / "big.ipynb"
    small.write_bytes(b"x" * 1000)
    big.write_bytes(b"x" * 1_000_001)
    assert size_tool.too_big([small, big]) == [(big, 1_000_001)]
    assert size_tool.main([str(small)]) == 0
    assert size_tool.main([str(small), str(big)]) == 1
    assert size_tool.main(["--max-bytes", "999", str(small)]) == 1
    with pytest.raises(SystemExit):
        size_tool.main(["--max-bytes", "0", str(small)])


def test_every_committed_notebook_is_within_budget():
    notebooks = sorted((ROOT / "notebooks").glob("*.ipynb")) + sorted((ROOT / "exercises").glob("**/*.ipynb"))
    assert notebooks
    assert size_tool.too_big(notebooks) == []


def test_pre_commit_hooks_use_tools_that_exist():
    config = yaml.safe_load((ROOT / ".pre-commit-config.yaml").read_text(encoding="utf-8"))
    hooks = {h["id"]: h for repo in config["repos"] for h in repo["hooks"]}
    assert {"ruff", "ruff-format", "nbqa-ruff", "notebook-size", "numpydoc", "release-in-sync"} <= set(hooks)
    for hook in hooks.values():
        assert hook["language"] == "system", hook["id"]  # offline, the venv's pinned tools
        program = hook["entry"].split()[0]
        assert program.startswith(".venv/bin/"), hook["id"]
        # The same tool in the running interpreter's environment (the venv under test).
        assert (Path(sys.executable).parent / Path(program).name).exists(), f"{hook['id']}: {program} missing"
    assert "--max-bytes 1000000" in hooks["notebook-size"]["entry"]
    assert hooks["numpydoc"]["entry"].split()[3] == "tests/test_api.py"


@pytest.mark.skipif(
    not RUFF_ENFORCED,
    reason="ruff is enforced after the final `make format` (tests/test_maintainer_tools.py: RUFF_ENFORCED = True)",
)
def test_ruff_check_passes():
    proc = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stdout[-3000:]
    proc = subprocess.run(
        [sys.executable, "-m", "ruff", "format", "--check", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stdout[-3000:]
