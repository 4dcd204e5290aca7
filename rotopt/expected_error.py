"""Expected navigation errors of a sensor grade, by exact linear covariance (no Monte Carlo).

Every deterministic coefficient is a zero-mean Gaussian constant with the prior's standard
deviation: its effect is its sensitivity (forward-mode derivative of the propagator) times its
sigma. The noise terms go through the covariance equation on the state augmented with the bias
processes. The error model is :mod:`rotopt.error_dynamics`.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rotopt import noise, states
from rotopt.coefficients import DETERMINISTIC, size
from rotopt.error_dynamics import (
    error_matrix_stages,
    forcing_matrix,
    noise_input_matrix,
    position_error_enu_m,
)
from rotopt.imu import ImuPrior, to_vector
from rotopt.integrate import (
    MAX_BLOCK_STEPS,
    check_block_steps,
    rk4_affine,
    rk4_lyapunov_forcing,
    rk4_lyapunov_forcing_blocks,
    run_lengths,
    run_sums,
    run_weights,
    scale_columns,
    scan_grid,
    time_grid,
    transition_inputs,
)
from rotopt.kinematics import body_kinematics, grid_kinematics, stages
from rotopt.laws.base import AbstractRotationLaw
from rotopt.laws.sampled import engine_law
from rotopt.motion import AbstractMotion
from rotopt.propagator import check_inputs
from rotopt.states import Vertical, vertical_mask

NOISE_TERMS = tuple(noise.SOURCES)
"""Budget terms of the noise channel: white noise (ARW, VRW), Gauss-Markov bias instability and
rate random walk. They are independent, so their variances add."""


class CovarianceResult(eqx.Module):
    """Expected errors of a grade prior, from exact linear covariance (no Monte Carlo).

    Attributes:
        t_s: ``(N,)`` times, s.
        position_std_m: ``(N, 3)`` East/North/Up 1-sigma, m.
        velocity_std_mps: ``(N, 3)`` ENU 1-sigma, m/s.
        attitude_std_rad: ``(N, 3)`` phi-angle 1-sigma, rad.
        horizontal_rms_m: ``(N,)`` RMS horizontal position error, m.
        horizontal_cov_m2: ``(N, 2, 2)`` covariance of the East/North position error, m^2 (its
            trace is ``horizontal_rms_m ** 2``).
        term_horizontal_rms_m: dict, per deterministic coefficient field and per noise source
            of :data:`NOISE_TERMS`, its own ``(N,)`` RMS horizontal error (their squares add
            up to the total).
        horizontal_sensitivity_m: ``(N, 2, p)`` East/North position error, m, per unit (SI) of
            each deterministic coefficient, in the flat order of
            ``rotopt.imu.to_vector(errors, rotopt.coefficients.DETERMINISTIC)``: the error of any
            correlated combination ``d`` of coefficients is this times ``d``. With the budget
            (``terms=True``) only, else ``None``.
    """

    t_s: jax.Array
    position_std_m: jax.Array
    velocity_std_mps: jax.Array
    attitude_std_rad: jax.Array
    horizontal_rms_m: jax.Array
    horizontal_cov_m2: jax.Array
    term_horizontal_rms_m: dict
    horizontal_sensitivity_m: jax.Array | None


# --- bias processes ---------------------------------------------------------------------------
# A bias process ``beta`` (6 sensor-axis biases, ``beta' = D beta + w``, ``D = diag(decay)``: -1/tau
# for Gauss-Markov, 0 for random walk, ``E[w w] = diag(q)``) drives the navigation errors through
# ``x' = F x + B beta``. The augmented system ``[[F, B], [0, D]]`` is block upper triangular and
# ``D`` diagonal and constant, so its RK4 transition is ``[[M, X], [0, diag(d)]]`` with ``M`` the
# 9-state transition, and its covariance ``[[P_xx, P_xb], [P_xb^T, diag(p_bb)]]`` keeps a
# diagonal bias block: the 15-state covariance equation runs on these blocks, a third of the
# arithmetic of the full 15 x 15 matrices.


def _bias_transition(f, b, decay, dt):
    """``(X, d)``: the bias blocks of the RK4 transition of ``[[F, B], [0, D]]`` (applied to
    ``[0; I]``). ``f`` ``(..., 3, 9, 9)``, ``b`` ``(..., 3, 9, 6)`` at the stage times."""
    beta1 = jnp.ones_like(decay)
    beta2 = 1.0 + 0.5 * dt * decay * beta1
    beta3 = 1.0 + 0.5 * dt * decay * beta2
    beta4 = 1.0 + dt * decay * beta3
    f1, f2 = f[..., 1, :, :], f[..., 2, :, :]
    l1 = scale_columns(b[..., 0, :, :], beta1)
    l2 = f1 @ (0.5 * dt * l1) + scale_columns(b[..., 1, :, :], beta2)
    l3 = f1 @ (0.5 * dt * l2) + scale_columns(b[..., 1, :, :], beta3)
    l4 = f2 @ (dt * l3) + scale_columns(b[..., 2, :, :], beta4)
    x = dt / 6.0 * (l1 + 2.0 * l2 + 2.0 * l3 + l4)
    d = 1.0 + dt / 6.0 * decay * (beta1 + 2.0 * beta2 + 2.0 * beta3 + beta4)
    return x, d


# --- one step as a map ---------------------------------------------------------------------------
# A step of the covariance kernel is the tuple ``(M, m, Q_w, gm, rw)``: the sensitivities go
# ``S <- M S + m``, the white-noise covariance ``P <- M P M^T + Q_w``, and each bias process
# ``(M, X, d, Q)`` of the augmented transition ``T = [[M, X], [0, diag(d)]]`` goes ``P <- T P T^T +
# Q`` on the blocks (``gm``, ``rw``: ``(X, d, Q_xx, Q_xb, q_bb)``):
#
#     P_xx <- M P_xx M^T + Z X^T + X Z^T + Q_xx,   Z = M P_xb + X diag(p_bb) / 2
#     P_xb <- (M P_xb + X diag(p_bb)) diag(d) + Q_xb,   p_bb <- d^2 p_bb + q_bb
#
# Every block is multiplied by ``M`` on the left, so one product ``M [S | P_w | P_xx | P_xb ...]``
# does them all, and one more ``[P_w; P_xx ...] M^T`` the right-hand side: a step is three small
# products instead of eight, which is what a sequential step on a CPU pays for.


def _step(c, step):
    """The covariance state ``c = (S, P_w, p_gm[, p_rw])`` after one step (the rate random walk
    channel only where the prior has one; each bias channel ``p = (P_xx, P_xb, p_bb)``; ``P_w``
    ``None`` where the white noise runs in the Gauss-Markov channel, its forcing ``Q_w`` too)."""
    sens, p_white, *p_bias = c
    mn, mc, qw, *bias = step
    n, p = mn.shape[-1], sens.shape[1]
    white = () if p_white is None else (p_white,)
    left = mn @ jnp.concatenate([sens, *white, *(a for pb in p_bias for a in pb[:2])], axis=1)
    chunks = jnp.split(left, np.cumsum([p, n][: 1 + len(white)] + [n, 6] * len(p_bias))[:-1], axis=1)
    sens, m_white, m_bias = chunks[0] + mc, chunks[1 : 1 + len(white)], chunks[1 + len(white) :]
    squares = jnp.concatenate([*m_white, *m_bias[0::2]], axis=0) @ mn.T
    out = [sens, None if p_white is None else 0.5 * (squares[:n] + squares[:n].T) + qw]
    channels = zip(p_bias, m_bias[1::2], bias, strict=True)
    for i, ((_, _, bb), m_xb, (x, d, q_xx, q_xb, q_bb)) in enumerate(channels, start=len(white)):
        z_xt = (2.0 * m_xb + scale_columns(x, bb)) @ x.T  # 2 Z X^T: xx + xx^T below halves it
        xx = squares[n * i : n * (i + 1)] + z_xt
        xb = scale_columns(m_xb + scale_columns(x, bb), d)
        out.append((0.5 * (xx + xx.T) + q_xx, xb + q_xb, d**2 * bb + q_bb))
    return tuple(out)


# --- a run of steps as a map, on a fixed base -------------------------------------------------------
# Where every step has the same ``M`` (a fixed base), ``s`` steps compose into one map whose
# forcing does not depend on the state, so the forcing of every run of a block is computed at
# once (vectorized: products over the steps, sums over them as matrix products) and only the
# runs' ends are sequential. With ``A_i = M^(s-1-i)`` and the bias columns' suffix sums
# ``Y_i = sum_(j >= i) A_j X_j diag(d)^(j-i)`` (``Y_i = A_i X_i + Y_(i+1) diag(d)``: a reverse
# scan of one ``(9, 6)`` update a step; an associative scan ran as fast and compiled 2-5 s
# longer), the run's transition is ``[[M^s, Y_0], [0, diag(d)^s]]``
# and its forcing ``sum_i Phi_i Q_i Phi_i^T`` with ``Phi_i = [[A_i, Y_(i+1)], [0, diag(d)^(s-1-i)]]``:
# the same sums as :func:`_step` stepped ``s`` times, reassociated.


def _run_forcing(a_pow, maps):
    """The state-independent part of a run of ``s`` steps of the noise channels: ``a_pow``
    ``(s, 9, 9)`` is ``M^(s-1-i)``, ``maps`` the run's ``(Q_w, gm[, rw])`` of :func:`_step`
    (``(s, ...)``; ``Q_w`` may be ``None``). Returns ``(W, (Y_0, XX, XB, BB), ...)``: the white
    channel's forcing and each bias channel's transition column and forcing blocks."""
    qw, *bias = maps

    def sandwich(q):  # sum_i A_i q_i A_i^T
        return jnp.einsum("iab,icb->ac", a_pow @ q, a_pow)

    white = None if qw is None else sandwich(qw)
    out = []
    for x, d, q_xx, q_xb, q_bb in bias:
        d, q_bb = d[0], q_bb[0]
        u = a_pow @ x  # (s, 9, 6)
        # Y_i = u_i + Y_(i+1) diag(d), from the run's end back
        _, y_all = jax.lax.scan(lambda y, u_i: (u_i + scale_columns(y, d),) * 2, jnp.zeros_like(u[0]), u,
                                reverse=True)  # fmt: skip
        y_next = jnp.concatenate([y_all[1:], jnp.zeros_like(y_all[:1])])  # Y_(i+1)
        a_xb = a_pow @ q_xb
        cross = jnp.einsum("iab,icb->ac", a_xb, y_next)
        xx = sandwich(q_xx) + cross + cross.T + jnp.einsum("iab,icb->ac", scale_columns(y_next, q_bb), y_next)
        tail = d[None, :] ** jnp.arange(u.shape[0] - 1, -1, -1, dtype=float)[:, None]  # d^(s-1-i), (s, 6)
        xb = jnp.sum((a_xb + scale_columns(y_next, q_bb)) * tail[:, None, :], axis=0)
        out.append((y_all[0], xx, xb, jnp.sum(tail**2, axis=0) * q_bb))
    return (white, *out)


def _run_apply(c, forcing, m_run, d_run):
    """The noise channels ``c = (P_w, p_gm[, p_rw])`` after a run with ``forcing``
    (:func:`_run_forcing`), ``m_run = M^s`` and each bias channel's ``d^s`` in ``d_run``."""
    p_white, *p_bias = c
    w, *bias = forcing
    out = [None if p_white is None else _sym(m_run @ p_white @ m_run.T + w)]
    for (p_xx, p_xb, bb), (y, f_xx, f_xb, f_bb), d_s in zip(p_bias, bias, d_run, strict=True):
        m_xb = m_run @ p_xb
        cross = m_xb @ y.T
        xx = m_run @ p_xx @ m_run.T + cross + cross.T + scale_columns(y, bb) @ y.T + f_xx
        out.append((_sym(xx), scale_columns(m_xb + scale_columns(y, bb), d_s) + f_xb, d_s**2 * bb + f_bb))
    return tuple(out)


