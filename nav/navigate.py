"""The navigation driver: alignment, pure INS or SINS/LDV, and RTS smoothing.

Sequence (``navigate``)
-----------------------
1. Coarse alignment (:func:`nav.align.coarse_align`) over the initial stand-still
   ``/init@static_s``.
2. Static fine alignment: the closed-loop error-state filter (:mod:`nav.filter`) runs
   from the start of the stand-still with zero-velocity updates (ZUPT) at every epoch of
   it; level converges to the accelerometer-bias limit and heading to the earth-rate
   (gyrocompassing) limit ``eps_E / (Omega cos L)``.  The attitude, its 1-sigma and the
   theoretical heading error (:func:`nav.align.predicted_alignment_errors` for the
   filter's tuning) are reported in the ``/nav`` attributes (``alignment_*``).
   With ``fine_alignment="inertial"`` (default) the filter starts from the inertial-frame
   alignment of :mod:`nav.inertial_align` and, at the end of the stand-still, takes its
   attitude, sensor biases and their covariance (a model that admits a swaying base).
3. Navigation.  ``mode="ins"``: free inertial (vertical velocity of motion along the
   vehicle's forward axis, see "Vertical channel"), covariance still propagated (reported
   sigmas).  ``mode="ins+ldv"``: the default ``beam20`` filter applies the measurement
   objects of :mod:`nav.measurements` every epoch (LDV beam or Janus pair with lever arm
   and latency, non-holonomic constraints; ZUPT at stops; GNSS positions in the
   ``ins+gnss`` and ``ins+ldv+gnss`` modes); the older ``paper14``/``extended18`` filters
   use LDV velocity updates along the LDV axis (or displacement increments,
   ``ldv_update="displacement"``).

Why the older filter failed on a real vehicle (issue 9)
-------------------------------------------------------
Measured with :mod:`nav.sim` (``scratch`` studies summarised; the figures are in the
README):

- It copied the LDV speed along the LDV axis and added a 3 mm/s "cross-track" velocity
  of zero, i.e. it assumed the vehicle moves along the LDV axis.  A car moves along its
  own forward axis, so a mount pitch p reads as a scale change tan(theta) p: on a drive
  with scale error 1000 ppm and mount pitch 0.1 deg at 60 deg, the old filter reported the
  scale 3040 ppm off with a 32 ppm sigma (and the mount pitch and yaw as zero), while the
  navigation itself stayed fine (it only needs the product).  The beam model
  (:mod:`nav.measurements`) predicts the reading from the INS's own 3-D velocity at the head
  (lever arm, latency) and estimates scale and pitch through it: a single beam observes
  only ``(1 + K)(1 + tan(theta)(p_L - p_v))`` and says so (its scale sigma stays at
  tan(theta) x the pitch prior); a Janus pair separates them (scale 5 ppm +- 20 ppm, pitch
  0.1002 deg for 0.1 deg, latency 4.95 +- 0.27 ms for 5 ms on a 4600 s drive).
- On a road with few turns the heading is observable only through forward
  accelerations (the ``[f x] phi`` coupling puts ``a dpsi`` into the lateral velocity)
  and through velocity-aided gyrocompassing, and mount yaw and heading enter the lateral
  residual identically.  So the heading follows whatever lateral velocity the model does
  not explain: the sideslip of every turn (2 cm/s at 5 m/s is 14 arcmin), ``omega x r``
  of an ignored lever arm, latency times lateral acceleration.  With white 1 cm/s
  non-holonomic noise and no sideslip allowance the heading ended 180-360 arcsec off with
  a 150 arcsec sigma on short real-vehicle drives (heading NEES 3.7); with the sideslip
  allowance of :class:`nav.measurements.Nhc` the NEES is 1.4.
- The position error of a few-turn drive is the integral of the heading error times the
  speed.  With ARW 0.001 deg/sqrt(h) a 300 s stand-still leaves the heading at the
  earth-rate limit ``ARW / (Omega cos L sqrt(T))`` of about 55 arcsec (60 arcsec with a
  64 arcsec sigma in seed 1 of the Monte Carlo), the motion removes it only slowly
  (16 arcsec after 800 s of driving, 10 arcsec with a 26 arcsec sigma at the end), and
  10 arcsec over 40 km is 2 m of cross-track error per 10 arcsec: the residual-class IMU's
  error is set by the heading information the drive offers, not by its gyro biases.
- The held vertical channel drops ``2 Omega cos L v_U`` (1.3e-4 v_U m/s^2) from the
  horizontal Coriolis terms: 5.6 m after 960 s on the hilly loop with error-free sensors;
  with ins+ldv the older filter fed vertical-velocity corrections into the held channel and
  diverged.  The beam filter uses the vertical velocity of motion along the vehicle's
  forward axis with held or damped channels.
4. In-motion alignment (``in_motion=True``, automatic when ``static_s`` < 30 s): no
   stand-still needed.  Level from the mean specific force over the first second of
   motion minus the acceleration the LDV implies (``ds/dt u + omega x s u``), taken as
   the mid-window attitude and rotated back to the start with the gyro increments.
   The bank starts at the first epoch with valid LDV frames over it and just before it
   (an initial stand-still is skipped, not coasted through).
   Heading: a bank of ``in_motion_hypotheses`` (360, i.e. 1 deg apart) filters, each with
   heading 1-sigma of half the spacing and an initial covariance in which the velocity
   error is the image of the attitude and LDV errors (the start velocity is made from
   the LDV through the hypothesised attitude: without that correlation a wrong heading
   looks observable at once).  Heading is observable on the move only through the earth
   rate (velocity-aided gyrocompassing: a heading error tilts the platform at
   ``Omega cos L sin(d psi)``, which the LDV sees as a growing velocity error), so the
   hypotheses are ranked by their accumulated innovation log-likelihood; those more than
   ``in_motion_prune`` below the best are dropped every 5 s, and the best continues with
   its heading variance widened to that of the moment-matched mixture of the survivors,
   ``sum_k w_k (P_k + (psi_k - psi_best)^2)``, ``w_k ~ exp(loglik_k)`` (Bar-Shalom et
   al., eq. 11.6.6-8, about the selected mean).  The spacing matters: the per-hypothesis
   filters are linearised about their hypothesis, and with 5 deg spacing (2.5 deg 1-sigma)
   the first acceleration gives a spurious heading fix (heading errors of 0.3-0.7 deg at
   3-5 sigma on the 2-minute ``short`` drive; at 1 deg about 0.1 deg, within 2 sigma)
   (a multiple-model / Gaussian-sum start: Y. Bar-Shalom, X. R. Li, T. Kirubarajan,
   "Estimation with Applications to Tracking and Navigation", Wiley 2001, sec. 11.6; the
   velocity-aided in-motion alignment problem as in Y. Wu, X. Pan, "Velocity/position
   integration formula part I: application to in-flight coarse alignment", IEEE TAES
   49(2), 2013, here solved by hypothesis testing instead of their optimisation).

Epochs and windows
------------------
The filter predicts every ``predict_dt_s`` (default 0.1 s: F, Phi and Q of each sub-step
from the strapdown history, which is integrated once per epoch) and updates every
``update_interval_s`` (default 1 s, the epoch; the output /nav has one row per epoch).
LDV velocity updates use the mean over the epoch of the per-frame residuals
``v_INS(t_j) - C~(t_j) u s_j / (1 + K~)``, with the INS velocity and attitude
interpolated to each 50 Hz frame time (frame timing, not epoch timing, aligns the two
sensors).  The mean refers to the states at the frame times; it is referred to the
epoch end exactly for the attitude terms (``dv(t_j) = dv_end - (v_end - v(t_j)) x
phi``, so the attitude columns use ``w_mean + v_end - v_mean``) and to first order for
the rest (``x(t_j) = (I - F (t_end - t_j)) x_end``).  Without this the velocity-aided
filter is overconfident in heading (NEES about 3.6 instead of 1 in the Monte-Carlo test);
with it it is consistent.  The noise of the mean is the frame noise over the number of
frames plus a cross-track term ``ldv_cross_psd / T``.  Frame noise comes from the track's
``velocity_sigma_mps`` where finite, else ``ldv_speed_sigma_rel * |v| +
ldv_speed_sigma_floor_mps``.  Invalid frames are skipped.

Displacement-increment updates integrate the same per-frame residuals over
``displacement_interval_s`` into accumulator states (:mod:`nav.aiding`), whose rate
matrix is formed per prediction sub-step.

Vertical channel
----------------
``beam20``: pure INS "vehicle" (the strapdown runs free within an epoch and its vertical
velocity is set at each epoch end to that of motion along the motion frame's forward axis:
bounded, exact for a car without heave; 6 mm after 960 s on the hilly loop with error-free
sensors, against 5.6 m held); with aiding "free", aided by the beam and the NHC's vertical
row; "hold" and "damped" are accepted with aiding (the predictions then use the vertical
velocity of motion along the forward axis, and the vertical states get no measurement
columns).  Older layouts, pure INS: held.  ``extended18`` with the LDV: free, aided by
the vertical rows of the LDV update (height dead-reckoned along the LDV axis).
``paper14`` with the LDV: free between epochs, with the vertical velocity slaved to the
LDV's ``(C~ u s)_U`` at every epoch (``vertical="ldv"``), so grades do not corrupt the
horizontal channels.

Stand-stills (ZUPT)
-------------------
Every epoch inside ``/init@static_s``; in ``ins+ldv`` mode also any later epoch that lies
inside a stretch without valid LDV frames, at least 2 s from both ends of it, with the
last valid speed before and the first after below 0.5 m/s, and with the IMU still
(per-axis standard deviation of the specific force < 0.05 m/s^2, of the rate < 0.2
deg/s).  So neither an LDV dropout at speed nor the crawl of a start below the LDV's
minimum speed is taken for a stop (both would corrupt the attitude).  ZUPT 1-sigma
``zupt_sigma_mps`` (default 1 mm/s: a parked vehicle; raise it for an idling engine).

Gating
------
Chi-square gate at ``gate_probability`` on every LDV update; counts in the ``/nav``
attributes (``gate_<kind>_accepted``/``_rejected``, mean NIS per degree of freedom).
After ``gate_max_rejections`` consecutive rejections the next update is applied ungated
(``gate_forced``), so that a filter that lost the LDV (long gap) can recover.

LDV gaps and bad tracks
-----------------------
Epochs without valid LDV frames while moving coast on the INS (no update); the number
of coasting seconds, the gaps longer than ``max_ldv_gap_s`` and the longest gap are in
the ``/nav`` attributes (``ldv_coast_s``, ``ldv_long_gaps``, ``ldv_longest_gap_s``).  A
track with no valid frame, or whose valid frames do not overlap the IMU time span,
raises :class:`ldvsig.errors.InputError` in ``ins+ldv`` mode; partial overlap is
navigated (INS alone outside the track) and reported (``ldv_frames_outside_imu``).  Raw
captures (``/ldv/captures``) are processed into a track by :func:`_ldv_track_for`, the
single place a track is obtained (:mod:`nav.raw_ldv`, the ``ldv process`` pipeline).

Calibration
-----------
``calibration=`` (``--calibration CAL.json``) gives the starting LDV scale error and the
absolute mount angles (spec mount model ``u = [sin y cos p, cos y cos p, sin p]``; the
/nav estimates stay "true minus nominal"), and its ``*_sigma`` entries the initial LDV
state 1-sigma (at least :data:`CALIBRATION_SIGMA_FLOOR`), so the filter starts from what
the calibration knows instead of re-learning it.  A track that ``ldv process
--calibration`` already scaled (track attr ``calibration_source``) is not scaled again:
the scale part is skipped and reported (``calibration_notes``), the mount angles apply.

Extra measurements
------------------
``navigate(..., extra_updates=[hook])``: each hook is called after every epoch's own
update with the nominal state and returns None or ``(z, H, R)`` (e.g. the GNSS position
updates of :mod:`nav.road_calibration`); gated, fed back and counted like the LDV's.
"""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np

