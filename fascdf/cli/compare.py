"""`fascdf compare A B`: the indexes of two runs side by side, as Section 5.2 compares the cases.

Refuses a run that did not complete unless --incomplete is given; then it shows that run's
partial indexes (over the steps it did, `run.partial_indexes` in its metrics.json) and marks
them with the time the run reached; warns when the runs differ in start, stop or step
(the indexes are then not like for like) and names the parameters and FMUs that differ.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from fascdf.errors import UserError


def _differences(a: dict[str, Any], b: dict[str, Any]) -> tuple[list[str], list[str]]:
    """(warnings: start, stop, step, record interval; notes: scenario, parameters, FMUs)."""
    warnings = []
    for key, label, unit in (("start_time", "start time", " s"), ("reached", "end time reached", " s"),
                             ("step", "step", " s"), ("record_interval", "record interval", "")):
        if a.get(key) != b.get(key):
            warnings.append(f"the runs differ in {label} ({a.get(key):g}{unit} vs {b.get(key):g}{unit}): "
                            "the indexes are not over the same samples")
    notes = []
    if a.get("scenario") != b.get("scenario"):
        notes.append(f"scenarios: {a.get('scenario')} vs {b.get('scenario')}")
    pa, pb = a.get("parameters") or {}, b.get("parameters") or {}
    changed = [f"{c}.{k} {pa.get(c, {}).get(k, '-')} vs {pb.get(c, {}).get(k, '-')}"
               for c in sorted(set(pa) | set(pb)) for k in sorted(set(pa.get(c, {})) | set(pb.get(c, {})))
               if pa.get(c, {}).get(k) != pb.get(c, {}).get(k)]
    if changed:
        notes.append("parameters: " + ", ".join(changed))
    fa, fb = a.get("fmus") or {}, b.get("fmus") or {}
    other_fmus = [name for name in sorted(set(fa) | set(fb))
                  if (fa.get(name) or {}).get("sha256") != (fb.get(name) or {}).get("sha256")]
    if other_fmus:
        notes.append("different FMUs (SHA-256): " + ", ".join(other_fmus))
    return warnings, notes


def command_compare(args: argparse.Namespace) -> int:
    from fascdf.sim.results import read_metrics

    documents = [read_metrics(Path(folder)) for folder in (args.dir_a, args.dir_b)]
    labels = []
    for folder, document in zip((args.dir_a, args.dir_b), documents):
        run = document["run"]
        status = run.get("status") or ("completed" if run.get("completed") else "failed")
        if status != "completed" and not args.incomplete:
            raise UserError(folder, "run.status", f"this run did not complete ({status}: {run.get('error')}); its "
                            "indexes are those of part of a run", "compare complete runs, or pass --incomplete")
        run["reached"] = run.get("start_time", 0.0) + run.get("steps_done", 0) * run.get("step", 0.0)
        if status != "completed":
            document.update(run.get("partial_indexes") or {})
        labels.append("" if status == "completed" else
                      f" ({status} at t = {run['reached']:g} s: indexes over the steps it did)")
    a, b = documents
    warnings, notes = _differences(a["run"], b["run"])
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    keys = [k for k in a if k != "run" and k in b]
    print(f"{'index':>12}  {'A' + ('*' if labels[0] else ''):>12}  {'B' + ('*' if labels[1] else ''):>12}  "
          f"{'(A-B)/B':>9}")
    for key in keys:
        va, vb = a[key], b[key]
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (va, vb))
        change = f"{(va - vb) / vb * 100:+.2f}%" if numbers and vb else "n/a"
        text_a = f"{va:>12.6g}" if isinstance(va, (int, float)) else f"{'n/a':>12}"
        text_b = f"{vb:>12.6g}" if isinstance(vb, (int, float)) else f"{'n/a':>12}"
        print(f"{key:>12}  {text_a}  {text_b}  {change:>9}")
    print(f"A = {args.dir_a}{labels[0]}, B = {args.dir_b}{labels[1]}; the change is (A - B) / B, as Section 5.2 "
          "compares the cases")
    for note in notes:
        print(f"  {note}")
    return 0


def add_compare_command(sub: argparse._SubParsersAction) -> None:
    compare = sub.add_parser("compare", help="compare the indexes of two runs: (A - B) / B in percent")
    compare.add_argument("dir_a", metavar="A", help="results folder of run A (written by `fascdf run`)")
    compare.add_argument("dir_b", metavar="B", help="results folder of run B")
    compare.add_argument("--incomplete", action="store_true",
                         help="also compare runs that did not complete: their indexes over the steps they did, "
                              "marked in the table")
    compare.set_defaults(func=command_compare)
