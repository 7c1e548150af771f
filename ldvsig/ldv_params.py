"""The LDV's parameters and the calibration JSON of the spec.

The calibration result (``shared/spec/formats.md``) is a JSON object::

    {"scale_factor_mps_per_hz": ..., "scale_factor_sigma": ...,
     "scale_error": ..., "mount_pitch_deg": ..., "mount_yaw_deg": ...,
     "..._sigma": ..., "method": "...", "source": "..."}

It lives here, at the bottom of the dependency chain, so that ``ldv process``
(``ldvsig``), ``ldv calibrate`` (``calib``) and ``ldv navigate`` (``nav``)
all read it the same way.

The scale factor k (m/s per Hz) maps Doppler frequency to speed,
v = k f_D, with nominal value k0 = wavelength / (2 cos theta).  A calibrated
``scale_error`` e means the LDV with nominal parameters reads (1 + e) times the
true speed, so the corrected speed is v_nominal / (1 + e), i.e.
k = k0 / (1 + e).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from .atomic import atomic_path
from .errors import InputError

__all__ = ["Calibration", "load_calibration", "save_calibration", "nominal_scale_factor",
           "assess_calibration", "check_calibration_geometry", "applied_calibration",
           "calibration_label", "warn_weak", "CALIBRATED_ATTR", "SCHEMA", "FORMAT"]


def nominal_scale_factor(wavelength_m, beam_angle_deg):
    """Nominal scale factor k0 = wavelength / (2 cos theta), m/s per Hz."""
    return wavelength_m / (2.0 * math.cos(math.radians(beam_angle_deg)))


@dataclasses.dataclass(frozen=True)
class Calibration:
    """An LDV calibration (the spec's calibration JSON).

    Attributes
    ----------
    scale_error : float
        Relative scale error of the nominal parameters (dimensionless):
        the nominal LDV reads (1 + scale_error) times the true speed.
    scale_factor_mps_per_hz : float or None
        Calibrated scale factor k, m/s per Hz (None when not known).
    mount_yaw_deg, mount_pitch_deg : float or None
        Calibrated mount angles (absolute, deg), None when not estimated.
    frequency_offset_hz : float
        Frequency offset removed before scaling (acousto-optic shift residue), Hz.
    sigmas : dict
        1-sigma uncertainties by field name (``"scale_error"``, ...).
    method, source : str
        How and from what the calibration was made.
    extra : dict
        Any other fields (kept through load and save).
    """

    scale_error: float = 0.0
    scale_factor_mps_per_hz: float | None = None
    mount_yaw_deg: float | None = None
    mount_pitch_deg: float | None = None
    frequency_offset_hz: float = 0.0
    sigmas: dict = dataclasses.field(default_factory=dict)
    method: str = ""
    source: str = ""
    extra: dict = dataclasses.field(default_factory=dict)

    def corrected_speed(self, speed_nominal_mps):
        """Speed corrected for the scale error: v / (1 + scale_error), m/s."""
        return speed_nominal_mps / (1.0 + self.scale_error)

    def to_json_dict(self):
        """The JSON object: spec fields at the top, geometry, quality flags, ``details``."""
        x = dict(self.extra)
        d = {"format": FORMAT}
        for key in _GEOMETRY:
            v = x.pop(key, None)
            d[key] = None if v is None else float(v)
        d["details"] = x
        d["warnings"] = assess_calibration(self)
        d["scale_error"] = float(self.scale_error)
        d["scale_factor_mps_per_hz"] = self.scale_factor_mps_per_hz
        d["scale_factor_sigma"] = self.sigmas.get("scale_factor_mps_per_hz")
        d["mount_yaw_deg"] = self.mount_yaw_deg
        d["mount_pitch_deg"] = self.mount_pitch_deg
        d["frequency_offset_hz"] = float(self.frequency_offset_hz)
        for k, v in self.sigmas.items():
            v = None if v is None or not math.isfinite(v) else float(v)
            if f"{k}_sigma" in _SIGMA_KEYS:
                d[f"{k}_sigma"] = v
            elif k != "scale_factor_mps_per_hz":
                x[f"{k}_sigma"] = v
        d["method"] = self.method
        d["source"] = self.source
        return d


#: the format tag written into every calibration JSON
FORMAT = "ldv-calibration/1"

#: top-level keys of the calibration JSON and what they hold (spec fields first)
SCHEMA = {
    "scale_factor_mps_per_hz": "number or null", "scale_factor_sigma": "number or null",
    "scale_error": "number", "scale_error_sigma": "number or null",
    "mount_yaw_deg": "number or null", "mount_yaw_deg_sigma": "number or null",
    "mount_pitch_deg": "number or null", "mount_pitch_deg_sigma": "number or null",
    "frequency_offset_hz": "number", "frequency_offset_hz_sigma": "number or null",
    "method": "string", "source": "string",
    # extensions (ldv-workbench): the geometry the calibration was made for, checks of
    # its quality, the tool's own details
    "wavelength_m": "number or null", "beam_angle_deg": "number or null",
    "warnings": "list of strings", "format": "string", "details": "object",
}
_GEOMETRY = ("wavelength_m", "beam_angle_deg")
_SIGMA_KEYS = {"scale_error_sigma": "scale_error", "mount_yaw_deg_sigma": "mount_yaw_deg",
               "mount_pitch_deg_sigma": "mount_pitch_deg",
               "frequency_offset_hz_sigma": "frequency_offset_hz",
               "scale_factor_sigma": "scale_factor_mps_per_hz"}
#: relative disagreement of the nominal scale factors k0 = wavelength / (2 cos theta) of the
#: calibration and of the data beyond which the calibration belongs to another geometry
GEOMETRY_REL_TOL = 0.02
#: a result is flagged weak above these 1-sigma values (or when sigma exceeds |value|)
WEAK_SIGMA = {"scale_error": 1e-3, "mount_yaw_deg": 0.05, "mount_pitch_deg": 0.05}


def assess_calibration(cal):
    """Quality flags of a calibration: one sentence per weak or unobservable term.

    A term is flagged when its 1-sigma exceeds its magnitude (the estimate is not
    distinguishable from zero), exceeds :data:`WEAK_SIGMA`, or is missing (not
    estimated / unobservable).

    Returns
    -------
    list of str
    """
    out = []
    sg = cal.sigmas or {}
    units = {"scale_error": (1e6, "ppm"), "mount_yaw_deg": (3600.0, "arcsec"),
             "mount_pitch_deg": (3600.0, "arcsec")}
    for key, (mul, unit) in units.items():
        v = getattr(cal, key)
        name = key.replace("_deg", "").replace("_", " ")
        if v is None:
            if key == "mount_pitch_deg" and cal.method.startswith("road"):
                out.append(f"{name} not estimated (unobservable with this method): the "
                           "nominal value stays in force")
            continue
        sig = sg.get(key)
        if sig is None or not math.isfinite(sig):
            if cal.method:
                out.append(f"{name}: no uncertainty given")
            continue
        if key == "mount_yaw_deg" or key == "mount_pitch_deg":
            nominal = (cal.extra or {}).get(f"nominal_{key}", 0.0) or 0.0
            mag = abs(v - nominal)
        else:
            mag = abs(v)
        if sig > WEAK_SIGMA[key]:
            out.append(f"{name} weak: 1-sigma {sig * mul:.0f} {unit} exceeds "
                       f"{WEAK_SIGMA[key] * mul:.0f} {unit}")
        elif sig > mag:
            out.append(f"{name} not significant: 1-sigma {sig * mul:.1f} {unit} exceeds the "
                       f"estimate {mag * mul:.1f} {unit}")
    x = cal.extra or {}
    if x.get("time_offset_observable") is False:
        out.append("time offset unobservable (constant speed): taken as 0")
    return out


def warn_weak(cal, *, prog="ldv", stream=None):
    """Print each :func:`assess_calibration` flag of ``cal`` as ``PROG: warning: ...``.

    Returns the flags.
    """
    import sys

    flags = assess_calibration(cal)
    for w in flags:
        print(f"{prog}: warning: {w}", file=stream or sys.stderr)
    return flags


def check_calibration_geometry(cal, *, wavelength_m, beam_angle_deg, path=None,
                               where="the data"):
    """Raise if ``cal`` was made for another wavelength or beam angle than the data's.

    The calibration's own ``wavelength_m``/``beam_angle_deg`` are compared when it
    states them; otherwise its implied nominal scale factor k (1 + e) against the
    data's k0, within :data:`GEOMETRY_REL_TOL` (a calibration corrects per mille,
    a wrong geometry changes k0 by tens of per cent).

    Raises
    ------
    InputError
        Naming both geometries.
    """
    x = cal.extra or {}
    wl_c, th_c = x.get("wavelength_m"), x.get("beam_angle_deg")
    wl = None if wavelength_m is None else float(wavelength_m)
    th = None if beam_angle_deg is None else float(beam_angle_deg)
    src = f" ({cal.source})" if cal.source else ""
    if th_c is not None and th is not None and math.isfinite(th) and \
            abs(float(th_c) - th) > 0.5:
        raise InputError(f"calibration made for beam angle {float(th_c):g} deg{src}, "
                         f"{where} has {th:g} deg", path=path, field="beam_angle_deg")
    if wl_c is not None and wl is not None and math.isfinite(wl) and \
            abs(float(wl_c) / wl - 1.0) > 1e-3:
        raise InputError(f"calibration made for wavelength {float(wl_c):g} m{src}, {where} "
                         f"has {wl:g} m", path=path, field="wavelength_m")
    if cal.scale_factor_mps_per_hz and wl is not None and th is not None and \
            math.isfinite(wl) and math.isfinite(th):
        k0_cal = float(cal.scale_factor_mps_per_hz) * (1.0 + float(cal.scale_error))
        k0 = nominal_scale_factor(wl, th)
        if abs(k0_cal / k0 - 1.0) > GEOMETRY_REL_TOL:
            raise InputError(f"calibration's scale factor {cal.scale_factor_mps_per_hz:.6g} "
                             f"m/s/Hz{src} belongs to another geometry than {where} "
                             f"(nominal {k0:.6g} m/s/Hz at {wl:g} m, {th:g} deg)",
                             path=path, field="scale_factor_mps_per_hz")


def save_calibration(path, cal):
    """Write ``cal`` as the spec's calibration JSON, atomically, with its quality flags."""
    d = cal.to_json_dict()
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(d, indent=2, sort_keys=True) + "\n")
    return Path(path)


