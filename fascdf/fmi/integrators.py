"""The integrators the master runs Model Exchange FMUs with: SUNDIALS CVODE (the library fmpy
ships, through fmpy.sundials' ctypes binding; BDF or Adams) and classical fixed-step RK4.

Both work on a model given as three callbacks on raw double pointers (what the FMU's own
functions take, so no copy is made):

- rhs(t, x, dx): set time and states, write the derivatives;
- indicators(t, x, z): set time and states, write the event indicators;
- completed(t, x) -> enter_event_mode: the states at the end of an integrator step are the
  FMU's (set time and states, fmiCompletedIntegratorStep).

`advance(t_stop)` integrates from the current point towards t_stop and stops early at a zero
of an event indicator (a state event, located by the solver's root finding) or after an
integrator step that asks for Event Mode (a step event); the FMU is left at the point reached.
A callback that raises stops the integration and the exception propagates.
"""
from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from typing import Any

import numpy as np

DoublePointer = Any   # ctypes POINTER(c_double)
Rhs = Callable[[float, DoublePointer, DoublePointer], None]
Completed = Callable[[float, DoublePointer], bool]

#: CVODE's return codes used here (cvode.h)
CV_SUCCESS, CV_TSTOP_RETURN, CV_ROOT_RETURN, CV_ONE_STEP = 0, 1, 2, 2
#: what a root finder locates an RK4 state event to (relative to the step)
RK4_ROOT_TOLERANCE = 1e-12


class IntegratorError(Exception):
    """The solver failed (too much work, repeated error test failures, ...): the reason."""


class Statistics:
    """What an integrator did: internal steps, right-hand-side evaluations, state and step events."""

    def __init__(self) -> None:
        self.steps = 0
        self.rhs_evaluations = 0
        self.state_events = 0
        self.step_events = 0

    def as_dict(self) -> dict[str, int]:
        return {"steps": self.steps, "rhs_evaluations": self.rhs_evaluations,
                "state_events": self.state_events, "step_events": self.step_events}


class Rk4:
    """Classical RK4 with sub-steps of at most `max_substep`, equal within each advance; a
    state event is located in the sub-step where an indicator changes sign by the Illinois
    variant of regula falsi on RK4 from the sub-step's start.

    The states are a ctypes array that the FMU's functions take as they are, and the stage
    arithmetic is on Python floats: for the few states of a block, numpy's per-call cost
    exceeds the arithmetic."""

    def __init__(self, nx: int, nz: int, rhs: Rhs, indicators: Rhs, completed: Completed,
                 max_substep: float) -> None:
        self.nx, self.nz, self.max_substep = nx, nz, max_substep
        self._rhs, self._indicators, self._completed = rhs, indicators, completed
        size = max(nx, 1)
        self.x = (ctypes.c_double * size)()
        self.x_pointer = self.x
        self.t = 0.0
        self._k = [(ctypes.c_double * size)() for _ in range(4)]
        self._stage = (ctypes.c_double * size)()
        self._trial = (ctypes.c_double * size)()
        self._z0, self._z1 = (ctypes.c_double * max(nz, 1))(), (ctypes.c_double * max(nz, 1))()
        self.statistics = Statistics()

    def reset(self, t: float) -> None:
        """Start from time t and the states in self.x (after an event or a new input)."""
        self.t = t
        if self.nz:
            self._indicators(t, self.x, self._z0)

    def _step(self, t: float, x: list[float], h: float, out: Any) -> None:
        """One RK4 step of size h from (t, x) into the ctypes array `out`."""
        k1, k2, k3, k4 = self._k
        stage, rhs, half = self._stage, self._rhs, 0.5 * h
        stage[:] = x
        rhs(t, stage, k1)
        a = k1[:]
        stage[:] = [xi + half * ki for xi, ki in zip(x, a)]
        rhs(t + half, stage, k2)
        b = k2[:]
        stage[:] = [xi + half * ki for xi, ki in zip(x, b)]
        rhs(t + half, stage, k3)
        c = k3[:]
        stage[:] = [xi + h * ki for xi, ki in zip(x, c)]
        rhs(t + h, stage, k4)
        sixth = h / 6.0
        out[:] = [xi + sixth * (ai + 2.0 * bi + 2.0 * ci + di) for xi, ai, bi, ci, di in zip(x, a, b, c, k4[:])]
        self.statistics.rhs_evaluations += 4

    def advance(self, t_stop: float) -> tuple[float, bool, bool]:
        """(time reached, state event, step event); the FMU is left at the time reached."""
        span = t_stop - self.t
        if span <= 0.0:
            return self.t, False, False
        n = max(1, math.ceil(span / self.max_substep * (1.0 - 1e-12)))
        t0, nz, x = self.t, self.nz, self.x
        for i in range(n):
            t_next = t_stop if i == n - 1 else t0 + (i + 1) * (span / n)
            x_start = x[:self.nx]
            t_start = self.t
            self._step(t_start, x_start, t_next - t_start, x)
            self.t = t_next
            self.statistics.steps += 1
            if nz:
                self._indicators(self.t, x, self._z1)
                if any((a > 0.0) != (b > 0.0) for a, b in zip(self._z0[:nz], self._z1[:nz])):
                    self._locate(t_start, x_start)
                    self.statistics.state_events += 1
                    self._completed(self.t, x)
                    return self.t, True, False
                self._z0[:] = self._z1[:]
            if self._completed(self.t, x):
                self.statistics.step_events += 1
                return self.t, False, True
        return self.t, False, False

    def _locate(self, t_start: float, x_start: list[float]) -> None:
        """The first zero crossing in (t_start, self.t]: self.t and self.x put just past it."""
        nz = self.nz
        z_start, z_end = self._z0[:nz], self._z1[:nz]
        index = next(i for i in range(nz) if (z_start[i] > 0.0) != (z_end[i] > 0.0))
        a, b = t_start, self.t
        fa, fb = z_start[index], z_end[index]
        side = 0
        for _ in range(100):
            if b - a <= RK4_ROOT_TOLERANCE * max(1.0, abs(b)):
                break
            c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
            if not a < c < b:
                c = 0.5 * (a + b)
            self._step(t_start, x_start, c - t_start, self._trial)
            self._indicators(c, self._trial, self._z1)
            fc = self._z1[index]
            if (fc > 0.0) == (fa > 0.0):
                a, fa = c, fc
                if side == -1:
                    fb *= 0.5
                side = -1
            else:
                b, fb = c, fc
                if side == 1:
                    fa *= 0.5
                side = 1
        self._step(t_start, x_start, b - t_start, self.x)   # b: on the far side of the crossing
        self.t = b


