"""``ldv demo``: the workbench's main job end to end, on a short simulated raw-ADC drive.

Steps (each timed; progress on stderr):

1. **Simulate** a drive with raw photodetector captures (:func:`nav.sim.raw.
   simulate_raw_drive`): the ``short`` scenario (60 s stand-still, 135 s of
   driving with turns, grades and stops, top speed 15 m/s), the seed's sensors
   (``paper`` IMU preset), GNSS at 5 m, the LDV at 1550 nm.  To keep the
   simulation short on a small machine the demo's LDV looks steeply down the
   road, theta = 87.5 deg, sampled at 2 MS/s: the Doppler line of the top
   speed sits at 0.85 MHz, the same fraction of Nyquist as 3.4 MHz at 80 deg
   and 10 MS/s, with a 0.5 % speckle line at -10 dB full-band SNR.
2. **Process** the captures through the ``ldvsig`` pipeline (streamed) into the
   50 Hz velocity track.
3. **Calibrate** on a *separate* drive (``calibration_drive.h5``: the same
   vehicle, IMU and LDV on another route, another seed; its LDV simulated as a
   track with the noise the demo drive's processing showed, to keep the demo
   short): road calibration against GNSS (``ldv calibrate road``), else a bench
   calibration of the same LDV.  The calibration is then *scored* on the demo
   drive, which it has never seen.  The navigation never uses GNSS.
4. **Navigate**: pure INS, SINS/LDV with the nominal LDV parameters, and
   SINS/LDV starting from the calibration.
5. **Report** (``report/``): spectrogram with the track, velocity, SNR and width
   (``ldvsig.plot``), trajectory map against truth, horizontal errors,
   attitude, scale and mount convergence (``nav.report``), ``summary.md``.

The output files appear only when complete (:func:`ldvsig.atomic.atomic_dir`; into an
existing folder they are moved one by one, nothing else there is touched).
It holds ``drive.h5`` (the drive with its processed track in /ldv, plus GNSS and
truth: ``ldv navigate DIR/drive.h5`` reproduces the runs), ``track.h5``,
``calibration_drive.h5`` and ``calibration.json`` (whose ``source`` names that file),
``nav_*.h5``, ``report/`` and ``README.md`` (with why each variant is better or worse);
the raw
captures (about 0.8 GB) are kept only with ``keep_raw`` (in ``raw/``).
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from ldvsig.errors import InputError

__all__ = ["DemoSettings", "DEMO", "QUICK", "DemoResult", "quick_trajectory", "run_demo",
           "summary_text"]


@dataclasses.dataclass(frozen=True)
class DemoSettings:
    """What the demo simulates (SI units; angles in deg).

    Attributes
    ----------
    scenario : str
        Built-in scenario name, or ``"quick"`` (:func:`quick_trajectory`).
    duration_s : float or None
        Truncate the scenario, s.
    sample_rate_hz, beam_angle_deg, capture_s : float
        ADC rate (Hz), beam angle (deg), length of each capture file (s).
    snr_db, rel_width : float
        Full-band SNR (dB) and relative speckle line width of the captures.
    imu : str
        IMU preset.
    gnss_sigma_m : float
        GNSS 1-sigma per axis, m (for the road calibration and the report only).
    ldv_scale_error, ldv_mount_yaw_deg, ldv_mount_pitch_deg : float
        The LDV's true errors (dimensionless, deg).
    workers : int
        Capture files simulated in parallel processes (1: in this process; the
        simulator's kernel is already multi-threaded, so more helps only on idle cores).
    calibration_scenario, calibration_duration_s : str, float
        The separate calibration drive (same vehicle, IMU and LDV, another route and
        seed): the calibration is made there and scored on the demo drive.
    """

    scenario: str = "short"
    duration_s: float | None = None
    sample_rate_hz: float = 2e6
    beam_angle_deg: float = 87.5
    capture_s: float = 30.0
    snr_db: float = -10.0
    rel_width: float = 0.005
    imu: str = "paper"
    gnss_sigma_m: float = 5.0
    ldv_scale_error: float = 0.002
    ldv_mount_yaw_deg: float = 0.3
    ldv_mount_pitch_deg: float = 0.2
    workers: int = 1
    calibration_scenario: str = "city"
    calibration_duration_s: float = 420.0


#: The demo's default settings (about 3 minutes of drive).
DEMO = DemoSettings()
#: A reduced demo for tests (60 s drive at 1 MS/s).
QUICK = DemoSettings(scenario="quick", sample_rate_hz=1e6, beam_angle_deg=88.0, capture_s=20.0,
                     calibration_duration_s=240.0)


@dataclasses.dataclass(frozen=True)
class DemoResult:
    """What :func:`run_demo` produced.

    Attributes
    ----------
    out_dir : pathlib.Path
        The output folder.
    settings : DemoSettings
    summaries : dict
        ``label -> nav.report.NavSummary`` of each navigation run.
    calibration : ldvsig.ldv_params.Calibration or None
    calibration_method : str
    track_stats : dict
        Frames, valid fraction, RMS relative velocity error against truth, median
        reported relative sigma.
    timings_s : dict
        Wall time of each stage, s (and ``total``).
    drive_s : float
        Length of the simulated drive, s.
    files : list of str
        Files written, relative to ``out_dir``.
    verdicts : list of str
        Why each variant is better or worse than the one it is compared with.
    """

    out_dir: Path
    settings: DemoSettings
    summaries: dict
    calibration: object
    calibration_method: str
    track_stats: dict
    timings_s: dict
    drive_s: float
    files: list
    verdicts: list = dataclasses.field(default_factory=list)


def quick_trajectory(*, start=None):
    """A 60 s trajectory for quick runs: 30 s stand-still, then up to 8 m/s, a turn, a stop.

    Returns
    -------
    nav.sim.trajectory.Trajectory
    """
    from .sim.trajectory import DEFAULT_START, ScenarioBuilder

    b = ScenarioBuilder(heading_deg=45.0, start=start or DEFAULT_START)
    b.stand(30)
    b.speed_to(8.0, accel_mps2=2.0)
    b.turn(30.0, rate_dps=8.0, entry_s=2)
    b.cruise(6)
    b.speed_to(0.0, accel_mps2=2.0)
    b.stand(2)
    return b.build("quick")


def _stage(timings, name, progress):
    class _T:
        def __enter__(self):
            from ldvsig.atomic import raise_if_stopped
            from ldvsig.progress import status_enabled

            raise_if_stopped()        # a stop signal swallowed by a finaliser ends here

            if progress and status_enabled():         # not with ldv --quiet
                print(f"ldv demo: {name} ...", file=sys.stderr, flush=True)
            self.t = time.perf_counter()
            return self

        def __exit__(self, *exc):
            timings[name] = time.perf_counter() - self.t
            return False

    return _T()


def _track_stats(track, drive):
    """Valid fraction and relative velocity error of a processed track against the truth."""
    from .sim.drive import ldv_speed_profile

    stats = {"frames": int(len(track)), "valid_fraction": float(np.mean(track.valid))
             if len(track) else 0.0}
    traj = _traj_of(drive)
    if traj is None:
        return stats
    x, w = np.polynomial.legendre.leggauss(8)
    dt = 1.0 / track.rate_hz
    nodes = (track.t - 0.5 * dt)[:, None] + 0.5 * dt * (1.0 + x[None, :])
    e = float(drive.truth_attrs.get("ldv_scale_error", 0.0))
    v_true = ldv_speed_profile(traj, nodes, scale_error=e) @ (0.5 * w)
    ok = track.valid & (v_true > 1.0)
    moving = v_true > 1.0
    if np.any(ok):
        rel = (track.velocity_mps[ok] - v_true[ok]) / v_true[ok]
        stats["rms_rel_error"] = float(np.sqrt(np.mean(rel ** 2)))
        stats["median_rel_sigma"] = float(np.median(track.velocity_sigma_mps[ok] / v_true[ok]))
        stats["valid_while_moving"] = float(ok.sum() / max(moving.sum(), 1))
    return stats


def _truth_speed(track, drive):
    """(t, true frame-mean reading (1 + e) s) of the LDV on a simulated drive, or None."""
    from .sim.drive import ldv_speed_profile

    traj = _traj_of(drive)
    if traj is None or not len(track):
        return None
    x, w = np.polynomial.legendre.leggauss(8)
    dt = 1.0 / track.rate_hz
    nodes = (track.t - 0.5 * dt)[:, None] + 0.5 * dt * (1.0 + x[None, :])
    e = float(drive.truth_attrs.get("ldv_scale_error", 0.0))
    return track.t, ldv_speed_profile(traj, nodes, scale_error=e) @ (0.5 * w)


def _traj_of(drive):
    from .sim.drive import trajectory_of

    if drive.attrs.get("scenario") == "quick":
        init = drive.init
        traj = quick_trajectory(start=(init["lat_deg"], init["lon_deg"], init["height_m"]))
        return traj
    try:
        return trajectory_of(drive)
    except ValueError:
        return None


def _calibration_drive(path, settings, seed, stats):
    """The separate calibration drive: same vehicle, IMU and LDV errors, another route.

    Its LDV is simulated as a track (:mod:`nav.sim.drive`) whose relative noise is the
    one measured on the demo drive's processed raw track (``stats["rms_rel_error"]``).
    """
    from .sim.drive import write_simulated_drive

    noise = float(stats.get("rms_rel_error") or 1e-3)
    return write_simulated_drive(
        path, scenario=settings.calibration_scenario, seed=int(seed) + 1000,
        duration_s=settings.calibration_duration_s, imu=settings.imu,
        ldv_scale_error=settings.ldv_scale_error, ldv_mount_yaw_deg=settings.ldv_mount_yaw_deg,
        ldv_mount_pitch_deg=settings.ldv_mount_pitch_deg,
        beam_angle_deg=settings.beam_angle_deg, gnss_sigma_m=settings.gnss_sigma_m,
        ldv_noise=noise)


def _calibrate(drive, track, settings, seed, options, progress):
    """Road calibration against GNSS when available, else a bench calibration of the LDV.

    Returns (calibration, method description, road result or None).
    """
    try:  # CALIB's road calibration (needs GNSS; the navigation never uses it)
        from .road_calibration import calibrate_road
    except ImportError:  # pragma: no cover - that part not installed
        calibrate_road = None
    note = ""
    if calibrate_road is not None and drive.gnss_t is not None:
        t_drive = float(drive.imu_t[-1] - drive.imu_t[0]) - float(drive.init["static_s"])
        try:
            res = calibrate_road(drive, method="filter", segment_s=max(t_drive, 10.0),
                                 min_distance_m=100.0, options=options, progress=progress)
            return res.calibration, ("road (analytic trajectory similarity, refined by the "
                                     "filter with GNSS positions)"), res
        except InputError as e:
            note = f"; road calibration not possible: {e}"
    from calib.bench import calibrate_bench
    from calib.simulate import simulate_bench

    noise = max(float(np.nanmedian(track.velocity_sigma_mps[track.valid] /
                                   np.abs(track.velocity_mps[track.valid])))
                if np.any(track.valid) else 1e-3, 1e-4)
    sim = simulate_bench(profile="plateaus", duration_s=120.0,
                         scale_error=settings.ldv_scale_error, noise=noise, wavelength_m=1.55e-6,
                         beam_angle_deg=settings.beam_angle_deg, seed=seed + 101,
                         v_min_mps=1.0, v_max_mps=15.0)
    res = calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, seed=seed,
                          source="ldv demo: simulated bench session")
    return res.calibration, "bench (simulated wheel session of the same LDV)" + note, None


def run_demo(out_dir, *, settings=None, quick=False, seed=1, keep_raw=False, progress=False):
    """Simulate, process, calibrate, navigate and report a short raw-ADC drive.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Output folder (replaced only when complete).
    settings : DemoSettings, optional
        Default :data:`DEMO` (or :data:`QUICK` with ``quick=True``).
    quick : bool
        Use the reduced settings (a 60 s drive at 1 MS/s) unless ``settings`` is given.
    seed : int
        Seed of every random stream.
    keep_raw : bool
        Keep the raw drive and its captures in ``raw/``.
    progress : bool
        Stage messages and progress bars on stderr.

    Returns
    -------
    DemoResult
    """
    from ldvsig.atomic import atomic_dir
    from ldvsig.ldv_params import save_calibration
    from ldvsig.plot import capture_spectrogram, plot_track, save_figure
    from ldvsig.track import save_track

    from . import report as nav_report
    from .drive import load_drive, write_drive
    from .navigate import NavOptions, navigate, tuning_from_imu_spec
    from .raw_ldv import track_from_captures, with_track
    from .result import save_nav
    from .sim.imu import imu_preset
    from .sim.raw import simulate_raw_drive

    s = settings or (QUICK if quick else DEMO)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("exists and is not a folder", path=out_dir, field="--output")
    timings = {}
    t_all = time.perf_counter()
    files = []
    with atomic_dir(out_dir) as tmp:
        tmp = Path(tmp)
        raw_dir = tmp / "raw"
        raw_dir.mkdir()
        raw_path = raw_dir / "drive.h5"
        with _stage(timings, "simulate", progress):
            scen = quick_trajectory() if s.scenario == "quick" else s.scenario
            simulate_raw_drive(raw_path, scenario=scen, duration_s=s.duration_s,
                               sample_rate_hz=s.sample_rate_hz, capture_s=s.capture_s,
                               rel_width=s.rel_width, snr_db=s.snr_db, seed=seed, imu=s.imu,
                               beam_angle_deg=s.beam_angle_deg, gnss_sigma_m=s.gnss_sigma_m,
                               ldv_scale_error=s.ldv_scale_error,
                               ldv_mount_yaw_deg=s.ldv_mount_yaw_deg,
                               ldv_mount_pitch_deg=s.ldv_mount_pitch_deg, workers=s.workers,
                               progress=progress)
            raw = load_drive(raw_path, parts="all")
        with _stage(timings, "process", progress):
            track = track_from_captures(raw, progress=progress)
            save_track(tmp / "track.h5", track)
            drive = with_track(raw, track)
            write_drive(tmp / "drive.h5", dataclasses.replace(drive, path=None))
            files += ["drive.h5", "track.h5"]
        stats = _track_stats(track, raw)
        # the filter tuned for the IMU's datasheet, as `ldv navigate --imu-spec` does
        tuning = tuning_from_imu_spec(imu_preset(s.imu))
        with _stage(timings, "calibrate", progress):
            # calibrate on another drive of the same vehicle and LDV, score on this one
            cal_drive = _calibration_drive(tmp / "calibration_drive.h5", s, seed, stats)
            cal, cal_method, road = _calibrate(cal_drive, cal_drive.ldv_track, s, seed,
                                               NavOptions(mode="ins+ldv", tuning=tuning),
                                               progress)
            # name the file as it will be once the folder is published (not the temporary)
            final_cal_drive = Path(out_dir).resolve() / "calibration_drive.h5"
            cal = dataclasses.replace(cal, source=str(final_cal_drive) if road is not None
                                      else cal.source)
            save_calibration(tmp / "calibration.json", cal)
            files += ["calibration.json", "calibration_drive.h5"]
        runs = [("ins", "pure INS", NavOptions(mode="ins", tuning=tuning), None),
                ("ldv", "SINS/LDV nominal", NavOptions(mode="ins+ldv", tuning=tuning), None),
                ("ldv_cal", "SINS/LDV calibrated", NavOptions(mode="ins+ldv", tuning=tuning),
                 cal)]
        nav_paths, labels, nav_results = [], [], {}
        with _stage(timings, "navigate", progress):
            for key, label, opts, c in runs:
                nr = navigate(drive, options=opts, calibration=c, progress=progress)
                nav_results[label] = nr.result
                p = tmp / f"nav_{key}.h5"
                save_nav(p, nr.result)
                nav_paths.append(p)
                labels.append(label)
                files.append(p.name)
        with _stage(timings, "report", progress):
            rep = tmp / "report"
            summaries = nav_report.make_report([str(p) for p in nav_paths], rep,
                                               drive_path=str(tmp / "drive.h5"), labels=labels)
            # spectrogram of the driving part of the record, with the track over it
            t_move = float(raw.init["static_s"])
            caps = [c for c in raw.ldv_captures if c.end_time_s > t_move + 1.0][:2] or \
                raw.ldv_captures[-1:]
            spec = _spectrogram(caps, track, capture_spectrogram)
            sel = (track.t >= caps[0].start_time_s) & (track.t <= caps[-1].end_time_s)
            fig = plot_track(_sub_track(track, sel), spectrogram=spec,
                             truth=_truth_speed(_sub_track(track, sel), raw),
                             title=f"LDV record {caps[0].start_time_s:g}-"
                             f"{caps[-1].end_time_s:g} s: spectrogram and track")
            save_figure(fig, rep / "spectrogram_track.png", dpi=100)
            fig = plot_track(track, title="LDV velocity track (whole drive)",
                             truth=_truth_speed(track, raw))
            save_figure(fig, rep / "velocity.png", dpi=100)
            if road is not None:
                from .road_calibration import save_road_plots

                save_road_plots(road, rep)
            md = rep / "summary.md"          # name the final folder, not the temporary one
            md.write_text(md.read_text().replace(str(tmp), str(out_dir)))
            _publish_mode(rep)
            files += [f"report/{f.name}" for f in sorted(rep.iterdir())]
        if not keep_raw:
            shutil.rmtree(raw_dir)
        else:
            files += ["raw/drive.h5", "raw/drive.ldv/"]
        timings["total"] = time.perf_counter() - t_all
        summ = dict(zip(labels, summaries, strict=True))
        result = DemoResult(out_dir=out_dir, settings=s, summaries=summ, calibration=cal,
                            calibration_method=cal_method, track_stats=stats,
                            timings_s=dict(timings), drive_s=float(raw.imu_t[-1]),
                            files=sorted(files),
                            verdicts=verdicts(summ, nav_results, cal, s, raw))
        (tmp / "README.md").write_text(_readme(result, raw))
        _publish_mode(tmp)
        result.files.insert(0, "README.md")
    return result


def _final_h_sigma(nav):
    """The filter's horizontal 1-sigma of the drift since the start, m (the initial
    position sigma, common to every run of a drive, taken out)."""
    ps = (nav.extra or {}).get("pos_sigma_m")
    if ps is None:
        return math.nan
    h = np.hypot(ps[:, 0], ps[:, 1])
    return float(math.sqrt(max(h[-1] ** 2 - h[0] ** 2, 0.0)))


def _converged_s(nav, t_move, key="ldv_scale_error"):
    """Driving time until the online estimate's sigma is within 2x its final value, s."""
    sg = getattr(nav, key + "_sigma", None)
    if sg is None or not np.isfinite(sg[-1]):
        return math.nan
    ok = np.flatnonzero((sg <= 2.0 * sg[-1]) & (nav.t >= t_move))
    return float(nav.t[ok[0]] - t_move) if ok.size else math.nan