from ldvsig.errors import InputError
from ldvsig.progress import progress_bar

from . import _kernels, aiding
from . import rotations as rot
from .align import coarse_align, predicted_alignment_errors
from .earth import OMEGA_IE, gravity, radii
from .error_model import layout_for
from .filter import ErrorStateFilter, FilterTuning, GateCounter, chi2_threshold, correct_nominal
from .inertial_align import reset_filter, standstill_rows, static_alignment
from .options import DEFAULT_IMU_SPEC, NavOptions, default_tuning
from .result import NavResult
from .smoother import rts_smooth
from .strapdown import initial_state

__all__ = ["NavOptions", "NavRun", "navigate", "tuning_from_imu_spec", "default_tuning",
           "DEFAULT_IMU_SPEC", "heading_floor_m", "position_sigmas",
           "track_calibration_source", "CALIBRATION_SIGMA_FLOOR"]

_DEG = math.pi / 180.0
_ZUPT, _LDV, _DISP = "zupt", "ldv_velocity", "ldv_displacement"


def _uses_ldv(mode):
    return "ldv" in mode


@dataclasses.dataclass(frozen=True)
class NavRun:
    """Result of :func:`navigate`.

    Attributes
    ----------
    result : NavResult
        The filtered solution (one row per epoch).
    smoothed : NavResult or None
        The RTS-smoothed solution (``options.smooth``).
    alignment : dict
        Alignment report (attitude, sigmas, theory).
    stats : dict
        Gate counts, coasting, timing.
    """

    result: NavResult
    smoothed: NavResult | None
    alignment: dict
    stats: dict


def tuning_from_imu_spec(spec, **overrides):
    """A :class:`FilterTuning` from a DRIVESIM :class:`nav.sim.imu.ImuSpec` datasheet.

    Initial bias sigmas are the largest constant bias (or its sigma), never below
    0.001 deg/h and 0.01 mg; noise densities never below small floors so that the
    filter stays well conditioned on error-free data.
    """
    g_b = max(max(abs(x) for x in spec.gyro_bias_dph), spec.gyro_bias_sigma_dph, 1e-3)
    a_b = max(max(abs(x) for x in spec.accel_bias_mg), spec.accel_bias_sigma_mg, 1e-2)
    kw = dict(arw_deg_rt_h=max(spec.gyro_arw_dpsh, 2e-4),
              vrw_mps_rt_h=max(spec.accel_vrw_mpspsh, 5e-4),
              gyro_bias_deg_h=1.5 * g_b,
              gyro_bias_instability_deg_h=max(spec.gyro_instability_dph, 1e-4),
              gyro_bias_tau_s=spec.gyro_corr_s,
              accel_bias_mg=1.5 * a_b,
              accel_bias_instability_mg=max(spec.accel_instability_mg, 1e-3),
              accel_bias_tau_s=spec.accel_corr_s)
    kw.update(overrides)
    return FilterTuning(**kw)


def heading_floor_m(heading_error_rad, distance_m):
    """Cross-track error floor of velocity aiding on a one-direction drive, m.

    With velocity aiding in the body frame the heading error left by alignment is not
    observable from the velocity (it rotates the INS and the projected LDV velocity
    alike), so the position error grows as ``|heading error| * distance travelled``.
    """
    return abs(heading_error_rad) * distance_m


# ------------------------------------------------------------------------------------------
# LDV input
# ------------------------------------------------------------------------------------------
def _ldv_track_for(drive, *, options=None, progress=False):
    """The LDV velocity track to navigate with (the one place a track is obtained).

    Returns the drive's track; a drive holding raw captures (``/ldv/captures``) has them
    processed by :func:`nav.raw_ldv.track_from_captures` (the ``ldv process`` pipeline
    with the settings of :func:`nav.raw_ldv.process_config_for`), so navigating a raw
    drive equals ``ldv process`` then navigating the track.
    """
    if drive.ldv_track is not None:
        return drive.ldv_track
    if drive.ldv_captures:
        try:
            from .raw_ldv import track_from_captures
        except ImportError:  # pragma: no cover - E2E's module absent
            raise InputError("raw captures: run `ldv process` first", path=drive.path,
                             field="/ldv/captures", value=len(drive.ldv_captures)) from None
        return track_from_captures(drive, progress=progress)
    raise InputError("no LDV track in the drive", path=drive.path, field="/ldv")


#: Highest last valid LDV speed before (first after) a stretch without valid frames for
#: that stretch to be taken for a stop, m/s; raised to 1.5x the track's own lower speed
#: limit (its ``min_speed_mps`` attribute, written by ``ldv process``) when that is higher,
#: so that a pipeline whose band starts at 0.5 m/s still shows stops.
STOP_SPEED_MPS = 0.5


@dataclasses.dataclass(frozen=True)
class _LdvFrames:
    t: np.ndarray
    speed: np.ndarray
    sigma: np.ndarray
    dt: float
    gaps: dict
    stop_speed_mps: float = STOP_SPEED_MPS


def _stop_speed_mps(track):
    v = (track.attrs or {}).get("min_speed_mps")
    try:
        v = float(v)
    except (TypeError, ValueError):
        return STOP_SPEED_MPS
    return max(STOP_SPEED_MPS, 1.5 * v) if np.isfinite(v) and v > 0 else STOP_SPEED_MPS


def _ldv_frames(drive, track, options):
    """Valid LDV frames inside the IMU span, per-frame sigma, and a gap report."""
    t = track.t
    ok = track.valid & np.isfinite(track.velocity_mps) & np.isfinite(t)
    if not np.any(ok):
        raise InputError("LDV track has no valid frames", path=drive.path, field="/ldv/valid",
                         value=int(len(t)))
    t0, t1 = drive.imu_t[0], drive.imu_t[-1]
    inside = ok & (t > t0) & (t <= t1)
    if not np.any(inside):
        raise InputError(f"LDV valid frames ({t[ok][0]:.3f}..{t[ok][-1]:.3f} s) do not "
                         f"overlap the IMU time span ({t0:.3f}..{t1:.3f} s)",
                         path=drive.path, field="/ldv/t")
    tv = t[inside]
    v = track.velocity_mps[inside]
    sig = track.velocity_sigma_mps[inside]
    default = options.ldv_speed_sigma_rel * np.abs(v) + options.ldv_speed_sigma_floor_mps
    sig = np.where(np.isfinite(sig) & (sig > 0), sig, default)
    rate = track.rate_hz if np.isfinite(track.rate_hz) and track.rate_hz > 0 else None
    dt = 1.0 / rate if rate else float(np.median(np.diff(t))) if len(t) > 1 else 0.02
    d = np.diff(tv)
    long_ = d > options.max_ldv_gap_s
    gaps = {"ldv_valid_frames": int(inside.sum()), "ldv_frames": int(len(t)),
            "ldv_frames_outside_imu": int((ok & ~inside).sum()),
            "ldv_long_gaps": int(long_.sum()),
            "ldv_longest_gap_s": float(d.max()) if len(d) else 0.0}
    return _LdvFrames(tv, v, sig, float(dt), gaps, _stop_speed_mps(track))


#: Floors of the initial LDV state 1-sigma taken from a calibration (scale error
#: dimensionless, angles rad): a calibration is never trusted beyond 10 ppm / 3 arcsec
#: (the LDV may have drifted since, and a zero sigma would freeze the online estimate).
CALIBRATION_SIGMA_FLOOR = {"ldv_dK": 1e-5, "ldv_dyaw": 3.0 * _DEG / 3600.0,
                           "ldv_dpitch": 3.0 * _DEG / 3600.0}


def track_calibration_source(track):
    """The calibration already applied to a track (its ``calibration_source`` attr), or "".

    ``ldv process --calibration`` records the calibration it scaled the speeds with; such a
    track must not be scaled again.
    """
    from ldvsig.ldv_params import applied_calibration

    return "" if track is None else applied_calibration(track.attrs)


