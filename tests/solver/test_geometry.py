import math

import numpy as np
import pytest

from afc_graph.solver import SolverConfig, build_geometry
from afc_graph.solver.config import INTERPOLATIONS
from afc_graph.solver.geometry import OPP, C, W, _interpolation


@pytest.mark.parametrize("n, scheme", [(8, "linear"), (10, "linear"), (20, "linear"), (10, "quadratic"),
                                       (20, "quadratic"), (20, "central"), (20, "unified")])
def test_cylinder_links_cut_the_circle_at_q_in_0_1(n, scheme):
    geo = build_geometry(SolverConfig(cells_per_diameter=n, cylinder_interpolation=scheme))
    links = geo.links
    cyl = links.on_cylinder
    assert cyl.sum() > 8 * n  # every boundary node has several links
    assert np.all(links.weight1[cyl] > 0)
    # Weights of the interpolation sum to one (a resting wall reflects a uniform population unchanged).
    np.testing.assert_allclose(links.weight1 + links.weight2 + links.weight3, 1.0, atol=1e-12)
    two_point = cyl & (links.weight3 == 0)
    if scheme == "linear":
        assert two_point.sum() == cyl.sum()
    else:  # the three-point rules degenerate to plain bounce-back only where the wall sits half-way (q = 1/2)
        np.testing.assert_allclose(links.weight1[two_point], 1.0, atol=1e-12)
        assert two_point.sum() < 0.3 * cyl.sum()


@pytest.mark.parametrize("scheme", INTERPOLATIONS)
@pytest.mark.parametrize("d", [1, 5])
def test_each_rule_reflects_a_uniform_flow_at_the_wall_velocity_exactly(scheme, d):
    # A flow in equilibrium at the wall's own velocity is a solution of the wall problem for every q:
    # the interpolation and its moving-wall term must reproduce the incoming population exactly.
    u = np.array([0.013, -0.021])

    def equilibrium(k):
        cu = C[k] @ u
        return W[k] * (1 + 3 * cu + 4.5 * cu * cu - 1.5 * u @ u)

    for q in np.linspace(0.02, 0.98, 25):
        w1, (s2, w2), (s3, w3), scale = _interpolation(q, d, 5, 5, lambda i, j: True,
                                                       lambda k, i, j: k, scheme)
        value = w1 * equilibrium(OPP[d]) + w2 * equilibrium(s2) + w3 * equilibrium(s3)
        value += scale * 2 * W[d] * 3 * (C[d] @ u)
        assert value == pytest.approx(equilibrium(d), abs=1e-15)


def test_jets_have_zero_net_flux_and_unit_flux_each():
    geo = build_geometry(SolverConfig(cells_per_diameter=20))
    links, unit = geo.links, geo.config.lattice_velocity * geo.n
    upper = links.jet_term[links.jet_id == 1].sum() / unit
    lower = links.jet_term[links.jet_id == 2].sum() / unit
    assert upper == pytest.approx(1.0, abs=1e-12)
    assert lower == pytest.approx(-1.0, abs=1e-12)
    assert abs(links.jet_term.sum()) < 1e-12


def test_jets_are_mirror_images_and_cover_their_width():
    geo = build_geometry(SolverConfig(cells_per_diameter=20))
    links = geo.links
    up, lo = links.jet_velocity[links.jet_id == 1], links.jet_velocity[links.jet_id == 2]
    # Mirror image about the cylinder's horizontal axis: same u_x, same (outward) u_y with opposite sign of flux.
    np.testing.assert_allclose(np.sort(up[:, 0]), np.sort(-lo[:, 0]), atol=1e-12)
    np.testing.assert_allclose(np.sort(up[:, 1]), np.sort(lo[:, 1]), atol=1e-12)
    assert np.all(up[:, 1] > 0)  # blowing outwards for Q_1 > 0


def test_reference_flux_and_geometry_sizes():
    geo = build_geometry(SolverConfig(cells_per_diameter=20))
    assert (geo.nx, geo.ny) == (440, 82)
    # Q_ref = integral of 6 y (H - y) / H^2 over the diameter centred at y = 2 (H = 4.1).
    h = 4.1
    prim = lambda y: 6 * (h * y**2 / 2 - y**3 / 3) / h**2  # noqa: E731
    assert geo.q_ref == pytest.approx(prim(2.5) - prim(1.5), rel=1e-12)
    solid_area = geo.solid.sum() / geo.n**2
    assert solid_area == pytest.approx(math.pi / 4, rel=0.03)


def test_centred_geometry_is_mirror_symmetric_and_offset_is_not():
    assert build_geometry(SolverConfig(cells_per_diameter=10, cylinder_offset=0.0)).mirror_symmetric
    assert not build_geometry(SolverConfig(cells_per_diameter=10)).mirror_symmetric


@pytest.mark.parametrize("n, offset", [(10, 0.05), (10, 0.0), (12, 0.0), (16, 0.05), (20, 0.0), (30, 0.05)])
def test_every_jet_has_links_and_keeps_its_width_when_resolved(n, offset):
    geo = build_geometry(SolverConfig(cells_per_diameter=n, cylinder_offset=offset))
    for jet in (1, 2):
        assert (geo.links.jet_id == jet).sum() >= 2
    # Widening happens only where the 10 degree jet would miss the lattice links (coarse, centred grids).
    assert geo.jet_width_deg == 10.0 or (n <= 12 and geo.jet_width_deg <= 15.0)


def test_jets_change_the_flow_on_every_shipped_scenario_geometry():
    import torch

    from afc_graph import available_scenarios, load_scenario
    from afc_graph.solver import CylinderFlow

    seen = set()
    for name in available_scenarios():
        cfg = load_scenario(name).solver_config()
        if cfg in seen or cfg.symmetric:
            continue
        seen.add(cfg)
        flow = CylinderFlow(cfg)
        state = flow.initial_state(2)
        _, rec = flow.advance(state, torch.tensor([0.0, 0.1]), 20)
        assert float((rec.drag[1] - rec.drag[0]).abs().max()) > 1e-4, name
