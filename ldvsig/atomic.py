"""Safe file output: check the target first, write beside it, rename at the end.

Three rules, shared by every command and library writer:

1. *Nothing half-written.*  A file is written to a hidden temporary file in
   the target's folder and renamed over the target only when complete
   (:func:`atomic_path`); a folder is assembled in a hidden temporary folder
   (:func:`atomic_dir`).  Any exception -- including ``KeyboardInterrupt``
   and the CLI's SIGTERM, which it turns into :class:`Terminated` -- removes
   the temporary.
2. *A command writes only its own files.*  :func:`atomic_dir` never deletes
   anything: into an existing folder it moves the files it made, one by one,
   replacing only files of the same name; everything else a user keeps there
   (``mydir/notes.txt``) stays.
3. *Problems before work.*  :func:`check_output` checks an output path up
   front (parent a folder and writable, no folder where a file is wanted and
   no file where a folder is wanted, the suffix, an existing non-empty folder
   or a file of another kind needing ``force``) and raises one-line
   :class:`~ldvsig.errors.InputError` s.  The ``ldv`` framework runs it on
   every subcommand's declared outputs (:func:`ldvsig.cli.declare_output`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import tempfile
from pathlib import Path

from .errors import InputError

__all__ = ["atomic_path", "atomic_dir", "check_output", "Terminated", "deferred_signals",
           "note_stop_signal", "clear_stop_signal", "stop_signal", "raise_if_stopped",
           "TEMP_PREFIX"]

#: every temporary made here starts with this (hidden, and easy to find if a
#: SIGKILL ever leaves one behind)
TEMP_PREFIX = ".ldv-tmp."


class Terminated(KeyboardInterrupt):
    """Raised by the CLI's SIGTERM handler: the same clean-up path as Ctrl-C."""


class _Pending:
    """The stop signal the CLI's handlers have seen, if any (``signum`` or 0).

    An exception raised by a signal handler lands wherever Python happens to be;
    inside a finaliser or a weakref callback it is printed as "Exception ignored"
    and lost, and the command would carry on and commit its outputs.  The handler
    therefore also records the signal here, and every commit
    (:func:`atomic_path`, :func:`atomic_dir`) and the CLI's exit check it, so a
    swallowed signal still stops the command before it writes anything.
    Process-wide by nature, like signal dispositions themselves.
    """

    signum = 0


def note_stop_signal(signum):
    """Record that a stop signal (SIGINT/SIGTERM) arrived; see :class:`_Pending`."""
    _Pending.signum = int(signum)


def clear_stop_signal():
    """Forget a recorded stop signal (the CLI does this when a command starts)."""
    _Pending.signum = 0


def stop_signal():
    """The recorded stop signal number, 0 when none arrived."""
    return _Pending.signum


def raise_if_stopped():
    """Raise :class:`Terminated` or ``KeyboardInterrupt`` if a stop signal was recorded."""
    if _Pending.signum == signal.SIGTERM:
        raise Terminated()
    if _Pending.signum:
        raise KeyboardInterrupt()


@contextlib.contextmanager
def deferred_signals():
    """Hold SIGINT and SIGTERM back while a commit (a run of renames) is under way.

    Signals that arrive meanwhile are delivered when the block ends, so an
    output is either wholly there or wholly absent.  No-op off the main thread
    or where ``pthread_sigmask`` is missing.
    """
    sigs = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    except (AttributeError, ValueError, OSError):
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _folder(path):
    return path.parent if str(path.parent) else Path(".")


@contextlib.contextmanager
def atomic_path(path, *, suffix=None):
    """Yield a temporary path in the target's folder; rename it to ``path`` on success.

    Parameters
    ----------
    path : str or os.PathLike
        Final file name.  An existing folder there is never replaced
        (:class:`~ldvsig.errors.InputError`).
    suffix : str, optional
        Suffix of the temporary file (default: that of ``path``, so that
        libraries choosing a format by extension still work).
    """
    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder, expected a file name", path=path)
    folder = _folder(path)
    _mkdirs(folder, path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{path.name}.",
                                   suffix=suffix or path.suffix or ".tmp", dir=folder)
    except OSError as e:
        raise InputError(f"cannot write here ({e.strerror or e})", path=path) from None
    os.close(fd)
    os.unlink(tmp)  # let the writer create it (h5py, savefig, ... want a fresh file)
    try:
        yield Path(tmp)
        with deferred_signals():
            raise_if_stopped()
            os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _mkdirs(folder, path):
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputError("a parent of the output is a file, not a folder", path=path) from None
    except NotADirectoryError:
        raise InputError("a parent of the output is a file, not a folder", path=path) from None
    except OSError as e:
        raise InputError(f"cannot create the output's folder ({e.strerror or e})",
                         path=path) from None


