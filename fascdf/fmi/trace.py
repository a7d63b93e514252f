"""An opt-in trace of every FMI call, like fmpy's `fmi_call_logger`.

Set FASCDF_FMI_TRACE to a file path (lines are appended) or to `-` (standard error) and
every FMI call of every instance is written as one line: instance, function, arguments,
status. The hot calls (set/get of Reals, doStep) are wrapped only when the trace is on, so
an untraced run pays nothing for it. `fascdf run --trace-fmi FILE` sets the variable.
"""
from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Callable
from typing import Any

from fascdf.fmi.model import status_name

ENVIRONMENT_VARIABLE = "FASCDF_FMI_TRACE"
_SINKS: dict[str, Any] = {}


def trace_sink() -> Callable[[str], None] | None:
    """The function that writes one trace line, or None when tracing is off."""
    target = os.environ.get(ENVIRONMENT_VARIABLE, "").strip()
    if not target:
        return None
    if target == "-":
        return lambda line: print(line, file=sys.stderr, flush=True)
    handle = _SINKS.get(target)
    if handle is None:
        handle = _SINKS[target] = open(target, "a", buffering=1)  # noqa: SIM115 (lives for the process)
    return lambda line: handle.write(line + "\n")


def format_argument(value: Any) -> str:
    if isinstance(value, ctypes.Array):
        return "[" + ", ".join(format_argument(v) for v in value) + "]"
    if isinstance(value, (ctypes._SimpleCData,)):
        return format_argument(value.value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, bytes):
        return repr(value.decode("utf-8", "replace"))
    return str(value)


def traced(instance: str, function: str, raw: Callable[..., int], sink: Callable[[str], None],
           shown: slice = slice(1, None)) -> Callable[..., int]:
    """`raw` (a ctypes FMI function returning a status) with every call written to `sink`.

    shown: the arguments written (the instance pointer, the first, is left out)."""

    def call(*args: Any) -> int:
        status = raw(*args)
        sink(f"{instance}: {function}({', '.join(format_argument(a) for a in args[shown])}) -> "
             f"{status_name(status)}")
        return status

    return call


def fmpy_logger(instance: str, sink: Callable[[str], None]) -> Callable[[str], None]:
    """fmpy's fmiCallLogger (the calls through fmpy's wrappers), into the same sink."""
    return lambda message: sink(f"{instance}: {message}")
