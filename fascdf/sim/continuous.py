"""The continuous mode: every Model Exchange component of a system integrated together by one
solver, as a Modelica tool integrates a flattened model (`fascdf run --continuous`,
`[experiment] mode = "continuous"`).

The solver (fascdf.fmi.integrators, [experiment] solver/rtol/atol/max_substep) works on all
components' states at once. Every right-hand-side evaluation sets each component's time and
states, then evaluates the connections in the schedule's step order (a component's inputs,
then its outputs, so algebraic feedthrough sees its sources' values of the same instant), sets
every input once more from those values and reads the derivatives; the event indicators and
completedIntegratorStep likewise. An event of any component (a time event, a zero crossing,
a step event) stops the solver there and is an event of the whole system, as in a flattened
model: every component enters Event Mode, the event iteration runs over all of them in step
order with the connections evaluated between them (one component's new discrete values reach
the next in the same iteration) until none asks for another, then all return to
Continuous-Time Mode and the solver restarts once; the next time event is the earliest of any
component. The outputs are sampled at each communication point for the recording, the
divergence check and the indexes.
"""
from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from typing import Any

from fascdf.errors import SimulationError
from fascdf.fmi.integrators import Cvode, IntegratorError, Rk4
from fascdf.fmi.model_exchange import MAX_EVENT_ITERATIONS
from fascdf.fmi.status import FmiCallError
from fascdf.sim.plan import ComponentPlan, Recording
from fascdf.sim.system import System


class _Flattened:
    """The components as one model: the combined rhs, indicators and completed-step callbacks."""

    def __init__(self, plans: list[ComponentPlan], current: list[float]) -> None:
        self.plans, self.current = plans, current
        self.instances = [plan.instance for plan in plans]
        self.state_spans, self.indicator_spans = [], []
        nx = nz = 0
        for instance in self.instances:
            self.state_spans.append((nx, nx + instance.nx))
            self.indicator_spans.append((nz, nz + instance.nz))
            nx, nz = nx + instance.nx, nz + instance.nz
        self.nx, self.nz = nx, nz
        self._x = [(ctypes.c_double * max(i.nx, 1))() for i in self.instances]
        self._dx = [(ctypes.c_double * max(i.nx, 1))() for i in self.instances]
        self._z = [(ctypes.c_double * max(i.nz, 1))() for i in self.instances]

    def _set_states(self, t: float, x: Any) -> None:
        for instance, (a, b), buffer, dx, z in zip(self.instances, self.state_spans, self._x, self._dx, self._z):
            buffer[:b - a] = x[a:b]
            if instance.nx:   # time and states (the rhs call sets both; its derivatives are not used)
                instance.rhs_function(t, buffer, dx)
            elif instance.nz:
                instance.indicator_function(t, buffer, z)

    def _take_inputs(self, plan: ComponentPlan) -> None:
        """The component's inputs from its sources' current values."""
        current, values = self.current, plan.in_values
        for position, slot, scale in plan.held:
            values[position] = current[slot] * scale
        for position, slot, scale in plan.direct:
            values[position] = current[slot] * scale
        plan.instance.set_reals(plan.in_vrs, values, plan.n_in)

    def _publish(self, plan: ComponentPlan) -> None:
        """The component's outputs into the current values."""
        plan.instance.get_reals(plan.out_vrs, plan.out_values, plan.n_out)
        self.current[plan.first_slot:plan.end_slot] = plan.out_values[:]

    def evaluate(self, t: float, x: Any) -> None:
        """Time and states into every component, then the connections in step order."""
        self._set_states(t, x)
        current = self.current
        for plan in self.plans:
            self._take_inputs(plan)
            self._publish(plan)
        for plan in self.plans:   # every input of the same instant (a held one's source may come later)
            values = plan.in_values
            for position, slot, scale in plan.held:
                values[position] = current[slot] * scale
            plan.instance.set_reals(plan.in_vrs, values, plan.n_in)

    def rhs(self, t: float, x: Any, dx: Any) -> None:
        self.evaluate(t, x)
        for instance, (a, b), buffer, derivatives in zip(self.instances, self.state_spans, self._x, self._dx):
            if instance.nx:
                instance.rhs_function(t, buffer, derivatives)
                dx_values = derivatives[:b - a]
                for i, value in enumerate(dx_values):
                    dx[a + i] = value

    def indicators(self, t: float, x: Any, z: Any) -> None:
        self.evaluate(t, x)
        for instance, (a, b), buffer, values in zip(self.instances, self.indicator_spans, self._x, self._z):
            if instance.nz:
                instance.indicator_function(t, buffer, values)
                for i, value in enumerate(values[:b - a]):
                    z[a + i] = value

    def completed(self, t: float, x: Any) -> bool:
        self.evaluate(t, x)
        enter = False
        for instance, buffer in zip(self.instances, self._x):
            enter = instance.completed_function(t, buffer) or enter
        return enter

    def next_event(self) -> float | None:
        times = [i.next_event_time for i in self.instances if i.next_event_time is not None]
        return min(times) if times else None

    def events(self, t: float, x: Any) -> None:
        """The joint event iteration at t, as a flattened model's: every component in Event
        Mode; then passes in step order: each component's inputs from its sources' values (those
        of this pass for a source before it), one NewDiscreteStates / UpdateDiscreteStates, its
        outputs published; until no component asks for another (at most MAX_EVENT_ITERATIONS
        passes); then every component in Continuous-Time Mode, the states they hold into x."""
        for instance in self.instances:
            instance.count_time_event(t)
            instance.enter_event_mode()
        for _ in range(MAX_EVENT_ITERATIONS):
            asking = []
            for plan in self.plans:
                self._take_inputs(plan)
                if plan.instance.update_discrete_states(t):
                    asking.append(plan.instance.name)
                self._publish(plan)
            if not asking:
                break
        else:
            raise JointEventLoop(asking, t)
        for instance, (a, b) in zip(self.instances, self.state_spans):
            instance.enter_continuous_time_mode(t)
            for i, value in enumerate(instance.integrator.x[:b - a]):
                x[a + i] = value
        self.evaluate(t, x)


