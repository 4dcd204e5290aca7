"""Calibration by the navigation solution: the augmented error-state Kalman filter (SPEC §6).

State of one SINS: its navigation errors (the 9 of :mod:`rotopt.states`, or 7 with the
vertical channel held, where ``dv_U`` and ``dh`` are zero and dropped) followed by the IMU
error coefficients chosen for calibration, by :class:`rotopt.ImuErrors` field name
(:data:`CALIBRATABLE`). Coefficients are constants; calibrated biases take the prior's rate
random walk as process noise. The reference (:class:`AbstractReference`: :class:`FixedSite`,
:class:`Gnss`, :class:`Tandem`) says which SINS the state holds and how their errors make the
measurement: with :class:`Tandem` the state holds two SINS, each with its own law and its own
coefficients, and the measurement is their difference.

Dynamics: the phi-angle error model of :mod:`rotopt.error_dynamics`. The sensor error model is
linear in its coefficients, so the coefficient columns of the system matrix are the exact
forward-mode derivative of :func:`rotopt.error_dynamics.sensor_forcing`. White noise (ARW, VRW)
enters the navigation states; Gauss-Markov bias instability is not a filter state.

Measurements (eqs 9-10), at every ``reference.interval_s``: horizontal position differences in
metres ``(E, N)`` and velocity differences ``(E, N)`` in m/s (plus ``Up`` of each with a free
vertical channel), SINS minus reference, or SINS 1 minus SINS 2 in tandem. The coefficient
states are read from and written to :class:`rotopt.ImuErrors` by :func:`rotopt.imu.to_vector`
and :func:`rotopt.imu.from_vector`, labelled by :func:`rotopt.coefficients.component_labels`.

Numerics: the filter works on scaled states ``x~ = D^-1 x``, ``D`` the prior 1-sigma of every
state, so the initial covariance is the identity whatever the units (a gyro bias of 1e-8 rad/s
next to a position of 1e3 m), and measurements are whitened by the reference noise. Between
measurements ``P~`` follows ``dP/dt = A P + P A^T + Q`` and the state ``dx/dt = A x``, by RK4
steps written as maps (``x <- Phi x``, ``P <- Phi P Phi^T + Q_d``, fourth order, see
:mod:`rotopt.integrate`) and composed into one map per measurement interval, computed for a
block of intervals at once; measurements are applied on the blocks of ``P`` as
``P - K S K^T``, with ``S`` factored by Cholesky, symmetrized (:func:`_update`). The
covariance channel without process noise on the coefficients (every built-in grade) runs as
Friedland's two-stage filter (B. Friedland, "Treatment of bias in recursive filtering", IEEE
Trans. Automatic Control 14(4), 1969), exact for constant coefficients uncorrelated with the
navigation errors at the start: a bias-free filter of the navigation errors, the linear
recursion of its estimate's sensitivity to the coefficients, and the coefficients' information
as a sum; ``P`` is assembled at the saves alone (:func:`_two_stage_blocks`). On a fixed base
with isotropic white noise the bias-free filter does not depend on the laws and is computed
once, before the blocks (up to :data:`BIAS_FREE_MAX_BYTES` of it; beyond, in every block).
``sqrt(diag P~)`` is then directly the review's ``sigma_k = sqrt(P_k/P_0)`` (eq 14).
Everything is one jit-compiled, checkpointed scan over blocks, differentiable in the laws'
parameters.
"""

import abc
import math
from collections.abc import Sequence
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from rotopt import earth, states
from rotopt.coefficients import DETERMINISTIC, component_labels, size
from rotopt.error_dynamics import error_matrix, forcing_matrix, noise_input_matrix
from rotopt.imu import ImuErrors, ImuPrior, to_vector
from rotopt.integrate import (
    MAX_BLOCK_STEPS,
    rk4_affine,
    rk4_lyapunov_forcing,
    rk4_lyapunov_forcing_blocks,
    run_sums,
    run_weights,
    scan_grid,
    time_grid,
    transition_powers,
)
from rotopt.kinematics import body_kinematics, grid_kinematics, sensor_kinematics, stages
from rotopt.laws.base import AbstractRotationLaw
from rotopt.laws.fixed import NoRotation
from rotopt.laws.sampled import engine_law
from rotopt.motion import AbstractMotion, Stationary
from rotopt.states import Vertical, vertical_mask
from rotopt.units import ARCSEC

CALIBRATABLE = tuple(DETERMINISTIC)
"""Coefficient fields a filter can hold (every deterministic :class:`rotopt.ImuErrors` field)."""

STANDARD = (
    "gyro_bias_rps",
    "accel_bias_mps2",
    "gyro_scale",
    "accel_scale",
    "gyro_axis_rad",
    "accel_axis_rad",
)
"""The usual calibration set: biases, scale factors, gyro axis angles, accelerometer
non-orthogonalities (21 coefficients)."""

_NAV_KEPT = {"held": (0, 1, 2, 3, 4, 6, 7), "free": tuple(range(states.N_NAV))}
_NAV_DEFAULT_STD = (10.0 * ARCSEC, 10.0 * ARCSEC, 120.0 * ARCSEC, 0.01, 0.01, 0.01, 1.0, 1.0, 1.0)
"""Default initial 1-sigma of the navigation errors after alignment: level 10 arcsec, heading
120 arcsec, velocity 0.01 m/s, position 1 m (latitude and longitude given in metres)."""


def check_fields(fields) -> tuple[str, ...]:
    """Validate a choice of calibrated coefficient fields (names of :data:`CALIBRATABLE`)."""
    fields = tuple(dict.fromkeys(fields))
    if not fields:
        raise ValueError("states: choose at least one coefficient field to calibrate")
    for f in fields:
        if f not in CALIBRATABLE:
            raise ValueError(
                f"states: {f!r} is not a coefficient field; expected some of {', '.join(CALIBRATABLE)}"
            )
    return fields


def _setting(default: float):
    """A reference's static setting (a float) with its default."""
    return eqx.field(static=True, default=default, converter=float)


