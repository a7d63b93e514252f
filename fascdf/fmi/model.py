"""The version-neutral view of an FMU that the master works with (FMI 2.0 and 3.0)."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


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

    def inputs(self) -> list[str]:
        return [n for n, v in self.variables.items() if v.causality == "input"]

    def outputs(self) -> list[str]:
        return [n for n, v in self.variables.items() if v.causality == "output"]


def optional_number(value: Any) -> float | None:
    """A numeric attribute of a model description, None where it is absent."""
    return None if value in (None, "") else float(value)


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