def verdicts(summaries, navs, cal, settings, drive):
    """Why each variant is better or worse, from the numbers of this run.

    Parameters
    ----------
    summaries : dict
        ``label -> NavSummary`` (errors against the truth).
    navs : dict
        ``label -> NavResult`` (the filter's own sigmas and online estimates).
    cal : ldvsig.ldv_params.Calibration or None
        The calibration made on the calibration drive.
    settings : DemoSettings
        The true LDV errors.
    drive : nav.drive.Drive
        The scored drive (stand-still length).

    Returns
    -------
    list of str
    """
    out = []
    ins, nom, calr = "pure INS", "SINS/LDV nominal", "SINS/LDV calibrated"
    t_move = float(drive.imu_t[0]) + float(drive.init["static_s"])
    drive_s = float(drive.imu_t[-1]) - t_move
    si, sn, sc = (summaries.get(k) for k in (ins, nom, calr))
    if si is not None and sn is not None and si.final_error_m and sn.final_error_m:
        out.append(
            f"SINS/LDV (nominal) ends {si.final_error_m / max(sn.final_error_m, 1e-9):.0f}x "
            f"closer than pure INS ({sn.final_error_m:.2f} m against {si.final_error_m:.1f} m "
            f"after {drive_s:.0f} s of driving): pure INS integrates its gyro and "
            "accelerometer biases without bound (error growing like t^2 to t^3), while the "
            "LDV's velocity holds the drift to dead-reckoning errors, which grow only with "
            "the distance, in proportion to the residual scale and heading errors.")
    if sn is None or sc is None or sn.final_error_m is None or sc.final_error_m is None:
        return out
    d = sc.final_error_m - sn.final_error_m
    sig = math.hypot(_final_h_sigma(navs[nom]), _final_h_sigma(navs[calr]))
    conv = _converged_s(navs[nom], t_move)
    cal_txt = ""
    if cal is not None:
        sg = cal.sigmas or {}
        de = (cal.scale_error - settings.ldv_scale_error) * 1e6
        dy = ((cal.mount_yaw_deg or 0.0) - settings.ldv_mount_yaw_deg) * 3600
        cal_txt = (f"the calibration (from the separate calibration drive) is off the truth by "
                   f"{de:+.0f} ppm in scale (its sigma {sg.get('scale_error', math.nan) * 1e6:.0f}"
                   f") and {dy:+.0f} arcsec in mount yaw (sigma "
                   f"{sg.get('mount_yaw_deg', math.nan) * 3600:.0f})")
    head = (f"SINS/LDV calibrated ends at {sc.final_error_m:.2f} m, nominal at "
            f"{sn.final_error_m:.2f} m (max {sc.max_error_m:.2f} against {sn.max_error_m:.2f} m)")
    nv = navs[nom]
    s0 = (float(nv.ldv_scale_error_sigma[0]) * 1e6 if nv.ldv_scale_error_sigma is not None
          else math.nan)
    y0 = (math.degrees(float(nv.ldv_mount_yaw_rad_sigma[0])) if nv.ldv_mount_yaw_rad_sigma
          is not None else math.nan)
    s1 = (float(nv.ldv_scale_error_sigma[-1]) * 1e6 if nv.ldv_scale_error_sigma is not None
          else math.nan)
    learned = math.isfinite(conv) and not s1 > 0.5 * s0
    if learned:
        learn = (f"the nominal run starts from the nominal scale and mount (1-sigma {s0:.0f} "
                 f"ppm and {y0:.2g} deg) and learns them online from the LDV and ZUPTs: its "
                 f"scale sigma is within 2x of its final value after {conv:.0f} s of driving")
        close = "so the prior calibration matters mainly before that"
    else:
        learn = (f"the nominal run starts from the nominal scale and mount (1-sigma {s0:.0f} "
                 f"ppm and {y0:.2g} deg); with one beam the scale cannot be told apart from "
                 f"the mount pitch relative to the motion (the beam model reads their "
                 f"product), so its scale sigma stays at {s1:.0f} ppm")
        close = ("while the navigation needs only that product, which the LDV and the "
                 "inertial solution observe on the move")
    if not math.isfinite(sig) or abs(d) <= sig:
        out.append(f"{head}: the difference, {d:+.2f} m, lies within the filter's own "
                   f"1-sigma of the drift ({sig:.2f} m), so on this drive neither is "
                   f"significantly better. "
                   f"Why so close: {learn}, {close}; {cal_txt}." if cal_txt else
                   f"{head}: not significant ({learn}).")
    elif d < 0:
        out.append(f"{head}: calibrated is better by {-d:.2f} m (more than the filter's "
                   f"1-sigma {sig:.2f} m). It starts with the scale and mount nearly known "
                   f"({cal_txt}), so its dead reckoning is right from the first metre, while "
                   f"{learn} and carries the error made before.")
    else:
        out.append(f"{head}: calibrated is worse by {d:.2f} m (more than the filter's 1-sigma "
                   f"{sig:.2f} m). Why: {cal_txt}; the filter takes the calibration's small "
                   f"sigma as its prior and so corrects the remaining error only slowly, "
                   f"whereas {learn}.")
    return out


