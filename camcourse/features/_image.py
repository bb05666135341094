"""Image input, pyramid levels and sub-pixel sampling shared by the detector's stages (§2.2, Imaging)."""

from __future__ import annotations

import threading

import numpy as np
from scipy import ndimage

from .._validate import as_float_array

__all__: list[str] = []


def _as_image(image, scratch=False) -> np.ndarray:
    """A 2-D grey image as float; integer images are scaled by their dtype's maximum to [0, 1].

    With ``scratch=True`` an integer image is converted into the ``"image"`` buffer of
    :func:`_scratch` (for a caller that uses the result only until it returns).
    """
    raw = np.asarray(image) if not isinstance(image, np.ndarray) else image
    integer = np.issubdtype(raw.dtype, np.integer)
    if integer and scratch and raw.ndim == 2 and min(raw.shape) >= 8:
        # The same division of the same float64 values as below, into a reused buffer.
        return np.divide(raw, float(np.iinfo(raw.dtype).max), out=_scratch("image", raw.shape, np.float64))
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


#: Largest buffer :func:`_scratch` keeps between calls, bytes: a 640 x 480 picture in
#: float64 and the pyramid level of any picture fit; larger arrays are allocated afresh
#: each time rather than held on to.
SCRATCH_MAX_BYTES = 1 << 22
_SCRATCH = threading.local()


def _scratch(name, shape, dtype=np.float32):
    """An uninitialised array of ``shape`` and ``dtype`` that the detector reuses from call to call.

    Freshly allocated memory costs a page fault per 4 kB at its first write (about
    2.5 us each where this was measured), and the allocator hands the full-size
    arrays of a search back to the system when the call frees them, so that the next
    call pays again: some 1200 faults, 3 ms of a 26 ms search at 640 x 480. A buffer
    kept here (up to ``SCRATCH_MAX_BYTES``) is faulted in once. There is one buffer per
    ``name`` and thread (searches in several threads do not share them), replaced when
    the shape or type changes; the caller must be done with the array before the same
    ``name`` is asked for again.
    """
    if int(np.prod(shape)) * np.dtype(dtype).itemsize > SCRATCH_MAX_BYTES:
        return np.empty(shape, dtype)
    pool = _SCRATCH.__dict__
    a = pool.get(name)
    if a is None or a.shape != tuple(shape) or a.dtype != dtype:
        a = pool[name] = np.empty(shape, dtype)
    return a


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
    return _bilinear_at(img, xi[..., 0], xi[..., 1])


def _bilinear_at(img, c, r):
    """:func:`_bilinear` at columns ``c`` and rows ``r`` (float arrays of one shape), given apart.

    The clamping is ``np.minimum`` of ``np.maximum`` (what ``np.clip`` computes, without
    its Python-level set-up, a good part of a call on a dozen points), and each index is
    converted from its floor once.
    """
    H, W = img.shape
    c = np.minimum(np.maximum(c, 0), W - 1.000001)
    r = np.minimum(np.maximum(r, 0), H - 1.000001)
    c0, r0 = np.floor(c), np.floor(r)
    fc, fr = c - c0, r - r0
    flat = img.ravel()
    i = r0.astype(np.intp) * W + c0.astype(np.intp)
    top = flat[i] * (1 - fc) + flat[i + 1] * fc
    bottom = flat[i + W] * (1 - fc) + flat[i + W + 1] * fc
    return top * (1 - fr) + bottom * fr


def _block_mean(img, f):
    """The image averaged over ``f x f`` blocks (a pyramid level; a level pixel ``x`` is full ``f x + (f-1)/2``)."""
    if f == 1:
        return img
    H, W = img.shape[0] // f, img.shape[1] // f
    # A sum of f * f strided slices: several times faster than a reshape and mean over two axes.
    # Accumulated in one array, in the order of sum() (which starts from 0 + the first).
    parts = [img[i::f, j::f][:H, :W] for i in range(f) for j in range(f)]
    total = parts[0] + 0.0
    for p in parts[1:]:
        total += p
    total /= f * f
    return total


def _to_full(xi, f):
    """Level coordinates of a block-mean level of factor ``f`` to full-resolution pixels."""
    return xi * f + 0.5 * (f - 1)
