"""Drive files: round trip, validation of every bad input, gap repair."""

import h5py
import numpy as np
import pytest

from ldvsig.errors import InputError
from ldvsig.track import Track
from nav.drive import Drive, load_drive, write_drive

RATE = 100.0
G = 9.79


def _drive(n=2000, **kw):
    t = np.arange(1, n + 1) / RATE
    dth = np.tile([1e-7, 2e-7, 3e-7], (n, 1))
    dv = np.tile([0.0, 0.0, G / RATE], (n, 1))
    m = int(n / RATE * 50)
    track = Track(t=(np.arange(m) + 0.5) / 50, velocity_mps=np.linspace(0, 10, m),
                  valid=np.linspace(0, 10, m) > 0.3, rate_hz=50.0, wavelength_m=1.55e-6,
                  beam_angle_deg=80.0)
    base = dict(imu_t=t, dtheta=dth, dvel=dv,
                init=dict(lat_deg=28.2, lon_deg=112.9, height_m=50.0, static_s=120.0),
                ldv_track=track, ldv_nominal=dict(wavelength_m=1.55e-6, beam_angle_deg=80.0,
                                                  mount_pitch_deg=0.1, mount_yaw_deg=-0.2),
                gnss_t=np.arange(1.0, 20.0), gnss_lla=np.tile([28.2, 112.9, 50.0], (19, 1)),
                gnss_sigma_m=np.full(19, 5.0),
                truth={"t": np.arange(0, 20, 0.1), "lla": np.zeros((200, 3)),
                       "vel_enu": np.zeros((200, 3)), "att_deg": np.zeros((200, 3))},
                truth_attrs={"ldv_scale_error": 0.002}, attrs={"scenario": "unit"})
    base.update(kw)
    return Drive(**base)


@pytest.fixture
def good(tmp_path):
    p = tmp_path / "drive.h5"
    write_drive(p, _drive())
    return p


def _edit(path, fn):
    with h5py.File(path, "r+") as f:
        fn(f)
    return path


def _replace(f, name, data):
    del f[name]
    f[name] = data


def test_round_trip(good):
    d = load_drive(good, parts="all", min_static_s=60)
    ref = _drive()
    np.testing.assert_array_equal(d.imu_t, ref.imu_t)
    np.testing.assert_array_equal(d.dtheta, ref.dtheta)
    np.testing.assert_array_equal(d.dvel, ref.dvel)
    assert d.init == ref.init
    assert d.ldv_nominal == ref.ldv_nominal
    np.testing.assert_array_equal(d.ldv_track.velocity_mps, ref.ldv_track.velocity_mps)
    np.testing.assert_array_equal(d.ldv_track.valid, ref.ldv_track.valid)
    np.testing.assert_array_equal(d.gnss_lla, ref.gnss_lla)
    assert d.truth_attrs["ldv_scale_error"] == 0.002
    assert set(d.truth) == {"t", "lla", "vel_enu", "att_deg"}
    assert d.attrs["scenario"] == "unit"
    assert d.repairs == ()
    assert d.imu_rate_hz == pytest.approx(RATE)
    assert d.static_s == 120.0
    assert d.path == str(good)
    # the default parts leave out the references
    d2 = load_drive(good)
    assert d2.gnss_t is None and d2.truth is None


def test_extra_hook_and_atomic_failure(tmp_path):
    p = tmp_path / "x.h5"
    write_drive(p, _drive(), extra=lambda f: f.create_group("notes").attrs.update(a=1))
    with h5py.File(p, "r") as f:
        assert f["notes"].attrs["a"] == 1

    def boom(f):
        raise RuntimeError("disk full")

    q = tmp_path / "y.h5"
    with pytest.raises(RuntimeError):
        write_drive(q, _drive(), extra=boom)
    assert not q.exists() and list(tmp_path.iterdir()) == [p]  # nothing half written


