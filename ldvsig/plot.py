"""Figures of the signal pipeline: spectrogram with the track, velocity / SNR / width panels.

matplotlib is imported lazily inside the functions (Agg-safe, no screen).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["Spectrogram", "capture_spectrogram", "plot_track", "save_figure", "truth_speed_at"]


@dataclasses.dataclass(frozen=True)
class Spectrogram:
    """A decimated spectrogram of a capture.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Column centre times in the drive's time base, s.
    freqs_hz : ndarray, shape (k,)
        Row centre frequencies, Hz.
    psd : ndarray, shape (m, k)
        Mean PSD of each cell, V^2/Hz.
    """

    t: np.ndarray
    freqs_hz: np.ndarray
    psd: np.ndarray


def capture_spectrogram(path, *, group=None, rate_hz=None, nperseg=None, track=None,
                        max_columns=1200, max_rows=400, fmax_hz=None, progress=False,
                        options=None):
    """Spectrogram of one capture (or all of a drive file), streamed and decimated.

    Frames of ``fs / rate_hz`` samples are Welch-averaged (as in the pipeline),
    then groups of frames are averaged into at most ``max_columns`` columns and
    groups of bins into at most ``max_rows`` rows up to ``fmax_hz``; memory stays
    bounded by one chunk plus the image.

    Parameters
    ----------
    path : str or os.PathLike
        Capture file (HDF5, SigMF, .npy) or drive file.
    group : str, optional
        HDF5 group of the capture (default: ``/capture`` or every
        ``/ldv/captures/*``).
    rate_hz : float, optional
        Frame rate, Hz (default: the track's, else 50; for a short capture a
        multiple of it, up to 8x, so that the image has about ``max_columns / 4``
        columns: a few frames would otherwise hide the chirp and the dropout edges).
    nperseg : int, optional
        Welch segment length (default: the track's ``nperseg`` attribute, else
        ``fs / 2000`` rounded to a power of two).
    track : ldvsig.track.Track, optional
        Track whose settings (rate, nperseg) and frequency range are reused.
    max_columns, max_rows : int
        Image size bounds.
    fmax_hz : float, optional
        Highest frequency shown, Hz (default: a margin above the track's highest
        line frequency, else Nyquist).
    progress : bool
        tqdm progress bar on stderr.
    options : ldvsig.capture.CaptureOptions, optional
        Format and metadata of captures that do not describe themselves
        (:func:`ldvsig.capture.open_capture`).  I/Q captures give a two-sided
        spectrogram, ``-fmax_hz .. fmax_hz``.

    Returns
    -------
    Spectrogram
    """
    import dataclasses as _dc

    from .capture import CaptureOptions, capture_format, list_captures, open_capture
    from .progress import progress_bar
    from .spectrum import Welch

    options = CaptureOptions() if options is None else options
    if group is None and capture_format(path, options.format) == "hdf5":
        infos = list_captures(path, options=options)
    else:
        with open_capture(path, group=group or "/capture", options=options) as rd:
            infos = [rd.info]
    fs = float(infos[0].sample_rate_hz)
    iq = bool(infos[0].iq)
    if rate_hz is None:
        rate_hz = track.rate_hz if track is not None and np.isfinite(track.rate_hz) else 50.0
        duration_s = sum(int(i.n_samples) for i in infos) / fs
        rate_hz *= int(np.clip((max_columns // 4) // max(duration_s * rate_hz, 1.0), 1, 8))
    frame_len = int(round(fs / rate_hz))
    if nperseg is None and track is not None and "nperseg" in track.attrs:
        nperseg = int(track.attrs["nperseg"]) or None
    if nperseg is None:
        nperseg = 2 ** int(round(math.log2(max(fs / 2000.0, 64))))
    nperseg = int(min(nperseg, frame_len // 2))  # at least 3 segments per column
    welch = Welch(fs, nperseg=nperseg, window="hann", return_onesided=not iq)
    if fmax_hz is None and track is not None and np.any(track.valid):
        shift = float(track.attrs.get("frequency_shift_hz", 0.0)) + float(
            track.attrs.get("frequency_offset_hz", 0.0))
        fmax_hz = min(fs / 2, 1.5 * float(np.nanmax(np.abs(track.f_doppler_hz[track.valid]
                                                           + shift))))
    fmax_hz = fs / 2 if fmax_hz is None else float(fmax_hz)
    b0 = int(np.searchsorted(welch.freqs_hz, -fmax_hz)) if iq else 0  # first bin shown
    nb = int(np.searchsorted(welch.freqs_hz, fmax_hz, side="right")) - b0
    per_row = max(1, math.ceil(nb / max_rows))
    rows = max(1, nb // per_row)
    total_frames = sum(int(i.n_samples) // frame_len for i in infos)
    per_col = max(1, math.ceil(total_frames / max_columns))
    cols_t, cols_p = [], []
    acc = np.zeros(rows)
    acc_t = 0.0
    acc_n = 0
    bar = progress_bar(total=total_frames, desc="spectrogram", unit="frame", enabled=progress)
    chunk_frames = max(1, int(round(0.5 * rate_hz)))
    try:
        for inf in infos:
            with open_capture(inf.path, group=inf.group or "/capture",
                              options=_dc.replace(options, format=inf.format)) as rd:
                nfr_total = int(inf.n_samples) // frame_len
                for start, arr in rd.iter_chunks(frame_len * chunk_frames):
                    nfr = min(len(arr) // frame_len, nfr_total - start // frame_len)
                    if nfr <= 0:
                        continue
                    psd = welch(arr[: nfr * frame_len].reshape(nfr, frame_len))
                    psd = psd[:, b0:b0 + rows * per_row].reshape(nfr, rows, per_row).mean(axis=2)
                    for k in range(nfr):
                        acc += psd[k]
                        acc_t += inf.start_time_s + (start + (k + 0.5) * frame_len) / fs
                        acc_n += 1
                        if acc_n == per_col:
                            cols_t.append(acc_t / acc_n)
                            cols_p.append(acc / acc_n)
                            acc = np.zeros(rows)
                            acc_t, acc_n = 0.0, 0
                    bar.update(nfr)
            if acc_n:  # do not average across captures
                cols_t.append(acc_t / acc_n)
                cols_p.append(acc / acc_n)
                acc = np.zeros(rows)
                acc_t, acc_n = 0.0, 0
    finally:
        bar.close()
    freqs = welch.freqs_hz[b0:b0 + rows * per_row].reshape(rows, per_row).mean(axis=1)
    return Spectrogram(t=np.asarray(cols_t), freqs_hz=freqs,
                       psd=np.asarray(cols_p).reshape(len(cols_t), rows))


def _runs(mask):
    """Start and stop indices of the runs of True in ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def _shade_invalid(ax, t, valid, dt, *, label=True):
    """Runs of invalid frames as light red spans over the whole panel height (gaps, not data)."""
    a, b = _runs(~np.asarray(valid, bool))
    if a.size == 0:
        return
    spans = [(float(t[i] - dt / 2), float(t[j - 1] - t[i] + dt)) for i, j in zip(a, b,
                                                                               strict=True)]
    ax.broken_barh(spans, (0, 1), transform=ax.get_xaxis_transform(), color="tab:red",
                   alpha=0.13, lw=0,
                   label=f"invalid frames ({int((~valid).sum())})" if label else None)


def truth_speed_at(truth, t, *, frame_s=None):
    """Frame-mean true speed at frame centres ``t`` (m/s) from a simulator truth.

    Parameters
    ----------
    truth : ldvsig.simulate.SimTruth or (t_s, speed_mps) arrays
    t : array_like
        Frame centre times, s.
    frame_s : float, optional
        Frame length, s: the mean over the frame (displacement / length) when the
        truth has displacements, else the speed at ``t``.
    """
    t = np.asarray(t, float)
    if isinstance(truth, tuple):
        tt, vv = (np.asarray(a, float) for a in truth)
        return np.interp(t, tt, vv, left=np.nan, right=np.nan)
    tt = np.asarray(truth.t, float)
    if frame_s and getattr(truth, "x_m", None) is not None and len(truth.x_m) == len(tt):
        x = np.asarray(truth.x_m, float)
        lo = np.interp(t - frame_s / 2, tt, x, left=np.nan, right=np.nan)
        hi = np.interp(t + frame_s / 2, tt, x, left=np.nan, right=np.nan)
        return (hi - lo) / frame_s
    return np.interp(t, tt, np.asarray(truth.speed_mps, float), left=np.nan, right=np.nan)


def plot_track(track, *, spectrogram=None, truth=None, fig=None, title=None):
    """Draw a velocity track: spectrogram with the track, velocity, error or sigma, SNR, width.

    Parameters
    ----------
    track : ldvsig.track.Track
        The track.  Invalid frames are gaps in the curves, shaded light red over
        every panel (never drawn as values).
    spectrogram : Spectrogram, optional
        Capture spectrogram (:func:`capture_spectrogram`); without it only the
        other panels are drawn.
    truth : ldvsig.simulate.SimTruth or (t_s, speed_mps), optional
        True speed: drawn in the velocity panel, and the error panel shows the
        track minus the truth with the track's own +-3 sigma band around zero
        (without truth that panel shows the reported 1-sigma, log scale).
    fig : matplotlib.figure.Figure, optional
        Figure to draw into (a new one if None).
    title : str, optional
        Figure title (e.g. the file name), followed by the estimator, rate and the
        fraction of valid frames.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    n_panels = 5 if spectrogram is not None else 4
    if fig is None:
        fig = Figure(figsize=(10, 2.2 * n_panels + 0.6), layout="constrained")
    axes = fig.subplots(n_panels, 1, sharex=True, squeeze=False)[:, 0]
    t = track.t
    valid = np.asarray(track.valid, bool)
    ms = 4.0 if len(t) <= 500 else 2.0  # markers visible on short tracks, light on long ones
    dt = 1.0 / max(float(track.rate_hz), 1e-9)
    shift = float(track.attrs.get("frequency_shift_hz", 0.0)) + float(
        track.attrs.get("frequency_offset_hz", 0.0))
    i = 0
    if spectrogram is not None:
        ax = axes[0]
        p = np.asarray(spectrogram.psd, dtype=float)
        with np.errstate(divide="ignore"):
            img = 10 * np.log10(np.maximum(p, np.finfo(float).tiny))
        finite = img[np.isfinite(img)]
        vmin, vmax = (np.percentile(finite, [5, 99.9]) if finite.size else (0.0, 1.0))
        tt = spectrogram.t
        dts = np.median(np.diff(tt)) if len(tt) > 1 else dt
        fq = spectrogram.freqs_hz
        dfq = fq[1] - fq[0] if len(fq) > 1 else 1.0
        extent = (tt[0] - dts / 2, tt[-1] + dts / 2, (fq[0] - dfq / 2) / 1e6,
                  (fq[-1] + dfq / 2) / 1e6) if len(tt) else None
        im = ax.imshow(img.T, origin="lower", aspect="auto", extent=extent, vmin=vmin,
                       vmax=vmax, cmap="viridis", interpolation="nearest")
        fig.colorbar(im, ax=ax, label="PSD, dB re V$^2$/Hz", pad=0.01)
        f_line = np.where(valid, track.f_doppler_hz + shift, np.nan)
        ax.plot(t, f_line / 1e6, ".", ms=ms, color="tab:red", label="track")
        spurs = np.atleast_1d(np.asarray(track.attrs.get("spurs_hz", ()), dtype=float))
        for j, fsp in enumerate(spurs):  # stationary narrow lines kept out of the search
            ax.axhline(fsp / 1e6, color="white", ls=(0, (2, 3)), lw=0.9,
                       label="spur (masked)" if j == 0 else None)
        ax.set_ylabel("frequency, MHz")
        ax.legend(loc="best", fontsize=8)
        i = 1
    v = np.where(valid, track.velocity_mps, np.nan)
    sig = np.where(valid, track.velocity_sigma_mps, np.nan)
    v_true = None if truth is None else truth_speed_at(truth, t, frame_s=dt)
    # velocity
    ax = axes[i]
    _shade_invalid(ax, t, valid, dt)
    if v_true is not None:
        ax.plot(t, v_true, "--", lw=1.0, color="k", label="truth")
    ax.plot(t, v, "-", lw=0.9, color="tab:blue", label="velocity (valid frames)")
    ax.set_ylabel("velocity, m/s")
    ax.legend(loc="best", fontsize=8)
    # error against truth with the +-3 sigma band, or the reported sigma
    ax = axes[i + 1]
    _shade_invalid(ax, t, valid, dt, label=False)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel_sig = 100 * np.nanmedian(sig / np.abs(v)) if np.any(np.isfinite(sig)) else np.nan
    if v_true is not None:
        err_mm = 1e3 * (v - v_true)
        ax.fill_between(t, -3e3 * sig, 3e3 * sig, color="tab:blue", alpha=0.25, lw=0,
                        label=f"+-3 sigma (median sigma {rel_sig:.2g} %)")
        ax.plot(t, err_mm, ".", ms=ms, color="tab:blue", label="track - truth")
        ax.axhline(0.0, color="k", lw=0.6)
        ok = np.isfinite(err_mm)
        if ok.any():
            z = (v - v_true)[ok] / sig[ok]
            ax.set_title(f"error: rms {np.sqrt(np.mean(err_mm[ok] ** 2)):.3g} mm/s, "
                         f"std(error / sigma) {np.std(z):.2f}", fontsize=9)
            lim = np.nanpercentile(np.abs(np.concatenate([err_mm[ok], 3e3 * sig[ok]])), 99.5)
            ax.set_ylim(-1.15 * lim, 1.15 * lim)
        ax.set_ylabel("error, mm/s")
    else:
        ax.plot(t, 1e3 * sig, ".", ms=ms, color="tab:blue",
                label=f"reported 1-sigma (median {rel_sig:.2g} % of speed)")
        fin = sig[np.isfinite(sig) & (sig > 0)]
        if fin.size and fin.max() > 10 * fin.min():        # log only where it spans decades
            ax.set_yscale("log")
        ax.set_ylabel("sigma, mm/s")
    ax.legend(loc="best", fontsize=8)
    # SNR
    ax = axes[i + 2]
    _shade_invalid(ax, t, valid, dt, label=False)
    ax.plot(t[~valid], track.snr_db[~valid], ".", ms=ms, color="0.5", label="invalid")
    ax.plot(t[valid], track.snr_db[valid], ".", ms=ms, color="tab:green", label="valid")
    snr = track.snr_db[np.isfinite(track.snr_db)]
    if snr.size:  # frames without a line can read thousands of dB below: clip the axis
        lo = max(float(snr.min()), -20.0)
        ax.set_ylim(lo - 1.0, max(float(snr.max()), lo + 1.0) + 1.0)
    ax.set_ylabel("SNR (peak / floor), dB")
    ax.legend(loc="best", fontsize=8)
    ax = axes[i + 3]
    _shade_invalid(ax, t, valid, dt, label=False)
    with np.errstate(invalid="ignore", divide="ignore"):
        # the speckle width scales with the Doppler frequency (distance from the shift)
        rel = 100 * track.width_hz / np.abs(track.f_doppler_hz)
    ax.plot(t[valid], rel[valid], ".", ms=ms, color="tab:purple")
    ax.set_ylabel("line width / f_D, %")
    ax.set_xlabel("time, s")
    est = track.estimator or "?"
    stats = (f"{est}, {track.rate_hz:g} Hz, "
             f"{100 * valid.mean() if len(valid) else 0:.1f} % of {len(valid)} frames valid")
    fig.suptitle(f"{title}: {stats}" if title else f"velocity track ({stats})")
    return fig


def save_figure(fig, path, *, dpi=120):
    """Write ``fig`` to ``path`` (PNG) atomically."""
    from .atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    return path
