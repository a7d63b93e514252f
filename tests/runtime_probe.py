"""RuntimeProbe.fmu (tests only): what a slave sees inside fascdf's runtime, and a do_step
that raises on request. Built like the blocks (pythonfmu's builder, then the runtime)."""
from __future__ import annotations

import sys
import textwrap
from pathlib import Path

from fascdf.tools.build.archive import archive_entries, zip_bytes
from fascdf.tools.build.blocks import COMMON_PACKAGE
from fascdf.tools.build.runtime import put_runtime

PROBE_SOURCE = textwrap.dedent('''
    import importlib, os, sys
    from fascdf_common.block_glue import VariableSpec
    from fascdf_common.fmi2_slave import BlockSlave


    class RuntimeProbe(BlockSlave):
        """Shows what the slave sees inside the runtime; raises in do_step on request."""

        output_dependencies = {"y": ("u",), "blas_threads": (), "resources_first": (), "in_venv": ()}

        def __init__(self, **kwargs):
            if os.environ.get("PROBE_IMPORT"):  # a package the environment lacks
                importlib.import_module(os.environ["PROBE_IMPORT"])
            super().__init__(**kwargs)

        @classmethod
        def variables(cls):
            return [
                VariableSpec("u", "input", 0.0, "input"),
                VariableSpec("y", "output", 0.0, "the input, passed through"),
                VariableSpec("blas_threads", "output", 0.0, "OPENBLAS_NUM_THREADS in the slave's environment"),
                VariableSpec("resources_first", "output", 0.0, "1 if sys.path[0] is the FMU's resources"),
                VariableSpec("in_venv", "output", 0.0, "1 if sys.prefix is a virtual environment"),
                VariableSpec("fail_at_step", "parameter", -1, "raise RuntimeError in this step (-1: never)"),
            ]

        def init_state(self):
            self.steps = 0

        def configure(self):
            self.values["blas_threads"] = float(os.environ.get("OPENBLAS_NUM_THREADS", "nan"))
            self.values["resources_first"] = float(os.path.samefile(sys.path[0], self.resources))
            self.values["in_venv"] = float(sys.prefix != sys.base_prefix)

        def do_step(self, current_time, step_size):
            if self.steps == self.values["fail_at_step"]:
                raise RuntimeError(f"probe failure at step {self.steps}")
            self.steps += 1
            self.values["y"] = self.values["u"]
            return True
''')


def build_probe(folder: Path, runtime: str = "fascdf") -> Path:
    """RuntimeProbe.fmu (tests only), built like the blocks."""
    from pythonfmu.builder import FmuBuilder

    folder.mkdir(parents=True, exist_ok=True)
    script = folder / "runtime_probe_slave.py"
    script.write_text(PROBE_SOURCE)
    built = Path(FmuBuilder.build_FMU(script, dest=folder / "staging", project_files=[COMMON_PACKAGE]))
    target = folder / "RuntimeProbe.fmu"
    target.write_bytes(zip_bytes(put_runtime(archive_entries(built), 2, runtime)))
    sys.modules.pop("runtime_probe_slave", None)
    return target
