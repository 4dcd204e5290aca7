"""What the gyro time delay costs a rotating IMU on the ship, why, and how flip rate and dwells move it.

On the fixed base the gyro delay term of every library law is a metre or two (``-tau * omegadot``
of the flips alone). On the ship of issue #11 (12 kn, turns at 6 h and 14 h, default sea state)
it is the largest law-dependent term: ``2axis-16pos`` 1316 m, the ship design of 2026-12-23
(:data:`FIRST_SHIP_DESIGN`, the default ``--law``) 399 m, while ``none`` gets 15.5 m. So it is a
cost of turning the IMU while the hull rolls and pitches; half turns cancel most of it (a flip's
rectified drift goes as ``sin 2 theta`` of its angle), as the library's ``2axis-designed-ship``
does (169.3 m).

The mechanism. With ``dw^s = -D omegadot^s`` (``D = diag(tau)``) the attitude error
``dphi/dt = -C_s^n dw^s`` integrates by parts exactly to
``phi = [C_s^n D omega^s] - int C_s^n (omega_ns^s x D omega^s) dt``: a lag plus a rectified
drift. A delay common to the three gyros (``D = tau I``) leaves only the lag, since ``omega x
omega = 0``, and on the ship the lag of the hull's own rates costs every law the same (2 h,
``propagate``: 38.3 m for the ship design, 38.4 m for ``none``); the gyros' differences drift, and
that part depends on the law (105.1 m against 42.0 m). Averaged over the sea's oscillation, with
``Sigma = E[omega_nb^b omega_nb^b^T]`` the hull's rate covariance in body axes and ``c_i`` sensor
axis ``i`` in body axes, the drift rate of gyro ``i``'s delay is ``-tau_i C_b^n (Sigma c_i) x c_i``:
zero while every sensor axis lies along a principal axis of ``Sigma`` (the 90 deg lattice of the
flip laws), non-zero while a flip turns the axes between them, so it grows with the time spent
mid-flip (slower flips) and with the square of the sea's amplitude. :func:`sea_averaged_drifts`
computes it from the law and ``Sigma`` alone (:func:`rotopt.objectives.hull_rectification`, what
:class:`rotopt.objectives.CycleResponse` adds on a ship); :func:`delay_drift_parts` integrates the exact
integrand along the full kinematics, split into gimbal x hull and hull x hull products, to check
it; :func:`motion_attribution` takes the ship's motion apart (roll, pitch, yaw, turns).

The script measures the delay term for that design (or any other flip law) at
slower peak flip rates and at longer dwells, on the ship and on the fixed base, with
:func:`rotopt.covariance` (every term, 1 s steps, 24 h, navigation grade, 58 deg N), the sea-averaged
drift of each variant, and the attribution.

Run: ``python experiments/ship_delay.py [--law NAME|FILE.json] [--hours 24]
[--rates-dps 10,5,2] [--dwell-scales 1,1.5,2,4] [--check-laws 2axis-16pos,...]
[--anneal criterion --anneal drifts] [--anneal-iterations 60] [--out DIR]``; writes
``ship_delay.json`` (and each anneal's law, ``anneal_KIND.json``) and prints the tables (5 min on
2 cores, about 4 min more per anneal).
"""

import argparse
import sys
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import rotopt
from rotopt import laws, states
from rotopt import objectives as ob
from rotopt.files import write_json
from rotopt.integrate import time_grid
from rotopt.kinematics import kinematics
from rotopt.units import ARCSEC_PER_RAD, DEG

SAVE_DT_S = 600.0
TERMS = ("gyro_delay_s", "gyro_asymmetry")
DRIFT_DT_S = 0.25  # the drift quadratures' step, s: resolves a 10 deg/s flip's 2 s ramps and the sea
TURNS = ((21600.0, 60.0), (50400.0, -90.0))
# The ship's motion taken apart: Ship keywords over the issue's ship.
ATTRIBUTION = {
    "issue ship": {},
    "no turns": {"turns": ()},
    "turns only (calm sea)": {"yaw_amp_deg": 0.0, "pitch_amp_deg": 0.0, "roll_amp_deg": 0.0},
    "roll only": {"turns": (), "yaw_amp_deg": 0.0, "pitch_amp_deg": 0.0},
    "roll only, half amplitude": {"turns": (), "yaw_amp_deg": 0.0, "pitch_amp_deg": 0.0, "roll_amp_deg": 2.5},
    "pitch only": {"turns": (), "yaw_amp_deg": 0.0, "roll_amp_deg": 0.0},
    "yaw only": {"turns": (), "pitch_amp_deg": 0.0, "roll_amp_deg": 0.0},
}


