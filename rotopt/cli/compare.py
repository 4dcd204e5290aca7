"""The ``rotopt`` command line.

``rotopt compare`` evaluates library rotation laws for one sensor prior (a grade, ``--grade``,
or 1-sigma datasheet values from a TOML file, ``--imu-file``) on a fixed base or a ship
(``--motion``) and writes, into ``--out`` (default ``./rotopt-out/compare/``):

* ``summary.json``: ``{"config": {...}, "laws": [row, ...]}``; ``config`` holds the prior
  (``{"source", "name", ...}``), the motion and the time grid; each row has ``law``,
  ``description``, ``final_rms_m``, ``final_rms_nmi``, ``rms_nmi_per_h``,
  ``improvement_over_none``, ``sample_final_error_m``, ``top_terms`` (the three largest
  ``{"term", "rms_m"}`` of :attr:`rotopt.CovarianceResult.term_horizontal_rms_m`:
  deterministic coefficient fields and the noise sources ``white_noise``,
  ``bias_instability``, ``rate_random_walk``), ``heading_oscillation_arcsec`` (see
  ``heading_error.png`` below), ``floor_m`` (the law-invariant floor of the law's gimbal set,
  :func:`rotopt.invariant_floor`; ``null`` for ``none``) and ``excess_over_floor_m``
  (``sqrt(RMS^2 - floor^2)``, what the law still controls).
* ``summary.md``: the same as a markdown table (also printed to stdout).
* ``position_error.png``: the expected RMS horizontal error of every law and the floors (dotted),
  then one panel per
  law with its RMS, the 5-95 % band of the horizontal error magnitude (quantiles of the
  Gaussian with the law's East/North covariance,
  :func:`rotopt.metrics.horizontal_error_quantiles`) and the sampled realization.
* ``term_budget.png``: per law, each term's share of the final-time error variance.
* ``projected_errors.png``: gyro and accelerometer errors projected to body axes,
  ``C_s^b(t) dw^s`` and ``C_s^b(t) df^s`` (:func:`rotopt.metrics.body_axes_sensor_errors`),
  over one rotation cycle for the laws ``none``,
  ``2axis-16pos`` and ``1axis-reversal`` with the review's Fig. 3 sensor errors, on a fixed
  base whatever ``--motion`` is; ``projected_integrals.png``: their running time integrals
  (the review's Fig. 4b).
* ``heading_error.png``: heading error (``+phi_U``) of the sampled realization per law, saved
  every :data:`HEADING_DT_S` (10 s, so that the 124 s cycle of ``1axis-reversal`` is
  resolved), with a zoom on the last 30 min; the rows' ``heading_oscillation_arcsec`` is
  its peak-to-peak about a straight-line fit over the last three rotation cycles of the law
  (:func:`cycle_s`; at most 2 h; ``None`` on a run shorter than one cycle; the last 2 h for
  ``none``) (:func:`rotopt.report.heading_oscillation_arcsec`).
* ``laws/<name>.json``: one cache record per completed law (its ``key`` says what it was
  computed for: prior and its values, motion, grid, seed, and the law's parameters and
  :func:`rotopt.laws.fingerprint`, or a law file's SHA-256); a rerun with the same settings
  and the same law loads it instead of recomputing. A record holds the series on the 60 s grid (``t_s``,
  ``horizontal_rms_m``, ``horizontal_cov_m2``, ``horizontal_band_m`` at the quantiles
  ``horizontal_band_q``, ``sample_horizontal_error_m``), the 10 s heading series
  (``heading_t_s``, ``sample_heading_error_rad``), ``term_final_rms_m`` and ``wall_s``.

The laws with gimbals run sampled on the time grid (:func:`rotopt.laws.sample`), so the
covariance and the propagation compile twice (for ``none``, and once for every law with gimbals,
whatever their chain), not once per law family and step template.

The expected error is the exact linear covariance of the prior (:func:`rotopt.covariance`);
the sampled realization is one draw of the prior (``prior.sample``) plus one noise realization,
the same draw (set by ``--seed``) for every law. A ``--imu-file`` prior is
``ImuPrior(name=<file stem>, std=ImuErrors.from_datasheet(**values))``: the same keys as
``rotopt simulate --imu-file``, each a 1-sigma (correlation times as they are).
"""

