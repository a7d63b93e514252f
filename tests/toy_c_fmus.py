"""Tiny compiled FMUs for the master's loop tests (tests only): tests/native/toy_fmu.c.

`Toy2` (FMI 2) and `Toy3` (FMI 3: an array input, Float32 variables) compute y = gain u,
s = sum(u) + integral of w, c = t + h, and fail on request from a given time on (see the
C source). Each build gives its FMU a distinct model identifier, so that several can be
loaded at once.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from fascdf.tools.build.archive import zip_bytes

SOURCE = Path(__file__).parent / "native" / "toy_fmu.c"
HEADERS = Path(__file__).resolve().parent.parent / "c" / "include"

_PARAMETERS = {"gain": (10, "2"), "fault_time": (11, "1e300"), "fault_kind": (12, "0")}


def _parameters(version: int) -> str:
    if version == 3:
        form = '    <Float64 name="{0}" valueReference="{1}" causality="parameter" variability="fixed" start="{2}"/>'
    else:
        form = ('    <ScalarVariable name="{0}" valueReference="{1}" causality="parameter" variability="fixed">'
                '<Real start="{2}"/></ScalarVariable>')
    return "\n".join(form.format(name, vr, start) for name, (vr, start) in _PARAMETERS.items())


FMI3_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{name}" instantiationToken="{{toy3}}">
  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <Float64 name="u" valueReference="1" causality="input" variability="continuous" start="0 0 0">
      <Dimension start="3"/>
    </Float64>
    <Float32 name="w" valueReference="2" causality="input" variability="continuous" start="0"/>
    <Float64 name="y" valueReference="3" causality="output" variability="continuous">
      <Dimension start="3"/>
    </Float64>
    <Float32 name="s" valueReference="4" causality="output" variability="continuous"/>
    <Float64 name="c" valueReference="5" causality="output" variability="continuous"/>
{parameters}
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="3" dependencies="1"/>
    <Output valueReference="4" dependencies="1"/>
    <Output valueReference="5" dependencies=""/>
    <InitialUnknown valueReference="3" dependencies="1"/>
    <InitialUnknown valueReference="4" dependencies="1"/>
    <InitialUnknown valueReference="5" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
"""

FMI2_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{{toy2}}">
  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="w" valueReference="2" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="output" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="s" valueReference="4" causality="output" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="c" valueReference="5" causality="output" variability="continuous"><Real/></ScalarVariable>
{parameters}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3" dependencies="1"/>
      <Unknown index="4" dependencies="1"/>
      <Unknown index="5" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="3" dependencies="1"/>
      <Unknown index="4" dependencies="1"/>
      <Unknown index="5" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def build_toy(folder: Path, version: int, name: str) -> Path:
    """Compile tests/native/toy_fmu.c as FMI `version` (2 or 3) into folder/name.fmu."""
    compiler = shutil.which("cc")
    if compiler is None:
        raise RuntimeError("no C compiler (cc)")
    folder.mkdir(parents=True, exist_ok=True)
    library = folder / f"{name}.so"
    subprocess.run([compiler, "-O2", "-fPIC", "-shared", "-std=c99", "-Wall", "-Wextra", "-Werror",
                    "-fvisibility=hidden", f"-DTOY_FMI={version}", f"-I{HEADERS / f'fmi{version}'}", str(SOURCE),
                    "-o", str(library), "-lm"], check=True, capture_output=True)
    if version == 3:
        description = FMI3_DESCRIPTION.format(name=name, parameters=_parameters(3))
        platform = "x86_64-linux"
    else:
        description = FMI2_DESCRIPTION.format(name=name, parameters=_parameters(2))
        platform = "linux64"
    path = folder / f"{name}.fmu"
    path.write_bytes(zip_bytes({"modelDescription.xml": description.encode(),
                                f"binaries/{platform}/{name}.so": library.read_bytes()}))
    return path
