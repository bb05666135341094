"""The checkerboard detector on real photographs (``../shared/data``) and stressed copies of them.

Reference: OpenCV's two detectors (``findChessboardCorners`` and
``findChessboardCornersSB``, each refined with ``cornerSubPix``), a test-only
dependency. Every test here skips cleanly when the photographs are absent (CI);
tests/test_features.py covers the same behaviour on rendered boards.
"""

from __future__ import annotations

from functools import cache

import cv2  # test-only cross-check
import numpy as np
import pytest
from realsets import CRIT, SETS, stress
from realsets import files as set_files

from camcourse.calibration import calibrate_views
from camcourse.features import find_checkerboard_corners
from camcourse.targets import checkerboard
from conftest import shared_data_dir

DATA = shared_data_dir()
# Every test here reads the photographs (data_dir), compares with OpenCV and takes seconds.
pytestmark = [pytest.mark.cv2, pytest.mark.data, pytest.mark.slow]


def files(name):
    return set_files(DATA, name)


@pytest.fixture
def real(data_dir, request):
    return request.param


@cache
def photo(path, kind="none"):
    return stress(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), kind)


@cache
def opencv(path, inner, kind="none"):
    """``(classic, sb)``: each OpenCV detector's corners after cornerSubPix, or None."""
    u8 = photo(path, kind)
    out = []
    for fn in (cv2.findChessboardCorners, cv2.findChessboardCornersSB):
        ok, c = fn(u8, inner)
        out.append(cv2.cornerSubPix(u8, c, (5, 5), (-1, -1), CRIT).reshape(-1, 2) if ok else None)
    return tuple(out)


@cache
def ours(path, inner, kind="none"):
    try:
        return find_checkerboard_corners(photo(path, kind), inner)
    except ValueError as e:
        return str(e)


def symmetries(xi, inner):
    """The orderings of the same corners a board's symmetry allows (square boards: four)."""
    cols, rows = inner
    X = xi.reshape(rows, cols, 2)
    out = [X, X[::-1, ::-1]]
    if cols == rows:
        T = X.transpose(1, 0, 2)
        out += [T[::-1], T[:, ::-1]]
    return [o.reshape(-1, 2) for o in out]


def trusted(ref, inner):
    """Which of an OpenCV detector's corners agree (within 1 px) with cv2.findHomography of their neighbours.

    OpenCV's classic detector returns some corners several pixels off (Bouguet's
    photographs); such a corner is no reference.
    """
    cols, rows = inner
    R = ref.reshape(rows, cols, 2)
    ok = np.zeros((rows, cols), bool)
    for r in range(rows):
        for c in range(cols):
            r0, c0 = min(max(r - 1, 0), rows - 3), min(max(c - 1, 0), cols - 3)
            rr, cc = np.mgrid[r0 : r0 + 3, c0 : c0 + 3]
            nb = (rr != r) | (cc != c)
            src = np.stack([cc[nb], rr[nb]], -1).astype(np.float32)
            H, _ = cv2.findHomography(src, R[rr[nb], cc[nb]].astype(np.float32), 0)
            p = cv2.perspectiveTransform(np.array([[[c, r]]], np.float32), H)[0, 0]
            ok[r, c] = np.linalg.norm(p - R[r, c]) < 1.0
    return ok.ravel()


def check_no_wrong_corner(xi, refs, inner, size=640, slack=1.0):
    """Every corner within 1 px (or 3 % of its spacing on very oblique views, or a thousandth of
    the picture's larger ``size`` on big photographs, where cornerSubPix's 5 x 5 window is
    small) of an OpenCV detector's corner.

    OpenCV's own detectors disagree with each other on some photographs (the classic
    one by several pixels on Bouguet's), so a corner passes if it agrees with either,
    and a reference corner its own neighbours do not confirm (:func:`trusted`) is skipped.
    """
    cols, rows = inner
    X = xi.reshape(rows, cols, 2)
    sp = np.minimum(
        np.linalg.norm(np.gradient(X, axis=0), axis=-1), np.linalg.norm(np.gradient(X, axis=1), axis=-1)
    ).ravel()
    tol = slack * np.maximum(max(1.0, size / 1000), 0.03 * sp)
    best = np.full(len(xi), np.inf)
    judged = np.zeros(len(xi), bool)
    for ref in refs:
        if ref is None:
            continue
        for R in symmetries(ref, inner):
            d = np.linalg.norm(xi - R, axis=1)
            if np.median(d) < 2:  # the same labelling
                good = trusted(R, inner) | (d <= tol)
                best = np.minimum(best, np.where(good, d, np.inf))
                judged |= good
    assert judged.mean() > 0.9, "OpenCV's corners label the board differently"
    best = best[judged]
    assert np.all(best <= tol[judged]), f"corners off OpenCV's by {np.sort(best)[-3:]} px"


