"""The collision's own bulk relaxation: conservation, moment by moment, and the sound damping it gives."""

import math

import pytest
import torch

from afc_graph.solver import CylinderFlow, FlowState, SolverConfig, step
from afc_graph.solver.lattice import OPPOSITE, equilibrium, moments

F64 = torch.float64
PXX_MINUS_PYY = torch.tensor([0, 1, -1, 1, -1, 0, 0, 0, 0], dtype=F64)
PXY = torch.tensor([0, 0, 0, 0, 0, 1, -1, 1, -1], dtype=F64)


def _near_equilibrium(seed=0):
    g = torch.Generator().manual_seed(seed)
    rho = 1 + 0.01 * torch.randn(1, 5, 4, generator=g, dtype=F64)
    ux, uy = (0.05 * torch.randn(1, 5, 4, generator=g, dtype=F64) for _ in range(2))
    f = equilibrium(rho, ux, uy) * (1 + 0.01 * torch.randn(1, 9, 5, 4, generator=g, dtype=F64))
    return f


def _relaxed(f, out, vector):
    feq = equilibrium(*moments(f))
    v = vector.view(1, 9, 1, 1)
    return ((out - feq) * v).sum(1) / ((f - feq) * v).sum(1)


def test_collision_conserves_mass_and_momentum_and_relaxes_each_moment_at_its_rate():
    f = _near_equilibrium()
    wp, wm, wb = (torch.tensor(w, dtype=F64) for w in (1.8, 1.1, 0.6))
    out = step.collide(f, wp, wm, wb)
    rho0, ux0, uy0 = moments(f)
    rho1, ux1, uy1 = moments(out)
    torch.testing.assert_close(rho1, rho0, rtol=0, atol=1e-15)
    torch.testing.assert_close(rho1 * ux1, rho0 * ux0, rtol=0, atol=1e-15)
    torch.testing.assert_close(rho1 * uy1, rho0 * uy0, rtol=0, atol=1e-15)
    for vector, rate in ((step.ENERGY, wb), (step.ENERGY_SQUARE, wb), (PXX_MINUS_PYY, wp), (PXY, wp)):
        ratio = _relaxed(f, out, torch.as_tensor(vector, dtype=F64))
        torch.testing.assert_close(ratio, torch.full_like(ratio, 1 - float(rate)), rtol=0, atol=1e-9)


def test_equal_bulk_and_shear_rates_give_plain_trt_to_the_bit():
    f = _near_equilibrium(1)
    wp, wm = torch.tensor(1.7, dtype=F64), torch.tensor(1.3, dtype=F64)
    neq = f - equilibrium(*moments(f))
    opp = neq[:, list(OPPOSITE)]
    trt = f - wp * (0.5 * (neq + opp)) - wm * (0.5 * (neq - opp))
    assert torch.equal(step.collide(f, wp, wm, wp), trt)


def _standing_wave_decay(ratio: float, steps: int = 300) -> tuple[float, float]:
    """Decay rate per step of the acoustic energy of the first transverse mode between the channel walls,
    and the rate the bulk viscosity predicts, ``k^2 (nu + zeta) / 2`` with ``zeta = ratio * nu``."""
    cfg = SolverConfig(cells_per_diameter=6, reynolds=1.0, cylinder=False, sponge_length=0.0,
                       bulk_viscosity_ratio=ratio)
    flow = CylinderFlow(cfg, dtype=F64)
    flow.tables.wall_term.zero_()  # fluid at rest
    g = flow.geometry
    y = torch.arange(g.ny, dtype=F64) + 0.5
    rho = (1 + 1e-4 * torch.cos(math.pi * y / g.ny)).expand(g.nx, g.ny)[None]
    state = FlowState(equilibrium(rho, torch.zeros_like(rho), torch.zeros_like(rho)), torch.zeros(1, dtype=F64),
                      torch.zeros(1, dtype=torch.long))
    middle = slice(g.nx // 4, 3 * g.nx // 4)  # away from the inlet and outlet

    def energy(s):
        r, ux, uy = (m[0, middle] for m in moments(s.populations))
        return float(((r - 1) ** 2 / 3 + ux**2 + uy**2).sum())

    e0 = energy(state)
    state, _ = flow.advance(state, torch.zeros(1, dtype=F64), steps, check=False)
    k = math.pi / g.ny
    return -math.log(energy(state) / e0) / (2 * steps), 0.5 * k * k * cfg.viscosity_lattice * (1 + ratio)


@pytest.mark.parametrize("ratio", [1.0, 9.0])
def test_sound_decays_at_the_rate_of_shear_plus_bulk_viscosity(ratio):
    """Linear acoustics in 2-D: amplitude decay k^2 (nu + zeta) / 2; TRT alone has zeta = nu."""
    measured, predicted = _standing_wave_decay(ratio)
    assert measured == pytest.approx(predicted, rel=0.05)
