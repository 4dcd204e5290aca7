"""The ``rotopt`` command line.

``rotopt compare`` evaluates library rotation laws for one sensor prior (a grade, ``--grade``,
or 1-sigma datasheet values from a TOML file, ``--imu-file``) on a fixed base or a ship
(``--motion``) and writes, into ``--out`` (default ``./rotopt-out/compare/``):

* ``summary.json``: ``{"config": {...}, "laws": [row, ...]}``; ``config`` holds the prior
  (``{"source", "name", ...}``), the motion and the time grid; each row has ``law``,
  ``description``, ``final_rms_m``, ``final_rms_nmi``, ``rms_nmi_per_h``,
  ``improvement_over_none``, ``sample_final_error_m``, ``top_terms`` (the three largest
  ``{"term", "rms_m"}`` of :attr:`rotopt.propagate.CovarianceResult.term_horizontal_rms_m`:
  deterministic coefficient fields and the noise sources ``white_noise``,
  ``bias_instability``, ``rate_random_walk``) and ``heading_oscillation_arcsec`` (see
  ``heading_error.png`` below).
* ``summary.md``: the same as a markdown table (also printed to stdout).
* ``position_error.png``: the expected RMS horizontal error of every law, then one panel per
  law with its RMS, the 5-95 % band of the horizontal error magnitude (quantiles of the
  Gaussian with the law's East/North covariance,
  :func:`rotopt.report.horizontal_error_quantiles`) and the sampled realization.
* ``term_budget.png``: per law, each term's share of the final-time error variance.
* ``projected_errors.png``: gyro and accelerometer errors projected to body axes,
  ``C_s^b(t) dw^s`` and ``C_s^b(t) df^s``, over one rotation cycle for the laws ``none``,
  ``2axis-16pos`` and ``1axis-reversal`` with the review's Fig. 3 sensor errors, on a fixed
  base whatever ``--motion`` is; ``projected_integrals.png``: their running time integrals
  (the review's Fig. 4b).
* ``heading_error.png``: heading error (``+phi_U``) of the sampled realization per law, saved
  every :data:`HEADING_DT_S` (10 s, so that the 124 s cycle of ``1axis-reversal`` is
  resolved), with a zoom on the last 30 min; the rows' ``heading_oscillation_arcsec`` is
  its peak-to-peak about a straight-line fit over the last 2 h
  (:func:`rotopt.report.heading_oscillation_arcsec`).
* ``laws/<name>.json``: one cache record per completed law (its ``key`` says what it was
  computed for: prior and its values, motion, grid, seed); a rerun with the same settings
  loads it instead of recomputing. A record holds the series on the 60 s grid (``t_s``,
  ``horizontal_rms_m``, ``horizontal_cov_m2``, ``horizontal_band_m`` at the quantiles
  ``horizontal_band_q``, ``sample_horizontal_error_m``), the 10 s heading series
  (``heading_t_s``, ``sample_heading_error_rad``) and ``term_final_rms_m``.

The expected error is the exact linear covariance of the prior (:func:`rotopt.covariance`);
the sampled realization is one draw of the prior (``prior.sample``) plus one noise realization,
the same draw (set by ``--seed``) for every law. A ``--imu-file`` prior is
``ImuPrior(name=<file stem>, std=ImuErrors.from_datasheet(**values))``: the same keys as
``rotopt simulate --imu-file``, each a 1-sigma (correlation times as they are).

``rotopt simulate`` runs one law, one IMU and one motion through one engine (``linear``:
:func:`rotopt.propagate`; ``nonlinear``: :func:`rotopt.strapdown.simulate`) and writes, into
``--out`` (default ``./rotopt-out/simulate/``):

* ``result.json``: ``{"config": {...}, "final": {...}, "max_horizontal": {...},
  "wall_s": {...}}``; ``final`` has ``t_h``, ``horizontal_error_m``, ``horizontal_error_nmi``,
  ``position_error_enu_m``, ``velocity_error_enu_mps`` and ``attitude_error_enu_arcsec``;
  ``config["imu_si"]`` holds every coefficient of the IMU that was run, SI units.
* ``errors.png``: position, velocity and attitude errors vs time.
* with ``--csv``, ``errors.csv`` (one row per saved time, columns :data:`CSV_COLUMNS`); with
  ``--npz``, ``errors.npz`` (the same series as arrays).

The IMU is one draw of a grade's prior (``--grade``, set by ``--seed``), or coefficients in
datasheet units, the keyword names of :meth:`rotopt.ImuErrors.from_datasheet`, given as
``--imu key=value`` or as the keys of a TOML file (``--imu-file``; at the top level or in an
``[imu]`` table). A value is a number, ``x,y,z`` (one per axis) or rows ``a,b,c;d,e,f;g,h,i``.
"""

