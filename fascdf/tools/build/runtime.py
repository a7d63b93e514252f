"""fascdf's own runtime for pythonfmu FMUs (c/pythonfmu_runtime), compiled for `fascdf build`.

`fascdf build` puts this library into each Python FMU in place of pythonfmu's (or
pythonfmu3's) binary; `--runtime pythonfmu` keeps the stock one. The library records
nothing about the building machine: it finds a Python where the FMU runs (the host's own,
else FASCDF_PYTHON, else the python3 on PATH; c/pythonfmu_runtime/README.md). It is
compiled once per process with the system C compiler ($CC, else `cc`) into a temporary
folder, without debug information, so the bytes depend only on the sources and the
compiler: builds are byte-reproducible, and the same on every machine with that compiler.
"""
from __future__ import annotations

import hashlib
import platform
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

from fascdf.tools.build.blocks import PROJECT_ROOT
from fascdf.tools.build.compiled import find_compiler

RUNTIME_SOURCE_DIR = PROJECT_ROOT / "c" / "pythonfmu_runtime"
HEADERS = {2: PROJECT_ROOT / "c" / "include" / "fmi2", 3: PROJECT_ROOT / "c" / "include" / "fmi3"}
#: The lists of unsupported functions shared with the compiled blocks' FMI layer (c/fmu).
SHARED_HEADER_DIR = PROJECT_ROOT / "c" / "fmu"
SHARED_HEADERS = {2: ("fmi2_unsupported.h", "fmi_unsupported.h", "fmi_contract.h", "fmu_text.h"),
                  3: ("fmi3_unsupported.h", "fmi_unsupported.h", "fmi_contract.h", "fmu_text.h")}
#: The compiled blocks' number formatting (Python's repr), so both twins' messages read alike.
SHARED_SOURCES = (SHARED_HEADER_DIR / "fmu_text.c",)
#: Sources of each FMI version's library (all but the fmi2_/fmi3_ files are shared).
_SHARED_SOURCES = ("python_api.c", "python_discovery.c", "thread_state.c", "slave.c", "fast_path.c",
                   "instance.c", "values.c")
SOURCES = {2: (*_SHARED_SOURCES, "fmi2_functions.c", "fmi2_values.c"),
           3: (*_SHARED_SOURCES, "fmi3_functions.c", "fmi3_values.c")}
#: -fvisibility=hidden: only the FMI functions are exported. No -g: no build paths in the binary.
FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden")
LIBS = ("-ldl", "-lpthread")
#: The runtimes `fascdf build --runtime` offers: ours, or the binary pythonfmu ships.
RUNTIMES = ("fascdf", "pythonfmu")
DEFAULT_RUNTIME = "fascdf"
PLATFORM = "linux64"
#: Where each FMI version keeps the x86-64 Linux binary.
BINARY_FOLDERS = {2: "binaries/linux64/", 3: "binaries/x86_64-linux/"}
COMPILE_TIMEOUT = 300

#: Bytes every build of the runtime carries (python_api.c), so a binary can be told apart
#: from pythonfmu's.
RUNTIME_MARKER = b"fascdf-pythonfmu-runtime/"

_COMPILED: dict[str, bytes] = {}


class RuntimeBuildError(RuntimeError):
    """The runtime cannot be built here (no compiler, another platform)."""


def _check_platform() -> None:
    if not (sys.platform.startswith("linux") and platform.machine().lower() in ("x86_64", "amd64")):
        raise RuntimeBuildError(f"the fascdf runtime is built for {PLATFORM} (x86-64 Linux) only; this is "
                           f"{sys.platform} on {platform.machine()}: build with --runtime pythonfmu")


def _compile(command: list[str], cwd: Path, what: str) -> None:
    try:
        done = subprocess.run(command, cwd=cwd, capture_output=True, timeout=COMPILE_TIMEOUT, check=False)
    except (FileNotFoundError, subprocess.TimeoutExpired) as error:
        raise RuntimeBuildError(f"{what}: {shlex.join(command)}: {error}") from None
    if done.returncode != 0:
        stderr = done.stderr.decode("utf-8", "replace").strip()
        raise RuntimeBuildError(f"{what} failed (exit status {done.returncode}): {shlex.join(command)}\n{stderr}")


