"""What a fresh install gets: per-role locks, the binder configuration, the licence files."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parent.parent
ROLES = ("lab", "grade", "docs", "test")
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
TEST_TOOLS = {"pytest", "hypothesis", "nbval", "playwright", "opencv-python-headless", "colour-demosaicing", "mypy"}

_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^ ;\\]+)\s*(;[^\\]*)?\\?$")


def read_lock(path: Path) -> dict[tuple[str, str], str]:
    """``{(name, marker): version}`` of a uv/pip-tools lock; fails on a pin without a hash."""
    pins: dict[tuple[str, str], str] = {}
    lines = path.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        m = _PIN.match(line)
        if not m:
            assert not re.match(r"^[A-Za-z0-9]", line), f"{path.name}:{i + 1}: not a pinned requirement: {line!r}"
            continue
        name, version, marker = m.group(1), m.group(2), (m.group(3) or "").lstrip("; ").strip()
        assert i + 1 < len(lines) and "--hash=sha256:" in lines[i + 1], f"{path.name}: {name} has no hash"
        pins[(canonicalize_name(name), marker)] = version
    return pins


def names(pins) -> set[str]:
    return {name for name, _ in pins}


def extra_requirements(extra: str, seen=None) -> set[str]:
    """Direct requirements of ``camcourse[extra]``, following self-references."""
    seen = set() if seen is None else seen
    out = {canonicalize_name(Requirement(r).name) for r in PYPROJECT["project"]["dependencies"]}
    for spec in PYPROJECT["project"]["optional-dependencies"][extra]:
        req = Requirement(spec)
        if canonicalize_name(req.name) == "camcourse":
            for sub in req.extras - seen:
                seen.add(sub)
                out |= extra_requirements(sub, seen)
        else:
            out.add(canonicalize_name(req.name))
    return out


@pytest.mark.parametrize("role", ROLES)
def test_every_lock_pins_its_role_with_hashes(role):
    pins = read_lock(ROOT / "locks" / f"{role}.txt")
    missing = extra_requirements(role) - names(pins)
    assert not missing, f"locks/{role}.txt lacks {sorted(missing)}: run `make lock`"
    assert "camcourse" not in names(pins)


def test_core_is_the_mathematics_only():
    core = {canonicalize_name(Requirement(r).name) for r in PYPROJECT["project"]["dependencies"]}
    assert core == {"numpy", "scipy", "matplotlib", "scikit-image"}


@pytest.mark.parametrize("role", ["lab", "grade", "docs"])
def test_roles_share_the_test_locks_versions(role):
    test = read_lock(ROOT / "locks" / "test.txt")
    pins = read_lock(ROOT / "locks" / f"{role}.txt")
    for key, version in pins.items():
        # A pin with a marker in one lock may be unconditional in another.
        candidates = {v for (n, _), v in test.items() if n == key[0]}
        assert version in candidates, f"locks/{role}.txt pins {key[0]}=={version}, locks/test.txt {sorted(candidates)}"


def test_widgets_extra_installs_what_the_explorers_import():
    """Each distribution camcourse.widgets imports (anywidget for the page view) comes with the extra."""
    import ast
    import sys
    from importlib import metadata

    imported = set()
    for path in (ROOT / "camcourse" / "widgets").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split(".")[0])
    imported -= set(sys.stdlib_module_names) | {"__future__", "camcourse"}
    assert {"anywidget", "ipywidgets", "matplotlib"} <= imported, sorted(imported)
    # What the widgets extra installs: its requirements and theirs, as the installed metadata says.
    todo = [
        Requirement(r)
        for r in PYPROJECT["project"]["dependencies"] + PYPROJECT["project"]["optional-dependencies"]["widgets"]
    ]
    installed = set()
    while todo:
        req = todo.pop()
        name = canonicalize_name(req.name)
        if name in installed or (req.marker is not None and not req.marker.evaluate({"extra": ""})):
            continue
        installed.add(name)
        todo += [Requirement(r) for r in metadata.requires(name) or []]
    providers = metadata.packages_distributions()
    for module in sorted(imported):
        dists = {canonicalize_name(d) for d in providers.get(module, [])}
        assert dists & installed, f"camcourse.widgets imports {module} ({sorted(dists)}): not in the widgets extra"


def test_students_do_not_install_the_test_stack():
    lab = names(read_lock(ROOT / "locks" / "lab.txt"))
    assert {"jupyterlab", "ipywidgets", "ipympl", "anywidget", "jupyterlab-rise"} <= lab
    assert not lab & TEST_TOOLS, sorted(lab & TEST_TOOLS)
    assert "sphinx" not in lab
    grade = names(read_lock(ROOT / "locks" / "grade.txt"))
    assert {"nbclient", "nbformat", "ipykernel"} <= grade
    assert not grade & (TEST_TOOLS | {"jupyterlab", "sphinx"})


def test_locks_cover_every_platform():
    test = read_lock(ROOT / "locks" / "test.txt")
    markers = " ".join(marker for _, marker in test)
    # Windows- and macOS-only dependencies are kept under their markers, not dropped.
    assert "sys_platform == 'win32'" in markers and "sys_platform == 'darwin'" in markers
    text = (ROOT / "locks" / "lab.txt").read_text(encoding="utf-8")
    numpy = text[text.index("\nnumpy==") :].split("\n    # via")[0]
    assert numpy.count("--hash=") >= 10, "numpy should carry a hash per platform's wheel"


def test_binder_installs_the_lab_lock():
    binder = ROOT / "binder"
    assert (binder / "requirements.txt").read_text(encoding="utf-8") == (ROOT / "locks" / "lab.txt").read_text(
        encoding="utf-8"
    ), "binder/requirements.txt must be a copy of locks/lab.txt (`make lock` copies it)"
    runtime = (binder / "runtime.txt").read_text(encoding="utf-8").strip()
    m = re.fullmatch(r"python-(\d+)\.(\d+)", runtime)
    assert m, runtime
    low = re.search(r">=\s*(\d+)\.(\d+)", PYPROJECT["project"]["requires-python"])
    assert (int(m[1]), int(m[2])) >= (int(low[1]), int(low[2]))
    post = (binder / "postBuild").read_text(encoding="utf-8")
    assert re.search(r"pip install --no-deps \.$", post, re.M)
    assert (binder / "postBuild").stat().st_mode & 0o111, "postBuild must be executable"


def test_licence_files_and_metadata():
    project = PYPROJECT["project"]
    for name in project["license-files"]:
        assert (ROOT / name).is_file(), name
    assert "Permission is hereby granted" in (ROOT / "LICENSE").read_text(encoding="utf-8")
    content = (ROOT / "LICENSE-content").read_text(encoding="utf-8")
    assert "Attribution 4.0 International Public License" in content and "Carlo Tomasi" in content
    assert project["license"] == "MIT AND CC-BY-4.0"
    assert "Framework :: Jupyter" in project["classifiers"]
    assert "Intended Audience :: Education" in project["classifiers"]
    build = " ".join(PYPROJECT["build-system"]["requires"])
    assert re.search(r"setuptools>=(\d+)", build) and int(re.search(r"setuptools>=(\d+)", build)[1]) >= 77


# ---------------------------------------------------------------- the student edition

SOLUTION_BLOCK = re.compile(r"^[ \t]*### BEGIN SOLUTION[^\n]*\n(.*?)^[ \t]*### END SOLUTION", re.M | re.S)


def _cell_sources(nb_path: Path) -> list[tuple[list[str], str]]:
    import json

    nb = json.loads(nb_path.read_text(encoding="utf-8"))
    return [(cell.get("metadata", {}).get("tags", []), "".join(cell["source"])) for cell in nb["cells"]]


def solution_texts() -> list[str]:
    """What only the instructor sources hold: every solution block and every solution-only cell."""
    texts = []
    for path in sorted((ROOT / "exercises" / "source").glob("*.ipynb")):
        for tags, source in _cell_sources(path):
            if "solution-only" in tags:
                texts.append(source.strip())
            texts += [m.group(1).strip() for m in SOLUTION_BLOCK.finditer(source)]
    # One-line blocks such as `return x` also occur in honest code; longer ones do not.
    return [t for t in texts if t.count("\n") >= 1 or len(t) > 40]


@pytest.fixture(scope="module")
def edition(tmp_path_factory):
    from camcourse.edition import build_student_edition

    dest = tmp_path_factory.mktemp("edition") / "student"
    build_student_edition(ROOT, dest)
    return dest


def test_student_edition_has_the_course(edition):
    lectures = sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb"))
    assert lectures and sorted(p.name for p in (edition / "notebooks").glob("*.ipynb")) == lectures
    for path in (ROOT / "exercises").glob("*.ipynb"):
        assert (edition / "exercises" / path.name).read_bytes() == path.read_bytes()
    for name in (
        "docs/conventions.md",
        "LICENSE",
        "LICENSE-content",
        "pyproject.toml",
        "locks/lab.txt",
        "camcourse/grading/checks.py",
        "camcourse/camera.py",
        "camcourse/widgets/_page.js",
        "binder/requirements.txt",
    ):
        assert (edition / name).is_file(), name
    assert sorted(p.name for p in (edition / "figures").iterdir()) == sorted(
        p.name for p in (ROOT / "figures").iterdir() if p.suffix in (".png", ".svg")
    )
    assert "student edition" in (edition / "README.md").read_text(encoding="utf-8")


def test_student_edition_holds_no_solution_and_no_grader(edition):
    files = [p for p in edition.rglob("*") if p.is_file()]
    rel = [p.relative_to(edition).as_posix() for p in files]
    assert not [r for r in rel if r.startswith(("exercises/source", "tests/")) or "instructor" in r.lower()]
    # The grader's side: the batch grader that draws the hidden inputs, the sandbox, the state.
    for module in ("batch.py", "sandbox.py", "_launcher.py", "release.py"):
        assert f"camcourse/grading/{module}" not in rel, module
    assert not [r for r in rel if r.startswith("camcourse/grading/_kernel")]
    texts = solution_texts()
    assert len(texts) >= 10, "expected the instructor sources to hold solution blocks"
    for path in files:
        if path.suffix not in (".ipynb", ".md", ".py", ".txt", ".toml", ".cff", ""):
            continue
        body = path.read_text(encoding="utf-8", errors="replace")
        assert "### BEGIN SOLUTION" not in body, path
        if path.suffix not in (".ipynb", ".md"):
            continue  # the library is public and implements every equation: only the course material counts
        if path.suffix == ".ipynb":
            body = "\n".join(source for _, source in _cell_sources(path))
        leaked = [t for t in texts if t in body]
        assert not leaked, f"{path.relative_to(edition)} holds solution text: {leaked[0][:80]!r}"


def test_student_edition_checks_run_without_the_grader(edition):
    import subprocess
    import sys

    code = (
        "import importlib.util, camcourse.grading as g; from camcourse.grading import registry; "
        "assert importlib.util.find_spec('camcourse.grading.batch') is None; "
        "q = registry.get_question('skew'); print(q.id, q.points)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=edition,
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(edition), "PATH": "/usr/bin:/bin"},
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == "skew"


def test_grader_only_modules_follow_the_imports():
    from camcourse.edition import grader_only_modules

    left_out = grader_only_modules(ROOT / "camcourse")
    assert "grading/batch.py" in left_out and "grading/sandbox.py" in left_out
    assert not {"grading/__init__.py", "grading/checks.py", "grading/registry.py"} & set(left_out)
    assert not [m for m in left_out if m.startswith("grading/questions/")]


# ---------------------------------------------------------------- from a wheel, in a fresh venv

_NOT_SHIPPED = (
    ".git",
    ".venv",
    ".tools",
    "build",
    "dist",
    "_build",
    "__pycache__",
    "*.egg-info",
    "student-edition",
    "test-artifacts",
    ".hypothesis",
)


def _pep517(hook: str, src: Path, out: Path) -> Path:
    """Run a setuptools PEP 517 build hook in ``src``, as a build frontend would; the file built."""
    import subprocess
    import sys

    code = f"from setuptools import build_meta as b; print(b.{hook}({str(out)!r}))"
    done = subprocess.run([sys.executable, "-c", code], cwd=src, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return out / done.stdout.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """A wheel built the way pip builds one from PyPI: checkout -> sdist -> wheel."""
    import shutil
    import tarfile

    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*_NOT_SHIPPED))
    (tmp / "dist").mkdir()
    sdist = _pep517("build_sdist", src, tmp / "dist")
    with tarfile.open(sdist) as tar:
        names = tar.getnames()
        tar.extractall(tmp / "unpacked", filter="data")
    assert not [n for n in names if "/exercises/source/" in n or "/tests/" in n], "the sdist is public"
    unpacked = next((tmp / "unpacked").iterdir())
    return _pep517("build_wheel", unpacked, tmp / "dist")


# Builds the wheel (about 8 s).
@pytest.mark.slow
def test_wheel_carries_the_course_and_the_licences(wheel):
    import zipfile

    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        meta = zf.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    lectures = {f"camcourse/_course/notebooks/{p.name}" for p in (ROOT / "notebooks").glob("*.ipynb")}
    assert lectures and lectures <= names
    assert {f"camcourse/_course/exercises/{p.name}" for p in (ROOT / "exercises").glob("*.ipynb")} <= names
    assert "camcourse/py.typed" in names and "camcourse/_course/docs/conventions.md" in names
    # Every file of the package, the modules and what they read at run time: the explorers' page
    # view (widgets/_page.js), the JupyterLab settings (data/*.json), the sample photographs.
    package = {
        f"camcourse/{p.relative_to(ROOT / 'camcourse').as_posix()}"
        for p in (ROOT / "camcourse").rglob("*")
        if p.is_file() and not {"__pycache__", "_course"} & set(p.parts) and p.suffix != ".pyc"
    }
    assert "camcourse/widgets/_page.js" in package
    assert not sorted(package - names), f"the wheel lacks {sorted(package - names)}"
    assert not [n for n in names if "source/" in n or n.startswith("tests/")]
    assert any(n.endswith(".dist-info/licenses/LICENSE-content") for n in names)
    assert "License-Expression: MIT AND CC-BY-4.0" in meta
    assert "Classifier: Framework :: Jupyter" in meta and "Provides-Extra: lab" in meta


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# A fresh venv from the wheel and the lab lock: minutes.
@pytest.mark.slow
def test_fresh_venv_from_the_wheel_inits_and_serves_the_course(wheel, tmp_path):
    """`pip install camcourse[lab]`, `camcourse init course`, `camcourse lab course`: the student path."""
    import json
    import os
    import secrets
    import signal
    import subprocess
    import time
    import urllib.request

    venv = tmp_path / "venv"
    subprocess.run([sys_executable(), "-m", "venv", venv], check=True, timeout=300)
    bin_ = venv / "bin"
    pip = [bin_ / "python", "-m", "pip", "install", "--quiet"]
    subprocess.run(pip + ["--require-hashes", "-r", ROOT / "locks" / "lab.txt"], check=True, timeout=1800)
    subprocess.run(pip + ["--no-deps", wheel], check=True, timeout=600)
    work = tmp_path / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JUPYTER", "PYTHON", "VIRTUAL_ENV"))}
    for var in (
        "JUPYTER_CONFIG_DIR",
        "JUPYTER_RUNTIME_DIR",
        "JUPYTER_DATA_DIR",
        "JUPYTERLAB_SETTINGS_DIR",
        "JUPYTERLAB_WORKSPACES_DIR",
        "IPYTHONDIR",
    ):
        env[var] = str(tmp_path / "jupyter" / var.lower())
    init = subprocess.run(
        [bin_ / "camcourse", "init", "course"], cwd=work, env=env, capture_output=True, text=True, timeout=120
    )
    assert init.returncode == 0, init.stderr
    assert (work / "course" / "exercises").is_dir() and not (work / "course" / "exercises" / "source").exists()
    extensions = subprocess.run(
        [bin_ / "jupyter", "labextension", "list"], env=env, capture_output=True, text=True, timeout=120
    )
    listed = extensions.stdout + extensions.stderr
    for name in ("@jupyter-widgets/jupyterlab-manager", "jupyter-matplotlib", "anywidget", "jupyterlab-rise"):
        assert name in listed, listed
    # The explorers' live picture is the page view (anywidget and the wheel's widgets/_page.js).
    page = subprocess.run(
        [
            bin_ / "python",
            "-c",
            "from camcourse import widgets; ex = widgets.DistortionExplorer(); ex.widget; "
            "print(type(ex._page).__name__, len(ex._page._esm) > 0)",
        ],
        cwd=work,
        env={**env, "MPLBACKEND": "Agg"},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert page.returncode == 0, page.stderr
    assert page.stdout.split() == ["LivePage", "True"], page.stdout

    port, token = _free_port(), secrets.token_hex(16)
    lab = subprocess.Popen(
        [
            bin_ / "camcourse",
            "lab",
            "course",
            "--no-browser",
            "--",
            f"--port={port}",
            "--port-retries=0",
            "--ip=127.0.0.1",
            f"--IdentityProvider.token={token}",
            "--LabApp.news_url=None",
            "--ServerApp.terminals_enabled=False",
        ],
        cwd=work,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        url = f"http://127.0.0.1:{port}/api/contents/notebooks?token={token}"
        deadline, listing = time.monotonic() + 120, None
        while time.monotonic() < deadline and lab.poll() is None:
            try:
                with urllib.request.urlopen(url, timeout=5) as reply:
                    listing = json.load(reply)
                break
            except OSError:
                time.sleep(0.5)
        assert listing is not None, (
            f"the lab did not answer: {lab.stdout.read1(20000).decode() if lab.poll() is not None else 'timeout'}"
        )
        served = sorted(item["name"] for item in listing["content"])
        assert served == sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb"))
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/lab?token={token}", timeout=10) as reply:
            assert reply.status == 200 and b"JupyterLab" in reply.read()
    finally:
        if lab.poll() is None:
            os.killpg(lab.pid, signal.SIGTERM)
            try:
                lab.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(lab.pid, signal.SIGKILL)
                lab.wait(timeout=20)


def sys_executable() -> str:
    """A base interpreter to make the fresh venv from (not the test venv's own Python)."""
    import sys

    return getattr(sys, "_base_executable", None) or sys.executable


# ---------------------------------------------------------------- types (py.typed)


# mypy over the typed modules: about a minute.
@pytest.mark.slow
def test_typed_modules_pass_mypy(tmp_path):
    import subprocess
    import sys

    files = PYPROJECT["tool"]["mypy"]["files"]
    assert "camcourse/rotation.py" in files
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path), "--no-error-summary"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_typed_public_functions_are_fully_annotated():
    import importlib
    import inspect

    for file in PYPROJECT["tool"]["mypy"]["files"]:
        module = importlib.import_module(file.removesuffix(".py").replace("/", "."))
        for name in module.__all__:
            obj = getattr(module, name)
            if not inspect.isfunction(obj):
                continue
            sig = inspect.signature(obj)
            unannotated = [p for p in sig.parameters.values() if p.annotation is inspect.Parameter.empty]
            assert not unannotated and sig.return_annotation is not inspect.Signature.empty, f"{file}: {name}{sig}"
