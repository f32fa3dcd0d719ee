"""Static grid refinement: blocks, the interface coupling and the refined flow against the uniform one."""

import numpy as np
import pytest
import torch

from afc_graph.solver import ConfigError, CylinderFlow, FlowState, SolverConfig
from afc_graph.solver.geometry import blocks, population_shape
from afc_graph.solver.interface import INTO_COARSE, INTO_FINE, Interface
from afc_graph.solver.lattice import VELOCITIES, moments
from afc_graph.solver.refined import RefinedFlow

from ..conftest import perturbed

#: A short channel, so that the refined cases run in seconds.
SHORT = dict(length=10.0, sponge_length=1.0)




def test_blocks_halve_the_resolution_and_double_the_time_step():
    cfg = SolverConfig(cells_per_diameter=40, refinement_ends=[5.0, 9.0])
    assert cfg.refinement_ends == (5.0, 9.0) and cfg.levels == 3
    assert [(b.start, b.end, b.n, b.rows) for b in blocks(cfg)] == [(0.0, 5.0, 40, 164), (5.0, 9.0, 20, 82),
                                                                   (9.0, 22.0, 10, 41)]
    assert cfg.dt == pytest.approx(0.03 / 10)
    assert cfg.to_dict()["refinement_ends"] == [5.0, 9.0]
    assert "refinement_ends" not in SolverConfig().to_dict()  # uniform keys (and cache names) unchanged
    # blocks keep whole rows across the channel: the symmetric half channel (2.05 D) cannot have 10 cells/D
    twin = SolverConfig(cells_per_diameter=40, refinement_ends=[5.0, 9.0], symmetric=True)
    assert twin.block_ends == (5.0,) and twin.dt == pytest.approx(0.03 / 20)
    assert [(b.n, b.rows) for b in blocks(twin)] == [(40, 82), (20, 41)]
    flow = CylinderFlow(SolverConfig(cells_per_diameter=8, refinement_ends=[4.0], **SHORT))
    assert isinstance(flow, RefinedFlow) and flow.substeps == 2
    assert flow.population_shape == population_shape(flow.config)
    assert flow.initial_state(2).populations.shape == (2, *flow.population_shape)


@pytest.mark.parametrize("ends", [[2.5], [4.0, 3.5], [4.03], [20.0], "4", [4.0, 6.0, 8.0, 9.0], [4.0, float("nan")]])
def test_bad_refinement_ends_name_the_field(ends):
    with pytest.raises(ConfigError, match="refinement_ends"):
        SolverConfig(cells_per_diameter=48, refinement_ends=ends)


@pytest.mark.parametrize("n, ends", [(6, [4.0]), (9, [4.0]), (20, [4.0, 6.0, 8.0])])
def test_a_resolution_that_does_not_halve_names_the_field(n, ends):
    with pytest.raises(ConfigError, match="cells_per_diameter"):
        SolverConfig(cells_per_diameter=n, refinement_ends=ends)


def _interface(n=16, symmetric=False):
    flow = CylinderFlow(SolverConfig(cells_per_diameter=n, refinement_ends=[4.0], symmetric=symmetric, height=4.0,
                                     **SHORT), dtype=torch.float64)
    return flow, flow.interfaces[0]


