"""The solver step in torch, on :class:`~afc_graph.solver.tables.StepTables` (the eager and inductor backends).

Populations are post-collision, ``(B, 9, X, Y)``. One step streams them (pull), applies the
boundary links and the outlet condition, and collides (TRT with a separate relaxation of the
energy moment, see :func:`collide`). ``q1 (B,)`` is the applied jet strength (U_b D units).
"""

from __future__ import annotations

import torch

from .lattice import OPPOSITE, VELOCITIES, WEIGHTS, equilibrium, moments
from .tables import StepTables

_OPP = list(OPPOSITE)
#: Energy and energy-square moments of each direction (Lallemand & Luo 2000): ``-4 + 3 |c_i|^2`` and
#: ``4 - 21 |c_i|^2 / 2 + 9 |c_i|^4 / 2``; orthogonal to each other, to mass, momentum and the shear stress.
ENERGY = (-4.0, -1.0, -1.0, -1.0, -1.0, 2.0, 2.0, 2.0, 2.0)
ENERGY_SQUARE = (4.0, -2.0, -2.0, -2.0, -2.0, 1.0, 1.0, 1.0, 1.0)


def collide(f: torch.Tensor, omega_plus, omega_minus, omega_bulk, incompressible: bool = False) -> torch.Tensor:
    """Collision of pre-collision populations ``f (B, 9, ...)``; rates broadcast against ``(B, 9, ...)``.

    TRT (two relaxation times: ``omega_plus`` for the even part of the non-equilibrium, which sets the
    shear viscosity, ``omega_minus`` for the odd part), with the energy moment ``e`` and the
    energy-square moment ``epsilon`` (:data:`ENERGY`, :data:`ENERGY_SQUARE`) relaxed at ``omega_bulk``
    instead of ``omega_plus``. The energy moment carries the trace of the stress, so ``omega_bulk``
    sets the bulk viscosity alone: it damps sound and leaves the shear stress, mass and momentum as
    they are (``omega_bulk=None``: not computed, for tables whose rates are equal). ``epsilon`` is a
    kinetic (non-hydrodynamic) moment; relaxing it with ``e`` keeps the
    scheme stable where ``omega_plus`` over-relaxes (relaxing ``e`` alone at a tenfold bulk viscosity
    diverged in an empty channel at 20 cells/D). With ``omega_bulk == omega_plus`` this is plain TRT,
    to the bit. Both moment vectors have squared norm 36. ``incompressible``: relax towards the
    incompressible equilibrium (:func:`~afc_graph.solver.lattice.equilibrium`).
    """
    rho, ux, uy = moments(f, incompressible)
    neq = f - equilibrium(rho, ux, uy, incompressible)
    neq_opp = neq[:, _OPP]
    out = f - omega_plus * (0.5 * (neq + neq_opp)) - omega_minus * (0.5 * (neq - neq_opp))
    if omega_bulk is None:
        return out
    # Both moment vectors take one value on the rest direction, one on the axes, one on the diagonals.
    rest, axes, diagonals = neq[:, :1], neq[:, 1:5].sum(1, keepdim=True), neq[:, 5:9].sum(1, keepdim=True)
    rate = (omega_bulk - omega_plus) / 36.0
    de = rate * (-4.0 * rest - axes + 2.0 * diagonals)
    dq = rate * (4.0 * rest - 2.0 * axes + diagonals)
    return out - torch.cat([-4.0 * de + 4.0 * dq, *[-de - 2.0 * dq] * 4, *[2.0 * de + dq] * 4], dim=1)


def column_rates(t: StepTables):
    """The rates of the bulk pass as ``(1, 1, X, 1)`` views (bulk rate ``None`` if equal to the shear one)."""
    wp, wm, wb = (r.view(1, 1, t.nx, 1) for r in (t.omega_plus, t.omega_minus, t.omega_bulk))
    return wp, wm, (wb if t.separate_bulk else None)


def boundary_rates(t: StepTables):
    """The boundary nodes' relaxation rates as ``(1, 1, Nb)`` views (bulk rate ``None`` where it is the shear one)."""
    wp, wm, wb = (r.view(1, 1, -1) for r in (t.b_omega_plus, t.b_omega_minus, t.b_omega_bulk))
    return wp, wm, (wb if t.separate_bulk else None)


