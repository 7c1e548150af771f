"""Speed of the SINS/LDV filter on a 4600 s drive of the paper's shape (target: <= 5 s).

    python benchmarks/filter_speed.py [--drive DRIVE.h5] [--quick] [--parts]

Simulates the ``paper-climb`` scenario with the real vehicle (200 Hz IMU, 50 Hz LDV)
unless a drive is given, times the whole ``ldv navigate --mode ins+ldv`` command (reading
the file, alignment, filter, writing /nav) and then ``nav.navigate.navigate`` for pure
INS, the default beam20 filter (0.1 s and 0.2 s prediction steps), the older 14- and
18-state filters and the RTS smoother, and prints wall seconds, CPU seconds (the
process's own user + system time: on a shared, loaded machine the wall time also counts
the other processes), the ratio to real time and to the 5 s target, with the machine's
load average.  ``--parts`` adds the CPU share of the default filter's parts (alignment,
strapdown, prediction, each measurement object, update, feedback, bookkeeping), timed by
wrapping those functions for one extra run.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drive", default=None)
    ap.add_argument("--quick", action="store_true",
                    help="only the whole command and the default filter")
    ap.add_argument("--parts", action="store_true",
                    help="also the CPU share of the default filter's parts")
    args = ap.parse_args()
    from nav.drive import load_drive
    from nav.navigate import NavOptions, navigate

    if args.drive is None:
        from nav.sim.drive import write_simulated_drive

        tmp = Path(tempfile.mkdtemp()) / "paper-climb.h5"
        t = time.perf_counter()
        write_simulated_drive(tmp, scenario="paper-climb", imu="residual", vehicle="real",
                              seed=1)
        print(f"simulated the paper-climb drive in {time.perf_counter() - t:.1f} s")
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
    import os
    import resource
    import subprocess
    import sys

    print(f"{'configuration':52s} {'seconds':>8s} {'CPU s':>6s} {'x real time':>12s}"
          f" {'/ 5 s target':>13s} {'load':>5s}")
    out = Path(tempfile.mkdtemp()) / "nav.h5"
    t = time.perf_counter()
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cli = "import sys; from nav.cli import main; sys.exit(main())"
    subprocess.run([sys.executable, "-c", cli, "navigate", str(path), "-o", str(out),
                    "--mode", "ins+ldv"], check=True, capture_output=True)
    s = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    print(f"{'ldv navigate --mode ins+ldv (whole command)':52s} {s:8.2f} {cpu:6.2f} "
          f"{dur / s:12.0f} {s / 5.0:13.2f} {os.getloadavg()[0]:5.1f}")
    cases = [
        ("pure INS (covariance propagated)", NavOptions(mode="ins")),
        ("SINS/LDV beam20 (default), predict 0.1 s", NavOptions()),
        ("SINS/LDV beam20, predict 0.2 s", NavOptions(predict_dt_s=0.2)),
        ("SINS/LDV paper14, predict 0.1 s", NavOptions(layout="paper14")),
        ("SINS/LDV extended18, predict 0.1 s", NavOptions(layout="extended18")),
        ("SINS/LDV beam20 + RTS smoother", NavOptions(smooth=True)),
    ]
    if args.quick:
        cases = cases[1:2]
    for name, o in cases:
        t = time.perf_counter()
        c = time.process_time()
        navigate(d, options=o)
        s = time.perf_counter() - t
        cpu = time.process_time() - c
        print(f"{name:52s} {s:8.2f} {cpu:6.2f} {dur / s:12.0f} {s / 5.0:13.2f} "
              f"{os.getloadavg()[0]:5.1f}")
    if args.parts:
        _parts(d)


def _parts(d):
    """CPU seconds and share of the default filter's parts (one run, functions wrapped)."""
    import functools
    import os

    import nav.measurements as ms
    import nav.navigate as nn
    from nav.filter import ErrorStateFilter

    acc = {}
    parts = [(nn, "static_alignment", "alignment (inertial-frame static fine alignment)"),
             (ErrorStateFilter, "integrate", "strapdown (kernel + wrapper)"),
             (ErrorStateFilter, "propagate", "prediction: F, Phi, Qd, P propagation"),
             (ms.LdvBeam, "measure", "LDV beam measurement (prediction, Jacobian, R)"),
             (ms.Nhc, "measure", "NHC measurement"),
             (ErrorStateFilter, "update", "gated Joseph update + covariance guard"),
             (ErrorStateFilter, "feedback", "closed-loop feedback"),
             (nn._Run, "_record", "per-epoch output rows"),
             (nn._Run, "_integrate_epoch", "epoch history (incl. strapdown)"),
             (nn._Run, "_epoch_beam", "epoch loop (all of the above but alignment)")]
    saved = []
    for owner, name, label in parts:
        f0 = getattr(owner, name)
        saved.append((owner, name, f0))

        def timed(*a, _f0=f0, _label=label, **k):
            c = time.process_time()
            try:
                return _f0(*a, **k)
            finally:
                acc[_label] = acc.get(_label, 0.0) + time.process_time() - c

        setattr(owner, name, functools.wraps(f0)(timed))
    try:
        c = time.process_time()
        nn.navigate(d, options=nn.NavOptions())
        tot = time.process_time() - c
    finally:
        for owner, name, f0 in saved:
            setattr(owner, name, f0)
    print(f"\nparts of the default filter (CPU, one wrapped run of {tot:.2f} s, load "
          f"{os.getloadavg()[0]:.1f}):")
    for _, _, label in parts:
        v = acc.get(label, 0.0)
        print(f"  {label:52s} {v:6.2f} s {100 * v / tot:5.1f} %")


if __name__ == "__main__":
    main()
