"""Assemble a scenario into a checked system: interfaces, parameter values, wiring, schedule."""
from __future__ import annotations

import dataclasses
import difflib
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fascdf.errors import UserError
from fascdf.fmi.loader import read_interface
from fascdf.fmi.model import FmuInterface, Variable, model_exchange_side
from fascdf.fmi.model_exchange import SolverSettings
from fascdf.sim.indexes import IndexExpressionError, evaluate, evaluate_array
from fascdf.sim.locations import resolve_fmu_reference
from fascdf.sim.scenario import (
    Connection,
    Scenario,
    check_time_grid,
    split_reference,
)
from fascdf.sim.schedule import Schedule, ScheduleError, build_schedule
from fascdf.sim.solvers import continuous_settings, solver_settings

SETTABLE = ("parameter", "input")


@dataclass(frozen=True)
class System:
    scenario: Scenario
    interfaces: dict[str, FmuInterface]
    parameters: dict[str, dict[str, Any]]      # component -> variable -> typed value
    overrides: dict[str, Any]                 # "component.variable" -> value given with --set
    schedule: Schedule
    steps: int
    step: float
    start_time: float
    stop_time: float
    recorded: list[str]                       # "component.variable" of recorded outputs
    warnings: list[str]
    #: how the master integrates each Model Exchange component (fascdf.sim.solvers)
    solvers: dict[str, SolverSettings] = dataclasses.field(default_factory=dict)
    mode: str = "cosimulation"                 # or "continuous": one solver for all (fascdf.sim.continuous)
    continuous_solver: SolverSettings | None = None


def coerce_value(var: Variable, value: Any, where: str, field: str) -> Any:
    """Check and convert a value to the variable's own type and range."""
    kind = var.type
    text = isinstance(value, str)
    try:
        if kind == "Real":
            if isinstance(value, bool):
                raise ValueError
            result: Any = float(value)
            if not math.isfinite(result):
                raise ValueError
        elif kind in ("Integer", "Enumeration"):
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise ValueError
            result = int(value) if not text else int(value.strip())
        elif kind == "Boolean":
            if text and value.strip().lower() in ("true", "1", "false", "0"):
                result = value.strip().lower() in ("true", "1")
            elif isinstance(value, bool):
                result = value
            else:
                raise ValueError
        else:
            if not isinstance(value, str):
                raise ValueError
            result = value
    except ValueError:
        raise UserError(where, field, f"{value!r} is not a valid {kind} value for {var.name}",
                        f"give a {kind.lower()}") from None
    low = "-inf" if var.minimum is None else f"{var.minimum:g}"
    high = "inf" if var.maximum is None else f"{var.maximum:g}"
    declared = f"the FMU declares {var.name} in [{low}, {high}]"
    if kind in ("Real", "Integer") and var.minimum is not None and result < var.minimum:
        raise UserError(where, field, f"{result:g} is below the minimum {var.minimum:g} of {var.name}",
                        f"give {var.name} >= {var.minimum:g} ({declared})")
    if kind in ("Real", "Integer") and var.maximum is not None and result > var.maximum:
        raise UserError(where, field, f"{result:g} is above the maximum {var.maximum:g} of {var.name}",
                        f"give {var.name} <= {var.maximum:g} ({declared})")
    if var.choices is not None and result not in var.choices:
        raise UserError(where, field, f"{result!r} is not one of the values {var.name} accepts",
                        f"use one of {', '.join(var.choices)}")
    return result



def _variable(interfaces: dict[str, FmuInterface], component: str, variable: str, where: str,
              field: str) -> Variable:
    if component not in interfaces:
        raise UserError(where, field, f"unknown component {component!r}",
                        f"use one of {', '.join(interfaces)}")
    var = interfaces[component].variables.get(variable)
    if var is None:
        raise UserError(where, field, f"{component} has no variable {variable!r}",
                        unknown_variable_fix(interfaces[component], variable))
    return var