def _sym(a):
    return 0.5 * (a + a.T)


def has_rate_random_walk(prior: ImuPrior) -> bool | None:
    """Whether ``prior`` has a non-zero rate random walk; ``None`` where its values are traced
    (unknown). :class:`rotopt.objectives.Navigation` asks while its prior is concrete."""
    try:
        return bool(np.any(np.asarray(prior.std.noise.rrw)))
    except jax.errors.TracerArrayConversionError:
        return None


@eqx.filter_jit
def _covariance(law, std, motion, dt, n_saves, save_every, vertical, with_terms, block_steps=MAX_BLOCK_STEPS,
                with_rrw=True):
    mask = vertical_mask(vertical)
    n = states.N_NAV
    flat_sigma = to_vector(std, DETERMINISTIC)
    clean = std.without_noise()

    m = std.noise
    white, sigma, tau, rrw = m.white, m.sigma, m.tau_s, m.rrw
    decay_gm, decay_rw, q_gm, q_rw = -1.0 / tau, jnp.zeros(6), 2.0 * sigma**2 / tau, rrw**2

    def per_kin(kin):
        return noise_input_matrix(kin, mask), forcing_matrix(clean, DETERMINISTIC, kin) * mask[:, None]

    per_point = jax.vmap(per_kin)
    if motion.fixed_base:
        # One system matrix and transition for every step; a run of s steps moves the
        # sensitivities by M^s and a sum over its points with weights that depend on s alone.
        pos0 = motion.initial_position
        f_fixed = error_matrix_stages(body_kinematics(motion, 0.0, pos0[0], pos0[2]), mask, True)
        m_fixed = rk4_affine(f_fixed, None, dt)[0]
        weights = {s: run_weights(m_fixed, f_fixed, dt, s) for s in run_lengths(save_every, block_steps)}

    def step_maps(kin):
        """``(M, coef, maps)``: the transition ``M`` (``(9, 9)`` on a fixed base, the same for
        every step; else ``(n, 9, 9)``), the sensitivities' forcing and the noise channels' maps
        ``(n, ...)`` of the steps whose ``2n + 1`` points are ``kin``. The forcing is the
        per-point ``(2n + 1, 9, p)`` on a fixed base, where a run of steps is one product
        (:func:`rotopt.integrate.run_weights`), else each step's ``m`` ``(n, 9, p)``."""
        b_points, b_coef = per_point(kin)
        b = stages(b_points)
        n_steps = b.shape[0]
        if motion.fixed_base:
            f, m_nav, m_coef = f_fixed, m_fixed, None
        else:
            f = error_matrix_stages(kin, mask, fixed_base=False)
            m_nav, m_coef = rk4_affine(f, stages(b_coef), dt)
        q_white = scale_columns(b, white**2) @ jnp.swapaxes(b, -1, -2)
        # Without the budget the white noise runs in the Gauss-Markov channel (the covariance is
        # linear in the noise intensity, so the channel's navigation block is the sum of both).
        qd_white = rk4_lyapunov_forcing(f, q_white, dt) if with_terms else None
        bias = []
        for i, (decay, q) in enumerate(((decay_gm, q_gm), (decay_rw, q_rw))[: 2 if with_rrw else 1]):
            x, d = _bias_transition(f, b, decay, dt)
            q_nav = None if with_terms or i else q_white
            *qd, bb = rk4_lyapunov_forcing_blocks(f, b, decay, q, dt, q_nav)  # d, bb: the same every step
            bias.append((x, jnp.broadcast_to(d, (n_steps, 6)), *qd, jnp.broadcast_to(bb, (n_steps, 6))))
        return m_nav, (b_coef if motion.fixed_base else None), (m_coef, qd_white, *bias)

    def stepped(m_nav, step_inputs, runs, run):
        """Each run of the block step by step: ``(advance, xs)``, ``advance(c, x)`` the state
        after the run whose maps are ``x`` (``xs``: the runs' maps, stacked)."""
        maps, split = transition_inputs(m_nav, step_inputs)

        def step(c, s):
            m_nav, rest = split(s)
            return _step(c, (m_nav, *rest)), None

        return (lambda c, x: jax.lax.scan(step, c, x)[0],
                jax.tree.map(lambda a: a.reshape((runs, run) + a.shape[1:]), maps))  # fmt: skip

    def fixed_runs(coef, step_inputs, runs, run):
        """As :func:`stepped` on a fixed base: every run's forcing at once, the runs' ends in turn."""
        g, powers = weights[run]
        m_run, a_pow = powers[run], powers[run - 1 :: -1]
        noise_maps = jax.tree.map(lambda a: a.reshape((runs, run) + a.shape[1:]), step_inputs[1:])
        forcing = jax.vmap(lambda m: _run_forcing(a_pow, m))(noise_maps)
        d_run = tuple(channel[1][0] ** run for channel in step_inputs[2:])

        def advance(c, x):
            (sens, *noise_c), (increment, f) = c, x
            return (m_run @ sens + increment, *_run_apply(tuple(noise_c), f, m_run, d_run))

        return advance, (run_sums(g, coef, run, dt), forcing)

    def block(carry, k0, n_steps, keep):
        pos, *c = carry
        kin, pos_after = grid_kinematics(motion, law, pos, k0, n_steps, dt)
        m_nav, coef, step_inputs = step_maps(kin)
        # Blocks hold whole save intervals (``keep``: the last step of each) or part of one (a
        # run); the state is saved at the end of each interval only.
        runs = max(len(keep), 1)
        run = n_steps // runs
        if motion.fixed_base and run > 1:
            advance, xs = fixed_runs(coef, step_inputs, runs, run)
        elif motion.fixed_base:  # runs of one step (saves at every step): stepped, faster by a seventh
            g, _ = weights[1]
            advance, xs = stepped(m_nav, (run_sums(g, coef, 1, dt), *step_inputs[1:]), runs, run)
        else:
            advance, xs = stepped(m_nav, step_inputs, runs, run)
        if not keep:
            return (pos_after[-1], *advance(tuple(c), jax.tree.map(lambda a: a[0], xs))), None
        c, saved = jax.lax.scan(lambda c, x: (lambda c: (c, _saved_noise(c)))(advance(c, x)), tuple(c), xs)
        return (pos_after[-1], *c), (pos_after[jnp.array(keep, dtype=int)],) + saved

    def _saved_noise(c):
        sens, p_white, p_gm, *p_rw = c
        zero = jnp.zeros((n, n))
        covs = (zero if p_white is None else p_white, p_gm[0], p_rw[0][0] if with_rrw else zero)
        var = jnp.stack([jnp.diagonal(p) for p in covs])
        pos_cov = jnp.stack([p[states.POS, states.POS] for p in covs])
        return sens, var, pos_cov

    # The Gauss-Markov biases start stationary: their initial covariance is their steady state.
    zero_nav, zero_xb = jnp.zeros((n, n)), jnp.zeros((n, 6))
    p_gm0, p_rw0 = (zero_nav, zero_xb, sigma**2), (zero_nav, zero_xb, jnp.zeros(6))
    bias0 = (p_gm0, p_rw0) if with_rrw else (p_gm0,)
    p_white0 = zero_nav if with_terms else None
    carry0 = (motion.initial_position, jnp.zeros((n, flat_sigma.size)), p_white0, *bias0)
    (pos, sens, noise_var, noise_pos_cov), _ = scan_grid(
        block, carry0, n_saves, save_every, lambda c: (c[0],) + _saved_noise(c[1:]), block_steps
    )
    noise_var, noise_pos_cov = jnp.swapaxes(noise_var, 0, 1), jnp.swapaxes(noise_pos_cov, 0, 1)  # (S, N, ...)
    sens_pos = position_error_enu_m(pos[:, None, :], jnp.swapaxes(sens[:, states.POS, :], -1, -2))
    sens_pos = jnp.swapaxes(sens_pos, -1, -2)  # (N, 3, p): ENU metres per unit coefficient
    sens = jnp.concatenate([sens[:, states.ATT], sens[:, states.VEL], sens_pos], axis=1)
    sens = sens * flat_sigma[None, None, :]
    per_unit = sens_pos[:, :2, :] if with_terms else None
    return _result(std, dt, n_saves, save_every, pos, sens, noise_var, noise_pos_cov, with_terms, per_unit)


