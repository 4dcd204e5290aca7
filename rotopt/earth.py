"""WGS-84 Earth: radii of curvature, normal gravity, Earth rate and transport rate.

Navigation frame ``n`` is East-North-Up (ENU). Latitude ``lat_rad`` is geodetic,
height ``h_m`` is above the ellipsoid. Every function is pure JAX and differentiable.
"""

import jax.numpy as jnp

A_M = 6378137.0
"""Semi-major axis, m."""
FLATTENING = 1.0 / 298.257223563
E2 = FLATTENING * (2.0 - FLATTENING)
"""First eccentricity squared."""
OMEGA_IE_RPS = 7.292115e-5
"""Earth rotation rate, rad/s."""
GM_M3PS2 = 3.986004418e14
GAMMA_EQUATOR_MPS2 = 9.7803253359
"""Normal gravity at the equator, m/s^2 (Somigliana)."""
SOMIGLIANA_K = 0.00193185265241
M_RATIO = OMEGA_IE_RPS**2 * A_M**2 * A_M * (1.0 - FLATTENING) / GM_M3PS2


def radii_m(lat_rad):
    """Meridian and prime-vertical radii of curvature ``(R_M, R_N)``, m."""
    s2 = jnp.sin(lat_rad) ** 2
    w = 1.0 - E2 * s2
    r_n = A_M / jnp.sqrt(w)
    r_m = A_M * (1.0 - E2) / w**1.5
    return r_m, r_n


def gravity_mps2(lat_rad, h_m):
    """Magnitude of normal gravity (WGS-84 Somigliana with the second-order height term), m/s^2."""
    s2 = jnp.sin(lat_rad) ** 2
    g0 = GAMMA_EQUATOR_MPS2 * (1.0 + SOMIGLIANA_K * s2) / jnp.sqrt(1.0 - E2 * s2)
    return g0 * (
        1.0
        - 2.0 / A_M * (1.0 + FLATTENING + M_RATIO - 2.0 * FLATTENING * s2) * h_m
        + 3.0 * h_m**2 / A_M**2
    )


def gravity_n_mps2(lat_rad, h_m):
    """Gravity vector in ENU, m/s^2 (points down)."""
    zero = jnp.zeros_like(jnp.asarray(lat_rad, dtype=float))
    return jnp.stack([zero, zero, -gravity_mps2(lat_rad, h_m)])


def earth_rate_n_rps(lat_rad):
    """Earth rate ``omega_ie^n`` in ENU, rad/s."""
    lat = jnp.asarray(lat_rad, dtype=float)
    return OMEGA_IE_RPS * jnp.stack([jnp.zeros_like(lat), jnp.cos(lat), jnp.sin(lat)])


def transport_rate_n_rps(lat_rad, h_m, v_enu_mps):
    """Transport rate ``omega_en^n`` in ENU, rad/s, for velocity ``v_enu_mps`` (3,)."""
    r_m, r_n = radii_m(lat_rad)
    v_e, v_n = v_enu_mps[0], v_enu_mps[1]
    return jnp.stack(
        [-v_n / (r_m + h_m), v_e / (r_n + h_m), v_e * jnp.tan(lat_rad) / (r_n + h_m)]
    )


def schuler_period_s(lat_rad, h_m=0.0):
    """Schuler period ``2 pi sqrt(R / g)`` with the Gaussian mean radius, s (about 84.4 min)."""
    r_m, r_n = radii_m(lat_rad)
    return 2.0 * jnp.pi * jnp.sqrt(jnp.sqrt(r_m * r_n) + h_m) / jnp.sqrt(gravity_mps2(lat_rad, h_m))
