"""The rig emulator: plays a rig's real-time simulator for the RigInterface FMU.

`options` (what it is started with, faults included), `emulator` (the UDP server),
`cli` (`fascdf rig-emulator`).
"""
