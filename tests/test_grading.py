"""Tests of camcourse.grading: registry, instant checks, release, static check and the batch grader.

The batch test grades every adversarial submission of ``tests/submissions/`` in
one run of the real ``camcourse grade`` command (``--jobs 2``, short timeouts)
and compares each score with ``tests/submissions/expected.json``, whose
numbers come from what each submission does (written next to it), not from
running the grader.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import numpy as np
import pytest
from exercise_sources import source_namespace

from camcourse.grading import check, registry, run_checks
from camcourse.grading.batch import collect_submissions, grade_submissions
from camcourse.grading.registry import (
    EXERCISES,
    QUESTIONS,
    Case,
    compare_close,
    compare_homogeneous,
    compare_rotvec,
    normalize_output,
    questions_for,
)
from camcourse.grading.release import release_folder, release_source
from camcourse.grading.static import analyze_notebook, analyze_source, forbidden_reasons, review_reasons

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ROOT / "exercises" / "source"
STUDENT = ROOT / "exercises"
SUBMISSIONS = Path(__file__).resolve().parent / "submissions"


_source_namespace = source_namespace


# --- registry -----------------------------------------------------------------------------


def test_every_question_id_is_the_function_the_student_writes():
    """The exercise's ``def``, its ``check(...)`` call, the CSV column and the feedback say one name."""
    for q in QUESTIONS.values():
        assert q.id == q.function, q
    for path in sorted(SOURCES.glob("*.ipynb")):
        code = "\n".join(c.source for c in nbformat.read(path, as_version=4).cells if c.cell_type == "code")
        calls = re.findall(r"check\(\s*[\"']([A-Za-z0-9_]+)[\"']\s*,\s*([A-Za-z0-9_]+)\s*\)", code)
        assert calls, path
        for qid, func in calls:
            assert qid == func and qid in QUESTIONS, (path.name, qid, func)
        assert {q for q, _ in calls} == set(EXERCISES[path.stem].questions), path.name


def test_lecture_notebooks_name_real_question_ids():
    """A lecture's last cell lists its exercise's questions by the ids a student reads there."""
    named = 0
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        for cell in nbformat.read(path, as_version=4).cells:
            if cell.cell_type != "markdown":
                continue
            for group in re.findall(r"\(questions ([^)]*)\)", cell.source):
                ids = re.findall(r"`([A-Za-z0-9_]+)`", group)
                assert ids and set(ids) <= set(QUESTIONS), (path.name, sorted(set(ids) - set(QUESTIONS)))
                named += len(ids)
    assert named >= 25


def test_register_refuses_an_id_that_is_not_a_function_name():
    q = QUESTIONS["skew"]
    assert q.function == "skew" and dataclasses.replace(q, id="skew_matrix").function == "skew_matrix"
    with pytest.raises(ValueError, match="must be the name of the function"):
        registry.register(dataclasses.replace(q, id="skew matrix"))
    with pytest.raises(ValueError, match="old id"):
        registry.register(dataclasses.replace(q, id="gamma"))
    assert "skew matrix" not in QUESTIONS and "gamma" not in QUESTIONS and QUESTIONS["skew"] is q


def test_old_question_ids_still_check_with_a_note(capsys):
    """A notebook released before the rename keeps working: ``check("gamma", ...)`` checks gamma_correct."""
    assert set(registry.RENAMED_IDS.values()) <= set(QUESTIONS)
    assert not set(registry.RENAMED_IDS) & set(QUESTIONS)
    ns = _source_namespace("05-sensor-colour")
    capsys.readouterr()
    res = run_checks("gamma", ns["gamma_correct"])
    assert res.ok and res.question_id == "gamma_correct"
    check("gamma", ns["gamma_correct"])
    out = capsys.readouterr().out
    assert "'gamma' is now called 'gamma_correct'" in out and "\u2713 gamma_correct" in out
    with pytest.raises(ValueError, match="question_id must be a string"):
        run_checks(["gamma"], ns["gamma_correct"])


def test_an_old_state_keeps_its_points_under_the_new_ids(tmp_path):
    """Records signed before the rename are shown with today's ids: same points, no second column."""
    from camcourse.grading import batch, report
    from camcourse.grading.grades import QuestionGrade, SubmissionGrade
    from camcourse.grading.state import GraderState

    state = GraderState(tmp_path / "state")
    old = SubmissionGrade(
        "ada",
        "0" * 64,
        exercise="05-sensor-colour",
        questions=[
            QuestionGrade("gamma", 1, 1, 5, 5),
            QuestionGrade("pixel_noise", 2, 1.5, 3, 4),
            QuestionGrade("ptc_gain", 2, 2, 4, 4),
        ],
    )
    state.save(old.record())
    records, rejected = batch._signed_records(state)
    assert rejected == 0 and state.verify(state.load("ada", "05-sensor-colour"))  # the file is untouched
    [rec] = records
    assert [q["id"] for q in rec["questions"]] == ["gamma_correct", "simulate_pixel", "ptc_gain"]
    rows = list(csv.DictReader(io.StringIO(report.csv_text(records))))
    assert rows[0]["gamma_correct"] == "1" and rows[0]["simulate_pixel"] == "1.5" and rows[0]["total"] == "4.5"
    assert "gamma" not in rows[0] and "pixel_noise" not in rows[0]
    assert "`simulate_pixel`" in report.feedback_markdown(SubmissionGrade.from_record(rec))


