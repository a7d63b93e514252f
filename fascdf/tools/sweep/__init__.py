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
