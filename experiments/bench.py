"""rotopt's performance benchmark (issue #10): one run on one machine, a markdown table and
``bench.json``.

Run: ``rotopt bench [--hours 24] [--quick] [--out DIR] [--repeats 3] [--cases a,b]`` or
``python experiments/bench.py`` with the same options.

Every case is timed the same way: a first call (compilation plus run), then ``--repeats``
further calls (``jax.block_until_ready`` on the whole result), each with ``time.perf_counter``;
``run_s`` is the best of the repeats and ``compile_s`` the first call minus it. Only the public
API is called, so the benchmark keeps measuring whatever the kernels become.

Cases (all 2axis-16pos, fixed base at 58 deg N, height held, outputs saved every 10 min):

* ``propagate``: :func:`rotopt.propagate`, ``--hours`` at 10 Hz, one draw of the navigation
  grade (seed 0); ``propagate_gradient``: ``eqx.filter_grad`` of the final horizontal error
  squared w.r.t. the law's float leaves (angles, dwell, rate, ramp), jit-compiled.
  ``propagate_sampled``: the same run on the law tabulated on its grid first
  (:func:`rotopt.laws.sample`, not timed, ``setup_s``), so that, like the NumPy reference, it
  reads the gimbal states instead of evaluating the law.
* ``covariance``: :func:`rotopt.covariance` of the navigation grade, ``--hours`` at 1 s, every
  term; ``covariance_gradient``: of the final horizontal RMS (``terms=False``, what an objective
  asks for) w.r.t. the law's float leaves, jit-compiled.
* ``filter``: :func:`rotopt.kalman.covariance_channel`, 30 states (21 standard coefficients,
  height measured), fixed-base measurements every 10 s, ``--hours`` at 1 s;
  ``filter_gradient``: of the sum of log sigma_k of the coefficients at the horizon w.r.t. the
  law's float leaves (as ``experiments/filter_speed.py``).
* ``batch``: 1024 laws (dwell 60-300 s) in one ``eqx.filter_vmap``-ed, jit-compiled
  propagate, on the short horizon (below) at 1 s; ``batch_single``: one law, same grid.
* ``simulate``: :func:`rotopt.strapdown.simulate` (truth, sensor errors and mechanization in one
  scan) at 100 Hz, short horizon, in IMU samples/s.
* ``numpy_propagate`` / ``numpy_covariance``: :mod:`rotopt.reference` (plain NumPy, a Python
  loop over RK4 steps) on the short horizon, 10 Hz / 1 s; the kinematics grid it reads is
  precomputed once and not timed (``setup_s``).
* ``pyins_propagate_errors``: pyins' ``error_model.propagate_errors`` (first-order steps) on the
  same 10 Hz trajectory (the IMU's attitude, pyins' NED/FRD axes), its sensor errors given per
  sample, short horizon.
* ``pyins_integrator``: pyins' public ``compute_increments_from_imu`` + ``Integrator.integrate``
  on the IMU samples of :func:`rotopt.strapdown.imu_readings` (same law, errors, 100 Hz, short
  horizon); ``pyins_kernel``: its numba kernel alone on the same increments; ``mechanize``:
  :func:`rotopt.strapdown.mechanize` alone, one jit-compiled scan over the same samples (what
  pyins' integrator does; ``simulate`` also generates the truth and the sensor errors).

Every engine fed the same case reports its final horizontal error: they agree (the NumPy
reference to rounding, pyins to its first-order steps), so the rates compare like with like.

The short horizon is ``min(--hours, 1 h)``: the Python-loop peers would take hours at 24 h, and
rates, not totals, are compared. ``--quick`` (for the tests, not a measurement) puts the long
cases on 10 min and the short ones on 2 min, and runs the gradient workers beside the others.

Gradient cases run each in a fresh worker process (this file with ``--worker``), which also
times the forward run of the same loss (``forward_run_s``), called in turn with the gradient:
the gradient-over-forward ratios divide those two, timed in one process on the same loss (the
``covariance`` and ``filter`` cases above compute more than a gradient's loss asks for, every
term, and run in another process at another time). Their ``peak_rss_mb`` is the worker's peak
resident set, compilation and the Python/JAX runtime included: ``VmHWM`` of
``/proc/self/status`` on Linux (``ru_maxrss`` would also hold the parent's resident set at the
fork), ``ru_maxrss`` elsewhere; ``baseline_rss_mb`` is that peak before the case's first call.

FLOPs are counted analytically per step, for the linear recursion as a step-by-step RK4 does
it (the NumPy reference's arithmetic; rotopt's kernels do the same work as precomputed maps and
a shorter recursion, so the count is a measure of the problem, not of rotopt's own operations;
dense products, ``2 m n k`` per ``(m x n)(n x k)``; the kinematics, system-matrix assembly and
transcendental functions are not counted): propagate ``8 n^2 + 21 n`` (``n = 9``: four stage
products ``F x``, the RK4 vector arithmetic and the mask); covariance ``8 n^2 p + 17 n p``
for the ``9 x p`` sensitivities (``p = 48``) plus, per noise source (3), ``8 m^3 + 23 m^2``
(``m = 21``: one product ``A P`` per stage, ``P A^T`` being its transpose); the filter ``8 n^3 +
23 n^2 + 8 n^2`` per step (``n = 30``, covariance and mean) plus its Joseph update per
measurement interval. ``peak_fraction`` is achieved FLOP/s over the measured float64 matmul
peak (``jnp.dot`` of two 2048 x 2048 matrices, best of the repeats).
"""

