"""The calibration explorer (§2.2, App. C, eq. (4)): linear and refined calibration of one synthetic
view, its residuals and the parameters' uncertainty.
"""

from __future__ import annotations

import textwrap

import numpy as np

from .. import calibration, imaging, targets
from .._validate import DegenerateConfigurationError
from ._base import Explorer, _choice, _integer, _real, _slider


def _cell(x, fmt, width):
    """``x`` right-aligned in ``width`` characters; too long a number falls back to 2 digits."""
    text = format(x, fmt)
    return f"{text if len(text) <= width else format(x, '.2g'):>{width}s}"


def _std_cell(x):
    """A standard deviation in 6 characters (``.2g``, without the exponent forms that need 7)."""
    if np.isfinite(x) and x < 1e-3:
        return "<0.001"  # only for exact data, where the std is rounding noise
    if np.isfinite(x) and x >= 99.5:
        return f"{x:6.0f}" if x < 1e6 else f"{x:6.0e}"
    return f"{x:6.2g}"


class CalibrationExplorer(Explorer):
    """Linear (App. C) and refined (eq. (4)) calibration of one synthetic view (§2.2).

    A known camera with distortion photographs a target; Gaussian pixel noise
    (seeded) is added to the projections. :func:`camcourse.calibration.linear_calibration`
    gives ``p0`` (no distortion) and :func:`camcourse.calibration.calibrate`
    refines all twelve parameters with their standard deviations. A planar
    target makes the single-view problem degenerate (§2.2, Setup): the
    :class:`~camcourse.DegenerateConfigurationError` is caught and its message
    drawn in the figure. After a move of the noise or points slider the
    refinement starts from the previous fit of the same target, which
    reaches the same optimum (to the solver's tolerances) in fewer iterations.

    Parameters
    ----------
    noise : float in [0, 10]
        Standard deviation of the pixel noise, pixels.
    n_points : int in [6, 108]
        How many target points are used (a seeded random subset).
    target : {"3-D", "planar"}
        :func:`camcourse.targets.two_plane_target` ``((9, 6))`` or
        :func:`camcourse.targets.checkerboard` ``((12, 9))``; both have 108 corners.
    seed : int >= 0
        Seed of the noise and of the subset; the same seed gives the same draw,
        so moving the noise slider scales one fixed noise pattern.

    ``values``: ``truth`` (Camera), ``W``, ``xi`` (measured pixels), ``linear``
    (Camera or None), ``result`` (CalibrationResult or None), ``error``
    (message or None), ``rms_linear`` (reprojection rms of the linear camera),
    ``rms``, ``std`` (12,).

    Examples
    --------
    >>> ex = CalibrationExplorer(noise=0.5, target="3-D")
    >>> res = ex.values["result"]
    >>> bool(0.6 < res.rms < 0.8), bool(ex.values["rms_linear"] > res.rms)   # rms ~ sqrt(2) sigma
    (True, True)
    >>> ex.update(target="planar").values["error"].startswith("DegenerateConfigurationError")
    True
    """

    TRUTH_INTRINSICS = {"pi": (322.0, 238.0), "s": (800.0, 790.0), "k": (-0.25, 0.08)}
    IMAGE_SIZE = (640, 480)
    N_MAX = 108
    _defaults = {"noise": 0.5, "n_points": 108, "target": "3-D", "seed": 0}
    _checks = {
        "noise": _real("noise", 0.0, 10.0),
        "n_points": _integer("n_points", 6, N_MAX),
        "target": _choice("target", ("3-D", "planar")),
        "seed": _integer("seed", 0, 2**32 - 1),
    }

    @classmethod
    def _truth(cls, target):
        if target == "3-D":
            W = targets.two_plane_target((9, 6), square=1.0)
            cam = imaging.look_at([12.0, -3.0, -12.0], [4.0, 2.5, -4.0], **cls.TRUTH_INTRINSICS)
        else:
            W = targets.checkerboard((12, 9), square=1.0)
            cam = imaging.look_at([9.0, -3.0, -13.0], [5.5, 4.0, 0.0], **cls.TRUTH_INTRINSICS)
        return W, cam

    def _build(self):
        fig, a = self.fig, self.artists
        Wd, Hd = self.IMAGE_SIZE
        ax = fig.add_axes([0.05, 0.12, 0.34, 0.7])
        ax.set_xlim(0, Wd)
        ax.set_ylim(Hd, 0)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        ax.set_title("measured (.), linear (x), refined (+)", fontsize=7)
        ax.set_xticks([0, 320, 640])
        ax.set_yticks([0, 240, 480])
        (a["measured"],) = ax.plot([], [], ".", ms=3, color="k")
        (a["linear_proj"],) = ax.plot([], [], "x", ms=3, color="tab:orange")
        (a["refined_proj"],) = ax.plot([], [], "+", ms=4, color="tab:blue")
        self.ax_image = ax
        axr = fig.add_axes([0.45, 0.12, 0.2, 0.6])
        axr.set_aspect("equal")
        axr.set_xticks([])
        axr.set_yticks([])
        axr.axhline(0, color="0.8", lw=0.5)
        axr.axvline(0, color="0.8", lw=0.5)
        a["res_linear"] = axr.scatter([], [], s=4, color="tab:orange")
        a["res_refined"] = axr.scatter([], [], s=4, color="tab:blue")
        (a["noise_circle"],) = axr.plot([], [], color="k", lw=0.6, ls=":")
        self.ax_residuals = axr
        a["table"] = fig.text(0.68, 0.86, "", va="top", fontsize=7, family="monospace")
        a["error"] = fig.text(0.68, 0.3, "", va="top", fontsize=7, color="tab:red", wrap=False)
        a["label"] = fig.text(0.02, 0.98, "", va="top", fontsize=8, family="monospace")
        self._circle = np.c_[np.cos(np.linspace(0, 2 * np.pi, 64)), np.sin(np.linspace(0, 2 * np.pi, 64))]

    def _compute(self):
        p = self.params
        W_all, truth = self._truth(p["target"])
        rng = np.random.default_rng(p["seed"])
        order = rng.permutation(W_all.shape[0])[: p["n_points"]]
        z = rng.standard_normal((W_all.shape[0], 2))[order]
        W = W_all[order]
        xi = truth.project(W) + p["noise"] * z
        v = {
            "truth": truth,
            "W": W,
            "xi": xi,
            "linear": None,
            "result": None,
            "error": None,
            "rms_linear": np.nan,
            "rms": np.nan,
            "std": np.full(12, np.nan),
        }
        try:
            v["linear"] = calibration.linear_calibration(W, xi)
            v["rms_linear"] = calibration.reprojection_error(v["linear"], W, xi) ** 0.5
            v["result"] = self._refine(W, xi, v["linear"])
            v["rms"], v["std"] = v["result"].rms, np.asarray(v["result"].std)
        except (DegenerateConfigurationError, calibration.ConvergenceError) as exc:
            v["error"] = f"{type(exc).__name__}: {exc}"
        self.values = v

    def _refine(self, W, xi, linear):
        """:func:`~camcourse.calibration.calibrate` from the previous fit of this target, else from ``linear``.

        A slider move changes the noise or the subset a little, so the last
        optimum (same target and seed) is a closer start than the linear
        camera, whose zero distortion is far off: about half the
        Levenberg-Marquardt iterations, to the same optimum within the
        solver's tolerances (as close to a fit converged far tighter as the
        fit from ``linear`` is, tests/test_widgets.py). A start that fails
        falls back to ``linear``.
        """
        key = (self.params["target"], self.params["seed"])
        previous = self.values.get("result") if getattr(self, "_fitted", None) == key else None
        result = None
        if previous is not None:
            try:
                result = calibration.calibrate(W, xi, initial=previous.camera)
            except (ValueError, DegenerateConfigurationError, calibration.ConvergenceError):
                result = None
        if result is None:
            result = calibration.calibrate(W, xi, initial=linear)
        self._fitted = key
        return result

    def _render(self):
        p, v, a = self.params, self.values, self.artists
        a["measured"].set_data(*v["xi"].T)
        empty = np.empty((0, 2))
        lin, res = v["linear"], v["result"]
        lin_proj = lin.project(v["W"]) if lin is not None else empty
        ref_proj = res.camera.project(v["W"]) if res is not None else empty
        a["linear_proj"].set_data(*lin_proj.T)
        a["refined_proj"].set_data(*ref_proj.T)
        res_lin = lin_proj - v["xi"] if lin is not None else empty
        res_ref = np.asarray(res.residuals) if res is not None else empty
        a["res_linear"].set_offsets(res_lin)
        a["res_refined"].set_offsets(res_ref)
        # Residual axes: big enough for the linear fit's distortion misfit, and
        # for the noise circle of radius 2 sigma.
        need = max(
            2.5 * p["noise"], np.abs(res_lin).max() if res_lin.size else 0, np.abs(res_ref).max() if res_ref.size else 0
        )
        # Limits in steps, so that most updates keep the ticks (cheaper redraws).
        span = next(
            (x for x in (0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000) if x >= 1.05 * need),
            float(f"{1.05 * need:.1e}"),
        )
        self.ax_residuals.set_xlim(-span, span)
        self.ax_residuals.set_ylim(span, -span)
        # The extent goes into the title instead of tick labels: one short text
        # to lay out per redraw instead of six, which keeps the update under 50 ms.
        self.ax_residuals.set_title(f"residuals (px), box = ±{span:g}\nlinear, refined", fontsize=6.5)
        a["noise_circle"].set_data(*(2 * p["noise"] * self._circle).T)
        truth = v["truth"].to_vector()
        names = ["pi1", "pi2", "s1", "s2", "k1", "k2"]
        # Fixed-width columns, each preceded by a space so that no number can run
        # into its neighbour; the table must end inside the figure (x < 0.95).
        rows = [f"{'':4s} {'truth':>6s} {'linear':>7s} {'refined':>7s} {'± std':>6s}"]
        lin_vec = lin.to_vector() if lin is not None else np.full(12, np.nan)
        ref_vec = res.camera.to_vector() if res is not None else np.full(12, np.nan)
        for j, name in zip(range(6, 12), names):
            fmt = ".3f" if j >= 10 else ".1f"
            rows.append(
                f"{name:4s} {_cell(truth[j], fmt, 6)} {_cell(lin_vec[j], fmt, 7)} "
                f"{_cell(ref_vec[j], fmt, 7)} {_std_cell(v['std'][j])}"
            )
        rows.append(f"rms {'':7s} {_cell(v['rms_linear'], '.2f', 7)} {_cell(v['rms'], '.2f', 7)} px")
        a["table"].set_text("\n".join(rows))
        a["error"].set_text(textwrap.fill(v["error"], 40) if v["error"] else "")
        a["label"].set_text(f"{p['target']} target  N = {p['n_points']}  sigma = {p['noise']:.2f} px")

    def _make_controls(self):
        import ipywidgets as w

        p = self.params
        return {
            "noise": _slider("noise (px)", p["noise"], 0.0, 3.0, 0.05),
            "n_points": w.IntSlider(
                value=p["n_points"],
                min=8,
                max=self.N_MAX,
                step=1,
                description="points",
                style={"description_width": "initial"},
            ),
            "target": w.ToggleButtons(
                options=["3-D", "planar"],
                value=p["target"],
                description="target",
                style={"description_width": "initial", "button_width": "60px"},
            ),
        }
