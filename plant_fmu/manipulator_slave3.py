"""FMI 3.0 Co-Simulation slave `Manipulator`: the FMI 2 block (manipulator_slave) through the FMI 3 glue.

Same variables (W, S, mu0 as FMI 3 arrays), same model structure, same numerics: the
BlockSlave3 binds the FMI 2 class's own functions to this class, run on its values dict.
"""
from __future__ import annotations

from typing import Any

from pythonfmu3 import Fmi3Slave

from fascdf_common.fmi3_slave import BlockSlave3

try:  # inside the FMU: the FMI 2 slave script is bundled top-level, as in the FMI 2 FMU
    from manipulator_slave import Manipulator as Fmi2Manipulator
except ModuleNotFoundError as error:  # in the source tree
    if error.name != "manipulator_slave":
        raise
    from plant_fmu.manipulator_slave import Manipulator as Fmi2Manipulator


class Manipulator(BlockSlave3, Fmi3Slave):
    """Single-link manipulator (30) with d1 from the exosystem (16) and a bounded d2 (FMI 3)."""

    fmi2_block = Fmi2Manipulator
    array_descriptions = {
        "W": "Exosystem matrix W (16), 4 x 4; the leading q x q block is used",
        "S": "Output row S of (16): d1 = S mu; the first q entries are used",
        "mu0": "Exosystem initial state mu(0); the first q entries are used",
    }

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        # the instance attributes of the FMI 2 __init__ (its methods are bound by BlockSlave3)
        self.plant = None
        self.start_time = 0.0
