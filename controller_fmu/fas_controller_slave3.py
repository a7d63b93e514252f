"""FMI 3.0 Co-Simulation slave `FasController`: the FMI 2 block (fas_controller_slave) through the FMI 3 glue.

Same variables, same model structure, same numerics: BlockSlave3 binds the FMI 2
class's own functions to this class, run on its values dict.
"""
from __future__ import annotations

from typing import Any

from pythonfmu3 import Fmi3Slave

from fascdf_common.fmi3_slave import BlockSlave3

try:  # inside the FMU: the FMI 2 slave script is bundled top-level, as in the FMI 2 FMU
    from fas_controller_slave import FasController as Fmi2FasController
except ModuleNotFoundError as error:  # in the source tree
    if error.name != "fas_controller_slave":
        raise
    from controller_fmu.fas_controller_slave import FasController as Fmi2FasController


class FasController(BlockSlave3, Fmi3Slave):
    """FAS tracking law (38) with tau of the corrected (37) and the built-in reference (FMI 3)."""

    fmi2_block = Fmi2FasController

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        # the instance attributes of the FMI 2 __init__ (its methods are bound by BlockSlave3)
        self.law = None
        self.start_time = 0.0
