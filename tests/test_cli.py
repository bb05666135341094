"""The ``camcourse`` command line: version, sub-commands, the lab command it would run, errors."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import camcourse
from camcourse import cli
from camcourse.cli import CommandError, build_parser, lab_command, main

ROOT = Path(__file__).resolve().parent.parent


def run_cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "camcourse", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_version_matches_package_metadata():
    out = subprocess.run([sys.executable, "-m", "camcourse", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"camcourse {camcourse.__version__}"
    assert camcourse.__version__ != "0.0.0+unknown"


@pytest.mark.parametrize("command", ["lab", "init", "figures", "release", "grade"])
def test_subcommands_have_help(command):
    out = subprocess.run([sys.executable, "-m", "camcourse", command, "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    assert "usage: camcourse " + command in out.stdout


def test_no_subcommand_is_an_error():
    out = subprocess.run([sys.executable, "-m", "camcourse"], capture_output=True, text=True)
    assert out.returncode == 2
    assert "required" in out.stderr


def test_lab_serves_the_checkout_headless():
    args = build_parser().parse_args(["lab"])
    cmd = lab_command(args, environ={})
    assert cmd[1:3] == ["-m", "jupyterlab"]
    assert cmd[3] == f"--ServerApp.root_dir={ROOT}"
    assert "--LabApp.default_url=/lab/tree/notebooks" in cmd  # opens on the lectures
    assert "--no-browser" in cmd  # no DISPLAY: print the URL instead of opening a browser


def test_lab_takes_the_course_folder_first(tmp_path):
    (tmp_path / "notebooks").mkdir()
    args = build_parser().parse_args(["lab", str(tmp_path), "--no-browser", "--", "--port=9999"])
    cmd = lab_command(args, environ={"DISPLAY": ":0"})
    assert cmd[3] == f"--ServerApp.root_dir={tmp_path.resolve()}"
    assert cmd[-1] == "--port=9999" and str(tmp_path) not in cmd[4:]
    assert "--" not in cmd and "--no-browser" in cmd


def test_lab_outside_a_checkout_asks_for_camcourse_init(monkeypatch, capsys):
    monkeypatch.setattr(cli, "_checkout", lambda: None)
    with pytest.raises(CommandError, match="camcourse init course"):
        lab_command(build_parser().parse_args(["lab"]), environ={})
    assert main(["lab", "--no-browser"]) == 2
    assert capsys.readouterr().err.startswith("camcourse lab: error: no course folder")


def test_lab_opens_a_browser_when_there_is_a_display(monkeypatch, tmp_path):
    monkeypatch.setattr(sys, "platform", "linux")
    args = build_parser().parse_args(["lab", "--dir", str(tmp_path), "--", "--port=9999"])
    cmd = lab_command(args, environ={"DISPLAY": ":0"})
    assert "--no-browser" not in cmd
    assert f"--ServerApp.root_dir={tmp_path.resolve()}" in cmd
    assert cmd[-1] == "--port=9999" and "--" not in cmd


def test_lab_on_a_missing_folder_is_a_clean_error(tmp_path):
    out = run_cli("lab", tmp_path / "nowhere", "--no-browser")
    assert out.returncode == 2
    assert out.stderr.startswith("camcourse lab: error: folder ") and "Traceback" not in out.stderr


@pytest.mark.parametrize(
    "argv, message",
    [
        (["release", "{tmp}/nowhere", "-o", "{tmp}/out"], "camcourse release: error: source must be a folder"),
        (["release", "--edition", "student"], "camcourse release: error: --edition student needs -o DIR"),
        (["figures", "-o", "{tmp}/file/figures"], "camcourse figures: error: "),
        (["init", "{tmp}/full"], "camcourse init: error: dest must be a new or empty folder"),
    ],
)
def test_every_subcommand_reports_errors_the_same_way(tmp_path, argv, message):
    (tmp_path / "file").write_text("not a folder")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("mine")
    out = run_cli(*[a.format(tmp=tmp_path) for a in argv])
    assert out.returncode == 2, out.stderr
    assert out.stderr.startswith(message), out.stderr
    assert "Traceback" not in out.stderr
    assert (tmp_path / "full" / "notes.txt").read_text() == "mine"


def test_release_check_passes_on_the_repository_and_fails_on_a_stale_copy(tmp_path):
    ok = run_cli("release", "--check", cwd=ROOT)
    assert ok.returncode == 0, ok.stderr
    assert "match their sources" in ok.stdout
    student = tmp_path / "exercises"
    shutil.copytree(ROOT / "exercises", student, ignore=shutil.ignore_patterns("source"))
    victim = sorted(student.glob("*.ipynb"))[0]
    nb = json.loads(victim.read_text(encoding="utf-8"))
    nb["cells"][0]["source"] = "edited by hand\n"
    victim.write_text(json.dumps(nb), encoding="utf-8")
    (student / "99-orphan.ipynb").write_text(victim.read_text(encoding="utf-8"), encoding="utf-8")
    stale = run_cli("release", ROOT / "exercises" / "source", "-o", student, "--check")
    assert stale.returncode == 1
    assert f"{victim.name}: out of date" in stale.stderr
    assert "99-orphan.ipynb: has no instructor source" in stale.stderr
    assert victim.read_text(encoding="utf-8").count("edited by hand") == 1  # --check writes nothing


def test_init_copies_the_course_without_solutions(tmp_path):
    dest = tmp_path / "course"
    out = run_cli("init", dest)
    assert out.returncode == 0, out.stderr
    assert f"camcourse lab {dest}" in out.stdout
    lectures = sorted(p.name for p in (dest / "notebooks").glob("*.ipynb"))
    assert lectures == sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb"))
    assert sorted(p.name for p in (dest / "exercises").glob("*.ipynb")) == sorted(
        p.name for p in (ROOT / "exercises").glob("*.ipynb")
    )
    assert not (dest / "exercises" / "source").exists()
    assert (dest / "docs" / "conventions.md").is_file() and (dest / "LICENSE-content").is_file()
    assert not (dest / "camcourse").exists()  # the library is the installed one
    for nb in (dest / "exercises").glob("*.ipynb"):
        assert "### BEGIN SOLUTION" not in nb.read_text(encoding="utf-8")


@pytest.mark.parametrize(
    "module, hint", [("nbformat", "camcourse[grade]"), ("camcourse.grading.release", "student edition has no grader")]
)
def test_a_missing_component_is_named_not_a_traceback(monkeypatch, capsys, tmp_path, module, hint):
    for name in [m for m in sys.modules if m == module or m.startswith(module + ".")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, module, None)  # importing it now raises ModuleNotFoundError
    assert main(["release", str(ROOT / "exercises" / "source"), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"camcourse release: error: {module} is not installed here;") and hint in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "statuses, code", [(["graded", "incomplete: cell 3 timed out"], 0), (["graded", "grader error"], 1)]
)
def test_grade_exits_non_zero_only_on_a_grader_error(monkeypatch, tmp_path, capsys, statuses, code):
    from types import SimpleNamespace

    from camcourse.grading import batch

    class Results(dict):
        outputs = ["grades.csv"]

    def fake(*args, **kwargs):
        return Results({f"s{i}": SimpleNamespace(status=s, review="") for i, s in enumerate(statuses)})

    monkeypatch.setattr(batch, "grade_submissions", fake)
    args = build_parser().parse_args(["grade", str(tmp_path)])
    assert batch.grade_main(args) == code
    assert "could not be graded normally" in capsys.readouterr().out


@pytest.mark.parametrize("flag", [0, "no", None])
def test_student_edition_library_flag_must_be_a_bool(tmp_path, flag):
    from camcourse.edition import build_student_edition

    with pytest.raises(ValueError, match=r"^library must be True or False, got "):
        build_student_edition(Path(__file__).resolve().parents[1], tmp_path / "out", library=flag)
    assert not (tmp_path / "out").exists()  # refused before anything is written
