"""The client: cluster, submission, collection."""
from __future__ import annotations

import contextlib
import json
import os
import sys
import time as clock
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fascdf.errors import UserError
from fascdf.tools.sweep.constants import PARQUET, SIDECAR, SIDECAR_FORMAT, TABLE
from fascdf.tools.sweep.plan import Run, SweepSpec
from fascdf.tools.sweep.prepare import Prepared, package_versions, prepare
from fascdf.tools.sweep.table import (
    TableWriter,
    _load_previous,
    read_table,
    table_row,
    write_parquet,
    write_sidecar,
)
from fascdf.tools.sweep.worker import plugin_class, run_task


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
def _connect(scheduler: str | None, workers: int | None):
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
                               # CRITICAL, quiet or not: a run's failure is its row, and what the
                               # worker processes log at ERROR is the shutdown (after Ctrl-C on a loaded
                               # machine, a heartbeat to the scheduler that closed first, with a traceback)
                               silence_logs=logging.CRITICAL)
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


def _confirm(prepared: Prepared, pending: list[Run], workers: int, quiet: bool, yes: bool) -> None:
    """Say what the sweep will cost (a timed probe run), and ask before a big one when interactive."""
    from fascdf.tools.sweep.estimate import ASK_ABOVE_RUNS, probe

    interactive = sys.stdin.isatty() and sys.stderr.isatty() and not yes
    if not pending or (quiet and not (interactive and len(pending) > 1)):
        return
    estimate = probe(prepared.system, len(pending), workers)
    if not quiet or estimate.needs_asking():
        print(estimate.line(), file=sys.stderr, flush=True)
    if interactive and estimate.needs_asking():
        try:
            answer = input("start it? [y/N] ").strip().lower()
        except EOFError:
            answer = ""
        if answer not in ("y", "yes"):
            raise UserError("fascdf sweep", "--yes", f"not started ({len(pending)} runs, {estimate.line()[10:]})",
                            f"answer y, or add --yes to start a sweep estimated over an hour or of more than "
                            f"{ASK_ABOVE_RUNS} runs without asking")


def run_sweep(spec: SweepSpec, out: Path, *, workers: int | None = None, scheduler: str | None = None,
              resume: bool = False, retry_failed: bool = False, quiet: bool = True,
              purge: bool = True, yes: bool = True) -> SweepSummary:
    """Run (or resume) a sweep into `out`. Raises UserError for bad input.

    yes=False: on a terminal, a sweep estimated over an hour asks before it starts.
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
    done, kept = _load_previous(out, prepared, retry_failed) if resume else ({}, [])
    pending = [run for run in prepared.runs if run.run_id not in done]
    if not quiet:
        where = f"the cluster at {scheduler}" if scheduler else \
            f"{workers or os.cpu_count() or 1} local worker process(es)"
        already = f" ({len(done)} already in the table)" if done else ""
        print(f"sweep of {prepared.sidecar_spec['scenario']}: {len(prepared.runs)} runs{already}, "
              f"{prepared.stop_time - prepared.sidecar_spec['start_time']:g} s of {prepared.step:g} s steps each, "
              f"on {where}, into {out}", file=sys.stderr, flush=True)
    _confirm(prepared, pending, workers or os.cpu_count() or 1, quiet, yes)
    out.mkdir(parents=True, exist_ok=True)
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
                client, cluster = stack.enter_context(_connect(scheduler, workers))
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
                if interrupted:   # the cluster shuts down with work cancelled: its complaints are ours
                    _silence_dask()
    except KeyboardInterrupt:
        interrupted = True
        _silence_dask()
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


def _silence_dask() -> None:
    """After Ctrl-C the scheduler and client close with tasks cancelled midway; what dask logs
    about that (closed comms, lost data) is no news to the user, who asked for it."""
    import logging

    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


#: runs submitted ahead per worker: enough to keep every worker busy, few enough that Ctrl-C
#: (or the end) has little to cancel, whatever the number of runs (10^6 submitted at once took
#: minutes, and Ctrl-C then as long)
IN_FLIGHT_PER_WORKER = 4


def _execute(client: Any, prepared: Prepared, pending: list[Run], writer: TableWriter,
             progress: _Progress, purge: bool = True, local: bool = False) -> tuple[int, int, int, bool]:
    import itertools
    from concurrent.futures import CancelledError

    from distributed import KilledWorker, as_completed

    plugin_name = f"fascdf-fmus-{uuid.uuid4().hex[:12]}"
    plugin = plugin_class()(prepared.fmu_bytes, ignore_sigint=local)
    client.register_plugin(plugin, name=plugin_name)
    token = uuid.uuid4().hex[:8]
    common = {"scenario": prepared.scenario, "fmus": prepared.fmu_hashes, "overrides": dict(prepared.spec.overrides),
              "stop_time": prepared.spec.stop_time, "step": prepared.spec.step, "plugin": plugin_name,
              "purge": purge}
    runs: dict[str, Run] = {}
    in_flight: dict[str, Any] = {}
    waiting = iter(pending)
    completed = as_completed()
    threads = sum(client.nthreads().values()) or 1

    def submit(count: int) -> None:
        for run in itertools.islice(waiting, count):
            key = f"fascdf-run-{token}-{run.run_id}"
            task = {**common, "run_id": run.run_id, "values": run.values, "seed": run.seed}
            future = client.submit(run_task, task, key=key, pure=False, retries=0)
            runs[key], in_flight[key] = run, future
            completed.add(future)

    ok = failed = lost = 0
    try:
        submit(IN_FLIGHT_PER_WORKER * threads)
        for future in completed:
            run = runs.pop(future.key)
            in_flight.pop(future.key, None)
            submit(1)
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
        try:
            client.cancel(list(in_flight.values()))
        except Exception:  # noqa: BLE001 (stopping either way: what runs is cancelled by the shutdown)
            pass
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


