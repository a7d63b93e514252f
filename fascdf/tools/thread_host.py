"""The multi-threaded native host (tests/native/thread_host.c): compile it, point it at FMUs, read
what it prints. Used by tests/test_runtime_threads.py and benchmarks/runtime_calls.py.

The host stands for a co-simulation engine or vendor tool: C only, each FMU binary loaded with
dlopen(RTLD_NOW | RTLD_LOCAL), nothing preloaded, every instance made in the main thread and
stepped from other threads as its mode says (see the C file's header)."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import read_model_description

from fascdf.tools.build.blocks import PROJECT_ROOT
from fascdf.tools.build.compiled import find_compiler

HOST_SOURCE = PROJECT_ROOT / "tests" / "native" / "thread_host.c"
HEADERS = (PROJECT_ROOT / "c" / "include" / "fmi2", PROJECT_ROOT / "c" / "include" / "fmi3")
#: Where each FMI version keeps the x86-64 Linux binary.
BINARY_FOLDERS = {2: "linux64", 3: "x86_64-linux"}


@dataclass
class ThreadHostRun:
    """What one run printed: per instance the digest of every output of every step and the
    last outputs; churn's VmRSS (KiB) after the warm-up threads and at the end; bench rows
    (microseconds per doStep in the main thread, in another thread)."""
    returncode: int
    stdout: str
    stderr: str
    digests: list[str] = field(default_factory=list)
    finals: list[list[float]] = field(default_factory=list)
    rss_kib: tuple[int, int] | None = None
    bench: list[tuple[float, float]] = field(default_factory=list)

    @property
    def done(self) -> bool:
        return self.returncode == 0 and self.stdout.splitlines()[-1:] == ["done"]


def compile_host(folder: Path, *flags: str) -> Path:
    """The host binary, compiled into folder (extra flags, e.g. -fsanitize=thread, appended)."""
    binary = folder / "thread_host"
    includes = [f"-I{h}" for h in HEADERS]
    subprocess.run([*find_compiler(), "-std=c99", "-Wall", "-Wextra", "-Werror", "-O1", *includes, *flags,
                    str(HOST_SOURCE), "-o", str(binary), "-ldl", "-lm", "-lpthread"], check=True)
    return binary


def instance_words(fmu: Path, folder: Path) -> list[str]:
    """`fmu LIBRARY TOKEN RESOURCES input VR ... output VR ...` for an FMU unpacked into folder
    (every scalar Real / Float64 input and output)."""
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    md = read_model_description(str(fmu))
    version = 3 if md.fmiVersion.startswith("3") else 2
    real = "Float64" if version == 3 else "Real"
    scalar = [v for v in md.modelVariables if v.type == real and not getattr(v, "dimensions", None)]
    library = folder / "binaries" / BINARY_FOLDERS[version] / f"{md.coSimulation.modelIdentifier}.so"
    resources = f"{folder / 'resources'}/" if version == 3 else (folder / "resources").as_uri()
    words = ["fmu", str(library), md.guid, resources]
    for causality in ("input", "output"):
        words += [w for v in scalar if v.causality == causality for w in (causality, str(v.valueReference))]
    return words


def host_env(**variables: str) -> dict[str, str]:
    """This process's environment without anything that would help the FMU find Python but
    FASCDF_PYTHON naming this Python (as a vendor tool's environment would be, set up as
    c/pythonfmu_runtime/README.md says)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME") and not k.startswith("FASCDF_")}
    env["FASCDF_PYTHON"] = sys.executable
    env.update(variables)
    return env


def run_host(host: Path, version: int, mode: str, steps: int, step: float, instances: list[list[str]],
             env: dict[str, str] | None = None, timeout: float = 300, prefix: tuple[str, ...] = ()) -> ThreadHostRun:
    """One run of the host (under `prefix`, e.g. valgrind, if given)."""
    command = [*prefix, str(host), str(version), mode, str(steps), repr(step), *(w for i in instances for w in i)]
    done = subprocess.run(command, capture_output=True, text=True, env=env or host_env(), timeout=timeout,
                          check=False)
    run = ThreadHostRun(done.returncode, done.stdout, done.stderr)
    for line in done.stdout.splitlines():
        words = line.split()
        if words[:1] == ["digest"]:
            run.digests.append(words[2])
        elif words[:1] == ["final"]:
            run.finals.append([float(w) for w in words[2:]])
        elif words[:1] == ["rss_kib"]:
            run.rss_kib = (int(words[1]), int(words[2]))
        elif words[:1] == ["bench"]:
            run.bench.append((float(words[2]), float(words[3])))
    return run
