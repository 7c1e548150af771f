"""Why the fine alignment's roll sits 0.04 deg off the accelerometers' level on the PSINS
excerpt (issue 10 asks for 0.03 deg): the figures behind the answer.

    python benchmarks/excerpt_level_evidence.py

1. The reference: the raw accelerometers' level at the end epoch, the sway tracked by the
   gyros (`accelerometer_level_tracked`), against the mean over the last 10 s.
2. The offset of the fine alignment's level from it against its horizontal bias
   estimates over g (they are the same thing on a static base).
3. What carries the bias estimate: the same least squares with the body's tilts taken
   out of the bias sensitivities (earth rotation only), so that only the earth rate's
   direction separates level and bias.
4. Its robustness: the best sway-noise models by marginal likelihood, a lever arm of the
   sway (the IMU off the base's pivot: velocity C (omega x r), three more unknowns), an
   accelerometer scale/misalignment matrix (nine more, datasheet-sized prior), and
   sub-windows of the record.
5. A simulated stand-still with tilt steps of the excerpt's size and a known -0.7 mg x
   bias (no linear sway, so the sigmas are smaller than on the real record): the same
   estimator recovers it and the true level, which is 0.04 deg off the accelerometers'
   (so the model, its signs and its sensitivities are right, and tilt steps of this size
   do carry that information).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from nav import inertial_align as ia
from nav import rotations as rot
from nav.earth import gravity, omega_ie_n
from nav.imu_formats import read_psins_imu

HERE = Path(__file__).resolve().parent.parent
EXCERPT = HERE / "tests" / "data" / "lasergyro-psins-excerpt.imu"
DPH = math.pi / 180 / 3600
MG = 9.80665e-3
AS = math.pi / 180 / 3600
ARW = 0.001 * math.pi / 180 / 60
VRW = 0.002 / 60
SG, SA = 0.012 * DPH, 0.75 * MG          # the `paper` tuning's bias priors


def _system(log, lat, h, a=0, b=None):
    """The fine alignment's linearised system at the coarse solution (one pass)."""
    t, dts, dth, dv, t0, nodes, g = ia._prep(log.t[a:b], log.dtheta[a:b], log.dvel[a:b],
                                             lat, h, 1.0, None)
    tau = t[nodes] - t0
    v_i = ia._gravity_integral(lat, g, tau)
    r = ia._integrate(dts, dth, dv, nodes, with_sensitivities=True)
    c_hat = ia._wahba(v_i, r["v"])
    z = r["v"] @ c_hat.T - v_i
    return dict(t=t, dts=dts, dth=dth, dv=dv, t0=t0, nodes=nodes, g=g, tau=tau, v_i=v_i,
                r=r, c_hat=c_hat, z=z)


def _h(s, b, a):
    m = len(s["nodes"])
    hm = np.zeros((m, 3, 9))
    hm[:, :, 0:3] = rot.skew(s["v_i"])
    hm[:, :, 3:6] = -np.einsum("ij,kjl->kil", s["c_hat"], a)
    hm[:, :, 6:9] = np.einsum("ij,kjl->kil", s["c_hat"], b)
    return hm


def _gls(s, hm, pinv, model):
    """Generalised least squares (nav.inertial_align._gls, any number of unknowns)."""
    from scipy.linalg import cho_factor, cho_solve

    from nav._kernels import cholesky_whiten_kernel

    tau, z, g = s["tau"], s["z"], s["g"]
    m, nx = len(tau), hm.shape[2]
    r_v, r_h = ia.noise_covariance(tau, model, g=g, arw=ARW, vrw=VRW)
    zw, hw, ld = np.empty_like(z), np.empty_like(hm), 0.0
    for ax in range(3):
        rhs = np.concatenate([z[:, [ax]], hm[:, ax, :]], axis=1)
        out, d = cholesky_whiten_kernel(np.ascontiguousarray(r_h if ax < 2 else r_v),
                                        np.ascontiguousarray(rhs))
        zw[:, ax], hw[:, ax, :], ld = out[:, 0], out[:, 1:], ld + d
    hh, zz = hw.reshape(3 * m, nx), zw.reshape(3 * m)
    cf = cho_factor(hh.T @ hh + pinv)
    x = cho_solve(cf, hh.T @ zz)
    res = zz - hh @ x
    n2 = float(res @ res + x @ pinv @ x) + ld + 2 * float(np.sum(np.log(np.diag(cf[0]))))
    return x, cho_solve(cf, np.eye(nx)), n2


def _best(s, hm, pinv):
    sols = [(_gls(s, hm, pinv, mdl), mdl) for mdl in ia._noise_grid(s["tau"])]
    return sorted(sols, key=lambda a: a[0][2])


