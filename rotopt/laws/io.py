"""Law files: ``save(law, path)`` and ``load(path)``, JSON that round-trips bit-exactly.

Layout (``format`` ``"rotopt.law"``, ``version`` 1)::

    {"format": "rotopt.law", "version": 1,
     "law": {"class": "FlipSequence",
             "structure": {"axes": ["x", "z"], "step_axes": [1, 0, ...]},
             "parameters": {"dwell_s": {"unit": "s", "shape": [], "value": 180.0,
                                        "hex": ["0x1.6800000000000p+7"]}, ...},
             "derived": {...}}}

``structure`` holds the static fields (gimbal chain, step template, bounds), ``parameters``
every array field with its unit, shape, readable value and the exact bits as C99 hex floats
(``float.hex``), which is what :func:`load` reads. A law inside a law (``MisalignedGimbals``)
is a nested ``law`` object. ``derived`` (designable laws only) lists the physical values the
raw parameters stand for, for readers; :func:`load` ignores it.
"""

import dataclasses
import hashlib
import json
import math
import os

import jax.numpy as jnp
import numpy as np

from rotopt.laws.base import AbstractRotationLaw, MisalignedGimbals
from rotopt.laws.continuous import ContinuousRotation
from rotopt.laws.designable import DesignedFlips, FourierLaw
from rotopt.laws.fixed import NoRotation
from rotopt.laws.flips import FlipSequence

FORMAT = "rotopt.law"
VERSION = 1
CLASSES = {c.__name__: c for c in (NoRotation, FlipSequence, ContinuousRotation, MisalignedGimbals,
                                   DesignedFlips, FourierLaw)}  # fmt: skip
_UNITS = {
    "step_angles_rad": "rad",
    "dwell_s": "s",
    "flip_rate_rps": "rad/s",
    "ramp_s": "s",
    "rate_rps": "rad/s",
    "turn_rad": "rad",
    "axis_tilt_rad": "rad",
    "raw_angles": "rad (before the closure projection)",
    "raw_dwell": "1 (dwell_s = min_dwell_s + softplus(raw))",
    "raw_rate": "1 (flip_rate_rps = max_rate_rps * sigmoid(raw))",
    "raw_ramp": "1 (ramp_s = 2 flip_rate_rps / max_accel_rps2 + softplus(raw))",
    "raw_cycle": "1 (period_s from softplus or sigmoid of raw, see FourierLaw)",
    "raw_cos": "rad (before the rate/acceleration squash)",
    "raw_sin": "rad (before the rate/acceleration squash)",
}
_DERIVED = {
    DesignedFlips: {"step_angles_rad": "rad", "dwell_s": "s", "flip_rate_rps": "rad/s", "ramp_s": "s",
                    "period_s": "s"},
    FourierLaw: {"period_s": "s", "cos_rad": "rad", "sin_rad": "rad"},
}  # fmt: skip


def _array_json(x, unit):
    arr = np.asarray(x, dtype=np.float64)
    flat = [float(v) for v in arr.reshape(-1)]
    readable = [v if math.isfinite(v) else str(v) for v in flat]
    return {
        "unit": unit,
        "shape": list(arr.shape),
        "value": readable[0]
        if arr.ndim == 0
        else np.array(readable, dtype=object).reshape(arr.shape).tolist(),
        "hex": [v.hex() for v in flat],
    }


def _static_json(v):
    if isinstance(v, tuple):
        return [_static_json(x) for x in v]
    if isinstance(v, float):
        return {"float": v.hex()}
    if v is None or isinstance(v, (bool, int, str)):
        return v
    raise TypeError(f"cannot store static value {v!r}")


def _encode(law):
    cls = type(law)
    if cls.__name__ not in CLASSES or CLASSES[cls.__name__] is not cls:
        raise ValueError(f"law: cannot save a {cls.__name__} (savable: {', '.join(CLASSES)})")
    structure, parameters, nested = {}, {}, {}
    for f in dataclasses.fields(law):
        v = getattr(law, f.name)
        if f.metadata.get("static", False):
            structure[f.name] = _static_json(v)
        elif isinstance(v, AbstractRotationLaw):
            nested[f.name] = _encode(v)
        else:
            parameters[f.name] = _array_json(v, _UNITS.get(f.name, "1"))
    out = {"class": cls.__name__, "structure": structure, "parameters": parameters}
    if nested:
        out["laws"] = nested
    if cls in _DERIVED:
        out["derived"] = {k: _array_json(getattr(law, k), u) for k, u in _DERIVED[cls].items()}
    return out


