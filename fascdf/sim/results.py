"""Writing a run's results: signals.csv, metrics.json, figures/. Every file is written to a
temporary name and renamed, so an interrupted run never leaves a complete-looking file."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from fascdf.files import atomic_write, atomic_writer
from fascdf.sim.figures import save_figure
from fascdf.sim.indexes import IndexExpressionError, evaluate, evaluate_array
from fascdf.sim.master import RunResult
from fascdf.sim.system import System


def write_signals_csv(path: Path, result: RunResult) -> None:
    names = list(result.signals)
    table = np.column_stack([result.times] + [result.signals[n] for n in names]) if len(result.times) else \
        np.empty((0, 1 + len(names)))
    with atomic_writer(path, "w") as handle:
        handle.write(",".join(["time", *names]) + "\n")
        np.savetxt(handle, table, delimiter=",", fmt="%.12g")


def compute_indexes(system: System, result: RunResult) -> dict[str, float | None]:
    """Indexes over the samples t_i, i = 1..N (the initial point is excluded, docs/paper-notes.md, C5)."""
    samples = {name: values[1:] for name, values in result.signals.items()}
    dt = system.step * system.scenario.record_interval
    out: dict[str, float | None] = {}
    for key, expression in system.scenario.indexes.items():
        if len(result.times) < 2:
            out[key] = None
            continue
        try:
            with np.errstate(all="ignore"):
                value = evaluate(expression, samples, dt)
        except IndexExpressionError:
            value = None
        out[key] = value if value is not None and np.isfinite(value) else None  # JSON has no inf/NaN
    return out


def metrics_document(system: System, result: RunResult, indexes: dict[str, float | None]) -> dict[str, Any]:
    simulated = result.steps_done * system.step
    return {
        **indexes,
        "run": {
            "scenario": system.scenario.name,
            "scenario_file": str(system.scenario.path),
            "overrides": system.overrides,
            "fmus": {name: {"path": str(i.path), "sha256": i.sha256} for name, i in system.interfaces.items()},
            "start_time": system.start_time,
            "stop_time": system.stop_time,
            "step": system.step,
            "record_interval": system.scenario.record_interval,
            "steps_total": system.steps,
            "steps_done": result.steps_done,
            "wall_time_s": result.wall_time,
            "real_time_factor": simulated / result.wall_time if result.wall_time > 0 else None,
            "completed": result.completed,
            "error": result.error,
            "warnings": result.warnings,
            "realtime": result.realtime,
            "loop": result.loop,
            "loop_note": result.loop_note,
        },
    }


def write_metrics(path: Path, document: dict[str, Any]) -> None:
    atomic_write(path, json.dumps(document, indent=2) + "\n")


def write_figures(folder: Path, system: System, result: RunResult) -> list[Path]:
    """One PNG per [[figures]] entry of the scenario (title, y label with units, curves)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for spec in system.scenario.figure_specs:
        fig, ax = plt.subplots(figsize=(7, 3.2), dpi=110)
        for curve in spec["curves"]:
            try:
                values = np.broadcast_to(evaluate_array(curve["expression"], result.signals), result.times.shape)
            except IndexExpressionError:
                continue
            ax.plot(result.times, values, label=curve.get("label", curve["expression"]),
                    linewidth=1.0, linestyle=curve.get("style", "-"))
        ax.set_title(spec["title"])
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(spec["ylabel"])
        ax.grid(True, alpha=0.3)
        if len(spec["curves"]) > 1:
            ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        written.append(save_figure(fig, folder / spec["file"]))
    return written