def compile_runtime(fmi_version: int, library: Path, extra_flags: tuple[str, ...] = (),
                    source_dir: Path = RUNTIME_SOURCE_DIR) -> None:
    """Compile the runtime for FMI 2 or FMI 3 into `library` (extra flags appended, and another
    copy of the sources if given: the tests build it with -fsanitize=thread, and with a planted
    race)."""
    _check_platform()
    try:
        compiler = find_compiler()
    except RuntimeError as error:
        raise RuntimeBuildError(str(error)) from None
    sources = [*(source_dir / name for name in SOURCES[fmi_version]), *SHARED_SOURCES]
    with tempfile.TemporaryDirectory(prefix="fascdf_runtime_") as staging:
        _compile([*compiler, *FLAGS, *extra_flags, f"-I{source_dir}", f"-I{HEADERS[fmi_version]}",
                  f"-I{SHARED_HEADER_DIR}", *(str(s) for s in sources), "-o", str(library.resolve()), *LIBS],
                 cwd=Path(staging), what=f"compiling the FMI {fmi_version} runtime (c/pythonfmu_runtime)")


def runtime_binary(fmi_version: int = 2) -> bytes:
    """The runtime library for FMI 2 or FMI 3 FMUs (binaries/linux64), compiled once per process."""
    _check_platform()
    try:
        compiler = find_compiler()
    except RuntimeError as error:
        raise RuntimeBuildError(str(error)) from None
    sources = [*(RUNTIME_SOURCE_DIR / name for name in SOURCES[fmi_version]), *SHARED_SOURCES]
    headers = sorted([*RUNTIME_SOURCE_DIR.glob("*.h"), *HEADERS[fmi_version].glob("*.h"),
                      *(SHARED_HEADER_DIR / name for name in SHARED_HEADERS[fmi_version])])
    digest = hashlib.sha256()
    for part in (" ".join(compiler), " ".join(FLAGS + LIBS), str(fmi_version)):
        digest.update(part.encode() + b"\0")
    for path in [*sources, *headers]:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    key = digest.hexdigest()
    if key not in _COMPILED:
        with tempfile.TemporaryDirectory(prefix="fascdf_runtime_out_") as folder:
            library = Path(folder) / "runtime.so"
            compile_runtime(fmi_version, library)
            _COMPILED[key] = library.read_bytes()
    return _COMPILED[key]


def put_runtime(entries: dict[str, bytes], fmi_version: int, runtime: str) -> dict[str, bytes]:
    """An FMU's archive entries with its Linux binary replaced by fascdf's runtime (unless
    runtime is "pythonfmu"), and every other platform's binary pythonfmu put there (its
    win64 / x86_64-windows DLL, ...) dropped: the FMU carries no binary that is not tested here."""
    if check_runtime(runtime) == "pythonfmu":
        return entries
    folder = BINARY_FOLDERS[fmi_version]
    binaries = [name for name in entries if name.startswith(folder) and name.endswith(".so")]
    if len(binaries) != 1:
        raise RuntimeError(f"expected one {folder}*.so in the built FMU, found {binaries}")
    kept = {name: data for name, data in entries.items() if not name.startswith("binaries/")}
    return {**kept, binaries[0]: runtime_binary(fmi_version)}


def carries_stock_pythonfmu_binary(fmu: Path) -> bool:
    """True for a pythonfmu or pythonfmu3 FMU (resources/slavemodule.txt) whose Linux binary is
    not fascdf's runtime: the one they ship, which corrupts the heap when the process exits."""
    import zipfile

    with zipfile.ZipFile(fmu) as archive:
        names = archive.namelist()
        if "resources/slavemodule.txt" not in names:
            return False
        binaries = [n for n in names if n.startswith(tuple(BINARY_FOLDERS.values())) and n.endswith(".so")]
        return any(RUNTIME_MARKER not in archive.read(name) for name in binaries)


def check_runtime(runtime: str) -> str:
    if runtime not in RUNTIMES:
        raise ValueError(f"unknown runtime {runtime!r}: use one of {', '.join(RUNTIMES)}")
    return runtime
