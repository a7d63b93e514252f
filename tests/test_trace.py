"""The opt-in FMI call trace (FASCDF_FMI_TRACE, fascdf/fmi/trace.py)."""
from __future__ import annotations

from pathlib import Path

import pytest
from test_master import scenario_copy

from fascdf.sim.master import run_system
from fascdf.sim.scenario import load_scenario
from fascdf.sim.system import assemble


def test_every_fmi_call_is_traced_when_asked(fmu_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    trace = tmp_path / "trace.log"
    monkeypatch.setenv("FASCDF_FMI_TRACE", str(trace))
    system = assemble(load_scenario(scenario_copy("paper_sim_d2", fmu_dir, tmp_path)), {}, 0.0003)
    result = run_system(system)
    assert result.completed and result.loop == "python"   # traced calls are Python wrappers
    lines = trace.read_text().splitlines()
    for component in ("plant", "observer", "controller"):
        mine = [line for line in lines if line.startswith(f"{component}: ")]
        # fmpy's logger for the calls through its wrappers, ours for the hot calls
        assert any("fmi2Instantiate" in line for line in mine)
        assert any("fmi2ExitInitializationMode" in line for line in mine)
        assert sum("fmi2DoStep(" in line for line in mine) == 3  # three steps
        assert all(line.endswith("-> OK") for line in mine if "fmi2DoStep(" in line)
    assert any(line.startswith("controller: fmi2SetReal(") for line in lines)


def test_no_trace_without_the_variable(fmu_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("FASCDF_FMI_TRACE", raising=False)
    system = assemble(load_scenario(scenario_copy("paper_sim_d2", fmu_dir, tmp_path)), {}, 0.0003)
    result = run_system(system)
    assert result.completed and result.loop == "native"   # untraced: the compiled loop can take it
    assert not list(tmp_path.glob("*.log"))