def _enu_cov_m2(true_lat_lon_h, cov_lat_lon_h):
    """East/North/Up covariance, m^2, of ``(dlat, dlon, dh)`` covariances ``(..., N, 3, 3)`` at
    the true positions ``(N, 3)``: ``T P T^T`` with ``T`` the map of :func:`position_error_enu_m`."""
    true = jnp.broadcast_to(true_lat_lon_h[..., None, :], cov_lat_lon_h.shape)
    half = position_error_enu_m(true, cov_lat_lon_h)  # rows mapped: P T^T
    return position_error_enu_m(true, jnp.swapaxes(half, -1, -2))


def _result(std, dt, n_saves, save_every, pos, sens, noise_var, noise_pos_cov, with_terms, per_unit):
    """:class:`CovarianceResult` from the scaled sensitivities ``sens`` ``(N, 9, p)`` (attitude,
    velocity, ENU position rows), the noise channel's variances per source and the unscaled
    horizontal sensitivities ``per_unit``."""
    noise_enu = _enu_cov_m2(pos, noise_pos_cov)  # (S, N, 3, 3)
    noise_pos_var = jnp.diagonal(noise_enu, axis1=-2, axis2=-1)
    det_var = jnp.sum(sens**2, axis=-1)
    var_att = det_var[:, 0:3] + jnp.sum(noise_var[..., states.ATT], axis=0)
    var_vel = det_var[:, 3:6] + jnp.sum(noise_var[..., states.VEL], axis=0)
    var_pos = det_var[:, 6:9] + jnp.sum(noise_pos_var, axis=0)
    horizontal = sens[:, 6:8, :]
    cov_en = horizontal @ jnp.swapaxes(horizontal, -1, -2) + jnp.sum(noise_enu[:, :, :2, :2], axis=0)
    terms = {}
    if with_terms:
        # Per-field horizontal RMS: split the coefficient axis back into fields.
        start = 0
        for name in DETERMINISTIC:
            n = size((name,))
            terms[name] = jnp.sqrt(jnp.sum(sens[:, 6:8, start : start + n] ** 2, axis=(1, 2)))
            start += n
        for i, name in enumerate(NOISE_TERMS):
            terms[name] = jnp.sqrt(noise_pos_var[i, :, 0] + noise_pos_var[i, :, 1])
    return CovarianceResult(
        t_s=jnp.arange(n_saves + 1, dtype=float) * (save_every * dt),
        position_std_m=jnp.sqrt(var_pos),
        velocity_std_mps=jnp.sqrt(var_vel),
        attitude_std_rad=jnp.sqrt(var_att),
        horizontal_rms_m=jnp.sqrt(var_pos[:, 0] + var_pos[:, 1]),
        horizontal_cov_m2=cov_en,
        term_horizontal_rms_m=terms,
        horizontal_sensitivity_m=per_unit,
    )


