"""Session fixtures: the three FMUs, built once from the working tree into a pytest tmp dir.

The tests never rely on a previous `fascdf build` and never write into the repository:
`fascdf.build.build_all` is pointed at a directory from `tmp_path_factory`.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

#: FMU file stem (= modelName = modelIdentifier) of each block.
FMU_NAMES = ("Manipulator", "CdfObserver", "FasController", "RigInterface")


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Folder holding Manipulator.fmu, CdfObserver.fmu and FasController.fmu, built once."""
    from fascdf.build import build_all

    out_dir = tmp_path_factory.mktemp("fmus")
    # build_block() leaves FASCDF_BUILD_DIGEST in os.environ; keep the session clean.
    saved = os.environ.get("FASCDF_BUILD_DIGEST")
    try:
        built = [Path(p) for p in build_all(out_dir)]
    finally:
        if saved is None:
            os.environ.pop("FASCDF_BUILD_DIGEST", None)
        else:
            os.environ["FASCDF_BUILD_DIGEST"] = saved
    assert sorted(p.name for p in built) == sorted(f"{name}.fmu" for name in FMU_NAMES)
    for path in built:
        assert path.parent == out_dir and path.is_file() and path.stat().st_size > 0
    return out_dir


@pytest.fixture(scope="session")
def fmu_paths(fmu_dir: Path) -> dict[str, Path]:
    """FMU name -> absolute path of the built FMU."""
    return {name: (fmu_dir / f"{name}.fmu").resolve() for name in FMU_NAMES}
