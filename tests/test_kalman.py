"""The augmented Kalman filter and its covariance channel.

Independent references: the posterior variance of a state confined to a known unobservable
direction ``u`` (``var = u_j^2 / (u^T P0^-1 u)``), for the stationary-alignment pairs east
accelerometer bias / tilt and east gyro bias / heading; the symmetry bound of a tandem of two
identical systems (``sigma >= 1/sqrt 2``); a Monte Carlo of the filter on linear-propagator
truths; central finite differences.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rotopt
from rotopt import imu, kalman, laws, motion
from rotopt.imu import ImuErrors, ImuPrior, grade
from rotopt.kalman import CalibrationModel, FixedSite, Gnss, Tandem

LAT_DEG = 58.0
BASE = motion.Stationary(lat_deg=LAT_DEG)
OMEGA = 7.292115e-5
ARCSEC = math.pi / 180.0 / 3600.0
_S2 = math.sin(math.radians(LAT_DEG)) ** 2
G_58 = 9.7803253359 * (1 + 0.00193185265241 * _S2) / math.sqrt(1 - 6.69437999014e-3 * _S2)
NAV = grade("navigation")


def _sigma(result, label):
    return np.asarray(result.sigma_ratio[:, result.labels.index(label)])


def _channel(law_name, fields, hours, interval_s=10.0, vertical="held", **kw):
    model = CalibrationModel(
        laws.get(law_name),
        BASE,
        NAV,
        fields=fields,
        reference=FixedSite(interval_s=interval_s),
        vertical=vertical,
        **kw,
    )
    return model, kalman.covariance_channel(model, duration_s=hours * 3600.0, dt_s=1.0, save_dt_s=600.0)


def test_stationary_east_accelerometer_bias_matches_its_unobservable_direction():
    """No rotation, fixed base: (phi_N = 1, phi_U = tan L, b_E = g) leaves velocity and position
    unchanged, so b_E can only be learnt down to g^2 / (1/s_N^2 + tan^2 L/s_U^2 + g^2/s_b^2)."""
    model, r = _channel("none", ("accel_bias_mps2",), hours=12.0)
    s_n, s_u = model.nav_std[1], model.nav_std[2]
    s_b = float(NAV.std.accel_bias_mps2[0])
    tan = math.tan(math.radians(LAT_DEG))
    expected = G_58 / math.sqrt(1 / s_n**2 + tan**2 / s_u**2 + G_58**2 / s_b**2) / s_b
    assert _sigma(r, "accel_bias_mps2[x]")[-1] == pytest.approx(expected, rel=2e-3)
    # Height held: the vertical accelerometer is not seen at all.
    assert _sigma(r, "accel_bias_mps2[z]")[-1] == pytest.approx(1.0, abs=1e-9)


def test_stationary_east_gyro_bias_matches_its_unobservable_direction():
    """No rotation: (phi_U = 1, eps_E = -Omega cos L) is unobservable (the gyrocompass cannot
    tell an east drift from a heading error)."""
    model, r = _channel("none", ("gyro_bias_rps",), hours=12.0)
    s_u = float(model.nav_std[2])
    s_e = float(NAV.std.gyro_bias_rps[0])
    w = OMEGA * math.cos(math.radians(LAT_DEG))
    expected = w / math.sqrt(1 / s_u**2 + w**2 / s_e**2) / s_e
    assert _sigma(r, "gyro_bias_rps[x]")[-1] == pytest.approx(expected, rel=2e-3)
    # The north gyro is seen through the tilt it builds: it converges.
    assert _sigma(r, "gyro_bias_rps[y]")[-1] < 0.2


def _dense_filter_sigma(model, duration_s, dt):
    """sigma_k after every measurement, written the plain way: the full scaled ``A~``, ``Q~``
    (:meth:`CalibrationModel.system`) at every RK4 stage point, RK4 on ``dP/dt = A P + P A^T + Q``
    itself between measurements (no maps, no blocks, no reordering), and the textbook Joseph
    update ``(I - K H) P (I - K H)^T + K R K^T`` with the dense ``H`` and unit ``R``."""
    from rotopt.kinematics import grid_kinematics

    steps = round(model.reference.interval_s / dt)
    n_steps = round(duration_s / dt)
    kins, pos = [], None
    for law in model.laws:
        kin, pos = grid_kinematics(model.motion, law, model.motion.initial_position, 0, n_steps, dt)
        kins.append(kin)
    a, q = jax.vmap(lambda *ks: model.system(ks))(*kins)  # (2 n_steps + 1, n, n)

    def rhs(p, i):
        return a[i] @ p + p @ a[i].T + q[i]

    def step(p, k):
        i = 2 * k
        k1 = rhs(p, i)
        k2 = rhs(p + 0.5 * dt * k1, i + 1)
        k3 = rhs(p + 0.5 * dt * k2, i + 1)
        k4 = rhs(p + dt * k3, i + 2)
        p = p + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        h = model.measurement_matrix(pos[k])
        gain = p @ h.T @ jnp.linalg.inv(h @ p @ h.T + jnp.eye(h.shape[0]))
        i_kh = jnp.eye(p.shape[0]) - gain @ h
        updated = i_kh @ p @ i_kh.T + gain @ gain.T
        measured = (k + 1) % steps == 0
        p = jnp.where(measured, updated, p)
        return p, jnp.sqrt(jnp.diagonal(p))

    _, sig = jax.lax.scan(jax.jit(step), jnp.eye(model.n_states), jnp.arange(n_steps))
    return np.asarray(sig[steps - 1 :: steps])


@pytest.mark.parametrize(
    ("law_name", "mot", "reference", "duration_s"),
    [
        ("2axis-16pos", BASE, FixedSite(interval_s=10.0), 600.0),  # a fixed base: intervals summed
        ("1axis-continuous", motion.Ship(lat_deg=LAT_DEG, speed_kn=15.0, course_deg=30.0),
         Gnss(interval_s=10.0), 600.0),
        ("2axis-16pos", BASE, Tandem(laws.get("1axis-4pos"), interval_s=10.0), 300.0),
    ],
)  # fmt: skip
def test_the_channel_is_the_dense_filter_written_out(law_name, mot, reference, duration_s):
    """sigma_k after every measurement (every 10 s, 5-10 min) at 0.5 s steps against
    :func:`_dense_filter_sigma` at 0.25 s, converged to a few 1e-6 (both discretizations are
    fourth order; at 2 s steps they part by up to 4e-3 through the flips), on a fixed site, GNSS
    aboard a ship and a tandem (held vertical, 56 states)."""
    vertical = "held" if isinstance(reference, Tandem) else "free"
    model = CalibrationModel(laws.get(law_name), mot, NAV, fields=kalman.STANDARD, reference=reference,
                             vertical=vertical)  # fmt: skip
    r = kalman.covariance_channel(model, duration_s=duration_s, dt_s=0.5, save_dt_s=10.0)
    dense = _dense_filter_sigma(model, duration_s, 0.25)
    assert float(np.min(dense)) < 0.7  # something was measured and calibrated
    np.testing.assert_allclose(np.asarray(r.sigma_ratio[1:]), dense, rtol=1e-4, atol=0.0)


@pytest.mark.parametrize(
    ("mot", "reference", "white", "rtol"),
    [
        (BASE, FixedSite(interval_s=10.0), 100.0, 1e-12),  # the bias-free filter computed before the blocks
        (BASE, FixedSite(interval_s=10.0), jnp.array([100.0, 200.0, 400.0]), 1e-12),  # ... and in them
        (motion.Ship(lat_deg=LAT_DEG, speed_kn=15.0, course_deg=30.0), Gnss(interval_s=10.0), 100.0, 1e-12),
        (BASE, Tandem(laws.get("1axis-4pos"), interval_s=10.0), 100.0, 1e-7),
    ],
)  # fmt: skip
def test_the_two_stage_channel_is_the_filter_on_its_blocks(mot, reference, white, rtol):
    """Without coefficient noise the covariance channel runs as Friedland's two-stage filter: a
    bias-free filter of the navigation errors, the linear recursion of their sensitivity to the
    coefficients, the coefficients' information summed, P assembled at the saves. The filter on
    data carries P on its blocks and updates them together; its covariance does not depend on
    the data, so on zero measurements it gives the channel's sigma_k and smallest eigenvalue.
    White noise a hundred times the grade's (isotropic, or unequal on the sensor axes, when the
    bias-free filter depends on the law's attitude) so that it weighs; 1 h at 2 s. The two
    round apart by a few 1e-15, and in the tandem by up to 3e-9 (5e-8 at the grade's noise):
    the difference of two systems leaves their common errors unobserved (sigma_k of the common
    position up to 5e3 within the hour) beside coefficients calibrated to a tenth."""
    prior = _white_noise_prior("loud", white * jnp.ones(3), white * jnp.ones(3))
    model = CalibrationModel(laws.get("2axis-calib"), mot, prior, fields=kalman.STANDARD, reference=reference,
                             vertical="held")  # fmt: skip
    assert model.coefficient_walk is False and model.isotropic_white is (jnp.ndim(white) == 0)
    channel = kalman.covariance_channel(model, duration_s=3600.0, dt_s=2.0, save_dt_s=600.0)
    zero = kalman.run_filter(model, jnp.zeros((360, model.n_measurements)), dt_s=2.0, save_dt_s=600.0)
    assert float(jnp.min(channel.sigma_ratio)) < 0.9  # something was calibrated
    np.testing.assert_allclose(channel.sigma_ratio, zero.sigma_ratio, rtol=rtol, atol=0.0)
    # eigvalsh resolves the smallest eigenvalue to rounding of the largest (P's largest diagonal)
    atol = 1e-14 * float(jnp.max(zero.sigma_ratio)) ** 2
    np.testing.assert_allclose(channel.min_eigenvalue, zero.min_eigenvalue, rtol=1e-9, atol=atol)


def test_a_long_bias_free_sequence_is_stepped_in_the_blocks_with_the_same_numbers(monkeypatch):
    """The law-free bias-free sequence of a fixed base is kept whole up to BIAS_FREE_MAX_BYTES
    and stepped again in every block beyond it: the same sigma_k both ways, saves at every
    measurement (blocks of several intervals) and every 4000 s (an interval split across
    blocks)."""
    model = CalibrationModel(laws.get("2axis-calib"), BASE, NAV, fields=kalman.STANDARD,
                             reference=FixedSite(interval_s=10.0), vertical="held")  # fmt: skip
    for save_dt_s in (10.0, 4000.0):
        kw = dict(duration_s=8000.0, dt_s=2.0, save_dt_s=save_dt_s)
        kept = kalman.covariance_channel(model, **kw)
        monkeypatch.setattr(kalman, "BIAS_FREE_MAX_BYTES", 0)
        jax.clear_caches()
        stepped = kalman.covariance_channel(model, **kw)
        monkeypatch.undo()
        jax.clear_caches()
        assert float(jnp.min(kept.sigma_ratio)) < 0.5
        np.testing.assert_allclose(stepped.sigma_ratio, kept.sigma_ratio, rtol=1e-13, atol=0.0)


def test_sigma_of_constant_coefficients_never_grows_and_covariance_stays_psd():
    _, r = _channel("2axis-16pos", kalman.STANDARD, hours=2.0, vertical="free")
    s = np.asarray(r.sigma_ratio)[:, -21:]
    assert np.all(np.diff(s, axis=0) <= 1e-12)
    assert np.all(s[0] == pytest.approx(1.0, abs=1e-12))
    assert float(np.min(r.min_eigenvalue)) > -1e-9


def test_tandem_of_identical_laws_cannot_go_below_the_symmetry_bound():
    """Two identical systems measured only against each other: the sum of their errors is never
    seen, and for constant coefficients its variance stays twice the prior's, so no coefficient's
    sigma_k can drop below 1/sqrt(2); with a second law that differs, it can."""
    fields = ("gyro_bias_rps", "accel_bias_mps2", "gyro_scale")

    def run(second):
        model = CalibrationModel(
            laws.get("2axis-16pos"),
            BASE,
            NAV,
            fields=fields,
            reference=Tandem(laws.get(second), interval_s=10.0),
            vertical="held",
        )
        r = kalman.covariance_channel(model, duration_s=3600.0, save_dt_s=600.0)
        return np.asarray(r.sigma_ratio)[:, ["[" in label for label in r.labels]]

    same = run("2axis-16pos")
    assert np.min(same) >= 1 / math.sqrt(2) - 1e-6
    assert np.min(same[-1]) < 1 / math.sqrt(2) + 1e-3  # the bound is reached (difference fully seen)
    other = run("2axis-calib")
    assert np.min(other[-1]) < 0.3


PRIOR_MC = ImuPrior(
    name="mc",
    std=ImuErrors.from_datasheet(
        gyro_bias_dph=0.01,
        accel_bias_ug=50.0,
        gyro_scale_ppm=20.0,
        gyro_arw_dpsh=0.002,
        accel_vrw_ug_per_sqrthz=10.0,
    ),
)


def test_filter_errors_match_its_covariance_in_monte_carlo():
    """Truths from the linear propagator (sampled coefficients, initial errors and noise), the
    filter run on their measurements: the spread of its estimation errors is its own sigma."""
    fields = ("gyro_bias_rps", "accel_bias_mps2", "gyro_scale")
    model = CalibrationModel(
        laws.get("1axis-4pos", dwell_s=120.0),
        BASE,
        PRIOR_MC,
        fields=fields,
        reference=FixedSite(interval_s=10.0),
        vertical="held",
    )
    duration_s = 1800.0
    d = np.asarray(model.scale())
    n_nav = len(model.nav_kept)

    def one(key):
        k_coef, k_nav, k_noise, k_meas = jax.random.split(key, 4)
        truth = PRIOR_MC.sample(k_coef)
        x0_kept = jnp.asarray(d[:n_nav]) * jax.random.normal(k_nav, (n_nav,))
        x0 = jnp.zeros(9).at[jnp.array(model.nav_kept)].set(x0_kept)
        run = rotopt.propagate(
            model.law,
            truth,
            BASE,
            duration_s=duration_s,
            dt_s=1.0,
            save_dt_s=10.0,
            initial_error=x0,
            key=k_noise,
        )
        z = kalman.measurements_from(model, run, k_meas)
        est = kalman.run_filter(model, z, save_dt_s=600.0).estimate[-1]
        coef = jnp.concatenate([jnp.ravel(getattr(truth, f)) for f in fields])
        return est[n_nav:] - coef

    errors = np.asarray(jax.vmap(one)(jax.random.split(jax.random.key(7), 300)))
    sigma = np.asarray(
        kalman.covariance_channel(model, duration_s=duration_s, save_dt_s=600.0).std[-1, n_nav:]
    )
    ratio = errors.std(axis=0) / sigma
    assert np.all((ratio > 0.8) & (ratio < 1.2)), ratio
    assert np.mean(errors**2 / sigma**2) == pytest.approx(1.0, abs=0.1)
    assert np.all(np.abs(errors.mean(axis=0)) < 4 * sigma / math.sqrt(300))


def test_gradient_wrt_dwell_matches_finite_differences():
    model = CalibrationModel(
        laws.get("2axis-8pos", dwell_s=120.0),
        BASE,
        NAV,
        fields=("gyro_bias_rps", "gyro_scale"),
        reference=FixedSite(interval_s=10.0),
    )

    def loss(dwell):
        m = eqx.tree_at(lambda m: m.law.dwell_s, model, dwell)
        r = kalman.covariance_channel(m, duration_s=1800.0, save_dt_s=600.0)
        return jnp.sum(jnp.log(r.sigma_ratio[-1, -6:]))

    p0 = model.law.dwell_s
    grad = jax.grad(loss)(p0)
    h = 1e-6
    fd = (loss(p0 + h) - loss(p0 - h)) / (2 * h)
    assert float(jnp.abs(fd)) > 0.0
    assert float(grad) == pytest.approx(float(fd), rel=1e-4)


def test_no_retrace_for_new_law_values_and_same_seed_same_numbers():
    def model(dwell, sigma_scale):
        prior = ImuPrior(name="x", std=jax.tree.map(lambda a: a * sigma_scale, NAV.std))
        return CalibrationModel(
            laws.get("1axis-4pos", dwell_s=dwell),
            BASE,
            prior,
            fields=("gyro_bias_rps",),
            reference=FixedSite(interval_s=10.0),
        )

    kw = dict(duration_s=600.0, save_dt_s=600.0)
    kalman.covariance_channel(model(60.0, 1.0), **kw)
    before = kalman._run._cached._cache_size()
    a = kalman.covariance_channel(model(90.0, 2.0), **kw)
    b = kalman.covariance_channel(model(90.0, 2.0), **kw)
    assert kalman._run._cached._cache_size() == before
    np.testing.assert_array_equal(np.asarray(a.sigma_ratio), np.asarray(b.sigma_ratio))


def test_labels_and_layout():
    m = CalibrationModel(laws.get("none"), BASE, NAV, fields=kalman.STANDARD, vertical="held")
    assert m.n_states == 7 + 21 and len(m.labels) == m.n_states
    assert m.labels[7] == "gyro_bias_rps[x]" and "gyro_axis_rad[Gzx]" in m.labels
    assert m.n_measurements == 4
    free = CalibrationModel(laws.get("none"), BASE, NAV, fields=("gyro_bias_rps",))
    assert free.n_states == 12 and free.n_measurements == 6
    t = CalibrationModel(
        laws.get("none"),
        BASE,
        NAV,
        fields=("gyro_bias_rps",),
        reference=Tandem(laws.get("2axis-16pos")),
        vertical="held",
    )
    assert t.n_states == 20 and t.labels[0] == "1:phi_E" and t.labels[10] == "2:phi_E"


@pytest.mark.parametrize(
    ("build", "word"),
    [
        (lambda: CalibrationModel(laws.get("none"), BASE, NAV, fields=("gyro_bias",)), "states"),
        (lambda: CalibrationModel(laws.get("none"), BASE, NAV, fields=()), "states"),
        (lambda: CalibrationModel(laws.get("none"), BASE, PRIOR_MC, fields=("accel_scale",)), "accel_scale"),
        (lambda: CalibrationModel(laws.get("none"), motion.Ship(), NAV), "reference"),
        (lambda: CalibrationModel("none", BASE, NAV), "law"),
        (lambda: CalibrationModel(laws.get("none"), BASE, NAV.std), "prior"),
        (lambda: CalibrationModel(laws.get("none"), BASE, NAV, nav_std=np.ones(7)), "nav_std"),
        (lambda: CalibrationModel(laws.get("none"), BASE, NAV, vertical="up"), "vertical"),
        (lambda: Gnss(position_std_m=0.0), "position_std_m"),
        (lambda: FixedSite(interval_s=float("nan")), "interval_s"),
        (lambda: Tandem("2axis-16pos"), "second_law"),
        (
            lambda: CalibrationModel(laws.get("none"), BASE, NAV, reference=Tandem(laws.get("none"))),
            "vertical",
        ),
        (
            lambda: kalman.covariance_channel(
                CalibrationModel(laws.get("none"), BASE, NAV, reference=FixedSite(interval_s=2.5)),
                duration_s=60.0,
            ),
            "dt_s",
        ),
        (
            lambda: kalman.run_filter(CalibrationModel(laws.get("none"), BASE, NAV), np.zeros((5, 4))),
            "measurements",
        ),
    ],
)
def test_bad_inputs_name_the_argument(build, word):
    with pytest.raises(ValueError, match=word):
        build()


def test_coefficient_columns_are_exact_because_the_error_model_is_linear():
    """The filter's coefficient columns are a derivative at zero; they serve for any value only
    because eqs (6)-(7) are linear in the coefficients: check G c against the forcing of c itself,
    mid-flip (rates and accelerations non-zero), for every calibratable field."""
    from rotopt.error_dynamics import sensor_forcing
    from rotopt.kinematics import kinematics

    law = laws.get("2axis-calib")
    model = CalibrationModel(law, BASE, NAV, fields=kalman.CALIBRATABLE, vertical="free")
    t = float(law.dwell_midpoints_s()[3]) + 60.0 + 4.0  # 4 s into the fourth flip
    # compiled, not run primitive by primitive (10 s eagerly, most of it compiling each primitive)
    kin = eqx.filter_jit(kinematics)(BASE, law, jnp.asarray(t), BASE.lat_rad, BASE.h_m)
    assert float(jnp.linalg.norm(kin.omegadot_s_rps2)) > 0.0
    a, _ = eqx.filter_jit(model.block_system)(kin)
    c = jax.random.normal(jax.random.key(3), (model.n_coefficients,)) * model.scale()[9:]
    direct = eqx.filter_jit(lambda c: sensor_forcing(imu.from_vector(ImuErrors(), model.fields, c), kin))(c)
    np.testing.assert_allclose(np.asarray(a[:9, 9:] @ c), np.asarray(direct), rtol=1e-12, atol=1e-22)


def test_system_blocks_are_the_non_zero_blocks_of_the_system_navigation_first():
    """What the prediction builds at every stage point (``system_blocks``, and the constant
    ``scaled_coefficient_noise``) against the full scaled ``system``, permuted to every SINS's navigation
    errors first: a tandem (two SINS) mid-flip, with a rate random walk on the biases."""
    from rotopt.kinematics import kinematics

    std = eqx.tree_at(lambda e: (e.gyro_rrw_rps_per_sqrts, e.accel_rrw_mps2_per_sqrts), NAV.std,
                      (jnp.array([1e-9, 2e-9, 3e-9]), jnp.array([1e-6, 2e-6, 3e-6])))  # fmt: skip
    law, other = laws.get("2axis-calib"), laws.get("2axis-16pos")
    model = CalibrationModel(
        law, BASE, ImuPrior(name="rrw", std=std), reference=Tandem(other), vertical="held"
    )
    t = float(law.dwell_midpoints_s()[3]) + 60.0 + 4.0  # 4 s into the fourth flip
    kins = tuple(eqx.filter_jit(kinematics)(BASE, lw, jnp.asarray(t), BASE.lat_rad, BASE.h_m)
                 for lw in (law, other))  # fmt: skip
    a, q = eqx.filter_jit(model.system)(kins)
    perm, n_nav = kalman._nav_first(model)
    a, q = np.asarray(a)[perm][:, perm], np.asarray(q)[perm][:, perm]
    f, g, q_nav = (np.asarray(x) for x in eqx.filter_jit(model.system_blocks)(kins))
    assert n_nav == 2 * len(model.nav_kept) and f.shape == (n_nav, n_nav)
    np.testing.assert_allclose(f, a[:n_nav, :n_nav], rtol=1e-14, atol=0.0)
    np.testing.assert_allclose(g, a[:n_nav, n_nav:], rtol=1e-14, atol=0.0)
    np.testing.assert_allclose(q_nav, q[:n_nav, :n_nav], rtol=1e-14, atol=0.0)
    assert np.all(a[n_nav:] == 0.0) and np.all(q[:n_nav, n_nav:] == 0.0)
    q_c = np.asarray(model.scaled_coefficient_noise())
    assert np.count_nonzero(q_c) == 12  # both SINS's gyro and accelerometer bias walks
    np.testing.assert_allclose(np.diag(q[n_nav:, n_nav:]), q_c, rtol=1e-14, atol=0.0)
    assert np.count_nonzero(q[n_nav:, n_nav:] - np.diag(np.diag(q[n_nav:, n_nav:]))) == 0


def test_a_prior_without_coefficient_walk_skips_its_noise_with_the_same_numbers():
    """Without a rate random walk on a calibrated bias (every built-in grade) the prediction's
    noise forcing is the navigation block's alone (coefficient_walk False) and the channel runs
    as the two-stage filter; the full blocks' prediction and update, forced on the same model,
    give the same sigma_k. A prior with a walk keeps the full path, and one swapped in after
    construction is refused."""
    import copy

    model = CalibrationModel(laws.get("2axis-calib"), BASE, NAV, reference=FixedSite(interval_s=10.0),
                             vertical="held")  # fmt: skip
    assert model.coefficient_walk is False
    full = copy.copy(model)
    object.__setattr__(full, "coefficient_walk", True)
    n_saves, save_every, steps = kalman._grid(model, 3600.0, 2.0, 600.0)
    skipped = kalman._run(model, None, 2.0, n_saves, save_every, steps)
    stepped = kalman._run(full, None, 2.0, n_saves, save_every, steps)
    assert float(jnp.min(skipped.sigma_ratio)) < 0.5  # something was calibrated
    np.testing.assert_allclose(skipped.sigma_ratio, stepped.sigma_ratio, rtol=1e-12, atol=0.0)
    std = eqx.tree_at(lambda e: e.gyro_rrw_rps_per_sqrts, NAV.std, jnp.array([1e-9, 2e-9, 3e-9]))
    walked = CalibrationModel(laws.get("2axis-calib"), BASE, ImuPrior(name="rrw", std=std), vertical="held")
    assert walked.coefficient_walk is True
    stale = eqx.tree_at(lambda m: m.prior, model, ImuPrior(name="rrw", std=std))
    with pytest.raises(ValueError, match="rate random walk"):
        kalman.covariance_channel(stale, duration_s=600.0)


def _white_noise_prior(name, gyro, accel):
    """The navigation grade with its gyro and accelerometer white noise scaled by ``gyro`` and
    ``accel`` (per axis, ``(3,)``)."""
    std = eqx.tree_at(
        lambda e: (e.gyro_arw_rad_per_sqrts, e.accel_vrw_mps_per_sqrts),
        NAV.std,
        (gyro * NAV.std.gyro_arw_rad_per_sqrts, accel * NAV.std.accel_vrw_mps_per_sqrts),
    )
    return ImuPrior(name=name, std=std)


@pytest.mark.parametrize("mot", [BASE, motion.Ship(lat_deg=LAT_DEG, speed_kn=15.0, course_deg=30.0)])
def test_isotropic_white_noise_is_built_once_with_the_same_numbers(mot):
    """With each sensor's white noise the same on its axes (every built-in grade,
    isotropic_white True) the navigation noise ``C Q_s C^T`` is built once, not at every stage
    point; forced to every point on the same model, the same sigma_k on a fixed base and a ship,
    with the noise a hundred times the grade's so that it weighs. A prior with unequal axes
    keeps every point, and one swapped in after construction is refused."""
    import copy

    loud = _white_noise_prior("loud", jnp.full(3, 100.0), jnp.full(3, 100.0))
    reference = Gnss(interval_s=10.0) if not mot.fixed_base else FixedSite(interval_s=10.0)
    model = CalibrationModel(laws.get("2axis-calib"), mot, loud, reference=reference, vertical="held")
    assert model.isotropic_white is True
    every_point = copy.copy(model)
    object.__setattr__(every_point, "isotropic_white", False)
    grid = kalman._grid(model, 3600.0, 2.0, 600.0)  # the forced flag would be refused there as stale
    once, each = (kalman._run(m, None, 2.0, *grid) for m in (model, every_point))
    assert float(jnp.min(each.sigma_ratio)) < 0.9  # something was calibrated
    np.testing.assert_allclose(once.sigma_ratio, each.sigma_ratio, rtol=1e-12, atol=0.0)
    unequal = _white_noise_prior("unequal", jnp.array([100.0, 100.0, 200.0]), jnp.full(3, 100.0))
    assert CalibrationModel(laws.get("2axis-calib"), mot, unequal, reference=reference,
                            vertical="held").isotropic_white is False  # fmt: skip
    stale = eqx.tree_at(lambda m: m.prior, model, unequal)
    with pytest.raises(ValueError, match="white noise"):
        kalman.covariance_channel(stale, duration_s=600.0)


class _TimeVaryingStationary(motion.Stationary):
    """A fixed base the filter must treat as moving: every point's own system matrix."""

    fixed_base = False


