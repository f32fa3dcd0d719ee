import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test, state_test
from pettingzoo.utils.conversions import parallel_to_aec

import afc_graph
from afc_graph import available_scenarios

from ..conftest import FAST, TEST_BANK

SHORT = {"t_end": 1.0, "bank": TEST_BANK, "flow": FAST}


@pytest.mark.parametrize("name", available_scenarios())
def test_pettingzoo_contracts_for_every_scenario(name):
    parallel_api_test(afc_graph.parallel_env(name, **SHORT), num_cycles=10)
    parallel_seed_test(lambda: afc_graph.parallel_env(name, **SHORT), num_cycles=10)
    env = afc_graph.parallel_env(name, **SHORT)
    state_test(parallel_to_aec(afc_graph.parallel_env(name, **SHORT)), env)


def test_agents_spaces_reward_and_truncation():
    env = afc_graph.parallel_env("cylinder11", **SHORT)
    assert env.possible_agents == [f"probe_{i}" for i in range(11)]
    assert env.observation_space("probe_3") is env.observation_space("probe_3")  # cached
    assert env.action_space("probe_0").shape == (1,)
    obs, infos = env.reset(seed=3)
    assert obs["probe_0"].shape == (3,) and env.state().shape == (11, 3)
    np.testing.assert_allclose(env.state()[:, 1:], env.core.layout.flow_aligned(), rtol=1e-6)
    for k in range(4):
        obs, rewards, terms, truncs, infos = env.step({a: np.array([0.5], np.float32) for a in env.agents})
        assert len(set(rewards.values())) == 1  # one shared reward
        assert all(v == (k == 3) for v in truncs.values())  # all agents truncated together at t_end
    assert env.agents == []
    assert infos["probe_0"]["jet_strength"] == pytest.approx(0.5 * 0.067, rel=0.02)  # Q / Q_ref after smoothing


def test_jet_command_is_the_mean_of_agent_actions():
    env = afc_graph.parallel_env("cylinder11", **SHORT)
    env.reset(seed=0)
    actions = {a: np.array([1.0 if i < 4 else -0.5], np.float32) for i, a in enumerate(env.agents)}
    env.step(actions)
    expected = np.mean([v[0] for v in actions.values()]) * env.core.max_strength
    # The applied strength relaxes toward the command within 0.25 t* (time constant 0.05 t*).
    applied = float(env.core.state.jet_strength[0])
    assert applied == pytest.approx(expected, rel=1e-2)


def test_registered_in_pettingzoo_and_graph_and_render():
    import pettingzoo

    import afc_graph.envs  # noqa: F401 - registers the id

    env = pettingzoo.make("parallel", "afc_graph/Cylinder-v0", render_mode="rgb_array", **SHORT)
    env.reset(seed=0)
    data = env.graph()
    assert tuple(data.x.shape) == (11, 3) and data.edge_index.shape[0] == 2 and tuple(data.pos.shape) == (11, 2)
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3 and image.std() > 10


@pytest.mark.parametrize("bad", [np.array([0.5, 99.0], np.float32), [0.5, 99], np.zeros((1, 2), np.float32)])
def test_an_action_that_is_not_one_number_is_refused_naming_the_agent(bad):
    env = afc_graph.parallel_env("cylinder11", **SHORT)
    env.reset(seed=0)
    actions = {a: np.zeros(1, np.float32) for a in env.agents}
    actions["probe_7"] = bad
    with pytest.raises(ValueError, match=r"the action of probe_7 has shape .*allowed: one number"):
        env.step(actions)
