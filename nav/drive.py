"""Drive files: one run of the vehicle (``shared/spec/formats.md``, "Drive file").

Layout::

    /imu/t, /imu/dtheta (N,3) rad, /imu/dvel (N,3) m/s      body RFU increments over the
                                                            interval ending at t
    /ldv/...  a velocity track (the datasets of /track) or /ldv/captures/<name>/ groups
    /ldv  attrs: wavelength_m, beam_angle_deg, mount_pitch_deg, mount_yaw_deg (nominal);
              optional lever_arm_m (3,) m body RFU (IMU to LDV head), latency_s (nominal, s),
              beam ("forward", default, or "aft")
    /ldv_aft/... optional second (aft-down) beam of a Janus pair: a velocity track laid out
              as /ldv, attrs beam="aft"; nominal attrs it leaves out are those of /ldv
    /gnss/t, /gnss/lla (K,3 deg, deg, m), /gnss/sigma_m (K,)  optional
    /truth/t, /truth/lla, /truth/vel_enu, /truth/att_deg      simulated drives only
    /init attrs: lat_deg, lon_deg, height_m, static_s

:func:`load_drive` reads and validates a drive (every problem is an
:class:`ldvsig.errors.InputError` naming file, field and value);
:func:`write_drive` writes one atomically.

IMU gaps and their repair
-------------------------
The nominal IMU interval is the median of ``diff(t)``.  An interval longer than
1.5 nominal intervals is a *gap*.  Gaps (the interval between the two samples
around it) of at most ``max_bridge_s`` (default 0.05 s, i.e. 9 missing samples
at 200 Hz) are repaired when ``repair_gaps=True`` and
each repair is reported as one line in ``Drive.repairs``:

* If the increment after the gap is as large as the gap is long (its
  ``|dvel|`` over the nominal-interval median ``|dvel|`` is closer to
  gap/nominal than to 1; gravity makes ``|dvel|`` a reliable clock), the sample
  integrates the whole gap, as the spec's "increments over the interval that
  ends at t" says.  It is *split*: k equal parts at nominal spacing (exact
  for the integral; coning/sculling within the gap is lost, negligible for
  short gaps).
* Otherwise the samples were *lost* (the increment covers one nominal
  interval).  The missing increments are filled with the mean of the
  neighbouring samples' increments (the motion over the gap is interpolated,
  an error of order jerk * gap^3 in velocity).

Longer gaps raise :class:`InputError`.

LDV head and beams
------------------
The spec's beam model (``shared/spec/formats.md``, "LDV beam and reading"): a
forward beam reads ``(1 + k)(u . v_L - tan(theta) w . v_L)``, an aft beam
``(1 + k)(u . v_L + tan(theta) w . v_L)``, both forward-positive, with
``v_L = v_b + omega_eb^b x r`` at the lever arm r and the frame tagged t measuring
the interval centred on ``t - latency``.  :class:`Drive` carries the nominal
``ldv_lever_arm_m``, ``ldv_latency_s`` and ``ldv_beam`` of /ldv (zero, zero and
"forward" when the file does not state them, so files without them read as
before) and, for a Janus pair, ``ldv_aft_track`` with ``ldv_aft_nominal``,
``ldv_aft_lever_arm_m`` and ``ldv_aft_latency_s`` (each taken from /ldv where
/ldv_aft does not state it).  :func:`write_drive` writes these attributes only
where they differ from the defaults.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py
import numpy as np

from ldvsig.atomic import atomic_path
from ldvsig.errors import InputError
from ldvsig.hdf5 import open_h5_read
from ldvsig.track import Track, read_track, write_track

__all__ = ["Drive", "load_drive", "write_drive", "PARTS", "GAP_FACTOR", "MAX_BRIDGE_S",
           "BEAMS", "MAX_LEVER_ARM_M", "MAX_LATENCY_S"]

PARTS = ("imu", "ldv", "init", "gnss", "truth")
GAP_FACTOR = 1.5
MAX_BRIDGE_S = 0.05
_NOMINAL_KEYS = ("wavelength_m", "beam_angle_deg", "mount_pitch_deg", "mount_yaw_deg")
_TRUTH_KEYS = ("t", "lla", "vel_enu", "att_deg")
_HEAD_KEYS = ("lever_arm_m", "latency_s", "beam")
BEAMS = ("forward", "aft")
#: Plausibility limits of the head attributes (a lever arm longer than a lorry, a latency
#: of seconds are taken as unit mistakes).
MAX_LEVER_ARM_M = 30.0
MAX_LATENCY_S = 5.0


@dataclasses.dataclass(frozen=True)
class Drive:
    """One drive, as read from (or to be written to) a drive file.

    Attributes
    ----------
    path : str or None
        File the drive was read from.
    imu_t : ndarray, shape (n,)
        End time of each IMU interval, s.
    dtheta, dvel : ndarray, shape (n, 3)
        Angle (rad) and velocity (m/s) increments over each interval, body RFU.
    ldv_track : ldvsig.track.Track or None
        The LDV velocity track, when /ldv holds a track.
    ldv_captures : list of ldvsig.capture.CaptureInfo
        The raw captures, when /ldv holds /ldv/captures (sorted by start time).
    ldv_nominal : dict
        Nominal LDV parameters known to the user: wavelength_m (m),
        beam_angle_deg, mount_pitch_deg, mount_yaw_deg (deg).
    ldv_lever_arm_m : ndarray, shape (3,)
        Nominal lever arm from the IMU to the LDV head, body RFU, m (/ldv@lever_arm_m;
        zeros if absent).
    ldv_latency_s : float
        Nominal latency of the /ldv track, s: a frame tagged t measures the interval
        centred on t - latency (/ldv@latency_s; 0 if absent).
    ldv_beam : str
        Direction of the /ldv beam, "forward" (forward-down, the default) or "aft"
        (aft-down); both report forward-positive speeds.
    ldv_aft_track : ldvsig.track.Track or None
        Second, aft-down beam of a Janus pair (/ldv_aft), None if the file has none.
    ldv_aft_nominal : dict
        Nominal parameters of the aft beam (keys of ``ldv_nominal``), those of /ldv where
        /ldv_aft does not state them; empty without /ldv_aft.
    ldv_aft_lever_arm_m : ndarray, shape (3,), or None
        Lever arm of the aft beam's head, m (that of /ldv unless /ldv_aft states one).
    ldv_aft_latency_s : float or None
        Nominal latency of the aft track, s (that of /ldv unless /ldv_aft states one).
    gnss_t, gnss_lla, gnss_sigma_m : ndarray or None
        GNSS reference: time (s), (k, 3) lat deg, lon deg, height m; 1-sigma m.
    truth : dict or None
        Simulated truth: ``t`` (s), ``lla`` (deg, deg, m), ``vel_enu`` (m/s),
        ``att_deg`` (pitch, roll, heading, deg), plus any further /truth
        datasets (e.g. ``gyro_bias_radps``, ``accel_bias_mps2``).
    truth_attrs : dict
        Attributes of /truth (true sensor errors: ``ldv_scale_error``,
        ``ldv_mount_yaw_rad``, ``ldv_mount_pitch_rad``, ``gyro_bias_radps``, ...).
    init : dict or None
        lat_deg, lon_deg (deg), height_m (m), static_s (s).
    attrs : dict
        Root attributes of the file (scenario, seed, sensor preset, ...).
    repairs : tuple of str
        One line per repair or assumption made while loading (empty if none).
    """

    imu_t: np.ndarray
    dtheta: np.ndarray
    dvel: np.ndarray
    init: dict | None = None
    ldv_track: Track | None = None
    ldv_captures: list = dataclasses.field(default_factory=list)
    ldv_nominal: dict = dataclasses.field(default_factory=dict)
    ldv_lever_arm_m: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    ldv_latency_s: float = 0.0
    ldv_beam: str = "forward"
    ldv_aft_track: Track | None = None
    ldv_aft_nominal: dict = dataclasses.field(default_factory=dict)
    ldv_aft_lever_arm_m: np.ndarray | None = None
    ldv_aft_latency_s: float | None = None
    gnss_t: np.ndarray | None = None
    gnss_lla: np.ndarray | None = None
    gnss_sigma_m: np.ndarray | None = None
    truth: dict | None = None
    truth_attrs: dict = dataclasses.field(default_factory=dict)
    attrs: dict = dataclasses.field(default_factory=dict)
    repairs: tuple = ()
    path: str | None = None

    @property
    def imu_rate_hz(self):
        """Nominal IMU sample rate, Hz (1 / median interval)."""
        if len(self.imu_t) < 2:
            return float("nan")
        return float(1.0 / np.median(np.diff(self.imu_t)))

    @property
    def imu_dt(self):
        """Length of each IMU interval, s (the first one taken as the nominal interval)."""
        dt = np.diff(self.imu_t)
        if len(dt) == 0:
            return np.array([])
        return np.concatenate([[np.median(dt)], dt])

    @property
    def janus(self):
        """True when the drive holds a second (aft) beam, /ldv_aft."""
        return self.ldv_aft_track is not None

    @property
    def static_s(self):
        """Length of the initial stand-still, s (NaN without /init)."""
        return float("nan") if self.init is None else float(self.init["static_s"])


# ------------------------------------------------------------------------------------------
def _attr_value(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        return v.copy()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _first_bad(mask):
    return int(np.flatnonzero(mask)[0])


def _check_time(t, path, field, *, strict=True):
    if t.ndim != 1:
        raise InputError(f"time stamps must be one-dimensional, shape is {t.shape}",
                         path=path, field=field)
    bad = ~np.isfinite(t)
    if bad.any():
        i = _first_bad(bad)
        raise InputError(f"non-finite time stamp at index {i}", path=path, field=field,
                         value=float(t[i]))
    if len(t) > 1:
        d = np.diff(t)
        if (d == 0).any():
            i = _first_bad(d == 0) + 1
            raise InputError(f"duplicate time stamp at index {i}", path=path, field=field,
                             value=float(t[i]))
        if (d < 0).any():
            i = _first_bad(d < 0) + 1
            raise InputError(f"time stamps not increasing at index {i} "
                             f"(previous {float(t[i - 1])!r})", path=path, field=field,
                             value=float(t[i]))


def _read_dataset(f, name, path, *, ndim, width=None):
    if name not in f:
        raise InputError("missing dataset", path=path, field=name)
    obj = f[name]
    if not isinstance(obj, h5py.Dataset):
        raise InputError("expected a dataset, found a group", path=path, field=name)
    try:
        arr = np.asarray(obj[()], dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"not numeric ({e.__class__.__name__})", path=path, field=name) from None
    if arr.ndim != ndim or (width is not None and arr.shape[-1] != width):
        want = "(n,)" if ndim == 1 else f"(n, {width})"
        raise InputError(f"shape {arr.shape}, expected {want}", path=path, field=name)
    return arr


def _check_finite(arr, path, field):
    bad = ~np.isfinite(arr)
    if bad.any():
        i = _first_bad(bad.reshape(len(arr), -1).any(axis=1))
        raise InputError(f"non-finite sample at index {i}", path=path, field=field,
                         value=arr[i].tolist())


def _read_imu(f, path, *, repair_gaps, max_bridge_s):
    if "imu" not in f:
        raise InputError("missing group", path=path, field="/imu")
    t = _read_dataset(f, "imu/t", path, ndim=1)
    dtheta = _read_dataset(f, "imu/dtheta", path, ndim=2, width=3)
    dvel = _read_dataset(f, "imu/dvel", path, ndim=2, width=3)
    for name, arr in (("/imu/dtheta", dtheta), ("/imu/dvel", dvel)):
        if len(arr) != len(t):
            raise InputError(f"{len(arr)} rows but /imu/t has {len(t)}", path=path, field=name)
    if len(t) < 2:
        raise InputError("fewer than 2 IMU samples", path=path, field="/imu/t", value=len(t))
    _check_time(t, path, "/imu/t")
    _check_finite(dtheta, path, "/imu/dtheta")
    _check_finite(dvel, path, "/imu/dvel")
    return _bridge_gaps(t, dtheta, dvel, path, repair=repair_gaps, max_bridge_s=max_bridge_s)


def _bridge_gaps(t, dtheta, dvel, path, *, repair, max_bridge_s):
    """Find IMU gaps (> GAP_FACTOR nominal intervals); repair short ones (module docstring)."""
    d = np.diff(t)
    nominal = float(np.median(d))
    gaps = np.flatnonzero(d > GAP_FACTOR * nominal)
    if len(gaps) == 0:
        return t, dtheta, dvel, []
    repairs = []
    for g in gaps:
        if not repair or d[g] > max_bridge_s + 0.5 * nominal:
            why = ("gap repair is off" if not repair
                   else f"longer than the {max_bridge_s} s that can be bridged")
            raise InputError(f"IMU gap of {d[g]:.6g} s ({d[g] / nominal:.1f} nominal intervals) "
                             f"after t = {float(t[g]):.9g} at index {g + 1}; {why}", path=path,
                             field="/imu/t", value=float(t[g + 1]))
    ok = np.ones(len(d), bool)
    ok[gaps] = False
    ref = np.median(np.linalg.norm(dvel[1:][ok], axis=1))
    pieces_t, pieces_a, pieces_v = [], [], []
    start = 0
    for g in gaps:
        j = g + 1  # first sample after the gap
        k = int(round(d[g] / nominal))
        k = max(k, 2)
        pieces_t.append(t[start:j])
        pieces_a.append(dtheta[start:j])
        pieces_v.append(dvel[start:j])
        new_t = t[g] + (t[j] - t[g]) * np.arange(1, k + 1) / k
        ratio = np.linalg.norm(dvel[j]) / ref if ref > 0 else 1.0
        spans = abs(ratio - k) < abs(ratio - 1.0)
        if spans:
            pieces_a.append(np.repeat(dtheta[j][None] / k, k, axis=0))
            pieces_v.append(np.repeat(dvel[j][None] / k, k, axis=0))
            how = f"split the increment into {k}"
        else:
            lo = max(j - 1, 0)
            hi = min(j + 1, len(t) - 1)
            fill_a = 0.5 * (dtheta[lo] + dtheta[hi])
            fill_v = 0.5 * (dvel[lo] + dvel[hi])
            pieces_a.append(np.concatenate([np.repeat(fill_a[None], k - 1, 0), dtheta[j][None]]))
            pieces_v.append(np.concatenate([np.repeat(fill_v[None], k - 1, 0), dvel[j][None]]))
            how = f"filled {k - 1} lost samples by interpolation"
        pieces_t.append(new_t)
        repairs.append(f"/imu: gap of {d[g]:.6g} s after t = {t[g]:.6f} s (index {j}): {how}")
        start = j + 1
    pieces_t.append(t[start:])
    pieces_a.append(dtheta[start:])
    pieces_v.append(dvel[start:])
    return (np.concatenate(pieces_t), np.concatenate(pieces_a), np.concatenate(pieces_v),
            repairs)


def _read_init(f, path, *, min_static_s):
    if "init" not in f:
        raise InputError("missing group /init (start position and stand-still)", path=path,
                         field="/init")
    a = f["init"].attrs
    init = {}
    for key in ("lat_deg", "lon_deg", "height_m", "static_s"):
        if key not in a:
            raise InputError("missing attribute", path=path, field=f"/init@{key}")
        try:
            init[key] = float(np.asarray(a[key]).reshape(()))
        except (TypeError, ValueError):
            raise InputError("not a number", path=path, field=f"/init@{key}",
                             value=a[key]) from None
        if not np.isfinite(init[key]):
            raise InputError("not finite", path=path, field=f"/init@{key}", value=init[key])
    if abs(init["lat_deg"]) > 90:
        raise InputError("latitude outside [-90, 90] deg", path=path, field="/init@lat_deg",
                         value=init["lat_deg"])
    if init["static_s"] < 0:
        raise InputError("negative stand-still length", path=path, field="/init@static_s",
                         value=init["static_s"])
    if min_static_s is not None and init["static_s"] < min_static_s:
        raise InputError(f"initial stand-still too short for alignment (need at least "
                         f"{min_static_s:g} s)", path=path, field="/init@static_s",
                         value=init["static_s"])
    return init


def _read_head(a, path, where, *, default_beam, inherit=None):
    """Lever arm (3,), latency and beam of the attrs ``a`` of group ``where``."""
    if inherit is None:
        lever, latency, beam = np.zeros(3), 0.0, default_beam
    else:
        lever, latency, beam = inherit[0].copy(), inherit[1], default_beam
    if "lever_arm_m" in a:
        try:
            lever = np.asarray(a["lever_arm_m"], dtype=np.float64).copy()
        except (TypeError, ValueError):
            raise InputError("not numeric", path=path, field=f"{where}@lever_arm_m",
                             value=_attr_value(a["lever_arm_m"])) from None
        if lever.shape != (3,):
            raise InputError(f"shape {lever.shape}, expected (3,) (x right, y forward, z up)",
                             path=path, field=f"{where}@lever_arm_m", value=lever.tolist())
        if not np.all(np.isfinite(lever)) or np.abs(lever).max() > MAX_LEVER_ARM_M:
            raise InputError(f"lever arm must be finite and within {MAX_LEVER_ARM_M:g} m",
                             path=path, field=f"{where}@lever_arm_m", value=lever.tolist())
    if "latency_s" in a:
        try:
            latency = float(np.asarray(a["latency_s"]).reshape(()))
        except (TypeError, ValueError):
            raise InputError("not a number", path=path, field=f"{where}@latency_s",
                             value=_attr_value(a["latency_s"])) from None
        if not np.isfinite(latency) or abs(latency) > MAX_LATENCY_S:
            raise InputError(f"latency must be finite and within {MAX_LATENCY_S:g} s",
                             path=path, field=f"{where}@latency_s", value=latency)
    if "beam" in a:
        beam = _attr_value(a["beam"])
        if isinstance(beam, np.ndarray) or str(beam) not in BEAMS:
            raise InputError(f"beam must be one of {BEAMS}", path=path, field=f"{where}@beam",
                             value=beam)
        beam = str(beam)
    return lever, latency, beam


def _read_nominal(a, path, where, repairs, *, inherit=None):
    nominal = {}
    for key in _NOMINAL_KEYS:
        if key in a:
            try:
                nominal[key] = float(np.asarray(a[key]).reshape(()))
            except (TypeError, ValueError):
                raise InputError("not a number", path=path, field=f"/ldv@{key}",
                                 value=a[key]) from None
            if not np.isfinite(nominal[key]):
                raise InputError("not finite", path=path, field=f"{where}@{key}",
                                 value=nominal[key])
        elif inherit is not None:
            nominal[key] = inherit[key]
        elif key.startswith("mount_"):
            nominal[key] = 0.0
            repairs.append(f"{where}@{key} missing: nominal {key} taken as 0")
        else:
            raise InputError("missing attribute (nominal LDV parameter)", path=path,
                             field=f"{where}@{key}")
    if not 0.0 <= nominal["beam_angle_deg"] < 90.0:
        raise InputError("beam angle must be in [0, 90) deg", path=path,
                         field=f"{where}@beam_angle_deg", value=nominal["beam_angle_deg"])
    if nominal["wavelength_m"] <= 0:
        raise InputError("wavelength must be positive", path=path, field=f"{where}@wavelength_m",
                         value=nominal["wavelength_m"])
    return nominal


def _read_valid_track(g, path, where):
    track = read_track(g, path=str(path))
    v = track.velocity_mps
    bad = track.valid & ~np.isfinite(v)
    if bad.any():
        i = _first_bad(bad)
        raise InputError(f"non-finite velocity in a valid frame at index {i}", path=path,
                         field=f"{where}/velocity_mps", value=float(v[i]))
    for key in _HEAD_KEYS:  # carried by the Drive's own fields, not the track's attrs
        track.attrs.pop(key, None)
    return track


def _read_ldv_aft(f, path, repairs, nominal, head):
    """The Janus pair's aft beam: (track, nominal, lever arm, latency) or Nones."""
    if "ldv_aft" not in f:
        return None, {}, None, None
    g = f["ldv_aft"]
    if not isinstance(g, h5py.Group) or not ("t" in g or "velocity_mps" in g):
        raise InputError("/ldv_aft must be a velocity track (t, velocity_mps, valid)",
                         path=path, field="/ldv_aft",
                         value=sorted(g.keys()) if isinstance(g, h5py.Group) else "dataset")
    nom = _read_nominal(g.attrs, path, "/ldv_aft", repairs, inherit=nominal)
    lever, latency, beam = _read_head(g.attrs, path, "/ldv_aft", default_beam="aft",
                                      inherit=head)
    if beam != "aft":
        raise InputError("the second beam of a Janus pair must be the aft beam",
                         path=path, field="/ldv_aft@beam", value=beam)
    return _read_valid_track(g, path, "/ldv_aft"), nom, lever, latency


