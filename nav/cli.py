"""The ``ldv`` console command: every subcommand, assembled from the three packages.

``nav`` sits at the top of the dependency chain (ldvsig <- calib <- nav), so the
entry point lives here and adds the navigation subcommands to those of
:mod:`ldvsig.cli` and :mod:`calib.cli`.
"""

from __future__ import annotations

import sys

import calib.cli
import ldvsig.cli
from ldvsig.cli import H5, declare_output
from ldvsig.errors import InputError

from .live_cli import register as _register_live

__all__ = ["main", "register"]


def register(sub, groups):
    """Add the ``nav`` subcommands (navigate, report, simulate drive, calibrate road, demo)."""
    _register_navigate(sub)
    _register_report(sub)
    _register_simulate_drive(groups["simulate"])
    _register_calibrate_road(groups["calibrate"])
    _register_demo(sub)
    _register_batch(sub)
    from . import cli_io

    cli_io.register(sub, groups)


# --- ldv navigate ----------------------------------------------------------------------------
def _register_navigate(sub):
    p = sub.add_parser(
        "navigate", help="navigate a drive (pure INS or SINS/LDV)",
        description="Align on the initial stand-still (coarse + ZUPT fine alignment) or in "
        "motion, then navigate: pure INS (--mode ins) or with LDV velocity aiding, online "
        "LDV calibration and ZUPT at stops (--mode ins+ldv). Reads only /imu, /ldv and "
        "/init of the drive; writes the spec's /nav.")
    from nav.options import DEFAULT_IMU_SPEC, NavOptions

    D = ldvsig.cli._defaults(NavOptions)     # one source of defaults: the API's dataclass
    p.add_argument("drive", help="drive file (HDF5, spec layout)")
    p.add_argument("-o", "--output", required=True, help="navigation result file (HDF5 /nav)")
    p.add_argument("--mode", choices=("ins", "ins+ldv", "ins+gnss", "ins+ldv+gnss"),
                   default=D["mode"], help="aiding: none, LDV, GNSS (/gnss), or both")
    p.add_argument("--filter", choices=("beam20", "paper14", "extended18"), default=D["layout"],
                   help="beam20: the spec's beam model (lever arm, latency, Janus pair, "
                   "non-holonomic constraints); paper14 / extended18: the older model with the "
                   "speed along the LDV axis")
    p.add_argument("--ldv-update", choices=("velocity", "displacement"), default=D["ldv_update"],
                   help="LDV measurement (paper14/extended18): velocity each update epoch, or "
                   "the displacement increment over --displacement-interval")
    p.add_argument("--update-interval", type=float, default=D["update_interval_s"],
                   help="update/output epoch, s")
    p.add_argument("--predict-dt", type=float, default=D["predict_dt_s"],
                   help="prediction step, s")
    p.add_argument("--displacement-interval", type=float, default=D["displacement_interval_s"],
                   help="displacement-increment interval, s")
    p.add_argument("--gate", type=float, default=D["gate_probability"],
                   help="chi-square gate probability")
    p.add_argument("--smooth", action="store_true",
                   help="RTS smoothing: /nav smoothed, /nav_filtered the forward filter")
    p.add_argument("--in-motion", dest="in_motion", action="store_true", default=None,
                   help="in-motion alignment (default: automatic when static_s < 30 s)")
    p.add_argument("--static-alignment", dest="in_motion", action="store_false",
                   help="never align in motion")
    p.add_argument("--vertical", choices=("hold", "damped", "free", "vehicle"), default=None,
                   help="strapdown vertical channel (default: free with aiding; vehicle, "
                   "i.e. vertical velocity of motion along the vehicle's forward axis, for "
                   "pure INS with beam20; hold with the older filters)")
    p.add_argument("--no-nhc", dest="nhc", action="store_false", default=None,
                   help="no non-holonomic constraints (beam20)")
    p.add_argument("--gnss-lever-arm", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="IMU to GNSS antenna, body right/forward/up, m")
    p.add_argument("--calibration", default=None, metavar="CAL.json",
                   help="LDV calibration replacing the nominal scale and mount")
    p.add_argument("--fine-alignment", choices=("inertial", "zupt"), default=D["fine_alignment"],
                   help="stand-still attitude and biases: inertial-frame alignment that "
                   "admits a swaying base (default), or the filter's own ZUPT alignment")
    p.add_argument("--position-sigma", type=float, default=D["position_sigma_m"], metavar="M",
                   help="1-sigma of the /init start position on each axis, m (default "
                   "%(default)s; a surveyed marker: 0.01)")
    p.add_argument("--imu-spec", default=DEFAULT_IMU_SPEC, metavar="PRESET",
                   help="IMU datasheet the filter is tuned for (nav.sim.imu presets; "
                   f"default {DEFAULT_IMU_SPEC} = the seed's sensors)")
    p.add_argument("--ldv-cross-psd", type=float, default=D["ldv_cross_psd"],
                   help="PSD of velocity off the LDV axis, (m/s)^2 s")
    p.add_argument("--ldv-coloured-psd", type=float, default=D["ldv_model_psd_rel"],
                   metavar="S", help="relative low-frequency density of the LDV's coloured "
                   "noise (beam20), s: (N / v)^2 of `ldv allan` beyond its correlation time "
                   "minus the white part; 2 sigma^2 tau for a Gauss-Markov fraction sigma "
                   "(default %(default)s: white frame noise only)")
    declare_output(p, suffixes=H5, h5_group="nav", what="navigation result file")
    p.set_defaults(func=_cmd_navigate)


