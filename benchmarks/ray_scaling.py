"""Rollouts on Ray workers against one process: wall time per iteration and what the transfers cost.

For each worker count K (0: everything in this process) this builds a trainer of ``--envs`` flows on the
scenario's grid, runs ``--repeats`` rollouts after one warm-up and prints one JSON line: the median wall
time of a rollout, the learner's CPU time, and with workers the median of the slowest worker's own time
(``collect`` inside the worker); the difference to the wall time is the overhead (weights out through the
object store, trajectories back, scheduling).

    python benchmarks/ray_scaling.py --workers 0 1 2 --envs 4 --t-end 2
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time

import torch

from agents.ppo import PPOConfig, Trainer


def measure(workers: int, envs: int, t_end: float, repeats: int, scenario: str, overrides: dict) -> dict:
    with tempfile.TemporaryDirectory() as out:
        trainer = Trainer(PPOConfig(scenario=scenario, num_envs=envs, t_end=t_end, workers=workers, compile=True,
                                    overrides=overrides), out, progress=False)
        env = trainer.env
        walls, cpus, inside = [], [], []
        for k in range(repeats + 1):
            phases = env.draw_phases(envs)
            noise = torch.randn(env.max_actions, envs, generator=torch.Generator().manual_seed(k))
            w0, c0 = time.perf_counter(), time.process_time()
            if trainer.workers is None:
                from agents.ppo import collect

                collect(env, trainer.actor, trainer.critic, phases, noise)
            else:
                data = trainer.workers.collect(trainer.actor, trainer.critic, phases, noise)
                inside.append(float(data["seconds"].max()))
            walls.append(time.perf_counter() - w0)
            cpus.append(time.process_time() - c0)
        if trainer.workers is not None:
            trainer.workers.shutdown()
    walls, cpus, inside = walls[1:], cpus[1:], inside[1:]
    row = {"bench": "ray_scaling", "workers": workers, "envs": envs, "t_end": t_end, "scenario": scenario,
           "env_tstar": envs * t_end, "wall_s": round(statistics.median(walls), 3),
           "learner_cpu_s": round(statistics.median(cpus), 3)}
    if inside:
        row["slowest_worker_s"] = round(statistics.median(inside), 3)
        row["overhead_s"] = round(row["wall_s"] - row["slowest_worker_s"], 3)
    return row


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--envs", type=int, default=4)
    p.add_argument("--t-end", type=float, default=2.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--scenario", default="cylinder11")
    p.add_argument("--fast-grid", action="store_true")
    args = p.parse_args(argv)
    from afc_graph.scenario import FAST_GRID

    overrides = {"flow": dict(FAST_GRID)} if args.fast_grid else {}
    for k in args.workers:
        print(json.dumps(measure(k, args.envs, args.t_end, args.repeats, args.scenario, overrides)), flush=True)


if __name__ == "__main__":
    main()
