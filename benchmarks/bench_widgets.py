"""Update time of each explorer in camcourse.widgets (issue 5: at most 50 ms per slider move).

One "update" is what a slider move costs in the notebook: ``explorer.update(...)``
(validation, the library computation, moving the artists) plus a full
``fig.canvas.draw()`` on Agg at the notebook figure size (8 x 3.5 in, 100 dpi).
Each explorer is driven through a cycle of control moves that covers every
control; the median over the moves is reported.

The peer is what the explorers avoid: rebuilding the figure from scratch for
every move (a new explorer: figure, axes, artists, computation, draw), which
is what ``ipywidgets.interact`` around a plotting function does.

Run: ``.venv/bin/python benchmarks/bench_widgets.py`` (about 20 s).
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from camcourse import widgets  # noqa: E402

TARGET_MS = 50.0

# Control moves per explorer: every control moves at least once, in small
# steps as a slider drag produces them.
MOVES = {
    "ApertureExplorer": [{"f_number": n} for n in (1.4, 2.0, 2.8, 4.0, 5.6, 8.0, 11.0, 16.0)]
    + [{"focus_distance": d} for d in (500.0, 1000.0, 3000.0, 8000.0)]
    + [{"focal_length": f} for f in (18.0, 35.0, 85.0, 135.0)],
    "DistortionExplorer": [{"k1": k} for k in np.linspace(-0.5, 0.5, 9)]
    + [{"k2": k} for k in (-0.2, 0.0, 0.2)]
    + [{"crop": c} for c in (1.5, 2.5, 3.7, 1.0)],
    "CameraExplorer": [{"rotvec": (0.43 + d, 0.77, 0.18)} for d in (-0.2, -0.1, 0.0, 0.1)]
    + [{"t": (10.0, -3.0, z)} for z in (-12.0, -10.0, -8.0)]
    + [{"s1": s, "s2": s} for s in (500.0, 700.0)]
    + [{"pi": (300.0, 250.0)}, {"pi": (320.0, 240.0)}],
    "RotationExplorer": [{"angle": a} for a in np.linspace(0.2, 2 * np.pi - 0.2, 8)]
    + [{"azimuth": a} for a in (-1.0, 0.0, 1.0)]
    + [{"elevation": e} for e in (-0.5, 0.0, 0.8)],
    "CalibrationExplorer": [{"noise": n} for n in (0.1, 0.3, 0.6, 1.0, 2.0)]
    + [{"n_points": n} for n in (20, 60, 108)]
    + [{"target": "planar"}, {"target": "3-D"}],
    "SensorExplorer": [{"exposure_time": t} for t in (1e-3, 1e-2, 1 / 30, 0.3)]
    + [{"iso": i} for i in (100, 400, 1600, 6400)]
    + [{"f_number": n} for n in (2.8, 8.0, 16.0)]
    + [{"brightness": b} for b in (1e6, 1e7, 5e7)],
    "BayerExplorer": [{"pattern": p} for p in ("RGGB", "BGGR", "GRBG", "GBRG")]
    + [{"method": m} for m in ("malvar", "bilinear")]
    + [{"zoom": z} for z in (1, 2, 4, 8, 1)],
}


def _time_updates(explorer, moves, repeat):
    """Wall-clock and CPU seconds of each update + draw."""
    wall, cpu = [], []
    for _ in range(repeat):
        for change in moves:
            t0, c0 = time.perf_counter(), time.process_time()
            explorer.update(**change)
            explorer.fig.canvas.draw()
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
    return wall, cpu


def _time_live(explorer, moves, repeat):
    """Wall-clock seconds of each update as a notebook runs it: the widget built, the live picture made."""
    explorer.widget  # noqa: B018
    for change in moves:
        explorer.update(**change)
    wall = []
    for _ in range(repeat):
        for change in moves:
            t0 = time.perf_counter()
            explorer.update(**change)
            wall.append(time.perf_counter() - t0)
    return wall


def _time_rebuilds(cls, moves):
    times = []
    for change in moves:
        t0 = time.perf_counter()
        ex = cls(**change)
        ex.fig.canvas.draw()
        times.append(time.perf_counter() - t0)
    return times


def main(repeat=3):
    rows = []
    for name, moves in MOVES.items():
        cls = getattr(widgets, name)
        ex = cls()
        ex.fig.canvas.draw()
        _time_updates(ex, moves, 1)  # warm caches (fonts, FFT plans)
        upd, cpu = _time_updates(ex, moves, repeat)
        # A rebuild starts from the defaults; apply cumulative settings so that
        # both sides render the same states.
        state, cumulative = {}, []
        for change in moves:
            state.update(change)
            cumulative.append(dict(state))
        rebuild = _time_rebuilds(cls, cumulative)
        med, worst = 1e3 * statistics.median(upd), 1e3 * max(upd)
        peer = 1e3 * statistics.median(rebuild)
        live = 1e3 * statistics.median(_time_live(cls(), moves, repeat))
        rows.append((name, med, worst, 1e3 * statistics.median(cpu), peer, live))
    w, h = widgets.FIGSIZE
    print(
        f"explorer update = update() + fig.canvas.draw() on Agg, figure {w:g} x {h:g} in at "
        f"{widgets._DPI} dpi; median over the moves x {repeat}; peer = rebuild the figure per move"
    )
    print(
        "camcourse = median wall-clock ms, worst = slowest move, cpu = median CPU ms of this process "
        "(less sensitive to other jobs on a shared machine)"
    )
    print(
        "live = one update with the widget built, as in a notebook: only the moving artists redrawn over a "
        "kept background, PNG encoded (widgets module docstring, 'Live pictures')"
    )
    print(
        f"{'name':22s} {'camcourse ms':>13s} {'worst ms':>9s} {'cpu ms':>7s} {'peer ms':>9s} {'ratio':>6s}"
        f" {'live ms':>8s}  target {TARGET_MS:g} ms"
    )
    for name, med, worst, cpu, peer, live in rows:
        ok = "ok" if med <= TARGET_MS else ("ok (cpu)" if cpu <= TARGET_MS else "SLOW")
        print(f"{name:22s} {med:13.1f} {worst:9.1f} {cpu:7.1f} {peer:9.1f} {med / peer:6.2f} {live:8.1f}  {ok}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"(1-minute load average during the run: {load:.2f} on {os.cpu_count()} cores)")
    return rows


if __name__ == "__main__":
    main()
