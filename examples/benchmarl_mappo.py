"""BenchMARL's MAPPO on the batched env: the cylinder as a BenchMARL task.

BenchMARL pins ``torchrl<0.12``, older than the TorchRL the rest of the project tests with, so it gets a
venv of its own (docs/integrations.md says which versions were tested):

    python3 -m venv .venv-benchmarl
    .venv-benchmarl/bin/pip install torch==2.13.0 benchmarl==1.5.2 -e .
    .venv-benchmarl/bin/pip uninstall -y torchvision   # a declared dependency that BenchMARL does not import
    .venv-benchmarl/bin/python examples/benchmarl_mappo.py --iterations 2 --fast-grid

A task is a :class:`benchmarl.environments.TaskClass` that builds the env and reports its specs, plus an
enum naming it. The env is :class:`CylinderTorchRLEnv` itself (already batched: BenchMARL's ``n_envs``
becomes its number of flows), so the group is ``"probe"`` with every probe an agent, and the centralised
critic of MAPPO sees all the probes' observations. Prints one JSON line per iteration.
"""

from __future__ import annotations

import argparse
import json
import tempfile

from benchmarl.algorithms import MappoConfig
from benchmarl.environments.common import Task, TaskClass
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.experiment.callback import Callback
from benchmarl.models.mlp import MlpConfig
from torch import nn

from afc_graph.envs.torchrl_env import CylinderTorchRLEnv
from afc_graph.scenario import FAST_GRID


class CylinderTaskClass(TaskClass):
    """The cylinder as a BenchMARL task; ``config`` holds the scenario name and its overrides."""

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        config = dict(self.config)
        scenario = config.pop("scenario", "cylinder11")

        def make():
            env = CylinderTorchRLEnv(scenario, num_envs=num_envs, device=device, **config)
            env.set_seed(seed)
            return env

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def max_steps(self, env) -> int:
        return env.core.max_actions

    def has_render(self, env) -> bool:
        return False

    def group_map(self, env):
        return env.group_map

    def observation_spec(self, env):
        return env.full_observation_spec_unbatched.clone()  # BenchMARL wants the specs of one flow

    def info_spec(self, env):
        return None

    def state_spec(self, env):
        return None  # the centralised critic takes every probe's observation

    def action_spec(self, env):
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env):
        return None

    @staticmethod
    def env_name() -> str:
        return "afc_graph"


class CylinderTask(Task):
    """BenchMARL's enum of this environment's tasks (built with ``get_task(config=...)``)."""

    CYLINDER = None

    @staticmethod
    def associated_class():
        return CylinderTaskClass


class _Log(Callback):
    def __init__(self):
        super().__init__()
        self.history = []

    def on_batch_collected(self, batch):
        row = {"example": "benchmarl_mappo", "iteration": len(self.history) + 1,
               "frames": int(batch.numel()), "mean_reward": float(batch.get(("next", "probe", "reward")).mean())}
        self.history.append(row)
        print(json.dumps(row), flush=True)


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="cylinder11")
    p.add_argument("--iterations", type=int, default=5)
    p.add_argument("--envs", type=int, default=4, help="flows per batch")
    p.add_argument("--frames", type=int, default=16, help="control steps per flow and iteration")
    p.add_argument("--t-end", type=float, default=4.0, help="episode length, t*")
    p.add_argument("--fast-grid", action="store_true", help="the 10 cells/D grid instead of the scenario's")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    task = CylinderTask.CYLINDER.get_task(config={
        "scenario": args.scenario, "t_end": args.t_end, **({"flow": dict(FAST_GRID)} if args.fast_grid else {})})

    config = ExperimentConfig.get_from_yaml()
    frames = args.envs * args.frames
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.on_policy_n_envs_per_worker = args.envs
    config.on_policy_collected_frames_per_batch = frames
    config.on_policy_minibatch_size = frames
    config.on_policy_n_minibatch_iters = 4
    config.max_n_frames = frames * args.iterations
    config.evaluation = False
    config.loggers = []
    config.render = False
    config.checkpoint_interval = 0
    config.save_folder = tempfile.mkdtemp(prefix="benchmarl-afc-")
    model = MlpConfig(num_cells=[32, 32], activation_class=nn.Tanh, layer_class=nn.Linear)
    log = _Log()
    experiment = Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=model,
                            critic_model_config=model, seed=args.seed, config=config, callbacks=[log])
    experiment.run()
    return log.history


if __name__ == "__main__":
    main()
