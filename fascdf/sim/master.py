"""The co-simulation master: instantiate, initialise in dependency order, step, record.

Knows nothing about the blocks: it follows the schedule derived from the FMUs' model
structure (fascdf.schedule). Time is the integer count k of communication steps;
t_k = start + k h is computed, never accumulated. After every step each output read is
checked against its divergence bound (fascdf.sim.bounds: one array, computed before the
run); leaving it, or becoming non-finite, stops the run with status `diverged`.
"""
from __future__ import annotations

import math
import shutil
import signal
import tempfile
import threading
import time as clock
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fascdf.errors import SimulationError
from fascdf.fmi.loader import open_instance
from fascdf.fmi.status import FmiCallError, InstanceBase
from fascdf.sim.bounds import bound_origin, slot_bounds
from fascdf.sim.system import System

ProgressCallback = Callable[[int, int], None]


#: How a run ended: reached its stop time; left a divergence bound (or became non-finite);
#: an FMU call failed; stopped by Ctrl-C or SIGTERM.
RUN_STATUSES = ("completed", "diverged", "failed", "interrupted")


class DivergenceError(SimulationError):
    """An output left its divergence bound, or became non-finite."""


@dataclass
class RunResult:
    times: np.ndarray            # recorded communication points
    signals: dict[str, np.ndarray]
    steps_done: int
    completed: bool
    error: str | None
    wall_time: float
    warnings: list[str] = field(default_factory=list)
    realtime: dict[str, float] | None = None   # pacing statistics of a --realtime run
    status: str | None = None    # one of RUN_STATUSES (None: "completed" or "failed" from `completed`)
    signal_number: int | None = None   # the signal that interrupted the run (SIGINT, SIGTERM)

    def __post_init__(self) -> None:
        if self.status is None:
            self.status = "completed" if self.completed else "failed"


@dataclass
class _Plan:
    """Per-component buffers for the hot loop."""

    instance: InstanceBase
    in_vrs: object
    in_values: object
    n_in: int
    held: list[tuple[int, int, float]]     # (input position, output slot, scale)
    direct: list[tuple[int, int, float]]
    out_vrs: object
    out_values: object
    n_out: int
    output_names: list[str]
    first_slot: int
    end_slot: int
    bounds: list[float]                    # divergence bound of each output, in slot order
    limit: float                           # the smallest of them: one comparison per step when all is well