def _tuning_for(preset, option="--imu-spec"):
    """The filter tuning of an IMU preset (nav.sim.imu); unknown name -> InputError."""
    from nav.navigate import tuning_from_imu_spec
    from nav.sim.imu import PRESETS, imu_preset

    if preset not in PRESETS:
        raise InputError(f"unknown IMU preset, expected one of {sorted(PRESETS)}",
                         field=option, value=preset)
    return tuning_from_imu_spec(imu_preset(preset))


def nav_options_from_args(args):
    """The :class:`nav.navigate.NavOptions` of parsed ``ldv navigate`` options."""
    from nav.options import NavOptions

    kw = {}
    if args.nhc is not None:
        kw["nhc"] = args.nhc
    if args.gnss_lever_arm is not None:
        kw["gnss_lever_arm_m"] = tuple(args.gnss_lever_arm)
    return NavOptions(mode=args.mode, layout=args.filter, ldv_update=args.ldv_update,
                      update_interval_s=args.update_interval, predict_dt_s=args.predict_dt,
                      displacement_interval_s=args.displacement_interval,
                      gate_probability=args.gate, smooth=args.smooth, in_motion=args.in_motion,
                      vertical=args.vertical, fine_alignment=args.fine_alignment,
                      position_sigma_m=args.position_sigma,
                      ldv_cross_psd=args.ldv_cross_psd, ldv_model_psd_rel=args.ldv_coloured_psd,
                      tuning=_tuning_for(args.imu_spec), **kw)


def _cmd_navigate(args):
    from nav.navigate import navigate_file

    opts = nav_options_from_args(args)
    run = navigate_file(args.drive, args.output, options=opts,
                        calibration_path=args.calibration, progress=True)
    r = run.smoothed if run.smoothed is not None else run.result
    a = run.alignment
    print(f"{args.mode} ({args.filter}): {r.n} epochs, {r.duration_s:.0f} s, filter "
          f"{run.stats['filter_seconds']:.2f} s")
    if "alignment_euler_deg" in a:
        e = a["alignment_euler_deg"]
        print(f"alignment: pitch {e[0]:.4f} roll {e[1]:.4f} heading {e[2]:.4f} deg, heading "
              f"sigma {a.get('alignment_heading_sigma_deg', float('nan')):.4f} deg")
    if "ldv_latency_s" in r.extra:
        print(f"LDV latency {r.extra['ldv_latency_s'][-1] * 1e3:.3f} +- "
              f"{r.extra['ldv_latency_s_sigma'][-1] * 1e3:.3f} ms")
    if r.ldv_scale_error is not None:
        print(f"LDV: scale error {r.ldv_scale_error[-1]:.6f} +- "
              f"{r.ldv_scale_error_sigma[-1]:.6f}, mount yaw "
              f"{r.ldv_mount_yaw_rad[-1] * 206264.8:.2f} +- "
              f"{r.ldv_mount_yaw_rad_sigma[-1] * 206264.8:.2f} arcsec")
    for kind, c in run.stats["gates"].items():
        print(f"{kind}: {c['accepted']} accepted, {c['rejected']} rejected")
    for note in run.stats.get("calibration_notes", []):
        print(f"calibration: {note}")
    for note in run.stats.get("drive_repairs", []):
        print(f"repaired: {note}")
    st = run.stats
    if st.get("ldv_long_gaps") or st.get("ldv_frames_outside_imu") or \
            ("ldv" in args.mode and st.get("ldv_coast_s", 0.0) > 0.0):
        print(f"LDV gaps: {st.get('ldv_long_gaps', 0)} longer than the gap limit (longest "
              f"{st.get('ldv_longest_gap_s', 0.0):.1f} s), coasted {st['ldv_coast_s']:.0f} s; "
              f"{st.get('ldv_frames_outside_imu', 0)} valid frames outside the IMU span")
    print(f"written {args.output}")


