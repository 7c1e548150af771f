"""Simulated drives with known truth: IMU, LDV track(s), GNSS reference and /truth.

Two vehicles (``vehicle=``):

* ``"ideal"`` (the default; the earlier simulator, kept so that old drives and the
  figures measured on them do not change): the vehicle frame v moves exactly along
  the road, and the IMU body frame b is turned against v by the TRUE LDV mount, so
  that in body coordinates the vehicle moves exactly along the LDV axis
  ``u = [sin(yaw) cos(pitch), cos(yaw) cos(pitch), sin(pitch)]``
  (C_v^b = :func:`nav.sim.imu.mount_matrix`); no lever arm, no latency.  The LDV
  then reads ``(1 + scale_error) s`` (the spec's first special case).
* ``"rigid"``: a car without body motion: the IMU is aligned with the car's body,
  which moves exactly along its own forward axis (the spec's second special case:
  a mount pitch p reads as a scale change of about tan(theta) p); the LDV head at the
  IMU, no latency, white noise only.  The clean reference of a real car.
* ``"real"``: a car.  The IMU is aligned with the car's body (C_v^b = I), which moves
  along its own forward axis plus lateral slip in turns, suspension heave, pitch and
  roll vibration (:class:`nav.sim.trajectory.BodyMotion`); the LDV head sits at a
  lever arm (default ``REAL_VEHICLE["lever_arm_m"]``, 1.08 m), its frames lag by a
  true latency (default 5 ms) while the file states a nominal one (default 0), and its
  noise has a coloured (Gauss-Markov) part besides the white one.  A mount pitch p now
  reads as a scale change of about tan(theta) p, as on a real car.

Options given explicitly override the vehicle's defaults, for either vehicle.

LDV (/ldv, and /ldv_aft with ``janus=True``): :mod:`nav.sim.ldv` computes the
readings from the spec's beam model, from the trajectory's truth alone: head
velocity with the lever arm, forward beam ``(1 + k)(u . v_L - tan(theta) w . v_L)``
and aft beam ``(1 + k)(u . v_L + tan(theta) w . v_L)`` with u, w from the TRUE
mount, each frame the mean over its interval shifted by the TRUE latency; white
plus coloured noise; invalid frames at stand-still, in the scenario's scheduled
dropouts and in random dropouts (Poisson starts at ``ldv_dropout_rate_hz``,
exponential lengths of mean ``ldv_dropout_mean_s``; by default none where the
scenario schedules its own).  ``f_doppler_hz`` = v 2 cos(theta) / wavelength with
the nominal parameters; ``snr_db`` (20 dB + 1 dB jitter) and ``width_hz`` (0.5 % of
f_D, a speckle-limited line) are plausible placeholders.

IMU: exact increments of the trajectory (:func:`nav.sim.imu.exact_increments`) with
the errors of the preset (:func:`nav.sim.imu.apply_imu_errors`); presets with a
datasheet 1-sigma draw their turn-on biases from ``seed``.

GNSS (/gnss): positions at ``gnss_rate_hz`` from t = 1/rate, truth plus white
noise of ``gnss_sigma_m`` per ENU axis, plus optionally a first-order
Gauss-Markov error of ``gnss_walk_sigma_m`` and ``gnss_walk_tau_s``.

Truth (/truth) at ``truth_rate_hz`` from t = 0: ``lla`` (deg, deg, m),
``vel_enu`` (m/s, of the IMU), ``att_deg`` (pitch, roll, heading of the IMU body
frame b), ``att_vehicle_deg`` (of v), ``speed_mps``, ``vel_body_mps`` (velocity of
the IMU in b), ``slip_mps``, ``heave_m``, ``gyro_bias_radps`` and
``accel_bias_mps2`` (constant + Gauss-Markov bias at the nearest IMU sample); at the
LDV frame tags ``ldv_t``: ``ldv_clean_mps`` (and ``ldv_aft_clean_mps``), the
noise-free frame readings.  /truth attrs: ``ldv_scale_error``,
``ldv_mount_yaw_rad``, ``ldv_mount_pitch_rad`` (true minus nominal, what a filter
estimates), ``ldv_mount_yaw_true_deg``, ``ldv_mount_pitch_true_deg``,
``ldv_latency_true_s``, ``ldv_latency_error_s`` (true minus nominal),
``ldv_lever_arm_true_m``, the IMU's realised errors (``gyro_bias_radps``,
``accel_bias_mps2``, ``gyro_scale``, ``accel_scale``, ``gyro_misalign_rad``,
``accel_misalign_rad``), the IMU datasheet (``imu_*``), ``ldv_noise``,
``ldv_gm_noise``, ``gnss_sigma_m``, ``vehicle`` and the body motion (``body_*``).

Start position (/init): the true start exactly by default.  A real start position comes
from a survey or a GNSS fix with an error; ``init_position_sigma_m=S > 0`` writes /init
displaced from the true start by a per-seed draw of N(0, S^2) on each of east, north and
up (the convention of ``NavOptions.position_sigma_m``), the truth unchanged, and records
it in the /truth attrs ``init_position_sigma_m`` (S), ``init_position_error_enu_m``
(/init minus the true start, ENU at the true start, m) and ``init_true_lla_deg`` (the
true start, deg, deg, m).

Random streams (IMU, LDV, GNSS, coloured LDV noise, aft beam, start position) are
independent
children of ``numpy.random.SeedSequence(seed)``; the scenario's own random choices
and the body motion's tones use ``seed`` too.

:func:`simulate_drive` is the one Python entry point (e.g. per Monte-Carlo seed)::

    simulate_drive("paper-climb", imu="residual", vehicle="real", janus=True, seed=k)
    simulate_drive("paper-climb", imu="seed-spec", seed=k, **MONTE_CARLO["b"])
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import earth
from ..drive import Drive, write_drive
from ..rotations import mat_nb_to_euler
from .imu import ImuSpec, apply_imu_errors, exact_increments, imu_preset, mount_matrix
from .ldv import BeamReading, LdvHead, simulate_ldv_tracks
from .trajectory import BodyMotion
from .trajectory import scenario as make_scenario

__all__ = ["simulate_drive", "write_simulated_drive", "ldv_speed_profile", "simulate_ldv_track",
           "simulate_gnss", "trajectory_of", "ldv_reading_of", "DEFAULTS", "VEHICLES",
           "REAL_VEHICLE", "MONTE_CARLO", "ISSUE9_LDV"]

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
    """The LDV track of an LDV that reads ``(1 + scale_error) s(t)`` (the ideal vehicle:
    motion along the LDV axis, no lever arm, no latency), white noise only.

    A shortcut of :func:`nav.sim.ldv.simulate_ldv_tracks` (same model and draws as
    :func:`simulate_drive` with ``vehicle="ideal"``).

    Returns
    -------
    ldvsig.track.Track
    """
    head = LdvHead(beam_angle_deg=beam_angle_deg, scale_error=scale_error)
    track, _, _ = simulate_ldv_tracks(traj, head, [rng, None, None, None],
                                      mat_bv=mount_matrix(0.0, 0.0), rate_hz=rate_hz,
                                      noise=noise, noise_floor_mps=noise_floor_mps,
                                      min_speed_mps=min_speed_mps,
                                      dropout_rate_hz=dropout_rate_hz,
                                      dropout_mean_s=dropout_mean_s, wavelength_m=wavelength_m,
                                      duration_s=duration_s)
    return track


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


VEHICLES = ("ideal", "rigid", "real")

#: Defaults of the "real" vehicle (SI units; body motion: :class:`BodyMotion`'s defaults).
REAL_VEHICLE = dict(lever_arm_m=(0.0, 1.0, -0.4), latency_s=0.005, latency_nominal_s=0.0,
                    ldv_gm_noise=2e-4, ldv_gm_tau_s=2.0)


#: The issue-9 Monte-Carlo rows as :func:`simulate_drive` keywords: the LDV errors of the
#: issue (true scale error 1000 ppm, mount yaw 0.05 deg, mount pitch 0.1 deg, 0.1 % white
#: noise) on (a) the clean car, (b) the real car (slip, heave, vibration, lever arm, 5 ms
#: true latency against 0 nominal, coloured noise) and (c) the real car with a Janus pair.
#: Use as ``simulate_drive("paper-climb", imu="residual", seed=k, **MONTE_CARLO["b"])``.
ISSUE9_LDV = dict(ldv_scale_error=1e-3, ldv_mount_yaw_deg=0.05, ldv_mount_pitch_deg=0.1,
                  ldv_noise=1e-3)
MONTE_CARLO = {"a": dict(vehicle="rigid", **ISSUE9_LDV),
               "b": dict(vehicle="real", **ISSUE9_LDV),
               "c": dict(vehicle="real", janus=True, **ISSUE9_LDV)}


def _vehicle_setup(vehicle, seed, body):
    if isinstance(vehicle, str):
        if vehicle not in VEHICLES:
            raise ValueError(f"unknown vehicle {vehicle!r}, expected one of {VEHICLES}")
        name = vehicle
    else:
        raise ValueError(f"vehicle must be one of {VEHICLES}, got {vehicle!r}")
    if name != "real":
        return name, body
    return name, BodyMotion(seed=int(seed)) if body is None else body


def simulate_drive(scenario="short", *, imu="paper", imu_overrides=None, imu_rate_hz=200.0,
                   seed=1, duration_s=None, truth_rate_hz=10.0, vehicle="ideal", body=None,
                   lever_arm_m=None, lever_arm_nominal_m=None, latency_s=None,
                   latency_nominal_s=None, janus=False,
                   ldv_rate_hz=DEFAULTS["ldv_rate_hz"], ldv_noise=DEFAULTS["ldv_noise"],
                   ldv_noise_floor_mps=DEFAULTS["ldv_noise_floor_mps"], ldv_gm_noise=None,
                   ldv_gm_tau_s=None,
                   ldv_scale_error=DEFAULTS["ldv_scale_error"],
                   ldv_mount_yaw_deg=DEFAULTS["ldv_mount_yaw_deg"],
                   ldv_mount_pitch_deg=DEFAULTS["ldv_mount_pitch_deg"],
                   ldv_nominal_yaw_deg=0.0, ldv_nominal_pitch_deg=0.0,
                   ldv_min_speed_mps=DEFAULTS["ldv_min_speed_mps"],
                   ldv_dropouts=None, ldv_dropout_rate_hz=None,
                   ldv_dropout_mean_s=DEFAULTS["ldv_dropout_mean_s"],
                   wavelength_m=DEFAULTS["wavelength_m"], beam_angle_deg=DEFAULTS["beam_angle_deg"],
                   gnss_sigma_m=DEFAULTS["gnss_sigma_m"], gnss_rate_hz=DEFAULTS["gnss_rate_hz"],
                   gnss_walk_sigma_m=0.0, gnss_walk_tau_s=300.0, start=None,
                   init_position_sigma_m=0.0, progress=False):
    """Simulate a drive: exact IMU increments with errors, LDV track(s), GNSS and truth.

    Parameters
    ----------
    scenario : str or nav.sim.trajectory.Trajectory
        Built-in scenario name (:data:`nav.sim.trajectory.SCENARIOS`: ``paper``,
        ``paper-climb``, ``paper-flat``, ``hilly``, ``city``, ``loop``, ``short``) or a
        trajectory (its body motion, if any, is kept with ``vehicle="ideal"``).
    imu : str or ImuSpec
        IMU preset name (:data:`nav.sim.imu.PRESETS`) or spec.
    imu_overrides : dict, optional
        ImuSpec fields replacing those of the preset.
    imu_rate_hz : float
        IMU rate, Hz (default 200).
    seed : int
        Seed of the scenario's shape, the body motion and every random error.
    duration_s : float, optional
        Truncate the drive at this time, s.
    truth_rate_hz : float
        Rate of the /truth datasets, Hz (default 10).
    vehicle : {"ideal", "rigid", "real"}
        The vehicle (module docstring); "real" sets the defaults of :data:`REAL_VEHICLE`.
    body : nav.sim.trajectory.BodyMotion, optional
        Body motion of the real vehicle (default ``BodyMotion(seed=seed)``).
    lever_arm_m : (3,) float, optional
        True lever arm IMU -> LDV head, body frame, m (ideal: 0; real: (0, 1, -0.4)).
    lever_arm_nominal_m : (3,) float, optional
        Lever arm written to /ldv@lever_arm_m, m (default the true one: surveyed).
    latency_s, latency_nominal_s : float, optional
        True LDV latency and the nominal one written to /ldv@latency_s, s (ideal: 0 and
        0; real: 0.005 and 0).
    janus : bool
        Add the aft beam of a Janus pair (/ldv_aft).
    ldv_rate_hz, ldv_noise, ldv_noise_floor_mps : float
        Frame rate (Hz), white noise (1-sigma fraction of the reading) and floor (m/s).
    ldv_gm_noise, ldv_gm_tau_s : float, optional
        Coloured (Gauss-Markov) noise: 1-sigma fraction of the reading and correlation
        time, s (ideal: 0; real: 2e-4 and 2 s).
    ldv_scale_error, ldv_mount_yaw_deg, ldv_mount_pitch_deg : float
        True scale error and true mount minus nominal, deg.
    ldv_nominal_yaw_deg, ldv_nominal_pitch_deg : float
        Nominal mount written to /ldv attrs, deg (true mount = nominal + error).
    ldv_min_speed_mps : float
        Frames slower than this are invalid, m/s.
    ldv_dropouts : sequence of (start_s, length_s), optional
        Scheduled dropouts (default the scenario's, e.g. 2.5, 1 and 4 s in
        ``paper-climb``).
    ldv_dropout_rate_hz, ldv_dropout_mean_s : float
        Random dropouts per second (default 0 where the scenario schedules dropouts, else
        0.002) and their mean length, s.
    wavelength_m, beam_angle_deg : float
        LDV optics (m, deg; nominal = true, the scale error stands for their errors).
    gnss_sigma_m, gnss_rate_hz, gnss_walk_sigma_m, gnss_walk_tau_s :
        GNSS model (m, Hz, m, s).
    start : (lat_deg, lon_deg, height_m), optional
        Start position of a built-in scenario.
    init_position_sigma_m : float
        1-sigma error of the start position written to /init, m, on each of east, north and
        up (module docstring): 0 (default) writes the true start; S > 0 draws the error
        from N(0, S^2) per axis (its own random stream of ``seed``; the other streams and
        the truth do not change) and records it in the /truth attrs.
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    nav.drive.Drive
        With ``truth``, ``truth_attrs``, ``gnss_*``, ``ldv_track`` (and ``ldv_aft_track``),
        the head attributes (``ldv_lever_arm_m``, ``ldv_latency_s``), ``init`` and ``attrs``
        (simulator, scenario, seed, imu preset, vehicle, rates).
    """
    from .trajectory import DEFAULT_START, Trajectory

    init_sigma = float(init_position_sigma_m)
    if not (math.isfinite(init_sigma) and init_sigma >= 0.0):
        raise ValueError(f"init_position_sigma_m must be finite and >= 0, got "
                         f"{init_position_sigma_m!r}")
    if isinstance(scenario, Trajectory):
        traj = scenario
        if duration_s is not None and duration_s < traj.duration_s:
            traj = traj.truncated(duration_s)
    else:
        traj = make_scenario(scenario, seed=seed, start=start or DEFAULT_START,
                             duration_s=duration_s)
    vname, body = _vehicle_setup(vehicle, seed, body)
    real = vname in ("real", "rigid")   # the car's own geometry: IMU aligned with the body
    if vname == "real" or body is not None:
        traj = traj.with_body(body)
    dflt = REAL_VEHICLE if vname == "real" else dict(lever_arm_m=(0.0, 0.0, 0.0), latency_s=0.0,
                                          latency_nominal_s=0.0, ldv_gm_noise=0.0,
                                          ldv_gm_tau_s=2.0)
    lever = np.asarray(dflt["lever_arm_m"] if lever_arm_m is None else lever_arm_m,
                       float).reshape(3)
    lever_nom = lever if lever_arm_nominal_m is None else \
        np.asarray(lever_arm_nominal_m, float).reshape(3)
    tau = float(dflt["latency_s"] if latency_s is None else latency_s)
    tau_nom = float(dflt["latency_nominal_s"] if latency_nominal_s is None
                    else latency_nominal_s)
    gm_noise = float(dflt["ldv_gm_noise"] if ldv_gm_noise is None else ldv_gm_noise)
    gm_tau = float(dflt["ldv_gm_tau_s"] if ldv_gm_tau_s is None else ldv_gm_tau_s)
    if not gm_tau > 0:
        raise ValueError(f"ldv_gm_tau_s must be positive, got {gm_tau!r}")
    drops = traj.ldv_dropouts if ldv_dropouts is None else tuple(
        (float(a), float(b)) for a, b in np.asarray(ldv_dropouts, float).reshape(-1, 2))
    if ldv_dropout_rate_hz is None:
        ldv_dropout_rate_hz = 0.0 if traj.ldv_dropouts else DEFAULTS["ldv_dropout_rate_hz"]

    spec = imu if isinstance(imu, ImuSpec) else imu_preset(imu, **(imu_overrides or {}))
    if isinstance(imu, ImuSpec) and imu_overrides:
        spec = dataclasses.replace(spec, **imu_overrides)
    ss = np.random.SeedSequence(int(seed))
    s_imu, s_ldv, s_gnss = ss.spawn(3)
    s_ldv_gm, s_aft, s_aft_gm = ss.spawn(3)

    yaw_true = math.radians(ldv_nominal_yaw_deg + ldv_mount_yaw_deg)
    pitch_true = math.radians(ldv_nominal_pitch_deg + ldv_mount_pitch_deg)
    mat_bv = np.eye(3) if real else mount_matrix(yaw_true, pitch_true)

    t, dth, dv = exact_increments(traj, imu_rate_hz, mat_bv=None if real else mat_bv,
                                  progress=progress)
    dth, dv, errors = apply_imu_errors(dth, dv, imu_rate_hz, spec, seed=s_imu)

    head = LdvHead(mount_yaw_rad=yaw_true, mount_pitch_rad=pitch_true,
                   beam_angle_deg=beam_angle_deg, scale_error=ldv_scale_error,
                   lever_arm_m=tuple(lever), latency_s=tau)
    rngs = [np.random.default_rng(x) for x in (s_ldv, s_ldv_gm, s_aft, s_aft_gm)]
    track, aft, clean = simulate_ldv_tracks(
        traj, head, rngs, mat_bv=None if real else mat_bv, janus=janus, rate_hz=ldv_rate_hz,
        noise=ldv_noise, noise_floor_mps=ldv_noise_floor_mps, gm_noise=gm_noise,
        gm_tau_s=gm_tau, min_speed_mps=ldv_min_speed_mps, dropouts=drops,
        dropout_rate_hz=ldv_dropout_rate_hz, dropout_mean_s=ldv_dropout_mean_s,
        wavelength_m=wavelength_m)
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
             "vel_body_mps": kin.vel_v @ mat_bv.T, "slip_mps": kin.slip, "heave_m": kin.heave,
             "gyro_bias_radps": np.broadcast_to(bg, (len(t), 3))[idx],
             "accel_bias_mps2": np.broadcast_to(ba, (len(t), 3))[idx],
             "ldv_t": clean["t"], "ldv_clean_mps": clean["forward"]}
    if janus:
        truth["ldv_aft_clean_mps"] = clean["aft"]
    body_attrs = {}
    if traj.body is not None:
        b = traj.body
        body_attrs = {f"body_{f.name}": (np.asarray(getattr(b, f.name), float)
                                         if isinstance(getattr(b, f.name), tuple)
                                         else getattr(b, f.name))
                      for f in dataclasses.fields(b) if not f.name.startswith("_")}
    truth_attrs = {"ldv_scale_error": float(ldv_scale_error),
                   "ldv_mount_yaw_rad": math.radians(ldv_mount_yaw_deg),
                   "ldv_mount_pitch_rad": math.radians(ldv_mount_pitch_deg),
                   "ldv_mount_yaw_true_deg": math.degrees(yaw_true),
                   "ldv_mount_pitch_true_deg": math.degrees(pitch_true),
                   "ldv_latency_true_s": tau, "ldv_latency_error_s": tau - tau_nom,
                   "ldv_lever_arm_true_m": lever.copy(),
                   "ldv_noise": float(ldv_noise), "ldv_noise_floor_mps": float(ldv_noise_floor_mps),
                   "ldv_gm_noise": gm_noise, "ldv_gm_tau_s": gm_tau,
                   "ldv_dropouts_s": np.asarray(drops, float).reshape(-1),
                   "gnss_sigma_m": float(gnss_sigma_m), "vehicle": vname, **body_attrs,
                   **errors.as_attrs(), **spec.as_attrs()}
    lat0, lon0, h0 = traj.position(0.0)
    init = {"lat_deg": math.degrees(float(lat0)), "lon_deg": math.degrees(float(lon0)),
            "height_m": float(h0), "static_s": float(traj.static_s)}
    if init_sigma > 0.0:   # a surveyed / GNSS start point with its error (the truth unchanged)
        (s_init,) = ss.spawn(1)
        err = init_sigma * np.random.default_rng(s_init).standard_normal(3)
        lat_i, lon_i, h_i = _displaced(float(lat0), float(lon0), float(h0), err)
        truth_attrs.update(init_position_sigma_m=init_sigma, init_position_error_enu_m=err,
                           init_true_lla_deg=np.array([init["lat_deg"], init["lon_deg"],
                                                       init["height_m"]]))
        init.update(lat_deg=math.degrees(lat_i), lon_deg=math.degrees(lon_i), height_m=h_i)
    nominal = {"wavelength_m": float(wavelength_m), "beam_angle_deg": float(beam_angle_deg),
               "mount_pitch_deg": float(ldv_nominal_pitch_deg),
               "mount_yaw_deg": float(ldv_nominal_yaw_deg)}
    attrs = {"simulator": "nav.sim.drive", "scenario": traj.name, "seed": int(seed),
             "duration_s": float(traj.duration_s), "imu_preset": spec.name,
             "imu_rate_hz": float(imu_rate_hz), "ldv_rate_hz": float(ldv_rate_hz),
             "gnss_rate_hz": float(gnss_rate_hz), "truth_rate_hz": float(truth_rate_hz),
             "vehicle": vname, "janus": bool(janus), **body_attrs}
    return Drive(imu_t=t, dtheta=dth, dvel=dv, init=init, ldv_track=track, ldv_nominal=nominal,
                 ldv_lever_arm_m=lever_nom.copy(), ldv_latency_s=tau_nom, ldv_beam="forward",
                 ldv_aft_track=aft, ldv_aft_nominal=dict(nominal) if janus else {},
                 ldv_aft_lever_arm_m=lever_nom.copy() if janus else None,
                 ldv_aft_latency_s=tau_nom if janus else None,
                 gnss_t=g_t, gnss_lla=g_lla, gnss_sigma_m=g_sig, truth=truth,
                 truth_attrs=truth_attrs, attrs=attrs)


def _displaced(lat, lon, h, enu_m):
    """Geodetic position (rad, rad, m) of the point ``enu_m`` (east, north, up, m) from
    ``(lat, lon, h)`` in its local ENU frame (exact, via ECEF)."""
    xyz = earth.lla_to_ecef(lat, lon, h) + earth.mat_en(lat, lon).T @ np.asarray(enu_m, float)
    lat_i, lon_i, h_i = earth.ecef_to_lla(xyz)
    return float(lat_i), float(lon_i), float(h_i)


def write_simulated_drive(path, *, progress=False, **kwargs):
    """Simulate a drive (:func:`simulate_drive` keywords) and write it to ``path`` atomically.

    Returns
    -------
    nav.drive.Drive
        The simulated drive (with ``path`` set).
    """
    drive = simulate_drive(progress=progress, **kwargs)
    write_drive(path, drive)
    return dataclasses.replace(drive, path=str(path))


def _body_of(attrs):
    """The BodyMotion recorded in ``body_*`` attrs (None if there are none)."""
    kw = {}
    for f in dataclasses.fields(BodyMotion):
        key = f"body_{f.name}"
        if key in attrs:
            v = attrs[key]
            kw[f.name] = tuple(float(x) for x in v) if isinstance(f.default, tuple) else v
    return BodyMotion(**kw) if kw else None


def trajectory_of(drive):
    """Rebuild the trajectory of a simulated built-in-scenario drive from its root attrs.

    Parameters
    ----------
    drive : nav.drive.Drive
        A drive written by :func:`write_simulated_drive` (attrs ``scenario``, ``seed``,
        ``duration_s``, and ``body_*`` for a real vehicle); the start position is the
        /truth attr ``init_true_lla_deg`` where /init was drawn with an error, else /init.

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
    if "init_true_lla_deg" in drive.truth_attrs:   # /init drawn with a start-point error
        start = tuple(float(x) for x in np.asarray(drive.truth_attrs["init_true_lla_deg"]))
    traj = make_scenario(str(a["scenario"]), seed=int(a["seed"]), start=start,
                         duration_s=float(a["duration_s"]))
    body = _body_of(a)
    return traj if body is None else traj.with_body(body)


