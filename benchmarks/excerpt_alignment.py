"""Alignment on the real swaying-base record (tests/data/lasergyro-psins-excerpt.imu):
before (double-vector coarse + the filter's ZUPT fine alignment) and after (inertial-frame
coarse + fine, nav.inertial_align), as `ldv navigate --mode ins` runs them.

    python benchmarks/excerpt_alignment.py [--plot FIG.png]

Prints heading (the file's header says 90.6 deg), pitch and roll against the
accelerometers' level at the end epoch (`accelerometer_level_tracked`: every sample's
specific force carried to the last epoch through the gyro-tracked sway; the mean over the
last 10 s is printed too, it is off by the base's tilt within those 10 s), the part of
that difference the estimated horizontal biases explain (pitch -nabla_y / g, roll
nabla_x / g), and the estimated accelerometer biases against their prior (the `paper`
tuning: 0.75 mg, 2 sigma 1.5 mg).
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np

from nav.cli import _tuning_for
from nav.drive import Drive
from nav.imu_formats import read_psins_imu
from nav.inertial_align import (
    accelerometer_level,
    accelerometer_level_tracked,
    coarse_align_inertial,
)
from nav.navigate import NavOptions, navigate

HERE = Path(__file__).resolve().parent.parent
EXCERPT = HERE / "tests" / "data" / "lasergyro-psins-excerpt.imu"


def main(plot=None):
    log = read_psins_imu(EXCERPT)
    lat = math.radians(log.init["lat_deg"])
    init = {"lat_deg": log.init["lat_deg"], "lon_deg": log.init["lon_deg"],
            "height_m": log.init["height_m"], "static_s": 300.0}
    drive = Drive(imu_t=log.t, dtheta=log.dtheta, dvel=log.dvel, init=init)
    tuning = _tuning_for("paper")
    lv10 = np.degrees(accelerometer_level(log.dvel, 0.01, window=1000))
    lv = np.degrees(accelerometer_level_tracked(log.dtheta, log.dvel, t=log.t, lat=lat,
                                                h=init["height_m"]))
    ica = coarse_align_inertial(log.dtheta, log.dvel, t=log.t, lat=lat, h=init["height_m"])
    print(f"header heading 90.6 deg (PSINS yaw {log.attrs['psins_yaw0_deg']} deg, "
          f"counter-clockwise: heading = -yaw); accel bias prior {tuning.accel_bias_mg} mg")
    print(f"accelerometer level at the end epoch (sway tracked): pitch {lv[0]:.4f} roll "
          f"{lv[1]:.4f} deg; mean over the last 10 s: pitch {lv10[0]:.4f} roll "
          f"{lv10[1]:.4f} deg (off by {lv10[0] - lv[0]:+.4f} {lv10[1] - lv[1]:+.4f})")
    print(f"{'method':44s} {'heading':>9s} {'pitch-acc':>9s} {'roll-acc':>9s}  "
          f"accel bias x y z (mg)   [bias/g: pitch roll (deg)]")
    print(f"{'inertial-frame coarse (no biases)':44s} {ica.euler_end_deg[2]:9.4f} "
          f"{ica.euler_end_deg[0] - lv[0]:9.4f} {ica.euler_end_deg[1] - lv[1]:9.4f}")
    runs = {}
    for label, mode in (("before: double-vector + ZUPT fine", "zupt"),
                        ("after: inertial-frame coarse + fine", "inertial")):
        tick = time.perf_counter()
        run = navigate(drive, options=NavOptions(mode="ins", tuning=tuning,
                                                 fine_alignment=mode))
        sec = time.perf_counter() - tick
        runs[label] = run
        a = run.alignment
        e = np.array(a["alignment_euler_deg"])
        acc = np.asarray(run.result.accel_bias_mps2)[-1] / 9.80665e-3
        shift = np.degrees(np.array([-acc[1], acc[0]]) * 9.80665e-3 / 9.7955)
        if mode == "zupt":
            print(f"{'  (its double-vector coarse)':44s} {a['coarse_euler_deg'][2]:9.4f}")
        print(f"{label:44s} {e[2]:9.4f} {e[0] - lv[0]:9.4f} {e[1] - lv[1]:9.4f}  "
              f"{acc[0]:6.3f} {acc[1]:6.3f} {acc[2]:6.3f}   [{shift[0]:+.4f} {shift[1]:+.4f}]"
              f"   ({sec:.1f} s, load "
              f"{os.getloadavg()[0]:.1f})")
        if mode == "inertial":
            print(f"{'':44s} sigma heading {a['alignment_phi_sigma_deg'][2]:.4f}, level "
                  f"{a['alignment_phi_sigma_deg'][0]:.4f} {a['alignment_phi_sigma_deg'][1]:.4f}"
                  f" deg; sway {a['fine_alignment_sway_sigma_mps'] * 1e3:.1f} mm/s; gyro bias "
                  f"{json.dumps([round(x, 4) for x in a['fine_alignment_gyro_bias_deg_h']])}"
                  " deg/h")
    if plot:
        _plot(log, runs, plot)


def _plot(log, runs, path):
    """Attitude history of both runs over the accelerometers' 1-s level."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(log.t) // 100
    f = log.dvel[: n * 100].reshape(n, 100, 3).sum(1)
    pa = np.degrees(np.arcsin(f[:, 1] / np.linalg.norm(f, axis=1)))
    ra = np.degrees(-np.arctan2(f[:, 0], f[:, 2]))
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for label, run in runs.items():
        for k in range(3):
            ax[k].plot(run.result.t, run.result.att_deg[:, k], label=label)
    ts = np.arange(n) + 1.0
    ax[0].plot(ts, pa, "k.", ms=2, label="accelerometers (1 s means)")
    ax[1].plot(ts, ra, "k.", ms=2)
    ax[2].axhline(90.6, color="k", ls=":", label="file header 90.6 deg")
    for k, lab in enumerate(("pitch", "roll", "heading")):
        ax[k].set_ylabel(f"{lab} (deg)")
    ax[2].set_ylim(89.5, 91.5)
    ax[0].legend(fontsize=8)
    ax[2].legend(fontsize=8)
    ax[2].set_xlabel("t (s)")
    fig.suptitle("PSINS laser-gyro excerpt on a swaying base: stand-still alignment")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    print(f"written {path}")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot", default=None, metavar="FIG.png")
    main(ap.parse_args().plot)
