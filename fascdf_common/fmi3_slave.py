"""FMI 3 glue shared by the fascdf blocks (pythonfmu3), written once (bundled identically in each FMU).

The FMI 3 version of a block is its FMI 2 block (a `fascdf_common.fmi_slave.BlockSlave`
subclass) seen through this glue: the variable list (`VariableSpec`s, taken from one
instance of the FMI 2 class), the true input-output structure (`output_dependencies`,
`initial_dependencies`, patterns like "W[*]" included), the description and the numerics
all come from the FMI 2 class. Every function the FMI 2 block defines (configure,
on_initialization_input, ...; its do_step becomes `block_step`) and every BlockSlave
helper and lifecycle method that is not FMI 2 I/O (real, matrix, inputs_finite,
enter/exit_initialization_mode, fail, ...) is bound to the FMI 3 class unchanged, so both
FMI versions declare the same variables and compute the same numbers by the same code.

Values live in one dict, `self.values`, keyed by the FMI 2 names (array elements in the
bracket form `W[1,2]`), exactly as in the FMI 2 glue, so the FMI 2 numerics run unchanged.
In the model description a complete run of element specs `B[1..n]` / `B[1..n,1..m]` (same
causality, Real, same unit) becomes ONE FMI 3 Float64 array `B` with `<Dimension>`s whose
getter/setter read and write the elements in row-major order (the FMI 3 serialisation).

What this adds to pythonfmu3's model description: units and `UnitDefinitions`, a
`DefaultExperiment` (0 .. 30 s, 1e-4 s), the independent variable `time`, a complete
`ModelStructure` (`Output`/`InitialUnknown` with `dependencies` as value references), a
reproducible `instantiationToken` (from FASCDF_BUILD_DIGEST) and no generation date.

pythonfmu3 0.3.4 does not pass fmi3EnterInitializationMode's startTime to Python (its C++
wrapper drops it): the blocks initialise for t = 0. If the first fmi3DoStep starts
elsewhere, the block is re-configured there (its state has not advanced yet) and a Warning
is logged; values read in initialisation mode were then computed for t = 0.
"""
from __future__ import annotations

import itertools
import os
import re
import types
import uuid
from dataclasses import dataclass
from typing import Any, ClassVar, Iterable, Mapping
from xml.etree.ElementTree import Element, SubElement

from pythonfmu3 import DefaultExperiment, Fmi3Slave, Fmi3StepResult
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Status, Fmi3Variability
from pythonfmu3.variables import Boolean, Dimension, Float64, Int32, ModelVariable, String

from fascdf_common.fmi_slave import (
    _BASE_UNITS, BlockSlave, ParameterError, VariableSpec, check_dependency_tables, expand_dependencies)
from fascdf_common.native_step import NativeStepMixin

__all__ = ["ArraySpec", "BlockSlave3", "ParameterError", "VariableSpec", "block_variables", "group_arrays"]

_CAUSALITY = {
    "parameter": Fmi3Causality.parameter,
    "calculatedParameter": Fmi3Causality.calculatedParameter,
    "input": Fmi3Causality.input,
    "output": Fmi3Causality.output,
}
_ELEMENT = re.compile(r"^([A-Za-z_]\w*)\[(\d+(?:,\d+)*)\]$")
_TIME = "time"
_OK = Fmi3StepResult()
_DISCARD = Fmi3StepResult(status=Fmi3Status.discard)


@dataclass(frozen=True)
class ArraySpec:
    """An FMI 3 array variable made of element specs (row-major, 1-based FMI 2 names)."""

    name: str
    shape: tuple[int, ...]
    elements: tuple[VariableSpec, ...]
    description: str

    @property
    def causality(self) -> str:
        return self.elements[0].causality

    @property
    def unit(self) -> str | None:
        return self.elements[0].unit

    @property
    def element_names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.elements)


