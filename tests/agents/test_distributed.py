"""Rollouts on Ray workers: the same run bit for bit, a killed or hung worker replaced, divergence reported."""

import os
import signal
import threading
import time

import pytest
import torch

from ..conftest import FAST, TEST_BANK, integration

ray = integration("ray")

from afc_graph.solver import SimulationDiverged  # noqa: E402
from agents.ppo import PPOConfig, Trainer  # noqa: E402

RUN = dict(num_envs=4, t_end=1.0, compile=True, overrides={"bank": TEST_BANK, "flow": FAST})


@pytest.fixture(scope="module")
def local_cluster(bank_cache):
    # the workers' processes build their kernels in the tests' cache, not in the user's
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True,
             runtime_env={"env_vars": {"AFC_GRAPH_CACHE": str(bank_cache)}})
    yield
    ray.shutdown()


@pytest.fixture
def trainers():
    """Trainers made in a test; their workers are shut down after it (the 2-CPU cluster holds two)."""
    made = []
    yield lambda *a, **kw: made.append(Trainer(*a, **kw)) or made[-1]
    for t in made:
        if t.workers is not None:
            t.workers.shutdown()


def _weights(trainer):
    return {k: v.clone() for k, v in trainer.actor.state_dict().items()}


def test_two_workers_repeat_the_single_process_run_bit_for_bit(tmp_path, local_cluster, trainers):
    single = Trainer(PPOConfig(iterations=2, **RUN), tmp_path / "one", progress=False)
    single.run()
    split = trainers(PPOConfig(iterations=2, workers=2, **RUN), tmp_path / "two", progress=False)
    split.run()
    for k, v in _weights(single).items():
        assert torch.equal(split.actor.state_dict()[k], v), k
    assert [r["charts/episodic_return"] for r in split.history] == [r["charts/episodic_return"] for r in single.history]
    # resuming with another worker count continues the same run
    resumed = Trainer(PPOConfig(iterations=3, workers=0, **RUN), tmp_path / "two", resume=True, progress=False)
    resumed.run()
    longer = Trainer(PPOConfig(iterations=3, **RUN), tmp_path / "three", progress=False)
    longer.run()
    for k, v in _weights(longer).items():
        assert torch.equal(resumed.actor.state_dict()[k], v), k


def _one_rollout(trainer):
    env = trainer.env
    phases = env.draw_phases(env.num_envs)
    noise = torch.randn(env.max_actions, env.num_envs, generator=torch.Generator().manual_seed(3))
    return phases, noise


def test_a_killed_worker_is_replaced_and_its_share_rerun(tmp_path, local_cluster, trainers):
    trainer = trainers(PPOConfig(iterations=1, workers=2, **{**RUN, "t_end": 20.0}), tmp_path, progress=False)
    pool = trainer.workers
    phases, noise = _one_rollout(trainer)
    expected = pool.collect(trainer.actor, trainer.critic, phases, noise)
    start = time.monotonic()
    pool.collect(trainer.actor, trainer.critic, phases, noise)
    took = time.monotonic() - start
    victim = ray.get(pool.workers[1].pid.remote())
    killer = threading.Timer(took / 3, lambda: os.kill(victim, signal.SIGKILL))  # mid-rollout
    killer.start()
    got = pool.collect(trainer.actor, trainer.critic, phases, noise)
    killer.join()
    assert pool.restarts == 1 and ray.get(pool.workers[1].pid.remote()) != victim
    for k, v in expected.items():
        assert k == "seconds" or torch.equal(got[k], v), k


def test_a_hung_worker_times_out_and_is_replaced(tmp_path, local_cluster, trainers):
    # the timeout leaves a replacement worker time to start and run its share on a loaded machine (5 s did
    # not, with two trainings beside the suite), and is far below the two minutes the hung worker is busy
    cfg = PPOConfig(iterations=1, workers=2, worker_timeout=20.0, **RUN)
    trainer = trainers(cfg, tmp_path, progress=False)
    pool = trainer.workers
    phases, noise = _one_rollout(trainer)
    expected = pool.collect(trainer.actor, trainer.critic, phases, noise)
    pool.workers[0].ping.remote(120.0)  # worker 0 is busy for two minutes: its next call waits behind this one
    start = time.monotonic()
    got = pool.collect(trainer.actor, trainer.critic, phases, noise)
    assert time.monotonic() - start < 100 and pool.restarts == 1
    for k, v in expected.items():
        assert k == "seconds" or torch.equal(got[k], v), k


def test_a_diverging_flow_in_a_worker_fails_the_iteration_naming_it(tmp_path, local_cluster, trainers):
    """Jets far beyond what the grid runs stably (the scenario loader refuses such a max_strength; here the
    env's scale is raised behind its back in the workers): the flow diverges, and the iteration fails with
    the solver's message, the flow numbered in the whole batch."""
    trainer = trainers(PPOConfig(iterations=1, workers=2, **{**RUN, "t_end": 10.0}), tmp_path, progress=False)
    ray.get([w.__ray_call__.remote(lambda self: setattr(self.env, "max_strength", 40 * self.env.max_strength))
             for w in trainer.workers.workers])
    phases, noise = _one_rollout(trainer)
    noise = noise.abs() * 10  # every command at full strength
    with pytest.raises(SimulationDiverged, match=r"rollout: flow \d diverged at t\* = ") as info:
        trainer.workers.collect(trainer.actor, trainer.critic, phases, noise)
    assert info.value.stage == "rollout" and 0 <= info.value.flow_index < 4
