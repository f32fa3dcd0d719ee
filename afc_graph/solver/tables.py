"""The index and weight tables of one solver step, shared by every backend.

:class:`StepTables` holds everything a backend needs to advance the populations of one
:class:`~afc_graph.solver.geometry.Geometry`: relaxation rates, boundary links, the boundary
nodes that are rebuilt after the bulk pass, the outlet column and the solid nodes. The torch
step (:mod:`~afc_graph.solver.step`) reads the tensors directly; the native kernel receives
the fields marked ``native`` in declaration order, which its C struct must list in the same
order (checked when the kernel is loaded).

Flat indices address one flow's ``(9, X, Y)`` block: ``d * X * Y + i * Y + j``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import torch

from .geometry import Geometry
from .lattice import VELOCITIES, WEIGHTS


def _native(doc: str, kind: str = "real"):
    """A field the native kernel receives; ``kind``: ``"n"`` an integer, ``"real"`` or ``"index"`` a tensor."""
    return field(metadata={"native": True, "kind": kind, "doc": doc})


def _torch_only(doc: str, kind: str = "real"):
    return field(metadata={"native": False, "kind": kind, "doc": doc})


@dataclass(frozen=True)
class StepTables:
    """Tables of one step (see the module docstring); every tensor lives on the flow's device.

    Shapes: ``L`` links, ``Lc`` cylinder links, ``Nb`` boundary nodes, ``No`` outlet nodes,
    ``Ns`` solid nodes. Real tensors have the flow's dtype, index tensors are int64.
    """

    nx: int = _native("nodes streamwise", "n")
    ny: int = _native("nodes wall-normal", "n")
    jet_correct: int = _native("1: spread each jet's mass residual back over its links", "n")
    incompressible: int = _native("1: the incompressible equilibrium (SolverConfig.equilibrium)", "n")
    omega_plus: torch.Tensor = _native("(X,) even-moment (shear) relaxation rate per column")
    omega_minus: torch.Tensor = _native("(X,) odd-moment relaxation rate per column")
    omega_bulk: torch.Tensor = _native("(X,) relaxation rate of the energy moment (bulk viscosity) per column")
    idle_lo: torch.Tensor = _native("(X,) first idle row per column (under a finer box; ny: none)", "index")
    idle_hi: torch.Tensor = _native("(X,) end of the idle rows per column (the kernel skips [lo, hi))", "index")
    source1: torch.Tensor = _native("(L,) wall-ward population of each link", "index")
    source2: torch.Tensor = _native("(L,) second interpolation source", "index")
    source3: torch.Tensor = _native("(L,) third interpolation source (quadratic rule)", "index")
    weight1: torch.Tensor = _native("(L,)")
    weight2: torch.Tensor = _native("(L,)")
    weight3: torch.Tensor = _native("(L,)")
    wall_term: torch.Tensor = _native("(L,) moving-wall term (the inlet profile)")
    jet_term: torch.Tensor = _native("(L,) moving-wall term per unit jet flux Q_1")
    jet_id: torch.Tensor = _native("(L,) 0: no jet, 1: upper jet, 2: lower jet", "index")
    jet_shape: torch.Tensor = _native("(L,) share of its jet's mass residual")
    link_slot: torch.Tensor = _native("(L,) slot of each link in the (9, Nb) boundary block", "index")
    cylinder: torch.Tensor = _native("(Lc,) links on the cylinder (momentum exchange)", "index")
    cylinder_c: torch.Tensor = _native("(Lc, 2) lattice velocity of each cylinder link")
    cylinder_uj: torch.Tensor = _native("(Lc, 2) jet wall velocity per unit Q_1")
    bsrc: torch.Tensor = _native("(9 Nb,) pull sources of the boundary nodes", "index")
    bdest: torch.Tensor = _native("(9 Nb,) flat destinations of the boundary nodes", "index")
    b_omega_plus: torch.Tensor = _native("(Nb,) omega_plus at the boundary nodes")
    b_omega_minus: torch.Tensor = _native("(Nb,) omega_minus at the boundary nodes")
    b_omega_bulk: torch.Tensor = _native("(Nb,) omega_bulk at the boundary nodes")
    outlet_node: torch.Tensor = _native("(No,) fluid nodes of the outlet column", "index")
    outlet_slot: torch.Tensor = _native("(3, No) slots of directions 3, 6, 7 in the boundary block", "index")
    solid_node: torch.Tensor = _native("(Ns,) nodes reset to rest: inside the cylinder, idle under a box", "index")
    separate_bulk: int = _torch_only("1: omega_bulk differs from omega_plus (else the torch step skips it)", "n")
    target: torch.Tensor = _torch_only("(L,) flat index each link writes", "index")
    jet_masks: torch.Tensor = _torch_only("(L, 2) membership of each link in the upper and lower jet")
    jet_shapes: torch.Tensor = _torch_only("(2, L) jet_shape split by jet")
    outlet_dest: torch.Tensor = _torch_only("(3, No) flat destinations of directions 3, 6, 7 at the outlet", "index")
    solid_dest: torch.Tensor = _torch_only("(9 Ns,) flat indices of the solid nodes' populations", "index")
    solid_value: torch.Tensor = _torch_only("(9 Ns,) rest populations written there")

    @classmethod
    def native_fields(cls) -> list[dataclasses.Field]:
        """The fields the native kernel receives, in the order of its C struct."""
        return [f for f in dataclasses.fields(cls) if f.metadata["native"]]


def relaxation_rates(geometry: Geometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``omega_plus, omega_minus, omega_bulk`` per column ``(X,)`` (the outlet sponge raises the viscosity).

    ``omega_plus`` sets the shear viscosity ``nu = (1 / omega_plus - 1/2) / 3``; ``omega_minus`` follows
    from the TRT magic parameter; ``omega_bulk`` relaxes the energy moment so that the bulk viscosity is
    ``config.bulk_viscosity_ratio`` times the shear viscosity.
    """
    cfg = geometry.config
    nu = cfg.lattice_velocity * geometry.n / cfg.reynolds  # the grid's own: blocks of a refined grid differ
    nu = nu * (1.0 + (cfg.sponge_viscosity_factor - 1.0) * geometry.sponge)
    omega_plus = 1.0 / (3.0 * nu + 0.5)
    tau_minus = np.minimum(cfg.trt_magic / (1.0 / omega_plus - 0.5) + 0.5, cfg.trt_max_tau_minus)
    omega_bulk = 1.0 / (3.0 * nu * cfg.bulk_viscosity_ratio + 0.5)
    return omega_plus, 1.0 / tau_minus, omega_bulk


