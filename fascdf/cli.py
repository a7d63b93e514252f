"""Command line: fascdf build | run | explain | compare."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from fascdf.errors import UserError

EXIT_USAGE = 2


def _progress_bar(total: int, quiet: bool):
    if quiet or not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="step", unit_scale=True, dynamic_ncols=True, file=sys.stderr)

    def update(done: int, _total: int) -> None:
        bar.update(done - bar.n)

    return update, bar.close


def command_build(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out else (Path("fmus") / "fmi3" if args.fmi == 3 else Path("fmus"))
    if args.fmi == 3:
        from fascdf.tools.build.pythonfmu3 import build_all_fmi3

        paths = build_all_fmi3(out)
    else:
        from fascdf.tools.build.pythonfmu2 import build_all

        paths = build_all(out)
    if not args.no_c:
        from fascdf.tools.build.compiled import build_all_compiled

        try:
            paths.extend(build_all_compiled(out, args.fmi))
        except RuntimeError as error:
            raise UserError("fascdf build", "compiled blocks", " ".join(str(error).split())[:300],
                            "install a C compiler (cc), or pass --no-c to build the Python FMUs only") from None
    for path in paths:
        print(f"built {path}")
    if not args.no_c:
        from fascdf.sim.loop_library import LoopLibraryUnavailable, library_path

        try:
            print(f"compiled loop of the master: {library_path()}")
        except LoopLibraryUnavailable as error:
            print(f"warning: {error}; `fascdf run` will use the Python loop", file=sys.stderr)
    return 0


def _is_compiled_twin(fmu: Path) -> bool:
    """X C.fmu beside X.fmu: already the compiled build of a block."""
    return fmu.stem.endswith("C") and fmu.with_name(f"{fmu.stem[:-1]}.fmu").is_file()


def compiled_swaps(scenario: Any, swaps: dict[str, Path]) -> tuple[dict[str, Path], list[str]]:
    """Every component whose FMU has a compiled twin <Name>C.fmu in the same folder, swapped
    for it (components the user swapped explicitly keep their FMU), and the components that
    already run a compiled twin. UserError if there is nothing compiled at all."""
    found: dict[str, Path] = {}
    already: list[str] = []
    looked: list[str] = []
    for name, component in scenario.components.items():
        fmu = swaps.get(name, component.fmu)
        if _is_compiled_twin(fmu):
            already.append(name)
            continue
        if name in swaps:
            continue
        twin = fmu.with_name(f"{fmu.stem}C.fmu")
        looked.append(str(twin))
        if twin.is_file():
            found[name] = twin
    if not found and not already:
        raise UserError(scenario.path, "--compiled", "no component's FMU has a compiled twin "
                        f"(looked for {', '.join(looked) or 'nothing: every component is swapped'})",
                        "run `fascdf build` (or `fascdf build --fmi 3`), which builds ManipulatorC.fmu, "
                        "CdfObserverC.fmu and FasControllerC.fmu next to the Python FMUs")
    return found, already


def _load(args: argparse.Namespace):
    from fascdf.sim.scenario import load_scenario, resolve_scenario
    from fascdf.sim.system import assemble, parse_overrides, parse_swaps

    path = resolve_scenario(args.scenario)
    if path.suffix == ".ssp" or (path / "SystemStructure.ssd").is_file():
        from fascdf.tools.ssp import load_ssp

        scenario = load_ssp(path)
        settings = ((scenario.stop_time, args.stop_time, "stop time"), (scenario.step, args.step, "step"))
        for value, option, field in settings:
            if not math.isfinite(value) and option is None:
                raise UserError(path, "ssd:DefaultExperiment", f"the SSP gives no {field}",
                                f"pass --{field.replace(' ', '-')}")
    else:
        scenario = load_scenario(path)
    swaps = parse_swaps(args.swap or [])
    if getattr(args, "compiled", False):
        compiled, already = compiled_swaps(scenario, swaps)
        notes = [f"{name} -> {twin}" for name, twin in compiled.items()] + [f"{name} already compiled"
                                                                             for name in already]
        print("--compiled: " + ", ".join(notes), file=sys.stderr if getattr(args, "quiet", False) else sys.stdout)
        swaps.update(compiled)
    return assemble(scenario, parse_overrides(args.set or []), args.stop_time, args.step, swaps)


def command_run(args: argparse.Namespace) -> int:
    from fascdf.sim.master import choose_loop, run_system
    from fascdf.sim.realtime import summary_line
    from fascdf.sim.results import (
        compute_indexes,
        metrics_document,
        write_figures,
        write_metrics,
        write_signals_csv,
    )

    if args.realtime is not None and not args.realtime > 0:
        raise UserError("--realtime", str(args.realtime), "must be > 0", "e.g. --realtime 1 for real time")
    system = _load(args)
    for warning in system.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    loop, loop_note = choose_loop(system, args.loop)
    if loop_note:
        print(f"warning: {loop_note}", file=sys.stderr)
    out = Path(args.out) if args.out else Path("results") / system.scenario.name
    out.mkdir(parents=True, exist_ok=True)
    if not args.quiet:
        print(f"running {system.scenario.name}: {system.steps} steps of {system.step:g} s ({loop} loop)", flush=True)
    progress, close = _progress_bar(system.steps, args.quiet)
    try:
        result = run_system(system, progress, realtime=args.realtime, loop=loop)
        result.loop_note = loop_note
    finally:
        close()
    indexes = compute_indexes(system, result)
    write_signals_csv(out / "signals.csv", result)
    write_metrics(out / "metrics.json", metrics_document(system, result, indexes))
    if result.completed and not args.no_figures:
        write_figures(out / "figures", system, result)
    if not args.quiet:
        for key, value in indexes.items():
            print(f"{key:>12} = {value:.6g}" if value is not None else f"{key:>12} = n/a")
        rtf = result.steps_done * system.step / result.wall_time if result.wall_time else float("nan")
        print(f"{result.steps_done} steps in {result.wall_time:.2f} s (real-time factor {rtf:.2f}, "
              f"{result.loop} loop); results in {out}")
        if result.realtime is not None:
            print(summary_line(result.realtime), flush=True)
    if not result.completed:
        print(f"error: {result.error}; results so far are in {out} (metrics.json says completed: false)",
              file=sys.stderr)
        return 130 if result.error and result.error.startswith("interrupted") else 1
    return 0


def command_export_ssp(args: argparse.Namespace) -> int:
    from fascdf.tools.ssp import export_ssp

    system = _load(args)
    path = export_ssp(system, Path(args.output))
    print(f"wrote {path}: {len(system.interfaces)} components, {len(system.scenario.connections)} connections")
    return 0


def command_explain(args: argparse.Namespace) -> int:
    system = _load(args)
    print(f"scenario {system.scenario.name}: {system.steps} steps of {system.step:g} s "
          f"from {system.start_time:g} s to {system.stop_time:g} s")
    print(system.schedule.explain())
    for warning in system.warnings:
        print(f"warning: {warning}")
    return 0


def command_compare(args: argparse.Namespace) -> int:
    documents = []
    for folder in (args.dir_a, args.dir_b):
        path = Path(folder) / "metrics.json"
        try:
            documents.append(json.loads(path.read_text()))
        except FileNotFoundError:
            raise UserError(path, "", "no metrics.json here", "give a folder written by `fascdf run`") from None
        except json.JSONDecodeError as error:
            raise UserError(path, "", f"not valid JSON ({error})") from None
    a, b = documents
    keys = [k for k in a if k != "run" and k in b]
    print(f"{'index':>12}  {'A':>12}  {'B':>12}  {'A vs B':>9}")
    for key in keys:
        va, vb = a[key], b[key]
        change = f"{(va - vb) / vb * 100:+.2f}%" if isinstance(va, float) and isinstance(vb, float) and vb else "n/a"
        print(f"{key:>12}  {va:>12.6g}  {vb:>12.6g}  {change:>9}")
    print(f"A = {args.dir_a}, B = {args.dir_b}; the change is (A - B) / B, as Section 5.2 compares the cases")
    return 0


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="fascdf", description=__doc__)
    sub = top.add_subparsers(dest="command", required=True)
    build = sub.add_parser("build", help="build the FMUs into fmus/")
    build.add_argument("--out", default=None, help="output folder (default fmus/, or fmus/fmi3/ with --fmi 3)")
    build.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version of the blocks")
    build.add_argument("--no-c", action="store_true",
                       help="skip the compiled blocks (ManipulatorC, CdfObserverC, FasControllerC)")
    build.set_defaults(func=command_build)
    for name, func, text in (("run", command_run, "run a scenario (.toml or .ssp)"),
                             ("explain", command_explain, "print the co-simulation schedule"),
                             ("export-ssp", command_export_ssp, "write the scenario as an SSP archive")):
        p = sub.add_parser(name, help=text)
        p.add_argument("scenario", help="scenario file (.toml, .ssp), or a name in scenarios/")
        if name == "export-ssp":
            p.add_argument("output", help="the .ssp file to write")
        p.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE", help="override a parameter")
        p.add_argument("--stop-time", type=float, default=None)
        p.add_argument("--step", type=float, default=None)
        p.add_argument("--swap", action="append", metavar="COMPONENT=PATH.fmu",
                       help="replace a component's FMU (same parameters and connections)")
        if name in ("run", "explain"):
            p.add_argument("--compiled", action="store_true",
                           help="swap every component whose FMU has a compiled twin <Name>C.fmu beside it "
                                "for that twin")
        if name == "run":
            p.add_argument("--out", default=None, help="results folder (default results/<scenario>/)")
            p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
            p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
            p.add_argument("--realtime", nargs="?", type=float, const=1.0, default=None, metavar="FACTOR",
                           help="pace the run against the wall clock (FACTOR simulated s per s, default 1)")
            p.add_argument("--loop", choices=("native", "python"), default="auto",
                           help="the step loop: native (compiled, the default when it can run the system) "
                                "or python; both give the same numbers")
        p.set_defaults(func=func)
    compare = sub.add_parser("compare", help="compare the indexes of two runs")
    compare.add_argument("dir_a")
    compare.add_argument("dir_b")
    compare.set_defaults(func=command_compare)
    from fascdf.tools.sweep.cli import (
        add_sweep_commands,  # cheap: dask loads when a sweep runs
    )

    add_sweep_commands(sub)
    from fascdf.tools.rig_emulator.cli import add_rig_commands

    add_rig_commands(sub)
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except UserError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
