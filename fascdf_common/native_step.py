"""The slave side of the fast step path of fascdf's FMU runtime (c/pythonfmu_runtime).

After fmi2ExitInitializationMode (fmi3ExitInitializationMode) the runtime asks the slave
for `native_step_binding()`: the value references of its Real (Float64) inputs and
outputs, and a `step(time, step_size, inputs)` function. From then on the runtime keeps
those inputs and outputs in C buffers (fmi2SetReal / fmi2GetReal of them never enter
Python) and each fmi2DoStep is one call of `step`, which stores the inputs, runs the
slave's own `do_step` and returns the outputs as a tuple (None when do_step refused the
step, which the runtime reports as Discard). Everything else (parameters, strings,
integers) still goes through the slave's pythonfmu methods.

Only the runtime calls this; pythonfmu's stock binary ignores it, so an FMU built with
`fascdf build --runtime pythonfmu` runs the same slave unchanged. This module is bundled
in every FMU as part of fascdf_common (never imports fascdf).
"""
from __future__ import annotations

import operator
from collections.abc import Callable
from typing import Any, NamedTuple

#: step(time, step_size, inputs) -> the outputs, or None if the slave refused the step.
StepFunction = Callable[[float, float, tuple], "tuple | None"]


class NativeStepBinding(NamedTuple):
    """What the runtime reads once per instance: which Reals live in C, and the step."""

    input_vrs: tuple[int, ...]
    output_vrs: tuple[int, ...]
    step: StepFunction


def _reader(names: tuple[str, ...]) -> Callable[[dict], tuple]:
    """values -> tuple of values[name] for the names (always a tuple, even for one name)."""
    if not names:
        return lambda values: ()
    if len(names) == 1:
        name = names[0]
        return lambda values: (values[name],)
    return operator.itemgetter(*names)


def bind_values(values: dict[str, Any], inputs: dict[int, str], outputs: dict[int, str],
                do_step: Callable[[float, float], bool]) -> NativeStepBinding:
    """The binding of a slave whose variables live in one dict (fascdf's BlockSlave):
    `inputs` and `outputs` map value reference -> name in `values`."""
    input_names = tuple(inputs.values())
    read = _reader(tuple(outputs.values()))
    store = values.update

    if len(input_names) == 1:
        only = input_names[0]

        def step(time: float, step_size: float, new_inputs: tuple) -> tuple | None:
            values[only] = new_inputs[0]
            return read(values) if do_step(time, step_size) else None
    else:
        def step(time: float, step_size: float, new_inputs: tuple) -> tuple | None:
            store(zip(input_names, new_inputs))
            return read(values) if do_step(time, step_size) else None

    return NativeStepBinding(tuple(inputs), tuple(outputs), step)


class NativeStepMixin:
    """Gives a fascdf block slave (specs, values, vars as in BlockSlave) its binding."""

    def native_step_binding(self) -> NativeStepBinding:
        specs = self.specs  # type: ignore[attr-defined]
        reals = [(v.value_reference, v.name) for v in self.vars.values()  # type: ignore[attr-defined]
                 if specs[v.name].kind is float]
        inputs = {vr: name for vr, name in reals if specs[name].causality == "input"}
        outputs = {vr: name for vr, name in reals if specs[name].causality == "output"}
        return bind_values(self.values, inputs, outputs, self.do_step)  # type: ignore[attr-defined]
