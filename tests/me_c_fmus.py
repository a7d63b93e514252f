"""Small Model Exchange FMUs of our own for the master's ME tests (tests only), compiled from
tests/native/me_shell.c around a model header, FMI 2 or FMI 3, with their modelDescription.xml
written here from the model's variable list.

`EVENTS` (tests/native/me_events.h) has every kind of event: a time event, a bouncing ball
(a state event), a step event and, when `terminate_time` is set, a terminateSimulation.
`LATCH` (tests/native/me_latch.h): a discrete state that follows its input at events.
"""
from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from fascdf.tools.build.archive import zip_bytes

NATIVE = Path(__file__).parent / "native"
HEADERS = Path(__file__).resolve().parent.parent / "c" / "include"


@dataclass(frozen=True)
class MeVar:
    name: str
    vr: int
    causality: str                      # input, output, parameter, local
    start: float | None = None
    variability: str = "continuous"
    state: int | None = None            # index of the continuous state this variable is
    depends_on: tuple[str, ...] = ()    # the inputs and states an output depends on
    unit: str | None = None


@dataclass(frozen=True)
class MeModel:
    header: str
    nx: int
    nz: int
    variables: tuple[MeVar, ...]
    der_vr: int                         # value reference of der(state 0); the others follow
    indicator_vr: int
    units: dict[str, tuple[str, float]] = field(default_factory=dict)   # unit -> (BaseUnit attrs, factor)

    def all_variables(self) -> list[MeVar]:
        states = sorted((v for v in self.variables if v.state is not None), key=lambda v: v.state)
        ders = [MeVar(f"der({v.name})", self.der_vr + v.state, "local") for v in states]
        extra = [MeVar("indicator", self.indicator_vr + i, "local") for i in range(self.nz)]
        return [*self.variables, *ders, *extra]


def _param(name: str, vr: int, start: float) -> MeVar:
    return MeVar(name, vr, "parameter", start, "fixed")


EVENTS = MeModel("me_events.h", nx=5, nz=1, der_vr=16, indicator_vr=21, variables=(
    MeVar("u", 1, "input", 0.0),
    MeVar("x", 2, "output", state=0, depends_on=("x",)),
    MeVar("h", 3, "output", state=1, depends_on=("h",)),
    MeVar("v", 4, "output", state=2, depends_on=("v",)),
    MeVar("bounces", 5, "output", variability="discrete"),
    MeVar("c1", 6, "output", state=3, depends_on=("c1",)),
    MeVar("c2", 7, "output", state=4, depends_on=("c2",)),
    MeVar("renormalisations", 8, "output", variability="discrete"),
    MeVar("y", 9, "output", depends_on=("u", "x")),
    _param("t_switch", 10, 0.35), _param("e", 11, 0.7), _param("renorm_tol", 12, 1e-9),
    _param("terminate_time", 13, 1e300), _param("g", 14, 9.81), _param("h0", 15, 1.0),
    _param("fail_time", 22, 1e300), _param("chatter_time", 23, 1e300), _param("nan_time", 24, 1e300)))


LATCH = MeModel("me_latch.h", nx=1, nz=0, der_vr=16, indicator_vr=17, variables=(
    MeVar("u", 1, "input", 0.0),
    MeVar("x", 2, "output", state=0, depends_on=("x",)),
    MeVar("q", 3, "output", variability="discrete"),
    _param("t_switch", 4, 1e300),
    MeVar("updates", 5, "output", variability="discrete")))
"""A latch: q = (t >= t_switch) XOR (u > 0.5) at every event, x' = q (tests/native/me_latch.h)."""

#: the units of VENDOR_ARM (FMI BaseUnit attributes)
VENDOR_UNITS = {"deg": ('rad="1" factor="0.017453292519943295"', 0.017453292519943295),
                "deg/s": ('rad="1" s="-1" factor="0.017453292519943295"', 0.017453292519943295),
                "rad/s2": ('rad="1" s="-2"', 1.0), "N.m": ('kg="1" m="2" s="-2"', 1.0)}

