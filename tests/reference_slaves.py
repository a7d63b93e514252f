"""The FMU classes as they were before the plain-float kernels (tests and benchmarks only).

Subclasses of the live slave classes (same variables, same FMI glue) whose methods that
the kernels changed are today's versions, verbatim from commit 44bde48 except for the
core classes, which are the reference cores of tests/reference_cores.py. They let
benchmarks/core_speed.py time set_real + do_step + get_real before and after in one run.
"""
from __future__ import annotations

import math

from reference_cores import (
    ReferenceBoundedDisturbance,
    ReferenceControlLaw,
    ReferenceObserver,
    ReferencePlant,
    ReferenceTrajectory,
)

from controller_fmu.fas_controller_slave import FasController
from fascdf_common.fmi_slave import ParameterError
from fascdf_common.manipulator_interface import read_disturbance_order, read_physical_parameters
from observer_fmu.cdf_observer_slave import MU_HAT, CdfObserver
from plant_fmu.manipulator_slave import Manipulator


class ReferenceManipulator(Manipulator):
    def configure(self) -> None:
        q = read_disturbance_order(self)
        d2 = ReferenceBoundedDisturbance(str(self.values["d2_shape"]), self.real("d2_amplitude"),
                                         self.real("d2_frequency"))
        try:
            self.plant = ReferencePlant(
                read_physical_parameters(self), self.real("y0"), self.real("y_dot0"),
                self.matrix("W", q, q), self.vector("S", q), self.vector("mu0", q), d2,
                self.real("max_substep"), self.start_time)
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self._publish()

    def _publish(self) -> None:
        plant = self.plant
        self.values["y"] = plant.y
        self.values["y_dot"] = plant.y_dot
        self.values["d1"] = plant.d1
        self.values["d2"] = plant.d2_at(plant.time)


class ReferenceCdfObserver(CdfObserver):
    def _core_for(self, step_size: float) -> ReferenceObserver:
        core = self.core
        if core is None or not math.isclose(core.h, step_size, rel_tol=1e-12):
            fresh = ReferenceObserver(h=step_size, **self._build)
            if core is not None:  # a new step size keeps the estimate and the last sample
                fresh.state, fresh.previous_y, fresh.y_end = core.state, core.previous_y, core.y_end
            else:
                fresh.reset(float(self.values["y"]))
            self.core = core = fresh
        return core

    def do_step(self, current_time: float, step_size: float) -> bool:
        if not self.inputs_finite(current_time):
            return False
        values = self.values
        core = self._core_for(step_size)
        core.step(float(values["y"]), float(values["u"]))
        state = core.state
        values["z1_hat"], values["z2_hat"] = state[0], state[1]
        for name, mu in zip(MU_HAT, state[2:]):
            values[name] = mu
        values["d1_hat"] = core.d1_hat
        values["y_dot_hat"] = core.y_dot_hat
        if not all(math.isfinite(v) for v in state):
            self.fail(f"estimate became non-finite at t = {current_time + step_size}")
            return False
        return True


class ReferenceFasController(FasController):
    def configure(self) -> None:
        reference = ReferenceTrajectory(self.real("ref_amplitude"), self.real("ref_omega"))
        try:
            self.law = ReferenceControlLaw(read_physical_parameters(self), self.real("r"), reference)
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self._publish(self.start_time)

    def _publish(self, t: float) -> None:
        values = self.values
        out = self.law.control(t, float(values["y"]), float(values["z2_hat"]), float(values["d1_hat"]))
        values["u"], values["beta"] = out.u, out.beta
        values["y_d"], values["y_d_dot"], values["y_d_ddot"] = out.y_d, out.y_d_dot, out.y_d_ddot