def element_names(base: str, shape: tuple[int, ...]) -> list[str]:
    """Row-major 1-based element names: element_names("W", (2, 2)) -> W[1,1], W[1,2], W[2,1], W[2,2]."""
    return [f"{base}[{','.join(map(str, index))}]"
            for index in itertools.product(*(range(1, n + 1) for n in shape))]


def group_arrays(specs: Iterable[VariableSpec], descriptions: Mapping[str, str] = {}) -> list[VariableSpec | ArraySpec]:  # noqa: B006
    """Fold each complete, consecutive run of Real element specs B[...] into one ArraySpec.

    A run qualifies if its names are exactly element_names(B, shape) in order, and all its
    elements share causality and unit; anything else stays scalar (FMI 2 bracket names).
    The array's description is descriptions[B], else the first element's up to its first comma.
    """
    specs = list(specs)
    out: list[VariableSpec | ArraySpec] = []
    i = 0
    while i < len(specs):
        match = _ELEMENT.match(specs[i].name)
        if match is None:
            out.append(specs[i])
            i += 1
            continue
        base = match.group(1)
        j = i
        indices = []
        while j < len(specs):
            m = _ELEMENT.match(specs[j].name)
            if m is None or m.group(1) != base:
                break
            indices.append(tuple(int(k) for k in m.group(2).split(",")))
            j += 1
        run = specs[i:j]
        rank = len(indices[0])
        shape = tuple(max(index[d] for index in indices) for d in range(rank)) \
            if all(len(index) == rank for index in indices) else ()
        first = run[0]
        if (shape and [s.name for s in run] == element_names(base, shape)
                and all(s.kind is float and s.causality == first.causality and s.unit == first.unit for s in run)):
            out.append(ArraySpec(base, shape, tuple(run), descriptions.get(base, first.description.split(",")[0])))
        else:
            out.extend(run)
        i = j
    return out


_BLOCK_VARIABLES: dict[type, tuple[VariableSpec, ...]] = {}


def block_variables(block: type[BlockSlave]) -> tuple[VariableSpec, ...]:
    """The VariableSpecs an FMI 2 block declares, in its order (taken from one instance of it)."""
    specs = _BLOCK_VARIABLES.get(block)
    if specs is None:
        specs = _BLOCK_VARIABLES[block] = tuple(block(instance_name="fascdf-fmi3-variables").specs.values())
    return specs


