"""Session fixtures: the FMUs, built once from the working tree into a pytest tmp dir.

The tests never rely on a previous `fascdf build` and never write into the repository:
`fascdf.build.build_all` is pointed at a directory from `tmp_path_factory`.

The suite runs on two cores with pytest-xdist (`-n 2 --dist loadgroup`, pyproject.toml's
addopts): each test module is one xdist group, so its module fixtures run once, on one worker
(modules sharing module-level state name a common group with `pytestmark =
pytest.mark.xdist_group("...")`); the session builds below are made once per run, by whichever
worker needs them first, under a file lock, and used by both.
"""
from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

#: FMU file stem (= modelName = modelIdentifier) of the paper's three blocks.
FMU_NAMES = ("Manipulator", "CdfObserver", "FasController")
#: Everything `build_all` writes: the three blocks and the rig interface (tests/test_rig.py).
BUILT_FMUS = (*FMU_NAMES, "RigInterface")
#: Modules that share module-level state, run in one xdist group (one worker): the 30 s
#: paper runs of compiled_support.cached_run.
SHARED_GROUPS = {"test_compiled_blocks": "paper_runs", "test_compiled_system": "paper_runs",
                 "test_master": "paper_runs", "test_reference": "paper_runs"}
#: The groups that run longest, handed out first so that the two workers end together
#: (measured with --durations, 2026-12-19: 160 s down to 50 s each on a loaded machine); the
#: others follow in collection order.
LONG_FIRST = ("test_compiled_fmus", "test_benchmark_scripts", "paper_runs", "test_runtime", "test_rig_opcua",
              "test_native_host", "test_runtime_threads", "test_sweep", "test_everyday", "test_rig",
              "test_conformance", "test_benchmark")


@pytest.hookimpl(tryfirst=True)
def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the master's loop library once, before xdist starts its workers (in the controller,
    or in the only process): with a cold cache the two workers otherwise compiled it at the same
    time, and test_native_loop's runs then failed in 3 of 4 cold-cache trials (its ToyInterrupt
    FMU could not be loaded); a warm cache never failed."""
    if hasattr(session.config, "workerinput"):
        return
    from fascdf.sim.loop_library import LoopLibraryUnavailable, library_path

    try:
        library_path()
    except LoopLibraryUnavailable:
        pass   # no compiler here: the tests that need the library say so themselves


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Every test without an xdist group gets its module's; the longest groups go first."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(SHARED_GROUPS.get(item.path.stem, item.path.stem)))
    rank = {name: k for k, name in enumerate(LONG_FIRST)}

    def group(item: pytest.Item) -> str:
        return "_".join(sorted(str(m.args[0]) for m in item.iter_markers("xdist_group")))

    items.sort(key=lambda item: rank.get(group(item), len(rank)))


def built_once(tmp_path_factory: pytest.TempPathFactory, name: str, build: Callable[[Path], None]) -> Path:
    """A folder that build(folder) fills, once per run: alone, a new folder of this session;
    under pytest-xdist, one folder in the run's common temporary folder, built by the first
    worker to take its lock while the other waits (the builds cost more than the wait)."""
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        out_dir = tmp_path_factory.mktemp(name)
        build(out_dir)
        return out_dir
    root = tmp_path_factory.getbasetemp().parent  # the run's, shared by its workers
    out_dir, done = root / name, root / f"{name}.built"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if not done.exists():
            shutil.rmtree(out_dir, ignore_errors=True)
            out_dir.mkdir()
            build(out_dir)
            done.touch()
    return out_dir


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Folder holding the built FMUs (the three blocks and RigInterface.fmu), built once."""
    from fascdf.tools.build.pythonfmu2 import build_all

    def build(out_dir: Path) -> None:
        built = [Path(p) for p in build_all(out_dir)]
        assert sorted(p.name for p in built) == sorted(f"{name}.fmu" for name in BUILT_FMUS)
        for path in built:
            assert path.parent == out_dir and path.is_file() and path.stat().st_size > 0

    return built_once(tmp_path_factory, "fmus", build)