def link_values(t: StepTables, flat: torch.Tensor, q1: torch.Tensor):
    """Wall-ward populations ``g1`` and new incoming populations of every link, each ``(B, L)``."""
    g1 = flat[:, t.source1]
    jet = t.jet_term * q1[:, None]
    value = t.weight1 * g1 + t.weight2 * flat[:, t.source2] + t.weight3 * flat[:, t.source3] + t.wall_term + jet
    if t.jet_correct:
        leak = (value - g1 - jet) @ t.jet_masks  # (B, 2) excess mass per jet
        value = value - leak @ t.jet_shapes
    return g1, value


def pull(t: StepTables, f: torch.Tensor) -> torch.Tensor:
    """Every population pulled from its upstream node (wrapping where a boundary overrides it)."""
    b, _, nx, ny = f.shape
    xy, pad = nx * ny, ny + 1
    padded = torch.nn.functional.pad(f.reshape(b, 9, xy), (pad, pad))
    return torch.stack([padded[:, d, pad - (cx * ny + cy): pad - (cx * ny + cy) + xy]
                        for d, (cx, cy) in enumerate(VELOCITIES)], dim=1).reshape(b, 9, nx, ny)


def outlet_values(t: StepTables, f: torch.Tensor) -> list[torch.Tensor]:
    """Incoming populations 3, 6, 7 of the outlet column: anti-bounce-back at rho = 1, each ``(B, No)``."""
    last = f.reshape(f.shape[0], 9, -1)[:, :, t.outlet_node]
    _, uxo, uyo = moments(last, t.incompressible)
    usq = 1.5 * (uxo * uxo + uyo * uyo)
    out = []
    for d in (3, 6, 7):
        cx, cy = VELOCITIES[d]
        cu = cx * uxo + cy * uyo
        out.append(-last[:, OPPOSITE[d]] + 2.0 * WEIGHTS[d] * (1.0 + 4.5 * cu * cu - usq))
    return out


def force(t: StepTables, g1: torch.Tensor, value: torch.Tensor, q1: torch.Tensor) -> torch.Tensor:
    """Momentum exchange on the cylinder links with the moving-wall correction, ``(B, 2)`` lattice units."""
    gc, vc = g1[:, t.cylinder], value[:, t.cylinder]
    return -(gc + vc) @ t.cylinder_c - (q1[:, None] * (gc - vc)) @ t.cylinder_uj


def step_rebuilt(t: StepTables, f: torch.Tensor, q1: torch.Tensor):
    """One step in the form the native kernel and ``torch.compile`` use; returns new populations, force ``(B, 2)``.

    The bulk pull and collision fuse into one pass over memory; the boundary nodes are then
    rebuilt and collided again as a small problem and written over the bulk result.
    """
    b = f.shape[0]
    flat = f.reshape(b, -1)
    new = collide(pull(t, f), *column_rates(t), t.incompressible)
    local = flat[:, t.bsrc]
    g1, value = link_values(t, flat, q1)
    for slot, incoming in zip(t.outlet_slot, outlet_values(t, f)):
        local = local.index_copy(1, slot, incoming)
    local = local.index_copy(1, t.link_slot, value)  # links last: they win at the outlet corners
    local = collide(local.reshape(b, 9, -1), *boundary_rates(t), t.incompressible)
    new_flat = new.reshape(b, -1)
    new_flat[:, t.bdest] = local.reshape(b, -1)
    new_flat[:, t.solid_dest] = t.solid_value  # solid nodes stay at rest
    return new, force(t, g1, value, q1)


def step_eager(t: StepTables, f: torch.Tensor, q1: torch.Tensor):
    """The same step for eager mode: boundary values written into the pulled populations, one collision.

    Eagerly every intermediate is materialised anyway, and this form issues far fewer
    small operations (at 10 cells/D the rebuilt-node form was 1.5x slower per step).
    """
    b = f.shape[0]
    flat = f.reshape(b, -1)
    pulled = pull(t, f)
    into = pulled.reshape(b, -1)
    g1, value = link_values(t, flat, q1)
    for dest, incoming in zip(t.outlet_dest, outlet_values(t, f)):
        into[:, dest] = incoming
    into[:, t.target] = value  # links last: they win at the outlet corners
    new = collide(pulled, *column_rates(t), t.incompressible)
    new.reshape(b, -1)[:, t.solid_dest] = t.solid_value
    return new, force(t, g1, value, q1)
