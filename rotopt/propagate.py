"""The linear SINS error propagator: 9 navigation errors driven by rotated sensor errors.

Conventions (the one place they are written down):

* Navigation frame ENU; body right-forward-up; sensor frame ``s`` rotates in the body by the
  gimbal law, ``C_s^n = C_b^n C_s^b(t)``.
* All errors are computed minus true. Attitude error is the phi-angle: the computed
  navigation frame is the true one rotated by the small vector ``phi`` (ENU components, rad),
  ``C_b^{n'} = (I - [phi x]) C_b^n``. For a level vehicle the heading error (clockwise from
  North, computed minus true) is ``+phi_U``.
* Velocity error ``dv = v_computed - v_true`` in ENU, m/s. Position error: latitude and
  longitude in rad and height in m internally; reported as East/North/Up metres,
  ``(dlon (R_N + h) cos(lat), dlat (R_M + h), dh)``.

Error dynamics (phi-angle model, cf. Titterton & Weston ch. 12, PSINS ``etm``)::

    dphi/dt = -omega_in^n x phi + d omega_in^n - C_s^n dw^s - C_b^n w_housing - w_rhumb
    ddv/dt  = f^n x phi + v x (2 d omega_ie^n + d omega_en^n) - (2 omega_ie^n + omega_en^n) x dv
              + C_s^n df^s + dg^n
    dlat/dt = dv_N/(R_M+h) - v_N dh/(R_M+h)^2
    dlon/dt = dv_E sec/(R_N+h) + v_E sec tan dlat/(R_N+h) - v_E sec dh/(R_N+h)^2
    dh/dt   = dv_U

With ``vertical="held"`` (the marine default: height comes from outside) ``dv_U`` and ``dh``
stay zero; ``vertical="free"`` integrates the unstable vertical channel.

Integration is classic RK4 with fixed step ``dt_s``; the true position is integrated in the
same scan (see :func:`rotopt.kinematics.step_kinematics`). Everything is jit-compiled and
differentiable (grad, jacfwd, vmap) in the law's parameters and the error coefficients.
"""

from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from rotopt import earth, states
from rotopt.imu import DETERMINISTIC, ImuErrors, ImuPrior
from rotopt.integrate import rk4_step, scan_saved, time_grid
from rotopt.kinematics import Kinematics, step_kinematics
from rotopt.laws.base import AbstractRotationLaw
from rotopt.motion import AbstractMotion
from rotopt.rotations import skew

Vertical = Literal["held", "free"]


def error_matrix(kin: Kinematics):
    """System matrix ``F`` (9x9) of the navigation error state at one instant."""
    lat, h, v = kin.lat_rad, kin.h_m, kin.v_n_mps
    r_m, r_n = earth.radii_m(lat)
    rmh, rnh = r_m + h, r_n + h
    s, c = jnp.sin(lat), jnp.cos(lat)
    tl, sec = s / c, 1.0 / c
    om = earth.OMEGA_IE_RPS
    v_e, v_n = v[0], v[1]
    w_in = kin.w_ie_n_rps + kin.w_en_n_rps
    z = 0.0 * lat

    # d omega_en^n / d dv and the position partials of d omega_ie^n and d omega_en^n.
    m_av = jnp.array([[0.0, -1.0 / rmh, 0.0], [1.0 / rnh, 0.0, 0.0], [tl / rnh, 0.0, 0.0]])
    d_en_dp = jnp.stack(
        [
            jnp.stack([z, z, v_n / rmh**2]),
            jnp.stack([z, z, -v_e / rnh**2]),
            jnp.stack([v_e * sec**2 / rnh, z, -v_e * tl / rnh**2]),
        ]
    )
    d_ie_dp = jnp.stack([jnp.stack([z, z, z]), jnp.stack([-om * s, z, z]), jnp.stack([om * c, z, z])])

    m_aa = -skew(w_in)
    m_ap = d_ie_dp + d_en_dp
    m_va = skew(kin.f_n_mps2)
    m_vv = skew(v) @ m_av - skew(2.0 * kin.w_ie_n_rps + kin.w_en_n_rps)
    m_vp = skew(v) @ (2.0 * d_ie_dp + d_en_dp)
    m_vp = m_vp.at[2, 2].add(kin.g_up_gradient_ps2)
    m_pv = jnp.array([[0.0, 1.0 / rmh, 0.0], [sec / rnh, 0.0, 0.0], [0.0, 0.0, 1.0]])
    m_pp = jnp.stack(
        [
            jnp.stack([z, z, -v_n / rmh**2]),
            jnp.stack([v_e * sec * tl / rnh, z, -v_e * sec / rnh**2]),
            jnp.stack([z, z, z]),
        ]
    )
    zero = jnp.zeros((3, 3))
    return jnp.block([[m_aa, m_av, m_ap], [m_va, m_vv, m_vp], [zero, m_pv, m_pp]])


