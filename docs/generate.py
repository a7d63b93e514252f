"""Put the numbers of the committed result files into the docs.

    python docs/generate.py            # rewrite every generated block
    python docs/generate.py --check    # exit 1 if a block differs from its files (tests/test_docs.py)

A generated block in a Markdown file is

    <!-- BEGIN GENERATED name -->
    ... (written by this script; do not edit)
    <!-- END GENERATED name -->

and `name` is one of RENDERERS below; each renderer reads committed JSON (docs/data/,
tests/reference/, benchmarks/results/) or a block's interface table (<block>/interface.py)
and returns the block's Markdown. Numbers in the docs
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
DOCUMENTS = ("README.md", "docs/*.md", "benchmarks/README.md", "rig_fmu/README.md", "c/README.md", "c/*/README.md",
             "plant_fmu/README.md", "observer_fmu/README.md", "controller_fmu/README.md")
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


def signed(value: float, digits: int = 2) -> str:
    """value in scientific form with its sign: +2.1e-4."""
    mantissa, exponent = f"{value:+.{digits - 1}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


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


CONTINUOUS = "docs/data/continuous_loop.json"   # docs/data/make_continuous_loop.py
CONTINUOUS_RUNS = {"sampled": "sampled (`fascdf run paper_sim_d2_c`): u held over each step",
                   "continuous": "continuous (`--continuous`): RK4 at 1e-4 s, u continuous"}


def results_continuous() -> str:
    """The continuous paper loop against the sampled one, both against the monolithic reference."""
    runs = load(CONTINUOUS)["runs"]
    lines = ["| run | " + " | ".join(INDEXES) + " | max \\|beta - ref\\| [rad] | max \\|delta - ref\\| [rad/s] "
             "| max \\|d1~ - ref\\| [rad/s^2] | max \\|u - ref\\| [N m] |", "|---|---|---|---|---|---|---|---|---|"]
    for key, label in CONTINUOUS_RUNS.items():
        run = runs[key]
        signals = run["signal_max_abs_deviation"]
        lines.append(f"| {label} | " + " | ".join(sig(run["relative_to_reference"][k], 2) for k in INDEXES) + " | "
                     + " | ".join(sig(signals[k], 2) for k in ("beta", "delta", "d1_tilde", "u")) + " |")
    sampled, continuous = (runs[key]["relative_to_reference"] for key in ("sampled", "continuous"))
    ratios = {k: abs(sampled[k]) / max(abs(continuous[k]), 1e-300) for k in INDEXES}
    events = runs["continuous"]["solver"]["time_events"]
    lines += ["", "The continuous loop is closer to the reference by a factor of "
              + ", ".join(f"{ratios[k]:.3g} ({k})" for k in INDEXES)
              + f"; it stopped at {events} time events (d2's kinks).", ""]
    return "\n".join(lines)


def continuous_loop_speed() -> str:
    name, document = newest("continuous_loop-*.json")
    median, factor = document["median_wall_s"], document["real_time_factor"]
    cpu, cpu_factor = document["median_cpu_s"], document["cpu_real_time_factor"]
    lines = ["| run | median wall time [s] | real-time factor | median CPU time [s] | simulated time / CPU time |",
             "|---|---|---|---|---|"]
    lines += [f"| {label} | {median[key]:.2f} | {factor[key]:.1f} | {cpu[key]:.2f} | {cpu_factor[key]:.1f} |"
              for key, label in CONTINUOUS_RUNS.items()]
    lines += ["", f"{document['stop_time']:g} s at a 1e-4 s output interval, median of {document['repeats']}; "
              f"continuous against sampled wall time {document['ratio_continuous_to_sampled']:.2f}; load average "
              f"{document['load_average'][0]:.1f} ([`{name}`](../{name}))."]
    return "\n".join(lines) + "\n"


# -- performance (docs/performance.md) ---------------------------------------------------------
def newest(pattern: str) -> tuple[str, Any]:
    """The newest dated result file matching pattern (names end in -YYYY-MM-DD.json)."""
    paths = sorted((ROOT / "benchmarks" / "results").glob(pattern))
    if not paths:
        raise SystemExit(f"no benchmarks/results/{pattern}: run the benchmark first")
    return paths[-1].relative_to(ROOT).as_posix(), json.loads(paths[-1].read_text())


def bench_table() -> str:
    name, document = newest("bench-*.json")
    versions = ", ".join(f"{k} {v}" for k, v in document.get("versions", {}).items())
    machine = document.get("machine") or {}
    load = ""
    if machine.get("load_average_at_start") and machine.get("load_average_after_rows"):
        load = (f"; load average {machine['load_average_at_start'][0]:.1f} at the start and "
                f"{machine['load_average_after_rows'][0]:.1f} after the rows ({machine.get('cpus')} cores, shared)")
    lines = [f"From [`{name}`](../{name}) ({document['date']}; {versions}{load}):", "",
             document["table_markdown"].rstrip()]
    return "\n".join(lines) + "\n"


def dated_table(pattern: str) -> str:
    """A benchmark's own Markdown (its table_markdown), from its newest dated file."""
    name, document = newest(pattern)
    return (f"From [`{name}`](../{name}) ({document['date'][:10]}):\n\n"
            + document["table_markdown"].rstrip() + "\n")


