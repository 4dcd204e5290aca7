"""``rotopt optimize``: design a rotation law by gradient descent (:mod:`rotopt.optimize`).

``rotopt optimize --objective nav|calib|both [--config design.toml] [--out DIR] [--steps N]
[--starts K] [--hours H] [--seed S] [--fresh]`` starts from a library flip law, runs two stages
on the search objective and writes into ``--out`` (default ``./rotopt-out/optimize/``):

1. **Anneal** (``[anneal] iterations``, 0 to skip): :func:`rotopt.optimize.anneal` moves the
   flip angles on the 90 deg lattice (each gimbal's net turn kept) and each step's dwell among
   ``dwell_choices_s``, the discrete moves gradient descent cannot make (a 90 deg flip into a
   180 deg one).
2. **Refine**: the annealed law made designable (:meth:`rotopt.laws.DesignedFlips.from_flips`),
   multi-start Adam under the gimbal limits.

Outputs:

* ``law.json``: the law (:func:`rotopt.laws.save`; ``rotopt.laws.load`` reads it back
  bit-exactly) plus ``"design"``: the limits met/violated with their worst values, the objective
  values of the design and of every library law compared (same objectives), the configuration,
  the loss history's summary and the wall time.
* ``gimbal_commands.csv``: ``t_s``, each gimbal's angle (deg) and rate (deg/s) over one cycle,
  every ``report.command_dt_s``.
* ``loss_history.png``, ``gimbal_angles.png``; ``position_error.png`` (nav, both: the design,
  the compared library laws and the law-invariant floor); ``sigma_k.png`` (calib, both: the
  slowest coefficient's sigma_k, the design against ``2axis-16pos`` and ``2axis-calib``);
  ``pareto_front.png`` (both: fixed-base excess against the time until all are good, for the
  design and every compared law).
* ``anneal.json``: the anneal's state after every iteration; ``checkpoint.eqx`` /
  ``checkpoint.json``: the Adam state every ``search.checkpoint_every`` steps (atomic writes).
  A rerun with the same configuration resumes from them (``--fresh`` starts over) and ends
  with the same law as an uninterrupted run.

The configuration (TOML, every key optional; see :data:`DEFAULTS` and ``docs/design.md``)::

    [law]     start = "2axis-16pos" (nav, calib) | "2axis-calib" (both);
              fields = ["raw_angles", "raw_dwell", "raw_rate", "raw_ramp"]
    [limits]  max_rate_dps = 10.0; max_accel_dps2 = 10.0; min_dwell_s = 10.0
    [prior]   grade = "navigation"
    [motion]  lat_deg = 58.0                      (fixed base)
    [nav]     criterion = "response" | "covariance" | "cycle"; statistic = "both" | "rms" | "final";
              hours = 24.0; dt_s = 1.0 (the covariance's step); save_dt_s = 600.0
    [calib]   hours = 16.0; dt_s = 5.0; interval_s = 10.0; save_dt_s = 600.0; fields = [...]
    [anneal]  iterations = 30; population = 16; temperature = 0.02;
              dwell_choices_s = [20.0, 40.0, 60.0, 80.0, 100.0, 150.0, 200.0, 300.0]
    [search]  steps = 20; starts = 2; learning_rate = 0.02; init_scale = 0.05; seed = 0;
              penalty_weight = 1000.0; checkpoint_every = 5; calib_weight = 0.5
    [report]  compare = ["none", "2axis-5min", "2axis-16pos"]; command_dt_s = 0.1

``--steps``, ``--starts``, ``--hours`` (the horizon of every objective) and ``--seed`` override
the file.
"""

import copy
import json
import math
import time
import tomllib
from pathlib import Path

import equinox as eqx
import jax
import numpy as np
from tqdm import tqdm

import rotopt
from rotopt import files, kalman, laws, plots
from rotopt import objectives as ob
from rotopt import optimize as opt
from rotopt.cli.limits import fail, output_folder, seed