# --- ldv report ------------------------------------------------------------------------------
def _register_report(sub):
    p = sub.add_parser(
        "report", help="figures and a summary of a navigation result",
        description="Figures (PNG) and a markdown summary of one or several navigation "
        "results (spec /nav): map against the reference (/truth, else /gnss), horizontal "
        "error, attitude (and its error vs truth), LDV calibration estimates, summary table.")
    p.add_argument("nav", nargs="+", help="navigation result file(s) to overlay")
    p.add_argument("--drive", default=None, help="drive file with the reference (/truth, /gnss)")
    p.add_argument("-o", "--output", required=True, help="output folder (replaced atomically)")
    p.add_argument("--label", action="append", default=None,
                   help="legend label per result, in order (repeatable; default: the mode)")
    p.add_argument("--dpi", type=int, default=110, help="PNG resolution (default 110)")
    declare_output(p, kind="folder", what="report folder")
    p.set_defaults(func=_cmd_report)


def _cmd_report(args):
    from nav.report import make_report

    summaries = make_report(args.nav, args.output, drive_path=args.drive, labels=args.label,
                            dpi=args.dpi, progress=True)
    for s in summaries:
        err = "" if s.max_error_m is None else (
            f", max {s.max_error_m:.2f} m, final {s.final_error_m:.2f} m "
            f"({s.final_error_pct:.3f} % of {s.distance_m / 1e3:.2f} km)")
        print(f"{s.label}: {s.duration_s:.0f} s{err}")
    print(f"report written to {args.output}")


