"""Speed of the core model (rotation, distortion, camera) next to scipy and OpenCV.

Run standalone (``.venv/bin/python benchmarks/bench_core.py``) or through
``make bench``. Every row times camcourse and its peer on the same data (fixed
seeds) and prints the median of several runs, the ratio camcourse / peer and
the target of issue 2. For the inverse of distortion it also prints how far
each method lands from the true undistorted points. Nothing is asserted: the
figures are for people to read.
"""

from __future__ import annotations

import time

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from camcourse.camera import Camera
from camcourse.distortion import undistort
from camcourse.rotation import matrix_to_rotvec, rotvec_to_matrix

N = 1_000_000
N_PER_VECTOR = 10_000  # cv2.Rodrigues converts one vector per call: time this many, scale to N
K_STRONG = (-0.35, 0.12)
CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-14)


def median_time(func, runs):
    """Median wall-clock and CPU (process) seconds of ``runs`` calls, after one warm-up call.

    Returns ``(wall, cpu, result of the warm-up call)``. The CPU time is printed
    too because the machine is shared: other processes inflate wall time, and
    they do so unevenly between two rows measured a few seconds apart.
    """
    result = func()  # warm-up: imports, caches, page faults
    wall, cpu = [], []
    for _ in range(runs):
        w0, c0 = time.perf_counter(), time.process_time()
        func()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu)), result


def random_rotvecs(rng, n):
    r = rng.normal(size=(n, 3))
    r *= (rng.uniform(0, np.pi, n) / np.linalg.norm(r, axis=1))[:, None]
    return r


