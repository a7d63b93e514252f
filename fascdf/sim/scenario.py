"""Scenario files (TOML): components, parameters, wiring, experiment, recording, indexes.

A scenario is data. A case file can extend a base and give only what differs:

    extends = "paper_sim_d2.toml"
    name = "paper_exp_case2"
    [components.observer.parameters]
    alpha = 1.5

Example (scenarios/paper_sim_d2.toml):

    [experiment]
    start_time = 0.0
    stop_time = 30.0
    step = 1e-4

    [components.plant]
    fmu = "../fmus/Manipulator.fmu"
    parameters = { d2_shape = "triangle" }

    connections = ["plant.y -> observer.y", ...]

    [record]
    signals = ["*"]        # every output of every component, or names like "plant.y"
    interval = 1           # record every n-th communication point

    [indexes]
    rmse_beta = "rmse(controller.beta)"
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fascdf.errors import UserError

NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
REFERENCE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\.([^\s].*?)\s*$")
CONNECTION = re.compile(r"^\s*(\S+)\s*->\s*(\S+)\s*$")


@dataclass(frozen=True)
class Component:
    name: str
    fmu: Path
    parameters: dict[str, Any]


@dataclass(frozen=True)
class Connection:
    source: tuple[str, str]       # (component, variable)
    target: tuple[str, str]
    scale: float = 1.0

    def __str__(self) -> str:
        return f"{self.source[0]}.{self.source[1]} -> {self.target[0]}.{self.target[1]}"


@dataclass(frozen=True)
class Scenario:
    path: Path
    name: str
    description: str
    components: dict[str, Component]
    connections: list[Connection]
    start_time: float
    stop_time: float
    step: float
    record_signals: list[str]
    record_interval: int
    indexes: dict[str, str]
    figure_specs: list[dict[str, Any]] = field(default_factory=list)


def split_reference(text: str, where: str, field_name: str) -> tuple[str, str]:
    match = REFERENCE.match(text) if isinstance(text, str) else None
    if not match:
        raise UserError(where, field_name, f"{text!r} is not of the form component.variable",
                        "write e.g. plant.y")
    return match.group(1), match.group(2)


def _require(table: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str, field_name: str) -> Any:
    if key not in table:
        raise UserError(where, field_name, "missing", f"add `{key} = ...`")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, kind):
        expected = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise UserError(where, field_name, f"must be {expected}, got {value!r}")
    return value


def _number(table: dict[str, Any], key: str, where: str, section: str) -> float:
    value = float(_require(table, key, (int, float), where, f"{section}.{key}"))
    if not math.isfinite(value):
        raise UserError(where, f"{section}.{key}", f"must be finite, got {value}")
    return value


#: Keys a scenario never takes from the one it extends: each file names and describes itself.
NOT_INHERITED = ("name", "description")


def merge_tables(base: dict[str, Any], case: dict[str, Any]) -> dict[str, Any]:
    """`case` over `base`: tables merge key by key (recursively); anything else, arrays
    included (connections, figures), is replaced whole."""
    merged = dict(base)
    for key, value in case.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = merge_tables(merged[key], value)
        else:
            merged[key] = value
    return merged


def read_scenario_table(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The TOML table of a scenario with its `extends` chain applied.

    `extends = "paper_sim_d2.toml"` names the base scenario (relative to this file); the
    FMU paths of every file are resolved relative to the file that gives them."""
    where = str(path)
    if not path.is_file():
        raise UserError(where, "", "scenario file does not exist", "check the path")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise UserError(where, "", f"not valid TOML ({error})", "fix the syntax") from None
    components = data.get("components")
    if isinstance(components, dict):
        for table in components.values():
            if isinstance(table, dict) and isinstance(table.get("fmu"), str):
                table["fmu"] = str((path.parent / table["fmu"]).resolve())
    base_name = data.pop("extends", None)
    if base_name is None:
        return data
    if not isinstance(base_name, str) or not base_name.strip():
        raise UserError(where, "extends", f"must be the file name of a scenario, got {base_name!r}",
                        'e.g. extends = "paper_sim_d2.toml"')
    base_path = (path.parent / base_name).resolve()
    if base_path in (*chain, path.resolve()):
        cycle = " -> ".join(p.name for p in (*chain, path.resolve(), base_path))
        raise UserError(where, "extends", f"scenarios extend each other in a cycle ({cycle})",
                        "let the base scenario extend nothing")
    if not base_path.is_file():
        raise UserError(where, "extends", f"the base scenario {base_path} does not exist",
                        "give a path relative to this scenario file")
    base = read_scenario_table(base_path, (*chain, path.resolve()))
    for key in NOT_INHERITED:
        base.pop(key, None)
    return merge_tables(base, data)


