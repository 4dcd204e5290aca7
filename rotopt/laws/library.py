"""The classic rotation laws, by name.

>>> from rotopt import laws
>>> laws.names()  # doctest: +ELLIPSIS
('none', '1axis-continuous', ...)
>>> law = laws.get("1axis-4pos", dwell_s=120.0)

Gimbal chains: single-axis laws turn the azimuth gimbal (body z, the deck normal);
dual-axis laws use an outer gimbal about body x (fixed in the housing) carrying an inner
azimuth gimbal about sensor z: ``C_s^b = R_x(theta_outer) R_z(theta_inner)``. Flip angles
are gimbal angles.

Designed laws (``2axis-designed-nav``, ...) are law files in ``rotopt/laws/designed/``, found by
rotopt's own search; each file's ``"design"`` block holds the command that reproduces it
(``experiments/design_laws.py``) and what it measured. They take no parameters.

Overridable parameters (datasheet units):
    dwell_s: dwell before each flip, s (flip laws).
    flip_rate_dps: peak gimbal rate of a flip, deg/s (flip laws).
    flip_interval_s: time from one flip start to the next, s (``2axis-5min`` only; the dwell
        is what the flip leaves of it).
    ramp_s: time to accelerate to the peak rate, s (all rotating laws).
    rate_dps: cruise rate, deg/s, one per gimbal (continuous laws).
    turn_deg: angle turned between reversals, deg (continuous laws with reversal).
"""

import json
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from rotopt.laws.base import AbstractRotationLaw
from rotopt.laws.continuous import ContinuousRotation
from rotopt.laws.fixed import NoRotation
from rotopt.laws.flips import FlipSequence
from rotopt.laws.io import load
from rotopt.units import DEG

# Dual-axis 16-position sequence of Zha, Chang & He (2020), "Comprehensive error compensation
# for dual-axis rotational inertial navigation system", IEEE Sensors J. 20(7), 3788-3802
# (the review's ref. [46]; the same table is in the PSINS toolbox, demo test_RSINS_2_axis.m).
# Steps as (axis, angle deg) with axis 0 = x, 1 = z, each a rotation about the IMU's own
# (sensor) axis, as the published tables give them; see _sensor_to_gimbal.
_SEQ16_IMU = (
    (1, 180), (0, -180), (1, 180), (0, -180), (0, -180), (1, 180), (0, -180), (1, 180),
    (1, -180), (0, 180), (1, -180), (0, 180), (0, 180), (1, -180), (0, 180), (1, -180),
)  # fmt: skip
# The improved order (PSINS demo test_RSINS_2_axis.m, "improved-16 scheme"): each pair of
# consecutive flips in the second half swapped.
_SEQ16_IMPROVED_IMU = _SEQ16_IMU[:8] + tuple(_SEQ16_IMU[8 + i] for i in (1, 0, 3, 2, 5, 4, 7, 6))


def _sensor_to_gimbal(seq):
    """Turn flips about the IMU's x/z axes into gimbal-angle steps of the x-outer, z-inner chain.

    A turn about sensor z is a turn of the inner gimbal. A turn by ``a`` about sensor x is a turn
    of the outer gimbal by ``a`` when the inner angle is 0 and by ``-a`` when it is 180 deg
    (``R_z(180) R_x(a) = R_x(-a) R_z(180)``). Measured with rotopt.covariance (24 h, 58 deg N,
    3 ppm / 3 arcsec gyros, heading 45 deg), read as gimbal angles instead the 8-position half
    leaves a 1625 m scale-factor term, against 51 m read as IMU axes.
    """
    out, inner_deg = [], 0
    for axis, angle in seq:
        if axis == 1:
            inner_deg = (inner_deg + angle) % 360
            out.append((1, angle))
        else:
            if inner_deg not in (0, 180):
                raise ValueError("outer flips of a tabulated sequence need the inner gimbal at 0 or 180 deg")
            out.append((0, -angle if inner_deg == 180 else angle))
    return tuple(out)