DEFAULTS = {
    "law": {"start": "2axis-16pos", "fields": list(laws.DesignedFlips.trainable_fields)},
    "limits": {"max_rate_dps": 10.0, "max_accel_dps2": 10.0, "min_dwell_s": 10.0},
    "prior": {"grade": "navigation"},
    "motion": {"lat_deg": 58.0},
    "nav": {"criterion": "response", "statistic": "both", "hours": 24.0, "dt_s": 1.0, "save_dt_s": 600.0},
    "calib": {"hours": 16.0, "dt_s": 5.0, "interval_s": 10.0, "save_dt_s": 600.0,
              "fields": list(kalman.STANDARD)},
    "anneal": {"iterations": 30, "population": 16, "temperature": 0.02,
               "dwell_choices_s": [20.0, 40.0, 60.0, 80.0, 100.0, 150.0, 200.0, 300.0]},
    "search": {"steps": 20, "starts": 2, "learning_rate": 0.02, "init_scale": 0.05, "seed": 0,
               "penalty_weight": 1000.0, "checkpoint_every": 5, "calib_weight": 0.5},
    "report": {"compare": ["none", "2axis-5min", "2axis-16pos"], "command_dt_s": 0.1},
}  # fmt: skip
"""Every configuration key and its default (the TOML file overrides any of them); ``[law] start``
is the objective's, :data:`STARTS`."""
STARTS = {"nav": "2axis-16pos", "calib": "2axis-16pos", "both": "2axis-calib"}
"""The default ``[law] start`` of each objective. ``both`` starts from a law that calibrates
every coefficient, ``2axis-calib``: from ``2axis-16pos``, which never calibrates the x and y
gyro biases, the weighted sum scaled by the start's values is a poor guide (its defaults gave a
final excess of 831.5 m, not all good in 16 h; from ``2axis-calib``, 487.8 m and all good in
8.67 h)."""
CALIB_BASELINES = ("2axis-16pos", "2axis-calib")
NAV_CRITERIA = ("response", "covariance", "cycle")
"""``[nav] criterion``: what the search minimizes (the report always uses the covariance):
``response`` :class:`rotopt.objectives.CycleResponse` (deterministic error from one cycle,
propagated exactly: fast, exact on a fixed base), ``covariance`` the full covariance at
``dt_s`` (every term; keep ``dt_s`` at half the ramp or less, 1 s for the 2 s ramps of the
default limits: larger steps alias the ramps and overstate the gyro-delay term), ``cycle``
:class:`rotopt.objectives.CycleCriterion` (first order, the cheapest)."""
_KINDS = {int: "a whole number", float: "a number", str: "a string", list: "a list", bool: "true or false"}


def add_parser(sub) -> None:
    p = sub.add_parser(
        "optimize",
        help="design a rotation law by gradient descent (navigation error, calibration time or both)",
        description="Design a rotation law by multi-start gradient descent through the error "
        "covariance (nav) and/or the Kalman covariance channel (calib), under gimbal limits.",
    )
    p.add_argument("--objective", choices=("nav", "calib", "both"), required=True, help="what to minimize")
    p.add_argument("--config", type=Path, default=None, help="design TOML file (see docs/design.md)")
    p.add_argument("--out", type=Path, default=Path("rotopt-out/optimize"), help="output folder")
    p.add_argument("--steps", type=int, default=None, help="optimizer steps (overrides [search] steps)")
    p.add_argument("--starts", type=int, default=None, help="random starts (overrides [search] starts)")
    p.add_argument("--hours", type=float, default=None, help="horizon of every objective, h (overrides)")
    p.add_argument("--seed", type=seed, default=None, help="seed of the random starts (overrides)")
    p.add_argument("--fresh", action="store_true", help="ignore a checkpoint in --out and start over")


def _merge(base: dict, extra: dict, where: str) -> dict:
    out = copy.deepcopy(base)
    for section, values in extra.items():
        if section not in base:
            fail(f"{where}: unknown section [{section}] (known: {', '.join(base)})")
        if not isinstance(values, dict):
            fail(f"{where}: [{section}] must be a table")
        for key, value in values.items():
            if key not in base[section]:
                fail(f"{where}: [{section}] unknown key {key!r} (known: {', '.join(base[section])})")
            want = type(base[section][key])
            if want is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if not isinstance(value, want) or isinstance(value, bool) != (want is bool):
                fail(f"{where}: [{section}] {key} must be {_KINDS[want]}, got {value!r}")
            out[section][key] = value
    return out


