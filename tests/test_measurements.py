"""Measurement objects of the beam20 filter: Jacobians against finite differences, readings."""

import dataclasses
import math

import numpy as np
import pytest
from fakes import FakeFilter

from nav import rotations as rot
from nav.error_model import BEAM20
from nav.measurements import EpochContext, LdvBeam, Nhc, beam_reading

_Z3 = (0.0, 0.0, 0.0)


def _ctx(filt, *, dv=_Z3, phi=_Z3, eps=_Z3):
    """A 1 s epoch of a turning, accelerating, climbing vehicle; the 'computed' history is the
    true one perturbed by the errors (computed minus true) dv, phi, eps."""
    dv, eps = np.asarray(dv, float), np.asarray(eps, float)
    th = np.linspace(10.0, 11.0, 201)
    tt = th - 10.0
    heading = 0.3 + 0.05 * tt
    pitch = 0.02 + 0.01 * np.sin(3 * tt)
    roll = -0.01 + 0.02 * tt
    c = rot.euler_to_mat_nb(pitch, roll, heading)
    s = 15.0 + 1.5 * tt
    v_b = np.stack([0.05 * np.sin(2 * tt), s, 0.03 * np.cos(7 * tt)], -1)
    v_n = np.einsum("kij,kj->ki", c, v_b)
    om = np.stack([0.03 * np.cos(3 * tt), 0.02 + 0 * tt, -0.05 + 0 * tt], -1)
    # computed: C~ = (I - [phi x]) C exactly as the rotation R(-phi) C
    r_m = rot.rotvec_to_mat(-np.asarray(phi, float))
    c_t = r_m @ c
    q = rot.mat_to_quat(c_t)
    return EpochContext(10.0, 11.0, th, v_n + dv, q, om + eps, filt, 9.79)


def _beam(lever):
    t = np.arange(10.0, 11.2, 0.02) + 0.01
    return LdvBeam(t, np.zeros(len(t)), np.full(len(t), 0.01), beam_angle_deg=60.0,
                   lever_arm_m=lever)


@pytest.mark.parametrize("beam_dir", ["forward", "aft"])
def test_beam_jacobian_matches_finite_differences(beam_dir):
    lever = np.array([0.4, 1.2, -0.6])
    b = _beam(lever)
    b.beam = beam_dir
    f0 = FakeFilter()
    lay = BEAM20
    ja, jb = b.frames_in(_ctx(f0))
    _, _, pred0, _, h = b.predict(_ctx(f0), ja, jb)
    checks = {"dv_E": ("dv", 0, 1e-3), "dv_U": ("dv", 2, 1e-3), "phi_E": ("phi", 0, 1e-5),
              "phi_U": ("phi", 2, 1e-5), "eps_x": ("eps", 0, 1e-4), "eps_z": ("eps", 2, 1e-4)}
    for lab, (what, i, step) in checks.items():
        d = np.zeros(3)
        d[i] = step
        # computed (ctx with error d) minus true (ctx without): z(x~) - z(x) = H d
        _, _, pred_c, _, _ = b.predict(_ctx(f0, **{what: d}), ja, jb)
        np.testing.assert_allclose((pred_c - pred0) / step, h[:, lay.index(lab)],
                                   rtol=2e-3, atol=2e-3 * np.abs(h[:, lay.index(lab)]).max()
                                   + 1e-9, err_msg=lab)
    # (latency: a central difference over 5 ms, since the body rate of the lever-arm term is
    # piecewise constant per IMU sample)
    for lab, attr, step in (("ldv_dK", "ldv_scale", 1e-5), ("ldv_dyaw", "ldv_yaw", 1e-5),
                            ("ldv_dpitch", "ldv_pitch", 1e-6), ("ldv_dtau", "ldv_latency", 5e-3)):
        fp = dataclasses.replace(f0, **{attr: getattr(f0, attr) + step})
        fm = dataclasses.replace(f0, **{attr: getattr(f0, attr) - step})
        _, _, pred_p, _, _ = b.predict(_ctx(fp), ja, jb)
        _, _, pred_m, _, _ = b.predict(_ctx(fm), ja, jb)
        col = h[:, lay.index(lab)]
        np.testing.assert_allclose((pred_p - pred_m) / (2 * step), col, rtol=5e-3,
                                   atol=1e-2 * np.abs(col).max() + 1e-9, err_msg=lab)
    # the pitch column is large at 60 deg: about tan(60 deg) times the speed
    assert np.abs(h[:, lay.index("ldv_dpitch")]).mean() == pytest.approx(
        math.tan(math.radians(60)) * 15.75, rel=0.05)


