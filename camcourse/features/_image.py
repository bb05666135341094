"""Image input, pyramid levels and sub-pixel sampling shared by the detector's stages (§2.2, Imaging)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .._validate import as_float_array

__all__: list[str] = []


def _as_image(image) -> np.ndarray:
    """A 2-D grey image as float; integer images are scaled by their dtype's maximum to [0, 1]."""
    raw = np.asarray(image) if not isinstance(image, np.ndarray) else image
    integer = np.issubdtype(raw.dtype, np.integer)
    # An integer picture cannot hold NaN or inf: the finiteness pass over a float64 copy
    # of every pixel is skipped, and the scaling is done in place on that fresh copy.
    img = as_float_array(raw, "image", finite=not integer)
    if img.ndim != 2:
        hint = " (convert colour images with skimage.color.rgb2gray)" if img.ndim == 3 else ""
        raise ValueError(f"image must be a 2-D grey image (H, W){hint}, got shape {img.shape}")
    if min(img.shape) < 8:
        raise ValueError(f"image must be at least 8 x 8 pixels, got shape {img.shape}")
    if integer:
        img /= float(np.iinfo(raw.dtype).max)
    return img


def _sample(img, xi, order=1, prefiltered=False):
    """Image values at sub-pixel points ``xi = (col, row)`` of any leading shape (edge values outside)."""
    xi = np.asarray(xi, float)
    coords = np.stack([xi[..., 1].ravel(), xi[..., 0].ravel()])
    return ndimage.map_coordinates(img, coords, order=order, mode="nearest", prefilter=not prefiltered).reshape(
        xi.shape[:-1]
    )


def _bilinear(img, xi):
    """Bilinear samples of ``img`` at ``xi = (col, row)``, any leading shape; clamped at the border.

    The same as ``_sample(img, xi, 1)``, written with numpy indexing because it is
    called on many small point sets where ``map_coordinates``' set-up dominates.
    """
    H, W = img.shape
    c = np.clip(xi[..., 0], 0, W - 1.000001)
    r = np.clip(xi[..., 1], 0, H - 1.000001)
    c0, r0 = np.floor(c).astype(np.intp), np.floor(r).astype(np.intp)
    fc, fr = c - c0, r - r0
    flat = img.ravel()
    i = r0 * W + c0
    top = flat[i] * (1 - fc) + flat[i + 1] * fc
    bottom = flat[i + W] * (1 - fc) + flat[i + W + 1] * fc
    return top * (1 - fr) + bottom * fr


def _block_mean(img, f):
    """The image averaged over ``f x f`` blocks (a pyramid level; a level pixel ``x`` is full ``f x + (f-1)/2``)."""
    if f == 1:
        return img
    H, W = img.shape[0] // f, img.shape[1] // f
    # A sum of f * f strided slices: several times faster than a reshape and mean over two axes.
    total = sum(img[i::f, j::f][:H, :W] for i in range(f) for j in range(f))
    return total / (f * f)


def _to_full(xi, f):
    """Level coordinates of a block-mean level of factor ``f`` to full-resolution pixels."""
    return xi * f + 0.5 * (f - 1)
