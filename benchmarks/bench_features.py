"""Checkerboard detection on real photographs, stressed copies and a 12 MP picture, side by side with OpenCV.

Run standalone: ``.venv/bin/python benchmarks/bench_features.py [--quick]``. Prints, for every
set of ``../shared/data`` (or ``$CAMCOURSE_DATA``) and every stress of issue 11, how many
boards camcourse, OpenCV's ``findChessboardCorners`` and ``findChessboardCornersSB`` find
and their median times; then the median time on OpenCV's 640 x 480 samples (target:
within 8 x the classic detector), the time on a 4000 x 3000 picture (target: no slower
than findChessboardCornersSB), the calibration rms per set (camcourse's corners through
``calibrate_views`` against ``cv2.calibrateCamera`` on cornerSubPix corners, radial k1, k2)
and the accuracy of the two refinements on rendered photographs with known truth.
Without the photographs only the rendered cases run.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from camcourse.calibration import calibrate_views
from camcourse.features import find_checkerboard_corners
from camcourse.imaging import look_at, render_checkerboard
from camcourse.targets import checkerboard

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from realsets import CRIT, SETS, files, stress  # noqa: E402  (shared with tests/test_detector_real.py)

try:  # the peer; test-only dependency
    import cv2
except ImportError:  # pragma: no cover
    cv2 = None

DATA = Path(os.environ.get("CAMCOURSE_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
if not DATA.is_dir() and Path("/work/shared/data").is_dir():
    DATA = Path("/work/shared/data")
TITLES = {
    "bouguet": "Bouguet 640x480 12x13",
    "stereo": "OpenCV left/right 640x480 9x6",
    "learning": "Learning OpenCV 1600x1200 12x12",
}
STRESSES = ["upscale4", "spot", "gradient", "gamma", "jpeg10", "blur3"]


def timed(fn, *args):
    t0 = time.perf_counter()
    try:
        out = fn(*args)
    except ValueError:
        out = None
    return out, time.perf_counter() - t0


def ours(u8, inner):
    return find_checkerboard_corners(u8, inner)


def classic(u8, inner):
    ok, c = cv2.findChessboardCorners(u8, inner)
    return cv2.cornerSubPix(u8, c, (5, 5), (-1, -1), CRIT).reshape(-1, 2) if ok else None


def sb(u8, inner):
    ok, c = cv2.findChessboardCornersSB(u8, inner)
    return cv2.cornerSubPix(u8, c, (5, 5), (-1, -1), CRIT).reshape(-1, 2)[::-1] if ok else None


def found_table(quick):
    print(
        f"{'set':<34} {'condition':<9} {'boards':>6} {'camcourse':>10} {'classic':>8} {'SB':>5} "
        f"{'t ours':>8} {'t classic':>9} {'t SB':>7}"
    )
    rms_rows = []
    for name, title in TITLES.items():
        inner = SETS[name][2]
        paths = files(DATA, name)
        if not paths:
            continue
        for kind in ["none"] + STRESSES:
            if kind != "none" and "Learning" in title:
                continue  # 1600 x 1200 already; the issue stresses the 640 x 480 sets
            use = paths[::2] if quick else paths
            counts, times, views = np.zeros(3, int), [[], [], []], []
            for p in use:
                u8 = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
                u8 = stress(u8, kind) if kind != "none" else u8
                res = [timed(f, u8, inner) for f in (ours, classic, sb)]
                for k, (out, t) in enumerate(res):
                    counts[k] += out is not None
                    times[k].append(t)
                if kind == "none":
                    views.append((res[0][0], res[2][0] if res[2][0] is not None else res[1][0], u8.shape))
            med = [np.median(t) * 1e3 for t in times]
            print(
                f"{title:<34} {kind:<9} {len(use):>6} {counts[0]:>10} {counts[1]:>8} {counts[2]:>5} "
                f"{med[0]:>6.0f}ms {med[1]:>7.0f}ms {med[2]:>5.0f}ms",
                flush=True,
            )
            if kind == "none":
                rms_rows.append((title, inner, views))
    return rms_rows


def rms_table(rms_rows):
    print(f"\n{'calibration rms (radial k1, k2)':<34} {'views':>6} {'camcourse':>10} {'OpenCV':>8}")
    for title, inner, views in rms_rows:
        both = [(a, b) for a, b, _ in views if a is not None and b is not None]
        if len(both) < 3:
            continue
        W = checkerboard(inner, 1.0)
        res = calibrate_views(W, np.array([a for a, _ in both]))
        size = views[0][2][::-1]
        rms_cv = cv2.calibrateCamera(
            [W.astype(np.float32)] * len(both),
            [b.astype(np.float32) for _, b in both],
            size,
            None,
            None,
            flags=cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
        )[0]
        print(f"{title:<34} {len(both):>6} {res.rms:>10.4f} {rms_cv:>8.4f}")


def speed():
    photo = DATA / "opencv_stereo" / "left01.jpg"
    paths = sorted((DATA / "opencv_stereo").glob("*.jpg"))
    if paths:
        t = np.array(
            [
                [min(timed(f, cv2.imread(str(p), 0), (9, 6))[1] for _ in range(5)) for f in (ours, classic, sb)]
                for p in paths
            ]
        )
        med = np.median(t, axis=0) * 1e3
        print(
            f"\n640x480 OpenCV samples, median of best-of-5: camcourse {med[0]:.0f} ms, classic "
            f"{med[1]:.1f} ms, SB {med[2]:.0f} ms; camcourse / classic = {med[0] / med[1]:.1f} "
            f"(target <= 8)"
        )
    if photo.is_file():
        u8 = cv2.resize(cv2.imread(str(photo), 0), (4000, 3000), interpolation=cv2.INTER_CUBIC)
    else:
        W = checkerboard((9, 6), 1.0)
        cam = look_at(W.mean(0) + [2.0, -1.0, -12.0], W.mean(0), pi=(2000.0, 1500.0), s=(3500.0, 3500.0))
        u8 = np.round(render_checkerboard(cam, (9, 6), 1.0, (4000, 3000)) * 255).astype(np.uint8)
    t = [min(timed(f, u8, (9, 6))[1] for _ in range(2)) for f in (ours, sb)]
    print(
        f"4000x3000: camcourse {t[0]:.2f} s, findChessboardCornersSB {t[1]:.2f} s, ratio {t[0] / t[1]:.2f} "
        f"(target <= 1)"
    )


def refinement_accuracy():
    """Saddle against lines refinement on rendered photographs with known truth (noise-free and noisy)."""
    rng = np.random.default_rng(0)
    W = checkerboard((9, 6), 1.0)
    errs = {"saddle": [], "lines": [], "cornerSubPix": []}
    for v in range(8):
        eye = W.mean(0) + np.array([rng.uniform(-4, 4), rng.uniform(-3, 3), -rng.uniform(10, 14)])
        cam = look_at(
            eye, W.mean(0) + rng.uniform(-1, 1, 3) * [1, 1, 0], pi=(320.0, 240.0), s=(600.0, 600.0), k=(-0.2, 0.05)
        )
        img = render_checkerboard(cam, (9, 6), 1.0)
        truth = cam.project(W)
        for noise in (0.0, 0.02):
            noisy = np.clip(img + rng.normal(0, noise, img.shape), 0, 1)
            for method in ("saddle", "lines"):
                try:
                    xi = find_checkerboard_corners(noisy, (9, 6), refine=method)
                    errs[method].append(np.linalg.norm(xi - truth, axis=1))
                except ValueError:
                    pass
            if cv2 is not None:
                u8 = np.round(noisy * 255).astype(np.uint8)
                c = classic(u8, (9, 6))
                if c is not None:
                    errs["cornerSubPix"].append(np.linalg.norm(c - truth, axis=1))
    print("\nrefinement accuracy on 16 rendered views (noise 0 and 0.02), error against the truth:")
    for k, e in errs.items():
        if e:
            e = np.concatenate(e)
            print(
                f"  {k:<13} views {len(errs[k]):>2}  median {np.median(e):.4f} px  p95 {np.percentile(e, 95):.4f} px"
                f"  max {e.max():.4f} px"
            )


def main():
    quick = "--quick" in sys.argv
    if cv2 is None:
        print("OpenCV (opencv-python-headless, test extra) is needed for the comparison")
        return
    if DATA.is_dir():
        rms_table(found_table(quick))
    speed()
    refinement_accuracy()


if __name__ == "__main__":
    main()
