"""Build ManipulatorC.fmu: the manipulator plant as a compiled, Python-free FMI 2.0 CS FMU.

The C sources live in plant_c/ (see plant_c/README.md). `build_c_plant(out_dir)`:

1. derives a fixed GUID from the sources and compiler flags (uuid5 of a SHA-256 digest),
   and writes it to a generated header, manipulator_guid.h;
2. compiles plant_c/*.c with the system C compiler ($CC, else `cc`) into a shared
   library, in a temporary directory;
3. compiles and runs the host tool plant_c/tools/gen_model_description.c, which prints
   modelDescription.xml from the same variable table the library is built from;
4. zips modelDescription.xml, binaries/linux64/ManipulatorC.so and sources/ (every C
   source and header, plus sources/buildDescription.xml per FMI 2.0.4) with sorted
   entries and fixed timestamps, and writes the archive atomically.

Builds are byte-reproducible (same sources and compiler -> same FMU bytes). The FMU needs
neither Python nor any library beyond libc and libm at run time.

Command line: python -m fascdf.tools.build.compiled --out DIR
"""
from __future__ import annotations

import argparse
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path
from xml.etree import ElementTree

from fascdf.files import atomic_write
from fascdf.tools.build.archive import zip_bytes
from fascdf.tools.build.blocks import PROJECT_ROOT

C_SOURCE_DIR = PROJECT_ROOT / "c" / "manipulator_legacy"
FMI2_HEADERS = PROJECT_ROOT / "c" / "include" / "fmi2"
GENERATOR = Path("tools") / "gen_model_description.c"  # relative to C_SOURCE_DIR
MODEL_IDENTIFIER = "ManipulatorC"
GUID_HEADER = "manipulator_guid.h"
PLATFORM = "linux64"

#: Flags of the FMU's shared library. Beyond the required set: -ffp-contract=off keeps
#: the compiler from fusing a*b+c into an FMA (which would change rounding relative to
#: the Python core on FMA hardware); -fvisibility=hidden exports only the fmi2 functions.
LIBRARY_FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-Wall", "-Wextra", "-Werror",
                 "-ffp-contract=off", "-fvisibility=hidden")
LIBRARY_LIBS = ("-lm",)
#: Flags of the build-time generator of modelDescription.xml (a host program).
GENERATOR_FLAGS = ("-O2", "-std=c99", "-Wall", "-Wextra", "-Werror")
COMPILE_TIMEOUT = 300


def library_sources() -> list[Path]:
    """The C sources compiled into the FMU's library (plant_c/*.c), sorted."""
    return sorted(C_SOURCE_DIR.glob("*.c"))


def library_headers() -> list[Path]:
    return sorted([*C_SOURCE_DIR.glob("*.h"), *FMI2_HEADERS.glob("*.h")])


def generator_source() -> Path:
    return C_SOURCE_DIR / GENERATOR


def source_digest() -> str:
    """SHA-256 over the C sources, headers, generator and compiler flags, in a fixed order."""
    digest = hashlib.sha256()
    for path in [*library_sources(), *library_headers(), generator_source()]:
        digest.update(path.name.encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    digest.update(" ".join(LIBRARY_FLAGS + LIBRARY_LIBS).encode())
    return digest.hexdigest()


def model_guid() -> str:
    """The FMU's GUID: fixed for given sources, so builds are reproducible."""
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"fascdf:{MODEL_IDENTIFIER}:{source_digest()}"))


def find_compiler() -> list[str]:
    """The C compiler command: $CC (may carry arguments, e.g. "ccache gcc"), else `cc`."""
    command = shlex.split(os.environ.get("CC", "")) or ["cc"]
    if shutil.which(command[0]) is None:
        where = "$CC" if os.environ.get("CC") else "`cc`"
        raise RuntimeError(f"C compiler not found: {command[0]!r} ({where}); install a C compiler "
                           "(e.g. gcc) or point $CC at one")
    return command


def _check_platform() -> None:
    if not (sys.platform.startswith("linux") and platform.machine().lower() in ("x86_64", "amd64")):
        raise RuntimeError(f"build_c_plant builds {PLATFORM} binaries only (x86-64 Linux); "
                           f"this is {sys.platform} on {platform.machine()}")


