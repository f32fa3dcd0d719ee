import numpy as np
import pytest
import torch

from afc_graph.solver import CylinderFlow, FlowState, SimulationDiverged, SolverConfig, step
from afc_graph.solver.lattice import OPPOSITE, VELOCITIES, WEIGHTS, equilibrium, moments

from ..conftest import perturbed


def test_equilibrium_has_the_moments_it_was_built_from():
    g = torch.Generator().manual_seed(1)
    rho = 1 + 0.05 * torch.rand(2, 7, 5, generator=g, dtype=torch.float64)
    ux, uy = 0.1 * torch.randn(2, 2, 7, 5, generator=g, dtype=torch.float64)
    r, u, v = moments(equilibrium(rho, ux, uy))
    torch.testing.assert_close(r, rho, rtol=0, atol=1e-14)
    torch.testing.assert_close(u, ux, rtol=0, atol=1e-14)
    torch.testing.assert_close(v, uy, rtol=0, atol=1e-14)


def test_walls_and_resting_inlet_conserve_mass_exactly():
    # Empty channel, inlet at rest, a density bump in the middle: until its sound reaches the outlet
    # (30 steps carry sound 17 cells; the outlet is 129 cells away), collision, streaming and half-way
    # bounce-back must conserve mass to round-off.
    flow = CylinderFlow(SolverConfig(cells_per_diameter=6, cylinder=False), dtype=torch.float64)
    flow.tables.wall_term.zero_()
    x = torch.arange(flow.nx, dtype=torch.float64)[:, None]
    y = torch.arange(flow.ny, dtype=torch.float64)[None, :]
    # 3 cells from the inlet; sound reaches inlet and walls
    rho = 1 + 0.01 * torch.exp(-((x - 3) ** 2 + (y - 12) ** 2) / 8)
    zero = torch.zeros(1, flow.nx, flow.ny, dtype=torch.float64)
    f = equilibrium(rho[None].expand(1, -1, -1), zero, zero)
    state = FlowState(f, torch.zeros(1, dtype=torch.float64), torch.zeros(1, dtype=torch.long))
    new, _ = flow.advance(state, torch.zeros(1), 30)
    assert float(new.populations[:, :, -1].sub(f[:, :, -1]).abs().max()) < 1e-15  # nothing reached the outlet
    assert float((new.populations.sum() - f.sum()).abs()) < 1e-10
    assert float((new.populations - f).abs().max()) > 1e-5  # the bump did spread