def covariance(
    law: AbstractRotationLaw,
    prior: ImuPrior,
    motion: AbstractMotion,
    *,
    duration_s: float,
    dt_s: float = 1.0,
    save_dt_s: float | None = None,
    vertical: Vertical = "held",
    terms: bool = True,
    block_steps: int = MAX_BLOCK_STEPS,
    rate_random_walk: bool | None = None,
) -> CovarianceResult:
    """Expected navigation errors of a sensor grade, by exact linear covariance.

    Every deterministic coefficient is a zero-mean Gaussian constant with the prior's
    standard deviation: its effect is its sensitivity times its sigma. The forcing is linear
    in the coefficients, so all sensitivities are one ``9 x p`` matrix recursion
    ``S' = F S + B`` (``B`` the forcing's Jacobian in the coefficients). White noise,
    Gauss-Markov bias instability and rate random walk go through the covariance equation
    ``dP/dt = A P + P A^T + Q``, each source on its own: white noise on the 9 navigation errors,
    each bias process on the 9 errors augmented with its 6 biases, so each is its own budget
    term. All these parts are independent and their variances add.

    One jit-compiled kernel: ``covariance`` runs under ``jax.jit``, ``jax.vmap`` and
    ``jax.grad`` in the law's parameters and the prior (``duration_s``, ``dt_s``,
    ``save_dt_s``, ``vertical`` and ``terms`` are static). ``terms=False`` leaves
    ``term_horizontal_rms_m`` empty, for objectives that want only the total, and runs the white
    noise in the Gauss-Markov channel (one channel fewer; the same totals to rounding).
    ``block_steps``: as for :func:`rotopt.propagate` (smaller under ``jax.vmap`` over many laws).
    ``rate_random_walk`` (static): whether the rate random walk channel runs. A prior without
    one (every built-in grade) has a zero variance there from start to end, and skipping the
    channel saves a third of the kernel; ``None`` skips it where the prior's values are known
    to be zero (a concrete prior) and runs it otherwise (a traced one). ``False`` with a known
    non-zero rate random walk is an error.
    """
    if not isinstance(prior, ImuPrior):
        raise ValueError(
            f"prior: expected rotopt.ImuPrior (rotopt.imu.grade(name)), got {type(prior).__name__}"
        )
    check_inputs(law, prior.std, motion)
    n_saves, save_every = time_grid(duration_s, dt_s, save_dt_s)
    vertical_mask(vertical)
    has_rrw = has_rate_random_walk(prior)
    if rate_random_walk is None:
        rate_random_walk = has_rrw is not False
    elif not rate_random_walk and has_rrw:
        raise ValueError("rate_random_walk: False, but the prior has a non-zero rate random walk")
    return _covariance(engine_law(law), prior.std, motion, float(dt_s), n_saves, save_every, vertical,
                       bool(terms), check_block_steps(block_steps), bool(rate_random_walk))  # fmt: skip
