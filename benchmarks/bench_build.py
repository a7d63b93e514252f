"""Building what the benchmark runs: FMUs, SSP, container FMU, a do-nothing FMU."""
from __future__ import annotations

import copy
import os
import shutil
import sys
from pathlib import Path
from typing import Any

from bench_common import CONNECTIONS, FMU_FILES, STEP, assemble_system


def build_fmus(out_dir: Path) -> list[Path]:
    from fascdf.tools.build.pythonfmu2 import build_all

    saved = os.environ.get("FASCDF_BUILD_DIGEST")
    try:
        return [Path(p) for p in build_all(out_dir)]
    finally:  # build_block leaves the digest in os.environ; the children should not see it
        if saved is None:
            os.environ.pop("FASCDF_BUILD_DIGEST", None)
        else:
            os.environ["FASCDF_BUILD_DIGEST"] = saved


def build_ssp(fmu_dir: Path, stop_time: float, out: Path) -> Path:
    from fascdf.tools.ssp import export_ssp

    return export_ssp(assemble_system(fmu_dir, stop_time, STEP), out)


def parameters_not_at_defaults(fmu_dir: Path, stop_time: float) -> list[str]:
    """Scenario parameter values that differ from the FMU's start value ("plant.y0 = ...")."""
    system = assemble_system(fmu_dir, stop_time, STEP)
    out = []
    for component, values in system.parameters.items():
        variables = system.interfaces[component].variables
        for name, value in values.items():
            start = variables[name].start
            try:
                same = float(start) == float(value) if not isinstance(value, str) else str(start) == value
            except (TypeError, ValueError):
                same = str(start) == str(value)
            if not same:
                out.append(f"{component}.{name} = {value!r} (default {start!r})")
    return out


def build_container(fmu_dir: Path, stop_time: float, work: Path, outputs: list[str],
                    fmi3_connection_types: bool) -> Path:
    """fmpy's container FMU of the three FMUs with the scenario's six connections.

    fmi3_connection_types: give the connections' variables the type name "Float64". fmpy
    0.3.32's write_configuration translates a container *variable*'s FMI 2 type "Real" to
    the "Float64" its (Rust) container binary expects, but writes a *connection*'s type
    verbatim from the component's model description, so every FMI 2 Real connection ends
    up as "Real" in container.json and the binary refuses the configuration at
    fmi2Instantiate. Passing copies of the variables typed "Float64" works around that.
    """
    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable

    system = assemble_system(fmu_dir, stop_time, STEP)
    wired = [(f"{c.source[0]}.{c.source[1]}", f"{c.target[0]}.{c.target[1]}") for c in system.scenario.connections]
    if sorted(wired) != sorted(CONNECTIONS) or any(c.scale != 1.0 for c in system.scenario.connections):
        raise RuntimeError(f"the scenario's connections changed: {wired}")
    components: dict[str, Any] = {}
    variables: dict[str, dict[str, Any]] = {}
    for name, file in FMU_FILES.items():
        md = read_model_description(str(fmu_dir / file))
        variables[name] = {v.name: v for v in md.modelVariables}
        components[name] = Component(name=name, filename=fmu_dir / file, modelDescription=md)

    def connector(reference: str) -> Any:
        component, variable = reference.split(".", 1)
        var = variables[component][variable]
        if fmi3_connection_types:
            var = copy.copy(var)
            var.type = "Float64"
        return var

    connections = [Connection(components[s.split(".")[0]], [connector(s)], components[t.split(".")[0]], [connector(t)])
                   for s, t in CONNECTIONS]
    model_variables = [ModelVariable(type="Real", variability="continuous", causality="independent", name="time")]
    mappings: dict[Any, list] = {}
    for reference in outputs:
        component, variable = reference.split(".", 1)
        exposed = ModelVariable(type="Real", variability="continuous", causality="output", initial="calculated",
                                name=reference)
        model_variables.append(exposed)
        mappings[exposed] = [(components[component], variables[component][variable])]
    description = ModelDescription(
        fmiVersion="2.0", modelName="PaperSimD2Container",
        instantiationToken="{8c4e810f-3df3-4a00-8276-176fa3c9f000}",
        description="paper_sim_d2: plant, observer, controller in fmpy's container FMU",
        defaultExperiment=DefaultExperiment(startTime="0", stopTime=repr(stop_time), stepSize=repr(STEP)),
        coSimulation=CoSimulation(fixedInternalStepSize=STEP),
        modelVariables=model_variables)
    configuration = Configuration(parallelDoStep=False, modelDescription=description,
                                  components=list(components.values()), connections=connections,
                                  variableMappings=mappings)
    tag = "float64" if fmi3_connection_types else "as_is"
    unzip_dir = work / f"container_{tag}"
    unzip_dir.mkdir(parents=True, exist_ok=True)  # create_container_fmu removes and recreates it
    target = work / f"Container_{tag}.fmu"
    create_container_fmu(configuration, unzip_dir, target)
    shutil.rmtree(unzip_dir, ignore_errors=True)
    return target


TRIVIAL_SLAVE = '''
from fascdf_common.block_glue import VariableSpec
from fascdf_common.fmi2_slave import BlockSlave

INPUTS = [f"i{k}" for k in range(1, 4)]
OUTPUTS = [f"o{k}" for k in range(1, 9)]


class BenchNull(BlockSlave):
    """A block that does nothing: its calls cost what the FMI layer costs."""

    output_dependencies = {name: () for name in OUTPUTS}

    @classmethod
    def variables(cls):
        return [*(VariableSpec(n, "input", 0.0, "input") for n in INPUTS),
                *(VariableSpec(n, "output", 0.0, "output") for n in OUTPUTS)]

    def do_step(self, current_time, step_size):
        return True
'''


def build_trivial_fmu(work: Path, runtime: str | None = None) -> tuple[Path, Path]:
    """work/BenchNull.fmu, a do-nothing pythonfmu FMU with our glue (3 inputs, 8 outputs), with
    the native library of `runtime` (default: fascdf build's); returns (fmu, script)."""
    from pythonfmu.builder import FmuBuilder

    from fascdf.files import atomic_write
    from fascdf.tools.build.archive import archive_entries, zip_bytes
    from fascdf.tools.build.blocks import COMMON_PACKAGE
    from fascdf.tools.build.runtime import DEFAULT_RUNTIME, put_runtime

    scripts = work / "trivial"
    scripts.mkdir(parents=True, exist_ok=True)
    script = scripts / "bench_null_slave.py"
    script.write_text(TRIVIAL_SLAVE)
    fmu = Path(FmuBuilder.build_FMU(script, dest=work, project_files=[COMMON_PACKAGE]))
    sys.modules.pop("bench_null_slave", None)
    # by default the binary the blocks carry (fascdf build's), so "FMI call overhead" is what they pay
    atomic_write(fmu, zip_bytes(put_runtime(archive_entries(fmu), 2, runtime or DEFAULT_RUNTIME)))
    return fmu, script
