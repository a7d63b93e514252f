"""What a rig does whatever the transport: its session with the host (the UDP emulator and
the OPC UA server both are one).

The plant is armed by a configuration, runs (lockstep: one advance per step; free: tick by
tick against the clock), is tripped by the watchdog and idled by a stop. The transports keep
their own requests, answers and faults; both report the rig's state as the same flags.
"""
from __future__ import annotations

from typing import Any, TextIO

from fascdf.tools.rig_emulator.options import EmulatorOptions
from rig_fmu import protocol as p

IDLE, ARMED, RUNNING = "idle", "armed", "running"
MAX_CATCH_UP_TICKS = 2000   # free-running: ticks integrated per loop pass at most


def describe_config(values: dict[str, Any]) -> str:
    """A configuration as the emulators log it."""
    return (f"y0 {values['y0']:g}, y_dot0 {values['y_dot0']:g}, d2 {values['d2_shape']} "
            f"{values['d2_amplitude']:g} @ {values['d2_frequency']:g} Hz, start {values['start_time']:g} s")


class RigSession:
    """The session state of one emulated rig; a transport sets options, out, clock, stats (with
    watchdog_trips and stops) and calls these."""

    options: EmulatorOptions
    out: TextIO
    stats: dict[str, int]

    def _reset_session(self) -> None:
        """A rig that has just started: nothing configured."""
        self.state = IDLE
        self.plant: Any = None
        self.u = 0.0
        self.tripped = False
        self.last_applied = 0
        self.cached: Any = None              # lockstep: what the last reply carried
        self.last_command_rx = 0.0
        self.origin = 0.0
        self.tick_index = 0
        self.start_time = 0.0
        self.rig_sequence = 0

    def log(self, message: str) -> None:
        print(f"rig-emulator: {message}", file=self.out, flush=True)

    def _flags(self) -> int:
        flags = p.FLAG_FREE if self.options.mode == "free" else 0
        if self.tripped:
            flags |= p.FLAG_WATCHDOG
        if self.state == IDLE:
            flags |= p.FLAG_STOPPED
        return flags

    first_config_time: float | None

    def _arm(self, plant: Any, values: dict[str, Any], last_applied: int, now: float) -> None:
        """A configuration accepted: the new plant at rest, torque 0, watchdog cleared."""
        if self.first_config_time is None:
            self.first_config_time = now
        self.plant, self.u, self.tripped, self.cached = plant, 0.0, False, None
        self.last_applied = last_applied
        self.start_time = values["start_time"]
        self.state = ARMED

    def _clear_watchdog(self, by: str) -> None:
        """Lockstep: a step brings its own torque, so it clears a tripped watchdog."""
        if self.tripped:
            self.tripped = False
            self.log(f"watchdog cleared by {by}")

    def _start_free(self, now: float) -> None:
        """The first command of a free-running session starts the rig's clock."""
        self.state = RUNNING
        self.origin = now
        self.tick_index = 0
        self.log(f"running free at rig time {self.plant.time:g} s")

    def _advance_to(self, now: float) -> None:
        """Free-running: the plant advanced tick by tick up to the clock (at most MAX_CATCH_UP_TICKS)."""
        tick = self.options.tick
        due = int((now - self.origin) / tick)
        plant, u, start, i = self.plant, self.u, self.start_time, self.tick_index
        for _ in range(max(0, min(due - i, MAX_CATCH_UP_TICKS))):
            plant.advance(start + i * tick, tick, u)
            i += 1
        self.tick_index = i

    def _check_watchdog(self, now: float, detail: str = "") -> None:
        """No command for --watchdog s while running: the torque zeroed and the fault reported."""
        if self.state == RUNNING and not self.tripped and now - self.last_command_rx > self.options.watchdog:
            self.tripped = True
            self.u = 0.0
            self.stats["watchdog_trips"] += 1
            self.log(f"watchdog: no command for {now - self.last_command_rx:.3g} s at rig time "
                     f"{self.plant.time:.6g} s{detail}: torque zeroed, fault reported")

    def _go_idle(self) -> None:
        """A stop: torque zeroed, idle until the next configuration."""
        self.u = 0.0
        self.state = IDLE
        self.stats["stops"] += 1