def _run(command: list[str], cwd: Path, what: str) -> subprocess.CompletedProcess[bytes]:
    try:
        result = subprocess.run(command, cwd=cwd, capture_output=True, timeout=COMPILE_TIMEOUT)
    except FileNotFoundError as error:
        raise RuntimeError(f"{what}: cannot run {command[0]!r}: {error}") from None
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"{what}: timed out after {COMPILE_TIMEOUT} s: {shlex.join(command)}") from None
    if result.returncode != 0:
        stderr = result.stderr.decode("utf-8", "replace").strip()
        raise RuntimeError(f"{what} failed (exit status {result.returncode}): {shlex.join(command)}\n{stderr}")
    return result


def build_description(sources: list[str]) -> bytes:
    """sources/buildDescription.xml (FMI 2.0.4 uses the FMI 3.0 format)."""
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<fmiBuildDescription fmiVersion="3.0">',
        f'\t<BuildConfiguration modelIdentifier="{MODEL_IDENTIFIER}" description="One shared library '
        'from all sources; -ffp-contract=off keeps round-off identical to the reference">',
        '\t\t<SourceFileSet language="C99" compilerOptions="-O2 -std=c99 -ffp-contract=off '
        '-fvisibility=hidden">',
        *(f'\t\t\t<SourceFile name="{name}"/>' for name in sources),
        '\t\t</SourceFileSet>',
        '\t\t<Library name="m"/>',
        '\t</BuildConfiguration>',
        '</fmiBuildDescription>',
    ]
    return ("\n".join(lines) + "\n").encode()


def build_c_plant(out_dir: Path) -> Path:
    """Build out_dir/ManipulatorC.fmu from plant_c/ and return its path.

    Raises RuntimeError (with the compiler's stderr) if no C compiler is found or a
    compilation fails.
    """
    _check_platform()
    compiler = find_compiler()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{MODEL_IDENTIFIER}.fmu"
    sources = [p.name for p in library_sources()]
    guid = model_guid()
    guid_header = (
        "/* Generated by fascdf/build_c.py: the GUID of this build of ManipulatorC, derived from\n"
        "   a SHA-256 digest of the sources and compiler flags. Do not edit. */\n"
        "#ifndef MANIPULATORC_GUID_H\n#define MANIPULATORC_GUID_H\n"
        f'#define MC_GUID "{guid}"\n#endif\n'
    ).encode()

    with tempfile.TemporaryDirectory(prefix="fascdf_build_c_") as staging_name:
        staging = Path(staging_name)
        source_dir = staging / "sources"  # the same relative layout in every build
        source_dir.mkdir()
        shipped: dict[str, bytes] = {}
        for path in [*library_sources(), *library_headers()]:
            shipped[path.name] = path.read_bytes()
        shipped[GUID_HEADER] = guid_header
        for name, data in shipped.items():
            (source_dir / name).write_bytes(data)
        (staging / "tools").mkdir()
        (staging / GENERATOR).write_bytes(generator_source().read_bytes())

        library = f"{MODEL_IDENTIFIER}.so"
        _run([*compiler, *LIBRARY_FLAGS, *sources, "-o", f"../{library}", *LIBRARY_LIBS],
             source_dir, f"compiling {library}")
        _run([*compiler, *GENERATOR_FLAGS, "-I.", f"../{GENERATOR.as_posix()}", "model_variables.c",
              "-o", "../gen_model_description"], source_dir, "compiling the modelDescription.xml generator")
        model_description = _run([str(staging / "gen_model_description"), *sources], source_dir,
                                 "generating modelDescription.xml").stdout
        try:
            ElementTree.fromstring(model_description)
        except ElementTree.ParseError as error:
            raise RuntimeError(f"generated modelDescription.xml is not well-formed: {error}") from None

        entries = {
            "modelDescription.xml": model_description,
            f"binaries/{PLATFORM}/{library}": (staging / library).read_bytes(),
            "sources/buildDescription.xml": build_description(sources),
            **{f"sources/{name}": data for name, data in shipped.items()},
        }
    atomic_write(target, zip_bytes(entries))
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fascdf.tools.build.compiled", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=PROJECT_ROOT / "fmus", help="output folder (default: fmus/)")
    args = parser.parse_args(argv)
    try:
        path = build_c_plant(args.out)
    except RuntimeError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(f"built {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
