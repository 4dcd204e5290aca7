"""``rotopt observe`` builds the augmented Kalman filter of one law (:mod:`rotopt.kalman`): the
navigation errors plus the chosen IMU coefficients (``--states``), position and velocity
differences against a reference (``--reference fixed|gnss|tandem``), and runs its covariance
channel over ``--hours``. It writes, into ``--out`` (default ``./rotopt-out/observe/``):

* ``sigma.png``: sigma_k = sqrt(P_k/P_0) of every calibrated coefficient vs time, one panel per
  coefficient field, the review's grade bands shaded (tandem: the first SINS's coefficients).
* ``time_to_good.md`` and ``time_to_good.json``: per state its prior 1-sigma (datasheet units),
  final sigma_k, grade, and the time it first becomes good (sigma_k < 0.1); the JSON also holds
  the config, the SOM result and the smallest eigenvalue of the scaled covariance.
* ``som.png`` (laws that dwell, fixed base, one SINS): the singular values of the stripped
  observability matrix over one cycle with the rank threshold; its rank, gap and the states
  wholly in its unobservable subspace are in the JSON and printed.

The prior is a grade (``--grade``) or 1-sigma datasheet values (``--imu-file``), as for
``rotopt compare``; its white noise and rate random walk are the filter's process noise.
"""

import dataclasses
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax
import numpy as np

import rotopt
from rotopt import coefficients, files, kalman, observability, plots
from rotopt.cli.common import (
    add_law_options,
    add_motion_options,
    add_prior_options,
    build_law,
    build_motion,
    build_prior,
    check_divides,
    check_motion,
    chosen_law,
    fail,
    horizon_s,
    library_default,
    stage,
    warn_if_still,
)
from rotopt.cli.limits import SECONDS_PER_STEP, check_run_size, in_range, output_folder

DT_S = library_default(kalman.covariance_channel, "dt_s")
RTOL = library_default(observability.stripped_observability, "rtol")
SECOND_LAW = "2axis-16pos"
"""The other SINS's library law of a tandem reference when ``--second-law`` is not given."""


def _default(cls, name: str) -> float:
    """The default of field ``name`` of the reference class ``cls``."""
    return next(f.default for f in dataclasses.fields(cls) if f.name == name)


def _defaults_text(name: str) -> str:
    """``fixed 0.1, gnss 2, tandem 0.01``: the library's defaults of a reference noise field."""
    return ", ".join(f"{key} {_default(cls, name):g}" for key, cls in kalman.REFERENCES.items())


def add_parser(sub) -> None:
    o = sub.add_parser(
        "observe",
        help="observability of calibrated IMU coefficients under one law (Kalman covariance channel, SOM)",
        description="Augmented Kalman filter of the navigation errors and chosen IMU coefficients, fed with "
        "position and velocity differences against a reference: sigma_k = sqrt(P_k/P_0) histories with the "
        "review's grades, the time each coefficient first becomes good (sigma_k < 0.1) and, for laws that "
        "dwell on a fixed base, the rank of the stripped observability matrix.",
    )
    add_law_options(o, default="2axis-calib")
    o.add_argument(
        "--states",
        default="standard",
        metavar="FIELDS",
        help="calibrated coefficients: 'standard' (biases, scale factors, gyro axis angles, "
        "accelerometer non-orthogonalities), 'all', or comma-separated rotopt.ImuErrors fields: "
        f"{', '.join(kalman.CALIBRATABLE)}",
    )
    o.add_argument("--hours", type=float, default=24.0, help="horizon, h (default 24)")
    o.add_argument(
        "--reference",
        choices=tuple(kalman.REFERENCES),
        default="fixed",
        help="site coordinates and zero velocity (fixed base only), GNSS, or a second rotating "
        "SINS with another law (tandem); default fixed",
    )
    o.add_argument(
        "--second-law", default=None, help=f"tandem: the other SINS's library law (default {SECOND_LAW})"
    )
    o.add_argument("--interval-s", type=float, default=10.0, help="time between measurements, s (default 10)")
    o.add_argument(
        "--position-std-m",
        type=float,
        default=None,
        help=f"reference position noise, 1-sigma, m (default: {_defaults_text('position_std_m')})",
    )
    o.add_argument(
        "--velocity-std-mps",
        type=float,
        default=None,
        help=f"reference velocity noise, 1-sigma, m/s (default: {_defaults_text('velocity_std_mps')})",
    )
    add_prior_options(o)
    add_motion_options(o)
    o.add_argument(
        "--vertical",
        choices=("free", "held"),
        default=None,
        help="free vertical channel with the height measured (default with fixed and gnss), or height "
        "held (default with tandem, where the two systems' common vertical error is never seen)",
    )
    o.add_argument(
        "--dt-s",
        type=float,
        default=DT_S,
        help=f"integration step, s (divides --interval-s; default {DT_S:g})",
    )
    o.add_argument(
        "--save-dt-s",
        type=float,
        default=60.0,
        help="output spacing, s, also the resolution of the time to good (default 60)",
    )
    o.add_argument(
        "--rtol",
        type=float,
        default=RTOL,
        help=f"SOM rank threshold, relative (default {RTOL:.0e})".replace("e-0", "e-"),
    )
    o.add_argument("--out", type=Path, default=Path("rotopt-out/observe"), help="output folder")


