"""Hidden inputs into a kernel's folder, and its outputs read back defensively.

The grader writes one question's hidden inputs as an ``.npz`` and a JSON spec
(:func:`write_inputs`); the kernel-side harvester
(``_kernel/stub/camcourse/_harvest.py``) answers with an uncompressed
``.npz`` and a JSON list of statuses, which :func:`read_outputs` reads back
without trusting anything in them. Threat model: ``docs/grading.md``.
"""

from __future__ import annotations

import json
import math
import os
import stat
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import _validate as v

__all__ = ["QuestionRun", "write_inputs", "read_outputs", "DEFAULT_MAX_ELEMENTS"]

#: Output elements read back per question (over all its hidden inputs) unless the caller says otherwise.
DEFAULT_MAX_ELEMENTS = 2**21


@dataclass
class QuestionRun:
    """What the kernel returned for one question: per-input statuses and output arrays."""

    statuses: list | None = None  # "ok" or "Type: message" per input; None if no answer
    outputs: dict = field(default_factory=dict)  # input index -> tuple of float arrays
    problem: str | None = None  # why there is no answer at all


def write_inputs(
    tmp: Path, qid: str, function: str, n_outputs: int, cases, max_elements: int = DEFAULT_MAX_ELEMENTS
) -> Path:
    """Hidden inputs of one question as ``.npz`` + JSON; returns the JSON path."""
    arrays, kinds = {}, []
    for i, case in enumerate(cases):
        row = []
        for j, a in enumerate(case.args):
            key = f"c{i}_a{j}"
            if isinstance(a, str):
                row.append(["str", a])
            elif isinstance(a, (bool, np.bool_)):
                row.append(["bool", bool(a)])
            elif isinstance(a, (int, np.integer)):
                row.append(["int", int(a)])
            elif isinstance(a, (float, np.floating)):
                arrays[key] = np.float64(a)
                row.append(["float", None])
            else:
                arrays[key] = np.asarray(a, dtype=np.float64)
                row.append(["array", None])
        kinds.append(row)
    stem = f"hidden_{qid}"
    np.savez(tmp / f"{stem}.npz", **arrays)
    spec = {
        "function": function,
        "n_outputs": n_outputs,
        "cases": kinds,
        "max_elements": int(max_elements),
        "inputs": f"{stem}.npz",
        "outputs": f"answers_{qid}.npz",
        "status": f"answers_{qid}.json",
    }
    path = tmp / f"{stem}.json"
    path.write_text(json.dumps(spec))
    return path