def load_config(args) -> dict:
    """The defaults, then the TOML file, then the command-line overrides; checked."""
    cfg = copy.deepcopy(DEFAULTS)
    cfg["law"]["start"] = STARTS[args.objective]
    if args.config is not None:
        where = f"--config {args.config}"
        try:
            extra = tomllib.loads(Path(args.config).read_text(encoding="utf-8"))
        except OSError as err:
            fail(f"{where}: cannot read ({err.strerror or err})")
        except tomllib.TOMLDecodeError as err:
            fail(f"{where}: not TOML ({err})")
        cfg = _merge(cfg, extra, where)
    s = cfg["search"]
    for name in ("steps", "starts", "seed"):
        if getattr(args, name) is not None:
            s[name] = getattr(args, name)
    if args.hours is not None:
        cfg["nav"]["hours"] = cfg["calib"]["hours"] = float(args.hours)
    _check(cfg)
    return cfg


def _check(cfg) -> None:
    s = cfg["search"]
    for name, lo in (("steps", 1), ("starts", 1), ("checkpoint_every", 1)):
        if s[name] < lo:
            fail(f"[search] {name} must be >= {lo}, got {s[name]}")
    for name in ("learning_rate", "penalty_weight"):
        if not (math.isfinite(s[name]) and s[name] > 0.0):
            fail(f"[search] {name} must be a finite positive number, got {s[name]}")
    a = cfg["anneal"]
    if a["iterations"] < 0 or a["population"] < 1:
        fail(f"[anneal] iterations must be >= 0 and population >= 1, got {a['iterations']}, "
             f"{a['population']}")  # fmt: skip
    if not (math.isfinite(a["temperature"]) and a["temperature"] > 0.0):
        fail(f"[anneal] temperature must be a finite positive number, got {a['temperature']}")
    d = a["dwell_choices_s"]
    if not d or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in d) or min(d) < (
        cfg["limits"]["min_dwell_s"]
    ):
        fail(f"[anneal] dwell_choices_s must be dwells of at least [limits] min_dwell_s, s, got {d}")
    if not 0.0 <= s["calib_weight"] <= 1.0:
        fail(f"[search] calib_weight must be in [0, 1], got {s['calib_weight']}")
    for section in ("nav", "calib"):
        c = cfg[section]
        if not (math.isfinite(c["hours"]) and 0.0 < c["hours"] <= 48.0):
            fail(f"[{section}] hours must be in (0, 48], got {c['hours']}")
        if not (math.isfinite(c["dt_s"]) and 1e-3 <= c["dt_s"] <= 60.0):
            fail(f"[{section}] dt_s must be within [0.001, 60] s, got {c['dt_s']}")
    if cfg["nav"]["criterion"] not in NAV_CRITERIA:
        fail(f"[nav] criterion must be one of {', '.join(NAV_CRITERIA)}, got {cfg['nav']['criterion']!r}")
    if cfg["nav"]["statistic"] not in ob.STATISTICS:
        fail(f"[nav] statistic must be one of {', '.join(ob.STATISTICS)}, got {cfg['nav']['statistic']!r}")
    start = laws.get(cfg["law"]["start"])
    if not isinstance(start, laws.FlipSequence):
        fail(f"[law] start must be a flip law to design from, got {cfg['law']['start']!r}")
    for name in cfg["report"]["compare"]:
        laws.get(name)
    if cfg["report"]["command_dt_s"] <= 0.0:
        fail(f"[report] command_dt_s must be positive, got {cfg['report']['command_dt_s']}")


def _horizon(c) -> float:
    """Hours to seconds, on whole multiples of the saving (and of the calibration interval)."""
    save = c["save_dt_s"]
    return max(1, round(c["hours"] * 3600.0 / save)) * save


