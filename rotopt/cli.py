"""The ``rotopt`` command line.

``rotopt compare`` evaluates library rotation laws for one sensor grade on a fixed base and
writes, into ``--out`` (default ``./rotopt-out/compare/``):

* ``summary.json``: ``{"config": {...}, "laws": [row, ...]}``; each row has ``law``,
  ``description``, ``final_rms_m``, ``final_rms_nmi``, ``rms_nmi_per_h``,
  ``improvement_over_none``, ``sample_final_error_m`` and ``top_terms`` (the three largest
  ``{"term", "rms_m"}`` of :attr:`rotopt.propagate.CovarianceResult.term_horizontal_rms_m`).
* ``summary.md``: the same as a markdown table (also printed to stdout).
* ``position_error.png`` and ``term_budget.png``.
* ``laws/<name>.json``: one cache record per completed law (its ``key`` says what it was
  computed for); a rerun with the same settings loads it instead of recomputing.

The expected error is the exact linear covariance of the grade's prior
(:func:`rotopt.covariance`); the sampled realization is one draw of the prior
(``prior.sample``) plus one noise realization, the same draw (set by ``--seed``) for every law.
"""

import argparse
import json
import math
import sys
import time
from pathlib import Path

import jax
import numpy as np
from tqdm import tqdm

import rotopt
from rotopt import imu, laws, motion, plots, report

