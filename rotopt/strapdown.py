"""Nonlinear reference: truth, IMU readings and a strapdown mechanization of the rotating SINS.

This is the independent check of the linear propagator: a navigation algorithm as a real
rotating SINS runs it, fed with increments of the true sensor outputs corrupted by the same
:class:`rotopt.ImuErrors` coefficients through an error model of its own.

* Truth: the motion and the law give ``omega_is^s(t)`` and ``f^s(t)`` at any time
  (:func:`rotopt.kinematics.kinematics`); each IMU interval's angle and velocity increments
  are their integrals by 3-point Gauss-Legendre quadrature (exact to degree 5). Sensor errors
  are evaluated at the same nodes and integrated with them, which is the same as integrating
  corrupted rates. The true position is integrated with the same quadrature.
* The sensor errors of the truth are this module's own implementation of the review's
  eqs (6)-(7), housing and rhumb drift (:func:`true_sensor_errors`), written from the SPEC
  component by component: it reads the coefficients of :class:`rotopt.ImuErrors` as data and
  shares no code with the propagator's error model (the sensor equations of :mod:`rotopt.imu`).
  The signal derivatives the delays need are forward-mode time derivatives of the truth's own
  ``omega_is^s(t)`` and ``f^s(t)``, not the kinematics' analytic ones. So the comparison with
  the linear propagator checks the error model as well as the error dynamics.
* Mechanization, in the rotating sensor frame, ENU navigation frame, update interval of two
  IMU samples: quaternion attitude with the two-sample coning correction, velocity with the
  rotation and two-sample sculling corrections, Earth and transport rate, WGS-84 gravity and
  Coriolis evaluated at the interval midpoint (one predictor pass), trapezoidal position.
  Height (and vertical velocity) held to the reference or free, as in the propagator.
* Gimbal angles reach only the attitude output in body axes
  ``C_b^n = C_s^n (C_s^b(encoder angles))^T``; encoder errors (bias, hysteresis, time
  offset to the IMU data) therefore change that output and not the navigation solution.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from rotopt import earth
from rotopt.error_dynamics import position_error_enu_m
from rotopt.imu import ImuErrors
from rotopt.integrate import scan_grid, time_grid
from rotopt.kinematics import points_kinematics, position_rate
from rotopt.laws.base import AbstractRotationLaw, MisalignedGimbals, chain_dcm
from rotopt.motion import AbstractMotion
from rotopt.propagator import check_inputs
from rotopt.rotations import (
    dcm_to_euler,
    dcm_to_quat,
    log_so3,
    quat_from_rotvec,
    quat_mul,
    quat_to_dcm,
    wrap_angle,
)
from rotopt.states import Vertical, vertical_mask

_GAUSS_X = np.array([0.5 - 0.5 * np.sqrt(0.6), 0.5, 0.5 + 0.5 * np.sqrt(0.6)])
_GAUSS_W = np.array([5.0, 8.0, 5.0]) / 18.0


class GimbalErrors(eqx.Module):
    """Gimbal errors: axis non-orthogonality and encoder errors.

    The axis tilts change the true chain (the IMU really turns about tilted axes, see
    :class:`rotopt.laws.base.MisalignedGimbals`) while the body-axes output assumes the nominal
    chain; encoder errors change only the angles that output is computed from. Neither enters
    the navigation solution, which runs in the sensor frame.

    Attributes:
        axis_tilt_rad: ``(n_axes, 2)`` tilts of each gimbal axis towards the next two basis
            axes, rad.
        encoder_bias_rad: ``(n_axes,)`` constant encoder angle errors, rad.
        hysteresis_rad: ``(n_axes,)`` half-width of the encoder hysteresis, rad: the reading
            lags by this angle against the direction of motion (smoothed over 0.01 deg/s).
        time_offset_s: encoder angles are read this long before the IMU data they are paired
            with (positive: the encoder lags the gyros), s.
    """

    axis_tilt_rad: Float[Array, "axes 2"]
    encoder_bias_rad: Float[Array, " axes"]
    hysteresis_rad: Float[Array, " axes"]
    time_offset_s: Float[Array, ""]

    def __init__(
        self, n_axes: int, encoder_bias_rad=0.0, hysteresis_rad=0.0, time_offset_s=0.0, axis_tilt_rad=0.0
    ):
        self.axis_tilt_rad = jnp.broadcast_to(jnp.asarray(axis_tilt_rad, dtype=float), (n_axes, 2))
        self.encoder_bias_rad = jnp.broadcast_to(jnp.asarray(encoder_bias_rad, dtype=float), (n_axes,))
        self.hysteresis_rad = jnp.broadcast_to(jnp.asarray(hysteresis_rad, dtype=float), (n_axes,))
        self.time_offset_s = jnp.asarray(time_offset_s, dtype=float)


class SimulationResult(eqx.Module):
    """Nonlinear-simulation errors (computed minus true) at the saved times.

    Attributes:
        t_s: ``(N,)`` s.
        attitude_error_rad: ``(N, 3)`` phi-angle of the navigation attitude ``C_s^n``, ENU, rad.
        velocity_error_mps: ``(N, 3)`` ENU, m/s.
        position_error_m: ``(N, 3)`` East/North/Up, m.
        lat_lon_h_error: ``(N, 3)`` rad, rad, m.
        body_attitude_error_rad: ``(N, 3)`` heading, pitch, roll of the body-axes output
            (through the encoder angles) minus true, rad.
        true_lat_lon_h: ``(N, 3)`` rad, rad, m.
    """

    t_s: Float[Array, " N"]
    attitude_error_rad: Float[Array, "N 3"]
    velocity_error_mps: Float[Array, "N 3"]
    position_error_m: Float[Array, "N 3"]
    lat_lon_h_error: Float[Array, "N 3"]
    body_attitude_error_rad: Float[Array, "N 3"]
    true_lat_lon_h: Float[Array, "N 3"]

    @property
    def horizontal_error_m(self) -> Float[Array, " N"]:
        """``(N,)`` horizontal position error, m."""
        return jnp.hypot(self.position_error_m[..., 0], self.position_error_m[..., 1])


def true_sensor_errors(errors: ImuErrors, w, w_dot, f, f_dot, C_sb, C_sn):
    """Gyro (rad/s) and accelerometer (m/s^2) output errors, sensor axes, of the truth.

    An implementation of SPEC section 4 independent of :class:`rotopt.ImuErrors`' own
    evaluation, written out per component. For the true rate ``w = omega_is^s``, specific force
    ``f = f^s``, their time derivatives, and the DCMs ``C_sb`` (sensor to body) and ``C_sn``
    (sensor to ENU)::

        gyro_x = b_x + dMx w_x + Gxz w_y - Gxy w_z + kA_x |w_x| - tau_x w_dot_x + sum_j G_xj f_j
        gyro_y = b_y - Gyz w_x + dMy w_y + Gyx w_z + kA_y |w_y| - tau_y w_dot_y + sum_j G_yj f_j
        gyro_z = b_z + Gzy w_x - Gzx w_y + dMz w_z + kA_z |w_z| - tau_z w_dot_z + sum_j G_zj f_j
                 (+ the housing drift h^b and the rhumb drift r^n, seen in sensor axes:
                  C_sb^T h^b + C_sn^T r^n)
        acc_x  = b_x + dMx f_x                         - tau_x f_dot_x + size_x
        acc_y  = b_y - Ayz f_x + dMy f_y               - tau_y f_dot_y + size_y
        acc_z  = b_z + Azy f_x - Azx f_y + dMz f_z     - tau_z f_dot_z + size_z

    with the six gyro angles stored as ``(Gxz, Gxy, Gyz, Gyx, Gzy, Gzx)`` and the three
    non-orthogonalities as ``(Ayz, Azy, Azx)``. A delay ``tau`` (output lags truth) gives
    ``x(t - tau) - x(t) = -tau x_dot`` to first order. Size effect: the proof mass of
    accelerometer ``i`` sits at ``r_i`` (row ``i`` of ``accel_lever_m``) and senses
    ``f + w_dot x r_i + w x (w x r_i)``, whose centripetal part is ``w (w . r_i) - |w|^2 r_i``;
    ``size_i`` is its component along axis ``i``.
    """
    gxz, gxy, gyz, gyx, gzy, gzx = (errors.gyro_axis_rad[i] for i in range(6))
    ayz, azy, azx = (errors.accel_axis_rad[i] for i in range(3))
    wx, wy, wz = w[0], w[1], w[2]
    fx, fy = f[0], f[1]
    gyro_axes = jnp.stack([gxz * wy - gxy * wz, -gyz * wx + gyx * wz, gzy * wx - gzx * wy])
    gsens = sum(errors.gyro_gsens_rps_per_mps2[:, j] * f[j] for j in range(3))
    housing = sum(C_sb[j, :] * errors.housing_drift_rps[j] for j in range(3))  # (C_sb^T h)
    rhumb = sum(C_sn[j, :] * errors.rhumb_drift_rps[j] for j in range(3))  # (C_sn^T r)
    gyro = (
        errors.gyro_bias_rps
        + errors.gyro_scale * w
        + gyro_axes
        + errors.gyro_asymmetry * jnp.abs(w)
        - errors.gyro_delay_s * w_dot
        + gsens
        + housing
        + rhumb
    )
    zero = 0.0 * fx
    accel_axes = jnp.stack([zero, -ayz * fx, azy * fx - azx * fy])
    r = errors.accel_lever_m
    w_sq = wx * wx + wy * wy + wz * wz
    size = jnp.stack(
        [
            w_dot[(i + 1) % 3] * r[i, (i + 2) % 3]
            - w_dot[(i + 2) % 3] * r[i, (i + 1) % 3]
            + w[i] * (wx * r[i, 0] + wy * r[i, 1] + wz * r[i, 2])
            - w_sq * r[i, i]
            for i in range(3)
        ]
    )
    accel = errors.accel_bias_mps2 + errors.accel_scale * f + accel_axes - errors.accel_delay_s * f_dot + size
    return gyro, accel


def _truth(motion, law, errors, pos0, s0, n, dt, held):
    """The ``n`` IMU intervals of length ``dt`` (s) from sample ``s0`` (may be traced): ideal and
    corrupted ``(dtheta_rad, dvel_mps)``, ``(n, 3)`` each, and the true position at the end of
    each interval, ``(n, 3)``; ``held`` ``(n, 6)`` is the noise held over each interval.

    The truth at the ``3 n`` Gauss nodes is evaluated at once
    (:func:`rotopt.kinematics.points_kinematics`), and the time derivatives of ``omega_is^s``
    and ``f^s`` as the forward-mode tangent of that whole evaluation along the node times (each
    node's truth depends on its own time only). Only the true position, three numbers an
    interval, is advanced sequentially: each interval's node positions are predicted with the
    velocity at its start, and the position is advanced by the quadrature of the position rates
    at the nodes."""
    frac = jnp.asarray(_GAUSS_X)
    w = jnp.asarray(_GAUSS_W) * dt
    starts = (s0 + jnp.arange(n)).astype(float) * dt
    nodes = (starts[:, None] + frac[None, :] * dt).reshape(-1)

    if motion.fixed_base:
        node_pos, pos_end = pos0[None], jnp.broadcast_to(pos0, (n, 3))
    else:

        def advance(pos, v):
            v_start, v_nodes = v
            rate0 = position_rate(pos[0], pos[2], v_start)
            node_pos = pos[None, :] + (frac * dt)[:, None] * rate0[None, :]
            rates = jax.vmap(position_rate)(node_pos[:, 0], node_pos[:, 2], v_nodes)
            pos_end = pos + w @ rates
            return pos_end, (node_pos, pos_end)

        velocity = jax.vmap(motion.velocity_enu_mps)
        v_nodes = velocity(nodes).reshape(n, 3, 3)
        _, (node_pos, pos_end) = jax.lax.scan(advance, pos0, (velocity(starts), v_nodes))
        node_pos = node_pos.reshape(-1, 3)

    def truth(ts):
        return points_kinematics(motion, law, ts, node_pos)

    kin, kin_dot = jax.jvp(truth, (nodes,), (jnp.ones_like(nodes),))
    dw, df = jax.vmap(true_sensor_errors, in_axes=(None, 0, 0, 0, 0, 0, 0))(
        errors, kin.omega_s_rps, kin_dot.omega_s_rps, kin.f_s_mps2, kin_dot.f_s_mps2, kin.C_sb, kin.C_sn
    )

    def quadrature(a):
        return jnp.einsum("j,njk->nk", w, a.reshape(n, 3, 3))

    ideal = (quadrature(kin.omega_s_rps), quadrature(kin.f_s_mps2))
    corrupted = (ideal[0] + quadrature(dw) + held[:, :3] * dt, ideal[1] + quadrature(df) + held[:, 3:] * dt)
    return ideal, corrupted, pos_end


class ImuReadings(eqx.Module):
    """Truth and IMU readings at the IMU rate (``N`` samples; keep horizons short: 8 floats per
    sample and quantity).

    Attributes:
        t_s: ``(N,)`` end time of each sample interval, s.
        true_lat_lon_h: ``(N, 3)`` true position at ``t_s`` (rad, rad, m).
        true_v_n_mps: ``(N, 3)`` true ENU velocity at ``t_s``.
        C_bn, C_sb: ``(N, 3, 3)`` true body attitude and true gimbal DCM at ``t_s``.
        ideal_dtheta_rad, ideal_dvel_mps: ``(N, 3)`` error-free increments, sensor frame.
        dtheta_rad, dvel_mps: ``(N, 3)`` increments corrupted by the IMU errors.
    """

    t_s: Float[Array, " M"]
    true_lat_lon_h: Float[Array, "M 3"]
    true_v_n_mps: Float[Array, "M 3"]
    C_bn: Float[Array, "M 3 3"]
    C_sb: Float[Array, "M 3 3"]
    ideal_dtheta_rad: Float[Array, "M 3"]
    ideal_dvel_mps: Float[Array, "M 3"]
    dtheta_rad: Float[Array, "M 3"]
    dvel_mps: Float[Array, "M 3"]


def imu_readings(
    law: AbstractRotationLaw,
    errors: ImuErrors,
    motion: AbstractMotion,
    *,
    duration_s: float,
    imu_rate_hz: float = 100.0,
    key=None,
) -> ImuReadings:
    """The truth generator and the corrupted IMU readings it feeds :func:`simulate`."""
    check_inputs(law, errors, motion)
    dt = _imu_dt(imu_rate_hz)
    n, _ = time_grid(duration_s, dt)
    return _readings(law, errors, motion, key, dt, n)


TRUTH_BLOCK_SAMPLES = 2048
"""IMU samples whose truth :func:`imu_readings` and :func:`simulate` evaluate at once."""


@eqx.filter_jit
def _readings(law, errors, motion, key, dt, n):
    noise = errors.noise
    key, state0 = noise.start(key)

    def block(carry, s0, size, keep):
        # The carry holds the last sample's readings beside the position and the bias states.
        (pos, state), _ = carry
        held, state = noise.steps(key, s0 + jnp.arange(size), dt, state)
        ideal, corrupted, pos_end = _truth(motion, law, errors, pos, s0, size, dt, held)
        out = (pos_end, ideal, corrupted)
        return ((pos_end[-1], state), jax.tree.map(lambda a: a[-1], out)), out

    zeros = jnp.zeros(3)
    carry0 = ((motion.initial_position, state0), (zeros, (zeros, zeros), (zeros, zeros)))
    # Each sample is saved (its readings); the first entry, before any sample, is dropped.
    out, _ = scan_grid(block, carry0, n, 1, lambda c: c[1], TRUTH_BLOCK_SAMPLES)
    pos, ideal, corrupted = jax.tree.map(lambda a: a[1:], out)
    t = (jnp.arange(n, dtype=float) + 1.0) * dt
    return ImuReadings(
        t_s=t,
        true_lat_lon_h=pos,
        true_v_n_mps=jax.vmap(motion.velocity_enu_mps)(t),
        C_bn=jax.vmap(motion.attitude_cbn)(t),
        C_sb=jax.vmap(lambda tt: law(tt).C_sb)(t),
        ideal_dtheta_rad=ideal[0],
        ideal_dvel_mps=ideal[1],
        dtheta_rad=corrupted[0],
        dvel_mps=corrupted[1],
    )


def _imu_dt(imu_rate_hz):
    if not (isinstance(imu_rate_hz, int | float) and 1.0 <= float(imu_rate_hz) <= 10000.0):
        raise ValueError(f"imu_rate_hz: must be a number of Hz in [1, 10000], got {imu_rate_hz!r}")
    return 1.0 / float(imu_rate_hz)


def _nav_rates(pos, v):
    w_ie = earth.earth_rate_n_rps(pos[0])
    w_en = earth.transport_rate_n_rps(pos[0], pos[2], v)
    return w_ie, w_en, earth.gravity_n_mps2(pos[0], pos[2])


def mechanize(q, v, pos, inc1, inc2, interval_s, vertical, ref_h_m, ref_vu_mps):
    """One strapdown update over two IMU samples ``inc = (dtheta_rad, dvel_mps)``.

    ``q`` is the unit quaternion of ``C_s^n``; ``v`` ENU velocity, m/s; ``pos`` (lat, lon, h).
    Returns the updated ``(q, v, pos)``.
    """
    (a1, u1), (a2, u2) = inc1, inc2
    big_t = interval_s
    alpha = a1 + a2
    ups = u1 + u2
    coning = 2.0 / 3.0 * jnp.cross(a1, a2)
    dv_s = ups + 0.5 * jnp.cross(alpha, ups) + 2.0 / 3.0 * (jnp.cross(a1, u2) + jnp.cross(u1, a2))
    c_sn = quat_to_dcm(q)

    def velocity_update(pos_mid, v_mid):
        w_ie, w_en, g = _nav_rates(pos_mid, v_mid)
        zeta = (w_ie + w_en) * big_t
        dv_sf = c_sn @ dv_s - 0.5 * jnp.cross(zeta, c_sn @ dv_s)
        return v + dv_sf + (g - jnp.cross(2.0 * w_ie + w_en, v_mid)) * big_t, zeta

    def position_update(v_new):
        v_avg = 0.5 * (v + v_new)
        pos_new = pos + position_rate(pos[0] + 0.5 * big_t * v_avg[1] / earth.radii_m(pos[0])[0],
                                      pos[2], v_avg) * big_t  # fmt: skip
        return pos_new

    if vertical == "held":

        def hold(vv, pp):
            return vv.at[2].set(ref_vu_mps), pp.at[2].set(ref_h_m)
    else:

        def hold(vv, pp):
            return vv, pp

    v_pred, _ = velocity_update(pos, v)
    v_pred, _ = hold(v_pred, pos)
    pos_pred = position_update(v_pred)
    v_new, zeta = velocity_update(0.5 * (pos + pos_pred), 0.5 * (v + v_pred))
    v_new, _ = hold(v_new, pos)
    pos_new = position_update(v_new)
    v_new, pos_new = hold(v_new, pos_new)
    q_new = quat_mul(quat_from_rotvec(-zeta), quat_mul(q, quat_from_rotvec(alpha + coning)))
    return q_new / jnp.linalg.norm(q_new), v_new, pos_new


def _encoder_cbs(law, gimbal, t):
    """Body-from-sensor DCM as the encoders report it at IMU time ``t``."""
    t_read = t - gimbal.time_offset_s
    theta, theta_dot = jax.jvp(law.angles_rad, (t_read,), (jnp.ones_like(t_read),))
    measured = theta + gimbal.encoder_bias_rad - gimbal.hysteresis_rad * jnp.tanh(theta_dot / 1.745e-4)
    return chain_dcm(law.axes, measured)


@eqx.filter_jit
def _simulate(law, errors, motion, gimbal, key, dt, n_saves, save_every, vertical):
    vertical_mask(vertical)
    big_t = 2.0 * dt
    true_law = MisalignedGimbals(law, gimbal.axis_tilt_rad)
    p0 = motion.initial_position
    c_sn0 = motion.attitude_cbn(jnp.asarray(0.0)) @ true_law(jnp.asarray(0.0)).C_sb
    q0 = dcm_to_quat(c_sn0)
    v0 = motion.velocity_enu_mps(jnp.asarray(0.0))
    noise = errors.noise
    key, state0 = noise.start(key)

    def block(carry, k0, n, keep):
        # Steps k0 .. k0 + n - 1, each two IMU samples: the truth of all 2n samples at once,
        # then the mechanization step by step.
        nav, p_true, state = carry
        held, state = noise.steps(key, 2 * k0 + jnp.arange(2 * n), dt, state)
        _, inc, p_end = _truth(motion, true_law, errors, p_true, 2 * k0, 2 * n, dt, held)
        ref_vu = jax.vmap(motion.velocity_enu_mps)((k0 + 1 + jnp.arange(n)).astype(float) * big_t)[:, 2]

        def step(nav, x):
            inc1, inc2, ref_h, vu = x
            nav = mechanize(*nav, inc1, inc2, big_t, vertical, ref_h, vu)
            return nav, nav

        pairs = jax.tree.map(lambda a: a.reshape(n, 2, 3), inc)
        first, second = jax.tree.map(lambda a: a[:, 0], pairs), jax.tree.map(lambda a: a[:, 1], pairs)
        p_steps = p_end[1::2]
        nav, navs = jax.lax.scan(step, nav, (first, second, p_steps[:, 2], ref_vu))
        idx = jnp.array(keep, dtype=int)
        return (nav, p_end[-1], state), (*(x[idx] for x in navs), p_steps[idx])

    def save(carry):
        (q, v, pos), p_true, _ = carry
        return q, v, pos, p_true

    carry0 = ((q0, v0, p0), p0, state0)
    steps_per_block = TRUTH_BLOCK_SAMPLES // 2  # two IMU samples a step
    (q, v, pos, p_true), _ = scan_grid(block, carry0, n_saves, save_every, save, steps_per_block)
    t = jnp.arange(n_saves + 1, dtype=float) * (save_every * big_t)

    def errors_at(tt, qq, vv, pp, pt):
        c_bn = motion.attitude_cbn(tt)
        c_sn_true = c_bn @ true_law(tt).C_sb
        c_sn = quat_to_dcm(qq)
        phi = -log_so3(c_sn @ c_sn_true.T)
        c_bn_out = c_sn @ _encoder_cbs(law, gimbal, tt).T
        true_euler = jnp.stack(dcm_to_euler(c_bn))
        out_euler = jnp.stack(dcm_to_euler(c_bn_out))
        d_euler = wrap_angle(out_euler - true_euler)
        return phi, vv - motion.velocity_enu_mps(tt), pp - pt, d_euler

    phi, dv, dp, d_euler = jax.vmap(errors_at)(t, q, v, pos, p_true)
    dp = dp.at[:, 1].set(wrap_angle(dp[:, 1]))
    return SimulationResult(
        t_s=t,
        attitude_error_rad=phi,
        velocity_error_mps=dv,
        position_error_m=position_error_enu_m(p_true, dp),
        lat_lon_h_error=dp,
        body_attitude_error_rad=d_euler,
        true_lat_lon_h=p_true,
    )


def simulate(
    law: AbstractRotationLaw,
    errors: ImuErrors,
    motion: AbstractMotion,
    *,
    duration_s: float,
    imu_rate_hz: float = 100.0,
    save_dt_s: float = 60.0,
    vertical: Vertical = "held",
    gimbal_errors: GimbalErrors | None = None,
    key=None,
) -> SimulationResult:
    """Run truth, corrupted IMU increments and the strapdown mechanization together.

    Args:
        law, errors, motion: as for :func:`rotopt.propagate`.
        duration_s: horizon, s (a whole multiple of ``save_dt_s``).
        imu_rate_hz: IMU sample rate, Hz (the mechanization updates at half of it).
        save_dt_s: output spacing, s (a whole multiple of two IMU samples).
        vertical: ``"held"`` (height and vertical velocity from the reference) or ``"free"``.
        gimbal_errors: encoder errors (body-axes attitude output only).
        key: ``jax.random`` key for one realization of the noise terms.
    """
    check_inputs(law, errors, motion)
    dt = _imu_dt(imu_rate_hz)
    n_saves, save_every = time_grid(duration_s, 2.0 * dt, save_dt_s)
    vertical_mask(vertical)
    if gimbal_errors is None:
        gimbal_errors = GimbalErrors(len(law.axes))
    if gimbal_errors.encoder_bias_rad.shape != (len(law.axes),):
        raise ValueError(
            f"gimbal_errors: expected {len(law.axes)} gimbal axes to match the law, got "
            f"{gimbal_errors.encoder_bias_rad.shape[0]}"
        )
    return _simulate(law, errors, motion, gimbal_errors, key, dt, n_saves, save_every, vertical)
