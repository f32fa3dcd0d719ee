"""A box-shaped finest block (``SolverConfig.refinement_box``): its coupling on all four sides and the flow on it."""

import numpy as np
import pytest
import torch

from afc_graph.solver import ConfigError, CylinderFlow, SolverConfig
from afc_graph.solver.box import BoxInterface
from afc_graph.solver.geometry import blocks, population_shape
from afc_graph.solver.lattice import VELOCITIES

#: A short channel of height 4 (whole rows at 8 cells/D around a box of half-height 1.25), so that runs take seconds.
SHORT = dict(length=10.0, sponge_length=1.0, height=4.0)
BOX = dict(cells_per_diameter=16, refinement_ends=[4.0], refinement_box=[1.0, 1.25], **SHORT)
C = np.array(VELOCITIES)




def test_the_box_sits_inside_the_block_that_starts_at_the_inlet():
    cfg = SolverConfig(cells_per_diameter=40, refinement_ends=[5.0, 10.0], refinement_box=[1.0, 1.2])
    assert cfg.box == (1.0, 5.0, pytest.approx(0.85), pytest.approx(3.25))
    box, around, last = blocks(cfg)
    assert (box.start, box.end, box.n, box.shape) == (1.0, 5.0, 40, (162, 98))
    assert (around.start, around.end, around.n, around.shape, around.ghost_left) == (0.0, 10.0, 20, (201, 82), False)
    assert around.hole == cfg.box and (last.start, last.n) == (10.0, 10)
    assert cfg.to_dict()["refinement_box"] == [1.0, 1.2]
    assert "refinement_box" not in SolverConfig(refinement_ends=[5.0, 10.0]).to_dict()  # keys unchanged
    # the symmetric half channel (the reward's reference drag) keeps the strip
    twin = SolverConfig(cells_per_diameter=40, refinement_ends=[5.0, 10.0], refinement_box=[1.0, 1.2], symmetric=True)
    assert twin.box == () and not blocks(twin)[0].is_box
    flow = CylinderFlow(SolverConfig(**BOX), dtype=torch.float64)
    assert isinstance(flow.interfaces[0], BoxInterface) and flow.population_shape == population_shape(flow.config)
    idle = flow.geometries[1].idle
    assert idle.sum() == (24 - 2) * (20 - 2)  # the hole's 24 x 20 coarse cells less their ring
    # the box's own lattice coordinates start at its ghost ring; the cylinder is where it is in the channel
    strips = CylinderFlow(SolverConfig(**{**BOX, "refinement_box": []}))
    assert flow.geometry.cylinder_position == strips.geometry.cylinder_position == (2.0, 1.9375)  # on the lattice
    assert flow.geometry.cylinder_centre != strips.geometry.cylinder_centre


@pytest.mark.parametrize("box", [[1.0], [0.1, 1.25], [1.5, 1.25], [1.0, 1.0], [1.0, 1.9], [1.03, 1.25], "1, 1.25"])
def test_a_bad_box_names_the_field(box):
    with pytest.raises(ConfigError, match="refinement_box"):
        SolverConfig(**{**BOX, "refinement_box": box})


def test_a_box_needs_refinement_ends():
    with pytest.raises(ConfigError, match="refinement_box.*refinement_ends must be set"):
        SolverConfig(cells_per_diameter=16, refinement_box=[1.0, 1.25], **SHORT)


def test_what_leaves_the_box_enters_the_block_around_it_to_round_off():
    """The volumetric balance on random populations, both ways, over one coarse step: mass and both momenta
    to round-off, less the eight diagonal populations that cut a corner of the box (``passing``), which the
    coarse block delivers past it."""
    flow = CylinderFlow(SolverConfig(**BOX), dtype=torch.float64)
    iface, fine_geo, coarse_geo = flow.interfaces[0], *flow.geometries
    assert len(iface.passing) == 8
    n = coarse_geo.n
    x0, x1, y0, y1 = (round(v * n) for v in coarse_geo.block.hole)
    g = torch.Generator().manual_seed(3)
    fine, coarse = (torch.rand((2, *p.shape[1:]), generator=g, dtype=torch.float64)
                    for p in flow.block_populations(flow.initial_state(1)))
    weight = lambda d: torch.tensor([1.0, *C[d]], dtype=torch.float64)  # noqa: E731  mass, x-, y-momentum
    in_hole = lambda i, j: x0 <= i < x1 and y0 <= j < y1  # noqa: E731
    inside = lambda i, j: 1 <= i < fine_geo.nx - 1 and 1 <= j < fine_geo.ny - 1  # noqa: E731  the box's interior

    coarse_in = sum(coarse[:, d, i, j, None] * weight(d) for i in range(coarse_geo.nx) for j in range(coarse_geo.ny)
                    for d in range(1, 9) if not in_hole(i, j) and in_hole(i + C[d][0], j + C[d][1]))
    ghosts = iface.to_fine(coarse)
    into_fine, out_of_fine, sent = 0, 0, []
    cut = {(d, i, j) for d, (i, j) in iface.passing}  # pulled in sub-step 0, leaving in 1
    for sub in (0, 1):
        fine = fine + 0.01 * sub  # the box changes between its sub-steps
        iface.fill_fine(fine, ghosts[sub], sub)
        for i in range(1, fine_geo.nx - 1):
            for j in range(1, fine_geo.ny - 1):
                for d in range(1, 9):
                    si, sj = i - C[d][0], j - C[d][1]
                    if not inside(si, sj) and not (sub == 0 and (d, i, j) in cut):  # pulled from the ring
                        into_fine = into_fine + fine[:, d, si, sj, None] * weight(d)
                    if not inside(i + C[d][0], j + C[d][1]) and not (sub == 1 and (d, i, j) in cut):  # leaves
                        out_of_fine = out_of_fine + fine[:, d, i, j, None] * weight(d)
        sent.append(iface.leaving_fine(fine, sub))
    iface.fill_coarse(coarse, sent)
    coarse_out = sum(coarse[:, d, i, j, None] * weight(d) for i in range(x0, x1) for j in range(y0, y1)
                     for d in range(1, 9) if not in_hole(i + C[d][0], j + C[d][1]))
    # a population is a density: a coarse cell has the area of 4 fine cells
    torch.testing.assert_close(into_fine - out_of_fine, 4 * (coarse_in - coarse_out), rtol=0, atol=1e-11)
    assert float(coarse_in[:, 0].min()) > 10.0  # not a trivial balance


