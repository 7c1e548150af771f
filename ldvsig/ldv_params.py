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

__all__ = ["Calibration", "load_calibration", "save_calibration", "nominal_scale_factor"]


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
        d = dict(self.extra)
        d["scale_error"] = float(self.scale_error)
        d["scale_factor_mps_per_hz"] = self.scale_factor_mps_per_hz
        d["scale_factor_sigma"] = self.sigmas.get("scale_factor_mps_per_hz")
        d["mount_yaw_deg"] = self.mount_yaw_deg
        d["mount_pitch_deg"] = self.mount_pitch_deg
        d["frequency_offset_hz"] = float(self.frequency_offset_hz)
        for k, v in self.sigmas.items():
            if k != "scale_factor_mps_per_hz":
                d[f"{k}_sigma"] = v
        d["method"] = self.method
        d["source"] = self.source
        return d


_KNOWN = frozenset({"scale_error", "scale_factor_mps_per_hz", "scale_factor_sigma", "mount_yaw_deg",
          "mount_pitch_deg", "frequency_offset_hz", "method", "source"})


def save_calibration(path, cal):
    """Write ``cal`` as the spec's calibration JSON, atomically."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(cal.to_json_dict(), indent=2, sort_keys=True) + "\n")
    return Path(path)


def load_calibration(path):
    """Read a calibration JSON (the spec's fields; unknown ones kept in ``extra``).

    Raises
    ------
    InputError
        If the file is missing, not JSON, or a field has a bad value.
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

    def num(key, default=None, *, finite=True):
        v = d.get(key, default)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError("must be a number", path=path, field=key, value=v)
        if finite and not math.isfinite(v):
            raise InputError("must be finite", path=path, field=key, value=v)
        return float(v)

    k = num("scale_factor_mps_per_hz")
    if k is not None and k <= 0:
        raise InputError("must be positive", path=path, field="scale_factor_mps_per_hz", value=k)
    e = num("scale_error", 0.0)
    if e <= -1:
        raise InputError("must exceed -1", path=path, field="scale_error", value=e)
    sigmas = {}
    for key, v in d.items():
        if key.endswith("_sigma") and key != "scale_factor_sigma" and v is not None:
            sigmas[key[: -len("_sigma")]] = num(key)
    if d.get("scale_factor_sigma") is not None:
        sigmas["scale_factor_mps_per_hz"] = num("scale_factor_sigma")
    extra = {k2: v for k2, v in d.items() if k2 not in _KNOWN and not k2.endswith("_sigma")}
    return Calibration(scale_error=e, scale_factor_mps_per_hz=k,
                       mount_yaw_deg=num("mount_yaw_deg"), mount_pitch_deg=num("mount_pitch_deg"),
                       frequency_offset_hz=num("frequency_offset_hz", 0.0), sigmas=sigmas,
                       method=str(d.get("method", "")), source=str(d.get("source", "")),
                       extra=extra)
