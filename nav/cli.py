"""The ``ldv`` console command: every subcommand, assembled from the three packages.

``nav`` sits at the top of the dependency chain (ldvsig <- calib <- nav), so the
entry point lives here and adds the navigation subcommands to those of
:mod:`ldvsig.cli` and :mod:`calib.cli`.
"""

from __future__ import annotations

import sys

import calib.cli
import ldvsig.cli
from ldvsig.errors import InputError

__all__ = ["main", "register"]


def register(sub, groups):
    """Add the ``nav`` subcommands (navigate, report, simulate drive, calibrate road, demo)."""
    _register_navigate(sub)
    _register_report(sub)
    _register_simulate_drive(groups["simulate"])
    _register_calibrate_road(groups["calibrate"])
    _register_demo(sub)


# --- ldv navigate ----------------------------------------------------------------------------
def _register_navigate(sub):
    p = sub.add_parser("navigate", help="navigate a drive (pure INS or SINS/LDV)")
    p.add_argument("drive")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_not_yet)


# --- ldv report ------------------------------------------------------------------------------
def _register_report(sub):
    p = sub.add_parser("report", help="figures and a summary of a navigation result")
    p.add_argument("nav")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_not_yet)


# --- ldv simulate drive ----------------------------------------------------------------------
def _register_simulate_drive(simulate):
    p = simulate.add_parser(
        "drive", help="simulate a drive: IMU, LDV, GNSS and truth",
        description="Simulate a drive file (spec: Drive file) from an analytic trajectory: exact "
        "IMU increments with datasheet errors, a 50 Hz LDV track with scale and mount errors, "
        "GNSS positions and /truth (true sensor errors in /truth attrs).")
    p.add_argument("--scenario", default="short",
                   help="paper | city | loop | short (default short)")
    p.add_argument("-o", "--output", required=True, help="drive file to write (HDF5)")
    p.add_argument("--imu", default="paper", help="IMU preset: ideal, paper, paper-constant, "
                   "paper-residual, navigation, tactical, mems (default paper)")
    p.add_argument("--imu-set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override an ImuSpec field, e.g. gyro_arw_dpsh=0.002 or "
                   "gyro_bias_dph=0.01,0,0 (repeatable)")
    p.add_argument("--imu-rate", type=float, default=200.0, help="IMU rate, Hz (default 200)")
    p.add_argument("--ldv-rate", type=float, default=50.0, help="LDV frame rate, Hz")
    p.add_argument("--ldv-noise", type=float, default=0.001,
                   help="LDV white noise, 1-sigma fraction of speed (default 0.001)")
    p.add_argument("--ldv-noise-floor", type=float, default=0.002,
                   help="LDV noise floor, m/s (default 0.002)")
    p.add_argument("--ldv-scale-error", type=float, default=0.002,
                   help="true LDV scale error (default 0.002)")
    p.add_argument("--ldv-mount-yaw-deg", type=float, default=0.3,
                   help="true mount yaw error, deg (default 0.3)")
    p.add_argument("--ldv-mount-pitch-deg", type=float, default=0.2,
                   help="true mount pitch error, deg (default 0.2)")
    p.add_argument("--ldv-nominal-yaw-deg", type=float, default=0.0,
                   help="nominal mount yaw written to /ldv, deg")
    p.add_argument("--ldv-nominal-pitch-deg", type=float, default=0.0,
                   help="nominal mount pitch written to /ldv, deg")
    p.add_argument("--ldv-dropout-rate", type=float, default=0.002,
                   help="LDV dropouts per second (default 0.002)")
    p.add_argument("--ldv-dropout-mean", type=float, default=2.0,
                   help="mean LDV dropout length, s")
    p.add_argument("--wavelength-nm", type=float, default=1550.0, help="laser wavelength, nm")
    p.add_argument("--beam-angle-deg", type=float, default=80.0, help="beam angle theta, deg")
    p.add_argument("--gnss-sigma", type=float, default=5.0,
                   help="GNSS 1-sigma per axis, m (default 5)")
    p.add_argument("--gnss-walk", type=float, default=0.0,
                   help="GNSS slow (Gauss-Markov, 300 s) error, 1-sigma m (default 0)")
    p.add_argument("--gnss-rate", type=float, default=1.0, help="GNSS rate, Hz")
    p.add_argument("--truth-rate", type=float, default=10.0, help="/truth rate, Hz")
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="truncate the drive at S seconds")
    p.add_argument("--start", type=float, nargs=3, default=None,
                   metavar=("LAT_DEG", "LON_DEG", "H_M"), help="start position")
    p.set_defaults(func=_simulate_drive)


def _parse_imu_set(items):
    import dataclasses

    from .imu_model import ImuSpec
    fields = {f.name: f for f in dataclasses.fields(ImuSpec)}
    out = {}
    for item in items:
        key, sep, val = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or key not in fields or key == "name":
            raise InputError(f"expected FIELD=VALUE with FIELD one of "
                             f"{sorted(k for k in fields if k != 'name')}", field="--imu-set",
                             value=item)
        try:
            nums = [float(x) for x in val.split(",")]
        except ValueError:
            raise InputError("not a number (or comma-separated numbers)", field="--imu-set",
                             value=item) from None
        if isinstance(fields[key].default, tuple):
            if len(nums) not in (1, 3):
                raise InputError("expected 1 or 3 numbers", field="--imu-set", value=item)
            out[key] = tuple(nums * 3 if len(nums) == 1 else nums)
        else:
            if len(nums) != 1:
                raise InputError("expected one number", field="--imu-set", value=item)
            out[key] = nums[0]
    return out


