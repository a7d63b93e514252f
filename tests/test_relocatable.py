"""Relocatable Python FMUs (c/pythonfmu_runtime/README.md, "Where Python comes from").

No file of a Python FMU holds a path of the building machine. Where it runs, the runtime
takes the host's own Python (a Python host), else the one FASCDF_PYTHON names, else the
python3 on PATH, and asks it for its libpython and site-packages: fresh environments of
CPython 3.10 to 3.13 with only fmpy, numpy and scipy (tests/python_versions.py, made by
.ci/run) run every Python FMU, FMI 2 and FMI 3, in fmpy (a Python host) and in the native C
hosts (tests/native), with CPython 3.11's outputs. A missing Python, numpy or scipy is one
log line naming the fix; another user (nobody) runs the FMUs from read-only folders, and the
runtime writes nothing into the unpacked FMU.
"""
from __future__ import annotations

import json
import os
import shutil
import site
import stat
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from fmpy import read_model_description
from python_versions import REFERENCE, VERSIONS, missing_reason, python_of

from fascdf.tools.build.blocks import PROJECT_ROOT

NATIVE = Path(__file__).parent / "native"
FMPY_RUN = Path(__file__).parent / "fmpy_run.py"
BLOCKS = ("Manipulator", "CdfObserver", "FasController")
STEPS, STEP = 500, 1e-3
TIMEOUT = 300
#: Measured: every version's outputs equal CPython 3.11's bit for bit, in both hosts (the same
#: numpy and scipy releases in every environment; the FMUs' own arithmetic is IEEE double
#: whatever the version), so the comparison is exact.
AGREEMENT = 0.0

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc) for the native hosts")


def clean_env(**variables: str) -> dict[str, str]:
    """This process's environment without anything that helps an FMU find Python, plus variables."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME") and not k.startswith("FASCDF_")}
    env.update(variables)
    return env


@pytest.fixture(scope="module")
def hosts(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    """FMI version -> the native test host (fmi2_host.c, fmi3_host.c), compiled."""
    folder = tmp_path_factory.mktemp("relocatable_hosts")
    built = {}
    for version in (2, 3):
        binary = folder / f"fmi{version}_host"
        subprocess.run(["cc", "-std=c99", "-O1", f"-I{PROJECT_ROOT / 'c' / 'include' / f'fmi{version}'}",
                        str(NATIVE / f"fmi{version}_host.c"), "-o", str(binary), "-ldl", "-lm"], check=True)
        built[version] = binary
    return built


def unpack(fmu: Path, folder: Path) -> list[str]:
    """Unzip fmu into folder; the native host's group for it: every scalar Real input driven
    with 0.1 + 0.5 sin(3 t), as tests/fmpy_run.py drives it, every scalar Real output printed."""
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    md = read_model_description(str(fmu))
    fmi3 = md.fmiVersion.startswith("3")
    real = "Float64" if fmi3 else "Real"
    scalar = [v for v in md.modelVariables if v.type == real and not getattr(v, "dimensions", None)]
    binary = folder / "binaries" / ("x86_64-linux" if fmi3 else "linux64") / f"{md.coSimulation.modelIdentifier}.so"
    resources = f"{folder / 'resources'}/" if fmi3 else (folder / "resources").as_uri()
    words = ["fmu", str(binary), md.guid, resources, "1"]
    words += [w for v in scalar if v.causality == "input" for w in ("input", str(v.valueReference), "0.1", "0.5", "3")]
    return words + [w for v in scalar if v.causality == "output" for w in ("output", str(v.valueReference))]


def run_native(host: Path, groups: list[list[str]], env: dict[str, str], prefix: tuple[str, ...] = (),
               steps: int = STEPS) -> subprocess.CompletedProcess:
    return subprocess.run([*prefix, str(host), "1", str(steps), repr(STEP), *(w for g in groups for w in g)],
                          capture_output=True, text=True, env=env, timeout=TIMEOUT, check=False)


def native_outputs(done: subprocess.CompletedProcess, n_groups: int) -> list[list[list[float]]]:
    """Group -> the outputs printed after each step; the run must have been clean."""
    assert done.returncode == 0 and done.stdout.endswith("done\n"), f"exit {done.returncode}\n{done.stderr[-3000:]}"
    rows: list[list[list[float]]] = [[] for _ in range(n_groups)]
    for line in done.stdout.splitlines():
        if line.startswith("out "):
            fields = line.split()
            rows[int(fields[2])].append([float(x) for x in fields[5:]])
    return rows


def run_fmpy(python: str, fmus: list[Path], env: dict[str, str], prefix: tuple[str, ...] = (),
             script: Path = FMPY_RUN, steps: int = STEPS) -> dict:
    done = subprocess.run([*prefix, python, str(script), str(steps), repr(STEP), *(str(f) for f in fmus)],
                          capture_output=True, text=True, env=env, timeout=TIMEOUT, check=False)
    assert done.returncode == 0, f"{python}: exit {done.returncode}\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
    return json.loads(done.stdout.splitlines()[-1])


def python_fmus(fmu_dir: Path, fmu3_dir: Path) -> dict[str, Path]:
    """'Manipulator (FMI 2)' -> path, ... for the three blocks in both FMI versions."""
    return {f"{name} (FMI {version})": folder / f"{name}.fmu"
            for version, folder in ((2, fmu_dir), (3, fmu3_dir)) for name in BLOCKS}


# -- nothing of the building machine --------------------------------------------------------------
def build_machine_paths() -> set[str]:
    """The building machine's Python and work tree, as the FMUs must not name them."""
    paths = {sys.prefix, sys.base_prefix, os.path.realpath(sys.executable), str(PROJECT_ROOT),
             sysconfig.get_config_var("LIBDIR") or sys.base_prefix, *site.getsitepackages(),
             tempfile.gettempdir() + "/fascdf_"}
    pyenv = Path(os.environ.get("PYENV_ROOT") or Path.home() / ".pyenv")
    if pyenv.is_dir():
        paths.add(str(pyenv))
    return {p for p in paths if len(p) > 4}


