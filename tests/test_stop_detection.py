"""Stops after motion are found even when the LDV track's band starts at 0.5 m/s."""

import h5py
import numpy as np
import pytest

from ldvsig.track import Track
from nav.drive import load_drive
from nav.navigate import STOP_SPEED_MPS, NavOptions, _stop_speed_mps, navigate
from nav.sim.drive import write_simulated_drive


def _track(**attrs):
    return Track(t=[0.0], velocity_mps=[1.0], valid=[True], attrs=attrs)


def test_stop_speed_follows_the_tracks_lower_speed_limit():
    assert _stop_speed_mps(_track()) == STOP_SPEED_MPS
    assert _stop_speed_mps(_track(min_speed_mps=0.3)) == STOP_SPEED_MPS
    assert _stop_speed_mps(_track(min_speed_mps=0.5)) == pytest.approx(0.75)
    assert _stop_speed_mps(_track(min_speed_mps="junk")) == STOP_SPEED_MPS


def _later_zupts(path, *, band_attr):
    with h5py.File(path, "r+") as f:
        g = f["ldv"]
        if band_attr:
            g.attrs["min_speed_mps"] = 0.5
        elif "min_speed_mps" in g.attrs:
            del g.attrs["min_speed_mps"]
    drive = load_drive(path)
    run = navigate(drive, options=NavOptions(mode="ins+ldv"))
    kind = np.asarray(run.result.extra["update_kind"])
    return int(np.sum((kind == 1) & (run.result.t > drive.init["static_s"] + 5.0)))


def test_city_stops_get_zupts_with_a_half_metre_per_second_band(tmp_path):
    path = tmp_path / "city.h5"
    write_simulated_drive(path, scenario="city", seed=3, duration_s=400.0)
    # What `ldv process` with its default band (0.5 m/s and up) gives: no valid frame
    # below 0.5 m/s, the band edge recorded in the track's attributes.
    with h5py.File(path, "r+") as f:
        g = f["ldv"]
        g["valid"][...] = g["valid"][()] & (np.abs(g["velocity_mps"][()]) > 0.5)
    # without the attribute the last valid speed before a stop (> 0.5 m/s) hides the stops
    assert _later_zupts(path, band_attr=False) == 0
    assert _later_zupts(path, band_attr=True) >= 20
