"""The master's compiled inner loop (c/master_loop/), driven from Python through ctypes.

The Python master stays the orchestrator: it derives the schedule, instantiates and
initialises the FMUs, owns the recording buffers and turns every failure into its
exception. This module hands the plans (fascdf.sim.plan) to `ml_run`, which runs many
communication steps per call, calling the FMUs' own C functions (fmi2SetReal/fmi2DoStep/
fmi2GetReal, fmi3SetFloat64/fmi3DoStep/fmi3GetFloat64, Float32 where declared) with the
adapters' own buffers, and recording straight into the master's numpy arrays.

ctypes.CDLL releases the GIL for the call: FMUs that embed Python must take it themselves
on every entry (pythonfmu 0.7.0 and pythonfmu3 do: PyGILState_Ensure; see
fascdf.fmi.native.python_binary_problem). The loop itself never touches Python objects.
"""
from __future__ import annotations

import ctypes
import os
from collections.abc import Iterator
from typing import Any

import numpy as np

from fascdf.fmi.native import NativeEntry, NativeTransfer, python_binary_problem
from fascdf.fmi.trace import ENVIRONMENT_VARIABLE as TRACE_VARIABLE
from fascdf.sim.loop_library import LoopLibraryUnavailable, library_path
from fascdf.sim.plan import ComponentPlan, Recording
from fascdf.sim.system import System

ABI_VERSION = 2
FLOAT_TYPES = {"Float64": 0, "Float32": 1}
# outcome codes and call kinds (master_loop.h)
DONE, STOPPED, STATUS, NON_FINITE, BOUND, TERMINATED, BAD_INPUT = range(7)
CALL_SET, CALL_DO_STEP, CALL_GET = range(3)

_p = ctypes.c_void_p


class _Transfer(ctypes.Structure):
    _fields_ = [("function", _p), ("vrs", _p), ("nvr", ctypes.c_size_t), ("raw", _p), ("n_raw", ctypes.c_size_t),
                ("fmi_type", ctypes.c_int32), ("n_positions", ctypes.c_int32), ("value_index", _p),
                ("raw_index", _p)]


class _Component(ctypes.Structure):
    _fields_ = [("fmi_version", ctypes.c_int32), ("n_in", ctypes.c_int32), ("instance", _p), ("do_step", _p),
                ("in_values", _p), ("n_held", ctypes.c_int32), ("n_direct", ctypes.c_int32),
                ("held_position", _p), ("held_slot", _p), ("held_scale", _p),
                ("direct_position", _p), ("direct_slot", _p), ("direct_scale", _p),
                ("sets", _p), ("n_sets", ctypes.c_int32), ("n_gets", ctypes.c_int32), ("gets", _p),
                ("out_values", _p), ("n_out", ctypes.c_int32), ("first_slot", ctypes.c_int32),
                ("event_handling_needed", _p), ("terminate_simulation", _p), ("early_return", _p),
                ("last_successful_time", _p)]


class _System(ctypes.Structure):
    _fields_ = [("abi_version", ctypes.c_int32), ("n_components", ctypes.c_int32), ("components", _p),
                ("current", _p), ("bounds", _p), ("n_slots", ctypes.c_int32), ("n_record", ctypes.c_int32),
                ("record_slots", _p), ("record_interval", ctypes.c_int64), ("start_time", ctypes.c_double),
                ("step", ctypes.c_double), ("times", _p), ("samples", _p), ("rows", ctypes.c_int64),
                ("max_rows", ctypes.c_int64), ("stop_flag", _p), ("period", ctypes.c_double),
                ("origin_ns", ctypes.c_int64), ("lateness", _p), ("lateness_size", ctypes.c_int64),
                ("late_steps", ctypes.c_int64), ("overruns", ctypes.c_int64), ("max_lateness", ctypes.c_double),
                ("total_lateness", ctypes.c_double), ("profile", _p)]


class Outcome(ctypes.Structure):
    """Why ml_run returned, and where (master_loop.h, ml_outcome)."""

    _fields_ = [("code", ctypes.c_int32), ("component", ctypes.c_int32), ("call", ctypes.c_int32),
                ("part", ctypes.c_int32), ("index", ctypes.c_int32), ("status", ctypes.c_int32),
                ("steps_done", ctypes.c_int64), ("value", ctypes.c_double)]


_LIBRARY: list[Any] = []

#: A profiling hook for benchmarks (benchmarks/loop_speed.py): set it to a dict and every
#: compiled run fills it with the time per step of each component's calls (set, doStep,
#: get) and of whole steps, measured in C with the time stamp counter. None: no profiling.
PROFILE: dict[str, Any] | None = None


