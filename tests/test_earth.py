"""Tests of nav.earth against published WGS-84 numbers (NIMA TR8350.2)."""

import numpy as np
import pytest

from nav import earth


def test_constants():
    assert earth.A == 6378137.0
    assert earth.B == pytest.approx(6356752.3142, abs=1e-4)  # TR8350.2 Table 3.3
    assert earth.E2 == pytest.approx(6.69437999014e-3, rel=1e-11)
    k = earth.B * earth.G_POLE / (earth.A * earth.G_EQUATOR) - 1  # definition
    assert earth.K_SOMIGLIANA == pytest.approx(k, rel=1e-8)
    assert earth.M_RATIO == pytest.approx(0.00344978650684, rel=1e-9)


def test_gravity_published_values():
    assert earth.gravity(0.0) == pytest.approx(9.7803253359, abs=1e-10)
    assert earth.gravity(np.pi / 2) == pytest.approx(9.8321849378, abs=1e-10)
    # the GRS80 series (Moritz, Geodetic Reference System 1980, Bull. Geod. 1980),
    # which differs from WGS-84 by about 1.4e-6 m/s^2
    s2 = np.sin(np.radians(np.arange(0, 91, 5.0))) ** 2
    grs80 = 9.7803267715 * (1 + 0.0052790414 * s2 + 0.0000232718 * s2**2
                            + 0.0000001262 * s2**3 + 0.0000000007 * s2**4)
    np.testing.assert_allclose(earth.gravity(np.arcsin(np.sqrt(s2))), grs80, atol=2e-6)
    # free-air gradient about -3.086e-6 s^-2 at mid latitude
    grad = (earth.gravity(np.radians(45.0), 100.0) - earth.gravity(np.radians(45.0))) / 100.0
    assert grad == pytest.approx(-3.086e-6, rel=2e-3)
    g = earth.gravity_n(np.array([0.1, 0.5]), 10.0)
    assert g.shape == (2, 3) and np.all(g[:, :2] == 0) and np.all(g[:, 2] < -9.7)


def test_radii():
    r_m, r_n = earth.radii(0.0)
    assert r_n == pytest.approx(earth.A)
    assert r_m == pytest.approx(earth.A * (1 - earth.E2))
    r_m, r_n = earth.radii(np.pi / 2)
    polar = earth.A**2 / earth.B  # both radii equal a^2/b at the pole
    assert r_m == pytest.approx(polar, rel=1e-12) and r_n == pytest.approx(polar, rel=1e-12)


def test_rates():
    lat = np.radians(30.0)
    w = earth.omega_ie_n(lat)
    np.testing.assert_allclose(w, [0, 7.292115e-5 * np.cos(lat), 7.292115e-5 * 0.5])
    r_m, r_n = earth.radii(lat)
    w_en = earth.omega_en_n(lat, 100.0, np.array([10.0, 20.0, 1.0]))
    np.testing.assert_allclose(w_en, [-20 / (r_m + 100), 10 / (r_n + 100),
                                      10 * np.tan(lat) / (r_n + 100)])
    assert earth.omega_en_n(np.zeros(4), 0.0, np.zeros((4, 3))).shape == (4, 3)


def test_ecef_round_trip():
    rng = np.random.default_rng(1)
    lat = rng.uniform(-np.pi / 2, np.pi / 2, 200)
    lat[:3] = [0.0, np.pi / 2, -np.pi / 2]
    lon = rng.uniform(-np.pi, np.pi, 200)
    h = rng.uniform(-500.0, 20000.0, 200)
    xyz = earth.lla_to_ecef(lat, lon, h)
    lat2, lon2, h2 = earth.ecef_to_lla(xyz)
    np.testing.assert_allclose(lat2, lat, atol=1e-12)
    ok = np.abs(np.cos(lat)) > 1e-9
    np.testing.assert_allclose(np.angle(np.exp(1j * (lon2 - lon)))[ok], 0, atol=1e-12)
    np.testing.assert_allclose(h2, h, atol=1e-6)
    # equator point on the x axis
    np.testing.assert_allclose(earth.lla_to_ecef(0.0, 0.0, 0.0), [earth.A, 0, 0])


def test_enu_offset():
    ref = np.array([45.0, 10.0, 100.0])
    lat0 = np.radians(45.0)
    r_m, r_n = earth.radii(lat0)
    dlat, dlon = 1e-5, 2e-5  # deg
    d = earth.enu_offset_m(ref, ref + [dlat, dlon, 5.0])
    np.testing.assert_allclose(d[0], np.radians(dlon) * (r_n + 100) * np.cos(lat0), rtol=1e-4)
    np.testing.assert_allclose(d[1], np.radians(dlat) * (r_m + 100), rtol=1e-4)
    np.testing.assert_allclose(d[2], 5.0, atol=1e-3)
    many = earth.enu_offset_m(ref, np.tile(ref, (7, 1)))
    assert many.shape == (7, 3) and np.all(np.abs(many) < 1e-8)
