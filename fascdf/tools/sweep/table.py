"""The table (runs.csv, runs.parquet) and the sidecar (sweep.json)."""
from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from fascdf.errors import UserError
from fascdf.files import atomic_write, atomic_writer
from fascdf.tools.sweep.constants import SIDECAR, TABLE
from fascdf.tools.sweep.plan import Run
from fascdf.tools.sweep.prepare import Prepared, _text_value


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

            buffer = io.StringIO()
            writer = csv.writer(buffer, lineterminator="\n")
            writer.writerow(columns)
            writer.writerows(keep or [])
            atomic_write(path, buffer.getvalue().encode())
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

    atomic_write(path, (json.dumps(document, indent=2) + "\n").encode())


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
    with atomic_writer(target) as handle:
        pq.write_table(pa.table(columns), handle)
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