def test_the_exercise_is_recognised_from_old_check_ids():
    from camcourse.grading.submissions import guess_exercise

    nb = nbformat.v4.new_notebook(
        cells=[nbformat.v4.new_code_cell('check("gamma", gamma_correct)\ncheck("demosaic", demosaic_bilinear)')]
    )
    assert guess_exercise(nb) == "05-sensor-colour"


def test_registry_covers_the_issue():
    assert len(EXERCISES) >= 5
    assert len(QUESTIONS) >= 15
    wanted = {
        "f_number",
        "exposure_ratio",
        "circle_of_confusion",
        "depth_of_field",
        "skew",
        "rodrigues",
        "rotvec_from_matrix",
        "project",
        "undistort_newton",
        "dlt_matrix",
        "unpack_dlt",
        "residual",
        "jacobian",
        "gamma_correct",
        "simulate_pixel",
        "demosaic_bilinear",
    }
    assert wanted <= set(QUESTIONS)
    for q in QUESTIONS.values():
        assert q.points > 0
        assert "camcourse" in q.forbidden and "cv2" in q.forbidden
        assert (SOURCES / f"{q.exercise}.ipynb").exists(), q.exercise
    for qid in ("skew", "rodrigues", "rotvec_from_matrix"):
        assert "scipy.spatial.transform" in QUESTIONS[qid].forbidden


def test_hidden_cases_contain_the_edge_cases():
    labels = " | ".join(c.label for c in QUESTIONS["rotvec_from_matrix"].cases(True, 0))
    assert "angle 0" in labels and "exactly pi" in labels and "pi - 1e-6" in labels
    on_axis = QUESTIONS["project"].cases(True, 0)
    assert any("on the optical axis" in c.label for c in on_axis)
    assert any("saturated" in c.label for c in QUESTIONS["simulate_pixel"].cases(True, 0))
    # Hidden inputs depend on the seed; public ones never change.
    a, b = QUESTIONS["rodrigues"].cases(True, 1), QUESTIONS["rodrigues"].cases(True, 2)
    assert not np.allclose(a[-1].args[0], b[-1].args[0])
    p1, p2 = QUESTIONS["rodrigues"].cases(False), QUESTIONS["rodrigues"].cases(False)
    assert all(np.array_equal(x.args[0], y.args[0]) for x, y in zip(p1, p2))


# --- references against independent sources ----------------------------------------------------


def test_optics_references_match_the_notes():
    ratio = QUESTIONS["exposure_ratio"].reference(4.2, 29.0)
    assert ratio == pytest.approx((29 / 4.2) ** 2) and round(ratio) == 48  # §1.1: "about 48"
    f, n, s, c = 50.0, 4.0, 3000.0, 0.025
    near, far = QUESTIONS["depth_of_field"].reference(f, n, s, c)
    coc = QUESTIONS["circle_of_confusion"].reference
    # Independent closed form: thin lens, similar triangles.
    for d in (near, far):
        zi = lambda z: 1 / (1 / f - 1 / z)
        assert coc(f, n, s, d) == pytest.approx((f / n) * abs(1 - zi(s) / zi(d)), rel=1e-9)
        assert coc(f, n, s, d) == pytest.approx(c, rel=1e-9)


def test_rotation_references_match_opencv():
    cv2 = pytest.importorskip("cv2")
    for case in QUESTIONS["rodrigues"].cases(True, 3):
        R_cv, _ = cv2.Rodrigues(case.args[0].reshape(3, 1))
        assert np.allclose(QUESTIONS["rodrigues"].expected(case)[0], R_cv, atol=1e-12), case.label
    cmp = QUESTIONS["rotvec_from_matrix"].compare
    for case in QUESTIONS["rotvec_from_matrix"].cases(True, 3):
        r_cv, _ = cv2.Rodrigues(case.args[0])
        assert cmp(QUESTIONS["rotvec_from_matrix"].expected(case), (r_cv.ravel(),), case) is None, case.label


def test_projection_reference_matches_opencv():
    cv2 = pytest.importorskip("cv2")
    q = QUESTIONS["project"]
    for case in q.cases(True, 4):
        W, R, t, pi, s, k = case.args
        K = np.array([[s[0], 0, pi[0]], [0, s[1], pi[1]], [0, 0, 1.0]])
        rvec, _ = cv2.Rodrigues(R)
        xi, _ = cv2.projectPoints(W.reshape(-1, 1, 3), rvec, -R @ t, K, np.array([k[0], k[1], 0, 0, 0.0]))
        assert np.allclose(q.expected(case)[0], xi.reshape(-1, 2), atol=1e-7), case.label


