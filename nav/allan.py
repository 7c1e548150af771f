"""Allan deviation of IMU and LDV records, and the noise terms read off it.

The overlapping Allan deviation (``allantools.oadev``, D. W. Allan, "Statistics of atomic
frequency standards", Proc. IEEE 54(2), 1966; overlapping estimator: IEEE Std 1139-2008)
of each gyro and accelerometer axis (rates: increments over their interval) and of the LDV
velocity (valid frames of a track; gaps are bridged by the last value, so tracks with many
gaps are only indicative).  Noise terms, as read in IEEE Std 952-1997 Annex C:

- white noise (angle / velocity random walk) ``N``: the slope -1/2 part,
  ``sigma(tau) = N / sqrt(tau)``; ``N`` is the median of ``sigma sqrt(tau)`` over the
  taus where the local log-log slope lies in [-0.65, -0.35] (else the shortest tau);
- bias instability ``B``: the flat floor, ``min sigma / sqrt(2 ln 2 / pi)`` = min / 0.664;
- each term says whether its region was seen (``slope_half_seen``, ``floor_seen``, both
  over at least two neighbouring taus; ``slope_minus1_seen`` marks quantisation noise or
  bounded motion, e.g. a swaying base, whose Allan deviation falls as 1/tau): on a
  short or disturbed record (a swaying base) the white term may come from the shortest
  tau and the "floor" be the last point, an upper bound only;
- rate random walk ``K``: the slope +1/2 part, ``sigma(tau) = K sqrt(tau / 3)``, where one
  is seen (median of ``sigma sqrt(3 / tau)`` over slopes in [0.35, 0.65]), else null.

Units in the JSON: ARW deg/sqrt(h), gyro bias instability deg/h, gyro RRW deg/h/sqrt(h);
VRW m/s/sqrt(h), accelerometer bias instability mg; LDV velocity white noise
m/s*sqrt(s) (``sigma_v * sqrt(tau)``: the 1-s averaged velocity's 1-sigma in m/s) and
velocity instability m/s.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ldvsig.atomic import atomic_path
from ldvsig.errors import InputError

__all__ = ["AXES", "allan_deviation", "noise_terms", "allan_imu", "allan_velocity",
           "allan_file", "plot_allan"]

AXES = ("x", "y", "z")
_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)    # 0.664
_RAD2DEG = 180.0 / math.pi


def _allantools():
    try:
        import allantools
    except ImportError:
        raise InputError("Allan deviation needs allantools: pip install 'ldv-workbench[io]'",
                         field="allan") from None
    return allantools


def allan_deviation(rate, fs_hz):
    """Overlapping Allan deviation of a rate series sampled at ``fs_hz``.

    Returns
    -------
    tau_s, adev, adev_err : ndarray
        Octave-spaced averaging times (s) up to a ninth of the record, deviation (units of
        ``rate``) and its 1-sigma.
    """
    at = _allantools()
    rate = np.asarray(rate, float)
    if rate.size < 16:
        raise InputError("too short for an Allan deviation (need >= 16 samples)",
                         field="input", value=rate.size)
    taus, adev, err, _ = at.oadev(rate, rate=float(fs_hz), data_type="freq", taus="octave")
    taus = np.asarray(taus)
    # at least 9 non-overlapping clusters: longer taus are too uncertain to read a floor
    keep = np.isfinite(adev) & (np.asarray(adev) > 0) & (taus <= rate.size / fs_hz / 9.0)
    return np.asarray(taus)[keep], np.asarray(adev)[keep], np.asarray(err)[keep]


def noise_terms(tau, adev):
    """White-noise coefficient N, bias instability B (and its tau), rate random walk K
    (None if not seen), in the units of ``adev`` times sqrt(s), adev, adev / sqrt(s)."""
    tau = np.asarray(tau, float)
    adev = np.asarray(adev, float)
    lt, la = np.log(tau), np.log(adev)
    slope = np.gradient(la, lt) if len(tau) > 2 else np.full(len(tau), -0.5)
    white = (slope >= -0.65) & (slope <= -0.35)
    # a region needs two neighbouring taus; slope -1: quantisation or bounded motion (sway)
    white_seen = bool(np.any(white[1:] & white[:-1]))
    minus1 = (slope >= -1.2) & (slope <= -0.8)
    minus1_seen = bool(np.any(minus1[1:] & minus1[:-1]))
    n_coef = float(np.median(adev[white] * np.sqrt(tau[white]))) if np.any(white) \
        else float(adev[0] * math.sqrt(tau[0]))
    k = int(np.argmin(adev))
    b = float(adev[k] / _FLOOR)
    # a floor: the minimum inside the curve, or at its end with the curve already flat
    # (log-log slope of the last step above -0.25)
    floor_seen = bool(0 < k < len(tau) - 1 or (k == len(tau) - 1 and k > 0
                                                and (la[k] - la[k - 1]) / (lt[k] - lt[k - 1])
                                                > -0.25))
    rrw = (slope >= 0.35) & (slope <= 0.65) & (np.arange(len(tau)) > k)
    k_coef = float(np.median(adev[rrw] * np.sqrt(3.0 / tau[rrw]))) if np.any(rrw) else None
    return {"white": n_coef, "white_seen": white_seen, "slope_minus1_seen": minus1_seen,
            "bias_instability": b,
            "bias_instability_tau_s": float(tau[k]),
            "floor_seen": floor_seen, "rate_random_walk": k_coef}


def allan_imu(t, dtheta, dvel):
    """Allan deviations and noise terms of the six IMU axes.

    Parameters
    ----------
    t : array_like (n,)
        Sample end times, s (the rate is 1 / median interval).
    dtheta, dvel : array_like (n, 3)
        Increments (rad, m/s).

    Returns
    -------
    dict
        ``curves``: ``{"gyro_x": (tau, adev_deg_h, err), ..., "accel_x": (tau, adev_mg,
        err)}``; ``terms``: datasheet units (module docstring).
    """
    t = np.asarray(t, float)
    dt = np.diff(t)
    fs = float(1.0 / np.median(dt))
    dts = np.concatenate([[np.median(dt)], dt])
    curves, terms = {}, {}
    for i, ax in enumerate(AXES):
        w = np.asarray(dtheta, float)[:, i] / dts * _RAD2DEG * 3600.0      # deg/h
        tau, ad, er = allan_deviation(w, fs)
        curves[f"gyro_{ax}"] = (tau, ad, er)
        nt = noise_terms(tau, ad)
        terms[f"gyro_{ax}"] = {
            "arw_deg_rt_h": nt["white"] / 60.0,                 # deg/h*sqrt(s) -> deg/sqrt(h)
            "bias_instability_deg_h": nt["bias_instability"],
            "bias_instability_tau_s": nt["bias_instability_tau_s"],
            "slope_half_seen": nt["white_seen"], "floor_seen": nt["floor_seen"],
            "slope_minus1_seen": nt["slope_minus1_seen"],
            "rrw_deg_h_rt_h": None if nt["rate_random_walk"] is None
            else nt["rate_random_walk"] * 60.0}
        f = np.asarray(dvel, float)[:, i] / dts                               # m/s^2
        tau, ad, er = allan_deviation(f, fs)
        curves[f"accel_{ax}"] = (tau, ad / 9.80665e-3, er / 9.80665e-3)
        nt = noise_terms(tau, ad)
        terms[f"accel_{ax}"] = {
            "vrw_mps_rt_h": nt["white"] * 60.0,                 # m/s/sqrt(s) -> m/s/sqrt(h)
            "bias_instability_mg": nt["bias_instability"] / 9.80665e-3,
            "bias_instability_tau_s": nt["bias_instability_tau_s"],
            "slope_half_seen": nt["white_seen"], "floor_seen": nt["floor_seen"],
            "slope_minus1_seen": nt["slope_minus1_seen"]}
    return {"curves": curves, "terms": terms, "rate_hz": fs, "duration_s": float(t[-1] - t[0])}


def allan_velocity(t, velocity, valid=None):
    """Allan deviation and noise terms of an LDV velocity track (module docstring)."""
    t = np.asarray(t, float)
    v = np.asarray(velocity, float)
    ok = np.ones(len(v), bool) if valid is None else np.asarray(valid, bool) & np.isfinite(v)
    if ok.sum() < 16:
        raise InputError("too few valid LDV frames for an Allan deviation", field="/ldv/valid",
                         value=int(ok.sum()))
    idx = np.maximum.accumulate(np.where(ok, np.arange(len(v)), 0))
    first = int(np.argmax(ok))
    vv = v[idx][first:]
    fs = float(1.0 / np.median(np.diff(t)))
    tau, ad, er = allan_deviation(vv, fs)
    nt = noise_terms(tau, ad)
    return {"curves": {"ldv_velocity": (tau, ad, er)},
            "terms": {"ldv_velocity": {
                "white_mps_rt_s": nt["white"],
                "instability_mps": nt["bias_instability"],
                "instability_tau_s": nt["bias_instability_tau_s"],
                "slope_half_seen": nt["white_seen"], "floor_seen": nt["floor_seen"],
                "valid_fraction": float(ok.mean())}},
            "rate_hz": fs, "duration_s": float(t[-1] - t[0])}


def plot_allan(curves, *, ax=None, title=""):
    """Log-log plot of the curves; one panel per sensor kind.  Returns the figure."""
    import matplotlib.pyplot as plt

    kinds = [k for k in ("gyro", "accel", "ldv") if any(c.startswith(k) for c in curves)]
    if ax is None:
        fig, axs = plt.subplots(1, len(kinds), figsize=(5.2 * len(kinds), 4.2), squeeze=False)
        axs = axs[0]
    else:
        axs = np.atleast_1d(ax)
        fig = axs[0].figure
    units = {"gyro": "Allan deviation (deg/h)", "accel": "Allan deviation (mg)",
             "ldv": "Allan deviation (m/s)"}
    for a, kind in zip(axs, kinds, strict=False):
        for name, (tau, ad, er) in curves.items():
            if name.startswith(kind):
                a.errorbar(tau, ad, yerr=er, marker="o", ms=3, lw=1.2, capsize=0,
                           label=name.replace("_", " "))
        # slope guides through the panel's highest short-tau point: -1 (quantisation,
        # bounded motion), -1/2 (white noise), +1/2 (rate random walk)
        pts = [(c[0][0], c[1][0]) for nm, c in curves.items() if nm.startswith(kind)]
        t0, y0 = max(pts, key=lambda p: p[1])
        tmax = max(c[0][-1] for nm, c in curves.items() if nm.startswith(kind))
        tt = np.array([t0, tmax])
        for slope, lab in ((-1.0, "slope -1"), (-0.5, "slope -1/2"), (0.5, "slope +1/2")):
            y = y0 * (tt / t0) ** slope if slope < 0 else \
                y0 * 1e-2 * (tt / t0) ** slope
            a.plot(tt, y, color="0.6", lw=0.8, ls=":", zorder=0)
            a.annotate(lab, (tt[-1], y[-1]), fontsize=7, color="0.4", ha="right",
                       va="bottom")
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("averaging time tau (s)")
        a.set_ylabel(units[kind])
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def _summary(terms):
    out = []
    for name, tv in terms.items():
        le = "" if tv["floor_seen"] else "<= "
        nw = "" if tv["slope_half_seen"] else " [no slope -1/2 region: white term read at the "\
            "shortest tau]"
        nf = "" if tv["floor_seen"] else " [no floor within the record: an upper bound]"
        if tv.get("slope_minus1_seen"):
            nf += " [slope -1 region: quantisation or bounded motion such as sway]"
        if name.startswith("gyro"):
            out.append(f"{name}: ARW {tv['arw_deg_rt_h']:.4g} deg/sqrt(h), bias instability "
                       f"{le}{tv['bias_instability_deg_h']:.4g} deg/h "
                       f"(at {tv['bias_instability_tau_s']:.3g} s){nw}{nf}")
        elif name.startswith("accel"):
            out.append(f"{name}: VRW {tv['vrw_mps_rt_h']:.4g} m/s/sqrt(h), bias instability "
                       f"{le}{tv['bias_instability_mg']:.4g} mg "
                       f"(at {tv['bias_instability_tau_s']:.3g} s){nw}{nf}")
        else:
            out.append(f"{name}: white {tv['white_mps_rt_s']:.4g} m/s*sqrt(s), instability "
                       f"{le}{tv['instability_mps']:.4g} m/s (at {tv['instability_tau_s']:.3g} s)"
                       f"{nw}{nf}")
    return out


TEXT_SUFFIXES = (".txt", ".csv", ".tsv", ".dat", ".asc", ".log")


def allan_file(path, out_dir, *, imu_format=None, csv_options=None, progress=False):
    """``ldv allan``: read a drive, track or IMU log; write ``allan.json`` and
    ``allan.png`` into ``out_dir`` (created if missing; other files there are left alone).
    ``csv_options``: keywords of :func:`nav.imu_formats.read_csv_imu` for ``imu_format="csv"``.

    Returns
    -------
    dict
        ``json``, ``png`` (paths), ``terms``, ``summary`` (lines).
    """
    _allantools()
    path = Path(path)
    res = {"curves": {}, "terms": {}}
    meta = {"source": str(path)}
    if imu_format is None:
        suffix = path.suffix.lower()
        if suffix == ".imu":            # PSINS's own suffix
            imu_format = "psins"
        elif suffix in TEXT_SUFFIXES:
            raise InputError("a text IMU log needs --imu-format psins, kf-gins or csv",
                             path=path, field="--imu-format", value=None)
    if imu_format is not None:
        from .imu_formats import read_csv_imu, read_kfgins_imu, read_psins_imu

        if imu_format == "psins":
            log = read_psins_imu(path)
        elif imu_format == "kf-gins":
            log = read_kfgins_imu(path)
        elif imu_format == "csv":
            log = read_csv_imu(path, **(csv_options or {}))
        else:
            raise InputError("IMU format must be psins, kf-gins or csv", field="--imu-format",
                             value=imu_format)
        r = allan_imu(log.t, log.dtheta, log.dvel)
        res["curves"].update(r["curves"])
        res["terms"].update(r["terms"])
        meta.update(imu_rate_hz=r["rate_hz"], imu_duration_s=r["duration_s"])
    else:
        from ldvsig.hdf5 import open_h5_read
        from ldvsig.track import read_track

        with open_h5_read(path, kind="drive or track file (HDF5)") as f:
            has_imu = "imu" in f
            grp = "ldv" if "ldv" in f and "t" in f["ldv"] else ("track" if "track" in f
                                                                 else None)
            trk = read_track(f[grp], path=str(path)) if grp else None
        if has_imu:
            from .drive import load_drive

            d = load_drive(path, parts=("imu",))
            r = allan_imu(d.imu_t, d.dtheta, d.dvel)
            res["curves"].update(r["curves"])
            res["terms"].update(r["terms"])
            meta.update(imu_rate_hz=r["rate_hz"], imu_duration_s=r["duration_s"])
        if trk is not None:
            r = allan_velocity(trk.t, trk.velocity_mps, trk.valid)
            res["curves"].update(r["curves"])
            res["terms"].update(r["terms"])
            meta.update(ldv_rate_hz=r["rate_hz"], ldv_duration_s=r["duration_s"])
        if not res["curves"]:
            raise InputError("neither /imu nor a track (/ldv, /track) in the file", path=path,
                             field="/imu")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("output must be a folder", path=out_dir, field="-o")
    out_dir.mkdir(parents=True, exist_ok=True)
    jpath, ppath = out_dir / "allan.json", out_dir / "allan.png"
    doc = dict(meta, terms=res["terms"], curves={
        k: {"tau_s": c[0].tolist(), "adev": c[1].tolist(), "adev_sigma": c[2].tolist()}
        for k, c in res["curves"].items()},
        units={"gyro adev": "deg/h", "accel adev": "mg", "ldv adev": "m/s"},
        method="overlapping Allan deviation (allantools.oadev), octave taus; IEEE Std "
               "952-1997 Annex C read-off")
    with atomic_path(jpath) as tmp:
        tmp.write_text(json.dumps(doc, indent=1))
    import matplotlib

    matplotlib.use("Agg", force=False)
    fig = plot_allan(res["curves"], title=f"Allan deviation: {path.name}")
    with atomic_path(ppath) as tmp:
        fig.savefig(tmp, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return {"json": str(jpath), "png": str(ppath), "terms": res["terms"],
            "summary": _summary(res["terms"])}
