"""Speckle accuracy of the pipeline: RMS velocity error vs the centroid limit and the CRB.

Run: ``python benchmarks/speckle_accuracy.py [--seconds 1] [--headline-seconds 10]
[--model both|simulate|scatterers]``

First a table on captures of an independent physical model (:mod:`ldvsig.scatterers`:
discrete point scatterers crossing a Gaussian beam spot, wavefront curvature) over SNR
-20..+10 dB and widths 0.2..1 %: the default estimator (the Whittle ML fit) against the
moment estimator and three tone interpolators, with each one's sigma honesty.

Realistic setting: 1550 nm, theta = 80 deg, 25 m/s (f_D = 5.60 MHz), 20 MS/s, 50 Hz
frames (T = 20 ms), simulated by :mod:`ldvsig.simulate` (speckle as a complex Gaussian
field of surface position, white noise at the stated full-band SNR), fixed seeds.

Headline (the issue's figure): 0.5 % wide line (rms width / f_D), SNR -10 dB over the
full band, through the whole ``process_capture`` pipeline (tracking included).  For scale:

* the centroid estimator's limit ``sqrt(sigma_f / (4 sqrt(pi) T))`` (Frehlich & Yadlowsky,
  J. Atmos. Oceanic Technol. 11, 1217, 1994; no noise, unlimited window), about 0.008 %;
* the same calculation with the noise kept and the estimator's +-3 sigma window
  (:func:`ldvsig.estimators.centroid_limit_hz` with ``snr_peak``);
* the Cramer-Rao bound of the line centre (Whittle information of a Gaussian line in white
  noise, :func:`ldvsig.estimators.speckle_crb_hz`), which a maximum-likelihood fit can
  approach at high SNR;
* the seed paper's prototype: 0.082 % (Ying et al., Chinese J. Lasers 44(12), 2017).

Then a table over SNR -20..+20 dB and widths 0.2..1 % (``--seconds`` per cell) for
"moment" and "whittle": RMS error in % of speed, the reported sigma's honesty
(std of error / sigma) and the bounds.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

FS = 20e6
WL = 1.55e-6
THETA = 80.0
SPEED = 25.0
RATE = 50.0
SEED_PAPER_PCT = 0.082


def _peak_snr(snr_db, sigma_f):
    """Peak line density over noise density for a full-band SNR (0..fs/2)."""
    return 10 ** (snr_db / 10) * (FS / 2) / (math.sqrt(2 * math.pi) * sigma_f)


def _bounds(snr_db, rel):
    from ldvsig.estimators import centroid_limit_hz, speckle_crb_hz

    f_d = 2 * SPEED * math.cos(math.radians(THETA)) / WL
    sig = rel * f_d
    T = 1 / RATE
    r = _peak_snr(snr_db, sig)
    lim0 = float(centroid_limit_hz(sig, T))
    lim = float(centroid_limit_hz(sig, T, snr_peak=r, halfwidth=3.0))
    crb = float(speckle_crb_hz(sig, T, r))
    return 100 * lim0 / f_d, 100 * lim / f_d, 100 * crb / f_d


def _cell(snr_db, rel, seconds, seed, estimators):
    from ldvsig.ldv_params import nominal_scale_factor
    from ldvsig.pipeline import ProcessConfig, analyse_frames, doppler_band
    from ldvsig.simulate import frame_truth, simulate_capture
    from ldvsig.tracking import quality_ok

    x, truth = simulate_capture(duration_s=seconds, sample_rate_hz=FS, speed_mps=SPEED,
                                rel_width=rel, snr_db=snr_db, seed=seed, wavelength_m=WL,
                                beam_angle_deg=THETA)
    ft = frame_truth(truth, rate_hz=RATE)
    k = nominal_scale_factor(WL, THETA)
    band = doppler_band(scale_mps_per_hz=k, min_speed_mps=0.5, max_speed_mps=40.0)
    out = {}
    for est in estimators:
        cfg = ProcessConfig(estimator=est)
        res = analyse_frames(x, FS, cfg, band_hz=band)
        good = quality_ok(res.f_hz, res.width_hz, res.snr_db, res.detection, res.ok,
                          min_snr_db=cfg.min_snr_db, min_detection=cfg.min_detection,
                          max_rel_width=cfg.max_rel_width)
        if not good.any():
            out[est] = (float("nan"), float("nan"), 0.0)
            continue
        err = (res.f_hz - ft.f_line_hz)[good]
        rms = 100 * float(np.sqrt(np.mean(err ** 2))) / float(np.mean(ft.f_line_hz))
        z = err / res.sigma_f_hz[good]
        out[est] = (rms, float(np.std(z)), 100 * float(good.mean()))
    return out


def _scatterer_cell(snr_db, rel, seconds, seed, estimators, defocus_m=0.05):
    """One cell on captures of the independent point-scatterer model (ldvsig.scatterers)."""
    from ldvsig.ldv_params import nominal_scale_factor
    from ldvsig.pipeline import ProcessConfig, analyse_frames, doppler_band
    from ldvsig.scatterers import scatterer_capture
    from ldvsig.tracking import quality_ok

    x, truth = scatterer_capture(duration_s=seconds, sample_rate_hz=FS, speed_mps=SPEED,
                                 rel_width=rel, snr_db=snr_db, seed=seed, wavelength_m=WL,
                                 beam_angle_deg=THETA, defocus_m=defocus_m)
    f_true = float(truth["f_doppler_hz"][0])
    k = nominal_scale_factor(WL, THETA)
    band = doppler_band(scale_mps_per_hz=k, min_speed_mps=0.5, max_speed_mps=40.0)
    out = {}
    for est in estimators:
        cfg = ProcessConfig(estimator=est)
        res = analyse_frames(x, FS, cfg, band_hz=band)
        tone = est not in ("moment", "whittle")
        good = quality_ok(res.f_hz, res.width_hz, res.snr_db, res.detection, res.ok,
                          min_snr_db=-np.inf if tone else cfg.min_snr_db,
                          min_detection=cfg.min_detection, max_rel_width=cfg.max_rel_width)
        if not good.any():
            out[est] = (float("nan"), float("nan"), 0.0)
            continue
        err = (res.f_hz - f_true)[good]
        out[est] = (100 * float(np.sqrt(np.mean(err ** 2))) / f_true,
                    float(np.std(err / res.sigma_f_hz[good])), 100 * float(good.mean()))
    return out


def scatterer_table(seconds, snrs, widths, tone_estimators=("aboutanios", "quinn2",
                                                              "parabolic")):
    """Default (whittle) against moment and the tone interpolators on the independent model."""
    ests = ("moment", "whittle") + tuple(tone_estimators)
    print(f"\nindependent model (ldvsig.scatterers: point scatterers through a Gaussian spot "
          f"5 cm from the waist, 30 per spot radius), {seconds:g} s = {int(seconds * RATE)} "
          "frames per cell")
    print("RMS velocity error % of speed; moment/ML = moment RMS over the Whittle ML fit's; "
          "std = std(error / reported sigma)")
    head = " ".join(f"{e[:9]:>9s} {'std':>4s}" for e in tone_estimators)
    print(f"{'SNR dB':>6s} {'width %':>7s} | {'CRB':>7s} | {'whittle':>7s} {'std':>4s} | "
          f"{'moment':>7s} {'std':>4s} {'mom/ML':>6s} | {head}")
    seed = 500
    ratios = []
    for snr in snrs:
        for wpct in widths:
            seed += 1
            res = _scatterer_cell(snr, wpct / 100, seconds, seed, ests)
            _, _, c = _bounds(snr, wpct / 100)
            w, m = res["whittle"], res["moment"]
            ratio = m[0] / w[0]
            ratios.append(ratio)
            tones = " ".join(f"{res[e][0]:9.4f} {res[e][1]:4.2f}" for e in tone_estimators)
            print(f"{snr:6.0f} {wpct:7.2f} | {c:7.4f} | {w[0]:7.4f} {w[1]:4.2f} | "
                  f"{m[0]:7.4f} {m[1]:4.2f} {ratio:6.2f} | {tones}", flush=True)
    print(f"moment / whittle RMS over the grid: min {min(ratios):.2f}, max {max(ratios):.2f}")


def _headline(seconds):
    from ldvsig.pipeline import ProcessConfig, process_capture
    from ldvsig.simulate import frame_truth, write_simulated_capture

    folder = Path("/tmp/ldv-bench")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"speckle_headline_{seconds:g}s.h5"
    if not path.exists():
        write_simulated_capture(path, duration_s=seconds, sample_rate_hz=FS, speed_mps=SPEED,
                                rel_width=0.005, snr_db=-10.0, seed=2017, wavelength_m=WL,
                                beam_angle_deg=THETA)
    from ldvsig.simulate import read_truth

    ft = frame_truth(read_truth(path), rate_hz=RATE)
    rows = []
    for est, window, overlap in (("moment", None, None), ("moment", "hann", 0.5),
                                 ("whittle", None, None)):
        cfg = ProcessConfig(estimator=est, window=window, overlap=overlap)
        t0 = time.perf_counter()
        tr = process_capture(path, cfg)
        dt = time.perf_counter() - t0
        v = tr.valid
        rel = (tr.velocity_mps[v] - ft.velocity_mps[v]) / ft.velocity_mps[v]
        z = (tr.velocity_mps[v] - ft.velocity_mps[v]) / tr.velocity_sigma_mps[v]
        w, o = cfg.welch_window()
        rows.append((f"{est} ({w}, overlap {o:g})", 100 * float(np.sqrt(np.mean(rel ** 2))),
                     100 * float(np.mean(tr.velocity_sigma_mps[v] / tr.velocity_mps[v])),
                     float(np.std(z)), 100 * float(v.mean()), len(tr), dt))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="capture per table cell, s")
    ap.add_argument("--headline-seconds", type=float, default=10.0)
    ap.add_argument("--snr", type=float, nargs="+", default=[-20, -15, -10, -5, 0, 10, 20])
    ap.add_argument("--widths", type=float, nargs="+", default=[0.2, 0.35, 0.5, 0.7, 1.0],
                    help="relative rms line widths, %%")
    ap.add_argument("--model", choices=("both", "simulate", "scatterers"), default="both",
                    help="capture generator of the tables (default both)")
    ap.add_argument("--scatterer-seconds", type=float, default=1.0)
    args = ap.parse_args()
    if args.model in ("both", "scatterers"):
        scatterer_table(args.scatterer_seconds, [-20, -10, 0, 10], [0.2, 0.5, 1.0])
        if args.model == "scatterers":
            return
    f_d = 2 * SPEED * math.cos(math.radians(THETA)) / WL
    print(f"setting: {WL * 1e9:.0f} nm, theta {THETA:g} deg, {SPEED:g} m/s -> f_D "
          f"{f_d / 1e6:.3f} MHz, {FS / 1e6:g} MS/s, {RATE:g} Hz frames (T = {1e3 / RATE:g} ms)")
    lim0, lim, crb = _bounds(-10.0, 0.005)
    print(f"\nheadline: 0.5 % line, SNR -10 dB full band, {args.headline_seconds:g} s "
          f"({int(args.headline_seconds * RATE)} frames), full pipeline")
    print(f"  centroid limit (no noise)  {lim0:.4f} %   with noise, +-3 sigma window "
          f"{lim:.4f} %   CRB {crb:.4f} %   seed paper {SEED_PAPER_PCT} %   target ~0.01 %")
    print(f"  {'estimator':34s} {'RMS %':>8s} {'sigma %':>8s} {'std(e/s)':>9s} "
          f"{'valid %':>8s} {'frames':>7s} {'time s':>7s}")
    for name, rms, sig, zs, valid, n, dt in _headline(args.headline_seconds):
        print(f"  {name:34s} {rms:8.4f} {sig:8.4f} {zs:9.2f} {valid:8.1f} {n:7d} {dt:7.2f}")
        print(f"  {'':34s} = {rms / lim0:.2f} x centroid limit, {rms / lim:.2f} x with noise, "
              f"{SEED_PAPER_PCT / rms:.1f} x better than the seed paper")
    print(f"\ntable: RMS velocity error, % of speed ({args.seconds:g} s = "
          f"{int(args.seconds * RATE)} frames per cell); std(e/s) = honesty of the sigma")
    print(f"{'SNR dB':>6s} {'width %':>7s} | {'limit0':>7s} {'limit':>7s} {'CRB':>7s} | "
          f"{'moment':>7s} {'std':>5s} {'valid':>5s} | {'whittle':>7s} {'std':>5s} {'valid':>5s}")
    seed = 100
    t0 = time.perf_counter()
    for snr in args.snr:
        for wpct in args.widths:
            rel = wpct / 100
            seed += 1
            res = _cell(snr, rel, args.seconds, seed, ("moment", "whittle"))
            l0, l1, c = _bounds(snr, rel)
            m, w = res["moment"], res["whittle"]
            print(f"{snr:6.0f} {wpct:7.2f} | {l0:7.4f} {l1:7.4f} {c:7.4f} | {m[0]:7.4f} "
                  f"{m[1]:5.2f} {m[2]:5.0f} | {w[0]:7.4f} {w[1]:5.2f} {w[2]:5.0f}", flush=True)
    print(f"(table in {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
