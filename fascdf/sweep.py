"""Design sweeps and Monte-Carlo studies on Dask: `fascdf sweep` (and `fascdf sweep-plot`).

    fascdf sweep paper_sim_d2 --grid observer.alpha=1:4:13 --grid controller.r=5:20:16 --out results/sweep
    fascdf sweep paper_sim_d2 --random 200 --seed 1 --dist "plant.mu0[1]=normal(1,0.2)" --out results/mc

A sweep is a list of runs, each a set of parameter values: the Cartesian product of the
`--grid` axes (last axis fastest), and/or `--random N` samples of the `--dist`
distributions (with both, every grid point gets the same N samples: common random
numbers). Sample j draws its values, in the order the `--dist` options were given, from
`numpy.random.default_rng(seed_j)`, where seed_j comes from `SeedSequence(root).spawn(N)[j]`;
the values are drawn here, in the client, so they never depend on the scheduling.

Each run is a task on a dask.distributed cluster: by default a LocalCluster with one
single-threaded worker *process* per core (pythonfmu FMUs share one interpreter and
`sys.modules`, fmpy may change the working directory: never two runs in one process at
once), or an existing cluster (`--scheduler tcp://HOST:PORT`). The FMUs travel to the
workers by content: their bytes, keyed by SHA-256, are registered once as a worker plugin
(the scheduler hands it to every worker, including workers that join or restart later);
each worker writes them into a per-user cache folder, `<tmp>/fascdf-fmu-cache-<uid>/<sha256>.fmu`,
so a worker needs only the package installed. A task rebuilds the scenario with its
component FMU paths pointing into that cache (`dataclasses.replace`), assembles the
system with the run's overrides, runs it (`run_system`, no progress) and computes the
indexes; every exception inside the task becomes a plain string in an error row.

Results: DIR/runs.csv, one row per run, appended and flushed as runs complete (columns:
run_id, one per swept variable, seed, status, error, one per index, wall_time_s, worker),
DIR/runs.parquet at the end when pyarrow is importable, and DIR/sweep.json (the spec, the
FMU hashes, package versions, counts). `--resume` skips the runs already in the table
(by run_id) after checking that the spec equals the sidecar's.
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
import os
import re
import sys
import tempfile
import threading
import time as clock
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from fascdf.errors import UserError

SIDECAR_FORMAT = 1
TABLE = "runs.csv"
PARQUET = "runs.parquet"
SIDECAR = "sweep.json"
DIST_KINDS = ("normal", "uniform", "lognormal", "choice")
#: columns between the swept values and the indexes, and after the indexes
MIDDLE_COLUMNS = ("seed", "status", "error")
END_COLUMNS = ("wall_time_s", "worker")
#: top-level modules a worker needs itself: never purged, even if an FMU bundles them
PROTECTED_MODULES = frozenset({
    "fascdf", "pythonfmu", "numpy", "scipy", "fmpy", "dask", "distributed", "cloudpickle",
    "tornado", "msgpack", "psutil", "toolz", "tlz", "zict", "tblib", "yaml", "click",
    "sortedcontainers", "packaging", "jinja2", "lxml", "tqdm", "matplotlib", "pandas",
    "pyarrow", "attr", "attrs", "urllib3", "locket", "partd", "fsspec", "importlib_metadata",
})


# --------------------------------------------------------------------------------------
# The spec: grid axes, distributions, the plan of runs
# --------------------------------------------------------------------------------------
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
    from fascdf.scenario import split_reference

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


# --------------------------------------------------------------------------------------
# Preparation in the client: check everything, hash the FMUs, the sidecar's spec
# --------------------------------------------------------------------------------------
@dataclass
class Prepared:
    spec: SweepSpec
    scenario: Any                       # fascdf.scenario.Scenario, swaps applied
    fmu_hashes: dict[str, str]          # component -> sha256
    fmu_bytes: dict[str, bytes]         # sha256 -> FMU file
    index_keys: list[str]
    columns: list[str]
    runs: list[Run]
    sidecar_spec: dict[str, Any]
    warnings: list[str]
    stop_time: float
    step: float


def _text_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _json_value(value: Any) -> Any:
    return value if isinstance(value, (int, float, str, bool)) or value is None else str(value)


def prepare(spec: SweepSpec) -> Prepared:
    """Load and check the scenario and every swept variable and value. Raises UserError."""
    from fascdf.cli import resolve_scenario
    from fascdf.fmi import file_sha256
    from fascdf.scenario import load_scenario, split_reference
    from fascdf.system import SETTABLE, assemble, coerce_value

    if spec.n_random < 0:
        raise UserError("--random", str(spec.n_random), "must be >= 1")
    if spec.n_random and not spec.dists:
        raise UserError("--random", str(spec.n_random), "no --dist given",
                        'add e.g. --dist "plant.mu0[1]=normal(1,0.2)"')
    if spec.dists and not spec.n_random:
        raise UserError("--dist", spec.dists[0].text, "needs --random N (the number of samples)")
    if not spec.grid and not spec.n_random:
        raise UserError("fascdf sweep", "", "nothing to sweep",
                        'give --grid NAME=START:STOP:COUNT (or A,B,C) and/or --random N --dist "NAME=normal(mu,sigma)"')
    if spec.seed is not None and not spec.n_random:
        raise UserError("--seed", str(spec.seed), "needs --random N (the seed is for the Monte-Carlo samples)")
    seen: dict[str, str] = {}
    for option, name, text in [("--grid", a.name, a.text) for a in spec.grid] + \
                              [("--dist", d.name, d.text) for d in spec.dists]:
        if name in seen:
            raise UserError(option, text, f"{name} is swept twice (also {seen[name]})", "sweep each variable once")
        if name in spec.overrides:
            raise UserError(option, text, f"{name} is also fixed with --set", "drop the --set or the sweep")
        seen[name] = f"{option} {text}"
    path = resolve_scenario(str(spec.scenario))
    scenario = load_scenario(path)
    system = assemble(scenario, spec.overrides, spec.stop_time, spec.step, spec.swaps)
    interfaces = system.interfaces
    for option, name, text, values, numeric in \
            [("--grid", a.name, a.text, a.values, False) for a in spec.grid] + \
            [("--dist", d.name, d.text, d.args if d.kind == "choice" else (), d.kind != "choice") for d in spec.dists]:
        component, variable = split_reference(name, option, text)
        if component not in interfaces:
            raise UserError(option, text, f"unknown component {component!r}", f"use one of {', '.join(interfaces)}")
        var = interfaces[component].variables.get(variable)
        if var is None:
            raise UserError(option, text, f"{component} has no variable {variable!r}",
                            "see `fascdf explain` or the FMU's modelDescription.xml")
        if var.causality not in SETTABLE:
            raise UserError(option, text, f"{name} is an {var.causality}, it cannot be set",
                            "sweep parameters or inputs")
        if numeric and var.type != "Real":
            raise UserError(option, text, f"{name} is {var.type}; normal/uniform/lognormal need a Real variable",
                            "use choice(a,b,c) for other types")
        for value in values:
            coerce_value(var, value, option, text)
    runs = plan_runs(spec.grid, spec.n_random, spec.seed, spec.dists)
    hashes = {name: i.sha256 for name, i in interfaces.items()}
    blobs: dict[str, bytes] = {}
    for name, interface in interfaces.items():
        data = Path(interface.path).read_bytes()
        if hashlib.sha256(data).hexdigest() != interface.sha256:
            raise UserError(interface.path, "", "the FMU changed while the sweep was being prepared", "try again")
        blobs[interface.sha256] = data
    index_keys = list(system.scenario.indexes)
    for key in index_keys:
        if key in ("run_id", *MIDDLE_COLUMNS, *END_COLUMNS):
            raise UserError(path, f"indexes.{key}", f"{key!r} is a column of the sweep table", "rename the index")
    columns = ["run_id", *spec.swept, *MIDDLE_COLUMNS, *index_keys, *END_COLUMNS]
    sidecar_spec = {
        "scenario": system.scenario.name,
        "scenario_sha256": file_sha256(path),
        "set": dict(spec.overrides),
        "fmus": {name: {"file": Path(i.path).name, "sha256": i.sha256} for name, i in interfaces.items()},
        "start_time": system.start_time,
        "stop_time": system.stop_time,
        "step": system.step,
        "grid": {a.name: [_json_value(v) for v in a.values] for a in spec.grid},
        "random": {"samples": spec.n_random, "root_seed": spec.seed,
                   "dists": {d.name: d.text.partition("=")[2].strip() for d in spec.dists}} if spec.n_random else None,
        "runs": len(runs),
        "columns": columns,
    }
    return Prepared(spec, system.scenario, hashes, blobs, index_keys, columns, runs, sidecar_spec,
                    list(system.warnings), system.stop_time, system.step)


def package_versions() -> dict[str, str | None]:
    from importlib import metadata

    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for name in ("fascdf", "fmpy", "pythonfmu", "numpy", "scipy", "dask", "distributed"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


# --------------------------------------------------------------------------------------
# The worker side: FMU cache, stale-module guard, one run
# --------------------------------------------------------------------------------------
_RUN_LOCK = threading.Lock()      # one run at a time per process, even on a multi-threaded worker
_VERIFIED: set[str] = set()       # cache files whose hash this process has checked
_PURGE_NAMES: dict[str, tuple[str, ...]] = {}


_CACHE_DIR: list[Path] = []


def cache_dir() -> Path:
    """The per-user FMU cache: $FASCDF_FMU_CACHE, else <tmp>/fascdf-fmu-cache-<uid> (private, ours)."""
    configured = os.environ.get("FASCDF_FMU_CACHE")
    if configured:
        folder = Path(configured)
        folder.mkdir(parents=True, exist_ok=True)
        return folder
    if _CACHE_DIR:
        return _CACHE_DIR[0]
    uid = os.getuid() if hasattr(os, "getuid") else None
    folder = Path(tempfile.gettempdir()) / f"fascdf-fmu-cache-{uid if uid is not None else 'user'}"
    folder.mkdir(mode=0o700, exist_ok=True)
    if uid is not None and (folder.is_symlink() or folder.stat().st_uid != uid):
        folder = Path(tempfile.mkdtemp(prefix="fascdf-fmu-cache-"))   # someone else's: use a fresh one
    _CACHE_DIR.append(folder)
    return folder


def store_fmu(sha: str, data: bytes) -> Path:
    """Write an FMU into the cache under its SHA-256 (atomic; concurrent writers are harmless)."""
    if hashlib.sha256(data).hexdigest() != sha:
        raise ValueError(f"FMU bytes do not match their hash {sha[:12]}")
    target = cache_dir() / f"{sha}.fmu"
    if target.is_file() and sha in _VERIFIED:
        return target
    if not target.is_file() or hashlib.sha256(target.read_bytes()).hexdigest() != sha:
        fd, temporary = tempfile.mkstemp(prefix=f".{sha[:16]}.", suffix=".part", dir=target.parent)
        try:
            with os.fdopen(fd, "wb") as handle:
                handle.write(data)
            os.replace(temporary, target)
        except BaseException:
            Path(temporary).unlink(missing_ok=True)
            raise
    _VERIFIED.add(sha)
    return target


def cached_fmu(sha: str, plugin_name: str | None = None) -> Path:
    """The cached FMU file with this hash; fetched from the sweep's worker plugin if missing."""
    target = cache_dir() / f"{sha}.fmu"
    if sha in _VERIFIED and target.is_file():
        return target
    if target.is_file() and hashlib.sha256(target.read_bytes()).hexdigest() == sha:
        _VERIFIED.add(sha)
        return target
    data = None
    if plugin_name:
        try:
            from distributed import get_worker

            plugin = get_worker().plugins.get(plugin_name)
            data = getattr(plugin, "fmus", {}).get(sha)
        except Exception:
            data = None
    if data is None:
        raise RuntimeError(f"FMU {sha[:12]} is not in this worker's cache ({target.parent}) and the sweep's "
                           f"plugin {plugin_name} did not bring it")
    return store_fmu(sha, data)