@pytest.mark.parametrize("name", list(SETS))
def test_every_board_opencv_finds_is_found_with_no_wrong_corner(data_dir, name):
    inner = SETS[name][2]
    missed = []
    for path in files(name):
        classic, sb = opencv(path, inner)
        xi = ours(path, inner)
        if isinstance(xi, str):
            if classic is not None or sb is not None:
                missed.append(f"{path.name}: {xi[:200]}")
            continue
        assert xi.shape == (inner[0] * inner[1], 2)
        check_no_wrong_corner(xi, (classic, sb), inner, max(photo(path).shape))
    assert not missed, "\n".join(missed)


def test_order_is_that_of_opencvs_classic_detector(data_dir):
    # 9 x 6: the colours fix the order, and the classic detector's is ours index by index;
    # findChessboardCornersSB returns the 180-degree reverse.
    inner = SETS["stereo"][2]
    compared = 0
    for path in files("stereo"):
        classic, sb = opencv(path, inner)
        xi = ours(path, inner)
        if classic is not None and not isinstance(xi, str):
            assert np.median(np.linalg.norm(xi - classic, axis=1)) < 0.5, path.name
            compared += 1
        if sb is not None and not isinstance(xi, str):
            assert np.median(np.linalg.norm(xi - sb[::-1], axis=1)) < 0.5, path.name
    assert compared >= 20


STRESSES = ["upscale4", "spot", "gradient", "gamma", "jpeg10", "blur3"]


@pytest.mark.parametrize("kind", STRESSES)
@pytest.mark.parametrize("name", ["bouguet", "stereo"])
def test_stressed_photographs(data_dir, name, kind):
    inner = SETS[name][2]
    paths = files(name)[::4] if kind == "upscale4" else files(name)[::2]
    missed, found = [], 0
    for path in paths:
        classic, sb = opencv(path, inner, kind)
        xi = ours(path, inner, kind)
        if isinstance(xi, str):
            if classic is not None or sb is not None:
                missed.append(f"{path.name}: {xi[:200]}")
            continue
        found += 1
        # The unstressed photograph's corners are the reference (scaled for the upscaled copy).
        ref = opencv(path, inner)
        scale = 4.0 if kind == "upscale4" else 1.0
        refs = [None if r is None else (r + 0.5) * scale - 0.5 for r in ref]
        # JPEG blocks move a corner by up to a pixel or so, and a blur of 3 px drags the border
        # corners of Bouguet's most oblique views (cells 6-8 px high) by up to about 2.2 px; a
        # wrong corner (the measure: OpenCV's classic detector on Bouguet) is off by 4-13.
        check_no_wrong_corner(
            xi, refs, inner, max(photo(path, kind).shape), {"jpeg10": 2.0, "blur3": 3.0}.get(kind, 1.0)
        )
        assert np.isfinite(xi).all()
    assert not missed, "\n".join(missed)


@pytest.mark.parametrize(
    "photo_name, kind, finder", [("Image18.tif", "jpeg10", "classic"), ("Image7.tif", "blur3", "sb")]
)
def test_stressed_bouguet_photographs_opencv_finds(data_dir, photo_name, kind, finder):
    # Outside the halves the stress test samples: Image18 at JPEG quality 10 loses a cluster
    # of 13 candidates to the blocks; its holes are filled from the best-surrounded inward.
    # Image7 under blur 3: the outermost corner of its last row ends 0.16 of the spacing from
    # its 5 x 5 block's prediction, 0.10 from the 7 x 7 block's (the outer ring's second opinion).
    inner = SETS["bouguet"][2]
    path = next(p for p in files("bouguet") if p.name == photo_name)
    classic, sb = opencv(path, inner, kind)
    assert (classic if finder == "classic" else sb) is not None  # the premise: OpenCV finds it
    xi = ours(path, inner, kind)
    assert not isinstance(xi, str), xi
    check_no_wrong_corner(
        xi, opencv(path, inner), inner, max(photo(path, kind).shape), {"jpeg10": 2.0, "blur3": 3.0}[kind]
    )


@pytest.mark.parametrize("name", ["bouguet", "stereo"])
def test_calibration_rms_no_higher_than_opencvs(data_dir, name):
    inner = SETS[name][2]
    W = checkerboard(inner, 1.0)
    mine, theirs = [], []
    for path in files(name):
        classic, sb = opencv(path, inner)
        xi = ours(path, inner)
        ref = sb[::-1] if sb is not None else classic
        if isinstance(xi, str) or ref is None:
            continue
        if name == "bouguet" and sb is None:
            continue  # the classic detector's Bouguet corners are several px off
        mine.append(xi)
        theirs.append(ref)
    assert len(mine) >= 10
    res = calibrate_views(W, np.array(mine))
    size = photo(files(name)[0]).shape[::-1]
    obj = [W.astype(np.float32)] * len(theirs)
    rms_cv, *_ = cv2.calibrateCamera(
        obj,
        [t.astype(np.float32) for t in theirs],
        size,
        None,
        None,
        flags=cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    )
    assert res.rms <= rms_cv * 1.001, (res.rms, rms_cv)
