"""Figures 12 and 13 of the notes: the half-open ball of rotation vectors and Rodrigues' construction (§4).

Samples and vectors are computed with :mod:`camcourse.rotation`.
"""

from __future__ import annotations

import numpy as np

from .. import rotation as _rotation
from .._validate import as_float_array, as_int_in_range
from ._style import _equal_3d, _figure, _pt


# --------------------------------------------------------------------------- Figure 12
def _fibonacci_sphere(n, radius):
    """``n`` nearly evenly spread points on a sphere (golden-angle spiral): (n, 3)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    rho = np.sqrt(1.0 - z * z)
    return radius * np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def half_open_ball_samples(n_sphere=1200, n_equator=72):
    """Points of the radius-pi sphere split by whether the half-open ball keeps them (App. B, Figure 12).

    A point ``r`` of the sphere belongs to the half-open ball exactly when
    ``rotation.canonical_rotvec(r)`` returns ``r`` itself (otherwise it returns
    the antipode ``-r``, the same half-turn). The sphere is sampled by a
    golden-angle spiral (no sample falls on ``r1 = 0``), the equator
    ``r1 = 0`` separately with ``r1`` exactly zero, and the two poles
    ``(0, 0, +-pi)`` on their own, so that each of the notes' three sets
    appears.

    Parameters
    ----------
    n_sphere, n_equator : int, >= 1
        Numbers of samples on the sphere and on the equator.

    Returns
    -------
    dict of str to (M, 3) ndarray
        ``"hemisphere"``, ``"equator"``, ``"pole"`` (the kept points, r1 > 0;
        r1 = 0, r2 > 0; (0, 0, pi)) and ``"hemisphere_out"``, ``"equator_out"``,
        ``"pole_out"`` (their antipodes, left out).

    Examples
    --------
    >>> parts = half_open_ball_samples(100, 8)
    >>> {k: len(v) for k, v in parts.items()}["pole"], bool((parts["hemisphere"][:, 0] > 0).all())
    (1, True)
    """
    n_sphere = as_int_in_range(n_sphere, "n_sphere", 1, 1_000_000)
    n_equator = as_int_in_range(n_equator, "n_equator", 1, 1_000_000)
    sphere = _fibonacci_sphere(n_sphere, np.pi)
    t = (np.arange(n_equator) + 0.5) * (2 * np.pi / n_equator)  # avoids the poles exactly
    equator = np.column_stack([np.zeros(n_equator), np.pi * np.cos(t), np.pi * np.sin(t)])
    poles = np.array([[0.0, 0.0, np.pi], [0.0, 0.0, -np.pi]])
    out = {}
    for name, pts in (("hemisphere", sphere), ("equator", equator), ("pole", poles)):
        kept = np.all(np.isclose(_rotation.canonical_rotvec(pts), pts, rtol=0, atol=1e-12), axis=-1)
        out[name], out[name + "_out"] = pts[kept], pts[~kept]
    return out


def figure_12_half_open_ball():
    """Figure 12: the parts of the radius-pi sphere that belong to the half-open ball.

    Coloured: the open hemisphere ``r1 > 0`` (pole ``(pi, 0, 0)``), the open
    half-equator ``r1 = 0, r2 > 0`` and the point ``(0, 0, pi)``; grey: their
    antipodes, which represent the same half-turns and are left out. Which
    point is kept is decided by ``rotation.canonical_rotvec``
    (:func:`half_open_ball_samples`). The interior of the ball, also included,
    is not drawn.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_12_half_open_ball()
    >>> sorted(ln.get_gid() for ln in fig.axes[0].lines)[:3]
    ['equator', 'equator_out', 'hemisphere']
    """
    parts = half_open_ball_samples()
    fig = _figure((6.0, 4.6))
    ax = fig.add_subplot(projection="3d")
    style = {
        "hemisphere": dict(color="tab:blue", ms=2.2, alpha=0.85, label="$\\|r\\| = \\pi,\\ r_1 > 0$"),
        "hemisphere_out": dict(color="0.7", ms=1.2, alpha=0.35, label="left out (antipodes)"),
        "equator": dict(color="tab:red", ms=3.5, alpha=1.0, label="$r_1 = 0,\\ r_2 > 0$"),
        "equator_out": dict(color="0.55", ms=2.0, alpha=0.6, label=None),
        "pole": dict(color="tab:green", ms=8, alpha=1.0, label="$(0, 0, \\pi)$"),
        "pole_out": dict(color="0.45", ms=6, alpha=1.0, label=None, mfc="none"),
    }
    for name in ("hemisphere_out", "equator_out", "pole_out", "hemisphere", "equator", "pole"):
        p = parts[name]
        kw = dict(style[name])
        ax.plot(p[:, 0], p[:, 1], p[:, 2], "o", ls="none", mec=kw["color"], gid=name, **kw)
    ax.quiver(0, 0, 0, np.pi * 1.25, 0, 0, color="k", lw=0.8, arrow_length_ratio=0.08)
    ax.text(np.pi * 1.35, 0, 0, "$r_1$", fontsize=_pt(9))
    ax.quiver(0, 0, 0, 0, np.pi * 1.25, 0, color="k", lw=0.8, arrow_length_ratio=0.08)
    ax.text(0, np.pi * 1.35, 0, "$r_2$", fontsize=_pt(9))
    ax.quiver(0, 0, 0, 0, 0, np.pi * 1.25, color="k", lw=0.8, arrow_length_ratio=0.08)
    ax.text(0, 0, np.pi * 1.35, "$r_3$", fontsize=_pt(9))
    lim = np.pi * 1.1
    _equal_3d(ax, np.array([[-lim] * 3, [lim] * 3]), zoom=1.25)
    ax.view_init(elev=18, azim=30)
    ax.set_axis_off()
    ax.legend(loc="upper left", fontsize=_pt(7), markerscale=1.5, frameon=False)
    fig.suptitle("The sphere of radius $\\pi$: parts included in the half-open rotation ball", fontsize=_pt(9))
    return fig


# --------------------------------------------------------------------------- Figure 13
def _vector3(v, name):
    v = as_float_array(v, name)
    if v.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {v.shape}")
    return v


def rodrigues_vectors(r, p):
    """The vectors of the derivation of Rodrigues' formula (App. B).

    ``u = r / |r|``, ``theta = |r|``, ``a = u u^T p`` (along the axis),
    ``b = p - a`` (across it), ``c = u x p``, ``b' = b cos(theta) + c sin(theta)``
    and ``p' = a + b'``; the last equals ``rotation.rotvec_to_matrix(r) @ p``.

    Parameters
    ----------
    r : (3,) array_like
        Rotation vector, not zero.
    p : (3,) array_like
        The point to rotate.

    Returns
    -------
    dict of str to (3,) ndarray
        ``u, a, b, c, b_rot, p, p_rot`` and ``p_rot_rodrigues`` (from the matrix).

    Examples
    --------
    >>> v = rodrigues_vectors([0, 0, np.pi / 2], [1.0, 0, 1])
    >>> np.round(v["p_rot"], 12) + 0.0, bool(np.allclose(v["p_rot"], v["p_rot_rodrigues"]))
    (array([0., 1., 1.]), True)
    """
    r = _vector3(r, "r")
    p = _vector3(p, "p")
    theta = float(np.linalg.norm(r))
    if theta == 0:
        raise ValueError("r must be a non-zero rotation vector (the axis is undefined at r = 0), got (0, 0, 0)")
    u = r / theta
    a = u * np.dot(u, p)
    b = p - a
    c = np.cross(u, p)
    b_rot = b * np.cos(theta) + c * np.sin(theta)
    return {
        "u": u,
        "a": a,
        "b": b,
        "c": c,
        "b_rot": b_rot,
        "p": p,
        "p_rot": a + b_rot,
        "p_rot_rodrigues": _rotation.rotvec_to_matrix(r) @ p,
    }


def _equal_foreshortening_view(u, b, c, tilt=np.radians(55)):
    """(elev, azim) of a view that foreshortens ``b`` and ``c`` alike.

    ``b`` and ``c`` are orthogonal to ``u`` and have equal length; a viewing
    direction ``d = cos(tilt) u + sin(tilt) m`` with ``m`` along ``b + c`` (or
    ``-(b + c)``) makes equal angles with both, so they are drawn equally long
    (and ``u`` is still seen at an angle).  Of the four sign choices the one
    seen most from above is kept.
    """
    m = (b / np.linalg.norm(b) + c / np.linalg.norm(c)) / np.sqrt(2.0)
    best = None
    for su in (1.0, -1.0):
        for sm in (1.0, -1.0):
            d = su * np.cos(tilt) * u + sm * np.sin(tilt) * m
            if best is None or d[2] > best[2]:
                best = d
    elev = np.degrees(np.arcsin(np.clip(best[2], -1.0, 1.0)))
    azim = np.degrees(np.arctan2(best[1], best[0]))
    return float(elev), float(azim)


def figure_13_rodrigues_vectors(r=(0.31, 0.18, 0.99), p=(1.2, -0.6, 1.0)):
    """Figure 13: the vectors ``p, a, b, c, u`` of Rodrigues' formula, and ``b', p'``.

    Computed by :func:`rodrigues_vectors`; the rotated ``p'`` is checked
    against ``rotation.rotvec_to_matrix(r) @ p``. ``b`` and ``b'`` start at the
    tip of ``a``, as does ``c`` (which has the length of ``b``); the dotted
    circle is the path of ``p`` as the angle grows, the solid arc the part
    swept by ``theta = |r|``.

    Parameters
    ----------
    r : (3,) array_like
        Rotation vector.
    p : (3,) array_like
        The point rotated.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = figure_13_rodrigues_vectors()
    >>> "theta$ = 60" in fig.get_suptitle()
    True
    """
    v = rodrigues_vectors(r, p)
    if not np.allclose(v["p_rot"], v["p_rot_rodrigues"], atol=1e-12):
        raise RuntimeError("Rodrigues' formula and the geometric construction disagree")
    theta = float(np.linalg.norm(r))
    fig = _figure((6.0, 4.6))
    ax = fig.add_subplot(projection="3d")
    o, a = np.zeros(3), v["a"]

    def vector(start, end, colour, label, gid, lw=1.4, at=1.0, offset=(0.0, 0.0, 0.0)):
        ax.plot(*np.stack([start, end]).T, color=colour, lw=lw, gid=gid)
        d = end - start
        head = 0.12 * d / np.linalg.norm(d)
        ax.quiver(*(end - head), *head, color=colour, lw=lw, arrow_length_ratio=1.0)
        ax.text(*(start + at * d + np.asarray(offset)), label, color=colour, fontsize=_pt(10), ha="center", va="center")

    axis_len = 1.25 * max(np.linalg.norm(a), 1.0)
    ax.plot(*np.stack([-0.3 * v["u"], axis_len * v["u"]]).T, color="0.6", lw=0.8, ls="-.")
    side = 0.12 * np.cross(v["u"], [0.0, 0.0, 1.0]) / max(np.linalg.norm(np.cross(v["u"], [0, 0, 1.0])), 1e-12)
    vector(o, v["u"], "k", "$\\mathbf{u}$", "u", lw=2.4, at=0.5, offset=-side)
    vector(o, a, "tab:green", "$\\mathbf{a}$", "a", at=0.9, offset=side)
    vector(o, v["p"], "tab:blue", "$\\mathbf{p}$", "p", at=1.08)
    vector(a, a + v["b"], "tab:orange", "$\\mathbf{b}$", "b", at=0.55, offset=(0, 0, 0.1))
    vector(a, a + v["c"], "tab:purple", "$\\mathbf{c}$", "c", at=1.12)
    vector(a, a + v["b_rot"], "tab:red", "$\\mathbf{b}'$", "b_rot", at=0.6, offset=(0, 0, 0.1))
    vector(o, v["p_rot"], "tab:brown", "$\\mathbf{p}'$", "p_rot", at=1.08)
    phi = np.linspace(0.0, 2 * np.pi, 181)
    circle = a + np.outer(np.cos(phi), v["b"]) + np.outer(np.sin(phi), v["c"])
    ax.plot(*circle.T, color="0.5", lw=0.6, ls=":")
    phi = np.linspace(0.0, theta, 61)
    arc = a + np.outer(np.cos(phi), 0.45 * v["b"]) + np.outer(np.sin(phi), 0.45 * v["c"])
    ax.plot(*arc.T, color="tab:red", lw=0.9)
    ax.text(*arc[len(arc) // 2], " $\\theta$", color="tab:red", fontsize=_pt(10))

    pts = np.vstack([o, circle, v["p"], v["p_rot"], axis_len * v["u"]])
    _equal_3d(ax, pts, margin=0.05, zoom=1.3)
    ax.view_init(*_equal_foreshortening_view(v["u"], v["b"], v["c"]))
    ax.set_proj_type("ortho")  # perspective would shorten the farther of b and c again
    ax.set_axis_off()
    fig.suptitle(
        f"Rodrigues: $\\mathbf{{p}}' = \\mathbf{{a}} + \\mathbf{{b}}\\cos\\theta + "
        f"\\mathbf{{c}}\\sin\\theta$, $\\theta$ = {np.degrees(theta):.0f}$^\\circ$",
        fontsize=_pt(9),
    )
    return fig
