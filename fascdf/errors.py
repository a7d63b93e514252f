"""User-facing errors: one line naming the file, the field, the problem and the fix."""
from __future__ import annotations

from pathlib import Path


class UserError(Exception):
    """Bad input. The CLI prints `str(error)` as one line and exits with code 2."""

    def __init__(self, where: str | Path, field: str, problem: str, fix: str = "") -> None:
        self.where, self.field, self.problem, self.fix = str(where), field, problem, fix
        text = f"{where}: {field}: {problem}" if field else f"{where}: {problem}"
        super().__init__(f"{text}; {fix}" if fix else text)


class SimulationError(Exception):
    """A run failed midway (an FMU error, a non-finite signal); results so far are kept."""

    def __init__(self, component: str, variable: str, time: float, problem: str) -> None:
        self.component, self.variable, self.time = component, variable, time
        where = f"{component}.{variable}" if variable else component
        super().__init__(f"{where} at t = {time:.6g} s: {problem}")