def _ldv_params(drive, track, calibration):
    """Initial LDV scale error and mount angles (rad), nominal ones, sigmas and notes.

    Returns
    -------
    ldv0 : tuple of float
        Initial scale error, mount yaw and mount pitch (rad).
    nominal : tuple of float
        The drive's nominal mount yaw and pitch (rad).
    sigmas : dict
        Initial 1-sigma of ``ldv_dK``, ``ldv_dyaw``, ``ldv_dpitch`` from the calibration's
        ``*_sigma`` entries (floored by :data:`CALIBRATION_SIGMA_FLOOR`); empty without a
        calibration or where it gives none (the tuning's defaults then apply).
    notes : list of str
        What was done with the calibration (e.g. scale skipped on a calibrated track).
    """
    nom = drive.ldv_nominal or {}
    yaw0 = nom.get("mount_yaw_deg", 0.0) * _DEG
    pitch0 = nom.get("mount_pitch_deg", 0.0) * _DEG
    k, yaw, pitch = 0.0, yaw0, pitch0
    sigmas, notes = {}, []
    if calibration is not None:
        from ldvsig.ldv_params import check_calibration_geometry

        check_calibration_geometry(
            calibration, wavelength_m=nom.get("wavelength_m", getattr(track, "wavelength_m", None)),
            beam_angle_deg=nom.get("beam_angle_deg", getattr(track, "beam_angle_deg", None)),
            path=drive.path, where="the drive's LDV")
        applied = track_calibration_source(track)
        if applied:
            # the track's speeds already carry a calibrated scale factor: do not scale twice
            name = calibration.source or "the given calibration"
            notes.append(f"LDV track already scaled by calibration '{applied}' (ldv process "
                         f"--calibration): the scale error of {name} is not applied again, "
                         f"its mount angles are")
        else:
            k = float(calibration.scale_error)
            if k == 0.0 and calibration.scale_factor_mps_per_hz:
                from ldvsig.ldv_params import nominal_scale_factor

                wl = nom.get("wavelength_m",
                             track.wavelength_m if track is not None else np.nan)
                th = nom.get("beam_angle_deg",
                             track.beam_angle_deg if track is not None else np.nan)
                k0 = nominal_scale_factor(wl, th)
                if np.isfinite(k0):
                    k = k0 / calibration.scale_factor_mps_per_hz - 1.0
        sg = calibration.sigmas or {}
        scale_sig = sg.get("scale_error")
        if scale_sig is None and sg.get("scale_factor_mps_per_hz") and \
                calibration.scale_factor_mps_per_hz:
            scale_sig = sg["scale_factor_mps_per_hz"] / calibration.scale_factor_mps_per_hz
        if scale_sig is not None:
            sigmas["ldv_dK"] = float(scale_sig)
        if calibration.mount_yaw_deg is not None:
            yaw = calibration.mount_yaw_deg * _DEG
            if sg.get("mount_yaw_deg") is not None:
                sigmas["ldv_dyaw"] = float(sg["mount_yaw_deg"]) * _DEG
        if calibration.mount_pitch_deg is not None:
            pitch = calibration.mount_pitch_deg * _DEG
            if sg.get("mount_pitch_deg") is not None:
                sigmas["ldv_dpitch"] = float(sg["mount_pitch_deg"]) * _DEG
        sigmas = {lab: max(v, CALIBRATION_SIGMA_FLOOR[lab]) for lab, v in sigmas.items()
                  if np.isfinite(v)}
    return (k, yaw, pitch), (yaw0, pitch0), sigmas, notes


# ------------------------------------------------------------------------------------------
# stand-still detection
# ------------------------------------------------------------------------------------------
def _still_epochs(drive, bounds, frames, options, static_end, *, margin_s=2.0):
    """Boolean per epoch: ZUPT at this epoch's end (see module docstring).

    Inside the initial stand-still every epoch is still.  Later (``ins+ldv`` only) an
    epoch is still when the IMU is still over it and it lies inside a stretch without
    valid LDV frames, at least ``margin_s`` from both ends of the stretch, with the
    last valid speed before and the first valid speed after the stretch at most
    ``frames.stop_speed_mps`` (0.5 m/s, or 1.5x the track's lower speed limit): an LDV
    dropout at speed, or the slow crawl of a start below the LDV's minimum speed, is never
    taken for a stop.
    """
    t = drive.imu_t
    still = bounds[1:] <= static_end + 1e-9
    if not _uses_ldv(options.mode) or frames is None:
        return still
    ft, fs = frames.t, np.abs(frames.speed)
    a = np.searchsorted(ft, bounds[:-1] - margin_s)
    b = np.searchsorted(ft, bounds[1:] + margin_s)
    n = len(ft)
    cand = (~still) & (b == a) & (a > 0) & (b < n)
    cand &= ~((bounds[:-1] - margin_s < static_end) & (a == 0))
    vstop = frames.stop_speed_mps
    ok_before = np.where(a > 0, fs[np.clip(a - 1, 0, n - 1)] <= vstop, True)
    ok_after = np.where(b < n, fs[np.clip(b, 0, n - 1)] <= vstop, True)
    cand &= ok_before & ok_after
    idx = np.searchsorted(t, bounds, side="right")
    dt = drive.imu_dt
    for e in np.flatnonzero(cand):
        i0, i1 = idx[e], idx[e + 1]
        if i1 - i0 < 3:
            continue
        if np.max(np.std(drive.dvel[i0:i1] / dt[i0:i1, None], axis=0)) > 0.05:
            continue
        if np.max(np.std(drive.dtheta[i0:i1] / dt[i0:i1, None], axis=0)) > 0.2 * _DEG:
            continue
        still[e] = True
    return still


# ------------------------------------------------------------------------------------------
def _interp_rows(tq, th, yh):
    """Linear interpolation of the rows of ``yh`` (m, k) at times ``tq``."""
    i = np.clip(np.searchsorted(th, tq, side="left"), 1, len(th) - 1)
    w = ((tq - th[i - 1]) / (th[i] - th[i - 1]))[:, None]
    return yh[i - 1] * (1.0 - w) + yh[i] * w


def _coarse(drive, t_end, tuning, lat, h):
    sel = drive.imu_t <= t_end
    if sel.sum() < 10:
        raise InputError("stand-still too short for coarse alignment", path=drive.path,
                         field="/init@static_s", value=drive.static_s)
    return coarse_align(drive.dtheta[sel], drive.dvel[sel], t=drive.imu_t[sel], lat=lat, h=h,
                        gyro_bias_sigma_radps=tuning.gyro_bias_deg_h * _DEG / 3600.0,
                        accel_bias_sigma_mps2=tuning.accel_bias_mg * 9.80665e-3,
                        path=drive.path)


def _in_motion_level(drive, frames, t_a, t_b, ldv):
    """Pitch and roll from the mean specific force minus the LDV-implied acceleration.

    Over [t_a, t_b] the mean body specific force is ``f = a^b - g^b`` (earth rate
    neglected: ~1e-4 rad); with the body velocity ``v^b = s u`` along the LDV axis,
    ``a^b = ds/dt u + omega x v^b``, whose mean is ``(s(t_b) - s(t_a)) / T u +
    omega_mean x s_mean u`` (speeds interpolated from the LDV frames to t_a and t_b).
    ``f - a^b`` is the reaction to gravity, whose direction in b gives pitch and roll.

    Returns
    -------
    pitch, roll : float
        rad.
    """
    sel = (drive.imu_t > t_a) & (drive.imu_t <= t_b)
    dur = float(np.sum(drive.imu_dt[sel]))
    f_b = drive.dvel[sel].sum(0) / dur
    w_b = drive.dtheta[sel].sum(0) / dur
    k = 1.0 + ldv[0]
    s_a = float(np.interp(t_a, frames.t, frames.speed)) / k
    s_b = float(np.interp(t_b, frames.t, frames.speed)) / k
    a, b = np.searchsorted(frames.t, [t_a, t_b])
    s_mean = float(np.mean(frames.speed[a:b])) / k if b > a else 0.5 * (s_a + s_b)
    u, _, _ = aiding.mount_axis(ldv[1], ldv[2])
    acc_b = (s_b - s_a) / max(t_b - t_a, 1e-6) * u + np.cross(w_b, s_mean * u)
    g_b = f_b - acc_b
    g_b = g_b / np.linalg.norm(g_b)
    # C_b^n maps g_b to [0, 0, 1]: pitch = asin(g_b_y), roll = -atan2(g_b_x, g_b_z)
    pitch = math.asin(float(np.clip(g_b[1], -1, 1)))
    roll = -math.atan2(float(g_b[0]), float(g_b[2]))
    return pitch, roll


# ------------------------------------------------------------------------------------------
# the beam20 filter's measurement objects
# ------------------------------------------------------------------------------------------
def _beam_setup(drive, o, track, frames, vertical, tuning):
    """Measurement objects and vertical-channel handling of a ``beam20`` run."""
    from . import measurements as ms

    out = {"ldv": None, "aiding": [], "zupt": ms.Zupt(sigma_mps=o.zupt_sigma_mps),
           "context": ms.EpochContext,
           "vertical_aided": vertical == "free", "slave": vertical == "vehicle"}
    janus = False
    if _uses_ldv(o.mode) and frames is not None:
        nom = drive.ldv_nominal or {}
        theta = float(nom.get("beam_angle_deg", track.beam_angle_deg if track is not None
                              else float("nan")))
        if not math.isfinite(theta):
            raise InputError("beam model needs the beam angle", path=drive.path,
                             field="/ldv@beam_angle_deg", value=theta)
        lever = np.asarray(getattr(drive, "ldv_lever_arm_m", np.zeros(3)), dtype=float)
        beam_dir = getattr(drive, "ldv_beam", "forward") or "forward"
        fwd = ms.LdvBeam(frames.t, frames.speed, frames.sigma, beam_angle_deg=theta,
                         beam=beam_dir, lever_arm_m=lever, model_psd=o.ldv_model_psd,
                         model_psd_rel=o.ldv_model_psd_rel)
        obj = fwd
        aft_track = getattr(drive, "ldv_aft_track", None)
        if aft_track is not None:
            fr2 = _ldv_frames(drive, aft_track, o)
            nom2 = getattr(drive, "ldv_aft_nominal", None) or nom
            theta2 = float(nom2.get("beam_angle_deg", theta))
            lever2 = getattr(drive, "ldv_aft_lever_arm_m", None)
            lever2 = lever if lever2 is None else np.asarray(lever2, dtype=float)
            lat2 = getattr(drive, "ldv_aft_latency_s", None)
            # one latency state: the aft track's nominal latency relative to /ldv's shifts
            # its time tags
            shift = 0.0 if lat2 is None else float(lat2) - float(drive.ldv_latency_s or 0.0)
            aft = ms.LdvBeam(fr2.t - shift, fr2.speed, fr2.sigma, beam_angle_deg=theta2,
                             beam="aft" if beam_dir == "forward" else "forward",
                             lever_arm_m=lever2, model_psd=o.ldv_model_psd,
                             model_psd_rel=o.ldv_model_psd_rel)
            obj = ms.JanusPair(fwd, aft)
            janus = True
        out["ldv"] = obj
        out["aiding"].append(obj)
    aided = o.mode != "ins"
    if (o.nhc if o.nhc is not None else aided) and aided:
        out["aiding"].append(ms.Nhc(sigma_lateral_mps=o.nhc_sigma_lateral_mps,
                                    sigma_vertical_mps=o.nhc_sigma_vertical_mps,
                                    sideslip_deg_per_g=o.nhc_sideslip_deg_per_g))
    if "gnss" in o.mode:
        if drive.gnss_t is None or len(drive.gnss_t) == 0:
            raise InputError("GNSS mode needs /gnss positions", path=drive.path,
                             field="/gnss/t")
        sig = drive.gnss_sigma_m if drive.gnss_sigma_m is not None else 5.0
        out["aiding"].append(ms.GnssPosition(drive.gnss_t, drive.gnss_lla, sig,
                                             lever_arm_m=o.gnss_lever_arm_m))
    rel = tuning.ldv_rel_pitch_sigma_deg
    out["rel_pitch_sigma"] = None if rel is None else rel * _DEG
    out["janus"] = janus
    return out


