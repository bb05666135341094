"""``camcourse release``: student notebooks from instructor sources.

An instructor source (``exercises/source/NN-topic.ipynb``) holds the worked
solution of each question between two marker lines, nbgrader style::

    def skew(v):
        ### BEGIN SOLUTION
        ...
        ### END SOLUTION

The release keeps everything else and replaces each marked block by
``raise NotImplementedError`` at the block's indentation, clears outputs and
execution counts, drops cells tagged ``solution-only``, replaces the model
answer of each written-answer cell (a markdown cell whose metadata holds
``camcourse.written``, collected for the TA by the grader) by
:data:`WRITTEN_PLACEHOLDER` keeping its metadata, and records the
exercise id in the notebook metadata (``camcourse.exercise``, the file stem),
which is how the grader knows which questions a submission answers. The
output is a pure function of the source: running it twice gives identical
bytes, and a test checks that the committed student notebooks are exactly
what it produces.
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["release_source", "release_notebook", "release_folder", "out_of_sync", "BEGIN", "END", "WRITTEN_PLACEHOLDER"]

BEGIN = "### BEGIN SOLUTION"
END = "### END SOLUTION"
#: What a student finds in a written-answer cell.
WRITTEN_PLACEHOLDER = "*Your answer here (double-click to edit).*"
_MARKER = re.compile(r"^(\s*)### (BEGIN|END) SOLUTION\s*$")


def release_source(source: str, where: str = "cell") -> str:
    """Replace every solution block of one cell's source.

    Examples
    --------
    >>> src = "def f(x):\\n    ### BEGIN SOLUTION\\n    return 2 * x\\n    ### END SOLUTION\\n"
    >>> print(release_source(src))
    def f(x):
        # YOUR CODE HERE
        raise NotImplementedError()
    <BLANKLINE>
    """
    out, inside, indent = [], False, ""
    for number, line in enumerate(source.splitlines(keepends=True), start=1):
        m = _MARKER.match(line.rstrip("\n"))
        if m and m.group(2) == "BEGIN":
            if inside:
                raise ValueError(f"{where}, line {number}: {BEGIN} inside another solution block")
            inside, indent = True, m.group(1)
            out.append(f"{indent}# YOUR CODE HERE\n{indent}raise NotImplementedError()\n")
        elif m:
            if not inside:
                raise ValueError(f"{where}, line {number}: {END} without a {BEGIN}")
            inside = False
        elif not inside:
            out.append(line)
    if inside:
        raise ValueError(f"{where}: {BEGIN} is never closed by {END}")
    return "".join(out)


def release_notebook(nb, exercise: str):
    """The student version of an instructor notebook (``nbformat`` node, modified copy)."""
    import copy

    nb = copy.deepcopy(nb)
    cells = []
    for i, cell in enumerate(nb.cells):
        if "solution-only" in cell.get("metadata", {}).get("tags", []):
            continue
        written = cell.get("metadata", {}).get("camcourse", {})
        if cell.cell_type == "markdown" and isinstance(written, dict) and "written" in written:
            cell.source = WRITTEN_PLACEHOLDER
        if cell.cell_type == "code":
            cell.source = release_source(cell.source, f"{exercise} cell {i + 1}")
            cell.outputs = []
            cell.execution_count = None
        # Execution timings and collapsed/scrolled states are noise in a release.
        for key in ("execution", "collapsed", "scrolled"):
            cell.metadata.pop(key, None)
        cells.append(cell)
    nb.cells = cells
    meta = dict(nb.metadata.get("camcourse", {}))
    meta["exercise"] = exercise
    nb.metadata["camcourse"] = meta
    return nb


def release_folder(source, output) -> list:
    """Write the student version of every ``*.ipynb`` in ``source`` to ``output``.

    Parameters
    ----------
    source : str or Path
        Folder of instructor notebooks.
    output : str or Path
        Folder for the student notebooks (created if needed); must differ from ``source``.

    Returns
    -------
    list of Path
        The notebooks written, in name order.
    """
    import nbformat

    src, out = Path(source), Path(output)
    if not src.is_dir():
        raise ValueError(f"source must be a folder of instructor notebooks, {str(src)!r} is not a folder")
    if src.resolve() == out.resolve():
        raise ValueError("output must differ from source: the release would overwrite the solutions")
    notebooks = sorted(src.glob("*.ipynb"))
    if not notebooks:
        raise ValueError(f"no .ipynb files in {str(src)!r}")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for path in notebooks:
        nb = nbformat.read(path, as_version=4)
        student = release_notebook(nb, path.stem)
        nbformat.validate(student)
        target = out / path.name
        target.write_text(nbformat.writes(student) + "\n", encoding="utf-8")
        written.append(target)
    return written


def out_of_sync(source, output) -> tuple:
    """The student notebooks in ``output`` that a fresh release of ``source`` would not write as they are.

    What ``camcourse release --check`` (and the pre-commit hook built on it)
    reports: the release is written into a scratch folder and compared byte
    for byte with the committed files; nothing in ``output`` is touched.

    Parameters
    ----------
    source : str or Path
        Folder of instructor notebooks.
    output : str or Path
        Folder of the committed student notebooks.

    Returns
    -------
    stale : list of str
        Names of notebooks whose committed version differs from the release (or is missing).
    orphans : list of str
        Names of committed notebooks that have no instructor source.
    n_released : int
        How many notebooks the release writes.
    """
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        fresh = {p.name: p.read_bytes() for p in release_folder(source, tmp)}
    committed = {p.name: p.read_bytes() for p in Path(output).glob("*.ipynb")}
    stale = sorted(n for n in fresh if committed.get(n) != fresh[n])
    return stale, sorted(set(committed) - set(fresh)), len(fresh)
