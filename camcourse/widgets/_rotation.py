"""The rotation explorer (App. B, Figures 12 and 13): Rodrigues' construction and the half-open rotation ball."""

from __future__ import annotations

import numpy as np

from .. import rotation
from ._base import Explorer, _polyline, _real, _slider, _vector


def _house():
    """Edges of a small asymmetric house (a box with a roof and a door), so orientation shows."""
    b = (
        np.array(
            [
                [0, 0, 0],
                [1, 0, 0],
                [1, 0.7, 0],
                [0, 0.7, 0],
                [0, 0, 0.6],
                [1, 0, 0.6],
                [1, 0.7, 0.6],
                [0, 0.7, 0.6],
                [0, 0.35, 0.95],
                [1, 0.35, 0.95],
            ]
        )
        * 0.5
    )
    edges = [
        (0, 1),
        (1, 2),
        (2, 3),
        (3, 0),
        (4, 5),
        (5, 6),
        (6, 7),
        (7, 4),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
        (4, 8),
        (7, 8),
        (5, 9),
        (6, 9),
        (8, 9),
    ]
    door = np.array([[0.4, 0, 0], [0.4, 0, 0.35], [0.6, 0, 0.35], [0.6, 0, 0]]) * 0.5
    return _polyline([b[list(e)] for e in edges] + [door]) + np.array([-0.25, 0.3, 0.1])


def _axes_cross(ax, length, names):
    """Thin coordinate axes through the origin of a 3-D axes, labelled at their positive ends."""
    for i, name in enumerate(names):
        e = np.zeros((2, 3))
        e[0, i], e[1, i] = -length, length
        ax.plot(*e.T, color="0.6", lw=0.6)
        # Below the lines, so that it stays in the live picture's background (see CameraExplorer).
        ax.text(*(1.05 * e[1]), name, color="0.4", fontsize=7, zorder=1)


def _sphere_wires(radius, n_lat=5, n_lon=8, samples=49):
    t = np.linspace(0, 2 * np.pi, samples)
    wires = []
    for lat in np.linspace(-np.pi / 2, np.pi / 2, n_lat + 2)[1:-1]:
        wires.append(np.c_[np.cos(lat) * np.cos(t), np.cos(lat) * np.sin(t), np.full_like(t, np.sin(lat))])
    for lon in np.linspace(0, np.pi, n_lon, endpoint=False):
        wires.append(np.c_[np.cos(t) * np.cos(lon), np.cos(t) * np.sin(lon), np.sin(t)])
    return _polyline(wires) * radius


