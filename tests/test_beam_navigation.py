"""The beam20 filter on drives of the real-vehicle simulator (nav.sim, vehicle="real").

Lean: one 300 s city drive (slip in turns, heave, vibration, lever arm 1 m, true latency 5 ms
against 0 nominal, coloured LDV noise) shared by most tests; datasheet tuning only.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import chi2

from nav import earth
from nav.navigate import NavOptions, navigate, tuning_from_imu_spec
from nav.sim.drive import simulate_drive
from nav.sim.imu import imu_preset

TUNING = tuning_from_imu_spec(imu_preset("residual"))


def _errors(res, d):
    tr = d.truth
    lat = np.radians(np.interp(res.t, tr["t"], tr["lla"][:, 0]))
    lon = np.radians(np.interp(res.t, tr["t"], tr["lla"][:, 1]))
    r_m, r_n = earth.radii(lat)
    dn = (np.radians(res.lla_deg[:, 0]) - lat) * r_m
    de = (np.radians(res.lla_deg[:, 1]) - lon) * r_n * np.cos(lat)
    return de, dn


def _max_h(res, d, t_min=-np.inf):
    de, dn = _errors(res, d)
    return float(np.hypot(de, dn)[res.t >= t_min].max())


@pytest.fixture(scope="module")
def city():
    return simulate_drive("city", imu="residual", vehicle="real", seed=3, beam_angle_deg=60.0,
                          duration_s=300.0)


@pytest.fixture(scope="module")
def city_nav(city):
    return navigate(city, options=NavOptions(tuning=TUNING))


def test_latency_recovered(city, city_nav):
    r = city_nav.result
    true = city.truth_attrs["ldv_latency_true_s"]
    assert city.ldv_latency_s == 0.0 and true == pytest.approx(0.005)
    est, sig = r.extra["ldv_latency_s"][-1], r.extra["ldv_latency_s_sigma"][-1]
    assert abs(est - true) < 0.5e-3
    assert abs(est - true) < 4 * sig and sig < 0.5e-3
    assert _max_h(r, city) < 0.3


def test_nhc_helps_on_a_slipping_drive(city, city_nav):
    """Without NHC a single beam says nothing about lateral velocity: the error grows."""
    assert np.abs(city.truth["slip_mps"]).max() > 0.005          # the drive slips
    with_nhc = _max_h(city_nav.result, city)
    without = _max_h(navigate(city, options=NavOptions(tuning=TUNING, nhc=False)).result, city)
    assert with_nhc < 0.3
    assert without > 4 * with_nhc


@pytest.mark.parametrize("vertical", ["hold", "damped"])
def test_held_or_damped_vertical_channel_with_ldv_stays_bounded(city, vertical):
    r = navigate(city, options=NavOptions(tuning=TUNING, vertical=vertical)).result
    assert _max_h(r, city) < 0.6
    k = r.ldv_scale_error[-1] - city.truth_attrs["ldv_scale_error"]
    assert abs(k) < 4 * r.ldv_scale_error_sigma[-1]


def test_pure_ins_vertical_channel_on_the_hilly_loop():
    """Error-free sensors, the first 600 s of the hilly loop: the default (vertical velocity of
    motion along the body's forward axis) stays within 0.1 m; the held channel does not."""
    d = simulate_drive("hilly", imu="ideal", vehicle="real", seed=1, duration_s=600.0)
    assert np.ptp(d.truth["lla"][:, 2]) > 30.0
    default = _max_h(navigate(d, options=NavOptions(mode="ins")).result, d)
    held = _max_h(navigate(d, options=NavOptions(mode="ins", vertical="hold")).result, d)
    assert default < 0.05
    assert held > 1.0


def test_nees_with_tuning_unlike_the_realisation():
    """Turn-on biases drawn from the datasheet (never the tuning's values): the run-averaged
    position and heading NEES stay inside their 95 % bounds.

    The simulated /init position is exact, so the filter is told so (1 cm, a surveyed start):
    the LDV and the NHC measure velocity only, so a 1 m start prior would stay in the position
    sigma for the whole drive (0.9-1.0 m of the 0.9-1.1 m at the end) and hide the filter's
    own error growth (position NEES 0.2-0.35 per dof with either fine alignment)."""
    seeds = (11, 12, 13, 14)
    pos, hdg = [], []
    for s in seeds:
        d = simulate_drive("short", imu="residual", vehicle="real", seed=s, beam_angle_deg=60.0)
        r = navigate(d, options=NavOptions(tuning=TUNING, position_sigma_m=0.01)).result
        de, dn = _errors(r, d)
        ps = r.extra["pos_sigma_m"]
        # from 60 s into the motion: the stand-still heading sigma carries the tuning's 1.5x
        # margin on the datasheet turn-on biases (tuning_from_imu_spec), so the first
        # minute of motion is conservative by design (NEES 0.1-0.2 per dof)
        mv = r.t > d.init["static_s"] + 60
        pos.append(((de / ps[:, 0]) ** 2 + (dn / ps[:, 1]) ** 2)[mv])
        tr = d.truth
        hd = np.unwrap(np.radians(tr["att_deg"][:, 2]))
        dpsi = (np.radians(r.att_deg[:, 2]) - np.interp(r.t, tr["t"], hd) + math.pi) \
            % (2 * math.pi) - math.pi
        hdg.append(((dpsi / np.radians(r.extra["att_sigma_deg"][:, 2])) ** 2)[mv])
    n = len(seeds)
    for arrs, dof in ((pos, 2), (hdg, 1)):
        m = min(len(a) for a in arrs)
        avg = np.mean([a[:m] for a in arrs], axis=0)
        lo, hi = chi2.ppf(0.025, n * dof) / n, chi2.ppf(0.975, n * dof) / n
        assert np.mean((avg >= lo) & (avg <= hi)) > 0.8
        assert 0.25 * dof < np.mean(avg) < 2.0 * dof


def test_gnss_modes_and_outlier_gating(city):
    """ins+gnss bounds a seed-spec IMU's drift; a 300 m outlier fix is gated out."""
    d = simulate_drive("city", imu="seed-spec", vehicle="real", seed=4, beam_angle_deg=60.0,
                       duration_s=300.0, gnss_sigma_m=2.0)
    lla = d.gnss_lla.copy()
    i = np.searchsorted(d.gnss_t, 250.0)
    lla[i, 0] += 300.0 / 6.37e6 * 180 / math.pi
    d = dataclasses.replace(d, gnss_lla=lla)
    ins = _max_h(navigate(d, options=NavOptions(mode="ins", tuning=TUNING)).result, d)
    run = navigate(d, options=NavOptions(mode="ins+gnss",
                                         tuning=tuning_from_imu_spec(imu_preset("seed-spec"))))
    g = run.stats["gates"]["gnss"]
    assert g["rejected"] >= 1 and g["accepted"] > 200
    t_move = d.init["static_s"]
    e = _max_h(run.result, d, t_move)
    assert e < 3.0 and ins > 3 * e
    both = navigate(d, options=NavOptions(mode="ins+ldv+gnss",
                                          tuning=tuning_from_imu_spec(imu_preset("seed-spec"))))
    # with the LDV as well: better than GNSS alone while driving
    assert _max_h(both.result, d, t_move) < min(1.0, 0.7 * e)


def test_janus_scale_consistent_with_coloured_ldv_noise():
    """A Janus pair on a real vehicle whose LDV has coloured (Gauss-Markov, 0.05 %, 2 s) noise
    besides the white: told that noise's low-frequency density ``2 sigma^2 tau`` (what
    ``ldv allan`` reads beyond tau), the scale error ends within 150 ppm of the truth and
    within 2.5 sigma on every seed.  Without it (white frame noise only) the filter is
    over-confident: on these seeds it ends 4.5-7.6 sigma off (sigma 20-27 ppm)."""
    gm, tau = 5e-4, 2.0
    for seed in (3, 4, 6, 7):
        d = simulate_drive("city", imu="residual", vehicle="real", janus=True, seed=seed,
                           beam_angle_deg=60.0, duration_s=300.0, ldv_gm_noise=gm,
                           ldv_gm_tau_s=tau, ldv_scale_error=1e-3, ldv_mount_pitch_deg=0.1)
        r = navigate(d, options=NavOptions(tuning=TUNING,
                                           ldv_model_psd_rel=2 * gm**2 * tau)).result
        k = r.ldv_scale_error[-1] - d.truth_attrs["ldv_scale_error"]
        sig = r.ldv_scale_error_sigma[-1]
        assert abs(k) < 150e-6, seed
        assert abs(k) < 2.5 * sig, seed
        assert sig < 100e-6, seed
