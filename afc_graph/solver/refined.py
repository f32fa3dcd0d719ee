"""The cylinder flow on a statically refined grid: blocks, each twice as fine as the next.

The blocks are full-height strips, finer upstream, or (``SolverConfig.refinement_box``) the finest is a box
around the cylinder inside the next (:mod:`~afc_graph.solver.box`).

``CylinderFlow(config)`` builds a :class:`RefinedFlow` when ``config.refinement_ends`` is set. It has
the interface of :class:`~afc_graph.solver.flow.CylinderFlow`; what differs:

* ``state.populations`` is ``(B, S)``: each flow's blocks' ``(9, X_l, Y_l)`` arrays, finest first,
  flattened one after the other (``S = 9 sum X_l Y_l``). Use :meth:`RefinedFlow.block_populations`
  for the arrays, ``macroscopic`` for fields on one grid.
* one solver step (``config.dt``, the record's sampling) is one step of the coarsest block, that is
  ``2^k`` steps of the finest block; the forces recorded are their mean over those steps and the jet
  strength the last one applied.
* every block is advanced by the backend chosen with ``compile`` (the native kernel runs each
  block's step); the interfaces (:mod:`~afc_graph.solver.interface`) are torch operations on the
  ghost columns.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import torch

from . import backends
from .box import BoxInterface
from .config import SolverConfig
from .flow import CylinderFlow, FlowState, ProbeStencil, _check_compile, initial_populations
from .geometry import Block, Geometry, blocks, build_geometry
from .interface import Interface
from .lattice import CS2, MIRROR_Y, moments
from .tables import build_tables


class RefinedFlow(CylinderFlow):
    """A :class:`CylinderFlow` on the blocks of ``config.refinement_ends`` (see the module docstring).

    Attributes:
        blocks, geometries: the blocks and their geometries, finest first; ``geometry`` is the finest
            (it holds the cylinder and the jets).
        interfaces: the couplings between neighbouring blocks (a :class:`~afc_graph.solver.box.BoxInterface`
            between a box and the block around it).
    """

    def __init__(self, config: SolverConfig | None = None, device="cpu", dtype=torch.float32,
                 compile: bool | str = False):
        _check_compile(compile)
        self.config = config
        self.device = torch.device(device)
        self.dtype = dtype
        self.blocks: list[Block] = blocks(config)
        self.geometries: list[Geometry] = [build_geometry(config, b) for b in self.blocks]
        self.geometry = g = self.geometries[0]
        self.nx, self.ny = g.nx, g.ny
        self.block_tables = [build_tables(geo, self.device, dtype) for geo in self.geometries]
        self.tables = self.block_tables[0]
        self._solid = torch.as_tensor(g.solid, dtype=torch.bool, device=self.device)
        self._force_scale = (2.0 if config.symmetric else 1.0) / (0.5 * config.lattice_velocity**2 * g.n)
        tau_s = config.jet_time_constant
        fine_dt = config.lattice_velocity / g.n
        #: blend per step of the finest block (where the jets are)
        self._blend = 1.0 if tau_s == 0 else 1.0 - math.exp(-fine_dt / tau_s)
        self.interfaces = [(BoxInterface if b.block.hole else Interface)(a, b, self.device, dtype)
                           for a, b in zip(self.geometries, self.geometries[1:])]
        self._block_steppers = [backends.create(compile, t, self.device, dtype) for t in self.block_tables]
        self.backend: str = self._block_steppers[0].name
        self._sizes = [geo.nx * geo.ny for geo in self.geometries]  # nodes per block
        self._offsets = np.concatenate([[0], np.cumsum(self._sizes)]).tolist()  # node offsets of the blocks
        if all(s.name == "native" for s in self._block_steppers):  # the whole step in the kernel
            from .backends.native import NativeBlocks

            self.stepper = NativeBlocks(self._block_steppers, [i.native_tables() for i in self.interfaces],
                                        [9 * a for a in self._offsets[:-1]], 9 * self._offsets[-1], dtype)
        else:
            self.stepper = _Blocks(self)

    # ------------------------------------------------------------------ layout
    @property
    def population_shape(self) -> tuple[int, ...]:
        return (9 * self._offsets[-1],)

    @property
    def cell_updates_per_step(self) -> int:
        k = len(self.blocks) - 1
        return sum(size * 2 ** (k - lv) for lv, size in enumerate(self._sizes))

    def block_populations(self, state: FlowState) -> list[torch.Tensor]:
        """The blocks' populations ``(B, 9, X_l, Y_l)``, finest first (views of ``state.populations``)."""
        f = state.populations
        return [f[:, 9 * a:9 * (a + n)].unflatten(1, (9, geo.nx, geo.ny))
                for a, n, geo in zip(self._offsets, self._sizes, self.geometries)]

    def _join(self, parts: list[torch.Tensor]) -> torch.Tensor:
        return torch.cat([p.flatten(1) for p in parts], dim=1)

    def _density(self, state: FlowState) -> torch.Tensor:
        """Density ``(B, M)`` of every node of every block (ghost columns included), in block order."""
        return torch.cat([p.sum(1).flatten(1) for p in self.block_populations(state)], dim=1)

    def check(self, state: FlowState, forces: torch.Tensor | None = None) -> None:
        """Raise :class:`SimulationDiverged` if any flow is non-finite or out of range in any block."""
        parts = self.block_populations(state)
        nodes = torch.cat([p.flatten(2) for p in parts], dim=2)  # (B, 9, M)
        super().check(FlowState(nodes, state.jet_strength, state.step), forces)

    def finest(self, state: FlowState) -> torch.Tensor:
        return self.block_populations(state)[0].contiguous()

    def _after_steps(self, populations: torch.Tensor) -> None:
        """The ghost columns set to plausible states (in place, for probes, plots and the check): see
        :meth:`Interface.refresh`."""
        parts = self.block_populations(FlowState(populations, populations, populations))
        for iface, (fine, coarse) in zip(self.interfaces, zip(parts, parts[1:])):
            iface.refresh(fine, coarse)

    # ------------------------------------------------------------------ states
    def initial_state(self, batch: int = 1, perturb: bool | None = None) -> FlowState:
        perturb = (not self.config.symmetric) if perturb is None else perturb
        parts = [initial_populations(geo, perturb).to(self.device, self.dtype) for geo in self.geometries]
        for iface, (fine, coarse) in zip(self.interfaces, zip(parts, parts[1:])):
            iface.refresh(fine, coarse)  # the ghost columns from the neighbours
        f = self._join(parts).expand(batch, -1).contiguous()
        zeros = torch.zeros(batch, dtype=self.dtype, device=self.device)
        return FlowState(f, zeros, torch.zeros(batch, dtype=torch.long, device=self.device))

    def mirror(self, state: FlowState) -> FlowState:
        if not self.geometry.mirror_symmetric:
            return super().mirror(state)  # raises the error
        parts = [p[:, list(MIRROR_Y)].flip(-1) for p in self.block_populations(state)]
        return replace(state, populations=self._join(parts).contiguous(), jet_strength=-state.jet_strength)

    def macroscopic(self, state: FlowState):
        """Pressure and velocity on the finest block's resolution over the whole channel, each ``(B, X, Y)``.

        Coarser blocks are interpolated bilinearly onto it, block by block (each coarse node covers
        ``2^l x 2^l`` fine nodes; nodes nearer a block's edge than the first coarse node take its value), so
        that derived fields such as the vorticity show no staircase; a box is written over the block that
        holds it. Ghost columns and rows are left out, so ``X = config.length * cells_per_diameter``.
        """
        parts, fields = self.block_populations(state), []
        boxed = self.blocks[0].is_box
        for lv, (f, blk) in enumerate(zip(parts, self.blocks)):
            if lv == 0 and boxed:
                continue
            f = f[:, :, int(blk.ghost_left):f.shape[2] - int(blk.ghost_right)]
            fields.append(self._fields(f, lv))
        full = [torch.cat([fl[k] for fl in fields], dim=1) for k in range(3)]
        if boxed:
            n, box = self.geometry.n, self.blocks[0]
            i0, j0 = round(box.start * n), round(box.bottom * n)
            inner = self._fields(parts[0][:, :, 1:-1, 1:-1], 0)
            for k in range(3):
                full[k][:, i0:i0 + inner[k].shape[1], j0:j0 + inner[k].shape[2]] = inner[k]
        return tuple(full)

    def _fields(self, f: torch.Tensor, lv: int) -> list[torch.Tensor]:
        """Pressure and velocity (U_b units) of block ``lv``'s nodes ``f``, upsampled to the finest resolution."""
        u = self.config.lattice_velocity
        rho, ux, uy = moments(f, self.incompressible)
        p = CS2 * (rho - 1.0) / u**2
        if lv == 0:
            g = self.geometry
            inner = self._solid[int(g.block.is_box):, int(g.block.is_box):]
            fluid = ~inner[: f.shape[2], : f.shape[3]]
            p, ux, uy = p * fluid, ux * fluid, uy * fluid
        return [_upsample(q, 2**lv) / (1 if k == 0 else u) for k, q in enumerate((p, ux, uy))]

    # ------------------------------------------------------------------ probes
    def probe_stencil(self, points) -> ProbeStencil:
        """Bilinear stencils on whichever block holds each point (indices into the flat ``(M,)`` nodes)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        index, weight = np.zeros((len(pts), 4), dtype=np.int64), np.zeros((len(pts), 4))
        for k, point in enumerate(pts):
            lv = self._block_of(point)
            sub = ProbeStencil.build_on(self.geometries[lv], point[None], (0.0, self.config.length))
            index[k] = sub[0][0] + self._offsets[lv]
            weight[k] = sub[1][0]
        as_t = lambda a, dt: torch.as_tensor(a, dtype=dt, device=self.device)  # noqa: E731
        return ProbeStencil(as_t(index, torch.long), as_t(weight, self.dtype))

    def _block_of(self, point) -> int:
        """The level of the block whose own cells hold ``point`` (the box first)."""
        first = self.blocks[0]
        if first.is_box and first.start < point[0] < first.end and first.bottom < point[1] < first.top:
            return 0
        strips = int(first.is_box)  # outside the box: the strips, by x
        return next((i for i, b in enumerate(self.blocks) if i >= strips and point[0] < b.end), len(self.blocks) - 1)

    def probe_pressure(self, state: FlowState, stencil: ProbeStencil) -> torch.Tensor:
        rho = self._density(state)
        u = self.config.lattice_velocity
        return CS2 * ((rho[:, stencil.index] * stencil.weight).sum(-1) - 1.0) / u**2


class _Blocks(backends.Backend):
    """Advances every block of a :class:`RefinedFlow` (the ``stepper`` its ``advance`` calls)."""

    name = "blocks"

    def __init__(self, flow: RefinedFlow):
        self.flow = flow
        self.device, self.dtype = flow.device, flow.dtype

    def advance(self, populations, strength, command, n_steps, blend):
        flow = self.flow
        b = populations.shape[0]
        parts = [p.clone(memory_format=torch.contiguous_format)
                 for p in flow.block_populations(FlowState(populations, strength, strength))]
        self._spare = [torch.empty_like(p) for p in parts]  # each block's result buffer (ping-pong)
        top = len(parts) - 1
        per = 2**top
        forces, strengths = [], []
        q = strength
        idle = populations.new_zeros(b)
        for _ in range(n_steps):
            q = self._step(top, parts, q, command, blend, forces, strengths, idle)
        force = torch.stack(forces, dim=1).unflatten(1, (n_steps, per)).mean(2)
        applied = torch.stack(strengths, dim=1)[:, per - 1::per]
        return flow._join(parts), q, force, applied

    def _step(self, lv, parts, q, command, blend, forces, strengths, idle):
        """One step of block ``lv`` and the ``2^lv`` steps of the finer blocks that go with it."""
        flow = self.flow
        if lv > 0:
            iface = flow.interfaces[lv - 1]
            ghosts = iface.to_fine(parts[lv])
            sent = []
            for sub in range(2):
                iface.fill_fine(parts[lv - 1], ghosts[sub], sub)
                sent.append(iface.leaving_fine(parts[lv - 1], sub))
                q = self._step(lv - 1, parts, q, command, blend, forces, strengths, idle)
            iface.fill_coarse(parts[lv], sent)
        stepper = flow._block_steppers[lv]
        before = parts[lv]
        if lv == 0:
            parts[0], q, force, applied = stepper.advance(before, q, command, 1, blend, out=self._spare[0])
            forces.append(force[:, 0])
            strengths.append(applied[:, 0])
        else:
            parts[lv] = stepper.advance(before, idle, idle, 1, 0.0, out=self._spare[lv])[0]
        if parts[lv] is self._spare[lv]:
            self._spare[lv] = before  # read by nobody any more: the next step's buffer
        return q


def _upsample(field: torch.Tensor, factor: int) -> torch.Tensor:
    """``(B, X, Y)`` node values to ``(B, factor X, factor Y)``: bilinear between node centres, held at the edges."""
    if factor == 1:
        return field
    return torch.nn.functional.interpolate(field[:, None], scale_factor=factor, mode="bilinear",
                                           align_corners=False)[:, 0]