def ship(**changes) -> rotopt.motion.Ship:
    """The ship of issue #11 (as in ``experiments/design_laws.py``), with ``changes`` to its
    :class:`rotopt.motion.Ship` keywords."""
    return rotopt.motion.Ship(**{"lat_deg": 58.0, "speed_kn": 12.0, "turns": TURNS, **changes})


@eqx.filter_jit
def _mapped(rate, t, batch_size: int = 8192):
    """``rate`` at every time of ``t``, stacked, as one compiled program: run eagerly, the
    mapped kinematics compile and dispatch primitive by primitive (several seconds a call)."""
    return jax.lax.map(rate, t, batch_size=batch_size)


def _cumulative(values, dt_s):
    """Trapezoidal running integral along the first axis, starting at zero."""
    steps = 0.5 * (values[1:] + values[:-1]) * dt_s
    return np.concatenate([np.zeros((1,) + values.shape[1:]), np.cumsum(np.asarray(steps), axis=0)])


def _drift_rates(law, rest, sigma, t):
    """``(2, 3, 3)``: the sea-averaged attitude drift rates of a unit delay and a unit asymmetry
    of each gyro (row: gyro, ENU) at time ``t`` of ``law`` at ``rest``."""
    lat, _, h = rest.initial_position
    k = kinematics(rest, law, t, lat, h)
    g = ob.hull_rectification(k, sigma)[states.ATT]
    at_rest = -k.C_sn * jnp.abs(k.omega_s_rps)[None, :]  # the asymmetry's |omega| at rest
    delay, asym = rotopt.coefficients.columns("gyro_delay_s"), rotopt.coefficients.columns("gyro_asymmetry")
    return jnp.stack([g[:, delay].T, (g[:, asym] + at_rest).T])


def sea_averaged_drifts(law, lat_deg: float, sigma, duration_s: float, dt_s: float = DRIFT_DT_S):
    """``(t_s, delay, asymmetry)``: the sea-averaged attitude drifts of a unit delay and a unit
    scale-factor asymmetry of each gyro, ``(T, 3, 3)`` (row ``i``: gyro ``i``, ENU), rad per s of
    delay and per unit asymmetry, from the law at rest and the hull's rate covariance ``sigma``
    alone (:func:`rotopt.objectives.hull_rectification`, what ``CycleResponse`` adds on a ship):
    ``-int C_b^n (Sigma c_i) x c_i dt`` and ``-int C_b^n c_i E|omega_i| dt``."""
    rest, s = rotopt.motion.Stationary(lat_deg=lat_deg), jnp.asarray(sigma)
    t = jnp.arange(round(duration_s / dt_s) + 1, dtype=float) * dt_s
    g = _cumulative(_mapped(lambda tt: _drift_rates(law, rest, s, tt), t), dt_s)
    return np.asarray(t), g[:, 0], g[:, 1]


@eqx.filter_jit
def day_drifts_arcsec(law, prior, sigma, n_samples: int, lat_deg: float = 58.0):
    """``(delay, asymmetry)``, ``(3, 3)`` each, arcsec: the sea-averaged drifts over a day at the
    cycle's mean rate, for the prior's 1-sigma delay and asymmetry of each gyro (traceable in the
    law: ``n_samples`` midpoints of one cycle)."""
    rest = rotopt.motion.Stationary(lat_deg=lat_deg)
    t = law.period_s * (jnp.arange(n_samples, dtype=float) + 0.5) / n_samples
    mean = jnp.mean(jax.vmap(lambda tt: _drift_rates(law, rest, sigma, tt))(t), axis=0) * 86400.0
    mean = mean * ARCSEC_PER_RAD
    return mean[0] * prior.std.gyro_delay_s[:, None], mean[1] * prior.std.gyro_asymmetry[:, None]


def asymmetry_drift_exact(law, motion, duration_s: float, dt_s: float = DRIFT_DT_S):
    """``(t_s, G)``: ``G_i(t) = -int C_s^n e_i |omega_i^s| dt`` along the full kinematics, the
    exact counterpart of :func:`sea_averaged_drifts`' asymmetry drift."""
    lat, _, h = motion.initial_position

    def rate(t):
        k = kinematics(motion, law, t, lat, h)
        return -(jnp.abs(k.omega_s_rps)[:, None] * k.C_sn.T)

    t = jnp.arange(round(duration_s / dt_s) + 1, dtype=float) * dt_s
    return np.asarray(t), _cumulative(_mapped(rate, t), dt_s)


