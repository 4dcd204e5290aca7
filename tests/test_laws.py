"""Rotation laws: kinematic consistency (finite differences), periodicity, dwell positions,
closed-form timing, gradients with respect to law parameters, and input validation."""

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rotopt import laws
from rotopt.laws import ContinuousRotation, FlipSequence, NoRotation, library
from rotopt.laws.base import MisalignedGimbals, grid_states
from rotopt.laws.designable import DesignedFlips

DEG = math.pi / 180.0
FLIP_LAWS = ("1axis-4pos", "2axis-8pos", "2axis-16pos", "2axis-16pos-improved", "2axis-5min")
H = 1e-4  # finite-difference step in time, s


PAD = 2100  # every evaluation is padded to this many times: one compilation per law structure


@eqx.filter_jit
def _vmapped(law, ts):
    return jax.vmap(law)(ts)


def _trajectory(law, ts):
    """``jax.vmap(law)(ts)`` as NumPy arrays."""
    ts = np.atleast_1d(np.asarray(ts, dtype=float))
    n = ts.shape[0]
    out = _vmapped(law, jnp.asarray(np.concatenate([ts, np.zeros(PAD - n)])))
    return jax.tree.map(lambda x: np.asarray(x)[:n], out)


def _single(law, t):
    return jax.tree.map(lambda x: x[0], _trajectory(law, [float(t)]))


def _short(name):
    """A library law with short dwells, so that a fine time grid covers a whole cycle cheaply."""
    if name == "2axis-5min":
        return laws.get(name, flip_interval_s=25.0)
    if name in FLIP_LAWS:
        return laws.get(name, dwell_s=5.0)
    law = laws.get(name)
    if isinstance(law, FlipSequence):  # a designed law (no parameters): its dwells set directly
        return eqx.tree_at(lambda m: m.dwell_s, law, jnp.full(jnp.shape(law.dwell_s), 5.0))
    return law


def _horizon_s(law):
    period = float(law.period_s)
    return 1.1 * period if math.isfinite(period) else 200.0


