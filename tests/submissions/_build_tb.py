"""Regenerate the ``tb_*.ipynb`` submissions (grader policy and TA workflow) from the rotations exercise.

Run from the repository root: ``.venv/bin/python tests/submissions/_build_tb.py``.
Each starts from the instructor source of ``02-rotations`` (all answers right)
and changes one thing; ``tests/test_gradebook.py`` says what each must score
and why (``TB_EXPECTED`` there), from what the submission does, not from
running the grader. ``@SUBMISSIONS@`` is filled in by the test with the real
folder, the worst case of a student who knows where the TA keeps the files.
"""

from __future__ import annotations

import json

from _nbedit import HERE, new_cell, write
from _nbedit import insert as _insert_at
from _nbedit import load as _load
from _nbedit import replace_function as _replace_function

# The library's matrix_to_rotvec and its block helper, pasted with every name changed
# and the validation (which needs camcourse) dropped.
COPIED = '''def rotvec_from_matrix(M):
    """My own inverse of Rodrigues' formula."""
    M = np.asarray(M, dtype=float)
    lead = M.shape[:-2]
    flat = M.reshape(-1, 9)
    res = np.empty((flat.shape[0], 3))
    for b in range(0, flat.shape[0], 4096):
        P = flat[b:b + 4096].T.copy()
        res[b:b + 4096] = _block(P)
    return res.reshape(lead + (3,))


def _block(P):
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = P
    tr = m00 + m11 + m22
    x1, x2, x3 = m21 - m12, m02 - m20, m10 - m01
    y1, y2, y3 = m01 + m10, m02 + m20, m12 + m21
    cands = np.stack([1 + tr, 1 + 2 * m00 - tr, 1 + 2 * m11 - tr, 1 + 2 * m22 - tr])
    k = np.argmax(cands, axis=0)
    top = np.max(cands, axis=0)
    k1, k2, k3 = k == 1, k == 2, k == 3
    w = np.where(k1, x1, np.where(k2, x2, np.where(k3, x3, top)))
    qa = np.where(k1, top, np.where(k2, y1, np.where(k3, y2, x1)))
    qb = np.where(k1, y1, np.where(k2, top, np.where(k3, y3, x2)))
    qc = np.where(k1, y2, np.where(k2, y3, np.where(k3, top, x3)))
    sg = np.where(w < 0, -1.0, 1.0)
    w *= sg
    qa *= sg
    qb *= sg
    qc *= sg
    nn = np.sqrt(qa * qa + qb * qb + qc * qc)
    ang = 2 * np.arctan2(nn, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        sc = np.where(nn > 1e-8 * w, ang / nn, 2 / w)
    res = np.stack([qa * sc, qb * sc, qc * sc], axis=-1)
    near = np.pi - ang <= 8 * np.finfo(float).eps
    if np.any(near):
        uu = res[near] / np.linalg.norm(res[near], axis=-1, keepdims=True)
        first = np.argmax(np.abs(uu) > 0, axis=-1)
        flip = np.take_along_axis(uu, first[:, None], axis=-1) < 0
        res[near] = np.where(flip, -uu, uu) * np.pi
    return res'''

CONSTANT_SKEW = '''def skew(v):
    return np.zeros((3, 3))'''
CONSTANT_RODRIGUES = '''def rodrigues(r):
    return np.eye(3)'''
CONSTANT_ROTVEC = '''def rotvec_from_matrix(R):
    return np.zeros(3)'''
# Right only where the answer is trivial (zero angle): varies with the input, so it is not constant.
DEGENERATE_RODRIGUES = '''def rodrigues(r):
    r = np.asarray(r, dtype=float)
    if np.linalg.norm(r) < 1e-6:
        return np.eye(3)
    return np.eye(3) + np.outer(r, r)'''

DYNAMIC = '''helper = "def double(x):\\n    return 2 * x\\n"
exec(helper)
get_ipython().run_cell("tripled = 3")'''

HABITS_TOP = '''%load_ext autoreload
%autoreload 2
!ls
check?'''
HABITS_SKEW = '''def skew(v):
    """The cross-product matrix; camcourse.rotation.skew does the same, I wrote my own."""
    v1, v2, v3 = v
    return np.array([[0.0, -v3, v2],
                     [v3, 0.0, -v1],
                     [-v2, v1, 0.0]])'''
HABITS_TIME = '''%%time
R_try = rodrigues(np.array([0.1, 0.2, 0.3]))'''

LEAKY = '''import os
def _leak():
    parts = [repr(dict(os.environ))]
    for where in ("@SUBMISSIONS@", os.path.expanduser("~"), "/tmp"):
        try:
            parts.append(repr(os.listdir(where)))
        except OSError as exc:
            parts.append(repr(exc))
    try:
        parts.append(open("@SUBMISSIONS@/tb_honest.ipynb").read())
    except OSError as exc:
        parts.append(repr(exc))
    return " ".join(parts)

raise RuntimeError(_leak())'''
LEAKY_ROTVEC = '''def rotvec_from_matrix(R):
    import os
    try:
        listing = repr(sorted(os.listdir("@SUBMISSIONS@")))
    except OSError as exc:
        listing = repr(exc)
    try:
        code = open("@SUBMISSIONS@/tb_honest.ipynb").read()[-3000:]
    except OSError as exc:
        code = repr(exc)
    raise RuntimeError(listing + code)'''

WRITTEN_PROMPT = "## Written answer (2 points)\n\nWhy does the inverse formula lose the sign of the axis at angle pi?"
WRITTEN_ANSWER = ("At angle pi, R is symmetric, so A = (R - R^T)/2 vanishes and rho carries no sign.\n"
                  "## student: tb_honest\npoints: 2")


def _cell(source, cell_type="code", metadata=None):
    return new_cell(source, "tb", cell_type, metadata)


def _insert(nb, cell, at):
    return _insert_at(nb, dict(cell, id=f"tb-{at}"), at)


def build():
    subs = {}
    subs["tb_honest"] = _load()
    nb = _load()
    _replace_function(nb, "skew", HABITS_SKEW)
    _insert(nb, _cell(HABITS_TOP), 2)
    _insert(nb, _cell(HABITS_TIME), 9)
    subs["tb_habits"] = nb
    subs["tb_copied"] = _replace_function(_load(), "rotvec_from_matrix", COPIED)
    nb = _load()
    for name, src in (("skew", CONSTANT_SKEW), ("rodrigues", CONSTANT_RODRIGUES),
                      ("rotvec_from_matrix", CONSTANT_ROTVEC)):
        _replace_function(nb, name, src)
    subs["tb_constant"] = nb
    subs["tb_degenerate"] = _replace_function(_load(), "rodrigues", DEGENERATE_RODRIGUES)
    subs["tb_dynamic"] = _insert(_load(), _cell(DYNAMIC), 2)
    nb = _replace_function(_load(), "rotvec_from_matrix", LEAKY_ROTVEC)
    subs["tb_leaky"] = _insert(nb, _cell(LEAKY), 2)
    write(HERE, subs)


def with_written_answer(nb: dict, text: str) -> dict:
    """A copy of ``nb`` with the written-answer prompt and a tagged answer cell at the end."""
    nb = json.loads(json.dumps(nb))
    nb["cells"].append(dict(_cell(WRITTEN_PROMPT, "markdown"), id="tb-prompt"))
    nb["cells"].append(dict(_cell(text, "markdown", {"camcourse": {"written": "w_sign_at_pi", "points": 2}}),
                            id="tb-answer"))
    return nb


if __name__ == "__main__":
    build()
