"""WGS-84 Earth model against textbook values (NIMA TR8350.2, Titterton & Weston, Groves)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rotopt import earth

EQUATOR = jnp.asarray(0.0)
POLE = jnp.asarray(math.pi / 2)
LAT45 = jnp.asarray(math.pi / 4)


def test_radii_at_equator_and_pole():
    r_m, r_n = earth.radii_m(EQUATOR)
    assert float(r_n) == pytest.approx(6378137.0, abs=1e-6)  # semi-major axis a
    assert float(r_m) == pytest.approx(6335439.327, abs=1e-3)  # a (1 - e^2)
    r_m, r_n = earth.radii_m(POLE)
    # At the pole both radii equal a^2 / b = 6399593.626 m.
    assert float(r_m) == pytest.approx(6399593.626, abs=1e-3)
    assert float(r_n) == pytest.approx(6399593.626, abs=1e-3)


def test_radii_at_45_deg_and_gaussian_mean():
    r_m, r_n = earth.radii_m(LAT45)
    assert float(r_m) == pytest.approx(6367381.8, abs=0.5)
    assert float(r_n) == pytest.approx(6388838.3, abs=0.5)
    # Both between the equatorial and the polar values, R_M <= R_N everywhere.
    assert 6335439.0 < float(r_m) < float(r_n) < 6399594.0


def test_normal_gravity_textbook_values():
    assert float(earth.gravity_mps2(EQUATOR, 0.0)) == pytest.approx(9.7803253359, abs=1e-10)
    assert float(earth.gravity_mps2(POLE, 0.0)) == pytest.approx(9.8321849378, abs=1e-9)

@pytest.mark.parametrize("lat_deg", [10.0, 30.0, 45.0, 58.0, 75.0])
def test_normal_gravity_matches_the_international_series(lat_deg):
    # gamma = 9.780327 (1 + 0.0053024 sin^2 L - 0.0000058 sin^2 2L), good to about 0.3 mGal.
    s1, s2 = math.sin(math.radians(lat_deg)), math.sin(math.radians(2 * lat_deg))
    series = 9.780327 * (1.0 + 0.0053024 * s1**2 - 0.0000058 * s2**2)
    lat = jnp.asarray(math.radians(lat_deg))
    assert float(earth.gravity_mps2(lat, 0.0)) == pytest.approx(series, abs=3e-6)


@pytest.mark.parametrize("lat_deg", [0.0, 45.0, 58.0])
def test_free_air_gradient_near_sea_level(lat_deg):
    lat = jnp.asarray(math.radians(lat_deg))
    # Central difference over +-10 m: the quadratic term contributes nothing to it.
    h = 10.0
    fd = (float(earth.gravity_mps2(lat, h)) - float(earth.gravity_mps2(lat, -h))) / (2 * h)
    assert fd == pytest.approx(-3.086e-6, rel=3e-3)
    g_ad = float(jax.grad(earth.gravity_mps2, argnums=1)(lat, jnp.asarray(0.0)))
    assert g_ad == pytest.approx(fd, rel=1e-6)
    # 1 km up costs about 3.086 mGal per metre, i.e. ~3.09e-3 m/s^2.
    drop = float(earth.gravity_mps2(lat, 0.0) - earth.gravity_mps2(lat, 1000.0))
    assert drop == pytest.approx(3.086e-3, rel=3e-3)


def test_gravity_vector_points_down():
    g_n = earth.gravity_n_mps2(LAT45, 100.0)
    assert g_n.shape == (3,)
    np.testing.assert_array_equal(g_n[:2], [0.0, 0.0])
    assert float(g_n[2]) == pytest.approx(-float(earth.gravity_mps2(LAT45, 100.0)), rel=1e-15)


@pytest.mark.parametrize("lat_deg", [0.0, 58.0, -30.0])
def test_earth_rate_components(lat_deg):
    lat = math.radians(lat_deg)
    w = np.asarray(earth.earth_rate_n_rps(jnp.asarray(lat)))
    assert np.linalg.norm(w) == pytest.approx(7.292115e-5, rel=1e-12)
    # No East component; North = Omega cos L; Up = Omega sin L (Earth axis tilted by latitude).
    np.testing.assert_allclose(w, 7.292115e-5 * np.array([0.0, math.cos(lat), math.sin(lat)]), atol=1e-20)
    # One sidereal day is 86164.1 s.
    assert 2 * math.pi / 7.292115e-5 == pytest.approx(86164.1, abs=0.1)


def test_transport_rate_for_east_and_north_velocity():
    lat = jnp.asarray(math.radians(58.0))
    r_m, r_n = (float(r) for r in earth.radii_m(lat))
    w = np.asarray(earth.transport_rate_n_rps(lat, 0.0, jnp.asarray([10.0, 0.0, 0.0])))
    # Moving East: the frame turns about North at v/R_N, and about Up by v tan L / R_N.
    np.testing.assert_allclose(w, [0.0, 10.0 / r_n, 10.0 * math.tan(math.radians(58.0)) / r_n], rtol=1e-14)
    w = np.asarray(earth.transport_rate_n_rps(lat, 0.0, jnp.asarray([0.0, 5.0, 0.0])))
    np.testing.assert_allclose(w, [-5.0 / r_m, 0.0, 0.0], rtol=1e-14, atol=1e-20)


def test_schuler_period_is_84_4_minutes():
    for lat_deg in (0.0, 45.0, 58.0):
        period_min = float(earth.schuler_period_s(jnp.asarray(math.radians(lat_deg)))) / 60.0
        assert period_min == pytest.approx(84.4, abs=0.15)
