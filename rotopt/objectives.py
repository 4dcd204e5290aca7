"""Design objectives: differentiable, jit- and vmap-able functions of a rotation law.

Each objective is an :class:`equinox.Module` whose ``__call__(law)`` is a scalar to minimize
(traceable: it runs under ``jax.jit``, ``jax.vmap`` over a batch of laws and ``jax.grad`` in the
law's parameters) and whose ``values(law)`` is a dict of report numbers (concrete, not for
tracing). The vehicle motion, the sensor prior and the horizon are fields of the objective.
The reports of :class:`Navigation` and :class:`Calibration` run a law with gimbals sampled on
their grid (:func:`for_report`): the same numbers, and one compiled kernel for every law a
report compares, where each law family would compile its own.

* :class:`Navigation`: the expected horizontal position error of a prior (exact linear
  covariance, :func:`rotopt.covariance` with ``terms=False``), at the final time or as the RMS
  over the horizon; with a floor (:meth:`Navigation.with_floor`) its values also hold the
  excess over the law-invariant floor (:func:`rotopt.excess_m`).
* :class:`CycleCriterion`: the review's cycle-integral view, cheap enough for thousands of
  evaluations: how the projected sensor errors and their integrals over one cycle reach the
  position error (derivation in its docstring). A warm start; the verdict is
  :class:`Navigation`.
* :class:`CycleResponse`: the deterministic error propagated exactly from one cycle's forcing
  on a fixed base (~20 ms a law); :meth:`CycleResponse.on_ship` the same for a ship, with the
  sea's rectified terms, its linear terms averaged over the sea's phases, the legs between
  turns and each turn's kick (~1 s a law; within 4 % of the ship's covariance averaged over
  random sea phases, ``experiments/ship_criterion.py``).
* :class:`Calibration`: a smooth surrogate of the time at which every chosen coefficient is
  "good" (``sigma_k < 0.1``, the review's eq 14) in the filter's covariance channel
  (:func:`rotopt.kalman.covariance_channel`); its values hold the exact time
  (:func:`rotopt.observability.time_to_good`).
* :class:`Weighted`: a weighted sum of objectives, each over a scale;
  :func:`expectation` the mean over several motions or priors.
"""

import math
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

from rotopt import states
from rotopt.coefficients import DETERMINISTIC, columns, size
from rotopt.error_dynamics import error_matrix, forcing_matrix
from rotopt.expected_error import covariance, has_rate_random_walk
from rotopt.floor import excess_m, invariant_floor
from rotopt.imu import ImuPrior, to_vector
from rotopt.integrate import time_grid
from rotopt.kalman import CalibrationModel, covariance_channel
from rotopt.kinematics import kinematics
from rotopt.laws.base import AbstractRotationLaw
from rotopt.laws.fixed import NoRotation
from rotopt.laws.profile import move_duration_s
from rotopt.laws.sampled import SampledLaw, sample
from rotopt.metrics import horizontal_error_quantiles
from rotopt.motion import TURN_RAMP_S, AbstractMotion, Ship, Stationary, euler_attitude_jets
from rotopt.observability import GRADES, time_to_good
from rotopt.rotations import euler_to_dcm
from rotopt.states import Vertical, vertical_mask
from rotopt.units import DEG

STATISTICS = ("rms", "final", "both")
"""What :class:`Navigation` measures: the RMS over the horizon's saved times, the final value, or
``"both"``: ``sqrt((rms^2 + final^2) / 2)``, which keeps a law from trading a large error over
the horizon for a small one at its end (the 24 h oscillation of the Earth-rate terms passes
near zero there)."""
NAV_STATISTICS = (*STATISTICS, "quantile")
"""What :class:`Navigation` measures: :data:`STATISTICS`, and ``"quantile"``, a high quantile of
the magnitude of the final horizontal error (the cycle objectives offer :data:`STATISTICS`)."""


def _check_law(law):
    if not isinstance(law, AbstractRotationLaw):
        raise ValueError(f"law: expected a rotation law, got {type(law).__name__}")


def for_report(law, duration_s: float, dt_s: float):
    """``law`` as the reports (``values``, ``series_and_values``, ``sigma_and_values``) run it:
    sampled on the engines' grid of the horizon (:func:`rotopt.laws.sample`, the same gimbal
    states at every RK4 stage, so the same numbers to rounding) when it has gimbals, so every
    law compared on one horizon runs through one compiled covariance or filter instead of one
    per law family; a law without gimbals, or one sampled already, as it is. Not for
    ``__call__``: a sampled law is not differentiable in the law's parameters."""
    _check_law(law)
    if not law.axes or isinstance(law, SampledLaw):
        return law
    return sample(law, duration_s=duration_s, dt_s=dt_s)


def _check_common(prior, motion):
    if not isinstance(prior, ImuPrior):
        raise ValueError(
            f"prior: expected rotopt.ImuPrior (rotopt.imu.grade(name)), got {type(prior).__name__}"
        )
    if not isinstance(motion, AbstractMotion):
        raise ValueError(f"motion: expected a rotopt.motion motion, got {type(motion).__name__}")


def _statistic(series, statistic):
    """RMS over the saved times (the initial zero included), the last value of ``(N,)``, or
    ``sqrt((rms^2 + last^2) / 2)``."""
    if statistic == "rms":
        return jnp.sqrt(jnp.mean(series**2))
    if statistic == "final":
        return series[-1]
    return jnp.sqrt(0.5 * (jnp.mean(series**2) + series[-1] ** 2))


