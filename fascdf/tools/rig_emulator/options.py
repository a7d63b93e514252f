"""The rig emulator's options (faults included) and the plant it emulates."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from fascdf.errors import UserError
from rig_fmu import protocol as p

DEFAULT_PORT = 47800
EXIT_DIED = 3      # exit code of an injected death (--die-after)


@dataclass
class EmulatorOptions:
    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    mode: str = "lockstep"
    tick: float = 1e-4
    publish_period: float = 2e-4
    watchdog: float = 0.25
    drop: float = 0.0
    drop_in: float = 0.0
    delay: float = 0.0
    delay_probability: float = 1.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_hold: float = 0.05
    freeze_after: float | None = None
    freeze_after_datagrams: int | None = None
    die_after: float | None = None
    die_after_datagrams: int | None = None
    seed: int = 0
    once: bool = False

    def check(self) -> None:
        where = "rig-emulator"
        if self.mode not in p.MODES:
            raise UserError(where, "--mode", f"{self.mode!r} is not a mode", "use lockstep or free")
        if not 0 <= self.port <= 65535:
            raise UserError(where, "--port", f"{self.port} is not a UDP port", "use 1..65535, or 0 for any free port")
        for name in ("tick", "watchdog", "publish_period"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise UserError(where, f"--{name.replace('_', '-')}", f"must be > 0, got {value}")
        if self.publish_period < self.tick * (1 - 1e-9):
            raise UserError(where, "--publish-period", f"{self.publish_period} is shorter than the tick {self.tick}")
        for name in ("drop", "drop_in", "delay_probability", "duplicate", "reorder"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise UserError(where, f"--{name.replace('_', '-')}", f"is a probability, got {value}", "give 0..1")
        for name in ("delay", "reorder_hold", "freeze_after", "die_after"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise UserError(where, f"--{name.replace('_', '-')}", f"must be >= 0 seconds, got {value}")
        for name in ("freeze_after_datagrams", "die_after_datagrams"):
            value = getattr(self, name)
            if value is not None and value < 0:
                raise UserError(where, f"--{name.replace('_', '-')}", f"must be >= 0, got {value}")

    def faults(self) -> str:
        active = [f"{f.name}={getattr(self, f.name)}" for f in fields(self)
                  if f.name in ("drop", "drop_in", "delay", "duplicate", "reorder", "freeze_after",
                                "freeze_after_datagrams", "die_after", "die_after_datagrams")
                  and getattr(self, f.name) not in (None, 0, 0.0)]
        if self.delay and self.delay_probability < 1.0:
            active.append(f"delay_probability={self.delay_probability}")
        return ", ".join(active) or "none"


def build_plant(values: dict[str, Any], tick: float):
    """The emulated plant from a CONFIG's values: what the Manipulator FMU builds, max_substep = tick."""
    from fascdf_common.manipulator import ManipulatorParameters
    from plant_fmu.manipulator import BoundedDisturbance, ManipulatorPlant

    q = values["q"]
    W = [[values[f"W[{i},{j}]"] for j in range(1, q + 1)] for i in range(1, q + 1)]
    S = [values[f"S[{j}]"] for j in range(1, q + 1)]
    mu0 = [values[f"mu0[{j}]"] for j in range(1, q + 1)]
    params = ManipulatorParameters(**{n: values[n] for n in ("a", "sigma", "M", "g", "l")})
    d2 = BoundedDisturbance(values["d2_shape"], values["d2_amplitude"], values["d2_frequency"])
    return ManipulatorPlant(params, values["y0"], values["y_dot0"], W, S, mu0, d2, tick, values["start_time"])


def default_config() -> dict[str, Any]:
    """The CONFIG values of the paper's plant (Section 5, the Manipulator FMU's defaults)."""
    values: dict[str, Any] = {"a": 0.03, "sigma": 0.12, "M": 0.1, "g": 9.8, "l": 0.15, "y0": 0.5, "y_dot0": -0.2,
                              "q": 2, "d2_shape": "triangle", "d2_amplitude": 2.0, "d2_frequency": 2.0,
                              "start_time": 0.0}
    for name in p.CONFIG_FIELDS:
        values.setdefault(name, 0.0)
    values.update({"W[1,2]": 1.0, "W[2,1]": -1.0, "S[2]": 1.0, "mu0[1]": 1.0, "mu0[2]": -1.0})
    return values


DEFAULT_CONFIG = default_config()
