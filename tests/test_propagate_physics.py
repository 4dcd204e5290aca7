"""Physics of the linear propagator, checked against closed forms and known behaviour.

Independent references: Schuler period 2 pi sqrt(R/g), Foucault rate Omega sin(lat), vertical
channel growth rate sqrt(2 g / R), the drift a one-way rotation makes of a scale-factor error
(k * rate), and the review's statements about which errors rotation modulates.
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import rotopt
from rotopt import laws, motion
from rotopt.imu import DETERMINISTIC

LAT_DEG = 58.0
DAY_S = 86400.0
OMEGA = 7.292115e-5
# Independent reference values at 58 deg N (WGS-84 textbook formulas evaluated by hand).
_A, _E2 = 6378137.0, 6.69437999014e-3
_S2 = math.sin(math.radians(LAT_DEG)) ** 2
R_M = _A * (1 - _E2) / (1 - _E2 * _S2) ** 1.5
R_N = _A / math.sqrt(1 - _E2 * _S2)
G_58 = 9.7803253359 * (1 + 0.00193185265241 * _S2) / math.sqrt(1 - _E2 * _S2)


def _run(law, errors, hours=24.0, dt_s=2.0, save_dt_s=60.0, **kw):
    return rotopt.propagate(
        law, errors, motion.Stationary(lat_deg=LAT_DEG), duration_s=hours * 3600.0, dt_s=dt_s,
        save_dt_s=save_dt_s, **kw,
    )  # fmt: skip


def _zero_crossings(t, y):
    idx = np.nonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)[0]
    return t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])


@pytest.fixture(scope="module")
def free_swing():
    """A stationary run excited only by an initial east velocity error, 30 h."""
    x0 = np.zeros(9)
    x0[3] = 0.1
    return _run(laws.get("none"), rotopt.ImuErrors(), hours=30.0, dt_s=5.0, save_dt_s=10.0,
                initial_error=x0)  # fmt: skip


def test_schuler_period(free_swing):
    t = np.asarray(free_swing.t_s)
    dv = np.asarray(free_swing.velocity_error_mps)
    z = dv[:, 0] + 1j * dv[:, 1]
    # Undo the slow Foucault turn of the swing plane, leaving A cos(omega_s t).
    swing = np.real(z * np.exp(1j * OMEGA * math.sin(math.radians(LAT_DEG)) * t))
    zc = _zero_crossings(t, swing)
    period = 2.0 * np.mean(np.diff(zc))
    expected = 2 * math.pi * math.sqrt(math.sqrt(R_M * R_N) / G_58)
    assert abs(expected / 60.0 - 84.4) < 0.3
    assert period == pytest.approx(expected, rel=3e-3)


def test_foucault_rotation_of_the_swing_plane(free_swing):
    t = np.asarray(free_swing.t_s)
    dv = np.asarray(free_swing.velocity_error_mps)
    z = dv[:, 0] + 1j * dv[:, 1]
    big = np.abs(z) > 0.5 * np.max(np.abs(z))
    # z^2 removes the sign changes of cos(omega_s t); its phase turns at -2 Omega sin(lat).
    phase = np.unwrap(np.angle(z[big] ** 2))
    slope = np.polyfit(t[big], phase, 1)[0]
    assert slope == pytest.approx(-2.0 * OMEGA * math.sin(math.radians(LAT_DEG)), rel=0.02)


def test_free_vertical_channel_grows_at_sqrt_2g_over_r():
    """A vertical accelerometer bias b gives dh = b / k^2 (cosh(k t) - 1), k^2 = free-air gradient."""
    errors = rotopt.ImuErrors.from_datasheet(accel_bias_ug=(0.0, 0.0, 10.0))
    r = _run(laws.get("none"), errors, hours=1.0, dt_s=1.0, save_dt_s=10.0, vertical="free")
    t = np.asarray(r.t_s)
    dh = np.asarray(r.position_error_m[:, 2])
    ratio = dh[t == 3600.0][0] / dh[t == 1800.0][0]
    # Solve (cosh(2x) - 1) / (cosh(x) - 1) = ratio for x = 1800 k by bisection.
    lo, hi = 1e-3, 20.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if (np.cosh(2 * mid) - 1) / (np.cosh(mid) - 1) < ratio else (lo, mid)
    k = lo / 1800.0
    free_air_gradient = 3.086e-6  # 1/s^2, textbook value near sea level
    assert k == pytest.approx(math.sqrt(free_air_gradient), rel=0.01)
    b = 10e-6 * 9.80665
    assert dh[-1] == pytest.approx(b / k**2 * (np.cosh(k * 3600.0) - 1.0), rel=1e-3)
    held = _run(laws.get("none"), errors, hours=1.0, dt_s=1.0, save_dt_s=10.0)
    assert float(jnp.max(jnp.abs(held.position_error_m[:, 2]))) == 0.0


def _final_hour_rms(result):
    h = np.asarray(result.horizontal_error_m)
    return float(np.sqrt(np.mean(h[-60:] ** 2)))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["1axis-continuous", "1axis-reversal", "1axis-4pos"])
def test_single_axis_rotation_modulates_horizontal_biases_only(name):
    horizontal = rotopt.ImuErrors.from_datasheet(gyro_bias_dph=(0.01, 0.01, 0.0),
                                                 accel_bias_ug=(50.0, 50.0, 0.0))  # fmt: skip
    vertical = rotopt.ImuErrors.from_datasheet(gyro_bias_dph=(0.0, 0.0, 0.01))
    law, ref = laws.get(name), laws.get("none")
    h_ratio = _final_hour_rms(_run(ref, horizontal)) / _final_hour_rms(_run(law, horizontal))
    v_ratio = _final_hour_rms(_run(ref, vertical)) / _final_hour_rms(_run(law, vertical))
    assert h_ratio > 20.0
    assert 0.8 < v_ratio < 1.25


@pytest.mark.slow
@pytest.mark.parametrize("name", ["2axis-8pos", "2axis-16pos", "2axis-5min", "2axis-continuous"])
def test_dual_axis_improves_bias_dominated_error_more_than_20x(name):
    errors = rotopt.ImuErrors.from_datasheet(gyro_bias_dph=0.003, accel_bias_ug=20.0)
    ratio = _final_hour_rms(_run(laws.get("none"), errors)) / _final_hour_rms(_run(laws.get(name), errors))
    assert ratio > 20.0


@pytest.mark.slow
def test_housing_and_rhumb_drifts_are_not_modulated():
    for field in ("housing_drift_dph", "rhumb_drift_dph"):
        errors = rotopt.ImuErrors.from_datasheet(**{field: (0.002, 0.003, 0.004)})
        ref = np.asarray(_run(laws.get("none"), errors, hours=6.0).position_error_m)
        assert np.max(np.abs(ref)) > 10.0
        for name in ("1axis-reversal", "2axis-16pos", "2axis-continuous"):
            got = np.asarray(_run(laws.get(name), errors, hours=6.0).position_error_m)
            np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))


@pytest.mark.slow
def test_one_way_rotation_turns_axis_scale_factor_into_drift():
    rate_dps, k = 6.0, 10e-6
    errors = rotopt.ImuErrors.from_datasheet(gyro_scale_ppm=(0.0, 0.0, 10.0))
    one_way = _run(laws.get("1axis-continuous", rate_dps=rate_dps), errors, dt_s=1.0)
    reversal = _run(laws.get("1axis-reversal", rate_dps=rate_dps), errors, dt_s=1.0)
    # Closed form: the z gyro drifts by k * rate (0.216 deg/h), as a vertical gyro bias would.
    drift_dph = k * rate_dps * 3600.0
    assert drift_dph == pytest.approx(0.216)
    equivalent = _run(laws.get("none"), rotopt.ImuErrors.from_datasheet(gyro_bias_dph=(0, 0, drift_dph)),
                      dt_s=1.0)  # fmt: skip
    assert _final_hour_rms(one_way) == pytest.approx(_final_hour_rms(equivalent), rel=0.05)
    assert _final_hour_rms(one_way) > 20.0 * _final_hour_rms(reversal)


def test_rk4_convergence_order_with_flips():
    """Fourth order: once the step resolves the 2 s flip ramps, halving dt cuts the integration
    error by at least 2^4 (errors against dt = 0.125 s; measured 43x from 1 s to 0.5 s and 27x
    from 0.5 s to 0.25 s; a third-order method would give 8x)."""
    errors = rotopt.ImuErrors.from_datasheet(gyro_bias_dph=0.01, gyro_scale_ppm=10.0, accel_bias_ug=20.0)
    law = laws.get("2axis-16pos", dwell_s=40.0)
    runs = {dt: np.asarray(_run(law, errors, hours=1.0, dt_s=dt, save_dt_s=60.0).state)
            for dt in (1.0, 0.5, 0.25, 0.125)}  # fmt: skip
    err = {dt: np.max(np.abs(runs[dt] - runs[0.125])) for dt in (1.0, 0.5, 0.25)}
    assert err[0.25] > 0.0
    assert err[1.0] / err[0.5] > 16.0
    assert err[0.5] / err[0.25] > 16.0


def test_covariance_terms_add_up_and_rotation_reduces_bias_term():
    prior = rotopt.imu.grade("navigation")
    m = motion.Stationary(lat_deg=LAT_DEG)
    cov = {name: rotopt.covariance(laws.get(name), prior, m, duration_s=6 * 3600.0, dt_s=2.0, save_dt_s=600.0)
           for name in ("none", "2axis-16pos")}  # fmt: skip
    for c in cov.values():
        total = sum(np.asarray(v) ** 2 for v in c.term_horizontal_rms_m.values())
        np.testing.assert_allclose(total, np.asarray(c.horizontal_rms_m) ** 2, rtol=1e-9, atol=1e-18)
        assert set(c.term_horizontal_rms_m) == set(DETERMINISTIC) | {
            "white_noise",
            "bias_instability",
            "rate_random_walk",
        }
    bias = {k: float(c.term_horizontal_rms_m["gyro_bias_rps"][-1]) for k, c in cov.items()}
    assert bias["none"] > 20.0 * bias["2axis-16pos"]
