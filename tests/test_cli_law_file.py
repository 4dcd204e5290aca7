"""``--law-file``: a saved law (``rotopt.laws.save``, e.g. ``rotopt optimize``'s ``law.json``) runs
wherever a library law does: ``rotopt simulate``, ``rotopt observe`` and, beside the library laws,
``rotopt compare``."""

import json

import numpy as np
import pytest

from rotopt import cli, laws


@pytest.fixture(scope="module")
def law_file(tmp_path_factory):
    """A designable law saved to disk: 2axis-8pos made designable (dwells now 45 s)."""
    law = laws.DesignedFlips.from_flips(laws.get("2axis-8pos", dwell_s=45.0))
    path = tmp_path_factory.mktemp("law") / "my-design.json"
    laws.save(law, path)
    return path, law


def test_simulate_runs_a_saved_law_like_the_law_itself(law_file, tmp_path):
    """The saved law's run equals the library law it was built from (same flips)."""
    path, _ = law_file
    common = ["simulate", "--hours", "0.25", "--save-dt-s", "60", "--dt-s", "2", "--no-noise"]
    assert cli.main([*common, "--law-file", str(path), "--out", str(tmp_path / "file")]) == 0
    assert cli.main([*common, "--law", "2axis-8pos", "--law-param", "dwell_s=45",
                     "--out", str(tmp_path / "lib")]) == 0  # fmt: skip
    got = json.loads((tmp_path / "file" / "result.json").read_text())
    want = json.loads((tmp_path / "lib" / "result.json").read_text())
    assert got["config"]["law"] == "my-design" and got["config"]["law_params"] == {"law_file": str(path)}
    np.testing.assert_allclose(got["final"]["position_error_enu_m"], want["final"]["position_error_enu_m"],
                               rtol=1e-9, atol=1e-9)  # fmt: skip


def test_compare_shows_a_saved_law_beside_the_library_laws(law_file, tmp_path, monkeypatch):
    path, law = law_file
    seen = {}

    def fake(name, prior, base, duration_s, dt_s, seed, law=None):
        seen[name] = law
        n = round(duration_s / 60.0) + 1
        return {"law": name, "description": "fake", "t_s": [60.0 * i for i in range(n)],
                "horizontal_rms_m": [1.0 + i for i in range(n)], "horizontal_band_q": [0.05, 0.95],
                "horizontal_band_m": [[0.5 + i, 2.0 + i] for i in range(n)],
                "sample_horizontal_error_m": [2.0 + i for i in range(n)],
                "term_final_rms_m": {"gyro_bias_rps": 3.0}}  # fmt: skip

    monkeypatch.setattr(cli.compare, "evaluate", fake)
    for figure in ("position_error", "term_budget", "projected_errors", "heading_error"):
        monkeypatch.setattr(cli.compare.plots, figure, lambda *args, **kwargs: None)
    monkeypatch.setattr(cli.compare, "projected_sensor_errors", lambda lat_deg: None)
    argv = ["compare", "--hours", "0.1", "--dt-s", "2", "--laws", "none", "--law-file", str(path),
            "--out", str(tmp_path)]  # fmt: skip
    assert cli.main(argv) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["config"]["laws"] == ["none", "my-design"]
    assert seen["none"] is None and isinstance(seen["my-design"], laws.DesignedFlips)
    row = summary["laws"][1]
    assert row["law"] == "my-design" and row["floor_m"] is not None  # the dual-axis floor
    # The cache is keyed by the file's contents: a changed file is recomputed.
    seen.clear()
    assert cli.main(argv) == 0 and seen == {}
    laws.save(laws.DesignedFlips.from_flips(laws.get("2axis-8pos", dwell_s=50.0)), path)
    assert cli.main(argv) == 0 and list(seen) == ["my-design"]
    laws.save(law, path)


@pytest.mark.parametrize("command", ["simulate", "observe"])
def test_a_bad_law_file_or_law_param_beside_it_exits_2(command, law_file, tmp_path, expect_cli_error):
    path, _ = law_file
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    out = ["--out", str(tmp_path / "out")]
    expect_cli_error([command, "--law-file", str(bad), *out], "--law-file")
    expect_cli_error([command, "--law-file", str(tmp_path / "missing.json"), *out], "--law-file")
    expect_cli_error([command, "--law-file", str(path), "--law-param", "dwell_s=60", *out], "--law-param")


def test_compare_refuses_a_law_file_named_like_a_library_law(law_file, tmp_path, expect_cli_error):
    path, law = law_file
    clash = tmp_path / "none.json"
    laws.save(law, clash)
    expect_cli_error(["compare", "--laws", "none", "--law-file", str(clash), "--out", str(tmp_path / "o")],
                     "--law-file")  # fmt: skip
