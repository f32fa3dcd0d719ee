"""MAPPO with TorchRL's own modules on the batched env: a shared actor per probe, a centralised critic.

    pip install -e '.[torchrl]'
    python examples/torchrl_mappo.py --iterations 3 --fast-grid

Each iteration collects ``--envs`` flows x ``--frames`` steps with a ``Collector``, computes GAE
advantages and takes ``--epochs`` passes of ``ClipPPOLoss``. Prints one JSON line per iteration (mean
reward and the last loss).
"""

from __future__ import annotations

import argparse
import json

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from afc_graph.envs.torchrl_env import GROUP, CylinderTorchRLEnv
from afc_graph.scenario import FAST_GRID


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="cylinder11")
    p.add_argument("--iterations", type=int, default=5)
    p.add_argument("--envs", type=int, default=4, help="flows per batch")
    p.add_argument("--frames", type=int, default=16, help="control steps per flow and iteration")
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--t-end", type=float, default=4.0, help="episode length, t*")
    p.add_argument("--fast-grid", action="store_true", help="the 10 cells/D grid instead of the scenario's")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.manual_seed(args.seed)
    overrides = {"t_end": args.t_end, **({"flow": dict(FAST_GRID)} if args.fast_grid else {})}
    env = CylinderTorchRLEnv(args.scenario, num_envs=args.envs, **overrides)
    env.set_seed(args.seed)
    n, f = env.core.num_nodes, env.core.num_features

    actor_net = nn.Sequential(MultiAgentMLP(n_agent_inputs=f, n_agent_outputs=2, n_agents=n, centralised=False,
                                            share_params=True, depth=2, num_cells=32, activation_class=nn.Tanh),
                              NormalParamExtractor())
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")]),
        spec=env.action_spec, in_keys=[(GROUP, "loc"), (GROUP, "scale")], out_keys=[(GROUP, "action")],
        distribution_class=TanhNormal, distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True,
        log_prob_key=(GROUP, "sample_log_prob"))
    critic = TensorDictModule(
        MultiAgentMLP(n_agent_inputs=f, n_agent_outputs=1, n_agents=n, centralised=True, share_params=True, depth=2,
                      num_cells=32, activation_class=nn.Tanh),
        in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "state_value")])
    frames = args.envs * args.frames
    collector = Collector(env, actor, frames_per_batch=frames, total_frames=frames * args.iterations)
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=0.2, entropy_coeff=1e-3,
                       normalize_advantage=False)
    loss.set_keys(reward=(GROUP, "reward"), action=(GROUP, "action"), sample_log_prob=(GROUP, "sample_log_prob"),
                  value=(GROUP, "state_value"), done=(GROUP, "done"), terminated=(GROUP, "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optimiser = torch.optim.Adam(loss.parameters(), lr=3e-4)
    history = []
    for k, batch in enumerate(collector):
        # the done flags are per flow; the loss wants them per agent, like the reward
        for key in ("done", "terminated"):
            batch.set(("next", GROUP, key), batch.get(("next", key)).unsqueeze(-1).expand(*batch.batch_size, n, 1))
        with torch.no_grad():
            loss.value_estimator(batch, params=loss.critic_network_params,
                                 target_params=loss.target_critic_network_params)
        flat = batch.reshape(-1)
        for _ in range(args.epochs):
            parts = loss(flat)
            total = parts["loss_objective"] + parts["loss_critic"] + parts["loss_entropy"]
            optimiser.zero_grad()
            total.backward()
            nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
            optimiser.step()
        collector.update_policy_weights_()
        row = {"example": "torchrl_mappo", "iteration": k + 1,
               "mean_reward": float(batch.get(("next", GROUP, "reward")).mean()), "loss": float(total.detach())}
        history.append(row)
        print(json.dumps(row), flush=True)
    collector.shutdown()
    return history


if __name__ == "__main__":
    main()
