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
from math import cos, exp, sin
from typing import NamedTuple

from fascdf_common.manipulator import ManipulatorParameters

#: Section 5's physical parameters (a frozen dataclass, so one shared default is safe).
DEFAULT_PARAMETERS = ManipulatorParameters()


class ReferenceCoefficients(NamedTuple):
    """The constants of Reference's closed form, computed once from A and w."""

    amplitude: float      # A
    omega: float          # w
    one_minus_w2: float   # 1 - w^2
    two_w: float          # 2 w
    amplitude_w: float    # A w
    den: float            # (1 - w^2)^2 + 4 w^2
    c1: float             # 2 A w / den
    c2: float             # c1 - A w (1 - w^2) / den
    c2_minus_c1: float    # c2 - c1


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

    def coefficients(self) -> ReferenceCoefficients:
        A, w = self.amplitude, self.omega
        den = (1.0 - w * w) ** 2 + 4.0 * w * w
        c1 = 2.0 * A * w / den
        c2 = c1 - A * w * (1.0 - w * w) / den
        return ReferenceCoefficients(A, w, 1.0 - w * w, 2.0 * w, A * w, den, c1, c2, c2 - c1)

    def __call__(self, t: float) -> tuple[float, float, float]:
        """(y_d, y_d', y_d'') at time t >= 0."""
        return reference_at(t, self.coefficients())


def reference_at(t: float, k: ReferenceCoefficients) -> tuple[float, float, float]:
    """(y_d, y_d', y_d'') at time t >= 0 from the precomputed constants.

    FasControlLaw.control writes the same lines out (no call, no tuple); keep them equal.
    """
    wt = k.omega * t
    s, c = sin(wt), cos(wt)
    # particular solution A [(1 - w^2) sin wt - 2 w cos wt] / den
    p = k.amplitude * (k.one_minus_w2 * s - k.two_w * c) / k.den
    p_dot = k.amplitude_w * (k.one_minus_w2 * c + k.two_w * s) / k.den
    # homogeneous (c1 + c2 t) e^-t matching y_d(0) = y_d'(0) = 0
    e = exp(-t)
    yd = p + (k.c1 + k.c2 * t) * e
    yd_dot = p_dot + (k.c2_minus_c1 - k.c2 * t) * e
    return yd, yd_dot, k.amplitude * s - 2.0 * yd_dot - yd


class ControlOutput(NamedTuple):
    u: float
    beta: float
    y_d: float
    y_d_dot: float
    y_d_ddot: float


#: Builds a ControlOutput from a tuple in half the time of its generated __new__ (what _make does).
_new_tuple = tuple.__new__


class FasControlLaw:
    """The law (38) with tau of the corrected (37) and the built-in reference.

    Every constant of (37), (38) and of the reference is computed once here; control()
    evaluates the formulas with them, left to right as written (the results equal the
    unfactored formulas bit for bit, tests/test_fast_cores.py).
    """

    def __init__(self, params: ManipulatorParameters = DEFAULT_PARAMETERS, r: float = 12.0,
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
        r, kd = self.r, self._kd
        self._r_squared = r * r
        self._two_r = 2.0 * r
        self._kd_gain = kd * (2.0 * r - kd)      # (sigma/a)(2r - sigma/a), the factor of y in (37)
        self._z2_gain = 2.0 * r - kd             # (2r - sigma/a), the factor of z2_hat in (38)
        self._minus_a = -self._a
        self._reference = reference.coefficients()
        # control() writes tau out unless a subclass redefines tau() (as the tests' printed-erratum form does)
        self._tau_is_37 = type(self).tau is FasControlLaw.tau

    def tau(self, y: float, beta: float, yd_dot: float, yd_ddot: float) -> float:
        """tau of (37), corrected per docs/paper-notes.md."""
        return (self._r_squared * beta - self._kg * sin(y) - yd_ddot - self._two_r * yd_dot
                - self._kd_gain * y)

    def control(self, t: float, y: float, z2_hat: float, d1_hat: float) -> ControlOutput:
        """u of (38) at time t from the measured y and the observer's z2_hat, d1_hat."""
        A, w, one_minus_w2, two_w, amplitude_w, den, c1, c2, c2_minus_c1 = self._reference
        # reference_at(t, self._reference), written out
        wt = w * t
        s, c = sin(wt), cos(wt)
        p = A * (one_minus_w2 * s - two_w * c) / den
        p_dot = amplitude_w * (one_minus_w2 * c + two_w * s) / den
        e = exp(-t)
        yd = p + (c1 + c2 * t) * e
        yd_dot = p_dot + (c2_minus_c1 - c2 * t) * e
        yd_ddot = A * s - 2.0 * yd_dot - yd
        beta = y - yd
        if self._tau_is_37:  # tau(), written out
            tau = self._r_squared * beta - self._kg * sin(y) - yd_ddot - self._two_r * yd_dot - self._kd_gain * y
        else:
            tau = self.tau(y, beta, yd_dot, yd_ddot)
        u = self._minus_a * (tau + self._z2_gain * z2_hat + d1_hat)
        return _new_tuple(ControlOutput, (u, beta, yd, yd_dot, yd_ddot))
