"""Laws to design: every raw parameter vector gives a valid law, and the law says what trains.

Two families, each an :class:`~rotopt.laws.base.AbstractRotationLaw` whose float leaves are raw,
unconstrained parameters; the physical values are properties computed from them:

* :class:`DesignedFlips`: a flip sequence over a fixed step template (which gimbal each step
  turns: static data) with learnable flip angles (any angle), dwells, peak rates and ramps.
* :class:`FourierLaw`: each gimbal's angle a periodic Fourier series plus a whole number of
  turns per cycle, for 1-3 gimbals; the cycle closes by construction.

Constraints are reparameterizations, so an optimizer step can never leave the feasible set:

* positive times by softplus above a floor: ``dwell = min_dwell + softplus(raw)``;
* bounded rates by a sigmoid: ``rate = max_rate * sigmoid(raw)``;
* the angular acceleration by the ramp: a raised-cosine ramp to ``rate`` over ``ramp`` peaks at
  ``2 rate / ramp``, so ``ramp = 2 rate / max_accel + softplus(raw)`` keeps it below
  ``max_accel``;
* Fourier coefficients by a radial squash (see :class:`FourierLaw`).

:func:`trainable` gives the filter spec of the fields a law declares trainable (its
``trainable_fields``), :func:`partition` splits a law with it (``eqx.partition``); everything
else (the template, the bounds) is static data.
"""

import math
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rotopt.laws.base import AbstractRotationLaw, check_axes
from rotopt.laws.flips import FlipSequence
from rotopt.units import DEG

_TWO_PI = 2.0 * math.pi
_EDGE = 1e-12  # how far inside an open bound a value on the bound is put by an inverse map
_AMP_EPS_RAD = 1e-12  # keeps the harmonic amplitude sqrt(a^2 + b^2) differentiable at zero


def inverse_softplus(y):
    """``x`` with ``softplus(x) = y`` for ``y > 0`` (``log(expm1(y))``, stable for large ``y``)."""
    y = jnp.asarray(y, dtype=float)
    return y + jnp.log(-jnp.expm1(-y))


def _logit(p):
    p = jnp.asarray(p, dtype=float)
    return jnp.log(p) - jnp.log1p(-p)


class AbstractDesignableLaw(AbstractRotationLaw):
    """A law whose class declares which of its fields an optimizer may change."""

    trainable_fields: ClassVar[tuple[str, ...]] = ()


def trainable(law: AbstractRotationLaw, fields: tuple[str, ...] | None = None):
    """Filter spec (a pytree of bools like ``law``) of the trainable leaves of ``law``.

    ``fields`` picks a subset of the law's declared ``trainable_fields`` (default: all).
    Library laws (``FlipSequence``, ...) declare none: their step tables are data; start a design
    from one with :meth:`DesignedFlips.from_flips`.
    """
    declared = getattr(type(law), "trainable_fields", ())
    if not declared:
        raise ValueError(
            f"law: {type(law).__name__} declares no trainable fields; use a designable law "
            f"(DesignedFlips.from_flips(law), FourierLaw.create(...))"
        )
    fields = declared if fields is None else tuple(fields)
    unknown = [f for f in fields if f not in declared]
    if unknown:
        raise ValueError(
            f"fields: {unknown[0]!r} is not trainable in {type(law).__name__} ({', '.join(declared)})"
        )
    spec = jax.tree.map(lambda _: False, law)
    return eqx.tree_at(lambda m: [getattr(m, f) for f in fields], spec, [True] * len(fields))


def partition(law: AbstractRotationLaw, fields: tuple[str, ...] | None = None):
    """``(params, static)`` with ``eqx.combine(params, static) == law``; ``params`` holds the
    trainable leaves (see :func:`trainable`), ``None`` elsewhere."""
    return eqx.partition(law, trainable(law, fields))


