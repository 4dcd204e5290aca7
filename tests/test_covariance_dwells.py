"""The covariance on a fixed base composes the steps of a dwell: one step's map repeated by
squaring must give what stepping gives, the still blocks must be exactly the dwells, and a
moving base must never take that path."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rotopt
from rotopt import laws, motion
from rotopt.expected_error import _apply, _is_still, _power
from rotopt.kinematics import grid_kinematics

PRIOR = rotopt.imu.grade("navigation")
SITE = motion.Stationary(lat_deg=58.0, heading_deg=30.0)


def _random_step(key, p=5):
    """A step map with the structure of the kernel's: transitions near the identity, symmetric
    positive noise blocks, bias decays below 1."""
    k = iter(jax.random.split(key, 16))

    def near_eye(n):
        return jnp.eye(n) + 0.05 * jax.random.normal(next(k), (n, n))

    def spd(n):
        a = 0.1 * jax.random.normal(next(k), (n, n))
        return a @ a.T

    def bias():
        x, xb = 0.05 * jax.random.normal(next(k), (9, 6)), 0.01 * jax.random.normal(next(k), (9, 6))
        d, q_bb = 1.0 - 0.01 * jax.random.uniform(next(k), (6,)), 0.01 * jax.random.uniform(next(k), (6,))
        return x, d, spd(9), xb, q_bb

    return (near_eye(9), 0.1 * jax.random.normal(next(k), (9, p)), spd(9), bias(), bias())


@pytest.mark.parametrize("k", [1, 2, 7, 20, 60])
def test_a_composed_power_is_the_step_applied_k_times(k):
    step = _random_step(jax.random.key(k))
    state = _apply(_apply((jnp.zeros((9, 5)), jnp.zeros((9, 9)), (jnp.zeros((9, 9)), jnp.zeros((9, 6)),
                                                                 jnp.ones(6)),
                           (jnp.zeros((9, 9)), jnp.zeros((9, 6)), jnp.zeros(6))), step), step)  # fmt: skip
    want = state
    for _ in range(k):
        want = _apply(want, step)
    got = _apply(state, _power(step, k))
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12 * float(jnp.abs(b).max()))


@eqx.filter_jit
def _still(law, base, k0):
    kin, _ = grid_kinematics(base, law, base.initial_position, k0, 20, 1.0)
    return _is_still(kin)


def _block_is_still(law, base, t0_s):
    """Whether the 20 one-second steps from ``t0_s`` are a still block."""
    return bool(_still(law, base, jnp.asarray(round(t0_s))))


def test_still_blocks_are_the_dwells():
    law = laws.get("2axis-16pos")  # 180 s dwells, 20 s flips: the first flip is at 180-200 s
    assert _block_is_still(law, SITE, 0.0) and _block_is_still(law, SITE, 160.0)
    assert not _block_is_still(law, SITE, 170.0)  # the flip starts inside this block
    assert not _block_is_still(law, SITE, 190.0) and not _block_is_still(law, SITE, 199.0)
    assert _block_is_still(law, SITE, 200.0)
    assert not _block_is_still(laws.get("2axis-continuous"), SITE, 500.0)
    ship = motion.Ship(lat_deg=58.0, speed_kn=0.0)  # not moving over ground, but rolling
    assert not _block_is_still(laws.get("none"), ship, 0.0)


@pytest.mark.parametrize("name", ["2axis-16pos", "none"])
def test_dwell_composition_gives_the_stepped_covariance(name):
    """Blocks of 20 steps (dwells composed) against blocks of one step (every step stepped):
    every budget term to 1e-10 over 2 h with 60 s dwells, saved every 10 min."""
    law = laws.get(name, dwell_s=60.0) if name != "none" else laws.get(name)
    kw = dict(duration_s=7200.0, dt_s=1.0, save_dt_s=600.0)
    composed = rotopt.covariance(law, PRIOR, SITE, **kw)
    stepped = rotopt.covariance(law, PRIOR, SITE, block_steps=1, **kw)
    np.testing.assert_allclose(composed.horizontal_rms_m, stepped.horizontal_rms_m, rtol=1e-10)
    np.testing.assert_allclose(composed.attitude_std_rad, stepped.attitude_std_rad, rtol=1e-10)
    for term, series in stepped.term_horizontal_rms_m.items():
        np.testing.assert_allclose(composed.term_horizontal_rms_m[term], series, rtol=1e-9, atol=1e-9)
    assert float(composed.horizontal_rms_m[-1]) > 100.0


def test_saves_inside_a_composed_block():
    """Saved every 5 s inside 20-step blocks: each save of a still block is the composed map of
    5 steps applied once more; the same series as saving from blocks of one step."""
    law = laws.get("1axis-4pos", dwell_s=40.0)
    kw = dict(duration_s=600.0, dt_s=1.0, save_dt_s=5.0)
    composed = rotopt.covariance(law, PRIOR, SITE, **kw)
    stepped = rotopt.covariance(law, PRIOR, SITE, block_steps=1, **kw)
    assert composed.horizontal_rms_m.shape == (121,)
    np.testing.assert_allclose(composed.horizontal_rms_m, stepped.horizontal_rms_m, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(composed.velocity_std_mps, stepped.velocity_std_mps, rtol=1e-10, atol=1e-15)
