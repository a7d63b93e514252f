"""fascdf: FMI co-simulation of composite disturbance filtering and full actuation control."""
__version__ = "0.1.0"
