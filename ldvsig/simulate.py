"""A faithful simulator of the photodetector signal of a heterodyne LDV over a rough road.

Physics
-------
A reference (local-oscillator) beam mixes on the photodetector with light
backscattered from the road moving through the measurement spot.  A rough
surface (roughness >> wavelength) scatters a fully developed speckle field:
the sum of many independent contributions, i.e. a complex *circular Gaussian*
random field ``a(x)`` of the surface position ``x`` along the motion
(Goodman, *Speckle Phenomena in Optics: Theory and Applications*, Roberts &
Co., 2007, ch. 3, first-order statistics; Drain, *The Laser Doppler
Technique*, Wiley, 1980, on signal statistics and transit-time broadening).
The AC detector current is then

    s(t) = A g(t) Re{ a(x(t)) exp(j [4 pi cos(theta) x(t) / lambda + 2 pi f_s t]) }

with ``x(t) = integral of v``, ``theta`` the beam angle to the direction of
motion, ``f_s`` an optional acousto-optic frequency shift (direction sense)
and ``g(t)`` a slow gain that goes to ~0 in signal dropouts (a wet road).  The
carrier is the Doppler phase; its instantaneous frequency is

    f_D(t) = 2 v(t) cos(theta) / lambda                                     (1)

(Ying et al., Chinese J. Lasers 44(12) 1204003, 2017, eq. 1).  With a Gaussian
field correlation ``E[a(x + dx) a*(x)] = exp(-dx^2 / (2 L^2))`` and constant
speed ``v`` the envelope ``a(v t)`` has a Gaussian spectrum of standard
deviation ``sigma_f = v / (2 pi L)``, so the Doppler line is Gaussian with the
*relative* width ``sigma_f / f_D = lambda / (4 pi cos(theta) L)``: the line
width scales with speed, the relative width is a property of the optics.
Given ``rel_width`` the simulator sets

    L = lambda / (4 pi cos(theta) rel_width)                                (2)

independent of speed.  (For a Gaussian spot whose field is exp(-r^2 / w^2) and
a mode-matched reference, the heterodyne current is the overlap integral of
exp(-2 r^2 / w^2) with a delta-correlated surface, whose correlation is
exp(-dx^2 / w^2): L = w / sqrt(2); 0.5 % at 1550 nm and 80 deg is L = 142 um,
w = 201 um.)  ``|a|`` is Rayleigh distributed and the intensity ``|a|^2``
exponential with std/mean = 1 (Goodman 2007, ch. 3): the signal fades.  Road
measurements of the NUDT LDV show a relative width of about 0.7 %.

``line_model="beam"`` replaces the Gaussian correlation by the line of the
beam's ray geometry (:func:`beam_line_spectrum`; Drain 1980; Albrecht et al.,
*Laser Doppler and Phase Doppler Measurement Techniques*, Springer 2003): every
plane-wave component of the focused beam (angles ``alpha``, ``beta`` about the
axis, spread set by the divergence, at least ``lambda / (pi w0)`` for a spot
``w0``) is Doppler shifted by its own ``2 v cos(angle to v) / lambda``, so the
line is asymmetric (tail toward low frequency) and its mean sits
``divergence^2 / 4`` below ``f_D`` -- a constant factor for every speed.  The
field ``a(x)`` then has that spectrum (a complex zero-phase kernel).  Vertical
motion (``heave_mps``, ``heave_hz``) adds ``-tan(theta) w`` to the carrier's
speed within and across frames (formats.md, LDV beam and reading).

Implementation
--------------
* ``a(x)`` is unit-power complex white Gaussian noise on a grid of spacing
  ``L / 8`` convolved with the Gaussian kernel ``exp(-x^2 / L^2)`` (whose
  autocorrelation is ``exp(-x^2 / (2 L^2))``), generated in independent,
  seeded grid blocks (``SeedSequence(seed, spawn_key=(0, block))``) so the
  field is seamless, reproducible and random-access over any distance, and
  interpolated at ``x(t)`` with a Catmull-Rom cubic (the field is
  oversampled 25 times relative to its spectral standard deviation).
* The speed is sampled on a control grid (every ``M`` ADC samples, about
  50-100 kHz) and taken piecewise linear in between; ``x(t)`` and the carrier
  phase are its exact integral, so an acceleration gives an exactly linear
  chirp and the instantaneous frequency equals eq. (1) of the truth.
* Noise: shot + thermal noise is white Gaussian at the stated ``snr_db``
  (signal power over noise power in the full band 0..fs/2); relative
  intensity noise (RIN, one-sided PSD ``10^(rin_db_hz/10) * dc_v^2`` V^2/Hz,
  white; the laser's intensity noise carried by the DC photocurrent); 1/f
  (flicker) noise of PSD ``N_w f_c / f`` with corner ``f_c`` where it equals
  the white floor ``N_w``, synthesised as a sum of Ornstein-Uhlenbeck
  (Lorentzian) processes with log-spaced corners, 3 per decade, multirate
  (Keshner, "1/f noise", Proc. IEEE 70(3) 212-218, 1982); a DC level; int16
  quantisation of a configurable full scale (default: total AC rms at
  full scale / 8), with clipping (the count is in the truth).
* Dropouts: the gain ``g`` falls to ``dropout_depth`` (default 0) with
  raised-cosine fades of ``dropout_ramp_s`` inside each interval; given as
  intervals or drawn as a Poisson process (rate, exponential lengths).
* Samples are produced in blocks of 2^20 with per-block seeded noise streams,
  so a capture is the same whether made in memory or streamed to a file.

The numba kernels (``synth_speckle_block``, ``add_noise_quantize``,
``ar1_bank``) live in :mod:`ldvsig._kernels`; their plain NumPy twins here
(``_synth_block_numpy``, ``_add_noise_quantize_numpy``, ``_ar1_bank_numpy``)
check them in the tests.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import math
import types
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np

from .atomic import atomic_path
from .capture import CaptureWriter, capture_format
from .errors import InputError
from .hdf5 import open_h5_read

__all__ = ["SimTruth", "FrameTruth", "simulate_capture", "write_simulated_capture",
           "read_truth", "write_truth", "frame_truth", "truth_path", "correlation_length_m",
           "doppler_hz", "speed_profile_from_spec", "DEFAULTS", "spur_tones", "parse_spur",
           "burst_noise", "parse_burst",
           "LINE_MODELS", "BeamLine", "beam_line_spectrum"]

BLOCK = 1 << 20            # samples per generation block (unit of the noise RNG streams)
FIELD_BLOCK = 1 << 16      # speckle grid points per field block
GRID_PER_L = 8             # speckle grid points per correlation length
NOISE_PARTS = 2            # independent noise streams (threads) per block

#: Default options of :func:`simulate_capture` (SI units).
DEFAULTS = types.MappingProxyType(dict(
    wavelength_m=1.55e-6, beam_angle_deg=80.0, rel_width=0.005, snr_db=-10.0, seed=0,
    start_time_s=0.0, f_shift_hz=0.0, signal_rms_v=None, full_scale_v=1.0, quantize=True,
    dc_v=0.0, rin_db_hz=None, flicker_corner_hz=0.0, flicker_min_hz=1.0, dropouts=(),
    dropout_rate_hz=0.0, dropout_mean_s=0.02, dropout_depth=0.0, dropout_ramp_s=2e-4,
    truth_rate_hz=10000.0, spurs=(), bursts=(), line_model="gaussian", spot_size_m=None,
    divergence_rad=None, heave_mps=0.0, heave_hz=1.5, iq=False))

#: Line models of :func:`simulate_capture` (see :func:`beam_line_spectrum`).
LINE_MODELS = ("gaussian", "beam")


# --- small physics helpers ---------------------------------------------------------------------
def doppler_hz(speed_mps, *, wavelength_m, beam_angle_deg):
    """Doppler frequency f_D = 2 v cos(theta) / lambda, Hz (Ying et al. 2017, eq. 1)."""
    return 2.0 * np.asarray(speed_mps) * math.cos(math.radians(beam_angle_deg)) / wavelength_m


def correlation_length_m(*, wavelength_m, beam_angle_deg, rel_width):
    """Speckle correlation length L = lambda / (4 pi cos(theta) rel_width), m (module eq. 2).

    ``rel_width`` is the Doppler line's standard deviation over its centre
    frequency, sigma_f / f_D.
    """
    return wavelength_m / (4 * math.pi * math.cos(math.radians(beam_angle_deg)) * rel_width)


@dataclasses.dataclass(frozen=True)
class BeamLine:
    """The Doppler line of a focused Gaussian beam, relative to its nominal frequency.

    Attributes
    ----------
    kappa_rad_m : ndarray, shape (n,)
        Spatial frequency of the backscattered field relative to the carrier
        ``k0 = 4 pi cos(theta) / lambda``, rad per m of surface travel (the
        Doppler frequency of a component is ``v (k0 + kappa) / (2 pi)``).
    density : ndarray, shape (n,)
        Mean power spectrum of the field over ``kappa`` (sums to 1 over the grid).
    mean_ratio : float
        Mean Doppler over nominal, ``1 + E[kappa] / k0`` (below 1: the ray-angle
        spread lowers the mean Doppler frequency).
    rel_width : float
        Standard deviation of the line over its nominal frequency, ``std(kappa) / k0``.
    skewness : float
        Third standardised moment of the line (negative: tail toward low frequency).
    divergence_rad : float
        Far-field 1/e^2 half-angle divergence of the beam used, rad.
    spot_size_m : float
        1/e^2 intensity radius of the spot at the waist, m (``lambda / (pi divergence)``
        if not given).
    """

    kappa_rad_m: np.ndarray
    density: np.ndarray
    mean_ratio: float
    rel_width: float
    skewness: float
    divergence_rad: float
    spot_size_m: float


def beam_line_spectrum(*, wavelength_m, beam_angle_deg, spot_size_m=None, divergence_rad=None,
                       rel_width=None, n_kappa=4096):
    """Mean Doppler spectrum of a focused Gaussian beam from its ray geometry.

    Geometry (Drain, *The Laser Doppler Technique*, Wiley 1980, ch. 3 and 5, on
    the Doppler shift of scattered light and the broadening by the finite
    aperture and transit time; Albrecht, Borys, Damaschke & Tropea, *Laser
    Doppler and Phase Doppler Measurement Techniques*, Springer 2003, ch. 2 and
    4, on Gaussian beams and the reference-beam/backscatter arrangement): a
    TEM00 beam of waist ``w0`` (1/e^2 intensity radius) is a bundle of plane
    waves whose intensity falls off with angle as ``exp(-2 alpha^2 / theta_d^2)``
    in each transverse direction, ``theta_d = lambda / (pi w0)`` the far-field
    half-angle divergence (diffraction-limited; defocus or M^2 > 1 make it
    wider, never narrower).  A component tilted by ``alpha`` in the
    beam/velocity plane and ``beta`` across it travels along
    ``d = cos(beta) [cos(theta + alpha) u - sin(theta + alpha) w] + sin(beta) e``,
    so light sent along ``d1`` and received (heterodyned with the same
    local-oscillator mode) along ``d2`` is shifted by

        f = v [cos(theta + alpha1) cos(beta1) + cos(theta + alpha2) cos(beta2)] / lambda

    (Drain 1980, the Doppler difference of incident and scattered wave vectors
    ``f = v . (k_s - k_i) / 2 pi``; backscatter: ``k_s = -k_i`` for the axial ray,
    ``f = 2 v cos(theta) / lambda``).  Over a rough surface (delta-correlated
    scatterers) the mean power spectrum is the distribution of ``f`` over
    independent transmit and receive angles, each ``N(0, (theta_d / 2)^2)`` per
    axis.  To first order ``f / f0 = 1 - tan(theta) (alpha1 + alpha2) / 2``: a
    Gaussian line of relative width ``tan(theta) theta_d / (2 sqrt 2)`` -- the
    transit-time broadening of a spot of size ``w0 / sin(theta)`` along the
    motion, the same effect seen in the time domain (Drain 1980, transit-time
    and geometric broadening are the same for a Gaussian beam at its waist).
    The second-order terms (``-alpha^2 / 2``, ``-beta^2 / 2``) make the line
    asymmetric, its tail toward low frequency, and lower its mean by
    ``theta_d^2 / 4`` relative: a constant scale factor, since every ray's
    Doppler is proportional to ``v``.

    The spectrum is the one-way distribution (a fine quadrature over alpha, a
    Gauss-Hermite one over beta, binned onto the kappa grid) convolved with
    itself (transmit and receive angles independent).

    Parameters
    ----------
    wavelength_m : float
        Laser wavelength, m.
    beam_angle_deg : float
        Beam angle theta to the direction of motion, deg.
    spot_size_m : float, optional
        Waist (1/e^2 intensity radius) at the surface, m.
    divergence_rad : float, optional
        Far-field 1/e^2 half-angle divergence, rad (default ``lambda / (pi w0)``);
        must be at least that.
    rel_width : float, optional
        Used when neither is given: the divergence giving this first-order
        relative line width, ``theta_d = 2 sqrt(2) rel_width / tan(theta)``.
    n_kappa : int, optional
        Points of the kappa grid (spacing ``rel_width k0 / 64`` or finer).

    Returns
    -------
    BeamLine
    """
    wl = _opt_float("wavelength_m", wavelength_m, positive=True)
    theta = math.radians(_opt_float("beam_angle_deg", beam_angle_deg, lo=0.1, hi=89.9))
    if spot_size_m is not None:
        w0 = _opt_float("spot_size_m", spot_size_m, positive=True)
        th_min = wl / (math.pi * w0)
        th_d = th_min if divergence_rad is None else _opt_float(
            "divergence_rad", divergence_rad, positive=True)
        if th_d < th_min * (1 - 1e-9):
            raise InputError(f"divergence below the diffraction limit lambda / (pi w0) = "
                             f"{th_min:.6g} rad of a {w0:g} m spot", field="divergence_rad",
                             value=th_d)
    elif divergence_rad is not None:
        th_d = _opt_float("divergence_rad", divergence_rad, positive=True)
        w0 = wl / (math.pi * th_d)
    else:
        rw = _opt_float("rel_width", 0.005 if rel_width is None else rel_width, positive=True)
        th_d = 2 * math.sqrt(2) * rw / math.tan(theta)
        w0 = wl / (math.pi * th_d)
    if th_d > 0.3:
        raise InputError("divergence beyond the paraxial range of the model (0.3 rad)",
                         field="divergence_rad", value=th_d)
    sig = th_d / 2.0                                   # angular std per axis, rad
    k1 = 2 * math.pi / wl                              # rad/m per unit direction cosine
    k0 = 2 * k1 * math.cos(theta)
    sig_k = math.sqrt(2) * k1 * math.sin(theta) * sig  # first-order two-way std, rad/m
    # one-way kappa (relative to cos(theta)) on a fine alpha grid x Gauss-Hermite beta
    a = np.linspace(-7 * sig, 7 * sig, 8001)
    wa = np.exp(-0.5 * (a / sig) ** 2)
    xb, wb = np.polynomial.hermite_e.hermegauss(24)
    b = xb * sig
    kap1 = k1 * (np.cos(theta + a)[:, None] * np.cos(b)[None, :] - math.cos(theta))
    w1 = wa[:, None] * wb[None, :]
    # grid: symmetric about 0, wide enough for +-9 first-order widths plus the mean shift
    span = 9 * sig_k + 2 * k1 * sig ** 2 * 8
    dk = 2 * span / n_kappa
    edges = -span + dk * np.arange(n_kappa + 1)
    # linear ("cloud in cell") binning: no aliasing ripple from the quadrature points
    u = (kap1.ravel() + span) / dk - 0.5
    i0 = np.floor(u).astype(np.int64)
    fr = u - i0
    one = np.zeros(n_kappa)
    ok = (i0 >= 0) & (i0 + 1 < n_kappa)
    np.add.at(one, i0[ok], (w1.ravel() * (1 - fr))[ok])
    np.add.at(one, i0[ok] + 1, (w1.ravel() * fr)[ok])
    one /= one.sum()
    centres = 0.5 * (edges[:-1] + edges[1:])
    # two-way: sum of independent transmit and receive kappas -> convolution (grid origin at
    # centres[n/2] = dk/2, so the sum grid is offset by one half bin)
    from scipy.signal import fftconvolve

    two = np.clip(fftconvolve(one, one, mode="full"), 0.0, None)
    kap2 = 2 * centres[0] + dk * np.arange(two.size)
    keep = np.abs(kap2) <= span
    kap2, two = kap2[keep], two[keep]
    two /= two.sum()
    mean = float(np.sum(two * kap2))
    var = float(np.sum(two * (kap2 - mean) ** 2))
    skew = float(np.sum(two * (kap2 - mean) ** 3) / var ** 1.5)
    return BeamLine(kappa_rad_m=kap2, density=two, mean_ratio=1.0 + mean / k0,
                    rel_width=math.sqrt(var) / k0, skewness=skew, divergence_rad=th_d,
                    spot_size_m=w0)


def _field_kernel_from_spectrum(line, dx):
    """Complex kernel h on grid ``dx`` whose |FFT|^2 is the line's kappa spectrum (unit power).

    Zero-phase (``h = IFFT(sqrt(S))``): white complex Gaussian noise convolved with
    it is a circular Gaussian field of that mean spectrum; truncated where the
    tails hold under 1e-9 of the energy.
    """
    n = 1 << 14
    kap = 2 * np.pi * np.fft.fftfreq(n, d=dx)          # rad/m, FFT order
    s = np.interp(kap, line.kappa_rad_m, line.density, left=0.0, right=0.0)
    h = np.fft.fftshift(np.fft.ifft(np.sqrt(np.maximum(s, 0.0))))
    e = np.abs(h) ** 2
    c = n // 2
    cum = np.cumsum(e[::-1])[::-1]  # energy beyond each index from the right
    tot = e.sum()
    half = 8
    while half < c - 1 and (tot - e[c - half:c + half + 1].sum()) > 1e-9 * tot:
        half += 8
    del cum
    h = h[c - half:c + half + 1]
    return h / math.sqrt(np.sum(np.abs(h) ** 2)), half


# --- results ---------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class SimTruth:
    """What the simulator put into a capture.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Time in the drive's time base (``start_time_s`` + time since sample 0), s.
    speed_mps : ndarray, shape (m,)
        Surface speed along the LDV's forward axis, m/s (signed); with heave, the
        reading ``v - tan(theta) w`` the LDV should report.
    x_m : ndarray, shape (m,)
        Surface displacement since sample 0, m.
    f_doppler_hz : ndarray, shape (m,)
        Instantaneous Doppler frequency 2 v cos(theta) / lambda, Hz (signed,
        without the frequency shift; the line sits at ``f_doppler_hz + f_shift_hz``).
    dropout : ndarray of bool, shape (m,)
        True inside a signal dropout.
    dropout_intervals : ndarray, shape (k, 2)
        Dropout [start, stop) times in the drive's time base, s.
    attrs : dict
        Every option of the run (rel_width, snr_db, seed, f_shift_hz, wavelength_m,
        beam_angle_deg, sample_rate_hz, duration_s, start_time_s, volts_per_count,
        signal_rms_v, noise_rms_v, correlation_length_m, n_clipped, ...).
    """

    t: np.ndarray
    speed_mps: np.ndarray
    x_m: np.ndarray
    f_doppler_hz: np.ndarray
    dropout: np.ndarray
    dropout_intervals: np.ndarray
    attrs: dict

    @property
    def f_shift_hz(self) -> float:
        """Acousto-optic frequency shift, Hz."""
        return float(self.attrs.get("f_shift_hz", 0.0))

    @property
    def f_line_hz(self) -> np.ndarray:
        """Where the line sits in the spectrum: f_doppler_hz + f_shift_hz, Hz."""
        return self.f_doppler_hz + self.f_shift_hz


@dataclasses.dataclass(frozen=True)
class FrameTruth:
    """Truth averaged over output frames (what a frame estimate should recover).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Frame centre times, s (drive time base).
    velocity_mps : ndarray, shape (n,)
        Mean speed over the frame (displacement / frame length), m/s.
    f_doppler_hz : ndarray, shape (n,)
        Mean Doppler frequency over the frame, Hz (signed, no shift).
    f_line_hz : ndarray, shape (n,)
        Mean line centre frequency ``f_doppler_hz + f_shift_hz``, Hz.
    width_hz : ndarray, shape (n,)
        Expected speckle line standard deviation ``rel_width * |f_doppler_hz|``, Hz
        (the chirp of an acceleration adds to it; see ``chirp_hz``).
    chirp_hz : ndarray, shape (n,)
        Doppler frequency change across the frame, Hz.
    dropout : ndarray of bool, shape (n,)
        True if the frame touches a dropout.
    dropout_fraction : ndarray, shape (n,)
        Fraction of the frame inside dropouts.
    rate_hz : float
        Frame rate, Hz.
    """

    t: np.ndarray
    velocity_mps: np.ndarray
    f_doppler_hz: np.ndarray
    f_line_hz: np.ndarray
    width_hz: np.ndarray
    chirp_hz: np.ndarray
    dropout: np.ndarray
    dropout_fraction: np.ndarray
    rate_hz: float


# --- speed profile ---------------------------------------------------------------------------
class _Profile:
    """Speed as a function of time since sample 0 (vectorised)."""

    def __init__(self, speed):
        self.const = None
        self.func = None
        self.tv = None
        if callable(speed):
            self.func = speed
            self.desc = f"callable {getattr(speed, '__name__', type(speed).__name__)}"
        elif isinstance(speed, tuple | list) and len(speed) == 2 and np.ndim(speed[0]) == 1:
            t = np.asarray(speed[0], dtype=float)
            v = np.asarray(speed[1], dtype=float)
            if t.shape != v.shape or t.size < 1:
                raise InputError("speed profile needs equal-length t and v arrays",
                                 field="speed_mps", value=(t.shape, v.shape))
            if not (np.isfinite(t).all() and np.isfinite(v).all()):
                raise InputError("speed profile must be finite", field="speed_mps")
            if t.size > 1 and np.any(np.diff(t) <= 0):
                raise InputError("speed profile times must increase", field="speed_mps")
            self.tv = (t, v)
            self.desc = f"piecewise linear, {t.size} points"
        else:
            try:
                c = float(speed)
            except (TypeError, ValueError):
                raise InputError("speed must be a number, a callable or (t, v) arrays",
                                 field="speed_mps", value=speed) from None
            if not math.isfinite(c):
                raise InputError("speed must be finite", field="speed_mps", value=c)
            self.const = c
            self.desc = f"constant {c!r} m/s"

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        if self.const is not None:
            return np.full(t.shape, self.const)
        if self.tv is not None:
            return np.interp(t, *self.tv)
        try:
            v = np.asarray(self.func(t), dtype=float)
            if v.shape != t.shape:
                v = np.broadcast_to(v, t.shape).astype(float)
        except (TypeError, ValueError):
            v = np.array([float(self.func(float(ti))) for ti in t.ravel()]).reshape(t.shape)
        if not np.isfinite(v).all():
            raise InputError("speed profile returned a non-finite speed", field="speed_mps",
                             value=float(v[~np.isfinite(v)][0]))
        return v


def speed_profile_from_spec(spec):
    """A speed argument for :func:`simulate_capture` from a CLI string.

    Parameters
    ----------
    spec : str
        ``"ramp:START:STOP"`` (m/s, linear over the capture: returns
        ``("ramp", start, stop)``), or the name of a CSV file with two columns
        ``t_s, speed_mps`` (time since the capture's first sample; a header
        line is allowed).

    Returns
    -------
    tuple
        ``("ramp", v0, v1)`` or ``(t, v)`` arrays.
    """
    if spec.startswith("ramp:"):
        parts = spec.split(":")
        try:
            v0, v1 = float(parts[1]), float(parts[2])
        except (IndexError, ValueError):
            raise InputError("expected ramp:START:STOP (m/s)", field="--speed-profile",
                             value=spec) from None
        return ("ramp", v0, v1)
    p = Path(spec)
    if not p.exists():
        raise InputError("no such file", path=p, field="--speed-profile")
    try:
        data = np.genfromtxt(p, delimiter=",", dtype=float, comments="#")
    except ValueError as e:
        raise InputError(f"not a two-column CSV ({e})", path=p) from None
    data = np.atleast_2d(data)
    data = data[np.isfinite(data).all(axis=1)] if data.ndim == 2 else data
    if data.ndim != 2 or data.shape[1] != 2 or data.shape[0] < 1:
        raise InputError("expected two columns t_s, speed_mps", path=p, value=data.shape)
    if data.shape[0] > 1 and np.any(np.diff(data[:, 0]) <= 0):
        raise InputError("times must increase", path=p, field="t_s")
    return (data[:, 0], data[:, 1])


# --- the speckle field -----------------------------------------------------------------------
def _zigzag(b):
    return 2 * b if b >= 0 else -2 * b - 1


class _SpeckleField:
    """Complex circular Gaussian field of unit power with Gaussian correlation length ``L``.

    Random access by grid index; grid block ``b`` is computed from the white
    noise of blocks ``b-1, b, b+1`` so the field is seamless.
    """

    def __init__(self, L, seed, line=None):
        self.L = float(L)
        self.dx = self.L / GRID_PER_L
        self.seed = int(seed)
        if line is None:  # Gaussian correlation: the real Gaussian kernel
            half = int(math.ceil(4.5 * GRID_PER_L))
            m = np.arange(-half, half + 1) * self.dx
            h = np.exp(-(m / self.L) ** 2)
            self.kernel = h / math.sqrt(np.sum(h * h))
        else:  # a measured or modelled line shape (BeamLine): complex kernel
            self.kernel, half = _field_kernel_from_spectrum(line, self.dx)
        self.half = half
        self._cache = collections.OrderedDict()
        self._noise_cache = collections.OrderedDict()

    def _noise(self, b):
        w = self._noise_cache.get(b)
        if w is None:
            ss = np.random.SeedSequence(self.seed, spawn_key=(0, _zigzag(b)))
            rng = np.random.Generator(np.random.PCG64(ss))
            w = rng.standard_normal(2 * FIELD_BLOCK).view(np.complex128) * math.sqrt(0.5)
            self._noise_cache[b] = w
            while len(self._noise_cache) > 6:
                self._noise_cache.popitem(last=False)
        return w

    def block(self, b):
        f = self._cache.get(b)
        if f is None:
            from scipy.signal import oaconvolve

            h = self.half
            w = np.concatenate([self._noise(b - 1)[-h:], self._noise(b), self._noise(b + 1)[:h]])
            f = oaconvolve(w, self.kernel, mode="valid")
            self._cache[b] = f
            while len(self._cache) > 6:
                self._cache.popitem(last=False)
        return f

    def get(self, j_lo, j_hi):
        """Field at grid indices ``j_lo .. j_hi-1`` (complex128)."""
        b0, b1 = j_lo // FIELD_BLOCK, (j_hi - 1) // FIELD_BLOCK
        parts = [self.block(b) for b in range(b0, b1 + 1)]
        full = parts[0] if len(parts) == 1 else np.concatenate(parts)
        off = j_lo - b0 * FIELD_BLOCK
        return full[off:off + (j_hi - j_lo)]


# --- per-sample synthesis (NumPy twin of the numba kernel) -----------------------------------
def _synth_block_numpy(n, m, fs, k, x_c, v_c, vp_c, phi_c, g_c, field, j0, inv_dx, w_shift,
                       psi0, amp):
    """Plain NumPy version of :func:`ldvsig._kernels.synth_speckle_block` (for tests)."""
    s = np.arange(n)
    i = s // m
    tau = (s - i * m) / fs
    h = m / fs
    dv = v_c[i + 1] - v_c[i]
    x = x_c[i] + v_c[i] * tau + 0.5 * dv * tau * tau / h
    dvp = vp_c[i + 1] - vp_c[i]
    ph = phi_c[i] + k * (vp_c[i] * tau + 0.5 * dvp * tau * tau / h) + psi0 + w_shift * s
    u = x * inv_dx - j0
    j = np.floor(u).astype(np.int64)
    mu = u - j
    mu2 = mu * mu
    mu3 = mu2 * mu
    w0 = 0.5 * (-mu + 2 * mu2 - mu3)
    w1 = 0.5 * (2 - 5 * mu2 + 3 * mu3)
    w2 = 0.5 * (mu + 4 * mu2 - 3 * mu3)
    w3 = 0.5 * (-mu2 + mu3)
    a = w0 * field[j - 1] + w1 * field[j] + w2 * field[j + 1] + w3 * field[j + 2]
    g = g_c[i] + (g_c[i + 1] - g_c[i]) * tau / h
    return (amp * g * (a.real * np.cos(ph) - a.imag * np.sin(ph))).astype(np.float32)


def _synth_block(*args, use_numba=True):
    if use_numba:
        from ._kernels import synth_speckle_block

        n = args[0]
        out = np.empty(n, dtype=np.float32)
        fld = args[9]
        synth_speckle_block(*args[:9], np.ascontiguousarray(fld.real),
                            np.ascontiguousarray(fld.imag), *args[10:], out)
        return out
    return _synth_block_numpy(*args)


# --- options ---------------------------------------------------------------------------------
def _opt_float(name, value, *, positive=False, nonneg=False, lo=None, hi=None):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError("must be a number", field=name, value=value) from None
    if not math.isfinite(x):
        raise InputError("must be finite", field=name, value=x)
    if positive and x <= 0:
        raise InputError("must be positive", field=name, value=x)
    if nonneg and x < 0:
        raise InputError("must not be negative", field=name, value=x)
    if lo is not None and x < lo:
        raise InputError(f"must be >= {lo}", field=name, value=x)
    if hi is not None and x > hi:
        raise InputError(f"must be <= {hi}", field=name, value=x)
    return x


def _merge_intervals(iv):
    iv = sorted((float(a), float(b)) for a, b in iv)
    out = []
    for a, b in iv:
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return np.array(out, dtype=float).reshape(-1, 2)


# --- spurs: fixed lines of the front end (a self-contained option) ----------------------------
def parse_spur(text):
    """``"FREQ:DB"`` -> ``(f_hz, level_db)`` (the ``--spur`` option of ``ldv simulate capture``).

    Raises
    ------
    InputError
        If ``text`` is not two numbers separated by a colon.
    """
    try:
        f, db = (float(v) for v in str(text).split(":"))
    except ValueError:
        raise InputError("expected FREQ_HZ:DB (e.g. 3e6:10)", field="--spur",
                         value=text) from None
    return f, db


def _check_spurs(spurs, fs):
    out = []
    for item in spurs or ():
        try:
            f, db = float(item[0]), float(item[1])
        except (TypeError, ValueError, IndexError):
            raise InputError("a spur is a (f_hz, level_db) pair", field="spurs",
                             value=item) from None
        if not (math.isfinite(f) and 0 <= f < fs / 2):
            raise InputError(f"spur frequency must be in [0, Nyquist {fs / 2:g}) Hz",
                             field="spurs", value=f)
        if not (math.isfinite(db) and -80 <= db <= 80):
            raise InputError("spur level must be -80..80 dB", field="spurs", value=db)
        out.append((f, db))
    return tuple(out)


def spur_tones(start, n, fs, spurs, *, signal_rms_v, seed=0):
    """Fixed tones of the front end (spurs) for samples ``start .. start + n - 1``, V.

    Real LDV front ends carry steady narrow lines: switching-supply tones and their
    harmonics, the acousto-optic driver leaking at the shift frequency, ADC clock
    harmonics, and a reflection from the LDV window at zero Doppler (DC, or the
    shift frequency with a frequency shifter).  Each spur is a constant tone
    ``A cos(2 pi f t + phi)`` whose power ``A^2 / 2`` is ``level_db`` above the
    speckle signal's mean power ``signal_rms_v^2`` (a spur at 0 Hz is a DC offset of
    that power).  The phase ``phi`` is drawn from ``SeedSequence(seed, spawn_key=(5,
    i))`` for spur ``i``, so blocks join seamlessly and the capture is reproducible.

    Parameters
    ----------
    start, n : int
        First sample index and number of samples.
    fs : float
        Sample rate, Hz.
    spurs : sequence of (f_hz, level_db)
        Spur frequencies (Hz) and powers over the signal power (dB).
    signal_rms_v : float
        RMS of the speckle signal, V.
    seed : int
        Seed of the phases.

    Returns
    -------
    ndarray of float32, shape (n,)
    """
    out = np.zeros(n, dtype=np.float64)
    idx = start + np.arange(n, dtype=np.float64)
    for i, (f, db) in enumerate(spurs):
        p = signal_rms_v ** 2 * 10 ** (db / 10)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(5, i)))
        phi = rng.uniform(0, 2 * np.pi)
        if f == 0:
            out += math.sqrt(p)
            continue
        cyc = (f / fs) * idx  # exact in float64 for captures up to ~1e15 samples
        out += math.sqrt(2 * p) * np.cos(2 * np.pi * (cyc - np.floor(cyc)) + phi)
    return out.astype(np.float32)


def parse_burst(text):
    """``"START:DURATION:DB"`` -> ``(start_s, duration_s, level_db)`` (``--burst``).

    Raises
    ------
    InputError
        If ``text`` is not three numbers separated by colons.
    """
    try:
        a, d, db = (float(v) for v in str(text).split(":"))
    except ValueError:
        raise InputError("expected START_S:DURATION_S:DB (e.g. 0.5:0.002:20)",
                         field="--burst", value=text) from None
    return a, d, db


def _check_bursts(bursts):
    out = []
    for item in bursts or ():
        try:
            a, d, db = float(item[0]), float(item[1]), float(item[2])
        except (TypeError, ValueError, IndexError):
            raise InputError("a burst is a (start_s, duration_s, level_db) triple",
                             field="bursts", value=item) from None
        if not (math.isfinite(a) and a >= 0 and math.isfinite(d) and d > 0):
            raise InputError("a burst needs start >= 0 and duration > 0 s", field="bursts",
                             value=item)
        if not (math.isfinite(db) and -80 <= db <= 80):
            raise InputError("burst level must be -80..80 dB", field="bursts", value=db)
        out.append((a, d, db))
    return tuple(out)


def burst_noise(start, n, fs, bursts, *, signal_rms_v, seed=0):
    """Bursts of broadband interference for samples ``start .. start + n - 1``, V.

    Each burst (an EMI pulse from the vehicle: ignition, relays, a radio) is white
    Gaussian noise over ``[start_s, start_s + duration_s)`` (time since sample 0),
    ``level_db`` above the speckle signal's mean power, from its own stream
    ``SeedSequence(seed, spawn_key=(6, i))`` (drawn whole, so blocks join seamlessly).

    Parameters
    ----------
    start, n : int
        First sample index and number of samples.
    fs : float
        Sample rate, Hz.
    bursts : sequence of (start_s, duration_s, level_db)
        Bursts.
    signal_rms_v : float
        RMS of the speckle signal, V.
    seed : int
        Seed.

    Returns
    -------
    ndarray of float32, shape (n,)
    """
    out = np.zeros(n, dtype=np.float32)
    for i, (a, d, db) in enumerate(bursts):
        i0, i1 = int(round(a * fs)), int(round((a + d) * fs))
        lo, hi = max(i0, start), min(i1, start + n)
        if hi <= lo:
            continue
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(6, i)))
        w = rng.standard_normal(i1 - i0, dtype=np.float32)
        out[lo - start:hi - start] += np.float32(signal_rms_v * 10 ** (db / 20)) * \
            w[lo - i0:hi - i0]
    return out


class _Plan:
    """Validated options and derived constants of one simulation."""

    def __init__(self, *, duration_s, sample_rate_hz, speed_mps, **kw):
        unknown = set(kw) - set(DEFAULTS)
        if unknown:
            raise TypeError(f"unknown simulate_capture option(s): {sorted(unknown)}")
        o = {**DEFAULTS, **kw}
        self.fs = _opt_float("sample_rate_hz", sample_rate_hz, positive=True)
        self.duration = _opt_float("duration_s", duration_s, positive=True)
        self.n = int(round(self.duration * self.fs))
        if self.n < 1:
            raise InputError("capture would have no samples", field="duration_s",
                             value=self.duration)
        self.wl = _opt_float("wavelength_m", o["wavelength_m"], lo=1e-7, hi=1e-4)
        self.theta = _opt_float("beam_angle_deg", o["beam_angle_deg"], lo=0.0, hi=89.9)
        self.rel = _opt_float("rel_width", o["rel_width"], lo=1e-5, hi=0.2)
        snr = o["snr_db"]
        self.snr_db = math.inf if snr is None or (isinstance(snr, float) and snr == math.inf) \
            else _opt_float("snr_db", snr, lo=-80, hi=120)
        seed = o["seed"]
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % (2 ** 63))
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise InputError("seed must be a non-negative integer", field="seed", value=seed)
        self.seed = int(seed)
        self.t0 = _opt_float("start_time_s", o["start_time_s"])
        self.f_shift = _opt_float("f_shift_hz", o["f_shift_hz"], nonneg=True)
        self.full_scale = _opt_float("full_scale_v", o["full_scale_v"], positive=True)
        self.quantize = bool(o["quantize"])
        self.iq = bool(o["iq"])
        self.dc = _opt_float("dc_v", o["dc_v"])
        self.rin_db_hz = None if o["rin_db_hz"] is None else _opt_float(
            "rin_db_hz", o["rin_db_hz"], lo=-200, hi=-60)
        self.fc = _opt_float("flicker_corner_hz", o["flicker_corner_hz"], nonneg=True,
                             hi=self.fs / 8)
        if self.iq and self.fc > 0:
            raise InputError("1/f noise is not simulated for I/Q captures",
                             field="flicker_corner_hz", value=self.fc)
        self.f_min = _opt_float("flicker_min_hz", o["flicker_min_hz"], positive=True)
        self.truth_rate = _opt_float("truth_rate_hz", o["truth_rate_hz"], positive=True,
                                     hi=self.fs)
        self.profile = _Profile(speed_mps)
        self.k = 4 * math.pi * math.cos(math.radians(self.theta)) / self.wl   # rad/m
        self.line_model = o["line_model"]
        if self.line_model not in LINE_MODELS:
            raise InputError(f"must be one of {', '.join(LINE_MODELS)}", field="line_model",
                             value=self.line_model)
        self.line = None
        if self.line_model == "beam":
            self.line = beam_line_spectrum(
                wavelength_m=self.wl, beam_angle_deg=self.theta, spot_size_m=o["spot_size_m"],
                divergence_rad=o["divergence_rad"],
                rel_width=None if (o["spot_size_m"] or o["divergence_rad"]) else self.rel)
            self.rel = self.line.rel_width
        elif o["spot_size_m"] is not None or o["divergence_rad"] is not None:
            raise InputError("spot size and divergence need line_model='beam'",
                             field="line_model", value=self.line_model)
        self.L = 1.0 / (self.k * self.rel)
        # vertical motion of the head (heave), sinusoidal: the reading is u.v - tan(theta) w.v
        self.heave = _opt_float("heave_mps", o["heave_mps"], nonneg=True)
        self.heave_hz = _opt_float("heave_hz", o["heave_hz"], positive=True, hi=self.fs / 1e3)
        self.tan_theta = math.tan(math.radians(self.theta))
        # control grid: every m samples, m a power of two dividing BLOCK, ~50-100 kHz
        self.m = int(min(BLOCK, max(1, 2 ** math.floor(math.log2(max(self.fs / 5e4, 1.0))))))
        self.h = self.m / self.fs
        # levels
        nsr = 0.0 if self.snr_db == math.inf else 10 ** (-self.snr_db / 10)
        rin_var = 0.0 if self.rin_db_hz is None else 10 ** (self.rin_db_hz / 10) * \
            self.dc ** 2 * self.fs / 2
        sig = o["signal_rms_v"]
        self.spurs = _check_spurs(o["spurs"], self.fs)
        self.bursts = _check_bursts(o["bursts"])
        if sig is None:
            # total AC rms at full scale / 8 (-18 dBFS): no clipping of Gaussian noise
            # (spurs included: a strong spur takes its share of the headroom)
            spur_pow = sum(10 ** (db / 10) for _, db in self.spurs)
            sig = math.sqrt(max((self.full_scale / 8) ** 2 - rin_var, 0.0)
                            / (1 + nsr + spur_pow))
            if sig == 0.0:
                raise InputError("RIN alone exceeds the ADC headroom", field="rin_db_hz",
                                 value=self.rin_db_hz)
        self.sig_rms = _opt_float("signal_rms_v", sig, positive=True)
        self.noise_rms = self.sig_rms * math.sqrt(nsr)
        self.rin_rms = math.sqrt(rin_var)
        self.vpc = self.full_scale / 32768.0 if self.quantize else None
        # dropouts (times since sample 0)
        self.ramp = _opt_float("dropout_ramp_s", o["dropout_ramp_s"], nonneg=True)
        self.depth = _opt_float("dropout_depth", o["dropout_depth"], lo=0.0, hi=1.0)
        iv = []
        for item in o["dropouts"] or ():
            try:
                a, b = (float(item[0]), float(item[1]))
            except (TypeError, ValueError, IndexError):
                raise InputError("a dropout is a (start_s, stop_s) pair", field="dropouts",
                                 value=item) from None
            if not (math.isfinite(a) and math.isfinite(b) and b > a):
                raise InputError("dropout needs finite start < stop", field="dropouts",
                                 value=item)
            iv.append((a, b))
        rate = _opt_float("dropout_rate_hz", o["dropout_rate_hz"], nonneg=True)
        mean = _opt_float("dropout_mean_s", o["dropout_mean_s"], positive=True)
        if rate > 0:
            rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(
                self.seed, spawn_key=(3,))))
            t = 0.0
            while True:
                t += rng.exponential(1.0 / rate)
                if t >= self.duration:
                    break
                iv.append((t, t + max(rng.exponential(mean), 2 * self.ramp)))
        self.dropouts = _merge_intervals(iv)
        self.opts = {k: o[k] for k in DEFAULTS}
        self.opts.update(dropout_rate_hz=rate, dropout_mean_s=mean)

    # speed/alias check at the truth instants (cheap, before generating anything)
    def check_alias(self, v):
        """Refuse speeds whose line (centre +- 4 sigma) leaves 0..Nyquist (aliasing)."""
        fd = doppler_hz(v, wavelength_m=self.wl, beam_angle_deg=self.theta)
        line = fd + self.f_shift if self.f_shift > 0 else np.abs(fd)
        if self.iq:  # signed: the line may cross 0 Hz, it must stay inside +-fs/2
            line = np.abs(fd + self.f_shift)
        spread = 4 * self.rel * np.abs(fd)
        i_hi = int(np.argmax(line + spread))
        f_hi = float(line[i_hi] + spread[i_hi])
        if f_hi >= self.fs / 2:
            raise InputError(f"sample rate too low: speed {float(v[i_hi]):.6g} m/s puts the "
                             f"Doppler line at up to {f_hi:.6g} Hz, above Nyquist "
                             f"{self.fs / 2:.6g} Hz", field="sample_rate_hz", value=self.fs)
        if self.f_shift > 0 and not self.iq:
            i_lo = int(np.argmin(line - spread))
            if line[i_lo] - spread[i_lo] <= 0:
                raise InputError(f"frequency shift {self.f_shift:.6g} Hz too small for the "
                                 f"reverse speed {float(v[i_lo]):.6g} m/s (line crosses 0 Hz)",
                                 field="f_shift_hz", value=self.f_shift)

    def gain(self, t):
        """Dropout gain at times ``t`` (since sample 0)."""
        g = np.ones_like(t)
        for a, b in self.dropouts:
            if b < t[0] or a > t[-1]:
                continue
            r = min(self.ramp, 0.5 * (b - a))
            if r > 0:
                e = np.clip(np.minimum(t - a, b - t) / r, 0.0, 1.0)
                ramp = 0.5 * (1 + np.cos(np.pi * e))       # 1 at the edges, 0 inside
            else:
                ramp = ((t < a) | (t >= b)).astype(float)
            inside = (t >= a) & (t <= b)
            gk = np.where(inside, self.depth + (1 - self.depth) * ramp, 1.0)
            g = np.minimum(g, gk)
        return g

    def attrs(self):
        a = {"generator": "ldvsig.simulate", "sample_rate_hz": self.fs,
             "duration_s": self.n / self.fs, "n_samples": self.n,
             "wavelength_m": self.wl, "beam_angle_deg": self.theta, "rel_width": self.rel,
             "snr_db": self.snr_db, "seed": self.seed, "start_time_s": self.t0,
             "f_shift_hz": self.f_shift, "signal_rms_v": self.sig_rms,
             "noise_rms_v": self.noise_rms, "rin_rms_v": self.rin_rms,
             "full_scale_v": self.full_scale, "quantize": self.quantize, "iq": self.iq,
             "volts_per_count": self.vpc if self.vpc is not None else float("nan"),
             "dc_v": self.dc, "rin_db_hz": float("nan") if self.rin_db_hz is None
             else self.rin_db_hz, "flicker_corner_hz": self.fc,
             "flicker_min_hz": self.f_min, "dropout_rate_hz": self.opts["dropout_rate_hz"],
             "dropout_mean_s": self.opts["dropout_mean_s"], "dropout_depth": self.depth,
             "dropout_ramp_s": self.ramp, "truth_rate_hz": self.truth_rate,
             "spurs_hz_db": json.dumps([list(s) for s in self.spurs]),
             "bursts_s_s_db": json.dumps([list(b) for b in self.bursts]),
             "correlation_length_m": self.L, "grid_step_m": self.L / GRID_PER_L,
             "control_step_samples": self.m, "speed_profile": self.profile.desc,
             "line_model": self.line_model, "heave_mps": self.heave,
             "heave_hz": self.heave_hz,
             "snr_definition": "signal power / white (shot+thermal) noise power over 0..fs/2",
             "time_note": "t in the drive time base; dropouts and speed profiles are given "
                          "in time since sample 0"}
        if self.line is not None:
            a.update(spot_size_m=self.line.spot_size_m,
                     divergence_rad=self.line.divergence_rad,
                     line_mean_ratio=self.line.mean_ratio, line_skewness=self.line.skewness)
        return a

    def reading(self, t, v):
        """The LDV's reading ``v - tan(theta) w_heave(t)`` at times ``t`` since sample 0, m/s."""
        if self.heave == 0.0:
            return v
        return v - self.tan_theta * self.heave * np.sin(2 * np.pi * self.heave_hz * t)