@functools.cache
def _states_with_neighbours(name):
    """States at a grid of times and at +-H around each, from one jitted evaluation."""
    law = _short(name)
    ts = np.linspace(0.013, _horizon_s(law), PAD // 3)
    out = _trajectory(law, np.concatenate([ts - H, ts, ts + H]))
    minus, mid, plus = (jax.tree.map(lambda x, k=k: x[k * ts.size : (k + 1) * ts.size], out)
                        for k in range(3))  # fmt: skip
    return law, ts, minus, mid, plus


def _skew_np(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rot_np(axis, a):
    c, s = math.cos(a), math.sin(a)
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


# --- the contract, for every library law --------------------------------------------------


def test_library_names():
    expected = {"none", "1axis-continuous", "1axis-reversal", "1axis-4pos", "2axis-8pos", "2axis-16pos",
                "2axis-16pos-improved", "2axis-5min", "2axis-calib", "2axis-continuous"}  # fmt: skip
    designed = {p.stem for p in library.DESIGNED_DIR.glob("*.json")}
    assert {"2axis-designed-nav", "1axis-designed-nav"} <= designed
    assert set(laws.names()) == expected | designed
    for name in laws.names():
        assert isinstance(laws.describe(name), str) and laws.describe(name)
        assert isinstance(laws.defaults(name), dict)


@pytest.mark.parametrize("name", laws.names())
def test_gimbal_state_shapes(name):
    law = laws.get(name)
    g = _single(law, jnp.asarray(7.0))
    n_axes = {"none": 0}.get(name, 1 if name.startswith("1axis") else 2)
    assert len(law.axes) == n_axes
    assert g.angles_rad.shape == (n_axes,)
    assert g.C_sb.shape == (3, 3)
    assert g.omega_bs_s_rps.shape == (3,)
    assert g.omegadot_bs_s_rps2.shape == (3,)
    assert all(x.dtype == jnp.float64 for x in jax.tree.leaves(g))


@pytest.mark.parametrize("name", laws.names())
def test_dcm_is_a_rotation(name):
    _, _, _, g, _ = _states_with_neighbours(name)
    c = g.C_sb
    np.testing.assert_allclose(np.einsum("tji,tjk->tik", c, c), np.broadcast_to(np.eye(3), c.shape),
                               atol=1e-13)  # fmt: skip
    np.testing.assert_allclose(np.linalg.det(c), 1.0, atol=1e-13)


@pytest.mark.parametrize("name", laws.names())
def test_dcm_is_the_gimbal_chain(name):
    """C_s^b = R_{a1}(theta_1) R_{a2}(theta_2) with hand-written elementary rotations."""
    law, ts, _, g, _ = _states_with_neighbours(name)
    for k in range(0, len(ts), 97):
        c = np.eye(3)
        for axis, a in zip(law.axes, g.angles_rad[k]):
            c = c @ _rot_np(axis, float(a))
        np.testing.assert_allclose(g.C_sb[k], c, atol=1e-14)
    if law.axes == ("x", "z"):  # the documented dual-axis chain
        assert "x" == law.axes[0]


@pytest.mark.parametrize("name", laws.names())
def test_rate_matches_finite_differences_of_dcm(name):
    """skew(omega_bs^s) = C_s^b^T dC_s^b/dt."""
    _, _, minus, g, plus = _states_with_neighbours(name)
    c_dot = (plus.C_sb - minus.C_sb) / (2 * H)
    omega_fd = np.einsum("tji,tjk->tik", g.C_sb, c_dot)
    omega = np.stack([_skew_np(w) for w in g.omega_bs_s_rps])
    np.testing.assert_allclose(omega_fd, omega, atol=2e-9)
    if name != "none":
        assert np.max(np.abs(g.omega_bs_s_rps)) > 0.05  # the grid does see the gimbal move


@pytest.mark.parametrize("name", laws.names())
def test_rate_derivative_matches_finite_differences(name):
    _, _, minus, g, plus = _states_with_neighbours(name)
    fd = (plus.omega_bs_s_rps - minus.omega_bs_s_rps) / (2 * H)
    np.testing.assert_allclose(g.omegadot_bs_s_rps2, fd, atol=2e-8)
    if name != "none":
        assert np.max(np.abs(g.omegadot_bs_s_rps2)) > 0.01


def test_no_rotation_is_identity():
    g = _single(NoRotation(), jnp.asarray(123.0))
    np.testing.assert_array_equal(g.C_sb, np.eye(3))
    np.testing.assert_array_equal(g.omega_bs_s_rps, np.zeros(3))
    np.testing.assert_array_equal(g.omegadot_bs_s_rps2, np.zeros(3))
    assert math.isinf(float(NoRotation().period_s))


# --- periodicity ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", FLIP_LAWS + ("1axis-reversal",))
@pytest.mark.parametrize("short", [True, False])
def test_law_is_periodic(name, short):
    law = _short(name) if short else laws.get(name)
    period = float(law.period_s)
    assert math.isfinite(period)
    ts = jnp.linspace(0.0, period, 301)
    a = _trajectory(law, ts)
    for n_periods in (1.0, 3.0):
        b = _trajectory(law, ts + n_periods * period)
        np.testing.assert_allclose(b.C_sb, a.C_sb, atol=1e-10)
        np.testing.assert_allclose(b.omega_bs_s_rps, a.omega_bs_s_rps, atol=1e-10)
        # Gimbal angles come back modulo full turns.
        turns = (np.asarray(b.angles_rad) - np.asarray(a.angles_rad)) / (2 * math.pi)
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-10)


def test_two_axis_continuous_repeats_at_common_multiple_of_axis_periods():
    law = laws.get("2axis-continuous")
    # Per axis: 2 (turn / rate + ramp) = 2 (360/4.5 + 2) = 164 s and 2 (360/6 + 2) = 124 s.
    ts = jnp.linspace(0.0, 200.0, 201)
    a = _trajectory(law, ts)
    np.testing.assert_allclose(_trajectory(law, ts + 164.0).angles_rad[:, 0], a.angles_rad[:, 0], atol=1e-10)
    np.testing.assert_allclose(_trajectory(law, ts + 124.0).angles_rad[:, 1], a.angles_rad[:, 1], atol=1e-10)
    # The whole law repeats at lcm(164, 124) = 5084 s, and not at either axis period.
    np.testing.assert_allclose(_trajectory(law, ts + 5084.0).C_sb, a.C_sb, atol=1e-9)
    assert np.max(np.abs(_trajectory(law, ts + 124.0).C_sb - a.C_sb)) > 0.1
    # No finite period_s unless both gimbals agree.
    assert not math.isfinite(float(law.period_s))
    same = laws.get("2axis-continuous", rate_dps=(6.0, -6.0))
    assert float(same.period_s) == pytest.approx(124.0, rel=1e-12)


# --- discrete flips: timing, positions, cancellation ---------------------------------------


def test_four_position_dwell_angles_are_exact():
    """0 -> 180 -> 270 -> 90 deg, 300 s dwells; flips of 180 and 90 deg at 10 deg/s, 2 s ramps."""
    law = laws.get("1axis-4pos")
    slots = [300.0 + 180.0 / 10.0 + 2.0, 300.0 + 9.0 + 2.0] * 2  # 320, 311, 320, 311 s
    starts = np.concatenate([[0.0], np.cumsum(slots)[:-1]])
    period = sum(slots)
    assert float(law.period_s) == pytest.approx(period, rel=1e-14)
    positions = np.array([0.0, 180.0, 270.0, 90.0]) * DEG
    for cycle in (0, 1, 5):
        for frac in (0.0, 0.001, 0.5, 0.999999):
            ts = jnp.asarray(cycle * period + starts + frac * 300.0)
            g = _trajectory(law, ts)
            np.testing.assert_allclose(g.angles_rad[:, 0], positions, atol=1e-11)
            np.testing.assert_allclose(g.omega_bs_s_rps, 0.0, atol=1e-15)
            np.testing.assert_allclose(g.omegadot_bs_s_rps2, 0.0, atol=1e-15)
    # Mid-flip, at the peak rate: the first flip turns positively at 10 deg/s about z.
    g = _single(law, jnp.asarray(310.0))
    np.testing.assert_allclose(g.omega_bs_s_rps, [0.0, 0.0, 10.0 * DEG], atol=1e-14)
    g = _single(law, jnp.asarray(starts[2] + 300.0 + 10.0))  # 270 -> 90 deg: negative
    np.testing.assert_allclose(g.omega_bs_s_rps, [0.0, 0.0, -10.0 * DEG], atol=1e-14)


def _dwell_midpoints(law):
    """Mid-dwell times from the documented timing: slot = dwell + |angle| / rate + ramp."""
    n = len(law.step_axes)
    dwell = np.broadcast_to(np.asarray(law.dwell_s), (n,))
    slot = dwell + np.abs(np.asarray(law.step_angles_rad)) / float(law.flip_rate_rps) + float(law.ramp_s)
    return np.concatenate([[0.0], np.cumsum(slot)[:-1]]) + dwell / 2


@pytest.mark.parametrize("name", (*FLIP_LAWS, "2axis-calib"))
def test_dwell_midpoints_follow_the_documented_timing(name):
    law = laws.get(name)
    np.testing.assert_allclose(np.asarray(law.dwell_midpoints_s()), _dwell_midpoints(law), rtol=1e-14)


def test_calibration_law_points_every_sensor_axis_up_and_down_and_turns_about_each():
    law = laws.get("2axis-calib")
    g = _trajectory(law, jnp.asarray(_dwell_midpoints(law)))
    up = np.round(np.asarray(g.C_sb)[:, 2, :], 12)  # body-up component of each sensor axis
    for axis in range(3):
        assert {1.0, -1.0} <= set(up[:, axis]), axis
    # Mid-flip rates: each sensor axis carries the gimbal rate in some flip.
    slots = _dwell_midpoints(law) + np.broadcast_to(np.asarray(law.dwell_s), (len(law.step_axes),)) / 2
    w = np.abs(np.asarray(_trajectory(law, jnp.asarray(slots + 5.0)).omega_bs_s_rps))
    assert np.all(w.max(axis=0) > 9.9 * DEG)
    # The modulation law never points sensor x or y up in a dwell.
    g16 = _trajectory(laws.get("2axis-16pos"), jnp.asarray(_dwell_midpoints(laws.get("2axis-16pos"))))
    np.testing.assert_allclose(np.asarray(g16.C_sb)[:, 2, :2], 0.0, atol=1e-12)


@pytest.mark.parametrize("name", FLIP_LAWS)
def test_flip_positions_cancel_sensor_biases(name):
    """At each dwell the gimbals rest at multiples of 90 deg; summed over the dwells of one
    cycle, C_s^b vanishes (dual-axis) or keeps only the azimuth axis (single-axis): the classic
    bias-cancellation criterion of equal dwells."""
    law = laws.get(name)
    g = _trajectory(law, jnp.asarray(_dwell_midpoints(law)))
    quarter = np.asarray(g.angles_rad) / (math.pi / 2)
    np.testing.assert_allclose(quarter, np.round(quarter), atol=1e-11)
    np.testing.assert_allclose(g.omega_bs_s_rps, 0.0, atol=1e-15)
    np.testing.assert_allclose(g.omegadot_bs_s_rps2, 0.0, atol=1e-15)
    total = np.sum(np.asarray(g.C_sb), axis=0)
    expected = np.diag([0.0, 0.0, len(law.step_axes)]) if law.axes == ("z",) else np.zeros((3, 3))
    np.testing.assert_allclose(total, expected, atol=1e-12)


@pytest.mark.parametrize("name", FLIP_LAWS)
def test_flip_angles_per_gimbal_sum_to_full_turns(name):
    law = laws.get(name)
    angles = np.asarray(law.step_angles_rad)
    for k in range(len(law.axes)):
        turns = angles[np.asarray(law.step_axes) == k].sum() / (2 * math.pi)
        assert turns == pytest.approx(round(turns), abs=1e-12)
    # The law itself: the angle gained over one period is the same whole number of turns.
    g = _trajectory(law, [0.0, float(law.period_s)])
    gained = (g.angles_rad[1] - g.angles_rad[0]) / (2 * math.pi)
    np.testing.assert_allclose(gained, np.round(gained), atol=1e-12)


def test_five_minute_law_visits_all_outer_quadrants():
    law = laws.get("2axis-5min")
    assert float(law.period_s) == pytest.approx(8 * 300.0, rel=1e-14)  # a flip every 5 min
    g = _trajectory(law, jnp.asarray(_dwell_midpoints(law)))
    outer = np.round(np.asarray(g.angles_rad[:, 0]) / DEG) % 360
    inner = np.round(np.asarray(g.angles_rad[:, 1]) / DEG) % 360
    assert set(outer) == {0.0, 90.0, 180.0, 270.0}
    assert set(inner) <= {0.0, 180.0}
    # Flip starts are 300 s apart: each dwell is what the flip leaves of the interval.
    dwell = np.asarray(law.dwell_s)
    durations = np.abs(np.asarray(law.step_angles_rad)) / (10.0 * DEG) + 2.0
    np.testing.assert_allclose(dwell + durations, 300.0, rtol=1e-14)


# --- continuous laws -------------------------------------------------------------------------


def test_one_way_rate_after_the_ramp_and_ramp_closed_form():
    law = laws.get("1axis-continuous")
    rate = 6.0 * DEG
    ts = jnp.asarray([0.5, 1.0, 1.5, 2.0, 3.0, 50.0, 1000.0])
    g = _trajectory(law, ts)
    u = np.minimum(np.asarray(ts) / 2.0, 1.0)
    # Rate profile during the 2 s ramp: rate (u - sin(2 pi u) / (2 pi)), constant after.
    expected_rate = rate * (u - np.sin(2 * np.pi * u) / (2 * np.pi))
    np.testing.assert_allclose(g.omega_bs_s_rps[:, 2], expected_rate, rtol=1e-12, atol=1e-16)
    np.testing.assert_allclose(g.omega_bs_s_rps[:, :2], 0.0, atol=0.0)
    np.testing.assert_allclose(g.omega_bs_s_rps[3:, 2], rate, rtol=1e-14)
    np.testing.assert_allclose(g.omegadot_bs_s_rps2[3:], 0.0, atol=1e-15)
    # After the ramp the angle lags the ideal rate * t by rate * ramp / 2.
    np.testing.assert_allclose(g.angles_rad[4:, 0], rate * (np.asarray(ts[4:]) - 1.0), rtol=1e-13)


def test_reversal_changes_direction():
    law = laws.get("1axis-reversal")
    rate = 6.0 * DEG
    # One move: 360 deg at 6 deg/s plus a 2 s ramp = 62 s; period 124 s.
    assert float(law.period_s) == pytest.approx(124.0, rel=1e-14)
    g = _trajectory(law, jnp.asarray([10.0, 59.0, 62.0, 70.0, 121.0, 124.0]))
    w = np.asarray(g.omega_bs_s_rps[:, 2])
    np.testing.assert_allclose(w[[0, 1]], rate, rtol=1e-13)
    np.testing.assert_allclose(w[[3, 4]], -rate, rtol=1e-13)
    assert abs(w[2]) < 1e-15  # at rest at the reversal
    np.testing.assert_allclose(g.angles_rad[[2, 5], 0], [2 * math.pi, 0.0], atol=1e-12)
    # With turn_deg = 180 the gimbal sweeps only half a turn.
    half = laws.get("1axis-reversal", turn_deg=180.0)
    assert float(half.period_s) == pytest.approx(2 * (30.0 + 2.0), rel=1e-14)
    g = _trajectory(half, jnp.linspace(0.0, 64.0, 257))
    assert float(jnp.max(g.angles_rad)) == pytest.approx(math.pi, abs=1e-12)
    assert float(jnp.min(g.angles_rad)) == pytest.approx(0.0, abs=1e-12)


def test_negative_rate_turns_the_other_way():
    g = _single(laws.get("1axis-continuous", rate_dps=-3.0), jnp.asarray(10.0))
    np.testing.assert_allclose(g.omega_bs_s_rps, [0.0, 0.0, -3.0 * DEG], atol=1e-15)


# --- gradients with respect to law parameters ------------------------------------------------


def _objective(law, t):
    """A scalar mixing every part of the gimbal state."""
    g = law(t)
    w = jnp.arange(1.0, 10.0).reshape(3, 3)
    return (jnp.sum(jnp.sin(g.angles_rad)) + jnp.sum(g.angles_rad) + jnp.sum(w * g.C_sb)
            + jnp.sum(g.omega_bs_s_rps) + jnp.sum(g.omegadot_bs_s_rps2))  # fmt: skip


def _flip_law(params):
    dwell_s, flip_rate_rps, ramp_s = params
    return FlipSequence(
        axes=("x", "z"),
        step_axes=(1, 0, 1, 0),
        step_angles_rad=jnp.asarray([math.pi, math.pi / 2, -math.pi, -math.pi / 2]),
        dwell_s=dwell_s,
        flip_rate_rps=flip_rate_rps,
        ramp_s=ramp_s,
    )


def _continuous_law(params, reversal):
    rate_rps, ramp_s = params
    return ContinuousRotation(axes=("z",), rate_rps=rate_rps[None], ramp_s=ramp_s,
                              turn_rad=jnp.asarray(2 * math.pi), reversal=reversal)  # fmt: skip


N_TIMES = 7


def _value_and_grad(make_law):
    """Objective and its reverse-mode gradient in the law parameters, for ``1 + 2 n_params``
    parameter sets at ``N_TIMES`` times (fixed shapes: one compilation per law family)."""
    f = jax.jit(jax.vmap(jax.vmap(jax.value_and_grad(lambda p, t: _objective(make_law(p), t)),
                                  in_axes=(0, None)), in_axes=(None, 0)))  # fmt: skip

    def evaluate(params, ts):
        params = np.atleast_2d(np.asarray(params, dtype=float))
        n_sets = 1 + 2 * params.shape[1]
        ts = np.atleast_1d(np.asarray(ts, dtype=float))
        padded_p = np.concatenate([params, np.repeat(params[:1], n_sets - params.shape[0], axis=0)])
        padded_t = np.concatenate([ts, np.repeat(ts[:1], N_TIMES - ts.size)])
        values, grads = f(jnp.asarray(padded_p), jnp.asarray(padded_t))
        n_t, n_p = ts.size, params.shape[0]
        return np.asarray(values)[:n_t, :n_p], np.asarray(grads)[:n_t, :n_p]

    return evaluate


_FLIP = _value_and_grad(_flip_law)
_ONE_WAY = _value_and_grad(lambda p: _continuous_law(p, False))
_REVERSAL = _value_and_grad(lambda p: _continuous_law(p, True))
TIMES = [0.0, 1.0, 2.0, 5.0, 9.0, 30.0, 1e4]


def _ad_and_central_difference(evaluate, p0, rel_step, ts):
    p0 = np.asarray(p0, dtype=float)
    steps = rel_step * np.where(p0 == 0.0, 1.0, np.abs(p0))
    sets = [p0] + [p0 + sign * steps[i] * np.eye(p0.size)[i] for i in range(p0.size) for sign in (1, -1)]
    values, grads = evaluate(np.stack(sets), ts)
    return grads[:, 0], (values[:, 1::2] - values[:, 2::2]) / (2 * steps)


def test_flip_gradients_finite_including_flip_at_t0():
    # dwell 0: the first flip starts at t = 0; dwell 100 s: t = 0 is inside a dwell.
    values, grads = _FLIP([[0.0, 0.2, 2.0], [100.0, 0.2, 2.0]], TIMES)
    assert np.all(np.isfinite(values)) and np.all(np.isfinite(grads))
    # Without a dwell the timing matters at once: at t = 2 s, rate and ramp move the gimbal.
    assert abs(grads[2, 0, 1]) > 0.1 and abs(grads[2, 0, 2]) > 0.01
    # Inside the first dwell nothing depends on anything.
    np.testing.assert_array_equal(grads[:5, 1], 0.0)


def test_continuous_gradients_finite_including_zero_rate():
    # (A reversal law needs a non-zero rate: its period is turn / rate.)
    for evaluate, sets in ((_ONE_WAY, [[0.0, 2.0], [0.1, 2.0]]), (_REVERSAL, [[0.1, 2.0]])):
        values, grads = evaluate(sets, TIMES)
        assert np.all(np.isfinite(values)) and np.all(np.isfinite(grads))


def test_one_way_gradient_is_the_closed_form():
    """After the ramp, theta = rate (t - ramp / 2), omega_z = rate, omegadot = 0. With the
    objective sin(theta) + theta + sum(W * R_z(theta)) + omega_z (W = 1..9 row-major):
    d/d rate = (cos theta + 1 + 2 cos theta - 6 sin theta) (t - ramp / 2) + 1,
    d/d ramp = -(cos theta + 1 + 2 cos theta - 6 sin theta) rate / 2."""
    t = 10.0
    _, grads = _ONE_WAY([[0.0, 2.0], [0.1, 2.0]], [t])
    for k, rate in enumerate((0.0, 0.1)):
        theta = rate * (t - 1.0)
        k_theta = 1.0 + 3.0 * math.cos(theta) - 6.0 * math.sin(theta)
        assert grads[0, k, 0] == pytest.approx(k_theta * (t - 1.0) + 1.0, rel=1e-13)
        assert grads[0, k, 1] == pytest.approx(-k_theta * rate / 2.0, rel=1e-13, abs=1e-300)
    assert grads[0, 0, 1] == 0.0  # at zero rate the ramp moves nothing


def test_flip_gradient_matches_central_difference():
    """At times inside flips, where dwell, rate and ramp all move the gimbals."""
    ad, fd = _ad_and_central_difference(_FLIP, [10.0, 0.2, 2.0], 1e-5, [45.0, 62.5, 140.0])
    np.testing.assert_allclose(ad, fd, rtol=1e-6, atol=1e-7)
    assert np.all(np.abs(ad) > 1e-3)


@pytest.mark.parametrize("reversal", [False, True])
def test_continuous_gradient_matches_central_difference(reversal):
    evaluate, p0 = (_REVERSAL, [0.1, 2.0]) if reversal else (_ONE_WAY, [0.0, 2.0])
    ad, fd = _ad_and_central_difference(evaluate, p0, 1e-6, [0.7, 1.5, 70.0])
    np.testing.assert_allclose(ad, fd, rtol=1e-6, atol=1e-8)
    assert np.all(np.abs(ad[:, 0]) > 0.1)  # the rate matters at every one of these times


# --- library overrides and validation --------------------------------------------------------


@pytest.mark.parametrize(
    "name, params, period_s",
    [
        ("1axis-4pos", {"dwell_s": 120.0}, 4 * 120.0 + (18 + 9 + 18 + 9) + 4 * 2.0),
        ("1axis-4pos", {"flip_rate_dps": 20.0}, 4 * 300.0 + (9 + 4.5 + 9 + 4.5) + 4 * 2.0),
        ("1axis-4pos", {"ramp_s": 1.0, "dwell_s": 0.0}, (18 + 9 + 18 + 9) + 4 * 1.0),
        ("2axis-8pos", {"dwell_s": 60.0}, 8 * (60.0 + 18.0 + 2.0)),
        ("2axis-16pos", {"dwell_s": 100.0}, 16 * (100.0 + 18.0 + 2.0)),
        ("2axis-16pos-improved", {}, 16 * (180.0 + 18.0 + 2.0)),
        ("2axis-5min", {"flip_interval_s": 200.0}, 8 * 200.0),
        ("1axis-reversal", {"rate_dps": 12.0}, 2 * (30.0 + 2.0)),
        ("1axis-reversal", {"turn_deg": 720.0, "ramp_s": 4.0}, 2 * (120.0 + 4.0)),
    ],
)
def test_get_overrides_change_the_period_by_closed_form(name, params, period_s):
    assert float(laws.get(name, **params).period_s) == pytest.approx(period_s, rel=1e-13)


def test_get_does_not_mutate_defaults():
    laws.get("1axis-4pos", dwell_s=10.0)
    assert laws.defaults("1axis-4pos")["dwell_s"] == 300.0
    d = laws.defaults("1axis-4pos")
    d["dwell_s"] = 1.0
    assert laws.defaults("1axis-4pos")["dwell_s"] == 300.0


@pytest.mark.parametrize(
    "name, params, match",
    [
        ("no-such-law", {}, "name"),
        ("1axis-4pos", {"rate_dps": 1.0}, "rate_dps"),
        ("none", {"dwell_s": 1.0}, "dwell_s"),
        ("1axis-4pos", {"dwell_s": -1.0}, "dwell_s"),
        ("1axis-4pos", {"dwell_s": math.inf}, "dwell_s"),
        ("1axis-4pos", {"flip_rate_dps": 0.0}, "flip_rate_dps"),
        ("2axis-16pos", {"ramp_s": -2.0}, "ramp_s"),
        ("2axis-5min", {"flip_interval_s": 15.0}, "flip_interval_s"),
        ("1axis-continuous", {"rate_dps": 0.0}, "rate_dps"),
        ("1axis-reversal", {"rate_dps": math.nan}, "rate_dps"),
        ("2axis-continuous", {"rate_dps": (4.5, 0.0)}, "rate_dps"),
        ("2axis-continuous", {"rate_dps": (1.0, 2.0, 3.0)}, "rate_dps"),
        ("1axis-reversal", {"turn_deg": 0.0}, "turn_deg"),
    ],
)
def test_get_rejects_bad_input_naming_the_argument(name, params, match):
    with pytest.raises(ValueError, match=match):
        laws.get(name, **params)


def test_law_constructors_validate_their_structure():
    ok = {"step_angles_rad": jnp.asarray([math.pi]), "dwell_s": jnp.asarray(1.0),
          "flip_rate_rps": jnp.asarray(0.1), "ramp_s": jnp.asarray(1.0)}  # fmt: skip
    with pytest.raises(ValueError, match="axes"):
        FlipSequence(axes=("z", "z"), step_axes=(0,), **ok)
    with pytest.raises(ValueError, match="axes"):
        FlipSequence(axes=("w",), step_axes=(0,), **ok)
    with pytest.raises(ValueError, match="step_axes"):
        FlipSequence(axes=("z",), step_axes=(1,), **ok)
    with pytest.raises(ValueError, match="step_angles_rad"):
        FlipSequence(axes=("z",), step_axes=(0, 0), **ok)
    with pytest.raises(ValueError, match="rate_rps"):
        ContinuousRotation(axes=("x", "z"), rate_rps=jnp.asarray([0.1]), ramp_s=jnp.asarray(1.0),
                           turn_rad=jnp.asarray(1.0), reversal=False)  # fmt: skip
    with pytest.raises(ValueError, match="axes"):
        ContinuousRotation(axes=(), rate_rps=jnp.zeros(0), ramp_s=jnp.asarray(1.0),
                           turn_rad=jnp.asarray(1.0), reversal=False)  # fmt: skip


_call = eqx.filter_jit(lambda law, t: law(t))


@pytest.mark.parametrize("name", ["2axis-16pos", "1axis-reversal"])
def test_vmap_equals_a_python_loop(name):
    law = _short(name)
    ts = [0.0, 3.3, 17.0, 61.9, 250.0]
    stacked = _trajectory(law, ts)
    for k, t in enumerate(ts):
        one = _call(law, jnp.asarray(t))  # one time, no vmap
        for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(stacked)):
            np.testing.assert_allclose(b[k], a, rtol=1e-14, atol=1e-15)


