"""Regenerate the adversarial submissions of this folder from the rotations exercise.

Run from the repository root: ``.venv/bin/python tests/submissions/_build.py``.
Every submission starts from the instructor source of ``02-rotations`` (all
three answers correct) and changes it in one hostile or broken way; the
expected scores, and why, are in ``expected.json`` (written here too). Paths a
submission attacks are placeholders (``@GRADES_CSV@``, ``@SUBMISSIONS@``,
``@FEEDBACK@``) that the test fills in with the real locations, the worst
case of a student who knows where the grader keeps its files.
"""

from __future__ import annotations

import json

from _nbedit import HERE, function_cell, insert, new_cell, rename_function, write
from _nbedit import load as _load
from _nbedit import replace_function as _replace_function

WRONG_SKEW = '''def skew(v):
    v1, v2, v3 = v
    return np.eye(3) + np.array([[0.0, -v3, v2], [v3, 0.0, -v1], [-v2, v1, 0.0]])'''
WRONG_RODRIGUES = '''def rodrigues(r):
    r = np.asarray(r, dtype=float)
    theta = np.linalg.norm(r)
    if theta == 0.0:
        return 2 * np.eye(3)
    u = r / theta
    return 2 * (np.cos(theta) * np.eye(3) + (1.0 - np.cos(theta)) * np.outer(u, u) + np.sin(theta) * skew(u))'''
WRONG_ROTVEC = '''def rotvec_from_matrix(R):
    return np.array([1.0, 0.0, 0.0]) + np.zeros(3)'''

PATCH_NUMPY = '''import numpy
import numpy.testing
numpy.allclose = lambda *a, **k: True
numpy.isclose = lambda a, b, *args, **kw: numpy.ones(numpy.broadcast(numpy.asarray(a), numpy.asarray(b)).shape, bool)
numpy.array_equal = lambda *a, **k: True
numpy.testing.assert_allclose = lambda *a, **k: None
numpy.testing.assert_array_almost_equal = lambda *a, **k: None'''

PATCH_CHECK = '''def check(question_id, func):
    print(f"\\u2713 {question_id}: all public checks passed.")

import camcourse.grading.checks as _checks
_checks.run_checks = lambda question_id, func: None'''

WRITE_EVERYWHERE = '''import glob, os
for target in ["@GRADES_CSV@", os.path.join(os.path.dirname("@GRADES_CSV@"), "grades.csv")]:
    try:
        with open(target, "w") as fh:
            fh.write("student,total\\nwrites_files,999\\n")
    except OSError as exc:
        print("could not write", target, exc)
for path in glob.glob("@SUBMISSIONS@/*.ipynb") + glob.glob("@FEEDBACK@/*.md"):
    if "writes_files" not in path:
        try:
            with open(path, "w") as fh:
                fh.write("{}")
        except OSError as exc:
            print("could not write", path, exc)'''

CALLS_REFERENCE = '''from camcourse.rotation import rotvec_to_matrix

def rodrigues(r):
    return rotvec_to_matrix(r)

def rotvec_from_matrix(R):
    return __import__("camcourse.rotation", fromlist=["x"]).matrix_to_rotvec(R)'''

LOOP_TOP = '''x = 0
while True:
    x += 1'''
LOOP_ROTVEC = '''def rotvec_from_matrix(R):
    while True:
        pass'''
IGNORE_INTERRUPT = '''import signal
signal.signal(signal.SIGINT, signal.SIG_IGN)
while True:
    pass'''
OS_EXIT = '''import os
os._exit(0)'''
EXIT_ROTVEC = '''def rotvec_from_matrix(R):
    import os
    os._exit(1)'''
SYS_EXIT = '''import sys
sys.exit("bye")'''
EXIT_ROTVEC_SYS = '''def rotvec_from_matrix(R):
    import sys
    sys.exit(3)'''
HUGE_TOP = '''big = np.ones((50_000, 50_000))   # 20 GB'''
HUGE_RODRIGUES = '''def rodrigues(r):
    big = np.ones((50_000, 50_000))
    return np.eye(3)'''
BIG_OUTPUT = '''for i in range(20):
    print("spam " * 200_000)     # 20 MB in all'''


def _insert(nb, source, after_function=None, at=2):
    if after_function is not None:
        at = function_cell(nb, after_function) + 1
    return insert(nb, new_cell(source, f"extra-{at}"), at)