import hashlib
import json
import math
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import jax
import numpy as np
from tqdm import tqdm

import rotopt
from rotopt import files, imu, laws, metrics, motion, plots, report
from rotopt.cli.common import (
    add_motion_options,
    add_prior_options,
    build_motion,
    build_prior,
    check_divides,
    check_motion,
    fail,
    law_list,
    library_default,
    load_law_file,
    warn_if_still,
)
from rotopt.cli.limits import SECONDS_PER_STEP, check_run_size, in_range, jobs, output_folder, seed
from rotopt.units import DPH, UG

SAVE_DT_S = 60.0
HEADING_DT_S = 10.0  # spacing of the sampled heading error (the shortest cycle is 124 s)
BAND_Q = (0.05, 0.95)  # quantiles of the horizontal error magnitude drawn around the RMS
BASELINE = "none"
DT_S = library_default(rotopt.covariance, "dt_s")


def add_parser(sub) -> None:
    c = sub.add_parser(
        "compare",
        help="compare library rotation laws for one sensor prior on a fixed base or a ship",
        description="Expected horizontal position error of library rotation laws for one sensor "
        "prior (a grade, or 1-sigma datasheet values from a TOML file) on a fixed base or a ship "
        "(exact linear covariance), plus one sampled IMU realization. "
        f"The baseline law {BASELINE!r} is always included.",
    )
    add_prior_options(c)
    add_motion_options(c)
    c.add_argument("--hours", type=float, default=24.0, help="horizon, h, whole minutes (default 24)")
    c.add_argument("--laws", type=law_list, default=None,
                   help=f"comma-separated library laws (default all: {','.join(laws.names())})")  # fmt: skip
    c.add_argument("--dt-s", type=float, default=DT_S,
                   help=f"integration step, s (divides {HEADING_DT_S:g}; default {DT_S:g})")  # fmt: skip
    c.add_argument("--out", type=Path, default=Path("rotopt-out/compare"), help="output folder")
    c.add_argument("--seed", type=seed, default=0, help="seed of the sampled realization (default 0)")
    c.add_argument("--fresh", action="store_true", help="ignore cached per-law results")
    c.add_argument("--law-file", type=Path, action="append", default=[], metavar="LAW.json",
                   help="a saved law (rotopt.laws.save) shown beside the library laws; "
                   "repeatable")  # fmt: skip
    c.add_argument("--jobs", type=jobs, default=2, help="laws computed at once, in threads (default 2)")


def _check_compare(args) -> list[str]:
    check_motion(args)
    if not (math.isfinite(args.hours) and args.hours > 0.0):
        fail(f"--hours: must be a positive number of hours, got {args.hours}")
    minutes = args.hours * 60.0
    if abs(minutes - round(minutes)) > 1e-9 * max(1.0, minutes):
        fail(f"--hours: must be a whole number of minutes (results are saved every minute), got {args.hours}")
    check_divides("dt-s", in_range("dt-s", args.dt_s), HEADING_DT_S)
    names = list(args.laws or laws.names())
    for name in names:
        laws.get(name)  # raises ValueError naming the valid laws
    if BASELINE not in names:
        names.insert(0, BASELINE)
    args.file_laws = {}
    for path in args.law_file:
        if path.stem in names or path.stem in args.file_laws:
            fail(f"--law-file: {path} is named {path.stem!r} like another law of this comparison; rename it")
        args.file_laws[path.stem] = (load_law_file(path), hashlib.sha256(path.read_bytes()).hexdigest())
    names += list(args.file_laws)
    duration_s = round(args.hours * 60.0) * 60.0
    # Per law: the covariance's 60 s series (about 30 values a save, the terms included) and
    # the realization's 10 s series (about 12).
    values = len(names) * (duration_s / SAVE_DT_S * 30.0 + duration_s / HEADING_DT_S * 12.0)
    steps = len(names) * duration_s / args.dt_s
    check_run_size(f"--hours {args.hours:g} at --dt-s {args.dt_s:g} for {len(names)} laws", steps,
                   SECONDS_PER_STEP["compare"], values)  # fmt: skip
    return names