def sensor_forcing(errors: ImuErrors, kin: Kinematics, gyro_extra_s=0.0, accel_extra_s=0.0):
    """Forcing ``u`` (9,) of the error state from the IMU errors at one instant.

    ``gyro_extra_s`` / ``accel_extra_s`` add sensor-frame errors (noise realizations).
    """
    dw_s, df_s = errors.errors_at_s(kin)
    dw_s, df_s = dw_s + gyro_extra_s, df_s + accel_extra_s
    dw_n = kin.C_sn @ dw_s + kin.C_bn @ errors.housing_drift_rps + errors.rhumb_drift_rps
    return jnp.concatenate([-dw_n, kin.C_sn @ df_s, jnp.zeros(3)])


def _vertical_mask(vertical: str):
    if vertical not in ("held", "free"):
        raise ValueError(f"vertical: must be 'held' or 'free', got {vertical!r}")
    m = jnp.ones(states.N_NAV)
    if vertical == "held":
        m = m.at[states.VEL_U].set(0.0).at[states.HEIGHT].set(0.0)
    return m


def position_error_enu_m(true_lat_lon_h, error_lat_lon_h):
    """Position error in East/North/Up metres from ``(dlat, dlon, dh)`` at the true position."""
    lat, h = true_lat_lon_h[..., 0], true_lat_lon_h[..., 2]
    r_m, r_n = earth.radii_m(lat)
    return jnp.stack(
        [
            error_lat_lon_h[..., 1] * (r_n + h) * jnp.cos(lat),
            error_lat_lon_h[..., 0] * (r_m + h),
            error_lat_lon_h[..., 2],
        ],
        axis=-1,
    )


class PropagationResult(eqx.Module):
    """Error histories at the saved times (``N = duration / save_dt + 1`` rows).

    Attributes:
        t_s: ``(N,)`` times, s.
        attitude_error_rad: ``(N, 3)`` phi-angle, ENU components, rad.
        velocity_error_mps: ``(N, 3)`` ENU, m/s.
        position_error_m: ``(N, 3)`` East/North/Up, m.
        lat_lon_h_error: ``(N, 3)`` latitude (rad), longitude (rad), height (m) errors.
        true_lat_lon_h: ``(N, 3)`` true latitude (rad), longitude (rad), height (m).
    """

    t_s: jax.Array
    attitude_error_rad: jax.Array
    velocity_error_mps: jax.Array
    position_error_m: jax.Array
    lat_lon_h_error: jax.Array
    true_lat_lon_h: jax.Array

    @property
    def horizontal_error_m(self):
        """``(N,)`` horizontal position error, m."""
        return jnp.hypot(self.position_error_m[..., 0], self.position_error_m[..., 1])

    @property
    def state(self):
        """``(N, 9)`` error state in the order of :mod:`rotopt.states`."""
        return jnp.concatenate(
            [self.attitude_error_rad, self.velocity_error_mps, self.lat_lon_h_error], axis=-1
        )


