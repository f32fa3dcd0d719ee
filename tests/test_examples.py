"""The integration examples run end to end (tiny budgets, the fast grid)."""

import importlib.util
import json
import sys
from pathlib import Path

from .conftest import integration

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _main(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # importable by name: BenchMARL pickles the example's task class
    spec.loader.exec_module(module)
    return module.main


def test_sb3_ppo_on_the_single_agent_env(capsys):
    integration("stable_baselines3")
    out = _main("sb3_single_agent")(["--timesteps", "128", "--t-end", "1", "--fast-grid"])
    assert out["timesteps"] == 128 and out["mean_return"] < 0  # the relative-drag reward of a barely trained policy
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["example"] == "sb3_single_agent"


def test_supersuit_and_sb3_share_one_policy_over_the_probe_agents():
    integration("supersuit")
    out = _main("supersuit_sb3_shared")(["--timesteps", "256", "--t-end", "1", "--fast-grid", "--copies", "2"])
    assert out["num_envs"] == 22 and out["agents"] == 11


def test_torchrl_mappo_trains_a_few_iterations():
    integration("torchrl")
    history = _main("torchrl_mappo")(["--iterations", "2", "--envs", "2", "--frames", "8", "--epochs", "2",
                                      "--t-end", "1", "--fast-grid"])
    assert [row["iteration"] for row in history] == [1, 2]
    assert all(abs(row["mean_reward"]) < 10 for row in history)


def test_rllib_multi_agent_ppo_with_one_shared_policy():
    integration("ray.rllib")
    history = _main("rllib_shared_ppo")(["--iterations", "1", "--t-end", "1", "--fast-grid", "--batch", "64"])
    assert history[0]["iteration"] == 1 and history[0]["env_steps"] >= 64
    assert history[0]["episode_return_mean"] is None or history[0]["episode_return_mean"] < 0


def test_benchmarl_mappo_on_the_cylinder_task():
    integration("benchmarl")
    history = _main("benchmarl_mappo")(["--iterations", "2", "--envs", "2", "--frames", "8", "--t-end", "1",
                                        "--fast-grid"])
    assert [(row["iteration"], row["frames"]) for row in history] == [(1, 16), (2, 16)]
    assert all(-10 < row["mean_reward"] < 0 for row in history)  # relative drag of an untrained policy
