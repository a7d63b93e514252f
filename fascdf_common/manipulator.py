"""Physical parameters of the single-link manipulator (30), shared by the three blocks."""
from __future__ import annotations

import math
from dataclasses import dataclass

#: The shapes of the bounded disturbance d2 (plant_fmu/README.md); the rig protocol sends
#: the shape as its index in this tuple.
D2_SHAPES = ("triangle", "square", "sine", "none")


@dataclass(frozen=True)
class ManipulatorParameters:
    """Physical parameters of (30). Defaults: Section 5 of the paper."""

    a: float = 0.03       # rotational inertia [kg m^2]
    sigma: float = 0.12   # damping [N m s/rad]
    M: float = 0.1        # link mass [kg]
    g: float = 9.8        # gravitational acceleration [m/s^2]
    l: float = 0.15       # distance joint to centre of mass [m]

    def validate(self) -> None:
        for name in ("a", "sigma", "M", "g", "l"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        if self.a <= 0.0:
            raise ValueError(f"a (rotational inertia) must be > 0, got {self.a}")
        if self.sigma < 0.0 or self.M < 0.0 or self.g < 0.0 or self.l < 0.0:
            raise ValueError("sigma, M, g and l must be >= 0")

    @property
    def damping_ratio(self) -> float:
        """sigma / a [1/s]."""
        return self.sigma / self.a

    @property
    def gravity_gain(self) -> float:
        """M g l / a [1/s^2]."""
        return self.M * self.g * self.l / self.a
