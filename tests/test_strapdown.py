"""The nonlinear mechanization against the linear propagator (an independent second method).

The truth corrupts its IMU increments with its own error model
(:func:`rotopt.strapdown.true_sensor_errors`), so the per-term agreement checks every
deterministic error term of the propagator, g-sensitivity, housing and rhumb drift included.

CI runs each agreement case over 30 min at 50 Hz; ``ROTOPT_FULL_HORIZON=1`` runs the issue's
4 h at 100 Hz (``experiments/agreement.py`` prints the whole table).
"""

import math
import os

import jax
import numpy as np
import pytest

import rotopt
from rotopt import laws, motion
from rotopt.strapdown import GimbalErrors, imu_readings, simulate

FULL = os.environ.get("ROTOPT_FULL_HORIZON") == "1"
HOURS, RATE_HZ = (4.0, 100.0) if FULL else (0.5, 50.0)
MOTIONS = {
    "fixed": motion.Stationary(lat_deg=58.0, heading_deg=30.0),
    "ship": motion.Ship(lat_deg=58.0, speed_kn=12.0, course_deg=45.0, turns=((1800.0, 60.0),)),
}
TERMS = {
    "bias": dict(gyro_bias_dph=(0.01, -0.008, 0.012), accel_bias_ug=(20.0, -30.0, 10.0)),
    "scale factor": dict(gyro_scale_ppm=(10.0, -8.0, 12.0), accel_scale_ppm=(30.0, -20.0, 25.0)),
    "axis angles": dict(
        gyro_axis_arcsec=(5.0, -4.0, 6.0, 3.0, -5.0, 4.0), accel_axis_arcsec=(5.0, -6.0, 4.0)
    ),
    "asymmetry": dict(gyro_asymmetry_ppm=(10.0, 10.0, 10.0)),
    "delays": dict(gyro_delay_ms=(1.0, 1.5, 2.0), accel_delay_ms=(2.0, 1.0, 1.5)),
    "size effect": dict(accel_lever_mm=[[10.0, 5.0, -5.0], [-5.0, 10.0, 5.0], [5.0, -5.0, 10.0]]),
    "g-sensitivity": dict(
        gyro_gsens_dph_per_g=[[0.01, -0.02, 0.015], [0.02, 0.005, -0.01], [-0.015, 0.01, 0.02]]
    ),
    "housing drift": dict(housing_drift_dph=(0.01, -0.008, 0.012)),
    "rhumb drift": dict(rhumb_drift_dph=(-0.008, 0.012, 0.01)),
}
FLOOR_M = 0.05  # numerical floor allowance of the comparison over the horizon, m


def _stack(errors):
    return jax.tree.map(lambda *a: np.stack(a), *errors)


@pytest.mark.parametrize("name", ["none", "1axis-continuous", "2axis-continuous"])
def test_error_free_imu_drifts_at_numerical_floor(name):
    """Measured floor at 100 Hz on the rolling, turning ship: over 1 h 1.4 mm (none) to 21 mm
    (2axis-continuous), 13 mm in the first 10 min; it falls 4x per doubling of the IMU rate."""
    r = simulate(laws.get(name), rotopt.ImuErrors(), MOTIONS["ship"], duration_s=600.0, imu_rate_hz=100.0)
    assert float(np.max(np.abs(r.position_error_m))) < 0.03
    assert float(np.max(np.abs(r.attitude_error_rad))) < 1e-8


# CI covers every law family once, half on the fixed base and half on the ship; the full
# matrix (every family on both) runs with ROTOPT_FULL_HORIZON=1 and in experiments/agreement.py.
CASES = [
    ("none", "fixed"), ("1axis-reversal", "fixed"), ("2axis-16pos", "fixed"), ("1axis-continuous", "ship"),
    ("1axis-4pos", "ship"), ("2axis-5min", "ship"), ("2axis-continuous", "ship"),
]  # fmt: skip
if FULL:
    CASES = [(name, where) for name, _ in CASES for where in MOTIONS]


@pytest.mark.slow
@pytest.mark.parametrize(("name", "where"), CASES)
def test_mechanization_matches_linear_propagator_per_term(name, where):
    law, m = laws.get(name), MOTIONS[where]
    batch = _stack([rotopt.ImuErrors.from_datasheet(**kw) for kw in TERMS.values()])
    duration = HOURS * 3600.0
    nonlinear = jax.vmap(
        lambda e: simulate(law, e, m, duration_s=duration, imu_rate_hz=RATE_HZ).position_error_m
    )(batch)
    linear = jax.vmap(lambda e: rotopt.propagate(law, e, m, duration_s=duration, dt_s=0.5, save_dt_s=60.0)
                      .position_error_m)(batch)  # fmt: skip
    for i, term in enumerate(TERMS):
        peak = float(np.max(np.abs(linear[i][:, :2])))
        diff = float(np.max(np.abs(nonlinear[i][:, :2] - linear[i][:, :2])))
        assert diff <= 0.02 * peak + FLOOR_M, f"{term}: max difference {diff:.3f} m, peak {peak:.3f} m"


