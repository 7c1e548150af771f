"""Simulated drives with known truth: IMU, LDV velocity track, GNSS reference and /truth.

The vehicle frame v moves along its forward axis (vel_v = [0, s, 0], see
:mod:`nav.sim.trajectory`).  The LDV is fixed to the vehicle and looks along the
direction of motion; the IMU body frame b is mounted on the same vehicle with a
small misalignment.  In the spec's mount model (``shared/spec/formats.md``) the
direction of motion in body coordinates is

    u = [sin(yaw) cos(pitch), cos(yaw) cos(pitch), sin(pitch)],   vel_b = s u,

so the simulator takes the *true* mount angles (nominal + mount error) as the
rotation C_v^b = :func:`nav.sim.imu.mount_matrix` (yaw, pitch) between the
vehicle and the IMU: the IMU increments, the truth attitude (of b) and the LDV
are then exactly consistent with the spec's model, and a filter estimating
``ldv_mount_yaw_rad`` should find the values stored in /truth attrs.

LDV track (/ldv, a track of the spec): frames of 1/``ldv_rate_hz`` s from t = 0,
``t`` at the frame centre; each frame reads the mean over the frame of

    v_ldv(t) = (1 + scale_error) s(t)            (:func:`ldv_speed_profile`)

(exact, by 8-node Gauss-Legendre quadrature) plus white noise of 1-sigma
``sqrt((ldv_noise * v)^2 + ldv_noise_floor_mps^2)`` (also written as
``velocity_sigma_mps``).  Frames with a true speed below ``ldv_min_speed_mps``
(stand-still: no Doppler line) and frames in random dropouts (Poisson starts
at ``ldv_dropout_rate_hz``, exponential lengths of mean ``ldv_dropout_mean_s``)
are invalid with NaN velocity.  ``f_doppler_hz`` = v 2 cos(theta) / wavelength
with the nominal parameters; ``snr_db`` (20 dB + 1 dB jitter) and ``width_hz``
(0.5 % of f_D, a speckle-limited line) are plausible placeholders.

GNSS (/gnss): positions at ``gnss_rate_hz`` from t = 1/rate, truth plus white
noise of ``gnss_sigma_m`` per ENU axis, plus optionally a first-order
Gauss-Markov error of ``gnss_walk_sigma_m`` and ``gnss_walk_tau_s``.

Truth (/truth) at ``truth_rate_hz`` from t = 0: ``lla`` (deg, deg, m),
``vel_enu`` (m/s), ``att_deg`` (pitch, roll, heading of the IMU body frame b),
``att_vehicle_deg`` (of v), ``speed_mps``, ``gyro_bias_radps`` and
``accel_bias_mps2`` (constant + Gauss-Markov bias at the nearest IMU sample).
/truth attrs: ``ldv_scale_error``, ``ldv_mount_yaw_rad``, ``ldv_mount_pitch_rad``
(true minus nominal, what a filter estimates), ``ldv_mount_yaw_true_deg``,
``ldv_mount_pitch_true_deg``, the IMU's constant errors (``gyro_bias_radps``,
``accel_bias_mps2``, ``gyro_scale``, ``accel_scale``, ``gyro_misalign_rad``,
``accel_misalign_rad``), the IMU spec (``imu_*``), ``ldv_noise``,
``gnss_sigma_m``.

Random streams (IMU, LDV, GNSS) are independent children of
``numpy.random.SeedSequence(seed)``; the scenario's own random choices use
``seed`` too (:func:`nav.sim.trajectory.scenario`).
"""

from __future__ import annotations

import math

import numpy as np

from ldvsig.track import Track

from .. import earth
from ..drive import Drive, write_drive
from ..rotations import mat_nb_to_euler
from .imu import ImuSpec, apply_imu_errors, exact_increments, imu_preset, mount_matrix
from .trajectory import scenario as make_scenario

__all__ = ["simulate_drive", "write_simulated_drive", "ldv_speed_profile", "simulate_ldv_track",
           "simulate_gnss", "trajectory_of", "ldv_reading_of", "DEFAULTS"]

