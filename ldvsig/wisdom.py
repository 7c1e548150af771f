"""FFTW wisdom cached between runs, as FFTW's own text, never as a pickle.

Planning the FFTs costs ~0.2 s per start; FFTW can export what it learned
(``pyfftw.export_wisdom``: one byte string per precision, FFTW's plain-text
wisdom format) and import it again (``pyfftw.import_wisdom``, parsed by FFTW
itself).  The cache is a JSON file in the user's cache folder holding those
strings.  Nothing in it is executed: a tampered or foreign file is at worst
rejected by FFTW's parser (and ignored here), never run.  The file is used only
if it belongs to the user and nobody else may write it.

:func:`cached_plan` makes the pipeline's FFT plans from that cache: a plan FFTW
chose by timing (``FFTW_PATIENT``, 20-35 % faster than ``FFTW_ESTIMATE`` on the
pipeline's 4096-point float32 transforms) is timed once per machine, shape and FFTW
thread count, under a file lock, and recorded; every later process -- ``ldv
process``, ``ldv live``, ``ldv batch`` workers on this machine -- then builds
exactly that plan from the wisdom (``FFTW_WISDOM_ONLY``), so their numbers agree to
the last bit.  Saving merges: under the lock the file's wisdom is imported before
the union is written, so processes never drop what others recorded.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

__all__ = ["wisdom_path", "load_wisdom", "save_wisdom", "cached_plan"]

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
    """Merge FFTW's current wisdom into the cache if it grew (best effort, atomic).

    Under the cache's lock (:func:`_lock`) the file's wisdom is imported first, so
    that what other processes recorded meanwhile is kept (FFTW's wisdom only
    accumulates), then the union is written (temporary file and rename).
    """
    try:
        from .spectrum import import_pyfftw

        pyfftw = import_pyfftw()
        if pyfftw.export_wisdom() == previous:
            return False
        path = path or wisdom_path()
        with _lock(path):
            return _write_merged(path)
    except Exception:  # noqa: BLE001 - caching is optional
        return False


def _write_merged(path):
    """Import the file's wisdom, then write FFTW's (the union) in its place; the caller
    holds the lock."""
    from .atomic import atomic_path
    from .spectrum import import_pyfftw

    pyfftw = import_pyfftw()
    try:
        before = _decode(path) if os.path.exists(path) else None
    except Exception:  # noqa: BLE001 - not a cache file of ours: replaced by one
        before = None
    if before is not None:
        pyfftw.import_wisdom(before)
    wisdom = pyfftw.export_wisdom()
    if wisdom == before:
        return False
    text = json.dumps({"format": FORMAT, "wisdom": [w.decode("ascii") for w in wisdom]})
    Path(path).parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="ascii")
        os.chmod(tmp, 0o600)
    return True


#: Longest wait for another process's planning, s: then this one plans without the lock
LOCK_WAIT_S = 60.0


def _lock(path, wait_s=None):
    """An exclusive lock on ``PATH.lock`` (a context manager).

    The lock file is the user's own (created 0600, not followed if a link, used only
    if it belongs to the user and nobody else may write it, as the cache itself).  A
    lock held longer than ``wait_s`` (default :data:`LOCK_WAIT_S`: a stopped or hung
    process, a lock that is not ours) is given up on: the block then runs without it
    (planning costs time, never correctness).  Where no lock can be had (no ``fcntl``,
    a read-only cache) the block runs without one.
    """
    import contextlib
    import time

    wait_s = LOCK_WAIT_S if wait_s is None else float(wait_s)

    @contextlib.contextmanager
    def held():
        fd = None
        try:
            import fcntl

            lock = Path(str(path) + ".lock")
            lock.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
                         | getattr(os, "O_NONBLOCK", 0), 0o600)
            if not _trusted(lock):
                raise PermissionError(f"{lock} is not the user's own")
            deadline = time.monotonic() + wait_s
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() > deadline:
                        raise TimeoutError(f"{lock} held for over {wait_s:g} s") from None
                    time.sleep(0.05)
        except Exception:  # noqa: BLE001 - no lock: the block runs without one
            if fd is not None:
                os.close(fd)
            fd = None
        try:
            yield
        finally:
            if fd is not None:
                os.close(fd)  # closing releases the flock

    return held()


def cached_plan(build, *, effort="FFTW_PATIENT", path=None):
    """An FFTW plan from the wisdom cache, timed and recorded once per machine and shape.

    (Wisdom is per FFTW thread count too: plans of other ``threads`` are other shapes.)

    Parameters
    ----------
    build : callable
        ``build(flags)`` -> ``pyfftw.FFTW``: the plan for the caller's buffers with
        these planner flags (a tuple of FFTW flag names).
    effort : str
        FFTW planner effort of the timing (``"FFTW_MEASURE"``, ``"FFTW_PATIENT"``,
        ``"FFTW_EXHAUSTIVE"``).  No time limit: a plan cut short by one is not
        recorded as wisdom FFTW will reuse.
    path : path-like, optional
        The cache (default :func:`wisdom_path`).

    Returns
    -------
    pyfftw.FFTW
        Built from wisdom when this machine has timed the shape before (in this
        process or recorded in the cache); otherwise planned now, with the cache
        locked so that processes starting together time it once, and recorded.

    Notes
    -----
    Where the cache cannot be read or written the plan is still timed (every run
    then pays the planning, and runs may pick different plans: results then agree
    to float32 rounding, about 1e-7, rather than to the bit).
    """
    wisdom_only = ("FFTW_WISDOM_ONLY", effort)
    try:
        return build(wisdom_only)
    except RuntimeError:  # pyfftw: no wisdom for this plan
        pass
    path = path or wisdom_path()
    with _lock(path):
        load_wisdom(path)  # another process may have timed it meanwhile
        try:
            return build(wisdom_only)
        except RuntimeError:
            pass
        plan = build((effort,))
        try:
            _write_merged(path)
        except Exception:  # noqa: BLE001 - caching is optional
            pass
    return plan
