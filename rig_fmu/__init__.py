"""RigInterface FMU: the Manipulator plant's interface served by a rig's real-time simulator.

`protocol` (the datagram layout), `link` (the host side of the protocol, no FMI),
`rig_interface_slave` (the pythonfmu class). The emulator of the rig is
`fascdf.tools.rig_emulator` (not bundled in the FMU). This package is bundled into the FMU
without fascdf, so it never imports fascdf.
"""