def _read_regular(path: Path, limit: int) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``limit`` bytes.

    Opened without following symbolic links: the kernel wrote this folder, and a
    link planted there (to another submission's answers, say) must not be read
    by the grader on its behalf.
    """
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise OSError(f"{path.name} is not a regular file")
        if info.st_size > limit:
            raise _TooLarge
        with os.fdopen(fd, "rb", closefd=False) as fh:
            return fh.read(limit + 1)
    finally:
        os.close(fd)


class _TooLarge(Exception):
    pass


# What a refused dtype kind is called in the feedback (real floats and integers are read back).
_KIND_NAMES = {
    "c": "complex numbers",
    "b": "booleans",
    "O": "Python objects",
    "U": "strings",
    "S": "bytes",
    "V": "structured records",
    "M": "dates",
    "m": "time spans",
}


class _BadMember(Exception):
    pass


def _read_member(zf: zipfile.ZipFile, name: str, budget: int):
    """One ``.npy`` member as a float64 array, after checking everything its header claims."""
    try:
        info = zf.getinfo(name)
    except KeyError:
        raise _BadMember("format: output missing from the returned file") from None
    if info.compress_type != zipfile.ZIP_STORED or info.flag_bits & 0x1:
        raise _BadMember("format: the output file was altered (compressed or encrypted member)")
    with zf.open(info) as fh:
        try:
            version = np.lib.format.read_magic(fh)
            reader = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}.get(
                version
            )
            if reader is None:
                raise ValueError(f"npy version {version}")
            shape, fortran, dtype = reader(fh, max_header_size=4096)
        except (ValueError, SyntaxError, TypeError, EOFError) as exc:
            raise _BadMember(f"format: the output file was altered (bad array header: {str(exc)[:80]})") from None
        if dtype.names is not None or dtype.subdtype is not None or dtype.kind not in "fiu" or dtype.itemsize > 8:
            what = _KIND_NAMES.get(dtype.kind, f"dtype {dtype}")
            raise _BadMember(f"format: returned {what} (dtype {dtype}); real numbers are expected")
        if not all(isinstance(n, int) and n >= 0 for n in shape):
            raise _BadMember("format: the output file was altered (bad shape)")
        count = math.prod(shape)
        if count > budget:
            raise _TooLarge
        nbytes = count * dtype.itemsize
        if info.file_size != fh.tell() + nbytes:
            raise _BadMember("format: the output file was altered (size does not match its header)")
        data = fh.read(nbytes)
        if len(data) != nbytes:
            raise _BadMember("format: the output file was altered (truncated)")
    a = np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C")
    return a.astype(np.float64), count


def read_outputs(
    tmp: Path, qid: str, n_cases: int, n_outputs: int, max_elements: int = DEFAULT_MAX_ELEMENTS
) -> QuestionRun:
    """Read back what the harvesting code wrote, defensively (the kernel wrote these files).

    Files are opened without following links and must be regular. The outputs
    are an uncompressed ``.npz`` whose ``.npy`` members each have their header
    checked (real float or integer dtype, at most 8 bytes per element, data size
    equal to what the header claims) before their data is read, and at most
    ``max_elements`` numbers are read over all inputs of the question: the
    grader's memory stays bounded by that cap whatever the kernel writes.
    A member that fails a check fails its input with a ``"format: ..."`` status.
    """
    max_elements = v.as_int_at_least(max_elements, 1, "max_elements")
    status_path, npz_path = Path(tmp) / f"answers_{qid}.json", Path(tmp) / f"answers_{qid}.npz"
    try:
        statuses = json.loads(_read_regular(status_path, 2**20))
    except _TooLarge:
        return QuestionRun(problem="the outputs were too large to read")
    except (OSError, ValueError):
        return QuestionRun(problem="no outputs came back from the notebook")
    if statuses == "missing":
        return QuestionRun(problem="missing")
    if not isinstance(statuses, list) or len(statuses) != n_cases or not all(isinstance(s, str) for s in statuses):
        return QuestionRun(problem="the outputs came back malformed")
    statuses = [s[:1000] for s in statuses]
    run = QuestionRun(statuses=statuses)
    if "ok" not in statuses:
        return run
    # Headers, padding and the zip directory cost at most this much beyond the data itself.
    file_limit = 8 * max_elements + 2048 * n_cases * n_outputs + 65536
    try:
        fd = os.open(npz_path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return QuestionRun(problem="no outputs came back from the notebook")
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            return QuestionRun(problem="no outputs came back from the notebook")
        if info.st_size > file_limit:
            return QuestionRun(problem=f"the outputs were too large to read (more than {max_elements} numbers)")
        budget = max_elements
        with os.fdopen(fd, "rb", closefd=False) as fh, zipfile.ZipFile(fh) as zf:
            for i, s in enumerate(statuses):
                if s != "ok":
                    continue
                try:
                    outs = []
                    for k in range(n_outputs):
                        a, count = _read_member(zf, f"c{i}_o{k}.npy", budget)
                        budget -= count
                        outs.append(a)
                    run.outputs[i] = tuple(outs)
                except _BadMember as exc:
                    statuses[i] = str(exc)
                except _TooLarge:
                    return QuestionRun(
                        problem=f"the outputs were too large to read (more than {max_elements} "
                        "numbers for this question)"
                    )
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, NotImplementedError) as exc:
        return QuestionRun(problem=f"the outputs could not be read ({type(exc).__name__})")
    finally:
        os.close(fd)
    return run
