"""Pure-INS error response to each sensor bias vs the error equations.

An otherwise perfect stationary INS at 34 deg N (exact increments of a vehicle at rest,
known initial attitude) gets one bias at a time: gyro east / north / up 0.01 deg/h,
accelerometer east / north 0.1 mg (resolved in n).  The strapdown run over 4 h (50 Hz) is
compared with

- the linear error equations solved in closed form (matrix exponential;
  nav.align.stationary_error_response: Schuler, Foucault and earth-rate terms;
  Titterton & Weston 2004 ch. 12, Britting 1971 ch. 8), and
- the single-channel Schuler formulas (Titterton & Weston 2004 sec. 12.3.3) over the first
  Schuler period: accel:  dp = nabla / ws^2 (1 - cos ws t);
  gyro (E/N): dp = -/+ eps R (t - sin(ws t) / ws);  gyro up:  dp_N = eps_U Omega cos L R
  (t^2 / 2 - (1 - cos ws t) / ws^2).

It prints the peak errors and the largest deviations, and the Schuler period measured
from the zero crossings of the north velocity error vs 2 pi sqrt(R / g) = 84.4 min.

Second part: the ``paper`` scenario (DRIVESIM's simulator, 300 s stand-still + 4300 s
drive, 200 Hz) with the seed's sensor spec as constant biases (``paper-constant``:
0.008 deg/h, 0.5 mg): coarse alignment on the stand-still (measured misalignment vs
nav.align.predicted_alignment_errors) and the pure-INS horizontal error after 4300 s
against the theory range 0.5-2 km (the paper measured 2100 m) and the order-of-magnitude
bound ``R |eps_h| T + |phi_U| D`` (gyro drift + alignment heading error times distance).

    python benchmarks/ins_error_response.py
"""

from __future__ import annotations

import time

import numpy as np

from nav import align, earth
from nav import rotations as rot
from nav import strapdown as sd


def main():
    lat, fs, dur = np.radians(34.0), 50.0, 4 * 3600.0
    c = rot.euler_to_mat_nb(*np.radians([1.0, -2.0, 40.0]))
    deg_h, mg = np.radians(1.0) / 3600, 1e-3 * 9.80665
    n = int(dur * fs)
    w_b = c.T @ earth.omega_ie_n(lat)
    f_b = -c.T @ earth.gravity_n(lat, 0.0)
    r_m, r_n = earth.radii(lat)
    r = float(np.sqrt(r_m * r_n))
    ws = np.sqrt(float(earth.gravity(lat)) / r)
    cases = {
        "gyro E 0.01 deg/h": (np.array([0.01 * deg_h, 0, 0]), np.zeros(3), 1),
        "gyro N 0.01 deg/h": (np.array([0, 0.01 * deg_h, 0]), np.zeros(3), 0),
        "gyro U 0.01 deg/h": (np.array([0, 0, 0.01 * deg_h]), np.zeros(3), 1),
        "accel E 0.1 mg": (np.zeros(3), np.array([0.1 * mg, 0, 0]), 0),
        "accel N 0.1 mg": (np.zeros(3), np.array([0, 0.1 * mg, 0]), 1),
    }
    s0 = sd.initial_state(lat=lat, lon=0.0, h=0.0, mat_nb=c)
    sd.integrate(s0, np.tile(w_b / fs, (10, 1)), np.tile(f_b / fs, (10, 1)), 1 / fs,
                 vertical="hold")  # load the compiled kernel before timing
    print(f"stationary INS at 34 deg N, {dur / 3600:.0f} h at {fs:.0f} Hz, vertical held")
    print(f"{'bias':18s} {'peak pos err':>12s} {'theory':>9s} {'max dev':>8s} "
          f"{'vel dev':>8s} {'att dev':>8s} {'Schuler 1st period dev':>22s} {'run':>7s}")
    period = None
    for name, (eps, nab, axis) in cases.items():
        dth = np.tile((w_b + c.T @ eps) / fs, (n, 1))
        dv = np.tile((f_b + c.T @ nab) / fs, (n, 1))
        t0 = time.perf_counter()
        _, hist = sd.integrate(s0, dth, dv, 1 / fs, vertical="hold", decimate=int(fs * 30))
        run = time.perf_counter() - t0
        d = earth.enu_offset_m(s0.lla_deg, hist.lla_deg)[:, :2]
        phi = align.misalignment(rot.quat_to_mat(hist.quat_nb), c)
        th = align.stationary_error_response(hist.t, lat=lat, gyro_bias_n=eps,
                                             accel_bias_n=nab)

        def rel(a, b):
            return np.max(np.abs(a - b)) / np.max(np.abs(b))

        peak = np.max(np.hypot(d[:, 0], d[:, 1]))
        peak_th = np.max(np.hypot(*th["dpos_en"].T))
        t = hist.t
        first = t <= 2 * np.pi / ws
        tt = t[first]
        if nab.any():
            simple = nab[axis] / ws**2 * (1 - np.cos(ws * tt))
        elif eps[2]:
            simple = (eps[2] * earth.OMEGA_IE * np.cos(lat) * r
                      * (tt**2 / 2 - (1 - np.cos(ws * tt)) / ws**2))
        else:
            sign = -1.0 if eps[0] else 1.0
            simple = sign * np.max(np.abs(eps)) * r * (tt - np.sin(ws * tt) / ws)
        dev_simple = np.max(np.abs(d[first, axis] - simple)) / np.max(np.abs(simple))
        print(f"{name:18s} {peak:10.1f} m {peak_th:7.1f} m {100 * rel(d, th['dpos_en']):7.3f}% "
              f"{100 * rel(hist.vel_n[:, :2], th['dvel_en']):7.3f}% "
              f"{100 * rel(phi, th['phi_n']):7.3f}% {100 * dev_simple:20.2f}% {run:6.2f}s")
        if name.startswith("accel N"):
            v = hist.vel_n[:, 1]
            s = np.nonzero(np.diff(np.sign(v)) != 0)[0]
            tz = t[s] - v[s] * (t[s + 1] - t[s]) / (v[s + 1] - v[s])
            period = 2 * np.mean(np.diff(tz)) / 60
    print(f"Schuler period from the north velocity zero crossings: {period:.2f} min; "
          f"theory 2 pi sqrt(R/g) = {2 * np.pi / ws / 60:.2f} min")
    print("deviations: max |sim - theory| / max |theory| over the run (position, velocity, "
          "attitude); the single-channel formulas ignore the Foucault and earth-rate coupling")



