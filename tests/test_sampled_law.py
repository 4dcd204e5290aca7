"""``rotopt.laws.sample``: a law tabulated on the engines' grid gives the engines the same gimbal
states, so the same errors, and every sampled law on one grid, whatever its gimbals, shares one
compiled kernel."""

import jax
import numpy as np
import pytest

import rotopt
from rotopt import kalman, laws, motion
from rotopt.expected_error import _covariance
from rotopt.kalman import _run
from rotopt.propagator import _propagate

PRIOR = rotopt.imu.grade("navigation")
SITE = motion.Stationary(lat_deg=58.0)
HORIZON_S = 120.0


def _short(name):
    """Library law ``name`` with short dwells, so that a 120 s run holds several flips."""
    return laws.get(name, dwell_s=20.0)


def test_sampled_states_are_the_law_states_on_the_grid_and_linear_between():
    law = _short("2axis-16pos")
    sampled = laws.sample(law, duration_s=HORIZON_S, dt_s=1.0)
    assert sampled.C_sb.shape == (241, 3, 3) and sampled.angles.shape == (241, 2)
    for t in (0.0, 20.5, 21.0, 23.5, 70.0, 120.0):  # from 20 s: the first flip
        want, got = law(t), sampled(t)
        for a, b in zip(jax.tree.leaves(want), jax.tree.leaves(got)):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-13, atol=1e-15)
    mid = sampled(20.75)  # between the points 20.5 and 21.0, in the flip's ramp: their mean
    lo, hi = law(20.5), law(21.0)
    np.testing.assert_allclose(mid.omega_bs_s_rps, 0.5 * (lo.omega_bs_s_rps + hi.omega_bs_s_rps), rtol=1e-12)
    np.testing.assert_allclose(sampled.angles_rad(20.75), 0.5 * (lo.angles_rad + hi.angles_rad), rtol=1e-12)
    assert float(np.abs(lo.omega_bs_s_rps - hi.omega_bs_s_rps).max()) > 1e-3  # the flip is moving there
    np.testing.assert_allclose(sampled(2000.0).C_sb, law(120.0).C_sb, atol=1e-15)  # held past the end


@pytest.mark.parametrize("name, dt_s", [("2axis-16pos", 1.0), ("1axis-reversal", 0.5)])
def test_engines_give_the_same_errors_on_a_sampled_law(name, dt_s):
    law = _short(name) if name == "2axis-16pos" else laws.get(name)
    sampled = laws.sample(law, duration_s=HORIZON_S, dt_s=dt_s)
    grid = dict(duration_s=HORIZON_S, dt_s=dt_s, save_dt_s=30.0)
    want = rotopt.covariance(law, PRIOR, SITE, **grid)
    got = rotopt.covariance(sampled, PRIOR, SITE, **grid)
    np.testing.assert_allclose(got.horizontal_rms_m, want.horizontal_rms_m, rtol=1e-11)
    for term, series in want.term_horizontal_rms_m.items():
        np.testing.assert_allclose(got.term_horizontal_rms_m[term], series, rtol=1e-10, atol=1e-12)
    errors = PRIOR.sample(jax.random.key(4))
    key = jax.random.key(5)
    want = rotopt.propagate(law, errors, SITE, key=key, **grid)
    got = rotopt.propagate(sampled, errors, SITE, key=key, **grid)
    np.testing.assert_allclose(got.position_error_m, want.position_error_m, rtol=1e-10, atol=1e-9)
    assert float(np.abs(want.position_error_m).max()) > 1e-3  # the errors are not trivially zero


def test_sampled_laws_share_one_compiled_kernel_whatever_their_gimbals():
    grid = dict(duration_s=HORIZON_S, dt_s=1.0)
    first = laws.sample(laws.get("2axis-8pos", dwell_s=15.0), **grid)
    rotopt.covariance(first, PRIOR, SITE, save_dt_s=30.0, **grid)
    rotopt.propagate(first, PRIOR.std, SITE, save_dt_s=30.0, **grid)
    cov_before, prop_before = _covariance._cached._cache_size(), _propagate._cached._cache_size()
    # Another family, another step template, a single azimuth axis: the same structure once sampled.
    for law in (laws.get("2axis-calib", dwell_s=12.0), laws.get("2axis-continuous"), laws.get("1axis-4pos"),
                laws.get("1axis-reversal")):  # fmt: skip
        sampled = laws.sample(law, **grid)
        rotopt.covariance(sampled, PRIOR, SITE, save_dt_s=30.0, **grid)
        rotopt.propagate(sampled, PRIOR.std, SITE, save_dt_s=30.0, **grid)
    assert _covariance._cached._cache_size() == cov_before
    assert _propagate._cached._cache_size() == prop_before


def test_the_filter_gives_the_same_sigmas_on_a_sampled_law_and_compiles_once():
    """The covariance channel (:func:`rotopt.kalman.covariance_channel`) reads a sampled law's
    gimbal states alone: the same sigma_k as on the law, and one compiled filter for another
    family on the same grid (what the reports of rotopt.objectives rely on)."""

    def sigma(law):
        model = kalman.CalibrationModel(law, SITE, PRIOR, reference=kalman.FixedSite(interval_s=10.0))
        return np.asarray(kalman.covariance_channel(model, duration_s=HORIZON_S, dt_s=1.0).sigma_ratio)

    law = _short("2axis-16pos")
    want = sigma(law)
    np.testing.assert_allclose(sigma(laws.sample(law, duration_s=HORIZON_S, dt_s=1.0)), want, rtol=1e-10)
    assert float(np.min(want[-1])) < 0.9  # the filter has learned something in 120 s
    before = _run._cached._cache_size()
    sigma(laws.sample(laws.get("2axis-calib", dwell_s=12.0), duration_s=HORIZON_S, dt_s=1.0))
    assert _run._cached._cache_size() == before


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(law="2axis-16pos", duration_s=100.0, dt_s=1.0), "law: expected a rotation law"),
        (dict(duration_s=-1.0, dt_s=1.0), "duration_s"),
        (dict(duration_s=100.0, dt_s=float("nan")), "dt_s"),
    ],
)
def test_sample_rejects_bad_input_naming_the_argument(kwargs, match):
    kwargs = {"law": laws.get("none"), **kwargs}
    with pytest.raises(ValueError, match=match):
        laws.sample(kwargs.pop("law"), **kwargs)