def test_missing_file_and_not_hdf5(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_drive(tmp_path / "nope.h5")
    txt = tmp_path / "text.h5"
    txt.write_text("hello")
    with pytest.raises(InputError, match="not a readable HDF5 file") as e:
        load_drive(txt)
    assert str(txt) in str(e.value)
    with pytest.raises(InputError, match="folder"):
        load_drive(tmp_path)
    with pytest.raises(InputError, match="unknown drive part"):
        load_drive(txt, parts=("imu", "bogus"))


@pytest.mark.parametrize("edit, match, field", [
    (lambda f: f.__delitem__("imu"), "missing group", "/imu"),
    (lambda f: f.__delitem__("imu/dvel"), "missing dataset", "imu/dvel"),
    (lambda f: _replace(f, "imu/dtheta", np.zeros((2000, 2))), r"expected \(n, 3\)",
     "imu/dtheta"),
    (lambda f: _replace(f, "imu/dvel", np.zeros((1999, 3))), "1999 rows", "/imu/dvel"),
    (lambda f: _replace(f, "imu/t", np.array([1.0])), None, None),
    (lambda f: f.__delitem__("init"), "missing group /init", "/init"),
    (lambda f: f["init"].attrs.__delitem__("static_s"), "missing attribute", "/init@static_s"),
    (lambda f: f["init"].attrs.__setitem__("lat_deg", 95.0), "latitude", "/init@lat_deg"),
    (lambda f: f["init"].attrs.__setitem__("height_m", np.nan), "not finite", "/init@height_m"),
    (lambda f: f.__delitem__("ldv"), "missing group /ldv", "/ldv"),
    (lambda f: f["ldv"].attrs.__delitem__("wavelength_m"), "missing attribute",
     "/ldv@wavelength_m"),
    (lambda f: f["ldv"].attrs.__setitem__("beam_angle_deg", 95.0), "beam angle",
     "/ldv@beam_angle_deg"),
])
def test_structure_errors(good, edit, match, field):
    _edit(good, edit)
    with pytest.raises(InputError, match=match) as e:
        load_drive(good)
    msg = str(e.value)
    assert str(good) in msg and "\n" not in msg
    if field:
        assert field in msg


def test_too_few_samples(good):
    _edit(good, lambda f: (_replace(f, "imu/t", np.array([1.0])),
                           _replace(f, "imu/dtheta", np.zeros((1, 3))),
                           _replace(f, "imu/dvel", np.zeros((1, 3)))))
    with pytest.raises(InputError, match="fewer than 2 IMU samples"):
        load_drive(good)


@pytest.mark.parametrize("name, value", [("imu/dtheta", np.nan), ("imu/dvel", np.inf)])
def test_non_finite_sample_index(good, name, value):
    def edit(f):
        a = f[name][()]
        a[1234, 1] = value
        _replace(f, name, a)
    _edit(good, edit)
    with pytest.raises(InputError, match="non-finite sample at index 1234") as e:
        load_drive(good)
    assert f"/{name}" in str(e.value)


def test_nan_time_stamp(good):
    def edit(f):
        t = f["imu/t"][()]
        t[7] = np.nan
        _replace(f, "imu/t", t)
    _edit(good, edit)
    with pytest.raises(InputError, match="non-finite time stamp at index 7"):
        load_drive(good)


def test_duplicate_time_stamp(good):
    def edit(f):
        t = f["imu/t"][()]
        t[501] = t[500]
        _replace(f, "imu/t", t)
    _edit(good, edit)
    with pytest.raises(InputError, match="duplicate time stamp at index 501") as e:
        load_drive(good)
    assert "5.01" in str(e.value)


def test_non_monotonic_time_stamp(good):
    def edit(f):
        t = f["imu/t"][()]
        t[900] = t[898] - 0.001
        _replace(f, "imu/t", t)
    _edit(good, edit)
    with pytest.raises(InputError, match="not increasing at index 900") as e:
        load_drive(good)
    assert "8.98" in str(e.value)


def _drop(path, i0, i1, *, spans):
    """Remove samples i0..i1-1; with ``spans`` the sample after the gap integrates it."""
    def edit(f):
        t, a, v = (f[k][()] for k in ("imu/t", "imu/dtheta", "imu/dvel"))
        if spans:
            a[i1] = a[i0:i1 + 1].sum(0)
            v[i1] = v[i0:i1 + 1].sum(0)
        keep = np.ones(len(t), bool)
        keep[i0:i1] = False
        for k, x in (("imu/t", t), ("imu/dtheta", a), ("imu/dvel", v)):
            _replace(f, k, x[keep])
    _edit(path, edit)


def test_short_gap_spanned_is_split_and_reported(good):
    _drop(good, 300, 303, spans=True)
    d = load_drive(good)
    ref = _drive()
    assert len(d.repairs) == 1 and "split the increment into 4" in d.repairs[0]
    assert "index 300" in d.repairs[0]
    np.testing.assert_allclose(d.imu_t, ref.imu_t, rtol=1e-14)
    np.testing.assert_allclose(d.dvel, ref.dvel, rtol=1e-12)
    np.testing.assert_allclose(d.dtheta, ref.dtheta, rtol=1e-12)


def test_short_gap_lost_samples_are_filled_and_reported(good):
    _drop(good, 700, 704, spans=False)  # a 0.05 s interval: the longest bridged by default
    d = load_drive(good)
    assert len(d.repairs) == 1 and "filled 4 lost samples" in d.repairs[0]
    np.testing.assert_allclose(d.dvel, _drive().dvel, rtol=1e-12)
    with pytest.raises(InputError, match="gap repair is off"):
        load_drive(good, repair_gaps=False)


def test_long_gap_is_an_error(good):
    _drop(good, 700, 720, spans=False)  # 0.2 s at 100 Hz
    with pytest.raises(InputError, match=r"IMU gap of 0\.21 s .*index 700") as e:
        load_drive(good)
    assert "/imu/t" in str(e.value)
    d = load_drive(good, max_bridge_s=0.5)
    assert "filled 20 lost samples" in d.repairs[0]


def test_too_short_stand_still(good):
    with pytest.raises(InputError, match="stand-still too short") as e:
        load_drive(good, min_static_s=300)
    assert "/init@static_s" in str(e.value) and "120.0" in str(e.value)
    load_drive(good, min_static_s=60)


def test_ldv_neither_track_nor_captures(good):
    def edit(f):
        for k in list(f["ldv"].keys()):
            del f["ldv"][k]
        f["ldv"].create_dataset("something", data=[1, 2])
    _edit(good, edit)
    with pytest.raises(InputError, match="neither a velocity track"):
        load_drive(good)
    d = load_drive(good, parts=("imu", "init"))  # the navigator may not need the LDV
    assert d.ldv_track is None


def test_ldv_track_errors(good):
    def edit(f):
        v = f["ldv/velocity_mps"][()]
        v[-3] = np.nan
        _replace(f, "ldv/velocity_mps", v)
    _edit(good, edit)
    with pytest.raises(InputError, match="non-finite velocity in a valid frame"):
        load_drive(good)


def test_missing_mount_attrs_are_reported(good):
    _edit(good, lambda f: f["ldv"].attrs.__delitem__("mount_yaw_deg"))
    d = load_drive(good)
    assert d.ldv_nominal["mount_yaw_deg"] == 0.0
    assert any("mount_yaw_deg missing" in r for r in d.repairs)


def test_ldv_captures(tmp_path):
    from ldvsig.capture import write_capture_group

    p = tmp_path / "raw.h5"

    def add(f):
        caps = f.create_group("ldv/captures")
        for i in range(2):
            write_capture_group(caps.create_group(f"c{i}"), np.zeros(1000, np.int16),
                                sample_rate_hz=1e5, start_time_s=1.0 - i * 0.5,
                                wavelength_m=1.55e-6, beam_angle_deg=80.0)

    write_drive(p, _drive(ldv_track=None), extra=add)
    d = load_drive(p)
    assert d.ldv_track is None
    assert [c.start_time_s for c in d.ldv_captures] == [0.5, 1.0]


def test_gnss_and_truth_errors(good):
    _edit(good, lambda f: _replace(f, "gnss/lla", np.zeros((18, 3))))
    with pytest.raises(InputError, match="18 rows"):
        load_drive(good, parts=("imu", "gnss"))
    load_drive(good)  # the navigator's parts do not read /gnss
    _edit(good, lambda f: f.__delitem__("truth/att_deg"))
    with pytest.raises(InputError, match="missing dataset") as e:
        load_drive(good, parts=("truth",))
    assert "/truth/att_deg" in str(e.value)


# ---- LDV head: lever arm, latency, beam, Janus pair (/ldv_aft) ---------------------------
def test_old_file_reads_head_defaults(good):
    with h5py.File(good, "r") as f:
        assert not {"lever_arm_m", "latency_s", "beam"} & set(f["ldv"].attrs)
        assert "ldv_aft" not in f
    d = load_drive(good)
    np.testing.assert_array_equal(d.ldv_lever_arm_m, np.zeros(3))
    assert d.ldv_latency_s == 0.0 and d.ldv_beam == "forward"
    assert d.ldv_aft_track is None and not d.janus and d.ldv_aft_nominal == {}
    assert d.ldv_aft_lever_arm_m is None and d.ldv_aft_latency_s is None
    assert "lever_arm_m" not in d.ldv_track.attrs
    assert d.repairs == ()


def _aft_track(ref):
    tr = ref.ldv_track
    return Track(t=tr.t, velocity_mps=tr.velocity_mps * 1.001, valid=tr.valid, rate_hz=50.0,
                 wavelength_m=1.55e-6, beam_angle_deg=80.0)


def test_janus_round_trip(tmp_path):
    ref = _drive()
    ref = _drive(ldv_lever_arm_m=np.array([0.1, 1.2, -0.4]), ldv_latency_s=0.004,
                 ldv_aft_track=_aft_track(ref))
    p = write_drive(tmp_path / "j.h5", ref)
    with h5py.File(p, "r") as f:
        np.testing.assert_array_equal(f["ldv"].attrs["lever_arm_m"], [0.1, 1.2, -0.4])
        assert f["ldv"].attrs["latency_s"] == 0.004
        assert "beam" not in f["ldv"].attrs  # default: forward
        assert f["ldv_aft"].attrs["beam"] == "aft"
        assert f["ldv_aft"].attrs["mount_yaw_deg"] == -0.2
    d = load_drive(p)
    np.testing.assert_array_equal(d.ldv_lever_arm_m, [0.1, 1.2, -0.4])
    assert d.ldv_latency_s == 0.004 and d.ldv_beam == "forward" and d.janus
    np.testing.assert_array_equal(d.ldv_aft_track.velocity_mps,
                                  ref.ldv_aft_track.velocity_mps)
    assert d.ldv_aft_nominal == ref.ldv_nominal
    np.testing.assert_array_equal(d.ldv_aft_lever_arm_m, [0.1, 1.2, -0.4])
    assert d.ldv_aft_latency_s == 0.004
    assert d.ldv_nominal == ref.ldv_nominal  # the head attrs are not nominal mount entries


def test_aft_beam_own_attrs_and_single_aft_beam(tmp_path):
    ref = _drive()
    p = write_drive(tmp_path / "j.h5", _drive(ldv_aft_track=_aft_track(ref)))
    with h5py.File(p, "r+") as f:
        f["ldv_aft"].attrs["mount_pitch_deg"] = 0.3
        f["ldv_aft"].attrs["latency_s"] = 0.01
    d = load_drive(p)
    assert d.ldv_aft_nominal["mount_pitch_deg"] == 0.3
    assert d.ldv_aft_nominal["mount_yaw_deg"] == -0.2  # inherited from /ldv
    assert d.ldv_aft_latency_s == 0.01 and d.ldv_latency_s == 0.0
    p2 = write_drive(tmp_path / "aft.h5", _drive(ldv_beam="aft"))
    with h5py.File(p2, "r") as f:
        assert f["ldv"].attrs["beam"] == "aft"
    assert load_drive(p2).ldv_beam == "aft"


def test_head_attrs_of_a_read_track_do_not_override_the_fields(tmp_path):
    p = write_drive(tmp_path / "a.h5", _drive(ldv_lever_arm_m=np.array([0.0, 1.0, 0.0])))
    d = load_drive(p)
    import dataclasses
    p2 = write_drive(tmp_path / "b.h5", dataclasses.replace(d, ldv_lever_arm_m=np.zeros(3)))
    with h5py.File(p2, "r") as f:
        assert "lever_arm_m" not in f["ldv"].attrs


@pytest.mark.parametrize("where, key, value, match", [
    ("ldv", "lever_arm_m", [0.0, 1.0], r"shape \(2,\)"),
    ("ldv", "lever_arm_m", [0.0, np.nan, 0.0], "finite"),
    ("ldv", "lever_arm_m", [0.0, 100.0, 0.0], "within 30 m"),
    ("ldv", "latency_s", np.inf, "finite"),
    ("ldv", "latency_s", 20.0, "within 5 s"),
    ("ldv", "latency_s", "soon", "not a number"),
    ("ldv", "beam", "sideways", "beam must be one of"),
    ("ldv_aft", "beam", "forward", "must be the aft beam"),
    ("ldv_aft", "lever_arm_m", [1.0, 2.0, 3.0, 4.0], r"shape \(4,\)"),
])
def test_bad_head_attrs(tmp_path, where, key, value, match):
    ref = _drive()
    p = write_drive(tmp_path / "j.h5", _drive(ldv_aft_track=_aft_track(ref)))
    _edit(p, lambda f: f[where].attrs.__setitem__(key, value))
    with pytest.raises(InputError, match=match) as e:
        load_drive(p)
    assert f"/{where}@{key}" in str(e.value)


def test_bad_aft_group(tmp_path, good):
    _edit(good, lambda f: f.create_group("ldv_aft").create_dataset("x", data=[1.0]))
    with pytest.raises(InputError, match="/ldv_aft must be a velocity track"):
        load_drive(good)
    p = write_drive(tmp_path / "j.h5", _drive(ldv_beam="aft", ldv_aft_track=_aft_track(_drive())))
    with pytest.raises(InputError, match="keeps the forward beam in /ldv"):
        load_drive(p)