import argparse
import contextlib
import dataclasses
import inspect
import json
import math
import re
import sys
import threading
import time
import tomllib
from pathlib import Path

import equinox as eqx
import jax
import numpy as np
from tqdm import tqdm

import rotopt
from rotopt import imu, laws, motion, plots, report
from rotopt.kinematics import kinematics
from rotopt.strapdown import simulate as simulate_nonlinear

SAVE_DT_S = 60.0
HEADING_DT_S = 10.0  # compare: spacing of the sampled heading error (the shortest cycle is 124 s)
BAND_Q = (0.05, 0.95)  # compare: quantiles of the horizontal error magnitude drawn around the RMS
BASELINE = "none"
DATASHEET_KEYS = tuple(inspect.signature(imu.ImuErrors.from_datasheet).parameters)
_ARCSEC_PER_RAD = 180.0 / math.pi * 3600.0
_DPH = math.pi / 180.0 / 3600.0  # 1 deg/h in rad/s
CSV_COLUMNS = (
    "t_s", "position_error_e_m", "position_error_n_m", "position_error_u_m", "horizontal_error_m",
    "velocity_error_e_mps", "velocity_error_n_mps", "velocity_error_u_mps",
    "attitude_error_e_arcsec", "attitude_error_n_arcsec", "attitude_error_u_arcsec",
)  # fmt: skip


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``rotopt: error: ...`` and exit status 2."""

    def error(self, message):
        _fail(message)


def _fail(message: str):
    print(f"rotopt: error: {' '.join(message.split())}", file=sys.stderr)
    raise SystemExit(2)


def _law_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of law names, got {text!r}")
    return list(dict.fromkeys(names))


def _numbers(text: str):
    """A number, a comma list (``1,2,3``) or rows of equal comma lists (``1,2,3;4,5,6;7,8,9``)."""
    try:
        rows = [[float(x) for x in row.split(",")] for row in text.split(";")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number, x,y,z or rows a,b,c;d,e,f, got {text!r}"
        ) from None
    if not all(math.isfinite(x) for row in rows for x in row):
        raise argparse.ArgumentTypeError(f"values must be finite, got {text!r}")
    if len({len(row) for row in rows}) > 1:
        raise argparse.ArgumentTypeError(f"rows must have equal lengths, got {text!r}")
    if len(rows) > 1:
        return rows
    return rows[0][0] if len(rows[0]) == 1 else rows[0]


def _key_value(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not (sep and key.strip()):
        raise argparse.ArgumentTypeError(f"expected key=value, got {text!r}")
    return key.strip(), _numbers(value.strip())


def _add_motion_options(p: argparse.ArgumentParser) -> None:
    """The motion options shared by ``compare`` and ``simulate`` (checked by :func:`_check_motion`)."""
    p.add_argument("--motion", choices=("stationary", "ship"), default="stationary",
                   help="fixed base, or a ship at constant speed with rotopt.motion.Ship's default "
                   "sea-state oscillations (default stationary)")  # fmt: skip
    p.add_argument("--lat-deg", type=float, default=58.0, help="initial latitude, deg (default 58)")
    p.add_argument("--lon-deg", type=float, default=0.0, help="initial longitude, deg (default 0)")
    p.add_argument("--speed-kn", type=float, default=None, help="ship speed, knots (default 10)")
    p.add_argument("--course-deg", type=float, default=None,
                   help="ship course, deg clockwise from North (default 0)")  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="rotopt", description="Design and compare rotation laws of rotating SINS.")
    parser.add_argument("--version", action="version", version=f"rotopt {rotopt.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    c = sub.add_parser(
        "compare",
        help="compare library rotation laws for one sensor prior on a fixed base or a ship",
        description="Expected horizontal position error of library rotation laws for one sensor "
        "prior (a grade, or 1-sigma datasheet values from a TOML file) on a fixed base or a ship "
        "(exact linear covariance), plus one sampled IMU realization. "
        f"The baseline law {BASELINE!r} is always included.",
    )
    prior = c.add_mutually_exclusive_group()
    prior.add_argument("--grade", choices=tuple(imu.GRADES), default=None,
                       help="sensor grade prior (default navigation)")  # fmt: skip
    prior.add_argument("--imu-file", type=Path, default=None, metavar="TOML",
                       help="custom prior: 1-sigma values in datasheet units, the keys of "
                       "rotopt.ImuErrors.from_datasheet (top level or an [imu] table); unnamed "
                       "terms are zero; named after the file")  # fmt: skip
    _add_motion_options(c)
    c.add_argument("--hours", type=float, default=24.0, help="horizon, h, whole minutes (default 24)")
    c.add_argument("--laws", type=_law_list, default=None,
                   help=f"comma-separated library laws (default all: {','.join(laws.names())})")  # fmt: skip
    c.add_argument("--dt-s", type=float, default=1.0,
                   help=f"integration step, s (divides {HEADING_DT_S:g}; default 1)")  # fmt: skip
    c.add_argument("--out", type=Path, default=Path("rotopt-out/compare"), help="output folder")
    c.add_argument("--seed", type=int, default=0, help="seed of the sampled realization (default 0)")
    c.add_argument("--fresh", action="store_true", help="ignore cached per-law results")

    s = sub.add_parser(
        "simulate",
        help="run one law, one IMU and one motion through one engine",
        description="Navigation errors of one rotation law with one IMU on one motion, by the linear "
        "propagator or the nonlinear strapdown mechanization. The IMU is one draw of a grade "
        "(default: navigation) or datasheet coefficients (--imu key=value, or --imu-file).",
    )
    s.add_argument("--law", default="2axis-16pos", help=f"library law (default 2axis-16pos; one of "
                   f"{', '.join(laws.names())})")  # fmt: skip
    s.add_argument("--law-param", type=_key_value, action="append", default=[], metavar="KEY=VALUE",
                   help="override a law parameter, datasheet units (e.g. dwell_s=120); "
                   "repeatable")  # fmt: skip
    source = s.add_mutually_exclusive_group()
    source.add_argument("--grade", choices=tuple(imu.GRADES), default=None,
                        help="one draw of this grade's prior (the default: navigation)")  # fmt: skip
    source.add_argument("--imu", type=_key_value, action="append", default=None, metavar="KEY=VALUE",
                        help="IMU coefficient in datasheet units (a keyword of "
                        "rotopt.ImuErrors.from_datasheet, e.g. gyro_bias_dph=0.01 or "
                        "accel_bias_ug=20,0,0); unnamed terms are zero; repeatable")  # fmt: skip
    source.add_argument("--imu-file", type=Path, default=None, metavar="TOML",
                        help="TOML file of datasheet coefficients (top level or an [imu] table)")  # fmt: skip
    s.add_argument("--seed", type=int, default=0, help="seed of the grade draw and the noise (default 0)")
    s.add_argument("--noise", action=argparse.BooleanOptionalAction, default=True,
                   help="add one realization of the IMU's noise terms (default: on)")  # fmt: skip
    _add_motion_options(s)
    s.add_argument("--engine", choices=("linear", "nonlinear"), default="linear",
                   help="linear error propagator or nonlinear strapdown mechanization "
                   "(default linear)")  # fmt: skip
    s.add_argument("--dt-s", type=float, default=None, help="linear engine: RK4 step, s (default 1)")
    s.add_argument("--imu-rate-hz", type=float, default=None,
                   help="nonlinear engine: IMU sample rate, Hz (default 100)")  # fmt: skip
    s.add_argument("--hours", type=float, default=24.0, help="horizon, h (default 24)")
    s.add_argument("--save-dt-s", type=float, default=SAVE_DT_S, help="output spacing, s (default 60)")
    s.add_argument("--vertical", choices=("held", "free"), default="held",
                   help="height held to the reference (default) or a free vertical channel")  # fmt: skip
    s.add_argument("--csv", action="store_true", help="also write errors.csv")
    s.add_argument("--npz", action="store_true", help="also write errors.npz")
    s.add_argument("--out", type=Path, default=Path("rotopt-out/simulate"), help="output folder")
    return parser


def _check_divides(option: str, step_s: float, save_dt_s: float, what: str = "") -> None:
    steps = save_dt_s / step_s
    if abs(steps - round(steps)) > 1e-9 * steps:
        _fail(f"--{option}: {what}must divide {save_dt_s:g} s (the output spacing), got {step_s:g} s")


def _check_motion(args) -> None:
    """Validate the motion options and fill in the ship's defaults."""
    if not (math.isfinite(args.lat_deg) and -89.0 <= args.lat_deg <= 89.0):
        _fail(f"--lat-deg: latitude must be within [-89, 89] deg, got {args.lat_deg}")
    if not math.isfinite(args.lon_deg):
        _fail(f"--lon-deg: longitude must be finite, deg, got {args.lon_deg}")
    for option, value in (("speed-kn", args.speed_kn), ("course-deg", args.course_deg)):
        if args.motion != "ship" and value is not None:
            _fail(f"--{option}: applies to --motion ship only")
    if args.motion == "ship":
        args.speed_kn = 10.0 if args.speed_kn is None else args.speed_kn
        args.course_deg = 0.0 if args.course_deg is None else args.course_deg
        if not (math.isfinite(args.speed_kn) and args.speed_kn >= 0.0):
            _fail(f"--speed-kn: must be a finite non-negative speed, knots, got {args.speed_kn}")
        if not math.isfinite(args.course_deg):
            _fail(f"--course-deg: must be finite, deg, got {args.course_deg}")


