"""Subcommands that bring data in and results out: ``ldv import drive``, ``ldv export``,
``ldv allan`` (registered by :func:`nav.cli.register`)."""

from __future__ import annotations

import sys

from ldvsig.cli import H5, declare_output
from ldvsig.errors import InputError

__all__ = ["register"]


def register(sub, groups):
    """Add ``import drive``, ``export`` and ``allan``."""
    imp = groups.get("import")
    if imp is None:
        p = sub.add_parser("import", help="bring other tools' records in")
        imp = groups["import"] = p.add_subparsers(dest="import_what", metavar="WHAT",
                                                  required=True)
    _register_import_drive(imp)
    _register_export(sub)
    _register_allan(sub)


def _floats3(text, option):
    try:
        v = [float(x) for x in str(text).replace(" ", ",").split(",") if x != ""]
    except ValueError:
        raise InputError("expected three numbers X,Y,Z", field=option, value=text) from None
    if len(v) != 3:
        raise InputError("expected three numbers X,Y,Z", field=option, value=text)
    return v


# --- ldv import drive ------------------------------------------------------------------------
def _csv_imu_options(p):
    from .imu_formats import ACCEL_UNITS, GYRO_UNITS

    g = p.add_argument_group("generic CSV IMU")
    g.add_argument("--imu-columns", default=None, metavar="MAP",
                   help="column map in file order, e.g. t,gx,gy,gz,ax,ay,az (_ skips), or "
                   "t=time,gx=wx,... against the header")
    g.add_argument("--gyro-unit", default="rad/s", choices=tuple(GYRO_UNITS),
                   help="rad, deg (increments) or rad/s, deg/s, deg/h (rates); default rad/s")
    g.add_argument("--accel-unit", default="m/s^2", choices=tuple(ACCEL_UNITS),
                   help="m/s (increments) or m/s^2, g (rates); default m/s^2")
    g.add_argument("--imu-frame", default="RFU", metavar="AXES",
                   help="directions of the sensor x, y, z axes: RFU (default), FRD, FLU, ...")
    g.add_argument("--time-scale", type=float, default=1.0,
                   help="seconds per time unit of the file (0.001 for ms)")


def _register_import_drive(imp):
    p = imp.add_parser(
        "drive", help="IMU log (+ LDV track, GNSS, reference) -> drive file",
        description="Build a drive file (docs/formats.md) from an IMU log in the PSINS .imu, "
        "KF-GINS or a generic CSV format, an optional LDV track CSV (t, velocity, valid, "
        "sigma), GNSS positions and a KF-GINS reference trajectory; all converted to the "
        "spec's frames (body RFU, ENU) and one time base.")
    p.add_argument("--imu", required=True, metavar="FILE", help="IMU log")
    p.add_argument("--imu-format", required=True, choices=("psins", "kf-gins", "csv"),
                   help="IMU log format: PSINS .imu, KF-GINS IMU text, or a generic CSV with "
                   "--imu-columns")
    p.add_argument("--ldv", metavar="TRACK", help="LDV track CSV: t, velocity[, valid[, "
                   "sigma]] (header optional)")
    p.add_argument("--gnss", metavar="FILE", help="GNSS positions: t, lat, lon, h[, sigma "
                   "or std N E D] (KF-GINS GNSS-RTK.txt layout)")
    p.add_argument("--truth", metavar="FILE", help="reference trajectory (KF-GINS .nav)")
    p.add_argument("--static-s", type=float, default=None, metavar="S",
                   help="initial stand-still, s (default: detected)")
    p.add_argument("-o", "--output", required=True, metavar="DRIVE.h5",
                   help="drive file to write (HDF5)")
    declare_output(p, suffixes=H5, h5_group="imu", what="drive file")
    _csv_imu_options(p)
    g = p.add_argument_group("position and time")
    g.add_argument("--lat", type=float, help="start latitude, deg")
    g.add_argument("--lon", type=float, help="start longitude, deg")
    g.add_argument("--height", type=float, help="start height, m")
    g.add_argument("--ldv-time-offset", type=float, default=0.0, metavar="S",
                   help="added to the LDV times, s")
    g.add_argument("--gnss-time-offset", type=float, default=0.0, metavar="S",
                   help="added to the GNSS times, s (default 0)")
    g.add_argument("--truth-time-offset", type=float, default=0.0, metavar="S",
                   help="added to the reference trajectory's times, s (default 0)")
    g = p.add_argument_group("nominal LDV")
    g.add_argument("--wavelength", type=float, help="laser wavelength in air, m")
    g.add_argument("--beam-angle", type=float, help="beam angle theta, deg")
    g.add_argument("--mount-pitch", type=float, default=0.0, help="deg (default 0)")
    g.add_argument("--mount-yaw", type=float, default=0.0, help="deg (default 0)")
    g.add_argument("--lever-arm", default=None, metavar="X,Y,Z",
                   help="IMU to LDV head, body RFU, m")
    p.set_defaults(func=_cmd_import_drive)


