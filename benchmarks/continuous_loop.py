"""The continuous paper loop (issue 19) against the sampled one, in the same run:
`paper_sim_d2_c` as `fascdf run` runs it (the compiled blocks' Co-Simulation in the master's
compiled loop) and `paper_sim_d2_c --continuous` (their Model Exchange sides integrated
together by RK4 at 1e-4 s in the compiled continuous loop, c/master_loop/continuous_loop.c).
Each measurement is a fresh interpreter; the rows take turns. The wall time is that of
`run_system` (instantiation to freeing); the real-time factor is simulated time / median wall
time. The 30 s runs also give the indexes against the monolithic reference
(tests/reference/indexes.json).

    python benchmarks/continuous_loop.py [--repeats 3] [--stop-time 30] [--out FILE.json] [--fmu-dir DIR]

(--fmu-dir: take ManipulatorC.fmu, CdfObserverC.fmu, FasControllerC.fmu from DIR instead of
building them from the working tree.)

(default output: benchmarks/results/continuous_loop-<UTC date>.json)
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
ROWS = ("sampled", "continuous")
#: the issue's target for the continuous loop at the paper's output interval (1e-4 s)
TARGET_REAL_TIME_FACTOR = 10.0


def child(row: str, scenario: Path, stop_time: float) -> dict[str, Any]:
    from fascdf.sim.master import run_system
    from fascdf.sim.results import compute_indexes
    from fascdf.sim.scenario import load_scenario
    from fascdf.sim.system import assemble

    system = assemble(load_scenario(scenario), {}, stop_time, continuous=row == "continuous")
    t0, c0 = time.perf_counter(), time.process_time()
    result = run_system(system)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"wall_s": wall, "cpu_s": cpu, "loop": result.loop, "mode": result.mode, "completed": result.completed,
            "error": result.error, "solver": result.solvers.get("system"),
            "indexes": compute_indexes(system, result) if result.completed else None}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--stop-time", type=float, default=30.0)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--child", choices=ROWS)
    parser.add_argument("--scenario", type=Path)
    parser.add_argument("--fmu-dir", type=Path)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.scenario, args.stop_time)))
        return 0
    sys.path.insert(0, str(ROOT))
    from fascdf.files import atomic_write
    from fascdf.tools.build.compiled import build_all_compiled

    with tempfile.TemporaryDirectory(prefix="fascdf_continuous_bench_") as folder:
        work = Path(folder)
        fmus = args.fmu_dir.resolve() if args.fmu_dir else work / "fmus"
        if not args.fmu_dir:
            build_all_compiled(fmus, 2)
        for name in ("paper_sim_d2", "paper_sim_d2_c"):
            text = (ROOT / "scenarios" / f"{name}.toml").read_text()
            (work / f"{name}.toml").write_text(text.replace('"{fmus}/', f'"{fmus.as_posix()}/'))
        runs: dict[str, list[dict[str, Any]]] = {row: [] for row in ROWS}
        environment = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (str(ROOT),
                                                                                 os.environ.get("PYTHONPATH"))))}
        for _ in range(args.repeats):
            for row in ROWS:
                output = subprocess.run([sys.executable, __file__, "--child", row, "--scenario",
                                         str(work / "paper_sim_d2_c.toml"), "--stop-time", repr(args.stop_time)],
                                        check=True, capture_output=True, text=True, env=environment).stdout
                runs[row].append(json.loads(output.strip().splitlines()[-1]))
                last = runs[row][-1]
                print(f"{row}: {last['wall_s']:.2f} s ({last['mode']}, {last['loop']} loop)", flush=True)
    median = {row: statistics.median(r["wall_s"] for r in runs[row]) for row in ROWS}
    factor = {row: args.stop_time / median[row] for row in ROWS}
    cpu = {row: statistics.median(r["cpu_s"] for r in runs[row]) for row in ROWS}
    report: dict[str, Any] = {
        "what": "paper_sim_d2_c --continuous (RK4 at 1e-4 s, compiled continuous loop) against the sampled "
                "paper_sim_d2_c (compiled blocks, compiled loop), same run (issue 19)",
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "stop_time": args.stop_time, "output_interval": 1e-4, "repeats": args.repeats,
        "load_average": list(os.getloadavg()), "median_wall_s": median, "real_time_factor": factor,
        "median_cpu_s": cpu, "cpu_real_time_factor": {row: args.stop_time / cpu[row] for row in ROWS},
        "ratio_continuous_to_sampled": median["continuous"] / median["sampled"],
        "target_real_time_factor": TARGET_REAL_TIME_FACTOR, "runs": runs}
    if args.stop_time == 30.0:
        reference = json.loads((ROOT / "tests" / "reference" / "indexes.json").read_text())
        expected = reference["scenarios"]["paper_sim_d2"]["indexes"]
        report["relative_to_reference"] = {row: {k: (runs[row][0]["indexes"][k] - v) / v for k, v in expected.items()}
                                           for row in ROWS}
    print(f"real-time factor: continuous {factor['continuous']:.1f} (target >= {TARGET_REAL_TIME_FACTOR:g}), "
          f"sampled {factor['sampled']:.1f}; continuous / sampled wall time "
          f"{report['ratio_continuous_to_sampled']:.2f}")
    today = f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d}"
    out = args.out or ROOT / "benchmarks" / "results" / f"continuous_loop-{today}.json"
    atomic_write(out, json.dumps(report, indent=2) + "\n")
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
