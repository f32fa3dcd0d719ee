"""Solver throughput: cell updates per second and CPU seconds per env*t*, per backend.

Backends (``--modes``): ``eager`` (torch), ``inductor`` (``torch.compile`` of the step; the
``compiled`` rows of result files before 2026-12-14 afternoon) and ``native`` (the C kernel).

Prints one JSON line per (resolution, batch, mode) and one for this machine's memory
bandwidth, measured in the same run (a large tensor copy), so that the solver's figure
reads as a fraction of the roofline: D2Q9 in fp32 moves at least 72 bytes per cell update
(9 populations read and written, 4 bytes each).

    python benchmarks/solver_throughput.py --resolution 30 40 --batch 1 4 --modes inductor native --threads 1
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import time

import torch

from afc_graph.cli import parse_override
from afc_graph.solver import CylinderFlow, SolverConfig

BYTES_PER_CELL_UPDATE = 72


def memory_bandwidth(repeats: int = 7, device="cpu") -> float:
    """Median bytes/s of copying a 256 MiB float32 tensor (read + write counted)."""
    src = torch.empty(64 * 1024 * 1024, dtype=torch.float32, device=device).uniform_()
    dst = torch.empty_like(src)
    rates = []
    for _ in range(repeats):
        _sync(device)
        t0 = time.perf_counter()
        dst.copy_(src)
        _sync(device)
        rates.append(2 * src.numel() * 4 / (time.perf_counter() - t0))
    return statistics.median(rates)


def _sync(device):
    if torch.device(device).type == "cuda":
        torch.cuda.synchronize()


def measure(resolution: int, batch: int, mode: str, steps: int, repeats: int, device="cpu",
            lattice_velocity: float = 0.05, overrides: dict | None = None) -> dict:
    """Median wall and CPU time of ``repeats`` calls of ``steps`` steps; ``overrides``: further SolverConfig fields."""
    cfg = SolverConfig(**{"cells_per_diameter": resolution, "lattice_velocity": lattice_velocity, **(overrides or {})})
    flow = CylinderFlow(cfg, device=device, compile={"eager": False}.get(mode, mode))
    state = flow.initial_state(batch)
    command = torch.zeros(batch, device=flow.device)
    t0 = time.perf_counter()
    state, _ = flow.advance(state, command, 3)  # warm-up (and compilation)
    _sync(device)
    warmup_s = time.perf_counter() - t0
    walls, cpus = [], []
    for _ in range(repeats):
        _sync(device)
        w0, c0 = time.perf_counter(), time.process_time()
        state, _ = flow.advance(state, command, steps)
        _sync(device)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    wall, cpu = statistics.median(walls), statistics.median(cpus)
    cells = flow.cell_updates_per_step
    updates = cells * steps * batch
    env_tstar = steps * cfg.dt * batch
    return {
        "bench": "solver_throughput", "device": str(flow.device), "threads": torch.get_num_threads(),
        "resolution": resolution, "lattice_velocity": lattice_velocity, "B": batch, "mode": mode,
        "backend": flow.backend, "nodes": cells, "steps": steps, **({"set": overrides} if overrides else {}),
        "wall_s": round(wall, 4), "cpu_s": round(cpu, 4), "warmup_s": round(warmup_s, 2),
        "cell_updates_per_s": round(updates / wall), "cpu_s_per_env_tstar": round(cpu / env_tstar, 4),
        "wall_s_per_env_tstar": round(wall / env_tstar, 4), "env_tstar_per_s": round(env_tstar / wall, 3),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),  # process-wide, so far
    }


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--resolution", type=int, nargs="+", default=[20])
    p.add_argument("--batch", type=int, nargs="+", default=[1])
    p.add_argument("--modes", nargs="+", choices=["eager", "inductor", "native"],
                   default=["eager", "inductor", "native"])
    p.add_argument("--steps", type=int, default=200, help="solver steps per timed call")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--lattice-velocity", type=float, default=0.05, help="sets the steps per t* (default 0.05)")
    p.add_argument("--set", nargs="+", type=parse_override, default=[], metavar="FIELD=VALUE",
                   help="further SolverConfig fields, e.g. refinement_ends=[6.0]")
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    bw = memory_bandwidth(device=args.device)
    print(json.dumps({"bench": "memory_bandwidth", "device": args.device, "bytes_per_s": round(bw),
                      "roofline_cell_updates_per_s": round(bw / BYTES_PER_CELL_UPDATE)}), flush=True)
    for n in args.resolution:
        for b in args.batch:
            for mode in args.modes:
                row = measure(n, b, mode, args.steps, args.repeats, args.device, args.lattice_velocity,
                              dict(args.set))
                row["roofline_fraction"] = round(row["cell_updates_per_s"] * BYTES_PER_CELL_UPDATE / bw, 4)
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
