"""Keeping XLA from computing a value once per consumer.

XLA's CPU backend fuses an elementwise producer into each fusion that consumes it and, where a
value has several consumers, computes it in each of them. For cheap arithmetic that is right;
for the transcendental functions of a law's gimbal angles (each ``sin`` and ``cos`` costs about
10 ns a point in float64) it is what the engines spend most of their time on: compiled,
``rotopt.propagate`` of ``2axis-16pos`` evaluated 44 sines and cosines per stage point where the
law needs 8. :func:`computed_once` returns the values of a function as buffers that later
fusions read instead of recomputing.
"""

import jax
import jax.numpy as jnp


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
