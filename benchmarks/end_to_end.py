"""End to end from raw ADC: navigation error against the track-level run, wall time, memory.

Run:  python benchmarks/end_to_end.py [--duration 600] [--scenario city] [--workdir /tmp/...]

1. ``ldv simulate drive --raw`` makes a raw-ADC drive (default: the ``city`` scenario cut
   at 600 s, seed 3, the ``--raw`` defaults: 1550 nm, theta 80 deg, 10 MS/s int16 in 30 s
   capture files, -10 dB full-band SNR, 0.5 % speckle line), then ``ldv navigate`` (pure
   INS and SINS/LDV) runs on it: the SINS/LDV run processes the captures itself.
2. The LDV noise level the raw pipeline achieved is measured against the truth (frame
   velocity error^2 = (a v)^2 + b^2 fitted over the valid moving frames) and a
   track-level drive of the same trajectory and seed (identical IMU record, GNSS and
   dropouts) is simulated by DRIVESIM with ``--ldv-noise a --ldv-noise-floor b``, and
   navigated the same way (and, for scale, a twin with DRIVESIM's default LDV noise,
   0.1 % of speed (+) 2 mm/s).  One run each is one noise draw: ``--twins`` further
   track-level twins (same valid frames, fresh noise draws at the measured level,
   navigated in-process with ``ldv navigate``'s defaults) give the spread the raw
   run is compared with.
3. ``ldv demo`` is timed.

Every command runs as its own process; wall time and peak resident memory are that
process's (``os.wait4``).  Ratios are against the real time of the drive.  Large files
go to ``--workdir`` (default /tmp/ldv_e2e_bench), removed at the end unless ``--keep``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def timed(cmd, *, quiet=True):
    """Run ``cmd``; return (wall s, peak RSS MiB, stdout)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL if quiet
                         else None, text=True)
    out = p.stdout.read()
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"command failed ({p.returncode}): {' '.join(map(str, cmd))}\n{out}")
    return wall, ru.ru_maxrss / 1024.0, out


def ldv(*args):
    return [sys.executable, "-c", "from nav.cli import main; main()", *map(str, args)]


def frame_truth_speed(track, drive):
    from nav.sim.drive import ldv_speed_profile, trajectory_of

    traj = trajectory_of(drive)
    x, w = np.polynomial.legendre.leggauss(8)
    dt = 1.0 / track.rate_hz
    nodes = (track.t - 0.5 * dt)[:, None] + 0.5 * dt * (1.0 + x[None, :])
    e = float(drive.truth_attrs["ldv_scale_error"])
    return ldv_speed_profile(traj, nodes, scale_error=e) @ (0.5 * w)


def noise_fit(track, v_true):
    """(a, b): frame error^2 = (a v)^2 + b^2 by least squares over valid moving frames."""
    ok = track.valid & (v_true > 1.0)
    err2 = (track.velocity_mps[ok] - v_true[ok]) ** 2
    v2 = v_true[ok] ** 2
    coef, *_ = np.linalg.lstsq(np.stack([v2, np.ones_like(v2)], -1), err2, rcond=None)
    a2, b2 = max(coef[0], 1e-12), max(coef[1], 0.0)
    rel = np.sqrt(np.mean(err2 / v2))
    return float(np.sqrt(a2)), float(np.sqrt(b2)), float(rel), int(ok.sum())


def errors(nav_path, drive_path):
    from nav.report import load_reference, nav_errors
    from nav.result import load_nav

    e = nav_errors(load_nav(nav_path), load_reference(drive_path)).horizontal_m
    return {"max": float(e.max()), "final": float(e[-1]), "rms": float(np.sqrt(np.mean(e ** 2)))}