def test_no_build_machine_path_in_any_file_of_the_python_fmus(fmu_dir: Path, fmu3_dir: Path) -> None:
    paths = build_machine_paths()
    assert sys.base_prefix in paths and str(PROJECT_ROOT) in paths
    fmus = [*sorted(fmu_dir.glob("*.fmu")), *sorted(fmu3_dir.glob("*.fmu"))]
    assert len(fmus) == 7  # four FMI 2 (the blocks and RigInterface), three FMI 3
    for fmu in fmus:
        with zipfile.ZipFile(fmu) as archive:
            for name in archive.namelist():
                data = archive.read(name)
                found = [p for p in paths if p.encode() in data]
                assert not found, f"{fmu.name}: {name} holds {found}"


# -- any CPython 3.10 to 3.13, in a Python host and in the native hosts --------------------------
#: RigInterface's outputs compared between versions: the plant's, from the rig emulator (its
#: link counters and timings differ from run to run).
RIG_COMPARED = 4
RIG = "RigInterface (FMI 2)"


def rig_runs(python: str, rig: Path, port: int, host: Path, folder: Path) -> dict[str, list]:
    """RigInterface against the rig emulator, in fmpy and in the native host, one after the other."""
    md = read_model_description(str(rig))
    vr = next(v.valueReference for v in md.modelVariables if v.name == "port")
    group = unpack(rig, folder)
    group[5:5] = ["integer", str(vr), str(port)]
    native = run_native(host, [group], clean_env(FASCDF_PYTHON=python))
    in_fmpy = run_fmpy(python, [Path(f"{rig}#port={port}")], clean_env())
    return {"fmpy": next(iter(in_fmpy["outputs"].values())), "native": native_outputs(native, 1)[0]}


def libpython_loaded(folder: Path) -> set[str]:
    """The libpython files the runtime loaded with dlopen, from the dynamic linker's log
    (LD_DEBUG=files, written into folder by LD_DEBUG_OUTPUT, one file per process)."""
    return {word.split("/")[-1] for log in folder.glob("ld.*") for line in log.read_text().splitlines()
            if "dynamically loaded by" in line for word in line.split()
            if word.startswith("file=") and "/libpython3." in word}