@pytest.mark.parametrize("symmetric", [False, True])
def test_what_leaves_one_block_enters_the_other_to_round_off(symmetric):
    """The volumetric balance on random populations, both ways: mass and y-momentum to round-off.

    (x-momentum too, except at the four corner populations, which the fine block turns back at the
    interface where the coarse lattice bounces them off the wall: the wall takes that momentum.)"""
    flow, iface = _interface(symmetric=symmetric)
    g = torch.Generator().manual_seed(3)
    fine, coarse = (torch.rand((2, *p.shape[1:]), generator=g, dtype=torch.float64)
                    for p in flow.block_populations(flow.initial_state(1)))
    yf, yc = iface.yf, iface.yc
    c = np.array(VELOCITIES, dtype=float)

    def leaving(column, directions, rows):  # mass, x- and y-momentum of the populations that cross
        out = torch.zeros(2, 3, dtype=torch.float64)
        for d in directions:
            for r in range(rows):
                if 0 <= r + VELOCITIES[d][1] < rows:
                    out += column[:, d, r, None] * torch.tensor([1.0, *c[d]], dtype=torch.float64)
        return out

    ghosts = iface.to_fine(coarse)
    into_fine, out_of_fine = torch.zeros(2, 3, dtype=torch.float64), torch.zeros(2, 3, dtype=torch.float64)
    sent = []
    for sub in (0, 1):
        fine = fine + 0.01 * sub  # the fine column changes between the sub-steps
        iface.fill_fine(fine, ghosts[sub], sub)
        into_fine += leaving(fine[:, :, -1, :], INTO_FINE, yf)
        out_of_fine += leaving(fine[:, :, -2, :], INTO_COARSE, yf)
        sent.append(iface.leaving_fine(fine))
    iface.fill_coarse(coarse, sent)
    # a population is a density: a coarse cell has the area of 4 fine cells
    balance = 4 * (leaving(coarse[:, :, 1, :], INTO_FINE, yc) - leaving(coarse[:, :, 0, :], INTO_COARSE, yc))
    torch.testing.assert_close((into_fine - out_of_fine)[:, [0, 2]], balance[:, [0, 2]], rtol=0, atol=1e-12)
    assert float(leaving(coarse[:, :, 1, :], INTO_FINE, yc)[:, 0].min()) > 1.0  # not a trivial balance


def test_the_interface_refuses_blocks_that_do_not_pair():
    uniform = CylinderFlow(SolverConfig(cells_per_diameter=8, **SHORT)).geometry
    with pytest.raises(ValueError, match="do not pair up"):
        Interface(uniform, uniform, "cpu", torch.float64)


def _profile_errors(flow, state):
    """Max |u_x - Poiseuille| (U_b units) per node column of every block, interior columns only."""
    cfg, out = flow.config, []
    parts = flow.block_populations(state) if isinstance(flow, RefinedFlow) else [state.populations]
    geos = flow.geometries if isinstance(flow, RefinedFlow) else [flow.geometry]
    for f, g in zip(parts, geos):
        ux = moments(f)[1][0] / cfg.lattice_velocity
        y = (np.arange(g.ny) + 0.5) / g.n
        h = g.channel_height  # the grid's: whole rows of the coarsest block
        exact = 6 * y * (h - y) / h**2
        err = (ux.double().numpy() - exact[None]).__abs__().max(1)
        lo = 1 if g.block is not None and g.block.ghost_left else 0
        hi = g.nx - 1 if g.block is not None and g.block.ghost_right else g.nx
        xs = g.to_physical(np.arange(lo, hi), 0)[0]
        keep = xs < cfg.length - cfg.sponge_length  # the sponge and the outlet are not Poiseuille
        out.append(err[lo:hi][keep])
    return out


def test_poiseuille_flow_crosses_the_interfaces_unchanged():
    """Empty channel from the Poiseuille start, 8 t*: every block (next to its interfaces included) is as
    close to the analytic profile as a uniform grid of its resolution, within a factor 2 (measured: 0.0125,
    0.0272, 0.0124 on the 16, 8, 4 cells/D blocks, the 8 at its right end; uniform: 0.0083, 0.0156,
    0.0316)."""
    base = dict(cylinder=False, lattice_velocity=0.05, **SHORT)

    def run(**kw):
        flow = CylinderFlow(SolverConfig(**base, **kw), compile=True, dtype=torch.float64)
        state, _ = flow.advance(flow.initial_state(1), torch.zeros(1), flow.config.steps_for(8.0))
        return _profile_errors(flow, state)

    refined = run(cells_per_diameter=16, refinement_ends=[3.5, 6.0])
    for block, n in zip(refined, (16, 8, 4)):
        uniform = float(run(cells_per_diameter=n)[0].max())
        assert float(block.max()) < 2.0 * uniform, (n, float(block.max()), uniform)
    assert max(float(b.max()) for b in refined) < 0.03


