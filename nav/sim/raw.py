"""Raw LDV captures of a simulated drive (``ldv simulate drive --raw``): synthesis.

A raw-ADC drive keeps the LDV's photodetector samples instead of a velocity
track: ``/ldv/captures/<name>`` are HDF5 external links to capture files
(``shared/spec/formats.md``, "Capture file") written beside the drive file in
``<drive stem>.ldv/``, one per ``capture_s`` seconds, in time order.
:mod:`nav.raw_ldv` processes them into a track.

Synthesis
---------
The LDV sees the surface move at the speed it would read: the forward beam's
point reading of the spec's beam model (:class:`nav.sim.ldv.BeamReading`: head
velocity with the lever arm, ``(1 + k)(u . v_L - tan(theta) w . v_L)`` with the
true mount), ``(1 + k) s(t)`` for the ideal vehicle; a capture sample time-stamped
t sees the surface at t - tau (the true latency).  Each capture is made by
:func:`ldvsig.simulate.write_simulated_capture` (Gaussian speckle line of relative
width ``rel_width``, Rayleigh fades, white noise at ``snr_db`` over the full band,
int16 ADC) with the drive's LDV dropouts (the frames of the drive simulator's
track that are invalid while the vehicle moves), streamed to disk in bounded
memory.  At stand-still ``v = 0`` there is no Doppler line (the frozen speckle is a
DC level the pipeline removes).  Only the forward beam is synthesised (no raw Janus
pair).

Sample rate.  The Doppler frequency is ``f_D = 2 v cos(theta) / lambda``
(Ying et al., Chinese J. Lasers 44(12) 1204003, 2017, eq. 1).  The line (rms
width ``rel_width f_D``) must stay below Nyquist with margin at the top
speed: the pipeline asks ``fs >= 2 f_D,max (1 + 3 rel_width)``
(:func:`ldvsig.pipeline.plan_capture`); :func:`auto_sample_rate` adds a further
10 % and picks the smallest of 10, 12.5, 15 and 20 MS/s that satisfies it.
At 1550 nm and theta = 80 deg, 10 MS/s covers 21.9 m/s (f_D = 4.93 MHz) and
20 MS/s covers 43.9 m/s: ``short`` and ``city`` (top 15 m/s) get 10 MS/s,
``paper`` (27 m/s) 15 MS/s.  The same ratio of Doppler to sample rate at a
steeper beam (e.g. 87.5 deg at 2 MS/s, used by ``ldv demo``) keeps the
simulation short; its cost is set by the number of samples.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import h5py
import numpy as np

from ldvsig.errors import InputError
from ldvsig.pipeline import LINE_EDGE_SIGMAS

__all__ = ["RAW_DEFAULTS", "STANDARD_RATES_HZ", "LdvSpeed", "alias_speed_mps",
           "auto_sample_rate", "dropout_intervals", "capture_folder", "write_raw_captures",
           "simulate_raw_drive", "raw_drive_writer"]

#: Defaults of the raw synthesis (SI units).
RAW_DEFAULTS = dict(capture_s=30.0, rel_width=0.005, snr_db=-10.0, truth_rate_hz=1000.0,
                    margin=0.10)
#: Sample rates :func:`auto_sample_rate` chooses from, Hz.
STANDARD_RATES_HZ = (10e6, 12.5e6, 15e6, 20e6)


# --- sample rate -----------------------------------------------------------------------------
def alias_speed_mps(sample_rate_hz, *, wavelength_m, beam_angle_deg, rel_width=0.005):
    """Highest speed whose Doppler line stays below Nyquist, m/s.

    ``v = lambda fs / (4 cos(theta) (1 + 3 rel_width))``: the speed at which the
    line's edge, ``f_D (1 + 3 rel_width)`` with ``f_D = 2 v cos(theta) / lambda``
    (Ying et al. 2017, eq. 1), reaches ``fs / 2``.

    Parameters
    ----------
    sample_rate_hz : float
        ADC sample rate, Hz.
    wavelength_m : float
        Laser wavelength, m.
    beam_angle_deg : float
        Beam angle theta to the direction of motion, deg.
    rel_width : float
        Relative rms width of the Doppler line.
    """
    c = math.cos(math.radians(beam_angle_deg))
    return wavelength_m * sample_rate_hz / (4.0 * c * (1.0 + LINE_EDGE_SIGMAS * rel_width))


def auto_sample_rate(top_speed_mps, *, wavelength_m, beam_angle_deg, rel_width=0.005,
                     margin=RAW_DEFAULTS["margin"], rates_hz=STANDARD_RATES_HZ):
    """The smallest standard sample rate keeping the top speed's line under Nyquist, Hz.

    Parameters
    ----------
    top_speed_mps : float
        Highest speed the LDV reads, m/s.
    wavelength_m, beam_angle_deg, rel_width : float
        LDV optics (m, deg) and relative line width.
    margin : float
        Extra headroom: ``alias_speed_mps(fs) >= (1 + margin) * top_speed_mps``.
    rates_hz : sequence of float
        Candidate rates, Hz, ascending.

    Raises
    ------
    InputError
        If even the highest candidate aliases (a steeper beam angle is needed).
    """
    need = (1.0 + margin) * abs(float(top_speed_mps))
    for fs in rates_hz:
        if alias_speed_mps(fs, wavelength_m=wavelength_m, beam_angle_deg=beam_angle_deg,
                           rel_width=rel_width) >= need:
            return float(fs)
    f_d = 2 * need * math.cos(math.radians(beam_angle_deg)) / wavelength_m
    raise InputError(f"top speed {top_speed_mps:.4g} m/s puts the Doppler line at "
                     f"{f_d / 1e6:.4g} MHz, above what {rates_hz[-1] / 1e6:g} MS/s samples; "
                     "use a steeper beam angle", field="--beam-angle-deg",
                     value=beam_angle_deg)


# --- dropouts --------------------------------------------------------------------------------
def dropout_intervals(track, speed_mps, *, min_speed_mps=0.3):
    """Dropout intervals of a simulated LDV track: invalid frames while moving, s.

    Parameters
    ----------
    track : ldvsig.track.Track
        The drive simulator's track (frames invalid at stand-still and in dropouts).
    speed_mps : ndarray, shape (m,)
        True speed at the track's frame times, m/s.
    min_speed_mps : float
        Speed below which the simulator marks frames invalid (stand-still), m/s.

    Returns
    -------
    ndarray, shape (k, 2)
        [start, stop) of each dropout, s (frame edges, drive time base).
    """
    t = np.asarray(track.t, float)
    if t.size == 0:
        return np.zeros((0, 2))
    dt = 1.0 / track.rate_hz if np.isfinite(track.rate_hz) and track.rate_hz > 0 else \
        float(np.median(np.diff(t))) if t.size > 1 else 0.02
    drop = ~np.asarray(track.valid, bool) & (np.abs(speed_mps) >= 1.02 * min_speed_mps)
    d = np.diff(np.concatenate([[0], drop.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return np.stack([t[starts] - 0.5 * dt, t[stops] + 0.5 * dt], -1).reshape(-1, 2)


# --- writing captures ------------------------------------------------------------------------
def capture_folder(drive_path):
    """Folder of a raw drive's capture files: ``<drive stem>.ldv`` beside the drive."""
    p = Path(drive_path)
    return p.with_name(p.stem + ".ldv")


