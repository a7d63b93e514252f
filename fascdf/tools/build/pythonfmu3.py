"""`fascdf build --fmi 3`: the same three blocks as FMI 3.0 Co-Simulation FMUs (pythonfmu3).

Each FMI 3 FMU bundles what its FMI 2 FMU bundles (the block's package, the shared
fascdf_common, the FMI 2 slave script top-level under its FMI 2 name) plus its FMI 3 slave
script, which this module writes: one class line that calls the factory
fascdf_common.fmi3_slave.fmi3_block on the FMI 2 block (manipulator_slave3,
cdf_observer_slave3, fas_controller_slave3). pythonfmu3 embeds itself as the package
`pythonfmu3`, which does not clash with the FMI 2 FMUs' `pythonfmu`; the FMI 3 FMUs also
carry pythonfmu's pure-Python files, because the FMI 2 block classes they reuse import it.
Identical names across FMUs hold identical code (a process loading both kinds shares one copy
of each module, as the FMI 2 FMUs already share fascdf_common).

Builds are reproducible like fascdf.build's (its helpers are reused): the instantiation
token is derived from the bundled sources and the pythonfmu/pythonfmu3 versions, the
archive is rewritten with fixed timestamps and sorted entries, and written atomically.
Each FMU is built in a fresh interpreter: pythonfmu3's builder imports the slave script
from a temporary folder it deletes afterwards, and packages cached from there (or from an
FMI 2 build in the same process) would shadow the sources of the next build; the
subprocess also keeps FASCDF_BUILD_DIGEST out of the caller's environment.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from fascdf.files import atomic_write
from fascdf.tools.build.archive import archive_entries, zip_bytes
from fascdf.tools.build.blocks import BLOCKS as FMI2_BLOCKS
from fascdf.tools.build.blocks import COMMON_PACKAGE, PROJECT_ROOT, BlockSource, is_left_out
from fascdf.tools.build.pythonfmu2 import source_digest
from fascdf.tools.build.runtime import DEFAULT_RUNTIME, check_runtime, put_runtime, runtime_binary

#: The FMI 3 slave script of a block: pythonfmu3 finds the class by the `Fmi3Slave` in its
#: class line (a regex that allows no call there); everything else comes from the FMI 2
#: block through the factory.
SLAVE_SCRIPT = '''"""FMI 3.0 Co-Simulation slave `{name}` (written by `fascdf build --fmi 3`): the FMI 2 block
{module}.{name} made an FMI 3 class by fascdf_common.fmi3_slave.fmi3_block."""
from pythonfmu3 import Fmi3Slave

from fascdf_common.fmi3_slave import fmi3_block
from {module} import {name} as Fmi2Block

Fmi3Block = fmi3_block(Fmi2Block)


class {name}(Fmi3Block, Fmi3Slave):
    """{doc}"""
'''


@dataclass(frozen=True)
class Block3Source:
    """An FMI 3 block: the FMI 2 block it is made from, and the class name."""

    fmi2: BlockSource
    class_name: str

    @property
    def fmu_name(self) -> str:
        return self.fmi2.fmu_name

    @property
    def script_name(self) -> str:
        return Path(self.fmi2.script).stem + "3.py"

    def script_text(self) -> str:
        doc = " ".join(f"The FMI 3 version of {self.fmi2.fmu_name}.".split())
        return SLAVE_SCRIPT.format(name=self.class_name, module=Path(self.fmi2.script).stem, doc=doc)


#: the rig interface is FMI 2 only
BLOCKS3: tuple[Block3Source, ...] = tuple(Block3Source(block, block.fmu_name) for block in FMI2_BLOCKS
                                          if block.fmu_name != "RigInterface")

#: pythonfmu3 builder options (its defaults would write canHandleVariableCommunicationStepSize="false").
BUILD_OPTIONS = {
    "needsExecutionTool": "true",
    "canHandleVariableCommunicationStepSize": "true",
    "canBeInstantiatedOnlyOncePerProcess": "false",
}

_BUILDER = r"""
import json, sys
from pathlib import Path
from pythonfmu3.builder import FmuBuilder
job = json.loads(sys.argv[1])
built = FmuBuilder.build_FMU(job["script"], dest=job["dest"], project_files=job["project_files"], **job["options"])
print(Path(built).resolve())
"""


def _versions() -> str:
    from importlib.metadata import version

    return f"pythonfmu3 {version('pythonfmu3')}; pythonfmu {version('pythonfmu')}"


def source_digest3(block: Block3Source) -> str:
    """SHA-256 over the bundled sources (fascdf.build.source_digest) and the generator versions."""
    digest = hashlib.sha256()
    digest.update(source_digest(block.fmi2).encode())
    digest.update(block.script_text().encode())
    digest.update(_versions().encode())
    return digest.hexdigest()


def _pythonfmu_sources(staging: Path) -> Path:
    """pythonfmu's pure-Python files (what pythonfmu's own builder embeds), as a package folder."""
    import pythonfmu

    package = staging / "pythonfmu"
    package.mkdir()
    for source in sorted(Path(pythonfmu.__file__).parent.glob("*.py")):
        shutil.copyfile(source, package / source.name)
    return package


def build_block3(block: Block3Source, out_dir: Path, runtime: str = DEFAULT_RUNTIME) -> Path:
    """Build one block into out_dir/<fmu_name>.fmu (FMI 3.0 Co-Simulation) and return its path.
    runtime "fascdf" puts fascdf's runtime (c/pythonfmu_runtime) in place of pythonfmu3's
    binary; "pythonfmu" keeps the stock one."""
    if check_runtime(runtime) == "fascdf":
        runtime_binary(3)  # no compiler: fail before anything is built
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{block.fmu_name}.fmu"
    with tempfile.TemporaryDirectory(prefix="fascdf_build3_") as staging_name:
        staging = Path(staging_name)
        script = staging / "script" / block.script_name
        script.parent.mkdir()
        script.write_text(block.script_text())
        job = {
            "script": str(script),
            "dest": str(staging / "out"),
            "project_files": [str(block.fmi2.package_dir), str(COMMON_PACKAGE), str(block.fmi2.script_path),
                              str(_pythonfmu_sources(staging))],
            "options": BUILD_OPTIONS,
        }
        env = dict(os.environ, FASCDF_BUILD_DIGEST=source_digest3(block), PYTHONDONTWRITEBYTECODE="1")
        done = subprocess.run([sys.executable, "-c", _BUILDER, json.dumps(job)], cwd=staging, env=env,
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"building {target.name} (FMI 3) failed:\n{done.stderr.strip()}")
        built = Path(done.stdout.strip().splitlines()[-1])
        if built.name != target.name:
            raise RuntimeError(f"pythonfmu3 built {built.name}, expected {target.name}")
        atomic_write(target, zip_bytes(put_runtime(archive_entries(built, exclude=is_left_out), 3, runtime)))
    return target


def build_all_fmi3(out_dir: Path, runtime: str = DEFAULT_RUNTIME) -> list[Path]:
    """Manipulator.fmu, CdfObserver.fmu, FasController.fmu (FMI 3.0) into out_dir."""
    return [build_block3(block, Path(out_dir), runtime) for block in BLOCKS3]


__all__ = ["BLOCKS3", "Block3Source", "PROJECT_ROOT", "build_all_fmi3", "build_block3", "source_digest3"]