class Navigation(eqx.Module):
    """Expected horizontal position error of ``prior`` under ``law``, m.

    ``__call__`` is the RMS over the horizon of the RMS horizontal error (``statistic="rms"``:
    ``sqrt(mean_t E|dp_h(t)|^2)`` over the saved times), its final value (``"final"``), both
    (``"both"``, :data:`STATISTICS`), or the ``quantile`` of the horizontal error's magnitude at
    the end (``"quantile"``: e.g. 0.95 for the radius that holds 95 % of the errors of a Gaussian
    with the final East/North covariance, :func:`rotopt.metrics.horizontal_error_quantiles`),
    every error term of the prior included (deterministic coefficients and noise).

    Attributes:
        prior, motion: sensor grade and vehicle motion.
        duration_s, dt_s, save_dt_s, vertical: the horizon, as in :func:`rotopt.covariance`; static.
        statistic: one of :data:`NAV_STATISTICS`; static.
        quantile: probability of ``statistic="quantile"``, in (0, 1); static.
        floor_m: ``(2,)`` the law-invariant floor's ``(rms, final)``, m, or ``None``
            (set by :meth:`with_floor`); used by :meth:`values` only.
        rate_random_walk: :func:`rotopt.covariance`'s ``rate_random_walk``; static. By default
            decided from the prior at construction (``False`` for a prior without one;
            ``None``, left to :func:`rotopt.covariance`, for a traced prior).
    """

    prior: ImuPrior
    motion: AbstractMotion
    duration_s: float = eqx.field(static=True)
    dt_s: float = eqx.field(static=True, default=1.0)
    save_dt_s: float | None = eqx.field(static=True, default=None)
    vertical: Vertical = eqx.field(static=True, default="held")
    statistic: str = eqx.field(static=True, default="rms")
    quantile: float = eqx.field(static=True, default=0.95)
    floor_m: jax.Array | None = None
    rate_random_walk: bool | None = eqx.field(static=True, default=None)

    def __post_init__(self):
        # decided while the prior is concrete, so a jit-compiled objective skips a channel
        # the prior does not have (rotopt.covariance's rate_random_walk)
        if self.rate_random_walk is None and isinstance(self.prior, ImuPrior):
            self.rate_random_walk = has_rate_random_walk(self.prior)

    def __check_init__(self):
        _check_common(self.prior, self.motion)
        time_grid(self.duration_s, self.dt_s, self.save_dt_s)
        vertical_mask(self.vertical)
        if self.statistic not in NAV_STATISTICS:
            raise ValueError(
                f"statistic: expected one of {', '.join(NAV_STATISTICS)}, got {self.statistic!r}"
            )
        if not (isinstance(self.quantile, float) and 0.0 < self.quantile < 1.0):
            raise ValueError(f"quantile: expected a probability within (0, 1), got {self.quantile!r}")

    def _result(self, law):
        return covariance(law, self.prior, self.motion, duration_s=self.duration_s, dt_s=self.dt_s,
                          save_dt_s=self.save_dt_s, vertical=self.vertical, terms=False,
                          rate_random_walk=self.rate_random_walk)  # fmt: skip

    def series_m(self, law):
        """``(t_s, horizontal_rms_m)``: the saved times and the RMS horizontal error, m."""
        r = self._result(law)
        return r.t_s, r.horizontal_rms_m

    def __call__(self, law):
        r = self._result(law)
        if self.statistic == "quantile":
            return horizontal_error_quantiles(r.horizontal_cov_m2[-1], self.quantile)
        return _statistic(r.horizontal_rms_m, self.statistic)

    def floor(self, gimbal_axes=("x", "z")):
        """The law-invariant floor of ``gimbal_axes`` on this objective's horizon
        (:func:`rotopt.invariant_floor`, a :class:`rotopt.FloorResult`)."""
        return invariant_floor(self.prior, self.motion, gimbal_axes=gimbal_axes, duration_s=self.duration_s,
                               dt_s=self.dt_s, save_dt_s=self.save_dt_s, vertical=self.vertical)  # fmt: skip

    def with_floor(self, gimbal_axes=("x", "z"), floor=None) -> "Navigation":
        """The same objective with the floor of ``gimbal_axes`` (:meth:`floor`, or ``floor`` if
        given: a result of it computed already)."""
        h = (self.floor(gimbal_axes) if floor is None else floor).horizontal_rms_m
        return eqx.tree_at(lambda o: o.floor_m, self, jnp.stack([_statistic(h, "rms"), h[-1]]),
                           is_leaf=lambda x: x is None)  # fmt: skip

    def values(self, law) -> dict:
        """``rms_m``, ``final_m``, ``final_quantile_m`` (the ``quantile`` radius at the end) and,
        with a floor, ``floor_rms_m``, ``floor_final_m``, ``excess_rms_m``, ``excess_final_m``
        (``sqrt(rms^2 - floor^2)``)."""
        return self.series_and_values(law)[1]

    def series_and_values(self, law):
        """``((t_s, horizontal_rms_m), values)``: :meth:`series_m` and :meth:`values` from one
        covariance (the law sampled on the horizon's grid, :func:`for_report`)."""
        r = self._result(for_report(law, self.duration_s, self.dt_s))
        h = r.horizontal_rms_m
        q = horizontal_error_quantiles(r.horizontal_cov_m2[-1], self.quantile)
        out = {"rms_m": float(_statistic(h, "rms")), "final_m": float(h[-1]), "final_quantile_m": float(q)}
        if self.floor_m is not None:
            fr, ff = (float(x) for x in self.floor_m)
            out.update(floor_rms_m=fr, floor_final_m=ff, excess_rms_m=float(excess_m(out["rms_m"], fr)),
                       excess_final_m=float(excess_m(out["final_m"], ff)))  # fmt: skip
        return (r.t_s, r.horizontal_rms_m), out


def _position_rows_m(lat_rad, h_m):
    """``(2, 9)``: East and North position error, m, from the 9-state error vector."""
    from rotopt import earth

    r_m, r_n = earth.radii_m(lat_rad)
    rows = jnp.zeros((2, states.N_NAV))
    lat_i, lon_i = states.POS.start, states.POS.start + 1
    rows = rows.at[0, lon_i].set((r_n + h_m) * jnp.cos(lat_rad))
    return rows.at[1, lat_i].set(r_m + h_m)


@eqx.filter_jit
def _system_at_start(motion, mask):
    """``F`` (9x9) at the start of ``motion``, vertical rows masked."""
    pos = motion.initial_position
    kin = kinematics(motion, NoRotation(), jnp.asarray(0.0), pos[0], pos[2])
    return error_matrix(kin) * mask[:, None]


@eqx.filter_jit
def _weights_sqrt(f, h, save_dt_s, n_saves, statistic):
    """``L`` with ``L^T L = W``: ``W = mean_t Psi(t)^T H^T H Psi(t)`` over the saved times
    (``t = 0`` counted, where ``Psi = 0``; ``statistic="rms"``), ``Psi(T)^T H^T H Psi(T)`` at the
    last one (``"final"``) or their mean (``"both"``); ``Psi(t) = int_0^t exp(F s) ds``."""
    n = states.N_NAV
    aug = jnp.zeros((2 * n, 2 * n)).at[:n, :n].set(f).at[:n, n:].set(jnp.eye(n))
    # expm of the whole horizon overflows its scaling; powers of one save step do not.
    step = jsl.expm(aug * save_dt_s)
    _, powers = jax.lax.scan(lambda e, _: (e @ step, e @ step), jnp.eye(2 * n), None, length=n_saves)
    last = h @ powers[-1, :n, n:]
    if statistic == "final":
        return last
    a = jnp.einsum("ij,tjk->tik", h, powers[:, :n, n:]).reshape(-1, n) / math.sqrt(n_saves + 1)
    mean = jnp.linalg.qr(a, mode="r")
    return mean if statistic == "rms" else jnp.concatenate([mean, last]) / math.sqrt(2.0)


def _check_cycle(prior, motion, duration_s, save_dt_s, n_samples, vertical, statistic):
    """Arguments of the cycle objectives checked; ``(n_saves, vertical mask)``."""
    _check_common(prior, motion)
    n_saves, _ = time_grid(duration_s, save_dt_s, save_dt_s)
    mask = vertical_mask(vertical)
    if not (isinstance(n_samples, int) and n_samples >= 16):
        raise ValueError(f"n_samples: expected a whole number >= 16, got {n_samples!r}")
    if statistic not in STATISTICS:
        raise ValueError(f"statistic: expected one of {', '.join(STATISTICS)}, got {statistic!r}")
    return n_saves, mask


def _half_ramp_samples(law, spare: float):
    """``(power of two of samples at most half a ramp apart over spare cycles, period, ramp)``;
    ``None`` for a law without a finite cycle or without flip ramps."""
    period, ramp = float(law.period_s), getattr(law, "ramp_s", None)
    ramp = None if ramp is None else float(np.min(np.asarray(ramp)))
    if not (math.isfinite(period) and ramp is not None and ramp > 0.0):
        return None
    return 2 ** math.ceil(math.log2(spare * period / (0.5 * ramp))), period, ramp


def samples_for(law, spare: float = 2.0) -> int:
    """A power of two of cycle samples that keeps them at most half a ramp apart over
    ``spare`` times ``law``'s cycle (room for a search to lengthen it), at least 4096."""
    need = _half_ramp_samples(law, spare)
    return 4096 if need is None else max(4096, need[0])


def _check_sampling(objective, law) -> None:
    """Warn when the cycle samples are more than half a flip ramp apart: the raised-cosine
    accelerations alias and the gyro-delay terms come out too large."""
    need = _half_ramp_samples(law, 1.0)
    if need is None:
        return
    n, period, ramp = need
    spacing = period / objective.n_samples
    if spacing > 0.5 * ramp:
        warnings.warn(
            f"n_samples: {objective.n_samples} samples over the {period:.0f} s cycle are {spacing:.2f} s "
            f"apart, more than half the {ramp:g} s ramps: the flips alias (use n_samples >= {n})",
            stacklevel=3,
        )


