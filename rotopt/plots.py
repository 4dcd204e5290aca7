"""Figures of law comparisons (matplotlib, Agg canvas: no display needed, no global state).

Functions take the per-law records of :mod:`rotopt.cli` (plain lists and dicts) and write a
PNG atomically.
"""

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rotopt.report import atomic_path, term_label

_DPI = 130


def _save(fig: Figure, path) -> None:
    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=_DPI)


def _colors(n: int):
    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


def position_error(records: Sequence[Mapping], path, title: str) -> None:
    """Horizontal error vs time, log y: expected RMS (top) and one sampled realization (bottom)."""
    fig = Figure(figsize=(10.0, 8.5), layout="constrained")
    ax_rms, ax_sample = fig.subplots(2, 1, sharex=True, sharey=True)
    top = 0.0
    for r, color in zip(records, _colors(len(records))):
        t_h = np.asarray(r["t_s"])[1:] / 3600.0
        rms = np.asarray(r["horizontal_rms_m"])[1:]
        sample = np.asarray(r["sample_horizontal_error_m"])[1:]
        ax_rms.plot(t_h, rms, color=color, lw=1.6, label=r["law"])
        ax_sample.plot(t_h, np.where(sample > 0.0, sample, np.nan), color=color, lw=1.0, ls="--",
                       label=r["law"])  # fmt: skip
        top = max(top, float(np.nanmax(rms)), float(np.nanmax(sample)))
    ax_rms.set_yscale("log")
    # Keep four decades below the largest error: the first minutes say little about a law.
    ax_rms.set_ylim(bottom=max(ax_rms.get_ylim()[0], top / 1e4))
    ax_rms.set_xlim(0.0, float(np.asarray(records[0]["t_s"])[-1]) / 3600.0)
    ax_rms.set_title("expected RMS of the grade (linear covariance)", fontsize=10)
    ax_sample.set_title("one sampled IMU with noise (the same draw for every law)", fontsize=10)
    ax_sample.set_xlabel("time, h")
    for ax in (ax_rms, ax_sample):
        ax.set_ylabel("horizontal position error, m")
        ax.grid(True, which="major", alpha=0.4)
        ax.grid(True, which="minor", alpha=0.15)
    handles, labels = ax_rms.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right center", fontsize=9, title="law")
    fig.suptitle(title)
    _save(fig, path)


def term_budget(records: Sequence[Mapping], path, title: str, min_share: float = 0.01) -> None:
    """Final-time error budget per law: each bar splits the law's horizontal error variance
    into the terms' shares (the terms' squares add up to the total's); the total RMS is
    written at the end of the bar.

    Terms below ``min_share`` of the variance for every law are pooled into "other".
    """
    names = [r["law"] for r in records]
    fields = list(records[0]["term_final_rms_m"])
    var = np.array([[r["term_final_rms_m"][f] ** 2 for f in fields] for r in records])
    total_var = var.sum(axis=1, keepdims=True)
    share = 100.0 * np.divide(var, total_var, out=np.zeros_like(var), where=total_var > 0)
    total = np.array([float(r["horizontal_rms_m"][-1]) for r in records])
    keep = share.max(axis=0) >= 100.0 * min_share
    order = np.argsort(-share.max(axis=0))
    cols = [i for i in order if keep[i]]
    other = share[:, ~keep].sum(axis=1)

    fig = Figure(figsize=(11.0, 1.2 + 0.55 * len(names)), layout="constrained")
    ax = fig.add_subplot()
    # tab20's saturated colours first, then their light partners: neighbours stay distinct.
    palette = [colormaps["tab20"](i) for i in (*range(0, 20, 2), *range(1, 20, 2))]
    y = np.arange(len(names))
    left = np.zeros(len(names))
    segments = [(share[:, i], term_label(fields[i]), palette[k % 20]) for k, i in enumerate(cols)]
    if np.any(other > 0):
        segments.append((other, "other", "0.75"))
    for width, label, color in segments:
        ax.barh(y, width, left=left, color=color, label=label, edgecolor="white", linewidth=0.5)
        for yi, x0, w in zip(y, left, width):
            if w >= 8.0:
                ax.text(x0 + w / 2, yi, f"{w:.0f}%", ha="center", va="center", fontsize=7)
        left += width
    for yi, tot in zip(y, total):
        ax.text(101.0, yi, f"{tot:,.0f} m", va="center", fontsize=9)
    ax.set_yticks(y, names)
    ax.invert_yaxis()
    ax.set_xlim(0.0, 100.0)
    ax.set_xlabel("share of the horizontal position error variance at the final time, %  "
                  "(right: total RMS, m)")  # fmt: skip
    ax.set_ylabel("rotation law")
    ax.set_title(title)
    ax.legend(loc="center left", bbox_to_anchor=(1.12, 0.5), fontsize=8, title="error term")
    _save(fig, path)