def evaluate(name: str, prior, base, duration_s: float, dt_s: float, seed: int, law=None) -> dict:
    """Covariance and one sampled realization of library law ``name`` (or of ``law``, a saved
    law of that name), as plain lists.

    A law with gimbals runs sampled on the grid (:func:`rotopt.laws.sample`): the same numbers,
    and one compiled covariance and propagation for every law with gimbals. The law
    ``none`` runs as it is; the floors' noise covariance (of ``none``) shares its kernel.

    The realization is saved every :data:`HEADING_DT_S` (its heading error, so that short
    rotation cycles are not aliased) and its horizontal error is kept every :data:`SAVE_DT_S`,
    on the covariance's grid.
    """
    description = laws.describe(name) if law is None else f"saved law {name}"
    law = laws.get(name) if law is None else law
    if law.axes:  # sampled: every law with gimbals runs through one compiled kernel
        law = laws.sample(law, duration_s=duration_s, dt_s=dt_s)
    cov = rotopt.covariance(law, prior, base, duration_s=duration_s, dt_s=dt_s, save_dt_s=SAVE_DT_S)
    key_sample, key_noise = jax.random.split(jax.random.key(seed))
    run = rotopt.propagate(law, prior.sample(key_sample), base, duration_s=duration_s, dt_s=dt_s,
                           save_dt_s=HEADING_DT_S, key=key_noise)  # fmt: skip
    every = round(SAVE_DT_S / HEADING_DT_S)
    rms = np.asarray(cov.horizontal_rms_m)
    cov_m2 = np.asarray(cov.horizontal_cov_m2)
    sample = np.asarray(run.horizontal_error_m)[::every]
    heading = np.asarray(run.attitude_error_rad[:, 2])
    if not all(np.all(np.isfinite(x)) for x in (rms, cov_m2, sample, heading)):
        raise ValueError(f"law {name!r}: the propagation diverged (non-finite errors); try a smaller --dt-s")
    return {
        "law": name,
        "description": description,
        "t_s": np.asarray(cov.t_s).tolist(),
        "horizontal_rms_m": rms.tolist(),
        "horizontal_cov_m2": cov_m2.tolist(),
        "horizontal_band_q": list(BAND_Q),
        "horizontal_band_m": np.asarray(metrics.horizontal_error_quantiles(cov_m2, BAND_Q)).tolist(),
        "sample_horizontal_error_m": sample.tolist(),
        "heading_t_s": np.asarray(run.t_s).tolist(),
        "sample_heading_error_rad": heading.tolist(),
        "term_final_rms_m": {k: float(v[-1]) for k, v in cov.term_horizontal_rms_m.items()},
    }


def invariant_floors(chain_axes, prior, base, duration_s: float, dt_s: float) -> dict:
    """The law-invariant floor (:func:`rotopt.invariant_floor`) of each gimbal set of
    ``chain_axes``: axes -> ``(t_s, horizontal_rms_m)`` on the covariance's grid, as arrays."""
    out = {}
    for axes in dict.fromkeys(chain_axes):
        if axes:
            f = rotopt.invariant_floor(prior, base, gimbal_axes=axes, duration_s=duration_s, dt_s=dt_s,
                                       save_dt_s=SAVE_DT_S)  # fmt: skip
            out[axes] = (np.asarray(f.t_s), np.asarray(f.horizontal_rms_m))
    return out


def _floor_label(axes) -> str:
    return f"floor, {'single axis ' + axes[0] if len(axes) == 1 else 'gimbals ' + '+'.join(axes)}"


