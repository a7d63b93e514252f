"""What a compiled loop needs to call an instance's FMU directly: its C functions and buffers.

The adapters (fmi2.py, fmi3.py) describe their hot calls with these records; the compiled
loop of the master (fascdf.sim.native_loop) calls the same functions with the same
buffers as the adapters' set_reals / do_step / get_reals do, so both give the same bits.
A traced instance (FASCDF_FMI_TRACE) has Python wrappers around its calls and offers no
native entry: its calls must go through Python to be written to the trace.
"""
from __future__ import annotations

import ctypes
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class NativeTransfer:
    """One fmi2SetReal/GetReal or fmi3Set/GetFloat64/Float32 call of a fixed set of values."""

    function_name: str               # e.g. "fmi3SetFloat32", for the error message
    function: int                    # address of the FMU's C function
    vrs: Any                         # ctypes array of value references
    nvr: int
    raw: Any                         # ctypes array of the values as the FMU takes them
    n_raw: int
    fmi_type: str                    # "Float64" or "Float32"
    #: (position in the names' value buffer, position in raw); empty: raw IS that buffer
    positions: list[tuple[int, int]] = field(default_factory=list)
    #: run after the compiled loop (FMI 3: keep the master's copy of arrays up to date)
    finish: Callable[[], None] | None = None


@dataclass
class NativeEntry:
    """An instance's doStep and pointer; FMI 3 adds doStep's output arguments."""

    fmi_version: int
    instance: int                    # fmi2Component / fmi3Instance
    do_step: int                     # address of fmi2DoStep / fmi3DoStep
    do_step_name: str
    #: FMI 3: addresses of eventHandlingNeeded, terminateSimulation, earlyReturn (fmi3Boolean)
    #: and lastSuccessfulTime (fmi3Float64); FMI 2: zeros
    step_outputs: tuple[int, int, int, int] = (0, 0, 0, 0)


def function_address(function: Any) -> int | None:
    """The C address of a ctypes foreign function; None for anything else (a trace wrapper)."""
    if not isinstance(function, ctypes._CFuncPtr):
        return None
    return ctypes.cast(function, ctypes.c_void_p).value


#: Strings of the Python C API in a binary: an FMU that embeds Python.
_PYTHON_API_MARKERS = (b"Py_Initialize", b"PyObject_Call", b"_Py_NoneStruct", b"PyEval_")
_GIL_MARKER = b"PyGILState_Ensure"


def python_binary_problem(fmu: Path, model_identifier: str) -> str | None:
    """Why an FMU's binary cannot be entered with the GIL released, or None if it can.

    The compiled loop runs with the GIL released (ctypes.CDLL releases it, as for every call
    that fmpy makes). A binary that calls the Python C API must take the GIL itself on every
    entry: pythonfmu 0.7.0 and pythonfmu3 do (PyGILState_Ensure around each FMI function),
    and so does a runtime written that way. A binary that references the API without
    PyGILState_Ensure would call Python without the GIL. This is a check on the strings in
    the binary's symbol tables, not a proof; it errs towards the Python loop.
    """
    try:
        with zipfile.ZipFile(fmu) as archive:
            names = [n for n in archive.namelist() if n.startswith("binaries/") and "linux" in n
                     and Path(n).name in (f"{model_identifier}.so",)]
            for name in names:
                data = archive.read(name)
                if any(marker in data for marker in _PYTHON_API_MARKERS) and _GIL_MARKER not in data:
                    return (f"{fmu.name}: its binary calls the Python C API without taking the GIL "
                            "(no PyGILState_Ensure)")
    except (OSError, zipfile.BadZipFile) as error:
        return f"{fmu.name}: cannot read its binary ({error})"
    return None