def hull_rate_covariance(motion: AbstractMotion, window_s: float = 3600.0, dt_s: float = 0.05):
    """``Sigma = E[omega_nb^b omega_nb^b^T]``, rad^2/s^2: the vehicle's angular rate covariance in
    body axes, the mean over its first ``window_s`` seconds (for
    :class:`CycleResponse`'s ``hull_rate_cov_rps2``; a ship's sea state, before any turn)."""
    return np.asarray(_hull_rate_covariance(motion, round(window_s / dt_s), float(dt_s)))


@eqx.filter_jit
def _hull_rate_covariance(motion, n, dt_s):
    """One compiled program (eager, the kinematics ran primitive by primitive: 6.2 s against
    1.4 s for a ship, most of it compiling each primitive)."""
    lat, _, h = motion.initial_position
    none = NoRotation()

    def rate(t):
        k = kinematics(motion, none, t, lat, h)
        return k.omega_s_rps - k.C_bn.T @ (k.w_ie_n_rps + k.w_en_n_rps)  # sensor = body without gimbals

    w = jax.lax.map(rate, jnp.arange(n, dtype=float) * dt_s, batch_size=8192)
    return w.T @ w / n


def mean_abs(g, s):
    """``E|g + x|`` for ``x`` Gaussian with zero mean and standard deviation ``s`` (elementwise)."""
    s = jnp.maximum(s, 1e-15)
    return s * jnp.sqrt(2.0 / jnp.pi) * jnp.exp(-(g**2) / (2.0 * s**2)) + g * jax.scipy.special.erf(
        g / (jnp.sqrt(2.0) * s)
    )


def hull_rectification(kin, sigma):
    """``(9, p)``: what a vehicle's rate oscillation of covariance ``sigma`` (body axes, rad^2/s^2)
    adds to the forcing per unit coefficient, averaged over the oscillation, at the kinematics
    ``kin`` of the vehicle at rest.

    Two terms rectify the hull's rates (the others are linear in them and average out). A gyro
    delay ``D = diag(tau)`` forces ``dphi/dt = C_s^n D omegadot^s``; by parts that is a lag plus
    the drift ``-C_s^n (omega^s x D omega^s)``, whose mean over the oscillation is
    ``-C_b^n (Sigma c_i) x c_i`` per unit delay of gyro ``i`` (``c_i`` its axis in body axes):
    zero while every sensor axis lies along a principal axis of ``Sigma``. A scale-factor
    asymmetry ``k_A |omega_i|`` has the mean ``k_A E|omega_i|``, with ``omega_i`` the rate at rest
    along the axis plus the hull's, taken as Gaussian of variance ``c_i^T Sigma c_i`` (for a
    single sinusoid ``E|x|`` is 13 % above the Gaussian's)."""
    axes = kin.C_sb.T  # rows: the sensor axes in body axes
    delay = -jnp.cross(axes @ sigma, axes) @ kin.C_bn.T  # row i: gyro i's drift rate, ENU
    spread = jnp.sqrt(jnp.maximum(jnp.einsum("ij,jk,ik->i", axes, sigma, axes), 1e-30))  # finite slope at 0
    w = kin.omega_s_rps
    asymmetry = -kin.C_sn * (mean_abs(w, spread) - jnp.abs(w))[None, :]  # replaces |w| by E|w + x|
    g = jnp.zeros((states.N_NAV, size(DETERMINISTIC)))
    g = g.at[states.ATT, columns("gyro_delay_s")].set(delay.T)
    return g.at[states.ATT, columns("gyro_asymmetry")].set(asymmetry)


def _forcing_at(objective, law, t, motion=None):
    """``(9, p)``: the forcing per unit coefficient times its sigma (flat deterministic
    coefficients, :data:`rotopt.coefficients.DETERMINISTIC` order) at ``t`` along ``motion``
    (default the objective's), vertical rows masked; the prior and vertical mode are the
    objective's, and its ``hull_rate_cov_rps2`` (if any) adds :func:`hull_rectification`."""
    motion = objective.motion if motion is None else motion
    hull = getattr(objective, "hull_rate_cov_rps2", None)
    std = objective.prior.std
    pos = objective.motion.initial_position
    kin = kinematics(motion, law, t, pos[0], pos[2])
    forcing = forcing_matrix(std.without_noise(), DETERMINISTIC, kin)
    if hull is not None:
        forcing = forcing + hull_rectification(kin, hull)
    return forcing * vertical_mask(objective.vertical)[:, None] * to_vector(std, DETERMINISTIC)[None, :]


def _cycle_forcing(objective, law):
    """``(ts (n,), gs (n, 9, p), span)``: :func:`_forcing_at` at the ``objective.n_samples``
    midpoints of one cycle of ``law`` (of ``objective.duration_s`` for a law without a finite
    cycle), and that span, s."""
    period = law.period_s
    span = jnp.where(jnp.isfinite(period), period, objective.duration_s)
    ts = (jnp.arange(objective.n_samples, dtype=float) + 0.5) / objective.n_samples * span
    return ts, jax.vmap(lambda t: _forcing_at(objective, law, t))(ts), span


class _SeaWaves(AbstractMotion):
    """At rest on a course, with each Euler angle (yaw, pitch, roll) ``s sin(Omega t) + c cos(Omega
    t)``: the sea state of a :class:`rotopt.motion.Ship` written linearly in its amplitudes."""

    lat_rad: jax.Array
    lon_rad: jax.Array
    h_m: jax.Array
    course_rad: jax.Array
    omega_rps: jax.Array  # (3,)
    sin_rad: jax.Array  # (3,)
    cos_rad: jax.Array  # (3,)

    def velocity_enu_mps(self, t):
        return jnp.zeros(3) * t

    def attitude_cbn(self, t):
        return euler_to_dcm(*self._euler_jets(t)[0])

    def attitude_jets(self, t):
        return euler_attitude_jets(*self._euler_jets(t))

    def _euler_jets(self, t):
        """Heading, pitch and roll (rad) at ``t`` (s), with their first and second derivatives."""
        w, s, c = self.omega_rps, self.sin_rad, self.cos_rad
        sin, cos = jnp.sin(w * t), jnp.cos(w * t)
        wave, rate = s * sin + c * cos, w * (s * cos - c * sin)
        accel = -(w**2) * wave
        return (self.course_rad + wave[0], wave[1], wave[2]), tuple(rate), tuple(accel)


SEA_FIELDS = ("gyro_scale", "gyro_axis_rad", "gyro_asymmetry", "gyro_delay_s")
"""The coefficients whose forcing has a part linear in the sea that a law turns into a slow error:
the gyro terms that read the rate, which each flip multiplies by the hull's. Measured
(``CycleResponse`` at rest, the ship design of 2026-12-23,
``experiments/laws/2axis-designed-ship-2026-12-23.json``, navigation grade, 24 h, the default sea
state, each coefficient alone): the sea's linear part adds 75.9 m to the delay term, 57.4 m to
the axis misalignment, 7.0 m to the scale factor and 6.7 m to the asymmetry; 0.2 m or less to
every other coefficient (biases, accelerometer terms, g-sensitivity), which are left out."""


