"""The linear SINS error model at one instant: the 9x9 system matrix and the sensor forcing.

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

The engines that integrate it: :mod:`rotopt.propagator` (one realization),
:mod:`rotopt.expected_error` (a grade's expected error) and :mod:`rotopt.kalman` (the filter).
"""

import equinox as eqx
import jax
import jax.numpy as jnp

from rotopt import earth, states
from rotopt.coefficients import size
from rotopt.imu import ImuErrors, from_vector, sensor_errors_s
from rotopt.kinematics import Kinematics, stages
from rotopt.layout import column, matvec
from rotopt.rotations import skew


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


def error_matrix_stages(kin: Kinematics, mask, fixed_base: bool):
    """``F`` with the vertical channel's rows masked, at the RK4 stages of the steps whose
    points (:func:`rotopt.kinematics.grid_kinematics`) are ``kin``: ``(n, 3, 9, 9)``, or on a
    fixed base, where ``F`` is the same at every time, ``(3, 9, 9)`` with no step axis (its
    transition is then one matrix for every step; ``kin`` may then be
    :func:`rotopt.kinematics.fixed_base_grid`'s, whose body fields are not batched, or the
    body's own :class:`rotopt.kinematics.BodyKinematics`: ``F`` reads only the body's fields)."""
    if fixed_base:
        one = kin if jnp.ndim(kin.lat_rad) == 0 else jax.tree.map(lambda a: a[0], kin)
        f = error_matrix(one) * mask[:, None]
        return jnp.broadcast_to(f, (3, *f.shape))
    return stages(jax.vmap(error_matrix)(kin)) * mask[None, None, :, None]


def sensor_forcing(errors: ImuErrors, kin: Kinematics, gyro_extra_s=0.0, accel_extra_s=0.0):
    """Forcing ``u`` (9,) of the error state from the IMU errors at one instant, or ``(9, N)`` on
    a grid of kinematics with its point axis last (:mod:`rotopt.layout`).

    ``gyro_extra_s`` / ``accel_extra_s`` add sensor-frame errors (noise realizations).
    """
    dw_s, df_s = sensor_errors_s(errors, kin)
    dw_s, df_s = dw_s + gyro_extra_s, df_s + accel_extra_s
    dw_n = matvec(kin.C_sn, dw_s) + column(kin.C_bn @ errors.housing_drift_rps + errors.rhumb_drift_rps, dw_s)
    return jnp.concatenate([-dw_n, matvec(kin.C_sn, df_s), jnp.zeros_like(dw_n)])


def forcing_matrix(template: ImuErrors, fields, kin: Kinematics):
    """``(9, p)``: the Jacobian of :func:`sensor_forcing` in the flat coefficients of ``fields``
    (``rotopt.imu.to_vector`` order), at zero coefficients on ``template``'s other fields.

    The forcing is linear in the coefficients, so this is exact at any point. Forward mode, one
    field at a time (one tangent per component, vectorized): the other fields carry no tangent,
    so each field's tangents run through its own term of the sensor equations only, not through
    all of them (under ``jit`` over a grid of instants, 2.5x faster than one Jacobian in every
    coefficient at once, and several times faster than reverse mode, whose transposed layout
    XLA fuses badly with the per-stage slicing of the engines).

    Compiled as its own function (inlined by XLA where it is called), so its trace, about half
    of a covariance program's tracing, is made once per process for each template, field set and
    shape, and reused by every program that calls it."""
    return _forcing_matrix(template, tuple(fields), kin)


@eqx.filter_jit
def _forcing_matrix(template: ImuErrors, fields: tuple, kin: Kinematics):
    at_zero = from_vector(template, fields, jnp.zeros(size(fields)))

    def column_block(name):
        def forcing(c):
            return sensor_forcing(from_vector(at_zero, (name,), c), kin)

        return jax.jacfwd(forcing)(jnp.zeros(size((name,))))

    return jnp.concatenate([column_block(name) for name in fields], axis=1)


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


def noise_input_matrix(kin: Kinematics, mask):
    """``(9, 6)``: how sensor-frame gyro and accelerometer errors (in that order) enter the
    navigation error rates, ``-C_s^n`` into the attitude and ``C_s^n`` into the velocity;
    rows masked by the vertical channel's ``mask`` (:func:`noise_forcing` applies it)."""
    b = jnp.zeros((states.N_NAV, 6)).at[states.ATT, :3].set(-kin.C_sn).at[states.VEL, 3:].set(kin.C_sn)
    return b * mask[:, None]


def noise_forcing(C_sn, gyro_s, accel_s):
    """:func:`noise_input_matrix` (unmasked) applied to sensor-frame gyro (rad/s) and
    accelerometer (m/s^2) errors: ``(9,)``, or ``(9, N)`` for ``C_sn`` ``(3, 3, N)`` and errors
    ``(3, N)`` with the point axis last (:mod:`rotopt.layout`)."""
    gyro_n = matvec(C_sn, gyro_s)
    return jnp.concatenate([-gyro_n, matvec(C_sn, accel_s), jnp.zeros_like(gyro_n)])
