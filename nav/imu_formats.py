"""Readers of other tools' IMU, GNSS, trajectory and LDV text files (to the spec's frames).

Everything returned is in the project's conventions (``docs/formats.md``): body frame
b = Right-Forward-Up (RFU), navigation frame n = East-North-Up (ENU), IMU samples as
increments ``dtheta`` (rad) and ``dvel`` (m/s) over the interval ending at ``t`` (s),
attitude as pitch, roll, heading (deg; heading clockwise from north).

Formats
-------
PSINS ``.imu`` (Yan Gongmin's PSINS toolbox, e.g. ``data/lasergyro.imu``)
    ``%`` header lines; then three lines: first attitude and velocity ``[pitch, roll,
    yaw (deg), VE, VN, VU (m/s)]`` (PSINS yaw is counter-clockwise from north, so the
    spec's heading is ``-yaw`` mod 360; PSINS's Euler order ``C_b^n = R_z(yaw) R_x(pitch)
    R_y(roll)`` is the spec's with ``heading = -yaw``), position and timing ``[lat, lon
    (deg), h (m), t0 (s), interval (ms), g (m/s^2)]``, scale factors ``[gyro x y z in
    arcsec per count, accelerometer x y z in ug*s per count]`` (1 ug = 1e-6 of the
    header's g); then one line per sample of six integer increments, gyro x y z and
    accelerometer x y z, body x right, y forward, z up (RFU, the spec's frame).  Sample
    ``k`` (1-based) ends at ``t0 + k * interval``.
KF-GINS / awesome-gins-datasets (i2Nav-WHU, KF-GINS ``README.md`` sec. 2.2)
    IMU text: ``t`` (GNSS seconds of week), angle increments x y z (rad), velocity
    increments x y z (m/s), an optional 8th column (odometer speed, ignored); body frame
    Forward-Right-Down.  GNSS position: ``t, lat, lon (deg), h (m), std north, east, down
    (m)`` (7 columns; 13 with velocity, the std then in columns 8-10).  Navigation
    result / reference ``.nav``: ``week, t, lat, lon (deg), h (m), v north, east, down
    (m/s), roll, pitch, yaw (deg)``, attitude of the FRD body in NED, ZYX order.
Generic text / CSV IMU log (:func:`read_csv_imu`)
    Comma, semicolon, tab or whitespace separated; ``#`` / ``%`` comment lines; an
    optional header row of column names.  A column map names, in file order, ``t`` and
    the six sensor columns ``gx gy gz ax ay az`` (``_`` skips a column), or maps those
    names to header names (``t=time,gx=wx,...``).  The units say whether the columns are
    increments or rates: gyro ``rad`` or ``deg`` (increments) or ``rad/s``, ``deg/s``,
    ``deg/h`` (rates); accelerometer ``m/s`` (increments) or ``m/s^2``, ``g`` (rates).
    Rates are turned into increments over the interval ending at each time stamp
    (``rate_k * (t_k - t_{k-1})``, the first interval taken as the second).  The body
    frame is named by three letters, the directions of the sensor x, y and z axes: ``RFU``
    (the spec), ``FRD`` (NED-convention IMUs), ``FLU`` (ENU/ROS convention), or any other
    right-handed choice of R/L, F/B, U/D.
LDV track CSV (:func:`read_ldv_csv`)
    Columns ``t`` (s), ``velocity`` (m/s, forward positive), optional ``valid`` (0/1,
    true/false; default all valid) and ``sigma`` (m/s); a header row with those names (or
    ``velocity_mps``, ``velocity_sigma_mps``, ``time``) may give any order, else that order.
    A non-finite velocity (``nan``, as many tools write for a dropout) marks the frame
    invalid.
Generic GNSS CSV (:func:`read_gnss_text`)
    ``t, lat, lon (deg), h (m)`` and optionally one 1-sigma (m) or three (north, east,
    down); the KF-GINS layout is the same.

Every malformed file raises :class:`ldvsig.errors.InputError` naming the file, the line
(1-based) and column, and the bad value.
"""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from pathlib import Path

import numpy as np

from ldvsig.errors import InputError

from . import rotations as rot

__all__ = ["ImuLog", "GnssLog", "TrajectoryLog", "read_psins_imu", "read_kfgins_imu",
           "read_kfgins_nav", "read_gnss_text", "read_csv_imu", "read_ldv_csv",
           "axes_matrix", "GYRO_UNITS", "ACCEL_UNITS", "psins_yaw_to_heading_deg",
           "write_kfgins_imu", "write_psins_imu", "mat_to_zyx"]

