import pytest
import torch

import afc_graph
from afc_graph.solver import FlowState, SimulationDiverged

from ..conftest import FAST, TEST_BANK

SHORT = {"t_end": 1.0, "bank": TEST_BANK, "flow": FAST}


@pytest.fixture(scope="module")
def env():
    return afc_graph.make_env("cylinder11", num_envs=3, **SHORT)


def test_shapes_truncation_and_partial_reset(env):
    obs = env.reset(seed=0)
    assert obs.shape == (3, 11, 3)
    for k in range(4):
        obs, reward, terminated, truncated, info = env.step(torch.tensor([0.0, 0.5, -1.0]))
        assert reward.shape == (3,) and truncated.shape == (3,)
        assert truncated.tolist() == [k == 3] * 3
    assert set(info) >= {"drag", "lift", "jet_strength", "time"}
    torch.testing.assert_close(info["time"], torch.full((3,), 1.0, dtype=torch.float64))
    env.reset_at([1], phases=[5])
    assert env.action_count.tolist() == [4, 0, 4] and int(env.phase[1]) == 5
    assert float(env.flow.time(env.state)[1]) == 0.0


def test_action_shapes(env):
    env.reset(seed=0)
    per_node = torch.rand(3, 11) * 2 - 1
    torch.testing.assert_close(env.jet_command(per_node), per_node.mean(1) * env.max_strength)
    torch.testing.assert_close(env.jet_command(per_node[..., None]), per_node.mean(1) * env.max_strength)
    with pytest.raises(ValueError, match=r"allowed: \(3,\)"):
        env.jet_command(torch.zeros(2))
    with pytest.raises(ValueError, match="non-finite"):
        env.jet_command(torch.tensor([0.0, float("nan"), 0.0]))


def test_seeded_reset_is_reproducible(env):
    a = env.reset(seed=11)
    phases = env.phase.clone()
    b = env.reset(seed=11)
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert torch.equal(phases, env.phase)


def test_uncontrolled_reward_is_near_zero_and_divergence_is_not_a_reward(env):
    env.reset(seed=0)
    rewards = [env.step(torch.zeros(3))[1] for _ in range(4)]
    # relative drag reward: 0 at the uncontrolled mean drag; lift penalty 0.2 |<C_L>| with |C_L| <= ~1.1.
    assert all(float(r.abs().max()) < 0.6 for r in rewards)
    f = env.state.populations.clone()
    f[2, :, 40, 20] = float("nan")
    env.state = FlowState(f, env.state.jet_strength, env.state.step)
    with pytest.raises(SimulationDiverged, match="^rollout: flow 2 diverged") as info:
        env.step(torch.zeros(3))
    assert info.value.flow_index == 2 and info.value.stage == "rollout"


def test_graph_form(env):
    x, edge_index = env.graph()
    assert x.shape == (3, 11, 3) and edge_index.shape == (2, 2 * len(env.probe_graph.edges))


def test_each_agent_is_clipped_before_the_mean(env):
    """Ten agents at -1 and one at +21 command the mean of the clipped actions, -9/11, not +1."""
    per_node = torch.full((3, 11), -1.0)
    per_node[:, 4] = 21.0
    torch.testing.assert_close(env.jet_command(per_node), torch.full((3,), -9.0 / 11.0) * env.max_strength)
    torch.testing.assert_close(env.jet_command(torch.tensor([3.0, -7.0, 0.5])),
                               torch.tensor([1.0, -1.0, 0.5]) * env.max_strength)


def test_feature_columns_follow_the_scenario_order():
    env = afc_graph.make_env("cylinder11", num_envs=1, observation={"features": ["position", "pressure"]}, **SHORT)
    assert env.feature_index("pressure") == slice(2, 3) and env.feature_index("position") == slice(0, 2)
    obs = env.reset(seed=0)
    torch.testing.assert_close(obs[0, :, 0:2], env.node_positions)
    with pytest.raises(ValueError, match=r"'velocity' is not an observed feature"):
        env.feature_index("velocity")
