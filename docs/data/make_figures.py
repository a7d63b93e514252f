"""Write docs/figures/sim_*.png and exp_*.png: the paper's Figures 2-7, runs overlaid.

    python docs/data/make_figures.py          # four 30 s runs: about 3 min on 2 cores

It builds the FMUs into a temporary folder, runs the four paper scenarios through the master
(`run_system`, 30 s at 1e-4 s) and draws each figure of the scenarios' [[figures]] with the
code `fascdf run` and `fascdf plot` use (fascdf.sim.figures):
- sim_figN_*.png: paper_sim_d2 against paper_sim_no_d2 (with and without d2, Section 5.1);
- exp_figN_*.png: paper_exp_case1 against paper_exp_case2 (Table 1's two cases, Section 5.2).
The error figures have a second panel with the last 5 s, where the residual sets are.
`fascdf plot results/paper_sim_d2 results/paper_sim_no_d2` draws the same from two run folders.
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "figures"
DPI = 150
PAIRS = {
    "sim_": (("paper_sim_d2", "with $d_2$"), ("paper_sim_no_d2", "without $d_2$")),
    "exp_": (("paper_exp_case1", r"case 1 ($\alpha = 2$, $r = 12$)"),
             ("paper_exp_case2", r"case 2 ($\alpha = 1.5$, $r = 10$)")),
}


def main() -> int:
    sys.path.insert(0, str(ROOT))
    from fascdf.sim.figures import PlottedRun, write_figures
    from fascdf.sim.locations import FMU_DIR_VARIABLE
    from fascdf.sim.master import run_system
    from fascdf.sim.scenario import load_scenario
    from fascdf.sim.system import assemble
    from fascdf.tools.build.pythonfmu2 import build_all

    folder = ROOT / "scenarios"
    with tempfile.TemporaryDirectory(prefix="fascdf_figures_") as work:
        fmu_dir = Path(work) / "fmus"
        build_all(fmu_dir)
        os.environ[FMU_DIR_VARIABLE] = str(fmu_dir)  # the scenarios' {fmus}/ (fascdf.sim.locations)
        for prefix, pair in PAIRS.items():
            runs, specs = [], None
            for name, label in pair:
                system = assemble(load_scenario(folder / f"{name}.toml"))
                result = run_system(system)
                if not result.completed:
                    raise SystemExit(f"{name}: {result.error}")
                runs.append(PlottedRun(label, result.times, result.signals))
                specs = specs or system.scenario.figure_specs
                print(f"ran {name}: {result.steps_done} steps in {result.wall_time:.1f} s", flush=True)
            for path in write_figures(OUT, specs, runs, "png", DPI, prefix):
                print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
