"""Differentiability, batching, Monte Carlo agreement and input validation of the propagator."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rotopt
from rotopt import earth, kalman, laws, motion
from rotopt.coefficients import DETERMINISTIC
from rotopt.error_dynamics import error_matrix, noise_input_matrix
from rotopt.expected_error import NOISE_TERMS, _covariance
from rotopt.imu import from_vector, to_vector
from rotopt.integrate import rk4_affine, rk4_step, run_sums, run_weights, transition_powers
from rotopt.kinematics import stages, step_kinematics
from rotopt.propagator import _propagate

M = motion.Stationary(lat_deg=58.0)


def _final_sq_error(law, errors, hours=24.0, dt_s=2.0):
    r = rotopt.propagate(law, errors, M, duration_s=hours * 3600.0, dt_s=dt_s, save_dt_s=3600.0)
    return jnp.sum(r.position_error_m[-1, :2] ** 2)


def _central_difference(fn, x, h):
    return (fn(x + h) - fn(x - h)) / (2.0 * h)


ERRORS = rotopt.ImuErrors.from_datasheet(
    gyro_bias_dph=(0.003, -0.002, 0.004), accel_bias_ug=(20.0, -10.0, 5.0), gyro_scale_ppm=5.0,
    gyro_axis_arcsec=3.0, gyro_delay_ms=0.2, accel_lever_mm=3.0,
)  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "field", "h", "hours"),
    [
        ("1axis-4pos", "dwell_s", 1e-6, 24.0),
        ("1axis-reversal", "ramp_s", 1e-7, 6.0),
        ("2axis-8pos", "flip_rate_rps", 1e-9, 6.0),
    ],
)
def test_gradient_wrt_law_parameter_matches_finite_differences(name, field, h, hours):
    """AD differentiates the discretized run exactly, so the finite-difference step must be far
    below the scale (dt / number of flips) on which flip timing moves across the time grid."""
    law = laws.get(name)

    def loss(p):
        return _final_sq_error(eqx.tree_at(lambda lw: getattr(lw, field), law, p), ERRORS, hours=hours)

    p0 = getattr(law, field)
    grad = jax.grad(loss)(p0)
    fd = _central_difference(loss, p0, h)
    assert float(jnp.abs(fd)) > 0.0
    assert float(grad) == pytest.approx(float(fd), rel=2e-4)
    assert float(jax.jacfwd(loss)(p0)) == pytest.approx(float(grad), rel=1e-9)


@pytest.mark.slow
def test_gradient_wrt_error_coefficients_matches_finite_differences():
    law = laws.get("2axis-16pos")

    def loss(bias):
        return _final_sq_error(law, eqx.tree_at(lambda e: e.gyro_bias_rps, ERRORS, bias))

    b0 = ERRORS.gyro_bias_rps
    grad = jax.grad(loss)(b0)
    for i in range(3):
        e = jnp.zeros(3).at[i].set(1e-10)
        fd = (loss(b0 + e) - loss(b0 - e)) / 2e-10
        assert float(grad[i]) == pytest.approx(float(fd), rel=1e-5)


def test_gradient_finite_at_degenerate_laws():
    """Zero rotation rate, and flips with zero dwell (starting at t = 0)."""
    still = laws.ContinuousRotation(axes=("z",), rate_rps=jnp.zeros(1), ramp_s=jnp.asarray(2.0),
                                    turn_rad=jnp.asarray(2 * jnp.pi), reversal=False)  # fmt: skip
    g = jax.grad(lambda r: _final_sq_error(eqx.tree_at(lambda lw: lw.rate_rps, still, r), ERRORS, hours=1.0))(
        still.rate_rps
    )
    assert bool(jnp.all(jnp.isfinite(g))) and float(jnp.abs(g[0])) > 0.0
    flips = laws.get("1axis-4pos", dwell_s=0.0)
    g = jax.grad(lambda d: _final_sq_error(eqx.tree_at(lambda lw: lw.dwell_s, flips, d), ERRORS, hours=1.0))(
        flips.dwell_s
    )
    assert bool(jnp.isfinite(g))


def test_covariance_under_jit_and_grad():
    """``covariance`` as one differentiable function of the law: its jit-compiled gradient in a
    dwell time matches central differences (vmap over laws: tests/test_optimize.py)."""
    prior = rotopt.imu.grade("navigation")
    law = laws.get("2axis-8pos", dwell_s=120.0)
    kw = dict(duration_s=3600.0, dt_s=2.0, save_dt_s=3600.0, terms=False)

    def loss(d):
        cov = rotopt.covariance(eqx.tree_at(lambda lw: lw.dwell_s, law, d), prior, M, **kw)
        return cov.horizontal_rms_m[-1]

    d0 = jnp.asarray(120.0)
    grad = jax.jit(jax.grad(loss))(d0)
    fd = _central_difference(loss, d0, 1e-6)
    assert float(jnp.abs(fd)) > 0.0
    assert float(grad) == pytest.approx(float(fd), rel=1e-4)
    assert rotopt.covariance(law, prior, M, **kw).term_horizontal_rms_m == {}


def test_vmap_over_error_draws_and_laws_equals_python_loop():
    prior = rotopt.imu.grade("navigation")
    keys = jax.random.split(jax.random.key(3), 3)
    draws = jax.vmap(prior.sample)(keys)
    law = laws.get("1axis-4pos", dwell_s=60.0)

    def run(law_, e):
        return rotopt.propagate(law_, e, M, duration_s=1800.0, dt_s=2.0, save_dt_s=60.0).position_error_m

    batched = jax.vmap(run, in_axes=(None, 0))(law, draws)
    for i in range(3):
        one = run(law, jax.tree.map(lambda a, i=i: a[i], draws))
        np.testing.assert_allclose(batched[i], one, rtol=1e-12, atol=1e-12)

    dwells = jnp.array([30.0, 60.0, 90.0])
    first = jax.tree.map(lambda a: a[0], draws)
    batched = jax.vmap(lambda d: run(eqx.tree_at(lambda lw: lw.dwell_s, law, d), first))(dwells)
    for i, d in enumerate(dwells):
        np.testing.assert_allclose(batched[i], run(laws.get("1axis-4pos", dwell_s=float(d)), first),
                                   rtol=1e-12, atol=1e-12)  # fmt: skip


def test_same_seed_same_numbers_and_noise_matches_covariance():
    """Monte Carlo of noise realizations against the covariance channel (independent method)."""
    errors = rotopt.ImuErrors.from_datasheet(
        gyro_arw_dpsh=0.01,
        accel_vrw_ug_per_sqrthz=50.0,
        gyro_bias_instability_dph=0.01,
        gyro_bias_tau_s=600.0,
    )
    prior = rotopt.ImuPrior(name="noise-only", std=errors)
    law = laws.get("1axis-reversal")
    kw = dict(duration_s=3600.0, dt_s=2.0, save_dt_s=600.0)

    def run(key):
        return rotopt.propagate(law, errors, M, key=key, **kw).position_error_m

    a = run(jax.random.key(7))
    np.testing.assert_array_equal(a, run(jax.random.key(7)))
    assert not np.allclose(a, run(jax.random.key(8)))
    n = 400
    mc = jax.vmap(run)(jax.random.split(jax.random.key(0), n))
    mc_std = np.std(np.asarray(mc), axis=0)[-1, :2]
    cov = rotopt.covariance(law, prior, M, **kw)
    expected = np.asarray(cov.position_std_m[-1, :2])
    # Standard error of a sample std with n draws is about 1/sqrt(2n) = 3.5 %.
    np.testing.assert_allclose(mc_std, expected, rtol=0.12)


def test_deterministic_covariance_matches_monte_carlo_of_prior_draws():
    prior = rotopt.ImuPrior(
        name="small", std=rotopt.ImuErrors.from_datasheet(gyro_bias_dph=0.01, accel_bias_ug=50.0,
                                                          gyro_scale_ppm=20.0, gyro_axis_arcsec=10.0)
    )  # fmt: skip
    law = laws.get("2axis-8pos", dwell_s=60.0)
    kw = dict(duration_s=3600.0, dt_s=2.0, save_dt_s=900.0)
    draws = jax.vmap(prior.sample)(jax.random.split(jax.random.key(1), 300))
    mc = jax.vmap(lambda e: rotopt.propagate(law, e, M, **kw).position_error_m)(draws)
    mc_std = np.std(np.asarray(mc), axis=0)[-1, :2]
    cov = rotopt.covariance(law, prior, M, **kw)
    np.testing.assert_allclose(mc_std, np.asarray(cov.position_std_m[-1, :2]), rtol=0.15)
    # The East/North covariance, cross term included, against the draws' sample covariance.
    en = np.asarray(cov.horizontal_cov_m2)
    assert en.shape == (cov.t_s.size, 2, 2)
    np.testing.assert_allclose(np.trace(en, axis1=1, axis2=2), np.asarray(cov.horizontal_rms_m) ** 2,
                               rtol=1e-12, atol=0.0)  # fmt: skip
    mc_en = np.cov(np.asarray(mc)[:, -1, :2], rowvar=False)
    corr = en[-1, 0, 1] / np.sqrt(en[-1, 0, 0] * en[-1, 1, 1])
    assert abs(corr) > 0.2  # a case whose East and North errors are correlated
    mc_corr = mc_en[0, 1] / np.sqrt(mc_en[0, 0] * mc_en[1, 1])
    assert mc_corr == pytest.approx(corr, abs=0.12)  # the standard error is (1 - corr^2)/sqrt(300)


NOISE_KW = dict(duration_s=1800.0, dt_s=2.0, save_dt_s=600.0)


def test_noise_terms_split_the_noise_variance_and_match_closed_forms():
    """White noise, bias instability and rate random walk are budget terms of their own.

    Fixed base, no rotation, accelerometer noise only: the horizontal error obeys Schuler's
    equation with the Foucault rotation, ``x'' + 2i W_z x' + w_s^2 x = n``, whose variance
    for isotropic noise is that of an oscillator at ``w^2 = w_s^2 + W_z^2``: white noise of
    density ``N^2`` gives ``N^2 / w^2 (t/2 - sin(2wt) / 4w)`` per axis, a random-walk bias
    ``K^2 / w^4 (3t/2 - 2 sin(wt)/w + sin(2wt) / 4w)``. A Gauss-Markov bias whose correlation
    time is far beyond the horizon is a random constant: its term equals the term of a
    deterministic bias with the same sigma (sensitivities, not the covariance equation).
    The three sources are in one prior, so each term must come out of the mix alone.
    """
    vrw_ug, rrw_ug, gm_ug, gm_dph = 50.0, 50.0, 20.0, 0.01
    noisy = rotopt.ImuErrors.from_datasheet(
        accel_vrw_ug_per_sqrthz=vrw_ug, accel_rrw_ug_per_sqrth=rrw_ug, accel_bias_instability_ug=gm_ug,
        gyro_bias_instability_dph=gm_dph, accel_bias_tau_s=1e10, gyro_bias_tau_s=1e10,
    )  # fmt: skip
    law = laws.get("none")
    cov = rotopt.covariance(law, rotopt.ImuPrior(name="noise", std=noisy), M, **NOISE_KW)
    assert set(NOISE_TERMS) <= set(cov.term_horizontal_rms_m)
    var = {k: np.asarray(cov.term_horizontal_rms_m[k]) ** 2 for k in NOISE_TERMS}
    np.testing.assert_allclose(sum(var.values()), np.asarray(cov.horizontal_rms_m) ** 2, rtol=1e-12)

    t = np.asarray(cov.t_s)[1:]
    lat = np.deg2rad(58.0)
    r_m, r_n = (float(r) for r in earth.radii_m(lat))
    w = np.sqrt(
        float(earth.gravity_mps2(lat, 0.0)) / np.sqrt(r_m * r_n) + (earth.OMEGA_IE_RPS * np.sin(lat)) ** 2
    )
    ug = 9.80665e-6
    white = 2.0 * (vrw_ug * ug) ** 2 / w**2 * (t / 2 - np.sin(2 * w * t) / (4 * w))
    rrw = (
        2.0
        * (rrw_ug * ug / 60.0) ** 2
        / w**4
        * (1.5 * t - 2 * np.sin(w * t) / w + np.sin(2 * w * t) / (4 * w))
    )
    np.testing.assert_allclose(var["white_noise"][1:], white, rtol=1e-5)
    # Earth-rate couplings of the tilt, left out of the closed form, add a few 1e-4.
    np.testing.assert_allclose(var["rate_random_walk"][1:], rrw, rtol=2e-3)

    constant = rotopt.ImuErrors.from_datasheet(accel_bias_ug=gm_ug, gyro_bias_dph=gm_dph)
    det = rotopt.covariance(law, rotopt.ImuPrior(name="bias", std=constant), M, **NOISE_KW)
    np.testing.assert_allclose(var["bias_instability"], np.asarray(det.horizontal_rms_m) ** 2, rtol=1e-5)


def test_short_gauss_markov_bias_is_white_noise_of_density_2_sigma2_tau():
    """A Gauss-Markov bias (sigma, tau) seen on time scales far beyond tau is white noise of
    spectral density ``2 sigma^2 tau`` (its autocorrelation ``sigma^2 exp(-|t|/tau)`` integrates
    to that): a random walk ``N = sigma sqrt(2 tau)``. With tau = 10 s against the Schuler period
    the two horizontal errors agree to O(tau / t) after the first hour (measured 0.09 %); the
    driving intensity ``2 sigma^2 / tau`` without its 2 would give 1/sqrt(2) of the error."""
    sigma_dph, sigma_ug, tau_s = 0.02, 30.0, 10.0
    markov = rotopt.ImuErrors.from_datasheet(
        gyro_bias_instability_dph=sigma_dph, accel_bias_instability_ug=sigma_ug, gyro_bias_tau_s=tau_s,
        accel_bias_tau_s=tau_s,
    )  # fmt: skip
    root = np.sqrt(2.0 * tau_s)  # sqrt(s): sigma * root is the random-walk coefficient
    white = rotopt.ImuErrors(
        gyro_arw_rad_per_sqrts=np.full(3, np.deg2rad(sigma_dph) / 3600.0 * root),
        accel_vrw_mps_per_sqrts=np.full(3, sigma_ug * 9.80665e-6 * root),
    )
    kw = dict(duration_s=6 * 3600.0, dt_s=2.0, save_dt_s=600.0)
    law = laws.get("none")  # a rotating IMU would modulate the bias at its flip rates
    gm = rotopt.covariance(law, rotopt.ImuPrior(name="markov", std=markov), M, **kw)
    wn = rotopt.covariance(law, rotopt.ImuPrior(name="white", std=white), M, **kw)
    t = np.asarray(gm.t_s)
    got = np.asarray(gm.term_horizontal_rms_m["bias_instability"])[t >= 3600.0]
    ref = np.asarray(wn.term_horizontal_rms_m["white_noise"])[t >= 3600.0]
    assert np.min(ref) > 10.0
    np.testing.assert_allclose(got, ref, rtol=3e-3)


def _reference_noise_covariance(law, errors, mot, dt, n_steps):
    """The noise channel written the plain way: RK4 on ``P' = A P + P A^T + Q`` for the full
    21-state system (9 errors, Gauss-Markov and random-walk biases), all sources at once, step by
    step with the kinematics inside the step. Returns the final 21 x 21 covariance."""
    n = 9
    m = errors.noise
    white, sigma, tau, rrw = m.white, m.sigma, m.tau_s, m.rrw
    mask = rotopt.states.vertical_mask("held")

    def system(kin):
        b = noise_input_matrix(kin, mask)
        a = jnp.zeros((n + 12, n + 12)).at[:n, :n].set(error_matrix(kin) * mask[:, None])
        a = (
            a.at[:n, n : n + 6]
            .set(b)
            .at[:n, n + 6 :]
            .set(b)
            .at[n : n + 6, n : n + 6]
            .set(jnp.diag(-1.0 / tau))
        )
        q = jnp.zeros((n + 12, n + 12)).at[:n, :n].set(b @ jnp.diag(white**2) @ b.T)
        q = (
            q.at[n : n + 6, n : n + 6]
            .set(jnp.diag(2.0 * sigma**2 / tau))
            .at[n + 6 :, n + 6 :]
            .set(jnp.diag(rrw**2))
        )
        return a, q

    def step(carry, k):
        pos, p = carry
        kin, pos_next = step_kinematics(mot, law, k * dt, pos, dt)
        a, q = jax.vmap(system)(kin)

        def rhs(stage, c):
            return a[stage] @ c + c @ a[stage].T + q[stage]

        p = rk4_step(rhs, p, dt)
        return (pos_next, 0.5 * (p + p.T)), None

    p0 = jnp.zeros((n + 12, n + 12)).at[n : n + 6, n : n + 6].set(jnp.diag(sigma**2))
    (_, p), _ = jax.lax.scan(step, (mot.initial_position, p0), jnp.arange(n_steps, dtype=float))
    return p


@pytest.mark.parametrize(
    ("law_name", "mot"),
    [("2axis-16pos", M), ("1axis-reversal", motion.Ship(lat_deg=58.0, speed_kn=15.0, course_deg=30.0))],
)
def test_noise_channel_equals_rk4_on_the_full_covariance_equation(law_name, mot):
    """The noise channel (per source, bias blocks, ``P <- M P M^T + Q_d``) against RK4 on the
    whole 21-state covariance equation with every source at once: the same variances to far
    below the tolerances of the physics checks, on a rotating law and a ship."""
    errors = rotopt.ImuErrors.from_datasheet(
        gyro_arw_dpsh=0.01, accel_vrw_ug_per_sqrthz=50.0, gyro_bias_instability_dph=0.01,
        gyro_bias_tau_s=600.0, accel_bias_instability_ug=20.0, gyro_rrw_dph_per_sqrth=0.01,
        accel_rrw_ug_per_sqrth=30.0,
    )  # fmt: skip
    law, dt, n_steps = laws.get(law_name), 1.0, 1800
    cov = rotopt.covariance(law, rotopt.ImuPrior(name="noise", std=errors), mot, duration_s=dt * n_steps,
                            dt_s=dt, save_dt_s=dt * n_steps)  # fmt: skip
    p = _reference_noise_covariance(law, errors, mot, dt, n_steps)
    var = np.diagonal(np.asarray(p))
    np.testing.assert_allclose(np.asarray(cov.attitude_std_rad[-1]), np.sqrt(var[:3]), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(cov.velocity_std_mps[-1, :2]), np.sqrt(var[3:5]), rtol=1e-6)
    # Latitude and longitude variances in metres at the true end point.
    lat, _, h = np.asarray(rotopt.propagate(law, errors.without_noise(), mot, duration_s=dt * n_steps,
                                            dt_s=dt, save_dt_s=dt * n_steps).true_lat_lon_h[-1])  # fmt: skip
    r_m, r_n = (float(r) for r in earth.radii_m(lat))
    std_en = np.array([np.sqrt(var[7]) * (r_n + h) * np.cos(lat), np.sqrt(var[6]) * (r_m + h)])
    np.testing.assert_allclose(np.asarray(cov.position_std_m[-1, :2]), std_en, rtol=1e-6)
    # The three sources' terms add up to the total.
    terms = cov.term_horizontal_rms_m
    total = sum(np.asarray(terms[k][-1]) ** 2 for k in NOISE_TERMS)
    np.testing.assert_allclose(total, np.asarray(cov.horizontal_rms_m[-1]) ** 2, rtol=1e-12)


@pytest.mark.parametrize(
    ("mot", "rrw"), [(M, True), (motion.Ship(lat_deg=58.0, speed_kn=15.0, course_deg=30.0), False)]
)
def test_totals_without_the_budget_equal_the_budgeted_ones(mot, rrw):
    """``terms=False`` runs the white noise inside the Gauss-Markov channel (one channel fewer):
    the same totals as the budgeted run, where every source has its own channel, on a fixed base
    and a ship, with and without the rate random walk channel."""
    errors = rotopt.ImuErrors.from_datasheet(
        gyro_bias_dph=0.01, accel_bias_ug=30.0, gyro_scale_ppm=5.0, gyro_arw_dpsh=0.0002,
        accel_vrw_ug_per_sqrthz=3.0, gyro_bias_instability_dph=0.005, gyro_bias_tau_s=600.0,
        accel_bias_instability_ug=20.0, gyro_rrw_dph_per_sqrth=0.01 if rrw else 0.0,
    )  # fmt: skip
    prior = rotopt.ImuPrior(name="mixed", std=errors)
    kw = dict(duration_s=1800.0, dt_s=2.0, save_dt_s=600.0)
    law = laws.get("2axis-8pos", dwell_s=60.0)
    budgeted = rotopt.covariance(law, prior, mot, **kw)
    total = rotopt.covariance(law, prior, mot, terms=False, **kw)
    assert total.term_horizontal_rms_m == {}
    # Every source counts at the horizon, so a source lost in the merge would show.
    for term in ("white_noise", "bias_instability", "gyro_bias_rps") + (("rate_random_walk",) if rrw else ()):
        assert float(budgeted.term_horizontal_rms_m[term][-1]) > 0.05 * float(budgeted.horizontal_rms_m[-1])
    fields = ("horizontal_rms_m", "position_std_m", "velocity_std_mps", "attitude_std_rad",
              "horizontal_cov_m2")
    for field in fields:
        np.testing.assert_allclose(np.asarray(getattr(total, field)), np.asarray(getattr(budgeted, field)),
                                   rtol=1e-10, atol=1e-14, err_msg=field)  # fmt: skip


def test_horizontal_sensitivity_is_the_propagated_error_per_unit_coefficient():
    """The covariance's per-coefficient sensitivity times any combination ``d`` of coefficients
    is the error :func:`rotopt.propagate` gives for the errors ``d`` (a second engine), on a
    rotating law on a ship; it is left out without the budget."""
    ship = motion.Ship(lat_deg=58.0, speed_kn=12.0, course_deg=40.0)
    law = laws.get("2axis-16pos", dwell_s=30.0)
    kw = dict(duration_s=1800.0, dt_s=1.0, save_dt_s=300.0)
    cov = rotopt.covariance(law, rotopt.imu.grade("navigation"), ship, **kw)
    sens = np.asarray(cov.horizontal_sensitivity_m)
    assert sens.shape == (7, 2, to_vector(ERRORS, DETERMINISTIC).size)
    d = to_vector(ERRORS, DETERMINISTIC)  # biases, scale factors, axes, a delay and a lever arm together
    want = rotopt.propagate(law, from_vector(rotopt.ImuErrors(), DETERMINISTIC, d), ship, **kw)
    np.testing.assert_allclose(sens @ np.asarray(d), np.asarray(want.position_error_m)[:, :2], rtol=1e-9,
                               atol=1e-9)  # fmt: skip
    assert float(np.abs(want.position_error_m[-1, :2]).max()) > 10.0
    total = rotopt.covariance(law, rotopt.imu.grade("navigation"), ship, terms=False, **kw)
    assert total.horizontal_sensitivity_m is None


def test_no_retrace_for_new_coefficient_values():
    law = laws.get("1axis-4pos", dwell_s=60.0)
    kw = dict(duration_s=600.0, dt_s=2.0, save_dt_s=60.0)
    rotopt.propagate(law, ERRORS, M, **kw)
    before = _propagate._cached._cache_size()
    for scale in (2.0, 3.0):
        e = jax.tree.map(lambda a, s=scale: a * s, ERRORS)
        rotopt.propagate(laws.get("1axis-4pos", dwell_s=30.0 * scale), e, M, **kw)
    assert _propagate._cached._cache_size() == before


def test_one_compilation_per_law_family_and_shape():
    """The covariance kernel and the filter's channel compile once per law family and grid:
    new parameter values (dwell, prior sigmas) reuse the compiled kernel."""
    prior = rotopt.imu.grade("navigation")
    kw = dict(duration_s=1200.0, dt_s=2.0, save_dt_s=600.0, terms=False)
    rotopt.covariance(laws.get("2axis-8pos", dwell_s=60.0), prior, M, **kw)
    before = _covariance._cached._cache_size()
    for scale in (2.0, 3.0):
        p = rotopt.ImuPrior(name="scaled", std=jax.tree.map(lambda a, s=scale: a * s, prior.std))
        rotopt.covariance(laws.get("2axis-8pos", dwell_s=30.0 * scale), p, M, **kw)
    assert _covariance._cached._cache_size() == before
    model = kalman.CalibrationModel(laws.get("2axis-calib"), M, prior, fields=kalman.STANDARD,
                                    reference=kalman.FixedSite(interval_s=10.0))  # fmt: skip
    kalman.covariance_channel(model, duration_s=600.0, save_dt_s=600.0)
    before = kalman._run._cached._cache_size()
    other = eqx.tree_at(lambda m: m.law.dwell_s, model, model.law.dwell_s * 0.75)
    kalman.covariance_channel(other, duration_s=600.0, save_dt_s=600.0)
    assert kalman._run._cached._cache_size() == before


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        (dict(duration_s=0.0), "duration_s"),
        (dict(duration_s=-5.0), "duration_s"),
        (dict(duration_s=600.0, dt_s=0.0), "dt_s"),
        (dict(duration_s=600.0, dt_s=float("nan")), "dt_s"),
        (dict(duration_s=600.0, save_dt_s=7.5, dt_s=2.0), "save_dt_s"),
        (dict(duration_s=601.0, dt_s=2.0), "duration_s"),
        (dict(duration_s=600.0, vertical="floating"), "vertical"),
        (dict(duration_s=600.0, initial_error=np.zeros(6)), "initial_error"),
    ],
)
def test_bad_horizon_and_options_name_the_argument(kwargs, word):
    with pytest.raises(ValueError, match=word):
        rotopt.propagate(laws.get("none"), ERRORS, M, **kwargs)


def test_bad_objects_name_the_argument():
    with pytest.raises(ValueError, match="law"):
        rotopt.propagate("1axis-4pos", ERRORS, M, duration_s=60.0)
    with pytest.raises(ValueError, match="errors"):
        rotopt.propagate(laws.get("none"), {"gyro_bias_dph": 1.0}, M, duration_s=60.0)
    with pytest.raises(ValueError, match="motion"):
        rotopt.propagate(laws.get("none"), ERRORS, 58.0, duration_s=60.0)
    with pytest.raises(ValueError, match="prior"):
        rotopt.covariance(laws.get("none"), ERRORS, M, duration_s=60.0)
    with pytest.raises(ValueError, match="gyro_bias_rps"):
        rotopt.ImuErrors(gyro_bias_rps=[1.0, float("inf"), 0.0])


class _TimeVaryingStationary(motion.Stationary):
    """A fixed base the engines must treat as moving: every point's own system matrix."""

    fixed_base = False


