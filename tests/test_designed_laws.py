"""The designed laws that ship in the library: valid law files, within the gimbal limits, and
better than the hand-designed laws by the covariance (a second method: the search used the
cycle response, the verdict is the full covariance with every term and the noise)."""

import json

import numpy as np
import pytest

import rotopt
from rotopt import laws
from rotopt.laws import library
from rotopt.objectives import for_report

DESIGNED = sorted(p.stem for p in library.DESIGNED_DIR.glob("*.json"))
BASE = rotopt.motion.Stationary(lat_deg=58.0)
PRIOR = rotopt.imu.grade("navigation")


@pytest.mark.parametrize("name", DESIGNED)
def test_designed_law_is_a_closed_flip_law_within_the_limits(name):
    law = laws.get(name)
    assert isinstance(law, laws.FlipSequence)
    onehot = np.eye(len(law.axes))[list(law.step_axes)]
    turns = np.asarray(law.step_angles_rad) @ onehot / (2 * np.pi)
    np.testing.assert_allclose(turns, 0.0, atol=1e-12)  # no gimbal winds up
    report = laws.GimbalLimits().check(law)
    assert report.met, str(report)
    design = json.loads((library.DESIGNED_DIR / f"{name}.json").read_text())["design"]
    assert design["command"] == f"python experiments/design_laws.py {name}"
    assert design["limits_met"] is True
    assert laws.describe(name).endswith(f"({design['command']})")
    assert laws.defaults(name) == {}
    with pytest.raises(ValueError, match="not a parameter"):
        laws.get(name, dwell_s=10.0)


def _final_and_rms(law, hours=24.0):
    """Final and RMS-over-the-day expected error, m; the law sampled on the 1 s grid (one
    compiled covariance for every law compared, rotopt.objectives.for_report)."""
    law = for_report(law, hours * 3600.0, 1.0)
    r = rotopt.covariance(law, PRIOR, BASE, duration_s=hours * 3600.0, dt_s=1.0, save_dt_s=600.0, terms=False)
    h = np.asarray(r.horizontal_rms_m)
    return float(h[-1]), float(np.sqrt(np.mean(h**2)))


@pytest.mark.slow
def test_dual_axis_design_beats_the_library_by_the_covariance():
    """24 h at 1 s, every term: the design's excess over the dual-axis floor, at the end and
    over the day, is below that of 2axis-5min (the best library law at 24 h) and of 2axis-16pos
    (the best over the day); 2axis-designed-universal's final excess is no worse than
    2axis-5min's (its navigation target)."""
    floor = rotopt.invariant_floor(PRIOR, BASE, gimbal_axes=("x", "z"), duration_s=86400.0, dt_s=1.0,
                                   save_dt_s=600.0).horizontal_rms_m  # fmt: skip
    floor_final, floor_rms = float(floor[-1]), float(np.sqrt(np.mean(np.asarray(floor) ** 2)))
    excess = {}
    for name in ("2axis-designed-nav", "2axis-5min", "2axis-16pos", "2axis-designed-universal"):
        final, rms = _final_and_rms(laws.get(name))
        excess[name] = (float(rotopt.excess_m(final, floor_final)), float(rotopt.excess_m(rms, floor_rms)))
    d, five, sixteen = excess["2axis-designed-nav"], excess["2axis-5min"], excess["2axis-16pos"]
    assert d[0] < 0.6 * five[0] and d[0] < sixteen[0], excess
    assert d[1] < sixteen[1] and d[1] < 0.6 * five[1], excess
    # the universal design's navigation target: no worse than 2axis-5min at the end of the day
    assert excess["2axis-designed-universal"][0] <= five[0], excess


