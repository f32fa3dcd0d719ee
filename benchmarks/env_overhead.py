"""Environment step overhead beyond the solver: CylinderEnv.step vs CylinderFlow.advance, same batch and steps.

Prints one JSON line per (resolution, batch, mode) with medians of wall and CPU seconds per control step:

    python benchmarks/env_overhead.py --resolution 10 30 --batch 1 8 --threads 1 [--cache-dir DIR]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch

import afc_graph


def _timed_pair(first, second, repeats):
    """Medians of (wall, CPU) seconds of two callables, interleaved so that drifts hit both alike."""
    rows = {0: ([], []), 1: ([], [])}
    for _ in range(repeats):
        for k, fn in enumerate((first, second)):
            w, c = time.perf_counter(), time.process_time()
            fn()
            rows[k][0].append(time.perf_counter() - w)
            rows[k][1].append(time.process_time() - c)
    return [(statistics.median(rows[k][0]), statistics.median(rows[k][1])) for k in (0, 1)]


def measure(resolution, batch, mode, repeats, cache_dir, scenario):
    env = afc_graph.make_env(scenario, num_envs=batch, compile={"eager": False}.get(mode, mode), cache_dir=cache_dir,
                             flow={"cells_per_diameter": resolution}, t_end=1000.0)
    env.reset(seed=0)
    actions = torch.zeros(batch)
    env.step(actions)  # warm-up / compile
    command = env.jet_command(actions)

    def solver_only():
        env.state, _ = env.flow.advance(env.state, command, env.steps_per_action)

    (env_wall, env_cpu), (sol_wall, sol_cpu) = _timed_pair(lambda: env.step(actions), solver_only, repeats)
    return {"bench": "env_overhead", "scenario": scenario, "resolution": resolution, "B": batch,
            "mode": mode, "backend": env.flow.backend, "solver_steps_per_action": env.steps_per_action,
            "env_step_wall_s": round(env_wall, 5), "env_step_cpu_s": round(env_cpu, 5),
            "solver_wall_s": round(sol_wall, 5), "solver_cpu_s": round(sol_cpu, 5),
            "overhead_fraction_wall": round((env_wall - sol_wall) / env_wall, 4),
            "overhead_fraction_cpu": round((env_cpu - sol_cpu) / env_cpu, 4)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="cylinder11")
    p.add_argument("--resolution", type=int, nargs="+", default=[10])
    p.add_argument("--batch", type=int, nargs="+", default=[1, 8])
    p.add_argument("--modes", nargs="+", choices=["eager", "inductor", "native"], default=["eager"],
                   help="solver backend (result files before 2026-12-14 afternoon: 'compiled' = inductor)")
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--cache-dir", default=None)
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    for n in args.resolution:
        for b in args.batch:
            for mode in args.modes:
                print(json.dumps(measure(n, b, mode, args.repeats, args.cache_dir, args.scenario)),
                      flush=True)


if __name__ == "__main__":
    main()
