"""Actor and critic networks (the paper's table of hyperparameters).

All actors map node features ``x (B, N, F)`` (F = 3: Δp, x*, y*) and one shared
``edge_index (2, E)`` to a pre-squash output ``z (B,)``. The action mean is
``sigmoid(z)`` in [0, 1], sampled with a fixed std 0.02 and mapped to the jet
command ``2 a - 1`` in [-1, 1] (scaled by the environment to ±0.067 Q_ref).

Activation: tanh in every hidden layer (a documented choice; the paper's table does
not name it). Input normalisation: the pressure feature is standardised with one
mean and std shared by all nodes (buffers saved with the weights), so permutation
invariance is kept.

Example::

    >>> import torch
    >>> from agents.policies import GCNPolicy
    >>> pi = GCNPolicy()
    >>> sum(p.numel() for p in pi.parameters())
    74337
    >>> edge_index = torch.tensor([[0, 1, 1, 2], [1, 0, 2, 1]])
    >>> pi(torch.randn(4, 3, 3), edge_index).shape
    torch.Size([4])
"""

from __future__ import annotations

import torch
from torch import nn
from torch_geometric.nn import GCNConv

from afc_graph.scenario import feature_columns

ACTION_STD = 0.02
#: The node features policies are built for unless told otherwise (the scenarios' default order).
DEFAULT_FEATURES = ("pressure", "position")


class _Normaliser(nn.Module):
    """Shared standardisation of the pressure feature (found by name in ``features``); the rest passes unchanged."""

    def __init__(self, features=DEFAULT_FEATURES):
        super().__init__()
        columns = feature_columns(features)
        self.pressure = columns["pressure"].start if "pressure" in columns else None
        self.register_buffer("pressure_mean", torch.zeros(()))
        self.register_buffer("pressure_std", torch.ones(()))

    def set(self, mean: float, std: float) -> None:
        self.pressure_mean.fill_(float(mean))
        self.pressure_std.fill_(max(float(std), 1e-6))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c = self.pressure
        if c is None:
            return x
        p = (x[..., c:c + 1] - self.pressure_mean) / self.pressure_std
        return torch.cat([x[..., :c], p, x[..., c + 1:]], dim=-1)


def gcn_adjacency(edge_index: torch.Tensor, num_nodes: int, dtype=torch.float32) -> torch.Tensor:
    """Kipf's normalised adjacency ``D^-1/2 (A + I) D^-1/2`` ``(N, N)`` of one graph, as GCNConv propagates it.

    Row ``i`` gathers from the sources ``j`` of the edges ``j -> i`` (``edge_index[0]`` sources,
    ``edge_index[1]`` targets; repeated edges add up); every node gets one self-loop of weight 1, and the
    degree counts the edges into a node. ``adjacency @ h`` equals GCNConv's message passing on ``h``.
    """
    src, dst = edge_index[0], edge_index[1]
    off_diagonal = src != dst
    a = torch.eye(num_nodes, dtype=dtype, device=edge_index.device)
    a.index_put_((dst[off_diagonal], src[off_diagonal]),
                 torch.ones(int(off_diagonal.sum()), dtype=dtype, device=edge_index.device), accumulate=True)
    scale = a.sum(dim=1).rsqrt()
    return scale[:, None] * a * scale[None, :]


def batched_edge_index(edge_index: torch.Tensor, batch: int, num_nodes: int) -> torch.Tensor:
    """Disjoint union of ``batch`` copies of one graph: ``(2, B * E)`` over ``B * N`` nodes."""
    offsets = torch.arange(batch, device=edge_index.device).repeat_interleave(edge_index.shape[1]) * num_nodes
    return edge_index.repeat(1, batch) + offsets


class GCNPolicy(nn.Module):
    r"""Dense(3 -> 16), GCNConv(16 -> 256), GCNConv(256 -> 256), Dense(256 -> 16), mean over nodes, Dense(16 -> 1).

    GCNConv uses Kipf normalisation with self-loops, never ``cached`` (graphs are shuffled and reflected).
    Works for any number of nodes and any graph. Every graph of a batch is the same graph, so the layers
    propagate with one dense ``(N, N)`` normalised adjacency (:func:`gcn_adjacency`) instead of PyG's
    message passing over B disjoint copies: the same function (to float round-off; tested), with the
    GCNConv modules holding the parameters, 5-6 times faster on a training batch.

    Shapes:
        x ``(B, N, 3)``, edge_index ``(2, E)`` -> z ``(B,)``.
    """

    uses_graph = True

    def __init__(self, in_features: int = 3, hidden: int = 256, embed: int = 16, features=DEFAULT_FEATURES):
        super().__init__()
        self.normaliser = _Normaliser(features)
        self.encode = nn.Linear(in_features, embed)
        self.conv1 = GCNConv(embed, hidden, cached=False)
        self.conv2 = GCNConv(hidden, hidden, cached=False)
        self.decode = nn.Linear(hidden, embed)
        self.head = nn.Linear(embed, 1)

    def node_embeddings(self, x: torch.Tensor, edge_index: torch.Tensor) -> torch.Tensor:
        """Per-node ``(B, N, 16)`` features before pooling."""
        adjacency = gcn_adjacency(edge_index, x.shape[1], dtype=x.dtype)
        h = torch.tanh(self.encode(self.normaliser(x)))
        for conv in (self.conv1, self.conv2):
            h = torch.tanh(torch.matmul(adjacency, conv.lin(h)) + conv.bias)
        return torch.tanh(self.decode(h))

    def node_contributions(self, x: torch.Tensor, edge_index: torch.Tensor) -> torch.Tensor:
        """``Dense(h_i)`` per node ``(B, N)``; their mean is the output (the last layer is linear)."""
        return self.head(self.node_embeddings(x, edge_index))[..., 0]

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor) -> torch.Tensor:
        return self.head(self.node_embeddings(x, edge_index).mean(dim=1))[:, 0]