def _tie_pitch(filt, rel_sigma):
    """Prior of the LDV pitch as the motion's pitch plus a relative pitch of ``rel_sigma``.

    ``p_L = p_v + d``: P[pL, pL] = s_v^2 + s_d^2, P[pL, pv] = s_v^2 (the relative pitch is
    what a single beam cannot tell from the scale; see :mod:`nav.measurements`).
    """
    lay = filt.layout
    i, j = lay.index("ldv_dpitch"), lay.index("veh_dpitch")
    if i is None or j is None or rel_sigma is None:
        return
    sv2 = filt.p[j, j]
    filt.p[i, :] = 0.0
    filt.p[:, i] = 0.0
    filt.p[i, i] = sv2 + rel_sigma**2
    filt.p[i, j] = filt.p[j, i] = sv2


# ------------------------------------------------------------------------------------------
class _Run:
    """One filter pass over the drive (mutable bookkeeping of a single run)."""

    def __init__(self, drive, options, frames, ldv_params, layout, filt, bounds, still,
                 n_sub, store_smoother, t_motion_start=None, beam=None):
        self.drive = drive
        self.o = options
        self.frames = frames
        self.layout = layout
        self.f = filt
        self.bounds = bounds
        self.still = still
        self.n_sub = n_sub
        self.store = store_smoother
        self.gates = GateCounter()
        self.rows = {2: chi2_threshold(options.gate_probability, 2),
                     3: chi2_threshold(options.gate_probability, 3)}
        self.loglik = 0.0
        self.coast_s = 0.0
        self.forced = 0
        self._rejected_in_row = 0
        self.t_motion_start = t_motion_start
        self.out = {k: [] for k in ("t", "lat", "lon", "h", "vel", "quat", "gyro", "accel",
                                    "ldv", "sig", "nis", "kind")}
        self.sm = {k: [] for k in ("p_prior", "p_post", "phi", "corr", "x_post")}
        self._phi_acc = None
        self._reset_pending = False
        self._disp_every = max(1, int(round(options.displacement_interval_s
                                            / options.update_interval_s)))
        self._disp = dict(z=None, r=None, n=0)
        lat_g = float(filt.nav.lat)
        self._g_mps2 = float(gravity(lat_g, filt.nav.h))
        self.slave_vertical = (not layout.vertical and options.mode == "ins+ldv"
                               and (options.vertical in (None, "ldv")))
        # measurement objects of the beam20 filter (nav.measurements)
        self.beam = beam
        if beam is not None:
            _tie_pitch(filt, beam["rel_pitch_sigma"])
        self.n_rejected = {}
        self.idx = np.searchsorted(drive.imu_t, bounds, side="right")
        self.imu_dt = drive.imu_dt
        self._record(None, None, np.nan, 0)

    # -- bookkeeping ---------------------------------------------------------------------
    def _record(self, p_prior, phi, nis, kind, corr=None):
        f, nav = self.f, self.f.nav
        o = self.out
        o["t"].append(nav.t)
        o["lat"].append(nav.lat)
        o["lon"].append(nav.lon)
        o["h"].append(nav.h)
        o["vel"].append(nav.vel_n.copy())
        o["quat"].append(nav.quat_nb.copy())
        o["gyro"].append(f.gyro_bias.copy())
        o["accel"].append(f.accel_bias.copy())
        o["ldv"].append(f.ldv_params)
        o["sig"].append(np.sqrt(np.maximum(f.p.diagonal()[:f.n], 0.0)))
        o["nis"].append(nis)
        o["kind"].append(kind)
        if self.store:
            s = self.sm
            n = len(f.x)
            s["p_post"].append(f.p.copy())
            s["p_prior"].append(f.p.copy() if p_prior is None else p_prior)
            s["phi"].append(np.eye(n) if phi is None else phi)
            s["corr"].append(np.zeros(n) if corr is None else corr)
            s["x_post"].append(f.x.copy())

    # -- one epoch ------------------------------------------------------------------------
    def epoch(self, e):
        """Predict over epoch ``e`` in sub-steps, then update (ZUPT / LDV) and feed back."""
        f, o = self.f, self.o
        t_a, t_b = self.bounds[e], self.bounds[e + 1]
        i0, i1 = self.idx[e], self.idx[e + 1]
        phi_ep = None
        if self.store:
            phi_ep = np.eye(len(f.x))
            if self._reset_pending:
                phi_ep[f.n:, :] = 0.0
        if self._reset_pending:
            f.reset_aux()
            self._reset_pending = False
        if self.layout.name == "beam20":
            return self._epoch_beam(e)
        use_ldv = o.mode == "ins+ldv" and self.frames is not None
        moving_ldv = use_ldv and not self.still[e]
        disp = o.ldv_update == "displacement" and use_ldv
        fr = self.frames
        ja, jb = (np.searchsorted(fr.t, [t_a, t_b], side="right") if use_ldv else (0, 0))
        th = vh = qh = None
        if i1 > i0:
            hist, th, vh, qh, c_all, last, f_n, dts, _ = self._integrate_epoch(i0, i1, t_a,
                                                                               t_b)
            aux_h = None
            if disp and jb > ja:
                aux_h = self._disp_accumulate(fr, ja, jb, th, vh, qh, hist.t[last])
            phi = f.propagate(hist.lat[last], hist.h[last], hist.vel_n[last], c_all[last],
                              f_n, dts, aux_h=aux_h)
            if phi_ep is not None:
                phi_ep = phi @ phi_ep
        p_prior = f.p.copy() if self.store else None
        x_prior = f.x.copy()
        kind, nis = 0, np.nan
        rows = aiding.horizontal_rows(self.layout)
        if self.still[e]:
            z, h, r = aiding.zupt_update(self.layout, f.nav.vel_n, sigma_mps=o.zupt_sigma_mps)
            res = f.update(z, f.pad(h), r, gate=None)
            self.gates.add(_ZUPT, res)
            kind, nis = 1, res.nis
        elif moving_ldv and not disp:
            if jb - ja >= 3 and th is not None:
                res = self._velocity_update(fr, ja, jb, th, vh, qh, len(rows))
                kind, nis = (2 if res.accepted else 4), res.nis
            else:
                self.coast_s += t_b - t_a
        elif disp and moving_ldv and (e + 1) % self._disp_every == 0:
            if self._disp["n"] >= 3:
                res = self._displacement_update(len(rows))
                kind, nis = (3 if res.accepted else 4), res.nis
            self._reset_pending = True
            self._disp = dict(z=None, r=None, n=0)
        if disp and moving_ldv and jb - ja == 0:
            self.coast_s += t_b - t_a
        corr = None
        if kind in (1, 2, 3):
            corr = f.x - x_prior
            f.feedback()
        if self.slave_vertical:
            self._slave_vertical(e, fr, ja, jb, th, vh, qh)
        self._record(p_prior, phi_ep, nis, kind, corr)

    def _integrate_epoch(self, i0, i1, t_a, t_b):
        """Strapdown over IMU samples ``i0:i1`` of the epoch ``t_a..t_b``, and what the
        prediction and the measurements need of it.

        Returns
        -------
        hist : strapdown history; th, vh, qh : times (s), ENU velocity (m/s) and attitude
        quaternions from the epoch start on; c_all : C_b^n per sample; last : index of the
        last sample of each prediction sub-step; f_n : mean specific force per sub-step
        (ENU, m/s^2); dts : sub-step lengths (s); omega_b : see below.

        ``omega_b``: the bias-compensated body rate over the earth per sample (rad/s, row
        0 repeating row 1; the beam measurements' ``EpochContext.omega_b``).  Computed by
        ``nav._kernels.epoch_samples_kernel`` (plain twin: :func:`_epoch_samples_reference`).
        """
        d, f = self.drive, self.f
        t_start = f.nav.t
        v_start, q_start = f.nav.vel_n.copy(), f.nav.quat_nb.copy()
        gb = f.gyro_bias.copy()
        dt = self.imu_dt[i0:i1]
        hist, dvc = f.integrate(d.imu_t[i0:i1], d.dtheta[i0:i1], d.dvel[i0:i1], dt)
        k = len(hist.t)
        th = np.empty(k + 1)
        th[0], th[1:] = t_start, hist.t
        vh = np.empty((k + 1, 3))
        vh[0], vh[1:] = v_start, hist.vel_n
        qh = np.empty((k + 1, 4))
        qh[0], qh[1:] = q_start, hist.quat_nb
        lat = f.nav.lat
        w_ie = np.array([0.0, OMEGA_IE * math.cos(lat), OMEGA_IE * math.sin(lat)])
        c_all, last, f_n, dts, om = _kernels.epoch_samples_kernel(
            np.ascontiguousarray(hist.t), np.ascontiguousarray(hist.quat_nb), dvc,
            np.ascontiguousarray(d.dtheta[i0:i1]), np.ascontiguousarray(dt), gb, w_ie,
            float(t_start), float(t_a), float(t_b), int(self.n_sub))
        return hist, th, vh, qh, c_all, last, f_n, dts, om

    def _epoch_beam(self, e):
        """One epoch of the beam20 filter: predict, then every measurement object in turn."""
        EpochContext = self.beam["context"]
        f, bm = self.f, self.beam
        t_a, t_b = self.bounds[e], self.bounds[e + 1]
        i0, i1 = self.idx[e], self.idx[e + 1]
        phi_ep = np.eye(len(f.x)) if self.store else None
        ctx = None
        if i1 > i0:
            hist, th, vh, qh, c_all, last, f_n, dts, om = self._integrate_epoch(i0, i1, t_a,
                                                                                t_b)
            phi = f.propagate(hist.lat[last], hist.h[last], hist.vel_n[last], c_all[last],
                              f_n, dts, total=self.store)
            if phi_ep is not None:
                phi_ep = phi @ phi_ep
            ctx = EpochContext(t_a, t_b, th, vh, qh, om, f, self._g_mps2,
                               vertical_aided=bm["vertical_aided"])
        p_prior = f.p.copy() if self.store else None
        x_prior = f.x.copy()
        kind, nis = 0, np.nan
        accepted = False
        if ctx is not None:
            objs = ([bm["zupt"]] + [m for m in bm["aiding"] if m.kind == "gnss"]
                    if self.still[e] else bm["aiding"])
            for obj in objs:
                m = obj.measure(ctx)
                if m is None:
                    if obj is bm["ldv"]:
                        self.coast_s += t_b - t_a
                    continue
                is_ldv = m.kind.startswith("ldv")
                gate = None if m.kind == "zupt" else self._gate_kind(m.kind, len(m.z))
                res = f.update(m.z, f.pad(m.h), m.r, gate=gate)
                self.n_rejected[m.kind] = 0 if res.accepted else \
                    self.n_rejected.get(m.kind, 0) + 1
                self.gates.add(m.kind, res)
                accepted |= res.accepted
                if m.kind == "zupt":
                    kind, nis = 1, res.nis
                elif is_ldv:
                    kind, nis = (2 if res.accepted else 4), res.nis
                    if np.isfinite(res.nis):
                        det = res.s[0, 0] if res.s.shape == (1, 1) else np.linalg.det(res.s)
                        self.loglik -= 0.5 * (res.nis + math.log(max(det, 1e-300)))
                elif m.kind == "gnss" and kind == 0:
                    kind, nis = (3 if res.accepted else 4), res.nis
        corr = None
        if accepted:
            corr = f.x - x_prior
            f.feedback()
        if bm["slave"]:
            self._slave_vehicle(e)
        self._record(p_prior, phi_ep, nis, kind, corr)

    def _gate_kind(self, kind, m):
        """Chi-square gate of ``m`` rows for measurement ``kind`` (None after too many
        consecutive rejections of that kind: see :meth:`_gate`)."""
        if self.n_rejected.get(kind, 0) >= self.o.gate_max_rejections:
            self.forced += 1
            self.n_rejected[kind] = 0
            return None
        g = self.rows.get(m)
        if g is None:
            g = self.rows[m] = chi2_threshold(self.o.gate_probability, m)
        return g

    def _slave_vehicle(self, e):
        """``vertical="vehicle"``: v_U of motion along the vehicle's forward axis (0 when still)."""
        from .measurements import _vertical_from_motion

        f = self.f
        vel = f.nav.vel_n.copy()
        if self.still[e]:
            vel[2] = 0.0
        else:
            c = rot.quat_to_mat(f.nav.quat_nb[None])
            vel = _vertical_from_motion(vel[None], c, f)[0]
        f.nav = f.nav.replace(vel_n=vel)

    def extra_update(self, name, z, h, r):
        """Apply an external measurement (an ``extra_updates`` hook of :func:`navigate`) at the
        epoch just run: gated update (chi-square at ``gate_probability``), feedback, and
        the epoch's output row replaced by the corrected state (update kind 5)."""
        f = self.f
        m = len(z)
        gate = self.rows.get(m)
        if gate is None:
            gate = self.rows[m] = chi2_threshold(self.o.gate_probability, m)
        x_before = f.x.copy()
        res = f.update(z, f.pad(np.atleast_2d(h)), r, gate=gate)
        self.gates.add(name, res)
        if not res.accepted:
            return res
        corr = f.x - x_before
        f.feedback()
        for key in self.out:
            self.out[key].pop()
        p_prior = phi = None
        if self.store:
            s = self.sm
            p_prior, phi = s["p_prior"][-1], s["phi"][-1]
            corr = corr + s["corr"][-1]
            for key in s:
                s[key].pop()
        self._record(p_prior, phi, res.nis, 5, corr)
        return res

    def _slave_vertical(self, e, fr, ja, jb, th, vh, qh):
        """LDV-slaved vertical channel (``vertical="ldv"``): v_U from the LDV, 0 when still."""
        f = self.f
        vel = f.nav.vel_n.copy()
        if self.still[e]:
            vel[2] = 0.0
        elif jb - ja >= 3 and th is not None:
            k = max(ja, jb - 10)
            _, w, _, _, _ = self._frames_state(fr, k, jb, th, vh, qh)
            vel[2] = float(np.mean(w[:, 2]))
        else:
            return
        f.nav = f.nav.replace(vel_n=vel)

    def _gate(self, m):
        """Chi-square gate for m rows; None (accept) after too many consecutive rejections.

        A filter that rejects every LDV update for ``gate_max_rejections`` epochs has
        diverged from the LDV (e.g. after a long gap); the next update is then applied
        ungated (counted in ``gate_forced``) so that it can recover.
        """
        if self._rejected_in_row >= self.o.gate_max_rejections:
            self.forced += 1
            return None
        return self.rows[m]

    def _count_rejection(self, res):
        self._rejected_in_row = 0 if res.accepted else self._rejected_in_row + 1

    def _frames_state(self, fr, ja, jb, th, vh, qh):
        tq = fr.t[ja:jb]
        v_ins = _interp_rows(tq, th, vh)
        q = _interp_rows(tq, th, qh)
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        c = rot.quat_to_mat(q)
        f = self.f
        w, wy, wp, ax = aiding.ldv_velocity_frames(c, fr.speed[ja:jb], scale_error=f.ldv_scale,
                                                    mount_yaw=f.ldv_yaw, mount_pitch=f.ldv_pitch)
        return v_ins, w, wy, wp, ax

    def _velocity_update(self, fr, ja, jb, th, vh, qh, m):
        f, o = self.f, self.o
        v_ins, w, wy, wp, ax = self._frames_state(fr, ja, jb, th, vh, qh)
        window = max(fr.t[jb - 1] - fr.t[ja] + fr.dt, fr.dt)
        z, h, r = aiding.ldv_velocity_update(
            self.layout, v_ins, w, wy, wp, ax, fr.sigma[ja:jb], scale_error=f.ldv_scale,
            cross_sigma_mps=math.sqrt(o.ldv_cross_psd / window))
        # the residual is the mean over the window of H x(t_j); refer it to the epoch end.
        # Velocity error: dv(t_j) = dv_end - (V_end - V(t_j)) x phi with V the specific-force
        # velocity, i.e. (to first order) the INS velocity change; so the attitude columns
        # use w_mean + (v_end - v_mean) (exact for any acceleration profile), and the other
        # couplings x(t_j) ~ (I - F (t_end - t_j)) x_end (F without its [f x] block).
        lag = float(th[-1] - np.mean(fr.t[ja:jb]))
        # specific-force velocity change: the INS velocity change minus gravity's part
        # (g^n = [0, 0, -g]), so the tilt -> horizontal velocity coupling is kept
        dvw = vh[-1] - v_ins.mean(0)
        dvw[2] += self._g_mps2 * lag
        ia = self.layout.indices("phi_E", "phi_N", "phi_U")
        rows = aiding.horizontal_rows(self.layout)
        sk = np.array([[0.0, -dvw[2], dvw[1]], [dvw[2], 0.0, -dvw[0]], [-dvw[1], dvw[0], 0.0]])
        h[:, ia] -= sk[rows]
        f_mod = f.last_f.copy()
        iv = self.layout.indices("dv_E", "dv_N", "dv_U")
        f_mod[np.ix_(iv, ia)] = 0.0
        h = h - lag * (h @ f_mod)
        res = f.update(z, f.pad(h), r, gate=self._gate(m))
        self._count_rejection(res)
        self.gates.add(_LDV, res)
        if np.isfinite(res.nis):
            self.loglik -= 0.5 * (res.nis + math.log(max(np.linalg.det(res.s), 1e-300)))
        return res

    def _disp_accumulate(self, fr, ja, jb, th, vh, qh, sub_end):
        """Accumulate the displacement residual and return the per-sub-step aux H (k, m, n)."""
        v_ins, w, wy, wp, ax = self._frames_state(fr, ja, jb, th, vh, qh)
        rows = aiding.horizontal_rows(self.layout)
        dt = fr.dt
        ks = len(sub_end)
        which = np.minimum(np.searchsorted(sub_end, fr.t[ja:jb], side="left"), ks - 1)
        f = self.f
        aux = np.zeros((ks, len(rows), f.n))
        iv = self.layout.indices("dv_E", "dv_N", "dv_U")
        for j in np.unique(which):
            sel = which == j
            h = aiding.ldv_jacobian(self.layout, w[sel].sum(0) * dt, wy[sel].sum(0) * dt,
                                    wp[sel].sum(0) * dt, scale_error=f.ldv_scale)
            # the dv columns integrate to the time span covered by the frames
            for r_, i in enumerate(iv):
                h[r_, i] = sel.sum() * dt
            aux[j] = h[rows]
        n = jb - ja
        zsum = (v_ins - w).sum(0) * dt
        sig2 = fr.sigma[ja:jb] ** 2 * dt * dt
        rr = (ax * sig2[:, None]).T @ ax
        a = ax.mean(0)
        rr += self.o.ldv_cross_psd * n * dt * (np.eye(3) - np.outer(a, a))
        st = self._disp
        st["z"] = zsum if st["z"] is None else st["z"] + zsum
        st["r"] = rr if st["r"] is None else st["r"] + rr
        st["n"] += n
        return aux

    def _displacement_update(self, m):
        f = self.f
        rows = aiding.horizontal_rows(self.layout)
        st = self._disp
        z = st["z"][rows]
        r = st["r"][np.ix_(rows, rows)] + np.eye(m) * 1e-10
        h = np.zeros((m, len(f.x)))
        h[:, f.n:] = np.eye(m)
        res = f.update(z, h, r, gate=self._gate(m))
        self._count_rejection(res)
        self.gates.add(_DISP, res)
        if np.isfinite(res.nis):
            self.loglik -= 0.5 * (res.nis + math.log(max(np.linalg.det(res.s), 1e-300)))
        return res

    # -- outputs ----------------------------------------------------------------------------
    def arrays(self):
        o = self.out
        return {"t": np.array(o["t"]), "lat": np.array(o["lat"]), "lon": np.array(o["lon"]),
                "h": np.array(o["h"]), "vel_n": np.array(o["vel"]),
                "quat_nb": np.array(o["quat"]), "gyro_bias": np.array(o["gyro"]),
                "accel_bias": np.array(o["accel"]), "ldv": np.array(o["ldv"]),
                "sig": np.array(o["sig"]), "nis": np.array(o["nis"]),
                "kind": np.array(o["kind"], dtype=np.int8)}


