"""Spectrum of the uncontrolled drag: where the weakly compressible solver rings, against the incompressible reference.

Reads start-state banks (their C_D series over the statistics window; ``afc-graph validate --cache
--cache-dir DIR`` writes them) and a reference CSV (t, cd, cl), prints one JSON line per series with
the rms of C_D above three times the shedding frequency (``afc_graph.validation.ringing_rms``) and the
frequency of the strongest peak there, and draws the Hann-windowed amplitude spectra in one figure.

    python benchmarks/drag_spectrum.py --banks /tmp/banks/bank-n40-*.pt \
        --reference ../shared/reference/fenics_rabault_uncontrolled.csv --plot docs/figures/drag_spectrum.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from afc_graph.plots import pyplot, read_reference
from afc_graph.solver import bank as bank_mod
from afc_graph.statistics import high_frequency_rms, strouhal, windowed_spectrum


def amplitude_spectrum(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (1/t*) and one-sided amplitude spectrum of the mean-removed, Hann-windowed series."""
    freq, spectrum, w = windowed_spectrum(t, values)
    return freq, np.abs(spectrum) * 2.0 / w.sum()


def describe(label: str, t: np.ndarray, cd: np.ndarray, st: float) -> dict:
    f, a = amplitude_spectrum(t, cd)
    high = f > 3 * st
    return {"bench": "drag_spectrum", "series": label, "strouhal": st, "duration": float(t[-1] - t[0]),
            "cd_ringing_rms": high_frequency_rms(t, cd, 3 * st),
            "ringing_peak_frequency": float(f[high][np.argmax(a[high])]), "cd_max": float(cd.max())}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--banks", nargs="+", default=[])
    p.add_argument("--reference", default=None)
    p.add_argument("--plot", default=None)
    args = p.parse_args(argv)
    curves = []
    for path in args.banks:
        bank = bank_mod.load(path)
        cd = bank.series[0].double().numpy()
        t = (np.arange(cd.size) + 1) * bank.config.dt
        c = bank.config
        label = f"LBM {c.cells_per_diameter} cells/D, U = {c.lattice_velocity:g}, ζ/ν = {c.bulk_viscosity_ratio:g}"
        curves.append((label, t, cd, bank.uncontrolled["strouhal"]))
    if args.reference:
        t, cd, cl = read_reference(args.reference)
        curves.append((f"reference: {Path(args.reference).stem}", t, cd, strouhal(t, cl)))
    for label, t, cd, st in curves:
        print(json.dumps(describe(label, t, cd, st)), flush=True)
    if args.plot:
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(7.5, 4.2))
        for label, t, cd, st in curves:
            f, a = amplitude_spectrum(t, cd)
            ax.semilogy(f / st, np.maximum(a, 1e-7), lw=1, label=label)
        ax.axvline(3.0, color="grey", lw=0.8, ls=":")
        ax.set_xlim(0, 25)
        ax.set_xlabel("frequency / shedding frequency")
        ax.set_ylabel("amplitude of C_D")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        plt.close(fig)


if __name__ == "__main__":
    main()
