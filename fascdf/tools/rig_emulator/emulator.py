"""`fascdf rig-emulator`: plays a rig's real-time simulator for the RigInterface FMU.

A separate process on 127.0.0.1 that speaks rig_fmu.protocol and runs the manipulator
core (plant_fmu.manipulator.ManipulatorPlant) at a fixed internal tick (default 1e-4 s):

- lockstep: each STEP(t, h, u) advances the plant exactly once with
  ManipulatorPlant.advance(t, h, u) and max_substep = tick, the call the Manipulator FMU
  makes, so the numbers are those of the plant FMU (h = n ticks: n RK4 sub-steps). A
  repeated STEP (same sequence) is answered from the cache, never advanced twice.
- free: after the first COMMAND the plant advances tick by tick against the wall clock
  with the newest torque; a STATE goes out every publish period.

A watchdog zeroes the torque and reports FLAG_WATCHDOG when no command arrived for
--watchdog s (lockstep: the next STEP clears it, since it brings its own torque;
free-running: latched until the next CONFIG). STOP zeroes the torque and idles the rig
until the next CONFIG. Faults injected from options: --drop/--drop-in, --delay,
--duplicate, --reorder (on the cyclic datagrams: outgoing STATE, or incoming STEP and
COMMAND for --drop-in; the CONFIG and STOP handshakes are spared, so that a run can start
and stop), --freeze-after (stop answering, stay alive), --die-after (exit). Every event is
one line on stdout.

Also runnable as `python -m fascdf.tools.rig_emulator` (same options).
"""
from __future__ import annotations

import heapq
import random
import select
import signal
import socket
import sys
import time
from typing import Any, TextIO

from fascdf.errors import UserError
from fascdf.tools.rig_emulator.options import DEFAULT_CONFIG, EXIT_DIED, EmulatorOptions, build_plant
from fascdf.tools.rig_emulator.session import ARMED, IDLE, RUNNING, RigSession, describe_config
from rig_fmu import protocol as p


