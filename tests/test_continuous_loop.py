"""The continuous paper loop (issue 19, item 3): `fascdf run paper_sim_d2_c --continuous`
integrates the Model Exchange sides of the compiled blocks together (RK4 at the output
interval, in the compiled continuous loop, c/master_loop/continuous_loop.c), so u is
continuous as in the monolithic reference (tests/reference/), and the observer's y_dot_hat is
the paper's z2_hat - (sigma/a) y with the measured y (docs/paper-notes.md C7).

- the compiled continuous loop gives the Python continuous loop's bits (its reference), FMI 2 and 3;
- the indexes against the reference: tolerances from the measured agreement (below);
- the Co-Simulation side keeps its schedule (y_dot_hat's feedthrough orders nothing);
- failures and bad input as the Python loop reports them.

The FMUs are the session's (conftest.compiled_trees); runs are short but the 30 s one (slow).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from compiled_support import have_compiler
from test_reference import COMMITTED, assert_signals_agree, compared_signals

from fascdf.cli import main
from fascdf.errors import UserError
from fascdf.sim.master import run_system
from fascdf.sim.results import compute_indexes
from fascdf.sim.scenario import load_scenario
from fascdf.sim.system import assemble

pytestmark = pytest.mark.skipif(not have_compiler(), reason="no C compiler ($CC or cc)")

#: |continuous index - reference| / reference over 30 s, measured (RK4 at 1e-4 s against DOP853 at
#: rtol 1e-10; docs/data/continuous_loop.json): rmse_beta 3.6e-13, rmse_delta 2.2e-14, rmse_d1
#: 2.7e-15, G_u 4.3e-13 (the sampled loop: 3.6e-5, 1.6e-7, 7.3e-9, 5.2e-5); plus about a quarter
INDEX_TOLERANCE = {"rmse_beta": 4.6e-13, "rmse_delta": 2.8e-14, "rmse_d1": 3.4e-15, "G_u": 5.5e-13}
#: the first 3 s against the reference's decimated signals (written with ten significant digits,
#: which is most of what is left: delta and d1~ are half a unit of their last digit), measured:
#: beta 5.2e-11 rad, delta 4.8e-10 rad/s, d1~ 5.0e-10 rad/s^2, u 7.1e-11 N m; plus about a quarter
SIGNAL_TOLERANCE = {"beta": 6.6e-11, "delta": 6e-10, "d1_tilde": 6.3e-10, "u": 9e-11}


def paper_c(tree: Path) -> Path:
    return tree / "scenarios" / "paper_sim_d2_c.toml"


def continuous_run(tree: Path, stop_time: float, loop: str = "auto", overrides: dict[str, str] | None = None):
    system = assemble(load_scenario(paper_c(tree)), overrides or {}, stop_time, continuous=True)
    return system, run_system(system, loop=loop)


def test_continuous_mode_takes_the_model_exchange_side(compiled_trees: dict[int, Path]) -> None:
    system = assemble(load_scenario(paper_c(compiled_trees[2])), {}, 0.01, continuous=True)
    assert system.mode == "continuous" and all(i.model_exchange for i in system.interfaces.values())
    assert system.continuous_solver.solver == "rk4"
    sampled = assemble(load_scenario(paper_c(compiled_trees[2])), {}, 0.01)
    assert not any(i.model_exchange for i in sampled.interfaces.values())


@pytest.mark.parametrize("version", [2, 3])
def test_compiled_continuous_loop_gives_the_python_loops_bits(compiled_trees: dict[int, Path], version: int) -> None:
    """0.4 s: two of d2's kinks (0.125 s, 0.375 s), each a time event at a communication point."""
    _, native = continuous_run(compiled_trees[version], 0.4)
    _, python = continuous_run(compiled_trees[version], 0.4, loop="python")
    assert native.completed and python.completed, (native.error, python.error)
    assert (native.loop, python.loop) == ("native", "python") and native.mode == "continuous"
    assert native.signals.keys() == python.signals.keys()
    for name, values in python.signals.items():
        assert np.array_equal(native.signals[name], values), name
    assert native.solvers == python.solvers
    assert native.solvers["system"]["time_events"] == 2 and native.solvers["system"]["steps"] == 4000


