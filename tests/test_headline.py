"""experiments/headline.py: no rotation vs the dual-axis 5-minute scheme, same RLG IMU."""

import importlib.util
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_headline_rotation_beats_no_rotation(capsys):
    spec = importlib.util.spec_from_file_location("headline", ROOT / "experiments" / "headline.py")
    headline = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(headline)
    res = headline.main(["--hours", "2", "--dt-s", "2"])
    none, rot = res["laws"]["none"], res["laws"]["2axis-5min"]
    for row in (none, rot):
        for key in ("rms_m", "bias_m", "rms_nmi_per_h", "bias_nmi_per_h"):
            assert math.isfinite(row[key]) and row[key] > 0.0, key
        assert row["bias_nmi_per_h"] == pytest.approx(row["bias_m"] / 1852.0 / 2.0)
    # Rotation modulates the constant sensor errors: both the deterministic biases and the
    # prior's expected error drift less than without rotation.
    assert rot["bias_m"] < none["bias_m"] and rot["rms_m"] < none["rms_m"]
    assert res["ratio_bias"] == pytest.approx(none["bias_m"] / rot["bias_m"])
    assert res["ratio_rms"] > 1.0 and res["ratio_bias"] > 1.0
    out = capsys.readouterr().out
    assert "| none |" in out and "| 2axis-5min |" in out and "nmi/h" in out
    assert "gyro_bias_dph=0.003" in out and "Titterton" in out
