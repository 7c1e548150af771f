"""Live path: sustained rate, dropped samples/frames, latency, CPU; the live SINS/LDV filter.

Part 1 (LDV).  ``ldv simulate capture --stream`` paces int16 samples at real time
(a 2 s simulated loop, fixed seed, speed ramp 12 -> 28 m/s with a dropout, repeated)
into a pipe; ``ldv live -i - -o TRACK.h5 --jsonl`` reads it.  Measured:

- samples sent vs analysed, frames expected vs written, frames marked gap/partial;
- latency from the moment a frame's last sample was due at the source (the
  stream header's ``wall_time_s`` + its index / fs) to its row flushed to the SWMR
  file (``/live/written_wall_s``) and to its JSON line read by this script;
  median, p99 and max, over all frames and after the first ``--warmup`` seconds
  (start-up: imports, FFTW planning while the first samples queue);
- CPU seconds of the ``ldv live`` process (``/proc/PID/stat``) per second of stream,
  as a share of the 2 cores; and of the source, beside it.

``--find-max`` then streams at rising rates for ``--max-seconds`` each and reports
the highest one with no loss and a p99 latency (after warm-up) under 5 frames.

Part 2 (navigation).  A simulated drive (``short``: 60 s stand-still, then driving;
200 Hz IMU, 50 Hz LDV track) is fed to :class:`nav.live.LiveNavigator` in real time
(IMU records and LDV frames released at their time stamps, ``--nav-seconds`` of
driving after the alignment); per LDV frame, the time from its release to its
solution row flushed to a SWMR file is the filter latency.  The live filter's final
horizontal error is printed next to the batch forward filter's (``ldv navigate``)
on the same drive.

The machine is shared: ``os.getloadavg()`` is printed with every figure.

Usage: ``python benchmarks/live_latency.py [--seconds 60] [--rate 20e6] [--find-max]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import h5py
import numpy as np

LDV = [sys.executable, "-c", "import nav.cli; nav.cli.main()"]
TICK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            parts = f.read().rsplit(")", 1)[1].split()
        return (int(parts[11]) + int(parts[12])) / TICK
    except (OSError, IndexError):
        return None


def stream_run(fs, seconds, workdir, *, warmup_s=2.0, seed=1, batch=1):
    """One paced run; returns a dict of figures."""
    out = Path(workdir) / f"track_{int(fs)}.h5"
    if out.exists():
        out.unlink()
    # the speed ramp 12 -> 28 m/s, scaled down where the rate cannot hold 28 m/s (1550 nm,
    # 80 deg: the line's upper edge below Nyquist)
    v_alias = fs / 2 / 1.015 * 1.55e-6 / (2 * np.cos(np.radians(80.0)))
    v_hi = min(28.0, 0.9 * v_alias)
    src = subprocess.Popen(LDV + ["simulate", "capture", "--stream", "-o", "-",
                                  "--sample-rate", str(fs), "--loop", "2",
                                  "--duration", str(seconds), "--speed-profile",
                                  f"ramp:{v_hi * 12 / 28:.3f}:{v_hi:.3f}",
                                  "--dropout", "1.2:1.3", "--seed", str(seed),
                                  "--realtime", "1"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    live = subprocess.Popen(LDV + ["live", "-i", "-", "-o", str(out), "--jsonl", "--batch",
                                   str(batch)],
                            stdin=src.stdout, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    src.stdout.close()
    arrivals = {}

    def read_lines():
        for line in live.stdout:
            now = time.time()
            d = json.loads(line)
            # the frame's first line, as for the row on disk (its first flush): a frame whose
            # validity M-of-N confirmation revises later is printed again with "revised"
            arrivals.setdefault(d["frame"], now)

    th = threading.Thread(target=read_lines, daemon=True)
    th.start()
    cpu_live = cpu_src = 0.0
    load = []
    while live.poll() is None:
        c = _cpu_s(live.pid)
        cpu_live = c if c is not None else cpu_live
        c = _cpu_s(src.pid)
        cpu_src = c if c is not None else cpu_src
        load.append(os.getloadavg()[0])
        time.sleep(0.5)
    src.wait()
    th.join(timeout=5)
    err_live = live.stderr.read().decode()
    err_src = src.stderr.read().decode()
    if not out.exists():
        raise RuntimeError(f"ldv live wrote no track: {err_live.strip()[-300:]} | source: "
                           f"{err_src.strip()[-300:]}")
    with h5py.File(out, "r") as f:
        status = f["live/status"][()]
        due = f["live/due_wall_s"][()]
        written = f["live/written_wall_s"][()]
        valid = f["track/valid"][()]
        frame_len = int(f["track"].attrs["frame_len"])
    n_exp = int(round(seconds * fs)) // frame_len
    lat_disk = written - due
    frames = np.arange(len(due))
    lat_out = np.array([arrivals.get(k, np.nan) for k in frames]) - due
    steady = due - due[0] >= warmup_s
    sent = int(err_src.split(" samples sent")[0].rsplit("\n", 1)[-1].split()[-1]) \
        if " samples sent" in err_src else -1
    analysed = int(err_live.split(" samples")[0].rsplit(", ", 1)[-1]) if " samples" in \
        err_live else -1

    def stats(x):
        x = x[np.isfinite(x)]
        return (1e3 * np.median(x), 1e3 * np.percentile(x, 99), 1e3 * x.max()) if len(x) \
            else (np.nan,) * 3

    return {"fs": fs, "seconds": seconds, "batch": batch, "frames": len(due),
            "frames_expected": n_exp,
            "gap_or_partial": int(np.sum((status == 2) | (status == 3))),
            "valid_share": float(valid.mean()), "samples_sent": sent,
            "samples_analysed": analysed, "lat_disk_all": stats(lat_disk),
            "lat_disk_steady": stats(lat_disk[steady]), "lat_out_all": stats(lat_out),
            "lat_out_steady": stats(lat_out[steady]),
            "lines": len(arrivals), "cpu_live_share": cpu_live / seconds / 2.0,
            "cpu_src_share": cpu_src / seconds / 2.0, "load_mean": float(np.mean(load)),
            "load_max": float(np.max(load)), "stderr": err_live.strip().splitlines()[-3:]}


def print_run(r):
    print(f"  {r['fs'] / 1e6:g} MS/s int16, {r['seconds']:g} s, --batch {r['batch']}: "
          f"{r['frames']} frames of "
          f"{r['frames_expected']} expected, {r['lines']} JSON lines, gap/partial "
          f"{r['gap_or_partial']}, valid {100 * r['valid_share']:.1f} %; samples sent "
          f"{r['samples_sent']}, analysed {r['samples_analysed']}")
    for key, name in (("lat_disk", "row on disk"), ("lat_out", "line on stdout")):
        a, s = r[f"{key}_all"], r[f"{key}_steady"]
        print(f"    latency to {name:14s} median {s[0]:6.1f} ms, p99 {s[1]:6.1f} ms, max "
              f"{s[2]:7.1f} ms after warm-up | all frames: median {a[0]:.1f}, p99 {a[1]:.1f}, "
              f"max {a[2]:.1f} ms")
    print(f"    CPU: ldv live {100 * r['cpu_live_share']:.1f} % of 2 cores, the source "
          f"{100 * r['cpu_src_share']:.1f} %; load average during the run "
          f"{r['load_mean']:.2f} (max {r['load_max']:.2f})")


def nav_run(seconds, workdir):
    """Real-time paced live navigation on the 'short' drive; returns figures."""
    from nav.drive import load_drive
    from nav.earth import radii
    from nav.live import LiveNavigator, LiveNavWriter
    from nav.navigate import navigate

    drive = Path(workdir) / "short.h5"
    if not drive.exists():
        subprocess.run(LDV + ["simulate", "drive", "--scenario", "short", "-o", str(drive),
                              "--seed", "2"], check=True, capture_output=True)
    with h5py.File(drive) as f:
        imu_t, dth, dv = f["imu/t"][()], f["imu/dtheta"][()], f["imu/dvel"][()]
        lt, lv, lval = f["ldv/t"][()], f["ldv/velocity_mps"][()], f["ldv/valid"][()]
        ls = f["ldv/velocity_sigma_mps"][()] if "velocity_sigma_mps" in f["ldv"] else \
            np.full(len(lt), np.nan)
        init = {k: float(v) for k, v in f["init"].attrs.items()}
        tt, tl = f["truth/t"][()], f["truth/lla"][()]
    nav = LiveNavigator(lat_deg=init["lat_deg"], lon_deg=init["lon_deg"],
                        height_m=init["height_m"], static_s=init["static_s"])
    out = Path(workdir) / "nav_live.h5"
    if out.exists():
        out.unlink()
    w = LiveNavWriter(out)
    t_align = imu_t[0] + init["static_s"]
    # the stand-still is fed at once (alignment), the drive then in real time
    j = int(np.searchsorted(imu_t, t_align, side="right"))
    w.append(nav.add_imu(imu_t[:j], dth[:j], dv[:j]))
    k0 = int(np.searchsorted(lt, t_align, side="right"))
    t_stop = min(lt[-1], t_align + seconds)
    wall0 = time.time() - (lt[k0] - 0.0005) + 0.2
    lat, rows = [], []
    load = []
    for k in range(k0, len(lt)):
        if lt[k] > t_stop:
            break
        b = int(np.searchsorted(imu_t, lt[k] + 1e-9, side="right"))
        if b > j:  # IMU records due up to the frame's time, released at their time
            due = wall0 + imu_t[b - 1]
            d = due - time.time()
            if d > 0:
                time.sleep(d)
            new = nav.add_imu(imu_t[j:b], dth[j:b], dv[j:b])  # frames that waited for it
            done = w.append(new)
            rows.extend(new)
            lat.extend(done - r[10] for r in new)
            j = b
        due = wall0 + lt[k]
        d = due - time.time()
        if d > 0:
            time.sleep(d)
        t_rel = time.time()
        new = nav.add_frame(lt[k], lv[k], ls[k], lval[k], t_rel)
        done = w.append(new)
        rows.extend(new)
        lat.extend(done - r[10] for r in new)
        if k % 250 == 0:
            load.append(os.getloadavg()[0])
    w.close()
    lat = np.asarray(lat)
    r = np.array([[x[1], x[2]] for x in rows])
    t = np.array([x[0] for x in rows])
    la, lo = np.interp(t, tt, tl[:, 0]), np.interp(t, tt, tl[:, 1])
    rm, rn = radii(np.radians(la))
    err = np.hypot(np.radians(r[:, 0] - la) * rm, np.radians(r[:, 1] - lo) * rn
                   * np.cos(np.radians(la)))
    res = navigate(load_drive(drive)).result
    sel = res.t <= t[-1] + 1e-9
    la, lo = np.interp(res.t[sel], tt, tl[:, 0]), np.interp(res.t[sel], tt, tl[:, 1])
    rm, rn = radii(np.radians(la))
    lla = res.lla[sel] if hasattr(res, "lla") else res.lla_deg[sel]
    err_b = np.hypot(np.radians(lla[:, 0] - la) * rm, np.radians(lla[:, 1] - lo) * rn
                     * np.cos(np.radians(la)))
    return {"rows": len(rows), "frames": int(np.sum((lt > t_align) & (lt <= t_stop))),
            "lat_ms": (1e3 * np.median(lat), 1e3 * np.percentile(lat, 99), 1e3 * lat.max()),
            "err_live": (float(err.max()), float(err[-1])),
            "err_batch": (float(err_b.max()), float(err_b[-1])), "stats": nav.stats,
            "load": float(np.mean(load)) if load else os.getloadavg()[0],
            "seconds": float(t_stop - t_align)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="stream length, s")
    ap.add_argument("--rate", type=float, default=20e6, help="sample rate, Hz")
    ap.add_argument("--warmup", type=float, default=2.0, help="start-up excluded, s")
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 2],
                    help="ldv live --batch values to run (default 1 and 2)")
    ap.add_argument("--find-max", action="store_true", help="search the highest rate")
    ap.add_argument("--max-seconds", type=float, default=10.0)
    ap.add_argument("--nav-seconds", type=float, default=60.0)
    ap.add_argument("--skip-ldv", action="store_true")
    ap.add_argument("--skip-main", action="store_true", help="only the --find-max search")
    ap.add_argument("--skip-nav", action="store_true")
    args = ap.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")
    print(f"live latency benchmark; load average at start {os.getloadavg()}, "
          f"{os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="ldv-live-bench-") as tmp:
        if not args.skip_ldv:
            print("LDV stream -> ldv live (track on disk + JSON lines):")
            for batch in ([] if args.skip_main else args.batch):
                r = stream_run(args.rate, args.seconds, tmp, warmup_s=args.warmup, batch=batch)
                print_run(r)
            if args.find_max:
                best = None
                for fs in (5e6, 10e6, 20e6, 40e6, 80e6):
                    q = stream_run(fs, args.max_seconds, tmp, warmup_s=args.warmup,
                                   batch=args.batch[-1])
                    print_run(q)
                    ok = (q["gap_or_partial"] == 0 and q["frames"] == q["frames_expected"]
                          and q["samples_sent"] == q["samples_analysed"]
                          and q["lat_disk_steady"][1] < 100.0)
                    if not ok:
                        break
                    best = fs
                print(f"  highest rate sustained (no loss, p99 < 5 frames after warm-up): "
                      f"{'below 5 MS/s' if best is None else f'{best / 1e6:g} MS/s'} "
                      f"(the next rate tried failed; load {os.getloadavg()[0]:.2f})")
        if not args.skip_nav:
            print("live SINS/LDV filter (200 Hz IMU, 50 Hz LDV, a row per frame, real time):")
            n = nav_run(args.nav_seconds, tmp)
            print(f"  {n['seconds']:.0f} s of driving: {n['rows']} solution rows for "
                  f"{n['frames']} LDV frames; LDV updates {n['stats']['ldv_accepted']} "
                  f"accepted, {n['stats']['ldv_rejected']} rejected")
            print(f"  latency frame -> solution row on disk: median {n['lat_ms'][0]:.2f} ms, "
                  f"p99 {n['lat_ms'][1]:.2f} ms, max {n['lat_ms'][2]:.2f} ms "
                  f"(load {n['load']:.2f})")
            print(f"  horizontal error vs truth, max / final: live {n['err_live'][0]:.2f} / "
                  f"{n['err_live'][1]:.2f} m; batch forward filter (ldv navigate) "
                  f"{n['err_batch'][0]:.2f} / {n['err_batch'][1]:.2f} m")
    print(f"load average at end {os.getloadavg()}")


if __name__ == "__main__":
    main()
