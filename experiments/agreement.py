"""Nonlinear mechanization vs linear propagator, per law, motion and error term.

Prints, for each case, the peak horizontal position error of the linear propagator and the
largest difference of the nonlinear simulation from it, as a percentage of that peak. The
issue's acceptance bar is 2 % over at least 4 h (the defaults); tests/test_strapdown.py runs
the same cases on a shorter horizon in CI.

    python experiments/agreement.py --hours 4 --imu-rate-hz 100
"""

import argparse
import json
import sys
import time

import jax
import numpy as np

import rotopt
from rotopt.strapdown import simulate

sys.path.insert(0, "tests")
from test_strapdown import MOTIONS, TERMS  # noqa: E402  (one definition of the cases)

LAWS = (
    "none",
    "1axis-continuous",
    "1axis-reversal",
    "1axis-4pos",
    "2axis-16pos",
    "2axis-5min",
    "2axis-continuous",
)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=4.0, help="horizon, h (default 4)")
    parser.add_argument("--imu-rate-hz", type=float, default=100.0, help="IMU rate, Hz (default 100)")
    parser.add_argument("--laws", default=",".join(LAWS), help="comma-separated library laws")
    parser.add_argument("--json", default=None, help="also write the rows to this JSON file")
    args = parser.parse_args(argv)
    duration = args.hours * 3600.0
    batch = jax.tree.map(
        lambda *a: np.stack(a), *[rotopt.ImuErrors.from_datasheet(**kw) for kw in TERMS.values()]
    )
    rows = []
    print(f"{'law':22s} {'motion':6s} {'term':13s} {'peak, m':>10s} {'max diff, m':>12s} {'diff/peak':>10s}")
    for name in args.laws.split(","):
        law = rotopt.laws.get(name)
        for where, m in MOTIONS.items():
            t0 = time.perf_counter()
            nonlinear = jax.vmap(
                lambda e, law=law, m=m: (
                    simulate(law, e, m, duration_s=duration, imu_rate_hz=args.imu_rate_hz).position_error_m
                )
            )(batch)
            linear = jax.vmap(
                lambda e, law=law, m=m: (
                    rotopt.propagate(
                        law, e, m, duration_s=duration, dt_s=0.5, save_dt_s=60.0
                    ).position_error_m
                )
            )(batch)
            wall = time.perf_counter() - t0
            for i, term in enumerate(TERMS):
                peak = float(np.max(np.abs(linear[i][:, :2])))
                diff = float(np.max(np.abs(nonlinear[i][:, :2] - linear[i][:, :2])))
                rows.append(dict(law=name, motion=where, term=term, peak_m=peak, max_diff_m=diff))
                ratio = f"{100 * diff / peak:9.3f}%" if peak > 0.0 else "   (no effect)"
                print(f"{name:22s} {where:6s} {term:13s} {peak:10.3f} {diff:12.4f} {ratio}", flush=True)
            print(f"  ({wall:.0f} s for {len(TERMS)} terms)", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return rows


if __name__ == "__main__":
    main()