class Cvode:
    """SUNDIALS CVODE (BDF or Adams, dense linear solver, scalar rtol/atol) stepping one internal
    step at a time (CV_ONE_STEP) up to a stop time, so that every integrator step is reported to
    the FMU and none passes a communication point or a time event."""

    def __init__(self, nx: int, nz: int, rhs: Rhs, indicators: Rhs, completed: Completed,
                 rtol: float, atol: float, method: str = "bdf", max_steps: int = 100_000,
                 native: tuple[int, int, int] | None = None) -> None:
        """native: (right-hand side, root function, user data) addresses of C callbacks to give
        CVODE instead of rhs and indicators (the master's compiled loop, which then calls CVode
        itself: fascdf.sim.native_model_exchange); every other option is the same."""
        from fmpy.sundials import (
            NV_DATA_S,
            SUN_COMM_NULL,
            CVodeCreate,
            CVodeInit,
            CVodeRootInit,
            CVodeSetLinearSolver,
            CVodeSetMaxNumSteps,
            CVodeSetNoInactiveRootWarn,
            CVRhsFn,
            CVRootFn,
            N_VNew_Serial,
            SUNContext,
            SUNContext_Create,
            SUNContext_PushErrHandler,
            SUNDenseMatrix,
            SUNErrHandlerFn,
            SUNLinSol_Dense,
        )
        from fmpy.sundials.cvode import CV_ADAMS, CV_BDF
        from fmpy.sundials.libraries import sundials_cvode

        self.nx, self.nz = nx, nz
        self._completed = completed
        self.statistics = Statistics()
        self._failure: BaseException | None = None
        self._message = ""
        self._context = SUNContext()
        _ok(SUNContext_Create(SUN_COMM_NULL, ctypes.byref(self._context)), "SUNContext_Create")
        self._y = N_VNew_Serial(max(nx, 1), self._context)
        self._y_data = NV_DATA_S(self._y)
        self.x = np.ctypeslib.as_array(self._y_data, (max(nx, 1),))
        self.x[:] = 0.0
        self.x_pointer = self._y_data
        self.t = 0.0
        self._mem = CVodeCreate(CV_BDF if method == "bdf" else CV_ADAMS, self._context)
        statistics, data = self.statistics, NV_DATA_S

        def f(t: float, y: Any, ydot: Any, user_data: Any) -> int:
            try:
                statistics.rhs_evaluations += 1
                if nx:
                    rhs(t, data(y), data(ydot))
                else:
                    data(ydot)[0] = 0.0
                return 0
            except BaseException as error:  # noqa: BLE001 (kept, raised after CVode returns)
                self._failure = error
                return -1

        def g(t: float, y: Any, gout: Any, user_data: Any) -> int:
            try:
                indicators(t, data(y), gout)
                return 0
            except BaseException as error:  # noqa: BLE001
                self._failure = error
                return -1

        def on_error(line: int, function: bytes, file: bytes, message: bytes, code: int, user: Any,
                     context: Any) -> None:
            self._message = (message or b"").decode("utf-8", "replace")

        self._callbacks = (CVRhsFn(f), CVRootFn(g), SUNErrHandlerFn(on_error))
        if native is not None:
            self._callbacks = (CVRhsFn(native[0]), CVRootFn(native[1]), self._callbacks[2])
        _ok(SUNContext_PushErrHandler(self._context, self._callbacks[2], None), "SUNContext_PushErrHandler")
        _ok(CVodeInit(self._mem, self._callbacks[0], 0.0, self._y), "CVodeInit")
        if native is not None:
            user_data = sundials_cvode.CVodeSetUserData
            user_data.argtypes, user_data.restype = [ctypes.c_void_p, ctypes.c_void_p], ctypes.c_int
            _ok(user_data(self._mem, native[2]), "CVodeSetUserData")
        tolerances = sundials_cvode.CVodeSStolerances
        tolerances.argtypes, tolerances.restype = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double], ctypes.c_int
        _ok(tolerances(self._mem, rtol, atol), "CVodeSStolerances")
        if nz:
            _ok(CVodeRootInit(self._mem, nz, self._callbacks[1]), "CVodeRootInit")
        self._matrix = SUNDenseMatrix(max(nx, 1), max(nx, 1), self._context)
        self._solver = SUNLinSol_Dense(self._y, self._matrix, self._context)
        _ok(CVodeSetLinearSolver(self._mem, self._solver, self._matrix), "CVodeSetLinearSolver")
        _ok(CVodeSetMaxNumSteps(self._mem, max_steps), "CVodeSetMaxNumSteps")
        _ok(CVodeSetNoInactiveRootWarn(self._mem), "CVodeSetNoInactiveRootWarn")
        self._stop_time = sundials_cvode.CVodeSetStopTime
        self._stop_time.argtypes, self._stop_time.restype = [ctypes.c_void_p, ctypes.c_double], ctypes.c_int
        self._reinit = sundials_cvode.CVodeReInit
        self._cvode = sundials_cvode.CVode
        self._root_info = sundials_cvode.CVodeGetRootInfo
        self._roots = (ctypes.c_int * max(nz, 1))()
        self._tret = ctypes.c_double(0.0)
        self._free = sundials_cvode.CVodeFree

    def reset(self, t: float) -> None:
        """Restart from time t and the states in self.x (after an event or a new input)."""
        self.t = t
        _ok(self._reinit(self._mem, ctypes.c_double(t), self._y), "CVodeReInit")

    def advance(self, t_stop: float) -> tuple[float, bool, bool]:
        """(time reached, state event, step event); the FMU is left at the time reached."""
        if t_stop <= self.t:
            return self.t, False, False
        _ok(self._stop_time(self._mem, t_stop), "CVodeSetStopTime")
        while True:
            flag = self._cvode(self._mem, ctypes.c_double(t_stop), self._y, ctypes.byref(self._tret), CV_ONE_STEP)
            if self._failure is not None:
                failure, self._failure = self._failure, None
                raise failure
            if flag < 0:
                raise IntegratorError(f"CVODE failed at t = {self._tret.value:.9g} (flag {flag}): {self._message}")
            self.statistics.steps += 1
            self.t = t_stop if flag == CV_TSTOP_RETURN else self._tret.value
            step_event = self._completed(self.t, self._y_data)
            if flag == CV_ROOT_RETURN:
                self.statistics.state_events += 1
                return self.t, True, step_event
            if step_event:
                self.statistics.step_events += 1
                return self.t, False, True
            if flag == CV_TSTOP_RETURN or self.t >= t_stop:
                return self.t, False, False

    def close(self) -> None:
        if self._mem:
            self._free(ctypes.byref(ctypes.c_void_p(self._mem)))
            self._mem = None


def _ok(flag: int, function: str) -> None:
    if flag != CV_SUCCESS:
        raise IntegratorError(f"{function} returned {flag}")