def build(cfg, objective: str):
    """``(start_law, limits, prior, base, nav, calib, search_objective)`` from the configuration."""
    lim = cfg["limits"]
    limits = laws.GimbalLimits(max_rate_dps=lim["max_rate_dps"], max_accel_dps2=lim["max_accel_dps2"],
                               min_dwell_s=lim["min_dwell_s"])  # fmt: skip
    start = laws.DesignedFlips.from_flips(laws.get(cfg["law"]["start"]), limits)
    prior = rotopt.imu.grade(cfg["prior"]["grade"])
    base = rotopt.motion.Stationary(lat_deg=cfg["motion"]["lat_deg"])
    n = cfg["nav"]
    nav_duration = _horizon(n)
    flips = laws.get(cfg["law"]["start"])
    longest = max(cfg["anneal"]["dwell_choices_s"] + [float(np.max(flips.dwell_s))])
    stretched = eqx.tree_at(lambda m: m.dwell_s, flips, np.full(len(flips.step_axes), longest))
    # samples for the start, and for the longest law the anneal can make (every dwell its longest)
    n_samples = max(ob.samples_for(start), ob.samples_for(stretched, spare=1.0))
    nav_cov = ob.Navigation(prior, base, duration_s=nav_duration, dt_s=n["dt_s"], save_dt_s=n["save_dt_s"],
                            statistic=n["statistic"])  # fmt: skip
    if n["criterion"] == "cycle":
        nav_search = ob.CycleCriterion(prior, base, duration_s=nav_duration, save_dt_s=n["save_dt_s"],
                                       n_samples=n_samples, statistic=n["statistic"])  # fmt: skip
    elif n["criterion"] == "response":
        nav_search = ob.CycleResponse(prior, base, duration_s=nav_duration, save_dt_s=n["save_dt_s"],
                                      n_samples=n_samples, statistic=n["statistic"])  # fmt: skip
    else:
        nav_search = nav_cov
    c = cfg["calib"]
    model = kalman.CalibrationModel(start, base, prior, fields=tuple(c["fields"]),
                                    reference=kalman.FixedSite(interval_s=c["interval_s"]))  # fmt: skip
    calib = ob.Calibration(model, duration_s=_horizon(c), dt_s=c["dt_s"], save_dt_s=c["save_dt_s"])
    if objective == "nav":
        search_obj = nav_search
    elif objective == "calib":
        search_obj = calib
    else:
        w = cfg["search"]["calib_weight"]
        scales = (float(eqx.filter_jit(nav_search)(start)), max(float(calib(start)), 1e-3))
        search_obj = ob.Weighted((nav_search, calib), weights=(1.0 - w, w), scales=scales)
    return start, limits, prior, base, nav_cov, calib, search_obj


def _fingerprint(cfg, objective) -> dict:
    return {"objective": objective, "config": cfg, "rotopt_version": rotopt.__version__}


def _after_step(step: int) -> None:
    """Called after every step (a test hook: an interrupt lands here)."""


def _after_iteration(iteration: int) -> None:
    """Called after every anneal iteration, before its state is saved (a test hook)."""


def _anneal(search_obj, cfg, objective, out: Path, fresh: bool):
    """Stage 1: the library start annealed (``[anneal]``), its state in ``anneal.json`` after every
    iteration and resumed from there. Returns ``(flip law, summary)``."""
    a, flips = cfg["anneal"], laws.get(cfg["law"]["start"])
    if a["iterations"] == 0:
        return flips, None
    # what the anneal depends on: not the descent's or the report's settings
    cut = {k: v for k, v in cfg.items() if k != "report"}
    cut["search"] = {k: cfg["search"][k] for k in ("seed", "calib_weight")}
    path, fp = out / "anneal.json", _fingerprint(cut, objective)
    saved = files.read_json(path)
    resume = None
    if not fresh and isinstance(saved, dict) and saved.get("fingerprint") == fp:
        resume = opt.AnnealState.from_json(saved["state"])
    with tqdm(total=a["iterations"], initial=0 if resume is None else resume.iteration, desc="anneal",
              unit="it", dynamic_ncols=True) as bar:  # fmt: skip

        def report(it, best, _law):
            bar.set_postfix(best=f"{best:.4g}")
            bar.update(1)
            _after_iteration(it + 1)

        def save(state):
            files.write_json(path, {"fingerprint": fp, "state": state.to_json()})

        r = opt.anneal(search_obj, flips, iterations=a["iterations"], population=a["population"],
                       seed=cfg["search"]["seed"], dwell_choices_s=tuple(map(float, a["dwell_choices_s"])),
                       temperature=a["temperature"], callback=report, resume=resume,
                       on_state=save)  # fmt: skip
    law = laws.compact(r.law)
    return law, {"iterations": a["iterations"], "best_loss": r.loss, "history": [float(x) for x in r.history]}


