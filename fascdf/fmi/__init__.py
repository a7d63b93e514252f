"""The host side of FMI: what the master needs from an FMU, for FMI 2.0 and 3.0 alike.

- `model`: `Variable` and `FmuInterface`, the version-neutral view of a modelDescription.xml;
- `status`: `FmiCallError`, the one status check, and releasing an instance;
- `fmi2`, `fmi3`: the two adapters (interface reading and one instance each);
- `loader`: `read_interface` and `open_instance`, which pick the adapter by FMI version;
- `trace`: an opt-in trace of every FMI call (FASCDF_FMI_TRACE).
"""