class ReflectionEquivariantGCN(GCNPolicy):
    """GCN made odd under reflection about the wake axis: ``z(x) = (g(x) - g(R x)) / 2``.

    ``R`` negates the wall-normal coordinate y* of every node (the graph is unchanged:
    a reflected layout keeps its edges). On the mirrored flow with the mirrored layout
    the observations are ``R x``, so the output changes sign exactly, by construction.
    """

    def __init__(self, in_features: int = 3, hidden: int = 256, embed: int = 16, features=DEFAULT_FEATURES):
        super().__init__(in_features, hidden, embed, features)
        columns = feature_columns(features)
        if "position" not in columns:
            raise ValueError("policy 'egcn': needs the position feature (it reflects y*); allowed: observation."
                             "features with 'position'")
        flip = torch.ones(in_features)
        flip[columns["position"].start + 1] = -1.0  # y*
        self.register_buffer("flip", flip, persistent=False)

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor) -> torch.Tensor:
        reflected = x * self.flip.to(x.dtype)
        g = super().forward(torch.cat([x, reflected]), edge_index)
        return 0.5 * (g[: x.shape[0]] - g[x.shape[0]:])


class MLPPolicy(nn.Module):
    """Concatenated N pressures -> 256 -> 256 -> 1 (positions are implicit in the input order).

    Shapes:
        x ``(B, N, F)`` (the pressure column used), edge_index ignored -> z ``(B,)``.
    """

    uses_graph = False

    def __init__(self, num_nodes: int = 11, hidden: int = 256, features=DEFAULT_FEATURES):
        super().__init__()
        self.num_nodes = num_nodes
        self.normaliser = _Normaliser(features)
        if self.normaliser.pressure is None:
            raise ValueError("policy 'mlp': needs the pressure feature; allowed: observation.features with 'pressure'")
        self.net = nn.Sequential(nn.Linear(num_nodes, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(),
                                 nn.Linear(hidden, 1))

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor | None = None) -> torch.Tensor:
        if x.shape[1] != self.num_nodes:
            raise ValueError(f"MLPPolicy was built for {self.num_nodes} probes, got {x.shape[1]}")
        return self.net(self.normaliser(x)[..., self.normaliser.pressure])[:, 0]


#: Output heads of the critic: ``"linear"`` (the default) or ``"tanh"``, the published critic's tanh output
#: times one learnable scale.
CRITIC_HEADS = ("linear", "tanh")


class Critic(nn.Module):
    """MLP on the concatenated observations, 2 x 256 (tanh), and one output.

    ``head="linear"`` ends in a plain dense layer. ``head="tanh"`` is the published critic: the output goes
    through a tanh and is multiplied by one learnable scale (initially ``scale``), so it can only reach
    values inside ±scale. The returns of a learning policy leave that range (they reach 15-30 on the
    cylinder within tens of iterations); the tanh then saturates, its gradient vanishes, and the critic
    predicts the constant ``scale`` from then on (docs/training.md, "the published critic saturates"). Hence the
    linear default.

    Shapes:
        x ``(B, N, F)`` -> value ``(B,)``.
    """

    def __init__(self, num_nodes: int = 11, num_features: int = 3, hidden: int = 256, scale: float = 5.0,
                 features=DEFAULT_FEATURES, head: str = "linear"):
        super().__init__()
        if head not in CRITIC_HEADS:
            raise ValueError(f"critic head: got {head!r}; allowed: {', '.join(map(repr, CRITIC_HEADS))}")
        self.head = head
        self.normaliser = _Normaliser(features)
        layers = [nn.Linear(num_nodes * num_features, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(),
                  nn.Linear(hidden, 1)]
        if head == "tanh":
            layers.append(nn.Tanh())
            self.scale = nn.Parameter(torch.tensor(float(scale)))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        value = self.net(self.normaliser(x).flatten(1))[:, 0]
        return self.scale * value if self.head == "tanh" else value


def action_distribution(z: torch.Tensor) -> torch.distributions.Normal:
    """Gaussian on the sigmoid-squashed output with the fixed std 0.02."""
    return torch.distributions.Normal(torch.sigmoid(z), ACTION_STD)


def to_env_action(a: torch.Tensor) -> torch.Tensor:
    """Policy action in [0, 1] -> jet command in [-1, 1]."""
    return 2.0 * a - 1.0


def make_policy(kind: str, num_nodes: int, num_features: int = 3, features=DEFAULT_FEATURES) -> nn.Module:
    """``"gcn"``, ``"egcn"`` (reflection-equivariant GCN) or ``"mlp"`` for node features ``features`` (in order)."""
    if kind == "gcn":
        return GCNPolicy(num_features, features=features)
    if kind == "egcn":
        return ReflectionEquivariantGCN(num_features, features=features)
    if kind == "mlp":
        return MLPPolicy(num_nodes, features=features)
    raise ValueError(f"policy: got {kind!r}; allowed: 'gcn', 'egcn', 'mlp'")
