"""The version-neutral view of an FMU that the master works with (FMI 2.0 and 3.0)."""
from __future__ import annotations

import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from fascdf.files import file_sha256

#: tool name of fascdf's variable annotations (fascdf_common.block_glue.ANNOTATION_TOOL)
ANNOTATION_TOOL = "fascdf"


STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


def status_name(status: int) -> str:
    """The name of an FMI status code (FMI 2 and 3 number them alike)."""
    return STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)


@dataclass(frozen=True)
class Variable:
    name: str
    value_reference: int
    type: str           # "Real", "Integer", "Boolean", "String", "Enumeration"
    causality: str
    variability: str
    unit: str | None
    start: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    #: FMI `nominal` of a Real (None where the FMU declares none: FMI's default is 1)
    nominal: float | None = None
    #: the values a String accepts, where the FMU declares them (fascdf's `<Choices>` annotation)
    choices: tuple[str, ...] | None = None
    #: FMI 3 only (None for FMI 2): the declared type (Float64, Int32, ...) and, for an element
    #: of an array (name "W[1,2]"), its row-major index in the array at value_reference.
    fmi_type: str | None = field(default=None, repr=False)
    element: int | None = field(default=None, repr=False)


@dataclass(frozen=True)
class FmuInterface:
    """What the master needs from a modelDescription.xml."""

    path: Path
    model_name: str
    model_identifier: str
    fmi_version: str
    guid: str
    variables: dict[str, Variable]
    #: output name -> input names it depends on (step mode); all inputs if undeclared.
    output_dependencies: dict[str, tuple[str, ...]]
    #: output name -> input names it depends on in initialisation mode.
    initial_dependencies: dict[str, tuple[str, ...]]
    default_step: float | None
    sha256: str
    model_description: Any = field(repr=False, compare=False)
    #: "cs" (Co-Simulation) or "me" (Model Exchange only: the master integrates it, fascdf.fmi.model_exchange)
    kind: str = "cs"
    #: an FMU with both interfaces whose Co-Simulation dependencies are fewer (fascdf's annotation):
    #: its Model Exchange side's output dependencies (the ModelStructure's); None: the same
    model_exchange_dependencies: dict[str, tuple[str, ...]] | None = field(default=None, compare=False)

    @property
    def model_exchange(self) -> bool:
        return self.kind == "me"

    def inputs(self) -> list[str]:
        return [n for n, v in self.variables.items() if v.causality == "input"]

    def outputs(self) -> list[str]:
        return [n for n, v in self.variables.items() if v.causality == "output"]


def model_exchange_side(interface: FmuInterface) -> FmuInterface:
    """The Model Exchange side of an FMU that offers both interfaces (its Model Exchange
    modelIdentifier: FMI 2 and 3 may name the binaries differently); the interface itself
    when it has none or is Model Exchange already. One modelDescription holds both: the same
    variables, and the ModelStructure's dependencies (which the Co-Simulation side may narrow
    with fascdf's annotation, `co_simulation_dependencies`)."""
    md = interface.model_description
    if interface.model_exchange or md is None or md.modelExchange is None:
        return interface
    dependencies = interface.model_exchange_dependencies or interface.output_dependencies
    return replace(interface, kind="me", model_identifier=md.modelExchange.modelIdentifier,
                   output_dependencies=dependencies, model_exchange_dependencies=None)


def optional_number(value: Any) -> float | None:
    """A numeric attribute of a model description, None where it is absent."""
    return None if value in (None, "") else float(value)


def _fascdf_annotation(path: Path, tag: str) -> dict[str, tuple[str, ...]]:
    """Variable name -> the words of fascdf's annotation `tag` of that variable (fmpy does not
    read variable annotations): FMI 2 `<Annotations><Tool name="fascdf"><TAG>a b</TAG>`, FMI 3
    `<Annotations><Annotation type="fascdf"><TAG>`. Empty for other FMUs."""
    try:
        with zipfile.ZipFile(path) as archive:
            root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError):
        return {}
    variables = root.find("ModelVariables")
    out: dict[str, tuple[str, ...]] = {}
    for variable in variables if variables is not None else ():
        for tool in variable.findall("Annotations/*"):
            if ANNOTATION_TOOL in (tool.get("name"), tool.get("type")):
                found = tool.find(tag)
                if found is not None:
                    out[variable.get("name")] = tuple((found.text or "").split())
    return out


