"""The explorer's runs: the scenario assembled and checked once; each request's parameters
typed and checked as `--set` is (the same one-line messages); one run at a time, a newer
request superseding the run in progress at its next progress report (every
PROGRESS_EVERY steps: about a millisecond of the compiled loop).

A run the FMUs refuse, or one that fails or diverges, changes nothing but the message: the
last good run stays what the page shows and what "save" writes.
"""
from __future__ import annotations

import dataclasses
import datetime
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fascdf.cli.run import RunPlan, RunRequest, assemble_requested, load_requested_scenario, write_results
from fascdf.errors import UserError
from fascdf.explore.controls import controls_of
from fascdf.explore.plots import figures_payload
from fascdf.explore.save import check_save_name, scenario_text
from fascdf.explore.web import App, Reply
from fascdf.files import atomic_write
from fascdf.sim.expectations import evaluate_expectations
from fascdf.sim.master import RunResult, run_system
from fascdf.sim.results import compute_indexes, evaluate_on_run
from fascdf.sim.scenario import load_scenario
from fascdf.sim.system import System, assemble, parameter_rule_error, typed_parameters

PROGRESS_EVERY = 1000


class Superseded(Exception):
    """A newer request arrived: the run in progress stops (raised from its progress report)."""


@dataclass(frozen=True)
class GoodRun:
    """The last run that completed: what the page shows and "save" writes."""

    number: int
    system: System
    result: RunResult
    indexes: dict[str, float | None]


def index_text(value: float | None) -> str:
    """An index as the CLI prints it: 6 significant digits."""
    return "n/a" if value is None else f"{value:.6g}"


def set_items(raw: Any) -> dict[str, str]:
    """The page's {"component.variable": value} as the texts `--set` would give (UserError otherwise)."""
    if not isinstance(raw, dict):
        raise UserError("--set", "set", "must be an object of \"component.variable\": value",
                        'e.g. {"set": {"observer.alpha": 3}}')
    out = {}
    for key, value in raw.items():
        if isinstance(value, bool):
            out[key] = "true" if value else "false"
        elif isinstance(value, (int, float, str)):
            out[key] = value if isinstance(value, str) else repr(value)
        else:
            raise UserError("--set", key, f"{value!r} is not a number, boolean or string", "give a single value")
    return out


