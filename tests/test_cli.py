"""The command line (``rotopt compare``) and the law-table experiment, on short horizons."""

import json
import math

import equinox as eqx
import jax
import numpy as np
import pytest

from rotopt import cli, files, imu, laws, motion

import experiment_scripts

ROW_KEYS = {
    "heading_oscillation_arcsec",
    "floor_m",
    "excess_over_floor_m",
    "law",
    "description",
    "final_rms_m",
    "final_rms_nmi",
    "rms_nmi_per_h",
    "improvement_over_none",
    "sample_final_error_m",
    "top_terms",
}


@pytest.mark.slow
def test_compare_writes_summary_and_figures(compare_run, capsys):
    out, _ = compare_run
    for name in ("summary.json", "summary.md", "position_error.png", "term_budget.png"):
        assert (out / name).stat().st_size > 0, name
    assert not list(out.rglob("*.tmp")), "atomic writes left temporary files"
    assert (out / "position_error.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    summary = json.loads((out / "summary.json").read_text())
    prior = summary["config"]["prior"]
    assert prior["source"] == "--imu-file" and prior["name"] == "asymmetry"
    assert prior["datasheet_1sigma"] == {"gyro_asymmetry_ppm": 100}
    assert summary["config"]["motion"]["kind"] == "stationary"
    assert summary["config"]["laws"] == ["none", "1axis-reversal"]
    rows = {r["law"]: r for r in summary["laws"]}
    assert set(rows) == {"none", "1axis-reversal"}
    for row in rows.values():
        assert set(row) == ROW_KEYS
        for key in ("final_rms_m", "final_rms_nmi", "rms_nmi_per_h", "improvement_over_none",
                    "sample_final_error_m"):  # fmt: skip
            assert math.isfinite(row[key]) and row[key] > 0.0, (row["law"], key)
        assert row["final_rms_nmi"] == pytest.approx(row["final_rms_m"] / 1852.0)
        assert row["rms_nmi_per_h"] == pytest.approx(row["final_rms_nmi"] / 0.5)
        assert len(row["top_terms"]) == 3
        top = [t["rms_m"] for t in row["top_terms"]]
        assert top == sorted(top, reverse=True) and top[0] <= row["final_rms_m"] * (1 + 1e-9)
    assert rows["none"]["improvement_over_none"] == pytest.approx(1.0)
    ratio = rows["none"]["final_rms_m"] / rows["1axis-reversal"]["final_rms_m"]
    assert rows["1axis-reversal"]["improvement_over_none"] == pytest.approx(ratio)
    # Only the asymmetry is in the prior, so it tops every law's budget.
    assert all(row["top_terms"][0]["term"] == "gyro_asymmetry" for row in rows.values())
    # Asymmetry times |rate| is a cost the law controls, with no law-invariant part: the floor of
    # the single-axis set is zero and the whole RMS is above it; `none` has no gimbal set.
    assert rows["none"]["floor_m"] is None and rows["none"]["excess_over_floor_m"] is None
    reversal = rows["1axis-reversal"]
    assert reversal["floor_m"] == 0.0
    assert reversal["excess_over_floor_m"] == pytest.approx(reversal["final_rms_m"])

    md = (out / "summary.md").read_text()
    assert "| 1axis-reversal |" in md and "| none |" in md
    assert md.startswith("# rotopt compare: prior 'asymmetry' (asymmetry.toml), fixed base at 58° lat, 0.5 h")


@pytest.mark.slow
def test_compare_resumes_from_cache(compare_run, monkeypatch, capsys):
    out, argv = compare_run
    capsys.readouterr()
    calls = []
    monkeypatch.setattr(cli.compare, "evaluate", lambda *a: calls.append(a) or pytest.fail("recomputed"))
    assert cli.main(argv) == 0
    assert calls == []
    printed = capsys.readouterr().out
    assert printed == (out / "summary.md").read_text().split("\n\n", 1)[1]


def test_compare_recomputes_when_fresh_or_settings_change(tmp_path, monkeypatch, capsys):
    """The cache key holds the settings: another seed or ``--fresh`` recomputes."""
    calls = []

    monkeypatch.setattr(cli.compare, "evaluate", _fake_evaluate(calls))
    args = ["compare", "--hours", "0.1", "--laws", "none", "--out", str(tmp_path)]
    assert cli.main(args) == 0
    assert cli.main(args) == 0
    assert [c[:2] for c in calls] == [("none", 0)]
    assert cli.main([*args, "--seed", "3"]) == 0
    assert cli.main([*args, "--seed", "3", "--fresh"]) == 0
    assert [c[:2] for c in calls] == [("none", 0), ("none", 3), ("none", 3)]
    # A truncated cache file (an interrupted write elsewhere) is recomputed, not an error.
    (tmp_path / "laws" / "none.json").write_text("{")
    assert cli.main([*args, "--seed", "3"]) == 0
    assert len(calls) == 4
    row = json.loads((tmp_path / "summary.json").read_text())["laws"][0]
    assert [t["term"] for t in row["top_terms"]] == ["gyro_bias_rps", "accel_bias_mps2", "white_noise"]
    assert "white noise" in (tmp_path / "summary.md").read_text()  # the human label of the term


def test_compare_recomputes_a_library_law_whose_definition_changed(tmp_path, monkeypatch):
    """The cache key holds the law's fingerprint: a designed law whose file changed (a new
    release of the library) is recomputed, not read back under its unchanged name."""
    calls = []
    monkeypatch.setattr(cli.compare, "evaluate", _fake_evaluate(calls))
    args = ["compare", "--hours", "0.1", "--laws", "2axis-designed-ship", "--out", str(tmp_path)]
    ship = lambda: [c[0] for c in calls].count("2axis-designed-ship")  # noqa: E731 (none runs too)
    assert cli.main(args) == 0
    assert cli.main(args) == 0
    assert ship() == 1
    law = laws.get("2axis-designed-ship")
    changed = eqx.tree_at(lambda m: m.dwell_s, law, law.dwell_s + 1.0)
    assert laws.fingerprint(changed) != laws.fingerprint(law)
    laws.save(changed, tmp_path / "changed.json")  # the fingerprint survives the law file
    assert laws.fingerprint(laws.load(tmp_path / "changed.json")) == laws.fingerprint(changed)
    builder, defaults, text = laws.library._LIBRARY["2axis-designed-ship"]
    monkeypatch.setitem(laws.library._LIBRARY, "2axis-designed-ship", (lambda: changed, defaults, text))
    assert cli.main(args) == 0
    assert ship() == 2 and len(calls) == 3  # none's record is still good


def _fake_evaluate(calls):
    """A stand-in for ``rotopt.cli.compare.evaluate``: records its arguments, returns a tiny record."""

    def fake(name, prior, base, duration_s, dt_s, seed):
        calls.append((name, seed, prior, base))
        n = round(duration_s / 60.0) + 1
        return {
            "law": name,
            "description": "fake",
            "t_s": [60.0 * i for i in range(n)],
            "horizontal_rms_m": [1.0 + i for i in range(n)],
            "horizontal_band_q": [0.05, 0.95],
            "horizontal_band_m": [[0.5 + i, 2.0 + i] for i in range(n)],
            "sample_horizontal_error_m": [2.0 + i for i in range(n)],
            "term_final_rms_m": {"gyro_bias_rps": 3.0, "white_noise": 1.0, "accel_bias_mps2": 2.0},
        }

    return fake


def test_compare_motion_and_prior_options(tmp_path, monkeypatch):
    """``--motion ship`` and ``--imu-file`` reach the evaluation, the cache key and the titles."""
    calls = []
    monkeypatch.setattr(cli.compare, "evaluate", _fake_evaluate(calls))
    for figure in ("position_error", "term_budget", "projected_errors", "heading_error"):
        monkeypatch.setattr(cli.compare.plots, figure, lambda *args, **kwargs: None)  # drawn in other tests
    monkeypatch.setattr(cli.compare, "projected_sensor_errors", lambda lat_deg: None)
    args = ["compare", "--hours", "0.1", "--laws", "none", "--out", str(tmp_path)]
    ship = ["--motion", "ship", "--speed-kn", "12", "--course-deg", "45", "--lat-deg", "40"]
    assert cli.main([*args, *ship]) == 0
    base = calls[-1][3]
    assert isinstance(base, motion.Ship)
    assert float(base.speed_mps) == pytest.approx(12.0 * 1852.0 / 3600.0)
    assert float(base.course_rad) == pytest.approx(math.radians(45.0))
    assert float(base.lat_rad) == pytest.approx(math.radians(40.0))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["config"]["motion"]["kind"] == "ship" and summary["config"]["motion"]["speed_kn"] == 12.0
    assert "ship 12 kn, course 45°" in (tmp_path / "summary.md").read_text().splitlines()[0]
    assert cli.main([*args, *ship]) == 0 and len(calls) == 1  # cached
    assert cli.main([*args, *ship[:-2]]) == 0 and len(calls) == 2  # another latitude
    assert cli.main(args) == 0 and len(calls) == 3  # a fixed base is another key
    assert isinstance(calls[-1][3], motion.Stationary)
    assert "fixed base at 58° lat" in (tmp_path / "summary.md").read_text().splitlines()[0]

    # A TOML of the tactical grade's 1-sigma values is the tactical prior, named after the file.
    toml = tmp_path / "tactical-copy.toml"
    toml.write_text("[imu]\n" + "".join(f"{k} = {v!r}\n" for k, v in imu.GRADES["tactical"].items()))
    assert cli.main([*args, "--imu-file", str(toml)]) == 0 and len(calls) == 4
    prior = calls[-1][2]
    assert isinstance(prior, imu.ImuPrior) and prior.name == "tactical-copy"
    for got, want in zip(jax.tree.leaves(prior.std), jax.tree.leaves(imu.grade("tactical").std)):
        np.testing.assert_allclose(got, want, rtol=1e-15, atol=0.0)
    config = json.loads((tmp_path / "summary.json").read_text())["config"]
    assert config["prior"]["name"] == "tactical-copy" and config["prior"]["source"] == "--imu-file"
    assert "tactical-copy" in (tmp_path / "summary.md").read_text().splitlines()[0]
    assert cli.main([*args, "--imu-file", str(toml)]) == 0 and len(calls) == 4  # cached
    toml.write_text("gyro_bias_dph = 0.5\n")  # the values are in the key, not only the file name
    assert cli.main([*args, "--imu-file", str(toml)]) == 0 and len(calls) == 5
    assert cli.main([*args, "--grade", "tactical"]) == 0 and len(calls) == 6


@pytest.mark.parametrize(
    "toml, fragment",
    [
        ("gyro_bias_dph = -0.01\n", "non-negative"),
        ("gyro_bias_dph = [0.01, 0.02]\n", "gyro_bias_dph"),
        ("spin_dph = 1\n", "spin_dph"),
        ("gyro_bias_dph = \n", "not valid TOML"),
    ],
)
def test_compare_bad_imu_file_exits_2(toml, fragment, tmp_path, expect_cli_error):
    path = tmp_path / "prior.toml"
    path.write_text(toml)
    expect_cli_error(["compare", "--imu-file", str(path), "--out", str(tmp_path)], fragment)
    assert not (tmp_path / "summary.json").exists()


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["compare", "--laws", "none,spin-doctor"], "spin-doctor"),
        (["compare", "--laws", "none,,1axis-4pos"], "--laws"),
        (["compare", "--grade", "consumer"], "consumer"),
        (["compare", "--hours", "0"], "--hours"),
        (["compare", "--hours", "-3"], "--hours"),
        (["compare", "--hours", "nan"], "--hours"),
        (["compare", "--hours", "0.001"], "minutes"),
        (["compare", "--lat-deg", "95"], "--lat-deg"),
        (["compare", "--lat-deg", "-90"], "--lat-deg"),
        (["compare", "--dt-s", "0"], "--dt-s"),
        (["compare", "--dt-s", "7"], "--dt-s"),
        (["compare", "--dt-s", "4"], "--dt-s"),  # divides 60 s but not the 10 s heading spacing
        (["compare", "--motion", "boat"], "boat"),
        (["compare", "--speed-kn", "12"], "--speed-kn"),
        (["compare", "--motion", "ship", "--speed-kn", "-1"], "--speed-kn"),
        (["compare", "--motion", "ship", "--course-deg", "nan"], "--course-deg"),
        (["compare", "--grade", "mems", "--imu-file", "x.toml"], "--imu-file"),
        (["compare", "--imu-file", "missing.toml"], "missing.toml"),
        (["compare", "--seed", "x"], "--seed"),
        (["frobnicate"], "frobnicate"),
        ([], "command"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, fragment, tmp_path, expect_cli_error):
    expect_cli_error([*argv, "--out", str(tmp_path)] if argv and argv[0] == "compare" else argv, fragment)
    assert not (tmp_path / "summary.json").exists()


