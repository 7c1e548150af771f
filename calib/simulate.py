"""Bench sessions with known truth: ``ldv simulate bench``.

A wheel, belt or turntable runs a speed profile (plateaus or ramps) v(t).  Its
encoder reports v at ``reference_rate_hz`` with time stamps late by
``delay_s``; the LDV, whose real scale factor is k0 / (1 + e) and which may keep
a frequency offset, reads

    v_ldv_i = (1 + e) <v>_i + k0 f_off + n_i,     n_i ~ N(0, (noise (1 + e) <v>_i)^2),

per frame i (``<v>_i`` is v averaged over the frame).  Dropouts (bursts of
invalid frames) and outliers (valid frames with gross errors, like spurious
speckle peaks) are optional.  With ``raw=True`` the LDV record is raw ADC
captures made by :func:`ldvsig.simulate.simulate_capture` instead of a track.
The truth goes into the ``/truth`` attributes.
"""

from __future__ import annotations

import dataclasses
import math

import h5py
import numpy as np

from ldvsig.atomic import atomic_path
from ldvsig.errors import InputError
from ldvsig.ldv_params import nominal_scale_factor
from ldvsig.track import Track, write_track

__all__ = ["bench_profile", "simulate_bench", "write_bench_session", "simulate_bench_file",
           "SimulatedBench", "PROFILES", "RAW_DEFAULTS"]

PROFILES = ("plateaus", "ramp")

#: Settings of raw sessions (kept small: 2 MS/s, a beam angle for which the Doppler
#: band 0.1-0.9 MHz covers 0.4-3.6 m/s at 1550 nm).
RAW_DEFAULTS = {"sample_rate_hz": 2.0e6, "beam_angle_deg": 80.0, "duration_s": 10.0,
                "v_min_mps": 0.6, "v_max_mps": 3.0}


@dataclasses.dataclass(frozen=True)
class SimulatedBench:
    """A simulated bench session.

    Attributes
    ----------
    t_ref, reference_mps : ndarray, shape (k,)
        Reference time stamps (s, late by ``truth["delay_s"]``) and speeds (m/s).
    track : ldvsig.track.Track or None
        LDV track (None for raw sessions before processing).
    truth : dict
        scale_error, delay_s, noise, frequency_offset_hz, profile, seed, ...
    speed_fn : callable
        True surface speed v(t), m/s (t in s).
    """

    t_ref: np.ndarray
    reference_mps: np.ndarray
    track: Track | None
    truth: dict
    speed_fn: object = None


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def bench_profile(*, profile="plateaus", duration_s=60.0, v_min_mps=1.0, v_max_mps=10.0,
                  n_levels=6, transition_s=1.5, n_ramps=3):
    """The true surface speed as a function of time.

    Parameters
    ----------
    profile : {"plateaus", "ramp"}, keyword-only
        "plateaus": ``n_levels`` speeds from ``v_min`` to ``v_max`` and back
        down (2 n_levels - 1 plateaus), raised-cosine transitions of
        ``transition_s`` (at most 0.4 of a plateau).  "ramp": ``n_ramps``
        triangles between ``v_min`` and ``v_max`` with smoothed corners.
    duration_s : float, keyword-only
        Session length, s.
    v_min_mps, v_max_mps : float, keyword-only
        Speed range, m/s.
    n_levels, n_ramps : int, keyword-only
    transition_s : float, keyword-only
        Length of each transition between plateaus (s).

    Returns
    -------
    callable
        v(t) in m/s for t in s (t from 0 to duration_s; held outside).
    """
    if profile not in PROFILES:
        raise InputError("unknown profile (plateaus or ramp)", field="--profile",
                         value=profile)
    if not (duration_s > 0 and v_max_mps > v_min_mps):
        raise InputError("need duration > 0 and v_max > v_min", field="profile",
                         value=(duration_s, v_min_mps, v_max_mps))
    if profile == "plateaus":
        up = np.linspace(v_min_mps, v_max_mps, int(n_levels))
        levels = np.concatenate([up, up[-2::-1]])
        hold = duration_s / levels.size
        transition_s = min(transition_s, 0.4 * hold)

        def speed(t):
            t = np.asarray(t, float)
            idx = np.clip(np.floor(t / hold).astype(int), 0, levels.size - 1)
            v = levels[idx].astype(float)
            # transition into plateau idx over the first transition_s of it
            prev = levels[np.maximum(idx - 1, 0)]
            x = (t - idx * hold) / max(transition_s, 1e-9)
            blend = np.where(idx > 0, _smoothstep(x), 1.0)
            return prev + (v - prev) * blend
        return speed

    period = duration_s / int(n_ramps)
    corner = min(0.1 * period, 2.0)

    def tri(t):
        ph = np.mod(t, period) / period
        return 1.0 - np.abs(2.0 * ph - 1.0)

    def speed(t):
        t = np.clip(np.asarray(t, float), 0.0, duration_s)
        # smooth the triangle's corners by a moving average of length `corner`
        k = 9
        offs = (np.arange(k) - (k - 1) / 2) * corner / (k - 1)
        y = np.mean(tri(t[..., None] + offs), axis=-1)
        return v_min_mps + (v_max_mps - v_min_mps) * y
    return speed