class AbstractReference(eqx.Module):
    """What the SINS output is compared with, and how well it is known (SPEC §6).

    A reference says which SINS the filter's state holds (:meth:`laws`), how their errors make
    the measurement (:meth:`measurement_matrix`, :meth:`measurement`) and which models it fits
    (:meth:`check_model`). The final classes: :class:`FixedSite`, :class:`Gnss`,
    :class:`Tandem`; a new reference (a log, a DVL) is one more.

    Attributes:
        name: the reference's name on the command line and in result files (class constant).
        default_vertical: the vertical channel a model with this reference defaults to on the
            command line (class constant).
        position_std_m, velocity_std_mps: 1-sigma white measurement noise per component.
        interval_s: time between measurements, s.
    """

    name: ClassVar[str]
    default_vertical: ClassVar[str]
    position_std_m: eqx.AbstractVar[float]
    velocity_std_mps: eqx.AbstractVar[float]
    interval_s: eqx.AbstractVar[float]

    def __check_init__(self):
        for name in ("position_std_m", "velocity_std_mps", "interval_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: must be a finite positive number, got {value!r}")

    @abc.abstractmethod
    def laws(self, law: AbstractRotationLaw) -> tuple[AbstractRotationLaw, ...]:
        """The rotation laws of the SINS in the state, the model's own ``law`` first."""

    @abc.abstractmethod
    def measurement_matrix(self, block: Float[Array, "m b"]) -> Float[Array, "m n"]:
        """The measurement matrix of the whole state from ``block``, one SINS's."""

    @abc.abstractmethod
    def measurement(self, per_sins: Sequence[Float[Array, "M m"]]) -> Float[Array, "M m"]:
        """The measurements from each SINS's errors (the same rows, one entry per SINS)."""

    @abc.abstractmethod
    def check_model(self, motion: AbstractMotion, vertical: str) -> None:
        """Raise ValueError, naming the argument, for a motion or vertical channel it cannot serve."""


class AbstractExternalReference(AbstractReference):
    """One SINS measured against an outside truth: the measurement is its own error."""

    def laws(self, law):
        return (law,)

    def measurement_matrix(self, block):
        return block

    def measurement(self, per_sins):
        (rows,) = per_sins
        return rows


class FixedSite(AbstractExternalReference):
    """Known site coordinates and zero velocity of a fixed base (surveyed to ``position_std_m``;
    ``velocity_std_mps`` covers the base's vibration). Needs a :class:`rotopt.motion.Stationary`."""

    name: ClassVar[str] = "fixed"
    default_vertical: ClassVar[str] = "free"
    position_std_m: float = _setting(0.1)
    velocity_std_mps: float = _setting(0.005)
    interval_s: float = _setting(1.0)

    def check_model(self, motion, vertical):
        if not isinstance(motion, Stationary):
            raise ValueError(
                "reference: 'fixed' (site coordinates) needs a Stationary motion; use gnss or tandem"
            )


class Gnss(AbstractExternalReference):
    """A GNSS receiver's position and velocity."""

    name: ClassVar[str] = "gnss"
    default_vertical: ClassVar[str] = "free"
    position_std_m: float = _setting(2.0)
    velocity_std_mps: float = _setting(0.05)
    interval_s: float = _setting(1.0)

    def check_model(self, motion, vertical):
        pass


class Tandem(AbstractReference):
    """A second rotating SINS on the same vehicle with another law, ``second_law``; the
    measurement is the difference of the two outputs (the small noise stands for their data-sync
    errors) and the state holds both systems' errors."""

    name: ClassVar[str] = "tandem"
    default_vertical: ClassVar[str] = "held"
    second_law: AbstractRotationLaw
    position_std_m: float = _setting(0.01)
    velocity_std_mps: float = _setting(0.001)
    interval_s: float = _setting(1.0)

    def __check_init__(self):
        if not isinstance(self.second_law, AbstractRotationLaw):
            raise ValueError(f"second_law: expected a rotation law, got {type(self.second_law).__name__}")

    def laws(self, law):
        return (law, self.second_law)

    def measurement_matrix(self, block):
        return jnp.concatenate([block, -block], axis=1)

    def measurement(self, per_sins):
        first, second = per_sins
        return first - second

    def check_model(self, motion, vertical):
        if vertical == "free":
            raise ValueError(
                "vertical: a tandem reference sees only the difference of the two systems; their common "
                "free vertical channel diverges unseen: use vertical='held'"
            )


REFERENCES = {cls.name: cls for cls in (FixedSite, Gnss, Tandem)}
"""Reference name -> class."""


