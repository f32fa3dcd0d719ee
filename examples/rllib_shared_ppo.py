"""RLlib's multi-agent PPO on the PettingZoo env: one policy shared by every probe agent, on a local Ray cluster.

    pip install -e '.[rllib]'        # ray[rllib] pins its own gymnasium (1.2.2 for Ray 2.61)
    python examples/rllib_shared_ppo.py --iterations 3 --fast-grid

Prints one JSON line per iteration with RLlib's mean episode return.
"""

from __future__ import annotations

import argparse
import json


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="cylinder11")
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--t-end", type=float, default=2.0, help="episode length, t*")
    p.add_argument("--batch", type=int, default=64, help="agent steps per training batch (all probes counted)")
    p.add_argument("--fast-grid", action="store_true", help="the 10 cells/D grid instead of the scenario's")
    args = p.parse_args(argv)

    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
    from ray.tune.registry import register_env

    import afc_graph
    from afc_graph.scenario import FAST_GRID

    overrides = {"t_end": args.t_end, **({"flow": dict(FAST_GRID)} if args.fast_grid else {})}
    register_env("afc_graph_cylinder", lambda _: ParallelPettingZooEnv(afc_graph.parallel_env(args.scenario,
                                                                                              **overrides)))
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    config = (PPOConfig()
              .environment("afc_graph_cylinder")
              .env_runners(num_env_runners=0)
              .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, *a, **k: "shared")
              .training(train_batch_size=args.batch, minibatch_size=min(32, args.batch), num_epochs=2))
    algo = config.build_algo()
    history = []
    for k in range(args.iterations):
        result = algo.train()
        runners = result.get("env_runners", {})
        row = {"example": "rllib_shared_ppo", "iteration": k + 1,
               "episode_return_mean": runners.get("episode_return_mean"),
               "env_steps": runners.get("num_env_steps_sampled_lifetime")}
        history.append(row)
        print(json.dumps(row, default=str), flush=True)
    algo.stop()
    return history


if __name__ == "__main__":
    main()
