"""The ``ldv`` console command: every subcommand, assembled from the three packages."""

from __future__ import annotations

import sys

import calib.cli
import ldvsig.cli

__all__ = ["main", "register"]


def register(sub, groups):
    """Add the ``nav`` subcommands (navigate, report, simulate drive, calibrate road, demo)."""


def main(argv=None):
    """Entry point of ``ldv``; returns through ``sys.exit`` with the exit status."""
    status = ldvsig.cli.run(sys.argv[1:] if argv is None else argv,
                            [ldvsig.cli.register, calib.cli.register, register])
    sys.exit(status)


if __name__ == "__main__":
    main()