def noise_twins(drive_full, drive, *, v_true_of, a_rel, b_floor, n, seed):
    """Navigation errors of ``n`` track-level twins: the drive's track (same valid frames,
    i.e. the same dropouts and stand-stills) with fresh draws of DRIVESIM's noise model
    ``sigma = sqrt((a v)^2 + b^2)`` around the frame-mean truth; ``ldv navigate``'s
    default options."""
    import dataclasses

    from nav.navigate import NavOptions, navigate, tuning_from_imu_spec
    from nav.raw_ldv import with_track
    from nav.report import load_reference, nav_errors
    from nav.sim.imu import imu_preset

    ref = load_reference(drive.path)
    opts = NavOptions(mode="ins+ldv", tuning=tuning_from_imu_spec(imu_preset("paper")))
    tr0 = drive.ldv_track
    v_true = v_true_of(tr0)
    sigma = np.sqrt((a_rel * v_true) ** 2 + b_floor ** 2)
    out = []
    for k in range(n):
        rng = np.random.default_rng([seed, 7, k])
        v = np.where(tr0.valid, v_true + sigma * rng.standard_normal(len(v_true)), np.nan)
        tr = dataclasses.replace(tr0, velocity_mps=v,
                                 velocity_sigma_mps=np.where(tr0.valid, sigma, np.nan))
        e = nav_errors(navigate(with_track(drive, tr), options=opts).result, ref).horizontal_m
        out.append({"max": float(e.max()), "final": float(e[-1]),
                    "rms": float(np.sqrt(np.mean(e ** 2)))})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="city")
    ap.add_argument("--duration", type=float, default=600.0, help="drive length, s")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--raw", default="auto", help="sample rate for --raw (default auto)")
    ap.add_argument("--workdir", default="/tmp/ldv_e2e_bench")
    ap.add_argument("--twins", type=int, default=8, help="track-level noise twins (default 8)")
    ap.add_argument("--skip-demo", action="store_true")
    ap.add_argument("--keep", action="store_true", help="keep the work folder")
    a = ap.parse_args()

    from ldvsig.track import load_track
    from nav.drive import load_drive
    from nav.sim.raw import capture_folder

    work = Path(a.workdir)
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    raw, trk = work / "raw.h5", work / "track_drive.h5"
    common = ["--scenario", a.scenario, "--duration", a.duration, "--seed", a.seed]
    rows = []

    raw_opt = ["--raw"] if a.raw == "auto" else ["--raw", a.raw]
    w, m, _ = timed(ldv("simulate", "drive", *common, *raw_opt, "-o", raw))
    rows.append(("simulate drive --raw", w, m))
    d_raw = load_drive(raw, parts="all")
    dur = float(d_raw.imu_t[-1])
    caps = d_raw.ldv_captures
    size = sum(Path(c.path).stat().st_size for c in caps) / 2 ** 30
    fs = caps[0].sample_rate_hz
    w, m, _ = timed(ldv("navigate", raw, "--mode", "ins+ldv", "-o", work / "nav_raw.h5"))
    rows.append(("navigate ins+ldv (raw: process + filter)", w, m))
    w, m, _ = timed(ldv("navigate", raw, "--mode", "ins", "-o", work / "nav_raw_ins.h5"))
    rows.append(("navigate ins (raw drive)", w, m))
    w, m, _ = timed(ldv("process", raw, *_speed_range(caps), "-o", work / "track.h5"))
    rows.append(("ldv process alone (captures -> track)", w, m))

    # the noise level the raw pipeline achieved, then the track-level twin
    track = load_track(work / "track.h5")      # what ldv navigate used (tests: identical)
    v_true = frame_truth_speed(track, d_raw)
    a_rel, b_floor, rel_rms, n_ok = noise_fit(track, v_true)
    moving = v_true > 1.0
    w, m, _ = timed(ldv("simulate", "drive", *common, "--ldv-noise", f"{a_rel:.6g}",
                        "--ldv-noise-floor", f"{b_floor:.6g}", "-o", trk))
    rows.append(("simulate drive (track level)", w, m))
    w, m, _ = timed(ldv("navigate", trk, "--mode", "ins+ldv", "-o", work / "nav_trk.h5"))
    rows.append(("navigate ins+ldv (track level)", w, m))
    timed(ldv("navigate", trk, "--mode", "ins", "-o", work / "nav_trk_ins.h5"))
    trk0 = work / "track_drive_default_noise.h5"       # DRIVESIM's default LDV noise
    timed(ldv("simulate", "drive", *common, "-o", trk0))
    timed(ldv("navigate", trk0, "--mode", "ins+ldv", "-o", work / "nav_trk0.h5"))
    d_trk = load_drive(trk, parts="all")
    same_imu = np.array_equal(d_trk.dvel, d_raw.dvel) and np.array_equal(d_trk.dtheta,
                                                                          d_raw.dtheta)

    twins = noise_twins(d_trk, load_drive(trk), v_true_of=lambda tr: frame_truth_speed(tr, d_trk),
                        a_rel=a_rel, b_floor=b_floor, n=a.twins, seed=a.seed)

    demo = None
    if not a.skip_demo:
        w, m, out = timed(ldv("demo", "-o", work / "demo"))
        demo_drive = load_drive(work / "demo" / "drive.h5")
        demo = (w, m, float(demo_drive.imu_t[-1]))

    e_raw = errors(work / "nav_raw.h5", raw)
    e_trk = errors(work / "nav_trk.h5", trk)
    e_raw_ins = errors(work / "nav_raw_ins.h5", raw)
    e_trk_ins = errors(work / "nav_trk_ins.h5", trk)
    e_trk0 = errors(work / "nav_trk0.h5", trk0)

    print(f"\n== raw-ADC drive: {a.scenario} {dur:.0f} s, seed {a.seed}; {len(caps)} captures at "
          f"{fs / 1e6:g} MS/s, theta {caps[0].beam_angle_deg:g} deg, "
          f"{caps[0].wavelength_m * 1e9:.0f} nm, {size:.2f} GiB on disk")
    print(f"raw pipeline track: {int(track.valid[moving].sum())}/{int(moving.sum())} moving "
          f"frames valid ({100 * track.valid[moving].mean():.2f} %), velocity error "
          f"{100 * rel_rms:.4f} % rms of speed; fit: {100 * a_rel:.4f} % of speed (+) "
          f"{1000 * b_floor:.3f} mm/s floor (DRIVESIM default 0.1 % (+) 2 mm/s)")
    print(f"track-level twin: same IMU record {same_imu}, --ldv-noise {a_rel:.6g} "
          f"--ldv-noise-floor {b_floor:.6g}")
    print("\nhorizontal error vs truth     max m     final m     rms m")
    for name, e in (("SINS/LDV raw ADC", e_raw), ("SINS/LDV track level", e_trk),
                    ("SINS/LDV track, 0.1 % noise", e_trk0),
                    ("pure INS raw drive", e_raw_ins), ("pure INS track drive", e_trk_ins)):
        print(f"  {name:26s} {e['max']:8.3f}   {e['final']:8.3f}   {e['rms']:8.3f}")
    for k in ("max", "final", "rms"):
        r = e_raw[k] / e_trk[k]
        verdict = "within" if abs(r - 1) <= 0.10 else "OUTSIDE"
        print(f"  raw / track-level {k:5s}: {r:.3f}  ({verdict} 10 %)")
    print(f"\n{len(twins)} track-level twins with the same dropouts, new LDV noise draws "
          f"(same noise level): mean +- std [min, max]")
    for k in ("max", "final", "rms"):
        v = np.array([t[k] for t in twins])
        r = e_raw[k] / v.mean()
        inside = v.min() <= e_raw[k] <= v.max()
        print(f"  {k:5s} {v.mean():7.3f} +- {v.std(ddof=1):6.3f} [{v.min():.3f}, {v.max():.3f}] m;"
              f" raw / mean {r:.3f} ({'within' if abs(r - 1) <= 0.10 else 'OUTSIDE'} 10 %), "
              f"raw {'inside' if inside else 'outside'} the twins' range")
    print(f"\n{'command':44s} {'wall s':>8s} {'x real time':>12s} {'peak MiB':>9s}")
    for name, w, m in rows:
        print(f"  {name:42s} {w:8.1f} {w / dur:12.3f} {m:9.0f}")
    raw_total = rows[0][1] + rows[1][1]
    print(f"  {'raw drive: simulate + navigate ins+ldv':42s} {raw_total:8.1f} "
          f"{raw_total / dur:12.3f} {max(rows[0][2], rows[1][2]):9.0f}")
    n_samples = sum(c.n_samples for c in caps)
    print(f"  throughput: simulate {n_samples / rows[0][1] / 1e6:.1f} MS/s, process "
          f"{n_samples / rows[3][1] / 1e6:.1f} MS/s (real time: {fs / 1e6:g} MS/s)")
    if demo is not None:
        w, m, ddur = demo
        print(f"  {'ldv demo (' + str(int(ddur)) + ' s drive, whole job)':42s} {w:8.1f} "
              f"{w / ddur:12.3f} {m:9.0f}")
    if not a.keep:
        shutil.rmtree(work)
        shutil.rmtree(capture_folder(raw), ignore_errors=True)


def _speed_range(caps):
    from nav.raw_ldv import process_config_for

    cfg = process_config_for(caps)
    return ["--max-speed", f"{cfg.max_speed_mps:g}"]


if __name__ == "__main__":
    main()
