"""The sweep's spec: grid axes, distributions, the plan of runs (drawn in the client)."""
from __future__ import annotations

import itertools
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fascdf.errors import UserError
from fascdf.tools.sweep.constants import DIST_KINDS


@dataclass(frozen=True)
class Axis:
    """One --grid variable and its values."""

    name: str
    values: tuple[Any, ...]
    text: str


@dataclass(frozen=True)
class Distribution:
    """One --dist variable: normal(mu, sigma), uniform(lo, hi), lognormal(mu, sigma), choice(a, b, ...)."""

    name: str
    kind: str
    args: tuple[Any, ...]
    text: str

    def draw(self, rng: Any) -> Any:
        if self.kind == "normal":
            return float(rng.normal(self.args[0], self.args[1]))
        if self.kind == "uniform":
            return float(rng.uniform(self.args[0], self.args[1]))
        if self.kind == "lognormal":
            return float(rng.lognormal(self.args[0], self.args[1]))
        return self.args[int(rng.integers(len(self.args)))]


@dataclass(frozen=True)
class Run:
    run_id: int
    values: dict[str, Any]        # swept variable -> value
    seed: int | None              # the sample's seed (Monte Carlo), None for a pure grid


def _number_or_text(token: str) -> Any:
    token = token.strip()
    if len(token) >= 2 and token[0] == token[-1] and token[0] in "'\"":
        return token[1:-1]
    try:
        value = float(token)
    except ValueError:
        return token
    if not math.isfinite(value):
        return token
    return value


def _check_name(name: str, option: str, text: str) -> str:
    from fascdf.sim.scenario import split_reference

    name = name.strip()
    split_reference(name, option, text)
    return name


def parse_grid(text: str) -> Axis:
    """NAME=START:STOP:COUNT (COUNT values, ends included) or NAME=A,B,C (a list)."""
    name, sep, spec = text.partition("=")
    if not sep or not name.strip() or not spec.strip():
        raise UserError("--grid", text, "must be component.variable=START:STOP:COUNT or component.variable=A,B,C",
                        'e.g. --grid "observer.alpha=1:4:13" or --grid "controller.r=10,12,15"')
    name = _check_name(name, "--grid", text)
    spec = spec.strip()
    if ":" in spec:
        parts = spec.split(":")
        try:
            if len(parts) != 3:
                raise ValueError
            start, stop = float(parts[0]), float(parts[1])
            count = int(parts[2])
        except ValueError:
            raise UserError("--grid", text, f"{spec!r} is not START:STOP:COUNT",
                            "e.g. 1:4:13 (13 values from 1 to 4, ends included)") from None
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise UserError("--grid", text, "START and STOP must be finite")
        if count < 1:
            raise UserError("--grid", text, f"COUNT must be >= 1, got {count}")
        import numpy as np

        values = tuple(float(v) for v in np.linspace(start, stop, count))
    else:
        tokens = [t for t in spec.split(",")]
        if any(not t.strip() for t in tokens):
            raise UserError("--grid", text, "empty value in the list", "write A,B,C without empty items")
        values = tuple(_number_or_text(t) for t in tokens)
    if len(set(map(repr, values))) != len(values):
        raise UserError("--grid", text, "a value appears twice", "give each value once")
    return Axis(name, values, text)


_DIST = re.compile(r"^\s*([a-z]+)\s*\((.*)\)\s*$", re.S)


def parse_dist(text: str) -> Distribution:
    """NAME=normal(mu,sigma) | uniform(lo,hi) | lognormal(mu,sigma) | choice(a,b,c)."""
    name, sep, spec = text.partition("=")
    fix = 'e.g. --dist "plant.mu0[1]=normal(1,0.2)"; kinds: normal(mu,sigma), uniform(lo,hi), ' \
          'lognormal(mu,sigma) (of the underlying normal), choice(a,b,c)'
    if not sep or not name.strip():
        raise UserError("--dist", text, "must be component.variable=KIND(ARGS)", fix)
    name = _check_name(name, "--dist", text)
    match = _DIST.match(spec)
    if not match or match.group(1) not in DIST_KINDS:
        raise UserError("--dist", text, f"{spec.strip()!r} is not a known distribution", fix)
    kind, inner = match.group(1), match.group(2)
    tokens = [t.strip() for t in inner.split(",")] if inner.strip() else []
    if kind == "choice":
        if not tokens or any(not t for t in tokens):
            raise UserError("--dist", text, "choice() needs at least one value and no empty items", fix)
        return Distribution(name, kind, tuple(_number_or_text(t) for t in tokens), text)
    try:
        if len(tokens) != 2:
            raise ValueError
        a, b = float(tokens[0]), float(tokens[1])
        if not (math.isfinite(a) and math.isfinite(b)):
            raise ValueError
    except ValueError:
        raise UserError("--dist", text, f"{kind}() takes two finite numbers", fix) from None
    if kind in ("normal", "lognormal") and b < 0:
        raise UserError("--dist", text, f"sigma must be >= 0, got {b}")
    if kind == "uniform" and not b > a:
        raise UserError("--dist", text, f"uniform(lo, hi) needs hi > lo, got {a}, {b}")
    return Distribution(name, kind, (a, b), text)


def sample_seeds(root_seed: int, n: int) -> list[int]:
    """One 63-bit seed per sample, from numpy SeedSequence(root).spawn(n): independent of scheduling."""
    import numpy as np

    children = np.random.SeedSequence(root_seed).spawn(n)
    return [int(child.generate_state(1, dtype=np.uint64)[0]) & ((1 << 63) - 1) for child in children]


def draw_sample(seed: int, dists: Iterable[Distribution]) -> dict[str, Any]:
    """The values of one sample: default_rng(seed), one draw per --dist, in the given order."""
    import numpy as np

    rng = np.random.default_rng(seed)
    return {d.name: d.draw(rng) for d in dists}


def plan_runs(grid: list[Axis], n_random: int = 0, root_seed: int | None = None,
              dists: list[Distribution] | None = None) -> list[Run]:
    """Every run of the sweep, in run_id order (a pure function of the spec)."""
    dists = dists or []
    points = [dict(zip([a.name for a in grid], combo)) for combo in itertools.product(*[a.values for a in grid])] \
        if grid else [{}]
    if not n_random:
        return [Run(i, point, None) for i, point in enumerate(points)]
    if root_seed is None:
        raise ValueError("a Monte-Carlo plan needs a root seed")
    seeds = sample_seeds(root_seed, n_random)
    samples = [draw_sample(seed, dists) for seed in seeds]
    runs = []
    for point in points:
        for seed, sample in zip(seeds, samples):
            runs.append(Run(len(runs), {**point, **sample}, seed))
    return runs


@dataclass
class SweepSpec:
    """What `fascdf sweep` was asked for (the CLI arguments, parsed)."""

    scenario: Path
    grid: list[Axis] = field(default_factory=list)
    n_random: int = 0
    seed: int | None = None
    dists: list[Distribution] = field(default_factory=list)
    overrides: dict[str, str] = field(default_factory=dict)   # --set
    swaps: dict[str, Path] = field(default_factory=dict)      # --swap
    stop_time: float | None = None
    step: float | None = None

    @property
    def swept(self) -> list[str]:
        return [a.name for a in self.grid] + [d.name for d in self.dists]


