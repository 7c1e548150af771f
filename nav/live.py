"""The forward SINS/LDV filter live: IMU increments and LDV frames as they arrive.

:class:`LiveNavigator` runs the error-state filter of :mod:`nav.filter` (the same
strapdown, error model, LDV measurement model of :mod:`nav.aiding`, ZUPT and
chi-square gate as ``ldv navigate``) causally, with one solution row per LDV frame:

1. Alignment: the IMU increments of the initial stand-still (``static_s``, from the
   flags or the IMU stream's header) are buffered; at its end the coarse alignment
   (:func:`nav.align.coarse_align`) and the static fine alignment (ZUPT every
   ``update_interval_s`` over the buffered stand-still) run at once, as in
   :func:`nav.navigate.navigate`.  No rows before that.
2. Then every LDV frame at time t: the IMU increments up to t are integrated, the
   covariance is propagated over them, and a valid frame is applied as a
   one-frame LDV velocity update (residual ``v_INS - C~ u s / (1 + K~)``, R from the
   frame's ``velocity_sigma_mps`` and the cross-track term ``ldv_cross_psd / T_frame``:
   the same white cross-track model as the batch filter's epoch means, per frame),
   gated at ``gate_probability`` and fed back.  The row is written at once.
   A frame waits until the IMU has reached its time (IMU lag); frames older than the
   last IMU-integrated instant are propagated-only rows (never applied late).

What the batch filter does and this one does not (yet): in-motion alignment, ZUPT at
later stops, displacement updates, the RTS smoother and the epoch-mean referral of
frame residuals (not needed: each frame is applied at its own time).
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque

import numpy as np

from ldvsig.errors import InputError

__all__ = ["LiveNavigator", "NavRow", "LiveNavHook", "LiveNavWriter", "serve_imu"]

_DEG = math.pi / 180.0


class NavRow(tuple):
    """(t, lat_deg, lon_deg, h_m, vel_enu (3,), att_deg (3,), ldv_scale_error,
    ldv_mount_yaw_rad, kind, frame_t, frame_wall_s) of one solution (kind: 0 propagated,
    1 ZUPT, 2 LDV accepted, 4 LDV rejected)."""

    __slots__ = ()


class LiveNavigator:
    """The forward SINS/LDV filter, fed IMU records and LDV frames in time order.

    Parameters
    ----------
    lat_deg, lon_deg, height_m : float
        Start position (deg, deg, m).
    static_s : float
        Initial stand-still, s (>= 10 s of IMU for the coarse alignment).
    mount_yaw_deg, mount_pitch_deg : float
        Nominal LDV mount angles, deg.
    options : nav.navigate.NavOptions, optional
        Filter options (layout, tuning, gate, ZUPT sigma, cross-track PSD ...).
    frame_s : float
        LDV frame length, s (cross-track noise of one frame).
    """

    def __init__(self, *, lat_deg, lon_deg, height_m=0.0, static_s, mount_yaw_deg=0.0,
                 mount_pitch_deg=0.0, options=None, frame_s=0.02):
        from .navigate import NavOptions

        self.o = options or NavOptions()
        self.lat0 = float(lat_deg) * _DEG
        self.lon0 = float(lon_deg) * _DEG
        self.h0 = float(height_m)
        self.static_s = float(static_s)
        if not self.static_s >= 1.0:
            raise InputError("live navigation needs an initial stand-still (static_s >= 1 s)",
                             field="--static", value=static_s)
        self.ldv0 = (0.0, float(mount_yaw_deg) * _DEG, float(mount_pitch_deg) * _DEG)
        self.frame_s = float(frame_s)
        self.imu = deque()          # pending (t, dtheta, dvel) rows
        self.static = []            # buffered stand-still rows
        self.t_imu = None           # time of the last IMU record received
        self.t_prev = None          # end time of the last record integrated
        self.dt_last = None
        self.filt = None
        self.pending = deque()      # LDV frames waiting for the IMU
        self.t0 = None
        self.stats = {"ldv_accepted": 0, "ldv_rejected": 0, "rows": 0}
        from .error_model import layout_for

        self.layout = layout_for(self.o.layout)
        from .filter import chi2_threshold

        self._gates = {m: chi2_threshold(self.o.gate_probability, m) for m in (2, 3)}
        self._rejected = 0

    @property
    def aligned(self):
        return self.filt is not None

    # -- IMU ----------------------------------------------------------------------------------
    def add_imu(self, t, dtheta, dvel):
        """IMU records (times (k,), increments (k, 3)); returns new solution rows."""
        t = np.asarray(t, dtype=float).reshape(-1)
        dtheta = np.asarray(dtheta, dtype=float).reshape(-1, 3)
        dvel = np.asarray(dvel, dtype=float).reshape(-1, 3)
        for j in range(len(t)):
            if self.t_imu is not None and not t[j] > self.t_imu:
                continue  # a repeated or out-of-order record
            row = (float(t[j]), dtheta[j], dvel[j])
            self.t_imu = row[0]
            if self.t0 is None:
                self.t0 = row[0]
            if self.filt is None:
                self.static.append(row)
            else:
                self.imu.append(row)
        out = []
        if self.filt is None and self.t_imu is not None and \
                self.t_imu >= self.t0 + self.static_s:
            self._align()
            out.extend(self._drain_pending())
        elif self.filt is not None:
            out.extend(self._drain_pending())
        return out

    def _intervals(self, ts):
        dt = np.diff(np.concatenate([[self.t_prev if self.t_prev is not None else
                                      ts[0] - (ts[1] - ts[0] if len(ts) > 1 else 0.005)],
                                     ts]))
        return dt

    def _align(self):
        from .align import coarse_align
        from .filter import ErrorStateFilter
        from .navigate import _DEG as deg
        from .navigate import position_sigmas
        from .strapdown import initial_state

        tn = self.o.tuning
        ts = np.array([r[0] for r in self.static])
        dth = np.array([r[1] for r in self.static])
        dv = np.array([r[2] for r in self.static])
        ca = coarse_align(dth, dv, t=ts, lat=self.lat0, h=self.h0,
                          gyro_bias_sigma_radps=tn.gyro_bias_deg_h * deg / 3600.0,
                          accel_bias_sigma_mps2=tn.accel_bias_mg * 9.80665e-3)
        base = {"dv_E": 0.01, "dv_N": 0.01, "dv_U": 0.01,
                **position_sigmas(self.o.position_sigma_m, self.lat0, self.h0)}
        base.update(tn.sensor_sigmas(self.layout))
        hsig = max(ca.phi_sigma[2], 0.5 * _DEG) if self.o.heading_sigma_deg is None \
            else self.o.heading_sigma_deg * _DEG
        base.update(phi_E=max(ca.phi_sigma[0], 1e-4), phi_N=max(ca.phi_sigma[1], 1e-4),
                    phi_U=hsig)
        t_start = float(ts[0] - (ts[1] - ts[0]))
        nav0 = initial_state(lat=self.lat0, lon=self.lon0, h=self.h0, t=t_start,
                             mat_nb=ca.mat_nb)
        vertical = "free" if self.layout.vertical else "hold"
        self.filt = ErrorStateFilter(self.layout, tn, nav0, base, ldv_params=self.ldv0,
                                     vertical=vertical)
        self.t_prev = t_start
        # fine alignment: ZUPT every update interval over the buffered stand-still
        T = self.o.update_interval_s
        edges = np.arange(t_start + T, ts[-1] + 1e-9, T)
        a = 0
        from . import aiding

        for e in edges:
            b = int(np.searchsorted(ts, e + 1e-9, side="right"))
            if b > a:
                self._integrate(ts[a:b], dth[a:b], dv[a:b])
                z, h, r = aiding.zupt_update(self.layout, self.filt.nav.vel_n,
                                             sigma_mps=self.o.zupt_sigma_mps)
                res = self.filt.update(z, self.filt.pad(h), r, gate=None)
                if res.accepted:
                    self.filt.feedback()
            a = b
        if a < len(ts):
            self._integrate(ts[a:], dth[a:], dv[a:])
        self.static = []
        self.stats["aligned_at_s"] = float(self.t_prev)
        self.stats["alignment_euler_deg"] = np.degrees(
            _euler(self.filt.nav.quat_nb)).tolist()

    def _integrate(self, ts, dth, dv):
        """Strapdown over records (times ts) and one covariance step over them."""
        f = self.filt
        dt = np.diff(np.concatenate([[self.t_prev], ts]))
        hist, dvc = f.integrate(ts, dth, dv, dt)
        from . import rotations as rot

        c = rot.quat_to_mat(hist.quat_nb)
        fn = np.einsum("kij,kj->ki", c, dvc).sum(0) / max(dt.sum(), 1e-9)
        f.propagate(hist.lat[-1:], hist.h[-1:], hist.vel_n[-1:], c[-1:], fn[None],
                    np.array([dt.sum()]))
        self.t_prev = float(ts[-1])

    # -- LDV ----------------------------------------------------------------------------------
    def add_frame(self, t, speed_mps, sigma_mps, valid, wall_s=math.nan):
        """An LDV frame (time s, speed m/s, 1-sigma m/s, validity); returns new rows."""
        self.pending.append((float(t), float(speed_mps), float(sigma_mps), bool(valid),
                             float(wall_s)))
        if self.filt is None:
            # before the alignment: frames inside the stand-still are not used
            while self.pending and self.t0 is not None and \
                    self.pending[0][0] <= self.t0 + self.static_s:
                self.pending.popleft()
            return []
        return self._drain_pending()

    def _drain_pending(self):
        out = []
        while self.pending and self.t_imu is not None and \
                self.pending[0][0] <= self.t_imu + 1e-6:  # (time stamps a rounding apart)
            fr = self.pending.popleft()
            out.append(self._frame(*fr))
        return out

    def _frame(self, t, speed, sigma, valid, wall_s):
        from . import aiding
        from . import rotations as rot

        f = self.filt
        if t > self.t_prev:
            k = 0
            while k < len(self.imu) and self.imu[k][0] <= t + 1e-6:
                k += 1
            if k:
                rows = [self.imu.popleft() for _ in range(k)]
                self._integrate(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
                                np.array([r[2] for r in rows]))
        kind = 0
        if valid and math.isfinite(speed) and t >= self.t_prev - 0.5 * self.frame_s:
            c = rot.quat_to_mat(f.nav.quat_nb[None])
            sig = sigma if math.isfinite(sigma) and sigma > 0 else \
                self.o.ldv_speed_sigma_rel * abs(speed) + self.o.ldv_speed_sigma_floor_mps
            w, wy, wp, ax = aiding.ldv_velocity_frames(c, np.array([speed]),
                                                        scale_error=f.ldv_scale,
                                                        mount_yaw=f.ldv_yaw,
                                                        mount_pitch=f.ldv_pitch)
            z, h, r = aiding.ldv_velocity_update(
                self.layout, f.nav.vel_n[None], w, wy, wp, ax, np.array([sig]),
                scale_error=f.ldv_scale,
                cross_sigma_mps=math.sqrt(self.o.ldv_cross_psd / self.frame_s))
            m = len(z)
            gate = None if self._rejected >= self.o.gate_max_rejections * 50 else \
                self._gates[m]
            res = f.update(z, f.pad(h), r, gate=gate)
            if res.accepted:
                f.feedback()
                kind = 2
                self._rejected = 0
                self.stats["ldv_accepted"] += 1
            else:
                kind = 4
                self._rejected += 1
                self.stats["ldv_rejected"] += 1
        nav = f.nav
        vel = nav.vel_n
        att = np.degrees(_euler(nav.quat_nb))
        self.stats["rows"] += 1
        return NavRow((float(nav.t), math.degrees(nav.lat), math.degrees(nav.lon), float(nav.h),
                       vel.copy(), att, f.ldv_scale, f.ldv_yaw - self.ldv0[1], kind, t,
                       wall_s))


def _euler(quat_nb):
    from . import rotations as rot

    return rot.quat_nb_to_euler(np.asarray(quat_nb)[None])[0]


# ---------------------------------------------------------------------------------------------
class LiveNavWriter:
    """The solution file of a live run: the spec's ``/nav`` (t, lla, vel_enu, att_deg,
    ldv_scale_error, ldv_mount_yaw_rad) plus ``/nav/update_kind``, ``/nav/ldv_t`` and
    ``/nav/written_wall_s``, ``/nav/frame_wall_s``, in HDF5 SWMR mode (one row per LDV
    frame)."""

    _COLS = {"t": (), "lla": (3,), "vel_enu": (3,), "att_deg": (3,), "ldv_scale_error": (),
             "ldv_mount_yaw_rad": (), "ldv_t": (), "frame_wall_s": (), "written_wall_s": ()}

    def __init__(self, path, *, force=False, attrs=None):
        from pathlib import Path

        import h5py

        from ldvsig.errors import InputError as _IE

        p = Path(path)
        if p.exists() and not force:
            raise _IE("output exists (refusing to replace it; --force to)", path=path,
                      field="--nav-output")
        self.f = h5py.File(p, "w", libver="latest")
        g = self.f.create_group("nav")
        self.ds = {}
        for name, shape in self._COLS.items():
            self.ds[name] = g.create_dataset(name, shape=(0,) + shape,
                                             maxshape=(None,) + shape, dtype=np.float64,
                                             chunks=(256,) + shape)
        self.ds["update_kind"] = g.create_dataset("update_kind", shape=(0,), maxshape=(None,),
                                                  dtype=np.int8, chunks=(256,))
        g.attrs["mode"] = "ins+ldv"
        g.attrs["filter"] = "live forward error-state filter, one LDV update per frame"
        for k, v in (attrs or {}).items():
            g.attrs[k] = v
        self.f.swmr_mode = True
        self.n = 0

    def append(self, rows):
        if not rows:
            return time.time()
        m = len(rows)
        n0, n1 = self.n, self.n + m
        cols = {"t": [r[0] for r in rows], "lla": [(r[1], r[2], r[3]) for r in rows],
                "vel_enu": [r[4] for r in rows], "att_deg": [r[5] for r in rows],
                "ldv_scale_error": [r[6] for r in rows],
                "ldv_mount_yaw_rad": [r[7] for r in rows], "ldv_t": [r[9] for r in rows],
                "frame_wall_s": [r[10] for r in rows], "update_kind": [r[8] for r in rows]}
        for name, ds in self.ds.items():
            ds.resize(n1, axis=0)
            if name in cols:
                ds[n0:n1] = np.asarray(cols[name], dtype=ds.dtype)
        self.n = n1
        self.f.flush()
        now = time.time()
        self.ds["written_wall_s"][n0:n1] = now
        return now

    def close(self):
        if self.f is not None:
            self.f.flush()
            self.f.close()
            self.f = None


class LiveNavHook:
    """Glue of :class:`LiveNavigator` to ``ldv live``: IMU events in, LDV rows in, rows out.

    ``latency`` collects, per solution row, the wall time from the LDV frame's last sample
    being read to the row being flushed to disk (or made, without a file), s.
    """

    def __init__(self, reader, *, init, output=None, force=False, options=None, note=None):
        self.reader = reader
        self.init = dict(init)
        self.output = output
        self.force = force
        self.options = options
        self.note = note or (lambda s: print(f"ldv live: {s}", file=sys.stderr, flush=True))
        self.nav = None
        self.writer = None
        self.latency = []
        self.filter_s = []
        self._imu_meta = None
        self.view_rows = None       # a live view sets a list here and takes the rows

    @classmethod
    def from_args(cls, args, note=None):
        from ldvsig.stream import open_source

        from .navigate import NavOptions

        init = {"lat_deg": args.lat, "lon_deg": args.lon, "height_m": args.height,
                "static_s": args.static, "mount_yaw_deg": args.mount_yaw,
                "mount_pitch_deg": args.mount_pitch}
        reader = open_source(args.imu, {"kind": "imu"}, kind="imu", stall_s=args.stall)
        return cls(reader, init=init, output=args.nav_output, force=args.force,
                   options=NavOptions(layout=args.filter), note=note)

    def start(self, live):
        self.frame_s = live.frame_s
        if self.output is not None and self.writer is None:
            self.writer = LiveNavWriter(self.output, force=self.force)

    def _make_nav(self):
        init = dict(self.init)
        for k in ("lat_deg", "lon_deg", "height_m", "static_s", "mount_yaw_deg",
                  "mount_pitch_deg"):
            if init.get(k) is None and self._imu_meta and self._imu_meta.get(k) is not None:
                init[k] = float(self._imu_meta[k])
        missing = [k for k in ("lat_deg", "lon_deg", "static_s") if init.get(k) is None]
        if missing:
            raise InputError("live navigation needs the start: give --lat --lon --static "
                             "(or an IMU header with them)", field="--imu",
                             value=missing)
        self.nav = LiveNavigator(lat_deg=init["lat_deg"], lon_deg=init["lon_deg"],
                                 height_m=init.get("height_m") or 0.0,
                                 static_s=init["static_s"],
                                 mount_yaw_deg=init.get("mount_yaw_deg") or 0.0,
                                 mount_pitch_deg=init.get("mount_pitch_deg") or 0.0,
                                 options=self.options, frame_s=getattr(self, "frame_s", 0.02))

    def on_imu_event(self, kind, payload):
        if kind == "meta":
            self._imu_meta = payload[0]
            if self.nav is None:
                self._make_nav()
        elif kind == "data":
            if self.nav is None:
                self._make_nav()
            rec = payload[1]
            tick = time.perf_counter()
            rows = self.nav.add_imu(rec["t"], rec["dtheta"], rec["dvel"])
            if rows:
                self.filter_s.append((time.perf_counter() - tick) / len(rows))
            self._out(rows)
        elif kind == "note":
            self.note(f"IMU: {payload[0]}")
        elif kind == "error":
            self.note(f"IMU: {payload[0]}")

    def __call__(self, rows, live):
        if self.nav is None:
            if self.init.get("static_s") is None:
                return
            self._make_nav()
        # the IMU may be ahead: take what has arrived before the frames
        while True:
            try:
                ev = self.reader.events.get_nowait()
            except Exception:  # noqa: BLE001 - queue.Empty
                break
            self.on_imu_event(ev[0], ev[1:])
        out = []
        tick = time.perf_counter()
        for r in rows:
            if r.revised:  # a frame confirmed later (M-of-N): too late to apply, skipped
                continue
            out.extend(self.nav.add_frame(r.t, r.velocity_mps, r.velocity_sigma_mps, r.valid,
                                          r.received_wall_s))
        if out:
            self.filter_s.append((time.perf_counter() - tick) / len(out))
        self._out(out)

    def _out(self, rows):
        if not rows:
            return
        now = self.writer.append(rows) if self.writer is not None else time.time()
        if self.view_rows is not None:
            self.view_rows.extend(rows)
        self.latency.extend(now - r[10] for r in rows if math.isfinite(r[10]))

    def close(self):
        if self.writer is not None:
            self.writer.close()
        self.reader.stop()

    def summary(self):
        if self.nav is None or not self.nav.aligned:
            return "navigation: not aligned (no IMU stand-still seen)"
        lat = np.asarray(self.latency)
        s = self.nav.stats
        txt = (f"navigation: {s['rows']} solution rows, LDV updates {s['ldv_accepted']} "
               f"accepted / {s['ldv_rejected']} rejected")
        if len(lat):
            txt += (f", row {1e3 * np.median(lat):.1f} ms after the frame's last sample "
                    f"(p99 {1e3 * np.percentile(lat, 99):.1f} ms)")
        return txt


# ---------------------------------------------------------------------------------------------
def serve_imu(drive_path, dest, *, speed=1.0, wall_time_s=None, stdout=None):
    """Stream a drive's /imu as an IMU stream (header with /init and /ldv mount attrs).

    ``dest``, ``speed``, ``wall_time_s`` and ``stdout`` as for
    :func:`ldvsig.stream.serve_stream`.

    Returns the number of records sent.
    """
    from ldvsig.stream import IMU_RECORD, serve_stream

    from .drive import load_drive

    d = load_drive(drive_path, parts=("imu", "init"))
    rec = np.zeros(len(d.imu_t), dtype=IMU_RECORD)
    rec["t"] = d.imu_t
    rec["dtheta"] = d.dtheta
    rec["dvel"] = d.dvel
    dt = float(np.median(np.diff(d.imu_t)))
    meta = {"kind": "imu", "rate_hz": 1.0 / dt, "start_time_s": float(d.imu_t[0]) - dt}
    meta.update({k: float(v) for k, v in (d.init or {}).items()})
    import h5py

    with h5py.File(drive_path, "r") as f:
        if "ldv" in f:
            for k in ("mount_yaw_deg", "mount_pitch_deg"):
                if k in f["ldv"].attrs:
                    meta[k] = float(f["ldv"].attrs[k])
    return serve_stream(dest, meta, [rec], speed=speed, chunk=1, wall_time_s=wall_time_s,
                        stdout=stdout,
                        note=lambda s: print(f"ldv simulate imu: {s}", file=sys.stderr))