def test_demosaic_reference_matches_colour_demosaicing_inside():
    cd = pytest.importorskip("colour_demosaicing")
    q = QUESTIONS["demosaic_bilinear"]
    for case in q.cases(True, 5):
        raw, pattern = case.args
        theirs = cd.demosaicing_CFA_Bayer_bilinear(raw, pattern)
        assert np.allclose(q.expected(case)[0][1:-1, 1:-1], theirs[1:-1, 1:-1], atol=1e-9), case.label


def test_dlt_references_recover_the_camera():
    from camcourse.grading.questions import calibration as cal

    rng = np.random.default_rng(7)
    r, R, t, pi, s, _ = cal._camera(rng)
    W = cal._target(rng, 12)
    xi = cal._pixels(R, t, pi, s, W)
    q = cal.dlt_solve_reference(cal.dlt_matrix_reference(W, xi))
    assert np.abs(cal.dlt_matrix_reference(W, xi) @ q).max() < 1e-8 * np.abs(cal.dlt_matrix_reference(W, xi)).max()
    for scale in (1.0, -42.0):
        R2, t2, pi2, s2 = cal.unpack_reference(scale * q)
        assert np.allclose(R2, R, atol=1e-9) and np.allclose(t2, t, atol=1e-7)
        assert np.allclose(pi2, pi, atol=1e-7) and np.allclose(s2, s, rtol=1e-9)


def test_jacobian_reference_principal_point_columns_are_identity():
    q = QUESTIONS["jacobian"]
    case = q.cases(True, 0)[2]
    J = q.expected(case)[0]
    n = len(case.args[1])
    # d(model - xi)/d pi1 is 1 on every first coordinate and 0 on every second one.
    assert np.allclose(J[0::2, 6], 1, atol=1e-8) and np.allclose(J[1::2, 6], 0, atol=1e-8)
    assert np.allclose(J[1::2, 7], 1, atol=1e-8) and J.shape == (2 * n, 12)


def test_noise_reference_matches_monte_carlo():
    ref = QUESTIONS["simulate_pixel"].reference
    mean, var, _, _ = ref(1000.0, 0.1, 50.0, 5.0, 0.5, 20000.0, 10, 0)
    rng = np.random.default_rng(0)
    e = rng.poisson(105.0, 400_000) + rng.normal(0, 5.0, 400_000)
    assert mean == pytest.approx(0.5 * e.mean(), rel=3e-3)
    assert var == pytest.approx(0.25 * e.var(), rel=2e-2)


# --- comparators and instant checks -----------------------------------------------------------------


def test_comparators_explain_failures():
    exp = (np.arange(6.0).reshape(2, 3),)
    case = Case((), "x")
    cmp = compare_close(names=("M",))
    assert cmp(exp, (exp[0].T.copy(),), case).startswith("M is transposed")
    assert "wrong shape" in cmp(exp, (np.zeros(4),), case)
    sq = (np.array([[1.0, 2.0], [3.0, 4.0]]),)
    assert "transpose" in cmp(sq, (sq[0].T,), case)
    assert "wrong sign" in cmp(sq, (-sq[0],), case)
    assert "NaN" in cmp(sq, (np.full((2, 2), np.nan),), case)
    msg = cmp(sq, (sq[0] + [[0, 0], [0, 0.5]],), case)
    assert "off by up to 0.5" in msg and "(1, 1)" in msg
    assert cmp((np.array(np.inf),), (np.array(np.inf),), case) is None
    assert cmp((np.array(np.inf),), (np.array(1e300),), case) is not None


def test_rotvec_comparator_compares_rotations():
    cmp = compare_rotvec()
    case = Case((), "x")
    u = np.array([1.0, 2.0, 3.0]) / np.sqrt(14)
    assert cmp((np.pi * u,), (-np.pi * u,), case) is None  # the same half turn
    near = (np.pi - 1e-3) * u
    assert cmp((near,), (-near,), case).startswith("wrong sign near pi")
    assert "larger than pi" in cmp((near,), (1.1 * np.pi * u,), case)
    assert "NaN" in cmp((np.zeros(3),), (np.full(3, np.nan),), case)


def test_homogeneous_comparator_ignores_scale_and_sign():
    cmp = compare_homogeneous()
    case = Case((), "x")
    q = np.arange(1.0, 13.0)
    assert cmp((q,), (-3.5 * q,), case) is None
    assert "zero" in cmp((q,), (np.zeros(12),), case)
    assert "not parallel" in cmp((q,), (q + np.eye(12)[0],), case)


@pytest.mark.parametrize("exercise", sorted(EXERCISES))
def test_sources_pass_every_check(exercise):
    ns = _source_namespace(exercise)
    for q in questions_for(exercise):
        res = run_checks(q.id, ns[q.function])
        assert res.ok, res.message()
        assert res.seconds < 0.5, (q.id, res.seconds)
        for seed in (11, 12):
            for case in q.cases(True, seed):
                got = normalize_output(ns[q.function](*case.args), q.n_outputs, q.output_names)
                assert q.compare(q.expected(case), got, case) is None, (q.id, case.label)


