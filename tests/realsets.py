"""The real calibration sets of ``../shared/data`` and the stresses of issue 11.

Course machinery, not a part of the notes: shared by tests/test_detector_real.py and
benchmarks/bench_features.py, so that both judge the detector on the same photographs
and the same stressed copies. OpenCV (test-only) is imported where it is used, so that
collecting this module needs only numpy.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

# name: (folder under the data directory, file pattern, inner corners (cols, rows))
SETS = {
    "bouguet": ("bouguet_calib_example", "*.tif", (12, 13)),
    "stereo": ("opencv_stereo", "*.jpg", (9, 6)),
    "learning": ("learning_opencv_calibration", "*.jpg", (12, 12)),
}
# cornerSubPix's stop: cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30 iterations, 1e-3 px
CRIT = (3, 30, 1e-3)


def files(data, name):
    """The photographs of set ``name`` under the data directory ``data``, sorted (none if absent)."""
    folder, pattern, _ = SETS[name]
    return sorted((Path(data) / folder).glob(pattern))


def stress(u8, kind):
    """The stresses of issue 11, made from a real 8-bit photograph (``kind="none"``: unchanged)."""
    import cv2

    x = u8.astype(float) / 255
    H, W = x.shape
    yy, xx = np.mgrid[0:H, 0:W]
    if kind == "upscale4":
        return cv2.resize(u8, (4 * W, 4 * H), interpolation=cv2.INTER_CUBIC)
    if kind == "jpeg10":
        return cv2.imdecode(cv2.imencode(".jpg", u8, [cv2.IMWRITE_JPEG_QUALITY, 10])[1], cv2.IMREAD_GRAYSCALE)
    if kind == "blur3":
        return cv2.GaussianBlur(u8, (0, 0), 3)
    if kind == "spot":
        x = x + 0.6 * np.exp(-((xx - 0.45 * W) ** 2 + (yy - 0.45 * H) ** 2) / (2 * (0.1 * W) ** 2))
    elif kind == "gradient":
        x = x * (0.25 + 0.75 * xx / W)
    elif kind == "gamma":
        x = x**0.5
    elif kind != "none":
        raise ValueError(f"kind must be 'none' or one of the stresses, got {kind!r}")
    return np.round(np.clip(x, 0, 1) * 255).astype(np.uint8)
