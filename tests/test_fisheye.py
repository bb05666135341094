"""Tests of camcourse.fisheye (notes §2.1, Figure 5).

References are independent: OpenCV's ``cv2.fisheye.projectPoints`` (the
equidistant model with zero coefficients), and the geometry of the unit
sphere (the equisolid radius is the chord from the axis point, the
stereographic one the projection from the antipode, the orthographic one the
distance from the axis).
"""

import numpy as np
import pytest

from camcourse import distortion, fisheye


def _directions(n=200, max_angle=np.radians(170), seed=0):
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0.01, max_angle, n)
    phi = rng.uniform(-np.pi, np.pi, n)
    return np.column_stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)]), theta


def test_equidistant_matches_opencv_fisheye_with_zero_coefficients():
    cv2 = pytest.importorskip("cv2")
    d, _ = _directions(max_angle=np.radians(85))
    X = d * np.linspace(1.0, 5.0, len(d))[:, None]  # the depth must not matter
    K = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    img, _ = cv2.fisheye.projectPoints(X[:, None, :], np.zeros(3), np.zeros(3), K, np.zeros(4))
    np.testing.assert_allclose(fisheye.project(X, "equidistant"), img[:, 0, :], atol=1e-10)


def test_radii_against_the_geometry_of_the_unit_sphere():
    d, theta = _directions()
    axis = np.array([0.0, 0.0, 1.0])
    chord = np.linalg.norm(d - axis, axis=1)  # equisolid: 2 sin(theta/2)
    np.testing.assert_allclose(fisheye.radius(theta, "equisolid"), chord, rtol=1e-12)
    from_antipode = 2 * np.hypot(d[:, 0], d[:, 1]) / (1 + d[:, 2])  # projection from (0, 0, -1) onto z = 1
    np.testing.assert_allclose(fisheye.radius(theta, "stereographic"), from_antipode, rtol=1e-12)
    front = theta < np.pi / 2
    np.testing.assert_allclose(
        fisheye.radius(theta[front], "orthographic"), np.hypot(d[front, 0], d[front, 1]), rtol=1e-12
    )
    np.testing.assert_allclose(
        fisheye.radius(theta[front], "perspective"), np.hypot(d[front, 0], d[front, 1]) / d[front, 2], rtol=1e-12
    )


def test_project_keeps_the_direction_and_reaches_beyond_90_degrees():
    d, theta = _directions()
    y = fisheye.project(d, "equisolid")
    cross = d[:, 0] * y[:, 1] - d[:, 1] * y[:, 0]
    assert np.abs(cross).max() < 1e-12 and np.all(np.sum(d[:, :2] * y, axis=1) > 0)
    np.testing.assert_allclose(np.linalg.norm(y, axis=1), 2 * np.sin(theta / 2), rtol=1e-12)
    assert np.any(theta > np.pi / 2)  # rays behind the lens plane
    with pytest.raises(ValueError, match="camera centre"):
        fisheye.project([[0.0, 0.0, 0.0]])


@pytest.mark.parametrize("model", [m for m in fisheye.MODELS])
def test_angle_inverts_radius(model):
    top = {"perspective": 1.5, "orthographic": 1.5}.get(model, 3.0)
    theta = np.linspace(0.0, top, 301)
    np.testing.assert_allclose(fisheye.angle(fisheye.radius(theta, model), model), theta, atol=1e-12)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="model must be one of"):
        fisheye.radius(0.1, "fish")
    with pytest.raises(ValueError, match=r"theta must be in \[0, 1.5708\) for the perspective model"):
        fisheye.radius(np.pi / 2, "perspective")
    with pytest.raises(ValueError, match=r"rho must be in \[0, 2\) for the equisolid model"):
        fisheye.angle(2.5, "equisolid")
    with pytest.raises(ValueError, match="theta_max must be in"):
        fisheye.fit_radial_polynomial(2.0)


def test_polynomial_radius_is_the_notes_model_on_tan_theta():
    theta = np.radians([10.0, 30.0, 50.0])
    k = (-0.2, 0.03)
    r = np.tan(theta)
    y = distortion.distort(np.column_stack([r, 0 * r]), k)
    np.testing.assert_allclose(fisheye.polynomial_radius(theta, k), y[:, 0], rtol=1e-14)


def test_the_polynomial_imitates_a_fisheye_only_over_a_narrow_field():
    errors = [fisheye.fit_radial_polynomial(np.radians(a))[1] for a in (30, 45, 60, 75)]
    assert np.all(np.diff(errors) > 0) and errors[0] < 1e-3 and errors[-1] > 0.1
    # A wide field forces a fold inside it: rays past the fold angle would land inside narrower ones.
    k, err, fold = fisheye.fit_radial_polynomial(np.radians(75))
    assert fold < np.radians(75)
    t = np.linspace(fold - 0.05, fold + 0.05, 5)
    rho = fisheye.polynomial_radius(t, k)
    assert rho[0] < rho[2] and rho[4] < rho[2]  # a maximum at the fold
    # Independent check of the fold: where d/dr of r (1 + k1 r^2 + k2 r^4) vanishes.
    r = np.tan(fold)
    assert 1 + 3 * k[0] * r**2 + 5 * k[1] * r**4 == pytest.approx(0.0, abs=1e-9)
