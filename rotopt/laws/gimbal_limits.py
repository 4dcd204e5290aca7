"""Gimbal limits: what the hardware allows, checked for any law and as a differentiable penalty.

Limits belong to the gimbals, not to the law: maximum rate and angular acceleration of each
gimbal angle, an angle range per gimbal (cable wraps), a minimum dwell between flips and a
range for the cycle length. Compare laws only under the same limits. The defaults are the
issue's design limits, which are also what the library's flips use: 10 deg/s peak rate and
10 deg/s^2 peak acceleration (a 2 s raised-cosine ramp to 10 deg/s), dwells of 10 s or more.

:meth:`GimbalLimits.check` measures a law on a dense grid of one cycle (one hour for a law
without a cycle) and reports each limit met or violated with its worst value;
:meth:`GimbalLimits.penalty` is a smooth, jit-able measure of the violations for a search.
Rates and accelerations are those of the gimbal angles, ``d theta_k / dt`` and
``d^2 theta_k / dt^2``, the law's :meth:`~rotopt.laws.base.AbstractRotationLaw.angle_jets`.
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rotopt.laws.base import AbstractRotationLaw
from rotopt.units import DEG

_REST_RPS = 1e-9  # a gimbal slower than this is at rest
_TOL = 1e-9  # relative slack of a check: float rounding at a limit the law is built to meet


@dataclasses.dataclass(frozen=True)
class LimitCheck:
    """One limit: its name, bound, the worst value measured, unit, and whether it is met.

    ``worst`` is ``None`` where the limit does not apply (no dwells in a smooth law)."""

    name: str
    limit: float | tuple[float, float]
    worst: float | tuple[float, float] | None
    unit: str
    met: bool


@dataclasses.dataclass(frozen=True)
class LimitsReport:
    """Every limit's :class:`LimitCheck`; ``met`` is whether all hold."""

    checks: tuple[LimitCheck, ...]

    @property
    def met(self) -> bool:
        return all(c.met for c in self.checks)

    def __getitem__(self, name: str) -> LimitCheck:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)

    def as_dict(self) -> dict:
        """JSON-ready ``{name: {limit, worst, unit, met}}`` (infinite values as strings)."""

        def clean(x):
            if isinstance(x, tuple):
                return [clean(v) for v in x]
            return x if x is None or math.isfinite(x) else str(x)

        return {c.name: {"limit": clean(c.limit), "worst": clean(c.worst), "unit": c.unit, "met": c.met}
                for c in self.checks}  # fmt: skip

    def __str__(self):
        lines = []
        for c in self.checks:
            state = "met" if c.met else "VIOLATED"
            lines.append(f"{c.name}: {state} (worst {c.worst}, limit {c.limit} {c.unit})")
        return "\n".join(lines)


@eqx.filter_jit
def _on_grid(law, ts):
    return jax.vmap(law.angle_jets)(ts)


@eqx.filter_jit
def _net_turns_rad(law):
    """Each gimbal's angle gained over one cycle, rad (compiled: eager, a flip law's angles
    took about 0.2 s a call)."""
    return law.angles_rad(jnp.asarray(law.period_s, dtype=float)) - law.angles_rad(jnp.zeros(()))


