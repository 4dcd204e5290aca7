"""``rotopt observe`` on 1 h horizons: the files it writes, what they say for laws whose
observability is known (SPEC §8), the three references, and one-line errors."""

import json

import pytest

from rotopt import cli

SHORT = ["--hours", "1", "--states", "gyro_bias_rps,gyro_scale,gyro_axis_rad"]


def _observe(out, *argv) -> dict:
    assert cli.main(["observe", *SHORT, *argv, "--out", str(out)]) == 0
    return json.loads((out / "time_to_good.json").read_text())


def test_no_rotation_leaves_gyro_scale_factors_and_axis_angles_unobservable(tmp_path, capsys):
    record = _observe(tmp_path, "--law", "none")
    for name in ("time_to_good.json", "time_to_good.md", "sigma.png", "som.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    states = {r["state"]: r for r in record["states"]}
    for label, row in states.items():
        if label.startswith(("gyro_scale", "gyro_axis_rad")):
            assert row["final_sigma_ratio"] > 0.99 and row["time_to_good_h"] is None, label
    assert states["gyro_bias_rps[x]"]["prior_unit"] == "deg/h"
    assert states["gyro_bias_rps[x]"]["prior_std"] == pytest.approx(0.003, rel=1e-12)
    assert states["gyro_axis_rad[Gxz]"]["prior_std"] == pytest.approx(3.0, rel=1e-12)
    som = record["som"]
    assert som["rank"] < som["n_states"] and "gyro_scale[x]" in som["unobservable"]
    assert record["config"]["reference"]["kind"] == "fixed" and record["config"]["vertical"] == "free"
    printed = capsys.readouterr().out
    assert f"SOM rank {som['rank']}/{som['n_states']}" in printed
    md = (tmp_path / "time_to_good.md").read_text()
    assert all(f"| {label} |" in md for label in states)


def test_calibration_law_beats_no_rotation_and_its_som_is_full_rank(tmp_path):
    calib = _observe(tmp_path / "calib", "--law", "2axis-calib")
    none = _observe(tmp_path / "none", "--law", "none")
    assert calib["som"]["rank"] == calib["som"]["n_states"]
    assert calib["good_coefficients"] > none["good_coefficients"]
    assert calib["min_eigenvalue"] > -1e-9


def test_tandem_and_gnss_references(tmp_path):
    tandem = _observe(tmp_path / "t", "--law", "2axis-continuous", "--reference", "tandem",
                      "--second-law", "2axis-calib", "--hours", "0.5")  # fmt: skip
    assert tandem["config"]["vertical"] == "held" and tandem["som"]["rank"] is None
    labels = [r["state"] for r in tandem["states"]]
    assert labels[0] == "1:phi_E" and "2:gyro_scale[z]" in labels
    gnss = _observe(tmp_path / "g", "--law", "2axis-5min", "--reference", "gnss", "--motion", "ship",
                    "--vertical", "held", "--hours", "0.5")  # fmt: skip
    assert gnss["config"]["reference"]["position_std_m"] == 2.0
    assert gnss["config"]["motion"]["kind"] == "ship" and gnss["som"]["rank"] is None


def test_som_covers_only_the_dwells_within_the_horizon(tmp_path, capsys):
    """A calibration law that never leaves its first position in 1 h: the SOM is that of one
    position (as for no rotation), not the full rank of its 24-position cycle, and says so."""
    still = _observe(tmp_path / "still", "--law", "2axis-calib", "--law-param", "dwell_s=1e5")
    none = _observe(tmp_path / "none", "--law", "none")
    assert still["som"]["dwell_times_s"] == [1800.0] and still["som"]["dwells_per_cycle"] == 24
    assert still["som"]["rank"] == none["som"]["rank"] < still["som"]["n_states"]
    captured = capsys.readouterr()
    assert "over the 1 of 24 dwell positions within 1 h" in captured.out
    assert "rotopt: warning: law '2axis-calib' completes its first turn only after" in captured.err


def test_continuous_law_gets_a_note_instead_of_a_som(tmp_path):
    record = _observe(tmp_path, "--law", "1axis-continuous", "--hours", "0.5")
    assert record["som"]["rank"] is None and "dwell" in record["som"]["note"]
    assert not (tmp_path / "som.png").exists()


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--states", "gyro_bias"], "--states"),
        (["--law", "bogus"], "law"),
        (["--reference", "fixed", "--motion", "ship"], "--reference"),
        (["--second-law", "2axis-16pos"], "--second-law"),
        (["--interval-s", "7", "--dt-s", "2"], "--dt-s"),
        (["--interval-s", "7"], "--interval-s"),
        (["--hours", "0"], "--hours"),
        (["--hours", "0.01"], "--hours"),
        (["--rtol", "2"], "--rtol"),
        (["--position-std-m", "-1"], "--position-std-m"),
        (["--grade", "tactical", "--imu-file", "x.toml"], "--imu-file"),
        (["--reference", "tandem", "--vertical", "free"], "vertical"),
        (["--reference", "tandem", "--second-law", "nope"], "law"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, fragment, expect_cli_error, tmp_path):
    expect_cli_error(["observe", *argv, "--out", str(tmp_path)], fragment)