#: A 16 cells/D box over x in [1, 4] D, |y - 2| <= 1.25 D (tests/solver/test_box.py), in a channel of height 4.
BOX = dict(refinement_ends=[4.0], refinement_box=[1.0, 1.25], height=4.0)


@pytest.mark.parametrize("kw", [dict(refinement_ends=[4.0]), dict(refinement_ends=[3.5, 6.0]),
                                dict(refinement_ends=[4.0], symmetric=True, height=4.0),
                                dict(refinement_ends=[4.0], equilibrium="incompressible"),
                                BOX, {**BOX, "refinement_ends": [4.0, 7.0]}, {**BOX, "equilibrium": "incompressible"}])
def test_native_equals_the_torch_path_on_a_refined_grid(kw):
    """The kernel runs the whole refined step (blocks and interfaces, flow by flow); the torch path
    runs each block's step and the interfaces in torch: the same to round-off (strips and a box)."""
    cfg = SolverConfig(cells_per_diameter=16, **kw, **SHORT)
    eager = CylinderFlow(cfg, dtype=torch.float64)
    fast = CylinderFlow(cfg, dtype=torch.float64, compile="native")
    assert fast.backend == "native" and eager.backend == "eager" and cfg.levels == 1 + len(kw["refinement_ends"])
    state = perturbed(eager, 2)
    before = state.populations.clone()
    command = torch.tensor([0.05, -0.03], dtype=torch.float64)
    a, ra = eager.advance(state, command, 40)
    b, rb = fast.advance(state, command, 40)
    assert torch.equal(state.populations, before)
    assert float((a.populations - b.populations).abs().max()) < 1e-12
    torch.testing.assert_close(rb.drag, ra.drag, rtol=0, atol=1e-10)
    torch.testing.assert_close(rb.lift, ra.lift, rtol=0, atol=1e-10)
    torch.testing.assert_close(rb.jet_strength, ra.jet_strength, rtol=0, atol=1e-15)


@pytest.mark.parametrize("kw", [dict(refinement_ends=[4.0]), BOX])
def test_a_batch_equals_single_runs_and_chunks_equal_one_call(kw):
    flow = CylinderFlow(SolverConfig(cells_per_diameter=16, **kw, **SHORT), compile=True, dtype=torch.float64)
    state = perturbed(flow, 3)
    command = torch.tensor([0.04, 0.0, -0.02], dtype=torch.float64)
    together, rec = flow.advance(state, command, 10)
    for k in range(3):
        one = FlowState(state.populations[k:k + 1], state.jet_strength[k:k + 1], state.step[k:k + 1])
        alone, rec1 = flow.advance(one, command[k:k + 1], 10)
        torch.testing.assert_close(alone.populations[0], together.populations[k], rtol=0, atol=1e-13)
        torch.testing.assert_close(rec1.drag[0], rec.drag[k], rtol=0, atol=1e-11)
    half, _ = flow.advance(state, command, 4)
    rest, _ = flow.advance(half, command, 6)
    torch.testing.assert_close(rest.populations, together.populations, rtol=0, atol=1e-13)


@pytest.mark.parametrize("kw", [dict(refinement_ends=[4.0]), BOX])
def test_mirror_symmetry_on_the_centred_refined_geometry(kw):
    flow = CylinderFlow(SolverConfig(cells_per_diameter=16, cylinder_offset=0.0, **kw, **SHORT), compile=True,
                        dtype=torch.float64)
    assert flow.geometry.mirror_symmetric
    state = perturbed(flow, 1)
    q = torch.tensor([0.05], dtype=torch.float64)
    a, ra = flow.advance(flow.mirror(state), -q, 15)
    b, rb = flow.advance(state, q, 15)
    torch.testing.assert_close(a.populations, flow.mirror(b).populations, rtol=0, atol=1e-13)
    torch.testing.assert_close(ra.lift, -rb.lift, rtol=0, atol=1e-9)
    torch.testing.assert_close(ra.drag, rb.drag, rtol=0, atol=1e-9)


