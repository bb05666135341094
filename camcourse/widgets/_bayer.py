"""The Bayer explorer (App. A, Figure 11): a Bayer mosaic, its demosaicing and the artefacts
against a 3-sensor image.
"""

from __future__ import annotations

import numpy as np

from .. import color, scenes
from ._base import Explorer, _choice, _image_bytes, _integer


class BayerExplorer(Explorer):
    """A Bayer mosaic, its demosaicing, and the artefacts against a 3-sensor image (App. A, Figure 11).

    The 3-sensor camera records all three colours at every pixel; the Bayer
    camera records one (:func:`camcourse.color.bayer_mosaic`) and interpolates
    the other two (:func:`camcourse.color.demosaic_bilinear` or
    :func:`camcourse.color.demosaic_malvar`). Both sensors are taken as
    noise-free here, so every difference is due to the mosaic.

    Parameters
    ----------
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
    method : {"bilinear", "malvar"}
    zoom : int in [1, 8]
        Magnification of the central crop shown.

    Shown: the mosaic (each pixel in its filter's colour), the reconstruction,
    and the absolute error against the 3-sensor image (x4). ``values``:
    ``mosaic``, ``reconstruction``, ``error`` (full images), ``psnr`` (dB over
    the whole image), ``psnr_detail`` (the grey zone plate, top half),
    ``psnr_colour`` (the saturated colour edges, bottom half), ``crop`` (the
    slices shown).

    Malvar's interpolation borrows the detail of the measured channel for the
    missing ones, which is exact where the colours vary together (grey
    detail) and overshoots where they do not (saturated colour edges):

    Examples
    --------
    >>> ex = BayerExplorer(method="bilinear")
    >>> b = ex.values["psnr_detail"], ex.values["psnr_colour"]
    >>> m = ex.update(method="malvar").values["psnr_detail"], ex.values["psnr_colour"]
    >>> bool(m[0] > b[0] + 5), bool(m[1] < b[1])
    (True, True)
    """

    _defaults = {"pattern": "RGGB", "method": "bilinear", "zoom": 1}
    _checks = {
        "pattern": _choice("pattern", color.PATTERNS),
        "method": _choice("method", ("bilinear", "malvar")),
        "zoom": _integer("zoom", 1, 8),
    }
    _DEMOSAIC = {"bilinear": color.demosaic_bilinear, "malvar": color.demosaic_malvar}
    # The grey zone plate (top half) and the saturated colour edges (bottom half).
    _DETAIL = (slice(0, 48), slice(None))
    _COLOUR = (slice(48, None), slice(None))

    def _build(self):
        self.rgb = scenes.colour_chart()
        fig, a = self.fig, self.artists
        blank = np.zeros_like(self.rgb)
        titles = ("Bayer mosaic", "demosaiced", "|error| x4 vs 3-sensor")
        self.axes = []
        for i, (name, title) in enumerate(zip(("mosaic", "reconstruction", "error"), titles)):
            ax = fig.add_axes([0.01 + 0.33 * i, 0.05, 0.31, 0.72])
            ax.set_axis_off()
            ax.set_title(title, fontsize=8)
            a[name] = ax.imshow(blank, interpolation="nearest", interpolation_stage="data")
            # The limits stay those of the whole image: a zoomed crop is drawn
            # magnified over the same frame, so a zoom redraws only the images.
            ax.set_autoscale_on(False)
            self.axes.append(ax)
        a["label"] = fig.text(0.02, 0.98, "", va="top", fontsize=8, family="monospace")

    def _compute(self):
        p = self.params
        raw = color.bayer_mosaic(self.rgb, p["pattern"])
        masks = color.bayer_masks(raw.shape, p["pattern"])
        recon = self._DEMOSAIC[p["method"]](raw, p["pattern"])
        H, W = raw.shape
        h, w = max(2, H // p["zoom"]), max(2, W // p["zoom"])
        crop = (slice((H - h) // 2, (H - h) // 2 + h), slice((W - w) // 2, (W - w) // 2 + w))
        self.values = {
            "mosaic": raw,
            "mosaic_rgb": masks * raw[..., None],
            "reconstruction": recon,
            "error": np.abs(recon - self.rgb),
            "psnr": color.psnr(recon, self.rgb, 1.0),
            "psnr_detail": color.psnr(recon[self._DETAIL], self.rgb[self._DETAIL], 1.0),
            "psnr_colour": color.psnr(recon[self._COLOUR], self.rgb[self._COLOUR], 1.0),
            "crop": crop,
        }

    def _render(self):
        p, v, a = self.params, self.values, self.artists
        crop = v["crop"]
        a["mosaic"].set_data(_image_bytes(np.clip(v["mosaic_rgb"][crop], 0, 1)))
        a["reconstruction"].set_data(_image_bytes(np.clip(v["reconstruction"][crop], 0, 1)))
        a["error"].set_data(_image_bytes(np.clip(4 * v["error"][crop], 0, 1)))
        h, w = v["mosaic"][crop].shape
        H, W = v["mosaic"].shape
        half = 0.5 * min(W / w, H / h) * np.array([w, h])  # square pixels, centred in the frame
        centre = (np.array([W, H]) - 1) / 2
        for name in ("mosaic", "reconstruction", "error"):
            a[name].set_extent((centre[0] - half[0], centre[0] + half[0], centre[1] + half[1], centre[1] - half[1]))
        a["label"].set_text(
            f"pattern {p['pattern']}  {p['method']}  zoom x{p['zoom']}   PSNR against the "
            f"3-sensor image: {v['psnr']:.1f} dB\n(grey detail {v['psnr_detail']:.1f} dB, "
            f"saturated colour edges {v['psnr_colour']:.1f} dB)"
        )

    def _make_controls(self):
        import ipywidgets as w

        p = self.params
        style = {"description_width": "initial"}
        return {
            "pattern": w.Dropdown(options=list(color.PATTERNS), value=p["pattern"], description="pattern", style=style),
            "method": w.ToggleButtons(
                options=["bilinear", "malvar"], value=p["method"], description="method", style=style
            ),
            "zoom": w.IntSlider(value=p["zoom"], min=1, max=8, description="zoom", style=style),
        }
