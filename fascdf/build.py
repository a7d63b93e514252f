"""`fascdf build`: build the bundled blocks into standard FMI 2 Co-Simulation FMUs.

Each FMU carries its own package (plant_fmu, observer_fmu, controller_fmu: unique names,
so FMUs sharing one interpreter never run each other's code) plus the identical shared
package fascdf_common. Builds are reproducible: the GUID is derived from the bundled
sources and the archive is rewritten with fixed timestamps and sorted entries.
"""
from __future__ import annotations

import hashlib
import io
import os
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

PROJECT_ROOT = Path(__file__).resolve().parent.parent
COMMON_PACKAGE = PROJECT_ROOT / "fascdf_common"
FIXED_ZIP_TIME = (2020, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class BlockSource:
    """Where a block's slave script and package live, and the FMU it becomes."""

    fmu_name: str
    package: str
    script: str

    @property
    def package_dir(self) -> Path:
        return PROJECT_ROOT / self.package

    @property
    def script_path(self) -> Path:
        return self.package_dir / self.script


BLOCKS: tuple[BlockSource, ...] = (
    BlockSource("Manipulator", "plant_fmu", "manipulator_slave.py"),
    BlockSource("CdfObserver", "observer_fmu", "cdf_observer_slave.py"),
    BlockSource("FasController", "controller_fmu", "fas_controller_slave.py"),
    BlockSource("RigInterface", "rig_fmu", "rig_interface_slave.py"),
)


def is_fmi3_only(name: str) -> bool:
    """The FMI 3 slave scripts and glue: bundled in FMI 3 FMUs only."""
    return name.endswith("_slave3.py") or name.endswith("fmi3_slave.py")


def source_digest(block: BlockSource, fmi3: bool = False) -> str:
    """SHA-256 over every bundled source file, in a fixed order."""
    digest = hashlib.sha256()
    for folder in (block.package_dir, COMMON_PACKAGE):
        for path in sorted(folder.rglob("*.py")):
            if not fmi3 and is_fmi3_only(path.name):
                continue
            digest.update(path.relative_to(PROJECT_ROOT).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _normalise_archive(path: Path, exclude: Callable[[str], bool] | None = None) -> None:
    """Rewrite the FMU zip with sorted entries and fixed timestamps (reproducible bytes),
    leaving out the entries `exclude` names."""
    with zipfile.ZipFile(path) as original:
        entries = sorted((info.filename, original.read(info)) for info in original.infolist()
                         if not info.is_dir() and not (exclude and exclude(info.filename)))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as rewritten:
        for name, data in entries:
            info = zipfile.ZipInfo(name, date_time=FIXED_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            rewritten.writestr(info, data)
    _atomic_write(path, buffer.getvalue())


def _atomic_write(path: Path, data: bytes) -> None:
    fd, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def build_block(block: BlockSource, out_dir: Path) -> Path:
    """Build one block into out_dir/<fmu_name>.fmu and return its path."""
    from pythonfmu.builder import FmuBuilder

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
            _normalise_archive(Path(built), exclude=is_fmi3_only)
            _atomic_write(target, Path(built).read_bytes())
    finally:
        if previous is None:
            os.environ.pop("FASCDF_BUILD_DIGEST", None)
        else:
            os.environ["FASCDF_BUILD_DIGEST"] = previous
    sys.modules.pop(block.script_path.stem, None)  # the builder imported the script
    return target


def build_all(out_dir: Path) -> list[Path]:
    return [build_block(block, out_dir) for block in BLOCKS]