def _frame_mean(speed, t_centre, frame_s, n_sub=8):
    offs = (np.arange(n_sub) + 0.5) / n_sub - 0.5
    return np.mean(speed(t_centre[:, None] + offs[None, :] * frame_s), axis=1)


def _burst_mask(n, fraction, rng, *, mean_len=5.0):
    """Boolean mask with about ``fraction`` of n set, in geometric bursts."""
    bad = np.zeros(n, bool)
    if fraction <= 0:
        return bad
    target = int(round(fraction * n))
    while bad.sum() < target:
        start = int(rng.integers(0, n))
        length = int(rng.geometric(1.0 / mean_len))
        bad[start:start + length] = True
    return bad


def simulate_bench(*, profile="plateaus", duration_s=60.0, rate_hz=50.0,
                   reference_rate_hz=100.0, scale_error=0.002, noise=0.001, delay_s=0.05,
                   dropouts=0.0, outliers=0.0, frequency_offset_hz=0.0, v_min_mps=1.0,
                   v_max_mps=10.0, wavelength_m=1.55e-6, beam_angle_deg=60.0, seed=1,
                   reference_noise_mps=0.0, n_levels=6):
    """Simulate a bench session as a track (see the module docstring for the model).

    Parameters
    ----------
    profile : {"plateaus", "ramp"}, keyword-only
    duration_s : float, keyword-only
        Session length, s.
    rate_hz, reference_rate_hz : float, keyword-only
        LDV frame rate and encoder rate, Hz.
    scale_error : float, keyword-only
        e: the LDV reads (1 + e) times the true speed.
    noise : float, keyword-only
        Relative 1-sigma noise per frame (0.001 = 0.1 % of speed).
    delay_s : float, keyword-only
        Lateness of the reference time stamps, s.
    dropouts, outliers : float, keyword-only
        Fractions of frames invalid (bursts) and valid-but-wrong (errors of
        5-20 % of the speed).
    frequency_offset_hz : float, keyword-only
        Frequency offset left in f_D, Hz.
    v_min_mps, v_max_mps : float, keyword-only
        Speed range, m/s.
    wavelength_m, beam_angle_deg : float, keyword-only
        Nominal optics (k0 = wavelength / (2 cos theta)).
    seed : int, keyword-only
    reference_noise_mps : float, keyword-only
        White noise on the encoder reading, m/s.
    n_levels : int, keyword-only
        Plateau levels on the way up.

    Returns
    -------
    SimulatedBench
    """
    for name, v in (("noise", noise), ("dropouts", dropouts), ("outliers", outliers),
                    ("rate_hz", rate_hz), ("reference_rate_hz", reference_rate_hz)):
        if not (math.isfinite(v) and v >= 0):
            raise InputError("must be finite and non-negative", field=f"--{name}", value=v)
    if dropouts + outliers >= 1:
        raise InputError("dropouts + outliers must stay below 1", field="--dropouts",
                         value=dropouts)
    if scale_error <= -1:
        raise InputError("must exceed -1", field="--scale-error", value=scale_error)
    rng = np.random.default_rng(seed)
    speed = bench_profile(profile=profile, duration_s=duration_s, v_min_mps=v_min_mps,
                          v_max_mps=v_max_mps, n_levels=n_levels)
    k0 = nominal_scale_factor(wavelength_m, beam_angle_deg)
    frame_s = 1.0 / rate_hz
    n = int(math.floor(duration_s * rate_hz))
    t = (np.arange(n) + 0.5) * frame_s
    v_mean = _frame_mean(speed, t, frame_s)
    v_read = (1.0 + scale_error) * v_mean
    sigma = noise * np.abs(v_read)
    v_ldv = v_read + k0 * frequency_offset_hz + sigma * rng.standard_normal(n)
    invalid = _burst_mask(n, dropouts, rng)
    wrong = (~invalid) & (rng.random(n) < outliers / max(1.0 - dropouts, 1e-9))
    v_ldv[wrong] *= 1.0 + rng.choice([-1.0, 1.0], wrong.sum()) * rng.uniform(0.05, 0.2,
                                                                               wrong.sum())
    valid = ~invalid
    v_ldv[invalid] = 0.0
    sig = np.where(valid, sigma, np.nan)
    track = Track(t=t, velocity_mps=v_ldv, valid=valid, f_doppler_hz=v_ldv / k0,
                  velocity_sigma_mps=sig, rate_hz=rate_hz, wavelength_m=wavelength_m,
                  beam_angle_deg=beam_angle_deg, estimator="simulated",
                  attrs={"simulated": "calib.simulate.simulate_bench"})
    n_ref = int(math.floor(duration_s * reference_rate_hz)) + 1
    t_true = np.arange(n_ref) / reference_rate_hz
    t_ref = t_true + delay_s
    v_ref = speed(t_true) + reference_noise_mps * rng.standard_normal(n_ref)
    truth = {"scale_error": float(scale_error), "delay_s": float(delay_s),
             "noise": float(noise), "frequency_offset_hz": float(frequency_offset_hz),
             "profile": profile, "seed": int(seed), "duration_s": float(duration_s),
             "rate_hz": float(rate_hz), "reference_rate_hz": float(reference_rate_hz),
             "dropouts": float(dropouts), "outliers": float(outliers),
             "n_valid": int(valid.sum()), "n_outliers": int(wrong.sum()),
             "wavelength_m": float(wavelength_m), "beam_angle_deg": float(beam_angle_deg),
             "nominal_scale_factor_mps_per_hz": k0,
             "scale_factor_mps_per_hz": k0 / (1.0 + scale_error),
             "raw": False}
    return SimulatedBench(t_ref=t_ref, reference_mps=v_ref, track=track, truth=truth,
                          speed_fn=speed)


