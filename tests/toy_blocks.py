"""Tiny FMUs for schedule tests, built with the project's own FMI glue (tests only).

`ToySource` outputs sin(t) (no inputs); `ToyGain` outputs k * u (direct feedthrough);
`ToyDelay` outputs the input it had at the start of the step (no feedthrough);
`ToyVendorPlant` is the manipulator with a vendor's names and units (theta [deg], tau).
Each script has a unique module name, as every pythonfmu FMU in a process must.
"""
from __future__ import annotations

from pathlib import Path

from fascdf.tools.build.blocks import COMMON_PACKAGE

SOURCES = {
    "toy_source_slave": '''
import math
from fascdf_common.block_glue import VariableSpec
from fascdf_common.fmi2_slave import BlockSlave


class ToySource(BlockSlave):
    output_dependencies = {"y": ()}

    @classmethod
    def variables(cls):
        return [VariableSpec("y", "output", 0.0, "sin(t)", "rad")]

    def do_step(self, current_time, step_size):
        self.values["y"] = math.sin(current_time + step_size)
        return True
''',
    "toy_gain_slave": '''
from fascdf_common.block_glue import VariableSpec
from fascdf_common.fmi2_slave import BlockSlave


class ToyGain(BlockSlave):
    output_dependencies = {"y": ("u",)}

    @classmethod
    def variables(cls):
        return [
            VariableSpec("u", "input", 0.0, "input", "rad"),
            VariableSpec("y", "output", 0.0, "k u", "rad"),
            VariableSpec("k", "parameter", 2.0, "gain"),
        ]

    def on_initialization_input(self):
        self.values["y"] = self.values["k"] * self.values["u"]

    def do_step(self, current_time, step_size):
        self.values["y"] = self.values["k"] * self.values["u"]
        return True
''',
    "toy_delay_slave": '''
from fascdf_common.block_glue import VariableSpec
from fascdf_common.fmi2_slave import BlockSlave


class ToyDelay(BlockSlave):
    output_dependencies = {"y": ()}

    @classmethod
    def variables(cls):
        return [
            VariableSpec("u", "input", 0.0, "input", "rad"),
            VariableSpec("y", "output", 0.0, "u at the start of the step", "rad"),
        ]

    def do_step(self, current_time, step_size):
        self.values["y"] = self.values["u"]
        return True
''',
    "toy_vendor_plant_slave": '''
import math
from fascdf_common.block_glue import VariableSpec
from fascdf_common.fmi2_slave import BlockSlave
from plant_fmu.manipulator import ManipulatorPlant

DEG = 180.0 / math.pi


class ToyVendorPlant(BlockSlave):
    """The paper's manipulator as a vendor would ship it: other names, degrees."""

    output_dependencies = {"theta": (), "theta_dot": ()}

    @classmethod
    def variables(cls):
        return [
            VariableSpec("tau", "input", 0.0, "joint torque", "N.m"),
            VariableSpec("theta", "output", 0.5 * DEG, "joint angle", "deg"),
            VariableSpec("theta_dot", "output", -0.2 * DEG, "joint speed", "deg/s"),
        ]

    def init_state(self):
        self.plant = ManipulatorPlant()

    def do_step(self, current_time, step_size):
        self.plant.advance(current_time, step_size, self.values["tau"])
        self.values["theta"], self.values["theta_dot"] = self.plant.y * DEG, self.plant.y_dot * DEG
        return True
''',
}


def build_toy_fmus(folder: Path) -> dict[str, Path]:
    """Build the toy FMUs into folder; returns model name -> path."""
    from pythonfmu.builder import FmuBuilder

    folder.mkdir(parents=True, exist_ok=True)
    scripts = folder / "scripts"
    scripts.mkdir(exist_ok=True)
    paths = {}
    for module, source in SOURCES.items():
        script = scripts / f"{module}.py"
        script.write_text(source)
        extra = [COMMON_PACKAGE.parent / "plant_fmu"] if "vendor" in module else []
        paths[module] = Path(FmuBuilder.build_FMU(script, dest=folder, project_files=[COMMON_PACKAGE, *extra]))
    return {p.stem: p for p in paths.values()}
