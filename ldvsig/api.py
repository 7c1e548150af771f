"""The public entry points of :mod:`ldvsig`, on arrays as well as files (scipy.signal style).

``import ldvsig; track = ldvsig.process(samples, fs=20e6, wavelength_m=1.55e-6,
beam_angle_deg=80.0)`` is what ``ldv process`` does; the command is a thin layer
over this function and takes its defaults from the same place
(:class:`ldvsig.pipeline.ProcessConfig`).
"""

from __future__ import annotations

import os

import numpy as np

from .errors import InputError

__all__ = ["process"]


def _is_path_like(x):
    if isinstance(x, (str, os.PathLike)):
        return True
    if isinstance(x, (list, tuple)) and x and all(isinstance(p, (str, os.PathLike)) for p in x):
        return True
    return False


def process(samples_or_path, fs=None, *, wavelength_m=None, beam_angle_deg=None,
            start_time_s=0.0, frequency_shift_hz=None, volts_per_count=None, group=None,
            config=None, progress=False, diagnostics=False, **options):
    """Raw photodetector samples -> velocity track (the ``ldv process`` pipeline).

    Parameters
    ----------
    samples_or_path : array_like or str or os.PathLike or sequence of paths
        Either the samples themselves, shape (n,) (int16 ADC counts or float volts;
        complex or (n, 2) I/Q where the capture readers accept them), or capture
        file(s): HDF5 ``/capture``, SigMF, ``.npy`` + JSON sidecar, or a drive file
        (every ``/ldv/captures/*``).
    fs : float, optional
        Sample rate, Hz; required for arrays, taken from the file otherwise (given
        with a file it must match).
    wavelength_m, beam_angle_deg : float, keyword-only
        The LDV's geometry (m, deg); required for arrays.
    start_time_s : float, keyword-only
        Time of the first sample, s (arrays; default 0).
    frequency_shift_hz : float, optional, keyword-only
        Acousto-optic shift, Hz (default: the file's attribute, else 0).
    volts_per_count : float, optional, keyword-only
        ADC scale of integer samples (arrays).
    group : str, optional, keyword-only
        HDF5 group of a capture in a file.
    config : ldvsig.pipeline.ProcessConfig, optional, keyword-only
        Settings; ``options`` are applied on top (e.g. ``estimator="whittle"``,
        ``max_speed_mps=30.0``, ``calibration=cal``).  Defaults are those of
        ``ldv process``: the speed range tops out at 40 m/s, or lower where the
        sample rate cannot hold it.
    progress : bool, keyword-only
        A progress bar on stderr.
    diagnostics : bool, keyword-only
        Also return the per-frame diagnostics dict (see
        :func:`ldvsig.pipeline.process_capture`).

    Returns
    -------
    ldvsig.track.Track
        (and the diagnostics dict with ``diagnostics=True``).

    Raises
    ------
    InputError
        Missing geometry or sample rate for arrays, bad files or settings.

    Notes
    -----
    Arrays are written once to a private temporary ``.npy`` capture and streamed
    from there like any file (the pipeline's reader is the one code path), so a
    result from an array equals the result from the same samples in a file.
    """
    import tempfile

    from .pipeline import ProcessConfig, process_capture

    cfg = ProcessConfig() if config is None else config
    if options:
        try:
            cfg = cfg.replace(**options)
        except TypeError as e:
            raise InputError(f"unknown option ({e})", field="options",
                             value=sorted(options)) from None
    if frequency_shift_hz is not None:
        cfg = cfg.replace(frequency_shift_hz=float(frequency_shift_hz))
    if _is_path_like(samples_or_path):
        if fs is not None:
            from .pipeline import _as_paths, _capture_infos

            for inf in _capture_infos(_as_paths(samples_or_path), group):
                if not np.isclose(inf.sample_rate_hz, fs, rtol=1e-12):
                    raise InputError("fs does not match the file's sample rate", path=inf.path,
                                     field="fs", value=(fs, inf.sample_rate_hz))
        return process_capture(samples_or_path, cfg, group=group, progress=progress,
                               diagnostics=diagnostics)
    x = np.asarray(samples_or_path)
    missing = [n for n, v in (("fs", fs), ("wavelength_m", wavelength_m),
                              ("beam_angle_deg", beam_angle_deg)) if v is None]
    if missing:
        raise InputError(f"samples given as an array need {', '.join(missing)}",
                         field=missing[0])
    from .capture import write_capture

    with tempfile.TemporaryDirectory(prefix="ldvsig-process-") as d:
        path = os.path.join(d, "samples.npy")
        write_capture(path, x, sample_rate_hz=float(fs), start_time_s=float(start_time_s),
                      wavelength_m=float(wavelength_m), beam_angle_deg=float(beam_angle_deg),
                      volts_per_count=volts_per_count, format="npy",
                      frequency_shift_hz=frequency_shift_hz)
        out = process_capture(path, cfg, progress=progress, diagnostics=diagnostics)
    track = out[0] if diagnostics else out
    import dataclasses

    attrs = dict(track.attrs or {})
    attrs["captures"] = "<array>"
    track = dataclasses.replace(track, attrs=attrs)
    return (track, out[1]) if diagnostics else track
