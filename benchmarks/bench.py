"""Performance benchmark of the paper_sim_d2 system (issue #6).

    python benchmarks/bench.py [--repeats N] [--stop-time T] [--out FILE.json] [--profile]

Runs the three Python FMUs (1e-4 s communication step, 30 s by default) in

  master       our master (fascdf.sim.master.run_system) with its Python loop, recording every
               output every step (the compiled loop is measured by benchmarks/loop_speed.py)
  ssp          fmpy.ssp.simulation.simulate_ssp on the exported SSP (fascdf.ssp.export_ssp)
  container    fmpy's container FMU (fmpy.container_fmu) of the same three FMUs, run with
               fmpy.simulate_fmu
  monolithic   the three numerical cores in one pure-Python loop, no FMI (the floor)
  master_1e-3  our master at a 1e-3 s communication step

Every measurement runs in a fresh interpreter (`bench.py --child KIND ...`), which prints
one JSON line: the wall time of the simulation call itself (interpreter start, imports and
FMU building excluded; instantiation, initialisation, stepping, recording and freeing
included), the indexes where the signals are available and the child's peak RSS. The
parent prints a Markdown table of medians, the ratio to our master's median, the
real-time factor, each row's index deviation from our master, the targets of the issue
(PASS/FAIL), and writes everything as JSON (default benchmarks/results/latest.json).

--profile adds a per-communication-step breakdown of our master's time (block numerics,
slave wrappers, FMI calls, the master's own loop and recording, setup), each part measured
in isolation in its own fresh interpreter.
"""
from __future__ import annotations

import argparse
import copy
import ctypes
import dataclasses
import importlib.util
import json
import math
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fascdf.files import atomic_write

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SCENARIO = ROOT / "scenarios" / "paper_sim_d2.toml"
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "latest.json"
FMU_FILES = {"plant": "Manipulator.fmu", "observer": "CdfObserver.fmu", "controller": "FasController.fmu"}
CONNECTIONS = [  # the scenario's six connections (checked against it when the container is built)
    ("plant.y", "observer.y"),
    ("controller.u", "observer.u"),
    ("plant.y", "controller.y"),
    ("observer.z2_hat", "controller.z2_hat"),
    ("observer.d1_hat", "controller.d1_hat"),
    ("controller.u", "plant.u"),
]
STEP = 1e-4
COARSE_STEP = 1e-3
MARKER = "BENCH_CHILD_RESULT "
CHILD_TIMEOUT = 3600.0

#: rows of the table, in order: key -> (label, communication step)
ROWS: dict[str, tuple[str, float]] = {
    "master": ("our master (run_system)", STEP),
    "ssp": ("fmpy simulate_ssp", STEP),
    "container": ("fmpy container FMU", STEP),
    "monolithic": ("monolithic Python loop (no FMI)", STEP),
    "master_1e-3": ("our master at 1e-3 s", COARSE_STEP),
}

#: the targets of the issue
RATIO_TARGETS = {"ssp": 0.4, "container": 1.5, "monolithic": 4.0}   # master / row <= value
RTF_TARGET = 4.0
RTF_TARGET_COARSE = 30.0
COARSE_INDEX_TOLERANCE = 2e-3
MEMORY_TARGET_MB = 300.0


# --------------------------------------------------------------------------------------
# shared helpers (parent and children)
# --------------------------------------------------------------------------------------

def max_rss_mb() -> float:
    """Peak resident set size of this process in MiB (ru_maxrss is in KiB on Linux)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024.0 * 1024.0) if sys.platform == "darwin" else rss / 1024.0


def assemble_system(fmu_dir: Path, stop_time: float, step: float, record_interval: int | None = None,
                    overrides: dict[str, str] | None = None):
    """The paper_sim_d2 scenario with the benchmark's own FMUs (never the repository's fmus/)."""
    from fascdf.sim.scenario import load_scenario
    from fascdf.sim.system import assemble

    scenario = load_scenario(SCENARIO)
    if record_interval is not None:
        scenario = dataclasses.replace(scenario, record_interval=record_interval)
    swaps = {name: (fmu_dir / file).resolve() for name, file in FMU_FILES.items()}
    return assemble(scenario, overrides, stop_time=stop_time, step=step, swaps=swaps)


def index_values(expressions: dict[str, str], samples: dict[str, Any], dt: float) -> dict[str, float | None]:
    """The scenario's index expressions over samples t_i, i = 1..N (fascdf.indexes)."""
    import numpy as np

    from fascdf.sim.indexes import IndexExpressionError, evaluate

    out: dict[str, float | None] = {}
    for key, expression in expressions.items():
        try:
            with np.errstate(all="ignore"):
                value = evaluate(expression, samples, dt)
        except IndexExpressionError:
            value = None
        out[key] = float(value) if value is not None and math.isfinite(value) else None
    return out


def index_signals(expressions: dict[str, str]) -> list[str]:
    from fascdf.sim.indexes import signals_used

    names: list[str] = []
    for expression in expressions.values():
        names.extend(n for n in signals_used(expression) if n not in names)
    return names


def scenario_indexes() -> dict[str, str]:
    from fascdf.sim.scenario import load_scenario

    return dict(load_scenario(SCENARIO).indexes)


def preload() -> None:
    """Imports every row needs anyway (the FMUs' own imports of numpy/scipy hit sys.modules)."""
    import fmpy  # noqa: F401
    import fmpy.fmi2  # noqa: F401
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401


# --------------------------------------------------------------------------------------
# building (parent): FMUs, SSP, container FMU, trivial FMU
# --------------------------------------------------------------------------------------

def build_fmus(out_dir: Path) -> list[Path]:
    from fascdf.tools.build.pythonfmu2 import build_all

    saved = os.environ.get("FASCDF_BUILD_DIGEST")
    try:
        return [Path(p) for p in build_all(out_dir)]
    finally:  # build_block leaves the digest in os.environ; the children should not see it
        if saved is None:
            os.environ.pop("FASCDF_BUILD_DIGEST", None)
        else:
            os.environ["FASCDF_BUILD_DIGEST"] = saved


def build_ssp(fmu_dir: Path, stop_time: float, out: Path) -> Path:
    from fascdf.tools.ssp import export_ssp

    return export_ssp(assemble_system(fmu_dir, stop_time, STEP), out)


def parameters_not_at_defaults(fmu_dir: Path, stop_time: float) -> list[str]:
    """Scenario parameter values that differ from the FMU's start value ("plant.y0 = ...")."""
    system = assemble_system(fmu_dir, stop_time, STEP)
    out = []
    for component, values in system.parameters.items():
        variables = system.interfaces[component].variables
        for name, value in values.items():
            start = variables[name].start
            try:
                same = float(start) == float(value) if not isinstance(value, str) else str(start) == value
            except (TypeError, ValueError):
                same = str(start) == str(value)
            if not same:
                out.append(f"{component}.{name} = {value!r} (default {start!r})")
    return out


