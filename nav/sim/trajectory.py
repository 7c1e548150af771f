"""Analytic land-vehicle trajectories: smooth speed, heading, pitch and roll profiles.

A trajectory is four *channels* of time, each a constant plus a sum of smooth
steps with closed-form values and first derivatives:

* value step of size D over [t0, t0 + T]: ``D * S(u)``, u = (t - t0) / T, with the
  raised-cosine-jerk shape ``S(u) = u - sin(2 pi u) / (2 pi)`` (0 before, 1 after).
  S, S' and S'' are continuous (S'(0) = S'(1) = S''(0) = S''(1) = 0), so the
  channel is C2: a speed step has a raised-cosine acceleration pulse (peak
  2 D / T) and a continuous jerk.
* rate step of size r over [t0, t0 + T]: the *rate* rises by r with the shape S,
  the value is ``r T I(u)`` with ``I(u) = u^2/2 + (cos(2 pi u) - 1)/(4 pi^2)``
  (``u - 1/2`` after the step): the channel is C3.  A turn at a constant rate
  is a rate step +r (entry) and a rate step -r (exit).

Channels: ``speed`` (ground speed s along the vehicle's forward axis, m/s),
``heading`` (clockwise from north, rad), ``pitch`` (the road grade, rad) and
``roll`` (rad), all of the *vehicle* frame v (RFU, x right, y forward, z up).
The vehicle moves along its forward axis: vel_v = [0, s, 0], so

    vel_n = s [sin(psi) cos(theta), cos(psi) cos(theta), sin(theta)]        (ENU)

and, with C_v^n = R_z(-psi) R_x(theta) R_y(phi) (:func:`nav.rotations.euler_to_mat_nb`),
the angular rate of v over n in v is (differentiating that product)

    omega_nv^v = [cos(phi) theta' + sin(phi) cos(theta) psi',
                  phi' - sin(theta) psi',
                  sin(phi) theta' - cos(phi) cos(theta) psi'].

Position: latitude, longitude and height follow the ODE
lat' = v_N / (R_M + h), lon' = v_E / ((R_N + h) cos lat), h' = v_U
(e.g. Titterton & Weston, "Strapdown Inertial Navigation Technology", 2nd ed.,
2004, eq. 3.79-3.81).  It is integrated on a 0.1 s grid by 8-node Gauss-Legendre
quadrature per grid interval, with Picard iteration for the (tiny) dependence
of the radii on latitude, and interpolated between grid points by cubic Hermite
polynomials using the exact rates: the truth position is exact to well below a
micrometre (see ``tests/test_trajectory.py``).

Segment boundaries of the built-in scenarios fall on whole seconds, so every
IMU interval of an integer sample rate lies inside one smooth piece: the
Gauss-Legendre increments of :mod:`nav.sim.imu` are then exact to rounding.

Scenarios (:func:`scenario`): ``paper`` (the seed's experiment: 300 s stand-
still, 4300 s non-stop drive in one general direction, mean about 15 m/s, top
27 m/s), ``city`` (turns and stops, 10 min after a 120 s stand-still),
``loop`` (a 300 m radius circle, 15 min of driving after 60 s), ``short``
(alias ``test``: 60 s stand-still + 120 s of driving, for tests), and the drives of
issue 9: ``paper-climb`` (4600 s of the paper's shape on knots: speed 6-26.5 m/s,
heading within +-25 deg, a sustained +0.4 deg average grade, about 69 km and 480 m
of climb, three scheduled LDV dropouts of 2.5, 1 and 4 s), ``paper-flat`` (its flat
twin: the same drive for the same seed with zero grade) and ``hilly`` (960 s once
round a 10.5 km loop, grade +0.4 deg on average varying about 1.2 deg a minute,
about 75 m of climb).  Their shape is drawn from the seed.

Body motion
-----------
Without body motion the vehicle frame v moves exactly along the road (the
"ideal" vehicle).  A :class:`BodyMotion` (``Trajectory.body``, or
:meth:`Trajectory.with_body`) adds a real car's lateral slip in turns,
suspension heave and pitch and roll vibration: the velocity is then
``vel_n = C_r^n [slip, s, heave_rate]`` in the road frame r (heading, grade and
cross slope of the channels) and the body's Euler angles are the road's plus the
vibration, with the angular rate from the same formula applied to the body's
angles and the acceleration ``C_r^n (d/dt vel_r + omega_nr^r x vel_r)``.  All terms
are analytic, so the IMU increments stay exact and consistent with the position
and attitude.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import earth
from ..rotations import euler_to_mat_nb
from ._kernels import body_points, tone_sums

__all__ = ["Channel", "Trajectory", "ScenarioBuilder", "scenario", "SCENARIOS",
           "shape_s", "shape_ds", "shape_i", "DEFAULT_START"]

#: Start of the built-in scenarios: near Changsha (lat deg, lon deg, height m).
DEFAULT_START = (28.2, 112.9, 50.0)
_TWO_PI = 2.0 * math.pi
_GL8 = np.polynomial.legendre.leggauss(8)
_GL4 = np.polynomial.legendre.leggauss(4)


def shape_s(u):
    """Raised-cosine step shape S(u) = u - sin(2 pi u)/(2 pi), clipped to [0, 1] outside."""
    u = np.clip(u, 0.0, 1.0)
    return u - np.sin(_TWO_PI * u) / _TWO_PI


def shape_ds(u):
    """dS/du = 1 - cos(2 pi u) on [0, 1], 0 outside."""
    inside = (u >= 0.0) & (u <= 1.0)
    return np.where(inside, 1.0 - np.cos(_TWO_PI * np.clip(u, 0.0, 1.0)), 0.0)


def shape_i(u):
    """Integral of S: I(u) = u^2/2 + (cos(2 pi u) - 1)/(4 pi^2) on [0, 1].

    0 before the step, u - 1/2 after it."""
    u = np.asarray(u, dtype=float)
    uc = np.clip(u, 0.0, 1.0)
    inner = 0.5 * uc * uc + (np.cos(_TWO_PI * uc) - 1.0) / (_TWO_PI * _TWO_PI)
    return np.where(u > 1.0, u - 0.5, inner)


@dataclasses.dataclass(frozen=True)
class Channel:
    """A smooth scalar profile: ``x0`` plus value steps and rate steps.

    Parameters
    ----------
    x0 : float
        Value before any step (unit of the channel: m/s or rad).
    value_steps : array_like, shape (m, 3)
        Rows ``(t0, T, D)``: the value changes by D over [t0, t0 + T] (s, s, unit).
    rate_steps : array_like, shape (k, 3)
        Rows ``(t0, T, r)``: the rate changes by r (unit/s) over [t0, t0 + T].
    """

    x0: float = 0.0
    value_steps: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    rate_steps: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self):
        for name in ("value_steps", "rate_steps"):
            a = np.asarray(getattr(self, name), dtype=float).reshape(-1, 3)
            if np.any(a[:, 1] <= 0):
                raise ValueError(f"Channel.{name}: step durations must be positive, "
                                 f"got {a[a[:, 1] <= 0, 1]}")
            object.__setattr__(self, name, a)

    def __call__(self, t):
        """Value and first derivative at times ``t`` (s): ``(x, xdot)``, shapes of ``t``."""
        t = np.asarray(t, dtype=float)
        shape = t.shape
        flat = t.ravel()
        order = None
        if flat.size > 1 and np.any(np.diff(flat) < 0):
            order = np.argsort(flat, kind="stable")
            flat = flat[order]
        x = np.full(flat.shape, float(self.x0))
        xd = np.zeros(flat.shape)
        vs, rs = self.value_steps, self.rate_steps
        if len(vs):
            end = vs[:, 0] + vs[:, 1]
            o = np.argsort(end, kind="stable")
            cum = np.concatenate([[0.0], np.cumsum(vs[o, 2])])
            x += cum[np.searchsorted(end[o], flat, side="right")]
            for t0, dur, d in vs:
                i0, i1 = np.searchsorted(flat, [t0, t0 + dur], side="left")
                if i1 > i0:
                    u = (flat[i0:i1] - t0) / dur
                    x[i0:i1] += d * shape_s(u)
                    xd[i0:i1] += d / dur * shape_ds(u)
        if len(rs):
            end = rs[:, 0] + rs[:, 1]
            o = np.argsort(end, kind="stable")
            cum_r = np.concatenate([[0.0], np.cumsum(rs[o, 2])])
            cum_rt = np.concatenate([[0.0], np.cumsum(rs[o, 2] * (rs[o, 0] + 0.5 * rs[o, 1]))])
            k = np.searchsorted(end[o], flat, side="right")
            x += cum_r[k] * flat - cum_rt[k]
            xd += cum_r[k]
            for t0, dur, r in rs:
                i0, i1 = np.searchsorted(flat, [t0, t0 + dur], side="left")
                if i1 > i0:
                    u = (flat[i0:i1] - t0) / dur
                    x[i0:i1] += r * dur * shape_i(u)
                    xd[i0:i1] += r * shape_s(u)
        if order is not None:
            xs, xds = np.empty_like(x), np.empty_like(xd)
            xs[order], xds[order] = x, xd
            x, xd = xs, xds
        return x.reshape(shape), xd.reshape(shape)

    def second(self, t):
        """Second derivative at times ``t`` (s), shape of ``t`` (unit/s^2; continuous: the
        steps are C2)."""
        t = np.asarray(t, dtype=float)
        shape = t.shape
        flat = t.ravel()
        order = None
        if flat.size > 1 and np.any(np.diff(flat) < 0):
            order = np.argsort(flat, kind="stable")
            flat = flat[order]
        out = np.zeros(flat.shape)
        for steps, is_rate in ((self.value_steps, False), (self.rate_steps, True)):
            for t0, dur, d in steps:
                i0, i1 = np.searchsorted(flat, [t0, t0 + dur], side="left")
                if i1 > i0:
                    u = np.clip((flat[i0:i1] - t0) / dur, 0.0, 1.0)
                    if is_rate:  # r S'(u) / T
                        out[i0:i1] += d / dur * (1.0 - np.cos(_TWO_PI * u))
                    else:        # D S''(u) / T^2
                        out[i0:i1] += d / (dur * dur) * _TWO_PI * np.sin(_TWO_PI * u)
        if order is not None:
            o = np.empty_like(out)
            o[order] = out
            out = o
        return out.reshape(shape)

    def breakpoints(self):
        """Sorted unique start and end times of all steps (s)."""
        a = np.concatenate([self.value_steps[:, 0], self.value_steps[:, 0] + self.value_steps[:, 1],
                            self.rate_steps[:, 0], self.rate_steps[:, 0] + self.rate_steps[:, 1]])
        return np.unique(a)


@dataclasses.dataclass(frozen=True)
class Kinematics:
    """Vehicle kinematics at a set of times (all arrays with leading shape of ``t``).

    Attributes
    ----------
    t : ndarray
        Times, s.
    speed, accel : ndarray
        Ground speed (m/s) and its rate (m/s^2).
    pitch, roll, heading : ndarray
        Vehicle Euler angles, rad.
    pitch_rate, roll_rate, heading_rate : ndarray
        Their time derivatives, rad/s.
    vel_n, acc_n : ndarray, (..., 3)
        ENU velocity over the earth (m/s) and its time derivative in n (m/s^2).
    mat_nv : ndarray, (..., 3, 3)
        C_v^n, vehicle to navigation frame.
    omega_nv_v : ndarray, (..., 3)
        Angular rate of the vehicle frame over n, in v (rad/s).
    vel_v : ndarray, (..., 3)
        Velocity over the earth in the vehicle frame, m/s: ``[slip, s, 0]`` rotated by the
        body's vibration, plus the heave rate (``[0, s, 0]`` without body motion).
    slip, heave, heave_rate : ndarray
        Lateral slip velocity (m/s, + right), suspension heave (m) and its rate (m/s);
        zeros without body motion.
    road_pitch, road_roll : ndarray
        Road grade and cross slope (the road frame's Euler angles), rad; ``pitch`` and
        ``roll`` are those of the body and include its vibration.
    """

    t: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    heading: np.ndarray
    pitch_rate: np.ndarray
    roll_rate: np.ndarray
    heading_rate: np.ndarray
    vel_n: np.ndarray
    acc_n: np.ndarray
    mat_nv: np.ndarray
    omega_nv_v: np.ndarray
    vel_v: np.ndarray | None = None
    slip: np.ndarray | None = None
    heave: np.ndarray | None = None
    heave_rate: np.ndarray | None = None
    road_pitch: np.ndarray | None = None
    road_roll: np.ndarray | None = None


def _euler_rates_to_omega(th, ph, thd, phd, psid):
    """omega_nv^v from Euler angles and rates (module docstring), (..., 3)."""
    cth, sth = np.cos(th), np.sin(th)
    cph, sph = np.cos(ph), np.sin(ph)
    return np.stack([cph * thd + sph * cth * psid,
                     phd - sth * psid,
                     sph * thd - cph * cth * psid], -1)


def _mat_columns(th, ph, psi):
    """The three columns of C = R_z(-psi) R_x(th) R_y(ph) (:func:`euler_to_mat_nb`), each
    (..., 3): the frame's x (right), y (forward) and z (up) axes in n."""
    ct, st = np.cos(th), np.sin(th)
    cf, sf = np.cos(ph), np.sin(ph)
    cp, sp = np.cos(psi), np.sin(psi)
    ex = np.stack([cp * cf + sp * st * sf, -sp * cf + cp * st * sf, -ct * sf], -1)
    ey = np.stack([sp * ct, cp * ct, st], -1)
    ez = np.stack([cp * sf - sp * st * cf, -sp * sf - cp * st * cf, ct * cf], -1)
    return ex, ey, ez


@dataclasses.dataclass(frozen=True)
class BodyMotion:
    """How a real car's body moves on its road: slip, suspension heave, pitch and roll
    vibration.

    The road frame r has the trajectory's heading, grade (``pitch`` channel) and
    cross slope (``roll`` channel); the car's velocity over the ground in r is

        vel_r = [slip, s, heave_rate]

    and its body (the vehicle frame v) has the Euler angles of r plus the vibration
    (pitch + dpitch, roll + droll, same heading).  So the body moves along its own
    forward axis, up to the slip, the heave rate and the vibration angles.

    * Slip: ``slip = -c s^2 psi' + g(s) n(t)``: a sideslip angle of
      ``sideslip_deg_per_g`` per g of lateral acceleration ``s psi'``, outward (a car
      turning right slides to the left of its nose), plus a random lateral velocity
      (road crown, wind, steering corrections) n(t) of rms ``slip_mps``.
    * Heave: ``z = g(s) q_h(t)``, rms ``heave_m``; pitch and roll vibration
      ``g(s) q_p(t)``, ``g(s) q_r(t)``, rms ``pitch_vib_deg`` and ``roll_vib_deg``.
    * ``g(s) = s / ref_speed_mps``: all grow with speed and vanish at stand-still.
    * q_h, q_p, q_r are sums of ``tones`` sinusoids of common random frequencies in
      ``vib_band_hz`` (the suspension's bounce and pitch modes, 1-2.5 Hz for a car) with
      independent random amplitudes (Rayleigh, normalised to the rms) and phases; n(t)
      uses ``slip_tones`` in ``slip_band_hz``.  Frequencies, amplitudes and phases come
      from ``seed``.

    Everything is analytic (values and the derivatives the IMU needs), so the IMU
    increments of :mod:`nav.sim.imu` stay exact.

    Parameters
    ----------
    sideslip_deg_per_g : float
        Sideslip angle per g of lateral acceleration, deg/g (0.5: about 1 cm/s at 20 m/s
        and 0.55 m/s^2).
    slip_mps, heave_m, pitch_vib_deg, roll_vib_deg : float
        rms at ``ref_speed_mps`` of the random lateral velocity (m/s), heave (m), pitch and
        roll vibration (deg).
    ref_speed_mps : float
        Speed at which the rms values hold, m/s.
    vib_band_hz, slip_band_hz : (float, float)
        Frequency bands of the vibration and of the random slip, Hz.
    tones, slip_tones : int
        Sinusoids per process.
    seed : int
        Seed of the frequencies, amplitudes and phases.
    """

    sideslip_deg_per_g: float = 0.5
    slip_mps: float = 0.002
    heave_m: float = 0.003
    pitch_vib_deg: float = 0.1
    roll_vib_deg: float = 0.05
    ref_speed_mps: float = 20.0
    vib_band_hz: tuple = (1.0, 2.5)
    slip_band_hz: tuple = (0.02, 0.3)
    tones: int = 4
    slip_tones: int = 2
    seed: int = 0
    _tones: dict = dataclasses.field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in ("sideslip_deg_per_g", "slip_mps", "heave_m", "pitch_vib_deg",
                     "roll_vib_deg"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"BodyMotion.{name} must be finite and >= 0, got {v!r}")
        if not self.ref_speed_mps > 0:
            raise ValueError(f"BodyMotion.ref_speed_mps must be positive, got "
                             f"{self.ref_speed_mps!r}")
        for name in ("vib_band_hz", "slip_band_hz"):
            lo, hi = (float(x) for x in getattr(self, name))
            if not 0 < lo <= hi:
                raise ValueError(f"BodyMotion.{name} must be 0 < low <= high, got "
                                 f"{getattr(self, name)!r}")
        if self.tones < 1 or self.slip_tones < 1:
            raise ValueError("BodyMotion.tones and slip_tones must be >= 1")
        object.__setattr__(self, "_tones", self._draw())

    def _draw(self):
        rng = np.random.default_rng([int(self.seed), 0xB0D1])

        def amps(n, rms, k):
            a = rng.rayleigh(1.0, (k, n))
            return a * (rms * math.sqrt(2.0) / np.sqrt((a * a).sum(axis=1, keepdims=True)))

        n, m = int(self.tones), int(self.slip_tones)
        w = _TWO_PI * rng.uniform(*self.vib_band_hz, n)
        # rows: heave (m), pitch (rad), roll (rad); one amplitude and phase per tone
        rms = np.array([self.heave_m, math.radians(self.pitch_vib_deg),
                        math.radians(self.roll_vib_deg)])
        a = amps(n, 1.0, 3) * rms[:, None]
        ph = rng.uniform(0.0, _TWO_PI, (3, n))
        ws = _TWO_PI * rng.uniform(*self.slip_band_hz, m)
        a_s = amps(m, self.slip_mps, 1)[0]
        ph_s = rng.uniform(0.0, _TWO_PI, m)
        # a sin(w t + ph) = (a cos ph) sin(w t) + (a sin ph) cos(w t)
        return {"w": w, "c": a * np.cos(ph), "d": a * np.sin(ph), "ws": ws,
                "cs": a_s * np.cos(ph_s), "ds": a_s * np.sin(ph_s)}

    @property
    def is_still(self):
        """True when every term is zero (the body moves exactly along the road)."""
        return (self.sideslip_deg_per_g == 0 and self.slip_mps == 0 and self.heave_m == 0
                and self.pitch_vib_deg == 0 and self.roll_vib_deg == 0)

    def evaluate(self, t, s, sd, sdd, psid, psidd):
        """Body motion at times ``t`` from the speed (s, s', s'') and heading rate (psi',
        psi'') of the trajectory.

        Returns
        -------
        dict of ndarray (shape of t)
            ``slip``, ``slip_rate`` (m/s, m/s^2), ``heave``, ``heave_rate``,
            ``heave_acc`` (m, m/s, m/s^2), ``dpitch``, ``dpitch_rate``, ``droll``,
            ``droll_rate`` (rad, rad/s).
        """
        tn = self._tones
        g = s / self.ref_speed_mps
        gd = sd / self.ref_speed_mps
        gdd = sdd / self.ref_speed_mps
        x, xd, xdd = tone_sums(tn["w"], tn["c"], tn["d"], t)
        q, qd, _ = tone_sums(tn["ws"], tn["cs"][None], tn["ds"][None], t)
        c = math.radians(self.sideslip_deg_per_g) / 9.80665
        slip = -c * s * s * psid + g * q[0]
        slip_rate = -c * (2.0 * s * sd * psid + s * s * psidd) + gd * q[0] + g * qd[0]
        return {"slip": slip, "slip_rate": slip_rate,
                "heave": g * x[0], "heave_rate": gd * x[0] + g * xd[0],
                "heave_acc": gdd * x[0] + 2.0 * gd * xd[0] + g * xdd[0],
                "dpitch": g * x[1], "dpitch_rate": gd * x[1] + g * xd[1],
                "droll": g * x[2], "droll_rate": gd * x[2] + g * xd[2]}


def _hermite(tg, yg, dyg, t):
    """Cubic Hermite interpolation of samples ``yg`` with slopes ``dyg`` on the uniform grid
    ``tg`` at times ``t``."""
    h = tg[1] - tg[0]
    i = np.clip(((t - tg[0]) / h).astype(np.int64), 0, len(tg) - 2)
    s = (t - tg[i]) / h
    s2, s3 = s * s, s * s * s
    h00 = 2 * s3 - 3 * s2 + 1
    h10 = s3 - 2 * s2 + s
    h01 = -2 * s3 + 3 * s2
    h11 = s3 - s2
    return h00 * yg[i] + h10 * h * dyg[i] + h01 * yg[i + 1] + h11 * h * dyg[i + 1]


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """An analytic vehicle trajectory with exact position.

    Build it with :func:`scenario` or :class:`ScenarioBuilder`; the position grid
    is integrated on construction.

    Parameters
    ----------
    speed, heading, pitch, roll : Channel
        Profiles of the vehicle's ground speed (m/s) and Euler angles (rad).
    lat0, lon0 : float
        Start position, rad.
    h0 : float
        Start height above the ellipsoid, m.
    duration_s : float
        End time, s (the trajectory starts at t = 0).
    static_s : float
        Length of the initial stand-still, s.
    name : str
        Scenario name.
    grid_dt : float, optional
        Position grid step, s (default 0.1 with 8 Gauss-Legendre nodes per step; with body
        motion 0.05 s and 4 nodes, the quadrature still exact to 1e-12 m per step for the
        1-2.5 Hz heave, the cubic Hermite interpolation between grid points within 10 um;
        the grid points themselves, where /truth is sampled, are exact).
    body : BodyMotion, optional
        Slip, heave and vibration of a real car's body (None: the body moves exactly
        along the road, the simulator's "ideal" vehicle).
    ldv_dropouts : tuple of (start_s, length_s)
        Scheduled LDV dropouts of the scenario (e.g. bridges, wet patches), s.
    """

    speed: Channel
    heading: Channel
    pitch: Channel
    roll: Channel
    lat0: float
    lon0: float
    h0: float
    duration_s: float
    static_s: float = 0.0
    name: str = "custom"
    grid_dt: float | None = None
    body: BodyMotion | None = None
    ldv_dropouts: tuple = ()
    _grid: dict = dataclasses.field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if not self.duration_s > 0:
            raise ValueError(f"duration_s must be positive, got {self.duration_s!r}")
        if self.body is not None and self.body.is_still:
            object.__setattr__(self, "body", None)
        if self.grid_dt is None:
            object.__setattr__(self, "grid_dt", 0.1 if self.body is None else 0.05)
        drops = tuple((float(a), float(b)) for a, b in
                      np.asarray(self.ldv_dropouts, dtype=float).reshape(-1, 2))
        object.__setattr__(self, "ldv_dropouts", drops)
        if self._grid is None:
            object.__setattr__(self, "_grid", self._integrate_position())

    # --- kinematics ---------------------------------------------------------------------------
    def kinematics(self, t):
        """Speed, attitude, their rates, ENU velocity and acceleration at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        if self.body is not None:
            return self._body_kinematics(t)
        s, sd = self.speed(t)
        psi, psid = self.heading(t)
        th, thd = self.pitch(t)
        ph, phd = self.roll(t)
        cps, sps = np.cos(psi), np.sin(psi)
        cth, sth = np.cos(th), np.sin(th)
        cph, sph = np.cos(ph), np.sin(ph)
        d = np.stack([sps * cth, cps * cth, sth], -1)
        dd = np.stack([cps * cth * psid - sps * sth * thd,
                       -sps * cth * psid - cps * sth * thd,
                       cth * thd], -1)
        vel_n = s[..., None] * d
        acc_n = sd[..., None] * d + s[..., None] * dd
        omega = np.stack([cph * thd + sph * cth * psid,
                          phd - sth * psid,
                          sph * thd - cph * cth * psid], -1)
        z = np.zeros_like(s)
        return Kinematics(t=t, speed=s, accel=sd, pitch=th, roll=ph, heading=np.mod(psi, _TWO_PI),
                          pitch_rate=thd, roll_rate=phd, heading_rate=psid, vel_n=vel_n,
                          acc_n=acc_n, mat_nv=euler_to_mat_nb(th, ph, psi), omega_nv_v=omega,
                          vel_v=np.stack([z, s, z], -1), slip=z, heave=z, heave_rate=z,
                          road_pitch=th, road_roll=ph)

    def _body_parts(self, t, *, full=True):
        s, sd = self.speed(t)
        psi, psid = self.heading(t)
        th, thd = self.pitch(t)
        ph, phd = self.roll(t)
        sdd = self.speed.second(t)
        psidd = self.heading.second(t)
        b = self.body.evaluate(t, s, sd, sdd, psid, psidd)
        ex, ey, ez = _mat_columns(th, ph, psi)  # road frame axes in n
        vel_n = (b["slip"][..., None] * ex + s[..., None] * ey
                 + b["heave_rate"][..., None] * ez)
        if not full:
            return vel_n
        return s, sd, psi, psid, th, thd, ph, phd, b, ex, ey, ez, vel_n

    def _body_kinematics(self, t):
        """Kinematics with body motion (:class:`BodyMotion`: road frame r, body v), by the
        compiled kernel :func:`nav.sim._kernels.body_points`."""
        s, sd = self.speed(t)
        psi, psid = self.heading(t)
        th, thd = self.pitch(t)
        ph, phd = self.roll(t)
        sdd = self.speed.second(t)
        psidd = self.heading.second(t)
        b = self.body
        k = body_points(t, (s, sd, sdd, psi, psid, psidd, th, thd, ph, phd), b._tones,
                        math.radians(b.sideslip_deg_per_g) / 9.80665, b.ref_speed_mps)
        return Kinematics(t=t, speed=s, accel=sd, pitch=k["pitch"], roll=k["roll"],
                          heading=np.mod(psi, _TWO_PI), pitch_rate=k["pitch_rate"],
                          roll_rate=k["roll_rate"], heading_rate=psid, vel_n=k["vel_n"],
                          acc_n=k["acc_n"], mat_nv=k["mat_nv"], omega_nv_v=k["omega"],
                          vel_v=k["vel_v"], slip=k["slip"], heave=k["heave"],
                          heave_rate=k["heave_rate"], road_pitch=th, road_roll=ph)

    def _body_kinematics_reference(self, t):
        """Plain-NumPy twin of :meth:`_body_kinematics` (tests compare them)."""
        s, sd, psi, psid, th, thd, ph, phd, b, ex, ey, ez, vel_n = self._body_parts(t)
        w_r = _euler_rates_to_omega(th, ph, thd, phd, psid)  # omega_nr^r
        v_r = np.stack([b["slip"], s, b["heave_rate"]], -1)
        a_r = np.stack([b["slip_rate"], sd, b["heave_acc"]], -1) + np.cross(w_r, v_r)
        acc_n = a_r[..., :1] * ex + a_r[..., 1:2] * ey + a_r[..., 2:] * ez
        thb = th + b["dpitch"]
        phb = ph + b["droll"]
        mat_nv = euler_to_mat_nb(thb, phb, psi)
        omega = _euler_rates_to_omega(thb, phb, thd + b["dpitch_rate"],
                                      phd + b["droll_rate"], psid)
        vel_v = np.einsum("...ji,...j->...i", mat_nv, vel_n)
        return Kinematics(t=t, speed=s, accel=sd, pitch=thb, roll=phb,
                          heading=np.mod(psi, _TWO_PI), pitch_rate=thd + b["dpitch_rate"],
                          roll_rate=phd + b["droll_rate"], heading_rate=psid, vel_n=vel_n,
                          acc_n=acc_n, mat_nv=mat_nv, omega_nv_v=omega, vel_v=vel_v,
                          slip=b["slip"], heave=b["heave"], heave_rate=b["heave_rate"],
                          road_pitch=th, road_roll=ph)

    def vel_n(self, t):
        """ENU velocity over the earth at ``t`` (s), m/s, shape (..., 3)."""
        t = np.asarray(t, dtype=float)
        if self.body is not None:
            return self._body_kinematics(t).vel_n
        s, _ = self.speed(t)
        psi, _ = self.heading(t)
        th, _ = self.pitch(t)
        return s[..., None] * np.stack([np.sin(psi) * np.cos(th), np.cos(psi) * np.cos(th),
                                        np.sin(th)], -1)

    # --- position -----------------------------------------------------------------------------
    def _integrate_position(self):
        n = max(1, int(math.ceil(self.duration_s / self.grid_dt - 1e-9)))
        tg = np.arange(n + 1) * self.grid_dt
        x, w = _GL8 if self.body is None else _GL4
        half = 0.5 * self.grid_dt
        tn = (tg[:-1, None] + half * (1.0 + x[None, :]))  # (n, 8) nodes
        v_nodes = self.vel_n(tn)
        v_grid = self.vel_n(tg)
        wn = half * w

        def cumulate(rate_nodes, y0):
            return y0 + np.concatenate([[0.0], np.cumsum(rate_nodes @ wn)])

        h_g = cumulate(v_nodes[..., 2], self.h0)
        h_n = _hermite(tg, h_g, v_grid[:, 2], tn)
        lat_g = np.full(n + 1, float(self.lat0))
        latd_g = np.zeros(n + 1)
        for _ in range(4):  # Picard iteration on R_M(lat); converges to rounding in 3
            lat_n = _hermite(tg, lat_g, latd_g, tn)
            r_m, _ = earth.radii(lat_n)
            lat_g = cumulate(v_nodes[..., 1] / (r_m + h_n), self.lat0)
            r_mg, _ = earth.radii(lat_g)
            latd_g = v_grid[:, 1] / (r_mg + h_g)
        lat_n = _hermite(tg, lat_g, latd_g, tn)
        _, r_n = earth.radii(lat_n)
        lon_g = cumulate(v_nodes[..., 0] / ((r_n + h_n) * np.cos(lat_n)), self.lon0)
        _, r_ng = earth.radii(lat_g)
        lond_g = v_grid[:, 0] / ((r_ng + h_g) * np.cos(lat_g))
        return {"t": tg, "lat": lat_g, "lon": lon_g, "h": h_g, "dlat": latd_g, "dlon": lond_g,
                "dh": v_grid[:, 2]}

    def position(self, t):
        """Latitude (rad), longitude (rad) and height (m) at times ``t`` (s), each shaped like t."""
        t = np.asarray(t, dtype=float)
        g = self._grid
        return (_hermite(g["t"], g["lat"], g["dlat"], t), _hermite(g["t"], g["lon"], g["dlon"], t),
                _hermite(g["t"], g["h"], g["dh"], t))

    def lla_deg(self, t):
        """Position at ``t`` as an (..., 3) array of lat deg, lon deg, height m."""
        lat, lon, h = self.position(t)
        return np.stack([np.degrees(lat), np.degrees(lon), h], -1)

    def breakpoints(self):
        """Times (s) where some channel's step starts or ends."""
        return np.unique(np.concatenate([c.breakpoints() for c in
                                         (self.speed, self.heading, self.pitch, self.roll)]))

    def truncated(self, duration_s):
        """The same trajectory ending at ``duration_s`` (s)."""
        if not 0 < duration_s <= self.duration_s:
            raise ValueError(f"duration_s must be in (0, {self.duration_s}], got {duration_s!r}")
        drops = tuple((a, b) for a, b in self.ldv_dropouts if a < duration_s)
        return Trajectory(self.speed, self.heading, self.pitch, self.roll, self.lat0, self.lon0,
                          self.h0, float(duration_s), min(self.static_s, float(duration_s)),
                          self.name, self.grid_dt, self.body, drops)

    def with_body(self, body):
        """The same road and speed driven by a car whose body moves as ``body``
        (:class:`BodyMotion`, or None for none); the position is integrated anew."""
        return Trajectory(self.speed, self.heading, self.pitch, self.roll, self.lat0, self.lon0,
                          self.h0, self.duration_s, self.static_s, self.name, None, body,
                          self.ldv_dropouts)


# ------------------------------------------------------------------------------------------
class ScenarioBuilder:
    """Build a trajectory from segments, one after the other (or overlapping).

    Every action starts at the builder's current time ``t`` (s) and, unless
    ``wait=False``, advances ``t`` to its end.  Durations are rounded up to
    whole multiples of ``quantum_s`` (default 1 s) so that segment boundaries
    fall on IMU sample times of any integer rate.

    Parameters
    ----------
    heading_deg : float
        Initial heading, deg clockwise from north.
    start : (lat_deg, lon_deg, height_m)
        Start position.
    quantum_s : float
        Time quantum of segment boundaries, s.
    roll_per_lateral_accel_deg : float
        Body roll of the vehicle per m/s^2 of lateral acceleration in turns,
        deg / (m/s^2) (positive: the body rolls outward, as on soft springs).
    """

    def __init__(self, *, heading_deg=0.0, start=DEFAULT_START, quantum_s=1.0,
                 roll_per_lateral_accel_deg=0.5):
        self.t = 0.0
        self.quantum_s = float(quantum_s)
        self.start = tuple(float(x) for x in start)
        self.heading0 = math.radians(heading_deg)
        self.k_roll = math.radians(roll_per_lateral_accel_deg)
        self._speed = []
        self._heading = []
        self._pitch = []
        self._roll = []
        self.v = 0.0            # speed at the end of the scheduled speed steps
        self.grade = 0.0        # pitch at the end of the scheduled pitch steps
        self.bank = 0.0
        self.heading = self.heading0
        self.static_s = None

    def _q(self, dur):
        q = self.quantum_s
        return max(q, math.ceil(float(dur) / q - 1e-9) * q)

    def _advance(self, dur, wait):
        if wait:
            self.t += dur

    def stand(self, duration_s):
        """Stand still (or keep the current motion) for ``duration_s`` s."""
        self.t += self._q(duration_s)
        return self

    def cruise(self, duration_s):
        """Keep speed, heading and grade for ``duration_s`` s."""
        return self.stand(duration_s)

    def speed_to(self, v_mps, *, accel_mps2=1.0, duration_s=None, wait=True):
        """Change speed to ``v_mps`` with a raised-cosine acceleration of peak ``accel_mps2``
        (m/s^2), or over ``duration_s`` s if given."""
        if v_mps < 0:
            raise ValueError(f"speed must be >= 0, got {v_mps!r}")
        dv = float(v_mps) - self.v
        if dv == 0.0:
            return self
        if self.static_s is None and self.v == 0.0:
            self.static_s = self.t
        dur = self._q(duration_s if duration_s is not None else 2.0 * abs(dv) / accel_mps2)
        self._speed.append((self.t, dur, dv))
        self.v = float(v_mps)
        self._advance(dur, wait)
        return self

    def turn(self, dheading_deg, *, rate_dps=3.0, entry_s=3.0, speed_mps=None, wait=True):
        """Turn by ``dheading_deg`` (positive: clockwise / right) at about ``rate_dps`` deg/s
        with smooth entry and exit of ``entry_s`` s each; the body rolls by
        ``-k_roll * speed * rate`` (outward) during the turn.  ``speed_mps`` (for the roll)
        defaults to the current speed."""
        d = math.radians(dheading_deg)
        if d == 0.0:
            return self
        te = self._q(entry_s)
        r = math.radians(abs(rate_dps))
        tc = max(0.0, abs(d) / r - te)
        tc = 0.0 if tc == 0.0 else self._q(tc)
        rate = d / (te + tc)
        self._heading.append((self.t, te, rate))
        self._heading.append((self.t + te + tc, te, -rate))
        s = self.v if speed_mps is None else speed_mps
        roll = -self.k_roll * s * rate
        if roll != 0.0:
            self._roll.append((self.t, te, roll))
            self._roll.append((self.t + te + tc, te, -roll))
        self.heading += d
        self._advance(2 * te + tc, wait)
        return self

    def grade_to(self, pitch_deg, *, duration_s=10.0, wait=True):
        """Change the road grade (vehicle pitch) to ``pitch_deg`` over ``duration_s`` s."""
        dp = math.radians(pitch_deg) - self.grade
        if dp == 0.0:
            return self
        dur = self._q(duration_s)
        self._pitch.append((self.t, dur, dp))
        self.grade = math.radians(pitch_deg)
        self._advance(dur, wait)
        return self

    def bank_to(self, roll_deg, *, duration_s=5.0, wait=True):
        """Change the road's cross slope (vehicle roll) to ``roll_deg`` over ``duration_s`` s."""
        dr = math.radians(roll_deg) - self.bank
        if dr == 0.0:
            return self
        dur = self._q(duration_s)
        self._roll.append((self.t, dur, dr))
        self.bank = math.radians(roll_deg)
        self._advance(dur, wait)
        return self

    def build(self, name="custom", *, duration_s=None):
        """The :class:`Trajectory` (ending at ``duration_s``, default the builder's time)."""
        dur = self.t if duration_s is None else float(duration_s)
        lat, lon, h = self.start
        return Trajectory(speed=Channel(0.0, self._speed), heading=Channel(self.heading0,
                          rate_steps=self._heading),
                          pitch=Channel(0.0, self._pitch), roll=Channel(0.0, self._roll),
                          lat0=math.radians(lat), lon0=math.radians(lon), h0=h, duration_s=dur,
                          static_s=float(self.static_s if self.static_s is not None else dur),
                          name=name)


# ------------------------------------------------------------------------------------------
def _short(seed, start):
    b = ScenarioBuilder(heading_deg=30.0, start=start)
    b.stand(60)
    b.speed_to(10.0, accel_mps2=1.5)
    b.grade_to(2.0, duration_s=6, wait=False)
    b.cruise(10)
    b.turn(45.0, rate_dps=6.0, entry_s=2)
    b.speed_to(15.0, accel_mps2=1.0, wait=False)
    b.grade_to(-1.0, duration_s=8, wait=False)
    b.cruise(20)
    b.turn(-60.0, rate_dps=5.0, entry_s=3)
    b.bank_to(1.0, duration_s=4, wait=False)
    b.speed_to(6.0, accel_mps2=1.5)
    b.grade_to(0.0, duration_s=6, wait=False)
    b.turn(90.0, rate_dps=9.0, entry_s=2)
    b.bank_to(0.0, duration_s=4, wait=False)
    b.speed_to(12.0, accel_mps2=1.0)
    b.cruise(8)
    b.speed_to(0.0, accel_mps2=2.0)
    b.stand(10)
    return b.build("short")


def _loop(seed, start):
    static, drive = 60.0, 900.0
    end = static + drive
    b = ScenarioBuilder(heading_deg=0.0, start=start)
    b.stand(static)
    v, radius, entry = 10.0, 300.0, 10.0
    b.speed_to(v, accel_mps2=1.0)
    b.cruise(10)
    rate = math.degrees(v / radius)
    t_a = b.t
    t_turn = end - 30.0 - entry - t_a   # the turn lasts t_turn + entry
    b.turn(rate * t_turn, rate_dps=rate, entry_s=entry, wait=False)
    for p, d in ((1.0, 120), (-1.0, 200), (0.5, 200), (0.0, 200)):  # gentle grades
        b.grade_to(p, duration_s=20)
        b.cruise(d - 20)
    b.t = t_a + t_turn + entry
    b.speed_to(0.0, accel_mps2=1.0)
    b.stand(end - b.t)
    return b.build("loop", duration_s=end)


def _city(seed, start):
    rng = np.random.default_rng([seed, 2])
    b = ScenarioBuilder(heading_deg=90.0, start=start)
    b.stand(120)
    end = 120 + 600
    while b.t < end - 80:
        v = float(rng.uniform(8.0, 15.0))
        b.speed_to(v, accel_mps2=float(rng.uniform(1.0, 2.0)))
        b.grade_to(float(rng.normal(0, 1.5)), duration_s=8, wait=False)
        b.cruise(float(rng.uniform(10, 35)))
        if rng.random() < 0.4:  # red light
            b.speed_to(0.0, accel_mps2=float(rng.uniform(1.5, 2.5)))
            b.stand(float(rng.uniform(8, 25)))
            b.speed_to(5.0, accel_mps2=1.5)
        else:
            b.speed_to(5.0, accel_mps2=1.5)
        b.turn(float(rng.choice([-90.0, 90.0])), rate_dps=12.0, entry_s=2)
    b.speed_to(0.0, accel_mps2=1.5)
    b.grade_to(0.0, duration_s=5, wait=False)
    b.stand(max(end - b.t, 10))
    return b.build("city")


def _paper(seed, start):
    """The seed's experiment (Ying et al. 2017, sec. 3): 300 s stand-still, 4300 s non-stop
    drive, mean about 15 m/s, top 27 m/s, frequent speed changes, one general direction."""
    rng = np.random.default_rng([seed, 1])
    static, drive = 300.0, 4300.0
    end = static + drive
    heading0 = 30.0
    b = ScenarioBuilder(heading_deg=heading0, start=start)
    b.stand(static)
    # speed: plateaus with quick accelerations and decelerations, never stopping
    speeds = []
    top_at = float(rng.uniform(0.3, 0.7))
    while b.t < end - 200:
        if not speeds:
            v = 12.0
        elif (b.t - static) / drive > top_at and 27.0 not in speeds:
            v = 27.0
        else:
            v = float(np.clip(rng.normal(15.5, 5.0), 5.0, 25.0))
        speeds.append(v)
        b.speed_to(v, accel_mps2=float(rng.uniform(0.8, 2.5)))
        b.cruise(max(1.0, min(float(rng.uniform(15, 90)), end - 100 - b.t)))
    b.speed_to(0.0, duration_s=end - 10 - b.t)  # smooth final stop, 10 s before the end
    b.stand(end - b.t)
    speed_steps = list(b._speed)
    speed_ch = Channel(0.0, speed_steps)
    # heading: gentle turns around the general direction, no U-turns
    b.t = static + 20.0
    while b.t < end - 60:
        b.cruise(float(rng.uniform(20, 150)))
        off = math.degrees(b.heading) - heading0
        d = float(rng.uniform(5, 35))
        sign = -np.sign(off) if abs(off) > 15 else float(rng.choice([-1.0, 1.0]))
        s_now = float(speed_ch(b.t + 5.0)[0])
        rate = min(float(rng.uniform(1.0, 4.0)), math.degrees(2.0 / max(s_now, 5.0)))
        dur = d / rate + 6
        if b.t + dur > end - 40:
            break
        b.v = s_now
        b.turn(sign * d, rate_dps=rate, entry_s=3)
    # grades: slow changes, height kept near the start
    b.t = static + 10.0
    h = 0.0
    while b.t < end - 60:
        target = float(np.clip(rng.normal(0.0, 1.0) - h / 25.0, -3.0, 3.0))
        dur = float(rng.uniform(8, 20))
        hold = float(rng.uniform(20, 90))
        if b.t + dur + hold > end - 40:
            break
        g0, t_a = b.grade, b.t
        b.grade_to(target, duration_s=dur)
        b.cruise(hold)
        s_mean = float(np.mean(speed_ch(np.linspace(t_a, b.t, 50))[0]))
        h += s_mean * math.sin(0.5 * (g0 + b.grade)) * (b.t - t_a - hold)
        h += s_mean * math.sin(b.grade) * hold
    b.grade_to(0.0, duration_s=10)
    b.t = end
    b._speed = speed_steps
    return b.build("paper", duration_s=end)


def _knot_steps(times, values):
    """Value steps moving a channel from knot to knot: rows (t_i, t_{i+1} - t_i, dv)."""
    times = np.asarray(times, float)
    values = np.asarray(values, float)
    return [(float(a), float(b - a), float(d)) for a, b, d in
            zip(times[:-1], times[1:], np.diff(values), strict=True) if d != 0.0]


def _paper_knots(seed, start, *, climb):
    """The issue-9 drive of the paper's shape (``paper-climb``, ``paper-flat``).

    300 s stand-still, then 4300 s of driving: speed on knots 120 s apart, uniform in
    6-26.5 m/s (about 69 km); heading within +-25 deg of its (random) start on knots
    300 s apart (few, gentle turns); pitch N(0.4, 1.2) deg (knot deviations of zero mean,
    so the grade averages +0.4 deg: about 480 m of height gain) and roll N(-0.3, 0.6) deg
    on knots 60 s apart; a stop in the last 100 s.  ``climb=False`` keeps everything but
    the grade (flat road, pitch 0).  Three scheduled LDV dropouts of 2.5 s, 1 s and 4 s
    at random times while moving.  Every channel moves knot to knot by the raised-cosine
    step (C2), on whole seconds."""
    rng = np.random.default_rng([seed, 3])
    static, end = 300.0, 4600.0
    last = end - 100.0  # last knot; then stop at end - 10 and stand
    heading0 = float(rng.uniform(0.0, 360.0))
    tv = np.arange(static, last + 1e-9, 120.0)
    v = rng.uniform(6.0, 26.5, len(tv))
    v[0] = 0.0
    speed = _knot_steps(tv, v) + [(float(tv[-1]), end - 10.0 - float(tv[-1]), -float(v[-1]))]
    th = np.arange(static, last + 1e-9, 300.0)
    hv = rng.uniform(-25.0, 25.0, len(th))
    hv[0] = 0.0
    tp = np.arange(static, last + 1e-9, 60.0)
    dev = rng.normal(0.0, 1.2, len(tp))
    pv = np.clip(0.4 + dev - dev.mean(), -4.0, 4.0)
    rv = np.clip(rng.normal(-0.3, 0.6, len(tp)), -2.5, 2.5)
    starts = np.sort(rng.uniform(static + 300.0, last - 300.0, 3))
    starts += np.array([0.0, 30.0, 60.0])  # keep them apart
    drops = tuple(zip(starts.tolist(), (2.5, 1.0, 4.0), strict=True))
    if not climb:
        pv = np.zeros_like(pv)
    lat, lon, h = start
    return Trajectory(speed=Channel(0.0, speed),
                      heading=Channel(math.radians(heading0),
                                      _knot_steps(th, np.radians(heading0 + hv))),
                      pitch=Channel(math.radians(pv[0]), _knot_steps(tp, np.radians(pv))),
                      roll=Channel(math.radians(rv[0]), _knot_steps(tp, np.radians(rv))),
                      lat0=math.radians(lat), lon0=math.radians(lon), h0=h, duration_s=end,
                      static_s=static, name="paper-climb" if climb else "paper-flat",
                      ldv_dropouts=drops)


def _paper_climb(seed, start):
    return _paper_knots(seed, start, climb=True)


def _paper_flat(seed, start):
    return _paper_knots(seed, start, climb=False)


def _hilly(seed, start):
    """The issue-9 hilly loop: 60 s stand-still, 890 s of driving at 10-14 m/s (knots 60 s
    apart) once round a loop of about 10.5 km, the grade +0.4 deg on average with knot
    deviations N(0, 1) deg 60 s apart (about 1.2 deg a minute; about 75 m of climb), roll
    N(0, 0.4) deg; stop at 950 s, 960 s in all."""
    rng = np.random.default_rng([seed, 4])
    static, end = 60.0, 960.0
    tv = np.arange(static, end - 60.0 + 1e-9, 60.0)   # 60 ... 900
    v = rng.uniform(10.0, 14.0, len(tv))
    v[0] = 0.0
    speed = _knot_steps(tv, v) + [(float(tv[-1]), end - 10.0 - float(tv[-1]), -float(v[-1]))]
    heading0 = float(rng.uniform(0.0, 360.0))
    t_in, t_out, entry = static + 20.0, end - 40.0, 20.0
    rate = _TWO_PI / (t_out - t_in) * float(rng.choice([-1.0, 1.0]))
    tp = np.arange(static, end - 60.0 + 1e-9, 60.0)
    dev = rng.normal(0.0, 1.0, len(tp))
    pv = 0.4 + dev - dev.mean()
    rv = rng.normal(0.0, 0.4, len(tp))
    lat, lon, h = start
    return Trajectory(speed=Channel(0.0, speed),
                      heading=Channel(math.radians(heading0),
                                      rate_steps=[(t_in, entry, rate), (t_out, entry, -rate)]),
                      pitch=Channel(math.radians(pv[0]), _knot_steps(tp, np.radians(pv))),
                      roll=Channel(math.radians(rv[0]), _knot_steps(tp, np.radians(rv))),
                      lat0=math.radians(lat), lon0=math.radians(lon), h0=h, duration_s=end,
                      static_s=static, name="hilly")


SCENARIOS = {"paper": _paper, "city": _city, "loop": _loop, "short": _short, "test": _short,
             "paper-climb": _paper_climb, "paper-flat": _paper_flat, "hilly": _hilly}


def scenario(name, *, seed=1, start=DEFAULT_START, duration_s=None):
    """A built-in scenario.

    Parameters
    ----------
    name : str
        ``"paper"``, ``"city"``, ``"loop"``, ``"short"`` (alias ``"test"``),
        ``"paper-climb"``, ``"paper-flat"``, ``"hilly"``.
    seed : int
        Seed of the random choices (all but ``loop`` and ``short``).
    start : (lat_deg, lon_deg, height_m)
        Start position (default near Changsha, 28.2 N 112.9 E, 50 m).
    duration_s : float, optional
        Truncate the scenario at this time (s).

    Returns
    -------
    Trajectory
    """
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}, expected one of {sorted(SCENARIOS)}")
    traj = SCENARIOS[name](int(seed), start)
    if duration_s is not None and duration_s < traj.duration_s:
        traj = traj.truncated(duration_s)
    return traj