def test_the_fixed_base_prediction_gives_the_general_path_numbers():
    """On a fixed base the prediction builds F once and one RK4 transition for every step; the
    general path builds them at every stage point and composes an interval's steps one by one
    (the fixed base sums them, :func:`rotopt.kalman._fixed_base_intervals`). 2 h at 2 s,
    measurements every 10 s; white noise unequal on the sensor axes and a hundred times the
    navigation grade's, so that every step's noise forcing differs as the IMU turns and weighs
    in sigma_k."""
    kw = dict(reference=FixedSite(interval_s=10.0), vertical="held")
    unequal = 100.0 * jnp.array([1.0, 2.0, 4.0])
    noisy = _white_noise_prior("anisotropic", unequal, unequal)
    results = {}
    for prior in (NAV, noisy):
        fixed = CalibrationModel(laws.get("2axis-calib"), BASE, prior, **kw)
        moving = _TimeVaryingStationary(lat_deg=LAT_DEG)
        general = CalibrationModel(laws.get("2axis-calib"), moving, prior, **kw)
        assert BASE.fixed_base and not general.motion.fixed_base and not fixed.coefficient_walk
        assert fixed.isotropic_white is (prior is NAV)  # every point's noise, with unequal axes
        a = kalman.covariance_channel(fixed, duration_s=7200.0, dt_s=2.0, save_dt_s=600.0)
        b = kalman.covariance_channel(general, duration_s=7200.0, dt_s=2.0, save_dt_s=600.0)
        assert float(jnp.min(b.sigma_ratio)) < 0.5
        np.testing.assert_allclose(a.sigma_ratio, b.sigma_ratio, rtol=1e-11, atol=1e-14)
        results[prior.name] = b.sigma_ratio
    # the noise is felt: sigma_k of the noisy prior stands well apart from the navigation grade's
    assert float(jnp.max(jnp.abs(results["anisotropic"] / results[NAV.name] - 1.0))) > 1e-3
