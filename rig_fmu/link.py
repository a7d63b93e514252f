"""Host side of the rig protocol: one UDP link to a rig's real-time simulator (no FMI).

Lockstep: `step_lockstep` sends STEP(k, t, h, u) and waits for the STATE that
acknowledges k, retransmitting the same STEP every reply_timeout (the rig answers a
repeated STEP from its cache, it never advances twice), so lost, late, duplicated or
reordered datagrams cost time but never change the numbers. Free-running:
`step_free` sends COMMAND(k, u) and takes the newest usable STATE that arrived; with
none, the last value is held. Either way, no usable STATE for dead_timeout raises
RigSilent.

Every datagram received falls in exactly one class, checked in this order: rejected
(bad magic, version, kind or size), duplicated (a sequence number already seen),
reordered (arrived after a newer one), late (lockstep: answers an earlier step;
free-running: round trip above reply_timeout), usable (free-running: the newest usable
one of a step is taken). Lost = rig sequence numbers that never arrived.

A step is degraded when its data is more than reply_timeout late: lockstep, it needed a
retransmission; free-running, it holds a value that arrived more than reply_timeout ago.
"""
from __future__ import annotations

import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass

from rig_fmu import protocol as p

#: A degraded step is one whose data came more than reply_timeout late: lockstep, the step
#: needed a retransmission; free-running, the value held is older than reply_timeout (host
#: clock since it arrived). The degraded fraction is judged from this many steps on.
MIN_STEPS_FOR_DEGRADED = 20


class RigError(Exception):
    """The run cannot go on with this rig; the message names the rig and what happened."""


class RigSilent(RigError):
    """No usable reply within dead_timeout."""


class RigFault(RigError):
    """The rig reported a fault (watchdog, refused request)."""


@dataclass
class Counters:
    sent: int = 0
    received: int = 0          # every datagram read from the socket
    accepted: int = 0
    rejected: int = 0
    duplicated: int = 0
    reordered: int = 0
    late: int = 0
    retransmissions: int = 0
    steps: int = 0
    held_steps: int = 0
    degraded_steps: int = 0


@dataclass
class RigState:
    y: float
    y_dot: float
    d1: float
    d2: float
    u_applied: float
    rig_time: float
    sequence: int
    ack: int
    flags: int
    round_trip: float


class RigLinkBase:
    """What RigLink and rig_fmu.opcua_link.OpcUaLink share: the mode, the timeouts, the counters
    and the newest state; the step counts and the degraded fraction; the end of a free-running
    step and the RigSilent message. Each link adds its transport's state and messages."""

    def __init__(self, address: str, mode: str, reply_timeout: float, dead_timeout: float,
                 clock: Callable[[], float]) -> None:
        if mode not in p.MODES:
            raise ValueError(f"mode must be one of {', '.join(p.MODES)}, got {mode!r}")
        self.name = f"rig {address} ({mode})"
        self.mode = mode
        self.reply_timeout, self.dead_timeout = reply_timeout, dead_timeout
        self.clock = clock
        self.counters = Counters()
        self.tracker = p.SequenceTracker()
        self.state: RigState | None = None
        self.command_sequence = 0        # sequence of the newest command
        self.last_state_time = 0.0       # host clock when the newest state was accepted
        self.configured = self.stopped = self.silent = False
        self.tick = 0.0

    def _count_step(self, degraded: bool) -> None:
        self.counters.steps += 1
        if degraded:
            self.counters.degraded_steps += 1

    @property
    def lost(self) -> int:
        return self.tracker.lost

    @property
    def degraded_fraction(self) -> float:
        c = self.counters
        return c.degraded_steps / c.steps if c.steps else 0.0

    def is_degraded(self, threshold: float) -> bool:
        return self.counters.steps >= MIN_STEPS_FOR_DEGRADED and self.degraded_fraction > threshold

    def _end_free_step(self, state: RigState | None, now: float, t: float, applied: str, what: str) -> RigState:
        """A free-running step ends with the newest usable state (state; its flags checked)
        or, with none, the last one held, until nothing usable came for dead_timeout.
        applied: what the watchdog message says about the commands ("; ..." or "")."""
        if state is not None:
            if state.flags & p.FLAG_WATCHDOG:
                raise RigFault(f"{self.name}: the rig's watchdog tripped (torque zeroed) at rig time "
                               f"{state.rig_time:.6g} s, t = {t:.6g} s{applied}; commands stopped arriving")
            if state.flags & p.FLAG_STOPPED:
                raise RigFault(f"{self.name} reports it is stopped (rig time {state.rig_time:.6g} s, t = {t:.6g} s)")
            self._count_step(degraded=False)
            return state
        age = now - self.last_state_time
        if age > self.dead_timeout:
            raise self._silent(now, self.last_state_time, t, what)
        self.counters.held_steps += 1
        self._count_step(degraded=age > self.reply_timeout)
        return self.state

    def _silent(self, now: float, since: float, t: float, what: str) -> RigSilent:
        self.silent = True
        extra = self._silence_details(now)
        detail = f" ({'; '.join(extra)})" if extra else ""
        return RigSilent(f"{self.name} silent: no usable {what} for {now - since:.3g} s (dead_timeout "
                         f"{self.dead_timeout:g} s) at t = {t:.6g} s; {self._last_seen(now)}{detail}")

    def _last_seen(self, now: float) -> str:
        state = self.state
        return (f"last sequence number seen {state.sequence} (rig time {state.rig_time:.6g} s, command "
                f"{state.ack} applied, {now - self.last_state_time:.3g} s ago)")

    def _silence_details(self, now: float) -> list[str]:
        """What the transport adds to a RigSilent message."""
        return []


