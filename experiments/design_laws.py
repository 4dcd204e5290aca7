"""Reproduce the designed laws that ship in the library (``rotopt.laws.get("2axis-designed-nav")``, ...).

The navigation designs (``2axis-designed-nav``, ``1axis-designed-nav``) run three stages,
navigation grade, fixed base at 58 deg N, 24 h (``--verdict-on ship`` then judges the law on
the ship of issue #11 as well):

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
   ``1axis-designed-nav`` then scales all its dwells by a few factors and keeps the best by
   the covariance at 1 s (:func:`_refine_dwells`): on the azimuth axis the cycle length is the
   whole trade-off, the scale-factor asymmetry's cost (``k |omega|``, a vertical drift no
   turn direction cancels) falling as 1 / cycle and the horizontal biases' residual growing
   toward the Schuler period. ``2axis-designed-nav`` does the same with each scaled law's
   dwells then changed by the least amount that zeroes its mean orientation, moves included
   (:func:`rotopt.laws.zero_mean_orientation`): the anneal's lattice of dwells leaves the
   moves' share of the biases unmodulated, and with it zero shorter cycles cost no bias drift
   and less bias instability.
3. **Verdict** with the full covariance (``rotopt.covariance``, every term, noise included,
   1 s steps: 2 s steps alias the 2 s raised-cosine ramps and overstate the gyro-delay term),
   against the law-invariant floor of the gimbal set and the library laws, and the gimbal
   limits (10 deg/s, 10 deg/s^2, dwell >= 10 s).

Run: ``python experiments/design_laws.py 2axis-designed-nav [--iterations 400] [--out PATH]``,
or ``python experiments/design_laws.py 2axis-designed-nav --verdict-on ship`` for the verdict of
the shipped law (and the laws it is compared with) on the ship alone;
by default it writes ``rotopt/laws/designed/NAME.json`` (the law file, ``rotopt.laws.save``,
plus a ``"design"`` block: the command, the settings and the measured values).

The other designs:

* ``2axis-designed-calib``: gradient descent (``rotopt.optimize.optimize``) on the angles and
  dwells of ``2axis-calib`` (from 240 s dwells, :func:`calib_start`) on the smooth calibration
  time (``rotopt.objectives.Calibration``, 16 h window at 5 s); verdict by the filter's
  covariance channel at ``rotopt observe``'s defaults (:data:`CALIB_VERDICT`).
* ``2axis-designed-universal``: gradient descent on the dwells of ``2axis-designed-nav`` (from
  1.75 times its dwells, :func:`universal_start`) on a weighted sum of ``CycleResponse`` and
  ``Calibration``, one search per weight; the law meeting both targets with the smallest
  excess is the design (:func:`_pick_universal`) and ``--figure`` draws the Pareto front.
* ``2axis-designed-ship``: ``2axis-16pos``'s flip angles annealed on the ship criterion
  ``rotopt.objectives.CycleResponse.on_ship`` (:func:`_ship_stage`: the fixed-base cycle
  response with the sea's terms averaged over its phases and the turns, ~1 s a law; from this
  template it turns most flips into half turns, which cancel the drift the gyro delays rectify
  from the hull's rates mid-flip), then stage 2 with the mean over four sea states
  (``rotopt.motion.sea_states``) of the 24 h covariance at 1 s as the criterion (a law tuned to
  one sea realization fits its phases, not the ship), then the annealed cycle started at each of
  its steps and with either gimbal's turns reversed (:func:`_variants_stage`, 64 laws judged on
  seven sea states, the pick checked on six others), then the inner half turns made while the
  outer gimbal is at 90/270 deg stopped halfway, where sensor x is vertical (:func:`_thirds_stage`,
  30 pairs of dwells on the same seven, the pick checked on the six); judged on the issue's ship,
  on every sea state and on the fixed base. It ships only if the result improves on
  ``2axis-16pos`` by the stage-2 criterion; otherwise the study goes to ``rotopt-out/design_laws/``.

Every anneal saves its state after each iteration (``rotopt-out/design_laws/NAME.anneal.json``);
a restarted run with the same settings goes on from it and gives the same law.
"""

import argparse
import json
import math
import sys
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import rotopt
from rotopt import kalman, laws, plots
from rotopt import objectives as ob
from rotopt import optimize as opt
from rotopt.files import read_json, write_json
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


def _designable_per_step(flips: laws.FlipSequence) -> laws.DesignedFlips:
    """``flips`` made designable under the default limits, with one raw dwell per step."""
    law = laws.DesignedFlips.from_flips(flips, laws.GimbalLimits())
    n = len(law.step_axes)
    return eqx.tree_at(lambda m: m.raw_dwell, law, jnp.broadcast_to(law.raw_dwell, (n,)) + 0.0)


def calib_start() -> laws.DesignedFlips:
    """``2axis-calib`` with 240 s dwells, made designable with one dwell per step.

    Every sensor axis of ``2axis-calib`` dwells up and down and turns while horizontal, so all
    21 coefficients become observable; what slows it is the gyro biases. A horizontal gyro's
    bias shows as a tilt rate within a dwell, and each flip adds an uncertain kick (gyro scale
    factor and axis misalignment times the flip angle, ~5 arcsec for a 90 deg flip at the
    navigation grade's 3 arcsec) until those are learned: longer dwells carry more bias
    information per kick (time to all good 14.6 h at 120 s dwells, 9.8 h at 240 s, 19.5 h at
    600 s, where the cycle nears the Schuler period).
    """
    return _designable_per_step(laws.get("2axis-calib", dwell_s=240.0))


