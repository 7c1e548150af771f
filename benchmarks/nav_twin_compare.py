"""The navigator against its linearised twin, drive by drive (issue 9).

    python benchmarks/nav_twin_compare.py [--seeds 1-20] [--imu seed-spec] [--row a]
                                          [--samples 100] [--no-gm]

For each drive (``nav_monte_carlo._drive``, seed = run number) this runs the real navigator
(``ldv navigate --mode ins+ldv``: beam20 filter and RTS smoother, datasheet tuning
:func:`nav.navigate.tuning_from_imu_spec`) and its *twin*: the same datasheet-tuned filter
and smoother on the problem linearised along the truth, with errors drawn from the true
statistics (:func:`nav_bound.bound_run` with ``filter_tuning``).  Printed per drive:

* the navigator's final smoothed horizontal sigma (E, N) beside the twin's claimed one
  (they agree when the navigator's covariance recursion is its twin's) and the twin's
  actual one (the exact error covariance of the mistuned filter);
* the heading sigma at the start of motion, filtered / smoothed, of both;
* the navigator's heading error (smoothed) at the start of motion and at the end;
* the navigator's max horizontal error, filtered and smoothed, and its quantile in the
  twin's distribution of that max on the same drive (``--samples`` error histories).

Summary: mean and median of those quantiles (uniform on [0, 1] if the navigator's errors
are distributed as its twin says: mean 0.5 +- 0.29 / sqrt(n)), the smoothed heading NEES
at the start of motion, and ``|final error| / actual RSS sigma`` (median and mean square).

``--no-gm`` simulates the IMU without its Gauss-Markov bias instability (the twin keeps
the datasheet's bias random walk): shows how much of a drive's error the realised bias
wander carries.  About 15-25 s per drive (load 1.5-3).

Measured (2026-12-23, load 1.6-3.3; seeds 1-36 with the same computation in a scratch
script, 37-50 with this one): on all 50 seed-spec row-a drives the navigator's final
smoothed sigma equals the twin's claimed one to 0.1 m and its heading sigma at the start
of motion to 1" smoothed (206" vs 212" filtered): the covariance recursion is its twin's.
Quantile of the navigator's smoothed max in its twin's distribution: mean 0.54 (uniform
0.50 +- 0.04), median 0.57; filtered mean 0.47; smoothed heading NEES at the start of
motion 1.24 (50 drives).  Seeds 1-20 alone: smoothed quantile mean 0.57, median 0.70 (the
navigator's median max 27.5 m); seeds 21-36: 0.51 / 0.54 (22.2 m); 37-50: 0.53 / 0.47
(16.3 m).  residual IMU, seeds 1-12: 0.59 / 0.67, heading NEES 1.03.  ``--no-gm`` on the
worst seed-spec drives: seed 7 smoothed max 66.3 -> 14.9 m (its y-gyro instability
wanders from -0.0015 to +0.0052 deg/h, 2.8 sigma of the Gauss-Markov change), 49: 62.3 ->
32.4, 1: 30.2 -> 7.6, 2: 34.0 -> 41.1.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

_ARCSEC = math.pi / 180.0 / 3600.0


def _seeds(text):
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def compare(imu, row, seed, *, samples=100, gm=True):
    """Navigator and twin on one drive: dict of the figures printed by :func:`main`."""
    from nav_bound import bound_run, true_parameters, true_tuning
    from nav_monte_carlo import _drive, _truth_errors

    from nav.navigate import NavOptions, navigate, tuning_from_imu_spec
    from nav.sim.imu import imu_preset

    spec = imu_preset(imu)
    ds = tuning_from_imu_spec(spec)
    if gm:
        d = _drive(imu, row, seed, None)
    else:
        from nav.sim.drive import simulate_drive

        kw = dict(imu=imu, seed=seed, ldv_scale_error=1e-3, ldv_mount_yaw_deg=0.05,
                  ldv_mount_pitch_deg=0.1, beam_angle_deg=60.0,
                  imu_overrides=dict(gyro_instability_dph=0.0, accel_instability_mg=0.0))
        if row == "a":
            d = simulate_drive("paper-climb", vehicle="ideal", **kw)
        else:
            d = simulate_drive("paper-climb", vehicle="real", janus=(row == "c"), **kw)
    run = navigate(d, options=NavOptions(smooth=True, tuning=ds))
    out = {"seed": seed}
    for name, res in (("f", run.result), ("s", run.smoothed)):
        de, dn, dpsi = _truth_errors(res, d)
        hs = np.radians(res.extra["att_sigma_deg"][:, 2])
        i0 = int(np.searchsorted(res.t - res.t[0], d.init["static_s"] + 1.0))
        out[name] = dict(max=float(np.hypot(de, dn).max()), fin=float(np.hypot(de[-1], dn[-1])),
                         sig_fin=res.extra["pos_sigma_m"][-1, :2].copy(), hdg0=dpsi[i0],
                         hsig0=hs[i0], hdg_end=dpsi[-1], hsig_end=hs[-1])
    b = bound_run(d, true_tuning(spec, ds), NavOptions(), samples=samples,
                  rng=np.random.default_rng(1000 + seed), true_params=true_parameters(d),
                  filter_tuning=ds)
    m = b["mis"]
    j0 = int(np.searchsorted(b["t"] - b["t"][0], d.init["static_s"] + 1.0))
    out["twin"] = dict(sig_claim=m["sig_f"][-1], sig_act=m["sig_act"],
                       hsig0_f=m["hdg_f"][j0], hsig0_s=m["hdg_s"][j0],
                       max_s_med=float(np.median(m["max_s"])),
                       q_s=float(np.mean(m["max_s"] < out["s"]["max"])),
                       q_f=float(np.mean(m["max_f"] < out["f"]["max"])))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1-20", help="e.g. 1-20 or 1,5,7")
    ap.add_argument("--imu", default="seed-spec")
    ap.add_argument("--row", default="a")
    ap.add_argument("--samples", type=int, default=100)
    ap.add_argument("--no-gm", action="store_true",
                    help="realisation without the Gauss-Markov bias instability")
    args = ap.parse_args()
    t0 = time.perf_counter()
    res = []
    for seed in _seeds(args.seeds):
        t1 = time.perf_counter()
        r = compare(args.imu, args.row, seed, samples=args.samples, gm=not args.no_gm)
        res.append(r)
        f, s, tw = r["f"], r["s"], r["twin"]
        print(f"seed {seed:3d}: final sigma E,N nav {s['sig_fin'][0]:5.1f} {s['sig_fin'][1]:5.1f}"
              f" twin claimed {tw['sig_claim'][0]:5.1f} {tw['sig_claim'][1]:5.1f} actual "
              f"{tw['sig_act'][0]:5.1f} {tw['sig_act'][1]:5.1f} m | hdg sigma at motion f/s nav "
              f"{f['hsig0'] / _ARCSEC:4.0f}/{s['hsig0'] / _ARCSEC:3.0f}\" twin "
              f"{tw['hsig0_f'] / _ARCSEC:4.0f}/{tw['hsig0_s'] / _ARCSEC:3.0f}\" | nav hdg err s "
              f"{s['hdg0'] / _ARCSEC:5.0f}\" end {s['hdg_end'] / _ARCSEC:5.0f}\" | max f/s "
              f"{f['max']:5.1f}/{s['max']:5.1f} m, twin median max s {tw['max_s_med']:5.1f}, "
              f"quantile f/s {tw['q_f']:.2f}/{tw['q_s']:.2f} ({time.perf_counter() - t1:.0f} s)",
              flush=True)
    n = len(res)
    qs = np.array([r["twin"]["q_s"] for r in res])
    qf = np.array([r["twin"]["q_f"] for r in res])
    z0 = np.array([r["s"]["hdg0"] / r["s"]["hsig0"] for r in res])
    zf = np.array([r["s"]["fin"] / math.hypot(*r["twin"]["sig_act"]) for r in res])
    print(f"{n} drives, IMU {args.imu}, row {args.row}{', no GM' if args.no_gm else ''}: "
          f"median max filt/smooth nav {np.median([r['f']['max'] for r in res]):.1f}/"
          f"{np.median([r['s']['max'] for r in res]):.1f} m; quantile in twin: smoothed mean "
          f"{qs.mean():.2f} median {np.median(qs):.2f}, filtered mean {qf.mean():.2f} median "
          f"{np.median(qf):.2f} (uniform: mean 0.5 +- {0.289 / math.sqrt(n):.2f}); smoothed "
          f"heading NEES at start of motion {np.mean(z0 ** 2):.2f}; |final| / actual RSS sigma "
          f"median {np.median(zf):.2f}, mean square {np.mean(zf ** 2):.2f}; "
          f"{time.perf_counter() - t0:.0f} s (load {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
