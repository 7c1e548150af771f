"""Strapdown speed: 4600 s of 200 Hz IMU (920 000 samples) through nav.strapdown.integrate.

Prints the time, samples/s, ratio to real time, the numba/reference ratio (reference on a
subset), the per-call overhead of block-wise use (20 samples per call, as a 10 Hz filter
does) and the result of the same run block-wise vs one shot.  Target: <= 1 s.

    python benchmarks/strapdown_speed.py
"""

from __future__ import annotations

import time

import numpy as np

from nav import earth
from nav import rotations as rot
from nav import strapdown as sd


def main():
    fs, dur = 200.0, 4600.0
    n = int(fs * dur)
    lat = np.radians(34.0)
    rng = np.random.default_rng(0)
    c = rot.euler_to_mat_nb(0.01, -0.02, 1.0)
    w_b = c.T @ earth.omega_ie_n(lat)
    f_b = -c.T @ earth.gravity_n(lat, 0.0)
    # a stationary IMU with noise and vibration (all terms of the algorithm active)
    dth = w_b / fs + rng.normal(0, 1e-6, (n, 3))
    dv = f_b / fs + rng.normal(0, 1e-4, (n, 3))
    s0 = sd.initial_state(lat=lat, lon=0.0, h=0.0, mat_nb=c)
    sd.integrate(s0, dth[:100], dv[:100], 1 / fs)  # compile / load the cache
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        s1, hist = sd.integrate(s0, dth, dv, 1 / fs, decimate=200)
        best = min(best, time.perf_counter() - t0)
    m = 20000
    t0 = time.perf_counter()
    sd.integrate_reference(s0, dth[:m], dv[:m], 1 / fs)
    t_ref = (time.perf_counter() - t0) * n / m
    # block-wise, 20 samples per call
    t0 = time.perf_counter()
    s = s0
    for i in range(0, n, 20):
        s, _ = sd.integrate(s, dth[i:i + 20], dv[i:i + 20], 1 / fs, decimate=0)
    t_blk = time.perf_counter() - t0
    diff = np.max(np.abs(s.packed()[:11] - s1.packed()[:11]))
    print(f"samples                    {n}  ({dur:.0f} s at {fs:.0f} Hz)")
    print(f"numba one call             {best:8.3f} s   ({n / best / 1e6:.1f} M samples/s, "
          f"{dur / best:,.0f} x real time)   target <= 1 s: {'OK' if best <= 1 else 'MISSED'}")
    print(f"plain-Python reference     {t_ref:8.1f} s   (extrapolated from {m} samples); "
          f"numba is {t_ref / best:,.0f} x faster")
    print(f"block-wise, 20 per call    {t_blk:8.3f} s   ({n // 20} calls, "
          f"{t_blk / (n // 20) * 1e6:.1f} us per call incl. kernel; "
          f"max state difference to one call {diff:.1e})")


if __name__ == "__main__":
    main()
