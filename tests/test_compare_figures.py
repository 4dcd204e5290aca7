"""``rotopt compare``'s projected-error and heading figures and the heading-oscillation key."""

import json
import math

import numpy as np
import pytest

from rotopt import cli, report

PNG = b"\x89PNG\r\n\x1a\n"
FIGURES = ("projected_errors.png", "projected_integrals.png", "heading_error.png")


@pytest.mark.slow
def test_compare_writes_projected_and_heading_figures(tmp_path, capsys):
    argv = ["compare", "--hours", "0.5", "--dt-s", "2", "--laws", "2axis-16pos,1axis-reversal"]
    assert cli.main([*argv, "--out", str(tmp_path)]) == 0
    for name in FIGURES:
        data = (tmp_path / name).read_bytes()
        assert data[:8] == PNG and len(data) > 10_000, name
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["config"]["record_version"] == 2
    rows = {r["law"]: r for r in summary["laws"]}
    assert set(rows) == {"none", "2axis-16pos", "1axis-reversal"}
    for row in rows.values():
        osc = row["heading_oscillation_arcsec"]
        assert osc is not None and math.isfinite(osc) and osc >= 0.0, row["law"]
    record = json.loads((tmp_path / "laws" / "2axis-16pos.json").read_text())
    heading = np.asarray(record["sample_heading_error_rad"])
    assert heading.shape == (31,) and np.all(np.isfinite(heading)) and heading[0] == 0.0
    assert "heading osc." in (tmp_path / "summary.md").read_text()


def test_projected_sensor_errors_modulate_biases():
    """Over the 16-position cycle the body-axis bias projections of the dual-axis law average
    out (the classic design criterion) while those of ``none`` stay at the bias."""
    p = cli._projected_sensor_errors(58.0, dt_s=2.0)
    t = np.asarray(p["t_s"])
    assert set(p["laws"]) == set(cli.PROJECTED_LAWS)
    period = float(cli.laws.get("2axis-16pos").period_s)
    assert t[-1] == pytest.approx(period, abs=2.0)
    for name in cli.PROJECTED_LAWS:
        for key in ("gyro_dph", "accel_mps2"):
            assert np.asarray(p["laws"][name][key]).shape == (t.size, 3)
    mean_none = np.asarray(p["laws"]["none"]["accel_mps2"]).mean(axis=0)
    mean_flip = np.asarray(p["laws"]["2axis-16pos"]["accel_mps2"]).mean(axis=0)
    assert np.all(np.abs(mean_none) > 0.009)
    assert np.all(np.abs(mean_flip) < 0.2 * np.abs(mean_none))


def test_heading_oscillation_ignores_a_steady_drift():
    t = np.arange(0.0, 4 * 3600.0 + 1.0, 60.0)
    amp_rad = 5.0 / report._ARCSEC_PER_RAD
    psi = 1e-7 * t + amp_rad * np.sin(2.0 * np.pi * t / 720.0)
    osc = report.heading_oscillation_arcsec(t, psi)
    assert osc == pytest.approx(10.0, rel=0.1)  # the fit takes a little of the sine
    assert report.heading_oscillation_arcsec(t[:2], psi[:2]) is None