def run_system(system: System, progress: ProgressCallback | None = None,
               progress_every: int = 2000, realtime: float | None = None) -> RunResult:
    """Run the system to its stop time (or to the first failure, or Ctrl-C).

    realtime: pace communication points against the wall clock, `realtime` simulated
    seconds per wall second (1.0 = real time); None runs as fast as possible.
    """
    interfaces = system.interfaces
    # one slot per connected or recorded output, contiguous per component
    needed = {link.connection.source for link in system.schedule.links}
    needed |= {tuple(n.split(".", 1)) for n in system.recorded}
    slot_of: dict[tuple[str, str], int] = {}
    for component, interface in interfaces.items():
        for variable in interface.outputs():
            if (component, variable) in needed:
                slot_of[(component, variable)] = len(slot_of)
    current = [0.0] * len(slot_of)
    bounds = slot_bounds(system, list(slot_of))
    record_slots = [slot_of[tuple(n.split(".", 1))] for n in system.recorded]
    interval = system.scenario.record_interval
    n_rows = system.steps // interval + 1
    samples = np.full((n_rows, len(record_slots)), np.nan)
    times = np.full(n_rows, np.nan)
    unpack_root = Path(tempfile.mkdtemp(prefix="fascdf_run_"))
    instances: dict[str, InstanceBase] = {}
    plans: list[_Plan] = []
    steps_done = 0
    rows = 0
    error: str | None = None
    status = "failed"
    completed = False
    t_wall = clock.perf_counter()
    h, start = system.step, system.start_time
    k = 0
    stop_request = _StopRequest()
    try:
        for name in interfaces:
            try:
                instances[name] = open_instance(interfaces[name], name, unpack_root)
            except FmiCallError as failure:
                raise SimulationError(name, "", start, f"instantiation failed ({_messages(failure)})") from None
        _initialise(system, instances, slot_of, current)
        _check_bounds(system, list(slot_of), current, bounds, 0, len(current), start)
        plans = _plans(system, instances, slot_of, bounds)
        times[0] = start
        samples[0] = [current[s] for s in record_slots]
        rows = 1
        pacer = Pacer(h / realtime) if realtime else None
        for k in range(system.steps):
            if stop_request.requested:
                raise KeyboardInterrupt
            if pacer is not None:
                pacer.wait_for(k)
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
                    raise SimulationError(instance.name, "", t,
                                          f"{failure.function} failed ({_messages(failure)})") from None
                out = plan.out_values[:]
                if out and (not math.isfinite(sum(out)) or max(out) > plan.limit or min(out) < -plan.limit):
                    _check_bounds(system, plan.output_names, out, plan.bounds, 0, len(out), t + h, instance.name)
                current[plan.first_slot:plan.end_slot] = out
            steps_done = k + 1
            if steps_done % interval == 0:
                times[rows] = start + steps_done * h
                samples[rows] = [current[s] for s in record_slots]
                rows += 1
            if progress is not None and steps_done % progress_every == 0:
                progress(steps_done, system.steps)
        completed = True
        status = "completed"
    except DivergenceError as failure:
        error = f"diverged: {failure}"
        status = "diverged"
    except SimulationError as failure:
        error = str(failure)
    except KeyboardInterrupt:
        how = "SIGTERM" if stop_request.signal_number == signal.SIGTERM else "Ctrl-C"
        error = f"interrupted ({how}) at t = {start + steps_done * h:.6g} s"
        status = "interrupted"
    finally:
        stop_request.restore()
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
    result = RunResult(times[:rows], signals, steps_done, completed, error, wall, list(system.warnings),
                       status=status, signal_number=stop_request.signal_number)
    for name, instance in instances.items():  # what the FMUs warned about (e.g. a degraded rig link)
        result.warnings += [f"{name}: {m[len('[Warning] '):]}" for m in instance.messages if m.startswith("[Warning] ")]
    if realtime:
        result.realtime = pacer.statistics(realtime, steps_done) if pacer is not None else None
    return result


class Pacer:
    """Holds communication point k until wall time start + k * period.

    Sleeps while more than a millisecond is left (the OS wakes us late by up to ~0.1 ms),
    then spins. A step that starts after its slot is late; one whose lateness exceeds a
    whole period is an overrun. The schedule never slips: a late run catches up.
    """

    SPIN = 1e-3

    def __init__(self, period: float) -> None:
        self.period = period
        self.origin = clock.perf_counter()
        self.late_steps = 0
        self.overruns = 0
        self.max_lateness = 0.0
        self.total_lateness = 0.0

    def wait_for(self, k: int) -> None:
        target = self.origin + k * self.period
        now = clock.perf_counter()
        if now < target:
            remaining = target - now
            if remaining > self.SPIN:
                clock.sleep(remaining - self.SPIN)
            while clock.perf_counter() < target:
                pass
            return
        lateness = now - target
        if k:
            self.late_steps += 1
            self.total_lateness += lateness
            self.max_lateness = max(self.max_lateness, lateness)
            if lateness > self.period:
                self.overruns += 1

    def statistics(self, factor: float, steps: int) -> dict[str, float]:
        elapsed = clock.perf_counter() - self.origin
        return {
            "factor": factor,
            "target_rate_hz": 1.0 / self.period,
            "achieved_rate_hz": steps / elapsed if elapsed > 0 else 0.0,
            "late_steps": self.late_steps,
            "overruns": self.overruns,
            "max_lateness_s": self.max_lateness,
            "mean_lateness_s": self.total_lateness / self.late_steps if self.late_steps else 0.0,
        }