import argparse
import datetime
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

LAT_DEG = 58.0
LAW = "2axis-16pos"
SAVE_DT_S = 600.0
BATCH_BLOCK_STEPS = 16  # steps per block under the vmap over N_LAWS laws (a block holds all of them)
SHORT_S = 3600.0  # horizon of the Python-loop peers, the batch and the mechanization
QUICK_S = 600.0
QUICK_SHORT_S = 120.0
N_LAWS = 1024
IMU_RATE_HZ = 100.0
PROPAGATE_DT_S = 0.1
COVARIANCE_DT_S = 1.0
FILTER_INTERVAL_S = 10.0
N_MATMUL = 2048
# pyins axes: navigation NED = P ENU; IMU axes S RFU (x right, y back, z down), so that the
# outer gimbal axis (sensor x) is pyins' roll axis and pitch stays away from +-90 deg.
P_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
S_IMU = np.diag([1.0, -1.0, -1.0])

CASES = (
    "law", "propagate", "propagate_sampled", "propagate_gradient", "covariance", "covariance_gradient",
    "filter", "filter_gradient", "batch", "batch_single", "simulate", "numpy_propagate", "numpy_covariance",
    "pyins_propagate_errors", "mechanize", "pyins_integrator", "pyins_kernel",
)  # fmt: skip
GRADIENT_CASES = ("propagate_gradient", "covariance_gradient", "filter_gradient")
OWN_FORWARD = ("run_s", "forward_run_s")
TARGETS = {
    # ratio name -> (numerator, denominator, quantity, target, "min" or "max"); a quantity pair
    # is (numerator's, denominator's): a gradient over the forward run of its own loss, timed in
    # turn with it in the gradient's worker (the forward cases compute every term).
    "propagate_vs_pyins": ("propagate", "pyins_propagate_errors", "steps_per_s", 20.0, "min"),
    "propagate_vs_numpy": ("propagate", "numpy_propagate", "steps_per_s", 100.0, "min"),
    # Like for like: both read the law's gimbal states precomputed (the reference reads its whole
    # kinematics grid so).
    "propagate_sampled_vs_numpy": ("propagate_sampled", "numpy_propagate", "steps_per_s", None, "min"),
    "covariance_vs_numpy": ("covariance", "numpy_covariance", "steps_per_s", None, "min"),
    **{
        f"{k}_gradient_over_forward": (f"{k}_gradient", f"{k}_gradient", OWN_FORWARD, 3.0, "max")
        for k in ("propagate", "covariance", "filter")
    },
    "batch_vs_single": ("batch", "batch_single", "steps_per_s", 20.0, "min"),
    # Issue #10: "the nonlinear mechanization at least as fast as pyins' Integrator on the same
    # samples": pyins' Integrator mechanizes given samples, as ``mechanize`` does; ``simulate``
    # also generates them (the truth and its sensor errors), which pyins does not time.
    "simulate_vs_pyins_integrator": ("simulate", "pyins_integrator", "steps_per_s", None, "min"),
    "simulate_vs_pyins_kernel": ("simulate", "pyins_kernel", "steps_per_s", None, "min"),
    "mechanize_vs_pyins_integrator": ("mechanize", "pyins_integrator", "steps_per_s", 1.0, "min"),
    "mechanize_vs_pyins_kernel": ("mechanize", "pyins_kernel", "steps_per_s", None, "min"),
}


# --- configuration ----------------------------------------------------------------------------------
def horizons(hours: float, quick: bool) -> dict:
    """Horizons, s, of the long (``--hours``) and short cases."""
    if quick:
        return {"long_s": QUICK_S, "short_s": QUICK_SHORT_S}
    long_s = hours * 3600.0
    return {"long_s": long_s, "short_s": min(long_s, SHORT_S)}


def check_args(args) -> None:
    """Validate the options (one-line error, exit 2)."""
    from rotopt.cli.limits import fail

    if not (math.isfinite(args.hours) and args.hours > 0.0):
        fail(f"--hours: must be a positive number of hours, got {args.hours}")
    saves = args.hours * 3600.0 / SAVE_DT_S
    if abs(saves - round(saves)) > 1e-9 * saves or args.hours > 48.0:
        fail(f"--hours: must be a whole multiple of {SAVE_DT_S / 60:g} min up to 48 h, got {args.hours:g}")
    if args.repeats < 1 or args.repeats > 100:
        fail(f"--repeats: must be an integer in [1, 100], got {args.repeats}")
    unknown = [c for c in args.cases if c not in CASES]
    if unknown:
        fail(f"--cases: unknown case {unknown[0]!r}; expected some of {', '.join(CASES)}")


def case_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of case names, got {text!r}")
    return list(dict.fromkeys(names))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--hours", type=float, default=24.0,
                   help="horizon of propagate, covariance and the filter, h (default 24)")  # fmt: skip
    p.add_argument(
        "--quick", action="store_true", help="10 min / 2 min horizons, for the tests (not a measurement)"
    )
    p.add_argument("--out", type=Path, default=Path("rotopt-out/bench"), help="output folder")
    p.add_argument("--repeats", type=int, default=3, help="timed runs after the first call (default 3)")
    p.add_argument("--cases", type=case_list, default=list(CASES),
                   help=f"comma-separated subset of the cases (default all: {','.join(CASES)})")  # fmt: skip