def _epoch_samples_reference(hist_t, hist_q, dvc, dtheta, dt, gyro_bias, w_ie, t_start, t_a,
                             t_b, n_sub):
    """Plain NumPy twin of ``nav._kernels.epoch_samples_kernel`` (the code it replaced)."""
    k = len(hist_t)
    c_all = rot.quat_to_mat(hist_q)
    fn = np.einsum("kij,kj->ki", c_all, dvc)
    sub_b = np.linspace(t_a, t_b, n_sub + 1)
    cut = np.searchsorted(hist_t, sub_b[1:-1], side="right")
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [k]])
    keep = ends > starts
    starts, ends = starts[keep], ends[keep]
    last = ends - 1
    t_prev = np.concatenate([[t_start], hist_t[last[:-1]]])
    dts = hist_t[last] - t_prev
    f_n = np.add.reduceat(fn, starts, axis=0) / dts[:, None]
    om = dtheta / dt[:, None] - gyro_bias
    om = om - np.einsum("kji,j->ki", c_all, w_ie)
    om = np.vstack([om[:1], om])
    return c_all, last, f_n, dts, om


def _to_result(arr, layout, nominal_mount, options, *, sig=None, description="", attrs=None,
               with_ldv=True):
    """NavResult from the per-epoch arrays of a run (or a smoothed copy)."""
    sig = arr["sig"] if sig is None else sig
    lat, h = arr["lat"], arr["h"]
    r_m, r_n = radii(lat)
    lla = np.column_stack([np.degrees(lat), np.degrees(arr["lon"]), h])
    att = np.degrees(rot.quat_nb_to_euler(arr["quat_nb"]))
    extra = {}

    def col(label):
        i = layout.index(label)
        return sig[:, i] if i is not None else np.full(len(lat), np.nan)

    pos_sig = np.column_stack([col("dlambda") * (r_n + h) * np.cos(lat),
                               col("dL") * (r_m + h), col("dh")])
    extra["pos_sigma_m"] = pos_sig
    extra["vel_sigma_mps"] = np.column_stack([col("dv_E"), col("dv_N"), col("dv_U")])
    extra["att_sigma_deg"] = np.degrees(np.column_stack([col("phi_E"), col("phi_N"),
                                                         col("phi_U")]))
    extra["gyro_bias_sigma_radps"] = np.column_stack([col("eps_x"), col("eps_y"),
                                                      col("eps_z")])
    extra["accel_bias_sigma_mps2"] = np.column_stack([col("nabla_x"), col("nabla_y"),
                                                      col("nabla_z")])
    if "nis" in arr:
        extra["update_nis"] = arr["nis"]
        extra["update_kind"] = arr["kind"]
    kw = {}
    if with_ldv:
        kw = dict(ldv_scale_error=arr["ldv"][:, 0], ldv_scale_error_sigma=col("ldv_dK"),
                  ldv_mount_yaw_rad=arr["ldv"][:, 1] - nominal_mount[0],
                  ldv_mount_yaw_rad_sigma=col("ldv_dyaw"))
        if layout.index("ldv_dpitch") is not None:
            kw.update(ldv_mount_pitch_rad=arr["ldv"][:, 2] - nominal_mount[1],
                      ldv_mount_pitch_rad_sigma=col("ldv_dpitch"))
        if layout.index("ldv_dtau") is not None and arr["ldv"].shape[1] >= 5:
            extra["ldv_latency_s"] = arr["ldv"][:, 3]
            extra["ldv_latency_s_sigma"] = col("ldv_dtau")
            extra["vehicle_pitch_rad"] = arr["ldv"][:, 4]
            extra["vehicle_pitch_rad_sigma"] = col("veh_dpitch")
    return NavResult(t=arr["t"], lla_deg=lla, vel_enu=arr["vel_n"], att_deg=att,
                     gyro_bias_radps=arr["gyro_bias"], accel_bias_mps2=arr["accel_bias"],
                     extra=extra, mode=options.mode, description=description,
                     attrs=attrs or {}, **kw)


