"""The co-simulation master: instantiate, initialise in dependency order, step, record.

Knows nothing about the blocks: it follows the schedule derived from the FMUs' model
structure (fascdf.schedule). Time is the integer count k of communication steps;
t_k = start + k h is computed, never accumulated. After every step each output read is
checked against its divergence bound (fascdf.sim.bounds: one array, computed before the
run); leaving it, or becoming non-finite, stops the run with status `diverged`.

The steps run in one of two loops over the same plans (fascdf.sim.plan): the compiled one
(c/master_loop via fascdf.sim.native_loop: many steps per call into C, the default when it
can run the system) or the Python one below, its reference. Both give the same bits, stop
at the same step with the same message, and report the same pacing statistics.
"""
from __future__ import annotations

import ctypes
import functools
import math
import shutil
import signal
import tempfile
import threading
import time as clock
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fascdf.errors import SimulationError, UserError
from fascdf.fmi.loader import open_instance
from fascdf.fmi.status import FmiCallError, InstanceBase
from fascdf.sim.bounds import bound_origin, slot_bounds
from fascdf.sim.plan import ComponentPlan, Recording, build_plans, slot_layout
from fascdf.sim.realtime import Pacer, pacing_statistics
from fascdf.sim.system import System

ProgressCallback = Callable[[int, int], None]
LOOPS = ("auto", "native", "python")
#: How a run ended: reached its stop time; left a divergence bound (or became non-finite);
#: an FMU call failed; stopped by Ctrl-C or SIGTERM.
RUN_STATUSES = ("completed", "diverged", "failed", "interrupted")


class DivergenceError(SimulationError):
    """An output left its divergence bound, or became non-finite."""


class ParameterRuleError(SimulationError):
    """An FMU refused its parameters at initialisation, with the rule it logged
    ("NAME: invalid parameters: RULE"): bad input, not a failed run."""

    def __init__(self, component: str, time: float, function: str, message: str) -> None:
        super().__init__(component, "", time, f"{function} failed ({message})")
        self.rule = message.split(PARAMETER_RULE, 1)[1]


#: how every block logs a parameter rule it enforces at initialisation (Python and C twins)
PARAMETER_RULE = "invalid parameters: "


@dataclass
class RunResult:
    times: np.ndarray            # recorded communication points
    signals: dict[str, np.ndarray]
    steps_done: int
    completed: bool
    error: str | None
    wall_time: float
    warnings: list[str] = field(default_factory=list)
    realtime: dict[str, Any] | None = None   # pacing statistics of a --realtime run
    loop: str = "python"                     # the step loop that ran: "native" or "python"
    loop_note: str | None = None             # why the native loop did not run, when it was wanted
    status: str | None = None    # one of RUN_STATUSES (None: "completed" or "failed" from `completed`)
    signal_number: int | None = None   # the signal that interrupted the run (SIGINT, SIGTERM)
    #: (component, rule) when an FMU refused its parameters at initialisation (nothing was stepped)
    parameter_rule: tuple[str, str] | None = None
    #: "cosimulation" or "continuous" (fascdf.sim.continuous)
    mode: str = "cosimulation"
    #: the solvers' settings and statistics: per Model Exchange component, or "system" in the continuous mode
    solvers: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.status is None:
            self.status = "completed" if self.completed else "failed"


@dataclass
class _Progress:
    """Steps done and rows recorded so far, kept up to date by the loops (read after a failure)."""

    steps_done: int = 0
    rows: int = 0
    realtime: dict[str, Any] | None = None   # pacing statistics, also after a failure


def choose_loop(system: System, requested: str = "auto") -> tuple[str, str | None]:
    """The step loop for this system: ("native" | "python", why not native or None).

    "auto" takes the compiled loop when it can run the system and says why when it cannot;
    "native" insists (UserError when it cannot); "python" is the Python loop."""
    if requested not in LOOPS:
        raise UserError("--loop", requested, "unknown loop", "use native or python")
    if requested == "python":
        return "python", None
    if system.mode == "continuous":   # the compiled continuous loop (fascdf.sim.native_continuous)
        from fascdf.sim.native_continuous import native_problem as continuous_problem
        from fascdf.sim.native_continuous import solver_problem

        if requested == "auto" and solver_problem(system):
            return "python", None     # CVODE, state events: the Python loop is the continuous mode's own
        problem = continuous_problem(system)
    else:
        from fascdf.sim.native_loop import native_problem

        problem = native_problem(system)
    if problem is None:
        return "native", None
    if requested == "native":
        raise UserError("--loop", "native", f"the compiled loop cannot run this system: {problem}",
                        "use --loop python")
    return "python", f"compiled loop not used ({problem}); running the Python loop"


