"""A scenario's `[expect]` table: what a run of it must give (`fascdf check`).

    [expect]
    completed = true                      # the run reaches its stop time (also implied)
    status = "diverged"                   # or the status it must end with
    rmse_beta = "0.0415757 +- 0.005%"     # an index of [indexes]: value +- relative tolerance
    G_u = "0.408448 +- 3e-5"              # ... or absolute tolerance
    tail_beta = "< 2e-6"                  # or a bound: <, <=, >, >=

Keys are `completed`, `status` or index names; a condition on an index fails when the
index is n/a (the run stopped, or the value is not finite). Every scenario's expectations
are its own: `[expect]` is not inherited through `extends`.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from fascdf.errors import UserError

STATUSES = ("completed", "diverged", "failed", "interrupted")
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_BOUND = re.compile(rf"^\s*(<=|>=|<|>)\s*({_NUMBER})\s*$")
_TOLERANCE = re.compile(rf"^\s*({_NUMBER})\s*\+-\s*({_NUMBER})\s*(%?)\s*$")
_COMPARE = {"<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b}


@dataclass(frozen=True)
class Expectation:
    key: str           # "completed", "status" or an index name
    text: str          # as written, for the report
    operator: str      # "<", "<=", ">", ">=", "+-", "==" (completed, status)
    value: Any
    tolerance: float = 0.0   # absolute, for "+-"

    def describe(self) -> str:
        return f"{self.key} {self.text}" if self.operator in _COMPARE else f"{self.key} = {self.text}"


@dataclass(frozen=True)
class Outcome:
    expectation: Expectation
    passed: bool
    actual: str        # the value the run gave, as text

    def line(self) -> str:
        verdict = "PASS" if self.passed else "FAIL"
        return f"{verdict}  {self.expectation.describe():<44} got {self.actual}"


def parse_expectations(table: Any, indexes: dict[str, str], where: str) -> list[Expectation]:
    """The [expect] table, checked: every key exists, every condition parses. Raises UserError."""
    if not isinstance(table, dict):
        raise UserError(where, "expect", "must be a table of name = condition", 'e.g. rmse_beta = "< 0.05"')
    out: list[Expectation] = []
    for key, condition in table.items():
        field = f"expect.{key}"
        if key == "completed":
            if not isinstance(condition, bool):
                raise UserError(where, field, f"must be true or false, got {condition!r}")
            out.append(Expectation(key, str(condition).lower(), "==", condition))
            continue
        if key == "status":
            if condition not in STATUSES:
                raise UserError(where, field, f"must be one of {', '.join(STATUSES)}, got {condition!r}")
            out.append(Expectation(key, condition, "==", condition))
            continue
        if key not in indexes:
            known = ", ".join(["completed", "status", *indexes])
            raise UserError(where, field, f"{key!r} is not an index of this scenario",
                            f"use one of {known}, or define it under [indexes]")
        if not isinstance(condition, str):
            raise UserError(where, field, f"must be a condition string, got {condition!r}",
                            'e.g. "< 0.05" or "0.0416 +- 0.1%"')
        if match := _BOUND.match(condition):
            out.append(Expectation(key, condition.strip(), match.group(1), float(match.group(2))))
        elif match := _TOLERANCE.match(condition):
            value, tolerance = float(match.group(1)), float(match.group(2))
            absolute = tolerance / 100.0 * abs(value) if match.group(3) else tolerance
            out.append(Expectation(key, condition.strip(), "+-", value, absolute))
        else:
            raise UserError(where, field, f"cannot read the condition {condition!r}",
                            'write "< X", "<= X", "> X", ">= X", "X +- TOL" or "X +- P%"')
    return out


def evaluate_expectations(expectations: list[Expectation], status: str,
                          indexes: dict[str, float | None]) -> list[Outcome]:
    """Each expectation against a run's status and indexes; `completed = true` is implied
    unless the scenario states `completed` or `status`."""
    if not any(e.key in ("completed", "status") for e in expectations):
        expectations = [Expectation("completed", "true", "==", True), *expectations]
    outcomes = []
    for e in expectations:
        if e.key == "completed":
            outcomes.append(Outcome(e, (status == "completed") == e.value, f"status {status}"))
            continue
        if e.key == "status":
            outcomes.append(Outcome(e, status == e.value, status))
            continue
        value = indexes.get(e.key)
        if value is None or not math.isfinite(value):
            outcomes.append(Outcome(e, False, "n/a"))
            continue
        if e.operator == "+-":
            passed = abs(value - e.value) <= e.tolerance
            deviation = f" (off by {value - e.value:+.3g}, allowed {e.tolerance:.3g})"
        else:
            passed = _COMPARE[e.operator](value, e.value)
            deviation = ""
        outcomes.append(Outcome(e, passed, f"{value:.9g}{deviation}"))
    return outcomes
