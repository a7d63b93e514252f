"""FMI 2 glue shared by the fascdf blocks, written once (bundled identically in each FMU).

A block declares its variables as data (`VariableSpec`) and its true input-output
structure (`output_dependencies`); this module registers them with pythonfmu, adds
units, `UnitDefinitions`, a `DefaultExperiment` and a complete `ModelStructure`
(`Outputs` with `dependencies`, `InitialUnknowns`) to the model description, which
pythonfmu alone leaves out. Values live in one dict, `self.values`, keyed by the FMI
variable name (array elements use the FMI 2 bracket form, `W[1,2]`).

Configuration errors: a block raises `ParameterError` from `configure()`; the glue logs
the message with status Error and re-raises, so the importer gets fmi2Error at
initialisation with a message that says what is wrong.
"""
from __future__ import annotations

import math
import re
import os
import uuid
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Iterable, Mapping
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Integer, Real, ScalarVariable, String

from fascdf_common.native_step import NativeStepMixin


class ParameterError(ValueError):
    """A parameter value the block cannot run with; the message names it and the fix."""


@dataclass(frozen=True)
class VariableSpec:
    """One FMI variable of a block, as data."""

    name: str
    causality: str            # "parameter", "calculatedParameter", "input" or "output"
    start: float | int | str
    description: str
    unit: str | None = None

    @property
    def kind(self) -> type:
        return type(self.start)


def array_names(base: str, shape: tuple[int, ...]) -> list[str]:
    """FMI 2 structured names, 1-based: array_names("W", (2, 2)) -> W[1,1], W[1,2], ..."""
    if len(shape) == 1:
        return [f"{base}[{i}]" for i in range(1, shape[0] + 1)]
    return [f"{base}[{i},{j}]" for i in range(1, shape[0] + 1) for j in range(1, shape[1] + 1)]


_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "calculatedParameter": Fmi2Causality.calculatedParameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
}

#: FMI 2 UnitDefinitions: SI base-unit exponents (kg, m, s, rad) of every unit we use.
_BASE_UNITS: dict[str, dict[str, int | float]] = {
    "rad": {"rad": 1},
    "deg": {"rad": 1, "factor": 0.017453292519943295},
    "deg/s": {"rad": 1, "s": -1, "factor": 0.017453292519943295},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "m/s2": {"m": 1, "s": -2},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "1/s": {"s": -1},
}


def expand_dependencies(deps: Iterable[str], allowed: list[str], owner: str) -> list[str]:
    """Names in `allowed` matched by the patterns in deps (only * is special: W[*])."""
    out: list[str] = []
    for pattern in deps:
        regex = re.compile(re.escape(pattern).replace(r"\*", ".*") + "$")
        matched = [n for n in allowed if regex.match(n)]
        if not matched:
            raise ValueError(f"{owner} depends on {pattern!r}, which matches no allowed variable")
        out.extend(m for m in matched if m not in out)
    return out


def check_dependency_tables(specs: Mapping[str, VariableSpec], output_dependencies: Mapping[str, Any],
                            initial_dependencies: Mapping[str, Any]) -> None:
    """A block's dependency tables name only its outputs (and calculated parameters)."""
    for output in output_dependencies:
        if specs.get(output) is None or specs[output].causality != "output":
            raise ValueError(f"output_dependencies names {output}, which is not an output")
    for unknown in initial_dependencies:
        if specs.get(unknown) is None or specs[unknown].causality not in ("output", "calculatedParameter"):
            raise ValueError(f"initial_dependencies names {unknown}, which is not an initial unknown")