def fmu_module_names(path: Path) -> tuple[str, ...]:
    """Top-level Python modules an FMU bundles: resources/slavemodule.txt and the resources/ entries."""
    with zipfile.ZipFile(path) as archive:
        names: list[str] = []
        for entry in archive.namelist():
            if not entry.startswith("resources/"):
                continue
            rest = entry[len("resources/"):]
            head, slash, _ = rest.partition("/")
            if slash and head and head.isidentifier():
                names.append(head)                      # a bundled package (folder)
            elif not slash and rest.endswith(".py") and rest[:-3].isidentifier():
                names.append(rest[:-3])                 # a bundled module (the slave script)
        try:
            slave = archive.read("resources/slavemodule.txt").decode("utf-8", "replace").strip().splitlines()
            if slave and slave[0].strip().isidentifier():
                names.append(slave[0].strip())
        except KeyError:
            pass
    return tuple(dict.fromkeys(names))


def purge_modules(names: Iterable[str]) -> list[str]:
    """Drop these top-level modules and their submodules from sys.modules (never PROTECTED ones or
    the standard library), so the next FMU instantiation imports its own bundled code."""
    import importlib

    stdlib = getattr(sys, "stdlib_module_names", frozenset())
    targets = {n for n in names if n not in PROTECTED_MODULES and n not in stdlib}
    purged = [m for m in list(sys.modules) if m.split(".", 1)[0] in targets]
    for module in purged:
        sys.modules.pop(module, None)
    importlib.invalidate_caches()
    return purged