ARCSEC = math.pi / 180.0 / 3600.0
G0 = 9.80665
#: gyro units -> (factor to rad or rad/s, is_rate)
GYRO_UNITS = {"rad": (1.0, False), "deg": (math.pi / 180.0, False),
              "rad/s": (1.0, True), "deg/s": (math.pi / 180.0, True),
              "deg/h": (math.pi / 180.0 / 3600.0, True)}
#: accelerometer units -> (factor to m/s or m/s^2, is_rate)
ACCEL_UNITS = {"m/s": (1.0, False), "m/s^2": (1.0, True), "m/s2": (1.0, True),
               "g": (G0, True)}
_AXIS = {"R": (0, 1), "L": (0, -1), "F": (1, 1), "B": (1, -1), "U": (2, 1), "D": (2, -1)}
# FRD body in NED <-> RFU body in ENU: both swaps are the same matrix
_SWAP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


@dataclasses.dataclass(frozen=True, eq=False)
class ImuLog:
    """IMU samples in the spec's frame.

    Attributes
    ----------
    t : ndarray (n,)
        End time of each interval, s.
    dtheta, dvel : ndarray (n, 3)
        Angle (rad) and velocity (m/s) increments, body RFU.
    path, fmt : str
        Source file and format name.
    init : dict
        What the file says of the start: any of ``lat_deg``, ``lon_deg``, ``height_m``,
        ``att_deg`` (pitch, roll, heading), ``vel_enu`` (m/s).
    attrs : dict
        Further facts worth keeping (scale factors, header lines, g).
    """

    t: np.ndarray
    dtheta: np.ndarray
    dvel: np.ndarray
    path: str = ""
    fmt: str = ""
    init: dict = dataclasses.field(default_factory=dict)
    attrs: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True, eq=False)
class GnssLog:
    """GNSS positions: ``t`` (s), ``lla`` (k, 3) deg, deg, m; ``sigma_m`` (k,) or None
    (horizontal 1-sigma per axis, m)."""

    t: np.ndarray
    lla: np.ndarray
    sigma_m: np.ndarray | None
    path: str = ""


@dataclasses.dataclass(frozen=True, eq=False)
class TrajectoryLog:
    """A reference trajectory in the spec's terms: ``t`` (s), ``lla`` (deg, deg, m),
    ``vel_enu`` (m/s), ``att_deg`` (pitch, roll, heading, deg)."""

    t: np.ndarray
    lla: np.ndarray
    vel_enu: np.ndarray
    att_deg: np.ndarray
    path: str = ""


def psins_yaw_to_heading_deg(yaw_deg):
    """Spec heading (clockwise from north, [0, 360)) from PSINS yaw (counter-clockwise)."""
    return np.mod(-np.asarray(yaw_deg, dtype=float), 360.0)


# ------------------------------------------------------------------------------------------
# text parsing
# ------------------------------------------------------------------------------------------
_SPLIT = re.compile(r"[,;\t ]+")


def _open_lines(path):
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError("no such file", path=path) from None
    except IsADirectoryError:
        raise InputError("is a folder, not a file", path=path) from None
    except OSError as e:
        raise InputError(f"cannot read ({e.strerror})", path=path) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[:e.start].count(b"\n") + 1
        raise InputError("not a text file (undecodable bytes)", path=path,
                         field=f"line {line}") from None
    if "\x00" in text:
        raise InputError("not a text file (NUL bytes)", path=path)
    return text.splitlines()


def _is_comment(s):
    return not s or s[0] in "#%"


def _fields(s):
    return [x for x in _SPLIT.split(s.strip()) if x != ""]


def _numbers(path, lineno, fields, *, names=None, ncols=None, integers=False):
    if ncols is not None and len(fields) < ncols:
        raise InputError(f"expected {ncols} columns, found {len(fields)}", path=path,
                         field=f"line {lineno}", value=" ".join(fields))
    out = []
    for j, x in enumerate(fields if ncols is None else fields[:ncols]):
        try:
            v = int(x) if integers else float(x)
        except ValueError:
            col = names[j] if names and j < len(names) else f"column {j + 1}"
            raise InputError("not a number", path=path, field=f"line {lineno}, {col}",
                             value=x) from None
        if not math.isfinite(v):
            col = names[j] if names and j < len(names) else f"column {j + 1}"
            raise InputError("not a finite number", path=path,
                             field=f"line {lineno}, {col}", value=x)
        out.append(v)
    return out