@pytest.fixture(scope="module")
def version_runs(fmu_dir: Path, fmu3_dir: Path, hosts: dict[int, Path], rig_port: int,
                 tmp_path_factory: pytest.TempPathFactory) -> Iterator:
    """version -> {'fmpy' / 'native': {FMU label: outputs per step}}, each version run once."""
    fmus = python_fmus(fmu_dir, fmu3_dir)
    done: dict[str, dict[str, dict[str, list]]] = {}

    def runs(version: str) -> dict[str, dict[str, list]]:
        reason = missing_reason(version)
        if reason:
            pytest.skip(reason)
        if version not in done:
            python = str(python_of(version))
            folder = tmp_path_factory.mktemp(f"python{version}")
            labels = {fmi: [label for label in fmus if label.endswith(f"(FMI {fmi})")] for fmi in (2, 3)}
            groups = {fmi: [unpack(fmus[label], folder / f"{fmi}-{label.split()[0]}") for label in labels[fmi]]
                      for fmi in (2, 3)}
            logs = {fmi: folder / f"ld{fmi}" for fmi in (2, 3)}  # which libpython the runtime loads
            for log in logs.values():
                log.mkdir()
            # one process per FMI version: a process that has imported an FMI 2 FMU's fascdf_common
            # (which leaves out the FMI 3 glue) cannot then import an FMI 3 FMU's
            with ThreadPoolExecutor(max_workers=2) as pool:
                in_fmpy = {fmi: pool.submit(run_fmpy, python, [fmus[label] for label in labels[fmi]], clean_env())
                           for fmi in (2, 3)}
                native = {fmi: pool.submit(run_native, hosts[fmi], groups[fmi],
                                           clean_env(FASCDF_PYTHON=python, LD_DEBUG="files",
                                                     LD_DEBUG_OUTPUT=str(logs[fmi] / "ld")))
                          for fmi in (2, 3)}
                by_label, native_rows = {}, {}
                for fmi in (2, 3):
                    answer = in_fmpy[fmi].result()
                    assert answer["python"].startswith(version + ".")
                    by_label.update(zip(labels[fmi], answer["outputs"].values()))
                    native_run = native[fmi].result()
                    assert libpython_loaded(logs[fmi]) == {f"libpython{version}.so.1.0"}, version
                    native_rows.update(zip(labels[fmi], native_outputs(native_run, len(labels[fmi]))))
            rig = rig_runs(python, fmu_dir / "RigInterface.fmu", rig_port, hosts[2], folder / "rig")
            by_label[RIG], native_rows[RIG] = rig["fmpy"], rig["native"]
            done[version] = {"fmpy": by_label, "native": native_rows}
        return done[version]

    yield runs


def difference(rows: list, reference: list) -> float:
    """max over steps and outputs of |a - b| / max |reference output| (1 where that is 0)."""
    assert len(rows) == len(reference) == STEPS and all(len(a) == len(b) for a, b in zip(rows, reference))
    scale = [max(abs(row[j]) for row in reference) or 1.0 for j in range(len(reference[0]))]
    return max(abs(a - b) / scale[j] for row, ref in zip(rows, reference) for j, (a, b) in enumerate(zip(row, ref)))


@pytest.mark.slow
@pytest.mark.parametrize("version", VERSIONS)
def test_every_python_fmu_runs_in_each_python_version_with_the_outputs_of_3_11(version: str, version_runs) -> None:
    """fmpy in that version's environment (the runtime joins it) and the native hosts with
    FASCDF_PYTHON naming it (the runtime loads its libpython, and no other, and starts it);
    RigInterface against the rig emulator (UDP, lockstep) in both."""
    reference = version_runs(REFERENCE)["fmpy"]
    runs = version_runs(version)
    assert set(reference) == {*python_fmus(Path(), Path()), RIG}
    for host in ("fmpy", "native"):
        for label, rows in runs[host].items():
            expected = reference[label]
            if label == RIG:
                rows, expected = [r[:RIG_COMPARED] for r in rows], [r[:RIG_COMPARED] for r in expected]
            assert any(v != 0.0 for row in expected for v in row), label  # something to compare
            worst = difference(rows, expected)
            print(f"CPython {version}, {host}, {label}: max |difference| / max |output| vs 3.11 fmpy = {worst:.3g}")
            assert worst <= AGREEMENT, (version, host, label, worst)


# -- what is found, and what a missing Python or package says -------------------------------------
def bare_environment(folder: Path, without: tuple[str, ...]) -> Path:
    """A venv of this Python (no pip) whose site-packages links to this environment's, except the
    distributions named in `without` (numpy, scipy): a Python that lacks exactly those."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(folder)], check=True, timeout=TIMEOUT)
    python = folder / "bin" / "python"
    target = Path(subprocess.run([str(python), "-c", "import site; print(site.getsitepackages()[0])"],
                                 capture_output=True, text=True, check=True).stdout.strip())
    ours = Path(next(p for p in site.getsitepackages() if (Path(p) / "numpy").is_dir()))
    for entry in ours.iterdir():
        if not entry.name.lower().startswith(without) and not (target / entry.name).exists():
            (target / entry.name).symlink_to(entry)
    return python


def fmu_messages(stderr: str) -> list[str]:
    """What the FMU logged (the native hosts print each message as '[... status S category] text')."""
    return [line for line in stderr.splitlines() if line.startswith("[")]


@pytest.fixture(scope="module")
def observers(fmu_dir: Path, fmu3_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[int, list[str]]:
    """FMI version -> the native host's group of the unpacked CdfObserver."""
    folder = tmp_path_factory.mktemp("relocatable_observer")
    return {version: unpack(where / "CdfObserver.fmu", folder / str(version))
            for version, where in ((2, fmu_dir), (3, fmu3_dir))}