class RotationExplorer(Explorer):
    """Rodrigues' formula and the half-open rotation ball (App. B, Figures 12 and 13).

    Parameters
    ----------
    azimuth : float in [-pi, pi]
        Azimuth of the axis ``u`` in the x-y plane, radians.
    elevation : float in [-pi/2, pi/2]
        Elevation of ``u`` above the x-y plane, radians.
    angle : float in [0, 2 pi]
        Rotation angle ``theta``; ``r = theta u``. Within 1e-9 of pi it is
        snapped to pi exactly, so that a slider can reach the sphere.
    p : (3,) array
        The point of the derivation.

    Left: the derivation of Figure 13, ``a = u u^T p`` (along the axis),
    ``b = p - a``, ``c = u x p``, the arc ``b cos(t) + c sin(t)`` for ``t`` from
    0 to ``theta`` and the rotated point ``p' = a + b cos(theta) + c sin(theta)``,
    with a small house and its rotated copy ``R`` house
    (:func:`camcourse.rotation.rotvec_to_matrix`). Right: the ball of radius pi
    with the vector ``r = theta u`` (dashed, may leave the ball) and its
    representative in the half-open ball
    (:func:`camcourse.rotation.canonical_rotvec`): past pi the representative
    jumps to ``(2 pi - theta)(-u)``; on the sphere the half with positive first
    non-zero coordinate is kept (the shaded half-equator and pole of Figure 12).

    ``values``: ``u``, ``rotvec`` (``theta u``), ``canonical``, ``flipped``
    (the representative differs from ``theta u``), ``R``, ``a``, ``b``, ``c``,
    ``p_rotated``.

    Examples
    --------
    >>> import numpy as np
    >>> ex = RotationExplorer(azimuth=0.3, elevation=0.2, angle=1.0)
    >>> R, p = ex.values["R"], ex.params["p"]
    >>> bool(np.allclose(ex.values["p_rotated"], R @ p))
    True
    >>> ex.update(angle=4.0).values["flipped"], round(float(np.linalg.norm(ex.values["canonical"])), 4)
    (True, 2.2832)
    """

    _defaults = {"azimuth": 0.6, "elevation": 0.5, "angle": 1.2, "p": (1.0, 0.2, 0.3)}
    _checks = {
        "azimuth": _real("azimuth", -np.pi, np.pi),
        "elevation": _real("elevation", -np.pi / 2, np.pi / 2),
        "angle": _real("angle", 0.0, 2 * np.pi),
        "p": _vector("p", 3, 10.0),
    }
    _LIM = np.pi + 0.8

    def _validate(self, params):
        if abs(params["angle"] - np.pi) < 1e-9:
            params["angle"] = np.pi
        return params

    def _build(self):
        from mpl_toolkits.mplot3d import Axes3D  # noqa: F401

        fig, a = self.fig, self.artists
        ax = fig.add_axes([0.0, 0.0, 0.5, 0.8], projection="3d")
        for set_lim in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
            set_lim(-1.2, 1.2)
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
        _axes_cross(ax, 1.1, "xyz")
        ax.set_title("Rodrigues (Fig. 13)", fontsize=8)
        (a["axis"],) = ax.plot([], [], [], color="0.3", lw=0.8, ls="-.")
        self._house = _house()
        ax.plot(*self._house.T, color="0.75", lw=0.8)
        (a["house"],) = ax.plot([], [], [], color="tab:brown", lw=1.2)
        styles = {
            "p": ("k", "-"),
            "a": ("tab:blue", "-"),
            "b": ("tab:orange", "-"),
            "c": ("tab:green", "-"),
            "u": ("tab:purple", "-"),
            "p_rotated": ("tab:red", "-"),
            "arc": ("tab:red", ":"),
        }
        for name, (colour, ls) in styles.items():
            (a[name],) = ax.plot([], [], [], color=colour, ls=ls, lw=1.6)
            if name != "arc":
                # The vector's name as a marker (a glyph path made once) rather
                # than a text, which FreeType would lay out and render on every
                # update: a third of this explorer's live redraw.
                label = name.replace("_rotated", "'")
                (a[name + "_label"],) = ax.plot(
                    [], [], [], ls="none", marker=f"$\\mathrm{{{label}}}$", ms=5 + 2 * len(label), mew=0, color=colour
                )
        self.ax_vectors = ax
        ball = fig.add_axes([0.5, 0.0, 0.5, 0.8], projection="3d")
        for set_lim in (ball.set_xlim, ball.set_ylim, ball.set_zlim):
            set_lim(-self._LIM, self._LIM)
        ball.set_box_aspect((1, 1, 1))
        ball.set_axis_off()
        _axes_cross(ball, self._LIM, ("r1", "r2", "r3"))
        ball.set_title("half-open ball |r| <= pi (Fig. 12)", fontsize=8)
        ball.plot(*_sphere_wires(np.pi).T, color="0.85", lw=0.5)
        # The parts of the sphere kept: open hemisphere r1 > 0 (its pole marked),
        # the open half-equator r1 = 0, r2 > 0, and the point (0, 0, pi).
        t = np.linspace(-np.pi / 2, np.pi / 2, 61)[1:-1]
        ball.plot(np.zeros_like(t), np.pi * np.cos(t), np.pi * np.sin(t), color="tab:green", lw=2)
        ball.plot([0], [0], [np.pi], "o", color="tab:green", ms=4)
        ball.plot([np.pi], [0], [0], "^", color="tab:green", ms=4)
        (a["raw"],) = ball.plot([], [], [], color="0.4", ls="--", lw=1.2)
        (a["raw_tip"],) = ball.plot([], [], [], "o", mfc="none", mec="0.3", ms=6)
        (a["canonical"],) = ball.plot([], [], [], color="tab:red", lw=1.8)
        (a["canonical_tip"],) = ball.plot([], [], [], "o", color="tab:red", ms=5)
        self.ax_ball = ball
        a["label"] = fig.text(0.01, 0.99, "", va="top", fontsize=8, family="monospace")

    def _compute(self):
        p = self.params
        az, el, theta = p["azimuth"], p["elevation"], p["angle"]
        u = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        r = theta * u
        P = p["p"]
        a = u * (u @ P)
        b = P - a
        c = np.cross(u, P)
        R = rotation.rotvec_to_matrix(r)
        canonical = rotation.canonical_rotvec(r)
        ts = np.linspace(0, theta, 60)
        self.values = {
            "u": u,
            "rotvec": r,
            "canonical": canonical,
            "R": R,
            "a": a,
            "b": b,
            "c": c,
            "p_rotated": a + b * np.cos(theta) + c * np.sin(theta),
            "arc": a + np.outer(np.cos(ts), b) + np.outer(np.sin(ts), c),
            "flipped": bool(not np.allclose(canonical, r, rtol=0, atol=1e-12)),
            "house": self._house @ R.T,
        }

    def _render(self):
        v, a, P = self.values, self.artists, self.params["p"]
        u, av, bv, cv = v["u"], v["a"], v["b"], v["c"]
        segs = {
            "p": (np.zeros(3), P),
            "a": (np.zeros(3), av),
            "b": (av, av + bv),
            "c": (av, av + cv),
            "u": (np.zeros(3), u),
            "p_rotated": (np.zeros(3), v["p_rotated"]),
        }
        for name, (start, end) in segs.items():
            a[name].set_data_3d(*np.stack([start, end]).T)
            a[name + "_label"].set_data_3d(*(end[:, None] * 1.08 + 0.06))
        a["arc"].set_data_3d(*v["arc"].T)
        a["axis"].set_data_3d(*np.stack([-1.2 * u, 1.2 * u]).T)
        a["house"].set_data_3d(*v["house"].T)
        r, rc = v["rotvec"], v["canonical"]
        shown = r * min(1.0, self._LIM / max(np.linalg.norm(r), 1e-300))
        a["raw"].set_data_3d(*np.stack([np.zeros(3), shown]).T)
        a["raw_tip"].set_data_3d([shown[0]], [shown[1]], [shown[2]])
        a["canonical"].set_data_3d(*np.stack([np.zeros(3), rc]).T)
        a["canonical_tip"].set_data_3d([rc[0]], [rc[1]], [rc[2]])
        theta = self.params["angle"]
        if theta == np.pi:
            where = (
                "on the sphere: r and -r are one rotation; kept "
                + ("-r" if v["flipped"] else "r")
                + " (first non-zero coordinate > 0)"
            )
        elif theta > np.pi:
            where = "theta > pi: same rotation as (2 pi - theta)(-u), inside the ball"
        else:
            where = "inside the open ball"
        a["label"].set_text(
            f"u = ({u[0]:+.2f}, {u[1]:+.2f}, {u[2]:+.2f})  theta = {theta:.3f} rad   "
            f"r = ({rc[0]:+.2f}, {rc[1]:+.2f}, {rc[2]:+.2f})\n{where}"
        )

    def _make_controls(self):
        p = self.params
        return {
            "azimuth": _slider("axis azimuth", p["azimuth"], -np.pi, np.pi, np.pi / 90),
            "elevation": _slider("axis elevation", p["elevation"], -np.pi / 2, np.pi / 2, np.pi / 90),
            "angle": _slider("angle theta", p["angle"], 0, 2 * np.pi, np.pi / 90, ".3f"),
        }
