"""Shared test configuration: where the real calibration data lives, Chromium, what is not a test.

The fixtures ``data_dir`` and ``chromium`` skip, saying why, when what they stand for is
missing; the root conftest.py marks every test using them (``data``, ``browser``), and in
CI a skip of a required component is a failure (see its docstring).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path:
    """The real calibration photographs (``../shared/data``), or ``$CAMCOURSE_DATA``."""
    return Path(os.environ.get("CAMCOURSE_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture
def data_dir():
    path = shared_data_dir()
    if not path.is_dir():
        pytest.skip(f"real calibration data not found at {path} (set CAMCOURSE_DATA)")
    return path


@pytest.fixture(scope="session")
def chromium() -> str:
    """The Chromium executable for Playwright; skips (marked ``browser``) when Chromium is missing.

    Playwright itself is in the test lock, so a missing Playwright is a broken install and
    fails instead of skipping.
    """
    import playwright.sync_api  # noqa: F401

    path = shutil.which("chromium") or "/usr/bin/chromium"
    if not Path(path).exists():
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return path


# Adversarial grading submissions are data for test_grading.py, never tests themselves.
collect_ignore_glob = ["submissions/*", "submissions/**/*"]


@pytest.fixture(autouse=True)
def _restore_numpy_print_options():
    # colour_demosaicing (a test-only cross-check) switches numpy to legacy printing
    # when first imported; keep that from leaking into later doctests and figures.
    import numpy as np

    saved = np.get_printoptions()
    yield
    np.set_printoptions(**saved)