def test_first_seconds_follow_the_reference(compiled_trees: dict[int, Path]) -> None:
    _, result = continuous_run(compiled_trees[2], 3.0)
    assert result.completed and result.loop == "native", result.error
    signals = compared_signals(result)
    assert_signals_agree("paper_sim_d2", result, signals, SIGNAL_TOLERANCE)


@pytest.mark.slow
def test_continuous_paper_loop_agrees_with_the_reference(compiled_trees: dict[int, Path]) -> None:
    system, result = continuous_run(compiled_trees[2], 30.0)
    assert result.completed and result.loop == "native", result.error
    indexes = compute_indexes(system, result)
    expected = COMMITTED["scenarios"]["paper_sim_d2"]["indexes"]
    deviations = {k: (indexes[k] - v) / v for k, v in expected.items()}
    print(f"continuous against the reference: {deviations}; solver {result.solvers['system']}")
    for key, deviation in deviations.items():
        assert abs(deviation) <= INDEX_TOLERANCE[key], (key, deviation)
    assert result.solvers["system"]["time_events"] == 120   # the kinks at 0.125 s + k 0.25 s before 30 s


def test_co_simulation_schedule_is_unchanged(compiled_trees: dict[int, Path]) -> None:
    """The compiled observer's y_dot_hat feeds through from y in Model Exchange only (fascdf's
    <CoSimulationDependencies> annotation): the Co-Simulation schedule is the pythonfmu twins',
    plant.y -> observer.y held; in the continuous mode it is direct (the observer after the plant)."""
    compiled = assemble(load_scenario(paper_c(compiled_trees[2])), {}, 0.01).schedule
    twins = assemble(load_scenario(compiled_trees[2] / "scenarios" / "paper_sim_d2.toml"), {}, 0.01).schedule
    assert compiled.step_order == twins.step_order == ["plant", "observer", "controller"]
    assert [(str(link.connection), link.direct, link.reason) for link in compiled.links] == \
        [(str(link.connection), link.direct, link.reason) for link in twins.links]
    continuous = assemble(load_scenario(paper_c(compiled_trees[2])), {}, 0.01, continuous=True).schedule
    assert continuous.step_order == ["plant", "observer", "controller"]
    assert {str(link.connection): link.direct for link in continuous.links}["plant.y -> observer.y"]


def test_divergence_is_reported_as_the_python_loop_does(compiled_trees: dict[int, Path], tmp_path: Path) -> None:
    tree = compiled_trees[2]
    path = tmp_path / "tight.toml"   # paper_sim_d2_c with a bound that y_dot leaves at about 0.05 s
    text = paper_c(tree).read_text().replace('"../fmus/', f'"{(tree / "fmus").as_posix()}/')
    base = (tree / "scenarios" / "paper_sim_d2.toml").as_posix()
    text = text.replace('extends = "paper_sim_d2.toml"', f'extends = "{base}"')
    path.write_text(text + '\n[divergence]\nbounds = { "plant.y_dot" = 1.0 }\n')
    results = []
    for loop in ("auto", "python"):
        system = assemble(load_scenario(path), {}, 0.5, continuous=True)
        results.append(run_system(system, loop=loop))
    native, python = results
    assert (native.loop, python.loop) == ("native", "python")
    assert native.status == python.status == "diverged" and native.error == python.error
    assert "plant.y_dot" in native.error and native.steps_done == python.steps_done > 0
    for name, values in python.signals.items():
        assert np.array_equal(native.signals[name], values), name


def test_native_loop_refuses_cvode(compiled_trees: dict[int, Path]) -> None:
    system = assemble(load_scenario(paper_c(compiled_trees[2])), {}, 0.01, continuous=True)
    cvode = type(system.continuous_solver)(solver="cvode")
    import dataclasses

    system = dataclasses.replace(system, continuous_solver=cvode)
    with pytest.raises(UserError, match="rk4 only"):
        run_system(system, loop="native")


def test_fascdf_run_continuous_records_the_mode(compiled_trees: dict[int, Path], tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["run", str(paper_c(compiled_trees[2])), "--continuous", "--stop-time", "0.2", "--out", str(out),
                 "--no-figures", "--quiet"]) == 0
    run = json.loads((out / "metrics.json").read_text())["run"]
    assert run["mode"] == "continuous" and run["solvers"]["system"]["solver"] == "rk4"
    assert run["solvers"]["system"]["time_events"] == 1
