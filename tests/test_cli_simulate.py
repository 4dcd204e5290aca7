"""``rotopt simulate`` on 6 min horizons: both engines, the three ways to give the IMU, the files
it writes, the engines' agreement through the command line, and one-line errors."""

import csv
import json
import math

import jax
import numpy as np
import pytest

import rotopt
from rotopt import cli, imu

HOURS = ["--hours", "0.1"]  # six saved minutes
LAW = ["--law", "1axis-4pos", "--law-param", "dwell_s=60"]  # two flips within the horizon
BIAS = {"gyro_bias_dph": (0.01, -0.008, 0.012), "accel_bias_ug": (20.0, -30.0, 10.0)}
BIAS_ARGS = [a for k, v in BIAS.items() for a in ("--imu", f"{k}={','.join(map(str, v))}")]
FINAL_KEYS = {"t_h", "horizontal_error_m", "horizontal_error_nmi", "position_error_enu_m",
              "velocity_error_enu_mps", "attitude_error_enu_arcsec"}  # fmt: skip


def _simulate(out, *argv) -> dict:
    assert cli.main(["simulate", *HOURS, *argv, "--out", str(out)]) == 0
    return json.loads((out / "result.json").read_text())


def _finite(record: dict) -> bool:
    final = record["final"]
    values = [final["horizontal_error_m"], record["max_horizontal"]["horizontal_error_m"]]
    for key in ("position_error_enu_m", "velocity_error_enu_mps", "attitude_error_enu_arcsec"):
        assert len(final[key]) == 3
        values += final[key]
    return all(math.isfinite(v) for v in values)


@pytest.fixture(scope="module")
def bias_runs(tmp_path_factory):
    """A bias-only IMU from ``--imu`` through both engines (nonlinear at 20 Hz)."""
    tmp = tmp_path_factory.mktemp("simulate")
    linear = _simulate(tmp / "linear", *LAW, *BIAS_ARGS, "--csv", "--npz")
    nonlinear = _simulate(tmp / "nonlinear", *LAW, *BIAS_ARGS, "--engine", "nonlinear",
                          "--imu-rate-hz", "20", "--csv")  # fmt: skip
    return tmp, linear, nonlinear