def test_the_fixed_base_path_gives_the_general_path_numbers():
    """On a fixed base propagate computes one transition for every step, and the sensor
    kinematics, forcing and noise with the point axis last (rotopt.layout); the general path
    evaluates F at every stage point, point-first. With noise (held samples) and a gimbal law,
    1 h at 0.5 s."""
    moving = _TimeVaryingStationary(lat_deg=58.0)
    assert M.fixed_base and not moving.fixed_base
    kw = dict(duration_s=3600.0, dt_s=0.5, save_dt_s=60.0, key=jax.random.key(3))
    fixed = rotopt.propagate(laws.get("2axis-16pos"), ERRORS, M, **kw)
    general = rotopt.propagate(laws.get("2axis-16pos"), ERRORS, moving, **kw)
    assert float(jnp.max(jnp.abs(general.horizontal_error_m))) > 1.0
    scale = np.max(np.abs(np.asarray(general.state)), axis=0)  # per state, its own units
    scale[scale == 0.0] = 1.0  # the height error, held
    np.testing.assert_allclose(np.asarray(fixed.state) / scale, np.asarray(general.state) / scale, atol=1e-11)
    np.testing.assert_allclose(fixed.horizontal_error_m, general.horizontal_error_m, rtol=1e-11, atol=1e-9)


