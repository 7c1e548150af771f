"""The seed paper's experiment (Ying et al. 2017, Chinese J. Lasers 44(12) 1204003), end to end
through the CLI, with its figures and a table beside the paper's numbers.

    python benchmarks/paper_experiment.py [-o /tmp/paper-experiment] [--quick]

1. ``ldv simulate drive --scenario paper`` twice: the seed's sensor spec as constant errors
   (``paper-constant``: 0.008 deg/h, 0.5 mg) and the residual biases the paper's 6 m implies
   (``paper-residual``: 0.001 deg/h, 0.05 mg).
2. ``ldv navigate --mode ins`` (pure INS) and ``ldv navigate --mode ins+ldv --smooth``
   (SINS/LDV, 18-state filter, RTS smoother), the filter tuned for each IMU's datasheet
   (``--imu-spec``); on the residual drive also with the generic ``paper`` tuning.
3. Figures in the paper's numbering: Fig. 8 scale error convergence, Fig. 9 mount angle
   convergence, Fig. 11 pure-INS error, Fig. 12 velocity-aided errors east, north and total;
   a markdown table (``table.md``) with pure INS, SINS/LDV, smoothed and the paper's figures
   (2100 m, 6 m, dK converged in ~30 min, mount in ~1 h, -5.27 arcsec) side by side, and the
   theoretical floor of a one-direction drive (heading error left by alignment times the
   distance travelled, ``nav.align.predicted_alignment_errors`` for the drive's true biases).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ARCSEC = np.pi / 180 / 3600
PAPER = {"ins_m": 2100.0, "ldv_m": 6.0, "dk_conv_min": 30.0, "mount_conv_min": 60.0,
         "mount_arcsec": -5.27}


def _ldv(*args):
    cmd = [sys.executable, "-m", "nav.cli", *map(str, args)]
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{r.stderr}")
    print(f"$ ldv {' '.join(map(str, args))}   ({time.perf_counter() - t:.1f} s)")
    for line in r.stdout.strip().splitlines():
        print("    " + line)
    return r.stdout


def _converged_after(t, err, tol):
    """First time after which |err| stays below tol (NaN if never)."""
    bad = np.flatnonzero(~(np.abs(err) < tol))
    if len(bad) == 0:
        return float(t[0])
    if bad[-1] == len(t) - 1:
        return float("nan")
    return float(t[bad[-1] + 1])


def _load(path, group="nav"):
    from nav.result import load_nav

    return load_nav(path, group=group)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="/tmp/paper-experiment")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from nav.align import predicted_alignment_errors
    from nav.drive import load_drive
    from nav.report import load_reference, nav_errors, plot_horizontal_error

    rows = {}
    for preset in ("paper-constant", "paper-residual"):
        drive = out / f"{preset}.h5"
        _ldv("simulate", "drive", "--scenario", "paper", "--imu", preset, "--seed", args.seed,
             "-o", drive)
        ref = load_reference(drive)
        d = load_drive(drive, parts="all")
        runs = {"ins": out / f"{preset}-ins.h5", "ldv": out / f"{preset}-ldv.h5"}
        # the older 18-state filter (this table is on the earlier simulator's drive, in which
        # the vehicle moves along the LDV axis); the beam filter: nav_monte_carlo.py
        x18 = ("--filter", "extended18")
        _ldv("navigate", drive, "--mode", "ins", *x18, "--imu-spec", preset, "-o", runs["ins"])
        _ldv("navigate", drive, "--mode", "ins+ldv", "--smooth", *x18, "--imu-spec", preset,
             "-o", runs["ldv"])
        runs["ldv14"] = out / f"{preset}-ldv-paper14.h5"
        _ldv("navigate", drive, "--mode", "ins+ldv", "--smooth", "--filter", "paper14",
             "--imu-spec", preset, "-o", runs["ldv14"])
        runs["ldv_disp"] = out / f"{preset}-ldv-displacement.h5"
        _ldv("navigate", drive, "--mode", "ins+ldv", "--ldv-update", "displacement", *x18,
             "--imu-spec", preset, "-o", runs["ldv_disp"])
        if preset == "paper-residual":
            runs["ldv_generic"] = out / f"{preset}-ldv-generic-tuning.h5"
            _ldv("navigate", drive, "--mode", "ins+ldv", "--smooth", *x18, "--imu-spec",
                 "paper", "-o", runs["ldv_generic"])
        ins = _load(runs["ins"])
        filt = _load(runs["ldv"], "nav_filtered")
        smo = _load(runs["ldv"], "nav")
        e_ins, e_f, e_s = (nav_errors(x, ref) for x in (ins, filt, smo))
        moving = d.truth["t"] >= d.init["static_s"]
        lla = d.truth["lla"][moving]
        from nav.earth import enu_offset_m

        step = enu_offset_m(lla[:-1], lla[1:])
        dist = float(np.sum(np.hypot(step[:, 0], step[:, 1])))
        ta = d.truth_attrs
        c0 = np.asarray(d.truth["att_deg"][int(d.init["static_s"] * 10)])
        from nav.rotations import euler_to_mat_nb

        th = predicted_alignment_errors(np.asarray(ta["gyro_bias_radps"]),
                                        np.asarray(ta["accel_bias_mps2"]),
                                        np.radians(d.init["lat_deg"]),
                                        mat_nb=euler_to_mat_nb(*np.radians(c0)))
        floor = abs(float(th.heading)) * dist
        t = filt.t
        dk = filt.ldv_scale_error - ta["ldv_scale_error"]
        dy = filt.ldv_mount_yaw_rad - ta["ldv_mount_yaw_rad"]
        t_move = d.init["static_s"]
        row = {
            "distance_km": dist / 1e3,
            "ins_max_m": float(e_ins.horizontal_m.max()),
            "ins_final_m": float(e_ins.horizontal_m[-1]),
            "ldv_max_m": float(e_f.horizontal_m.max()),
            "ldv_final_m": float(e_f.horizontal_m[-1]),
            "smooth_max_m": float(e_s.horizontal_m.max()),
            "floor_m": floor,
            "theory_heading_arcsec": float(th.heading) / ARCSEC,
            "dk_conv_100ppm_min": (_converged_after(t, dk, 100e-6) - t_move) / 60,
            "dk_final_ppm": float(dk[-1] * 1e6),
            "mount_conv_20as_min": (_converged_after(t, dy, 20 * ARCSEC) - t_move) / 60,
            "mount_final_arcsec": float(dy[-1] / ARCSEC),
            "mount_estimate_arcsec": float(filt.ldv_mount_yaw_rad[-1] / ARCSEC),
            "filter_seconds": float(filt.attrs.get("filter_seconds", float("nan"))),
        }
        e14 = nav_errors(_load(runs["ldv14"], "nav_filtered"), ref)
        e14s = nav_errors(_load(runs["ldv14"], "nav"), ref)
        row["ldv14_max_m"] = float(e14.horizontal_m.max())
        row["smooth14_max_m"] = float(e14s.horizontal_m.max())
        dsp = _load(runs["ldv_disp"])
        row["disp_max_m"] = float(nav_errors(dsp, ref).horizontal_m.max())
        row["disp_dk_final_ppm"] = float((dsp.ldv_scale_error[-1] - ta["ldv_scale_error"]) * 1e6)
        row["disp_mount_final_arcsec"] = float((dsp.ldv_mount_yaw_rad[-1]
                                                - ta["ldv_mount_yaw_rad"]) / ARCSEC)
        row["disp_dk_conv_100ppm_min"] = (_converged_after(
            dsp.t, dsp.ldv_scale_error - ta["ldv_scale_error"], 100e-6) - t_move) / 60
        i4300 = int(np.argmin(np.abs(e_ins.t - (t_move + 4300.0))))
        row["ins_4300_m"] = float(e_ins.horizontal_m[i4300])
        if "ldv_generic" in runs:
            g = nav_errors(_load(runs["ldv_generic"], "nav_filtered"), ref)
            gs = nav_errors(_load(runs["ldv_generic"], "nav"), ref)
            row["ldv_generic_max_m"] = float(g.horizontal_m.max())
            row["smooth_generic_max_m"] = float(gs.horizontal_m.max())
        rows[preset] = row
        # --- figures (the paper's numbering) ---------------------------------------------
        tm = (t - t[0]) / 60
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        ax[0].plot(tm, filt.ldv_scale_error * 1e6, label="estimate")
        ax[0].fill_between(tm, (filt.ldv_scale_error - filt.ldv_scale_error_sigma) * 1e6,
                           (filt.ldv_scale_error + filt.ldv_scale_error_sigma) * 1e6, alpha=0.3)
        ax[0].axhline(ta["ldv_scale_error"] * 1e6, color="k", ls="--", label="true")
        ax[0].set_ylabel("LDV scale error (ppm)")
        ax[0].legend()
        ax[1].semilogy(tm, np.abs(dk) * 1e6, label="|error|")
        ax[1].semilogy(tm, filt.ldv_scale_error_sigma * 1e6, label="1 sigma")
        ax[1].axhline(100, color="r", ls=":", label="100 ppm")
        ax[1].set_ylabel("ppm")
        ax[1].set_xlabel("time (min)")
        ax[1].legend()
        ax[0].set_title(f"Fig. 8: dynamic calibration of the LDV scale error ({preset})")
        fig.savefig(out / f"fig08_scale_error_{preset}.png", dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        ax[0].plot(tm, filt.ldv_mount_yaw_rad / ARCSEC, label="estimate")
        ax[0].axhline(ta["ldv_mount_yaw_rad"] / ARCSEC, color="k", ls="--", label="true")
        ax[0].set_ylabel("mount yaw (arcsec)")
        ax[0].legend()
        ax[1].plot(tm, dy / ARCSEC, label="error")
        ax[1].fill_between(tm, -filt.ldv_mount_yaw_rad_sigma / ARCSEC,
                           filt.ldv_mount_yaw_rad_sigma / ARCSEC, alpha=0.3, label="1 sigma")
        ax[1].set_ylim(-60, 60)
        ax[1].set_ylabel("error (arcsec)")
        ax[1].set_xlabel("time (min)")
        ax[1].legend()
        ax[0].set_title(f"Fig. 9: dynamic calibration of the LDV mount angle ({preset})")
        fig.savefig(out / f"fig09_mount_yaw_{preset}.png", dpi=110)
        plt.close(fig)
        fig = plot_horizontal_error([e_ins], labels=["pure INS"])
        fig.axes[0].set_title(f"Fig. 11: navigation error of pure INS ({preset})")
        fig.savefig(out / f"fig11_ins_error_{preset}.png", dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
        for e, lab in ((e_f, "SINS/LDV filter"), (e_s, "RTS smoothed")):
            te = (e.t - t[0]) / 60
            ax[0].plot(te, e.enu_m[:, 0], label=lab)
            ax[1].plot(te, e.enu_m[:, 1], label=lab)
            ax[2].plot(te, e.horizontal_m, label=lab)
        for a_, lab in zip(ax, ("(a) east (m)", "(b) north (m)", "(c) horizontal (m)"),
                           strict=True):
            a_.set_ylabel(lab)
            a_.grid(True, alpha=0.3)
        ax[2].axhline(floor, color="r", ls=":", label=f"theory floor {floor:.1f} m")
        ax[2].legend()
        ax[2].set_xlabel("time (min)")
        ax[0].set_title(f"Fig. 12: navigation error with LDV velocity aiding ({preset})")
        fig.savefig(out / f"fig12_ldv_error_{preset}.png", dpi=110)
        plt.close(fig)

    (out / "results.json").write_text(json.dumps(rows, indent=2))
    c, r = rows["paper-constant"], rows["paper-residual"]
    lines = [
        "# The seed paper's experiment, reproduced",
        "",
        "| quantity | paper (Ying et al. 2017) | seed spec as constant errors | "
        "residual biases 0.001 deg/h, 0.05 mg |",
        "|---|---|---|---|",
        f"| distance driven (km) | ~64 | {c['distance_km']:.1f} | {r['distance_km']:.1f} |",
        f"| pure INS, max horizontal error (m) | {PAPER['ins_m']:.0f} | {c['ins_max_m']:.0f} | "
        f"{r['ins_max_m']:.0f} |",
        f"| pure INS, error 4300 s after the start of motion (m) | 2100 | "
        f"{c['ins_4300_m']:.0f} | {r['ins_4300_m']:.0f} |",
        f"| SINS/LDV paper's 14 states: filter / smoothed max (m) | {PAPER['ldv_m']:.0f} | "
        f"{c['ldv14_max_m']:.1f} / {c['smooth14_max_m']:.1f} | "
        f"{r['ldv14_max_m']:.2f} / {r['smooth14_max_m']:.2f} |",
        f"| SINS/LDV displacement updates (18 states): max (m), final dK (ppm), mount (arcsec) "
        f"| - | {c['disp_max_m']:.1f}, {c['disp_dk_final_ppm']:.1f}, "
        f"{c['disp_mount_final_arcsec']:.2f} | {r['disp_max_m']:.2f}, "
        f"{r['disp_dk_final_ppm']:.1f}, {r['disp_mount_final_arcsec']:.2f} |",
        f"| SINS/LDV 18 states (+ vertical channel, mount pitch): filter, max (m) | "
        f"{PAPER['ldv_m']:.0f} | {c['ldv_max_m']:.1f} | {r['ldv_max_m']:.2f} |",
        f"| SINS/LDV 18 states RTS-smoothed, max (m) | - | {c['smooth_max_m']:.1f} | "
        f"{r['smooth_max_m']:.2f} |",
        f"| floor if the alignment heading error stayed: heading error x distance (m) | - | "
        f"{c['floor_m']:.1f} | "
        f"{r['floor_m']:.1f} |",
        f"| alignment heading error in theory (arcsec) | - | {c['theory_heading_arcsec']:.1f} | "
        f"{r['theory_heading_arcsec']:.1f} |",
        f"| scale error within 100 ppm after (min of driving) | ~{PAPER['dk_conv_min']:.0f} | "
        f"{c['dk_conv_100ppm_min']:.1f} | {r['dk_conv_100ppm_min']:.1f} |",
        f"| final scale error error (ppm) | - | {c['dk_final_ppm']:.1f} | "
        f"{r['dk_final_ppm']:.1f} |",
        f"| mount yaw within 20 arcsec after (min) | ~{PAPER['mount_conv_min']:.0f} | "
        f"{c['mount_conv_20as_min']:.1f} | {r['mount_conv_20as_min']:.1f} |",
        f"| final mount yaw error (arcsec) | - | {c['mount_final_arcsec']:.2f} | "
        f"{r['mount_final_arcsec']:.2f} |",
        f"| mount yaw estimate (arcsec) | {PAPER['mount_arcsec']} | "
        f"{c['mount_estimate_arcsec']:.1f} | {r['mount_estimate_arcsec']:.1f} |",
    ]
    if "ldv_generic_max_m" in r:
        lines.append(f"| residual drive, filter tuned for the seed spec (0.008 deg/h): filter / "
                     f"smoothed max (m) | - | - | {r['ldv_generic_max_m']:.2f} / "
                     f"{r['smooth_generic_max_m']:.2f} |")
    lines += ["", "The filter beats the alignment floor because velocity-aided "
              "gyrocompassing continues on the move and the turns of the drive separate the "
              "horizontal gyro drifts from the heading error.", "",
              "Figures: fig08 (scale error), fig09 (mount), fig11 (pure INS), fig12 "
              "(SINS/LDV east, north, total) per drive.", ""]
    (out / "table.md").write_text("\n".join(lines))
    print("\n".join(lines))
    print(f"written to {out}")


if __name__ == "__main__":
    main()