def test_poiseuille_profile_in_empty_channel():
    cfg = SolverConfig(cells_per_diameter=8, cylinder=False, reynolds=100.0)
    flow = CylinderFlow(cfg, dtype=torch.float64)
    geo = flow.geometry
    # Start from the analytic solution, pressure gradient included, so that no acoustic
    # transient is launched (it would take thousands of t* to decay at Re = 100).
    state = flow.initial_state(1)
    _, ux0, uy0 = moments(state.populations)
    x = torch.arange(geo.nx, dtype=torch.float64)[:, None] + 0.5
    nu, u_b, h_lat = cfg.viscosity_lattice, cfg.lattice_velocity, geo.ny
    rho = 1.0 + 3.0 * 12.0 * nu * u_b / h_lat**2 * (geo.nx - x)
    state = FlowState(equilibrium(rho.expand(geo.nx, geo.ny)[None], ux0, uy0), state.jet_strength, state.step)
    state, _ = flow.advance(state, torch.zeros(1), cfg.steps_for(20.0))
    _, ux, uy = flow.macroscopic(state)
    y = (np.arange(geo.ny) + 0.5) / geo.n
    h = geo.channel_height
    exact = 6 * y * (h - y) / h**2
    mid = ux[0, geo.nx // 2].numpy()
    # TRT with Lambda = 3/16 puts half-way walls exactly; what is left is compressibility (Ma^2 ~ 1e-2)
    # and the transient, hence 0.5% of the peak velocity.
    np.testing.assert_allclose(mid, exact, atol=5e-3 * 1.5)
    upstream_of_sponge = round((cfg.length - cfg.sponge_length) * geo.n)
    # The bounce-back inlet leaves a transverse velocity of ~1% of U_b in its first cells; past one
    # diameter the flow is parallel.
    assert float(uy[0, geo.n:upstream_of_sponge].abs().max()) < 5e-3
    # Mass conservation in steady state: the flux through every cross section equals U_b H.
    flux = ux[0].sum(-1).numpy() / geo.n
    np.testing.assert_allclose(flux[5:-5], h, rtol=2e-3)




def test_mirrored_state_with_opposite_jets_gives_mirrored_forces():
    flow = CylinderFlow(SolverConfig(cells_per_diameter=8, cylinder_offset=0.0), dtype=torch.float64)
    state = perturbed(flow, 1, strength=0.0)
    mirrored = flow.mirror(state)
    q = torch.tensor([0.05], dtype=torch.float64)
    _, rec = flow.advance(state, q, 60)
    _, rec_m = flow.advance(mirrored, -q, 60)
    torch.testing.assert_close(rec_m.drag, rec.drag, rtol=0, atol=1e-11)
    torch.testing.assert_close(rec_m.lift, -rec.lift, rtol=0, atol=1e-11)
    assert float(rec.lift.abs().max()) > 1e-3  # the test is not trivially symmetric


def test_mirror_refuses_an_asymmetric_geometry():
    flow = CylinderFlow(SolverConfig(cells_per_diameter=8))
    with pytest.raises(ValueError, match="not mirror-symmetric"):
        flow.mirror(flow.initial_state(1))


def test_batch_equals_single_runs():
    flow = CylinderFlow(SolverConfig(cells_per_diameter=8), dtype=torch.float64)
    batch = perturbed(flow, 3, strength=0.0)
    commands = torch.tensor([0.0, 0.08, -0.05], dtype=torch.float64)
    new, rec = flow.advance(batch, commands, 40)
    for b in range(3):
        single = FlowState(batch.populations[b:b + 1], batch.jet_strength[b:b + 1], batch.step[b:b + 1])
        s_new, s_rec = flow.advance(single, commands[b:b + 1], 40)
        torch.testing.assert_close(s_new.populations[0], new.populations[b], rtol=0, atol=1e-13)
        torch.testing.assert_close(s_rec.drag[0], rec.drag[b], rtol=0, atol=1e-12)
        torch.testing.assert_close(s_rec.jet_strength[0], rec.jet_strength[b], rtol=0, atol=0)


def test_jet_strength_follows_command_with_time_constant_in_tstar():
    for n in (8, 16):
        cfg = SolverConfig(cells_per_diameter=n, jet_time_constant=0.1)
        flow = CylinderFlow(cfg, dtype=torch.float64)
        steps = cfg.steps_for(0.1)
        _, rec = flow.advance(flow.initial_state(1), torch.tensor([1.0]), steps)
        # After time t the applied strength is 1 - exp(-t / tau) of the command, at any resolution
        # (about one time constant here: t = steps * dt, rounded to whole steps).
        assert float(rec.jet_strength[0, -1]) == pytest.approx(1 - np.exp(-steps * cfg.dt / 0.1), rel=1e-9)


def test_divergence_is_reported_with_flow_index_time_and_quantity():
    flow = CylinderFlow(SolverConfig(cells_per_diameter=8))
    state = flow.initial_state(3)
    f = state.populations.clone()
    f[1, :, 30, 10] = float("nan")
    bad = FlowState(f, state.jet_strength, state.step + 400)
    with pytest.raises(SimulationDiverged) as info:
        flow.advance(bad, torch.zeros(3), 2)
    assert info.value.flow_index == 1
    assert info.value.quantity == "density"
    assert info.value.time == pytest.approx(401 * flow.config.dt)  # the NaN spreads in the first step
    assert info.value.step == 401
    # An out-of-range (but finite) state is caught too.
    f = state.populations.clone()
    f[2, 1, 50, 10] += 5.0
    with pytest.raises(SimulationDiverged, match="flow 2"):
        flow.check(FlowState(f, state.jet_strength, state.step))


def test_divergence_is_located_to_its_first_solver_step_within_a_long_call():
    """The state was checked only at the end of a call: the reported time could be 1000 steps late."""
    flow = CylinderFlow(SolverConfig(cells_per_diameter=8, lattice_velocity=0.1), compile="native")
    start = flow.initial_state(2)
    command = torch.tensor([0.0, 0.3])  # far beyond the jets' range: flow 1 blows up after a few hundred steps
    state, first = start, None
    for k in range(1, 1000):
        state, _ = flow.advance(state, command, 1, check=False)
        try:
            flow.check(state)
        except SimulationDiverged:
            first = k
            break
    assert first is not None and first > 50
    with pytest.raises(SimulationDiverged) as info:
        flow.advance(start, command, 1000)
    assert (info.value.flow_index, info.value.step) == (1, first)
    assert info.value.time == pytest.approx(first * flow.config.dt) and info.value.stage == "solver"


def test_probe_pressure_interpolates_bilinearly_and_rejects_points_in_the_cylinder():
    flow = CylinderFlow(SolverConfig(cells_per_diameter=10), dtype=torch.float64)
    state = flow.initial_state(1)
    x = (torch.arange(flow.nx, dtype=torch.float64)[:, None] + 0.5) / 10
    y = (torch.arange(flow.ny, dtype=torch.float64)[None, :] + 0.5) / 10
    rho = 1 + 1e-3 * (0.3 * x + 0.7 * y)  # linear: bilinear interpolation is exact
    zero = torch.zeros_like(rho)
    state = FlowState(equilibrium(rho[None], zero[None], zero[None]), state.jet_strength, state.step)
    pts = [(5.03, 1.21), (10.5, 3.9), (0.2, 0.2)]
    stencil = flow.probe_stencil(pts)
    p = flow.probe_pressure(state, stencil)[0]
    expected = torch.tensor([(1e-3 * (0.3 * a + 0.7 * b)) / 3 / flow.config.lattice_velocity**2 for a, b in pts],
                            dtype=torch.float64)
    torch.testing.assert_close(p, expected, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="probe 0 .* outside the fluid"):
        flow.probe_stencil([(2.0, 2.0)])
    rho_m, _, _ = moments(state.populations)
    assert rho_m.shape == (1, flow.nx, flow.ny)


@pytest.mark.compile
def test_inductor_compiled_step_agrees_with_eager():
    cfg = SolverConfig(cells_per_diameter=6)
    eager = CylinderFlow(cfg)
    compiled = CylinderFlow(cfg, compile="inductor")
    state = eager.initial_state(2)
    q = torch.tensor([0.0, 0.05])
    a, ra = eager.advance(state, q, 20)
    b, rb = compiled.advance(state, q, 20)
    torch.testing.assert_close(b.populations, a.populations, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(rb.drag, ra.drag, rtol=1e-4, atol=1e-5)


def _push_step(flow, f, q1):
    """Textbook collide-then-push step on pre-collision populations, from the geometry's link table."""
    post = step.collide(f, *step.column_rates(flow.tables))
    new = torch.stack([torch.roll(post[:, d], shifts=c, dims=(1, 2)) for d, c in enumerate(VELOCITIES)], dim=1)
    _, ux, uy = moments(f[:, :, -1:])
    for d in (3, 6, 7):  # outlet: anti-bounce-back at rho = 1
        cu = VELOCITIES[d][0] * ux[:, 0] + VELOCITIES[d][1] * uy[:, 0]
        usq = 1.5 * (ux[:, 0] ** 2 + uy[:, 0] ** 2)
        new[:, d, -1] = -post[:, OPPOSITE[d], -1] + 2 * WEIGHTS[d] * (1 + 4.5 * cu * cu - usq)
    links, flat = flow.geometry.links, post.reshape(f.shape[0], -1)
    value = (torch.as_tensor(links.weight1) * flat[:, links.source1]
             + torch.as_tensor(links.weight2) * flat[:, links.source2]
             + torch.as_tensor(links.weight3) * flat[:, links.source3] + torch.as_tensor(links.wall_term)
             + torch.as_tensor(links.jet_term) * q1[:, None])
    new.reshape(f.shape[0], -1)[:, links.target] = value
    rest = torch.tensor(WEIGHTS, dtype=f.dtype).view(9, 1, 1)
    return torch.where(flow._solid, rest, new)


@pytest.mark.parametrize("kw", [dict(), dict(symmetric=True), dict(cylinder_interpolation="quadratic")])
def test_one_pass_step_equals_textbook_collide_and_push(kw):
    """The pull-stream step with rebuilt boundary nodes is the textbook scheme (states are its post-collision ones)."""
    cfg = SolverConfig(cells_per_diameter=8, jet_time_constant=0.0, jet_mass_correction=False, **kw)
    flow = CylinderFlow(cfg, dtype=torch.float64)
    pre = perturbed(flow, 2, strength=0.0).populations
    q = torch.tensor([0.04, -0.02], dtype=torch.float64)
    start = FlowState(step.collide(pre, *step.column_rates(flow.tables)), torch.zeros(2, dtype=torch.float64),
                      torch.zeros(2, dtype=torch.long))
    state, _ = flow.advance(start, q, 30)
    for _ in range(30):
        pre = _push_step(flow, pre, q)
    expected = step.collide(pre, *step.column_rates(flow.tables))
    assert float(((state.populations - expected).abs() * ~flow._solid).max()) < 1e-12


@pytest.mark.parametrize("symmetric", [False, True])
def test_each_jet_injects_exactly_its_flux_and_the_plain_scheme_does_not(symmetric):
    """Counted link by link, the corrected jets inject +-Q per step; interpolated bounce-back alone leaks."""
    errors = {}
    for corrected in (True, False):
        cfg = SolverConfig(cells_per_diameter=20, symmetric=symmetric, jet_mass_correction=corrected)
        flow = CylinderFlow(cfg, dtype=torch.float64)
        state = flow.advance(perturbed(flow, 2, strength=0.0), torch.tensor([0.03, -0.02], dtype=torch.float64), 200)[0]
        flux = flow.jet_mass_flux(state)  # (B, 2): upper, lower
        q = state.jet_strength
        # The half domain keeps only the lower jet (-Q); the upper one carries +Q.
        miss = flux[:, 1] + q if symmetric else torch.cat([flux[:, 0] - q, flux[:, 1] + q])
        errors[corrected] = float(miss.abs().max() / q.abs().min())
    assert errors[True] < 1e-9
    assert errors[False] > 1e-3


@pytest.mark.parametrize("symmetric", [False, True])
def test_rebuilt_boundary_form_equals_the_eager_form(symmetric):
    """The compiled step's form (bulk collision, boundary nodes rebuilt) and the eager form agree, uncompiled."""
    flow = CylinderFlow(SolverConfig(cells_per_diameter=8, symmetric=symmetric), dtype=torch.float64)
    f = a = perturbed(flow, 2, strength=0.0).populations
    q = torch.tensor([0.03, -0.05], dtype=torch.float64)
    for _ in range(30):
        f, force_rebuilt = step.step_rebuilt(flow.tables, f, q)
        a, force_eager = step.step_eager(flow.tables, a, q)
    fluid = ~flow._solid
    assert float(((f - a).abs() * fluid).max()) < 1e-12
    torch.testing.assert_close(force_rebuilt, force_eager, rtol=0, atol=1e-12)


def test_symmetric_low_mach_run_is_not_called_diverged_by_the_half_cylinder_pressure():
    """In the half domain the cylinder's y-force is the lattice pressure on its flat side (C ~ 1.3 / U^2),
    not a lift: it is reported as zero and kept out of the divergence check (U = 0.03: about 1500)."""
    flow = CylinderFlow(SolverConfig(cells_per_diameter=8, lattice_velocity=0.03, symmetric=True))
    state, record = flow.advance(flow.initial_state(1), torch.zeros(1), 20)
    assert torch.equal(record.lift, torch.zeros_like(record.lift))
    assert float(record.drag.abs().max()) < 1e3