def _time_to_all_good_h(law, hours=16.0):
    """Fixed site every 10 s (rotopt observe's reference), the 21 standard coefficients, 5 s
    steps (the same times as 1 s steps to the 300 s saving): the slowest first good time, h."""
    law = for_report(law, hours * 3600.0, 5.0)  # one compiled filter for every law compared
    model = rotopt.kalman.CalibrationModel(law, BASE, PRIOR, fields=rotopt.kalman.STANDARD,
                                           reference=rotopt.kalman.FixedSite(interval_s=10.0))  # fmt: skip
    r = rotopt.kalman.covariance_channel(model, duration_s=hours * 3600.0, dt_s=5.0, save_dt_s=300.0)
    ttg = rotopt.observability.time_to_good(r)[model.coefficient_index]
    return float(np.max(ttg)) / 3600.0 if np.all(np.isfinite(ttg)) else np.inf


@pytest.mark.slow
def test_calibration_designs_beat_2axis_calib_by_the_filter():
    """The filter's covariance channel (a second method to the search's smooth surrogate): all
    21 coefficients good with 2axis-designed-calib in at most half of 2axis-calib's time, but
    not faster than the angle-random-walk limit of a gyro bias (2.75 h,
    tests/test_observability.py); with 2axis-designed-universal no later than 2axis-calib."""
    reference = _time_to_all_good_h(laws.get("2axis-calib"))
    designed = _time_to_all_good_h(laws.get("2axis-designed-calib"))
    assert 2.75 < designed <= 0.5 * reference, (designed, reference)
    assert _time_to_all_good_h(laws.get("2axis-designed-universal")) <= reference


@pytest.mark.slow
def test_single_axis_design_takes_two_thirds_of_1axis_4pos_excess():
    """24 h at 1 s, every term, over the single-axis floor: 1axis-designed-nav's final excess is
    at most a third of 1axis-4pos's (issue #11's target), and its excess over the day is lower
    too. What is left is mostly the vertical gyro's scale-factor asymmetry on the 180 deg flips,
    whose cost falls as 1 / cycle (the dwells were settled against the bias residual, which
    grows toward the Schuler period)."""
    floor = rotopt.invariant_floor(PRIOR, BASE, gimbal_axes=("z",), duration_s=86400.0, dt_s=1.0,
                                   save_dt_s=600.0).horizontal_rms_m  # fmt: skip
    floor_final, floor_rms = float(floor[-1]), float(np.sqrt(np.mean(np.asarray(floor) ** 2)))
    excess = {}
    for name in ("1axis-designed-nav", "1axis-4pos"):
        final, rms = _final_and_rms(laws.get(name))
        excess[name] = (float(rotopt.excess_m(final, floor_final)), float(rotopt.excess_m(rms, floor_rms)))
    d, four = excess["1axis-designed-nav"], excess["1axis-4pos"]
    assert d[0] <= four[0] / 3.0 and d[1] < 0.5 * four[1], excess


@pytest.mark.slow
def test_ship_design_beats_the_fixed_base_design_on_the_ship():
    """24 h at 1 s, every term, on issue #11's ship over its own floor: 2axis-designed-ship's
    final excess is below 2axis-designed-nav's (the fixed-base design) and at most a third of
    2axis-8pos's (the best library law on this ship: issue #11's target); it was annealed from
    2axis-16pos on the ship criterion and on the mean over four sea states, and its start and
    stops picked on seven, not on this covariance's sea realization alone."""
    ship = rotopt.motion.Ship(lat_deg=58.0, speed_kn=12.0, turns=((21600.0, 60.0), (50400.0, -90.0)))
    floor = rotopt.invariant_floor(PRIOR, ship, gimbal_axes=("x", "z"), duration_s=86400.0, dt_s=1.0,
                                   save_dt_s=600.0).horizontal_rms_m  # fmt: skip
    excess = {}
    for name in ("2axis-designed-ship", "2axis-designed-nav", "2axis-8pos"):
        law = for_report(laws.get(name), 86400.0, 1.0)  # one compiled covariance for the three
        r = rotopt.covariance(law, PRIOR, ship, duration_s=86400.0, dt_s=1.0, save_dt_s=600.0, terms=False)
        excess[name] = float(rotopt.excess_m(float(r.horizontal_rms_m[-1]), float(floor[-1])))
    assert excess["2axis-designed-ship"] < excess["2axis-designed-nav"] < excess["2axis-8pos"], excess
    assert excess["2axis-designed-ship"] <= excess["2axis-8pos"] / 3.0, excess
