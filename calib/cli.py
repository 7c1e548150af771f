"""``ldv calibrate bench`` and ``ldv simulate bench``."""

from __future__ import annotations

import math

from ldvsig.cli import H5, SUPPRESS, declare_output, nm_to_m, positive
from ldvsig.errors import InputError

__all__ = ["register"]


def register(sub, groups):
    """Add the ``calib`` subcommands to the ``ldv`` parser."""
    _register_calibrate_bench(groups["calibrate"])
    _register_simulate_bench(groups["simulate"])


def _time_offset_arg(text):
    if text == "auto":
        return "auto"
    try:
        v = float(text)
    except ValueError:
        raise InputError("must be 'auto' or a number of seconds", field="--time-offset",
                         value=text) from None
    if not math.isfinite(v):
        raise InputError("must be finite", field="--time-offset", value=text)
    return v


# --- ldv calibrate bench ---------------------------------------------------------------------
def _register_calibrate_bench(calibrate):
    p = calibrate.add_parser(
        "bench", help="calibrate the LDV's scale factor against a bench reference",
        description="Bench calibration: time offset by cross-correlation, scale factor (and "
        "frequency offset) by robust weighted least squares, per-plateau linearity, "
        "covariance and block-bootstrap uncertainty. Writes the spec's calibration JSON.")
    p.add_argument("session", help="bench session file (HDF5: /bench/t, /bench/reference_mps, "
                   "/ldv track or /ldv/captures)")
    p.add_argument("-o", "--output", required=True, help="calibration JSON to write")
    p.add_argument("--plot", metavar="DIR", help="write reference/residual figures (PNG) here")
    p.add_argument("--time-offset", default="auto", type=str,
                   help="'auto' (cross-correlation, default) or a fixed offset in s "
                   "(reference stamps late by this much)")
    p.add_argument("--frequency-offset", action="store_true",
                   help="also fit a frequency offset (needs several speeds)")
    p.add_argument("--loss", choices=("tukey", "huber", "ls"), default="tukey",
                   help="robust loss of the IRLS fit (default tukey)")
    p.add_argument("--bootstrap", type=int, default=200, metavar="N",
                   help="block-bootstrap replicates (default 200; 0: none)")
    p.add_argument("--max-lag", type=float, default=2.0, metavar="S",
                   help="largest time offset searched, s (default 2)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    declare_output(p, suffixes=(".json",), json_key="scale_error", what="calibration JSON")
    declare_output(p, "plot", kind="folder", what="figure folder")
    p.set_defaults(func=_calibrate_bench)


def _calibrate_bench(args):
    from ldvsig.ldv_params import save_calibration

    from .bench import calibrate_bench_file

    if args.bootstrap < 0:
        raise InputError("must be >= 0", field="--bootstrap", value=args.bootstrap)
    if not (math.isfinite(args.max_lag) and args.max_lag > 0):
        raise InputError("must be positive", field="--max-lag", value=args.max_lag)
    res, sess = calibrate_bench_file(args.session, time_offset=_time_offset_arg(args.time_offset),
                                     fit_offset=args.frequency_offset, loss=args.loss,
                                     n_bootstrap=args.bootstrap, max_lag_s=args.max_lag,
                                     seed=args.seed, progress=True)
    cal = res.calibration
    if args.plot:
        from .plot import save_bench_plots

        save_bench_plots(res, args.plot)
    save_calibration(args.output, cal)
    x = cal.extra
    print(f"scale error      {cal.scale_error * 1e6:+.2f} ppm  +- "
          f"{cal.sigmas['scale_error'] * 1e6:.2f} (covariance), "
          f"+- {(x['scale_error_sigma_bootstrap'] or float('nan')) * 1e6:.2f} (bootstrap)")
    print(f"scale factor     {cal.scale_factor_mps_per_hz:.9e} m/s/Hz  "
          f"(nominal {res.k0:.9e})")
    if args.frequency_offset:
        print(f"frequency offset {cal.frequency_offset_hz:+.3f} Hz  +- "
              f"{cal.sigmas['frequency_offset_hz']:.3f}")
    print(f"time offset      {x['time_offset_s'] * 1e3:+.3f} ms"
          + ("" if x["time_offset_observable"] else " (unobservable: constant speed)"))
    print(f"frames           {x['n_frames']} used, {x['n_rejected']} rejected; residual rms "
          f"{x['residual_rms_mps'] * 1e3:.3f} mm/s; linearity ({x['linearity_kind']}) max "
          f"{x['linearity_max_ppm']:.1f} ppm")
    if sess.truth and "scale_error" in sess.truth:
        err = cal.scale_error - float(sess.truth["scale_error"])
        print(f"truth            scale error {float(sess.truth['scale_error']) * 1e6:+.2f} ppm: "
              f"error {err * 1e6:+.2f} ppm = {err / cal.sigmas['scale_error']:+.2f} sigma")
    print(f"wrote {args.output}")
    from ldvsig.ldv_params import warn_weak

    warn_weak(cal, prog="ldv calibrate bench")
    return 0


# --- ldv simulate bench ----------------------------------------------------------------------
def _register_simulate_bench(simulate):
    p = simulate.add_parser(
        "bench", help="simulate a bench calibration session with known truth",
        description="A wheel/belt speed profile (plateaus or ramps) seen by an encoder "
        "(reference, late by --delay) and by the LDV (scale error, noise, dropouts, outliers), "
        "as a track or raw captures (--raw). Truth in /truth attributes.")
    p.add_argument("-o", "--output", required=True, help="session file to write (HDF5)")
    p.add_argument("--profile", choices=("plateaus", "ramp"), default="plateaus",
                   help="speed plateaus (scale only) or ramps (scale and time offset)")
    p.add_argument("--scale-error", type=float, default=0.002,
                   help="LDV reads (1 + e) times the true speed (default 0.002)")
    p.add_argument("--noise", type=float, default=0.001,
                   help="relative 1-sigma speed noise per frame (default 0.001)")
    p.add_argument("--delay", type=float, default=0.05,
                   help="reference time stamps late by this much, s (default 0.05)")
    p.add_argument("--dropouts", type=float, default=0.0,
                   help="fraction of invalid frames, in bursts (default 0)")
    p.add_argument("--outliers", type=float, default=0.0,
                   help="fraction of valid frames with gross errors (default 0)")
    p.add_argument("--frequency-offset", type=float, default=0.0, metavar="HZ",
                   help="frequency offset left in f_D, Hz (default 0)")
    p.add_argument("--duration", type=float, default=None,
                   help="session length, s (default 60; raw: 10)")
    p.add_argument("--rate", type=positive, default=50.0, help="LDV frame rate, Hz (track)")
    p.add_argument("--reference-rate", type=float, default=100.0, help="encoder rate, Hz")
    p.add_argument("--v-min", type=float, default=None, help="lowest speed, m/s")
    p.add_argument("--v-max", type=float, default=None, help="highest speed, m/s")
    p.add_argument("--wavelength", type=float, default=1.55e-6, help="m (default 1.55e-6)")
    p.add_argument("--wavelength-nm", dest="wavelength", type=nm_to_m, default=SUPPRESS,
                   help="the same in nm (as ldv simulate drive takes it)")
    p.add_argument("--beam-angle", "--beam-angle-deg", type=float, default=None,
                   help="deg (default 60; raw: 80 so that the Doppler band fits 2 MS/s)")
    p.add_argument("--raw", action="store_true",
                   help="LDV record as a raw ADC capture (ldvsig.simulate) instead of a track")
    p.add_argument("--sample-rate", type=float, default=None,
                   help="ADC rate of raw captures, Hz (default 2e6)")
    p.add_argument("--seed", type=int, default=1, help="random seed")
    declare_output(p, suffixes=H5, h5_group="bench", what="bench session file")
    p.set_defaults(func=_simulate_bench)


def _simulate_bench(args):
    from .simulate import simulate_bench_file

    kw = {"profile": args.profile, "scale_error": args.scale_error, "delay_s": args.delay,
          "dropouts": args.dropouts, "outliers": args.outliers,
          "frequency_offset_hz": args.frequency_offset, "wavelength_m": args.wavelength,
          "seed": args.seed, "reference_rate_hz": args.reference_rate}
    for name in ("delay", "scale_error", "frequency_offset", "wavelength"):
        v = getattr(args, name)
        if not math.isfinite(v):
            raise InputError("must be finite", field="--" + name.replace("_", "-"), value=v)
    if not args.wavelength > 0:
        raise InputError("must be positive", field="--wavelength", value=args.wavelength)
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise InputError("must be positive", field="--duration", value=args.duration)
        kw["duration_s"] = args.duration
    if args.beam_angle is not None:
        if not (0 <= args.beam_angle < 90):
            raise InputError("must be in [0, 90)", field="--beam-angle", value=args.beam_angle)
        kw["beam_angle_deg"] = args.beam_angle
    if args.v_min is not None:
        kw["v_min_mps"] = args.v_min
    if args.v_max is not None:
        kw["v_max_mps"] = args.v_max
    if args.raw:
        if args.sample_rate is not None:
            kw["sample_rate_hz"] = args.sample_rate
        if args.noise != 0.001:
            raise InputError("raw sessions take their noise from the speckle simulator, not "
                             "--noise", field="--noise", value=args.noise)
        if args.dropouts or args.outliers:
            raise InputError("dropouts/outliers apply to track sessions; raw captures have "
                             "their own speckle fading", field="--dropouts",
                             value=args.dropouts or args.outliers)
        kw.pop("dropouts")
        kw.pop("outliers")
    else:
        kw.update(noise=args.noise, rate_hz=args.rate)
    sim = simulate_bench_file(args.output, raw=args.raw, progress=True, **kw)
    tr = sim.truth
    what = (f"raw capture {tr['duration_s']:g} s at {tr['sample_rate_hz'] / 1e6:g} MS/s"
            if args.raw else f"track {tr['duration_s']:g} s at {tr['rate_hz']:g} Hz, "
            f"{tr['n_valid']} valid frames")
    print(f"wrote {args.output}: {args.profile} bench session, {what}; truth: scale error "
          f"{tr['scale_error']:g}, delay {tr['delay_s']:g} s")
    return 0
