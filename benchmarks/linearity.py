"""Linearity of the estimated Doppler frequency in speed, 1 to 30 m/s, for physical line shapes.

Run: ``python benchmarks/linearity.py [--duration 8] [--speeds 1,2,3,5,10,20,30]
[--no-monte-carlo]``

Question (issue 12): does the frequency that ``ldv process`` estimates stay
proportional to speed to 20 ppm from 1 to 30 m/s when the line is not the
simulator's ideal Gaussian but the line of a real focused beam (asymmetric, its
mean below the axial Doppler; ``ldvsig.simulate.beam_line_spectrum``), or with
vertical motion of the head -- or is its bias at least a constant factor that the
bench calibration (a scale factor; ``calib``) removes?

Two measurements, with ``ldv process``'s defaults (``ProcessConfig()``, 20 MS/s,
1550 nm, theta = 80 deg, speed range 0.5..40 m/s):

1. *Ensemble (bias only).*  The pipeline's per-frame analysis
   (``ldvsig.pipeline.analyse_frames``: floor profile, matched-filter peak, the
   default estimator) run on the *expected* Welch PSD of each line -- the line's
   mean spectrum convolved with the window's exact spectral kernel ``|W(f)|^2``
   (from a 32x zero-padded FFT of the window), plus the white floor at -10 dB --
   so the bias is measured without speckle scatter, to a fraction of a ppm.
   Heave (vertical motion, 0.05 m/s at 1.5 Hz) is the frame's time-average of
   the instantaneous lines, over 16 heave phases.
2. *Monte Carlo through ``ldv process``.*  Captures simulated at each speed
   (``--duration`` s each, fixed seeds, -10 dB), processed by the installed
   ``ldv process`` command with its defaults; mean relative error of the valid
   frames against the frame truth, with its standard error (speckle scatter), and per
   speed the RMS error and the sigma's honesty std(error / sigma).

With heave, below a few m/s the line-of-sight Doppler sweeps by several line widths
within a frame and the frame's line is the sweep's time average, whose centroid is the
frame-mean Doppler; the Gaussian (Whittle) fit alone follows the sweep's densest part.
Each instant's line has the shape of the forward speed (its width is the spot's
transit, set by the forward speed; the heave moves only the carrier, as in
``ldvsig.simulate``).  The fit alone: +33 ppm at 1 m/s on average over the heave phase
(sd 163 ppm), +2 at 2 m/s (sd 40), nonlinearity 31 ppm after the scale fit.  Smeared
lines of slow frames are moved to their centroid (:mod:`ldvsig.sweep`): -12.5 (sd 43),
-7.3 (sd 17), -3.8 (sd 8) ppm at 1 / 2 / 3 m/s, nonlinearity 8.8 ppm; the defocused
beam's 1.5 % line, wider than the expected 0.5 %, takes its centroid below about 4.4
m/s too (nonlinearity 6.4 -> 2.2 ppm).  (With a line width that followed the reading
instead, the fit alone gave +105 / +36 / +12 ppm, the centroid +0.8 / -0.2 / +0.7.)

For each, the scale fit of a bench calibration (``f_est = s f_true``, least
squares in relative terms) and the residual nonlinearity in ppm (max |residual|),
and with an offset too (``f_est = s f_true + c``).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ldvsig.spectrum import expected_psd

FS = 20e6
WL = 1.55e-6
THETA = 80.0
SNR_DB = -10.0
BENCH = Path("/tmp/ldv-bench/linearity")


# --- ensemble (expected PSD) ------------------------------------------------------------------
def _dummy(n):
    """Stand-in samples for the analysis (its Welch returns the expected PSD): white noise,
    so that sample-level checks (constant, clipped, bursts) see an ordinary frame."""
    rng = np.random.default_rng(0)
    return (rng.standard_normal((1, n)) * 1000).astype(np.int16)


class _ExpectedWelch:
    """Stands in for ``ldvsig.spectrum.Welch``: returns given expected PSD rows."""

    def __init__(self, welch, psd):
        self._w = welch
        self.psd = psd

    def __getattr__(self, name):
        return getattr(self._w, name)

    def __call__(self, x):
        return self.psd[: x.shape[0]].astype(np.float32)


def _fine(config, pl, f, p, line_power, n0):
    """``fine_welch`` of ``analyse_frames``: the expected PSD on longer segments (the
    re-estimate of narrow lines, ``ldvsig.pipeline.refine_narrow_lines``)."""
    from ldvsig.pipeline import _welch

    def make(n):
        w = _welch(FS, config.replace(nperseg=n), pl["frame_len"], pl["band_hz"])
        psd = expected_psd(w, f, p, line_power=line_power, noise_density=n0)
        return _ExpectedWelch(w, psd[None, :])

    return make


def _pmf_gaussian(f_d, rel, delta):
    sig = rel * f_d
    f = np.arange(math.floor((f_d - 9 * sig) / delta), math.ceil((f_d + 9 * sig) / delta)) * delta
    p = np.exp(-0.5 * ((f - f_d) / sig) ** 2)
    return f, p / p.sum()


def _pmf_beam(line, v, delta):
    k0 = 4 * math.pi * math.cos(math.radians(THETA)) / WL
    f_lo = v * (k0 + line.kappa_rad_m[0]) / (2 * math.pi)
    f_hi = v * (k0 + line.kappa_rad_m[-1]) / (2 * math.pi)
    f = np.arange(math.ceil(f_lo / delta), math.floor(f_hi / delta)) * delta
    kap = 2 * math.pi * f / v - k0
    p = np.interp(kap, line.kappa_rad_m, line.density)
    return f, p / p.sum()


def _line_pmf(model, v, delta):
    from ldvsig.simulate import doppler_hz

    f_d = float(doppler_hz(v, wavelength_m=WL, beam_angle_deg=THETA))
    if model[0] == "gaussian":
        return _pmf_gaussian(f_d, model[1], delta)
    return _pmf_beam(model[1], v, delta)


def ensemble(config, models, speeds, *, heave=(0.05, 1.5), n_phase=16):
    """Relative bias (f_est / f_true - 1) per model and speed from expected PSDs."""
    from ldvsig.pipeline import _welch, analyse_frames, plan_capture
    from ldvsig.simulate import doppler_hz

    pl = plan_capture(_FakeInfo(), config)
    frame_len = pl["frame_len"]
    welch = _welch(FS, config, frame_len, pl["band_hz"])  # the Welch ldv process makes
    delta = FS / (welch.nfft * 32)
    noise_var = 1.0
    n0 = noise_var / (FS / 2)
    ps = noise_var * 10 ** (SNR_DB / 10)
    t_frame = frame_len / FS
    out = {}
    for name, model, with_heave in models:
        rows = []
        for v in speeds:
            if with_heave:
                amp, fh = heave
                tan = math.tan(math.radians(THETA))
                ests, trues = [], []
                # the line's shape is that of the forward speed (the spot's transit: the
                # beam's angular spread times v sin(theta); the heave's share, w cos(theta),
                # is 0.9 % of it at 1 m/s), its carrier follows the reading, as in
                # ldvsig.simulate: the forward line shifted by f_D(reading) - f_D(v)
                f_v, p_v = _line_pmf(model, v, delta)
                f_dv = float(doppler_hz(v, wavelength_m=WL, beam_angle_deg=THETA))
                for ph in np.arange(n_phase) / n_phase:
                    t = (np.arange(64) + 0.5) / 64 * t_frame
                    vr = v - tan * amp * np.sin(2 * np.pi * (fh * t + ph))
                    parts = []
                    for vi in vr:
                        shift = float(doppler_hz(float(vi), wavelength_m=WL,
                                                 beam_angle_deg=THETA)) - f_dv
                        parts.append((f_v + round(shift / delta) * delta, p_v))
                    j_lo = min(int(round(f[0] / delta)) for f, _ in parts)
                    j_hi = max(int(round(f[-1] / delta)) for f, _ in parts)
                    acc_f = np.arange(j_lo, j_hi + 1) * delta
                    acc_p = np.zeros(acc_f.size)
                    for f, p in parts:
                        i0 = int(round(f[0] / delta)) - j_lo
                        acc_p[i0:i0 + p.size] += p / len(parts)
                    psd = expected_psd(welch, acc_f, acc_p, line_power=ps,
                                       noise_density=n0)
                    res = analyse_frames(_dummy(frame_len), FS, config,
                                         band_hz=pl["band_hz"], zero_hz=0.0,
                                         welch=_ExpectedWelch(welch, psd[None, :]),
                                         fine_welch=_fine(config, pl, acc_f, acc_p, ps, n0))
                    ests.append(float(res.f_hz[0]))
                    trues.append(float(doppler_hz(vr.mean(), wavelength_m=WL,
                                                  beam_angle_deg=THETA)))
                rel = np.array(ests) / np.array(trues) - 1
                rows.append((float(rel.mean()), float(rel.std())))
            else:
                f, p = _line_pmf(model, v, delta)
                psd = expected_psd(welch, f, p, line_power=ps, noise_density=n0)
                res = analyse_frames(_dummy(frame_len), FS, config,
                                     band_hz=pl["band_hz"], zero_hz=0.0,
                                     welch=_ExpectedWelch(welch, psd[None, :]),
                                     fine_welch=_fine(config, pl, f, p, ps, n0))
                f_true = float(doppler_hz(v, wavelength_m=WL, beam_angle_deg=THETA))
                rows.append((float(res.f_hz[0]) / f_true - 1, 0.0))
        out[name] = np.array(rows)
    return out, welch


class _FakeInfo:
    """The capture geometry ``plan_capture`` needs (a 20 MS/s, 1 s capture)."""

    path = "<ensemble>"
    sample_rate_hz = FS
    wavelength_m = WL
    beam_angle_deg = THETA
    frequency_shift_hz = 0.0
    n_samples = int(FS)
    start_time_s = 0.0
    group = None


def fit_scale(speeds, rel, sigma=None):
    """Scale fit f_est = s f_true and scale+offset fit; residuals in ppm."""
    v = np.asarray(speeds, float)
    r = np.asarray(rel, float)
    w = np.ones_like(r) if sigma is None else 1.0 / np.maximum(np.asarray(sigma), 1e-9) ** 2
    s = float(np.sum(w * r) / np.sum(w))           # ratio - 1 common to all speeds
    res1 = (r - s) / (1 + s)
    # scale + offset: f_est / f_true - 1 = s' + c / f_true (f_true proportional to v)
    a = np.stack([np.ones_like(v), 1.0 / v], axis=1)
    sw = np.sqrt(w)
    coef, *_ = np.linalg.lstsq(a * sw[:, None], r * sw, rcond=None)
    res2 = (r - a @ coef) / (1 + coef[0])
    return s, res1 * 1e6, coef, res2 * 1e6


# --- Monte Carlo through ldv process ------------------------------------------------------------
def _capture(model_name, v, duration, seed, sim_kw):
    from ldvsig.simulate import write_simulated_capture

    BENCH.mkdir(parents=True, exist_ok=True)
    path = BENCH / f"{model_name}_{v:g}mps_{duration:g}s_s{seed}.h5"
    if not path.exists():
        write_simulated_capture(path, duration_s=duration, sample_rate_hz=FS, speed_mps=v,
                                snr_db=SNR_DB, seed=seed, wavelength_m=WL,
                                beam_angle_deg=THETA, **sim_kw)
    return path


def monte_carlo(models, speeds, duration, flags=()):
    from ldvsig.simulate import frame_truth, read_truth
    from ldvsig.track import load_track

    out = {}
    for name, sim_kw in models:
        rows = []
        for i, v in enumerate(speeds):
            cap = _capture(name, v, duration, 100 + i, sim_kw)
            trk = BENCH / f"track_{name}_{v:g}{''.join(flags)}.h5"
            subprocess.run([sys.executable, "-m", "nav.cli", "process", str(cap), "-o",
                            str(trk), *flags], check=True, capture_output=True)
            tr = load_track(trk)
            ft = frame_truth(read_truth(cap), rate_hz=tr.rate_hz)
            ok = tr.valid
            rel = tr.f_doppler_hz[ok] / ft.f_doppler_hz[ok] - 1
            z = rel / (tr.velocity_sigma_mps[ok] / np.abs(tr.velocity_mps[ok]))
            rows.append((float(rel.mean()), float(rel.std() / math.sqrt(rel.size)),
                         float(ok.mean()), float(np.sqrt(np.mean(rel ** 2))),
                         float(np.std(z))))
        out[name] = np.array(rows)
    return out


def _print_table(title, speeds, table, with_sigma):
    print(f"\n{title}")
    names = list(table)
    head = f"{'speed m/s':>9s}" + "".join(f"{n:>26s}" for n in names)
    print(head)
    for i, v in enumerate(speeds):
        cells = []
        for n in names:
            m, s = table[n][i, 0], table[n][i, 1]
            cells.append(f"{m * 1e6:+12.1f} ppm" + (f" +-{2 * s * 1e6:6.1f}" if with_sigma
                                                     else f" (sd {s * 1e6:5.1f})"))
        print(f"{v:9g}" + "".join(f"{c:>26s}" for c in cells))
    print("fits over speeds (bench calibration):")
    for n in names:
        sig = table[n][:, 1] if with_sigma else None
        s, r1, coef, r2 = fit_scale(speeds, table[n][:, 0], sig)
        print(f"  {n:24s} scale {s * 1e6:+9.1f} ppm -> nonlinearity max |res| "
              f"{np.max(np.abs(r1)):6.1f} ppm; scale+offset ({coef[0] * 1e6:+.1f} ppm, "
              f"{coef[1] * 1e6:+.2f} ppm.m/s) -> {np.max(np.abs(r2)):6.1f} ppm")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", default="1,2,3,5,7,10,15,20,25,30")
    ap.add_argument("--mc-speeds", default="1,3,10,30")
    ap.add_argument("--duration", type=float, default=8.0,
                    help="Monte-Carlo capture length per speed, s")
    ap.add_argument("--no-monte-carlo", action="store_true")
    ap.add_argument("--plot", default=None, metavar="PNG",
                    help="also draw the bias against speed (ensemble lines, Monte-Carlo points)")
    args = ap.parse_args()
    from ldvsig.pipeline import ProcessConfig
    from ldvsig.simulate import beam_line_spectrum

    speeds = [float(s) for s in args.speeds.split(",")]
    nominal = beam_line_spectrum(wavelength_m=WL, beam_angle_deg=THETA, rel_width=0.005)
    wide = beam_line_spectrum(wavelength_m=WL, beam_angle_deg=THETA,
                              spot_size_m=nominal.spot_size_m,
                              divergence_rad=3 * nominal.divergence_rad)
    print(f"load average: {os.getloadavg()}")
    print(f"beam, diffraction-limited: spot {nominal.spot_size_m * 1e6:.0f} um, divergence "
          f"{nominal.divergence_rad * 1e3:.2f} mrad, width {nominal.rel_width * 100:.3f} %, "
          f"mean {(nominal.mean_ratio - 1) * 1e6:+.2f} ppm, skewness {nominal.skewness:+.4f}")
    print(f"beam, defocused (3x divergence): width {wide.rel_width * 100:.3f} %, mean "
          f"{(wide.mean_ratio - 1) * 1e6:+.2f} ppm, skewness {wide.skewness:+.4f}")
    default = ProcessConfig()
    configs = [(est, default.replace(estimator=est), "")
               for est in dict.fromkeys([default.estimator, "moment", "whittle"])]
    configs.append(("whittle", default.replace(estimator="whittle", nperseg=16384),
                    " --estimator whittle --nperseg 16384"))
    curves = {}
    for est, cfg, _ in configs:
        models = [("gaussian 0.5 %", ("gaussian", 0.005), False),
                  ("beam (diffraction-lim.)", ("beam", nominal), False),
                  ("beam defocused 1.5 %", ("beam", wide), False),
                  ("beam + heave 0.05 m/s", ("beam", nominal), True)]
        t0 = time.perf_counter()
        table, welch = ensemble(cfg, models, speeds)
        curves[f"{est}, nperseg {welch.nperseg}"] = table
        _print_table(f"ensemble bias (expected PSD), estimator {est}"
                     f"{' (default)' if cfg == default else ''}, nperseg "
                     f"{welch.nperseg}, window {cfg.welch_window()[0]}; f_est / f_axial - 1 "
                     f"[{time.perf_counter() - t0:.1f} s]", speeds, table, with_sigma=False)
    mc_tables = {}
    if args.no_monte_carlo:
        if args.plot:
            plot(args.plot, speeds, curves, {}, [])
        return
    mc_speeds = [float(s) for s in args.mc_speeds.split(",")]
    models = [("gaussian", {"rel_width": 0.005}),
              ("beam", {"line_model": "beam", "spot_size_m": nominal.spot_size_m}),
              ("beam_heave", {"line_model": "beam", "spot_size_m": nominal.spot_size_m,
                              "heave_mps": 0.05, "heave_hz": 1.5})]
    for flags in ("", " --estimator whittle --nperseg 16384"):
        t0 = time.perf_counter()
        table = monte_carlo(models, mc_speeds, args.duration, flags.split())
        mc_tables[flags.strip() or "defaults"] = table
        tab = {k: v[:, :2] for k, v in table.items()}
        _print_table(f"Monte Carlo through `ldv process{flags}` (defaults otherwise), "
                     f"{args.duration:g} s per speed, mean +- 2 SE "
                     f"[{time.perf_counter() - t0:.0f} s; load {os.getloadavg()[0]:.2f}]",
                     mc_speeds, tab, with_sigma=True)
        for k, v in table.items():
            print(f"  {k}: valid frames " + ", ".join(f"{x * 100:.1f} %" for x in v[:, 2])
                  + "; RMS error " + ", ".join(f"{x * 1e6:.0f}" for x in v[:, 3])
                  + " ppm; std(error / sigma) " + ", ".join(f"{x:.2f}" for x in v[:, 4]))
    if args.plot:
        plot(args.plot, speeds, curves, mc_tables, mc_speeds)


def plot(path, speeds, curves, mc_tables, mc_speeds):
    """Bias (ppm) against speed: one panel per estimator setting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ldvsig.pipeline import ProcessConfig

    fig, axes = plt.subplots(1, len(curves), figsize=(4.6 * len(curves), 4.2), sharey=True,
                             squeeze=False)
    mc_keys = {f"{ProcessConfig().estimator}, nperseg 4096": "defaults",
               "whittle, nperseg 16384": "--estimator whittle --nperseg 16384"}
    top = 40.0  # the y range follows the data (the +-20 ppm band stays readable)
    for ax, (title, table) in zip(axes[0], curves.items(), strict=True):
        for name, rows in table.items():
            ax.plot(speeds, rows[:, 0] * 1e6, marker=".", label=f"{name} (expected PSD)")
            top = max(top, 1.15e6 * float(np.nanmax(np.abs(rows[:, 0]))))
        mc = mc_tables.get(mc_keys.get(title, ""), {})
        for k, (name, rows) in enumerate(mc.items()):
            x = np.asarray(mc_speeds) * (1 + 0.04 * (k - 1))
            ax.errorbar(x, rows[:, 0] * 1e6, yerr=2e6 * rows[:, 1], fmt="o", ms=4, capsize=2,
                        label=f"{name}: ldv process, 2 SE")
            top = max(top, 1.1e6 * float(np.nanmax(np.abs(rows[:, 0]) + 2 * rows[:, 1])))
        ax.axhspan(-20, 20, color="0.9", zorder=0)
        ax.set_xscale("log")
        ax.set_xlabel("speed, m/s")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylim(-top, top)
    axes[0, 0].set_ylabel("f_est / f_D - 1, ppm (grey: +-20 ppm)")
    axes[0, -1].legend(fontsize=7, loc="lower right")
    fig.suptitle("Estimated Doppler frequency against speed (20 MS/s, 80 deg, 1550 nm)",
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return fig


if __name__ == "__main__":
    main()