def _table(path, lines, ncols, *, names=None, start=0, min_rows=2, integers=False,
           max_cols=None):
    """Parse the non-comment lines from ``start`` into an (m, ncols) array (fast path via
    numpy, exact error location on failure)."""
    fast = _table_fast(lines, ncols, start=start, integers=integers, max_cols=max_cols)
    if fast is not None and len(fast[0]) >= min_rows:
        return fast
    rows, nums = [], []
    for i in range(start, len(lines)):
        s = lines[i].strip()
        if _is_comment(s):
            continue
        f = _fields(s)
        if max_cols is not None and len(f) > max_cols:
            raise InputError(f"expected at most {max_cols} columns, found {len(f)}",
                             path=path, field=f"line {i + 1}", value=s[:60])
        nums.append(_numbers(path, i + 1, f, names=names, ncols=ncols, integers=integers))
        rows.append(i + 1)
    if len(nums) < min_rows:
        raise InputError(f"too few data lines (need at least {min_rows})", path=path,
                         value=len(nums))
    return np.array(nums, dtype=np.int64 if integers else float), np.array(rows)


def _table_fast(lines, ncols, *, start, integers, max_cols):
    """All data lines at once through ``np.loadtxt`` (uniform column count, finite
    numbers); None when anything is irregular (the caller then parses line by line and
    names the bad line)."""
    import io

    rows = [i + 1 for i in range(start, len(lines)) if not _is_comment(lines[i].strip())]
    if not rows:
        return None
    text = "\n".join(lines[r - 1] for r in rows)
    text = _SPLIT.sub(" ", text)
    if not text.strip():  # only blank lines: loadtxt would warn; the slow path says why
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # (no data: handled below)
            arr = np.loadtxt(io.StringIO(text), dtype=np.int64 if integers else float,
                             ndmin=2)
    except ValueError:
        return None
    if arr.size == 0:
        return None
    if arr.shape[1] < ncols or (max_cols is not None and arr.shape[1] > max_cols):
        return None
    if not integers and not np.all(np.isfinite(arr[:, :ncols])):
        return None
    return np.ascontiguousarray(arr[:, :ncols]), np.array(rows)


def _check_times(path, t, rows, field="time"):
    d = np.diff(t)
    bad = np.flatnonzero(~(d > 0))
    if len(bad):
        k = bad[0] + 1
        raise InputError("time stamps must increase", path=path,
                         field=f"line {rows[k]}, {field}", value=float(t[k]))


