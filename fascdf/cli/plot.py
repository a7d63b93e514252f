"""`fascdf plot RUN... [--out DIR] [--format png|pdf|svg] [--dpi N]`: runs overlaid.

Each figure of the first run's scenario ([[figures]], kept in its metrics.json) is drawn with
every run's curves, one colour per run and a legend naming the runs: the paper's pairs
(`fascdf plot results/paper_sim_d2 results/paper_sim_no_d2`, case 1 against case 2). A
figure with `zoom` gets a panel of the last seconds. Runs are labelled by scenario name (by
folder name when two runs share a scenario), or as --label says. An incomplete run is refused unless
--incomplete is given, and then labelled so.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fascdf.errors import UserError
from fascdf.files import check_output_folder


def command_plot(args: argparse.Namespace) -> int:
    from fascdf.sim import figures
    from fascdf.sim.indexes import IndexExpressionError
    from fascdf.sim.results import read_run

    if args.dpi is not None and not args.dpi > 0:
        raise UserError("--dpi", str(args.dpi), "must be > 0", "e.g. --dpi 300")
    out = check_output_folder(Path(args.out), "--out")
    if args.label and len(args.label) != len(args.runs):
        raise UserError("--label", f"{len(args.label)} given", f"give one per run ({len(args.runs)})",
                        'e.g. --label "with d2" --label "without d2"')
    loaded = [read_run(Path(folder)) for folder in args.runs]
    scenario_names = [metrics["run"].get("scenario") for metrics, _ in loaded]
    runs = []
    for folder, (metrics, run), name in zip(args.runs, loaded, scenario_names):
        status = metrics["run"].get("status") or ("completed" if metrics["run"].get("completed") else "failed")
        label = run.label if scenario_names.count(name) == 1 else Path(folder).resolve().name
        if args.label:
            label = args.label[len(runs)]
        if status != "completed":
            if not args.incomplete:
                raise UserError(folder, "run.status", f"this run did not complete ({status})",
                                "plot complete runs, or pass --incomplete")
            label += f" ({status})"
        runs.append(figures.PlottedRun(label, run.times, run.signals))
    specs = loaded[0][0]["run"].get("figures") or []
    if not specs:
        raise UserError(Path(args.runs[0]) / "metrics.json", "run.figures", "the run records no [[figures]]",
                        "give the scenario [[figures]] and run it again")
    written = []
    for spec in specs:
        usable = []
        for run in runs:
            try:
                for curve in spec["curves"]:
                    figures.curve_values(curve["expression"], run)
                usable.append(run)
            except IndexExpressionError as error:
                print(f"warning: {spec['file']}: {run.label} left out ({error})", file=sys.stderr)
        if usable:
            dpi = args.dpi if args.dpi is not None else figures.PLOT_DPI
            written += figures.write_figures(out, [spec], usable, args.format, dpi, args.prefix)
    for path in written:
        print(f"wrote {path}")
    return 0


def add_plot_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="overlay runs in the scenario's figures (PNG, PDF or SVG)")
    p.add_argument("runs", nargs="+", metavar="RUN", help="results folders written by `fascdf run`")
    p.add_argument("--out", default="plots", metavar="DIR", help="folder for the figures (default plots/)")
    p.add_argument("--format", choices=("png", "pdf", "svg"), default=None,
                   help="file format (default: each figure's own suffix, .png in the paper scenarios)")
    p.add_argument("--dpi", type=float, default=None, metavar="N",
                   help="resolution of PNG files [dots per inch] (default 300; figures are 7 in wide)")
    p.add_argument("--label", action="append", metavar="TEXT",
                   help="legend label of each run, in order (repeat once per run; mathtext allowed)")
    p.add_argument("--prefix", default="", help="prefix of the file names, e.g. sim_")
    p.add_argument("--incomplete", action="store_true", help="also plot runs that did not complete (labelled)")
    p.set_defaults(func=command_plot)