def _fields(text: str) -> tuple[str, ...]:
    key = text.strip().lower()
    if key == "standard":
        return kalman.STANDARD
    if key == "all":
        return kalman.CALIBRATABLE
    names = tuple(n.strip() for n in text.split(","))
    for n in names:
        if n not in kalman.CALIBRATABLE:
            fail(
                f"--states: {n!r} is not a coefficient field; expected 'standard', 'all' or some of "
                f"{', '.join(kalman.CALIBRATABLE)}"
            )
    return names


def _check(args) -> float:
    """Validate the grid and reference options; returns the horizon, s."""
    check_motion(args)
    duration_s = horizon_s(args.hours, args.save_dt_s)
    interval = in_range("interval-s", args.interval_s)
    check_divides("dt-s", in_range("dt-s", args.dt_s), interval, of="the measurement interval")
    check_divides("interval-s", interval, args.save_dt_s)
    if args.reference == "fixed" and args.motion != "stationary":
        fail("--reference: 'fixed' (site coordinates) needs --motion stationary; use gnss or tandem")
    if args.reference != "tandem" and args.second_law is not None:
        fail("--second-law: applies to --reference tandem only")
    if not (math.isfinite(args.rtol) and 0.0 < args.rtol < 1.0):
        fail(f"--rtol: must be in (0, 1), got {args.rtol}")
    for option in ("position_std_m", "velocity_std_mps"):
        value = getattr(args, option)
        if value is not None:
            in_range(option.replace("_", "-"), value)
    return duration_s


def _reference(args):
    """The reference of ``--reference`` (the library's noise defaults where not given) and its
    config record."""
    cls = kalman.REFERENCES[args.reference]
    given = {"position_std_m": args.position_std_m, "velocity_std_mps": args.velocity_std_mps}
    kw = {k: _default(cls, k) if v is None else v for k, v in given.items()}
    kw["interval_s"] = args.interval_s
    if cls is kalman.Tandem:
        second = args.second_law or SECOND_LAW
        law, _ = build_law(second, [])
        return kalman.Tandem(law, **kw), {"kind": cls.name, "second_law": second, **kw}
    return cls(**kw), {"kind": cls.name, **kw}


def _rows_markdown(rows, hours: float) -> str:
    lines = [
        f"| state | prior 1-sigma | final sigma_k | grade at {hours:g} h | good after, h |",
        "|---|--:|--:|---|--:|",
    ]
    for r in rows:
        ttg = "never" if r["time_to_good_h"] is None else f"{r['time_to_good_h']:.2f}"
        prior = f"{r['prior_std']:.3g} {r['prior_unit']}"
        lines.append(f"| {r['state']} | {prior} | {r['final_sigma_ratio']:.3g} | {r['grade']} | {ttg} |")
    return "\n".join(lines) + "\n"