def build_tables(geometry: Geometry, device, dtype) -> StepTables:
    """The step tables of ``geometry`` on ``device`` (real tensors in ``dtype``)."""
    g = geometry
    as_t = lambda a, dt=dtype: torch.as_tensor(np.asarray(a), dtype=dt, device=device)  # noqa: E731
    index = lambda a: as_t(a, torch.long)  # noqa: E731
    links = g.links
    xy, ny = g.nx * g.ny, g.ny
    cyl = np.flatnonzero(links.on_cylinder)
    c = np.array(VELOCITIES, dtype=float)
    # Exact jet mass flux: interpolated bounce-back leaks mass where the populations vary along
    # a link (measured +2.0% of Q through each jet at 30 cells/D); the residual of each jet is
    # spread back over its links in proportion to the jet profile.
    masks = np.stack([links.jet_id == 1, links.jet_id == 2], axis=1).astype(float)  # (L, 2)
    weight = np.abs(links.jet_term)[:, None] * masks
    shapes = (weight / np.maximum(weight.sum(0, keepdims=True), 1e-300)).T  # (2, L)
    omega_plus, omega_minus, omega_bulk = relaxation_rates(g)

    # Boundary nodes: the step pulls every population from its upstream node and collides in the
    # same pass; at the nodes whose incoming populations come from links or the outlet condition
    # instead, the pulled populations are rebuilt and collided again (a small (B, 9, Nb) problem)
    # and written over the bulk result.
    link_node = links.target % xy
    if g.block is not None and g.block.ghost_right:  # the last column is a ghost column, filled from the next block
        outlet_node = np.zeros(0, dtype=np.int64)
    else:
        outlet_node = ((g.nx - 1) * ny + np.arange(ny))[~g.solid[-1]]
    nodes = np.union1d(link_node, outlet_node)
    nb = nodes.size
    i, j = nodes // ny, nodes % ny
    src = np.empty((9, nb), dtype=np.int64)
    for d, (cx, cy) in enumerate(VELOCITIES):  # upstream node; wraps only where a link or the outlet overrides
        src[d] = d * xy + ((i - cx) % g.nx) * ny + (j - cy) % ny
    out_pos = np.searchsorted(nodes, outlet_node)
    resting = g.solid if g.idle is None else g.solid | g.idle  # the cylinder's nodes and those under a finer box
    solid_node = np.flatnonzero(resting.reshape(-1))
    idle_lo, idle_hi = np.full(g.nx, g.ny), np.full(g.nx, g.ny)
    if g.idle is not None:  # one run of rows per column (the box is a rectangle)
        for x in np.flatnonzero(g.idle.any(1)):
            rows = np.flatnonzero(g.idle[x])
            idle_lo[x], idle_hi[x] = rows[0], rows[-1] + 1
            assert rows.size == idle_hi[x] - idle_lo[x]
    return StepTables(
        nx=g.nx, ny=g.ny, jet_correct=int(g.config.jet_mass_correction and bool(masks.any())),
        incompressible=int(g.config.equilibrium == "incompressible"),
        omega_plus=as_t(omega_plus), omega_minus=as_t(omega_minus), omega_bulk=as_t(omega_bulk),
        idle_lo=index(idle_lo), idle_hi=index(idle_hi),
        source1=index(links.source1), source2=index(links.source2), source3=index(links.source3),
        weight1=as_t(links.weight1), weight2=as_t(links.weight2), weight3=as_t(links.weight3),
        wall_term=as_t(links.wall_term), jet_term=as_t(links.jet_term), jet_id=index(links.jet_id),
        jet_shape=as_t((shapes * masks.T).sum(0)),  # each link belongs to at most one jet
        link_slot=index((links.target // xy) * nb + np.searchsorted(nodes, link_node)),
        cylinder=index(cyl), cylinder_c=as_t(c[(links.target // xy)[cyl]]), cylinder_uj=as_t(links.jet_velocity[cyl]),
        bsrc=index(src.reshape(-1)), bdest=index((np.arange(9)[:, None] * xy + nodes[None]).reshape(-1)),
        b_omega_plus=as_t(omega_plus[i]), b_omega_minus=as_t(omega_minus[i]), b_omega_bulk=as_t(omega_bulk[i]),
        outlet_node=index(outlet_node), outlet_slot=index(np.array([d * nb + out_pos for d in (3, 6, 7)])),
        solid_node=index(solid_node), separate_bulk=int(not np.array_equal(omega_bulk, omega_plus)),
        target=index(links.target), jet_masks=as_t(masks), jet_shapes=as_t(shapes),
        outlet_dest=index(np.array([d * xy + outlet_node for d in (3, 6, 7)])),
        solid_dest=index((np.arange(9)[:, None] * xy + solid_node[None]).reshape(-1)),
        solid_value=as_t(np.repeat(np.asarray(WEIGHTS), solid_node.size)),
    )