def write_bench_session(path, sim):
    """Write a simulated (track) bench session to ``path`` atomically.

    Layout: /bench/t, /bench/reference_mps, /ldv (the track's datasets), /truth attrs.
    """
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        _write_bench_groups(f, sim)
        write_track(f, sim.track, name="ldv")
    return path


def _write_bench_groups(f, sim):
    b = f.create_group("bench")
    b.create_dataset("t", data=np.asarray(sim.t_ref, float))
    b.create_dataset("reference_mps", data=np.asarray(sim.reference_mps, float))
    b.attrs["description"] = "encoder reference speed along the LDV axis"
    tr = f.create_group("truth")
    for k, v in sim.truth.items():
        tr.attrs[k] = v


def simulate_bench_file(path, *, raw=False, progress=False, **kwargs):
    """Simulate a bench session and write it; returns the :class:`SimulatedBench`.

    With ``raw=True`` the LDV record is one raw capture in ``/ldv/captures/cap0``
    made by :func:`ldvsig.simulate.simulate_capture` (defaults from
    :data:`RAW_DEFAULTS` unless given), and the returned ``track`` is None.
    """
    if not raw:
        sim = simulate_bench(**kwargs)
        write_bench_session(path, sim)
        return sim
    return _simulate_raw(path, progress=progress, **kwargs)