class RigLink(RigLinkBase):
    """A UDP link to one rig at host:port, mode "lockstep" or "free"."""

    def __init__(self, host: str, port: int, mode: str, reply_timeout: float, dead_timeout: float,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(f"{host}:{port}", mode, reply_timeout, dead_timeout, clock)
        self.host, self.port = host, port
        self.rejects = p.RejectCounter()
        self.sock: socket.socket | None = None
        self.last_datagram_time = 0.0    # host clock of the newest datagram of any class
        self.refused = False             # an ICMP "port unreachable" came back
        self._late_round_trip = 0.0
        self._echo_time = 0.0            # send_time of the newest accepted rig datagram

    @property
    def is_open(self) -> bool:
        return self.sock is not None

    # -- socket -----------------------------------------------------------------------------
    def open(self) -> None:
        family, kind, proto, _, address = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)[0]
        sock = socket.socket(family, kind, proto)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        except OSError:
            pass
        sock.connect(address)       # only the rig's datagrams reach us; ICMP errors are reported
        sock.setblocking(False)
        self.sock = sock

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def _send(self, kind: int, flags: int, sim_time: float, payload: list[float] | tuple = ()) -> None:
        state = self.state
        data = p.encode(kind, flags, self.command_sequence, state.sequence if state else 0,
                        self.clock(), self._echo_time, sim_time, payload)
        self._send_bytes(data)

    def _send_bytes(self, data: bytes) -> None:
        try:
            self.sock.send(data)
            self.counters.sent += 1
        except ConnectionRefusedError:
            self.refused = True
        except OSError:
            pass  # a full buffer or a vanished route: the reply timeout deals with it

    def _read(self) -> list[tuple[p.Datagram, float]]:
        """Every datagram waiting, decoded, with its arrival time; rejects are counted."""
        out = []
        sock = self.sock
        while True:
            try:
                data = sock.recv(p.MAX_SIZE + 64)
            except BlockingIOError:
                return out
            except ConnectionRefusedError:
                self.refused = True
                continue
            except InterruptedError:
                continue
            now = self.clock()
            self.counters.received += 1
            datagram, reason = p.decode(data)
            if datagram is None:
                self.counters.rejected += 1
                self.rejects(reason)
                continue
            self.last_datagram_time = now
            self.refused = False
            out.append((datagram, now))

    def _wait(self, deadline: float) -> None:
        remaining = deadline - self.clock()
        if remaining > 0:
            try:
                select.select([self.sock], [], [], remaining)
            except InterruptedError:
                pass

    # -- classification -----------------------------------------------------------------------
    def _classify(self, datagram: p.Datagram, now: float, wanted_kinds: tuple[int, ...],
                  wanted_ack: int | None) -> bool:
        """True if the datagram is usable now; counts it in its class otherwise."""
        counters = self.counters
        if datagram.kind not in wanted_kinds:
            # a reply to an earlier request (CONFIG_ACK, STOP_ACK) or a host-bound kind
            verdict = self.tracker.observe(datagram.sequence)
            if verdict == p.SequenceTracker.DUPLICATE:
                counters.duplicated += 1
            elif verdict == p.SequenceTracker.OLDER:
                counters.reordered += 1
            else:
                counters.late += 1
            return False
        verdict = self.tracker.observe(datagram.sequence)
        if verdict == p.SequenceTracker.DUPLICATE:
            counters.duplicated += 1
            return False
        if datagram.flags & p.FLAG_REJECTED:
            if datagram.kind == p.CONFIG_ACK:
                mode = "free-running" if datagram.flags & p.FLAG_FREE else "lockstep"
                raise RigFault(f"{self.name} refused the configuration (the rig runs in {mode} mode, "
                               f"or a parameter is out of its range; see the rig's log)")
            raise RigFault(f"{self.name} refused a command: it is not configured (restarted?)")
        if verdict == p.SequenceTracker.OLDER:
            counters.reordered += 1
            return False
        if wanted_ack is not None:
            if datagram.ack != wanted_ack:
                counters.late += 1
                return False
        else:
            round_trip = now - datagram.echo_time - datagram.payload[p.P_DWELL]
            if round_trip > self.reply_timeout:
                counters.late += 1
                self._late_round_trip = round_trip
                return False
        return True

    def _first_usable(self, batch: list[tuple[p.Datagram, float]], wanted_kinds: tuple[int, ...],
                      wanted_ack: int) -> tuple[p.Datagram, float] | None:
        """The first usable datagram of a batch; every other one is classified (a second
        answer to the same request counts as late)."""
        usable = None
        for datagram, now in batch:
            if self._classify(datagram, now, wanted_kinds, wanted_ack if usable is None else -1):
                usable = (datagram, now)
        return usable

    def _accept(self, datagram: p.Datagram, now: float) -> RigState:
        pl = datagram.payload
        dwell = pl[p.P_DWELL] if datagram.kind != p.CONFIG_ACK else 0.0
        state = RigState(pl[p.P_Y], pl[p.P_Y_DOT], pl[p.P_D1], pl[p.P_D2], pl[p.P_U_APPLIED],
                         datagram.sim_time, datagram.sequence, datagram.ack, datagram.flags,
                         now - datagram.echo_time - dwell)
        self.state = state
        self._echo_time = datagram.send_time
        self.last_state_time = now
        self.counters.accepted += 1
        return state

    def _last_seen(self, now: float) -> str:
        if self.state is None:
            return "no datagram seen"
        last = super()._last_seen(now)
        if self.tracker.highest > self.state.sequence:
            last += f", newest unusable {self.tracker.highest}"
        return last

    def _silence_details(self, now: float) -> list[str]:
        extra = []
        if self.refused:
            extra.append("ICMP port unreachable: nothing listens there")
        elif self.last_datagram_time > self.last_state_time:
            extra.append(f"last datagram {now - self.last_datagram_time:.3g} s ago")
        c = self.counters
        if c.late:
            extra.append(f"{c.late} late" + (f", round trip {self._late_round_trip:.3g} s > reply_timeout"
                                             if self._late_round_trip else ""))
        if c.rejected:
            extra.append(f"{c.rejected} rejected ({self.rejects.reasons[0]})")
        return extra

    # -- protocol -------------------------------------------------------------------------------
    def configure(self, values: dict, start_time: float) -> RigState:
        """CONFIG handshake (retransmitted every reply_timeout): the rig resets to the
        parameters and arms. Returns the initial state."""
        if self.sock is None:
            self.open()
        payload = p.config_payload({**values, "start_time": start_time})
        flags = p.FLAG_FREE if self.mode == "free" else 0
        self.command_sequence += 1
        start = self.clock()
        self._send(p.CONFIG, flags, start_time, payload)
        deadline = start + self.dead_timeout
        resend = start + self.reply_timeout
        while True:
            accepted = self._first_usable(self._read(), (p.CONFIG_ACK,), self.command_sequence)
            if accepted is not None:
                datagram, now = accepted
                state = self._accept(datagram, now)
                if bool(datagram.flags & p.FLAG_FREE) != (self.mode == "free"):
                    raise RigFault(f"{self.name}: the rig runs in "
                                   f"{'free' if datagram.flags & p.FLAG_FREE else 'lockstep'} mode")
                self.tick = datagram.payload[p.P_TICK]
                self.configured = True
                return state
            now = self.clock()
            if now >= deadline:
                raise self._silent(now, start, start_time, "CONFIG_ACK")
            if now >= resend:
                self._send(p.CONFIG, flags | p.FLAG_RETRANSMIT, start_time, payload)
                self.counters.retransmissions += 1
                resend = now + self.reply_timeout
            self._wait(min(deadline, resend))

    def step_lockstep(self, t: float, h: float, u: float) -> RigState:
        self.command_sequence += 1
        sequence = self.command_sequence
        payload = (u, h)
        start = self.clock()
        self._send(p.STEP, 0, t, payload)
        deadline = start + self.dead_timeout
        resend = start + self.reply_timeout
        retransmitted = False
        while True:
            accepted = self._first_usable(self._read(), (p.STATE,), sequence)
            if accepted is not None:
                state = self._accept(*accepted)
                self._count_step(degraded=retransmitted)
                return state
            now = self.clock()
            if now >= deadline:
                raise self._silent(now, start, t, "reply to STEP " + str(sequence))
            if now >= resend:
                self._send(p.STEP, p.FLAG_RETRANSMIT, t, payload)
                self.counters.retransmissions += 1
                retransmitted = True
                resend = now + self.reply_timeout
            self._wait(min(deadline, resend))

    def step_free(self, t: float, h: float, u: float) -> RigState:
        first = self.counters.steps == 0
        if first:   # silence counts from the first command, not from the configuration
            self.last_state_time = self.clock()
        self.command_sequence += 1
        self._send(p.COMMAND, 0, t, (u,))
        resend = self.clock() + self.reply_timeout
        newest = None
        while True:
            for datagram, now in self._read():
                if self._classify(datagram, now, (p.STATE,), None):
                    if newest is None or datagram.sequence > newest[0].sequence:
                        newest = (datagram, now)
            if newest is not None or not first:
                break
            # the first step waits for the rig to start running (bounded by dead_timeout),
            # repeating the command every reply_timeout in case it was lost
            now = self.clock()
            if now - self.last_state_time > self.dead_timeout:
                break
            if now >= resend:
                self._send(p.COMMAND, p.FLAG_RETRANSMIT, t, (u,))
                self.counters.retransmissions += 1
                resend = now + self.reply_timeout
            self._wait(min(resend, self.last_state_time + self.dead_timeout))
        state = self._accept(*newest) if newest is not None else None
        return self._end_free_step(state, self.clock(), t, f"; last command it applied "
                                   f"{state.ack if state else 0} of {self.command_sequence}", "STATE")

    def stop(self, wait: float) -> bool:
        """Send STOP (the rig zeroes the torque); wait up to `wait` s for STOP_ACK,
        repeating it every reply_timeout. True if acknowledged. Never raises."""
        if self.sock is None:
            return False
        try:
            self.command_sequence += 1
            start = self.clock()
            self._send(p.STOP, 0, self.state.rig_time if self.state else 0.0)
            self.stopped = True
            deadline = start + wait
            resend = start + self.reply_timeout
            while True:
                for datagram, _ in self._read():
                    if datagram.kind == p.STOP_ACK and datagram.ack == self.command_sequence:
                        return True
                    if datagram.kind == p.STATE:     # in flight when we stopped: not usable
                        verdict = self.tracker.observe(datagram.sequence)
                        if verdict == p.SequenceTracker.DUPLICATE:
                            self.counters.duplicated += 1
                        elif verdict == p.SequenceTracker.OLDER:
                            self.counters.reordered += 1
                now = self.clock()
                if now >= deadline:
                    return False
                if now >= resend:
                    self._send(p.STOP, p.FLAG_RETRANSMIT, 0.0)
                    resend = now + self.reply_timeout
                self._wait(min(deadline, resend))
        except Exception:
            return False
