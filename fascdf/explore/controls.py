"""The explorer's controls: one per parameter of every component, from the FMUs' declared
variables (type, unit, min, max, the choices of a string such as `d2_shape`) and the
scenario's values, `--set` applied."""
from __future__ import annotations

import math
import re
from typing import Any

from fascdf.errors import UserError
from fascdf.fmi.model import Variable
from fascdf.sim.system import System, coerce_value

#: the FMI types as the page's kinds of control
KINDS = {"Real": "number", "Integer": "integer", "Enumeration": "integer", "Boolean": "boolean", "String": "text"}
ELEMENT = re.compile(r"^(?P<base>[^\[\]]+)\[[0-9,]+\]$")


def control_text(value: Any) -> str:
    """A typed value as the text a control shows and `--set` takes (round-trips exactly)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _start_value(var: Variable) -> Any:
    """The FMU's start value, typed (None when it declares none or one this type does not take)."""
    if var.start is None:
        return None
    try:
        return coerce_value(var, var.start, "modelDescription.xml", var.name)
    except UserError:
        return None


def _finite(bound: float | None) -> float | None:
    """A declared bound for JSON (an infinite one is no bound)."""
    return bound if bound is not None and math.isfinite(bound) else None


def control(component: str, var: Variable, value: Any, default: Any) -> dict[str, Any]:
    """One control: the form element's name (COMPONENT.VARIABLE), its kind and what it shows."""
    kind = "choice" if var.choices else KINDS.get(var.type, "text")
    element = ELEMENT.match(var.name)
    return {"name": f"{component}.{var.name}", "component": component, "variable": var.name,
            "group": element.group("base") if element else None, "kind": kind, "type": var.type,
            "unit": var.unit or "", "minimum": _finite(var.minimum), "maximum": _finite(var.maximum),
            "choices": list(var.choices) if var.choices else (["true", "false"] if kind == "boolean" else None),
            "description": var.description, "value": control_text(value) if value is not None else "",
            "default": control_text(default) if default is not None else ""}


def controls_of(base: System, preset: System) -> list[dict[str, Any]]:
    """A control per parameter of every component (in the scenario's and the FMU's order):
    `default` is the scenario's value (else the FMU's start), `value` the one with --set."""
    out = []
    for component, interface in base.interfaces.items():
        for name, var in interface.variables.items():
            if var.causality != "parameter":
                continue
            default = base.parameters[component].get(name, _start_value(var))
            value = preset.parameters[component].get(name, default)
            out.append(control(component, var, value, default))
    return out
