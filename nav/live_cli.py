"""``ldv live`` and the test sources ``ldv simulate capture --stream`` / ``ldv simulate imu``.

``ldv live`` sits in ``nav`` (the top of the dependency chain) because it can run the
forward SINS/LDV filter beside the track (:mod:`nav.live`); the signal part is
:mod:`ldvsig.live` and :mod:`ldvsig.stream`.
"""

from __future__ import annotations

import argparse
import sys

from ldvsig.errors import InputError

__all__ = ["register"]


def register(sub, groups):
    """Add ``ldv live``, ``ldv simulate imu`` and ``--stream`` of ``ldv simulate capture``."""
    _register_live(sub)
    _register_capture_stream(groups["simulate"])
    _register_simulate_imu(groups["simulate"])


def _note(text):
    print(f"ldv live: {text}", file=sys.stderr, flush=True)


# --- ldv live ---------------------------------------------------------------------------------
def _register_live(sub):
    from ldvsig.pipeline import SPECKLE_ESTIMATORS, TONE_ESTIMATORS

    p = sub.add_parser(
        "live", help="samples as they arrive -> velocity track as it grows (and SINS/LDV)",
        description="Read raw LDV samples as they arrive (stdin, a named pipe, tcp://HOST:PORT, "
        "or a growing HDF5 capture written in SWMR mode) and write the track as it grows "
        "(HDF5 SWMR, readable meanwhile), one line per frame on stdout (--jsonl or --text). "
        "Same frame analysis and tracking as ldv process: the finished track equals the one "
        "ldv process makes from the same samples. Stream attributes come from a "
        "'LDVSTREAM1 {json}' header line or from the flags. With --imu, the forward "
        "SINS/LDV filter runs beside it (--nav-output). SIGINT/SIGTERM stop it cleanly.")
    p.add_argument("--input", "-i", required=True,
                   help="'-' (stdin), a named pipe or file, tcp://HOST:PORT, or CAP.h5 (SWMR)")
    p.add_argument("-o", "--output", default=None, help="track file to write (HDF5, SWMR)")
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--jsonl", action="store_true",
                     help="one JSON object per frame on stdout (t, velocity_mps, valid, ...)")
    fmt.add_argument("--text", action="store_true", help="one text line per frame on stdout")
    s = p.add_argument_group("stream attributes (when the stream has no header)")
    s.add_argument("--dtype", choices=("int16", "float32"), default=None)
    s.add_argument("--sample-rate", type=float, default=None, help="Hz")
    s.add_argument("--wavelength", type=float, default=None, help="m")
    s.add_argument("--beam-angle", type=float, default=None, help="deg")
    s.add_argument("--start-time", type=float, default=None,
                   help="time of sample 0 in the drive's time base, s (default 0)")
    s.add_argument("--stream-shift", type=float, default=None,
                   help="the LDV's frequency shift, Hz (stream attribute; default 0)")
    s.add_argument("--group", default=None, help="HDF5 group of a capture input (/capture)")
    r = p.add_argument_group("source behaviour")
    r.add_argument("--stall", type=float, default=1.0,
                   help="note on stderr after this long without data, s (default 1)")
    r.add_argument("--idle-exit", type=float, default=None,
                   help="stop after this long without data, s (default: never)")
    r.add_argument("--follow", action="store_true", help="keep reading a file as it grows")
    r.add_argument("--reconnect", action=argparse.BooleanOptionalAction, default=None,
                   help="when the source closes, connect again (TCP) or wait for the next "
                   "writer (named pipe) (default: yes for TCP, no for a pipe)")
    pr = p.add_argument_group("processing (as ldv process)")
    pr.add_argument("--rate", type=float, default=50.0, help="output rate, Hz (default 50)")
    pr.add_argument("--batch", type=int, default=1, metavar="N",
                    help="frames analysed together (default 1: each at once; 2 halves the "
                    "CPU per frame for one frame more of latency)")
    pr.add_argument("--estimator", default=None, choices=SPECKLE_ESTIMATORS + TONE_ESTIMATORS,
                    help="line estimator (default: that of ldv process)")
    pr.add_argument("--max-speed", type=float, default=None,
                    help="max speed, m/s (default 40, or the sample rate's limit)")
    pr.add_argument("--min-speed", type=float, default=0.5)
    pr.add_argument("--frequency-shift", type=float, default=None,
                    help="override the stream's frequency shift, Hz")
    pr.add_argument("--calibration", default=None, help="calibration JSON")
    pr.add_argument("--nperseg", type=int, default=None)
    pr.add_argument("--overlap", type=float, default=None)
    pr.add_argument("--window", default=None, help="NAME or NAME:PARAM")
    pr.add_argument("--forward-only", action="store_true")
    pr.add_argument("--min-snr", type=float, default=-10.0)
    pr.add_argument("--min-detection", type=float, default=8.0)
    pr.add_argument("--no-spur-search", action="store_true",
                    help="do not look for stationary narrow lines (spurs) to mask")
    n = p.add_argument_group("navigation (forward SINS/LDV filter)")
    n.add_argument("--imu", default=None,
                   help="IMU stream: '-'... as --input (records t, dtheta, dvel; header "
                   "LDVSTREAM1 with kind imu), or a drive file's /imu replayed (D.h5)")
    n.add_argument("--nav-output", default=None, help="navigation solution file (HDF5 SWMR)")
    n.add_argument("--lat", type=float, default=None, help="start latitude, deg")
    n.add_argument("--lon", type=float, default=None, help="start longitude, deg")
    n.add_argument("--height", type=float, default=0.0, help="start height, m")
    n.add_argument("--static", type=float, default=None,
                   help="initial stand-still for the alignment, s (default: the IMU header's)")
    n.add_argument("--mount-yaw", type=float, default=0.0, help="nominal LDV mount yaw, deg")
    n.add_argument("--mount-pitch", type=float, default=0.0, help="nominal mount pitch, deg")
    n.add_argument("--filter", choices=("paper14", "extended18"), default="extended18")
    v = p.add_argument_group("live view")
    v.add_argument("--view", default=None, metavar="PNG|window",
                   help="a live view: 'window' (matplotlib window; needs a display) or a PNG "
                   "path rewritten at --view-rate (headless)")
    v.add_argument("--view-rate", type=float, default=2.0, help="view refresh, Hz (default 2)")
    v.add_argument("--view-span", type=float, default=20.0, help="seconds shown (default 20)")
    p.set_defaults(func=_cmd_live)