class RigEmulator(RigSession):
    """One emulated rig on a UDP socket. serve() runs until killed, --once, or --die-after."""

    def __init__(self, options: EmulatorOptions, out: TextIO | None = None) -> None:
        options.check()
        self.options = options
        self.out = out or sys.stdout
        self.clock = time.monotonic
        self.random = random.Random(options.seed)
        self.sock: socket.socket | None = None
        self.port = options.port
        self.publish_every = max(1, round(options.publish_period / options.tick))
        # session (the cached reply, lockstep: (sim_time, payload))
        self._reset_session()
        self.host_addr: tuple | None = None
        self.config_sequence = -1
        self.config_ack: tuple | None = None
        self.last_command_send_time = 0.0
        self.next_publish = 0
        # faults
        self.first_config_time: float | None = None
        self.frozen = False
        self.outgoing: list[tuple[float, int, bytes, tuple]] = []
        self.held: tuple[bytes, tuple, float] | None = None
        self._order = 0
        self.running = True
        self.stats = dict(received=0, rejected=0, sent=0, dropped=0, dropped_in=0, delayed=0, duplicated=0,
                          reordered=0, repeated_commands=0, stale_commands=0, watchdog_trips=0, stops=0)

    # -- output ---------------------------------------------------------------------------------
    def warm_up(self) -> None:
        """Import and exercise the plant core once, so the first CONFIG and STEP answer at once."""
        plant = build_plant(p.config_values(p.config_payload(DEFAULT_CONFIG)), self.options.tick)
        plant.advance(0.0, self.options.tick, 0.0)

    def bind(self) -> int:
        """Warm up, bind, print the `listening on HOST:PORT` line; returns the port."""
        self.warm_up()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        except OSError:
            pass
        try:
            sock.bind((self.options.host, self.options.port))
        except OSError as error:
            sock.close()
            raise UserError("rig-emulator", "--port", f"cannot bind {self.options.host}:{self.options.port} ({error})",
                            "choose another --port, or stop the process using it") from None
        sock.setblocking(False)
        self.sock = sock
        self.port = sock.getsockname()[1]
        o = self.options
        self.log(f"listening on {o.host}:{self.port} ({o.mode}, tick {o.tick:g} s, watchdog {o.watchdog:g} s"
                 f"{f', publish every {self.publish_every * o.tick:g} s' if o.mode == 'free' else ''}; "
                 f"faults: {o.faults()})")
        return self.port

    # -- sending, with the outgoing faults ------------------------------------------------------
    def _state_payload(self, dwell: float) -> list[float]:
        plant = self.plant
        return [plant.y, plant.y_dot, plant.d1, plant.d2_at(plant.time), self.u, dwell]

    def _send(self, kind: int, flags: int, ack: int, echo_time: float, sim_time: float,
              payload: list[float], addr: tuple) -> None:
        self.rig_sequence += 1
        now = self.clock()
        data = p.encode(kind, flags, self.rig_sequence, ack, now, echo_time, sim_time, payload)
        o, rnd = self.options, self.random
        if kind != p.STATE:       # the handshake (CONFIG_ACK, STOP_ACK) is spared the faults
            self._schedule(now, data, addr)
            self._flush(now)
            return
        if o.drop and rnd.random() < o.drop:
            self.stats["dropped"] += 1
            return
        due = now
        if o.delay and rnd.random() < o.delay_probability:
            due += o.delay
            self.stats["delayed"] += 1
        if o.reorder and self.held is None and rnd.random() < o.reorder:
            self.held = (data, addr, now + o.reorder_hold)   # goes out after the next datagram
            return
        self._schedule(due, data, addr)
        if o.duplicate and rnd.random() < o.duplicate:
            self._schedule(due, data, addr)
            self.stats["duplicated"] += 1
        if self.held is not None:
            held_data, held_addr, _ = self.held
            self.held = None
            self._schedule(due, held_data, held_addr)
            self.stats["reordered"] += 1
        self._flush(now)

    def _schedule(self, due: float, data: bytes, addr: tuple) -> None:
        self._order += 1
        heapq.heappush(self.outgoing, (due, self._order, data, addr))

    def _flush(self, now: float) -> None:
        if self.held is not None and now >= self.held[2]:   # nothing came after it: just late
            self._schedule(now, self.held[0], self.held[1])
            self.held = None
        while self.outgoing and self.outgoing[0][0] <= now:
            _, _, data, addr = heapq.heappop(self.outgoing)
            try:
                self.sock.sendto(data, addr)
                self.stats["sent"] += 1
            except OSError:
                pass

    def _reply_rejected(self, datagram: p.Datagram, addr: tuple, kind: int) -> None:
        sim_time = self.plant.time if self.plant is not None else 0.0
        payload = self._state_payload(0.0) if self.plant is not None else []
        self._send(kind, self._flags() | p.FLAG_REJECTED, datagram.sequence, datagram.send_time, sim_time,
                   payload, addr)

    # -- requests -------------------------------------------------------------------------------------
    def _handle(self, data: bytes, addr: tuple, now: float) -> None:
        datagram, reason = p.decode(data)
        if datagram is None:
            self.stats["rejected"] += 1
            if self.stats["rejected"] <= 5:
                self.log(f"rejected a datagram from {addr[0]}:{addr[1]}: {reason}")
            return
        self.stats["received"] += 1
        if self.frozen:
            if datagram.kind in (p.STOP, p.CONFIG):
                self.log(f"frozen: ignored {p.KIND_NAMES[datagram.kind]} from {addr[0]}:{addr[1]} "
                         f"(sequence {datagram.sequence})")
            return
        drop_in = self.options.drop_in
        if drop_in and datagram.kind in (p.STEP, p.COMMAND) and self.random.random() < drop_in:
            self.stats["dropped_in"] += 1
            return
        handler = {p.CONFIG: self._configure, p.STEP: self._step, p.COMMAND: self._command,
                   p.STOP: self._stop}.get(datagram.kind)
        if handler is None:
            self.stats["rejected"] += 1
            if self.stats["rejected"] <= 5:
                self.log(f"rejected a {p.KIND_NAMES[datagram.kind]} from {addr[0]}:{addr[1]}: not a request")
            return
        handler(datagram, addr, now)

    def _configure(self, datagram: p.Datagram, addr: tuple, now: float) -> None:
        if addr == self.host_addr and datagram.sequence == self.config_sequence and self.config_ack is not None:
            sim_time, payload, flags = self.config_ack   # a repeated CONFIG: same answer, no reset
            self._send(p.CONFIG_ACK, flags, datagram.sequence, datagram.send_time, sim_time, payload, addr)
            return
        wants_free = bool(datagram.flags & p.FLAG_FREE)
        if wants_free != (self.options.mode == "free"):
            self.log(f"refused CONFIG from {addr[0]}:{addr[1]}: it asks for "
                     f"{'free' if wants_free else 'lockstep'} mode, this rig runs {self.options.mode}")
            self._reply_rejected(datagram, addr, p.CONFIG_ACK)
            return
        try:
            values = p.config_values(datagram.payload)
            plant = build_plant(values, self.options.tick)
        except (ValueError, KeyError) as error:
            self.log(f"refused CONFIG from {addr[0]}:{addr[1]}: {error}")
            self._reply_rejected(datagram, addr, p.CONFIG_ACK)
            return
        if self.host_addr is not None and addr != self.host_addr and self.state != IDLE:
            self.log(f"new host {addr[0]}:{addr[1]} takes over from {self.host_addr[0]}:{self.host_addr[1]}")
        self.host_addr, self.config_sequence = addr, datagram.sequence
        self._arm(plant, values, datagram.sequence, now)
        payload = self._state_payload(0.0)
        payload[p.P_TICK] = self.options.tick
        self.config_ack = (plant.time, payload, self._flags())
        self.log(f"CONFIG from {addr[0]}:{addr[1]}: {describe_config(values)}; armed")
        self._send(p.CONFIG_ACK, self._flags(), datagram.sequence, datagram.send_time, plant.time, payload, addr)

    def _refused(self, datagram: p.Datagram, addr: tuple, mode: str) -> bool:
        """A STEP or COMMAND for the other mode, with nothing configured or from another host: rejected."""
        if self.options.mode != mode or self.state == IDLE or addr != self.host_addr:
            self._reply_rejected(datagram, addr, p.STATE)
            return True
        return False

    def _step(self, datagram: p.Datagram, addr: tuple, now: float) -> None:
        if self._refused(datagram, addr, "lockstep"):
            return
        if datagram.sequence == self.last_applied and self.cached is not None:
            self.stats["repeated_commands"] += 1          # the host missed our reply: send it again
            sim_time, payload = self.cached
            payload = list(payload)
            payload[p.P_DWELL] = self.clock() - now
            self._send(p.STATE, self._flags(), datagram.sequence, datagram.send_time, sim_time, payload, addr)
            return
        if datagram.sequence <= self.last_applied:
            self.stats["stale_commands"] += 1
            return
        u, h = datagram.payload[p.P_U], datagram.payload[p.P_H]
        self._clear_watchdog(f"STEP {datagram.sequence}")
        try:
            self.plant.advance(datagram.sim_time, h, u)
        except ValueError as error:
            self.log(f"refused STEP {datagram.sequence}: {error}")
            self._reply_rejected(datagram, addr, p.STATE)
            return
        self.state = RUNNING
        self.u = u
        self.last_applied = datagram.sequence
        self.last_command_rx = self.clock()   # the watchdog counts from the end of the step
        self.last_command_send_time = datagram.send_time
        payload = self._state_payload(self.last_command_rx - now)
        self.cached = (self.plant.time, payload)
        self._send(p.STATE, self._flags(), datagram.sequence, datagram.send_time, self.plant.time, payload, addr)

    def _command(self, datagram: p.Datagram, addr: tuple, now: float) -> None:
        if self._refused(datagram, addr, "free"):
            return
        if self.state == ARMED:
            self.next_publish = 0
            self.last_command_rx = now
            self._start_free(now)
        if datagram.sequence <= self.last_applied:
            self.stats["stale_commands"] += 1
            return
        self.last_applied = datagram.sequence
        self.last_command_rx = now
        self.last_command_send_time = datagram.send_time
        if not self.tripped:
            self.u = datagram.payload[p.P_U]

    def _stop(self, datagram: p.Datagram, addr: tuple, now: float) -> None:
        sim_time = self.plant.time if self.plant is not None else 0.0
        if addr == self.host_addr and self.state != IDLE:
            self._go_idle()
            self.log(f"STOP from {addr[0]}:{addr[1]} (sequence {datagram.sequence}) at rig time {sim_time:.6g} s: "
                     f"torque zeroed, idle")
        payload = self._state_payload(0.0) if self.plant is not None else []
        self._send(p.STOP_ACK, self._flags() | p.FLAG_STOPPED, datagram.sequence, datagram.send_time, sim_time,
                   payload, addr)
        if self.options.once and addr == self.host_addr:
            self.running = False

    # -- the free-running clock, the watchdog, the injected deaths ---------------------------------------
    def _advance_to(self, now: float) -> None:
        """The ticks up to now (RigSession), and a STATE every publish period."""
        super()._advance_to(now)
        i, plant = self.tick_index, self.plant
        if i >= self.next_publish:
            self.next_publish = (i // self.publish_every + 1) * self.publish_every
            self._send(p.STATE, self._flags(), self.last_applied, self.last_command_send_time, plant.time,
                       self._state_payload(self.clock() - self.last_command_rx), self.host_addr)

    def _watchdog(self, now: float) -> None:
        self._check_watchdog(now, f" (last command {self.last_applied})")

    def _fault_due(self, now: float) -> str | None:
        o = self.options
        elapsed = None if self.first_config_time is None else now - self.first_config_time
        count = self.stats["received"]
        if (o.die_after is not None and elapsed is not None and elapsed >= o.die_after) or \
                (o.die_after_datagrams is not None and count >= o.die_after_datagrams):
            return "die"
        if not self.frozen and ((o.freeze_after is not None and elapsed is not None and elapsed >= o.freeze_after) or
                                (o.freeze_after_datagrams is not None and count >= o.freeze_after_datagrams)):
            return "freeze"
        return None

    def _timeout(self, now: float) -> float:
        timeout = 0.05
        if self.outgoing:
            timeout = min(timeout, self.outgoing[0][0] - now)
        if self.held is not None:
            timeout = min(timeout, self.held[2] - now)
        if self.state == RUNNING and not self.frozen:
            if self.options.mode == "free":
                timeout = min(timeout, self.origin + self.next_publish * self.options.tick - now)
            if not self.tripped:
                timeout = min(timeout, self.last_command_rx + self.options.watchdog - now + 1e-4)
        o = self.options
        if self.first_config_time is not None:
            for limit in (o.die_after, None if self.frozen else o.freeze_after):
                if limit is not None:
                    timeout = min(timeout, self.first_config_time + limit - now)
        return max(0.0, timeout)

    def serve(self) -> int:
        """Run until killed (SIGTERM/SIGINT), --once after the first STOP, or --die-after."""
        if self.sock is None:
            self.bind()
        previous = signal.signal(signal.SIGTERM, self._terminate) if _main_thread() else None
        code = 0
        try:
            while self.running:
                now = self.clock()
                fault = self._fault_due(now)
                if fault == "die":
                    self.log(f"die: exiting now (fault injection) after {self.stats['received']} datagrams"
                             f"{f' at rig time {self.plant.time:.6g} s' if self.plant is not None else ''}")
                    code = EXIT_DIED
                    break
                if fault == "freeze":
                    self.frozen = True
                    self.outgoing.clear()
                    self.held = None
                    self.log(f"freeze: no more answers, staying alive (fault injection) after "
                             f"{self.stats['received']} datagrams")
                readable, _, _ = select.select([self.sock], [], [], self._timeout(now))
                now = self.clock()
                if self.frozen:
                    if readable:
                        self._drain(now)
                    continue
                if self.state == RUNNING and self.options.mode == "free":
                    self._advance_to(now)
                if readable:
                    self._drain(now)
                now = self.clock()
                self._flush(now)
                self._watchdog(now)
        except KeyboardInterrupt:
            code = 130
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
            self.log("exit: " + ", ".join(f"{k} {v}" for k, v in self.stats.items()))
            self.sock.close()
        return code

    def _drain(self, now: float) -> None:
        for _ in range(1000):
            try:
                data, addr = self.sock.recvfrom(p.MAX_SIZE + 64)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                continue
            now = self.clock()
            self._handle(data, addr, now)
            if self._fault_due(now) is not None:
                return

    def _terminate(self, signum: int, frame: Any) -> None:
        self.running = False


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
