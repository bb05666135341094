"""The figures of the notes, regenerated from the library (one function per figure).

Every function returns a :class:`matplotlib.figure.Figure` built directly (not
through ``pyplot``, so nothing is left behind in a notebook's figure manager)
and computes what it draws with camcourse's own functions: the thin-lens
numbers of Figure 1 come from :mod:`camcourse.optics`, the grids of Figure 3
from :func:`camcourse.distortion.distort`, the frames of Figure 4 from
:class:`camcourse.camera.Camera`, and so on. Where the notes show a photograph,
the figure shows a synthetic picture made by the matching model (depth-dependent
pillbox blur for Figures 1(b), 1(c) and 2, the sensor model for Figure 9).

:func:`save_all` writes every figure to a folder (PNG, plus SVG for the line
drawings) with the metadata that would change from run to run stripped, so
regenerating the committed ``figures/`` folder changes no byte. The command
``camcourse figures -o figures`` calls it.

The package keeps drawing and saving apart: ``_lens`` (Figures 1-2), ``_geometry``
(3, 4, 6, 7), ``_pixels`` (8-11), ``_rotations`` (12, 13) draw; ``_scene`` holds
the synthetic bookshelf; ``_style`` the shared layout; ``_save`` the
reproducible-saving machinery.

Examples
--------
>>> fig = figure_8_gamma()
>>> len(fig.axes), fig.get_size_inches().tolist()
(1, [9.0, 6.0])
"""

from __future__ import annotations

from ._geometry import BARREL_K as BARREL_K
from ._geometry import PINCUSHION_K as PINCUSHION_K
from ._geometry import figure_3_distortion_grids, figure_4_reference_systems, figure_6_targets, figure_7_ellipse_centre
from ._lens import figure_1a_focusing, figure_1bc_aperture_scene, figure_2_shallow_dof
from ._pixels import (
    figure_8_gamma,
    figure_9_iso_noise,
    figure_10_sensor_model,
    figure_11a_beam_splitter,
    figure_11b_bayer,
)
from ._rotations import figure_12_half_open_ball, figure_13_rodrigues_vectors, half_open_ball_samples, rodrigues_vectors
from ._save import rc_params, save_figures
from ._style import SEED as SEED

__all__ = [
    "figure_1a_focusing",
    "figure_1bc_aperture_scene",
    "figure_2_shallow_dof",
    "figure_3_distortion_grids",
    "figure_4_reference_systems",
    "figure_6_targets",
    "figure_7_ellipse_centre",
    "figure_8_gamma",
    "figure_9_iso_noise",
    "figure_10_sensor_model",
    "figure_11a_beam_splitter",
    "figure_11b_bayer",
    "figure_12_half_open_ball",
    "figure_13_rodrigues_vectors",
    "rodrigues_vectors",
    "half_open_ball_samples",
    "FIGURES",
    "save_all",
    "rc_params",
]

# --------------------------------------------------------------------------- saving
#: Every figure: (file stem, function, formats). Line drawings get SVG as well as PNG.
FIGURES = [
    ("figure_1a_focusing", figure_1a_focusing, ("png", "svg")),
    ("figure_1bc_aperture_scene", figure_1bc_aperture_scene, ("png",)),
    ("figure_2_shallow_dof", figure_2_shallow_dof, ("png",)),
    ("figure_3_distortion_grids", figure_3_distortion_grids, ("png", "svg")),
    ("figure_4_reference_systems", figure_4_reference_systems, ("png", "svg")),
    ("figure_6_targets", figure_6_targets, ("png",)),
    ("figure_7_ellipse_centre", figure_7_ellipse_centre, ("png", "svg")),
    ("figure_8_gamma", figure_8_gamma, ("png", "svg")),
    ("figure_9_iso_noise", figure_9_iso_noise, ("png",)),
    ("figure_10_sensor_model", figure_10_sensor_model, ("png", "svg")),
    ("figure_11a_beam_splitter", figure_11a_beam_splitter, ("png", "svg")),
    ("figure_11b_bayer", figure_11b_bayer, ("png", "svg")),
    ("figure_12_half_open_ball", figure_12_half_open_ball, ("png",)),
    ("figure_13_rodrigues_vectors", figure_13_rodrigues_vectors, ("png", "svg")),
]


def save_all(output_dir="figures", names=None):
    """Write every figure of the notes to ``output_dir`` and return the paths written.

    Each figure is drawn under matplotlib's default settings (a user's style
    or ``matplotlibrc`` cannot change the files) with the SVG hash salt fixed,
    and saved without creation date or software version, so the files are
    byte-for-byte reproducible. A figure that fails to draw (a broken
    import included) stops the run with its error: no figure is silently
    left out.

    Parameters
    ----------
    output_dir : str or path-like
        Folder to write to (created if needed).
    names : iterable of str, optional
        File stems from :data:`FIGURES` to write; default all.

    Returns
    -------
    list of pathlib.Path
        The files written, in the order of :data:`FIGURES`.

    Raises
    ------
    ValueError
        If ``names`` holds a stem that is not in :data:`FIGURES`.

    See Also
    --------
    rc_params : the settings the figures are drawn under.

    Notes
    -----
    :data:`FIGURES` lists the figures of the notes this module draws, from
    Figure 1(a) to Figure 13; Figure 5 (a fisheye photograph) has no
    counterpart here (notebook 02 draws what a fisheye lens does instead).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     paths = save_all(folder, names=["figure_8_gamma"])
    ...     written = [p.stat().st_size > 0 for p in paths]
    >>> [p.name for p in paths], written
    (['figure_8_gamma.png', 'figure_8_gamma.svg'], [True, True])
    """
    return save_figures(FIGURES, output_dir, names)
