"""Result files: atomic writes, JSON caches and the law-comparison summary table.

Plain Python and NumPy only (no plotting, no progress bars), so notebooks can use it too.
"""

import contextlib
import json
import math
import os
import re
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path

NMI_M = 1852.0  # one international nautical mile, m
HEADING_WINDOW_S = 7200.0  # heading oscillation: over the last 2 h of the sampled run
_ARCSEC_PER_RAD = 180.0 / math.pi * 3600.0
_UNIT_SUFFIX = re.compile(r"_(rps_per_mps2|rps|mps2|rad|s|m)$")


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; on success it replaces ``path`` atomically.

    The temporary file lives in the same folder, so ``os.replace`` never crosses file systems
    and a reader sees either the old file or the complete new one. On error it is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json(path, obj) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically (NaN and infinity refused)."""
    write_text(path, json.dumps(obj, indent=1, allow_nan=False) + "\n")


def read_json(path):
    """The JSON object in ``path``, or ``None`` if the file is missing or unreadable."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def term_label(field: str) -> str:
    """Short display name of an error term: the ImuErrors field without its unit suffix."""
    return _UNIT_SUFFIX.sub("", field)


def heading_oscillation_arcsec(t_s, heading_error_rad, window_s: float = HEADING_WINDOW_S):
    """Peak-to-peak heading oscillation, arcsec: over the last ``window_s`` (2 h) of the series
    (all of it if shorter), the peak-to-peak of the heading error about its least-squares
    straight line, so a steady drift does not count, only the oscillation about it.

    ``None`` with fewer than three samples in the window.
    """
    t = [float(x) for x in t_s]
    y = [float(x) * _ARCSEC_PER_RAD for x in heading_error_rad]
    keep = [i for i, ti in enumerate(t) if ti >= t[-1] - window_s - 1e-9]
    if len(keep) < 3:
        return None
    tw, yw = [t[i] for i in keep], [y[i] for i in keep]
    tm, ym = sum(tw) / len(tw), sum(yw) / len(yw)
    sxx = sum((ti - tm) ** 2 for ti in tw)
    slope = sum((ti - tm) * (yi - ym) for ti, yi in zip(tw, yw)) / sxx
    resid = [yi - ym - slope * (ti - tm) for ti, yi in zip(tw, yw)]
    return max(resid) - min(resid)


def summarize(records: Sequence[Mapping], hours: float, baseline: str = "none") -> list[dict]:
    """Summary rows of per-law records (see :mod:`rotopt.cli`), in the records' order.

    Each record needs ``law``, ``description``, ``horizontal_rms_m`` (series),
    ``sample_horizontal_error_m`` (series) and ``term_final_rms_m`` (field -> m).
    ``improvement_over_none`` is the baseline's final RMS over the law's (``None`` without a
    baseline record). ``heading_oscillation_arcsec`` is :func:`heading_oscillation_arcsec` of
    the record's ``sample_heading_error_rad`` (``None`` without one).
    """
    base = next((r for r in records if r["law"] == baseline), None)
    base_rms = base["horizontal_rms_m"][-1] if base is not None else None
    rows = []
    for r in records:
        rms = float(r["horizontal_rms_m"][-1])
        terms = sorted(r["term_final_rms_m"].items(), key=lambda kv: kv[1], reverse=True)
        rows.append(
            {
                "law": r["law"],
                "description": r["description"],
                "final_rms_m": rms,
                "final_rms_nmi": rms / NMI_M,
                "rms_nmi_per_h": rms / NMI_M / hours,
                "improvement_over_none": None if base_rms is None else float(base_rms) / rms,
                "sample_final_error_m": float(r["sample_horizontal_error_m"][-1]),
                "top_terms": [{"term": k, "rms_m": float(v)} for k, v in terms[:3]],
                "heading_oscillation_arcsec": (
                    heading_oscillation_arcsec(r["t_s"], r["sample_heading_error_rad"])
                    if "sample_heading_error_rad" in r
                    else None
                ),
            }
        )
    return rows


def _fmt(x: float, digits: int = 3) -> str:
    """A number with ``digits`` significant figures, without an exponent for ordinary sizes."""
    if x is None or not math.isfinite(x):
        return "-"
    if x != 0.0 and (abs(x) >= 1e6 or abs(x) < 1e-3):
        return f"{x:.{digits - 1}e}"
    decimals = max(0, digits - 1 - math.floor(math.log10(abs(x)))) if x != 0.0 else 0
    return f"{x:.{decimals}f}"


def markdown_table(rows: Sequence[Mapping], hours: float) -> str:
    """The summary rows as a GitHub-flavoured markdown table."""
    h = f"{hours:g}"
    lines = [
        f"| law | RMS at {h} h, m | RMS, nmi | nmi/h | vs none | sample at {h} h, m "
        "| heading osc., arcsec p-p | top terms (RMS, m) |",
        "|---|--:|--:|--:|--:|--:|--:|---|",
    ]
    for r in rows:
        imp = r["improvement_over_none"]
        top = ", ".join(f"{term_label(t['term'])} {_fmt(t['rms_m'])}" for t in r["top_terms"])
        lines.append(
            f"| {r['law']} | {_fmt(r['final_rms_m'])} | {_fmt(r['final_rms_nmi'])} | "
            f"{_fmt(r['rms_nmi_per_h'])} | {'-' if imp is None else _fmt(imp) + 'x'} | "
            f"{_fmt(r['sample_final_error_m'])} | {_fmt(r.get('heading_oscillation_arcsec'))} | {top} |"
        )
    return "\n".join(lines) + "\n"
