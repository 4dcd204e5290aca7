"""The ship criterion against the covariance on the ship, over random phases of its sea.

``rotopt.objectives.CycleResponse.on_ship(prior, ship, ...)`` predicts a law's deterministic
error on a ship from one cycle of the law at rest (about 1 s a law, 24 h): the fixed-base cycle
response, plus the sea's rectified terms (the gyro delays' drift, the asymmetry's ``k E|omega|``),
plus the part of the forcing linear in each of the sea's yaw, pitch and roll sinusoids (the
products of the gimbal's rate and the hull's in every flip: zero mean over the sea's phase, not
zero variance) with its square averaged over a uniform phase, plus the ship's legs between
turns (course, speed, the latitude at each leg's middle) and each turn's kick.

The covariance on the ship (``rotopt.covariance``, RK4 at 1 s along the full kinematics) depends
on where the flips fall in the sea's phases, so the criterion is compared with its RMS over
``--phases`` sea states with random phases (seeded), and with the issue's own phases; both with
the prior's deterministic coefficients only (noise is the same for every law and not in the
criterion). Navigation grade, the ship of issue #11 (12 kn, turns at 6 h and 14 h), 24 h.

Run: ``python experiments/ship_criterion.py [--laws 2axis-16pos,...] [--hours 24] [--phases 8]
[--out DIR]``; writes ``ship_criterion.json`` and prints the table (about 3 min a law on 2 cores).
"""

import argparse
import sys
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import rotopt
from rotopt import laws
from rotopt import objectives as ob
from rotopt.files import write_json

LAWS = ("2axis-16pos", "2axis-8pos", "2axis-5min", "2axis-designed-nav", "2axis-designed-ship")
TURNS = ((21600.0, 60.0), (50400.0, -90.0))


def issue_ship() -> rotopt.motion.Ship:
    return rotopt.motion.Ship(lat_deg=58.0, speed_kn=12.0, turns=TURNS)


def compare(names, hours: float = 24.0, phases: int = 8, seed: int = 7) -> dict:
    """For each law: the criterion at rest, with the hull's rectified terms only, and on the ship
    (``on_ship``), final value, m; the covariance on the issue's ship and at ``phases`` random
    sea phases, final value, m (deterministic coefficients)."""
    prior = rotopt.imu.grade("navigation")
    clean = rotopt.ImuPrior(name=f"{prior.name}, deterministic", std=prior.std.without_noise())
    ship, duration = issue_ship(), hours * 3600.0
    rest = rotopt.motion.Stationary(lat_deg=58.0)
    hull = ob.hull_rate_covariance(ship)
    rng = np.random.default_rng(seed)
    seas = [eqx.tree_at(lambda m: m.phase_rad, ship, jnp.asarray(rng.uniform(0.0, 2.0 * np.pi, 3)))
            for _ in range(phases)]  # fmt: skip
    out = {}
    for name in names:
        law = laws.get(name)
        kw = dict(duration_s=duration, statistic="final", n_samples=ob.samples_for(law))
        criteria = {"rest": ob.CycleResponse(clean, rest, **kw),
                    "hull": ob.CycleResponse(clean, rest, hull_rate_cov_rps2=hull, **kw),
                    "ship": ob.CycleResponse.on_ship(clean, ship, **kw)}  # fmt: skip
        row = {k: float(eqx.filter_jit(c)(law)) for k, c in criteria.items()}
        sampled = laws.sample(law, duration_s=duration, dt_s=1.0)

        def final(motion, sampled=sampled):
            r = rotopt.covariance(sampled, clean, motion, duration_s=duration, dt_s=1.0, save_dt_s=600.0,
                                  terms=False)  # fmt: skip
            return float(r.horizontal_rms_m[-1])

        row["issue_ship_m"] = final(ship)
        row["random_phases_m"] = [final(sea) for sea in seas]
        row["random_phases_rms_m"] = float(np.sqrt(np.mean(np.square(row["random_phases_m"]))))
        out[name] = row
        print(f"  {name}: criterion on the ship {row['ship']:.1f} m, covariance RMS over the phases "
              f"{row['random_phases_rms_m']:.1f} m", file=sys.stderr, flush=True)  # fmt: skip
    return {"hours": hours, "phases": phases, "seed": seed, "laws": out}


def format_table(record: dict) -> str:
    lines = [f"Deterministic error on the issue's ship, {record['hours']:g} h, final, m: the criterion "
             f"against the covariance ({record['phases']} random sea phases)", "",
             "| law | at rest | + hull's rectified terms | on_ship | covariance: RMS over the phases "
             "| min | max | issue's phases |", "|---|--:|--:|--:|--:|--:|--:|--:|"]  # fmt: skip
    for name, r in record["laws"].items():
        p = r["random_phases_m"]
        lines.append(f"| {name} | {r['rest']:.1f} | {r['hull']:.1f} | {r['ship']:.1f} | "
                     f"{r['random_phases_rms_m']:.1f} | {min(p):.1f} | {max(p):.1f} | "
                     f"{r['issue_ship_m']:.1f} |")  # fmt: skip
    return "\n".join(lines)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--laws", default=",".join(LAWS), help="library laws, comma-separated")
    p.add_argument("--hours", type=float, default=24.0, help="horizon, h (default 24)")
    p.add_argument("--phases", type=int, default=8, help="random sea phases for the covariance (default 8)")
    p.add_argument("--out", type=Path, default=Path("rotopt-out") / "ship_criterion", help="output folder")
    args = p.parse_args(argv)
    names = [n.strip() for n in args.laws.split(",") if n.strip()]
    unknown = [n for n in names if n not in laws.names()]
    why = f"--laws: unknown {unknown[0]!r}" if unknown else None
    if not names:
        why = why or "--laws: expected at least one library law"
    if not (np.isfinite(args.hours) and 0.0 < args.hours <= 48.0):
        why = why or f"--hours: expected a horizon in (0, 48] h, got {args.hours:g}"
    if args.phases < 1:
        why = why or f"--phases: expected a whole number >= 1, got {args.phases}"
    if why:
        print(f"ship_criterion: error: {why}", file=sys.stderr)
        raise SystemExit(2)
    record = compare(names, hours=args.hours, phases=args.phases)
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "ship_criterion.json", record)
    print(format_table(record))
    return record


if __name__ == "__main__":
    main()
