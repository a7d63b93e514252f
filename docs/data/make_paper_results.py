"""Write docs/data/paper_results.json: the Section 5 figures that docs/results.md shows.

    python docs/data/make_paper_results.py          # about 5 min on 2 cores

It builds the FMUs into a temporary folder and runs, through the master (`run_system`):
- the four paper scenarios (30 s at 1e-4 s): their indexes, the tails of paper_sim_no_d2
  (largest |beta|, |delta|, |d1 - d1_hat| over the last 5 s) and the RMS of the d1 error over
  0-2 s and 15-30 s of both experiment cases;
- paper_sim_d2 with alpha = 1.5, 2, 4, 8, 32 (r = 12) and with r = 24 (alpha = 2): the RMS
  of beta, delta and the d1 error over the last 15 s, beside the steady state of the error
  dynamics (24) predicted in the frequency domain (independent of the co-simulation).
- paper_sim_no_d2 with the observer's input_hold "zoh" and "extrapolate" at 1e-4 s and 1e-3 s:
  the largest |delta| and |d1 - d1_hat| over the last 5 s (observer_fmu/README.md).
Then `python docs/generate.py` puts the numbers into the docs.
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np
from data_file import header, write

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).resolve().parent / "paper_results.json"
SCENARIOS = ("paper_sim_d2", "paper_sim_no_d2", "paper_exp_case1", "paper_exp_case2")
ALPHAS = (1.5, 2.0, 4.0, 8.0, 32.0)


def predicted_tail_rms(alpha: float) -> dict[str, float]:
    """Steady-state RMS of delta (= z2~) and d1~ under the 2 Hz triangle d2 of peak 2, from the
    frequency response of (24): Y~' = (F - L C) Y~ + E d2 (odd harmonics 8 A / (pi k)^2)."""
    from observer_fmu.cdf_observer import design_observer

    design = design_observer(2, [[0.0, 1.0], [-1.0, 0.0]], [0.0, 1.0], alpha=alpha)
    power = np.zeros(design.n)
    for k in range(1, 800, 2):
        omega = 2 * np.pi * 2.0 * k
        gain = np.linalg.solve(1j * omega * np.eye(design.n) - design.error_matrix, design.E)
        power += (np.abs(gain) * 2.0 * 8.0 / (np.pi * k) ** 2) ** 2 / 2
    rms = np.sqrt(power)
    return {"delta": float(rms[1]), "d1": float(rms[3])}


def window_rms(times: np.ndarray, values: np.ndarray, start: float, stop: float) -> float:
    mask = (times > start + 1e-9) & (times <= stop + 1e-9)
    return float(np.sqrt(np.mean(np.square(values[mask]))))


def main() -> int:
    sys.path.insert(0, str(ROOT))
    from fascdf.sim.locations import FMU_DIR_VARIABLE
    from fascdf.sim.master import run_system
    from fascdf.sim.results import compute_indexes
    from fascdf.sim.scenario import load_scenario
    from fascdf.sim.system import assemble
    from fascdf.tools.build.pythonfmu2 import build_all

    document: dict = {
        **header("Section 5 figures of the co-simulation (docs/results.md); written by docs/data/make_paper_results.py",
                 ("fascdf", "fmpy", "pythonfmu", "numpy", "scipy")),
        "scenarios": {}, "alpha_tails": {}, "r_tails": {}, "input_hold": {},
    }
    folder = ROOT / "scenarios"
    with tempfile.TemporaryDirectory(prefix="fascdf_paper_results_") as work:
        fmu_dir = Path(work) / "fmus"
        build_all(fmu_dir)
        os.environ[FMU_DIR_VARIABLE] = str(fmu_dir)  # the scenarios' {fmus}/ (fascdf.sim.locations)

        def run(name: str, overrides: dict[str, str] | None = None, step: float | None = None):
            system = assemble(load_scenario(folder / f"{name}.toml"), overrides or {}, None, step)
            result = run_system(system)
            if not result.completed:
                raise SystemExit(f"{name}: {result.error}")
            s = result.signals
            errors = {"beta": s["controller.beta"], "delta": s["plant.y_dot"] - s["observer.y_dot_hat"],
                      "d1": s["plant.d1"] - s["observer.d1_hat"]}
            return system, result, errors

        for name in SCENARIOS:
            system, result, errors = run(name)
            entry = {"indexes": compute_indexes(system, result), "steps": result.steps_done,
                     "step": system.step, "stop_time": system.stop_time}
            t = result.times
            if name == "paper_sim_no_d2":
                tail = t > t[-1] - 5.0 + 1e-9
                entry["tail_5s_max_abs"] = {k: float(np.max(np.abs(v[tail]))) for k, v in errors.items()}
            if name.startswith("paper_exp"):
                entry["d1_error_rms"] = {"0-2 s": window_rms(t, errors["d1"], 0.0, 2.0),
                                         "15-30 s": window_rms(t, errors["d1"], 15.0, 30.0)}
            document["scenarios"][name] = entry
            print(f"{name}: {entry['indexes']}", flush=True)
        for alpha in ALPHAS:
            _, result, errors = run("paper_sim_d2", {"observer.alpha": repr(alpha)})
            t = result.times
            document["alpha_tails"][repr(alpha)] = {
                "simulated": {k: window_rms(t, v, 15.0, 30.0) for k, v in errors.items()},
                "predicted": predicted_tail_rms(alpha)}
            print(f"alpha {alpha}: {document['alpha_tails'][repr(alpha)]}", flush=True)
        for r in (12.0, 24.0):
            _, result, errors = run("paper_sim_d2", {"controller.r": repr(r)})
            document["r_tails"][repr(r)] = {"beta": window_rms(result.times, errors["beta"], 15.0, 30.0)}
        for hold in ("zoh", "extrapolate"):
            for step in (1e-4, 1e-3):
                _, result, errors = run("paper_sim_no_d2", {"observer.input_hold": hold}, step)
                tail = result.times > result.times[-1] - 5.0 + 1e-9
                document["input_hold"][f"{hold} {step:g}"] = {
                    "hold": hold, "step": step,
                    "tail_5s_max_abs": {k: float(np.max(np.abs(errors[k][tail]))) for k in ("delta", "d1")}}
                print(f"input_hold {hold} at {step:g} s: {document['input_hold'][f'{hold} {step:g}']}", flush=True)
    return write(OUT, document)


if __name__ == "__main__":
    sys.exit(main())
