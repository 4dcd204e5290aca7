"""IMU error model: every coefficient of the review's eqs (6)-(7), plus housing and rhumb drift.

Sensor-frame errors (``s`` axes, outputs minus true), for true angular rate ``w = omega_is^s``
and specific force ``f = f^s``::

    dw = b_g + M_g w + k_A * |w| - tau_g * dw/dt + G f                       (6)
    df = b_a + M_a f - tau_a * df/dt + size(w, dw/dt)                        (7)

    M_g = [[ dMgx,  Gxz, -Gxy],          M_a = [[ dMax,    0,    0],
           [-Gyz,  dMgy,  Gyx],                 [-Ayz,  dMay,    0],
           [ Gzy, -Gzx,  dMgz]]                 [ Azy, -Azx,  dMaz]]

``size_i = e_i . (dw/dt x r_i + w x (w x r_i))`` with ``r_i`` the position of accelerometer
``i``'s proof mass relative to the gimbal-axes intersection (the navigation point); equal rows
describe an IMU centre off the gimbal axes. Housing drift is a gyro drift constant in body axes
``b``; rhumb drift is constant in ENU.

Noise (each component independent):

* white noise: gyro angle random walk ``N_g`` (rad/sqrt(s)) and accelerometer velocity random
  walk ``N_a`` (m/s/sqrt(s)); a white rate of spectral density ``N^2`` integrates to an angle
  (velocity) of variance ``N^2 t``. A datasheet density in units/sqrt(Hz) is read as the same
  random-walk coefficient (IEEE Std 952 convention, also PSINS): ``x deg/h/sqrt(Hz) = x/60
  deg/sqrt(h)``, ``1 ug/sqrt(Hz) = 9.80665e-6 m/s/sqrt(s)``.
* bias instability: first-order Gauss-Markov with steady-state standard deviation ``sigma`` and
  correlation time ``tau``: ``db/dt = -b/tau + w``, ``E[w w] = 2 sigma^2 / tau``.
* rate random walk ``K`` (rad/s/sqrt(s)): ``db/dt = w``, ``E[w w] = K^2``.
"""

import math
from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

_DEG = math.pi / 180.0
_DPH = _DEG / 3600.0  # deg/h -> rad/s
_ARCSEC = _DEG / 3600.0
_G0 = 9.80665
_UG = 1e-6 * _G0

# field name -> shape; one place for the coefficient layout.
DETERMINISTIC = {
    "gyro_bias_rps": (3,),
    "accel_bias_mps2": (3,),
    "gyro_scale": (3,),
    "accel_scale": (3,),
    "gyro_axis_rad": (6,),
    "accel_axis_rad": (3,),
    "gyro_asymmetry": (3,),
    "gyro_delay_s": (3,),
    "accel_delay_s": (3,),
    "gyro_gsens_rps_per_mps2": (3, 3),
    "accel_lever_m": (3, 3),
    "housing_drift_rps": (3,),
    "rhumb_drift_rps": (3,),
}
NOISE = {
    "gyro_arw_rad_per_sqrts": (3,),
    "accel_vrw_mps_per_sqrts": (3,),
    "gyro_bias_instability_rps": (3,),
    "accel_bias_instability_mps2": (3,),
    "gyro_rrw_rps_per_sqrts": (3,),
    "accel_rrw_mps2_per_sqrts": (3,),
}
CORRELATION = {"gyro_bias_tau_s": (), "accel_bias_tau_s": ()}
_ALL = {**DETERMINISTIC, **NOISE, **CORRELATION}
_SQRT_H = 60.0  # sqrt(3600 s)
# datasheet keyword of ImuErrors.from_datasheet -> (field, SI units per datasheet unit, unit)
_DATASHEET = {
    "gyro_bias_dph": ("gyro_bias_rps", _DPH, "deg/h"),
    "accel_bias_ug": ("accel_bias_mps2", _UG, "ug"),
    "gyro_scale_ppm": ("gyro_scale", 1e-6, "ppm"),
    "accel_scale_ppm": ("accel_scale", 1e-6, "ppm"),
    "gyro_axis_arcsec": ("gyro_axis_rad", _ARCSEC, "arcsec"),
    "accel_axis_arcsec": ("accel_axis_rad", _ARCSEC, "arcsec"),
    "gyro_asymmetry_ppm": ("gyro_asymmetry", 1e-6, "ppm"),
    "gyro_delay_ms": ("gyro_delay_s", 1e-3, "ms"),
    "accel_delay_ms": ("accel_delay_s", 1e-3, "ms"),
    "gyro_gsens_dph_per_g": ("gyro_gsens_rps_per_mps2", _DPH / _G0, "(deg/h)/g"),
    "accel_lever_mm": ("accel_lever_m", 1e-3, "mm"),
    "housing_drift_dph": ("housing_drift_rps", _DPH, "deg/h"),
    "rhumb_drift_dph": ("rhumb_drift_rps", _DPH, "deg/h"),
    "gyro_arw_dpsh": ("gyro_arw_rad_per_sqrts", _DEG / _SQRT_H, "deg/sqrt(h)"),
    "accel_vrw_ug_per_sqrthz": ("accel_vrw_mps_per_sqrts", _UG, "ug/sqrt(Hz)"),
    "gyro_bias_instability_dph": ("gyro_bias_instability_rps", _DPH, "deg/h"),
    "accel_bias_instability_ug": ("accel_bias_instability_mps2", _UG, "ug"),
    "gyro_bias_tau_s": ("gyro_bias_tau_s", 1.0, "s"),
    "accel_bias_tau_s": ("accel_bias_tau_s", 1.0, "s"),
    "gyro_rrw_dph_per_sqrth": ("gyro_rrw_rps_per_sqrts", _DPH / _SQRT_H, "deg/h/sqrt(h)"),
    "accel_rrw_ug_per_sqrth": ("accel_rrw_mps2_per_sqrts", _UG / _SQRT_H, "ug/sqrt(h)"),
}
DATASHEET_UNITS = {key: unit for key, (_, _, unit) in _DATASHEET.items()}
"""Datasheet keyword of :meth:`ImuErrors.from_datasheet` -> its unit."""

