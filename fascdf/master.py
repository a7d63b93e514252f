"""The co-simulation master: instantiate, initialise in dependency order, step, record.

Knows nothing about the blocks: it follows the schedule derived from the FMUs' model
structure (fascdf.schedule). Time is the integer count k of communication steps;
t_k = start + k h is computed, never accumulated.
"""
from __future__ import annotations

import math
import shutil
import signal
import sys
import tempfile
import time as clock
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from fascdf.errors import SimulationError
from fascdf.fmi import FmiCallError, Instance
from fascdf.system import System

ProgressCallback = Callable[[int, int], None]


@dataclass
class RunResult:
    times: np.ndarray            # recorded communication points
    signals: dict[str, np.ndarray]
    steps_done: int
    completed: bool
    error: str | None
    wall_time: float
    warnings: list[str] = field(default_factory=list)


@dataclass
class _Plan:
    """Per-component buffers for the hot loop."""

    instance: Instance
    in_vrs: object
    in_values: object
    n_in: int
    held: list[tuple[int, int, float]]     # (input position, output slot, scale)
    direct: list[tuple[int, int, float]]
    out_vrs: object
    out_values: object
    n_out: int
    out_slots: list[int]


def run_system(system: System, progress: ProgressCallback | None = None,
               progress_every: int = 2000) -> RunResult:
    """Run the system to its stop time (or to the first failure, or Ctrl-C)."""
    interfaces = system.interfaces
    # one slot per connected or recorded output
    slot_of: dict[tuple[str, str], int] = {}
    for link in system.schedule.links:
        slot_of.setdefault(link.connection.source, len(slot_of))
    for name in system.recorded:
        component, variable = name.split(".", 1)
        slot_of.setdefault((component, variable), len(slot_of))
    current = [0.0] * len(slot_of)
    record_slots = [slot_of[tuple(n.split(".", 1))] for n in system.recorded]
    interval = system.scenario.record_interval
    n_rows = system.steps // interval + 1
    samples = np.full((n_rows, len(record_slots)), np.nan)
    times = np.full(n_rows, np.nan)
    unpack_root = Path(tempfile.mkdtemp(prefix="fascdf_run_"))
    instances: dict[str, Instance] = {}
    plans: list[_Plan] = []
    steps_done = 0
    rows = 0
    error: str | None = None
    completed = False
    t_wall = clock.perf_counter()
    h, start = system.step, system.start_time
    k = 0
    try:
        for name in interfaces:
            try:
                instances[name] = Instance(interfaces[name], name, unpack_root)
            except FmiCallError as failure:
                raise SimulationError(name, "", start, f"instantiation failed ({_messages(failure)})") from None
        _initialise(system, instances, slot_of, current)
        plans = _plans(system, instances, slot_of)
        times[0] = start
        samples[0] = [current[s] for s in record_slots]
        rows = 1
        for k in range(system.steps):
            t = start + k * h
            for plan in plans:
                values = plan.in_values
                for position, slot, scale in plan.held:
                    values[position] = current[slot] * scale
            for plan in plans:
                values = plan.in_values
                for position, slot, scale in plan.direct:
                    values[position] = current[slot] * scale
                instance = plan.instance
                try:
                    instance.set_reals(plan.in_vrs, values, plan.n_in)
                    instance.do_step(t, h)
                    instance.get_reals(plan.out_vrs, plan.out_values, plan.n_out)
                except FmiCallError as failure:
                    raise SimulationError(instance.name, "", t, f"{failure.function} failed ({_messages(failure)})") from None
                out = plan.out_values
                if not math.isfinite(sum(out)):
                    bad = [n for n, v in zip(_names(plan), out) if not math.isfinite(v)]
                    raise SimulationError(instance.name, bad[0], t + h, f"became {out[_names(plan).index(bad[0])]}")
                for j, slot in enumerate(plan.out_slots):
                    current[slot] = out[j]
            steps_done = k + 1
            if steps_done % interval == 0:
                times[rows] = start + steps_done * h
                samples[rows] = [current[s] for s in record_slots]
                rows += 1
            if progress is not None and steps_done % progress_every == 0:
                progress(steps_done, system.steps)
        completed = True
    except SimulationError as failure:
        error = str(failure)
    except KeyboardInterrupt:
        error = f"interrupted (Ctrl-C) at t = {start + steps_done * h:.6g} s"
    finally:
        for instance in instances.values():
            try:
                instance.free()
            except Exception:
                pass
        shutil.rmtree(unpack_root, ignore_errors=True)
    if progress is not None:
        progress(steps_done, system.steps)
    wall = clock.perf_counter() - t_wall
    signals = {name: samples[:rows, i] for i, name in enumerate(system.recorded)}
    return RunResult(times[:rows], signals, steps_done, completed, error, wall, list(system.warnings))