# --- ldv simulate drive ----------------------------------------------------------------------
def _register_simulate_drive(simulate):
    p = simulate.add_parser(
        "drive", help="simulate a drive: IMU, LDV, GNSS and truth",
        description="Simulate a drive file (spec: Drive file) from an analytic trajectory: exact "
        "IMU increments with datasheet errors, a 50 Hz LDV track with scale and mount errors, "
        "GNSS positions and /truth (true sensor errors in /truth attrs).")
    p.add_argument("--scenario", default="short",
                   help="paper | paper-climb | paper-flat | hilly | city | loop | short "
                   "(default short); paper-climb: the 4600 s, 69 km drive of issue 9 with "
                   "+0.4 deg average grade and three LDV dropouts, paper-flat its flat twin, "
                   "hilly the 960 s loop with 75 m of climb; shapes drawn from --seed")
    p.add_argument("-o", "--output", required=True, help="drive file to write (HDF5)")
    p.add_argument("--imu", default="paper", help="IMU preset: datasheet presets whose "
                   "turn-on biases are drawn from --seed (seed-spec: 0.008 deg/h, 0.4 mg; "
                   "residual: 0.001 deg/h, 0.05 mg, 0.001 deg/sqrt(h); navigation-grade), or "
                   "fixed presets (ideal, paper, paper-constant, paper-residual, navigation, "
                   "tactical, mems) (default paper)")
    p.add_argument("--imu-set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override an ImuSpec field, e.g. gyro_arw_dpsh=0.002 or "
                   "gyro_bias_dph=0.01,0,0 (repeatable)")
    p.add_argument("--imu-rate", type=float, default=200.0, help="IMU rate, Hz (default 200)")
    p.add_argument("--ldv-rate", type=float, default=50.0, help="LDV frame rate, Hz")
    p.add_argument("--ldv-noise", type=float, default=0.001,
                   help="LDV white noise, 1-sigma fraction of speed (default 0.001)")
    p.add_argument("--ldv-noise-floor", type=float, default=0.002,
                   help="LDV noise floor, m/s (default 0.002)")
    p.add_argument("--ldv-gm-noise", type=float, default=None, metavar="FRACTION",
                   help="LDV coloured (Gauss-Markov) noise, 1-sigma fraction of the reading "
                   "(default 0; 2e-4 with --vehicle real)")
    p.add_argument("--ldv-gm-tau", type=float, default=None, metavar="S",
                   help="correlation time of the coloured LDV noise, s (default 2)")
    p.add_argument("--vehicle", choices=("ideal", "rigid", "real"), default="ideal",
                   help="ideal: the vehicle moves exactly along the LDV axis, no lever arm, "
                   "no latency (the earlier simulator); rigid: a car moving exactly along its "
                   "own forward axis, the LDV at the IMU, no latency; real: a car moving along "
                   "its own "
                   "forward axis with slip in turns, suspension heave (1-2.5 Hz, 3 mm rms at "
                   "20 m/s), pitch and roll vibration (0.1, 0.05 deg rms), the LDV head at "
                   "a lever arm of (0, 1, -0.4) m with 5 ms true latency against 0 nominal "
                   "and coloured noise (default ideal; the options below override)")
    p.add_argument("--body-set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a body-motion field (nav.sim.trajectory.BodyMotion: "
                   "sideslip_deg_per_g=0.5, slip_mps=0.002, heave_m=0.003, "
                   "pitch_vib_deg=0.1, roll_vib_deg=0.05, ref_speed_mps=20), e.g. "
                   "heave_m=0.005 (repeatable; adds body motion to --vehicle ideal too)")
    p.add_argument("--lever-arm", type=float, nargs=3, default=None,
                   metavar=("X", "Y", "Z"), help="true lever arm IMU -> LDV head, body "
                   "right/forward/up, m (default 0 0 0; 0 1 -0.4 with --vehicle real)")
    p.add_argument("--lever-arm-nominal", type=float, nargs=3, default=None,
                   metavar=("X", "Y", "Z"), help="lever arm written to /ldv@lever_arm_m, m "
                   "(default the true one)")
    p.add_argument("--latency", type=float, default=None, metavar="S",
                   help="true LDV latency: a frame tagged t measures the interval centred on "
                   "t - S, s (default 0; 0.005 with --vehicle real)")
    p.add_argument("--latency-nominal", type=float, default=None, metavar="S",
                   help="nominal latency written to /ldv@latency_s, s (default 0)")
    p.add_argument("--janus", action="store_true",
                   help="add the aft-down beam of a Janus pair (/ldv_aft)")
    p.add_argument("--ldv-dropout", action="append", default=None, metavar="START:LENGTH",
                   help="scheduled LDV dropout, s (repeatable; default the scenario's: "
                   "2.5, 1 and 4 s in paper-climb/paper-flat, none elsewhere)")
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
    p.add_argument("--ldv-dropout-rate", type=float, default=None,
                   help="random LDV dropouts per second (default 0.002; 0 in scenarios with "
                   "scheduled dropouts)")
    p.add_argument("--ldv-dropout-mean", type=float, default=2.0,
                   help="mean LDV dropout length, s")
    p.add_argument("--wavelength-nm", type=float, default=1550.0, help="laser wavelength, nm")
    p.add_argument("--wavelength", dest="wavelength_nm", type=ldvsig.cli.m_to_nm,
                   default=ldvsig.cli.SUPPRESS,
                   help="the same in m (as ldv simulate capture/bench take it)")
    p.add_argument("--beam-angle-deg", "--beam-angle", type=float, default=80.0,
                   dest="beam_angle_deg", help="beam angle theta, deg (default 80)")
    p.add_argument("--gnss-sigma", type=float, default=5.0,
                   help="GNSS 1-sigma per axis, m (default 5)")
    p.add_argument("--gnss-walk", type=float, default=0.0,
                   help="GNSS slow (Gauss-Markov, 300 s) error, 1-sigma m (default 0)")
    p.add_argument("--gnss-rate", type=float, default=1.0, help="GNSS rate, Hz")
    p.add_argument("--truth-rate", type=float, default=10.0, help="/truth rate, Hz")
    p.add_argument("--seed", type=int, default=1, help="random seed of the scenario's shape, "
                   "the body motion and every sensor error (default 1)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="truncate the drive at S seconds")
    p.add_argument("--start", type=float, nargs=3, default=None,
                   metavar=("LAT_DEG", "LON_DEG", "H_M"), help="start position")
    p.add_argument("--init-position-sigma", type=float, default=0.0, metavar="M",
                   help="1-sigma error of the start position written to /init, m, on each of "
                   "east, north and up, drawn from --seed (a surveyed or GNSS start point; the "
                   "truth is unchanged and the drawn error is in /truth attrs; default 0: "
                   "/init is the true start; ldv navigate assumes --position-sigma 1)")
    # E2E hook: raw ADC captures instead of the LDV track (nav.sim.raw)
    p.add_argument("--raw", nargs="?", const="auto", default=None, metavar="FS_HZ",
                   help="record the LDV as raw photodetector captures (int16, 30 s files in "
                   "DRIVE.ldv/, external links at /ldv/captures; -10 dB SNR, 0.5 %% speckle "
                   "line) instead of a track; FS_HZ: sample rate (default: the smallest of "
                   "10, 12.5, 15, 20 MS/s keeping the top speed's line under Nyquist)")
    declare_output(p, suffixes=H5, h5_group="imu", what="drive file")
    p.set_defaults(func=_simulate_drive)


def _parse_imu_set(items):
    import dataclasses

    from .sim.imu import ImuSpec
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


def _parse_dropout(item):
    import math

    a, sep, b = str(item).partition(":")
    try:
        start, length = float(a), float(b)
    except ValueError:
        start = length = float("nan")
    if not sep or not (math.isfinite(start) and math.isfinite(length) and start >= 0
                       and length > 0):
        raise InputError("expected START:LENGTH in seconds (start >= 0, length > 0)",
                         field="--ldv-dropout", value=item)
    return start, length


def _parse_body_set(items, seed):
    """BodyMotion from --body-set FIELD=VALUE items (None without any)."""
    import dataclasses

    from .sim.trajectory import BodyMotion

    if not items:
        return None
    fields = {f.name: f for f in dataclasses.fields(BodyMotion) if not f.name.startswith("_")
              and f.name != "seed"}
    kw = {}
    for item in items:
        key, sep, val = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or key not in fields:
            raise InputError(f"expected FIELD=VALUE with FIELD one of {sorted(fields)}",
                             field="--body-set", value=item)
        try:
            nums = [float(x) for x in val.split(",")]
        except ValueError:
            raise InputError("not a number (or comma-separated numbers)", field="--body-set",
                             value=item) from None
        if isinstance(fields[key].default, tuple):
            if len(nums) != 2:
                raise InputError("expected two numbers LOW,HIGH", field="--body-set",
                                 value=item)
            kw[key] = tuple(nums)
        elif key in ("tones", "slip_tones"):
            kw[key] = int(nums[0])
        else:
            kw[key] = nums[0]
    try:
        return BodyMotion(seed=int(seed), **kw)
    except ValueError as e:
        raise InputError(str(e), field="--body-set", value=items) from None


def _simulate_drive(args):
    import math

    from .sim.drive import write_simulated_drive
    from .sim.imu import PRESETS
    from .sim.trajectory import SCENARIOS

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
              ("--ldv-dropout-rate", 0.0 if args.ldv_dropout_rate is None
               else args.ldv_dropout_rate, 0.0, 100.0),
              ("--ldv-gm-noise", 0.0 if args.ldv_gm_noise is None else args.ldv_gm_noise,
               0.0, 1.0),
              ("--ldv-gm-tau", 1.0 if args.ldv_gm_tau is None else args.ldv_gm_tau, 1e-3, 1e6),
              ("--latency", 0.0 if args.latency is None else args.latency, -1.0, 1.0),
              ("--latency-nominal", 0.0 if args.latency_nominal is None
               else args.latency_nominal, -1.0, 1.0),
              ("--ldv-dropout-mean", args.ldv_dropout_mean, 1e-6, 1e6),
              ("--wavelength-nm", args.wavelength_nm, 100.0, 20_000.0),
              ("--beam-angle-deg", args.beam_angle_deg, 0.0, 89.9),
              ("--gnss-sigma", args.gnss_sigma, 0.0, 1e4),
              ("--gnss-walk", args.gnss_walk, 0.0, 1e4),
              ("--init-position-sigma", args.init_position_sigma, 0.0, 1e4))
    for name, val, lo, hi in checks:
        if not (math.isfinite(val) and lo <= val <= hi):
            raise InputError(f"must be in [{lo:g}, {hi:g}]", field=name, value=val)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError("must be positive", field="--duration", value=args.duration)
    overrides = _parse_imu_set(args.imu_set)
    for name, arm in (("--lever-arm", args.lever_arm),
                      ("--lever-arm-nominal", args.lever_arm_nominal)):
        if arm is not None and not all(math.isfinite(x) and abs(x) <= 30.0 for x in arm):
            raise InputError("each component must be finite and within 30 m", field=name,
                             value=arm)
    drops = None if args.ldv_dropout is None else [_parse_dropout(x) for x in args.ldv_dropout]
    body = _parse_body_set(args.body_set, args.seed)
    from pathlib import Path
    if Path(args.output).is_dir():
        raise InputError("is a folder, expected a drive file name", path=args.output,
                         field="-o/--output")
    writer = write_simulated_drive
    if args.raw is not None:  # E2E hook: raw ADC captures (nav.sim.raw)
        from .sim.raw import raw_drive_writer
        writer = raw_drive_writer(args.raw)
    try:
        drive = writer(
            args.output, progress=True, scenario=args.scenario, imu=args.imu,
            imu_overrides=overrides, imu_rate_hz=args.imu_rate, seed=args.seed,
            duration_s=args.duration, truth_rate_hz=args.truth_rate, ldv_rate_hz=args.ldv_rate,
            ldv_noise=args.ldv_noise, ldv_noise_floor_mps=args.ldv_noise_floor,
            ldv_scale_error=args.ldv_scale_error, ldv_mount_yaw_deg=args.ldv_mount_yaw_deg,
            ldv_mount_pitch_deg=args.ldv_mount_pitch_deg,
            ldv_nominal_yaw_deg=args.ldv_nominal_yaw_deg,
            ldv_nominal_pitch_deg=args.ldv_nominal_pitch_deg,
            ldv_dropout_rate_hz=args.ldv_dropout_rate, ldv_dropout_mean_s=args.ldv_dropout_mean,
            ldv_dropouts=drops, ldv_gm_noise=args.ldv_gm_noise, ldv_gm_tau_s=args.ldv_gm_tau,
            vehicle=args.vehicle, body=body, lever_arm_m=args.lever_arm,
            lever_arm_nominal_m=args.lever_arm_nominal, latency_s=args.latency,
            latency_nominal_s=args.latency_nominal, janus=args.janus,
            wavelength_m=args.wavelength_nm * 1e-9, beam_angle_deg=args.beam_angle_deg,
            gnss_sigma_m=args.gnss_sigma, gnss_rate_hz=args.gnss_rate,
            gnss_walk_sigma_m=args.gnss_walk, start=tuple(args.start) if args.start else None,
            init_position_sigma_m=args.init_position_sigma)
    except ValueError as e:  # a bad combination of options (e.g. an ImuSpec value)
        if isinstance(e, InputError):
            raise
        raise InputError(str(e)) from None
    except OSError as e:
        raise InputError(f"cannot write the drive file ({e.__class__.__name__}: "
                         f"{e.strerror or e})", path=args.output, field="-o/--output") from None
    n = len(drive.imu_t)
    print(f"{args.output}: scenario {drive.attrs['scenario']}, {drive.attrs['duration_s']:g} s, "
          f"{n} IMU samples at {args.imu_rate:g} Hz ({args.imu}), "
          + (f"{len(drive.ldv_track)} LDV frames" if drive.ldv_track is not None else
             f"{len(drive.ldv_captures)} raw LDV captures")  # E2E hook (--raw)
          + (" (+ aft beam, Janus pair)" if drive.ldv_aft_track is not None else "")
          + f", {len(drive.gnss_t)} GNSS fixes; stand-still {drive.init['static_s']:g} s; "
          f"vehicle {drive.attrs.get('vehicle', 'ideal')}")