def run(args) -> int:
    duration_s = _check(args)
    fields = _fields(args.states)
    law, law_name, law_params, _, law_text = chosen_law(args)
    reference, reference_record = _reference(args)
    n_sins = len(reference.laws(law))
    n_states = n_sins * (9 + coefficients.size(fields))
    # The covariance channel's cost grows with the square of the states (30 in the measurement).
    per_step = SECONDS_PER_STEP["observe"] * (n_states / 30.0) ** 2
    grid = f"--hours {args.hours:g} at --dt-s {args.dt_s:g} with {n_states} states"
    check_run_size(grid, duration_s / args.dt_s, per_step, duration_s / args.save_dt_s * (n_states + 2))
    prior, prior_record, prior_label = build_prior(args)
    base, motion_record, motion_label = build_motion(args)
    warn_if_still(law_name, law, duration_s)
    out = output_folder(args.out)
    if args.vertical is None:
        args.vertical = reference.default_vertical
    model = kalman.CalibrationModel(
        law, base, prior, fields=fields, reference=reference, vertical=args.vertical
    )
    config = {
        "law": law_name,
        "law_params": law_params,
        "states": list(fields),
        "prior": prior_record,
        "motion": motion_record,
        "reference": reference_record,
        "vertical": args.vertical,
        "hours": args.hours,
        "dt_s": args.dt_s,
        "save_dt_s": args.save_dt_s,
        "labels": list(model.labels),
        "rotopt_version": rotopt.__version__,
    }
    wall_s = {}
    kw = dict(duration_s=duration_s, dt_s=args.dt_s, save_dt_s=args.save_dt_s)
    som_wanted = n_sins == 1 and args.motion == "stationary"

    drawn = []  # what this run has written before the channel is done

    def som_of():
        # In a second thread, beside the covariance channel: each is mostly compiling at first,
        # and the figure is drawn while the channel runs (the main thread draws nothing before
        # this returns).
        t0 = time.perf_counter()
        try:
            som = observability.stripped_observability(model, args.rtol, duration_s)
        except ValueError as err:  # a law without dwells: the SOM does not apply
            return None, str(err)
        finally:
            wall_s["stripped observability matrix (beside the channel)"] = time.perf_counter() - t0
        title = (
            f"Stripped observability matrix, {law_text}: the "
            f"{len(som.dwell_times_s)} of {len(law.dwell_times_s())} dwells within {args.hours:g} h"
        )
        plots.som_singular_values(som.singular_values, som.rank, som.rtol, out / "som.png", title)
        drawn.append("som.png")
        return som, None

    try:
        with ThreadPoolExecutor(max_workers=1) as pool:
            som_job = pool.submit(som_of) if som_wanted else None
            with stage(f"covariance channel, {model.n_states} states over {args.hours:g} h", wall_s):
                result = jax.block_until_ready(kalman.covariance_channel(model, **kw))
            som, som_note = som_job.result() if som_wanted else (None, "the SOM is computed for one SINS on "
                                                                   "a fixed base")  # fmt: skip
    except KeyboardInterrupt:
        done = f"{', '.join(drawn)} written, nothing else" if drawn else "nothing written"
        print(f"rotopt: interrupted; {done}", file=sys.stderr)
        return 130
    sigma = np.asarray(result.sigma_ratio)
    if not np.all(np.isfinite(sigma)):
        raise ValueError("the covariance channel diverged (non-finite sigma); try a smaller --dt-s")

    rows = observability.summary_rows(model, result)
    # Latitude and longitude errors: their prior as given, in metres (N, E).
    metres = {"dlat": float(model.nav_std[6]), "dlon": float(model.nav_std[7])}
    for r in rows:
        name = r["state"].split(":")[-1]
        shown = (
            (metres[name], "m")
            if name in metres
            else coefficients.datasheet_value(r["state"], r["prior_std_si"])
        )
        r["prior_std"], r["prior_unit"] = shown
    coef = [r for r in rows if "[" in r["state"]]
    n_good = sum(r["grade"] == "good" for r in coef)
    if som is not None:
        som_record = {
            "rank": som.rank,
            "n_states": som.n_states,
            "rtol": som.rtol,
            "gap": som.gap if math.isfinite(som.gap) else None,
            "singular_values": som.singular_values.tolist(),
            "dwell_times_s": som.dwell_times_s.tolist(),
            "dwells_per_cycle": len(law.dwell_times_s()),
            "covers": "the dwell positions that begin within the horizon",
            "unobservable": [lab for lab, s in zip(som.labels, som.unobservable_share) if s > 0.99],
            "unobservable_share": dict(zip(som.labels, som.unobservable_share.tolist())),
        }
    else:
        som_record = {"rank": None, "note": som_note}

    where = (
        f"{law_text}, {prior_label}, {motion_label}, {args.reference} reference "
        f"every {args.interval_s:g} s"
    )
    table = _rows_markdown(rows, args.hours)
    files.write_json(
        out / "time_to_good.json",
        {
            "config": config,
            "states": rows,
            "som": som_record,
            "good_coefficients": n_good,
            "n_coefficients": len(coef),
            "min_eigenvalue": float(np.min(np.asarray(result.min_eigenvalue))),
            "wall_s": wall_s,
        },
    )
    where = f"{where}, {args.hours:g} h"
    files.write_text(out / "time_to_good.md", f"# rotopt observe: {where}\n\n{table}")
    n_block = model.n_block
    block_labels = [lab.split(":")[-1] for lab in model.labels[:n_block]]
    series = {"t_s": np.asarray(result.t_s), "sigma_ratio": sigma[:, :n_block]}
    sins = " (SINS 1)" if n_sins > 1 else ""
    plots.sigma_history(
        series, fields, block_labels, out / "sigma.png", f"Coefficient observability{sins}: {where}"
    )
    written = ["time_to_good.json", "time_to_good.md", "sigma.png"]
    if som is not None:
        written.append("som.png")
    print(table, end="")
    print(f"{n_good}/{len(coef)} coefficients good after {args.hours:g} h")
    if som is not None:
        hidden = ", ".join(som_record["unobservable"]) or "none"
        seen = f"the {len(som.dwell_times_s)} of {som_record['dwells_per_cycle']} dwell positions"
        print(
            f"SOM rank {som.rank}/{som.n_states} (rtol {som.rtol:g}) over {seen} within {args.hours:g} h; "
            f"unobservable: {hidden}"
        )
    print(f"rotopt: wrote {out}/{', '.join(written)}", file=sys.stderr)
    return 0