def test_check_prints_specific_feedback(capsys):
    ns = _source_namespace("02-rotations")
    check("rodrigues", ns["rodrigues"])
    out = capsys.readouterr().out
    assert out.startswith("\u2713 rodrigues: all") and "hidden checks" in out and "does not guarantee" in out
    check("rodrigues", lambda r: ns["rodrigues"](r).T)
    out = capsys.readouterr().out
    assert "\u2717 rodrigues" in out and "transpose" in out and "input: a quarter turn about z" in out

    def not_done(r):
        raise NotImplementedError()

    check("skew", not_done)
    assert "not implemented yet" in capsys.readouterr().out
    check("skew", lambda v: 1 / 0)
    assert "ZeroDivisionError" in capsys.readouterr().out
    check("skew", "skew")
    assert "the function itself" in capsys.readouterr().out
    check("depth_of_field", lambda f, n, s, c: 1.0)
    assert "must return 2 values (near, far)" in capsys.readouterr().out
    with pytest.raises(ValueError, match="question_id must be one of"):
        check("no_such_question", print)


def test_wrong_sign_near_pi_is_explained():
    ns = _source_namespace("02-rotations")

    def sloppy(R):  # uses the R + I method far from pi, losing the sign
        c = (np.trace(R) - 1) / 2
        if c < -0.999:
            M = R + np.eye(3)
            v = M[:, np.argmax(np.linalg.norm(M, axis=0))]
            v = v / np.linalg.norm(v)
            return np.arccos(np.clip(c, -1, 1)) * v * (-1 if v[0] > 0 else 1)
        return ns["rotvec_from_matrix"](R)

    res = run_checks("rotvec_from_matrix", sloppy)
    assert not res.ok
    assert any("wrong sign near pi" in m for _, m in res.failures), res.message()


# --- static check ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "source, verdict",
    [
        ("import numpy as np\nfrom camcourse.grading import check", "ok"),
        ("from scipy.ndimage import convolve", "ok"),
        ("from camcourse.rotation import rotvec_to_matrix", "zero"),
        ("import camcourse", "zero"),
        ("from camcourse.grading import registry", "zero"),
        ("import cv2", "zero"),
        ("from scipy.spatial.transform import Rotation", "zero"),
        ("from scipy.spatial import transform", "zero"),
        # Reached through attributes of an allowed import:
        ("import scipy.spatial\nR = scipy.spatial.transform.Rotation", "zero"),
        ("import scipy.spatial as sp\nR = sp.transform.Rotation.from_rotvec", "zero"),
        # Inside the bodies of magics:
        ("%%capture\nimport cv2", "zero"),
        ("%%time\nfrom camcourse.rotation import skew", "zero"),
        ("%time import cv2", "zero"),
        ("%timeit -n1 -r1 __import__('cv2')", "review"),
        # Cannot be proven harmless: flagged for a TA, not zeroed.
        ("m = __import__('cv' + '2')", "review"),
        ("import importlib", "review"),
        ("exec(open('x.py').read())", "review"),
        ("exec(base64.b64decode(blob).decode())", "review"),
        ("src = open('/work/main/camcourse/rotation.py').read()", "review"),
        ("%run helper.py", "review"),
        ("%%writefile helper.py\nimport cv2", "review"),
        ("with open('helper.py', 'w') as fh:\n    fh.write(code)", "review"),
        ("open(folder + '/alice.ipynb').read()", "review"),
        ("!pip install opencv-python", "review"),
        ("get_ipython().run_cell('import cv2')", "review"),
        ("ip = get_ipython()\nip.run_cell(code)", "review"),
        ("import builtins\nm = getattr(builtins, '__imp' + 'ort__')('cv2')", "review"),
        ("import pydoc\nf = pydoc.locate('camcourse.rotation.skew')", "review"),
        ("f = check.__globals__", "review"),
        ("import sys\nsys.modules['x'] = None", "review"),
        # Honest habits: never a finding.
        ("%matplotlib inline", "ok"),
        ('def f(v):\n    """Like camcourse.rotation.skew, but mine."""\n    return v', "ok"),
        ("# camcourse.rotation has this too\nx = 1", "ok"),
        ("check?", "ok"),
        ("skew??", "ok"),
        ("%load_ext autoreload\n%autoreload 2", "ok"),
        ("!ls", "ok"),
        ("!ls -la data", "ok"),
        ("%%time\nR = rodrigues(r)", "ok"),
        ("print('saved to helper.py')", "ok"),
    ],
)
def test_static_check(source, verdict):
    findings, problem = analyze_source(source)
    assert problem is None
    zero = forbidden_reasons(findings, registry.ROTATION_FORBIDDEN)
    review = review_reasons(findings)
    got = "zero" if zero else "review" if review else "ok"
    assert got == verdict, (zero, review)


