"""Figures 8 to 11 of the notes: gamma, ISO noise, the sensor model and colour (Appendix A).

Curves and frames from :mod:`camcourse.sensor`, the Bayer layout from
:mod:`camcourse.color`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from matplotlib.patches import Circle, FancyArrowPatch, FancyBboxPatch, Polygon, Rectangle

from .. import color, sensor
from ._scene import _bookshelf_scene, _exposure_label
from ._style import SEED, _figure, _pt


# --------------------------------------------------------------------------- Figure 8
def figure_8_gamma(gamma=1.6):
    """Figure 8: the normalized gamma-correction curve ``V_out = V_in^(1/gamma)``.

    Drawn with ``sensor.gamma_correct(v, gamma)`` on ``[0, 1]``; the identity
    (no correction) is dashed. For ``gamma > 1`` the curve is concave: dark
    inputs are spread over more of the output range.

    Parameters
    ----------
    gamma : float
        The notes' figure uses 1.6.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_8_gamma()
    >>> fig.axes[0].get_xlabel()
    '$V_{in} / V_{max}$'
    """
    v = np.linspace(0.0, 1.0, 401)
    fig = _figure()
    ax = fig.add_subplot()
    ax.plot(v, v, color="0.6", ls="--", lw=1.0, label="no correction")
    ax.plot(v, sensor.gamma_correct(v, gamma), color="k", lw=1.6, label=f"$\\gamma$ = {gamma:g}", gid="gamma")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("$V_{in} / V_{max}$")
    ax.set_ylabel("$V_{out} / V_{max}$")
    ax.grid(True, lw=0.4, color="0.85")
    ax.legend(loc="lower right", fontsize=_pt(8))
    fig.suptitle(f"Normalized gamma correction, $\\gamma$ = {gamma:g}", fontsize=_pt(9))
    return fig


# --------------------------------------------------------------------------- Figure 9
def figure_9_iso_noise(low=(100, 1.0), high=(1600, 1 / 15), rng=SEED):
    """Figure 9: low gain and long exposure against high gain and short exposure.

    The same scene (the grey-level shelf of Figure 1) is captured by
    ``sensor.Sensor.capture`` (its default exact Poisson chain) at ISO 100
    for 1 s and at ISO 1600 for 1/15 s: 16 times the gain and 1/15 of the
    light give nearly the same brightness, but the short exposure collects 15 times fewer electrons, so its shot
    noise is relatively larger and the picture grainier; the detail crops (c)
    and (d) show it. The scene brightness is set so the ISO 1600 frame
    reaches three quarters of the converter range. Both frames are shown on
    one display scale (black level to the brighter frame's expected
    maximum), gamma-encoded for the screen.

    Parameters
    ----------
    low, high : (iso, exposure_time)
        The two settings.
    rng : int or numpy.random.Generator
        Seed of the noise.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_9_iso_noise()
    >>> [ax.get_title() for ax in fig.axes[:2]]
    ['(a) ISO 100, 1 s', '(b) ISO 1600, 1/15 s']
    """
    gen = np.random.default_rng(rng)
    img = _bookshelf_scene()[0]
    luminance = img @ np.array([0.2126, 0.7152, 0.0722])
    base = sensor.Sensor()
    sensors = [dataclasses.replace(base, iso=float(iso)) for iso, _ in (low, high)]
    times = [low[1], high[1]]
    # Peak flux at which the high-gain frame reaches 3/4 of its usable range.
    s_hi, t_hi = sensors[1], times[1]
    target_e = 0.75 * (s_hi.saturation_dn - s_hi.black_level) / s_hi.system_gain
    peak = (target_e - s_hi.dark_current * t_hi) / (t_hi * s_hi.fill_factor * s_hi.quantum_efficiency)
    flux = (0.05 + 0.95 * luminance) * peak
    frames = [s.capture(flux, t, gen) for s, t in zip(sensors, times)]
    white = max(float(s.expected(peak, t)) - s.black_level for s, t in zip(sensors, times))
    shown = [
        sensor.gamma_correct(np.clip((fr - s.black_level) / white, 0.0, 1.0), 2.2) for fr, s in zip(frames, sensors)
    ]
    snr = [float(s.snr(0.5 * peak, t)) for s, t in zip(sensors, times)]

    fig = _figure((6.0, 4.4))
    axes = fig.subplots(2, 2, height_ratios=(1, 1))
    H, W = luminance.shape
    crop = (slice(H // 2, H // 2 + 40), slice(W // 4, W // 4 + 60))
    for col, ((iso, t), im, q) in enumerate(zip((low, high), shown, snr)):
        ax = axes[0, col]
        ax.imshow(im, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        ax.add_patch(Rectangle((crop[1].start - 0.5, crop[0].start - 0.5), 60, 40, fill=False, ec="yellow", lw=0.8))
        ax.set_title(f"({'ab'[col]}) ISO {iso:g}, {_exposure_label(t)}", fontsize=_pt(8))
        axd = axes[1, col]
        axd.imshow(im[crop], cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        axd.set_title(f"({'cd'[col]}) detail; SNR at mid-grey {q:.0f}", fontsize=_pt(8))
        for a in (ax, axd):
            a.set_xticks([])
            a.set_yticks([])
    fig.suptitle("Same brightness, different gain: the high-ISO picture is grainier", fontsize=_pt(9))
    return fig


# --------------------------------------------------------------------------- Figure 10
def figure_10_sensor_model():
    """Figure 10: the sensor model as a block diagram.

    Integrator (light over the photosensitive fraction of each pixel, the
    fill factor) -> sampler (the integrals at the pixel centres) -> noise
    adder (dark current, Gaussian thermal/read noise, Poisson shot noise) ->
    quantizer. The parameter values printed under the boxes are those of the
    default :class:`camcourse.sensor.Sensor`, whose ``capture`` runs this chain.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_10_sensor_model()
    >>> sorted(p.get_gid() for p in fig.axes[0].patches if p.get_gid())
    ['box-adder', 'box-integrator', 'box-quantizer', 'box-sampler']
    """
    s = sensor.Sensor()
    fig = _figure((6.0, 2.6), layout=None)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(-0.4, 12)  # room for the input's label left of the integrator
    ax.set_ylim(0, 5.2)
    ax.axis("off")
    y = 2.2
    boxes = [
        (2.0, "integrator", f"fill factor {s.fill_factor:g}\n2-D, over pixel area"),
        (4.6, "sampler", "2-D, at pixel\ncentres"),
        (9.4, "quantizer", f"{s.bits} bits, gain\n{s.system_gain:g} DN/e$^-$ (ISO {s.iso:g})"),
    ]
    w, h = 1.9, 1.0
    for x, name, note in boxes:
        ax.add_patch(
            FancyBboxPatch(
                (x - w / 2, y - h / 2), w, h, boxstyle="square,pad=0", fc="white", ec="k", lw=1.2, gid=f"box-{name}"
            )
        )
        ax.text(x, y, name, ha="center", va="center", fontsize=_pt(9))
        ax.text(x, y - h / 2 - 0.15, note, ha="center", va="top", fontsize=_pt(6.5), color="0.3")
    adder_x, r = 7.0, 0.38
    ax.add_patch(Circle((adder_x, y), r, fc="white", ec="k", lw=1.2, gid="box-adder"))
    ax.text(adder_x, y, "+", ha="center", va="center", fontsize=_pt(14))
    ax.text(adder_x, y - r - 0.15, "noise adder", ha="center", va="top", fontsize=_pt(6.5), color="0.3")

    def arrow(p, q, **kw):
        ax.add_patch(
            FancyArrowPatch(p, q, arrowstyle="-|>", mutation_scale=10, lw=1.0, color="k", shrinkA=0, shrinkB=0, **kw)
        )

    x_int, x_smp, x_qnt = (b[0] for b in boxes)
    arrow((-0.35, y), (x_int - w / 2, y))
    ax.text(-0.3, y + 0.12, "irradiance", fontsize=_pt(7), va="bottom")
    arrow((x_int + w / 2, y), (x_smp - w / 2, y))
    arrow((x_smp + w / 2, y), (adder_x - r, y))
    arrow((adder_x + r, y), (x_qnt - w / 2, y))
    arrow((x_qnt + w / 2, y), (11.95, y))
    ax.text(11.9, y + 0.12, "pixel\nvalues", fontsize=_pt(7), va="bottom", ha="right")

    sources = [
        (5.4, "dark current", f"{s.dark_current:g} e$^-$/s"),
        (7.0, "thermal noise", f"Gaussian, {s.read_noise:g} e$^-$ rms"),
        (8.6, "shot noise", "Poisson"),
    ]
    for x, name, note in sources:
        ax.text(x, 4.55, name, ha="center", va="bottom", fontsize=_pt(7.5))
        ax.text(x, 4.5, note, ha="center", va="top", fontsize=_pt(6.5), color="0.3")
        arrow((x, 3.95), (adder_x + (x - adder_x) * 0.18, y + r * 1.05))
    fig.text(
        0.5,
        0.02,
        "Noise statistics depend on input brightness and on camera settings (gain, exposure).",
        ha="center",
        va="bottom",
        fontsize=_pt(7),
    )
    return fig


# --------------------------------------------------------------------------- Figure 11(a)
def figure_11a_beam_splitter():
    """Figure 11(a): a 3-sensor camera's beam splitter, drawn (App. A, Color Sensors).

    The lens's light enters a block of prisms; a first coated (dichroic)
    surface reflects the blue band to one sensor, a second reflects the red
    band to another, and the green band goes straight through to the third.
    Each sensor carries a filter of its band and sees the whole image, so
    every point of the field of view is measured in all three bands (unlike
    the Bayer mosaic of Figure 11(b)).  The three sensors must be aligned to
    a fraction of a pixel on the prism faces: the main cost of the design.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_11a_beam_splitter()
    >>> sorted(t.get_text() for t in fig.axes[0].texts if t.get_text().endswith("sensor"))
    ['blue sensor', 'green sensor', 'red sensor']
    """
    fig = _figure((6.0, 3.2))
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    ax.set_axis_off()
    # The prism block; its two coated (dichroic) surfaces meet at the top in a roof.
    ax.add_patch(Polygon([[2, 0], [6, 0], [6, 4], [2, 4]], closed=True, facecolor="#e8f1fb", edgecolor="0.3", lw=1.2))
    ax.plot([2, 4], [1, 3], color="tab:blue", lw=2.5, gid="blue-dichroic")  # "/" sends blue up
    ax.plot([4, 6], [3, 1], color="tab:red", lw=2.5, gid="red-dichroic")  # "\\" sends red down
    arrow = dict(arrowstyle="-|>", mutation_scale=14, lw=2.2)
    line = dict(arrowstyle="-", lw=2.2)
    ax.add_patch(FancyArrowPatch((-0.6, 2.0), (3.0, 2.0), color="0.45", **line))
    ax.add_patch(FancyArrowPatch((-0.6, 2.0), (1.6, 2.0), color="0.45", **arrow))
    ax.text(-0.6, 2.25, "light from the lens", fontsize=_pt(8), va="bottom")
    ax.add_patch(FancyArrowPatch((3.0, 2.0), (3.0, 4.7), color="tab:blue", **arrow))
    ax.add_patch(FancyArrowPatch((3.0, 2.0), (5.0, 2.0), color="tab:olive", **line))
    ax.add_patch(FancyArrowPatch((5.0, 2.0), (5.0, -0.7), color="tab:red", **arrow))
    ax.add_patch(FancyArrowPatch((5.0, 2.0), (7.0, 2.0), color="tab:green", **arrow))
    sensors = [
        ((2.2, 4.75), (1.6, 0.22), "tab:blue", "blue sensor", (3.0, 5.15)),
        ((4.2, -0.97), (1.6, 0.22), "tab:red", "red sensor", (5.0, -1.35)),
        ((7.05, 1.2), (0.22, 1.6), "tab:green", "green sensor", (7.45, 2.0)),
    ]
    for xy, (w, h), colour, label, at in sensors:
        ax.add_patch(Rectangle(xy, w, h, facecolor=colour, edgecolor="k", lw=0.8, gid=label))
        ax.text(*at, label, fontsize=_pt(8), ha="center" if w > h else "left", va="center")
    ax.text(2.1, 0.35, "reflects blue", fontsize=_pt(7), color="tab:blue", ha="left")
    ax.text(5.9, 3.2, "reflects red", fontsize=_pt(7), color="tab:red", ha="right")
    ax.text(3.1, 2.15, "red + green", fontsize=_pt(6), color="tab:olive", ha="left", va="bottom")
    ax.set_xlim(-0.8, 9.4)
    ax.set_ylim(-1.6, 5.4)
    fig.suptitle("A 3-sensor beam splitter: every pixel position is seen in all three bands", fontsize=_pt(8))
    return fig


# --------------------------------------------------------------------------- Figure 11(b)
_FILTER_RGB = np.array([[0.85, 0.1, 0.1], [0.1, 0.7, 0.15], [0.15, 0.25, 0.9]])


def figure_11b_bayer(shape=(8, 8), pattern="RGGB"):
    """Figure 11(b): the Bayer colour filter pattern (``color.bayer_masks``).

    Left, the filters over an 8 x 8 patch of the sensor; right, the three
    filter layers pulled apart: half of the pixels are green, a quarter red
    and a quarter blue (the fractions printed are counted from the masks).

    Parameters
    ----------
    shape : (int, int)
        Rows and columns of the patch drawn.
    pattern : str
        ``"RGGB"``, ``"BGGR"``, ``"GRBG"`` or ``"GBRG"``.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_11b_bayer()
    >>> [ax.get_title() for ax in fig.axes[1:]]
    ['red: 25%', 'green: 50%', 'blue: 25%']
    """
    masks = color.bayer_masks(shape, pattern)
    H, W = shape
    fig = _figure((6.0, 2.7))
    grid = fig.add_gridspec(1, 4, width_ratios=(2.2, 1, 1, 1))
    ax = fig.add_subplot(grid[0])
    ax.imshow(masks.astype(float) @ _FILTER_RGB, interpolation="nearest", gid="mosaic")
    ax.set_title(f"{pattern} mosaic", fontsize=_pt(8))
    names = ("red", "green", "blue")
    for c in range(3):
        axc = fig.add_subplot(grid[c + 1])
        layer = np.where(masks[..., c : c + 1], _FILTER_RGB[c], 1.0)
        axc.imshow(layer, interpolation="nearest")
        frac = masks[..., c].mean()
        axc.set_title(f"{names[c]}: {frac:.0%}", fontsize=_pt(8))
    for a in fig.axes:
        a.set_xticks(np.arange(-0.5, W, 1), minor=True)
        a.set_yticks(np.arange(-0.5, H, 1), minor=True)
        a.grid(which="minor", color="w", lw=1.0)
        a.tick_params(which="both", length=0, labelbottom=False, labelleft=False)
    fig.suptitle("The Bayer colour filter pattern", fontsize=_pt(9))
    return fig