def test_library_value_error_becomes_exit_2(tmp_path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise ValueError("duration_s: must be a whole multiple of save_dt_s=60.0 s,\n got 1 s")

    monkeypatch.setattr(cli.compare, "evaluate", broken)
    with pytest.raises(SystemExit) as exc:
        cli.main(["compare", "--laws", "none", "--out", str(tmp_path), "--fresh"])
    assert exc.value.code == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("rotopt")]
    assert lines == ["rotopt: error: duration_s: must be a whole multiple of save_dt_s=60.0 s, got 1 s"]


def test_atomic_write_keeps_old_file_on_error(tmp_path):
    path = tmp_path / "a.json"
    files.write_json(path, {"x": 1})
    with pytest.raises(ValueError):
        files.write_json(path, {"x": float("nan")})
    assert json.loads(path.read_text()) == {"x": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


@pytest.mark.slow
def test_law_table_experiment_runs(capsys):
    law_table = experiment_scripts.load("law_table")
    rows = law_table.main(["--hours", "0.5", "--dt-s", "2", "--laws", "none,2axis-16pos"])
    assert [r["law"] for r in rows] == ["none", "2axis-16pos"]
    for r in rows:
        assert all(math.isfinite(r[k]) and r[k] > 0.0 for k in ("rms_m", "bias_m", "propagate_s"))
    out = capsys.readouterr().out
    assert "| none |" in out and "| 2axis-16pos |" in out and "nmi" in out