def test_run_weights_give_the_stepwise_recursion():
    """A run of s RK4 steps with one transition M, as M^s and one weighted sum over the run's
    points, against x <- M x + m stepped (rk4_affine's m from the stages), on a random system."""
    rng = np.random.default_rng(7)
    n, p, steps, runs, dt = 9, 4, 7, 3, 0.5
    f = jnp.broadcast_to(jnp.asarray(0.2 * rng.normal(size=(n, n))), (3, n, n))
    u = jnp.asarray(rng.normal(size=(2 * steps * runs + 1, n, p)))
    m_mat, m_steps = rk4_affine(f, stages(u), dt)
    np.testing.assert_allclose(transition_powers(m_mat, 6)[5], np.linalg.matrix_power(np.asarray(m_mat), 5),
                               rtol=1e-13)  # fmt: skip
    g, powers = run_weights(m_mat, f, dt, steps)
    np.testing.assert_allclose(powers[steps], np.linalg.matrix_power(np.asarray(m_mat), steps), rtol=1e-13)
    sums = run_sums(g, u, steps, dt)
    assert sums.shape == (runs, n, p)
    for r in range(runs):
        x = np.zeros((n, p))
        for k in range(steps):
            x = np.asarray(m_mat) @ x + np.asarray(m_steps[r * steps + k])
        np.testing.assert_allclose(sums[r], x, rtol=0.0, atol=1e-13 * np.abs(x).max())