class CalibrationModel(eqx.Module):
    """The filter's model: laws, motion, sensor prior, calibrated fields and reference.

    Attributes:
        law: the (first) SINS's rotation law.
        motion: vehicle motion (the filter linearizes about the true trajectory).
        prior: sensor grade; its 1-sigma values are the initial coefficient uncertainties and
            its white noise and rate random walk the process noise.
        fields: calibrated coefficient fields (static).
        reference: an :class:`AbstractReference` (default :class:`FixedSite`).
        nav_std: ``(9,)`` initial 1-sigma of the navigation errors in the order of
            :mod:`rotopt.states`, except latitude and longitude errors in metres (N, E).
        vertical: ``"free"`` (default: the reference gives height too, and accelerometer
            scale factors of level or vertical axes show only in the vertical channel) or
            ``"held"`` (height from outside, as in :func:`rotopt.propagate`); static.
        coefficient_walk: whether a calibrated coefficient has process noise (the prior's rate
            random walk on a calibrated bias); static, decided from the prior at construction.
            Without it the prediction's noise forcing has no coefficient part, and its RK4
            stages run on the navigation block alone (every built-in grade: the filter's
            channel runs in about half the time).
        isotropic_white: whether each sensor's white noise is the same on its three axes (every
            built-in grade); static, decided from the prior at construction. The navigation
            errors' white noise ``C Q_s C^T`` is then the same at every instant, whatever the
            attitude ``C``, and is built once instead of at every stage point.
    """

    law: AbstractRotationLaw
    motion: AbstractMotion
    prior: ImuPrior
    fields: tuple[str, ...] = eqx.field(static=True)
    reference: AbstractReference
    nav_std: Float[Array, "9"]
    vertical: str = eqx.field(static=True)
    coefficient_walk: bool = eqx.field(static=True)
    isotropic_white: bool = eqx.field(static=True)

    def __init__(
        self,
        law,
        motion,
        prior,
        fields=STANDARD,
        reference=None,
        nav_std=None,
        vertical: Vertical = "free",
    ):
        if not isinstance(law, AbstractRotationLaw):
            raise ValueError(
                f"law: expected a rotation law (rotopt.laws.get(name)), got {type(law).__name__}"
            )
        if not isinstance(motion, AbstractMotion):
            raise ValueError(f"motion: expected a rotopt.motion motion, got {type(motion).__name__}")
        if not isinstance(prior, ImuPrior):
            raise ValueError(
                f"prior: expected rotopt.ImuPrior (rotopt.imu.grade(name)), got {type(prior).__name__}"
            )
        reference = FixedSite() if reference is None else reference
        if not isinstance(reference, AbstractReference):
            raise ValueError(
                f"reference: expected a rotopt.kalman reference (FixedSite, Gnss, Tandem), got "
                f"{type(reference).__name__}"
            )
        vertical_mask(vertical)
        reference.check_model(motion, vertical)
        self.fields = check_fields(fields)
        for f in self.fields:
            if not np.all(np.asarray(getattr(prior.std, f)) > 0.0):
                raise ValueError(
                    f"states: {f} has a zero prior sigma in grade {prior.name!r}; it cannot be scaled"
                )
        nav_std = np.asarray(_NAV_DEFAULT_STD if nav_std is None else nav_std, dtype=float)
        if nav_std.shape != (states.N_NAV,) or not np.all(np.isfinite(nav_std) & (nav_std > 0.0)):
            raise ValueError(f"nav_std: expected 9 positive finite 1-sigma values, got {nav_std}")
        self.law, self.motion, self.prior, self.reference = law, motion, prior, reference
        self.nav_std = jnp.asarray(nav_std)
        self.vertical = vertical
        self.coefficient_walk, self.isotropic_white = _noise_structure(self)

    # --- layout ---------------------------------------------------------------------------
    @property
    def laws(self) -> tuple[AbstractRotationLaw, ...]:
        """One law per SINS in the state."""
        return self.reference.laws(self.law)

    @property
    def nav_kept(self) -> tuple[int, ...]:
        return _NAV_KEPT[self.vertical]

    @property
    def n_coefficients(self) -> int:
        return size(self.fields)

    @property
    def n_block(self) -> int:
        """States per SINS."""
        return len(self.nav_kept) + self.n_coefficients

    @property
    def n_states(self) -> int:
        return self.n_block * len(self.laws)

    @property
    def labels(self) -> tuple[str, ...]:
        """State labels: ``phi_E``... then coefficient labels; tandem blocks prefixed ``1:``/``2:``."""
        block = tuple(states.NAMES[i] for i in self.nav_kept) + component_labels(self.fields)
        if len(self.laws) == 1:
            return block
        return tuple(f"{k}:{name}" for k in (1, 2) for name in block)

    @property
    def coefficient_index(self) -> Int[np.ndarray, " c"]:
        """Indices of the (first SINS's) coefficient states."""
        n_nav = len(self.nav_kept)
        return np.arange(n_nav, n_nav + self.n_coefficients)

    def scale(self) -> Float[Array, " n"]:
        """``(n_states,)`` 1-sigma of every state at ``t = 0`` (SI; lat/lon errors in rad)."""
        lat = self.motion.initial_position[0]
        r_m, r_n = earth.radii_m(lat)
        h = self.motion.initial_position[2]
        nav = self.nav_std.at[6].divide(r_m + h).at[7].divide((r_n + h) * jnp.cos(lat))
        coef = to_vector(self.prior.std, self.fields)
        block = jnp.concatenate([nav[jnp.array(self.nav_kept)], coef])
        return jnp.tile(block, len(self.laws))

    @property
    def n_measurements(self) -> int:
        return 6 if self.vertical == "free" else 4

    def measurement_std(self) -> Float[Array, " m"]:
        """``(n_measurements,)`` 1-sigma of the measurement noise: positions (m), then velocities (m/s)."""
        n = self.n_measurements // 2
        r = self.reference
        return jnp.concatenate([jnp.full(n, r.position_std_m), jnp.full(n, r.velocity_std_mps)])

    # --- matrices --------------------------------------------------------------------------
    def nav_blocks(self, kin):
        """Unscaled blocks of one SINS at one instant: ``F`` ``(n_nav, n_nav)`` of its kept
        navigation errors, ``G`` ``(n_nav, n_c)`` how its coefficients force them, and the white
        noise ``Q_nav`` ``(n_nav, n_nav)`` (ARW into the attitude, VRW into the velocity, sensor
        axes)."""
        mask = vertical_mask(self.vertical)
        kept = jnp.array(self.nav_kept)
        f_nav = (error_matrix(kin) * mask[:, None])[kept][:, kept]
        g = (forcing_matrix(ImuErrors(), self.fields, kin) * mask[:, None])[kept]
        b = noise_input_matrix(kin, mask)[kept]
        return f_nav, g, b @ jnp.diag(self.prior.std.noise.white**2) @ b.T

    def coefficient_noise(self) -> Float[Array, " c"]:
        """``(n_coefficients,)`` unscaled white-noise intensity of one SINS's coefficient states:
        the rate random walk on the gyro and accelerometer biases, zero on the others."""
        rrw = self.prior.std.noise.rrw
        walks = {"gyro_bias_rps": rrw[:3] ** 2, "accel_bias_mps2": rrw[3:] ** 2}
        return jnp.concatenate([walks.get(f, jnp.zeros(size((f,)))) for f in self.fields])

    def block_system(self, kin):
        """Unscaled ``A = [[F, G], [0, 0]]`` and ``Q = diag(Q_nav, diag(q_c))`` of one SINS's
        block at one instant (:meth:`nav_blocks`, :meth:`coefficient_noise`)."""
        f_nav, g, q_nav = self.nav_blocks(kin)
        n_c = self.n_coefficients
        a = jnp.concatenate([jnp.concatenate([f_nav, g], axis=1), jnp.zeros((n_c, f_nav.shape[0] + n_c))])
        return a, jax.scipy.linalg.block_diag(q_nav, jnp.diag(self.coefficient_noise()))

    def system(self, kins):
        """Scaled ``A~`` and ``Q~`` at one instant; ``kins`` holds one :class:`Kinematics` per SINS."""
        blocks = [self.block_system(k) for k in kins]
        a = jax.scipy.linalg.block_diag(*[b[0] for b in blocks])
        q = jax.scipy.linalg.block_diag(*[b[1] for b in blocks])
        d = self.scale()
        return a * d[None, :] / d[:, None], q / (d[:, None] * d[None, :])

    def nav_first_scale(self):
        """``(d_nav, d_c)``: :meth:`scale` in the order of :func:`_nav_first`, split into every
        SINS's navigation errors and every SINS's coefficients."""
        perm, n_nav = _nav_first(self)
        d = self.scale()[perm]
        return d[:n_nav], d[n_nav:]

    def scaled_coefficient_noise(self) -> Float[Array, " c"]:
        """The diagonal of the coefficients' block of :meth:`system`'s ``Q~``, every SINS's
        coefficients in the order of :func:`_nav_first`: :meth:`coefficient_noise` over
        ``d_c**2``, the same at every instant."""
        return jnp.tile(self.coefficient_noise(), len(self.laws)) / self.nav_first_scale()[1] ** 2

    def system_blocks(self, kins):
        """The non-zero blocks of :meth:`system`'s ``A~`` and ``Q~`` at one instant, in the order
        of :func:`_nav_first`: ``(F~, G~, Q~_nav)``, each block diagonal over the SINS. The
        coefficients' rows of ``A~`` are zero and their ``Q~`` is the constant
        :meth:`scaled_coefficient_noise`, so neither is built at every instant."""
        blocks = [self.nav_blocks(k) for k in kins]
        f, g, q = (jax.scipy.linalg.block_diag(*[b[i] for b in blocks]) for i in range(3))
        d_nav, d_c = self.nav_first_scale()
        return (
            f * d_nav[None, :] / d_nav[:, None],
            g * d_c[None, :] / d_nav[:, None],
            q / jnp.outer(d_nav, d_nav),
        )

    def measurement_matrix(self, pos: Float[Array, "3"]) -> Float[Array, "m n"]:
        """Whitened, scaled ``H~`` ``(n_measurements, n_states)`` at the true position ``pos``."""
        lat, h = pos[0], pos[2]
        r_m, r_n = earth.radii_m(lat)
        metres_per_rad = {"dlon": (r_n + h) * jnp.cos(lat), "dlat": r_m + h}
        measured = ("dlon", "dlat", "dh", "dv_E", "dv_N", "dv_U")  # E, N, U position; E, N, U velocity
        if self.vertical == "held":
            measured = ("dlon", "dlat", "dv_E", "dv_N")
        h_block = jnp.zeros((self.n_measurements, self.n_block))
        for row, name in enumerate(measured):
            col = self.nav_kept.index(states.NAMES.index(name))
            h_block = h_block.at[row, col].set(metres_per_rad.get(name, 1.0))
        full = self.reference.measurement_matrix(h_block)
        return full * self.scale()[None, :] / self.measurement_std()[:, None]