# ------------------------------------------------------------------------------------------
# PSINS
# ------------------------------------------------------------------------------------------
def read_psins_imu(path):
    """Read a PSINS ``.imu`` text file (module docstring).

    Returns
    -------
    ImuLog
        ``init`` holds ``lat_deg, lon_deg, height_m``, ``att_deg`` (pitch, roll, spec
        heading) and ``vel_enu`` from the header lines; ``attrs`` the PSINS yaw, the
        scale factors, g and the ``%`` header text.
    """
    lines = _open_lines(path)
    header = [ln for ln in lines if ln.startswith("%")]
    data_idx = [i for i, ln in enumerate(lines) if not _is_comment(ln.strip())]
    if len(data_idx) < 5:
        raise InputError("not a PSINS .imu file: needs 3 header lines (attitude, position, "
                         "scale factors) and samples", path=path, value=len(data_idx))
    names = (["pitch0", "roll0", "yaw0", "VE0", "VN0", "VU0"],
             ["lat0", "lon0", "height0", "t0", "interval_ms", "g"],
             ["gyro_scale_x", "gyro_scale_y", "gyro_scale_z", "acc_scale_x", "acc_scale_y",
              "acc_scale_z"])
    head = []
    for k in range(3):
        i = data_idx[k]
        head.append(_numbers(path, i + 1, _fields(lines[i]), names=names[k], ncols=6))
    att, pos, sf = (np.array(h, float) for h in head)
    lat, lon, hgt, t0, ts_ms, g = pos
    if not -90.0 <= lat <= 90.0:
        raise InputError("latitude out of range", path=path,
                         field=f"line {data_idx[1] + 1}, lat0", value=lat)
    if not ts_ms > 0:
        raise InputError("sampling interval must be > 0 ms", path=path,
                         field=f"line {data_idx[1] + 1}, interval_ms", value=ts_ms)
    if not 9.0 < g < 10.5:
        raise InputError("gravity must be in m/s^2 (9 to 10.5)", path=path,
                         field=f"line {data_idx[1] + 1}, g", value=g)
    if not np.all(sf > 0):
        j = int(np.flatnonzero(~(sf > 0))[0])
        raise InputError("scale factor must be > 0", path=path,
                         field=f"line {data_idx[2] + 1}, {names[2][j]}", value=sf[j])
    cols = ["gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z"]
    counts, _ = _table(path, lines, 6, names=cols, start=data_idx[3], integers=True,
                       max_cols=6)
    ts = ts_ms * 1e-3
    n = counts.shape[0]
    t = t0 + ts * np.arange(1, n + 1)
    dtheta = counts[:, :3] * (sf[:3] * ARCSEC)
    dvel = counts[:, 3:] * (sf[3:] * 1e-6 * g)
    heading = float(psins_yaw_to_heading_deg(att[2]))
    init = {"lat_deg": float(lat), "lon_deg": float(lon), "height_m": float(hgt),
            "att_deg": [float(att[0]), float(att[1]), heading],
            "vel_enu": [float(v) for v in att[3:6]]}
    attrs = {"psins_yaw0_deg": float(att[2]), "psins_g_mps2": float(g),
             "gyro_scale_arcsec": sf[:3].tolist(), "accel_scale_ug_s": sf[3:].tolist(),
             "interval_s": ts, "header": "\n".join(header)}
    return ImuLog(t, dtheta, dvel, path=str(path), fmt="psins", init=init, attrs=attrs)


# ------------------------------------------------------------------------------------------
# KF-GINS
# ------------------------------------------------------------------------------------------
def axes_matrix(frame, *, field="--imu-frame"):
    """Matrix taking sensor-axis vectors of a ``frame`` like "FRD" to body RFU.

    ``frame`` names the directions of the sensor x, y, z axes with R/L, F/B, U/D; the
    result must be a right-handed permutation with signs.
    """
    s = str(frame).upper()
    if len(s) != 3 or any(c not in _AXIS for c in s):
        raise InputError("body frame must be three letters of R/L, F/B, U/D (e.g. RFU, FRD, "
                         "FLU)", field=field, value=frame)
    m = np.zeros((3, 3))
    for j, c in enumerate(s):
        i, sign = _AXIS[c]
        if np.any(m[i]):
            raise InputError("body frame names one direction twice", field=field, value=frame)
        m[i, j] = sign
    if np.linalg.det(m) < 0:
        raise InputError("body frame is left-handed", field=field, value=frame)
    return m


def read_kfgins_imu(path):
    """Read a KF-GINS / awesome-gins-datasets IMU text file (7 or 8 columns, FRD)."""
    lines = _open_lines(path)
    cols = ["time", "dtheta_x", "dtheta_y", "dtheta_z", "dvel_x", "dvel_y", "dvel_z"]
    arr, rows = _table(path, lines, 7, names=cols, max_cols=8)
    t = arr[:, 0]
    _check_times(path, t, rows)
    m = axes_matrix("FRD")
    dth = arr[:, 1:4] @ m.T
    dv = arr[:, 4:7] @ m.T
    _check_increment_sizes(path, rows, dth, dv, t)
    return ImuLog(t, dth, dv, path=str(path), fmt="kf-gins",
                  attrs={"source_frame": "FRD", "time_base": "GNSS seconds of week"})


def _check_increment_sizes(path, rows, dth, dv, t):
    """Catch rates given as increments: |dvel| per sample must be a plausible g * dt."""
    dt = np.median(np.diff(t))
    f = np.median(np.linalg.norm(dv, axis=1)) / dt
    if not 2.0 < f < 50.0:
        raise InputError("velocity increments imply a specific force of "
                         f"{f:.3g} m/s^2 (expected about 9.8: wrong units or rates?)",
                         path=path, field=f"lines {rows[0]}-{rows[-1]}, dvel")