def _capture_seed(seed, i):
    return int(np.random.SeedSequence(int(seed), spawn_key=(0x1d5, i)).generate_state(1)[0])


class LdvSpeed:
    """The speed the LDV reads, ``(1 + e) s(t)`` (the ideal vehicle), as a picklable
    callable of drive time (:class:`nav.sim.ldv.BeamReading` for the general beam model).

    Parameters
    ----------
    traj : nav.sim.trajectory.Trajectory
    scale_error : float
        True LDV scale error e.
    """

    def __init__(self, traj, scale_error=0.0):
        self.traj = traj
        self.scale_error = float(scale_error)

    def __call__(self, t):
        from .drive import ldv_speed_profile

        return ldv_speed_profile(self.traj, t, scale_error=self.scale_error)


class _Shifted:
    """``speed(t + t0)``: a capture's speed profile in time since its first sample."""

    def __init__(self, speed, t0):
        self.speed, self.t0 = speed, float(t0)

    def __call__(self, t):
        return self.speed(np.asarray(t, float) + self.t0)


def _write_one(path, kwargs):
    from ldvsig.simulate import write_simulated_capture

    info, _truth = write_simulated_capture(path, **kwargs)
    return info


def _child_main():  # pragma: no cover - runs in the worker processes
    """Worker process: read a pickled (path, kwargs) job on stdin, write the capture."""
    import pickle
    import sys

    path, kwargs = pickle.load(sys.stdin.buffer)
    try:
        res = ("ok", _write_one(path, kwargs))
    except BaseException as e:  # noqa: BLE001 - handed to the parent
        res = ("error", e)
    pickle.dump(res, sys.stdout.buffer)
    sys.stdout.flush()