# --- timing -----------------------------------------------------------------------------------------
def _peak_rss_mb() -> tuple[float, str]:
    """Peak resident set of this process's own address space, MB, and how it was read."""
    try:
        with open("/proc/self/status") as f:
            kib = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
        return kib / 1024.0, "VmHWM (/proc/self/status) of the worker process"
    except (OSError, StopIteration, ValueError):
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB; bytes on macOS
        return (rss / 2**20 if sys.platform == "darwin" else rss / 1024.0), "ru_maxrss of the worker process"


def timed(fn, repeats: int, block=None) -> tuple[dict, object]:
    """First call, then ``repeats`` calls of ``fn``; ``block`` waits for a result (default
    ``jax.block_until_ready``). Returns the timings and the last result."""
    (m,), (result,) = timed_in_turn((fn,), repeats, block)
    return m, result


def timed_in_turn(fns, repeats: int, block=None) -> tuple[list, list]:
    """:func:`timed` of several functions called in turn (the first calls of all, then
    ``repeats`` rounds of one call each), so that a change in the machine's speed reaches all of
    them alike. Returns the timings of each and the last result of each."""
    import jax

    block = block or jax.block_until_ready
    times, results = [[] for _ in fns], [None] * len(fns)
    for _ in range(repeats + 1):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            results[i] = block(fn())
            times[i].append(time.perf_counter() - t0)
    timings = []
    for t in times:
        run_s = min(t[1:])
        timings.append(
            {"first_call_s": t[0], "compile_s": max(t[0] - run_s, 0.0), "runs_s": t[1:], "run_s": run_s}
        )
    return timings, results


def _rate(m: dict, steps: int, unit: str, flops_per_step=None) -> dict:
    m.update(steps=steps, unit=unit, steps_per_s=steps / m["run_s"])
    if flops_per_step is not None:
        m.update(flops_per_step=flops_per_step, gflops=flops_per_step * steps / m["run_s"] / 1e9)
    return m


def propagate_flops(n: int = 9) -> int:
    return 8 * n * n + 21 * n


def covariance_flops(n: int = 9, p: int = 48, m: int = 21, sources: int = 3) -> int:
    return 8 * n * n * p + 17 * n * p + sources * (8 * m**3 + 23 * m * m)


def filter_flops(n: int, n_meas: int, steps_per_interval: int) -> float:
    predict = 8 * n**3 + 23 * n * n + 8 * n * n
    r = n_meas
    # H P H^T, solve, K; K H, (I - K H) P (I - K H)^T, K K^T; the state.
    update = (2 * r * n * n + 2 * r * r * n + 2 * r**3 + 2 * r * r * n
              + 2 * n * r * n + 4 * n**3 + 2 * n * r * n + 4 * r * n)  # fmt: skip
    return predict + update / steps_per_interval


def matmul_peak(repeats: int, n: int) -> dict:
    import jax
    import jax.numpy as jnp

    a = jax.random.normal(jax.random.key(0), (n, n), dtype=jnp.float64)
    b = jax.random.normal(jax.random.key(1), (n, n), dtype=jnp.float64)
    dot = jax.jit(jnp.dot)
    m, _ = timed(lambda: dot(a, b), max(repeats, 3))
    m.update(n=n, gflops=2.0 * n**3 / m["run_s"] / 1e9)
    return m


# --- the cases --------------------------------------------------------------------------------------
class Setup:
    """The law, motion, prior, draw and grids shared by the cases."""

    def __init__(self, hours: float, quick: bool):
        import jax

        import rotopt
        from rotopt import laws

        self.h = horizons(hours, quick)
        self.save_long = min(SAVE_DT_S, self.h["long_s"])
        self.save_short = min(SAVE_DT_S, self.h["short_s"])
        self.law = laws.get(LAW)
        self.base = rotopt.motion.Stationary(lat_deg=LAT_DEG)
        self.prior = rotopt.imu.grade("navigation")
        self.errors = self.prior.sample(jax.random.key(0))

    def readings(self):
        """rotopt's IMU samples (truth and corrupted increments) at 100 Hz on the short horizon,
        computed once, and the seconds that took."""
        import jax

        import rotopt

        if not hasattr(self, "_readings"):
            t0 = time.perf_counter()
            r = rotopt.strapdown.imu_readings(self.law, self.errors, self.base, duration_s=self.h["short_s"],
                                              imu_rate_hz=IMU_RATE_HZ)  # fmt: skip
            self._readings = (jax.block_until_ready(r), time.perf_counter() - t0)
        return self._readings

    def law_leaves(self):
        import equinox as eqx

        return eqx.partition(self.law, eqx.is_inexact_array)

    def filter_model(self):
        from rotopt import kalman

        reference = kalman.FixedSite(interval_s=FILTER_INTERVAL_S)
        return kalman.CalibrationModel(
            self.law, self.base, self.prior, fields=kalman.STANDARD, reference=reference
        )


def case_law(s: Setup, repeats: int) -> dict:
    """The gimbal states (``rotopt.laws.base.grid_states``, what ``jax.vmap(law)`` gives) on
    every RK4 stage point of ``propagate``'s grid: what the engines ask of the law."""
    import equinox as eqx
    import jax.numpy as jnp

    from rotopt.laws.base import grid_states

    n = 2 * round(s.h["long_s"] / PROPAGATE_DT_S) + 1
    ts = jnp.arange(n, dtype=float) * (0.5 * PROPAGATE_DT_S)
    states = eqx.filter_jit(grid_states)
    m, _ = timed(lambda: states(s.law, ts), repeats)
    return _rate(m, n, "stage points")


