"""Road calibration on the ``paper`` scenario (2.5 m GNSS) and its end-to-end gain.

1. ``ldv simulate drive --scenario paper --gnss-sigma 2.5`` (the seed's 1.2 h drive, its
   IMU: 0.008 deg/h gyros, 0.5 mg accelerometers; LDV scale error 2000 ppm, mount yaw
   0.3 deg, pitch 0.2 deg, nominal 0).
2. ``ldv calibrate road`` with each method; errors against the truth and the targets
   (scale 50 ppm, mount yaw and pitch 60 arcsec), the reported 1-sigma beside.
3. ``ldv navigate`` with nominal parameters against ``--calibration CAL.json`` (the
   road calibrations), both filters (extended18 with online scale/yaw/pitch states,
   paper14 with scale/yaw only): horizontal position error against the truth (max,
   final, % of distance).  Filters that estimate the LDV parameters online gain little
   from a prior calibration; LDV dead reckoning (INS attitude + LDV speed, no filter)
   shows what the calibration itself is worth, with the true attitude (the
   calibration alone) and with the SINS/LDV attitude (what a user has).

    python benchmarks/calib_road.py [WORKDIR]
"""

import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

AS = 3600.0  # arcsec per deg


def ldv(*args):
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "nav.cli", *map(str, args)], capture_output=True,
                       text=True)
    if r.returncode:
        raise SystemExit(f"ldv {' '.join(map(str, args))} failed:\n{r.stderr}")
    return r.stdout, time.perf_counter() - t0


def nav_errors(nav_path, drive_path):
    from nav.drive import load_drive
    from nav.earth import enu_offset_m
    from nav.result import load_nav

    d = load_drive(drive_path, parts=("imu", "init", "truth"))
    r = load_nav(nav_path)
    tt = d.truth["t"]
    lla_t = np.column_stack([np.interp(r.t, tt, d.truth["lla"][:, k]) for k in range(3)])
    err = enu_offset_m(lla_t, r.lla_deg)
    h = np.hypot(err[:, 0], err[:, 1])
    vel = d.truth["vel_enu"]
    dist = float(np.sum(np.hypot(vel[:, 0], vel[:, 1])[1:] * np.diff(tt)))
    return float(h.max()), float(h[-1]), dist


def dr_errors(drive_path, nav_path, cal_path, *, truth_attitude=False):
    """LDV dead reckoning (SINS/LDV or true attitude, LDV speed), nominal or calibrated."""
    from calib.road import dead_reckon
    from ldvsig.ldv_params import load_calibration
    from nav.drive import load_drive
    from nav.earth import enu_offset_m
    from nav.result import load_nav
    from nav.road_calibration import attitude_at, tangent_frame_attitude

    d = load_drive(drive_path, parts=("imu", "ldv", "init", "truth"))
    r = load_nav(nav_path)
    tr = d.ldv_track
    t0 = float(d.imu_t[0]) + float(d.init["static_s"])
    sel = (tr.t > t0) & (tr.t < r.t[-1])
    t = tr.t[sel]
    if truth_attitude:
        from nav.rotations import euler_to_mat_nb

        att = np.radians(d.truth["att_deg"])
        att[:, 2] = np.unwrap(att[:, 2])
        a = [np.interp(t, d.truth["t"], att[:, k]) for k in range(3)]
        c = euler_to_mat_nb(a[0], a[1], a[2])
    else:
        c = attitude_at(d, r, t)
    lat = np.radians(np.interp(t, r.t, r.lla_deg[:, 0]))
    lon = np.radians(np.interp(t, r.t, r.lla_deg[:, 1]))
    lla0 = np.array([d.init["lat_deg"], d.init["lon_deg"], d.init["height_m"]])
    c_t = tangent_frame_attitude(c, lat, lon, math.radians(lla0[0]), math.radians(lla0[1]))
    e, yaw, pitch = 0.0, 0.0, 0.0
    if cal_path is not None:
        cal = load_calibration(cal_path)
        e = cal.scale_error
        yaw = math.radians(cal.mount_yaw_deg or 0.0)
        pitch = math.radians(cal.mount_pitch_deg or 0.0)
    te, pos = dead_reckon(t, tr.velocity_mps[sel] / (1 + e), c_t, mount_yaw_rad=yaw,
                          mount_pitch_rad=pitch, valid=tr.valid[sel])
    tt = d.truth["t"]
    lla_t = np.column_stack([np.interp(te, tt, d.truth["lla"][:, k]) for k in range(3)])
    truth = enu_offset_m(lla0, lla_t)
    err = pos - (truth - truth[0])
    h = np.hypot(err[:, 0], err[:, 1])
    return float(h.max()), float(h[-1]), float(abs(err[-1, 2]))