NAV_2026_12_16 = HERE / "laws" / "2axis-designed-nav-2026-12-16.json"
"""``2axis-designed-nav`` as annealed on 2026-12-16, before its mean orientation was zeroed
(2026-12-25): the start of ``2axis-designed-universal``."""


def universal_start() -> laws.DesignedFlips:
    """``2axis-designed-nav`` of 2026-12-16 (:data:`NAV_2026_12_16`) with its dwells 1.75 times
    longer, made designable (one dwell per step).

    The navigation design never makes the x and y gyro biases good in 24 h: its 20-100 s dwells
    carry little bias information between flips. Scaling its dwells trades one for the other
    (``CycleResponse`` with enough samples, and the calibration search window): up to 1.6 times
    the navigation error barely moves (1070.5 to 1076.2 m, deterministic part, 24 h) and the x
    gyro bias is never good; at 1.7 all are good in 15.2 h at 1097.1 m; at 1.8 in 14.1 h at
    1130.0 m; at 2.0 in 12.2 h at 1276.0 m. The search starts at 1.75, between the targets.
    """
    base = laws.load(NAV_2026_12_16)
    return _designable_per_step(eqx.tree_at(lambda m: m.dwell_s, base, base.dwell_s * 1.75))


DESIGNS = {
    "2axis-designed-nav": dict(
        description="rotopt design, dual axis, fixed base: 16 lattice positions, 2:1 dwells, annealed, "
        "then dwells scaled and the mean orientation zeroed",
        motion="fixed",
        start=dual_axis_start,
        gimbal_axes=("x", "z"),
        seed=5,
        n_samples=2048,
        iterations=400,
        population=32,
        dwell_choices_s=(20.0, 40.0, 60.0, 80.0, 100.0),
        dwell_scales=(0.4, 0.45, 0.5, 0.55, 0.6, 0.75, 1.0),
        zero_mean=True,
        compare=("2axis-5min", "2axis-16pos", "2axis-16pos-improved", "2axis-8pos", "2axis-calib"),
    ),
    "1axis-designed-nav": dict(
        description="rotopt design, azimuth axis, fixed base: 8 flips annealed from 1axis-4pos",
        motion="fixed",
        start=single_axis_start,
        gimbal_axes=("z",),
        seed=7,
        n_samples=2048,
        iterations=300,
        population=32,
        dwell_choices_s=(10.0, 20.0, 40.0, 60.0, 120.0, 240.0),
        dwell_scales=(1.0, 1.25, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0),
        compare=("1axis-4pos", "1axis-reversal", "1axis-continuous"),
    ),
    "2axis-designed-ship": dict(
        description="rotopt design, dual axis, the ship of issue #11: 2axis-16pos annealed on the hull "
        "criterion, then on the mean over four sea states, then the best start and turn directions of its "
        "cycle over seven, then its inner half turns across stopped halfway (sensor x vertical)",
        motion="ship",
        criterion="sea_states",
        start=lambda: laws.get("2axis-16pos"),
        gimbal_axes=("x", "z"),
        seed=3,
        iterations=30,
        population=8,
        report_every=1,
        dwell_choices_s=(40.0, 80.0, 120.0, 180.0, 240.0),
        ship_stage_first=dict(iterations=40, population=16, seed=0),
        variants_stage=dict(sea_seeds=(0, 1), held_out_seeds=(2, 3)),
        thirds_stage=dict(
            x_dwells_s=(60.0, 90.0, 120.0, 150.0, 180.0, 240.0),
            across_scales=(0.5, 0.6, 0.67, 0.75, 1.0),
            sea_seeds=(0, 1),
            held_out_seeds=(2, 3),
        ),
        compare=("2axis-designed-nav", "2axis-8pos", "2axis-5min", "2axis-16pos", "2axis-16pos-improved"),
    ),
    "2axis-designed-calib": dict(
        description="rotopt design, dual axis, calibration on a fixed site: 2axis-calib by gradient descent",
        method="calib",
        motion="fixed",
        start=calib_start,
        gimbal_axes=("x", "z"),
        fields=("raw_angles", "raw_dwell"),
        seed=0,
        steps=40,
        starts=2,
        learning_rate=0.05,
        init_scale=0.05,
        compare=("2axis-calib", "2axis-16pos", "2axis-designed-nav"),
    ),
    "2axis-designed-universal": dict(
        description="rotopt design, dual axis, navigation and calibration: 2axis-designed-nav, dwells by "
        "gradient descent",
        method="universal",
        motion="fixed",
        start=universal_start,
        gimbal_axes=("x", "z"),
        fields=("raw_dwell",),
        seed=0,
        steps=30,
        starts=2,
        learning_rate=0.02,
        init_scale=0.02,
        weights=(0.25, 0.5, 0.75),
        compare=("2axis-5min", "2axis-calib", "2axis-16pos", "2axis-designed-nav", "2axis-designed-calib"),
    ),
}