def loop_speed_table() -> str:
    return dated_table("loop_speed-*.json")


def write_speed_table() -> str:
    return dated_table("write_speed-*.json")


def core_speed_table() -> str:
    return dated_table("core_speed-*.json")


def core_speed_replaced_table() -> str:
    """The plain-float kernels against the numpy cores they replaced (those cores are gone since;
    the run is reproducible at commit 863b207)."""
    return dated_table("core_speed_against_replaced_cores-*.json")


def bench_profile() -> str:
    name, document = newest("bench-*.json")
    if "profile_markdown" not in document:
        return f"`{name}` has no profile (run the benchmark with --profile).\n"
    return document["profile_markdown"].rstrip() + "\n"


# -- the rig links (docs/rig.md, rig_fmu/README.md) ------------------------------------------------
RIG_LINKS = "benchmarks/results/rig_links-2026-12-16.json"     # benchmarks/rig_links.py
RIG_LINK_NAMES = {"udp": "UDP (datagrams)", "opcua": "OPC UA (asyncua)"}


def rig_links_table() -> str:
    document = load(RIG_LINKS)
    rates, results = document["settings"]["rates_hz"], document["results"]
    lines = [f"| link | lockstep round trip, median | p99 | lockstep steps/s, unpaced | free-running, steps on time "
             f"at {' / '.join(f'{r:g}' for r in rates)} Hz | highest rate with 99 % on time |",
             "|---|---|---|---|---|---|"]
    for link, name in RIG_LINK_NAMES.items():
        r = results[link]
        lock, best = r["lockstep"], r["highest_rate_99pct_on_time_hz"]
        on_time = " / ".join(f"{100 * r['free'][f'{rate:g}']['on_time_fraction_median']:.1f} %" for rate in rates)
        lines.append(f"| {name} | {sig(lock['round_trip_median_ms'])} ms | {sig(lock['round_trip_p99_ms'], 2)} ms | "
                     f"{lock['unpaced_steps_per_s']:.0f} | {on_time} | "
                     f"{'none of these' if best is None else f'{best:g} Hz'} |")
    before, after, v, s = document["load_before"], document["load_after"], document["versions"], document["settings"]
    lines += ["", f"Measured {document['date']} ({RIG_LINKS}) on {document['cpu_count']} shared cores: load average "
              f"{before['load_average'][0]:.1f} before and {after['load_average'][0]:.1f} after; a spinning loop saw "
              f"{before['gaps_over_1ms_per_s']:.0f} and {after['gaps_over_1ms_per_s']:.0f} gaps > 1 ms per s "
              f"(longest {max(before['longest_gap_ms'], after['longest_gap_ms']):.0f} ms). Python {v['python']}, "
              f"asyncua {v['asyncua']}, cryptography {v['cryptography']}, commit {v['fascdf_commit']}; "
              f"{s['repeats']} repeats (medians), lockstep {s['lockstep_steps']} steps of {s['lockstep_step_s']:g} s, "
              f"free-running {s['free_seconds']:g} s per rate."]
    return "\n".join(lines) + "\n"


