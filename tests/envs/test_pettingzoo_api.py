import copy
import pickle
import types

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)
from pettingzoo.utils.conversions import parallel_to_aec

import afc_graph
from afc_graph import available_scenarios
from afc_graph.envs import pettingzoo_env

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
    assert obs["probe_0"].shape == (3,) and env.state().shape == (33,) and env.state_space.shape == (33,)
    nodes = afc_graph.parallel_env("cylinder11", state_format="nodes", **SHORT)
    nodes.reset(seed=3)
    assert nodes.state().shape == (11, 3) and nodes.state_space.contains(nodes.state())
    np.testing.assert_allclose(nodes.state()[:, 1:], env.core.layout.flow_aligned(), rtol=1e-6)
    np.testing.assert_array_equal(nodes.state().reshape(-1), env.state())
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


def test_the_pettingzoo_module_conventions_and_the_aec_tests():
    """env(), raw_env(), parallel_env() at module level; PettingZoo's AEC, seed, render and max_cycles tests."""
    api_test(pettingzoo_env.env(**SHORT), num_cycles=10)
    seed_test(lambda: pettingzoo_env.env(**SHORT), num_cycles=10)
    render_test(lambda render_mode=None: pettingzoo_env.raw_env(render_mode=render_mode, **SHORT))
    short = {k: v for k, v in SHORT.items() if k != "t_end"}  # max_cycles sets the episode length
    mod = types.SimpleNamespace(parallel_env=lambda **kw: pettingzoo_env.parallel_env(**short, **kw),
                                env=lambda **kw: pettingzoo_env.env(**short, **kw))
    max_cycles_test(mod)
    assert pettingzoo_env.parallel_env(max_cycles=7, **short).max_cycles == 7


def test_human_render_mode_warns_and_render_takes_a_mode_argument():
    with pytest.warns(UserWarning, match="no window"):
        env = afc_graph.parallel_env("cylinder11", render_mode="human", **SHORT)
    env.reset(seed=0)
    assert env.render() is None and env.render("human") is None
    rgb = afc_graph.parallel_env("cylinder11", render_mode="rgb_array", **SHORT)
    rgb.reset(seed=0)
    assert rgb.render("rgb_array").ndim == 3  # RLlib passes a mode


def test_the_same_info_keys_at_reset_and_at_every_step():
    env = afc_graph.parallel_env("cylinder11", **SHORT)
    _, infos = env.reset(seed=0)
    assert set(infos["probe_0"]) == set(pettingzoo_env.INFO_KEYS)
    _, _, _, _, infos = env.step({a: np.zeros(1, np.float32) for a in env.agents})
    assert set(infos["probe_0"]) == set(pettingzoo_env.INFO_KEYS) and np.isfinite(infos["probe_0"]["drag"])


def test_copies_and_unseeded_envs_do_not_start_in_lockstep():
    draws = []
    for _ in range(2):
        env = afc_graph.parallel_env("cylinder11", **SHORT)
        draws.append([env.reset()[1]["probe_0"]["phase"] for _ in range(24)])
    assert draws[0] != draws[1]  # entropy-seeded: equal with probability 8^-24
    seeded = [afc_graph.parallel_env("cylinder11", **SHORT) for _ in range(2)]
    assert [e.reset(seed=11)[1]["probe_0"]["phase"] for e in seeded] == [seeded[0].reset(seed=11)[1]["probe_0"]
                                                                        ["phase"]] * 2
    samples = []
    for e in seeded:
        e.reset(seed=5)
        samples.append(e.action_space("probe_0").sample())
    np.testing.assert_array_equal(samples[0], samples[1])  # the action spaces are seeded too


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda env: pickle.loads(pickle.dumps(env))])
def test_the_env_pickles_and_deep_copies_with_the_native_kernel(clone):
    env = afc_graph.parallel_env("cylinder11", **SHORT)
    assert env.core.flow.backend == "native"  # the fast backend is the default
    env.reset(seed=2)
    act = {a: np.full(1, 0.3, np.float32) for a in env.agents}
    env.step(act)
    twin = clone(env)
    assert twin.core.flow.backend == "native" and twin.agents == env.agents
    a, b = env.step(act), twin.step(act)
    for x, y in zip(a, b):
        assert x.keys() == y.keys()
    np.testing.assert_array_equal(a[0]["probe_4"], b[0]["probe_4"])
    assert a[1]["probe_0"] == b[1]["probe_0"]


def test_observations_lie_in_physical_finite_bounds_and_are_not_clipped():
    env = afc_graph.parallel_env("cylinder11", **SHORT)
    space = env.observation_space("probe_0")
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    obs, _ = env.reset(seed=0)
    raw = env.core.observe()[0].numpy()
    np.testing.assert_array_equal(np.stack([obs[a] for a in env.agents]), raw)  # as observed, not clipped
    assert all(space.contains(o) for o in obs.values())