DATASHEET_RANGES = {
    "gyro_bias_dph": (0.0, 1e4),  # 2.8 deg/s: beyond the worst MEMS gyro
    "accel_bias_ug": (0.0, 1e5),  # 0.1 g
    "gyro_scale_ppm": (0.0, 1e5),  # 10 %
    "accel_scale_ppm": (0.0, 1e5),
    "gyro_axis_arcsec": (0.0, 1e4),  # 2.8 deg: the error model is linear in small angles
    "accel_axis_arcsec": (0.0, 1e4),
    "gyro_asymmetry_ppm": (0.0, 1e5),
    "gyro_delay_ms": (0.0, 100.0),
    "accel_delay_ms": (0.0, 100.0),
    "gyro_gsens_dph_per_g": (0.0, 1e3),
    "accel_lever_mm": (0.0, 1e3),  # 1 m
    "housing_drift_dph": (0.0, 1e4),
    "rhumb_drift_dph": (0.0, 1e4),
    "gyro_arw_dpsh": (0.0, 10.0),
    "accel_vrw_ug_per_sqrthz": (0.0, 1e4),
    "gyro_bias_instability_dph": (0.0, 1e4),
    "accel_bias_instability_ug": (0.0, 1e5),
    "gyro_bias_tau_s": (1.0, 1e7),
    "accel_bias_tau_s": (1.0, 1e7),
    "gyro_rrw_dph_per_sqrth": (0.0, 1e3),
    "accel_rrw_ug_per_sqrth": (0.0, 1e5),
}
"""Datasheet keyword -> ``(low, high)``: the physically meaningful range of a coefficient's
magnitude (of a 1-sigma value for a prior), in the keyword's unit; the command line refuses
values outside it. The library itself takes any finite value."""