#: Defaults of :func:`simulate_drive` for the LDV and GNSS.
DEFAULTS = dict(ldv_rate_hz=50.0, ldv_noise=0.001, ldv_noise_floor_mps=0.002,
                ldv_scale_error=0.002, ldv_mount_yaw_deg=0.3, ldv_mount_pitch_deg=0.2,
                ldv_min_speed_mps=0.3, ldv_dropout_rate_hz=0.002, ldv_dropout_mean_s=2.0,
                wavelength_m=1.55e-6, beam_angle_deg=80.0, gnss_sigma_m=5.0, gnss_rate_hz=1.0)


def ldv_speed_profile(traj, t, *, scale_error=0.0):
    """What the LDV (with its nominal parameters) reads at times ``t``: (1 + e) s(t), m/s.

    This is the hook for raw-ADC synthesis: feed it (or ``lambda t: ...``) to
    ``ldvsig.simulate.simulate_capture(speed_mps=...)`` with the drive's nominal
    wavelength and beam angle; the true scale error and mount are in the drive's
    /truth attrs and :func:`trajectory_of` rebuilds ``traj`` from a drive file.

    Parameters
    ----------
    traj : nav.sim.trajectory.Trajectory
    t : array_like
        Times, s.
    scale_error : float
        True LDV scale error (dimensionless).

    Returns
    -------
    ndarray
        Speed along the LDV's forward axis times (1 + scale_error), m/s.
    """
    s, _ = traj.speed(np.asarray(t, dtype=float))
    return (1.0 + scale_error) * s


def simulate_ldv_track(traj, rng, *, rate_hz=50.0, scale_error=0.0, noise=0.001,
                       noise_floor_mps=0.0, min_speed_mps=0.3, dropout_rate_hz=0.0,
                       dropout_mean_s=1.0, wavelength_m=1.55e-6, beam_angle_deg=80.0,
                       duration_s=None):
    """The LDV velocity track of a trajectory (module docstring for the model).

    Parameters
    ----------
    traj : nav.sim.trajectory.Trajectory
    rng : numpy.random.Generator
    rate_hz : float
        Frame rate, Hz.
    scale_error, noise, noise_floor_mps, min_speed_mps : float
        True scale error, relative white noise (1-sigma fraction of speed), noise
        floor (m/s) and the speed below which frames are invalid (m/s).
    dropout_rate_hz, dropout_mean_s : float
        Dropout start rate (1/s) and mean dropout length (s).
    wavelength_m, beam_angle_deg : float
        Nominal LDV parameters (for ``f_doppler_hz``).
    duration_s : float, optional
        End time (default the trajectory's), s.

    Returns
    -------
    ldvsig.track.Track
    """
    end = traj.duration_s if duration_s is None else duration_s
    m = int(math.floor(end * rate_hz + 1e-9))
    dt = 1.0 / rate_hz
    t0 = np.arange(m) * dt
    x, w = np.polynomial.legendre.leggauss(8)
    nodes = t0[:, None] + 0.5 * dt * (1.0 + x[None, :])
    s_true = ldv_speed_profile(traj, nodes, scale_error=0.0) @ (0.5 * w)
    v_true = (1.0 + scale_error) * s_true
    sigma = np.sqrt((noise * v_true) ** 2 + noise_floor_mps ** 2)
    v = v_true + sigma * rng.standard_normal(m)
    valid = s_true >= min_speed_mps
    if dropout_rate_hz > 0 and m:
        n_drop = rng.poisson(dropout_rate_hz * end)
        starts = rng.uniform(0.0, end, n_drop)
        lengths = rng.exponential(dropout_mean_s, n_drop)
        tc = t0 + 0.5 * dt
        for a, L in zip(starts, lengths, strict=True):
            i0, i1 = np.searchsorted(tc, [a, a + L])
            valid[i0:i1] = False
    v = np.where(valid, v, np.nan)
    sigma = np.sqrt((noise * np.abs(v)) ** 2 + noise_floor_mps ** 2)
    k = 2.0 * math.cos(math.radians(beam_angle_deg)) / wavelength_m
    f = v * k
    snr = np.where(valid, 20.0 + rng.standard_normal(m), np.nan)
    width = 0.005 * np.abs(f)
    return Track(t=t0 + 0.5 * dt, velocity_mps=v, valid=valid, f_doppler_hz=f, snr_db=snr,
                 width_hz=width, velocity_sigma_mps=sigma, rate_hz=rate_hz,
                 wavelength_m=wavelength_m, beam_angle_deg=beam_angle_deg,
                 estimator="simulated", attrs={"source": "nav.sim.drive"})


