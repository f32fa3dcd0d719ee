"""Statistics of force time series: means, oscillation amplitudes, Strouhal numbers, improvement factors.

Definitions follow SPEC.md section 7: the oscillation amplitude is the mean of the
peak values of ``|C - <C>|``; the Strouhal number ``St = f D / U_b`` comes from the
zero crossings of ``C_L - <C_L>``.
"""

from __future__ import annotations

import math

import numpy as np


def window(t: np.ndarray, values: np.ndarray, start: float, end: float) -> np.ndarray:
    """Values with ``start <= t <= end``."""
    t = np.asarray(t)
    return np.asarray(values)[(t >= start - 1e-9) & (t <= end + 1e-9)]


def oscillation_amplitude(values: np.ndarray) -> float:
    """Mean of the local maxima of ``|C - <C>|`` (``nan`` without any)."""
    dev = np.abs(np.asarray(values, dtype=float) - np.mean(values))
    if dev.size < 3:
        return float("nan")
    peaks = np.flatnonzero((dev[1:-1] >= dev[:-2]) & (dev[1:-1] > dev[2:])) + 1
    return float(np.mean(dev[peaks])) if peaks.size else float("nan")


def strouhal(t: np.ndarray, lift: np.ndarray) -> float:
    """Shedding frequency ``f D / U_b`` from upward zero crossings of ``C_L - <C_L>`` (linear interpolation)."""
    t, lift = np.asarray(t, dtype=float), np.asarray(lift, dtype=float)
    s = lift - lift.mean()
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    if up.size < 2:
        return float("nan")
    times = t[up] - s[up] * (t[up + 1] - t[up]) / (s[up + 1] - s[up])
    return float((up.size - 1) / (times[-1] - times[0]))


def summarize(t: np.ndarray, drag: np.ndarray, lift: np.ndarray) -> dict:
    """Mean / max drag, max lift, lift amplitude and Strouhal number of one series."""
    drag, lift = np.asarray(drag, dtype=float), np.asarray(lift, dtype=float)
    return {
        "mean_cd": float(drag.mean()),
        "cd_max": float(drag.max()),
        "cd_amplitude": oscillation_amplitude(drag),
        "cl_max": float(lift.max()),
        "cl_amplitude": oscillation_amplitude(lift),
        "mean_cl": float(lift.mean()),
        "strouhal": strouhal(t, lift),
    }


def improvement_factor(uncontrolled: float, controlled: float, symmetric: float) -> float:
    """``r_X = (<C_X>_nc - <C_X>_afc) / (<C_X>_nc - <C_X>_sym) - 1`` (SPEC.md section 7)."""
    denom = uncontrolled - symmetric
    return float("nan") if denom == 0 or not math.isfinite(denom) else (uncontrolled - controlled) / denom - 1.0