@pytest.mark.parametrize("missing", ["numpy", "scipy"])
def test_a_missing_package_is_one_line_naming_the_python_and_the_fix(
        missing: str, hosts: dict[int, Path], observers: dict[int, list[str]], tmp_path: Path) -> None:
    python = bare_environment(tmp_path / "bare", ("numpy", "scipy") if missing == "numpy" else ("scipy",))
    for version in (2, 3):
        done = run_native(hosts[version], [observers[version]], clean_env(FASCDF_PYTHON=str(python)), steps=1)
        assert done.returncode == 1 and f"fmi{version}Instantiate" in done.stderr, done.stderr
        messages = fmu_messages(done.stderr)
        assert len(messages) == 1, messages
        assert f"ModuleNotFoundError: No module named '{missing}'" in messages[0]
        assert (f"[the FMU runs in {python} (found as FASCDF_PYTHON): install {missing} there ({python} -m pip "
                f"install {missing}) or set FASCDF_PYTHON to a Python that has it]") in messages[0], messages


def test_in_a_python_host_a_missing_package_names_the_hosts_own_python(fmu_dir: Path, tmp_path: Path) -> None:
    """fmpy in a Python without scipy: the runtime joins that Python, so the fix is to install
    scipy there (FASCDF_PYTHON and FASCDF_PYTHON_SITE_PACKAGES do nothing in a Python host)."""
    python = bare_environment(tmp_path / "bare", ("scipy",))
    done = subprocess.run([str(python), str(FMPY_RUN), "1", repr(STEP), str(fmu_dir / "CdfObserver.fmu")],
                          capture_output=True, text=True, env=clean_env(FASCDF_PYTHON=sys.executable),
                          timeout=TIMEOUT, check=False)
    text = done.stdout + done.stderr
    assert done.returncode != 0 and "ModuleNotFoundError: No module named 'scipy'" in text, text[-3000:]
    assert (f"[the FMU runs in this host's own Python, {python}: install scipy there ({python} -m pip install "
            "scipy); FASCDF_PYTHON has no effect in a Python host]") in text, text[-3000:]
    assert "FASCDF_PYTHON_SITE_PACKAGES" not in text


def old_pythons() -> list[Path]:
    """Pythons the runtime must refuse (2.7, 3.9), where pyenv has them."""
    root = Path(os.environ.get("PYENV_ROOT") or Path.home() / ".pyenv")
    return [found[-1] for found in (sorted(root.glob("versions/2.7.*/bin/python2.7")),
                                    sorted(root.glob("versions/3.9.*/bin/python3.9"))) if found]


def test_no_python_or_an_unusable_one_is_one_line_naming_what_to_set(hosts: dict[int, Path],
                                                                     observers: dict[int, list[str]],
                                                                     tmp_path: Path) -> None:
    empty = tmp_path / "no_python_here"
    empty.mkdir()
    cases = {"no python3 on PATH": (clean_env(PATH=str(empty)),
                                    "no Python found: FASCDF_PYTHON is not set and there is no python3 on PATH; "
                                    "install CPython 3.10 or later with numpy and scipy, or set FASCDF_PYTHON"),
             "FASCDF_PYTHON names nothing": (clean_env(FASCDF_PYTHON=str(empty / "python")),
                                             f"FASCDF_PYTHON={empty / 'python'} cannot be run (No such file or "
                                             "directory): set it to the python executable of a CPython 3.10")}
    for old in old_pythons():
        version = old.name.removeprefix("python")
        cases[f"Python {version}"] = (clean_env(FASCDF_PYTHON=str(old)),
                                      f"{old} (FASCDF_PYTHON) is Python {version}; the FMU needs CPython 3.10 or later")
    for case, (env, expected) in cases.items():
        for version in (2, 3):
            done = run_native(hosts[version], [observers[version]], env, steps=1)
            messages = fmu_messages(done.stderr)
            assert done.returncode == 1 and len(messages) == 1, (case, done.stderr)
            assert expected in messages[0], (case, messages)