def simulate_gnss(traj, rng, *, rate_hz=1.0, sigma_m=5.0, walk_sigma_m=0.0, walk_tau_s=300.0,
                  duration_s=None):
    """GNSS positions: truth plus white (and optionally Gauss-Markov) ENU noise.

    Returns
    -------
    t : ndarray (k,)
        s, from 1/rate_hz.
    lla : ndarray (k, 3)
        lat deg, lon deg, height m.
    sigma : ndarray (k,)
        1-sigma per axis, m.
    """
    end = traj.duration_s if duration_s is None else duration_s
    k = int(math.floor(end * rate_hz + 1e-9))
    t = np.arange(1, k + 1) / rate_hz
    lat, lon, h = traj.position(t)
    err = sigma_m * rng.standard_normal((k, 3))
    if walk_sigma_m > 0 and k:
        phi = math.exp(-1.0 / (rate_hz * walk_tau_s))
        from scipy.signal import lfilter
        w = rng.standard_normal((k, 3)) * walk_sigma_m * math.sqrt(1 - phi * phi)
        w[0] = walk_sigma_m * rng.standard_normal(3)
        err += lfilter([1.0], [1.0, -phi], w, axis=0)
    r_m, r_n = earth.radii(lat)
    lla = np.stack([np.degrees(lat + err[:, 1] / (r_m + h)),
                    np.degrees(lon + err[:, 0] / ((r_n + h) * np.cos(lat))),
                    h + err[:, 2]], -1)
    return t, lla, np.full(k, float(np.hypot(sigma_m, walk_sigma_m)))