def _config_for(args):
    from ldvsig.cli import process_config
    from ldvsig.pipeline import DEFAULT_MAX_SPEED_MPS, fit_max_speed

    cfg = process_config(args, workers=1)       # exactly as ldv process builds it

    def config_for(info):
        if args.max_speed is None:
            fitted = fit_max_speed(cfg, [info])
            if fitted.max_speed_mps != DEFAULT_MAX_SPEED_MPS:
                _note(f"max speed {fitted.max_speed_mps:g} m/s (the sample rate's Nyquist "
                      "limit; --max-speed to change)")
            return fitted
        return cfg

    return config_for


def _cmd_live(args):
    from ldvsig.live import run_live
    from ldvsig.stream import open_source

    if args.output is None and not (args.jsonl or args.text) and args.nav_output is None:
        raise InputError("nothing to write: give -o TRACK.h5, --jsonl or --text",
                         field="--output")
    from pathlib import Path

    for opt, out in (("--output", args.output), ("--nav-output", args.nav_output)):
        if out is not None and Path(out).exists() and not args.force:
            raise InputError("output exists (refusing to replace it; --force to)", path=out,
                             field=opt)
    meta = {"kind": "ldv", "dtype": args.dtype, "sample_rate_hz": args.sample_rate,
            "wavelength_m": args.wavelength, "beam_angle_deg": args.beam_angle,
            "start_time_s": args.start_time, "frequency_shift_hz": args.stream_shift,
            "group": args.group}
    meta = {k: v for k, v in meta.items() if v is not None}
    config_for = _config_for(args)
    hooks, extra = [], []
    nav_hook = None
    if args.imu is not None:
        from .live import LiveNavHook

        nav_hook = LiveNavHook.from_args(args, note=_note)
        hooks.append(nav_hook)
        extra.append((nav_hook.reader, nav_hook.on_imu_event))
    elif args.nav_output is not None:
        raise InputError("--nav-output needs an IMU stream (--imu)", field="--nav-output")
    view = None
    if args.view is not None:
        from ldvsig.live_view import LiveView

        view = LiveView(args.view, rate_hz=args.view_rate, span_s=args.view_span,
                        nav=nav_hook)
        hooks.append(view)
    _warm_up()
    reader = open_source(args.input, meta, stall_s=args.stall, follow=args.follow,
                         idle_exit_s=args.idle_exit, reconnect=args.reconnect)
    fmt = "jsonl" if args.jsonl else ("text" if args.text else None)
    if args.batch < 1:
        raise InputError("must be at least 1", field="--batch", value=args.batch)
    summary = run_live(reader, config_for, output=args.output, force=args.force, fmt=fmt,
                       min_batch=args.batch,
                       hooks=hooks, spectrogram_bins=256 if view is not None else 0,
                       extra_readers=extra, note=_note, source=args.input,
                       out=getattr(args, "data_stdout", None))
    c = summary["counts"]
    med, p99, _mx = summary["latency_disk_s"]
    msg = (f"{summary['frames']} frames ({', '.join(f'{k} {v}' for k, v in c.items() if v)}), "
           f"{summary['samples']} samples")
    if summary["frames"] and args.output:
        msg += f"; row on disk {1e3 * med:.1f} ms after the frame's last sample (p99 " \
               f"{1e3 * p99:.1f} ms)"
    if nav_hook is not None:
        msg += f"; {nav_hook.summary()}"
    _note(msg)
    sig = summary["signal"]
    if summary["error"] is not None:
        return 2
    if sig is None and summary.get("pipe_closed") and not args.output and not hooks:
        from ldvsig.cli import EXIT_BROKEN_PIPE

        return EXIT_BROKEN_PIPE     # the lines were the product: as ldv run() for | head
    return 0 if sig is None else 128 + int(sig)


