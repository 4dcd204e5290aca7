"""Reproduce the designed laws that ship in the library (``rotopt.laws.get("2axis-designed-nav")``, ...).

Each design runs the same three stages, navigation grade, fixed base at 58 deg N, 24 h
(``--verdict-on ship`` then judges the law on the ship of issue #11 as well):

1. **Start** from a law built from the physics (see ``START`` below): for the dual-axis chain
   (outer gimbal about body x, inner about sensor z), all 16 positions of the 90 deg lattice,
   the 8 with the outer gimbal at 90/270 deg (a horizontal sensor axis vertical) dwelling twice
   as long as the 8 at 0/180 deg. Then the vertical spends a third of the time along each
   sensor axis, both ways, which is what averages out the traceless part of the g-sensitivity
   matrix (``G`` acts on gravity: ``C G C^T g`` averages to ``tr(G)/3 g`` only if the
   vertical's direction in sensor axes has second moment ``I/3``; the chain never points
   sensor z along body x, so 90 deg lattices with equal dwells cannot do it). The inner gimbal
   sweeps the four azimuths at each outer angle, alternating its direction, so that the
   scale-factor kicks of its turns cancel in the navigation frame; the cycle is followed by its
   mirror (both gimbals back the other way), so neither gimbal winds up.
2. **Anneal** (``rotopt.optimize.anneal``): the step template's angles on the 90 deg lattice and
   each step's dwell among a few values, minimizing ``rotopt.objectives.CycleResponse`` (the
   deterministic error of every coefficient, propagated exactly from one cycle's forcing;
   ~20 ms a law) with ``statistic="both"`` (RMS over the horizon and final value together, so
   that a design cannot trade a large error over the day for a small one at its end).
3. **Verdict** with the full covariance (``rotopt.covariance``, every term, noise included,
   1 s steps: 2 s steps alias the 2 s raised-cosine ramps and overstate the gyro-delay term),
   against the law-invariant floor of the gimbal set and the library laws, and the gimbal
   limits (10 deg/s, 10 deg/s^2, dwell >= 10 s).

Run: ``python experiments/design_laws.py 2axis-designed-nav [--iterations 400] [--out PATH]``,
or ``python experiments/design_laws.py 2axis-designed-nav --verdict-on ship`` for the verdict of
the shipped law (and the laws it is compared with) on the ship alone;
by default it writes ``rotopt/laws/designed/NAME.json`` (the law file, ``rotopt.laws.save``,
plus a ``"design"`` block: the command, the settings and the measured values).
"""

import argparse
import json
import sys
import time
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import rotopt
from rotopt import laws
from rotopt import objectives as ob
from rotopt import optimize as opt
from rotopt.files import write_json
from rotopt.units import DEG

HERE = Path(__file__).resolve().parent
DESIGNED = HERE.parent / "rotopt" / "laws" / "designed"
HOURS = 24.0
LAT_DEG = 58.0
MOTIONS = {
    "fixed": lambda: rotopt.motion.Stationary(lat_deg=LAT_DEG),
    # the ship of issue #11: 12 kn, a 60 deg turn at 6 h and a -90 deg turn at 14 h, default sea state
    "ship": lambda: rotopt.motion.Ship(
        lat_deg=LAT_DEG, speed_kn=12.0, turns=((21600.0, 60.0), (50400.0, -90.0))
    ),
}


def _flips(axes, moves, dwell_s) -> laws.FlipSequence:
    return laws.FlipSequence(axes=axes, step_axes=tuple(k for k, _ in moves),
                             step_angles_rad=jnp.asarray([a for _, a in moves], dtype=float) * DEG,
                             dwell_s=jnp.asarray(dwell_s, dtype=float), flip_rate_rps=jnp.asarray(10.0 * DEG),
                             ramp_s=jnp.asarray(2.0))  # fmt: skip