# --- prediction ---------------------------------------------------------------------------
# The coefficients are constants (random walks for the biases), so with the navigation errors of
# every SINS first and the coefficients after them (the permutation :func:`_nav_first`) the system
# is ``A = [[F, G], [0, 0]]``, ``Q = diag(Q_nav, diag(q_c))``; the transition over a step or an
# interval is ``[[M, X], [0, I]]`` and the prediction runs on the blocks of ``P``, an order of
# magnitude less arithmetic than the full matrices.


def _nav_first(model):
    """``(perm, n_nav)``: state indices with every SINS's navigation errors first, and their count."""
    n_nav = len(model.nav_kept)
    blocks = [np.arange(n_nav) + k * model.n_block for k in range(len(model.laws))]
    coefs = [np.arange(n_nav, model.n_block) + k * model.n_block for k in range(len(model.laws))]
    return np.concatenate(blocks + coefs), n_nav * len(model.laws)


def _step_maps(f, g, q_nav, q_c, dt, walk=True):
    """One RK4 step as blocks: ``(M, X)`` of the transition and ``(xx, xc)`` of ``Q_d`` (its
    coefficient block is ``dt * q_c``). Stage arrays ``(..., 3, ., .)``; ``q_c`` ``(n_c,)``.
    ``walk=False`` (static) where ``q_c`` is zero: ``xc`` is then zero and ``xx`` the RK4
    forcing of ``Q_nav`` alone (the same arithmetic without its zero terms)."""
    m, x = rk4_affine(f, g, dt)
    if not walk:
        return (m, x), (rk4_lyapunov_forcing(f, q_nav, dt), jnp.zeros_like(x))
    xx, xc, _ = rk4_lyapunov_forcing_blocks(f, g, jnp.zeros_like(q_c), q_c, dt, q_nav)
    return (m, x), (xx, xc)


def _predict_blocks(p, trans, qd, qd_cc):
    """``P <- Phi P Phi^T + Q_d`` for ``Phi = [[M, X], [0, I]]`` on the blocks ``(xx, xc, cc)``."""
    (m, x), (xx, xc, cc) = trans, p
    mxc_xt = (m @ xc) @ jnp.swapaxes(x, -1, -2)
    xx_new = (m @ xx @ jnp.swapaxes(m, -1, -2) + mxc_xt + jnp.swapaxes(mxc_xt, -1, -2)
              + x @ cc @ jnp.swapaxes(x, -1, -2) + qd[0])  # fmt: skip
    return xx_new, m @ xc + x @ cc + qd[1], cc + qd_cc