def test_files_exist_and_parse(bias_runs):
    tmp, linear, _ = bias_runs
    out = tmp / "linear"
    assert sorted(p.name for p in out.iterdir()) == ["errors.csv", "errors.npz", "errors.png", "result.json"]
    assert (out / "errors.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(linear) == {"config", "final", "max_horizontal", "wall_s"}
    assert set(linear["final"]) == FINAL_KEYS and _finite(linear)
    final = linear["final"]
    assert final["t_h"] == pytest.approx(0.1)
    assert final["horizontal_error_nmi"] == pytest.approx(final["horizontal_error_m"] / 1852.0)
    assert linear["max_horizontal"]["horizontal_error_m"] >= final["horizontal_error_m"]
    config = linear["config"]
    assert config["law_params"] == {"dwell_s": 60.0, "flip_rate_dps": 10.0, "ramp_s": 2.0}
    assert config["imu"] == {"source": "--imu", "datasheet": {k: list(v) for k, v in BIAS.items()}}
    assert (config["engine"], config["dt_s"], config["vertical"]) == ("linear", 1.0, "held")
    expected = imu.ImuErrors.from_datasheet(**BIAS)
    np.testing.assert_allclose(config["imu_si"]["gyro_bias_rps"], expected.gyro_bias_rps, rtol=1e-15)
    np.testing.assert_allclose(config["imu_si"]["accel_bias_mps2"], expected.accel_bias_mps2, rtol=1e-15)

    with open(out / "errors.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == cli.simulate.CSV_COLUMNS and len(rows) == 1 + 7
    last = dict(zip(rows[0], map(float, rows[-1])))
    assert last["t_s"] == 360.0
    assert last["horizontal_error_m"] == pytest.approx(final["horizontal_error_m"], rel=1e-9)
    assert last["attitude_error_u_arcsec"] == pytest.approx(final["attitude_error_enu_arcsec"][2], rel=1e-9)
    assert last["position_error_u_m"] == 0.0  # height held
    with np.load(out / "errors.npz") as npz:
        assert npz["t_s"].shape == (7,) and npz["attitude_error_arcsec"].shape == (7, 3)
        assert np.all(np.isfinite(npz["position_error_m"]))


def test_linear_and_nonlinear_engines_agree(bias_runs):
    """Over 6 min the 20-30 ug accelerometer biases drive about 2 m of Schuler error; the
    nonlinear mechanization at 20 Hz and the linear propagator at 1 s steps agree within 3%
    (measured: 0.02%)."""
    tmp, linear, nonlinear = bias_runs
    files = sorted(p.name for p in (tmp / "nonlinear").iterdir())
    assert files == ["errors.csv", "errors.png", "result.json"]
    assert nonlinear["config"]["imu_rate_hz"] == 20.0 and "dt_s" not in nonlinear["config"]
    assert _finite(nonlinear)
    lin, nl = linear["final"], nonlinear["final"]
    assert lin["horizontal_error_m"] > 1.0
    assert nl["horizontal_error_m"] == pytest.approx(lin["horizontal_error_m"], rel=0.03)
    np.testing.assert_allclose(nl["position_error_enu_m"][:2], lin["position_error_enu_m"][:2],
                               rtol=0.03, atol=0.01)  # fmt: skip


def test_toml_file_gives_the_same_run_as_imu_options(bias_runs, tmp_path, capsys):
    _, linear, _ = bias_runs
    path = tmp_path / "imu.toml"
    path.write_text("# bias-only IMU\n[imu]\ngyro_bias_dph = [0.01, -0.008, 0.012]\n"
                    "accel_bias_ug = [20, -30, 10]\n")  # fmt: skip
    record = _simulate(tmp_path / "out", *LAW, "--imu-file", str(path))
    assert record["config"]["imu"]["source"] == "--imu-file"
    assert record["final"] == linear["final"]
    err = capsys.readouterr().err
    assert "rotopt: compiling:" in err and "rotopt: running linear engine over 0.1 h:" in err


def test_grade_draw_on_a_ship_with_a_free_vertical_channel(tmp_path):
    ship = ["--motion", "ship", "--speed-kn", "12", "--course-deg", "45"]
    record = _simulate(tmp_path, "--grade", "tactical", "--seed", "3", *ship, "--vertical", "free",
                       "--dt-s", "2")  # fmt: skip
    assert _finite(record) and record["final"]["horizontal_error_m"] > 0.0
    config = record["config"]
    assert config["imu"] == {"source": "--grade", "grade": "tactical"} and config["noise"] is True
    assert config["motion"]["kind"] == "ship" and config["motion"]["speed_kn"] == 12.0
    drawn = imu.grade("tactical").sample(jax.random.split(jax.random.key(3))[0])
    np.testing.assert_allclose(config["imu_si"]["gyro_scale"], drawn.gyro_scale, rtol=1e-15)
    assert record["final"]["position_error_enu_m"][2] != 0.0  # the free vertical channel moves
    assert config["rotopt_version"] == rotopt.__version__


TOML_BAD = {
    "syntax": ("gyro_bias_dph = [0.01,\n", "not valid TOML"),
    "unknown key": ("gyro_bias = 0.01\n", "gyro_bias"),
    "string": ('gyro_bias_dph = "0.01"\n', "gyro_bias_dph"),
    "boolean": ("gyro_bias_dph = true\n", "gyro_bias_dph"),
    "shape": ("accel_bias_ug = [1, 2]\n", "accel_bias_ug"),
    "table": ("[sensor]\ngyro_bias_dph = 0.01\n", "sensor"),
}


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--law", "spin-doctor"], "spin-doctor"),
        (["--law", "1axis-4pos", "--law-param", "dwell=60"], "dwell"),
        (["--law", "1axis-4pos", "--law-param", "dwell_s=abc"], "--law-param"),
        (["--law", "1axis-4pos", "--law-param", "dwell_s=1,2"], "dwell_s"),
        (["--law", "1axis-4pos", "--law-param", "dwell_s=-5"], "dwell_s"),
        (["--law", "1axis-4pos", "--law-param", "dwell_s"], "key=value"),
        (["--law-param", "dwell_s=60", "--law-param", "dwell_s=90"], "twice"),
        (["--imu", "gyro_bias=0.01"], "gyro_bias"),
        (["--imu", "gyro_bias_dph=0.01,x"], "--imu"),
        (["--imu", "accel_bias_ug=1,2"], "accel_bias_ug"),
        (["--imu", "accel_bias_ug=nan"], "finite"),
        (["--imu", "gyro_bias_tau_s=0"], "gyro_bias_tau_s"),
        (["--imu", "gyro_bias_dph=1", "--grade", "mems"], "not allowed"),
        (["--grade", "consumer"], "consumer"),
        (["--imu-file", "missing.toml"], "missing.toml"),
        (["--hours", "0"], "--hours"),
        (["--hours", "-1"], "--hours"),
        (["--hours", "0.001"], "--save-dt-s"),
        (["--save-dt-s", "0"], "--save-dt-s"),
        (["--dt-s", "7"], "--dt-s"),
        (["--dt-s", "0"], "--dt-s"),
        (["--engine", "nonlinear", "--imu-rate-hz", "0"], "--imu-rate-hz"),
        (["--motion", "ship", "--course-deg", "inf"], "--course-deg"),
        (["--engine", "nonlinear", "--dt-s", "1"], "--dt-s"),
        (["--imu-rate-hz", "50"], "--imu-rate-hz"),
        (["--engine", "nonlinear", "--imu-rate-hz", "0.5"], "--imu-rate-hz"),
        (["--engine", "nonlinear", "--imu-rate-hz", "7.77"], "--imu-rate-hz"),
        (["--speed-kn", "10"], "--speed-kn"),
        (["--motion", "ship", "--speed-kn", "-1"], "--speed-kn"),
        (["--lat-deg", "95"], "--lat-deg"),
        (["--motion", "submarine"], "submarine"),
        (["--vertical", "sideways"], "sideways"),
        *[(["--imu-file", f"@{name}"], fragment) for name, (_, fragment) in TOML_BAD.items()],
    ],
)
def test_bad_input_exits_2_with_one_line(argv, fragment, tmp_path, expect_cli_error):
    argv = list(argv)
    if argv[-1].startswith("@"):  # a TOML case: write the file
        path = tmp_path / "imu.toml"
        path.write_text(TOML_BAD[argv[-1][1:]][0])
        argv[-1] = str(path)
    expect_cli_error(["simulate", *HOURS, *argv, "--out", str(tmp_path / "out")], fragment)
    assert not (tmp_path / "out").exists()