@pytest.mark.parametrize(
    "save_dt_s, block_steps, terms",
    # runs of 1, 30 and 150 steps; 450 split across blocks
    [(2.0, 1024, False), (60.0, 1024, True), (300.0, 200, False), (900.0, 200, True)],
)
def test_the_fixed_base_covariance_gives_the_general_path_numbers(save_dt_s, block_steps, terms):
    """On a fixed base the covariance moves every channel a whole save interval at once: the
    sensitivities by M^s and one weighted sum over its points (rotopt.integrate.run_weights),
    the noise channels by the interval's composed map (expected_error._run_forcing); the general
    path steps them all. Saves at every step (stepped there too, with the weighted sums as the
    steps' forcing), blocks of several intervals, of one, and an interval split across
    blocks; 1 h at 2 s, with and without the budget's terms (the white noise in its own channel
    and in the Gauss-Markov one)."""
    moving = _TimeVaryingStationary(lat_deg=58.0)
    prior = rotopt.imu.grade("navigation")
    kw = dict(duration_s=3600.0, dt_s=2.0, save_dt_s=save_dt_s, block_steps=block_steps, terms=terms)
    law = laws.get("2axis-8pos", dwell_s=60.0)
    fixed = rotopt.covariance(law, prior, M, **kw)
    general = rotopt.covariance(law, prior, moving, **kw)
    assert float(general.horizontal_rms_m[-1]) > 1.0
    np.testing.assert_allclose(fixed.horizontal_rms_m, general.horizontal_rms_m, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(fixed.attitude_std_rad, general.attitude_std_rad, rtol=1e-11, atol=1e-15)
    assert fixed.term_horizontal_rms_m.keys() == general.term_horizontal_rms_m.keys()
    for term, series in general.term_horizontal_rms_m.items():
        np.testing.assert_allclose(fixed.term_horizontal_rms_m[term], series, rtol=1e-10, atol=1e-9)


def test_a_prior_without_rate_random_walk_skips_its_channel_with_the_same_numbers():
    prior = rotopt.imu.grade("navigation")
    assert not np.any(np.asarray(prior.std.noise.rrw))  # the built-in grade has none
    args = (laws.get("2axis-8pos", dwell_s=60.0), prior.std, M, 2.0, 4, 150, "held", True)
    full, skipped = _covariance(*args, with_rrw=True), _covariance(*args, with_rrw=False)
    # Two programs: the same arithmetic, but XLA may order a sum differently in each (one ulp on
    # an AMD EPYC at optimization level 0), so equal to rounding, not bit for bit.
    np.testing.assert_allclose(skipped.horizontal_rms_m, full.horizontal_rms_m, rtol=1e-14, atol=0.0)
    for term, series in full.term_horizontal_rms_m.items():
        np.testing.assert_allclose(skipped.term_horizontal_rms_m[term], series, rtol=1e-14, atol=0.0)
    assert float(full.term_horizontal_rms_m["bias_instability"][-1]) > 0.0
