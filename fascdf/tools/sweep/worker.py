"""The worker side: FMU cache, stale-module guard, one run."""
from __future__ import annotations

import dataclasses
import hashlib
import os
import sys
import tempfile
import threading
import time as clock
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from fascdf.files import atomic_write
from fascdf.tools.sweep.constants import PROTECTED_MODULES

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
        atomic_write(target, data)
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
    from fascdf.sim.master import run_system
    from fascdf.sim.results import compute_indexes
    from fascdf.sim.system import assemble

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


def plugin_class() -> type:
    """The worker plugin class (made once, on first use)."""
    return __getattr__("FmuCachePlugin")


def __getattr__(name: str) -> Any:
    # The plugin class subclasses distributed's WorkerPlugin; it is created on first use so that
    # importing this module (the CLI parser does) does not import distributed.
    if name == "FmuCachePlugin":
        cls = _make_plugin_class()
        globals()[name] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