def _check_compare(args) -> list[str]:
    _check_motion(args)
    if not (math.isfinite(args.hours) and args.hours > 0.0):
        _fail(f"--hours: must be a positive number of hours, got {args.hours}")
    minutes = args.hours * 60.0
    if abs(minutes - round(minutes)) > 1e-9 * max(1.0, minutes):
        _fail(
            f"--hours: must be a whole number of minutes (results are saved every minute), got {args.hours}"
        )
    if not (math.isfinite(args.dt_s) and args.dt_s > 0.0):
        _fail(f"--dt-s: must be a positive number of seconds, got {args.dt_s}")
    _check_divides("dt-s", args.dt_s, HEADING_DT_S)
    names = list(args.laws or laws.names())
    for name in names:
        laws.get(name)  # raises ValueError naming the valid laws
    if BASELINE not in names:
        names.insert(0, BASELINE)
    return names


def _evaluate(name: str, prior, base, duration_s: float, dt_s: float, seed: int) -> dict:
    """Covariance and one sampled realization of library law ``name``, as plain lists.

    The realization is saved every :data:`HEADING_DT_S` (its heading error, so that short
    rotation cycles are not aliased) and its horizontal error is kept every :data:`SAVE_DT_S`,
    on the covariance's grid.
    """
    law = laws.get(name)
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
        "description": laws.describe(name),
        "t_s": np.asarray(cov.t_s).tolist(),
        "horizontal_rms_m": rms.tolist(),
        "horizontal_cov_m2": cov_m2.tolist(),
        "horizontal_band_q": list(BAND_Q),
        "horizontal_band_m": report.horizontal_error_quantiles(cov_m2, BAND_Q).tolist(),
        "sample_horizontal_error_m": sample.tolist(),
        "heading_t_s": np.asarray(run.t_s).tolist(),
        "sample_heading_error_rad": heading.tolist(),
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


