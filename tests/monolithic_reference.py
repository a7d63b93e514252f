"""An independent monolithic simulation of the paper's closed loop (tests only).

Written from the paper's equations (30), (33), (37)-(38) and docs/paper-notes.md, sharing no code
with the blocks: continuous plant, continuous observer driven by the continuous y,
continuous control law, reference filter integrated as two extra states. Solved with
scipy's DOP853 at tight tolerances; sampled at t_i = i T*, i = 1..N.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

A_INERTIA, SIGMA, MASS, GRAVITY, LENGTH = 0.03, 0.12, 0.1, 9.8, 0.15
KD = SIGMA / A_INERTIA
KG = MASS * GRAVITY * LENGTH / A_INERTIA
PAPER_GAINS = {2.0: (8.0, 23.0, 7.0, 24.0), 1.5: (6.0, 12.5, 7.4375, 7.5)}


def d1_exact(t: np.ndarray | float) -> np.ndarray | float:
    """docs/paper-notes.md: eps = sqrt(2), rho = -3 pi / 4 gives d1(t) = -sin t - cos t."""
    return -np.sin(t) - np.cos(t)


def d2_triangle(t: float) -> float:
    """docs/paper-notes.md: 2 (2/pi) asin(sin(2 pi 2 t))."""
    return 2.0 * (2.0 / math.pi) * math.asin(math.sin(4.0 * math.pi * t))


def closed_loop_rhs(alpha: float, r: float, with_d2: bool):
    l1, l2, l3, l4 = PAPER_GAINS[alpha]

    def rhs(t: float, x: np.ndarray) -> list[float]:
        y, v, z1h, z2h, m1h, m2h, yd, yd_dot = x
        yd_ddot = 1.5 * math.sin(0.6 * t) - 2.0 * yd_dot - yd
        beta = y - yd
        tau = r * r * beta - KG * math.sin(y) - yd_ddot - 2.0 * r * yd_dot - KD * (2.0 * r - KD) * y
        d1_hat = m2h  # S = [0, 1]
        u = -A_INERTIA * (tau + (2.0 * r - KD) * z2h + d1_hat)
        d2 = d2_triangle(t) if with_d2 else 0.0
        acc = u / A_INERTIA - KD * v - KG * math.sin(y) + float(d1_exact(t)) + d2
        e = y - z1h  # output error; (33) with F - L C
        return [
            v, acc,
            z2h - KD * y + l1 * e,
            u / A_INERTIA - KG * math.sin(y) + m2h + l2 * e,
            m2h + l3 * e,          # W = [[0, 1], [-1, 0]]
            -m1h + l4 * e,
            yd_dot, yd_ddot,
        ]

    return rhs


def simulate(alpha: float, r: float, with_d2: bool, stop_time: float, step: float) -> dict[str, np.ndarray]:
    """Signals at t_i = i step, i = 1..N, plus u recomputed from the states."""
    x0 = [0.5, -0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    rhs = closed_loop_rhs(alpha, r, with_d2)
    # the triangle has a kink every 0.25 s: integrate piecewise so the solver never steps over one
    breaks = np.arange(0.0, stop_time + 1e-12, 0.125 if with_d2 else stop_time)
    if breaks[-1] < stop_time:
        breaks = np.append(breaks, stop_time)
    n = int(round(stop_time / step))
    t_samples = np.arange(1, n + 1) * step
    states = np.empty((n, 8))
    x = np.array(x0)
    for t0, t1 in zip(breaks[:-1], breaks[1:]):
        sol = solve_ivp(rhs, (t0, t1), x, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
        assert sol.success, sol.message
        mask = (t_samples > t0 - 1e-12) & (t_samples <= t1 + 1e-12)
        states[mask] = sol.sol(t_samples[mask]).T
        x = sol.y[:, -1]
    y, v, z1h, z2h, m1h, m2h, yd, yd_dot = states.T
    yd_ddot = 1.5 * np.sin(0.6 * t_samples) - 2.0 * yd_dot - yd
    beta = y - yd
    tau = r * r * beta - KG * np.sin(y) - yd_ddot - 2.0 * r * yd_dot - KD * (2.0 * r - KD) * y
    u = -A_INERTIA * (tau + (2.0 * r - KD) * z2h + m2h)
    return {
        "time": t_samples, "beta": beta, "delta": v - (z2h - KD * y),
        "d1_tilde": d1_exact(t_samples) - m2h, "u": u,
    }


def indexes(signals: dict[str, np.ndarray], step: float) -> dict[str, float]:
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    return {
        "rmse_beta": rms(signals["beta"]), "rmse_delta": rms(signals["delta"]),
        "rmse_d1": rms(signals["d1_tilde"]), "G_u": step * float(np.sum(np.square(signals["u"]))),
    }
