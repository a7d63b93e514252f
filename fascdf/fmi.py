"""Thin layer over fmpy for FMI 2 Co-Simulation FMUs: interface reading and one instance.

One place (`check`) turns FMI status codes into exceptions; the hot calls go straight to
the ctypes functions with preallocated arrays (fmpy's convenience wrappers allocate on
every call).
"""
from __future__ import annotations

import ctypes
import hashlib
import itertools
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from fascdf.errors import UserError

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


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


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def read_interface(path: Path, where: str, field_name: str) -> FmuInterface:
    """Read an FMU's interface; bad files become UserError naming `where` and `field_name`."""
    import zipfile

    from fmpy import read_model_description

    if not path.is_file():
        raise UserError(where, field_name, f"FMU file {path} does not exist",
                        "run `fascdf build` or fix the path (relative to the scenario file)")
    if not zipfile.is_zipfile(path):
        raise UserError(where, field_name, f"{path} is not an FMU (not a zip archive)", "give a .fmu file")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as error:  # fmpy raises plain Exceptions for a broken description
        raise UserError(where, field_name, f"{path} has no readable modelDescription.xml ({error})",
                        "rebuild or re-export the FMU") from None
    if md.coSimulation is None:
        raise UserError(where, field_name, f"{path} is Model Exchange only",
                        "export the model as an FMI Co-Simulation FMU")
    if md.fmiVersion.startswith("3."):
        from fascdf.fmi3 import interface_from_fmi3
        return interface_from_fmi3(path, md, where, field_name)
    if not md.fmiVersion.startswith("2."):
        raise UserError(where, field_name, f"{path} is FMI {md.fmiVersion}; this master runs FMI 2.0 and 3.0 FMUs",
                        "export the model as FMI 2.0 or 3.0 Co-Simulation")
    variables = {}
    for v in md.modelVariables:
        variables[v.name] = Variable(
            name=v.name, value_reference=v.valueReference, type=v.type, causality=v.causality,
            variability=v.variability, unit=v.unit or (v.declaredType.unit if v.declaredType else None),
            start=v.start, description=v.description or "",
            minimum=_number(v.min), maximum=_number(v.max))
    inputs = tuple(n for n, v in variables.items() if v.causality == "input")
    outputs_deps = _dependencies(md.outputs, inputs)
    initial_deps = _dependencies(md.initialUnknowns, inputs)
    for name in variables:
        if variables[name].causality == "output":
            outputs_deps.setdefault(name, inputs)
            initial_deps.setdefault(name, outputs_deps[name])
    experiment = md.defaultExperiment
    step = _number(experiment.stepSize) if experiment is not None else None
    return FmuInterface(path=path, model_name=md.modelName,
                        model_identifier=md.coSimulation.modelIdentifier, fmi_version=md.fmiVersion,
                        guid=md.guid, variables=variables, output_dependencies=outputs_deps,
                        initial_dependencies=initial_deps, default_step=step,
                        sha256=file_sha256(path), model_description=md)


def _number(value: Any) -> float | None:
    return None if value in (None, "") else float(value)