def main(work):
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    drive = work / "paper.h5"
    if not drive.exists():
        out, dt = ldv("simulate", "drive", "--scenario", "paper", "--gnss-sigma", 2.5,
                      "-o", drive)
        print(f"simulated {drive.name} in {dt:.0f} s: {out.strip().splitlines()[-1]}")
    import h5py

    with h5py.File(drive) as f:
        ta = dict(f["truth"].attrs)
    e_t = float(ta["ldv_scale_error"])
    y_t = float(ta["ldv_mount_yaw_true_deg"])
    p_t = float(ta["ldv_mount_pitch_true_deg"])
    print(f"truth: scale error {e_t * 1e6:.0f} ppm, mount yaw {y_t * AS:.0f} arcsec, "
          f"pitch {p_t * AS:.0f} arcsec (nominal 0)\n")
    print(f"{'method':9s} {'time':>6s}  {'scale err':>10s} {'sigma':>7s}  {'yaw err':>8s} "
          f"{'sigma':>6s}  {'pitch err':>9s} {'sigma':>6s}   targets 50 ppm / 60 / 60 arcsec")
    cals = {}
    for method in ("analytic", "filter", "self"):
        cal = work / f"road_{method}.json"
        _, dt = ldv("calibrate", "road", drive, "-o", cal, "--method", method,
                    "--gnss-sigma", 2.5, "--plot", work / f"figs_{method}")
        c = json.loads(cal.read_text())
        cals[method] = cal
        de = (c["scale_error"] - e_t) * 1e6
        dy = (c["mount_yaw_deg"] - y_t) * AS
        se = c["scale_error_sigma"] * 1e6
        sy = c["mount_yaw_deg_sigma"] * AS
        if c.get("mount_pitch_deg") is not None:
            dp = f"{(c['mount_pitch_deg'] - p_t) * AS:+9.1f} {c['mount_pitch_deg_sigma'] * AS:6.1f}"
            okp = abs((c["mount_pitch_deg"] - p_t) * AS) < 60
        else:
            dp, okp = f"{'n/a':>9s} {'':6s}", None
        ok = abs(de) < 50 and abs(dy) < 60 and okp is not False
        print(f"{method:9s} {dt:5.0f}s  {de:+8.1f}ppm {se:7.1f}  {dy:+7.1f}\" {sy:6.1f}  {dp}   "
              f"{'PASS' if ok else 'fail'}{'' if okp is not None else ' (pitch not estimated)'}")
    print()
    print(f"{'navigation (SINS/LDV)':44s} {'max err':>9s} {'final':>9s} {'% dist':>8s}")
    rows = [("extended18, nominal LDV parameters", ("--filter", "extended18"), None),
            ("extended18, road calibration (filter)", ("--filter", "extended18"),
             cals["filter"]),
            ("paper14, nominal LDV parameters", ("--filter", "paper14"), None),
            ("paper14, road calibration (filter)", ("--filter", "paper14"), cals["filter"]),
            ("paper14, road calibration (self, no GNSS)", ("--filter", "paper14"),
             cals["self"])]
    res = {}
    for label, opts, cal in rows:
        out = work / f"nav_{len(res)}.h5"
        args = ["navigate", drive, "-o", out, *opts]
        if cal is not None:
            args += ["--calibration", cal]
        _, dt = ldv(*args)
        mx, fin, dist = nav_errors(out, drive)
        res[label] = (mx, fin)
        print(f"{label:44s} {mx:8.2f}m {fin:8.2f}m {fin / dist * 100:7.4f}%   ({dt:.0f} s)")
    for f in ("extended18", "paper14"):
        a = res[f"{f}, nominal LDV parameters"]
        b = res[f"{f}, road calibration (filter)"]
        print(f"gain {f}: max error x{a[0] / max(b[0], 1e-9):.2f}, final x"
              f"{a[1] / max(b[1], 1e-9):.2f} (nominal / calibrated)")
    nav0 = work / "nav_0.h5"
    for which, truth_att in (("true attitude", True), ("SINS/LDV attitude", False)):
        print()
        print(f"{'LDV dead reckoning, ' + which:44s} {'max err':>9s} {'final':>9s} "
              f"{'% dist':>8s} {'height':>8s}")
        dr = {}
        for label, cal in (("nominal LDV parameters", None),
                           ("road calibration (analytic)", cals["analytic"]),
                           ("road calibration (filter)", cals["filter"]),
                           ("road calibration (self, no GNSS)", cals["self"])):
            mx, fin, up = dr_errors(drive, nav0, cal, truth_attitude=truth_att)
            dr[label] = fin
            print(f"{label:44s} {mx:8.2f}m {fin:8.2f}m {fin / dist * 100:7.4f}% {up:7.2f}m")
        print(f"gain: final error x"
              f"{dr['nominal LDV parameters'] / dr['road calibration (filter)']:.1f} "
              f"(nominal / road-calibrated, filter)")
    # the self-contained method is limited by the INS: with a navigation-grade IMU
    nav_imu = work / "paper_navigation_imu.h5"
    if not nav_imu.exists():
        ldv("simulate", "drive", "--scenario", "paper", "--gnss-sigma", 2.5, "--imu",
            "navigation", "-o", nav_imu)
    print("\nself-contained (no GNSS), pure INS reference over the first S s of driving:")
    for imu_name, path in (("paper (0.5 mg, 0.008 deg/h)", drive),
                           ("navigation (25 ug, 0.005 deg/h)", nav_imu)):
        for w in (120, 300):
            cal = work / f"self_{w}_{path.stem}.json"
            ldv("calibrate", "road", path, "-o", cal, "--method", "self", "--self-window", w,
                "--imu-spec", "paper" if path == drive else "navigation")
            c = json.loads(cal.read_text())
            print(f"  {imu_name:32s} S={w:4d}: scale err {(c['scale_error'] - e_t) * 1e6:+8.1f} "
                  f"ppm (sigma {c['scale_error_sigma'] * 1e6:6.1f}), yaw err "
                  f"{(c['mount_yaw_deg'] - y_t) * AS:+7.1f}\" (sigma "
                  f"{c['mount_yaw_deg_sigma'] * AS:5.1f})")
    print(f"\ndistance {dist / 1e3:.1f} km; files in {work}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="calib_road_"))
