"""Monte Carlo of SINS/LDV on drives of the paper's shape with a sustained climb (issue 9).

    python benchmarks/nav_monte_carlo.py [--runs 20] [--imu residual,seed-spec] [--rows a,b,c]
                                         [--procs 2] [--duration S] [--filter beam20]
                                         [--ldv-coloured-psd S] [--init-position-sigma M]
                                         [--bias-sigma-factor F]

Every run simulates a ``paper-climb`` drive (:mod:`nav.sim`: 300 s stand-still, 4300 s on
knots, about 60-70 km, 500 m of climb; seed = run number) with the IMU's turn-on biases drawn
from the datasheet preset (so the realisation never equals the tuning), and navigates it
with the filter tuned from the datasheet alone (:func:`nav.navigate.tuning_from_imu_spec`),
forward filter and RTS smoother.  The start position in /init carries the error of the
start-point survey the navigator assumes (``NavOptions.position_sigma_m``, 1 m per axis,
drawn per seed: ``simulate_drive(init_position_sigma_m=...)``; ``--init-position-sigma 0``
writes the true start, as before issue 9's NEES check).  Rows:

(a) clean: the ideal vehicle (it moves along the LDV axis; no lever arm, latency, slip or
    heave);
(b) real vehicle: body along its forward axis with slip in turns, suspension heave, pitch
    and roll vibration, lever arm about 1 m, true latency 5 ms against 0 nominal, coloured
    LDV noise;
(c) (b) with a Janus pair (second, aft-down beam).

On rows (b) and (c) the filter is told the coloured LDV noise's relative low-frequency density
(``NavOptions.ldv_model_psd_rel``) as an ``ldv allan`` analysis of a bench record of that LDV
reads it (``janus_scale.characterise_coloured_psd``), or ``--ldv-coloured-psd``.

Printed per IMU and row: median and 95th percentile of the maximum horizontal error
(filtered, smoothed, m, and as % of the distance), the final scale error (ppm) and how often
it lies within 20 ppm and within 2 sigma, the latency error (ms), and the NEES of the
horizontal position (2 dof) and of the heading (1 dof): the run-averaged NEES per epoch and
the share of epochs inside the 95 % chi-square bounds of that average, with the mean.
Runs in ``--procs`` processes (multiprocessing).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

import numpy as np

ROWS = {"a": "clean", "b": "real vehicle", "c": "real vehicle, Janus pair"}


def _drive(imu, row, seed, duration, init_sigma=0.0):
    from nav.sim.drive import simulate_drive

    kw = dict(imu=imu, seed=seed, duration_s=duration, ldv_scale_error=1e-3,
              ldv_mount_yaw_deg=0.05, ldv_mount_pitch_deg=0.1, beam_angle_deg=60.0,
              init_position_sigma_m=init_sigma)
    if row == "a":
        return simulate_drive("paper-climb", vehicle="ideal", **kw)
    return simulate_drive("paper-climb", vehicle="real", janus=(row == "c"), **kw)


def _truth_errors(res, d):
    from nav import earth

    tr = d.truth
    t = res.t
    lat_t = np.radians(np.interp(t, tr["t"], tr["lla"][:, 0]))
    lon_t = np.radians(np.interp(t, tr["t"], tr["lla"][:, 1]))
    r_m, r_n = earth.radii(lat_t)
    dn = (np.radians(res.lla_deg[:, 0]) - lat_t) * r_m
    de = (np.radians(res.lla_deg[:, 1]) - lon_t) * r_n * np.cos(lat_t)
    hd = np.unwrap(np.radians(tr["att_deg"][:, 2]))
    dpsi = (np.radians(res.att_deg[:, 2]) - np.interp(t, tr["t"], hd) + math.pi) \
        % (2 * math.pi) - math.pi
    return de, dn, dpsi


def one_run(args):
    imu, row, seed, duration, layout, psd_rel, init_sigma, bias_factor = args
    from nav.navigate import NavOptions, navigate, tuning_from_imu_spec
    from nav.sim.imu import imu_preset

    t0 = time.perf_counter()
    d = _drive(imu, row, seed, duration, init_sigma)
    t_sim = time.perf_counter() - t0
    tun = tuning_from_imu_spec(imu_preset(imu))
    if bias_factor != 1.5:   # tuning_from_imu_spec's 1.5x on the turn-on bias sigmas
        tun = dataclasses.replace(tun, gyro_bias_deg_h=tun.gyro_bias_deg_h * bias_factor / 1.5,
                                  accel_bias_mg=tun.accel_bias_mg * bias_factor / 1.5)
    t0 = time.perf_counter()
    run = navigate(d, options=NavOptions(layout=layout, smooth=True, tuning=tun,
                                         ldv_model_psd_rel=psd_rel))
    t_nav = time.perf_counter() - t0
    out = {"imu": imu, "row": row, "seed": seed, "t_sim": t_sim, "t_nav": t_nav,
           "init_sigma": init_sigma, "bias_factor": bias_factor}
    dist = float(np.trapezoid(d.truth["speed_mps"], d.truth["t"]))
    out["distance_m"] = dist
    ta = d.truth_attrs
    for name, res in (("filt", run.result), ("smooth", run.smoothed)):
        de, dn, dpsi = _truth_errors(res, d)
        h = np.hypot(de, dn)
        out[f"max_{name}"] = float(h.max())
        ps = res.extra["pos_sigma_m"]
        moving = res.t > d.init["static_s"] + d.imu_t[0]
        out[f"nees_pos_{name}"] = ((de / ps[:, 0]) ** 2 + (dn / ps[:, 1]) ** 2)[moving]
        hs = np.radians(res.extra["att_sigma_deg"][:, 2])
        out[f"nees_hdg_{name}"] = ((dpsi / hs) ** 2)[moving]
    r = run.result
    out["scale_err"] = float(r.ldv_scale_error[-1] - ta["ldv_scale_error"])
    out["scale_sigma"] = float(r.ldv_scale_error_sigma[-1])
    if "ldv_latency_s" in r.extra:
        true_lat = float(ta.get("ldv_latency_true_s", 0.0))
        out["lat_err"] = float(r.extra["ldv_latency_s"][-1] - true_lat)
        out["lat_sigma"] = float(r.extra["ldv_latency_s_sigma"][-1])
    return out


def _nees_summary(runs, key, dof):
    """Run-averaged NEES per epoch: share inside the 95 % bounds and the mean."""
    from scipy.stats import chi2

    m = min(len(r[key]) for r in runs)
    a = np.mean([r[key][:m] for r in runs], axis=0)
    n = len(runs)
    lo, hi = chi2.ppf(0.025, n * dof) / n, chi2.ppf(0.975, n * dof) / n
    return float(np.mean((a >= lo) & (a <= hi))), float(np.mean(a)), lo, hi


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--imu", default="residual,seed-spec")
    ap.add_argument("--rows", default="a,b,c")
    ap.add_argument("--procs", type=int, default=2)
    ap.add_argument("--duration", type=float, default=None, help="truncate drives, s")
    ap.add_argument("--filter", default="beam20")
    ap.add_argument("--seed0", type=int, default=1)
    ap.add_argument("--ldv-coloured-psd", type=float, default=None, metavar="S",
                    help="relative coloured LDV noise density the filter is told on rows b, c "
                    "(default: read off the Allan analysis of a bench record of that LDV, "
                    "janus_scale.characterise_coloured_psd; 0: white frame noise only)")
    ap.add_argument("--init-position-sigma", type=float, default=None, metavar="M",
                    help="1-sigma error of the simulated /init start position per axis, m "
                    "(default: the navigator's NavOptions.position_sigma_m, 1 m; 0: the true "
                    "start)")
    ap.add_argument("--bias-sigma-factor", type=float, default=1.5, metavar="F",
                    help="a diagnostic: initial gyro and accelerometer bias sigmas of the "
                    "filter = F x the datasheet's (default 1.5, as tuning_from_imu_spec)")
    ap.add_argument("--save", default=None, metavar="FILE.pkl",
                    help="append each run's result to this file as it finishes")
    ap.add_argument("--summarize", default=None, metavar="FILE.pkl",
                    help="only print the table of the runs saved in FILE")
    args = ap.parse_args()
    import multiprocessing as mp
    import pickle
    import sys

    if args.summarize:
        res = []
        with open(args.summarize, "rb") as fh:
            while True:
                try:
                    res.append(pickle.load(fh))
                except EOFError:
                    break
        _table(res, args, wall=float("nan"))
        return
    psd = {"a": 0.0, "b": args.ldv_coloured_psd, "c": args.ldv_coloured_psd}
    if args.ldv_coloured_psd is None:
        # the LDV as a user characterises it (ldv allan of a bench record): row a's ideal LDV
        # has white noise only, rows b and c the real vehicle's LDV
        from janus_scale import characterise_coloured_psd

        from nav.sim.drive import REAL_VEHICLE
        psd["b"] = psd["c"] = characterise_coloured_psd(
            gm_noise=REAL_VEHICLE["ldv_gm_noise"], gm_tau_s=REAL_VEHICLE["ldv_gm_tau_s"])
        print(f"coloured LDV noise (Allan, bench record): {psd['b']:.3e} s", file=sys.stderr)
    if args.init_position_sigma is None:
        from nav.options import NavOptions
        args.init_position_sigma = NavOptions().position_sigma_m
    jobs = [(imu, row, args.seed0 + k, args.duration, args.filter, psd[row],
             args.init_position_sigma, args.bias_sigma_factor)
            for imu in args.imu.split(",") for k in range(args.runs)
            for row in args.rows.split(",")]
    t0 = time.perf_counter()
    res = []
    with mp.get_context("spawn").Pool(args.procs) as pool:
        for i, r in enumerate(pool.imap_unordered(one_run, jobs, chunksize=1)):
            res.append(r)
            print(f"[{i + 1}/{len(jobs)}] {r['imu']} {r['row']} seed {r['seed']}: max "
                  f"{r['max_filt']:.2f} / {r['max_smooth']:.2f} m", file=sys.stderr, flush=True)
            if args.save:
                with open(args.save, "ab") as fh:
                    pickle.dump(r, fh)
    _table(res, args, wall=time.perf_counter() - t0)


def _table(res, args, *, wall):
    init = ", ".join(f"{x:g}" for x in sorted({r.get("init_sigma", 0.0) for r in res}))
    bf = ", ".join(f"{x:g}" for x in sorted({r.get("bias_factor", 1.5) for r in res}))
    print(f"{len(res)} runs in {wall:.0f} s on {args.procs} processes "
          f"(load {os.getloadavg()[0]:.1f}); filter {args.filter}, datasheet tuning; "
          f"start position error (1-sigma per axis) {init} m; bias sigmas {bf}x the datasheet")
    hdr = (f"{'IMU':10s} {'row':26s} {'km':>5s} | {'max filt med/95%':>17s} "
           f"{'max smooth med/95%':>19s} {'% dist (med f/s)':>17s} | "
           f"{'dK med|95% ppm':>15s} {'<20ppm':>6s} {'<2sig':>6s} | "
           f"{'lat err med|95% ms':>18s} | {'NEES pos f (in,mean)':>21s} "
           f"{'NEES hdg f':>14s} {'NEES pos s':>14s}")
    print(hdr)
    md = ["| IMU | row | runs | km | max filt. med / 95 % (m) | max smoothed med / 95 % (m) "
          "| med. % of distance filt. / sm. | final dK med. (sigma) ppm | within 20 ppm / 2 sigma "
          "| latency err. med. (ms) | NEES pos. mean (share in 95 % bounds) | NEES heading |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for imu in args.imu.split(","):
        for row in args.rows.split(","):
            rr = [r for r in res if r["imu"] == imu and r["row"] == row]
            if not rr:
                continue
            km = np.median([r["distance_m"] for r in rr]) / 1e3
            mf = np.array([r["max_filt"] for r in rr])
            ms = np.array([r["max_smooth"] for r in rr])
            dk = np.array([r["scale_err"] for r in rr]) * 1e6
            sk = np.array([r["scale_sigma"] for r in rr]) * 1e6
            le = np.array([r.get("lat_err", np.nan) for r in rr]) * 1e3
            pf = _nees_summary(rr, "nees_pos_filt", 2)
            hf = _nees_summary(rr, "nees_hdg_filt", 1)
            ps = _nees_summary(rr, "nees_pos_smooth", 2)
            pct = 100 * np.median(mf) / (km * 1e3), 100 * np.median(ms) / (km * 1e3)
            print(f"{imu:10s} {ROWS[row]:26s} {km:5.1f} | "
                  f"{np.median(mf):7.2f} / {np.percentile(mf, 95):7.2f} "
                  f"{np.median(ms):8.2f} / {np.percentile(ms, 95):7.2f} "
                  f"{pct[0]:8.4f}/{pct[1]:.4f} | "
                  f"{np.median(np.abs(dk)):6.0f} | {np.percentile(np.abs(dk), 95):6.0f} "
                  f"{np.mean(np.abs(dk) < 20):6.2f} {np.mean(np.abs(dk) < 2 * sk):6.2f} | "
                  f"{np.nanmedian(np.abs(le)):7.2f} | {np.nanpercentile(np.abs(le), 95):7.2f} | "
                  f"{pf[0]:6.2f} {pf[1]:6.2f}        {hf[0]:5.2f} {hf[1]:6.2f}  "
                  f"{ps[0]:5.2f} {ps[1]:6.2f}")
            md.append(f"| {imu} | ({row}) {ROWS[row]} | {len(rr)} | {km:.1f} | "
                      f"{np.median(mf):.2f} / {np.percentile(mf, 95):.2f} | "
                      f"{np.median(ms):.2f} / {np.percentile(ms, 95):.2f} | "
                      f"{pct[0]:.4f} / {pct[1]:.4f} | "
                      f"{np.median(np.abs(dk)):.0f} ({np.median(sk):.0f}) | "
                      f"{np.mean(np.abs(dk) < 20):.2f} / {np.mean(np.abs(dk) < 2 * sk):.2f} | "
                      f"{np.nanmedian(np.abs(le)):.2f} | "
                      f"{pf[1]:.2f} ({pf[0]:.2f}) | {hf[1]:.2f} ({hf[0]:.2f}) |")
            print(f"{'':10s}   scale sigma median {np.median(sk):.0f} ppm; NEES 95% bounds "
                  f"pos [{pf[2]:.2f}, {pf[3]:.2f}], hdg [{hf[2]:.2f}, {hf[3]:.2f}]; "
                  f"nav {np.median([r['t_nav'] for r in rr]):.1f} s/run, "
                  f"sim {np.median([r['t_sim'] for r in rr]):.1f} s/run")

    print()
    print("\n".join(md))


if __name__ == "__main__":
    main()
