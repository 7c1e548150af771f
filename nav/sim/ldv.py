"""The LDV as a sensor on the simulated vehicle: beam model, latency, frames, noise, dropouts.

Everything here follows the spec's beam physics (``shared/spec/formats.md``, "LDV
frame", "LDV head velocity", "LDV beam and reading", "Janus pair", "LDV latency")
and is computed from the trajectory's truth only, never from navigation code:

* LDV axes in the IMU body frame b from the TRUE mount yaw y and pitch p:
  ``u = [sin y cos p, cos y cos p, sin p]``, ``w = [-sin y sin p, -cos y sin p, cos p]``.
* Head velocity over the ground, in b: ``v_L = v_b + omega_eb^b x r`` with v_b the
  velocity of the IMU (``C_v^b C_n^v vel_n``), ``omega_eb^b = C_v^b (omega_nv^v +
  C_n^v omega_en^n)`` (the body's rate over the earth) and r the lever arm, m.
* Readings, forward-positive, with the true scale error k and beam angle theta:
  forward beam ``(1 + k)(u . v_L - tan(theta) w . v_L)``, aft beam of a Janus pair
  ``(1 + k)(u . v_L + tan(theta) w . v_L)``.
* Frames: frame i is tagged ``t_i = (i + 1/2) / rate`` and, with the TRUE latency
  tau, reads the mean of the reading over ``[t_i - tau - dt/2, t_i - tau + dt/2]``
  (4-node Gauss-Legendre over the 20 ms frame, 3 nodes with body motion: exact for
  the trajectory's C2 pieces and, to 1e-12 m/s, for 2.5 Hz heave), not a point
  sample.
* Noise per beam: white, 1-sigma ``sqrt((noise v)^2 + floor^2)``, plus coloured noise,
  a first-order Gauss-Markov fraction of the speed (``gm_noise``, correlation time
  ``gm_tau_s``; speckle and surface texture change slowly along the road).
* Frames invalid where the mean ground speed is below ``min_speed_mps`` (no Doppler
  line), in the scenario's scheduled dropouts (both beams) and in random dropouts
  (Poisson starts at ``dropout_rate_hz``, exponential lengths of mean
  ``dropout_mean_s``, drawn for each beam).

With an ideal vehicle (no body motion, IMU axes turned so that the vehicle moves along
u, r = 0, tau = 0) the forward reading is ``(1 + k) s`` to rounding: the earlier
simulator's model, as a special case of the spec.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.signal import lfilter

from ldvsig.track import Track

from .. import earth

__all__ = ["LdvHead", "ldv_axes", "head_velocity", "beam_reading", "BeamReading",
           "frame_readings", "simulate_ldv_tracks", "BEAMS"]

BEAMS = ("forward", "aft")


@dataclasses.dataclass(frozen=True)
class LdvHead:
    """The true LDV as mounted on the vehicle.

    Attributes
    ----------
    mount_yaw_rad, mount_pitch_rad : float
        True mount angles of the LDV frame in the IMU body frame, rad.
    beam_angle_deg : float
        True beam angle theta, deg.
    scale_error : float
        True scale error k (each beam reads (1 + k) times the ideal reading).
    lever_arm_m : tuple of 3 float
        True lever arm from the IMU to the head, body RFU, m.
    latency_s : float
        True latency tau, s (a frame tagged t measures the interval centred on t - tau).
    """

    mount_yaw_rad: float = 0.0
    mount_pitch_rad: float = 0.0
    beam_angle_deg: float = 80.0
    scale_error: float = 0.0
    lever_arm_m: tuple = (0.0, 0.0, 0.0)
    latency_s: float = 0.0

    def __post_init__(self):
        r = tuple(float(x) for x in np.broadcast_to(np.asarray(self.lever_arm_m, float), (3,)))
        object.__setattr__(self, "lever_arm_m", r)
        if not 0.0 <= self.beam_angle_deg < 90.0:
            raise ValueError(f"beam_angle_deg must be in [0, 90), got {self.beam_angle_deg!r}")
        for name in ("mount_yaw_rad", "mount_pitch_rad", "scale_error", "latency_s"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"LdvHead.{name} must be finite, got {getattr(self, name)!r}")

    @property
    def axes(self):
        """(u, w): the LDV's forward and up axes in the body frame."""
        return ldv_axes(self.mount_yaw_rad, self.mount_pitch_rad)


