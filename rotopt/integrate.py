"""Fixed-step time stepping shared by the engines: RK4 on pytrees, and a saving scan.

The engines' right-hand sides depend on time only through the kinematics at the RK4 stage
times ``t, t + dt/2, t + dt``; :func:`rk4_step` takes the right-hand side as a function of the
stage index (0, 1, 1, 2), so those kinematics are evaluated once per stage time, batched.

The saving scan runs ``n_saves`` chunks of ``save_every`` steps; each chunk is rematerialized
under reverse-mode differentiation (``jax.checkpoint``), so a gradient through a 24 h run
stores one carry per saved point instead of every intermediate of every step.

The linear engines do not step a right-hand side: on a linear system ``x' = F(t) x + u(t)`` one
RK4 step is an affine map ``x_next = M x + m`` (:func:`rk4_affine`), and on a covariance
equation ``P' = A P + P A^T + Q`` it is ``P_next = M P M^T + Q_d`` to the same fourth order
(:func:`rk4_lyapunov_forcing`). Those maps are computed for a whole block of steps at once
(vectorized over the time grid), and only the recursion is sequential (:func:`scan_grid`).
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
    return jax.tree.map(lambda yi, a, b, c, d: yi + dt / 6 * (a + 2 * b + 2 * c + d), y, k1, k2, k3, k4)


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
        raise ValueError(f"save_dt_s: must be a whole multiple of dt_s={dt_s} s, got {save_dt_s} s")
    n_saves = round(float(duration_s) / float(save_dt_s))
    # Only float rounding is forgiven: a horizon off the grid by more is an error, not rounded.
    if n_saves < 1 or abs(n_saves * float(save_dt_s) - float(duration_s)) > 1e-9 * float(duration_s):
        raise ValueError(
            f"duration_s: must be a whole multiple of save_dt_s={save_dt_s} s, got {duration_s} s"
        )
    return n_saves, save_every


def rk4_weights(f_stages, dt):
    """``(W0, W1)`` ``(..., n, n)``: one RK4 step of ``x' = F x + u`` is
    ``dt/6 (W0 u_0 + W1 u_1 + u_2)`` in the forcing at the stage times.

    Expanding the stages ``l1 = u_0``, ``l2 = u_1 + dt/2 F_1 l1``, ``l3 = u_1 + dt/2 F_1 l2``,
    ``l4 = u_2 + dt F_2 l3`` in ``l1 + 2 l2 + 2 l3 + l4``::

        W0 = I + dt F_1 + dt^2/2 F_1^2 + dt^3/4 F_2 F_1^2,   W1 = 4 I + dt (F_1 + F_2) + dt^2/2 F_2 F_1

    (``F_0`` enters only through ``u_0 = F_0 x``). Three ``n x n`` products, after which the
    step costs two products with the forcing instead of three, and no intermediate stages.
    """
    f1, f2 = f_stages[..., 1, :, :], f_stages[..., 2, :, :]
    eye = jnp.broadcast_to(jnp.eye(f_stages.shape[-1]), f1.shape)
    f1f1, f2f1 = f1 @ f1, f2 @ f1
    w0 = eye + dt * f1 + (0.5 * dt**2) * f1f1 + (0.25 * dt**3) * (f2f1 @ f1)
    w1 = 4.0 * eye + dt * (f1 + f2) + (0.5 * dt**2) * f2f1
    return w0, w1


def rk4_affine(f_stages, u_stages, dt):
    """One RK4 step of ``x' = F x + u`` as the affine map ``x_next = M x + m``.

    Args:
        f_stages: ``(..., 3, n, n)`` the system matrix at the stage times of
            :data:`STAGE_FRACTIONS`.
        u_stages: ``(..., 3, n, p)`` the forcing there (``p`` columns: a matrix forcing
            propagates ``p`` sensitivities at once), or ``None`` for the transition alone.
        dt: step, s.

    Returns:
        ``(M, m)``: ``(..., n, n)`` and ``(..., n, p)`` (``m`` is ``None`` without forcing).
        Applied to ``x`` they give (up to rounding) :func:`rk4_step` on the same system: both
        are ``dt/6 (W0 u_0 + W1 u_1 + u_2)`` of :func:`rk4_weights`, ``M`` with ``u = F`` plus ``I``.
    """
    w0, w1 = rk4_weights(f_stages, dt)

    def weighted(u):
        return dt / 6.0 * (w0 @ u[..., 0, :, :] + w1 @ u[..., 1, :, :] + u[..., 2, :, :])

    m_mat = jnp.broadcast_to(jnp.eye(f_stages.shape[-1]), w0.shape) + weighted(f_stages)
    return m_mat, None if u_stages is None else weighted(u_stages)


def transition_powers(m_mat, count):
    """``(count, n, n)``: ``M^0 .. M^(count - 1)`` of one ``(n, n)`` transition, by doubling
    (``log2(count)`` batched products, not ``count`` sequential ones)."""
    powers, top = jnp.eye(m_mat.shape[-1])[None], m_mat
    while powers.shape[0] < count:
        powers = jnp.concatenate([powers, top @ powers])
        top = top @ top
    return powers[:count]


def run_weights(m_mat, f_stages, dt, steps):
    """``(G, powers)``: ``steps`` RK4 steps of ``x' = F x + u`` with one transition ``M`` for
    every step (a fixed base) as one linear map of the forcing at their ``2 steps + 1`` points.

    The recursion ``x_{k+1} = M x_k + m_k`` (:func:`rk4_affine`'s ``m_k = dt/6 (W0 u_{2k} + W1
    u_{2k+1} + u_{2k+2})``) ends at ``M^steps x_0 + sum_k M^(steps-1-k) m_k``, and the sum is
    ``sum_q G_q u_q + dt/6 u_{2 steps}`` over the points ``q < 2 steps``: point ``2k`` weighs
    ``dt/6 (M^(steps-1-k) W0 + M^(steps-k))`` (the start of step ``k`` and the end of step ``k -
    1``; the first point only the former) and point ``2k + 1`` weighs ``dt/6 M^(steps-1-k) W1``.
    ``G`` is ``(n, 2 steps n)``, the points' weights side by side, so that the sum over a run of
    point-first forcings ``(2 steps, n, p)`` is one matrix product; the same sum as the recursion,
    reassociated (equal to rounding). ``powers``: ``(steps + 1, n, n)``, ``M^0 .. M^steps``.
    ``f_stages``: ``(3, n, n)``, the system at the stages."""
    w0, w1 = rk4_weights(f_stages, dt)
    powers = transition_powers(m_mat, steps + 1)
    before_end = powers[steps - 1 :: -1]  # M^(steps-1-k), k = 0 .. steps-1
    even = (before_end @ w0).at[1:].add(before_end[:-1])
    g = (dt / 6.0) * jnp.stack([even, before_end @ w1], axis=1)  # (steps, 2, n, n): points 2k, 2k+1
    n = m_mat.shape[-1]
    return jnp.moveaxis(g.reshape(2 * steps, n, n), 1, 0).reshape(n, 2 * steps * n), powers


def run_sums(g, u, steps, dt):
    """``(runs, n, p)``: :func:`run_weights`' sum for each run of ``steps`` steps in the
    point-first forcing ``u`` ``(2 runs steps + 1, n, p)`` (consecutive runs share their end
    points)."""
    runs = (u.shape[0] - 1) // (2 * steps)
    inner = u[:-1].reshape(runs, -1, u.shape[-1])  # (runs, 2 steps n, p): a reshape, not a copy
    return jnp.broadcast_to(g, (runs, *g.shape)) @ inner + (dt / 6.0) * u[2 * steps :: 2 * steps]


def transition_inputs(m_mat, maps):
    """``(xs, split)`` for a ``lax.scan`` over steps whose transition ``m_mat`` is either one
    ``(n, n)`` matrix for every step (a fixed base, closed over) or ``(steps, n, n)`` (scanned
    with the other per-step ``maps``): ``split(x)`` of a scanned element is ``(M, maps_k)``."""
    if m_mat.ndim == 2:
        return maps, lambda x: (m_mat, x)
    return (m_mat, maps), lambda x: x


def rk4_lyapunov_forcing(a_stages, q_stages, dt):
    """``Q_d`` ``(..., n, n)``: one RK4 step of ``P' = A P + P A^T + Q`` from ``P = 0``.

    With ``M`` the RK4 transition of ``A`` (:func:`rk4_affine`), ``P_next = M P M^T + Q_d``
    has a local error of order ``dt^5``, as RK4 on the covariance equation itself: ``M``
    approximates the transition ``Phi`` and ``Q_d`` the integral of ``Phi Q Phi^T`` over the
    step, each to fourth order. ``a_stages``, ``q_stages``: ``(..., 3, n, n)`` at the stage times.
    """

    def sym(x):
        return x + jnp.swapaxes(x, -1, -2)

    a1, a2 = a_stages[..., 1, :, :], a_stages[..., 2, :, :]
    q0, q1, q2 = q_stages[..., 0, :, :], q_stages[..., 1, :, :], q_stages[..., 2, :, :]
    k1 = q0
    k2 = q1 + sym(0.5 * dt * (a1 @ k1))
    k3 = q1 + sym(0.5 * dt * (a1 @ k2))
    k4 = q2 + sym(dt * (a2 @ k3))
    return dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def scale_columns(a, v):
    """``a * v`` with ``v`` ``(k,)`` scaling the last axis of ``a`` (ranks made explicit)."""
    return a * jnp.expand_dims(v, tuple(range(a.ndim - 1)))


def rk4_lyapunov_forcing_blocks(f, b, decay, q, dt, q_nav=None):
    """:func:`rk4_lyapunov_forcing` of a state driven by constants or bias processes, on blocks.

    The system is ``[[F, B], [0, diag(decay)]]`` (``decay``: 0 for constants and random walks,
    ``-1/tau`` for Gauss-Markov biases) with the white-noise intensity ``diag(Q_nav, diag(q))``
    (``Q_nav`` zero when ``q_nav`` is ``None``). Block upper triangular with a constant diagonal
    lower block, so ``Q_d`` keeps a diagonal lower block and its RK4 stages run on the blocks:
    ``(xx (..., n, n), xb (..., n, m), bb (m,))``.

    Args:
        f: ``(..., 3, n, n)``, ``b``: ``(..., 3, n, m)``, ``q_nav``: ``(..., 3, n, n)`` at the
            stage times; ``decay``, ``q``: ``(m,)``; ``dt``: step, s.
    """
    zero_xx = jnp.zeros(b.shape[:-3] + f.shape[-2:])  # ``f`` may lack the step axis ``b`` has
    k = (zero_xx if q_nav is None else q_nav[..., 0, :, :], jnp.zeros(b.shape[:-3] + b.shape[-2:]), q)
    total = k
    for h, stage, weight in ((0.5 * dt, 1, 2.0), (0.5 * dt, 1, 2.0), (dt, 2, 1.0)):
        fs, bs = f[..., stage, :, :], b[..., stage, :, :]
        xx, xb, bb = k
        a_xx = fs @ xx + bs @ jnp.swapaxes(xb, -1, -2)
        xx = h * (a_xx + jnp.swapaxes(a_xx, -1, -2))
        k = (
            xx if q_nav is None else q_nav[..., stage, :, :] + xx,
            h * (fs @ xb + scale_columns(bs, bb) + scale_columns(xb, decay)),
            q + 2.0 * h * decay * bb,
        )
        total = jax.tree.map(lambda t, ki, w=weight: t + w * ki, total, k)
    return jax.tree.map(lambda t: dt / 6.0 * t, total)


MAX_BLOCK_STEPS = 1024
"""Steps whose maps are computed at once (vectorized) by :func:`scan_grid`: large enough to
amortize the per-block overhead, small enough that a block's matrices stay in cache-sized
memory (a block of sensitivity forcings is ``3 * 1024 * 9 * 45`` floats, 10 MB)."""


def check_block_steps(block_steps) -> int:
    """``block_steps`` as a Python int from 1 to 1e6; a ValueError naming it otherwise."""
    if isinstance(block_steps, bool) or not isinstance(block_steps, int) or not 1 <= block_steps <= 10**6:
        raise ValueError(f"block_steps: must be a whole number of steps from 1 to 1e6, got {block_steps!r}")
    return block_steps


def _saves_per_block(n_saves, most):
    """Save intervals (or steps) per block: a divisor of ``n_saves`` (one block shape, compiled
    once) unless the largest one that fits is under a quarter of ``most``; then ``most`` and a
    remainder."""
    most = max(1, min(n_saves, most))
    divisor = max(d for d in range(1, most + 1) if n_saves % d == 0)
    return divisor if 4 * divisor >= most else most


def run_lengths(save_every, max_steps=MAX_BLOCK_STEPS) -> tuple:
    """The lengths, in steps, of the runs at whose ends :func:`scan_grid`'s blocks need the
    state: ``n_steps // max(len(keep), 1)`` of every ``block`` call, a save interval or the
    parts a longer one is split into."""
    if save_every <= max_steps:
        return (save_every,)
    sub_steps, _, rest = _split_interval(save_every, max_steps)
    return (sub_steps, rest) if rest else (sub_steps,)


def _split_interval(save_every, max_steps):
    """``(sub_steps, n_sub, rest)``: a save interval longer than a block, as ``n_sub`` blocks of
    ``sub_steps`` steps (a divisor of the interval if one fits) and a last one of ``rest``."""
    sub_steps = _saves_per_block(save_every, max_steps)
    return (sub_steps, *divmod(save_every, sub_steps))


def scan_grid(block, carry0, n_saves, save_every, save, max_steps=MAX_BLOCK_STEPS):
    """Run ``n_saves * save_every`` steps in blocks and return the saved values.

    ``block(carry, k0, n, keep)`` advances ``carry`` over the ``n`` steps ``k0 .. k0 + n - 1``
    (``k0`` traced, ``n`` and ``keep`` static) and returns ``(carry, kept)``: ``save`` of the
    state after each step at the local indices ``keep`` (a tuple), stacked. Blocks hold whole
    save intervals when an interval is short, or split a long interval. Each block is
    rematerialized under reverse-mode differentiation (``jax.checkpoint``), so a gradient
    stores one carry per block plus one block's intermediates.

    Returns ``save(carry)`` at the start and after every ``save_every`` steps (``n_saves + 1``
    entries, stacked) and the final carry.
    """
    if save_every <= max_steps:
        per_block = _saves_per_block(n_saves, max_steps // save_every)
        length = per_block * save_every
        keep = tuple(range(save_every - 1, length, save_every))
        n_blocks, rest = divmod(n_saves, per_block)

        @jax.checkpoint
        def body(carry, i):
            return block(carry, i * length, length, keep)

        carry, kept = jax.lax.scan(body, carry0, jnp.arange(n_blocks))
        kept = jax.tree.map(lambda a: a.reshape((n_blocks * per_block,) + a.shape[2:]), kept)
        if rest:
            carry, last = block(carry, n_blocks * length, rest * save_every, keep[:rest])
            kept = jax.tree.map(lambda a, b: jnp.concatenate([a, b], axis=0), kept, last)
    else:
        sub_steps, n_sub, rest = _split_interval(save_every, max_steps)

        @jax.checkpoint
        def sub(carry, k0):
            return block(carry, k0, sub_steps, ())[0], None

        def interval(carry, i):
            k0 = i * save_every
            carry, _ = jax.lax.scan(sub, carry, k0 + sub_steps * jnp.arange(n_sub))
            if rest:
                carry = jax.checkpoint(lambda c: block(c, k0 + n_sub * sub_steps, rest, ())[0])(carry)
            return carry, save(carry)

        carry, kept = jax.lax.scan(interval, carry0, jnp.arange(n_saves))
    first = save(carry0)
    stacked = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b], axis=0), first, kept)
    return stacked, carry
