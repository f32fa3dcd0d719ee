"""The incompressible equilibrium (He & Luo 1997): its moments, and a steady flow free of the Mach number."""

import pytest
import torch

from afc_graph.accuracy import measured_errors, nearest_difference
from afc_graph.solver import SolverConfig
from afc_graph.solver.bank import symmetric_drag
from afc_graph.solver.config import ConfigError
from afc_graph.solver.lattice import VELOCITIES, equilibrium, moments

F64 = torch.float64


def _fields(seed=0):
    g = torch.Generator().manual_seed(seed)
    rho = 1.0 + 0.01 * torch.randn(2, 5, 4, generator=g, dtype=F64)
    ux, uy = (0.05 * torch.randn(2, 5, 4, generator=g, dtype=F64) for _ in range(2))
    return rho, ux, uy


def test_the_incompressible_equilibrium_carries_density_momentum_and_the_flux_of_an_incompressible_fluid():
    """Moments of f_eq: mass rho, momentum u (not rho u), momentum flux rho c_s^2 I + u u (not rho u u)."""
    rho, ux, uy = _fields()
    f = equilibrium(rho, ux, uy, incompressible=True)
    c = torch.tensor(VELOCITIES, dtype=F64)
    r, jx, jy = moments(f, incompressible=True)
    torch.testing.assert_close(r, rho, rtol=0, atol=1e-15)
    torch.testing.assert_close(jx, ux, rtol=0, atol=1e-15)
    torch.testing.assert_close(jy, uy, rtol=0, atol=1e-15)
    flux = torch.einsum("ia,ib,nixy->nabxy", c, c, f)
    u = torch.stack([ux, uy], dim=1)
    expected = rho[:, None, None] / 3.0 * torch.eye(2, dtype=F64)[None, :, :, None, None] + u[:, :, None] * u[:, None]
    torch.testing.assert_close(flux, expected, rtol=0, atol=1e-15)
    # the compressible one divides the momentum by the density and carries rho u u
    _, vx, _ = moments(equilibrium(rho, ux, uy), incompressible=False)
    torch.testing.assert_close(vx, ux, rtol=0, atol=1e-15)
    assert not torch.allclose(equilibrium(rho, ux, uy), f, rtol=0, atol=1e-6)
    # at the reference density the two are the same
    one = torch.ones_like(rho)
    torch.testing.assert_close(equilibrium(one, ux, uy, incompressible=True), equilibrium(one, ux, uy),
                               rtol=0, atol=1e-15)


def test_a_steady_flow_with_the_incompressible_equilibrium_does_not_depend_on_the_mach_number():
    """The symmetric (steady) drag at 10 cells/D, lattice velocity 0.04 against 0.1 (Mach 0.07 against 0.17):
    the compressible equilibrium's drag moves by 0.86%, the incompressible one's by 0.04% (measured)."""
    def drag(equilibrium, u):
        return symmetric_drag(SolverConfig(cells_per_diameter=10, lattice_velocity=u, equilibrium=equilibrium),
                              40.0, compile=True)

    compressible = drag("compressible", 0.1) / drag("compressible", 0.04) - 1.0
    incompressible = drag("incompressible", 0.1) / drag("incompressible", 0.04) - 1.0
    assert compressible > 0.005
    assert abs(incompressible) < 0.001


def test_the_equilibrium_field_is_checked_and_kept_out_of_the_default_keys():
    with pytest.raises(ConfigError, match=r"SolverConfig\.equilibrium: got 'weak'.*'compressible' or 'incompressible'"):
        SolverConfig(equilibrium="weak")
    assert "equilibrium" not in SolverConfig().to_dict()  # the caches of existing configurations keep their names
    inc = SolverConfig(equilibrium="incompressible")
    assert SolverConfig.from_dict(inc.to_dict()) == inc and inc.to_dict()["equilibrium"] == "incompressible"
    # the accuracy lookup knows the default is compressible
    assert measured_errors(SolverConfig(cells_per_diameter=10, lattice_velocity=0.05)) is not None
    unmeasured = SolverConfig(cells_per_diameter=10, lattice_velocity=0.05, equilibrium="incompressible")
    assert measured_errors(unmeasured) is None
    assert "equilibrium='incompressible' (measured: 'compressible')" in nearest_difference(unmeasured)