def rig_links_advice() -> str:
    document = load(RIG_LINKS)
    udp, opcua = document["results"]["udp"], document["results"]["opcua"]
    loads = sorted((document["load_before"]["load_average"][0], document["load_after"]["load_average"][0]))

    def on_time(result: dict, rate: float) -> str:
        return f"{100 * result['free'][f'{rate:g}']['on_time_fraction_median']:.0f} %"

    def best(result: dict) -> str:
        rate = result["highest_rate_99pct_on_time_hz"]
        return "no rate measured" if rate is None else f"{rate:g} Hz"

    ratio = opcua["lockstep"]["round_trip_median_ms"] / udp["lockstep"]["round_trip_median_ms"]
    u_lock, o_lock = udp["lockstep"], opcua["lockstep"]
    top = max(document["settings"]["rates_hz"])

    def lockstep_pace(steps_per_s: float, step: float) -> str:
        return "faster" if steps_per_s * step > 1.0 else "slower"

    lines = [
        "The paper's rig closes its loop at 1e-4 s (10 kHz) on the real-time target; the host link only",
        f"supervises it. Measured above with load average {loads[0]:.1f} to {loads[1]:.1f} (a quieter machine "
        "does better, a busier one worse):",
        "",
        "- **The fast loop stays on the rig's real-time target.** UDP's lockstep round trip is small",
        f"  ({sig(u_lock['round_trip_median_ms'], 2)} ms median, {u_lock['unpaced_steps_per_s']:.0f} steps per "
        "second for the link alone), so a deterministic lockstep",
        f"  co-simulation at the paper's 1e-4 s runs {lockstep_pace(u_lock['unpaced_steps_per_s'], 1e-4)} than "
        "real time on the link's side, before the rest of the system's work;",
        f"  free-running, the highest rate measured is {top:g} Hz, so a host link at the rig's 10 kHz was not "
        "shown here.",
        f"- **UDP** suits lockstep at any step size and free-running up to {best(udp)} here",
        f"  ({on_time(udp, 100)} on time at 100 Hz, {on_time(udp, 1000)} at 1 kHz, {on_time(udp, top)} at "
        f"{top:g} Hz). It has no security: loopback or a closed lab network.",
        f"- **OPC UA** costs about {ratio:.0f} times UDP's lockstep round trip "
        f"({sig(o_lock['round_trip_median_ms'], 2)} ms median, {sig(o_lock['round_trip_p99_ms'], 2)} ms p99;",
        f"  {o_lock['unpaced_steps_per_s']:.0f} lockstep steps per second), so lockstep at 1e-3 s runs "
        f"{lockstep_pace(o_lock['unpaced_steps_per_s'], 1e-3)} than real time",
        "  on the link's side (with the simulation's numbers either way); free-running it kept 99 % of its steps "
        f"on time up to {best(opcua)}",
        f"  ({on_time(opcua, 500)} at 500 Hz, {on_time(opcua, 1000)} at 1 kHz). It suits what the paper's host "
        f"link does: supervision at up to {best(opcua)}",
        "  (set points, monitoring, parameters) over a standard, secured link, against a rig whose own controller "
        "runs the fast loop.",
    ]
    return "\n".join(lines) + "\n"

def rig_links_limits() -> str:
    """rig_fmu/README.md's limitations that are measurements: lockstep's pace, OPC UA's cost."""
    document = load(RIG_LINKS)
    udp, opcua = document["results"]["udp"]["lockstep"], document["results"]["opcua"]["lockstep"]
    pace = udp["unpaced_steps_per_s"] * 1e-4
    ratio = opcua["round_trip_median_ms"] / udp["round_trip_median_ms"]
    return (f"- Lockstep over UDP at the paper's 1e-4 s runs at {pace:.2f} x real time from Python for the link "
            f"alone ({udp['unpaced_steps_per_s']:.0f} steps per second, {RIG_LINKS}); the blocks' own work per "
            "step comes on top, so a real-time HIL loop at 10 kHz needs the whole step, link and blocks, within "
            "100 us.\n"
            f"- OPC UA from Python (asyncua on both ends) costs about {ratio:.1f} times the UDP lockstep round trip "
            "(the medians of the table above).\n")


# -- fascdf's FMU runtime (docs/performance.md) --------------------------------------------------
def runtime_calls() -> str:
    """The newest benchmarks/results/runtime_calls-<date>.json (benchmarks/runtime_calls.py)."""
    name, result = newest("runtime_calls-*.json")
    rows = {(r["fmu"], r["sizes_of"], r["runtime"]): r["median_us"] for r in result["rows"]}
    kinds = ("set", "doStep", "get", "step")
    lines = [f"From [`{name}`](../{name}) ({result['date'][:10]}, median of {result['repeats']} fresh "
             f"interpreters per row, {result['calls']} calls per pass; load average "
             f"{result['load_average_before'][0]:.1f} before, {result['load_average_after'][0]:.1f} after "
             f"({result['cpus']} cores, shared)):", "",
             "| FMU | runtime | " + " | ".join(f"{k} [us]" for k in kinds) + " | step: fascdf / pythonfmu |",
             "|---|---|" + "---|" * (len(kinds) + 1)]
    for (fmu, sizes_of, runtime), median in rows.items():
        label = f"BenchNull, {sizes_of}'s sizes" if fmu == "BenchNull" else fmu
        ratio = ""
        if runtime == "fascdf":
            ratio = f"{median['step'] / rows[(fmu, sizes_of, 'pythonfmu')]['step']:.2f}"
        lines.append(f"| {label} | {runtime} | " + " | ".join(f"{median[k]:.2f}" for k in kinds) + f" | {ratio} |")
    return "\n".join(lines) + "\n"


