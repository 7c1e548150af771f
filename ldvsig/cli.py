"""Command-line framework of ``ldv`` and the signal-processing subcommands.

The ``ldv`` command is assembled in :mod:`nav.cli` (the top of the dependency
chain ldvsig <- calib <- nav) from each package's ``register`` function.  This
module holds the shared machinery: parser groups, the error policy (bad input
-> one line on stderr, exit status 2, no traceback) and the ``ldvsig``
subcommands ``process``, ``simulate capture`` and ``plot track``.
"""

from __future__ import annotations

import argparse
import sys

from .errors import InputError

__all__ = ["run", "register", "build_parser"]

GROUPS = ("simulate", "plot", "calibrate")


def run(argv, registrars, *, prog="ldv"):
    """Build the parser from ``registrars`` and run the chosen subcommand.

    Each registrar is called as ``registrar(sub, groups)`` where ``sub`` is the
    top-level subparsers object and ``groups`` maps ``"simulate"``, ``"plot"`` and
    ``"calibrate"`` to their own subparsers.  A subcommand sets ``func`` (called
    with the parsed namespace; returns an exit status or None).

    Returns
    -------
    int
        Exit status: 0 on success, 2 on bad input (one line on stderr).
    """
    args = build_parser(registrars, prog=prog).parse_args(argv)
    try:
        status = args.func(args)
    except InputError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return int(status or 0)


