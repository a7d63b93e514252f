"""The continuous mode's joint event iteration (issue 20, item 3): an event of one component is an
event of the whole system, as in a flattened Modelica model. Two latches of our own
(tests/me_c_fmus.py LATCH, FMI 2 and FMI 3): `switch` changes its discrete q at a time event
(t_switch), `follower` latches its input q = (u > 0.5) at every event, wired switch.q ->
follower.u. The follower must take the switch's new q in the same event iteration (aa525c9 ran
each component's iteration alone, the connections only afterwards: the follower never saw it and
its x stayed 0). Checked against the closed form x = max(0, t - t_switch) for both, the number of
event iterations the FMUs counted, both loops (Python and compiled) bit for bit, and a feedback
that never settles: the bounded iteration's error names the components and the time.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from compiled_support import have_compiler
from me_c_fmus import LATCH, build_me_fmu

from fascdf.cli import main
from fascdf.fmi.model_exchange import MAX_EVENT_ITERATIONS
from fascdf.sim.master import run_system
from fascdf.sim.scenario import load_scenario
from fascdf.sim.system import assemble

T_SWITCH = 0.25   # between communication points (step 0.1): the solver stops there
#: largest |x - max(0, t - t_switch)| over the samples, both components, both loops: measured 0 (RK4
#: on a piecewise constant derivative, sub-steps of 0.05 s and the stop at 0.25 s: sums of binary
#: fractions close to them, rounded alike)
EXACT_TOLERANCE = 0.0


@pytest.fixture(scope="module")
def latches(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    folder = tmp_path_factory.mktemp("latch")
    return {version: build_me_fmu(folder, LATCH, version, f"Latch{version}") for version in (2, 3)}


def latch_scenario(latches: dict[int, Path], folder: Path, connections: str) -> Path:
    path = folder / "latches.toml"
    path.write_text(f"""name = "latches"
connections = [{connections}]
[experiment]
stop_time = 1.0
step = 0.1
mode = "continuous"
solver = "rk4"
max_substep = 0.05
[components.switch]
fmu = "{latches[2].as_posix()}"
parameters = {{ t_switch = {T_SWITCH} }}
[components.follower]
fmu = "{latches[3].as_posix()}"
[record]
signals = ["*"]
""")
    return path


def runs(path: Path) -> tuple:
    results = []
    for loop in ("python", "native"):
        system = assemble(load_scenario(path), {}, None)
        results.append(run_system(system, loop=loop))
    return tuple(results)


pytestmark = pytest.mark.skipif(not have_compiler(), reason="no C compiler ($CC or cc)")


def test_one_components_event_reaches_the_other_in_the_same_iteration(latches: dict[int, Path],
                                                                        tmp_path: Path) -> None:
    python, native = runs(latch_scenario(latches, tmp_path, '"switch.q -> follower.u"'))
    assert python.completed and native.completed, (python.error, native.error)
    assert (python.loop, native.loop) == ("python", "native") and python.mode == "continuous"
    times = python.times
    expected = np.maximum(0.0, times - T_SWITCH)
    for name in ("switch.x", "follower.x"):
        error = float(np.max(np.abs(python.signals[name] - expected)))
        print(f"{name}: |x - closed form| {error:.3g}")
        assert error <= EXACT_TOLERANCE, name
    assert np.array_equal(python.signals["follower.q"], (times >= T_SWITCH).astype(float))
    # one update each at initialisation, then two passes at t_switch: the first changes both
    # (the follower sees the switch's new q), the second finds nothing more to do
    assert python.signals["switch.updates"][-1] == python.signals["follower.updates"][-1] == 3
    for name, values in python.signals.items():
        assert np.array_equal(native.signals[name], values), name
    assert native.solvers == python.solvers and python.solvers["system"]["time_events"] == 1


def test_a_feedback_that_never_settles_is_an_error_naming_the_components(latches: dict[int, Path],
                                                                          tmp_path: Path, capsys) -> None:
    """switch.q -> follower.u and follower.q -> switch.u: q_switch = 1 XOR q_follower from
    t_switch on, q_follower = q_switch: every pass flips both."""
    path = latch_scenario(latches, tmp_path, '"switch.q -> follower.u", "follower.q -> switch.u"')
    python, native = runs(path)
    assert python.status == native.status == "failed", (python.status, native.status)
    assert python.error == native.error
    assert python.error.startswith("system at t = 0.25 s: ")
    assert f"more than {MAX_EVENT_ITERATIONS} event iterations" in python.error
    assert "switch, follower still asking" in python.error or "follower, switch still asking" in python.error
    assert python.steps_done == native.steps_done == 2
    for name, values in python.signals.items():
        assert np.array_equal(native.signals[name], values), name
    assert main(["run", str(path), "--out", str(tmp_path / "run"), "--no-figures", "--quiet"]) == 1
    assert "event iterations" in capsys.readouterr().err