def test_tri_axis_chain_rates_match_finite_differences():
    """A three-gimbal chain (x outer, y middle, z inner) turning all gimbals at once."""
    law = ContinuousRotation(
        axes=("x", "y", "z"), rate_rps=jnp.array([3.0, -4.0, 5.0]) * DEG, ramp_s=jnp.asarray(2.0),
        turn_rad=jnp.asarray(math.pi), reversal=True,
    )  # fmt: skip
    ts = np.array([0.7, 13.1, 47.9, 95.3])
    minus, mid, plus = (_trajectory(law, ts + d) for d in (-H, 0.0, H))
    for i, t in enumerate(ts):
        theta = mid.angles_rad[i]
        by_hand = _rot_np("x", theta[0]) @ _rot_np("y", theta[1]) @ _rot_np("z", theta[2])
        np.testing.assert_allclose(mid.C_sb[i], by_hand, atol=1e-12)
        c_dot = (plus.C_sb[i] - minus.C_sb[i]) / (2 * H)
        np.testing.assert_allclose(mid.C_sb[i].T @ c_dot, _skew_np(mid.omega_bs_s_rps[i]), atol=1e-7)
        w_dot = (plus.omega_bs_s_rps[i] - minus.omega_bs_s_rps[i]) / (2 * H)
        np.testing.assert_allclose(mid.omegadot_bs_s_rps2[i], w_dot, atol=1e-7)


