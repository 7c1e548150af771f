"""Navigation results out: CSV, KML, GeoJSON and the KF-GINS navigation text.

Formats
-------
csv
    Header ``t_s,lat_deg,lon_deg,height_m,vel_e_mps,vel_n_mps,vel_u_mps,pitch_deg,roll_deg,
    heading_deg`` (the spec's conventions: ENU velocity, heading clockwise from north),
    then one row per epoch.
kml
    A ``LineString`` of the trajectory (simplekml, clamped to the ground) with start and
    end placemarks; the /nav attributes ``mode`` and the time span in the description.
geojson
    RFC 7946 ``FeatureCollection``: one ``LineString`` feature (``[lon, lat, h]``
    coordinates) whose properties hold ``mode``, ``t_start_s``, ``t_end_s`` and the
    per-vertex times ``coord_times_s``.
kf-gins
    The KF-GINS navigation-result layout (i2Nav-WHU/KF-GINS ``README.md`` sec. 2.2), so a
    result compares line by line with that tool's ``KF_GINS_Navresult.nav``: GNSS week,
    seconds (the drive's time base), latitude, longitude (deg), height (m), velocity
    north, east, down (m/s), roll, pitch, yaw (deg), the attitude of the Forward-Right-Down
    body in North-East-Down by the ZYX Euler sequence (yaw in (-180, 180]).

Output rate (``output_rate_hz``)
--------------------------------
``None``: the stored /nav rows (the filter's epochs, 1 Hz by default).

``"imu"``: the navigation solution at every IMU epoch of the drive in the /nav span
(:func:`full_rate_nav`).  Between two stored rows the strapdown equations are integrated
again from the drive's IMU increments, starting from the earlier row's corrected state
(position, velocity, attitude) with that row's bias estimates removed from the
increments, exactly as the navigator propagates its nominal state between its epochs;
at the stored epochs the stored rows are written.  The drive is the one the /nav group
names in its ``drive_file`` attribute (written by ``ldv navigate``; also looked for
beside the /nav file), or one given explicitly.

A number of Hz: rows on a regular grid of ``1 / output_rate_hz`` from the first epoch,
interpolated linearly in time (heading and yaw unwrapped first) from the full-rate
solution when the drive is at hand, else from the stored rows (which does not
re-integrate the IMU: only the rows' own accuracy at their epochs).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from ldvsig.atomic import atomic_path
from ldvsig.errors import InputError

from . import rotations as rot
from .imu_formats import _SWAP, mat_to_zyx
from .result import load_nav

__all__ = ["export_nav", "resample_nav", "full_rate_nav", "find_drive", "FORMATS",
           "kfgins_rows"]

FORMATS = ("csv", "kml", "geojson", "kf-gins")


def resample_nav(t, lla, vel, att, rate_hz):
    """Interpolate the trajectory onto a regular grid (module docstring).

    Returns
    -------
    t, lla, vel, att : ndarray
    """
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise InputError("output rate must be > 0 Hz", field="--output-rate", value=rate_hz)
    n = int(math.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1
    tq = t[0] + np.arange(n) / rate_hz
    unwrapped = att.copy()
    unwrapped[:, 2] = np.degrees(np.unwrap(np.radians(att[:, 2])))

    def lin(y):
        return np.column_stack([np.interp(tq, t, y[:, k]) for k in range(y.shape[1])])

    a = lin(unwrapped)
    a[:, 2] = np.mod(a[:, 2], 360.0)
    return tq, lin(lla), lin(vel), a


def find_drive(nav_path, res, drive=None):
    """Path of the drive a navigation result came from, or None.

    ``drive`` if given (it must exist), else the ``drive_file`` attribute of the /nav
    group if that file exists, else a file of that name beside ``nav_path``.
    """
    if drive is not None:
        if not Path(drive).is_file():
            raise InputError("drive file not found", path=drive, field="--drive")
        return Path(drive)
    name = res.attrs.get("drive_file")
    if not name:
        return None
    cand = Path(str(name))
    if cand.is_file():
        return cand
    beside = Path(nav_path).resolve().parent / cand.name
    return beside if beside.is_file() else None


def _vertical_mode(attrs):
    v = str(attrs.get("vertical_channel", "free"))
    return v if v in ("hold", "damped") else "free"


def full_rate_nav(res, imu_t, dtheta, dvel, imu_dt, *, vertical="free"):
    """The navigation solution at every IMU epoch between the first and last /nav rows.

    Between stored rows ``k`` and ``k + 1`` the strapdown (:func:`nav.strapdown.integrate`,
    two-sample coning and sculling from the sample before row ``k``) is run from row
    ``k``'s position, velocity and attitude over the IMU samples ending in
    ``(t_k, t_k+1)``, with row ``k``'s bias estimates removed; a sample that starts
    before ``t_k`` enters by the part of it after ``t_k`` (scaled increments).  At the
    stored epochs the rows themselves are returned (the filter's corrected state).

    Parameters
    ----------
    res : nav.result.NavResult
    imu_t, dtheta, dvel, imu_dt : ndarray
        The drive's IMU: sample end times (s), increments (n, 3) (rad, m/s), intervals (s).
    vertical : {"free", "hold", "damped"}
        Strapdown vertical channel (the navigator's, from the /nav attributes).

    Returns
    -------
    t, lla, vel, att : ndarray
        Times (s), lat/lon (deg) and height (m), ENU velocity (m/s), pitch, roll,
        heading (deg, heading in [0, 360)).
    """
    from .strapdown import NavState, integrate

    t_rows = np.asarray(res.t, float)
    imu_t = np.asarray(imu_t, float)
    tol = 1e-6
    if len(imu_t) == 0 or imu_t[0] - imu_dt[0] > t_rows[0] + tol \
            or imu_t[-1] < t_rows[-1] - tol:
        raise InputError("the drive's IMU does not cover the navigation result's span",
                         field="/imu/t",
                         value=(float(t_rows[0]), float(t_rows[-1]))
                         if len(imu_t) == 0 else
                         ((float(imu_t[0]), float(imu_t[-1])),
                          (float(t_rows[0]), float(t_rows[-1]))))
    lla_r = np.asarray(res.lla_deg, float)
    vel_r = np.asarray(res.vel_enu, float)
    att_r = np.asarray(res.att_deg, float)
    quat_r = rot.mat_to_quat(np.asarray(rot.euler_to_mat_nb(*np.radians(att_r).T)))
    gb = np.asarray(res.gyro_bias_radps, float)
    ab = np.asarray(res.accel_bias_mps2, float)
    h_ref = float(lla_r[0, 2])
    ts, lla, vel, quat = [t_rows[:1]], [lla_r[:1]], [vel_r[:1]], [quat_r[:1]]
    start = np.searchsorted(imu_t, t_rows + tol, side="right")   # first sample after t_k
    stop = np.searchsorted(imu_t, t_rows - tol, side="left")     # first sample at/after
    for k in range(len(t_rows) - 1):
        j0, j1 = start[k], stop[k + 1]                   # samples ending in (t_k, t_k+1)
        if j1 > j0:
            dth = dtheta[j0:j1] - gb[k] * imu_dt[j0:j1, None]
            dv = dvel[j0:j1] - ab[k] * imu_dt[j0:j1, None]
            frac = (imu_t[j0] - t_rows[k]) / imu_dt[j0]
            if frac < 1.0 - 1e-9:                        # sample straddling t_k
                dth = dth.copy()
                dv = dv.copy()
                dth[0] *= frac
                dv[0] *= frac
            prev = j0 - 1
            if prev >= 0 and frac >= 1.0 - 1e-9:
                dth_p = dtheta[prev] - gb[k] * imu_dt[prev]
                dv_p = dvel[prev] - ab[k] * imu_dt[prev]
            else:
                dth_p = np.zeros(3)
                dv_p = np.zeros(3)
            st = NavState(float(t_rows[k]), math.radians(lla_r[k, 0]),
                          math.radians(lla_r[k, 1]), float(lla_r[k, 2]), vel_r[k].copy(),
                          quat_r[k].copy(), dth_p, dv_p, h_ref)
            _, hist = integrate(st, dth, dv, t=imu_t[j0:j1], vertical=vertical)
            keep = hist.t < t_rows[k + 1] - tol
            ts.append(hist.t[keep])
            lla.append(hist.lla_deg[keep])
            vel.append(hist.vel_n[keep])
            quat.append(hist.quat_nb[keep])
        ts.append(t_rows[k + 1:k + 2])
        lla.append(lla_r[k + 1:k + 2])
        vel.append(vel_r[k + 1:k + 2])
        quat.append(quat_r[k + 1:k + 2])
    q = np.concatenate(quat)
    att = np.degrees(rot.quat_nb_to_euler(q))
    att[:, 2] = np.mod(att[:, 2], 360.0)
    out_t = np.concatenate(ts)
    # the stored rows exactly as stored (attitude not round-tripped through a quaternion)
    at_rows = np.searchsorted(out_t, t_rows)
    att[at_rows] = att_r
    return out_t, np.concatenate(lla), np.concatenate(vel), att


def kfgins_rows(t, lla, vel_enu, att_deg, *, gps_week=0):
    """Rows (n, 11) of the KF-GINS navigation text from spec-convention arrays."""
    c = rot.euler_to_mat_nb(*np.radians(att_deg).T)
    c = np.asarray(c)
    if c.ndim == 2:
        c = c[None]
    c_ned = _SWAP @ c @ _SWAP
    roll, pitch, yaw = mat_to_zyx(c_ned)
    vel_ned = np.column_stack([vel_enu[:, 1], vel_enu[:, 0], -vel_enu[:, 2]])
    return np.column_stack([np.full(len(t), float(gps_week)), t, lla, vel_ned,
                            np.degrees(roll), np.degrees(pitch), np.degrees(yaw)])


def _write_csv(tmp, t, lla, vel, att):
    head = ("t_s,lat_deg,lon_deg,height_m,vel_e_mps,vel_n_mps,vel_u_mps,pitch_deg,roll_deg,"
            "heading_deg")
    data = np.column_stack([t, lla, vel, att])
    fmt = ["%.6f", "%.9f", "%.9f", "%.4f", "%.5f", "%.5f", "%.5f", "%.6f", "%.6f", "%.6f"]
    np.savetxt(tmp, data, fmt=fmt, delimiter=",", header=head, comments="")


def _write_kfgins(tmp, t, lla, vel, att, gps_week):
    rows = kfgins_rows(t, lla, vel, att, gps_week=gps_week)
    fmt = ["%d", "%.6f", "%.10f", "%.10f", "%.4f", "%.5f", "%.5f", "%.5f", "%.6f", "%.6f",
           "%.6f"]
    np.savetxt(tmp, rows, fmt=fmt, delimiter=" ")


def _write_geojson(tmp, t, lla, mode):
    coords = [[round(float(x[1]), 9), round(float(x[0]), 9), round(float(x[2]), 3)]
              for x in lla]
    feat = {"type": "Feature",
            "geometry": {"type": "LineString", "coordinates": coords},
            "properties": {"mode": mode, "t_start_s": float(t[0]), "t_end_s": float(t[-1]),
                           "coord_times_s": [round(float(v), 6) for v in t]}}
    doc = {"type": "FeatureCollection", "features": [feat]}
    if hasattr(tmp, "write"):
        json.dump(doc, tmp)
        tmp.write("\n")
        return
    with open(tmp, "w") as f:
        json.dump(doc, f)


def _write_kml(tmp, t, lla, mode, name):
    try:
        import simplekml
    except ImportError:
        raise InputError("KML export needs simplekml: pip install 'ldv-workbench[io]'",
                         field="--format", value="kml") from None
    kml = simplekml.Kml(name=name)
    ls = kml.newlinestring(name=f"{name} ({mode})",
                           description=f"mode {mode}, t {t[0]:.3f}..{t[-1]:.3f} s",
                           coords=[(float(x[1]), float(x[0]), float(x[2])) for x in lla])
    ls.altitudemode = simplekml.AltitudeMode.clamptoground
    ls.style.linestyle.width = 3
    ls.style.linestyle.color = simplekml.Color.red
    kml.newpoint(name="start", coords=[(float(lla[0, 1]), float(lla[0, 0]))])
    kml.newpoint(name="end", coords=[(float(lla[-1, 1]), float(lla[-1, 0]))])
    if hasattr(tmp, "write"):
        tmp.write(kml.kml())
    else:
        kml.save(str(tmp))


def export_nav(nav_path, output, *, fmt, output_rate_hz=None, group="nav", gps_week=0,
               drive=None, report=None):
    """Export a navigation result file (module docstring).

    Parameters
    ----------
    nav_path : str or os.PathLike
        HDF5 file with the spec's /nav.
    output : str or os.PathLike or text stream
        File to write (atomically); ``"-"`` is standard output, and an object with a
        ``write`` method is written to as it is.
    fmt : {"csv", "kml", "geojson", "kf-gins"}
    output_rate_hz : float or "imu", optional
        Output rate (module docstring): None, every /nav row; ``"imu"``, every IMU epoch
        of the drive; a number of Hz, a regular grid.
    drive : str or os.PathLike, optional
        The drive file the result came from (default: the one /nav names).
    group : str
        HDF5 group holding the result.
    gps_week : int
        First column of the KF-GINS format.
    report : dict, optional
        Filled with ``source``: where the rows came from (stored rows, the strapdown from
        a drive, or interpolated rows).

    Returns
    -------
    int
        Number of rows (vertices) written.
    """
    if fmt not in FORMATS:
        raise InputError(f"format must be one of {', '.join(FORMATS)}", field="--format",
                         value=fmt)
    stream = sys.stdout if str(output) == "-" else output if hasattr(output, "write") \
        else None
    if stream is None:
        output = Path(output)
        if output.resolve() == Path(nav_path).resolve():
            raise InputError("output would overwrite the navigation file", path=output,
                             field="-o")
    res = load_nav(nav_path, group=group)
    t, lla, vel, att = (np.asarray(a, float) for a in (res.t, res.lla_deg, res.vel_enu,
                                                         res.att_deg))
    full = str(output_rate_hz).lower() == "imu"
    if output_rate_hz is not None and not full:
        output_rate_hz = float(output_rate_hz)
        if not (output_rate_hz > 0 and math.isfinite(output_rate_hz)):
            raise InputError("output rate must be > 0 Hz or imu", field="--output-rate",
                             value=output_rate_hz)
    how = "rows"
    if output_rate_hz is not None:
        dpath = find_drive(nav_path, res, drive)
        if dpath is None and (full or group != "nav"):
            try:                     # e.g. /nav_filtered: the drive is named in /nav
                dpath = find_drive(nav_path, load_nav(nav_path, group="nav"))
            except InputError:
                dpath = None
        if dpath is not None:
            from .drive import load_drive

            d = load_drive(dpath, parts=("imu",))
            t, lla, vel, att = full_rate_nav(res, d.imu_t, d.dtheta, d.dvel, d.imu_dt,
                                             vertical=_vertical_mode(res.attrs))
            how = f"strapdown from {dpath}"
        elif full:
            raise InputError("full-rate output needs the drive's IMU: the navigation result "
                             "names no drive that exists (give --drive DRIVE.h5)",
                             path=nav_path, field=f"/{group}@drive_file",
                             value=res.attrs.get("drive_file"))
        else:
            how = "interpolated rows (no drive found)"
        if not full:
            t, lla, vel, att = resample_nav(t, lla, vel, att, output_rate_hz)
    if report is not None:
        report["source"] = how
    def write(dst):
        if fmt == "csv":
            _write_csv(dst, t, lla, vel, att)
        elif fmt == "kf-gins":
            _write_kfgins(dst, t, lla, vel, att, gps_week)
        elif fmt == "geojson":
            _write_geojson(dst, t, lla, res.mode)
        else:
            _write_kml(dst, t, lla, res.mode, Path(nav_path).stem)

    if stream is not None:
        write(stream)
        stream.flush()
    else:
        with atomic_path(output) as tmp:
            write(tmp)
    return len(t)