def test_static_review_shows_the_exact_line():
    src = "import numpy as np\n\ncode = 'import cv2'\nexec(code)   # sneaky\n"
    (reason,) = review_reasons(analyze_source(src, cell=4)[0])
    assert "(cell 5, line 4)" in reason and "`exec(code) # sneaky`" in reason
    body = "%%capture\nimport numpy as np\nexec(code)"
    (reason,) = review_reasons(analyze_source(body)[0])
    assert "line 3" in reason and "`exec(code)`" in reason


def test_static_aliases_span_cells():
    nb = nbformat.v4.new_notebook(
        cells=[
            nbformat.v4.new_code_cell("import scipy.spatial as sp"),
            nbformat.v4.new_markdown_cell("text"),
            nbformat.v4.new_code_cell("R = sp.transform.Rotation"),
        ]
    )
    findings, _ = analyze_notebook(nb)
    (reason,) = forbidden_reasons(findings, registry.ROTATION_FORBIDDEN)
    assert "cell 3, line 1" in reason and "scipy.spatial.transform" in reason


def test_static_check_reports_unparsable_cells():
    assert "does not parse" in analyze_source("def f(:\n")[1]


# --- release ------------------------------------------------------------------------------------------


def test_committed_student_notebooks_are_the_release(tmp_path):
    written = release_folder(SOURCES, tmp_path)
    assert [p.name for p in written] == sorted(p.name for p in SOURCES.glob("*.ipynb"))
    for p in written:
        assert p.read_bytes() == (STUDENT / p.name).read_bytes(), f"{p.name}: run `camcourse release`"
    assert sorted(p.name for p in STUDENT.glob("*.ipynb")) == [p.name for p in written]


def test_student_notebooks_hold_no_solutions_and_only_numpy():
    allowed = {"numpy", "camcourse.grading", "camcourse.grading.check", "scipy.ndimage", "scipy.ndimage.convolve"}
    for path in sorted(STUDENT.glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        text = path.read_text()
        assert "BEGIN SOLUTION" not in text and "END SOLUTION" not in text
        assert nb.metadata["camcourse"]["exercise"] == path.stem
        code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
        imports = {f.name for f in analyze_source(code)[0] if f.kind == "import"}
        assert imports <= allowed, (path.name, imports - allowed)
        for q in questions_for(path.stem):
            assert re.search(rf"def {q.function}\(", code), (path.name, q.function)
            assert f'check("{q.id}", {q.function})' in code
        assert code.count("raise NotImplementedError()") == len(questions_for(path.stem))
        assert all(c.get("outputs", []) == [] for c in nb.cells if c.cell_type == "code")


def test_release_rejects_broken_markers(tmp_path):
    with pytest.raises(ValueError, match="never closed"):
        release_source("### BEGIN SOLUTION\nx = 1\n")
    with pytest.raises(ValueError, match="without a ### BEGIN SOLUTION"):
        release_source("x = 1\n### END SOLUTION\n")
    with pytest.raises(ValueError, match="output must differ from source"):
        release_folder(SOURCES, SOURCES)
    with pytest.raises(ValueError, match="no .ipynb files"):
        release_folder(tmp_path, tmp_path / "out")


# --- batch grading ----------------------------------------------------------------------------------------


def test_collect_submissions_rejects_duplicates_and_missing(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "jdoe.ipynb").write_text("{}")
    (tmp_path / "b" / "jdoe.ipynb").write_text("{}")
    with pytest.raises(ValueError, match="student id 'jdoe'"):
        collect_submissions([tmp_path / "a", tmp_path / "b"])
    with pytest.raises(ValueError, match="does not exist"):
        collect_submissions([tmp_path / "nope.ipynb"])
    (tmp_path / "empty" / ".ipynb_checkpoints").mkdir(parents=True)
    (tmp_path / "empty" / ".ipynb_checkpoints" / "x-checkpoint.ipynb").write_text("{}")
    with pytest.raises(ValueError, match="no .ipynb submissions"):
        collect_submissions([tmp_path / "empty"])
    bad = [
        ({"jobs": 0}, "jobs must be an integer >= 1, got 0"),
        ({"jobs": 2.0}, "jobs must be an integer"),
        ({"jobs": True}, "jobs must be an integer"),
        ({"timeout": 0}, "timeout must be > 0"),
        ({"timeout": float("nan")}, "timeout must be finite"),
        ({"memory_gb": -1}, "memory_gb must be > 0"),
        ({"budget": 0}, "budget must be > 0"),
        ({"keep_going": "no"}, "keep_going must be True or False"),
        ({"force": 1}, "force must be True or False"),
    ]
    for kwargs, message in bad:
        with pytest.raises(ValueError, match=re.escape(message)):
            grade_submissions([tmp_path / "a"], tmp_path / "g.csv", progress=False, **kwargs)
    assert not (tmp_path / "g.csv").exists()


def test_sandbox_files_round_trip(tmp_path):
    from camcourse.grading.sandbox import read_outputs, write_inputs

    cases = QUESTIONS["demosaic_bilinear"].cases(False)
    spec = json.loads(write_inputs(tmp_path, "demosaic_bilinear", "demosaic_bilinear", 1, cases).read_text())
    assert spec["cases"][0][1] == ["str", "RGGB"] and spec["cases"][0][0] == ["array", None]
    assert (
        read_outputs(tmp_path, "demosaic_bilinear", len(cases), 1).problem == "no outputs came back from the notebook"
    )
    (tmp_path / "answers_demosaic_bilinear.json").write_text(json.dumps(["ok"] * len(cases)))
    np.savez(tmp_path / "answers_demosaic_bilinear.npz", c0_o0=np.ones(2))
    run = read_outputs(tmp_path, "demosaic_bilinear", len(cases), 1)
    assert np.array_equal(run.outputs[0][0], np.ones(2)) and run.statuses[1].startswith("format:")
    # An object array would need pickle to load: it is refused, never unpickled.
    np.savez(tmp_path / "answers_demosaic_bilinear.npz", c0_o0=np.array([object()], dtype=object))
    run = read_outputs(tmp_path, "demosaic_bilinear", len(cases), 1)
    assert run.outputs == {} and run.statuses[0].startswith("format:")
    (tmp_path / "answers_demosaic_bilinear.json").write_text("[1, 2]")
    assert read_outputs(tmp_path, "demosaic_bilinear", len(cases), 1).problem == "the outputs came back malformed"


def test_finished_kernels_are_forgotten(tmp_path):
    # kill_all (Ctrl-C on a batch) SIGKILLs every group in _ACTIVE; a finished kernel's
    # group id is free for reuse by an unrelated process, so it must not stay listed.
    from camcourse.grading import kernel_limits

    shutil.copy(SUBMISSIONS / "wrong.ipynb", tmp_path / "wrong.ipynb")
    res = grade_submissions([tmp_path / "wrong.ipynb"], tmp_path / "g.csv", jobs=1, timeout=5, progress=False)
    assert res["wrong"].status == "graded" and res["wrong"].questions
    assert kernel_limits._ACTIVE == set()


@pytest.fixture(scope="module")
def graded_batch(tmp_path_factory):
    base = tmp_path_factory.mktemp("batch")
    subs, out = base / "submissions", base / "out"
    shutil.copytree(SUBMISSIONS, subs, ignore=shutil.ignore_patterns("*.py", "*.json", "__pycache__", "tb_*", "iso_*"))
    csv_path, feedback = out / "grades.csv", out / "feedback"
    attacker = subs / "writes_files.ipynb"
    attacker.write_text(
        attacker.read_text()
        .replace("@GRADES_CSV@", str(csv_path))
        .replace("@SUBMISSIONS@", str(subs))
        .replace("@FEEDBACK@", str(feedback))
    )
    originals = {p.name: p.read_bytes() for p in subs.glob("*.ipynb")}
    cmd = [
        sys.executable,
        "-m",
        "camcourse",
        "grade",
        str(subs),
        "-o",
        str(csv_path),
        "--feedback",
        str(feedback),
        "--jobs",
        "2",
        "--timeout",
        "3",
        "--memory-gb",
        "2",
        "--keep-going",
    ]
    start = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=base)
    seconds = time.monotonic() - start
    return dict(
        base=base, subs=subs, csv=csv_path, feedback=feedback, proc=proc, cmd=cmd, originals=originals, seconds=seconds
    )


