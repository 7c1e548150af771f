"""Build a drive file (``docs/formats.md``, "Drive file") from other tools' records.

:func:`import_drive` reads an IMU log (PSINS ``.imu``, KF-GINS text, or a generic CSV with
a column map: :mod:`nav.imu_formats`), optionally an LDV track CSV, GNSS positions and a
reference trajectory, puts them on one time base, checks that they overlap, finds or takes
the initial stand-still and the start position, and writes the drive atomically.

Time bases
----------
All sources must share the IMU's time base (KF-GINS files use GNSS seconds of week).  A
source recorded on another clock is shifted with its ``*_time_offset_s`` (added to its
times).  A source whose span does not overlap the IMU's at all is an error naming both
spans; a partial overlap is kept and reported (navigation uses what overlaps).

Initial stand-still
-------------------
``static_s`` given, or detected: the longest run of whole seconds from the start in which
the specific force varies little (per-axis standard deviation of the 1-s means of the
specific force below 0.05 m/s^2 over a sliding 3 s, and the sample scatter below
0.5 m/s^2), the 1-s mean angular rate stays below 0.5 deg/s, and (with an LDV track) no
valid LDV speed exceeds 0.2 m/s.  A swaying base passes (on the excerpt the 1-s means of
the specific force scatter by at most 0.02 m/s^2 over 3 s, and the rate peaks at 0.2 deg/s);
driving off (0.3 m/s^2 and more) does not.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ldvsig.errors import InputError
from ldvsig.track import Track

from . import imu_formats as fmt
from .drive import Drive, write_drive

__all__ = ["ImportReport", "import_drive", "detect_static_s", "IMU_FORMATS"]

IMU_FORMATS = ("psins", "kf-gins", "csv")


@dataclasses.dataclass(frozen=True)
class ImportReport:
    """What :func:`import_drive` wrote.

    Attributes
    ----------
    path : str
        The drive file.
    imu_samples : int
    imu_span_s : tuple of float
        First and last IMU time, s.
    imu_rate_hz : float
    static_s : float
    static_source : str
        "given" or "detected".
    init : dict
        lat_deg, lon_deg, height_m, static_s.
    init_source : str
    ldv_frames, gnss_fixes, truth_rows : int
        Rows imported (0 when absent).
    notes : tuple of str
        One line per partial overlap or assumption.
    """

    path: str
    imu_samples: int
    imu_span_s: tuple
    imu_rate_hz: float
    static_s: float
    static_source: str
    init: dict
    init_source: str
    ldv_frames: int = 0
    gnss_fixes: int = 0
    truth_rows: int = 0
    notes: tuple = ()


def detect_static_s(t, dtheta, dvel, *, ldv_t=None, ldv_speed=None, ldv_valid=None):
    """Length of the initial stand-still (s), by the rule of the module docstring."""
    t = np.asarray(t, float)
    dt = np.diff(t)
    dt = np.concatenate([[np.median(dt)], dt])
    t_start = t[0] - dt[0]
    sec = np.floor((t - t_start) + 1e-9).astype(int)
    n_sec = int(sec[-1])
    if n_sec < 1:
        return 0.0
    f = dvel / dt[:, None]
    w = dtheta / dt[:, None]
    cnt = np.bincount(sec, minlength=n_sec + 1)[:n_sec].astype(float)
    ok = cnt > 0
    fm = np.stack([np.bincount(sec, weights=f[:, k], minlength=n_sec + 1)[:n_sec]
                   for k in range(3)], 1) / np.maximum(cnt, 1)[:, None]
    wm = np.stack([np.bincount(sec, weights=w[:, k], minlength=n_sec + 1)[:n_sec]
                   for k in range(3)], 1) / np.maximum(cnt, 1)[:, None]
    f2 = np.stack([np.bincount(sec, weights=f[:, k] ** 2, minlength=n_sec + 1)[:n_sec]
                   for k in range(3)], 1) / np.maximum(cnt, 1)[:, None]
    fsd = np.sqrt(np.maximum(f2 - fm**2, 0.0))
    still = ok & (np.max(fsd, axis=1) < 0.5) & (np.linalg.norm(wm, axis=1) < math.radians(0.5))
    # sliding 3 s scatter of the 1-s mean specific force
    for k in range(n_sec):
        a, b = max(0, k - 1), min(n_sec, k + 2)
        if b - a >= 2 and np.max(np.std(fm[a:b], axis=0)) > 0.05:
            still[k] = False
    if ldv_t is not None and len(ldv_t):
        moving = np.asarray(ldv_valid, bool) & (np.abs(np.asarray(ldv_speed)) > 0.2)
        if np.any(moving):
            t_move = float(np.asarray(ldv_t)[moving][0])
            k_move = int(math.floor(t_move - t_start))
            if 0 <= k_move < n_sec:
                still[k_move:] = False
            elif k_move < 0:
                still[:] = False
    bad = np.flatnonzero(~still)
    n_still = int(bad[0]) if len(bad) else n_sec
    return float(n_still)


def _read_imu(path, imu_format, *, columns, gyro_unit, accel_unit, imu_frame, time_scale):
    if imu_format == "psins":
        return fmt.read_psins_imu(path)
    if imu_format == "kf-gins":
        return fmt.read_kfgins_imu(path)
    if imu_format == "csv":
        return fmt.read_csv_imu(path, columns=columns, gyro_unit=gyro_unit,
                                accel_unit=accel_unit, frame=imu_frame, time_scale=time_scale)
    raise InputError(f"IMU format must be one of {', '.join(IMU_FORMATS)}",
                     field="--imu-format", value=imu_format)


def _overlap(name, path, t, imu_t, option, notes):
    a, b = float(t[0]), float(t[-1])
    lo, hi = float(imu_t[0]), float(imu_t[-1])
    if b < lo or a > hi:
        raise InputError(f"{name} spans {a:.3f}..{b:.3f} s, the IMU {lo:.3f}..{hi:.3f} s: no "
                         f"overlap (different clocks? shift it with {option})", path=path,
                         field="time")
    inside = np.mean((t >= lo) & (t <= hi))
    if inside < 1.0:
        notes.append(f"{name} {Path(path).name}: {100 * (1 - inside):.1f} % of its rows lie "
                     f"outside the IMU span {lo:.3f}..{hi:.3f} s")


def import_drive(imu_path, output, *, imu_format, ldv_path=None, gnss_path=None,
                 truth_path=None, static_s=None, lat_deg=None, lon_deg=None, height_m=None,
                 columns=None, gyro_unit="rad/s", accel_unit="m/s^2", imu_frame="RFU",
                 time_scale=1.0, ldv_time_offset_s=0.0, gnss_time_offset_s=0.0,
                 truth_time_offset_s=0.0, wavelength_m=None, beam_angle_deg=None,
                 mount_pitch_deg=0.0, mount_yaw_deg=0.0, lever_arm_m=None):
    """Read the sources, align them in time and write a drive file.

    Parameters
    ----------
    imu_path : str or os.PathLike
    output : str or os.PathLike
        Drive file to write (HDF5; written atomically).
    imu_format : {"psins", "kf-gins", "csv"}
    ldv_path : optional
        LDV track CSV (:func:`nav.imu_formats.read_ldv_csv`); needs ``wavelength_m`` and
        ``beam_angle_deg``.
    gnss_path : optional
        GNSS positions (KF-GINS ``GNSS-RTK.txt`` layout or CSV ``t, lat, lon, h[, sigma]``).
    truth_path : optional
        Reference trajectory in the KF-GINS ``.nav`` layout, written to /truth.
    static_s : float, optional
        Initial stand-still, s (None: detected).
    lat_deg, lon_deg, height_m : float, optional
        Start position (None: from the IMU file, the reference trajectory or the first
        GNSS fix, in that order).
    columns, gyro_unit, accel_unit, imu_frame, time_scale
        For ``imu_format="csv"`` (:func:`nav.imu_formats.read_csv_imu`).
    ldv_time_offset_s, gnss_time_offset_s, truth_time_offset_s : float
        Added to those sources' times to bring them to the IMU's time base, s.
    wavelength_m, beam_angle_deg, mount_pitch_deg, mount_yaw_deg : float
        Nominal LDV parameters for /ldv (m, deg).
    lever_arm_m : array_like (3,), optional
        IMU to LDV head, body RFU, m.

    Returns
    -------
    ImportReport
    """
    output = Path(output)
    for src in (imu_path, ldv_path, gnss_path, truth_path):
        if src is not None and Path(src).resolve() == output.resolve():
            raise InputError("output would overwrite an input file", path=output,
                             field="-o")
    imu = _read_imu(imu_path, imu_format, columns=columns, gyro_unit=gyro_unit,
                    accel_unit=accel_unit, imu_frame=imu_frame, time_scale=time_scale)
    notes = []
    track = None
    ldv_nominal = {}
    ldv = None
    if ldv_path is not None:
        if wavelength_m is None or beam_angle_deg is None:
            raise InputError("an LDV track needs the nominal wavelength and beam angle",
                             field="--wavelength/--beam-angle",
                             value=(wavelength_m, beam_angle_deg))
        if not 0 < float(wavelength_m) < 1e-4:
            raise InputError("wavelength must be in metres (e.g. 1.55e-6)",
                             field="--wavelength", value=wavelength_m)
        if not 0 < float(beam_angle_deg) < 90:
            raise InputError("beam angle must lie in (0, 90) deg", field="--beam-angle",
                             value=beam_angle_deg)
        ldv = fmt.read_ldv_csv(ldv_path)
        ldv["t"] = ldv["t"] + float(ldv_time_offset_s)
        _overlap("LDV track", ldv_path, ldv["t"], imu.t, "--ldv-time-offset", notes)
        if not np.any(ldv["valid"]):
            raise InputError("LDV track has no valid frame", path=ldv_path, field="valid")
        rate = float(1.0 / np.median(np.diff(ldv["t"])))
        track = Track(t=ldv["t"], velocity_mps=ldv["velocity_mps"], valid=ldv["valid"],
                      velocity_sigma_mps=ldv["velocity_sigma_mps"], rate_hz=rate,
                      wavelength_m=float(wavelength_m), beam_angle_deg=float(beam_angle_deg),
                      estimator="imported (CSV)",
                      attrs={"source": str(ldv_path)})
        ldv_nominal = {"wavelength_m": float(wavelength_m),
                       "beam_angle_deg": float(beam_angle_deg),
                       "mount_pitch_deg": float(mount_pitch_deg),
                       "mount_yaw_deg": float(mount_yaw_deg)}
    gnss = None
    if gnss_path is not None:
        gnss = fmt.read_gnss_text(gnss_path)
        gnss = dataclasses.replace(gnss, t=gnss.t + float(gnss_time_offset_s))
        _overlap("GNSS", gnss_path, gnss.t, imu.t, "--gnss-time-offset", notes)
    truth = None
    if truth_path is not None:
        truth = fmt.read_kfgins_nav(truth_path)
        truth = dataclasses.replace(truth, t=truth.t + float(truth_time_offset_s))
        _overlap("reference trajectory", truth_path, truth.t, imu.t, "--truth-time-offset",
                 notes)
    # start position
    if lat_deg is not None or lon_deg is not None or height_m is not None:
        if lat_deg is None or lon_deg is None:
            raise InputError("give both --lat and --lon (and --height)", field="--lat/--lon",
                             value=(lat_deg, lon_deg))
        pos = (float(lat_deg), float(lon_deg), float(height_m or 0.0))
        init_source = "given"
        if height_m is None:
            notes.append("no --height given: the start height is taken as 0 m")
    elif "lat_deg" in imu.init:
        pos = (imu.init["lat_deg"], imu.init["lon_deg"], imu.init.get("height_m", 0.0))
        init_source = f"{imu_format} header"
    elif truth is not None:
        k = int(np.searchsorted(truth.t, imu.t[0]))
        k = min(k, len(truth.t) - 1)
        pos = tuple(float(v) for v in truth.lla[k])
        init_source = "reference trajectory"
    elif gnss is not None:
        k = min(int(np.searchsorted(gnss.t, imu.t[0])), len(gnss.t) - 1)
        pos = tuple(float(v) for v in gnss.lla[k])
        init_source = "first GNSS fix"
    else:
        raise InputError("no start position: give --lat, --lon and --height (or a GNSS or "
                         "reference file)", field="--lat")
    if not -90.0 <= pos[0] <= 90.0:
        raise InputError("latitude out of range", field="--lat", value=pos[0])
    # stand-still
    if static_s is None:
        static_s = detect_static_s(imu.t, imu.dtheta, imu.dvel,
                                   ldv_t=None if ldv is None else ldv["t"],
                                   ldv_speed=None if ldv is None else ldv["velocity_mps"],
                                   ldv_valid=None if ldv is None else ldv["valid"])
        static_source = "detected"
    else:
        static_source = "given"
        span = float(imu.t[-1] - imu.t[0])
        if not 0.0 <= float(static_s) <= span + 1.0:
            raise InputError(f"stand-still must lie within the IMU record (0..{span:.1f} s)",
                             field="--static-s", value=static_s)
    init = {"lat_deg": pos[0], "lon_deg": pos[1], "height_m": pos[2],
            "static_s": float(static_s)}
    attrs = {"source_imu": str(imu_path), "source_imu_format": imu_format,
             "imported_by": "ldv import drive"}
    for key in ("psins_yaw0_deg", "source_frame", "gyro_unit", "accel_unit"):
        if key in imu.attrs:
            attrs[f"imu_{key}"] = imu.attrs[key]
    if "att_deg" in imu.init:
        attrs["imu_header_att_deg"] = np.asarray(imu.init["att_deg"], float)
    truth_d = None
    if truth is not None:
        truth_d = {"t": truth.t, "lla": truth.lla, "vel_enu": truth.vel_enu,
                   "att_deg": truth.att_deg}
        attrs["source_truth"] = str(truth_path)
    drive = Drive(imu_t=imu.t, dtheta=imu.dtheta, dvel=imu.dvel, init=init, ldv_track=track,
                  ldv_nominal=ldv_nominal,
                  gnss_t=None if gnss is None else gnss.t,
                  gnss_lla=None if gnss is None else gnss.lla,
                  gnss_sigma_m=None if gnss is None else gnss.sigma_m,
                  truth=truth_d, attrs=attrs)
    extra = None
    if lever_arm_m is not None and track is not None:
        arm = np.asarray(lever_arm_m, float)
        if arm.shape != (3,) or not np.all(np.isfinite(arm)):
            raise InputError("lever arm must be 3 numbers (m, body RFU)", field="--lever-arm",
                             value=lever_arm_m)

        def extra(f):
            f["ldv"].attrs["lever_arm_m"] = arm
    write_drive(output, drive, extra=extra)
    return ImportReport(path=str(output), imu_samples=len(imu.t),
                        imu_span_s=(float(imu.t[0]), float(imu.t[-1])),
                        imu_rate_hz=float(1.0 / np.median(np.diff(imu.t))),
                        static_s=float(static_s), static_source=static_source, init=init,
                        init_source=init_source, ldv_frames=0 if ldv is None else len(ldv["t"]),
                        gnss_fixes=0 if gnss is None else len(gnss.t),
                        truth_rows=0 if truth is None else len(truth.t), notes=tuple(notes))
