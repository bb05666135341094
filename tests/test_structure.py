"""Tests of tools/structure.py, the project's structure measures (issue 14), on small packages written here.

The counts are checked against numbers worked out by hand for each toy
package; the cycle finder against networkx's strongly connected components on
the real camcourse import graph.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import textwrap
from pathlib import Path

import networkx as nx
import pytest

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("structure", REPO / "tools" / "structure.py")
structure = importlib.util.module_from_spec(_spec)
sys.modules["structure"] = structure  # dataclasses look their module up by name
_spec.loader.exec_module(structure)


def write_package(root: Path, files: dict[str, str]) -> Path:
    """Write ``camcourse/<path>`` files (dedented) under ``root``; return ``root``."""
    for rel, text in files.items():
        path = root / "camcourse" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text).lstrip("\n"))
    return root


# ------------------------------------------------------------------- line counts
def test_lines_leave_out_docstrings_and_blank_lines(tmp_path):
    write_package(
        tmp_path,
        {
            "__init__.py": '''
        """Package docstring,
        two lines."""

        X = 1  # a comment line counts, the blank one above does not
        ''',
            "a.py": '''
        """Module docstring."""
        import math


        class Box:
            """Class docstring
            over three
            lines."""

            def area(self, side):
                """Method docstring."""
                # why: a comment
                return side * side

        def outer(x):
            def inner(y):
                return y + 1
            return inner(x)
        ''',
        },
    )
    modules = structure.load_package(tmp_path)
    assert structure.module_lines(modules) == {"camcourse": 1, "camcourse.a": 9}
    assert structure.function_lines(modules) == {
        "camcourse.a:Box.area": 3,
        "camcourse.a:outer": 4,
        "camcourse.a:outer.inner": 2,
    }


def test_decorators_count_for_their_function(tmp_path):
    write_package(
        tmp_path,
        {
            "__init__.py": "",
            "a.py": """
        import functools


        @functools.lru_cache(maxsize=None)
        def f():
            return 1
        """,
        },
    )
    assert structure.function_lines(structure.load_package(tmp_path)) == {"camcourse.a:f": 3}


def test_load_package_refuses_a_folder_without_the_package(tmp_path):
    with pytest.raises(ValueError, match=r"root must contain the package camcourse/__init__\.py"):
        structure.load_package(tmp_path)


# ------------------------------------------------------------------- import graph
def test_from_dot_import_submodule_is_an_edge_to_the_submodule(tmp_path):
    # the draft's false edge: features.detector -> features (the package) for
    # `from . import lattice`, which made detector <-> features look like a cycle
    write_package(
        tmp_path,
        {
            "__init__.py": "",
            "features/__init__.py": "from .detector import find\n",
            "features/detector.py": "from . import lattice\n\ndef find():\n    return lattice.SIZE\n",
            "features/lattice.py": "SIZE = 3\n",
        },
    )
    graph = structure.import_graph(structure.load_package(tmp_path))
    assert graph["camcourse.features.detector"] == {"camcourse.features.lattice"}
    assert graph["camcourse.features"] == {"camcourse.features.detector"}
    assert structure.import_cycles(graph) == []


def test_a_name_from_the_package_is_an_edge_to_its_init(tmp_path):
    write_package(
        tmp_path,
        {
            "__init__.py": "from .b import g\nLIMIT = 3\n",
            "a.py": "from . import LIMIT, b\n",
            "b.py": "from .a import LIMIT as L\n\ndef g():\n    return L\n",
        },
    )
    graph = structure.import_graph(structure.load_package(tmp_path))
    assert graph["camcourse.a"] == {"camcourse", "camcourse.b"}
    assert graph["camcourse.b"] == {"camcourse.a"}
    assert structure.import_cycles(graph) == [["camcourse", "camcourse.a", "camcourse.b"]]


def test_deferred_imports_count_and_type_checking_ones_do_not(tmp_path):
    write_package(
        tmp_path,
        {
            "__init__.py": "",
            "camera.py": "from ._validate import check\n",
            "_validate.py": (
                "from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n    from .camera import Camera\n\n"
                "def check(c):\n    from .camera import Camera\n    return isinstance(c, Camera)\n"
            ),
            "other.py": (
                "from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n    from .camera import Camera\n"
                "else:\n    import camcourse.rotation\n"
            ),
            "rotation.py": "",
        },
    )
    graph = structure.import_graph(structure.load_package(tmp_path))
    assert graph["camcourse.other"] == {"camcourse.rotation"}
    assert structure.import_cycles(graph) == [["camcourse._validate", "camcourse.camera"]]


def test_absolute_and_parent_relative_imports(tmp_path):
    write_package(
        tmp_path,
        {
            "__init__.py": "",
            "optics.py": "import numpy as np\n",
            "grading/__init__.py": "",
            "grading/questions/__init__.py": "",
            "grading/questions/optics.py": "from ... import optics\nfrom ..registry import add\nimport camcourse.optics\n",
            "grading/registry.py": "def add():\n    pass\n",
        },
    )
    graph = structure.import_graph(structure.load_package(tmp_path))
    assert graph["camcourse.grading.questions.optics"] == {"camcourse.optics", "camcourse.grading.registry"}
    assert graph["camcourse.optics"] == set()


@pytest.mark.parametrize("n", [2, 3, 7])
def test_cycles_agree_with_networkx_on_rings(n):
    ring = {f"m{i}": {f"m{(i + 1) % n}"} for i in range(n)}
    ring["tail"] = {"m0"}
    expected = sorted(
        sorted(c)
        for c in nx.strongly_connected_components(nx.DiGraph([(a, b) for a, bs in ring.items() for b in bs]))
        if len(c) > 1
    )
    assert structure.import_cycles(ring) == expected == [sorted(f"m{i}" for i in range(n))]


def test_cycles_agree_with_networkx_on_camcourse():
    graph = structure.import_graph(structure.load_package(REPO))
    g = nx.DiGraph()
    g.add_nodes_from(graph)
    g.add_edges_from((a, b) for a, bs in graph.items() for b in bs)
    assert g.number_of_edges() > 50, "the graph of the real package is nearly empty: the parse went wrong"
    expected = sorted(sorted(c) for c in nx.strongly_connected_components(g) if len(c) > 1)
    assert structure.import_cycles(graph) == expected


# ------------------------------------------------------------------- repeats
def test_a_long_repeat_counts_once_and_docstrings_do_not_count(tmp_path):
    body = "".join(f"    v{i} = x + {i}\n" for i in range(9))
    doc = '    """' + "\n".join(f"    doc line {i}" for i in range(8)) + '\n    """\n'
    write_package(
        tmp_path,
        {
            "__init__.py": "",
            "a.py": (
                f"def f(x):\n{doc}{body}    return x\n\n\ndef g(x):\n{doc}{body}    return x\n\n\n"
                "def h(x):\n    # a comment between lines is no code\n" + body[:60] + "    return 0\n"
            ),
        },
    )
    repeats = structure.repeated_runs(structure.load_package(tmp_path))
    # f and g share 10 code lines (5 overlapping windows of 6): one run, in two places;
    # h shares only 4, and the docstrings are not code
    assert [[m for m, _ in places] for places in repeats] == [["camcourse.a", "camcourse.a"]]
    assert len(repeats) == 1


# ------------------------------------------------------------------- command line
def test_cli_exit_status_follows_the_limits(tmp_path):
    long_body = "".join(f"    y = x + {i}\n" for i in range(12))
    write_package(tmp_path, {"__init__.py": "", "a.py": f"def f(x):\n{long_body}    return x\n"})
    script = REPO / "tools" / "structure.py"
    ok = subprocess.run([sys.executable, str(script), str(tmp_path)], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "within limits" in ok.stdout and "import cycles: 0" in ok.stdout
    over = subprocess.run(
        [sys.executable, str(script), str(tmp_path), "--max-function", "10"], capture_output=True, text=True
    )
    assert over.returncode == 1
    assert "   14 camcourse.a:f  OVER" in over.stdout
    assert "OVER the limits: 0 module(s), 1 function(s), 0 cycle(s)" in over.stdout


# ------------------------------------------------------------------- the package's own limits
# Measured exceptions, each with its reason; none left (camcourse.widgets, 1285 lines, was the last,
# until its split into the widgets/ package landed).
ALLOWED_LONG_MODULES: set[str] = set()
ALLOWED_LONG_FUNCTIONS: set[str] = set()


def test_camcourse_is_within_the_structure_limits():
    report = structure.measure(REPO)
    assert len(report.modules) > 40, "too few modules found: the package was not read"
    long_modules = set(report.long_modules) - ALLOWED_LONG_MODULES
    long_functions = set(report.long_functions) - ALLOWED_LONG_FUNCTIONS
    assert not long_modules, {m: report.modules[m] for m in long_modules}
    assert not long_functions, {f: report.functions[f] for f in long_functions}
    assert report.cycles == [], report.cycles
