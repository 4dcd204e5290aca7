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