def _simulate_drive(args):
    import math

    from .imu_model import PRESETS
    from .simulate_drive import write_simulated_drive
    from .trajectory import SCENARIOS

    if args.scenario not in SCENARIOS:
        raise InputError(f"unknown scenario, expected one of {sorted(SCENARIOS)}",
                         field="--scenario", value=args.scenario)
    if args.imu not in PRESETS:
        raise InputError(f"unknown IMU preset, expected one of {sorted(PRESETS)}", field="--imu",
                         value=args.imu)
    checks = (("--imu-rate", args.imu_rate, 1.0, 100_000.0),
              ("--ldv-rate", args.ldv_rate, 0.1, 100_000.0),
              ("--gnss-rate", args.gnss_rate, 0.01, 1000.0),
              ("--truth-rate", args.truth_rate, 0.01, 10_000.0),
              ("--ldv-noise", args.ldv_noise, 0.0, 1.0),
              ("--ldv-noise-floor", args.ldv_noise_floor, 0.0, 100.0),
              ("--ldv-scale-error", args.ldv_scale_error, -0.5, 0.5),
              ("--ldv-mount-yaw-deg", args.ldv_mount_yaw_deg, -45.0, 45.0),
              ("--ldv-mount-pitch-deg", args.ldv_mount_pitch_deg, -45.0, 45.0),
              ("--ldv-dropout-rate", args.ldv_dropout_rate, 0.0, 100.0),
              ("--ldv-dropout-mean", args.ldv_dropout_mean, 1e-6, 1e6),
              ("--wavelength-nm", args.wavelength_nm, 100.0, 20_000.0),
              ("--beam-angle-deg", args.beam_angle_deg, 0.0, 89.9),
              ("--gnss-sigma", args.gnss_sigma, 0.0, 1e4),
              ("--gnss-walk", args.gnss_walk, 0.0, 1e4))
    for name, val, lo, hi in checks:
        if not (math.isfinite(val) and lo <= val <= hi):
            raise InputError(f"must be in [{lo:g}, {hi:g}]", field=name, value=val)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError("must be positive", field="--duration", value=args.duration)
    overrides = _parse_imu_set(args.imu_set)
    try:
        drive = write_simulated_drive(
            args.output, progress=True, scenario=args.scenario, imu=args.imu,
            imu_overrides=overrides, imu_rate_hz=args.imu_rate, seed=args.seed,
            duration_s=args.duration, truth_rate_hz=args.truth_rate, ldv_rate_hz=args.ldv_rate,
            ldv_noise=args.ldv_noise, ldv_noise_floor_mps=args.ldv_noise_floor,
            ldv_scale_error=args.ldv_scale_error, ldv_mount_yaw_deg=args.ldv_mount_yaw_deg,
            ldv_mount_pitch_deg=args.ldv_mount_pitch_deg,
            ldv_nominal_yaw_deg=args.ldv_nominal_yaw_deg,
            ldv_nominal_pitch_deg=args.ldv_nominal_pitch_deg,
            ldv_dropout_rate_hz=args.ldv_dropout_rate, ldv_dropout_mean_s=args.ldv_dropout_mean,
            wavelength_m=args.wavelength_nm * 1e-9, beam_angle_deg=args.beam_angle_deg,
            gnss_sigma_m=args.gnss_sigma, gnss_rate_hz=args.gnss_rate,
            gnss_walk_sigma_m=args.gnss_walk, start=tuple(args.start) if args.start else None)
    except ValueError as e:  # a bad combination of options (e.g. an ImuSpec value)
        if isinstance(e, InputError):
            raise
        raise InputError(str(e)) from None
    n = len(drive.imu_t)
    print(f"{args.output}: scenario {drive.attrs['scenario']}, {drive.attrs['duration_s']:g} s, "
          f"{n} IMU samples at {args.imu_rate:g} Hz ({args.imu}), {len(drive.ldv_track)} LDV "
          f"frames, {len(drive.gnss_t)} GNSS fixes; stand-still {drive.init['static_s']:g} s")


# --- ldv calibrate road ----------------------------------------------------------------------
def _register_calibrate_road(calibrate):
    p = calibrate.add_parser("road", help="dynamic LDV calibration from a drive")
    p.add_argument("drive")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_not_yet)


# --- ldv demo --------------------------------------------------------------------------------
def _register_demo(sub):
    p = sub.add_parser("demo", help="simulate, process, calibrate and navigate a short raw drive")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_not_yet)


def _not_yet(args):
    raise InputError("this subcommand is not built yet")


def main(argv=None):
    """Entry point of ``ldv``; returns through ``sys.exit`` with the exit status."""
    status = ldvsig.cli.run(sys.argv[1:] if argv is None else argv,
                            [ldvsig.cli.register, calib.cli.register, register])
    sys.exit(status)


if __name__ == "__main__":
    main()