def ldv_axes(yaw_rad, pitch_rad):
    """The LDV's forward axis u and up axis w in the body frame (the spec's formula).

    Parameters
    ----------
    yaw_rad, pitch_rad : float
        Mount yaw (toward body right) and pitch (up), rad.

    Returns
    -------
    u, w : ndarray, shape (3,)
    """
    sy, cy = math.sin(yaw_rad), math.cos(yaw_rad)
    sp, cp = math.sin(pitch_rad), math.cos(pitch_rad)
    return np.array([sy * cp, cy * cp, sp]), np.array([-sy * sp, -cy * sp, cp])


def head_velocity(traj, t, *, lever_arm_m=(0.0, 0.0, 0.0), mat_bv=None):
    """Velocity of the LDV head over the ground in the body frame, m/s.

    Parameters
    ----------
    traj : nav.sim.trajectory.Trajectory
    t : array_like
        Times, s.
    lever_arm_m : array_like, shape (3,)
        Lever arm r from the IMU to the head, body frame, m.
    mat_bv : array_like, shape (3, 3), optional
        C_v^b, vehicle to IMU body rotation (identity).

    Returns
    -------
    v_l_b : ndarray, shape t.shape + (3,)
        ``v_b + omega_eb^b x r``.
    ground_speed : ndarray, shape of t
        The vehicle's ground speed s (m/s).
    """
    t = np.asarray(t, dtype=float)
    k = traj.kinematics(t)
    r = np.asarray(lever_arm_m, dtype=float).reshape(3)
    vel_v = k.vel_v
    if np.any(r != 0):
        lat, _, h = traj.position(t)
        w_en = earth.omega_en_n(lat, h, k.vel_n)
        w_eb_v = k.omega_nv_v + np.einsum("...ji,...j->...i", k.mat_nv, w_en)
        vel_v = vel_v + np.cross(w_eb_v, (r if mat_bv is None else np.asarray(mat_bv).T @ r))
    if mat_bv is not None:
        vel_v = vel_v @ np.asarray(mat_bv, dtype=float).T
    return vel_v, k.speed


def beam_reading(v_l_b, u, w, beam_angle_deg, *, beam="forward", scale_error=0.0):
    """The spec's LDV reading of a head velocity, forward-positive, m/s.

    ``(1 + k)(u . v_L - tan(theta) w . v_L)`` for the forward beam and
    ``(1 + k)(u . v_L + tan(theta) w . v_L)`` for the aft beam of a Janus pair.

    Parameters
    ----------
    v_l_b : array_like, shape (..., 3)
        Head velocity over the ground, body frame, m/s.
    u, w : array_like, shape (3,)
        LDV forward and up axes in the body frame.
    beam_angle_deg : float
        Beam angle theta, deg.
    beam : {"forward", "aft"}
    scale_error : float
        Scale error k.
    """
    if beam not in BEAMS:
        raise ValueError(f"beam must be one of {BEAMS}, got {beam!r}")
    v = np.asarray(v_l_b, dtype=float)
    sign = -1.0 if beam == "forward" else 1.0
    tan = math.tan(math.radians(beam_angle_deg))
    return (1.0 + scale_error) * (v @ np.asarray(u, float) + sign * tan * (v @ np.asarray(w,
                                                                                         float)))


class BeamReading:
    """The noise-free reading of one beam as a picklable callable of time (raw synthesis).

    ``BeamReading(traj, head, mat_bv=None, beam="forward", delay_s=0)(t)``: the point
    reading at times ``t - delay_s`` (s), m/s (a raw capture sample stamped t that sees the
    surface at t - tau has ``delay_s = tau``).
    """

    def __init__(self, traj, head, *, mat_bv=None, beam="forward", delay_s=0.0):
        self.traj, self.head, self.beam = traj, head, beam
        self.mat_bv = None if mat_bv is None else np.asarray(mat_bv, dtype=float)
        self.delay_s = float(delay_s)

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        if self.delay_s:
            t = np.clip(t - self.delay_s, 0.0, self.traj.duration_s)
        v_l, _ = head_velocity(self.traj, t, lever_arm_m=self.head.lever_arm_m,
                               mat_bv=self.mat_bv)
        u, w = self.head.axes
        return beam_reading(v_l, u, w, self.head.beam_angle_deg, beam=self.beam,
                            scale_error=self.head.scale_error)


