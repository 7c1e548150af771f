"""The live path: samples as they arrive -> the velocity track as it grows (``ldv live``).

Frames are the frames of ``ldv process``: frame ``k`` of a stream holds samples
``k L .. (k + 1) L - 1`` (``L = round(fs / rate_hz)``) counted from the stream's
sample 0, and its time is ``start_time_s + (k + 1/2) L / fs``.  Each complete
frame is analysed by :func:`ldvsig.pipeline.analyse_frames` and tracked by
:class:`ldvsig.pipeline.TrackStepper` -- the very functions ``ldv process`` runs --
as soon as its last sample has arrived (several at once when the reader is
ahead), so the finished live track equals the one ``ldv process`` makes from the
same samples, frame for frame: the same decisions, the numbers to rounding (blocks of
one frame and of 25 may round the last bits of vectorised sums differently).

One term of the track is not causal: ``velocity_sigma_mps`` carries a chirp term
(:func:`ldvsig.pipeline.add_chirp_sigma_hz`) from the local slope of the track,
a central difference over the neighbouring valid frames.  A row is written (and
printed) at once with the backward slope, and its sigma is revised in the file
when the next valid frame arrives; the JSON lines keep the provisional value.

What can go wrong with a source and what the track then says (``/live/status``,
``status`` in the JSON lines; :data:`STATUS`):

``ok`` / ``no_line``
    An analysed frame the tracker found valid / invalid.
``partial``
    Some of the frame's samples never arrived (a reconnect with a header
    stating a later ``first_sample``); not analysed.
``gap``
    None of them arrived.
``bad_samples``
    Non-finite (float32) samples, or a constant frame (no noise floor).

None of these stops the run; notes go to stderr.  SIGINT and SIGTERM stop it
cleanly: the frames complete so far are written and the files closed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import queue
import signal
import sys
import time
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["STATUS", "LiveRow", "LiveTrack", "LiveTrackWriter", "run_live", "stream_info"]

STATUS = {0: "ok", 1: "no_line", 2: "partial", 3: "gap", 4: "bad_samples"}
_OK, _NO_LINE, _PARTIAL, _GAP, _BAD = 0, 1, 2, 3, 4
_FLOAT_COLS = ("t", "f_doppler_hz", "velocity_mps", "snr_db", "width_hz",
               "velocity_sigma_mps", "detection")


@dataclasses.dataclass(frozen=True)
class LiveRow:
    """One frame of the live track.

    Attributes
    ----------
    index : int
        Frame number in the stream (frame ``index`` starts at sample ``index * L``).
    t : float
        Frame centre time, s (drive time base).
    f_doppler_hz, velocity_mps, velocity_sigma_mps, snr_db, width_hz, detection : float
        As in ``/track`` (NaN where invalid; sigma provisional, see the module notes).
    valid : bool
    source : int
        Tracker source (:mod:`ldvsig.tracking` ``SOURCE_*``).
    status : int
        :data:`STATUS` code.
    received_wall_s : float
        Wall-clock time the frame's last sample was read, s (``time.time()``).
    reason : int
        The track's ``reason`` code (:data:`ldvsig.tracking.REASONS`).
    row : int
        Row of the track file.
    revised : bool
        A row printed before, changed by a later decision (M-of-N confirmation of a new
        track validates its first frames; the chirp term of a neighbour's sigma).
    due_wall_s : float
        Wall-clock time the frame's last sample was due at the source (header
        ``wall_time_s``), NaN if unknown.
    """

    index: int
    t: float
    f_doppler_hz: float
    velocity_mps: float
    velocity_sigma_mps: float
    snr_db: float
    width_hz: float
    detection: float
    valid: bool
    source: int
    status: int
    received_wall_s: float
    due_wall_s: float
    reason: int = 0
    row: int = 0
    revised: bool = False

    def json(self, **extra):
        """The JSON line of the row (NaN -> null)."""
        def num(v):
            return None if not math.isfinite(v) else float(v)

        d = {"t": num(self.t), "velocity_mps": num(self.velocity_mps),
             "valid": bool(self.valid), "velocity_sigma_mps": num(self.velocity_sigma_mps),
             "f_doppler_hz": num(self.f_doppler_hz), "snr_db": num(self.snr_db),
             "frame": int(self.index), "status": STATUS[self.status],
             "reason": _reason_name(self.reason)}
        if self.revised:
            d["revised"] = True
        d.update(extra)
        return json.dumps(d, separators=(",", ":"))

    def text(self):
        """A fixed-width text line of the row."""
        v = f"{self.velocity_mps:9.4f}" if self.valid else "      nan"
        s = f"{self.velocity_sigma_mps:8.5f}" if self.valid else "     nan"
        return (f"{self.t:12.4f} {v} {s} {int(self.valid)} {self.snr_db:7.2f} "
                f"{STATUS[self.status]}{' revised' if self.revised else ''}")


def _reason_name(code):
    from .tracking import REASONS

    return REASONS.get(int(code), str(int(code)))


def stream_info(meta, *, source="stream"):
    """A :class:`ldvsig.capture.CaptureInfo` for a stream's attributes (``n_samples`` open).

    Raises
    ------
    InputError
        Missing or bad attributes (``sample_rate_hz``, ``wavelength_m``, ...).
    """
    from .capture import CaptureInfo, _check_attrs, _check_shift

    fs, t0, wl, th, vpc = _check_attrs(
        lambda k: meta.get(k, 0.0 if k == "start_time_s" else None), path=source, prefix="")
    shift = _check_shift(meta.get("frequency_shift_hz"), fs, path=source,
                         field="frequency_shift_hz")
    return CaptureInfo(path=str(source), group=None, format="stream", n_samples=1 << 62,
                       sample_rate_hz=fs, start_time_s=t0, wavelength_m=wl,
                       beam_angle_deg=th, volts_per_count=vpc,
                       dtype=str(meta.get("dtype", "int16")), frequency_shift_hz=shift)


# ---------------------------------------------------------------------------------------------
def _put(ds, n0, arr):
    """Write ``arr`` at rows ``n0..`` of a 1-D dataset (h5py's low-level calls: the
    high-level ``ds[a:b] = x`` costs ~0.3 ms of selection parsing per dataset)."""
    from h5py import h5s

    arr = np.ascontiguousarray(arr, dtype=ds.dtype)
    fspace = ds.id.get_space()
    fspace.select_hyperslab((int(n0),), (len(arr),))
    ds.id.write(h5s.create_simple((len(arr),)), fspace, arr)


class LiveTrackWriter:
    """The track file of a live run: HDF5 in SWMR mode, readable while it grows.

    ``/track`` has the datasets and attributes ``ldv process`` writes (plus
    ``detection`` and ``source``); ``/live`` holds per frame ``status`` (int8,
    :data:`STATUS`, names in its ``status_names`` attribute), ``received_wall_s``,
    ``written_wall_s`` (after the row's flush) and ``due_wall_s``.  Readers open it
    with ``h5py.File(path, "r", libver="latest", swmr=True)`` and ``refresh()`` the
    datasets.  The file is at its final name from the start (that is the point) and
    an existing file is refused unless ``force``.
    """

    _LIVE = ("received_wall_s", "written_wall_s", "due_wall_s")

    def __init__(self, path, *, attrs, force=False, chunk_rows=512):
        import h5py

        self.path = Path(path)
        if self.path.exists() and not force:
            raise InputError("output exists (refusing to replace it; --force to)",
                             path=path, field="--output")
        if self.path.is_dir():
            raise InputError("output is a folder", path=path, field="--output")
        try:
            self.f = h5py.File(self.path, "w", libver="latest")
        except OSError as e:
            raise InputError(f"cannot create ({e})", path=path, field="--output") from None
        g = self.f.create_group("track")
        lg = self.f.create_group("live")
        self.ds = {}

        def mk(grp, name, dtype, fill=None):
            kw = {} if fill is None else {"fillvalue": fill}
            self.ds[name] = grp.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype,
                                               chunks=(chunk_rows,), **kw)

        for name in _FLOAT_COLS:
            mk(g, name, np.float64, np.nan)
        mk(g, "valid", np.bool_)
        mk(g, "source", np.int8)
        mk(g, "reason", np.uint8)
        mk(lg, "status", np.int8)
        for name in self._LIVE:
            mk(lg, name, np.float64, np.nan)
        for k, v in attrs.items():
            g.attrs[k] = v
        self.ds["reason"].attrs["codes"] = attrs.get("reason_codes", "")
        lg.attrs["status_names"] = json.dumps(STATUS)
        lg.attrs["note"] = ("velocity_sigma_mps of a row is revised when the next valid "
                            "frame arrives (central slope of the chirp term)")
        self.f.swmr_mode = True
        self.n = 0

    def append(self, rows):
        """Append rows (:class:`LiveRow`) and flush; returns the wall time after the flush."""
        m = len(rows)
        if not m:
            return time.time()
        n0, n1 = self.n, self.n + m
        cols = {name: np.array([getattr(r, name) for r in rows], dtype=np.float64)
                for name in _FLOAT_COLS + ("received_wall_s", "due_wall_s")}
        cols["valid"] = np.array([r.valid for r in rows], dtype=bool)
        cols["source"] = np.array([r.source for r in rows], dtype=np.int8)
        cols["reason"] = np.array([r.reason for r in rows], dtype=np.uint8)
        cols["status"] = np.array([r.status for r in rows], dtype=np.int8)
        for name, ds in self.ds.items():
            ds.id.set_extent((n1,))
            if name in cols:
                _put(ds, n0, cols[name])
        self.n = n1
        self.f.flush()
        now = time.time()
        _put(self.ds["written_wall_s"], n0, np.full(m, now))  # visible with the next flush
        return now

    def rewrite(self, i, row, cols=None):
        """Replace row ``i`` (a :class:`LiveRow`; visible with the next flush), or only
        its columns ``cols``."""
        if cols is not None:
            for name in cols:
                _put(self.ds[name], i, np.array([getattr(row, name)],
                                                dtype=self.ds[name].dtype))
            return
        for name in _FLOAT_COLS:
            _put(self.ds[name], i, np.array([getattr(row, name)], dtype=np.float64))
        _put(self.ds["valid"], i, np.array([row.valid]))
        _put(self.ds["source"], i, np.array([row.source], dtype=np.int8))
        _put(self.ds["reason"], i, np.array([row.reason], dtype=np.uint8))
        _put(self.ds["status"], i, np.array([row.status], dtype=np.int8))

    def close(self):
        if self.f is not None:
            self.f.flush()
            self.f.close()
            self.f = None


# ---------------------------------------------------------------------------------------------
class LiveTrack:
    """Streaming frame assembly, analysis and tracking of one sample stream.

    Parameters
    ----------
    meta : dict
        Stream attributes (``sample_rate_hz``, ``wavelength_m``, ``beam_angle_deg``,
        ``start_time_s``, ``frequency_shift_hz``, ``dtype``; ``wall_time_s`` optional).
    config : ldvsig.pipeline.ProcessConfig
        The ``ldv process`` settings (use :func:`ldvsig.pipeline.fit_max_speed` as it
        does, for the same track).
    writer : LiveTrackWriter, optional
        Where rows go (None: nowhere).
    hooks : sequence of callables
        Called with each list of new rows, in order (stdout printer, navigator, view);
        hooks with a true ``before_disk`` attribute (the stdout printer) run before the
        track file's flush, the others after it.
    spectrogram_bins : int
        Keep this many spectrogram bins per frame for hooks that want them
        (``self.last_spectrogram``), 0: none.
    max_batch : int
        Most frames analysed in one call when the reader is ahead.
    min_batch : int
        Frames analysed together (default 1: each as soon as it is complete; 2 halves the
        per-frame overhead of the analysis for one frame more of latency).
    source : str
        Name of the source (track attribute ``captures``).
    note : callable
        Where notes go (stderr).
    """

    def __init__(self, meta, config, *, writer=None, hooks=(), spectrogram_bins=0,
                 max_batch=25, min_batch=1, source="stream", note=None):
        from .pipeline import TrackStepper, _welch, plan_capture, track_attrs

        self.info = stream_info(meta, source=source)
        self.config = config
        self.plan = plan_capture(self.info, config)
        self.fs = float(self.info.sample_rate_hz)
        self.L = self.plan["frame_len"]
        self.frame_s = self.L / self.fs
        self.welch = _welch(self.fs, config, self.L, self.plan["band_hz"])
        self.lkw = self.welch.line_kwargs(self.L)
        self.stepper = TrackStepper(config, self.plan["scale"])
        self.stepper.start_capture(self.info, self.plan, self.welch)
        self.attrs = track_attrs(config, [self.info], [self.plan], nperseg=self.welch.nperseg,
                                 n_averages=float(self.lkw["n_averages"]))
        self.attrs.update(rate_hz=self.fs / self.L, wavelength_m=float(self.info.wavelength_m),
                          beam_angle_deg=float(self.info.beam_angle_deg),
                          estimator=config.estimator)
        self.writer = writer
        self.hooks = list(hooks)
        self.spec_bins = int(spectrogram_bins)
        self.max_batch = int(max_batch)
        self.min_batch = max(1, int(min_batch))
        self.note = note or (lambda s: print(f"ldv live: {s}", file=sys.stderr, flush=True))
        self.wall0 = meta.get("wall_time_s")
        self.dtype = np.dtype(meta.get("dtype", "int16"))
        self.next_index = 0            # next sample index expected
        self.cur = np.empty(self.L, dtype=self.dtype)
        self.cur_frame = 0
        self.cur_fill = 0
        self.cur_partial = False
        self.ready = []                # complete frames waiting for analysis
        self.n_rows = 0
        self.n_samples = 0
        self.n_dropped_overlap = 0
        self.counts = dict.fromkeys(STATUS.values(), 0)
        self.rec = {k: np.zeros(0, dt) for k, dt in self._REC.items()}  # every row so far
        # spurs: ldv process finds them per block of chunk_s (three probe frames of the
        # block) and masks them in that block; live, the block's spurs are found when it
        # is complete (in a worker thread: three whole-frame FFTs) and masked from the next
        # block on -- one block later than ldv process where a spur appears
        self.spur_search = bool(config.detect_spurs) and not self.stepper.tone
        self.frame_config = config.replace(detect_spurs=False) if self.spur_search \
            else config
        self.fpc = max(1, int(round(config.chunk_s * config.rate_hz)))
        self.block = []                # (frame index, samples, reason) of the current block
        self.block_no = 0
        self.known_spurs = []          # spurs of the last complete block
        self._spur_job = None
        self._pool = None
        self._first_block_done = False
        self.revised_count = 0
        self.latency_disk = []
        self.last_spectrogram = None
        self.spec_freqs_hz = None
        self.last_frame_wall = None

    # -- input --------------------------------------------------------------------------------
    def feed(self, first_sample, x, wall_s):
        """Samples ``x`` starting at stream sample ``first_sample``, read at ``wall_s``."""
        x = np.asarray(x)
        if x.dtype != self.dtype:
            x = x.astype(self.dtype)
        s0 = int(first_sample)
        if s0 < self.next_index:
            k = self.next_index - s0
            self.n_dropped_overlap += min(k, len(x))
            self.note(f"{min(k, len(x))} sample(s) at {s0}.. repeat samples already "
                      "received; ignored")
            if k >= len(x):
                return
            x, s0 = x[k:], self.next_index
        if s0 > self.next_index:
            self._gap(s0, wall_s)
        self.n_samples += len(x)
        pos = 0
        n = len(x)
        while pos < n:
            take = min(self.L - self.cur_fill, n - pos)
            self.cur[self.cur_fill:self.cur_fill + take] = x[pos:pos + take]
            self.cur_fill += take
            pos += take
            if self.cur_fill == self.L:
                if self.cur_partial:
                    self._flush_ready(final=True)
                    self._empty(self.cur_frame, _PARTIAL, wall_s)
                else:
                    self.ready.append((self.cur_frame, self.cur.copy(), wall_s))
                    if len(self.ready) >= self.max_batch:
                        self._flush_ready()
                self.cur_frame += 1
                self.cur_fill = 0
                self.cur_partial = False
        self.next_index = s0 + n
        if len(self.ready) >= self.min_batch:
            self._flush_ready()

    def _gap(self, s0, wall_s):
        """Samples ``next_index .. s0 - 1`` never arrived."""
        lost = s0 - self.next_index
        self.note(f"{lost} sample(s) lost ({lost / self.fs:.3f} s) before sample {s0}")
        self._flush_ready(final=True)
        target = s0 // self.L
        if target > self.cur_frame:
            first_gap = self.cur_frame
            if self.cur_fill:
                self._empty(self.cur_frame, _PARTIAL, wall_s)
                first_gap += 1
            for k in range(first_gap, target):
                self._empty(k, _GAP, wall_s)
            if target > first_gap:
                self.note(f"{target - first_gap} frame(s) without samples marked invalid "
                          "(gap)")
            self.cur_frame = target
            self.cur_fill = 0
            self.cur_partial = False
        fill = s0 - target * self.L
        if fill > self.cur_fill:
            self.cur_partial = True  # the frame misses some of its samples
        self.cur_fill = fill

    # -- analysis -----------------------------------------------------------------------------
    def _flush_ready(self, final=False):
        if not self.ready:
            return
        from .pipeline import analyse_frames

        if self.spur_search and not self._first_block_done:
            # the first block waits for its own spur search, as in ldv process (0.5 s,
            # at the start only): a spur present from the start is never acquired
            if self.ready[-1][0] < self.fpc - 1 and not final:
                return
            self._first_block_done = True
            first = [b for b in self.ready if b[0] < self.fpc]
            if first:
                from .pipeline import _estimate_band, block_spurs, frame_checks

                x0 = np.stack([b[1] for b in first])
                reason0 = frame_checks(x0, clip_fraction=self.config.clip_fraction,
                                       burst_ratio=self.config.burst_ratio)
                self.known_spurs = block_spurs(
                    x0, reason0, self.fs,
                    band_hz=_estimate_band(self.plan["band_hz"], self.fs, self.config))
        batch, self.ready = self.ready, []
        idx = np.array([b[0] for b in batch], dtype=np.int64)
        frames = np.stack([b[1] for b in batch])
        # bad frames (constant, clipped, non-finite, bursts) come back with a reason code
        self._collect_spurs()
        res = analyse_frames(frames, self.fs, self.frame_config, band_hz=self.plan["band_hz"],
                             hole_hz=self.plan["hole_hz"],
                             zero_hz=self.plan["shift_hz"] + self.plan["offset_hz"],
                             welch=self.welch, keep_psd=True, spectrogram_bins=self.spec_bins,
                             start_index=0, spurs=self.known_spurs)
        if self.spur_search:
            self._block_frames(idx, frames, res.reason)
        res = dataclasses.replace(res, start_index=idx * self.L)
        t, dec = self.stepper.step(res)
        if self.spec_bins and res.spectrogram is not None:
            self.last_spectrogram = (t, res.spectrogram)
            nb = res.spectrogram.shape[1]
            self.spec_freqs_hz = (np.arange(nb) + 0.5) * (self.fs / 2) / nb
        first = self.n_rows
        for j in range(len(batch)):
            self._store(self.n_rows + j, idx[j], t[j], dec.f_hz[j], dec.sigma_f_hz[j],
                        dec.width_hz[j], dec.snr_db[j], dec.detection[j], dec.valid[j],
                        dec.source[j], dec.reason[j], None, batch[j][2])
        changed = [first]
        for row in dec.confirmed_earlier:  # a track confirmed now: its first frames
            i = self._row_of_time(row[0], first)
            if i is None:
                continue
            rc = self.rec
            (rc["f_line"][i], rc["sigma_f"][i], rc["width"][i], rc["snr_db"][i],
             rc["detection"][i]) = row[1:6]
            rc["valid"][i], rc["source"][i], rc["reason"][i] = True, row[6], 0
            rc["status"][i] = _OK
            changed.append(i)
        self._emit(first, len(batch), min(changed), confirmed=changed[1:])

    def _block_frames(self, idx, frames, reason):
        """Keep the frames of the current spur block; search a complete block's spurs."""
        for j, k in enumerate(idx):
            b = int(k) // self.fpc
            if b != self.block_no:
                self._search_block()
                self.block_no = b
            self.block.append((int(k), frames[j], int(reason[j])))
            if (int(k) + 1) % self.fpc == 0:
                self._search_block()
                self.block_no = b + 1

    def _search_block(self):
        if not self.block:
            return
        from .pipeline import _estimate_band, block_spurs

        x = np.stack([b[1] for b in self.block])
        reason = np.array([b[2] for b in self.block], dtype=np.uint8)
        self.block = []
        band = _estimate_band(self.plan["band_hz"], self.fs, self.config)
        if self._pool is None:
            import concurrent.futures

            self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
        if self._spur_job is not None:       # the previous search first (in order)
            self.known_spurs = list(self._spur_job.result())
        self._spur_job = self._pool.submit(block_spurs, x, reason, self.fs, band_hz=band)

    def _collect_spurs(self):
        job = self._spur_job
        if job is not None and job.done():
            self.known_spurs = list(job.result())
            self._spur_job = None

    def _row_of_time(self, t, before):
        rt = self.rec["t"]
        lo = max(0, before - 64)
        hit = np.flatnonzero(rt[lo:before] == t)
        return int(lo + hit[-1]) if hit.size else None

    _REC = {"index": np.int64, "t": np.float64, "f_line": np.float64, "sigma_f": np.float64,
            "width": np.float64, "snr_db": np.float64, "detection": np.float64,
            "valid": np.bool_, "source": np.int8, "reason": np.uint8, "status": np.int8,
            "received_wall_s": np.float64, "f_doppler_hz": np.float64,
            "velocity_mps": np.float64, "velocity_sigma_mps": np.float64}

    def _store(self, i, index, t, f, sig, width, snr, det, valid, source, reason, status,
               wall_s):
        rc = self.rec
        if i >= len(rc["t"]):
            cap = max(1024, 2 * len(rc["t"]))
            for k, dt in self._REC.items():
                a = np.full(cap, np.nan) if np.dtype(dt).kind == "f" else np.zeros(cap, dt)
                a[:len(rc[k])] = rc[k]
                rc[k] = a
        if status is None:
            status = _OK if valid else (_BAD if reason >= 6 else _NO_LINE)
        vals = {"index": index, "t": t, "f_line": f, "sigma_f": sig, "width": width,
                "snr_db": snr, "detection": det, "valid": valid, "source": source,
                "reason": reason, "status": status, "received_wall_s": wall_s}
        for k, v in vals.items():
            rc[k][i] = v

    def _empty(self, index, status, wall_s):
        """A frame whose samples did not all arrive: an invalid row, not tracked."""
        from .tracking import REASON_DROPOUT

        i = self.n_rows
        t = self.info.start_time_s + (index * self.L + 0.5 * self.L) / self.fs
        nan = math.nan
        self._store(i, index, t, nan, nan, nan, nan, nan, False, 0, REASON_DROPOUT, status,
                    wall_s)
        self._emit(i, 1, i)

    def _columns(self, a, b):
        """Track columns of rows a..b-1 from the stored tracking values (``track_columns``
        of ``ldv process`` on a window wide enough for the chirp term's slopes)."""
        from .pipeline import track_columns

        rc = self.rec
        v = rc["valid"][:b]
        # the slope of a valid frame uses its valid neighbours: start 2 valid frames before a
        vi = np.flatnonzero(v[:a])
        lo = int(vi[-2]) if len(vi) >= 2 else (int(vi[0]) if len(vi) else a)
        sl = slice(lo, b)
        f_d, vel, sig = track_columns(rc["t"][sl], rc["f_line"][sl], rc["sigma_f"][sl],
                                      rc["width"][sl], rc["valid"][sl], plan=self.plan,
                                      frame_s=self.frame_s, tone=self.stepper.tone)
        return lo, f_d, vel, sig

    def _emit(self, first, n, changed_from, confirmed=()):
        """Rows first..first+n-1 are new; rows from ``changed_from`` on may have changed.

        Earlier rows that changed are rewritten in the file; the hooks (stdout) get them
        again (``revised``) only when their validity changed (``confirmed``), not for a
        refined sigma."""
        rc = self.rec
        end = first + n
        # rows whose chirp-term slope may change: from the valid frame before the change on
        vi = np.flatnonzero(rc["valid"][:changed_from])
        start = int(vi[-1]) if len(vi) else changed_from
        lo, f_d, vel, sig = self._columns(start, end)
        old = {k: rc[k][start:end].copy() for k in ("f_doppler_hz", "velocity_mps",
                                                      "velocity_sigma_mps")}
        off = start - lo
        rc["f_doppler_hz"][start:end] = f_d[off:]
        rc["velocity_mps"][start:end] = vel[off:]
        rc["velocity_sigma_mps"][start:end] = sig[off:]
        revised = []
        for i in range(start, first):   # earlier rows: rewrite the changed ones
            if any(not _same(old[k][i - start], rc[k][i]) for k in old) or \
                    i >= changed_from:
                revised.append(i)
        rows = [self._live_row(i) for i in range(first, end)]
        # the lines on stdout first (hooks with ``before_disk``): a frame is printed as soon
        # as it is decided; then the file's flush (the slower), then the other hooks
        out = [self._live_row(i) for i in sorted(set(confirmed)) if i < first] + rows
        for h in self.hooks:
            if getattr(h, "before_disk", False):
                h(out, self)
        if self.writer is not None:
            conf = set(confirmed)
            for i in revised:
                if i in conf:
                    self.writer.rewrite(i, self._live_row(i))
                else:  # only the chirp term of the sigma moved
                    self.writer.rewrite(i, self._live_row(i), cols=("velocity_sigma_mps",))
            done = self.writer.append(rows)
            self.latency_disk.extend(done - r.received_wall_s for r in rows)
        self.n_rows = end
        for r in rows:
            self.counts[STATUS[r.status]] += 1
        self.revised_count += len(revised)
        for h in self.hooks:
            if not getattr(h, "before_disk", False):
                h(out, self)

    def _live_row(self, i):
        rc = self.rec
        index = int(rc["index"][i])
        due = math.nan if self.wall0 is None else \
            float(self.wall0) + (index + 1) * self.L / self.fs
        return LiveRow(index=index, t=float(rc["t"][i]),
                       f_doppler_hz=float(rc["f_doppler_hz"][i]),
                       velocity_mps=float(rc["velocity_mps"][i]),
                       velocity_sigma_mps=float(rc["velocity_sigma_mps"][i]),
                       snr_db=float(rc["snr_db"][i]), width_hz=float(rc["width"][i]),
                       detection=float(rc["detection"][i]), valid=bool(rc["valid"][i]),
                       source=int(rc["source"][i]), status=int(rc["status"][i]),
                       received_wall_s=float(rc["received_wall_s"][i]), due_wall_s=due,
                       reason=int(rc["reason"][i]), row=i, revised=i < self.n_rows)

    def finish(self):
        """Analyse what is complete; a trailing partial frame is reported, not analysed."""
        self._flush_ready(final=True)
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        if self.cur_fill:
            self.note(f"{self.cur_fill} sample(s) of an incomplete last frame not analysed")


def _same(a, b):
    return (a == b) or (a != a and b != b)


# ---------------------------------------------------------------------------------------------
class _Printer:
    """Print one line per frame on ``out`` (JSON lines or text), flushed per line."""

    before_disk = True  # printed before the track file's flush (see LiveTrack._emit)

    def __init__(self, out, fmt):
        self.out = out
        self.fmt = fmt
        self.latency = []
        self.broken = False     # the reader of ``out`` went away (``| head``)

    def __call__(self, rows, live):
        lines = []
        for r in rows:
            if self.fmt == "jsonl":
                lines.append(r.json())
            else:
                lines.append(r.text())
        try:
            for line in lines:
                self.out.write(line + "\n")
                self.out.flush()
        except BrokenPipeError:
            self.fmt = None
            self.broken = True
            return
        now = time.time()
        self.latency.extend(now - r.received_wall_s for r in rows)


def _percentiles(x):
    if not len(x):
        return math.nan, math.nan, math.nan
    a = np.asarray(x)
    return float(np.median(a)), float(np.percentile(a, 99)), float(a.max())


def run_live(reader, config_for, *, output=None, force=False, fmt=None, out=None, hooks=(),
             spectrogram_bins=0, extra_readers=(), on_event=None, note=None, source="stream",
             min_batch=1):
    """Run the live path until the source ends or SIGINT/SIGTERM arrives.

    Parameters
    ----------
    reader : ldvsig.stream.StreamReader
        The started sample source.
    config_for : callable
        ``config_for(info) -> ProcessConfig`` once the stream's attributes are known
        (the CLI fits the speed range to the sample rate there, as ``ldv process``).
    output : str, optional
        Track file (HDF5 SWMR).
    force : bool
        Replace an existing output.
    fmt : {"jsonl", "text", None}
        Lines on ``out`` (default stdout).
    hooks : sequence of callables
        Extra row hooks (``hook(rows, live)``), e.g. the navigator and the view; a hook
        may have ``close()``.
    spectrogram_bins : int
        Spectrogram bins per frame kept for the hooks.
    extra_readers : sequence of (StreamReader, callable)
        Further sources (e.g. the IMU) and the handler of their events
        (``handler(kind, payload)``), drained between sample blocks.
    note : callable, optional
        Where notes go (default: stderr, ``ldv live: ...``).
    source : str
        Name of the source for the track attributes.
    min_batch : int
        Frames analysed together (:class:`LiveTrack`).

    Returns
    -------
    dict
        Summary: ``frames``, ``counts`` (per status), ``samples``, ``latency_disk_s`` and
        ``latency_stdout_s`` (median, p99, max), ``signal`` (the one that stopped it, or
        None), ``live`` (the LiveTrack), ``pipe_closed`` (the reader of the lines went
        away; without a track file or hooks that ends the run).
    """
    note = note or (lambda s: print(f"ldv live: {s}", file=sys.stderr, flush=True))
    out = sys.stdout if out is None else out
    stop = {"sig": None}

    def on_signal(signum, frame):
        stop["sig"] = signum

    old = {}
    for s in (signal.SIGINT, signal.SIGTERM):
        try:
            old[s] = signal.signal(s, on_signal)
        except ValueError:  # not the main thread (library use): no handlers
            pass
    live = writer = live_meta = None
    printer = _Printer(out, fmt) if fmt else None
    error = None
    try:
        while stop["sig"] is None:
            for rd, handler in extra_readers:
                while True:
                    try:
                        ev = rd.events.get_nowait()
                    except queue.Empty:
                        break
                    handler(ev[0], ev[1:])
            try:
                ev = reader.events.get(timeout=0.05)
            except queue.Empty:
                continue
            kind = ev[0]
            if kind == "note":
                note(ev[1])
            elif kind == "error":
                error = ev[1]
                break
            elif kind == "end":
                note(f"{ev[1]}")
                break
            elif kind == "meta":
                if live is not None:
                    m = ev[1]
                    same = all(math.isclose(float(m.get(k) or 0.0),
                                            float(live_meta.get(k) or 0.0), rel_tol=1e-12)
                               for k in ("sample_rate_hz", "wavelength_m", "beam_angle_deg",
                                         "frequency_shift_hz", "start_time_s"))
                    if not same or m.get("dtype") != live_meta.get("dtype"):
                        error = (f"{source}: the stream's attributes changed on reconnect "
                                 f"({m}); stopping")
                        break
                    continue
                live_meta = ev[1]
                info = stream_info(live_meta, source=source)
                cfg = config_for(info)
                from .pipeline import _load_fftw_wisdom

                _load_fftw_wisdom()
                live = LiveTrack(live_meta, cfg, hooks=[], spectrogram_bins=spectrogram_bins,
                                 source=source, note=note, min_batch=min_batch)
                if output is not None:
                    writer = LiveTrackWriter(output, attrs=live.attrs, force=force)
                    live.writer = writer
                live.hooks = ([printer] if printer else []) + list(hooks)
                for h in hooks:
                    if hasattr(h, "start"):
                        h.start(live)
            elif kind == "data":
                if live is None:
                    continue
                live.feed(ev[1], ev[2], ev[3])
                if on_event is not None:
                    on_event(live)
                if printer is not None and printer.broken and output is None and not hooks:
                    break           # the lines were the only product and nobody reads them
    except InputError:
        raise
    finally:
        reader.stop()
        for rd, _ in extra_readers:
            rd.stop()
        if live is not None:
            try:
                live.finish()
            finally:
                for h in hooks:
                    if hasattr(h, "close"):
                        h.close()
                if writer is not None:
                    writer.close()
        for s, h in old.items():
            signal.signal(s, h)
    if error is not None and live is None:
        raise InputError(error)
    if error is not None:
        note(error)
    return {"frames": 0 if live is None else live.n_rows,
            "counts": {} if live is None else live.counts,
            "samples": 0 if live is None else live.n_samples,
            "latency_disk_s": _percentiles([] if live is None else live.latency_disk),
            "latency_stdout_s": _percentiles(printer.latency if printer else []),
            "signal": stop["sig"], "error": error, "live": live,
            "pipe_closed": bool(printer is not None and printer.broken)}