def _propagate_case(s: Setup, law, repeats: int) -> dict:
    """``propagate`` of ``law`` on the long horizon at 10 Hz, timed."""
    import rotopt

    d = s.h["long_s"]
    m, r = timed(lambda: rotopt.propagate(law, s.errors, s.base, duration_s=d, dt_s=PROPAGATE_DT_S,
                                          save_dt_s=s.save_long), repeats)  # fmt: skip
    m["final_horizontal_error_m"] = float(r.horizontal_error_m[-1])
    return _rate(m, round(d / PROPAGATE_DT_S), "RK4 steps", propagate_flops())


def case_propagate(s: Setup, repeats: int) -> dict:
    return _propagate_case(s, s.law, repeats)


def case_propagate_sampled(s: Setup, repeats: int) -> dict:
    import jax

    import rotopt

    t0 = time.perf_counter()
    table = jax.block_until_ready(rotopt.laws.sample(s.law, duration_s=s.h["long_s"], dt_s=PROPAGATE_DT_S))
    setup_s = time.perf_counter() - t0
    return {**_propagate_case(s, table, repeats), "setup_s": setup_s}


def _law_gradient(s: Setup, loss, steps: int, repeats: int) -> dict:
    """Time the gradient of ``loss(law)`` w.r.t. the law's float leaves (``eqx.filter_grad``,
    jit-compiled) and, in the same process, the forward run of that same ``loss`` (jit-compiled),
    the two called in turn so that a change in the machine's speed reaches both alike:
    ``forward_run_s`` and ``forward_compile_s`` beside the gradient's own figures."""
    import equinox as eqx

    params, static = s.law_leaves()

    def value(p):
        return loss(eqx.combine(p, static))

    grad, forward = eqx.filter_jit(eqx.filter_grad(value)), eqx.filter_jit(value)
    (m, f), _ = timed_in_turn((lambda: grad(params), lambda: forward(params)), repeats)
    m.update(forward_run_s=f["run_s"], forward_runs_s=f["runs_s"], forward_compile_s=f["compile_s"])
    return _rate(m, steps, "RK4 steps")


def case_propagate_gradient(s: Setup, repeats: int) -> dict:
    import rotopt

    d = s.h["long_s"]

    def loss(law):
        r = rotopt.propagate(law, s.errors, s.base, duration_s=d, dt_s=PROPAGATE_DT_S, save_dt_s=s.save_long)
        return r.horizontal_error_m[-1] ** 2

    return _law_gradient(s, loss, round(d / PROPAGATE_DT_S), repeats)


def case_covariance(s: Setup, repeats: int) -> dict:
    import rotopt

    d = s.h["long_s"]

    def run():
        return rotopt.covariance(s.law, s.prior, s.base, duration_s=d, dt_s=COVARIANCE_DT_S,
                                 save_dt_s=s.save_long)  # fmt: skip

    m, r = timed(run, repeats)
    m.update(final_horizontal_rms_m=float(r.horizontal_rms_m[-1]), terms=len(r.term_horizontal_rms_m))
    return _rate(m, round(d / COVARIANCE_DT_S), "RK4 steps", covariance_flops())


def case_covariance_gradient(s: Setup, repeats: int) -> dict:
    import rotopt

    d = s.h["long_s"]

    def loss(law):
        r = rotopt.covariance(law, s.prior, s.base, duration_s=d, dt_s=COVARIANCE_DT_S, save_dt_s=s.save_long,
                              terms=False)  # fmt: skip
        return r.horizontal_rms_m[-1]

    return _law_gradient(s, loss, round(d / COVARIANCE_DT_S), repeats)


def case_filter(s: Setup, repeats: int) -> dict:
    from rotopt import kalman

    d = s.h["long_s"]
    model = s.filter_model()
    m, _ = timed(lambda: kalman.covariance_channel(model, duration_s=d, dt_s=COVARIANCE_DT_S,
                                                save_dt_s=s.save_long), repeats)  # fmt: skip
    m["n_states"] = model.n_states
    flops = filter_flops(model.n_states, model.n_measurements, round(FILTER_INTERVAL_S / COVARIANCE_DT_S))
    return _rate(m, round(d / COVARIANCE_DT_S), "RK4 steps", flops)


def case_filter_gradient(s: Setup, repeats: int) -> dict:
    import equinox as eqx
    import jax.numpy as jnp

    from rotopt import kalman

    d = s.h["long_s"]
    model = s.filter_model()

    def loss(law):
        r = kalman.covariance_channel(eqx.tree_at(lambda mm: mm.law, model, law), duration_s=d,
                                      dt_s=COVARIANCE_DT_S, save_dt_s=s.save_long)  # fmt: skip
        return jnp.sum(jnp.log(r.sigma_ratio[-1, model.coefficient_index]))

    m = _law_gradient(s, loss, round(d / COVARIANCE_DT_S), repeats)
    m["n_states"] = model.n_states
    return m


