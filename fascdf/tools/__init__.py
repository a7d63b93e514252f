"""Tools on top of the simulation core: FMU builds, SSP, sweeps, the rig emulator."""