def _read_ldv(f, path, repairs):
    if "ldv" not in f:
        raise InputError("missing group /ldv (velocity track or captures)", path=path,
                         field="/ldv")
    g = f["ldv"]
    nominal = _read_nominal(g.attrs, path, "/ldv", repairs)
    head = _read_head(g.attrs, path, "/ldv", default_beam="forward")
    track, captures = None, []
    has_track = "t" in g or "velocity_mps" in g
    if has_track:
        track = _read_valid_track(g, path, "/ldv")
    elif "captures" in g:
        try:
            from ldvsig.capture import list_captures
        except ImportError:  # pragma: no cover - SIM's module not there yet
            raise InputError("this installation cannot read raw captures (ldvsig.capture "
                             "missing)", path=path, field="/ldv/captures") from None
        captures = list(list_captures(path))
        if not captures:
            raise InputError("no captures in the group", path=path, field="/ldv/captures")
    else:
        raise InputError("/ldv is neither a velocity track (t, velocity_mps, valid) nor a "
                         "/ldv/captures group", path=path, field="/ldv", value=sorted(g.keys()))
    if head[2] == "aft" and "ldv_aft" in f:
        raise InputError("/ldv is the aft beam but /ldv_aft holds a second aft beam; "
                         "a Janus pair keeps the forward beam in /ldv", path=path,
                         field="/ldv@beam", value="aft")
    aft = _read_ldv_aft(f, path, repairs, nominal, head)
    kw = {"ldv_track": track, "ldv_captures": captures, "ldv_nominal": nominal,
          "ldv_lever_arm_m": head[0], "ldv_latency_s": head[1], "ldv_beam": head[2],
          "ldv_aft_track": aft[0], "ldv_aft_nominal": aft[1], "ldv_aft_lever_arm_m": aft[2],
          "ldv_aft_latency_s": aft[3]}
    return kw


