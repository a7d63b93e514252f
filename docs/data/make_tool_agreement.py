"""Write docs/data/tool_agreement.json: how the other builds and masters agree with ours.

    python docs/data/make_tool_agreement.py          # about 3 min on 2 cores

It builds every FMU (pythonfmu FMI 2 with fascdf's runtime, and the compiled twins) into a
temporary folder and measures, with the helpers the tests use (tests/compiled_support.py,
tests/test_ssp.py):
- compiled_replay: each compiled block fed, step by step, the inputs its pythonfmu twin
  received in paper_sim_d2 (30 s at 1e-4 s): max |difference| / max |signal| per output;
- compiled_system: every index of the four paper scenarios (30 s) with the three compiled
  blocks against the all-Python system, relative;
- ssp: paper_sim_d2 exported as SSP and run 2 s at 1e-4 s by fmpy's simulate_ssp and by OSP
  libcosim (libcosimpy), every index relative to our master.
Then `python docs/generate.py` puts the numbers into the docs.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from data_file import header, write

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).resolve().parent / "tool_agreement.json"
SCENARIOS = ("paper_sim_d2", "paper_sim_no_d2", "paper_exp_case1", "paper_exp_case2")
INDEXES = ("rmse_beta", "rmse_delta", "rmse_d1", "G_u")


def relative(theirs: dict[str, float], ours: dict[str, float]) -> dict[str, float]:
    return {key: (theirs[key] - ours[key]) / ours[key] for key in INDEXES}


def main() -> int:
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "tests"))
    from compiled_support import COMPONENT_OF, cached_run, make_tree, relative_difference, replay
    from test_ssp import LIBCOSIM_SCRIPT

    from fascdf.cli import main as fascdf_main
    from fascdf.sim.master import run_system
    from fascdf.sim.results import compute_indexes
    from fascdf.sim.scenario import load_scenario
    from fascdf.sim.system import assemble
    from fascdf.tools.build.compiled import build_all_compiled
    from fascdf.tools.build.pythonfmu2 import build_all

    document: dict = {
        **header("agreement of the compiled builds and of other masters with ours; written by "
                "docs/data/make_tool_agreement.py",
                 ("fascdf", "fmpy", "numpy", "scipy", "libcosimpy")),
        "compiled_replay": {}, "compiled_system": {}, "ssp": {},
    }
    with tempfile.TemporaryDirectory(prefix="fascdf_agreement_") as work_name:
        work = Path(work_name)
        build_all(work / "python")
        build_all_compiled(work / "compiled", 2)
        tree = make_tree(work / "tree", work / "python", work / "compiled")
        for block, component in COMPONENT_OF.items():
            system, result, _ = cached_run(tree, "paper_sim_d2")
            outputs = replay(tree / "fmus" / f"{block}C.fmu", component, system, result, work / "unpack")
            document["compiled_replay"][f"{block}C"] = {
                name: relative_difference(values, result.signals[f"{component}.{name}"])
                for name, values in outputs.items()}
            print(f"{block}C: worst {max(document['compiled_replay'][f'{block}C'].values()):.2e}", flush=True)
        for name in SCENARIOS:
            ours = cached_run(tree, name)[2]
            compiled = cached_run(tree, name, compiled=True)[2]
            document["compiled_system"][name] = relative(compiled, ours)
            print(f"{name}: compiled against Python {document['compiled_system'][name]}", flush=True)

        scenario, ssp = tree / "scenarios" / "paper_sim_d2.toml", work / "paper_sim_d2.ssp"
        if fascdf_main(["export-ssp", str(scenario), str(ssp)]) != 0:
            raise SystemExit("export-ssp failed")
        stop, step = 2.0, 1e-4
        system = assemble(load_scenario(scenario), {}, stop, step)
        ours = compute_indexes(system, run_system(system))
        from fmpy.ssp.simulation import simulate_ssp

        result = simulate_ssp(str(ssp), stop_time=stop, step_size=step)

        def samples(name: str) -> np.ndarray:
            return np.asarray(result[name][1:])

        def rms(values: np.ndarray) -> float:
            return float(np.sqrt(np.mean(np.square(values))))

        fmpy_indexes = {"rmse_beta": rms(samples("controller.beta")),
                        "rmse_delta": rms(samples("plant.y_dot") - samples("observer.y_dot_hat")),
                        "rmse_d1": rms(samples("plant.d1") - samples("observer.d1_hat")),
                        "G_u": step * float(np.sum(np.square(samples("controller.u"))))}
        script = work / "run_libcosim.py"
        script.write_text(LIBCOSIM_SCRIPT)
        done = subprocess.run([sys.executable, str(script), str(ssp), str(stop), str(step)], capture_output=True,
                              text=True, timeout=600)
        if done.returncode != 0:
            raise SystemExit(f"libcosim run failed: {done.stdout}{done.stderr}")
        libcosim_indexes = json.loads(done.stdout.strip().splitlines()[-1])
        document["ssp"] = {"stop_time": stop, "step": step,
                           "fmpy_simulate_ssp": relative(fmpy_indexes, ours),
                           "libcosim": relative(libcosim_indexes, ours)}
        print(f"ssp: {document['ssp']}", flush=True)
    return write(OUT, document)


if __name__ == "__main__":
    sys.exit(main())