# --- 1/f noise -------------------------------------------------------------------------------
class _Flicker:
    """1/f noise of one-sided PSD ``N_w f_c / f`` (V^2/Hz) from ``f_min`` up, streamed.

    A sum of Ornstein-Uhlenbeck processes (Lorentzians) with corners ``f_k``
    log-spaced by Delta = ln(10)/3 (3 per decade): sum_k S0_k / (1 + (f/f_k)^2)
    with S0_k = C / f_k approximates (pi/2) C / (Delta f) (Keshner, Proc. IEEE
    70(3), 1982, sec. IV), so each process has the variance ``N_w f_c Delta``;
    exact AR(1) discretisation.  Multirate: the process with corner ``f_k`` runs
    at the lowest rate ``fs / dec`` (dec = dec0 * 64^j) that still samples it at
    >= 256 f_k, and is linearly interpolated to the ADC rate; the top rate
    ``fs / dec0`` >= 256 f_c.  The model PSD (:meth:`model_psd`) is within 3 %
    of ``N_w f_c / f`` from 30 f_min to 10 f_c and rolls off above ~30 f_c,
    where the 1/f noise is below 3 % of the white floor.
    """

    def __init__(self, plan):
        self.plan = plan
        fs = plan.fs
        dec0 = int(min(2 ** math.floor(math.log2(max(fs / (256 * plan.fc), 1.0))), 1024))
        fp0 = fs / dec0
        n_w = plan.noise_rms ** 2 / (fs / 2)                    # white one-sided PSD, V^2/Hz
        delta = math.log(10) / 3
        nk = max(1, int(math.floor(math.log(fp0 / 2 / plan.f_min) / delta)) + 1)
        fk = plan.f_min * np.exp(delta * np.arange(nk))
        self.sigma = math.sqrt(n_w * plan.fc * delta)
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(plan.seed,
                                                                         spawn_key=(2, 0))))
        state0 = rng.standard_normal(nk) * self.sigma          # stationary start
        tier_of = np.zeros(nk, dtype=int)
        for q in range(nk):
            j = 0
            while dec0 * 64 ** (j + 1) <= BLOCK and fs / (dec0 * 64 ** (j + 1)) >= 256 * fk[q]:
                j += 1
            tier_of[q] = j
        self.tiers = []
        for j in sorted(set(tier_of.tolist())):
            sel = tier_of == j
            dec = dec0 * 64 ** j
            alpha = np.exp(-2 * np.pi * fk[sel] / (fs / dec))
            self.tiers.append(dict(j=j, dec=dec, fk=fk[sel], alpha=alpha,
                                   beta=self.sigma * np.sqrt(1 - alpha ** 2),
                                   state=state0[sel].copy(), last=float(state0[sel].sum())))
        self.fk = fk

    def model_psd(self, f):
        """One-sided PSD of the synthesised 1/f noise at the ADC rate, V^2/Hz.

        Each tier's AR(1) spectrum at its own rate r times sinc^4(f / r), the
        response of linear interpolation (images included).
        """
        f = np.asarray(f, float)
        out = np.zeros_like(f)
        for t in self.tiers:
            r = self.plan.fs / t["dec"]
            z = np.exp(-2j * np.pi * f / r)
            a, b = t["alpha"][:, None], t["beta"][:, None]
            s_d = np.sum(b ** 2 * 2 / r / np.abs(1 - a * z) ** 2, axis=0)
            out += s_d * (np.sinc(f / r) ** 4 if t["dec"] > 1 else 1.0)
        return out

    def block(self, b, n, *, pool=None, use_numba=True):
        out = np.zeros(n, dtype=np.float64)
        for t in self.tiers:
            dec = t["dec"]
            npk = -(-n // dec)                              # values at dec, 2 dec, ...
            w = _gaussian_rows(self.plan.seed, (2, t["j"] + 1, b), (npk, t["fk"].size), pool)
            tot = _ar1_bank(w, t["alpha"], t["beta"], t["state"], use_numba=use_numba)
            if dec == 1:
                out[0] += t["last"]
                out[1:] += tot[:-1]
            else:
                grid = np.concatenate([[t["last"]], tot])
                if use_numba:
                    from ._kernels import interp_add

                    interp_add(grid, dec, out)
                else:
                    _interp_add_numpy(grid, dec, out)
            t["last"] = float(tot[-1])
        return out.astype(np.float32)


def _interp_add_numpy(grid, dec, out):
    """NumPy twin of :func:`ldvsig._kernels.interp_add`."""
    out += np.interp(np.arange(out.size) / dec, np.arange(grid.size), grid)


def _ar1_bank_numpy(w, alpha, beta, state):
    """NumPy twin of :func:`ldvsig._kernels.ar1_bank` (updates ``state``)."""
    from scipy.signal import lfilter

    tot = np.zeros(w.shape[0])
    for q in range(alpha.size):
        y, _ = lfilter([beta[q]], [1.0, -alpha[q]], w[:, q].astype(np.float64),
                       zi=[alpha[q] * state[q]])
        state[q] = y[-1]
        tot += y
    return tot


def _ar1_bank(w, alpha, beta, state, *, use_numba=True):
    if not use_numba:
        return _ar1_bank_numpy(w, alpha, beta, state)
    from ._kernels import ar1_bank

    out = np.empty(w.shape[0])
    ar1_bank(w, alpha, beta, state, out)
    return out


# --- the generator ---------------------------------------------------------------------------
def _generate(plan, *, progress=False, use_numba=True):
    """Yield (start_index, final samples, clipped count, truth part) block by block."""
    from .progress import progress_bar

    fs, m, k = plan.fs, plan.m, plan.k
    field = _SpeckleField(plan.L, plan.seed, line=plan.line)
    inv_dx = 1.0 / field.dx
    flick = _Flicker(plan) if plan.fc > 0 and plan.noise_rms > 0 else None
    amp = plan.sig_rms * math.sqrt(2.0)
    w_shift = 2 * math.pi * plan.f_shift / fs
    x0, xp0, phi0 = 0.0, 0.0, 0.0
    n_tr = int(math.floor((plan.n - 1) / fs * plan.truth_rate)) + 1
    nblocks = -(-plan.n // BLOCK)
    bar = progress_bar(total=plan.n, desc="simulate", unit="S", enabled=progress,
                       unit_scale=True)
    pool = ThreadPoolExecutor(max_workers=NOISE_PARTS)
    sigma_w = math.sqrt(plan.noise_rms ** 2 + plan.rin_rms ** 2)
    try:
        for b in range(nblocks):
            s0 = b * BLOCK
            n = min(BLOCK, plan.n - s0)
            nc = -(-n // m) + 1
            ic = s0 // m + np.arange(nc)
            tc = ic * m / fs
            v_c = plan.profile(tc)
            vp_c = plan.reading(tc, v_c)  # the carrier follows the reading (heave included)
            dxs = 0.5 * plan.h * (v_c[1:] + v_c[:-1])
            x_c = x0 + np.concatenate([[0.0], np.cumsum(dxs)])
            dps = np.concatenate([[0.0], np.cumsum(0.5 * plan.h * (vp_c[1:] + vp_c[:-1]))])
            xp_c = xp0 + dps
            phi_c = np.mod(phi0 + k * dps, 2 * np.pi)
            g_c = plan.gain(tc)
            # speckle grid window covering the block (with the quadratic excursion margin)
            vmax = float(np.max(np.abs(v_c)))
            lo = float(np.min(x_c)) - vmax * plan.h
            hi = float(np.max(x_c)) + vmax * plan.h
            j_lo = int(math.floor(lo * inv_dx)) - 3
            j_hi = int(math.ceil(hi * inv_dx)) + 4
            fld = field.get(j_lo, j_hi)
            psi0 = 2 * math.pi * ((plan.f_shift * s0 / fs) % 1.0)
            # draw this block's white noise in a worker thread while the kernel runs
            noise = pool.submit(_white_noise, plan.seed, b, n) if sigma_w > 0 else None
            y = _synth_block(n, m, fs, k, x_c, v_c, vp_c, phi_c, g_c, fld, float(j_lo), inv_dx,
                             w_shift, psi0, amp, use_numba=use_numba)
            if flick is not None:
                y += flick.block(b, n, pool=pool, use_numba=use_numba)
            if plan.spurs:
                y += spur_tones(s0, n, fs, plan.spurs, signal_rms_v=plan.sig_rms,
                                seed=plan.seed)
            if plan.bursts:
                y += burst_noise(s0, n, fs, plan.bursts, signal_rms_v=plan.sig_rms,
                                 seed=plan.seed)
            # white (shot + thermal + RIN) noise, DC, ADC
            w = noise.result() if noise is not None else np.zeros(n, np.float32)
            q, clipped = _finish_block(plan, y, w, use_numba=use_numba)
            if plan.iq:
                q, clipped = _quadrature_block(plan, q, clipped, b, n, m, fs, k, x_c, v_c,
                                               vp_c, phi_c, g_c, fld, j_lo, inv_dx, w_shift,
                                               psi0, amp, sigma_w, use_numba)
            # truth instants inside this block
            j_a = int(math.ceil(s0 / fs * plan.truth_rate - 1e-9))
            j_b = min(n_tr, int(math.ceil((s0 + n) / fs * plan.truth_rate - 1e-9)))
            tt = np.arange(j_a, j_b) / plan.truth_rate
            u = (tt * fs - s0) / m
            i = np.minimum(np.floor(u).astype(np.int64), nc - 2)
            tau = (u - i) * plan.h
            # truth: the reading (surface speed, less tan(theta) times any heave)
            dv = vp_c[i + 1] - vp_c[i]
            v_t = vp_c[i] + dv * tau / plan.h
            x_t = xp_c[i] + vp_c[i] * tau + 0.5 * dv * tau * tau / plan.h
            yield s0, q, clipped, (tt, v_t, x_t)
            # carry the state at the next block's first control point
            if n == BLOCK:
                last = BLOCK // m
                x0 = float(x_c[last])
                xp0 = float(xp_c[last])
                phi0 = float(phi_c[last])
            bar.update(n)
    finally:
        bar.close()
        pool.shutdown()


def _quadrature_block(plan, q_i, clipped, b, n, m, fs, k, x_c, v_c, vp_c, phi_c, g_c, fld,
                      j_lo, inv_dx, w_shift, psi0, amp, sigma_w, use_numba):
    """I/Q detection: the in-phase samples ``q_i`` and the quadrature part of one block.

    A quadrature receiver records ``A g a(x) exp(j phase)`` (real and imaginary
    parts on two ADCs), so the sign of the Doppler frequency -- the direction
    of motion -- survives.  The quadrature part is the same synthesis with the
    carrier phase retarded by pi/2 (``Re{a e^{j(ph - pi/2)}} = Im{a e^{j ph}}``),
    with its own white noise stream (spawn key 4).  Returns ``(n, 2)`` int16 I/Q
    pairs (complex64 volts without quantisation) and the clipped count.
    """
    y_q = _synth_block(n, m, fs, k, x_c, v_c, vp_c, phi_c, g_c, fld, float(j_lo), inv_dx,
                       w_shift, psi0 - 0.5 * math.pi, amp, use_numba=use_numba)
    w_q = _gaussian_rows(plan.seed, (4, b), (n,)) if sigma_w > 0 else np.zeros(n, np.float32)
    q_q, c_q = _finish_block(plan, y_q, w_q, use_numba=use_numba)
    if plan.quantize:
        return np.stack([q_i, q_q], axis=-1), clipped + c_q
    return (q_i + 1j * q_q).astype(np.complex64), clipped + c_q


def _gaussian_rows(seed, key, shape, pool=None):
    """Unit float32 Gaussian array of ``shape``, its rows drawn in NOISE_PARTS parts.

    Part ``p`` (a slice of rows) comes from ``SeedSequence(seed, spawn_key=key + (p,))``;
    numpy's generators release the GIL while filling, so the parts run in the
    threads of ``pool`` and the numbers do not depend on the number of threads.
    """
    out = np.empty(shape, dtype=np.float32)
    n = shape[0]
    edges = [n * p // NOISE_PARTS for p in range(NOISE_PARTS + 1)]

    def fill(p):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(
            seed, spawn_key=tuple(key) + (p,))))
        rng.standard_normal(out[edges[p]:edges[p + 1]].shape, dtype=np.float32,
                            out=out[edges[p]:edges[p + 1]])

    if pool is None:
        for p in range(NOISE_PARTS):
            fill(p)
    else:
        list(pool.map(fill, range(NOISE_PARTS)))
    return out


def _white_noise(seed, b, n, pool=None):
    """Unit float32 white Gaussian noise of sample block ``b`` (streams (1, b, part))."""
    return _gaussian_rows(seed, (1, b), (n,), pool)


def _add_noise_quantize_numpy(y, w, sigma, dc, inv_vpc):
    """NumPy twin of :func:`ldvsig._kernels.add_noise_quantize`: (int16 counts, n clipped)."""
    q = np.floor((y.astype(np.float64) + sigma * w.astype(np.float64) + dc) * inv_vpc + 0.5)
    clipped = int(np.count_nonzero((q < -32768) | (q > 32767)))
    return np.clip(q, -32768, 32767).astype(np.int16), clipped


def _finish_block(plan, y, w, *, use_numba=True):
    """Add white noise ``sigma w`` (shot + thermal + RIN) and DC; quantise to int16 or keep
    float32 volts."""
    n = y.size
    sigma = math.sqrt(plan.noise_rms ** 2 + plan.rin_rms ** 2)
    if not plan.quantize:
        return (y + np.float32(sigma) * w + np.float32(plan.dc)).astype(np.float32), 0
    inv = 1.0 / plan.vpc
    if not use_numba:
        return _add_noise_quantize_numpy(y, w, sigma, plan.dc, inv)
    from ._kernels import add_noise_quantize

    out = np.empty(n, dtype=np.int16)
    clipped = add_noise_quantize(y, w, sigma, plan.dc, inv, out)
    return out, int(clipped)


def _make_truth(plan, parts, n_clipped):
    tt = np.concatenate([p[0] for p in parts])
    v = np.concatenate([p[1] for p in parts])
    x = np.concatenate([p[2] for p in parts])
    drop = np.zeros(tt.shape, dtype=bool)
    for a, b in plan.dropouts:
        drop |= (tt >= a) & (tt < b)
    attrs = plan.attrs()
    attrs["n_clipped"] = int(n_clipped)
    return SimTruth(t=tt + plan.t0, speed_mps=v, x_m=x,
                    f_doppler_hz=doppler_hz(v, wavelength_m=plan.wl,
                                            beam_angle_deg=plan.theta),
                    dropout=drop, dropout_intervals=plan.dropouts + plan.t0, attrs=attrs)


def _resolve_ramp(speed_mps, duration_s):
    if isinstance(speed_mps, tuple) and len(speed_mps) == 3 and speed_mps[0] == "ramp":
        _, v0, v1 = speed_mps
        return (np.array([0.0, float(duration_s)]), np.array([float(v0), float(v1)]))
    return speed_mps


def _plan(duration_s, sample_rate_hz, speed_mps, kw):
    plan = _Plan(duration_s=duration_s, sample_rate_hz=sample_rate_hz,
                 speed_mps=_resolve_ramp(speed_mps, duration_s), **kw)
    n_tr = int(math.floor((plan.n - 1) / plan.fs * plan.truth_rate)) + 1
    t_chk = np.linspace(0.0, plan.n / plan.fs, max(n_tr, 2))
    plan.check_alias(plan.profile(t_chk))
    return plan


def simulate_capture(*, duration_s, sample_rate_hz, speed_mps, progress=False, _use_numba=True,
                     **options):
    """Simulate an LDV photodetector capture in memory.

    Parameters
    ----------
    duration_s : float
        Length of the capture, s.
    sample_rate_hz : float
        ADC sample rate, Hz.
    speed_mps : float, callable or (t, v) arrays or ("ramp", v0, v1)
        Surface speed along the LDV axis, m/s (signed): a constant; a function of
        time since the first sample (s), vectorised if possible; arrays of times
        (s since the first sample) and speeds taken piecewise linear (held
        outside); or a linear ramp over the capture.
    wavelength_m : float, optional
        Laser wavelength, m (default 1.55e-6).
    beam_angle_deg : float, optional
        Beam angle theta to the direction of motion, deg (default 80).
    rel_width : float, optional
        Doppler line standard deviation over its centre, sigma_f / f_D (default 0.005).
    snr_db : float, optional
        Signal power (the speckle's mean power, fades included, outside dropouts)
        over white (shot + thermal) noise power in 0..fs/2, dB (default -10;
        ``math.inf`` or None for no white noise).
    seed : int, optional
        Seed of every random stream (default 0; None draws one, recorded in the truth).
    start_time_s : float, optional
        Time of the first sample in the drive's time base, s (default 0).
    f_shift_hz : float, optional
        Acousto-optic frequency shift, Hz, below Nyquist (default 0).
    signal_rms_v : float, optional
        RMS of the speckle signal (outside dropouts), V (default: total AC rms at
        full scale / 8).
    full_scale_v : float, optional
        ADC full scale (int16 +-32768 counts), V (default 1).
    quantize : bool, optional
        Return int16 counts (default) or float32 volts.
    iq : bool, optional
        Quadrature (I/Q) detection: return the complex signal, whose Doppler
        frequency is signed (negative when reversing), as ``(n, 2)`` int16 I/Q
        pairs (complex64 volts without quantisation); each part has the SNR and
        noise of a real capture (default False).
    dc_v : float, optional
        DC level from the reference beam's photocurrent, V (default 0).
    rin_db_hz : float, optional
        Laser relative intensity noise, dB/Hz (e.g. -150); its PSD is
        ``10^(rin/10) dc_v^2`` V^2/Hz (default None: off).
    flicker_corner_hz : float, optional
        1/f noise corner where it equals the white floor, Hz (default 0: off).
    flicker_min_hz : float, optional
        Lowest frequency of the 1/f noise, Hz (default 1).
    dropouts : sequence of (start_s, stop_s), optional
        Signal dropouts (time since the first sample, s).
    dropout_rate_hz, dropout_mean_s : float, optional
        Random dropouts: Poisson rate (1/s) and mean exponential length (s).
    dropout_depth : float, optional
        Residual signal amplitude inside a dropout (default 0).
    dropout_ramp_s : float, optional
        Raised-cosine fade at each end of a dropout, s (default 2e-4).
    truth_rate_hz : float, optional
        Rate of the truth samples, Hz (default 10 kHz).
    spurs : sequence of (f_hz, level_db), optional
        Fixed front-end tones (:func:`spur_tones`): frequency, Hz, and power over the
        speckle signal's mean power, dB (default none).
    bursts : sequence of (start_s, duration_s, level_db), optional
        Bursts of broadband interference (:func:`burst_noise`): start (time since
        sample 0) and length, s, power over the signal's, dB (default none; they may
        clip the ADC, as real ones do).
    line_model : {"gaussian", "beam"}, optional
        ``"gaussian"`` (default): a Gaussian line of relative width ``rel_width``.
        ``"beam"``: the line of a focused Gaussian beam from its ray geometry
        (:func:`beam_line_spectrum`): slightly asymmetric, its mean lowered by
        ``divergence^2 / 4`` relative (``truth.attrs["line_mean_ratio"]``; the
        truth's Doppler frequency stays the axial ``2 v cos(theta) / lambda``).
    spot_size_m, divergence_rad : float, optional
        Beam waist (1/e^2 radius, m) and far-field half-angle divergence (rad) of
        the beam model; either sets the other at the diffraction limit
        ``divergence = lambda / (pi spot)``; neither: the divergence giving
        ``rel_width``.
    heave_mps, heave_hz : float, optional
        Vertical motion of the head: speed ``heave_mps sin(2 pi heave_hz t)`` (m/s,
        Hz; default 0 and 1.5 Hz).  The carrier follows the reading
        ``v - tan(theta) w`` (``formats.md``), which the truth's ``speed_mps``
        records; the speckle pattern moves with the surface speed ``v``.
    progress : bool, optional
        Show a progress bar.

    Returns
    -------
    samples : ndarray, shape (n,) or (n, 2)
        int16 counts (volts = counts * ``truth.attrs["volts_per_count"]``), or
        float32 volts if ``quantize=False``; I/Q: (n, 2) int16 pairs or complex64.
    truth : SimTruth
        Speed, Doppler frequency, dropouts and every option.

    Raises
    ------
    InputError
        Bad options, or a sample rate too low for the speed (aliasing).
    """
    plan = _plan(duration_s, sample_rate_hz, speed_mps, options)
    if plan.iq:
        out = np.empty((plan.n, 2), np.int16) if plan.quantize else np.empty(plan.n, np.complex64)
    else:
        out = np.empty(plan.n, dtype=np.int16 if plan.quantize else np.float32)
    parts = []
    clipped = 0
    for s0, q, c, tr in _generate(plan, progress=progress, use_numba=_use_numba):
        out[s0:s0 + q.shape[0]] = q
        clipped += c
        parts.append(tr)
    return out, _make_truth(plan, parts, clipped)


def truth_path(path) -> Path:
    """Where the truth of a simulated capture lives.

    The capture file itself for HDF5 (group ``/truth``); ``NAME.truth.h5`` beside
    a SigMF (``NAME.sigmf-meta``) or ``NAME.npy`` capture.
    """
    p = Path(path)
    fmt = capture_format(p)
    if fmt == "hdf5":
        return p
    name = p.name
    for suf in (".sigmf-meta", ".sigmf-data", ".npy"):
        if name.lower().endswith(suf):
            name = name[: -len(suf)]
            break
    return p.with_name(name + ".truth.h5")


def write_truth(h5group, truth):
    """Write a :class:`SimTruth` into an open HDF5 group (datasets + attrs)."""
    for name in ("t", "speed_mps", "x_m", "f_doppler_hz", "dropout", "dropout_intervals"):
        h5group.create_dataset(name, data=np.asarray(getattr(truth, name)))
    for key, val in truth.attrs.items():
        if val is None:
            val = float("nan")
        if isinstance(val, list | tuple | dict):
            val = json.dumps(val)
        h5group.attrs[key] = val


def read_truth(path, *, group="/truth") -> SimTruth:
    """Read the truth of a simulated capture (see :func:`truth_path`).

    Parameters
    ----------
    path : str or os.PathLike
        The capture (HDF5, SigMF or .npy) or the truth file itself.

    Returns
    -------
    SimTruth
    """
    p = Path(path)
    tp = p if p.name.endswith(".truth.h5") else truth_path(p)
    if not tp.exists():
        raise InputError("no truth file beside the capture", path=tp)
    with open_h5_read(tp) as f:
        if group not in f:
            raise InputError("no simulator truth", path=tp, field=group)
        g = f[group]
        arrs = {}
        for name in ("t", "speed_mps", "x_m", "f_doppler_hz", "dropout", "dropout_intervals"):
            if name not in g:
                raise InputError("missing dataset", path=tp, field=f"{group}/{name}")
            arrs[name] = g[name][()]
        attrs = {}
        for k, v in g.attrs.items():
            if isinstance(v, bytes):
                v = v.decode()
            elif isinstance(v, np.generic):
                v = v.item()
            attrs[k] = v
    arrs["dropout"] = arrs["dropout"].astype(bool)
    arrs["dropout_intervals"] = np.asarray(arrs["dropout_intervals"], float).reshape(-1, 2)
    return SimTruth(attrs=attrs, **arrs)


def write_simulated_capture(path, *, duration_s, sample_rate_hz, speed_mps, format=None,
                            progress=False, **options):
    """Simulate a capture straight to a file in bounded memory, truth beside it.

    Parameters
    ----------
    path : str or os.PathLike
        Output: HDF5 (truth in its ``/truth`` group), ``NAME.sigmf-meta`` or
        ``NAME.npy`` (truth in ``NAME.truth.h5``).
    duration_s, sample_rate_hz, speed_mps, **options
        As for :func:`simulate_capture` (s, Hz, m/s).
    format : {"hdf5", "sigmf", "npy"}, optional
        Default: from the file name.
    progress : bool, optional
        Show a progress bar.

    Returns
    -------
    (CaptureInfo, SimTruth)
        The written capture and its truth (identical samples to
        :func:`simulate_capture` with the same options).
    """
    plan = _plan(duration_s, sample_rate_hz, speed_mps, options)
    fmt = format or capture_format(path)
    parts = []
    clipped = 0
    extra = {"simulated": True, "seed": plan.seed}
    with CaptureWriter(path, sample_rate_hz=plan.fs, start_time_s=plan.t0,
                       wavelength_m=plan.wl, beam_angle_deg=plan.theta,
                       volts_per_count=plan.vpc, format=fmt, frequency_shift_hz=plan.f_shift,
                       dtype=("ci16" if plan.quantize else "complex64") if plan.iq else
                       ("int16" if plan.quantize else "float32"), attrs=extra) as w:
        for _s0, q, c, tr in _generate(plan, progress=progress):
            w.append(q)
            clipped += c
            parts.append(tr)
        truth = _make_truth(plan, parts, clipped)
        if fmt == "hdf5":
            write_truth(w.h5.create_group("truth"), truth)
        else:
            with atomic_path(truth_path(w._target)) as tmp, h5py.File(tmp, "w") as f:
                write_truth(f.create_group("truth"), truth)
    return w.info, truth


# --- frame-averaged truth ---------------------------------------------------------------------
def _x_at(truth, t):
    """Displacement at times ``t`` (cubic Hermite on the truth's x and v), m."""
    tt, x, v = truth.t, truth.x_m, truth.speed_mps
    t = np.asarray(t, float)
    if tt.size == 1:
        return x[0] + v[0] * (t - tt[0])
    after = t > tt[-1]
    before = t < tt[0]
    t_in = np.clip(t, tt[0], tt[-1])
    i = np.clip(np.searchsorted(tt, t_in, side="right") - 1, 0, tt.size - 2)
    h = tt[i + 1] - tt[i]
    s = (t_in - tt[i]) / h
    h00 = 2 * s ** 3 - 3 * s ** 2 + 1
    h10 = s ** 3 - 2 * s ** 2 + s
    h01 = -2 * s ** 3 + 3 * s ** 2
    h11 = s ** 3 - s ** 2
    out = h00 * x[i] + h10 * h * v[i] + h01 * x[i + 1] + h11 * h * v[i + 1]
    # outside the truth samples (the last frame's end): constant-acceleration extrapolation
    acc_hi = (v[-1] - v[-2]) / (tt[-1] - tt[-2])
    acc_lo = (v[1] - v[0]) / (tt[1] - tt[0])
    d_hi, d_lo = t - tt[-1], t - tt[0]
    out = np.where(after, x[-1] + v[-1] * d_hi + 0.5 * acc_hi * d_hi ** 2, out)
    return np.where(before, x[0] + v[0] * d_lo + 0.5 * acc_lo * d_lo ** 2, out)


def _v_at(truth, t):
    """Speed at times ``t``: linear between truth samples, linearly extrapolated, m/s."""
    tt, v = truth.t, truth.speed_mps
    t = np.asarray(t, float)
    if tt.size == 1:
        return np.full(t.shape, v[0])
    out = np.interp(t, tt, v)
    hi, lo = t > tt[-1], t < tt[0]
    out[hi] = v[-1] + (v[-1] - v[-2]) / (tt[-1] - tt[-2]) * (t[hi] - tt[-1])
    out[lo] = v[0] + (v[1] - v[0]) / (tt[1] - tt[0]) * (t[lo] - tt[0])
    return out


def frame_truth(truth, *, rate_hz, start_time_s=None, duration_s=None) -> FrameTruth:
    """Truth averaged over consecutive frames of ``1 / rate_hz`` seconds.

    Parameters
    ----------
    truth : SimTruth
        From :func:`simulate_capture` or :func:`read_truth`.
    rate_hz : float
        Frame rate, Hz (frames are ``1 / rate_hz`` long and do not overlap).
    start_time_s : float, optional
        Start of the first frame, s in the drive time base (default: the capture's
        start).
    duration_s : float, optional
        Time covered (default: the whole capture); only whole frames are kept.

    Returns
    -------
    FrameTruth
        Frame centre times, mean speed (displacement over frame length), mean
        Doppler frequency, the line's expected width and chirp, dropout flags.
    """
    rate = _opt_float("rate_hz", rate_hz, positive=True)
    a = truth.attrs
    t0 = float(a.get("start_time_s", truth.t[0])) if start_time_s is None else float(start_time_s)
    total = float(a.get("duration_s", truth.t[-1] - truth.t[0]))
    dur = (float(a.get("start_time_s", truth.t[0])) + total - t0) if duration_s is None \
        else float(duration_s)
    nf = int(math.floor(dur * rate + 1e-9))
    edges = t0 + np.arange(nf + 1) / rate
    x = _x_at(truth, edges)
    v_mean = np.diff(x) * rate
    wl, th = float(a["wavelength_m"]), float(a["beam_angle_deg"])
    fd = doppler_hz(v_mean, wavelength_m=wl, beam_angle_deg=th)
    v_edges = _v_at(truth, edges)
    chirp = np.diff(doppler_hz(v_edges, wavelength_m=wl, beam_angle_deg=th))
    ta, tb = edges[:-1], edges[1:]
    # overlaps in frame units (frame k spans [k, k + 1) exactly), so a frame wholly
    # inside a dropout has the fraction 1.0, not 1 - rounding
    k = np.arange(nf, dtype=float)
    frac = np.zeros(nf)
    touch = np.zeros(nf, dtype=bool)
    for da, db in truth.dropout_intervals:
        # snapped to 1e-9 frame: 0.14 s * 50 Hz is 7.000000000000001 in floating point
        ua, ub = round((da - t0) * rate, 9), round((db - t0) * rate, 9)
        frac += np.clip(np.minimum(k + 1.0, ub) - np.maximum(k, ua), 0.0, 1.0)
        touch |= (ta < db) & (tb > da)
    shift = float(a.get("f_shift_hz", 0.0))
    return FrameTruth(t=0.5 * (ta + tb), velocity_mps=v_mean, f_doppler_hz=fd,
                      f_line_hz=fd + shift, width_hz=float(a["rel_width"]) * np.abs(fd),
                      chirp_hz=chirp, dropout=touch, dropout_fraction=np.minimum(frac, 1.0),
                      rate_hz=rate)