def _warm_up():
    """Import what the first frames need before the source is opened (the spur search's
    FFT interface alone takes seconds to import on a loaded machine): the first frames
    then do not wait for imports while their samples queue."""
    import importlib

    for name in ("ldvsig.pipeline", "ldvsig.estimators", "ldvsig.spurs", "ldvsig.spectrum",
                 "scipy.fft", "scipy.special", "pyfftw", "pyfftw.builders"):
        try:
            importlib.import_module(name)
        except ImportError:
            pass


# --- ldv simulate capture --stream ----------------------------------------------------------
def _register_capture_stream(simulate):
    p = simulate.choices["capture"]
    g = p.add_argument_group("streaming (test source for ldv live)")
    g.add_argument("--stream", action="store_true",
                   help="stream the samples to -o instead of writing a file: '-' (stdout), "
                   "tcp://HOST:PORT (listen), a named pipe, or CAP.h5 (a growing SWMR "
                   "capture), paced at --realtime times real time")
    g.add_argument("--realtime", type=float, default=1.0,
                   help="pace factor: 1 real time, 2 twice as fast, 0 as fast as possible")
    g.add_argument("--loop", type=float, default=None, metavar="S",
                   help="simulate S seconds once and repeat them for --duration (the "
                   "simulator alone cannot keep up with 20 MS/s on a shared machine)")
    g.add_argument("--endless", action="store_true", help="with --loop: no end")
    g.add_argument("--no-header", action="store_true",
                   help="raw samples only (ldv live then needs --dtype --sample-rate ...)")
    g.add_argument("--replay", default=None, metavar="CAP",
                   help="stream this capture file's samples instead of simulating (a drive "
                   "file: all its /ldv/captures, one after the other)")
    g.add_argument("--wall-time", type=float, default=None,
                   help="wall-clock time (time.time()) at which sample 0 is due (default: "
                   "now); give the IMU stream the same to pace both in step")
    g.add_argument("--replay-group", default=None, help="HDF5 group of --replay")
    orig = p.get_default("func")

    def func(args):
        if not args.stream:
            if args.replay or args.loop:
                raise InputError("--replay and --loop need --stream", field="--stream")
            return orig(args)
        return _stream_capture(args)

    p.set_defaults(func=func)


def _stream_capture(args):
    from ldvsig.cli import speed_and_dropouts
    from ldvsig.stream import replay_stream, serve_stream, simulated_stream

    def note(t):
        print(f"ldv simulate capture: {t}", file=sys.stderr, flush=True)

    if args.replay is not None:
        meta, blocks = replay_stream(args.replay, group=args.replay_group)
    else:
        speed, drops = speed_and_dropouts(args)
        meta, blocks = simulated_stream(
            duration_s=None if args.endless else args.duration, loop_s=args.loop,
            sample_rate_hz=args.sample_rate, speed_mps=speed, wavelength_m=args.wavelength,
            beam_angle_deg=args.beam_angle, rel_width=args.rel_width, snr_db=args.snr_db,
            f_shift_hz=args.shift_hz, dropouts=drops, dropout_rate_hz=args.dropout_rate,
            dropout_mean_s=args.dropout_mean, dc_v=args.dc, rin_db_hz=args.rin_db_hz,
            flicker_corner_hz=args.flicker_corner, full_scale_v=args.full_scale,
            signal_rms_v=args.signal_rms, quantize=not args.float32, seed=args.seed,
            start_time_s=args.start_time, truth_rate_hz=args.truth_rate)
    n = serve_stream(args.output, meta, blocks, speed=args.realtime,
                     header=not args.no_header, note=note, wall_time_s=args.wall_time,
                     stdout=getattr(args, "data_stdout", None))
    note(f"{n} samples sent ({n / meta['sample_rate_hz']:.3f} s)")


# --- ldv simulate imu ----------------------------------------------------------------------
def _register_simulate_imu(simulate):
    p = simulate.add_parser(
        "imu", help="stream a drive's IMU increments in real time (test source for ldv live)",
        description="Replay /imu of a drive file (ldv simulate drive) as an IMU stream: a "
        "LDVSTREAM1 header (kind imu, rate, /init) and records of 7 little-endian float64 "
        "(t, dtheta xyz, dvel xyz), paced at real time, to '-', a named pipe or "
        "tcp://HOST:PORT.")
    p.add_argument("drive", help="drive file with /imu and /init")
    p.add_argument("-o", "--output", required=True, help="'-', a named pipe, tcp://HOST:PORT")
    p.add_argument("--realtime", type=float, default=1.0, help="pace factor (0: no pacing)")
    p.add_argument("--wall-time", type=float, default=None,
                   help="wall-clock time (time.time()) of the drive's t = start (default now)")
    p.set_defaults(func=_cmd_simulate_imu)


def _cmd_simulate_imu(args):
    from .live import serve_imu

    n = serve_imu(args.drive, args.output, speed=args.realtime, wall_time_s=args.wall_time,
                  stdout=getattr(args, "data_stdout", None))
    print(f"ldv simulate imu: {n} records sent", file=sys.stderr)