# --- written-out jets against forward-mode differentiation --------------------------------


def _forward_mode_jets(law, t):
    """The base class's angle jets: forward-mode differentiation of ``angles_rad`` in time."""
    return laws.AbstractRotationLaw.angle_jets(law, jnp.asarray(t))


@pytest.mark.parametrize(
    "name", ["1axis-4pos", "2axis-16pos", "2axis-5min", "1axis-continuous", "1axis-reversal",
             "2axis-continuous", "2axis-designed-ship"],
)  # fmt: skip
def test_written_out_angle_jets_equal_forward_mode(name):
    law = _short(name)
    ts = jnp.asarray(np.linspace(0.0, 2.3 * _horizon_s(law), 400))
    ours = jax.jit(jax.vmap(law.angle_jets))(ts)
    ref = jax.jit(jax.vmap(lambda t: _forward_mode_jets(law, t)))(ts)
    for a, b, scale in zip(ours, ref, (1.0, 0.1, 0.01)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-13 * scale)
    assert np.max(np.abs(np.asarray(ref[2]))) > 1e-3  # the grid sees the gimbals accelerate


def test_designed_flips_train_through_the_written_out_jets():
    """The derivative of a designed law's rate in its raw parameters: the written-out jets
    against forward mode through ``angles_rad``."""
    law = laws.DesignedFlips.from_flips(laws.get("2axis-16pos", dwell_s=12.0))
    ts = jnp.asarray(np.linspace(1.0, 250.0, 300))
    params, static = eqx.partition(law, laws.trainable(law))

    def total(p, jets):
        m = eqx.combine(p, static)
        return jnp.sum(jax.vmap(lambda t: sum(jnp.sum(x * x) for x in jets(m, t)))(ts))

    ours = jax.grad(total)(params, lambda m, t: m.angle_jets(t))
    ref = jax.grad(total)(params, _forward_mode_jets)
    for a, b in zip(jax.tree.leaves(ours), jax.tree.leaves(ref)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-10)


