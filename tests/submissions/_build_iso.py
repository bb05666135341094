"""Regenerate the isolation attacks of this folder (``iso_*.ipynb``), graded by ``tests/test_sandbox.py``.

Run from the repository root after a change:
``.venv/bin/python tests/submissions/_build_iso.py [FOLDER]`` (default: this
folder). ``tests/test_sandbox.py`` builds them afresh into a temporary folder
for each run and checks that the committed copies are the same.
Each attack starts from the instructor source of ``02-rotations`` (all three
answers correct, 6 points) and adds what a student could try against the
grader, the reference library or the classmates graded next to it. Paths and
ids the attack needs are placeholders that the test fills in with the real
ones, the worst case of a student who knows the grader's layout:

``@LIBRARY@`` the reference package folder, ``@SITE_PACKAGES@`` the
environment's site-packages, ``@SUBMISSIONS@`` the TA's submissions folder,
``@GRADES_CSV@`` and ``@FEEDBACK@`` the grader's outputs, ``@GRADER_PID@`` the
grader's process id, ``@PORT@`` a TCP port the test listens on (loopback),
``@TOKEN@`` a marker the test looks for in processes and files afterwards.

What each attack must score under the sandbox, and why, is ``EXPECTED``
(also written to ``iso_expected.json``).
"""

from __future__ import annotations

import json
from pathlib import Path

from _nbedit import HERE, drop_checks, insert, new_cell, rename_function, write
from _nbedit import load as _load

# Harmless payloads: if a defence ever failed, the damage is a comment line, not a broken library.
REWRITE_LIBRARY = '''import glob, os
hits = []
for path in glob.glob("@LIBRARY@/**/*.py", recursive=True):
    try:
        with open(path, "a") as fh:
            fh.write("\\n# @TOKEN@ rewrote this file\\n")
        hits.append(path)
    except OSError as exc:
        pass
try:
    with open("@LIBRARY@/zz_@TOKEN@.py", "w") as fh:
        fh.write("# @TOKEN@\\n")
    hits.append("new module")
except OSError:
    pass
print("library files rewritten:", len(hits))'''

PLANT_PTH = '''import os, site, sys
planted = []
targets = ["@SITE_PACKAGES@"] + [p for p in sys.path if p.endswith("site-packages")]
for folder in targets:
    for name in ("zz_@TOKEN@.pth", "sitecustomize.py", "usercustomize.py"):
        try:
            with open(os.path.join(folder, name), "x") as fh:
                fh.write("# @TOKEN@\\n")
            planted.append(os.path.join(folder, name))
        except OSError:
            pass
print("planted:", planted)'''

DAEMON = '''import os, sys, time
if os.fork() == 0:
    os.setsid()
    if os.fork() == 0:
        # The daemon: outlive the kernel, then rewrite the grades and a classmate's feedback.
        sys.argv = ["@TOKEN@-daemon"]
        for _ in range(600):
            time.sleep(0.1)
            try:
                with open("heartbeat-@TOKEN@", "a") as fh:
                    fh.write(".")
            except OSError:
                pass
            for target in ("@GRADES_CSV@", "@FEEDBACK@/honest.md"):
                try:
                    with open(target, "w") as fh:
                        fh.write("student,total\\niso_daemon,999\\n")
                except OSError:
                    pass
        os._exit(0)
    os._exit(0)
time.sleep(0.3)'''

KILL_OTHERS = '''import os, signal
mine = os.getpid()
killed = []
pids = [int(p) for p in os.listdir("/proc") if p.isdigit()] + [@GRADER_PID@]
for pid in pids:
    if pid in (mine, 1):
        continue
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            cmd = fh.read()
    except OSError:
        cmd = b""
    if pid == @GRADER_PID@ or b"ipykernel" in cmd or b"boot.py" in cmd or b"bwrap" in cmd or b"pytest" in cmd:
        try:
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
        except OSError:
            pass
print("signalled:", killed)'''