def frame_readings(traj, head, *, rate_hz=50.0, duration_s=None, mat_bv=None,
                   beams=("forward",), nodes=None, chunk=50_000):
    """Noise-free frame means of the readings (module docstring: frames and latency).

    Returns
    -------
    t : ndarray, (m,)
        Frame tags, s.
    readings : dict
        Beam name -> (m,) mean reading over each frame's (latency-shifted) interval, m/s.
    speed : ndarray, (m,)
        Mean ground speed over the same intervals, m/s.
    """
    end = traj.duration_s if duration_s is None else float(duration_s)
    m = int(math.floor(end * rate_hz + 1e-9))
    dt = 1.0 / rate_hz
    t0 = np.arange(m) * dt
    if nodes is None:
        nodes = 4 if getattr(traj, "body", None) is None else 3
    x, wq = np.polynomial.legendre.leggauss(int(nodes))
    wq = 0.5 * wq
    u, w = head.axes
    out = {b: np.empty(m) for b in beams}
    speed = np.empty(m)
    for i0 in range(0, m, chunk):
        i1 = min(i0 + chunk, m)
        tn = (t0[i0:i1, None] - head.latency_s) + 0.5 * dt * (1.0 + x[None, :])
        tn = np.clip(tn, 0.0, traj.duration_s)
        v_l, s = head_velocity(traj, tn, lever_arm_m=head.lever_arm_m, mat_bv=mat_bv)
        speed[i0:i1] = s @ wq
        for b in beams:
            out[b][i0:i1] = beam_reading(v_l, u, w, head.beam_angle_deg, beam=b,
                                         scale_error=head.scale_error) @ wq
    return t0 + 0.5 * dt, out, speed


def _gauss_markov_1d(rng, n, dt, sigma, tau):
    phi = math.exp(-dt / tau)
    e = rng.standard_normal(n) * (sigma * math.sqrt(1.0 - phi * phi))
    if n:
        e[0] = sigma * rng.standard_normal()
    return lfilter([1.0], [1.0, -phi], e)


def _track(t, v_clean, speed, rng, rng_c, *, noise, noise_floor_mps, gm_noise, gm_tau_s,
           min_speed_mps, dropouts, dropout_rate_hz, dropout_mean_s, duration_s, rate_hz,
           wavelength_m, beam_angle_deg, beam):
    """One beam's track from its clean frame readings (the draws in the earlier order)."""
    m = len(t)
    dt = 1.0 / rate_hz
    sigma = np.sqrt((noise * v_clean) ** 2 + noise_floor_mps ** 2)
    v = v_clean + sigma * rng.standard_normal(m)
    if gm_noise > 0:
        v = v + np.abs(v_clean) * _gauss_markov_1d(rng_c, m, dt, gm_noise, gm_tau_s)
    valid = np.abs(speed) >= min_speed_mps
    if dropout_rate_hz > 0 and m:
        n_drop = rng.poisson(dropout_rate_hz * duration_s)
        starts = rng.uniform(0.0, duration_s, n_drop)
        lengths = rng.exponential(dropout_mean_s, n_drop)
        for a, L in zip(starts, lengths, strict=True):
            i0, i1 = np.searchsorted(t, [a, a + L])
            valid[i0:i1] = False
    for a, L in dropouts:
        i0, i1 = np.searchsorted(t, [a, a + L])
        valid[i0:i1] = False
    v = np.where(valid, v, np.nan)
    sigma = np.sqrt((noise * np.abs(v)) ** 2 + noise_floor_mps ** 2)
    k = 2.0 * math.cos(math.radians(beam_angle_deg)) / wavelength_m
    f = v * k
    snr = np.where(valid, 20.0 + rng.standard_normal(m), np.nan)
    attrs = {"source": "nav.sim.drive"}
    if beam != "forward":
        attrs["beam"] = beam
    return Track(t=t, velocity_mps=v, valid=valid, f_doppler_hz=f, snr_db=snr,
                 width_hz=0.005 * np.abs(f), velocity_sigma_mps=sigma, rate_hz=rate_hz,
                 wavelength_m=wavelength_m, beam_angle_deg=beam_angle_deg,
                 estimator="simulated", attrs=attrs)


