"""Model Exchange FMUs as components of a co-simulation system (FMI 2 and FMI 3).

A Model Exchange instance has the Co-Simulation instances' methods (fascdf.fmi.fmi2 /
fmi3), so the master's loops, wiring, recording and error handling do not tell them apart:
`do_step(t, h)` integrates the FMU over the communication step with its inputs held (what
a Co-Simulation block does), with the component's solver (fascdf.fmi.integrators: CVODE,
the default, or fixed-step RK4). Per the standard (FMI 2 section 3.1, FMI 3 section 3.1):

- initialisation: after exitInitializationMode the FMU is in Event Mode; the event
  iteration runs (NewDiscreteStates / UpdateDiscreteStates until no new discrete states are
  needed), then Continuous-Time Mode, the states and the first time event are read;
- time events: the integration stops at nextEventTime (never past it);
- state events: the solver's root finding on the event indicators; an input set at a
  communication point that changes an indicator's sign is an event there too;
- inputs: a changed input restarts the solver at the communication point (the right-hand
  side jumps there); while the inputs stay the same the solver goes on with its history;
- step events: completedIntegratorStep after every integrator step;
- every event: Event Mode, the event iteration (at most MAX_EVENT_ITERATIONS), then the
  states re-read when the FMU changed them and the solver restarted;
- terminateSimulation (from an event or an integrator step) and a solver failure end the run
  as an FMU Error does, with the component, the time and the reason.
"""
from __future__ import annotations

import ctypes
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from fascdf.fmi.fmi2 import Fmi2Instance
from fascdf.fmi.fmi3 import Fmi3Instance
from fascdf.fmi.integrators import Cvode, IntegratorError, Rk4
from fascdf.fmi.model import FmuInterface
from fascdf.fmi.status import FmiCallError, InstanceBase

SOLVERS = ("cvode", "rk4")
#: more event iterations than this at one time instant is an error (an FMU that never settles)
MAX_EVENT_ITERATIONS = 100
#: the functions a Model Exchange FMU must export for the master to run it
REQUIRED_FUNCTIONS = {
    2: ("fmi2Instantiate", "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
        "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2GetReal", "fmi2SetReal", "fmi2EnterEventMode",
        "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep", "fmi2SetTime",
        "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
        "fmi2GetNominalsOfContinuousStates"),
    3: ("fmi3InstantiateModelExchange", "fmi3FreeInstance", "fmi3EnterInitializationMode",
        "fmi3ExitInitializationMode", "fmi3Terminate", "fmi3GetFloat64", "fmi3SetFloat64", "fmi3EnterEventMode",
        "fmi3UpdateDiscreteStates", "fmi3EnterContinuousTimeMode", "fmi3CompletedIntegratorStep", "fmi3SetTime",
        "fmi3SetContinuousStates", "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators",
        "fmi3GetContinuousStates", "fmi3GetNominalsOfContinuousStates"),
}


#: the FMU's functions the compiled loop calls (FMI 2 names), in the order of its ML_ME_* indexes
#: (c/master_loop/me_component.h)
NATIVE_FUNCTIONS = ("fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2CompletedIntegratorStep",
                    "fmi2GetEventIndicators", "fmi2EnterEventMode", "fmi2NewDiscreteStates",
                    "fmi2EnterContinuousTimeMode", "fmi2GetContinuousStates")
#: why a compiled step failed (me_component.h ML_ME_*), and the CVODE functions of ML_CV_*
NATIVE_STATUS, NATIVE_TERMINATE, NATIVE_EVENT_ITERATIONS, NATIVE_SOLVER = 1, 2, 3, 4
SUNDIALS_FUNCTIONS = ("CVode", "CVodeSetStopTime", "CVodeReInit")


@dataclass(frozen=True)
class SolverSettings:
    """How the master integrates one Model Exchange component (the scenario's component table)."""

    solver: str = "cvode"
    rtol: float = 1e-6
    atol: float = 1e-8
    max_substep: float | None = None    # rk4: the largest sub-step (None: one per communication step)
    method: str = "bdf"                 # cvode: "bdf" or "adams"


def missing_functions(interface: FmuInterface) -> list[str]:
    """The required Model Exchange functions the FMU's binary for this platform does not export
    (a check of its dynamic symbol names, without loading it)."""
    version = 3 if interface.fmi_version.startswith("3.") else 2
    platform = "x86_64-linux" if version == 3 else "linux64"
    name = f"binaries/{platform}/{interface.model_identifier}.so"
    try:
        with zipfile.ZipFile(interface.path) as archive:
            data = archive.read(name)
    except (OSError, KeyError, zipfile.BadZipFile):
        return [f"{name} (the binary itself)"]
    return [f for f in REQUIRED_FUNCTIONS[version] if b"\x00" + f.encode() + b"\x00" not in data]


