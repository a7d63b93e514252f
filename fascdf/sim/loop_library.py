"""The compiled inner loop's shared library (c/master_loop/): compiled once, cached per user.

The library is built on first use (or by `fascdf build`) with the system C compiler ($CC,
else `cc`) into a per-user cache folder, named by a SHA-256 digest of the sources, the
FMI headers, the flags and the compiler command, so a changed source or flag builds a new
library and an unchanged one is reused. Nothing is downloaded. The cache folder is
$FASCDF_CACHE_DIR, else $XDG_CACHE_HOME/fascdf, else ~/.cache/fascdf. The library is
written to a temporary name and renamed, so concurrent first runs (sweep workers) are safe.
"""
from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

#: The repository's top folder (this file is fascdf/sim/loop_library.py).
PROJECT_ROOT = Path(__file__).resolve().parents[2]
SOURCE_DIR = PROJECT_ROOT / "c" / "master_loop"
HEADER_DIRS = (PROJECT_ROOT / "c" / "include" / "fmi2", PROJECT_ROOT / "c" / "include" / "fmi3")
LIBRARY_NAME = "libfascdf_master_loop.so"
#: -ffp-contract=off: no fused multiply-add, so value * scale rounds as in the Python loop;
#: -fvisibility=hidden: only the ml_* entry points are exported.
FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-Wall", "-Wextra", "-Werror",
         "-ffp-contract=off", "-fvisibility=hidden")
LIBS = ("-lm",)
COMPILE_TIMEOUT = 120


class LoopLibraryUnavailable(RuntimeError):
    """The compiled loop cannot be built here (no compiler, no sources, a failed compile)."""


def cache_root() -> Path:
    explicit = os.environ.get("FASCDF_CACHE_DIR", "").strip()
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(xdg) if xdg else Path.home() / ".cache") / "fascdf"


def compiler_command() -> list[str]:
    """$CC (may carry arguments, e.g. "ccache gcc"), else `cc`."""
    command = shlex.split(os.environ.get("CC", "")) or ["cc"]
    if shutil.which(command[0]) is None:
        where = "$CC" if os.environ.get("CC") else "`cc`"
        raise LoopLibraryUnavailable(f"no C compiler ({command[0]!r}, from {where})")
    return command


def sources() -> list[Path]:
    files = sorted(SOURCE_DIR.glob("*.c")) + sorted(SOURCE_DIR.glob("*.h"))
    if not any(p.suffix == ".c" for p in files):
        raise LoopLibraryUnavailable(f"the loop's C sources are missing ({SOURCE_DIR})")
    return files


def source_digest(compiler: list[str]) -> str:
    """SHA-256 over the sources, the FMI headers, the flags and the compiler command."""
    digest = hashlib.sha256()
    headers = sorted(p for d in HEADER_DIRS for p in d.glob("*.h"))
    for path in [*sources(), *headers]:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    digest.update(shlex.join([*compiler, *FLAGS, *LIBS]).encode())
    return digest.hexdigest()


def library_path() -> Path:
    """The cached library, compiled first if this source and these flags have none yet."""
    compiler = compiler_command()
    folder = cache_root() / "master_loop" / source_digest(compiler)[:20]
    target = folder / LIBRARY_NAME
    if target.is_file():
        return target
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise LoopLibraryUnavailable(f"cannot create the cache folder {folder} ({error.strerror}); "
                                     "set FASCDF_CACHE_DIR to a writable folder") from None
    handle, partial = tempfile.mkstemp(prefix=".building-", suffix=".so", dir=folder)
    os.close(handle)
    command = [*compiler, *FLAGS, *(f"-I{d}" for d in HEADER_DIRS),
               *(str(p) for p in sources() if p.suffix == ".c"), "-o", partial, *LIBS]
    try:
        done = subprocess.run(command, check=False, capture_output=True, timeout=COMPILE_TIMEOUT)
    except (OSError, subprocess.TimeoutExpired) as error:
        os.unlink(partial)
        raise LoopLibraryUnavailable(f"compiling the loop failed ({error})") from None
    if done.returncode != 0:
        os.unlink(partial)
        message = " ".join(done.stderr.decode("utf-8", "replace").split())[:300]
        raise LoopLibraryUnavailable(f"compiling the loop failed: {message}")
    os.chmod(partial, 0o700)  # a per-user cache: readable and loadable by its owner
    os.replace(partial, target)
    return target
