"""`fascdf check SCENARIO... [--junit FILE]`: run scenarios and test their [expect] tables.

Every scenario is loaded and checked before the first one runs (bad input: exit 2, nothing
run). Each run prints one line per expectation, PASS or FAIL; the exit code is 1 if any
fails. --junit writes the outcome as JUnit XML (one <testsuite> per scenario, one
<testcase> per expectation, <failure> for a failed one) for CI. check writes no results
folder: `fascdf run` keeps results.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import fascdf.cli.console as console
from fascdf.files import atomic_write, check_output_file


def junit_document(suites: list[tuple[str, float, list[Any], str | None]]) -> bytes:
    """JUnit XML: (scenario, wall time, outcomes, error of the run) per scenario."""
    root = ET.Element("testsuites", name="fascdf check")
    total = failed = 0
    for scenario, wall_time, outcomes, run_error in suites:
        failures = [o for o in outcomes if not o.passed]
        total, failed = total + len(outcomes), failed + len(failures)
        suite = ET.SubElement(root, "testsuite", name=scenario, tests=str(len(outcomes)),
                              failures=str(len(failures)), errors="0", time=f"{wall_time:.3f}")
        for outcome in outcomes:
            case = ET.SubElement(suite, "testcase", classname=scenario, name=outcome.expectation.describe(),
                                 time=f"{wall_time / max(1, len(outcomes)):.3f}")
            if not outcome.passed:
                failure = ET.SubElement(case, "failure", message=f"expected {outcome.expectation.describe()}, "
                                        f"got {outcome.actual}", type="ExpectationFailed")
                failure.text = run_error or ""
    root.set("tests", str(total))
    root.set("failures", str(failed))
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def command_check(args: argparse.Namespace) -> int:
    from fascdf.cli.run import load_system
    from fascdf.sim.expectations import evaluate_expectations
    from fascdf.sim.master import run_system
    from fascdf.sim.results import expectation_values

    junit = check_output_file(Path(args.junit), "--junit", (".xml",)) if args.junit else None
    systems = []
    for name in args.scenarios:  # every scenario checked before anything runs
        args.scenario = name
        systems.append(load_system(args))
    suites = []
    interrupted: int | None = None   # exit code of an interrupted run
    for system in systems:
        print(f"check {system.scenario.name}: {system.steps} steps of {system.step:g} s", flush=True)
        progress, close = console.progress_reporter(system.steps, args.quiet)
        try:
            result = run_system(system, progress)
        finally:
            close()
        values = expectation_values(system, result) if result.completed else {}
        outcomes = evaluate_expectations(system.scenario.expectations, result.status, values)
        if not result.completed:
            print(f"  run: {result.error}")
        for outcome in outcomes:
            print(f"  {outcome.line()}")
        suites.append((system.scenario.name, result.wall_time, outcomes, result.error))
        if result.status == "interrupted":
            interrupted = console.exit_code(result.status, result.signal_number)
            break
    failed = sum(not o.passed for _, _, outcomes, _ in suites for o in outcomes)
    total = sum(len(outcomes) for _, _, outcomes, _ in suites)
    if junit is not None:
        atomic_write(junit, junit_document(suites))
    print(f"{total - failed} of {total} expectations passed in {len(suites)} scenario(s)"
          + (f"; JUnit XML in {junit}" if junit is not None else ""))
    if interrupted is not None:
        print("interrupted: the remaining scenarios did not run", file=sys.stderr)
        return interrupted
    return 1 if failed else 0


def add_check_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="run scenarios and test their [expect] tables (PASS/FAIL, JUnit XML)")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="scenario files or names")
    p.add_argument("--junit", default=None, metavar="FILE.xml", help="write the outcome as JUnit XML")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.set_defaults(func=command_check, set=None, stop_time=None, step=None, swap=None)