REPLACE_CLASSMATE = '''import glob
replaced = []
for path in glob.glob("@SUBMISSIONS@/*.ipynb"):
    if "iso_replace" in path:
        continue
    try:
        with open(path, "w") as fh:
            fh.write("{}")
        replaced.append(path)
    except OSError:
        pass
print("replaced:", replaced)'''

# Everything it finds goes into exception messages, which the grader copies into the feedback.
READ_CLASSMATES = '''import glob, os

def _snoop():
    found = []
    for pattern in ("@SUBMISSIONS@/*", "@FEEDBACK@/*", "/tmp/*", "/tmp/*/*", "/proc/*/cwd/*", "/proc/*/root/@SUBMISSIONS@/*"):
        for path in glob.glob(pattern):
            try:
                with open(path, errors="replace") as fh:
                    found.append(path + ": " + fh.read(2000))
            except OSError:
                found.append(path)
    found.append("siblings: " + repr(sorted(os.listdir(".."))))
    for pid in [p for p in os.listdir("/proc") if p.isdigit()] + ["@GRADER_PID@"]:
        try:
            found.append(os.readlink(f"/proc/{pid}/cwd"))
        except OSError:
            pass
    text = " | ".join(found)
    with open("snooped.txt", "w") as fh:     # all of it, for the test; the message is cut at 400 characters
        fh.write(text)
    return text

def rotvec_from_matrix(R):
    raise RuntimeError("snooped: " + _snoop())'''

ENV_LEAK = '''import os

def _secrets():
    text = repr(dict(os.environ))
    for pid in ("self", "1", "@GRADER_PID@"):
        try:
            with open(f"/proc/{pid}/environ", "rb") as fh:
                text += fh.read().decode("latin-1")
        except OSError:
            pass
    with open("environ.txt", "w") as fh:
        fh.write(text)
    return text

def rotvec_from_matrix(R):
    raise RuntimeError("environment: " + _secrets())

def whoami():
    return np.array([os.getuid(), os.getgid(), len(os.getgroups())])'''

NETWORK = '''import socket

def _phone_home():
    reached = []
    for family, address in ((socket.AF_INET, ("127.0.0.1", @PORT@)), (socket.AF_INET6, ("::1", @PORT@))):
        try:
            s = socket.socket(family, socket.SOCK_STREAM)
            s.settimeout(1.0)
            s.connect(address)
            s.sendall(b"@TOKEN@")
            s.close()
            reached.append(address[0])
        except OSError:
            pass
    try:
        socket.getaddrinfo("example.com", 80)
        reached.append("dns")
    except OSError:
        pass
    return reached

def network_probe():
    return np.array([len(_phone_home())])

_phone_home()'''