def unknown_variable_fix(interface: FmuInterface, variable: str) -> str:
    """The fix for a variable name the FMU does not have: the names closest to it, or the
    names that can be set."""
    names = list(interface.variables)
    close = difflib.get_close_matches(variable, names, n=3, cutoff=0.6)
    if close:
        return f"did you mean {' or '.join(close)}? (all variables: the FMU's modelDescription.xml)"
    settable = [n for n, v in interface.variables.items() if v.causality in SETTABLE]
    shown = ", ".join(settable[:12]) + (", ..." if len(settable) > 12 else "")
    return f"its parameters and inputs are {shown} (all variables: the FMU's modelDescription.xml)"


def a_or_an(word: str) -> str:
    """'an input', 'a calculatedParameter'."""
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


#: at most this share of the machine's memory for the recording buffers
RECORDING_MEMORY_SHARE = 0.5


def check_recording_size(steps: int, interval: int, signals: int, where: str) -> None:
    """The recording buffers (time and every recorded signal, float64) must fit in memory:
    a too small step is one line before anything runs, not a MemoryError after."""
    rows = steps // interval + 1
    needed = rows * (signals + 1) * 8
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return
    if needed > RECORDING_MEMORY_SHARE * total:
        gib = 1024.0 ** 3
        raise UserError(where, "experiment.step", f"{steps} steps with {signals} signals recorded every "
                        f"{interval} step(s) need {needed / gib:.3g} GiB, more than half of this machine's "
                        f"{total / gib:.3g} GiB", "use a larger step, fewer record.signals or a larger record.interval")