PROJECTED_LAWS = ("none", "2axis-16pos", "1axis-reversal")
PROJECTED_MAX_S = 3.0 * 3600.0


def _projected_sensor_errors(lat_deg: float, dt_s: float = 1.0) -> dict:
    """Sensor errors in body axes, ``C_s^b dw^s`` (deg/h) and ``C_s^b df^s`` (m/s^2), of the
    review's Fig. 3 IMU (1 deg/h gyro and 0.01 m/s^2 accelerometer biases, 100 ppm scale
    factors, 3 arcmin axis angles) on a fixed base, for :data:`PROJECTED_LAWS`, over the
    longest finite cycle among them (at most :data:`PROJECTED_MAX_S`; 1 h if none has one).
    """
    errors = imu.ImuErrors.from_datasheet(
        gyro_bias_dph=1.0, accel_bias_ug=0.01 / 9.80665 * 1e6, gyro_scale_ppm=100.0,
        accel_scale_ppm=100.0, gyro_axis_arcsec=180.0, accel_axis_arcsec=180.0,
    )  # fmt: skip
    base = motion.Stationary(lat_deg=lat_deg)
    built = {name: laws.get(name) for name in PROJECTED_LAWS}
    periods = [float(law.period_s) for law in built.values()]
    finite = [p for p in periods if math.isfinite(p)]
    span = min(max(finite), PROJECTED_MAX_S) if finite else 3600.0
    t = np.arange(0.0, span + 0.5 * dt_s, dt_s)
    out = {"t_s": t, "laws": {}}
    for name, law in built.items():
        dw_b, df_b = _body_axis_errors(law, errors, base, jax.numpy.asarray(t))
        out["laws"][name] = {"gyro_dph": np.asarray(dw_b) / _DPH, "accel_mps2": np.asarray(df_b)}
    return out