def run_system(system: System, progress: ProgressCallback | None = None,
               progress_every: int = 2000, realtime: float | None = None, loop: str = "auto",
               on_initialised: Callable[[], None] | None = None,
               on_recording: Callable[[np.ndarray, np.ndarray], None] | None = None) -> RunResult:
    """Run the system to its stop time (or to the first failure, a divergence, Ctrl-C or SIGTERM).

    realtime: pace communication points against the wall clock, `realtime` simulated
    seconds per wall second (1.0 = real time); None runs as fast as possible.
    loop: "auto" (the compiled loop when it can run the system), "native" or "python";
    both give the same bits, the same errors at the same step, the same statistics.
    The divergence bounds come from the scenario (fascdf.sim.bounds).
    on_initialised: called once every FMU has accepted its parameters and initialised,
    before the first step (`fascdf run` makes its results folder there, so a parameter an
    FMU refuses leaves none).
    on_recording: given the record (times, samples[row, signal]) once, before the first step;
    the loops fill it in order, times first (`fascdf run --monitor` reads it while they step).
    """
    slot_of = slot_layout(system)
    per_slot_bounds = slot_bounds(system, list(slot_of))
    chosen, loop_note = choose_loop(system, loop)
    current = [0.0] * len(slot_of)
    record_slots = [slot_of[tuple(n.split(".", 1))] for n in system.recorded]
    interval = system.scenario.record_interval
    n_rows = system.steps // interval + 1
    samples = np.full((n_rows, len(record_slots)), np.nan)
    times = np.full(n_rows, np.nan)
    unpack_root = Path(tempfile.mkdtemp(prefix="fascdf_run_"))
    instances: dict[str, InstanceBase] = {}
    state = _Progress()
    error: str | None = None
    status = "failed"
    completed = False
    parameter_rule: tuple[str, str] | None = None
    t_wall = clock.perf_counter()
    h, start = system.step, system.start_time
    stop_request = _StopRequest()
    solvers: dict[str, Any] = {}
    try:
        for name in system.interfaces:
            try:
                instances[name] = open_instance(system.interfaces[name], name, unpack_root, system.solvers.get(name))
            except FmiCallError as failure:
                raise SimulationError(name, "", start, f"instantiation failed ({_messages(failure)})") from None
        _initialise(system, instances, slot_of, current)
        for (component, variable), value, bound in zip(slot_of, current, per_slot_bounds):
            if not -bound <= value <= bound:
                raise _divergence(system, component, variable, value, bound, start)
        if on_initialised is not None:
            on_initialised()
        plans = build_plans(system, instances, slot_of, per_slot_bounds)
        if chosen == "native" and system.mode != "continuous":
            from fascdf.sim.native_loop import load_library
            from fascdf.sim.native_model_exchange import attach, native_problem

            # the Model Exchange components the C loop integrates: all of them, or the Python loop
            model_exchange = {n: i for n, i in instances.items() if hasattr(i, "attach_native")}
            without = [p for p in (native_problem(i, load_library()) for i in model_exchange.values()) if p]
            if not without:
                plan_of = {plan.instance.name: plan for plan in plans}
                for name, instance in model_exchange.items():
                    attach(instance, load_library(), plan_of[name])
            without += [f"{n}: no native entry points" for n, i in instances.items()
                        if n not in model_exchange and getattr(i, "native_entry", lambda: None)() is None]
            if without:  # an instance type that offers no C entry points
                chosen, loop_note = "python", (f"compiled loop not used ({'; '.join(without)}); "
                                               "running the Python loop")
        times[0] = start
        samples[0] = [current[s] for s in record_slots]
        state.rows = 1
        if on_recording is not None:
            on_recording(times, samples)
        run_loop = _run_native if chosen == "native" else _run_python
        if system.mode == "continuous":
            from fascdf.sim.continuous import run_continuous
            from fascdf.sim.native_continuous import run_native_continuous

            run_loop = functools.partial(run_native_continuous if chosen == "native" else run_continuous,
                                         check_outputs=_check_outputs, messages=_messages)
        outcome = run_loop(system, plans, current, per_slot_bounds, Recording(times, samples, record_slots, interval),
                           state, stop_request, progress, progress_every, realtime)
        if outcome is not None:
            solvers["system"] = outcome
        completed = True
        status = "completed"
    except DivergenceError as failure:
        error = f"diverged: {failure}"
        status = "diverged"
    except ParameterRuleError as failure:
        error = str(failure)
        parameter_rule = (failure.component, failure.rule)
    except SimulationError as failure:
        error = str(failure)
    except KeyboardInterrupt:
        how = "SIGTERM" if stop_request.signal_number == getattr(signal, "SIGTERM", None) else "Ctrl-C"
        error = f"interrupted ({how}) at t = {start + state.steps_done * h:.6g} s"
        status = "interrupted"
    finally:
        stop_request.restore()
        if system.mode != "continuous":
            solvers.update({name: i.solver_statistics() for name, i in instances.items()
                            if hasattr(i, "solver_statistics")})
        for instance in instances.values():
            instance.free()   # never raises for the FMU's sake: a refused terminate is logged as a message
        shutil.rmtree(unpack_root, ignore_errors=True)
    if progress is not None:
        progress(state.steps_done, system.steps)
    wall = clock.perf_counter() - t_wall
    rows = state.rows
    signals = {name: samples[:rows, i] for i, name in enumerate(system.recorded)}
    result = RunResult(times[:rows], signals, state.steps_done, completed, error, wall, list(system.warnings),
                       loop=chosen, loop_note=loop_note, status=status, signal_number=stop_request.signal_number,
                       parameter_rule=parameter_rule, mode=system.mode, solvers=solvers)
    if loop_note:
        result.warnings.append(loop_note)
    for name, instance in instances.items():  # what the FMUs warned about (e.g. a degraded rig link)
        result.warnings += [f"{name}: {m[len('[Warning] '):]}" for m in instance.messages if m.startswith("[Warning] ")]
    if realtime:
        result.realtime = state.realtime
    return result