def sea_linear_forcing(objective, law, ts):
    """``[(h (n, 9, p) complex, Omega rad/s), ...]``, one per sinusoid of the sea state
    ``objective.sea`` (a :class:`rotopt.motion.Ship`: yaw, pitch, roll, on its course at rest):
    the part of the forcing (as in :func:`_cycle_forcing`) linear in that sinusoid for the
    coefficients :data:`SEA_FIELDS` (``p`` their flat size, at their sigmas), at the times
    ``ts`` of the first cycle, as ``h = D_0 - i D_{pi/2}``, ``D_phi`` the forcing's derivative in
    the sinusoid's amplitude (at zero amplitude, times the sea's amplitude) with the phase ``phi``.

    A sinusoid ``a sin(Omega t + phi)`` of one Euler angle enters the forcing, to first order in
    ``a``, as ``D_phi(t) = P(t) sin(Omega t + phi) + Q(t) cos(Omega t + phi)``, with ``P`` and ``Q``
    periodic with the law (they hold the law's attitude and gimbal rates: a gyro delay's
    ``-D omegadot`` has the products of the gimbal's rate and the hull's, the scale-factor
    asymmetry ``k sign(omega_g) omega_hull`` during a flip). Then ``D_phi = Re(h e^{i phi})``
    and, in cycle ``m`` of period ``T``, the forcing is the first cycle's times
    ``e^{i Omega m T}``; the response inherits both, and its square averaged over a phase
    uniform in ``[0, 2 pi)`` is half the squared modulus of the complex response."""
    sea, pos, vertical = objective.sea, objective.motion.initial_position, objective.vertical
    mask = vertical_mask(vertical)
    std = objective.prior.std
    flat_sigma = to_vector(std, SEA_FIELDS)
    clean = std.without_noise()
    omega = 2.0 * jnp.pi / sea.period_s
    waves = _SeaWaves(lat_rad=pos[0], lon_rad=pos[1], h_m=pos[2], course_rad=sea.course_rad, omega_rps=omega,
                      sin_rad=jnp.zeros(3), cos_rad=jnp.zeros(3))  # fmt: skip

    def linear(t):  # (9, p, 2, 3): d forcing / d (sine, cosine amplitude of each Euler angle)
        def forcing(amp):
            m = eqx.tree_at(lambda m: (m.sin_rad, m.cos_rad), waves, (amp[0], amp[1]))
            return forcing_matrix(clean, SEA_FIELDS, kinematics(m, law, t, pos[0], pos[2]))

        return jax.jacfwd(forcing)(jnp.zeros((2, 3))) * (mask[:, None] * flat_sigma[None, :])[..., None, None]

    d = jax.vmap(linear)(ts)
    a = sea.amplitude_rad
    return [(jax.lax.complex(d[..., 0, j] * a[j], -d[..., 1, j] * a[j]), omega[j]) for j in range(3)]


def _legs_of(sea, duration_s):
    """``(starts_s, headings_rad, lats_rad, turns_s)``: the legs of ``sea``'s course, each turn
    taken at its midpoint, the latitude at each leg's middle (dead reckoning at the ship's speed
    on a sphere of the meridian radius at the start), and each turn's ``(start_s, duration_s)``
    (within the horizon; one leg and no turn without a sea or without turns)."""
    if sea is None:
        return (0.0,), (None,), (None,), ()
    from rotopt import earth

    course, lat, speed = float(sea.course_rad), float(sea.lat_rad), float(sea.speed_mps)
    starts, headings, windows = [0.0], [course], []
    rate = float(sea.turn_rate_rps)
    turns = zip(np.asarray(sea.turn_start_s).tolist(), np.asarray(sea.turn_angle_rad).tolist())
    for start, angle in sorted(turns):
        course += angle
        dur = float(move_duration_s(angle, rate, TURN_RAMP_S))
        if start + 0.5 * dur < duration_s:
            starts.append(start + 0.5 * dur)
            headings.append(course)
            windows.append((start, dur))
    north_rad_per_s = speed / float(earth.radii_m(lat)[0])
    ends = [*starts[1:], duration_s]
    lats, at = [], lat
    for t0, t1, c in zip(starts, ends, headings):
        lats.append(at + north_rad_per_s * math.cos(c) * 0.5 * (t1 - t0))
        at += north_rad_per_s * math.cos(c) * (t1 - t0)
    return tuple(starts), tuple(headings), tuple(lats), tuple(windows)


def _cycle_response(system, gs, span, times, n_bits, omega_rps=None):
    """``(len(times), 9, p)``: the response from rest at 0 to the forcing ``gs`` (``(n, 9, p)``
    at the midpoints of the first cycle of length ``span``), repeated in cycle ``m`` times
    ``e^{i omega m span}`` (``omega_rps``; ``None``: real, repeated as it is), at ``times``.
    :class:`CycleResponse`'s recursion."""
    n = gs.shape[0]
    d = span / n
    step, half = jsl.expm(system * d), jsl.expm(system * (0.5 * d))
    if omega_rps is not None:
        step, half = step.astype(complex), half.astype(complex)
    weight = jnp.asarray(d).astype(step.dtype)

    def horner(carry, g):
        y, e = carry
        y = step @ y + half @ g * weight
        return (y, step @ e), (y, step @ e)

    eye = jnp.eye(system.shape[0], dtype=step.dtype)
    zero = jnp.zeros(gs.shape[1:], dtype=step.dtype)
    _, (ys, es) = jax.lax.scan(horner, (zero, eye), gs)
    ys = jnp.concatenate([zero[None], ys])  # response from rest at j d, j = 0..n
    es = jnp.concatenate([eye[None], es])  # exp(F j d)

    def phase(k):  # r^k, r = e^{i omega span}
        if omega_rps is None:
            return jnp.ones(())
        return jax.lax.complex(jnp.cos(omega_rps * span * k), jnp.sin(omega_rps * span * k))

    # x_k = sum_{m<k} Phi^(k-1-m) r^m y_n = r^(k-1) sum_{j<k} (Phi / r)^j y_n
    table = _doubling_powers(es[n] / phase(1.0), n_bits, jnp.floor(jnp.max(times) / span))

    def at(t):
        k = jnp.floor(t / span)
        u = (t - k * span) / d
        jf = jnp.clip(jnp.floor(u), 0.0, n - 1.0)
        j = jf.astype(int)
        w = (u - jf).astype(ys.dtype)  # linear in time between the states at j d and (j + 1) d
        x_k = phase(k - 1.0) * (_power_sum(table, k.astype(int)) @ ys[n])
        r = phase(k)
        return (1.0 - w) * (es[j] @ x_k + r * ys[j]) + w * (es[j + 1] @ x_k + r * ys[j + 1])

    return jax.vmap(at)(times)


def _legs_response(starts, systems, gs, span, saves, n_bits, omega_rps=None, kicks=None):
    """``(len(saves), 9, p)``: the response at ``saves`` to a forcing that is ``gs[L]`` (as in
    :func:`_cycle_response`) under the system ``systems[L]`` from each leg's start
    ``starts[L]`` on (``starts[0] = 0``, static; ``systems`` ``(L, 9, 9)``, ``gs`` ``(L, n, 9,
    p)``); ``kicks[L - 1]`` (``(L - 1, 9, p)``, if given) is added to the state at ``starts[L]``.
    Within leg ``L``, ``x(t) = exp(F_L (t - t_L)) (x_L - Y_L(t_L)) + Y_L(t)``, ``Y_L`` the
    response from rest at 0 to ``gs_L`` under ``F_L`` alone, and ``x_{L+1}`` is that at
    ``t_{L+1}`` plus its kick. The legs' responses are one vectorized call; only the hand-over
    from leg to leg is a loop."""
    ends = (*starts[1:], math.inf)
    edges = jnp.asarray([(t0, t1 if math.isfinite(t1) else t0) for t0, t1 in zip(starts, ends)])
    y = jax.vmap(lambda f, g, e: _cycle_response(f, g, span, jnp.concatenate([saves, e]), n_bits, omega_rps))(
        systems, gs, edges
    )
    y_s, y_0, y_1 = y[:, :-2], y[:, -2], y[:, -1]
    if len(starts) == 1:
        return y_s[0]
    later = jnp.asarray(starts[1:])
    after_start = jax.vmap(lambda f, t0: _expm_times(f, jnp.maximum(saves - t0, 0.0)))(systems[1:], later)
    lengths = jnp.asarray((*ends[1:-1], starts[-1])) - later  # the last leg's is not used
    whole = jax.vmap(lambda f, d: _expm_long(f * d))(systems[1:], lengths)
    after_start, whole = after_start.astype(y.dtype), whole.astype(y.dtype)
    total = jnp.where((saves <= ends[0])[:, None, None], y_s[0], 0.0)
    x_l = y_1[0] if kicks is None else y_1[0] + kicks[0]
    for k in range(1, len(starts)):
        dx = x_l - y_0[k]
        inside = (saves > starts[k]) & (saves <= ends[k])
        total = total + jnp.where(inside[:, None, None], after_start[k - 1] @ dx + y_s[k], 0.0)
        if k + 1 < len(starts):
            x_l = whole[k - 1] @ dx + y_1[k]
            if kicks is not None:
                x_l = x_l + kicks[k]
    return total