@eqx.filter_jit
def _body_axis_errors(law, errors, base, t_s):
    """``C_s^b dw^s`` and ``C_s^b df^s`` at the times ``t_s`` on a fixed base (one compilation per
    law family, reused by later runs in the same process)."""
    lat, _, h = base.initial_position

    def body(tt):
        k = kinematics(base, law, tt, lat, h)
        dw, df = errors.errors_at_s(k)
        return k.C_sb @ dw, k.C_sb @ df

    return jax.vmap(body)(t_s)


def _build_prior(args):
    """The prior to compare under, its config record and a label: a grade, or the 1-sigma
    datasheet values of ``--imu-file`` (a prior named after the file)."""
    if args.imu_file is None:
        name = args.grade or "navigation"
        return imu.grade(name), {"source": "--grade", "name": name}, f"{name} grade"
    where = f"--imu-file {args.imu_file}"
    coefficients = _toml_coefficients(args.imu_file)
    std = _datasheet_imu(coefficients, where)
    for key, value in coefficients.items():
        if not key.endswith("_tau_s") and np.any(np.asarray(value, dtype=float) < 0.0):
            _fail(f"{where} {key}: a 1-sigma value must be non-negative, got {value!r}")
    name = args.imu_file.stem
    record = {
        "source": "--imu-file",
        "name": name,
        "file": str(args.imu_file),
        "datasheet_1sigma": coefficients,
    }
    return imu.ImuPrior(name=name, std=std), record, f"prior {name!r} ({args.imu_file.name})"


def compare(args) -> int:
    names = _check_compare(args)
    prior, prior_record, prior_label = _build_prior(args)
    base, motion_record, motion_label = _build_motion(args)
    duration_s = round(args.hours * 60.0) * 60.0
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
    where = f"{prior_label}, {motion_label}, {args.hours:g} h"
    report.write_json(out / "summary.json", {"config": {**config, "laws": names}, "laws": rows})
    report.write_text(out / "summary.md", f"# rotopt compare: {where}\n\n{table}")
    plots.position_error(records, out / "position_error.png", f"Horizontal position error: {where}")
    plots.term_budget(records, out / "term_budget.png", f"Error budget at the final time: {where}")
    projected = _projected_sensor_errors(args.lat_deg)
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


def _positive(option: str, value: float, unit: str) -> float:
    if not (math.isfinite(value) and value > 0.0):
        _fail(f"--{option}: must be a positive number of {unit}, got {value}")
    return value