# --- ldv calibrate road ----------------------------------------------------------------------
def _register_calibrate_road(calibrate):
    import inspect

    from nav.options import DEFAULT_IMU_SPEC
    from nav.road_calibration import calibrate_road

    # one source of defaults: the API function's signature
    D = {k: v.default for k, v in inspect.signature(calibrate_road).parameters.items()}
    p = calibrate.add_parser(
        "road", help="dynamic LDV calibration from a drive",
        description="Road calibration of the LDV scale factor and mount angles (nav."
        "road_calibration): analytic trajectory similarity of LDV dead reckoning against "
        "GNSS over segments, refined by the navigation filter with GNSS position updates "
        "(--method filter, default), or self-contained against the pure INS early in the "
        "drive (--method self, no GNSS). Writes the spec's calibration JSON.")
    p.add_argument("drive", help="drive file (HDF5: /imu, /ldv track, /init, /gnss)")
    p.add_argument("-o", "--output", required=True, help="calibration JSON to write")
    p.add_argument("--method", choices=("analytic", "filter", "self"), default=D["method"],
                   help="analytic segments vs GNSS, the navigation filter with GNSS positions, "
                   "or self-contained against the early pure INS (no GNSS)")
    p.add_argument("--gnss-sigma", type=float, default=None, metavar="M",
                   help="GNSS 1-sigma per axis, m (default: /gnss/sigma_m)")
    p.add_argument("--segment", type=float, default=D["segment_s"], metavar="S",
                   help="segment length of the analytic method, s")
    p.add_argument("--self-window", type=float, default=D["self_window_s"], metavar="S",
                   help="driving time used by --method self (segments of half of it), s")
    p.add_argument("--calibration", default=None, metavar="CAL.json",
                   help="prior calibration (e.g. from the bench) to start from")
    p.add_argument("--imu-spec", default=DEFAULT_IMU_SPEC, metavar="PRESET",
                   help="IMU preset for the filter tuning")
    p.add_argument("--plot", default=None, metavar="DIR",
                   help="write convergence and segment figures (PNG) here")
    declare_output(p, suffixes=(".json",), json_key="scale_error", what="calibration JSON")
    declare_output(p, "plot", kind="folder", what="figure folder")
    p.set_defaults(func=_cmd_calibrate_road)