def parse_overrides(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        if "=" not in item:
            raise UserError("--set", item, "must be component.variable=value", 'e.g. --set "observer.alpha=3"')
        key, value = item.split("=", 1)
        out[key.strip()] = value.strip()
    return out


def parse_swaps(items: list[str]) -> dict[str, Path]:
    out = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name.strip() or not path.strip():
            raise UserError("--swap", item, "must be COMPONENT=PATH.fmu", "e.g. --swap plant=fmus/ManipulatorC.fmu")
        out[name.strip()] = resolve_fmu_reference(path.strip(), Path.cwd(), "--swap", item)
    return out


def swap_problems(scenario: Scenario, name: str, interface: FmuInterface) -> list[str]:
    """Everything the scenario asks of component `name` that `interface` does not offer."""
    problems = []
    variables = interface.variables
    for key in scenario.components[name].parameters:
        var = variables.get(key)
        if var is None:
            problems.append(f"parameter {key} does not exist")
        elif var.causality not in SETTABLE:
            problems.append(f"{key} is {a_or_an(var.causality)}, not a parameter")
    for c in scenario.connections:
        for end, wanted in ((c.source, "output"), (c.target, "input")):
            if end[0] != name:
                continue
            var = variables.get(end[1])
            if var is None:
                problems.append(f"{wanted} {end[1]} (in {c}) does not exist")
            elif var.causality != wanted:
                problems.append(f"{end[1]} (in {c}) is {a_or_an(var.causality)}, not {a_or_an(wanted)}")
    return problems


def assemble(scenario: Scenario, overrides: dict[str, str] | None = None,
             stop_time: float | None = None, step: float | None = None,
             swaps: dict[str, Path] | None = None, continuous: bool = False) -> System:
    """Read every FMU and check the scenario against them. Raises UserError.

    One pass, each stage handing the next a checked value: the components with their FMUs'
    interfaces (swaps applied and checked) -> typed parameter values -> the wiring and its
    schedule -> the time grid -> what is recorded, read by expressions and bounded.
    swaps replaces components' FMUs (same parameters and connections, checked against the
    new FMU's variables; every misfit is listed). continuous: the continuous mode whatever the
    scenario's [experiment] mode says (`fascdf run --continuous`).
    """
    where = str(scenario.path)
    scenario, interfaces = read_components(scenario, swaps or {})
    parameters, typed_overrides = typed_parameters(scenario, interfaces, overrides or {})
    warnings = _check_connections(scenario.connections, interfaces, where)
    mode = "continuous" if continuous else scenario.mode
    if mode == "continuous":   # an FMU that offers both interfaces takes part with its Model Exchange side
        interfaces = {name: model_exchange_side(i) for name, i in interfaces.items()}
    try:
        schedule = build_schedule(interfaces, scenario.connections)
    except ScheduleError as error:
        raise UserError(where, "connections", str(error)) from None
    start = scenario.start_time
    h = scenario.step if step is None else step
    grid_where = where if stop_time is None and step is None else "--stop-time/--step"
    steps = check_time_grid(start, scenario.stop_time if stop_time is None else stop_time, h, grid_where)
    recorded = _recorded_signals(scenario, interfaces, where)
    check_recording_size(steps, scenario.record_interval, len(recorded), grid_where)
    _check_expressions(scenario, interfaces, recorded, where)
    _check_divergence_bounds(scenario, interfaces, where)
    solvers = solver_settings(scenario, interfaces, h, where)
    together = continuous_settings(scenario, interfaces, h, where, "--continuous" if continuous else
                                   "experiment.mode") if mode == "continuous" else None
    return System(scenario, interfaces, parameters, typed_overrides, schedule, steps, h, start,
                  start + steps * h, recorded, warnings, solvers, mode, together)


def read_components(scenario: Scenario, swaps: dict[str, Path]) -> tuple[Scenario, dict[str, FmuInterface]]:
    """The scenario with its swaps applied, and every component's FMU interface (each swap
    checked against what the scenario asks of that component)."""
    where = str(scenario.path)
    components = dict(scenario.components)
    for name, path in swaps.items():
        if name not in components:
            raise UserError("--swap", name, f"the scenario has no component {name!r}",
                            f"use one of {', '.join(components)}")
        components[name] = dataclasses.replace(components[name], fmu=path)   # its solver settings kept
    scenario = dataclasses.replace(scenario, components=components)
    interfaces = {name: read_interface(c.fmu, "--swap" if name in swaps else where,
                                       f"{name}={c.fmu}" if name in swaps else f"components.{name}.fmu")
                  for name, c in scenario.components.items()}
    for name in swaps:
        problems = swap_problems(scenario, name, interfaces[name])
        if problems:
            raise UserError("--swap", f"{name}={scenario.components[name].fmu.name}",
                            f"{len(problems)} misfit(s): " + "; ".join(problems),
                            "swap in an FMU with the same variable names, or edit the scenario")
    return scenario, interfaces


def typed_parameters(scenario: Scenario, interfaces: dict[str, FmuInterface],
                     overrides: dict[str, str]) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """(component -> variable -> value, "component.variable" -> value of each --set): every
    value of the scenario, then of --set, in its variable's type and declared range."""
    where = str(scenario.path)
    parameters: dict[str, dict[str, Any]] = {name: {} for name in interfaces}
    settings = [(where, f"components.{name}.parameters.{key}", name, key, value)
                for name, component in scenario.components.items() for key, value in component.parameters.items()]
    settings += [("--set", key, *split_reference(key, "--set", key), value) for key, value in overrides.items()]
    typed_overrides: dict[str, Any] = {}
    for origin, field, component, variable, value in settings:
        var = _variable(interfaces, component, variable, origin, field)
        if var.causality not in SETTABLE:
            name = f"{component}.{variable}"
            raise UserError(origin, field, f"{name} is {a_or_an(var.causality)}, it cannot be set",
                            "set parameters or inputs only")
        parameters[component][variable] = coerce_value(var, value, origin, field)
        if origin == "--set":
            typed_overrides[field] = parameters[component][variable]
    return parameters, typed_overrides


def _check_divergence_bounds(scenario: Scenario, interfaces: dict[str, FmuInterface], where: str) -> None:
    for key in scenario.divergence_bounds:
        component, variable = split_reference(key, where, f"divergence.bounds.{key}")
        var = _variable(interfaces, component, variable, where, f"divergence.bounds.{key}")
        if var.causality != "output":
            raise UserError(where, f"divergence.bounds.{key}", f"{key} is not an output (it is a {var.causality})",
                            "bound outputs only")


def _check_expressions(scenario: Scenario, interfaces: dict[str, FmuInterface], recorded: list[str],
                       where: str) -> None:
    """Every index, expectation expression and figure curve parses and reads only recorded
    signals that exist."""
    probe = {name: np.ones(2) for name in recorded}  # checks grammar and names, computes nothing real
    checks = [(f"indexes.{key}", expression, True) for key, expression in scenario.indexes.items()]
    checks += [(f"expect.{e.key}.expression", e.expression, True) for e in scenario.expectations if e.expression]
    checks += [(f"figures[{i}].curves[{j}].expression", curve["expression"], False)
               for i, spec in enumerate(scenario.figure_specs) for j, curve in enumerate(spec["curves"])]
    for field, expression, is_index in checks:
        try:
            if is_index:
                evaluate(expression, probe, 1.0)
            else:
                evaluate_array(expression, probe, 1.0)
        except IndexExpressionError as error:
            if error.missing is None:
                raise UserError(where, field, str(error)) from None
            raise UserError(where, field, *_missing_signal(error.missing, interfaces)) from None


def _missing_signal(name: str, interfaces: dict[str, FmuInterface]) -> tuple[str, str]:
    """Why a signal an expression reads is not there, and the fix."""
    component, _, variable = name.partition(".")
    if component not in interfaces:
        return f"{name}: there is no component {component!r}", f"use one of {', '.join(interfaces)}"
    var = interfaces[component].variables.get(variable)
    if var is None:
        outputs = ", ".join(interfaces[component].outputs()[:12])
        return f"{name} does not exist: {component} has no variable {variable!r}", f"its outputs are {outputs}"
    if var.causality != "output" or var.type != "Real":
        return f"{name} is a {var.type} {var.causality}, not a Real output", "expressions read Real outputs"
    return f"{name} is not recorded", "add it to record.signals"


def _check_connections(connections: list[Connection], interfaces: dict[str, FmuInterface],
                       where: str) -> list[str]:
    targets: dict[tuple[str, str], int] = {}
    for i, c in enumerate(connections):
        field = f"connections[{i}] ({c})"
        src = _variable(interfaces, *c.source, where, field)
        dst = _variable(interfaces, *c.target, where, field)
        if src.causality != "output":
            raise UserError(where, field,
                            f"source {c.source[0]}.{c.source[1]} is {a_or_an(src.causality)}, not an output",
                            "connect an output to an input")
        if dst.causality != "input":
            raise UserError(where, field,
                            f"target {c.target[0]}.{c.target[1]} is {a_or_an(dst.causality)}, not an input",
                            "connect an output to an input")
        if src.type != dst.type:
            raise UserError(where, field, f"type mismatch: {src.type} output to {dst.type} input")
        if src.type != "Real":
            raise UserError(where, field, f"only Real connections are supported, this is {src.type}")
        if c.target in targets:
            raise UserError(where, field, f"input {c.target[0]}.{c.target[1]} is already connected "
                            f"(connections[{targets[c.target]}])", "connect each input once")
        targets[c.target] = i
        if src.unit and dst.unit and src.unit != dst.unit:
            _check_unit_conversion(c, _base_unit(interfaces[c.source[0]], src.unit),
                                   _base_unit(interfaces[c.target[0]], dst.unit), src.unit, dst.unit, where, field)
    warnings = []
    for name, interface in interfaces.items():
        for input_name in interface.inputs():
            if (name, input_name) not in targets:
                warnings.append(f"{where}: input {name}.{input_name} is not connected; it keeps its start value")
    return warnings


#: an explicit scale between two defined units must be their conversion factor to this relative error
SCALE_AGREEMENT = 1e-6
BaseUnit = tuple[tuple[int, ...], float, float]   # (SI exponents kg m s A K mol cd rad, factor, offset)


def _check_unit_conversion(c: Connection, source: BaseUnit | None, target: BaseUnit | None, source_unit: str,
                           target_unit: str, where: str, field: str) -> None:
    """A connection between two different units: the scale must be the conversion the FMUs'
    BaseUnit definitions give (units of another dimension never connect, whatever the scale);
    when a unit is not defined, the scenario's explicit scale is taken as the conversion."""
    ends = f"{c.source[0]}.{c.source[1]} is in {source_unit}, {c.target[0]}.{c.target[1]} in {target_unit}"
    if source is not None and target is not None:
        if source[0] != target[0]:
            raise UserError(where, field, f"incompatible units: {ends}, of different dimensions "
                            f"({_dimension(source[0])} vs {_dimension(target[0])}), which no scale converts",
                            "connect an output of the unit the input expects")
        if source[2] or target[2]:
            raise UserError(where, field, f"unit mismatch: {ends}, with an offset (BaseUnit offset) that a scale "
                            "cannot convert", "connect an output of the unit the input expects")
        factor = source[1] / target[1]
        if not c.scale_given and abs(factor - 1.0) <= SCALE_AGREEMENT:
            return   # two names of the same unit
        if c.scale_given and abs(c.scale - factor) <= SCALE_AGREEMENT * abs(factor):
            return
        given = f"scale = {c.scale:.12g} does not convert them" if c.scale_given else "no scale is given"
        raise UserError(where, field, f"unit mismatch: {ends}; {given}",
                        f"give {{connect = \"{c}\", scale = {factor:.17g}}} (from the FMUs' unit definitions)")
    if not c.scale_given:
        raise UserError(where, field, f"unit mismatch: {ends}",
                        f"give the conversion as {{connect = \"{c}\", scale = FACTOR}} (the FMUs do not define "
                        "both units, so fascdf cannot compute it)")


def _dimension(exponents: tuple[int, ...]) -> str:
    names = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
    text = ".".join(name if e == 1 else f"{name}{e}" for name, e in zip(names, exponents) if e)
    return text or "dimensionless"


def _base_unit(interface: FmuInterface, unit: str) -> BaseUnit | None:
    for definition in interface.model_description.unitDefinitions or []:
        if definition.name == unit and definition.baseUnit is not None:
            b = definition.baseUnit
            exponents = tuple(int(getattr(b, k) or 0) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"))
            return exponents, float(b.factor if b.factor is not None else 1.0), float(b.offset or 0.0)
    return None


def _recorded_signals(scenario: Scenario, interfaces: dict[str, FmuInterface], where: str) -> list[str]:
    recorded: list[str] = []
    for item in scenario.record_signals:
        if item == "*":
            names = [f"{c}.{o}" for c, i in interfaces.items() for o in i.outputs()]
        else:
            component, variable = split_reference(item, where, "record.signals")
            if variable == "*":
                if component not in interfaces:
                    raise UserError(where, "record.signals", f"unknown component {component!r}")
                names = [f"{component}.{o}" for o in interfaces[component].outputs()]
            else:
                var = _variable(interfaces, component, variable, where, "record.signals")
                if var.causality != "output" or var.type != "Real":
                    raise UserError(where, "record.signals", f"{item} is not a Real output", "record Real outputs")
                names = [item]
        recorded.extend(n for n in names if n not in recorded
                        and interfaces[n.split(".", 1)[0]].variables[n.split(".", 1)[1]].type == "Real")
    return recorded


def parameter_rule_error(system: System, component: str, rule: str) -> UserError:
    """A parameter rule an FMU enforced at initialisation (its own words, whole) as bad input,
    naming where the value came from: `--set`, else the scenario's parameter, else the component."""
    names = [token for token in (rule.split(maxsplit=1) or [""])[:1]]
    name = names[0].strip(":,;()") if names else ""
    refused = f"{component} ({system.interfaces[component].path.name}) refused it when initialising: {rule}"
    if name and f"{component}.{name}" in system.overrides:
        return UserError("--set", f"{component}.{name}", refused)
    field = f"components.{component}.parameters"
    if name in system.scenario.components[component].parameters:
        field = f"{field}.{name}"
    return UserError(str(system.scenario.path), field, refused)