def delay_drift_parts(law, motion, duration_s: float, dt_s: float = DRIFT_DT_S) -> dict:
    """The exact drift ``-int C_s^n (omega_ns^s x D_i omega^s) dt`` of a unit delay of gyro ``i``
    (``D_i = e_i e_i^T``), ``(T, 3, 3)`` rad per second of delay, ENU, along the full kinematics,
    split by ``omega^s = omega_g + omega_v`` (gimbal rate, and the hull's inertial rate) into
    ``"gimbal_x_hull"``, ``"hull_x_hull"``, ``"gimbal_x_gimbal"`` and ``"navigation_rate"`` (the
    ``omega_in`` part of ``omega_ns``); ``"t_s"`` the times. The lag ``[C_s^n D_i omega^s]`` is
    left out."""
    lat, _, h = motion.initial_position
    eye = jnp.eye(3)

    def product(a, b):  # (a x e_i) b_i, row i
        return jax.vmap(lambda e, bi: jnp.cross(a, e) * bi)(eye, b)

    def rates(t):
        k = kinematics(motion, law, t, lat, h)
        w_g = law(t).omega_bs_s_rps
        w_v = k.omega_s_rps - w_g
        w_in = k.C_sn.T @ (k.w_ie_n_rps + k.w_en_n_rps)
        parts = (product(w_g, w_v) + product(w_v, w_g), product(w_v, w_v), product(w_g, w_g),
                 -product(w_in, k.omega_s_rps))  # fmt: skip
        return jnp.stack([-p @ k.C_sn.T for p in parts])

    t = jnp.arange(round(duration_s / dt_s) + 1, dtype=float) * dt_s
    g = _cumulative(_mapped(rates, t, 4096), dt_s)
    names = ("gimbal_x_hull", "hull_x_hull", "gimbal_x_gimbal", "navigation_rate")
    return {"t_s": np.asarray(t), **{n: g[:, j] for j, n in enumerate(names)}}


def drift_arcsec(g, std: float) -> float:
    """The RMS length of the drift vector, arcsec, for independent coefficients of the three
    gyros of 1-sigma ``std`` (``g``: ``(3, 3)``, row ``i`` per unit coefficient of gyro ``i``)."""
    return float(std * np.sqrt(np.sum(np.asarray(g) ** 2)) * ARCSEC_PER_RAD)


def verdict(law, prior, motion, floor_m: float, duration_s: float) -> dict:
    """Final expected error, its excess over ``floor_m``, and the delay and asymmetry terms, m."""
    if law.axes:
        law = laws.sample(law, duration_s=duration_s, dt_s=1.0)
    r = rotopt.covariance(law, prior, motion, duration_s=duration_s, dt_s=1.0, save_dt_s=SAVE_DT_S)
    final = float(r.horizontal_rms_m[-1])
    return {"final_m": final, "excess_final_m": float(rotopt.excess_m(final, floor_m)),
            **{f"{t}_final_m": float(r.term_horizontal_rms_m[t][-1]) for t in TERMS}}  # fmt: skip


CHECK_LAWS = ("2axis-16pos", "2axis-8pos", "2axis-5min", "2axis-calib", "2axis-designed-nav",
              "2axis-designed-ship")  # fmt: skip


def _only(prior, field: str) -> rotopt.ImuPrior:
    """``prior`` with every deterministic coefficient but ``field`` zero, and no noise."""
    std = prior.std.without_noise()
    for f in rotopt.coefficients.DETERMINISTIC:
        if f != field:
            std = eqx.tree_at(lambda e, f=f: getattr(e, f), std, jnp.zeros_like(getattr(std, f)))
    return rotopt.ImuPrior(name=f"{prior.name}-{field}", std=std)