def test_heading_jump_at_reversal_is_time_offset_times_rate_change():
    rate_dps, tau = 6.0, 0.01
    law = laws.get("1axis-reversal", rate_dps=rate_dps)
    r = simulate(
        law, rotopt.ImuErrors(), MOTIONS["fixed"], duration_s=124.0, imu_rate_hz=100.0, save_dt_s=2.0,
        gimbal_errors=GimbalErrors(1, time_offset_s=tau),
    )  # fmt: skip
    t = np.asarray(r.t_s)
    heading_error = np.asarray(r.body_attitude_error_rad[:, 0])
    before = heading_error[(t > 10.0) & (t < 58.0)]
    after = heading_error[(t > 70.0) & (t < 118.0)]
    rate_change = 2.0 * math.radians(rate_dps)
    # Each plateau is flat (the lag tau * rate), and the jump between them is tau * rate change.
    assert np.ptp(before) < 1e-3 * tau * rate_change
    assert abs(np.mean(after) - np.mean(before)) == pytest.approx(tau * rate_change, rel=1e-3)


def test_encoder_errors_reach_attitude_output_not_navigation():
    law = laws.get("2axis-8pos", dwell_s=30.0)
    e = rotopt.ImuErrors.from_datasheet(gyro_bias_dph=0.01)
    kw = dict(duration_s=600.0, imu_rate_hz=50.0, save_dt_s=10.0)
    clean = simulate(law, e, MOTIONS["fixed"], **kw)
    gimbal = GimbalErrors(2, encoder_bias_rad=(1e-4, -2e-4), hysteresis_rad=5e-5, time_offset_s=0.002)
    dirty = simulate(law, e, MOTIONS["fixed"], gimbal_errors=gimbal, **kw)
    np.testing.assert_array_equal(dirty.position_error_m, clean.position_error_m)
    np.testing.assert_array_equal(dirty.attitude_error_rad, clean.attitude_error_rad)
    diff = np.max(
        np.abs(np.asarray(dirty.body_attitude_error_rad) - np.asarray(clean.body_attitude_error_rad))
    )
    assert 5e-5 < diff < 1e-3


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="imu_rate_hz"):
        simulate(laws.get("none"), rotopt.ImuErrors(), MOTIONS["fixed"], duration_s=60.0, imu_rate_hz=0.0)
    with pytest.raises(ValueError, match="gimbal_errors"):
        simulate(laws.get("none"), rotopt.ImuErrors(), MOTIONS["fixed"], duration_s=60.0,
                 gimbal_errors=GimbalErrors(2))  # fmt: skip
    with pytest.raises(ValueError, match="duration_s"):
        simulate(laws.get("none"), rotopt.ImuErrors(), MOTIONS["fixed"], duration_s=-1.0)


def test_truth_readings_on_a_fixed_base_are_earth_rate_and_gravity():
    """Closed form: C_n^s (0, Omega cos L, Omega sin L) dt and C_n^s (0, 0, g) dt."""
    lat = math.radians(58.0)
    r = imu_readings(
        laws.get("none"), rotopt.ImuErrors(), MOTIONS["fixed"], duration_s=1.0, imu_rate_hz=100.0
    )
    c_ns = np.asarray(r.C_bn[0]).T  # no rotation: s = b
    omega = 7.292115e-5 * np.array([0.0, math.cos(lat), math.sin(lat)])
    s2 = math.sin(lat) ** 2
    g = 9.7803253359 * (1 + 0.00193185265241 * s2) / math.sqrt(1 - 6.69437999014e-3 * s2)
    np.testing.assert_allclose(
        r.ideal_dtheta_rad, np.tile(c_ns @ omega * 0.01, (100, 1)), rtol=1e-12, atol=1e-20
    )
    np.testing.assert_allclose(
        r.ideal_dvel_mps, np.tile(c_ns @ np.array([0, 0, g]) * 0.01, (100, 1)), rtol=1e-9
    )
    biased = imu_readings(laws.get("none"), rotopt.ImuErrors.from_datasheet(gyro_bias_dph=(3600.0, 0, 0)),
                          MOTIONS["fixed"], duration_s=1.0, imu_rate_hz=100.0)  # fmt: skip
    np.testing.assert_allclose(
        biased.dtheta_rad[:, 0] - biased.ideal_dtheta_rad[:, 0], math.radians(1.0) * 0.01
    )


def test_turning_readings_integrate_to_the_gimbal_angle():
    """Over one full turn of 1axis-reversal the z increments add up to 360 deg plus Earth rate."""
    law = laws.get("1axis-reversal")
    r = imu_readings(law, rotopt.ImuErrors(), MOTIONS["fixed"], duration_s=62.0, imu_rate_hz=100.0)
    earth_z = 7.292115e-5 * math.sin(math.radians(58.0)) * 62.0
    assert float(np.sum(r.ideal_dtheta_rad[:, 2])) == pytest.approx(2 * math.pi + earth_z, abs=1e-6)


def test_gimbal_axis_tilt_reaches_attitude_output_only():
    law = laws.get("2axis-8pos", dwell_s=30.0)
    kw = dict(duration_s=600.0, imu_rate_hz=50.0, save_dt_s=10.0)
    tilt = GimbalErrors(2, axis_tilt_rad=[[1e-4, -1e-4], [2e-4, 0.0]])
    r = simulate(law, rotopt.ImuErrors(), MOTIONS["fixed"], gimbal_errors=tilt, **kw)
    assert float(np.max(np.abs(r.position_error_m))) < 1e-3
    body = np.max(np.abs(np.asarray(r.body_attitude_error_rad)))
    assert 5e-5 < body < 1e-3
