"""The aperture explorer (§1.1, Figures 1 and 2): f-number, aperture, exposure, circle of confusion,
depth of field and diffraction, over the bookshelf of :func:`camcourse.scenes.bookshelf`.
"""

from __future__ import annotations

import matplotlib
import numpy as np

from .. import optics, scenes
from ._base import Explorer, _log_slider, _real, _set_span, _slider


class ApertureExplorer(Explorer):
    """Aperture, exposure and depth of field of a thin lens (§1.1, Figures 1 and 2).

    Parameters
    ----------
    f_number : float in [1, 64]
        ``n = f / a``.
    focus_distance : float in [100, 100000]
        Distance ``s`` of the plane in focus, mm; must exceed ``focal_length``
        (950 by default: the black-and-white book of the scene).
    focal_length : float in [4, 600]
        ``f``, mm.
    coc : float in (0, 1]
        Acceptable circle of confusion on the sensor, mm (0.03 for a 24 x 16 mm sensor).
    reference_f_number : float in [1, 64]
        The exposure time is reported relative to this f-number
        (4.2, the wide aperture of Figure 1(b)).
    sensor_width : float in (0, 100]
        Width of the sensor the scene image covers, mm; sets the pixel pitch
        that converts blur circles to pixels.
    wavelength : float in (0, 0.002]
        Wavelength of the light, mm (5.5e-4, green); sets the Airy disk
        :func:`~camcourse.optics.airy_diameter` (footnotes 2 and 4).

    Shown: the blur-circle diameter against object distance
    (:func:`~camcourse.optics.circle_of_confusion`), the acceptable level
    ``coc`` and the depth-of-field band between
    :func:`~camcourse.optics.depth_of_field`'s near and far limits (light
    green, defocus alone); the Airy disk (purple dashed), the total blur
    :func:`~camcourse.optics.combined_blur` of both (black) and the zone where
    that total stays below ``coc`` (dark green, ``depth_of_field(...,
    wavelength=...)``: empty once the Airy disk alone exceeds ``coc``); the
    bookshelf of Figures 1(b) and 1(c) (:func:`camcourse.scenes.bookshelf`,
    eight books from 0.7 m to 9 m, in grey) rendered with
    :func:`~camcourse.optics.blur_by_depth`
    (defocus only: the 160-pixel scene's pixels are far larger than the
    Airy disk).
    The scene's framing is kept fixed when the focal length changes (only the
    blur follows the lens), so the effect of each setting on focus is seen on
    its own. Blur circles wider than 32 pixels (a fifth of the 160-pixel
    scene, which is then a uniform smear anyway) are drawn 32 pixels wide, so
    that extreme settings stay quick; ``values["layer_blur_px"]`` reports the
    true diameters.

    ``values``: ``aperture_diameter`` (mm), ``exposure_ratio`` (times the
    exposure at ``reference_f_number``), ``dof_near``, ``dof_far`` (mm,
    ``inf`` beyond the hyperfocal distance), ``hyperfocal`` (mm),
    ``layer_depths`` and ``layer_blur_px`` (the scene's layers and their blur
    diameters in pixels), ``image`` (the rendered scene), ``airy_diameter``
    (mm), ``sharp_near``, ``sharp_far`` (mm, the depth of field with
    diffraction; NaN when nothing is sharp).

    Examples
    --------
    >>> import numpy as np
    >>> ex = ApertureExplorer(f_number=4, focus_distance=2000, focal_length=50)
    >>> wide = ex.values["dof_far"] - ex.values["dof_near"]
    >>> narrow = ex.update(f_number=16).values["dof_far"] - ex.values["dof_near"]
    >>> bool(narrow > wide), round(ex.values["exposure_ratio"], 1)      # (16 / 4.2)^2
    (True, 14.5)
    >>> ex = ApertureExplorer(f_number=29, focus_distance=1500, coc=0.02)   # the notes' f/29
    >>> round(ex.values["airy_diameter"], 3), bool(np.isnan(ex.values["sharp_near"]))
    (0.039, True)
    """

    figsize = (10.0, 4.4)
    dpi = 85  # 850 x 374 pixels, cropped to about 840 across (Explorer.dpi): as big as the page shows it

    _defaults = {
        "f_number": 4.0,
        "focus_distance": 950.0,
        "focal_length": 50.0,
        "coc": 0.03,
        "reference_f_number": 4.2,
        "sensor_width": 23.6,
        "wavelength": optics.GREEN_WAVELENGTH_MM,
    }
    _checks = {
        "f_number": _real("f_number", 1.0, 64.0),
        "focus_distance": _real("focus_distance", 100.0, 1e5),
        "focal_length": _real("focal_length", 4.0, 600.0),
        "coc": _real("coc", 0.0, 1.0, lo_open=True),
        "reference_f_number": _real("reference_f_number", 1.0, 64.0),
        "sensor_width": _real("sensor_width", 0.0, 100.0, lo_open=True),
        "wavelength": _real("wavelength", 0.0, 0.002, lo_open=True),
    }
    _DEPTH_RANGE = (300.0, 30000.0)
    _MAX_BLUR_PX = 32.0

    @staticmethod
    def _shelf():
        """The bookshelf of Figures 1(b) and 1(c) (:func:`camcourse.scenes.bookshelf`), smaller and in grey.

        160 columns of books 18 to 26 columns wide, 0.7 m to 9 m away: eight
        depth layers, so that an update's blur (one convolution per layer,
        a third of the cost of RGB in grey) stays near 10 ms.
        """
        rgb, depth, book_depths, focus_book = scenes.bookshelf((96, 160), 700.0, 9000.0, (18, 27), seed=0)
        return rgb @ scenes.LUMA, depth, book_depths, focus_book

    def _validate(self, params):
        if params["focus_distance"] <= params["focal_length"]:
            raise ValueError(
                f"focus_distance must exceed focal_length ({params['focal_length']:g} mm), "
                f"got {params['focus_distance']:g} mm"
            )
        return params

    def _build(self):
        self.scene, self.depth, self.layer_depths, self.focus_book = self._shelf()
        # The scene is fixed: its layers are transformed once, and each update blurs them from that.
        self._layers = optics._DepthLayers(self.scene, self.depth, self._MAX_BLUR_PX)
        self.curve_depths = np.geomspace(*self._DEPTH_RANGE, 240)
        fig = self.fig
        ax = fig.add_axes([0.08, 0.12, 0.46, 0.58])
        ax.set_xscale("log")
        ax.set_xlim(self._DEPTH_RANGE[0] / 1000, self._DEPTH_RANGE[1] / 1000)
        # Fixed ticks and no minor ones: a log axis otherwise lays out dozens
        # of ticks on every redraw.
        ticks = [0.3, 0.5, 1, 2, 5, 10, 20]
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.tick_params(labelsize=10)
        ax.set_xlabel("object distance (m)", fontsize=10)
        ax.set_ylabel("blur diameter (mm)", fontsize=10)
        a = self.artists
        a["band"] = ax.axvspan(1.0, 2.0, color="tab:green", alpha=0.18, lw=0)
        a["sharp_band"] = ax.axvspan(1.0, 2.0, color="tab:green", alpha=0.35, lw=0)
        (a["curve"],) = ax.plot([], [], color="tab:blue", lw=1.5)
        (a["airy_line"],) = ax.plot(np.array(self._DEPTH_RANGE) / 1000, [0, 0], ls="--", color="tab:purple", lw=1.2)
        (a["total_curve"],) = ax.plot([], [], color="k", lw=1.5)
        (a["coc_line"],) = ax.plot(np.array(self._DEPTH_RANGE) / 1000, [0, 0], "k--", lw=0.8)
        (a["focus_line"],) = ax.plot([1, 1], [0, 1], color="tab:red", lw=0.8)
        (a["layers"],) = ax.plot([], [], "o", ms=4, color="tab:orange")
        # Direct labels instead of a legend (a legend is the costliest artist here).
        # Clipped to the axes (where it always is): an unclipped moving artist
        # could be anywhere, and every fixed one drawn after it, such as the
        # two-line key above the axes, would be redrawn with it on each update.
        a["coc_label"] = ax.text(
            0.99,
            0.0,
            "acceptable ",
            ha="right",
            va="bottom",
            fontsize=10,
            transform=ax.get_yaxis_transform(),
            clip_on=True,
        )
        ax.text(
            0.0,
            1.02,
            "blue: defocus, purple: diffraction, black: both;\ngreen: sharp by defocus alone, dark green: sharp",
            ha="left",
            va="bottom",
            fontsize=10,
            transform=ax.transAxes,
        )
        self.ax_curve = ax
        ax_img = fig.add_axes([0.57, 0.06, 0.42, 0.70])
        ax_img.set_axis_off()
        a["image"] = ax_img.imshow(
            self.scene, cmap="gray", vmin=0, vmax=1, interpolation="nearest", interpolation_stage="data"
        )
        a["title"] = fig.text(0.01, 0.985, "", va="top", fontsize=10, family="monospace")
        self.ax_image = ax_img

    def _compute(self):
        p = self.params
        f, n, s, c = p["focal_length"], p["f_number"], p["focus_distance"], p["coc"]
        near, far = optics.depth_of_field(f, n, s, c)
        pitch = p["sensor_width"] / self.scene.shape[1]
        self.values = {
            "aperture_diameter": optics.aperture_diameter(f, n),
            "exposure_ratio": optics.exposure_ratio(p["reference_f_number"], n),
            "dof_near": near,
            "dof_far": far,
            "hyperfocal": optics.hyperfocal_distance(f, n, c),
            "curve": optics.circle_of_confusion(f, n, s, self.curve_depths),
            "layer_depths": self.layer_depths,
            "layer_coc": optics.circle_of_confusion(f, n, s, self.layer_depths),
            "pixel_pitch": pitch,
            "airy_diameter": optics.airy_diameter(n, p["wavelength"]),
        }
        self.values["total_curve"] = optics.combined_blur(self.values["curve"], self.values["airy_diameter"])
        self.values["sharp_near"], self.values["sharp_far"] = optics.depth_of_field(
            f, n, s, c, wavelength=p["wavelength"]
        )
        # Blur circles wider than _MAX_BLUR_PX smear the small scene into a
        # uniform grey anyway, and cost a large convolution each: draw layers
        # beyond the depths where the blur reaches that size (the limits of
        # depth_of_field for that "acceptable" circle) as if they were there.
        near_cap, far_cap = optics.depth_of_field(f, n, s, self._MAX_BLUR_PX * pitch)
        # blur_by_depth of the depth map clipped to [near_cap, far_cap].
        self.values["image"] = self._layers.blur(f, n, s, pitch, near=near_cap, far=far_cap)
        self.values["layer_blur_px"] = self.values["layer_coc"] / pitch

    def _render(self):
        p, v, a = self.params, self.values, self.artists
        c = p["coc"]
        top = 8 * c
        self.ax_curve.set_ylim(0, top)
        a["curve"].set_data(self.curve_depths / 1000, v["curve"])
        a["coc_line"].set_ydata([c, c])
        a["coc_label"].set_y(c)
        a["focus_line"].set_data([p["focus_distance"] / 1000] * 2, [0, top])
        a["layers"].set_data(self.layer_depths / 1000, v["layer_coc"])
        a["airy_line"].set_ydata([v["airy_diameter"]] * 2)
        a["total_curve"].set_data(self.curve_depths / 1000, v["total_curve"])
        far = min(v["dof_far"], self._DEPTH_RANGE[1] * 10)
        _set_span(a["band"], v["dof_near"] / 1000, far / 1000)
        nothing_sharp = np.isnan(v["sharp_near"])
        sharp_far = min(v["sharp_far"], self._DEPTH_RANGE[1] * 10)
        _set_span(a["sharp_band"], *((1.0, 1.0) if nothing_sharp else (v["sharp_near"] / 1000, sharp_far / 1000)))
        a["image"].set_data(v["image"])
        if nothing_sharp:
            far_txt = "nothing (diffraction)"
        else:
            far_txt = "inf" if np.isinf(v["sharp_far"]) else f"{v['sharp_far'] / 1000:.2f} m"
            far_txt = f"{v['sharp_near'] / 1000:.2f} m - {far_txt}"
        # Short texts: every glyph is re-rendered on each redraw.
        a["title"].set_text(
            f"{p['focal_length']:.0f} mm f/{p['f_number']:.3g}: a = {v['aperture_diameter']:.1f} mm, "
            f"exposure x{v['exposure_ratio']:.3g} vs f/{p['reference_f_number']:g}, "
            f"Airy {v['airy_diameter'] * 1000:.0f} um\n"
            f"focus {p['focus_distance'] / 1000:.2f} m, c = {c:g} mm: sharp {far_txt}\n"
            f"(defocus alone: H = {v['hyperfocal'] / 1000:.1f} m)"
        )

    def _make_controls(self):
        return {
            "f_number": _log_slider("f-number n", self.params["f_number"], 1.4, 32, ".2g"),
            "focus_distance": _log_slider("focus (mm)", self.params["focus_distance"], 300, 20000, ".4g"),
            "focal_length": _slider("focal length (mm)", self.params["focal_length"], 18, 135, 1, ".0f"),
        }
