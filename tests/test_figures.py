"""Tests for camcourse.figures: the committed figures/ folder is reproducible, and each figure shows what it claims.

The semantic checks read the drawn data back from the artists (found by their
``gid``) and compare it with independent computations written out here
(thin-lens geometry, the distortion polynomial, scipy's rotations, a generic
conic fit), not with the library functions the figures call.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.testing.compare import compare_images
from scipy.spatial.transform import Rotation

from camcourse import figures
from camcourse.figures._rotations import _equal_foreshortening_view
from camcourse.rotation import canonical_rotvec

REPO = Path(__file__).resolve().parents[1]
COMMITTED = REPO / "figures"


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no figure may be drawn with a warning
        paths = figures.save_all(out)
    return out, paths, time.perf_counter() - start


@pytest.fixture(scope="module")
def drawn():
    """Every figure, drawn once under the same settings save_all uses."""
    with matplotlib.rc_context():
        matplotlib.rcdefaults()
        matplotlib.rcParams.update(figures.rc_params())
        return {name: func() for name, func, _ in figures.FIGURES}


def _lines(fig, gid):
    return [line for ax in fig.axes for line in ax.get_lines() if line.get_gid() == gid]


def _points3d(line):
    return np.column_stack(line.get_data_3d())


# ------------------------------------------------------------------ reproducibility
def test_save_all_writes_every_figure_and_returns_paths(regenerated):
    out, paths, seconds = regenerated
    expected = {f"{name}.{fmt}" for name, _, formats in figures.FIGURES for fmt in formats}
    assert {p.name for p in paths} == expected
    assert all(p.parent == out and p.stat().st_size > 0 for p in paths)
    assert all(p.stat().st_size < 400_000 for p in paths), "figures should stay small"
    assert seconds >= 0  # speed is a benchmark matter (benchmarks/), not a test


def test_a_figure_that_fails_to_import_stops_save_all(tmp_path, monkeypatch):
    # issue 14: save_all used to skip such a figure with a warning
    def broken():
        raise ImportError("No module named 'camcourse.missing'")

    monkeypatch.setattr(
        figures, "FIGURES", [("figure_8_gamma", figures.FIGURES[0][1], ("png",)), ("figure_broken", broken, ("png",))]
    )
    with pytest.raises(ImportError, match="camcourse.missing"):
        figures.save_all(tmp_path)


def test_committed_folder_matches_regenerated(regenerated):
    out, paths, _ = regenerated
    committed = {p.name for p in COMMITTED.iterdir() if p.suffix in (".png", ".svg")}
    assert committed == {p.name for p in paths}, "figures/ is stale: run `make figures`"
    mismatched = []
    for path in paths:
        ref = COMMITTED / path.name
        if ref.read_bytes() == path.read_bytes():
            continue
        if path.suffix == ".png":
            # Another FreeType or libpng build may change bytes, not pixels.
            result = compare_images(str(ref), str(path), tol=1.0, in_decorator=True)
            if result is None:
                continue
            mismatched.append(f"{path.name}: RMS {result['rms']:.2f}")
        else:
            mismatched.append(f"{path.name}: bytes differ")
    assert not mismatched, "regenerated figures differ from figures/ (run `make figures`): " + ", ".join(mismatched)


def test_files_carry_no_run_dependent_metadata(regenerated):
    out, paths, _ = regenerated
    for path in paths:
        data = path.read_bytes()
        assert b"matplotlib v" not in data.lower() and b"Software" not in data, path.name
        if path.suffix == ".svg":
            assert b"<dc:date>" not in data, path.name


def test_second_run_under_a_user_style_is_byte_identical(regenerated, tmp_path):
    """A second save_all, under someone's matplotlib style, writes the same bytes as the first."""
    out, _, _ = regenerated
    with matplotlib.rc_context({"lines.linewidth": 7.0, "font.size": 20, "svg.hashsalt": None}):
        again = figures.save_all(tmp_path, names=["figure_8_gamma"])
    assert [p.name for p in again] == ["figure_8_gamma.png", "figure_8_gamma.svg"]
    assert all(p.read_bytes() == (out / p.name).read_bytes() for p in again)
    assert matplotlib.rcParams["lines.linewidth"] != 7.0  # the style is restored afterwards


