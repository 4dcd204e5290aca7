"""experiments/ship_delay.py: on the ship the gyro delay term is a cost of turning (the law
``none`` pays little of it, slower flips pay more), and on the fixed base it is small; its
law-dependent part is the gyros' delay differences, rectifying the hull's rates while a flip
turns the sensor axes off the hull's principal axes."""

import json

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import rotopt
from rotopt import laws
from rotopt.units import DEG

import experiment_scripts

sd = experiment_scripts.load("ship_delay")
FIRST = laws.load(sd.FIRST_SHIP_DESIGN)  # the ship design of 2026-12-23: 90 deg flips, a large delay


@pytest.mark.slow
def test_the_delay_term_on_the_ship_grows_with_the_time_spent_turning():
    record = sd.run(str(sd.FIRST_SHIP_DESIGN), (10.0, 2.0), (), hours=2.0, attribution=False)
    fast, slow = record["rows"]
    assert (fast["value"], slow["value"]) == (10.0, 2.0)
    assert fast["ship"]["gyro_delay_s_final_m"] > 1.5 * record["none"]["ship"]["gyro_delay_s_final_m"]
    assert slow["ship"]["gyro_delay_s_final_m"] > 1.1 * fast["ship"]["gyro_delay_s_final_m"]
    for row in (fast, slow):
        assert row["fixed"]["gyro_delay_s_final_m"] < 0.1 * row["ship"]["gyro_delay_s_final_m"]


@pytest.mark.slow
def test_a_delay_common_to_the_gyros_costs_every_law_the_same_and_differences_cost_the_law():
    """The propagator against the integration by parts: a common delay leaves the lag of the
    hull's rates, the same for every law; a difference of delays drifts by the law's flips."""
    design, ship = FIRST, sd.ship()

    def worst_m(law, delay):
        errors = eqx.tree_at(lambda e: e.gyro_delay_s, rotopt.ImuErrors(), 1e-4 * jnp.asarray(delay))
        r = rotopt.propagate(law, errors, ship, duration_s=7200.0, dt_s=0.5, save_dt_s=60.0)
        return float(np.max(np.asarray(r.horizontal_error_m)))

    common = [worst_m(law, [1.0, 1.0, 1.0]) for law in (design, laws.get("none"))]
    differential = [worst_m(law, [1.0, -1.0, 0.0]) for law in (design, laws.get("none"))]
    assert common[0] == pytest.approx(common[1], rel=0.05)
    assert differential[0] > 2.0 * differential[1]


@pytest.mark.slow
def test_the_sea_averaged_drift_is_the_hull_rectification_and_slow_flips_lose_the_cross_term():
    """The drift from the law's axes and the hull's rate covariance alone against the exact
    integrand along the full kinematics (hull x hull products), 2 h at 2 deg/s flips; the gimbal
    x hull products shrink with the flip rate, as they should (one flip's rate times the hull's
    attitude change during it)."""
    ship, design = sd.ship(), FIRST
    slow = eqx.tree_at(lambda law: law.flip_rate_rps, design, jnp.asarray(2.0 * DEG))
    sigma = rotopt.objectives.hull_rate_covariance(ship)
    assert sigma[1, 1] > sigma[0, 0] > sigma[2, 2] > 0.0  # roll (about body y), pitch, yaw
    _, averaged, _ = sd.sea_averaged_drifts(slow, 58.0, sigma, 7200.0)
    exact = sd.delay_drift_parts(slow, ship, 7200.0)
    hull = exact["hull_x_hull"]
    assert np.linalg.norm(averaged[-1] - hull[-1]) < 0.15 * np.linalg.norm(hull[-1])
    fast = sd.delay_drift_parts(design, ship, 7200.0)
    assert np.linalg.norm(exact["gimbal_x_hull"][-1]) < 0.3 * np.linalg.norm(fast["gimbal_x_hull"][-1])


@pytest.mark.slow
def test_the_sea_averaged_asymmetry_drift_is_the_mean_of_the_exact_one():
    """``-int C_b^n c_i E|omega_i|`` (Gaussian hull rates) against ``-int C_s^n e_i |omega_i|``
    along the full kinematics, 2 h; ``none`` keeps its sensor axes on the hull's, so its drift
    is the largest (nothing modulates it)."""
    ship = sd.ship()
    sigma = rotopt.objectives.hull_rate_covariance(ship)
    drift = {}
    for name, law in (("first ship design", FIRST), ("none", laws.get("none"))):
        _, _, averaged = sd.sea_averaged_drifts(law, 58.0, sigma, 7200.0)
        _, exact = sd.asymmetry_drift_exact(law, ship, 7200.0)
        assert np.linalg.norm(averaged[-1] - exact[-1]) < 0.2 * np.linalg.norm(exact[-1]), name
        drift[name] = np.linalg.norm(exact[-1])
    assert drift["none"] > 10.0 * drift["first ship design"]


