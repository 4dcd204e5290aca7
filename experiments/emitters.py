"""XLA's two CPU fusion emitters on rotopt's kernels, compared in one process.

Importing rotopt selects XLA's classic CPU emitters (:func:`rotopt.fusion.use_classic_emitters`).
This script lowers each kernel once and compiles it twice, once with each emitter
(``Lowered.compile({"xla_cpu_use_fusion_emitters": ...})``, which overrides ``XLA_FLAGS`` for that
program), and calls the two programs in turn, so that the machine's drifting speed reaches both
alike. Kernels as in ``rotopt bench`` (``2axis-16pos``, fixed base at 58° N, navigation grade):
``propagate`` 24 h at 10 Hz, ``covariance`` 24 h at 1 s with every term and its gradient (total
only), the filter's covariance channel (30 states) and ``strapdown.simulate`` 1 h at 100 Hz.

    python experiments/emitters.py [--hours 24] [--repeats 5] [--out DIR]

Prints a table and writes ``emitters.json``: per kernel the time to trace and lower it (once),
and per emitter XLA's compile time, every run time, and the output (the two must agree).
"""

import argparse
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import rotopt
from rotopt import files, kalman, laws
from rotopt.strapdown import simulate

EMITTERS = {"classic": False, "newer": True}
"""Label -> the value of XLA's ``xla_cpu_use_fusion_emitters`` option."""


def kernels(hours: float) -> dict:
    """Name -> ``(function of the law's float leaves, those leaves)``."""
    law = laws.get("2axis-16pos")
    params, static = eqx.partition(law, eqx.is_inexact_array)
    base = rotopt.motion.Stationary(lat_deg=58.0)
    prior = rotopt.imu.grade("navigation")
    errors = rotopt.ImuErrors.from_datasheet(gyro_bias_dph=0.01, accel_bias_ug=50.0)
    d = hours * 3600.0

    def propagate(p):
        r = rotopt.propagate(eqx.combine(p, static), errors, base, duration_s=d, dt_s=0.1, save_dt_s=600.0)
        return r.horizontal_error_m[-1]

    def covariance(p):
        return rotopt.covariance(
            eqx.combine(p, static), prior, base, duration_s=d, save_dt_s=600.0
        ).horizontal_rms_m[-1]

    def covariance_total(p):
        r = rotopt.covariance(eqx.combine(p, static), prior, base, duration_s=d, save_dt_s=600.0, terms=False)
        return r.horizontal_rms_m[-1]

    def covariance_gradient(p):
        return jnp.stack([jnp.sum(g) for g in jax.tree.leaves(jax.grad(covariance_total)(p))])

    model = kalman.CalibrationModel(
        law, base, prior, fields=kalman.STANDARD, reference=kalman.FixedSite(interval_s=10.0)
    )

    def filter_channel(p):
        with_law = eqx.tree_at(lambda m: m.law, model, eqx.combine(p, static))
        r = kalman.covariance_channel(with_law, duration_s=d, dt_s=1.0, save_dt_s=600.0)
        return jnp.sum(jnp.log(r.sigma_ratio[-1, model.coefficient_index]))

    def nonlinear(p):
        r = simulate(
            eqx.combine(p, static), errors, base, duration_s=min(d, 3600.0), imu_rate_hz=100.0, save_dt_s=60.0
        )
        return r.horizontal_error_m[-1]

    fns = dict(propagate=propagate, covariance=covariance, covariance_gradient=covariance_gradient,
               filter_channel=filter_channel, simulate=nonlinear)  # fmt: skip
    return {name: (fn, params) for name, fn in fns.items()}


def compare(fn, params, repeats: int) -> dict:
    """Lower ``fn`` once, compile it with each emitter (XLA's backend compile, timed), then run
    the two programs in turn ``repeats`` times."""
    t0 = time.perf_counter()
    lowered = jax.jit(fn).lower(params)
    out = {"lower_s": time.perf_counter() - t0}
    for label, value in EMITTERS.items():
        t0 = time.perf_counter()
        compiled = lowered.compile({"xla_cpu_use_fusion_emitters": value})
        out[label] = {"compile_s": time.perf_counter() - t0, "program": compiled, "runs_s": []}
    runs = [out[label] for label in EMITTERS]
    for _ in range(repeats + 1):  # the first call of each is not counted
        for r in runs:
            t0 = time.perf_counter()
            r["value"] = np.asarray(jax.block_until_ready(r["program"](params)))
            r["runs_s"].append(time.perf_counter() - t0)
    for r in runs:
        del r["program"]
        r["runs_s"] = r["runs_s"][1:]
        r["value"] = r["value"].tolist()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=24.0, help="horizon, h (simulate: at most 1 h)")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs of each program")
    ap.add_argument("--out", type=Path, default=Path("rotopt-out/emitters"))
    args = ap.parse_args(argv)
    if not (args.hours > 0.0 and abs(args.hours * 6.0 - round(args.hours * 6.0)) < 1e-9):
        ap.error(f"--hours: a positive whole number of 10 min (the saved spacing), got {args.hours:g}")
    if args.repeats < 1:
        ap.error(f"--repeats: at least 1, got {args.repeats}")
    record = {"hours": args.hours, "repeats": args.repeats, "kernels": {}}
    print(
        "| kernel | lower, s | classic: compile, s | runs, s | newer: compile, s | runs, s |\n"
        "|---|--:|--:|--:|--:|--:|"
    )
    for name, (fn, params) in kernels(args.hours).items():
        r = compare(fn, params, args.repeats)
        record["kernels"][name] = r
        cells = [
            f"{r[e]['compile_s']:.2f} | {min(r[e]['runs_s']):.3f}-{max(r[e]['runs_s']):.3f}" for e in EMITTERS
        ]
        print(f"| {name} | {r['lower_s']:.2f} | {' | '.join(cells)} |", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    files.write_json(args.out / "emitters.json", record)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