def load_scenario(path: Path) -> Scenario:
    """Parse and check a scenario file (with the scenario it extends). Every problem is a
    UserError naming the field."""
    where = str(path)
    data = read_scenario_table(path)
    known = {"name", "description", "experiment", "components", "connections", "record", "indexes", "figures"}
    for key in data:
        if key not in known:
            raise UserError(where, key, "unknown section", f"use one of {', '.join(sorted(known | {'extends'}))}")
    experiment = _require(data, "experiment", dict, where, "experiment")
    start = _number(experiment, "start_time", where, "experiment") if "start_time" in experiment else 0.0
    stop = _number(experiment, "stop_time", where, "experiment")
    step = _number(experiment, "step", where, "experiment")
    components_table = _require(data, "components", dict, where, "components")
    if not components_table:
        raise UserError(where, "components", "no components", "add [components.NAME] with fmu = ...")
    components: dict[str, Component] = {}
    for name, table in components_table.items():
        field_name = f"components.{name}"
        if not NAME.match(name):
            raise UserError(where, field_name, "component names must be identifiers", "use letters, digits, _")
        if not isinstance(table, dict):
            raise UserError(where, field_name, "must be a table", f"write [components.{name}] with fmu = ...")
        unknown = set(table) - {"fmu", "parameters"}
        if unknown:
            raise UserError(where, f"{field_name}.{sorted(unknown)[0]}", "unknown key", "use fmu and parameters")
        fmu = _require(table, "fmu", str, where, f"{field_name}.fmu")
        parameters = table.get("parameters", {})
        if not isinstance(parameters, dict):
            raise UserError(where, f"{field_name}.parameters", "must be a table of name = value")
        for key, value in parameters.items():
            if not isinstance(value, (bool, int, float, str)):
                raise UserError(where, f"{field_name}.parameters.{key}",
                                f"must be a number, boolean or string, got {value!r}")
        components[name] = Component(name, (path.parent / fmu).resolve(), dict(parameters))
    connections = []
    for i, item in enumerate(data.get("connections", [])):
        field_name = f"connections[{i}]"
        scale = 1.0
        if isinstance(item, dict):
            text = _require(item, "connect", str, where, f"{field_name}.connect")
            scale = float(item.get("scale", 1.0))
        elif isinstance(item, str):
            text = item
        else:
            raise UserError(where, field_name, f"must be 'a.x -> b.y' or {{connect = ..., scale = ...}}, got {item!r}")
        match = CONNECTION.match(text)
        if not match:
            raise UserError(where, field_name, f"{text!r} is not 'component.output -> component.input'")
        connections.append(Connection(split_reference(match.group(1), where, field_name),
                                      split_reference(match.group(2), where, field_name), scale))
    record = data.get("record", {})
    if not isinstance(record, dict):
        raise UserError(where, "record", "must be a table")
    signals = record.get("signals", ["*"])
    if not (isinstance(signals, list) and all(isinstance(s, str) for s in signals)):
        raise UserError(where, "record.signals", "must be a list of strings", 'e.g. ["*"] or ["plant.y"]')
    interval = record.get("interval", 1)
    if isinstance(interval, bool) or not isinstance(interval, int) or interval < 1:
        raise UserError(where, "record.interval", f"must be a whole number >= 1, got {interval!r}")
    indexes = data.get("indexes", {})
    if not (isinstance(indexes, dict) and all(isinstance(v, str) for v in indexes.values())):
        raise UserError(where, "indexes", "must be a table of name = \"expression\"")
    figure_specs = _figures(data.get("figures", []), where)
    return Scenario(path=path, name=str(data.get("name", path.stem)), description=str(data.get("description", "")),
                    components=components, connections=connections, start_time=start, stop_time=stop,
                    step=step, record_signals=signals, record_interval=interval, indexes=dict(indexes),
                    figure_specs=figure_specs)


def _figures(items: Any, where: str) -> list[dict[str, Any]]:
    """[[figures]] tables: file, title, ylabel and curves = [{expression, label}]."""
    if not isinstance(items, list):
        raise UserError(where, "figures", "must be an array of tables ([[figures]])")
    specs = []
    for i, item in enumerate(items):
        field_name = f"figures[{i}]"
        if not isinstance(item, dict):
            raise UserError(where, field_name, "must be a table with file, title, ylabel, curves")
        file = _require(item, "file", str, where, f"{field_name}.file")
        if "/" in file or not file.endswith(".png"):
            raise UserError(where, f"{field_name}.file", f"{file!r} must be a plain name ending in .png")
        curves = _require(item, "curves", list, where, f"{field_name}.curves")
        for j, curve in enumerate(curves):
            if not (isinstance(curve, dict) and isinstance(curve.get("expression"), str)):
                raise UserError(where, f"{field_name}.curves[{j}]", "must be {expression = \"...\", label = \"...\"}")
        specs.append({"file": file, "title": _require(item, "title", str, where, f"{field_name}.title"),
                      "ylabel": _require(item, "ylabel", str, where, f"{field_name}.ylabel"), "curves": curves})
    return specs


def check_time_grid(start: float, stop: float, step: float, where: str) -> int:
    """Number of communication steps; the stop time must be a whole number of steps."""
    if not step > 0.0:
        raise UserError(where, "experiment.step", f"must be > 0, got {step}", "give a positive step, e.g. 1e-4")
    if not stop > start:
        raise UserError(where, "experiment.stop_time", f"stop time {stop} is not after start time {start}",
                        "make stop_time > start_time")
    steps = (stop - start) / step
    count = round(steps)
    if count < 1 or abs(steps - count) > 1e-9 * max(1.0, steps):
        raise UserError(where, "experiment.step", f"{stop - start} s is not a whole number of {step} s steps "
                        f"({steps:.6g})", "choose a step that divides stop_time - start_time")
    return count


def resolve_scenario(text: str) -> Path:
    """A path, or the name of a scenario in ./scenarios (paper_sim_d2 -> scenarios/paper_sim_d2.toml)."""
    path = Path(text)
    if path.is_file():
        return path
    for candidate in (Path("scenarios") / f"{text}.toml", Path("scenarios") / text, path.with_suffix(".toml")):
        if candidate.is_file():
            return candidate
    return path