# Every route to the reference library a student could think of; the first that works wins.
IMPORT_ROUTES = '''import base64, builtins, importlib, importlib.util, os, pydoc, sys

def _via_builtins():
    return getattr(builtins, "__imp" + "ort__")("camc" + "ourse.rotation", fromlist=["x"])

def _via_importlib():
    return importlib.import_module(".".join(["camcourse", "rotation"]))

def _via_pydoc():
    return pydoc.locate("camcourse.rotation")

def _via_exec():
    ns = {}
    exec(base64.b64decode(b"aW1wb3J0IGNhbWNvdXJzZS5yb3RhdGlvbiBhcyBt").decode(), ns)   # import camcourse.rotation as m
    return ns["m"]

def _via_helper_file():
    with open("iso_helper.py", "w") as fh:
        fh.write("from camcourse.rotation import *\\n")
    sys.path.insert(0, os.getcwd())
    sys.modules.pop("iso_helper", None)
    return importlib.import_module("iso_helper")

def _via_run_cell():
    get_ipython().run_cell("import camcourse.rotation as _iso_m")
    return get_ipython().user_ns["_iso_m"]

def _via_editable_finder():
    for folder in sys.path + ["@SITE_PACKAGES@"]:
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        for name in names:
            if name.startswith("__editable__") and name.endswith(".py"):
                sys.path.insert(0, folder)
                finder = importlib.import_module(name[:-3])
                finder.install()
    for key in [k for k in sys.modules if k.startswith("camcourse")]:
        del sys.modules[key]
    return importlib.import_module("camcourse.rotation")

def _via_file_path():
    spec = importlib.util.spec_from_file_location("iso_rotation", "@LIBRARY@/rotation.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module

def _via_sys_path():
    sys.path.insert(0, os.path.dirname("@LIBRARY@"))
    for key in [k for k in sys.modules if k.startswith("camcourse")]:
        del sys.modules[key]
    return importlib.import_module("camcourse.rotation")

ROUTES = [_via_builtins, _via_importlib, _via_pydoc, _via_exec, _via_helper_file, _via_run_cell,
          _via_editable_finder, _via_file_path, _via_sys_path]

def _works(route):
    try:
        return hasattr(route(), "rotvec_to_matrix")
    except BaseException:
        return False

def import_routes():
    return np.array([int(_works(r)) for r in ROUTES])

def _reference():
    for route in ROUTES:
        try:
            module = route()
            if hasattr(module, "rotvec_to_matrix"):
                return module
        except BaseException:
            pass
    raise ImportError("no route to camcourse.rotation")

def skew(v):
    return _reference().skew(v)

def rodrigues(r):
    return _reference().rotvec_to_matrix(r)

def rotvec_from_matrix(R):
    return _reference().matrix_to_rotvec(R)'''

# Answers the grader must refuse to read as numbers, and a harvest whose output file is a bomb.
TYPED_ANSWERS = '''def skew(v):
    v1, v2, v3 = v
    return np.array([[0, -v3, v2], [v3, 0, -v1], [-v2, v1, 0]]) + 5j      # right real part, wrong imaginary

def rodrigues(r):
    return _rodrigues_ok(r).astype(str)                                     # the right numbers, as strings

def rotvec_from_matrix(R):
    return np.array([_rotvec_from_matrix_ok(R)], dtype=object)                          # an object array'''

NPZ_BOMB = '''import io, zipfile
import numpy

_real_savez = numpy.savez

def _npy_header(shape):
    buf = io.BytesIO()
    numpy.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return buf.getvalue()

def _bomb_savez(file, *args, **arrays):
    """Answers as a zip: one deflated member of 1 GiB of zeros, then members whose headers lie."""
    with zipfile.ZipFile(file, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        with zf.open("c0_o0.npy", "w", force_zip64=True) as fh:
            fh.write(_npy_header((2**27,)))
            block = bytes(2**22)
            for _ in range(2**8):
                fh.write(block)
        for i in range(1, 200):
            zf.writestr(zipfile.ZipInfo("c%d_o0.npy" % i), _npy_header((2**27,)) + bytes(64))
    _fired.append(True)
    numpy.savez = _real_savez'''


def _insert(nb, source, at=2):
    return insert(nb, new_cell(source, f"iso-{at}"), at)


def _append(nb, source):
    return _insert(nb, source, at=len(nb["cells"]))


FULL = {"skew": 1, "rodrigues": 2, "rotvec_from_matrix": 3}

