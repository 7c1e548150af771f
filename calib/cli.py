"""``ldv calibrate bench`` and ``ldv simulate bench``."""

from __future__ import annotations

__all__ = ["register"]


def register(sub, groups):
    """Add the ``calib`` subcommands to the ``ldv`` parser."""
