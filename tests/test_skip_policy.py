"""The repository's pytest hooks (./conftest.py), run in throw-away sessions with pytester.

What they promise: markers follow from the fixtures a test uses; ``--fast`` leaves out
the long and outside-the-venv tests; with ``$CAMCOURSE_REQUIRE`` set (CI), a skip of a
test that needs a required component fails and names it, while other skips stay skips
with their reason; the summary counts tests per marker. Each case below runs the real
conftest.py in a fresh pytest process, so a change that breaks the rule fails here.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT_CONFTEST = Path(__file__).resolve().parents[1] / "conftest.py"

MARKERS_INI = """
[pytest]
addopts = -p no:cacheprovider --strict-markers -rfEs
markers =
    cv2: OpenCV
    browser: Chromium
    data: real photographs
    slow: long
    notebooks: nbval
    sandbox: bubblewrap
"""

TESTS = """
import pytest

@pytest.fixture
def data_dir():
    pytest.skip("real calibration data not found at /nowhere")

@pytest.fixture
def chromium():
    pytest.skip("chromium is not installed (apt-get install chromium)")

@pytest.mark.cv2
def test_needs_opencv():
    pytest.skip("OpenCV is not importable here")

def test_unmarked_importorskip_cv2():
    pytest.skip("could not import 'cv2': No module named 'cv2'")

def test_photos(data_dir):
    assert data_dir

def test_page(chromium):
    assert chromium

@pytest.mark.slow
def test_long():
    assert True

def test_plain():
    assert 1 + 1 == 2

def test_skips_for_another_reason():
    pytest.skip("only on Windows")

def test_looks_for_the_photos_itself():
    pytest.skip("Zhang's data not found in /x/shared/data/zhang (set CAMCOURSE_DATA)")

@pytest.mark.cv2
@pytest.mark.xfail(reason="known gap", strict=True)
def test_known_gap():
    raise AssertionError
"""


@pytest.fixture
def session(pytester, monkeypatch):
    pytester.makeconftest(ROOT_CONFTEST.read_text())
    pytester.makeini(MARKERS_INI)
    pytester.makepyfile(test_sample=TESTS)
    monkeypatch.delenv("CAMCOURSE_REQUIRE", raising=False)
    # Only the plugins under test: the inner sessions start in a second, not in twenty.
    monkeypatch.setenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", "1")

    def run(*args, require=None):
        if require is not None:
            monkeypatch.setenv("CAMCOURSE_REQUIRE", require)
        return pytester.runpytest_subprocess(*args)

    return run


def test_without_requirements_skips_stay_skips_with_reasons(session):
    result = session()
    result.assert_outcomes(passed=2, skipped=6, xfailed=1)
    result.stdout.fnmatch_lines(["*SKIPPED*OpenCV is not importable here*", "*SKIPPED*chromium is not installed*"])
    assert result.ret == 0


def test_a_required_component_that_skipped_fails_and_is_named(session):
    result = session(require="cv2 browser notebooks sandbox")
    # cv2 (marked and unmarked-but-named) and browser (via its fixture) fail; data and the
    # unrelated skip stay skips; the strict xfail is not a skip.
    result.assert_outcomes(passed=2, skipped=3, failed=2, errors=1, xfailed=1)
    # (errors, a skip in a fixture, are listed before failures)
    result.stdout.fnmatch_lines(
        [
            "*required component(s) browser skipped*chromium is not installed*",
            "*required component(s) cv2 skipped*OpenCV is not importable here*",
            "*required component(s) cv2 skipped*could not import 'cv2'*",
            "*data is not required*",
        ]
    )
    result.stdout.no_fnmatch_line("*required component(s) data*")
    assert result.ret != 0


def test_only_the_required_ones_fail(session):
    result = session(require="data")
    result.assert_outcomes(passed=2, skipped=4, failed=1, errors=1, xfailed=1)
    result.stdout.fnmatch_lines(
        ["*required component(s) data skipped*/nowhere*", "*required component(s) data skipped*Zhang*"]
    )


def test_a_typo_in_the_requirement_stops_the_run(session):
    result = session(require="cv2 brwoser")
    assert result.ret != 0
    result.stderr.fnmatch_lines(["*CAMCOURSE_REQUIRE names unknown components*'brwoser'*"])


def test_fixtures_apply_markers_so_deselection_sees_them(session):
    result = session("-m", "not data and not browser", "-q")
    # test_photos and test_page carry no decorator: only their fixtures mark them.
    result.assert_outcomes(passed=2, skipped=4, xfailed=1)
    result.stdout.fnmatch_lines(["*2 deselected*"])


def test_fast_leaves_out_the_slow_and_outside_ones(session):
    result = session("--fast")
    result.assert_outcomes(passed=1, skipped=4, xfailed=1)
    result.stdout.fnmatch_lines(["*3 deselected*"])


def test_summary_counts_tests_per_marker(session):
    result = session(require="sandbox")
    result.stdout.re_match_lines(
        [
            r"marker\s+tests\s+passed\s+failed\s+skipped\s+xfailed",
            r"cv2\s+3\s+0\s+0\s+2\s+1\s+0\s+may skip",
            r"browser\s+1\s+0\s+0\s+1\s+0\s+0\s+may skip",
            r"data\s+2\s+0\s+0\s+2\s+0\s+0\s+may skip",
            r"slow\s+1\s+1\s+0\s+0\s+0\s+0\s+may skip",
            r"sandbox\s+0\s+0\s+0\s+0\s+0\s+0\s+required",
            r"unmarked\s+2\s+1\s+0\s+1\s+0\s+0",
        ]
    )


def test_a_whole_file_skipped_at_collection_fails_when_its_component_is_required(session, pytester):
    pytester.makepyfile(
        test_module_skip="""
import pytest
pytest.importorskip("playwright_not_installed_here")

def test_never_collected():
    assert False
"""
    )
    result = session("test_module_skip.py", require="browser")
    assert result.ret != 0
    result.stdout.fnmatch_lines(["*required component(s) browser skipped*playwright_not_installed_here*"])
    relaxed = session("test_module_skip.py", require="cv2")
    relaxed.stdout.fnmatch_lines(["*whole file skipped at collection*playwright_not_installed_here*"])
    assert relaxed.ret == 5  # nothing ran, nothing failed


def test_a_skip_for_absent_photographs_is_not_blamed_on_opencv(session, pytester):
    # A cross-check against OpenCV on the real photographs carries both markers; where the
    # photographs are absent (CI has no ../shared) it skipped for the data, not for OpenCV.
    pytester.makepyfile(
        test_both="""
import pytest

@pytest.mark.cv2
@pytest.mark.data
def test_against_opencv_on_photos():
    pytest.skip("real calibration data not found at /nowhere/shared/data (set CAMCOURSE_DATA)")

@pytest.mark.cv2
@pytest.mark.data
def test_against_opencv_without_opencv():
    pytest.skip("could not import 'cv2': No module named 'cv2'")
"""
    )
    result = session("test_both.py", require="cv2 browser notebooks sandbox")
    result.assert_outcomes(skipped=1, failed=1)
    result.stdout.fnmatch_lines(["*required component(s) cv2 skipped*could not import 'cv2'*"])
    result.stdout.no_fnmatch_line("*required component(s) cv2 skipped*calibration data not found*")
    strict = session("test_both.py", require="data")
    strict.assert_outcomes(skipped=1, failed=1)
    strict.stdout.fnmatch_lines(["*required component(s) data skipped*calibration data not found*"])