def build_container(fmu_dir: Path, stop_time: float, work: Path, outputs: list[str],
                    fmi3_connection_types: bool) -> Path:
    """fmpy's container FMU of the three FMUs with the scenario's six connections.

    fmi3_connection_types: give the connections' variables the type name "Float64". fmpy
    0.3.32's write_configuration translates a container *variable*'s FMI 2 type "Real" to
    the "Float64" its (Rust) container binary expects, but writes a *connection*'s type
    verbatim from the component's model description, so every FMI 2 Real connection ends
    up as "Real" in container.json and the binary refuses the configuration at
    fmi2Instantiate. Passing copies of the variables typed "Float64" works around that.
    """
    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable

    system = assemble_system(fmu_dir, stop_time, STEP)
    wired = [(f"{c.source[0]}.{c.source[1]}", f"{c.target[0]}.{c.target[1]}") for c in system.scenario.connections]
    if sorted(wired) != sorted(CONNECTIONS) or any(c.scale != 1.0 for c in system.scenario.connections):
        raise RuntimeError(f"the scenario's connections changed: {wired}")
    components: dict[str, Any] = {}
    variables: dict[str, dict[str, Any]] = {}
    for name, file in FMU_FILES.items():
        md = read_model_description(str(fmu_dir / file))
        variables[name] = {v.name: v for v in md.modelVariables}
        components[name] = Component(name=name, filename=fmu_dir / file, modelDescription=md)

    def connector(reference: str) -> Any:
        component, variable = reference.split(".", 1)
        var = variables[component][variable]
        if fmi3_connection_types:
            var = copy.copy(var)
            var.type = "Float64"
        return var

    connections = [Connection(components[s.split(".")[0]], [connector(s)], components[t.split(".")[0]], [connector(t)])
                   for s, t in CONNECTIONS]
    model_variables = [ModelVariable(type="Real", variability="continuous", causality="independent", name="time")]
    mappings: dict[Any, list] = {}
    for reference in outputs:
        component, variable = reference.split(".", 1)
        exposed = ModelVariable(type="Real", variability="continuous", causality="output", initial="calculated",
                                name=reference)
        model_variables.append(exposed)
        mappings[exposed] = [(components[component], variables[component][variable])]
    description = ModelDescription(
        fmiVersion="2.0", modelName="PaperSimD2Container",
        instantiationToken="{8c4e810f-3df3-4a00-8276-176fa3c9f000}",
        description="paper_sim_d2: plant, observer, controller in fmpy's container FMU",
        defaultExperiment=DefaultExperiment(startTime="0", stopTime=repr(stop_time), stepSize=repr(STEP)),
        coSimulation=CoSimulation(fixedInternalStepSize=STEP),
        modelVariables=model_variables)
    configuration = Configuration(parallelDoStep=False, modelDescription=description,
                                  components=list(components.values()), connections=connections,
                                  variableMappings=mappings)
    tag = "float64" if fmi3_connection_types else "as_is"
    unzip_dir = work / f"container_{tag}"
    unzip_dir.mkdir(parents=True, exist_ok=True)  # create_container_fmu removes and recreates it
    target = work / f"Container_{tag}.fmu"
    create_container_fmu(configuration, unzip_dir, target)
    shutil.rmtree(unzip_dir, ignore_errors=True)
    return target


TRIVIAL_SLAVE = '''
from fascdf_common.block_glue import VariableSpec
from fascdf_common.fmi2_slave import BlockSlave

INPUTS = [f"i{k}" for k in range(1, 4)]
OUTPUTS = [f"o{k}" for k in range(1, 9)]


class BenchNull(BlockSlave):
    """A block that does nothing: its doStep measures the cost of the FMI call alone."""

    output_dependencies = {name: () for name in OUTPUTS}

    @classmethod
    def variables(cls):
        return [*(VariableSpec(n, "input", 0.0, "input") for n in INPUTS),
                *(VariableSpec(n, "output", 0.0, "output") for n in OUTPUTS)]

    def do_step(self, current_time, step_size):
        return True
'''


def build_trivial_fmu(work: Path) -> tuple[Path, Path]:
    """A do-nothing pythonfmu FMU with our glue (3 inputs, 8 outputs); returns (fmu, script)."""
    from pythonfmu.builder import FmuBuilder

    from fascdf.tools.build.blocks import COMMON_PACKAGE

    scripts = work / "trivial"
    scripts.mkdir(parents=True, exist_ok=True)
    script = scripts / "bench_null_slave.py"
    script.write_text(TRIVIAL_SLAVE)
    fmu = Path(FmuBuilder.build_FMU(script, dest=work, project_files=[COMMON_PACKAGE]))
    sys.modules.pop("bench_null_slave", None)
    return fmu, script


# --------------------------------------------------------------------------------------
# children: one measurement each, one JSON line on stdout
# --------------------------------------------------------------------------------------

def child_master(args: argparse.Namespace) -> dict[str, Any]:
    from fascdf.sim.master import run_system
    from fascdf.sim.results import compute_indexes

    overrides = dict(item.split("=", 1) for item in args.set or [])
    system = assemble_system(Path(args.fmu_dir), args.stop_time, args.step, args.record_interval, overrides)
    t0, c0 = time.perf_counter(), time.process_time()
    result = run_system(system, loop="python")  # issue 6's master; the compiled loop: loop_speed.py
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"wall_s": wall, "cpu_s": cpu, "steps": result.steps_done, "simulated_s": result.steps_done * system.step,
            "indexes": compute_indexes(system, result) if result.completed else None,
            "error": None if result.completed else result.error,
            "recorded_signals": len(system.recorded), "record_interval": system.scenario.record_interval,
            "master_internal_wall_s": result.wall_time}


def child_ssp(args: argparse.Namespace) -> dict[str, Any]:
    from fmpy.ssp.simulation import simulate_ssp

    expressions = scenario_indexes()
    steps = round(args.stop_time / args.step)
    t0, c0 = time.perf_counter(), time.process_time()
    result = simulate_ssp(str(Path(args.work) / "paper_sim_d2.ssp"), stop_time=args.stop_time, step_size=args.step)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    # simulate_ssp labels row k with t_k but reads the outputs after the step from t_k, so
    # row k holds the values at t_k+1: rows 0..N-1 are the samples t_1..t_N. Its loop
    # accumulates time (`time += step_size`), which can add one step at the end.
    names = [n for n in result.dtype.names if n != "time"]
    samples = {n: result[n][:steps] for n in names}
    return {"wall_s": wall, "cpu_s": cpu, "steps": int(len(result)), "simulated_s": len(result) * args.step,
            "indexes": index_values(expressions, samples, args.step), "error": None,
            "recorded_signals": len(names)}