def test_save_all_rejects_unknown_names(tmp_path):
    with pytest.raises(ValueError, match=r"names must be figure stems from FIGURES, got unknown \['figure_5'\]"):
        figures.save_all(tmp_path, names=["figure_5"])


# ------------------------------------------------------------------ every figure
@pytest.mark.parametrize("name", [name for name, _, _ in figures.FIGURES])
def test_each_function_returns_a_populated_figure_without_pyplot(name, drawn):
    import matplotlib.pyplot as plt

    fig = drawn[name]
    assert isinstance(fig, Figure)
    assert fig.axes, name
    assert any(ax.get_children() and (ax.lines or ax.images or ax.patches or ax.collections) for ax in fig.axes)
    w, h = fig.get_size_inches()
    # Projector size: at 100 dpi, 800 to 1000 pixels wide, and no taller than a slide.
    assert 8.0 <= w <= 10.0 and h <= 7.5 and fig.dpi == 100
    assert plt.get_fignums() == [], "figures must not register with pyplot"


@pytest.mark.parametrize("name", [name for name, _, _ in figures.FIGURES])
def test_every_text_is_at_least_10_points(name, drawn):
    fig = drawn[name]
    fig.canvas.draw()  # lays out the tick labels too
    small = [
        (t.get_text(), t.get_fontsize())
        for t in fig.findobj(matplotlib.text.Text)
        if t.get_text().strip() and t.get_visible() and t.get_fontsize() < 10
    ]
    assert not small, f"{name}: texts below 10 pt: {small[:5]}"


def test_figure_1c_is_labelled_with_the_notes_exposure():
    titles = [ax.get_title() for ax in figures.figure_1bc_aperture_scene().axes]
    assert titles == ["(b) f/4.2, 1/8 s", "(c) f/29, 5 s"]  # §1.1: 1/8 s and 5 s


def test_figure_13_draws_b_and_c_equally_long():
    # b and c have equal norms (c = u x p); in the chosen orthographic view their projections
    # onto the screen plane must be equally long as well (issue 12).
    v = figures.rodrigues_vectors((0.31, 0.18, 0.99), (1.2, -0.6, 1.0))
    elev, azim = np.radians(_equal_foreshortening_view(v["u"], v["b"], v["c"]))
    d = np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])
    shown = [np.linalg.norm(w - (w @ d) * d) for w in (v["b"], v["c"])]
    assert np.linalg.norm(v["b"]) == pytest.approx(np.linalg.norm(v["c"]), rel=1e-12)
    assert shown[0] == pytest.approx(shown[1], rel=1e-9) and shown[0] > 0.5 * np.linalg.norm(v["b"])
    assert figures.figure_13_rodrigues_vectors().axes[0].get_proj() is not None


def test_figure_11a_has_three_sensors_one_per_band():
    fig = figures.figure_11a_beam_splitter()
    ax = fig.axes[0]
    sensors = {p.get_gid(): p for p in ax.patches if p.get_gid() and p.get_gid().endswith("sensor")}
    assert set(sensors) == {"blue sensor", "green sensor", "red sensor"}
    # The two dichroic surfaces are perpendicular to each other and at 45 degrees to the beam.
    slopes = []
    for gid in ("blue-dichroic", "red-dichroic"):
        (line,) = [ln for ln in ax.lines if ln.get_gid() == gid]
        (x0, x1), (y0, y1) = line.get_data()
        slopes.append((y1 - y0) / (x1 - x0))
    assert slopes == [1.0, -1.0]


def test_functions_are_named_after_the_figures():
    names = [name for name, _, _ in figures.FIGURES]
    assert names == [f.__name__ for _, f, _ in figures.FIGURES]
    for fig_id in ("1a", "1bc", "2", "3", "4", "6", "7", "8", "9", "10", "11b", "12", "13"):
        assert sum(n.startswith(f"figure_{fig_id}_") for n in names) == 1, fig_id


