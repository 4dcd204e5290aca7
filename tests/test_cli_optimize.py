"""``rotopt optimize``: one-line errors for bad configurations, and (slow) a short run that is
interrupted and resumed to the same law as an uninterrupted one."""

import json

import pytest

from rotopt import cli, laws
from rotopt.cli import optimize as cli_optimize


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("[nope]\nx = 1\n", "unknown section [nope]"),
        ("[search]\nstepz = 3\n", "unknown key 'stepz'"),
        ("[search]\nsteps = 'many'\n", "steps must be a whole number"),
        ("[search]\nsteps = 0\n", "[search] steps must be >= 1"),
        ("[nav]\ncriterion = 'magic'\n", "criterion must be"),
        ("[nav]\nhours = -1.0\n", "[nav] hours must be in (0, 48]"),
        ("[law]\nstart = '1axis-continuous'\n", "must be a flip law"),
        ("[law]\nstart = 'no-such-law'\n", "no-such-law"),
        ("[search\n", "not TOML"),
        ("[anneal]\niterations = -1\n", "[anneal] iterations must be >= 0"),
        ("[anneal]\ndwell_choices_s = [5.0]\n", "[anneal] dwell_choices_s must be"),
    ],
)
def test_bad_config_is_one_line_exit_2(tmp_path, expect_cli_error, text, fragment):
    path = tmp_path / "design.toml"
    path.write_text(text)
    expect_cli_error(["optimize", "--objective", "nav", "--config", str(path), "--out", str(tmp_path / "o")],
                     fragment)  # fmt: skip
    assert not (tmp_path / "o").exists()  # refused before anything is written


def test_missing_config_and_bad_objective(tmp_path, expect_cli_error):
    expect_cli_error(
        ["optimize", "--objective", "nav", "--config", str(tmp_path / "none.toml")], "cannot read"
    )
    expect_cli_error(["optimize", "--objective", "fast"], "invalid choice")


CONFIG = """
[law]
start = "1axis-4pos"
[nav]
criterion = "cycle"
hours = 1.0
dt_s = 10.0
[anneal]
iterations = 4
population = 4
dwell_choices_s = [30.0, 60.0, 120.0]
[search]
steps = 4
starts = 2
checkpoint_every = 1
[report]
compare = []
command_dt_s = 1.0
"""


@pytest.mark.slow
def test_interrupted_run_resumes_to_the_same_law(tmp_path, monkeypatch):
    config = tmp_path / "design.toml"
    config.write_text(CONFIG)

    def argv(out):
        return ["optimize", "--objective", "nav", "--config", str(config), "--out", str(out)]

    assert cli.main(argv(tmp_path / "straight")) == 0

    def interrupt(k):
        if k == 2:
            raise KeyboardInterrupt

    for hook in ("_after_iteration", "_after_step"):  # stopped in the anneal, then in the descent
        monkeypatch.setattr(cli_optimize, hook, interrupt)
        with pytest.raises(KeyboardInterrupt):
            cli.main(argv(tmp_path / "resumed"))
        assert not (tmp_path / "resumed" / "law.json").exists()
        monkeypatch.undo()
    state = json.loads((tmp_path / "resumed" / "anneal.json").read_text())["state"]
    assert state["iteration"] == 4  # the anneal finished on the second run; the descent was stopped
    assert cli.main(argv(tmp_path / "resumed")) == 0
    a = json.loads((tmp_path / "straight" / "law.json").read_text())
    b = json.loads((tmp_path / "resumed" / "law.json").read_text())
    assert a["law"] == b["law"]
    assert laws.load(tmp_path / "resumed" / "law.json").to_flips() is not None
    design = b["design"]
    assert design["limits"]["met"] and design["search"]["steps"] == 4
    assert len(design["anneal"]["history"]) == 4 and design["anneal"]["best_loss"] > 0.0
    assert a["design"]["anneal"] == design["anneal"]
    assert set(design["values"]["nav"]) >= {"rms_m", "final_m", "floor_rms_m", "excess_rms_m"}
    for name in ("loss_history.png", "gimbal_angles.png", "position_error.png", "gimbal_commands.csv"):
        assert (tmp_path / "resumed" / name).stat().st_size > 0
    head = (tmp_path / "resumed" / "gimbal_commands.csv").read_text().splitlines()[0]
    assert head == "t_s,angle_0_z_deg,rate_0_z_dps"


@pytest.mark.slow
def test_both_objectives_draw_the_pareto_front(tmp_path):
    config = tmp_path / "design.toml"
    config.write_text(CONFIG.replace("steps = 4", "steps = 2") + "[calib]\nhours = 1.0\ndt_s = 10.0\n")
    out = tmp_path / "both"
    assert cli.main(["optimize", "--objective", "both", "--config", str(config), "--out", str(out)]) == 0
    design = json.loads((out / "law.json").read_text())["design"]
    assert set(design["values"]) >= {"nav", "calib"}
    for name in cli_optimize.CALIB_BASELINES:  # every compared law has both coordinates of the front
        assert set(design["compared"][name]) == {"nav", "calib"}
        assert design["compared"][name]["nav"]["excess_final_m"] >= 0.0
    for name in ("pareto_front.png", "sigma_k.png", "position_error.png"):
        assert (out / name).stat().st_size > 0


def test_each_objective_has_its_start_and_the_file_overrides_it(tmp_path):
    import argparse

    def start(objective, config=None):
        args = argparse.Namespace(objective=objective, config=config, steps=None, starts=None, seed=None,
                                  hours=None)  # fmt: skip
        return cli_optimize.load_config(args)["law"]["start"]

    assert [start(o) for o in ("nav", "calib", "both")] == ["2axis-16pos", "2axis-16pos", "2axis-calib"]
    path = tmp_path / "design.toml"
    path.write_text("[law]\nstart = '2axis-8pos'\n")
    assert start("both", path) == "2axis-8pos"
