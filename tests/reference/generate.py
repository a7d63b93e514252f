"""Write the committed reference of the paper scenarios (run: python tests/reference/generate.py).

The reference is the independent monolithic simulation (tests/monolithic_reference.py:
continuous plant, observer and control law in one DOP853 solve at rtol 1e-10), which shares
no code with the blocks. For each paper scenario it writes

- `<scenario>.csv`: the signals beta, delta, d1_tilde, u decimated to every DECIMATION-th
  communication point (t = 10 ms, 20 ms, ...), ten significant digits;
- `indexes.json`: the four indexes over all 300,000 samples t_i = i T*, i = 1..N (docs/paper-notes.md, C5),
  with the settings and library versions that produced them.

tests/test_reference.py runs the co-simulation against these files.
"""
from __future__ import annotations

import json
import sys
from importlib.metadata import version
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import monolithic_reference as monolithic  # noqa: E402

#: scenario -> (alpha, r, with d2): the parameters of scenarios/*.toml (checked by the tests)
SCENARIOS = {
    "paper_sim_d2": (2.0, 12.0, True),
    "paper_sim_no_d2": (2.0, 12.0, False),
    "paper_exp_case1": (2.0, 12.0, True),
    "paper_exp_case2": (1.5, 10.0, True),
}
STOP_TIME, STEP, DECIMATION = 30.0, 1e-4, 100
SIGNALS = ("beta", "delta", "d1_tilde", "u")


def main() -> int:
    document: dict = {
        "what": "indexes of the monolithic reference (tests/monolithic_reference.py) over t_i = i T*, i = 1..N",
        "stop_time": STOP_TIME, "step": STEP, "decimation": DECIMATION,
        "solver": "scipy.integrate.solve_ivp DOP853, rtol 1e-10, atol 1e-12, piecewise between d2 kinks",
        "versions": {name: version(name) for name in ("numpy", "scipy")},
        "scenarios": {},
    }
    for name, (alpha, r, with_d2) in SCENARIOS.items():
        signals = monolithic.simulate(alpha, r, with_d2, STOP_TIME, STEP)
        document["scenarios"][name] = {"alpha": alpha, "r": r, "d2": with_d2,
                                       "indexes": monolithic.indexes(signals, STEP)}
        rows = slice(DECIMATION - 1, None, DECIMATION)   # t = DECIMATION * STEP, 2 * ..., STOP_TIME
        table = np.column_stack([signals["time"][rows], *(signals[s][rows] for s in SIGNALS)])
        path = HERE / f"{name}.csv"
        with open(path, "w") as handle:
            handle.write(",".join(("time", *SIGNALS)) + "\n")
            np.savetxt(handle, table, delimiter=",", fmt="%.10g")
        print(f"wrote {path.name}: {len(table)} rows")
    (HERE / "indexes.json").write_text(json.dumps(document, indent=2) + "\n")
    print("wrote indexes.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