#: the signals that stop a run cleanly: Ctrl-C, and SIGTERM (what `kill` and service managers send)
STOP_SIGNALS = tuple(s for s in (signal.SIGINT, getattr(signal, "SIGTERM", None)) if s is not None)


class _StopRequest:
    """Ctrl-C or SIGTERM during a run sets a flag that the loop checks between steps.

    A KeyboardInterrupt raised inside an FMU's Python code would make pythonfmu report
    fmi2Fatal; the flag lets every FMU finish its step and the run stop cleanly. A second
    signal interrupts at once.
    """

    def __init__(self) -> None:
        self.requested = False
        self.signal_number: int | None = None
        self._previous: dict[int, object] = {}
        if threading.current_thread() is threading.main_thread():
            for number in STOP_SIGNALS:
                self._previous[number] = signal.signal(number, self._handle)

    def _handle(self, signum: int, frame: object) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        self.signal_number = signum

    def restore(self) -> None:
        for number, previous in self._previous.items():
            signal.signal(number, previous)
        self._previous = {}


def _messages(failure: FmiCallError) -> str:
    """The FMU's own explanation: its Error messages first (pythonfmu adds a generic Fatal one)."""
    errors = [m for m in failure.messages if m.startswith("[Error]")] or \
        [m for m in failure.messages if not m.startswith("[OK]")]
    text = "; ".join(errors[-2:]) if errors else str(failure)
    return " ".join(text.split())[:400]


def _initialise(system: System, instances: dict[str, InstanceBase], slot_of: dict[tuple[str, str], int],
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
        raise SimulationError(failure.instance, "", start,
                              f"{failure.function} failed ({_messages(failure)})") from None


def _check_bounds(system: System, names: list, values: list[float], bounds: list[float], first: int, end: int,
                  t: float, component: str | None = None) -> None:
    """Raise DivergenceError for the first value outside its bound (names: output names of
    `component`, or (component, output) slots)."""
    for name, value, bound in zip(names[first:end], values[first:end], bounds[first:end]):
        if -bound <= value <= bound:
            continue
        owner, variable = (component, name) if component is not None else name
        if not math.isfinite(value):
            problem = f"became {value}"
        else:
            problem = (f"reached {value:.6g}, outside its divergence bound +-{bound:.6g} "
                       f"({bound_origin(system, owner, variable)})")
        raise DivergenceError(owner, variable, t, f"{problem}; likely cause: the loop is numerically unstable "
                              f"at this step (h = {system.step:g} s too coarse for the gains) or for these "
                              "parameters; try a smaller --step or milder gains, or raise the bound in the "
                              "scenario's [divergence] if such values are genuine")


def _plans(system: System, instances: dict[str, InstanceBase], slot_of: dict[tuple[str, str], int],
           bounds: list[float]) -> list[_Plan]:
    plans = []
    for name in system.schedule.step_order:
        instance = instances[name]
        links = [l for l in system.schedule.links if l.connection.target[0] == name]
        input_names = [l.connection.target[1] for l in links]
        in_vrs, in_values, n_in = instance.real_buffers(input_names)
        held = [(i, slot_of[l.connection.source], l.connection.scale) for i, l in enumerate(links) if not l.direct]
        direct = [(i, slot_of[l.connection.source], l.connection.scale) for i, l in enumerate(links) if l.direct]
        output_names = [v for (c, v) in slot_of if c == name]  # contiguous slots, in order
        out_vrs, out_values, n_out = instance.real_buffers(output_names)
        first = slot_of[(name, output_names[0])] if output_names else 0
        own = bounds[first:first + len(output_names)]
        plans.append(_Plan(instance, in_vrs, in_values, n_in, held, direct, out_vrs, out_values, n_out,
                           output_names, first, first + len(output_names), own, min(own, default=math.inf)))
    return plans
