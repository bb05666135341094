"""The camera explorer (§2, eq. (1)-(3), Figure 4): world and camera frames, and the image of a target."""

from __future__ import annotations

import numpy as np

from .. import imaging, targets
from ..camera import Camera
from ._base import Explorer, _polyline, _real, _slider, _vector


def _frustum(cam, image_size, depth):
    """Lines from the centre to the image corners and around them, ``depth`` in front (world coords)."""
    W, H = image_size
    corners = np.array([[-0.5, -0.5], [W - 0.5, -0.5], [W - 0.5, H - 0.5], [-0.5, H - 0.5]])
    x = (corners - cam.pi) / cam.s
    X = np.c_[x, np.ones(4)] * depth
    Wc = X @ cam.R + cam.t  # X = R (W - t)  ->  W = R^T X + t
    rays = [np.stack([cam.t, w]) for w in Wc]
    return _polyline(rays + [np.vstack([Wc, Wc[:1]])])


class CameraExplorer(Explorer):
    """World, camera and image reference systems, and the image of a target (§2, eq. (1)-(3), Figure 4).

    Parameters
    ----------
    rotvec : (3,) array, entries in [-2 pi, 2 pi]
        Rotation vector of ``R`` (world to camera), App. B.
    t : (3,) array, entries in [-100, 100]
        Camera centre in world coordinates.
    s1, s2 : float in (0, 10000]
        Pixels per canonical unit.
    pi : (2,) array
        Principal point, pixels.

    The default pose is :func:`camcourse.imaging.look_at` from inside the fold
    of :func:`camcourse.targets.two_plane_target` ``((6, 4))``. Shown: the world
    axes (x red, y green, z blue) at the origin, the camera's axes i, j, k (the
    rows of ``R``) at ``t``, its viewing frustum, the target; and the target's
    image ``xi = S p(R (W - t)) + pi`` (:meth:`camcourse.camera.Camera.project`)
    in a 640 x 480 frame. Points behind the camera are not drawn.

    ``values``: ``camera`` (the :class:`~camcourse.camera.Camera`), ``R``,
    ``xi`` ((N, 2), NaN behind the camera), ``n_behind``, ``n_in_image``.

    Examples
    --------
    >>> ex = CameraExplorer()
    >>> ex.values["n_behind"], ex.values["n_in_image"]
    (0, 48)
    >>> x0 = ex.values["xi"][:, 0].mean()
    >>> bool(ex.update(pi=(400, 240)).values["xi"][:, 0].mean() - x0 > 79)   # pi moves the image
    True
    """

    IMAGE_SIZE = (640, 480)
    _TARGET = targets.two_plane_target((6, 4), square=1.0)
    _POSE = imaging.look_at([10.0, -3.0, -10.0], [3.5, 1.5, -3.5], up=(0.0, -1.0, 0.0), pi=(320, 240), s=(600, 600))
    _defaults = {
        "rotvec": tuple(_POSE.rotvec),
        "t": (10.0, -3.0, -10.0),
        "s1": 600.0,
        "s2": 600.0,
        "pi": (320.0, 240.0),
    }
    _checks = {
        "rotvec": _vector("rotvec", 3, 2 * np.pi),
        "t": _vector("t", 3, 100.0),
        "s1": _real("s1", 0.0, 1e4, lo_open=True),
        "s2": _real("s2", 0.0, 1e4, lo_open=True),
        "pi": _vector("pi", 2, 1e4),
    }
    _AXIS_LEN = 2.0

    def _build(self):
        from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the projection)

        fig, a = self.fig, self.artists
        W = self._TARGET
        n_face = W.shape[0] // 2
        ax3 = fig.add_axes([0.0, 0.02, 0.5, 0.92], projection="3d")
        ax3.set_xlim(-1, 11)
        ax3.set_ylim(6, -6)  # world y points down, as the image rows do
        ax3.set_zlim(-11, 1)
        ax3.set_box_aspect((1, 1, 1))
        # No panes, grid or ticks: they would cost most of each redraw; the
        # labelled world axes carry the orientation instead.
        ax3.set_axis_off()
        ax3.view_init(elev=20, azim=-130, vertical_axis="y")
        for i, (colour, name) in enumerate(zip(("tab:red", "tab:green", "tab:blue"), "xyz")):
            e = np.zeros((2, 3))
            e[1, i] = self._AXIS_LEN
            ax3.plot(*e.T, color=colour, lw=2)
            # zorder 1, below the lines (texts default to 3): fixed texts drawn
            # before the moving lines stay in the kept background (_LiveFrame).
            ax3.text(*(1.25 * e[1]), name, color=colour, fontsize=8, zorder=1)
        ax3.text(-0.3, -0.3, 0.3, "O", ha="right", fontsize=7, zorder=1)
        ax3.plot(*W[:n_face].T, "o", ms=2, color="tab:purple")
        ax3.plot(*W[n_face:].T, "o", ms=2, color="tab:orange")
        for i, colour in enumerate(("tab:red", "tab:green", "tab:blue")):
            (a[f"cam_axis{i}"],) = ax3.plot([], [], [], color=colour, lw=2, ls="-")
        (a["frustum"],) = ax3.plot([], [], [], color="0.4", lw=0.7)
        (a["centre"],) = ax3.plot([], [], [], "ko", ms=3)
        self.ax3d = ax3
        Wd, Hd = self.IMAGE_SIZE
        ax = fig.add_axes([0.55, 0.1, 0.43, 0.72])
        ax.set_xlim(-0.1 * Wd, 1.1 * Wd)
        ax.set_ylim(1.1 * Hd, -0.1 * Hd)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        ax.plot([-0.5, Wd - 0.5, Wd - 0.5, -0.5, -0.5], [-0.5, -0.5, Hd - 0.5, Hd - 0.5, -0.5], color="0.3", lw=0.8)
        (a["face0"],) = ax.plot([], [], "o", ms=2.5, color="tab:purple")
        (a["face1"],) = ax.plot([], [], "o", ms=2.5, color="tab:orange")
        (a["principal"],) = ax.plot([], [], "+", color="k", ms=8)
        self.ax_image = ax
        a["label"] = fig.text(0.52, 0.97, "", va="top", fontsize=8, family="monospace")

    def _compute(self):
        p = self.params
        cam = Camera(rotvec=p["rotvec"], t=p["t"], pi=p["pi"], s=(p["s1"], p["s2"]))
        W = self._TARGET
        front = cam.in_front(W)
        xi = np.full((W.shape[0], 2), np.nan)
        if front.any():
            xi[front] = cam.project(W[front])
        Wd, Hd = self.IMAGE_SIZE
        inside = front & (xi[:, 0] >= -0.5) & (xi[:, 0] <= Wd - 0.5) & (xi[:, 1] >= -0.5) & (xi[:, 1] <= Hd - 0.5)
        self.values = {
            "camera": cam,
            "R": cam.R,
            "xi": xi,
            "n_behind": int((~front).sum()),
            "n_in_image": int(inside.sum()),
        }

    def _render(self):
        v, a = self.values, self.artists
        cam = v["camera"]
        for i in range(3):
            seg = np.stack([cam.t, cam.t + self._AXIS_LEN * cam.R[i]])
            a[f"cam_axis{i}"].set_data_3d(*seg.T)
        a["frustum"].set_data_3d(*_frustum(cam, self.IMAGE_SIZE, 4.0).T)
        a["centre"].set_data_3d([cam.t[0]], [cam.t[1]], [cam.t[2]])
        n_face = self._TARGET.shape[0] // 2
        a["face0"].set_data(*v["xi"][:n_face].T)
        a["face1"].set_data(*v["xi"][n_face:].T)
        a["principal"].set_data([cam.pi[0]], [cam.pi[1]])
        r = cam.rotvec
        behind = f"  {v['n_behind']} behind the camera" if v["n_behind"] else ""
        a["label"].set_text(
            f"rotvec ({r[0]:+.2f}, {r[1]:+.2f}, {r[2]:+.2f})  |r| = {np.linalg.norm(r):.2f} rad\n"
            f"t = ({cam.t[0]:.1f}, {cam.t[1]:.1f}, {cam.t[2]:.1f})  s = ({cam.s[0]:.0f}, {cam.s[1]:.0f})\n"
            f"{v['n_in_image']} of {len(v['xi'])} points in the image{behind}"
        )

    def _make_controls(self):
        p = self.params
        c = {}
        for i in range(3):
            c[f"r{i + 1}"] = _slider(f"r{i + 1}", p["rotvec"][i], -np.pi, np.pi, 0.01)
        for i in range(3):
            c[f"t{i + 1}"] = _slider(f"t{i + 1}", p["t"][i], -15, 15, 0.1, ".1f")
        c["s1"] = _slider("s1", p["s1"], 100, 2000, 10, ".0f")
        c["s2"] = _slider("s2", p["s2"], 100, 2000, 10, ".0f")
        c["pi1"] = _slider("pi1", p["pi"][0], 0, self.IMAGE_SIZE[0], 1, ".0f")
        c["pi2"] = _slider("pi2", p["pi"][1], 0, self.IMAGE_SIZE[1], 1, ".0f")
        return c

    def _control_values(self):
        p = self.params
        out = {f"r{i + 1}": float(p["rotvec"][i]) for i in range(3)}
        out.update({f"t{i + 1}": float(p["t"][i]) for i in range(3)})
        out.update(s1=p["s1"], s2=p["s2"], pi1=float(p["pi"][0]), pi2=float(p["pi"][1]))
        return {k: v for k, v in out.items() if k in self._controls}

    def _from_control(self, name, value):
        vec, i = {"r": "rotvec", "t": "t", "p": "pi"}.get(name[0]), name[-1]
        if name in ("s1", "s2"):
            return {name: value}
        arr = self.params[vec].copy()
        arr[int(i) - 1] = value
        return {vec: arr}
