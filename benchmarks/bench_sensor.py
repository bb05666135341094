"""Speed of camcourse.color demosaicing and camcourse.sensor.Sensor.capture on a 4000 x 3000 frame.

Peers: OpenCV's bilinear Bayer conversion (uint16), colour-demosaicing's
bilinear and Malvar (2004) implementations, a float32 copy of the RGB result
(the floor no demosaicer can beat: it must write that much memory), and a plain
float64 NumPy sensor chain; ``Sensor.capture`` (the literal Poisson chain) has
the 0.6 s target. Figures are printed, not asserted. Run with ``.venv/bin/python benchmarks/bench_sensor.py``.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from camcourse.color import demosaic_bilinear, demosaic_malvar
from camcourse.sensor import Sensor

H, W = 3000, 4000


def best_time(func, repeat=3):
    """Smallest wall time of ``repeat`` calls (the least disturbed by other load)."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - t0)
    return best


def plain_numpy_capture(sensor, flux, t, rng):
    """The Figure 10 chain written the obvious way, in float64 (the reference point)."""
    K = sensor.system_gain
    shot = rng.poisson(flux * t * sensor.fill_factor * sensor.quantum_efficiency)
    dark = rng.poisson(sensor.dark_current * t, size=flux.shape)
    read = rng.normal(0.0, sensor.read_noise, size=flux.shape)
    y = sensor.black_level + K * (shot + dark + read)
    y = np.minimum(y, sensor.black_level + K * sensor.full_well)
    return np.clip(np.round(y), 0, sensor.max_dn)


def main():
    printoptions = np.get_printoptions()  # colour-demosaicing switches to legacy printing
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import colour_demosaicing as cd
    np.set_printoptions(**printoptions)
    import cv2

    rng = np.random.default_rng(0)
    # a smooth-ish 12-bit scene, RGGB mosaic
    raw16 = rng.integers(0, 4096, (H, W), dtype=np.uint16)
    raw32 = raw16.astype(np.float32)
    raw64 = raw16.astype(np.float64)
    rgb32 = demosaic_bilinear(raw32)

    rows = []
    t_bil = best_time(lambda: demosaic_bilinear(raw32, "RGGB"), 5)
    t_mal = best_time(lambda: demosaic_malvar(raw32, "RGGB"), 3)
    t_copy = best_time(lambda: rgb32.copy(), 5)
    t_cv = best_time(lambda: cv2.cvtColor(raw16, cv2.COLOR_BayerBG2RGB), 5)  # OpenCV's name for RGGB
    t_cd_bil = best_time(lambda: cd.demosaicing_CFA_Bayer_bilinear(raw64, "RGGB"), 2)
    t_cd_mal = best_time(lambda: cd.demosaicing_CFA_Bayer_Malvar2004(raw64, "RGGB"), 1)
    rows += [
        ("demosaic_bilinear f32", t_bil, "float32 copy of RGB", t_copy),
        ("demosaic_bilinear f32", t_bil, "cv2 bilinear uint16", t_cv),
        ("demosaic_bilinear f32", t_bil, "colour-demosaicing bilinear", t_cd_bil),
        ("demosaic_malvar f32", t_mal, "float32 copy of RGB", t_copy),
        ("demosaic_malvar f32", t_mal, "colour-demosaicing Malvar2004", t_cd_mal),
    ]

    sensor = Sensor()
    flux = rng.uniform(0, 35000, (H, W)).astype(np.float32)
    t_exact = best_time(lambda: sensor.capture(flux, 1.0, rng=1), 3)
    flux64 = flux.astype(np.float64)
    t_plain = best_time(lambda: plain_numpy_capture(sensor, flux64, 1.0, np.random.default_rng(1)), 2)
    rows += [
        ("Sensor.capture", t_exact, "plain float64 numpy chain", t_plain),
    ]

    print(f"{W} x {H} frame; best of several runs, seconds; ratio = camcourse / peer")
    print(f"{'name':28s} {'camcourse':>10s}  {'peer':32s} {'peer time':>10s} {'ratio':>7s}")
    for name, ours, peer, theirs in rows:
        print(f"{name:28s} {ours:10.3f}  {peer:32s} {theirs:10.3f} {ours / theirs:7.2f}")
    print("targets: demosaic_bilinear <= 0.15 s, demosaic_malvar <= 0.5 s, Sensor.capture <= 0.6 s")


if __name__ == "__main__":
    main()
