"""Report of navigation results: figures (PNG) and a markdown summary.

``ldv report NAV.h5 [NAV2.h5 ...] --drive DRIVE.h5 -o DIR`` writes into DIR (atomically):

- ``map.png``: trajectories in local east/north (km) against the reference, with an
  inset on the end points (m);
- ``horizontal_error.png``: horizontal error (log) with the filter's 1-sigma envelope,
  east and north errors;
- ``attitude.png``: pitch, roll, heading (and the truth when the drive has it);
- ``attitude_error.png``: attitude minus truth, arcsec, with the filter's 1-sigma;
- ``ldv_calibration.png``: LDV scale error (ppm), mount yaw (arcsec) and mount pitch
  (arcsec) estimates with their 1-sigma band and the true values (when present);
- ``summary.md``: a table per result: mode, duration, distance travelled, maximum, RMS and
  final horizontal error, error as % of distance; final calibration estimates.

The reference is ``/truth`` when the drive has it, else ``/gnss``.  Horizontal errors are
the ENU offsets of the navigation position from the reference interpolated to the nav
epochs (:func:`nav.earth.enu_offset_m`).  Plot functions take ``ax=None`` / ``fig=None``
and return the figure; matplotlib is imported lazily (Agg-safe).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ldvsig.atomic import atomic_dir
from ldvsig.errors import InputError
from nav import earth
from nav.result import load_nav

__all__ = ["Reference", "NavErrors", "NavSummary", "load_reference", "nav_errors",
           "summarize", "plot_map", "plot_horizontal_error", "plot_attitude",
           "plot_attitude_error", "plot_ldv_calibration", "summary_markdown", "make_report"]

ARCSEC = np.pi / 180 / 3600


@dataclass(frozen=True, eq=False)
class Reference:
    """Position (and possibly attitude) reference of a drive.

    Attributes
    ----------
    kind : str
        ``"truth"`` or ``"gnss"``.
    t : ndarray (k,)
        Time (s).
    lla_deg : ndarray (k, 3)
        Latitude, longitude (deg), height (m).
    att_deg : ndarray (k, 3) or None
        Pitch, roll, heading (deg), truth only.
    calib : dict
        True LDV errors from ``/truth`` attrs (``ldv_scale_error``, ``ldv_mount_yaw_rad``,
        ``ldv_mount_pitch_rad``) when present.
    """

    kind: str
    t: np.ndarray
    lla_deg: np.ndarray
    att_deg: np.ndarray | None = None
    calib: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class NavErrors:
    """Errors of one result against a reference at the overlapping nav epochs.

    Attributes
    ----------
    t : ndarray (m,)
        Epochs (s).
    enu_m : ndarray (m, 3)
        Navigation minus reference, ENU (m).
    att_deg : ndarray (m, 3) or None
        Attitude minus truth (deg; heading wrapped to +-180).
    """

    t: np.ndarray
    enu_m: np.ndarray
    att_deg: np.ndarray | None

    @property
    def horizontal_m(self):
        """Total horizontal error (m)."""
        return np.hypot(self.enu_m[:, 0], self.enu_m[:, 1])


@dataclass(frozen=True)
class NavSummary:
    """Figures of merit of one result (m, s, %)."""

    label: str
    mode: str
    duration_s: float
    distance_m: float
    reference: str | None
    max_error_m: float | None = None
    rms_error_m: float | None = None
    final_error_m: float | None = None
    final_error_pct: float | None = None
    max_error_pct: float | None = None
    final_calibration: dict = field(default_factory=dict)


def _h5_str(v):
    if isinstance(v, bytes):
        return v.decode()
    return v


def load_reference(drive_path):
    """The drive's position reference: ``/truth`` if present, else ``/gnss``, else None.

    Raises
    ------
    InputError
        Unreadable file, malformed reference groups.
    """
    from nav.drive import load_drive

    d = load_drive(drive_path, parts=("gnss", "truth"))
    truth, attrs = d.truth, dict(d.truth_attrs)
    gnss = None if d.gnss_t is None else {"t": d.gnss_t, "lla": d.gnss_lla}
    calib = {}
    for k in ("ldv_scale_error", "ldv_mount_yaw_rad", "ldv_mount_pitch_rad"):
        if k in attrs:
            try:
                calib[k] = float(np.asarray(attrs[k]).ravel()[0])
            except (TypeError, ValueError, IndexError):
                pass
    if truth is not None:
        att = truth.get("att_deg")
        return Reference("truth", np.asarray(truth["t"], float),
                         np.asarray(truth["lla"], float),
                         None if att is None else np.asarray(att, float), calib)
    if gnss is not None:
        return Reference("gnss", np.asarray(gnss["t"], float), np.asarray(gnss["lla"], float),
                         None, calib)
    return None


def _interp_lla(t_ref, lla_ref, t):
    out = np.empty((t.size, 3))
    for i in range(3):
        out[:, i] = np.interp(t, t_ref, lla_ref[:, i])
    return out


def _interp_att(t_ref, att_ref, t):
    out = np.empty((t.size, 3))
    out[:, 0] = np.interp(t, t_ref, att_ref[:, 0])
    out[:, 1] = np.interp(t, t_ref, np.degrees(np.unwrap(np.radians(att_ref[:, 1]))))
    out[:, 2] = np.interp(t, t_ref, np.degrees(np.unwrap(np.radians(att_ref[:, 2]))))
    return out


def _wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def nav_errors(nav, ref):
    """Errors of ``nav`` against ``ref`` at the nav epochs inside the reference time span.

    Parameters
    ----------
    nav : NavResult
    ref : Reference

    Returns
    -------
    NavErrors or None
        None if the time spans do not overlap.
    """
    inside = (nav.t >= ref.t[0]) & (nav.t <= ref.t[-1])
    if not np.any(inside):
        return None
    t = nav.t[inside]
    lla_ref = _interp_lla(ref.t, ref.lla_deg, t)
    enu = earth.enu_offset_m(lla_ref, nav.lla_deg[inside])
    att = None
    if ref.att_deg is not None:
        att = _wrap_deg(nav.att_deg[inside] - _interp_att(ref.t, ref.att_deg, t))
    return NavErrors(t, enu, att)


def _path_length_m(lla_deg):
    if len(lla_deg) < 2:
        return 0.0
    lat = np.radians(lla_deg[:, 0])
    r_m, r_n = earth.radii(lat[:-1])
    dn = np.diff(lat) * (r_m + lla_deg[:-1, 2])
    de = np.diff(np.unwrap(np.radians(lla_deg[:, 1]))) * (r_n + lla_deg[:-1, 2]) * np.cos(lat[:-1])
    return float(np.sum(np.hypot(de, dn)))


def summarize(nav, ref=None, *, label=None):
    """Figures of merit of one result.

    Distance travelled is that of the reference over the nav's time span (of the nav
    itself without a reference).  Errors are horizontal (m).
    """
    label = label or nav.mode
    err = None if ref is None else nav_errors(nav, ref)
    if ref is not None:
        sel = (ref.t >= nav.t[0]) & (ref.t <= nav.t[-1])
        dist = _path_length_m(ref.lla_deg[sel])
    else:
        dist = _path_length_m(nav.lla_deg)
    final_cal = {}
    for k in ("ldv_scale_error", "ldv_mount_yaw_rad", "ldv_mount_pitch_rad"):
        v = getattr(nav, k)
        if v is not None:
            s = getattr(nav, k + "_sigma")
            final_cal[k] = (float(v[-1]), None if s is None else float(s[-1]))
    if err is None:
        return NavSummary(label, nav.mode, nav.duration_s, dist,
                          None if ref is None else ref.kind, final_calibration=final_cal)
    hz = err.horizontal_m

    def pct(x):
        return 100.0 * x / dist if dist > 0 else float("nan")

    return NavSummary(label, nav.mode, nav.duration_s, dist, ref.kind, float(hz.max()),
                      float(np.sqrt(np.mean(hz**2))), float(hz[-1]), pct(float(hz[-1])),
                      pct(float(hz.max())), final_cal)


# ---------------------------------------------------------------------------- plotting
def _new_fig(fig, nrows, figsize):
    if fig is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=figsize)
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def _origin(navs, ref):
    return ref.lla_deg[0] if ref is not None else navs[0].lla_deg[0]


def _end_inset(ax, o, navs, ref, labels, *, side=False):
    """A zoom on the end points (m about the reference's end): drift invisible at km scale."""
    ends = [earth.enu_offset_m(o, n.lla_deg[-1:])[0, :2] for n in navs]
    centre = ends[0] if ref is None else None
    if ref is not None:
        t_end = max(n.t[-1] for n in navs)
        k = int(np.clip(np.searchsorted(ref.t, t_end), 0, len(ref.t) - 1))
        centre = earth.enu_offset_m(o, ref.lla_deg[k:k + 1])[0, :2]
    half = max(3.0, 1.3 * max(float(np.hypot(*(e - centre))) for e in ends))
    ins = ax if side else ax.inset_axes([0.62, 0.04, 0.36, 0.36])
    if ref is not None:
        e = earth.enu_offset_m(o, ref.lla_deg)[:, :2] - centre
        ins.plot(e[:, 0], e[:, 1], "k-" if ref.kind == "truth" else "k.", lw=2.5, ms=3,
                 alpha=0.35)
        ins.plot([0], [0], "kx", ms=7)
    for i, nav in enumerate(navs):
        e = earth.enu_offset_m(o, nav.lla_deg)[:, :2] - centre
        line, = ins.plot(e[:, 0], e[:, 1], lw=1.2, color=f"C{i}")
        ins.plot(e[-1:, 0], e[-1:, 1], "o", ms=5, color=line.get_color())
    ins.set_xlim(-half, half)
    ins.set_ylim(-half, half)
    ins.set_aspect("equal")
    ins.tick_params(labelsize=7)
    if side:
        ins.set_xlabel("east (m)")
        ins.set_ylabel("north (m)")
        ins.set_title("end points, m from the reference's end (x)", fontsize=9)
    else:
        ins.set_title("end points (m from the reference's end)", fontsize=7)
    ins.grid(True, alpha=0.3)
    return ins


def plot_map(navs, ref=None, *, labels=None, ax=None):
    """Trajectories in local east/north (km) from the start, against the reference.

    An inset zooms on the end points (m), where the drifts of the runs differ.

    Parameters
    ----------
    navs : sequence of NavResult
    ref : Reference, optional
    labels : sequence of str, optional
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    side = None
    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11, 6.0), layout="constrained")
        ax, side = fig.subplots(1, 2, width_ratios=[1.7, 1.0])
    else:
        fig = ax.figure
    o = _origin(navs, ref)
    if ref is not None:
        e = earth.enu_offset_m(o, ref.lla_deg) / 1e3
        ax.plot(e[:, 0], e[:, 1], "k-" if ref.kind == "truth" else "k.", lw=2.5, ms=2,
                alpha=0.35, label=f"reference ({ref.kind})")
    for i, nav in enumerate(navs):
        e = earth.enu_offset_m(o, nav.lla_deg) / 1e3
        ax.plot(e[:, 0], e[:, 1], lw=1.2, color=f"C{i}",
                label=labels[i] if labels else nav.mode)
    e0 = earth.enu_offset_m(o, navs[0].lla_deg[:1]) / 1e3
    ax.plot(e0[:, 0], e0[:, 1], "g^", ms=8, label="start")
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("trajectory")
    if side is not None:
        _end_inset(side, o, navs, ref, labels, side=True)
    elif max(len(n.t) for n in navs) > 1:
        _end_inset(ax, o, navs, ref, labels)
    return fig


def _sigma_at(nav, key, t):
    """Rows of ``nav.extra[key]`` at times ``t`` (None if absent)."""
    if nav is None or key not in (nav.extra or {}):
        return None
    s = np.asarray(nav.extra[key], float)
    idx = np.clip(np.searchsorted(nav.t, t), 0, len(nav.t) - 1)
    return s[idx]


def plot_horizontal_error(errors, *, labels=None, fig=None, navs=None):
    """Horizontal error (m, log scale) against time with the filter's 1-sigma envelope,
    and the east and north errors with their +-1 sigma.

    Parameters
    ----------
    errors : sequence of NavErrors (None entries are skipped)
    labels : sequence of str, optional
    fig : matplotlib Figure, optional
    navs : sequence of NavResult, optional
        The results (same order): their ``pos_sigma_m`` draws the envelopes.
    """
    fig, axes = _new_fig(fig, 3, (8, 9))
    for i, err in enumerate(errors):
        if err is None:
            continue
        lab = labels[i] if labels else None
        c = f"C{i}"
        tm = (err.t - err.t[0]) / 60.0
        ps = _sigma_at(navs[i] if navs else None, "pos_sigma_m", err.t)
        hz = np.where(err.horizontal_m >= 1e-3, err.horizontal_m, np.nan)  # 0 at stand-still
        axes[0].semilogy(tm, hz, color=c, label=lab)
        if ps is not None:
            axes[0].semilogy(tm, np.hypot(ps[:, 0], ps[:, 1]), "--",
                             color=c, lw=0.9, label=f"{lab}: filter 1-sigma" if lab else None)
        for k in (0, 1):
            axes[k + 1].plot(tm, err.enu_m[:, k], color=c, label=lab)
            if ps is not None:
                axes[k + 1].fill_between(tm, -ps[:, k], ps[:, k], color=c, alpha=0.12, lw=0)
    for ax, name in zip(axes, ("horizontal error (m, log)", "east error (m)",
                               "north error (m)"), strict=True):
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3, which="both")
    axes[-1].set_xlabel("time since start (min)")
    if labels:
        axes[0].legend(fontsize=7, ncol=2)
    axes[0].set_title("horizontal position error (dashed / shaded: the filter's 1-sigma)")
    return fig


def plot_attitude(navs, ref=None, *, labels=None, fig=None):
    """Pitch, roll, heading (deg) against time, with the truth when present."""
    fig, axes = _new_fig(fig, 3, (8, 8))
    t0 = navs[0].t[0]
    if ref is not None and ref.att_deg is not None:
        for k in range(3):
            axes[k].plot((ref.t - t0) / 60, ref.att_deg[:, k], "k-", lw=2.5, alpha=0.3,
                         label="truth")
    for i, nav in enumerate(navs):
        for k in range(3):
            axes[k].plot((nav.t - t0) / 60, nav.att_deg[:, k], lw=1,
                         label=labels[i] if labels else nav.mode)
    for ax, name in zip(axes, ("pitch (deg)", "roll (deg)", "heading (deg)"), strict=True):
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time since start (min)")
    axes[0].legend(fontsize=8)
    axes[0].set_title("attitude")
    return fig


def plot_attitude_error(errors, *, labels=None, fig=None, navs=None):
    """Attitude minus truth, arcsec throughout, with the filter's +-1 sigma (``att_sigma_deg``;
    its E/N tilt sigmas stand for pitch/roll) when ``navs`` are given."""
    fig, axes = _new_fig(fig, 3, (8, 8))
    for i, err in enumerate(errors):
        if err is None or err.att_deg is None:
            continue
        c = f"C{i}"
        tm = (err.t - err.t[0]) / 60.0
        sg = _sigma_at(navs[i] if navs else None, "att_sigma_deg", err.t)
        for k in range(3):
            axes[k].plot(tm, err.att_deg[:, k] * 3600.0, lw=1, color=c,
                         label=labels[i] if labels else None)
            if sg is not None:
                axes[k].fill_between(tm, -sg[:, k] * 3600, sg[:, k] * 3600, color=c,
                                     alpha=0.12, lw=0)
    for ax, name in zip(axes, ("pitch error (arcsec)", "roll error (arcsec)",
                               "heading error (arcsec)"), strict=True):
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time since start (min)")
    if labels:
        axes[0].legend(fontsize=8)
    axes[0].set_title("attitude error (nav - truth; shaded: the filter's 1-sigma)")
    return fig


def plot_ldv_calibration(navs, ref=None, *, labels=None, fig=None):
    """Online LDV calibration estimates with their 1-sigma band: scale error (ppm), mount
    yaw (arcsec), mount pitch (arcsec); dashed lines: true values (simulated drives).

    The y axes are zoomed on the converged part (where the sigma is within 3x its final
    value; the last 75 % of a run without sigma); the prior
    (first estimate +- its sigma, usually far outside) is stated as text."""
    fields = [("ldv_scale_error", 1e6, "scale error (ppm)"),
              ("ldv_mount_yaw_rad", 1 / ARCSEC, "mount yaw (arcsec)"),
              ("ldv_mount_pitch_rad", 1 / ARCSEC, "mount pitch (arcsec)")]
    present = [f for f in fields if any(getattr(n, f[0]) is not None for n in navs)]
    fig, axes = _new_fig(fig, max(len(present), 1), (8, 2.7 * max(len(present), 1)))
    t0 = navs[0].t[0]
    for ax, (name, sc, ylabel) in zip(axes, present, strict=False):
        span = []  # values over the last 75 % of each run: the y range shown (zoom)
        priors = []
        for i, nav in enumerate(navs):
            v = getattr(nav, name)
            if v is None:
                continue
            tm = (nav.t - t0) / 60
            lab = labels[i] if labels else nav.mode
            line, = ax.plot(tm, v * sc, lw=1.2, color=f"C{i}",
                            label=f"{lab}: final {v[-1] * sc:.0f}")
            s = getattr(nav, name + "_sigma")
            late = nav.t >= nav.t[0] + 0.25 * (nav.t[-1] - nav.t[0])
            if s is not None and np.isfinite(s[-1]):
                conv = np.isfinite(s) & (s <= 3.0 * s[-1])   # converged: sigma near its final
                if conv.sum() >= 2:
                    late = conv & (nav.t >= nav.t[np.argmax(conv)])
            span.append(v[late] * sc)
            if s is not None:
                ax.fill_between(tm, (v - s) * sc, (v + s) * sc, color=line.get_color(),
                                alpha=0.2, lw=0)
                span += [(v[late] - s[late]) * sc, (v[late] + s[late]) * sc]
                line.set_label(f"{lab}: final {v[-1] * sc:.0f} +- {s[-1] * sc:.0f}")
                priors.append(f"{lab}: {v[0] * sc:.0f} +- {s[0] * sc:.0f}")
            else:
                priors.append(f"{lab}: {v[0] * sc:.0f}")
        if ref is not None and name in ref.calib:
            ax.axhline(ref.calib[name] * sc, color="k", ls="--", lw=1,
                       label=f"true {ref.calib[name] * sc:.0f}")
            span.append(np.array([ref.calib[name] * sc]))
        vals = np.concatenate(span) if span else np.zeros(0)
        vals = vals[np.isfinite(vals)]
        if vals.size:
            lo, hi = float(vals.min()), float(vals.max())
            pad = 0.15 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
            ax.set_ylim(lo - pad, hi + pad)
        if priors:
            ax.text(0.01, 0.97, "start: " + "; ".join(priors), transform=ax.transAxes,
                    ha="left", va="top", fontsize=7, color="0.3")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    axes[-1].set_xlabel("time since start (min)")
    axes[0].set_title("online LDV calibration (estimate +- 1 sigma; y zoomed where the sigma is "
                      "within 3x its final value)", fontsize=10)
    return fig


# ---------------------------------------------------------------------------- summary
def _fmt(v, spec=".1f"):
    return "-" if v is None or not np.isfinite(v) else format(v, spec)


def summary_markdown(summaries, *, ref=None, sources=None, drive=None, figures=()):
    """The markdown summary (str) of several results."""
    lines = ["# Navigation report", ""]
    if drive:
        lines.append(f"Drive: `{drive}`  ")
    lines.append(f"Reference: {ref.kind if ref is not None else 'none'}  ")
    if sources:
        lines.append("Results: " + ", ".join(f"`{s}`" for s in sources))
    lines += ["", "| result | mode | duration (s) | distance (km) | max horiz. error (m) | "
              "RMS (m) | final (m) | final % of distance | max % of distance |",
              "|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        lines.append(f"| {s.label} | {s.mode} | {s.duration_s:.0f} | {s.distance_m / 1e3:.2f} | "
                     f"{_fmt(s.max_error_m, '.2f')} | {_fmt(s.rms_error_m, '.2f')} | "
                     f"{_fmt(s.final_error_m, '.2f')} | {_fmt(s.final_error_pct, '.3f')} | "
                     f"{_fmt(s.max_error_pct, '.3f')} |")
    cal = [s for s in summaries if s.final_calibration]
    if cal:
        lines += ["", "## Online LDV calibration (final estimate +- 1 sigma)", "",
                  "| result | scale error (ppm) | mount yaw (arcsec) | mount pitch (arcsec) |",
                  "|---|---|---|---|"]
        for s in cal:
            cells = []
            for k, sc in (("ldv_scale_error", 1e6), ("ldv_mount_yaw_rad", 1 / ARCSEC),
                          ("ldv_mount_pitch_rad", 1 / ARCSEC)):
                if k in s.final_calibration:
                    v, sg = s.final_calibration[k]
                    cells.append(f"{v * sc:.1f}" + ("" if sg is None else f" +- {sg * sc:.1f}"))
                else:
                    cells.append("-")
            lines.append(f"| {s.label} | " + " | ".join(cells) + " |")
        if ref is not None and ref.calib:
            tv = ref.calib
            lines.append("| true | " + " | ".join(
                _fmt(tv[k] * sc, ".1f") if k in tv else "-"
                for k, sc in (("ldv_scale_error", 1e6), ("ldv_mount_yaw_rad", 1 / ARCSEC),
                              ("ldv_mount_pitch_rad", 1 / ARCSEC))) + " |")
    if figures:
        lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    lines.append("")
    return "\n".join(lines)


def _unique_labels(navs, paths, labels):
    if labels:
        if len(labels) != len(navs):
            raise InputError(f"{len(labels)} labels for {len(navs)} results", field="--label",
                             value=labels)
        return list(labels)
    out = [n.mode or Path(p).stem for n, p in zip(navs, paths, strict=True)]
    if len(set(out)) < len(out):
        out = [f"{m} ({Path(p).stem})" for m, p in zip(out, paths, strict=True)]
    return out


def make_report(nav_paths, out_dir, *, drive_path=None, labels=None, dpi=110, progress=False):
    """Write the report folder (figures + ``summary.md``) atomically.

    Parameters
    ----------
    nav_paths : str or sequence of str
        One or several navigation result files (spec /nav) to overlay.
    out_dir : str or os.PathLike
        Output folder (replaced as a whole when complete).
    drive_path : str, optional
        The drive file, for the reference (/truth, else /gnss).
    labels : sequence of str, optional
        Legend labels (default: each result's mode).
    dpi : int
        PNG resolution.
    progress : bool
        Show a progress bar over the figures.

    Returns
    -------
    list of NavSummary
    """
    from ldvsig.progress import progress_bar

    if isinstance(nav_paths, (str, Path)):
        nav_paths = [nav_paths]
    navs = [load_nav(p) for p in nav_paths]
    if not navs:
        raise InputError("no navigation result given", field="nav")
    labels = _unique_labels(navs, nav_paths, labels)
    ref = load_reference(drive_path) if drive_path is not None else None
    errors = [None if ref is None else nav_errors(n, ref) for n in navs]
    if ref is not None and all(e is None for e in errors):
        raise InputError("navigation times do not overlap the drive's reference", path=drive_path,
                         field=f"/{ref.kind}/t", value=(float(ref.t[0]), float(ref.t[-1])))
    summaries = [summarize(n, ref, label=lab) for n, lab in zip(navs, labels, strict=True)]
    jobs = [("map.png", lambda: plot_map(navs, ref, labels=labels)),
            ("attitude.png", lambda: plot_attitude(navs, ref, labels=labels))]
    if ref is not None:
        jobs.append(("horizontal_error.png",
                     lambda: plot_horizontal_error(errors, labels=labels, navs=navs)))
        if ref.att_deg is not None:
            jobs.append(("attitude_error.png",
                         lambda: plot_attitude_error(errors, labels=labels, navs=navs)))
    if any(n.has_ldv_calibration for n in navs):
        jobs.append(("ldv_calibration.png",
                     lambda: plot_ldv_calibration(navs, ref, labels=labels)))
    with atomic_dir(out_dir) as tmp:
        for name, job in progress_bar(jobs, total=len(jobs), desc="report", enabled=progress):
            fig = job()
            if fig.get_layout_engine() is None:
                fig.tight_layout()
            fig.savefig(Path(tmp) / name, dpi=dpi)
        md = summary_markdown(summaries, ref=ref, sources=[str(p) for p in nav_paths],
                              drive=None if drive_path is None else str(drive_path),
                              figures=[name for name, _ in jobs])
        (Path(tmp) / "summary.md").write_text(md)
    return summaries