def test_poiseuille_flow_crosses_the_box_unchanged():
    """Empty channel from the Poiseuille start, 8 t*: the box (16 cells/D, its ghost ring left out) and the block
    around it (8 cells/D, its cells under the box left out) are as close to the analytic profile as uniform grids
    of their resolution, within a factor 2 (measured: 0.0112 and 0.0280; uniform 0.0086 and 0.0161)."""
    from afc_graph.solver.lattice import moments

    base = dict(cylinder=False, lattice_velocity=0.05, **SHORT)

    def errors(**kw):
        flow = CylinderFlow(SolverConfig(**base, **kw), compile=True, dtype=torch.float64)
        state, _ = flow.advance(flow.initial_state(1), torch.zeros(1), flow.config.steps_for(8.0))
        parts = flow.block_populations(state) if kw.get("refinement_ends") else [state.populations]
        out = []
        for f, geo in zip(parts, getattr(flow, "geometries", [flow.geometry])):
            x, y = geo.to_physical(np.arange(geo.nx), np.arange(geo.ny))
            h = geo.channel_height
            err = np.abs(moments(f)[1][0].numpy() / 0.05 - 6 * y * (h - y) / h**2)
            keep = np.ones_like(err, dtype=bool) & (x < 9.0)[:, None]
            blk = geo.block
            if blk is not None and blk.is_box:
                keep[[0, -1]], keep[:, [0, -1]] = False, False
            if blk is not None and blk.hole:
                bx0, bx1, by0, by1 = blk.hole
                keep &= ~(((x > bx0) & (x < bx1))[:, None] & ((y > by0) & (y < by1))[None])
            out.append(float(err[keep].max()))
        return out

    box, around = errors(cells_per_diameter=16, refinement_ends=[4.0], refinement_box=[1.0, 1.25])
    assert box < 2.0 * errors(cells_per_diameter=16)[0], box
    assert around < 2.0 * errors(cells_per_diameter=8)[0], around


def test_probes_and_fields_read_the_box_where_it_is():
    flow = CylinderFlow(SolverConfig(**BOX), compile=True, dtype=torch.float64)
    uniform = CylinderFlow(SolverConfig(cells_per_diameter=16, **SHORT), compile=True, dtype=torch.float64)
    points = [(2.8, 2.0), (1.02, 1.0), (3.99, 3.2), (2.0, 0.5), (2.0, 3.6), (0.5, 2.0), (6.0, 2.0)]
    assert [flow._block_of(p) for p in points] == [0, 0, 0, 1, 1, 1, 1]
    p = flow.probe_pressure(flow.initial_state(1), flow.probe_stencil(points))
    q = uniform.probe_pressure(uniform.initial_state(1), uniform.probe_stencil(points))
    torch.testing.assert_close(p, q, rtol=0, atol=0.05)  # the same start flow, seen through either grid
    with pytest.raises(ValueError, match="outside the fluid"):
        flow.probe_stencil([(2.0, 2.0)])  # inside the cylinder
    _, ux, _ = flow.macroscopic(flow.initial_state(1))
    _, ux_fine, _ = uniform.macroscopic(uniform.initial_state(1))
    assert ux.shape == ux_fine.shape == (1, 160, 64)
    interior = (0, slice(2, -2), slice(2, -2))
    assert float((ux[interior] - ux_fine[interior]).abs().max()) < 0.01  # the box written over the block around it


def test_a_run_with_a_box_follows_the_uniform_fine_grid():
    """Shedding flow from the same start, t* in [4, 6]: the box (16 cells/D over x in [1, 4] D, |y - 2| <= 1.25 D,
    inside 8 cells/D) lands as close to the uniform 16 cells/D grid as the full-height 16 cells/D strip does, where
    the 8 cells/D grid is far off (measured mean drag: uniform 2.9828, box 2.9865, strip 2.9798, 8 cells/D 2.8970;
    largest |C_L|: 0.553, 0.564, 0.552, 0.354)."""
    base = dict(lattice_velocity=0.05, **SHORT)

    def forces(**kw):
        flow = CylinderFlow(SolverConfig(**base, **kw), compile=True, dtype=torch.float64)
        _, rec = flow.advance(flow.initial_state(1), torch.zeros(1), flow.config.steps_for(6.0))
        last = rec.drag.shape[1] // 3
        return float(rec.drag[0, -last:].mean()), float(rec.lift[0, -last:].abs().max())

    fine_d, fine_l = forces(cells_per_diameter=16)
    box_d, box_l = forces(cells_per_diameter=16, refinement_ends=[4.0], refinement_box=[1.0, 1.25])
    coarse_d, coarse_l = forces(cells_per_diameter=8)
    assert abs(coarse_d - fine_d) > 0.02 * fine_d and abs(coarse_l - fine_l) > 0.3 * fine_l
    assert abs(box_d - fine_d) < 0.003 * fine_d, (box_d, fine_d)
    assert abs(box_l - fine_l) < 0.05 * fine_l, (box_l, fine_l)