def child_container(args: argparse.Namespace) -> dict[str, Any]:
    from fmpy import simulate_fmu

    expressions = scenario_indexes()
    outputs = index_signals(expressions)
    fmu = Path(args.work) / ("Container_as_is.fmu" if args.kind == "container_as_is" else "Container_float64.fmu")
    messages: list[str] = []

    def logger(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        label = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"][status] if 0 <= status < 6 else str(status)
        messages.append(f"[{label}] {message.decode('utf-8', 'replace') if message else ''}")

    t0, c0 = time.perf_counter(), time.process_time()
    try:
        # For Co-Simulation simulate_fmu ignores step_size: the communication step is
        # output_interval, which defaults to the fixedInternalStepSize doubled until there are
        # at most 1000 samples (0.0512 s for 30 s). output_interval = 1e-4 makes it call
        # fmi2DoStep and record every 1e-4 s, like the other rows.
        interval = args.step if args.output_interval is None else args.output_interval
        result = simulate_fmu(str(fmu), stop_time=args.stop_time, step_size=args.step, output=outputs,
                              output_interval=interval, logger=logger)
    except Exception as error:
        wall = time.perf_counter() - t0
        errors = [m for m in messages if not m.startswith("[OK]")]
        return {"wall_s": None, "failed_after_s": wall, "steps": 0, "simulated_s": 0.0, "indexes": None,
                "error": f"{type(error).__name__}: {error}" + (f" (FMU log: {'; '.join(errors[-3:])})" if errors else "")}
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    samples = {n: result[n][1:] for n in outputs}  # row 0 is t_0
    return {"wall_s": wall, "cpu_s": cpu, "steps": round(float(result["time"][-1]) / args.step),
            "communication_points": int(len(result) - 1), "output_interval": interval,
            "simulated_s": float(result["time"][-1]),
            "indexes": index_values(expressions, samples, interval), "error": None,
            "recorded_signals": len(outputs), "log_errors": [m for m in messages if not m.startswith("[OK]")][-5:]}


#: the recorded signals in the order the master records them ("*": every output of every block)
RECORDED = ["plant.y", "plant.y_dot", "plant.d1", "plant.d2", "observer.z1_hat", "observer.z2_hat",
            "observer.mu_hat[1]", "observer.mu_hat[2]", "observer.mu_hat[3]", "observer.mu_hat[4]",
            "observer.d1_hat", "observer.y_dot_hat", "controller.u", "controller.beta", "controller.y_d",
            "controller.y_d_dot", "controller.y_d_ddot"]


def make_cores(system: Any, step: float) -> tuple[Any, Any, Any, Any]:
    """The three numerical cores configured exactly as the FMUs configure them.

    The slave classes are instantiated in Python (no FMI) only to get every parameter's
    default and the blocks' own configure(); returns (plant, observer, controller, slaves).
    """
    from controller_fmu.fas_controller_slave import FasController
    from fascdf_common.manipulator_interface import read_disturbance_order, read_physical_parameters
    from observer_fmu.cdf_observer import ManipulatorObserver
    from observer_fmu.cdf_observer_slave import CdfObserver
    from plant_fmu.manipulator_slave import Manipulator

    slaves = {"plant": Manipulator(instance_name="plant"), "observer": CdfObserver(instance_name="observer"),
              "controller": FasController(instance_name="controller")}
    for name, slave in slaves.items():
        slave.setup_experiment(system.start_time, system.stop_time, None)
        slave.values.update(system.parameters[name])
        slave.configure()
    plant = slaves["plant"].plant
    law = slaves["controller"].law
    o = slaves["observer"]
    q = read_disturbance_order(o)
    observer = ManipulatorObserver(read_physical_parameters(o), o.matrix("W", q, q), o.vector("S", q), step,
                                   alpha=o.real("alpha"), input_hold=str(o.values["input_hold"]))
    return plant, observer, law, slaves


def monolithic_run(system: Any, collect_inputs: bool = False) -> tuple[Any, dict[str, list[float]] | None]:
    """The paper system as one Python loop over the three cores, in the master's order.

    Step k: the plant and the observer advance over [t_k, t_k+1] with u_k (held) and the
    sample y_k; then the controller computes u_k+1 from y_k+1 and the estimates at t_k+1.
    u_0 comes from y_0 and zero estimates, as in the master's initialisation.
    """
    import numpy as np

    if list(system.recorded) != RECORDED:
        raise RuntimeError(f"the blocks' outputs changed; update RECORDED ({system.recorded})")
    h, start, n = system.step, system.start_time, system.steps
    plant, observer, law, _ = make_cores(system, h)
    y = plant.y
    observer.reset(y)
    c = law.control(start, y, 0.0, 0.0)
    u = c.u
    record = np.empty((n + 1, len(RECORDED)))
    state = observer.state
    record[0] = (y, plant.y_dot, plant.d1, plant.d2_at(plant.time), state[0], state[1], state[2], state[3],
                 0.0, 0.0, observer.d1_hat, observer.y_dot_hat, c.u, c.beta, c.y_d, c.y_d_dot, c.y_d_ddot)
    inputs: dict[str, list[float]] | None = None
    if collect_inputs:
        inputs = {"t": [], "u": [], "y": [], "y1": [], "z2": [], "d1": []}
    advance, step_observer, control = plant.advance, observer.step, law.control
    for k in range(n):
        t = start + k * h
        y = plant.y
        if inputs is not None:
            inputs["t"].append(t), inputs["u"].append(u), inputs["y"].append(y)
        advance(t, h, u)
        step_observer(y, u)
        state = observer.state
        d1_hat = observer.d1_hat
        y = plant.y
        c = control(t + h, y, state[1], d1_hat)
        u = c.u
        if inputs is not None:
            inputs["y1"].append(y), inputs["z2"].append(state[1]), inputs["d1"].append(d1_hat)
        record[k + 1] = (y, plant.y_dot, plant.d1, plant.d2_at(plant.time), state[0], state[1], state[2],
                         state[3], 0.0, 0.0, d1_hat, observer.y_dot_hat, u, c.beta, c.y_d, c.y_d_dot, c.y_d_ddot)
    return record, inputs


def child_monolithic(args: argparse.Namespace) -> dict[str, Any]:
    system = assemble_system(Path(args.fmu_dir), args.stop_time, args.step)
    t0, c0 = time.perf_counter(), time.process_time()
    record, _ = monolithic_run(system)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    samples = {name: record[1:, i] for i, name in enumerate(RECORDED)}
    return {"wall_s": wall, "cpu_s": cpu, "steps": system.steps, "simulated_s": system.steps * system.step,
            "indexes": index_values(system.scenario.indexes, samples, system.step), "error": None,
            "recorded_signals": len(RECORDED)}


# -- profile children ---------------------------------------------------------------------

PASSES = 5


def _timed(function: Callable[[], None], prepare: Callable[[], Any] | None = None) -> float:
    """CPU time of one call: the minimum over PASSES, after one untimed warm-up pass.

    CPU time of this process (time.process_time), not wall time, and the minimum: on a
    shared machine both discard the time other processes take; what remains is the cost of
    the code. The warm-up pays one-off costs (scipy's first expm, caches). prepare() runs
    untimed before each pass.
    """
    times = []
    for i in range(PASSES + 1):
        if prepare is not None:
            prepare()
        t0 = time.process_time()
        function()
        if i:
            times.append(time.process_time() - t0)
    return min(times)


def child_profile_python(args: argparse.Namespace) -> dict[str, Any]:
    """Block numerics and the slave wrappers, both in Python without FMI, over the inputs
    the blocks see in the real run (collected from the monolithic loop)."""
    from fascdf_common.fmi2_slave import BlockSlave

    system = assemble_system(Path(args.fmu_dir), args.stop_time, args.step)
    h, n = system.step, system.steps
    _, inputs = monolithic_run(system, collect_inputs=True)
    ts, us, ys = inputs["t"], inputs["u"], inputs["y"]
    y1s, z2s, d1s = inputs["y1"], inputs["z2"], inputs["d1"]
    t1s = [t + h for t in ts]
    out: dict[str, float] = {}
    holder: dict[str, Any] = {}

    def fresh_cores() -> None:
        holder["plant"], holder["observer"], holder["law"], _ = make_cores(system, h)
        holder["observer"].reset(ys[0])

    def empty2() -> None:
        for t, u in zip(ts, us):
            pass

    def plant_loop() -> None:
        advance = holder["plant"].advance
        for t, u in zip(ts, us):
            advance(t, h, u)

    def observer_loop() -> None:
        step = holder["observer"].step
        for y, u in zip(ys, us):
            step(y, u)

    def empty4() -> None:
        for t, y, z, d in zip(t1s, y1s, z2s, d1s):
            pass

    def controller_loop() -> None:
        control = holder["law"].control
        for t, y, z, d in zip(t1s, y1s, z2s, d1s):
            control(t, y, z, d)

    loop2 = _timed(empty2)
    loop4 = _timed(empty4)
    out["plant_core"] = _timed(plant_loop, fresh_cores) - loop2
    out["observer_core"] = _timed(observer_loop, fresh_cores) - loop2
    out["controller_core"] = _timed(controller_loop, fresh_cores) - loop4

    # the slave classes, instantiated in Python: set_real + do_step + get_real as pythonfmu calls them
    def fresh_slaves() -> None:
        _, _, _, slaves = make_cores(system, h)
        for name, slave in slaves.items():
            slave.enter_initialization_mode()
            if name == "observer":
                slave.values["y"], slave.values["u"] = ys[0], us[0]
            slave.exit_initialization_mode()
        holder["slaves"] = slaves

    def vrs(slave: BlockSlave, names: list[str]) -> list[int]:
        by_name = {v.name: v.value_reference for v in slave.vars.values()}
        return [by_name[n] for n in names]

    # what the master exchanges with each block per step: its connected inputs (in the
    # schedule's order) and every output (all are recorded)
    order = {name: ([l.connection.target[1] for l in system.schedule.links if l.connection.target[0] == name],
                    system.interfaces[name].outputs()) for name in ("plant", "observer", "controller")}
    series = {("plant", "u"): us, ("observer", "y"): ys, ("observer", "u"): us, ("controller", "y"): y1s,
              ("controller", "z2_hat"): z2s, ("controller", "d1_hat"): d1s}
    values_of = {name: [list(v) for v in zip(*(series[(name, i)] for i in order[name][0]))] for name in order}

    def empty_slave() -> None:
        for t, v in zip(ts, values_of["plant"]):
            pass

    def slave_loop(name: str, values: list[list[float]]) -> Callable[[], None]:
        def run() -> None:
            slave = holder["slaves"][name]
            in_names, out_names = order[name]
            in_vrs, out_vrs = vrs(slave, in_names), vrs(slave, out_names)
            set_real, do_step, get_real = slave.set_real, slave.do_step, slave.get_real
            for t, v in zip(ts, values):
                set_real(in_vrs, v)
                do_step(t, h)
                get_real(out_vrs)
        return run

    loop_s = _timed(empty_slave)
    for name in ("plant", "observer", "controller"):
        out[f"{name}_slave"] = _timed(slave_loop(name, values_of[name]), fresh_slaves) - loop_s

    # a detail of the wrappers: the per-step input check walks every declared variable
    for name in ("plant", "observer", "controller"):
        def check_loop(name: str = name) -> None:
            check = holder["slaves"][name].inputs_finite
            for t, v in zip(ts, values_of["plant"]):
                check(t)
        out[f"{name}_inputs_finite"] = _timed(check_loop, fresh_slaves) - loop_s

    # the trivial slave's Python side (to subtract from its FMI round trip)
    spec = importlib.util.spec_from_file_location("bench_null_slave", Path(args.work) / "trivial" / "bench_null_slave.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    null = module.BenchNull(instance_name="null")
    null.enter_initialization_mode()
    null.exit_initialization_mode()
    by_name = {v.name: v.value_reference for v in null.vars.values()}
    for name in ("plant", "observer", "controller"):
        n_in, n_out = len(order[name][0]), len(order[name][1])
        in_vrs = [by_name[f"i{k}"] for k in range(1, n_in + 1)]
        out_vrs = [by_name[f"o{k}"] for k in range(1, n_out + 1)]
        values = [[0.5] * n_in for _ in range(n)]

        def null_loop() -> None:
            set_real, do_step, get_real = null.set_real, null.do_step, null.get_real
            for t, v in zip(ts, values):
                set_real(in_vrs, v)
                do_step(t, h)
                get_real(out_vrs)
        out[f"trivial_python_{name}"] = _timed(null_loop) - loop_s
    per_step = {k: v / n * 1e6 for k, v in out.items()}
    variables = {name: len(holder["slaves"][name].specs) for name in order}
    return {"wall_s": sum(out.values()), "steps": n, "simulated_s": n * h, "per_step_us": per_step,
            "io_sizes": {name: [len(order[name][0]), len(order[name][1])] for name in order},
            "declared_variables": variables, "error": None}


def child_profile_fmi(args: argparse.Namespace) -> dict[str, Any]:
    """One set/doStep/get round trip through ctypes and pythonfmu on the do-nothing FMU,
    with the sizes each of our blocks exchanges per step."""
    from fascdf.fmi.fmi2 import Fmi2Instance
    from fascdf.fmi.loader import read_interface

    sizes = json.loads(args.io_sizes)
    n = round(args.stop_time / args.step)
    h = args.step
    unpack = Path(tempfile.mkdtemp(prefix="bench_fmi_"))
    try:
        interface = read_interface(Path(args.work) / "BenchNull.fmu", "bench", "BenchNull.fmu")
        instance = Fmi2Instance(interface, "null", unpack)
        instance.call("setupExperiment", None, 0.0, args.stop_time)
        instance.call("enterInitializationMode")
        instance.call("exitInitializationMode")
        component = instance._component
        set_real, do_step, get_real = instance._set_real, instance._do_step, instance._get_real
        ts = [k * h for k in range(n)]
        out = {}
        for name, (n_in, n_out) in sizes.items():
            in_vrs, in_values, _ = instance.real_buffers([f"i{k}" for k in range(1, n_in + 1)])
            out_vrs, out_values, _ = instance.real_buffers([f"o{k}" for k in range(1, n_out + 1)])

            def run() -> None:
                for t in ts:
                    set_real(component, in_vrs, n_in, in_values)
                    do_step(component, t, h, 1)
                    get_real(component, out_vrs, n_out, out_values)

            def empty() -> None:
                for t in ts:
                    pass
            out[f"trivial_fmi_{name}"] = _timed(run) - _timed(empty)
        instance.free()
    finally:
        shutil.rmtree(unpack, ignore_errors=True)
    return {"wall_s": sum(out.values()), "steps": n, "simulated_s": n * h,
            "per_step_us": {k: v / n * 1e6 for k, v in out.items()}, "error": None}


class _StubInstance:
    """Stands in for fascdf.fmi.Instance: every FMI call is a no-op (the master's own cost)."""

    created = 0

    def __init__(self, interface: Any, name: str, unpack_root: Path) -> None:
        self.interface, self.name = interface, name
        self.messages: list[str] = []
        _StubInstance.created += 1

    def call(self, function: str, *args: Any) -> None:
        pass

    def set_value(self, name: str, value: Any) -> None:
        pass

    def get_value(self, name: str) -> float:
        return 0.0

    def real_buffers(self, names: list[str]) -> tuple[Any, Any, int]:
        n = len(names)
        return (ctypes.c_uint * n)(), (ctypes.c_double * n)(), n

    def set_reals(self, vrs: Any, values: Any, n: int) -> None:
        pass

    def do_step(self, time: float, step: float) -> None:
        pass

    def get_reals(self, vrs: Any, values: Any, n: int) -> None:
        pass

    def free(self) -> None:
        pass


def child_profile_stub(args: argparse.Namespace) -> dict[str, Any]:
    """run_system with the FMUs replaced by no-op stand-ins: the master's loop alone, with
    recording at every step and with a record interval of the whole run."""
    import fascdf.sim.master as master

    master.Instance = _StubInstance
    if hasattr(master, "open_instance"):  # the factory the master instantiates through
        master.open_instance = _StubInstance
    out = {}
    for label, interval in (("stub_record_every_step", None), ("stub_record_never", "all")):
        system = assemble_system(Path(args.fmu_dir), args.stop_time, args.step)
        if interval == "all":
            system = assemble_system(Path(args.fmu_dir), args.stop_time, args.step, record_interval=system.steps)
        _StubInstance.created = 0
        out[label] = _timed(lambda: master.run_system(system, loop="python"))
        if _StubInstance.created == 0:
            raise RuntimeError("run_system did not instantiate through the stub; fascdf.master changed how it "
                               "creates instances (update child_profile_stub)")
    n = system.steps
    return {"wall_s": out["stub_record_every_step"], "steps": n, "simulated_s": n * args.step,
            "per_step_us": {k: v / n * 1e6 for k, v in out.items()}, "error": None}


CHILDREN: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
    "master": child_master,
    "ssp": child_ssp,
    "container": child_container,
    "container_as_is": child_container,
    "container_native": child_container,
    "monolithic": child_monolithic,
    "profile_python": child_profile_python,
    "profile_fmi": child_profile_fmi,
    "profile_stub": child_profile_stub,
}


def run_child_mode(args: argparse.Namespace) -> int:
    preload()
    try:
        result = CHILDREN[args.kind](args)
    except Exception as error:  # reported as the row's error, never a crash of the parent
        result = {"wall_s": None, "error": f"{type(error).__name__}: {error}",
                  "traceback": traceback.format_exc()[-2000:]}
    result["kind"] = args.kind
    result["maxrss_mb"] = max_rss_mb()
    sys.stdout.flush()
    print(MARKER + json.dumps(result), flush=True)
    return 0


# --------------------------------------------------------------------------------------
# parent
# --------------------------------------------------------------------------------------

def spawn(kind: str, fmu_dir: Path, work: Path, stop_time: float, step: float,
          record_interval: int | None = None, extra: list[str] | None = None) -> dict[str, Any]:
    command = [sys.executable, str(Path(__file__).resolve()), "--child", kind, "--fmu-dir", str(fmu_dir),
               "--work", str(work), "--stop-time", repr(stop_time), "--step", repr(step)]
    if record_interval is not None:
        command += ["--record-interval", str(record_interval)]
    command += extra or []
    env = dict(os.environ)
    env.pop("FASCDF_BUILD_DIGEST", None)
    try:
        completed = subprocess.run(command, capture_output=True, text=True, timeout=CHILD_TIMEOUT, env=env,
                                   cwd=str(ROOT))
    except subprocess.TimeoutExpired:
        return {"kind": kind, "wall_s": None, "error": f"timed out after {CHILD_TIMEOUT:.0f} s"}
    for line in reversed(completed.stdout.splitlines()):
        if line.startswith(MARKER):
            return json.loads(line[len(MARKER):])
    tail = (completed.stderr.strip().splitlines() or completed.stdout.strip().splitlines() or ["no output"])[-3:]
    return {"kind": kind, "wall_s": None,
            "error": f"child exited with code {completed.returncode} without a result: {' | '.join(tail)}"}


def relative_deviation(theirs: dict[str, float | None] | None, ours: dict[str, float | None] | None) -> dict[str, float | None] | None:
    if not theirs or not ours:
        return None
    out = {}
    for key, value in ours.items():
        other = theirs.get(key)
        out[key] = (other - value) / value if other is not None and value not in (None, 0.0) else None
    return out


def summarise(key: str, runs: list[dict[str, Any]], step: float, label: str | None = None) -> dict[str, Any]:
    good = [r for r in runs if r.get("error") is None and r.get("wall_s")]
    errors = [r["error"] for r in runs if r.get("error")]
    label = label or ROWS[key][0]
    row: dict[str, Any] = {"label": label, "step": step, "runs": runs,
                           "wall_times_s": [r["wall_s"] for r in good],
                           "median_wall_s": statistics.median([r["wall_s"] for r in good]) if good else None,
                           "error": errors[0] if errors and not good else (f"{len(errors)} of {len(runs)} runs failed: "
                                                                              f"{errors[0]}" if errors else None)}
    cpus = [r["cpu_s"] for r in good if r.get("cpu_s") is not None]
    row["cpu_times_s"] = cpus
    row["median_cpu_s"] = statistics.median(cpus) if cpus else None
    row["simulated_s"] = good[0]["simulated_s"] if good else None
    row["steps"] = good[0]["steps"] if good else None
    row["real_time_factor"] = row["simulated_s"] / row["median_wall_s"] if good and row["median_wall_s"] else None
    row["us_per_step"] = row["median_wall_s"] / row["steps"] * 1e6 if good and row["steps"] else None
    row["indexes"] = good[0].get("indexes") if good else None
    row["max_rss_mb"] = max(r["maxrss_mb"] for r in good) if good else None
    return row


def fmt(value: float | None, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def fmt_dev(deviation: dict[str, float | None] | None) -> str:
    if deviation is None:
        return "n/a"
    return ", ".join(f"{k} {v:+.2e}" if v is not None else f"{k} n/a" for k, v in deviation.items())


def evaluate_targets(rows: dict[str, Any], memory_mb: float | None) -> list[dict[str, Any]]:
    master = rows.get("master", {})
    targets = []

    def add(name: str, value: float | None, limit: float, comparison: str, detail: str = "") -> None:
        ok = None if value is None else (value <= limit if comparison == "<=" else value >= limit)
        targets.append({"target": name, "value": value, "limit": limit, "comparison": comparison,
                        "status": "n/a" if ok is None else ("PASS" if ok else "FAIL"), "detail": detail})

    for key, limit in RATIO_TARGETS.items():
        other = rows.get(key, {})
        value = master.get("median_wall_s") / other["median_wall_s"] if master.get("median_wall_s") and \
            other.get("median_wall_s") else None
        add(f"master time / {key} time", value, limit, "<=", other.get("error") or "")
    add("master real-time factor at 1e-4 s", master.get("real_time_factor"), RTF_TARGET, ">=")
    coarse = rows.get("master_1e-3", {})
    add("master real-time factor at 1e-3 s", coarse.get("real_time_factor"), RTF_TARGET_COARSE, ">=")
    deviation = coarse.get("index_deviation")
    worst = max(abs(v) for v in deviation.values() if v is not None) if deviation and \
        any(v is not None for v in deviation.values()) else None
    add("max |index deviation| of the 1e-3 s run", worst, COARSE_INDEX_TOLERANCE, "<=")
    add("master peak memory [MiB]", memory_mb, MEMORY_TARGET_MB, "<=")
    return targets


def diagnostic_runs(stop_time: float) -> dict[str, tuple[str, str, float, list[str]]]:
    """Extra measurements (--diagnostics) that explain the rows: key -> (label, child, step, args)."""
    interval = min(0.01, stop_time)
    return {
        "container_native_loop": (f"container FMU, fmi2DoStep every {interval:g} s (its native loop does the "
                                  f"1e-4 s steps)", "container_native", STEP, ["--output-interval", repr(interval)]),
        "master_1e-3_one_substep": ("our master at 1e-3 s, plant max_substep = 1e-3 (one RK4 step per step)",
                                    "master", COARSE_STEP, ["--set", "plant.max_substep=1e-3"]),
        "master_2e-4": ("our master at 2e-4 s", "master", 2 * STEP, []),
    }


def table_lines(rows: dict[str, Any]) -> list[str]:
    lines = ["| row | step [s] | median wall [s] | us / step | ratio to our master | real-time factor | "
             "median CPU [s] | index deviation from our master (relative) |",
             "|---|---|---|---|---|---|---|---|"]
    for key, row in rows.items():
        wall = fmt(row.get("median_wall_s"), ".3f")
        if row.get("median_wall_s") is None:
            wall = f"error: {row.get('error')}"
        lines.append(f"| {row['label']} | {row['step']:g} | {wall} | {fmt(row.get('us_per_step'), '.1f')} | "
                     f"{fmt(row.get('ratio_to_master'), '.3f')} | {fmt(row.get('real_time_factor'), '.2f')} | "
                     f"{fmt(row.get('median_cpu_s'), '.3f')} | "
                     f"{'(reference)' if key == 'master' else fmt_dev(row.get('index_deviation'))} |")
    return lines


def print_table(document: dict[str, Any]) -> str:
    rows = document["rows"]
    lines = [f"paper_sim_d2, {document['stop_time']:g} s simulated, median of {document['repeats']} run(s) each, "
             f"fresh interpreter per run",
             ""]
    lines += table_lines(rows)
    memory = document["memory"]
    lines += ["", f"Peak memory (max RSS) of our master's run: {fmt(memory.get('master_max_rss_mb'), '.1f')} MiB"
              f" (runs: {', '.join(fmt(v, '.1f') for v in memory.get('runs_mb', []))})"]
    master_indexes = rows.get("master", {}).get("indexes")
    if master_indexes:
        lines.append("Our master's indexes: " + ", ".join(f"{k} = {fmt(v, '.6g')}" for k, v in master_indexes.items()))
    lines += ["", "| target | value | limit | result |", "|---|---|---|---|"]
    for t in document["targets"]:
        lines.append(f"| {t['target']} | {fmt(t['value'], '.4g')} | {t['comparison']} {t['limit']:g} | {t['status']} |")
    if document.get("diagnostics"):
        lines += ["", "Diagnostics (not targets; they explain the rows):", ""] + table_lines(document["diagnostics"])
    notes = document.get("notes") or []
    if notes:
        lines += [""] + [f"- {n}" for n in notes]
    text = "\n".join(lines)
    print(text)
    return text


def profile(fmu_dir: Path, work: Path, stop_time: float, repeats: int) -> dict[str, Any]:
    """Where our master's time goes, per communication step (microseconds)."""
    step = STEP
    steps = round(stop_time / step)
    log(f"profile: {stop_time:g} s = {steps} steps")
    build_trivial_fmu(work)
    python_part = spawn("profile_python", fmu_dir, work, stop_time, step)
    if python_part.get("error"):
        return {"error": f"profile_python: {python_part['error']}"}
    fmi_part = spawn("profile_fmi", fmu_dir, work, stop_time, step,
                     extra=["--io-sizes", json.dumps(python_part["io_sizes"])])
    stub_part = spawn("profile_stub", fmu_dir, work, stop_time, step)
    totals, no_record, setup = [], [], []
    for i in range(repeats):
        totals.append(spawn("master", fmu_dir, work, stop_time, step))
        no_record.append(spawn("master", fmu_dir, work, stop_time, step, record_interval=steps))
        setup.append(spawn("master", fmu_dir, work, step, step))
        log(f"profile: master run {i + 1}/{repeats}: {fmt(totals[-1].get('wall_s'), '.3f')} s")
    for part in (fmi_part, stub_part, *totals, *no_record, *setup):
        if part.get("error"):
            return {"error": f"{part['kind']}: {part['error']}"}
    p = {**python_part["per_step_us"], **fmi_part["per_step_us"], **stub_part["per_step_us"]}
    best = lambda runs: min(r["cpu_s"] for r in runs)  # noqa: E731  (CPU time, minimum: see _timed)
    total_us = best(totals) / steps * 1e6
    no_record_us = best(no_record) / steps * 1e6
    setup_s = best(setup)
    parts: list[tuple[str, float]] = []
    for name in ("plant", "observer", "controller"):
        parts.append((f"{name}: numerical core ({ {'plant': 'ManipulatorPlant.advance', 'observer': 'ManipulatorObserver.step', 'controller': 'FasController.control'}[name]})",
                      p[f"{name}_core"]))
    for name in ("plant", "observer", "controller"):
        parts.append((f"{name}: slave wrapper (set_real + do_step + get_real in Python, minus the core)",
                      p[f"{name}_slave"] - p[f"{name}_core"]))
    for name in ("plant", "observer", "controller"):
        parts.append((f"{name}: FMI call overhead (ctypes + pythonfmu: fmi2SetReal, fmi2DoStep, fmi2GetReal "
                      f"on a do-nothing FMU, minus its Python side)",
                      p[f"trivial_fmi_{name}"] - p[f"trivial_python_{name}"]))
    parts.append(("master: own loop (buffers, finiteness check, schedule), FMUs stubbed, no recording",
                  p["stub_record_never"]))
    parts.append(("master: recording every output every step (stubbed FMUs: every step minus never)",
                  p["stub_record_every_step"] - p["stub_record_never"]))
    parts.append(("setup: instantiate, initialise, free (one-step run), spread over the steps",
                  setup_s / steps * 1e6))
    parts_sum = sum(v for _, v in parts)
    result = {
        "stop_time": stop_time, "steps": steps, "repeats": repeats,
        "parts_us_per_step": [{"part": k, "us": v} for k, v in parts],
        "sum_us_per_step": parts_sum,
        "measured_total_us_per_step": total_us,
        "measured_total_cpu_s": best(totals),
        "measured_total_wall_s": statistics.median(r["wall_s"] for r in totals),
        "measured_without_recording_us_per_step": no_record_us,
        "recording_real_fmus_us_per_step": total_us - no_record_us,
        "setup_s": setup_s,
        "raw_us_per_step": p,
        "io_sizes": python_part["io_sizes"],
        "details_us_per_step": [
            {"detail": f"{name}: of its slave wrapper, inputs_finite() (walks all "
                       f"{python_part['declared_variables'][name]} declared variables every step)",
             "us": p[f"{name}_inputs_finite"]} for name in ("plant", "observer", "controller")],
    }
    return result


def print_profile(result: dict[str, Any]) -> str:
    if result.get("error"):
        text = f"profile failed: {result['error']}"
        print(text)
        return text
    total = result["measured_total_us_per_step"]
    lines = [f"Profile of our master, {result['stop_time']:g} s at 1e-4 s ({result['steps']} steps), "
             f"microseconds of CPU time per communication step (each part the minimum over repeated "
             f"passes in a fresh interpreter)",
             "", "| part | us / step | share of measured total |", "|---|---|---|"]
    for item in result["parts_us_per_step"]:
        lines.append(f"| {item['part']} | {item['us']:.2f} | {item['us'] / total * 100:.1f} % |")
    lines.append(f"| **sum of the parts** | **{result['sum_us_per_step']:.2f}** | "
                 f"**{result['sum_us_per_step'] / total * 100:.1f} %** |")
    lines.append(f"| **measured: run_system, fresh interpreter (minimum of {result['repeats']})** | **{total:.2f}** | 100 % |")
    for item in result.get("details_us_per_step", []):
        lines.append(f"- detail, {item['detail']}: {item['us']:.2f} us/step")
    lines += ["", f"Cross-check with the real FMUs: run_system recording every step {total:.2f} us/step, with a record "
              f"interval of the whole run {result['measured_without_recording_us_per_step']:.2f} us/step "
              f"(difference {result['recording_real_fmus_us_per_step']:+.2f} us/step, within run-to-run noise "
              f"if small). Setup (one-step run): {result['setup_s']:.3f} s."]
    text = "\n".join(lines)
    print(text)
    return text


def log(message: str) -> None:
    print(f"[bench] {message}", file=sys.stderr, flush=True)


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for module in ("fmpy", "pythonfmu", "numpy", "scipy"):
        try:
            out[module] = __import__(module).__version__
        except Exception:
            out[module] = "?"
    return out


def main_parent(args: argparse.Namespace) -> int:
    from fascdf.sim.scenario import check_time_grid

    stop_time = args.stop_time
    check_time_grid(0.0, stop_time, STEP, "--stop-time")
    keys = [k for k in ROWS if k not in set(args.skip or [])]
    load_at_start = os.getloadavg()
    work = Path(tempfile.mkdtemp(prefix="fascdf_bench_"))
    fmu_dir = work / "fmus"
    notes: list[str] = []
    try:
        log(f"building the FMUs into {fmu_dir}")
        build_fmus(fmu_dir)
        expressions = scenario_indexes()
        differing = parameters_not_at_defaults(fmu_dir, stop_time)
        if differing and ("ssp" in keys or "container" in keys):
            notes.append("the ssp and container rows run the FMUs' default parameters (fmpy's SSP master ignores "
                         "the parameter bindings, the container sets none), and these scenario values differ from "
                         "the defaults: " + ", ".join(differing))
        build_problems: dict[str, str] = {}
        if "ssp" in keys:
            try:
                build_ssp(fmu_dir, stop_time, work / "paper_sim_d2.ssp")
            except Exception as error:
                build_problems["ssp"] = f"export_ssp failed: {type(error).__name__}: {error}"
        container_as_is = None
        if "container" in keys:
            try:
                outputs = index_signals(expressions)
                build_container(fmu_dir, stop_time, work, outputs, fmi3_connection_types=True)
                build_container(fmu_dir, stop_time, work, outputs, fmi3_connection_types=False)
                log("container FMU as fmpy writes it (FMI 2 type names in the connections): trying it")
                container_as_is = spawn("container_as_is", fmu_dir, work, min(stop_time, 10 * STEP), STEP)
                if container_as_is.get("error"):
                    notes.append("container: fmpy 0.3.32's create_container_fmu, used as documented, gives a "
                                 "container that fails at fmi2Instantiate: " + container_as_is["error"] +
                                 ". Cause: write_configuration maps a variable's FMI 2 type 'Real' to 'Float64' but "
                                 "writes each connection's type verbatim ('Real'), which the container binary's "
                                 "configuration parser does not accept. Nothing pythonfmu-specific: any FMI 2 Real "
                                 "connection fails. The row is measured with the workaround (connection variables "
                                 "passed as copies typed 'Float64'); with it the container runs the pythonfmu FMUs.")
                else:
                    notes.append("container: fmpy's container as written by create_container_fmu ran as is.")
            except Exception as error:
                build_problems["container"] = f"building the container FMU failed: {type(error).__name__}: {error}"
        runs: dict[str, list[dict[str, Any]]] = {k: [] for k in keys}
        for repeat in range(args.repeats):  # round robin: noise on a shared machine spreads over the rows
            for key in keys:
                if key in build_problems:
                    runs[key].append({"kind": key, "wall_s": None, "error": build_problems[key]})
                    continue
                step = ROWS[key][1]
                kind = "master" if key.startswith("master") else key
                result = spawn(kind, fmu_dir, work, stop_time, step)
                runs[key].append(result)
                log(f"run {repeat + 1}/{args.repeats} {key}: "
                    f"{fmt(result.get('wall_s'), '.3f')} s" + (f" ERROR {result['error']}" if result.get("error") else ""))
        rows = {key: summarise(key, runs[key], ROWS[key][1]) for key in keys}
        master_row = rows.get("master", {})
        diagnostics: dict[str, Any] = {}
        if args.diagnostics:
            for key, (label, kind, step, extra) in diagnostic_runs(stop_time).items():
                runs_d = []
                for repeat in range(args.repeats):
                    runs_d.append(spawn(kind, fmu_dir, work, stop_time, step, extra=extra))
                    log(f"diagnostic {repeat + 1}/{args.repeats} {key}: {fmt(runs_d[-1].get('wall_s'), '.3f')} s"
                        + (f" ERROR {runs_d[-1]['error']}" if runs_d[-1].get("error") else ""))
                diagnostics[key] = summarise(key, runs_d, step, label)
        for key, row in [*rows.items(), *diagnostics.items()]:
            row["ratio_to_master"] = row["median_wall_s"] / master_row["median_wall_s"] \
                if row.get("median_wall_s") and master_row.get("median_wall_s") else None
            row["index_deviation"] = None if key == "master" else \
                relative_deviation(row.get("indexes"), master_row.get("indexes"))
        if "container" in rows and container_as_is is not None:
            rows["container"]["unpatched_attempt"] = container_as_is
        memory_runs = [r.get("maxrss_mb") for r in runs.get("master", []) if r.get("error") is None]
        memory = {"master_max_rss_mb": max(memory_runs) if memory_runs else None, "runs_mb": memory_runs,
                  "what": "resource.getrusage(RUSAGE_SELF).ru_maxrss of the child running run_system (MiB)",
                  "other_rows_mb": {k: r.get("max_rss_mb") for k, r in rows.items() if k != "master"}}
        document: dict[str, Any] = {
            "benchmark": "paper_sim_d2 (issue #6)", "stop_time": stop_time, "step": STEP,
            "coarse_step": COARSE_STEP, "repeats": args.repeats,
            "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "versions": versions(),
            "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                        "load_average_at_start": load_at_start, "load_average_after_rows": os.getloadavg()},
            "rows": rows, "memory": memory, "notes": notes,
        }
        if diagnostics:
            document["diagnostics"] = diagnostics
        document["targets"] = evaluate_targets(rows, memory["master_max_rss_mb"])
        print()
        document["table_markdown"] = print_table(document)
        if args.profile:
            print()
            document["profile"] = profile(fmu_dir, work, min(args.profile_stop_time, stop_time), max(3, args.repeats))
            document["profile_markdown"] = print_profile(document["profile"])
        out = atomic_write(Path(args.out), json.dumps(document, indent=2) + "\n")
        log(f"wrote {out}")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3, help="runs per row; the table shows the median (3)")
    parser.add_argument("--stop-time", type=float, default=30.0, help="simulated time [s] (30)")
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="JSON output (benchmarks/results/latest.json)")
    parser.add_argument("--profile", action="store_true", help="also break down our master's time per step")
    parser.add_argument("--profile-stop-time", type=float, default=3.0,
                        help="simulated time of the profile's runs [s] (3; per-step costs are stationary)")
    parser.add_argument("--skip", action="append", choices=list(ROWS), help="leave a row out (repeatable)")
    parser.add_argument("--diagnostics", action="store_true",
                        help="also run the container with its native inner loop, the master at 1e-3 s with one "
                             "RK4 step per step and at 2e-4 s (extra measurements, not rows)")
    # child mode (internal)
    parser.add_argument("--child", dest="kind", choices=list(CHILDREN), help=argparse.SUPPRESS)
    parser.add_argument("--fmu-dir", help=argparse.SUPPRESS)
    parser.add_argument("--work", help=argparse.SUPPRESS)
    parser.add_argument("--step", type=float, default=STEP, help=argparse.SUPPRESS)
    parser.add_argument("--record-interval", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--io-sizes", default="{}", help=argparse.SUPPRESS)
    parser.add_argument("--set", action="append", help=argparse.SUPPRESS)
    parser.add_argument("--output-interval", type=float, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    if args.kind:
        return run_child_mode(args)
    return main_parent(args)


if __name__ == "__main__":
    sys.exit(main())
