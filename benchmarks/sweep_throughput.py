"""Sweep throughput: runs per minute of `fascdf sweep` on the paper scenario with 1 and 2
local workers (issue 7). Each measurement is a fresh `fascdf sweep` process; the wall time
includes starting the local cluster, as a user sees it.

    python benchmarks/sweep_throughput.py [--runs 8] [--step 1e-3] [--out FILE.json]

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

from fascdf.files import atomic_write

ROOT = Path(__file__).resolve().parent.parent


def measure(workers: int, runs: int, step: float, fmus: Path, work: Path) -> dict[str, float]:
    scenario = work / "paper_sim_d2.toml"
    scenario.write_text((ROOT / "scenarios" / "paper_sim_d2.toml").read_text()
                        .replace('"../fmus/', f'"{fmus.as_posix()}/'))
    alphas = ",".join(f"{1.5 + 0.25 * i:g}" for i in range(runs))
    out = work / f"sweep_{workers}"
    start = time.perf_counter()
    completed = subprocess.run([sys.executable, "-m", "fascdf", "sweep", str(scenario), "--grid",
                                f"observer.alpha={alphas}", "--workers", str(workers), "--step", str(step),
                                "--out", str(out), "--quiet"], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if completed.returncode != 0:
        raise SystemExit(f"sweep with {workers} worker(s) failed: {completed.stderr.strip()[-500:]}")
    rows = (out / "runs.csv").read_text().strip().splitlines()[1:]
    return {"workers": workers, "runs": len(rows), "wall_s": wall, "runs_per_minute": 60.0 * len(rows) / wall}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--step", type=float, default=1e-3)
    today = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / f"sweep_throughput-{today}.json"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="fascdf_sweep_bench_") as folder:
        work = Path(folder)
        subprocess.run([sys.executable, "-m", "fascdf", "build", "--no-c", "--out", str(work / "fmus")],
                       check=True, capture_output=True)
        rows = [measure(w, args.runs, args.step, work / "fmus", work) for w in (1, 2)]
    document = {"scenario": "paper_sim_d2", "stop_time": 30.0, "step": args.step, "cpu_count": os.cpu_count(),
                "load_average": os.getloadavg(), "rows": rows,
                "speedup_2_over_1": rows[1]["runs_per_minute"] / rows[0]["runs_per_minute"]}
    atomic_write(Path(args.out), json.dumps(document, indent=2) + "\n")
    print("| workers | runs | wall [s] | runs per minute |\n|---|---|---|---|")
    for row in rows:
        print(f"| {row['workers']} | {row['runs']} | {row['wall_s']:.1f} | {row['runs_per_minute']:.1f} |")
    print(f"speed-up with 2 workers: {document['speedup_2_over_1']:.2f}x "
          f"(load average {document['load_average'][0]:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