def floor_of(prior, base, gimbal_axes, duration_s: float) -> tuple[float, float]:
    """``(rms, final)`` of the law-invariant floor of ``gimbal_axes`` (1 s steps), m."""
    nav = ob.Navigation(prior, base, duration_s=duration_s, dt_s=1.0, save_dt_s=600.0).with_floor(gimbal_axes)
    return tuple(float(x) for x in nav.floor_m)


def verdict(law, prior, base, floor, duration_s: float) -> dict:
    """Final and RMS-over-horizon expected error (every term, 1 s steps), their excess over
    ``floor`` (:func:`floor_of`), and the five largest terms at the end, m (the law sampled on
    the 1 s grid: one compiled covariance for every law judged, :func:`rotopt.objectives.for_report`)."""
    judged = ob.for_report(law, duration_s, 1.0)
    r = rotopt.covariance(judged, prior, base, duration_s=duration_s, dt_s=1.0, save_dt_s=600.0)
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


CALIB_SEARCH = {"hours": 16.0, "dt_s": 5.0, "save_dt_s": 300.0}
"""The calibration window of the searches: long enough for ``2axis-calib``'s 14.6 h, 5 s steps
(its time to good is the same as at 1 s to the 300 s saving)."""
CALIB_VERDICT = {"hours": 24.0, "dt_s": 1.0, "save_dt_s": 60.0}
"""The calibration verdict: ``rotopt observe``'s defaults (fixed site every 10 s, 0.1 m, 0.005 m/s)."""


def calibration(law, prior, base, *, hours: float, dt_s: float, save_dt_s: float) -> ob.Calibration:
    """The calibration objective of the 21 standard coefficients against a fixed site."""
    model = kalman.CalibrationModel(law, base, prior, fields=kalman.STANDARD,
                                    reference=kalman.FixedSite(interval_s=10.0))  # fmt: skip
    return ob.Calibration(model, duration_s=hours * 3600.0, dt_s=dt_s, save_dt_s=save_dt_s)


def calib_verdict(law, prior, base) -> dict:
    """Time until all 21 coefficients are good (``None``: not within 24 h), the slowest, and
    the time of each gyro bias, h (:data:`CALIB_VERDICT`)."""
    values = calibration(law, prior, base, **CALIB_VERDICT).values(law)
    each = values["time_to_good_each_h"]
    return {
        "time_to_good_h": values["time_to_good_h"],
        "slowest": values["slowest"],
        "never_good": [lab for lab, t in each.items() if t is None],
        "gyro_bias_h": {lab: t for lab, t in each.items() if lab.startswith("gyro_bias")},
    }


