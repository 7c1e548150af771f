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

__all__ = ["run", "register"]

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
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except InputError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return int(status or 0)


def register(sub, groups):
    """Add the ``ldvsig`` subcommands to the ``ldv`` parser."""
    _register_process(sub)
    _register_simulate_capture(groups["simulate"])
    _register_plot_track(groups["plot"])


# --- ldv process -----------------------------------------------------------------------------
def _register_process(sub):
    p = sub.add_parser("process", help="raw capture -> 50 Hz velocity track")
    p.add_argument("capture", nargs="+", help="capture file(s): .h5, .sigmf-meta or .npy")
    p.add_argument("-o", "--output", required=True, help="track file to write (HDF5)")
    p.set_defaults(func=_not_yet)


# --- ldv simulate capture --------------------------------------------------------------------
def _register_simulate_capture(simulate):
    p = simulate.add_parser("capture", help="simulate a raw photodetector capture")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_not_yet)


# --- ldv plot track --------------------------------------------------------------------------
def _register_plot_track(plot):
    p = plot.add_parser("track", help="spectrogram with the track, velocity/SNR/width panels")
    p.add_argument("track")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_not_yet)


def _not_yet(args):
    raise InputError("this subcommand is not built yet")