def _fmu_purge_names(sha: str, path: Path) -> tuple[str, ...]:
    if sha not in _PURGE_NAMES:
        _PURGE_NAMES[sha] = fmu_module_names(path)
    return _PURGE_NAMES[sha]


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except Exception:
        return f"pid {os.getpid()}"


_EXIT_GUARD: list[Any] = []


def _install_exit_guard() -> None:
    """End a dask worker process before the C exit handlers run.

    A pythonfmu 0.7 library still loaded at exit (the first ones a process loads stay loaded,
    and the master keeps every instance that returned fmi2Fatal) frees its interpreter state
    twice: its static destructor runs from exit(), then its library destructor
    (finalizePythonInterpreter) touches the freed block, which corrupts the heap ("free():
    corrupted unsorted chunks" when the worker closes). The guard is the last Python atexit
    handler to be registered, so it runs first: it flushes logging and the standard streams
    and calls os._exit(0). Installed only inside a dask worker, never in the client.
    """
    if _EXIT_GUARD or os.environ.get("FASCDF_SWEEP_NO_EXIT_GUARD"):
        return
    try:
        from distributed import get_worker

        get_worker()
    except Exception:
        return
    import atexit

    def guard() -> None:
        import logging

        try:
            logging.shutdown()
        except Exception:
            pass
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:
                pass
        os._exit(0)

    atexit.register(guard)
    _EXIT_GUARD.append(guard)


