"""RigInterface FMU: the Manipulator plant's interface served by a rig's real-time simulator.

`protocol` (the datagram layout), `link` (the host side of the protocol, no FMI),
`rig_interface_slave` (the pythonfmu class). The emulator of the rig is
`fascdf.rig_emulator` (not bundled in the FMU).

`rig_fmu.BLOCK` is the build descriptor (fascdf.build.BlockSource); it is resolved on
first use so that the FMU, which bundles this package without fascdf, never imports it.
"""
from __future__ import annotations

from typing import Any

FMU_NAME = "RigInterface"
SCRIPT = "rig_interface_slave.py"


def __getattr__(name: str) -> Any:
    if name == "BLOCK":
        from fascdf.build import BlockSource

        return BlockSource(FMU_NAME, __name__, SCRIPT)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
