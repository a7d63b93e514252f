"""FMI 3.0 Co-Simulation slave `CdfObserver`: the FMI 2 block (cdf_observer_slave) through the FMI 3 glue.

Same variables (W, S, mu_hat, L as FMI 3 arrays), same model structure, same numerics:
BlockSlave3 binds the FMI 2 class's own functions to this class, run on its values dict.
"""
from __future__ import annotations

from typing import Any

from pythonfmu3 import Fmi3Slave

from fascdf_common.fmi3_slave import BlockSlave3

try:  # inside the FMU: the FMI 2 slave script is bundled top-level, as in the FMI 2 FMU
    from cdf_observer_slave import CdfObserver as Fmi2CdfObserver
except ModuleNotFoundError as error:  # in the source tree
    if error.name != "cdf_observer_slave":
        raise
    from observer_fmu.cdf_observer_slave import CdfObserver as Fmi2CdfObserver


class CdfObserver(BlockSlave3, Fmi3Slave):
    """CDF observer (33) of the manipulator: estimates z1, z2 = y' + (sigma/a) y, mu and d1 (FMI 3)."""

    fmi2_block = Fmi2CdfObserver
    array_descriptions = {
        "W": "Exosystem matrix W (16), 4 x 4; the leading q x q block is used",
        "S": "Output row S of (16): d1 = S mu; the first q entries are used",
        "mu_hat": "Estimate of the exosystem state mu; entries beyond q stay 0",
        "L": "Observer gain L (Ackermann), m + q entries; 0 beyond m + q",
    }

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        # the instance attributes of the FMI 2 __init__ (its methods are bound by BlockSlave3)
        self.core = None
        self._build: dict[str, Any] = {}