def _batched_propagate(s: Setup, block_steps: int):
    import equinox as eqx

    import rotopt

    d = s.h["short_s"]

    def one(dwell):
        law = eqx.tree_at(lambda lw: lw.dwell_s, s.law, dwell)
        r = rotopt.propagate(law, s.errors, s.base, duration_s=d, dt_s=COVARIANCE_DT_S,
                             save_dt_s=s.save_short, block_steps=block_steps)  # fmt: skip
        return r.horizontal_error_m

    return one, d


def case_batch(s: Setup, repeats: int) -> dict:
    import equinox as eqx
    import jax.numpy as jnp

    one, d = _batched_propagate(s, BATCH_BLOCK_STEPS)
    dwells = jnp.linspace(60.0, 300.0, N_LAWS)
    run = eqx.filter_jit(eqx.filter_vmap(one))
    m, _ = timed(lambda: run(dwells), repeats)
    m.update(n_laws=N_LAWS, horizon_s=d)
    return _rate(m, N_LAWS * round(d / COVARIANCE_DT_S), "law-steps", propagate_flops())


def case_batch_single(s: Setup, repeats: int) -> dict:
    import equinox as eqx

    import rotopt.integrate

    one, d = _batched_propagate(s, rotopt.integrate.MAX_BLOCK_STEPS)
    run = eqx.filter_jit(one)
    m, _ = timed(lambda: run(s.law.dwell_s), repeats)
    m["horizon_s"] = d
    return _rate(m, round(d / COVARIANCE_DT_S), "law-steps", propagate_flops())


def case_simulate(s: Setup, repeats: int) -> dict:
    from rotopt.strapdown import simulate

    d = s.h["short_s"]

    def run():
        return simulate(
            s.law, s.errors, s.base, duration_s=d, imu_rate_hz=IMU_RATE_HZ, save_dt_s=s.save_short
        )

    m, r = timed(run, repeats)
    m.update(horizon_s=d, final_horizontal_error_m=float(r.horizontal_error_m[-1]))
    return _rate(m, round(d * IMU_RATE_HZ), "IMU samples")


def _grid(s: Setup, dt_s: float):
    from rotopt import reference

    t0 = time.perf_counter()
    grid = reference.kinematics_grid(s.law, s.base, duration_s=s.h["short_s"], dt_s=dt_s)
    return grid, time.perf_counter() - t0


def case_numpy_propagate(s: Setup, repeats: int) -> dict:
    from rotopt import reference

    grid, setup_s = _grid(s, PROPAGATE_DT_S)
    m, r = timed(lambda: reference.propagate(grid, s.errors, save_dt_s=s.save_short), repeats, block=_noop)
    m.update(
        setup_s=setup_s, horizon_s=s.h["short_s"], final_horizontal_error_m=float(r.horizontal_error_m[-1])
    )
    return _rate(m, grid.n_steps, "RK4 steps", propagate_flops())


def case_numpy_covariance(s: Setup, repeats: int) -> dict:
    from rotopt import reference

    grid, setup_s = _grid(s, COVARIANCE_DT_S)
    m, r = timed(lambda: reference.covariance(grid, s.prior, save_dt_s=s.save_short), repeats, block=_noop)
    m.update(setup_s=setup_s, horizon_s=s.h["short_s"], final_horizontal_rms_m=float(r.horizontal_rms_m[-1]))
    return _rate(m, grid.n_steps, "RK4 steps", covariance_flops())


def _noop(x):
    return x


def _pyins_rph(c_sn):
    """pyins roll, pitch, heading (deg) of the IMU whose sensor-to-ENU DCM is ``c_sn``."""
    from pyins import transform

    return transform.mat_to_rph(P_NED @ c_sn @ S_IMU)


def case_pyins_propagate_errors(s: Setup, repeats: int) -> dict:
    import pandas as pd
    from pyins import error_model, util

    from rotopt.reference import error_model as ref_model

    grid, setup_s = _grid(s, PROPAGATE_DT_S)

    # The samples: every step start (stage 0) and the end of the last step (stage 2).
    def at_samples(a):
        return np.concatenate([a[:, 0], a[-1:, 2]], axis=0)

    c_sn, c_bn = at_samples(grid.C_sn), at_samples(grid.C_bn)
    v = at_samples(grid.v_n_mps)
    dw, df = ref_model.sensor_errors(s.errors, at_samples(grid.omega_s_rps), at_samples(grid.omegadot_s_rps2),
                                     at_samples(grid.f_s_mps2), at_samples(grid.fdot_s_mps3))  # fmt: skip
    # Housing and rhumb drift seen in sensor axes: C_sn^T (C_bn h + r).
    drift_n = c_bn @ np.asarray(s.errors.housing_drift_rps) + np.asarray(s.errors.rhumb_drift_rps)
    dw = dw + np.einsum("nji,nj->ni", c_sn, drift_n)
    pos = grid.true_lat_lon_h
    t = np.arange(pos.shape[0]) * grid.dt_s
    trajectory = pd.DataFrame(
        np.column_stack([np.degrees(pos[:, 0]), np.degrees(pos[:, 1]), pos[:, 2], v[:, 1], v[:, 0], -v[:, 2],
                         _pyins_rph(c_sn)]),
        index=pd.Index(t, name="time"), columns=util.TRAJECTORY_COLS,
    )  # fmt: skip
    gyro, accel = dw @ S_IMU, df @ S_IMU

    def run():
        return error_model.propagate_errors(
            trajectory, gyro_error=gyro, accel_error=accel, with_altitude=False
        )

    m, (err, _) = timed(run, repeats, block=_noop)
    final = float(np.hypot(err["north"].iloc[-1], err["east"].iloc[-1]))
    m.update(setup_s=setup_s, horizon_s=s.h["short_s"], final_horizontal_error_m=final)
    return _rate(m, grid.n_steps, "first-order steps")