def _messages(failure: FmiCallError) -> str:
    """The FMU's own explanation: its Error messages first (pythonfmu adds a generic Fatal one)."""
    errors = [m for m in failure.messages if m.startswith("[Error]")] or \
        [m for m in failure.messages if not m.startswith("[OK]")]
    text = "; ".join(errors[-2:]) if errors else str(failure)
    return " ".join(text.split())[:400]


def _names(plan: _Plan) -> list[str]:
    return plan.instance.interface_output_names  # type: ignore[attr-defined]


def _initialise(system: System, instances: dict[str, Instance], slot_of: dict[tuple[str, str], int],
                current: list[float]) -> None:
    """Parameters, then initialisation mode in dependency order (get-after-set allowed there)."""
    start, stop = system.start_time, system.stop_time
    for name, instance in instances.items():
        try:
            instance.call("setupExperiment", None, start, stop)
            for variable, value in system.parameters[name].items():
                instance.set_value(variable, value)
            instance.call("enterInitializationMode")
        except FmiCallError as failure:
            raise SimulationError(name, "", start, f"{failure.function} failed ({_messages(failure)})") from None
    incoming: dict[str, list] = {name: [] for name in instances}
    for link in system.schedule.links:
        incoming[link.connection.target[0]].append(link.connection)
    outputs_of: dict[str, list[str]] = {name: [] for name in instances}
    for (component, variable) in slot_of:
        outputs_of[component].append(variable)

    def read_outputs(name: str) -> None:
        instance = instances[name]
        for variable in outputs_of[name]:
            current[slot_of[(name, variable)]] = float(instance.get_value(variable))

    def write_inputs(name: str) -> None:
        for c in incoming[name]:
            instances[name].set_value(c.target[1], current[slot_of[c.source]] * c.scale)

    try:
        for name in system.schedule.init_order:
            write_inputs(name)
            read_outputs(name)
        for name in system.schedule.init_order:  # every input holds its source's initial value
            write_inputs(name)
        for name in system.schedule.init_order:
            instances[name].call("exitInitializationMode")
            read_outputs(name)
    except FmiCallError as failure:
        raise SimulationError(failure.instance, "", start, f"{failure.function} failed ({_messages(failure)})") from None


def _plans(system: System, instances: dict[str, Instance], slot_of: dict[tuple[str, str], int]) -> list[_Plan]:
    plans = []
    for name in system.schedule.step_order:
        instance = instances[name]
        links = [l for l in system.schedule.links if l.connection.target[0] == name]
        input_names = [l.connection.target[1] for l in links]
        in_vrs, in_values, n_in = instance.real_buffers(input_names)
        held = [(i, slot_of[l.connection.source], l.connection.scale) for i, l in enumerate(links) if not l.direct]
        direct = [(i, slot_of[l.connection.source], l.connection.scale) for i, l in enumerate(links) if l.direct]
        output_names = [v for (c, v) in slot_of if c == name]
        out_vrs, out_values, n_out = instance.real_buffers(output_names)
        instance.interface_output_names = output_names  # type: ignore[attr-defined]
        plans.append(_Plan(instance, in_vrs, in_values, n_in, held, direct, out_vrs, out_values, n_out,
                           [slot_of[(name, v)] for v in output_names]))
    return plans
