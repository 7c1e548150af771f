"""FFTW wisdom cached between runs, as FFTW's own text, never as a pickle.

Planning the FFTs costs ~0.2 s per start; FFTW can export what it learned
(``pyfftw.export_wisdom``: one byte string per precision, FFTW's plain-text
wisdom format) and import it again (``pyfftw.import_wisdom``, parsed by FFTW
itself).  The cache is a JSON file in the user's cache folder holding those
strings.  Nothing in it is executed: a tampered or foreign file is at worst
rejected by FFTW's parser (and ignored here), never run.  The file is used only
if it belongs to the user and nobody else may write it.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

__all__ = ["wisdom_path", "load_wisdom", "save_wisdom"]

FORMAT = "ldv-workbench fftw-wisdom/1"
MAX_BYTES = 4 << 20


def wisdom_path():
    """``$XDG_CACHE_HOME/ldv-workbench/fftw_wisdom.json`` (default ``~/.cache``)."""
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(root) / "ldv-workbench" / "fftw_wisdom.json"


def _trusted(path):
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_BYTES:
        return False
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        return False
    return not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def _decode(path):
    """The three wisdom byte strings of a cache file, or None if it is not one."""
    if not _trusted(path):
        return None
    d = json.loads(Path(path).read_text(encoding="ascii"))
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        return None
    w = d.get("wisdom")
    if not (isinstance(w, list) and len(w) == 3 and all(isinstance(x, str) for x in w)):
        return None
    if any(x and not x.lstrip().startswith("(fftw") for x in w):
        return None
    return tuple(x.encode("ascii") for x in w)


def load_wisdom(path=None):
    """Import cached wisdom into FFTW; returns what was imported (None if nothing)."""
    try:
        from .spectrum import import_pyfftw

        pyfftw = import_pyfftw()
        wisdom = _decode(path or wisdom_path())
        if wisdom is None:
            return None
        pyfftw.import_wisdom(wisdom)
    except Exception:  # noqa: BLE001 - a missing, foreign or stale cache only costs planning
        return None
    return wisdom


def save_wisdom(previous=None, path=None):
    """Write FFTW's current wisdom to the cache if it grew (best effort, atomic)."""
    try:
        from .atomic import atomic_path
        from .spectrum import import_pyfftw

        pyfftw = import_pyfftw()

        wisdom = pyfftw.export_wisdom()
        if wisdom == previous:
            return False
        text = json.dumps({"format": FORMAT,
                           "wisdom": [w.decode("ascii") for w in wisdom]})
        with atomic_path(path or wisdom_path()) as tmp:
            tmp.write_text(text, encoding="ascii")
            os.chmod(tmp, 0o600)
    except Exception:  # noqa: BLE001 - caching is optional
        return False
    return True