class ImuErrors(eqx.Module):
    """All IMU error coefficients, SI units, sensor frame unless stated.

    Attributes:
        gyro_bias_rps: gyro biases ``b_g``, rad/s.
        accel_bias_mps2: accelerometer biases ``b_a``, m/s^2.
        gyro_scale, accel_scale: scale-factor errors ``dM`` (dimensionless, 1 ppm = 1e-6).
        gyro_axis_rad: gyro axis angles ``(Gxz, Gxy, Gyz, Gyx, Gzy, Gzx)``, rad.
        accel_axis_rad: accelerometer non-orthogonalities ``(Ayz, Azy, Azx)``, rad.
        gyro_asymmetry: scale-factor asymmetry ``k_A`` (error ``k_A * |w|``).
        gyro_delay_s, accel_delay_s: data time delays ``tau`` (output lags truth), s.
        gyro_gsens_rps_per_mps2: g-sensitive drift matrix ``G``, (rad/s)/(m/s^2).
        accel_lever_m: ``(3, 3)``, row ``i`` is accelerometer ``i``'s position ``r_i``, m.
        housing_drift_rps: gyro drift constant in body axes, rad/s.
        rhumb_drift_rps: gyro drift constant in ENU axes, rad/s.
        gyro_arw_rad_per_sqrts, accel_vrw_mps_per_sqrts: white-noise random walks.
        gyro_bias_instability_rps, accel_bias_instability_mps2: Gauss-Markov sigmas.
        gyro_bias_tau_s, accel_bias_tau_s: Gauss-Markov correlation times, s.
        gyro_rrw_rps_per_sqrts, accel_rrw_mps2_per_sqrts: bias random walks.
    """

    gyro_bias_rps: jax.Array
    accel_bias_mps2: jax.Array
    gyro_scale: jax.Array
    accel_scale: jax.Array
    gyro_axis_rad: jax.Array
    accel_axis_rad: jax.Array
    gyro_asymmetry: jax.Array
    gyro_delay_s: jax.Array
    accel_delay_s: jax.Array
    gyro_gsens_rps_per_mps2: jax.Array
    accel_lever_m: jax.Array
    housing_drift_rps: jax.Array
    rhumb_drift_rps: jax.Array
    gyro_arw_rad_per_sqrts: jax.Array
    accel_vrw_mps_per_sqrts: jax.Array
    gyro_bias_instability_rps: jax.Array
    accel_bias_instability_mps2: jax.Array
    gyro_rrw_rps_per_sqrts: jax.Array
    accel_rrw_mps2_per_sqrts: jax.Array
    gyro_bias_tau_s: jax.Array
    accel_bias_tau_s: jax.Array

    def __init__(self, **fields):
        """Coefficients in SI units by field name; every field not given is zero.

        Correlation times default to 3600 s.
        """
        unknown = sorted(set(fields) - set(_ALL))
        if unknown:
            raise ValueError(f"{unknown[0]}: not an ImuErrors field (fields: {', '.join(_ALL)})")
        for name, shape in _ALL.items():
            default = 3600.0 if name in CORRELATION else 0.0
            value = fields.get(name, np.full(shape, default))
            if not isinstance(value, jax.core.Tracer):
                # Checked in NumPy: inside a jit trace even jnp.asarray(constant) is a tracer.
                arr = np.asarray(value, dtype=float)
                if arr.shape != shape:
                    raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
                if not np.all(np.isfinite(arr)):
                    raise ValueError(f"{name}: coefficients must be finite, got {arr}")
                if name in CORRELATION and not float(arr) > 0.0:
                    raise ValueError(f"{name}: correlation time must be positive, s, got {float(arr)}")
                value = jnp.asarray(arr)
            setattr(self, name, value)

    @classmethod
    def from_datasheet(
        cls,
        gyro_bias_dph=0.0,
        accel_bias_ug=0.0,
        gyro_scale_ppm=0.0,
        accel_scale_ppm=0.0,
        gyro_axis_arcsec=0.0,
        accel_axis_arcsec=0.0,
        gyro_asymmetry_ppm=0.0,
        gyro_delay_ms=0.0,
        accel_delay_ms=0.0,
        gyro_gsens_dph_per_g=0.0,
        accel_lever_mm=0.0,
        housing_drift_dph=0.0,
        rhumb_drift_dph=0.0,
        gyro_arw_dpsh=0.0,
        accel_vrw_ug_per_sqrthz=0.0,
        gyro_bias_instability_dph=0.0,
        accel_bias_instability_ug=0.0,
        gyro_bias_tau_s=3600.0,
        accel_bias_tau_s=3600.0,
        gyro_rrw_dph_per_sqrth=0.0,
        accel_rrw_ug_per_sqrth=0.0,
    ) -> "ImuErrors":
        """Build from datasheet units; a scalar applies to every axis, unnamed terms are zero.

        Units: deg/h, ug, ppm, arcsec, ms, mm, deg/sqrt(h), ug/sqrt(Hz), (deg/h)/g,
        deg/h/sqrt(h), ug/sqrt(h); correlation times in s. ``gyro_axis_arcsec`` orders the six
        angles ``(Gxz, Gxy, Gyz, Gyx, Gzy, Gzx)``, ``accel_axis_arcsec`` ``(Ayz, Azy, Azx)``.
        """
        given = locals()
        fields = {}
        for key, (name, scale, unit) in _DATASHEET.items():
            shape = _ALL[name]
            try:
                arr = np.asarray(given[key], dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"{key}: expected numbers, {unit}, got {given[key]!r}") from None
            try:
                arr = np.broadcast_to(arr, shape)
            except ValueError:
                raise ValueError(
                    f"{key}: expected a scalar or shape {shape} in datasheet units ({unit}), got shape "
                    f"{arr.shape} (field {name})"
                ) from None
            if not np.all(np.isfinite(arr)):
                raise ValueError(
                    f"{key}: coefficients must be finite, {unit}, got {given[key]!r} (field {name})"
                )
            fields[name] = arr * scale
        return cls(**fields)

    def only(self, *names: str) -> "ImuErrors":
        """A copy keeping only the deterministic fields ``names`` (noise kept as is)."""
        for n in names:
            if n not in DETERMINISTIC:
                raise ValueError(f"{n}: not a deterministic ImuErrors field ({', '.join(DETERMINISTIC)})")
        return eqx.tree_at(
            lambda e: [getattr(e, n) for n in DETERMINISTIC if n not in names],
            self,
            [jnp.zeros(DETERMINISTIC[n]) for n in DETERMINISTIC if n not in names],
        )

    def without_noise(self) -> "ImuErrors":
        """A copy with every noise term zero."""
        return eqx.tree_at(
            lambda e: [getattr(e, n) for n in NOISE], self, [jnp.zeros(s) for s in NOISE.values()]
        )

    # --- noise processes -----------------------------------------------------------------
    def noise_parameters(self):
        """``(white, sigma, tau_s, rrw)``, each ``(6,)`` gyro then accelerometer: white-noise
        random walks, Gauss-Markov sigmas and correlation times, bias random walks (SI)."""
        white = jnp.concatenate([self.gyro_arw_rad_per_sqrts, self.accel_vrw_mps_per_sqrts])
        sigma = jnp.concatenate([self.gyro_bias_instability_rps, self.accel_bias_instability_mps2])
        tau = jnp.concatenate([jnp.full(3, self.gyro_bias_tau_s), jnp.full(3, self.accel_bias_tau_s)])
        rrw = jnp.concatenate([self.gyro_rrw_rps_per_sqrts, self.accel_rrw_mps2_per_sqrts])
        return white, sigma, tau, rrw

    def noise_start(self, key):
        """Initial ``(gauss_markov, random_walk)`` bias states ``(6,)``: stationary and zero."""
        _, sigma, _, _ = self.noise_parameters()
        return sigma * jax.random.normal(key, (6,)), jnp.zeros(6)

    def noise_step(self, key, k, dt, gm, rw):
        """Sensor noise held over sample ``k`` of length ``dt`` (s), gyro then accelerometer
        ``(6,)``, and the bias states after it (exact Gauss-Markov discretization)."""
        white, sigma, tau, rrw = self.noise_parameters()
        xi = jax.random.normal(jax.random.fold_in(key, k), (3, 6))
        held = white / jnp.sqrt(dt) * xi[0] + gm + rw
        a = jnp.exp(-dt / tau)
        return held, a * gm + sigma * jnp.sqrt(1.0 - a**2) * xi[1], rw + rrw * jnp.sqrt(dt) * xi[2]

    # --- sensor error evaluation -------------------------------------------------------------
    def gyro_matrix(self):
        """``M_g`` of eq (6)."""
        sx, sy, sz = self.gyro_scale
        gxz, gxy, gyz, gyx, gzy, gzx = self.gyro_axis_rad
        return jnp.array([[sx, gxz, -gxy], [-gyz, sy, gyx], [gzy, -gzx, sz]])

    def accel_matrix(self):
        """``M_a`` of eq (7)."""
        sx, sy, sz = self.accel_scale
        ayz, azy, azx = self.accel_axis_rad
        return jnp.array([[sx, 0.0, 0.0], [-ayz, sy, 0.0], [azy, -azx, sz]])

    def gyro_error_s(self, omega_s, omegadot_s, f_s):
        """Deterministic gyro error, rad/s, for true rate, its derivative and specific force."""
        return (
            self.gyro_bias_rps
            + self.gyro_matrix() @ omega_s
            + self.gyro_asymmetry * jnp.abs(omega_s)
            - self.gyro_delay_s * omegadot_s
            + self.gyro_gsens_rps_per_mps2 @ f_s
        )

    def errors_at_s(self, kin):
        """Deterministic ``(gyro rad/s, accelerometer m/s^2)`` errors in sensor axes for the true
        kinematics ``kin`` (a :class:`rotopt.kinematics.Kinematics`); housing and rhumb drift,
        which are not sensor-frame terms, are left to the caller."""
        dw = self.gyro_error_s(kin.omega_s_rps, kin.omegadot_s_rps2, kin.f_s_mps2)
        df = self.accel_error_s(kin.f_s_mps2, kin.fdot_s_mps3, kin.omega_s_rps, kin.omegadot_s_rps2)
        return dw, df

    def accel_error_s(self, f_s, fdot_s, omega_s, omegadot_s):
        """Deterministic accelerometer error, m/s^2, including the size effect."""
        r = self.accel_lever_m
        tangential = jnp.cross(omegadot_s, r)
        centripetal = jnp.cross(omega_s, jnp.cross(omega_s, r))
        size = jnp.diagonal(tangential + centripetal)
        return self.accel_bias_mps2 + self.accel_matrix() @ f_s - self.accel_delay_s * fdot_s + size


