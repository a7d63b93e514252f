"""FMI 2 Co-Simulation slave `CdfObserver`: a thin wrapper of observer_fmu.cdf_observer."""
from __future__ import annotations

import math
from typing import Any

from fascdf_common.block_glue import ParameterError
from fascdf_common.fmi2_slave import BlockSlave
from fascdf_common.interface_table import TableBlock
from fascdf_common.manipulator_interface import read_disturbance_order, read_physical_parameters
from observer_fmu.cdf_observer import INPUT_HOLDS, ManipulatorObserver, ObserverDesignError, design_observer
from observer_fmu.interface import DESCRIPTION, VARIABLES

_TABLE = {variable.name: variable for variable in VARIABLES}
MU_HAT = tuple(_TABLE["mu_hat"].element_names())
GAINS = tuple(_TABLE["L"].element_names())
ESTIMATES = ("z1_hat", "z2_hat", *MU_HAT, "d1_hat", "y_dot_hat")


class CdfObserver(TableBlock, BlockSlave):
    """CDF observer (33) of the manipulator: estimates z1, z2 = y' + (sigma/a) y, mu and d1."""

    author = "fascdf"
    description = DESCRIPTION
    interface = VARIABLES

    def init_state(self) -> None:
        self.core: ManipulatorObserver | None = None
        self._build: dict[str, Any] = {}

    def _design(self) -> dict[str, Any]:
        """Check the parameters, place the gain, publish L[k]; raises ParameterError."""
        q = read_disturbance_order(self)
        params = read_physical_parameters(self)
        alpha = self.real("alpha")
        hold = str(self.values["input_hold"])
        if hold not in INPUT_HOLDS:
            raise ParameterError(f"input_hold must be one of {', '.join(INPUT_HOLDS)}, got {hold!r}")
        W, S = self.matrix("W", q, q), self.vector("S", q)
        try:
            design = design_observer(2, W, S, alpha=alpha)
        except ObserverDesignError as error:
            raise ParameterError(str(error)) from None
        for k, name in enumerate(GAINS):
            self.values[name] = float(design.L[k]) if k < design.n else 0.0
        return dict(params=params, W=W, S=S, alpha=alpha, input_hold=hold)  # the core places the same L

    def configure(self) -> None:
        self._build = self._design()
        self.core = None  # discretised at the first step, when the step size is known
        self.on_initialization_input()

    def on_initialization_input(self) -> None:
        values = self.values
        for name in ESTIMATES:
            values[name] = 0.0
        a, sigma, y = values["a"], values["sigma"], values["y"]
        values["y_dot_hat"] = -sigma / a * y if a else 0.0
        if self.in_initialization:
            try:
                self._design()
            except ParameterError:
                pass  # reported at exitInitializationMode

    def _core_for(self, step_size: float) -> ManipulatorObserver:
        """The core discretised for step_size (kept for a step size equal to 1e-12 relative)."""
        core = self.core
        if core is None:
            core = self.core = ManipulatorObserver(h=step_size, **self._build)
            core.reset(float(self.values["y"]))
        elif not math.isclose(core.h, step_size, rel_tol=1e-12):
            core.set_sampling_period(step_size)  # a new step size keeps the estimate and the last sample
        return core

    def do_step(self, current_time: float, step_size: float) -> bool:
        if not self.inputs_finite(current_time):
            return False
        values = self.values
        core = self.core
        if core is None or step_size != core.h:
            core = self._core_for(step_size)
        core.step(float(values["y"]), float(values["u"]))
        state = core.state
        values["z1_hat"], values["z2_hat"] = state[0], state[1]
        for name, mu in zip(MU_HAT, state[2:]):
            values[name] = mu
        values["d1_hat"] = core.d1_hat
        values["y_dot_hat"] = core.y_dot_hat
        if not all(map(math.isfinite, state)):
            self.fail(f"estimate became non-finite at t = {current_time + step_size}")
            return False
        return True