def simulate_drive(scenario="short", *, imu="paper", imu_overrides=None, imu_rate_hz=200.0,
                   seed=1, duration_s=None, truth_rate_hz=10.0,
                   ldv_rate_hz=DEFAULTS["ldv_rate_hz"], ldv_noise=DEFAULTS["ldv_noise"],
                   ldv_noise_floor_mps=DEFAULTS["ldv_noise_floor_mps"],
                   ldv_scale_error=DEFAULTS["ldv_scale_error"],
                   ldv_mount_yaw_deg=DEFAULTS["ldv_mount_yaw_deg"],
                   ldv_mount_pitch_deg=DEFAULTS["ldv_mount_pitch_deg"],
                   ldv_nominal_yaw_deg=0.0, ldv_nominal_pitch_deg=0.0,
                   ldv_min_speed_mps=DEFAULTS["ldv_min_speed_mps"],
                   ldv_dropout_rate_hz=DEFAULTS["ldv_dropout_rate_hz"],
                   ldv_dropout_mean_s=DEFAULTS["ldv_dropout_mean_s"],
                   wavelength_m=DEFAULTS["wavelength_m"], beam_angle_deg=DEFAULTS["beam_angle_deg"],
                   gnss_sigma_m=DEFAULTS["gnss_sigma_m"], gnss_rate_hz=DEFAULTS["gnss_rate_hz"],
                   gnss_walk_sigma_m=0.0, gnss_walk_tau_s=300.0, start=None, progress=False):
    """Simulate a drive: exact IMU increments with errors, LDV track, GNSS and truth.

    Parameters
    ----------
    scenario : str or nav.sim.trajectory.Trajectory
        Built-in scenario name (``paper``, ``city``, ``loop``, ``short``) or a trajectory.
    imu : str or ImuSpec
        IMU preset name (:data:`nav.sim.imu.PRESETS`) or spec.
    imu_overrides : dict, optional
        ImuSpec fields replacing those of the preset.
    imu_rate_hz : float
        IMU rate, Hz (default 200).
    seed : int
        Seed of the scenario's choices and of every random error.
    duration_s : float, optional
        Truncate the drive at this time, s.
    truth_rate_hz : float
        Rate of the /truth datasets, Hz (default 10).
    ldv_* , wavelength_m, beam_angle_deg :
        LDV model (module docstring; mount angles and errors in deg; the nominal
        mount written to /ldv attrs is ``ldv_nominal_*_deg``, the true mount is
        nominal + ``ldv_mount_*_deg``).
    gnss_sigma_m, gnss_rate_hz, gnss_walk_sigma_m, gnss_walk_tau_s :
        GNSS model (m, Hz, m, s).
    start : (lat_deg, lon_deg, height_m), optional
        Start position of a built-in scenario.
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    nav.drive.Drive
        With ``truth``, ``truth_attrs``, ``gnss_*``, ``ldv_track``, ``init`` and
        ``attrs`` (scenario, seed, imu preset, rates).
    """
    from .trajectory import DEFAULT_START, Trajectory

    if isinstance(scenario, Trajectory):
        traj = scenario
        if duration_s is not None and duration_s < traj.duration_s:
            traj = traj.truncated(duration_s)
    else:
        traj = make_scenario(scenario, seed=seed, start=start or DEFAULT_START,
                             duration_s=duration_s)
    spec = imu if isinstance(imu, ImuSpec) else imu_preset(imu, **(imu_overrides or {}))
    if isinstance(imu, ImuSpec) and imu_overrides:
        import dataclasses
        spec = dataclasses.replace(spec, **imu_overrides)
    ss = np.random.SeedSequence(int(seed))
    s_imu, s_ldv, s_gnss = ss.spawn(3)

    yaw_true = math.radians(ldv_nominal_yaw_deg + ldv_mount_yaw_deg)
    pitch_true = math.radians(ldv_nominal_pitch_deg + ldv_mount_pitch_deg)
    mat_bv = mount_matrix(yaw_true, pitch_true)

    t, dth, dv = exact_increments(traj, imu_rate_hz, mat_bv=mat_bv, progress=progress)
    dth, dv, errors = apply_imu_errors(dth, dv, imu_rate_hz, spec, seed=s_imu)

    track = simulate_ldv_track(traj, np.random.default_rng(s_ldv), rate_hz=ldv_rate_hz,
                               scale_error=ldv_scale_error, noise=ldv_noise,
                               noise_floor_mps=ldv_noise_floor_mps,
                               min_speed_mps=ldv_min_speed_mps,
                               dropout_rate_hz=ldv_dropout_rate_hz,
                               dropout_mean_s=ldv_dropout_mean_s, wavelength_m=wavelength_m,
                               beam_angle_deg=beam_angle_deg)
    g_t, g_lla, g_sig = simulate_gnss(traj, np.random.default_rng(s_gnss), rate_hz=gnss_rate_hz,
                                      sigma_m=gnss_sigma_m, walk_sigma_m=gnss_walk_sigma_m,
                                      walk_tau_s=gnss_walk_tau_s)

    n_truth = int(math.floor(traj.duration_s * truth_rate_hz + 1e-9)) + 1
    tt = np.arange(n_truth) / truth_rate_hz
    kin = traj.kinematics(tt)
    mat_nb = kin.mat_nv @ mat_bv.T
    att_b = np.degrees(mat_nb_to_euler(mat_nb))
    att_v = np.degrees(np.stack([kin.pitch, kin.roll, kin.heading], -1))
    idx = np.clip(np.searchsorted(t, tt), 0, len(t) - 1)
    bg, ba = errors.total_bias()
    truth = {"t": tt, "lla": traj.lla_deg(tt), "vel_enu": kin.vel_n, "att_deg": att_b,
             "att_vehicle_deg": att_v, "speed_mps": kin.speed,
             "gyro_bias_radps": np.broadcast_to(bg, (len(t), 3))[idx],
             "accel_bias_mps2": np.broadcast_to(ba, (len(t), 3))[idx]}
    truth_attrs = {"ldv_scale_error": float(ldv_scale_error),
                   "ldv_mount_yaw_rad": math.radians(ldv_mount_yaw_deg),
                   "ldv_mount_pitch_rad": math.radians(ldv_mount_pitch_deg),
                   "ldv_mount_yaw_true_deg": math.degrees(yaw_true),
                   "ldv_mount_pitch_true_deg": math.degrees(pitch_true),
                   "ldv_noise": float(ldv_noise), "ldv_noise_floor_mps": float(ldv_noise_floor_mps),
                   "gnss_sigma_m": float(gnss_sigma_m), **errors.as_attrs(), **spec.as_attrs()}
    lat0, lon0, h0 = traj.position(0.0)
    init = {"lat_deg": math.degrees(float(lat0)), "lon_deg": math.degrees(float(lon0)),
            "height_m": float(h0), "static_s": float(traj.static_s)}
    nominal = {"wavelength_m": float(wavelength_m), "beam_angle_deg": float(beam_angle_deg),
               "mount_pitch_deg": float(ldv_nominal_pitch_deg),
               "mount_yaw_deg": float(ldv_nominal_yaw_deg)}
    attrs = {"simulator": "nav.sim.drive", "scenario": traj.name, "seed": int(seed),
             "duration_s": float(traj.duration_s), "imu_preset": spec.name,
             "imu_rate_hz": float(imu_rate_hz), "ldv_rate_hz": float(ldv_rate_hz),
             "gnss_rate_hz": float(gnss_rate_hz), "truth_rate_hz": float(truth_rate_hz)}
    return Drive(imu_t=t, dtheta=dth, dvel=dv, init=init, ldv_track=track, ldv_nominal=nominal,
                 gnss_t=g_t, gnss_lla=g_lla, gnss_sigma_m=g_sig, truth=truth,
                 truth_attrs=truth_attrs, attrs=attrs)