@dataclasses.dataclass
class _Rows:
    z: np.ndarray
    h: np.ndarray
    a: np.ndarray
    t: float
    v: np.ndarray


def test_nhc_jacobian_matches_finite_differences():
    n = Nhc()
    f0 = FakeFilter()
    lay = BEAM20
    m0 = _Rows(*n.window_rows(_ctx(f0)))
    for lab, what, i, step in (("dv_N", "dv", 1, 1e-3), ("phi_N", "phi", 1, 1e-5),
                               ("phi_U", "phi", 2, 1e-5)):
        d = np.zeros(3)
        d[i] = step
        m1 = _Rows(*n.window_rows(_ctx(f0, **{what: d})))
        np.testing.assert_allclose((m1.z - m0.z) / step, m0.h[:, lay.index(lab)], rtol=1e-2,
                                   atol=1e-3, err_msg=lab)
    for lab, attr, step in (("ldv_dyaw", "ldv_yaw", 1e-5), ("veh_dpitch", "veh_pitch", 1e-5)):
        f1 = dataclasses.replace(f0, **{attr: getattr(f0, attr) - step})
        m1 = _Rows(*n.window_rows(_ctx(f1)))
        np.testing.assert_allclose((m0.z - m1.z) / step, m0.h[:, lay.index(lab)], rtol=1e-3,
                                   atol=1e-4, err_msg=lab)


def test_beam_reading_special_cases():
    """The spec's special cases: motion along u reads (1+k) s; motion along body y with mount
    yaw y and pitch p reads (1+k) s cos(y) cos(theta - p) / cos(theta)."""
    y, p, th, k, s = 0.01, 0.003, math.radians(60.0), 2e-3, 20.0
    u = np.array([math.sin(y) * math.cos(p), math.cos(y) * math.cos(p), math.sin(p)])
    r = beam_reading(s * u[None], np.zeros((1, 3)), lever_arm_m=np.zeros(3), scale_error=k,
                     yaw=y, pitch=p, beam_angle_rad=th)
    assert r[0] == pytest.approx((1 + k) * s, rel=1e-12)
    r = beam_reading(np.array([[0.0, s, 0.0]]), np.zeros((1, 3)), lever_arm_m=np.zeros(3),
                     scale_error=k, yaw=y, pitch=p, beam_angle_rad=th)
    assert r[0] == pytest.approx((1 + k) * s * math.cos(y) * math.cos(th - p) / math.cos(th),
                                 rel=1e-12)
    # heave enters with gain tan(theta) on the forward beam and cancels in the Janus mean
    v = np.array([[0.0, s, 0.1]])
    fw = beam_reading(v, np.zeros((1, 3)), lever_arm_m=np.zeros(3), scale_error=0.0, yaw=0.0,
                      pitch=0.0, beam_angle_rad=th)
    af = beam_reading(v, np.zeros((1, 3)), lever_arm_m=np.zeros(3), scale_error=0.0, yaw=0.0,
                      pitch=0.0, beam_angle_rad=th, beam="aft")
    assert fw[0] == pytest.approx(s - math.tan(th) * 0.1)
    assert 0.5 * (fw[0] + af[0]) == pytest.approx(s)


def test_beam_noise_of_the_epoch_mean_with_speed_proportional_coloured_noise():
    """R of the epoch mean: the frames' white variance / m^2 plus the unmodelled densities
    over the window, the relative one times the mean square reading."""
    t = np.arange(10.0, 11.2, 0.02) + 0.01
    s = 12.0 + 0.5 * np.sin(t)
    sig = np.full(len(t), 0.015)
    b0 = LdvBeam(t, s, sig, beam_angle_deg=60.0, model_psd=1e-6)
    b1 = LdvBeam(t, s, sig, beam_angle_deg=60.0, model_psd=1e-6, model_psd_rel=1.6e-7)
    ctx = _ctx(FakeFilter())
    ja, jb = b0.frames_in(ctx)
    m = jb - ja
    r0, r1 = b0.measure(ctx).r[0, 0], b1.measure(ctx).r[0, 0]
    window = m * 0.02                         # frames cover the epoch end to end
    assert r0 == pytest.approx(m * 0.015**2 / m**2 + 1e-6 / window, rel=1e-9)
    assert r1 - r0 == pytest.approx(1.6e-7 * np.mean(s[ja:jb] ** 2) / window, rel=1e-9)
