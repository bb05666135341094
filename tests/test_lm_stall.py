"""A stop of Levenberg-Marquardt on the constraint s > 0 is not convergence (issue 12, notebook 06).

The stalled camera is checked independently: its residual is far above the
noise and the residual is far from orthogonal to the Jacobian's columns
(computed here from ``projection_jacobian``), so it is not a stationary point.
"""

import numpy as np
import pytest

from camcourse import calibration, imaging, targets


@pytest.fixture(scope="module")
def scene():
    W = targets.two_plane_target((9, 6), square=1.0)
    truth = imaging.look_at([13.0, -3.5, -13.0], [4.0, 2.5, -4.0], pi=(320.0, 240.0), s=(620.0, 610.0), k=(-0.25, 0.08))
    xi = truth.project(W) + np.random.default_rng(1).normal(0.0, 0.5, (len(W), 2))
    return W, xi


def _largest_cosine(cam, W, xi):
    J = calibration.projection_jacobian(cam, W).reshape(-1, 12)
    e = (cam.project(W) - xi).ravel()
    return np.max(np.abs(J.T @ e) / (np.linalg.norm(J, axis=0) * np.linalg.norm(e)))


def test_upside_down_start_stalls_and_says_so(scene):
    W, xi = scene
    lin = calibration.linear_calibration(W, xi)
    start = imaging.look_at([14.0, -3.0, -3.0], [4.0, 2.5, -4.0], up=(0.0, 1.0, 0.0), pi=lin.pi, s=lin.s)
    bad = calibration.calibrate(W, xi, initial=start, max_iterations=300, strict=False)
    assert bad.rms > 100 and bad.camera.s.min() < 1e-3 * bad.camera.s.max()
    assert _largest_cosine(bad.camera, W, xi) > 0.01  # not a stationary point
    assert not bad.converged and bad.message.startswith("stalled")
    with pytest.raises(calibration.ConvergenceError, match="stalled"):
        calibration.calibrate(W, xi, initial=start, max_iterations=300)


def test_good_start_still_converges(scene):
    W, xi = scene
    res = calibration.calibrate(W, xi)
    assert res.converged and res.rms < 0.7
    assert _largest_cosine(res.camera, W, xi) < 1e-6
