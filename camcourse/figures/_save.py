"""Reproducible saving of the notes' figures: fixed matplotlib settings and no run-dependent metadata.

The machinery behind :func:`camcourse.figures.save_all` (the figures
themselves live in the drawing modules of this package): each figure is
drawn under matplotlib's defaults plus :data:`_RC` and written without the
date, creator or software version, so regenerating ``figures/`` changes no byte.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

from ._style import _DPI

# Nothing that changes between runs or machines goes into the files.
_METADATA = {"png": {"Software": None}, "svg": {"Date": None, "Creator": None}}
_RC = {"svg.hashsalt": "camcourse", "figure.dpi": _DPI, "savefig.dpi": _DPI, "path.simplify": True}


def rc_params():
    """The matplotlib settings :func:`camcourse.figures.save_all` draws under (defaults plus a fixed SVG salt).

    Every figure of the notes (Figure 1 to Figure 13) is drawn under
    matplotlib's defaults updated with these, so the saved files do not depend
    on the user's style or ``matplotlibrc``.

    Returns
    -------
    dict of str to object
        A fresh copy of the ``rcParams`` overrides: the dpi of figures and of
        saved files, path simplification and the SVG hash salt.

    Examples
    --------
    >>> rc = rc_params()
    >>> rc["svg.hashsalt"], rc["savefig.dpi"]
    ('camcourse', 100)
    >>> rc_params() is rc                      # a copy each call
    False
    """
    return dict(_RC)


def save_figures(catalogue, output_dir, names=None):
    """Draw and write the figures of ``catalogue``, reproducibly; return the paths written.

    The engine of :func:`camcourse.figures.save_all`, which passes its
    :data:`~camcourse.figures.FIGURES`. A figure function that raises (a
    broken import included) stops the run with its error.

    Parameters
    ----------
    catalogue : sequence of (str, callable, tuple of str)
        File stem, function returning a :class:`matplotlib.figure.Figure`,
        and the formats to write (``"png"``, ``"svg"``).
    output_dir : str or path-like
        Folder to write to (created if needed).
    names : iterable of str, optional
        Stems from ``catalogue`` to write; default all.

    Returns
    -------
    list of pathlib.Path
        The files written, in the order of ``catalogue``.

    Raises
    ------
    ValueError
        If ``names`` holds a stem that is not in ``catalogue``.

    Examples
    --------
    >>> import tempfile
    >>> from matplotlib.figure import Figure
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     paths = save_figures([("blank", Figure, ("png",))], folder)
    ...     size = paths[0].stat().st_size
    >>> [p.name for p in paths], size > 0
    (['blank.png'], True)
    """
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    wanted = None if names is None else set(names)
    if wanted is not None:
        unknown = wanted - {name for name, _, _ in catalogue}
        if unknown:
            raise ValueError(f"names must be figure stems from FIGURES, got unknown {sorted(unknown)}")
    paths = []
    # Matplotlib's SVG ids hash the repr of numpy scalars, which depends on
    # numpy's print options (some libraries switch them to a legacy mode on
    # import), so fix those too for byte-identical files.
    with matplotlib.rc_context(), np.printoptions(legacy=False):
        matplotlib.rcdefaults()
        matplotlib.rcParams.update(_RC)
        for name, func, formats in catalogue:
            if wanted is not None and name not in wanted:
                continue
            fig = func()
            for fmt in formats:
                path = out / f"{name}.{fmt}"
                fig.savefig(path, format=fmt, metadata=_METADATA[fmt])
                paths.append(path)
    return paths