def _cached_or_computed(name, config, args, prior, base, duration_s, cache, compiled=None) -> dict:
    """The cached record of law ``name`` if it was computed with the same settings, else a
    fresh one (written to the cache before it is returned). ``compiled``: an event to wait for
    before computing (the first law of its kind, which compiles the kernels)."""
    # Through JSON, so that it compares equal to the key read back from the cache.
    saved = args.file_laws.get(name)
    # a library law by its parameters and its fingerprint: a designed law's file, or a builder,
    # that changed between releases is recomputed, not read back
    params = ({**laws.defaults(name), "law_sha256": laws.fingerprint(laws.get(name))} if saved is None
              else {"law_file_sha256": saved[1]})  # fmt: skip
    key = json.loads(json.dumps({**config, "law": name, "law_params": params}))
    path = cache / f"{name}.json"
    record = None if args.fresh else files.read_json(path)
    if isinstance(record, dict) and record.get("key") == key:
        return record
    if not args.fresh and path.exists() and not isinstance(record, dict):
        print(f"rotopt: note: {path} is unreadable (an interrupted write?); recomputing law {name!r}",
              file=sys.stderr)  # fmt: skip
    if compiled is not None:
        compiled.wait()
    t0 = time.perf_counter()
    extra = {} if saved is None else {"law": saved[0]}
    record = {"key": key, **evaluate(name, prior, base, duration_s, args.dt_s, args.seed, **extra)}
    record["wall_s"] = time.perf_counter() - t0
    files.write_json(path, record)
    return record


def _compile_order(names, built) -> tuple[list, list]:
    """``(firsts, rest)``: ``(name, wait, sets)`` jobs, the first law without gimbals and the
    first with (which run through different kernels, :func:`evaluate`), each setting the event
    ``sets`` when done, and the later laws, which ``wait`` for the first of their kind, so that
    each compiled kernel is compiled once, not by two threads at once."""
    firsts = {}
    for n in names:
        firsts.setdefault(bool(built[n].axes), n)
    events = {k: threading.Event() for k in firsts}
    rest = [(n, events[bool(built[n].axes)], None) for n in names if n not in firsts.values()]
    return [(n, None, events[k]) for k, n in firsts.items()], rest


def _law_job(name, wait, sets, *args):
    try:
        return _cached_or_computed(name, *args, compiled=wait)
    finally:
        if sets is not None:
            sets.set()


def cycle_s(name: str, law=None) -> float | None:
    """The rotation cycle of library law ``name`` (or of ``law``), s: its period, or for a law
    without one (one way, or gimbals at different rates) the time of its first full turn;
    ``None`` for ``none``."""
    first, period = laws.timing_s(laws.get(name) if law is None else law)
    return period if math.isfinite(period) else first


PROJECTED_LAWS = ("none", "2axis-16pos", "1axis-reversal")


PROJECTED_MAX_S = 3.0 * 3600.0


def projected_sensor_errors(lat_deg: float, dt_s: float = 1.0) -> dict:
    """Sensor errors in body axes, ``C_s^b dw^s`` (deg/h) and ``C_s^b df^s`` (m/s^2), of the
    review's Fig. 3 IMU (1 deg/h gyro and 0.01 m/s^2 accelerometer biases, 100 ppm scale
    factors, 3 arcmin axis angles) on a fixed base, for :data:`PROJECTED_LAWS`, over the
    longest finite cycle among them (at most :data:`PROJECTED_MAX_S`; 1 h if none has one).
    """
    errors = imu.ImuErrors.from_datasheet(
        gyro_bias_dph=1.0, accel_bias_ug=0.01 / UG, gyro_scale_ppm=100.0,
        accel_scale_ppm=100.0, gyro_axis_arcsec=180.0, accel_axis_arcsec=180.0,
    )  # fmt: skip
    base = motion.Stationary(lat_deg=lat_deg)
    built = {name: laws.get(name) for name in PROJECTED_LAWS}
    periods = [float(law.period_s) for law in built.values()]
    finite = [p for p in periods if math.isfinite(p)]
    span = min(max(finite), PROJECTED_MAX_S) if finite else 3600.0
    t = np.arange(0.0, span + 0.5 * dt_s, dt_s)
    out = {"t_s": t, "laws": {}}
    for (name, law), period in zip(built.items(), periods):
        dw_b, df_b = metrics.body_axes_sensor_errors(law, errors, base, jax.numpy.asarray(t))
        out["laws"][name] = {"gyro_dph": np.asarray(dw_b) / DPH, "accel_mps2": np.asarray(df_b),
                             "period_s": period}  # fmt: skip
    return out


