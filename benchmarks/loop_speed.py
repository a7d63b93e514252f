"""Speed of the master's compiled inner loop, and real time at the paper's rate (issue 14).

    python benchmarks/loop_speed.py [--repeats N] [--stop-time T] [--out FILE.json]
                                    [--profile-stop-time T] [--realtime-stop-time T] [--skip ROW]

Rows (the paper system, 30 s simulated by default; each run in a fresh interpreter):

  python_fmus_python_loop    paper_sim_d2 (pythonfmu blocks), the Python loop: the BASELINE
  python_fmus_native_loop    paper_sim_d2, the compiled loop
  compiled_python_loop       paper_sim_d2_c (compiled blocks), the Python loop
  compiled_native_loop       paper_sim_d2_c, the compiled loop (what `fascdf run` takes)
  compiled_*_1e-3            the same at a 1e-3 s communication step

Each row runs `run_system` as `fascdf run` does (assemble the scenario, choose the loop,
run); the time is run_system's own wall time (instantiation, initialisation, stepping,
recording every step, freeing), the CPU time of the same call beside it. The table gives
medians over the repeats, the ratio to the baseline's median from the same invocation, and
the real-time factor (simulated / wall). Rows take turns (round robin), so a busy spell of
the shared machine is spread over all of them; the load average is kept with every run.

--profile-stop-time: runs of the compiled system (and of the pythonfmu one) in the compiled
loop with its profile hook on (fascdf.sim.native_loop.PROFILE; time stamp counter around
every FMI call; the pass with the smallest step total of 3), plus a one-step run for the
fixed cost: where the time of a step goes.

--realtime-stop-time: `fascdf run paper_sim_d2_c --realtime 1` at 1e-4 s through the CLI
(metrics.json and its console summary line), with `uptime` before and after.

The FMUs (pythonfmu and compiled) are built into a temporary folder with `fascdf build
--out`; the repository's fmus/ is never read or written. Results:
benchmarks/results/loop_speed-<UTC date>.json (written atomically).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fascdf.files import atomic_write  # noqa: E402 (after the sys.path entry)

#: a dated file per run, so the docs can cite a run that a rerun does not overwrite
DEFAULT_OUT = ROOT / "benchmarks" / "results" / f"loop_speed-{time.strftime('%Y-%m-%d', time.gmtime())}.json"
MARKER = "LOOP_SPEED_RESULT "
CHILD_TIMEOUT = 3600.0

#: key -> (label, scenario, communication step, loop)
ROWS: dict[str, tuple[str, str, float, str]] = {
    "python_fmus_python_loop": ("pythonfmu blocks, Python loop (baseline)", "paper_sim_d2", 1e-4, "python"),
    "python_fmus_native_loop": ("pythonfmu blocks, compiled loop", "paper_sim_d2", 1e-4, "native"),
    "compiled_python_loop": ("compiled blocks, Python loop", "paper_sim_d2_c", 1e-4, "python"),
    "compiled_native_loop": ("compiled blocks, compiled loop", "paper_sim_d2_c", 1e-4, "native"),
    "compiled_python_loop_1e-3": ("compiled blocks, Python loop, 1e-3 s", "paper_sim_d2_c", 1e-3, "python"),
    "compiled_native_loop_1e-3": ("compiled blocks, compiled loop, 1e-3 s", "paper_sim_d2_c", 1e-3, "native"),
}
BASELINE = "python_fmus_python_loop"
#: the issue's targets: (row, measure, limit, "<=" or ">=")
TARGETS = [("compiled_native_loop", "ratio_to_baseline", 0.2, "<="),
           ("compiled_native_loop", "real_time_factor", 15.0, ">="),
           ("compiled_native_loop_1e-3", "real_time_factor", 100.0, ">=")]
REALTIME_TARGET = 0.99
PROFILE_PASSES = 3


# -- shared -----------------------------------------------------------------------------------------------
def load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def assemble_row(fmu_dir: Path, scenario: str, stop_time: float, step: float) -> Any:
    """The repository's scenario with every component's FMU taken from fmu_dir."""
    from fascdf.sim.scenario import load_scenario
    from fascdf.sim.system import assemble

    loaded = load_scenario(ROOT / "scenarios" / f"{scenario}.toml")
    swaps = {name: (fmu_dir / component.fmu.name).resolve() for name, component in loaded.components.items()}
    return assemble(loaded, {}, stop_time, step, swaps=swaps)


def swap_options(fmu_dir: Path, scenario: str) -> list[str]:
    """`fascdf run` options that take every component's FMU from fmu_dir."""
    from fascdf.sim.scenario import load_scenario

    loaded = load_scenario(ROOT / "scenarios" / f"{scenario}.toml")
    return [f"--swap={name}={(fmu_dir / c.fmu.name).resolve()}" for name, c in loaded.components.items()]


