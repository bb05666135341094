"""The synthetic bookshelf photographed in Figures 1(b), 1(c), 2 and 9 (§1.1 depth of field, Appendix A).

A shelf of books receding in depth, with its depth map, rendered through the
thin-lens blur of :func:`camcourse.optics.blur_by_depth` at the Nikon D200
sensor width of §1.2.
"""

from __future__ import annotations

import numpy as np

from .. import optics as _optics
from .. import scenes as _scenes
from ._style import SEED

# The Nikon D200 sensor width of §1.2, in mm: the synthetic photographs of
# Figures 1 and 2 are this wide, so a blur circle in mm maps to pixels by it.
_D200_SENSOR_WIDTH = 23.6


# ------------------------------------------------------------------ Figures 1(b), 1(c), 2
def _bookshelf_scene(shape=(150, 240), near=400.0, far=4000.0, rng=SEED):
    """The bookshelf of :func:`camcourse.scenes.bookshelf` (the aperture explorer shows it too).

    Returns the sharp RGB image (H, W, 3) in [0, 1], the depth of every pixel
    (H, W), one depth per book, and the index of the black-and-white book
    that the figures focus on.
    """
    return _scenes.bookshelf(shape, near, far, seed=rng)


_SCENE_FOCAL_LENGTH = 50.0  # mm


def _render_scene(f_number, focus_distance, scene):
    img, depth, _, _ = scene
    pitch = _D200_SENSOR_WIDTH / img.shape[1]
    out = _optics.blur_by_depth(img, depth, _SCENE_FOCAL_LENGTH, f_number, focus_distance, pitch)
    return np.clip(out, 0.0, 1.0)


def _exposure_label(t):
    return f"1/{1 / t:.0f} s" if t < 1 else f"{t:.3g} s"