class BlockSlave3(NativeStepMixin, Fmi3Slave):
    """Base of the fascdf FMI 3 FMU classes: an FMI 2 block's variables, structure and numerics.

    A subclass sets `fmi2_block`; the block's own functions are then bound to it (its
    do_step as `block_step`, which returns True/False), unless the subclass defines them.
    Its __init__ sets the instance attributes the FMI 2 __init__ sets. The class line must
    name Fmi3Slave for pythonfmu3's loader: `class Manipulator(BlockSlave3, Fmi3Slave):`.
    """

    #: the FMI 2 block (fascdf_common.fmi_slave.BlockSlave subclass) this FMU is the FMI 3 version of.
    fmi2_block: ClassVar[type[BlockSlave]]
    #: array name -> description (default: the first element's description up to its first comma).
    array_descriptions: ClassVar[Mapping[str, str]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        block = cls.__dict__.get("fmi2_block")
        if block is None:
            return
        mro = block.__mro__
        for klass in reversed(mro[:mro.index(BlockSlave)]):  # the block and its bases below BlockSlave
            for name, member in vars(klass).items():
                if name.startswith("__") or not isinstance(member, _BORROWABLE) or name in _FMI2_IO:
                    continue
                target = "block_step" if name == "do_step" else name
                if target not in cls.__dict__:
                    setattr(cls, target, member)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        block = type(self).fmi2_block
        # pythonfmu3 reads these from the instance (its __init__ sets them to None)
        self.author = getattr(block, "author", None)
        self.description = getattr(block, "description", None)
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=1e-4)
        self.output_dependencies: Mapping[str, tuple[str, ...]] = block.output_dependencies
        self.initial_dependencies: Mapping[str, tuple[str, ...]] = block.initial_dependencies
        self.specs: dict[str, VariableSpec] = {}
        self.arrays: dict[str, ArraySpec] = {}
        self.values: dict[str, Any] = {_TIME: 0.0}
        self.in_initialization = False
        self._initialised_for = 0.0   # the start time the block was initialised for (see module doc)
        self._stepped = False
        self._register(Float64(_TIME, causality=Fmi3Causality.independent,
                               variability=Fmi3Variability.continuous, description="Simulation time",
                               unit="s", getter=self._getter_for(_TIME)), settable=False)
        for item in group_arrays(block_variables(block), type(self).array_descriptions):
            if isinstance(item, ArraySpec):
                self._declare_array(item)
            else:
                self._declare(item)

    # -- declaration ------------------------------------------------------------------
    @staticmethod
    def _options(spec: VariableSpec) -> dict[str, Any]:
        options: dict[str, Any] = dict(causality=_CAUSALITY[spec.causality], description=spec.description)
        if spec.causality in ("parameter", "calculatedParameter"):
            options["variability"] = Fmi3Variability.fixed
        elif spec.kind is float:
            options["variability"] = Fmi3Variability.continuous
        else:
            options["variability"] = Fmi3Variability.discrete
        if spec.causality in ("output", "calculatedParameter"):
            options["initial"] = Fmi3Initial.calculated
        return options

    def _register(self, variable: ModelVariable, settable: bool) -> None:
        self.register_variable(variable, nested=False)
        if not settable:  # pythonfmu3 adds a setter when the slave has an attribute of that name
            variable.setter = None

    def _add_spec(self, spec: VariableSpec) -> None:
        if spec.name in self.specs or spec.name == _TIME:
            raise ValueError(f"variable {spec.name} declared twice")
        self.specs[spec.name] = spec
        self.values[spec.name] = spec.start

    def _declare(self, spec: VariableSpec) -> None:
        self._add_spec(spec)
        settable = spec.causality in ("parameter", "input")
        setter = self._setter_for(spec.name) if settable else None
        options = self._options(spec)
        getter = self._getter_for(spec.name)
        if spec.kind is float:
            variable: ModelVariable = Float64(spec.name, unit=spec.unit, getter=getter, setter=setter, **options)
        elif spec.kind is bool:
            variable = Boolean(spec.name, getter=getter, setter=setter, **options)
        elif spec.kind is int:
            variable = Int32(spec.name, getter=getter, setter=setter, **options)
        elif spec.kind is str:
            variable = String(spec.name, getter=getter, setter=setter, **options)
        else:
            raise TypeError(f"{spec.name}: no FMI 3 type for {spec.kind.__name__}")
        self._register(variable, settable)

    def _declare_array(self, array: ArraySpec) -> None:
        if array.name in self.arrays or array.name in self.specs or array.name == _TIME:
            raise ValueError(f"variable {array.name} declared twice")
        for spec in array.elements:
            self._add_spec(spec)
        self.arrays[array.name] = array
        names = array.element_names
        values = self.values
        settable = array.causality in ("parameter", "input")

        def getter() -> list[float]:
            return [values[n] for n in names]

        def setter(new: Any) -> None:
            if not isinstance(new, (list, tuple)):
                new = [new]
            if len(new) != len(names):
                raise ValueError(f"{array.name} takes {len(names)} values, got {len(new)}")
            for n, v in zip(names, new):
                values[n] = v
            if self.in_initialization:
                self.on_initialization_input()

        options = self._options(array.elements[0])
        options["description"] = array.description
        variable = Float64(array.name, unit=array.unit, getter=getter, setter=setter if settable else None,
                           dimensions=[Dimension(start=str(n)) for n in array.shape], **options)
        self._register(variable, settable)

    # -- fast Float64 access (pythonfmu3's generic versions loop over variable objects) ----
    def _float_names(self) -> dict[int, tuple[str, ...]]:
        """value reference -> the value keys it serialises (one for a scalar, the elements of an array)."""
        table = self.__dict__.get("_float_table")
        if table is None:
            table = {}
            for vr, variable in self.vars.items():
                if isinstance(variable, Float64):
                    array = self.arrays.get(variable.name)
                    table[vr] = array.element_names if array is not None else (variable.name,)
            self._float_table = table
        return table

    def get_float64(self, vrs: list[int]) -> list[float]:
        values, table = self.values, self._float_names()
        try:
            return [values[n] for vr in vrs for n in table[vr]]
        except KeyError as error:
            raise TypeError(f"Variable with valueReference={error.args[0]} is not of type Float64!") from None

    def set_float64(self, vrs: list[int], values: list[float]) -> None:
        if not self.in_initialization:
            inputs = self.__dict__.get("_scalar_inputs")
            if inputs is None:
                inputs = self._scalar_inputs = {
                    vr: v.name for vr, v in self.vars.items()
                    if isinstance(v, Float64) and v.name in self.specs and self.specs[v.name].causality == "input"}
            if len(vrs) == len(values):
                store = self.values
                for vr, value in zip(vrs, values):
                    name = inputs.get(vr)
                    if name is None:  # a parameter, an array or not a Float64: the generic path checks it
                        break
                    store[name] = value
                else:
                    return
        super().set_float64(vrs, values)  # through the setters (which update the outputs in initialisation)

    # -- lifecycle (the rest: BlockSlave's own functions, bound below the class) ------------
    def block_step(self, current_time: float, step_size: float) -> bool:
        """The FMI 2 block's do_step: advance, publish the outputs, False on failure."""
        return True

    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        """The FMI 2 block's, if it has one (called by the glue, never by pythonfmu3 0.3.4)."""

    def do_step(self, current_time: float, step_size: float) -> Fmi3StepResult:
        if not self._stepped:
            self._stepped = True
            if abs(current_time - self._initialised_for) > 1e-12 * max(1.0, abs(current_time)):
                self.log(f"{self.modelName}: the first step starts at t = {current_time}, but the block was "
                         f"initialised for t = {self._initialised_for} (pythonfmu3 does not pass the start time "
                         f"of fmi3EnterInitializationMode); re-initialised at t = {current_time}",
                         Fmi3Status.warning)
                self._initialised_for = float(current_time)
                self.setup_experiment(current_time, None, None)
                self.configure()
        ok = self.block_step(current_time, step_size)
        self.values[_TIME] = current_time + step_size
        # False -> Discard, as pythonfmu (FMI 2) does; a Python exception becomes Fatal in both.
        return _OK if ok else _DISCARD

    def log(self, msg: str, status: Any = Fmi3Status.ok, category: str | None = None, debug: bool = False) -> None:
        """pythonfmu3's log; FMI 2 status codes (the borrowed FMI 2 code logs with Fmi2Status) map 1:1."""
        super().log(msg, Fmi3Status(int(status)), category, debug)

    # -- model description ------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] = {}) -> Element:  # noqa: B006 (pythonfmu3's signature)
        # Reproducible builds: the token follows the bundled sources (build_fmi3 sets the
        # digest), the generation date is omitted.
        digest = os.environ.get("FASCDF_BUILD_DIGEST")
        if digest:
            self.guid = uuid.uuid5(uuid.NAMESPACE_URL, f"fascdf-fmi3:{self.modelName}:{digest}")
        root = super().to_xml(model_options)
        root.attrib.pop("generationDateAndTime", None)
        self._exact_float_starts(root)
        self._add_units(root)
        self._write_model_structure(root)
        return root

    def _exact_float_starts(self, root: Element) -> None:
        """Float64 start values in the shortest form that reads back to the same double
        (pythonfmu3 writes 16 significant digits: 9.8 would become 9.800000000000001)."""
        for element in root.find("ModelVariables"):
            if element.tag == "Float64" and element.get("start") is not None:
                vr = int(element.get("valueReference"))
                element.set("start", " ".join(repr(float(v)) for v in self.get_float64([vr])))

    def _add_units(self, root: Element) -> None:
        used = sorted({s.unit for s in self.specs.values() if s.unit} | {"s"})  # "s": time
        unknown = [u for u in used if u not in _BASE_UNITS]
        if unknown:
            raise ValueError(f"no UnitDefinition for {unknown}")
        old = root.find("UnitDefinitions")
        if old is not None:
            root.remove(old)
        unit_definitions = Element("UnitDefinitions")
        for unit in used:
            unit_element = SubElement(unit_definitions, "Unit", name=unit)
            SubElement(unit_element, "BaseUnit", {k: str(v) for k, v in _BASE_UNITS[unit].items()})
        children = list(root)
        position = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
        root.insert(position, unit_definitions)

    def _write_model_structure(self, root: Element) -> None:
        vr_of: dict[str, int] = {}   # every value key (scalar name or array element) -> value reference
        for vr, variable in self.vars.items():
            for key in self._keys_of(variable):
                vr_of[key] = vr
        names = list(self.specs)     # FMI 2 order
        inputs = [n for n in names if self.specs[n].causality == "input"]
        knowns = [n for n in names if self.specs[n].causality in ("input", "parameter")]

        expand = expand_dependencies  # the FMI 2 glue's patterns: only * is special
        check_dependency_tables(self.specs, self.output_dependencies, self.initial_dependencies)

        def dependency_list(deps: Iterable[str]) -> dict[str, str]:
            return {"dependencies": " ".join(str(vr) for vr in sorted({vr_of[d] for d in deps}))}

        old = root.find("ModelStructure")
        root.remove(old)
        structure = SubElement(root, "ModelStructure")
        ordered = sorted(self.vars.items())
        for vr, variable in ordered:
            if variable.causality == Fmi3Causality.output:
                deps = [d for key in self._keys_of(variable)
                        for d in expand(self.output_dependencies.get(key, ()), inputs, key)]
                SubElement(structure, "Output", {"valueReference": str(vr), **dependency_list(deps)})
        for vr, variable in ordered:
            if variable.causality in (Fmi3Causality.output, Fmi3Causality.calculatedParameter):
                deps = [d for key in self._keys_of(variable)
                        for d in expand(self.initial_dependencies.get(key, self.output_dependencies.get(key, ())),
                                        knowns, key)]
                SubElement(structure, "InitialUnknown", {"valueReference": str(vr), **dependency_list(deps)})

    def _keys_of(self, variable: ModelVariable) -> tuple[str, ...]:
        """The value keys a variable serialises: its name, or an array's element names."""
        array = self.arrays.get(variable.name)
        return array.element_names if array is not None else (variable.name,)


#: what is bound from the FMI 2 classes
_BORROWABLE = (types.FunctionType, property, staticmethod, classmethod)
#: FMI 2 I/O (pythonfmu's variable types, value access, XML, logging): never bound, BlockSlave3
#: has its own.
_FMI2_IO = {"_declare", "_names_by_type",
            "get_real", "set_real", "get_integer", "set_integer", "get_boolean", "set_boolean",
            "get_string", "set_string", "to_xml", "_add_units", "_write_model_structure", "log",
            "_get_log_queue", "_get_fmu_state", "_set_fmu_state"}
# Everything else BlockSlave defines (real, matrix, vector, inputs_finite, configure,
# on_initialization_input, enter/exit_initialization_mode, fail, ...) is the FMI 2 glue's
# own function, bound here unless BlockSlave3 defines it.
for _name, _member in vars(BlockSlave).items():
    if not _name.startswith("__") and isinstance(_member, _BORROWABLE) and _name not in _FMI2_IO \
            and _name not in ("do_step", "setup_experiment") and _name not in BlockSlave3.__dict__:
        setattr(BlockSlave3, _name, _member)
del _name, _member
