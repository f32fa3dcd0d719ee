"""Grid and Mach-number convergence of the uncontrolled and symmetric cases (docs/validation.md).

Prints one JSON line per run:

* ``--case shedding``: the uncontrolled flow from the perturbed Poiseuille start, ``--warmup`` t*
  then statistics over ``--window`` t* (mean C_D, C_L amplitude, St, ... as ``afc-graph validate``).
* ``--case symmetric``: the steady half-domain case for ``--t-end`` t*, drag averaged over its last
  ``--average`` t*.
* ``--mach U [U ...]``: instead of a fresh start at every lattice velocity, one developed (or steady)
  state at ``lattice_velocity = 0.05`` is rescaled to each ``U`` (velocity times ``U / 0.05``,
  density deviation times its square), relaxed for ``--relax`` t* and measured. The rescaled start
  carries almost no sound, so the steady drag comes out quiet to 1e-4 instead of the +-0.005 that the
  impulsive Poiseuille start leaves ringing in the channel.

    python benchmarks/convergence_study.py --case symmetric --resolution 30 40 56 60
    python benchmarks/convergence_study.py --case shedding --resolution 48 56
    python benchmarks/convergence_study.py --case symmetric --resolution 40 --mach 0.025 0.035 0.05 0.075 0.1
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np
import torch

from afc_graph.cli import parse_override
from afc_graph.solver import CylinderFlow, FlowState, SolverConfig
from afc_graph.solver.lattice import equilibrium, moments
from afc_graph.statistics import summarize


def _run(flow: CylinderFlow, state: FlowState, duration: float, check: bool = True):
    """Advance in 1 t* chunks; returns the state and the per-step drag and lift of the whole run."""
    steps, drag, lift = flow.config.steps_for(duration), [], []
    chunk = flow.config.steps_for(1.0)
    while steps > 0:
        state, rec = flow.advance(state, torch.zeros(state.batch_size), min(chunk, steps), check=check)
        drag.append(rec.drag[0].double().numpy())
        lift.append(rec.lift[0].double().numpy())
        steps -= chunk
    return state, np.concatenate(drag), np.concatenate(lift)


def _measure(case: str, flow: CylinderFlow, state: FlowState, args) -> dict:
    cfg = flow.config
    if case == "symmetric":
        state, drag, _ = _run(flow, state, args.t_end if args.mach is None else args.relax, check=args.mach is None)
        tail = drag[-cfg.steps_for(args.average):]
        return {"symmetric_cd": float(tail.mean()), "symmetric_cd_spread": float(tail.max() - tail.min())}
    state, _, _ = _run(flow, state, args.warmup if args.mach is None else args.relax, check=args.mach is None)
    state, drag, lift = _run(flow, state, args.window)
    t = (np.arange(drag.size) + 1) * cfg.dt
    return summarize(t, drag, lift)


def _rescaled(state: FlowState, factor: float) -> FlowState:
    rho, ux, uy = moments(state.populations)
    f = equilibrium(1.0 + (rho - 1.0) * factor**2, ux * factor, uy * factor)
    return dataclasses.replace(state, populations=f.contiguous())


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--case", choices=["shedding", "symmetric"], required=True)
    p.add_argument("--resolution", type=int, nargs="+", default=[30])
    p.add_argument("--mach", type=float, nargs="+", default=None, metavar="U",
                   help="lattice velocities for a Mach scan from one rescaled state")
    p.add_argument("--warmup", type=float, default=45.0, help="shedding: t* before the statistics")
    p.add_argument("--window", type=float, default=15.0, help="shedding: statistics window, t*")
    p.add_argument("--t-end", type=float, default=40.0, help="symmetric: t* of the run")
    p.add_argument("--average", type=float, default=4.0, help="symmetric: t* averaged at the end")
    p.add_argument("--relax", type=float, default=10.0, help="Mach scan: t* after rescaling")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--compile", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument("--set", nargs="+", type=parse_override, default=[], metavar="FIELD=VALUE",
                   help="SolverConfig overrides for every run, e.g. trt_max_tau_minus=10 lattice_velocity=0.04")
    args = p.parse_args(argv)
    overrides = dict(args.set)
    torch.set_num_threads(args.threads)
    symmetric = args.case == "symmetric"
    for n in args.resolution:
        base = SolverConfig(**{"cells_per_diameter": n, "symmetric": symmetric, **overrides})
        wall0, cpu0 = time.perf_counter(), time.process_time()
        flow = CylinderFlow(base, compile=args.compile)
        if args.mach is None:
            rows = [(base.lattice_velocity, _measure(args.case, flow, flow.initial_state(1), args))]
        else:
            start, _, _ = _run(flow, flow.initial_state(1), args.t_end if symmetric else args.warmup)
            rows = []
            for u in args.mach:
                other = CylinderFlow(dataclasses.replace(base, lattice_velocity=u), compile=args.compile)
                rows.append((u, _measure(args.case, other, _rescaled(start, u / base.lattice_velocity), args)))
        for u, row in rows:
            print(json.dumps({"bench": "convergence_study", "case": args.case, "cells_per_diameter": n,
                              "lattice_velocity": u, **({"set": overrides} if overrides else {}),
                              "start": "fresh" if args.mach is None else "rescaled",
                              **row, "wall_s": round(time.perf_counter() - wall0, 1),
                              "cpu_s": round(time.process_time() - cpu0, 1)}), flush=True)


if __name__ == "__main__":
    main()
