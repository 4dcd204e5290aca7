"""What the gyro time delay costs a rotating IMU on the ship, and how flip rate and dwells move it.

On the fixed base the gyro delay term of every library law is a metre or two (``-tau * omegadot``
of the flips alone). On the ship of issue #11 (12 kn, turns at 6 h and 14 h, default sea state)
it is the largest law-dependent term: ``2axis-16pos`` 1316 m, ``2axis-designed-ship`` 399 m,
while ``none`` gets 15.5 m. So it is a cost of turning the IMU while the hull rolls and pitches.
A mechanism that fits the measurements: the gyros see ``omegadot_s`` of ``omega_s = C_b^s
omega_ship + omega_bs``, and ``d/dt C_b^s = -[omega_bs x] C_b^s`` puts the gimbal rate times the
sea's angular rate into every flip, which the hull's own oscillation of ``C_b^n`` can rectify;
slower flips, which spend longer turning, raise the term. The script measures it for the
shipped ship design (and any other flip law) at slower peak flip rates and at longer dwells, on
the ship and on the fixed base, with :func:`rotopt.covariance` (every term, 1 s steps, 24 h,
navigation grade, 58 deg N).

Run: ``python experiments/ship_delay.py [--law 2axis-designed-ship] [--hours 24]
[--rates-dps 10,5,2] [--dwell-scales 1,1.5,2,4] [--out DIR]``; writes ``ship_delay.json`` and
prints a table.
"""

import argparse
import sys
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import rotopt
from rotopt import laws
from rotopt.files import write_json
from rotopt.integrate import time_grid
from rotopt.units import DEG

SAVE_DT_S = 600.0
TERMS = ("gyro_delay_s", "gyro_asymmetry")


def ship() -> rotopt.motion.Ship:
    """The ship of issue #11 (as in ``experiments/design_laws.py``)."""
    return rotopt.motion.Ship(lat_deg=58.0, speed_kn=12.0, turns=((21600.0, 60.0), (50400.0, -90.0)))


def verdict(law, prior, motion, floor_m: float, duration_s: float) -> dict:
    """Final expected error, its excess over ``floor_m``, and the delay and asymmetry terms, m."""
    if law.axes:
        law = laws.sample(law, duration_s=duration_s, dt_s=1.0)
    r = rotopt.covariance(law, prior, motion, duration_s=duration_s, dt_s=1.0, save_dt_s=SAVE_DT_S)
    final = float(r.horizontal_rms_m[-1])
    return {"final_m": final, "excess_final_m": float(rotopt.excess_m(final, floor_m)),
            **{f"{t}_final_m": float(r.term_horizontal_rms_m[t][-1]) for t in TERMS}}  # fmt: skip


def run(name: str, rates_dps, dwell_scales, hours: float = 24.0) -> dict:
    prior, duration_s = rotopt.imu.grade("navigation"), hours * 3600.0
    motions = {"ship": ship(), "fixed": rotopt.motion.Stationary(lat_deg=58.0)}
    start = laws.get(name)
    if not isinstance(start, laws.FlipSequence):
        raise ValueError(f"--law: expected a flip law, got {name!r} ({type(start).__name__})")
    floors = {
        k: float(rotopt.invariant_floor(prior, m, gimbal_axes=start.axes, duration_s=duration_s, dt_s=1.0,
                                        save_dt_s=SAVE_DT_S).horizontal_rms_m[-1])
        for k, m in motions.items()
    }  # fmt: skip
    variants = [("rate", r, eqx.tree_at(lambda law: law.flip_rate_rps, start, jnp.asarray(r * DEG)))
                for r in rates_dps]  # fmt: skip
    variants += [("dwell_scale", s, eqx.tree_at(lambda law: law.dwell_s, start, start.dwell_s * s))
                 for s in dwell_scales]  # fmt: skip
    rows = []
    for kind, value, law in variants:
        row = {"vary": kind, "value": value, "cycle_s": float(law.period_s)}
        for k, m in motions.items():
            row[k] = verdict(law, prior, m, floors[k], duration_s)
        rows.append(row)
    none = {k: verdict(laws.get("none"), prior, m, floors[k], duration_s) for k, m in motions.items()}
    return {"law": name, "hours": hours, "floors_final_m": floors, "none": none, "rows": rows}


def format_table(record: dict) -> str:
    lines = [
        f"{record['law']}, {record['hours']:g} h, navigation grade, 58 deg N: final expected error, m",
        "",
        "| variant | cycle, s | ship: excess | ship: delay term | ship: asymmetry term | fixed: excess "
        "| fixed: delay term |",
        "|---|--:|--:|--:|--:|--:|--:|",
    ]
    for r in record["rows"]:
        what = f"{r['value']:g} deg/s peak" if r["vary"] == "rate" else f"dwells x{r['value']:g}"
        s, f = r["ship"], r["fixed"]
        lines.append(f"| {what} | {r['cycle_s']:.0f} | {s['excess_final_m']:.1f} | "
                     f"{s['gyro_delay_s_final_m']:.1f} | {s['gyro_asymmetry_final_m']:.1f} | "
                     f"{f['excess_final_m']:.1f} | {f['gyro_delay_s_final_m']:.1f} |")  # fmt: skip
    n = record["none"]["ship"]
    lines.append(f"\nnone on the ship: delay term {n['gyro_delay_s_final_m']:.1f} m, asymmetry term "
                 f"{n['gyro_asymmetry_final_m']:.1f} m.")  # fmt: skip
    return "\n".join(lines)


def _numbers(text: str, what: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values or not all(np.isfinite(v) and v > 0.0 for v in values):
        print(f"ship_delay: error: {what}: expected comma-separated positive numbers, got {text!r}",
              file=sys.stderr)  # fmt: skip
        raise SystemExit(2)
    return values


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--law", default="2axis-designed-ship", help="library flip law (default: the ship design)")
    p.add_argument("--hours", type=float, default=24.0, help="horizon, h (default 24)")
    p.add_argument("--rates-dps", default="10,5,2", help="peak flip rates to try, deg/s")
    p.add_argument("--dwell-scales", default="1.5,2,4", help="factors on every dwell to try")
    p.add_argument("--out", type=Path, default=Path("rotopt-out") / "ship_delay", help="output folder")
    args = p.parse_args(argv)
    rates, scales = _numbers(args.rates_dps, "--rates-dps"), _numbers(args.dwell_scales, "--dwell-scales")
    why = None if args.law in laws.names() else f"--law: unknown {args.law!r}"
    try:
        time_grid(args.hours * 3600.0, 1.0, SAVE_DT_S)  # the engines' own check of the horizon
    except ValueError as err:
        why = why or f"--hours {args.hours:g}: {err}"
    if why:
        print(f"ship_delay: error: {why}", file=sys.stderr)
        raise SystemExit(2)
    record = run(args.law, rates, scales, hours=args.hours)
    write_json(args.out / "ship_delay.json", record)
    print(format_table(record))
    return record


if __name__ == "__main__":
    main()
