"""Opening HDF5 inputs for reading, with the workbench's one-line errors.

The one opener every reader of the workbench's HDF5 files (captures, tracks,
drives, bench sessions, navigation results) goes through, so that a missing,
truncated or corrupt file always gives the same clear :class:`InputError`.
"""

from __future__ import annotations

from pathlib import Path

from .errors import InputError

__all__ = ["open_h5_read"]


def open_h5_read(path, *, kind=None):
    """Open ``path`` read-only; a missing file, a folder or an unreadable file -> InputError.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    kind : str, optional
        What the file should be, for the messages (e.g. ``"drive file (HDF5)"``): they
        then read ``cannot open <kind>: ...``.

    Returns
    -------
    h5py.File
        The open file (use it as a context manager).
    """
    import h5py

    path = Path(path)
    prefix = f"cannot open {kind}: " if kind else ""
    if not path.exists():
        raise InputError(f"{prefix}no such file", path=path)
    if path.is_dir():
        raise InputError(f"{prefix}is a folder, not an HDF5 file", path=path)
    try:
        return h5py.File(path, "r")
    except OSError as e:
        msg = " ".join(str(e).split())[:160]
        raise InputError(f"{prefix}not a readable HDF5 file (truncated or corrupt?): {msg}",
                         path=path) from None
