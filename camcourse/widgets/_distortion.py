"""The distortion explorer (§1.2, §2.1, Figure 3): pincushion and barrel distortion of a grid and a
checkerboard, and the smaller-sensor remedy.
"""

from __future__ import annotations

import numpy as np

from .. import distortion, optics
from ._base import Explorer, _polyline, _real, _slider, _vector


class DistortionExplorer(Explorer):
    """Radial distortion of a grid and a checkerboard, and the smaller-sensor remedy (§1.2, §2.1, Figure 3).

    The lens is fixed; its full image circle is used by a sensor whose half
    field is ``half_field`` canonical units (0.6 x 0.4: a 23.6 x 15.8 mm sensor
    behind an 20 mm lens, as on the D200 of Figure 1). A sensor ``crop``
    times smaller (the notes' "1/2 inch" sensor is about 3.7) sees only the
    centre of that field, with the same number of pixels, ``resolution``.

    Parameters
    ----------
    k1, k2 : float in [-1, 1]
        Distortion coefficients of ``delta(r) = 1 + k1 r^2 + k2 r^4``.
    crop : float in [1, 10]
        Sensor crop factor.
    half_field : (2,) array
        Half width and half height of the full-size sensor, canonical units.
    resolution : (2,) array
        Sensor size in pixels (columns, rows).

    Shown: the distorted grid (over the undistorted one, dashed) and a
    checkerboard photographed through the lens: each pixel ``xi`` shows the
    board at ``x = d^-1(S^-1 (xi - pi))`` (:func:`camcourse.distortion.undistort`);
    pixels that no scene point reaches (beyond the radius where barrel
    distortion folds over) are left blank.

    ``values``: ``kind`` (``"pincushion"``, ``"barrel"``, ``"mixed"`` or
    ``"none"``: the sign of ``delta(r) - 1`` over the sensor), ``max_displacement``
    (pixels, the largest ``|d(x) - x|`` on the sensor), ``corner_radius``
    (canonical radius of the sensor's corner), ``s`` (pixels per canonical unit).

    Examples
    --------
    At the corner, radius ``|(0.6, 0.4)| = 0.721``, a point moves out by
    ``k1 r^3 = 0.075`` canonical units, 37.5 pixels at 500 pixels per unit; a
    sensor 3.7 times smaller (the notes' "1/2 inch") sees ``3.7^2`` times less:

    >>> ex = DistortionExplorer(k1=0.2, k2=0.0)
    >>> ex.values["kind"], round(ex.values["max_displacement"], 2)
    ('pincushion', 37.5)
    >>> round(ex.update(crop=3.7).values["max_displacement"], 2)
    2.74
    >>> ex.update(k1=-0.2).values["kind"]
    'barrel'
    """

    _defaults = {"k1": 0.2, "k2": 0.0, "crop": 1.0, "half_field": (0.6, 0.4), "resolution": (600, 400)}
    _checks = {
        "k1": _real("k1", -1.0, 1.0),
        "k2": _real("k2", -1.0, 1.0),
        "crop": _real("crop", 1.0, 10.0),
        "half_field": _vector("half_field", 2),
        "resolution": _vector("resolution", 2),
    }
    _GRID = (13, 9)  # lines across and down the sensor
    _SQUARES = (12, 8)  # checkerboard cells across the sensor
    _IMAGE = (96, 144)  # rendered checkerboard pixels (rows, columns): 12 per cell

    def _validate(self, params):
        if np.any(params["half_field"] <= 0) or np.any(params["resolution"] < 2):
            raise ValueError(
                "half_field must be positive and resolution at least (2, 2), got "
                f"{params['half_field'].tolist()} and {params['resolution'].tolist()}"
            )
        return params

    def _geometry(self):
        p = self.params
        half = p["half_field"] / p["crop"]  # canonical half extent of the sensor
        res = p["resolution"]
        s = res[0] / (2 * half[0])  # square pixels
        pi = (res - 1) / 2
        return half, s, pi

    def _build(self):
        fig = self.fig
        a = self.artists
        W, H = self.params["resolution"]
        self.ax_grid = fig.add_axes([0.04, 0.1, 0.44, 0.72])
        self.ax_board = fig.add_axes([0.53, 0.1, 0.44, 0.72])
        for ax, title in ((self.ax_grid, "grid"), (self.ax_board, "checkerboard")):
            ax.set_xlim(-0.5 - 0.12 * W, W - 0.5 + 0.12 * W)
            ax.set_ylim(H - 0.5 + 0.12 * H, -0.5 - 0.12 * H)  # rows grow downwards
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(title, fontsize=8)
        border = np.array([[-0.5, -0.5], [W - 0.5, -0.5], [W - 0.5, H - 0.5], [-0.5, H - 0.5], [-0.5, -0.5]])
        self.ax_grid.plot(*border.T, color="0.3", lw=0.8)
        self.ax_board.plot(*border.T, color="0.3", lw=0.8)
        (a["reference"],) = self.ax_grid.plot([], [], color="0.7", lw=0.6, ls="--")
        (a["grid"],) = self.ax_grid.plot([], [], color="tab:blue", lw=1.0)
        a["board"] = self.ax_board.imshow(
            np.zeros(self._IMAGE),
            cmap="gray",
            vmin=0,
            vmax=1,
            extent=(-0.5, W - 0.5, H - 0.5, -0.5),
            interpolation="nearest",
            interpolation_stage="data",
        )
        a["label"] = fig.text(0.02, 0.97, "", va="top", fontsize=9, family="monospace")
        # Sample points of the grid lines, in units of the sensor's half extent.
        nx, ny = self._GRID
        t = np.linspace(-1, 1, 60)
        lines = [np.c_[np.full_like(t, u), t] for u in np.linspace(-1, 1, nx)]
        lines += [np.c_[t, np.full_like(t, v)] for v in np.linspace(-1, 1, ny)]
        self._unit_grid = _polyline(lines)
        rows, cols = self._IMAGE
        self._unit_pixels = np.stack(
            np.meshgrid((np.arange(cols) + 0.5) / cols * 2 - 1, (np.arange(rows) + 0.5) / rows * 2 - 1), axis=-1
        )

    def _compute(self):
        p = self.params
        k = np.array([p["k1"], p["k2"]])
        half, s, pi = self._geometry()
        x_grid = self._unit_grid * half
        ok = np.isfinite(x_grid[:, 0])
        y_grid = np.full_like(x_grid, np.nan)
        y_grid[ok] = distortion.distort(x_grid[ok], k)
        # Radial displacement |r (delta(r) - 1)| over the radii the sensor covers.
        r_corner = float(np.hypot(*half))
        r = np.linspace(0, r_corner, 512)
        shift = r * (distortion.radial_factor(r, k) - 1)
        tol = 1e-12 * r_corner
        kind = (
            "mixed"
            if (shift > tol).any() and (shift < -tol).any()
            else "pincushion"
            if (shift > tol).any()
            else "barrel"
            if (shift < -tol).any()
            else "none"
        )
        # The photographed board: pull each pixel back through d^-1. Beyond the
        # fold-over radius of d no scene point lands, so those pixels stay blank.
        y_pix = self._unit_pixels * half
        rho = np.hypot(y_pix[..., 0], y_pix[..., 1])
        r_max = distortion.max_radius(k)
        rho_lim = r_max * float(distortion.radial_factor(r_max, k)) if np.isfinite(r_max) else np.inf
        valid = rho < rho_lim * (1 - 1e-9)
        x_pix = np.full_like(y_pix, np.nan)
        x_pix[valid] = distortion.undistort(y_pix[valid], k)
        cell = 2 * half / np.array(self._SQUARES)
        idx = np.floor(x_pix[valid] / cell).astype(int)
        board = np.full(self._IMAGE, np.nan)
        board[valid] = np.where((idx[:, 0] + idx[:, 1]) % 2 == 0, 0.9, 0.1)
        self.values = {
            "kind": kind,
            "max_displacement": float(np.max(np.abs(shift)) * s),
            "corner_radius": r_corner,
            "s": s,
            "pi": pi,
            "fold_radius": r_max,
            "grid_pixels": y_grid * s + pi,
            "reference_pixels": x_grid * s + pi,
            "board": board,
            "blank_fraction": float(1 - valid.mean()),
        }

    def _render(self):
        p, v, a = self.params, self.values, self.artists
        a["grid"].set_data(*v["grid_pixels"].T)
        a["reference"].set_data(*v["reference_pixels"].T)
        a["board"].set_data(v["board"])
        fov = np.degrees(optics.field_of_view(2 * p["half_field"][0] / p["crop"], 1.0))
        a["label"].set_text(
            f"k1 = {p['k1']:+.3f}  k2 = {p['k2']:+.3f}  crop {p['crop']:.2f}x   -> {v['kind']}\n"
            f"max displacement {v['max_displacement']:.1f} px of {p['resolution'][0]:.0f}   "
            f"corner radius {v['corner_radius']:.3f}   horizontal field of view {fov:.1f} deg"
        )

    def _make_controls(self):
        return {
            "k1": _slider("k1", self.params["k1"], -0.5, 0.5, 0.01, ".2f"),
            "k2": _slider("k2", self.params["k2"], -0.3, 0.3, 0.01, ".2f"),
            "crop": _slider("sensor crop", self.params["crop"], 1.0, 4.0, 0.05, ".2f"),
        }