def _truth_head(drive):
    """(LdvHead, C_v^b) of a simulated drive from its /truth attrs."""
    ta = drive.truth_attrs
    yaw = math.radians(float(ta["ldv_mount_yaw_true_deg"]))
    pitch = math.radians(float(ta["ldv_mount_pitch_true_deg"]))
    head = LdvHead(mount_yaw_rad=yaw, mount_pitch_rad=pitch,
                   beam_angle_deg=float(drive.ldv_nominal["beam_angle_deg"]),
                   scale_error=float(ta["ldv_scale_error"]),
                   lever_arm_m=tuple(np.asarray(ta.get("ldv_lever_arm_true_m", np.zeros(3)),
                                                float)),
                   latency_s=float(ta.get("ldv_latency_true_s", 0.0)))
    real = drive.attrs.get("vehicle", "ideal") in ("real", "rigid")
    return head, (np.eye(3) if real else mount_matrix(yaw, pitch))


def ldv_reading_of(drive, *, beam="forward"):
    """The noise-free LDV reading of a simulated drive as a function of time (raw-ADC hook).

    Parameters
    ----------
    drive : nav.drive.Drive
        A simulated drive loaded with ``parts="all"`` (needs /truth attrs and /init).
    beam : {"forward", "aft"}
        Which beam of the head.

    Returns
    -------
    speed_fn : nav.sim.ldv.BeamReading
        ``speed_fn(t)`` -> the point reading of the spec's beam model at times t (s), m/s,
        without latency ((1 + true scale error) s(t) for an ideal vehicle): what an LDV
        with the drive's *nominal* wavelength and beam angle reports, i.e. what
        ``ldvsig.simulate.simulate_capture(speed_mps=speed_fn, ...)`` should turn into
        Doppler frequencies f = 2 v cos(theta) / wavelength.  Picklable.
    truth : dict
        ``scale_error``, ``mount_yaw_rad``, ``mount_pitch_rad`` (true minus nominal) and the
        nominal ``wavelength_m``, ``beam_angle_deg``.
    """
    traj = trajectory_of(drive)
    ta = drive.truth_attrs
    head, mat_bv = _truth_head(drive)
    truth = {"scale_error": head.scale_error, "mount_yaw_rad": float(ta["ldv_mount_yaw_rad"]),
             "mount_pitch_rad": float(ta["ldv_mount_pitch_rad"]),
             "wavelength_m": float(drive.ldv_nominal.get("wavelength_m", float("nan"))),
             "beam_angle_deg": float(drive.ldv_nominal.get("beam_angle_deg", float("nan")))}
    return BeamReading(traj, head, mat_bv=mat_bv, beam=beam), truth
