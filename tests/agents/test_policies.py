import pytest
import torch
from torch_geometric.utils import to_undirected

from agents.policies import (
    Critic,
    GCNPolicy,
    MLPPolicy,
    ReflectionEquivariantGCN,
    action_distribution,
    batched_edge_index,
    make_policy,
)


def _random_graph(n, gen):
    e = torch.randint(0, n, (2, 3 * n), generator=gen)
    e = e[:, e[0] != e[1]]
    return to_undirected(e, num_nodes=n)


def test_gcn_parameter_count_is_the_papers():
    assert sum(p.numel() for p in GCNPolicy().parameters()) == 74_337


@pytest.mark.parametrize("n", [5, 11, 40])
def test_the_dense_gcn_layers_are_pygs_gcnconv(n):
    """The layers propagate with one dense normalised adjacency: the same function as PyG's GCNConv on the
    disjoint union of the batch's graphs, for random graphs, a directed one, and one with a self-loop."""
    gen = torch.Generator().manual_seed(n)
    torch.manual_seed(n)
    gcn = GCNPolicy().double()
    x = torch.randn(7, n, 3, generator=gen, dtype=torch.float64)
    directed = torch.stack([torch.arange(n), (torch.arange(n) + 1) % n])
    looped = torch.cat([_random_graph(n, gen), torch.tensor([[0], [0]])], dim=1)
    for ei in (_random_graph(n, gen), directed, looped):
        b = x.shape[0]
        h = torch.tanh(gcn.encode(gcn.normaliser(x))).reshape(b * n, -1)
        union = batched_edge_index(ei, b, n)
        h = torch.tanh(gcn.conv2(torch.tanh(gcn.conv1(h, union)), union))
        reference = gcn.head(torch.tanh(gcn.decode(h)).reshape(b, n, -1).mean(1))[:, 0]
        torch.testing.assert_close(gcn(x, ei), reference, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n", [5, 11, 40])
def test_gcn_is_permutation_invariant_and_mlp_is_not(n):
    gen = torch.Generator().manual_seed(n)
    torch.manual_seed(n)
    x = torch.randn(6, n, 3, generator=gen, dtype=torch.float64)
    ei = _random_graph(n, gen)
    perm = torch.randperm(n, generator=gen)
    inverse = torch.empty_like(perm)
    inverse[perm] = torch.arange(n)
    ei_perm = inverse[ei]  # node k of the permuted graph is old node perm[k]
    gcn = GCNPolicy().double()
    torch.testing.assert_close(gcn(x[:, perm], ei_perm), gcn(x, ei), rtol=1e-12, atol=1e-12)
    mlp = MLPPolicy(n).double()
    assert float((mlp(x[:, perm]) - mlp(x)).abs().max()) > 1e-4


def test_mean_of_node_contributions_is_the_gcn_output():
    gen = torch.Generator().manual_seed(0)
    x, ei = torch.randn(3, 9, 3, generator=gen), _random_graph(9, gen)
    gcn = GCNPolicy()
    torch.testing.assert_close(gcn.node_contributions(x, ei).mean(1), gcn(x, ei), rtol=1e-5, atol=1e-6)


def test_equivariant_gcn_is_odd_under_reflection():
    gen = torch.Generator().manual_seed(1)
    for n in (4, 11, 23):
        x, ei = torch.randn(5, n, 3, generator=gen, dtype=torch.float64), _random_graph(n, gen)
        egcn = ReflectionEquivariantGCN().double()
        reflected = x * torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64)
        torch.testing.assert_close(egcn(reflected, ei), -egcn(x, ei), rtol=0, atol=1e-13)
        assert float(egcn(x, ei).abs().max()) > 1e-6
        # A plain GCN is not: the test can tell the two apart.
        gcn = GCNPolicy().double()
        assert float((gcn(reflected, ei) + gcn(x, ei)).abs().max()) > 1e-6


def test_critic_and_action_distribution():
    assert Critic(11, 3)(torch.randn(7, 11, 3)).shape == (7,)
    critic = Critic(11, 3, head="tanh")
    v = critic(torch.randn(7, 11, 3))
    assert v.shape == (7,) and float(v.abs().max()) <= float(critic.scale.abs()) + 1e-6
    with pytest.raises(ValueError, match="critic head.*'linear', 'tanh'"):
        Critic(11, 3, head="relu")
    dist = action_distribution(torch.zeros(4))
    torch.testing.assert_close(dist.mean, torch.full((4,), 0.5))
    torch.testing.assert_close(dist.stddev, torch.full((4,), 0.02))


def test_features_are_found_by_name_whatever_their_order():
    """Features may be listed in any order; policies took column 0 as pressure and column 2 as y*."""
    from agents.policies import _Normaliser

    norm = _Normaliser(("position", "pressure"))
    norm.set(mean=2.0, std=4.0)
    x = torch.tensor([[[0.5, -0.25, 6.0]]])
    torch.testing.assert_close(norm(x), torch.tensor([[[0.5, -0.25, 1.0]]]))
    egcn = make_policy("egcn", 11, 3, ("position", "pressure"))
    x = torch.randn(4, 11, 3)
    edge_index = torch.tensor([[i, (i + 1) % 11] for i in range(11)]).T
    reflected = x * torch.tensor([1.0, -1.0, 1.0])  # y* is column 1 here
    torch.testing.assert_close(egcn(reflected, edge_index), -egcn(x, edge_index), rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="needs the pressure feature"):
        make_policy("mlp", 11, 2, ("position",))
    with pytest.raises(ValueError, match="needs the position feature"):
        make_policy("egcn", 11, 1, ("pressure",))


def _fit_critic(head: str, epochs: int = 50) -> tuple[float, float]:
    """Explained variance and mean prediction after fitting returns of mean 20 (the critic's updates: Adam at
    5e-4, 4 minibatches per epoch)."""
    torch.manual_seed(0)
    x = torch.randn(640, 11, 3)
    returns = 20.0 + 4.0 * x[:, 0, 0] - 3.0 * x[:, 4, 0]
    critic = Critic(11, 3, head=head)
    critic.normaliser.set(0.0, 1.0)
    opt = torch.optim.Adam(critic.parameters(), lr=5e-4)
    for _ in range(epochs):
        for idx in torch.randperm(len(x)).chunk(4):
            loss = ((critic(x[idx]) - returns[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        v = critic(x)
    return 1 - float((returns - v).var() / returns.var()), float(v.mean())


def test_the_critic_fits_returns_beyond_the_published_critics_range():
    """Returns of 15-30 are what a learning policy reaches on the cylinder. The published critic (tanh times a
    learnable scale, 5 at first) saturated there and predicted a constant: its explained variance fell to 1e-6
    in every study run. The default linear head fits them."""
    explained, mean = _fit_critic("linear")
    assert explained > 0.7 and abs(mean - 20.0) < 1.0
    explained, mean = _fit_critic("tanh")
    assert explained < 0.05 and mean < 6.0  # stuck at its scale: what the study runs showed
