"""FMI status codes: the one place where they become exceptions, and releasing an instance.

Only a failed FMI call becomes an `FmiCallError` (fmpy reports one as
`fmpy.fmi1.FMICallException`, for FMI 2 and 3 as well); any other exception is a bug and
propagates unchanged.
"""
from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from fmpy.fmi1 import FMICallException

from fascdf.fmi.model import FmuInterface, status_name
from fascdf.fmi.trace import fmpy_logger, trace_sink, traced

FATAL = 4


class FmiCallError(Exception):
    """An FMI call returned Error or Fatal (or Discard where that ends the run)."""

    def __init__(self, instance: str, function: str, status: int, messages: list[str]) -> None:
        self.instance, self.function, self.status, self.messages = instance, function, status, messages
        detail = f": {messages[-1]}" if messages else ""
        super().__init__(f"{function} returned {status_name(status)}{detail}")


def load_library(instance: str, version: str, construct: Callable[[], Any]) -> Any:
    """fmpy's FMU object, whose constructor loads the FMU's shared library: a library that the
    loader refuses (missing, wrong platform, unresolved symbols) is an FMI failure, not a bug."""
    work_dir = os.getcwd()
    try:
        return construct()
    except Exception as error:  # fmpy raises a bare Exception for a library it cannot load
        raise FmiCallError(instance, f"loading the {version} binary", 3,
                           [f"[Error] {' '.join(str(error).split())}"]) from None
    finally:
        os.chdir(work_dir)  # fmpy changes into the binary's folder and, on failure, stays there


#: Instances that returned Fatal: never called again, never unloaded (see InstanceBase.free).
_UNFREEABLE: list[Any] = []


class InstanceBase:
    """What the FMI 2 and FMI 3 instances share: the status check, value references, release.

    Subclasses set interface, name, messages, unzip_dir and _fmu (fmpy's FMU object), and
    start with freed = False and worst_status = 0.
    """

    interface: FmuInterface
    name: str
    messages: list[str]
    unzip_dir: Path
    worst_status: int
    freed: bool
    _fmu: Any

    def check(self, function: str, status: int) -> None:
        """The one place where FMI status codes become exceptions."""
        if status > 1:
            self.worst_status = max(self.worst_status, status)
            raise FmiCallError(self.name, function, status, self.messages)

    def _load(self, interface: FmuInterface, name: str, unpack_root: Path, version: str,
              fmu_class: Callable[..., Any]) -> Callable[[str], None] | None:
        """What every instance starts with: its unpacked FMU and fmpy's object for it (the FMU's
        library loaded, fmpy's call logger on when the trace is). Returns the trace sink."""
        from fmpy import extract

        self.interface = interface
        self.name = name
        self.messages = []
        self.freed = False
        self.worst_status = 0
        self.unzip_dir = Path(extract(str(interface.path), unzipdir=str(unpack_root / name)))
        sink = trace_sink()
        self._fmu = load_library(name, version, lambda: fmu_class(
            guid=interface.guid, unzipDirectory=str(self.unzip_dir),
            modelIdentifier=interface.model_identifier, instanceName=name,
            fmiCallLogger=fmpy_logger(name, sink) if sink else None))
        return sink

    def _hot_function(self, function: str, sink: Callable[[str], None] | None) -> Any:
        """A raw ctypes FMI function of the instance's library, traced when the trace is on."""
        raw = self._fmu._functions[function]
        return raw if sink is None else traced(self.name, function, raw, sink)

    def fmpy_call(self, function: str, call: Any, *args: Any) -> Any:
        """Run one of fmpy's wrapped FMI calls; its failure goes through `check`."""
        try:
            return call(*args)
        except FMICallException as error:
            self.check(function, error.status)
            raise  # a status of 0 or 1 does not raise in fmpy; kept for completeness

    def vr(self, names: Sequence[str]) -> list[int]:
        return [self.interface.variables[n].value_reference for n in names]

    def free(self) -> None:
        """Terminate and free the instance, once, and remove its unpacked folder.

        After a Fatal status the standard allows no further call at all, so such an instance
        (with its library and callbacks) is kept alive until the process ends instead.
        """
        if self.freed:
            return
        self.freed = True
        if self.worst_status >= FATAL:
            _UNFREEABLE.append(self)
            return
        try:
            self._fmu.terminate()
        except FMICallException as error:
            # terminate is not allowed after an Error (and some FMUs say so); freeing still is
            self.messages.append(f"[{status_name(error.status)}] fmiTerminate: {error}")
        try:
            self._fmu.freeInstance()
        finally:
            self._on_freed()
            shutil.rmtree(self.unzip_dir, ignore_errors=True)

    def _on_freed(self) -> None:
        """What a subclass releases after its instance is freed (callbacks, log sinks)."""
