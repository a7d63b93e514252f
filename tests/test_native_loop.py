"""The master's compiled inner loop (c/master_loop, fascdf.sim.native_loop) against its Python loop.

Both loops run the same schedule on the same FMUs: they must give the same bits (signals,
times, indexes), stop at the same step with the same message on every kind of failure,
stop on Ctrl-C through the same flag, and report the same pacing statistics.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from test_master import scenario_copy
from toy_c_fmus import build_toy

from fascdf.cli import main
from fascdf.errors import UserError
from fascdf.fmi.native import python_binary_problem
from fascdf.sim.master import RunResult, choose_loop, run_system
from fascdf.sim.results import compute_indexes
from fascdf.sim.scenario import load_scenario
from fascdf.sim.system import System, assemble

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")

REPO = Path(__file__).resolve().parent.parent

INTERRUPT_SLAVE = '''
import os
import signal
from fascdf_common.block_glue import VariableSpec
from fascdf_common.fmi2_slave import BlockSlave


class ToyInterrupt(BlockSlave):
    """y = t + h; sends itself SIGINT (as a Ctrl-C would) or fails, from a given time on."""

    output_dependencies = {"y": ()}
    sent = False

    @classmethod
    def variables(cls):
        return [
            VariableSpec("y", "output", 0.0, "t + h"),
            VariableSpec("interrupt_at", "parameter", 1e300, "SIGINT from this time on"),
            VariableSpec("fail_at", "parameter", 1e300, "doStep fails from this time on"),
        ]

    def do_step(self, current_time, step_size):
        if current_time + step_size > self.values["fail_at"]:
            self.fail(f"injected failure at t = {current_time}")
            return False
        if current_time + step_size > self.values["interrupt_at"] and not self.sent:
            self.sent = True
            os.kill(os.getpid(), signal.SIGINT)
        self.values["y"] = current_time + step_size
        return True
'''


@pytest.fixture(scope="module")
def toys(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Compiled toys (FMI 3: A, B; FMI 2: C) and a pythonfmu toy that interrupts or fails."""
    from pythonfmu.builder import FmuBuilder

    from fascdf.tools.build.blocks import COMMON_PACKAGE

    folder = tmp_path_factory.mktemp("native_toys")
    paths = {name: build_toy(folder, version, name) for version, name in ((3, "ToyA"), (3, "ToyB"), (2, "ToyC"))}
    script = folder / "scripts" / "toy_interrupt_slave.py"
    script.parent.mkdir()
    script.write_text(INTERRUPT_SLAVE)
    paths["ToyInterrupt"] = Path(FmuBuilder.build_FMU(script, dest=folder, project_files=[COMMON_PACKAGE]))
    return paths


def toy_scenario(folder: Path, toys: dict[str, Path], stop: float = 0.1, step: float = 1e-3, interval: int = 3,
                 extra: str = "") -> Path:
    """FMI 3 array elements and Float32 in both directions, held and direct links, a scale,
    an FMI 2 component, a pythonfmu component; recorded every `interval` steps."""
    text = f"""
connections = [
  "a.c -> b.u[2]",
  "b.s -> c.w",
  {{ connect = "a.y[1] -> b.w", scale = 0.3 }},
  "b.y[2] -> c.u",
  {{ connect = "c.y -> a.w", scale = -0.7 }},
  "p.y -> a.u[3]",
]
[experiment]
stop_time = {stop}
step = {step}
[components.a]
fmu = "{toys['ToyA'].as_posix()}"
parameters = {{ gain = 1.5, "u[1]" = 0.25 }}
[components.b]
fmu = "{toys['ToyB'].as_posix()}"
parameters = {{ "u[1]" = -0.5, "u[3]" = 0.125 }}
[components.c]
fmu = "{toys['ToyC'].as_posix()}"
[components.p]
fmu = "{toys['ToyInterrupt'].as_posix()}"
[record]
signals = ["a.y[2]", "a.y[1]", "b.*", "c.s", "a.s", "c.y", "c.c"]
interval = {interval}
{extra}
"""
    path = folder / "toys.toml"
    path.write_text(text)
    return path


def both(system: System, **options: object) -> tuple[RunResult, RunResult]:
    python = run_system(system, loop="python", **options)
    native = run_system(system, loop="native", **options)
    assert python.loop == "python" and native.loop == "native"
    return python, native