def test_probes_read_the_block_that_holds_them():
    flow = CylinderFlow(SolverConfig(cells_per_diameter=16, refinement_ends=[4.0], **SHORT), compile=True,
                        dtype=torch.float64)
    uniform = CylinderFlow(SolverConfig(cells_per_diameter=16, **SHORT), compile=True, dtype=torch.float64)
    points = [(2.8, 2.0), (3.99, 1.0), (4.01, 3.0), (7.0, 2.2)]
    p = flow.probe_pressure(flow.initial_state(1), flow.probe_stencil(points))
    q = uniform.probe_pressure(uniform.initial_state(1), uniform.probe_stencil(points))
    torch.testing.assert_close(p, q, rtol=0, atol=0.05)  # the same start flow, seen through either grid
    with pytest.raises(ValueError, match="outside the fluid"):
        flow.probe_stencil([(2.0, 2.0)])  # inside the cylinder
    with pytest.raises(ValueError, match="outside the fluid"):
        flow.probe_stencil([(10.5, 2.0)])
    pressure, ux, uy = flow.macroscopic(flow.initial_state(1))
    assert pressure.shape == ux.shape == (1, 160, 66)


def test_the_fields_interpolate_the_coarse_blocks_without_a_staircase():
    """The fields at the finest resolution repeated each coarse node over 2 x 2 fine nodes, which put stripes
    into the vorticity of every report. The start flow's Poiseuille profile u_x(y), seen through the coarse
    block, now matches the uniform fine grid's to second order away from the walls."""
    flow = CylinderFlow(SolverConfig(cells_per_diameter=16, refinement_ends=[4.0], **SHORT), dtype=torch.float64)
    uniform = CylinderFlow(SolverConfig(cells_per_diameter=16, **SHORT), dtype=torch.float64)
    _, ux, _ = flow.macroscopic(flow.initial_state(1))
    _, ux_fine, _ = uniform.macroscopic(uniform.initial_state(1))
    interior = (0, slice(4 * 16 + 2, 160 - 2), slice(2, -2))  # the coarse block, off its edges and the walls
    gap = (ux[interior] - ux_fine[interior]).abs().max()
    assert gap < 2e-3, gap  # a repeated node is off by du/dy h_coarse / 4, about 0.02 here


def test_a_refined_run_converges_to_the_uniform_fine_result():
    """The steady symmetric drag (30 t*, last 2 t*; height 4 so that every block has whole rows): the
    refined grid lands within 1% of the uniform fine grid where the coarse grid is 13% off, and the
    longer fine block lands closer still (measured: 16 cells/D 3.0688, 8: 3.4789, refined to 3.5 D:
    3.0877, to 7 D: 3.0670)."""
    base = dict(lattice_velocity=0.05, symmetric=True, height=4.0, **SHORT)

    def drag(**kw):
        flow = CylinderFlow(SolverConfig(**base, **kw), compile=True, dtype=torch.float64)
        _, rec = flow.advance(flow.initial_state(1), torch.zeros(1), flow.config.steps_for(30.0))
        return float(rec.drag[0, -rec.drag.shape[1] // 15:].mean())

    fine, coarse = drag(cells_per_diameter=16), drag(cells_per_diameter=8)
    short, long = (drag(cells_per_diameter=16, refinement_ends=[e]) for e in (3.5, 7.0))
    assert abs(coarse - fine) > 0.1 * fine
    assert abs(short - fine) < 0.01 * fine
    assert abs(long - fine) < 0.5 * abs(short - fine)