def _progress(label: str, steps: int, t0: float, enabled: bool):
    def report(state):
        k = int(state.step)
        if enabled and (k % 5 == 0 or k == steps):
            best = float(np.nanmin(np.asarray(state.best_loss)))
            print(f"  {label} step {k}/{steps}: best {best:.4g} ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)  # fmt: skip

    return report


def _judge(law, prior, base, floor, duration_s) -> dict:
    return {"nav": verdict(law, prior, base, floor, duration_s), "calib": calib_verdict(law, prior, base)}


def _anneal_criterion(spec, prior, base, duration_s, start):
    """``(criterion, its description)`` that the anneal minimizes."""
    if spec.get("criterion") == "sea_states":  # a ship: the motion is not periodic, nor one sea state
        crit = _sea_criterion(prior, rotopt.motion.sea_states(base), duration_s)
        return crit, ("rotopt.objectives.expectation of Navigation(dt_s=1.0, statistic='both') over "
                      "rotopt.motion.sea_states(ship)")  # fmt: skip
    # 2048 samples for the shipped fixed-base designs' searches (1.1 s apart on their ~2300 s
    # cycles, at the edge of half a ramp; their verdicts are the covariance at 1 s).
    n_samples = spec.get("n_samples") or ob.samples_for(start)
    crit = ob.CycleResponse(prior, base, duration_s=duration_s, n_samples=n_samples, statistic="both")
    return crit, f"rotopt.objectives.CycleResponse(statistic='both', n_samples={n_samples})"


def _checkpoint_path(name: str, kind: str = "anneal") -> Path:
    """Where a stage keeps its state as it goes (an anneal's after every iteration), read back when
    the run is restarted."""
    return Path("rotopt-out") / "design_laws" / f"{name}.{kind}.json"


def _saved(ckpt: Path, settings: dict):
    """The checkpoint document at ``ckpt`` if it was saved with these ``settings``; else ``None``."""
    doc = read_json(ckpt)
    same = isinstance(doc, dict) and doc.get("settings") == json.loads(json.dumps(settings))
    return doc if same else None


def resume_from(ckpt: Path, settings: dict, iterations: int, progress: bool = True):
    """The anneal state saved at ``ckpt`` if it was saved with these ``settings`` and has run at
    most ``iterations`` iterations (a longer run's state cannot give a shorter run's law: the
    anneal starts over instead); else ``None``."""
    doc = _saved(ckpt, settings)
    if doc is None:
        return None
    state = opt.AnnealState.from_json(doc["state"])
    if state.iteration > iterations:
        if progress:
            print(f"  {ckpt} has run {state.iteration} iterations, more than {iterations}: starting over",
                  file=sys.stderr)  # fmt: skip
        return None
    if progress:
        print(f"  resuming the anneal after iteration {state.iteration} ({ckpt})", file=sys.stderr)
    return state


def _refine_dwells(law, scales, prior, base, duration_s, zero_mean: bool = False):
    """Stage 2b: the annealed law with all its dwells scaled by each of ``scales``, judged by the
    covariance at 1 s (``statistic="both"``, all in one batched call); the best that meets the
    limits. The search criterion is deterministic and sampled; this settles the cycle length,
    where the scale-factor asymmetry (its cost falls as 1 / cycle) meets the residual of the
    horizontal biases (it grows toward the Schuler period), on the full error.

    With ``zero_mean`` each scaled law (its dwells held at the limits' minimum, 10 s) then gets the least
    change of its dwells that makes its mean orientation zero, moves included
    (:func:`rotopt.laws.zero_mean_orientation`). The anneal picks dwells from a few values, so
    the moves leave a few percent of the biases unmodulated (``2axis-designed-nav`` as annealed:
    3.4 %, its gyro-bias term 50.7 m at 24 h); with the mean zero, shorter cycles pay less bias
    instability and accelerometer-bias residual (the Gauss-Markov bias and the accelerometer
    biases' first moment both grow with the cycle) without a bias drift in exchange."""
    limits = laws.GimbalLimits()
    cands = [eqx.tree_at(lambda m: m.dwell_s, law, law.dwell_s * f) for f in scales]
    if zero_mean:
        low = limits.min_dwell_s
        cands = [laws.zero_mean_orientation(eqx.tree_at(lambda m: m.dwell_s, c, jnp.maximum(c.dwell_s, low)),
                                            min_dwell_s=low) for c in cands]  # fmt: skip
    nav = ob.Navigation(prior, base, duration_s=duration_s, dt_s=1.0, save_dt_s=600.0, statistic="both")
    scores = np.asarray(rotopt.batch.evaluate(nav, rotopt.batch.stack(cands)))
    met = [limits.check(c).met for c in cands]
    best = int(np.argmin(np.where(met, scores, np.inf)))
    method = "dwells scaled" + (", then rotopt.laws.zero_mean_orientation" if zero_mean else "")
    return cands[best], {"method": method + ", rotopt.objectives.Navigation(dt_s=1.0, statistic='both')",
                         "dwell_scales": list(scales), "criterion_m": [float(x) for x in scores],
                         "picked_scale": float(scales[best])}  # fmt: skip


def _seas(ship, seeds) -> list:
    """The issue's ship and three more sea states per seed (``rotopt.motion.sea_states``)."""
    return [ship] + [sea for seed in seeds for sea in rotopt.motion.sea_states(ship, seed=seed)[1:]]


def _sea_criterion(prior, seas, duration_s: float):
    return ob.expectation([ob.Navigation(prior, sea, duration_s=duration_s, dt_s=1.0, save_dt_s=600.0,
                                         statistic="both") for sea in seas])  # fmt: skip


def _scored(crit, cands: dict, groups: list, ckpt: Path, settings: dict, label: str, progress: bool):
    """Candidate laws ``cands`` (key -> law) scored by ``crit``, one batched call per group of
    keys (laws of one step template), the scores saved at ``ckpt`` after each group and read
    back by a restarted run with the same ``settings``. Returns ``(scores, how many were read
    back, the best key among the laws that meet the gimbal limits)``."""
    doc = _saved(ckpt, settings)
    scores = {} if doc is None else dict(doc["scores"])
    done = len(scores)
    t0 = time.perf_counter()
    for i, keys in enumerate(groups):
        todo = [k for k in keys if k not in scores]
        if todo:
            s = np.asarray(rotopt.batch.evaluate(crit, rotopt.batch.stack([cands[k] for k in todo])))
            scores.update({k: float(x) for k, x in zip(todo, s)})
            write_json(ckpt, {"settings": settings, "scores": scores})
        if progress:
            best = min(scores, key=scores.get)
            print(f"  {label} {i + 1}/{len(groups)}: best {scores[best]:.1f} m ({best}, "
                  f"{time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)  # fmt: skip
    met = {k: bool(laws.GimbalLimits().check(v).met) for k, v in cands.items()}
    return scores, done, min((k for k in cands if met[k]), key=scores.get)


def _variants_stage(name: str, stage: dict, law, prior, ship, duration_s: float, progress: bool):
    """Stage 3 of the ship design: the annealed cycle started at each of its steps and with each
    gimbal's turns reversed (:func:`rotopt.laws.variants`, 64 laws for 16 steps on two gimbals),
    judged by the mean over the sea states of ``stage["sea_seeds"]`` (:func:`_seas`) of the 24 h
    covariance at 1 s (``statistic="both"``); the best is the design. The anneal keeps its
    start's first position and the template's order; where the cycle starts sets the attitude
    errors that the misalignment and the flips' kicks leave against it, and on a ship where the
    flips fall against the hull's motion. More seas than stage 2's four, because picking one of
    64 is a selection on the seas' phases too; the seas of ``stage["held_out_seeds"]`` then
    judge the pick against the annealed law. The scores are saved after each template
    (``NAME.variants.json``) and a restarted run reads them back. Returns ``(law, record)``."""
    seas = _seas(ship, stage["sea_seeds"])
    crit = _sea_criterion(prior, seas, duration_s)
    cands = {f"{k}:{''.join(map(str, m))}": v for k, m, v in laws.variants(law)}
    settings = {"sea_seeds": list(stage["sea_seeds"]), "start": laws.fingerprint(law)}
    t0 = time.perf_counter()
    templates = {}
    for key, v in cands.items():
        templates.setdefault(v.step_axes, []).append(key)
    scores, done, best = _scored(crit, cands, list(templates.values()), _checkpoint_path(name, "variants"),
                                 settings, "variants, templates", progress)  # fmt: skip
    held = _sea_criterion(prior, _seas(ship, stage["held_out_seeds"])[1:], duration_s)
    held_m = {who: float(eqx.filter_jit(held)(cands[who])) for who in dict.fromkeys(("0:", best))}
    shift, mirrored = best.split(":")
    record = {"method": "rotopt.laws.variants of the annealed law, rotopt.objectives.expectation of "
                        "Navigation(dt_s=1.0, statistic='both') over the sea states of sea_seeds",
              **stage, "n_seas": len(seas), "scores_m": scores, "criterion_start_m": scores["0:"],
              "criterion_best_m": scores[best],
              "picked": {"shift": int(shift), "mirrored_gimbals": [law.axes[int(c)] for c in mirrored]},
              "held_out_m": {"annealed": held_m["0:"], "picked": held_m[best]},
              "resumed_scores": done, "stage_s": time.perf_counter() - t0}  # fmt: skip
    return cands[best], record


def _across(law: laws.FlipSequence):
    """``(across, steps)``: which dwells of a dual-axis flip law have its outer gimbal at 90/270
    deg (a horizontal sensor axis vertical), and the inner gimbal's half turns made there."""
    outer_deg = np.degrees(np.asarray(jax.vmap(law.angles_rad)(law.dwell_midpoints_s()))[:, 0])
    across = np.isclose(np.mod(outer_deg, 180.0), 90.0, atol=1e-6)
    half = np.isclose(np.abs(np.degrees(np.asarray(law.step_angles_rad))), 180.0)
    inner = np.asarray(law.step_axes) == 1
    return across, [int(j) for j in np.flatnonzero(across & half & inner)]


def _thirds_stage(name: str, stage: dict, law, before_m: float, prior, ship, duration_s: float,
                  progress: bool):  # fmt: skip
    """Stage 4 of the ship design: sensor x vertical. The annealed cycles keep the inner gimbal
    at 0/180 deg whenever the outer one is at 90/270 deg, so the vertical lies along sensor y or
    z only, and the g-sensitivity's traceless part (``C G C^T g`` averages to ``tr(G)/3 g``
    only if the vertical spends a third of the time along each sensor axis) is the largest term
    the law leaves. Each inner half turn made while the outer gimbal is across stops halfway
    (:func:`rotopt.laws.split_flips`), where sensor x is vertical: every flip keeps its path, so
    its kicks and the half turn's cancelled mid-flip drift stay as they were. The new dwells'
    length (``stage["x_dwells_s"]``) and a scale on the dwells with the outer gimbal across
    (``stage["across_scales"]``) set the three axes' shares; each pair is judged by stage 3's
    criterion on its seven sea states, saved as it goes (``NAME.thirds.json``), and the best
    replaces the law only if it beats the law's ``before_m``; the six held-out seas judge the
    pick. Returns ``(law, record)``."""
    seas = _seas(ship, stage["sea_seeds"])
    crit = _sea_criterion(prior, seas, duration_s)
    across, steps = _across(law)
    dwell = jnp.broadcast_to(law.dwell_s, (len(law.step_axes),))

    def candidate(x_dwell_s, scale):
        scaled = eqx.tree_at(lambda m: m.dwell_s, law, jnp.where(jnp.asarray(across), dwell * scale, dwell))
        return laws.split_flips(scaled, steps, x_dwell_s)

    settings = {k: list(stage[k]) for k in ("x_dwells_s", "across_scales", "sea_seeds")}
    settings["start"] = laws.fingerprint(law)
    groups = [[f"{dx:g}/{sc:g}" for sc in stage["across_scales"]] for dx in stage["x_dwells_s"]]
    cands = {k: candidate(*map(float, k.split("/"))) for keys in groups for k in keys}
    t0 = time.perf_counter()
    scores, done, best = _scored(crit, cands, groups, _checkpoint_path(name, "thirds"), settings,
                                 "thirds, stop lengths", progress)  # fmt: skip
    held = _sea_criterion(prior, _seas(ship, stage["held_out_seeds"])[1:], duration_s)
    kept = scores[best] < before_m
    record = {"method": "rotopt.laws.split_flips of the inner half turns with the outer gimbal at 90/270 "
                        "deg, x dwells and a scale on the dwells across, rotopt.objectives.expectation of "
                        "Navigation(dt_s=1.0, statistic='both') over the sea states of sea_seeds",
              **stage, "split_steps": steps, "n_seas": len(seas), "scores_m": scores,
              "criterion_before_m": before_m, "criterion_best_m": scores[best], "picked": best, "kept": kept,
              "held_out_picked_m": float(eqx.filter_jit(held)(cands[best])),
              "resumed_scores": done, "stage_s": time.perf_counter() - t0}  # fmt: skip
    return (cands[best] if kept else law), record


def _ship_stage(name: str, stage: dict, law, prior, motion, duration_s: float, progress: bool):
    """Stage 1b of the ship design: ``law``'s flip angles annealed on the 90 deg lattice, dwells
    kept, on the ship criterion ``rotopt.objectives.CycleResponse.on_ship`` (the fixed-base cycle
    response with what the ship adds: the sea's rectified terms, the sea's linear terms averaged
    over its phases, the turns; ~1 s a law where the four sea states' covariances cost 10 s).
    Checkpointed like stage 2 (``NAME.ship.anneal.json``). Returns ``(law, the stage's record)``."""
    n = ob.samples_for(law)
    crit = ob.CycleResponse.on_ship(prior, motion, duration_s=duration_s, n_samples=n, statistic="both")
    method = (f"rotopt.optimize.anneal, angles only, rotopt.objectives.CycleResponse.on_ship(ship, "
              f"statistic='both', n_samples={n})")  # fmt: skip
    settings = {"method": method, **stage, "start": laws.fingerprint(law)}
    ckpt = _checkpoint_path(f"{name}.ship")
    resume = resume_from(ckpt, settings, stage["iterations"], progress)
    t0 = time.perf_counter()

    def report(it, best, _law):
        if progress and (it % 10 == 0 or it == stage["iterations"] - 1):
            print(f"  ship stage {it + 1}/{stage['iterations']}: best {best:.1f} m "
                  f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)  # fmt: skip

    def save(state):
        write_json(ckpt, {"settings": settings, "state": state.to_json()})

    r = opt.anneal(crit, law, iterations=stage["iterations"], population=stage["population"],
                   seed=stage["seed"], temperature=0.02, cooling=0.99, callback=report, resume=resume,
                   on_state=save)  # fmt: skip
    record = {"method": method, **stage, "criterion_start_m": float(eqx.filter_jit(crit)(law)),
              "criterion_best_m": float(r.loss), "history_m": [float(x) for x in r.history],
              "resumed_after": None if resume is None else resume.iteration,
              "stage_s": time.perf_counter() - t0}  # fmt: skip
    return laws.compact(r.law), record


def _anneal_design(name: str, spec: dict, iterations: int | None, progress: bool) -> dict:
    """Stages 1-3 of the module docstring (the navigation designs). The anneal's state is saved
    after every iteration (:func:`_checkpoint_path`); a restarted run with the same settings
    goes on from it and gives the law of an uninterrupted run."""
    prior = rotopt.imu.grade("navigation")
    base = MOTIONS[spec["motion"]]()
    duration_s = HOURS * 3600.0
    start = spec["start"]()
    crit, method = _anneal_criterion(spec, prior, base, duration_s, start)
    iterations = spec["iterations"] if iterations is None else iterations
    t0 = time.perf_counter()
    first, anneal_start = None, start
    if spec.get("ship_stage_first"):  # the hull criterion first, from the library's template
        anneal_start, first = _ship_stage(f"{name}.first", spec["ship_stage_first"], start, prior, base,
                                          duration_s, progress)  # fmt: skip
    settings = {"method": method, "population": spec["population"], "seed": spec["seed"],
                "dwell_choices_s": list(spec["dwell_choices_s"]),
                "start": laws.fingerprint(anneal_start)}  # fmt: skip
    ckpt = _checkpoint_path(name)
    resume = resume_from(ckpt, settings, iterations, progress)

    def report(it, best, _law):
        if progress and (it % spec.get("report_every", 20) == 0 or it == iterations - 1):
            print(f"  anneal {it + 1}/{iterations}: best {best:.1f} m ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)  # fmt: skip

    def save(state):
        write_json(ckpt, {"settings": settings, "state": state.to_json()})

    r = opt.anneal(crit, anneal_start, iterations=iterations, population=spec["population"],
                   seed=spec["seed"], dwell_choices_s=spec["dwell_choices_s"], temperature=0.02, cooling=0.99,
                   callback=report, resume=resume, on_state=save)  # fmt: skip
    law = laws.compact(r.law)
    variants = None
    if spec.get("variants_stage"):
        law, variants = _variants_stage(name, spec["variants_stage"], law, prior, base, duration_s, progress)
    thirds = None
    if spec.get("thirds_stage"):
        law, thirds = _thirds_stage(name, spec["thirds_stage"], law, variants["criterion_best_m"], prior,
                                    base, duration_s, progress)  # fmt: skip
    refine = None
    if spec.get("dwell_scales"):
        law, refine = _refine_dwells(law, spec["dwell_scales"], prior, base, duration_s,
                                     zero_mean=spec.get("zero_mean", False))  # fmt: skip
    search_s = time.perf_counter() - t0
    limits = laws.GimbalLimits().check(law)
    criterion_start = float(eqx.filter_jit(crit)(start))
    criterion_law = float(r.loss)
    t1 = time.perf_counter()
    seas = rotopt.motion.sea_states(base) if spec.get("criterion") == "sea_states" else [base]
    floors = [floor_of(prior, sea, spec["gimbal_axes"], duration_s) for sea in seas]  # seas[0]: base
    measured = {"designed": verdict(law, prior, base, floors[0], duration_s)}
    for other in spec["compare"]:
        measured[other] = verdict(laws.get(other), prior, base, floors[0], duration_s)
    design = {
        "name": name, "description": spec["description"],
        "command": f"python experiments/design_laws.py {name}", "conditions": _conditions(spec, False),
        "search": {"method": "rotopt.optimize.anneal, " + method, "iterations": iterations,
                   "population": spec["population"], "seed": spec["seed"],
                   "dwell_choices_s": list(spec["dwell_choices_s"]),
                   "criterion_start_m": criterion_start, "criterion_best_m": float(r.loss),
                   "history_m": [float(x) for x in r.history],
                   "ship_stage_first": first, "variants": variants, "thirds": thirds, "refine": refine,
                   "criterion_law_m": criterion_law,
                   "search_s": search_s, "resumed_after": None if resume is None else resume.iteration},
        "limits_met": bool(limits.met), "limits": str(limits), "measured": measured,
    }  # fmt: skip
    if len(seas) > 1:  # the design and the first two compared laws on every sea state, each over its floor
        robust = {}
        for who, lw in (("designed", law), *((o, laws.get(o)) for o in spec["compare"][:2])):
            ex = [measured[who]]
            ex += [verdict(lw, prior, sea, f, duration_s) for sea, f in zip(seas[1:], floors[1:])]
            robust[who] = {"excess_final_m": [e["excess_final_m"] for e in ex],
                           "excess_rms_m": [e["excess_rms_m"] for e in ex]}  # fmt: skip
        fixed = MOTIONS["fixed"]()
        design["sea_states"] = robust
        fixed_floor = floor_of(prior, fixed, spec["gimbal_axes"], duration_s)
        design["fixed_base"] = verdict(law, prior, fixed, fixed_floor, duration_s)
        # ship only a law the search improved (else its start is the ship's law too)
        design["ships"] = bool(criterion_law < criterion_start)
    design["search"]["verdict_s"] = time.perf_counter() - t1
    return {"law": law, "design": design}


def _conditions(spec, calib: bool) -> str:
    text = (f"navigation grade, {spec['motion']} at {LAT_DEG} deg N, {HOURS:g} h, rotopt.covariance at "
            "1 s, every term")  # fmt: skip
    if calib:
        text += ("; calibration: rotopt observe defaults (21 standard coefficients, fixed site every "
                 "10 s, 0.1 m, 0.005 m/s, 1 s steps, 24 h)")  # fmt: skip
    return text


def _gradient_design(name: str, spec: dict, progress: bool) -> dict:
    """The calibration and universal designs: multi-start Adam (``rotopt.optimize``) on a
    designable flip law under the gimbal limits. ``calib``: the smooth calibration time, angles
    and dwells free. ``universal``: one search per weight ``w`` of ``(1 - w) CycleResponse / its
    start value + w Calibration / its start value``, dwells free (the angles keep the navigation
    design's positions), each result judged on both, the law picked by :func:`_pick_universal`."""
    prior = rotopt.imu.grade("navigation")
    base = MOTIONS[spec["motion"]]()
    duration_s = HOURS * 3600.0
    start = spec["start"]()
    limits = laws.GimbalLimits()
    calib = calibration(start, prior, base, **CALIB_SEARCH)
    kw = dict(steps=spec["steps"], starts=spec["starts"], seed=spec["seed"], fields=spec["fields"],
              limits=limits, learning_rate=spec["learning_rate"], init_scale=spec["init_scale"])  # fmt: skip
    search = {"method": f"rotopt.optimize.optimize (Adam, cosine schedule), fields {list(spec['fields'])}",
              "steps": spec["steps"], "starts": spec["starts"], "seed": spec["seed"],
              "learning_rate": spec["learning_rate"], "init_scale": spec["init_scale"],
              "calibration_window": CALIB_SEARCH}  # fmt: skip
    floor = floor_of(prior, base, spec["gimbal_axes"], duration_s)
    t0 = time.perf_counter()
    sweep = None
    if spec["method"] == "calib":
        search["objective"] = "rotopt.objectives.Calibration (smooth time to good, h)"
        r = opt.optimize(calib, start, callback=_progress("calib", spec["steps"], t0, progress), **kw)
        law = r.law.to_flips()
        search.update(criterion_start_h=float(eqx.filter_jit(calib)(start)), criterion_best_h=float(r.loss))
    else:
        n_samples = ob.samples_for(start)
        nav = ob.CycleResponse(prior, base, duration_s=duration_s, n_samples=n_samples, statistic="both")
        scales = (float(eqx.filter_jit(nav)(start)), float(eqx.filter_jit(calib)(start)))
        search["objective"] = (f"(1 - w) CycleResponse(statistic='both', n_samples={n_samples}) / "
                               f"{scales[0]:.1f} m + w Calibration / {scales[1]:.2f} h (their start "
                               f"values), w in {list(spec['weights'])}")  # fmt: skip
        sweep = []
        for w in spec["weights"]:
            report = _progress(f"w={w:g}", spec["steps"], t0, progress)
            front = opt.pareto_sweep(nav, calib, start, (w,), nav_scale=scales[0], calib_scale=scales[1],
                                     callback=report, **kw)  # fmt: skip
            cand = front[0]["law"].to_flips()
            sweep.append({"weight": float(w), "law": cand, **_judge(cand, prior, base, floor, duration_s)})
        law = _pick_universal(sweep, prior, base, floor, duration_s)
    search["search_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    measured = {"designed": _judge(law, prior, base, floor, duration_s)}
    for other in spec["compare"]:
        measured[other] = _judge(laws.get(other), prior, base, floor, duration_s)
    search["verdict_s"] = time.perf_counter() - t1
    checks = limits.check(law)
    design = {
        "name": name, "description": spec["description"],
        "command": f"python experiments/design_laws.py {name}", "conditions": _conditions(spec, True),
        "search": search, "limits_met": bool(checks.met), "limits": str(checks), "measured": measured,
    }  # fmt: skip
    if sweep is not None:
        design["sweep"] = [{k: v for k, v in c.items() if k != "law"} for c in sweep]
    return {"law": law, "design": design}


def _pick_universal(sweep, prior, base, floor, duration_s):
    """The sweep's law that meets both targets (fixed-base excess no worse than ``2axis-5min``'s,
    all good no later than ``2axis-calib``) with the smallest excess; if none does, the one
    nearest to both (smallest worst ratio to its target)."""
    nav_target = verdict(laws.get("2axis-5min"), prior, base, floor, duration_s)["excess_final_m"]
    calib_target = calib_verdict(laws.get("2axis-calib"), prior, base)["time_to_good_h"]

    def ratios(c):
        t = c["calib"]["time_to_good_h"]
        return c["nav"]["excess_final_m"] / nav_target, (math.inf if t is None else t / calib_target)

    meeting = [c for c in sweep if max(ratios(c)) <= 1.0]
    if meeting:
        return min(meeting, key=lambda c: c["nav"]["excess_final_m"])["law"]
    return min(sweep, key=lambda c: max(ratios(c)))["law"]


def design(name: str, iterations: int | None = None, progress: bool = True) -> dict:
    """Design ``name``; returns ``{"law": FlipSequence, "design": {...}}``."""
    spec = DESIGNS[name]
    if spec.get("method") in ("calib", "universal"):
        return _gradient_design(name, spec, progress)
    return _anneal_design(name, spec, iterations, progress)


def pareto_figure(result: dict, path: Path) -> None:
    """Fixed-base excess against time to all good: the sweep, the designed and compared laws."""
    d = result["design"]
    points = [(d["name"] if who == "designed" else who, m["nav"]["excess_final_m"],
               m["calib"]["time_to_good_h"]) for who, m in d["measured"].items()]  # fmt: skip
    front = [(c["nav"]["excess_final_m"], c["calib"]["time_to_good_h"]) for c in d.get("sweep", [])]
    targets = (d["measured"]["2axis-5min"]["nav"]["excess_final_m"],
               d["measured"]["2axis-calib"]["calib"]["time_to_good_h"])  # fmt: skip
    plots.pareto_front(points, front, path, "navigation against calibration, navigation grade, fixed base "
                       f"at {LAT_DEG:g} deg N", never_h=CALIB_VERDICT["hours"], targets=targets)  # fmt: skip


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
    p.add_argument("--figure", type=Path, default=HERE.parent / "docs" / "pareto_front.png",
                   help="2axis-designed-universal: where to draw the Pareto front (PNG)")  # fmt: skip
    p.add_argument("--redraw", action="store_true",
                   help="only redraw the Pareto front from the shipped law file")  # fmt: skip
    p.add_argument("--verdict-on", choices=sorted(MOTIONS), default=None,
                   help="only judge the shipped law NAME and its comparison laws on this motion")  # fmt: skip
    args = p.parse_args(argv)
    if args.redraw:
        doc = json.loads((DESIGNED / f"{args.name}.json").read_text(encoding="utf-8"))
        pareto_figure(doc, args.figure)
        return doc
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
    for who, m in d["measured"].items():
        v, c = m.get("nav", m), m.get("calib")
        line = (f"{who:26s} final {v['final_m']:7.1f} m (excess {v['excess_final_m']:6.1f})  "
                f"rms {v['rms_m']:7.1f} m (excess {v['excess_rms_m']:6.1f})  "
                f"period {v['period_s']} s")  # fmt: skip
        if c is not None:
            line += f"  all good {c['time_to_good_h']} h (slowest {c['slowest']})"
        print(line)
    if d.get("ships", True):
        write(result, args.out or DESIGNED / f"{args.name}.json")
    else:  # a study: the search found nothing better than the law it started from
        path = args.out or Path("rotopt-out") / "design_laws" / f"{args.name}.json"
        write(result, path)
        print(f"{args.name}: no candidate beats its start; the study is in {path}, nothing shipped")
    if "sweep" in d:
        pareto_figure(result, args.figure)
    return result


if __name__ == "__main__":
    main()
