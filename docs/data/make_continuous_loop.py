"""Write docs/data/continuous_loop.json: the continuous paper loop against the sampled one and
the monolithic reference (issue 19; docs/results.md).

    python docs/data/make_continuous_loop.py          # about 1 min on 2 cores

It builds the compiled FMUs (FMI 2) into a temporary folder and runs `paper_sim_d2_c` (30 s at
1e-4 s) through the master (`run_system`):
- sampled: the co-simulation of the blocks' Co-Simulation sides (u held over each step);
- continuous: `--continuous`, their Model Exchange sides integrated together (RK4 at 1e-4 s,
  the compiled continuous loop; u continuous, as in the reference).
For each: the indexes relative to tests/reference/indexes.json, the largest |signal -
reference| over the reference's decimated rows (every 10 ms) and the solver's statistics.
Then `python docs/generate.py` puts the numbers into the docs.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from data_file import header, write

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).resolve().parent / "continuous_loop.json"
RUNS = {"sampled": False, "continuous": True}


def main() -> int:
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "tests"))
    import json

    from test_reference import compared_signals, generate, reference_signals

    from fascdf.sim.master import run_system
    from fascdf.sim.results import compute_indexes
    from fascdf.sim.scenario import load_scenario
    from fascdf.sim.system import assemble
    from fascdf.tools.build.compiled import build_all_compiled

    reference = json.loads((ROOT / "tests" / "reference" / "indexes.json").read_text())
    expected = reference["scenarios"]["paper_sim_d2"]["indexes"]
    table = reference_signals("paper_sim_d2")
    document = header("paper_sim_d2_c sampled and --continuous against the monolithic reference "
                      "(docs/data/make_continuous_loop.py)", ("fmpy", "numpy"))
    document["stop_time"], document["step"] = 30.0, 1e-4
    document["runs"] = {}
    with tempfile.TemporaryDirectory() as folder:
        work = Path(folder)
        build_all_compiled(work / "fmus", 2)
        for name in ("paper_sim_d2", "paper_sim_d2_c"):
            text = (ROOT / "scenarios" / f"{name}.toml").read_text()
            (work / f"{name}.toml").write_text(text.replace('"{fmus}/', f'"{(work / "fmus").as_posix()}/'))
        for run, continuous in RUNS.items():
            system = assemble(load_scenario(work / "paper_sim_d2_c.toml"), {}, continuous=continuous)
            result = run_system(system)
            assert result.completed, result.error
            indexes = compute_indexes(system, result)
            signals = compared_signals(result)
            rows = np.arange(1, len(table) + 1) * generate.DECIMATION
            deviations = {key: float(np.max(np.abs(signals[key][rows] - table[:, column])))
                          for column, key in enumerate(generate.SIGNALS, start=1)}
            document["runs"][run] = {
                "mode": result.mode, "loop": result.loop, "solver": result.solvers.get("system"),
                "indexes": indexes, "relative_to_reference": {k: (indexes[k] - v) / v for k, v in expected.items()},
                "signal_max_abs_deviation": deviations}
            print(run, document["runs"][run]["relative_to_reference"], deviations)
    return write(OUT, document)


if __name__ == "__main__":
    raise SystemExit(main())
