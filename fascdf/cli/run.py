"""`fascdf build`, `run`, `explain`, `export-ssp`: the commands that assemble or run one scenario.

A run is one pass of stages, each handing the next a checked value (issue 17, item 5):
the command line -> RunRequest (read_request) -> Scenario (load_requested_scenario) ->
System (assemble_requested: the FMUs read, every check made) -> RunPlan (plan_run: the
results folder, the loop, the space) -> RunResult (run_planned: the FMUs initialised, then
stepped) -> the results folder (write_results). Bad input stops at the stage that finds it,
before the results folder is made.
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import fascdf.cli.console as console
from fascdf.errors import UserError
from fascdf.files import check_output_file, check_output_folder
from fascdf.sim.scenario import SIGNAL_FORMATS


def add_scenario_options(p: argparse.ArgumentParser) -> None:
    """The scenario and the options that change it (run, explain, export-ssp, check)."""
    p.add_argument("scenario", help="scenario file (.toml, .ssp), or the name of one (`fascdf scenarios` lists them)")
    p.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                   help="override a parameter (repeatable), e.g. observer.alpha=3")
    p.add_argument("--stop-time", type=float, default=None, metavar="SECONDS",
                   help="stop time [s] (default: the scenario's)")
    p.add_argument("--step", type=float, default=None, metavar="SECONDS",
                   help="communication step [s] (default: the scenario's); must divide the run")
    p.add_argument("--swap", action="append", metavar="COMPONENT=PATH.fmu",
                   help="replace a component's FMU, same parameters and wiring "
                        "({fmus}/X.fmu: the project's built FMUs)")


@dataclass(frozen=True)
class RunRequest:
    """Stage 1 of every scenario command: what the command line asks, parsed and checked."""

    scenario: Path                   # resolved (a path, or a name on the search path)
    overrides: dict[str, str]        # --set, "component.variable" -> text
    swaps: dict[str, Path]           # --swap, component -> FMU
    stop_time: float | None
    step: float | None
    compiled: bool                   # --compiled: swap in every compiled twin
    notes_to_stderr: bool            # --quiet: the --compiled note goes to stderr
    continuous: bool = False         # --continuous: one solver for every Model Exchange component


def read_request(args: argparse.Namespace) -> RunRequest:
    """The scenario options of `args` as a RunRequest (UserError on a malformed --set or --swap)."""
    from fascdf.sim.scenario import resolve_scenario
    from fascdf.sim.system import parse_overrides, parse_swaps

    return RunRequest(resolve_scenario(args.scenario), parse_overrides(args.set or []), parse_swaps(args.swap or []),
                      args.stop_time, args.step, bool(getattr(args, "compiled", False)),
                      bool(getattr(args, "quiet", False)), bool(getattr(args, "continuous", False)))


def load_requested_scenario(request: RunRequest) -> Any:
    """Stage 2: the Scenario the request names, a TOML file (with what it extends) or an SSP."""
    from fascdf.sim.scenario import load_scenario

    path = request.scenario
    if not (path.suffix == ".ssp" or (path / "SystemStructure.ssd").is_file()):
        return load_scenario(path)
    from fascdf.tools.ssp import load_ssp

    scenario = load_ssp(path)
    for value, option, setting in ((scenario.stop_time, request.stop_time, "stop time"),
                                   (scenario.step, request.step, "step")):
        if not math.isfinite(value) and option is None:
            raise UserError(path, "ssd:DefaultExperiment", f"the SSP gives no {setting}",
                            f"pass --{setting.replace(' ', '-')}")
    return scenario


def assemble_requested(scenario: Any, request: RunRequest) -> Any:
    """Stage 3: the checked System (FMUs read, swaps and --compiled applied, every check made)."""
    from fascdf.sim.system import assemble

    swaps = dict(request.swaps)
    if request.compiled:
        from fascdf.sim.compiled_twins import compiled_swaps

        compiled, already = compiled_swaps(scenario, swaps)
        notes = [f"{name} -> {twin}" for name, twin in compiled.items()] + [f"{name} already compiled"
                                                                             for name in already]
        print("--compiled: " + ", ".join(notes), file=sys.stderr if request.notes_to_stderr else sys.stdout)
        swaps.update(compiled)
    return assemble(scenario, request.overrides, request.stop_time, request.step, swaps,
                    continuous=request.continuous)


def load_system(args: argparse.Namespace) -> Any:
    """The assembled, checked System of the scenario the arguments name (UserError on bad input):
    request -> scenario -> system, each stage handing the next a checked value."""
    request = read_request(args)
    return assemble_requested(load_requested_scenario(request), request)


def command_build(args: argparse.Namespace) -> int:
    from fascdf.sim.locations import FMU_DIR_VARIABLE, project_fmu_dir

    if args.out:
        out = Path(args.out)
    else:
        base = project_fmu_dir()
        if base is None:
            raise UserError("fascdf build", "--out", "fascdf is not installed from a project folder, so there is "
                            "no default FMU folder", f"pass --out DIR (and set {FMU_DIR_VARIABLE}=DIR for {{fmus}}/)")
        out = base / "fmi3" if args.fmi == 3 else base
    check_output_folder(out, "--out")
    from fascdf.tools.build.runtime import RuntimeBuildError

    try:
        if args.fmi == 3:
            from fascdf.tools.build.pythonfmu3 import build_all_fmi3

            paths = build_all_fmi3(out, runtime=args.runtime)
        else:
            from fascdf.tools.build.pythonfmu2 import build_all

            paths = build_all(out, runtime=args.runtime)
    except RuntimeBuildError as error:
        raise UserError("fascdf build", "--runtime fascdf", " ".join(str(error).split())[:300],
                        "install a C compiler (cc) or point $CC at one, or pass --runtime pythonfmu to keep "
                        "pythonfmu's own binary") from None
    if not args.no_c:
        from fascdf.tools.build.compiled import build_all_compiled, platform_notes

        try:
            for line in platform_notes(args.fmi, args.platforms):
                print(line)
            paths.extend(build_all_compiled(out, args.fmi, args.platforms))
        except RuntimeError as error:
            raise UserError("fascdf build", "compiled blocks", " ".join(str(error).split())[:300],
                            "install the compiler it names (or a C compiler, cc), choose the platforms with "
                            "--platforms, or pass --no-c to build the Python FMUs only") from None
    for path in paths:
        print(f"built {path}")
    if not args.no_c:
        from fascdf.sim.loop_library import LoopLibraryUnavailable, library_path

        try:
            print(f"compiled loop of the master: {library_path()}")
        except LoopLibraryUnavailable as error:
            print(f"warning: {error}; `fascdf run` will use the Python loop", file=sys.stderr)
    return 0


def command_run(args: argparse.Namespace) -> int:
    if args.realtime is not None and not args.realtime > 0:
        raise UserError("--realtime", str(args.realtime), "must be > 0", "e.g. --realtime 1 for real time")
    request = read_request(args)
    system = assemble_requested(load_requested_scenario(request), request)
    plan = plan_run(system, args)
    plan.folder.lock()
    from fascdf.explore.monitor import start_monitor

    try:
        plan.monitor = start_monitor(system, args)
        result = run_planned(plan)
        return write_results(plan, result)
    finally:
        plan.folder.release()
        if plan.monitor is not None:
            plan.monitor.close()


@dataclass
class RunPlan:
    """Stage 4: how a checked System will run and where its results go (all checked)."""

    system: Any
    folder: Any                    # fascdf.sim.run_folder.ResultFolder, not created yet
    loop: str
    loop_note: str | None
    realtime: float | None
    figures: bool
    quiet: bool
    signal_format: str             # csv, mat or parquet (fascdf.sim.scenario.SIGNAL_FORMATS)
    staged: list[Path] = field(default_factory=list)   # the staging folder, once the FMUs initialised
    monitor: Any = None            # fascdf.explore.monitor.Monitor of --monitor, serving


def plan_run(system: Any, args: argparse.Namespace) -> RunPlan:
    """The results folder (checked, not made), the step loop and the space the results need."""
    from fascdf.sim.master import choose_loop
    from fascdf.sim.run_folder import ResultFolder, estimated_result_bytes

    folder = ResultFolder(Path(args.out) if args.out else Path("results") / system.scenario.name)
    previous = folder.previous_scenario()
    if previous is not None and previous != system.scenario.name:
        print(f"warning: {folder.target} holds a result of scenario {previous}; this run of "
              f"{system.scenario.name} replaces it if it completes", file=sys.stderr)
    for warning in system.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    loop, loop_note = choose_loop(system, args.loop)
    if loop_note:
        print(f"warning: {loop_note}", file=sys.stderr)
    figure_count = 0 if args.no_figures else len(system.scenario.figure_specs)
    signal_format = args.format or system.scenario.record_format
    folder.check_space(estimated_result_bytes(system.steps // system.scenario.record_interval + 1,
                                              len(system.recorded), figure_count, signal_format))
    return RunPlan(system, folder, loop, loop_note, args.realtime, not args.no_figures, args.quiet, signal_format)


def _stage(plan: RunPlan) -> None:
    """Make the staging folder: once the FMUs accepted their parameters, so a refused one leaves none."""
    plan.staged.append(plan.folder.create())
    for removed in plan.folder.removed_stale:
        print(f"note: removed {removed}", file=sys.stderr)
    if not plan.quiet:
        system = plan.system
        print(f"running {system.scenario.name}: {system.steps} steps of {system.step:g} s ({plan.loop} loop)",
              flush=True)


def run_planned(plan: RunPlan) -> Any:
    """Stage 5: initialise and step the FMUs. A parameter an FMU refuses when it initialises is
    bad input (UserError); any other ending is a RunResult, its staging folder made."""
    from fascdf.sim.master import run_system
    from fascdf.sim.system import parameter_rule_error

    try:
        progress, close = console.progress_reporter(plan.system.steps, plan.quiet)
        try:
            result = run_system(plan.system, progress, realtime=plan.realtime, loop=plan.loop,
                                on_initialised=lambda: _stage(plan),
                                on_recording=plan.monitor.attach if plan.monitor is not None else None)
        finally:
            close()
    except BaseException as error:
        if plan.staged:
            plan.folder.keep_incomplete()
        if plan.monitor is not None:
            plan.monitor.finish("interrupted" if isinstance(error, KeyboardInterrupt) else "failed",
                                str(error) or type(error).__name__, None)
        raise
    if plan.monitor is not None:
        plan.monitor.finish(result.status, result.error, result.realtime)
    result.loop_note = result.loop_note or plan.loop_note
    if not plan.staged:
        if result.parameter_rule is not None:
            raise parameter_rule_error(plan.system, *result.parameter_rule)
        _stage(plan)
    return result


def write_results(plan: RunPlan, result: Any) -> int:
    """Stage 6: the files (metrics.json last), then the folder placed or kept as incomplete."""
    from fascdf.sim.results import compute_indexes, metrics_document, write_figures, write_metrics, write_signals

    system, folder, staging = plan.system, plan.folder, plan.staged[0]
    document: dict[str, Any] | None = None
    written = staging
    try:
        indexes = compute_indexes(system, result) if result.completed else dict.fromkeys(system.scenario.indexes)
        document = metrics_document(system, result, indexes)
        if not result.completed:  # over the steps done only: never where a result's indexes stand
            document["run"]["partial_indexes"] = compute_indexes(system, result)
        written = staging / f"signals.{plan.signal_format}"
        progress, close = console.progress_reporter(len(result.times), plan.quiet, unit="row",
                                                    what=f"writing {written.name}")
        try:
            write_signals(staging, plan.signal_format, system, result, document, progress)
        finally:
            close()
        if result.completed and plan.figures:
            written = staging / "figures"
            write_figures(written, system, result)
        written = staging / "metrics.json"   # last: a folder says completed only with every file in it
        write_metrics(written, document)
    except KeyboardInterrupt as interrupt:  # a second Ctrl-C, or SIGTERM while the results were written
        if document is not None:
            _mark_interrupted(staging / "metrics.json", document, written)
        place = folder.keep_incomplete()
        kept = f"; what was written is in {place}" if place else ""
        print(f"error: interrupted while writing the results{kept}", file=sys.stderr)
        return console.exit_code("interrupted", getattr(interrupt, "signal_number", None))
    except OSError as error:   # e.g. the disk filled up after all: name the file that could not be written
        error.filename = error.filename or str(written)
        place = folder.keep_incomplete()
        if place is not None:
            print(f"partial results are in {place}", file=sys.stderr)
        raise
    except BaseException:
        folder.keep_incomplete()
        raise
    pacing = console.realtime_summary(result.realtime)
    if not result.completed:
        place = folder.keep_incomplete()
        print(f"error: {result.error}", file=sys.stderr)
        kept = f"; {folder.target} still holds the last complete result" if folder.target.exists() else ""
        print(f"partial results (status {result.status}) are in {place}{kept}", file=sys.stderr)
        if pacing:
            print(pacing, file=sys.stderr)
        return console.exit_code(result.status, result.signal_number)
    place = folder.publish()
    if folder.incomplete.exists():
        print(f"note: {folder.incomplete} holds an older run that did not complete; delete it when it is no "
              "longer needed", file=sys.stderr)
    if not plan.quiet:
        for line in console.index_lines(indexes):
            print(line)
        if pacing:
            print(pacing)
        print(f"{console.speed_line(result.steps_done, system.step, result.wall_time)}, {result.loop} loop; "
              f"results in {place}")
    return 0


def _mark_interrupted(path: Path, document: dict[str, Any], writing: Path) -> None:
    """metrics.json of a run stopped while its results were written: not completed, whatever it reached."""
    from fascdf.sim.results import write_metrics

    run = document["run"]
    indexes = {key: document.pop(key) for key in [k for k in document if k != "run"]}
    document.update(dict.fromkeys(indexes))   # null, as for every run that did not complete
    run.setdefault("partial_indexes", indexes)
    run.update(completed=False, status="interrupted",
               error=f"interrupted while writing {writing.name}; the files may be incomplete")
    try:
        write_metrics(path, document)
    except (OSError, KeyboardInterrupt):
        path.unlink(missing_ok=True)   # better no metrics.json than one that says completed


def command_export_ssp(args: argparse.Namespace) -> int:
    from fascdf.tools.ssp import export_ssp

    output = check_output_file(Path(args.output), "export-ssp OUTPUT", (".ssp",))
    system = load_system(args)
    path = export_ssp(system, output)
    print(f"wrote {path}: {len(system.interfaces)} components, {len(system.scenario.connections)} connections")
    return 0


def command_explain(args: argparse.Namespace) -> int:
    system = load_system(args)
    print(f"scenario {system.scenario.name}: {system.steps} steps of {system.step:g} s "
          f"from {system.start_time:g} s to {system.stop_time:g} s")
    print(system.schedule.explain())
    for warning in system.warnings:
        print(f"warning: {warning}")
    return 0


def add_run_commands(sub: argparse._SubParsersAction) -> None:
    build = sub.add_parser("build", help="build the FMUs (into the project's fmus/)")
    build.add_argument("--out", default=None, metavar="DIR",
                       help="output folder (default: the project's fmus/, or fmus/fmi3/ with --fmi 3; "
                            "FASCDF_FMU_DIR if set)")
    build.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version of the blocks")
    build.add_argument("--no-c", action="store_true",
                       help="skip the compiled blocks (ManipulatorC, CdfObserverC, FasControllerC)")
    from fascdf.tools.build.targets import add_platforms_option

    add_platforms_option(build)
    build.add_argument("--runtime", choices=("fascdf", "pythonfmu"), default="fascdf",
                       help="native library of the Python FMUs: fascdf's own (c/pythonfmu_runtime, default) or "
                            "the one pythonfmu ships")
    build.set_defaults(func=command_build)

    run = sub.add_parser("run", help="run a scenario (.toml or .ssp): signals, indexes, figures")
    add_scenario_options(run)
    from fascdf.explore.monitor import add_monitor_options

    add_monitor_options(run)
    run.add_argument("--out", default=None, metavar="DIR",
                     help="results folder (default results/<scenario>/); replaced only by a run that completes")
    run.add_argument("--quiet", action="store_true", help="no progress, no summary (errors still print)")
    run.add_argument("--no-figures", action="store_true", help="skip the figures")
    run.add_argument("--format", choices=SIGNAL_FORMATS, default=None,
                     help="the signals' file: signals.csv (default), signals.mat (the dsres layout Dymola, "
                          "OpenModelica and MATLAB read) or signals.parquet (default: the scenario's [record] format)")
    run.add_argument("--realtime", nargs="?", type=float, const=1.0, default=None, metavar="FACTOR",
                     help="pace the run against the wall clock: FACTOR simulated seconds per second (default 1); "
                          "prints the lateness summary")
    run.add_argument("--loop", choices=("native", "python"), default="auto",
                     help="the step loop: native (compiled, the default when it can run the system) or python; "
                          "both give the same numbers")
    run.add_argument("--continuous", action="store_true",
                     help="integrate all (Model Exchange) components together with one solver, the connections "
                          "evaluated at every right-hand-side evaluation (as [experiment] mode = \"continuous\")")
    run.set_defaults(func=command_run)

    explain = sub.add_parser("explain", help="print the co-simulation schedule and why")
    add_scenario_options(explain)
    explain.set_defaults(func=command_explain)
    for command in (run, explain):
        command.add_argument("--compiled", action="store_true",
                             help="swap every component whose FMU has a compiled twin <Name>C.fmu beside it "
                                  "for that twin")

    export = sub.add_parser("export-ssp", help="write the scenario as an SSP 1.0 archive")
    add_scenario_options(export)
    export.add_argument("output", help="the .ssp file to write")
    export.set_defaults(func=command_export_ssp)
