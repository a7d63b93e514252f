"""The continuous mode in C (c/master_loop/continuous_loop.c), driven from Python through ctypes.

A continuous system whose solver is `rk4` and whose components have no event indicators
runs here: `mc_run` integrates all components' states together with fixed-step RK4 (sub-steps
of at most max_substep, never across a time event), calling the FMUs' own Model Exchange
functions, with the arithmetic and the FMI calls of fascdf.sim.continuous (the Python loop,
its reference: the same bits). It runs on the step loop's structures (fascdf.sim.native_loop:
value transfers, held and direct inputs, slots, bounds, recording) plus each component's Model
Exchange functions. Failures come back as the Python loop raises them: the same exception and
message.
"""
from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from typing import Any

from fascdf.errors import SimulationError
from fascdf.fmi.native import NativeEntry, function_address
from fascdf.fmi.status import FmiCallError
from fascdf.sim.continuous import JointEventLoop
from fascdf.sim.loop_library import LoopLibraryUnavailable
from fascdf.sim.plan import ComponentPlan, Recording
from fascdf.sim.system import System

MC_ABI_VERSION = 2
#: the Model Exchange calls of a component, in the order of continuous_loop.c's MC_* codes
#: (FMI 2 names; the instance's _names give its version's)
CALLS = ("fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2CompletedIntegratorStep",
         "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode", "fmi2GetContinuousStates")
CALL_BASE = 3        # ml_outcome.call of a Model Exchange call: CALL_BASE + its index in CALLS
EVENT_LOOP = 7       # ml_outcome.code: the joint event iteration did not settle (mc_component.asking)
#: mc_component's function fields, in CALLS order of what they hold
_FIELDS = ("set_time", "set_states", "get_derivatives", "completed", "enter_event_mode", "update_discrete_states",
           "enter_continuous_time_mode", "get_states")

_p = ctypes.c_void_p


class _McComponent(ctypes.Structure):
    _fields_ = [("fmi_version", ctypes.c_int32), ("nx", ctypes.c_int32), ("offset", ctypes.c_int32),
                ("asking", ctypes.c_int32), ("instance", _p),
                ("set_time", _p), ("set_states", _p), ("get_derivatives", _p), ("completed", _p),
                ("get_states", _p), ("enter_event_mode", _p), ("update_discrete_states", _p),
                ("enter_continuous_time_mode", _p), ("next_event", ctypes.c_double)]


class _McSystem(ctypes.Structure):
    _fields_ = [("abi_version", ctypes.c_int32), ("nx", ctypes.c_int32), ("system", _p), ("components", _p),
                ("x", _p), ("work", _p), ("max_substep", ctypes.c_double), ("t", ctypes.c_double),
                ("started", ctypes.c_int32), ("failed_component", ctypes.c_int32),
                ("failure_time", ctypes.c_double), ("steps", ctypes.c_int64), ("rhs_evaluations", ctypes.c_int64),
                ("step_events", ctypes.c_int64), ("time_events", ctypes.c_int64)]


_CHECKED: list[Any] = []


def _library() -> Any:
    """The loop library (fascdf.sim.native_loop) with mc_run's types, its layout checked."""
    from fascdf.sim.native_loop import Outcome, load_library

    library = load_library()
    if library not in _CHECKED:
        library.mc_run.argtypes = [ctypes.POINTER(_McSystem), ctypes.c_int64, ctypes.c_int64, ctypes.POINTER(Outcome)]
        library.mc_run.restype = ctypes.c_int32
        library.mc_layout.argtypes = [ctypes.POINTER(ctypes.c_int64)]
        library.mc_layout.restype = ctypes.c_int32
        sizes = (ctypes.c_int64 * 2)()
        version = library.mc_layout(sizes)
        ours = [ctypes.sizeof(_McSystem), ctypes.sizeof(_McComponent)]
        if version != MC_ABI_VERSION or list(sizes) != ours:
            raise LoopLibraryUnavailable(f"the continuous loop's layout (ABI {version}, sizes {list(sizes)}) does not "
                                         f"match fascdf.sim.native_continuous (ABI {MC_ABI_VERSION}, sizes {ours})")
        _CHECKED.append(library)
    return library


def _functions(instance: Any) -> list[int | None]:
    raw = instance._fmu._functions
    return [function_address(raw.get(instance._names[name])) for name in CALLS]


def solver_problem(system: System) -> str | None:
    """Why the compiled continuous loop cannot integrate this system (None: it can)."""
    settings = system.continuous_solver
    if settings is None or settings.solver != "rk4":
        return (f"solver {settings.solver if settings else '?'}: the compiled continuous loop integrates "
                "rk4 only")
    for name, interface in system.interfaces.items():
        if int(interface.model_description.numberOfEventIndicators or 0):
            return f"{name}: event indicators (state events are handled in the Python loop)"
    return None


def native_problem(system: System) -> str | None:
    """Why the compiled continuous loop cannot run this system (None: it can). Builds the library."""
    from fascdf.sim.native_loop import native_problem as loop_problem

    problem = solver_problem(system) or loop_problem(system)   # the step loop's: trace, binaries, library
    if problem:
        return problem
    try:
        _library()
    except (LoopLibraryUnavailable, OSError) as error:
        return str(error)
    return None