_SEQ16 = _sensor_to_gimbal(_SEQ16_IMU)
_SEQ16_IMPROVED = _sensor_to_gimbal(_SEQ16_IMPROVED_IMU)
# One flip every 5 minutes: +90 deg about the outer axis (visiting all four quadrants) and
# +-180 deg about the azimuth axis. The azimuth flips happen at outer angles 90, 180, 270, 0
# deg; alternating their sign makes the z gyro's scale-factor error cancel over the cycle
# (their sensor-z directions in body axes add up to zero). The outer flips all turn the same
# way, so the x gyro's scale-factor error leaves k * 360 deg per cycle about body x; reversing
# them too needs 16 flips, an 80 min cycle on the Schuler period.
_SEQ_5MIN = ((0, 90), (1, 180), (0, 90), (1, -180), (0, 90), (1, 180), (0, 90), (1, -180))
# A calibration sequence (rotopt's, for observability rather than modulation), gimbal angles of
# the x-outer, z-inner chain. Four +90 deg outer flips with the inner gimbal at 0 (sensor y and z
# point up and down in turn, rotation about sensor x); outer to 90 deg, so that sensor z is
# horizontal when the inner gimbal turns +90 deg (a z scale-factor error then tilts the IMU,
# which the filter sees at once, instead of turning its heading); four +90 deg outer flips (now
# about sensor y: sensor x points up and down); back. Then the same mirrored. Every sensor axis
# dwells up and down and the IMU turns about every sensor axis while it is horizontal, which the
# 180 deg flips of the modulation laws never do (sensor x stays horizontal in all their dwells).
_SEQ_CALIB_HALF = ((0, 90),) * 4 + ((0, 90), (1, 90)) + ((0, 90),) * 4 + ((1, -90), (0, -90))
_SEQ_CALIB = _SEQ_CALIB_HALF + tuple((axis, -angle) for axis, angle in _SEQ_CALIB_HALF)
# Single-axis four positions 0 -> 180 -> 270 -> 90 -> 0 deg.
_SEQ_4POS = ((0, 180), (0, 90), (0, -180), (0, -90))

_FLIP_DEFAULTS = {"dwell_s": 300.0, "flip_rate_dps": 10.0, "ramp_s": 2.0}
# 16 flips with 300 s dwells make an 85 min cycle, on the Schuler period (84.4 min): the
# residuals resonate (navigation grade, 24 h RMS with rotopt.covariance: 1346 m for
# 2axis-16pos and 4504 m for the improved order, against 1283 m and 1265 m with 180 s dwells,
# a 53 min cycle).
_FLIP16_DEFAULTS = {**_FLIP_DEFAULTS, "dwell_s": 180.0}


def _flips(axes, seq, *, dwell_s, flip_rate_dps, ramp_s):
    return FlipSequence(
        axes=axes,
        step_axes=tuple(k for k, _ in seq),
        step_angles_rad=jnp.array([a * DEG for _, a in seq]),
        dwell_s=jnp.asarray(dwell_s, dtype=float),
        flip_rate_rps=jnp.asarray(flip_rate_dps * DEG),
        ramp_s=jnp.asarray(ramp_s, dtype=float),
    )


def _five_minute(*, flip_interval_s, flip_rate_dps, ramp_s):
    angles = jnp.array([abs(a) for _, a in _SEQ_5MIN], dtype=float)
    duration_s = angles / flip_rate_dps + ramp_s
    if float(jnp.max(duration_s)) >= flip_interval_s:
        raise ValueError(
            f"flip_interval_s: must exceed the longest flip ({float(jnp.max(duration_s)):.1f} s "
            f"at flip_rate_dps={flip_rate_dps}), got {flip_interval_s}"
        )
    return _flips(
        ("x", "z"), _SEQ_5MIN, dwell_s=flip_interval_s - duration_s,
        flip_rate_dps=flip_rate_dps, ramp_s=ramp_s,
    )  # fmt: skip


def _continuous(axes, *, rate_dps, ramp_s, turn_deg, reversal):
    rate = jnp.asarray(rate_dps, dtype=float)
    if rate.shape not in ((), (1,), (len(axes),)):
        raise ValueError(
            f"rate_dps: expected a scalar or {len(axes)} rates (one per gimbal), deg/s, got {rate_dps!r}"
        )
    rate = jnp.broadcast_to(rate, (len(axes),))
    return ContinuousRotation(
        axes=axes,
        rate_rps=rate * DEG,
        ramp_s=jnp.asarray(ramp_s, dtype=float),
        turn_rad=jnp.asarray(turn_deg * DEG),
        reversal=reversal,
    )