def declared_choices(path: Path) -> dict[str, tuple[str, ...]]:
    """Variable name -> the values it accepts, from fascdf's `<Choices>` annotation."""
    return {name: words for name, words in _fascdf_annotation(path, "Choices").items() if words}


def co_simulation_dependencies(path: Path) -> dict[str, tuple[str, ...]]:
    """Output name -> the inputs it depends on in Co-Simulation, where fewer than in the one
    ModelStructure that FMI 2 and 3 give both interfaces (fascdf's `<CoSimulationDependencies>`
    annotation of the compiled blocks: the observer's y_dot_hat feeds through from y in Model
    Exchange only, docs/paper-notes.md C7)."""
    return _fascdf_annotation(path, "CoSimulationDependencies")


def complete_dependencies(variables: dict[str, Variable], outputs_deps: dict[str, tuple[str, ...]],
                          initial_deps: dict[str, tuple[str, ...]]) -> None:
    """An output the ModelStructure does not list depends on every input (FMI 2 and 3)."""
    inputs = tuple(n for n, v in variables.items() if v.causality == "input")
    for name, var in variables.items():
        if var.causality == "output":
            outputs_deps.setdefault(name, inputs)
            initial_deps.setdefault(name, outputs_deps[name])


def dependency_table(unknowns: Sequence[Any], variables: dict[str, Variable],
                     keys_of: dict[str, list[str]] | None = None) -> dict[str, tuple[str, ...]]:
    """Input dependencies of each unknown of fmpy's ModelStructure list; a missing attribute
    means 'all inputs'. keys_of maps an FMI 3 array to its element names (each element of an
    array unknown gets the array's dependencies)."""
    inputs = tuple(n for n, v in variables.items() if v.causality == "input")

    def keys(name: str) -> list[str]:
        return keys_of.get(name, []) if keys_of is not None else [name]

    table: dict[str, tuple[str, ...]] = {}
    for unknown in unknowns:
        deps = unknown.dependencies
        names = inputs if deps is None else tuple(
            key for d in deps for key in keys(d.name) if variables[key].causality == "input")
        for key in keys(unknown.variable.name):
            table[key] = names
    return table


def interface_of(path: Path, md: Any, variables: dict[str, Variable],
                 keys_of: dict[str, list[str]] | None = None) -> FmuInterface:
    """The FmuInterface of an FMU whose variables are read (either FMI version): its true
    structure from fmpy's ModelStructure lists, the default step, the file's digest."""
    outputs_deps = dependency_table(md.outputs, variables, keys_of)
    initial_deps = dependency_table(md.initialUnknowns, variables, keys_of)
    # the master exchanges outputs only (a Model Exchange FMU also lists its states and derivatives)
    initial_deps = {n: d for n, d in initial_deps.items() if variables[n].causality == "output"}
    complete_dependencies(variables, outputs_deps, initial_deps)
    experiment = md.defaultExperiment
    step = optional_number(experiment.stepSize) if experiment is not None else None
    kind = "cs" if md.coSimulation is not None else "me"
    identifier = (md.coSimulation if kind == "cs" else md.modelExchange).modelIdentifier
    structure = None
    if kind == "cs" and md.modelExchange is not None:
        declared = co_simulation_dependencies(path)
        if declared:   # the Co-Simulation side's own; the ModelStructure's kept for its Model Exchange side
            structure = dict(outputs_deps)

            def keys(name: str) -> list[str]:
                return keys_of.get(name, []) if keys_of is not None else [name]

            for name, inputs in declared.items():
                for key in keys(name):
                    outputs_deps[key] = tuple(k for i in inputs for k in keys(i) if k in variables)
    return FmuInterface(path=path, model_name=md.modelName, kind=kind,
                        model_identifier=identifier, fmi_version=md.fmiVersion,
                        guid=md.guid, variables=variables, output_dependencies=outputs_deps,
                        initial_dependencies=initial_deps, default_step=step,
                        sha256=file_sha256(path), model_description=md,
                        model_exchange_dependencies=structure)
