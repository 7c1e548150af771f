"""The ``ldv`` console command: every subcommand, assembled from the three packages.

``nav`` sits at the top of the dependency chain (ldvsig <- calib <- nav), so the
entry point lives here and adds the navigation subcommands to those of
:mod:`ldvsig.cli` and :mod:`calib.cli`.
"""

from __future__ import annotations

import sys

import calib.cli
import ldvsig.cli
from ldvsig.errors import InputError

__all__ = ["main", "register"]


def register(sub, groups):
    """Add the ``nav`` subcommands (navigate, report, simulate drive, calibrate road, demo)."""
    _register_navigate(sub)
    _register_report(sub)
    _register_simulate_drive(groups["simulate"])
    _register_calibrate_road(groups["calibrate"])
    _register_demo(sub)


# --- ldv navigate ----------------------------------------------------------------------------
def _register_navigate(sub):
    p = sub.add_parser("navigate", help="navigate a drive (pure INS or SINS/LDV)")
    p.add_argument("drive")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_not_yet)


# --- ldv report ------------------------------------------------------------------------------
def _register_report(sub):
    p = sub.add_parser("report", help="figures and a summary of a navigation result")
    p.add_argument("nav")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_not_yet)


# --- ldv simulate drive ----------------------------------------------------------------------
def _register_simulate_drive(simulate):
    p = simulate.add_parser("drive", help="simulate a drive: IMU, LDV, GNSS and truth")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_not_yet)


# --- ldv calibrate road ----------------------------------------------------------------------
def _register_calibrate_road(calibrate):
    p = calibrate.add_parser("road", help="dynamic LDV calibration from a drive")
    p.add_argument("drive")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_not_yet)


# --- ldv demo --------------------------------------------------------------------------------
def _register_demo(sub):
    p = sub.add_parser("demo", help="simulate, process, calibrate and navigate a short raw drive")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_not_yet)


def _not_yet(args):
    raise InputError("this subcommand is not built yet")


def main(argv=None):
    """Entry point of ``ldv``; returns through ``sys.exit`` with the exit status."""
    status = ldvsig.cli.run(sys.argv[1:] if argv is None else argv,
                            [ldvsig.cli.register, calib.cli.register, register])
    sys.exit(status)


if __name__ == "__main__":
    main()
