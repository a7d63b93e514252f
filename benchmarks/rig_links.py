"""Rig links compared: the UDP datagram link and the OPC UA link (issue 13), same machine, same run.

For each link, against its emulator (`fascdf rig-emulator`, a separate process, loopback):
- lockstep: the round trip of every step (request sent to state received, less the rig's
  dwell: what the link reports as round_trip_time) and the wall time of the step call, over
  --steps steps at h = --lockstep-step (one RK4 tick per step, so the plant costs little);
- free-running: steps paced as `fascdf run --realtime 1` paces them (fascdf.sim.master.Pacer:
  sleep, then spin the last millisecond), at each rate of --rates for --seconds each. A step
  is on time when it ends before the next one is due; the highest rate with at least 99 % of
  its steps on time (and no failure) is the rate the link keeps.
The links are driven directly (rig_fmu.link.RigLink, rig_fmu.opcua_link.OpcUaLink: what the
FMU calls in fmi2DoStep, without FMI). The links take turns, --repeats times, so that a busy
spell of the shared machine falls on both; the load average and a scheduling-noise probe
(gaps > 1 ms seen by a spinning loop) are recorded before and after.

    python benchmarks/rig_links.py [--repeats 5] [--steps 3000] [--seconds 2] [--out FILE]
    python docs/generate.py    # then: the tables of docs/rig.md and rig_fmu/README.md from the new file
                                # (point RIG_LINKS in docs/generate.py at it)
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from fascdf.files import atomic_write
from fascdf.sim.master import Pacer
from fascdf.tools.rig_emulator.options import DEFAULT_CONFIG
from rig_fmu.link import RigError, RigLink
from rig_fmu.opcua_link import OpcUaLink
from rig_fmu.opcua_nodes import load_node_map

ROOT = Path(__file__).resolve().parent.parent
LINKS = ("udp", "opcua")
DEFAULT_RATES = (100, 250, 500, 1000, 2000, 5000)
ON_TIME_TARGET = 0.99
#: a dated file per run, so the docs can cite a run that a rerun does not overwrite (docs/generate.py)
DEFAULT_OUT = ROOT / "benchmarks" / "results" / f"rig_links-{datetime.datetime.now(datetime.UTC):%Y-%m-%d}.json"


class EmulatorProcess:
    """`python -m fascdf.tools.rig_emulator --transport T --mode M --port 0`, for the whole benchmark."""

    def __init__(self, transport: str, mode: str) -> None:
        self.transport, self.mode = transport, mode
        self.process = subprocess.Popen(
            [sys.executable, "-m", "fascdf.tools.rig_emulator", "--transport", transport, "--mode", mode,
             "--port", "0", "--watchdog", "2"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + 60
        for line in self.process.stdout:
            found = re.search(r"listening on 127\.0\.0\.1:(\d+)", line)
            if found:
                self.port = int(found.group(1))
                break
            if time.monotonic() > deadline:
                break
        else:
            raise SystemExit(f"the {transport} {mode} emulator did not start")

    def link(self, reply_timeout: float = 0.02, dead_timeout: float = 2.0) -> Any:
        if self.transport == "udp":
            return RigLink("127.0.0.1", self.port, self.mode, reply_timeout, dead_timeout)
        return OpcUaLink(f"opc.tcp://127.0.0.1:{self.port}/fascdf/rig", self.mode, reply_timeout, dead_timeout,
                         load_node_map(None))

    def close(self) -> None:
        self.process.kill()
        self.process.wait(timeout=10)


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def summary_ms(values: list[float]) -> dict[str, float]:
    return {"median_ms": statistics.median(values) * 1e3, "p99_ms": percentile(values, 0.99) * 1e3,
            "max_ms": max(values) * 1e3, "count": len(values)}


def lockstep(emulator: EmulatorProcess, steps: int, h: float) -> dict[str, Any]:
    link = emulator.link()
    round_trips, walls = [], []
    try:
        link.configure(dict(DEFAULT_CONFIG), 0.0)
        for k in range(steps):
            start = time.perf_counter()
            state = link.step_lockstep(k * h, h, 0.0)
            walls.append(time.perf_counter() - start)
            round_trips.append(state.round_trip)
    finally:
        link.stop(wait=0.5)
        link.close()
    return {"round_trip": summary_ms(round_trips), "step_call": summary_ms(walls),
            "unpaced_steps_per_s": len(walls) / sum(walls), "late": link.counters.late,
            "retransmissions": link.counters.retransmissions}


def free_running(emulator: EmulatorProcess, rate: float, seconds: float) -> dict[str, Any]:
    h = 1.0 / rate
    steps = int(round(seconds * rate))
    link = emulator.link()
    on_time = 0
    round_trips: list[float] = []
    calls: list[float] = []
    error = None
    done = 0
    pacer = Pacer(h, steps)
    try:
        link.configure(dict(DEFAULT_CONFIG), 0.0)
        link.step_free(0.0, h, 0.0)     # untimed: the first command starts the rig; this step waits for it
        pacer = Pacer(h, steps)
        for k in range(steps):
            pacer.wait_for(k)
            start = time.perf_counter()
            state = link.step_free((k + 1) * h, h, 0.0)
            end = time.perf_counter()
            calls.append(end - start)
            if end <= pacer.origin + (k + 1) * h:
                on_time += 1
            round_trips.append(state.round_trip)
            done += 1
    except RigError as failure:
        error = str(failure)[:300]
    finally:
        link.stop(wait=0.5)
        link.close()
    c = link.counters
    return {"rate_hz": rate, "steps": steps, "steps_done": done, "on_time_fraction": on_time / steps,
            "late_starts": pacer.late_steps, "overruns": pacer.overruns, "max_lateness_ms": pacer.max_lateness * 1e3,
            "held_fraction": c.held_steps / max(1, c.steps), "degraded_fraction": link.degraded_fraction,
            "states_lost": link.lost, "states_late": c.late, "round_trip": summary_ms(round_trips[1:] or [0.0]),
            "step_call": summary_ms(calls or [0.0]),
            "error": error}


def scheduling_noise(seconds: float = 1.0) -> dict[str, float]:
    """A spinning loop's view of the machine: gaps longer than 1 ms per second, and the longest."""
    gaps, longest = 0, 0.0
    end = time.perf_counter() + seconds
    last = time.perf_counter()
    while last < end:
        now = time.perf_counter()
        if now - last > 1e-3:
            gaps += 1
            longest = max(longest, now - last)
        last = now
    return {"gaps_over_1ms_per_s": gaps / seconds, "longest_gap_ms": longest * 1e3}


def versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in ("asyncua", "cryptography", "fmpy", "pythonfmu"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    try:
        out["fascdf_commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        out["fascdf_commit"] = "unknown"
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--steps", type=int, default=3000, help="lockstep steps per link and repeat")
    parser.add_argument("--lockstep-step", type=float, default=1e-4)
    parser.add_argument("--seconds", type=float, default=2.0, help="free-running seconds per rate, link and repeat")
    parser.add_argument("--rates", default=",".join(str(r) for r in DEFAULT_RATES))
    parser.add_argument("--out", default=str(DEFAULT_OUT))
    args = parser.parse_args()
    rates = [float(r) for r in args.rates.split(",")]
    before = {"load_average": os.getloadavg(), **scheduling_noise()}
    emulators = {(link, mode): EmulatorProcess(link, mode) for link in LINKS for mode in ("lockstep", "free")}
    started = time.perf_counter()
    runs: dict[str, dict[str, list]] = {link: {"lockstep": [], "free": []} for link in LINKS}
    try:
        for repeat in range(args.repeats):
            order = LINKS if repeat % 2 == 0 else LINKS[::-1]
            for link in order:
                runs[link]["lockstep"].append(lockstep(emulators[(link, "lockstep")], args.steps, args.lockstep_step))
            for rate in rates:
                for link in order:
                    runs[link]["free"].append(free_running(emulators[(link, "free")], rate, args.seconds))
            print(f"repeat {repeat + 1} of {args.repeats} done ({time.perf_counter() - started:.0f} s)", flush=True)
    finally:
        for emulator in emulators.values():
            emulator.close()
    after = {"load_average": os.getloadavg(), **scheduling_noise()}
    results: dict[str, Any] = {}
    for link in LINKS:
        lock = runs[link]["lockstep"]
        by_rate = {}
        for rate in rates:
            rows = [r for r in runs[link]["free"] if r["rate_hz"] == rate]
            by_rate[f"{rate:g}"] = {
                "on_time_fraction_median": statistics.median(r["on_time_fraction"] for r in rows),
                "on_time_fraction_min": min(r["on_time_fraction"] for r in rows),
                "held_fraction_median": statistics.median(r["held_fraction"] for r in rows),
                "failures": sum(r["error"] is not None for r in rows), "runs": rows}
        kept = [rate for rate in rates if by_rate[f"{rate:g}"]["on_time_fraction_median"] >= ON_TIME_TARGET
                and by_rate[f"{rate:g}"]["failures"] == 0]
        results[link] = {
            "lockstep": {"round_trip_median_ms": statistics.median(r["round_trip"]["median_ms"] for r in lock),
                         "round_trip_p99_ms": statistics.median(r["round_trip"]["p99_ms"] for r in lock),
                         "step_call_median_ms": statistics.median(r["step_call"]["median_ms"] for r in lock),
                         "unpaced_steps_per_s": statistics.median(r["unpaced_steps_per_s"] for r in lock),
                         "runs": lock},
            "free": by_rate,
            "highest_rate_99pct_on_time_hz": max(kept) if kept else None,
        }
    document = {"benchmark": "rig_links", "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                "cpu_count": os.cpu_count(), "load_before": before, "load_after": after, "versions": versions(),
                "settings": {"repeats": args.repeats, "lockstep_steps": args.steps,
                             "lockstep_step_s": args.lockstep_step, "free_seconds": args.seconds, "rates_hz": rates,
                             "on_time_target": ON_TIME_TARGET,
                             "emulators": "fascdf rig-emulator --watchdog 2, default tick 1e-4 s; free-running "
                                          "publish period: udp 2e-4 s, opcua 1e-3 s (asyncio timer resolution)"},
                "results": results}
    atomic_write(Path(args.out), json.dumps(document, indent=2) + "\n")
    print(f"load average {before['load_average'][0]:.1f} before, {after['load_average'][0]:.1f} after")
    for link in LINKS:
        r = results[link]
        on_time = ", ".join(f"{rate:g} Hz {100 * r['free'][f'{rate:g}']['on_time_fraction_median']:.1f} %"
                            for rate in rates)
        print(f"{link}: lockstep round trip median {r['lockstep']['round_trip_median_ms']:.3g} ms, p99 "
              f"{r['lockstep']['round_trip_p99_ms']:.3g} ms; free-running on time {on_time}; highest rate with "
              f"99 % on time: {r['highest_rate_99pct_on_time_hz']}")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
