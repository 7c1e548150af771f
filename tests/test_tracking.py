"""Frequency tracker: prediction, gating, band re-estimation, loss and re-acquisition."""

import numpy as np
import pytest

from ldvsig.tracking import (
    SOURCE_FULL_BAND,
    SOURCE_NONE,
    SOURCE_PREDICTED_BAND,
    FrameCandidates,
    FrequencyTracker,
    quality_ok,
)

RATE = 50.0


def _cands(f, *, sigma=20.0, det=50.0, snr=12.0, rel_width=0.005, ok=True, t0=0.0):
    f = np.asarray(f, dtype=float)
    n = len(f)
    t = t0 + (np.arange(n) + 0.5) / RATE
    return FrameCandidates(t=t, f_hz=f, sigma_f_hz=np.full(n, sigma),
                           width_hz=rel_width * np.abs(f), snr_db=np.full(n, snr),
                           detection=np.broadcast_to(np.asarray(det, float), (n,)).copy(),
                           ok=np.broadcast_to(np.asarray(ok, bool), (n,)).copy())


def test_quality_tests_each_reject():
    f = np.full(5, 1e6)
    w = np.array([5e3, 5e3, 5e3, 5e4, 5e3])
    snr = np.array([10.0, -1.0, 10.0, 10.0, 10.0])
    det = np.array([30.0, 30.0, 3.0, 30.0, 30.0])
    ok = np.array([True, True, True, True, False])
    got = quality_ok(f, w, snr, det, ok, min_snr_db=0.0, min_detection=8.0, max_rel_width=0.03)
    assert got.tolist() == [True, False, False, False, False]
    # band limits, NaN candidates
    assert not quality_ok(2e6, 5e3, 10, 30, True, min_snr_db=0, min_detection=8,
                          max_rel_width=0.03, band_hz=(1e5, 1.5e6))
    assert not quality_ok(np.nan, 5e3, 10, 30, True, min_snr_db=0, min_detection=8,
                          max_rel_width=0.03)


def test_constant_acceleration_is_tracked_without_gating_losses():
    # 1 g at 25 m/s on a 1550 nm / 80 deg LDV: f = 5.6 MHz rising 22 kHz per frame
    rng = np.random.default_rng(1)
    t = (np.arange(200) + 0.5) / RATE
    f = 5.6e6 + 1.1e6 * t + 0.5 * 2e5 * t ** 2 + rng.normal(0, 500, t.size)
    # tight gate: the predictor must do the work (Doppler rate at 1 g: 2.2 MHz/s)
    tr = FrequencyTracker(max_jump_rel=0.002, max_rate_hz_per_s=2.5e6)
    dec = tr.update(_cands(f, sigma=500.0))
    assert dec.valid.all()
    assert (dec.source == SOURCE_FULL_BAND).all()
    np.testing.assert_array_equal(dec.f_hz, f)


def test_outlier_rejected_then_found_in_predicted_band():
    f = np.full(40, 1.0e6)
    f_cand = f.copy()
    f_cand[20] = 1.3e6  # a spurious stronger peak in frame 20
    calls = []

    def reestimate(k, lo, hi):
        calls.append((k, lo, hi))
        return (1.0e6 + 3.0, 20.0, 5e3, 11.0, 40.0, True)

    tr = FrequencyTracker()
    dec = tr.update(_cands(f_cand), reestimate=reestimate)
    assert dec.valid.all()
    assert dec.source[20] == SOURCE_PREDICTED_BAND
    assert dec.f_hz[20] == pytest.approx(1.0e6 + 3.0)
    assert [c[0] for c in calls] == [20]
    k, lo, hi = calls[0]
    assert lo < 1.0e6 < hi and hi - lo < 0.2e6
    # without re-estimation the outlier is invalid, never replaced by a guess
    dec2 = FrequencyTracker().update(_cands(f_cand))
    assert not dec2.valid[20] and dec2.source[20] == SOURCE_NONE
    assert dec2.valid.sum() == 39


def test_reacquires_after_loss_but_not_before():
    # the line jumps by 10 % (beyond the gate) after a dropout of n frames
    for n_drop, expect_reacquired in ((2, False), (6, True)):
        f = np.r_[np.full(20, 1.0e6), np.full(n_drop, 1.0e6), np.full(20, 1.1e6)]
        det = np.r_[np.full(20, 50.0), np.zeros(n_drop), np.full(20, 50.0)]
        tr = FrequencyTracker(reacquire_after=5, max_gap_s=1.0)
        dec = tr.update(_cands(f, det=det))
        assert not dec.valid[20:20 + n_drop].any()  # dropout frames never valid
        after = dec.valid[20 + n_drop:]
        if expect_reacquired:
            assert after.all()
        else:
            # still gated for the rest of the 5-frame patience, then re-acquired
            assert not after[: 5 - n_drop].any() and after[5 - n_drop:].all()


def test_state_carries_across_chunks_and_gap_resets():
    f = np.full(30, 2.0e6)
    tr = FrequencyTracker(max_gap_s=0.1)
    d1 = tr.update(_cands(f[:10]))
    assert tr.locked and d1.valid.all()
    d2 = tr.update(_cands(f[10:] * 1.2, t0=10 / RATE))  # a jump right after: gated
    assert not d2.valid[:4].any()
    # a gap of 1 s (next capture): predictor reset, the new frequency is acquired at once
    tr2 = FrequencyTracker(max_gap_s=0.1)
    tr2.update(_cands(f[:10]))
    d3 = tr2.update(_cands(f[:10] * 1.2, t0=1.2))
    assert d3.valid.all()


def test_bad_option():
    with pytest.raises(ValueError, match="reacquire_after"):
        FrequencyTracker(reacquire_after=0)


@pytest.mark.parametrize("deg", [0, 1, 2])
def test_predictor_fit_equals_pseudo_inverse(deg):
    """The predictor's plain-float Cholesky fit = NumPy's pinv of the normal equations."""
    from ldvsig.tracking import _wls_poly, _wls_poly_pinv

    rng = np.random.default_rng(deg)
    for _ in range(50):
        n = int(rng.integers(deg + 1, 9))
        t = np.sort(rng.uniform(0, 0.16, n))
        f = 5e6 + 2e5 * t - 3e5 * t ** 2 + rng.normal(0, 50, n)
        s = rng.uniform(5, 200, n)
        pts = list(zip(t.tolist(), f.tolist(), s.tolist(), strict=True))
        t_now = float(t[-1] + 0.02)
        got = _wls_poly(pts, t_now, deg)
        want = _wls_poly_pinv(pts, t_now, deg)
        assert got[0] == pytest.approx(want[0], rel=1e-10)
        assert got[1] == pytest.approx(want[1], rel=1e-6)
        assert got[2] == pytest.approx(want[2], rel=1e-6, abs=1e-9 * n)
    # a quadratic through three exact points: predicted exactly, no residual
    pts = [(0.0, 1.0, 1.0), (0.02, 2.0, 1.0), (0.04, 5.0, 1.0)]
    fp, var, rss = _wls_poly(pts, 0.06, 2)
    assert fp == pytest.approx(1.0 + (0.06 / 0.02) ** 2 * 1.0, rel=1e-9)  # f = 1 + (t/0.02)^2
    assert rss == pytest.approx(0.0, abs=1e-18)
    assert var > 0
    # repeated times: singular for a line, left to the pseudo-inverse
    assert _wls_poly([(0.0, 1.0, 1.0), (0.0, 1.0, 1.0)], 0.02, 1) is None
