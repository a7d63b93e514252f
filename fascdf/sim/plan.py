"""What the master's step loops run on: exchange slots and per-component buffers.

Every connected, recorded or bounded output gets one slot in `current`, contiguous per
component in the order of its interface, so that a component's outputs are published
with one slice. Both loops (the Python one in master.py and the compiled one in
native_loop.py) run on the same plans.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fascdf.fmi.status import InstanceBase
from fascdf.sim.system import System


@dataclass
class ComponentPlan:
    """Per-component buffers and schedule of the step loop."""

    instance: InstanceBase
    in_vrs: Any
    in_values: Any
    n_in: int
    held: list[tuple[int, int, float]]     # (input position, source slot, scale): value at t_k
    direct: list[tuple[int, int, float]]   # the same, source stepped before: value at t_k+1
    out_vrs: Any
    out_values: Any
    n_out: int
    output_names: list[str]
    first_slot: int
    end_slot: int
    bounds: list[float]                    # bound on |value| of each output, in slot order (+inf: none)
    limit: float                           # the smallest of them: one comparison per step when all is well


@dataclass
class Recording:
    """The master's preallocated record: times[rows], samples[rows, signals] (C order)."""

    times: np.ndarray
    samples: np.ndarray
    record_slots: list[int]
    interval: int


def slot_layout(system: System) -> dict[tuple[str, str], int]:
    """One slot per connected, recorded or bounded output, contiguous per component (an output
    the scenario's [divergence] bounds names is checked even when nothing reads it)."""
    needed = {link.connection.source for link in system.schedule.links}
    needed |= {_split(n) for n in system.recorded}
    needed |= {_split(n) for n in system.scenario.divergence_bounds}
    slot_of: dict[tuple[str, str], int] = {}
    for component, interface in system.interfaces.items():
        for variable in interface.outputs():
            if (component, variable) in needed:
                slot_of[(component, variable)] = len(slot_of)
    return slot_of


def build_plans(system: System, instances: dict[str, InstanceBase], slot_of: dict[tuple[str, str], int],
                per_slot_bounds: list[float]) -> list[ComponentPlan]:
    plans = []
    for name in system.schedule.step_order:
        instance = instances[name]
        links = [link for link in system.schedule.links if link.connection.target[0] == name]
        input_names = [link.connection.target[1] for link in links]
        in_vrs, in_values, n_in = instance.real_buffers(input_names)
        held = [(i, slot_of[link.connection.source], link.connection.scale) for i, link in enumerate(links)
                if not link.direct]
        direct = [(i, slot_of[link.connection.source], link.connection.scale) for i, link in enumerate(links)
                  if link.direct]
        output_names = [v for (c, v) in slot_of if c == name]  # contiguous slots, in order
        out_vrs, out_values, n_out = instance.real_buffers(output_names)
        first = slot_of[(name, output_names[0])] if output_names else 0
        own = per_slot_bounds[first:first + len(output_names)]
        plans.append(ComponentPlan(instance, in_vrs, in_values, n_in, held, direct, out_vrs, out_values, n_out,
                                   output_names, first, first + len(output_names), own, min(own, default=math.inf)))
    return plans


def _split(name: str) -> tuple[str, str]:
    component, _, variable = name.partition(".")
    return component, variable