@pytest.fixture(scope="session")
def stock_fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same four FMUs built with pythonfmu's own binary (the baseline of the runtime tests), once."""
    from fascdf.tools.build.pythonfmu2 import build_all

    def build(out_dir: Path) -> None:
        saved = os.environ.get("FASCDF_BUILD_DIGEST")
        built = [Path(p) for p in build_all(out_dir, runtime="pythonfmu")]
        assert os.environ.get("FASCDF_BUILD_DIGEST") == saved
        assert sorted(p.name for p in built) == sorted(f"{name}.fmu" for name in BUILT_FMUS)

    return built_once(tmp_path_factory, "stock_fmus", build)


@pytest.fixture(scope="session")
def fmu_paths(fmu_dir: Path) -> dict[str, Path]:
    """Block name -> absolute path of the built FMU (the paper's three blocks)."""
    return {name: (fmu_dir / f"{name}.fmu").resolve() for name in FMU_NAMES}


@pytest.fixture(scope="session")
def fmu3_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Manipulator.fmu, CdfObserver.fmu, FasController.fmu as FMI 3.0 (pythonfmu3), built once."""
    from fascdf.tools.build.pythonfmu3 import build_all_fmi3

    def build(out_dir: Path) -> None:
        saved = os.environ.get("FASCDF_BUILD_DIGEST")
        built = build_all_fmi3(out_dir)
        assert os.environ.get("FASCDF_BUILD_DIGEST") == saved  # the build runs in subprocesses
        assert [p.name for p in built] == [f"{n}.fmu" for n in FMU_NAMES]
        assert all(p.parent == out_dir and p.stat().st_size > 0 for p in built)

    return built_once(tmp_path_factory, "fmus3", build)


@pytest.fixture(scope="session")
def compiled_dirs(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    """FMI version -> folder with ManipulatorC.fmu, CdfObserverC.fmu, FasControllerC.fmu (c/), built once."""
    from fascdf.tools.build.compiled import build_all_compiled

    def build(version: int) -> Callable[[Path], None]:
        def build_version(out_dir: Path) -> None:
            built = build_all_compiled(out_dir, version)
            assert [p.name for p in built] == [f"{n}C.fmu" for n in FMU_NAMES]

        return build_version

    return {version: built_once(tmp_path_factory, f"compiled{version}", build(version)) for version in (2, 3)}


@pytest.fixture(scope="session")
def python_dirs(fmu_dir: Path, fmu3_dir: Path) -> dict[int, Path]:
    """FMI version -> folder with the pythonfmu builds of the three blocks."""
    return {2: fmu_dir, 3: fmu3_dir}


@pytest.fixture(scope="session")
def compiled_trees(tmp_path_factory: pytest.TempPathFactory, python_dirs: dict[int, Path],
                   compiled_dirs: dict[int, Path]) -> dict[int, Path]:
    """FMI version -> a folder with fmus/ (both builds of that version) and a copy of scenarios/."""
    from compiled_support import make_tree

    return {version: make_tree(tmp_path_factory.mktemp(f"tree{version}"), python_dirs[version],
                               compiled_dirs[version]) for version in (2, 3)}


@pytest.fixture(scope="module")
def rig_port():
    """A lockstep rig emulator on a free loopback port, for a test module's RigInterface runs."""
    from fascdf.tools.build.blocks import PROJECT_ROOT

    process = subprocess.Popen([sys.executable, "-m", "fascdf.tools.rig_emulator", "--port", "0"], cwd=PROJECT_ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = process.stdout.readline()
        assert "listening on 127.0.0.1:" in line, line
        yield int(line.split("listening on 127.0.0.1:")[1].split()[0])
    finally:
        process.kill()
        process.wait(timeout=10)
