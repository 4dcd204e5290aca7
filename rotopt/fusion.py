"""How XLA's CPU backend compiles rotopt's fusions: its classic emitters, and keeping it from
computing a value once per consumer.

XLA compiles each CPU fusion with its newer (MLIR) emitters unless
``--xla_cpu_use_fusion_emitters=false`` selects its classic ones. Importing rotopt selects the
classic ones (:func:`use_classic_emitters`). On rotopt's kernels they give the same numbers,
compile in 40-55 % less time and run as fast (2026-12-24, AMD EPYC, each 24 h kernel compiled
both ways in one process and called in turn, ``experiments/emitters.py``: ``covariance``
compile 1.52 against 2.58 s, run median 1.23 against 1.24 s; ``strapdown.simulate`` 1 h at
100 Hz 0.55 against 0.67 s), and the gradients' peak memory halves (``rotopt bench``: 526
against 1007-1043 MB for the covariance's); docs/performance.md, "session 32".

XLA's CPU backend fuses an elementwise producer into each fusion that consumes it and, where a
value has several consumers, computes it in each of them. For cheap arithmetic that is right;
for the transcendental functions of a law's gimbal angles (each ``sin`` and ``cos`` costs about
10 ns a point in float64) it is what the engines spend most of their time on: compiled,
``rotopt.propagate`` of ``2axis-16pos`` evaluated 44 sines and cosines per stage point where the
law needs 8. :func:`computed_once` returns the values of a function as buffers that later
fusions read instead of recomputing.
"""

import os

import jax
import jax.numpy as jnp

CLASSIC_EMITTERS_FLAG = "--xla_cpu_use_fusion_emitters=false"
"""The ``XLA_FLAGS`` entry that :func:`use_classic_emitters` adds."""


def add_xla_flag(flag: str) -> None:
    """Append ``flag`` (``--name=value``) to ``XLA_FLAGS`` unless the variable already names the
    option, whatever its value: the user's choice wins. JAX reads ``XLA_FLAGS`` once, when it
    starts its backend (the first computation), so this applies where it runs before that;
    subprocesses inherit it."""
    flags = os.environ.get("XLA_FLAGS", "")
    if flag.split("=")[0].lstrip("-") not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {flag}".strip()


def use_classic_emitters() -> None:
    """Add :data:`CLASSIC_EMITTERS_FLAG` to ``XLA_FLAGS`` (:func:`add_xla_flag`:
    ``XLA_FLAGS=--xla_cpu_use_fusion_emitters=true`` keeps XLA's newer emitters). Other backends
    ignore the option."""
    add_xla_flag(CLASSIC_EMITTERS_FLAG)


def computed_once(fn, *args):
    """``fn(*args)``, each output computed once and read by all its consumers.

    The call runs as a ``lax.cond`` on whether the first element of the first argument (a
    floating-point time grid) is NaN, a predicate XLA cannot fold: ``fn`` runs when it is not,
    and otherwise a branch that returns NaN (zeros for integer outputs), which is what ``fn`` of
    a NaN time gives anyway. A conditional's outputs are buffers that no consumer fuses into
    (an ``optimization_barrier`` does not survive to fusion). The other branch holds no copy of
    ``fn`` (until 2026-12-24 both branches were ``fn``): the engines' programs are smaller, and
    compile faster under the tests' classic emitters (a 24 h ``covariance`` 2.25-2.39 ->
    1.92-2.11 s, its gradient 2.76-3.31 -> 2.35-2.47 s, alternated), to the same numbers. Pass
    first an argument that ``jax.vmap`` does not batch: under ``vmap`` a batched predicate turns
    the cond into a select, and the values are fused into their consumers again (the same
    numbers, only slower). Differentiable like ``fn``.
    """
    first = jax.tree.leaves(args[0])[0]
    shapes = jax.eval_shape(fn, *args)

    def fill(s):
        return jnp.full(s.shape, jnp.nan if jnp.issubdtype(s.dtype, jnp.inexact) else 0, s.dtype)

    def undefined(*_):
        return jax.tree.map(fill, shapes)

    return jax.lax.cond(jnp.isnan(first.reshape(-1)[0]), undefined, fn, *args)
