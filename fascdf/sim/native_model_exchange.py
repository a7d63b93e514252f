"""Model Exchange components in the compiled loop (c/master_loop/me_events.c, me_rk4.c, me_cvode.c).

A component with continuous states gets a doStep-shaped C entry that does what the Python
loop's do_step does (fascdf.fmi.model_exchange), with the same arithmetic in the same order on
the same buffers, so both loops give the same bits: restart on changed inputs, time events,
state events (RK4's regula falsi, or CVODE's root finding), step events, the event iteration,
terminateSimulation. CVODE is the library fmpy ships: its memory is made here with the same
options as the Python loop's, with the right-hand side and root functions in C, and the C loop
calls CVode through its address. A failure in C ends the step with Error; the instance then
raises what the Python loop raises there (ModelExchange.check).
"""
from __future__ import annotations

import ctypes
import math
from typing import Any

from fascdf.fmi.integrators import Cvode
from fascdf.fmi.model_exchange import MAX_EVENT_ITERATIONS, NATIVE_FUNCTIONS, _ModelExchange
from fascdf.fmi.native import NativeEntry, function_address

ABI_VERSION = 2   # me_component.h ML_ME_ABI_VERSION
RK4, CVODE = 0, 1
_p, _i32, _i64, _d = ctypes.c_void_p, ctypes.c_int32, ctypes.c_int64, ctypes.c_double


class MeComponent(ctypes.Structure):
    """c/master_loop/me_component.h ml_me, field by field."""

    _fields_ = [("abi_version", _i32), ("fmi_version", _i32), ("solver", _i32), ("nx", _i32), ("nz", _i32),
                ("n_inputs", _i32), ("max_event_iterations", _i32), ("inputs_changed", _i32),
                ("instance", _p), ("functions", _p * len(NATIVE_FUNCTIONS)), ("max_substep", _d),
                ("x", _p), ("z", _p), ("z_saved", _p), ("z0", _p), ("z1", _p), ("work", _p),
                ("inputs", _p), ("last_inputs", _p), ("t", _d), ("tret", _d), ("next_defined", _i32),
                ("next_event", _d), ("cvode_mem", _p), ("y", _p), ("sundials", _p * 4),
                ("reason", _i32), ("failed_call", _i32), ("status", _i32), ("cvode_flag", _i32),
                ("fail_time", _d), ("steps", _i64), ("rhs_evaluations", _i64), ("state_events", _i64),
                ("step_events", _i64), ("time_events", _i64)]


def native_problem(instance: Any, library: Any) -> str | None:
    """Why this Model Exchange instance cannot run in the compiled loop (None: it can)."""
    if instance.nx == 0:
        return f"{instance.name}: no continuous states"
    raw, names = instance._fmu._functions, instance._names
    if any(function_address(raw[names[n]]) is None for n in NATIVE_FUNCTIONS):
        return f"{instance.name}: its FMI calls are traced"
    library.ml_me_layout.restype = ctypes.c_int64
    if library.ml_me_layout() != ctypes.sizeof(MeComponent):
        return (f"{instance.name}: the compiled loop's Model Exchange layout ({library.ml_me_layout()} bytes) does "
                f"not match fascdf.sim.native_model_exchange ({ctypes.sizeof(MeComponent)} bytes)")
    return None


def _sundials_functions() -> list[int]:
    from fmpy.sundials.libraries import sundials_core, sundials_cvode

    functions = (sundials_cvode.CVode, sundials_cvode.CVodeSetStopTime, sundials_cvode.CVodeReInit,
                 sundials_core.N_VGetArrayPointer)
    return [ctypes.cast(f, _p).value for f in functions]   # type: ignore[misc]