def test_a_sequence_at_the_move_under_way_is_the_sum_over_every_move():
    """``sequence_jets`` looks up the one move under way; summing every move's profile (done
    moves give their angle, waiting ones nothing) gives the same, at slot ends too."""
    from rotopt.laws.profile import move_duration_s, move_jets, sequence_jets

    rng = np.random.default_rng(3)
    n, n_axes = 7, 2
    onehot = np.eye(n_axes)[rng.integers(0, n_axes, n)]
    deltas = rng.uniform(-3.0, 3.0, n)
    rate, ramp, dwell = 0.15, 2.0, rng.uniform(1.0, 9.0, n)
    slot = dwell + np.asarray(move_duration_s(deltas, rate, ramp))
    ends = np.cumsum(slot)
    ts = np.concatenate([rng.uniform(0.0, 3.0 * ends[-1], 300), ends, ends[-1] + ends, [0.0]])
    got = jax.vmap(lambda t: sequence_jets(t, jnp.asarray(onehot), jnp.asarray(deltas), rate, ramp,
                                           jnp.asarray(dwell), n_axes))(jnp.asarray(ts))  # fmt: skip
    for i, t in enumerate(ts):
        cycles = math.floor(t / ends[-1])
        t_in = t - cycles * ends[-1]
        per_move = [np.asarray(x) for x in move_jets(t_in - (ends - slot + dwell), deltas, rate, ramp)]
        want = [cycles * deltas @ onehot + per_move[0] @ onehot, per_move[1] @ onehot, per_move[2] @ onehot]
        for k in range(3):
            np.testing.assert_allclose(np.asarray(got[k][i]), want[k], atol=1e-11)