class _ModelExchange:
    """What the FMI 2 and FMI 3 Model Exchange instances share: the integration of a
    communication step with its events. The version classes provide the raw calls."""

    name: str
    messages: list[str]
    interface: FmuInterface
    _fmu: Any
    _names: dict[str, str]          # FMI 2 name -> this version's name of the raw functions

    def _setup_model_exchange(self, solver: SolverSettings) -> None:
        md = self.interface.model_description
        self.nx, self.nz = int(md.numberOfContinuousStates), int(md.numberOfEventIndicators)
        self.settings = solver
        handle = self._fmu.component
        raw = self._fmu._functions
        set_time, set_states = raw[self._names["fmi2SetTime"]], raw[self._names["fmi2SetContinuousStates"]]
        get_derivatives = raw[self._names["fmi2GetDerivatives"]]
        get_indicators = raw[self._names["fmi2GetEventIndicators"]]
        nx, nz, check = self.nx, self.nz, self.check
        names = self._names
        completed_step = raw[names["fmi2CompletedIntegratorStep"]]
        boolean = ctypes.c_int if self._names is REQUIRED_NAMES_2 else ctypes.c_bool   # fmi2Boolean, fmi3Boolean
        enter_flag, terminate_flag = boolean(0), boolean(0)
        enter_ref, terminate_ref = ctypes.byref(enter_flag), ctypes.byref(terminate_flag)
        no_prior_state = boolean(1)

        def rhs(t: float, x: Any, dx: Any) -> None:
            status = set_time(handle, t)
            if status > 1:
                check(names["fmi2SetTime"], status)
            status = set_states(handle, x, nx)
            if status > 1:
                check(names["fmi2SetContinuousStates"], status)
            status = get_derivatives(handle, dx, nx)
            if status > 1:
                check(names["fmi2GetDerivatives"], status)

        def set_point(t: float, x: Any) -> None:
            """Time, and the states if there are any, into the FMU."""
            status = set_time(handle, t)
            if status > 1:
                check(names["fmi2SetTime"], status)
            if nx:
                status = set_states(handle, x, nx)
                if status > 1:
                    check(names["fmi2SetContinuousStates"], status)

        def indicators(t: float, x: Any, z: Any) -> None:
            set_point(t, x)
            status = get_indicators(handle, z, nz)
            if status > 1:
                check(names["fmi2GetEventIndicators"], status)

        def completed(t: float, x: Any) -> bool:
            set_point(t, x)
            status = completed_step(handle, no_prior_state, enter_ref, terminate_ref)
            if status > 1:
                check(names["fmi2CompletedIntegratorStep"], status)
            if terminate_flag.value:
                self._terminated(t, names["fmi2CompletedIntegratorStep"])
            return bool(enter_flag.value)

        #: the model's callbacks on raw double pointers (fascdf.fmi.integrators), also for the
        #: master's continuous mode, which integrates several instances together
        self.rhs_function, self.indicator_function, self.completed_function = rhs, indicators, completed
        if solver.solver == "rk4":
            self.integrator: Rk4 | Cvode = Rk4(nx, nz, rhs, indicators, completed, solver.max_substep or math.inf)
        else:
            self.integrator = Cvode(nx, nz, rhs, indicators, completed, solver.rtol, solver.atol, solver.method)
        self._z = np.zeros(max(nz, 1))
        self._z_pointer = self._z.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._get_indicators = lambda t: indicators(t, self._x_pointer(), self._z_pointer)
        self._next_event: float | None = None
        self._start = 0.0
        self.time_events = 0
        self._inputs: list[float] = []
        self._inputs_changed = False

    def set_reals(self, vrs: Any, values: Any, n: int) -> None:
        """Set the inputs; a change restarts the solver at the next step (the right-hand side
        jumps there), unchanged inputs let it go on with its history."""
        if n:
            new = values[:n]
            if new != self._inputs:
                self._inputs, self._inputs_changed = new, True
        super().set_reals(vrs, values, n)  # type: ignore[misc]

    def _x_pointer(self) -> Any:
        return self.integrator.x_pointer

    def _read_states(self) -> None:
        if self.nx:
            self.fmpy_call(self._names["fmi2GetContinuousStates"], self._fmu.getContinuousStates,
                           self._x_pointer(), self.nx)

    def _terminated(self, t: float, function: str) -> NoReturn:
        self.messages.append(f"[Error] {function} at t = {t:.9g}: the FMU set terminateSimulation "
                             "(it cannot continue)")
        raise FmiCallError(self.name, f"{function} (terminateSimulation)", 3, self.messages)

    def _event_iteration(self, t: float, enter: bool = True) -> None:
        """Event Mode at time t: the event iteration, then Continuous-Time Mode (the FMU's
        states re-read when it changed them, the next time event, the solver restarted)."""
        if enter:
            self.enter_event_mode()
        for _ in range(MAX_EVENT_ITERATIONS):
            if not self.update_discrete_states(t):
                break
        else:
            self._too_many_event_iterations(t)
        self.enter_continuous_time_mode(t)

    def enter_event_mode(self) -> None:
        self.fmpy_call(self._names["fmi2EnterEventMode"], self._fmu.enterEventMode)

    def update_discrete_states(self, t: float) -> bool:
        """One NewDiscreteStates / UpdateDiscreteStates at t (terminateSimulation raises):
        whether the FMU asks for another."""
        needed, terminate, _nominals, _changed, next_defined, next_time = self._update_discrete_states()
        if terminate:
            self._terminated(t, self._names["fmi2NewDiscreteStates"])
        self._next_event = float(next_time) if next_defined else None
        return bool(needed)

    def enter_continuous_time_mode(self, t: float) -> None:
        """Continuous-Time Mode after the event iteration at t: the states re-read, the
        solver restarted, the indicators read (the next time event is the last update's)."""
        self.fmpy_call(self._names["fmi2EnterContinuousTimeMode"], self._fmu.enterContinuousTimeMode)
        self._read_states()   # re-read always: cheap, and right whatever the FMU flags
        self.integrator.reset(t)
        if self.nz:
            self._get_indicators(t)

    def _too_many_event_iterations(self, t: float) -> NoReturn:
        update = self._names["fmi2NewDiscreteStates"]
        self.messages.append(f"[Error] {update}: more than {MAX_EVENT_ITERATIONS} event iterations at "
                             f"t = {t:.9g} (the FMU's discrete states never settle)")
        raise FmiCallError(self.name, f"{update} (event iteration)", 3, self.messages)

    def _solver_failed(self, error: IntegratorError) -> NoReturn:
        self.messages.append(f"[Error] {self.settings.solver}: {error}")
        raise FmiCallError(self.name, f"{self.settings.solver} integration", 3, self.messages) from None

    def _update_discrete_states(self) -> tuple:
        raise NotImplementedError

    @property
    def next_event_time(self) -> float | None:
        """The time event the FMU asked for (None: none)."""
        return self._next_event

    def count_time_event(self, t: float) -> None:
        """An event at t of the master's continuous mode (fascdf.sim.continuous): counted as a
        time event of this FMU when its time event was due."""
        if self._next_event is not None and self._next_event <= t + 1e-13 * max(1.0, abs(t)):
            self.time_events += 1

    def call(self, function: str, *args: Any) -> None:
        if function == "setupExperiment":
            self._start = float(args[1]) if len(args) > 1 and args[1] is not None else 0.0
        super().call(function, *args)  # type: ignore[misc]
        if function == "exitInitializationMode":   # now in Event Mode (FMI 2 and 3 ME)
            self._read_states()
            self._event_iteration(self._start, enter=False)

    def do_step(self, time: float, step: float) -> None:
        """Integrate over [time, time + step] with the inputs (set before) held."""
        end = time + step
        eps = 1e-13 * max(1.0, abs(end))
        integrator = self.integrator
        try:
            if self._inputs_changed or integrator.t != time:
                self._inputs_changed = False
                integrator.reset(time)
                if self.nz:   # new inputs may have moved an indicator across zero: an event here
                    before = self._z[:self.nz].copy()
                    self._get_indicators(time)
                    if np.any((before > 0.0) != (self._z[:self.nz] > 0.0)):
                        self._event_iteration(time)
            if self._next_event is not None and self._next_event <= time + eps:
                self.time_events += 1
                self._event_iteration(time)
            t = time
            while end - t > eps:
                stop = end if self._next_event is None or self._next_event >= end - eps else self._next_event
                t, state_event, step_event = integrator.advance(stop)
                time_event = self._next_event is not None and self._next_event <= t + eps
                if time_event:
                    self.time_events += 1
                if state_event or step_event or time_event:
                    self._event_iteration(t)
        except IntegratorError as error:
            self._solver_failed(error)

    def solver_statistics(self) -> dict[str, Any]:
        stats = {**self.integrator.statistics.as_dict(), "time_events": self.time_events}
        native = getattr(self, "_native", None)
        if native is not None:   # what the compiled loop did
            for key in stats:
                stats[key] += getattr(native[1], key)
        return {"solver": self.settings.solver, **stats}

    def native_entry(self) -> Any:
        """The compiled loop's entry that the master attached (fascdf.sim.native_model_exchange),
        or None: then the master integrates the FMU in Python."""
        native = getattr(self, "_native", None)
        return native[0] if native else None

    def attach_native(self, entry: Any, data: Any, work: Any, release: Any) -> None:
        """Keep the compiled loop's entry and its buffers (the states stay the integrator's)."""
        self._native = (entry, data, work, release)

    def check(self, function: str, status: int) -> None:
        native = getattr(self, "_native", None)
        if native is not None and status > 1 and native[1].reason:
            self._native_failure(native[1])
        super().check(function, status)  # type: ignore[misc]

    def _native_failure(self, data: Any) -> NoReturn:
        """Raise what the Python loop raises where the compiled loop failed (data: its ml_me)."""
        reason, data.reason = data.reason, 0
        if reason == NATIVE_SOLVER:
            function = SUNDIALS_FUNCTIONS[data.failed_call]
            if function == "CVode":
                message = (f"CVODE failed at t = {data.fail_time:.9g} (flag {data.cvode_flag}): "
                           f"{self.integrator._message}")  # type: ignore[union-attr]
            else:
                message = f"{function} returned {data.cvode_flag}"
            self._solver_failed(IntegratorError(message))
        function = self._names[NATIVE_FUNCTIONS[data.failed_call]]
        if reason == NATIVE_TERMINATE:
            self._terminated(data.fail_time, function)
        if reason == NATIVE_EVENT_ITERATIONS:
            self._too_many_event_iterations(data.fail_time)
        super().check(function, data.status)  # type: ignore[misc]
        raise RuntimeError(f"the compiled loop's Model Exchange step failed with reason {reason} "
                           "(a bug in fascdf)")

    def _on_freed(self) -> None:
        native = getattr(self, "_native", None)
        if native is not None:
            native[3]()
            self._native = None
        super()._on_freed()  # type: ignore[misc]
        if isinstance(self.integrator, Cvode):
            self.integrator.close()


