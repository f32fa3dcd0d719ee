"""Figures (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def read_reference(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t, cd, cl columns of a reference CSV (``#`` comment lines allowed)."""
    lines = [ln for ln in Path(path).read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    header = [h.strip() for h in lines[0].split(",")]
    data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    col = {name: data[:, k] for k, name in enumerate(header)}
    return col["t"], col["cd"], col["cl"]


def plot_validation(bank, path, reference=None) -> Path:
    """C_D(t), C_L(t) of the bank's statistics window, against a reference series if given."""
    plt = pyplot()
    cd, cl = bank.series.double().numpy()
    t = np.arange(cd.size) * bank.config.dt
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    n = bank.config.cells_per_diameter
    axes[0].plot(t, cd, label=f"afc-graph LBM, {n} cells/D")
    axes[1].plot(t, cl, label=f"afc-graph LBM, {n} cells/D")
    if reference:
        tr, cdr, clr = read_reference(reference)
        # Align phases: shift the reference so its first upward lift zero crossing matches ours.
        shift = _first_up_crossing(t, cl - cl.mean()) - _first_up_crossing(tr, clr - clr.mean())
        keep = (tr + shift >= 0) & (tr + shift <= t[-1])
        axes[0].plot(tr[keep] + shift, cdr[keep], "--", label=f"reference: {Path(reference).stem}")
        axes[1].plot(tr[keep] + shift, clr[keep], "--", label=f"reference: {Path(reference).stem}")
    axes[0].set_ylabel("$C_D$")
    axes[1].set_ylabel("$C_L$")
    axes[1].set_xlabel("$t^*$ (statistics window; reference shifted to the same phase)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _first_up_crossing(t, s) -> float:
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    return float(t[up[0]]) if up.size else 0.0