def _search(search, cfg, objective, out: Path, fresh: bool):
    s = cfg["search"]
    state = search.init(jax.random.key(s["seed"]), s["starts"], s["init_scale"])
    ckpt, meta = out / "checkpoint.eqx", out / "checkpoint.json"
    fp = _fingerprint(cfg, objective)
    saved = files.read_json(meta)
    if not fresh and ckpt.exists() and isinstance(saved, dict) and saved.get("fingerprint") == fp:
        state = eqx.tree_deserialise_leaves(ckpt, state)

    def save(state):
        with files.atomic_path(ckpt) as tmp:
            eqx.tree_serialise_leaves(tmp, state)
        files.write_json(meta, {"fingerprint": fp, "done": int(state.step) >= s["steps"]})

    taken = int(state.step)
    best = float(np.nanmin(np.asarray(state.best_loss))) if taken else math.inf
    with tqdm(total=s["steps"], initial=taken, desc="optimize", unit="step", dynamic_ncols=True) as bar:
        for k in range(taken, s["steps"]):
            state = search.step(state)
            loss = np.asarray(state.history[k])
            best = min(best, float(np.nanmin(loss)))
            bar.set_postfix(loss=f"{float(np.nanmin(loss)):.4g}", best=f"{best:.4g}")
            bar.update(1)
            if (k + 1) % s["checkpoint_every"] == 0 or k + 1 == s["steps"]:
                save(state)
            _after_step(k + 1)
    return state


def gimbal_commands(law, dt_s: float):
    """``(t_s, angles_deg (n, g), rates_dps (n, g))`` over one cycle every ``dt_s``."""
    period = float(law.period_s)
    n = int(math.floor(period / dt_s + 1e-9)) + 1
    ts = np.arange(n) * dt_s
    theta, rate = _angles_and_rates(law, jax.numpy.asarray(ts))
    return ts, np.degrees(np.asarray(theta)), np.degrees(np.asarray(rate))


@eqx.filter_jit
def _angles_and_rates(law, ts):
    return jax.vmap(lambda t: jax.jvp(law.angles_rad, (t,), (jax.numpy.ones_like(t),)))(ts)


def _write_commands(path, law, dt_s) -> None:
    ts, theta, rate = gimbal_commands(law, dt_s)
    head = ["t_s"] + [f"angle_{k}_{a}_deg" for k, a in enumerate(law.axes)]
    head += [f"rate_{k}_{a}_dps" for k, a in enumerate(law.axes)]
    rows = [",".join(head)]
    for i, t in enumerate(ts):
        rows.append(",".join([f"{t:.6f}"] + [f"{v:.9f}" for v in theta[i]] + [f"{v:.9f}" for v in rate[i]]))
    files.write_text(path, "\n".join(rows) + "\n")


