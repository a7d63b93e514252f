"""The explorer's change-to-plot time and what the live view costs a paced run (issue 24).

1. change-to-plot: `fascdf explore SCENARIO` (a child process) in headless Chromium; a new
   value of observer.alpha is typed --changes times (values taking turns, so each change is
   a run) and the page's own clock measures each change to its run's plots drawn (its
   debounce included: document.body.dataset.changeToPlotMs); the server's run times are
   kept beside them.
2. on-time fraction of `fascdf run SCENARIO --realtime 1 --stop-time S` (the pacing summary
   of metrics.json) in three ways, taking turns --repeats times so a busy spell of the shared
   machine falls on all: no --monitor; --monitor and no page; --monitor with the page open in
   headless Chromium (asking about 20 times a second; the updates it drew, its mean api/live
   reply and draw times are kept).
3. the monitor's own Python time per api/live reply, in the benchmark's process on a
   synthetic 10 kHz record: the whole window against the rows since the last reply.

    fascdf build                                      # the compiled blocks: fmus/*C.fmu
    python benchmarks/explore_speed.py [--changes 8] [--repeats 3] [--stop-time 5] [--out FILE]
    python docs/generate.py                           # docs/explore.md's table from the new file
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
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fascdf.explore.browser import start_browser  # noqa: E402
from fascdf.files import atomic_write  # noqa: E402

DEFAULT_OUT = ROOT / "benchmarks" / "results" / f"explore_speed-{datetime.datetime.now(datetime.UTC):%Y-%m-%d}.json"
WAYS = ("no_monitor", "monitor_no_page", "monitor_page")
ALPHAS = ("3", "2.5", "4", "2")
URL = re.compile(r"(http://127\.0\.0\.1:\d+/\S*)")


def child(arguments: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fascdf", *arguments], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def read_url(stream: Any, timeout: float = 120.0) -> str:
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        line = stream.readline()
        if not line:
            break
        seen.append(line)
        if match := URL.search(line):
            return match.group(1)
    raise RuntimeError("no URL printed: " + "".join(seen))


def wait(driver: Any, script: str, timeout: float = 120.0) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = driver.execute_script(script)
        if value:
            return value
        time.sleep(0.01)
    raise RuntimeError(f"timed out: {script}")


def change_to_plot(driver: Any, scenario: str, changes: int) -> dict[str, Any]:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    process = child(["explore", scenario, "--port", "0", "--out", tempfile.mkdtemp(prefix="explore_bench_")])
    try:
        driver.get(read_url(process.stdout))
        wait(driver, "return document.body.dataset.state === 'idle' && document.body.dataset.run")
        samples, runs, replies, draws = [], [], [], []
        for k in range(changes):
            before = driver.execute_script("return document.body.dataset.run")
            field = driver.find_element(By.NAME, "observer.alpha")
            field.send_keys(Keys.CONTROL, "a")
            field.send_keys(ALPHAS[k % len(ALPHAS)])
            wait(driver, f"return document.body.dataset.state === 'idle' && document.body.dataset.run !== '{before}'")
            timing = driver.execute_script("const d = document.body.dataset; "
                                           "return [d.changeToPlotMs, d.replyMs, d.drawMs]")
            samples.append(float(timing[0]))
            replies.append(float(timing[1]))
            draws.append(float(timing[2]))
            runs.append(float(driver.find_element(By.ID, "status").text.split(" in ")[1].split(" s")[0]))
    finally:
        process.terminate()
        process.wait(timeout=30)
    return {"scenario": scenario, "samples_ms": samples, "median_ms": statistics.median(samples),
            "max_ms": max(samples), "server_run_s": runs, "reply_ms": replies, "draw_ms": draws,
            "median_reply_ms": statistics.median(replies), "median_draw_ms": statistics.median(draws),
            "debounce_ms": 150}


def paced_run(driver: Any | None, scenario: str, stop_time: float, monitor: bool) -> dict[str, Any]:
    out = Path(tempfile.mkdtemp(prefix="explore_bench_run_")) / "run"
    arguments = ["run", scenario, "--realtime", "1", "--stop-time", str(stop_time), "--quiet", "--no-figures",
                 "--out", str(out)]
    process = child(arguments + (["--monitor", "--monitor-port", "0"] if monitor else []))
    updates = draw = reply_total = draw_total = replies = None
    try:
        if driver is not None:
            driver.get(read_url(process.stderr))
        process.wait(timeout=stop_time * 10 + 120)
        if driver is not None:
            updates, draw, reply_total, draw_total, replies = driver.execute_script(
                "const d = document.body.dataset; return [Number(d.updates || 0), Number(d.drawMs || 0), "
                "Number(d.replyMsTotal || 0), Number(d.drawMsTotal || 0), Number(d.replies || d.updates || 0)]")
            driver.get("about:blank")
    finally:
        if process.poll() is None:
            process.kill()
    if process.returncode != 0:
        raise RuntimeError(f"fascdf {' '.join(arguments)} exited {process.returncode}: {process.stderr.read()}")
    pacing = json.loads((out / "metrics.json").read_text())["run"]["realtime"]
    return {"on_time_fraction": pacing["on_time_fraction"], "late_steps": pacing["late_steps"],
            "overruns": pacing["overruns"], "p99_lateness_s": pacing["p99_lateness_s"],
            "max_lateness_s": pacing["max_lateness_s"], "page_updates": updates, "page_last_draw_ms": draw,
            "page_updates_per_s": updates / stop_time if updates is not None else None,
            "page_replies": replies, "page_mean_reply_ms": reply_total / replies if replies else None,
            "page_mean_draw_ms": draw_total / updates if updates else None}


def server_reply(scenario: str, replies: int = 200) -> dict[str, Any]:
    """The monitor's Python time per api/live reply (it competes with the loop for the GIL) and
    the reply's size, for a 10 kHz run 10 s in, asked 20 times a second: the whole window
    (what every reply computed before the page kept the window itself; now only a page's
    first) against the rows since the page's last reply (now every other one)."""
    import types

    import numpy as np

    from fascdf.explore.monitor import Monitor
    from fascdf.sim.scenario import load_scenario

    loaded = load_scenario(ROOT / "scenarios" / f"{scenario}.toml")
    names = sorted({name for spec in loaded.figure_specs for curve in spec["curves"]
                    for name in re.findall(r"[A-Za-z_]\w*\.[A-Za-z_]\w*", curve["expression"])})
    steps, rows_per_reply = 300000, 500
    system = types.SimpleNamespace(scenario=loaded, recorded=names, start_time=0.0, stop_time=30.0, steps=steps)
    result: dict[str, Any] = {"rows_per_reply": rows_per_reply, "replies": replies}
    for way in ("whole_window", "rows_since"):
        times = np.full(steps + 1, np.nan)
        monitor = Monitor(system)  # type: ignore[arg-type]
        monitor.attach(times, np.random.default_rng(0).standard_normal((steps + 1, len(names))))
        since, costs, size = 0, [], 0
        for k in range(replies):
            times[:100000 + rows_per_reply * k] = np.arange(100000 + rows_per_reply * k) * 1e-4
            started = time.perf_counter()
            document = monitor.live(since if way == "rows_since" else 0)
            costs.append(time.perf_counter() - started)
            since, size = document["next"], len(json.dumps(document))
        result[way] = {"median_ms": 1e3 * statistics.median(costs), "reply_bytes": size}
    result["ratio"] = result["whole_window"]["median_ms"] / result["rows_since"]["median_ms"]
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="paper_sim_d2_c")
    parser.add_argument("--changes", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--stop-time", type=float, default=5.0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    reply = server_reply(args.scenario)
    print(f"api/live in the run's process: whole window {reply['whole_window']['median_ms']:.2f} ms, "
          f"{reply['whole_window']['reply_bytes']} bytes; rows since the last reply "
          f"{reply['rows_since']['median_ms']:.2f} ms, {reply['rows_since']['reply_bytes']} bytes", flush=True)
    driver = start_browser()
    try:
        explore = change_to_plot(driver, args.scenario, args.changes)
        print(f"change to plot: median {explore['median_ms']:.0f} ms, max {explore['max_ms']:.0f} ms", flush=True)
        runs: dict[str, list[dict[str, Any]]] = {way: [] for way in WAYS}
        for _ in range(args.repeats):
            for way in WAYS:
                runs[way].append(paced_run(driver if way == "monitor_page" else None, args.scenario, args.stop_time,
                                           way != "no_monitor"))
                run = runs[way][-1]
                page = (f", page {run['page_updates_per_s']:.1f} updates/s, api/live reply "
                        f"{run['page_mean_reply_ms']:.1f} ms, draw {run['page_mean_draw_ms']:.1f} ms"
                        if run["page_updates"] else "")
                print(f"{way}: {run['on_time_fraction']:.4%} on time{page}", flush=True)
    finally:
        driver.quit()
    on_time = {way: {"runs": runs[way], "median_on_time_fraction":
                     statistics.median(r["on_time_fraction"] for r in runs[way])} for way in WAYS}
    watched = runs["monitor_page"]
    page = {"median_updates_per_s": statistics.median(r["page_updates_per_s"] for r in watched),
            "median_reply_ms": statistics.median(r["page_mean_reply_ms"] or 0.0 for r in watched),
            "median_draw_ms": statistics.median(r["page_mean_draw_ms"] or 0.0 for r in watched)}
    baseline = on_time["no_monitor"]["median_on_time_fraction"]
    document = {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_before": load_before,
                    "load_after": os.getloadavg(), "python": platform.python_version()},
        "settings": {"scenario": args.scenario, "changes": args.changes, "repeats": args.repeats,
                     "stop_time_s": args.stop_time, "realtime": 1.0},
        "change_to_plot": explore,
        "on_time": on_time,
        "monitor_page": page,
        "server_reply": reply,
        "on_time_ratio_to_no_monitor": {way: on_time[way]["median_on_time_fraction"] / baseline if baseline else None
                                        for way in WAYS},
    }
    atomic_write(args.out, json.dumps(document, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
