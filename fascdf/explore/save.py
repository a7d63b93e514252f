""""save" in the explorer: the current parameters as a scenario that `extends` the base one,
and the current run as a normal results folder (what `fascdf run` of that scenario writes)."""
from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any

from fascdf.errors import UserError

BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_key(key: str) -> str:
    return key if BARE_KEY.match(key) else json.dumps(key, ensure_ascii=False)


def toml_value(value: Any) -> str:
    """A parameter value as TOML (a float round-trips exactly: repr)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{value} has no TOML form a scenario takes")
        return repr(value)   # always with "." or an exponent: a TOML float
    return json.dumps(str(value), ensure_ascii=False)   # a TOML basic string (no surrogates: not ASCII-escaped)


def extends_reference(base: Path, target: Path) -> str:
    """The base scenario as `extends` gives it: relative to the saved file (so the pair moves together)."""
    try:
        return Path(os.path.relpath(base.resolve(), target.parent.resolve())).as_posix()
    except ValueError:   # another drive (Windows)
        return base.resolve().as_posix()


def scenario_text(base: Path, target: Path, name: str, overrides: dict[str, Any], fmus: dict[str, Path],
                  experiment: dict[str, float], note: str) -> str:
    """The saved scenario: `extends` the base, and gives only what the explorer changed."""
    lines = [f"# {note}", f"extends = {json.dumps(extends_reference(base, target))}", f"name = {json.dumps(name)}",
             f"description = {json.dumps(note, ensure_ascii=False)}"]
    if experiment:
        lines += ["", "[experiment]", *(f"{key} = {toml_value(float(value))}" for key, value in experiment.items())]
    by_component: dict[str, dict[str, Any]] = {}
    for key, value in overrides.items():
        component, variable = key.split(".", 1)
        by_component.setdefault(component, {})[variable] = value
    for component in sorted(set(by_component) | set(fmus)):
        lines += ["", f"[components.{component}]"]
        if component in fmus:
            lines.append(f"fmu = {json.dumps(fmus[component].resolve().as_posix(), ensure_ascii=False)}")
        if component in by_component:
            lines += ["", f"[components.{component}.parameters]"]
            lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in by_component[component].items()]
    return "\n".join(lines) + "\n"


SAVE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")


def check_save_name(name: Any) -> str:
    if not isinstance(name, str) or not SAVE_NAME.match(name):
        raise UserError("save", "name", f"{name!r} is not a scenario name",
                        "use letters, digits and _ (at most 64, not starting with a digit), e.g. paper_alpha3")
    return name