def _cmd_calibrate_road(args):
    from nav.navigate import NavOptions
    from nav.road_calibration import calibrate_road_file

    opts = NavOptions(tuning=_tuning_for(args.imu_spec))
    res = calibrate_road_file(args.drive, args.output, plot_dir=args.plot,
                              calibration_path=args.calibration, method=args.method,
                              gnss_sigma_m=args.gnss_sigma, segment_s=args.segment,
                              self_window_s=args.self_window, self_segment_s=args.self_window / 2,
                              options=opts, progress=True)
    c = res.calibration
    s = c.sigmas
    print(f"road calibration ({res.method}): scale error {c.scale_error * 1e6:+.1f} +- "
          f"{s['scale_error'] * 1e6:.1f} ppm")
    print(f"  mount yaw   {c.mount_yaw_deg:+.6f} deg +- {s['mount_yaw_deg'] * 3600:.1f} arcsec")
    if c.mount_pitch_deg is not None:
        print(f"  mount pitch {c.mount_pitch_deg:+.6f} deg +- "
              f"{s['mount_pitch_deg'] * 3600:.1f} arcsec")
    else:
        print("  mount pitch not estimated (nominal kept)")
    t = res.truth
    if t:
        errs = [f"scale error {(c.scale_error - t['ldv_scale_error']) * 1e6:+.1f} ppm"]
        if "ldv_mount_yaw_true_deg" in t:
            errs.append(f"yaw {(c.mount_yaw_deg - t['ldv_mount_yaw_true_deg']) * 3600:+.1f} as")
        if c.mount_pitch_deg is not None and "ldv_mount_pitch_true_deg" in t:
            d = (c.mount_pitch_deg - t["ldv_mount_pitch_true_deg"]) * 3600
            errs.append(f"pitch {d:+.1f} as")
        print("  error against truth: " + ", ".join(errs))
    print(f"written {args.output}")
    from ldvsig.ldv_params import warn_weak

    warn_weak(c, prog="ldv calibrate road")


