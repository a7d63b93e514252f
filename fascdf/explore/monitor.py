"""`fascdf run ... --monitor`: a live view of the recorded signals (a rolling window of the
scenario's figures) and of the run's status, served while the run steps.

No cost to the loop's timing when no browser is connected: the loops record into their
preallocated arrays as always (fascdf.sim.master hands them to `attach` once, before the
first step) and nothing is computed until the page asks. The page asks about 20 times a second for
the rows recorded since its last reply (api/live/ROW; the newest row may be half-written by
the loop: it is left out), so a reply computes only the new rows - its Python work competes
with the loop for the GIL. The rows go in fixed bins of `bin_rows` rows aligned on row 0,
each sent as its min and max (fascdf.sim.figures.envelope_index: no peak lost), complete
bins only until the run has ended; the page appends them and keeps the last
`window_points`, which is the rolling window of about MAX_POINTS points per curve.
"""
from __future__ import annotations

import argparse
import math
import sys
import threading
import time as clock
from typing import Any

import numpy as np

from fascdf.errors import UserError
from fascdf.explore.plots import curve_arrays, curve_style, encode, figure_heading
from fascdf.explore.web import App, Reply, serve
from fascdf.sim.figures import envelope_index
from fascdf.sim.system import System

WINDOW = 10.0       # seconds of simulated time in the rolling view
MAX_POINTS = 500    # per curve in the window: the page redraws up to 20 times a second
DEFAULT_PORT = 8766  # fascdf run --monitor-port
LINGER = 10.0       # seconds at most a watched monitor waits for its page to see the run's end (a loaded
                    # machine can hold a page's next request for seconds; it ends as soon as the page has it)
GONE = 5.0          # ... but a page that has asked nothing for this long is taken as closed


def recorded_rows(times: np.ndarray) -> int:
    """How many rows the loop has written: times start as NaN and are filled in order."""
    low, high = 0, len(times)
    while low < high:   # the first NaN, by bisection (times are increasing where written)
        middle = (low + high) // 2
        if math.isnan(times[middle]):
            high = middle
        else:
            low = middle + 1
    return low


