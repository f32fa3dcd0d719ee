import numpy as np
import pytest

from afc_graph import layouts
from afc_graph.graphs import build_graph


def test_rabault151_is_exact():
    lay = layouts.rabault151()
    assert lay.num_probes == 151
    pos = lay.flow_aligned()
    radii = np.hypot(pos[-72:, 0], pos[-72:, 1])
    np.testing.assert_allclose(radii[:36], 0.7)
    np.testing.assert_allclose(radii[36:], 1.0)
    assert {tuple(p) for p in pos[:63]} == {(x, y) for x in (0.75, 1, 1.5, 2, 2.5, 3, 3.5, 4, 4.5)
                                            for y in (-1.5, -1, -0.5, 0, 0.5, 1, 1.5)}


def test_transforms():
    lay = layouts.grid([1.0, 2.0], [-0.5, 0.5])
    np.testing.assert_allclose(lay.reflected().flow_aligned(), lay.flow_aligned() * [1, -1])
    rot = lay.rotated_frame(33.0)
    assert not np.allclose(rot.positions, lay.positions)
    np.testing.assert_allclose(rot.flow_aligned(), lay.flow_aligned(), atol=1e-12)
    perm = lay.permuted([2, 0, 3, 1])
    np.testing.assert_allclose(perm.flow_aligned()[0], lay.flow_aligned()[2])


def test_random_layout_is_reproducible_and_spaced():
    a, b = layouts.random_layout(11, seed=3), layouts.random_layout(11, seed=3)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert not np.array_equal(a.positions, layouts.random_layout(11, seed=4).positions)
    d = np.hypot(*(a.positions[:, None] - a.positions[None]).transpose(2, 0, 1)) + np.eye(11) * 9
    assert d.min() >= 0.15 and np.hypot(*a.positions.T).min() >= 0.6


@pytest.mark.parametrize("kind, kw", [("knn", {"k": 3}), ("radius", {"radius": 1.2}), ("delaunay", {}),
                                      ("edges", {"edges": [[0, 1], [1, 2], [2, 0], [2, 3]]})])
def test_graphs_are_undirected_and_export_consistently(kind, kw):
    pos = layouts.grid([0.75, 1.5, 3.5], [-1, 0, 1]).positions[:9] if kind != "edges" else np.random.rand(4, 2)
    g = build_graph(pos, kind, **kw)
    a = g.adjacency()
    np.testing.assert_array_equal(a, a.T)
    assert np.all(np.diag(a) == 0)
    ei = g.edge_index().numpy()
    assert ei.shape == (2, 2 * len(g.edges))
    assert {tuple(e) for e in ei.T} == {(i, j) for i, j in zip(*np.nonzero(a))}
    nxg = g.to_networkx()
    assert nxg.number_of_edges() == len(g.edges)


def test_knn_is_symmetrised_and_delaunay_matches_scipy():
    from scipy.spatial import Delaunay

    pos = layouts.random_layout(11, seed=7).positions
    g = build_graph(pos, "knn", k=1)
    deg = g.adjacency().sum(1)
    assert deg.min() >= 1
    tri = Delaunay(pos).simplices
    expected = {tuple(sorted((int(s[i]), int(s[j])))) for s in tri for i, j in ((0, 1), (1, 2), (0, 2))}
    assert {tuple(e) for e in build_graph(pos, "delaunay").edges} == expected


def test_permuted_graph_relabels_edges():
    pos = layouts.random_layout(6, seed=1).positions
    g = build_graph(pos, "delaunay")
    order = np.array([3, 1, 5, 0, 2, 4])
    gp = g.permuted(order)
    a, ap = g.adjacency(), gp.adjacency()
    np.testing.assert_array_equal(ap, a[np.ix_(order, order)])


def test_bad_graph_arguments():
    pos = np.random.rand(5, 2)
    with pytest.raises(ValueError, match=r"k: got .*allowed: an integer with 1 <= k"):
        build_graph(pos, "knn", k=5)
    with pytest.raises(ValueError, match="allowed: edges, knn, radius, delaunay"):
        build_graph(pos, "full")
    with pytest.raises(ValueError, match="edges: refers to probe 7"):
        build_graph(pos, "edges", edges=[[0, 7]])
