"""Command-line framework of ``ldv`` and the signal-processing subcommands.

The ``ldv`` command is assembled in :mod:`nav.cli` (the top of the dependency
chain ldvsig <- calib <- nav) from each package's ``register`` function.  This
module holds the shared machinery: parser groups, the error policy (bad input
-> one line on stderr, exit status 2, no traceback) and the ``ldvsig``
subcommands ``process``, ``simulate capture`` and ``plot track``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import signal
import sys
from typing import NamedTuple

from .errors import InputError

__all__ = ["run", "register", "build_parser", "declare_output", "OutputSpec"]

GROUPS = ("simulate", "plot", "calibrate")

# argparse takes "-2e6" for an option; numbers (with exponents, inf, nan) are values
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.I)


class _Formatter(argparse.HelpFormatter):
    """Help with the default of every option that has one (unless the text already says)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default is argparse.SUPPRESS or action.option_strings == [] or \
                isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction,
                                    argparse._HelpAction, argparse._VersionAction,
                                    argparse._AppendAction)) or "default" in text.lower() \
                or f"({action.default})" in text:
            return text
        if action.default is None:
            return text
        return f"{text} (default %(default)s)" if text else "(default %(default)s)"


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line, and that reads negative numbers."""

    def __init__(self, *a, **k):
        k.setdefault("formatter_class", _Formatter)
        super().__init__(*a, **k)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message):
        """One line ``ldv: error: ...``, exit status 2 (the usage is one ``--help`` away)."""
        root = self.prog.split()[0]
        self.exit(2, f"{root}: error: {' '.join(str(message).split())} "
                  f"(see {self.prog} --help)\n")


class OutputSpec(NamedTuple):
    """An output a subcommand writes (see :func:`declare_output`)."""

    dest: str = "output"
    kind: str = "file"
    suffixes: tuple | None = None
    h5_group: str | None = None
    json_key: str | None = None
    what: str | None = None
    option: str = "-o/--output"


def declare_output(parser, dest="output", *, kind="file", suffixes=None, h5_group=None,
                   json_key=None, what=None, option=None):
    """Declare what a subcommand's output option writes; the framework checks it up front.

    Every subcommand with an ``-o/--output`` option gets ``--force`` and the
    checks of :func:`ldvsig.atomic.check_output` before its function runs: the
    parent a writable folder, no folder over a file or file over a folder, the
    suffix, an existing non-empty folder or a file of another kind only with
    ``--force``, and never one of the command's own inputs.  Undeclared outputs
    get the checks that hold for any kind (``kind="any"``).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    dest : str
        The option's ``dest`` (default ``"output"``).
    kind : {"file", "folder", "any"}
    suffixes : sequence of str, optional
        Accepted endings, e.g. ``(".h5", ".hdf5")``.
    h5_group, json_key : str, optional
        The group (key) an existing HDF5 (JSON) file must hold to be replaced
        without ``--force``.
    what : str, optional
        What the output is, for messages ("track file").
    option : str, optional
        Option name in messages (default from the parser's option strings).
    """
    if option is None:
        opts = [a.option_strings for a in parser._actions if a.dest == dest]
        option = "/".join(opts[0]) if opts and opts[0] else dest
    specs = list(getattr(parser, "_ldv_outputs", []))
    specs = [sp for sp in specs if sp.dest != dest]
    specs.append(OutputSpec(dest, kind, None if suffixes is None else tuple(suffixes),
                            h5_group, json_key, what, option))
    parser._ldv_outputs = specs
    return parser


H5 = (".h5", ".hdf5")
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def _leaves(parser):
    """Every (sub)parser that runs a command, recursively."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield parser
        return
    seen = set()
    for a in subs:
        for p in a.choices.values():
            if id(p) not in seen:
                seen.add(id(p))
                yield from _leaves(p)


def _leaves_of(subparsers_action):
    """Every command parser under a subparsers action (for tests and tools)."""
    seen = set()
    for p in subparsers_action.choices.values():
        if id(p) not in seen:
            seen.add(id(p))
            yield from _leaves(p)


def _nonnegative_seed(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be a whole number: {text}") from None
    if not 0 <= v < 2**63:
        raise argparse.ArgumentTypeError(f"seed must be >= 0: {text}")
    return v


def _finish_parser(p):
    """What every subcommand gets for free: --force, --quiet, --progress, checked outputs, seeds."""
    dests = {a.dest for a in p._actions}
    outputs = getattr(p, "_ldv_outputs", None)
    if outputs is None and "output" in dests:
        declare_output(p, kind="any")
        outputs = p._ldv_outputs
    if outputs and "force" not in dests:
        p.add_argument("--force", action="store_true",
                       help="write into an existing non-empty output folder, or over an "
                       "existing file of another kind (only the files this command makes are "
                       "replaced; nothing else is deleted)")
    for a in p._actions:
        if a.dest == "seed" and a.type in (None, int):
            a.type = _nonnegative_seed
    if "quiet" not in dests:
        p.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                       help="no progress and no summary on stdout (errors and warnings "
                       "still go to stderr)")
    if "progress" not in dests:
        p.add_argument("--progress", action="store_true", default=argparse.SUPPRESS,
                       help="progress bars on stderr even when it is not a terminal "
                       "(default: only on a terminal; TQDM_DISABLE=1 turns them off)")
    p.set_defaults(_ldv_outputs=tuple(outputs or ()))


def _input_paths(args, skip):
    out = []
    for k, v in vars(args).items():
        if k in skip or k.startswith("_"):
            continue
        for x in v if isinstance(v, list) else [v]:
            if isinstance(x, str) and x and os.path.isfile(x):
                out.append(os.path.realpath(x))
    return out


def _is_stream(path):
    """Standard output (``-``), a socket address (``tcp://...``) or a named pipe / device:
    a stream the command writes to as it goes, not a file it makes (no file checks)."""
    import stat

    text = str(path)
    if text == "-" or "://" in text:
        return True
    try:
        mode = os.stat(text).st_mode
    except OSError:
        return False
    return stat.S_ISFIFO(mode) or stat.S_ISCHR(mode) or stat.S_ISSOCK(mode)


def check_outputs(args):
    """Run the declared output checks on a parsed namespace (raises InputError)."""
    from .atomic import check_output

    specs = getattr(args, "_ldv_outputs", ())
    dests = {sp.dest for sp in specs}
    inputs = _input_paths(args, dests)
    for sp in specs:
        path = getattr(args, sp.dest, None)
        if path is None or _is_stream(path):
            continue
        if sp.kind != "folder" and os.path.realpath(path) in inputs:
            raise InputError("output would overwrite an input", path=path, field=sp.option)
        check_output(path, kind=sp.kind, suffixes=sp.suffixes, h5_group=sp.h5_group,
                     json_key=sp.json_key, force=bool(getattr(args, "force", False)),
                     option=sp.option, what=sp.what)


def _version():
    try:
        from importlib.metadata import version

        return version("ldv-workbench")
    except Exception:  # noqa: BLE001 - not installed: the package's own number
        from . import __version__

        return __version__


class _VersionAction(argparse._VersionAction):
    """``--version``: argparse's own action, the number looked up only when asked for
    (``importlib.metadata`` costs 15-25 ms of every command's start-up)."""

    def __call__(self, parser, namespace, values, option_string=None):
        self.version = f"%(prog)s {_version()}"
        super().__call__(parser, namespace, values, option_string)


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM (kill, job schedulers) -> :class:`~ldvsig.atomic.Terminated`, like Ctrl-C.

    Every writer cleans its temporaries on ``BaseException``, so the same clean-up
    runs for both signals.  Both handlers also record the signal
    (:func:`~ldvsig.atomic.note_stop_signal`): an exception raised inside a
    finaliser is swallowed by Python, and the record still stops every later
    commit and sets the exit status.  The previous handlers are restored afterwards.
    """
    from .atomic import Terminated, clear_stop_signal, note_stop_signal

    def on_term(signum, frame):
        note_stop_signal(signum)
        raise Terminated()

    def on_int(signum, frame):
        note_stop_signal(signum)
        raise KeyboardInterrupt()

    def unraisable(info, _previous=sys.unraisablehook):
        # the handlers' exception, raised inside a finaliser: recorded already, so
        # it is not printed as "Exception ignored ... Traceback" (others are)
        if isinstance(info.exc_value, KeyboardInterrupt):
            return
        _previous(info)

    clear_stop_signal()
    try:
        old_term = signal.signal(signal.SIGTERM, on_term)
    except ValueError:          # not the main thread: leave signals alone
        yield
        return
    old_int = signal.getsignal(signal.SIGINT)
    if old_int is signal.default_int_handler:     # leave a caller's own handler alone
        signal.signal(signal.SIGINT, on_int)
    old_hook, sys.unraisablehook = sys.unraisablehook, unraisable
    try:
        yield
    finally:
        sys.unraisablehook = old_hook
        signal.signal(signal.SIGTERM, old_term)
        if old_int is signal.default_int_handler:
            signal.signal(signal.SIGINT, old_int)


def run(argv, registrars, *, prog="ldv"):
    """Build the parser from ``registrars`` and run the chosen subcommand.

    Each registrar is called as ``registrar(sub, groups)`` where ``sub`` is the
    top-level subparsers object and ``groups`` maps ``"simulate"``, ``"plot"`` and
    ``"calibrate"`` to their own subparsers.  A subcommand sets ``func`` (called
    with the parsed namespace; returns an exit status or None) and may declare its
    outputs (:func:`declare_output`).  The framework gives every subcommand
    ``--force``/``--quiet``/``--progress``, checks outputs before the work, turns
    SIGTERM into the clean-up path of Ctrl-C and catches bad input.

    Returns
    -------
    int
        Exit status: 0 on success, 2 on bad input (one line on stderr), 130 on
        SIGINT, 143 on SIGTERM, 141 (128 + SIGPIPE, as a tool killed by SIGPIPE
        reports in the shell) when the reader of an output stream went away
        (``ldv ... | head``): nothing is printed, temporaries are removed as for a
        signal, and standard output is pointed at ``/dev/null`` so that Python's
        final flush does not print a traceback either.
    """
    from .atomic import Terminated, raise_if_stopped
    from .progress import cli_policy

    try:
        args = build_parser(registrars, prog=prog).parse_args(argv)
    except SystemExit as e:         # usage error (one line printed), --help, --version
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    except BrokenPipeError:         # ldv CMD --help | head
        _quiet_broken_stdout()
        return EXIT_BROKEN_PIPE
    quiet = bool(getattr(args, "quiet", False))
    try:
        with _sigterm_as_interrupt(), cli_policy(
                force=True if getattr(args, "progress", False) else None, quiet=quiet), \
                (open(os.devnull, "w") if quiet else contextlib.nullcontext()) as null:
            check_outputs(args)
            # data a command writes to stdout (``-o -``, ``--jsonl``) is its output, not
            # chatter: --quiet silences messages only, so keep the real stream for it
            args.data_stdout = sys.stdout
            with contextlib.redirect_stdout(null) if quiet else contextlib.nullcontext():
                status = args.func(args)
            raise_if_stopped()       # a signal swallowed inside a finaliser still counts
            sys.stdout.flush()       # a closed pipe shows here, not in the exit's flush
    except BrokenPipeError:          # before OSError: the reader went away, not an error
        _quiet_broken_stdout()
        return EXIT_BROKEN_PIPE
    except InputError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except Terminated:
        print(f"{prog}: terminated (SIGTERM); nothing half-written left behind",
              file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except OSError as e:     # the file system said no (disk full, permissions, ...)
        where = f"{e.filename}: " if e.filename else ""
        print(f"{prog}: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    return int(status or 0)


EXIT_BROKEN_PIPE = 128 + 13     # 141: SIGPIPE's status in the shell (head, cat, yes ...)


def _quiet_broken_stdout():
    """Point file descriptor 1 at ``/dev/null`` if standard output is a closed pipe, so
    that the interpreter's flush at exit finds a writable stream (no "Exception ignored"
    message).  An in-process caller's own ``sys.stdout`` (not a broken pipe) is left
    alone."""
    try:
        sys.stdout.flush()
        return
    except BrokenPipeError:
        pass
    except (OSError, ValueError, AttributeError):
        return
    try:
        fd = sys.stdout.fileno()
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, fd)
        os.close(null)
    except (OSError, ValueError, AttributeError):
        pass


def build_parser(registrars, *, prog="ldv"):
    """The ``ldv`` argument parser with the subcommands of ``registrars`` (see :func:`run`).

    Every command parser is finished here (:func:`_finish_parser`): ``--force``,
    ``--quiet``, ``--progress``, declared output checks, seeds >= 0.
    """
    parser = _Parser(prog=prog, description="LDV workbench: raw LDV captures "
                     "-> velocity -> calibration -> SINS/LDV navigation.")
    parser.add_argument("--version", action=_VersionAction)
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="no progress and no summary on stdout")
    parser.add_argument("--progress", action="store_true",
                        help="progress bars even when stderr is not a terminal")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                parser_class=_Parser)
    groups = {}
    helps = {"simulate": "make synthetic data with known truth",
             "plot": "draw figures to PNG", "calibrate": "calibrate the LDV"}
    for name in GROUPS:
        p = sub.add_parser(name, help=helps[name])
        groups[name] = p.add_subparsers(dest=f"{name}_what", metavar="WHAT", required=True,
                                        parser_class=_Parser)
    for reg in registrars:
        reg(sub, groups)
    for leaf in _leaves(parser):
        _finish_parser(leaf)
    return parser


def register(sub, groups):
    """Add the ``ldvsig`` subcommands to the ``ldv`` parser."""
    _register_process(sub)
    _register_simulate_capture(groups["simulate"])
    _register_plot_track(groups["plot"])
    _register_convert(sub)


# --- ldv process -----------------------------------------------------------------------------
SUPPRESS = argparse.SUPPRESS


def positive(text):
    """argparse type: a finite number > 0 (the message shows the value as typed)."""
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be > 0: {text}")
    return v


def nm_to_m(text):
    """argparse type: a wavelength in nm, returned in m (``--wavelength-nm``)."""
    return float(text) * 1e-9


def m_to_nm(text):
    """argparse type: a wavelength in m, returned in nm (``--wavelength`` where nm is kept)."""
    return float(text) * 1e9


def _defaults(cls):
    """``{field: default}`` of a dataclass: CLI options take their defaults from the API."""
    import dataclasses

    return {f.name: f.default for f in dataclasses.fields(cls)
            if f.default is not dataclasses.MISSING}


def process_config(args, *, workers=None):
    """The :class:`ldvsig.pipeline.ProcessConfig` of parsed ``ldv process`` options.

    One place for ``ldv process`` and ``ldv live`` (which must analyse and track alike).
    ``max_speed_mps`` stays None without ``--max-speed``: the default range, capped by what
    the captures' sample rate can hold (:func:`ldvsig.pipeline.fit_max_speed`).
    """
    from .ldv_params import load_calibration
    from .pipeline import ProcessConfig

    cal = None if args.calibration is None else load_calibration(args.calibration)
    window = args.window
    if window is not None and ":" in window:
        name, _, par = window.partition(":")
        try:
            window = (name, float(par))
        except ValueError:
            raise InputError("window parameter must be a number", field="--window",
                             value=args.window) from None
    extra = {} if getattr(args, "estimator", None) is None else {"estimator": args.estimator}
    return ProcessConfig(rate_hz=args.rate, max_speed_mps=args.max_speed,
                         min_speed_mps=args.min_speed, frequency_shift_hz=args.frequency_shift,
                         calibration=cal, nperseg=args.nperseg, overlap=args.overlap,
                         window=window, reverse=False if args.forward_only else None,
                         min_snr_db=args.min_snr, min_detection=args.min_detection,
                         workers=args.workers if workers is None else workers,
                         detect_spurs=not args.no_spur_search,
                         fft_plan=getattr(args, "fft_plan", "tuned"), **extra)


def _register_process(sub):
    from .pipeline import SPECKLE_ESTIMATORS, TONE_ESTIMATORS, ProcessConfig

    p = sub.add_parser("process", help="raw capture -> 50 Hz velocity track",
                       description="Raw photodetector capture(s) of one drive -> velocity "
                       "track (/track of formats.md). Several captures are joined in time "
                       "order; a drive file's /ldv/captures/* are all processed.")
    p.add_argument("capture", nargs="+", help="capture file(s): .h5, .sigmf-meta, .npy, scope "
                   ".csv/.tsv, .wav, .tdms or raw .bin (see --format)")
    p.add_argument("-o", "--output", required=True, help="track file to write (HDF5)")
    D = _defaults(ProcessConfig)      # one source of defaults: the API's dataclass
    p.add_argument("--rate", type=positive, default=D["rate_hz"], help="output rate, Hz")
    p.add_argument("--estimator", default=D["estimator"],
                   choices=SPECKLE_ESTIMATORS + TONE_ESTIMATORS,
                   help="line estimator (default whittle, the maximum-likelihood line fit; "
                   "tone interpolators for bench tones)")
    p.add_argument("--max-speed", type=float, default=None,
                   help="max speed, m/s (default 40, or less if the sample rate cannot hold "
                   "it: the highest speed below Nyquist)")
    p.add_argument("--min-speed", type=float, default=D["min_speed_mps"], help="min speed, m/s")
    add_capture_options(p, shift=False)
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
    p.add_argument("--min-snr", type=float, default=D["min_snr_db"],
                   help="validity: min spectral peak over floor, dB")
    p.add_argument("--min-detection", type=float, default=D["min_detection"],
                   help="validity: min line significance, noise sigmas")
    p.add_argument("--no-spur-search", action="store_true",
                   help="do not look for stationary narrow lines (spurs) to mask (saves "
                   "two whole-frame FFTs per 25 frames)")
    p.add_argument("--workers", type=int, default=D["workers"], help="analysis threads")
    p.add_argument("--fft-plan", choices=("tuned", "estimate"), default=D["fft_plan"],
                   help="FFT plans: tuned (timed once per machine and cached as FFTW wisdom, "
                   "20-35 %% faster; default) or estimate (untimed, no cache)")
    p.add_argument("--group", default=None, help="HDF5 group of the capture (default "
                   "/capture, or every /ldv/captures/* of a drive file)")
    declare_output(p, suffixes=H5, h5_group="track", what="track file")
    p.set_defaults(func=_cmd_process)


def _cmd_process(args):
    from pathlib import Path

    import h5py
    import numpy as np

    from .atomic import atomic_path
    from .pipeline import (
        DEFAULT_MAX_SPEED_MPS,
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
    options = capture_options(args)
    cfg = process_config(args)
    if args.max_speed is None:  # the default range, capped by what the captures can hold
        fitted = fit_max_speed(cfg, _check_geometry(_capture_infos(args.capture, args.group,
                                                                   options)))
        if fitted.max_speed_mps != DEFAULT_MAX_SPEED_MPS:
            print(f"ldv process: max speed {fitted.max_speed_mps:g} m/s (the sample rate's "
                  f"Nyquist limit; --max-speed to change)", file=sys.stderr)
        cfg = fitted
    # bars only on a terminal or with --progress: the framework's policy (ldvsig.progress)
    # ``executor`` (set by ``ldv batch process``): where the blocks of frames are analysed
    from .progress import cli_progress

    track, diag = process_capture(args.capture, cfg, group=args.group,
                                  progress=cli_progress(), diagnostics=True,
                                  options=options,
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
                   help="capture to write: CAP.h5, NAME.sigmf-meta, NAME.npy, .csv, .wav, "
                   ".tdms or .bin")
    p.add_argument("--format", choices=_format_choices(), default=None,
                   help="default: from the file name")
    p.add_argument("--iq", action="store_true",
                   help="quadrature (I/Q) detection: complex samples whose Doppler frequency "
                   "is signed (a reversing vehicle reads negative speed); int16 I/Q pairs")
    p.add_argument("--duration", type=positive, default=1.0, help="s (default 1)")
    p.add_argument("--sample-rate", type=positive, default=20e6, help="Hz (default 20e6)")
    sp = p.add_mutually_exclusive_group()
    sp.add_argument("--speed", type=float, default=None, help="constant speed, m/s (default 20)")
    sp.add_argument("--speed-profile", default=None, metavar="FILE.csv|ramp:START:STOP",
                    help="CSV of t_s,speed_mps (piecewise linear) or a linear ramp, m/s")
    p.add_argument("--wavelength", type=float, default=1.55e-6, help="m (default 1.55e-6)")
    p.add_argument("--wavelength-nm", dest="wavelength", type=nm_to_m, default=SUPPRESS,
                   help="the same in nm (as ldv simulate drive takes it)")
    p.add_argument("--beam-angle", "--beam-angle-deg", type=float, default=80.0,
                   help="deg (default 80)")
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
    p.add_argument("--seed", type=int, default=1, help="random seed")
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
    declare_output(p, suffixes=H5 + (".sigmf-meta", ".npy"), h5_group="capture",
                   what="capture file")
    p.set_defaults(func=_simulate_capture)


def speed_and_dropouts(args):
    """Speed (m/s, a profile, or 20 m/s by default) and ``(start, stop)`` dropouts (s) of
    parsed ``ldv simulate capture`` options (``--speed``, ``--speed-profile``, ``--dropout``);
    shared by the file and the ``--stream`` paths."""
    from .simulate import speed_profile_from_spec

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
    return speed, drops


def _simulate_capture(args):
    from .simulate import parse_burst, parse_spur, write_simulated_capture

    speed, drops = speed_and_dropouts(args)
    info, truth = write_simulated_capture(
        args.output, format=args.format, duration_s=args.duration,
        sample_rate_hz=args.sample_rate, speed_mps=speed, wavelength_m=args.wavelength,
        beam_angle_deg=args.beam_angle, rel_width=args.rel_width, snr_db=args.snr_db,
        f_shift_hz=args.shift_hz, dropouts=drops, dropout_rate_hz=args.dropout_rate,
        dropout_mean_s=args.dropout_mean, dc_v=args.dc, rin_db_hz=args.rin_db_hz,
        flicker_corner_hz=args.flicker_corner, full_scale_v=args.full_scale,
        signal_rms_v=args.signal_rms, quantize=not args.float32, seed=args.seed,
        start_time_s=args.start_time, truth_rate_hz=args.truth_rate, iq=args.iq,
        spurs=[parse_spur(s) for s in args.spur],
        bursts=[parse_burst(b) for b in args.burst], line_model=args.line_model,
        spot_size_m=args.spot_size, divergence_rad=args.divergence, heave_mps=args.heave,
        heave_hz=args.heave_hz, progress=True)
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
    add_capture_options(p)
    p.add_argument("--truth", default=None, metavar="FILE",
                   help="simulator truth (a simulated capture or its NAME.truth.h5) for the "
                   "truth and error panels (default: the --capture's truth when it has one)")
    declare_output(p, suffixes=FIGURE_SUFFIXES, what="figure")
    p.set_defaults(func=_cmd_plot_track)


def _cmd_plot_track(args):
    from pathlib import Path

    from .plot import capture_spectrogram, plot_track, save_figure
    from .track import load_track

    track = load_track(args.track, group=args.track_group)
    spec = None
    if args.capture is not None:
        spec = capture_spectrogram(args.capture, group=args.group, track=track,
                                   progress=True, options=capture_options(args))
    truth = None
    src = args.truth or args.capture
    if src is not None:
        from .simulate import read_truth

        try:
            truth = read_truth(src)
        except InputError:
            if args.truth is not None:      # asked for: say why not
                raise
    fig = plot_track(track, spectrogram=spec, truth=truth, title=Path(args.track).name)
    save_figure(fig, args.output)


# --- capture options shared by the commands that read captures -------------------------------
def _format_choices():
    from .capture import FORMATS

    return tuple(FORMATS) + ("h5", "tsv", "raw")


def add_capture_options(p, *, shift=True):
    """Add the flags that supply or override capture metadata and describe raw layouts.

    One spelling and unit per quantity across all commands: ``--sample-rate``
    (Hz), ``--start-time`` (s), ``--wavelength`` (m), ``--beam-angle`` (deg),
    ``--frequency-shift`` (Hz, unless the command has its own), ``--volts-per-count``
    (V), ``--format``, ``--dtype``, ``--byte-order``, ``--offset`` (bytes),
    ``--channel``, ``--iq``.
    """
    g = p.add_argument_group("capture metadata and layout (supply what the file does not "
                             "state, or override it)")
    g.add_argument("--format", choices=_format_choices(), default=None,
                   help="capture format where the suffix does not say (default: from the "
                   "suffix; .csv .tsv .txt .wav .tdms .bin .raw .dat .npy .h5 .sigmf-meta)")
    g.add_argument("--sample-rate", type=float, default=None, metavar="HZ",
                   help="ADC sample rate, Hz")
    g.add_argument("--start-time", type=float, default=None, metavar="S",
                   help="time of the first sample in the drive's time base, s")
    g.add_argument("--wavelength", type=float, default=None, metavar="M",
                   help="laser wavelength, m (e.g. 1.55e-6)")
    g.add_argument("--beam-angle", type=float, default=None, metavar="DEG",
                   help="beam angle to the direction of motion, deg")
    if shift:
        g.add_argument("--frequency-shift", type=float, default=None, metavar="HZ",
                       help="acousto-optic frequency shift, Hz")
    g.add_argument("--volts-per-count", type=float, default=None, metavar="V",
                   help="ADC scale, V per count")
    g.add_argument("--dtype", default=None,
                   help="raw binary sample type: int8 int16 int32 uint8 uint16 float32 float64, "
                   "complex64 complex128 (interleaved float I/Q), ci8 ci16 ci32 (interleaved "
                   "integer I/Q), or a NumPy spelling such as >i2")
    g.add_argument("--byte-order", choices=("little", "big"), default=None,
                   help="raw binary byte order (default little)")
    g.add_argument("--offset", type=int, default=None, metavar="BYTES",
                   help="raw binary header bytes before the first sample (default 0)")
    g.add_argument("--channel", default=None,
                   help="signal of a multi-channel file: CSV column name, TDMS channel "
                   "(group/channel), or its 1-based number")
    g.add_argument("--iq", action="store_true",
                   help="read two signals (CSV columns, WAV/TDMS channels: --channel and the "
                   "next) as I and Q of a quadrature detector")


def capture_options(args):
    """The :class:`~ldvsig.capture.CaptureOptions` of parsed :func:`add_capture_options` flags."""
    from .capture import CaptureOptions

    return CaptureOptions(format=args.format, sample_rate_hz=args.sample_rate,
                          start_time_s=args.start_time, wavelength_m=args.wavelength,
                          beam_angle_deg=args.beam_angle,
                          frequency_shift_hz=getattr(args, "frequency_shift", None),
                          volts_per_count=args.volts_per_count, dtype=args.dtype,
                          byte_order=args.byte_order, offset_bytes=args.offset,
                          channel=args.channel, iq=args.iq)


# --- ldv convert capture ---------------------------------------------------------------------
def _register_convert(sub):
    p = sub.add_parser("convert", help="convert files between formats")
    cs = p.add_subparsers(dest="convert_what", metavar="WHAT", required=True)
    c = cs.add_parser(
        "capture", help="convert a capture to another format (samples and metadata kept)",
        description="Read a capture in any supported format and write it in another, streamed "
        "in bounded memory: samples in their stored type (counts stay counts), the LDV "
        "metadata in the file where the format allows (CSV header lines, WAV ldvj chunk, "
        "TDMS properties, HDF5 attributes, SigMF ldv: fields) or in a JSON sidecar (.bin, "
        ".npy). Metadata flags supply what the input does not state.")
    c.add_argument("input", help="capture to read")
    c.add_argument("-o", "--output", required=True,
                   help="capture to write: .h5, .sigmf-meta, .npy, .csv, .tsv, .wav, .tdms, .bin")
    c.add_argument("--to", choices=_format_choices(), default=None,
                   help="output format where the suffix does not say")
    c.add_argument("--group", default="/capture", help="HDF5 group of the input capture")
    add_capture_options(c)
    c.set_defaults(func=_cmd_convert)


def _cmd_convert(args):
    from pathlib import Path

    from .capture import CaptureWriter, capture_format, open_capture

    src, dst = Path(args.input).resolve(), Path(args.output).resolve()
    if src == dst:
        raise InputError("output would overwrite the input capture", path=args.output,
                         field="--output")
    options = capture_options(args)
    fmt_out = capture_format(args.output, args.to)
    with open_capture(args.input, group=args.group, options=options) as rd:
        i = rd.info
        extra = {}
        with CaptureWriter(args.output, sample_rate_hz=i.sample_rate_hz,
                           start_time_s=i.start_time_s, wavelength_m=i.wavelength_m,
                           beam_angle_deg=i.beam_angle_deg, volts_per_count=i.volts_per_count,
                           frequency_shift_hz=i.frequency_shift_hz or None, format=fmt_out,
                           dtype=i.dtype, attrs=extra) as w:
            from .progress import progress_bar

            step = 1 << 20
            with progress_bar(total=i.n_samples, desc="ldv convert", unit="S",
                              unit_scale=True, enabled=sys.stderr.isatty()) as bar:
                for a in range(0, i.n_samples, step):
                    m = min(step, i.n_samples - a)
                    w.append(rd.read_raw(a, m))
                    bar.update(m)
    print(f"wrote {w.info.path} ({w.info.format}, {w.info.dtype}, {w.info.n_samples} samples "
          f"at {w.info.sample_rate_hz:g} Hz)", file=sys.stderr)


def _not_yet(args):
    raise InputError("this subcommand is not built yet")