def _cmd_import_drive(args):
    from .import_drive import import_drive

    arm = None if args.lever_arm is None else _floats3(args.lever_arm, "--lever-arm")
    rep = import_drive(args.imu, args.output, imu_format=args.imu_format, ldv_path=args.ldv,
                       gnss_path=args.gnss, truth_path=args.truth, static_s=args.static_s,
                       lat_deg=args.lat, lon_deg=args.lon, height_m=args.height,
                       columns=args.imu_columns, gyro_unit=args.gyro_unit,
                       accel_unit=args.accel_unit, imu_frame=args.imu_frame,
                       time_scale=args.time_scale, ldv_time_offset_s=args.ldv_time_offset,
                       gnss_time_offset_s=args.gnss_time_offset,
                       truth_time_offset_s=args.truth_time_offset,
                       wavelength_m=args.wavelength, beam_angle_deg=args.beam_angle,
                       mount_pitch_deg=args.mount_pitch, mount_yaw_deg=args.mount_yaw,
                       lever_arm_m=arm)
    a, b = rep.imu_span_s
    print(f"IMU: {rep.imu_samples} samples at {rep.imu_rate_hz:.1f} Hz, {a:.3f}..{b:.3f} s")
    print(f"start: {rep.init['lat_deg']:.7f} deg, {rep.init['lon_deg']:.7f} deg, "
          f"{rep.init['height_m']:.2f} m ({rep.init_source}); stand-still {rep.static_s:.1f} s "
          f"({rep.static_source})")
    if rep.ldv_frames:
        print(f"LDV: {rep.ldv_frames} frames")
    if rep.gnss_fixes:
        print(f"GNSS: {rep.gnss_fixes} fixes")
    if rep.truth_rows:
        print(f"reference: {rep.truth_rows} rows -> /truth")
    for note in rep.notes:
        print(f"note: {note}")
    print(f"written {rep.path}")


# --- ldv export ------------------------------------------------------------------------------
def _register_export(sub):
    p = sub.add_parser(
        "export", help="navigation result -> CSV, KML, GeoJSON or KF-GINS text",
        description="Write a navigation result (/nav) as CSV, KML (simplekml), GeoJSON or the "
        "KF-GINS navigation text (week, seconds, lat, lon, h, v N E D, roll pitch yaw) for a "
        "line-by-line comparison with that tool.")
    p.add_argument("nav", help="navigation result (HDF5 /nav)")
    p.add_argument("--format", required=True, choices=("csv", "kml", "geojson", "kf-gins"),
                   help="output format")
    p.add_argument("--output-rate", type=_output_rate, default=None, metavar="HZ|imu",
                   help="rows written: 'imu' = the navigation solution at every IMU epoch "
                   "of the drive (the strapdown run again from the drive's IMU between the "
                   "stored filter rows, from each row's corrected state and bias "
                   "estimates); a number = a regular grid of that rate from the first "
                   "epoch, interpolated from that full-rate solution (from the stored rows "
                   "when the drive is not found). Default: the stored /nav rows")
    p.add_argument("--drive", default=None, metavar="DRIVE.h5",
                   help="the drive the result came from, for --output-rate (default: the "
                   "one the /nav group names, drive_file, or that name beside NAV)")
    p.add_argument("--group", default="nav", help="HDF5 group (default nav)")
    p.add_argument("--gps-week", type=int, default=0,
                   help="GNSS week written in the KF-GINS format's first column (default 0)")
    p.add_argument("-o", "--output", required=True,
                   help="file to write; - writes to standard output")
    declare_output(p, suffixes=(".csv", ".kml", ".geojson", ".json", ".txt", ".nav"),
                   what="export file")
    p.set_defaults(func=_cmd_export)


def _output_rate(text):
    """``--output-rate``: ``imu`` or a rate in Hz > 0."""
    import argparse
    import math

    if str(text).strip().lower() == "imu":
        return "imu"
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a rate in Hz or imu, not {text!r}") \
            from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be > 0 Hz, not {text!r}")
    return v


def _cmd_export(args):
    from .export import export_nav

    out = getattr(args, "data_stdout", sys.stdout) if args.output == "-" else args.output
    rep = {}
    n = export_nav(args.nav, out, fmt=args.format, output_rate_hz=args.output_rate,
                   group=args.group, gps_week=args.gps_week, drive=args.drive, report=rep)
    how = "" if rep.get("source", "rows") == "rows" else f" ({rep['source']})"
    if args.output == "-":          # the data are on stdout: the summary goes to stderr
        if not args.quiet:
            print(f"{n} rows{how} -> standard output", file=sys.stderr)
    else:
        print(f"{n} rows{how} -> {args.output}")


# --- ldv allan -------------------------------------------------------------------------------
def _register_allan(sub):
    p = sub.add_parser(
        "allan", help="Allan deviation of an IMU or an LDV track, with the noise terms",
        description="Overlapping Allan deviation (allantools) of the gyros and "
        "accelerometers of a drive's /imu, or of the velocity of a track (or a drive's "
        "/ldv); writes allan.json (ARW deg/sqrt(h), VRW m/s/sqrt(h), bias instability deg/h "
        "and mg, velocity noise) and allan.png.")
    p.add_argument("input", help="drive (/imu), track (/track) or an IMU log with "
                   "--imu-format (a .imu file is read as PSINS)")
    p.add_argument("--imu-format", choices=("psins", "kf-gins", "csv"), default=None,
                   help="read an IMU text log instead of HDF5 (default: psins for .imu)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    declare_output(p, kind="folder", what="Allan folder")
    _csv_imu_options(p)
    p.set_defaults(func=_cmd_allan)


def _cmd_allan(args):
    from .allan import allan_file

    csv = dict(columns=args.imu_columns, gyro_unit=args.gyro_unit,
               accel_unit=args.accel_unit, frame=args.imu_frame, time_scale=args.time_scale)
    rep = allan_file(args.input, args.output, imu_format=args.imu_format, csv_options=csv,
                     progress=sys.stderr.isatty())
    for line in rep["summary"]:
        print(line)
    print(f"written {rep['json']} and {rep['png']}")