def dual_axis_start(dwell_s: float = 40.0) -> laws.FlipSequence:
    """The 16-position tour and its mirror (module docstring, stage 1): 32 flips."""

    def tour(outer_sign, inner_signs):
        moves = []
        for inner_sign in inner_signs:
            moves += [(1, 90 * inner_sign)] * 3 + [(0, 90 * outer_sign)]
        return moves

    # The mirror turns the inner gimbal the other way too: its sweeps' misalignment kicks then
    # cancel those of the first half (CycleResponse, "both": 990 m against 1014 m).
    moves = tour(1, (1, -1, 1, -1)) + tour(-1, (-1, 1, -1, 1))
    dwell, outer = [], 0
    for k, a in moves:
        dwell.append(2.0 * dwell_s if outer % 180 == 90 else dwell_s)
        if k == 0:
            outer = (outer + a) % 360
    return _flips(("x", "z"), moves, dwell)


def single_axis_start(dwell_s: float = 60.0) -> laws.FlipSequence:
    """``1axis-4pos`` twice over (8 azimuth flips), 60 s dwells."""
    base = laws.get("1axis-4pos", dwell_s=dwell_s)
    moves = [(0, round(float(a) / DEG)) for a in np.asarray(base.step_angles_rad)] * 2
    return _flips(("z",), moves, [dwell_s] * len(moves))


DESIGNS = {
    "2axis-designed-nav": dict(
        description="rotopt design, dual axis, fixed base: 16 lattice positions, 2:1 dwells, annealed",
        motion="fixed",
        start=dual_axis_start,
        gimbal_axes=("x", "z"),
        seed=5,
        iterations=400,
        population=32,
        dwell_choices_s=(20.0, 40.0, 60.0, 80.0, 100.0),
        compare=("2axis-5min", "2axis-16pos", "2axis-16pos-improved", "2axis-8pos", "2axis-calib"),
    ),
    "1axis-designed-nav": dict(
        description="rotopt design, azimuth axis, fixed base: 8 flips annealed from 1axis-4pos",
        motion="fixed",
        start=single_axis_start,
        gimbal_axes=("z",),
        seed=7,
        iterations=300,
        population=32,
        dwell_choices_s=(10.0, 20.0, 40.0, 60.0, 120.0, 240.0),
        compare=("1axis-4pos", "1axis-reversal", "1axis-continuous"),
    ),
}


def floor_of(prior, base, gimbal_axes, duration_s: float) -> tuple[float, float]:
    """``(rms, final)`` of the law-invariant floor of ``gimbal_axes`` (1 s steps), m."""
    nav = ob.Navigation(prior, base, duration_s=duration_s, dt_s=1.0, save_dt_s=600.0).with_floor(gimbal_axes)
    return tuple(float(x) for x in nav.floor_m)


def verdict(law, prior, base, floor, duration_s: float) -> dict:
    """Final and RMS-over-horizon expected error (every term, 1 s steps), their excess over
    ``floor`` (:func:`floor_of`), and the five largest terms at the end, m."""
    r = rotopt.covariance(law, prior, base, duration_s=duration_s, dt_s=1.0, save_dt_s=600.0)
    h = np.asarray(r.horizontal_rms_m)
    rms, final = float(np.sqrt(np.mean(h**2))), float(h[-1])
    floor_rms, floor_final = floor
    terms = {k: float(v[-1]) for k, v in r.term_horizontal_rms_m.items()}
    return {
        "final_m": final, "rms_m": rms, "floor_final_m": floor_final, "floor_rms_m": floor_rms,
        "excess_final_m": float(rotopt.excess_m(final, floor_final)),
        "excess_rms_m": float(rotopt.excess_m(rms, floor_rms)),
        "period_s": float(law.period_s) if np.isfinite(float(law.period_s)) else None,
        "largest_terms_final_m": dict(sorted(terms.items(), key=lambda kv: -kv[1])[:6]),
    }  # fmt: skip