def _check_inputs(law, errors, motion):
    if not isinstance(law, AbstractRotationLaw):
        raise ValueError(f"law: expected a rotation law (rotopt.laws.get(name)), got {type(law).__name__}")
    if not isinstance(errors, ImuErrors):
        raise ValueError(f"errors: expected rotopt.ImuErrors, got {type(errors).__name__}")
    if not isinstance(motion, AbstractMotion):
        raise ValueError(f"motion: expected a rotopt.motion motion, got {type(motion).__name__}")


def _initial_state(initial_error):
    if initial_error is None:
        return jnp.zeros(states.N_NAV)
    x0 = jnp.asarray(initial_error, dtype=float)
    if x0.shape != (states.N_NAV,):
        raise ValueError(
            f"initial_error: expected shape (9,) (phi rad, dv m/s, dlat rad, dlon rad, dh m), got {x0.shape}"
        )
    return x0


@eqx.filter_jit
def _propagate(law, errors, motion, x0, key, dt, n_saves, save_every, vertical):
    mask = _vertical_mask(vertical)
    p0 = motion.initial_position

    def step(k, carry):
        (pos, x), gm, rw = carry
        t = k.astype(float) * dt
        if key is None:
            noise, gm_next, rw_next = jnp.zeros(6), gm, rw
        else:
            noise, gm_next, rw_next = errors.noise_step(key, k, dt, gm, rw)
        kin, pos_next = step_kinematics(motion, law, t, pos, dt)
        f_mat = jax.vmap(error_matrix)(kin)
        u = jax.vmap(sensor_forcing, in_axes=(None, 0, None, None))(errors, kin, noise[:3], noise[3:])

        def rhs(stage, xs):
            return (f_mat[stage] @ xs + u[stage]) * mask

        return (pos_next, rk4_step(rhs, x, dt)), gm_next, rw_next

    if key is None:
        gm0, rw0 = jnp.zeros(6), jnp.zeros(6)
    else:
        key, key_init = jax.random.split(key)
        gm0, rw0 = errors.noise_start(key_init)
    carry0 = ((p0, x0 * mask), gm0, rw0)
    saved, _ = scan_saved(step, carry0, n_saves, save_every, lambda c: c[0])
    p, x = saved
    t = jnp.arange(n_saves + 1, dtype=float) * (save_every * dt)
    return PropagationResult(
        t_s=t,
        attitude_error_rad=x[:, states.ATT],
        velocity_error_mps=x[:, states.VEL],
        position_error_m=position_error_enu_m(p, x[:, states.POS]),
        lat_lon_h_error=x[:, states.POS],
        true_lat_lon_h=p,
    )


def propagate(
    law: AbstractRotationLaw,
    errors: ImuErrors,
    motion: AbstractMotion,
    *,
    duration_s: float,
    dt_s: float = 1.0,
    save_dt_s: float | None = None,
    vertical: Vertical = "held",
    initial_error=None,
    key=None,
) -> PropagationResult:
    """Propagate the navigation errors of a rotating SINS.

    Args:
        law: rotation law (e.g. ``rotopt.laws.get("2axis-16pos")``).
        errors: IMU error coefficients. Noise terms are used only when ``key`` is given.
        motion: vehicle motion (e.g. ``rotopt.motion.Stationary(lat_deg=58)``).
        duration_s: horizon, s (a whole multiple of ``save_dt_s``).
        dt_s: integration step, s. 1 s resolves flips with 2 s ramps; RK4 is 4th order.
        save_dt_s: output spacing, s (a whole multiple of ``dt_s``; default ``dt_s``).
        vertical: ``"held"`` (height from outside, default) or ``"free"``.
        initial_error: optional ``(9,)`` initial error state (see :mod:`rotopt.states`).
        key: a ``jax.random`` key to add one realization of the noise terms.

    Returns:
        :class:`PropagationResult`.
    """
    _check_inputs(law, errors, motion)
    n_saves, save_every = time_grid(duration_s, dt_s, save_dt_s)
    _vertical_mask(vertical)
    x0 = _initial_state(initial_error)
    return _propagate(law, errors, motion, x0, key, float(dt_s), n_saves, save_every, vertical)