class _Child:
    """One capture written by a fresh interpreter (no fork of a threaded parent, and no
    re-import of the caller's main module as multiprocessing's spawn would do)."""

    def __init__(self, path, kwargs, threads):
        import pickle
        import subprocess
        import sys

        env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS="1")
        self.proc = subprocess.Popen([sys.executable, "-c",
                                      "from nav.sim.raw import _child_main; _child_main()"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        self.proc.stdin.write(pickle.dumps((path, kwargs)))
        self.proc.stdin.close()

    def result(self):
        import pickle

        out = self.proc.stdout.read()
        code = self.proc.wait()
        try:
            kind, val = pickle.loads(out)
        except Exception:  # noqa: BLE001
            raise RuntimeError(f"capture worker failed (exit status {code})") from None
        if kind == "error":
            raise val
        return val

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def write_raw_captures(folder, speed, *, duration_s, sample_rate_hz, wavelength_m,
                       beam_angle_deg, capture_s=RAW_DEFAULTS["capture_s"],
                       rel_width=RAW_DEFAULTS["rel_width"], snr_db=RAW_DEFAULTS["snr_db"],
                       dropouts=(), seed=1, truth_rate_hz=RAW_DEFAULTS["truth_rate_hz"],
                       workers=1, progress=False):
    """Simulate the LDV's raw captures of ``[0, duration_s)`` into ``folder``, in time order.

    Parameters
    ----------
    folder : str or os.PathLike
        Existing folder to write ``capture_000.h5``, ``capture_001.h5``, ... into.
    speed : callable
        ``speed(t)``: speed along the LDV axis as the LDV reads it, m/s, at drive
        times ``t`` (s, vectorised).
    duration_s : float
        End of the record, s (the record starts at 0).
    sample_rate_hz : float
        ADC sample rate, Hz.
    wavelength_m, beam_angle_deg : float
        LDV optics, m and deg.
    capture_s : float
        Length of each capture file, s (whole frames: a multiple of 0.02 s).
    rel_width, snr_db : float
        Relative speckle line width and full-band SNR (dB).
    dropouts : array_like, shape (k, 2)
        Signal dropouts [start, stop), drive time s.
    seed : int
        Seed; capture ``i`` uses an independent child seed.
    truth_rate_hz : float
        Rate of each capture's /truth, Hz.
    workers : int
        Captures simulated at the same time, each in its own process (``speed`` must
        then be picklable, e.g. :class:`LdvSpeed`); the files do not depend on it.
    progress : bool
        Progress bar on stderr.

    Returns
    -------
    list of (name, CaptureInfo)
        The captures written, in time order.
    """
    from ldvsig.progress import progress_bar

    folder = Path(folder)
    capture_s = float(capture_s)
    if not (math.isfinite(capture_s) and capture_s > 0):
        raise InputError("capture length must be positive", field="capture_s", value=capture_s)
    n_per = int(round(capture_s * sample_rate_hz))
    n_total = int(round(duration_s * sample_rate_hz))
    if n_total < 1:
        raise InputError("no samples to write", field="duration_s", value=duration_s)
    drops = np.asarray(dropouts, float).reshape(-1, 2)
    jobs = []
    for i, s0 in enumerate(range(0, n_total, n_per)):
        n = min(n_per, n_total - s0)
        t0 = s0 / sample_rate_hz
        dur = n / sample_rate_hz
        sel = (drops[:, 1] > t0) & (drops[:, 0] < t0 + dur)
        local = [(max(a, t0) - t0, min(b, t0 + dur) - t0) for a, b in drops[sel]
                 if min(b, t0 + dur) > max(a, t0)]
        kw = dict(duration_s=dur, sample_rate_hz=sample_rate_hz, speed_mps=_Shifted(speed, t0),
                  wavelength_m=wavelength_m, beam_angle_deg=beam_angle_deg,
                  rel_width=rel_width, snr_db=snr_db, seed=_capture_seed(seed, i),
                  start_time_s=t0, dropouts=local,
                  truth_rate_hz=min(truth_rate_hz, sample_rate_hz))
        jobs.append((f"capture_{i:03d}", folder / f"capture_{i:03d}.h5", kw))
    workers = max(1, min(int(workers), len(jobs)))
    out = {}
    bar = progress_bar(total=n_total / sample_rate_hz, desc="raw LDV captures", unit="s",
                       enabled=progress, bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s "
                       "[{elapsed}<{remaining}]")
    try:
        if workers == 1:
            for name, path, kw in jobs:
                out[name] = _write_one(path, kw)
                bar.update(kw["duration_s"])
        else:
            threads = max(1, (os.cpu_count() or 1) // workers)
            running, todo = [], list(jobs)
            try:
                while todo or running:
                    while todo and len(running) < workers:
                        name, path, kw = todo.pop(0)
                        running.append((name, kw, _Child(path, kw, threads)))
                    name, kw, child = running.pop(0)
                    out[name] = child.result()
                    bar.update(kw["duration_s"])
            except BaseException:
                for _, _, child in running:
                    child.kill()
                raise
    finally:
        bar.close()
    return [(name, out[name]) for name, _, _ in jobs]


def _link_captures(h5file, captures, rel_folder):
    caps = h5file.require_group("/ldv/captures")
    for name, info in captures:
        caps[name] = h5py.ExternalLink(f"{rel_folder}/{Path(info.path).name}", "/capture")


def simulate_raw_drive(path, *, scenario="short", sample_rate_hz=None,
                       capture_s=RAW_DEFAULTS["capture_s"], rel_width=RAW_DEFAULTS["rel_width"],
                       snr_db=RAW_DEFAULTS["snr_db"], workers=1, progress=False,
                       **drive_kwargs):
    """Simulate a drive whose LDV record is raw captures, and write it atomically.

    The IMU, GNSS, /init and /truth are those of
    :func:`nav.sim.drive.simulate_drive` with the same arguments; /ldv holds
    the nominal LDV parameters and ``/ldv/captures/capture_NNN`` external links to
    the capture files in :func:`capture_folder` (module docstring for the model).

    Parameters
    ----------
    path : str or os.PathLike
        Drive file to write (its capture folder ``<stem>.ldv`` is replaced too).
    scenario : str or nav.sim.trajectory.Trajectory
        Built-in scenario name or a trajectory.
    sample_rate_hz : float, optional
        ADC rate, Hz (default :func:`auto_sample_rate` for the top speed).
    capture_s : float
        Length of each capture file, s.
    rel_width, snr_db : float
        Speckle line relative width and full-band SNR, dB.
    workers : int
        Capture files simulated in parallel processes (the result does not depend on it).
    progress : bool
        Progress bars on stderr.
    **drive_kwargs
        Further :func:`nav.sim.drive.simulate_drive` keywords (``seed``,
        ``duration_s``, ``imu``, ``ldv_scale_error``, ``beam_angle_deg``, ...).

    Returns
    -------
    nav.drive.Drive
        The drive as written, with GNSS and truth (``ldv_track`` None, ``ldv_captures``
        and ``path`` set).
    """
    from ldvsig.atomic import atomic_dir

    from ..drive import write_drive
    from .drive import DEFAULTS, _body_of, _truth_head, ldv_speed_profile, simulate_drive
    from .ldv import BeamReading
    from .trajectory import DEFAULT_START, Trajectory
    from .trajectory import scenario as make_scenario

    path = Path(path)
    seed = int(drive_kwargs.get("seed", 1))
    duration = drive_kwargs.pop("duration_s", None)
    if isinstance(scenario, Trajectory):
        traj = scenario
        if duration is not None and duration < traj.duration_s:
            traj = traj.truncated(duration)
    else:
        try:
            traj = make_scenario(scenario, seed=seed,
                                 start=drive_kwargs.pop("start", None) or DEFAULT_START,
                                 duration_s=duration)
        except ValueError as e:
            raise InputError(str(e), field="--scenario", value=scenario) from None
    drive_kwargs.pop("start", None)
    if drive_kwargs.get("janus"):
        raise InputError("raw captures are synthesised for the forward beam only; a Janus "
                         "pair needs a track (leave out --raw)", field="--janus", value=True)
    wl = float(drive_kwargs.get("wavelength_m", DEFAULTS["wavelength_m"]))
    theta = float(drive_kwargs.get("beam_angle_deg", DEFAULTS["beam_angle_deg"]))
    min_speed = float(drive_kwargs.get("ldv_min_speed_mps", DEFAULTS["ldv_min_speed_mps"]))
    frame_len = None if sample_rate_hz is None else float(sample_rate_hz) / 50.0
    if frame_len is not None and (abs(frame_len - round(frame_len)) > 1e-9
                                  or abs(capture_s * 50 - round(capture_s * 50)) > 1e-9):
        raise InputError("sample rate and capture length must hold whole 20 ms frames",
                         field="--raw", value=(float(sample_rate_hz), capture_s))
    if sample_rate_hz is not None:  # fail before simulating where the speed alone aliases
        scale_error = float(drive_kwargs.get("ldv_scale_error", DEFAULTS["ldv_scale_error"]))
        t_chk = np.linspace(0.0, traj.duration_s, max(2, int(traj.duration_s * 20) + 1))
        top = float(np.max(np.abs(ldv_speed_profile(traj, t_chk, scale_error=scale_error))))
        fs = float(sample_rate_hz)
        if not (math.isfinite(fs) and fs > 0):
            raise InputError("sample rate must be positive", field="--raw", value=fs)
        v_alias = alias_speed_mps(fs, wavelength_m=wl, beam_angle_deg=theta,
                                  rel_width=rel_width)
        if top >= v_alias:
            raise InputError(f"sample rate too low: the top speed {top:.4g} m/s puts the "
                             f"Doppler line above Nyquist (at most {v_alias:.4g} m/s at "
                             f"{fs:g} Hz and theta {theta:g} deg)", field="--raw", value=fs)
    drive = simulate_drive(traj, progress=progress, **drive_kwargs)
    head, mat_bv = _truth_head(drive)
    body = _body_of(drive.attrs)
    speed = BeamReading(traj if body is None else traj.with_body(body), head, mat_bv=mat_bv,
                        delay_s=head.latency_s)
    t_chk = np.linspace(0.0, traj.duration_s, max(2, int(traj.duration_s * 20) + 1))
    top = float(np.max(np.abs(speed(t_chk))))
    if sample_rate_hz is None:
        sample_rate_hz = auto_sample_rate(top, wavelength_m=wl, beam_angle_deg=theta,
                                          rel_width=rel_width)
    fs = float(sample_rate_hz)
    if not (math.isfinite(fs) and fs > 0):
        raise InputError("sample rate must be positive", field="--raw", value=sample_rate_hz)
    v_alias = alias_speed_mps(fs, wavelength_m=wl, beam_angle_deg=theta, rel_width=rel_width)
    if top >= v_alias:
        raise InputError(f"sample rate too low: the top speed {top:.4g} m/s puts the Doppler "
                         f"line above Nyquist (at most {v_alias:.4g} m/s at {fs:g} Hz and "
                         f"theta {theta:g} deg)", field="--raw", value=fs)
    frame_len = fs / 50.0
    if abs(frame_len - round(frame_len)) > 1e-9 or abs(capture_s * 50 - round(capture_s * 50)) \
            > 1e-9:
        raise InputError("sample rate and capture length must hold whole 20 ms frames",
                         field="--raw", value=(fs, capture_s))
    track = drive.ldv_track
    s_true, _ = traj.speed(np.asarray(track.t, float))
    drops = dropout_intervals(track, s_true, min_speed_mps=min_speed)
    attrs = dict(drive.attrs, scenario=traj.name, raw_ldv="nav.sim.raw",
                 raw_sample_rate_hz=fs, raw_capture_s=float(capture_s),
                 raw_rel_width=float(rel_width), raw_snr_db=float(snr_db),
                 raw_dropouts=int(len(drops)))
    truth_attrs = dict(drive.truth_attrs, ldv_raw_sample_rate_hz=fs,
                       ldv_raw_rel_width=float(rel_width), ldv_raw_snr_db=float(snr_db),
                       ldv_dropout_intervals=drops.reshape(-1) if len(drops) else
                       np.zeros(0))
    folder = capture_folder(path)

    raw = dataclasses.replace(drive, ldv_track=None, attrs=attrs, truth_attrs=truth_attrs)
    with atomic_dir(folder) as tmp:
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o777 & ~mask)  # mkdtemp makes it 0700
        caps = write_raw_captures(tmp, speed, duration_s=traj.duration_s, sample_rate_hz=fs,
                                  wavelength_m=wl, beam_angle_deg=theta, capture_s=capture_s,
                                  rel_width=rel_width, snr_db=snr_db, dropouts=drops, seed=seed,
                                  workers=workers, progress=progress)
        # the links name the final folder (relative to the drive's folder), valid once the
        # folder is renamed just after the drive file is complete
        write_drive(path, raw, extra=lambda f: _link_captures(f, caps, folder.name))
    from ldvsig.capture import list_captures

    try:
        infos = list_captures(path)          # the links resolve and the captures validate
    except InputError:
        os.unlink(path)
        raise
    return dataclasses.replace(raw, path=str(path), ldv_captures=infos)


def raw_drive_writer(spec):
    """The ``ldv simulate drive --raw [FS_HZ]`` writer: a drop-in for ``write_simulated_drive``.

    Parameters
    ----------
    spec : str or float
        ``"auto"`` (:func:`auto_sample_rate`) or the ADC sample rate, Hz.

    Returns
    -------
    callable
        ``writer(path, *, progress=False, **simulate_drive_kwargs) -> Drive`` writing the
        raw drive (:func:`simulate_raw_drive`) and printing where its captures went.
    """
    if isinstance(spec, str) and spec.strip().lower() == "auto":
        fs = None
    else:
        try:
            fs = float(spec)
        except (TypeError, ValueError):
            raise InputError("expected a sample rate in Hz or 'auto'", field="--raw",
                             value=spec) from None
        if not (math.isfinite(fs) and fs > 0):
            raise InputError("sample rate must be a positive number of Hz", field="--raw",
                             value=spec)

    def writer(path, *, progress=False, **kwargs):
        from ..raw_ldv import process_config_for

        drive = simulate_raw_drive(path, sample_rate_hz=fs, progress=progress, **kwargs)
        caps = drive.ldv_captures
        size = sum(Path(c.path).stat().st_size for c in caps)
        cfg = process_config_for(caps)
        print(f"{path}: raw LDV: {len(caps)} captures in {capture_folder(path)}/ "
              f"({size / 2 ** 30:.2f} GiB), {caps[0].sample_rate_hz / 1e6:g} MS/s int16, "
              f"{caps[0].wavelength_m * 1e9:g} nm, theta {caps[0].beam_angle_deg:g} deg; "
              f"`ldv navigate` processes them as `ldv process` does (speeds "
              f"{cfg.min_speed_mps:g}..{cfg.max_speed_mps:g} m/s)")
        return drive

    return writer


