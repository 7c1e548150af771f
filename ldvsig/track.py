"""The velocity track: what the signal pipeline writes (``/track`` of the spec).

A reader needs only ``t``, ``velocity_mps`` and ``valid``; the other datasets
are optional (tracks from other tools may lack them) and read as NaN.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py
import numpy as np

from .atomic import atomic_path
from .errors import InputError
from .hdf5 import open_h5_read

__all__ = ["Track", "read_track", "write_track", "save_track", "load_track"]

_OPTIONAL = ("f_doppler_hz", "snr_db", "width_hz", "velocity_sigma_mps")


@dataclasses.dataclass(frozen=True)
class Track:
    """A velocity track, one row per output frame.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Centre time of each estimate in the drive's time base, s.
    velocity_mps : ndarray, shape (m,)
        Speed along the LDV's forward axis, m/s.
    valid : ndarray of bool, shape (m,)
        False where no trustworthy estimate exists.
    f_doppler_hz, snr_db, width_hz, velocity_sigma_mps : ndarray, shape (m,)
        Doppler frequency (Hz), spectral peak over noise floor (dB), spectral
        width of the Doppler peak (Hz) and 1-sigma velocity uncertainty (m/s);
        NaN where unknown.
    rate_hz, wavelength_m, beam_angle_deg : float
        Output rate (Hz), laser wavelength (m), beam angle theta (deg).
    estimator : str
        Name of the line estimator that made the track.
    attrs : dict
        Further attributes (kept on read, written back on write).
    """

    t: np.ndarray
    velocity_mps: np.ndarray
    valid: np.ndarray
    f_doppler_hz: np.ndarray | None = None
    snr_db: np.ndarray | None = None
    width_hz: np.ndarray | None = None
    velocity_sigma_mps: np.ndarray | None = None
    rate_hz: float = float("nan")
    wavelength_m: float = float("nan")
    beam_angle_deg: float = float("nan")
    estimator: str = ""
    attrs: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        n = len(self.t)
        for name in ("t", "velocity_mps"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        object.__setattr__(self, "valid", np.asarray(self.valid, dtype=bool))
        for name in _OPTIONAL:
            v = getattr(self, name)
            v = np.full(n, np.nan) if v is None else np.asarray(v, dtype=np.float64)
            object.__setattr__(self, name, v)
        for name in ("velocity_mps", "valid", *_OPTIONAL):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"Track.{name} has shape {getattr(self, name).shape}, "
                                 f"expected ({n},)")

    def __len__(self):
        return len(self.t)

    def select(self, mask):
        """Return the track restricted to the rows where ``mask`` is true."""
        kw = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for name in ("t", "velocity_mps", "valid", *_OPTIONAL):
            kw[name] = kw[name][mask]
        return Track(**kw)


def write_track(group, track, *, name="track"):
    """Write ``track`` into the HDF5 group ``group[name]`` (created; use ``name=None``
    to write into ``group`` itself)."""
    g = group if name is None else group.create_group(name)
    g.create_dataset("t", data=track.t)
    g.create_dataset("velocity_mps", data=track.velocity_mps)
    g.create_dataset("valid", data=track.valid)
    for key in _OPTIONAL:
        g.create_dataset(key, data=getattr(track, key))
    for key, val in track.attrs.items():
        g.attrs[key] = val
    g.attrs["rate_hz"] = float(track.rate_hz)
    g.attrs["wavelength_m"] = float(track.wavelength_m)
    g.attrs["beam_angle_deg"] = float(track.beam_angle_deg)
    g.attrs["estimator"] = str(track.estimator)
    return g


def save_track(path, track):
    """Write ``track`` to a new track file ``path`` (``/track``), atomically."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        write_track(f, track)
    return Path(path)


def read_track(group, *, path="<memory>"):
    """Read a track from an open HDF5 group holding ``t``, ``velocity_mps``, ``valid``.

    Raises
    ------
    InputError
        If a required dataset is missing or the shapes disagree.
    """
    where = group.name
    for key in ("t", "velocity_mps", "valid"):
        if key not in group:
            raise InputError("missing dataset of the velocity track", path=path,
                             field=f"{where.rstrip('/')}/{key}")
    t = np.asarray(group["t"][()], dtype=np.float64)
    kw = {}
    for key in ("velocity_mps", "valid", *_OPTIONAL):
        if key in group:
            arr = group[key][()]
            if np.shape(arr) != t.shape:
                raise InputError(f"shape {np.shape(arr)} differs from t's {t.shape}", path=path,
                                 field=f"{where.rstrip('/')}/{key}")
            kw[key] = arr
    a = dict(group.attrs)
    def _f(key):
        return float(a.pop(key)) if key in a else float("nan")
    rate = _f("rate_hz")
    wl = _f("wavelength_m")
    th = _f("beam_angle_deg")
    est = a.pop("estimator", "")
    est = est.decode() if isinstance(est, bytes) else str(est)
    if not np.all(np.isfinite(t)):
        raise InputError("time stamps must be finite", path=path, field=f"{where}/t")
    if len(t) > 1 and np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise InputError("time stamps must increase", path=path, field=f"{where}/t",
                         value=float(t[i + 1]))
    return Track(t=t, rate_hz=rate, wavelength_m=wl, beam_angle_deg=th, estimator=est,
                 attrs=a, **kw)


def load_track(path, *, group="track"):
    """Read the track stored at ``group`` of the HDF5 file ``path``."""
    path = Path(path)
    with open_h5_read(path) as f:
        if group not in f:
            raise InputError("missing group", path=path, field=f"/{group}")
        return read_track(f[group], path=path)