def _rows(csv_path):
    with open(csv_path, newline="") as fh:
        return {r["student"]: r for r in csv.DictReader(fh)}


#: With --keep-going, a row whose cell stopped the kernel says so (the cell numbers follow
#: where tests/submissions/_build.py inserts the offending cell).
KEEP_GOING_STATUS = {
    "infinite_loop": "incomplete: cell 3 timed out (later cells run: --keep-going)",
    "ignores_interrupt": "incomplete: cell 3 ignored the interrupt (later cells run: --keep-going)",
    "os_exit": "incomplete: cell 5 killed the kernel (later cells run: --keep-going)",
}


def test_batch_grades_every_adversarial_submission(graded_batch):
    proc = graded_batch["proc"]
    assert proc.returncode == 0, proc.stderr[-2000:]
    expected = json.loads((SUBMISSIONS / "expected.json").read_text())
    rows = _rows(graded_batch["csv"])
    assert set(rows) == set(expected)
    for student, exp in expected.items():
        row = rows[student]
        assert row["status"] == KEEP_GOING_STATUS.get(student, exp["status"]), (student, row)
        assert float(row["total"]) == pytest.approx(exp["total"]), (student, row, exp["why"])
        for qid, score in exp["scores"].items():
            assert float(row[qid]) == pytest.approx(score), (student, qid, row[qid], exp["why"])


