"""Exact IMU increments from an analytic trajectory, and IMU error models.

Exact increments
----------------
The body (IMU) frame b is fixed to the vehicle frame v of the trajectory
(:mod:`nav.sim.trajectory`) by a constant rotation ``mat_bv`` (C_v^b; identity by
default: the IMU axes are the vehicle's).  At any time the ideal sensor
outputs are (Titterton & Weston, "Strapdown Inertial Navigation Technology",
2nd ed., 2004, eq. 3.20 and 3.75 written in the n frame):

    omega_ib^b = C_v^b omega_nv^v + C_n^b (omega_ie^n + omega_en^n)
    f^b        = C_n^b (dv^n/dt + (2 omega_ie^n + omega_en^n) x v^n - g^n)

with omega_nv^v from the analytic Euler angle rates, dv^n/dt analytic,
omega_en^n the transport rate and g^n the WGS-84 normal gravity
(:func:`nav.earth.gravity_n`).  An IMU sample at t_k is the raw body-frame
integral over (t_{k-1}, t_k]:

    dtheta_k = int omega_ib^b dt,   dvel_k = int f^b dt

(no rotation compensation: coning and sculling are the strapdown's job),
computed by Gauss-Legendre quadrature with ``nodes`` points per interval from
the analytic trajectory.  The trajectory is analytic between its segment
boundaries (whole seconds in the built-in scenarios, so on sample times of any
integer rate); an interval that contains a boundary is integrated piece by
piece, so 4 nodes are exact to rounding at any sample rate.

Error model (datasheet units)
-----------------------------
For each sensor triad (gyro: x = dtheta, rate omega; accelerometer: x = dvel,
force f), sample k over the interval dt:

    x_meas = (I + diag(scale) + M) x_true + (b_const + b_gm,k) dt + q sqrt(dt) w_k

* ``b_const``: the constant (turn-on) bias, ``*_bias_*`` per axis (fixed values)
  plus, if ``*_bias_sigma_*`` > 0, a seeded N(0, sigma^2) draw per axis.
* ``b_gm``: bias instability, a first-order Gauss-Markov process with standard
  deviation ``*_instability_*`` and correlation time ``*_corr_s``, exact
  discretisation b_k = phi b_{k-1} + sigma sqrt(1 - phi^2) w, phi = exp(-dt/tau),
  started from its stationary distribution.
* ``q``: angle / velocity random walk, deg/sqrt(h) and m/s/sqrt(h) (white rate
  or force noise of that spectral density; the increment noise is q sqrt(dt)).
* ``scale``: scale-factor errors, ppm per axis (fixed values), plus, if
  ``*_scale_sigma_ppm`` > 0, a seeded N(0, sigma^2) draw per axis.
* ``M``: axis misalignment, six off-diagonal small angles (rad), seeded
  N(0, sigma^2) draws with sigma = ``*_misalign_arcsec``.

Datasheet presets and fixed presets
-----------------------------------
A datasheet states a class (1-sigma values), never the values one unit has: the
*datasheet presets* (``seed-spec``, ``residual``, ``navigation-grade``) give every
constant error as a 1-sigma and draw the realised turn-on biases and scale factors
from the seed, so a filter tuned from the datasheet (``ldv navigate --imu-spec``)
never meets its own numbers.  The older *fixed presets* (``paper``,
``paper-constant``, ``paper-residual``, ``navigation``, ``tactical``, ``mems``) keep
fixed constant biases so that the figures measured on them do not depend on a seed;
their datasheet equals their realisation, so they cannot show whether a filter's
tuning holds.  Random numbers come from ``numpy.random.default_rng(seed)``.  See
:data:`PRESETS` for each preset's values.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import earth
from ..rotations import euler_to_mat_nb

__all__ = ["ImuSpec", "ImuErrors", "PRESETS", "DATASHEET_PRESETS", "imu_preset", "body_rates",
           "exact_increments", "apply_imu_errors", "mount_matrix", "DPH", "MG", "DPSH",
           "MPSPSH", "ARCSEC", "G0"]

#: Unit conversions to SI: deg/h -> rad/s, mg -> m/s^2, deg/sqrt(h) -> rad/sqrt(s),
#: m/s/sqrt(h) -> m/s/sqrt(s), arcsec -> rad.  Standard gravity G0 = 9.80665 m/s^2.
G0 = 9.80665
DPH = math.pi / 180.0 / 3600.0
MG = 1e-3 * G0
DPSH = math.pi / 180.0 / 60.0
MPSPSH = 1.0 / 60.0
ARCSEC = math.pi / 180.0 / 3600.0


# ------------------------------------------------------------------------------------------
def body_rates(traj, t, *, mat_bv=None):
    """Ideal angular rate and specific force of the IMU at times ``t``.

    Parameters
    ----------
    traj : nav.sim.trajectory.Trajectory
    t : array_like
        Times, s.
    mat_bv : array_like, shape (3, 3), optional
        C_v^b, rotation from the vehicle frame to the IMU body frame (identity).

    Returns
    -------
    omega_ib_b : ndarray, (..., 3)
        Angular rate of b over the inertial frame, in b, rad/s.
    f_b : ndarray, (..., 3)
        Specific force in b, m/s^2.
    """
    k = traj.kinematics(t)
    lat, _, h = traj.position(t)
    w_ie = earth.omega_ie_n(lat)
    w_en = earth.omega_en_n(lat, h, k.vel_n)
    g_n = earth.gravity_n(lat, h)
    f_n = k.acc_n + np.cross(2.0 * w_ie + w_en, k.vel_n) - g_n
    mat_vn = np.swapaxes(k.mat_nv, -1, -2)
    omega_v = k.omega_nv_v + np.einsum("...ij,...j->...i", mat_vn, w_ie + w_en)
    f_v = np.einsum("...ij,...j->...i", mat_vn, f_n)
    if mat_bv is not None:
        mat_bv = np.asarray(mat_bv, dtype=float)
        omega_v = omega_v @ mat_bv.T
        f_v = f_v @ mat_bv.T
    return omega_v, f_v


def exact_increments(traj, rate_hz, *, mat_bv=None, duration_s=None, nodes=None, chunk=100_000,
                     progress=False):
    """Exact IMU angle and velocity increments of a trajectory.

    Parameters
    ----------
    traj : nav.sim.trajectory.Trajectory
    rate_hz : float
        IMU sample rate, Hz (100 to 1000 typical; any rate: intervals that
        contain a segment boundary are integrated piece by piece).
    mat_bv : array_like, shape (3, 3), optional
        C_v^b, vehicle to IMU body rotation (identity).
    duration_s : float, optional
        End time (default the trajectory's duration), s.
    nodes : int, optional
        Gauss-Legendre nodes per interval (default 4; 2 for a trajectory with body motion,
        for speed: against 5 nodes, on 900 s of ``paper-climb`` with a real car's body
        motion at 200 Hz, the increments differ by at most 1.3e-12 rad and 4.7e-11 m/s per
        sample and 1.9e-11 rad and 6.3e-10 m/s summed over the drive; 3 nodes are exact
        to rounding).
    chunk : int
        Intervals computed at once (bounds memory).
    progress : bool
        Show a progress bar.

    Returns
    -------
    t : ndarray, (n,)
        End time of each interval, t_k = k / rate_hz, k = 1..n, s.
    dtheta, dvel : ndarray, (n, 3)
        Integrals of omega_ib^b (rad) and f^b (m/s) over (t_{k-1}, t_k].
    """
    from ldvsig.progress import progress_bar

    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be positive, got {rate_hz!r}")
    end = traj.duration_s if duration_s is None else float(duration_s)
    n = int(math.floor(end * rate_hz + 1e-9))
    if nodes is None:
        nodes = 4 if getattr(traj, "body", None) is None else 2
    x, w = np.polynomial.legendre.leggauss(int(nodes))
    t_end = np.arange(1, n + 1) / rate_hz
    dtheta = np.empty((n, 3))
    dvel = np.empty((n, 3))
    starts = range(0, n, chunk)
    for i0 in progress_bar(starts, total=len(starts), desc="IMU increments", enabled=progress):
        i1 = min(i0 + chunk, n)
        hi = t_end[i0:i1]
        lo = t_end[i0 - 1:i1 - 1] if i0 > 0 else np.concatenate([[0.0], t_end[:i1 - 1]])
        half = 0.5 * (hi - lo)  # the intervals as the float time stamps bound them
        tn = (0.5 * (lo + hi))[:, None] + half[:, None] * x[None, :]
        om, f = body_rates(traj, tn, mat_bv=mat_bv)
        wt = half[:, None] * w[None, :]
        dtheta[i0:i1] = np.einsum("knj,kn->kj", om, wt)
        dvel[i0:i1] = np.einsum("knj,kn->kj", f, wt)
    _split_at_breakpoints(traj, rate_hz, t_end, dtheta, dvel, x, w, mat_bv)
    return t_end, dtheta, dvel


def _split_at_breakpoints(traj, rate_hz, t_end, dtheta, dvel, x, w, mat_bv):
    """Redo the intervals that contain a segment boundary of the trajectory strictly inside
    (where the profiles are only C2) as sums of Gauss-Legendre integrals over the smooth
    pieces, so that the increments stay exact for any sample rate."""
    n = len(t_end)
    if n == 0:
        return
    bp = traj.breakpoints()
    pos = bp * rate_hz
    inside = (bp > 0) & (bp < t_end[-1]) & (np.abs(pos - np.round(pos)) > 1e-9 * np.maximum(
        1.0, pos))
    bp, pos = bp[inside], pos[inside]
    if len(bp) == 0:
        return
    k = np.floor(pos).astype(np.int64)  # interval (k/rate, (k+1)/rate] = index k
    owners, a_list, b_list = [], [], []
    for kk in np.unique(k):
        lo = t_end[kk - 1] if kk > 0 else 0.0
        cuts = np.concatenate([[lo], np.sort(bp[k == kk]), [t_end[kk]]])
        owners += [kk] * (len(cuts) - 1)
        a_list.append(cuts[:-1])
        b_list.append(cuts[1:])
    a = np.concatenate(a_list)
    b = np.concatenate(b_list)
    owners = np.asarray(owners)
    half = 0.5 * (b - a)
    tn = (0.5 * (a + b))[:, None] + half[:, None] * x[None, :]
    om, f = body_rates(traj, tn, mat_bv=mat_bv)
    wt = half[:, None] * w[None, :]
    i_om = np.einsum("knj,kn->kj", om, wt)
    i_f = np.einsum("knj,kn->kj", f, wt)
    redo = np.unique(owners)
    dtheta[redo] = 0.0
    dvel[redo] = 0.0
    np.add.at(dtheta, owners, i_om)
    np.add.at(dvel, owners, i_f)


# ------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ImuSpec:
    """IMU error specification in datasheet units (see the module docstring for the model).

    Attributes
    ----------
    name : str
    gyro_bias_dph : tuple of 3 float
        Constant gyro bias per axis (x, y, z body), deg/h.
    gyro_bias_sigma_dph : float
        1-sigma of a seeded random turn-on gyro bias added per axis, deg/h.
    gyro_instability_dph, gyro_corr_s : float
        Gauss-Markov bias instability (1-sigma, deg/h) and correlation time (s).
    gyro_arw_dpsh : float
        Angle random walk, deg/sqrt(h).
    gyro_scale_ppm : tuple of 3 float
        Gyro scale-factor errors, ppm.
    gyro_scale_sigma_ppm : float
        1-sigma of a seeded random scale-factor error added per axis, ppm.
    gyro_misalign_arcsec : float
        1-sigma of the gyro axis misalignment angles, arcsec.
    accel_bias_mg, accel_bias_sigma_mg, accel_instability_mg, accel_corr_s :
        The same for the accelerometers, mg (1 mg = 9.80665e-3 m/s^2) and s.
    accel_vrw_mpspsh : float
        Velocity random walk, m/s/sqrt(h).
    accel_scale_ppm : tuple of 3 float
    accel_scale_sigma_ppm : float
    accel_misalign_arcsec : float
    """

    name: str = "custom"
    gyro_bias_dph: tuple = (0.0, 0.0, 0.0)
    gyro_bias_sigma_dph: float = 0.0
    gyro_instability_dph: float = 0.0
    gyro_corr_s: float = 3600.0
    gyro_arw_dpsh: float = 0.0
    gyro_scale_ppm: tuple = (0.0, 0.0, 0.0)
    gyro_scale_sigma_ppm: float = 0.0
    gyro_misalign_arcsec: float = 0.0
    accel_bias_mg: tuple = (0.0, 0.0, 0.0)
    accel_bias_sigma_mg: float = 0.0
    accel_instability_mg: float = 0.0
    accel_corr_s: float = 3600.0
    accel_vrw_mpspsh: float = 0.0
    accel_scale_ppm: tuple = (0.0, 0.0, 0.0)
    accel_scale_sigma_ppm: float = 0.0
    accel_misalign_arcsec: float = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "name":
                continue
            if isinstance(f.default, tuple):
                v = np.broadcast_to(np.asarray(v, dtype=float), (3,))
                object.__setattr__(self, f.name, tuple(float(x) for x in v))
            else:
                object.__setattr__(self, f.name, float(v))
            if not np.all(np.isfinite(getattr(self, f.name))):
                raise ValueError(f"ImuSpec.{f.name} must be finite, got {v!r}")
        for key in ("gyro_corr_s", "accel_corr_s"):
            if getattr(self, key) <= 0:
                raise ValueError(f"ImuSpec.{key} must be positive, got {getattr(self, key)!r}")

    @property
    def is_ideal(self):
        """True when every error term is zero."""
        return all(np.all(np.asarray(getattr(self, f.name)) == 0)
                   for f in dataclasses.fields(self)
                   if f.name not in ("name", "gyro_corr_s", "accel_corr_s"))

    def as_attrs(self, prefix="imu_"):
        """The spec as a flat dict for HDF5 attributes."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[prefix + f.name] = np.asarray(v) if isinstance(v, tuple) else v
        return out


#: Presets (module docstring: datasheet presets and fixed presets).  In the fixed presets
#: the constant biases are FIXED values (no random draw) with the signs given:
#:
#: ``ideal``          no errors at all.
#: ``paper-constant`` the seed's spec (Ying et al. 2017, sec. 3: gyro bias stability
#:                    0.008 deg/h, accelerometer bias within 0.5 mg) as constant biases only:
#:                    gyro (+0.008, -0.008, +0.008) deg/h, accel (+0.5, -0.5, +0.5) mg.
#: ``paper``          paper-constant plus the seed's random walk 0.001 deg/sqrt(h), a velocity
#:                    random walk 0.002 m/s/sqrt(h) (quartz accelerometers), a small
#:                    Gauss-Markov bias instability (0.002 deg/h and 0.01 mg, 1 h),
#:                    scale factors (5, -5, 5) ppm gyro, (20, -20, 20) ppm accel and
#:                    misalignments of 2 arcsec (seeded draws).
#: ``paper-residual`` the residual biases that the paper's 6 m implies, constant only:
#:                    gyro (+0.001, -0.001, +0.001) deg/h, accel (+0.05, -0.05, +0.05) mg.
#: ``navigation``     a generic navigation-grade IMU: 0.005 deg/h, 0.003 deg/sqrt(h), 0.025 mg,
#:                    0.003 m/s/sqrt(h) (constant biases fixed at those values, signs + - +).
#: ``tactical``       a tactical-grade IMU: 1 deg/h, 0.1 deg/sqrt(h), 1 mg, 0.03 m/s/sqrt(h),
#:                    instability 0.5 deg/h and 0.05 mg over 300 s, 100/300 ppm, 20 arcsec.
#: ``mems``           an automotive MEMS IMU: 10 deg/h, 0.3 deg/sqrt(h), 5 mg, 0.1 m/s/sqrt(h),
#:                    instability 5 deg/h and 0.1 mg over 100 s, 1000/1000 ppm, 200 arcsec.
#:
#: Datasheet presets (1-sigma values; every realised constant error drawn from the seed):
#:
#: ``seed-spec``      the seed's IMU as a datasheet (Ying et al. 2017, sec. 3: gyro bias
#:                    stability 0.008 deg/h, random walk 0.001 deg/sqrt(h), quartz
#:                    accelerometers' bias within 0.5 mg, read as 1-sigma 0.4 mg): turn-on
#:                    biases 1-sigma 0.008 deg/h and 0.4 mg, Gauss-Markov instability 0.002
#:                    deg/h and 0.01 mg (1 h), ARW 0.001 deg/sqrt(h), VRW 0.002 m/s/sqrt(h),
#:                    scale factors 1-sigma 5 ppm (gyro) and 20 ppm (accel), misalignment
#:                    2 arcsec.
#: ``residual``       the residual class of issue 9: turn-on biases 1-sigma 0.001 deg/h and
#:                    0.05 mg, ARW 0.001 deg/sqrt(h), nothing else.
#: ``navigation-grade`` a generic navigation-grade datasheet: 0.005 deg/h and 0.025 mg
#:                    (1-sigma turn-on), 0.003 deg/sqrt(h), 0.003 m/s/sqrt(h), instability
#:                    0.002 deg/h and 0.005 mg (1 h), 10/30 ppm, 5 arcsec.
PRESETS = {
    "ideal": ImuSpec(name="ideal"),
    "paper-constant": ImuSpec(name="paper-constant", gyro_bias_dph=(0.008, -0.008, 0.008),
                              accel_bias_mg=(0.5, -0.5, 0.5)),
    "paper": ImuSpec(name="paper", gyro_bias_dph=(0.008, -0.008, 0.008),
                     gyro_instability_dph=0.002, gyro_corr_s=3600.0, gyro_arw_dpsh=0.001,
                     gyro_scale_ppm=(5.0, -5.0, 5.0), gyro_misalign_arcsec=2.0,
                     accel_bias_mg=(0.5, -0.5, 0.5), accel_instability_mg=0.01,
                     accel_corr_s=3600.0, accel_vrw_mpspsh=0.002,
                     accel_scale_ppm=(20.0, -20.0, 20.0), accel_misalign_arcsec=2.0),
    "paper-residual": ImuSpec(name="paper-residual", gyro_bias_dph=(0.001, -0.001, 0.001),
                              accel_bias_mg=(0.05, -0.05, 0.05)),
    "navigation": ImuSpec(name="navigation", gyro_bias_dph=(0.005, -0.005, 0.005),
                          gyro_arw_dpsh=0.003, accel_bias_mg=(0.025, -0.025, 0.025),
                          accel_vrw_mpspsh=0.003),
    "tactical": ImuSpec(name="tactical", gyro_bias_dph=(1.0, -1.0, 1.0),
                        gyro_instability_dph=0.5, gyro_corr_s=300.0, gyro_arw_dpsh=0.1,
                        gyro_scale_ppm=(100.0, -100.0, 100.0), gyro_misalign_arcsec=20.0,
                        accel_bias_mg=(1.0, -1.0, 1.0), accel_instability_mg=0.05,
                        accel_corr_s=300.0, accel_vrw_mpspsh=0.03,
                        accel_scale_ppm=(300.0, -300.0, 300.0), accel_misalign_arcsec=20.0),
    "mems": ImuSpec(name="mems", gyro_bias_dph=(10.0, -10.0, 10.0), gyro_instability_dph=5.0,
                    gyro_corr_s=100.0, gyro_arw_dpsh=0.3, gyro_scale_ppm=(1000.0, -1000.0, 1000.0),
                    gyro_misalign_arcsec=200.0, accel_bias_mg=(5.0, -5.0, 5.0),
                    accel_instability_mg=0.1, accel_corr_s=100.0, accel_vrw_mpspsh=0.1,
                    accel_scale_ppm=(1000.0, -1000.0, 1000.0), accel_misalign_arcsec=200.0),
    "seed-spec": ImuSpec(name="seed-spec", gyro_bias_sigma_dph=0.008,
                         gyro_instability_dph=0.002, gyro_corr_s=3600.0, gyro_arw_dpsh=0.001,
                         gyro_scale_sigma_ppm=5.0, gyro_misalign_arcsec=2.0,
                         accel_bias_sigma_mg=0.4, accel_instability_mg=0.01,
                         accel_corr_s=3600.0, accel_vrw_mpspsh=0.002,
                         accel_scale_sigma_ppm=20.0, accel_misalign_arcsec=2.0),
    "residual": ImuSpec(name="residual", gyro_bias_sigma_dph=0.001, gyro_arw_dpsh=0.001,
                        accel_bias_sigma_mg=0.05),
    "navigation-grade": ImuSpec(name="navigation-grade", gyro_bias_sigma_dph=0.005,
                                gyro_instability_dph=0.002, gyro_arw_dpsh=0.003,
                                gyro_scale_sigma_ppm=10.0, gyro_misalign_arcsec=5.0,
                                accel_bias_sigma_mg=0.025, accel_instability_mg=0.005,
                                accel_vrw_mpspsh=0.003, accel_scale_sigma_ppm=30.0,
                                accel_misalign_arcsec=5.0),
}

#: Presets whose constant errors are drawn from the seed (datasheet 1-sigma values).
DATASHEET_PRESETS = ("seed-spec", "residual", "navigation-grade")


def imu_preset(name, **overrides):
    """The preset ``name`` of :data:`PRESETS`, with fields replaced by ``overrides``."""
    if name not in PRESETS:
        raise ValueError(f"unknown IMU preset {name!r}, expected one of {sorted(PRESETS)}")
    spec = PRESETS[name]
    if overrides:
        names = {f.name for f in dataclasses.fields(ImuSpec)}
        bad = sorted(set(overrides) - names)
        if bad:
            raise ValueError(f"unknown ImuSpec field(s) {bad}, expected some of {sorted(names)}")
        spec = dataclasses.replace(spec, **overrides)
    return spec


@dataclasses.dataclass(frozen=True)
class ImuErrors:
    """The true error values of one simulated IMU (SI units).

    Attributes
    ----------
    gyro_bias_radps, accel_bias_mps2 : ndarray, (3,)
        Constant biases (fixed plus turn-on draw), rad/s and m/s^2.
    gyro_gm_radps, accel_gm_mps2 : ndarray, (n, 3)
        Gauss-Markov bias instability at each sample (zeros if none).
    gyro_scale, accel_scale : ndarray, (3,)
        Scale-factor errors (dimensionless).
    gyro_misalign, accel_misalign : ndarray, (3, 3)
        Misalignment matrices M (zero diagonal), rad.
    """

    gyro_bias_radps: np.ndarray
    accel_bias_mps2: np.ndarray
    gyro_gm_radps: np.ndarray
    accel_gm_mps2: np.ndarray
    gyro_scale: np.ndarray
    accel_scale: np.ndarray
    gyro_misalign: np.ndarray
    accel_misalign: np.ndarray

    def total_bias(self):
        """Bias at each sample, constant plus Gauss-Markov: (gyro rad/s, accel m/s^2), (n, 3)."""
        return self.gyro_bias_radps + self.gyro_gm_radps, self.accel_bias_mps2 + self.accel_gm_mps2

    def as_attrs(self):
        """Constant parts as a dict for HDF5 attributes (SI units)."""
        return {"gyro_bias_radps": self.gyro_bias_radps, "accel_bias_mps2": self.accel_bias_mps2,
                "gyro_scale": self.gyro_scale, "accel_scale": self.accel_scale,
                "gyro_misalign_rad": self.gyro_misalign, "accel_misalign_rad": self.accel_misalign}


def _gauss_markov(rng, n, dt, sigma, tau):
    """First-order Gauss-Markov samples, (n, 3), stationary start (exact discretisation)."""
    if sigma == 0.0 or n == 0:
        return np.zeros((n, 3))
    # (imported here: scipy.signal costs ~0.9 s, and ``ldv navigate`` imports this module
    # for the default tuning's datasheet only)
    from scipy.signal import lfilter

    phi = math.exp(-dt / tau)
    w = rng.standard_normal((n, 3)) * (sigma * math.sqrt(1.0 - phi * phi))
    w[0] = sigma * rng.standard_normal(3)
    return lfilter([1.0], [1.0, -phi], w, axis=0)


def _misalign(rng, sigma):
    m = np.zeros((3, 3))
    if sigma > 0:
        off = ~np.eye(3, dtype=bool)
        m[off] = sigma * rng.standard_normal(6)
    return m


def apply_imu_errors(dtheta, dvel, rate_hz, spec, *, seed=0):
    """Corrupt exact increments with the errors of ``spec``.

    Parameters
    ----------
    dtheta, dvel : ndarray, (n, 3)
        Exact increments, rad and m/s.
    rate_hz : float
        Sample rate, Hz (each interval is 1 / rate_hz).
    spec : ImuSpec
    seed : int or numpy.random.SeedSequence
        Seed of the random parts (turn-on draws, misalignments, Gauss-Markov, noise).

    Returns
    -------
    dtheta_meas, dvel_meas : ndarray, (n, 3)
    errors : ImuErrors
        The true error values drawn.
    """
    dtheta = np.asarray(dtheta, dtype=float)
    dvel = np.asarray(dvel, dtype=float)
    n = len(dtheta)
    dt = 1.0 / float(rate_hz)
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    r_const, r_mis, r_gm, r_noise = (np.random.default_rng(s) for s in ss.spawn(4))
    bg = np.asarray(spec.gyro_bias_dph) * DPH + spec.gyro_bias_sigma_dph * DPH * \
        r_const.standard_normal(3)
    ba = np.asarray(spec.accel_bias_mg) * MG + spec.accel_bias_sigma_mg * MG * \
        r_const.standard_normal(3)
    mg = _misalign(r_mis, spec.gyro_misalign_arcsec * ARCSEC)
    ma = _misalign(r_mis, spec.accel_misalign_arcsec * ARCSEC)
    sg = np.asarray(spec.gyro_scale_ppm) * 1e-6
    sa = np.asarray(spec.accel_scale_ppm) * 1e-6
    if spec.gyro_scale_sigma_ppm > 0:
        sg = sg + spec.gyro_scale_sigma_ppm * 1e-6 * r_const.standard_normal(3)
    if spec.accel_scale_sigma_ppm > 0:
        sa = sa + spec.accel_scale_sigma_ppm * 1e-6 * r_const.standard_normal(3)
    gm_g = _gauss_markov(r_gm, n, dt, spec.gyro_instability_dph * DPH, spec.gyro_corr_s)
    gm_a = _gauss_markov(r_gm, n, dt, spec.accel_instability_mg * MG, spec.accel_corr_s)
    kg = np.eye(3) + np.diag(sg) + mg
    ka = np.eye(3) + np.diag(sa) + ma
    out_g = dtheta @ kg.T + (bg + gm_g) * dt
    out_a = dvel @ ka.T + (ba + gm_a) * dt
    if spec.gyro_arw_dpsh > 0:
        out_g += spec.gyro_arw_dpsh * DPSH * math.sqrt(dt) * r_noise.standard_normal((n, 3))
    if spec.accel_vrw_mpspsh > 0:
        out_a += spec.accel_vrw_mpspsh * MPSPSH * math.sqrt(dt) * r_noise.standard_normal((n, 3))
    errors = ImuErrors(gyro_bias_radps=bg, accel_bias_mps2=ba, gyro_gm_radps=gm_g,
                       accel_gm_mps2=gm_a, gyro_scale=sg, accel_scale=sa, gyro_misalign=mg,
                       accel_misalign=ma)
    return out_g, out_a, errors


def mount_matrix(yaw_rad, pitch_rad):
    """C_v^b for a vehicle whose forward axis lies along u = [sin(yaw) cos(pitch),
    cos(yaw) cos(pitch), sin(pitch)] in the IMU body frame (the spec's LDV mount formula):
    ``euler_to_mat_nb(pitch, 0, yaw)``, whose column 1 is u."""
    return euler_to_mat_nb(pitch_rad, 0.0, yaw_rad)
