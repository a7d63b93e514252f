"""Pacing a run against the wall clock (`--realtime FACTOR`) and the statistics of how well it kept up.

Communication point k is held until wall time origin + k * period (period = h / FACTOR).
The Python loop paces with `Pacer`; the compiled loop does the same in C
(c/master_loop/master_loop.c). Both sleep while more than a millisecond is left (the OS
wakes a sleeper up to ~0.1 ms late), then spin. A step that starts after its slot is late;
one whose lateness exceeds a whole period is an overrun. The slots never slip: a late run
catches up. Both keep every step's lateness, so both report the same statistics.
"""
from __future__ import annotations

import time as clock
from typing import Any

import numpy as np


def pacing_statistics(factor: float, period: float, steps: int, elapsed: float, late_steps: int, overruns: int,
                      max_lateness: float, total_lateness: float, lateness: np.ndarray) -> dict[str, Any]:
    """The lateness summary written to metrics.json (run.realtime) and printed by `fascdf run`.

    lateness: per step, seconds its start was after its slot (0 for a step on time)."""
    done = lateness[:steps]
    late = done[done > 0]
    return {
        "factor": factor,
        "target_rate_hz": 1.0 / period,
        "achieved_rate_hz": steps / elapsed if elapsed > 0 else 0.0,
        "steps": steps,
        "late_steps": late_steps,
        "on_time_fraction": 1.0 - late_steps / steps if steps else None,
        "overruns": overruns,
        "max_lateness_s": max_lateness,
        "mean_lateness_s": total_lateness / late_steps if late_steps else 0.0,
        #: over all steps (on-time ones count 0): 0 when at least 99 % were on time
        "p99_lateness_s": float(np.percentile(done, 99)) if steps else 0.0,
        #: over the late steps only: how late a late step typically was
        "p99_lateness_of_late_steps_s": float(np.percentile(late, 99)) if late.size else 0.0,
    }


def summary_line(statistics: dict[str, Any]) -> str:
    """One console line: on-time share, late steps, overruns, p99 and max lateness, rate."""
    steps = statistics["steps"]
    on_time = statistics["on_time_fraction"]
    share = f"{on_time:.2%} on time" if on_time is not None else "no steps"
    return (f"real time x{statistics['factor']:g}: {share} ({statistics['late_steps']} of {steps} steps late, "
            f"{statistics['overruns']} of them by more than a period); lateness p99 "
            f"{statistics['p99_lateness_s'] * 1e6:.1f} us over all steps, "
            f"{statistics['p99_lateness_of_late_steps_s'] * 1e6:.1f} us over the late ones, "
            f"max {statistics['max_lateness_s'] * 1e6:.1f} us; stepping at {statistics['achieved_rate_hz']:.6g} Hz "
            f"of {statistics['target_rate_hz']:.6g} Hz (the loop alone: the real-time factor also counts the setup)")


class Pacer:
    """Holds communication point k until wall time origin + k * period (the Python loop's pacer)."""

    SPIN = 1e-3

    def __init__(self, period: float, steps: int) -> None:
        self.period = period
        self.origin = clock.perf_counter()
        self.late_steps = 0
        self.overruns = 0
        self.max_lateness = 0.0
        self.total_lateness = 0.0
        self.lateness = np.zeros(steps)

    def wait_for(self, k: int) -> None:
        target = self.origin + k * self.period
        now = clock.perf_counter()
        if now < target:
            remaining = target - now
            if remaining > self.SPIN:
                clock.sleep(remaining - self.SPIN)
            while clock.perf_counter() < target:
                pass
            return
        lateness = now - target
        if k:
            self.late_steps += 1
            self.total_lateness += lateness
            self.max_lateness = max(self.max_lateness, lateness)
            if lateness > self.period:
                self.overruns += 1
            self.lateness[k] = lateness

    def statistics(self, factor: float, steps: int) -> dict[str, Any]:
        return pacing_statistics(factor, self.period, steps, clock.perf_counter() - self.origin, self.late_steps,
                                 self.overruns, self.max_lateness, self.total_lateness, self.lateness)
