"""The live view of ``ldv live --view``: waterfall with the track, speed, SNR, trajectory.

The pipeline only hands compact updates (new track rows, the frames' spectrogram rows
averaged into a few hundred bins, new solution positions) to a queue; a separate
process draws them, so drawing never slows the pipeline (when the drawer falls
behind, view updates are dropped -- never samples or track rows).  Two modes:

``PNG path``
    headless: the figure is rewritten (atomically) at ``rate_hz``, for a browser or
    an image viewer that reloads it, or a remote machine.
``"window"``
    a matplotlib window redrawn at ``rate_hz`` (needs a display).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import queue
import time

import numpy as np

__all__ = ["LiveView", "render_view"]


def render_view(state, *, fig=None, span_s=20.0):
    """Draw the view of ``state`` (dict of arrays, see :class:`LiveView`); returns the figure.

    Panels: spectrogram waterfall (dB, frequency in MHz against time) with the tracked
    Doppler frequency of valid frames over it; speed (m/s, invalid frames as red ticks
    at the bottom); SNR (dB); and with navigation the trajectory (east/north, m, from
    the first solution).
    """
    import matplotlib.pyplot as plt

    nav = state.get("nav_en") is not None and len(state["nav_en"]) > 0
    if fig is None:
        fig = plt.figure(figsize=(12, 7.5), dpi=80)
    fig.clf()
    gs = fig.add_gridspec(3, 2 if nav else 1, width_ratios=[2.2, 1] if nav else None,
                          height_ratios=[2, 1, 1], hspace=0.35, wspace=0.25)
    ax_s = fig.add_subplot(gs[0, 0])
    ax_v = fig.add_subplot(gs[1, 0], sharex=ax_s)
    ax_n = fig.add_subplot(gs[2, 0], sharex=ax_s)
    t = state["t"]
    t_end = float(t[-1]) if len(t) else 0.0
    t0 = t_end - span_s
    spec_t, spec = state.get("spec_t"), state.get("spec")
    if spec is not None and len(spec_t):
        fr = state["spec_f_hz"]
        keep = spec_t >= t0
        spec_t, spec = spec_t[keep], spec[keep]
    if spec is not None and len(spec_t):
        # rows on a regular time grid (updates the drawer dropped leave gaps, not shifts)
        d = np.diff(spec_t)
        dt = float(d[d > 0].min()) if np.any(d > 0) else 0.02
        col = np.rint((spec_t - spec_t[0]) / dt).astype(int)
        img = np.full((col[-1] + 1, spec.shape[1]), np.nan)
        img[col] = 10.0 * np.log10(np.maximum(spec.astype(np.float64), 1e-30))
        for k in np.flatnonzero(np.isnan(img[:, 0]))[:2000]:  # short holes: hold the row
            if k > 0 and k - (col[np.searchsorted(col, k) - 1]) <= 3:
                img[k] = img[k - 1]
        lo, hi = np.nanpercentile(img, [5, 99.8])
        ax_s.imshow(img.T, origin="lower", aspect="auto", cmap="viridis", vmin=lo, vmax=hi,
                    extent=[spec_t[0] - dt / 2, spec_t[0] + (col[-1] + 0.5) * dt, 0,
                            (fr[-1] + 0.5 * (fr[1] - fr[0])) * 1e-6],
                    interpolation="nearest")
        fmax = state.get("f_max_hz")
        if fmax:
            ax_s.set_ylim(0, min(fmax * 1.15, fr[-1]) * 1e-6)
    valid = state["valid"]
    ax_s.plot(t[valid], state["f_hz"][valid] * 1e-6, ".", color="w", ms=2.5,
              label="track (valid frames)")
    ax_s.set_ylabel("frequency (MHz)")
    inview = t >= t0
    ax_s.set_title(f"live LDV: t = {t_end:.2f} s, {int(valid[inview].sum())} of "
                   f"{int(inview.sum())} frames valid in view", loc="left", fontsize=10)
    ax_s.legend(loc="upper left", fontsize=8, framealpha=0.6)
    ax_v.plot(t, np.where(valid, state["v"], np.nan), "-", color="C0", lw=1.2)
    if len(t) and (~valid).any():
        vv = state["v"][valid]
        y0 = float(np.nanmin(vv)) if len(vv) else 0.0
        ax_v.plot(t[~valid], np.full((~valid).sum(), y0), "|", color="C3", ms=8,
                  label="invalid frame")
        ax_v.legend(loc="upper left", fontsize=8)
    ax_v.set_ylabel("speed (m/s)")
    last_v = state["v"][valid][-1] if valid.any() else math.nan
    ax_v.set_title(f"speed {last_v:.3f} m/s", loc="left", fontsize=9)
    ax_n.plot(t, state["snr"], "-", color="C2", lw=1.0)
    ax_n.set_ylabel("SNR (dB)")
    ax_n.set_xlabel("time (s)")
    ax_s.set_xlim(max(t0, float(t[0]) if len(t) else 0.0), t_end + 1e-9)
    for ax in (ax_s, ax_v):
        ax.tick_params(labelbottom=False)
    if nav:
        ax_m = fig.add_subplot(gs[:, 1])
        en = state["nav_en"]
        ax_m.plot(en[:, 0], en[:, 1], "-", color="C1", lw=1.5)
        ax_m.plot(en[-1, 0], en[-1, 1], "o", color="C3", ms=6, label="now")
        ax_m.plot(0, 0, "s", color="k", ms=5, label="start")
        ax_m.set_aspect("equal", adjustable="datalim")
        ax_m.set_xlabel("east (m)")
        ax_m.set_ylabel("north (m)")
        ax_m.set_title("SINS/LDV trajectory", loc="left", fontsize=10)
        ax_m.legend(fontsize=8)
        ax_m.grid(alpha=0.3)
    return fig


def _drawer(q, target, rate_hz, span_s, max_rows):
    """The drawing process: keep the last ``span_s`` of updates, draw at ``rate_hz``."""
    import matplotlib

    if target != "window":
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = ("t", "v", "f_hz", "valid", "snr")
    buf = {k: [] for k in keys}
    spec_t, spec = [], []
    nav_en = []
    f_axis = None
    fig = None
    period = 1.0 / rate_hz
    last = 0.0
    done = False
    dirty = False
    while not done:
        try:
            msg = q.get(timeout=period / 4)
        except queue.Empty:
            msg = None
        if msg is not None:
            if msg[0] == "stop":
                done = True
            elif msg[0] == "rows":
                for k, v in zip(keys, msg[1:], strict=True):
                    buf[k].extend(v)
                dirty = True
            elif msg[0] == "spec":
                f_axis = msg[1]
                spec_t.extend(msg[2])
                spec.extend(msg[3])
            elif msg[0] == "nav":
                nav_en.extend(msg[1])
        now = time.monotonic()
        if (dirty and now - last >= period) or (done and dirty):
            for k in keys:
                del buf[k][:-max_rows]
            del spec_t[:-max_rows]
            del spec[:-max_rows]
            state = {k: np.asarray(buf[k]) for k in keys}
            state["valid"] = state["valid"].astype(bool)
            if spec:
                state.update(spec_t=np.asarray(spec_t), spec=np.asarray(spec),
                             spec_f_hz=f_axis)
                vf = state["f_hz"][state["valid"]]
                state["f_max_hz"] = float(np.nanmax(vf)) if len(vf) else None
            if nav_en:
                state["nav_en"] = np.asarray(nav_en)
            if len(state["t"]):
                fig = render_view(state, fig=fig, span_s=span_s)
                if target == "window":
                    plt.pause(0.001)
                else:
                    tmp = f"{target}.tmp.png"
                    fig.savefig(tmp)
                    os.replace(tmp, target)
            last = now
            dirty = False


class LiveView:
    """Row hook of ``ldv live`` feeding the drawing process (see the module notes).

    Parameters
    ----------
    target : str
        A PNG path (headless) or ``"window"``.
    rate_hz : float
        Redraws per second.
    span_s : float
        Seconds of track shown.
    nav : nav.live.LiveNavHook, optional
        Its solution rows are drawn as the trajectory.
    """

    def __init__(self, target, *, rate_hz=2.0, span_s=20.0, nav=None):
        self.target = str(target)
        self.nav = nav
        self.span_s = float(span_s)
        ctx = mp.get_context("spawn")
        self.q = ctx.Queue(maxsize=512)
        self.dropped = 0
        self._nav_seen = 0
        self._ref = None
        if nav is not None:
            nav.view_rows = []
        self.proc = ctx.Process(target=_drawer, args=(self.q, self.target, float(rate_hz),
                                                      self.span_s, 4000), daemon=True)
        self.proc.start()

    def _put(self, msg):
        try:
            self.q.put_nowait(msg)
        except queue.Full:
            self.dropped += 1

    def __call__(self, rows, live):
        self._put(("rows", [r.t for r in rows], [r.velocity_mps for r in rows],
                   [r.f_doppler_hz + live.plan["shift_hz"] + live.plan["offset_hz"]
                    if r.valid else math.nan for r in rows], [r.valid for r in rows],
                   [r.snr_db for r in rows]))
        if live.last_spectrogram is not None:
            t, sp = live.last_spectrogram
            live.last_spectrogram = None
            self._put(("spec", live.spec_freqs_hz, list(t), list(sp.astype(np.float32))))
        if self.nav is not None:
            self._nav_rows()

    def _nav_rows(self):
        rows = self.nav.view_rows
        if not rows:
            return
        self.nav.view_rows = []
        en = []
        for r in rows:
            lat, lon = math.radians(r[1]), math.radians(r[2])
            if self._ref is None:
                self._ref = (lat, lon)
            lat0, lon0 = self._ref
            en.append(((lon - lon0) * 6378137.0 * math.cos(lat0), (lat - lat0) * 6378137.0))
        self._put(("nav", en))

    def close(self):
        try:
            self.q.put(("stop",), timeout=1.0)
        except queue.Full:
            pass
        self.proc.join(timeout=10.0)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(timeout=5.0)
        # updates the drawer never took must not hold the process at exit (the queue's
        # feeder thread would wait for a reader that is gone)
        self.q.cancel_join_thread()
        self.q.close()
