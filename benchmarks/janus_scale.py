"""Janus-pair scale error on real-vehicle drives: the coloured LDV noise modelled or not (issue 9).

    python benchmarks/janus_scale.py [--duration 1500] [--seeds 1,2,3,4] [--psd-rel S]

Each seed simulates the ``paper-climb`` drive of ``nav_monte_carlo.py`` row (c) (real vehicle:
slip, heave, vibration, lever arm (0, 1, -0.4) m, true latency 5 ms against 0 nominal, white
LDV noise 0.1 % (+) 2 mm/s, coloured Gauss-Markov noise; Janus pair at 60 deg; true scale
error 1000 ppm, mount yaw 0.05 deg, pitch 0.1 deg; ``residual`` IMU, datasheet tuning) and
navigates it twice with the ``beam20`` filter: white frame noise only
(``ldv_model_psd_rel=0``, the earlier model) and with the coloured noise's relative
low-frequency density.  That density is not the simulator's injected value: it is read the
way a user characterises an LDV (:func:`characterise_coloured_psd`, an ``ldv allan``
analysis of a one-hour bench record at constant speed with the same LDV), unless ``--psd-rel``
gives one.  Printed per seed and model: final scale error, its sigma, their ratio, the
maximum horizontal error and the latency estimate.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def characterise_coloured_psd(*, gm_noise, gm_tau_s, speed_mps=15.0, duration_s=3600.0,
                              rate_hz=50.0, noise=1e-3, noise_floor_mps=2e-3, seed=7):
    """Relative low-frequency density (s) of an LDV's coloured noise, from an Allan analysis.

    A bench record (belt or drum at ``speed_mps`` for ``duration_s``) of the simulated LDV
    (:mod:`nav.sim.ldv`: white ``noise`` (+) floor per frame, Gauss-Markov fraction
    ``gm_noise`` with correlation time ``gm_tau_s``) goes through
    :func:`nav.allan.allan_velocity`; ``N`` is the median of ``adev sqrt(tau)`` over
    averaging times 30-400 s (beyond the correlation time, slope -1/2), and the result is
    ``(N^2 - white) / v^2`` with ``white = sigma_frame^2 / rate`` the frames' own part.

    Returns
    -------
    psd_rel : float
        s (the expected value for a Gauss-Markov fraction is ``2 sigma^2 tau``).
    """
    from nav.allan import allan_velocity
    from nav.sim.ldv import _track

    t = (np.arange(int(duration_s * rate_hz)) + 0.5) / rate_hz
    v = np.full(len(t), float(speed_mps))
    tr = _track(t, v, v, np.random.default_rng(seed), np.random.default_rng(seed + 1),
                noise=noise, noise_floor_mps=noise_floor_mps, gm_noise=gm_noise,
                gm_tau_s=gm_tau_s, min_speed_mps=0.3, dropouts=(), dropout_rate_hz=0.0,
                dropout_mean_s=1.0, duration_s=duration_s, rate_hz=rate_hz,
                wavelength_m=1.55e-6, beam_angle_deg=60.0, beam="forward")
    a = allan_velocity(tr.t, tr.velocity_mps, tr.valid)
    tau, adev, _ = a["curves"]["ldv_velocity"]
    sel = (tau >= 30.0) & (tau <= 400.0)
    n_long = float(np.median(adev[sel] * np.sqrt(tau[sel])))
    white = float(np.median(tr.velocity_sigma_mps)) ** 2 / rate_hz
    return max((n_long**2 - white) / speed_mps**2, 0.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1500.0)
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--psd-rel", type=float, default=None)
    args = ap.parse_args()
    import nav_monte_carlo as mc

    from nav.navigate import NavOptions, navigate, tuning_from_imu_spec
    from nav.sim.drive import REAL_VEHICLE
    from nav.sim.imu import imu_preset

    rel = args.psd_rel
    if rel is None:
        rel = characterise_coloured_psd(gm_noise=REAL_VEHICLE["ldv_gm_noise"],
                                        gm_tau_s=REAL_VEHICLE["ldv_gm_tau_s"])
        print(f"coloured LDV noise from the Allan analysis of a bench record: "
              f"psd_rel = {rel:.3e} s")
    tun = tuning_from_imu_spec(imu_preset("residual"))
    print(f"{'seed':>4s} {'model':>14s} | {'dK ppm':>8s} {'sigma':>6s} {'dK/sig':>7s} | "
          f"{'max hor m':>9s} {'latency ms':>10s} | wall s")
    for seed in (int(s) for s in args.seeds.split(",")):
        d = mc._drive("residual", "c", seed, args.duration)
        for name, r_ in (("white only", 0.0), ("+ coloured", rel)):
            t0 = time.perf_counter()
            r = navigate(d, options=NavOptions(layout="beam20", smooth=False, tuning=tun,
                                               ldv_model_psd_rel=r_)).result
            wall = time.perf_counter() - t0
            e = (r.ldv_scale_error[-1] - d.truth_attrs["ldv_scale_error"]) * 1e6
            s = r.ldv_scale_error_sigma[-1] * 1e6
            de, dn, _ = mc._truth_errors(r, d)
            lat = r.extra.get("ldv_latency_s")
            lat = float("nan") if lat is None else 1e3 * float(lat[-1])
            print(f"{seed:4d} {name:>14s} | {e:+8.1f} {s:6.1f} {e / s:+7.2f} | "
                  f"{float(np.max(np.hypot(de, dn))):9.2f} {lat:10.2f} | {wall:.0f}",
                  flush=True)
    print(f"load average {os.getloadavg()[0]:.2f}; drives of {args.duration:.0f} s")


if __name__ == "__main__":
    main()