def runtime_threads() -> str:
    """The thread rows of the newest runtime_calls-<date>.json: doStep from the instantiating
    thread and from another one, in a native host."""
    name, result = newest("runtime_calls-*.json")
    rows = result["thread_rows"]
    worst = max(rows, key=lambda r: r["ratio"])
    lines = [f"From [`{name}`](../{name}) ({result['date'][:10]}, median of {result['repeats']} host runs per row, "
             f"each the median of {result['thread_turns']} turns of {result['calls']} calls per thread):", "",
             result["thread_table"]]
    lines += ["", f"The largest ratio is {worst['ratio']:.2f} ({worst['fmu']}, FMI {worst['fmi']})."]
    return "\n".join(lines) + "\n"


def ecos_ssp() -> str:
    """The newest benchmarks/results/ecos_ssp-<date>.json (benchmarks/ecos_ssp.py)."""
    name, result = newest("ecos_ssp-*.json")
    agreement = result["agreement"]
    cpu = {(r["fmus"], r["mode"]): result["stop_time"] / r["median"]["cpu_s"] for r in result["rows"]}
    lines = [f"From [`{name}`](../{name}) ({result['date'][:10]}, ecospy {result['versions']['ecospy']}, "
             f"median of {result['repeats']} runs per row, {result['stop_time']:g} s at {result['step_s']:g} s; "
             f"load average {result['load_average_before'][0]:.1f} before, {result['load_average_after'][0]:.1f} "
             f"after ({result['cpus']} cores, shared)):", "", result["table"], "",
             "Simulated time over the process's CPU time (all threads, start-up included; less sensitive to "
             "the machine's load than the wall-clock factor): "
             + ", ".join(f"{fmus} {mode} {value:.1f}" for (fmus, mode), value in cpu.items()) + ".", "",
             f"The indexes of ecos and of libcosim over {agreement['stop_time']:g} s (both Jacobi) differ by at most "
             f"{sig(agreement['worst'], 2)} relative (" + ", ".join(
                 f"{k} {sig(v, 2)}" for k, v in agreement["relative_difference"].items()) + ")."]
    return "\n".join(lines) + "\n"


# -- builds and other masters (c/README.md, docs/ssp.md, docs/use-in-...) -----------------------
AGREEMENT = "docs/data/tool_agreement.json"   # docs/data/make_tool_agreement.py


def compiled_replay() -> str:
    replay = load(AGREEMENT)["compiled_replay"]
    lines = ["| block | worst output | max \\|difference\\| / max \\|signal\\| | the other outputs |",
             "|---|---|---|---|"]
    for block, outputs in replay.items():
        worst = max(outputs, key=outputs.get)
        others = ", ".join(f"{name} {sig(value, 2)}" for name, value in outputs.items() if name != worst)
        lines.append(f"| {block} | {worst if outputs[worst] else '-'} | {sig(outputs[worst], 2)} | {others} |")
    return "\n".join(lines) + "\n"


def compiled_system() -> str:
    system = load(AGREEMENT)["compiled_system"]
    lines = ["| scenario | " + " | ".join(INDEXES) + " |", "|---|---|---|---|---|"]
    for name, deviations in system.items():
        lines.append(f"| `{name}` | " + " | ".join(sig(deviations[k], 2) for k in INDEXES) + " |")
    return "\n".join(lines) + "\n"


def compiled_summary() -> str:
    document = load(AGREEMENT)
    worst_output = max(v for outputs in document["compiled_replay"].values() for v in outputs.values())
    worst_index = max(abs(v) for deviations in document["compiled_system"].values() for v in deviations.values())
    return (f"The compiled builds agree with the pythonfmu ones within {upper(worst_output)} relative on every "
            f"output over the paper run and within {upper(worst_index)} on the indexes ({AGREEMENT}).\n")


MODEL_EXCHANGE = "docs/data/model_exchange.json"   # docs/data/make_model_exchange.py


