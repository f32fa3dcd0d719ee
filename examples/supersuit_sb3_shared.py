"""Parameter sharing with SuperSuit + Stable-Baselines3: every probe agent runs one shared PPO policy.

SuperSuit turns the PettingZoo env into a vector env with one entry per probe agent (and ``--copies``
copies of the env, each entropy-seeded, so they do not run in lockstep); SB3's PPO then trains one
policy on all of them. Each agent outputs its contribution; the env averages them into the jet command.

    pip install -e '.[sb3]'
    python examples/supersuit_sb3_shared.py --timesteps 2048 --fast-grid
"""

from __future__ import annotations

import argparse
import json

import supersuit
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed

import afc_graph
from afc_graph.scenario import FAST_GRID


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="cylinder11")
    p.add_argument("--timesteps", type=int, default=4096, help="agent steps to train (all probes counted)")
    p.add_argument("--t-end", type=float, default=5.0, help="episode length, t*")
    p.add_argument("--copies", type=int, default=2, help="copies of the env in the vector env")
    p.add_argument("--fast-grid", action="store_true", help="the 10 cells/D grid instead of the scenario's")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    overrides = {"t_end": args.t_end, **({"flow": dict(FAST_GRID)} if args.fast_grid else {})}
    env = afc_graph.parallel_env(args.scenario, **overrides)
    vec = supersuit.pettingzoo_env_to_vec_env_v1(env)
    vec = supersuit.concat_vec_envs_v1(vec, args.copies, num_cpus=0, base_class="stable_baselines3")
    # SuperSuit 3.11's vector env has no seed() for SB3 2.9 to call (AttributeError), so the seed goes to the
    # global generators instead; the env copies draw their start phases from the operating system's entropy.
    set_random_seed(args.seed)
    model = PPO("MlpPolicy", vec, n_steps=64, batch_size=64, verbose=0)
    model.learn(total_timesteps=args.timesteps)
    out = {"example": "supersuit_sb3_shared", "timesteps": args.timesteps, "agents": len(env.possible_agents),
           "copies": args.copies, "num_envs": vec.num_envs}
    print(json.dumps(out))
    vec.close()
    return out


if __name__ == "__main__":
    main()
