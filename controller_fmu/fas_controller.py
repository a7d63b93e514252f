"""Fully-actuated-system (FAS) tracking controller, Section 4 of the paper.

Pure numerics (no FMI). With beta = y - y_d (34) the tracking error obeys the
second-order FAS (35), rewritten as (36); the control law (38)

    u = -a [ tau + (2r - sigma/a) z2_hat + d1_hat ]

uses tau from (37) with the erratum of docs/paper-notes.md (y_d'' where the paper prints y_d'):

    tau = r^2 beta - (Mgl/a) sin y - y_d'' - 2 r y_d' - (sigma/a)(2r - sigma/a) y.

It gives the closed loop (39): beta'' = -r^2 beta - 2r beta' + (2r - sigma/a) z2_tilde
+ d1_tilde + d2.

The reference of Section 5 is built in: y_d'' + 2 y_d' + y_d = A sin(w t), y_d(0) =
y_d'(0) = 0, evaluated in closed form at any t (no integration error, no drift).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fascdf_common.manipulator import ManipulatorParameters


@dataclass(frozen=True)
class Reference:
    """Closed-form solution of y_d'' + 2 y_d' + y_d = A sin(w t) from rest at t = 0."""

    amplitude: float = 1.5
    omega: float = 0.6  # [rad/s]

    def validate(self) -> None:
        if not (math.isfinite(self.amplitude) and math.isfinite(self.omega)):
            raise ValueError("ref_amplitude and ref_omega must be finite")
        if self.omega < 0.0:
            raise ValueError(f"ref_omega must be >= 0 [rad/s], got {self.omega}")

    def __call__(self, t: float) -> tuple[float, float, float]:
        """(y_d, y_d', y_d'') at time t >= 0."""
        A, w = self.amplitude, self.omega
        den = (1.0 - w * w) ** 2 + 4.0 * w * w
        # particular solution A [(1 - w^2) sin wt - 2 w cos wt] / den
        s, c = math.sin(w * t), math.cos(w * t)
        p = A * ((1.0 - w * w) * s - 2.0 * w * c) / den
        p_dot = A * w * ((1.0 - w * w) * c + 2.0 * w * s) / den
        # homogeneous (c1 + c2 t) e^-t matching y_d(0) = y_d'(0) = 0
        c1 = 2.0 * A * w / den
        c2 = c1 - A * w * (1.0 - w * w) / den
        e = math.exp(-t)
        h = (c1 + c2 * t) * e
        h_dot = (c2 - c1 - c2 * t) * e
        yd, yd_dot = p + h, p_dot + h_dot
        yd_ddot = A * s - 2.0 * yd_dot - yd
        return yd, yd_dot, yd_ddot


@dataclass(frozen=True)
class ControlOutput:
    u: float
    beta: float
    y_d: float
    y_d_dot: float
    y_d_ddot: float


class FasControlLaw:
    """The law (38) with tau of the corrected (37) and the built-in reference."""

    def __init__(self, params: ManipulatorParameters = ManipulatorParameters(), r: float = 12.0,
                 reference: Reference = Reference()) -> None:
        params.validate()
        reference.validate()
        if not (math.isfinite(r) and r >= 1.0):
            raise ValueError(f"r must be a finite number >= 1 (Section 4), got {r}")
        self.params = params
        self.r = float(r)
        self.reference = reference
        self._a = params.a
        self._kd = params.damping_ratio
        self._kg = params.gravity_gain

    def tau(self, y: float, beta: float, yd_dot: float, yd_ddot: float) -> float:
        """tau of (37), corrected per docs/paper-notes.md."""
        r, kd = self.r, self._kd
        return (r * r * beta - self._kg * math.sin(y) - yd_ddot - 2.0 * r * yd_dot
                - kd * (2.0 * r - kd) * y)

    def control(self, t: float, y: float, z2_hat: float, d1_hat: float) -> ControlOutput:
        """u of (38) at time t from the measured y and the observer's z2_hat, d1_hat."""
        yd, yd_dot, yd_ddot = self.reference(t)
        beta = y - yd
        tau = self.tau(y, beta, yd_dot, yd_ddot)
        u = -self._a * (tau + (2.0 * self.r - self._kd) * z2_hat + d1_hat)
        return ControlOutput(u=u, beta=beta, y_d=yd, y_d_dot=yd_dot, y_d_ddot=yd_ddot)
