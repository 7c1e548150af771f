"""Time to simulate the paper drive (4600 s) against real time, stage by stage.

Run:  python benchmarks/simulate_drive_speed.py [--rate 200] [--also-1000] [--issue9]

``--issue9`` also times the issue-9 Monte-Carlo drives side by side: ``paper-climb``
with the ``residual`` datasheet IMU on the ideal vehicle, the real vehicle (slip,
heave, vibration, lever arm, latency) and the real vehicle with a Janus pair, each
against real time and against the ideal vehicle, with the load average beside it.

Prints, for the 4600 s ``paper`` scenario with the ``paper`` IMU preset: the wall
time of each stage (trajectory + exact position, exact IMU increments, IMU
errors, LDV track, GNSS + truth, HDF5 write), the total, the speed-up over real
time, and a naive baseline (the same increments computed one interval at a
time in a Python loop, timed on 2000 intervals and extrapolated).
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from nav.drive import write_drive
from nav.sim.drive import simulate_drive, simulate_gnss, simulate_ldv_track
from nav.sim.imu import apply_imu_errors, body_rates, exact_increments, imu_preset, mount_matrix
from nav.sim.trajectory import scenario


def _t(fn, *a, **k):
    t0 = time.perf_counter()
    out = fn(*a, **k)
    return time.perf_counter() - t0, out


def run(rate):
    real = 4600.0
    rows = []
    dt_traj, traj = _t(scenario, "paper", seed=1)
    rows.append(("trajectory + exact position", dt_traj))
    mat_bv = mount_matrix(math.radians(0.3), math.radians(0.2))
    dt_inc, (t, dth, dv) = _t(exact_increments, traj, rate, mat_bv=mat_bv)
    rows.append((f"exact IMU increments ({len(t)} x 4 GL nodes)", dt_inc))
    dt_err, _ = _t(apply_imu_errors, dth, dv, rate, imu_preset("paper"), seed=1)
    rows.append(("IMU errors (paper preset)", dt_err))
    rng = np.random.default_rng(1)
    dt_ldv, _ = _t(simulate_ldv_track, traj, rng, rate_hz=50.0, scale_error=0.002,
                   dropout_rate_hz=0.002)
    rows.append(("LDV track (50 Hz, 8 GL nodes/frame)", dt_ldv))
    dt_gnss, _ = _t(simulate_gnss, traj, rng)
    rows.append(("GNSS (1 Hz)", dt_gnss))
    dt_all, drive = _t(simulate_drive, "paper", imu="paper", imu_rate_hz=rate)
    rows.append(("simulate_drive total (incl. truth 10 Hz)", dt_all))
    with tempfile.TemporaryDirectory() as d:
        dt_w, _ = _t(write_drive, Path(d) / "paper.h5", drive)
        size = (Path(d) / "paper.h5").stat().st_size
    rows.append((f"write HDF5 ({size / 1e6:.0f} MB)", dt_w))
    # naive baseline: one interval at a time
    x, w = np.polynomial.legendre.leggauss(4)
    h = 0.5 / rate
    n_naive = 2000
    t0 = time.perf_counter()
    for k in range(n_naive):
        tn = 300.0 + k / rate + h * (1 + x)
        om, f = body_rates(traj, tn, mat_bv=mat_bv)
        _ = (om.T @ w) * h, (f.T @ w) * h
    naive = (time.perf_counter() - t0) / n_naive * len(t)
    print(f"\npaper drive, {real:.0f} s at {rate:g} Hz IMU")
    print(f"{'stage':48s} {'wall s':>9s} {'x real time':>12s}")
    for name, sec in rows:
        print(f"{name:48s} {sec:9.3f} {real / sec:12.0f}")
    total = dt_all + dt_w
    print(f"{'simulate + write':48s} {total:9.3f} {real / total:12.0f}")
    print(f"{'naive per-interval loop (extrapolated)':48s} {naive:9.1f} {real / naive:12.1f}"
          f"   -> vectorised increments {naive / dt_inc:.0f}x faster")


def run_issue9(rate, seed=1):
    import os

    real = 4600.0
    rows = []
    for label, kw in (("ideal vehicle", dict(vehicle="ideal")),
                      ("real vehicle", dict(vehicle="real")),
                      ("real vehicle + Janus pair", dict(vehicle="real", janus=True))):
        load = os.getloadavg()[0]
        c0 = time.process_time()
        dt, _ = _t(simulate_drive, "paper-climb", imu="residual", imu_rate_hz=rate, seed=seed,
                   **kw)
        rows.append((label, dt, time.process_time() - c0, load))
    print(f"\npaper-climb, {real:.0f} s at {rate:g} Hz IMU, residual IMU "
          f"(simulate_drive, seed {seed}; 1-min load average before each run)")
    print("(CPU s: this process's CPU time, close to the wall time of an idle machine)")
    print(f"{'drive':32s} {'wall s':>8s} {'CPU s':>7s} {'x real time':>12s} {'/ ideal':>8s} "
          f"{'load':>6s}")
    for label, dt, cpu, load in rows:
        print(f"{label:32s} {dt:8.2f} {cpu:7.2f} {real / dt:12.0f} {dt / rows[0][1]:8.2f} "
              f"{load:6.2f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--also-1000", action="store_true", help="also time a 1000 Hz IMU")
    ap.add_argument("--issue9", action="store_true",
                    help="also time the issue-9 drives (ideal, real, real + Janus)")
    ap.add_argument("--only-issue9", action="store_true", help="time only the issue-9 drives")
    a = ap.parse_args()
    if a.issue9 or a.only_issue9:
        run_issue9(a.rate)
    if a.only_issue9:
        return
    run(a.rate)
    if a.also_1000:
        run(1000.0)


if __name__ == "__main__":
    main()