def _interval_maps(model, pos, k0, n_intervals, steps, dt):
    """The prediction over each of ``n_intervals`` measurement intervals from interval ``k0``,
    in the order of :func:`_nav_first`: the transition blocks ``(M, X)`` and the ``Q_d`` blocks
    ``(xx, xc)`` per interval, the coefficient block of ``Q_d`` (the same for every interval),
    and the true position at each interval's end. The system matrices of all the block's steps
    are computed at once; the steps of an interval are composed into one map, vectorized over
    the intervals (:func:`_fixed_base_intervals` without a recursion on a fixed base)."""
    n_steps = n_intervals * steps
    kins = []
    for law in model.laws:  # a sampled law's gimbal states alone (rotopt.laws.sample)
        kin, pos_after = grid_kinematics(model.motion, engine_law(law), pos, k0 * steps, n_steps, dt)
        kins.append(kin)
    f_pts, g_pts, q_pts = jax.vmap(lambda *ks: model.system_blocks(ks))(*kins)  # (2 n_steps + 1, ., .)
    # F on a fixed base and Q_nav with isotropic white noise are the same at every point: each is
    # built once, without the laws (nothing downstream depends on them through it; the per-point
    # values above are then unused)
    f_0, _, q_0 = model.system_blocks(_law_free_kinematics(model))
    q_c = model.scaled_coefficient_noise()
    qd_cc, pos_end = jnp.diag(q_c * (steps * dt)), pos_after[steps - 1 :: steps]
    f = jnp.broadcast_to(f_0, (3, *f_0.shape)) if model.motion.fixed_base else stages(f_pts)
    if model.motion.fixed_base and not model.coefficient_walk:
        q = q_0 if model.isotropic_white else q_pts
        return *_fixed_base_intervals(f, g_pts, q, steps, dt), qd_cc, pos_end
    g = stages(g_pts)
    q_nav = jnp.broadcast_to(q_0, (n_steps, 3, *q_0.shape)) if model.isotropic_white else stages(q_pts)
    n_nav = f.shape[-1]
    (m, x), qd = _step_maps(f, g, q_nav, q_c, dt, model.coefficient_walk)
    trans = (jnp.broadcast_to(m, x.shape[:1] + m.shape[-2:]), x)  # a fixed base's one M, per step
    per_interval = jax.tree.map(lambda t: t.reshape((n_intervals, steps) + t.shape[1:]), (trans, qd))
    n_c = q_c.shape[0]

    def compose(c, j):
        (m_t, x_t), q_t = c
        (m_j, x_j), qd_j = jax.tree.map(lambda t: t[:, j], per_interval)
        if model.coefficient_walk:
            qc_sofar = jnp.broadcast_to(jnp.diag(q_c * (j.astype(float) * dt)), (n_intervals, n_c, n_c))
            xx, xc, _ = _predict_blocks((q_t[0], q_t[1], qc_sofar), (m_j, x_j), qd_j, 0.0)
        else:  # no coefficient noise: the cross block of Q_d stays zero, and with it every term but these
            xx, xc = m_j @ q_t[0] @ jnp.swapaxes(m_j, -1, -2) + qd_j[0], q_t[1]
        return ((m_j @ m_t, m_j @ x_t + x_j), (xx, xc)), None

    eye = jnp.broadcast_to(jnp.eye(n_nav), (n_intervals, n_nav, n_nav))
    zero_x = jnp.zeros((n_intervals, n_nav, n_c))
    start = ((eye, zero_x), (jnp.zeros_like(eye), zero_x))
    (trans_i, qd_i), _ = jax.lax.scan(compose, start, jnp.arange(steps))
    return trans_i, qd_i, qd_cc, pos_end


def _fixed_base_intervals(f, g_pts, q, steps, dt):
    """:func:`_interval_maps`' transition and ``Q_d`` blocks on a fixed base without coefficient
    noise, from the forcing at the points ``g_pts`` ``(2 n_steps + 1, n, c)`` and the noise ``q``
    at the points ``(2 n_steps + 1, n, n)`` or the same at every point ``(n, n)``: every step has
    the transition ``M`` of ``f`` ``(3, n, n)``, so an interval's is ``M^steps``, its ``X`` the
    weighted sum of the forcing (:func:`rotopt.integrate.run_weights`), its ``xx`` the sum of
    every step's RK4 ``Q_d`` carried to the interval's end, ``M^(steps-1-j) Q_j
    M^(steps-1-j)^T`` (one sum for every interval when ``q`` is the same everywhere:
    :func:`_fixed_base_noise`), and its ``xc`` zero: the composition of the steps' maps,
    reassociated (equal to rounding), with no recursion."""
    m = rk4_affine(f, None, dt)[0]
    weights, powers = run_weights(m, f, dt, steps)
    x = run_sums(weights, g_pts, steps, dt)  # (n_intervals, n, c)
    n_intervals, n = x.shape[0], m.shape[-1]
    if q.ndim == 2:
        xx = jnp.broadcast_to(_fixed_base_noise(f, q, powers, dt), (n_intervals, n, n))
    else:
        carry = powers[steps - 1 :: -1]  # M^(steps-1-j), j = 0 .. steps-1
        qd = rk4_lyapunov_forcing(f, stages(q), dt).reshape(n_intervals, steps, n, n)
        xx = jnp.einsum("jab,ijbc,jdc->iad", carry, qd, carry)
    return (jnp.broadcast_to(powers[steps], (n_intervals, n, n)), x), (xx, jnp.zeros_like(x))


