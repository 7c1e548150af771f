"""Bench calibration: accuracy against the statistical limit and honesty of the sigmas.

Monte-Carlo over seeds of simulated bench sessions (60 s, 50 Hz, 0.1 % noise, 5 %
dropouts, 1 % gross outliers, 50 ms reference delay).  For each fit: the error of the
scale error over its statistical limit (noise / sqrt(valid frames)), and the coverage
of the reported covariance and block-bootstrap 1-sigma (fraction of |error| < 1 and
2 sigma, against 68.3 % and 95.4 %).  A naive baseline (ordinary least squares ratio,
no time alignment, no outlier rejection) is printed beside.

    python benchmarks/calib_bench_coverage.py [N_SEEDS]
"""

import math
import sys
import time

import numpy as np

from calib.bench import calibrate_bench
from calib.simulate import simulate_bench


def naive(sim):
    tr = sim.track
    ok = tr.valid
    vr = np.interp(tr.t[ok], sim.t_ref, sim.reference_mps)
    return float(np.sum(vr * tr.velocity_mps[ok]) / np.sum(vr * vr) - 1.0)


def run(profile, n_seeds, *, fit_offset=False):
    rows = []
    t0 = time.perf_counter()
    for seed in range(n_seeds):
        sim = simulate_bench(profile=profile, seed=1000 + seed, dropouts=0.05, outliers=0.01,
                             frequency_offset_hz=0.0)
        res = calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, n_bootstrap=200,
                              seed=seed, fit_offset=fit_offset)
        c = res.calibration
        lim = sim.truth["noise"] / math.sqrt(sim.truth["n_valid"])
        err = c.scale_error - sim.truth["scale_error"]
        rows.append((err, c.sigmas["scale_error"], c.extra["scale_error_sigma_bootstrap"], lim,
                     naive(sim) - sim.truth["scale_error"],
                     c.extra["time_offset_s"] - sim.truth["delay_s"],
                     c.extra["time_offset_sigma_s"]))
    dt = (time.perf_counter() - t0) / n_seeds
    a = np.array(rows)
    err, s_cov, s_boot, lim, err_naive, dtau, s_tau = a.T
    name = profile + (" +offset" if fit_offset else "")
    print(f"{name:16s} n={n_seeds}  {dt * 1e3:.0f} ms/fit")
    print(f"  rms error / limit            {np.sqrt(np.mean((err / lim) ** 2)):6.3f}   "
          f"(1 = the statistical limit; naive OLS: "
          f"{np.sqrt(np.mean((err_naive / lim) ** 2)):.1f})")
    print(f"  max |error| / limit          {np.max(np.abs(err / lim)):6.3f}   (must be < 3 for "
          f"the scale-only fit)")
    print(f"  reported sigma / limit       {np.median(s_cov / lim):6.3f} (covariance)  "
          f"{np.median(s_boot / lim):6.3f} (bootstrap)")
    for label, s in (("covariance", s_cov), ("bootstrap", s_boot)):
        z = np.abs(err / s)
        print(f"  coverage {label:11s}  within 1 sigma {np.mean(z < 1) * 100:5.1f} % (68.3)  "
              f"within 2 sigma {np.mean(z < 2) * 100:5.1f} % (95.4)")
    print(f"  time offset error            rms {np.sqrt(np.mean(dtau ** 2)) * 1e3:.3f} ms, "
          f"reported sigma {np.median(s_tau) * 1e3:.3f} ms (frame 20 ms, reference 10 ms)")


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    run("plateaus", n)
    run("ramp", n)
    run("plateaus", n, fit_offset=True)