def _run_python(system: System, plans: list[ComponentPlan], current: list[float], bounds: list[float],
                recording: Recording, state: _Progress, stop_request: _StopRequest,
                progress: ProgressCallback | None, progress_every: int,
                realtime: float | None) -> None:
    """The step loop in Python: the reference the compiled loop is tested against."""
    h, start, interval = system.step, system.start_time, recording.interval
    times, samples, record_slots = recording.times, recording.samples, recording.record_slots
    pacer = Pacer(h / realtime, system.steps) if realtime else None
    try:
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
                    _check_outputs(system, plan, out, t + h)  # (a sum of finite values can overflow: no raise)
                current[plan.first_slot:plan.end_slot] = out
            steps_done = state.steps_done = k + 1
            if steps_done % interval == 0:
                rows = state.rows
                times[rows] = start + steps_done * h
                samples[rows] = [current[s] for s in record_slots]
                state.rows = rows + 1
            if progress is not None and steps_done % progress_every == 0:
                progress(steps_done, system.steps)
    finally:
        if pacer is not None and realtime:
            state.realtime = pacer.statistics(realtime, state.steps_done)


def _run_native(system: System, plans: list[ComponentPlan], current: list[float], bounds: list[float],
                recording: Recording, state: _Progress, stop_request: _StopRequest,
                progress: ProgressCallback | None, progress_every: int,
                realtime: float | None) -> None:
    """The step loop in C (fascdf.sim.native_loop), in chunks of progress_every steps: between
    chunks Python reports progress and notices Ctrl-C (the C loop also checks the stop flag
    before every step, which a Python FMU's own code may have set meanwhile)."""
    from fascdf.sim.native_loop import DONE, NativeLoop, chunks

    h, start, steps = system.step, system.start_time, system.steps
    period = h / realtime if realtime else 0.0
    native = NativeLoop(plans, current, bounds, recording, state.rows, start, h, stop_request.flag, period, steps)
    try:
        for k, end in chunks(steps, progress_every, stop_request):
            outcome = native.run(k, end)
            state.steps_done, state.rows = outcome.steps_done, native.rows
            if outcome.code != DONE:
                _raise_outcome(system, native, outcome, start, h)
            if progress is not None and state.steps_done % progress_every == 0:
                progress(state.steps_done, steps)
    finally:
        native.finish()
        if realtime:
            state.realtime = pacing_statistics(realtime, period, state.steps_done, *native.pacing())


