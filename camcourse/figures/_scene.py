"""The synthetic bookshelf photographed in Figures 1(b), 1(c), 2 and 9 (§1.1 depth of field, Appendix A).

A shelf of books receding in depth, with its depth map, rendered through the
thin-lens blur of :func:`camcourse.optics.blur_by_depth` at the Nikon D200
sensor width of §1.2.
"""

from __future__ import annotations

import numpy as np
from matplotlib.colors import hsv_to_rgb

from .. import optics as _optics
from ._style import SEED


# The Nikon D200 sensor width of §1.2, in mm: the synthetic photographs of
# Figures 1 and 2 are this wide, so a blur circle in mm maps to pixels by it.
_D200_SENSOR_WIDTH = 23.6


# ------------------------------------------------------------------ Figures 1(b), 1(c), 2
def _bookshelf_scene(shape=(150, 240), near=400.0, far=4000.0, rng=SEED):
    """A synthetic shelf of books receding from ``near`` (left) to ``far`` (right), in mm.

    Returns the sharp RGB image (H, W, 3) in [0, 1], the depth of every pixel
    (H, W), one depth per book plus a back wall, and the column span of the
    black-and-white book that the figures focus on.
    """
    gen = np.random.default_rng(rng)
    H, W = shape
    widths = gen.integers(8, 15, size=W // 8)
    starts = np.concatenate([[0], np.cumsum(widths)])
    starts = starts[starts < W]
    n_books = starts.size
    # Depth along an oblique shelf: equal steps in inverse depth look evenly spaced.
    depth_of_book = 1.0 / np.linspace(1.0 / near, 1.0 / far, n_books)
    wall_depth = 1.25 * far
    img = np.empty((H, W, 3))
    img[:] = (0.55, 0.5, 0.42)                               # back wall
    rows = np.arange(H)[:, None]
    img += 0.06 * np.sin(rows / 3.0 + np.arange(W)[None, :] / 5.0)[..., None]   # wall texture
    depth = np.full((H, W), wall_depth)
    focus_book = n_books // 3
    for b, x0 in enumerate(starts):
        x1 = min(W, x0 + widths[b])
        top = int(gen.integers(H // 8, H // 3))
        if b == focus_book:
            colour = np.ones(3)
            spine = np.zeros(3)
        else:
            colour = hsv_to_rgb([gen.random(), gen.uniform(0.4, 0.8), gen.uniform(0.35, 0.8)])
            spine = np.clip(colour * 0.35 + 0.65 * gen.random(), 0, 1)
        img[top:, x0:x1] = colour
        # Fine horizontal detail (titles, bands): what defocus washes out first.
        period = 3 if b == focus_book else int(gen.integers(4, 9))
        band = ((rows[top:, 0] - top) // period) % 2 == 0
        if b == focus_book:
            img[top:, x0:x1][band] = spine
        else:
            for y0 in gen.integers(top + 4, H - 6, size=3):
                img[y0:y0 + 3, x0 + 2:x1 - 2] = spine
        img[top:, x0] *= 0.6                                  # spine edge
        depth[top:, x0:x1] = depth_of_book[b]
    return np.clip(img, 0.0, 1.0), depth, depth_of_book, focus_book


_SCENE_FOCAL_LENGTH = 50.0   # mm


def _render_scene(f_number, focus_distance, scene):
    img, depth, _, _ = scene
    pitch = _D200_SENSOR_WIDTH / img.shape[1]
    out = _optics.blur_by_depth(img, depth, _SCENE_FOCAL_LENGTH, f_number, focus_distance, pitch)
    return np.clip(out, 0.0, 1.0)


def _exposure_label(t):
    return f"1/{1 / t:.0f} s" if t < 1 else f"{t:.3g} s"
