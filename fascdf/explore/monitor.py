"""`fascdf run ... --monitor`: a live view of the recorded signals (a rolling window of the
scenario's figures) and of the run's status, served while the run steps.

No cost to the loop's timing when no browser is connected: the loops record into their
preallocated arrays as always (fascdf.sim.master hands them to `attach` once, before the
first step) and nothing is computed until the page asks. A request reads the rows recorded
so far from those arrays (the newest one may be half-written by the loop: it is left out)
and decimates the window to MAX_POINTS per curve; the page asks about 20 times a second.
"""
from __future__ import annotations

import argparse
import math
import sys
import threading
import time as clock
from typing import Any

import numpy as np

from fascdf.explore.plots import figures_payload
from fascdf.explore.web import App, Reply, serve
from fascdf.sim.system import System

WINDOW = 10.0       # seconds of simulated time in the rolling view
MAX_POINTS = 500    # per curve: the page redraws up to 20 times a second
DEFAULT_PORT = 8766  # fascdf run --monitor-port
LINGER = 2.0        # seconds a watched monitor waits for its page to see the run's end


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
        self._final_served = threading.Event()

    def attach(self, times: np.ndarray, samples: np.ndarray) -> None:
        """The loop's record (called once, after initialisation, before the first step)."""
        self.times, self.samples = times, samples
        self.stepping_since = clock.perf_counter()
        self.status = "running"

    def finish(self, status: str, error: str | None, realtime: dict[str, Any] | None) -> None:
        self.status, self.error, self.realtime = status, error, realtime

    def api_get(self, route: str) -> Reply:
        if route != "live":
            return None
        with self._lock:   # one request computes at a time, however many pages are open
            self.watched = True
            document = self.live()
        if document["status"] not in ("initialising", "running"):
            self._final_served.set()
        return 200, document

    def close(self, linger: float = LINGER) -> None:
        """Stop serving; a page that is watching first gets the run's end (up to `linger` seconds)."""
        if self.server is None:
            return
        if self.watched:
            self._final_served.wait(linger)
        self.server.stop()

    def live(self) -> dict[str, Any]:
        system = self.system
        document: dict[str, Any] = {
            "scenario": system.scenario.name, "status": self.status, "error": self.error,
            "start_time": system.start_time, "stop_time": system.stop_time, "steps": system.steps,
            "window": self.window, "elapsed_s": clock.perf_counter() - self.started, "realtime": self.realtime,
            "time": system.start_time, "steps_done": 0, "figures": []}
        if self.times is None or self.samples is None:
            return document
        rows = recorded_rows(self.times)
        if self.status == "running":
            rows = max(0, rows - 1)
        if rows == 0:
            return document
        times = self.times[:rows]
        first = int(np.searchsorted(times, times[-1] - self.window))
        window = {name: self.samples[first:rows, i] for i, name in enumerate(system.recorded)}
        stepping = clock.perf_counter() - (self.stepping_since or self.started)
        steps_done = (rows - 1) * system.scenario.record_interval
        document.update(time=float(times[-1]), steps_done=steps_done,
                        rate_hz=steps_done / stepping if stepping > 0 else None,
                        figures=figures_payload(system.scenario.figure_specs, times[first:], window, MAX_POINTS,
                                                zoom_panels=False))
        return document


def add_monitor_options(run: argparse.ArgumentParser) -> None:
    run.add_argument("--monitor", action="store_true",
                     help="serve a live view of the run (rolling window of the figures, status) at the URL printed")
    run.add_argument("--monitor-port", type=int, default=DEFAULT_PORT, metavar="PORT",
                     help=f"port of --monitor (default {DEFAULT_PORT}; 0: any free one)")
    run.add_argument("--monitor-host", default=None, metavar="HOST",
                     help="serve --monitor on this address instead of 127.0.0.1; the URL then carries a token")


def start_monitor(system: Any, args: argparse.Namespace) -> Any:
    """The monitor of a run (None without --monitor), serving from now on."""
    if not getattr(args, "monitor", False):
        return None
    monitor = Monitor(system)
    server = serve(monitor, args.monitor_host, args.monitor_port, "--monitor-port").start()
    monitor.server = server
    print(f"monitor: {server.url}", file=sys.stderr, flush=True)
    return monitor
