"""An independent speckle model: discrete point scatterers crossing a Gaussian beam spot.

A second, physically different generator of LDV detector signals, to test the
estimators on data not made by :mod:`ldvsig.simulate` (which draws a complex
Gaussian field of surface position).  Here the road is a Poisson set of point
scatterers at positions ``xi_i`` along the motion, density ``density_per_m``, each
with a complex reflectivity ``c_i`` (Rayleigh amplitude, uniform phase: a random
height within a rough surface).  The heterodyne current is the sum of their
wavelets (Drain, *The Laser Doppler Technique*, Wiley 1980, ch. 4; Goodman,
*Speckle Phenomena in Optics*, 2007, ch. 3 on the random-phasor sum):

    s(t) = Re sum_i c_i G(xi_i - X(t)) exp(j [k_D (X(t) - xi_i) + 2 pi f_s t])

with ``X(t)`` the distance travelled, ``k_D = 4 pi cos(theta) / lambda`` and the
transmit-times-receive amplitude of a Gaussian beam of 1/e^2 intensity radius
``w`` on the surface, its footprint along the motion ``w_x = w / sin(theta)``, and
its wavefront curvature at distance ``z`` from the waist:

    G(u) = exp(-2 u^2 / w_x^2) exp(j 2 pi u^2 sin^2(theta) / (lambda R)),
    R = z (1 + (z_R / z)^2),   z_R = pi w0^2 / lambda

(the curvature term chirps each wavelet, broadening the line beyond the transit
time; ``defocus_m = 0`` puts the surface at the waist).  Unlike the Gaussian field,
the sum over few scatterers per spot is not Gaussian (``density_per_m * w_x``
small: heavy-tailed intensity), and the line shape follows from the beam, not
from a prescribed spectrum: at the waist the line is Gaussian with rms width
``sigma_f = v / (sqrt(2) pi w_x)``, i.e. the relative width
``lambda / (2 sqrt(2) pi w_x cos(theta))``.

Implementation: the wavelets are a convolution in ``x``: the reflectivities
``c_i exp(-j k_D xi_i)`` are spread on a grid of ``w_x / 40`` (linear weights),
convolved with ``G`` (FFT), and the envelope is interpolated at ``X(t)``
(linear, 40 points per spot radius); the carrier ``exp(j k_D X(t))`` is exact.
White noise at a full-band SNR, optional int16 quantisation.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["scatterer_capture", "spot_radius_for_width"]


def spot_radius_for_width(rel_width, *, wavelength_m, beam_angle_deg):
    """Footprint radius ``w_x`` (m, 1/e^2 intensity, along the motion) of a line width.

    ``w_x = lambda / (2 sqrt(2) pi cos(theta) rel_width)`` (transit-time broadening at
    the waist).
    """
    return wavelength_m / (2 * math.sqrt(2) * math.pi * math.cos(math.radians(beam_angle_deg))
                           * rel_width)


def scatterer_capture(*, duration_s, sample_rate_hz, speed_mps, rel_width=0.005,
                      snr_db=-10.0, seed=0, wavelength_m=1.55e-6, beam_angle_deg=80.0,
                      density_per_spot=30.0, defocus_m=0.0, waist_m=None, f_shift_hz=0.0,
                      quantize=True):
    """Simulate a detector capture from point scatterers crossing a Gaussian spot.

    Parameters
    ----------
    duration_s, sample_rate_hz : float
        Length (s) and sample rate (Hz).
    speed_mps : float or callable
        Speed, m/s: a constant or a vectorised function of time since sample 0 (s).
    rel_width : float
        Relative rms line width at the waist (sets the spot radius,
        :func:`spot_radius_for_width`).
    snr_db : float
        Mean signal power over white noise power in 0..fs/2, dB.
    seed : int
        Seed.
    wavelength_m, beam_angle_deg : float
        Laser wavelength (m) and beam angle theta to the motion (deg).
    density_per_spot : float
        Mean number of scatterers per footprint radius ``w_x`` (few: non-Gaussian).
    defocus_m : float
        Distance of the surface from the beam waist, m (wavefront curvature).
    waist_m : float, optional
        Waist radius w0 (m); default: the footprint radius times sin(theta).
    f_shift_hz : float
        Acousto-optic frequency shift, Hz.
    quantize : bool
        Return int16 counts (signal rms at 1/8 of full scale with the noise) or float32.

    Returns
    -------
    samples : ndarray, shape (n,)
    truth : dict
        ``t`` (s), ``f_doppler_hz`` (exact Doppler frequency of the carrier at ``t``),
        ``speed_mps``, ``w_x_m`` and the options.
    """
    fs = float(sample_rate_hz)
    n = int(round(duration_s * fs))
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(77,)))
    th = math.radians(beam_angle_deg)
    kd = 4 * math.pi * math.cos(th) / wavelength_m
    wx = spot_radius_for_width(rel_width, wavelength_m=wavelength_m, beam_angle_deg=beam_angle_deg)
    t = np.arange(n) / fs
    if callable(speed_mps):
        # distance by the trapezoid rule on a 1 us grid, interpolated
        tc = np.linspace(0.0, n / fs, max(2, int(n / fs * 1e6) + 2))
        vc = np.asarray(speed_mps(tc), dtype=float)
        xc = np.concatenate([[0.0], np.cumsum(0.5 * (vc[1:] + vc[:-1]) * np.diff(tc))])
        X = np.interp(t, tc, xc)
        v = np.interp(t, tc, vc)
    else:
        v = np.full(n, float(speed_mps))
        X = float(speed_mps) * t
    # grid in x covering the travel plus the spot's reach
    dx = wx / 40.0
    reach = 3.0 * wx
    x0 = float(X.min()) - reach
    x1 = float(X.max()) + reach
    m = int(math.ceil((x1 - x0) / dx)) + 2
    nsc = rng.poisson(density_per_spot * (x1 - x0) / wx)
    xi = rng.uniform(x0, x1, nsc)
    c = (rng.normal(size=nsc) + 1j * rng.normal(size=nsc)) / math.sqrt(2.0)
    c = c * np.exp(-1j * np.mod(kd * xi, 2 * np.pi))
    g = (xi - x0) / dx
    j = np.floor(g).astype(np.int64)
    fr = g - j
    wr = np.concatenate([c * (1 - fr), c * fr])
    jj = np.concatenate([j, j + 1])
    grid = (np.bincount(jj, wr.real, minlength=m)[:m]
            + 1j * np.bincount(jj, wr.imag, minlength=m)[:m])
    # the beam's amplitude (and curvature phase) as a kernel in x
    u = np.arange(-int(reach / dx), int(reach / dx) + 1) * dx
    kern = np.exp(-2 * u ** 2 / wx ** 2)
    if defocus_m:
        w0 = wx * math.sin(th) if waist_m is None else float(waist_m)
        zr = math.pi * w0 ** 2 / wavelength_m
        R = defocus_m * (1 + (zr / defocus_m) ** 2)
        kern = kern * np.exp(1j * 2 * math.pi * u ** 2 * math.sin(th) ** 2 / (wavelength_m * R))
    from scipy.signal import oaconvolve

    env = oaconvolve(grid, kern[::-1], mode="same")  # sum_i c_i G(xi_i - X)
    # expected signal power: density * E|c|^2 * int |G|^2 dx (per metre), halved by Re
    p_sig = 0.5 * density_per_spot / wx * float(np.sum(np.abs(kern) ** 2) * dx)
    nsr = 10 ** (-snr_db / 10)
    scale = 32768 / 8 / math.sqrt(1 + nsr)
    out = np.empty(n, dtype=np.int16 if quantize else np.float32)
    ig = np.arange(m)
    blk = 1 << 20
    for a in range(0, n, blk):  # in blocks: bounded memory
        b = min(n, a + blk)
        pos = (X[a:b] - x0) / dx
        e = np.interp(pos, ig, env.real) + 1j * np.interp(pos, ig, env.imag)
        carrier = np.mod(kd * X[a:b] + 2 * math.pi * (f_shift_hz * t[a:b] % 1.0), 2 * math.pi)
        y = np.real(e * np.exp(1j * carrier)) / math.sqrt(p_sig)  # unit mean power
        y += rng.normal(size=b - a) * math.sqrt(nsr)
        if quantize:
            out[a:b] = np.clip(np.rint(y * scale), -32768, 32767).astype(np.int16)
        else:
            out[a:b] = y
    f_d = kd * v / (2 * math.pi)
    truth = {"t": t[:: max(1, int(fs // 10000))], "f_doppler_hz": f_d[:: max(1, int(fs // 10000))],
             "speed_mps": v[:: max(1, int(fs // 10000))], "w_x_m": wx,
             "generator": "ldvsig.scatterers", "density_per_spot": density_per_spot,
             "defocus_m": defocus_m, "rel_width": rel_width, "snr_db": snr_db}
    return out, truth