def _pyins_increments(s: Setup):
    """pyins increments of rotopt's IMU samples, the initial PVA and the true final position."""
    import pandas as pd
    from pyins import strapdown, util

    r, _ = s.readings()
    dt = 1.0 / IMU_RATE_HZ
    theta, dv = np.asarray(r.dtheta_rad) @ S_IMU, np.asarray(r.dvel_mps) @ S_IMU
    # compute_increments_from_imu drops its first row ("before" sample): repeat the first one.
    imu = pd.DataFrame(np.column_stack([np.vstack([theta[:1], theta]), np.vstack([dv[:1], dv])]),
                       index=np.arange(theta.shape[0] + 1) * dt,
                       columns=util.GYRO_COLS + util.ACCEL_COLS)  # fmt: skip
    increments = strapdown.compute_increments_from_imu(imu, "increment")
    p0 = np.asarray(s.base.initial_position)
    v0 = np.asarray(s.base.velocity_enu_mps(0.0))
    c_sn0 = np.asarray(s.base.attitude_cbn(0.0) @ s.law(0.0).C_sb)
    pva = pd.Series(np.concatenate([[np.degrees(p0[0]), np.degrees(p0[1]), p0[2], v0[1], v0[0], -v0[2]],
                                    _pyins_rph(c_sn0)]), index=util.TRAJECTORY_COLS)  # fmt: skip
    return imu, increments, pva, np.asarray(r.true_lat_lon_h[-1])


def _final_error_m(lat_deg, lon_deg, true):
    from rotopt.reference import error_model as ref_model

    d = np.array([np.radians(lat_deg) - true[0], np.radians(lon_deg) - true[1], 0.0])
    e = ref_model.enu_map(true) @ d
    return float(np.hypot(e[0], e[1]))


def case_pyins_integrator(s: Setup, repeats: int) -> dict:
    from pyins import strapdown

    t0 = time.perf_counter()
    imu, _, pva, true = _pyins_increments(s)
    setup_s = time.perf_counter() - t0

    def run():
        integrator = strapdown.Integrator(pva, with_altitude=False)
        integrator.integrate(strapdown.compute_increments_from_imu(imu, "increment"))
        return integrator.trajectory

    m, trajectory = timed(run, repeats, block=_noop)
    last = trajectory.iloc[-1]
    m.update(setup_s=setup_s, horizon_s=s.h["short_s"],
             final_horizontal_error_m=_final_error_m(last["lat"], last["lon"], true))  # fmt: skip
    return _rate(m, len(imu) - 1, "IMU samples")


def case_pyins_kernel(s: Setup, repeats: int) -> dict:
    from pyins import transform, util
    from pyins._numba_integrate import integrate

    t0 = time.perf_counter()
    _, inc, pva, true = _pyins_increments(s)
    setup_s = time.perf_counter() - t0
    n = len(inc)
    dt = np.ascontiguousarray(inc["dt"].to_numpy())
    theta = np.ascontiguousarray(inc[util.THETA_COLS].to_numpy())
    dv = np.ascontiguousarray(inc[util.DV_COLS].to_numpy())

    def run():
        lla, vel, mat = np.empty((n + 1, 3)), np.empty((n + 1, 3)), np.empty((n + 1, 3, 3))
        lla[0], vel[0] = pva[util.LLA_COLS].to_numpy(), pva[util.VEL_COLS].to_numpy()
        vel[0, 2] = 0.0
        mat[0] = transform.mat_from_rph(pva[util.RPH_COLS].to_numpy())
        integrate(dt, lla, vel, mat, theta, dv, 0, False)
        return lla

    m, lla = timed(run, repeats, block=_noop)
    m.update(setup_s=setup_s, horizon_s=s.h["short_s"],
             final_horizontal_error_m=_final_error_m(lla[-1, 0], lla[-1, 1], true))  # fmt: skip
    return _rate(m, n, "IMU samples")


def case_mechanize(s: Setup, repeats: int) -> dict:
    import jax

    from rotopt.rotations import dcm_to_quat
    from rotopt.strapdown import mechanize

    r, setup_s = s.readings()
    n = r.dtheta_rad.shape[0] // 2
    pairs = (r.dtheta_rad.reshape(n, 2, 3), r.dvel_mps.reshape(n, 2, 3), r.true_lat_lon_h[1::2, 2],
             r.true_v_n_mps[1::2, 2])  # fmt: skip
    q0 = dcm_to_quat(s.base.attitude_cbn(0.0) @ s.law(0.0).C_sb)
    carry0 = (q0, s.base.velocity_enu_mps(0.0), s.base.initial_position)
    interval_s = 2.0 / IMU_RATE_HZ

    @jax.jit
    def run(pairs):
        def step(c, x):
            a, u, h, v_u = x
            return mechanize(*c, (a[0], u[0]), (a[1], u[1]), interval_s, "held", h, v_u), None

        return jax.lax.scan(step, carry0, pairs)[0][2]

    m, pos = timed(lambda: run(pairs), repeats)
    final = _final_error_m(*np.degrees(np.asarray(pos)[:2]), np.asarray(r.true_lat_lon_h[-1]))
    m.update(setup_s=setup_s, horizon_s=s.h["short_s"], final_horizontal_error_m=final)
    return _rate(m, 2 * n, "IMU samples")