def _expm_times(system, times):
    """``(len(times), 9, 9)``: ``exp(F t)`` at each of ``times``."""
    return jax.vmap(lambda v: _expm_long(system * v))(times)


LONG_EXPM_SQUARINGS = 32
"""Squarings allowed to :func:`jax.scipy.linalg.expm` of the error model over a leg's length.
Its default, 16, returns NaN where the 1-norm exceeds about ``5.37 * 2**17``: the error
model's 1-norm is about 10 (gravity couples attitude into velocity), so a leg longer than about
72 000 s (20 h) made a ship's criterion NaN (a turn at 1 h on a 24 h horizon). With 32,
``exp(F t)`` is finite to ``t`` of about 5e9 s."""


def _expm_long(a):
    return jsl.expm(a, max_squarings=LONG_EXPM_SQUARINGS)


def _turn_kicks(objective, law):
    """``(turns, 9, p)``: what the legs (:meth:`CycleResponse.leg`, which switch the course at
    each turn's midpoint) leave out of the ship's turns, as an impulse there: the forcing along
    the turn (the ship without its sea, its course turning as it does) less the legs' forcing,
    integrated over the turn at 0.5 s (the rate a misaligned or scale-factor-erred gyro reads
    while the hull turns: 60 deg of turn through 3 arcsec of misalignment is a 3 arcsec kick).
    All turns in one vectorized call, each sampled at midpoints of its own, padded with
    zero-weight points to the longest turn's count."""
    turns = objective.leg_turns_s
    counts = [max(2, math.ceil(dur / 0.5)) for _, dur in turns]
    ts, weights = np.zeros((len(turns), max(counts))), np.zeros((len(turns), max(counts)))
    for k, ((start, dur), n) in enumerate(zip(turns, counts)):
        ts[k] = start
        ts[k, :n] += (np.arange(n) + 0.5) * (dur / n)
        weights[k, :n] = dur / n
    headings, lats = jnp.asarray(objective.leg_headings_rad), jnp.asarray(objective.leg_lats_rad)
    mids = jnp.asarray(objective.leg_starts_s[1:])

    def excess(t, mid, before, after):  # the turn at the latitude of its leg, less that leg
        k = jnp.where(t < mid, before, after)
        leg = objective.leg(headings[k], lats[k])
        turning = eqx.tree_at(lambda m: (m.amplitude_rad, m.lat_rad), objective.sea, (jnp.zeros(3), lats[k]))
        return _forcing_at(leg, law, t, motion=turning) - _forcing_at(leg, law, t)

    def kick(ts_k, w_k, mid, k):
        parts = jax.vmap(excess, in_axes=(0, None, None, None))(ts_k, mid, k, k + 1)
        return jnp.einsum("n,nip->ip", w_k, parts)

    return jax.vmap(kick)(jnp.asarray(ts), jnp.asarray(weights), mids, jnp.arange(len(turns)))


class CycleCriterion(eqx.Module):
    """Cycle-integral criterion: predicted RMS horizontal error of the deterministic coefficients, m.

    Derivation. The navigation errors obey ``x' = F x + g(t)`` (:mod:`rotopt.error_dynamics`)
    with the forcing ``g = G(t) c``, linear in the coefficients ``c`` (``G`` the Jacobian of
    :func:`rotopt.error_dynamics.sensor_forcing`: the projected gyro errors ``-C_s^n dw^s`` in
    the attitude rows, the projected accelerometer errors ``C_s^n df^s`` in the velocity rows).
    Under a law of cycle ``T`` the forcing is ``T``-periodic; split it into its cycle mean
    ``g_bar`` (the residual of the projected errors: what the classic criterion wants to vanish)
    and the zero-mean rest ``g~``, and let ``z(t) = int_0^t g~`` (the integrals of the projected
    errors: bounded and periodic). With ``x = y + z``: ``y' = F y + g_bar + F z(t)``, and
    ``F z = F <z> + F (z - <z>)``; the last part is periodic with zero mean and its effect is
    of second order in ``|F| T`` (the cycle is short next to the Schuler period), so to first
    order ``y`` is the response to the constant forcing

        g_eff = g_bar + F <z>,   <z> = (1/T) int_0^T z dt = -(1/T) int_0^T t g~(t) dt,

    and ``z`` itself has no position rows (the forcing never enters the position directly), so
    the horizontal position error is ``H y``. The response of the error model to a constant
    forcing is ``y(t) = Psi(t) g_eff``, ``Psi(t) = int_0^t exp(F s) ds`` (the top-right block of
    ``expm([[F, I], [0, 0]] t)``), so the weights come from the error model, not by hand: with
    the prior's independent sigmas, the expected squared horizontal error averaged over the
    horizon's saved times is

        J = sum_k sigma_k^2 g_eff,k^T W g_eff,k,   W = mean_t Psi(t)^T H^T H Psi(t),

    ``H`` the East/North metres of the position rows (``statistic="final"``: ``W = Psi(T)^T H^T
    H Psi(T)`` at the horizon's end instead; ``"both"``: the mean of the two). ``__call__`` is
    ``sqrt(J)``: an estimate of :class:`Navigation`'s RMS (or final value) for the
    deterministic coefficients alone (the noise and the
    invariant parts of the floor are the same for every law; housing and rhumb drift are kept,
    as constants). ``F`` is taken at the start of the motion: exact on a fixed base, an
    approximation on a moving vehicle. The cycle is sampled at ``n_samples`` midpoints (the
    midpoint rule is spectrally accurate for a smooth periodic forcing, once the flips' ramps are
    resolved: ``2axis-5min``'s 40 min cycle gives 3951, 1484, 1227, 1225 m with 1024, 2048, 4096,
    8192 samples). A law without a finite cycle (``none``, one-way rotation) is sampled over
    ``duration_s``.

    Accuracy (navigation grade, 58 deg N, 24 h, against the deterministic part of the RMS over
    the horizon from :func:`rotopt.covariance`): ``none`` exact (3554 m), ``2axis-16pos`` 950 m
    against 954 m, but ``1axis-4pos`` 2870 m against 4190 m and ``2axis-5min`` 1225 m against
    2454 m: the neglected ``F (z - <z>)`` is of order ``omega_s T`` (Schuler rate times the
    cycle), not small for cycles of 20-50 min. A warm start and a ranking of nearby laws, not a
    verdict.

    Attributes:
        prior, motion: sensor grade and vehicle motion.
        system: ``(9, 9)`` ``F`` at the start of the motion, vertical rows masked.
        weights_sqrt: ``(m, 9)`` a square root of ``W`` (``W = L^T L``), m per unit forcing.
        duration_s: the horizon ``W`` averages over, s; static.
        n_samples: points per cycle; static.
        vertical: as in :func:`rotopt.covariance`; static.
        statistic: one of :data:`STATISTICS`; static.
    """

    prior: ImuPrior
    motion: AbstractMotion
    system: jax.Array
    weights_sqrt: jax.Array
    duration_s: float = eqx.field(static=True)
    n_samples: int = eqx.field(static=True)
    vertical: Vertical = eqx.field(static=True)
    statistic: str = eqx.field(static=True)

    def __init__(self, prior, motion, *, duration_s: float, save_dt_s: float = 600.0, n_samples: int = 4096,
                 vertical: Vertical = "held", statistic: str = "rms"):  # fmt: skip
        n_saves, mask = _check_cycle(prior, motion, duration_s, save_dt_s, n_samples, vertical, statistic)
        self.prior, self.motion, self.statistic = prior, motion, statistic
        self.duration_s, self.n_samples, self.vertical = float(duration_s), n_samples, vertical
        pos = motion.initial_position
        self.system = _system_at_start(motion, mask)
        self.weights_sqrt = _weights_sqrt(self.system, _position_rows_m(pos[0], pos[2]),
                                          float(save_dt_s), n_saves, statistic)  # fmt: skip

    def effective_forcing(self, law):
        """``(9, p)``: ``g_eff`` per unit coefficient times its sigma (the flat deterministic
        coefficients of the prior, in :data:`rotopt.coefficients.DETERMINISTIC` order)."""
        ts, gs, _ = _cycle_forcing(self, law)
        g_bar = jnp.mean(gs, axis=0)
        z_mean = -jnp.mean(ts[:, None, None] * (gs - g_bar[None]), axis=0)
        return g_bar + self.system @ z_mean

    def __call__(self, law):
        y = self.weights_sqrt @ self.effective_forcing(law)
        return jnp.sqrt(jnp.sum(y**2))

    def values(self, law) -> dict:
        _check_law(law)
        _check_sampling(self, law)
        return {f"cycle_{self.statistic}_m": float(eqx.filter_jit(type(self).__call__)(self, law))}