REQUIRED_NAMES_2 = {n: n for n in REQUIRED_FUNCTIONS[2]}


class Fmi2ModelExchangeInstance(_ModelExchange, Fmi2Instance):
    _names = REQUIRED_NAMES_2

    def __init__(self, interface: FmuInterface, name: str, unpack_root: Path, solver: SolverSettings) -> None:
        Fmi2Instance.__init__(self, interface, name, unpack_root)
        self._setup_model_exchange(solver)

    def _update_discrete_states(self) -> tuple:
        return self.fmpy_call("fmi2NewDiscreteStates", self._fmu.newDiscreteStates)


class Fmi3ModelExchangeInstance(_ModelExchange, Fmi3Instance):
    _names = {"fmi2SetTime": "fmi3SetTime", "fmi2SetContinuousStates": "fmi3SetContinuousStates",
              "fmi2GetDerivatives": "fmi3GetContinuousStateDerivatives",
              "fmi2GetEventIndicators": "fmi3GetEventIndicators",
              "fmi2GetContinuousStates": "fmi3GetContinuousStates",
              "fmi2CompletedIntegratorStep": "fmi3CompletedIntegratorStep",
              "fmi2EnterEventMode": "fmi3EnterEventMode", "fmi2NewDiscreteStates": "fmi3UpdateDiscreteStates",
              "fmi2EnterContinuousTimeMode": "fmi3EnterContinuousTimeMode"}

    def __init__(self, interface: FmuInterface, name: str, unpack_root: Path, solver: SolverSettings) -> None:
        Fmi3Instance.__init__(self, interface, name, unpack_root)
        self._setup_model_exchange(solver)

    def _update_discrete_states(self) -> tuple:
        return self.fmpy_call("fmi3UpdateDiscreteStates", self._fmu.updateDiscreteStates)


def open_model_exchange(interface: FmuInterface, name: str, unpack_root: Path,
                        solver: SolverSettings) -> InstanceBase:
    if interface.fmi_version.startswith("3."):
        return Fmi3ModelExchangeInstance(interface, name, unpack_root, solver)
    return Fmi2ModelExchangeInstance(interface, name, unpack_root, solver)