def _smooth(run, arr):
    """RTS smoothing of a closed-loop run about its stored corrected nominal."""
    s = run.sm
    p_post = np.array(s["p_post"])
    p_prior = np.array(s["p_prior"])
    phi = np.array(s["phi"])
    corr = np.array(s["corr"])
    x_post = np.array(s["x_post"])
    x_prior = x_post - corr
    res = rts_smooth(x_post, p_post, x_prior, p_prior, phi)
    n = run.f.n
    dx = res.x[:, :n]
    out = correct_nominal(run.layout, dx, lat=arr["lat"], lon=arr["lon"], h=arr["h"],
                          vel_n=arr["vel_n"], quat_nb=arr["quat_nb"],
                          gyro_bias=arr["gyro_bias"], accel_bias=arr["accel_bias"],
                          ldv=arr["ldv"])
    sm = dict(arr)
    sm.update(out)
    sm["sig"] = np.sqrt(np.maximum(np.diagonal(res.p, axis1=1, axis2=2)[:, :n], 0.0))
    sm.pop("nis", None)
    sm.pop("kind", None)
    return sm


def navigate(drive, *, options=None, calibration=None, extra_updates=(), ldv_start=None,
             progress=False):
    """Navigate a drive: align, then pure INS or SINS/LDV; optionally RTS-smooth.

    Parameters
    ----------
    drive : nav.drive.Drive
        A drive loaded with (at least) /imu, /ldv and /init; /gnss and /truth are
        never used.
    options : NavOptions, optional
    calibration : ldvsig.ldv_params.Calibration, optional
        Replaces the nominal LDV scale and mount angles as the filter's starting values;
        its ``*_sigma`` entries become the initial LDV state 1-sigma (floored by
        :data:`CALIBRATION_SIGMA_FLOOR`).  On a track already scaled by ``ldv process
        --calibration`` (track attr ``calibration_source``) the scale is not applied
        again (reported in ``stats["calibration_notes"]`` and the /nav attrs).
    extra_updates : sequence of callables, optional
        Extra measurements (e.g. GNSS positions for a road calibration; never used by
        ``ldv navigate``).  After each epoch's own update every hook is called as
        ``hook(nav_state, layout)`` (:class:`nav.strapdown.NavState` at the epoch end,
        the :class:`nav.error_model.StateLayout`) and returns None or ``(z, h, r)`` in
        the conventions of :mod:`nav.aiding` (``h`` over the layout's error states); the
        update is chi-square gated, fed back, and counted in ``stats["gates"]`` under
        the hook's ``name`` attribute (default ``"extra"``).  Not applied during an
        in-motion alignment's hypothesis bank.
    ldv_start : tuple of float, optional
        Starting LDV scale error, mount yaw and pitch (rad) used as they are (overrides
        ``calibration``'s values; its sigmas still apply).
    progress : bool
        Show a progress bar.

    Returns
    -------
    NavRun

    Raises
    ------
    InputError
        Missing /init, too short a drive, a bad LDV track (see the module docstring).
    """
    import time

    o = options or NavOptions()
    tick = time.perf_counter()
    if drive.init is None:
        raise InputError("missing /init (start position and stand-still)", path=drive.path,
                         field="/init")
    if len(drive.imu_t) < 10:
        raise InputError("too few IMU samples", path=drive.path, field="/imu/t",
                         value=len(drive.imu_t))
    layout = layout_for(o.layout)
    lat0 = drive.init["lat_deg"] * _DEG
    lon0 = drive.init["lon_deg"] * _DEG
    h0 = drive.init["height_m"]
    t0 = float(drive.imu_t[0])
    static_s = float(drive.init["static_s"])
    track = frames = None
    if _uses_ldv(o.mode):
        track = _ldv_track_for(drive, options=o, progress=progress)
        frames = _ldv_frames(drive, track, o)
    ldv0, nominal_mount, cal_sig, cal_notes = _ldv_params(drive, track, calibration)
    if ldv_start is not None:
        ldv0 = tuple(float(v) for v in ldv_start)
        if len(ldv0) != 3 or not all(math.isfinite(v) for v in ldv0):
            raise InputError("ldv_start must be 3 finite numbers (scale error, yaw, pitch)",
                             field="ldv_start", value=ldv_start)
    if layout.name == "beam20":
        ldv0 = tuple(ldv0[:3]) + (float(drive.ldv_latency_s or 0.0), 0.0)
    in_motion = o.in_motion if o.in_motion is not None else static_s < 30.0
    if in_motion and not _uses_ldv(o.mode) and o.in_motion is None:
        raise InputError("stand-still too short for the static alignment pure INS needs "
                         "(< 30 s; --mode ins+ldv aligns on the move)", path=drive.path,
                         field="/init@static_s", value=static_s)
    if in_motion and not _uses_ldv(o.mode):
        raise InputError("in-motion alignment needs the LDV (mode ins+ldv)", field="mode",
                         value=o.mode)
    if o.vertical is None:
        if o.mode == "ins":
            vertical = "vehicle" if layout.name == "beam20" else "hold"
        else:
            vertical = "free" if layout.vertical else "ldv"
    else:
        vertical = o.vertical
    if vertical not in ("hold", "damped", "free", "ldv", "vehicle"):
        raise InputError("vertical channel must be hold, damped, free, vehicle or ldv",
                         field="vertical", value=vertical)
    if vertical == "vehicle" and layout.name != "beam20":
        raise InputError("the vehicle-slaved vertical channel needs the beam20 filter",
                         field="vertical", value=vertical)
    if vertical == "free" and not layout.vertical:
        raise InputError("a free vertical channel needs the extended18 filter (or use 'ldv')",
                         field="vertical", value=vertical)
    if vertical == "ldv" and (layout.vertical or o.mode != "ins+ldv"):
        raise InputError("the LDV-slaved vertical channel is for paper14 with the LDV",
                         field="vertical", value=vertical)
    strap_vertical = "free" if vertical in ("ldv", "vehicle") else vertical
    # epochs
    t_end = float(drive.imu_t[-1])
    # epochs on whole multiples of the update interval (the first one may be shorter)
    T = o.update_interval_s
    k0 = math.floor(t0 / T + 1e-9) + 1
    k1 = math.floor(t_end / T + 1e-9)
    if k1 < k0:
        raise InputError("drive shorter than one update interval", path=drive.path,
                         field="/imu/t", value=t_end - t0)
    bounds = np.concatenate([[t0], T * np.arange(k0, k1 + 1)])
    if bounds[1] - bounds[0] < 0.5 * T and len(bounds) > 2:
        bounds = np.delete(bounds, 1)
    n_ep = len(bounds) - 1
    n_sub = max(1, int(round(o.update_interval_s / o.predict_dt_s)))
    static_end = t0 + (0.0 if in_motion else static_s)
    still = _still_epochs(drive, bounds, frames, o, static_end)
    tn = o.tuning
    base_sig = {"dv_E": 0.05, "dv_N": 0.05, "dv_U": 0.05,
                **position_sigmas(o.position_sigma_m, lat0, h0)}
    base_sig.update(tn.sensor_sigmas(layout))
    # a calibration's own uncertainty replaces the tuning's default LDV sigmas (else the
    # filter re-learns the LDV parameters from scratch and the calibration gains nothing)
    base_sig.update({k: v for k, v in cal_sig.items() if k in base_sig})
    n_aux = len(aiding.horizontal_rows(layout)) if (o.ldv_update == "displacement"
                                                    and o.mode == "ins+ldv"
                                                    and layout.name != "beam20") else 0
    beam = None
    if layout.name == "beam20":
        beam = _beam_setup(drive, o, track, frames, vertical, tn)
    align = {}
    static_epochs = int(np.sum(bounds[1:] <= static_end + 1e-9))
    fine = None
    if not in_motion:
        ca = _coarse(drive, t0 + static_s, tn, lat0, h0)
        if o.fine_alignment == "inertial" and static_epochs > 0:
            fine = static_alignment(drive, bounds[static_epochs], tn, lat0, h0)
            ca = dataclasses.replace(ca, mat_nb=fine.mat_nb_start)
        hsig = max(ca.phi_sigma[2], 0.5 * _DEG) if o.heading_sigma_deg is None \
            else o.heading_sigma_deg * _DEG
        sig0 = dict(base_sig, phi_E=max(ca.phi_sigma[0], 1e-4), phi_N=max(ca.phi_sigma[1], 1e-4),
                    phi_U=hsig)
        sig0.update(dv_E=0.01, dv_N=0.01, dv_U=0.01)
        nav0 = initial_state(lat=lat0, lon=lon0, h=h0, t=t0, mat_nb=ca.mat_nb)
        filt = ErrorStateFilter(layout, tn, nav0, sig0, ldv_params=ldv0,
                                vertical=strap_vertical, n_aux=n_aux)
        run = _Run(drive, o, frames, ldv0, layout, filt, bounds, still, n_sub, o.smooth,
                   beam=beam)
        align["coarse_euler_deg"] = ca.euler_deg.tolist()
        align["coarse_euler_sigma_deg"] = ca.euler_sigma_deg.tolist()
        e_start = 0
    else:
        run, e_start, align = _in_motion_start(drive, o, frames, ldv0, layout, base_sig,
                                               bounds, still, n_sub, strap_vertical, n_aux,
                                               lat0, lon0, h0, progress, beam=beam)
    bar = progress_bar(range(e_start, n_ep), total=n_ep - e_start, desc="navigate",
                       unit="epoch", enabled=progress)
    hooks = [(getattr(hook, "name", "extra"), hook) for hook in extra_updates]
    for e in bar:
        run.epoch(e)
        for name, hook in hooks:
            meas = hook(run.f.nav, layout)
            if meas is not None:
                run.extra_update(name, *meas)
        if e + 1 == static_epochs and not in_motion:
            if fine is not None:
                align.update(reset_filter(run.f, fine))
            align.update(_alignment_report(run, lat0, h0, tn))
    arr_run = arr = run.arrays()
    if fine is not None:
        arr = standstill_rows(arr_run, fine, drive, layout)
    if not align.get("alignment_euler_deg") and not in_motion:
        align.update(_alignment_report(run, lat0, h0, tn))
    stats = {"gates": run.gates.summary(), "ldv_coast_s": run.coast_s,
             "gate_forced": run.forced,
             "filter_seconds": time.perf_counter() - tick, "calibration_notes": cal_notes,
             "ldv_initial_sigmas": {k: base_sig[k] for k in ("ldv_dK", "ldv_dyaw", "ldv_dpitch")
                                    if k in base_sig}}
    if frames is not None:
        stats.update(frames.gaps)
    desc = (f"closed-loop error-state Kalman filter ({layout.name}: {layout.n} states"
            f"{' + ' + str(n_aux) + ' displacement accumulators' if n_aux else ''}), "
            f"prediction {o.predict_dt_s:g} s, updates {o.update_interval_s:g} s, "
            f"{'LDV ' + o.ldv_update + ' aiding, ' if o.mode == 'ins+ldv' else ''}"
            f"ZUPT at stand-stills, chi2 gate p={o.gate_probability:g}, vertical {vertical}, "
            f"{'in-motion' if in_motion else 'static'} alignment")
    attrs = _attrs(o, layout, align, stats, vertical, in_motion, ldv0, calibration)
    with_ldv = _uses_ldv(o.mode)
    result = _to_result(arr, layout, nominal_mount, o, description=desc, attrs=attrs,
                        with_ldv=with_ldv)
    smoothed = None
    if o.smooth:
        sm = _smooth(run, arr_run)
        if fine is not None:
            sm = standstill_rows(sm, fine, drive, layout)
        attrs_s = dict(attrs, smoothed="RTS (closed-loop form, about the corrected nominal)")
        smoothed = _to_result(sm, layout, nominal_mount, o, description=desc + "; RTS smoothed",
                              attrs=attrs_s, with_ldv=with_ldv)
    stats["total_seconds"] = time.perf_counter() - tick
    return NavRun(result, smoothed, align, stats)