class NativeContinuous:
    """One continuous run's structures for mc_run; every buffer it points into is kept alive here."""

    def __init__(self, system: System, plans: list[ComponentPlan], current: list[float], bounds: list[float],
                 recording: Recording, rows: int, stop_flag: ctypes.c_int32) -> None:
        from fascdf.sim.native_loop import NativeLoop

        self.library = _library()
        self.plans = plans
        entries = [NativeEntry(3 if p.instance.interface.fmi_version.startswith("3.") else 2,
                               p.instance._fmu.component, 0, "continuous") for p in plans]
        self.loop = NativeLoop(plans, current, bounds, recording, rows, system.start_time, system.step, stop_flag,
                               0.0, system.steps, entries)
        components = (_McComponent * max(len(plans), 1))()
        offset = 0
        for i, (plan, entry) in enumerate(zip(plans, entries)):
            instance = plan.instance
            addresses = _functions(instance)
            if None in addresses:
                raise LoopLibraryUnavailable(f"{instance.name}: its FMI calls are traced")
            functions = dict(zip(_FIELDS, addresses))
            upcoming = instance.next_event_time
            components[i] = _McComponent(fmi_version=entry.fmi_version, nx=instance.nx, offset=offset,
                                         instance=entry.instance, **functions,
                                         next_event=math.nan if upcoming is None else upcoming)
            offset += instance.nx
        self.nx = offset
        self.x = (ctypes.c_double * max(offset, 1))()
        for plan, component in zip(plans, components):
            self.x[component.offset:component.offset + component.nx] = plan.instance.integrator.x[:component.nx]
        self.work = (ctypes.c_double * (6 * max(offset, 1)))()
        self.components = components
        settings = system.continuous_solver
        assert settings is not None
        self.data = _McSystem(abi_version=MC_ABI_VERSION, nx=offset, system=ctypes.addressof(self.loop.system),
                              components=ctypes.addressof(components), x=ctypes.addressof(self.x),
                              work=ctypes.addressof(self.work), max_substep=settings.max_substep or math.inf,
                              t=system.start_time)

    def run(self, k_begin: int, k_end: int) -> Any:
        from fascdf.sim.native_loop import BAD_INPUT

        code = self.library.mc_run(ctypes.byref(self.data), k_begin, k_end, ctypes.byref(self.loop.outcome))
        if code == BAD_INPUT:
            raise RuntimeError(f"mc_run refused its input at step {self.loop.outcome.steps_done} (a bug in fascdf)")
        return self.loop.outcome

    def statistics(self) -> dict[str, int]:
        d = self.data
        return {"steps": d.steps, "rhs_evaluations": d.rhs_evaluations, "state_events": 0,
                "step_events": d.step_events, "time_events": d.time_events}

    def function_name(self, component: int, call: int, part: int) -> str:
        """The FMI function a failed call was (its version's name)."""
        if call >= CALL_BASE:
            return self.plans[component].instance._names[CALLS[call - CALL_BASE]]
        return self.loop.transfer_name(component, call, part)


def run_native_continuous(system: System, plans: list[ComponentPlan], current: list[float], bounds: list[float],
                          recording: Recording, state: Any, stop_request: Any, progress: Any, progress_every: int,
                          realtime: float | None, *, check_outputs: Callable[..., None],
                          messages: Callable[[FmiCallError], str]) -> dict[str, Any]:
    """run_continuous (fascdf.sim.continuous) in C: the same signature, statistics and failures."""
    from fascdf.sim.native_loop import BOUND, DONE, NON_FINITE, STATUS, STOPPED, TERMINATED, chunks

    native = NativeContinuous(system, plans, current, bounds, recording, state.rows, stop_request.flag)
    settings = system.continuous_solver
    assert settings is not None
    steps = system.steps
    try:
        for k, end in chunks(steps, progress_every, stop_request):
            outcome = native.run(k, end)
            state.steps_done, state.rows = outcome.steps_done, native.loop.rows
            if outcome.code == STOPPED:
                raise KeyboardInterrupt
            if outcome.code == EVENT_LOOP:
                asking = [p.instance.name for p, c in zip(plans, native.components) if c.asking]
                raise JointEventLoop(asking, native.data.failure_time).failure()
            if outcome.code != DONE:
                plan = plans[outcome.component]
                t = native.data.failure_time
                function = native.function_name(outcome.component, outcome.call, outcome.part)
                try:
                    if outcome.code == STATUS:
                        plan.instance.check(function, outcome.status)
                    elif outcome.code == TERMINATED:
                        plan.instance._terminated(t, function)
                except FmiCallError as failure:
                    raise SimulationError(failure.instance, "", t, f"{failure.function} failed "
                                          f"({messages(failure)})") from None
                if outcome.code in (NON_FINITE, BOUND):
                    check_outputs(system, plan, native.loop.current[plan.first_slot:plan.end_slot], t)
                raise RuntimeError(f"the compiled continuous loop returned code {outcome.code} at step "
                                   f"{outcome.steps_done} (a bug in fascdf)")
            if progress is not None and state.steps_done % progress_every == 0:
                progress(state.steps_done, steps)
    finally:
        native.loop.finish()
        statistics = {"solver": settings.solver, "rtol": settings.rtol, "atol": settings.atol,
                      "max_substep": settings.max_substep, "states": native.nx, "event_indicators": 0,
                      **native.statistics()}
    return statistics