def _read_gnss(f, path):
    if "gnss" not in f:
        return None, None, None
    t = _read_dataset(f, "gnss/t", path, ndim=1)
    lla = _read_dataset(f, "gnss/lla", path, ndim=2, width=3)
    if len(lla) != len(t):
        raise InputError(f"{len(lla)} rows but /gnss/t has {len(t)}", path=path,
                         field="/gnss/lla")
    _check_time(t, path, "/gnss/t")
    _check_finite(lla, path, "/gnss/lla")
    sigma = None
    if "sigma_m" in f["gnss"]:
        sigma = _read_dataset(f, "gnss/sigma_m", path, ndim=1)
        if len(sigma) != len(t):
            raise InputError(f"{len(sigma)} rows but /gnss/t has {len(t)}", path=path,
                             field="/gnss/sigma_m")
    return t, lla, sigma


def _read_truth(f, path):
    if "truth" not in f:
        return None, {}
    g = f["truth"]
    truth = {}
    for key, obj in g.items():
        if isinstance(obj, h5py.Dataset):
            truth[key] = np.asarray(obj[()])
    for key in _TRUTH_KEYS:
        if key not in truth:
            raise InputError("missing dataset", path=path, field=f"/truth/{key}")
    attrs = {k: _attr_value(v) for k, v in g.attrs.items()}
    return truth, attrs


