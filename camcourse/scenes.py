"""Synthetic scenes photographed by the figures and the explorers (§1.1 depth of field, Appendix A).

Each function returns an image in [0, 1] (and, for the bookshelf, the depth
of every pixel), made without randomness beyond a seeded generator, so the
same arguments give the same pixels:

- :func:`bookshelf`: books receding in depth in front of a wall, with their
  depth map, for the thin-lens blur of :func:`camcourse.optics.blur_by_depth`
  (§1.1; Figures 1(b), 1(c), 2 and 9, and the aperture explorer);
- :func:`grey_chart`: grey patches, a gradient and fine bars, the sensor
  explorer's test chart (App. A: noise, gain and clipping);
- :func:`colour_chart`: colour bars, a zone plate and saturated diagonal
  edges, where a Bayer mosaic shows its artefacts (App. A, Figure 11).
"""

from __future__ import annotations

import numpy as np
from matplotlib.colors import hsv_to_rgb

from ._validate import as_int_pair, as_positive_scalar

__all__ = ["bookshelf", "grey_chart", "colour_chart"]

# Rec. 709 luma weights: a grey version of an RGB scene.
LUMA = np.array([0.2126, 0.7152, 0.0722])


def bookshelf(shape=(150, 240), near=400.0, far=4000.0, book_width=(8, 15), seed=20210322):
    """A shelf of books receding from ``near`` (left) to ``far`` (right) in front of a wall (§1.1).

    The synthetic stand-in for the notes' bookshelf photographs (Figures 1(b)
    and 1(c)): coloured books of random widths, each at one depth, the
    depths in equal steps of inverse depth (an oblique shelf looks evenly
    spaced that way), a textured back wall at ``1.25 far``, and one white
    book with black bands every 3 rows, the fine detail that defocus washes
    out first, a third of the way along the shelf (the book the figures
    focus on).

    Parameters
    ----------
    shape : (2,) ints
        ``(rows, columns)`` of the image, each at least 16.
    near, far : float
        Depths of the first and the last book, mm, ``0 < near < far``.
    book_width : (2,) ints
        Book widths are drawn uniformly from ``[book_width[0], book_width[1])``
        columns, ``1 <= book_width[0] < book_width[1]``.
    seed : int
        Seed of the widths, colours and heights.

    Returns
    -------
    image : (H, W, 3) array
        The sharp scene, RGB in [0, 1].
    depth : (H, W) array
        Depth of every pixel, mm.
    book_depths : (B,) array
        The depth of each book, left to right, mm (the wall is not among them).
    focus_book : int
        Index of the black-and-white book in ``book_depths``.

    Examples
    --------
    >>> image, depth, book_depths, focus_book = bookshelf()
    >>> image.shape, depth.shape
    ((150, 240, 3), (150, 240))
    >>> bool(np.all(np.diff(book_depths) > 0)), float(depth.max()) == 1.25 * 4000
    (True, True)
    """
    H, W = as_int_pair(shape, "shape", "(rows, columns)", minimum=16)
    near = as_positive_scalar(near, "near")
    far = as_positive_scalar(far, "far")
    if not near < far:
        raise ValueError(f"near must be less than far, got near={near:g}, far={far:g}")
    lo, hi = as_int_pair(book_width, "book_width", "(narrowest, widest + 1)")
    if not lo < hi:
        raise ValueError(f"book_width must be (narrowest, widest + 1) with narrowest < widest + 1, got {book_width!r}")
    gen = np.random.default_rng(seed)
    widths = gen.integers(lo, hi, size=max(1, W // lo))
    starts = np.concatenate([[0], np.cumsum(widths)])
    starts = starts[starts < W]
    n_books = starts.size
    book_depths = 1.0 / np.linspace(1.0 / near, 1.0 / far, n_books)
    image = np.empty((H, W, 3))
    image[:] = (0.55, 0.5, 0.42)  # the wall
    rows = np.arange(H)[:, None]
    image += 0.06 * np.sin(rows / 3.0 + np.arange(W)[None, :] / 5.0)[..., None]  # its texture
    depth = np.full((H, W), 1.25 * far)
    focus_book = n_books // 3
    for b, x0 in enumerate(starts):
        x1 = min(W, x0 + widths[b])
        top = int(gen.integers(H // 8, H // 3))
        if b == focus_book:
            colour, band_colour = np.ones(3), np.zeros(3)
        else:
            colour = hsv_to_rgb([gen.random(), gen.uniform(0.4, 0.8), gen.uniform(0.35, 0.8)])
            band_colour = np.clip(colour * 0.35 + 0.65 * gen.random(), 0, 1)
        image[top:, x0:x1] = colour
        # Horizontal detail (titles, bands): every third row on the focused
        # book, three bands on the others.
        period = 3 if b == focus_book else int(gen.integers(4, 9))
        band = ((rows[top:, 0] - top) // period) % 2 == 0
        if b == focus_book:
            image[top:, x0:x1][band] = band_colour
        else:
            for y0 in gen.integers(top + 4, H - 6, size=3):
                image[y0 : y0 + 3, x0 + 2 : x1 - 2] = band_colour
        image[top:, x0] *= 0.6  # the spine's edge
        depth[top:, x0:x1] = book_depths[b]
    return np.clip(image, 0.0, 1.0), depth, book_depths, focus_book


def grey_chart(shape=(96, 160)):
    """A test chart of relative reflectance in [0, 1] for the sensor (App. A).

    A horizontal gradient from 0.05 to 0.95 under eight grey patches in
    equal ratios from 0.03 to 1 (rows 8 to 40), and bars two pixels wide of
    reflectance 0.2 and 0.8 (rows 60 to 84, columns 20 to 140), where noise
    and blur show.

    Parameters
    ----------
    shape : (2,) ints
        ``(rows, columns)``, at least ``(96, 160)`` (the patches and bars are
        placed in pixels).

    Returns
    -------
    chart : (H, W) array
    patch : (slice, slice)
        The rows and columns of the middle of the sixth patch, a uniform grey
        on which noise is measured.
    patch_level : float
        Its reflectance.

    Examples
    --------
    >>> chart, patch, level = grey_chart()
    >>> bool(np.all(chart[patch] == level)), round(float(level), 3)
    (True, 0.367)
    """
    H, W = as_int_pair(shape, "shape", "(rows, columns)", minimum=96)
    if W < 160:
        raise ValueError(f"shape must have at least 160 columns, got {W}")
    rows, cols = np.mgrid[0:H, 0:W]
    chart = 0.05 + 0.9 * cols / (W - 1) * np.ones((H, 1))
    levels = np.geomspace(0.03, 1.0, 8)
    edges = np.linspace(0, W, 9).astype(int)
    for i, level in enumerate(levels):
        chart[8:40, edges[i] + 2 : edges[i + 1] - 2] = level
    in_bars = (rows >= 60) & (rows < 84) & (cols >= 20) & (cols < 140)
    dark = ((cols // 2) % 2 == 0) & in_bars
    chart[dark] = 0.2
    chart[in_bars & ~dark] = 0.8
    return chart, (slice(12, 36), slice(edges[5] + 4, edges[6] - 4)), levels[5]


def colour_chart(shape=(96, 128)):
    """A colourful test image, RGB in [0, 1], for the Bayer mosaic (App. A, Figure 11).

    Eight colour bars (the corners of the RGB cube, scaled to [0.1, 0.9]); over
    the top half a grey zone plate, rings whose local frequency grows from
    the centre to the Nyquist limit of the red and blue sites (a quarter of
    a cycle per pixel) at the sides, where a mosaic aliases into false
    colour; in the lower left third, red and cyan diagonal stripes, where
    demosaicing leaves zipper artefacts.

    Parameters
    ----------
    shape : (2,) ints
        ``(rows, columns)``, each at least 8.

    Returns
    -------
    (H, W, 3) array

    Examples
    --------
    >>> rgb = colour_chart()
    >>> rgb.shape, bool(rgb.min() >= 0 and rgb.max() <= 1)
    ((96, 128, 3), True)
    """
    H, W = as_int_pair(shape, "shape", "(rows, columns)", minimum=8)
    rows, cols = np.mgrid[0:H, 0:W].astype(float)
    corners = np.array([[1, 1, 1], [1, 1, 0], [0, 1, 1], [0, 1, 0], [1, 0, 1], [1, 0, 0], [0, 0, 1], [0, 0, 0]])
    rgb = 0.1 + 0.8 * corners[np.minimum((cols * 8 / W).astype(int), 7)]
    zone = rows < H / 2
    # Phase pi r^2 / (2 W): local frequency r / (2 W) cycles per pixel.
    r2 = (rows - H / 4) ** 2 + (cols - W / 2) ** 2
    rgb[zone] = (0.5 + 0.45 * np.cos(np.pi * r2 / (2 * W)))[zone][:, None]
    diagonal = (rows >= H / 2) & (cols < W / 3)
    stripe = ((rows + cols) // 5) % 2 == 0
    rgb[diagonal & stripe] = (0.9, 0.15, 0.15)
    rgb[diagonal & ~stripe] = (0.15, 0.8, 0.8)
    return rgb
