"""Test configuration: float64 with strict dtype and rank promotion, as in diffrax's suite."""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")


import pytest  # noqa: E402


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