def _fixed_base_noise(f, q, powers, dt):
    """``Q_d`` ``(n, n)`` of an interval of ``steps`` RK4 steps on a fixed base, with the white
    noise ``q`` ``(n, n)`` the same at every point: ``sum_j M^(steps-1-j) Q_step M^(steps-1-j)^T``
    from the transition's ``powers`` ``(steps + 1, n, n)``, ``M^0 .. M^steps``."""
    carry = powers[-2::-1]  # M^(steps-1-j), j = 0 .. steps-1
    qd = rk4_lyapunov_forcing(f, jnp.broadcast_to(q, f.shape), dt)
    return jnp.einsum("jab,bc,jdc->ad", carry, qd, carry)


def _bias_free_maps(model, steps, dt):
    """``(M, Q_d, H)`` of the navigation errors over one measurement interval on a fixed base
    with isotropic white noise, in the order of :func:`_nav_first` (``H`` without the
    coefficients' columns): from the body's kinematics alone, the sensor turned by no law
    (``C Q_s C^T = sigma^2 I`` whatever the attitude), so they depend on the motion and the
    prior and not on the laws."""
    f, _, q = model.system_blocks(_law_free_kinematics(model))
    f = jnp.broadcast_to(f, (3, *f.shape))
    powers = transition_powers(rk4_affine(f, None, dt)[0], steps + 1)
    perm, n_nav = _nav_first(model)
    h = model.measurement_matrix(model.motion.initial_position)[:, perm[:n_nav]]
    return powers[steps], _fixed_base_noise(f, q, powers, dt), h


def _law_free_kinematics(model):
    """Every SINS's kinematics at ``t = 0`` and the initial position with the sensor turned by
    no law: the body's system matrix, and with isotropic white noise the navigation noise
    (``C Q_s C^T = sigma^2 I`` whatever the attitude ``C``), without a data dependence on the
    laws (a gradient in their parameters then has nothing to run back through them)."""
    pos = model.motion.initial_position
    kin = sensor_kinematics(body_kinematics(model.motion, 0.0, pos[0], pos[2]), NoRotation()(0.0))
    return (kin,) * len(model.laws)


def _update(h, p, x=None, z=None):
    """The measurement update of whitened ``z`` (unit noise) on the blocks ``p = (xx, xc, cc)``
    of ``P`` (:func:`_nav_first`'s order), ``H = [h, 0]`` (``h`` ``(m, n_nav)``: measurements see
    the navigation errors alone): ``P - K S K^T = P - U^T U`` with ``U = L^-1 H P`` and ``S = H P
    H^T + I = L L^T`` (Cholesky), the diagonal blocks symmetrized. ``x`` ``(n,)``: the estimate,
    ``x + U^T L^-1 (z - H x)``; without it (the covariance channel) only ``p`` is returned."""
    xx, xc, cc = p
    hx, hc = h @ xx, h @ xc
    chol = jnp.linalg.cholesky(hx @ h.T + jnp.eye(h.shape[0]))
    u_x, u_c = (jax.scipy.linalg.solve_triangular(chol, a, lower=True) for a in (hx, hc))
    xx, cc = xx - u_x.T @ u_x, cc - u_c.T @ u_c
    p = (0.5 * (xx + xx.T), xc - u_x.T @ u_c, 0.5 * (cc + cc.T))
    if x is None:
        return p
    w = jax.scipy.linalg.solve_triangular(chol, z - h @ x[: h.shape[1]], lower=True)
    return x + jnp.concatenate([u_x.T @ w, u_c.T @ w]), p


def _full(p):
    """``P`` ``(n, n)`` from its blocks ``(xx, xc, cc)``."""
    xx, xc, cc = p
    return jnp.block([[xx, xc], [xc.T, cc]])


class FilterResult(eqx.Module):
    """Filter histories at the saved times.

    Attributes:
        t_s: ``(N,)`` s.
        labels: state labels (:attr:`CalibrationModel.labels`).
        prior_std: ``(n,)`` initial 1-sigma of every state (SI; lat/lon in rad).
        sigma_ratio: ``(N, n)`` ``sqrt(P_k(j,j) / P_0(j,j))``, the review's sigma_k (eq 14).
        estimate: ``(N, n)`` state estimates, SI (zeros for the covariance channel).
        min_eigenvalue: ``(N,)`` smallest eigenvalue of the scaled covariance (>= 0 up to rounding).
    """

    t_s: Float[Array, " N"]
    labels: tuple[str, ...] = eqx.field(static=True)
    prior_std: Float[Array, " n"]
    sigma_ratio: Float[Array, "N n"]
    estimate: Float[Array, "N n"]
    min_eigenvalue: Float[Array, " N"]

    @property
    def std(self) -> Float[Array, "N n"]:
        """``(N, n)`` 1-sigma of every state, SI."""
        return self.sigma_ratio * self.prior_std[None, :]


def _noise_structure(model) -> tuple[bool, bool]:
    """``(coefficient_walk, isotropic_white)`` of ``model``'s prior (its values concrete): whether
    a calibrated coefficient has process noise, and whether each sensor's white noise is the
    same on its three axes."""
    white = np.asarray(model.prior.std.noise.white)
    isotropic = bool(np.all(white[:3] == white[0]) and np.all(white[3:] == white[3]))
    return bool(np.any(np.asarray(model.coefficient_noise()))), isotropic


def _grid(model, duration_s, dt_s, save_dt_s):
    flags = (model.coefficient_walk, model.isotropic_white)
    try:  # a prior swapped in after construction (eqx.tree_at) must not leave a stale flag
        now = _noise_structure(model)
    except jax.errors.TracerArrayConversionError:
        now = flags  # traced values: the flags set while they were concrete
    if now != flags:
        raise ValueError(
            "model: its prior's rate random walk or white noise was changed after construction "
            f"(coefficient_walk {flags[0]}, isotropic_white {flags[1]}); build a new CalibrationModel"
        )
    interval = model.reference.interval_s
    save_dt_s = interval if save_dt_s is None else save_dt_s
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s: must be a finite positive number of seconds, got {dt_s!r}")
    steps = round(interval / dt_s)
    if steps < 1 or abs(steps * dt_s - interval) > 1e-9 * interval:
        raise ValueError(f"dt_s: must divide the reference interval {interval:g} s, got {dt_s:g} s")
    n_saves, save_every = time_grid(duration_s, interval, save_dt_s)
    return n_saves, save_every, steps


