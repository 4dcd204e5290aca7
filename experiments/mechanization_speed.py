"""Wall time of the nonlinear mechanization (``rotopt.strapdown.simulate``), with the linear
propagator (``rotopt.propagate`` at 1 s steps) as the reference, in the same process.

Both engines are one jit-compiled scan whose shapes depend on the horizon, so compilation is
not timed on a shorter run: the first call is compilation plus run, a second identical call
is the run alone (``time.perf_counter`` around the call and ``block_until_ready``). Case: one
draw of the navigation-grade prior (seed 0, no noise realization), fixed base at 58 deg N,
height held, errors saved every 60 s.

Run: ``python experiments/mechanization_speed.py [--hours 24] [--imu-rate-hz 100]
[--law 2axis-16pos]``.
"""

import argparse
import time

import jax

import rotopt
from rotopt import laws
from rotopt.strapdown import simulate

SAVE_DT_S = 60.0
LINEAR_DT_S = 1.0


def _timed(run) -> tuple[float, object]:
    t0 = time.perf_counter()
    result = jax.block_until_ready(run())
    return time.perf_counter() - t0, result


def measure(run, steps: int, hours: float) -> dict:
    """First call (compile + run) and second call (run) of ``run``, and the rates they give."""
    first_s, _ = _timed(run)
    run_s, result = _timed(run)
    return {
        "first_call_s": first_s,
        "run_s": run_s,
        "compile_s": first_s - run_s,
        "steps": steps,
        "steps_per_s": steps / run_s,
        "run_24h_s": run_s * 24.0 / hours,
        "final_horizontal_error_m": float(result.horizontal_error_m[-1]),
    }


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=24.0, help="horizon, h, whole minutes (default 24)")
    parser.add_argument("--imu-rate-hz", type=float, default=100.0, help="IMU sample rate, Hz (default 100)")
    parser.add_argument("--law", default="2axis-16pos", help="library law (default 2axis-16pos)")
    args = parser.parse_args(argv)
    duration_s = round(args.hours * 60.0) * 60.0
    law = laws.get(args.law)
    errors = rotopt.imu.grade("navigation").sample(jax.random.key(0))
    base = rotopt.motion.Stationary(lat_deg=58.0)
    print(f"{args.law}, navigation-grade draw, fixed base at 58 deg N, {args.hours:g} h; "
          f"JAX {jax.__version__} on {jax.devices()[0].device_kind}")  # fmt: skip

    nonlinear = measure(
        lambda: simulate(
            law, errors, base, duration_s=duration_s, imu_rate_hz=args.imu_rate_hz, save_dt_s=SAVE_DT_S
        ),  # fmt: skip
        steps=round(duration_s * args.imu_rate_hz),
        hours=args.hours,
    )
    linear = measure(
        lambda: rotopt.propagate(
            law, errors, base, duration_s=duration_s, dt_s=LINEAR_DT_S, save_dt_s=SAVE_DT_S
        ),  # fmt: skip
        steps=round(duration_s / LINEAR_DT_S),
        hours=args.hours,
    )
    rows = (
        (f"nonlinear simulate, {args.imu_rate_hz:g} Hz", "IMU samples", nonlinear),
        (f"linear propagate, dt {LINEAR_DT_S:g} s", "RK4 steps", linear),
    )
    print("| engine | steps | first call (compile + run), s | run, s | compile, s | steps/s | "
          "24 h run, s | final horizontal error, m |")  # fmt: skip
    print("|---|--:|--:|--:|--:|--:|--:|--:|")
    for name, unit, r in rows:
        print(f"| {name} | {r['steps']:,} {unit} | {r['first_call_s']:.1f} | {r['run_s']:.2f} | "
              f"{r['compile_s']:.1f} | {r['steps_per_s']:,.0f} | {r['run_24h_s']:.1f} | "
              f"{r['final_horizontal_error_m']:.1f} |")  # fmt: skip
    ratio = nonlinear["run_s"] / linear["run_s"]
    print(f"nonlinear / linear run time over the same horizon: {ratio:.0f}x; "
          f"{nonlinear['steps_per_s']:,.0f} IMU samples/s")  # fmt: skip
    return {"nonlinear": nonlinear, "linear": linear, "ratio": ratio}


if __name__ == "__main__":
    main()