# -- children ---------------------------------------------------------------------------------------------
def child_row(key: str, fmu_dir: Path, stop_time: float) -> dict[str, Any]:
    from fascdf.sim.master import choose_loop, run_system
    from fascdf.sim.results import compute_indexes

    _, scenario, step, loop = ROWS[key]
    before = load()
    system = assemble_row(fmu_dir, scenario, stop_time, step)
    chosen, note = choose_loop(system, loop)
    cpu = time.process_time()
    result = run_system(system, loop=chosen)
    cpu = time.process_time() - cpu
    return {"wall_s": result.wall_time, "cpu_s": cpu, "steps": result.steps_done, "loop": result.loop,
            "loop_note": note, "completed": result.completed, "error": result.error,
            "indexes": compute_indexes(system, result), "load_before": before, "load_after": load()}


def child_profile(fmu_dir: Path, stop_time: float) -> dict[str, Any]:
    from fascdf.sim import native_loop
    from fascdf.sim.master import run_system

    out: dict[str, Any] = {"load_before": load()}
    for key in ("compiled_native_loop", "python_fmus_native_loop"):
        _, scenario, step, _ = ROWS[key]
        one_step = run_system(assemble_row(fmu_dir, scenario, step, step), loop="native")
        plain = run_system(assemble_row(fmu_dir, scenario, stop_time, step), loop="native")
        profiles = []
        for _ in range(PROFILE_PASSES):  # the quietest pass: preemption only ever adds time
            native_loop.PROFILE = {}
            profiled = run_system(assemble_row(fmu_dir, scenario, stop_time, step), loop="native")
            profiles.append((dict(native_loop.PROFILE), profiled.wall_time))
        native_loop.PROFILE = None
        profile, profiled_wall = min(profiles, key=lambda p: p[0]["step_ns"])
        out[key] = {"stop_time_s": stop_time, "steps": plain.steps_done, "setup_s": one_step.wall_time,
                    "wall_s": plain.wall_time, "wall_us_per_step": plain.wall_time / plain.steps_done * 1e6,
                    "stepping_us_per_step": (plain.wall_time - one_step.wall_time) / plain.steps_done * 1e6,
                    "profiled_wall_s": profiled_wall, "profile_passes": PROFILE_PASSES,
                    "profile_step_ns_all_passes": [p[0]["step_ns"] for p in profiles], "profile": profile}
    out["load_after"] = load()
    return out


def child_realtime(fmu_dir: Path, stop_time: float, work: Path) -> dict[str, Any]:
    import contextlib
    import io

    from fascdf.cli import main

    console = io.StringIO()
    uptime_before = subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()
    with contextlib.redirect_stdout(console):
        code = main(["run", str(ROOT / "scenarios" / "paper_sim_d2_c.toml"), *swap_options(fmu_dir, "paper_sim_d2_c"),
                     "--realtime", "1", "--stop-time", str(stop_time), "--step", "1e-4", "--no-figures",
                     "--out", str(work / "realtime")])
    uptime_after = subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()
    run = json.loads((work / "realtime" / "metrics.json").read_text())["run"]
    summary = [line for line in console.getvalue().splitlines() if line.startswith("real time x")]
    return {"exit_code": code, "uptime_before": uptime_before, "uptime_after": uptime_after,
            "console_summary": summary[0] if summary else None, "loop": run["loop"],
            "wall_time_s": run["wall_time_s"], "realtime": run["realtime"], "completed": run["completed"]}


def child_main(args: argparse.Namespace) -> int:
    fmu_dir = Path(args.fmu_dir)
    if args.child == "profile":
        result = child_profile(fmu_dir, args.stop_time)
    elif args.child == "realtime":
        with tempfile.TemporaryDirectory(prefix="loop_speed_rt_") as work:
            result = child_realtime(fmu_dir, args.stop_time, Path(work))
    else:
        result = child_row(args.child, fmu_dir, args.stop_time)
    print(MARKER + json.dumps(result), flush=True)
    return 0