def model_exchange() -> str:
    """The compiled blocks' Model Exchange side, measured (docs/use-in-modelica-and-simulink-tools.md)."""
    document = load(MODEL_EXCHANGE)
    lines = ["| what | against | max \\|difference\\| / max \\|signal\\| |", "|---|---|---|"]
    for shape, outputs in document["plant_me_vs_cs"].items():
        worst = max(outputs, key=outputs.get)
        lines.append(f"| plant, CVODE (rtol 1e-12), d2 `{shape}`, 5 s | its Co-Simulation (RK4, 1e-4 s) | "
                     f"{sig(outputs[worst], 2)} ({worst}) |")
    lines.append(f"| controller: reference filter by CVODE, 5 s | the closed form (Co-Simulation) | "
                 f"{sig(document['controller_me_vs_closed_form'], 2)} |")
    lines.append(f"| observer (23) by CVODE, 3 s | SciPy DOP853 (rtol 1e-13) with the FMU's L | "
                 f"{sig(document['observer_me_vs_scipy'], 2)} |")
    worst_jacobian = max(document["jacobian_vs_differences"].values())
    lines.append(f"| directional derivatives, all blocks, FMI 2 and 3 | central differences (h = 1e-6) | "
                 f"{sig(worst_jacobian, 2)} (relative to 1 + \\|partial\\|) |")
    events = document["events"]
    lines.append(f"| time events over 1.05 s at 2 Hz | k/(2f), (k + 1/2)/(2f) | square "
                 f"{', '.join(format(t, 'g') for t in events['square'])} s; triangle "
                 f"{', '.join(format(t, 'g') for t in events['triangle'])} s; sine {len(events['sine'])} |")
    return "\n".join(lines) + "\n"


def ssp_agreement() -> str:
    ssp = load(AGREEMENT)["ssp"]
    labels = {"fmpy_simulate_ssp": "`fmpy.ssp.simulate_ssp`",
              "libcosim": "OSP libcosim (`libcosimpy`, `CosimExecution.from_ssp_file`)"}
    lines = ["| master | " + " | ".join(INDEXES) + " |", "|---|---|---|---|---|"]
    for key, label in labels.items():
        lines.append(f"| {label} | " + " | ".join(signed(ssp[key][k]) for k in INDEXES) + " |")
    return "\n".join(lines) + "\n"


def observer_input_hold() -> str:
    holds = load("docs/data/paper_results.json")["input_hold"]
    lines = ["| input_hold | step [s] | max \\|delta\\| [rad/s] | max \\|d1 - d1_hat\\| [rad/s^2] |",
             "|---|---|---|---|"]
    for entry in holds.values():
        tail = entry["tail_5s_max_abs"]
        lines.append(f"| `{entry['hold']}` | {entry['step']:g} | {sig(tail['delta'], 2)} | {sig(tail['d1'], 2)} |")
    return "\n".join(lines) + "\n"


def sweep_throughput() -> str:
    name, document = newest("sweep_throughput-*.json")
    rows = document["rows"]
    lines = ["| blocks | workers | runs | wall time [s] | runs per minute |", "|---|---|---|---|---|"]
    lines += [f"| {r.get('blocks', 'pythonfmu')} | {r['workers']} | {r['runs']} | {r['wall_s']:.1f} | "
              f"{r['runs_per_minute']:.1f} |" for r in rows]
    lines += ["", f"pythonfmu blocks, 2 workers against 1: {document['speedup_2_over_1']:.2f}x"]
    if "compiled_over_pythonfmu" in document:
        lines[-1] += "; compiled against pythonfmu blocks: " + ", ".join(
            f"{ratio:.1f}x with {w} worker{'s' if w != '1' else ''}"
            for w, ratio in document["compiled_over_pythonfmu"].items())
    lines[-1] += f"; load average {document['load_average'][0]:.1f} ([`{name}`](../{name}))."
    return "\n".join(lines) + "\n"


# -- the explorer (docs/explore.md) ------------------------------------------------------------
EXPLORE_WAYS = {"no_monitor": "no `--monitor`", "monitor_no_page": "`--monitor`, no page open",
                "monitor_page": "`--monitor`, the page open"}


