"""`fascdf sweep-plot TABLE`: the trade-off figures of a sweep table (runs.csv).

- one heatmap per index over the grid, when the sweep has exactly two grid axes (from the
  sweep.json beside the table, else two swept columns forming a full product); cells with
  several runs (Monte Carlo at each grid point) show the mean of the ok runs; cells with an
  error run are crossed;
- the Pareto front of rmse_beta against G_u (both minimised), with the paper's two cases
  (Table 1: alpha = 2, r = 12 and alpha = 1.5, r = 10) marked if they are in the table, else
  the nearest run is marked and labelled "nearest";
- pareto.csv: the runs on the front.

Files go to TABLE's folder/figures/ unless --out is given; each is written to a temporary
name and renamed.
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from fascdf.errors import UserError
from fascdf.files import atomic_write
from fascdf.sim.figures import save_figure

#: (label, {variable: value}) of the paper's two cases (Section 5, Table 1)
PAPER_CASES = (
    ("case 1", {"observer.alpha": 2.0, "controller.r": 12.0}),
    ("case 2", {"observer.alpha": 1.5, "controller.r": 10.0}),
)
PARETO_X, PARETO_Y = "G_u", "rmse_beta"


def _float(text: str) -> float:
    try:
        return float(text) if text != "" else math.nan
    except ValueError:
        return math.nan


class Table:
    """A runs.csv, split into its column groups."""

    def __init__(self, path: Path) -> None:
        from fascdf.tools.sweep.table import read_table

        if path.is_dir():
            path = path / "runs.csv"
        if not path.is_file():
            raise UserError(path, "", "no such table", "give a runs.csv written by `fascdf sweep` (or its folder)")
        self.path = path
        header, rows = read_table(path)
        needed = ("run_id", "seed", "status", "error", "wall_time_s", "worker")
        if not header or any(c not in header for c in needed) or header[0] != "run_id":
            raise UserError(path, "header", "not a table written by `fascdf sweep`",
                            f"it needs the columns {', '.join(needed)}")
        self.header = header
        self.rows = rows
        self.swept = header[1:header.index("seed")]
        self.indexes = header[header.index("error") + 1:header.index("wall_time_s")]
        self.sidecar: dict[str, Any] = {}
        sidecar = path.parent / "sweep.json"
        if sidecar.is_file():
            try:
                self.sidecar = json.loads(sidecar.read_text())
            except json.JSONDecodeError:
                self.sidecar = {}

    def column(self, name: str) -> list[str]:
        i = self.header.index(name)
        return [r[i] for r in self.rows]

    def ok(self) -> list[bool]:
        return [s == "ok" for s in self.column("status")]

    def grid_axes(self) -> list[str] | None:
        spec = self.sidecar.get("spec") or {}
        grid = list((spec.get("grid") or {}).keys())
        if len(grid) == 2 and all(g in self.swept for g in grid):
            return grid
        if self.sidecar or len(self.swept) != 2:
            return None
        a, b = (self.column(n) for n in self.swept)
        pairs = set(zip(a, b))
        if len(set(a)) >= 2 and len(set(b)) >= 2 and len(pairs) == len(set(a)) * len(set(b)):
            return list(self.swept)
        return None


def _axis_values(cells: list[str]) -> tuple[list[str], list[float] | None]:
    """Distinct values in order (numeric ones sorted), and their numbers if all are numeric."""
    distinct = list(dict.fromkeys(cells))
    numbers = [_float(c) for c in distinct]
    if all(math.isfinite(n) for n in numbers):
        order = sorted(range(len(distinct)), key=lambda i: numbers[i])
        return [distinct[i] for i in order], [numbers[i] for i in order]
    return distinct, None


def _edges(centres: list[float]) -> list[float]:
    if len(centres) == 1:
        return [centres[0] - 0.5, centres[0] + 0.5]
    mids = [(a + b) / 2 for a, b in zip(centres, centres[1:])]
    return [centres[0] - (mids[0] - centres[0])] + mids + [centres[-1] + (centres[-1] - mids[-1])]


def _save(fig: Any, target: Path) -> Path:
    return save_figure(fig, target)


def paper_case_rows(table: Table) -> list[tuple[str, int, bool]]:
    """(label, row index, exact) of the run at, or nearest to, each paper case, among the ok runs."""
    dims = [d for d in ("observer.alpha", "controller.r") if d in table.swept]
    if not dims:
        return []
    ok = table.ok()
    values = {d: [_float(c) for c in table.column(d)] for d in dims}
    spans = {}
    for d in dims:
        finite = [v for v in values[d] if math.isfinite(v)]
        spans[d] = (max(finite) - min(finite)) if finite and max(finite) > min(finite) else 1.0
    marks = []
    for label, case in PAPER_CASES:
        best, best_distance = None, math.inf
        for i in range(len(table.rows)):
            if not ok[i] or not all(math.isfinite(values[d][i]) for d in dims):
                continue
            distance = math.sqrt(sum(((values[d][i] - case[d]) / spans[d]) ** 2 for d in dims))
            if distance < best_distance:
                best, best_distance = i, distance
        if best is not None:
            marks.append((label, best, best_distance < 1e-12))
    return marks


def pareto_front(x: list[float], y: list[float]) -> list[int]:
    """Indices of the points not dominated in (x, y), both minimised, sorted by x."""
    order = sorted((i for i in range(len(x)) if math.isfinite(x[i]) and math.isfinite(y[i])),
                   key=lambda i: (x[i], y[i]))
    front, best_y = [], math.inf
    for i in order:
        if y[i] < best_y:
            front.append(i)
            best_y = y[i]
    return front


def _case_text(table: Table, label: str, row: int, exact: bool) -> str:
    dims = [d for d in ("observer.alpha", "controller.r") if d in table.swept]
    where = ", ".join(f"{d.split('.')[1]} {table.column(d)[row]}" for d in dims)
    return f"{label} ({where})" if exact else f"nearest to {label} ({where})"


def plot_heatmaps(table: Table, folder: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    axes = table.grid_axes()
    if not axes:
        return []
    xname, yname = axes
    xcells, ycells = table.column(xname), table.column(yname)
    xs, xnum = _axis_values(xcells)
    ys, ynum = _axis_values(ycells)
    xi = {v: i for i, v in enumerate(xs)}
    yi = {v: i for i, v in enumerate(ys)}
    ok = table.ok()
    failed = np.zeros((len(ys), len(xs)), dtype=bool)
    for row, good in enumerate(ok):
        if not good:
            failed[yi[ycells[row]], xi[xcells[row]]] = True
    marks = paper_case_rows(table)
    written = []
    for index in table.indexes:
        total = np.zeros((len(ys), len(xs)))
        count = np.zeros((len(ys), len(xs)))
        for row, cell in enumerate(table.column(index)):
            value = _float(cell)
            if ok[row] and math.isfinite(value):
                total[yi[ycells[row]], xi[xcells[row]]] += value
                count[yi[ycells[row]], xi[xcells[row]]] += 1
        with np.errstate(invalid="ignore", divide="ignore"):
            grid = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=110)
        xe = _edges(xnum) if xnum else [i - 0.5 for i in range(len(xs) + 1)]
        ye = _edges(ynum) if ynum else [i - 0.5 for i in range(len(ys) + 1)]
        mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(grid), shading="flat", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=index + (" (mean of ok runs)" if count.max() > 1 else ""))
        xc = xnum if xnum else list(range(len(xs)))
        yc = ynum if ynum else list(range(len(ys)))
        if not xnum:
            ax.set_xticks(xc, xs)
        if not ynum:
            ax.set_yticks(yc, ys)
        for j in range(len(ys)):
            for i in range(len(xs)):
                if failed[j, i]:
                    ax.plot(xc[i], yc[j], marker="x", color="red", markersize=8, linestyle="none")
                elif len(xs) * len(ys) <= 64 and math.isfinite(grid[j, i]):
                    ax.text(xc[i], yc[j], f"{grid[j, i]:.3g}", ha="center", va="center", fontsize=7, color="white")
        for label, row, exact in marks:
            ax.plot(xc[xi[xcells[row]]], yc[yi[ycells[row]]], marker="o", markersize=14, markerfacecolor="none",
                    markeredgecolor="orange" if label == "case 1" else "magenta", markeredgewidth=2,
                    linestyle="none", label=_case_text(table, label, row, exact))
        if marks:
            ax.legend(loc="best", fontsize=7)
        ax.set_xlabel(xname)
        ax.set_ylabel(yname)
        ax.set_title(f"{index} over the {len(xs)} x {len(ys)} grid" + ("; x = failed run" if failed.any() else ""))
        fig.tight_layout()
        written.append(_save(fig, folder / f"heatmap_{_file_safe(index)}.png"))
    return written


def _file_safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def plot_pareto(table: Table, folder: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if PARETO_X not in table.indexes or PARETO_Y not in table.indexes:
        return []
    ok = table.ok()
    x = [_float(c) if good else math.nan for c, good in zip(table.column(PARETO_X), ok)]
    y = [_float(c) if good else math.nan for c, good in zip(table.column(PARETO_Y), ok)]
    front = pareto_front(x, y)
    if not front:
        return []
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=110)
    points = [i for i in range(len(x)) if math.isfinite(x[i]) and math.isfinite(y[i])]
    ax.scatter([x[i] for i in points], [y[i] for i in points], s=14, color="0.6", label=f"ok runs ({len(points)})")
    ax.step([x[i] for i in front], [y[i] for i in front], where="post", color="tab:red", linewidth=1.2)
    ax.scatter([x[i] for i in front], [y[i] for i in front], s=24, color="tab:red",
               label=f"Pareto front ({len(front)})", zorder=3)
    for label, row, exact in paper_case_rows(table):
        ax.scatter([x[row]], [y[row]], s=140, facecolors="none", linewidths=2, zorder=4,
                   edgecolors="orange" if label == "case 1" else "magenta",
                   label=_case_text(table, label, row, exact))
    ax.set_xlabel("G_u = dt * sum(u^2) (control effort)")
    ax.set_ylabel("rmse_beta [rad] (tracking error)")
    ax.set_title("Trade-off: tracking error against control effort")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    written = [_save(fig, folder / "pareto_rmse_beta_G_u.png")]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["run_id", *table.swept, PARETO_X, PARETO_Y])
    run_ids = table.column("run_id")
    swept = [table.column(n) for n in table.swept]
    for i in front:
        writer.writerow([run_ids[i], *[s[i] for s in swept], repr(x[i]), repr(y[i])])

    target = folder / "pareto.csv"
    atomic_write(target, buffer.getvalue())
    return written + [target]


def plot_sweep(table_path: Path, out: Path | None = None, quiet: bool = True) -> list[Path]:
    """Every figure the table supports; returns the files written."""
    table = Table(Path(table_path))
    folder = Path(out) if out else table.path.parent / "figures"
    if not any(table.ok()):
        raise UserError(table.path, "", "no ok run in the table", "nothing to plot")
    written = plot_heatmaps(table, folder) + plot_pareto(table, folder)
    if not written:
        raise UserError(table.path, "", "nothing to plot: no 2-D grid and no rmse_beta/G_u columns",
                        "sweep two grid variables, or a scenario with the rmse_beta and G_u indexes")
    return written