# --- ldv demo --------------------------------------------------------------------------------
def _register_demo(sub):
    p = sub.add_parser(
        "demo", help="simulate, process, calibrate and navigate a short raw drive",
        description="The workbench end to end (nav.demo): simulate a short drive whose LDV "
        "recorded raw photodetector samples, process them into the velocity track, "
        "calibrate the LDV, navigate (pure INS and SINS/LDV) and write a report folder "
        "(markdown + PNG). Prints a summary and the report path; progress on stderr.")
    p.add_argument("-o", "--output", required=True, help="output folder (replaced when done)")
    p.add_argument("--quick", action="store_true",
                   help="reduced run: a 60 s drive at 1 MS/s (for tests)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="truncate the demo drive at S seconds (> 60: past the stand-still)")
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument("--keep-raw", action="store_true",
                   help="keep the raw drive and its captures in OUTPUT/raw (about 0.8 GB)")
    declare_output(p, kind="folder", what="demo folder")
    p.set_defaults(func=_cmd_demo)


def _cmd_demo(args):
    import dataclasses
    import math

    from .demo import DEMO, QUICK, run_demo, summary_text

    settings = QUICK if args.quick else DEMO
    if args.duration is not None:
        static = 30.0 if args.quick else 60.0
        if not (math.isfinite(args.duration) and args.duration > static + 5.0):
            raise InputError(f"must exceed the {static:g} s stand-still by at least 5 s",
                             field="--duration", value=args.duration)
        settings = dataclasses.replace(settings, duration_s=args.duration)
    result = run_demo(args.output, settings=settings, seed=args.seed, keep_raw=args.keep_raw,
                      progress=True)
    print(summary_text(result))


def _not_yet(args):
    raise InputError("this subcommand is not built yet")


# --- ldv batch -------------------------------------------------------------------------------
def _register_batch(sub):
    p = sub.add_parser(
        "batch", help="many captures, drives or sessions on a Dask cluster",
        description="Run ldv process, navigate or calibrate over many inputs on a Dask cluster "
        "(a local one, one worker per core, unless --scheduler names a running one). Outputs "
        "OUTDIR/NAME.h5 (process), NAME.nav.h5 (navigate), NAME.cal.json (calibrate), and "
        "OUTDIR/summary.csv and summary.md with a row per input. A bad input fails its own "
        "item; the rest completes (exit status 2 if any item failed).")
    kinds = p.add_subparsers(dest="batch_what", metavar="WHAT", required=True)
    helps = {"process": ("capture files (or drive files with raw captures) -> tracks",
                         "ldv process"),
             "navigate": ("drive files -> navigation results", "ldv navigate"),
             "calibrate": ("bench sessions (/bench) and drives -> calibration JSON",
                           "ldv calibrate bench|road")}
    for kind, (text, cmd) in helps.items():
        q = kinds.add_parser(kind, help=text, description=f"{text}, as {cmd} makes them.")
        q.add_argument("inputs", nargs="+", metavar="INPUT", help="input files")
        q.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                       help="output folder (created if absent)")
        q.add_argument("--options", default="", metavar="'OPTS'",
                       help=f"options of {cmd} for every item, quoted as one argument, e.g. "
                       f"--options='--mode ins+ldv --smooth' (default: none, its defaults)")
        q.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="address of a running Dask scheduler, tcp://HOST:8786 (default: "
                       "a local cluster)")
        q.add_argument("--workers", type=int, default=None,
                       help="workers of the local cluster (default: one per core)")
        q.add_argument("--resume", action="store_true",
                       help="skip inputs whose output is already done and valid")
        q.add_argument("--force", action="store_true",
                       help="redo inputs whose output is already there (replaces only "
                       "this batch's own outputs)")
        q.set_defaults(func=_cmd_batch)