def write_simulated_drive(path, *, progress=False, **kwargs):
    """Simulate a drive (:func:`simulate_drive` keywords) and write it to ``path`` atomically.

    Returns
    -------
    nav.drive.Drive
        The simulated drive (with ``path`` set).
    """
    import dataclasses

    drive = simulate_drive(progress=progress, **kwargs)
    write_drive(path, drive)
    return dataclasses.replace(drive, path=str(path))


def trajectory_of(drive):
    """Rebuild the trajectory of a simulated built-in-scenario drive from its root attrs.

    Parameters
    ----------
    drive : nav.drive.Drive
        A drive written by :func:`write_simulated_drive` (attrs ``scenario``, ``seed``,
        ``duration_s``); its /init gives the start position.

    Returns
    -------
    nav.sim.trajectory.Trajectory
    """
    a = drive.attrs
    if a.get("simulator") != "nav.sim.drive" or "scenario" not in a:
        raise ValueError("not a drive simulated from a built-in scenario (attrs lack "
                         f"simulator/scenario): {sorted(a)}")
    init = drive.init
    start = (init["lat_deg"], init["lon_deg"], init["height_m"])
    return make_scenario(str(a["scenario"]), seed=int(a["seed"]), start=start,
                         duration_s=float(a["duration_s"]))


def ldv_reading_of(drive):
    """The noise-free LDV reading of a simulated drive as a function of time (raw-ADC hook).

    Parameters
    ----------
    drive : nav.drive.Drive
        A simulated drive loaded with ``parts="all"`` (needs /truth attrs and /init).

    Returns
    -------
    speed_fn : callable
        ``speed_fn(t)`` -> (1 + true scale error) * s(t), m/s, for any times t (s): the
        speed an LDV with the drive's *nominal* wavelength and beam angle reports, i.e.
        what ``ldvsig.simulate.simulate_capture(speed_mps=speed_fn, ...)`` should turn into
        Doppler frequencies f = 2 v cos(theta) / wavelength.
    truth : dict
        ``scale_error``, ``mount_yaw_rad``, ``mount_pitch_rad`` (true minus nominal) and the
        nominal ``wavelength_m``, ``beam_angle_deg``.
    """
    traj = trajectory_of(drive)
    ta = drive.truth_attrs
    e = float(ta["ldv_scale_error"])
    truth = {"scale_error": e, "mount_yaw_rad": float(ta["ldv_mount_yaw_rad"]),
             "mount_pitch_rad": float(ta["ldv_mount_pitch_rad"]),
             "wavelength_m": float(drive.ldv_nominal.get("wavelength_m", float("nan"))),
             "beam_angle_deg": float(drive.ldv_nominal.get("beam_angle_deg", float("nan")))}
    return (lambda t: ldv_speed_profile(traj, t, scale_error=e)), truth
