"""FMI 2 Co-Simulation slave `Manipulator`: a thin wrapper of plant_fmu.manipulator."""
from __future__ import annotations

import math
from typing import Any

from fascdf_common.fmi_slave import BlockSlave, ParameterError, VariableSpec
from fascdf_common.manipulator_interface import (
    disturbance_model_parameters,
    initial_plant_outputs,
    physical_parameters,
    read_disturbance_order,
    read_physical_parameters,
)
from plant_fmu.manipulator import D2_SHAPES, DEFAULT_MAX_SUBSTEP, BoundedDisturbance, ManipulatorPlant


class Manipulator(BlockSlave):
    """Single-link manipulator (30) with d1 from the exosystem (16) and a bounded d2."""

    author = "fascdf"
    description = "Single-link robotic manipulator (30) with heterogeneous disturbances d1 (exosystem) and d2 (bounded)"
    output_dependencies = {"y": (), "y_dot": (), "d1": (), "d2": ()}
    initial_dependencies = {"y": ("y0",), "y_dot": ("y_dot0",), "d1": ("q", "S[*]", "mu0[*]"),
                            "d2": ("d2_shape", "d2_amplitude", "d2_frequency")}

    def __init__(self, **kwargs: Any) -> None:
        variables = [
            VariableSpec("u", "input", 0.0, "Control torque, held over the communication step", "N.m"),
            VariableSpec("y", "output", 0.5, "Link angle", "rad"),
            VariableSpec("y_dot", "output", -0.2, "Link angular velocity", "rad/s"),
            VariableSpec("d1", "output", 0.0, "Disturbance d1 = S mu from the exosystem (16)", "rad/s2"),
            VariableSpec("d2", "output", 0.0, "Bounded disturbance d2", "rad/s2"),
            *physical_parameters(),
            VariableSpec("y0", "parameter", 0.5, "Initial link angle y(0)", "rad"),
            VariableSpec("y_dot0", "parameter", -0.2, "Initial angular velocity y'(0)", "rad/s"),
            *disturbance_model_parameters(with_mu0=True),
            VariableSpec("d2_shape", "parameter", "triangle", f"Shape of d2: {', '.join(D2_SHAPES)}"),
            VariableSpec("d2_amplitude", "parameter", 2.0, "Peak value of d2", "rad/s2"),
            VariableSpec("d2_frequency", "parameter", 2.0, "Frequency of d2", "Hz"),
            VariableSpec("max_substep", "parameter", DEFAULT_MAX_SUBSTEP, "Largest internal RK4 sub-step", "s"),
        ]
        super().__init__(variables, **kwargs)
        self.plant: ManipulatorPlant | None = None
        self.start_time = 0.0

    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        self.start_time = start_time

    def configure(self) -> None:
        q = read_disturbance_order(self)
        d2 = BoundedDisturbance(str(self.values["d2_shape"]), self.real("d2_amplitude"), self.real("d2_frequency"))
        try:
            self.plant = ManipulatorPlant(
                read_physical_parameters(self), self.real("y0"), self.real("y_dot0"),
                self.matrix("W", q, q), self.vector("S", q), self.vector("mu0", q), d2,
                self.real("max_substep"), self.start_time)
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self._publish()

    def on_initialization_input(self) -> None:
        # In initialisation mode the outputs follow the parameters as they are set.
        initial_plant_outputs(self.values)

    def _publish(self) -> None:
        plant = self.plant
        self.values["y"] = plant.y
        self.values["y_dot"] = plant.y_dot
        self.values["d1"] = plant.d1
        self.values["d2"] = plant.d2_value

    def do_step(self, current_time: float, step_size: float) -> bool:
        if not self.inputs_finite(current_time):
            return False
        self.plant.advance(current_time, step_size, float(self.values["u"]))
        self._publish()
        if not (math.isfinite(self.plant.y) and math.isfinite(self.plant.y_dot)):
            self.fail(f"state became non-finite at t = {current_time + step_size} (u = {self.values['u']})")
            return False
        return True