def explore_speed() -> str:
    name, document = newest("explore_speed-*.json")
    change, settings, machine = document["change_to_plot"], document["settings"], document["machine"]
    runs = change["server_run_s"]
    lines = [f"From [`{name}`](../{name}) ({document['date'][:10]}; {machine['cpus']} cores, shared, load average "
             f"{machine['load_before'][0]:.1f} at the start):", "",
             f"- change to plot, `{settings['scenario']}`, {len(change['samples_ms'])} changes of alpha: median "
             f"{change['median_ms']:.0f} ms, at most {change['max_ms']:.0f} ms: the debounce "
             f"{change['debounce_ms']} ms, "
             f"the request to its reply {change['median_reply_ms']:.0f} ms (median; the runs themselves "
             f"{min(runs):.2f} to {max(runs):.2f} s), drawing the plots {change['median_draw_ms']:.0f} ms;",
             f"- on-time fraction of `fascdf run {settings['scenario']} --realtime 1 --stop-time "
             f"{settings['stop_time_s']:g}`, {settings['repeats']} runs each, taking turns:", "",
             "| run | on time (median) | against no `--monitor` | each run | page updates per second | "
             "api/live reply, page's clock (mean) | drawing an update (mean) |",
             "|---|---|---|---|---|---|---|"]
    for way, label in EXPLORE_WAYS.items():
        entry = document["on_time"][way]
        each = ", ".join(f"{r['on_time_fraction']:.2%}" for r in entry["runs"])
        watched = [r for r in entry["runs"] if r["page_updates_per_s"] is not None]
        rate, reply, draw = (f"{min(r[key] for r in watched):{spec}} to {max(r[key] for r in watched):{spec}}"
                             if watched and all(r.get(key) is not None for r in watched) else ""
                             for key, spec in (("page_updates_per_s", ".1f"), ("page_mean_reply_ms", ".1f"),
                                               ("page_mean_draw_ms", ".1f")))
        ratio = document["on_time_ratio_to_no_monitor"][way]
        lines.append(f"| {label} | {entry['median_on_time_fraction']:.2%} | {ratio:.4f} | {each} | {rate} | "
                     f"{reply}{' ms' if reply else ''} | {draw}{' ms' if draw else ''} |")
    if reply_cost := document.get("server_reply"):
        whole, since = reply_cost["whole_window"], reply_cost["rows_since"]
        lines += ["", f"- the monitor's own Python time per api/live reply (in the run's process, where it competes "
                  f"with the loop for the GIL), 10 kHz, 10 s window, {reply_cost['rows_per_reply']} new rows a reply: "
                  f"the whole window {whole['median_ms']:.2f} ms and {whole['reply_bytes'] / 1000:.0f} kB (what every "
                  f"reply computed before; now only a page's first), the rows since the page's last reply "
                  f"{since['median_ms']:.2f} ms and {since['reply_bytes'] / 1000:.1f} kB "
                  f"({reply_cost['ratio']:.0f} times less time; median of {reply_cost['replies']})."]
    return "\n".join(lines) + "\n"


# -- the blocks' variables (plant_fmu/, observer_fmu/, controller_fmu/ README.md) ----------------
def variable_table(package: str) -> Callable[[], str]:
    """The variable table of a block's README, from its interface table."""
    def table() -> str:
        from fascdf.tools.build.interface import block_interface, markdown_table

        return markdown_table(block_interface(package).VARIABLES)

    return table


RENDERERS: dict[str, Callable[[], str]] = {
    "plant-variables": variable_table("plant_fmu"),
    "observer-variables": variable_table("observer_fmu"),
    "controller-variables": variable_table("controller_fmu"),
    "loop-speed-table": loop_speed_table,
    "write-speed-table": write_speed_table,
    "core-speed-table": core_speed_table,
    "core-speed-replaced-table": core_speed_replaced_table,
    "compiled-replay": compiled_replay,
    "compiled-system": compiled_system,
    "compiled-summary": compiled_summary,
    "ssp-agreement": ssp_agreement,
    "model-exchange": model_exchange,
    "observer-input-hold": observer_input_hold,
    "sweep-throughput": sweep_throughput,
    "bench-table": bench_table,
    "bench-profile": bench_profile,
    "results-indexes": results_indexes,
    "results-compare": results_compare,
    "results-reference": results_reference,
    "results-no-d2": results_no_d2,
    "results-d1-windows": results_d1_windows,
    "results-alpha": results_alpha,
    "results-continuous": results_continuous,
    "continuous-loop-speed": continuous_loop_speed,
    "rig-links-table": rig_links_table,
    "rig-links-advice": rig_links_advice,
    "rig-links-limits": rig_links_limits,
    "runtime-calls": runtime_calls,
    "runtime-threads": runtime_threads,
    "ecos-ssp": ecos_ssp,
    "explore-speed": explore_speed,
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