def read_kfgins_nav(path):
    """Read a KF-GINS navigation result or reference ``.nav`` (11 columns) as a
    :class:`TrajectoryLog` in ENU / RFU terms (attitude via the DCM)."""
    lines = _open_lines(path)
    cols = ["week", "time", "lat", "lon", "height", "vel_n", "vel_e", "vel_d", "roll",
            "pitch", "yaw"]
    arr, rows = _table(path, lines, 11, names=cols, max_cols=11)
    t = arr[:, 1]
    _check_times(path, t, rows)
    for j, lim in ((2, 90.0), (3, 360.0)):
        bad = np.flatnonzero(np.abs(arr[:, j]) > lim)
        if len(bad):
            raise InputError(f"{cols[j]} out of range", path=path,
                             field=f"line {rows[bad[0]]}, {cols[j]}", value=arr[bad[0], j])
    vel_enu = np.column_stack([arr[:, 6], arr[:, 5], -arr[:, 7]])
    r, p, y = (np.radians(arr[:, k]) for k in (8, 9, 10))
    c_ned_frd = _zyx_to_mat(r, p, y)
    c_enu_rfu = _SWAP @ c_ned_frd @ _SWAP
    att = np.degrees(np.array([rot.mat_nb_to_euler(c) for c in c_enu_rfu]))
    att[:, 2] = np.mod(att[:, 2], 360.0)
    return TrajectoryLog(t, arr[:, 2:5].copy(), vel_enu, att, path=str(path))


