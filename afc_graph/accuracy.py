"""How accurate a solver configuration is, as measured, and a warning when a run uses one that misses the bar.

The accuracy bar (docs/validation.md): uncontrolled ⟨C_D⟩, Strouhal number and symmetric drag within 1%
of 3.205 / 0.300 / 2.933, C_L,max within 2% of 1.00, the jet-response case within 2% of the converged
(80 cells/D) result for ⟨C_D⟩, ⟨C_L⟩ and St, and the jet mass flux within 1%. ``accuracy.json`` beside
this module holds the errors measured by ``benchmarks/accuracy_cost.py`` for the configurations the
package ships or documents, keyed by the full solver configuration.

Example::

    >>> from afc_graph.solver import SolverConfig
    >>> from afc_graph.accuracy import measured_errors
    >>> errors = measured_errors(SolverConfig(cells_per_diameter=10, lattice_velocity=0.05))
    >>> round(errors["mean_cd"], 3)  # doctest: +SKIP
    0.078
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from functools import lru_cache
from importlib import resources

from .solver import SolverConfig

#: Largest allowed |relative error| per quantity (the jet-flux error is already relative to the command).
BAR = {"mean_cd": 0.01, "strouhal": 0.01, "symmetric_cd": 0.01, "cl_max": 0.02, "jet_mean_cd": 0.02,
       "jet_mean_cl": 0.02, "jet_strouhal": 0.02, "jet_flux_error": 0.01}
#: The ringing part of the bar: rms of C_D above three times the shedding frequency (the incompressible
#: FEniCS reference series has 0.0001 by that measure) and the Schaefer-Turek bounds on C_D,max.
RINGING_BAR = {"cd_ringing_rms": 0.003, "cd_max": (3.22, 3.24)}
_WARNED: set = set()


class AccuracyWarning(UserWarning):
    """A run uses a solver configuration that misses the accuracy bar, or whose accuracy was never measured."""


@lru_cache(maxsize=1)
def _table() -> list[dict]:
    text = resources.files(__package__).joinpath("accuracy.json").read_text(encoding="utf-8")
    return json.loads(text)["configurations"]


def _full(config: dict) -> dict:
    """Every field of a configuration written with only its changes from the default (the fields that
    ``SolverConfig.to_dict`` leaves out at their defaults included)."""
    full = dataclasses.asdict(SolverConfig.from_dict(config))
    full["refinement_ends"] = list(full["refinement_ends"])
    full["refinement_box"] = list(full["refinement_box"])
    return full


def measured(config: SolverConfig) -> dict | None:
    """The table's entry for exactly this configuration (``errors``, ``cd_ringing_rms``, ``cd_max``, cost), or
    ``None`` if it was never measured."""
    key = _full(config.to_dict())
    for entry in _table():
        if _full(entry["config"]) == key:
            return dict(entry)
    return None


def measured_errors(config: SolverConfig) -> dict | None:
    """Signed relative errors measured for exactly this configuration, or ``None`` if it was never measured."""
    entry = measured(config)
    return None if entry is None else dict(entry["errors"])


def misses(errors: dict) -> dict:
    """The quantities of ``errors`` outside the bar."""
    return {k: v for k, v in errors.items() if k in BAR and not abs(v) <= BAR[k]}


def warn_if_inaccurate(config: SolverConfig, stacklevel: int = 3) -> None:
    """Warn once per configuration when its measured errors miss the bar, or when it was never measured."""
    key = json.dumps(config.to_dict(), sort_keys=True)
    if key in _WARNED:
        return
    _WARNED.add(key)
    errors = measured_errors(config)
    if errors is None:
        warnings.warn(f"the accuracy of this solver configuration ({describe(config)}) has not been measured "
                      f"(the nearest measured one differs in {', '.join(nearest_difference(config))}); "
                      "benchmarks/accuracy_cost.py measures it", AccuracyWarning, stacklevel=stacklevel)
        return
    bad = misses(errors)
    if bad:
        listed = ", ".join(f"{k} {100 * v:+.1f}%" for k, v in bad.items())
        warnings.warn(f"this solver configuration ({describe(config)}) misses the accuracy bar "
                      f"(docs/validation.md): {listed}", AccuracyWarning, stacklevel=stacklevel)


def describe(config: SolverConfig) -> str:
    """The grid in a few words: its blocks' resolutions (and their ends) and the lattice velocity."""
    ends = config.block_ends
    cells = "/".join(str(config.cells_per_diameter // 2**k) for k in range(len(ends) + 1))
    grid = f"{cells} cells/D" + (f", refined to x = {', '.join(f'{e:g}' for e in ends)} D" if ends else "")
    if config.box:
        grid += f", the finest in a box from x = {config.box[0]:g} D, |y - H/2| <= {config.refinement_box[1]:g} D"
    return f"{grid}, lattice velocity {config.lattice_velocity:g}"


def nearest_difference(config: SolverConfig) -> list[str]:
    """The fields in which ``config`` differs from the measured configuration closest to it (fewest fields)."""
    key = _full(config.to_dict())
    best = None
    for entry in _table():
        measured = _full(entry["config"])
        fields = [f"{k}={key[k]!r} (measured: {measured[k]!r})" for k in key if key[k] != measured[k]]
        if best is None or len(fields) < len(best):
            best = fields
    return best or []