class Explorer:
    """One scenario, re-run with the parameters each request gives."""

    def __init__(self, request: RunRequest, out: Path) -> None:
        self.request = request
        scenario = load_requested_scenario(request)
        self.base = assemble_requested(scenario, dataclasses.replace(request, overrides={}))
        self.preset = self.system_with(request.overrides)   # a bad --set: exit 2 before serving
        self.out = out
        self.swapped = {name: c.fmu for name, c in self.base.scenario.components.items()
                        if c.fmu != scenario.components[name].fmu}
        self._tickets = threading.Lock()
        self._running = threading.Lock()
        self._latest = 0
        self._runs = 0
        self.last_good: GoodRun | None = None

    def system_with(self, overrides: dict[str, str]) -> System:
        """The base system with these `--set` values (typed and range-checked; UserError)."""
        parameters, typed = typed_parameters(self.base.scenario, self.base.interfaces, overrides)
        return dataclasses.replace(self.base, parameters=parameters, overrides=typed)

    def description(self) -> dict[str, Any]:
        """What the page is built from: the scenario, its figures and a control per parameter."""
        scenario = self.base.scenario
        return {"scenario": scenario.name, "file": str(scenario.path), "description": scenario.description,
                "steps": self.base.steps, "step": self.base.step, "stop_time": self.base.stop_time,
                "indexes": list(scenario.indexes), "controls": controls_of(self.base, self.preset),
                "preset": {key: str(value) for key, value in self.request.overrides.items()}}

    def run(self, raw_set: Any, plots: bool = False) -> dict[str, Any]:
        """Run with these parameters; the payload the page and `POST /api/run` get."""
        try:
            overrides = set_items(raw_set)
        except UserError as error:
            return self._refused(error)
        with self._tickets:
            self._latest += 1
            ticket = self._latest
        with self._running:
            if ticket != self._latest:
                return {"status": "superseded"}
            try:
                system = self.system_with(overrides)
            except UserError as error:
                return self._refused(error)

            def progress(done: int, total: int) -> None:
                if self._latest != ticket:
                    raise Superseded

            try:
                result = run_system(system, progress, progress_every=PROGRESS_EVERY)
            except Superseded:
                return {"status": "superseded"}
            if result.parameter_rule is not None:
                return self._refused(parameter_rule_error(system, *result.parameter_rule))
            if not result.completed:
                return {**self._kept(), "status": result.status, "message": f"error: {result.error}", "field": None}
            self._runs += 1
            good = GoodRun(self._runs, system, result, compute_indexes(system, result))
            self.last_good = good
            return self._payload(good, plots)

    def stop(self, timeout: float = 10.0) -> None:
        """Supersede the run in progress and wait (up to `timeout`) for its FMUs to be freed."""
        with self._tickets:
            self._latest += 1
        if self._running.acquire(timeout=timeout):
            self._running.release()

    def _kept(self) -> dict[str, Any]:
        return {"run": self.last_good.number if self.last_good else None}

    def _refused(self, error: UserError) -> dict[str, Any]:
        field = error.field if error.where == "--set" else None
        return {**self._kept(), "status": "refused", "message": f"error: {error}", "field": field}

    def _payload(self, good: GoodRun, plots: bool) -> dict[str, Any]:
        system, result = good.system, good.result
        own = {e.key: e.expression for e in system.scenario.expectations if e.expression is not None}
        outcomes = evaluate_expectations(system.scenario.expectations, result.status,
                                         {**good.indexes, **evaluate_on_run(own, system, result)})
        payload: dict[str, Any] = {
            "status": result.status, "run": good.number, "message": None, "field": None,
            "indexes": {key: {"value": value, "text": index_text(value)} for key, value in good.indexes.items()},
            "expectations": [{"check": o.expectation.describe(), "passed": o.passed, "actual": o.actual}
                             for o in outcomes],
            "set": {key: str(value) for key, value in system.overrides.items()},
            "wall_time_s": result.wall_time, "loop": result.loop, "steps": result.steps_done,
            "warnings": result.warnings}
        if plots:
            payload["figures"] = figures_payload(system.scenario.figure_specs, result.times, result.signals)
        return payload

    def save(self, raw_name: Any) -> dict[str, Any]:
        """The last good run's parameters as out/NAME.toml (extending the base scenario) and
        the run itself as the results folder out/NAME/."""
        name = check_save_name(raw_name)
        with self._running:
            good = self.last_good
            if good is None:
                raise UserError("save", "run", "no run has completed yet", "wait for the first run")
            base_file = Path(self.request.scenario)
            if base_file.suffix != ".toml":
                raise UserError("save", str(base_file), "only a TOML scenario can be extended",
                                "explore the scenario as TOML (an SSP has no `extends`)")
            target = (self.out / f"{name}.toml").absolute()
            experiment = {key: value for key, value in (("stop_time", self.request.stop_time),
                                                        ("step", self.request.step)) if value is not None}
            when = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
            note = f"saved by fascdf explore from {self.base.scenario.name} on {when}"
            self.out.mkdir(parents=True, exist_ok=True)
            atomic_write(target, scenario_text(base_file, target, name, good.system.overrides, self.swapped,
                                               experiment, note))
            saved = assemble(load_scenario(target))
            if saved.parameters != good.system.parameters:   # the file must say what ran
                raise RuntimeError(f"{target} does not give the parameters of the run (a bug in fascdf)")
            folder = self._write_results(saved, good.result, self.out / name)
            return {"scenario_file": str(target), "results": str(folder), "run": good.number,
                    "indexes": {key: {"value": v, "text": index_text(v)} for key, v in good.indexes.items()}}

    @staticmethod
    def _write_results(system: System, result: RunResult, target: Path) -> Path:
        from fascdf.sim.run_folder import ResultFolder

        folder = ResultFolder(target)
        folder.lock()
        try:
            plan = RunPlan(system, folder, result.loop, None, None, True, True, system.scenario.record_format)
            plan.staged.append(folder.create())
            write_results(plan, result)
        finally:
            folder.release()
        return folder.target


class ExplorerApp(App):
    """The explorer's API: GET scenario (the controls), POST run {"set": {...}, "plots": true},
    POST save {"name": ...}."""

    def __init__(self, explorer: Explorer) -> None:
        self.explorer = explorer
        self.files_root = explorer.out

    def api_get(self, route: str) -> Reply:
        return (200, self.explorer.description()) if route == "scenario" else None

    def api_post(self, route: str, body: Any) -> Reply:
        if not isinstance(body, dict):
            raise UserError("request", "body", "must be a JSON object", '{"set": {"observer.alpha": 3}}')
        if route == "run":
            return 200, self.explorer.run(body.get("set", {}), plots=body.get("plots") is True)
        if route == "save":
            return 200, self.explorer.save(body.get("name"))
        return None
