"""Information bound of SINS/LDV navigation on the drives of ``nav_monte_carlo.py`` (issue 9).

    python benchmarks/nav_bound.py [--runs 8] [--rows a,b] [--imu residual] [--samples 200]
                                   [--r-scale 1.0]

What it computes
----------------
For each drive (the same simulator call as ``benchmarks/nav_monte_carlo.py``'s ``_drive``,
seed = run number), the best horizontal position accuracy any estimator of the
*linearised* problem can reach: the Kalman filter covariance (causal) and the RTS
smoother covariance (non-causal) of the project's ``beam20`` error model
(:func:`nav.error_model.system_matrix`, :func:`nav.error_model.discretize`) and of its
measurement models (:mod:`nav.measurements`: LDV beam, non-holonomic constraints, ZUPT at
stand-stills) evaluated on the TRUE trajectory and with the TRUE IMU statistics (the
datasheet 1-sigma values the realisation was drawn from: ARW, VRW, turn-on biases as random
constants, no inflation, no bias instability unless the preset has one).  For a linear
Gaussian problem the Kalman filter's covariance is the posterior Cramer-Rao bound (PCRB)
of the causal estimation problem, and the RTS smoother's covariance is the PCRB of the
fixed-interval one: the information recursion of P. Tichavsky, C. H. Muravchik and
A. Nehorai, "Posterior Cramer-Rao bounds for discrete-time nonlinear filtering", IEEE
Trans. Signal Processing 46(5), 1998, reduces to the Riccati recursion when evaluated
along the true trajectory with the Jacobians of the true model (their sec. III, linear
Gaussian case; the Jacobians here are taken at the truth, not averaged over it, i.e. the
bound of the linearised problem).

Expected maximum error
----------------------
The targets are on the *maximum* over the drive of the horizontal error, whose
distribution depends on the error's correlation in time, not only on its per-epoch
sigma.  The bound's errors are therefore simulated: ``--samples`` error histories per
drive of the linear-Gaussian model (initial error from P0, process noise from each epoch's
Q, measurement noise from R) run through the optimal filter's gains and the RTS
smoother's gains (``e_k|k = (I - K H) e_k|k-1 - K v``, ``e_k|N = e_k|k + A_k (e_k+1|N -
e_k+1|k)``), and the max of ``|(dE, dN)|`` is taken per history.  Printed per row: the
median (over drives and histories) of that max for the filter and the smoother, the
median final horizontal sigma, and the closed-form floors of the brief: gyrocompassing
heading ``ARW / (Omega cos L sqrt(T))`` after the stand-still and after the whole drive,
the east-gyro-bias heading floor ``eps / (Omega cos L)``, and these times the distance.

Also printed: the filter *tuned from the datasheet* (:func:`nav.navigate.tuning_from_imu_spec`,
as the navigator is) run on the same linearised problem, its gains and its smoother's
gains on errors drawn from the true statistics: its median max errors and its final
horizontal sigma as claimed, as actually achieved (the exact error covariance of a
mistuned filter) and as the bound's.  The gap between that and a Monte Carlo of the real
navigator is what linearisation, implementation and modelling cost.

Runtime: about 12 s per drive on a quiet machine (``--runs 8 --rows a,b``: 3-4 min; 9 min
at a load of 6); ``--runs 2 --samples 100`` for a quick look.

The LDV and NHC noise are the filter's own models (``NavOptions`` defaults, the track's
per-frame sigma); the bound hardly depends on them (``--r-scale`` multiplies all R to
show it): the heading, which carries the position error, is limited by the gyros.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import types

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

ROWS = {"a": "clean", "b": "real vehicle"}
#: the issue's targets (median max horizontal error) and its measured figures (8 runs)
TARGETS = {"filt": 4.0, "smooth": 2.0}
MEASURED_ISSUE9 = {"filt": 8.9, "smooth": 8.6}
_DEG = math.pi / 180.0
_ARCSEC = _DEG / 3600.0


def true_tuning(spec, base):
    """FilterTuning with the datasheet values the IMU realisation was drawn from.

    ``base`` supplies the LDV priors (the navigator's uninformative ones); every random
    walk absent from the truth is set to a negligible floor (1e-12 of the unit) so the
    covariance stays positive definite for the smoother.
    """
    import dataclasses

    g_b = max(max(abs(x) for x in spec.gyro_bias_dph), spec.gyro_bias_sigma_dph)
    a_b = max(max(abs(x) for x in spec.accel_bias_mg), spec.accel_bias_sigma_mg)
    return dataclasses.replace(
        base, arw_deg_rt_h=spec.gyro_arw_dpsh, vrw_mps_rt_h=max(spec.accel_vrw_mpspsh, 1e-7),
        gyro_bias_deg_h=g_b, gyro_bias_instability_deg_h=max(spec.gyro_instability_dph, 1e-12),
        gyro_bias_tau_s=spec.gyro_corr_s, accel_bias_mg=a_b,
        accel_bias_instability_mg=max(spec.accel_instability_mg, 1e-12),
        accel_bias_tau_s=spec.accel_corr_s, ldv_scale_rw=1e-12, ldv_angle_rw=1e-12,
        ldv_latency_rw=1e-12)


def true_parameters(d):
    """LDV scale error, the yaw and pitch of the direction of motion in b (rad: the
    median over the moving samples of the truth's body velocity), the LDV's true mount
    pitch, its absolute latency (s) and lever arm (m): where the Jacobians are taken."""
    ta = d.truth_attrs
    vb = np.asarray(d.truth["vel_body_mps"], float)
    mv = np.linalg.norm(vb, axis=1) > 1.0
    yaw = float(np.median(np.arctan2(vb[mv, 0], vb[mv, 1]))) if mv.any() else 0.0
    pv = float(np.median(np.arctan2(vb[mv, 2], np.hypot(vb[mv, 0], vb[mv, 1])))) \
        if mv.any() else 0.0
    return dict(scale=float(ta.get("ldv_scale_error", 0.0)), yaw=yaw,
                pitch=math.radians(float(ta.get("ldv_mount_pitch_true_deg", 0.0))),
                veh_pitch=pv, latency=float(ta.get("ldv_latency_true_s",
                                                   d.ldv_latency_s or 0.0)),
                lever=np.asarray(ta.get("ldv_lever_arm_true_m", np.zeros(3)), float))


def _truth_arrays(d):
    """Truth at its own rate: t, lat, h (rad, m), ENU velocity, C_b^n, quaternions,
    specific force in n (from the velocity: ``dv/dt + (2 w_ie + w_en) x v - g^n``) and
    the body rate over the earth (from successive attitudes)."""
    from nav import earth
    from nav import rotations as rot

    tr = d.truth
    t = np.asarray(tr["t"], float)
    lat = np.radians(tr["lla"][:, 0])
    h = tr["lla"][:, 2]
    v = np.asarray(tr["vel_enu"], float)
    att = np.radians(tr["att_deg"])
    c = rot.euler_to_mat_nb(att[:, 0], att[:, 1], att[:, 2])
    q = rot.mat_to_quat(c)
    vdot = np.gradient(v, t, axis=0, edge_order=2)
    w = 2.0 * earth.omega_ie_n(lat) + earth.omega_en_n(lat, h, v)
    f_n = vdot + np.cross(w, v) - earth.gravity_n(lat, h)
    dc = np.einsum("kji,kjl->kil", c[:-1], c[1:])            # C_b(k+1)^b(k)
    om = rot.mat_to_rotvec(dc) / np.diff(t)[:, None]
    om = np.vstack([om[:1], om])
    return dict(t=t, lat=lat, h=h, v=v, c=c, q=q, f_n=f_n, om=om,
                speed=np.asarray(tr["speed_mps"], float))


def bound_run(d, tuning, opts, *, r_scale=1.0, samples=200, rng=None, true_params=None,
              filter_tuning=None, p_override=None):
    """Covariance (filter and RTS smoother) of the linearised problem along the truth.

    Parameters
    ----------
    d : nav.drive.Drive
        A simulated drive (with its truth).
    tuning : nav.filter.FilterTuning
        The true statistics (the model the errors are drawn from).
    opts : nav.options.NavOptions
        Measurement noise models (LDV, NHC, ZUPT) and the epoch interval.
    r_scale : float
        Multiplies every measurement variance.
    samples : int
        Error histories simulated.
    true_params : dict, optional
        Where the Jacobians are taken (:func:`true_parameters`).
    filter_tuning : FilterTuning, optional
        Also evaluate a filter *tuned* with these statistics (its gains and its smoother's
        gains) on errors drawn from ``tuning``: the loss from mistuning alone, on the
        same linearised problem.
    p_override : (float, ndarray (n, n)), optional
        Replace every recursion's covariance by this one after the update of the epoch
        ending at that time (s; a diagnostic: e.g. the navigator's own covariance at the
        start of motion).

    Returns
    -------
    dict
        ``t`` (s), ``sig_f``/``sig_s`` (N, 2) horizontal sigmas E, N (m), ``hdg_f``/
        ``hdg_s`` heading sigma (rad), ``max_f``/``max_s`` (samples,) simulated max
        horizontal error (m), ``fin_f``/``fin_s`` final horizontal error (samples,),
        ``hdg_err_f`` (N, samples) heading error histories of the filter (rad), and
        ``check`` the largest relative deviation of the simulated filter errors' variance
        from the covariance's (a self-check of the simulation, should be ~1/sqrt(samples)).
        With ``filter_tuning`` also ``mis``: the same keys for the mistuned filter, with
        ``sig_act`` its actual (not claimed) final horizontal sigma E, N (m).
    """
    from nav import earth
    from nav import measurements as ms
    from nav.error_model import BEAM20, discretize, system_matrix
    from nav.navigate import _ldv_frames
    from nav.smoother import rts_smooth

    rng = rng or np.random.default_rng(0)
    lay = BEAM20
    n = lay.n
    tr = _truth_arrays(d)
    t = tr["t"]
    dt_tr = float(np.median(np.diff(t)))
    # epochs of ``update_interval_s`` on the truth grid, sub-steps between truth samples
    n_sub = max(1, int(round(opts.update_interval_s / dt_tr)))
    idx = np.arange(0, len(t), n_sub)
    bounds = t[idx]
    n_ep = len(bounds) - 1
    tunings = [tuning] + ([filter_tuning] if filter_tuning is not None else [])
    nt = len(tunings)
    qcs = [tn.qc(lay) for tn in tunings]
    tp = true_params or {}
    filt = types.SimpleNamespace(layout=lay, ldv_scale=tp.get("scale", 0.0),
                                 ldv_yaw=tp.get("yaw", 0.0), ldv_pitch=tp.get("pitch", 0.0),
                                 ldv_latency=tp.get("latency", 0.0),
                                 veh_pitch=tp.get("veh_pitch", 0.0),
                                 last_f=np.zeros((n, n)), n=n)
    frames = _ldv_frames(d, d.ldv_track, opts)
    theta = float((d.ldv_nominal or {}).get("beam_angle_deg", 60.0))
    beam = ms.LdvBeam(frames.t, frames.speed, frames.sigma, beam_angle_deg=theta,
                      lever_arm_m=tp.get("lever", np.zeros(3)), model_psd=opts.ldv_model_psd)
    nhc = ms.Nhc(sigma_lateral_mps=opts.nhc_sigma_lateral_mps,
                 sigma_vertical_mps=opts.nhc_sigma_vertical_mps,
                 sideslip_deg_per_g=opts.nhc_sideslip_deg_per_g, stride=1)
    zupt = ms.Zupt(sigma_mps=opts.zupt_sigma_mps)
    g_loc = float(earth.gravity(tr["lat"][0], tr["h"][0]))
    static_end = float(d.imu_t[0]) + float(d.init["static_s"])
    # prior: start position and velocity known (the simulator's /init is the truth), attitude
    # uninformative at linearisation scale, sensors and LDV from the tuning
    p0 = []
    for tn in tunings:
        sig0 = {"phi_E": 1 * _DEG, "phi_N": 1 * _DEG, "phi_U": 1 * _DEG,
                "dv_E": 1e-3, "dv_N": 1e-3, "dv_U": 1e-3,
                "dL": 1e-3 / 6.4e6, "dlambda": 1e-3 / 6.4e6, "dh": 1e-3}
        sig0.update(tn.sensor_sigmas(lay))
        p0.append(np.diag([sig0.get(lab, 0.0) ** 2 for lab in lay.labels]))
    ps = [p.copy() for p in p0]
    p_prior = np.empty((nt, n_ep + 1, n, n))
    p_post = np.empty((nt, n_ep + 1, n, n))
    phis = np.empty((n_ep + 1, n, n))
    qs = np.zeros((nt, n_ep + 1, n, n))
    gains = np.zeros((nt, n_ep + 1, n, 3))
    hs = np.zeros((n_ep + 1, 3, n))
    rs = np.zeros((n_ep + 1, 3))
    p_act = p0[0].copy()           # actual error covariance of the last tuning's filter
    for j in range(nt):
        p_prior[j, 0] = p_post[j, 0] = p0[j]
    phis[0] = np.eye(n)
    for e in range(n_ep):
        i0, i1 = idx[e], idx[e + 1]
        sl = slice(i0 + 1, i1 + 1)
        # sub-steps between truth samples (their F at the step end, as the filter does)
        f_mat = system_matrix(tr["lat"][sl], tr["h"][sl], tr["v"][sl], tr["c"][sl],
                              0.5 * (tr["f_n"][sl] + tr["f_n"][i0:i1]), layout=lay)
        tot = None
        for j in range(nt):
            ph, qd = discretize(f_mat, qcs[j], np.diff(t[i0:i1 + 1]))
            tot = np.eye(n)
            qacc = np.zeros((n, n))
            p = ps[j]
            for m_ in range(len(ph)):
                p = ph[m_] @ p @ ph[m_].T + qd[m_]
                qacc = ph[m_] @ qacc @ ph[m_].T + qd[m_]
                tot = ph[m_] @ tot
            ps[j] = 0.5 * (p + p.T)
            qs[j, e + 1], p_prior[j, e + 1] = 0.5 * (qacc + qacc.T), ps[j]
        phis[e + 1] = tot
        if nt > 1:
            p_act = tot @ p_act @ tot.T + qs[0, e + 1]
        filt.last_f = f_mat[-1]
        filt.nav = types.SimpleNamespace(vel_n=tr["v"][i1])
        ctx = ms.EpochContext(bounds[e], bounds[e + 1], t[i0:i1 + 1], tr["v"][i0:i1 + 1],
                              tr["q"][i0:i1 + 1], tr["om"][i0:i1 + 1], filt, g_loc,
                              vertical_aided=True)
        if bounds[e + 1] <= static_end + 1e-9:
            mlist = [zupt.measure(ctx)]
        else:
            mlist = [beam.measure(ctx), nhc.measure(ctx)]
        mlist = [m for m in mlist if m is not None]
        if mlist:
            h = np.vstack([m.h for m in mlist])
            r = np.concatenate([np.diag(m.r) for m in mlist]) * r_scale
            m_ = len(r)
            hs[e + 1, :m_], rs[e + 1, :m_] = h, r
            for j in range(nt):
                p = ps[j]
                s = h @ p @ h.T + np.diag(r)
                k = np.linalg.solve(s, h @ p).T
                ikh = np.eye(n) - k @ h
                ps[j] = ikh @ p @ ikh.T + (k * r) @ k.T
                ps[j] = 0.5 * (ps[j] + ps[j].T)
                gains[j, e + 1, :, :m_] = k
            if nt > 1:
                p_act = ikh @ p_act @ ikh.T + (k * r) @ k.T
        if p_override is not None and abs(bounds[e + 1] - p_override[0]) < 1e-6:
            ps = [np.array(p_override[1], float) for _ in range(nt)]
            p_act = ps[0].copy()
        for j in range(nt):
            p_post[j, e + 1] = ps[j]
    # horizontal metres per radian of dL / dlambda along the truth at the epoch ends
    te = bounds
    lat_e = np.interp(te, t, tr["lat"])
    h_e = np.interp(te, t, tr["h"])
    r_m, r_n = earth.radii(lat_e)
    m_e = (r_n + h_e) * np.cos(lat_e)
    m_n = r_m + h_e
    i_l, i_lam, i_u = lay.index("dL"), lay.index("dlambda"), lay.index("phi_U")

    def hsig(pp):
        return np.column_stack([np.sqrt(pp[:, i_lam, i_lam]) * m_e,
                                np.sqrt(pp[:, i_l, i_l]) * m_n])

    def one(j):
        zeros = np.zeros((n_ep + 1, n))
        sm = rts_smooth(zeros, p_post[j], zeros, p_prior[j], phis)
        o = dict(t=te, sig_f=hsig(p_post[j]), sig_s=hsig(sm.p), p_post=p_post[j],
                 hdg_f=np.sqrt(p_post[j, :, i_u, i_u]), hdg_s=np.sqrt(sm.p[:, i_u, i_u]))
        sub = np.random.default_rng(rng.integers(2**32))
        o.update(_simulate_errors(p_post[j], p_prior[j], phis, gains[j], hs, rs, m_e, m_n,
                                  i_l, i_lam, i_u, samples, sub, p0_true=p0[0], q_true=qs[0]))
        return o

    out = one(0)
    if nt > 1:
        out["mis"] = one(1)
        out["mis"]["sig_act"] = np.array([math.sqrt(p_act[i_lam, i_lam]) * m_e[-1],
                                          math.sqrt(p_act[i_l, i_l]) * m_n[-1]])
    dist = float(np.trapezoid(tr["speed"], t))
    out.update(distance_m=dist, lat=float(tr["lat"][0]), static_s=float(d.init["static_s"]),
               duration_s=float(t[-1] - t[0]))
    return out


def _sqrtm_psd(a):
    w, v = np.linalg.eigh(0.5 * (a + a.T))
    return v * np.sqrt(np.maximum(w, 0.0))


def _simulate_errors(p_post, p_prior, phis, gains, hs, rs, m_e, m_n, i_l, i_lam, i_u,
                     samples, rng, *, p0_true, q_true):
    """Error histories of a filter (gains ``gains``) and of its RTS smoother (gains from its
    ``p_post``, ``p_prior``) on the linear-Gaussian model whose initial error and process
    noise are ``p0_true`` and ``q_true`` (the optimal filter when they are its own)."""
    n_ep1, n = p_post.shape[:2]
    ns = samples
    ef = np.empty((n_ep1, n, ns), dtype=np.float32)
    ep = np.empty((n_ep1, n, ns), dtype=np.float32)
    e = _sqrtm_psd(p0_true) @ rng.standard_normal((n, ns))
    ep[0] = ef[0] = e
    for k in range(1, n_ep1):
        e = phis[k] @ e + _sqrtm_psd(q_true[k]) @ rng.standard_normal((n, ns))
        ep[k] = e
        if np.any(rs[k] > 0):
            v = np.sqrt(rs[k])[:, None] * rng.standard_normal((3, ns))
            e = e - gains[k] @ (hs[k] @ e) + gains[k] @ v
        ef[k] = e
    # RTS on the errors, with the smoother's gains A_k = P_k|k Phi^T P_k+1|k^-1
    es = ef[-1].astype(float)
    hor_s = np.empty((n_ep1, ns))
    hor_s[-1] = np.hypot(es[i_lam] * m_e[-1], es[i_l] * m_n[-1])
    for k in range(n_ep1 - 2, -1, -1):
        pp = 0.5 * (p_prior[k + 1] + p_prior[k + 1].T)
        a = np.linalg.solve(pp, phis[k + 1] @ p_post[k]).T
        es = ef[k] + a @ (es - ep[k + 1])
        hor_s[k] = np.hypot(es[i_lam] * m_e[k], es[i_l] * m_n[k])
    hor_f = np.hypot(ef[:, i_lam, :] * m_e[:, None], ef[:, i_l, :] * m_n[:, None])
    var_f = np.var(ef[-1].astype(float), axis=1)
    dg = np.diagonal(p_post[-1])
    sel = dg > 1e-6 * np.diagonal(p_prior[0]).clip(1e-300)
    check = float(np.max(np.abs(var_f[sel] / dg[sel] - 1.0)))
    return dict(max_f=hor_f.max(0), max_s=hor_s.max(0), fin_f=hor_f[-1], fin_s=hor_s[-1],
                argmax_s=np.argmax(hor_s, 0) / (n_ep1 - 1), check=check,
                hdg_err_f=ef[:, i_u, :].astype(float))


def closed_form(spec, lat, static_s, duration_s, distance_m):
    """The brief's floors: gyrocompass heading (ARW) and east-bias heading (rad), and m."""
    from nav.earth import OMEGA_IE

    arw = spec.gyro_arw_dpsh * _DEG / 60.0
    oc = OMEGA_IE * math.cos(lat)
    eps = max(max(abs(x) for x in spec.gyro_bias_dph), spec.gyro_bias_sigma_dph) * _DEG / 3600
    h_static = arw / (oc * math.sqrt(static_s))
    h_drive = arw / (oc * math.sqrt(duration_s))
    h_bias = eps / oc
    return dict(h_static=h_static, h_drive=h_drive, h_bias=h_bias,
                h_total=math.hypot(h_drive, h_bias),
                pos_total=math.hypot(h_drive, h_bias) * distance_m)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--seed0", type=int, default=1)
    ap.add_argument("--rows", default="a,b")
    ap.add_argument("--imu", default="residual")
    ap.add_argument("--samples", type=int, default=200, help="error histories per drive")
    ap.add_argument("--r-scale", type=float, default=1.0, help="multiply every R by this")
    ap.add_argument("--duration", type=float, default=None, help="truncate drives, s")
    ap.add_argument("--tuning", choices=("true", "datasheet"), default="true",
                    help="datasheet: the navigator's own tuning (tuning_from_imu_spec) instead "
                         "of the true statistics, to compare with its reported sigmas")
    ap.add_argument("--no-mistuned", action="store_true",
                    help="skip the datasheet-tuned filter on the true statistics")
    args = ap.parse_args()
    from nav_monte_carlo import _drive

    from nav.navigate import NavOptions, tuning_from_imu_spec
    from nav.sim.imu import imu_preset

    spec = imu_preset(args.imu)
    opts = NavOptions()
    tun = ds_tun = tuning_from_imu_spec(spec)
    if args.tuning == "true":
        tun = true_tuning(spec, tun)
    mis = None if (args.no_mistuned or args.tuning != "true") else ds_tun
    t_start = time.perf_counter()
    print(f"PCRB of the linearised problem along the truth, IMU {args.imu} ({args.tuning} "
          f"statistics: "
          f"ARW {spec.gyro_arw_dpsh:g} deg/sqrt(h), gyro bias 1-sigma "
          f"{tun.gyro_bias_deg_h:g} deg/h, accel bias {tun.accel_bias_mg:g} mg), "
          f"{args.runs} drives per row, {args.samples} error histories each, R x {args.r_scale:g}")
    for row in args.rows.split(","):
        res = []
        for k in range(args.runs):
            seed = args.seed0 + k
            t0 = time.perf_counter()
            d = _drive(args.imu, row, seed, args.duration)
            t1 = time.perf_counter()
            tp = true_parameters(d)
            b = bound_run(d, tun, opts, r_scale=args.r_scale, samples=args.samples,
                          rng=np.random.default_rng(1000 + seed), true_params=tp,
                          filter_tuning=mis)
            b["seed"] = seed
            res.append(b)
            print(f"  row {row} seed {seed}: {b['distance_m'] / 1e3:.1f} km, final sigma E/N "
                  f"filt {b['sig_f'][-1, 0]:.2f}/{b['sig_f'][-1, 1]:.2f} m, heading sigma "
                  f"start of motion {_hdg_at(b, b['static_s']) / _ARCSEC:.1f}\" (smoothed "
                  f"{_hdg_at(b, b['static_s'], 's') / _ARCSEC:.1f}\"), end "
                  f"{b['hdg_f'][-1] / _ARCSEC:.1f}\"; median max filt "
                  f"{np.median(b['max_f']):.2f} m, smooth {np.median(b['max_s']):.2f} m "
                  f"(sim {t1 - t0:.1f} s, bound {time.perf_counter() - t1:.1f} s, "
                  f"var check {b['check']:.2f})", flush=True)
        mf = np.concatenate([b["max_f"] for b in res])
        msm = np.concatenate([b["max_s"] for b in res])
        ff = np.concatenate([b["fin_f"] for b in res])
        at_end = np.mean(np.concatenate([b["argmax_s"] for b in res]) > 0.99)
        cf = closed_form(spec, res[0]["lat"], res[0]["static_s"], res[0]["duration_s"],
                         float(np.median([b["distance_m"] for b in res])))
        print(f"row {row} ({ROWS.get(row, row)}), {len(res)} drives, "
              f"{np.median([b['distance_m'] for b in res]) / 1e3:.1f} km median:")
        print(f"  bound: median max horizontal error  filtered {np.median(mf):5.2f} m "
              f"(95% {np.percentile(mf, 95):.2f})   smoothed {np.median(msm):5.2f} m "
              f"(95% {np.percentile(msm, 95):.2f})   [targets {TARGETS['filt']:g} / "
              f"{TARGETS['smooth']:g} m; issue 9 measured {MEASURED_ISSUE9['filt']} / "
              f"{MEASURED_ISSUE9['smooth']} m]")
        print(f"  bound: median final horizontal error {np.median(ff):.2f} m (filter = smoother "
              f"at the last epoch); smoother's max at the last 1 % of the drive in "
              f"{100 * at_end:.0f} % of histories; P(max filt <= 4 m) "
              f"{np.mean(mf <= 4):.2f}, P(max smooth <= 2 m) {np.mean(msm <= 2):.2f}")
        h0f = np.median([_hdg_at(b, b["static_s"]) for b in res]) / _ARCSEC
        h0s = np.median([_hdg_at(b, b["static_s"], "s") for b in res]) / _ARCSEC
        h1 = np.median([b["hdg_f"][-1] for b in res]) / _ARCSEC
        print(f"  bound: heading sigma at start of motion {h0f:.1f}\" (smoothed {h0s:.1f}\"), "
              f"at the end {h1:.1f}\"")
        if mis is not None:
            mm = [b["mis"] for b in res]
            mf2 = np.concatenate([b["max_f"] for b in mm])
            ms2 = np.concatenate([b["max_s"] for b in mm])
            claim = np.median([np.hypot(*b["sig_f"][-1]) for b in mm])
            act = np.median([np.hypot(*b["sig_act"]) for b in mm])
            opt = np.median([np.hypot(*b["sig_f"][-1]) for b in res])
            print(f"  datasheet-tuned filter (tuning_from_imu_spec) on the same linearised "
                  f"problem: median max filtered {np.median(mf2):5.2f} m, smoothed "
                  f"{np.median(ms2):5.2f} m; final horizontal sigma claimed {claim:.2f} m, "
                  f"actual {act:.2f} m, optimal {opt:.2f} m (RSS of E, N)")
        print(f"  closed form: ARW heading after {res[0]['static_s']:.0f} s "
              f"{cf['h_static'] / _ARCSEC:.1f}\", after {res[0]['duration_s']:.0f} s "
              f"{cf['h_drive'] / _ARCSEC:.1f}\"; east-bias floor {cf['h_bias'] / _ARCSEC:.1f}\"; "
              f"RSS {cf['h_total'] / _ARCSEC:.1f}\" x distance = {cf['pos_total']:.2f} m "
              f"(1-sigma cross-track of a constant heading error)")
    print(f"total {time.perf_counter() - t_start:.0f} s (load {os.getloadavg()[0]:.1f})")


def _hdg_at(b, t_rel, which="f"):
    i = min(np.searchsorted(b["t"] - b["t"][0], t_rel + 1.0), len(b["t"]) - 1)
    return float(b["hdg_" + which][i])


if __name__ == "__main__":
    main()