NOISE_TERMS = ("white_noise", "bias_instability", "rate_random_walk")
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
    """

    t_s: jax.Array
    position_std_m: jax.Array
    velocity_std_mps: jax.Array
    attitude_std_rad: jax.Array
    horizontal_rms_m: jax.Array
    horizontal_cov_m2: jax.Array
    term_horizontal_rms_m: dict


def noise_input_matrix(kin: Kinematics, mask):
    """``(9, 6)``: how sensor-frame gyro and accelerometer errors (in that order) enter the
    navigation error rates, ``-C_s^n`` into the attitude and ``C_s^n`` into the velocity;
    rows masked by the vertical channel's ``mask``."""
    b = jnp.zeros((states.N_NAV, 6)).at[states.ATT, :3].set(-kin.C_sn).at[states.VEL, 3:].set(kin.C_sn)
    return b * mask[:, None]


def _noise_system(errors: ImuErrors, kin: Kinematics, mask, source):
    """Augmented ``A`` (21x21) and white-noise intensity ``Q`` (21x21) of the noise channel.

    State: 9 navigation errors, then Gauss-Markov biases (gyro 3, accel 3), then random-walk
    biases (gyro 3, accel 3), all in sensor axes. ``source`` ``(3,)`` weighs the intensities of
    the sources of :data:`NOISE_TERMS` (ones: all of them; a unit vector: that source alone).
    """
    n = states.N_NAV
    b = noise_input_matrix(kin, mask)
    white, sigma, tau, rrw = errors.noise_parameters()
    a = jnp.zeros((n + 12, n + 12))
    a = a.at[:n, :n].set(error_matrix(kin) * mask[:, None])
    a = a.at[:n, n : n + 6].set(b).at[:n, n + 6 :].set(b)
    a = a.at[n : n + 6, n : n + 6].set(jnp.diag(-1.0 / tau))
    q = jnp.zeros((n + 12, n + 12))
    q = q.at[:n, :n].set(source[0] * (b @ jnp.diag(white**2) @ b.T))
    q = q.at[n : n + 6, n : n + 6].set(source[1] * jnp.diag(2.0 * sigma**2 / tau))
    q = q.at[n + 6 :, n + 6 :].set(source[2] * jnp.diag(rrw**2))
    return a, q


@eqx.filter_jit
def _noise_covariance(law, errors, motion, sources, dt, n_saves, save_every, vertical):
    """Covariance of the noise channel per row of ``sources`` ``(S, 3)`` (weights of the sources
    of :data:`NOISE_TERMS`), one Lyapunov integration batched over the rows.

    Returns the true positions ``(N, 3)``, the variances of the 9 navigation errors
    ``(S, N, 9)`` and the covariance of ``(dlat, dlon, dh)`` ``(S, N, 3, 3)``.
    """
    mask = _vertical_mask(vertical)
    n = states.N_NAV
    _, sigma, _, _ = errors.noise_parameters()

    def one(source):
        # The Gauss-Markov biases start stationary: their initial covariance is their source's.
        p_cov0 = jnp.zeros((n + 12, n + 12)).at[n : n + 6, n : n + 6].set(source[1] * jnp.diag(sigma**2))

        def step(k, y):
            pos, cov = y
            kin, pos_next = step_kinematics(motion, law, k.astype(float) * dt, pos, dt)
            a, q = jax.vmap(_noise_system, in_axes=(None, 0, None, None))(errors, kin, mask, source)

            def rhs(stage, c):
                return a[stage] @ c + c @ a[stage].T + q[stage]

            cov = rk4_step(rhs, cov, dt)
            return pos_next, 0.5 * (cov + cov.T)

        saved, _ = scan_saved(
            step, (motion.initial_position, p_cov0), n_saves, save_every,
            lambda y: (y[0], jnp.diagonal(y[1])[:n], y[1][states.POS, states.POS]),
        )  # fmt: skip
        return saved

    pos, var, pos_cov = jax.vmap(one)(sources)
    return pos[0], var, pos_cov