def _simulate_raw(path, *, progress=False, profile="plateaus", duration_s=None,
                  sample_rate_hz=None, scale_error=0.002, noise=None, delay_s=0.05,
                  dropouts=0.0, outliers=0.0, frequency_offset_hz=0.0, v_min_mps=None,
                  v_max_mps=None, wavelength_m=1.55e-6, beam_angle_deg=None, seed=1,
                  reference_rate_hz=100.0, snr_db=None, rate_hz=None, n_levels=3,
                  reference_noise_mps=0.0):
    from ldvsig import simulate as lsim
    from ldvsig.capture import CaptureWriter

    duration_s = RAW_DEFAULTS["duration_s"] if duration_s is None else duration_s
    fs = RAW_DEFAULTS["sample_rate_hz"] if sample_rate_hz is None else sample_rate_hz
    th = RAW_DEFAULTS["beam_angle_deg"] if beam_angle_deg is None else beam_angle_deg
    vmin = RAW_DEFAULTS["v_min_mps"] if v_min_mps is None else v_min_mps
    vmax = RAW_DEFAULTS["v_max_mps"] if v_max_mps is None else v_max_mps
    k0 = nominal_scale_factor(wavelength_m, th)
    f_max = (1 + scale_error) * vmax / k0 + frequency_offset_hz
    if f_max >= 0.45 * fs:
        raise InputError(f"Doppler frequency {f_max:.4g} Hz at {vmax} m/s exceeds 0.45 of the "
                         f"sample rate {fs:.4g} Hz: lower the speed, raise the beam angle or "
                         "the rate", field="--beam-angle", value=th)
    speed = bench_profile(profile=profile, duration_s=duration_s, v_min_mps=vmin,
                          v_max_mps=vmax, n_levels=n_levels)
    # what the LDV's optics turn into Doppler frequency: (1 + e) v (+ offset as speed)
    t_grid = np.arange(0.0, duration_s + 1e-3, 1e-3)
    v_seen = (1.0 + scale_error) * speed(t_grid) + k0 * frequency_offset_hz
    kw = {}
    if snr_db is not None:
        kw["snr_db"] = snr_db
    samples, sim_truth = lsim.simulate_capture(duration_s=duration_s, sample_rate_hz=fs,
                                               speed_mps=(t_grid, v_seen),
                                               wavelength_m=wavelength_m, beam_angle_deg=th,
                                               seed=seed, **kw)
    rng = np.random.default_rng(seed + 7919)
    n_ref = int(math.floor(duration_s * reference_rate_hz)) + 1
    t_true = np.arange(n_ref) / reference_rate_hz
    sim = SimulatedBench(
        t_ref=t_true + delay_s,
        reference_mps=speed(t_true) + reference_noise_mps * rng.standard_normal(n_ref),
        track=None,
        truth={"scale_error": float(scale_error), "delay_s": float(delay_s),
               "frequency_offset_hz": float(frequency_offset_hz), "profile": profile,
               "seed": int(seed), "duration_s": float(duration_s),
               "sample_rate_hz": float(fs), "wavelength_m": float(wavelength_m),
               "beam_angle_deg": float(th), "nominal_scale_factor_mps_per_hz": k0,
               "scale_factor_mps_per_hz": k0 / (1.0 + scale_error),
               "reference_rate_hz": float(reference_rate_hz), "raw": True},
        speed_fn=speed)
    samples = np.asarray(samples)
    vpc = None
    if samples.dtype == np.int16:
        vpc = sim_truth.attrs.get("volts_per_count")
    with CaptureWriter(path, sample_rate_hz=fs, start_time_s=0.0, wavelength_m=wavelength_m,
                       beam_angle_deg=th, volts_per_count=vpc, format="hdf5",
                       group="/ldv/captures/cap0") as w:
        block = 1 << 20
        for i in range(0, samples.size, block):
            w.append(samples[i:i + block])
        _write_bench_groups(w.h5, sim)
        g = w.h5["ldv"]
        g.attrs["wavelength_m"] = float(wavelength_m)
        g.attrs["beam_angle_deg"] = float(th)
    return sim