def position_sigmas(sigma_m, lat, h):
    """Initial 1-sigma of the position error states ``dL``, ``dlambda`` (rad) and ``dh`` (m)
    for ``sigma_m`` metres on each of east, north and up at latitude ``lat`` (rad), height
    ``h`` (m): ``dL = s / (R_M + h)``, ``dlambda = s / ((R_N + h) cos L)``."""
    r_m, r_n = radii(lat)
    return {"dL": sigma_m / (float(r_m) + h),
            "dlambda": sigma_m / ((float(r_n) + h) * math.cos(lat)), "dh": sigma_m}


def _alignment_report(run, lat, h, tuning):
    f = run.f
    eul = np.degrees(rot.quat_nb_to_euler(f.nav.quat_nb))
    sig = np.array([f.sigma("phi_E"), f.sigma("phi_N"), f.sigma("phi_U")])
    # theory: the heading error a gyro drift of the tuning's size leaves (east component
    # of a body bias of that size on every axis, worst case over heading)
    eps = tuning.gyro_bias_deg_h * _DEG / 3600.0 / 1.5
    nab = tuning.accel_bias_mg * 9.80665e-3 / 1.5
    theo = predicted_alignment_errors(np.array([eps, eps, eps]), np.array([nab, nab, nab]),
                                      lat, h=h)
    return {"alignment_t": float(f.nav.t), "alignment_euler_deg": eul.tolist(),
            "alignment_phi_sigma_deg": np.degrees(sig).tolist(),
            "alignment_heading_sigma_deg": float(np.degrees(sig[2])),
            "alignment_theory_heading_error_deg": float(np.degrees(abs(theo.heading))),
            "alignment_theory_level_error_deg": np.degrees(np.abs(theo.level)).tolist(),
            "alignment_theory_note": "eps_E / (Omega cos L) and nabla / g for biases of the "
                                     "filter tuning's size (nav.align.predicted_alignment_"
                                     "errors)",
            "earth_rate_heading_limit_deg": float(np.degrees(eps / (OMEGA_IE * math.cos(lat))))}


def _attrs(o, layout, align, stats, vertical, in_motion, ldv0, calibration):
    import json

    a = {"filter": layout.name, "filter_states": ",".join(layout.labels),
         "ldv_update": (("beam model" if layout.name == "beam20" else o.ldv_update)
                        if _uses_ldv(o.mode) else "none"),
         "update_interval_s": o.update_interval_s, "predict_dt_s": o.predict_dt_s,
         "gate_probability": o.gate_probability, "vertical_channel": vertical,
         "alignment": "in-motion" if in_motion else (
             "static (inertial-frame coarse + fine)" if o.fine_alignment == "inertial"
             else "static (coarse + ZUPT fine)"),
         "initial_position_sigma_m": (5.0 if in_motion else o.position_sigma_m),
         "ldv_initial_scale_error": ldv0[0], "ldv_initial_mount_yaw_rad": ldv0[1],
         "ldv_initial_mount_pitch_rad": ldv0[2],
         "calibration_source": "" if calibration is None else str(calibration.source),
         "calibration_notes": "\n".join(stats.get("calibration_notes", [])),
         "ldv_initial_sigmas": json.dumps(
             {k: float(v) for k, v in stats.get("ldv_initial_sigmas", {}).items()}),
         "tuning": json.dumps(dataclasses.asdict(o.tuning)),
         "ldv_coast_s": stats["ldv_coast_s"], "gate_forced": stats["gate_forced"],
         "filter_seconds": stats["filter_seconds"]}
    for kind, c in stats["gates"].items():
        a[f"gate_{kind}_accepted"] = c["accepted"]
        a[f"gate_{kind}_rejected"] = c["rejected"]
        a[f"gate_{kind}_mean_nis_per_dof"] = c["mean_nis_per_dof"]
    for k in ("ldv_valid_frames", "ldv_frames", "ldv_frames_outside_imu", "ldv_long_gaps",
              "ldv_longest_gap_s"):
        if k in stats:
            a[k] = stats[k]
    for k, v in align.items():
        a[k] = json.dumps(v) if isinstance(v, (list, dict)) else v
    return a


