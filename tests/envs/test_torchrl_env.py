"""TorchRL: the batched EnvBase against check_env_specs, partial resets, SerialEnv, and PettingZooWrapper."""

import torch

from ..conftest import FAST, TEST_BANK, integration

torchrl = integration("torchrl")

from tensordict import TensorDict  # noqa: E402
from torchrl.envs import ParallelEnv, SerialEnv  # noqa: E402
from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import afc_graph  # noqa: E402
from afc_graph.envs.torchrl_env import GROUP, CylinderTorchRLEnv  # noqa: E402

SHORT = {"t_end": 1.0, "bank": TEST_BANK, "flow": FAST}


def test_batched_env_passes_check_env_specs_and_rolls_out():
    env = CylinderTorchRLEnv("cylinder11", num_envs=3, **SHORT)
    check_env_specs(env)
    assert env.batch_size == (3,) and env.group_map[GROUP][0] == "probe_0"
    out = env.rollout(6, break_when_any_done=False)  # the episode is 4 steps: TorchRL resets the done flows
    assert out.batch_size == (3, 6)
    assert out.get((GROUP, "observation")).shape == (3, 6, 11, 3)
    assert out.get(("next", GROUP, "reward")).shape == (3, 6, 11, 1)
    assert bool(out.get(("next", "truncated"))[:, 3].all()) and not bool(out.get(("next", "truncated"))[:, 2].any())


def test_a_partial_reset_restarts_only_the_marked_flows():
    env = CylinderTorchRLEnv("cylinder11", num_envs=3, **SHORT)
    td = env.reset()
    td.set((GROUP, "action"), torch.full((3, 11, 1), 0.5))
    env.step(td)
    before = env.core.state.populations.clone()
    mask = torch.tensor([[False], [True], [False]])
    env.reset(TensorDict({"_reset": mask}, batch_size=(3,)))
    assert torch.equal(env.core.state.populations[0], before[0]) and torch.equal(env.core.state.populations[2],
                                                                                  before[2])
    assert int(env.core.action_count[1]) == 0 and int(env.core.action_count[0]) == 1


def test_serial_env_of_batched_envs():
    env = SerialEnv(2, lambda: CylinderTorchRLEnv("cylinder11", num_envs=2, **SHORT))
    check_env_specs(env)
    assert env.rollout(3).batch_size == (2, 2, 3)
    env.close()


def _two_flows():
    return CylinderTorchRLEnv("cylinder11", num_envs=2, **SHORT)


def test_parallel_env_of_batched_envs_in_worker_processes():
    env = ParallelEnv(2, _two_flows)
    try:
        check_env_specs(env)
        out = env.rollout(3)
        assert out.batch_size == (2, 2, 3)
        reward = out.get(("next", GROUP, "reward"))
        assert torch.isfinite(reward).all() and reward.abs().max() < 5  # per-step relative drag
    finally:
        env.close()


def test_torchrl_pettingzoo_wrapper_on_the_pettingzoo_env():
    """TorchRL's wrapper failed on the reset infos, whose keys differed from the step infos."""
    pz = afc_graph.parallel_env("cylinder11", **SHORT)
    env = PettingZooWrapper(pz, return_state=True, group_map={GROUP: pz.possible_agents})
    check_env_specs(env)
    out = env.rollout(5, break_when_any_done=False)
    assert out.get("state").shape == (5, 33) and out.get(("next", GROUP, "info", "drag")).shape == (5, 11)