def _doubling_powers(phi, bits, k_max):
    """``(bits, 2n, 2n)``: ``A^(2^i)`` for ``A = [[phi, I], [0, I]]``, whose ``k``-th power holds
    ``sum_{j<k} phi^j`` top right, for every ``2^i <= k_max`` (traced), and the identity beyond:
    :func:`_power_sum` of ``k <= k_max`` never uses those, and the powers of a ``phi`` that grows
    (the error model of a moving vehicle) overflow there, whose infinities, times the zero
    cotangent of a factor not taken, made the gradient NaN (the ship at 12 kn, 24 h)."""
    n = phi.shape[0]
    eye = jnp.eye(n, dtype=phi.dtype)
    aug = jnp.block([[phi, eye], [jnp.zeros((n, n), dtype=phi.dtype), eye]])

    def square(sq, i):
        sq = jnp.where(2.0**i <= k_max, sq, jnp.eye(2 * n, dtype=phi.dtype))
        return sq @ sq, sq

    _, table = jax.lax.scan(square, aug, jnp.arange(bits, dtype=float))
    return table


def _power_sum(table, k):
    """``sum_{j<k} phi^j`` for a traced whole number ``0 <= k < 2**len(table)``, from the
    binary powers of :func:`_doubling_powers`."""
    n = table.shape[1] // 2

    def body(i, acc):
        return jnp.where((k >> i) & 1, acc @ table[i], acc)

    return jax.lax.fori_loop(0, table.shape[0], body, jnp.eye(2 * n, dtype=table.dtype))[:n, n:]


