"""A law given by its gimbal states on a uniform time grid: one compiled kernel for many laws.

The engines (:func:`rotopt.covariance`, :func:`rotopt.propagate`) are compiled once per law
*family and structure*: a flip sequence of 16 steps and one of 8 are different programs, and
compiling the 24 h covariance takes seconds. :func:`sample` evaluates a law once, vectorized, on
the points the engines will ask for (the RK4 stage times ``k dt / 2`` of a step ``dt``) and
returns a :class:`SampledLaw`: the same gimbal states as data. The engines read of it only its
:class:`StateTable` (:func:`engine_law`): the DCMs, rates and accelerations, not the chain or the
angles, so every sampled law on the same grid, whatever its gimbals, has the same structure and
shapes there, and the engines compile once for all of them (``rotopt compare`` runs its 14
laws with gimbals through one compiled covariance and one propagation).

On the grid points a sampled law returns exactly the states the law computes there; between
them it interpolates linearly (a DCM so interpolated is not orthonormal to second order in the
spacing: use a sampled law only on its own grid). Outside ``[0, duration_s]`` it holds the end
values. It is differentiable in the sampled states, not in the original law's parameters
through time: design with the law itself.
"""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from rotopt.integrate import time_grid
from rotopt.laws.base import AbstractRotationLaw, GimbalState, grid_states


def _interpolate(spacing_s, t, table):
    n = table.shape[0]
    u = jnp.clip(jnp.asarray(t, dtype=float) / spacing_s, 0.0, n - 1.0)
    i = jnp.clip(jnp.floor(u).astype(int), 0, n - 2)
    w = u - i.astype(float)
    return table[i] * (1.0 - w) + table[i + 1] * w


class StateTable(eqx.Module):
    """What the engines read of a :class:`SampledLaw`: its gimbal states every ``spacing_s``,
    without the chain or the angles (its :class:`GimbalState` holds no angles, shape ``(0,)``).

    Attributes: as the same-named ones of :class:`SampledLaw`.
    """

    spacing_s: Float[Array, ""]
    C_sb: Float[Array, "points 3 3"]
    omega_bs_s_rps: Float[Array, "points 3"]
    omegadot_bs_s_rps2: Float[Array, "points 3"]

    def __call__(self, t) -> GimbalState:
        def at(table):
            return _interpolate(self.spacing_s, t, table)

        return GimbalState(jnp.zeros(0), at(self.C_sb), at(self.omega_bs_s_rps), at(self.omegadot_bs_s_rps2))


class SampledLaw(AbstractRotationLaw):
    """Gimbal states of a law tabulated every ``spacing_s`` from ``t = 0``.

    Attributes:
        axes: gimbal chain of the sampled law, outermost first; static.
        spacing_s: grid spacing, s.
        angles: ``(N, n_axes)`` gimbal angles, rad.
        C_sb: ``(N, 3, 3)`` sensor-to-body DCMs.
        omega_bs_s_rps: ``(N, 3)`` gimbal rates in sensor axes, rad/s.
        omegadot_bs_s_rps2: ``(N, 3)`` their derivatives, rad/s^2.
    """

    axes: tuple[str, ...] = eqx.field(static=True)
    spacing_s: Float[Array, ""]
    angles: Float[Array, "points axes"]
    C_sb: Float[Array, "points 3 3"]
    omega_bs_s_rps: Float[Array, "points 3"]
    omegadot_bs_s_rps2: Float[Array, "points 3"]

    def angles_rad(self, t):
        return _interpolate(self.spacing_s, t, self.angles)

    def __call__(self, t) -> GimbalState:
        state = self.table()(t)
        return GimbalState(self.angles_rad(t), state.C_sb, state.omega_bs_s_rps, state.omegadot_bs_s_rps2)

    def table(self) -> StateTable:
        """The gimbal states alone (the same arrays, no copy)."""
        return StateTable(self.spacing_s, self.C_sb, self.omega_bs_s_rps, self.omegadot_bs_s_rps2)


def engine_law(law: AbstractRotationLaw):
    """What the engines run: ``law`` itself, or a sampled law's :class:`StateTable` (the engines
    read only the gimbal states, so the chain and the angles stay out of the compiled kernel)."""
    return law.table() if isinstance(law, SampledLaw) else law


_states = eqx.filter_jit(grid_states)


def sample(law: AbstractRotationLaw, *, duration_s: float, dt_s: float) -> SampledLaw:
    """``law`` tabulated on the RK4 stage times of steps ``dt_s`` over ``[0, duration_s]`` (the
    ``2 duration_s / dt_s + 1`` points ``k dt_s / 2``): the engines run on it with the same
    ``dt_s`` and horizon exactly as on ``law`` (the same gimbal states at every stage), and
    compile once for every sampled law on that grid. Memory: 17 floats a point
    (24 h at 1 s: 23.5 MB)."""
    if not isinstance(law, AbstractRotationLaw):
        raise ValueError(f"law: expected a rotation law (rotopt.laws.get(name)), got {type(law).__name__}")
    n_steps, _ = time_grid(duration_s, dt_s)  # the engines' own check of the horizon
    spacing = 0.5 * float(dt_s)
    n = 2 * n_steps + 1
    g = _states(law, jnp.arange(n, dtype=float) * spacing)
    return SampledLaw(
        axes=law.axes,
        spacing_s=jnp.asarray(spacing),
        angles=g.angles_rad.reshape(n, len(law.axes)),
        C_sb=g.C_sb,
        omega_bs_s_rps=g.omega_bs_s_rps,
        omegadot_bs_s_rps2=g.omegadot_bs_s_rps2,
    )
