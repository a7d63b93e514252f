"""Session fixtures: the FMUs, built once from the working tree into a pytest tmp dir.

The tests never rely on a previous `fascdf build` and never write into the repository:
`fascdf.build.build_all` is pointed at a directory from `tmp_path_factory`.
"""
from __future__ import annotations

from pathlib import Path

import pytest

#: FMU file stem (= modelName = modelIdentifier) of the paper's three blocks.
FMU_NAMES = ("Manipulator", "CdfObserver", "FasController")
#: Everything `build_all` writes: the three blocks and the rig interface (tests/test_rig.py).
BUILT_FMUS = (*FMU_NAMES, "RigInterface")


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Folder holding the built FMUs (the three blocks and RigInterface.fmu), built once."""
    from fascdf.tools.build.pythonfmu2 import build_all

    out_dir = tmp_path_factory.mktemp("fmus")
    built = [Path(p) for p in build_all(out_dir)]
    assert sorted(p.name for p in built) == sorted(f"{name}.fmu" for name in BUILT_FMUS)
    for path in built:
        assert path.parent == out_dir and path.is_file() and path.stat().st_size > 0
    return out_dir


@pytest.fixture(scope="session")
def fmu_paths(fmu_dir: Path) -> dict[str, Path]:
    """Block name -> absolute path of the built FMU (the paper's three blocks)."""
    return {name: (fmu_dir / f"{name}.fmu").resolve() for name in FMU_NAMES}