def assert_same_bits(python: RunResult, native: RunResult) -> None:
    assert (native.steps_done, native.completed, native.error) == (python.steps_done, python.completed, python.error)
    assert list(native.signals) == list(python.signals)
    np.testing.assert_array_equal(native.times, python.times)
    for name, values in python.signals.items():
        assert values.shape == native.signals[name].shape, name
        assert values.tobytes() == native.signals[name].tobytes(), name  # every bit, NaN included


# -- the same bits ---------------------------------------------------------------------------------------
BLOCKS = (("plant", "Manipulator"), ("observer", "CdfObserver"), ("controller", "FasController"))


@pytest.mark.parametrize("label", ["fmi2", "c_plant", "fmi3", "mixed", "compiled2", "compiled3", "compiled_mixed"])
def test_paper_system_same_bits(label: str, fmu_dir: Path, fmu3_dir: Path, compiled_dirs: dict[int, Path],
                                tmp_path: Path) -> None:
    """0.2 s of the paper system at 1e-4 s: FMI 2 (pythonfmu), with the compiled plant, FMI 3
    (pythonfmu3, arrays), FMI 3 plant with FMI 2 observer and controller, the three compiled
    blocks in FMI 2 and in FMI 3, and compiled FMI 3 blocks with a pythonfmu controller."""
    path = scenario_copy("paper_sim_d2", fmu_dir, tmp_path)
    swaps: dict[str, Path] = {}
    if label == "c_plant":
        swaps = {"plant": compiled_dirs[2] / "ManipulatorC.fmu"}
    elif label.startswith("compiled"):
        folder = compiled_dirs[2 if label == "compiled2" else 3]
        swaps = {name: folder / f"{fmu}C.fmu" for name, fmu in BLOCKS[:2 if label == "compiled_mixed" else 3]}
    elif label == "fmi3":
        swaps = {name: fmu3_dir / f"{fmu}.fmu" for name, fmu in BLOCKS}
    elif label == "mixed":
        swaps = {"plant": fmu3_dir / "Manipulator.fmu"}
    system = assemble(load_scenario(path), {}, 0.2, swaps=swaps)
    python, native = both(system)
    assert python.completed and python.steps_done == 2000
    assert_same_bits(python, native)
    assert compute_indexes(system, native) == compute_indexes(system, python)


def test_toy_system_same_bits(toys: dict[str, Path], tmp_path: Path) -> None:
    """Array elements set and read in part (read-modify-write), Float32 in and out, scales,
    FMI 2 + FMI 3 + pythonfmu, recording every 3rd step (100 steps: rows 0, 3, ..., 99)."""
    system = assemble(load_scenario(toy_scenario(tmp_path, toys)))
    python, native = both(system)
    assert python.completed, python.error
    assert len(python.times) == 100 // 3 + 1
    assert_same_bits(python, native)
    s = native.signals
    # the signals are not trivial: b.u[2] = a.c = t, b.y[2] = 2 t, c.y = 2 b.y[2]
    np.testing.assert_allclose(s["b.y[2]"], 2 * native.times, rtol=1e-15)
    np.testing.assert_allclose(s["c.y"], 4 * native.times, rtol=1e-15)
    assert s["b.y[1]"][-1] == -1.0 and s["b.y[3]"][-1] == 0.25            # u[1], u[3] kept their values
    for name in ("a.s", "b.s"):  # Float32 outputs: varying, every value a float32 widened exactly
        assert np.ptp(s[name]) > 0 and np.array_equal(s[name].astype(np.float32).astype(np.float64), s[name])


def test_record_interval_and_scale_on_the_paper_system(fmu_dir: Path, tmp_path: Path) -> None:
    path = scenario_copy("paper_sim_d2", fmu_dir, tmp_path)
    text = path.read_text().replace("interval = 1", "interval = 7")
    text = text.replace('"plant.y -> observer.y"', '{ connect = "plant.y -> observer.y", scale = 1.0000001 }')
    path.write_text(text)
    system = assemble(load_scenario(path), {}, 0.1)
    python, native = both(system)
    assert python.completed and len(python.times) == 1000 // 7 + 1
    assert_same_bits(python, native)


