"""Options of the navigator (:func:`nav.navigate.navigate`, ``ldv navigate``): one place for
their defaults, which the command line reads too.

A light module (no numerical imports), so that building the ``ldv`` parser does not load
the navigator.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

from ldvsig.errors import InputError

if TYPE_CHECKING:  # the annotation only: nav.filter loads scipy
    from .filter import FilterTuning

__all__ = ["MODES", "NavOptions", "DEFAULT_IMU_SPEC", "default_tuning"]

#: navigation modes: the aiding sources by name
MODES = ("ins", "ins+ldv", "ins+gnss", "ins+ldv+gnss")


#: The IMU datasheet (:mod:`nav.sim.imu` preset) the filter is tuned for by default: the one
#: source of the default tuning of :class:`NavOptions` and of ``ldv navigate --imu-spec``.
DEFAULT_IMU_SPEC = "paper"


def default_tuning():
    """The default :class:`FilterTuning`: the datasheet tuning of :data:`DEFAULT_IMU_SPEC`."""
    from .navigate import tuning_from_imu_spec
    from .sim.imu import imu_preset

    return tuning_from_imu_spec(imu_preset(DEFAULT_IMU_SPEC))


@dataclasses.dataclass(frozen=True)
class NavOptions:
    """Options of :func:`navigate` (SI units unless the name says otherwise).

    Attributes
    ----------
    mode : {"ins", "ins+ldv", "ins+gnss", "ins+ldv+gnss"}
        Aiding: none, the LDV, GNSS positions (``/gnss``), or both.
    layout : {"beam20", "paper14", "extended18"}
        ``beam20`` (default): the spec's beam model (:mod:`nav.measurements`: reading
        ``(1+K)(u . v_L -+ tan(theta) w . v_L)`` with lever arm and latency, Janus pairs,
        non-holonomic constraints) with 20 states (18 + latency + the motion's pitch).
        ``paper14`` / ``extended18``: the paper's 14 error states, or 18 with the vertical
        channel and mount pitch, with the older LDV model (vehicle moving along the LDV axis,
        the speed copied along it; kept for comparison and for the road calibration).
    ldv_update : {"velocity", "displacement"}
        Epoch-mean velocity residuals, or displacement increments over
        ``displacement_interval_s`` (an integer number of epochs).
    update_interval_s, predict_dt_s : float
        Epoch (update and output) interval and prediction sub-step, s.
    displacement_interval_s : float
        Interval of the displacement-increment update, s.
    gate_probability : float
        Chi-square gate: innovations beyond this quantile are rejected.
    zupt_sigma_mps : float
        1-sigma of a zero-velocity update, m/s.
    ldv_speed_sigma_rel, ldv_speed_sigma_floor_mps : float
        Frame speed noise when the track carries no ``velocity_sigma_mps``.
    ldv_cross_psd : float
        Spectral density of the vehicle's velocity off the LDV axis, (m/s)^2 s.
    nhc : bool or None
        Non-holonomic constraints (``beam20`` only; None: on whenever the LDV or GNSS aids).
    nhc_sigma_lateral_mps, nhc_sigma_vertical_mps : float
        1-sigma of the epoch-mean lateral and vertical velocity of the vehicle's motion frame
        on a straight road (slip, suspension heave), m/s.
    nhc_sideslip_deg_per_g : float
        Sideslip angle per g of lateral acceleration allowed for in turns (deg/g).
    ldv_model_psd : float
        Unmodelled LDV reading noise density of the beam model, (m/s)^2 s.
    ldv_model_psd_rel : float
        Relative density (s) of LDV reading noise proportional to the speed and coloured
        beyond a frame (speckle, surface texture; beam model): ``2 sigma_c^2 tau_c`` of a
        Gauss-Markov fraction sigma_c with correlation time tau_c, as ``ldv allan`` reads it
        at averaging times beyond tau_c, ``(N / v)^2`` minus the frames' white part
        (:class:`nav.measurements.LdvBeam`).  0: none (white frame noise only).
    gnss_lever_arm_m : tuple of float
        IMU to GNSS antenna, body RFU, m.
    vertical : str or None
        Vertical channel: "hold", "damped", "free" (:mod:`nav.strapdown`), "vehicle" (free
        strapdown whose vertical velocity is set at every epoch to that of motion along the
        vehicle's forward axis: bounded, and exact for a car without heave) or "ldv" (14-state
        filter with the LDV: free strapdown vertical channel whose velocity is slaved to the
        LDV's vertical velocity ``(C~ u s)_U`` at every epoch, zero at stand-stills, so the
        horizontal Coriolis terms and the height follow grades without vertical error states).
        None: "vehicle" for pure INS with ``beam20`` ("hold" with the older layouts),
        "ldv" for paper14 with the LDV, "free" (aided by the vertical error states) for
        extended18 / beam20 with aiding.
    in_motion : bool or None
        Force (True) or forbid (False) in-motion alignment; None: when static_s < 30 s.
    in_motion_hypotheses : int
        Number of heading hypotheses of the in-motion alignment (1-sigma half their
        spacing each; fewer and wider ones are over-confident, see the module notes).
    in_motion_select_s : float
        Longest driving time before the best hypothesis is kept, s.
    in_motion_prune : float
        Hypotheses whose innovation log-likelihood falls this far below the best are
        dropped (checked every 5 epochs); the bank stops when one is left (after 30 s).
    max_ldv_gap_s : float
        LDV gaps longer than this are reported, s.
    gate_max_rejections : int
        After this many consecutive rejected LDV updates the next one is applied without
        the gate (a diverged filter must be able to recover); counted in ``gate_forced``.
    smooth : bool
        Also compute the RTS-smoothed solution.
    tuning : FilterTuning
    heading_sigma_deg : float or None
        Initial heading 1-sigma of the fine alignment (None: the coarse alignment's own
        figure, at least 0.5 deg; the level starts at the coarse figure, at least 1e-4 rad).
    position_sigma_m : float
        1-sigma of the ``/init`` start position, m, on each of east, north and up: how well
        the start point is known (a surveyed marker: centimetres; a GNSS fix: metres).  The
        LDV and the non-holonomic constraints measure velocity only, so without GNSS this
        prior is never reduced: it stays in the position sigma for the whole drive.  Static
        start only (the in-motion alignment starts from 5 m).
    fine_alignment : {"inertial", "zupt"}
        "inertial": the stand-still attitude and sensor biases come from the inertial-frame
        (anti-sway) alignment of :mod:`nav.inertial_align`, which replaces the filter's at
        the end of the stand-still; "zupt": the filter's own ZUPT fine alignment.
    """

    mode: str = "ins+ldv"
    layout: str = "beam20"
    ldv_update: str = "velocity"
    update_interval_s: float = 1.0
    predict_dt_s: float = 0.1
    displacement_interval_s: float = 5.0
    gate_probability: float = 0.9999
    zupt_sigma_mps: float = 0.001
    ldv_speed_sigma_rel: float = 1e-3
    ldv_speed_sigma_floor_mps: float = 2e-3
    ldv_cross_psd: float = 1e-5
    vertical: str | None = None
    nhc: bool | None = None
    nhc_sigma_lateral_mps: float = 0.01
    nhc_sigma_vertical_mps: float = 0.01
    nhc_sideslip_deg_per_g: float = 1.0
    ldv_model_psd: float = 1e-6
    ldv_model_psd_rel: float = 0.0
    gnss_lever_arm_m: tuple = (0.0, 0.0, 0.0)
    in_motion: bool | None = None
    in_motion_hypotheses: int = 360
    in_motion_select_s: float = 300.0
    in_motion_prune: float = 30.0
    max_ldv_gap_s: float = 2.0
    gate_max_rejections: int = 10
    smooth: bool = False
    tuning: FilterTuning = dataclasses.field(default_factory=lambda: default_tuning())
    heading_sigma_deg: float | None = None
    position_sigma_m: float = 1.0
    fine_alignment: str = "inertial"

    def __post_init__(self):
        if self.mode not in MODES:
            raise InputError(f"mode must be one of {', '.join(MODES)}", field="mode",
                             value=self.mode)
        if self.layout not in ("paper14", "extended18", "beam20"):
            raise InputError("filter must be 'beam20', 'paper14' or 'extended18'",
                             field="filter", value=self.layout)
        if self.ldv_update == "displacement" and self.layout == "beam20":
            raise InputError("displacement updates need the paper14 or extended18 filter",
                             field="ldv_update", value=self.ldv_update)
        if "gnss" in self.mode and self.layout != "beam20":
            raise InputError("GNSS modes need the beam20 filter", field="filter",
                             value=self.layout)
        if self.ldv_update not in ("velocity", "displacement"):
            raise InputError("ldv update must be 'velocity' or 'displacement'",
                             field="ldv_update", value=self.ldv_update)
        if not self.update_interval_s > 0 or not self.predict_dt_s > 0:
            raise InputError("update and prediction intervals must be > 0",
                             field="update_interval_s",
                             value=(self.update_interval_s, self.predict_dt_s))
        if self.predict_dt_s > self.update_interval_s:
            raise InputError("prediction step longer than the update interval",
                             field="predict_dt_s", value=self.predict_dt_s)
        if self.fine_alignment not in ("inertial", "zupt"):
            raise InputError("fine alignment must be 'inertial' or 'zupt'",
                             field="--fine-alignment", value=self.fine_alignment)
        if not (math.isfinite(self.position_sigma_m) and self.position_sigma_m > 0.0):
            raise InputError("start position sigma must be > 0 m", field="--position-sigma",
                             value=self.position_sigma_m)
        if not (math.isfinite(self.ldv_model_psd_rel) and self.ldv_model_psd_rel >= 0.0):
            raise InputError("relative LDV noise density must be >= 0 s",
                             field="--ldv-coloured-psd", value=self.ldv_model_psd_rel)
        if not 0.0 < self.gate_probability < 1.0:
            raise InputError("gate probability must lie in (0, 1)", field="gate",
                             value=self.gate_probability)
