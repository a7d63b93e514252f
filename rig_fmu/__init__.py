"""RigInterface FMU: the Manipulator plant's interface served by a rig's real-time simulator.

`protocol` (the datagram layout), `link` (the host side of the UDP protocol, no FMI),
`opcua_nodes` (the OPC UA node map; `opcua_nodes.toml` is the emulator's), `opcua_session`
and `opcua_link` (the host side over OPC UA, asyncua), `rig_interface_slave` (the
pythonfmu class). The emulator of the rig is `fascdf.tools.rig_emulator` (not bundled in
the FMU). This package is bundled into the FMU without fascdf, so it never imports fascdf;
its module names are unique (rig_fmu.*) among the FMUs that share one interpreter.
"""