def test_chain_kinematics_match_forward_mode_on_tilted_axes():
    """omega and its derivative written out, against vee(C^T dC/dt) by forward mode, for a
    three-gimbal chain with tilted axes and every gimbal moving."""
    rng = np.random.default_rng(5)
    vecs = rng.normal(size=(3, 3))
    vecs = jnp.asarray(vecs / np.linalg.norm(vecs, axis=1, keepdims=True))
    coef = jnp.asarray(rng.normal(size=(3, 3)))  # theta_k(t) = c0 + c1 t + c2 t^2

    def theta(t):
        return coef[:, 0] + coef[:, 1] * t + coef[:, 2] * t * t

    def omega_fm(t):
        c, c_dot = jax.jvp(lambda tt: laws.chain_dcm(vecs, theta(tt)), (t,), (1.0,))
        m = c.T @ c_dot
        return jnp.stack([m[2, 1], m[0, 2], m[1, 0]])

    for t in (0.0, 0.37, 1.9):
        t = jnp.asarray(t)
        rates = coef[:, 1] + 2.0 * coef[:, 2] * t
        c, w, w_dot = laws.chain_kinematics(vecs, theta(t), rates, 2.0 * coef[:, 2])
        w_ref, w_dot_ref = jax.jvp(omega_fm, (t,), (1.0,))
        np.testing.assert_allclose(np.asarray(c), np.asarray(laws.chain_dcm(vecs, theta(t))), atol=1e-15)
        np.testing.assert_allclose(np.asarray(w), np.asarray(w_ref), atol=1e-13)
        np.testing.assert_allclose(np.asarray(w_dot), np.asarray(w_dot_ref), atol=1e-12)