class DesignedFlips(AbstractDesignableLaw):
    """A flip sequence with learnable angles, dwells, peak rates and ramps.

    The physical values (:attr:`step_angles_rad`, :attr:`dwell_s`, :attr:`flip_rate_rps`,
    :attr:`ramp_s`) follow from the raw fields as in the module docstring; each raw field is a
    scalar (shared by every step) or one value per step. With ``net_turns`` (one whole number per
    gimbal) the angles are projected so that each gimbal's steps sum to ``2 pi net_turns``: the
    closure error of a gimbal is taken off its steps equally, so the orientation repeats every
    cycle (adding a constant to all of one gimbal's raw angles then changes nothing). With
    ``net_turns=None`` the angles are the raw angles.

    Attributes:
        axes: gimbal chain, outermost first; static.
        step_axes: index into ``axes`` of the gimbal each step turns (the template); static.
        net_turns: whole turns of each gimbal per cycle, or ``None``; static.
        min_dwell_s, max_rate_rps, max_accel_rps2: the bounds (s, rad/s, rad/s^2); static.
        raw_angles: ``(n_steps,)`` flip angles before the closure projection, rad.
        raw_dwell: ``dwell_s = min_dwell_s + softplus(raw_dwell)``.
        raw_rate: ``flip_rate_rps = max_rate_rps * sigmoid(raw_rate)``.
        raw_ramp: ``ramp_s = 2 flip_rate_rps / max_accel_rps2 + softplus(raw_ramp)``.
    """

    axes: tuple[str, ...] = eqx.field(static=True)
    step_axes: tuple[int, ...] = eqx.field(static=True)
    net_turns: tuple[int, ...] | None = eqx.field(static=True)
    min_dwell_s: float = eqx.field(static=True)
    max_rate_rps: float = eqx.field(static=True)
    max_accel_rps2: float = eqx.field(static=True)
    raw_angles: jax.Array
    raw_dwell: jax.Array
    raw_rate: jax.Array
    raw_ramp: jax.Array

    trainable_fields: ClassVar[tuple[str, ...]] = ("raw_angles", "raw_dwell", "raw_rate", "raw_ramp")

    def __check_init__(self):
        check_axes(self.axes)
        n = len(self.step_axes)
        if n == 0:
            raise ValueError("step_axes: a flip sequence needs at least one step")
        if any(not 0 <= k < len(self.axes) for k in self.step_axes):
            raise ValueError(
                f"step_axes: each entry must index a gimbal of axes={self.axes!r}, got {self.step_axes!r}"
            )
        if jnp.shape(self.raw_angles) != (n,):
            raise ValueError(
                f"raw_angles: expected shape ({n},) to match step_axes, got {jnp.shape(self.raw_angles)}"
            )
        for name in ("raw_dwell", "raw_rate", "raw_ramp"):
            if jnp.shape(getattr(self, name)) not in ((), (n,)):
                raise ValueError(
                    f"{name}: expected a scalar or shape ({n},), got {jnp.shape(getattr(self, name))}"
                )
        if self.net_turns is not None:
            if len(self.net_turns) != len(self.axes) or not all(isinstance(k, int) for k in self.net_turns):
                raise ValueError(
                    f"net_turns: expected {len(self.axes)} whole numbers (one per gimbal), "
                    f"got {self.net_turns!r}"
                )
            for g, k in enumerate(self.net_turns):
                if k != 0 and g not in self.step_axes:
                    raise ValueError(f"net_turns: gimbal {g} has no step to make its {k} turns")
        for name in ("min_dwell_s", "max_rate_rps", "max_accel_rps2"):
            v = getattr(self, name)
            if not (
                isinstance(v, float)
                and math.isfinite(v)
                and (v > 0.0 or (name == "min_dwell_s" and v == 0.0))
            ):
                raise ValueError(f"{name}: must be a finite positive float, got {v!r}")

    @property
    def _onehot(self):
        return jnp.asarray(np.eye(len(self.axes))[list(self.step_axes)])

    @property
    def step_angles_rad(self):
        """``(n_steps,)`` signed flip angles, rad (closed if ``net_turns`` is set)."""
        if self.net_turns is None:
            return self.raw_angles
        onehot = self._onehot
        counts = jnp.maximum(jnp.sum(onehot, axis=0), 1.0)
        excess = self.raw_angles @ onehot - _TWO_PI * jnp.asarray(self.net_turns, dtype=float)
        return self.raw_angles - onehot @ (excess / counts)

    @property
    def dwell_s(self):
        """Dwell before each flip, s."""
        return self.min_dwell_s + jax.nn.softplus(self.raw_dwell)

    @property
    def flip_rate_rps(self):
        """Peak gimbal rate of each flip, rad/s."""
        return self.max_rate_rps * jax.nn.sigmoid(self.raw_rate)

    @property
    def ramp_s(self):
        """Ramp time of each flip, s (peak acceleration ``2 rate / ramp <= max_accel_rps2``)."""
        return 2.0 * self.flip_rate_rps / self.max_accel_rps2 + jax.nn.softplus(self.raw_ramp)

    def to_flips(self) -> FlipSequence:
        """The same law as a plain :class:`~rotopt.laws.flips.FlipSequence` (physical values)."""
        return FlipSequence(
            axes=self.axes, step_axes=self.step_axes, step_angles_rad=self.step_angles_rad,
            dwell_s=self.dwell_s, flip_rate_rps=self.flip_rate_rps, ramp_s=self.ramp_s,
        )  # fmt: skip

    # Everything else is the plain flip sequence's, evaluated on the physical values.
    def angles_rad(self, t):
        return self.to_flips().angles_rad(t)

    def angle_jets(self, t):
        return self.to_flips().angle_jets(t)

    @property
    def period_s(self):
        return self.to_flips().period_s

    @property
    def first_turn_s(self):
        return self.to_flips().first_turn_s

    def dwell_midpoints_s(self):
        """``(n_steps,)`` middle of each dwell of the first cycle, s."""
        return self.to_flips().dwell_midpoints_s()

    def dwell_times_s(self, duration_s=None):
        return self.to_flips().dwell_times_s(duration_s)

    @classmethod
    def from_flips(cls, law: FlipSequence, limits=None, *, net_turns="auto") -> "DesignedFlips":
        """The designable form of a flip sequence (a library law, say), under ``limits``.

        ``limits`` is a :class:`~rotopt.laws.gimbal_limits.GimbalLimits` (default: its defaults:
        10 deg/s, 10 deg/s^2, 10 s dwell). Values on an open bound (a rate equal to the maximum,
        a ramp at the acceleration limit) are put a relative 1e-12 inside it; values outside a
        bound are refused. ``net_turns="auto"`` reads each gimbal's whole turns from the law (an
        error if its steps do not sum to whole turns); ``None`` leaves the angles open.
        """
        from rotopt.laws.gimbal_limits import GimbalLimits

        if not isinstance(law, FlipSequence):
            raise ValueError(f"law: expected a FlipSequence, got {type(law).__name__}")
        limits = GimbalLimits() if limits is None else limits
        max_rate = limits.max_rate_dps * DEG
        max_accel = limits.max_accel_dps2 * DEG
        angles = np.asarray(law.step_angles_rad, dtype=float)
        if net_turns == "auto":
            onehot = np.eye(len(law.axes))[list(law.step_axes)]
            turns = angles @ onehot / _TWO_PI
            net_turns = tuple(int(round(k)) for k in turns)
            if not np.allclose(turns, net_turns, rtol=0.0, atol=1e-9):
                raise ValueError(
                    f"law: its steps turn the gimbals by {turns.tolist()} turns, not whole turns"
                )
        dwell = np.asarray(law.dwell_s, dtype=float)
        rate = np.asarray(law.flip_rate_rps, dtype=float)
        ramp = np.asarray(law.ramp_s, dtype=float)
        if np.any(dwell < limits.min_dwell_s):
            raise ValueError(f"law: dwell {dwell.min()} s is below limits.min_dwell_s={limits.min_dwell_s} s")
        if np.any(rate > max_rate * (1 + 1e-12)):
            raise ValueError(f"law: flip rate {np.degrees(rate.max())} deg/s exceeds limits.max_rate_dps")
        rate_in = np.minimum(rate, max_rate * (1.0 - _EDGE))
        ramp_min = 2.0 * rate_in / max_accel
        if np.any(ramp < ramp_min * (1.0 - 1e-9)):
            raise ValueError(
                f"law: ramp {ramp.min()} s peaks above limits.max_accel_dps2={limits.max_accel_dps2}"
            )
        return cls(
            axes=law.axes, step_axes=law.step_axes, net_turns=net_turns,
            min_dwell_s=float(limits.min_dwell_s), max_rate_rps=max_rate, max_accel_rps2=max_accel,
            raw_angles=jnp.asarray(angles),
            raw_dwell=inverse_softplus(np.maximum(dwell - limits.min_dwell_s, _EDGE * max(dwell.max(), 1.0))),
            raw_rate=_logit(rate_in / max_rate),
            raw_ramp=inverse_softplus(np.maximum(ramp - ramp_min, _EDGE * max(ramp.max(), 1.0))),
        )  # fmt: skip


