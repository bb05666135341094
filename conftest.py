"""Repository-wide pytest hooks: what each test needs, skips that must not pass silently, timings.

It sits at the root (not in tests/) so that it also sees the items nbval collects
from notebooks/ and the doctests of camcourse/.

* **Markers from what a test uses.** The markers registered in pyproject
  (``cv2``, ``browser``, ``data``, ``slow``, ``notebooks``, ``sandbox``) are also
  applied here wherever a fixture or the kind of item says so, so that nobody has
  to remember them: a test using ``data_dir`` is ``data``, an nbval cell is
  ``notebooks``, a test reaching the grader's sandbox fixture is ``sandbox``, one
  using the ``chromium`` fixture is ``browser``.
* **No silent skip in CI.** ``$CAMCOURSE_REQUIRE`` (set by ``.ci/run``) lists the
  components that must work there. A skipped test that needs one of them is turned
  into a failure naming the component: a missing Chromium or a sandbox that cannot
  start then breaks CI instead of shrinking it. A component is read from the
  test's markers and, as a safety net for tests nobody marked, from the skip reason
  (``importorskip("cv2")`` says it could not import cv2). Without the variable (a
  developer's machine) skips stay skips, each with its reason (``-rs``).
* **A summary per marker** at the end: how many tests carry each marker and how many
  of them passed, failed or skipped; and each lecture notebook's run time and size.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent

# pytester: tests/test_skip_policy.py runs these hooks in throw-away sessions.
pytest_plugins = ["pytester"]

# The grading kernel's files run only inside the sandbox, beside the student-side stub
# (tests/test_api.py compiles them); importing them here for doctests would fail.
collect_ignore_glob = ["camcourse/grading/_kernel/*"]

COMPONENTS = ("cv2", "browser", "data", "slow", "notebooks", "sandbox")
# The subset `make test-fast` (and --fast) leaves out: long runs and anything outside the venv
# but OpenCV and the sandbox, which are quick and present wherever the test lock is installed.
NOT_FAST = ("slow", "browser", "notebooks", "data")

# Fixture -> marker. "file::name" restricts a fixture name to the test file defining it
# (test_sandbox.py's `mode` is the started sandbox; elsewhere `mode` may mean anything).
FIXTURE_MARKERS = {
    "data_dir": "data",
    "chromium": "browser",
    "bwrap": "sandbox",
    "test_sandbox.py::mode": "sandbox",
}

# Skip reasons that give the component away even on a test that carries no marker.
REASON_COMPONENTS = [
    (re.compile(r"could not import '(cv2|cv2\.\w+)'"), "cv2"),
    (re.compile(r"playwright|chromium", re.I), "browser"),
    (re.compile(r"bwrap|bubblewrap", re.I), "sandbox"),
    # The real photographs: tests that look for them without the data_dir fixture.
    (re.compile(r"CAMCOURSE_DATA|shared/data"), "data"),
]

_notebook_times: dict[str, float] = {}
# marker (or "unmarked") -> outcome -> node ids; filled as reports arrive.
_by_marker: dict[str, dict[str, set[str]]] = {}
_collect_skips: list[tuple[str, str]] = []


def required_components(config=None) -> set[str]:
    """The components ``$CAMCOURSE_REQUIRE`` names (space- or comma-separated); unknown ones are an error."""
    names = set(re.split(r"[\s,]+", os.environ.get("CAMCOURSE_REQUIRE", "").strip())) - {""}
    unknown = names - set(COMPONENTS)
    if unknown:
        raise pytest.UsageError(
            f"CAMCOURSE_REQUIRE names unknown components {sorted(unknown)}; known: {' '.join(COMPONENTS)}"
        )
    return names


def pytest_addoption(parser):
    parser.addoption(
        "--fast",
        action="store_true",
        default=False,
        help="the fast unit subset: deselect tests marked " + ", ".join(NOT_FAST),
    )


def pytest_configure(config):
    required_components(config)  # a typo in CAMCOURSE_REQUIRE stops the run at once


def _markers_from_fixtures(item) -> set[str]:
    names = set(getattr(item, "fixturenames", ()))
    filename = Path(str(getattr(item, "path", ""))).name
    out = set()
    for key, marker in FIXTURE_MARKERS.items():
        where, _, name = key.rpartition("::")
        if name in names and (not where or where == filename):
            out.add(marker)
    return out


def _is_notebook_item(item) -> bool:
    return str(getattr(item, "path", "")).endswith(".ipynb")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(session, config, items):
    # tryfirst: the markers must be on the items before `-m` deselects by them.
    for item in items:
        present = {m.name for m in item.iter_markers()}
        extra = _markers_from_fixtures(item)
        if _is_notebook_item(item):
            extra.add("notebooks")
        for marker in sorted(extra - present):
            item.add_marker(marker)
    if config.getoption("fast"):
        keep, drop = [], []
        for item in items:
            (drop if any(item.get_closest_marker(m) for m in NOT_FAST) else keep).append(item)
        if drop:
            config.hook.pytest_deselected(items=drop)
            items[:] = keep


def _skip_reason(report) -> str:
    longrepr = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:
        return str(longrepr[2]).removeprefix("Skipped: ")
    return str(longrepr)


def components_of_skip(markers, reason: str) -> set[str]:
    """The components whose absence made a test skip.

    When the skip reason names a component, that is the one missing: a test marked both
    ``cv2`` and ``data`` that skipped because the photographs are absent did not lack
    OpenCV. A reason that names none (an unexpected skip) blames every marker the test has.
    """
    named = {component for pattern, component in REASON_COMPONENTS if pattern.search(reason)}
    return named or (set(markers) & set(COMPONENTS))


def _fail_skip(report, required: set[str], reason: str) -> None:
    report.outcome = "failed"
    report.longrepr = (
        f"required component(s) {', '.join(sorted(required))} skipped "
        f"(CAMCOURSE_REQUIRE={os.environ.get('CAMCOURSE_REQUIRE', '')!r}): {reason}\n"
        "CI must run these tests: install what the reason names, or unset "
        "CAMCOURSE_REQUIRE on a machine that does not have it."
    )


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    markers = {m.name for m in item.iter_markers()} & set(COMPONENTS)
    if report.skipped and not hasattr(report, "wasxfail"):
        reason = _skip_reason(report)
        needed = components_of_skip(markers, reason)
        markers |= needed
        required = needed & required_components()
        if required:
            _fail_skip(report, required, reason)
    # One outcome per test: the first phase that did not pass, else the call's pass.
    if report.when == "call" or not report.passed:
        label = report.outcome
        if hasattr(report, "wasxfail"):
            label = "xfailed" if report.skipped else "xpassed"
        for name in markers or {"unmarked"}:
            per = _by_marker.setdefault(name, {})
            if any(item.nodeid in ids for ids in per.values()):
                continue
            per.setdefault(label, set()).add(item.nodeid)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    # A module-level importorskip skips a whole file before any test exists to carry a
    # marker: judge it by its reason alone.
    outcome = yield
    report = outcome.get_result()
    if report.skipped:
        reason = _skip_reason(report)
        _collect_skips.append((report.nodeid, reason))
        required = components_of_skip((), reason) & required_components()
        if required:
            _fail_skip(report, required, reason)


def pytest_runtest_logreport(report):
    # Setup of a notebook's first cell includes starting its kernel: count every phase.
    path = report.nodeid.split("::", 1)[0]
    if path.endswith(".ipynb"):
        name = Path(path).name
        _notebook_times[name] = _notebook_times.get(name, 0.0) + report.duration


def pytest_terminal_summary(terminalreporter):
    if _by_marker:
        required = required_components()
        terminalreporter.section("tests per marker")
        outcomes = ("passed", "failed", "skipped", "xfailed", "xpassed")
        terminalreporter.write_line(
            f"{'marker':12s} {'tests':>6s} " + " ".join(f"{o:>8s}" for o in outcomes) + "  in CI"
        )
        for name in [*COMPONENTS, "unmarked"]:
            per = _by_marker.get(name, {})
            total = sum(len(ids) for ids in per.values())
            if not total and name == "unmarked":
                continue
            ci = "required" if name in required else ("-" if name == "unmarked" else "may skip")
            terminalreporter.write_line(
                f"{name:12s} {total:6d} " + " ".join(f"{len(per.get(o, ())):8d}" for o in outcomes) + f"  {ci}"
            )
        if required and "data" not in required:
            terminalreporter.write_line(
                "data is not required: the real photographs (../shared/data) are "
                "not part of the repository, so CI has none and those tests skip."
            )
    for nodeid, reason in _collect_skips:
        terminalreporter.write_line(f"whole file skipped at collection: {nodeid}: {reason}")
    if _notebook_times:
        terminalreporter.section("notebook run times (nbval)")
        for name, seconds in sorted(_notebook_times.items()):
            path = REPO / "notebooks" / name
            size = path.stat().st_size if path.exists() else 0
            terminalreporter.write_line(f"{name:40s} {seconds:6.1f} s  {size / 1e6:5.2f} MB")
        terminalreporter.write_line(f"{'total':40s} {sum(_notebook_times.values()):6.1f} s")
