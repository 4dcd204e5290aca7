"""Figures of law comparisons and single runs (matplotlib, Agg canvas: no display needed, no
global state).

Functions take plain lists, arrays and dicts (the per-law records and series of
:mod:`rotopt.cli`) and write a PNG atomically.
"""

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from rotopt.coefficients import term_label
from rotopt.files import atomic_path
from rotopt.units import ARCSEC_PER_RAD, NMI_M

_DPI = 130


def _save(fig: Figure, path) -> None:
    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=_DPI)


def _margins(fig: Figure, *, left_in: float, right_in: float, bottom_in: float, top_in: float, **space):
    """Fixed margins, inches, instead of a layout engine: for a grid of panels whose labels
    and legends stay inside the figure, where constrained layout would cost a second full
    draw of every tick (about 1 s of a six-panel figure)."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left_in / w, right=1.0 - right_in / w, bottom=bottom_in / h,
                        top=1.0 - top_in / h, **space)  # fmt: skip


def _colors(n: int):
    """``n`` distinct colors: tab10, and past ten the light shades of tab20 after its dark ones."""
    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    cmap = colormaps["tab20"]
    order = (*range(0, 20, 2), *range(1, 20, 2))
    return [cmap(order[i % 20]) for i in range(n)]


def position_error(records: Sequence[Mapping], path, title: str, floors: Mapping | None = None) -> None:
    """Horizontal error vs time, log y, on one scale throughout: the expected RMS of every law
    (top, for comparison), then one panel per law with its RMS, a band between the quantiles
    ``horizontal_band_q`` (5 %, 95 %) of the horizontal error magnitude
    (``horizontal_band_m`` ``(N, 2)`` of the records, see
    :func:`rotopt.metrics.horizontal_error_quantiles`) and the sampled realization (dashed).

    Overlaid, ten such bands would hide one another, hence one panel per law. The first record
    (the baseline ``none`` in :mod:`rotopt.cli.compare`) is drawn dashed above the others.
    ``floors`` (label -> ``(t_s, horizontal_rms_m)``) adds the law-invariant floors to the top
    panel, black, dotted.
    """
    n = len(records)
    cols = 2 if n > 1 else 1
    rows = -(-n // cols)
    fig = Figure(figsize=(11.0, 3.6 + 1.75 * rows))
    # Fixed margins, inches (one draw instead of constrained layout's two); the right one is
    # set below to the law legend's width. The top panel, with its time axis, sits a fixed gap
    # above the per-law panels, which share theirs.
    top_in, bottom_in, gap_in = 0.8, 1.05, 0.75
    half_in = 0.5 * (fig.get_size_inches()[1] - top_in - bottom_in - gap_in)  # the two parts' mean height
    outer = fig.add_gridspec(2, 1, height_ratios=[2.0, rows], hspace=gap_in / half_in)
    grid = outer[1].subgridspec(rows, cols, hspace=0.3, wspace=0.12)
    ax_all = fig.add_subplot(outer[0])
    axes = [fig.add_subplot(grid[i // cols, i % cols], sharex=ax_all, sharey=ax_all) for i in range(n)]
    top = 0.0
    lo_q, hi_q = (100.0 * q for q in records[0]["horizontal_band_q"])
    for ax, r, color in zip(axes, records, _colors(n)):
        t_h = np.asarray(r["t_s"])[1:] / 3600.0
        rms = np.asarray(r["horizontal_rms_m"])[1:]
        band = np.asarray(r["horizontal_band_m"])[1:]
        sample = np.asarray(r["sample_horizontal_error_m"])[1:]
        first = r is records[0]  # the baseline: drawn on top, dashed, so the others do not hide it
        ax_all.plot(t_h, rms, color=color, lw=2.0 if first else 1.6, ls="--" if first else "-",
                    zorder=3 if first else 2, label=r["law"])  # fmt: skip
        ax.fill_between(t_h, band[:, 0], band[:, 1], color=color, alpha=0.25, lw=0.0)
        ax.plot(t_h, rms, color=color, lw=1.5)
        ax.plot(t_h, np.where(sample > 0.0, sample, np.nan), color="0.15", lw=0.9, ls="--")
        ax.text(0.01, 0.94, r["law"], transform=ax.transAxes, va="top", fontsize=9, fontweight="bold")
        top = max(top, float(np.nanmax(band)), float(np.nanmax(sample)))
    for (label, (t_s, rms)), ls in zip((floors or {}).items(), (":", (0, (1, 4)), "-.")):
        ax_all.plot(np.asarray(t_s)[1:] / 3600.0, np.asarray(rms)[1:], color="k", lw=1.4, ls=ls, zorder=4,
                    label=label)  # fmt: skip
    if top > 0.0:
        ax_all.set_yscale("log")
        # Keep four decades below the largest error: the first minutes say little about a law.
        ax_all.set_ylim(bottom=max(ax_all.get_ylim()[0], top / 1e4), top=top * 1.5)
    else:  # a prior without errors: nothing to put on a log scale
        ax_all.set_ylim(-1.0, 1.0)
        ax_all.text(0.5, 0.5, "every error is zero (the prior has no error terms)", ha="center",
                    transform=ax_all.transAxes)  # fmt: skip
    ax_all.set_xlim(0.0, float(np.asarray(records[0]["t_s"])[-1]) / 3600.0)
    ax_all.set_title("expected RMS of the prior (linear covariance), every law", fontsize=10)
    ax_all.set_ylabel("horizontal position error, m")
    ax_all.set_xlabel("time, h")
    legend = ax_all.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, title="law")
    for i, ax in enumerate(axes):
        if i % cols == 0:
            ax.set_ylabel("m")
        if i >= n - cols:
            ax.set_xlabel("time, h")
        else:
            ax.tick_params(labelbottom=False)
    for ax in (ax_all, *axes):
        ax.grid(True, which="major", alpha=0.4)
        ax.grid(True, which="minor", alpha=0.12)
    key = [Patch(color="0.5", alpha=0.35, lw=0.0), Line2D([], [], color="0.5", lw=1.5),
           Line2D([], [], color="0.15", lw=0.9, ls="--")]  # fmt: skip
    fig.legend(key, [f"{lo_q:g}-{hi_q:g} % range of the horizontal error", "expected RMS",
                     "one sampled IMU with noise (the same draw for every law)"],
               loc="lower center", bbox_to_anchor=(0.5, 0.0), ncols=3, fontsize=8,
               title="per-law panels")  # fmt: skip
    fig.suptitle(title)
    legend_in = legend.get_window_extent(FigureCanvasAgg(fig).get_renderer()).width / fig.dpi
    _margins(fig, left_in=0.85, right_in=legend_in + 0.25, bottom_in=bottom_in, top_in=top_in)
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
    # tab20's saturated colours first, then their light partners: neighbours stay distinct. Its
    # greys (14, 15) are left out: they are hard to tell apart from each other and from "other".
    palette = [colormaps["tab20"](i) for i in (*range(0, 20, 2), *range(1, 20, 2)) if i not in (14, 15)]
    y = np.arange(len(names))
    left = np.zeros(len(names))
    segments = [(share[:, i], term_label(fields[i]), palette[k % len(palette)]) for k, i in enumerate(cols)]
    if np.any(other > 0):
        segments.append((other, "other", "0.75"))
    if not np.any(total_var > 0):
        ax.text(50.0, 0.5 * (len(names) - 1), "every term is zero (the prior has no error terms)",
                ha="center", va="center")  # fmt: skip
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
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right center", fontsize=8, title="error term")
    _save(fig, path)


def simulation_errors(series: Mapping, path, title: str) -> None:
    """Error histories of one run: horizontal position error (m, with nmi on the right; East
    and North thin), velocity error (m/s) and attitude error (arcsec), ENU components, vs hours.

    ``series`` holds ``t_s`` ``(N,)``, ``position_error_m``, ``velocity_error_mps`` and
    ``attitude_error_arcsec`` ``(N, 3)`` (ENU) and ``horizontal_error_m`` ``(N,)``. A component
    that is zero throughout (the held vertical channel) is left out.
    """
    t_h = np.asarray(series["t_s"]) / 3600.0
    fig = Figure(figsize=(10.0, 9.0), layout="constrained")
    ax_pos, ax_vel, ax_att = fig.subplots(3, 1, sharex=True)
    pos = np.asarray(series["position_error_m"])
    ax_pos.plot(t_h, np.asarray(series["horizontal_error_m"]), color="k", lw=1.8, label="horizontal")
    for i, (name, color) in enumerate(zip(("East", "North"), _colors(2))):
        ax_pos.plot(t_h, pos[:, i], color=color, lw=0.9, label=name)
    ax_pos.set_ylabel("position error, m")
    ax_pos.secondary_yaxis("right", functions=(lambda m: m / NMI_M, lambda nmi: nmi * NMI_M)).set_ylabel(
        "nmi"
    )
    panels = (
        (ax_vel, np.asarray(series["velocity_error_mps"]), "velocity error, m/s"),
        (ax_att, np.asarray(series["attitude_error_arcsec"]), "attitude error (phi angle), arcsec"),
    )
    for ax, values, label in panels:
        for i, (name, color) in enumerate(zip(("East", "North", "Up"), _colors(3))):
            if np.any(values[:, i] != 0.0):
                ax.plot(t_h, values[:, i], color=color, lw=1.1, label=name)
        ax.set_ylabel(label)
    ax_att.set_xlabel("time, h")
    ax_att.set_xlim(0.0, float(t_h[-1]))
    for ax in (ax_pos, ax_vel, ax_att):
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(True, alpha=0.4)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper left", fontsize=8, ncols=3)
        else:  # every component zero throughout: an error-free IMU
            ax.text(0.5, 0.5, "zero throughout", ha="center", va="center", transform=ax.transAxes)
    fig.suptitle(title)
    _save(fig, path)


_BODY_AXES = ("body x (right)", "body y (forward)", "body z (up)")


def projected_errors(series: Mapping, path, title: str, integrated: bool = False) -> None:
    """Sensor errors projected to body axes, ``C_s^b dw^s`` and ``C_s^b df^s``, per law (the
    review's Fig. 3), or with ``integrated=True`` their running time integrals (its Fig. 4b).

    ``series`` holds ``t_s`` ``(N,)`` and ``laws``: law name -> ``{"gyro_dph": (N, 3),
    "accel_mps2": (N, 3)}`` (body axes; deg/h and m/s^2) and optionally ``"period_s"`` (the
    law's cycle, s; ``inf`` for none). Integrals are by the trapezoidal rule, shown in deg and
    m/s. Two rows (gyro, accelerometer), one column per body axis.

    Each law is drawn over its first cycle, the time axis in fractions of that cycle, so that a
    short cycle (the 124 s of ``1axis-reversal``) is resolved next to a long one; a law without a
    cycle (``none``) is drawn over the whole series, on top, black and dashed, so that the
    baseline is not hidden under the others.
    """
    t_s = np.asarray(series["t_s"], dtype=float)
    fig = Figure(figsize=(13.0, 7.0))
    _margins(fig, left_in=0.95, right_in=0.15, bottom_in=1.1, top_in=0.75, hspace=0.18, wspace=0.3)
    axes = fig.subplots(2, 3, sharex=True)
    rows = (("gyro_dph", 1.0 / 3600.0, "gyro error", "deg/h", "deg"),
            ("accel_mps2", 1.0, "accelerometer error", "m/s²", "m/s"))  # fmt: skip
    laws_ = series["laws"]
    spans, styles = {}, {}
    for (name, data), color in zip(laws_.items(), _colors(len(laws_))):
        period = float(data.get("period_s", np.inf))
        cyclic = np.isfinite(period) and period <= t_s[-1] + 1e-9
        spans[name] = period if cyclic else float(t_s[-1])
        what = f"one {_duration_label(period)} cycle" if cyclic else f"{_duration_label(t_s[-1])}, no cycle"
        style = dict(color=color, lw=1.0) if cyclic else dict(color="k", lw=1.6, ls="--", zorder=3)
        styles[name] = {**style, "label": f"{name} ({what})"}
    for row, (key, to_int, what, unit, int_unit) in enumerate(rows):
        for col in range(3):
            ax = axes[row, col]
            for name, data in laws_.items():
                y = np.asarray(data[key], dtype=float)[:, col]
                if integrated:
                    dt = np.diff(t_s)
                    y = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * dt)]) * to_int
                keep = t_s <= spans[name] + 1e-9
                ax.plot(t_s[keep] / spans[name], y[keep], **styles[name])
            ax.axhline(0.0, color="0.6", lw=0.6)
            ax.grid(True, alpha=0.4)
            label = f"∫ {what} dt, {int_unit}" if integrated else f"{what}, {unit}"
            ax.set_ylabel(label)
            ax.set_title(f"{'gyro' if row == 0 else 'accel'}, {_BODY_AXES[col]}", fontsize=10)
            if row == 1:
                ax.set_xlabel("time, fraction of the law's cycle")
    axes[0, 0].set_xlim(0.0, 1.0)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncols=len(labels), fontsize=9,
               title="law")  # fmt: skip
    fig.suptitle(title)
    _save(fig, path)


def _duration_label(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 600.0 else f"{seconds / 60.0:.1f} min"


HEADING_ZOOM_S = 1800.0  # heading figure: the right-hand panels show the last 30 min


def heading_error(records: Sequence[Mapping], path, title: str) -> None:
    """Heading error (``+phi_U`` of the sampled realization, arcsec, at the times
    ``heading_t_s``) vs time, one row per law (each law on its own scale, so the oscillation
    at the rotation frequency shows): the whole run in hours, and on the right its last
    :data:`HEADING_ZOOM_S` in minutes, where a cycle of a few minutes is resolved.

    Records without ``sample_heading_error_rad`` are left out; nothing is written if none has it.
    """
    records = [r for r in records if "sample_heading_error_rad" in r]
    if not records:
        return
    fig = Figure(figsize=(12.0, 1.0 + 1.9 * len(records)))
    _margins(fig, left_in=1.0, right_in=0.15, bottom_in=0.55, top_in=1.05, hspace=0.12, wspace=0.12)
    axes = fig.subplots(len(records), 2, squeeze=False, gridspec_kw={"width_ratios": [3.2, 1.0]})
    end_s = float(np.asarray(records[0]["heading_t_s"])[-1])
    zoom_s = min(HEADING_ZOOM_S, end_s)
    for (ax, ax_zoom), r, color in zip(axes, records, _colors(len(records))):
        t_s = np.asarray(r["heading_t_s"], dtype=float)
        psi = np.asarray(r["sample_heading_error_rad"], dtype=float) * ARCSEC_PER_RAD
        ax.plot(t_s / 3600.0, psi, color=color, lw=1.0, label=r["law"])
        last = t_s >= t_s[-1] - zoom_s - 1e-9
        ax_zoom.plot(t_s[last] / 60.0, psi[last], color=color, lw=1.0, marker=".", ms=2.0)
        ax.axhline(0.0, color="0.6", lw=0.6)  # not in the zoom: it would squash the oscillation
        ax.grid(True, alpha=0.4)
        ax_zoom.grid(True, alpha=0.4)
        ax.set_ylabel("heading error,\narcsec")
        ax.legend(loc="upper left", fontsize=8)
    for col in range(2):
        for ax in axes[:-1, col]:
            ax.sharex(axes[-1, col])
            ax.tick_params(labelbottom=False)
    axes[-1, 0].set_xlabel("time, h")
    axes[-1, 0].set_xlim(0.0, end_s / 3600.0)
    axes[-1, 1].set_xlabel("time, min")
    axes[-1, 1].set_xlim((end_s - zoom_s) / 60.0, end_s / 60.0)
    axes[0, 1].set_title(f"last {zoom_s / 60.0:g} min (a dot per saved sample)", fontsize=9)
    fig.suptitle(title)
    _save(fig, path)


_STYLES = ("-", "--", ":", "-.")
_MARKERS = ("o", "s", "^", "v", "D", "x")
_GRADE_BANDS = ((0.1, 0.5, "gold", "medium"), (0.5, 1.0, "darkorange", "low"))


def sigma_history(result, fields, labels, path, title: str, floor: float = 1e-3) -> None:
    """sigma_k of the calibrated coefficients vs hours, log y, one panel per coefficient field,
    with the review's grade bands shaded (good < 0.1 < medium < 0.5 < low < 1)."""
    t_h = np.asarray(result["t_s"], dtype=float) / 3600.0
    sigma = np.asarray(result["sigma_ratio"], dtype=float)
    n_cols = 2 if len(fields) > 1 else 1
    n_rows = -(-len(fields) // n_cols)
    fig = Figure(figsize=(11.0, 1.3 + 2.6 * n_rows))
    _margins(fig, left_in=0.8, right_in=0.15, bottom_in=0.55, top_in=1.0, hspace=0.4, wspace=0.06)
    axes = np.atleast_1d(fig.subplots(n_rows, n_cols, sharex=True, sharey=True, squeeze=False)).ravel()
    low = max(floor, 0.5 * float(np.nanmin(sigma))) if sigma.size else floor
    for ax, field in zip(axes, fields):
        ax.axhspan(low, 0.1, color="tab:green", alpha=0.12, lw=0)
        for lo, hi, color, _ in _GRADE_BANDS:
            ax.axhspan(lo, hi, color=color, alpha=0.15, lw=0)
        ax.axhspan(1.0, 1.6, color="tab:red", alpha=0.12, lw=0)
        cols = [i for i, lab in enumerate(labels) if lab.startswith(field + "[")]
        # Curves that coincide (at sigma ~ 1, unobservable) stay apart by their line styles and
        # their markers, staggered in time.
        every = max(1, t_h.size // 8)
        for k, (i, color) in enumerate(zip(cols, _colors(len(cols)))):
            ax.plot(t_h, np.maximum(sigma[:, i], low), color=color, lw=1.3, label=labels[i][len(field) :],
                    ls=_STYLES[k % len(_STYLES)], marker=_MARKERS[k % len(_MARKERS)], ms=4,
                    markevery=(k * every // max(1, len(cols)), every))  # fmt: skip
        ax.set_yscale("log")
        ax.set_ylim(low, 1.6)
        ax.set_title(term_label(field), fontsize=10)
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(loc="lower left", fontsize=8, ncols=min(3, len(cols)))
    for ax in axes[len(fields) :]:
        ax.set_visible(False)
    for ax in axes[::n_cols]:
        ax.set_ylabel("σ_k = sqrt(P_k / P_0)")
    for ax in axes[: len(fields)][-n_cols:]:  # the last panel of each column, above a hidden one too
        ax.tick_params(labelbottom=True)
        ax.set_xlabel("time, h")
    axes[0].set_xlim(0.0, float(t_h[-1]))
    bands = "shaded: good < 0.1 (green), medium 0.1-0.5 (yellow), low 0.5-1 (orange), unobservable ≥ 1 (red)"
    fig.suptitle(f"{title}\n{bands}", fontsize=11)
    _save(fig, path)


def som_singular_values(singular_values, rank: int, rtol: float, path, title: str) -> None:
    """Singular values of the stripped observability matrix (relative to the largest), log y,
    with the rank threshold."""
    s = np.asarray(singular_values, dtype=float)
    fig = Figure(figsize=(8.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    idx = np.arange(1, s.size + 1)
    shown = np.maximum(s, 1e-18)
    ax.semilogy(idx[:rank], shown[:rank], "o-", color="tab:blue", ms=4, label=f"kept: rank {rank}/{s.size}")
    if rank < s.size:
        ax.semilogy(idx[rank:], shown[rank:], "o", color="tab:red", ms=4, label="unobservable")
    ax.axhline(rtol, color="0.4", ls="--", lw=0.9, label=f"threshold {rtol:g}")
    ax.set_xlabel("singular value index")
    ax.set_ylabel("singular value / largest")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def loss_history(history, path, title: str, anneal=None) -> None:
    """Loss of every start vs optimizer step (``history`` ``(steps, K)``), and the best so far;
    with ``anneal`` (the anneal's best loss after each iteration) a first panel shows that stage."""
    h = np.asarray(history, dtype=float)
    fig = Figure(figsize=(11.0 if anneal is not None else 8.0, 4.5), layout="constrained")
    if anneal is not None:
        ax_a, ax = fig.subplots(1, 2, sharey=True)
        a = np.asarray(anneal, dtype=float)
        ax_a.plot(np.arange(1, a.size + 1), a, color="black", lw=2.0, ls="--", label="best so far")
        ax_a.set_xlabel("anneal iteration")
        ax_a.set_ylabel("loss (objective)")
        ax_a.set_title("stage 1: anneal on the flip lattice", fontsize=10)
        ax_a.grid(True, alpha=0.3)
        ax_a.legend(fontsize=8)
    else:
        ax = fig.add_subplot()
    steps = np.arange(1, h.shape[0] + 1)
    for k, color in zip(range(h.shape[1]), _colors(h.shape[1])):
        ax.plot(steps, h[:, k], color=color, lw=1.2, alpha=0.8, label=f"start {k}")
    best = np.fmin.accumulate(np.nanmin(h, axis=1)) if h.size else h
    ax.plot(steps, best, color="black", lw=2.0, ls="--", label="best so far")
    ax.set_xlabel("optimizer step")
    ax.set_ylabel("loss (objective + limits penalty)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncols=2)
    if anneal is not None:
        ax.set_title("stage 2: Adam from the annealed law", fontsize=10)
        fig.suptitle(title, fontsize=11)
    else:
        ax.set_title(title, fontsize=11)
    _save(fig, path)


def gimbal_angles(t_s, angles_deg, axes, path, title: str) -> None:
    """Each gimbal's angle over one cycle, deg, vs minutes."""
    t_min = np.asarray(t_s, dtype=float) / 60.0
    theta = np.asarray(angles_deg, dtype=float)
    fig = Figure(figsize=(9.0, 1.2 + 2.2 * len(axes)), layout="constrained")
    subplots = np.atleast_1d(fig.subplots(len(axes), 1, sharex=True, squeeze=False)).ravel()
    for k, (ax, name, color) in enumerate(zip(subplots, axes, _colors(len(axes)))):
        ax.plot(t_min, theta[:, k], color=color, lw=1.4)
        ax.set_ylabel(f"gimbal {k} ({name}), deg")
        ax.grid(True, alpha=0.3)
    subplots[-1].set_xlabel("time in the cycle, min")
    subplots[0].set_xlim(0.0, float(t_min[-1]))
    fig.suptitle(title, fontsize=11)
    _save(fig, path)


def design_position_error(series, floor, path, title: str) -> None:
    """Expected RMS horizontal error, m (log y) vs hours: each ``(name, t_s, rms_m)`` of
    ``series`` (the first, the design, drawn thick) and the law-invariant ``floor`` ``(t_s, m)``."""
    fig = Figure(figsize=(9.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    for i, ((name, t, h), color) in enumerate(zip(series, _colors(len(series)))):
        ax.plot(np.asarray(t)[1:] / 3600.0, np.asarray(h)[1:], color=color, lw=2.4 if i == 0 else 1.3,
                label=name)  # fmt: skip
    ax.plot(np.asarray(floor[0])[1:] / 3600.0, np.asarray(floor[1])[1:], color="gray", lw=1.5, ls=":",
            label="law-invariant floor")  # fmt: skip
    ax.set_yscale("log")
    ax.set_xlabel("time, h")
    ax.set_ylabel("RMS horizontal position error, m")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=9)
    ax.set_title(title, fontsize=11)
    _save(fig, path)


def design_sigma(curves, path, title: str) -> None:
    """The worst sigma_k of the calibrated coefficients vs hours (log y) for each
    ``(name, t_s, worst_sigma)``, with the good threshold 0.1."""
    fig = Figure(figsize=(9.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    for i, ((name, t, s), color) in enumerate(zip(curves, _colors(len(curves)))):
        ax.plot(np.asarray(t) / 3600.0, np.asarray(s), color=color, lw=2.4 if i == 0 else 1.3, label=name)
    ax.axhline(0.1, color="tab:green", ls="--", lw=1.2, label="good: σ_k < 0.1")
    ax.set_yscale("log")
    ax.set_xlabel("time, h")
    ax.set_ylabel("max over coefficients of σ_k = sqrt(P_k / P_0)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=9)
    ax.set_title(title, fontsize=11)
    _save(fig, path)


def pareto_front(points, front, path, title: str, never_h: float, targets=None) -> None:
    """Navigation against calibration: each ``(name, excess_m, time_to_good_h)`` of ``points``
    as a marker (``time_to_good_h`` ``None``: never good within the window, drawn on the
    dotted line at ``never_h``), the ``front`` ``[(excess_m, time_h), ...]`` of a weight sweep as
    a line, and optional ``targets`` ``(excess_m, time_h)``: the target region, shaded."""
    fig = Figure(figsize=(9.0, 5.5), layout="constrained")
    ax = fig.add_subplot()

    def xy(x, y):  # log x: an excess of zero is drawn at 1 mm
        return max(float(x), 1e-3), never_h if y is None else float(y)

    if front:
        fx, fy = zip(*sorted(xy(x, y) for x, y in front))
        ax.plot(fx, fy, color="black", lw=1.2, ls="--", marker="o", ms=4,
                label="weight sweep")  # fmt: skip
    markers = "osD^v<>ph*"
    for i, ((name, x, y), color) in enumerate(zip(points, _colors(len(points)))):
        px, py = xy(x, y)
        ax.plot([px], [py], ls="none", marker=markers[i % len(markers)], ms=9, color=color, mec="black",
                mew=0.6, label=name)  # fmt: skip
    ax.set_xscale("log")
    ax.axhline(never_h, color="gray", ls=":", lw=1.0)
    lo, hi = ax.get_xlim()
    ax.text(hi, never_h, f"never all good within {never_h:g} h ", ha="right", va="bottom", fontsize=8,
            color="gray")  # fmt: skip
    if targets is not None:
        tx, ty = targets
        ax.fill_between([lo, tx], 0.0, ty, color="tab:green", alpha=0.12, label="target region")
        ax.set_xlim(lo, hi)
    ax.set_ylim(0.0, never_h * 1.08)
    ax.set_xlabel("final excess over the law-invariant floor, m (log)")
    ax.set_ylabel("time until all calibrated coefficients are good, h")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncols=2, loc="lower left")
    ax.set_title(title, fontsize=10)
    _save(fig, path)