def build_parser(registrars, *, prog="ldv"):
    """The ``ldv`` argument parser with the subcommands of ``registrars`` (see :func:`run`)."""
    parser = argparse.ArgumentParser(prog=prog, description="LDV workbench: raw LDV captures "
                                     "-> velocity -> calibration -> SINS/LDV navigation.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    groups = {}
    helps = {"simulate": "make synthetic data with known truth",
             "plot": "draw figures to PNG", "calibrate": "calibrate the LDV"}
    for name in GROUPS:
        p = sub.add_parser(name, help=helps[name])
        groups[name] = p.add_subparsers(dest=f"{name}_what", metavar="WHAT", required=True)
    for reg in registrars:
        reg(sub, groups)
    return parser


def register(sub, groups):
    """Add the ``ldvsig`` subcommands to the ``ldv`` parser."""
    _register_process(sub)
    _register_simulate_capture(groups["simulate"])
    _register_plot_track(groups["plot"])


# --- ldv process -----------------------------------------------------------------------------
def _register_process(sub):
    from .pipeline import SPECKLE_ESTIMATORS, TONE_ESTIMATORS

    p = sub.add_parser("process", help="raw capture -> 50 Hz velocity track",
                       description="Raw photodetector capture(s) of one drive -> velocity "
                       "track (/track of formats.md). Several captures are joined in time "
                       "order; a drive file's /ldv/captures/* are all processed.")
    p.add_argument("capture", nargs="+", help="capture file(s): .h5, .sigmf-meta or .npy")
    p.add_argument("-o", "--output", required=True, help="track file to write (HDF5)")
    p.add_argument("--rate", type=float, default=50.0, help="output rate, Hz (default 50)")
    p.add_argument("--estimator", default="whittle",
                   choices=SPECKLE_ESTIMATORS + TONE_ESTIMATORS,
                   help="line estimator (default whittle, the maximum-likelihood line fit; "
                   "tone interpolators for bench tones)")
    p.add_argument("--max-speed", type=float, default=None,
                   help="max speed, m/s (default 40, or less if the sample rate cannot hold "
                   "it: the highest speed below Nyquist)")
    p.add_argument("--min-speed", type=float, default=0.5, help="min speed, m/s (default 0.5)")
    p.add_argument("--frequency-shift", type=float, default=None,
                   help="acousto-optic frequency shift, Hz (default: the capture's "
                   "frequency_shift_hz attribute, else 0)")
    p.add_argument("--calibration", default=None, help="calibration JSON (scale factor, "
                   "scale error, frequency offset)")
    p.add_argument("--nperseg", type=int, default=None, help="Welch segment, samples (auto)")
    p.add_argument("--overlap", type=float, default=None,
                   help="Welch overlap fraction (default: 0.125 for moment, else 0.5)")
    p.add_argument("--window", default=None, help="Welch window, NAME or NAME:PARAM (default: "
                   "tukey:0.25 for moment, else hann)")
    p.add_argument("--forward-only", action="store_true",
                   help="with a frequency shift, do not search reverse motion")
    p.add_argument("--min-snr", type=float, default=-10.0,
                   help="validity: min spectral peak over floor, dB (default -10)")
    p.add_argument("--min-detection", type=float, default=8.0,
                   help="validity: min line significance, noise sigmas")
    p.add_argument("--no-spur-search", action="store_true",
                   help="do not look for stationary narrow lines (spurs) to mask (saves "
                   "two whole-frame FFTs per 25 frames)")
    p.add_argument("--workers", type=int, default=2, help="analysis threads (default 2)")
    p.add_argument("--group", default=None, help="HDF5 group of the capture (default "
                   "/capture, or every /ldv/captures/* of a drive file)")
    p.set_defaults(func=_cmd_process)


def _cmd_process(args):
    from pathlib import Path

    import h5py
    import numpy as np

    from .atomic import atomic_path
    from .ldv_params import load_calibration
    from .pipeline import (
        ProcessConfig,
        _capture_infos,
        _check_geometry,
        fit_max_speed,
        process_capture,
    )
    from .track import write_track

    out = Path(args.output).resolve()
    for c in args.capture:
        if Path(c).resolve() == out:
            raise InputError("output would overwrite an input capture", path=args.output,
                             field="--output")
    cal = None if args.calibration is None else load_calibration(args.calibration)
    window = args.window
    if window is not None and ":" in window:
        name, _, par = window.partition(":")
        try:
            window = (name, float(par))
        except ValueError:
            raise InputError("window parameter must be a number", field="--window",
                             value=args.window) from None
    cfg = ProcessConfig(rate_hz=args.rate, estimator=args.estimator,
                        max_speed_mps=40.0 if args.max_speed is None else args.max_speed,
                        min_speed_mps=args.min_speed,
                        frequency_shift_hz=args.frequency_shift, calibration=cal,
                        nperseg=args.nperseg, overlap=args.overlap, window=window,
                        reverse=False if args.forward_only else None,
                        min_snr_db=args.min_snr,
                        min_detection=args.min_detection, workers=args.workers,
                        detect_spurs=not args.no_spur_search)
    if args.max_speed is None:  # the default range, capped by what the captures can hold
        fitted = fit_max_speed(cfg, _check_geometry(_capture_infos(args.capture, args.group)))
        if fitted.max_speed_mps != cfg.max_speed_mps:
            print(f"ldv process: max speed {fitted.max_speed_mps:g} m/s (the sample rate's "
                  f"Nyquist limit; --max-speed to change)", file=sys.stderr)
        cfg = fitted
    # the bar only on a terminal: in logs and pipes tqdm's carriage returns are noise
    # ``executor`` (set by ``ldv batch process``): where the blocks of frames are analysed
    track, diag = process_capture(args.capture, cfg, group=args.group,
                                  progress=sys.stderr.isatty(), diagnostics=True,
                                  executor=getattr(args, "executor", None))
    with atomic_path(args.output) as tmp, h5py.File(tmp, "w") as f:
        g = write_track(f, track)
        g.create_dataset("detection", data=diag["detection"])
        g.create_dataset("source", data=diag["source"])
        r = g.create_dataset("reason", data=diag["reason"].astype(np.uint8))
        r.attrs["codes"] = track.attrs["reason_codes"]
    n = len(track)
    from .tracking import REASONS

    codes, counts = np.unique(diag["reason"], return_counts=True)
    why = ", ".join(f"{REASONS.get(int(c), c)} {k}" for c, k in zip(codes, counts, strict=True)
                    if c)
    spurs = track.attrs.get("spurs_hz", ())
    print(f"{args.output}: {n} frames, {int(track.valid.sum())} valid "
          f"({100.0 * track.valid.mean() if n else 0.0:.1f} %)"
          + (f"; invalid: {why}" if why else "")
          + (f"; spurs masked at {', '.join(f'{f:.6g}' for f in spurs)} Hz" if len(spurs)
             else ""), file=sys.stderr)


# --- ldv simulate capture --------------------------------------------------------------------
def _register_simulate_capture(simulate):
    p = simulate.add_parser(
        "capture", help="simulate a raw photodetector capture (speckle, noise, truth)",
        description="Simulate the detector signal of a heterodyne LDV over a rough road: "
        "Gaussian speckle line of relative width --rel-width at f_D = 2 v cos(theta) / "
        "wavelength, white noise at --snr-db (full band), optional RIN, 1/f noise, DC, "
        "dropouts, frequency shift; int16 ADC. The truth goes into /truth (HDF5) or "
        "NAME.truth.h5 (SigMF, npy). Times of --dropout and --speed-profile are seconds "
        "since the first sample.")
    p.add_argument("-o", "--output", required=True,
                   help="capture to write: CAP.h5, NAME.sigmf-meta or NAME.npy")
    p.add_argument("--format", choices=("hdf5", "sigmf", "npy"), default=None,
                   help="default: from the file name")
    p.add_argument("--duration", type=float, default=1.0, help="s (default 1)")
    p.add_argument("--sample-rate", type=float, default=20e6, help="Hz (default 20e6)")
    sp = p.add_mutually_exclusive_group()
    sp.add_argument("--speed", type=float, default=None, help="constant speed, m/s (default 20)")
    sp.add_argument("--speed-profile", default=None, metavar="FILE.csv|ramp:START:STOP",
                    help="CSV of t_s,speed_mps (piecewise linear) or a linear ramp, m/s")
    p.add_argument("--wavelength", type=float, default=1.55e-6, help="m (default 1.55e-6)")
    p.add_argument("--beam-angle", type=float, default=80.0, help="deg (default 80)")
    p.add_argument("--rel-width", type=float, default=0.005,
                   help="line std / centre frequency (default 0.005)")
    p.add_argument("--snr-db", type=float, default=-10.0,
                   help="signal / white noise power over 0..fs/2, dB (default -10)")
    p.add_argument("--frequency-shift", "--shift-hz", dest="shift_hz", type=float, default=0.0,
                   help="acousto-optic frequency shift, Hz (default 0; recorded in the "
                   "capture's frequency_shift_hz attribute, which ldv process uses)")
    p.add_argument("--dropout", action="append", default=[], metavar="START:STOP",
                   help="signal dropout interval, s (repeatable)")
    p.add_argument("--dropout-rate", type=float, default=0.0,
                   help="random dropouts per second (default 0)")
    p.add_argument("--dropout-mean", type=float, default=0.02,
                   help="mean random dropout length, s (default 0.02)")
    p.add_argument("--dc", type=float, default=0.0, help="DC level, V")
    p.add_argument("--rin-db-hz", type=float, default=None,
                   help="laser RIN, dB/Hz (acts on --dc)")
    p.add_argument("--flicker-corner", type=float, default=0.0,
                   help="1/f noise corner frequency, Hz (0: off)")
    p.add_argument("--full-scale", type=float, default=1.0, help="ADC full scale, V")
    p.add_argument("--signal-rms", type=float, default=None,
                   help="signal rms, V (default: total rms at full scale / 8)")
    p.add_argument("--float32", action="store_true", help="store float32 volts, not int16")
    p.add_argument("--spur", action="append", default=[], metavar="FREQ:DB",
                   help="add a fixed front-end tone at FREQ Hz, DB over the speckle signal "
                   "power (repeatable; e.g. the AO leak 40e6:20, a supply tone 3e6:10)")
    p.add_argument("--burst", action="append", default=[], metavar="START:DUR:DB",
                   help="add a burst of broadband interference at START s for DUR s, DB over "
                   "the speckle signal power (repeatable; e.g. 0.5:0.002:20)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--start-time", type=float, default=0.0,
                   help="time of the first sample in the drive's time base, s")
    p.add_argument("--truth-rate", type=float, default=10000.0, help="truth rate, Hz")
    p.add_argument("--line-model", choices=("gaussian", "beam"), default="gaussian",
                   help="Doppler line shape: gaussian (--rel-width) or beam (from the ray "
                   "geometry of a focused Gaussian beam: asymmetric, mean lowered by "
                   "divergence^2 / 4; width from --spot-size / --divergence, else --rel-width)")
    p.add_argument("--spot-size", type=float, default=None,
                   help="beam waist at the surface, 1/e^2 radius, m (--line-model beam)")
    p.add_argument("--divergence", type=float, default=None,
                   help="far-field 1/e^2 half-angle divergence, rad (default "
                   "wavelength / (pi spot size); --line-model beam)")
    p.add_argument("--heave", type=float, default=0.0,
                   help="vertical speed amplitude of the head, m/s (sinusoidal; the reading "
                   "moves by -tan(theta) times it; default 0)")
    p.add_argument("--heave-hz", type=float, default=1.5,
                   help="heave frequency, Hz (default 1.5, body bounce)")
    p.set_defaults(func=_simulate_capture)


def _simulate_capture(args):
    from .simulate import parse_burst, parse_spur, speed_profile_from_spec, write_simulated_capture

    if args.speed_profile is not None:
        speed = speed_profile_from_spec(args.speed_profile)
    else:
        speed = 20.0 if args.speed is None else args.speed
    drops = []
    for d in args.dropout:
        try:
            a, b = (float(x) for x in d.split(":"))
        except ValueError:
            raise InputError("expected START:STOP in seconds", field="--dropout",
                             value=d) from None
        drops.append((a, b))
    info, truth = write_simulated_capture(
        args.output, format=args.format, duration_s=args.duration,
        sample_rate_hz=args.sample_rate, speed_mps=speed, wavelength_m=args.wavelength,
        beam_angle_deg=args.beam_angle, rel_width=args.rel_width, snr_db=args.snr_db,
        f_shift_hz=args.shift_hz, dropouts=drops, dropout_rate_hz=args.dropout_rate,
        dropout_mean_s=args.dropout_mean, dc_v=args.dc, rin_db_hz=args.rin_db_hz,
        flicker_corner_hz=args.flicker_corner, full_scale_v=args.full_scale,
        signal_rms_v=args.signal_rms, quantize=not args.float32, seed=args.seed,
        start_time_s=args.start_time, truth_rate_hz=args.truth_rate,
        spurs=[parse_spur(s) for s in args.spur],
        bursts=[parse_burst(b) for b in args.burst], line_model=args.line_model,
        spot_size_m=args.spot_size, divergence_rad=args.divergence, heave_mps=args.heave,
        heave_hz=args.heave_hz, progress=sys.stderr.isatty())
    fd = truth.f_doppler_hz
    print(f"wrote {info.path} ({info.format}, {info.n_samples} samples at "
          f"{info.sample_rate_hz:g} Hz, {info.duration_s:g} s); Doppler "
          f"{fd.min():.6g}..{fd.max():.6g} Hz, {len(truth.dropout_intervals)} dropout(s), "
          f"{truth.attrs['n_clipped']} clipped sample(s)")


# --- ldv plot track --------------------------------------------------------------------------
def _register_plot_track(plot):
    p = plot.add_parser("track", help="spectrogram with the track, velocity/SNR/width panels")
    p.add_argument("track", help="track file (HDF5 with /track)")
    p.add_argument("-o", "--output", required=True, help="figure to write (PNG)")
    p.add_argument("--capture", default=None, help="capture to draw the spectrogram of")
    p.add_argument("--group", default=None, help="HDF5 group of the capture")
    p.add_argument("--track-group", default="track", help="group of the track (default track)")
    p.set_defaults(func=_cmd_plot_track)


def _cmd_plot_track(args):
    from pathlib import Path

    from .plot import capture_spectrogram, plot_track, save_figure
    from .track import load_track

    track = load_track(args.track, group=args.track_group)
    spec = None
    if args.capture is not None:
        spec = capture_spectrogram(args.capture, group=args.group, track=track,
                                   progress=sys.stderr.isatty())
    fig = plot_track(track, spectrogram=spec, title=Path(args.track).name)
    save_figure(fig, args.output)


def _not_yet(args):
    raise InputError("this subcommand is not built yet")
