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

Resampling (``output_rate_hz``)
-------------------------------
Rows are interpolated linearly in time from the /nav epochs (heading and yaw unwrapped
first), from the first epoch on a grid of ``1 / output_rate_hz``.  Rates above the /nav
epoch rate interpolate between epochs: they do not re-integrate the IMU.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ldvsig.atomic import atomic_path
from ldvsig.errors import InputError

from . import rotations as rot
from .imu_formats import _SWAP, mat_to_zyx
from .result import load_nav

__all__ = ["export_nav", "resample_nav", "FORMATS", "kfgins_rows"]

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
    with open(tmp, "w") as f:
        json.dump({"type": "FeatureCollection", "features": [feat]}, f)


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
    kml.save(str(tmp))


def export_nav(nav_path, output, *, fmt, output_rate_hz=None, group="nav", gps_week=0):
    """Export a navigation result file (module docstring).

    Parameters
    ----------
    nav_path : str or os.PathLike
        HDF5 file with the spec's /nav.
    output : str or os.PathLike
        File to write (atomically).
    fmt : {"csv", "kml", "geojson", "kf-gins"}
    output_rate_hz : float, optional
        Resample to this rate (None: every /nav row).
    group : str
        HDF5 group holding the result.
    gps_week : int
        First column of the KF-GINS format.

    Returns
    -------
    int
        Number of rows (vertices) written.
    """
    if fmt not in FORMATS:
        raise InputError(f"format must be one of {', '.join(FORMATS)}", field="--format",
                         value=fmt)
    output = Path(output)
    if output.resolve() == Path(nav_path).resolve():
        raise InputError("output would overwrite the navigation file", path=output,
                         field="-o")
    res = load_nav(nav_path, group=group)
    t, lla, vel, att = (np.asarray(a, float) for a in (res.t, res.lla_deg, res.vel_enu,
                                                         res.att_deg))
    if output_rate_hz is not None:
        t, lla, vel, att = resample_nav(t, lla, vel, att, float(output_rate_hz))
    with atomic_path(output) as tmp:
        if fmt == "csv":
            _write_csv(tmp, t, lla, vel, att)
        elif fmt == "kf-gins":
            _write_kfgins(tmp, t, lla, vel, att, gps_week)
        elif fmt == "geojson":
            _write_geojson(tmp, t, lla, res.mode)
        else:
            _write_kml(tmp, t, lla, res.mode, Path(nav_path).stem)
    return len(t)