def _bias_free_interval(pbar, maps):
    """One interval of the bias-free filter of Friedland's two-stage form: its covariance
    ``pbar`` ``(n_nav, n_nav)`` predicted by ``M`` and ``Q_d`` and updated by ``H``; returns it
    and the interval's ``G = L^-1 H`` ``(m, n_nav)`` and ``T = I - K H`` ``(n_nav, n_nav)``
    (``S = L L^T``, ``K = P H^T S^-1``), which carry the coefficients' part."""
    m, q, h = maps
    pbar = m @ pbar @ m.T + q
    hp = h @ pbar
    chol = jnp.linalg.cholesky(hp @ h.T + jnp.eye(h.shape[0]))
    w = jax.scipy.linalg.solve_triangular(chol, jnp.concatenate([hp, h], axis=1), lower=True)
    w_x, g = w[:, : pbar.shape[0]], w[:, pbar.shape[0] :]
    pbar = pbar - w_x.T @ w_x
    pbar = 0.5 * (pbar + pbar.T)
    return pbar, (pbar, g, jnp.eye(pbar.shape[0]) - w_x.T @ g)


BIAS_FREE_MAX_BYTES = 256 * 2**20
"""The most memory the covariance channel's bias-free sequence is kept in (``(P, G, T)`` of
every measurement interval: 15 MB for 24 h every 10 s with 9 navigation states, 150 MB every
1 s); a longer one is stepped again in every block, its gradient about a sixth slower."""


