"""Heading information the stand-still alignment's covariance claims at the start of motion.

    python benchmarks/nav_alignment_heading.py [--seed 1] [--row a] [--imu residual]

Issue 9, early-motion heading.  The navigator's covariance at the start of motion (after the
stand-still of a ``paper-climb`` drive, ``benchmarks/nav_monte_carlo.py``'s ``_drive``) is
taken for both ``--fine-alignment`` choices (``inertial``: :func:`nav.inertial_align.
reset_filter` installs the inertial-frame fine alignment's ``cov_end``; ``zupt``: the
filter's own ZUPT estimate), 1 s after the stand-still, from a run truncated 40 s after
it.  Printed:

* the heading 1-sigma conditional on the tilts and the horizontal accelerometer biases
  (what the first accelerations of the drive separate): a stand-still alignment knows
  heading only through the earth rate, so knowing tilts and biases should buy little
  (``ARW / (Omega cos L sqrt(T))`` stays: the tilt's own random walk over the stand-still
  is as large as the heading's earth-rate signature);
* the heading 1-sigma history of the linearised problem along the truth
  (:func:`nav_bound.bound_run`, the navigator's datasheet tuning) started from each
  covariance: the covariance alone decides how fast the heading sigma falls in motion.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

_AS = 180.0 / np.pi * 3600.0


def start_covariance(imu, row, seed, fine):
    """The navigator's covariance, its time (s) and layout 1 s after the stand-still."""
    from nav_monte_carlo import _drive

    import nav.navigate as nn
    from nav.navigate import NavOptions, navigate, tuning_from_imu_spec
    from nav.sim.imu import imu_preset

    d = _drive(imu, row, seed, None)
    t_cut = float(d.init["static_s"]) + 40.0   # a few LDV frames are needed
    dc = _drive(imu, row, seed, t_cut)
    cap = {}
    orig = nn._smooth

    def spy(run, arr):
        cap["p"], cap["t"] = run.sm["p_post"], arr["t"]
        return orig(run, arr)

    nn._smooth = spy
    try:
        navigate(dc, options=NavOptions(smooth=True, tuning=tuning_from_imu_spec(imu_preset(imu)),
                                        fine_alignment=fine))
    finally:
        nn._smooth = orig
    k = int(np.searchsorted(cap["t"], float(d.init["static_s"]) + 1.0 - 1e-6))
    return d, float(cap["t"][k]), np.array(cap["p"][k])


def conditional_sigma(p, layout, target, known):
    """1-sigma of state ``target`` given the states ``known`` exactly."""
    u = [layout.index(target)]
    k = [layout.index(x) for x in known]
    s = p[np.ix_(u, u)] - p[np.ix_(u, k)] @ np.linalg.solve(p[np.ix_(k, k)], p[np.ix_(k, u)])
    return float(np.sqrt(s[0, 0]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--row", default="a")
    ap.add_argument("--imu", default="residual")
    args = ap.parse_args()
    import nav_bound as nb

    from nav.error_model import BEAM20
    from nav.navigate import NavOptions, tuning_from_imu_spec
    from nav.sim.imu import imu_preset

    tun = tuning_from_imu_spec(imu_preset(args.imu))
    known = ("phi_E", "phi_N", "nabla_x", "nabla_y")
    times = (1, 30, 90, 300, 600, 900, 1200, 1800)
    rows = []
    for fine in ("inertial", "zupt"):
        d, t_p, p = start_covariance(args.imu, args.row, args.seed, fine)
        rows.append((f"navigator, --fine-alignment {fine}", t_p, p))
    # the linearised problem's own stand-still (ZUPT Kalman filter with the same tuning)
    b = nb.bound_run(d, tun, NavOptions(), samples=2, true_params=nb.true_parameters(d))
    k = int(np.searchsorted(b["t"], rows[0][1] - 1e-6))
    rows.append(("linearised problem's own stand-still", float(b["t"][k]), b["p_post"][k]))
    print(f"seed {args.seed} row {args.row}, IMU {args.imu}, datasheet tuning; heading sigma "
          f"(arcsec) at the start of motion, given {', '.join(known)}, and in motion "
          f"(s after the stand-still: {', '.join(map(str, times))})")
    static_s = float(d.init["static_s"])
    for name, t_p, p in rows:
        lay = BEAM20
        s0 = np.sqrt(p[lay.index("phi_U"), lay.index("phi_U")]) * _AS
        sc = conditional_sigma(p, lay, "phi_U", known) * _AS
        bb = nb.bound_run(d, tun, NavOptions(), samples=2, true_params=nb.true_parameters(d),
                          p_override=(t_p, p))
        hist = [bb["hdg_f"][min(np.searchsorted(bb["t"], static_s + x), len(bb["t"]) - 1)] * _AS
                for x in times]
        print(f"  {name:40s} {s0:5.1f} | given: {sc:5.1f} | in motion: "
              + " ".join(f"{h:5.1f}" for h in hist))
    print(f"(load {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