# -- the same failures -----------------------------------------------------------------------------------
@pytest.mark.parametrize("component, kind, expected", [
    ("a", 1, "a at t = 0.05 s: fmi3DoStep failed ([Error] injected fault: doStep fails at t = 0.05)"),
    ("c", 1, "c at t = 0.05 s: fmi2DoStep failed ([Error] injected fault: doStep fails at t = 0.05)"),
    ("a", 2, "diverged: a.c at t = 0.051 s: became nan; likely cause: "),
    ("c", 2, "diverged: c.c at t = 0.051 s: became nan; likely cause: "),
    ("a", 4, ("a at t = 0.05 s: fmi3DoStep (terminateSimulation) failed ([Error] fmi3DoStep(t = 0.05, h = 0.001): "
              "the FMU set terminateSimulation (it cannot continue))")),
    ("b", 5, "b at t = 0.05 s: fmi3GetFloat64 failed ([Error] injected fault: fmi3GetFloat64 fails)"),
    ("c", 5, "c at t = 0.05 s: fmi2GetReal failed ([Error] injected fault: fmi2GetReal fails)"),
])
def test_failure_at_the_same_step_with_the_same_message(toys: dict[str, Path], tmp_path: Path, component: str,
                                                        kind: int, expected: str) -> None:
    system = assemble(load_scenario(toy_scenario(tmp_path, toys, interval=1)),
                      {f"{component}.fault_time": "0.0505", f"{component}.fault_kind": str(kind)})
    python, native = both(system)
    assert not python.completed and python.steps_done == 50
    assert python.error == expected or (expected.endswith("likely cause: ") and python.error.startswith(expected))
    assert_same_bits(python, native)


def test_pythonfmu_failure_and_warnings(toys: dict[str, Path], tmp_path: Path) -> None:
    """A pythonfmu block refusing a step; a compiled block's Warning does not stop the run."""
    system = assemble(load_scenario(toy_scenario(tmp_path, toys)), {"p.fail_at": "0.0305", "a.fault_time": "0.01",
                                                                    "a.fault_kind": "6"})
    python, native = both(system)
    assert python.steps_done == 30 and python.error.startswith("p at t = 0.03 s: fmi2DoStep failed (")
    assert "injected failure at t = 0.03" in python.error
    assert_same_bits(python, native)
    assert native.warnings == python.warnings and "a: injected warning" in native.warnings


def test_bound_crossed_at_the_same_step(toys: dict[str, Path], tmp_path: Path) -> None:
    """The divergence check: the scenario's per-output bounds ([divergence], fascdf.sim.bounds),
    one array checked every step by both loops."""
    overrides = {"a.fault_time": "0.0705", "a.fault_kind": "3"}
    system = assemble(load_scenario(toy_scenario(tmp_path, toys, interval=1)), overrides)
    unbounded = run_system(system, loop="native")
    assert unbounded.completed   # c = 1e9 is finite and below the default 1e10 x its scale
    bounded = toy_scenario(tmp_path, toys, interval=1, extra='[divergence]\nbounds = { "a.c" = 1e6, "c.y" = 1e3 }')
    python, native = both(assemble(load_scenario(bounded), overrides))
    assert python.steps_done == 70 and python.status == "diverged"
    assert python.error.startswith("diverged: a.c at t = 0.071 s: reached 1e+09, outside its divergence bound "
                                   "+-1e+06 ([divergence] bounds.a.c); likely cause: ")
    assert_same_bits(python, native)
    # a bound on an output that is neither connected nor recorded gets its own slot: a.y[3] = 1.5 (t + h)
    bounded = toy_scenario(tmp_path, toys, interval=1, extra='[divergence]\nbounds = { "a.y[3]" = 0.0615 }')
    python, native = both(assemble(load_scenario(bounded), overrides))
    assert python.steps_done == 41 and python.error.startswith("diverged: a.y[3] at t = 0.042 s: reached 0.063")
    assert "outside its divergence bound +-0.0615 ([divergence] bounds.a.y[3])" in python.error
    assert_same_bits(python, native)


@pytest.mark.parametrize("bounds, message", [('"a.nothing" = 1.0', "has no variable"),
                                             ('"a.gain" = 1.0', "is not an output"),
                                             ('"a.c" = 0.0', "must be a number > 0"),
                                             ('"a.c" = nan', "must be a number > 0")])