class JointEventLoop(Exception):
    """The joint event iteration did not settle: the components still asking, the time."""

    def __init__(self, asking: list[str], t: float) -> None:
        super().__init__(asking, t)
        self.asking, self.t = asking, t

    def failure(self) -> SimulationError:
        return SimulationError("system", "", self.t, f"more than {MAX_EVENT_ITERATIONS} event iterations of all "
                               f"components together ({', '.join(self.asking)} still asking for new discrete "
                               "states: the discrete states never settle)")

def run_continuous(system: System, plans: list[ComponentPlan], current: list[float], bounds: list[float],
                   recording: Recording, state: Any, stop_request: Any, progress: Any, progress_every: int,
                   realtime: float | None, *, check_outputs: Callable[..., None],
                   messages: Callable[[FmiCallError], str]) -> dict[str, Any]:
    """The continuous mode's loop (the Python loop's signature; the master passes its output
    check and its wording of an FMU's messages); returns the solver's statistics."""
    model = _Flattened(plans, current)
    settings = system.continuous_solver
    assert settings is not None
    if settings.solver == "rk4":
        solver: Rk4 | Cvode = Rk4(model.nx, model.nz, model.rhs, model.indicators, model.completed,
                                  settings.max_substep or math.inf)
    else:
        solver = Cvode(model.nx, model.nz, model.rhs, model.indicators, model.completed, settings.rtol,
                       settings.atol, settings.method)
    h, start, interval = system.step, system.start_time, recording.interval
    for instance, (a, b) in zip(model.instances, model.state_spans):
        for i, value in enumerate(instance.integrator.x[:b - a]):
            solver.x[a + i] = value
    time_events = 0
    t = start
    try:
        solver.reset(t)
        model.evaluate(t, solver.x_pointer)
        for k in range(system.steps):
            if stop_request.requested:
                raise KeyboardInterrupt
            end = start + (k + 1) * h
            eps = 1e-13 * max(1.0, abs(end))
            try:
                while end - t > eps:
                    upcoming = model.next_event()
                    stop = end if upcoming is None or upcoming >= end - eps else upcoming
                    t, state_event, step_event = solver.advance(stop)
                    time_event = upcoming is not None and upcoming <= t + eps
                    time_events += time_event
                    if state_event or step_event or time_event:
                        model.events(t, solver.x_pointer)
                        solver.reset(t)
                t = end
                model.evaluate(t, solver.x_pointer)
            except FmiCallError as failure:
                raise SimulationError(failure.instance, "", t, f"{failure.function} failed "
                                      f"({messages(failure)})") from None
            except IntegratorError as error:
                raise SimulationError("system", "", t, f"{settings.solver} integration failed ({error})") from None
            except JointEventLoop as loop:
                raise loop.failure() from None
            for plan in plans:
                out = current[plan.first_slot:plan.end_slot]
                if out and (not math.isfinite(sum(out)) or max(out) > plan.limit or min(out) < -plan.limit):
                    check_outputs(system, plan, out, t)
            steps_done = state.steps_done = k + 1
            if steps_done % interval == 0:
                rows = state.rows
                recording.times[rows] = start + steps_done * h
                recording.samples[rows] = [current[s] for s in recording.record_slots]
                state.rows = rows + 1
            if progress is not None and steps_done % progress_every == 0:
                progress(steps_done, system.steps)
    finally:
        statistics = {"solver": settings.solver, "rtol": settings.rtol, "atol": settings.atol,
                      "max_substep": settings.max_substep, "states": model.nx, "event_indicators": model.nz,
                      **solver.statistics.as_dict(), "time_events": time_events}
        if isinstance(solver, Cvode):
            solver.close()
    return statistics