class CycleResponse(eqx.Module):
    """Deterministic expected horizontal error, m, from one cycle's forcing propagated exactly.

    The cycle-integral view without its first-order truncation. On a fixed base the error model
    is linear with a constant system matrix, ``x' = F x + G(t) c``, and the forcing is periodic
    with the law's cycle ``T``, so one cycle holds everything. With ``n_samples`` midpoints of
    the forcing over a cycle (as in :class:`CycleCriterion`, spacing ``d = T / n``), the
    response from rest within a cycle is the recursion ``y_{i+1} = exp(F d) y_i +
    exp(F d / 2) g_i d`` (the midpoint rule of the variation-of-constants integral), ``y_n`` the
    response to one whole cycle; at the start of cycle ``k`` the error is ``x_k = sum_{j<k}
    Phi^j y_n`` with ``Phi = exp(F T)`` (a geometric sum, taken by binary powers, exact also on
    a resonance where ``I - Phi`` is singular), and at a time ``t = k T + j d`` it is
    ``exp(F j d) x_k + y_j`` (linear in time between samples, so the value is continuous in the
    law's parameters). ``__call__`` is the RMS over the saved times (``statistic="rms"``),
    the final value or both (:data:`STATISTICS`) of ``sqrt(sum_k |H x_k(t)|^2)``, ``x_k`` the
    response to coefficient ``k`` at its sigma: the deterministic part of :class:`Navigation`'s
    value (``2axis-16pos``, 24 h, navigation grade: agrees with :func:`rotopt.covariance` at
    1 s to the midpoint rule's error), for the kinematics at ``n_samples`` points and ``n``
    small matrix steps. ``F`` is taken at the start of the motion: exact on a fixed base, an
    approximation on a moving vehicle. The noise terms (white noise, bias instability) are not
    in it. A law without a finite cycle is sampled over ``duration_s``. Keep the samples at most
    half a flip ramp apart (:func:`samples_for`; ``values`` warns otherwise): farther apart, the
    raised-cosine accelerations alias and the gyro-delay term comes out many times too large
    (the navigation design of 2026-12-16 with doubled dwells, 4236 s cycle: 5197 m with 2048
    samples, 1276 m with 8192).

    On a ship, pass the motion at rest (``Stationary`` at its latitude and heading) and the hull's
    rate covariance ``hull_rate_cov_rps2`` (:func:`hull_rate_covariance` of the ship): the
    forcing then holds the two terms that rectify the sea's oscillation, the gyro delays' drift
    and the scale-factor asymmetry's mean (:func:`hull_rectification`), the law-dependent costs
    of the sea. What is linear in the hull's motion has zero mean over the sea's phases but not
    zero variance: each flip multiplies the hull's rate by the gimbal's and leaves a kick set by
    the sea's phase at that flip (the gimbal x hull products of a delay, the asymmetry's
    ``k sign(omega_g) omega_hull``). Pass the ship as ``sea`` to add it: for each of its yaw,
    pitch and roll sinusoids, the response to the forcing linear in it
    (:func:`sea_linear_forcing`, :data:`SEA_FIELDS`), its square averaged over a uniform phase,
    added to the squared error (exact for a response quadratic in the sea: against the
    covariance at four roll phases a quarter period apart, 2axis-16pos, 2 h, the delay term
    agrees to 0.05 %). With ``sea`` the error also runs along the ship's legs (:meth:`leg`: its
    course, speed and the latitude at each leg's middle between turns, each turn taken at its
    midpoint, ``F`` and the forcing of each leg), and each turn adds the kick the legs miss
    (:func:`_turn_kicks`: the rate a scale-factor-erred or misaligned gyro reads while the hull
    turns). :meth:`on_ship` builds it all from the ship. Against the issue's ship (12 kn, turns
    at 6 h and 14 h), its deterministic error over 24 h is within 4 % of the covariance's RMS
    over eight random sea phases for five laws (``experiments/ship_criterion.py``), where the
    fixed-base response is up to 2 times too small.

    Attributes:
        prior, motion: sensor grade and vehicle motion (with ``sea``: at rest at the ship's start).
        sea: a :class:`rotopt.motion.Ship` whose sea state enters with random phases, and whose
            legs and turns the error runs along, or ``None``.
        leg_starts_s, leg_headings_rad, leg_lats_rad, leg_turns_s: the sea's legs (start, course,
            latitude at the middle) and turns ``(start_s, duration_s)``; static.
        hull_rate_cov_rps2: ``(3, 3)`` the vehicle's rate covariance in body axes, rad^2/s^2, or
            ``None`` (no oscillation).
        system: ``(9, 9)`` ``F`` at the start of the motion, vertical rows masked.
        rows: ``(2, 9)`` East/North metres of the position rows.
        duration_s, save_dt_s, n_samples, vertical, statistic: static.
    """

    prior: ImuPrior
    motion: AbstractMotion
    system: jax.Array
    rows: jax.Array
    hull_rate_cov_rps2: jax.Array | None
    sea: Ship | None
    leg_starts_s: tuple = eqx.field(static=True)
    leg_headings_rad: tuple = eqx.field(static=True)
    leg_lats_rad: tuple = eqx.field(static=True)
    leg_turns_s: tuple = eqx.field(static=True)
    duration_s: float = eqx.field(static=True)
    save_dt_s: float = eqx.field(static=True)
    n_samples: int = eqx.field(static=True)
    vertical: Vertical = eqx.field(static=True)
    statistic: str = eqx.field(static=True)

    def __init__(self, prior, motion, *, duration_s: float, save_dt_s: float = 600.0, n_samples: int = 4096,
                 vertical: Vertical = "held", statistic: str = "rms", hull_rate_cov_rps2=None,
                 sea: Ship | None = None):  # fmt: skip
        _, mask = _check_cycle(prior, motion, duration_s, save_dt_s, n_samples, vertical, statistic)
        if sea is not None and not isinstance(sea, Ship):
            raise ValueError(f"sea: expected a rotopt.motion.Ship (its sea state), got {type(sea).__name__}")
        if sea is not None and not isinstance(motion, Stationary):
            raise ValueError(f"sea: expects the motion at rest (a Stationary at the ship's start), "
                             f"got {type(motion).__name__}")  # fmt: skip
        if sea is not None:
            course, heading = (float(x) / DEG for x in (sea.course_rad, motion.heading_rad))
            if abs(course - heading) > 1e-9:
                raise ValueError(f"sea: its course ({course:g} deg) must be the motion's heading "
                                 f"({heading:g} deg)")  # fmt: skip
        self.sea = sea
        legs = _legs_of(sea, duration_s)
        self.leg_starts_s, self.leg_headings_rad, self.leg_lats_rad, self.leg_turns_s = legs
        if hull_rate_cov_rps2 is not None:
            hull = np.asarray(hull_rate_cov_rps2, dtype=float)
            ok = hull.shape == (3, 3) and np.all(np.isfinite(hull))
            hull = 0.5 * (hull + hull.T) if ok else hull
            if not ok or np.min(np.linalg.eigvalsh(hull)) < -1e-12:
                raise ValueError(
                    "hull_rate_cov_rps2: expected a (3, 3) positive semi-definite covariance, rad^2/s^2, "
                    f"body axes (see rotopt.objectives.hull_rate_covariance), got {hull_rate_cov_rps2!r}"
                )
            hull_rate_cov_rps2 = jnp.asarray(hull)
        self.hull_rate_cov_rps2 = hull_rate_cov_rps2
        self.prior, self.motion, self.statistic = prior, motion, statistic
        self.duration_s, self.save_dt_s = float(duration_s), float(save_dt_s)
        self.n_samples, self.vertical = n_samples, vertical
        pos = motion.initial_position
        self.system = _system_at_start(motion, mask)
        self.rows = _position_rows_m(pos[0], pos[2])

    @classmethod
    def on_ship(cls, prior, ship: Ship, **kwargs) -> "CycleResponse":
        """The ship criterion: ``ship`` (a :class:`rotopt.motion.Ship`) at rest at its start
        (``Stationary`` at its latitude and course), its hull's rate covariance
        (:func:`hull_rate_covariance`) and its sea state and turns (``sea=ship``); ``kwargs`` as
        for the constructor (``duration_s`` required)."""
        if not isinstance(ship, Ship):
            raise ValueError(f"ship: expected a rotopt.motion.Ship, got {type(ship).__name__}")
        rest = Stationary(lat_deg=float(ship.lat_rad) / DEG, lon_deg=float(ship.lon_rad) / DEG,
                          heading_deg=float(ship.course_rad) / DEG)  # fmt: skip
        return cls(prior, rest, hull_rate_cov_rps2=hull_rate_covariance(ship), sea=ship, **kwargs)

    def leg(self, heading_rad, lat_rad) -> "CycleResponse":
        """This objective with the motion the sea's ship cruising on course ``heading_rad`` at
        ``lat_rad`` (its speed, no sea, no turns), and ``F`` there (``system``): one of the
        legs (:attr:`leg_headings_rad`, :attr:`leg_lats_rad`) the error runs along."""
        if self.sea is None:
            raise ValueError("leg: this objective has no sea (a rotopt.motion.Ship); its one leg is itself")
        sea = eqx.tree_at(lambda m: (m.course_rad, m.lat_rad), self.sea, (heading_rad, lat_rad))
        cruise = eqx.tree_at(lambda m: (m.amplitude_rad, m.turn_angle_rad), sea,
                             (jnp.zeros(3), jnp.zeros_like(sea.turn_angle_rad)))  # fmt: skip
        system = _system_at_start(cruise, vertical_mask(self.vertical))
        rows = _position_rows_m(lat_rad, cruise.h_m)
        return eqx.tree_at(lambda o: (o.motion, o.sea, o.system, o.rows), self, (cruise, sea, system, rows))

    def series_m(self, law):
        """``(t_s, horizontal_rms_m)`` at the saved times (from 0), deterministic part, m (with
        ``sea``: and the sea's linear part, its square averaged over the sea's phases). With
        ``sea``, the forcing of every leg (:meth:`leg`) is one vectorized call."""
        saves = jnp.arange(round(self.duration_s / self.save_dt_s) + 1, dtype=float) * self.save_dt_s
        bits = max(1, math.ceil(math.log2(self.duration_s / self.save_dt_s + 2.0)) + 12)
        starts = self.leg_starts_s
        if self.sea is None:
            _, gs, span = _cycle_forcing(self, law)
            systems, rows, gs = self.system[None], self.rows[None], gs[None]
        else:

            def per_leg(heading, lat):
                leg = self.leg(heading, lat)
                ts, gs, span = _cycle_forcing(leg, law)
                parts = sea_linear_forcing(leg, law, ts)
                waves = (jnp.stack([h for h, _ in parts]), jnp.stack([om for _, om in parts]))
                return leg.system, leg.rows, gs, span, waves

            legs = jax.vmap(per_leg)(jnp.asarray(self.leg_headings_rad), jnp.asarray(self.leg_lats_rad))
            systems, rows, gs, span, (waves, omegas) = legs
            span = span[0]  # the law's cycle: the same on every leg
        kicks = _turn_kicks(self, law) if len(starts) > 1 else None
        x = _legs_response(starts, systems, gs, span, saves[1:], bits, kicks=kicks)
        # each save in metres at its leg's latitude
        leg_of = jnp.searchsorted(jnp.asarray(starts), saves[1:], side="left") - 1
        rows = rows[jnp.maximum(leg_of, 0)]
        sq = jnp.sum(jnp.einsum("sij,sjp->sip", rows, x) ** 2, axis=(1, 2))
        if self.sea is not None:
            # yaw, pitch, roll: independent phases, each squared response halved
            def wave(g, omega):
                return _legs_response(starts, systems, g, span, saves[1:], bits, omega_rps=omega)

            z = jax.vmap(wave)(jnp.swapaxes(waves, 0, 1), omegas[0])
            hz = jnp.einsum("sij,wsjp->wsip", rows.astype(z.dtype), z)
            sq = sq + 0.5 * jnp.sum(jnp.real(hz) ** 2 + jnp.imag(hz) ** 2, axis=(0, 2, 3))  # smooth at 0
        # at t = 0 the error is zero; sqrt(0) would give a NaN gradient
        return saves, jnp.concatenate([jnp.zeros(1), jnp.sqrt(sq)])

    def __call__(self, law):
        return _statistic(self.series_m(law)[1], self.statistic)

    def values(self, law) -> dict:
        _check_law(law)
        _check_sampling(self, law)
        return {f"response_{self.statistic}_m": float(eqx.filter_jit(type(self).__call__)(self, law))}


