"""Figures of bench and road calibrations (matplotlib imported lazily; Agg-safe).

Every function takes ``ax=None`` (or ``fig=None``) and returns the figure.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ldvsig.atomic import atomic_path

__all__ = ["plot_bench_reference", "plot_bench_residuals_speed", "plot_bench_residuals_time",
           "plot_bench", "plot_road_segments", "plot_road_convergence", "save_bench_plots",
           "save_figure"]


def _axes(ax, figsize=(7.0, 4.0)):
    import matplotlib

    if ax is None:
        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=figsize, layout="constrained")
        return fig, ax
    return ax.figure, ax


def save_figure(fig, path, *, dpi=120):
    """Save ``fig`` to ``path`` atomically (format from the suffix) and close it."""
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    return Path(path)


def plot_bench_reference(result, *, ax=None):
    """Reference speed (shifted by tau) and the calibrated LDV speed against time.

    Parameters
    ----------
    result : calib.bench.BenchResult
    ax : matplotlib.axes.Axes, optional, keyword-only

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _axes(ax)
    cal = result.calibration
    corrected = (result.v_ldv - result.fit.offset_mps) / (1.0 + cal.scale_error)
    rej = result.fit.robust_weight <= 0
    ax.plot(result.t, result.v_ldv, ".", ms=1.5, color="0.6", label="LDV, nominal")
    ax.plot(result.t, corrected, ".", ms=1.5, color="C0", label="LDV, calibrated")
    if rej.any():
        ax.plot(result.t[rej], result.v_ldv[rej], "x", ms=3, color="C3", label="rejected")
    ax.plot(result.t, result.v_ref, "-", lw=0.8, color="k",
            label=f"reference (tau = {result.time_offset.offset_s * 1e3:.2f} ms)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("speed (m/s)")
    ax.set_title(f"bench: scale error {cal.scale_error * 1e6:.1f} +- "
                 f"{cal.sigmas.get('scale_error', np.nan) * 1e6:.1f} ppm")
    ax.legend(loc="best", fontsize="small", markerscale=4)
    return fig


def plot_bench_residuals_speed(result, *, ax=None):
    """Residuals (calibrated LDV - reference) against speed, with per-plateau means.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _axes(ax)
    keep = result.fit.robust_weight > 0
    ax.plot(result.v_ref[keep], result.residual_mps[keep] * 1e3, ".", ms=1.5, color="0.6",
            label="frames")
    lin = result.linearity
    if lin.speed_mps.size:
        ax.errorbar(lin.speed_mps, lin.mean_residual_mps * 1e3, yerr=2 * lin.sem_mps * 1e3,
                    fmt="o", color="C3", ms=4, capsize=3,
                    label=f"{lin.kind} mean +- 2 s.e. (max {lin.max_abs_ppm:.0f} ppm)")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("reference speed (m/s)")
    ax.set_ylabel("residual (mm/s)")
    ax.set_title("linearity")
    ax.legend(loc="best", fontsize="small")
    return fig


def plot_bench_residuals_time(result, *, ax=None):
    """Residuals (calibrated LDV - reference) against time.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _axes(ax)
    keep = result.fit.robust_weight > 0
    ax.plot(result.t[keep], result.residual_mps[keep] * 1e3, ".", ms=1.5, color="C0")
    if (~keep).any():
        ax.plot(result.t[~keep], result.residual_mps[~keep] * 1e3, "x", ms=3, color="C3",
                label="rejected")
        lim = np.percentile(np.abs(result.residual_mps[keep]), 99.9) * 1e3 * 3
        ax.set_ylim(-lim, lim)
        ax.legend(loc="best", fontsize="small")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("residual (mm/s)")
    rms = result.calibration.extra.get("residual_rms_mps", np.nan)
    ax.set_title(f"residuals (rms {rms * 1e3:.2f} mm/s)")
    return fig


def plot_bench(result, *, fig=None):
    """All three bench panels in one figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if fig is None:
        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(8.0, 10.0), layout="constrained")
    axes = fig.subplots(3, 1)
    plot_bench_reference(result, ax=axes[0])
    plot_bench_residuals_speed(result, ax=axes[1])
    plot_bench_residuals_time(result, ax=axes[2])
    return fig


def save_bench_plots(result, folder):
    """Write bench_reference.png, bench_residuals_speed.png, bench_residuals_time.png.

    Returns
    -------
    list of pathlib.Path
    """
    from ldvsig.ldv_params import assess_calibration

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    flags = assess_calibration(result.calibration)
    out = []
    for name, fn in (("bench_reference.png", plot_bench_reference),
                     ("bench_residuals_speed.png", plot_bench_residuals_speed),
                     ("bench_residuals_time.png", plot_bench_residuals_time)):
        fig = fn(result)
        _warning_box(fig, flags)
        out.append(save_figure(fig, folder / name))
    return out


def _warning_box(fig, warnings):
    """The calibration's quality flags, in red at the foot of the figure."""
    import textwrap

    if warnings:
        text = "\n".join(textwrap.fill("WARNING: " + w, 110) for w in warnings)
        fig.suptitle(text, color="C3", fontsize="small", ha="left", x=0.01)


def _zoom(ax, t, v, s, extra=(), frac=0.3):
    """y-limits on the converged part (after ``frac`` of the time span), with extra values."""
    t = np.asarray(t, float)
    keep = t >= t[0] + frac * (t[-1] - t[0]) if t.size > 3 else np.ones(t.size, bool)
    lo = v[keep] - 3 * np.nan_to_num(s[keep])
    hi = v[keep] + 3 * np.nan_to_num(s[keep])
    vals = np.concatenate([lo, hi, [x for x in extra if x is not None and np.isfinite(x)]])
    vals = vals[np.isfinite(vals)]
    if vals.size:
        a, b = float(vals.min()), float(vals.max())
        pad = 0.08 * (b - a) if b > a else max(1.0, abs(a) * 0.01)
        ax.set_ylim(a - pad, b + pad)


def _not_estimated(ax, label):
    ax.text(0.5, 0.5, f"{label}: not estimated\n(unobservable with this method; the nominal "
            "value stays in force)", transform=ax.transAxes, ha="center", va="center",
            color="C3")
    ax.set_yticks([])


def plot_road_segments(result, *, fig=None, warnings=()):
    """Per-segment analytic estimates (scale error ppm, mount yaw and pitch arcsec).

    Parameters
    ----------
    result : calib.road.RoadResult
    warnings : sequence of str, keyword-only
        Quality flags printed on the figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if fig is None:
        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(8.0, 8.0), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    seg = result.segments
    tm = 0.5 * (seg.t_start + seg.t_end)
    rows = [("scale error (ppm)", seg.scale_error * 1e6, result.scale_error * 1e6,
             result.sigma_scale_error * 1e6),
            ("mount yaw (arcsec)", np.degrees(seg.dyaw_rad) * 3600,
             np.degrees(result.dyaw_rad) * 3600, np.degrees(result.sigma_dyaw_rad) * 3600),
            ("mount pitch (arcsec)", np.degrees(seg.dpitch_rad) * 3600,
             np.degrees(result.dpitch_rad) * 3600, np.degrees(result.sigma_dpitch_rad) * 3600)]
    for ax, (label, vals, est, sig) in zip(axes, rows, strict=True):
        ax.set_ylabel(label)
        if not np.isfinite(sig):
            _not_estimated(ax, label.split(" (")[0])
            continue
        ok = seg.used
        ax.plot(tm[ok], vals[ok], "o", ms=4, color="C0", label="segments used")
        if (~ok).any():
            ax.plot(tm[~ok], vals[~ok], "x", ms=5, color="C3", label="rejected")
        ax.axhline(est, color="k", lw=1.0, label=f"combined {est:.0f} +- {sig:.0f}")
        ax.axhspan(est - 2 * sig, est + 2 * sig, color="0.85", zorder=0, label="+- 2 sigma")
        ax.legend(loc="best", fontsize="small")
    method = {"self": "self-contained (against the early pure INS)",
              "analytic": "analytic (trajectory similarity against GNSS)",
              "filter": "analytic start of the filter (trajectory similarity against GNSS)"}
    axes[0].set_title(f"road calibration, {method.get(result.method, result.method)}, "
                      "per segment")
    axes[-1].set_xlabel("segment centre time (s)")
    _warning_box(fig, warnings)
    return fig


def plot_road_convergence(t, values, sigmas, *, labels, truth=None, fig=None, title="",
                          final=None, prior=None, warnings=()):
    """Convergence of calibration estimates against time, with +-1 sigma bands.

    The y axes are zoomed on the converged part (the last 70 % of the time span,
    with the truth and the final +-1 sigma in view); the prior is stated as text.

    Parameters
    ----------
    t : array_like, shape (m,)
        Time, s.
    values, sigmas : array_like, shape (m, q)
        Estimates and their 1-sigma, in display units (e.g. ppm, arcsec).
    labels : sequence of str, keyword-only
        Axis label of each of the q estimates.
    truth : sequence of float, optional, keyword-only
        True values in the same units, drawn as dashed lines.
    final : sequence of (value, sigma) or None, optional, keyword-only
        The reported result per estimate (None: not estimated), drawn as an error bar
        at the end; its sigma may exceed the band (e.g. a floor for INS drift).
    prior : sequence of (value, sigma) or None, optional, keyword-only
        Starting values, as text.
    warnings : sequence of str, keyword-only
        Quality flags printed on the figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    t = np.asarray(t, float)
    values = np.atleast_2d(np.asarray(values, float).T).T
    sigmas = np.atleast_2d(np.asarray(sigmas, float).T).T
    q = values.shape[1]
    if fig is None:
        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(8.0, 2.6 * q + 0.9), layout="constrained")
    axes = np.atleast_1d(fig.subplots(q, 1, sharex=True))
    for j, ax in enumerate(axes):
        ax.set_ylabel(labels[j])
        fin = None if final is None else final[j]
        if (final is not None and fin is None) or not np.any(np.isfinite(sigmas[:, j])):
            _not_estimated(ax, labels[j].split(" (")[0])
            if truth is not None and truth[j] is not None and np.isfinite(truth[j]):
                ax.text(0.5, 0.2, f"truth {truth[j]:.0f}", transform=ax.transAxes,
                        ha="center", fontsize="small")
            continue
        ax.plot(t, values[:, j], color="C0", lw=1.0, label="estimate")
        band = "+-1 sigma (filter)"
        if fin is not None and np.isfinite(sigmas[-1, j]) and fin[1] > 2.0 * sigmas[-1, j]:
            band = "+-1 sigma (internal; the result's sigma adds the reference's drift)"
        ax.fill_between(t, values[:, j] - sigmas[:, j], values[:, j] + sigmas[:, j],
                        color="C0", alpha=0.25, lw=0, label=band)
        extra = []
        if fin is not None:
            ax.errorbar([t[-1]], [fin[0]], yerr=[fin[1]], fmt="s", color="C1", capsize=4,
                        label=f"result {fin[0]:.0f} +- {fin[1]:.0f}", zorder=5)
            extra += [fin[0] - fin[1], fin[0] + fin[1]]
        if truth is not None and truth[j] is not None and np.isfinite(truth[j]):
            ax.axhline(truth[j], color="k", ls="--", lw=0.8, label=f"truth {truth[j]:.0f}")
            extra.append(truth[j])
        _zoom(ax, t, values[:, j], sigmas[:, j], extra)
        if prior is not None and prior[j] is not None:
            pv, ps = prior[j]
            ax.text(0.01, 0.97, f"prior {pv:.0f} +- {ps:.0f}", transform=ax.transAxes,
                    ha="left", va="top", fontsize="small", color="0.3")
        ax.legend(loc="lower right", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    if title:
        axes[0].set_title(title)
    _warning_box(fig, warnings)
    return fig