def _type_ok(v, kind):
    if v is None:
        return "null" in kind
    if kind.startswith("number"):
        return isinstance(v, (int, float)) and not isinstance(v, bool)
    if kind == "string":
        return isinstance(v, str)
    if kind == "object":
        return isinstance(v, dict)
    if kind == "list of strings":
        return isinstance(v, list) and all(isinstance(x, str) for x in v)
    return False


def load_calibration(path):
    """Read and validate a calibration JSON.

    Every top-level key must be one of :data:`SCHEMA` with the type given there;
    at least one of ``scale_error`` and ``scale_factor_mps_per_hz`` must be
    present; numbers must be finite, sigmas non-negative.  The tool's own
    details (``details``) are kept in :attr:`Calibration.extra`.

    Raises
    ------
    InputError
        If the file is missing, not JSON, has a missing or unknown key or a
        field of the wrong type or value (one line naming file, key and value).
    """
    path = Path(path)
    if not path.exists():
        raise InputError("no such file", path=path)
    try:
        d = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"not valid JSON ({e})", path=path) from None
    if not isinstance(d, dict):
        raise InputError("expected a JSON object", path=path, value=type(d).__name__)
    unknown = sorted(set(d) - set(SCHEMA))
    if unknown:
        raise InputError(f"unknown key(s) {', '.join(map(repr, unknown))}; a calibration "
                         f"holds {', '.join(k for k in SCHEMA if not k.endswith('_sigma'))} "
                         "(and *_sigma)", path=path, field=unknown[0])
    if d.get("scale_error") is None and d.get("scale_factor_mps_per_hz") is None:
        raise InputError("missing key: a calibration needs scale_error or "
                         "scale_factor_mps_per_hz", path=path)
    for key, v in d.items():
        if not _type_ok(v, SCHEMA[key]):
            raise InputError(f"must be a {SCHEMA[key]}", path=path, field=key, value=v)
        if SCHEMA[key].startswith("number") and v is not None and not math.isfinite(v):
            raise InputError("must be finite", path=path, field=key, value=v)
    if d.get("format") not in (None, FORMAT):
        raise InputError(f"unsupported format, expected {FORMAT}", path=path, field="format",
                         value=d["format"])

    def num(key, default=None):
        v = d.get(key, default)
        return None if v is None else float(v)

    k = num("scale_factor_mps_per_hz")
    if k is not None and k <= 0:
        raise InputError("must be positive", path=path, field="scale_factor_mps_per_hz", value=k)
    e = num("scale_error", 0.0)
    if e <= -1:
        raise InputError("must exceed -1", path=path, field="scale_error", value=e)
    for key in _GEOMETRY:
        v = num(key)
        if v is not None and not (0 < v < (90 if key == "beam_angle_deg" else 1e-3)):
            raise InputError("out of range", path=path, field=key, value=v)
    sigmas = {}
    for key, name in _SIGMA_KEYS.items():
        v = num(key)
        if v is not None:
            if v < 0:
                raise InputError("a sigma must be >= 0", path=path, field=key, value=v)
            sigmas[name] = v
    extra = dict(d.get("details") or {})
    for key in _GEOMETRY:
        if d.get(key) is not None:
            extra[key] = float(d[key])
    return Calibration(scale_error=e, scale_factor_mps_per_hz=k,
                       mount_yaw_deg=num("mount_yaw_deg"), mount_pitch_deg=num("mount_pitch_deg"),
                       frequency_offset_hz=num("frequency_offset_hz", 0.0), sigmas=sigmas,
                       method=str(d.get("method", "")), source=str(d.get("source", "")),
                       extra=extra)


# --- the one "already calibrated" marker on tracks ---------------------------------------------
#: track attribute naming the calibration a track's speeds were scaled with; non-empty on
#: every calibrated track (``ldv process --calibration``, :func:`calib.bench.apply_calibration`)
CALIBRATED_ATTR = "calibration_source"


def calibration_label(cal):
    """The marker value for ``cal``: its method and source (never empty)."""
    return f"{cal.method} {cal.source}".strip() or "calibration (unnamed)"


def applied_calibration(attrs):
    """The calibration a track's speeds already carry (its marker), or "" if none.

    Also recognises ``calibration_scale_error``, which older versions of
    ``apply_calibration`` wrote without a marker.
    """
    attrs = attrs or {}
    v = attrs.get(CALIBRATED_ATTR, "")
    if isinstance(v, bytes):
        v = v.decode()
    v = str(v).strip()
    if not v and "calibration_scale_error" in attrs:
        v = str(attrs.get("calibration_method", "") or "calibration (unnamed)")
    return v