def run_child(kind: str, fmu_dir: Path, stop_time: float) -> dict[str, Any]:
    command = [sys.executable, str(Path(__file__).resolve()), "--child", kind, "--fmu-dir", str(fmu_dir),
               "--stop-time", repr(stop_time)]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=CHILD_TIMEOUT, cwd=str(ROOT),
                              check=False)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {CHILD_TIMEOUT:.0f} s"}
    for line in done.stdout.splitlines():
        if line.startswith(MARKER):
            return json.loads(line[len(MARKER):])
    return {"error": f"exit {done.returncode}: " + " ".join((done.stderr or done.stdout).split())[-600:]}


# -- parent -----------------------------------------------------------------------------------------------
def versions() -> dict[str, Any]:
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, Any] = {"python": platform.python_version()}
    for package in ("numpy", "scipy", "fmpy", "pythonfmu", "pythonfmu3"):
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = None
    cc = subprocess.run([os.environ.get("CC", "cc"), "--version"], capture_output=True, text=True, check=False)
    out["cc"] = cc.stdout.splitlines()[0] if cc.returncode == 0 and cc.stdout else None
    git = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT, check=False)
    dirty = subprocess.run(["git", "status", "--porcelain"], capture_output=True, text=True, cwd=ROOT, check=False)
    out["git_commit"] = git.stdout.strip() or None
    out["git_dirty"] = bool(dirty.stdout.strip())
    return out


def machine() -> dict[str, Any]:
    model = None
    try:
        model = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                      if line.startswith("model name")), None)
    except OSError:
        pass
    return {"platform": platform.platform(), "cpu": model, "cpus": os.cpu_count()}


def build_fmus(folder: Path) -> list[str]:
    """The pythonfmu and the compiled blocks (`fascdf build --out`)."""
    done = subprocess.run([sys.executable, "-m", "fascdf", "build", "--out", str(folder)], capture_output=True,
                          text=True, cwd=str(ROOT), check=False)
    if done.returncode != 0:
        raise SystemExit(f"fascdf build failed: {done.stderr.strip()}")
    return sorted(p.name for p in folder.glob("*.fmu"))


def summarise(key: str, runs: list[dict[str, Any]], stop_time: float) -> dict[str, Any]:
    label, scenario, step, loop = ROWS[key]
    good = [r for r in runs if "wall_s" in r and r.get("completed")]
    errors = [r.get("error") for r in runs if r not in good]
    row: dict[str, Any] = {"label": label, "scenario": scenario, "step": step, "loop_requested": loop,
                           "simulated_s": stop_time, "runs": runs, "error": errors[0] if errors else None}
    if good:
        wall = statistics.median(r["wall_s"] for r in good)
        row.update(median_wall_s=wall, median_cpu_s=statistics.median(r["cpu_s"] for r in good),
                   us_per_step=wall / good[0]["steps"] * 1e6, real_time_factor=stop_time / wall,
                   steps=good[0]["steps"], loop=good[0]["loop"], indexes=good[0]["indexes"])
    return row


def markdown(document: dict[str, Any]) -> str:
    lines = [("| row | step [s] | loop | median wall [s] | us / step | ratio to baseline | real-time factor "
              "| median CPU [s] | CPU ratio |"), "|---|---|---|---|---|---|---|---|---|"]
    for row in document["rows"].values():
        if row.get("median_wall_s") is None:
            lines.append(f"| {row['label']} | {row['step']:g} | - | failed: {row['error']} | | | | | |")
            continue
        lines.append(f"| {row['label']} | {row['step']:g} | {row['loop']} | {row['median_wall_s']:.3f} | "
                     f"{row['us_per_step']:.2f} | {row.get('ratio_to_baseline', float('nan')):.4f} | "
                     f"{row['real_time_factor']:.2f} | {row['median_cpu_s']:.3f} | "
                     f"{row.get('cpu_ratio_to_baseline', float('nan')):.4f} |")
    lines += ["", "| target | value | limit | result |", "|---|---|---|---|"]
    for target in document["targets"]:
        value = "n/a" if target["value"] is None else f"{target['value']:.4g}"
        lines.append(f"| {target['row']} {target['measure']} | {value} | {target['op']} {target['limit']:g} | "
                     f"{target['result']} |")
    profile = document.get("profile") or {}
    for key in ("compiled_native_loop", "python_fmus_native_loop"):
        part = profile.get(key)
        if not part or not part.get("profile"):
            continue
        heading = (f"Profile of {key} ({part['steps']} steps, ns per step; profiled step total "
                   f"{part['profile']['step_ns']:.1f} ns; unprofiled run {part['wall_us_per_step']:.3f} us/step, "
                   f"setup {part['setup_s'] * 1e3:.1f} ms):")
        lines += ["", heading, "", "| part | ns / step |", "|---|---|"]
        lines += [f"| {name} | {value:.1f} |" for name, value in part["profile"]["per_step_ns"].items()]
    realtime = document.get("realtime")
    if realtime and realtime.get("realtime"):
        lines += ["", f"Real time: {realtime['console_summary']}", f"uptime before: {realtime['uptime_before']}",
                  f"uptime after: {realtime['uptime_after']}"]
    return "\n".join(lines)


