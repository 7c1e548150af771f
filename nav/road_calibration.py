"""Road calibration of the LDV from a drive: ``ldv calibrate road``.

Three methods, all on top of :mod:`calib.road` (which works on arrays):

``analytic``
    The drive is navigated (SINS/LDV, nominal or prior LDV parameters) to get the
    attitude C_b^n; the attitude is propagated at the IMU rate between the 1 s epochs
    and sampled at the LDV frames; LDV dead reckoning is compared with the GNSS
    trajectory over segments (trajectory similarity, Gao et al., IEEE TIM 66(8),
    1994-2003, 2017; see :func:`calib.road.analytic_road_calibration`).  Everything
    is expressed in one fixed tangent (ENU) frame at the start of the drive, so the
    earth's curvature over a long drive does not leak into the mount angles.  The INS
    heading and level errors enter the mount yaw and pitch one for one.
``filter`` (default)
    The analytic result initialises the LDV states of the navigation filter
    (:mod:`nav.filter`, extended 18-state layout with scale and mount yaw/pitch), which
    then runs the whole drive with LDV velocity updates *and* GNSS position updates
    (:func:`nav.aiding.gnss_position_update`).  GNSS positions observe the INS heading
    and tilt errors (through the velocity errors they cause), the LDV updates observe
    the mount relative to the INS attitude, so the filter separates what the analytic
    method can only see as a sum.  The estimates at the end of the drive, with the
    filter's 1-sigma, are the calibration; their history is the convergence.
``self``
    No GNSS: the INS alone after the static fine alignment is the reference over the
    first ``self_window_s`` of driving (pure inertial navigation, whose errors are
    small for minutes).  Dead reckoning and INS positions share the INS heading error,
    which cancels in the mount yaw; the level error (accelerometer bias / g) does not
    cancel in the mount pitch, and scale is limited by the INS velocity error growth.

Every result is the spec's calibration JSON: ``scale_error`` relative to the drive's
nominal parameters, ``mount_yaw_deg``/``mount_pitch_deg`` absolute.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from calib.road import RoadResult, analytic_road_calibration
from ldvsig.errors import InputError
from ldvsig.ldv_params import Calibration, nominal_scale_factor

from . import aiding
from . import rotations as rot
from .earth import enu_offset_m, mat_en, radii

__all__ = ["RoadCalibration", "GnssPositionAiding", "calibrate_road", "calibrate_road_file",
           "attitude_at",
           "tangent_frame_attitude", "METHODS"]

METHODS = ("analytic", "filter", "self")
_DEG = math.pi / 180.0
_ARCSEC = _DEG / 3600.0


@dataclasses.dataclass(frozen=True)
class RoadCalibration:
    """Outcome of :func:`calibrate_road`.

    Attributes
    ----------
    calibration : ldvsig.ldv_params.Calibration
        The result (what is written as JSON).
    method : str
    analytic : calib.road.RoadResult or None
        The analytic (or self-contained) segment estimates.
    convergence_t : ndarray, shape (k,)
        Times of the convergence history, s.
    convergence : ndarray, shape (k, 3)
        Scale error, mount yaw and mount pitch corrections (rad, vs nominal) against time.
    convergence_sigma : ndarray, shape (k, 3)
    truth : dict
        True values from /truth attrs of simulated drives (empty otherwise).
    """

    calibration: Calibration
    method: str
    analytic: RoadResult | None
    convergence_t: np.ndarray
    convergence: np.ndarray
    convergence_sigma: np.ndarray
    truth: dict


# ------------------------------------------------------------------------------------------
# attitude at the LDV frames, in a fixed tangent frame
# ------------------------------------------------------------------------------------------
def attitude_at(drive, result, t):
    """INS attitude C_b^n at times ``t``, propagated at the IMU rate between nav epochs.

    Between two epochs t_k < t_{k+1} of ``result`` the body rotation is the sum of the
    bias-compensated gyro increments, C(t) = C_k Exp(sum (dtheta - eps_k dt)); the
    mismatch with C_{k+1} (earth and transport rate, the filter's correction, the
    summation's commutation error) is spread linearly over the epoch.

    Parameters
    ----------
    drive : nav.drive.Drive
    result : nav.result.NavResult
    t : array_like, shape (n,)
        Times, s (clipped to the result's span).

    Returns
    -------
    ndarray, shape (n, 3, 3)
    """
    t = np.clip(np.asarray(t, float), result.t[0], result.t[-1])
    att = np.radians(result.att_deg)
    c_k = rot.euler_to_mat_nb(att[:, 0], att[:, 1], att[:, 2])
    bias = (result.gyro_bias_radps if result.gyro_bias_radps is not None
            else np.zeros((len(result.t), 3)))
    ti = drive.imu_t
    dti = drive.imu_dt
    # bias of the epoch each IMU sample belongs to: (t_k, t_{k+1}]
    ki = np.clip(np.searchsorted(result.t, ti, side="left") - 1, 0, len(result.t) - 2)
    inc = drive.dtheta - bias[ki] * dti[:, None]
    s_imu = np.vstack([np.zeros((1, 3)), np.cumsum(inc, axis=0)])
    t_imu = np.concatenate([[ti[0] - dti[0]], ti])

    def s_at(tq):
        return np.column_stack([np.interp(tq, t_imu, s_imu[:, j]) for j in range(3)])

    s_ep = s_at(result.t)
    kq = np.clip(np.searchsorted(result.t, t, side="left") - 1, 0, len(result.t) - 2)
    # end-of-epoch mismatch rotation (n frame)
    r_end = rot.rotvec_to_mat(s_ep[1:] - s_ep[:-1])
    pred_end = c_k[:-1] @ r_end
    m = rot.mat_to_rotvec(c_k[1:] @ np.transpose(pred_end, (0, 2, 1)))
    span = np.maximum(result.t[1:] - result.t[:-1], 1e-9)
    alpha = np.clip((t - result.t[kq]) / span[kq], 0.0, 1.0)
    r_q = rot.rotvec_to_mat(s_at(t) - s_ep[kq])
    return rot.rotvec_to_mat(alpha[:, None] * m[kq]) @ c_k[kq] @ r_q


def tangent_frame_attitude(mat_nb, lat, lon, lat0, lon0):
    """C_b^t = C_e^t C_n^e C_b^n: attitude in the fixed ENU tangent frame at (lat0, lon0).

    Parameters
    ----------
    mat_nb : ndarray, shape (n, 3, 3)
    lat, lon : ndarray, shape (n,)
        Positions of the samples, rad.
    lat0, lon0 : float
        Tangent point, rad.
    """
    c_te = mat_en(lat0, lon0)
    c_ne = np.transpose(mat_en(lat, lon), (0, 2, 1))
    return np.einsum("ij,njk,nkl->nil", c_te, c_ne, mat_nb)


def _truth_of(drive):
    a = getattr(drive, "truth_attrs", None) or {}
    out = {}
    for k in ("ldv_scale_error", "ldv_mount_yaw_rad", "ldv_mount_pitch_rad",
              "ldv_mount_yaw_true_deg", "ldv_mount_pitch_true_deg"):
        if k in a:
            out[k] = float(np.asarray(a[k]))
    return out


def _nominal(drive, track):
    nom = drive.ldv_nominal or {}
    yaw0 = float(nom.get("mount_yaw_deg", 0.0)) * _DEG
    pitch0 = float(nom.get("mount_pitch_deg", 0.0)) * _DEG
    wl = float(nom.get("wavelength_m", track.wavelength_m))
    th = float(nom.get("beam_angle_deg", track.beam_angle_deg))
    k0 = nominal_scale_factor(wl, th) if (math.isfinite(wl) and math.isfinite(th)) else None
    return yaw0, pitch0, k0


def _prior(calibration, drive, k0):
    """Prior (scale error, yaw, pitch) from a calibration, None entries where not given."""
    if calibration is None:
        return None, None, None
    e = float(calibration.scale_error)
    if e == 0.0 and calibration.scale_factor_mps_per_hz and k0:
        e = k0 / calibration.scale_factor_mps_per_hz - 1.0
    y = None if calibration.mount_yaw_deg is None else calibration.mount_yaw_deg * _DEG
    p = None if calibration.mount_pitch_deg is None else calibration.mount_pitch_deg * _DEG
    return e, y, p


def _gnss(drive, gnss_sigma_m):
    if drive.gnss_t is None or drive.gnss_lla is None or len(drive.gnss_t) < 3:
        raise InputError("the drive has no GNSS reference (needed by the analytic and filter "
                         "methods; use --method self)", path=drive.path, field="/gnss")
    if gnss_sigma_m is not None:
        if not (math.isfinite(gnss_sigma_m) and gnss_sigma_m > 0):
            raise InputError("must be positive", field="--gnss-sigma", value=gnss_sigma_m)
        sig = np.full(len(drive.gnss_t), float(gnss_sigma_m))
    elif drive.gnss_sigma_m is not None:
        sig = np.asarray(drive.gnss_sigma_m, float)
    else:
        raise InputError("the drive states no GNSS sigma: give --gnss-sigma", path=drive.path,
                         field="/gnss/sigma_m")
    return np.asarray(drive.gnss_t, float), np.asarray(drive.gnss_lla, float), sig


def _frames(drive, track, result):
    """Valid-or-not LDV frames inside the navigated span after the stand-still."""
    t = track.t
    t_move = float(drive.imu_t[0]) + float(drive.init["static_s"])
    sel = (t > max(result.t[0], t_move)) & (t < result.t[-1])
    if sel.sum() < 10:
        raise InputError("no LDV frames after the initial stand-still", path=drive.path,
                         field="/ldv/t")
    return sel


def _analytic(drive, track, result, *, ref_t, ref_lla, ref_sigma, yaw0, pitch0, segment_s,
              min_distance_m, t_end=None, method="analytic", estimate_pitch=True,
              progress=False):
    sel = _frames(drive, track, result)
    tf = track.t[sel]
    c_nb = attitude_at(drive, result, tf)
    lat = np.radians(np.interp(tf, result.t, result.lla_deg[:, 0]))
    lon = np.radians(np.interp(tf, result.t, result.lla_deg[:, 1]))
    lla0 = np.array([drive.init["lat_deg"], drive.init["lon_deg"], drive.init["height_m"]])
    c_tb = tangent_frame_attitude(c_nb, lat, lon, math.radians(lla0[0]), math.radians(lla0[1]))
    pos = enu_offset_m(lla0, ref_lla)
    v = track.velocity_mps[sel]
    valid = track.valid[sel] & np.isfinite(v)
    frame_s = 1.0 / track.rate_hz if (math.isfinite(track.rate_hz) and track.rate_hz > 0) \
        else None
    return analytic_road_calibration(tf, v, c_tb, ref_t, pos, mount_yaw_rad=yaw0,
                                     mount_pitch_rad=pitch0, valid=valid, sigma_ref_m=ref_sigma,
                                     segment_s=segment_s, min_distance_m=min_distance_m,
                                     t_end=t_end, frame_s=frame_s, method=method,
                                     estimate_pitch=estimate_pitch, progress=progress)


# ------------------------------------------------------------------------------------------
# the filter with GNSS position updates
# ------------------------------------------------------------------------------------------
class GnssPositionAiding:
    """GNSS position updates as an ``extra_updates`` hook of :func:`nav.navigate.navigate`.

    At each epoch end after ``t_from`` the nearest GNSS fix within half an update
    interval is used; the INS position is carried back to the fix time along its
    velocity, and :func:`nav.aiding.gnss_position_update` gives ``(z, H, R)``.

    Parameters
    ----------
    t, lat, lon, h, sigma_m : ndarray, shape (K,)
        Fix times (s), latitude and longitude (rad), height (m) and 1-sigma (m).
    t_from : float
        No updates at or before this time (the stand-still), s.
    max_dt_s : float
        Largest fix-to-epoch time difference used, s.
    """

    name = "gnss_position"

    def __init__(self, t, lat, lon, h, sigma_m, *, t_from, max_dt_s):
        self.t, self.lat, self.lon, self.h = (np.asarray(v, float) for v in (t, lat, lon, h))
        self.sigma_m = np.asarray(sigma_m, float)
        self.t_from = float(t_from)
        self.max_dt_s = float(max_dt_s)

    def __call__(self, nav, layout):
        t_g = self.t
        if nav.t <= self.t_from:
            return None
        j = int(np.searchsorted(t_g, nav.t))
        cand = [i for i in (j - 1, j) if 0 <= i < len(t_g)]
        if not cand:
            return None
        i = min(cand, key=lambda i: abs(t_g[i] - nav.t))
        dt = float(nav.t - t_g[i])
        if abs(dt) > self.max_dt_s:
            return None
        r_m, r_n = radii(nav.lat)
        ve, vn, vu = nav.vel_n
        lat = nav.lat - vn * dt / (r_m + nav.h)
        lon = nav.lon - ve * dt / ((r_n + nav.h) * math.cos(nav.lat))
        h = nav.h - vu * dt
        return aiding.gnss_position_update(layout, lat, lon, h, self.lat[i], self.lon[i],
                                           self.h[i], sigma_m=float(self.sigma_m[i]))


def _filter_refine(drive, options, ldv0, ldv_sig, gnss, *, progress=False):
    """Static alignment + SINS/LDV + GNSS run; returns per-epoch (t, ldv, sig) and stats.

    :func:`nav.navigate.navigate` (extended18, static alignment) with the GNSS fixes as
    an ``extra_updates`` hook, started from ``ldv0`` with the LDV 1-sigma ``ldv_sig``.
    """
    from .navigate import navigate

    o = dataclasses.replace(options, mode="ins+ldv", layout="extended18", smooth=False,
                            in_motion=False)
    tn = dataclasses.replace(o.tuning, ldv_scale_sigma=ldv_sig[0],
                             ldv_yaw_sigma_deg=math.degrees(ldv_sig[1]),
                             ldv_pitch_sigma_deg=math.degrees(ldv_sig[2]))
    o = dataclasses.replace(o, tuning=tn, vertical=o.vertical or "free")
    static_s = float(drive.init["static_s"])
    if static_s < 30.0:
        raise InputError("the filter method needs a stand-still of at least 30 s for the "
                         "static alignment", path=drive.path, field="/init@static_s",
                         value=static_s)
    t_g, lla_g, sig_g = gnss
    hook = GnssPositionAiding(t_g, np.radians(lla_g[:, 0]), np.radians(lla_g[:, 1]),
                              lla_g[:, 2], sig_g, t_from=float(drive.imu_t[0]) + static_s,
                              max_dt_s=0.5 * o.update_interval_s)
    run = navigate(drive, options=o, extra_updates=[hook], ldv_start=ldv0, progress=progress)
    r = run.result
    nom = drive.ldv_nominal or {}
    yaw0 = float(nom.get("mount_yaw_deg", 0.0)) * _DEG
    pitch0 = float(nom.get("mount_pitch_deg", 0.0)) * _DEG
    ldv = np.column_stack([r.ldv_scale_error, r.ldv_mount_yaw_rad + yaw0,
                           r.ldv_mount_pitch_rad + pitch0])
    s3 = np.column_stack([r.ldv_scale_error_sigma, r.ldv_mount_yaw_rad_sigma,
                          r.ldv_mount_pitch_rad_sigma])
    gates = dict(run.stats["gates"])
    g = gates.pop(GnssPositionAiding.name, {"accepted": 0, "rejected": 0})
    stats = {"gates": gates, "gnss": {"accepted": g["accepted"], "rejected": g["rejected"]}}
    return r.t, ldv, s3, stats


# ------------------------------------------------------------------------------------------
# driver
# ------------------------------------------------------------------------------------------
def calibrate_road(drive, *, method="filter", gnss_sigma_m=None, segment_s=600.0,
                   min_distance_m=500.0, self_window_s=120.0, self_segment_s=60.0,
                   calibration=None, options=None, progress=False):
    """Road calibration of a drive (see the module docstring for the methods).

    Parameters
    ----------
    drive : nav.drive.Drive
        Loaded with imu, ldv, init (and gnss for "analytic" and "filter").
    method : {"analytic", "filter", "self"}, keyword-only
    gnss_sigma_m : float, optional, keyword-only
        GNSS 1-sigma per axis, m (default: /gnss/sigma_m).
    segment_s : float, keyword-only
        Segment length of the analytic method, s.
    min_distance_m : float, keyword-only
        Shortest segment used, m.
    self_window_s, self_segment_s : float, keyword-only
        Driving time used by the self-contained method and its segment length, s.
    calibration : ldvsig.ldv_params.Calibration, optional, keyword-only
        Prior calibration: the navigation starts from it instead of the nominal values.
        The result is still relative to the drive's nominal parameters.
    options : nav.navigate.NavOptions, optional, keyword-only
        Navigation options (tuning) for the INS runs.
    progress : bool, keyword-only

    Returns
    -------
    RoadCalibration

    Raises
    ------
    InputError
        No GNSS (analytic, filter), no LDV track, no usable segment, bad options.
    """
    from .navigate import NavOptions, _ldv_track_for, navigate

    if method not in METHODS:
        raise InputError(f"method must be one of {', '.join(METHODS)}", field="--method",
                         value=method)
    for name, v in (("--segment", segment_s), ("--self-window", self_window_s)):
        if not (math.isfinite(v) and v > 0):
            raise InputError("must be positive", field=name, value=v)
    o = options or NavOptions()
    track = _ldv_track_for(drive, options=o)
    yaw0, pitch0, k0 = _nominal(drive, track)
    truth = _truth_of(drive)
    src = str(drive.path or "")
    prior = _prior(calibration, drive, k0)
    if method == "self":
        run = navigate(drive, options=dataclasses.replace(o, mode="ins", smooth=False,
                                                          in_motion=False),
                       calibration=calibration, progress=progress)
        res_ins = run.result
        t_move = float(drive.imu_t[0]) + float(drive.init["static_s"])
        win = (res_ins.t > t_move) & (res_ins.t <= t_move + self_window_s)
        if win.sum() < 10:
            raise InputError("too little driving after the stand-still for the self-contained "
                             "calibration", path=drive.path, field="--self-window",
                             value=self_window_s)
        ps = res_ins.extra.get("pos_sigma_m")
        if ps is not None:
            ref_sig = np.maximum(np.sqrt(0.5 * (ps[win, 0] ** 2 + ps[win, 1] ** 2)), 0.05)
        else:
            ref_sig = np.full(int(win.sum()), 0.5)
        ana = _analytic(drive, track, res_ins, ref_t=res_ins.t[win],
                        ref_lla=res_ins.lla_deg[win], ref_sigma=ref_sig, yaw0=yaw0,
                        pitch0=pitch0, segment_s=self_segment_s,
                        min_distance_m=min(min_distance_m, 100.0),
                        t_end=t_move + self_window_s, method="self", estimate_pitch=False,
                        progress=progress)
        # the INS error is a drift, not white noise: floor the 1-sigma at the INS position
        # 1-sigma at the end of the window over the distance driven
        dist = float(np.sum(ana.segments.distance_m[ana.segments.used]))
        floor = float(ref_sig[-1]) / max(dist, 1.0)
        ana = dataclasses.replace(ana, sigma_scale_error=max(ana.sigma_scale_error, floor),
                                  sigma_dyaw_rad=max(ana.sigma_dyaw_rad, floor))
        cal = ana.to_calibration(k0=k0, source=src, extra={
            "self_window_s": float(self_window_s), "segment_s": float(self_segment_s),
            "reference": "pure INS after static fine alignment (horizontal; pitch not "
                         "estimated)", "ins_position_sigma_end_m": float(ref_sig[-1])})
        cal = _stamp_geometry(cal, track)
        return RoadCalibration(cal, "self", ana, ana.convergence_t, ana.convergence,
                               ana.convergence_sigma, truth)
    gnss = _gnss(drive, gnss_sigma_m)
    run = navigate(drive, options=dataclasses.replace(o, mode="ins+ldv", smooth=False),
                   calibration=calibration, progress=progress)
    ana = _analytic(drive, track, run.result, ref_t=gnss[0], ref_lla=gnss[1], ref_sigma=gnss[2],
                    yaw0=yaw0, pitch0=pitch0, segment_s=segment_s,
                    min_distance_m=min_distance_m, progress=progress)
    # the INS attitude errors enter the mount angles one for one: add the navigation
    # filter's own attitude 1-sigma (mean over the drive) in quadrature
    att_sig = run.result.extra.get("att_sigma_deg")
    if att_sig is not None:
        moving = run.result.t > float(drive.imu_t[0]) + float(drive.init["static_s"])
        s_h = math.radians(float(np.sqrt(np.mean(att_sig[moving, 2] ** 2))))
        s_l = math.radians(float(np.sqrt(np.mean(0.5 * (att_sig[moving, 0] ** 2
                                                        + att_sig[moving, 1] ** 2)))))
        ana = dataclasses.replace(ana, sigma_dyaw_rad=math.hypot(ana.sigma_dyaw_rad, s_h),
                                  sigma_dpitch_rad=math.hypot(ana.sigma_dpitch_rad, s_l))
    if method == "analytic":
        cal = ana.to_calibration(k0=k0, source=src, extra={
            "segment_s": float(segment_s), "attitude": "SINS/LDV (nominal LDV parameters)"
            if calibration is None else "SINS/LDV (prior calibration)"})
        cal = _stamp_geometry(cal, track)
        return RoadCalibration(cal, "analytic", ana, ana.convergence_t, ana.convergence,
                               ana.convergence_sigma, truth)
    # filter refinement, initialised from the analytic result
    ldv0 = (ana.scale_error, ana.mount_yaw_rad, ana.mount_pitch_rad)
    ldv_sig = (max(5.0 * ana.sigma_scale_error, 2e-4), max(5.0 * ana.sigma_dyaw_rad,
                                                          300 * _ARCSEC),
               max(5.0 * ana.sigma_dpitch_rad, 300 * _ARCSEC))
    t_f, ldv_f, sig_f, stats = _filter_refine(drive, o, ldv0, ldv_sig, gnss, progress=progress)
    e, yaw, pitch = (float(v) for v in ldv_f[-1])
    s_e, s_y, s_p = (float(v) for v in sig_f[-1])
    conv = np.column_stack([ldv_f[:, 0], ldv_f[:, 1] - yaw0, ldv_f[:, 2] - pitch0])
    sig = {"scale_error": s_e, "mount_yaw_deg": math.degrees(s_y),
           "mount_pitch_deg": math.degrees(s_p)}
    if k0:
        sig["scale_factor_mps_per_hz"] = k0 * s_e / (1.0 + e) ** 2
    extra = {"analytic_scale_error": ana.scale_error,
             "analytic_scale_error_sigma": ana.sigma_scale_error,
             "analytic_mount_yaw_deg": math.degrees(ana.mount_yaw_rad),
             "analytic_mount_yaw_sigma_arcsec": ana.sigma_dyaw_rad / _ARCSEC,
             "analytic_mount_pitch_deg": math.degrees(ana.mount_pitch_rad),
             "analytic_mount_pitch_sigma_arcsec": ana.sigma_dpitch_rad / _ARCSEC,
             "analytic_segments_used": int(ana.segments.used.sum()),
             "segment_s": float(segment_s),
             "gnss_updates_accepted": stats["gnss"]["accepted"],
             "gnss_updates_rejected": stats["gnss"]["rejected"],
             "gnss_sigma_m": float(np.median(gnss[2])),
             "nominal_mount_yaw_deg": math.degrees(yaw0),
             "nominal_mount_pitch_deg": math.degrees(pitch0),
             "filter": "extended18 error-state KF, LDV velocity + GNSS position updates"}
    if prior[0] is not None:
        extra["prior_scale_error"] = prior[0]
    cal = Calibration(scale_error=e, scale_factor_mps_per_hz=(k0 / (1.0 + e)) if k0 else None,
                      mount_yaw_deg=math.degrees(yaw), mount_pitch_deg=math.degrees(pitch),
                      sigmas=sig, method="road-filter", source=src, extra=extra)
    cal = _stamp_geometry(cal, track)
    return RoadCalibration(cal, "filter", ana, t_f, conv, sig_f, truth)


def _stamp_geometry(cal, track):
    """Record the LDV geometry the calibration was made for (checked wherever it is used)."""
    x = dict(cal.extra)
    for key in ("wavelength_m", "beam_angle_deg"):
        v = getattr(track, key, None)
        if v is not None and np.isfinite(v):
            x[key] = float(v)
    return dataclasses.replace(cal, extra=x)


def calibrate_road_file(path, output, *, plot_dir=None, calibration_path=None, progress=False,
                        **kwargs):
    """Load a drive, :func:`calibrate_road` it, write the calibration JSON (and plots).

    Returns
    -------
    RoadCalibration
    """
    from ldvsig.ldv_params import load_calibration, save_calibration

    from .drive import load_drive

    cal_prior = load_calibration(calibration_path) if calibration_path else None
    parts = ("imu", "ldv", "init", "gnss", "truth")
    drive = load_drive(path, parts=parts)
    res = calibrate_road(drive, calibration=cal_prior, progress=progress, **kwargs)
    if plot_dir:
        save_road_plots(res, plot_dir)
    save_calibration(output, res.calibration)
    return res


def save_road_plots(res, folder):
    """Write road_convergence.png (and road_segments.png when segments exist)."""
    from pathlib import Path

    from calib.plot import plot_road_convergence, plot_road_segments, save_figure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    truth = None
    if res.truth:
        truth = [res.truth.get("ldv_scale_error", np.nan) * 1e6,
                 res.truth.get("ldv_mount_yaw_rad", np.nan) / _ARCSEC,
                 res.truth.get("ldv_mount_pitch_rad", np.nan) / _ARCSEC]
    scale = np.array([1e6, 1 / _ARCSEC, 1 / _ARCSEC])
    from ldvsig.ldv_params import assess_calibration

    c = res.calibration
    sg = c.sigmas or {}
    x = c.extra or {}
    final = [(c.scale_error * 1e6, sg.get("scale_error", np.nan) * 1e6),
             ((c.mount_yaw_deg - x.get("nominal_mount_yaw_deg", 0.0)) * 3600,
              sg.get("mount_yaw_deg", np.nan) * 3600),
             None if c.mount_pitch_deg is None else
             ((c.mount_pitch_deg - x.get("nominal_mount_pitch_deg", 0.0)) * 3600,
              sg.get("mount_pitch_deg", np.nan) * 3600)]
    prior = None
    if res.method == "filter" and len(res.convergence):
        prior = [(res.convergence[0, j] * scale[j], res.convergence_sigma[0, j] * scale[j])
                 for j in range(3)]
    warnings = assess_calibration(c)
    fig = plot_road_convergence(res.convergence_t, res.convergence * scale,
                                res.convergence_sigma * scale,
                                labels=["scale error (ppm)", "mount yaw (arcsec)",
                                        "mount pitch (arcsec)"], truth=truth,
                                title=f"road calibration ({res.method}): convergence",
                                final=final, prior=prior, warnings=warnings)
    out = [save_figure(fig, folder / "road_convergence.png")]
    if res.analytic is not None:
        out.append(save_figure(plot_road_segments(res.analytic, warnings=warnings),
                               folder / "road_segments.png"))
    return out