def _publish_mode(folder):
    """Give a folder made by ``tempfile.mkdtemp`` (mode 0700) the usual umask mode."""
    import os

    mask = os.umask(0)
    os.umask(mask)
    os.chmod(folder, 0o777 & ~mask)


def _sub_track(track, sel):
    return dataclasses.replace(track, t=track.t[sel], velocity_mps=track.velocity_mps[sel],
                               valid=track.valid[sel], f_doppler_hz=track.f_doppler_hz[sel],
                               snr_db=track.snr_db[sel], width_hz=track.width_hz[sel],
                               velocity_sigma_mps=track.velocity_sigma_mps[sel])


def _spectrogram(caps, track, capture_spectrogram):
    """Spectrogram over a few captures (columns joined in time order)."""
    from ldvsig.plot import Spectrogram

    parts = [capture_spectrogram(c.path, group=c.group, track=track, max_columns=400)
             for c in caps]
    return Spectrogram(t=np.concatenate([p.t for p in parts]), freqs_hz=parts[0].freqs_hz,
                       psd=np.concatenate([p.psd for p in parts], axis=0))


def _fmt(v, spec):
    return "-" if v is None or not (isinstance(v, float | int) and math.isfinite(v)) \
        else format(v, spec)


def summary_text(result):
    """A short plain-text summary of a demo run (what ``ldv demo`` prints)."""
    s = result.settings
    st = result.track_stats
    lines = [f"ldv demo: {result.drive_s:.0f} s drive ({s.scenario}), raw LDV at "
             f"{s.sample_rate_hz / 1e6:g} MS/s, theta {s.beam_angle_deg:g} deg, "
             f"SNR {s.snr_db:g} dB",
             f"  track: {st['frames']} frames, {100 * st.get('valid_while_moving', 0):.1f} % "
             f"valid while moving, velocity error {100 * st.get('rms_rel_error', math.nan):.3f} "
             f"% rms (reported sigma {100 * st.get('median_rel_sigma', math.nan):.3f} %)"]
    if result.calibration is not None:
        lines.append(f"  calibration: {_cal_text(result)}")
    for label, sm in result.summaries.items():
        lines.append(f"  {label:22s} max horizontal error {_fmt(sm.max_error_m, '8.2f')} m, "
                     f"final {_fmt(sm.final_error_m, '8.2f')} m "
                     f"({_fmt(sm.final_error_pct, '.3f')} % of {sm.distance_m:.0f} m)")
    for v in result.verdicts:
        lines.append(f"  why: {v}")
    tm = result.timings_s
    lines.append("  wall time " + ", ".join(f"{k} {v:.1f} s" for k, v in tm.items()))
    lines.append(f"  report: {result.out_dir / 'README.md'}")
    return "\n".join(lines)