def _publish_mode(folder):
    """Give a folder made by ``tempfile.mkdtemp`` (mode 0700) the usual umask mode."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(folder, 0o777 & ~mask)


@contextlib.contextmanager
def atomic_dir(path):
    """Yield a temporary folder; on success its files land in ``path``.

    A new ``path`` is the renamed temporary folder.  Into an existing folder
    the files made are moved one by one (sub-folders merged), replacing only
    files of the same name: nothing else in ``path`` is touched.  Whether an
    existing non-empty folder may be written into at all is the caller's
    decision (:func:`check_output` with ``force``).

    Parameters
    ----------
    path : str or os.PathLike
        The output folder.  An existing file there is never replaced.
    """
    path = Path(os.path.abspath(path))           # "." and ".." get a real name
    if path.exists() and not path.is_dir():
        raise InputError("exists and is not a folder", path=path)
    parent = path if path.is_dir() else path.parent
    _mkdirs(parent, path)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{path.name}.", dir=parent))
    except OSError as e:
        raise InputError(f"cannot write here ({e.strerror or e})", path=path) from None
    try:
        _publish_mode(tmp)
        yield tmp
        with deferred_signals():
            raise_if_stopped()
            if path.is_dir():
                _check_merge(tmp, path)
                _merge(tmp, path)
            else:
                os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    else:
        shutil.rmtree(tmp, ignore_errors=True)   # empty after a merge


def _check_merge(src, dst):
    """Refuse a merge that would put a file over a folder or a folder over a file."""
    for item in src.iterdir():
        target = dst / item.name
        if item.is_dir() and not item.is_symlink():
            if target.exists() and not target.is_dir():
                raise InputError("exists and is not a folder; not replaced", path=target)
            if target.is_dir():
                _check_merge(item, target)
        elif target.is_dir():
            raise InputError("is a folder; not replaced by a file", path=target)


def _merge(src, dst):
    for item in sorted(src.iterdir()):
        target = dst / item.name
        if item.is_dir() and not item.is_symlink() and target.is_dir():
            _merge(item, target)
        else:
            os.replace(item, target)


# --- checking an output path up front ---------------------------------------------------------
def _first_existing(path):
    p = path
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def _probe_writable(folder, path, option):
    """Writable means we can make a file there (``os.access`` lies for root)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=TEMP_PREFIX + "probe.", dir=folder)
    except OSError as e:
        raise InputError(f"cannot write in {folder} ({e.strerror or e})", path=path,
                         field=option) from None
    os.close(fd)
    os.unlink(tmp)


def _h5_has(path, group):
    try:
        import h5py

        with h5py.File(path, "r") as f:
            return group in f
    except (OSError, ValueError):
        return False


def _json_has(path, key):
    import json

    try:
        with open(path, encoding="utf-8") as fp:
            d = json.load(fp)
    except (OSError, ValueError, UnicodeDecodeError):
        return False
    return isinstance(d, dict) and key in d


def check_output(path, *, kind="file", suffixes=None, force=False, h5_group=None,
                 json_key=None, option="-o/--output", what=None):
    """Check an output path before any work; return it as a :class:`~pathlib.Path`.

    Parameters
    ----------
    path : str or os.PathLike
        The output.
    kind : {"file", "folder", "any"}
        What will be written there (``"any"``: only the parent is checked).
    suffixes : sequence of str, optional
        Accepted file-name endings (case-insensitive), e.g. ``(".h5", ".hdf5")``.
    force : bool
        Allow writing into an existing non-empty folder (replacing only the
        files the command writes) or over an existing file of another kind.
    h5_group : str, optional
        For HDF5 outputs: an existing file is of "the same kind" (replaced
        without ``force``) only if it holds this group (e.g. ``"track"``).
    json_key : str, optional
        For JSON outputs: likewise, an existing file must hold this key.
    option : str
        The option named in error messages.
    what : str, optional
        What the output is, for messages (e.g. "track file").

    Raises
    ------
    InputError
        One line naming the path and the problem.
    """
    p = Path(os.path.abspath(path))
    what = what or ("output folder" if kind == "folder" else "output file")
    kw = {"path": path, "field": option}
    if kind == "file" and (str(path).endswith(os.sep) or p.is_dir()):
        raise InputError(f"is a folder, expected a {what} name", **kw)
    if kind == "folder" and p.exists() and not p.is_dir():
        raise InputError(f"exists and is not a folder; the {what} is never written over a "
                         "file", **kw)
    if suffixes and kind == "file":
        name = p.name.lower()
        if not any(name.endswith(s.lower()) for s in suffixes) or \
                any(name == s.lower() for s in suffixes):
            raise InputError(f"expected a {what} name ending in {' or '.join(suffixes)}", **kw)
    anc = _first_existing(p.parent if kind == "file" or not p.is_dir() else p)
    if not anc.is_dir():
        raise InputError("a parent of the output is a file, not a folder", **kw)
    _probe_writable(anc, path, option)
    if kind == "folder" and p.is_dir() and not force and any(
            not c.name.startswith(TEMP_PREFIX) for c in p.iterdir()):
        raise InputError("folder exists and is not empty; --force writes into it, replacing "
                         "only the files this command makes", **kw)
    if kind == "file" and p.exists() and not force:
        if p.stat().st_size > 0 and h5_group is not None and not _h5_has(p, h5_group):
            raise InputError(f"exists and is not a {what} (no /{h5_group}); --force to "
                             "replace it", **kw)
        if p.stat().st_size > 0 and json_key is not None and not _json_has(p, json_key):
            raise InputError(f"exists and is not a {what} (no \"{json_key}\"); --force to "
                             "replace it", **kw)
    return p
