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


def computed_once(fn, *args):
    """``fn(*args)``, each output computed once and read by all its consumers.

    The call runs as a ``lax.cond`` whose two branches are both ``fn``, on a predicate read from
    the first argument (its first element's sign) that XLA cannot fold: the result is the same
    whichever branch runs, and a conditional's outputs are buffers that no consumer fuses into
    (an ``optimization_barrier`` does not survive to fusion). Pass first an argument that
    ``jax.vmap`` does not batch (a time grid): under ``vmap`` a batched predicate turns the cond
    into a select, and the values are fused into their consumers again (the same numbers, only
    slower). Differentiable like ``fn``.
    """
    first = jax.tree.leaves(args[0])[0]
    return jax.lax.cond(first.reshape(-1)[0] > 0, fn, fn, *args)
