"""In-motion alignment: honest heading uncertainty on the 2-minute ``short`` drive.

The drive stands still for 60 s, then drives 2 minutes; aligned on the move the reported
heading 1-sigma must cover the true heading error (before the fix: a 5 deg error at
25 sigma from coasting through the stand-still, and 0.3-0.7 deg at 3-5 sigma from the
linearisation of 5 deg wide hypotheses).
"""

import math
import types

import numpy as np

from nav.navigate import NavOptions, _widen_to_mixture, navigate
from nav.rotations import euler_to_quat_nb
from nav.sim.drive import simulate_drive


def _heading_errors_deg(drive, result):
    t_ref = drive.truth["t"]
    psi_ref = np.degrees(np.unwrap(np.radians(drive.truth["att_deg"][:, 2])))
    err = result.att_deg[:, 2] - np.interp(result.t, t_ref, psi_ref)
    return (err + 180.0) % 360.0 - 180.0


def test_in_motion_heading_error_within_reported_sigma_on_short_drive():
    d = simulate_drive("short", imu="paper", seed=1)
    run = navigate(d, options=NavOptions(mode="ins+ldv", in_motion=True))
    a = run.alignment
    assert a["alignment"] == "in-motion"
    # the bank starts when the vehicle moves, not at the start of the stand-still
    moving = d.truth["t"][d.truth["speed_mps"] > 0.1]
    assert a["in_motion_start_t"] > moving[0] - 2.0
    r = run.result
    err = _heading_errors_deg(d, r)
    sig = r.extra["att_sigma_deg"][:, 2]
    after = r.t >= a["alignment_t"]
    z = np.abs(err[after]) / sig[after]
    assert z.max() < 3.0
    assert abs(err[after][0]) < 0.25
    assert a["alignment_heading_sigma_deg"] >= sig[after][0] - 1e-9


def _stub_filter(psi_deg, sigma_deg):
    layout = types.SimpleNamespace(index=lambda label: {"phi_U": 2}.get(label))
    p = np.diag([1e-6, 1e-6, math.radians(sigma_deg) ** 2, 1e-4])
    p[2, 3] = p[3, 2] = 0.5 * math.sqrt(p[2, 2] * p[3, 3])
    nav = types.SimpleNamespace(quat_nb=euler_to_quat_nb(0.0, 0.0, math.radians(psi_deg)))
    return types.SimpleNamespace(layout=layout, p=p, nav=nav)


def test_widen_to_mixture_is_moment_matched_and_keeps_correlation():
    best, other = _stub_filter(359.5, 0.1), _stub_filter(0.5, 0.1)   # 1 deg apart across 0
    ll = [0.0, math.log(0.25)]                                         # weights 0.8, 0.2
    _widen_to_mixture(best, [best, other], ll)
    var = 0.8 * math.radians(0.1) ** 2 + 0.2 * (math.radians(0.1) ** 2 + math.radians(1.0) ** 2)
    assert math.isclose(best.p[2, 2], var, rel_tol=1e-9)
    assert math.isclose(best.p[2, 3] / math.sqrt(best.p[2, 2] * best.p[3, 3]), 0.5, rel_tol=1e-9)
    assert best.p[3, 3] == 1e-4
    # a single survivor (or a narrower mixture) leaves the covariance alone
    lone = _stub_filter(10.0, 0.2)
    p0 = lone.p.copy()
    _widen_to_mixture(lone, [lone], [5.0])
    np.testing.assert_array_equal(lone.p, p0)
