"""Statistics of force time series: means, oscillation amplitudes, Strouhal numbers, improvement factors.

Definitions (docs/training.md, "Evaluation"): the oscillation amplitude is the mean of the
peak values of ``|C - <C>|``; the Strouhal number ``St = f D / U_b`` comes from the
zero crossings of ``C_L - <C_L>``.
"""

from __future__ import annotations

import math

import numpy as np

#: Upper end of the shedding band, f D / U_b: above it lie the harmonics of the control rate (the actions
#: change every 0.25 t*, so an action that flips sign at every step puts its power at 2). The share of a jet
#: signal's power above it measures chatter.
SHEDDING_BAND = 1.0


def power_share_above(freq: np.ndarray, power: np.ndarray, cutoff: float = SHEDDING_BAND) -> float:
    """Share of the power spectrum ``power`` at frequencies ``freq >= cutoff`` (0 for a spectrum of zeros)."""
    power = np.asarray(power, dtype=float)
    total = power.sum()
    return float(power[np.asarray(freq) >= cutoff].sum() / total) if total > 0 else 0.0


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


def strouhal(t: np.ndarray, lift: np.ndarray, both: bool = False) -> float:
    """Shedding frequency ``f D / U_b`` from the zero crossings of ``C_L - <C_L>`` (linear interpolation).

    Upward crossings only by default; ``both=True`` counts downward ones too (half periods), which
    needs only one and a half periods of signal instead of two.
    """
    t, lift = np.asarray(t, dtype=float), np.asarray(lift, dtype=float)
    s = lift - lift.mean()
    up = (s[:-1] < 0) & (s[1:] >= 0)
    at = np.flatnonzero(up | ((s[:-1] > 0) & (s[1:] <= 0)) if both else up)
    if at.size < 2:
        return float("nan")
    times = t[at] - s[at] * (t[at + 1] - t[at]) / (s[at + 1] - s[at])
    per_period = 2.0 if both else 1.0
    return float((at.size - 1) / (per_period * (times[-1] - times[0])))


def windowed_spectrum(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequencies (1/t*), rfft of the mean-removed series under a Hann window, and the window.

    ``t`` must be evenly spaced.
    """
    t, v = np.asarray(t, dtype=float), np.asarray(values, dtype=float)
    w = np.hanning(v.size)
    freq = np.fft.rfftfreq(v.size, d=(t[-1] - t[0]) / (v.size - 1))
    return freq, np.fft.rfft((v - v.mean()) * w), w


def high_frequency_rms(t: np.ndarray, values: np.ndarray, cutoff: float) -> float:
    """Root mean square of the part of ``values`` above frequency ``cutoff`` (1/t* units).

    ``t`` must be evenly spaced. The mean is removed, a Hann window keeps the strong low frequencies
    from leaking upwards, and the power above ``cutoff`` is summed (Parseval, corrected for the
    window's mean square); e.g. ``cutoff = 3 St`` isolates what rings above the shedding harmonics
    that matter, such as the acoustic modes of a weakly compressible solver.
    """
    n = np.asarray(values).size
    if n < 4:
        return float("nan")
    freq, spectrum, w = windowed_spectrum(t, values)
    power = np.abs(spectrum) ** 2
    power[1:(n + 1) // 2] *= 2.0  # one-sided: every bin but DC (and Nyquist for even sizes) counts twice
    return float(np.sqrt(power[freq > cutoff].sum() / np.mean(w * w)) / n)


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


def spread(values) -> dict:
    """The mean and the lowest and highest of ``values``: how the study quotes a figure over seeds or phases."""
    return {"mean": float(np.mean(values)), "min": float(np.min(values)), "max": float(np.max(values))}


def improvement_factor(uncontrolled: float, controlled: float, symmetric: float) -> float:
    """``r_X = (<C_X>_nc - <C_X>_afc) / (<C_X>_nc - <C_X>_sym) - 1`` (docs/training.md)."""
    denom = uncontrolled - symmetric
    return float("nan") if denom == 0 or not math.isfinite(denom) else (uncontrolled - controlled) / denom - 1.0
