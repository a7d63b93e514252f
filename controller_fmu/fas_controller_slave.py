"""FMI 2 Co-Simulation slave `FasController`: a thin wrapper of controller_fmu.fas_controller."""
from __future__ import annotations

import math

from controller_fmu.fas_controller import FasControlLaw, Reference
from fascdf_common.block_glue import ParameterError, VariableSpec
from fascdf_common.fmi2_slave import BlockSlave
from fascdf_common.manipulator_interface import physical_parameters, read_physical_parameters

OUTPUTS = ("u", "beta", "y_d", "y_d_dot", "y_d_ddot")


class FasController(BlockSlave):
    """FAS tracking law (38) with tau of the corrected (37) and the built-in reference."""

    author = "fascdf"
    description = "Fully-actuated-system control law (36)-(38) with the reference y_d'' + 2 y_d' + y_d = A sin(w t)"
    # u and beta at a communication point are computed from the inputs at that point
    # (a sampled controller without delay); the reference depends on time only.
    output_dependencies = {
        "u": ("y", "z2_hat", "d1_hat"), "beta": ("y",), "y_d": (), "y_d_dot": (), "y_d_ddot": (),
    }
    # at the start time the reference depends on its parameters (y_d(t0), t0 may be > 0)
    initial_dependencies = {
        "u": ("y", "z2_hat", "d1_hat", "r", "a", "sigma", "M", "g", "l", "ref_*"),
        "beta": ("y", "ref_*"), "y_d": ("ref_*",), "y_d_dot": ("ref_*",), "y_d_ddot": ("ref_*",),
    }

    @classmethod
    def variables(cls) -> list[VariableSpec]:
        return [
            VariableSpec("y", "input", 0.0, "Measured link angle", "rad"),
            VariableSpec("z2_hat", "input", 0.0, "Observer estimate of z2 = y' + (sigma/a) y", "rad/s"),
            VariableSpec("d1_hat", "input", 0.0, "Observer estimate of d1", "rad/s2"),
            VariableSpec("u", "output", 0.0, "Control torque (38)", "N.m"),
            VariableSpec("beta", "output", 0.0, "Tracking error y - y_d (34)", "rad"),
            VariableSpec("y_d", "output", 0.0, "Desired trajectory", "rad"),
            VariableSpec("y_d_dot", "output", 0.0, "First derivative of the desired trajectory", "rad/s"),
            VariableSpec("y_d_ddot", "output", 0.0, "Second derivative of the desired trajectory", "rad/s2"),
            VariableSpec("r", "parameter", 12.0, "Controller design parameter r >= 1 (36)", "1/s", minimum=1.0),
            *physical_parameters(),
            VariableSpec("ref_amplitude", "parameter", 1.5, "Amplitude A of the reference filter input", "rad"),
            VariableSpec("ref_omega", "parameter", 0.6, "Frequency w of the reference filter input", "rad/s"),
        ]

    def init_state(self) -> None:
        self.law: FasControlLaw | None = None

    def configure(self) -> None:
        reference = Reference(self.real("ref_amplitude"), self.real("ref_omega"))
        try:
            self.law = FasControlLaw(read_physical_parameters(self), self.real("r"), reference)
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self._publish(self.start_time)

    def on_initialization_input(self) -> None:
        # get-after-set is allowed in initialisation mode: u(0) must follow y(0), the
        # estimates and any parameter just set. Bad parameters are reported at exit.
        try:
            self.configure()
        except ParameterError:
            pass

    def _publish(self, t: float) -> None:
        values = self.values
        # ControlOutput is a tuple in the order of OUTPUTS: u, beta, y_d, y_d_dot, y_d_ddot
        values["u"], values["beta"], values["y_d"], values["y_d_dot"], values["y_d_ddot"] = self.law.control(
            t, float(values["y"]), float(values["z2_hat"]), float(values["d1_hat"]))

    def do_step(self, current_time: float, step_size: float) -> bool:
        if not self.inputs_finite(current_time):
            return False
        # The inputs set before this step are the samples at its end (the master exchanges
        # them after the plant and observer stepped), so u is the control at t + h.
        self._publish(current_time + step_size)
        if not math.isfinite(self.values["u"]):
            self.fail(f"control became non-finite at t = {current_time + step_size}")
            return False
        return True