def criterion_check(names, prior, hull, duration_s: float) -> dict:
    """What :class:`rotopt.objectives.CycleResponse` at rest with the hull's rate covariance
    ``hull`` predicts of the delay and asymmetry terms on the ship without turns, against the
    ship's covariance (final values, m)."""
    calm, rest = ship(turns=()), rotopt.motion.Stationary(lat_deg=58.0)
    out = {}
    for name in names:
        law = laws.get(name)
        v = verdict(law, prior, calm, 0.0, duration_s)
        row = {}
        for term in TERMS:
            cr = ob.CycleResponse(_only(prior, term), rest, duration_s=duration_s, statistic="final",
                                  n_samples=ob.samples_for(law), hull_rate_cov_rps2=hull)  # fmt: skip
            row[term] = {"ship_m": v[f"{term}_final_m"], "criterion_m": float(eqx.filter_jit(cr)(law))}
        out[name] = row
    return out


# Metres per arcsecond of a day's averaged drift, for the "drifts" anneal: fitted by hand to one
# exploratory run on the ship design (the part of its 399 m delay term that went with its 18.4
# arcsec of horizontal averaged drift), not derived.
DRIFT_WEIGHT_M_PER_ARCSEC = 14.0
ANNEALS = ("criterion", "drifts")


def anneal_on_the_sea(kind: str, start_name: str, prior, sigma, *, iterations: int, population: int = 16,
                      seed: int = 0, hours: float = 24.0):  # fmt: skip
    """``(law, loss)``: the flip angles of ``start_name`` annealed on the 90 deg lattice (dwells
    kept, :func:`rotopt.optimize.anneal`) on a ship criterion at the cost of a fixed-base one:
    ``"criterion"``, ``CycleResponse`` at rest with the hull's rate covariance ``sigma``
    (statistic ``both``); ``"drifts"``, the fixed-base ``CycleResponse`` combined in quadrature with the
    day's averaged delay and asymmetry drifts at :data:`DRIFT_WEIGHT_M_PER_ARCSEC`."""
    from rotopt import optimize as opt

    sigma = jnp.asarray(sigma)
    rest, duration_s = rotopt.motion.Stationary(lat_deg=58.0), hours * 3600.0
    start = laws.named_or_file(start_name)
    n = ob.samples_for(start)
    hull = sigma if kind == "criterion" else None
    cr = ob.CycleResponse(prior, rest, duration_s=duration_s, n_samples=n, statistic="both",
                          hull_rate_cov_rps2=hull)  # fmt: skip
    if kind == "criterion":
        loss = cr
    else:
        def loss(law):
            delay, asym = day_drifts_arcsec(law, prior, sigma, n)
            drift2 = jnp.sum(delay**2) + jnp.sum(asym**2)
            return jnp.sqrt(cr(law) ** 2 + DRIFT_WEIGHT_M_PER_ARCSEC**2 * drift2)
    r = opt.anneal(loss, start, iterations=iterations, population=population, seed=seed, temperature=0.02,
                   cooling=0.99)  # fmt: skip
    return laws.compact(r.law), float(r.loss)


def final_floor_m(prior, motion, gimbal_axes, duration_s: float) -> float:
    """The law-invariant floor of ``gimbal_axes`` at the end of the horizon, m."""
    floor = rotopt.invariant_floor(prior, motion, gimbal_axes=gimbal_axes, duration_s=duration_s, dt_s=1.0,
                                   save_dt_s=SAVE_DT_S)  # fmt: skip
    return float(floor.horizontal_rms_m[-1])


def judging_motions() -> dict:
    """The fixed base and the four sea states of the issue's ship (:func:`rotopt.motion.sea_states`)."""
    return {"fixed": rotopt.motion.Stationary(lat_deg=58.0),
            **{f"sea {i}": m for i, m in enumerate(rotopt.motion.sea_states(ship()))}}  # fmt: skip


def sea_states_verdict(law, prior, floors: dict, duration_s: float) -> dict:
    """Final excess of ``law`` over ``floors`` (motion name -> m) on :func:`judging_motions`, and
    the delay and asymmetry terms on each, m."""
    return {k: verdict(law, prior, m, floors[k], duration_s) for k, m in judging_motions().items()}


def motion_attribution(law, prior, duration_s: float) -> dict:
    """The delay and asymmetry terms of ``law`` on the ship's motion taken apart
    (:data:`ATTRIBUTION`), m; no floor (``excess_final_m`` is the final value)."""
    return {k: verdict(law, prior, ship(**changes), 0.0, duration_s) for k, changes in ATTRIBUTION.items()}


FIRST_SHIP_DESIGN = Path(__file__).resolve().parent / "laws" / "2axis-designed-ship-2026-12-23.json"
"""The ship design of 2026-12-23 (``2axis-designed-nav`` annealed on the ship; superseded in the
library on 2026-12-24): 90 deg flips whose mid-flip drift does not cancel, the law this study's
numbers in docs/design.md are about."""


