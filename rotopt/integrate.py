"""Fixed-step time stepping shared by the engines: RK4 on pytrees, and a saving scan.

The engines' right-hand sides depend on time only through the kinematics at the RK4 stage
times ``t, t + dt/2, t + dt``; :func:`rk4_step` takes the right-hand side as a function of the
stage index (0, 1, 1, 2), so those kinematics are evaluated once per stage time, batched.

The saving scan runs ``n_saves`` chunks of ``save_every`` steps; each chunk is rematerialized
under reverse-mode differentiation (``jax.checkpoint``), so a gradient through a 24 h run
stores one carry per saved point instead of every intermediate of every step.
"""

import math

import jax
import jax.numpy as jnp


def _axpy(a, x, y):
    return jax.tree.map(lambda xi, yi: yi + a * xi, x, y)


STAGE_FRACTIONS = (0.0, 0.5, 1.0)
"""Stage times of a step, as fractions of ``dt``."""


def rk4_step(rhs, y, dt):
    """One classic Runge-Kutta step of ``dy/dt = rhs(stage, y)`` for a pytree ``y``.

    ``rhs(stage, y)`` evaluates the right-hand side at stage time ``STAGE_FRACTIONS[stage]``.
    """
    k1 = rhs(0, y)
    k2 = rhs(1, _axpy(dt / 2, k1, y))
    k3 = rhs(1, _axpy(dt / 2, k2, y))
    k4 = rhs(2, _axpy(dt, k3, y))
    return jax.tree.map(
        lambda yi, a, b, c, d: yi + dt / 6 * (a + 2 * b + 2 * c + d), y, k1, k2, k3, k4
    )


def scan_saved(step, carry0, n_saves, save_every, save):
    """Apply ``carry = step(k, carry)`` for ``k = 0 .. n_saves * save_every - 1``.

    Returns ``save(carry)`` stacked at the start and after every ``save_every`` steps
    (``n_saves + 1`` entries) and the final carry.
    """

    @jax.checkpoint
    def chunk(carry, i):
        def inner(c, j):
            return step(i * save_every + j, c), None

        carry, _ = jax.lax.scan(inner, carry, jnp.arange(save_every))
        return carry, save(carry)

    final, saved = jax.lax.scan(chunk, carry0, jnp.arange(n_saves))
    first = save(carry0)
    stacked = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b], axis=0), first, saved)
    return stacked, final


def time_grid(duration_s, dt_s, save_dt_s=None):
    """Validate a horizon and return ``(n_saves, save_every)`` as Python ints.

    ``duration_s`` must be a whole multiple of ``save_dt_s`` and ``save_dt_s`` of ``dt_s``, to
    a relative 1e-9 (float rounding); anything further off the grid is refused, not rounded."""
    for name, value in (("duration_s", duration_s), ("dt_s", dt_s)):
        if isinstance(value, jax.core.Tracer):
            raise ValueError(f"{name}: must be a concrete number of seconds (it sets array shapes)")
        if not (math.isfinite(float(value)) and float(value) > 0.0):
            raise ValueError(f"{name}: must be a finite positive number of seconds, got {value!r}")
    save_dt_s = dt_s if save_dt_s is None else save_dt_s
    if not (math.isfinite(float(save_dt_s)) and float(save_dt_s) > 0.0):
        raise ValueError(f"save_dt_s: must be a finite positive number of seconds, got {save_dt_s!r}")
    save_every = round(float(save_dt_s) / float(dt_s))
    if save_every < 1 or abs(save_every * float(dt_s) - float(save_dt_s)) > 1e-9 * float(save_dt_s):
        raise ValueError(
            f"save_dt_s: must be a whole multiple of dt_s={dt_s} s, got {save_dt_s} s"
        )
    n_saves = round(float(duration_s) / float(save_dt_s))
    # Only float rounding is forgiven: a horizon off the grid by more is an error, not rounded.
    if n_saves < 1 or abs(n_saves * float(save_dt_s) - float(duration_s)) > 1e-9 * float(duration_s):
        raise ValueError(
            f"duration_s: must be a whole multiple of save_dt_s={save_dt_s} s, got {duration_s} s"
        )
    return n_saves, save_every
