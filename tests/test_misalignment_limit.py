"""experiments/misalignment_limit.py: the skew part of the gyro axis angles (the gyro triad's
rotation ``u``) costs every bias-cancelling dual-axis law what an initial attitude error ``u``
costs with no rotation, measured by two engines against a third run."""

import importlib.util
import json
import pathlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _load():
    path = ROOT / "experiments" / "misalignment_limit.py"
    spec = importlib.util.spec_from_file_location("misalignment_limit", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


ml = _load()


def test_the_parts_split_the_six_angles_into_a_rotation_and_a_non_orthogonality():
    bases = ml.part_bases()
    both = np.concatenate([bases["skew"], bases["symmetric"]])
    np.testing.assert_allclose(both @ both.T, np.eye(6), atol=1e-12)  # orthonormal, all six angles
    for b in bases["symmetric"]:
        np.testing.assert_allclose(ml.triad_rotation(b), 0.0, atol=1e-15)
    u = np.stack([ml.triad_rotation(b) for b in bases["skew"]])
    np.testing.assert_allclose(u.T @ u, np.eye(3) / 2.0, atol=1e-12)  # each axis s / sqrt(2)


@pytest.fixture(scope="module")
def record():
    return ml.run(("none", "2axis-16pos", "2axis-designed-nav"), hours=2.0)


def test_the_parts_add_up_to_the_covariance_term(record):
    for row in record["laws"]:
        parts = np.hypot(row["skew"]["final_m"], row["symmetric"]["final_m"])
        np.testing.assert_allclose(parts, row["gyro_axis_final_m"], rtol=1e-8, err_msg=row["law"])


def test_the_triad_rotation_costs_a_rotating_law_an_initial_attitude_error(record):
    rows = {r["law"]: r for r in record["laws"]}
    eq = record["attitude_equivalent"]["rms_m"]
    for name in ("2axis-16pos", "2axis-designed-nav"):
        assert rows[name]["skew"]["rms_m"] == pytest.approx(eq, rel=0.05), name
    # without rotation there is no attitude error, only the drift u x omega_ie
    assert abs(rows["none"]["skew"]["rms_m"] - eq) > 0.2 * eq


def test_the_experiment_writes_its_record(tmp_path, capsys):
    ml.main(["--hours", "0.5", "--laws", "none,2axis-5min", "--out", str(tmp_path)])
    doc = json.loads((tmp_path / "misalignment_limit.json").read_text())
    assert [r["law"] for r in doc["laws"]] == ["none", "2axis-5min"]
    assert doc["target"]["excess_final_m"] > 0.0
    assert "| 2axis-5min |" in capsys.readouterr().out


def test_bad_arguments_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        ml.main(["--laws", "no-such-law"])
    assert e.value.code == 2
    assert "no-such-law" in capsys.readouterr().err


def test_a_horizon_off_the_saving_grid_exits_2(capsys):
    with pytest.raises(SystemExit) as e:
        ml.main(["--hours", "0.2"])
    assert e.value.code == 2
    assert "--hours" in capsys.readouterr().err