def design(name: str, iterations: int | None = None, progress: bool = True) -> dict:
    """Run stages 1-3 for ``name``; returns ``{"law": FlipSequence, "design": {...}}``."""
    spec = DESIGNS[name]
    prior = rotopt.imu.grade("navigation")
    base = MOTIONS[spec["motion"]]()
    duration_s = HOURS * 3600.0
    start = spec["start"]()
    crit = ob.CycleResponse(prior, base, duration_s=duration_s, n_samples=2048, statistic="both")
    iterations = spec["iterations"] if iterations is None else iterations
    t0 = time.perf_counter()

    def report(it, best, _law):
        if progress and (it % 20 == 0 or it == iterations - 1):
            print(f"  anneal {it + 1}/{iterations}: best {best:.1f} m ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)  # fmt: skip

    r = opt.anneal(crit, start, iterations=iterations, population=spec["population"], seed=spec["seed"],
                   dwell_choices_s=spec["dwell_choices_s"], temperature=0.02, cooling=0.99,
                   callback=report)  # fmt: skip
    search_s = time.perf_counter() - t0
    law = laws.compact(r.law)
    limits = laws.GimbalLimits().check(law)
    t1 = time.perf_counter()
    floor = floor_of(prior, base, spec["gimbal_axes"], duration_s)
    measured = {"designed": verdict(law, prior, base, floor, duration_s)}
    for other in spec["compare"]:
        measured[other] = verdict(laws.get(other), prior, base, floor, duration_s)
    f = eqx.filter_jit(crit)
    return {
        "law": law,
        "design": {
            "name": name,
            "description": spec["description"],
            "command": f"python experiments/design_laws.py {name}",
            "conditions": f"navigation grade, {spec['motion']} at {LAT_DEG} deg N, {HOURS:g} h, "
                          "rotopt.covariance at 1 s, every term",
            "search": {"method": "rotopt.optimize.anneal, rotopt.objectives.CycleResponse(statistic='both')",
                       "iterations": iterations, "population": spec["population"], "seed": spec["seed"],
                       "dwell_choices_s": list(spec["dwell_choices_s"]),
                       "criterion_start_m": float(f(start)), "criterion_best_m": float(r.loss),
                       "search_s": search_s, "verdict_s": time.perf_counter() - t1},
            "limits_met": bool(limits.met),
            "limits": str(limits),
            "measured": measured,
        },
    }  # fmt: skip


def write(result: dict, path: Path) -> None:
    """The law file (``rotopt.laws.save``) with the ``"design"`` block added."""
    laws.save(result["law"], path)
    doc = json.loads(Path(path).read_text())
    doc["design"] = result["design"]
    write_json(path, doc)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("name", choices=sorted(DESIGNS), help="which designed law")
    p.add_argument("--iterations", type=int, default=None, help="anneal iterations (default: the design's)")
    p.add_argument(
        "--out", type=Path, default=None, help="law file to write (default rotopt/laws/designed/NAME.json)"
    )
    p.add_argument("--verdict-on", choices=sorted(MOTIONS), default=None,
                   help="only judge the shipped law NAME and its comparison laws on this motion")  # fmt: skip
    args = p.parse_args(argv)
    if args.verdict_on is not None:
        spec, motion = DESIGNS[args.name], MOTIONS[args.verdict_on]()
        prior = rotopt.imu.grade("navigation")
        out = {}
        floor = floor_of(prior, motion, spec["gimbal_axes"], HOURS * 3600.0)
        for who in (args.name, *spec["compare"]):
            out[who] = v = verdict(laws.get(who), prior, motion, floor, HOURS * 3600.0)
            print(f"{who:22s} on {args.verdict_on}: final {v['final_m']:7.1f} m "
                  f"(excess {v['excess_final_m']:6.1f})  rms {v['rms_m']:7.1f} m "
                  f"(excess {v['excess_rms_m']:6.1f})", flush=True)  # fmt: skip
        return out
    result = design(args.name, args.iterations)
    d = result["design"]
    print(json.dumps({k: d[k] for k in ("name", "limits_met", "search")}, indent=1))
    for who, v in d["measured"].items():
        print(f"{who:22s} final {v['final_m']:7.1f} m (excess {v['excess_final_m']:6.1f})  "
              f"rms {v['rms_m']:7.1f} m (excess {v['excess_rms_m']:6.1f})  "
              f"period {v['period_s']} s")  # fmt: skip
    write(result, args.out or DESIGNED / f"{args.name}.json")
    return result


if __name__ == "__main__":
    main()