def fingerprint(law: AbstractRotationLaw) -> str:
    """SHA-256 (hex) of ``law``'s saved form: its class, structure and every parameter to the
    bit. Two laws have the same fingerprint when :func:`save` writes them alike; a changed
    parameter, step template or class changes it (what a cache of results keys a law by)."""
    return hashlib.sha256(json.dumps(_encode(law), sort_keys=True).encode()).hexdigest()


def save(law: AbstractRotationLaw, path) -> None:
    """Write ``law`` to ``path`` as JSON (see the module docstring); :func:`load` reads it back
    bit-exactly."""
    if not isinstance(law, AbstractRotationLaw):
        raise ValueError(f"law: expected a rotation law, got {type(law).__name__}")
    text = json.dumps({"format": FORMAT, "version": VERSION, "law": _encode(law)}, indent=1)
    tmp = f"{os.fspath(path)}.tmp"
    with open(tmp, "w") as fh:
        fh.write(text + "\n")
    os.replace(tmp, path)


def _static_value(v, where):
    if isinstance(v, list):
        return tuple(_static_value(x, where) for x in v)
    if isinstance(v, dict):
        if set(v) != {"float"}:
            raise ValueError(f"{where}: expected {{'float': hex}}, got {v!r}")
        return _hex(v["float"], where)
    if v is None or isinstance(v, (bool, int, str)):
        return v
    raise ValueError(f"{where}: unexpected value {v!r}")


def _hex(s, where):
    if not isinstance(s, str):
        raise ValueError(f"{where}: expected a hex float string, got {s!r}")
    try:
        return float.fromhex(s)
    except ValueError:
        raise ValueError(f"{where}: not a hex float: {s!r}") from None


def _decode(obj, where):
    if not isinstance(obj, dict):
        raise ValueError(f"{where}: expected an object, got {type(obj).__name__}")
    name = obj.get("class")
    if name not in CLASSES:
        raise ValueError(f"{where}.class: unknown law class {name!r} (known: {', '.join(CLASSES)})")
    cls = CLASSES[name]
    structure, parameters, nested = obj.get("structure"), obj.get("parameters"), obj.get("laws", {})
    if not isinstance(structure, dict) or not isinstance(parameters, dict) or not isinstance(nested, dict):
        raise ValueError(f"{where}: expected 'structure' and 'parameters' objects")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.metadata.get("static", False):
            if f.name not in structure:
                raise ValueError(f"{where}.structure.{f.name}: missing")
            kwargs[f.name] = _static_value(structure[f.name], f"{where}.structure.{f.name}")
        elif f.name in nested:
            kwargs[f.name] = _decode(nested[f.name], f"{where}.laws.{f.name}")
        else:
            p = parameters.get(f.name)
            if not isinstance(p, dict) or "hex" not in p or "shape" not in p:
                raise ValueError(f"{where}.parameters.{f.name}: missing (expected shape and hex)")
            values = (
                [_hex(s, f"{where}.parameters.{f.name}") for s in p["hex"]]
                if isinstance(p["hex"], list)
                else None
            )
            shape = p["shape"]
            if values is None or not isinstance(shape, list) or math.prod(shape) != len(values):
                raise ValueError(
                    f"{where}.parameters.{f.name}: {len(values or [])} values do not fill shape {shape!r}"
                )
            kwargs[f.name] = jnp.asarray(np.array(values, dtype=np.float64).reshape(shape))
    known = {f.name for f in dataclasses.fields(cls)}
    for group, keys in (("structure", structure), ("parameters", parameters), ("laws", nested)):
        extra = sorted(set(keys) - known)
        if extra:
            raise ValueError(f"{where}.{group}.{extra[0]}: not a field of {name}")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: not a valid {name}: {err}") from None


def load(path) -> AbstractRotationLaw:
    """Read a law written by :func:`save`. Raises ValueError naming ``path`` and the entry at
    fault for a missing, unreadable or malformed file."""
    try:
        with open(path) as fh:
            text = fh.read()
    except OSError as err:
        raise ValueError(f"path: cannot read law file {os.fspath(path)!r}: {err.strerror}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"path: {os.fspath(path)!r} is not JSON ({err})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f'path: {os.fspath(path)!r} is not a rotopt law file (no "format": "{FORMAT}")')
    if doc.get("version") != VERSION:
        raise ValueError(
            f"path: {os.fspath(path)!r} has law file version {doc.get('version')!r}, expected {VERSION}"
        )
    return _decode(doc.get("law"), f"path: {os.fspath(path)}: law")