def parent_main(args: argparse.Namespace) -> int:
    rows = [key for key in ROWS if key not in (args.skip or [])]
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    document: dict[str, Any] = {"benchmark": "loop_speed", "date": started, "machine": machine(),
                                "versions": versions(), "load_at_start": load(), "stop_time_s": args.stop_time,
                                "repeats": args.repeats, "note": "shared 2-core machine; see load averages"}
    with tempfile.TemporaryDirectory(prefix="loop_speed_") as work:
        fmu_dir = Path(work) / "fmus"
        document["fmus"] = build_fmus(fmu_dir)
        runs: dict[str, list[dict[str, Any]]] = {key: [] for key in rows}
        for repeat in range(args.repeats):
            for key in rows:
                print(f"[{repeat + 1}/{args.repeats}] {key} ...", flush=True)
                runs[key].append(run_child(key, fmu_dir, args.stop_time))
        document["rows"] = {key: summarise(key, runs[key], args.stop_time) for key in rows}
        base = document["rows"].get(BASELINE, {})
        for row in document["rows"].values():
            if row.get("median_wall_s") and base.get("median_wall_s"):
                row["ratio_to_baseline"] = row["median_wall_s"] / base["median_wall_s"]
                row["cpu_ratio_to_baseline"] = row["median_cpu_s"] / base["median_cpu_s"]
        if args.profile_stop_time > 0:
            print("profile ...", flush=True)
            document["profile"] = run_child("profile", fmu_dir, args.profile_stop_time)
        if args.realtime_stop_time > 0:
            print("realtime ...", flush=True)
            document["realtime"] = run_child("realtime", fmu_dir, args.realtime_stop_time)
    targets = []
    for key, measure, limit, op in TARGETS:
        value = document["rows"].get(key, {}).get(measure)
        passed = None if value is None else (value <= limit if op == "<=" else value >= limit)
        targets.append({"row": key, "measure": measure, "limit": limit, "op": op, "value": value,
                        "result": "n/a" if passed is None else ("PASS" if passed else "FAIL")})
    realtime = (document.get("realtime") or {}).get("realtime")
    if realtime:
        fraction = realtime["on_time_fraction"]
        targets.append({"row": "realtime paper_sim_d2_c 1e-4 s", "measure": "on_time_fraction",
                        "limit": REALTIME_TARGET, "op": ">=", "value": fraction,
                        "result": "PASS" if fraction >= REALTIME_TARGET else "FAIL"})
    document["targets"] = targets
    document["load_at_end"] = load()
    document["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    out = Path(args.out)
    document["table_markdown"] = markdown(document)
    atomic_write(out, json.dumps(document, indent=2) + "\n")
    print(document["table_markdown"])
    print(f"\nwrote {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--stop-time", type=float, default=30.0)
    parser.add_argument("--out", default=str(DEFAULT_OUT))
    parser.add_argument("--profile-stop-time", type=float, default=3.0, help="0: no profile")
    parser.add_argument("--realtime-stop-time", type=float, default=0.0,
                        help="seconds of `fascdf run paper_sim_d2_c --realtime 1` (0: none; the issue asks 30)")
    parser.add_argument("--skip", action="append", choices=list(ROWS), help="leave a row out (repeatable)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--fmu-dir", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return child_main(args)
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    return parent_main(args)


if __name__ == "__main__":
    sys.exit(main())