_CONT = {"ramp_s": 2.0, "turn_deg": 360.0}
# name -> (builder, defaults, one-line description)
_LIBRARY = {
    "none": (lambda: NoRotation(), {}, "no rotation (plain strapdown)"),
    "1axis-continuous": (
        lambda **p: _continuous(("z",), reversal=False, **p),
        {"rate_dps": 6.0, "ramp_s": 2.0, "turn_deg": 360.0},
        "azimuth gimbal turning one way at 6 deg/s",
    ),
    "1axis-reversal": (
        lambda **p: _continuous(("z",), reversal=True, **p),
        {"rate_dps": 6.0, **_CONT},
        "azimuth gimbal at 6 deg/s, reversing after every full turn",
    ),
    "1axis-4pos": (
        lambda **p: _flips(("z",), _SEQ_4POS, **p),
        dict(_FLIP_DEFAULTS),
        "azimuth flips 0->180->270->90->0 deg, 300 s dwells",
    ),
    "2axis-8pos": (
        lambda **p: _flips(("x", "z"), _SEQ16[:8], **p),
        dict(_FLIP_DEFAULTS),
        "dual-axis 8 positions (first half of the 16-position sequence), 300 s dwells",
    ),
    "2axis-16pos": (
        lambda **p: _flips(("x", "z"), _SEQ16, **p),
        dict(_FLIP16_DEFAULTS),
        "dual-axis 16 positions of Zha, Chang & He (2020), 180 s dwells",
    ),
    "2axis-16pos-improved": (
        lambda **p: _flips(("x", "z"), _SEQ16_IMPROVED, **p),
        dict(_FLIP16_DEFAULTS),
        "16 positions, improved order (second-half flip pairs swapped)",
    ),
    "2axis-5min": (
        _five_minute,
        {"flip_interval_s": 300.0, "flip_rate_dps": 10.0, "ramp_s": 2.0},
        "a flip every 5 min: +-180 deg azimuth, +90 deg outer through all four quadrants",
    ),
    "2axis-calib": (
        lambda **p: _flips(("x", "z"), _SEQ_CALIB, **p),
        {**_FLIP_DEFAULTS, "dwell_s": 120.0},
        "dual-axis 24-position calibration sequence: every sensor axis up and down, 120 s dwells",
    ),
    "2axis-continuous": (
        lambda **p: _continuous(("x", "z"), reversal=True, **p),
        {"rate_dps": (4.5, 6.0), **_CONT},
        "both gimbals continuous with reversal, 4.5 and 6 deg/s",
    ),
}

# Laws designed by rotopt: one law file each in designed/ (rotopt.laws.save plus a "design" block
# with the command that reproduces it and what it measured); no overridable parameters.
DESIGNED_DIR = Path(__file__).with_name("designed")


def _designed():
    out = {}
    for path in sorted(DESIGNED_DIR.glob("*.json")):
        design = json.loads(path.read_text(encoding="utf-8")).get("design", {})
        text = f"{design.get('description', 'designed by rotopt')} ({design.get('command', path.name)})"
        out[path.stem] = (lambda path=path: load(path), {}, text)
    return out


_LIBRARY.update(_designed())

_POSITIVE = ("dwell_s", "flip_rate_dps", "ramp_s", "flip_interval_s", "turn_deg")


def names() -> tuple[str, ...]:
    """Names of the library laws."""
    return tuple(_LIBRARY)


def describe(name: str) -> str:
    """One-line description of a library law."""
    return _lookup(name)[2]


def defaults(name: str) -> dict:
    """Default parameters of a library law (datasheet units)."""
    return dict(_lookup(name)[1])


def _lookup(name):
    if name not in _LIBRARY:
        raise ValueError(f"law: unknown name {name!r}; expected one of {', '.join(_LIBRARY)}")
    return _LIBRARY[name]


def _check_number(key: str, value, scalar: bool) -> None:
    """A law parameter must be a real number (``scalar``) or a 1-d list of them; named if not."""
    try:
        arr = np.asarray(value)
    except ValueError:  # a ragged list
        arr = None
    if arr is None or arr.dtype.kind not in "iuf" or arr.ndim > (0 if scalar else 1):
        what = "a number" if scalar else "a number or a list of numbers (one per gimbal)"
        raise ValueError(f"{key}: expected {what}, got {value!r}")


def get(name: str, **params) -> AbstractRotationLaw:
    """Build library law ``name``, overriding any of its default parameters."""
    builder, default, _ = _lookup(name)
    unknown = sorted(set(params) - set(default))
    if unknown:
        allowed = ", ".join(default) or "none"
        raise ValueError(f"{unknown[0]}: not a parameter of law {name!r} (parameters: {allowed})")
    p = {**default, **params}
    for key, value in params.items():
        _check_number(key, value, scalar=not isinstance(default[key], tuple))
    for key in _POSITIVE:
        if key in p and not (math.isfinite(float(p[key])) and float(p[key]) > 0.0):
            if key == "dwell_s" and float(p[key]) == 0.0:
                continue
            raise ValueError(f"{key}: must be a finite positive number, got {p[key]!r}")
    if "rate_dps" in p:
        rates = [float(r) for r in np.atleast_1d(np.asarray(p["rate_dps"], dtype=float))]
        if not all(math.isfinite(r) and r != 0.0 for r in rates):
            raise ValueError(f"rate_dps: must be finite and non-zero, deg/s, got {p['rate_dps']!r}")
    return builder(**p)


def named_or_file(text: str) -> AbstractRotationLaw:
    """A library law by name (:func:`get`, default parameters), or the law saved in a file
    (:func:`rotopt.laws.load`) by a path ending in ``.json``: what the experiment scripts'
    ``--law``/``--laws`` options take."""
    return load(text) if str(text).endswith(".json") else get(text)


def unknown_laws(texts) -> list[str]:
    """Those of ``texts`` that :func:`named_or_file` cannot take: neither a library law's name
    nor an existing ``.json`` file (for a script's one-line error before it starts)."""
    return [t for t in texts if t not in _LIBRARY and not (str(t).endswith(".json") and Path(t).is_file())]