class FourierLaw(AbstractDesignableLaw):
    """Smooth periodic gimbal angles: whole turns plus a Fourier series per gimbal.

    With ``w = 2 pi / T`` (``T`` = :attr:`period_s`), gimbal ``k`` turns

        theta_k(t) = 2 pi n_k t / T + sum_h a_kh (cos(h w t) - 1) + b_kh sin(h w t),

    so ``theta(0) = 0`` and ``theta(t + T) = theta(t) + 2 pi n``: the cycle closes by construction,
    in angle and in every derivative. The cycle is ``T = lo + softplus(raw_cycle)`` (or
    ``lo + (hi - lo) sigmoid(raw_cycle)`` with a finite ``max_cycle_s``), ``lo`` at least
    ``4 pi max|n_k| / max_rate``, so the turns use at most half the rate budget.

    Rate and acceleration bounds: per gimbal, with amplitudes ``m_h = sqrt(a_h^2 + b_h^2)`` of
    the raw coefficients, ``R = w sum h m_h`` bounds the series' rate and ``A = w^2 sum h^2 m_h``
    its acceleration. With ``rho = hypot(R / (max_rate - 2 pi |n| / T), A / max_accel)`` the
    coefficients are the raw ones times ``1 / sqrt(1 + rho^2)``: a radial squash onto the open
    set where both bounds hold (``rho / sqrt(1 + rho^2) < 1``), near the identity for small
    coefficients. :attr:`cos_rad` and :attr:`sin_rad` are the squashed coefficients.

    Attributes:
        axes: gimbal chain, outermost first (1-3 axes); static.
        turns: whole turns of each gimbal per cycle; static.
        max_rate_rps, max_accel_rps2: bounds per gimbal (rad/s, rad/s^2); static.
        min_cycle_s, max_cycle_s: bounds of the cycle, s (``max_cycle_s`` may be ``inf``); static.
        raw_cycle: scalar, see above.
        raw_cos, raw_sin: ``(n_axes, n_harmonics)`` raw coefficients, rad.
    """

    axes: tuple[str, ...] = eqx.field(static=True)
    turns: tuple[int, ...] = eqx.field(static=True)
    max_rate_rps: float = eqx.field(static=True)
    max_accel_rps2: float = eqx.field(static=True)
    min_cycle_s: float = eqx.field(static=True)
    max_cycle_s: float = eqx.field(static=True)
    raw_cycle: jax.Array
    raw_cos: jax.Array
    raw_sin: jax.Array

    trainable_fields: ClassVar[tuple[str, ...]] = ("raw_cycle", "raw_cos", "raw_sin")

    def __check_init__(self):
        check_axes(self.axes)
        n = len(self.axes)
        if n == 0:
            raise ValueError("axes: a Fourier law needs 1-3 gimbal axes")
        if len(self.turns) != n or not all(isinstance(k, int) for k in self.turns):
            raise ValueError(f"turns: expected {n} whole numbers (one per gimbal), got {self.turns!r}")
        shape = jnp.shape(self.raw_cos)
        if len(shape) != 2 or shape[0] != n or shape[1] < 1 or jnp.shape(self.raw_sin) != shape:
            raise ValueError(
                f"raw_cos, raw_sin: expected equal shapes ({n}, n_harmonics), got {shape} and "
                f"{jnp.shape(self.raw_sin)}"
            )
        if jnp.shape(self.raw_cycle) != ():
            raise ValueError(f"raw_cycle: expected a scalar, got shape {jnp.shape(self.raw_cycle)}")
        for name in ("max_rate_rps", "max_accel_rps2", "min_cycle_s"):
            v = getattr(self, name)
            if not (isinstance(v, float) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: must be a finite positive float, got {v!r}")
        if not (isinstance(self.max_cycle_s, float) and self.max_cycle_s > self._cycle_lo_s):
            raise ValueError(
                f"max_cycle_s: must exceed the shortest cycle {self._cycle_lo_s} s (min_cycle_s, or what "
                f"the turns need at half the rate budget), got {self.max_cycle_s!r}"
            )

    @property
    def _cycle_lo_s(self):
        return max(self.min_cycle_s, 2.0 * _TWO_PI * max(abs(k) for k in self.turns) / self.max_rate_rps)

    @property
    def n_harmonics(self) -> int:
        return int(jnp.shape(self.raw_cos)[1])

    @property
    def period_s(self):
        lo = self._cycle_lo_s
        if math.isinf(self.max_cycle_s):
            return lo + jax.nn.softplus(self.raw_cycle)
        return lo + (self.max_cycle_s - lo) * jax.nn.sigmoid(self.raw_cycle)

    @property
    def first_turn_s(self):
        return self.period_s

    def _squash(self):
        w = _TWO_PI / self.period_s
        h = jnp.arange(1, self.n_harmonics + 1, dtype=float)
        amp = jnp.sqrt(self.raw_cos**2 + self.raw_sin**2 + _AMP_EPS_RAD**2)
        rate_room = self.max_rate_rps - w * jnp.abs(jnp.asarray(self.turns, dtype=float))
        rho = jnp.hypot(w * (amp @ h) / rate_room, w**2 * (amp @ h**2) / self.max_accel_rps2)
        return 1.0 / jnp.sqrt(1.0 + rho**2)

    @property
    def cos_rad(self):
        """``(n_axes, n_harmonics)`` cosine coefficients after the squash, rad."""
        return self.raw_cos * self._squash()[:, None]

    @property
    def sin_rad(self):
        """``(n_axes, n_harmonics)`` sine coefficients after the squash, rad."""
        return self.raw_sin * self._squash()[:, None]

    def angles_rad(self, t):
        period = self.period_s
        phase = _TWO_PI * t / period
        h = jnp.arange(1, self.n_harmonics + 1, dtype=float)
        series = self.cos_rad @ (jnp.cos(h * phase) - 1.0) + self.sin_rad @ jnp.sin(h * phase)
        return phase * jnp.asarray(self.turns, dtype=float) + series

    @classmethod
    def create(cls, axes, *, n_harmonics: int, turns=None, limits=None, cycle_s: float = 1200.0,
               scale_rad: float = 0.0, key=None) -> "FourierLaw":  # fmt: skip
        """A Fourier law under ``limits`` (default :class:`GimbalLimits`: 10 deg/s, 10 deg/s^2).

        Args:
            axes: gimbal chain, e.g. ``("x", "z")``.
            n_harmonics: harmonics per gimbal.
            turns: whole turns per cycle per gimbal (default none).
            limits: gimbal limits; its ``cycle_s`` range bounds the cycle.
            cycle_s: initial cycle, s (inside the limits' range).
            scale_rad: standard deviation of random raw coefficients (with ``key``), rad.
            key: ``jax.random`` key for random coefficients; zeros without it.
        """
        from rotopt.laws.gimbal_limits import GimbalLimits

        axes = check_axes(tuple(axes))
        limits = GimbalLimits() if limits is None else limits
        turns = (0,) * len(axes) if turns is None else tuple(int(k) for k in turns)
        if not (isinstance(n_harmonics, int) and n_harmonics >= 1):
            raise ValueError(f"n_harmonics: expected a whole number >= 1, got {n_harmonics!r}")
        lo_limit, hi = limits.cycle_s
        shape = (len(axes), n_harmonics)
        proto = cls(
            axes=axes, turns=turns, max_rate_rps=limits.max_rate_dps * DEG,
            max_accel_rps2=limits.max_accel_dps2 * DEG, min_cycle_s=max(float(lo_limit), 1e-3),
            max_cycle_s=float(hi), raw_cycle=jnp.zeros(()), raw_cos=jnp.zeros(shape),
            raw_sin=jnp.zeros(shape),
        )  # fmt: skip
        lo = proto._cycle_lo_s
        if not (lo < cycle_s < hi or (math.isinf(hi) and cycle_s > lo)):
            raise ValueError(f"cycle_s: must lie in ({lo}, {hi}) s (limits and turns), got {cycle_s!r}")
        raw_cycle = inverse_softplus(cycle_s - lo) if math.isinf(hi) else _logit((cycle_s - lo) / (hi - lo))
        if key is None:
            cos, sin = jnp.zeros(shape), jnp.zeros(shape)
        else:
            k1, k2 = jax.random.split(key)
            cos, sin = scale_rad * jax.random.normal(k1, shape), scale_rad * jax.random.normal(k2, shape)
        return eqx.tree_at(lambda m: (m.raw_cycle, m.raw_cos, m.raw_sin), proto, (raw_cycle, cos, sin))