def test_bad_bounds_are_user_errors(toys: dict[str, Path], tmp_path: Path, bounds: str, message: str) -> None:
    scenario = toy_scenario(tmp_path, toys, extra=f"[divergence]\nbounds = {{ {bounds} }}")
    with pytest.raises(UserError, match=message):
        assemble(load_scenario(scenario))


# -- Ctrl-C ----------------------------------------------------------------------------------------------
def test_ctrl_c_between_chunks(toys: dict[str, Path], tmp_path: Path) -> None:
    """SIGINT from the progress callback (Python between chunks): both stop after that step."""
    system = assemble(load_scenario(toy_scenario(tmp_path, toys, stop=1.0, interval=1)))

    sent: list[int] = []

    def interrupt(done: int, total: int) -> None:
        if done == 400 and not sent:  # once: the final progress call repeats 400
            sent.append(done)
            os.kill(os.getpid(), signal.SIGINT)

    python = run_system(system, loop="python", progress=interrupt, progress_every=200)
    sent.clear()
    native = run_system(system, loop="native", progress=interrupt, progress_every=200)
    assert python.steps_done == 400 and python.error == "interrupted (Ctrl-C) at t = 0.4 s"
    assert_same_bits(python, native)


def test_ctrl_c_inside_a_step_sets_the_flag_the_c_loop_reads(toys: dict[str, Path], tmp_path: Path) -> None:
    """SIGINT while the C loop runs (raised inside a pythonfmu block's step, whose Python code
    runs the handler): the C loop sees the flag before the next step, mid-chunk."""
    system = assemble(load_scenario(toy_scenario(tmp_path, toys, stop=1.0, interval=1)), {"p.interrupt_at": "0.1234"})
    python, native = both(system)
    assert python.steps_done == 124 and python.error == "interrupted (Ctrl-C) at t = 0.124 s"
    assert_same_bits(python, native)


# -- real time -------------------------------------------------------------------------------------------
def test_realtime_statistics(toys: dict[str, Path], tmp_path: Path) -> None:
    """Functional checks only (no timing limits): both loops pace and report the same keys."""
    system = assemble(load_scenario(toy_scenario(tmp_path, toys, stop=0.2)))
    python, native = both(system, realtime=2.0)
    for result in (python, native):
        stats = result.realtime
        assert result.completed and stats is not None
        assert stats["factor"] == 2.0 and stats["target_rate_hz"] == 2000.0 and stats["steps"] == 200
        assert 0 <= stats["late_steps"] <= 199 and 0 <= stats["overruns"] <= stats["late_steps"]
        assert stats["on_time_fraction"] == pytest.approx(1 - stats["late_steps"] / 200)
        assert 0 <= stats["p99_lateness_s"] <= stats["max_lateness_s"]
        assert stats["p99_lateness_of_late_steps_s"] <= stats["max_lateness_s"]
        assert (stats["late_steps"] == 0) == (stats["max_lateness_s"] == 0)
        assert 0 < stats["achieved_rate_hz"] and result.wall_time >= 0.1 * 0.98  # paced: 0.2 s at 2x
    assert set(native.realtime) == set(python.realtime)
    assert_same_bits(python, native)   # pacing changes when, never what