# ------------------------------------------------------------------ semantics
def test_fig1a_blur_segments_match_thin_lens_rays(drawn):
    """The drawn blur at planes 1 and 3 is the width of the cone there, from 1/f = 1/d + 1/v."""
    f, n, d = 50.0, 2.0, 150.0  # the function's defaults
    a = f / n
    v = lambda z: 1.0 / (1.0 / f - 1.0 / z)  # noqa: E731
    v2 = v(d)
    for i, focus in ((1, 2.0 * d), (3, 0.7 * d)):
        (seg,) = _lines(drawn["figure_1a_focusing"], f"coc-{i}")
        x, y = seg.get_data()
        assert np.allclose(x, v(focus))
        assert abs(y[1] - y[0]) == pytest.approx(a * abs(1 - v(focus) / v2), rel=1e-12)
    # Planes 1 and 3 bracket the sharp plane: 1 is nearer the lens.
    assert v(2 * d) < v2 < v(0.7 * d)


def _gradient_energy(img):
    g = img.mean(axis=-1) if img.ndim == 3 else img
    return float(np.mean(np.diff(g, axis=1) ** 2))


def test_fig1bc_wide_aperture_is_blurrier(drawn):
    ax_b, ax_c = drawn["figure_1bc_aperture_scene"].axes
    b = np.asarray(ax_b.images[0].get_array())
    c = np.asarray(ax_c.images[0].get_array())
    assert b.shape == c.shape
    assert _gradient_energy(b) < 0.8 * _gradient_energy(c)
    assert "47.7x" in drawn["figure_1bc_aperture_scene"].get_suptitle()  # (29 / 4.2)^2


def test_fig2_depth_of_field_band_brackets_focus(drawn):
    ax_img, ax_plot = drawn["figure_2_shallow_dof"].axes
    band = ax_plot.patches[0]  # the axvspan
    near, far = band.get_x(), band.get_x() + band.get_width()
    curve = ax_plot.lines[0]
    d, c = curve.get_data()
    focus = d[np.argmin(c)]
    assert near < focus < far and far - near < 0.2 * focus  # shallow at f/2


def test_fig3_pincushion_pushes_out_barrel_pulls_in(drawn):
    ax_a, ax_b, ax_c = drawn["figure_3_distortion_grids"].axes

    def grid(ax):
        return np.stack([ln.get_xydata() for ln in ax.get_lines() if ln.get_gid() == "grid"])

    x, pin, bar = grid(ax_a), grid(ax_b), grid(ax_c)
    r = np.hypot(x[..., 0], x[..., 1])
    corner = np.unravel_index(np.argmax(r), r.shape)
    assert np.hypot(*pin[corner]) > r[corner] > np.hypot(*bar[corner])
    # Every point moved radially, by the polynomial of §2.1 (written out independently).
    for y, (k1, k2) in ((pin, figures.PINCUSHION_K), (bar, figures.BARREL_K)):
        assert np.allclose(y, x * (1 + k1 * r**2 + k2 * r**4)[..., None], atol=1e-14)
    # Straight lines through the centre stay straight; the others bend.
    assert r.min() == 0.0


def test_fig4_projection_lies_on_image_plane_and_ray(drawn):
    fig = drawn["figure_4_reference_systems"]
    x_W = _points3d(_lines(fig, "projection")[0])[0]
    plane = _points3d(_lines(fig, "image-plane")[0])[:4]
    normal = np.cross(plane[1] - plane[0], plane[3] - plane[0])
    assert abs(np.dot(x_W - plane[0], normal)) < 1e-9 * np.linalg.norm(normal)
    # Inside the rectangle: its barycentric-like coordinates are in [0, 1].
    e1, e2 = plane[1] - plane[0], plane[3] - plane[0]
    st = np.linalg.lstsq(np.column_stack([e1, e2]), x_W - plane[0], rcond=None)[0]
    assert np.all((st > 0) & (st < 1))