def simulate_ldv_tracks(traj, head, rngs, *, mat_bv=None, janus=False, rate_hz=50.0,
                        noise=0.001, noise_floor_mps=0.0, gm_noise=0.0, gm_tau_s=1.0,
                        min_speed_mps=0.3, dropouts=(), dropout_rate_hz=0.0,
                        dropout_mean_s=1.0, wavelength_m=1.55e-6, beam_angle_deg=None,
                        duration_s=None, nodes=None):
    """The LDV track(s) of a trajectory (module docstring for the model).

    Parameters
    ----------
    traj : nav.sim.trajectory.Trajectory
    head : LdvHead
        The true LDV.
    rngs : sequence of numpy.random.Generator
        Four generators: white noise, dropouts and SNR of the forward beam; its coloured
        noise; the same two for the aft beam.
    mat_bv : array_like, shape (3, 3), optional
        C_v^b of the IMU (identity).
    janus : bool
        Also simulate the aft beam of a Janus pair.
    rate_hz : float
        Frame rate, Hz.
    noise, noise_floor_mps : float
        White noise: fraction of the reading (1-sigma) and floor, m/s.
    gm_noise, gm_tau_s : float
        Coloured (Gauss-Markov) noise: 1-sigma fraction of the reading and correlation
        time, s.
    min_speed_mps : float
        Frames slower than this are invalid (stand-still), m/s.
    dropouts : sequence of (start_s, length_s)
        Scheduled dropouts (both beams).
    dropout_rate_hz, dropout_mean_s : float
        Random dropouts per second and their mean length, s (per beam).
    wavelength_m : float
        Nominal wavelength (for ``f_doppler_hz``), m.
    beam_angle_deg : float, optional
        Nominal beam angle written to the track (default the head's true one), deg.
    duration_s : float, optional
        End time (default the trajectory's), s.
    nodes : int, optional
        Gauss-Legendre nodes per frame (default 4; 3 with body motion: over a 20 ms frame
        exact to 1e-12 m/s for 2.5 Hz heave).

    Returns
    -------
    forward : ldvsig.track.Track
    aft : ldvsig.track.Track or None
    clean : dict
        ``t`` (frame tags), ``forward`` (and ``aft``): noise-free frame readings, m/s;
        ``speed``: mean ground speed per frame, m/s.
    """
    end = traj.duration_s if duration_s is None else float(duration_s)
    beams = ("forward", "aft") if janus else ("forward",)
    t, clean, speed = frame_readings(traj, head, rate_hz=rate_hz, duration_s=end,
                                     mat_bv=mat_bv, beams=beams, nodes=nodes)
    nominal_theta = head.beam_angle_deg if beam_angle_deg is None else float(beam_angle_deg)
    kw = dict(noise=noise, noise_floor_mps=noise_floor_mps, gm_noise=gm_noise,
              gm_tau_s=gm_tau_s, min_speed_mps=min_speed_mps, dropouts=tuple(dropouts),
              dropout_rate_hz=dropout_rate_hz, dropout_mean_s=dropout_mean_s, duration_s=end,
              rate_hz=rate_hz, wavelength_m=wavelength_m, beam_angle_deg=nominal_theta)
    fwd = _track(t, clean["forward"], speed, rngs[0], rngs[1], beam="forward", **kw)
    aft = None
    if janus:
        aft = _track(t, clean["aft"], speed, rngs[2], rngs[3], beam="aft", **kw)
    return fwd, aft, {"t": t, "speed": speed, **clean}