def paper_pure_ins():
    from nav.sim import drive as simulate_drive

    t0 = time.perf_counter()
    d = simulate_drive.simulate_drive("paper", imu="paper-constant", seed=1)
    t_sim = time.perf_counter() - t0
    lat, lon, h = (np.radians(d.init["lat_deg"]), np.radians(d.init["lon_deg"]),
                   d.init["height_m"])
    sel = d.imu_t <= d.init["static_s"]
    i0 = int(np.count_nonzero(sel))
    ca = align.coarse_align(d.dtheta[sel], d.dvel[sel], t=d.imu_t[sel], lat=lat, h=h)
    tr = d.truth
    k = int(np.searchsorted(tr["t"], d.init["static_s"]))
    c_true = rot.euler_to_mat_nb(*np.radians(tr["att_deg"][k]))
    phi = align.misalignment(ca.mat_nb, c_true)
    eps_b, nab_b = d.truth_attrs["gyro_bias_radps"], d.truth_attrs["accel_bias_mps2"]
    pred = align.predicted_alignment_errors(eps_b, nab_b, lat, mat_nb=c_true, h=h)
    s0 = sd.initial_state(lat=lat, lon=lon, h=h, t=d.imu_t[i0 - 1], mat_nb=ca.mat_nb,
                          dtheta_prev=d.dtheta[i0 - 1], dvel_prev=d.dvel[i0 - 1])
    t0 = time.perf_counter()
    _, hist = sd.integrate(s0, d.dtheta[i0:], d.dvel[i0:], t=d.imu_t[i0:], vertical="hold",
                           decimate=200)
    t_int = time.perf_counter() - t0
    ref = np.column_stack([np.interp(hist.t, tr["t"], tr["lla"][:, j]) for j in range(3)])
    e = earth.enu_offset_m(ref, hist.lla_deg)
    hz = np.hypot(e[:, 0], e[:, 1])
    dist = float(np.sum(np.linalg.norm(np.diff(earth.enu_offset_m(ref[0], ref)[:, :2], axis=0),
                                       axis=1)))
    r = float(np.sqrt(np.prod(earth.radii(lat))))
    dur = hist.t[-1] - hist.t[0]
    eps_h = np.hypot(*(c_true @ eps_b)[:2])
    bound = r * eps_h * dur + abs(phi[2]) * dist
    arcsec = np.degrees(1) * 3600
    print()
    print(f"paper scenario, paper-constant IMU (simulated in {t_sim:.1f} s, "
          f"{d.imu_t.size} samples)")
    print("coarse alignment misalignment phi_E, phi_N, phi_U (arcsec): measured "
          + ", ".join(f"{x * arcsec:.1f}" for x in phi) + "; predicted "
          + ", ".join(f"{x * arcsec:.1f}" for x in pred.phi_n))
    print(f"pure INS over {dur:.0f} s, {dist / 1e3:.1f} km (strapdown {t_int:.2f} s): "
          f"final horizontal error {hz[-1]:.0f} m, max {hz.max():.0f} m; theory range "
          f"0.5-2 km (paper 2100 m), bound R|eps_h|T + |phi_U|D = {bound:.0f} m")


if __name__ == "__main__":
    main()
    paper_pure_ins()
