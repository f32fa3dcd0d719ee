"""Largest jet strength each grid runs stably: constant and bang-bang jets from a developed flow.

For each configuration and each strength s (a fraction of Q_ref, as ``jets.max_strength`` in a scenario)
this runs two flows from bank phase 0 for ``--t-end`` t*: the jets at +s constantly, and switching
between +s and -s every control interval (0.25 t*), and prints one JSON line saying whether both stayed
in range and, if not, when the first diverged. The scenario loader enforces the largest stable strength
measured here (``afc_graph.scenario.MAX_STABLE_JET_STRENGTH``).

    python benchmarks/jet_stability.py --configs 10:0.05 20:0.03 --strengths 0.067 0.1 0.2 0.3 0.5
    python benchmarks/jet_stability.py --configs 40:0.03:5,10 --strengths 0.15 0.2 --equilibrium incompressible
    python benchmarks/jet_stability.py --configs 40:0.03:5,10 --strengths 0.15 0.2 --equilibrium incompressible \
        --set "refinement_box=[1.0,1.2]" bulk_viscosity_ratio=20
"""

from __future__ import annotations

import argparse
import json

import torch

from afc_graph.cli import parse_override
from afc_graph.solver import CylinderFlow, SimulationDiverged, SolverConfig
from afc_graph.solver.bank import load_or_generate
from afc_graph.solver.config import EQUILIBRIA


def run(n: int, u: float, strength: float, t_end: float, interval: float = 0.25, ends=(),
        equilibrium: str = "compressible", overrides: dict | None = None) -> dict:
    config = SolverConfig(cells_per_diameter=n, lattice_velocity=u, refinement_ends=list(ends), equilibrium=equilibrium,
                          **(overrides or {}))
    flow = CylinderFlow(config, compile=True)
    bank = load_or_generate(config, compile=True)
    state = bank.initial_state(flow, [0, 0])
    q = strength * flow.geometry.q_ref
    steps, actions = config.steps_for(interval), round(t_end / interval)
    row = {"bench": "jet_stability", "cells_per_diameter": n, "lattice_velocity": u, "max_strength": strength,
           "t_end": t_end, "stable": True, "equilibrium": equilibrium,
           **({"refinement_ends": list(ends)} if ends else {}), **({"set": overrides} if overrides else {})}
    try:
        for k in range(actions):
            command = torch.tensor([q, q if k % 2 == 0 else -q])
            state, _ = flow.advance(state, command, steps)
    except SimulationDiverged as exc:
        row.update(stable=False, diverged_flow=["constant", "bang-bang"][exc.flow_index], diverged_at=exc.time,
                   quantity=exc.quantity)
    return row


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--configs", nargs="+", default=["10:0.05"],
                   help="CELLS_PER_D:LATTICE_VELOCITY[:REFINEMENT_ENDS], the ends comma-separated (40:0.03:5,10)")
    p.add_argument("--strengths", nargs="+", type=float, default=[0.067, 0.1, 0.2, 0.3, 0.5])
    p.add_argument("--t-end", type=float, default=20.0)
    p.add_argument("--equilibrium", default="compressible", choices=EQUILIBRIA)
    p.add_argument("--set", nargs="+", default=[], metavar="FIELD=VALUE", help="other SolverConfig fields")
    args = p.parse_args(argv)
    overrides = dict(parse_override(item) for item in args.set)
    for item in args.configs:
        n, u, *rest = item.split(":")
        ends = [float(e) for e in rest[0].split(",")] if rest else []
        for s in args.strengths:
            print(json.dumps(run(int(n), float(u), s, args.t_end, ends=ends, equilibrium=args.equilibrium,
                                 overrides=overrides)), flush=True)


if __name__ == "__main__":
    main()
