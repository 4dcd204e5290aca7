"""experiments/ship_delay.py: on the ship the gyro delay term is a cost of turning (the law
``none`` pays little of it, slower flips pay more), and on the fixed base it is small."""

import importlib.util
import json
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _load():
    spec = importlib.util.spec_from_file_location("ship_delay", ROOT / "experiments" / "ship_delay.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


sd = _load()


@pytest.mark.slow
def test_the_delay_term_on_the_ship_grows_with_the_time_spent_turning():
    record = sd.run("2axis-designed-ship", (10.0, 2.0), (), hours=2.0)
    fast, slow = record["rows"]
    assert (fast["value"], slow["value"]) == (10.0, 2.0)
    assert fast["ship"]["gyro_delay_s_final_m"] > 1.5 * record["none"]["ship"]["gyro_delay_s_final_m"]
    assert slow["ship"]["gyro_delay_s_final_m"] > 1.1 * fast["ship"]["gyro_delay_s_final_m"]
    for row in (fast, slow):
        assert row["fixed"]["gyro_delay_s_final_m"] < 0.1 * row["ship"]["gyro_delay_s_final_m"]


def test_the_experiment_writes_its_record(tmp_path, capsys):
    sd.main(["--law", "2axis-8pos", "--hours", "0.5", "--rates-dps", "10", "--dwell-scales", "2",
             "--out", str(tmp_path)])  # fmt: skip
    record = json.loads((tmp_path / "ship_delay.json").read_text())
    assert [(r["vary"], r["value"]) for r in record["rows"]] == [("rate", 10.0), ("dwell_scale", 2.0)]
    assert "| dwells x2 |" in capsys.readouterr().out


def test_bad_arguments_exit_2(capsys):
    cases = ((["--rates-dps", "fast"], "--rates-dps"), (["--law", "nope"], "nope"),
             (["--dwell-scales", "-1"], "--dwell-scales"), (["--hours", "0.2"], "--hours"))  # fmt: skip
    for argv, fragment in cases:
        with pytest.raises(SystemExit) as e:
            sd.main(argv)
        assert e.value.code == 2
        assert fragment in capsys.readouterr().err