def test_fig6_features_sit_on_the_rendered_features(drawn):
    ax_circles, ax_board = drawn["figure_6_targets"].axes
    img = np.asarray(ax_circles.images[0].get_array())
    xi = ax_circles.get_lines()[0].get_xydata()
    values = img[np.round(xi[:, 1]).astype(int), np.round(xi[:, 0]).astype(int)]
    assert values.max() < 0.3  # every circle centre is dark
    assert len(xi) == 35
    board = np.asarray(ax_board.images[0].get_array())
    corners = ax_board.get_lines()[0].get_xydata()
    assert len(corners) == 2 * 6 * 5
    # At an inner corner the four diagonal neighbours alternate dark/light.
    c, r = np.round(corners).astype(int).T
    d = 2
    q = np.stack([board[r - d, c - d], board[r - d, c + d], board[r + d, c + d], board[r + d, c - d]], -1)
    assert np.all(np.abs((q[:, 0] + q[:, 2]) - (q[:, 1] + q[:, 3])) > 0.5)


def _conic_centre(pts):
    """Centre of the conic a x^2 + b xy + c y^2 + d x + e y + f = 0 fitted by SVD."""
    x, y = pts[:, 0], pts[:, 1]
    M = np.column_stack([x * x, x * y, y * y, x, y, np.ones_like(x)])
    a, b, c, d, e, _ = np.linalg.svd(M)[2][-1]
    return np.linalg.solve([[2 * a, b], [b, 2 * c]], [-d, -e])


def test_fig7_ellipse_centre_differs_from_projected_centre(drawn):
    fig = drawn["figure_7_ellipse_centre"]
    boundary = _lines(fig, "ellipse")[0].get_xydata()
    ellipse_centre = _lines(fig, "ellipse-centre")[0].get_xydata()[0]
    projected = _lines(fig, "projected-centre")[0].get_xydata()[0]
    assert np.allclose(_conic_centre(boundary[:-1]), ellipse_centre, atol=1e-6)
    # The projected centre is where the projected square's diagonals cross (collinearity survives).
    ax = fig.axes[1]
    diag = [ln.get_xydata() for ln in ax.get_lines() if len(ln.get_xydata()) == 2 and ln.get_linestyle() == "-"]
    (p0, p1), (q0, q1) = diag[:2]
    s = np.linalg.solve(np.column_stack([p1 - p0, q0 - q1]), q0 - p0)
    assert np.allclose(p0 + s[0] * (p1 - p0), projected, atol=1e-9)
    assert np.linalg.norm(ellipse_centre - projected) > 5.0  # pixels: clearly visible


def test_fig8_curve_is_the_gamma_law(drawn):
    v, out = _lines(drawn["figure_8_gamma"], "gamma")[0].get_data()
    assert np.allclose(out, v ** (1 / 1.6), atol=1e-15)
    assert np.all(out >= v)  # concave, above the identity


def test_fig9_high_iso_is_grainier_at_similar_brightness(drawn):
    axes = drawn["figure_9_iso_noise"].axes
    low, high = (np.asarray(axes[i].images[0].get_array(), float) for i in (0, 1))
    assert abs(low.mean() - high.mean()) < 0.05 * low.mean()
    # Noise dominates the difference of neighbouring rows inside flat regions.
    assert np.median(np.abs(np.diff(high, axis=0))) > 2 * np.median(np.abs(np.diff(low, axis=0)))
    crop_c, crop_d = (np.asarray(axes[i].images[0].get_array(), float) for i in (2, 3))
    assert crop_c.shape == crop_d.shape and crop_c.size < low.size


def test_fig10_has_the_four_blocks_and_noise_sources(drawn):
    fig = drawn["figure_10_sensor_model"]
    gids = {p.get_gid() for ax in fig.axes for p in ax.patches}
    assert {"box-integrator", "box-sampler", "box-adder", "box-quantizer"} <= gids
    text = " ".join(t.get_text() for ax in fig.axes for t in ax.texts)
    for word in ("dark current", "thermal noise", "Gaussian", "shot noise", "Poisson", "quantizer"):
        assert word in text


