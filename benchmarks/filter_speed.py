"""Speed of the SINS/LDV filter on the seed paper's 4600 s drive (target: <= 10 s).

    python benchmarks/filter_speed.py [--drive DRIVE.h5]

Simulates the ``paper`` scenario (200 Hz IMU, 50 Hz LDV) unless a drive is given, then
times ``nav.navigate.navigate`` for pure INS, the 14-state and the 18-state SINS/LDV
filters (1 s epochs, 0.1 s and 0.2 s prediction steps) and the RTS smoother, and prints
seconds, the ratio to real time and to the 10 s target.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drive", default=None)
    args = ap.parse_args()
    from nav.drive import load_drive
    from nav.navigate import NavOptions, navigate

    if args.drive is None:
        from nav.sim.drive import write_simulated_drive

        tmp = Path(tempfile.mkdtemp()) / "paper.h5"
        t = time.perf_counter()
        write_simulated_drive(tmp, scenario="paper", imu="paper-residual", seed=1)
        print(f"simulated the paper drive in {time.perf_counter() - t:.1f} s")
        path = tmp
    else:
        path = args.drive
    d = load_drive(path)
    dur = d.imu_t[-1] - d.imu_t[0]
    # warm-up (numba compile / caches)
    navigate(d.__class__(**{**d.__dict__, "imu_t": d.imu_t[:4000], "dtheta": d.dtheta[:4000],
                            "dvel": d.dvel[:4000]}), options=NavOptions(mode="ins"))
    print(f"drive: {dur:.0f} s, {len(d.imu_t)} IMU samples, "
          f"{int(d.ldv_track.valid.sum())} valid LDV frames")
    print(f"{'configuration':52s} {'seconds':>8s} {'x real time':>12s} {'/ 10 s target':>14s}")
    cases = [
        ("pure INS (covariance propagated)", NavOptions(mode="ins")),
        ("SINS/LDV paper14, predict 0.1 s", NavOptions(layout="paper14")),
        ("SINS/LDV extended18, predict 0.1 s", NavOptions(layout="extended18")),
        ("SINS/LDV extended18, predict 0.2 s", NavOptions(predict_dt_s=0.2)),
        ("SINS/LDV extended18, displacement 5 s", NavOptions(ldv_update="displacement")),
        ("SINS/LDV extended18 + RTS smoother", NavOptions(smooth=True)),
    ]
    for name, o in cases:
        t = time.perf_counter()
        navigate(d, options=o)
        s = time.perf_counter() - t
        print(f"{name:52s} {s:8.2f} {dur / s:12.0f} {s / 10.0:14.2f}")


if __name__ == "__main__":
    main()
