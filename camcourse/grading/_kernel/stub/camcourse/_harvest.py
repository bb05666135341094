"""Call a student's function on the hidden inputs and write its outputs (runs inside the kernel).

The grader executes ``import camcourse._harvest as h; h.harvest(globals(), SPEC)``
after the notebook has run. ``SPEC`` names a JSON file in the kernel's folder
saying which function to call, on which inputs (a ``.npz`` next to it), how many
values it returns and how many output elements the grader will read at most.
The outputs go to an uncompressed ``.npz`` (one ``.npy`` per value) and a JSON
list with one status per input: ``"ok"`` or ``"Type: message"``.

Everything here runs in the student's process, so nothing here is trusted: the
grader checks what comes back (:func:`camcourse.grading.sandbox.read_outputs`).
Refusing non-real results here only gives an honest student the clear message.
"""

import json

import numpy as np

#: dtype kinds that are graded: real floating point, signed and unsigned integers.
REAL_KINDS = "fiu"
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


def _as_real_array(value):
    if value is None:
        raise TypeError("format: returned None (a missing `return`?)")
    a = np.asarray(value)
    if a.dtype.kind not in REAL_KINDS:
        what = _KIND_NAMES.get(a.dtype.kind, f"dtype {a.dtype}")
        raise TypeError(f"format: returned {what} (dtype {a.dtype}); real numbers are expected")
    if a.dtype.kind == "f":
        return a.astype(np.float64, copy=False)
    if a.dtype.kind == "u" and a.dtype.itemsize == 8:
        return a.astype(np.float64)
    return a.astype(np.int64, copy=False)


def harvest(namespace, spec_file):
    """Run ``namespace[function]`` on every hidden input named in ``spec_file``; write the outputs."""
    with open(spec_file) as fh:
        spec = json.load(fh)
    fn = namespace.get(spec["function"])
    if not callable(fn):
        with open(spec["status"], "w") as fh:
            json.dump("missing", fh)
        return
    statuses, arrays = [], {}
    budget = int(spec.get("max_elements", 2**21))
    n = spec["n_outputs"]
    with np.load(spec["inputs"], allow_pickle=False) as data:
        inputs = {key: np.array(data[key]) for key in data.files}
    for i, kinds in enumerate(spec["cases"]):
        args = []
        for j, (kind, value) in enumerate(kinds):
            key = "c%d_a%d" % (i, j)
            args.append(inputs[key].copy() if kind == "array" else float(inputs[key]) if kind == "float" else value)
        try:
            out = fn(*args)
            if n == 1:
                outs = (out,)
            elif isinstance(out, (tuple, list)) and len(out) == n:
                outs = tuple(out)
            else:
                raise TypeError("format: must return %d values as a tuple, got %s" % (n, type(out).__name__))
            conv = [_as_real_array(o) for o in outs]
            size = sum(a.size for a in conv)
            if size > budget:
                raise TypeError("format: returned %d numbers, more than the %d the grader reads" % (size, budget))
            budget -= size
            for k, a in enumerate(conv):
                arrays["c%d_o%d" % (i, k)] = a
            statuses.append("ok")
        except (Exception, SystemExit) as exc:
            statuses.append("%s: %s" % (type(exc).__name__, str(exc)[:400]))
    np.savez(spec["outputs"], **arrays)
    with open(spec["status"], "w") as fh:
        json.dump(statuses, fh)
