"""Where one PPO iteration's time goes: rollout (solver and networks), actor update, critic update.

Builds a trainer of ``--envs`` flows on the scenario's grid (the accurate default unless ``--fast-grid``),
runs ``--iterations`` iterations and prints one JSON line: the median wall and CPU seconds (CPU: all threads
of the process) of each phase as the trainer logs them (``time/*`` in progress.csv), the epochs the
actor and critic took, and the rollout split into the networks' forward passes and the rest (the solver
and the env). The networks are timed by wrapping them, in the same run.

    python benchmarks/iteration_profile.py --envs 32 --iterations 2
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time

from afc_graph.scenario import FAST_GRID
from agents.ppo import PPOConfig, Trainer


class _Timed:
    """Calls ``module`` and adds the wall seconds it took to ``self.seconds``."""

    def __init__(self, module):
        self.module, self.seconds = module, 0.0

    def __call__(self, *args):
        start = time.perf_counter()
        out = self.module(*args)
        self.seconds += time.perf_counter() - start
        return out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="cylinder11")
    p.add_argument("--policy", default="gcn")
    p.add_argument("--envs", type=int, default=32)
    p.add_argument("--iterations", type=int, default=2)
    p.add_argument("--t-end", type=float, default=None, help="episode length (default: the scenario's)")
    p.add_argument("--fast-grid", action="store_true")
    args = p.parse_args(argv)
    overrides = {"flow": dict(FAST_GRID)} if args.fast_grid else {}
    with tempfile.TemporaryDirectory() as out:
        cfg = PPOConfig(scenario=args.scenario, policy=args.policy, num_envs=args.envs, iterations=args.iterations,
                        t_end=args.t_end, compile=True, overrides=overrides)
        trainer = Trainer(cfg, out, progress=False)
        networks = []
        rollout = trainer.rollout

        def timed_rollout():
            actor, critic = trainer.actor, trainer.critic
            trainer.actor, trainer.critic = _Timed(actor), _Timed(critic)
            try:
                return rollout()
            finally:
                networks.append(trainer.actor.seconds + trainer.critic.seconds)
                trainer.actor, trainer.critic = actor, critic

        trainer.rollout = timed_rollout
        history = trainer.run()
    med = lambda key: statistics.median(row[key] for row in history)  # noqa: E731
    phases = ("rollout", "actor", "critic")
    row = {"bench": "iteration_profile", "scenario": args.scenario, "policy": args.policy, "envs": args.envs,
           "cells_per_diameter": trainer.scenario.flow.cells_per_diameter,
           "refinement_ends": list(trainer.scenario.flow.refinement_ends), "iterations": args.iterations,
           "env_tstar_per_iteration": args.envs * trainer.env.max_actions * trainer.scenario.episode.control_interval,
           **{f"{ph}_wall_s": round(med(f"time/{ph}_s"), 3) for ph in phases},
           **{f"{ph}_cpu_s": round(med(f"time/{ph}_cpu_s"), 3) for ph in phases},
           "rollout_networks_wall_s": round(statistics.median(networks), 3),
           "actor_epochs": [row["losses/actor_epochs"] for row in history],
           "critic_epochs": [row["losses/critic_epochs"] for row in history]}
    row["rollout_solver_wall_s"] = round(row["rollout_wall_s"] - row["rollout_networks_wall_s"], 3)
    total = sum(row[f"{ph}_wall_s"] for ph in phases)
    row["shares"] = {ph: round(row[f"{ph}_wall_s"] / total, 3) for ph in phases}
    print(json.dumps(row), flush=True)
    return row


if __name__ == "__main__":
    main()
