"""Test configuration: float64 with strict dtype and rank promotion, as in diffrax's suite, and
XLA compiling for speed of compiling (:data:`FAST_COMPILE_FLAG`)."""

import os

from rotopt import fusion

FAST_COMPILE_FLAG = "--xla_backend_optimization_level=0"
"""The tests compile without LLVM's optimization passes, unless ``XLA_FLAGS`` already names the
option, and with XLA's classic CPU fusion emitters, which importing rotopt selects for users too
(:func:`rotopt.fusion.use_classic_emitters`). Compiling is most of the suite's time (a
whole-suite run of 2026-12-23: 2134 s of backend compiling, 483 s of tracing and lowering, in
3153 s of tests). Optimization level 0 compiles faster again and runs 2-3 times slower, which
the tests' short horizons do not feel (2026-12-24, process CPU time: a 3 h ``covariance`` on a
ship 5.2 -> 3.7 s compile and run; ``test_strapdown.py`` and ``test_propagate_api.py`` 230 ->
170 s; the whole suite 846-981 s -> 669-716 s in one afternoon, docs/performance.md), to the
same numbers within rounding (1e-14 relative). Users' runs keep LLVM's optimizations: on 24 h
horizons they run the kernels faster (2.2 s of CPU time for a 24 h covariance became 4.9 s at
level 0). Set before JAX starts its CPU backend, which reads ``XLA_FLAGS`` once; the xdist
workers and the subprocesses that tests start (notebook kernels, benchmark workers) inherit it."""
fusion.add_xla_flag(FAST_COMPILE_FLAG)  # importing rotopt computes nothing: JAX has not started

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")


import shutil  # noqa: E402
import tempfile  # noqa: E402

import pytest  # noqa: E402

_created_cache: list[str] = []
"""The compile cache folder this process created, if any (removed at the end). Kept in the
process, not in the environment: pytest runs started by a test (``experiments/mutations.py``)
inherit the environment, and one that took the folder for its own removed it under this run."""


def pytest_configure(config):
    """One persistent compile cache for the whole run, shared by the xdist workers: a fresh
    temporary folder (so every run starts cold, as in CI), unless ``ROTOPT_CACHE_DIR`` names one
    (``off`` runs every test with no cache). The workers, and pytest runs that tests start,
    inherit the controller's environment; a program one test module compiled is read back, not
    compiled again, by the modules after it (:func:`_free_compiled_programs` drops them from
    memory) and by the other worker."""
    if not hasattr(config, "workerinput") and "ROTOPT_CACHE_DIR" not in os.environ:
        folder = tempfile.mkdtemp(prefix="rotopt-test-jax-cache-")
        os.environ["ROTOPT_CACHE_DIR"] = folder
        _created_cache.append(folder)
    from rotopt.cli import use_compilation_cache

    use_compilation_cache()


def pytest_unconfigure(config):
    while _created_cache:
        shutil.rmtree(_created_cache.pop(), ignore_errors=True)
        os.environ.pop("ROTOPT_CACHE_DIR", None)


SLOWEST_FIRST = (
    "test_propagate_api.py", "test_strapdown.py", "test_objectives.py", "test_ship_delay.py",
    "test_notebooks.py", "test_kalman.py", "test_cli_optimize.py", "test_designed_laws.py",
    "test_design_laws.py", "test_bench.py", "test_floor.py", "test_batch.py",
)  # fmt: skip
"""The longest test files, roughly longest first: by their summed times among the 80 slowest
tests of two whole runs on 2026-12-20 (2-core machine; one cold, one at optimization level 0,
which puts test_objectives at 340 s), so the order is approximate, not measured per file. The
two xdist workers take whole files (``--dist loadfile``) in this order, so the long ones do not
start last and leave one worker idle at the end (xdist's own order, by number of tests, ran the
three notebook tests last)."""


def pytest_collection_modifyitems(items):
    """Files of :data:`SLOWEST_FIRST` first, in that order; the others after them, as collected."""
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_programs():
    """Drop JAX's compiled programs after each test module: a whole-suite run otherwise keeps
    hundreds of large executables alive (and once crashed XLA's compiler in CI)."""
    yield
    jax.clear_caches()


@pytest.fixture
def expect_cli_error(capsys):
    """``expect_cli_error(argv, fragment)``: the CLI exits 2 with one line naming ``fragment``."""

    def check(argv, fragment):
        from rotopt import cli

        with pytest.raises(SystemExit) as exc:
            cli.main(argv)
        assert exc.value.code == 2
        captured = capsys.readouterr()
        err = captured.err.strip()
        assert "\n" not in err, err
        assert err.startswith("rotopt: error: ") and fragment in err, err
        assert "Traceback" not in captured.err and captured.out == ""

    return check


COMPARE_PRIOR_TOML = "[imu]\ngyro_asymmetry_ppm = 100\n"
"""The short comparison's custom prior: one error, a gyro asymmetry, which shows at the 124 s
cycle of 1axis-reversal (3 arcsec peak-to-peak of heading error about its drift in 0.5 h)."""


@pytest.fixture(scope="session")
def compare_run(tmp_path_factory):
    """One short ``rotopt compare`` (0.5 h, 2 s steps, ``1axis-reversal`` and the baseline, the
    custom prior of :data:`COMPARE_PRIOR_TOML`), run once and read by the CLI and figure tests.

    Returns ``(out, argv)``: the output folder and the arguments that made it.
    """
    from rotopt import cli

    tmp = tmp_path_factory.mktemp("compare")
    toml = tmp / "asymmetry.toml"
    toml.write_text(COMPARE_PRIOR_TOML)
    out = tmp / "run"
    argv = ["compare", "--hours", "0.5", "--dt-s", "2", "--laws", "1axis-reversal", "--imu-file", str(toml),
            "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    return out, argv
