"""`fascdf build`: build the bundled blocks into standard FMI 2 Co-Simulation FMUs.

Each FMU carries its own package (plant_fmu, observer_fmu, controller_fmu: unique names,
so FMUs sharing one interpreter never run each other's code) plus the identical shared
package fascdf_common. Builds are reproducible: the GUID is derived from the bundled
sources and the archive is rewritten with fixed timestamps and sorted entries.
"""
from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from pathlib import Path

from fascdf.files import atomic_write
from fascdf.tools.build.archive import archive_entries, zip_bytes
from fascdf.tools.build.blocks import BLOCKS, COMMON_PACKAGE, PROJECT_ROOT, BlockSource, is_bundled, is_left_out
from fascdf.tools.build.runtime import DEFAULT_RUNTIME, check_runtime, put_runtime, runtime_binary


def source_digest(block: BlockSource) -> str:
    """SHA-256 over every bundled source and data file (.py, .toml: rig_fmu's node map), in a fixed order."""
    digest = hashlib.sha256()
    for folder in (block.package_dir, COMMON_PACKAGE):
        for path in sorted(p for p in folder.rglob("*") if p.suffix in (".py", ".toml") and p.is_file()):
            if not is_bundled(path):
                continue
            digest.update(path.relative_to(PROJECT_ROOT).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def build_block(block: BlockSource, out_dir: Path, runtime: str = DEFAULT_RUNTIME) -> Path:
    """Build one block into out_dir/<fmu_name>.fmu and return its path. runtime "fascdf" puts
    fascdf's own runtime (c/pythonfmu_runtime) in place of pythonfmu's binary; "pythonfmu"
    keeps the stock one."""
    from pythonfmu.builder import FmuBuilder

    if check_runtime(runtime) == "fascdf":
        runtime_binary(2)  # no compiler: fail before anything is built
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{block.fmu_name}.fmu"
    previous = os.environ.get("FASCDF_BUILD_DIGEST")
    os.environ["FASCDF_BUILD_DIGEST"] = source_digest(block)
    try:
        with tempfile.TemporaryDirectory(prefix="fascdf_build_") as staging:
            built = FmuBuilder.build_FMU(
                block.script_path,
                dest=Path(staging) / target.name,
                project_files=[block.package_dir, COMMON_PACKAGE],
                needsExecutionTool="true",
                canHandleVariableCommunicationStepSize="true",
                canBeInstantiatedOnlyOncePerProcess="false",
            )
            entries = put_runtime(archive_entries(Path(built), exclude=is_left_out), 2, runtime)
            atomic_write(target, zip_bytes(entries))
    finally:
        if previous is None:
            os.environ.pop("FASCDF_BUILD_DIGEST", None)
        else:
            os.environ["FASCDF_BUILD_DIGEST"] = previous
        sys.modules.pop(block.script_path.stem, None)  # the builder imported the script
    return target


def build_all(out_dir: Path, runtime: str = DEFAULT_RUNTIME) -> list[Path]:
    return [build_block(block, out_dir, runtime) for block in BLOCKS]
