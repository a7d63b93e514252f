"""The co-simulation against the committed reference of the paper scenarios (tests/reference/).

The reference is the independent monolithic simulation (tests/monolithic_reference.py,
DOP853 at rtol 1e-10, sharing no code with the blocks), written by
tests/reference/generate.py. The co-simulation differs from it by the sampled controller
(u held over each 1e-4 s step; the reference computes u continuously), so the tolerances are
the agreement measured over the four paper scenarios, rounded up by about a quarter:

| quantity | measured (largest over the 4 scenarios) | tolerance |
|---|---|---|
| rmse_beta, relative | 4.0e-5 | 5e-5 |
| rmse_delta, relative | 1.6e-7 | 2e-7 |
| rmse_d1, relative | 8.2e-9 | 1e-8 |
| G_u, relative | 5.5e-5 | 7e-5 |
| beta(t), abs, every 10 ms | 3.6e-5 rad | 4.5e-5 |
| delta(t) | 1.05e-6 rad/s | 1.3e-6 |
| d1_tilde(t) | 1.25e-7 rad/s^2 | 1.6e-7 |
| u(t) | 2.94e-4 N m | 3.7e-4 |

The largest signal deviations occur in the first second (the initial transient), so the
quick tier's 3 s run checks the signals with the same tolerances.
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import monolithic_reference as monolithic
import numpy as np
import pytest
from compiled_support import cached_run
from test_master import scenario_copy

from fascdf.sim.master import run_system
from fascdf.sim.results import compute_indexes
from fascdf.sim.scenario import load_scenario
from fascdf.sim.system import assemble

REFERENCE = Path(__file__).resolve().parent / "reference"
_spec = importlib.util.spec_from_file_location("reference_generate", REFERENCE / "generate.py")
generate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(generate)

INDEX_TOLERANCE = {"rmse_beta": 5e-5, "rmse_delta": 2e-7, "rmse_d1": 1e-8, "G_u": 7e-5}
SIGNAL_TOLERANCE = {"beta": 4.5e-5, "delta": 1.3e-6, "d1_tilde": 1.6e-7, "u": 3.7e-4}
COMMITTED = json.loads((REFERENCE / "indexes.json").read_text())


def reference_signals(name: str) -> np.ndarray:
    return np.loadtxt(REFERENCE / f"{name}.csv", delimiter=",", skiprows=1)


def compared_signals(result) -> dict[str, np.ndarray]:
    s = result.signals
    return {"beta": s["controller.beta"], "delta": s["plant.y_dot"] - s["observer.y_dot_hat"],
            "d1_tilde": s["plant.d1"] - s["observer.d1_hat"], "u": s["controller.u"]}


def our_run(name: str, fmu_dir: Path, folder: Path, stop_time: float | None = None) -> tuple:
    system = assemble(load_scenario(scenario_copy(name, fmu_dir, folder)), {}, stop_time)
    result = run_system(system)
    assert result.completed, result.error
    return system, result, compared_signals(result), compute_indexes(system, result)


def assert_signals_agree(name: str, result, signals: dict[str, np.ndarray],
                         tolerance: dict[str, float] | None = None) -> None:
    """The run's signals at the reference's rows within tolerance (default: the co-simulation's)."""
    tolerance = SIGNAL_TOLERANCE if tolerance is None else tolerance
    table = reference_signals(name)
    rows = table[table[:, 0] <= result.times[-1] + 1e-9]
    # our row k is t = k h; the reference's rows are every DECIMATION steps from t = DECIMATION h
    ours_at = np.arange(1, len(rows) + 1) * generate.DECIMATION
    assert np.allclose(result.times[ours_at], rows[:, 0], rtol=0, atol=1e-12)
    for column, key in enumerate(generate.SIGNALS, start=1):
        deviation = np.max(np.abs(signals[key][ours_at] - rows[:, column]))
        assert deviation <= tolerance[key], (name, key, deviation)


def test_scenarios_have_the_reference_parameters() -> None:
    """The reference's (alpha, r, d2) are those of scenarios/*.toml."""
    root = REFERENCE.parent.parent / "scenarios"
    for name, (alpha, r, with_d2) in generate.SCENARIOS.items():
        scenario = load_scenario(root / f"{name}.toml")
        parameters = {c: scenario.components[c].parameters for c in scenario.components}
        assert parameters["observer"].get("alpha", 2.0) == alpha
        assert parameters["controller"].get("r", 12.0) == r
        assert (parameters["plant"]["d2_shape"] != "none") == with_d2
        assert (scenario.stop_time, scenario.step) == (generate.STOP_TIME, generate.STEP)


@pytest.mark.parametrize("name", ["paper_sim_d2", pytest.param("paper_exp_case2", marks=pytest.mark.slow),
                                  pytest.param("paper_sim_no_d2", marks=pytest.mark.slow)])
def test_committed_reference_is_what_generate_writes(name: str) -> None:
    """A fresh monolithic solve gives the committed indexes (to 1e-8 relative: the solver runs
    at rtol 1e-10; measured here: identical) and the committed decimated signals (to 1e-9 of
    their scale: they are written with ten significant digits)."""
    alpha, r, with_d2 = generate.SCENARIOS[name]
    signals = monolithic.simulate(alpha, r, with_d2, generate.STOP_TIME, generate.STEP)
    for key, value in monolithic.indexes(signals, generate.STEP).items():
        assert value == pytest.approx(COMMITTED["scenarios"][name]["indexes"][key], rel=1e-8), key
    table = reference_signals(name)
    rows = slice(generate.DECIMATION - 1, None, generate.DECIMATION)
    for column, key in enumerate(generate.SIGNALS, start=1):
        assert np.allclose(table[:, column], signals[key][rows], rtol=1e-9, atol=1e-12), key


def test_first_seconds_follow_the_reference(fmu_dir: Path, tmp_path: Path) -> None:
    _, result, signals, _ = our_run("paper_sim_d2", fmu_dir, tmp_path, stop_time=3.0)
    assert_signals_agree("paper_sim_d2", result, signals)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(generate.SCENARIOS))
def test_paper_scenario_matches_the_reference(name: str, compiled_trees: dict[int, Path]) -> None:
    # the session's run of the scenario (the same FMUs' bytes as fmu_dir), shared with tests/test_compiled_system.py
    _, result, indexes = cached_run(compiled_trees[2], name)
    signals = compared_signals(result)
    for key, value in COMMITTED["scenarios"][name]["indexes"].items():
        assert abs(indexes[key] - value) <= INDEX_TOLERANCE[key] * abs(value), (key, indexes[key], value)
    assert_signals_agree(name, result, signals)