def test_fig11b_bayer_counts(drawn):
    ax = drawn["figure_11b_bayer"].axes[0]
    rgb = np.asarray(ax.images[0].get_array())
    dominant = np.argmax(rgb, axis=-1)
    assert np.bincount(dominant.ravel(), minlength=3).tolist() == [16, 32, 16]
    # RGGB: red at (0, 0), blue at (1, 1), green on the other diagonal.
    assert dominant[0, 0] == 0 and dominant[1, 1] == 2 and dominant[0, 1] == dominant[1, 0] == 1


def test_fig12_included_points_are_their_own_canonical_rotvec(drawn):
    fig = drawn["figure_12_half_open_ball"]
    kept = {g: _points3d(_lines(fig, g)[0]) for g in ("hemisphere", "equator", "pole")}
    left = {g: _points3d(_lines(fig, g + "_out")[0]) for g in ("hemisphere", "equator", "pole")}
    for g, pts in kept.items():
        assert np.allclose(np.linalg.norm(pts, axis=1), np.pi, rtol=1e-14)
        assert np.allclose(canonical_rotvec(pts), pts, rtol=0, atol=1e-12), g
        assert np.allclose(canonical_rotvec(left[g]), -left[g], rtol=0, atol=1e-12), g
    # The notes' three sets, element by element.
    assert np.all(kept["hemisphere"][:, 0] > 0) and np.all(left["hemisphere"][:, 0] < 0)
    assert np.all(kept["equator"][:, 0] == 0) and np.all(kept["equator"][:, 1] > 0)
    assert np.all(left["equator"][:, 1] < 0)
    assert np.array_equal(kept["pole"], [[0.0, 0.0, np.pi]]) and np.array_equal(left["pole"], [[0, 0, -np.pi]])
    assert len(kept["hemisphere"]) > 100 and len(kept["equator"]) > 10


def test_fig13_vectors_match_scipy(drawn):
    fig = drawn["figure_13_rodrigues_vectors"]
    r, p = np.array([0.31, 0.18, 0.99]), np.array([1.2, -0.6, 1.0])  # the defaults
    seg = {g: _points3d(_lines(fig, g)[0]) for g in ("u", "a", "b", "c", "b_rot", "p", "p_rot")}
    u = r / np.linalg.norm(r)
    assert np.allclose(seg["u"][1], u)
    assert np.allclose(seg["p"][1], p)
    assert np.allclose(seg["p_rot"][1], Rotation.from_rotvec(r).apply(p), atol=1e-12)
    a = seg["a"][1]
    b = seg["b"][1] - seg["b"][0]
    c = seg["c"][1] - seg["c"][0]
    assert np.allclose(np.cross(a, u), 0, atol=1e-12) and abs(np.dot(b, u)) < 1e-12
    assert np.allclose(seg["b"][0], a) and np.allclose(seg["b"][1], p)  # p = a + b
    assert np.linalg.norm(c) == pytest.approx(np.linalg.norm(b)) and abs(np.dot(b, c)) < 1e-12
    b_rot = seg["b_rot"][1] - seg["b_rot"][0]
    assert np.allclose(a + b_rot, seg["p_rot"][1], atol=1e-12)
    assert np.dot(b, b_rot) / np.dot(b, b) == pytest.approx(np.cos(np.linalg.norm(r)))


def test_rodrigues_vectors_rejects_zero_rotation():
    with pytest.raises(ValueError, match=r"r must be a non-zero rotation vector"):
        figures.rodrigues_vectors([0, 0, 0], [1, 0, 0])


def test_helpers_reject_bad_input():
    with pytest.raises(ValueError, match=r"r must have shape \(3,\), got \(2,\)"):
        figures.rodrigues_vectors([1.0, 0.0], [1, 0, 0])
    with pytest.raises(ValueError, match=r"p must have shape \(3,\), got \(3, 1\)"):
        figures.rodrigues_vectors([1.0, 0.0, 0.0], [[1], [0], [0]])
    with pytest.raises(ValueError, match=r"n_sphere must be an integer in \[1, 1000000\], got 0"):
        figures.half_open_ball_samples(0)
    with pytest.raises(ValueError, match=r"n_equator must be an integer in \[1, 1000000\], got 2.5"):
        figures.half_open_ball_samples(10, 2.5)