class ImuPrior(eqx.Module):
    """A grade: 1-sigma of every deterministic coefficient, and the noise parameters.

    ``std`` is an :class:`ImuErrors` whose deterministic fields hold standard deviations of
    zero-mean Gaussian priors and whose noise fields hold the (non-random) noise parameters.
    """

    name: str = eqx.field(static=True)
    std: ImuErrors

    def __check_init__(self):
        for n in (*DETERMINISTIC, *NOISE):
            value = getattr(self.std, n)
            if not isinstance(value, jax.core.Tracer) and np.any(np.asarray(value) < 0.0):
                raise ValueError(
                    f"std.{n}: a standard deviation or noise parameter must be non-negative, got "
                    f"{np.asarray(value).tolist()}"
                )

    def sample(self, key) -> ImuErrors:
        """One draw of the deterministic coefficients; noise parameters are copied."""
        keys = jax.random.split(key, len(DETERMINISTIC))
        draws = [
            getattr(self.std, n) * jax.random.normal(k, DETERMINISTIC[n]) for n, k in zip(DETERMINISTIC, keys)
        ]
        return eqx.tree_at(lambda e: [getattr(e, n) for n in DETERMINISTIC], self.std, draws)


# 1-sigma grades in datasheet units (orders of magnitude from the review and SPEC section 4).
GRADES: Mapping[str, dict] = {
    "navigation": dict(  # marine RLG / FOG
        gyro_bias_dph=0.003, accel_bias_ug=20.0, gyro_scale_ppm=3.0, accel_scale_ppm=10.0,
        gyro_axis_arcsec=3.0, accel_axis_arcsec=3.0, gyro_asymmetry_ppm=1.0,
        gyro_delay_ms=0.1, accel_delay_ms=0.1, gyro_gsens_dph_per_g=0.0005, accel_lever_mm=1.0,
        housing_drift_dph=0.0005, rhumb_drift_dph=0.0005, gyro_arw_dpsh=0.0005,
        accel_vrw_ug_per_sqrthz=5.0, gyro_bias_instability_dph=0.0005,
        accel_bias_instability_ug=2.0, gyro_rrw_dph_per_sqrth=0.0,
    ),
    "tactical": dict(
        gyro_bias_dph=1.0, accel_bias_ug=300.0, gyro_scale_ppm=100.0, accel_scale_ppm=200.0,
        gyro_axis_arcsec=30.0, accel_axis_arcsec=30.0, gyro_asymmetry_ppm=20.0,
        gyro_delay_ms=0.5, accel_delay_ms=0.5, gyro_gsens_dph_per_g=0.5, accel_lever_mm=3.0,
        housing_drift_dph=0.1, rhumb_drift_dph=0.05, gyro_arw_dpsh=0.05,
        accel_vrw_ug_per_sqrthz=50.0, gyro_bias_instability_dph=0.2,
        accel_bias_instability_ug=30.0, gyro_rrw_dph_per_sqrth=0.0,
    ),
    "mems": dict(
        gyro_bias_dph=30.0, accel_bias_ug=2000.0, gyro_scale_ppm=1000.0, accel_scale_ppm=1000.0,
        gyro_axis_arcsec=300.0, accel_axis_arcsec=300.0, gyro_asymmetry_ppm=200.0,
        gyro_delay_ms=1.0, accel_delay_ms=1.0, gyro_gsens_dph_per_g=10.0, accel_lever_mm=5.0,
        housing_drift_dph=3.0, rhumb_drift_dph=0.5, gyro_arw_dpsh=0.3,
        accel_vrw_ug_per_sqrthz=100.0, gyro_bias_instability_dph=5.0,
        accel_bias_instability_ug=100.0, gyro_rrw_dph_per_sqrth=0.0,
    ),
}  # fmt: skip


def grade(name: str) -> ImuPrior:
    """The prior of a sensor grade: ``'navigation'``, ``'tactical'`` or ``'mems'``."""
    if name not in GRADES:
        raise ValueError(f"grade: unknown grade {name!r}; expected one of {', '.join(GRADES)}")
    return ImuPrior(name=name, std=ImuErrors.from_datasheet(**GRADES[name]))