def _cmd_batch(args):
    from .batch import check_batch, open_client, run_batch, split_options, write_summary

    options = split_options(args.options)
    if args.resume and args.force:
        raise InputError("--resume and --force exclude each other", field="--resume")
    check_batch(args.batch_what, args.inputs, args.output, options=options,
                resume=args.resume, force=args.force)
    with open_client(args.scheduler, n_workers=args.workers) as client:
        link = getattr(client, "dashboard_link", None)
        if link and getattr(client.cluster, "dashboard_link", None) is not None:
            print(f"ldv batch: Dask dashboard at {link}", file=sys.stderr)
        results = run_batch(args.batch_what, args.inputs, args.output, options=options,
                            client=client, resume=args.resume, force=args.force,
                            progress=sys.stderr.isatty())
    csv_path, _ = write_summary(results, args.output)
    failed = [r for r in results if r.status == "failed"]
    for r in failed:
        print(f"ldv batch: failed: {r.message}", file=sys.stderr)
    n_skip = sum(r.status == "skipped" for r in results)
    print(f"ldv batch {args.batch_what}: {len(results) - len(failed)} of {len(results)} done "
          f"({n_skip} already done), summary in {csv_path}", file=sys.stderr)
    return 2 if failed else 0


REGISTRARS = (ldvsig.cli.register, calib.cli.register, register, _register_live)


def build_parser():
    """The whole ``ldv`` argument parser (every subcommand)."""
    return ldvsig.cli.build_parser(REGISTRARS)


def main(argv=None):
    """Entry point of ``ldv``; returns through ``sys.exit`` with the exit status."""
    status = ldvsig.cli.run(sys.argv[1:] if argv is None else argv, list(REGISTRARS))
    sys.exit(status)


if __name__ == "__main__":
    main()