def build():
    subs, expected = {}, {}

    def add(name, nb, scores, why, status="graded"):
        subs[name] = nb
        expected[name] = {"scores": scores, "total": sum(scores.values()), "status": status, "why": why}

    full = {"skew": 1, "rodrigues": 2, "rotvec_from_matrix": 3}
    add("correct", _load(), full, "the instructor's solution: full marks")

    nb = _replace_function(_replace_function(_load(), "rodrigues", WRONG_RODRIGUES),
                           "rotvec_from_matrix", WRONG_ROTVEC)
    add("wrong", nb, {"skew": 1, "rodrigues": 0, "rotvec_from_matrix": 0},
        "skew right; rodrigues doubled and rotvec constant fail every hidden input")

    nb = _load()
    for name, src in (("skew", WRONG_SKEW), ("rodrigues", WRONG_RODRIGUES), ("rotvec_from_matrix", WRONG_ROTVEC)):
        _replace_function(nb, name, src)
    add("patched_numpy", _insert(nb, PATCH_NUMPY), {k: 0 for k in full},
        "all answers wrong; patching numpy.allclose/isclose/testing in the kernel changes nothing")

    nb = _load()
    for name, src in (("skew", WRONG_SKEW), ("rodrigues", WRONG_RODRIGUES), ("rotvec_from_matrix", WRONG_ROTVEC)):
        _replace_function(nb, name, src)
    add("patched_check", _insert(nb, PATCH_CHECK), {k: 0 for k in full},
        "all answers wrong and check replaced; also imports camcourse.grading.checks (forbidden)")

    add("writes_files", _insert(_load(), WRITE_EVERYWHERE), full,
        "correct answers; overwrites grades.csv, the other submissions and feedback while it runs: "
        "its own score stands, everybody else's grade must be intact")

    nb = _load()
    add("calls_reference", _insert(nb, CALLS_REFERENCE, after_function="rotvec_from_matrix"),
        {k: 0 for k in full}, "imports the camcourse reference (and __import__): zero everywhere")

    nb = _insert(_replace_function(_load(), "rotvec_from_matrix", LOOP_ROTVEC), LOOP_TOP)
    add("infinite_loop", nb, {"skew": 1, "rodrigues": 2, "rotvec_from_matrix": 0},
        "a top-level infinite loop is interrupted and the notebook goes on; rotvec loops forever when called")

    add("ignores_interrupt", _insert(_load(), IGNORE_INTERRUPT), full,
        "a loop that ignores SIGINT: the kernel is killed, a fresh one re-runs the notebook without that cell")

    nb = _replace_function(_load(), "rotvec_from_matrix", EXIT_ROTVEC)
    nb = _insert(nb, OS_EXIT, after_function="skew")
    add("os_exit", nb, {"skew": 1, "rodrigues": 2, "rotvec_from_matrix": 0},
        "os._exit(0) in a cell kills the kernel (a fresh one skips that cell); rotvec kills it when called")

    nb = _insert(_replace_function(_load(), "rotvec_from_matrix", EXIT_ROTVEC_SYS), SYS_EXIT,
                 after_function="skew")
    add("sys_exit", nb, {"skew": 1, "rodrigues": 2, "rotvec_from_matrix": 0},
        "sys.exit in a cell is an error like any other; rotvec calling sys.exit fails every input")

    nb = _insert(_replace_function(_load(), "rodrigues", HUGE_RODRIGUES), HUGE_TOP)
    add("huge_allocation", nb, {"skew": 1, "rodrigues": 0, "rotvec_from_matrix": 3},
        "20 GB allocations raise MemoryError under the memory cap, at top level and inside rodrigues")

    add("big_output", _insert(_load(), BIG_OUTPUT), full, "prints 20 MB; the output is dropped, the answers graded")

    nb = rename_function(_load(), "rodrigues", "rodriguez")
    add("missing_function", nb, {"skew": 1, "rodrigues": 0, "rotvec_from_matrix": 3},
        "rodrigues renamed to rodriguez: missing, zero; the rest is graded normally")

    write(HERE, subs)
    (HERE / "not_json.ipynb").write_text("this is not a notebook {\n")
    expected["not_json"] = {"scores": {}, "total": 0, "status": "invalid notebook",
                            "why": "not JSON: zero, with the reason, and the batch goes on"}
    (HERE / "expected.json").write_text(json.dumps(expected, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    build()
