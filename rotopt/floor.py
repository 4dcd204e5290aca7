"""The law-invariant floor: the expected error of the parts of a prior that no rotation changes.

A gimbal law enters the error model only through ``C_s^b(t)``: a sensor-frame error ``e^s``
reaches the navigation frame as ``C_b^n C_s^b e^s``. A part of the prior that is the same in
every orientation the gimbals can reach therefore does the same thing under every law, and the
expected error it causes is a floor no law can go below. For a gimbal chain:

* always: housing drift (constant in ``b``) and rhumb drift (constant in ``n``); both are
  added after the gimbals, so ``C_s^b`` never touches them.
* two or three gimbals (two distinct axes generate every rotation, so only isotropic parts
  survive): the isotropic part ``k I`` of every coefficient matrix ``K`` (gyro ``M_g``,
  accelerometer ``M_a``, g-sensitivity ``G``): ``C (k I) C^T x = k x`` for every ``C``; and
  isotropic white noise: ``C (N^2 I) C^T = N^2 I``. Vectors (biases) have no isotropic part,
  and a time-correlated bias (Gauss-Markov, random walk) is modulated: ``C(t) b(t)`` has the
  covariance ``r(t - t') C(t) C(t')^T``, not ``r(t - t') I``; only white noise, with
  ``t = t'``, is unchanged.
* one gimbal about basis axis ``a`` (plane axes ``j, k``): everything that commutes with turns
  about ``a``: the bias components along ``a``; the part of a matrix
  ``alpha (e_j e_j^T + e_k e_k^T) + c (e_k e_j^T - e_j e_k^T) + K_aa e_a e_a^T``
  (``alpha = (K_jj + K_kk)/2`` the isotropic part in the plane, ``c = (K_kj - K_jk)/2`` its skew
  part, a turn about ``a``); the noise (white, Gauss-Markov and random walk) of the sensors
  along ``a``, and the white noise in the plane at its isotropic level.

Which variance such a part has, for a prior of independent per-component sigmas. The floor must
stay below every law's expected error, so a part is split off only together with an
independent remainder: then the variance of any law's error is the floor's plus the
remainder's (zero-mean independent parts add), never less. Write each entry ``K_ii`` of a
diagonal with sigma ``s_i`` as ``m xi_i + sqrt(s_i^2 - m^2) eta_i`` with ``m = min_i s_i``
(``xi, eta`` independent standard normals): the first term is an i.i.d. triad. Its isotropic
part ``k = m (xi_x + xi_y + xi_z)/3`` has sigma ``m / sqrt(3)`` and is independent of its
traceless part (``Cov(k, m xi_i - k) = m^2/3 - m^2/3 = 0``) and of the remainder. With equal
sigmas ``s`` (every built-in grade) this is the plain ``tr(K)/3`` of sigma ``s / sqrt(3)``.
With unequal sigmas ``tr(K)/3`` itself is not a floor: it is correlated with the traceless part,
and a law that keeps the noisiest sensor perpendicular to the Earth rate cancels more of it.
In the same way: ``alpha`` has sigma ``min(s_jj, s_kk) / sqrt(2)``, ``c`` sigma
``min(s_jk, s_kj) / sqrt(2)`` (zero for ``M_a``, whose upper triangle is zero by definition:
a skew part tied to a lower-triangular entry is not independent of the rest), ``K_aa`` its own
sigma; isotropic white noise has density ``min_i N_i^2``, in the plane ``min(N_j^2, N_k^2)``.
Different coefficient fields are independent in the prior, and so are these parts of one field
(they are built from disjoint entries).

How it is computed, with the real engines and the law ``none``: the parts of the deterministic
coefficients are each a scalar Gaussian times a fixed matrix or vector, a correlated direction
that a prior of independent sigmas cannot hold, so their variance is sigma squared times the
squared horizontal error of that direction, which is the covariance's per-coefficient
sensitivity (:attr:`rotopt.CovarianceResult.horizontal_sensitivity_m`, the errors being linear
in the coefficients) times the direction; the noise parts go through :func:`rotopt.covariance`
on a prior that holds only them, the same call.

The gyro matrix's part sees the true rate ``omega_is^s``, which under a law includes the gimbal
rate: ``k (omega_ie + omega_ib + omega_bs)``. The floor takes the law ``none``, so its
``k omega_bs`` (and ``K_aa theta_dot`` for one axis: the rotation-axis scale factor times the
gimbal rate) is a cost of rotating that the law controls, like the asymmetry times ``|rate|``.
Strictly, the floor is a floor over laws whose gimbal rate does not correlate with the Earth and
vehicle rate; a law that turns the IMU against the Earth rate (space stabilization) could cancel
the tiny ``k omega_ie`` term (at navigation grade 1.7 ppm of Earth rate, 2.6e-5 deg/h).
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rotopt.expected_error import covariance
from rotopt.imu import DETERMINISTIC, NOISE, ImuErrors, ImuPrior, to_vector
from rotopt.integrate import time_grid
from rotopt.laws.base import check_axes
from rotopt.laws.fixed import NoRotation
from rotopt.motion import AbstractMotion
from rotopt.rotations import axis_index
from rotopt.states import Vertical, vertical_mask

NOISE_FLOOR_TERMS = ("white_noise", "bias_instability", "rate_random_walk")


class FloorResult(eqx.Module):
    """The law-invariant floor of a prior for one gimbal chain.

    Attributes:
        t_s: ``(N,)`` times, s.
        horizontal_rms_m: ``(N,)`` RMS horizontal position error of the invariant parts, m.
        term_horizontal_rms_m: dict, the ``(N,)`` RMS of each part, keyed like the budget of
            :func:`rotopt.covariance` (the field the part comes from, or the noise source);
            their squares add up to the total.
        gimbal_axes: the chain the floor is for.
    """

    t_s: jax.Array
    horizontal_rms_m: jax.Array
    term_horizontal_rms_m: dict
    gimbal_axes: tuple[str, ...] = eqx.field(static=True)


def excess_m(rms_m, floor_m):
    """Excess of an expected error over the floor, ``sqrt(max(rms^2 - floor^2, 0))``, m.

    What a law can still remove; arrays broadcast. The gradient is finite at the floor."""
    rms_m, floor_m = jnp.asarray(rms_m, dtype=float), jnp.asarray(floor_m, dtype=float)
    d = jnp.maximum(rms_m**2 - floor_m**2, 0.0)
    safe = jnp.where(d > 0.0, d, 1.0)
    return jnp.where(d > 0.0, jnp.sqrt(safe), 0.0)


# --- the coefficient matrices as (3, 3) arrays of the fields' entries ---------------------------
# entry (i, j) -> (field, index, sign) for M_g and M_a of rotopt.imu; None: identically zero.
def _scale(field):
    return {(i, i): (field, i, 1.0) for i in range(3)}


_GYRO_MATRIX = {
    **_scale("gyro_scale"),
    (0, 1): ("gyro_axis_rad", 0, 1.0), (0, 2): ("gyro_axis_rad", 1, -1.0),
    (1, 0): ("gyro_axis_rad", 2, -1.0), (1, 2): ("gyro_axis_rad", 3, 1.0),
    (2, 0): ("gyro_axis_rad", 4, 1.0), (2, 1): ("gyro_axis_rad", 5, -1.0),
}  # fmt: skip
_ACCEL_MATRIX = {
    **_scale("accel_scale"),
    (1, 0): ("accel_axis_rad", 0, -1.0), (2, 0): ("accel_axis_rad", 1, 1.0),
    (2, 1): ("accel_axis_rad", 2, -1.0),
}  # fmt: skip
_GSENS = {(i, j): ("gyro_gsens_rps_per_mps2", (i, j), 1.0) for i in range(3) for j in range(3)}
_MATRICES = (_GYRO_MATRIX, _ACCEL_MATRIX, _GSENS)


def _entry_sigma(std, layout, ij):
    if ij not in layout:
        return 0.0
    field, idx, _ = layout[ij]
    return float(np.asarray(getattr(std, field))[idx])


def _matrix_fields(layout, K):
    """Fields ``{name: array}`` holding matrix ``K`` (numpy ``(3, 3)``) in ``layout``."""
    out = {}
    for (i, j), (field, idx, sign) in layout.items():
        arr = out.setdefault(field, np.zeros(DETERMINISTIC[field]))
        arr[idx] = sign * K[i, j]
    return out


def _parts(std, gimbal_axes):
    """Invariant deterministic parts: a list of ``(term, sigma, {field: unit direction})``."""
    parts = []
    for field in ("housing_drift_rps", "rhumb_drift_rps"):
        for i in range(3):
            parts.append((field, float(np.asarray(getattr(std, field))[i]), {field: np.eye(3)[i]}))
    eye = np.eye(3)
    if len(gimbal_axes) >= 2:
        for layout in _MATRICES:
            m = min(_entry_sigma(std, layout, (i, i)) for i in range(3))
            parts.append((layout[(0, 0)][0], m / math.sqrt(3.0), _matrix_fields(layout, eye)))
    elif len(gimbal_axes) == 1:
        a = axis_index(gimbal_axes[0])
        j, k = (a + 1) % 3, (a + 2) % 3
        for field in ("gyro_bias_rps", "accel_bias_mps2"):
            parts.append((field, float(np.asarray(getattr(std, field))[a]), {field: eye[a]}))
        for layout in _MATRICES:
            plane = eye - np.outer(eye[a], eye[a])
            skew = np.outer(eye[k], eye[j]) - np.outer(eye[j], eye[k])
            s_alpha = min(_entry_sigma(std, layout, (j, j)), _entry_sigma(std, layout, (k, k)))
            s_skew = min(_entry_sigma(std, layout, (j, k)), _entry_sigma(std, layout, (k, j)))
            parts.append((layout[(j, j)][0], s_alpha / math.sqrt(2.0), _matrix_fields(layout, plane)))
            if s_skew > 0.0:
                parts.append((layout[(k, j)][0], s_skew / math.sqrt(2.0), _matrix_fields(layout, skew)))
            parts.append((layout[(a, a)][0], _entry_sigma(std, layout, (a, a)),
                          _matrix_fields(layout, np.outer(eye[a], eye[a]))))  # fmt: skip
    return [p for p in parts if p[1] > 0.0]


def _noise_std(std, gimbal_axes):
    """The invariant noise parameters, as ``ImuErrors`` fields (deterministic ones zero)."""
    fields = {}
    white = ("gyro_arw_rad_per_sqrts", "accel_vrw_mps_per_sqrts")
    for name in NOISE:
        n = np.asarray(getattr(std, name), dtype=float)
        if len(gimbal_axes) >= 2:
            fields[name] = np.full(3, n.min()) if name in white else np.zeros(3)
        elif len(gimbal_axes) == 1:
            a = axis_index(gimbal_axes[0])
            plane = [(a + 1) % 3, (a + 2) % 3]
            out = np.zeros(3)
            out[a] = n[a]
            if name in white:
                out[plane] = n[plane].min()
            fields[name] = out
        else:
            fields[name] = n
    fields["gyro_bias_tau_s"] = np.asarray(std.gyro_bias_tau_s)
    fields["accel_bias_tau_s"] = np.asarray(std.accel_bias_tau_s)
    return ImuErrors(**fields)


def invariant_floor(
    prior: ImuPrior,
    motion: AbstractMotion,
    *,
    gimbal_axes: tuple[str, ...] = ("x", "z"),
    duration_s: float,
    dt_s: float = 1.0,
    save_dt_s: float | None = None,
    vertical: Vertical = "held",
) -> FloorResult:
    """Expected horizontal error of the parts of ``prior`` that no law of ``gimbal_axes`` changes.

    See the module docstring for which parts these are, their variances and how they are
    computed. ``gimbal_axes`` is a chain as in :mod:`rotopt.laws` (``("z",)`` a single azimuth
    axis, ``("x", "z")`` the dual-axis chain; ``()`` no gimbals: everything is invariant, the
    floor is the law ``none``). Horizon arguments as in :func:`rotopt.covariance`.

    Returns:
        :class:`FloorResult`.
    """
    if not isinstance(prior, ImuPrior):
        raise ValueError(
            f"prior: expected rotopt.ImuPrior (rotopt.imu.grade(name)), got {type(prior).__name__}"
        )
    if not isinstance(motion, AbstractMotion):
        raise ValueError(f"motion: expected a rotopt.motion motion, got {type(motion).__name__}")
    try:
        gimbal_axes = check_axes(tuple(gimbal_axes))
    except (TypeError, ValueError) as err:
        raise ValueError(f"gimbal_axes: {err}") from None
    time_grid(duration_s, dt_s, save_dt_s)
    vertical_mask(vertical)
    horizon = dict(duration_s=duration_s, dt_s=dt_s, save_dt_s=save_dt_s, vertical=vertical)
    std = prior.std
    none = NoRotation()
    if not gimbal_axes:
        r = covariance(none, prior, motion, **horizon)
        return FloorResult(r.t_s, r.horizontal_rms_m, dict(r.term_horizontal_rms_m), gimbal_axes)

    noise = covariance(none, ImuPrior(name=f"{prior.name}-floor", std=_noise_std(std, gimbal_axes)),
                       motion, **horizon)  # fmt: skip
    terms = {name: noise.term_horizontal_rms_m[name] ** 2 for name in NOISE_FLOOR_TERMS}
    parts = _parts(std, gimbal_axes)
    if parts:
        # (p, n_parts): each part's unit direction in the flat coefficients
        directions = jnp.stack([to_vector(ImuErrors(**d), DETERMINISTIC) for _, _, d in parts], axis=1)
        sigmas = jnp.asarray([s for _, s, _ in parts])
        horizontal = noise.horizontal_sensitivity_m @ directions  # (N, 2, n_parts), m per unit of each part
        var = jnp.sum(horizontal**2, axis=1) * sigmas[None, :] ** 2
        for i, (term, _, _) in enumerate(parts):
            terms[term] = terms.get(term, 0.0) + var[:, i]
    total = sum(terms.values())
    return FloorResult(
        t_s=noise.t_s,
        horizontal_rms_m=jnp.sqrt(total),
        term_horizontal_rms_m={k: jnp.sqrt(v) for k, v in terms.items()},
        gimbal_axes=gimbal_axes,
    )
