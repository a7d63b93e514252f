"""Run FMUs in fmpy, as tests/native/fmi2_host.c and fmi3_host.c run them, and print the outputs.

Run by tests/test_relocatable.py with the python of an environment that has fmpy, numpy and
scipy only (no fascdf, no pytest: this file imports nothing else). Each FMU is extracted into
a fresh temporary folder, instantiated, initialised (start time 0) and stepped STEPS times by
STEP_SIZE (after start values given as FMU#name=value#name=value, set in initialisation mode);
before step k (t = k STEP_SIZE) every scalar Real / Float64 input is set to
0.1 + 0.5 sin(3 t), after it every scalar Real / Float64 output is read. Prints one JSON
object: {"python": "3.12.1", "outputs": {FMU argument: [[outputs after step k] ...]}}. The
temporary folders are removed at the end; with FMPY_RUN_UNPACK_BESIDE=1 each FMU is extracted
into FMU_unpacked beside it instead, and kept (tests/test_relocatable.py looks into it).

usage: python fmpy_run.py STEPS STEP_SIZE FMU[#NAME=VALUE...]...
"""
import json
import math
import os
import platform
import shutil
import sys
import tempfile

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave


def set_starts(fmu, md, fmi3: bool, starts: list) -> None:
    """name=value start values, each with the setter of its variable's type."""
    variables = {v.name: v for v in md.modelVariables}
    for start in starts:
        name, _, text = start.partition("=")
        kind = variables[name].type
        if kind in ("Real", "Float64"):
            setter, value = (fmu.setFloat64 if fmi3 else fmu.setReal), float(text)
        elif kind in ("Integer", "Int32"):
            setter, value = (fmu.setInt32 if fmi3 else fmu.setInteger), int(text)
        else:
            setter, value = fmu.setString, text
        setter([variables[name].valueReference], [value])


def run(argument: str, steps: int, step_size: float) -> list:
    path, *starts = argument.split("#")
    md = read_model_description(path)
    fmi3 = md.fmiVersion.startswith("3")
    real = "Float64" if fmi3 else "Real"
    scalar = [v for v in md.modelVariables if v.type == real and not getattr(v, "dimensions", None)]
    inputs = [v.valueReference for v in scalar if v.causality == "input"]
    outputs = [v.valueReference for v in scalar if v.causality == "output"]
    beside = os.environ.get("FMPY_RUN_UNPACK_BESIDE") == "1"
    folder = extract(path, unzipdir=path[:-4] + "_unpacked" if beside else tempfile.mkdtemp(prefix="fmpy_run_"))
    kind = FMU3Slave if fmi3 else FMU2Slave
    fmu = kind(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
               instanceName=md.modelName)
    fmu.instantiate()
    if fmi3:
        fmu.enterInitializationMode(startTime=0.0)
    else:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    set_starts(fmu, md, fmi3, starts)
    fmu.exitInitializationMode()
    set_values, get_values = (fmu.setFloat64, fmu.getFloat64) if fmi3 else (fmu.setReal, fmu.getReal)
    rows = []
    for k in range(steps):
        t = k * step_size
        if inputs:
            set_values(inputs, [0.1 + 0.5 * math.sin(3.0 * t)] * len(inputs))
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step_size)
        rows.append(list(get_values(outputs)))
    fmu.terminate()
    fmu.freeInstance()
    if not beside:
        shutil.rmtree(folder, ignore_errors=True)  # the library stays loaded; its file may go
    return rows


def main() -> None:
    steps, step_size, arguments = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3:]
    outputs = {argument: run(argument, steps, step_size) for argument in arguments}
    print(json.dumps({"python": platform.python_version(), "outputs": outputs}))


if __name__ == "__main__":
    main()
