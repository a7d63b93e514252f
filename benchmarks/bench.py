"""Performance benchmark of the paper_sim_d2 system (issue #6).

    python benchmarks/bench.py [--repeats N] [--stop-time T] [--out FILE.json] [--profile]

Runs the three Python FMUs (1e-4 s communication step, 30 s by default) in

  master       our master (fascdf.sim.master.run_system) as `fascdf run` runs it: its compiled
               loop, recording every output every step
  master_python  the same with the master's Python loop (the reference of the compiled one)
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
(PASS/FAIL), and writes everything as JSON (default benchmarks/results/bench-<UTC date>.json).

--profile adds a per-communication-step breakdown of the Python loop's time (block numerics,
slave wrappers, FMI calls, the master's own loop and recording, setup), each part measured
in isolation in its own fresh interpreter.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

from bench_build import build_container, build_fmus, build_ssp, parameters_not_at_defaults
from bench_common import (
    COARSE_STEP,
    DEFAULT_OUT,
    MARKER,
    ROWS,
    STEP,
    index_signals,
    log,
    max_rss_mb,
    preload,
    scenario_indexes,
    spawn,
)
from bench_profile import CHILDREN
from bench_report import (
    diagnostic_runs,
    evaluate_targets,
    fmt,
    print_profile,
    print_table,
    profile,
    relative_deviation,
    summarise,
)

from fascdf.files import atomic_write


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
                kind = key if key in CHILDREN else "master"   # master_1e-3: the master at another step
                result = spawn(kind, fmu_dir, work, stop_time, step)
                runs[key].append(result)
                failure = f" ERROR {result['error']}" if result.get("error") else ""
                log(f"run {repeat + 1}/{args.repeats} {key}: {fmt(result.get('wall_s'), '.3f')} s{failure}")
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
    parser.add_argument("--out", default=str(DEFAULT_OUT),
                        help="JSON output (default benchmarks/results/bench-<UTC date>.json)")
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