def _cal_text(result):
    """One line: the calibration against the true values (scale ppm, mount arcsec)."""
    cal, s = result.calibration, result.settings
    sig = cal.sigmas or {}

    def pm(key, scale, fmt):
        return f" +- {format(sig[key] * scale, fmt)}" if key in sig else ""

    out = (f"{result.calibration_method}: scale error {1e6 * cal.scale_error:.0f}"
           f"{pm('scale_error', 1e6, '.0f')} ppm (true {1e6 * s.ldv_scale_error:.0f})")
    for name, key, true in (("mount yaw", "mount_yaw_deg", s.ldv_mount_yaw_deg),
                            ("mount pitch", "mount_pitch_deg", s.ldv_mount_pitch_deg)):
        v = getattr(cal, key)
        if v is not None:
            out += (f", {name} {3600 * v:.0f}{pm(key, 3600, '.0f')} arcsec "
                    f"(true {3600 * true:.0f})")
    return out


def _readme(result, raw):
    s = result.settings
    st = result.track_stats
    rows = ["| run | max horizontal error (m) | RMS (m) | final (m) | final % of distance |",
            "|---|---|---|---|---|"]
    for label, sm in result.summaries.items():
        rows.append(f"| {label} | {_fmt(sm.max_error_m, '.2f')} | {_fmt(sm.rms_error_m, '.2f')} "
                    f"| {_fmt(sm.final_error_m, '.2f')} | {_fmt(sm.final_error_pct, '.3f')} |")
    cal_line = "none" if result.calibration is None else _cal_text(result)
    tm = ", ".join(f"{k} {v:.1f} s" for k, v in result.timings_s.items())
    order = ("spectrogram_track", "velocity", "map", "horizontal_error", "ldv_calibration",
             "road_convergence", "road_segments", "attitude", "attitude_error")
    figs = sorted((f for f in result.files if f.startswith("report/") and f.endswith(".png")),
                  key=lambda f: (order.index(Path(f).stem) if Path(f).stem in order else 99, f))
    md = [
        "# ldv demo", "",
        f"A {result.drive_s:.0f} s simulated drive (`{s.scenario}` scenario, `{s.imu}` IMU, "
        f"GNSS {s.gnss_sigma_m:g} m) whose LDV recorded raw photodetector samples: "
        f"{len(raw.ldv_captures)} capture files at {s.sample_rate_hz / 1e6:g} MS/s, 1550 nm, "
        f"beam angle {s.beam_angle_deg:g} deg, speckle line {100 * s.rel_width:g} % wide, "
        f"SNR {s.snr_db:g} dB over the full band.", "",
        "## Steps", "",
        "1. simulate the raw drive (`ldv simulate drive --raw`)",
        f"2. process the captures into the 50 Hz track (`ldv process`): {st['frames']} frames, "
        f"{100 * st.get('valid_while_moving', 0):.1f} % valid while moving, velocity error "
        f"{100 * st.get('rms_rel_error', math.nan):.3f} % rms against the truth (reported "
        f"sigma {100 * st.get('median_rel_sigma', math.nan):.3f} %)",
        f"3. calibrate on a separate drive (`calibration_drive.h5`: the same vehicle, IMU "
        f"and LDV on another route, `{s.calibration_scenario}` scenario, "
        f"{s.calibration_duration_s:g} s; its LDV simulated as a track with the noise "
        f"measured in step 2), scored below on this drive, which it has never seen: "
        f"{cal_line}",
        "4. navigate (`ldv navigate`): pure INS, SINS/LDV from the nominal LDV parameters, "
        "SINS/LDV from the calibration; the navigation reads only /imu, /ldv and /init",
        "5. report (`ldv report`): [report/summary.md](report/summary.md)", "",
        "## Results (horizontal position against the truth)", "", *rows, "",
        "## Why each variant is better or worse", "",
        *[f"- {v}" for v in result.verdicts], "",
        f"Wall time: {tm}.", "",
        "## Figures", "", *[f"![{Path(f).stem}]({f})" for f in figs], "",
        "## Files", "", *[f"- `{f}`" for f in result.files], ""]
    return "\n".join(md)