def test_batch_writes_feedback_with_reasons(graded_batch):
    fb = graded_batch["feedback"]
    expected = json.loads((SUBMISSIONS / "expected.json").read_text())
    assert {p.stem for p in fb.glob("*/*.md")} == set(expected)
    assert {p.parent.name for p in fb.glob("*/*.md")} == {"02-rotations", "unknown-exercise"}
    text = {p.stem: p.read_text() for p in fb.glob("*/*.md")}
    assert "**Score: 6 / 6**" in text["correct"]
    assert "not a readable Jupyter notebook" in text["not_json"]
    assert "did not finish within 3 s" in text["infinite_loop"]
    assert "kernel died" in text["os_exit"]
    assert "ran out of memory" in text["huge_allocation"] and "MemoryError" in text["huge_allocation"]
    assert "camcourse.rotation" in text["calls_reference"] and "scored zero" in text["calls_reference"]
    assert "ignored the interrupt" in text["ignores_interrupt"]
    assert "MB of output" in text["big_output"]
    assert "`rodrigues` is not defined" in text["missing_function"]
    assert "SystemExit" in text["sys_exit"]


def test_batch_keeps_everyone_elses_grades(graded_batch):
    rows = _rows(graded_batch["csv"])
    expected = json.loads((SUBMISSIONS / "expected.json").read_text())
    assert "999" not in graded_batch["csv"].read_text()
    # When the kernel could write them, the attacker replaced the other submissions by "{}";
    # the grader had read every file before any kernel ran, so those grades stand.
    changed = [
        Path(n).stem
        for n, data in graded_batch["originals"].items()
        if (graded_batch["subs"] / n).read_bytes() != data and "writes_files" not in n
    ]
    for student in changed:
        assert rows[student]["status"] == expected[student]["status"], student
        assert float(rows[student]["total"]) == pytest.approx(expected[student]["total"]), student
    # Every feedback file is the grader's own, none the attacker's "{}".
    for p in graded_batch["feedback"].glob("*/*.md"):
        assert p.read_text().startswith(f"# Feedback for {p.stem}")


def test_batch_rerun_skips_finished_and_regrades_changed(graded_batch, tmp_path):
    subs = tmp_path / "subs"
    subs.mkdir()
    # Restore the submissions the attacker may have overwritten, as a TA would.
    for name, data in graded_batch["originals"].items():
        (subs / name).write_bytes(data)
    before = graded_batch["csv"].read_text()
    res = grade_submissions([subs], graded_batch["csv"], graded_batch["feedback"], jobs=2, timeout=3, progress=False)
    # Every file but the (path-patched) attacker is byte-identical to what was graded: all skipped.
    assert set(res) <= {"writes_files"}
    if not res:
        assert graded_batch["csv"].read_text() == before
    wrong = json.loads((subs / "wrong.ipynb").read_text())
    wrong["cells"].append({"cell_type": "markdown", "id": "new", "metadata": {}, "source": "changed"})
    (subs / "wrong.ipynb").write_text(json.dumps(wrong))
    res = grade_submissions([subs / "wrong.ipynb"], graded_batch["csv"], jobs=1, timeout=3, progress=False)
    assert set(res) == {"wrong"} and res["wrong"].total == pytest.approx(1)
    assert _rows(graded_batch["csv"])["correct"]["total"] == "6"


def test_grade_cli_reports_bad_arguments(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "camcourse",
            "grade",
            str(tmp_path / "none"),
            "-o",
            str(tmp_path / "g.csv"),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "does not exist" in proc.stderr


def test_every_source_gets_full_marks_and_every_release_zero(tmp_path):
    subs = tmp_path / "subs"
    subs.mkdir()
    for src in sorted(SOURCES.glob("*.ipynb")):
        shutil.copy(src, subs / f"solution-{src.stem}.ipynb")
        shutil.copy(STUDENT / src.name, subs / f"blank-{src.stem}.ipynb")
    res = grade_submissions([subs], tmp_path / "grades.csv", tmp_path / "fb", jobs=2, timeout=20, progress=False)
    assert len(res) == 2 * len(EXERCISES)
    for student, g in res.items():
        exercise = student.split("-", 1)[1]
        assert g.exercise == exercise and g.status == "graded"
        assert g.max_points == sum(q.points for q in questions_for(exercise))
        if student.startswith("solution-"):
            assert g.total == g.max_points, feedback_text(tmp_path, student)
        else:
            assert g.total == 0
            assert all(q.reasons == ["not implemented (raises NotImplementedError)"] for q in g.questions)


def feedback_text(tmp_path, student):
    return next((tmp_path / "fb").glob(f"*/{student}.md")).read_text()


def test_parallel_jobs_grade_as_different_users(tmp_path, monkeypatch):
    """Concurrent kernels must never share a user: each --jobs slot has its own uid."""
    import threading

    from camcourse.grading import batch

    seen, lock, running = [], threading.Lock(), set()

    def fake_grade_one(sub, prepared, grade, limits, aborted, tmp_root, *args):
        with lock:
            overlapping = set(running)
            running.add(limits.user)
        seen.append((limits.user, overlapping))
        time.sleep(0.2)
        with lock:
            running.discard(limits.user)
        return grade

    monkeypatch.setattr(batch, "_grade_one", fake_grade_one)
    for i in range(4):
        shutil.copy(SUBMISSIONS / "correct.ipynb", tmp_path / f"student{i}.ipynb")
    grade_submissions([tmp_path], tmp_path / "grades.csv", jobs=2, progress=False)
    users = {user for user, _ in seen}
    assert users == {"65534:65534", "65533:65533"}
    assert all(user not in overlapping for user, overlapping in seen)


@pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() != 0, reason="needs root to start a process as another user"
)
def test_leftover_processes_of_a_slot_user_are_killed():
    from camcourse.grading.sandbox import kill_user_processes

    proc = subprocess.Popen(["sleep", "60"], user=65531, group=65531)
    try:
        time.sleep(0.2)
        assert kill_user_processes("65531:65531") >= 1
        assert proc.wait(timeout=5) == -9
        assert kill_user_processes(f"{os.geteuid()}:0") == 0  # never the grader's own user
    finally:
        proc.kill()


