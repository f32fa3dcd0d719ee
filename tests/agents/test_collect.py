"""The rollout's result does not depend on the process's thread count (rollout workers run on fewer threads)."""

import torch

from agents.ppo import PPOConfig, Trainer, collect

from ..conftest import FAST, TEST_BANK


def test_a_rollout_repeats_bit_for_bit_on_another_number_of_threads(tmp_path):
    # the GCN's first GCNConv on 11 nodes is a matrix product the BLAS library rounds differently on 1 and on
    # 2 threads (seen on an AVX2 CPU); the networks are evaluated on one thread whatever the process runs on
    cfg = PPOConfig(policy="gcn", iterations=1, num_envs=2, t_end=1.0, compile=True,
                    overrides={"bank": TEST_BANK, "flow": FAST})
    trainer = Trainer(cfg, tmp_path, progress=False)
    env = trainer.env
    phases = torch.tensor([0, env.bank.n_phases - 1])
    noise = torch.randn(env.max_actions, 2, generator=torch.Generator().manual_seed(3))
    threads = torch.get_num_threads()
    runs = []
    try:
        for count in (2, 1):
            torch.set_num_threads(count)
            runs.append(collect(env, trainer.actor, trainer.critic, phases, noise))
            assert torch.get_num_threads() == count  # and the process's count is restored
    finally:
        torch.set_num_threads(threads)
    for k, v in runs[0].items():
        assert torch.equal(runs[1][k], v), k
