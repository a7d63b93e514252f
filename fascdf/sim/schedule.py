"""The co-simulation schedule, derived from the FMUs' declared dependencies.

Per communication step [t_k, t_k+1]:
- a connection into an input that feeds through to one of the target's outputs is
  *direct*: the target is stepped after the source and reads the source's output at
  t_k+1 (Gauss-Seidel, zero delay). This is how a sampled controller computes u(t_k+1)
  from y(t_k+1) without a step of delay.
- a connection into an input that feeds through to nothing is *held*: the target reads
  the source's output at t_k and holds it over the step (the zero-order hold that FMI 2
  Co-Simulation assumes). Its effect on the target's outputs appears at t_k+1, as it
  physically must; no algebraic dependency is lost.
Inputs are set only before a doStep, outputs read only after one: FMI 2 forbids
fmi2GetReal after fmi2SetReal without a doStep in step mode. In initialisation mode,
where it is allowed, components are initialised in the order of their initial-unknown
dependencies and every input is given its source's initial value.
"""
from __future__ import annotations

from dataclasses import dataclass

from fascdf.fmi.model import FmuInterface
from fascdf.sim.scenario import Connection


class ScheduleError(Exception):
    """The system cannot be scheduled (a genuine algebraic loop or an order conflict)."""


@dataclass(frozen=True)
class Link:
    connection: Connection
    direct: bool
    reason: str


@dataclass(frozen=True)
class Schedule:
    step_order: list[str]
    init_order: list[str]
    links: list[Link]

    def explain(self) -> str:
        lines = ["Each communication step [t_k, t_k+1]:"]
        for i, name in enumerate(self.step_order, start=1):
            held = [l for l in self.links if l.connection.target[0] == name and not l.direct]
            direct = [l for l in self.links if l.connection.target[0] == name and l.direct]
            parts = []
            if held:
                parts.append("set held inputs (values at t_k): " + ", ".join(l.connection.target[1] for l in held))
            if direct:
                names = ", ".join(link.connection.target[1] for link in direct)
                parts.append(f"set direct inputs (values at t_k+1): {names}")
            parts.append("doStep(t_k, h)")
            parts.append("get outputs (values at t_k+1)")
            lines.append(f"  {i}. {name}: " + "; ".join(parts))
        lines.append("Connections:")
        for link in self.links:
            delay = "0 steps (same step, Gauss-Seidel)" if link.direct else "held from t_k"
            lines.append(f"  {link.connection}: {delay}: {link.reason}")
        if any(not link.direct for link in self.links):
            lines.append("  (held from t_k: the master sets the value at t_k once for the step; how an FMU uses it "
                         "within the step, e.g. the observer's input_hold, is the FMU's own)")
        lines.append("Initialisation (fmi2GetReal after fmi2SetReal is allowed there): "
                     + " -> ".join(self.init_order) + ", then every input takes its source's initial value")
        return "\n".join(lines)


def feeds_through(interface: FmuInterface, input_name: str, initial: bool = False) -> list[str]:
    table = interface.initial_dependencies if initial else interface.output_dependencies
    return [out for out, deps in table.items() if input_name in deps]


def find_algebraic_loop(interfaces: dict[str, FmuInterface], connections: list[Connection],
                        initial: bool = False) -> list[str] | None:
    """A cycle in the variable graph (connections plus feedthrough), as variable names."""
    edges: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for c in connections:
        edges.setdefault(c.source, []).append(c.target)
        for out in feeds_through(interfaces[c.target[0]], c.target[1], initial):
            edges.setdefault(c.target, []).append((c.target[0], out))
    state: dict[tuple[str, str], int] = {}
    stack: list[tuple[str, str]] = []

    def visit(node: tuple[str, str]) -> list[tuple[str, str]] | None:
        state[node] = 1
        stack.append(node)
        for nxt in edges.get(node, []):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in list(edges):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return [f"{c}.{v}" for c, v in cycle]
    return None


def _order(names: list[str], before: dict[str, set[str]]) -> list[str] | None:
    """Stable topological order (scenario order among independents); None on a cycle."""
    remaining = list(names)
    done: list[str] = []
    while remaining:
        ready = [n for n in remaining if before.get(n, set()) <= set(done)]
        if not ready:
            return None
        done.append(ready[0])
        remaining.remove(ready[0])
    return done


def build_schedule(interfaces: dict[str, FmuInterface], connections: list[Connection]) -> Schedule:
    for initial in (False, True):
        loop = find_algebraic_loop(interfaces, connections, initial)
        if loop:
            mode = "initialisation" if initial else "step mode"
            raise ScheduleError(f"algebraic loop ({mode}): {' -> '.join(loop)}; every output on it depends "
                                f"on an input at the same instant. Break it with a block that has no direct "
                                f"feedthrough (e.g. a delay or a filter) on one of these connections")
    links = []
    step_before: dict[str, set[str]] = {}
    init_before: dict[str, set[str]] = {}
    for c in connections:
        target = interfaces[c.target[0]]
        through = feeds_through(target, c.target[1])
        if through:
            reason = f"{c.target[0]}.{', '.join(through)} depend(s) on {c.target[1]} at the same instant"
            links.append(Link(c, True, reason))
            step_before.setdefault(c.target[0], set()).add(c.source[0])
        else:
            links.append(Link(c, False, f"no output of {c.target[0]} depends on {c.target[1]} at the same instant"))
        if feeds_through(target, c.target[1], initial=True):
            init_before.setdefault(c.target[0], set()).add(c.source[0])
    names = list(interfaces)
    step_order = _order(names, step_before)
    if step_order is None:
        direct = [str(l.connection) for l in links if l.direct]
        raise ScheduleError("the direct-feedthrough connections need each component stepped after another "
                            f"in a circle ({'; '.join(direct)}); FMI 2 cannot read an output after setting an "
                            "input without a step, so one of them must be exchanged with a step of delay: "
                            "insert a block without feedthrough on one of them")
    init_order = _order(names, init_before)
    if init_order is None:
        raise ScheduleError("initial-unknown dependencies form a cycle between components")
    return Schedule(step_order=step_order, init_order=init_order, links=links)
