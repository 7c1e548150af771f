"""Raw LDV captures of a drive: processing them into the track the navigation uses.

A raw-ADC drive keeps the LDV's photodetector samples instead of a velocity
track: ``/ldv/captures/<name>`` are HDF5 external links to capture files
(``shared/spec/formats.md``, "Capture file"), e.g. those that
:mod:`nav.sim.raw` (``ldv simulate drive --raw``) writes beside the drive file in
``<drive stem>.ldv/``, one per ``capture_s`` seconds, in time order.

Processing
----------
:func:`track_from_captures` streams the drive's captures through
:func:`ldvsig.pipeline.process_capture` with :func:`process_config_for` (the
pipeline's defaults, with ``max_speed_mps`` lowered to the captures' aliasing limit
where 40 m/s would alias, :func:`ldvsig.pipeline.fit_max_speed`), exactly what a
plain ``ldv process DRIVE.h5 -o TRACK.h5`` does; so navigating the drive equals
navigating the processed track.  The track keeps ``velocity_sigma_mps``, ``snr_db``,
``width_hz`` and ``valid`` for the filter.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py

from ldvsig.errors import InputError

__all__ = ["process_config_for", "check_captures", "track_from_captures", "with_track"]


# --- processing ------------------------------------------------------------------------------
def process_config_for(captures, *, base=None):
    """The pipeline settings for a drive's captures: the ``ldv process`` defaults, in range.

    :class:`ldvsig.pipeline.ProcessConfig`'s defaults with ``max_speed_mps`` lowered
    to the slowest capture's aliasing limit where 40 m/s would alias
    (:func:`ldvsig.pipeline.fit_max_speed`, as ``ldv process`` does without
    ``--max-speed``); so a plain ``ldv process DRIVE.h5`` gives the same track.
    Stops stay visible to the navigation although the band starts at 0.5 m/s: its
    stop detection follows the track's ``min_speed_mps`` attribute.

    Parameters
    ----------
    captures : sequence of ldvsig.capture.CaptureInfo
        The drive's captures.
    base : ldvsig.pipeline.ProcessConfig, optional
        Settings to start from (default ``ProcessConfig()``); only its
        ``max_speed_mps`` may be lowered.

    Returns
    -------
    ldvsig.pipeline.ProcessConfig

    Raises
    ------
    InputError
        If the sample rate cannot hold any speed above ``min_speed_mps``.
    """
    from ldvsig.pipeline import ProcessConfig, fit_max_speed
    from ldvsig.pipeline import alias_speed_mps as pipeline_alias_speed_mps

    cfg = ProcessConfig() if base is None else base
    if not captures:
        return cfg
    fitted = fit_max_speed(cfg, captures)
    if fitted is cfg and min(pipeline_alias_speed_mps(c, cfg) for c in captures) \
            <= cfg.min_speed_mps:
        c = captures[0]
        raise InputError(f"sample rate too low for any speed above the minimum "
                         f"{cfg.min_speed_mps:g} m/s", path=c.path, field="sample_rate_hz",
                         value=c.sample_rate_hz)
    return fitted


def check_captures(drive):
    """Check a raw drive's captures against its IMU record.

    Raises
    ------
    InputError
        Mixed sample rates or geometry, captures overlapping each other in time,
        or a capture whose time span does not overlap the IMU's.
    """
    from ldvsig.capture import check_capture_sequence

    caps = check_capture_sequence(list(drive.ldv_captures), path=drive.path)
    if len(drive.imu_t) == 0:
        return caps
    t0, t1 = float(drive.imu_t[0]), float(drive.imu_t[-1])
    for c in caps:
        if c.end_time_s <= t0 or c.start_time_s >= t1:
            raise InputError(f"capture spans {c.start_time_s:.6g}..{c.end_time_s:.6g} s, "
                             f"outside the IMU record {t0:.6g}..{t1:.6g} s", path=drive.path,
                             field=_capture_field(drive, c), value=c.start_time_s)
    for c in caps[1:]:
        if c.sample_rate_hz != caps[0].sample_rate_hz:  # pragma: no cover - checked above
            raise InputError("mixed sample rates", path=drive.path, field="sample_rate_hz",
                             value=c.sample_rate_hz)
    return caps


def _capture_field(drive, info):
    """The /ldv/captures/<name> that leads to ``info`` (for messages)."""
    try:
        with h5py.File(drive.path, "r") as f:
            g = f["/ldv/captures"]
            for name in g:
                link = g.get(name, getlink=True)
                if isinstance(link, h5py.ExternalLink):
                    if Path(link.filename).name == Path(info.path).name:
                        return f"/ldv/captures/{name}"
                elif f"/ldv/captures/{name}" == info.group:
                    return info.group
    except (OSError, KeyError):
        pass
    return info.group or info.path


def track_from_captures(drive, *, config=None, progress=False):
    """Process a raw drive's captures into the LDV track the filter uses.

    Streams every ``/ldv/captures/*`` of the drive file through
    :func:`ldvsig.pipeline.process_capture` (bounded memory), after
    :func:`check_captures`.

    Parameters
    ----------
    drive : nav.drive.Drive
        A drive loaded with its /ldv (``ldv_captures`` non-empty, ``path`` set).
    config : ldvsig.pipeline.ProcessConfig, optional
        Pipeline settings (default :func:`process_config_for` of the captures).
    progress : bool
        Progress bar on stderr.

    Returns
    -------
    ldvsig.track.Track
        With ``velocity_sigma_mps``, ``snr_db``, ``width_hz``, ``valid``; attrs
        record the pipeline settings (``max_speed_mps``, ``nperseg``, ...).
    """
    from ldvsig.pipeline import process_capture

    if not drive.ldv_captures:
        raise InputError("the drive holds no raw captures", path=drive.path,
                         field="/ldv/captures")
    if drive.path is None:
        raise InputError("a drive with raw captures must come from a file (path unknown)",
                         field="path")
    caps = check_captures(drive)
    cfg = process_config_for(caps) if config is None else config
    return process_capture(drive.path, cfg, progress=progress)


def with_track(drive, track):
    """A copy of ``drive`` whose LDV record is ``track`` (captures dropped)."""
    return dataclasses.replace(drive, ldv_track=track, ldv_captures=[])