def _p0(extra=()):
    d = np.concatenate([np.full(3, 1e-12), np.full(3, 1 / SG**2), np.full(3, 1 / SA**2),
                        np.asarray(extra, float)])
    return np.diag(d)


def _fmt(x, cov):
    return (f"nabla x {x[6] / MG:+.3f} +- {math.sqrt(cov[6, 6]) / MG:.3f}, "
            f"y {x[7] / MG:+.3f} +- {math.sqrt(cov[7, 7]) / MG:.3f} mg")


def main():
    log = read_psins_imu(EXCERPT)
    lat = math.radians(log.init["lat_deg"])
    h = log.init["height_m"]
    g = float(gravity(lat, h))
    print(f"load {os.getloadavg()[0]:.1f}")
    # 1. the reference
    lv = np.degrees(ia.accelerometer_level_tracked(log.dtheta, log.dvel, t=log.t, lat=lat,
                                                   h=h))
    lv10 = np.degrees(ia.accelerometer_level(log.dvel, 0.01, window=1000))
    print(f"1. accelerometer level at the end epoch (sway tracked): pitch {lv[0]:.4f} roll "
          f"{lv[1]:.4f} deg; the last 10 s' mean is off by {lv10[0] - lv[0]:+.4f} "
          f"{lv10[1] - lv[1]:+.4f} deg")
    # 2. the offset is the bias estimate
    fa = ia.fine_align_inertial(log.dtheta, log.dvel, t=log.t, lat=lat, h=h,
                                gyro_bias_sigma_radps=SG, accel_bias_sigma_mps2=SA,
                                arw_radps_rthz=ARW, vrw_mps2_rthz=VRW)
    off = fa.euler_end_deg[:2] - lv
    nb = fa.accel_bias_mps2
    print(f"2. fine alignment - accelerometer level: pitch {off[0]:+.4f} roll {off[1]:+.4f} "
          f"deg (1-sigma {fa.euler_sigma_end_deg[0]:.4f} {fa.euler_sigma_end_deg[1]:.4f});"
          f" -nabla_y/g {-math.degrees(nb[1] / g):+.4f}, nabla_x/g "
          f"{math.degrees(nb[0] / g):+.4f} deg; heading {fa.euler_end_deg[2]:.4f} deg")
    print(f"   roll within 0.03 deg needs |nabla_x| < {math.radians(0.03) * g / MG:.2f} mg; "
          f"the estimate is {nb[0] / MG:+.3f} +- {fa.accel_bias_sigma_mps2[0] / MG:.3f} mg "
          f"(prior 0.75 mg)")
    # 3. what carries it: the sensitivities without the body's tilts
    s = _system(log, lat, h)
    hm = _h(s, s["r"]["b"], s["r"]["a"])
    ts = np.concatenate([[0.0], s["t"] - s["t0"]])
    ce = np.einsum("ji,kjl,lm->kim", s["c_hat"], ia._earth_rotation(lat, ts), s["c_hat"])
    cm = 0.5 * (ce[:-1] + ce[1:])
    b_e = np.cumsum(cm * s["dts"][:, None, None], axis=0)
    fm = s["dv"].sum(0) / s["dts"].sum()
    dvi = np.einsum("kij,j->ki", ce[:-1], fm) * s["dts"][:, None]
    a_e = np.cumsum(np.einsum("kij,kjl->kil", rot.skew(dvi),
                              b_e - 0.5 * cm * s["dts"][:, None, None]), axis=0)
    he = _h(s, b_e[s["nodes"]], a_e[s["nodes"]])
    (x, cov, _), m0 = _best(s, hm, _p0())[0]
    phi_u = x[2]
    xe, cove, _ = _gls(s, he, _p0(), m0)
    print(f"3. sway model {m0}: {_fmt(x, cov)}; with the tilts taken out of the bias "
          f"sensitivities (earth rotation only): {_fmt(xe, cove)}")
    # 4. robustness
    print("4. the five best sway-noise models (-2 log marginal likelihood):")
    for (x, cov, n2), mm in _best(s, hm, _p0())[:5]:
        print(f"   {str(mm):24s} {n2:9.1f}  {_fmt(x, cov)}")
    c = s["r"]["c"]
    rate = s["dth"] / s["dts"][:, None]
    ker = np.ones(11) / 11
    rs = np.column_stack([np.convolve(rate[:, k], ker, mode="same") for k in range(3)])
    rs = rs - rate.mean(0)
    nodes = s["nodes"]
    h_lever = (np.einsum("ij,kjl,klm->kim", s["c_hat"], c[nodes + 1], rot.skew(rs[nodes]))
               - (s["c_hat"] @ rot.skew(rs[0]))[None])
    (x, cov, n2), mm = _best(s, np.concatenate([hm, h_lever], axis=2),
                             _p0(np.full(3, 1 / 5.0**2)))[0]
    print(f"   + lever arm of the sway (prior 5 m): {mm} {n2:9.1f}  {_fmt(x, cov)}, "
          f"r = {np.round(x[9:], 2)} m; phi_U {math.degrees(x[2]):+.4f} deg (without it "
          f"{math.degrees(phi_u):+.4f})")
    gm = np.cumsum(np.einsum("kai,kj->kaij", c[:-1], s["dv"]).reshape(len(s["dv"]), 3, 9),
                   axis=0)[nodes]
    pm = np.full((3, 3), (20 * AS) ** 2)
    np.fill_diagonal(pm, (50e-6) ** 2)
    (x, cov, n2), mm = _best(s, np.concatenate(
        [hm, np.einsum("ij,kjl->kil", s["c_hat"], gm)], axis=2),
        _p0(1 / pm.reshape(9)))[0]
    print(f"   + accelerometer scale (50 ppm) and misalignment (20 arcsec): {mm} {n2:9.1f}  "
          f"{_fmt(x, cov)}")
    for a, b in ((0, 15000), (15000, 30000), (0, 10000), (10000, 20000), (20000, 30000)):
        f2 = ia.fine_align_inertial(log.dtheta[a:b], log.dvel[a:b], t=log.t[a:b], lat=lat,
                                    h=h, gyro_bias_sigma_radps=SG, accel_bias_sigma_mps2=SA,
                                    arw_radps_rthz=ARW, vrw_mps2_rthz=VRW)
        print(f"   {a / 100:5.0f}-{b / 100:3.0f} s: nabla x "
              f"{f2.accel_bias_mps2[0] / MG:+.3f} +- {f2.accel_bias_sigma_mps2[0] / MG:.3f} "
              f"y {f2.accel_bias_mps2[1] / MG:+.3f} +- {f2.accel_bias_sigma_mps2[1] / MG:.3f}"
              " mg")
    # 5. simulated tilt steps, known bias
    print("5. simulated stand-still, tilt steps of 0.1-0.2 deg, true nabla -0.70 +0.37 0 mg:")
    for seed in range(3):
        t, dth, dv, c_end = _tilt_steps(seed, np.array([-0.7, 0.37, 0.0]) * MG, lat, h)
        f3 = ia.fine_align_inertial(dth, dv, t=t, lat=lat, h=h, gyro_bias_sigma_radps=SG,
                                    accel_bias_sigma_mps2=SA, arw_radps_rthz=ARW,
                                    vrw_mps2_rthz=VRW)
        err = f3.euler_end_deg - np.degrees(rot.mat_nb_to_euler(c_end))
        print(f"   seed {seed}: nabla x {f3.accel_bias_mps2[0] / MG:+.3f} +- "
              f"{f3.accel_bias_sigma_mps2[0] / MG:.3f} y {f3.accel_bias_mps2[1] / MG:+.3f} "
              f"+- {f3.accel_bias_sigma_mps2[1] / MG:.3f} mg; level error "
              f"{err[0]:+.4f} {err[1]:+.4f} deg")