def _raise_outcome(system: System, native: Any, outcome: Any, start: float, h: float) -> None:
    """The compiled loop's failure as the Python loop raises it: same exception, same message."""
    from fascdf.sim.native_loop import BOUND, NON_FINITE, STATUS, STOPPED, TERMINATED

    if outcome.code == STOPPED:
        raise KeyboardInterrupt
    plan = native.plans[outcome.component]
    instance = plan.instance
    t = start + outcome.steps_done * h
    try:
        if outcome.code == STATUS:
            instance.check(native.transfer_name(outcome.component, outcome.call, outcome.part), outcome.status)
        elif outcome.code == TERMINATED:
            instance.report_stop(t, h)
    except FmiCallError as failure:
        raise SimulationError(instance.name, "", t, f"{failure.function} failed ({_messages(failure)})") from None
    if outcome.code in (NON_FINITE, BOUND):
        _check_outputs(system, plan, plan.out_values[:], t + h)   # the Python loop's own check and message
    raise RuntimeError(f"the compiled loop returned code {outcome.code} at step {outcome.steps_done} "
                       "(a bug in fascdf)")


def _check_outputs(system: System, plan: ComponentPlan, out: list[float], t: float) -> None:
    """Raise DivergenceError for the first output (in slot order) that is non-finite or beyond
    its bound; both loops report through here, so their messages are the same."""
    for name, value, bound in zip(plan.output_names, out, plan.bounds):
        if not -bound <= value <= bound:
            raise _divergence(system, plan.instance.name, name, value, bound, t)


def _divergence(system: System, component: str, variable: str, value: float, bound: float,
                t: float) -> DivergenceError:
    if not math.isfinite(value):
        problem = f"became {value}"
    else:
        problem = (f"reached {value:.6g}, outside its divergence bound +-{bound:.6g} "
                   f"({bound_origin(system, component, variable)})")
    return DivergenceError(component, variable, t, f"{problem}; likely cause: the loop is numerically unstable "
                           f"at this step (h = {system.step:g} s too coarse for the gains) or for these "
                           "parameters; try a smaller --step or milder gains, or raise the bound in the "
                           "scenario's [divergence] if such values are genuine")


#: the signals that stop a run cleanly: Ctrl-C, and SIGTERM (what `kill` and service managers send)
STOP_SIGNALS = tuple(s for s in (signal.SIGINT, getattr(signal, "SIGTERM", None)) if s is not None)


class _StopRequest:
    """Ctrl-C or SIGTERM during a run sets a flag that the loops check between steps (the
    compiled loop reads `flag`).

    A KeyboardInterrupt raised inside an FMU's Python code would make pythonfmu report
    fmi2Fatal; the flag lets every FMU finish its step and the run stop cleanly. A second
    signal interrupts at once.
    """

    def __init__(self) -> None:
        self.requested = False
        self.signal_number: int | None = None
        self.flag = ctypes.c_int32(0)   # the same request, for the compiled loop to read
        self._previous: dict[int, object] = {}
        if threading.current_thread() is threading.main_thread():
            for number in STOP_SIGNALS:
                self._previous[number] = signal.signal(number, self._handle)

    def _handle(self, signum: int, frame: object) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        self.signal_number = signum
        self.flag.value = 1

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
            try:
                instances[name].call("exitInitializationMode")
            except FmiCallError as failure:
                rules = [" ".join(m.removeprefix("[Error]").split()) for m in failure.messages if PARAMETER_RULE in m]
                if rules:   # the block's own words, once and whole (not pythonfmu's repeat of them)
                    raise ParameterRuleError(name, start, failure.function, rules[0]) from None
                raise
            read_outputs(name)
    except FmiCallError as failure:
        raise SimulationError(failure.instance, "", start,
                              f"{failure.function} failed ({_messages(failure)})") from None