def _check_simulate(args) -> float:
    """Validate the options that set the time grid and the motion, and fill in the defaults of
    the options that belong to one engine or one motion; returns the horizon, s."""
    _check_motion(args)
    hours = _positive("hours", args.hours, "hours")
    save_dt_s = _positive("save-dt-s", args.save_dt_s, "seconds")
    saves = hours * 3600.0 / save_dt_s
    if round(saves) < 1 or abs(saves - round(saves)) > 1e-9 * saves:
        _fail(f"--hours: must be a whole multiple of --save-dt-s ({save_dt_s:g} s), got {hours:g} h")
    if args.engine == "linear":
        if args.imu_rate_hz is not None:
            _fail("--imu-rate-hz: applies to --engine nonlinear only (the linear engine steps by --dt-s)")
        args.dt_s = 1.0 if args.dt_s is None else args.dt_s
        _check_divides("dt-s", _positive("dt-s", args.dt_s, "seconds"), save_dt_s)
    else:
        if args.dt_s is not None:
            _fail("--dt-s: applies to --engine linear only (the nonlinear engine runs at --imu-rate-hz)")
        rate = args.imu_rate_hz = 100.0 if args.imu_rate_hz is None else args.imu_rate_hz
        if not (math.isfinite(rate) and 1.0 <= rate <= 10000.0):
            _fail(f"--imu-rate-hz: must be within [1, 10000] Hz, got {rate}")
        _check_divides("imu-rate-hz", 2.0 / rate, save_dt_s, "two IMU samples (one mechanization update) ")
    return round(saves) * save_dt_s


def _pairs(option: str, pairs) -> dict:
    out = {}
    for key, value in pairs:
        if key in out:
            _fail(f"{option} {key}: given twice")
        out[key] = value
    return out


def _build_law(name: str, pairs):
    """Library law ``name`` with ``--law-param`` overrides, and its full parameter set."""
    default = laws.defaults(name)  # raises ValueError naming the valid laws
    params = _pairs("--law-param", pairs)
    for key, value in params.items():
        if key in default and not isinstance(default[key], tuple | list) and isinstance(value, list):
            _fail(f"--law-param {key}: expected one number, got {len(value)}")
    try:
        law = laws.get(name, **params)
    except ValueError as err:
        _fail(f"--law-param {err}")
    return law, {**default, **params}


def _toml_coefficients(path: Path) -> dict:
    """The datasheet coefficients of a TOML file (top level, or its only ``[imu]`` table)."""
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        _fail(f"--imu-file {path}: cannot read it ({err.strerror or err})")
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        _fail(f"--imu-file {path}: not valid TOML ({err})")
    table = doc["imu"] if set(doc) == {"imu"} and isinstance(doc["imu"], dict) else doc

    def numbers(x, depth):
        """A finite number, or a non-empty array of ``numbers`` nested ``depth`` deep at most."""
        if isinstance(x, list):
            return depth > 0 and bool(x) and all(numbers(v, depth - 1) for v in x)
        return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)

    for key, value in table.items():
        if not numbers(value, 2):
            _fail(f"--imu-file {path}: {key}: expected a finite number or an array of them, got {value!r}")
    return table


def _datasheet_imu(coefficients: dict, where: str) -> imu.ImuErrors:
    for key, value in coefficients.items():
        if key not in DATASHEET_KEYS:
            _fail(f"{where}: unknown IMU key {key!r}; expected keywords of "
                  f"rotopt.ImuErrors.from_datasheet: {', '.join(DATASHEET_KEYS)}")  # fmt: skip
        try:
            imu.ImuErrors.from_datasheet(**{key: value})
        except ValueError as err:
            reason = re.sub(r"^\w+: ", "", str(err))  # the SI field name it starts with
            _fail(f"{where} {key}: {reason}")
    return imu.ImuErrors.from_datasheet(**coefficients)