def run(name: str, rates_dps, dwell_scales, hours: float = 24.0, attribution: bool = True,
        check_laws=CHECK_LAWS, anneals=(), anneal_iterations: int = 60,
        out: Path | None = None) -> dict:  # fmt: skip
    prior, duration_s = rotopt.imu.grade("navigation"), hours * 3600.0
    motions = {"ship": ship(), "fixed": rotopt.motion.Stationary(lat_deg=58.0)}
    sigma = ob.hull_rate_covariance(motions["ship"])
    tau_s = float(np.asarray(prior.std.gyro_delay_s)[0])
    start = laws.named_or_file(name)
    if not isinstance(start, laws.FlipSequence):
        raise ValueError(f"--law: expected a flip law, got {name!r} ({type(start).__name__})")
    floors = {k: final_floor_m(prior, m, start.axes, duration_s) for k, m in motions.items()}
    variants = [("rate", r, eqx.tree_at(lambda law: law.flip_rate_rps, start, jnp.asarray(r * DEG)))
                for r in rates_dps]  # fmt: skip
    variants += [("dwell_scale", s, eqx.tree_at(lambda law: law.dwell_s, start, start.dwell_s * s))
                 for s in dwell_scales]  # fmt: skip
    rows = []
    for kind, value, law in variants:
        row = {"vary": kind, "value": value, "cycle_s": float(law.period_s)}
        for k, m in motions.items():
            row[k] = verdict(law, prior, m, floors[k], duration_s)
        row["ship"]["sea_averaged_drift_arcsec"] = drift_arcsec(
            sea_averaged_drifts(law, 58.0, sigma, duration_s)[1][-1], tau_s)
        rows.append(row)
    none = {k: verdict(laws.get("none"), prior, m, floors[k], duration_s) for k, m in motions.items()}
    record = {"law": name, "hours": hours, "floors_final_m": floors, "none": none, "rows": rows,
              "hull_rate_covariance_rps2": sigma.tolist(), "gyro_delay_std_s": tau_s}  # fmt: skip
    if attribution:
        record["attribution"] = motion_attribution(start, prior, duration_s)
        record["criterion_check"] = criterion_check(check_laws, prior, sigma, duration_s)
    if anneals:  # the anneal keeps the gimbal chain, so one set of floors serves every law
        judge = {k: final_floor_m(prior, m, start.axes, duration_s) for k, m in judging_motions().items()}
        record["anneals"] = {"start": {"law": name, **sea_states_verdict(start, prior, judge, duration_s)}}
    for kind in anneals:
        law, loss = anneal_on_the_sea(kind, name, prior, sigma, iterations=anneal_iterations, hours=hours)
        path = None if out is None else out / f"anneal_{kind}.json"
        if path is not None:
            laws.save(law, path)
        record["anneals"][kind] = {"loss": loss, "iterations": anneal_iterations,
                                   "law_file": None if path is None else str(path),
                                   **sea_states_verdict(law, prior, judge, duration_s)}  # fmt: skip
    return record