def run_task(task: dict[str, Any]) -> dict[str, Any]:
    """One run on a worker. Never raises: every failure is a plain-string error in the row."""
    from fascdf.master import run_system
    from fascdf.results import compute_indexes
    from fascdf.system import assemble

    t0 = clock.perf_counter()
    row: dict[str, Any] = {"run_id": task["run_id"], "status": "error", "error": "", "indexes": {}}
    with _RUN_LOCK:
        _install_exit_guard()
        cwd = os.getcwd()
        path_before = list(sys.path)
        try:
            paths = {name: cached_fmu(sha, task.get("plugin")) for name, sha in task["fmus"].items()}
            scenario = task["scenario"]
            components = {name: dataclasses.replace(c, fmu=paths[name]) for name, c in scenario.components.items()}
            scenario = dataclasses.replace(scenario, components=components)
            overrides = {**task["overrides"], **task["values"]}
            system = assemble(scenario, overrides, task["stop_time"], task["step"])
            if task.get("purge", True):
                names: list[str] = []
                for name, sha in task["fmus"].items():
                    names.extend(_fmu_purge_names(sha, paths[name]))
                purge_modules(names)
            result = run_system(system)
            if result.completed:
                row["indexes"] = compute_indexes(system, result)
                row["status"] = "ok"
            else:
                row["error"] = str(result.error)
        except BaseException as error:  # noqa: BLE001 - the row carries it; nothing may escape unpickled
            if isinstance(error, KeyboardInterrupt):
                row["error"] = "interrupted"
            else:
                row["error"] = f"{type(error).__name__}: {error}"
        finally:
            try:
                os.chdir(cwd)
            except OSError:
                pass
            added = [p for p in sys.path if p not in path_before]  # pythonfmu inserts resources/ dirs
            if added:
                sys.path[:] = [p for p in sys.path if p not in added]
                for p in added:
                    sys.path_importer_cache.pop(p, None)
    row["error"] = " ".join(str(row["error"]).split())[:2000]
    row["wall_time_s"] = clock.perf_counter() - t0
    row["worker"] = _worker_address()
    return row


def _make_plugin_class() -> type:
    from distributed.diagnostics.plugin import WorkerPlugin

    class FmuCachePlugin(WorkerPlugin):
        """Carries a sweep's FMUs (sha256 -> bytes) to every worker, present and future."""

        def __init__(self, fmus: dict[str, bytes], ignore_sigint: bool = False) -> None:
            self.fmus = fmus
            self.ignore_sigint = ignore_sigint

        def setup(self, worker: Any) -> None:
            if self.ignore_sigint:
                # local workers share the terminal's process group: Ctrl-C is the client's to
                # handle (stop, keep the table, --resume later), not a crash of every worker
                import signal

                try:
                    signal.signal(signal.SIGINT, signal.SIG_IGN)
                except ValueError:
                    pass
            for sha, data in self.fmus.items():
                store_fmu(sha, data)

    FmuCachePlugin.__module__ = __name__
    FmuCachePlugin.__qualname__ = "FmuCachePlugin"
    return FmuCachePlugin


def __getattr__(name: str) -> Any:
    # The plugin class subclasses distributed's WorkerPlugin; it is created on first use so that
    # importing this module (the CLI parser does) does not import distributed.
    if name == "FmuCachePlugin":
        cls = _make_plugin_class()
        globals()[name] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --------------------------------------------------------------------------------------
# The table and the sidecar
# --------------------------------------------------------------------------------------
def table_row(columns: list[str], run: Run, result: dict[str, Any]) -> list[str]:
    indexes = result.get("indexes") or {}
    cells: dict[str, Any] = {"run_id": run.run_id, "seed": run.seed, "status": result.get("status", "error"),
                             "error": result.get("error", ""), "wall_time_s": result.get("wall_time_s"),
                             "worker": result.get("worker", "")}
    cells.update(run.values)
    cells.update(indexes)
    return [_text_value(cells.get(c)) for c in columns]


class TableWriter:
    """runs.csv: header first, then one row per completed run, appended and flushed."""

    def __init__(self, path: Path, columns: list[str], keep: list[list[str]] | None = None) -> None:
        self.path = path
        if keep is not None or not path.is_file():
            from fascdf.results import atomic_write_bytes

            buffer = io.StringIO()
            writer = csv.writer(buffer, lineterminator="\n")
            writer.writerow(columns)
            writer.writerows(keep or [])
            atomic_write_bytes(path, buffer.getvalue().encode())
        self.handle = open(path, "a", newline="", encoding="utf-8")
        self.writer = csv.writer(self.handle, lineterminator="\n")

    def write(self, row: list[str]) -> None:
        self.writer.writerow(row)
        self.handle.flush()

    def close(self) -> None:
        self.handle.close()