def _two_stage_block(p, trans, free, keep):
    """The two-stage carry ``(pbar, v, info)`` after a block's intervals, and at the ends of its
    runs (the local indices ``keep``, static). ``v`` ``(n_nav, n_c)`` is the bias-free estimate's
    sensitivity to the coefficients, predicted ``u = M v + X`` and updated ``T u`` with the
    bias-free filter's outputs ``free`` ``(pbar, G, T)`` per interval (``trans``: the
    intervals' ``(M, X)``); ``e = G u`` ``(m, n_c)`` is the whitened measurement's, and ``e^T e``
    summed over each run the information the measurements give on the coefficients."""
    _, v0, info = p
    pbars, g, t = free
    m, x = trans
    # v_k = T_k u_k with u_k = M_k v_(k-1) + X_k: one product a step, the rest for every step at once
    v, vs = jax.lax.scan(lambda v, ab: (ab[0] @ v + ab[1],) * 2, v0, (t @ m, t @ x))
    e = g @ (m @ jnp.concatenate([v0[None], vs[:-1]]) + x)  # whitened measurement sensitivities
    runs = max(len(keep), 1)
    gained = jnp.einsum("jmc,jmd->jcd", e, e).reshape(runs, e.shape[0] // runs, *info.shape).sum(1)
    infos = info[None] + jnp.cumsum(gained, axis=0)
    idx = jnp.array(keep, dtype=int)
    return (pbars[-1], v, infos[-1]), (pbars[idx], vs[idx], infos[: len(keep)])


def _two_stage_blocks(p):
    """The blocks ``(xx, xc, cc)`` of ``P`` from the two-stage carry ``(pbar, v, info)``: ``cc =
    info^-1``, ``xc = v cc``, ``xx = pbar + v cc v^T`` (Friedland 1969, exact for constant
    coefficients uncorrelated with the navigation errors at the start)."""
    pbar, v, info = p
    cc = jax.scipy.linalg.cho_solve((jnp.linalg.cholesky(info), True), jnp.eye(info.shape[0]))
    cc = 0.5 * (cc + cc.T)
    xc = v @ cc
    xx = pbar + xc @ v.T
    return 0.5 * (xx + xx.T), xc, cc


@eqx.filter_jit
def _run(model, z, dt, n_saves, save_every, steps):
    n = model.n_states
    perm, n_nav = _nav_first(model)
    unperm = np.argsort(perm)
    # Without process noise on the coefficients the covariance channel runs as a bias-free
    # filter of the navigation errors and a linear recursion of their sensitivity to the
    # coefficients (Friedland's two-stage filter): the information on the coefficients is a
    # sum, and P is assembled at the saves alone.
    two_stage = z is None and not model.coefficient_walk
    # On a fixed base with isotropic white noise the bias-free filter's M, Q_d and H are the same
    # for every interval and do not depend on the laws (C Q_s C^T = sigma^2 I whatever the
    # attitude), so a gradient never runs it back; its whole sequence is computed once, outside
    # the blocks (no recomputation under their checkpoints), unless it would take more than
    # BIAS_FREE_MAX_BYTES, when each block steps it again.
    same_maps = two_stage and model.motion.fixed_base and model.isotropic_white
    sequence_bytes = 8 * n_saves * save_every * (2 * n_nav + model.n_measurements) * n_nav
    ahead = same_maps and sequence_bytes <= BIAS_FREE_MAX_BYTES
    if same_maps:
        maps = _bias_free_maps(model, steps, dt)

        def bias_free_run(pbar, length):
            return jax.lax.scan(lambda pb, _: _bias_free_interval(pb, maps), pbar, None, length=length)[1]

    if ahead:
        bias_free = bias_free_run(jnp.eye(n_nav), n_saves * save_every)

    def block(carry, k0, n_intervals, keep):
        pos, x, p = carry
        trans, qd, qd_cc, pos_end = _interval_maps(model, pos, k0, n_intervals, steps, dt)
        if ahead:  # the bias-free filter's intervals, computed before the blocks
            free = tuple(jax.lax.dynamic_slice_in_dim(a, k0, n_intervals) for a in bias_free)
        elif same_maps:  # the same on the law-free maps, the block's intervals (a long horizon)
            free = bias_free_run(p[0], n_intervals)
        else:
            # every interval's H at once, without its coefficients' columns (zero: measurements
            # see the navigation errors)
            h = jax.vmap(model.measurement_matrix)(pos_end)[:, :, perm[:n_nav]]
            if two_stage:
                _, free = jax.lax.scan(_bias_free_interval, p[0], (trans[0], qd[0], h))
        if two_stage:
            p, kept = _two_stage_block(p, trans, free, keep)
            return (pos_end[-1], x, p), jax.vmap(save)((None, jnp.broadcast_to(x, (len(keep), n)), kept))
        if z is not None:  # whitened
            zs = jax.lax.dynamic_slice_in_dim(z, k0, n_intervals) / model.measurement_std()[None]

        def interval(c, j):
            x, p = c
            (m, xc), qd_j = (trans[0][j], trans[1][j]), (qd[0][j], qd[1][j])
            p = _predict_blocks(p, (m, xc), qd_j, qd_cc)
            if z is None:  # the covariance channel: no data, the estimate stays zero
                p = _update(h[j], p)
                return (x, p), p
            x = jnp.concatenate([m @ x[:n_nav] + xc @ x[n_nav:], x[n_nav:]])
            x, p = _update(h[j], p, x, zs[j])
            return (x, p), (x, p)

        (x, p), kept = jax.lax.scan(interval, (x, p), jnp.arange(n_intervals))
        xs, ps = (jnp.broadcast_to(x, (n_intervals, n)), kept) if z is None else kept
        idx = jnp.array(keep, dtype=int)
        return (pos_end[-1], x, p), jax.vmap(save)((None, xs[idx], jax.tree.map(lambda a: a[idx], ps)))

    def save(carry):
        _, x, p = carry
        p = _two_stage_blocks(p) if two_stage else p
        sig = jnp.sqrt(jnp.concatenate([jnp.diagonal(p[0]), jnp.diagonal(p[2])]))
        return x[unperm], sig[unperm], jnp.linalg.eigvalsh(jax.lax.stop_gradient(_full(p)))[0]

    p0 = (jnp.eye(n_nav), jnp.zeros((n_nav, n - n_nav)), jnp.eye(n - n_nav))  # (pbar, v, info) when two-stage
    carry0 = (model.motion.initial_position, jnp.zeros(n), p0)
    max_intervals = max(1, MAX_BLOCK_STEPS // steps)
    (x, sig, lam), _ = scan_grid(block, carry0, n_saves, save_every, save, max_steps=max_intervals)
    # The result inside the compiled call: op by op, its arithmetic compiled a kernel per
    # operation at the first call (about 1 s of a cold rotopt observe).
    return _result(model, jnp.zeros_like(x) if z is None else x, sig, lam, n_saves, save_every)


def _result(model, x, sig, lam, n_saves, save_every):
    d = model.scale()
    return FilterResult(
        t_s=jnp.arange(n_saves + 1, dtype=float) * (save_every * model.reference.interval_s),
        labels=model.labels,
        prior_std=d,
        sigma_ratio=sig,
        estimate=x * d[None, :],
        min_eigenvalue=lam,
    )


def covariance_channel(
    model: CalibrationModel, *, duration_s: float, dt_s: float = 1.0, save_dt_s: float | None = None
) -> FilterResult:
    """The filter's covariance alone (no data): sigma_k histories of every state.

    Args:
        model: :class:`CalibrationModel`.
        duration_s: horizon, s (a whole multiple of ``save_dt_s``).
        dt_s: RK4 step, s (divides the measurement interval).
        save_dt_s: output spacing, s (a whole multiple of the measurement interval; default it).
    """
    n_saves, save_every, steps = _grid(model, duration_s, dt_s, save_dt_s)
    return _run(model, None, float(dt_s), n_saves, save_every, steps)


def run_filter(
    model: CalibrationModel, measurements, *, dt_s: float = 1.0, save_dt_s: float | None = None
) -> FilterResult:
    """The full filter on measurements ``(M, n_measurements)``, taken at ``k * interval_s``,
    ``k = 1..M``: positions E, N (, U) in m, then velocities E, N (, U) in m/s, SINS minus
    reference (tandem: SINS 1 minus SINS 2). See :func:`measurements_from`."""
    z = jnp.asarray(measurements, dtype=float)
    if z.ndim != 2 or z.shape[1] != model.n_measurements:
        raise ValueError(
            f"measurements: expected shape (M, {model.n_measurements}) (positions m, velocities m/s), "
            f"got {z.shape}"
        )
    duration_s = z.shape[0] * model.reference.interval_s
    n_saves, save_every, steps = _grid(model, duration_s, dt_s, save_dt_s)
    return _run(model, z, float(dt_s), n_saves, save_every, steps)


def measurements_from(model: CalibrationModel, runs, key) -> Float[Array, "M m"]:
    """Measurements for :func:`run_filter` from simulated runs (one per SINS: results of
    :func:`rotopt.strapdown.simulate` or :func:`rotopt.propagate`, saved at the reference's
    interval), plus the reference's white noise drawn from ``key``.

    Row ``k`` is the error at ``t = (k + 1) * interval_s`` (the initial row is dropped).
    """
    runs = tuple(runs) if isinstance(runs, list | tuple) else (runs,)
    if len(runs) != len(model.laws):
        raise ValueError(f"runs: expected {len(model.laws)} simulated run(s), one per SINS, got {len(runs)}")
    dt_saved = float(runs[0].t_s[1] - runs[0].t_s[0])
    if abs(dt_saved - model.reference.interval_s) > 1e-9 * dt_saved:
        raise ValueError(
            f"runs: saved every {dt_saved:g} s; save them at the reference interval "
            f"{model.reference.interval_s:g} s"
        )
    n_axes = model.n_measurements // 2

    def rows(r):
        return jnp.concatenate([r.position_error_m[1:, :n_axes], r.velocity_error_mps[1:, :n_axes]], axis=1)

    z = model.reference.measurement([rows(r) for r in runs])
    return z + model.measurement_std()[None, :] * jax.random.normal(key, z.shape)