def format_table(record: dict) -> str:
    lines = [
        f"{record['law']}, {record['hours']:g} h, navigation grade, 58 deg N: final expected error, m",
        "",
        "| variant | cycle, s | ship: excess | ship: delay term | ship: asymmetry term | ship: sea-averaged "
        "drift, arcsec | fixed: excess | fixed: delay term |",
        "|---|--:|--:|--:|--:|--:|--:|--:|",
    ]
    for r in record["rows"]:
        what = f"{r['value']:g} deg/s peak" if r["vary"] == "rate" else f"dwells x{r['value']:g}"
        s, f = r["ship"], r["fixed"]
        lines.append(f"| {what} | {r['cycle_s']:.0f} | {s['excess_final_m']:.1f} | "
                     f"{s['gyro_delay_s_final_m']:.1f} | {s['gyro_asymmetry_final_m']:.1f} | "
                     f"{s['sea_averaged_drift_arcsec']:.2f} | "
                     f"{f['excess_final_m']:.1f} | {f['gyro_delay_s_final_m']:.1f} |")  # fmt: skip
    n = record["none"]["ship"]
    lines.append(f"\nnone on the ship: delay term {n['gyro_delay_s_final_m']:.1f} m, asymmetry term "
                 f"{n['gyro_asymmetry_final_m']:.1f} m.")  # fmt: skip
    if "attribution" in record:
        lines += ["", f"{record['law']} on the ship's motion taken apart: final terms, m", "",
                  "| motion | delay term | asymmetry term | total |", "|---|--:|--:|--:|"]  # fmt: skip
        for k, v in record["attribution"].items():
            lines.append(f"| {k} | {v['gyro_delay_s_final_m']:.1f} | {v['gyro_asymmetry_final_m']:.1f} | "
                         f"{v['final_m']:.1f} |")  # fmt: skip
    if "anneals" in record:
        lines += ["", "Anneals on a ship criterion, final excess over each floor, m", "",
                  "| law | fixed | sea 0 (issue) | sea 1 | sea 2 | sea 3 | RMS of the seas | delay (issue) | "
                  "asymmetry (issue) |", "|---|--:|--:|--:|--:|--:|--:|--:|--:|"]  # fmt: skip
        for k, v in record["anneals"].items():
            seas = [v[f"sea {i}"]["excess_final_m"] for i in range(4)]
            issue = v["sea 0"]
            cells = [v["fixed"]["excess_final_m"], *seas, float(np.sqrt(np.mean(np.square(seas)))),
                     issue["gyro_delay_s_final_m"], issue["gyro_asymmetry_final_m"]]  # fmt: skip
            lines.append(f"| {k} | " + " | ".join(f"{x:.1f}" for x in cells) + " |")
    if "criterion_check" in record:
        lines += ["", "On the ship without turns: the covariance's terms against CycleResponse at rest "
                  "with the hull's rate covariance, m", "",
                  "| law | delay: ship | delay: criterion | asymmetry: ship | asymmetry: criterion |",
                  "|---|--:|--:|--:|--:|"]  # fmt: skip
        for k, v in record["criterion_check"].items():
            d, a = v["gyro_delay_s"], v["gyro_asymmetry"]
            lines.append(f"| {k} | {d['ship_m']:.1f} | {d['criterion_m']:.1f} | {a['ship_m']:.1f} | "
                         f"{a['criterion_m']:.1f} |")  # fmt: skip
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
    p.add_argument("--law", default=str(FIRST_SHIP_DESIGN),
                   help="library flip law, or a law file (.json); default: the first ship design, "
                   "experiments/laws/2axis-designed-ship-2026-12-23.json")  # fmt: skip
    p.add_argument("--hours", type=float, default=24.0, help="horizon, h (default 24)")
    p.add_argument("--rates-dps", default="10,5,2", help="peak flip rates to try, deg/s")
    p.add_argument("--dwell-scales", default="1.5,2,4", help="factors on every dwell to try")
    p.add_argument("--check-laws", default=",".join(CHECK_LAWS),
                   help="library laws whose ship terms the hull criterion is checked against")  # fmt: skip
    p.add_argument("--anneal", action="append", choices=ANNEALS, default=[],
                   help="anneal --law's flip angles on a ship criterion (repeatable) and judge the result "
                   "on the fixed base and four sea states")  # fmt: skip
    p.add_argument("--anneal-iterations", type=int, default=60, help="anneal iterations (16 chains)")
    p.add_argument("--out", type=Path, default=Path("rotopt-out") / "ship_delay", help="output folder")
    args = p.parse_args(argv)
    rates, scales = _numbers(args.rates_dps, "--rates-dps"), _numbers(args.dwell_scales, "--dwell-scales")
    check = [n.strip() for n in args.check_laws.split(",") if n.strip()]
    unknown = laws.unknown_laws([args.law, *check])
    why = f"--law/--check-laws: unknown {unknown[0]!r}" if unknown else None
    try:
        time_grid(args.hours * 3600.0, 1.0, SAVE_DT_S)  # the engines' own check of the horizon
    except ValueError as err:
        why = why or f"--hours {args.hours:g}: {err}"
    if args.anneal_iterations < 1:
        why = why or f"--anneal-iterations: expected a whole number >= 1, got {args.anneal_iterations}"
    if why:
        print(f"ship_delay: error: {why}", file=sys.stderr)
        raise SystemExit(2)
    args.out.mkdir(parents=True, exist_ok=True)
    record = run(args.law, rates, scales, hours=args.hours, check_laws=check, anneals=tuple(args.anneal),
                 anneal_iterations=args.anneal_iterations, out=args.out)  # fmt: skip
    write_json(args.out / "ship_delay.json", record)
    print(format_table(record))
    return record


if __name__ == "__main__":
    main()