def _tilt_steps(seed, nab, lat, h, duration=300.0, rate=100.0):
    """Exact increments of a base that steps between tilts (8 smoothed steps of a few
    0.1 deg) with a small rocking, at heading 90.6 deg; white sensor noise; bias ``nab``."""
    rng = np.random.default_rng(seed)
    g = float(gravity(lat, h))
    n = int(duration * rate)
    t = np.arange(n + 1) / rate
    ang = np.zeros((n + 1, 3))
    for ts in np.sort(rng.uniform(10, duration - 10, 8)):
        step = np.radians([0.1, -0.2, 0.015]) * rng.normal(size=3)
        ang += step[None, :] * 0.5 * (1 + np.tanh((t[:, None] - ts) / 0.3))
    ang += np.radians(0.003) * np.sin(2 * np.pi * np.array([0.31, 0.47, 0.23]) * t[:, None])
    c_nb = rot.euler_to_mat_nb(math.radians(0.8), math.radians(0.32),
                               math.radians(90.6)) @ rot.rotvec_to_mat(ang)
    c_bn = np.swapaxes(c_nb[:-1], 1, 2)
    dth = rot.mat_to_rotvec(c_bn @ c_nb[1:]) + c_bn @ omega_ie_n(lat) / rate
    dv = c_bn @ np.array([0.0, 0.0, g]) / rate
    dth += rng.normal(0, ARW / math.sqrt(rate), dth.shape)
    dv += nab / rate + rng.normal(0, VRW / math.sqrt(rate), dv.shape)
    return t[1:], dth, dv, c_nb[-1]


if __name__ == "__main__":
    main()
