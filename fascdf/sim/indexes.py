"""Performance indexes as small expressions over recorded signals, parsed safely.

Grammar (a subset of Python expressions, checked node by node; nothing is eval'ed):
numbers, `dt` (the spacing of the samples), signals `component.variable` (array
elements `observer.mu_hat[1]`), + - * / **, unary -, the functions
rmse, mean, sum, max, min, abs, sqrt, and `last(x, SECONDS)`: the samples of the last SECONDS
of the run (`max(abs(last(controller.beta, 5)))` is the largest |beta| over the last 5 s).
Samples are those at t_i = t0 + i dt, i = 1..N
(the initial point is not a sample, docs/paper-notes.md, C5), so G_u = T* sum u_i^2 is `dt * sum(controller.u ** 2)`.
"""
from __future__ import annotations

import ast
from collections.abc import Callable, Mapping

import numpy as np

FUNCTIONS: dict[str, Callable[[np.ndarray], np.ndarray | float]] = {
    "rmse": lambda x: float(np.sqrt(np.mean(np.square(x)))),
    "mean": lambda x: float(np.mean(x)),
    "sum": lambda x: float(np.sum(x)),
    "max": lambda x: float(np.max(x)),
    "min": lambda x: float(np.min(x)),
    "abs": np.abs,
    "sqrt": np.sqrt,
}
OPERATORS = {ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply, ast.Div: np.divide, ast.Pow: np.power}


class IndexExpressionError(ValueError):
    """An expression that cannot be evaluated; `missing` is the signal it needs and lacks."""

    def __init__(self, message: str, missing: str | None = None) -> None:
        super().__init__(message)
        self.missing = missing


def _signal_name(node: ast.AST) -> str | None:
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        return f"{node.value.id}.{node.attr}"
    if isinstance(node, ast.Subscript):
        base = _signal_name(node.value)
        index = node.slice
        elements = index.elts if isinstance(index, ast.Tuple) else [index]
        if base and all(isinstance(e, ast.Constant) and isinstance(e.value, int) for e in elements):
            return f"{base}[{','.join(str(e.value) for e in elements)}]"
    return None


def signals_used(expression: str) -> list[str]:
    """The signal names an expression reads (also checks that it parses)."""
    tree = _parse(expression)
    subscripted = {id(node.value) for node in ast.walk(tree) if isinstance(node, ast.Subscript)}
    names: list[str] = []
    for node in ast.walk(tree):
        name = None if id(node) in subscripted else _signal_name(node)
        if name and name not in names:
            names.append(name)
    return names


def _parse(expression: str) -> ast.Expression:
    try:
        return ast.parse(expression, mode="eval")
    except SyntaxError as error:
        raise IndexExpressionError(f"cannot parse {expression!r}: {error.msg}") from None


def evaluate_array(expression: str, signals: Mapping[str, np.ndarray], dt: float = 0.0) -> np.ndarray | float:
    """Value of an expression, elementwise over signals (used for figures and by evaluate)."""

    def walk(node: ast.AST) -> np.ndarray | float:
        name = _signal_name(node)
        if name is not None:
            if name not in signals:
                raise IndexExpressionError(f"{expression!r} uses {name}, which is not recorded", missing=name)
            return signals[name]
        if isinstance(node, ast.Expression):
            return walk(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "dt":
            return dt
        if isinstance(node, ast.BinOp) and type(node.op) in OPERATORS:
            return OPERATORS[type(node.op)](walk(node.left), walk(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            value = walk(node.operand)
            return -value if isinstance(node.op, ast.USub) else value
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS
                and len(node.args) == 1 and not node.keywords):
            return FUNCTIONS[node.func.id](np.asarray(walk(node.args[0])))
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "last":
            return last_seconds(node, walk, dt, expression)
        raise IndexExpressionError(f"{expression!r}: {ast.dump(node)[:40]}... is not allowed in an index "
                                   f"(use signals, numbers, dt, + - * / **, {', '.join(FUNCTIONS)}, last)")

    # A division by zero or an overflow gives inf or nan, which the callers report (an index
    # without a finite value is a warning in metrics.json): no numpy warning on the console.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return walk(_parse(expression))


def last_seconds(node: ast.Call, walk: Callable[[ast.AST], np.ndarray | float], dt: float,
                 expression: str) -> np.ndarray:
    """last(x, SECONDS): the last round(SECONDS / dt) samples of x (all of them if the run is shorter)."""
    seconds = node.args[1] if len(node.args) == 2 else None
    if (node.keywords or not isinstance(seconds, ast.Constant) or isinstance(seconds.value, bool)
            or not isinstance(seconds.value, (int, float)) or not seconds.value > 0):
        raise IndexExpressionError(f"{expression!r}: last() takes a signal and a number of seconds > 0, "
                                   "e.g. last(controller.beta, 5)")
    values = np.asarray(walk(node.args[0]))
    if values.ndim != 1:
        raise IndexExpressionError(f"{expression!r}: last() takes a signal, not a number")
    if not dt > 0:
        return values
    count = max(1, round(seconds.value / dt))
    return values[-count:]


def evaluate(expression: str, signals: Mapping[str, np.ndarray], dt: float) -> float:
    """Value of an index expression; raises IndexExpressionError for anything not allowed."""
    value = evaluate_array(expression, signals, dt)
    if isinstance(value, np.ndarray):
        if value.ndim != 0:
            raise IndexExpressionError(f"{expression!r} is a signal, not a number: wrap it in rmse(), sum(), ...")
        value = float(value)
    return float(value)
