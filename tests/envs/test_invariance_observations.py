import numpy as np
import torch

import afc_graph

from ..conftest import FAST, TEST_BANK

SHORT = {"t_end": 1.0, "bank": TEST_BANK, "flow": FAST}


def test_permuted_layout_gives_permuted_observations():
    env = afc_graph.make_env("cylinder11", num_envs=2, **SHORT)
    order = np.random.default_rng(0).permutation(env.num_nodes)
    other = env.with_layout(env.layout.permuted(order), env.probe_graph.permuted(order))
    for e in (env, other):
        e.reset_at([0, 1], phases=[3, 6])
    torch.testing.assert_close(other.observe(), env.observe()[:, order], rtol=0, atol=0)
    for _ in range(2):
        a, b = env.step(torch.tensor([0.3, -0.7]))[0], other.step(torch.tensor([0.3, -0.7]))[0]
        torch.testing.assert_close(b, a[:, order], rtol=0, atol=0)
    assert np.array_equal(other.probe_graph.adjacency(), env.probe_graph.adjacency()[np.ix_(order, order)])


def test_rotated_global_frame_leaves_observations_unchanged():
    env = afc_graph.make_env("random11", num_envs=1, **SHORT)
    rotated = env.with_layout(env.layout.rotated_frame(47.0))
    assert not np.allclose(rotated.layout.positions, env.layout.positions)
    env.reset_at([0], [2])
    rotated.reset_at([0], [2])
    torch.testing.assert_close(rotated.observe(), env.observe(), rtol=1e-6, atol=1e-6)


def test_reflected_layout_on_mirrored_flow_reflects_observations_node_for_node():
    env = afc_graph.make_env("cylinder11_centred", num_envs=1, dtype=torch.float64, **SHORT)
    mirror_env = env.with_layout(env.layout.reflected())
    env.reset_at([0], [1])
    mirror_env.state = env.flow.mirror(env.state)
    a, b = env.observe()[0], mirror_env.observe()[0]
    torch.testing.assert_close(b[:, 0], a[:, 0], rtol=1e-10, atol=1e-10)  # equal pressure deviation
    torch.testing.assert_close(b[:, 1], a[:, 1], rtol=0, atol=1e-12)  # equal streamwise coordinate
    torch.testing.assert_close(b[:, 2], -a[:, 2], rtol=0, atol=1e-12)  # negated wall-normal coordinate
    assert float(a[:, 0].std()) > 1e-3  # a real flow, not a uniform field
    # And it stays so in closed loop when the jet command changes sign.
    a = env.step(torch.tensor([0.4]))[0][0]
    b = mirror_env.step(torch.tensor([-0.4]))[0][0]
    torch.testing.assert_close(b[:, 0], a[:, 0], rtol=1e-9, atol=1e-9)