CASE_FUNCTIONS = {name: globals()[f"case_{name}"] for name in CASES}
DESCRIPTIONS = {
    "law": "the law's gimbal states on propagate's stage points",
    "propagate": "rotopt.propagate, 10 Hz",
    "propagate_sampled": "the same on the law sampled on its grid (states read, as the reference does)",
    "propagate_gradient": "its gradient in the law's parameters",
    "covariance": "rotopt.covariance, navigation grade, 1 s, every term",
    "covariance_gradient": "its gradient in the law's parameters",
    "filter": "kalman.covariance_channel, 30 states, 1 s",
    "filter_gradient": "its gradient in the law's parameters",
    "batch": f"{N_LAWS} laws, vmap-ed propagate, 1 s",
    "batch_single": "one law, the same propagate, 1 s",
    "simulate": "strapdown.simulate (truth + mechanization), 100 Hz",
    "mechanize": "strapdown.mechanize alone, scanned over the samples, 100 Hz",
    "numpy_propagate": "NumPy reference propagate, 10 Hz",
    "numpy_covariance": "NumPy reference covariance, 1 s",
    "pyins_propagate_errors": "pyins error_model.propagate_errors, 10 Hz",
    "pyins_integrator": "pyins Integrator (public, pandas), 100 Hz",
    "pyins_kernel": "pyins numba integrate kernel, 100 Hz",
}


# --- workers, assembly, table -----------------------------------------------------------------------
class Worker:
    """One case in a fresh process (this file with ``--worker``), its result read from the last
    line of its stdout (output in temporary files: no pipe to fill)."""

    def __init__(self, name: str, hours: float, quick: bool, repeats: int):
        import rotopt

        root = str(Path(rotopt.__file__).resolve().parents[1])
        path = os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", name, "--hours", repr(hours),
               "--repeats", str(repeats)] + (["--quick"] if quick else [])  # fmt: skip
        self.name = name
        self.out, self.err = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
        self.proc = subprocess.Popen(cmd, stdout=self.out, stderr=self.err, text=True,
                                     env={**os.environ, "PYTHONPATH": path})  # fmt: skip

    def result(self) -> dict:
        code = self.proc.wait()
        self.out.seek(0)
        self.err.seek(0)
        out, err = self.out.read(), self.err.read()
        self.out.close()
        self.err.close()
        if code != 0:
            tail = " | ".join(err.strip().splitlines()[-3:])
            raise RuntimeError(f"bench worker {self.name} failed (exit {code}): {tail}")
        return json.loads(out.strip().splitlines()[-1])


def _worker_main(name: str, hours: float, quick: bool, repeats: int) -> None:
    import rotopt  # noqa: F401 (float64)

    setup = Setup(hours, quick)
    baseline, _ = _peak_rss_mb()
    result = CASE_FUNCTIONS[name](setup, repeats)
    peak, how = _peak_rss_mb()
    result.update(peak_rss_mb=peak, baseline_rss_mb=baseline, memory=how)
    print(json.dumps(result))


def _ratios(cases: dict) -> dict:
    out = {}
    for name, (num, den, quantity, target, kind) in TARGETS.items():
        if num not in cases or den not in cases:
            continue
        q_num, q_den = (quantity, quantity) if isinstance(quantity, str) else quantity
        value = cases[num][q_num] / cases[den][q_den]
        of = f"{num} / {den} ({quantity})" if q_num == q_den else f"{num}: {q_num} / {q_den}"
        row = {"value": value, "of": of, "target": target, "kind": kind}
        if target is not None:
            row["met"] = bool(value >= target if kind == "min" else value <= target)
        out[name] = row
    if "covariance" in cases:
        c = cases["covariance"]
        run_24h = c["run_s"] * 86400.0 / (c["steps"] * COVARIANCE_DT_S)
        out["covariance_24h_run_s"] = {"value": run_24h, "of": "covariance run_s scaled to 24 h",
                                       "target": 1.0, "kind": "max", "met": bool(run_24h <= 1.0)}  # fmt: skip
    for name in GRADIENT_CASES:
        if name in cases:
            peak = cases[name]["peak_rss_mb"]
            out[f"{name}_peak_rss_mb"] = {"value": peak, "of": f"{name} peak RSS, MB", "target": 2000.0,
                                          "kind": "max", "met": bool(peak <= 2000.0)}  # fmt: skip
    return out