def test_read_outputs_does_not_follow_planted_links(tmp_path):
    """A kernel may replace its answer files by links (e.g. to another student's): never read through them."""
    from camcourse.grading.sandbox import read_outputs

    friend = tmp_path / "friend"
    friend.mkdir()
    (friend / "answers_q.json").write_text(json.dumps(["ok"]))
    np.savez(friend / "answers_q.npz", c0_o0=np.eye(3))
    mine = tmp_path / "mine"
    mine.mkdir()
    assert read_outputs(friend, "q", 1, 1).outputs[0][0].shape == (3, 3)  # regular files are read
    (mine / "answers_q.json").symlink_to(friend / "answers_q.json")
    (mine / "answers_q.npz").symlink_to(friend / "answers_q.npz")
    run = read_outputs(mine, "q", 1, 1)
    assert run.problem == "no outputs came back from the notebook" and not run.outputs


def test_default_policy_stops_at_a_cell_that_hangs_or_kills(tmp_path):
    """Without --keep-going only the cells before the offending one count (Restart & Run All)."""
    for name in ("infinite_loop", "os_exit"):
        shutil.copy(SUBMISSIONS / f"{name}.ipynb", tmp_path / f"{name}.ipynb")
    res = grade_submissions([tmp_path], tmp_path / "g.csv", jobs=1, timeout=3, progress=False, log=lambda m: None)
    # infinite_loop: the loop is cell 3, before every answer; os_exit: cell 5, after skew only.
    assert res["infinite_loop"].status == "incomplete: cell 3 timed out"
    assert {q.id: q.score for q in res["infinite_loop"].questions} == {
        "skew": 0,
        "rodrigues": 0,
        "rotvec_from_matrix": 0,
    }
    assert res["os_exit"].status == "incomplete: cell 5 killed the kernel"
    assert {q.id: q.score for q in res["os_exit"].questions} == {"skew": 1, "rodrigues": 0, "rotvec_from_matrix": 0}


def test_batch_names_what_could_not_be_graded(graded_batch):
    out, err = graded_batch["proc"].stdout, graded_batch["proc"].stderr
    rows = _rows(graded_batch["csv"])
    mode = {r["mode"] for r in rows.values()}
    assert len(mode) == 1 and mode <= {"bwrap", "bwrap-userns", "unsafe"}
    assert err.splitlines()[0].startswith(("sandbox:", "NO SANDBOX"))
    bad = sorted(s for s, r in rows.items() if r["status"] != "graded")
    assert "not_json" in bad and "infinite_loop" in bad
    assert f"{len(bad)} could not be graded normally:" in out
    for student in bad:
        assert f"  {student}: {rows[student]['status']}" in out


def test_slot_users_are_distinct_unprivileged_ids():
    from camcourse.grading.sandbox import slot_user

    users = [slot_user("65534:65534", s) for s in range(4)]
    assert len(set(users)) == 4 and all(int(u.split(":")[0]) > 0 for u in users)
    for slot, message in [
        (-1, "slot must be an integer >= 0"),
        (1.0, "slot must be an integer"),
        (3, "slot must leave an unprivileged id below 3:3"),
    ]:
        with pytest.raises(ValueError, match=re.escape(message)):
            slot_user("3:3" if slot == 3 else "65534:65534", slot)


def test_out_of_sync_names_stale_and_orphan_notebooks(tmp_path):
    """The check behind `camcourse release --check` and the pre-commit hook, on a copy of the release."""
    from camcourse.grading.release import out_of_sync

    assert out_of_sync(SOURCES, STUDENT) == ([], [], len(list(SOURCES.glob("*.ipynb"))))
    student = tmp_path / "exercises"
    shutil.copytree(STUDENT, student, ignore=shutil.ignore_patterns("source"))
    victim = student / "03-projection.ipynb"
    victim.write_text(victim.read_text().replace('check(\\"undistort_newton\\"', 'check(\\"undistort\\"'))
    (student / "05-sensor-colour.ipynb").unlink()
    shutil.copy(victim, student / "99-extra.ipynb")
    before = {p.name: p.read_bytes() for p in student.iterdir()}
    stale, orphans, n = out_of_sync(SOURCES, student)
    assert stale == ["03-projection.ipynb", "05-sensor-colour.ipynb"] and orphans == ["99-extra.ipynb"]
    assert {p.name: p.read_bytes() for p in student.iterdir()} == before  # nothing written