def read_table(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and complete rows of a runs.csv (a partial last line, from a kill, is dropped)."""
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return [], []
    header = rows[0]
    return header, [r for r in rows[1:] if len(r) == len(header)]


def write_sidecar(path: Path, document: dict[str, Any]) -> None:
    from fascdf.results import atomic_write_bytes

    atomic_write_bytes(path, (json.dumps(document, indent=2) + "\n").encode())


def write_parquet(table: Path, target: Path) -> bool:
    """runs.parquet from runs.csv (sorted by run_id) if pyarrow is importable; False otherwise."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    header, rows = read_table(table)
    rows.sort(key=lambda r: int(r[0]))
    columns: dict[str, Any] = {}
    for i, name in enumerate(header):
        cells = [r[i] for r in rows]
        if name in ("run_id", "seed"):
            columns[name] = pa.array([int(c) if c else None for c in cells], type=pa.int64())
            continue
        if name in ("status", "error", "worker"):
            columns[name] = pa.array(cells, type=pa.string())
            continue
        try:
            columns[name] = pa.array([float(c) if c else None for c in cells], type=pa.float64())
        except ValueError:
            columns[name] = pa.array(cells, type=pa.string())
    fd, temporary = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    os.close(fd)
    try:
        pq.write_table(pa.table(columns), temporary)
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return True


def _spec_differences(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    keys = sorted(set(a) | set(b))
    return [k for k in keys if json.dumps(a.get(k), sort_keys=True) != json.dumps(b.get(k), sort_keys=True)]


def _load_previous(out: Path, prepared: Prepared, retry_failed: bool) -> tuple[dict[int, str], list[list[str]]]:
    """For --resume: run_id -> status of the rows kept, and those rows. Raises UserError on a mismatch."""
    sidecar, table = out / SIDECAR, out / TABLE
    if not table.is_file():
        return {}, []
    if not sidecar.is_file():
        raise UserError(out, SIDECAR, "missing, so the runs in runs.csv cannot be matched to this sweep",
                        "start a new sweep with another --out")
    try:
        previous = json.loads(sidecar.read_text())
    except json.JSONDecodeError as error:
        raise UserError(sidecar, "", f"not valid JSON ({error})", "start a new sweep with another --out") from None
    differences = _spec_differences(previous.get("spec", {}), prepared.sidecar_spec)
    if differences:
        raise UserError(sidecar, "spec", f"this sweep differs from the one in {out} in: {', '.join(differences)}",
                        "give the same scenario, FMUs, --set, --grid, --random/--seed/--dist, --stop-time and --step, "
                        "or choose another --out")
    header, rows = read_table(table)
    if header != prepared.columns:
        raise UserError(table, "header", "the columns differ from this sweep's", "choose another --out")
    done: dict[int, str] = {}
    kept: list[list[str]] = []
    status_at = header.index("status")
    for row in rows:
        try:
            run_id = int(row[0])
        except ValueError:
            continue
        if run_id in done or not 0 <= run_id < len(prepared.runs):
            continue
        if retry_failed and row[status_at] != "ok":
            continue
        done[run_id] = row[status_at]
        kept.append(row)
    return done, kept


# --------------------------------------------------------------------------------------
# The client: cluster, submission, collection
# --------------------------------------------------------------------------------------
@dataclass
class SweepSummary:
    out: Path
    total: int
    skipped: int          # already in the table (--resume)
    ok: int
    failed: int
    interrupted: bool     # Ctrl-C
    wall_time: float
    workers: list[str]
    lost: int = 0         # cancelled by the cluster: not in the table, --resume runs them


LOCAL_CONFIG = {
    # a worker that dies running a task fails that task at once (KilledWorker) ...
    "distributed.scheduler.allowed-failures": 0,
    # ... and only that task: one task at a time per single-threaded worker, none queued beside it
    "distributed.scheduler.worker-saturation": 1.0,
}


@contextlib.contextmanager
def _connect(scheduler: str | None, workers: int | None, quiet: bool):
    import logging

    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            if Path(scheduler).is_file():
                client = Client(scheduler_file=scheduler, timeout="15s")
            else:
                client = Client(scheduler, timeout="15s")
        except (OSError, TimeoutError, ValueError) as error:
            raise UserError("--scheduler", scheduler, f"cannot connect ({type(error).__name__}: {error})",
                            "start one with `dask scheduler` and give its tcp://HOST:PORT "
                            "(or its --scheduler-file)") from None
        try:
            try:
                client.wait_for_workers(1, timeout=60)
            except (TimeoutError, OSError):
                raise UserError("--scheduler", scheduler, "no worker joined within 60 s",
                                "start workers with `dask worker SCHEDULER --nthreads 1 --nworkers N`") from None
            yield client, None
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    with dask.config.set(LOCAL_CONFIG):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               scheduler_port=0, dashboard_address="127.0.0.1:0",  # the HTTP server: ephemeral
                               scheduler_kwargs={"dashboard": False},
                               silence_logs=logging.CRITICAL if quiet else logging.ERROR)
    try:
        client = Client(cluster)
        try:
            yield client, cluster
        finally:
            client.close()
    finally:
        cluster.close()


def _worker_versions(client: Any, scheduler: str | None) -> dict[str, dict[str, str | None]]:
    """Package versions on every worker; a worker that cannot import fascdf is bad input."""
    try:
        return client.run(package_versions)
    except Exception as error:
        raise UserError("--scheduler" if scheduler else "local cluster", scheduler or "",
                        f"a worker cannot run fascdf ({type(error).__name__}: {error})",
                        "install the same fascdf (and fmpy, numpy, scipy) on every worker") from None


def _version_warnings(versions: dict[str, dict[str, str | None]]) -> list[str]:
    mine = package_versions()
    warnings = []
    for address, theirs in sorted(versions.items()):
        differ = [k for k in ("fascdf", "fmpy", "numpy", "scipy", "distributed") if theirs.get(k) != mine.get(k)]
        if differ:
            warnings.append(f"worker {address} has other versions than this client: "
                            + ", ".join(f"{k} {theirs.get(k)} (here {mine.get(k)})" for k in differ))
    return warnings


def _cluster_warnings(client: Any) -> list[str]:
    warnings = []
    try:
        info = client.scheduler_info(n_workers=-1)
    except TypeError:
        info = client.scheduler_info()
    for address, worker in sorted(info.get("workers", {}).items()):
        if worker.get("nthreads", 1) > 1:
            warnings.append(f"worker {address} has {worker['nthreads']} threads: its runs are serialised "
                            "(pythonfmu FMUs must not run concurrently in one process); "
                            "start workers with --nthreads 1 --nworkers N")
    try:
        allowed, saturation = client.run_on_scheduler(
            lambda dask_scheduler: (dask_scheduler.allowed_failures, dask_scheduler.WORKER_SATURATION))
        fix = ("start it with DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=0 "
               "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION=1.0 (docs/sweeps.md)")
        if allowed > 0:
            warnings.append(f"the scheduler has allowed-failures={allowed}: a run that kills its worker is tried "
                            f"on up to {allowed} more worker(s) (killing them too) before it becomes an error row; "
                            + fix)
        if saturation != 1.0:
            warnings.append(f"the scheduler has worker-saturation={saturation}: when a run kills its worker, a run "
                            "queued on the same worker can be blamed too; " + fix)
    except Exception:
        pass
    return warnings


class _Progress:
    def __init__(self, total: int, done: int, failed: int, quiet: bool) -> None:
        self.bar = None
        self.failed = failed
        self.done = done
        self.total = total
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="run", dynamic_ncols=True, file=sys.stderr,
                            desc="sweep")
            self._postfix()

    def _postfix(self, refresh: bool = True) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(f"done {self.done}, failed {self.failed}, remaining {self.total - self.done}",
                                     refresh=refresh)

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if self.bar is not None:
            self._postfix(refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_sweep(spec: SweepSpec, out: Path, *, workers: int | None = None, scheduler: str | None = None,
              resume: bool = False, retry_failed: bool = False, quiet: bool = True,
              purge: bool = True) -> SweepSummary:
    """Run (or resume) a sweep into `out`. Raises UserError for bad input.

    purge=False disables the stale-module guard (for the test that shows the trap).
    """
    if workers is not None and workers < 1:
        raise UserError("--workers", str(workers), "must be >= 1")
    if workers is not None and scheduler:
        raise UserError("--workers", str(workers), "the cluster given with --scheduler has its own workers",
                        "drop --workers, or start more with `dask worker`")
    if retry_failed and not resume:
        raise UserError("--retry-failed", "", "only with --resume")
    out = Path(out)
    previous_sidecar = None
    if resume and spec.n_random and spec.seed is None and (out / SIDECAR).is_file():
        try:
            previous_sidecar = json.loads((out / SIDECAR).read_text())
            spec.seed = (previous_sidecar.get("spec", {}).get("random") or {}).get("root_seed")
        except (json.JSONDecodeError, AttributeError):
            pass
    if spec.n_random and spec.seed is None:
        import numpy as np

        spec.seed = int(np.random.SeedSequence().entropy) & ((1 << 63) - 1)
        if not quiet:
            print(f"root seed {spec.seed} (give --seed {spec.seed} to repeat this sweep)", file=sys.stderr)
    prepared = prepare(spec)
    if not quiet:
        for warning in prepared.warnings:
            print(f"warning: {warning}", file=sys.stderr)
    if (out / TABLE).exists() and not resume:
        raise UserError("--out", str(out), "already holds a sweep (runs.csv)",
                        "add --resume to continue it, or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    done, kept = _load_previous(out, prepared, retry_failed) if resume else ({}, [])
    pending = [run for run in prepared.runs if run.run_id not in done]
    if not quiet:
        where = f"the cluster at {scheduler}" if scheduler else \
            f"{workers or os.cpu_count() or 1} local worker process(es)"
        already = f" ({len(done)} already in the table)" if done else ""
        print(f"sweep of {prepared.sidecar_spec['scenario']}: {len(prepared.runs)} runs{already}, "
              f"{prepared.stop_time - prepared.sidecar_spec['start_time']:g} s of {prepared.step:g} s steps each, "
              f"on {where}, into {out}", file=sys.stderr, flush=True)
    sidecar = {
        "format": SIDECAR_FORMAT,
        "spec": prepared.sidecar_spec,
        "versions": package_versions(),
        "command": sys.argv[1:] if Path(sys.argv[0]).name in ("fascdf", "__main__.py") else None,
        "started": clock.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "finished": None,
        "state": "running",
        "counts": None,
        "cluster": None,
    }
    ok = failed = lost = 0
    interrupted = False
    t0 = clock.perf_counter()
    worker_list: list[str] = []
    writer = progress = None
    try:
        with contextlib.ExitStack() as stack:
            client = cluster = None
            if pending:   # connect and check the workers before any file is written
                client, cluster = stack.enter_context(_connect(scheduler, workers, quiet))
                info = client.scheduler_info(n_workers=-1)
                worker_list = sorted(info["workers"])
                versions = _worker_versions(client, scheduler)
                sidecar["cluster"] = {"scheduler": scheduler or "local", "address": info.get("address"),
                                      "workers": worker_list, "worker_versions": versions}
                if not quiet:
                    for warning in _version_warnings(versions) + (_cluster_warnings(client) if scheduler else []):
                        print(f"warning: {warning}", file=sys.stderr)
            writer = TableWriter(out / TABLE, prepared.columns, keep=kept if resume else None)
            write_sidecar(out / SIDECAR, sidecar)
            progress = _Progress(len(prepared.runs), len(done), sum(1 for v in done.values() if v != "ok"), quiet)
            if pending:
                ok, failed, lost, interrupted = _execute(client, prepared, pending, writer, progress, purge,
                                                         local=cluster is not None)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if writer is not None:
            writer.close()
        if progress is not None:
            progress.close()
    if writer is None:   # interrupted while the cluster started: nothing was written
        return SweepSummary(out, len(prepared.runs), len(done), 0, 0, True, clock.perf_counter() - t0, [], 0)
    wall = clock.perf_counter() - t0
    _, rows = read_table(out / TABLE)
    status_at = prepared.columns.index("status")
    counts = {"runs": len(prepared.runs), "in_table": len(rows),
              "ok": sum(1 for r in rows if r[status_at] == "ok"),
              "error": sum(1 for r in rows if r[status_at] != "ok")}
    sidecar.update(finished=clock.strftime("%Y-%m-%dT%H:%M:%S%z"), counts=counts,
                   state="interrupted" if interrupted else "incomplete" if lost else "complete")
    write_sidecar(out / SIDECAR, sidecar)
    if not interrupted and not lost:
        write_parquet(out / TABLE, out / PARQUET)
    return SweepSummary(out, len(prepared.runs), len(done), ok, failed, interrupted, wall, worker_list, lost)


def _execute(client: Any, prepared: Prepared, pending: list[Run], writer: TableWriter,
             progress: _Progress, purge: bool = True, local: bool = False) -> tuple[int, int, int, bool]:
    from concurrent.futures import CancelledError

    from distributed import KilledWorker, as_completed

    plugin_name = f"fascdf-fmus-{uuid.uuid4().hex[:12]}"
    plugin = __getattr__("FmuCachePlugin")(prepared.fmu_bytes, ignore_sigint=local)
    client.register_plugin(plugin, name=plugin_name)
    token = uuid.uuid4().hex[:8]
    common = {"scenario": prepared.scenario, "fmus": prepared.fmu_hashes, "overrides": dict(prepared.spec.overrides),
              "stop_time": prepared.spec.stop_time, "step": prepared.spec.step, "plugin": plugin_name,
              "purge": purge}
    runs: dict[str, Run] = {}
    futures = []
    for run in pending:
        key = f"fascdf-run-{token}-{run.run_id}"
        task = {**common, "run_id": run.run_id, "values": run.values, "seed": run.seed}
        futures.append(client.submit(run_task, task, key=key, pure=False, retries=0))
        runs[key] = run
    ok = failed = lost = 0
    try:
        for future in as_completed(futures):
            run = runs.pop(future.key)
            try:
                if future.status == "cancelled":
                    raise CancelledError
                result = future.result()
            except CancelledError:   # not a failure of the run (a lost scheduler, a shutdown):
                lost += 1            # no row, so --resume runs it again
                continue
            except KilledWorker as error:
                address = ""
                try:
                    address = error.last_worker.address
                except Exception:
                    pass
                result = {"status": "error", "worker": address,
                          "error": f"KilledWorker: the worker process died during this run (last worker {address})"}
            except Exception as error:  # a task that could not even start, a lost connection, ...
                result = {"status": "error", "error": " ".join(f"{type(error).__name__}: {error}".split())[:2000]}
            finally:
                future.release()
            writer.write(table_row(prepared.columns, run, result))
            good = result.get("status") == "ok"
            ok += good
            failed += not good
            progress.update(good)
    except KeyboardInterrupt:
        client.cancel(futures)
        return ok, failed, lost, True
    finally:
        try:
            client.unregister_worker_plugin(plugin_name)
        except Exception:
            pass
    if lost:
        print(f"warning: {lost} run(s) were cancelled by the cluster and are not in the table; "
              "run the same command with --resume to run them", file=sys.stderr)
    return ok, failed, lost, False


# --------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------
def spec_from_args(args: argparse.Namespace) -> SweepSpec:
    from fascdf.system import parse_overrides, parse_swaps

    return SweepSpec(scenario=Path(args.scenario), grid=[parse_grid(g) for g in args.grid or []],
                     n_random=args.random or 0, seed=args.seed, dists=[parse_dist(d) for d in args.dist or []],
                     overrides=parse_overrides(args.set or []), swaps=parse_swaps(args.swap or []),
                     stop_time=args.stop_time, step=args.step)


def command_sweep(args: argparse.Namespace) -> int:
    spec = spec_from_args(args)
    if args.random is not None and args.random < 1:
        raise UserError("--random", str(args.random), "must be >= 1")
    out = Path(args.out) if args.out else Path("results") / f"{Path(args.scenario).stem}_sweep"
    summary = run_sweep(spec, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                        retry_failed=args.retry_failed, quiet=args.quiet)
    if summary.interrupted:
        print(f"interrupted: {summary.skipped + summary.ok + summary.failed} of {summary.total} runs are in "
              f"{out / TABLE}; run the same command with --resume to continue", file=sys.stderr)
        return 130
    if summary.lost:
        print(f"incomplete: {summary.lost} of {summary.total} runs are missing from {out / TABLE}; "
              "run the same command with --resume to run them", file=sys.stderr)
        return 1
    if not args.quiet:
        skipped = f", {summary.skipped} already done" if summary.skipped else ""
        print(f"{summary.total} runs{skipped}: {summary.ok} ok, {summary.failed} failed in this session, "
              f"{summary.wall_time:.1f} s; table {out / TABLE}")
    return 1 if summary.failed else 0


def command_sweep_plot(args: argparse.Namespace) -> int:
    from fascdf.sweep_plot import plot_sweep

    written = plot_sweep(Path(args.table), Path(args.out) if args.out else None, quiet=args.quiet)
    if not args.quiet:
        for path in written:
            print(f"wrote {path}")
    return 0


def add_sweep_commands(subparsers: Any) -> None:
    """Add `sweep` and `sweep-plot` to fascdf's subparsers (cli.parser() calls this)."""
    p = subparsers.add_parser("sweep", help="design sweep / Monte Carlo over parameters on Dask",
                              description="Run a scenario many times with swept parameters on a dask cluster; "
                                          "one row per run in DIR/runs.csv (docs/sweeps.md).")
    p.add_argument("scenario", help="scenario file, or a name in scenarios/")
    p.add_argument("--grid", action="append", metavar="COMPONENT.VARIABLE=START:STOP:COUNT|A,B,C",
                   help="a grid axis (repeat for a Cartesian product)")
    p.add_argument("--random", type=int, default=None, metavar="N", help="N Monte-Carlo samples of the --dist values")
    p.add_argument("--seed", type=int, default=None, metavar="S", help="root seed of the Monte-Carlo samples")
    p.add_argument("--dist", action="append", metavar='"COMPONENT.VARIABLE=normal(mu,sigma)"',
                   help="normal(mu,sigma), uniform(lo,hi), lognormal(mu,sigma), choice(a,b,c)")
    p.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                   help="override a parameter in every run")
    p.add_argument("--swap", action="append", metavar="COMPONENT=PATH.fmu", help="replace a component's FMU")
    p.add_argument("--stop-time", type=float, default=None)
    p.add_argument("--step", type=float, default=None)
    p.add_argument("--out", default=None, help="results folder (default results/<scenario>_sweep/)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on an existing dask cluster (address or scheduler file)")
    p.add_argument("--resume", action="store_true", help="skip the runs already in DIR/runs.csv")
    p.add_argument("--retry-failed", action="store_true", help="with --resume: run the error rows again")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.set_defaults(func=command_sweep)
    q = subparsers.add_parser("sweep-plot", help="trade-off figures of a sweep table",
                              description="Heatmaps of each index over a 2-D grid and the Pareto front of "
                                          "rmse_beta against G_u.")
    q.add_argument("table", help="a runs.csv written by `fascdf sweep` (or its folder)")
    q.add_argument("--out", default=None, help="figures folder (default: figures/ beside the table)")
    q.add_argument("--quiet", action="store_true")
    q.set_defaults(func=command_sweep_plot)