SAVE_DT_S = 60.0
BASELINE = "none"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``rotopt: error: ...`` and exit status 2."""

    def error(self, message):
        _fail(message)


def _fail(message: str):
    print(f"rotopt: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def _law_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of law names, got {text!r}")
    return list(dict.fromkeys(names))


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="rotopt", description="Design and compare rotation laws of rotating SINS.")
    parser.add_argument("--version", action="version", version=f"rotopt {rotopt.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    c = sub.add_parser(
        "compare",
        help="compare library rotation laws on a fixed base",
        description="Expected horizontal position error of library rotation laws for one sensor "
        "grade on a fixed base (exact linear covariance), plus one sampled IMU realization. "
        f"The baseline law {BASELINE!r} is always included.",
    )
    c.add_argument("--grade", choices=tuple(imu.GRADES), default="navigation", help="sensor grade prior")
    c.add_argument("--lat-deg", type=float, default=58.0, help="latitude of the base, deg (default 58)")
    c.add_argument("--hours", type=float, default=24.0, help="horizon, h, whole minutes (default 24)")
    c.add_argument("--laws", type=_law_list, default=None,
                   help=f"comma-separated library laws (default all: {','.join(laws.names())})")  # fmt: skip
    c.add_argument("--dt-s", type=float, default=1.0, help="integration step, s (divides 60; default 1)")
    c.add_argument("--out", type=Path, default=Path("rotopt-out/compare"), help="output folder")
    c.add_argument("--seed", type=int, default=0, help="seed of the sampled realization (default 0)")
    c.add_argument("--fresh", action="store_true", help="ignore cached per-law results")
    return parser


def _check_compare(args) -> list[str]:
    if not (math.isfinite(args.lat_deg) and -89.0 <= args.lat_deg <= 89.0):
        _fail(f"--lat-deg: latitude must be within [-89, 89] deg, got {args.lat_deg}")
    if not (math.isfinite(args.hours) and args.hours > 0.0):
        _fail(f"--hours: must be a positive number of hours, got {args.hours}")
    minutes = args.hours * 60.0
    if abs(minutes - round(minutes)) > 1e-9 * max(1.0, minutes):
        _fail(
            f"--hours: must be a whole number of minutes (results are saved every minute), got {args.hours}"
        )
    if not (math.isfinite(args.dt_s) and args.dt_s > 0.0):
        _fail(f"--dt-s: must be a positive number of seconds, got {args.dt_s}")
    steps = SAVE_DT_S / args.dt_s
    if abs(steps - round(steps)) > 1e-9 * steps:
        _fail(f"--dt-s: must divide {SAVE_DT_S:g} s (results are saved every minute), got {args.dt_s}")
    names = list(args.laws or laws.names())
    for name in names:
        laws.get(name)  # raises ValueError naming the valid laws
    if BASELINE not in names:
        names.insert(0, BASELINE)
    return names


def _evaluate(name: str, prior, base, duration_s: float, dt_s: float, seed: int) -> dict:
    """Covariance and one sampled realization of library law ``name``, as plain lists."""
    law = laws.get(name)
    cov = rotopt.covariance(law, prior, base, duration_s=duration_s, dt_s=dt_s, save_dt_s=SAVE_DT_S)
    key_sample, key_noise = jax.random.split(jax.random.key(seed))
    run = rotopt.propagate(law, prior.sample(key_sample), base, duration_s=duration_s, dt_s=dt_s,
                           save_dt_s=SAVE_DT_S, key=key_noise)  # fmt: skip
    rms = np.asarray(cov.horizontal_rms_m)
    sample = np.asarray(run.horizontal_error_m)
    if not (np.all(np.isfinite(rms)) and np.all(np.isfinite(sample))):
        raise ValueError(f"law {name!r}: the propagation diverged (non-finite errors); try a smaller --dt-s")
    return {
        "law": name,
        "description": laws.describe(name),
        "t_s": np.asarray(cov.t_s).tolist(),
        "horizontal_rms_m": rms.tolist(),
        "sample_horizontal_error_m": sample.tolist(),
        "term_final_rms_m": {k: float(v[-1]) for k, v in cov.term_horizontal_rms_m.items()},
    }


def _cached_or_computed(name, config, args, prior, base, duration_s, cache) -> dict:
    """The cached record of law ``name`` if it was computed with the same settings, else a
    fresh one (written to the cache before it is returned)."""
    # Through JSON, so that it compares equal to the key read back from the cache.
    key = json.loads(json.dumps({**config, "law": name, "law_params": laws.defaults(name)}))
    path = cache / f"{name}.json"
    record = None if args.fresh else report.read_json(path)
    if isinstance(record, dict) and record.get("key") == key:
        return record
    t0 = time.perf_counter()
    record = {"key": key, **_evaluate(name, prior, base, duration_s, args.dt_s, args.seed)}
    record["wall_s"] = time.perf_counter() - t0
    report.write_json(path, record)
    return record


def compare(args) -> int:
    names = _check_compare(args)
    prior = imu.grade(args.grade)
    base = motion.Stationary(lat_deg=args.lat_deg)
    duration_s = round(args.hours * 60.0) * 60.0
    config = {
        "grade": args.grade,
        "lat_deg": args.lat_deg,
        "hours": args.hours,
        "dt_s": args.dt_s,
        "save_dt_s": SAVE_DT_S,
        "seed": args.seed,
        "motion": "stationary",
        "vertical": "held",
        "rotopt_version": rotopt.__version__,
    }
    out = Path(args.out)
    cache = out / "laws"
    records = []
    try:
        with tqdm(names, desc="laws", unit="law", file=sys.stderr, dynamic_ncols=True) as bar:
            for name in bar:
                bar.set_postfix_str(name)
                records.append(_cached_or_computed(name, config, args, prior, base, duration_s, cache))
    except KeyboardInterrupt:
        print(f"rotopt: interrupted; {len(records)} completed law(s) are cached in {cache}", file=sys.stderr)
        return 130

    rows = report.summarize(records, args.hours, baseline=BASELINE)
    table = report.markdown_table(rows, args.hours)
    where = f"{args.grade} grade, fixed base at {args.lat_deg:g}° lat, {args.hours:g} h"
    report.write_json(out / "summary.json", {"config": {**config, "laws": names}, "laws": rows})
    report.write_text(out / "summary.md", f"# rotopt compare: {where}\n\n{table}")
    plots.position_error(records, out / "position_error.png", f"Horizontal position error: {where}")
    plots.term_budget(records, out / "term_budget.png", f"Error budget at the final time: {where}")
    print(table, end="")
    print(
        f"rotopt: wrote {out}/summary.json, summary.md, position_error.png, term_budget.png", file=sys.stderr
    )
    return 0


def main(argv=None) -> int:
    """Run the ``rotopt`` command line; returns the exit status (errors exit with status 2)."""
    args = build_parser().parse_args(argv)
    try:
        if args.command == "compare":
            return compare(args)
    except ValueError as err:
        _fail(" ".join(str(err).split()))
    raise AssertionError(f"unhandled command {args.command!r}")


if __name__ == "__main__":
    sys.exit(main())
