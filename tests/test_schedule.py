"""The schedule derived from declared dependencies: zero-delay feedthrough chains, held
links, and named algebraic loops."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from toy_blocks import build_toy_fmus

from fascdf.cli import main
from fascdf.sim.master import run_system
from fascdf.sim.scenario import load_scenario
from fascdf.sim.system import assemble


@pytest.fixture(scope="module")
def toys(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return build_toy_fmus(tmp_path_factory.mktemp("toys"))


def write_scenario(folder: Path, toys: dict[str, Path], components: dict[str, str],
                   connections: list[str], stop: float = 0.1, step: float = 0.01) -> Path:
    lines = [f"connections = {connections!r}".replace("'", '"'), "",
             "[experiment]", f"stop_time = {stop}", f"step = {step}", ""]
    for name, model in components.items():
        lines += [f"[components.{name}]", f'fmu = "{toys[model].as_posix()}"', ""]
    path = folder / "toy.toml"
    path.write_text("\n".join(lines))
    return path


def test_feedthrough_chain_has_zero_delay(toys: dict[str, Path], tmp_path: Path) -> None:
    path = write_scenario(tmp_path, toys, {"g2": "ToyGain", "g1": "ToyGain", "src": "ToySource"},
                          ["src.y -> g1.u", "g1.y -> g2.u"])
    system = assemble(load_scenario(path))
    assert system.schedule.step_order == ["src", "g1", "g2"]  # derived, not scenario order
    assert all(link.direct for link in system.schedule.links)
    result = run_system(system)
    assert result.completed, result.error
    expected = 4.0 * np.sin(result.times)  # k = 2 twice, same communication point
    np.testing.assert_allclose(result.signals["g2.y"], expected, rtol=0, atol=1e-15)


def test_link_into_no_feedthrough_input_is_held(toys: dict[str, Path], tmp_path: Path) -> None:
    path = write_scenario(tmp_path, toys, {"src": "ToySource", "d": "ToyDelay"}, ["src.y -> d.u"])
    system = assemble(load_scenario(path))
    assert [link.direct for link in system.schedule.links] == [False]
    result = run_system(system)
    # d.y(t_k+1) = u held over [t_k, t_k+1] = src.y(t_k)
    np.testing.assert_allclose(result.signals["d.y"][1:], np.sin(result.times[:-1]), rtol=0, atol=1e-15)
    assert result.signals["d.y"][0] == 0.0


def test_initialisation_gives_consistent_inputs(toys: dict[str, Path], tmp_path: Path) -> None:
    """At t = 0 a feedthrough output reflects its input's initial value, not a zero."""
    path = write_scenario(tmp_path, toys, {"g": "ToyGain", "d": "ToyDelay", "src": "ToySource"},
                          ["d.y -> g.u", "src.y -> d.u"])
    system = assemble(load_scenario(path), {"g.k": "3"})
    result = run_system(system)
    assert result.completed, result.error
    np.testing.assert_allclose(result.signals["g.y"], 3.0 * result.signals["d.y"], rtol=0, atol=1e-15)


def test_algebraic_loop_is_named(toys: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = write_scenario(tmp_path, toys, {"g1": "ToyGain", "g2": "ToyGain"}, ["g1.y -> g2.u", "g2.y -> g1.u"])
    assert main(["explain", str(path)]) == 2
    message = capsys.readouterr().err
    assert message.count("\n") == 1
    assert "algebraic loop" in message
    for variable in ("g1.y", "g2.u", "g2.y", "g1.u"):
        assert variable in message


def test_loop_through_a_delay_is_fine(toys: dict[str, Path], tmp_path: Path) -> None:
    path = write_scenario(tmp_path, toys, {"g": "ToyGain", "d": "ToyDelay"}, ["g.y -> d.u", "d.y -> g.u"])
    system = assemble(load_scenario(path))
    assert system.schedule.step_order == ["d", "g"]
    assert run_system(system).completed


def test_explain_prints_order_and_delays(toys: dict[str, Path], tmp_path: Path,
                                         capsys: pytest.CaptureFixture) -> None:
    path = write_scenario(tmp_path, toys, {"src": "ToySource", "g": "ToyGain", "d": "ToyDelay"},
                          ["src.y -> g.u", "g.y -> d.u"])
    assert main(["explain", str(path)]) == 0
    text = capsys.readouterr().out
    assert "src.y -> g.u: 0 steps" in text
    assert "g.y -> d.u: held from t_k" in text
    assert text.index("1. src") < text.index("2. g") < text.index("3. d")


def test_time_grid_is_an_integer_count(toys: dict[str, Path], tmp_path: Path) -> None:
    # 0.1 / 0.01 is 10.000000000000002 in floating point: still exactly 10 steps, and the
    # last communication point is computed as start + 10 h, not accumulated.
    path = write_scenario(tmp_path, toys, {"src": "ToySource"}, [], stop=0.7, step=0.1)
    system = assemble(load_scenario(path))
    assert system.steps == 7
    result = run_system(system)
    assert result.times[-1] == 7 * 0.1
    assert math.isclose(result.signals["src.y"][-1], math.sin(7 * 0.1), abs_tol=1e-15)