def test_fascdf_python_comes_before_path_and_a_python_host_keeps_its_own(hosts: dict[int, Path],
                                                                         observers: dict[int, list[str]],
                                                                         fmu_dir: Path, tmp_path: Path) -> None:
    bare = bare_environment(tmp_path / "bare", ("numpy", "scipy"))  # a python3 on PATH that cannot run the FMU
    path = f"{bare.parent}:{os.environ.get('PATH', '')}"
    ours = Path(sys.executable).parent
    for version in (2, 3):
        chosen = run_native(hosts[version], [observers[version]], clean_env(PATH=path, FASCDF_PYTHON=sys.executable),
                            steps=3)
        assert len(native_outputs(chosen, 1)[0]) == 3
        on_path = run_native(hosts[version], [observers[version]], clean_env(PATH=f"{ours}:{path}"), steps=3)
        assert native_outputs(on_path, 1) == native_outputs(chosen, 1)
    hosted = run_fmpy(sys.executable, [fmu_dir / "CdfObserver.fmu"], clean_env(FASCDF_PYTHON=str(tmp_path / "nothing")),
                      steps=3)
    assert len(next(iter(hosted["outputs"].values()))) == 3


# -- another user, read-only folders, nothing written ---------------------------------------------
def snapshot(folder: Path) -> dict[str, tuple[int, int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_mode, p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*"))}


def make_read_only(folder: Path) -> None:
    for path in [folder, *folder.rglob("*")]:
        mode = path.stat().st_mode
        path.chmod(mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH) | stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH
                   | (stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH if path.is_dir() or mode & stat.S_IXUSR else 0))


def other_user() -> tuple[str, ...]:
    """The command prefix that runs a command as user nobody (as root), or none (another user already)."""
    if os.geteuid() != 0:
        return ()
    if shutil.which("setpriv") is None:
        pytest.skip("running the FMUs as user nobody needs setpriv (Debian: apt-get install util-linux)")
    return ("setpriv", "--reuid=nobody", "--regid=nogroup", "--clear-groups", "--")


def python_for_other_user(prefix: tuple[str, ...]) -> tuple[str, str]:
    """A Python that the other user can run and a site-packages folder with fmpy, numpy and scipy
    (of the same version) it can read: (python, folder for PYTHONPATH)."""
    wanted = f"{sys.version_info[0]}.{sys.version_info[1]}"
    folders = [p for p in site.getsitepackages() if (Path(p) / "numpy").is_dir()]
    if not missing_reason(wanted):
        folders.append(str(next(python_of(wanted).parents[1].glob("lib/python*/site-packages"))))
    for python in (sys.executable, "/usr/bin/python3", shutil.which("python3") or "python3"):
        for folder in folders:
            # the user must be able to read the interpreter itself, not only start it (a pyenv build
            # under a home folder of mode 700 may start, then fail to find its own files)
            probe = subprocess.run([*prefix, python, "-c", "import os, sys, fmpy, numpy, scipy; print('%d.%d' % "
                                    "sys.version_info[:2], os.access(os.path.realpath(sys.executable), os.R_OK))"],
                                   capture_output=True, text=True, check=False,
                                   env=clean_env(PYTHONPATH=folder, HOME="/nonexistent"))
            if probe.returncode == 0 and probe.stdout.split() == [wanted, "True"]:
                return python, folder
    pytest.skip(f"no CPython {wanted} with fmpy, numpy and scipy that user nobody can run and read (pyenv's "
                f"Pythons under {Path.home()} are not readable by others: install python3 from the system's "
                "packages, or run `python tests/python_versions.py` as root for /var/cache/fascdf-pythons)")


@pytest.mark.slow
def test_another_user_runs_the_fmus_from_read_only_folders_and_nothing_is_written(
        fmu_dir: Path, fmu3_dir: Path, hosts: dict[int, Path]) -> None:
    prefix = other_user()
    python, folder = python_for_other_user(prefix)
    shared = Path(tempfile.mkdtemp(prefix="fascdf_readonly_"))
    try:
        shared.chmod(0o755)
        fmus = {2: fmu_dir / "Manipulator.fmu", 3: fmu3_dir / "Manipulator.fmu"}
        for version, fmu in fmus.items():
            (shared / f"fmi{version}").mkdir()
            shutil.copy(fmu, shared / f"fmi{version}" / fmu.name)
            shutil.copy(hosts[version], shared / hosts[version].name)
        shutil.copy(FMPY_RUN, shared / FMPY_RUN.name)
        groups = {version: unpack(fmus[version], shared / "unpacked" / str(version)) for version in fmus}
        reference = {version: native_outputs(run_native(hosts[version], [groups[version]],
                                                        clean_env(FASCDF_PYTHON=sys.executable), steps=50), 1)
                     for version in fmus}
        unpacked = shared / "unpacked"
        assert not list(unpacked.rglob("__pycache__")), "the runtime started here wrote bytecode"
        make_read_only(shared)
        before = snapshot(shared)
        env = clean_env(FASCDF_PYTHON=python, PYTHONPATH=folder, HOME="/nonexistent", TMPDIR="/tmp")
        for version in fmus:
            host = shared / hosts[version].name
            done = run_native(host, [groups[version]], env, prefix=prefix, steps=50)
            assert native_outputs(done, 1) == reference[version], done.stderr[-3000:]
        for version in fmus:  # fmpy reads the FMU from its read-only folder and unpacks it into TMPDIR
            fmu = shared / f"fmi{version}" / fmus[version].name
            in_fmpy = run_fmpy(python, [fmu], env, prefix=prefix, script=shared / FMPY_RUN.name, steps=50)
            assert in_fmpy["outputs"][str(fmu)] == reference[version][0]
        assert snapshot(shared) == before  # nothing written beside the FMUs or into the unpacked ones
    finally:
        for path in [shared, *shared.rglob("*")]:
            if path.is_dir():
                path.chmod(0o755)
        shutil.rmtree(shared)


def test_a_python_host_writes_no_bytecode_into_the_unpacked_fmu(fmu_dir: Path, fmu3_dir: Path,
                                                                 tmp_path: Path) -> None:
    """fmpy (a Python host that writes bytecode) joined by the runtime: the FMU's modules are
    imported with sys.dont_write_bytecode set, so its writable resources stay as unpacked."""
    fmus = []
    for version, where in ((2, fmu_dir), (3, fmu3_dir)):
        (tmp_path / str(version)).mkdir()
        fmus.append(shutil.copy(where / "CdfObserver.fmu", tmp_path / str(version) / "CdfObserver.fmu"))
    env = clean_env(FMPY_RUN_UNPACK_BESIDE="1")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    for fmu in fmus:
        run_fmpy(sys.executable, [Path(fmu)], env, steps=2)
    unpacked = sorted(tmp_path.glob("*/CdfObserver_unpacked"))
    assert len(unpacked) == 2 and all((u / "resources" / "fascdf_common").is_dir() for u in unpacked)
    written = [p for u in unpacked for p in u.rglob("*") if p.name == "__pycache__" or p.suffix == ".pyc"]
    assert not written, written


MIXED_VERSIONS = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
slaves = []
for path in sys.argv[1:]:
    folder = extract(path)
    md = read_model_description(folder)
    kind = FMU3Slave if md.fmiVersion.startswith("3") else FMU2Slave
    slave = kind(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                 instanceName=f"s{len(slaves)}")
    slave.instantiate()
    if kind is FMU2Slave:
        slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slaves.append(slave)
for slave in slaves:
    slave.doStep(0.0, 1e-3)
print("stepped", len(slaves))
"""


@pytest.mark.parametrize("first", [2, 3])
def test_fmi2_and_fmi3_python_fmus_live_in_one_process_in_either_order(fmu_dir: Path, fmu3_dir: Path,
                                                                        first: int, tmp_path: Path) -> None:
    """Every Python FMU of a process imports the one fascdf_common the first one brought (they
    share sys.modules), so each FMU bundles all of it: an FMI 2 FMU once left out the FMI 3 glue,
    and an FMI 3 FMU instantiated after it failed with No module named 'fascdf_common.fmi3_slave'
    (in a Python without fascdf: the project's own venv would find the repository's copy)."""
    reason = missing_reason(REFERENCE)
    if reason:
        pytest.skip(reason)
    fmus = [fmu_dir / "Manipulator.fmu", fmu3_dir / "CdfObserver.fmu"]
    done = subprocess.run([str(python_of(REFERENCE)), "-c", MIXED_VERSIONS, *map(str, fmus[::1 if first == 2 else -1])],
                          capture_output=True, text=True, env=clean_env(), cwd=tmp_path, timeout=TIMEOUT, check=False)
    assert done.returncode == 0 and "stepped 2" in done.stdout, (done.stdout + done.stderr)[-3000:]
