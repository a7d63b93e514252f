"""File names, columns and module names shared by the sweep modules."""
from __future__ import annotations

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