class Calibration(eqx.Module):
    """Calibration time of the chosen coefficients, h: a smooth surrogate for the search.

    With ``s(t) = tau log sum_k exp(log sigma_k(t) / tau)`` (a soft maximum over the chosen
    coefficients of ``log sigma_k``; it exceeds the maximum by at most ``tau log k``),
    ``__call__`` is ``sum_t dt sigmoid((s(t) - log 0.1) / tau_t)`` over the saved times after
    the start, in hours: the time during which the worst coefficient is not yet good, which is
    the time to good when it improves monotonically, and keeps a gradient when all are good
    early (the sigmoid's tail). When the window ends first the sigmoid saturates, so the window's
    length times ``tau_t softplus(gap_T)`` is added (``gap_T`` the soft maximum's distance above
    ``log 0.1`` at the window's end, in units of ``tau_t``): about the window per unit of
    ``log sigma`` still to go, near zero once all are good. ``values`` holds the exact time
    (:func:`rotopt.observability.time_to_good` of the slowest coefficient; ``None`` if some
    coefficient is never good in the window) and the final ``sigma_k``.

    Attributes:
        model: the filter's model (:class:`rotopt.kalman.CalibrationModel`); its law is replaced
            by the law evaluated (and, with a tandem reference, the second SINS keeps its own).
        duration_s, dt_s, save_dt_s: window, RK4 step and saving of the covariance channel; static.
        tau: temperature of the soft maximum, in ``log sigma`` units; static.
        tau_t: temperature of the soft threshold, in ``log sigma`` units; static.
    """

    model: CalibrationModel
    duration_s: float = eqx.field(static=True)
    dt_s: float = eqx.field(static=True, default=1.0)
    save_dt_s: float | None = eqx.field(static=True, default=None)
    tau: float = eqx.field(static=True, default=0.05)
    tau_t: float = eqx.field(static=True, default=0.1)

    def __check_init__(self):
        if not isinstance(self.model, CalibrationModel):
            raise ValueError(
                f"model: expected rotopt.kalman.CalibrationModel, got {type(self.model).__name__}"
            )
        for name in ("tau", "tau_t"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: must be a finite positive number, got {v!r}")

    def filter(self, law):
        """The covariance channel (:class:`rotopt.kalman.FilterResult`) of ``law``."""
        model = eqx.tree_at(lambda m: m.law, self.model, law)
        return covariance_channel(model, duration_s=self.duration_s, dt_s=self.dt_s, save_dt_s=self.save_dt_s)

    def sigma(self, law):
        """``(t_s (N,), sigma_k (N, k))`` of the chosen coefficients."""
        r = self.filter(law)
        return r.t_s, r.sigma_ratio[:, self.model.coefficient_index]

    def __call__(self, law):
        return self._surrogate_h(*self.sigma(law))

    def _surrogate_h(self, t, sig):
        worst = self.tau * jax.nn.logsumexp(jnp.log(sig[1:]) / self.tau, axis=1)
        gap = (worst - math.log(GRADES[0][1])) / self.tau_t
        soft_time_h = jnp.sum(jax.nn.sigmoid(gap) * jnp.diff(t)) / 3600.0
        # Past the window: the window's length per unit of log sigma still above the threshold.
        beyond_h = self.duration_s / 3600.0 * self.tau_t * jax.nn.softplus(gap[-1])
        return soft_time_h + beyond_h

    def values(self, law) -> dict:
        """``surrogate_h`` (``__call__``), ``time_to_good_h`` (slowest chosen coefficient; ``None`` if never
        good in the window), ``slowest`` (its label), ``time_to_good_each_h`` (label -> h, ``None``
        if never good) and ``final_sigma`` (label -> sigma_k)."""
        return self.sigma_and_values(law)[1]

    def sigma_and_values(self, law):
        """``((t_s, sigma_k), values)``: :meth:`sigma` and :meth:`values` from one run of the
        channel (the law sampled on the window's grid, :func:`for_report`)."""
        r = self.filter(for_report(law, self.duration_s, self.dt_s))
        idx = self.model.coefficient_index
        t, sig = r.t_s, r.sigma_ratio[:, idx]
        ttg = time_to_good(r)[idx]
        labels = [r.labels[i] for i in idx]
        final = np.asarray(sig[-1])
        slowest = int(np.argmax(np.where(np.isnan(ttg), np.inf, ttg)))
        return (t, sig), {
            "surrogate_h": float(self._surrogate_h(t, sig)),
            "time_to_good_h": None if np.isnan(ttg).any() else float(np.max(ttg)) / 3600.0,
            "slowest": labels[slowest],
            "time_to_good_each_h": {k: None if np.isnan(s) else float(s) / 3600 for k, s in zip(labels, ttg)},
            "final_sigma": {k: float(v) for k, v in zip(labels, final)},
        }


class Weighted(eqx.Module):
    """``sum_i weights_i * objectives_i(law) / scales_i``: a weighted sum of objectives.

    ``scales`` put the terms on one footing (e.g. metres and hours: a reference value of each);
    ``values`` holds every term's values, keyed ``"0"``, ``"1"``, ... and the total.
    """

    objectives: tuple
    weights: tuple[float, ...] = eqx.field(static=True)
    scales: tuple[float, ...] = eqx.field(static=True)

    def __init__(self, objectives, weights=None, scales=None):
        objectives = tuple(objectives)
        if not objectives:
            raise ValueError("objectives: expected at least one objective")
        n = len(objectives)
        weights = (1.0,) * n if weights is None else tuple(float(w) for w in weights)
        scales = (1.0,) * n if scales is None else tuple(float(s) for s in scales)
        if len(weights) != n or len(scales) != n:
            raise ValueError(
                f"weights, scales: expected {n} values each, got {len(weights)} and {len(scales)}"
            )
        if not all(math.isfinite(w) and w >= 0.0 for w in weights):
            raise ValueError(f"weights: must be finite and >= 0, got {weights}")
        if not all(math.isfinite(s) and s > 0.0 for s in scales):
            raise ValueError(f"scales: must be finite and > 0, got {scales}")
        self.objectives, self.weights, self.scales = objectives, weights, scales

    def __call__(self, law):
        return sum(w * o(law) / s for o, w, s in zip(self.objectives, self.weights, self.scales) if w > 0.0)

    def values(self, law) -> dict:
        out = {str(i): o.values(law) for i, o in enumerate(self.objectives)}
        out["total"] = float(self(law))
        return out


def expectation(objectives) -> Weighted:
    """The mean of several objectives: the same criterion over several motions or priors."""
    objectives = tuple(objectives)
    return Weighted(objectives, weights=(1.0 / max(len(objectives), 1),) * len(objectives))