def _enu_cov_m2(true_lat_lon_h, cov_lat_lon_h):
    """East/North/Up covariance, m^2, of ``(dlat, dlon, dh)`` covariances ``(..., N, 3, 3)`` at
    the true positions ``(N, 3)``: ``T P T^T`` with ``T`` the map of :func:`position_error_enu_m`."""
    true = jnp.broadcast_to(true_lat_lon_h[..., None, :], cov_lat_lon_h.shape)
    half = position_error_enu_m(true, cov_lat_lon_h)  # rows mapped: P T^T
    return position_error_enu_m(true, jnp.swapaxes(half, -1, -2))


def covariance(
    law: AbstractRotationLaw,
    prior: ImuPrior,
    motion: AbstractMotion,
    *,
    duration_s: float,
    dt_s: float = 1.0,
    save_dt_s: float | None = None,
    vertical: Vertical = "held",
) -> CovarianceResult:
    """Expected navigation errors of a sensor grade, by exact linear covariance.

    Every deterministic coefficient is a zero-mean Gaussian constant with the prior's
    standard deviation: its effect is its sensitivity (forward-mode derivative of the
    propagator) times its sigma. White noise, Gauss-Markov bias instability and rate random
    walk go through the covariance equation ``dP/dt = A P + P A^T + Q`` on the state augmented
    with the bias processes, once per source (batched), so each is its own budget term. All
    these parts are independent and their variances add.
    """
    if not isinstance(prior, ImuPrior):
        raise ValueError(
            f"prior: expected rotopt.ImuPrior (rotopt.imu.grade(name)), got {type(prior).__name__}"
        )
    std = prior.std
    _check_inputs(law, std, motion)
    n_saves, save_every = time_grid(duration_s, dt_s, save_dt_s)
    _vertical_mask(vertical)
    dt = float(dt_s)
    det = [getattr(std, name) for name in DETERMINISTIC]
    flat_sigma, unravel = ravel_pytree(det)
    clean = std.without_noise()

    def nav_errors(c):
        e = eqx.tree_at(lambda e: [getattr(e, k) for k in DETERMINISTIC], clean, list(unravel(c)))
        r = _propagate(law, e, motion, jnp.zeros(states.N_NAV), None, dt, n_saves, save_every, vertical)
        return jnp.concatenate([r.attitude_error_rad, r.velocity_error_mps, r.position_error_m], axis=-1)

    sens = jax.jacfwd(nav_errors)(jnp.zeros_like(flat_sigma)) * flat_sigma[None, None, :]
    sources = jnp.eye(len(NOISE_TERMS))
    pos, noise_var, noise_pos_cov = _noise_covariance(law, std, motion, sources, dt, n_saves, save_every,
                                                      vertical)  # fmt: skip
    noise_enu = _enu_cov_m2(pos, noise_pos_cov)  # (S, N, 3, 3)
    noise_pos_var = jnp.diagonal(noise_enu, axis1=-2, axis2=-1)
    det_var = jnp.sum(sens**2, axis=-1)
    var_att = det_var[:, 0:3] + jnp.sum(noise_var[..., states.ATT], axis=0)
    var_vel = det_var[:, 3:6] + jnp.sum(noise_var[..., states.VEL], axis=0)
    var_pos = det_var[:, 6:9] + jnp.sum(noise_pos_var, axis=0)
    horizontal = sens[:, 6:8, :]
    cov_en = horizontal @ jnp.swapaxes(horizontal, -1, -2) + jnp.sum(noise_enu[:, :, :2, :2], axis=0)

    # Per-field horizontal RMS: split the coefficient axis back into fields.
    sizes = [getattr(std, k).size for k in DETERMINISTIC]
    bounds = jnp.cumsum(jnp.array([0] + sizes))
    terms = {}
    for i, name in enumerate(DETERMINISTIC):
        block = sens[:, 6:8, int(bounds[i]) : int(bounds[i + 1])]
        terms[name] = jnp.sqrt(jnp.sum(block**2, axis=(1, 2)))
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
    )
