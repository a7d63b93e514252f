"""Divergence bounds: for every output the master reads, the largest |value| a sane run gives.

The bounds are one array, computed before the run and checked by the stepping loop after
every step (Python or native alike): an output outside its bound (or non-finite) stops the
run with status `diverged`. For output x of a component,

    bound(x) = [divergence] bounds["component.x"]           when the scenario gives it,
             = factor * scale(x)                             otherwise,
    scale(x) = max(|nominal|, |min|, |max|) of what the FMU declares for x (FMI's default nominal is 1)

with factor = [divergence] factor (default DEFAULT_DIVERGENCE_FACTOR, inf: no check). The
names in [divergence] bounds are checked against the FMUs when the system is assembled.
"""
from __future__ import annotations

import math

from fascdf.fmi.model import Variable
from fascdf.sim.system import System


def variable_scale(var: Variable) -> float:
    """The magnitude a variable is declared at: its nominal (1 if undeclared) or its range."""
    candidates = [abs(v) for v in (var.nominal, var.minimum, var.maximum) if v is not None and math.isfinite(v)]
    scale = max(candidates, default=1.0)
    return scale if scale > 0 else 1.0


def slot_bounds(system: System, slots: list[tuple[str, str]]) -> list[float]:
    """The bound of each slot (component, output), in slot order."""
    scenario = system.scenario
    factor = scenario.divergence_factor
    bounds = []
    for component, variable in slots:
        given = scenario.divergence_bounds.get(f"{component}.{variable}")
        if given is not None:
            bounds.append(given)
        else:
            bounds.append(factor * variable_scale(system.interfaces[component].variables[variable]))
    return bounds


def bound_origin(system: System, component: str, variable: str) -> str:
    """How a slot's bound came about, for the failure message."""
    key = f"{component}.{variable}"
    if key in system.scenario.divergence_bounds:
        return f"[divergence] bounds.{key}"
    scale = variable_scale(system.interfaces[component].variables[variable])
    return f"{system.scenario.divergence_factor:g} x its scale {scale:g} ([divergence] factor)"