def _zyx_to_mat(roll, pitch, yaw):
    """C_b^n of the aerospace ZYX Euler angles (NED, FRD), stacked (n, 3, 3)."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    return np.stack([
        np.stack([cp * cy, -cr * sy + sr * sp * cy, sr * sy + cr * sp * cy], -1),
        np.stack([cp * sy, cr * cy + sr * sp * sy, -sr * cy + cr * sp * sy], -1),
        np.stack([-sp, sr * cp, cr * cp], -1)], -2)


def mat_to_zyx(c_ned_frd):
    """Inverse of :func:`_zyx_to_mat`: roll, pitch, yaw (rad) of (n, 3, 3) C_b^n."""
    c = np.asarray(c_ned_frd)
    roll = np.arctan2(c[..., 2, 1], c[..., 2, 2])
    pitch = -np.arcsin(np.clip(c[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(c[..., 1, 0], c[..., 0, 0])
    return roll, pitch, yaw


def read_gnss_text(path):
    """Read GNSS positions: KF-GINS ``GNSS-RTK.txt`` (7 or 13 columns) or a CSV ``t, lat,
    lon, h[, sigma]`` (module docstring).  ``sigma_m`` is the horizontal per-axis 1-sigma
    (RMS of north and east where both are given)."""
    lines = _open_lines(path)
    start, names = _skip_header(lines)
    arr, rows = _table(path, lines, 4, names=names or ["time", "lat", "lon", "height"],
                       start=start, min_rows=1, max_cols=13)
    ncol = min(len(_fields(lines[r - 1])) for r in rows)
    t = arr[:, 0]
    _check_times(path, t, rows)
    for j, lim, nm in ((1, 90.0, "lat"), (2, 360.0, "lon")):
        bad = np.flatnonzero(np.abs(arr[:, j]) > lim)
        if len(bad):
            raise InputError(f"{nm} out of range (deg)", path=path,
                             field=f"line {rows[bad[0]]}, {nm}", value=arr[bad[0], j])
    sigma = None
    if ncol >= 5:
        full = [_numbers(path, r, _fields(lines[r - 1])) for r in rows]
        if ncol == 5:
            sigma = np.array([x[4] for x in full])
        else:
            k = 7 if ncol >= 13 else 4
            sn = np.array([x[k] for x in full])
            se = np.array([x[k + 1] for x in full])
            sigma = np.sqrt(0.5 * (sn**2 + se**2))
        bad = np.flatnonzero(~(sigma > 0))
        if len(bad):
            raise InputError("position sigma must be > 0 m", path=path,
                             field=f"line {rows[bad[0]]}, sigma", value=float(sigma[bad[0]]))
    return GnssLog(t, arr[:, 1:4].copy(), sigma, path=str(path))


def _skip_header(lines):
    """Index of the first data line and the header's names (None) if the first
    non-comment line is not numeric."""
    for i, ln in enumerate(lines):
        s = ln.strip()
        if _is_comment(s):
            continue
        f = _fields(s)
        try:
            [float(x) for x in f]
            return i, None
        except ValueError:
            return i + 1, [x.strip().strip('"').lower() for x in f]
    return len(lines), None


# ------------------------------------------------------------------------------------------
# generic CSV IMU
# ------------------------------------------------------------------------------------------
_IMU_NAMES = ("t", "gx", "gy", "gz", "ax", "ay", "az")
_HEADER_GUESS = {
    "t": ("t", "time", "time_s", "timestamp", "t_s", "sow", "gps_time", "time_ms", "t_ms",
          "time_us", "timestamp_s", "seconds"),
    "gx": ("gx", "wx", "gyro_x", "gyrx", "omega_x", "dtheta_x", "dthx", "rate_x"),
    "gy": ("gy", "wy", "gyro_y", "gyry", "omega_y", "dtheta_y", "dthy", "rate_y"),
    "gz": ("gz", "wz", "gyro_z", "gyrz", "omega_z", "dtheta_z", "dthz", "rate_z"),
    "ax": ("ax", "fx", "acc_x", "accel_x", "accx", "dvel_x", "dvx"),
    "ay": ("ay", "fy", "acc_y", "accel_y", "accy", "dvel_y", "dvy"),
    "az": ("az", "fz", "acc_z", "accel_z", "accz", "dvel_z", "dvz"),
}


def parse_column_map(spec, header=None, *, field="--imu-columns", names=_IMU_NAMES):
    """Column indices of ``names`` from a column map (module docstring).

    ``spec`` None: the header's names are matched against common spellings, or (no
    header) the file order ``t gx gy gz ax ay az`` is assumed.
    """
    if spec is None:
        if header is None:
            return {n: i for i, n in enumerate(names)}
        out = {}
        guesses = _HEADER_GUESS if names is _IMU_NAMES else {n: (n,) for n in names}
        for n in names:
            for i, h in enumerate(header):
                base = re.sub(r"[\s\[\(].*$", "", h)
                if base in guesses.get(n, (n,)):
                    out[n] = i
                    break
            else:
                raise InputError(f"cannot find column {n!r} in the header (give a column "
                                 "map)", field=field, value=",".join(header))
        return out
    items = [s.strip() for s in str(spec).split(",")]
    out = {}
    if all("=" in s for s in items):
        for s in items:
            k, v = (x.strip() for x in s.split("=", 1))
            if k not in names:
                raise InputError(f"unknown column name (expected {', '.join(names)})",
                                 field=field, value=k)
            if v.isdigit():
                out[k] = int(v)
            elif header is not None and v.lower() in header:
                out[k] = header.index(v.lower())
            else:
                raise InputError("column not in the header (and not an index)", field=field,
                                 value=v)
    else:
        for i, s in enumerate(items):
            if s in ("_", "-", ""):
                continue
            if s not in names:
                raise InputError(f"unknown column name (expected {', '.join(names)} or _)",
                                 field=field, value=s)
            if s in out:
                raise InputError("column named twice", field=field, value=s)
            out[s] = i
    missing = [n for n in names if n not in out]
    if missing:
        raise InputError(f"column map lacks {', '.join(missing)}", field=field, value=spec)
    return out


def read_csv_imu(path, *, columns=None, gyro_unit="rad/s", accel_unit="m/s^2", frame="RFU",
                 time_scale=1.0):
    """Read a generic text / CSV IMU log (module docstring).

    Parameters
    ----------
    path : str or os.PathLike
    columns : str, optional
        Column map, e.g. ``"t,gx,gy,gz,ax,ay,az"``, ``"t,_,gx,gy,gz,ax,ay,az"`` or
        ``"t=time,gx=wx,gy=wy,gz=wz,ax=fx,ay=fy,az=fz"``.
    gyro_unit : {"rad", "deg", "rad/s", "deg/s", "deg/h"}
    accel_unit : {"m/s", "m/s^2", "g"}
    frame : str
        Sensor axes, e.g. "RFU", "FRD", "FLU".
    time_scale : float
        Seconds per time unit of the file (1e-3 for ms).

    Returns
    -------
    ImuLog
    """
    if gyro_unit not in GYRO_UNITS:
        raise InputError(f"gyro unit must be one of {', '.join(GYRO_UNITS)}",
                         field="--gyro-unit", value=gyro_unit)
    if accel_unit not in ACCEL_UNITS:
        raise InputError(f"accelerometer unit must be one of {', '.join(ACCEL_UNITS)}",
                         field="--accel-unit", value=accel_unit)
    m = axes_matrix(frame)
    lines = _open_lines(path)
    start, header = _skip_header(lines)
    cmap = parse_column_map(columns, header)
    need = max(cmap.values()) + 1
    hdr_names = header if header else None
    arr, rows = _table(path, lines, need, names=hdr_names, start=start)
    t = arr[:, cmap["t"]] * time_scale
    _check_times(path, t, rows, field=hdr_names[cmap["t"]] if hdr_names else "t")
    g = arr[:, [cmap["gx"], cmap["gy"], cmap["gz"]]]
    a = arr[:, [cmap["ax"], cmap["ay"], cmap["az"]]]
    gk, g_rate = GYRO_UNITS[gyro_unit]
    ak, a_rate = ACCEL_UNITS[accel_unit]
    dt = np.diff(t)
    dt = np.concatenate([[dt[0]], dt])
    dth = g * gk * (dt[:, None] if g_rate else 1.0)
    dv = a * ak * (dt[:, None] if a_rate else 1.0)
    dth = dth @ m.T
    dv = dv @ m.T
    _check_increment_sizes(path, rows, dth, dv, t)
    return ImuLog(t, dth, dv, path=str(path), fmt="csv",
                  attrs={"source_frame": str(frame).upper(), "gyro_unit": gyro_unit,
                         "accel_unit": accel_unit})


# ------------------------------------------------------------------------------------------
# LDV track CSV
# ------------------------------------------------------------------------------------------
_LDV_GUESS = {"t": ("t", "time", "time_s", "t_s"),
              "velocity": ("velocity", "velocity_mps", "v", "speed", "speed_mps", "v_mps"),
              "valid": ("valid", "ok", "flag"),
              "sigma": ("sigma", "velocity_sigma_mps", "sigma_mps", "std")}
_TRUE = {"1", "true", "t", "yes", "y"}
_FALSE = {"0", "false", "f", "no", "n"}


def read_ldv_csv(path, *, time_scale=1.0):
    """Read an LDV velocity track from CSV (module docstring).

    Returns
    -------
    dict
        ``t`` (s), ``velocity_mps``, ``valid`` (bool), ``velocity_sigma_mps`` (NaN where
        not given).
    """
    lines = _open_lines(path)
    start, header = _skip_header(lines)
    if header is not None:
        idx = {}
        for k, opts in _LDV_GUESS.items():
            for i, h in enumerate(header):
                if re.sub(r"[\s\[\(].*$", "", h) in opts:
                    idx[k] = i
                    break
        for k in ("t", "velocity"):
            if k not in idx:
                raise InputError(f"LDV CSV header lacks a {k!r} column", path=path,
                                 field="header", value=",".join(header))
    else:
        idx = None
    t, v, ok, sg, rows = [], [], [], [], []
    for i in range(start, len(lines)):
        s = lines[i].strip()
        if _is_comment(s):
            continue
        f = _fields(s)
        if idx is None:
            if not 2 <= len(f) <= 4:
                raise InputError("expected 2 to 4 columns (t, velocity, valid, sigma)",
                                 path=path, field=f"line {i + 1}", value=s[:60])
            cur = {k: j for j, k in enumerate(("t", "velocity", "valid", "sigma")[:len(f)])}
        else:
            cur = idx
            if len(f) <= max(cur.values()):
                raise InputError(f"expected {max(cur.values()) + 1} columns, found {len(f)}",
                                 path=path, field=f"line {i + 1}", value=s[:60])
        tv = _numbers(path, i + 1, [f[cur["t"]]], names=["t"])
        try:
            vel = float(f[cur["velocity"]])
        except ValueError:
            raise InputError("not a number", path=path, field=f"line {i + 1}, velocity",
                             value=f[cur["velocity"]]) from None
        t.append(tv[0] * time_scale)
        v.append(vel)
        if "valid" in cur:
            x = f[cur["valid"]].lower()
            if x not in _TRUE and x not in _FALSE:
                raise InputError("valid must be 0/1 or true/false", path=path,
                                 field=f"line {i + 1}, valid", value=f[cur["valid"]])
            ok.append(x in _TRUE and math.isfinite(vel))
        else:
            ok.append(math.isfinite(vel))
        if "sigma" in cur and not ok[-1]:
            sg.append(float("nan"))
        elif "sigma" in cur:
            sv = _numbers(path, i + 1, [f[cur["sigma"]]], names=["sigma"])[0]
            if not sv > 0:
                raise InputError("sigma must be > 0 m/s", path=path,
                                 field=f"line {i + 1}, sigma", value=sv)
            sg.append(sv)
        else:
            sg.append(float("nan"))
        rows.append(i + 1)
    if len(t) < 2:
        raise InputError("too few data lines in the LDV track (need at least 2)", path=path,
                         value=len(t))
    t = np.array(t)
    _check_times(path, t, np.array(rows), field="t")
    return {"t": t, "velocity_mps": np.array(v), "valid": np.array(ok, bool),
            "velocity_sigma_mps": np.array(sg)}


# ------------------------------------------------------------------------------------------
# writers (round trips, and data for the other tools)
# ------------------------------------------------------------------------------------------
def write_kfgins_imu(path, t, dtheta, dvel):
    """Write increments (body RFU) as a KF-GINS IMU text file (FRD, 7 columns)."""
    from ldvsig.atomic import atomic_path

    m = axes_matrix("FRD")                      # FRD -> RFU; its transpose RFU -> FRD
    rows = np.column_stack([np.asarray(t, float), np.asarray(dtheta, float) @ m,
                            np.asarray(dvel, float) @ m])
    with atomic_path(path) as tmp:
        np.savetxt(tmp, rows, fmt=["%.6f"] + ["%.12e"] * 6, delimiter=" ")
    return Path(path)


def write_psins_imu(path, t, dtheta, dvel, *, lat_deg, lon_deg, height_m, att_deg=(0, 0, 0),
                    vel_enu=(0, 0, 0), gyro_scale_arcsec=0.1, accel_scale_ug_s=125.0,
                    g=9.780327):
    """Write increments (body RFU) as a PSINS ``.imu`` file: integer counts, the rounding
    residue carried to the next sample (so sums of increments stay exact to one count).

    ``att_deg`` is (pitch, roll, heading) in the spec's convention; the file gets PSINS
    yaw = -heading (wrapped to (-180, 180]).  ``t`` must be evenly spaced.
    """
    from ldvsig.atomic import atomic_path

    t = np.asarray(t, float)
    ts = float(np.median(np.diff(t)))
    if np.max(np.abs(np.diff(t) - ts)) > 1e-6 * ts:
        raise InputError("PSINS files need evenly spaced samples", field="t")
    scale = np.concatenate([np.full(3, gyro_scale_arcsec * ARCSEC),
                            np.full(3, accel_scale_ug_s * 1e-6 * g)])
    x = np.column_stack([np.asarray(dtheta, float), np.asarray(dvel, float)]) / scale
    cum = np.rint(np.cumsum(x, axis=0)).astype(np.int64)
    counts = np.diff(np.vstack([np.zeros((1, 6), np.int64), cum]), axis=0)
    yaw = -float(att_deg[2])
    yaw = (yaw + 180.0) % 360.0 - 180.0
    t0 = t[0] - ts
    head = ["% PSINS-format SIMU log file, written by ldv-workbench (nav.imu_formats).",
            "% 1st line: pitch0, roll0, yaw0 (deg, yaw counter-clockwise), VE0, VN0, VU0",
            "% 2nd line: lat0, lon0 (deg), height0 (m), t0 (s), interval (ms), g (m/s^2)",
            "% 3rd line: gyro scale x y z (arcsec), acc scale x y z (ug*s); X-Right,Y-Forward,"
            "Z-Up", ""]
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write("\n".join(head) + "\n")
            f.write(f"{att_deg[0]:.6f} {att_deg[1]:.6f} {yaw:.6f} {vel_enu[0]:.6f} "
                    f"{vel_enu[1]:.6f} {vel_enu[2]:.6f}\n")
            f.write(f"{lat_deg:.8f} {lon_deg:.8f} {height_m:.3f} {t0:.8f} {ts * 1e3:.8f} "
                    f"{g:.6f}\n")
            f.write(" ".join(f"{v:.6f}" for v in (gyro_scale_arcsec,) * 3) + " "
                    + " ".join(f"{v:.3f}" for v in (accel_scale_ug_s,) * 3) + "\n")
            np.savetxt(f, counts, fmt="%d")
    return Path(path)
