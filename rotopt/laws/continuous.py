"""Continuous rotation, one way or with reversal, independently on each gimbal axis."""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from rotopt.laws.base import AbstractRotationLaw, check_axes
from rotopt.laws.profile import ramp_integral, sequence_jets, unit_step, unit_step_slope


class ContinuousRotation(AbstractRotationLaw):
    """Each gimbal turns continuously at its own rate.

    One way (``reversal=False``): gimbal ``k`` accelerates smoothly over ``ramp_s`` from rest
    at ``t = 0`` and then turns at ``rate_rps[k]`` forever. With reversal it turns by
    ``turn_rad`` (default one full turn) at ``rate_rps[k]``, stops, turns back by the same
    angle, and repeats; every reversal ramps the rate down and up over ``ramp_s``.

    Attributes:
        axes: gimbal chain, outermost first; static.
        rate_rps: ``(n_axes,)`` signed cruise rates, rad/s.
        ramp_s: ramp time of each start or reversal, s.
        turn_rad: angle turned between reversals, rad (ignored one way).
        reversal: whether the direction reverses; static.
    """

    axes: tuple[str, ...] = eqx.field(static=True)
    rate_rps: Float[Array, " axes"]
    ramp_s: Float[Array, ""]
    turn_rad: Float[Array, ""]
    reversal: bool = eqx.field(static=True)

    def __check_init__(self):
        check_axes(self.axes)
        if not self.axes:
            raise ValueError("axes: continuous rotation needs at least one gimbal axis")
        if jnp.shape(self.rate_rps) != (len(self.axes),):
            raise ValueError(
                f"rate_rps: expected shape ({len(self.axes)},), one rate per gimbal axis, got "
                f"{jnp.shape(self.rate_rps)}"
            )

    def _one_axis(self, t, rate):
        if not self.reversal:
            # The first half of a move that never ends: smooth in the rate, also at rate 0.
            u = t / self.ramp_s
            return (
                rate * self.ramp_s * ramp_integral(u),
                rate * unit_step(u),
                rate / self.ramp_s * unit_step_slope(u),
            )
        speed = jnp.abs(rate)
        deltas = jnp.sign(rate) * jnp.stack([self.turn_rad, -self.turn_rad])
        onehot = jnp.ones((2, 1))
        return tuple(j[0] for j in sequence_jets(t, onehot, deltas, speed, self.ramp_s, 0.0, 1))

    def angles_rad(self, t):
        return self.angle_jets(t)[0]

    def angle_jets(self, t):
        return jax.vmap(self._one_axis, in_axes=(None, 0))(t, self.rate_rps)

    @property
    def first_turn_s(self):
        turn = self.turn_rad if self.reversal else 2.0 * jnp.pi
        return jnp.max(turn / jnp.abs(self.rate_rps) + self.ramp_s)

    @property
    def period_s(self):
        if not self.reversal:
            return jnp.inf
        # Each gimbal repeats on its own; the law as a whole only when they all agree.
        per_axis = 2.0 * (self.turn_rad / jnp.abs(self.rate_rps) + self.ramp_s)
        return jnp.where(jnp.all(per_axis == per_axis[0]), per_axis[0], jnp.inf)
