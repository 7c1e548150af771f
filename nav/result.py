"""The navigation result: the spec's ``/nav`` group as a frozen dataclass, and its file IO.

Layout (``shared/spec/formats.md``, "Navigation result")::

    /nav/t                  (n,)   s, the drive's time base
    /nav/lla                (n, 3) lat_deg, lon_deg, height_m
    /nav/vel_enu            (n, 3) m/s
    /nav/att_deg            (n, 3) pitch, roll, heading (deg, heading in [0, 360))
    /nav/gyro_bias_radps    (n, 3) estimated gyro bias, body RFU (rad/s)
    /nav/accel_bias_mps2    (n, 3) estimated accelerometer bias, body RFU (m/s^2)
    /nav/ldv_scale_error, /nav/ldv_scale_error_sigma           (n,)  optional
    /nav/ldv_mount_yaw_rad, /nav/ldv_mount_yaw_rad_sigma       (n,)  optional
    /nav/ldv_mount_pitch_rad, /nav/ldv_mount_pitch_rad_sigma   (n,)  optional
    /nav/<extra>            (n, ...) any further per-epoch datasets (e.g. sigmas)
    /nav  attrs: mode, description, and any further attributes

Every dataset has one row per entry of ``/nav/t``.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

import numpy as np

from ldvsig.atomic import atomic_path
from ldvsig.errors import InputError

__all__ = ["NavResult", "save_nav", "load_nav", "write_nav", "read_nav", "OPTIONAL_SERIES"]

#: optional (n,) series of the online LDV calibration, with their file names
OPTIONAL_SERIES = (
    "ldv_scale_error", "ldv_scale_error_sigma",
    "ldv_mount_yaw_rad", "ldv_mount_yaw_rad_sigma",
    "ldv_mount_pitch_rad", "ldv_mount_pitch_rad_sigma",
)


@dataclass(frozen=True, eq=False)
class NavResult:
    """A navigation solution, one row per epoch.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Epoch times (s), strictly increasing.
    lla_deg : ndarray, shape (n, 3)
        Latitude (deg), longitude (deg), ellipsoidal height (m).
    vel_enu : ndarray, shape (n, 3)
        Velocity East, North, Up (m/s).
    att_deg : ndarray, shape (n, 3)
        Pitch, roll, heading (deg); the spec's convention.
    gyro_bias_radps, accel_bias_mps2 : ndarray, shape (n, 3), optional
        Estimated sensor biases in body RFU (rad/s, m/s^2); ``None`` means not
        estimated and is stored as zeros.
    ldv_scale_error, ldv_scale_error_sigma, ldv_mount_yaw_rad, ldv_mount_yaw_rad_sigma,
    ldv_mount_pitch_rad, ldv_mount_pitch_rad_sigma : ndarray, shape (n,), optional
        Online LDV calibration estimates (true minus nominal) and their 1-sigma.
    extra : dict of str -> ndarray
        Further per-epoch datasets (first axis n), e.g. ``"att_sigma_deg"``.
    mode : str
        E.g. ``"ins"``, ``"ins+ldv"``.
    description : str
        Free text: filter and options.
    attrs : dict
        Further scalar/string attributes of ``/nav``.
    """

    t: np.ndarray
    lla_deg: np.ndarray
    vel_enu: np.ndarray
    att_deg: np.ndarray
    gyro_bias_radps: np.ndarray | None = None
    accel_bias_mps2: np.ndarray | None = None
    ldv_scale_error: np.ndarray | None = None
    ldv_scale_error_sigma: np.ndarray | None = None
    ldv_mount_yaw_rad: np.ndarray | None = None
    ldv_mount_yaw_rad_sigma: np.ndarray | None = None
    ldv_mount_pitch_rad: np.ndarray | None = None
    ldv_mount_pitch_rad_sigma: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    mode: str = "ins"
    description: str = ""
    attrs: dict = field(default_factory=dict)

    @property
    def lla(self):
        """``lla_deg`` under its file name (``/nav/lla``: lat deg, lon deg, height m)."""
        return self.lla_deg

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size == 0:
            raise InputError("nav time must be a non-empty 1-D array", field="/nav/t",
                             value=t.shape)
        n = t.size
        if n > 1 and not np.all(np.diff(t) > 0):
            i = int(np.argmin(np.diff(t)))
            raise InputError("nav time must increase strictly", field="/nav/t",
                             value=(i, float(t[i]), float(t[i + 1])))
        object.__setattr__(self, "t", t)
        for name in ("lla_deg", "vel_enu", "att_deg", "gyro_bias_radps", "accel_bias_mps2"):
            v = getattr(self, name)
            if v is None:
                if name in ("gyro_bias_radps", "accel_bias_mps2"):
                    object.__setattr__(self, name, np.zeros((n, 3)))
                    continue
            v = np.asarray(v, dtype=float)
            if v.shape != (n, 3):
                raise InputError(f"nav dataset must have shape ({n}, 3)", field=name,
                                 value=v.shape)
            object.__setattr__(self, name, v)
        for name in OPTIONAL_SERIES:
            v = getattr(self, name)
            if v is None:
                continue
            v = np.asarray(v, dtype=float)
            if v.shape != (n,):
                raise InputError(f"nav series must have shape ({n},)", field=name,
                                 value=v.shape)
            object.__setattr__(self, name, v)
        extra = {}
        for k, v in dict(self.extra).items():
            v = np.asarray(v)
            if v.ndim == 0 or v.shape[0] != n:
                raise InputError(f"extra nav dataset must have {n} rows", field=k,
                                 value=v.shape)
            extra[str(k)] = v
        object.__setattr__(self, "extra", extra)
        object.__setattr__(self, "attrs", dict(self.attrs))

    @property
    def n(self):
        """Number of epochs."""
        return self.t.size

    @property
    def duration_s(self):
        """Time span of the solution (s)."""
        return float(self.t[-1] - self.t[0])

    @property
    def has_ldv_calibration(self):
        """True if the result carries online LDV calibration estimates."""
        return self.ldv_scale_error is not None or self.ldv_mount_yaw_rad is not None

    def replace(self, **changes):
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


_FILE_NAMES = {"lla_deg": "lla"}  # field -> dataset name where they differ


def _attr_value(v):
    if isinstance(v, (str, int, float, bool, np.integer, np.floating, np.bool_)):
        return v
    if isinstance(v, np.ndarray) and v.dtype.kind in "biuf":
        return v
    return json.dumps(v, default=str)


def write_nav(h5group, result):
    """Write ``result`` into an open h5py group (the ``/nav`` group itself)."""
    g = h5group
    g.create_dataset("t", data=result.t)
    for name in ("lla_deg", "vel_enu", "att_deg", "gyro_bias_radps", "accel_bias_mps2",
                 *OPTIONAL_SERIES):
        v = getattr(result, name)
        if v is not None:
            g.create_dataset(_FILE_NAMES.get(name, name), data=v,
                             compression="gzip" if v.size > 4096 else None)
    for k, v in result.extra.items():
        g.create_dataset(k, data=v, compression="gzip" if v.size > 4096 else None)
    for k, v in result.attrs.items():
        g.attrs[k] = _attr_value(v)
    g.attrs["mode"] = str(result.mode)
    g.attrs["description"] = str(result.description)


def save_nav(path, result, *, group="nav"):
    """Write a :class:`NavResult` to an HDF5 file atomically (the spec's ``/nav``).

    Parameters
    ----------
    path : str or os.PathLike
        Output file (replaced).
    result : NavResult
    group : str
        Group name (default ``"nav"``).
    """
    import h5py

    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        write_nav(f.create_group(group), result)


def read_nav(h5group, *, path=None):
    """Read a :class:`NavResult` from an open h5py group; bad content -> InputError."""
    g = h5group
    gname = g.name
    for name in ("t", "lla", "vel_enu", "att_deg"):
        if name not in g:
            raise InputError("missing navigation dataset", path=path, field=f"{gname}/{name}")
    kw = {}
    known = {"t", "lla", "vel_enu", "att_deg", "gyro_bias_radps", "accel_bias_mps2",
             *OPTIONAL_SERIES}
    kw["t"] = g["t"][()]
    kw["lla_deg"] = g["lla"][()]
    kw["vel_enu"] = g["vel_enu"][()]
    kw["att_deg"] = g["att_deg"][()]
    for name in ("gyro_bias_radps", "accel_bias_mps2", *OPTIONAL_SERIES):
        if name in g:
            kw[name] = g[name][()]
    import h5py

    kw["extra"] = {k: g[k][()] for k in g if k not in known and isinstance(g[k], h5py.Dataset)}
    attrs = {}
    for k, v in g.attrs.items():
        if isinstance(v, bytes):
            v = v.decode()
        attrs[k] = v
    kw["mode"] = str(attrs.pop("mode", "unknown"))
    kw["description"] = str(attrs.pop("description", ""))
    kw["attrs"] = attrs
    try:
        return NavResult(**kw)
    except InputError as exc:
        raise InputError(str(exc), path=path) from None


def load_nav(path, *, group="nav"):
    """Read a navigation result file written by :func:`save_nav` (or any spec-conforming tool).

    Raises
    ------
    InputError
        Missing file or group, missing datasets, wrong shapes, non-increasing time.
    """
    from ldvsig.hdf5 import open_h5_read

    with open_h5_read(path, kind="navigation file (HDF5)") as f:
        if group not in f:
            raise InputError("no navigation group", path=path, field=f"/{group}")
        return read_nav(f[group], path=path)