def main(runs: int = 5) -> None:
    rng = np.random.default_rng(20210322)
    rows = []
    scale = N / N_PER_VECTOR

    def row(name, ours, peer, peer_name, target, note="", peer_scale=1.0):
        rows.append((name, ours[0], ours[1], peer[0] * peer_scale, peer[1] * peer_scale, peer_name, target, note))

    # --- rotation vectors to matrices -------------------------------------------------
    r = random_rotvecs(rng, N)
    ours = median_time(lambda: rotvec_to_matrix(r), runs)
    row(
        "rotvec_to_matrix",
        ours,
        median_time(lambda: Rotation.from_rotvec(r).as_matrix(), runs),
        "scipy Rotation.from_rotvec(r).as_matrix()",
        "<= 2x",
    )
    few = r[:N_PER_VECTOR]
    row(
        "rotvec_to_matrix",
        ours,
        median_time(lambda: [cv2.Rodrigues(v) for v in few], 3),
        "cv2.Rodrigues, one vector per call (1e4 timed, x100)",
        "",
        peer_scale=scale,
    )

    # --- matrices to rotation vectors -------------------------------------------------
    R = ours[2]
    ours = median_time(lambda: matrix_to_rotvec(R), runs)
    row(
        "matrix_to_rotvec",
        ours,
        median_time(lambda: Rotation.from_matrix(R).as_rotvec(), runs),
        "scipy Rotation.from_matrix(R).as_rotvec()",
        "<= 0.5x",
    )
    rot = Rotation.from_matrix(R)
    row(
        "matrix_to_rotvec",
        ours,
        median_time(lambda: rot.as_rotvec(), runs),
        "scipy .as_rotvec() alone (from_matrix not timed)",
        "",
    )
    few_R = R[:N_PER_VECTOR]
    row(
        "matrix_to_rotvec",
        ours,
        median_time(lambda: [cv2.Rodrigues(M) for M in few_R], 3),
        "cv2.Rodrigues, one matrix per call (1e4 timed, x100)",
        "",
        peer_scale=scale,
    )

    # --- inverse of radial distortion ---------------------------------------------------
    # A 640 x 480 image at 500 px focal distance, corners included.
    s, pi = np.array([500.0, 500.0]), np.array([320.0, 240.0])
    K = np.array([[s[0], 0.0, pi[0]], [0.0, s[1], pi[1]], [0.0, 0.0, 1.0]])
    dist = np.array([K_STRONG[0], K_STRONG[1], 0.0, 0.0, 0.0])
    x_true = rng.uniform(-1, 1, (N, 2)) * [0.64, 0.48]
    r2 = (x_true**2).sum(axis=1, keepdims=True)
    y = x_true * (1 + K_STRONG[0] * r2 + K_STRONG[1] * r2**2)  # the closed form, not distort()
    xi = (y * s + pi).reshape(-1, 1, 2)

    ours = median_time(lambda: undistort(y, K_STRONG), runs)
    cv_default = median_time(lambda: cv2.undistortPoints(xi, K, dist), runs)
    cv_iterated = median_time(lambda: cv2.undistortPoints(xi, K, dist, None, None, None, CRITERIA), 3)
    errors = {
        "camcourse newton": np.abs(ours[2] - x_true).max(),
        "camcourse brent (first 2000 points)": np.abs(
            undistort(y[:2000], K_STRONG, method="brent") - x_true[:2000]
        ).max(),
        "cv2 default (5 iterations)": np.abs(cv_default[2].reshape(-1, 2) - x_true).max(),
        "cv2 criteria (COUNT+EPS, 200, 1e-14)": np.abs(cv_iterated[2].reshape(-1, 2) - x_true).max(),
    }
    row("undistort", ours, cv_default, "cv2.undistortPoints(xi, K, dist)", "<= 1.3x")
    row("undistort", ours, cv_iterated, "cv2.undistortPoints(..., criteria=(COUNT+EPS, 200, 1e-14))", "<= 0.5x")
    cam = Camera(rotvec=[0.1, -0.2, 0.3], t=[0.5, -0.3, -8.0], pi=pi, s=s, k=K_STRONG)
    xi_flat = xi.reshape(-1, 2)
    row(
        "Camera.to_canonical",
        median_time(lambda: cam.to_canonical(xi_flat), runs),
        cv_default,
        "cv2.undistortPoints(xi, K, dist)",
        "",
        "pixels in, canonical out, as cv2",
    )

    # --- projection ------------------------------------------------------------------------
    X = np.column_stack([x_true * 10.0, np.full(N, 10.0)])
    W = Rotation.from_rotvec(np.array(cam.rotvec)).inv().apply(X) + cam.t
    Kc, distc, rvec, tvec = cam.to_opencv()
    ours = median_time(lambda: cam.project(W), runs)
    peer = median_time(lambda: cv2.projectPoints(W, rvec, tvec, Kc, distc), runs)
    gap = np.abs(ours[2] - peer[2][0].reshape(-1, 2)).max()
    row(
        "Camera.project",
        ours,
        peer,
        "cv2.projectPoints(W, rvec, tvec, K, dist)",
        "",
        f"max |camcourse - cv2| = {gap:.1e} px",
    )

    # --- the table ---------------------------------------------------------------------------
    print(
        f"{N:.0e} points / vectors each; median of {runs} runs after a warm-up (3 runs for cv2's "
        f"per-vector loops and iterated undistortPoints); cv2 {cv2.__version__}"
    )
    head = f"{'name':20s} {'camcourse s':>11s} {'peer s':>8s} {'ratio':>7s} {'target':>7s} {'cpu ratio':>9s}  peer"
    print(head)
    print("-" * 110)
    for name, ours_w, ours_c, peer_w, peer_c, peer_name, target, note in rows:
        print(
            f"{name:20s} {ours_w:11.4f} {peer_w:8.4f} {ours_w / peer_w:6.2f}x {target:>7s} "
            f"{ours_c / peer_c:8.2f}x  {peer_name}" + (f"  [{note}]" if note else "")
        )
    print("ratio = camcourse / peer wall-clock time; cpu ratio = the same with process CPU time.")
    print(
        f"\nundistort at k = {K_STRONG}, {N:.0e} points of a 640 x 480 image (f = 500 px), "
        "max |x - x_true| in canonical units:"
    )
    for name, err in errors.items():
        print(f"  {name:40s} {err:.1e}   ({err * 500:.1e} px)")


if __name__ == "__main__":
    main()
