"""The scenario's [[figures]] as data for the page's interactive plots.

Each curve is sent decimated to its min/max envelope (fascdf.sim.figures.envelope: no peak
lost) of about MAX_POINTS points per panel, as base64 float32 (5.3 characters a value, where
JSON spells out up to 17 digits; decoded by the page into typed arrays, which plotly.js draws
directly). Labels are
matplotlib mathtext in the scenario files; the page gets them as the few HTML tags plotly.js
renders (<sub>, <sup>) with Unicode letters and accents.
"""
from __future__ import annotations

import base64
import html
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from fascdf.sim.figures import envelope
from fascdf.sim.indexes import IndexExpressionError, evaluate_array

#: points per curve and panel sent to the page (the envelope keeps every bin's min and max)
MAX_POINTS = 2000
GREEK = {"alpha": "α", "beta": "β", "gamma": "γ", "delta": "δ", "epsilon": "ε", "zeta": "ζ", "eta": "η",
         "theta": "θ", "kappa": "κ", "lambda": "λ", "mu": "μ", "nu": "ν", "xi": "ξ", "pi": "π", "rho": "ρ",
         "sigma": "σ", "tau": "τ", "phi": "φ", "chi": "χ", "psi": "ψ", "omega": "ω", "Delta": "Δ",
         "Gamma": "Γ", "Omega": "Ω", "Sigma": "Σ", "Phi": "Φ", "cdot": "·", "times": "×", "infty": "∞"}
ACCENTS = {"dot": "\u0307", "ddot": "\u0308", "hat": "\u0302", "tilde": "\u0303", "bar": "\u0304", "vec": "\u20d7"}
LINE_DASH = {"-": "solid", "--": "dash", ":": "dot", "-.": "dashdot"}
_ACCENT = re.compile(r"\\(" + "|".join(ACCENTS) + r")\{([^{}]*)\}")
_COMMAND = re.compile(r"\\([A-Za-z]+)")
_SCRIPT = re.compile(r"([_^])(\{[^{}]*\}|[^\s{}])")


def _math(text: str) -> str:
    while _ACCENT.search(text):   # innermost first: \hat{\dot{y}}
        text = _ACCENT.sub(lambda m: m.group(2) + ACCENTS[m.group(1)], text)
    text = _COMMAND.sub(lambda m: GREEK.get(m.group(1), m.group(1)), text)
    tag = {"_": "sub", "^": "sup"}
    text = _SCRIPT.sub(lambda m: f"<{tag[m.group(1)]}>{m.group(2).strip('{}')}</{tag[m.group(1)]}>", text)
    return text.replace("{", "").replace("}", "")


def label_html(text: str) -> str:
    """Mathtext ('$\\tilde{d}_1$ [rad/s$^2$]') as plotly.js text ('d̃<sub>1</sub> [rad/s<sup>2</sup>]')."""
    parts = html.escape(text, quote=False).split("$")
    return "".join(_math(part) if i % 2 else part for i, part in enumerate(parts))


def encode(values: np.ndarray) -> str:
    """A curve's coordinates as base64 little-endian float32 (the page's Float32Array)."""
    return base64.b64encode(np.ascontiguousarray(values, dtype="<f4").tobytes()).decode("ascii")


def curve_arrays(expression: str, signals: Mapping[str, np.ndarray], length: int) -> np.ndarray:
    """The values of a figure's curve at every recorded point (NaN where it cannot be computed)."""
    try:
        with np.errstate(all="ignore"):
            value = evaluate_array(expression, signals)
    except IndexExpressionError:
        return np.full(length, np.nan)
    return np.broadcast_to(np.asarray(value, dtype=float), (length,))


def panel(times: np.ndarray, values: np.ndarray, max_points: int = MAX_POINTS) -> dict[str, str]:
    x, y = envelope(times, values, max_points)
    return {"x": encode(x), "y": encode(y)}


def curve_style(j: int, curve: Mapping[str, Any]) -> dict[str, Any]:
    """The label, dash and colour of a figure's j-th curve."""
    return {"label": label_html(curve.get("label", curve["expression"])),
            "dash": LINE_DASH.get(curve.get("style") or "-", "solid"), "color": j}


def figure_heading(spec: Mapping[str, Any]) -> dict[str, Any]:
    """A figure's file, title and y label (its curves and zoom panel left to the caller)."""
    return {"file": spec["file"], "title": label_html(spec["title"]), "ylabel": label_html(spec["ylabel"])}


def figures_payload(specs: Sequence[Mapping[str, Any]], times: np.ndarray, signals: Mapping[str, np.ndarray],
                    max_points: int = MAX_POINTS, zoom_panels: bool = True) -> list[dict[str, Any]]:
    """Every figure's curves, decimated: the full run and, where the spec declares `zoom`
    (and zoom_panels: not in the monitor's rolling window), its last seconds."""
    out = []
    end = float(times[-1]) if len(times) else 0.0
    for spec in specs:
        zoom = spec.get("zoom") if zoom_panels else None
        zoomed = bool(zoom) and len(times) > 1 and float(times[-1] - times[0]) > zoom
        tail = times >= end - zoom if zoomed else None
        curves = []
        for j, curve in enumerate(spec["curves"]):
            values = curve_arrays(curve["expression"], signals, len(times))
            entry = {**curve_style(j, curve), "full": panel(times, values, max_points)}
            if tail is not None:
                entry["zoom"] = panel(times[tail], values[tail], max_points)
            curves.append(entry)
        out.append({**figure_heading(spec), "zoom": zoom if zoomed else None, "curves": curves})
    return out