def _build_imu(args):
    """The IMU coefficients to run, the noise key (or ``None``), the config record and a label."""
    key_sample, key_noise = jax.random.split(jax.random.key(args.seed))
    key = key_noise if args.noise else None
    if args.imu is not None:
        coefficients = _pairs("--imu", args.imu)
        errors = _datasheet_imu(coefficients, "--imu")
        return errors, key, {"source": "--imu", "datasheet": coefficients}, "datasheet IMU"
    if args.imu_file is not None:
        coefficients = _toml_coefficients(args.imu_file)
        errors = _datasheet_imu(coefficients, f"--imu-file {args.imu_file}")
        record = {"source": "--imu-file", "file": str(args.imu_file), "datasheet": coefficients}
        return errors, key, record, f"IMU of {args.imu_file.name}"
    name = args.grade or "navigation"
    errors = imu.grade(name).sample(key_sample)
    return errors, key, {"source": "--grade", "grade": name}, f"{name} grade (seed {args.seed})"


def _build_motion(args):
    """The motion, its config record and a label."""
    if args.motion == "ship":
        speed, course = args.speed_kn, args.course_deg
        base = motion.Ship(lat_deg=args.lat_deg, lon_deg=args.lon_deg, speed_kn=speed, course_deg=course)
        record = {"kind": "ship", "lat_deg": args.lat_deg, "lon_deg": args.lon_deg, "speed_kn": speed,
                  "course_deg": course, "sea_state": "rotopt.motion.Ship defaults"}  # fmt: skip
        return base, record, f"ship {speed:g} kn, course {course:g}°, {args.lat_deg:g}° lat"
    base = motion.Stationary(lat_deg=args.lat_deg, lon_deg=args.lon_deg)
    record = {"kind": "stationary", "lat_deg": args.lat_deg, "lon_deg": args.lon_deg}
    return base, record, f"fixed base at {args.lat_deg:g}° lat"


def _tick(bar, stop: threading.Event) -> None:
    while not stop.wait(0.5):
        bar.refresh()


@contextlib.contextmanager
def _stage(what: str, wall_s: dict):
    """One stage of a run: a live elapsed-time line on a terminal's stderr, then its wall time.

    The engines are single compiled scans with no step count to report, hence a status line
    rather than a progress bar. The wall time is also stored in ``wall_s[what]``.
    """
    live = sys.stderr.isatty()
    bar = tqdm(desc=f"rotopt: {what}", bar_format="{desc} {elapsed}", file=sys.stderr, leave=False,
               disable=not live)  # fmt: skip
    stop = threading.Event()
    ticker = threading.Thread(target=_tick, args=(bar, stop), daemon=True)
    t0 = time.perf_counter()
    if live:
        ticker.start()
    try:
        yield
    finally:
        stop.set()
        if live:
            ticker.join()
        bar.close()
    wall_s[what] = time.perf_counter() - t0
    print(f"rotopt: {what}: {wall_s[what]:.1f} s", file=sys.stderr)


def _run_engine(args, law, errors, base, key, duration_s: float, wall_s: dict):
    """Compile (ahead of time, so compilation and the run are timed apart) and run the engine."""
    grid = {"duration_s": duration_s, "save_dt_s": args.save_dt_s, "vertical": args.vertical}
    if args.engine == "linear":

        def run(e, k):
            return rotopt.propagate(law, e, base, dt_s=args.dt_s, key=k, **grid)
    else:

        def run(e, k):
            return simulate_nonlinear(law, e, base, imu_rate_hz=args.imu_rate_hz, key=k, **grid)

    with _stage("compiling", wall_s):
        compiled = jax.jit(run).lower(errors, key).compile()
    with _stage(f"running {args.engine} engine over {args.hours:g} h", wall_s):
        return jax.block_until_ready(compiled(errors, key))


def _series(result) -> dict:
    """The saved error histories as NumPy arrays (attitude in arcsec)."""
    series = {
        "t_s": np.asarray(result.t_s),
        "position_error_m": np.asarray(result.position_error_m),
        "horizontal_error_m": np.asarray(result.horizontal_error_m),
        "velocity_error_mps": np.asarray(result.velocity_error_mps),
        "attitude_error_arcsec": np.asarray(result.attitude_error_rad) * _ARCSEC_PER_RAD,
    }
    if not all(np.all(np.isfinite(v)) for v in series.values()):
        raise ValueError(
            "the run diverged (non-finite errors); try a smaller --dt-s or a higher --imu-rate-hz"
        )
    return series


