"""experiments/ship_criterion.py: the ship criterion against the ship's covariance over random
sea phases (a short horizon: the script's record and table, and that the criterion on the ship
lands within the spread of the covariance's phases where the fixed-base response does not)."""

import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _load():
    path = ROOT / "experiments" / "ship_criterion.py"
    spec = importlib.util.spec_from_file_location("ship_criterion", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


sc = _load()


@pytest.mark.slow
def test_the_ship_criterion_meets_the_ships_covariance_where_the_fixed_base_one_falls_short(tmp_path, capsys):
    """2axis-16pos, 3 h (the first turn is at 6 h, so one leg), four random phases: the criterion
    on the ship within 15 % of the covariance's RMS over the phases (measured 8 % low), the
    fixed-base one more than 15 % below it (measured 23 %)."""
    record = sc.main(["--laws", "2axis-16pos", "--hours", "3", "--phases", "4", "--out", str(tmp_path)])
    row = record["laws"]["2axis-16pos"]
    assert row["ship"] == pytest.approx(row["random_phases_rms_m"], rel=0.15), row
    assert row["rest"] < 0.85 * row["random_phases_rms_m"], row
    assert (tmp_path / "ship_criterion.json").exists()
    assert "| 2axis-16pos |" in capsys.readouterr().out


@pytest.mark.parametrize("argv, fragment", [(["--laws", "nope"], "--laws"), (["--hours", "0"], "--hours"),
                                            (["--phases", "0"], "--phases")])  # fmt: skip
def test_bad_arguments_exit_2_with_one_line(argv, fragment, capsys):
    with pytest.raises(SystemExit) as e:
        sc.main(argv)
    assert e.value.code == 2
    assert fragment in capsys.readouterr().err
