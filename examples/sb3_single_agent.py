"""Stable-Baselines3 PPO on the single-agent view (one agent sees all probes and drives the jets).

    pip install -e '.[sb3]'
    python examples/sb3_single_agent.py --timesteps 2048 --fast-grid

Prints one JSON line per evaluation: the mean episode return of the greedy policy.
"""

from __future__ import annotations

import argparse
import json

import gymnasium
from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy

import afc_graph  # noqa: F401 - registers afc_graph/CylinderSingle-v0
from afc_graph.scenario import FAST_GRID


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="cylinder11")
    p.add_argument("--timesteps", type=int, default=4096, help="environment steps (control intervals) to train")
    p.add_argument("--t-end", type=float, default=5.0, help="episode length, t*")
    p.add_argument("--fast-grid", action="store_true", help="the 10 cells/D grid instead of the scenario's")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    overrides = {"t_end": args.t_end, **({"flow": dict(FAST_GRID)} if args.fast_grid else {})}
    env = gymnasium.make("afc_graph/CylinderSingle-v0", scenario=args.scenario, **overrides)
    model = PPO("MlpPolicy", env, n_steps=min(512, args.timesteps), batch_size=64, seed=args.seed, verbose=0)
    model.learn(total_timesteps=args.timesteps)
    mean, std = evaluate_policy(model, env, n_eval_episodes=1, deterministic=True)
    out = {"example": "sb3_single_agent", "timesteps": args.timesteps, "mean_return": float(mean),
           "std_return": float(std)}
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