# ------------------------------------------------------------------------------------------
def _velocity_from_ldv_covariance(layout, p, mat_nb, speed, ldv):
    """Covariance of a start whose velocity was made from the LDV through the attitude.

    ``v~ = C~ u(y~, p~) s_m / (1 + K~)`` makes the velocity error a linear function of the
    other errors, ``dv = [v x] phi - v dK / (1 + K~) + C~ du/dy s dy + C~ du/dp s dp``
    (plus the LDV's own noise, the independent part already in ``p``): without this
    correlation a wrong heading hypothesis would look observable at once.
    """
    n = p.shape[0]
    t = np.eye(n)
    u, du_y, du_p = aiding.mount_axis(ldv[1], ldv[2])
    s = speed / (1.0 + ldv[0])
    v = mat_nb @ u * s
    iv = layout.indices("dv_E", "dv_N", "dv_U")
    rows = aiding.horizontal_rows(layout)
    ia = layout.indices("phi_E", "phi_N", "phi_U")
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    for r_, i in zip(rows, iv, strict=True):
        t[i, ia] = vx[r_]
        for lab, col in (("ldv_dK", -v / (1.0 + ldv[0])), ("ldv_dyaw", mat_nb @ du_y * s),
                         ("ldv_dpitch", mat_nb @ du_p * s)):
            j = layout.index(lab)
            if j is not None:
                t[i, j] = col[r_]
    return t @ p @ t.T


def _widen_to_mixture(f, filts, loglik):
    """Widen ``f``'s heading variance to that of the moment-matched mixture of ``filts``.

    ``P = sum_k w_k (P_k + (psi_k - psi_f)^2)`` with ``w_k ~ exp(loglik_k)`` (Y. Bar-Shalom,
    X. R. Li, T. Kirubarajan, "Estimation with Applications to Tracking and Navigation",
    Wiley 2001, eq. 11.6.6-8, taken about the selected filter's heading ``psi_f``, rad).
    The heading row and column of ``f.p`` are scaled, keeping its correlations; never
    narrowed.
    """
    ll = np.asarray(loglik, float)
    w = np.exp(ll - ll.max())
    w /= w.sum()
    i = f.layout.index("phi_U")
    psi0 = rot.quat_nb_to_euler(f.nav.quat_nb)[2]
    var = 0.0
    for wk, fk in zip(w, filts, strict=True):
        d = (rot.quat_nb_to_euler(fk.nav.quat_nb)[2] - psi0 + math.pi) % (2 * math.pi) - math.pi
        var += wk * (fk.p[i, i] + d * d)
    if var > f.p[i, i] > 0.0:
        k = math.sqrt(var / f.p[i, i])
        f.p[i, :] *= k
        f.p[:, i] *= k


def _in_motion_start(drive, o, frames, ldv0, layout, base_sig, bounds, still, n_sub, vertical,
                     n_aux, lat0, lon0, h0, progress, beam=None):
    """Bank of heading hypotheses on the move; returns the selected run."""
    # first epoch with LDV motion: not still, with valid LDV frames over the epoch and
    # one within 2.5 frame intervals of its start.  A stand-still at the start is not
    # flagged still here; coasting through it would let its drift pass for a heading
    # signature, and a start long before the first frame would extrapolate the speed (a
    # level error of about (s(first frame) - s(t_a)) / (g T), rad, from the LDV-implied
    # acceleration).
    n_fr = np.diff(np.searchsorted(frames.t, bounds, side="right"))
    j = np.clip(np.searchsorted(frames.t, bounds[:-1]), 1, max(len(frames.t) - 1, 1))
    near = np.minimum(np.abs(frames.t[j - 1] - bounds[:-1]), np.abs(frames.t[j] - bounds[:-1])) \
        if len(frames.t) > 1 else np.full(len(bounds) - 1, np.inf)
    moving = np.flatnonzero(~still & (n_fr >= 3) & (near <= 2.5 * frames.dt))
    if len(moving) == 0:
        raise InputError("in-motion alignment: the vehicle never moves", path=drive.path,
                         field="/ldv")
    e0 = int(moving[0])
    ta = bounds[e0]
    tb = min(ta + 1.0, bounds[-1])
    pitch, roll = _in_motion_level(drive, frames, ta, tb, ldv0)
    # the level is that of the window's middle: rotate it back to ta with the gyros
    sel = (drive.imu_t > ta) & (drive.imu_t <= 0.5 * (ta + tb))
    r_mid = rot.rotvec_to_mat(drive.dtheta[sel].sum(0))      # C_b(mid)^b(ta)
    # state at ta: velocity from the LDV speed along the hypothesised heading
    s_a = float(np.interp(ta, frames.t, frames.speed))
    n_h = max(1, int(o.in_motion_hypotheses))
    spacing = 2 * math.pi / n_h
    e_sel = min(len(bounds) - 1, e0 + int(round(o.in_motion_select_s / o.update_interval_s)))
    runs = []
    for k in range(n_h):
        psi = k * spacing
        c = rot.euler_to_mat_nb(pitch, roll, psi) @ r_mid.T
        u, _, _ = aiding.mount_axis(ldv0[1], ldv0[2])
        v_n = c @ (u * s_a / (1.0 + ldv0[0]))
        nav0 = initial_state(lat=lat0, lon=lon0, h=h0, t=ta, mat_nb=c, vel_n=v_n)
        sig0 = dict(base_sig, phi_E=2e-3, phi_N=2e-3, phi_U=0.5 * spacing,
                    dv_E=0.02, dv_N=0.02, dv_U=0.02, dL=5.0 / 6.4e6, dlambda=5.0 / 6.4e6, dh=5.0)
        filt = ErrorStateFilter(layout, o.tuning, nav0, sig0, ldv_params=ldv0,
                                vertical=vertical, n_aux=n_aux)
        filt.p = _velocity_from_ldv_covariance(layout, filt.p, c, s_a, ldv0)
        runs.append(_Run(drive, o, frames, ldv0, layout, filt, bounds, still, n_sub, o.smooth,
                         t_motion_start=ta, beam=beam))
    bar = progress_bar(range(e0, e_sel), total=e_sel - e0, desc="in-motion alignment",
                       unit="epoch", enabled=progress)
    alive = list(range(n_h))
    ll_final = np.full(n_h, -np.inf)
    e = e0
    for e in range(e0, e_sel):
        for k in alive:
            runs[k].epoch(e)
        bar.update(1)
        if (e - e0) % 5 == 4 and len(alive) > 1:
            ll = np.array([runs[k].loglik for k in alive])
            keep = ll >= ll.max() - o.in_motion_prune
            for k, kp in zip(list(alive), keep, strict=True):
                if not kp:
                    ll_final[k] = runs[k].loglik
                    runs[k] = None
            alive = [k for k, kp in zip(alive, keep, strict=True) if kp]
        if len(alive) == 1 and e - e0 >= 30:
            break
    bar.close()
    e_sel = e + 1
    for k in alive:
        ll_final[k] = runs[k].loglik
    ll = ll_final
    best = max(alive, key=lambda k: runs[k].loglik)
    run = runs[best]
    f = run.f
    _widen_to_mixture(f, [runs[k].f for k in alive], [runs[k].loglik for k in alive])
    run.out["sig"][-1] = np.sqrt(np.maximum(np.diag(f.p)[:f.n], 0.0))
    if run.store:
        run.sm["p_post"][-1] = f.p.copy()
    eul = np.degrees(rot.quat_nb_to_euler(f.nav.quat_nb))
    align = {"alignment": "in-motion", "in_motion_start_t": float(ta),
             "in_motion_level_deg": [math.degrees(pitch), math.degrees(roll)],
             "in_motion_hypotheses_deg": [math.degrees(k * spacing) for k in range(n_h)],
             "in_motion_loglik": [float(x) if np.isfinite(x) else -1e300 for x in ll],
             "in_motion_selected": best,
             "alignment_t": float(f.nav.t), "alignment_euler_deg": eul.tolist(),
             "alignment_heading_sigma_deg": math.degrees(f.sigma("phi_U"))}
    return run, e_sel, align


def navigate_file(drive_path, output, *, options=None, calibration_path=None, progress=False):
    """Load a drive (only /imu, /ldv, /init), navigate, and write the spec's /nav atomically.

    With ``options.smooth`` the file's ``/nav`` holds the RTS-smoothed solution and
    ``/nav_filtered`` the forward filter's (both complete /nav layouts).

    Returns
    -------
    NavRun
    """
    from pathlib import Path

    import h5py

    from ldvsig.atomic import atomic_path
    from ldvsig.ldv_params import load_calibration

    from .drive import load_drive
    from .result import write_nav

    o = options or NavOptions()
    parts = ("imu", "ldv", "init") if o.mode != "ins" else ("imu", "init")
    if "gnss" in o.mode:
        parts += ("gnss",)
    drive = load_drive(drive_path, parts=parts)
    cal = load_calibration(calibration_path) if calibration_path else None
    run = navigate(drive, options=o, calibration=cal, progress=progress)
    with atomic_path(output) as tmp, h5py.File(tmp, "w") as f:
        if run.smoothed is not None:
            write_nav(f.create_group("nav"), run.smoothed)
            write_nav(f.create_group("nav_filtered"), run.result)
        else:
            write_nav(f.create_group("nav"), run.result)
        if drive.repairs:
            f["nav"].attrs["drive_repairs"] = "\n".join(drive.repairs)
        for g in ("nav", "nav_filtered"):    # for ldv export --output-rate imu
            if g in f:
                f[g].attrs["drive_file"] = str(Path(drive_path).resolve())
    run.stats["drive_repairs"] = list(drive.repairs)
    return run


class _CallableModule(type(sys.modules[__name__])):
    """``nav.navigate(drive, ...)`` calls :func:`navigate`; the module stays importable."""

    def __call__(self, *args, **kwargs):
        return navigate(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