VENDOR_ARM = MeModel("me_vendor_arm.h", nx=4, nz=0, der_vr=16, indicator_vr=21, units=VENDOR_UNITS, variables=(
    MeVar("tau", 1, "input", 0.0, unit="N.m"),
    MeVar("theta", 2, "output", state=0, depends_on=("theta",), unit="deg"),
    MeVar("omega", 3, "output", state=1, depends_on=("omega",), unit="deg/s"),
    MeVar("load", 4, "output", depends_on=("e2",), unit="rad/s2"),
    MeVar("e1", 20, "local", state=2), MeVar("e2", 21, "local", state=3),
    _param("J", 5, 0.03), _param("c", 6, 0.12), _param("m", 7, 0.1), _param("gravity", 8, 9.8),
    _param("L", 9, 0.15), _param("theta0", 10, 28.64788975654116), _param("omega0", 11, -11.459155902616464),
    _param("e1_0", 12, 1.0), _param("e2_0", 13, -1.0), _param("d2_amplitude", 14, 2.0),
    _param("d2_frequency", 15, 2.0)))
"""The paper's manipulator as a vendor's ME-only export (tests/native/me_vendor_arm.h)."""


def _attributes(v: MeVar) -> str:
    text = f'name="{v.name}" valueReference="{v.vr}" causality="{v.causality}" variability="{v.variability}"'
    if v.causality == "output" or (v.causality == "local" and v.start is None):
        text += ' initial="calculated"'   # states too: the FMU computes them at initialisation
    return text


