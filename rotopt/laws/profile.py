"""Smooth gimbal moves: the building block of every flip and every reversal.

A move turns one gimbal by ``delta_rad`` with a trapezoidal rate profile whose ramps are
raised-cosine in acceleration: the rate rises from 0 to ``rate_rps`` in ``ramp_s``, holds,
and falls back to 0 in ``ramp_s``. Angle, rate and acceleration are continuous, so the
gimbal angle is a twice-differentiable function of time and of the move's parameters.
Duration of a move: ``|delta| / rate + ramp``.

The angle, rate and acceleration are written out (:func:`move_jets`), and a sequence of moves
is evaluated at the one move under way (:func:`sequence_jets`): the moves before it are done,
the ones after it have not begun. That is the same function of time and parameters as the sum
over every move, at a cost that does not grow with the number of moves.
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


def unit_step(u):
    """The smooth unit step ``s(u) = u - sin(2 pi u) / (2 pi)`` on [0, 1]: 0 below, 1 above
    (the derivative of :func:`ramp_integral`)."""
    uc = jnp.clip(u, 0.0, 1.0)
    return uc - jnp.sin(_TWO_PI * uc) / _TWO_PI


def unit_step_slope(u):
    """``ds/du = 1 - cos(2 pi u)`` on [0, 1], 0 outside (the raised-cosine acceleration)."""
    return 1.0 - jnp.cos(_TWO_PI * jnp.clip(u, 0.0, 1.0))


def move_duration_s(delta_rad, rate_rps, ramp_s):
    """Duration of a move, s."""
    return jnp.abs(delta_rad) / rate_rps + ramp_s


def move_jets(tau_s, delta_rad, rate_rps, ramp_s):
    """Angle (rad; 0 before the move, ``delta_rad`` after), rate (rad/s) and acceleration
    (rad/s^2) of a move ``tau_s`` seconds after it started."""
    cruise_s = jnp.abs(delta_rad) / rate_rps
    up, down = tau_s / ramp_s, (tau_s - cruise_s) / ramp_s
    signed_rate = jnp.sign(delta_rad) * rate_rps
    angle = signed_rate * ramp_s * (ramp_integral(up) - ramp_integral(down))
    rate = signed_rate * (unit_step(up) - unit_step(down))
    accel = signed_rate / ramp_s * (unit_step_slope(up) - unit_step_slope(down))
    return angle, rate, accel


def sequence_jets(t, axis_onehot, deltas_rad, rate_rps, ramp_s, dwell_s, n_axes):
    """Angles of a periodic sequence of moves, each preceded by a dwell, with their first two
    time derivatives.

    Args:
        t: time, s (scalar).
        axis_onehot: ``(n_steps, n_axes)`` which gimbal each step turns.
        deltas_rad: ``(n_steps,)`` signed angle of each step.
        rate_rps, ramp_s, dwell_s: peak rate (rad/s), ramp time (s) and dwell before each
            move (s); scalars or ``(n_steps,)``.
        n_axes: number of gimbal axes.

    Returns:
        ``(angles, rates, accels)``, each ``(n_axes,)``: gimbal angles (rad), rates (rad/s) and
        accelerations (rad/s^2). The sequence repeats with period ``sum(dwell + duration)``;
        each repetition adds the net angle of one cycle.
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
    # The slot under way (a time on a slot's end belongs to the next); rounding that puts t_in
    # on the period's end or just below 0 lands on a finished last move or a waiting first one.
    j = jnp.clip(jnp.sum(t_in >= jnp.cumsum(slot)), 0, n_steps - 1)
    angle, rate_j, accel_j = move_jets(t_in - move_start[j], deltas_rad[j], rate[j], ramp[j])
    steps = deltas_rad[:, None] * axis_onehot
    done = jnp.cumsum(steps, axis=0)[j] - steps[j]
    axis = axis_onehot[j]
    zero = jnp.zeros(n_axes)
    return (
        n_cycles * jnp.sum(steps, axis=0) + done + angle * axis + zero,
        rate_j * axis + zero,
        accel_j * axis + zero,
    )