def _native_cvode(instance: _ModelExchange, library: Any, data: MeComponent) -> Cvode:
    """The instance's CVODE remade with the C right-hand side and root functions (user data:
    `data`), from the Python one's states, time and statistics; the Python one is closed."""
    old = instance.integrator
    settings = instance.settings
    callbacks = (ctypes.cast(library.ml_me_cvode_rhs, _p).value, ctypes.cast(library.ml_me_cvode_roots, _p).value,
                 ctypes.addressof(data))
    new = Cvode(instance.nx, instance.nz, instance.rhs_function, instance.indicator_function,
                instance.completed_function, settings.rtol, settings.atol, settings.method, native=callbacks)
    new.x[:] = old.x
    new.statistics = old.statistics
    new.reset(old.t)   # the Python one was restarted at this time too (CVodeReInit)
    assert isinstance(old, Cvode)
    old.close()
    instance.integrator = new
    return new


def attach(instance: _ModelExchange, library: Any, plan: Any = None) -> None:
    """Give the instance its C entry (native_problem must have said None): native_entry() returns
    it after. plan: the instance's ComponentPlan (its input buffer, compared before every step)."""
    problem = native_problem(instance, library)
    if problem is not None:
        raise RuntimeError(problem)
    raw, names = instance._fmu._functions, instance._names
    functions = [function_address(raw[names[n]]) for n in NATIVE_FUNCTIONS]
    version = 3 if instance.interface.fmi_version.startswith("3.") else 2
    nx, nz = instance.nx, instance.nz
    n_in = plan.n_in if plan is not None else 0
    known = [float(v) for v in instance._inputs] if len(instance._inputs) == n_in else [math.nan] * n_in
    work, z_saved = (_d * max(7 * nx, 1))(), (_d * max(nz, 1))()
    last_inputs = (_d * max(n_in, 1))(*known)
    data = MeComponent(abi_version=ABI_VERSION, fmi_version=version, nx=nx, nz=nz, n_inputs=n_in,
                       max_event_iterations=MAX_EVENT_ITERATIONS, inputs_changed=int(instance._inputs_changed),
                       instance=instance._fmu.component, max_substep=instance.settings.max_substep or math.inf,
                       z=instance._z.ctypes.data, z_saved=ctypes.addressof(z_saved), work=ctypes.addressof(work),
                       inputs=ctypes.addressof(plan.in_values) if n_in else None,
                       last_inputs=ctypes.addressof(last_inputs), t=instance.integrator.t,
                       next_defined=int(instance.next_event_time is not None),
                       next_event=instance.next_event_time or 0.0)
    data.functions[:] = functions
    keep: list[Any] = [work, z_saved, last_inputs]
    if instance.settings.solver == "rk4":
        integrator = instance.integrator
        data.solver = RK4
        data.x = ctypes.addressof(integrator.x)
        data.z0, data.z1 = ctypes.addressof(integrator._z0), ctypes.addressof(integrator._z1)
    else:
        cvode = _native_cvode(instance, library, data)
        data.solver = CVODE
        data.x = ctypes.cast(cvode.x_pointer, _p).value
        data.cvode_mem, data.y = cvode._mem, ctypes.cast(cvode._y, _p).value
        data.tret = cvode._tret.value
        data.sundials[:] = _sundials_functions()
    library.ml_me_register.argtypes = [ctypes.POINTER(MeComponent)]
    library.ml_me_register.restype = ctypes.c_int32
    library.ml_me_unregister.argtypes = [ctypes.POINTER(MeComponent)]
    if library.ml_me_register(ctypes.byref(data)) != 0:
        raise RuntimeError(f"{instance.name}: more Model Exchange components at once than the compiled loop's "
                           "registry holds (ML_ME_MAX in c/master_loop/me_events.c)")
    do_step = ctypes.cast(library.ml_me_do_step3 if version == 3 else library.ml_me_do_step2, _p).value
    outputs = (0, 0, 0, 0)
    if version == 3:
        outputs = tuple(ctypes.addressof(v) for v in (instance._event_handling, instance._terminate,
                                                        instance._early_return, instance._last_time))
    name = f"{instance.settings.solver} integration (compiled loop)"
    entry = NativeEntry(version, instance._fmu.component, do_step, name, outputs)
    instance.attach_native(entry, data, keep, lambda: library.ml_me_unregister(ctypes.byref(data)))