def fmi2_description(model: MeModel, name: str) -> str:
    variables = model.all_variables()
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    states = {v.state: v for v in variables if v.state is not None}
    lines = []
    for v in variables:
        attributes = [f'unit="{v.unit}"'] if v.unit else []
        if v.start is not None:
            attributes.append(f'start="{v.start!r}"')
        if v.name.startswith("der("):
            state = next(s for s in states.values() if f"der({s.name})" == v.name)
            attributes.append(f'derivative="{index[state.name]}"')
        lines.append(f'    <ScalarVariable {_attributes(v)}><Real {" ".join(attributes)}/></ScalarVariable>')
    outputs = [v for v in variables if v.causality == "output"]
    ders = [v for v in variables if v.name.startswith("der(")]

    def unknown(v: MeVar) -> str:
        return f'<Unknown index="{index[v.name]}" dependencies="{" ".join(str(index[d]) for d in v.depends_on)}"/>'

    inputs = {v.name for v in variables if v.causality == "input"}

    def initial_unknown(v: MeVar) -> str:  # at initialisation an output depends on inputs only
        if v.causality != "output":
            return f'<Unknown index="{index[v.name]}"/>'
        deps = " ".join(str(index[d]) for d in v.depends_on if d in inputs)
        return f'<Unknown index="{index[v.name]}" dependencies="{deps}"/>'

    local_states = [v for v in variables if v.causality == "local" and v.state is not None]
    initial = sorted(outputs + local_states + ders, key=lambda v: index[v.name])
    units = "".join(f'<Unit name="{u}"><BaseUnit {base}/></Unit>' for u, (base, _) in model.units.items())
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{{me-{name}}}" numberOfEventIndicators="{model.nz}">
  <ModelExchange modelIdentifier="{name}"/>
  {f"<UnitDefinitions>{units}</UnitDefinitions>" if units else ""}
  <ModelVariables>
{chr(10).join(lines)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>{"".join(unknown(v) for v in outputs)}</Outputs>
    <Derivatives>{"".join(f'<Unknown index="{index[v.name]}"/>' for v in ders)}</Derivatives>
    <InitialUnknowns>{"".join(initial_unknown(v) for v in initial)}</InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def fmi3_description(model: MeModel, name: str) -> str:
    variables = model.all_variables()
    vr_of = {v.name: v.vr for v in variables}
    lines = []
    for v in variables:
        attrs = _attributes(v)
        if v.unit:
            attrs += f' unit="{v.unit}"'
        if v.start is not None:
            attrs += f' start="{v.start!r}"'
        if v.name.startswith("der("):
            attrs += f' derivative="{vr_of[v.name[4:-1]]}"'
        lines.append(f"    <Float64 {attrs}/>")
    outputs = [v for v in variables if v.causality == "output"]
    ders = [v for v in variables if v.name.startswith("der(")]

    def deps(v: MeVar) -> str:
        return " ".join(str(vr_of[d]) for d in v.depends_on)

    def initial_deps(v: MeVar) -> str:  # at initialisation an output depends on inputs only
        return " ".join(str(vr_of[d]) for d in v.depends_on if d in inputs)

    structure = [f'<Output valueReference="{v.vr}" dependencies="{deps(v)}"/>' for v in outputs]
    structure += [f'<ContinuousStateDerivative valueReference="{v.vr}"/>' for v in ders]
    inputs = {v.name for v in variables if v.causality == "input"}
    structure += [f'<InitialUnknown valueReference="{v.vr}" dependencies="{initial_deps(v)}"/>' for v in outputs]
    structure += [f'<InitialUnknown valueReference="{v.vr}"/>' for v in variables
                  if v.causality == "local" and v.state is not None]
    structure += [f'<InitialUnknown valueReference="{v.vr}"/>' for v in ders]
    structure += [f'<EventIndicator valueReference="{model.indicator_vr + i}"/>' for i in range(model.nz)]
    units = "".join(f'<Unit name="{u}"><BaseUnit {base}/></Unit>' for u, (base, _) in model.units.items())
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{name}" instantiationToken="{{me-{name}}}">
  <ModelExchange modelIdentifier="{name}"/>
  {f"<UnitDefinitions>{units}</UnitDefinitions>" if units else ""}
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
{chr(10).join(lines)}
  </ModelVariables>
  <ModelStructure>
    {"".join(structure)}
  </ModelStructure>
</fmiModelDescription>
"""


def build_me_fmu(folder: Path, model: MeModel, version: int, name: str, omit_derivatives: bool = False) -> Path:
    """Compile tests/native/me_shell.c around `model` as FMI `version` (2 or 3) into folder/name.fmu.
    omit_derivatives leaves out fmi2GetDerivatives / fmi3GetContinuousStateDerivatives (a broken FMU)."""
    compiler = shutil.which("cc")
    if compiler is None:
        raise RuntimeError("no C compiler (cc)")
    folder.mkdir(parents=True, exist_ok=True)
    library = folder / f"{name}.so"
    command = [compiler, "-O2", "-fPIC", "-shared", "-std=c99", "-Wall", "-Wextra", "-Werror",
               "-fvisibility=hidden", f"-DME_FMI={version}", f'-DME_MODEL="{model.header}"',
               f"-I{HEADERS / f'fmi{version}'}", f"-I{NATIVE}", str(NATIVE / "me_shell.c"), "-o", str(library), "-lm"]
    if omit_derivatives:
        command.insert(1, "-DME_OMIT_DERIVATIVES")
    subprocess.run(command, check=True, capture_output=True)
    if version == 3:
        description, platform = fmi3_description(model, name), "x86_64-linux"
    else:
        description, platform = fmi2_description(model, name), "linux64"
    path = folder / f"{name}.fmu"
    path.write_bytes(zip_bytes({"modelDescription.xml": description.encode(),
                                f"binaries/{platform}/{name}.so": library.read_bytes()}))
    library.unlink()
    return path


RAD_PER_DEG = 0.017453292519943295
#: how the paper scenario's plant lines read with VENDOR_ARM's names and units
VENDOR_WIRING = {
    '"plant.y -> observer.y"': f'{{ connect = "plant.theta -> observer.y", scale = {RAD_PER_DEG!r} }}',
    '"plant.y -> controller.y"': f'{{ connect = "plant.theta -> controller.y", scale = {RAD_PER_DEG!r} }}',
    '"controller.u -> plant.u"': '"controller.u -> plant.tau"',
    "plant.y_dot -": f"{RAD_PER_DEG!r} * plant.omega -",
    "plant.d1 -": "plant.load -",
}


def vendor_arm_scenario(paper: Path, vendor: Path, target: Path, settings: str) -> Path:
    """The paper scenario (a copy at `paper`, FMU paths resolved) with its plant replaced by the
    vendor-style ME plant `vendor`, wired with `scale` (deg -> rad), integrated with `settings`
    (the component table's solver lines); the indexes read the vendor's outputs. The [expect]
    table and the figures, which name the paper plant's outputs, are left out."""
    text = paper.read_text()
    start, end = text.index("[components.plant]"), text.index("[components.observer]")
    text = text[:start] + f'[components.plant]\nfmu = "{vendor.as_posix()}"\n{settings}\n\n' + text[end:]
    for old, new in VENDOR_WIRING.items():
        assert old in text, old
        text = text.replace(old, new)
    target.write_text(text[:text.index("[expect]")])
    return target