@pytest.mark.slow
def test_the_drift_anneal_keeps_the_template_and_never_loses_to_its_start():
    """One iteration of the "drifts" anneal from 2axis-8pos: the same gimbal template, each
    gimbal's net turn kept, and a loss no worse than the start's, which itself is above the
    fixed-base response alone (the drifts add in quadrature)."""
    prior = rotopt.imu.grade("navigation")
    start = laws.get("2axis-8pos")
    sigma = jnp.asarray(rotopt.objectives.hull_rate_covariance(sd.ship()))
    law, loss = sd.anneal_on_the_sea("drifts", "2axis-8pos", prior, sigma, iterations=1, population=2,
                                     hours=0.5)  # fmt: skip
    assert law.step_axes == start.step_axes
    onehot = np.eye(len(law.axes))[list(law.step_axes)]
    turns = [np.asarray(x.step_angles_rad) @ onehot for x in (law, start)]
    np.testing.assert_allclose(turns[0], turns[1], atol=1e-12)
    n = rotopt.objectives.samples_for(start)
    cr = rotopt.objectives.CycleResponse(prior, rotopt.motion.Stationary(lat_deg=58.0), duration_s=1800.0,
                                         n_samples=n, statistic="both")  # fmt: skip
    delay, asym = sd.day_drifts_arcsec(start, prior, sigma, n)
    response = float(eqx.filter_jit(cr)(start))
    start_loss = float(np.sqrt(response**2 + sd.DRIFT_WEIGHT_M_PER_ARCSEC**2
                               * float(jnp.sum(delay**2) + jnp.sum(asym**2))))  # fmt: skip
    assert start_loss > response
    assert loss <= start_loss * (1.0 + 1e-12)


def test_the_experiment_writes_its_record(tmp_path, capsys):
    sd.main(["--law", "2axis-8pos", "--hours", "0.5", "--rates-dps", "10", "--dwell-scales", "2",
             "--check-laws", "2axis-8pos", "--out", str(tmp_path)])  # fmt: skip
    record = json.loads((tmp_path / "ship_delay.json").read_text())
    assert [(r["vary"], r["value"]) for r in record["rows"]] == [("rate", 10.0), ("dwell_scale", 2.0)]
    out = capsys.readouterr().out
    assert "| dwells x2 |" in out and "| roll only |" in out
    assert set(record["attribution"]) == set(sd.ATTRIBUTION)
    assert set(record["criterion_check"]) == {"2axis-8pos"}


def test_bad_arguments_exit_2(capsys):
    cases = ((["--rates-dps", "fast"], "--rates-dps"), (["--law", "nope"], "nope"),
             (["--dwell-scales", "-1"], "--dwell-scales"), (["--hours", "0.2"], "--hours"),
             (["--check-laws", "2axis-nope"], "2axis-nope"),
             (["--anneal-iterations", "0"], "--anneal-iterations"))  # fmt: skip
    for argv, fragment in cases:
        with pytest.raises(SystemExit) as e:
            sd.main(argv)
        assert e.value.code == 2
        assert fragment in capsys.readouterr().err


def test_a_half_turn_cancels_its_own_mid_flip_drift_and_a_quarter_turn_back_and_forth_does_not():
    """The sea-averaged drift of a delay difference, ``-(Sigma c) x c`` while a flip turns sensor
    axis ``c`` off the hull's principal axes, goes as ``sin 2 theta`` of the flip's angle: a 180 deg
    flip sweeps two adjacent quadrants alike and cancels it, 90 deg flips there and back sweep
    one quadrant twice and add (2 h, the same step template and dwells)."""
    sigma = rotopt.objectives.hull_rate_covariance(sd.ship())
    tau_s = float(np.asarray(rotopt.imu.grade("navigation").std.gyro_delay_s)[0])

    def drift_arcsec(angle_deg):
        law = laws.FlipSequence(axes=("x", "z"), step_axes=(1, 0, 1, 0),
                                step_angles_rad=jnp.asarray([1.0, 1.0, -1.0, -1.0]) * angle_deg * DEG,
                                dwell_s=jnp.asarray(100.0), flip_rate_rps=jnp.asarray(10.0 * DEG),
                                ramp_s=jnp.asarray(2.0))  # fmt: skip
        return sd.drift_arcsec(sd.sea_averaged_drifts(law, 58.0, sigma, 7200.0)[1][-1], tau_s)

    half, quarter = drift_arcsec(180.0), drift_arcsec(90.0)
    assert quarter > 1.0 and half < 0.1 * quarter, (half, quarter)
