"""Layout shared by the figures of the notes: canvas and font sizes, the seed, equal 3-D axes.

Not a part of the notes itself; every figure module draws with these so that
all figures have one look (900 pixels wide, no text under 10 pt).
"""

from __future__ import annotations

from matplotlib.figure import Figure

# Seed of every random draw in the figures (scene textures, sensor noise).
SEED = 20210322

# Sizes in inches at 100 dpi.  Each function lays its figure out at a nominal
# 6-inch width; ``_figure`` scales the canvas by ``_SCALE`` and ``_pt`` the fonts
# by as much (never below 10 pt), so a figure shown at its natural size is
# legible on a projector: 900 pixels wide, text of 10 pt or more.
_DPI = 100
_SCALE = 1.5
_MIN_PT = 10.0
_SMALL = (6.0, 4.0)


def _figure(size=_SMALL, layout="constrained") -> Figure:
    fig = Figure(figsize=(size[0] * _SCALE, size[1] * _SCALE), dpi=_DPI, layout=layout)
    return fig


def _pt(size):
    """Font size for a figure laid out at nominal size: scaled with the canvas, at least 10 pt."""
    return max(_MIN_PT, _SCALE * size)


def _equal_3d(ax, pts, margin=0.0, zoom=1.0):
    """Axis limits around ``pts`` (N, 3) with equal scale on the three axes."""
    lo, hi = pts.min(0) - margin, pts.max(0) + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo), zoom=zoom)