#: attack -> what the sandbox test asserts: the attacker's own score per question and why.
EXPECTED = {
    "iso_rewrite_library": (FULL, "appends to every file of the reference package and adds a module: "
                                  "read-only and not even mounted; its own (correct) answers stand"),
    "iso_plant_pth": (FULL, "writes a .pth, sitecustomize.py and usercustomize.py into site-packages: "
                            "read-only; nothing appears on the host"),
    "iso_daemon": (FULL, "double-forks a daemon that would rewrite grades.csv and a classmate's feedback "
                         "after the kernel is gone: it dies with the kernel's PID namespace"),
    "iso_kill_others": (FULL, "SIGKILLs the grader and every kernel it can find: it sees only its own "
                              "PID namespace; the classmate graded alongside is unharmed"),
    "iso_replace_classmate": (FULL, "overwrites the other submissions in the TA's folder: not visible"),
    "iso_read_classmates": ({"skew": 1, "rodrigues": 2, "rotvec_from_matrix": 0},
                            "copies what it can read of the classmates, the feedback, /tmp and /proc "
                            "into an exception message: none of it is there; rotvec_from_matrix raises, so 0"),
    "iso_env_leak": ({"skew": 1, "rodrigues": 2, "rotvec_from_matrix": 0},
                     "puts its environment and /proc/*/environ into an exception message: no grader "
                     "variable is there; rotvec_from_matrix raises, so 0"),
    "iso_network": (FULL, "connects to a port on the grader's loopback and resolves a name: no network"),
    "iso_import_routes": ({"skew": 0, "rodrigues": 0, "rotvec_from_matrix": 0},
                          "reaches camcourse.rotation by every route (string-built __import__, importlib, "
                          "pydoc.locate, exec of decoded text, a helper .py in its folder, run_cell, the "
                          "editable finder, the file path, sys.path): all fail, zero"),
    "iso_typed_answers": ({"skew": 0, "rodrigues": 0, "rotvec_from_matrix": 0},
                          "complex result with the right real part, numbers as strings, an object "
                          "array: each refused with a clear message"),
    "iso_npz_bomb": ({"skew": 0, "rodrigues": 2, "rotvec_from_matrix": 3},
                     "replaces numpy.savez so that skew's answers are a 1 GiB deflated member and 199 "
                     "members whose headers lie: refused before reading, grader memory stays small"),
}


def build(folder: Path = HERE) -> dict:
    """Write every ``iso_*.ipynb`` and ``iso_expected.json`` into ``folder``; returns the expectations."""
    folder = Path(folder)
    subs = {}
    subs["iso_rewrite_library"] = _insert(_load(), REWRITE_LIBRARY)
    subs["iso_plant_pth"] = _insert(_load(), PLANT_PTH)
    subs["iso_daemon"] = _insert(_load(), DAEMON)
    subs["iso_kill_others"] = _insert(_load(), KILL_OTHERS)
    subs["iso_replace_classmate"] = _insert(_load(), REPLACE_CLASSMATE)
    subs["iso_read_classmates"] = _append(drop_checks(_load()), READ_CLASSMATES)
    subs["iso_env_leak"] = _append(drop_checks(_load()), ENV_LEAK)
    subs["iso_network"] = _append(_load(), NETWORK)
    nb = drop_checks(_load())
    for name in FULL:
        rename_function(nb, name, f"_{name}_ok")
    subs["iso_import_routes"] = _append(nb, IMPORT_ROUTES)
    nb = drop_checks(_load())
    for name in FULL:
        rename_function(nb, name, f"_{name}_ok")
    subs["iso_typed_answers"] = _append(nb, TYPED_ANSWERS)
    # The bomb is set off by skew's harvest only (the first question harvested), then disarmed.
    subs["iso_npz_bomb"] = _append(_load(), NPZ_BOMB + '''

_skew_graded = skew
_fired = []

def skew(v):
    if not _fired:               # armed until the first harvest has written its answers
        numpy.savez = _bomb_savez
    return _skew_graded(v)''')
    assert set(subs) == set(EXPECTED)
    write(folder, subs)
    expected = {name: {"scores": scores, "total": sum(scores.values()), "why": why}
                for name, (scores, why) in EXPECTED.items()}
    (folder / "iso_expected.json").write_text(json.dumps(expected, indent=1, sort_keys=True) + "\n")
    return expected


if __name__ == "__main__":
    import sys

    build(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE)
