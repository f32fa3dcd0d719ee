"""The single-agent Gymnasium view: the registry, Gymnasium's own env checker, seeding and pickling."""

import pickle

import gymnasium
import numpy as np
from gymnasium.utils.env_checker import check_env

import afc_graph  # noqa: F401 - registers the id

from ..conftest import FAST, TEST_BANK

SHORT = {"t_end": 1.0, "bank": TEST_BANK, "flow": FAST}


def test_registered_and_passes_gymnasium_env_checker():
    env = gymnasium.make("afc_graph/CylinderSingle-v0", **SHORT)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == (33,) and env.observation_space.contains(obs) and env.action_space.shape == (1,)
    steps = 0
    truncated = False
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
        assert not terminated and np.isfinite(reward) and set(info) == {"phase", "time", "drag", "lift",
                                                                        "jet_strength"}
    assert steps == 4  # t_end 1 at control interval 0.25


def test_seeded_resets_repeat_and_the_env_pickles():
    a = gymnasium.make("afc_graph/CylinderSingle-v0", **SHORT).unwrapped
    b = pickle.loads(pickle.dumps(a))
    for env in (a, b):
        env.reset(seed=4)
    step_a, step_b = a.step(np.array([0.7], np.float32)), b.step(np.array([0.7], np.float32))
    np.testing.assert_array_equal(step_a[0], step_b[0])
    assert step_a[1] == step_b[1] and a.core.flow.backend == "native"