# -- choosing the loop -----------------------------------------------------------------------------------
def test_traced_runs_use_the_python_loop(toys: dict[str, Path], tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    system = assemble(load_scenario(toy_scenario(tmp_path, toys)))
    assert choose_loop(system) == ("native", None)
    monkeypatch.setenv("FASCDF_FMI_TRACE", str(tmp_path / "trace.txt"))
    loop, note = choose_loop(system)
    assert loop == "python" and "FASCDF_FMI_TRACE" in note
    with pytest.raises(UserError, match="--loop: native: the compiled loop cannot run this system"):
        choose_loop(system, "native")
    result = run_system(system)
    assert result.loop == "python" and result.completed and note in result.warnings


def test_cli_records_the_loop(toys: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = toy_scenario(tmp_path, toys)
    for loop in ("native", "python"):
        assert main(["run", str(path), "--loop", loop, "--out", str(tmp_path / loop), "--no-figures"]) == 0
        assert f"({loop} loop)" in capsys.readouterr().out
        run = json.loads((tmp_path / loop / "metrics.json").read_text())["run"]
        assert run["loop"] == loop and run["loop_note"] is None
    a, b = ((tmp_path / loop / "signals.csv").read_text() for loop in ("native", "python"))
    assert a == b


def test_no_compiler_falls_back_with_one_warning(toys: dict[str, Path], tmp_path: Path) -> None:
    """A fresh cache and no compiler: the Python loop, one warning line, loop recorded."""
    path = toy_scenario(tmp_path, toys)
    env = dict(os.environ, CC="/nonexistent/cc", FASCDF_CACHE_DIR=str(tmp_path / "cache"))
    done = subprocess.run([sys.executable, "-m", "fascdf", "run", str(path), "--out", str(tmp_path / "out"),
                           "--no-figures", "--quiet"], env=env, capture_output=True, text=True, timeout=120,
                          check=False)
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if "compiled loop" in line]
    assert warnings == [("warning: compiled loop not used (no C compiler ('/nonexistent/cc', from $CC)); "
                         "running the Python loop")]
    run = json.loads((tmp_path / "out" / "metrics.json").read_text())["run"]
    assert run["loop"] == "python" and "no C compiler" in run["loop_note"]
    explicit = subprocess.run([sys.executable, "-m", "fascdf", "run", str(path), "--loop", "native", "--quiet",
                               "--out", str(tmp_path / "out2")], env=env, capture_output=True, text=True,
                              timeout=120, check=False)
    errors = [line for line in explicit.stderr.splitlines() if not line.startswith("warning: ")]
    assert explicit.returncode == 2 and "Traceback" not in explicit.stderr
    assert errors == [("error: --loop: native: the compiled loop cannot run this system: no C compiler "
                       "('/nonexistent/cc', from $CC); use --loop python")]


def test_library_cache_is_keyed_by_source_and_flags(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from fascdf.sim import loop_library

    monkeypatch.setenv("FASCDF_CACHE_DIR", str(tmp_path))
    first = loop_library.library_path()
    assert first.is_file() and tmp_path in first.parents
    stamp = first.stat().st_mtime_ns
    assert loop_library.library_path() == first and first.stat().st_mtime_ns == stamp   # reused, not rebuilt
    monkeypatch.setattr(loop_library, "FLAGS", (*loop_library.FLAGS, "-DFASCDF_OTHER_FLAGS"))
    other = loop_library.library_path()
    assert other != first and other.is_file() and other.parent.parent == first.parent.parent


# -- which binaries may run with the GIL released -------------------------------------------------------
def test_python_binaries_that_take_the_gil(fmu_dir: Path, fmu3_dir: Path, toys: dict[str, Path],
                                           tmp_path: Path) -> None:
    for fmu in (fmu_dir / "Manipulator.fmu", fmu3_dir / "CdfObserver.fmu", toys["ToyA"], toys["ToyInterrupt"]):
        with zipfile.ZipFile(fmu) as archive:
            identifier = next(Path(n).stem for n in archive.namelist() if n.endswith(".so"))
        assert python_binary_problem(fmu, identifier) is None, fmu
    # a binary that calls the Python C API without taking the GIL itself
    unsafe = tmp_path / "Unsafe.fmu"
    with zipfile.ZipFile(unsafe, "w") as archive:
        archive.writestr("binaries/linux64/Unsafe.so", b"\x7fELF...PyObject_CallMethod\0_Py_NoneStruct\0")
    assert "without taking the GIL" in python_binary_problem(unsafe, "Unsafe")


def test_profile_hook(toys: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The benchmark's profile: one entry per component and call, plus the loop's own share."""
    from fascdf.sim import native_loop

    system = assemble(load_scenario(toy_scenario(tmp_path, toys)))
    monkeypatch.setattr(native_loop, "PROFILE", {})
    profiled = run_system(system, loop="native")
    profile = native_loop.PROFILE
    assert profile["steps"] == 100 and profile["ns_per_tick"] > 0 and profile["step_ns"] > 0
    calls = [f"{c}.{call}" for c in system.schedule.step_order for call in ("set", "doStep", "get")]
    assert list(profile["per_step_ns"]) == [*calls, "loop (exchange, checks, recording)"]
    assert all(profile["per_step_ns"][name] >= 0 for name in calls)
    assert sum(profile["per_step_ns"].values()) == pytest.approx(profile["step_ns"])
    monkeypatch.setattr(native_loop, "PROFILE", None)
    assert_same_bits(run_system(system, loop="native"), profiled)   # measuring changes nothing
