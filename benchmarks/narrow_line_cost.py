"""CPU cost of the per-frame analysis with the narrow-line treatment, side by side.

Run: ``python benchmarks/narrow_line_cost.py [--seconds 2] [--repeats 5]
[--speeds 1,1.5,2,3,25]``

``ldvsig.pipeline.analyse_frames`` (one thread: FFTW threads 1, ``NUMBA_NUM_THREADS=1``)
on simulated frames (20 MS/s, 1550 nm, 80 deg, 0.5 % line, -10 dB, 50 Hz frames of
400 000 samples) at each speed, in three settings measured in turn in the same
process, ``--repeats`` rounds interleaved (the minimum CPU time per frame is kept):

* ``before``: the analysis as it was -- the Whittle fit's Gaussian model of the
  kernel-broadened line only (no ``kernel`` in the line keyword arguments) and no
  re-estimate on longer segments (``nperseg`` 4096 given, which is what the auto
  choice picks);
* ``defaults``: ``ProcessConfig()`` -- lines under 1 bin fitted with the
  kernel-convolved model, lines under 0.8 bins re-estimated on 2^j-times longer
  segments (:func:`ldvsig.pipeline.refine_narrow_lines`);
* ``nperseg 16384``: ``--nperseg 16384`` for every frame (the earlier workaround).

Printed: CPU ms per frame, the ratio to ``before`` and the frames re-estimated; then per
setting the RMS frequency error against the frame truth (ppm, frames passing the quality
gates) and the sigma's honesty std(error / sigma_f).
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

FS, WL, THETA = 20e6, 1.55e-6, 80.0


class _NoKernel:
    """The pipeline's Welch without the spectral kernel in its line keyword arguments."""

    def __init__(self, welch):
        self._w = welch

    def __getattr__(self, name):
        return getattr(self._w, name)

    def __call__(self, x):
        return self._w(x)

    def line_kwargs(self, n):
        return dict(self._w.line_kwargs(n), kernel=None)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--speeds", default="1,1.5,2,3,25")
    args = ap.parse_args()
    from ldvsig.ldv_params import nominal_scale_factor
    from ldvsig.pipeline import (
        REFINE_LINE_BINS,
        ProcessConfig,
        _welch,
        analyse_frames,
        doppler_band,
    )
    from ldvsig.simulate import frame_truth, simulate_capture
    from ldvsig.tracking import quality_ok

    band = doppler_band(scale_mps_per_hz=nominal_scale_factor(WL, THETA), min_speed_mps=0.5,
                        max_speed_mps=40.0)
    frame_len = int(FS / 50)
    default = ProcessConfig()
    base = _welch(FS, default, frame_len, band)
    settings = [("before", default.replace(nperseg=base.nperseg), _NoKernel(base)),
                ("defaults", default, base),
                ("nperseg 16384", default.replace(nperseg=16384),
                 _welch(FS, default.replace(nperseg=16384), frame_len, band))]
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}; one thread; "
          f"{args.seconds:g} s = {int(args.seconds * 50)} frames per speed, min of "
          f"{args.repeats} rounds")
    print(f"{'speed m/s':>9s} " + " ".join(f"{n:>22s}" for n, _, _ in settings)
          + "  re-estimated")
    acc = {}
    for v in (float(s) for s in args.speeds.split(",")):
        x, truth = simulate_capture(duration_s=args.seconds, sample_rate_hz=FS, speed_mps=v,
                                    rel_width=0.005, snr_db=-10.0, seed=31, wavelength_m=WL,
                                    beam_angle_deg=THETA)
        f_true = frame_truth(truth, rate_hz=50.0).f_line_hz
        x = x.reshape(-1, frame_len)
        best = {n: np.inf for n, _, _ in settings}
        for _ in range(args.repeats):
            for name, cfg, w in settings:
                analyse_frames(x[:1], FS, cfg, band_hz=band, welch=w)  # plans, caches
                t0 = time.process_time()
                analyse_frames(x, FS, cfg, band_hz=band, welch=w)
                best[name] = min(best[name], (time.process_time() - t0) / len(x))
        for name, cfg, w in settings:
            r = analyse_frames(x, FS, cfg, band_hz=band, welch=w)
            good = quality_ok(r.f_hz, r.width_hz, r.snr_db, r.detection, r.ok,
                              min_snr_db=cfg.min_snr_db, min_detection=cfg.min_detection,
                              max_rel_width=cfg.max_rel_width)
            err = (r.f_hz - f_true)[good]
            acc.setdefault(name, []).append(
                (v, 1e6 * float(np.sqrt(np.mean((err / f_true[good]) ** 2))),
                 float(np.std(err / r.sigma_f_hz[good])), float(good.mean())))
        # frames re-estimated: the line under REFINE_LINE_BINS in the auto-sized Welch
        res = analyse_frames(x, FS, default.replace(nperseg=base.nperseg), band_hz=band,
                             welch=base)
        n_ref = int(np.sum(res.ok & (res.width_hz / base.df_hz < REFINE_LINE_BINS)))
        t_ref = best["before"]
        cells = " ".join(f"{best[n] * 1e3:8.2f} ms ({best[n] / t_ref:4.2f}x)"
                         for n, _, _ in settings)
        print(f"{v:9g} {cells}  {n_ref}/{len(x)}", flush=True)
    print("RMS error, ppm of f_D (std(error / sigma), valid frames):")
    for name, rows in acc.items():
        print(f"  {name:14s} " + "  ".join(f"{v:g} m/s {e:6.1f} ({z:.2f}, {g * 100:.0f} %)"
                                           for v, e, z, g in rows))
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
