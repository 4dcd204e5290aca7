"""Smooth gimbal moves: the building block of every flip and every reversal.

A move turns one gimbal by ``delta_rad`` with a trapezoidal rate profile whose ramps are
raised-cosine in acceleration: the rate rises from 0 to ``rate_rps`` in ``ramp_s``, holds,
and falls back to 0 in ``ramp_s``. Angle, rate and acceleration are continuous, so the
gimbal angle is a twice-differentiable function of time and of the move's parameters.
Duration of a move: ``|delta| / rate + ramp``.
"""

import jax.numpy as jnp

_TWO_PI = 2.0 * jnp.pi


def ramp_integral(u):
    """Integral of the smooth unit step ``s(u) = u - sin(2 pi u) / (2 pi)`` on [0, 1], from 0 to ``u``.

    Zero for ``u <= 0`` and ``u - 1/2`` for ``u >= 1``.
    """
    uc = jnp.clip(u, 0.0, 1.0)
    inside = uc**2 / 2.0 + (jnp.cos(_TWO_PI * uc) - 1.0) / _TWO_PI**2
    return inside + jnp.maximum(u - 1.0, 0.0)


def move_duration_s(delta_rad, rate_rps, ramp_s):
    """Duration of a move, s."""
    return jnp.abs(delta_rad) / rate_rps + ramp_s


def move_angle_rad(tau_s, delta_rad, rate_rps, ramp_s):
    """Angle turned ``tau_s`` seconds after a move started (0 before, ``delta_rad`` after)."""
    cruise_s = jnp.abs(delta_rad) / rate_rps
    up = ramp_integral(tau_s / ramp_s)
    down = ramp_integral((tau_s - cruise_s) / ramp_s)
    return jnp.sign(delta_rad) * rate_rps * ramp_s * (up - down)


def sequence_angles_rad(t, axis_onehot, deltas_rad, rate_rps, ramp_s, dwell_s, n_axes):
    """Angles of a periodic sequence of moves, each preceded by a dwell.

    Args:
        t: time, s (scalar).
        axis_onehot: ``(n_steps, n_axes)`` which gimbal each step turns.
        deltas_rad: ``(n_steps,)`` signed angle of each step.
        rate_rps, ramp_s, dwell_s: peak rate (rad/s), ramp time (s) and dwell before each
            move (s); scalars or ``(n_steps,)``.
        n_axes: number of gimbal axes.

    Returns:
        ``(n_axes,)`` gimbal angles, rad. The sequence repeats with period
        ``sum(dwell + duration)``; each repetition adds the net angle of one cycle.
    """
    n_steps = deltas_rad.shape[0]
    rate = jnp.broadcast_to(rate_rps, (n_steps,))
    ramp = jnp.broadcast_to(ramp_s, (n_steps,))
    dwell = jnp.broadcast_to(dwell_s, (n_steps,))
    slot = dwell + move_duration_s(deltas_rad, rate, ramp)
    period = jnp.sum(slot)
    move_start = jnp.cumsum(slot) - slot + dwell
    n_cycles = jnp.floor(t / period)
    t_in = t - n_cycles * period
    turned = move_angle_rad(t_in - move_start, deltas_rad, rate, ramp)
    net = deltas_rad @ axis_onehot
    return n_cycles * net + turned @ axis_onehot + jnp.zeros(n_axes)
