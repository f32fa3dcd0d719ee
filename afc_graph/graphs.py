"""Probe graphs: undirected connectivity over the probes, as edge lists, networkx graphs, adjacency and edge_index.

Connectivity kinds: explicit ``edges``, ``knn`` (k nearest neighbours, symmetrised),
``radius`` (all pairs closer than r) and ``delaunay`` (triangulation edges).
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np
import torch

CONNECTIVITIES = ("edges", "knn", "radius", "delaunay")


@dataclass(frozen=True)
class ProbeGraph:
    """Undirected graph over ``num_nodes`` probes; ``edges`` is ``(E, 2)`` with ``i < j``, sorted, unique."""

    num_nodes: int
    edges: np.ndarray

    def __post_init__(self) -> None:
        e = np.asarray(self.edges, dtype=np.int64).reshape(-1, 2)
        e = np.sort(e, axis=1)
        e = e[e[:, 0] != e[:, 1]]
        e = np.unique(e, axis=0) if len(e) else e
        object.__setattr__(self, "edges", e)

    def edge_index(self, device=None) -> torch.Tensor:
        """``(2, 2E)`` torch-geometric edge index, both directions."""
        both = np.concatenate([self.edges, self.edges[:, ::-1]], axis=0).T
        return torch.as_tensor(np.ascontiguousarray(both), dtype=torch.long, device=device)

    def adjacency(self) -> np.ndarray:
        """Dense symmetric ``(N, N)`` 0/1 adjacency (no self-loops)."""
        a = np.zeros((self.num_nodes, self.num_nodes))
        a[self.edges[:, 0], self.edges[:, 1]] = 1
        a[self.edges[:, 1], self.edges[:, 0]] = 1
        return a

    def to_networkx(self, positions=None) -> nx.Graph:
        g = nx.Graph()
        for i in range(self.num_nodes):
            g.add_node(i, **({"pos": tuple(positions[i])} if positions is not None else {}))
        g.add_edges_from(map(tuple, self.edges))
        return g

    def is_connected(self) -> bool:
        return self.num_nodes > 0 and nx.is_connected(self.to_networkx())

    def permuted(self, order) -> "ProbeGraph":
        """The same graph after reordering nodes: new node ``k`` is old node ``order[k]``."""
        inverse = np.empty(len(order), dtype=np.int64)
        inverse[np.asarray(order)] = np.arange(len(order))
        return ProbeGraph(self.num_nodes, inverse[self.edges])


def build_graph(positions: np.ndarray, connectivity: str, *, edges=None, k: int | None = None,
                radius: float | None = None) -> ProbeGraph:
    """Connect probes at ``positions`` ``(N, 2)`` by the given rule (see module docstring)."""
    from scipy.spatial import Delaunay, cKDTree

    pos = np.asarray(positions, dtype=float)
    n = len(pos)
    if connectivity == "edges":
        given = list(edges if edges is not None else [])
        for k, pair in enumerate(given):
            if (not isinstance(pair, (list, tuple)) or len(pair) != 2
                    or not all(isinstance(i, (int, np.integer)) and not isinstance(i, bool) for i in pair)):
                raise ValueError(f"edges[{k}]: got {pair!r}; allowed: a pair [i, j] of probe indices (integers)")
        e = np.asarray(given, dtype=np.int64).reshape(-1, 2)
        if e.size and (e.min() < 0 or e.max() >= n):
            raise ValueError(f"edges: refers to probe {int(e.max()) if e.max() >= n else int(e.min())}; "
                             f"allowed: probe indices 0..{n - 1}")
    elif connectivity == "knn":
        if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or not 1 <= k < n:
            raise ValueError(f"k: got {k!r}; allowed: an integer with 1 <= k < number of probes ({n})")
        _, idx = cKDTree(pos).query(pos, k=k + 1)
        e = np.stack([np.repeat(np.arange(n), k), idx[:, 1:].ravel()], axis=1)
    elif connectivity == "radius":
        if radius is None or not 0 < radius <= 100:
            raise ValueError(f"radius: got {radius!r}; allowed: a number in (0, 100] (D)")
        e = np.array(sorted(cKDTree(pos).query_pairs(radius)), dtype=np.int64).reshape(-1, 2)
    elif connectivity == "delaunay":
        if n < 3:
            raise ValueError(f"connectivity: got 'delaunay' for {n} probes; allowed: 'delaunay' needs at least 3")
        tri = Delaunay(pos).simplices
        e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]], axis=0)
    else:
        raise ValueError(f"unknown connectivity {connectivity!r}; allowed: {', '.join(CONNECTIVITIES)}")
    return ProbeGraph(n, e)