def _csv_text(series: dict) -> str:
    table = np.column_stack([series["t_s"], series["position_error_m"], series["horizontal_error_m"],
                             series["velocity_error_mps"], series["attitude_error_arcsec"]])  # fmt: skip
    lines = [",".join(CSV_COLUMNS)] + [",".join(f"{x:.10g}" for x in row) for row in table]
    return "\n".join(lines) + "\n"


def simulate(args) -> int:
    duration_s = _check_simulate(args)
    law, law_params = _build_law(args.law, args.law_param)
    errors, key, imu_record, imu_label = _build_imu(args)
    base, motion_record, motion_label = _build_motion(args)
    engine = {"engine": args.engine}
    if args.engine == "linear":
        engine["dt_s"] = args.dt_s
    else:
        engine["imu_rate_hz"] = args.imu_rate_hz
    config = {
        "law": args.law,
        "law_params": law_params,
        "description": laws.describe(args.law),
        "imu": imu_record,
        "seed": args.seed,
        "noise": args.noise,
        "motion": motion_record,
        **engine,
        "hours": args.hours,
        "save_dt_s": args.save_dt_s,
        "vertical": args.vertical,
        "imu_si": {f.name: np.asarray(getattr(errors, f.name)).tolist() for f in dataclasses.fields(errors)},
        "rotopt_version": rotopt.__version__,
    }
    wall_s = {}
    try:
        series = _series(_run_engine(args, law, errors, base, key, duration_s, wall_s))
    except KeyboardInterrupt:
        print("rotopt: interrupted; nothing written", file=sys.stderr)
        return 130

    horizontal = series["horizontal_error_m"]
    peak = int(np.argmax(horizontal))
    final = {
        "t_h": float(series["t_s"][-1]) / 3600.0,
        "horizontal_error_m": float(horizontal[-1]),
        "horizontal_error_nmi": float(horizontal[-1]) / report.NMI_M,
        "position_error_enu_m": series["position_error_m"][-1].tolist(),
        "velocity_error_enu_mps": series["velocity_error_mps"][-1].tolist(),
        "attitude_error_enu_arcsec": series["attitude_error_arcsec"][-1].tolist(),
    }
    max_horizontal = {
        "t_h": float(series["t_s"][peak]) / 3600.0,
        "horizontal_error_m": float(horizontal[peak]),
        "horizontal_error_nmi": float(horizontal[peak]) / report.NMI_M,
    }
    out = Path(args.out)
    written = ["result.json", "errors.png"]
    if args.csv:
        report.write_text(out / "errors.csv", _csv_text(series))
        written.append("errors.csv")
    if args.npz:
        with report.atomic_path(out / "errors.npz") as tmp, open(tmp, "wb") as f:
            np.savez(f, **series)
        written.append("errors.npz")
    title = f"{args.law}, {imu_label}, {motion_label}: {args.engine} engine, {args.hours:g} h"
    plots.simulation_errors(series, out / "errors.png", title)
    record = {"config": config, "final": final, "max_horizontal": max_horizontal, "wall_s": wall_s}
    report.write_json(out / "result.json", record)
    att = ", ".join(f"{x:.3g}" for x in final["attitude_error_enu_arcsec"])
    print(
        f"{title}\nfinal horizontal error {final['horizontal_error_m']:.4g} m "
        f"({final['horizontal_error_nmi']:.4g} nmi); max {max_horizontal['horizontal_error_m']:.4g} m "
        f"at {max_horizontal['t_h']:.3g} h; final attitude error E/N/U {att} arcsec"
    )
    print(f"rotopt: wrote {out}/{', '.join(written)}", file=sys.stderr)
    return 0


def main(argv=None) -> int:
    """Run the ``rotopt`` command line; returns the exit status (errors exit with status 2)."""
    args = build_parser().parse_args(argv)
    try:
        if args.command == "compare":
            return compare(args)
        if args.command == "simulate":
            return simulate(args)
    except ValueError as err:
        _fail(str(err))
    raise AssertionError(f"unhandled command {args.command!r}")


if __name__ == "__main__":
    sys.exit(main())