def load_drive(path, *, parts=("imu", "ldv", "init"), min_static_s=None, repair_gaps=True,
               max_bridge_s=MAX_BRIDGE_S):
    """Read and validate a drive file.

    Parameters
    ----------
    path : str or os.PathLike
        The drive file (HDF5).
    parts : sequence of str or "all"
        Which parts to read and validate, from ``"imu"``, ``"ldv"``, ``"init"``,
        ``"gnss"`` and ``"truth"`` ("all" for every part).  A navigator reads
        only the defaults; ``"gnss"`` and ``"truth"`` are for references and
        reports.  Missing optional groups (/gnss, /truth) give None.
    min_static_s : float, optional
        Minimum initial stand-still (s) the caller needs for alignment; a
        shorter ``/init@static_s`` raises.  None (default): no check.
    repair_gaps : bool
        Bridge IMU gaps up to ``max_bridge_s`` and report them in
        ``Drive.repairs`` (see module docstring); False: any gap raises.
    max_bridge_s : float
        Longest IMU gap that is repaired, s (default 0.05 s).

    Returns
    -------
    Drive

    Raises
    ------
    InputError
        Missing file or not HDF5, missing groups, datasets or attributes,
        bad shapes, non-finite samples (index given), non-increasing or
        duplicate time stamps (index and value), IMU gaps too long to bridge,
        a stand-still shorter than ``min_static_s``, an /ldv that is neither a
        track nor captures.
    """
    path = Path(path)
    if parts == "all":
        parts = PARTS
    parts = tuple(parts)
    for p in parts:
        if p not in PARTS:
            raise InputError(f"unknown drive part, expected one of {PARTS}", field="parts",
                             value=p)
    f = open_h5_read(path, kind="drive file (HDF5)")
    repairs = []
    kw = {}
    with f:
        if "imu" in parts:
            t, dth, dv, rep = _read_imu(f, path, repair_gaps=repair_gaps,
                                        max_bridge_s=max_bridge_s)
            repairs += rep
        else:
            t, dth, dv = np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
        if "init" in parts:
            kw["init"] = _read_init(f, path, min_static_s=min_static_s)
        elif "init" in f:
            try:
                kw["init"] = {k: float(v) for k, v in f["init"].attrs.items()}
            except (TypeError, ValueError):
                pass
        if "ldv" in parts:
            kw.update(_read_ldv(f, path, repairs))
        if "gnss" in parts:
            kw["gnss_t"], kw["gnss_lla"], kw["gnss_sigma_m"] = _read_gnss(f, path)
        if "truth" in parts:
            kw["truth"], kw["truth_attrs"] = _read_truth(f, path)
        attrs = {k: _attr_value(v) for k, v in f.attrs.items()}
    return Drive(imu_t=t, dtheta=dth, dvel=dv, attrs=attrs, repairs=tuple(repairs),
                 path=str(path), **kw)


