"""A scenario's `[expect]` table: what a run of it must give (`fascdf check`).

    [expect]
    completed = true                      # the run reaches its stop time (also implied)
    status = "diverged"                   # or the status it must end with
    rmse_beta = "0.0415757 +- 0.005%"     # an index of [indexes]: value +- relative tolerance
    G_u = "0.408448 +- 3e-5"              # ... or absolute tolerance
    tail_beta = { expression = "max(abs(last(controller.beta, 5)))", condition = "< 2e-6" }

Keys are `completed`, `status`, index names, or names of their own expression (an index
expression evaluated for the check only; it is not added to the run's indexes). A condition
fails when its value is n/a (the run stopped, or the value is not finite). Every scenario's
expectations are its own: `[expect]` is not inherited through `extends`.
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
    key: str           # "completed", "status", an index name or the name of `expression`
    text: str          # as written, for the report
    operator: str      # "<", "<=", ">", ">=", "+-", "==" (completed, status)
    value: Any
    tolerance: float = 0.0   # absolute, for "+-"
    expression: str | None = None   # the expectation's own index expression (None: an index of the scenario)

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
        expression = None
        if isinstance(condition, dict):
            unknown = set(condition) - {"expression", "condition"}
            expression, condition = condition.get("expression"), condition.get("condition")
            if unknown or not isinstance(expression, str) or not isinstance(condition, str):
                raise UserError(where, field, "must be a condition string, or { expression = \"...\", "
                                "condition = \"...\" }", '{ expression = "max(abs(controller.beta))", '
                                'condition = "< 1" }')
            if key in indexes:
                raise UserError(where, field, f"{key} is an index of the scenario already",
                                "name the expression differently, or give only the condition")
        elif key not in indexes:
            known = ", ".join(["completed", "status", *indexes])
            raise UserError(where, field, f"{key!r} is not an index of this scenario",
                            f"use one of {known}, or give {{ expression = ..., condition = ... }}")
        if not isinstance(condition, str):
            raise UserError(where, field, f"must be a condition string, got {condition!r}",
                            'e.g. "< 0.05" or "0.0416 +- 0.1%"')
        out.append(_condition(key, condition, expression, where, field))
    return out


def _condition(key: str, condition: str, expression: str | None, where: str, field: str) -> Expectation:
    if match := _BOUND.match(condition):
        return Expectation(key, condition.strip(), match.group(1), float(match.group(2)), expression=expression)
    if match := _TOLERANCE.match(condition):
        value, tolerance = float(match.group(1)), float(match.group(2))
        absolute = tolerance / 100.0 * abs(value) if match.group(3) else tolerance
        return Expectation(key, condition.strip(), "+-", value, absolute, expression)
    raise UserError(where, field, f"cannot read the condition {condition!r}",
                    'write "< X", "<= X", "> X", ">= X", "X +- TOL" or "X +- P%"')


def evaluate_expectations(expectations: list[Expectation], status: str,
                          indexes: dict[str, float | None]) -> list[Outcome]:
    """Each expectation against a run's status and values (the indexes, and the expectations'
    own expressions by key); `completed = true` is implied unless `completed` or `status` is stated."""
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