class GimbalLimits(eqx.Module):
    """Limits of a gimbal set (all static: they are the hardware's, not parameters).

    Attributes:
        max_rate_dps: maximum rate of each gimbal angle, deg/s.
        max_accel_dps2: maximum angular acceleration of each gimbal angle, deg/s^2.
        angle_ranges_deg: per gimbal ``(low, high)`` deg or ``None`` (free, slip rings); or
            ``None`` for all free. A law whose gimbal gains whole turns per cycle leaves any
            finite range.
        min_dwell_s: minimum dwell of a flip law, s.
        cycle_s: ``(shortest, longest)`` cycle, s.
    """

    max_rate_dps: float = eqx.field(static=True, default=10.0)
    max_accel_dps2: float = eqx.field(static=True, default=10.0)
    angle_ranges_deg: tuple | None = eqx.field(static=True, default=None)
    min_dwell_s: float = eqx.field(static=True, default=10.0)
    cycle_s: tuple[float, float] = eqx.field(static=True, default=(0.0, math.inf))

    def __check_init__(self):
        for name in ("max_rate_dps", "max_accel_dps2"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: must be a finite positive number, got {v!r}")
        if not (isinstance(self.min_dwell_s, (int, float)) and math.isfinite(self.min_dwell_s)
                and self.min_dwell_s >= 0.0):  # fmt: skip
            raise ValueError(f"min_dwell_s: must be a finite number >= 0, s, got {self.min_dwell_s!r}")
        c = self.cycle_s
        if not (isinstance(c, tuple) and len(c) == 2 and 0.0 <= c[0] < c[1]):
            raise ValueError(
                f"cycle_s: expected (shortest, longest) s with 0 <= shortest < longest, got {c!r}"
            )
        if self.angle_ranges_deg is not None:
            for r in self.angle_ranges_deg:
                if r is not None and not (isinstance(r, tuple) and len(r) == 2 and r[0] < r[1]):
                    raise ValueError(
                        f"angle_ranges_deg: each entry must be None or (low, high) deg, got {r!r}"
                    )

    def _ranges(self, law):
        n = len(law.axes)
        if self.angle_ranges_deg is None:
            return (None,) * n
        if len(self.angle_ranges_deg) != n:
            raise ValueError(
                f"angle_ranges_deg: {len(self.angle_ranges_deg)} ranges for a law with {n} gimbals "
                f"{law.axes!r}"
            )
        return tuple(self.angle_ranges_deg)

    def _horizon_s(self, law, horizon_s):
        if horizon_s is not None:
            return float(horizon_s)
        period = law.period_s
        if isinstance(period, jax.core.Tracer):
            raise ValueError("horizon_s: give it when the law's cycle is traced")
        period = float(period)
        return period if math.isfinite(period) else 3600.0

    def check(
        self, law: AbstractRotationLaw, *, dt_s: float = 0.05, horizon_s: float | None = None
    ) -> LimitsReport:
        """Measure ``law`` against the limits on a grid of spacing ``dt_s`` over one cycle
        (``horizon_s`` if given; one hour for a law without a cycle).

        Dwells are the laws' own (``dwell_s``) for flip laws, and otherwise the rests (every
        gimbal below 1e-9 rad/s) that last more than one grid step; a law that never rests has
        no dwell to check.
        """
        if not isinstance(law, AbstractRotationLaw):
            raise ValueError(f"law: expected a rotation law, got {type(law).__name__}")
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s: must be a finite positive number of seconds, got {dt_s!r}")
        ranges = self._ranges(law)
        span = self._horizon_s(law, horizon_s)
        n = int(math.ceil(span / dt_s)) + 1
        ts = np.linspace(0.0, span, n)
        theta, rate, accel = (np.asarray(x) for x in _on_grid(law, jnp.asarray(ts)))
        checks = []
        worst_rate = float(np.max(np.abs(rate))) / DEG if rate.size else 0.0
        worst_accel = float(np.max(np.abs(accel))) / DEG if accel.size else 0.0
        checks.append(LimitCheck("rate", self.max_rate_dps, worst_rate, "deg/s",
                                 worst_rate <= self.max_rate_dps * (1 + _TOL)))  # fmt: skip
        checks.append(LimitCheck("accel", self.max_accel_dps2, worst_accel, "deg/s^2",
                                 worst_accel <= self.max_accel_dps2 * (1 + _TOL)))  # fmt: skip
        period = float(law.period_s)
        nets = np.asarray(_net_turns_rad(law)) if math.isfinite(period) else theta[-1] - theta[0]
        for k, r in enumerate(ranges):
            lo, hi = float(np.min(theta[:, k])) / DEG, float(np.max(theta[:, k])) / DEG
            net = float(nets[k])
            if abs(net) > 1e-9:  # the gimbal gains angle every cycle: no finite range holds
                lo, hi = (-math.inf, hi) if net < 0 else (lo, math.inf)
            met = r is None or (lo >= r[0] - _TOL * abs(r[0]) - 1e-9 and hi <= r[1] + _TOL * abs(r[1]) + 1e-9)
            bound = r if r is not None else (-math.inf, math.inf)
            checks.append(LimitCheck(f"angle_{k}_{law.axes[k]}", bound, (lo, hi), "deg", met))
        # On a whole cycle the last sample repeats the first: leave it out of the periodic walk.
        walk = rate[:-1] if math.isfinite(period) and horizon_s is None else rate
        dwell = _dwell_s(law, walk, ts[1] - ts[0])
        checks.append(LimitCheck("dwell", self.min_dwell_s, dwell, "s",
                                 dwell is None or dwell >= self.min_dwell_s * (1 - _TOL)))  # fmt: skip
        lo_c, hi_c = self.cycle_s
        checks.append(LimitCheck("cycle", self.cycle_s, period, "s", lo_c <= period <= hi_c))
        return LimitsReport(tuple(checks))

    def penalty(self, law: AbstractRotationLaw, *, n_samples: int = 1024, horizon_s: float | None = None):
        """Smooth measure of the violations, zero where every limit holds; jit- and grad-able.

        The sum of squared relative excesses: rate and acceleration averaged over ``n_samples``
        times of one cycle (``horizon_s`` for a law without one, or one whose cycle is traced
        with no finite value known), angle ranges likewise in units of the range's width, and
        ``(1 - dwell / min_dwell)^2`` per short dwell and the cycle's excess over its range.
        """
        period = law.period_s
        if horizon_s is None and not isinstance(period, jax.core.Tracer) and not math.isfinite(float(period)):
            horizon_s = 3600.0
        span = period if horizon_s is None else jnp.asarray(float(horizon_s))
        ts = jnp.linspace(0.0, 1.0, n_samples) * span
        theta, rate, accel = jax.vmap(law.angle_jets)(ts)
        relu2 = lambda x: jnp.maximum(x, 0.0) ** 2  # noqa: E731
        total = jnp.mean(relu2(jnp.abs(rate) / (self.max_rate_dps * DEG) - 1.0))
        total += jnp.mean(relu2(jnp.abs(accel) / (self.max_accel_dps2 * DEG) - 1.0))
        for k, r in enumerate(self._ranges(law)):
            if r is not None:
                lo, hi = r[0] * DEG, r[1] * DEG
                width = hi - lo
                total += jnp.mean(relu2((theta[:, k] - hi) / width) + relu2((lo - theta[:, k]) / width))
        dwell = getattr(law, "dwell_s", None)
        if dwell is not None and self.min_dwell_s > 0.0:
            total += jnp.sum(relu2(1.0 - jnp.asarray(dwell) / self.min_dwell_s))
        if not isinstance(period, jax.core.Tracer) and not math.isfinite(float(period)):
            return total
        lo_c, hi_c = self.cycle_s
        if math.isfinite(hi_c):
            total += relu2(period / hi_c - 1.0)
        if lo_c > 0.0:
            total += relu2(1.0 - period / lo_c)
        return total


def _dwell_s(law, rate, dt_s):
    """Shortest dwell of ``law``, s, or ``None`` if it never dwells."""
    dwell = getattr(law, "dwell_s", None)
    if dwell is not None:
        return float(np.min(np.asarray(dwell)))
    if rate.shape[1] == 0:
        return None
    rest = np.all(np.abs(rate) <= _REST_RPS, axis=1)
    if rest.all() or not rest.any():
        return None
    # Runs of rest, the grid treated as periodic: start the walk at a moving sample.
    start = int(np.argmin(rest))
    rest = np.roll(rest, -start)
    runs, count = [], 0
    for r in rest:
        if r:
            count += 1
        elif count:
            runs.append(count)
            count = 0
    if count:
        runs.append(count)
    runs = [c for c in runs if c >= 2]  # one sample at rest is a reversal, not a dwell
    return (min(runs) - 1) * dt_s if runs else None