def _cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else the empty string: XLA's CPU kernels
    run differently fast on different CPUs (docs/performance.md, "session 32")."""
    try:
        with open("/proc/cpuinfo") as info:
            return next((ln.split(":", 1)[1].strip() for ln in info if ln.startswith("model name")), "")
    except OSError:
        return ""


def _machine(load_start) -> dict:
    import jax

    import rotopt

    dev = jax.devices()[0]
    return {
        "date_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "device": f"{dev.platform}: {dev.device_kind}",
        "rotopt": rotopt.__version__,
        "load_average_start": load_start,
        "load_average_end": list(os.getloadavg()),
    }


def _fmt(x, digits=3):
    if x is None:
        return "–"
    if abs(x) >= 1e3:
        return f"{x:,.0f}"
    return f"{x:.{digits}g}"


def markdown(result: dict) -> str:
    h = result["config"]
    lines = [
        f"rotopt bench: {LAW}, fixed base {LAT_DEG:g}° N; long horizon {h['long_s'] / 3600:.3g} h, short "
        f"{h['short_s'] / 3600:.3g} h{' (--quick: not a measurement)' if h['quick'] else ''}; "
        f"JAX {result['machine']['jax']} on {result['machine']['device']}, "
        f"{result['machine']['cpu_count']} CPUs ({result['machine']['cpu_model'] or 'model unknown'}), load "
        f"{result['machine']['load_average_start'][0]:.1f} → {result['machine']['load_average_end'][0]:.1f}; "
        f"XLA_FLAGS={result['machine']['xla_flags'] or '(none)'}",
        f"float64 matmul peak ({result['matmul']['n']}²): {result['matmul']['gflops']:.1f} GFLOP/s",
        "",
        "| case | what | horizon, h | first call, s | compile, s | run (best), s | rate | unit/s | GFLOP/s "
        "| of peak | peak RSS, MB | final error, m |",
        "|---|---|--:|--:|--:|--:|--:|---|--:|--:|--:|--:|",
    ]
    for name, c in result["cases"].items():
        horizon = c.get("horizon_s", h["long_s"]) / 3600.0
        frac = c.get("peak_fraction")
        final = c.get("final_horizontal_error_m", c.get("final_horizontal_rms_m"))
        cells = [name, DESCRIPTIONS[name], f"{horizon:.3g}", _fmt(c["first_call_s"]), _fmt(c["compile_s"]),
                 _fmt(c["run_s"]), _fmt(c["steps_per_s"]), c["unit"], _fmt(c.get("gflops")),
                 "–" if frac is None else f"{100 * frac:.2g} %", _fmt(c.get("peak_rss_mb"), 4),
                 _fmt(final, 6)]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Rates per second of run time (best of the repeats; compile = first call minus that). GFLOP/s "
        "counts the linear recursion only (see the docstring of experiments/bench.py); peak RSS is the "
        "gradient worker's peak resident set, runtime and compilation included. Final error: horizontal, "
        "m, at the case's own horizon (covariance: RMS) - the engines fed the same case agree.",
    ]
    lines += ["", "| ratio | of | value | target | met |", "|---|---|--:|--:|---|"]
    for name, r in result["ratios"].items():
        target = "–" if r["target"] is None else ("≥ " if r["kind"] == "min" else "≤ ") + _fmt(r["target"])
        met = {True: "yes", False: "**no**"}.get(r.get("met"), "–")
        lines.append(f"| {name} | {r['of']} | {_fmt(r['value'])} | {target} | {met} |")
    return "\n".join(lines) + "\n"


def run_benchmark(hours: float, quick: bool, out: Path, repeats: int = 3, cases=CASES) -> dict:
    """Run the cases, print the table, write ``out/bench.json`` and ``out/bench.md``."""
    from tqdm import tqdm

    from rotopt import files
    from rotopt.cli.limits import output_folder

    out = output_folder(out)
    load_start = list(os.getloadavg())
    setup = Setup(hours, quick)
    peak = matmul_peak(repeats, 512 if quick else N_MATMUL)
    results = {}
    # --quick (a test of the machinery, not a measurement) runs the gradient workers beside the
    # other cases, and collects them last.
    early = {n: Worker(n, hours, quick, repeats) for n in cases if quick and n in GRADIENT_CASES}
    order = [n for n in cases if n not in early] + list(early)
    with tqdm(order, desc="bench", unit="case", file=sys.stderr, dynamic_ncols=True) as bar:
        for name in bar:
            bar.set_postfix_str(name)
            if name in GRADIENT_CASES:
                r = (early.get(name) or Worker(name, hours, quick, repeats)).result()
            else:
                r = CASE_FUNCTIONS[name](setup, repeats)
            if "gflops" in r:
                r["peak_fraction"] = r["gflops"] / peak["gflops"]
            results[name] = r
            tqdm.write(f"bench: {name}: {r['run_s']:.3g} s run, {r['compile_s']:.3g} s compile, "
                       f"{r['steps_per_s']:,.0f} {r['unit']}/s", file=sys.stderr)  # fmt: skip
    result = {
        "config": {
            **setup.h,
            "hours": hours,
            "quick": quick,
            "repeats": repeats,
            "law": LAW,
            "lat_deg": LAT_DEG,
            "save_dt_s": setup.save_long,
            "n_laws": N_LAWS,
            "imu_rate_hz": IMU_RATE_HZ,
        },  # fmt: skip
        "machine": _machine(load_start),
        "matmul": peak,
        "cases": {n: results[n] for n in cases},
        "ratios": _ratios(results),
    }
    table = markdown(result)
    files.write_json(out / "bench.json", result)
    files.write_text(out / "bench.md", table)
    print(table, end="")
    return result


def run(args) -> int:
    """The ``rotopt bench`` entry point (parsed options of :func:`add_arguments`)."""
    check_args(args)
    run_benchmark(args.hours, args.quick, args.out, args.repeats, tuple(args.cases))
    return 0


def main(argv=None) -> int:
    from rotopt.cli.common import Parser

    parser = Parser(prog="bench", description=__doc__.splitlines()[0])
    add_arguments(parser)
    parser.add_argument("--worker", choices=CASES, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        _worker_main(args.worker, args.hours, args.quick, args.repeats)
        return 0
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