class BlockSlave(NativeStepMixin, Fmi2Slave):
    """Base of the fascdf FMU classes: declarative variables, true model structure."""

    #: output name -> input names it depends on at the same instant (step mode).
    output_dependencies: ClassVar[Mapping[str, tuple[str, ...]]] = {}
    #: output or calculated parameter -> the inputs and parameters (initial = exact) it depends
    #: on in initialisation mode; names may be patterns ("W[*]"). Unlisted outputs default to
    #: their step-mode input dependencies.
    initial_dependencies: ClassVar[Mapping[str, tuple[str, ...]]] = {}
    #: DefaultExperiment of the paper's simulation (Section 5.1).
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=1e-4)

    def __init__(self, variables: Iterable[VariableSpec], **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.specs: dict[str, VariableSpec] = {}
        self.values: dict[str, Any] = {}
        self.in_initialization = False
        for spec in variables:
            self._declare(spec)

    # -- declaration ------------------------------------------------------------------
    def _declare(self, spec: VariableSpec) -> None:
        if spec.name in self.specs:
            raise ValueError(f"variable {spec.name} declared twice")
        self.specs[spec.name] = spec
        self.values[spec.name] = spec.start
        causality = _CAUSALITY[spec.causality]
        options: dict[str, Any] = dict(causality=causality, description=spec.description)
        if spec.causality in ("parameter", "calculatedParameter"):
            options["variability"] = Fmi2Variability.fixed
        elif spec.kind is float:
            options["variability"] = Fmi2Variability.continuous
        else:
            options["variability"] = Fmi2Variability.discrete
        if spec.causality in ("output", "calculatedParameter"):
            options["initial"] = Fmi2Initial.calculated
        name = spec.name
        getter = self._getter_for(name)
        setter: Callable[[Any], None] | None = None
        if spec.causality in ("parameter", "input"):
            setter = self._setter_for(name)
        variable_class = {float: Real, int: Integer, str: String}[spec.kind]
        variable: ScalarVariable = variable_class(name, getter=getter, setter=setter, **options)
        self.register_variable(variable, nested=False)

    def _getter_for(self, name: str) -> Callable[[], Any]:
        values = self.values
        return lambda: values[name]

    def _setter_for(self, name: str) -> Callable[[Any], None]:
        values = self.values

        def setter(value: Any) -> None:
            values[name] = value
            if self.in_initialization:
                self.on_initialization_input()
        return setter

    # -- fast value access (pythonfmu's generic versions loop over variable objects) -------
    def _names_by_type(self, kind: type) -> dict[int, str]:
        cache = self.__dict__.setdefault("_vr_names", {})
        table = cache.get(kind)
        if table is None:
            table = {v.value_reference: v.name for v in self.vars.values()
                     if self.specs[v.name].kind is kind}
            cache[kind] = table
        return table

    def get_real(self, vrs: list[int]) -> list[float]:
        values, names = self.values, self._names_by_type(float)
        try:
            return [values[names[vr]] for vr in vrs]
        except KeyError as error:
            raise TypeError(f"Variable with valueReference={error.args[0]} is not of type Real!") from None

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        if self.in_initialization:
            super().set_real(vrs, values)  # through the setters, which update the outputs
            return
        inputs = self.__dict__.get("_real_inputs")
        if inputs is None:
            inputs = self._real_inputs = {vr: name for vr, name in self._names_by_type(float).items()
                                          if self.specs[name].causality == "input"}
        store = self.values
        for vr, value in zip(vrs, values):
            name = inputs.get(vr)
            if name is None:  # a parameter, or not a Real: the generic path checks it
                super().set_real(vrs, values)
                return
            store[name] = value

    # -- lifecycle hooks for blocks ---------------------------------------------------------
    def configure(self) -> None:
        """Validate parameters and build the numerical core; raise ParameterError."""

    def on_initialization_input(self) -> None:
        """Recompute outputs after an input or parameter changed in initialisation mode."""

    def enter_initialization_mode(self) -> None:
        # values read in initialisation mode follow the parameters set before it
        self.in_initialization = True
        self.on_initialization_input()

    def inputs_finite(self, time: float) -> bool:
        """Check the inputs before a step; a non-finite one is logged and the step refused."""
        names = self.__dict__.get("_float_inputs")
        if names is None:
            names = self._float_inputs = [n for n, s in self.specs.items()
                                          if s.causality == "input" and s.kind is float]
        values = self.values
        for name in names:
            if not math.isfinite(values[name]):
                self.fail(f"input {name} is non-finite ({values[name]}) at t = {time}")
                return False
        return True

    def exit_initialization_mode(self) -> None:
        try:
            self.configure()
        except (ParameterError, ValueError) as error:
            self.log(f"{self.modelName}: invalid parameters: {error}", Fmi2Status.error)
            raise
        finally:
            self.in_initialization = False

    def fail(self, message: str) -> None:
        """Log an error during stepping; the caller returns False or raises."""
        self.log(f"{self.modelName}: {message}", Fmi2Status.error)

    # -- helpers for blocks -----------------------------------------------------------------
    def real(self, name: str) -> float:
        value = float(self.values[name])
        if not math.isfinite(value):
            raise ParameterError(f"{name} must be finite, got {value}")
        return value

    def matrix(self, base: str, rows: int, cols: int) -> list[list[float]]:
        return [[self.real(f"{base}[{i},{j}]") for j in range(1, cols + 1)] for i in range(1, rows + 1)]

    def vector(self, base: str, size: int) -> list[float]:
        return [self.real(f"{base}[{i}]") for i in range(1, size + 1)]

    # -- model description ------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] = {}) -> Element:  # noqa: B006 (pythonfmu's signature)
        # Reproducible builds: the GUID follows the bundled sources (fascdf build sets the
        # digest), the generation date is omitted.
        digest = os.environ.get("FASCDF_BUILD_DIGEST")
        if digest:
            self.guid = uuid.uuid5(uuid.NAMESPACE_URL, f"fascdf:{self.modelName}:{digest}")
        root = super().to_xml(model_options)
        root.attrib.pop("generationDateAndTime", None)
        self._add_units(root)
        self._write_model_structure(root)
        return root

    def _add_units(self, root: Element) -> None:
        used = sorted({s.unit for s in self.specs.values() if s.unit})
        unknown = [u for u in used if u not in _BASE_UNITS]
        if unknown:
            raise ValueError(f"no UnitDefinition for {unknown}")
        if used:
            unit_definitions = Element("UnitDefinitions")
            for unit in used:
                unit_element = SubElement(unit_definitions, "Unit", name=unit)
                SubElement(unit_element, "BaseUnit", {k: str(v) for k, v in _BASE_UNITS[unit].items()})
            children = list(root)
            position = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
            root.insert(position, unit_definitions)
        for scalar in root.find("ModelVariables"):
            spec = self.specs[scalar.get("name")]
            if spec.unit:
                scalar.find("Real").set("unit", spec.unit)

    def _write_model_structure(self, root: Element) -> None:
        names = [v.name for v in self.vars.values()]
        index = {name: i + 1 for i, name in enumerate(names)}  # 1-based, ModelVariables order
        inputs = [n for n in names if self.specs[n].causality == "input"]
        knowns = [n for n in names if self.specs[n].causality in ("input", "parameter")]

        expand = expand_dependencies
        check_dependency_tables(self.specs, self.output_dependencies, self.initial_dependencies)

        def dependency_list(deps: Iterable[str]) -> dict[str, str]:
            return {"dependencies": " ".join(str(index[d]) for d in sorted(deps, key=index.get))}

        old = root.find("ModelStructure")
        root.remove(old)
        structure = SubElement(root, "ModelStructure")
        outputs = [n for n in names if self.specs[n].causality == "output"]
        if outputs:
            node = SubElement(structure, "Outputs")
            for name in outputs:
                attrib = {"index": str(index[name])}
                attrib.update(dependency_list(expand(self.output_dependencies.get(name, ()), inputs, name)))
                SubElement(node, "Unknown", attrib)
        initial = [n for n in names if self.specs[n].causality in ("output", "calculatedParameter")]
        if initial:
            node = SubElement(structure, "InitialUnknowns")
            for name in initial:
                deps = self.initial_dependencies.get(name, self.output_dependencies.get(name, ()))
                attrib = {"index": str(index[name])}
                attrib.update(dependency_list(expand(deps, knowns, name)))
                SubElement(node, "Unknown", attrib)
