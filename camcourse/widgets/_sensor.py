"""The sensor explorer (App. A, Figures 9 and 10): exposure time, gain (ISO), aperture, noise and clipping."""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import optics, scenes, sensor
from ._base import Explorer, _integer, _log_slider, _real


class SensorExplorer(Explorer):
    """Exposure time, gain (ISO), aperture and light: the simulated frame (App. A, Figures 9 and 10).

    The scene is a test chart of relative reflectance in [0, 1]; the photon
    flux on a pixel is ``brightness * reflectance / n^2`` photons per second
    (the aperture area goes as ``1 / n^2``, the same law as
    :func:`camcourse.optics.exposure_ratio`). The frame comes from
    :meth:`camcourse.sensor.Sensor.capture` with a fixed seed, so the same
    settings give the same frame.

    Parameters
    ----------
    exposure_time : float in (0, 60]
        Seconds.
    iso : float in [25, 102400]
        Gain setting (:attr:`camcourse.sensor.Sensor.iso`).
    f_number : float in [1, 64]
    brightness : float in (0, 1e10]
        Photons per pixel per second from a white patch through an f/1 lens.
    seed : int >= 0

    Shown: the frame (black level subtracted, scaled to the converter's
    range), its histogram in DN, and on a grey patch the measured and the
    predicted (:meth:`~camcourse.sensor.Sensor.snr`) signal-to-noise ratio,
    and the fraction of clipped (saturated) pixels.

    ``values``: ``frame`` (DN), ``mean_dn`` (grey patch, black subtracted),
    ``snr`` (measured on the patch), ``snr_predicted``, ``clipped_fraction``,
    ``hist`` and ``edges``.

    Examples
    --------
    >>> ex = SensorExplorer(exposure_time=1 / 15, iso=1600, f_number=8, brightness=1e6)
    >>> noisy = ex.values["snr_predicted"]
    >>> clean = ex.update(exposure_time=1.0, iso=100).values["snr_predicted"]   # Figure 9
    >>> bool(clean > 3 * noisy)
    True
    """

    _defaults = {"exposure_time": 1 / 30, "iso": 400.0, "f_number": 8.0, "brightness": 1e7, "seed": 0}
    _checks = {
        "exposure_time": _real("exposure_time", 0.0, 60.0, lo_open=True),
        "iso": _real("iso", 25.0, 102400.0),
        "f_number": _real("f_number", 1.0, 64.0),
        "brightness": _real("brightness", 0.0, 1e10, lo_open=True),
        "seed": _integer("seed", 0, 2**32 - 1),
    }
    ISOS = (100, 200, 400, 800, 1600, 3200, 6400)
    F_STOPS = (1.4, 2.0, 2.8, 4.0, 5.6, 8.0, 11.0, 16.0, 22.0)
    _BINS = 128

    def _build(self):
        self.sensor_base = sensor.Sensor()
        self.chart, self.patch, self.patch_level = scenes.grey_chart()
        fig, a = self.fig, self.artists
        ax = fig.add_axes([0.02, 0.08, 0.5, 0.72])
        ax.set_axis_off()
        a["frame"] = ax.imshow(
            np.zeros_like(self.chart), cmap="gray", vmin=0, vmax=1, interpolation="nearest", interpolation_stage="data"
        )
        r, c = self.patch
        ax.plot(
            [c.start, c.stop, c.stop, c.start, c.start],
            [r.start, r.start, r.stop, r.stop, r.start],
            color="tab:red",
            lw=0.8,
        )
        self.ax_frame = ax
        axh = fig.add_axes([0.6, 0.16, 0.37, 0.62])
        max_dn = self.sensor_base.max_dn
        self.edges = np.linspace(0, max_dn + 1, self._BINS + 1)
        a["hist"] = axh.stairs(np.zeros(self._BINS), self.edges, fill=True, color="tab:blue", alpha=0.7)
        a["saturation"] = axh.axvline(max_dn, color="tab:red", lw=0.8, ls="--")
        axh.set_xlim(0, max_dn + 1)
        # Counts on a fixed linear axis without labels: the shape is what
        # matters, and a log axis would re-lay out its ticks on every redraw.
        axh.set_ylim(0, self.chart.size / 12)
        axh.set_yticks([])
        axh.set_xticks([0, 1024, 2048, 3072, 4096])
        axh.set_xlabel("DN", fontsize=7)
        axh.tick_params(labelsize=6)
        axh.set_title("histogram (dashed: saturation)", fontsize=7)
        self.ax_hist = axh
        a["label"] = fig.text(0.02, 0.98, "", va="top", fontsize=8, family="monospace")

    def _compute(self):
        p = self.params
        s = dataclasses.replace(self.sensor_base, iso=p["iso"])
        flux = p["brightness"] * self.chart / optics.exposure_ratio(1.0, p["f_number"])
        # capture's exact default: on this small chart it costs under 1 ms, so
        # the fast path (exact=False) would buy nothing against the 50 ms budget.
        frame = s.capture(flux, p["exposure_time"], rng=np.random.default_rng(p["seed"]))
        patch = frame[self.patch].astype(np.float64) - s.black_level
        patch_flux = p["brightness"] * self.patch_level / optics.exposure_ratio(1.0, p["f_number"])
        std = patch.std(ddof=1)
        hist = np.bincount(
            np.minimum((frame.ravel() * (self._BINS / (s.max_dn + 1))).astype(int), self._BINS - 1),
            minlength=self._BINS,
        )
        self.values = {
            "sensor": s,
            "frame": frame,
            "mean_dn": float(patch.mean()),
            "snr": float(patch.mean() / std) if std > 0 else np.inf,
            "snr_predicted": float(s.snr(patch_flux, p["exposure_time"])),
            "clipped_fraction": float(np.mean(frame >= min(s.saturation_dn, s.max_dn))),
            "hist": hist,
            "edges": self.edges,
        }

    def _render(self):
        p, v, a = self.params, self.values, self.artists
        s = v["sensor"]
        a["frame"].set_data((v["frame"] - s.black_level) / (s.max_dn - s.black_level))
        a["hist"].set_data(v["hist"])
        a["saturation"].set_xdata([s.saturation_dn] * 2)
        a["label"].set_text(
            f"t = {p['exposure_time']:.3g} s  ISO {p['iso']:.0f}  f/{p['f_number']:.3g}  "
            f"brightness {p['brightness']:.3g}\n"
            f"grey patch: {v['mean_dn']:.0f} DN above black   SNR {v['snr']:.1f} "
            f"(predicted {v['snr_predicted']:.1f})   clipped {100 * v['clipped_fraction']:.1f}%"
        )

    def _make_controls(self):
        import ipywidgets as w

        p = self.params
        style = {"description_width": "initial"}
        iso = min(self.ISOS, key=lambda x: abs(np.log(x / p["iso"])))
        stop = min(self.F_STOPS, key=lambda x: abs(np.log(x / p["f_number"])))
        return {
            "exposure_time": _log_slider("exposure (s)", p["exposure_time"], 1e-3, 1.0),
            "iso": w.SelectionSlider(options=self.ISOS, value=iso, description="ISO", style=style),
            "f_number": w.SelectionSlider(options=self.F_STOPS, value=stop, description="f-number", style=style),
            "brightness": _log_slider("brightness", p["brightness"], 1e4, 1e8),
        }

    def _control_values(self):
        out = super()._control_values()
        # SelectionSliders only hold their listed stops: leave them where they are
        # when update() is given an off-list value.
        for name, stops in (("iso", self.ISOS), ("f_number", self.F_STOPS)):
            if name in out and out[name] not in stops:
                del out[name]
        return out
