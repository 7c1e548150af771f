"""Opening HDF5 inputs for reading, with the workbench's one-line errors."""

from __future__ import annotations

from pathlib import Path

from ldvsig.errors import InputError


def open_h5_read(path, *, kind="HDF5 file"):
    """Open ``path`` read-only; missing file, a folder or an unreadable file -> InputError.

    Parameters
    ----------
    path : str or Path
    kind : str
        What the file should be, for the messages (e.g. "drive file (HDF5)").

    Returns
    -------
    h5py.File
        Open file (use as a context manager).
    """
    import h5py

    path = Path(path)
    if not path.exists():
        raise InputError(f"cannot open {kind}: no such file", path=path)
    if path.is_dir():
        raise InputError(f"cannot open {kind}: is a folder", path=path)
    try:
        return h5py.File(path, "r")
    except OSError as e:
        msg = " ".join(str(e).split())[:120]
        raise InputError(f"cannot open {kind}: not a readable HDF5 file (truncated or "
                         f"corrupt?): {msg}",
                         path=path) from None
