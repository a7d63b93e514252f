"""Sweep throughput: runs per minute of `fascdf sweep` on the paper scenario with 1 and 2
local workers (issue 7), with the pythonfmu blocks and with their compiled twins (issue 14).
Each measurement is a fresh `fascdf sweep` process; the wall time includes starting the local
cluster, as a user sees it. A compiled run is so short that the cluster's start and the
per-run setup dominate, so the compiled rows sweep more runs (--compiled-runs).

    python benchmarks/sweep_throughput.py [--runs 8] [--compiled-runs 64] [--step 1e-3] [--out FILE.json]

(default output: benchmarks/results/sweep_throughput-<UTC date>.json)
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from fascdf.files import atomic_write

ROOT = Path(__file__).resolve().parent.parent


def measure(blocks: str, workers: int, runs: int, step: float, fmus: Path, work: Path) -> dict[str, Any]:
    name = "paper_sim_d2" if blocks == "pythonfmu" else "paper_sim_d2_c"
    for source in ("paper_sim_d2", name):   # the compiled scenario extends the Python one
        (work / f"{source}.toml").write_text((ROOT / "scenarios" / f"{source}.toml").read_text()
                                             .replace('"{fmus}/', f'"{fmus.as_posix()}/'))
    scenario = work / f"{name}.toml"
    alphas = ",".join(f"{1.5 + 2.5 * i / max(1, runs - 1):.6g}" for i in range(runs))
    out = work / f"sweep_{blocks}_{workers}"
    start = time.perf_counter()
    completed = subprocess.run([sys.executable, "-m", "fascdf", "sweep", str(scenario), "--grid",
                                f"observer.alpha={alphas}", "--workers", str(workers), "--step", str(step),
                                "--out", str(out), "--quiet"], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if completed.returncode != 0:
        raise SystemExit(f"sweep of {blocks} blocks with {workers} worker(s) failed: {completed.stderr.strip()[-500:]}")
    rows = (out / "runs.csv").read_text().strip().splitlines()[1:]
    return {"blocks": blocks, "workers": workers, "runs": len(rows), "wall_s": wall,
            "runs_per_minute": 60.0 * len(rows) / wall}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8, help="runs per sweep with the pythonfmu blocks")
    parser.add_argument("--compiled-runs", type=int, default=64, help="runs per sweep with the compiled blocks")
    parser.add_argument("--step", type=float, default=1e-3)
    today = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / f"sweep_throughput-{today}.json"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="fascdf_sweep_bench_") as folder:
        work = Path(folder)
        subprocess.run([sys.executable, "-m", "fascdf", "build", "--out", str(work / "fmus")],
                       check=True, capture_output=True)
        load_before = os.getloadavg()
        rows = [measure(blocks, w, args.runs if blocks == "pythonfmu" else args.compiled_runs, args.step,
                        work / "fmus", work) for blocks in ("pythonfmu", "compiled") for w in (1, 2)]
    rate = {(r["blocks"], r["workers"]): r["runs_per_minute"] for r in rows}
    document = {"scenario": "paper_sim_d2 (pythonfmu blocks), paper_sim_d2_c (compiled blocks)", "stop_time": 30.0,
                "step": args.step, "cpu_count": os.cpu_count(),
                "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
                "load_average": load_before, "load_average_after": os.getloadavg(), "rows": rows,
                "speedup_2_over_1": rate[("pythonfmu", 2)] / rate[("pythonfmu", 1)],
                "compiled_over_pythonfmu": {str(w): rate[("compiled", w)] / rate[("pythonfmu", w)] for w in (1, 2)}}
    atomic_write(Path(args.out), json.dumps(document, indent=2) + "\n")
    print("| blocks | workers | runs | wall [s] | runs per minute |\n|---|---|---|---|---|")
    for row in rows:
        print(f"| {row['blocks']} | {row['workers']} | {row['runs']} | {row['wall_s']:.1f} | "
              f"{row['runs_per_minute']:.1f} |")
    print(f"speed-up with 2 workers: {document['speedup_2_over_1']:.2f}x; compiled against pythonfmu: "
          f"{document['compiled_over_pythonfmu']} (load average {load_before[0]:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