def run(args) -> int:
    t0 = time.perf_counter()
    cfg = load_config(args)
    out = output_folder(args.out)
    start, limits, prior, base, nav, calib, search_obj = build(cfg, args.objective)
    annealed, anneal_summary = _anneal(search_obj, cfg, args.objective, out, args.fresh)
    start = laws.DesignedFlips.from_flips(annealed, limits)
    s = cfg["search"]
    search = opt.Search(search_obj, start, steps=s["steps"], fields=tuple(cfg["law"]["fields"]),
                        limits=limits, learning_rate=s["learning_rate"],
                        penalty_weight=s["penalty_weight"])  # fmt: skip
    state = _search(search, cfg, args.objective, out, args.fresh)
    result = search.result(state)
    law = result.law
    plots.loss_history(np.asarray(result.history), out / "loss_history.png",
                       f"rotopt optimize --objective {args.objective}: loss of every start",
                       anneal=None if anneal_summary is None else anneal_summary["history"])  # fmt: skip
    ts, theta, _ = gimbal_commands(law, max(cfg["report"]["command_dt_s"], float(law.period_s) / 4000.0))
    plots.gimbal_angles(
        ts, theta, law.axes, out / "gimbal_angles.png", "designed law: gimbal angles, one cycle"
    )
    _write_commands(out / "gimbal_commands.csv", law, cfg["report"]["command_dt_s"])
    values = {"search_loss": result.loss}  # objective + limits penalty of the best law
    compared = {}
    if args.objective in ("nav", "both"):
        floor = nav.floor(law.axes)
        nav_f = nav.with_floor(law.axes, floor=floor)
        (t, h), values["nav"] = nav_f.series_and_values(law)
        series = [("designed", t, h)]
        for name in cfg["report"]["compare"]:
            (t, h), compared.setdefault(name, {})["nav"] = nav_f.series_and_values(laws.get(name))
            series.append((name, t, h))
        plots.design_position_error([(n, np.asarray(t), np.asarray(h)) for n, t, h in series],
                                    (np.asarray(floor.t_s), np.asarray(floor.horizontal_rms_m)),
                                    out / "position_error.png",
                                    f"expected RMS horizontal error, {prior.name} grade, "
                                    "fixed base")  # fmt: skip
    if args.objective in ("calib", "both"):
        (t, sg), values["calib"] = calib.sigma_and_values(law)
        curves = [("designed", t, sg)]
        for name in CALIB_BASELINES:
            (t, sg), compared.setdefault(name, {})["calib"] = calib.sigma_and_values(laws.get(name))
            curves.append((name, t, sg))
        plots.design_sigma(
            [(n, np.asarray(t), np.max(np.asarray(sg), axis=1)) for n, t, sg in curves],
            out / "sigma_k.png",
            "slowest calibrated coefficient: max over coefficients of σ_k",
        )
    if args.objective == "both":
        _pareto(values, compared, nav_f, calib, cfg, out / "pareto_front.png")
    checks = limits.check(law)
    doc_path = out / "law.json"
    laws.save(law, doc_path)
    doc = json.loads(doc_path.read_text(encoding="utf-8"))
    doc["design"] = {
        "objective": args.objective,
        "limits": {"met": checks.met, "checks": checks.as_dict()},
        "values": values,
        "compared": compared,
        "config": cfg,
        "anneal": anneal_summary,
        "search": {"steps": int(state.step), "best_start": result.best_start, "best_loss": result.loss,
                   "start_losses": [float(x) for x in result.start_losses]},
        "wall_s": time.perf_counter() - t0,
        "rotopt_version": rotopt.__version__,
    }  # fmt: skip
    files.write_json(doc_path, _finite(doc))
    print(
        json.dumps({"law": str(doc_path), "values": values, "limits_met": checks.met}, indent=1, default=str)
    )
    return 0


def _pareto(values, compared, nav_f, calib, cfg, path) -> None:
    """Navigation excess against calibration time: the design and every compared law (the
    objectives a law was not compared on are evaluated here, so every point has both)."""
    points = [("designed", values["nav"]["excess_final_m"], values["calib"]["time_to_good_h"])]
    for name, v in compared.items():
        other = laws.get(name)
        if "nav" not in v:
            v["nav"] = nav_f.values(other)
        if "calib" not in v:
            v["calib"] = calib.values(other)
        points.append((name, v["nav"]["excess_final_m"], v["calib"]["time_to_good_h"]))
    title = (f"navigation against calibration: design and library laws ({cfg['nav']['hours']:g} h "
             f"navigation, {cfg['calib']['hours']:g} h calibration window)")  # fmt: skip
    plots.pareto_front(points, [], path, title, never_h=cfg["calib"]["hours"])


def _finite(x):
    """JSON-ready: non-finite floats as strings."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x
