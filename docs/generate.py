"""Put the numbers of the committed result files into the docs.

    python docs/generate.py            # rewrite every generated block
    python docs/generate.py --check    # exit 1 if a block differs from its files (tests/test_docs.py)

A generated block in a Markdown file is

    <!-- BEGIN GENERATED name -->
    ... (written by this script; do not edit)
    <!-- END GENERATED name -->

and `name` is one of RENDERERS below; each renderer reads committed JSON (docs/data/,
tests/reference/, benchmarks/results/) and returns the block's Markdown. Numbers in the docs
live in such blocks, so rerunning a benchmark or docs/data/make_paper_results.py and then
this script updates the text from the files, never by hand.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DOCUMENTS = ("README.md", "docs/*.md", "benchmarks/README.md", "rig_fmu/README.md", "c/README.md")
BLOCK = re.compile(r"(<!-- BEGIN GENERATED (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- END GENERATED (?P=name) -->)",
                   re.S)
INDEXES = ("rmse_beta", "rmse_delta", "rmse_d1", "G_u")
INDEX_HEADERS = "Delta_beta [rad] | Delta_delta [rad/s] | Delta_d [rad/s^2] | G_u [N^2 m^2 s]"


def load(relative: str) -> Any:
    return json.loads((ROOT / relative).read_text())


def sig(value: float, digits: int = 3) -> str:
    """value with `digits` significant digits, plain or scientific as reads best."""
    if value == 0:
        return "0"
    text = f"{value:.{digits}g}"
    return text.replace("e-0", "e-").replace("e+0", "e")


def upper(value: float, digits: int = 2) -> str:
    """A bound above value with `digits` significant digits (rounded up, for "below ..." text)."""
    exponent = math.floor(math.log10(abs(value))) - digits + 1
    return sig(math.ceil(value / 10.0 ** exponent) * 10.0 ** exponent, digits)


def percent(value: float) -> str:
    return f"{value:+.2f} %"


# -- Section 5 (docs/results.md) ---------------------------------------------------------------
def results_indexes() -> str:
    results, table1 = load("docs/data/paper_results.json"), load("docs/data/paper_table1.json")
    lines = [f"| run | {INDEX_HEADERS} |", "|---|---|---|---|---|"]
    for name, entry in results["scenarios"].items():
        lines.append(f"| `{name}` | " + " | ".join(f"{entry['indexes'][k]:.6g}" for k in INDEXES) + " |")
    for case in table1["cases"].values():
        lines.append(f"| Table 1, {case['label']} (rig) | " + " | ".join(f"{case[k]:.4f}" for k in INDEXES) + " |")
    return "\n".join(lines) + "\n"


def results_compare() -> str:
    results, table1 = load("docs/data/paper_results.json"), load("docs/data/paper_table1.json")
    a, b = (results["scenarios"][n]["indexes"] for n in ("paper_exp_case1", "paper_exp_case2"))
    stated = table1["stated_change_percent"]
    rig_a, rig_b = (table1["cases"][n] for n in ("paper_exp_case1", "paper_exp_case2"))
    lines = ["| case 1 against case 2 | " + " | ".join(("Delta_beta", "Delta_delta", "Delta_d", "G_u")) + " |",
             "|---|---|---|---|---|",
             "| simulation (`fascdf compare`) | " + " | ".join(percent((a[k] - b[k]) / b[k] * 100) for k in INDEXES)
             + " |",
             "| Table 1 (rig), computed | " + " | ".join(percent((rig_a[k] - rig_b[k]) / rig_b[k] * 100)
                                                       for k in INDEXES) + " |",
             "| Section 5.2, as stated | " + " | ".join(percent(stated[k]) for k in INDEXES) + " |"]
    return "\n".join(lines) + "\n"


def results_reference() -> str:
    results, reference = load("docs/data/paper_results.json"), load("tests/reference/indexes.json")
    lines = ["| scenario | " + " | ".join(INDEXES) + " |", "|---|---|---|---|---|"]
    for name, entry in reference["scenarios"].items():
        ours = results["scenarios"][name]["indexes"]
        lines.append(f"| `{name}` | " + " | ".join(sig((ours[k] - entry["indexes"][k]) / entry["indexes"][k], 2)
                                                 for k in INDEXES) + " |")
    return "\n".join(lines) + "\n"


def results_no_d2() -> str:
    tails = load("docs/data/paper_results.json")["scenarios"]["paper_sim_no_d2"]["tail_5s_max_abs"]
    return (f"over the last 5 s: |beta| < {upper(tails['beta'])} rad, |delta| < {upper(tails['delta'])} rad/s, "
            f"|d1 - d1_hat| < {upper(tails['d1'])} rad/s^2\n")


def results_d1_windows() -> str:
    scenarios = load("docs/data/paper_results.json")["scenarios"]
    lines = ["| case | RMS of d1 - d1_hat, 0-2 s | 15-30 s |", "|---|---|---|"]
    for name in ("paper_exp_case1", "paper_exp_case2"):
        w = scenarios[name]["d1_error_rms"]
        lines.append(f"| `{name}` | {sig(w['0-2 s'])} | {sig(w['15-30 s'])} |")
    return "\n".join(lines) + "\n"


def results_alpha() -> str:
    results = load("docs/data/paper_results.json")
    lines = ["| alpha | RMS delta, simulated | predicted by (24) | RMS d1 - d1_hat, simulated | predicted by (24) "
             "| RMS beta |", "|---|---|---|---|---|---|"]
    for alpha, entry in results["alpha_tails"].items():
        s, p = entry["simulated"], entry["predicted"]
        lines.append(f"| {float(alpha):g} | {sig(s['delta'])} | {sig(p['delta'])} | {sig(s['d1'])} | {sig(p['d1'])} "
                     f"| {sig(s['beta'])} |")
    r = results["r_tails"]
    lines.append("")
    lines.append("RMS of beta over 15-30 s with alpha = 2: " +
                 ", ".join(f"{sig(v['beta'], 2)} at r = {float(k):g}" for k, v in r.items()) + ".")
    return "\n".join(lines) + "\n"


# -- fascdf's FMU runtime (benchmarks/README.md) -------------------------------------------------
def runtime_calls() -> str:
    """The newest benchmarks/results/runtime_calls-<date>.json (benchmarks/runtime_calls.py)."""
    path = sorted((ROOT / "benchmarks" / "results").glob("runtime_calls-*.json"))[-1]
    result = json.loads(path.read_text())
    rows = {(r["fmu"], r["sizes_of"], r["runtime"]): r["median_us"] for r in result["rows"]}
    kinds = ("set", "doStep", "get", "step")
    lines = [f"`{path.relative_to(ROOT).as_posix()}`: {result['date'][:10]}, median of {result['repeats']} fresh "
             f"interpreters per row, {result['calls']} calls per pass; load average "
             f"{result['load_average_before'][0]:.1f} before, {result['load_average_after'][0]:.1f} after "
             f"({result['cpus']} cores, shared).", "",
             "| FMU | runtime | " + " | ".join(f"{k} [us]" for k in kinds) + " | step: fascdf / pythonfmu |",
             "|---|---|" + "---|" * (len(kinds) + 1)]
    for (fmu, sizes_of, runtime), median in rows.items():
        label = f"BenchNull, {sizes_of}'s sizes" if fmu == "BenchNull" else fmu
        ratio = ""
        if runtime == "fascdf":
            ratio = f"{median['step'] / rows[(fmu, sizes_of, 'pythonfmu')]['step']:.2f}"
        lines.append(f"| {label} | {runtime} | " + " | ".join(f"{median[k]:.2f}" for k in kinds) + f" | {ratio} |")
    return "\n".join(lines) + "\n"


RENDERERS: dict[str, Callable[[], str]] = {
    "results-indexes": results_indexes,
    "results-compare": results_compare,
    "results-reference": results_reference,
    "results-no-d2": results_no_d2,
    "results-d1-windows": results_d1_windows,
    "results-alpha": results_alpha,
    "runtime-calls": runtime_calls,
}


def documents() -> list[Path]:
    return sorted({p for pattern in DOCUMENTS for p in ROOT.glob(pattern)})


def render(text: str, where: Path) -> str:
    def block(match: re.Match[str]) -> str:
        name = match.group("name")
        if name not in RENDERERS:
            raise SystemExit(f"{where}: generated block {name!r} has no renderer in docs/generate.py")
        return match.group(1) + RENDERERS[name]() + match.group(4)

    return BLOCK.sub(block, text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="report stale blocks, write nothing")
    args = parser.parse_args(argv)
    stale = []
    for path in documents():
        text = path.read_text()
        new = render(text, path)
        if new != text:
            stale.append(path.relative_to(ROOT).as_posix())
            if not args.check:
                path.write_text(new)
    if args.check and stale:
        print(f"stale generated blocks in {', '.join(stale)}: run python docs/generate.py", file=sys.stderr)
        return 1
    for name in stale:
        print(f"updated {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