def _write_head(g, lever, latency, beam, *, default_beam):
    """Head attributes of an /ldv or /ldv_aft group, where they differ from the defaults
    (and the beam always when ``default_beam`` is None)."""
    for key in _HEAD_KEYS:  # a track's own attrs must not contradict the Drive's fields
        if key in g.attrs:
            del g.attrs[key]
    lever = np.zeros(3) if lever is None else np.asarray(lever, np.float64).reshape(3)
    if np.any(lever != 0):
        g.attrs["lever_arm_m"] = lever
    if latency:
        g.attrs["latency_s"] = float(latency)
    if beam not in BEAMS:
        raise ValueError(f"beam must be one of {BEAMS}, got {beam!r}")
    if default_beam is None or beam != default_beam:
        g.attrs["beam"] = str(beam)


def write_drive(path, drive, *, extra=None, compression=None):
    """Write ``drive`` to the drive file ``path`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        File to write (replaced if it exists, only once complete).
    drive : Drive
        What to write.  ``ldv_track`` goes to /ldv as a track with the
        ``ldv_nominal`` attributes and the head attributes (``ldv_lever_arm_m``,
        ``ldv_latency_s``, ``ldv_beam``, where not the defaults); ``ldv_aft_track`` to
        /ldv_aft (beam="aft"); ``truth`` (dict of arrays) to /truth with
        ``truth_attrs``; None parts are left out.  Raw captures
        (``ldv_captures``) are *not* copied: write them with ``extra``
        (e.g. ``ldvsig.capture.write_capture_group`` or ``link_capture``).
    extra : callable, optional
        ``extra(h5file)`` is called with the open (temporary) file before it is
        closed, to add groups such as /ldv/captures (raw-ADC drives).
    compression : str, optional
        HDF5 compression of the IMU datasets (e.g. "gzip"); None: none.

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for key, val in drive.attrs.items():
                f.attrs[key] = val
            g = f.create_group("imu")
            g.create_dataset("t", data=np.asarray(drive.imu_t, np.float64))
            g.create_dataset("dtheta", data=np.asarray(drive.dtheta, np.float64),
                             compression=compression)
            g.create_dataset("dvel", data=np.asarray(drive.dvel, np.float64),
                             compression=compression)
            if drive.init is not None:
                gi = f.create_group("init")
                for key, val in drive.init.items():
                    gi.attrs[key] = float(val)
            if drive.ldv_track is not None:
                gl = write_track(f, drive.ldv_track, name="ldv")
            elif drive.ldv_nominal:
                gl = f.require_group("ldv")
            else:
                gl = None
            if gl is not None:
                for key, val in drive.ldv_nominal.items():
                    gl.attrs[key] = float(val)
                _write_head(gl, drive.ldv_lever_arm_m, drive.ldv_latency_s, drive.ldv_beam,
                            default_beam="forward")
            if drive.ldv_aft_track is not None:
                ga = write_track(f, drive.ldv_aft_track, name="ldv_aft")
                for key, val in (drive.ldv_aft_nominal or drive.ldv_nominal).items():
                    ga.attrs[key] = float(val)
                lever = (drive.ldv_lever_arm_m if drive.ldv_aft_lever_arm_m is None
                         else drive.ldv_aft_lever_arm_m)
                latency = (drive.ldv_latency_s if drive.ldv_aft_latency_s is None
                           else drive.ldv_aft_latency_s)
                _write_head(ga, lever, latency, "aft", default_beam=None)
            if drive.gnss_t is not None:
                gg = f.create_group("gnss")
                gg.create_dataset("t", data=np.asarray(drive.gnss_t, np.float64))
                gg.create_dataset("lla", data=np.asarray(drive.gnss_lla, np.float64))
                if drive.gnss_sigma_m is not None:
                    gg.create_dataset("sigma_m", data=np.asarray(drive.gnss_sigma_m, np.float64))
            if drive.truth is not None:
                gt = f.create_group("truth")
                for key, val in drive.truth.items():
                    gt.create_dataset(key, data=np.asarray(val))
                for key, val in drive.truth_attrs.items():
                    gt.attrs[key] = val
            if extra is not None:
                extra(f)
    return path