class Monitor(App):
    """The status and the recorded signals of one run, for the monitor page."""

    page = "monitor.html"

    def __init__(self, system: System, window: float = WINDOW) -> None:
        self.system, self.window = system, window
        self.status = "initialising"
        self.error: str | None = None
        self.realtime: dict[str, Any] | None = None
        self.times: np.ndarray | None = None
        self.samples: np.ndarray | None = None
        self.started = clock.perf_counter()
        self.stepping_since: float | None = None
        self._lock = threading.Lock()
        self.server: Any = None   # its WebServer (fascdf.explore.cli.start_monitor)
        self.watched = False      # a page has asked at least once
        self.last_asked = 0.0     # perf_counter of the latest request
        self._final_served = threading.Event()
        row_interval = (system.stop_time - system.start_time) / system.steps * system.scenario.record_interval
        window_rows = max(1, math.ceil(window / row_interval - 1e-9))
        #: rows per bin of the rolling window (1: every row is sent as it is)
        self.bin_rows = max(1, math.ceil(window_rows / (MAX_POINTS // 2)))
        bins = math.ceil(window_rows / self.bin_rows)
        #: points per curve the page keeps: the last `bins` bins (plus the rows of the run's end)
        self.window_points = bins * (2 if self.bin_rows > 1 else 1)
        self.window_rows = bins * self.bin_rows

    def attach(self, times: np.ndarray, samples: np.ndarray) -> None:
        """The loop's record (called once, after initialisation, before the first step)."""
        self.times, self.samples = times, samples
        self.stepping_since = clock.perf_counter()
        self.status = "running"

    def finish(self, status: str, error: str | None, realtime: dict[str, Any] | None) -> None:
        self.status, self.error, self.realtime = status, error, realtime

    def api_get(self, route: str) -> Reply:
        """live: the whole window; live/ROW: the bins from ROW on (the `next` of the page's last reply)."""
        name, _, since = route.partition("/")
        if name != "live" or not (since == "" or since.isdigit()):
            return None
        with self._lock:   # one request computes at a time, however many pages are open
            self.watched = True
            self.last_asked = clock.perf_counter()
            document = self.live(int(since or 0))
        if document["status"] not in ("initialising", "running"):
            self._final_served.set()
        return 200, document

    def close(self, linger: float = LINGER) -> None:
        """Stop serving; a page that is watching first gets the run's end (up to `linger` seconds, unless it
        has asked nothing for GONE seconds: closed)."""
        if self.server is None:
            return
        deadline = clock.perf_counter() + linger
        while self.watched and not self._final_served.wait(0.05):
            now = clock.perf_counter()
            if now > deadline or now - self.last_asked > GONE:
                break
        self.server.stop()

    def live(self, since: int = 0) -> dict[str, Any]:
        """The run's status and the window's points from row `since` on (all of the window
        when `since` is older than it: then `reset` is true and the figures come whole)."""
        system = self.system
        document: dict[str, Any] = {
            "scenario": system.scenario.name, "status": self.status, "error": self.error,
            "start_time": system.start_time, "stop_time": system.stop_time, "steps": system.steps,
            "window": self.window, "elapsed_s": clock.perf_counter() - self.started, "realtime": self.realtime,
            "time": system.start_time, "steps_done": 0, "bin_rows": self.bin_rows,
            "window_points": self.window_points,
            "next": since, "reset": False, "figures": []}
        if self.times is None or self.samples is None:
            return document
        running = document["status"] in ("initialising", "running")
        recorded = recorded_rows(self.times)
        if running:   # the newest row may be half-written
            recorded = max(0, recorded - 1)
        if recorded == 0:
            return document
        if document["status"] == "initialising":
            # read before the rows: the loop may have attached and stepped since (a busy machine
            # can hold this thread that long); rows exist only once it runs
            document["status"] = "running"
        stepping = clock.perf_counter() - (self.stepping_since or self.started)
        steps_done = (recorded - 1) * system.scenario.record_interval
        document.update(time=float(self.times[recorded - 1]), steps_done=steps_done,
                        rate_hz=steps_done / stepping if stepping > 0 else None)
        rows = recorded // self.bin_rows * self.bin_rows if running else recorded   # whole bins until the end
        if rows == 0:
            return document
        whole = rows // self.bin_rows * self.bin_rows
        first = max(0, whole - self.window_rows)
        reset = since == 0 or since < first or since > rows
        start = first if reset else since
        document.update(next=rows, reset=reset)
        if reset:   # titles, labels and styles, with the window's points
            document["figures"] = [{**figure_heading(spec), "zoom": None,
                                    "curves": [curve_style(j, curve) for j, curve in enumerate(spec["curves"])]}
                                   for spec in system.scenario.figure_specs]
        else:
            document["figures"] = [{"file": spec["file"], "curves": [{} for _ in spec["curves"]]}
                                   for spec in system.scenario.figure_specs]
        self._fill_points(document["figures"], start, whole, rows)
        return document

    def _fill_points(self, figures: list[dict[str, Any]], start: int, whole: int, rows: int) -> None:
        """Each curve's points of rows start..rows: the envelope of the whole bins, then the rest as it is."""
        size = self.bin_rows
        signals = {name: self.samples[start:rows, i] for i, name in enumerate(self.system.recorded)}
        times = self.times[start:rows]
        binned = max(0, whole - start) if size > 1 else 0
        for spec, figure in zip(self.system.scenario.figure_specs, figures, strict=True):
            for curve, entry in zip(spec["curves"], figure["curves"], strict=True):
                values = curve_arrays(curve["expression"], signals, rows - start)
                index = np.concatenate([envelope_index(values[:binned], size), np.arange(binned, rows - start)])
                entry["full"] = {"x": encode(times[index]), "y": encode(values[index])}


def add_monitor_options(run: argparse.ArgumentParser) -> None:
    run.add_argument("--monitor", action="store_true",
                     help="serve a live view of the run (rolling window of the figures, status) at the URL printed")
    run.add_argument("--monitor-port", type=int, default=DEFAULT_PORT, metavar="PORT",
                     help=f"port of --monitor (default {DEFAULT_PORT}; 0: any free one)")
    run.add_argument("--monitor-window", type=float, default=WINDOW, metavar="SECONDS",
                     help=f"seconds of simulated time in --monitor's rolling window (default {WINDOW:g})")
    run.add_argument("--monitor-host", default=None, metavar="HOST",
                     help="serve --monitor on this address instead of 127.0.0.1; the URL then carries a token")


def start_monitor(system: Any, args: argparse.Namespace) -> Any:
    """The monitor of a run (None without --monitor), serving from now on."""
    if not getattr(args, "monitor", False):
        return None
    if not args.monitor_window > 0:
        raise UserError("--monitor-window", str(args.monitor_window), "must be > 0", "e.g. --monitor-window 10")
    monitor = Monitor(system, args.monitor_window)
    server = serve(monitor, args.monitor_host, args.monitor_port, "--monitor-port").start()
    monitor.server = server
    print(f"monitor: {server.url}", file=sys.stderr, flush=True)
    return monitor