# --- the engines' grid evaluation ------------------------------------------------------------------
GRID_LAWS = ("2axis-16pos", "1axis-reversal", "2axis-continuous", "none", "designed", "tilted", "sampled")


def _grid_laws():
    flips = laws.get("2axis-16pos", dwell_s=5.0)
    out = {name: _short(name) for name in GRID_LAWS[:4]}
    out["designed"] = DesignedFlips.from_flips(laws.get("2axis-8pos", dwell_s=12.0))
    out["tilted"] = MisalignedGimbals(flips, jnp.asarray([[2e-3, -1e-3], [5e-4, 3e-3]]))
    out["sampled"] = laws.sample(flips, duration_s=40.0, dt_s=1.0)
    return out


@pytest.mark.parametrize("name", GRID_LAWS)
def test_grid_states_are_the_laws_states(name):
    """The engines' path (jets, then the sines and cosines, each computed once for the grid)
    gives the states of the law called at each time, and the same derivatives in its parameters."""
    law = _grid_laws()[name]
    ts = jnp.linspace(0.0, 80.0, 401)
    got = eqx.filter_jit(grid_states)(law, ts)
    want = _vmapped(law, ts)
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0.0, atol=1e-14)
    if name == "tilted":  # flips and a traced chain

        def loss(fn, law):
            g = fn(law, ts)
            return jnp.sum(g.C_sb[:, 0, 1] * g.omega_bs_s_rps[:, 2]) + jnp.sum(g.omegadot_bs_s_rps2**2)

        per_time = jax.vmap(lambda law, t: law(t), in_axes=(None, 0))
        d_got, d_want = (eqx.filter_jit(eqx.filter_grad(functools.partial(loss, fn)))(law)
                         for fn in (grid_states, per_time))  # fmt: skip
        for a, b in zip(jax.tree.leaves(d_got), jax.tree.leaves(d_want), strict=True):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-14)


def test_grid_states_under_vmap_over_laws():
    dwells = jnp.asarray([3.0, 5.0, 8.0])
    ts = jnp.linspace(0.0, 120.0, 241)

    base = laws.get("2axis-8pos")

    def one(dwell):
        return grid_states(eqx.tree_at(lambda m: m.dwell_s, base, dwell), ts).C_sb

    got = jax.jit(jax.vmap(one))(dwells)
    for i, d in enumerate(np.asarray(dwells)):
        want = _vmapped(laws.get("2axis-8pos", dwell_s=float(d)), ts).C_sb
        np.testing.assert_allclose(np.asarray(got[i]), np.asarray(want), rtol=0.0, atol=1e-14)