def run(args) -> int:
    names = _check_compare(args)
    prior, prior_record, prior_label = build_prior(args)
    base, motion_record, motion_label = build_motion(args)
    duration_s = round(args.hours * 60.0) * 60.0
    built = {n: args.file_laws[n][0] if n in args.file_laws else laws.get(n) for n in names}
    for name in names:
        warn_if_still(name, built[name], duration_s)
    out = output_folder(args.out)
    config = {
        "prior": prior_record,
        "motion": motion_record,
        "hours": args.hours,
        "dt_s": args.dt_s,
        "save_dt_s": SAVE_DT_S,
        "heading_save_dt_s": HEADING_DT_S,
        "seed": args.seed,
        "vertical": "held",
        "rotopt_version": rotopt.__version__,
        "record_version": 3,  # records hold horizontal_cov_m2, the band and a 10 s heading series
    }
    cache = out / "laws"
    done = {}
    # Laws run in parallel threads (XLA compiles and runs outside the GIL), beside the floors and
    # the projected sensor errors; the first law of each kind (without gimbals, with) compiles
    # its kernels alone.
    pool = ThreadPoolExecutor(max_workers=args.jobs)
    try:
        firsts, rest = _compile_order(names, built)

        def submit(jobs):
            return {pool.submit(_law_job, *job, config, args, prior, base, duration_s, cache): job[0]
                    for job in jobs}  # fmt: skip

        futures = submit(firsts)
        floors_job = pool.submit(invariant_floors, [law.axes for law in built.values()], prior, base,
                                 duration_s, args.dt_s)  # fmt: skip
        projected_job = pool.submit(projected_sensor_errors, args.lat_deg)
        futures.update(submit(rest))
        with tqdm(total=len(names), desc="laws", unit="law", file=sys.stderr, dynamic_ncols=True) as bar:
            for future in as_completed(futures):
                done[futures[future]] = future.result()
                bar.set_postfix_str(futures[future])
                bar.update()
        floors, projected = floors_job.result(), projected_job.result()
    except KeyboardInterrupt:
        pool.shutdown(wait=False, cancel_futures=True)
        print(f"rotopt: interrupted; {len(done)} completed law(s) are cached in {cache}", file=sys.stderr)
        return 130
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)  # the other jobs' results are not wanted
        raise
    pool.shutdown()
    records = [done[n] for n in names]
    floors_m = {n: float(floors[law.axes][1][-1]) for n, law in built.items() if law.axes in floors}
    cycles = {n: cycle_s(n, law) for n, law in built.items()}
    rows = report.summarize(records, args.hours, baseline=BASELINE, cycles_s=cycles, floors_m=floors_m)
    table = report.markdown_table(rows, args.hours)
    where = f"{prior_label}, {motion_label}, {args.hours:g} h"
    files.write_json(out / "summary.json", {"config": {**config, "laws": names}, "laws": rows})
    files.write_text(out / "summary.md", f"# rotopt compare: {where}\n\n{table}")
    plots.position_error(records, out / "position_error.png", f"Horizontal position error: {where}",
                         floors={_floor_label(axes): tr for axes, tr in floors.items()})  # fmt: skip
    plots.term_budget(records, out / "term_budget.png", f"Error budget at the final time: {where}")
    fig3 = "1 deg/h, 0.01 m/s², 100 ppm, 3 arcmin"
    plots.projected_errors(projected, out / "projected_errors.png",
                           f"Sensor errors in body axes, C_s^b(t) δω^s and C_s^b(t) δf^s ({fig3}), "
                           f"fixed base at {args.lat_deg:g}° lat")  # fmt: skip
    plots.projected_errors(projected, out / "projected_integrals.png",
                           f"Running integrals of the sensor errors in body axes ({fig3}), "
                           f"fixed base at {args.lat_deg:g}° lat", integrated=True)  # fmt: skip
    plots.heading_error(records, out / "heading_error.png", f"Heading error of the sampled IMU: {where}")
    print(table, end="")
    print(
        f"rotopt: wrote {out}/summary.json, summary.md, position_error.png, term_budget.png, "
        "projected_errors.png, projected_integrals.png, heading_error.png",
        file=sys.stderr,
    )
    return 0
