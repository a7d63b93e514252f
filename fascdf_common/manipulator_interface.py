"""FMI variables of the manipulator model shared by the blocks' interfaces."""
from __future__ import annotations

from fascdf_common.block_glue import BlockBehaviour, ParameterError, VariableSpec, array_names
from fascdf_common.manipulator import D2_SHAPES, ManipulatorParameters

#: Largest disturbance model the FMU carries; q selects the leading q x q block.
Q_MAX = 4
PAPER_W = {(1, 2): 1.0, (2, 1): -1.0}
PAPER_S = {2: 1.0}
PAPER_MU0 = {1: 1.0, 2: -1.0}


def physical_parameters() -> list[VariableSpec]:
    """a, sigma, M, g, l of (30), shared by the three blocks' interfaces."""
    return [
        VariableSpec("a", "parameter", 0.03, "Rotational inertia of the link", "kg.m2"),
        VariableSpec("sigma", "parameter", 0.12, "Damping coefficient", "N.m.s/rad"),
        VariableSpec("M", "parameter", 0.1, "Link mass", "kg"),
        VariableSpec("g", "parameter", 9.8, "Gravitational acceleration", "m/s2"),
        VariableSpec("l", "parameter", 0.15, "Distance from the joint axis to the centre of mass", "m"),
    ]


def disturbance_model_parameters(with_mu0: bool) -> list[VariableSpec]:
    """q and the exosystem (16) W, S (and mu0), default the paper's sinusoid (48)."""
    specs = [VariableSpec("q", "parameter", 2, f"Dimension of the disturbance model (16), 1..{Q_MAX}")]
    for name in array_names("W", (Q_MAX, Q_MAX)):
        i, j = (int(k) for k in name[2:-1].split(","))
        specs.append(VariableSpec(name, "parameter", PAPER_W.get((i, j), 0.0),
                                  f"Exosystem matrix W (16), row {i}, column {j} (leading q x q block used)"))
    for j, name in enumerate(array_names("S", (Q_MAX,)), start=1):
        specs.append(VariableSpec(name, "parameter", PAPER_S.get(j, 0.0),
                                  f"Output row S of (16), entry {j}: d1 = S mu"))
    if with_mu0:
        for j, name in enumerate(array_names("mu0", (Q_MAX,)), start=1):
            specs.append(VariableSpec(name, "parameter", PAPER_MU0.get(j, 0.0),
                                      f"Exosystem initial state mu(0), entry {j}"))
    return specs


def read_disturbance_order(slave: BlockBehaviour) -> int:
    q = slave.values["q"]
    if not (isinstance(q, int) and 1 <= q <= Q_MAX):
        raise ParameterError(f"q must be an integer from 1 to {Q_MAX}, got {q}")
    return q


def read_physical_parameters(slave: BlockBehaviour) -> ManipulatorParameters:
    params = ManipulatorParameters(**{n: slave.real(n) for n in ("a", "sigma", "M", "g", "l")})
    try:
        params.validate()
    except ValueError as error:
        raise ParameterError(str(error)) from None
    return params


def initial_plant_outputs(values: dict) -> None:
    """Outputs of a plant-like block in initialisation mode: they follow the parameters
    (y = y0, y' = y_dot0, d1 = S mu0 for a valid q, d2(0) = 0)."""
    values["y"], values["y_dot"], values["d2"] = values["y0"], values["y_dot0"], 0.0
    q = values["q"]
    if isinstance(q, int) and 1 <= q <= Q_MAX:
        values["d1"] = sum(values[f"S[{j}]"] * values[f"mu0[{j}]"] for j in range(1, q + 1))


#: The plant's outputs do not depend on its input at the same instant (u acts through the
#: dynamics): no direct feedthrough. Shared by every block with the plant's interface.
PLANT_OUTPUT_DEPENDENCIES = {"y": (), "y_dot": (), "d1": (), "d2": ()}
#: In initialisation mode the plant's outputs follow its parameters.
PLANT_INITIAL_DEPENDENCIES = {"y": ("y0",), "y_dot": ("y_dot0",), "d1": ("q", "S[*]", "mu0[*]"),
                              "d2": ("d2_shape", "d2_amplitude", "d2_frequency")}


def plant_interface(source: str) -> tuple[list[VariableSpec], list[VariableSpec]]:
    """The Manipulator plant's interface, for the plant and for every block standing in for it
    (the rig interface): (u and the outputs y, y_dot, d1, d2; its parameters).

    source says where the values come from, for the descriptions ("" for the plant itself,
    e.g. " (measured by the rig)")."""
    signals = [
        VariableSpec("u", "input", 0.0, "Control torque, held over the communication step", "N.m"),
        VariableSpec("y", "output", 0.5, f"Link angle{source}", "rad"),
        VariableSpec("y_dot", "output", -0.2, f"Link angular velocity{source}", "rad/s"),
        VariableSpec("d1", "output", 0.0, f"Disturbance d1 = S mu from the exosystem (16){source}", "rad/s2"),
        VariableSpec("d2", "output", 0.0, f"Bounded disturbance d2{source}", "rad/s2"),
    ]
    parameters = [
        *physical_parameters(),
        VariableSpec("y0", "parameter", 0.5, "Initial link angle y(0)", "rad"),
        VariableSpec("y_dot0", "parameter", -0.2, "Initial angular velocity y'(0)", "rad/s"),
        *disturbance_model_parameters(with_mu0=True),
        VariableSpec("d2_shape", "parameter", "triangle", f"Shape of d2: {', '.join(D2_SHAPES)}"),
        VariableSpec("d2_amplitude", "parameter", 2.0, "Peak value of d2", "rad/s2"),
        VariableSpec("d2_frequency", "parameter", 2.0, "Frequency of d2", "Hz"),
    ]
    return signals, parameters


def check_d2(shape: object, amplitude: float, frequency: float) -> None:
    """The rules of the d2 parameters (ParameterError names the parameter)."""
    if shape not in D2_SHAPES:
        raise ParameterError(f"d2_shape must be one of {', '.join(D2_SHAPES)}, got {shape!r}")
    if not amplitude >= 0.0:
        raise ParameterError(f"d2_amplitude must be >= 0, got {amplitude}")
    if not frequency > 0.0:
        raise ParameterError(f"d2_frequency must be > 0 [Hz], got {frequency}")
