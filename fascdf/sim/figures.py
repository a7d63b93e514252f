"""Figures of runs, from a scenario's [[figures]]: one run (`fascdf run`) or several overlaid
(`fascdf plot`, docs/data/make_figures.py), by the same code.

Each figure is a full-run panel and, when its spec gives `zoom = SECONDS`, a second panel
with the last seconds at their own scale (the residual set, invisible under the initial
transient otherwise). Titles, axis labels and legends take matplotlib mathtext
(`'$\\beta$ [rad]'`). Sizes are for print: 7 in wide (a two-column figure), fonts 8-9 pt.
A curve of more samples than the panel can show is drawn as its min/max envelope per bin, so
no peak is lost and a PDF or SVG stays small. Every file is written atomically.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fascdf.files import atomic_writer

FORMATS = ("png", "pdf", "svg")
WIDTH_IN = 7.0
HEIGHT_IN = 2.6
RUN_DPI = 150        # fascdf run's own figures
PLOT_DPI = 300       # fascdf plot's default (print)
MAX_POINTS = 6000    # per curve and panel: min/max envelope beyond
STYLE = {"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 8,
         "xtick.labelsize": 8, "ytick.labelsize": 8, "lines.linewidth": 1.0, "savefig.bbox": "tight",
         "svg.fonttype": "none", "pdf.fonttype": 42}
LINESTYLES = ("-", "--", ":", "-.")


@dataclass(frozen=True)
class PlottedRun:
    """One run's recorded signals, and the label its curves get in an overlay."""

    label: str
    times: np.ndarray
    signals: Mapping[str, np.ndarray]


def envelope(times: np.ndarray, values: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """At most ~max_points samples: the smallest and the largest of each bin, in time order."""
    n = len(values)
    if n <= max_points:
        return times, values
    size = math.ceil(n / (max_points // 2))
    whole = n // size * size
    index = np.concatenate([envelope_index(values[:whole], size), np.arange(whole, n)])
    return times[index], values[index]


def envelope_index(values: np.ndarray, size: int) -> np.ndarray:
    """The rows of the smallest and the largest value of each `size` rows, in order (len(values)
    a multiple of size; a bin of NaNs gives its first row twice)."""
    blocks = values.reshape(-1, size)
    if not np.isnan(blocks).any():   # the common case, ten times faster (the explorer draws on every change)
        low, high = blocks.argmin(axis=1), blocks.argmax(axis=1)
    else:
        with np.errstate(invalid="ignore"):
            low, high = np.nanargmin(np.where(np.isnan(blocks), np.inf, blocks), axis=1), \
                np.nanargmax(np.where(np.isnan(blocks), -np.inf, blocks), axis=1)
    base = np.arange(blocks.shape[0]) * size
    return np.sort(np.stack([base + low, base + high], axis=1), axis=1).ravel()


def curve_values(expression: str, run: PlottedRun) -> np.ndarray:
    """The curve's values at every recorded point (raises IndexExpressionError)."""
    from fascdf.sim.indexes import evaluate_array

    with np.errstate(all="ignore"):
        value = evaluate_array(expression, run.signals)
    return np.broadcast_to(np.asarray(value, dtype=float), run.times.shape)


def draw_figure(spec: Mapping[str, Any], runs: Sequence[PlottedRun]) -> Any:
    """The matplotlib figure of one [[figures]] spec over `runs` (overlaid, one colour per run)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    zoom = spec.get("zoom")
    spans = [float(r.times[-1] - r.times[0]) for r in runs if len(r.times) > 1]
    if zoom and not any(span > zoom for span in spans):
        zoom = None  # the run is not longer than the zoom window: the full panel shows it all
    with matplotlib.rc_context(STYLE):
        if zoom:
            fig, (full, tail) = plt.subplots(1, 2, figsize=(WIDTH_IN, HEIGHT_IN),
                                             gridspec_kw={"width_ratios": (2.2, 1.0)})
        else:
            fig, full = plt.subplots(figsize=(WIDTH_IN, HEIGHT_IN))
            tail = None
        curves = spec["curves"]
        several = len(runs) > 1
        end = max((float(r.times[-1]) for r in runs if len(r.times)), default=0.0)
        for k, run in enumerate(runs):
            for j, curve in enumerate(curves):
                values = curve_values(curve["expression"], run)
                label = curve.get("label", curve["expression"])
                color = f"C{k if several else j}"
                style = curve.get("style") or (LINESTYLES[j % len(LINESTYLES)] if several else "-")
                text = f"{label}, {run.label}" if several and len(curves) > 1 else (run.label if several else label)
                full.plot(*envelope(run.times, values), color=color, linestyle=style, label=text)
                if tail is not None:
                    window = run.times >= end - zoom
                    tail.plot(*envelope(run.times[window], values[window]), color=color, linestyle=style)
        full.set_title(spec["title"])
        full.set_xlabel("time $t$ [s]")
        full.set_ylabel(spec["ylabel"])
        full.grid(True, alpha=0.3)
        if tail is not None:
            tail.set_title(f"last {zoom:g} s")
            tail.set_xlabel("time $t$ [s]")
            tail.grid(True, alpha=0.3)
            tail.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
        entries = len(runs) * len(curves)
        if entries > 1:
            full.legend(loc="best", ncol=2 if entries > 2 else 1, framealpha=0.85)
        fig.tight_layout()
    return fig


def figure_name(spec: Mapping[str, Any], fmt: str | None) -> str:
    """The spec's file name, with its suffix replaced by `fmt` when one is given."""
    name = Path(spec["file"])
    return name.with_suffix(f".{fmt}").name if fmt else name.name


def write_figures(folder: Path, specs: Sequence[Mapping[str, Any]], runs: Sequence[PlottedRun],
                  fmt: str | None = None, dpi: float = RUN_DPI, prefix: str = "") -> list[Path]:
    """One file per spec in `folder` (format from the spec's suffix, or `fmt`)."""
    written = []
    for spec in specs:
        written.append(save_figure(draw_figure(spec, runs), Path(folder) / f"{prefix}{figure_name(spec, fmt)}", dpi))
    return written


def save_figure(fig: Any, target: Path, dpi: float | None = None) -> Path:
    """Write `fig` to `target` (format from the suffix) through a temporary file, and close it."""
    import matplotlib
    import matplotlib.pyplot as plt

    try:
        with matplotlib.rc_context(STYLE), atomic_writer(target) as handle:
            fig.savefig(handle, format=Path(target).suffix.lstrip(".") or "png", dpi=dpi,
                        metadata=_metadata(Path(target).suffix))
    finally:
        plt.close(fig)
    return Path(target)


def _metadata(suffix: str) -> dict[str, Any] | None:
    """No creation date or software version in the files: the same runs give the same bytes."""
    if suffix == ".png":
        return {"Software": None}
    if suffix == ".pdf":
        return {"CreationDate": None, "Producer": None, "Creator": None}
    if suffix == ".svg":
        return {"Date": None, "Creator": None}
    return None