def _dependencies(unknowns: Sequence[Any], inputs: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    """Input dependencies of each unknown; a missing attribute means 'all inputs' (FMI 2)."""
    table: dict[str, tuple[str, ...]] = {}
    for unknown in unknowns:
        deps = unknown.dependencies
        names = inputs if deps is None else tuple(d.name for d in deps if d.causality == "input")
        table[unknown.variable.name] = names
    return table


class FmiCallError(Exception):
    """An FMI call returned Error or Fatal (or Discard where that ends the run)."""

    def __init__(self, instance: str, function: str, status: int, messages: list[str]) -> None:
        self.instance, self.function, self.status, self.messages = instance, function, status, messages
        detail = f": {messages[-1]}" if messages else ""
        super().__init__(f"{function} returned {STATUS_NAMES[status] if status < 6 else status}{detail}")


#: fmpy's native logger proxy (it formats the variadic message) keeps one logger for the
#: whole process, so every instance gets the same function and is told apart by its
#: componentEnvironment key.
_LOG_SINKS: dict[int, list[str]] = {}
_LOG_KEYS = itertools.count(1)
_LOGGER: list[Any] = []


def _logger_function() -> Any:
    if not _LOGGER:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        def dispatch(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
            text = message.decode("utf-8", "replace") if message else ""
            sink = _LOG_SINKS.get(env if isinstance(env, int) else -1)
            if sink is not None:
                sink.append(f"[{STATUS_NAMES[status] if 0 <= status < 6 else status}] {text}")

        _LOGGER.append(fmi2CallbackLoggerTYPE(dispatch))
    return _LOGGER[0]


def release(instance: Any, on_freed: Callable[[], Any] | None = None) -> None:
    """Terminate and free an instance (FMI 2 or 3), once, and remove its unpacked folder.

    After a Fatal status the standard allows no further call at all, so such an instance
    (with its library and callbacks) is kept alive until the process ends instead.
    """
    if instance.freed:
        return
    instance.freed = True
    if instance.worst_status >= 4:
        _UNFREEABLE.append(instance)
        return
    try:
        instance._fmu.terminate()
    except Exception:
        pass  # terminate is not allowed after an error; freeing still is
    try:
        instance._fmu.freeInstance()
    finally:
        if on_freed is not None:
            on_freed()
        shutil.rmtree(instance.unzip_dir, ignore_errors=True)


#: Instances that returned fmi2Fatal: never called again, never unloaded (see Instance.free).
_UNFREEABLE: list[Any] = []


class InstanceBase:
    """What FMI 2 and FMI 3 instances share: status checking and value references.

    Subclasses set interface, name, messages and worst_status.
    """

    interface: FmuInterface
    name: str
    messages: list[str]
    worst_status: int

    def check(self, function: str, status: int) -> None:
        """The one place where FMI status codes become exceptions."""
        if status > 1:
            self.worst_status = max(self.worst_status, status)
            raise FmiCallError(self.name, function, status, self.messages)

    def vr(self, names: Sequence[str]) -> list[int]:
        return [self.interface.variables[n].value_reference for n in names]


class Instance(InstanceBase):
    """One instantiated FMI 2 Co-Simulation FMU."""

    def __init__(self, interface: FmuInterface, name: str, unpack_root: Path) -> None:
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy.fmi2 import addLoggerProxy, calloc, free

        self.interface = interface
        self.name = name
        self.messages: list[str] = []
        self.unzip_dir = Path(extract(str(interface.path), unzipdir=str(unpack_root / name)))
        self._fmu = FMU2Slave(guid=interface.guid, unzipDirectory=str(self.unzip_dir),
                              modelIdentifier=interface.model_identifier, instanceName=name)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _logger_function()
        self._log_key = next(_LOG_KEYS)
        _LOG_SINKS[self._log_key] = self.messages
        callbacks.componentEnvironment = self._log_key
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(callbacks))
        self._callbacks = callbacks  # keep alive as long as the instance
        try:
            self._fmu.instantiate(callbacks=callbacks, loggingOn=True)
        except Exception:
            raise FmiCallError(name, "fmi2Instantiate", 3, self.messages) from None
        self._component = self._fmu.component
        functions = self._fmu._functions
        self._do_step = functions["fmi2DoStep"]
        self._set_real = functions["fmi2SetReal"]
        self._get_real = functions["fmi2GetReal"]
        self.freed = False
        self.worst_status = 0

    def call(self, function: str, *args: Any) -> None:
        try:
            getattr(self._fmu, function)(*args)
        except Exception as error:
            self.check(function, getattr(error, "status", 3))

    def real_buffers(self, names: Sequence[str]) -> tuple[Any, Any, int]:
        """Preallocated (value references, values) ctypes arrays for a fixed set of Reals."""
        n = len(names)
        vrs = (ctypes.c_uint * n)(*self.vr(names))
        values = (ctypes.c_double * n)()
        return vrs, values, n

    def set_reals(self, vrs: Any, values: Any, n: int) -> None:
        if n:
            status = self._set_real(self._component, vrs, n, values)
            if status > 1:
                self.check("fmi2SetReal", status)

    def get_reals(self, vrs: Any, values: Any, n: int) -> None:
        if n:
            status = self._get_real(self._component, vrs, n, values)
            if status > 1:
                self.check("fmi2GetReal", status)

    def do_step(self, time: float, step: float) -> None:
        status = self._do_step(self._component, time, step, 1)
        if status > 1:
            self.check("fmi2DoStep", status)

    def set_value(self, name: str, value: Any) -> None:
        """Set one parameter or input by name, with the variable's own type."""
        var = self.interface.variables[name]
        setter = {"Real": self._fmu.setReal, "Integer": self._fmu.setInteger,
                  "Enumeration": self._fmu.setInteger, "Boolean": self._fmu.setBoolean,
                  "String": self._fmu.setString}[var.type]
        try:
            setter([var.value_reference], [value])
        except Exception as error:
            self.check(f"fmi2Set{var.type}({name})", getattr(error, "status", 3))

    def get_value(self, name: str) -> Any:
        var = self.interface.variables[name]
        getter = {"Real": self._fmu.getReal, "Integer": self._fmu.getInteger,
                  "Enumeration": self._fmu.getInteger, "Boolean": self._fmu.getBoolean,
                  "String": self._fmu.getString}[var.type]
        return getter([var.value_reference])[0]

    def free(self) -> None:
        release(self, on_freed=lambda: _LOG_SINKS.pop(self._log_key, None))


def open_instance(interface: FmuInterface, name: str, unpack_root: Path) -> Any:
    """Instance (FMI 2.0) or fascdf.fmi3.Instance3 (FMI 3.0) of a component: the same methods."""
    if interface.fmi_version.startswith("3."):
        from fascdf.fmi3 import Instance3
        return Instance3(interface, name, unpack_root)
    return Instance(interface, name, unpack_root)