def chunks(steps: int, progress_every: int, stop_request: Any) -> Iterator[tuple[int, int]]:
    """(first, end) of each chunk a compiled loop runs: up to the next multiple of progress_every
    steps (2000 without progress reports), so that Python reports progress and notices Ctrl-C
    between chunks (KeyboardInterrupt when stop_request was set; the C loop also checks its flag
    before every step)."""
    chunk = progress_every if progress_every > 0 else 2000
    k = 0
    while k < steps:
        if stop_request.requested:
            raise KeyboardInterrupt
        end = min(steps, (k // chunk + 1) * chunk)
        yield k, end
        k = end


def load_library() -> Any:
    """The compiled loop (built on first use), its layout checked against these mirrors."""
    if _LIBRARY:
        return _LIBRARY[0]
    library = ctypes.CDLL(str(library_path()))
    library.ml_run.argtypes = [ctypes.POINTER(_System), ctypes.c_int64, ctypes.c_int64, ctypes.POINTER(Outcome)]
    library.ml_run.restype = ctypes.c_int32
    for clock in (library.ml_now_ns, library.ml_ticks):
        clock.argtypes = []
        clock.restype = ctypes.c_int64
    library.ml_layout.argtypes = [ctypes.POINTER(ctypes.c_int64)]
    library.ml_layout.restype = ctypes.c_int32
    sizes = (ctypes.c_int64 * 4)()
    version = library.ml_layout(sizes)
    ours = [ctypes.sizeof(s) for s in (_Transfer, _Component, _System, Outcome)]
    if version != ABI_VERSION or list(sizes) != ours:
        raise LoopLibraryUnavailable(f"the compiled loop's layout (ABI {version}, sizes {list(sizes)}) does not "
                                     f"match fascdf.sim.native_loop (ABI {ABI_VERSION}, sizes {ours})")
    _LIBRARY.append(library)
    return library


def native_problem(system: System) -> str | None:
    """Why this system cannot run in the compiled loop (None: it can). Builds the library."""
    if os.environ.get(TRACE_VARIABLE, "").strip():
        return f"{TRACE_VARIABLE} is set: traced FMI calls go through Python"
    for interface in system.interfaces.values():
        problem = python_binary_problem(interface.path, interface.model_identifier)
        if problem:
            return problem
    try:
        load_library()
    except (LoopLibraryUnavailable, OSError) as error:
        return str(error)
    return None


def _int32s(values: list[int]) -> Any:
    return (ctypes.c_int32 * max(len(values), 1))(*values)


def _doubles(values: list[float]) -> Any:
    return (ctypes.c_double * max(len(values), 1))(*values)


def _address(buffer: Any) -> int:
    return ctypes.addressof(buffer)


class NativeLoop:
    """One run's structures for ml_run; every buffer it points into is kept alive here."""

    def __init__(self, plans: list[ComponentPlan], current: list[float], bounds: list[float],
                 recording: Recording, rows: int, start: float, step: float, stop_flag: ctypes.c_int32,
                 period: float, steps: int, entries: list[NativeEntry] | None = None) -> None:
        """entries: each plan's doStep entry (default: its instance's native_entry(); the
        continuous loop, fascdf.sim.native_continuous, steps none)."""
        self.library = load_library()
        self.plans = plans
        self._keep: list[Any] = []
        self.transfers: list[tuple[list[NativeTransfer], list[NativeTransfer]]] = []
        components = (_Component * max(len(plans), 1))()
        for i, plan in enumerate(plans):
            entry = plan.instance.native_entry() if entries is None else entries[i]
            if entry is None:
                raise LoopLibraryUnavailable(f"{plan.instance.name}: its FMI calls are traced")
            components[i] = self._component(plan, entry)
        self.current = _doubles(current)
        self.bounds = _doubles(bounds)
        if not (recording.samples.flags.c_contiguous and recording.samples.dtype == np.float64
                and recording.times.dtype == np.float64):
            raise ValueError("the record must be C-contiguous float64 arrays")
        self.recording = recording
        record_slots = _int32s(recording.record_slots)
        self.lateness = np.zeros(steps if period > 0 else 0)
        self._keep += [components, record_slots, stop_flag]
        self.system = _System(
            abi_version=ABI_VERSION, n_components=len(plans), components=_address(components),
            current=_address(self.current), bounds=_address(self.bounds), n_slots=len(current),
            n_record=len(recording.record_slots), record_slots=_address(record_slots),
            record_interval=recording.interval, start_time=start, step=step,
            times=recording.times.ctypes.data, samples=recording.samples.ctypes.data, rows=rows,
            max_rows=len(recording.times), stop_flag=_address(stop_flag), period=period, origin_ns=0,
            lateness=self.lateness.ctypes.data, lateness_size=len(self.lateness))
        self.outcome = Outcome()
        self.profile_ticks: Any = None
        if PROFILE is not None:
            self.profile_ticks = (ctypes.c_int64 * (3 * len(plans) + 1))()
            self.system.profile = _address(self.profile_ticks)
            self._clock_start = (self.library.ml_ticks(), self.library.ml_now_ns())

    def _transfer_array(self, transfers: list[NativeTransfer]) -> Any:
        array = (_Transfer * max(len(transfers), 1))()
        for i, t in enumerate(transfers):
            value_index = _int32s([v for v, _ in t.positions])
            raw_index = _int32s([r for _, r in t.positions])
            self._keep += [t.vrs, t.raw, value_index, raw_index]
            array[i] = _Transfer(function=t.function, vrs=_address(t.vrs), nvr=t.nvr, raw=_address(t.raw),
                                 n_raw=t.n_raw, fmi_type=FLOAT_TYPES[t.fmi_type], n_positions=len(t.positions),
                                 value_index=_address(value_index), raw_index=_address(raw_index))
        self._keep.append(array)
        return array

    def _component(self, plan: ComponentPlan, entry: NativeEntry) -> _Component:
        instance = plan.instance
        sets = instance.native_transfers(plan.in_vrs, plan.in_values, plan.n_in, setting=True)
        gets = instance.native_transfers(plan.out_vrs, plan.out_values, plan.n_out, setting=False)
        self.transfers.append((sets, gets))
        held = [_int32s([p for p, _, _ in plan.held]), _int32s([s for _, s, _ in plan.held]),
                _doubles([c for _, _, c in plan.held])]
        direct = [_int32s([p for p, _, _ in plan.direct]), _int32s([s for _, s, _ in plan.direct]),
                  _doubles([c for _, _, c in plan.direct])]
        self._keep += [*held, *direct, plan.in_values, plan.out_values]
        event, terminate, early, last = entry.step_outputs
        return _Component(
            fmi_version=entry.fmi_version, n_in=plan.n_in, instance=entry.instance, do_step=entry.do_step,
            in_values=_address(plan.in_values), n_held=len(plan.held), n_direct=len(plan.direct),
            held_position=_address(held[0]), held_slot=_address(held[1]), held_scale=_address(held[2]),
            direct_position=_address(direct[0]), direct_slot=_address(direct[1]), direct_scale=_address(direct[2]),
            sets=_address(self._transfer_array(sets)), n_sets=len(sets), n_gets=len(gets),
            gets=_address(self._transfer_array(gets)), out_values=_address(plan.out_values), n_out=plan.n_out,
            first_slot=plan.first_slot, event_handling_needed=event, terminate_simulation=terminate,
            early_return=early, last_successful_time=last)

    @property
    def rows(self) -> int:
        return self.system.rows

    def run(self, k_begin: int, k_end: int) -> Outcome:
        """Steps [k_begin, k_end), or up to the first failure or stop request (see Outcome)."""
        code = self.library.ml_run(ctypes.byref(self.system), k_begin, k_end, ctypes.byref(self.outcome))
        if code == BAD_INPUT:
            raise RuntimeError(f"ml_run refused its input at step {self.outcome.steps_done} (a bug in fascdf)")
        return self.outcome

    def transfer_name(self, component: int, call: int, part: int) -> str:
        if call == CALL_DO_STEP:
            return self.plans[component].instance.native_entry().do_step_name  # type: ignore[union-attr]
        sets, gets = self.transfers[component]
        return (sets if call == CALL_SET else gets)[part].function_name

    def finish(self) -> None:
        """After the last chunk: the adapters' own bookkeeping (FMI 3 arrays' master copies)."""
        for sets, _ in self.transfers:
            for transfer in sets:
                if transfer.finish is not None:
                    transfer.finish()
        if self.profile_ticks is not None and PROFILE is not None:
            PROFILE.clear()
            PROFILE.update(self._profile())

    def _profile(self) -> dict[str, Any]:
        ticks, ns = self.library.ml_ticks() - self._clock_start[0], self.library.ml_now_ns() - self._clock_start[1]
        ns_per_tick = ns / ticks if ticks > 0 else 0.0
        steps = max(self.outcome.steps_done, 1)
        per_step = {}
        for i, plan in enumerate(self.plans):
            for call, label in ((CALL_SET, "set"), (CALL_DO_STEP, "doStep"), (CALL_GET, "get")):
                per_step[f"{plan.instance.name}.{label}"] = self.profile_ticks[3 * i + call] * ns_per_tick / steps
        whole = self.profile_ticks[3 * len(self.plans)] * ns_per_tick / steps
        per_step["loop (exchange, checks, recording)"] = whole - sum(per_step.values())
        return {"steps": self.outcome.steps_done, "ns_per_tick": ns_per_tick, "step_ns": whole,
                "per_step_ns": per_step}

    def pacing(self) -> tuple[float, int, int, float, float, np.ndarray]:
        """(elapsed since step 0's slot, late steps, overruns, max and total lateness, lateness per step)."""
        s = self.system
        elapsed = (self.library.ml_now_ns() - s.origin_ns) * 1e-9 if s.origin_ns else 0.0
        return elapsed, s.late_steps, s.overruns, s.max_lateness, s.total_lateness, self.lateness

