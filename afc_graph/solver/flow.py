"""Batched D2Q9 TRT lattice-Boltzmann solver of the jet-controlled cylinder.

The physics is functional: :class:`CylinderFlow` holds the geometry tensors and
``advance(state, command, n_steps) -> (state, record)`` returns new tensors.

Example::

    >>> import torch
    >>> from afc_graph.solver import CylinderFlow, SolverConfig
    >>> flow = CylinderFlow(SolverConfig(cells_per_diameter=8))
    >>> state = flow.initial_state(batch=2)
    >>> state, record = flow.advance(state, torch.zeros(2), n_steps=10)
    >>> record.drag.shape
    torch.Size([2, 10])
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import torch

from .config import SolverConfig
from .geometry import Geometry, build_geometry
from .lattice import CS2, MIRROR_Y, OPPOSITE, VELOCITIES, WEIGHTS, equilibrium, moments

#: Density and lattice-velocity bounds outside which a flow counts as diverged.
DENSITY_RANGE = (0.7, 1.3)
MAX_LATTICE_SPEED = 0.45
#: Allowed values of ``CylinderFlow(compile=...)``.
COMPILE_MODES = (False, True, "inductor", "native")


class SimulationDiverged(RuntimeError):
    """A flow of the batch left the physical range (non-finite or out-of-range state).

    Attributes:
        flow_index: index of the first offending flow in the batch.
        time: its simulated time (t*).
        quantity: what was out of range (``"density"``, ``"velocity"``, ``"force"``).
        value: the offending value.
    """

    def __init__(self, flow_index: int, time: float, quantity: str, value: float, allowed: str):
        self.flow_index, self.time, self.quantity, self.value = flow_index, time, quantity, value
        super().__init__(f"flow {flow_index} diverged at t* = {time:.4f}: {quantity} = {value:.6g} (allowed {allowed})")


@dataclass(frozen=True)
class FlowState:
    """State of a batch of B flows.

    Attributes:
        populations: ``(B, 9, X, Y)`` post-collision lattice populations (their density and
            momentum are those of the flow: the collision conserves both).
        jet_strength: ``(B,)`` applied (smoothed) mass flux Q_1 of the upper jet, U_b D units
            (the lower jet carries ``-Q_1``).
        step: ``(B,)`` int64 solver steps taken since the state's time origin.
    """

    populations: torch.Tensor
    jet_strength: torch.Tensor
    step: torch.Tensor

    @property
    def batch_size(self) -> int:
        return self.populations.shape[0]


@dataclass(frozen=True)
class StepRecord:
    """Per-solver-step history of one ``advance`` call; each field ``(B, n_steps)``."""

    drag: torch.Tensor
    lift: torch.Tensor
    jet_strength: torch.Tensor


class CylinderFlow:
    """Solver for a batch of flows sharing one :class:`SolverConfig`.

    Args:
        config: the physical set-up and resolution.
        device: torch device (default ``"cpu"``).
        dtype: floating dtype of the populations (default float32; float64 for tests).
        compile: compiled step (default False: eager torch). ``"native"``: the C kernel of
            :mod:`~afc_graph.solver.native` (CPU only; one pass per step, ``n_steps`` steps
            per call); ``"inductor"``: :func:`torch.compile` of the step; ``True``: native on
            the CPU, inductor elsewhere. Falls back, with a warning, to inductor and then
            eager mode when a compiler is unavailable. ``backend`` says which one runs.

    Shapes:
        state populations ``(B, 9, X, Y)``; commands and jet strengths ``(B,)``;
        probe pressures ``(B, P)``.
    """

    def __init__(self, config: SolverConfig | None = None, device="cpu", dtype=torch.float32,
                 compile: bool | str = False):
        if compile not in COMPILE_MODES:
            raise ValueError(f"CylinderFlow.compile: got {compile!r}, allowed: False, True, 'inductor', 'native'")
        self.config = config or SolverConfig()
        self.device = torch.device(device)
        self.dtype = dtype
        self.geometry: Geometry = build_geometry(self.config)
        g, cfg = self.geometry, self.config
        self.nx, self.ny = g.nx, g.ny
        as_t = lambda a, dt=dtype: torch.as_tensor(np.asarray(a), dtype=dt, device=self.device)  # noqa: E731
        links = g.links
        self._target = as_t(links.target, torch.long)
        self._source1 = as_t(links.source1, torch.long)
        self._source2 = as_t(links.source2, torch.long)
        self._source3 = as_t(links.source3, torch.long)
        self._weight3 = as_t(links.weight3)
        self._weight1 = as_t(links.weight1)
        self._weight2 = as_t(links.weight2)
        self._wall_term = as_t(links.wall_term)
        self._jet_term = as_t(links.jet_term)
        cyl = links.on_cylinder
        self._cyl = as_t(np.flatnonzero(cyl), torch.long)
        d_of_link = links.target // (g.nx * g.ny)
        c = np.array(VELOCITIES, dtype=float)
        self._cyl_c = as_t(c[d_of_link[cyl]])  # (Lc, 2)
        self._cyl_uj = as_t(links.jet_velocity[cyl])  # (Lc, 2) per unit Q_1
        # Exact jet mass flux: interpolated bounce-back leaks mass where the populations vary along
        # a link (measured +2.0% of Q through each jet at 30 cells/D); the residual of each jet is
        # spread back over its links in proportion to the jet profile.
        masks = np.stack([links.jet_id == 1, links.jet_id == 2], axis=1).astype(float)  # (L, 2)
        weight = np.abs(links.jet_term)[:, None] * masks
        shapes = (weight / np.maximum(weight.sum(0, keepdims=True), 1e-300)).T  # (2, L)
        self._jet_correct = cfg.jet_mass_correction and bool(masks.any())
        self._jet_masks, self._jet_shapes = as_t(masks), as_t(shapes)
        self._solid = as_t(g.solid, torch.bool)
        self._rest = as_t(WEIGHTS).view(9, 1, 1)
        self._opp = list(OPPOSITE)
        nu = cfg.viscosity_lattice * (1.0 + (cfg.sponge_viscosity_factor - 1.0) * g.sponge)
        omega_plus = 1.0 / (3.0 * nu + 0.5)
        tau_minus = np.minimum(cfg.trt_magic / (1.0 / omega_plus - 0.5) + 0.5, cfg.trt_max_tau_minus)
        omega_minus = 1.0 / tau_minus
        self._omega_plus = as_t(omega_plus).view(1, 1, g.nx, 1)
        self._omega_minus = as_t(omega_minus).view(1, 1, g.nx, 1)
        self._build_boundary_tables(as_t, omega_plus, omega_minus)
        # Force scale: C = F / (rho U^2 D / 2); the half domain carries half the drag.
        self._force_scale = (2.0 if cfg.symmetric else 1.0) / (0.5 * cfg.lattice_velocity**2 * g.n)
        tau_s = cfg.jet_time_constant
        self._blend = 1.0 if tau_s == 0 else 1.0 - math.exp(-cfg.dt / tau_s)
        self._step_fn, self._native, self.backend = self._step_eager, None, "eager"
        if compile is True or compile == "native":
            self._native = self._try_native(explicit=compile == "native")
            if self._native is not None:
                self.backend = "native"
        if compile and self._native is None:
            self._step_fn = _try_compile(self._step, self._step_eager)
            self.backend = "inductor"

    def _build_boundary_tables(self, as_t, omega_plus, omega_minus) -> None:
        """Index tables of the boundary nodes: link targets and the outlet column.

        The step streams by *pulling* every population from its upstream node and
        collides in the same pass; at the ``Nb`` boundary nodes, whose incoming
        populations come from links or the outlet condition instead, the pulled
        populations are rebuilt and collided again (a small ``(B, 9, Nb)`` problem)
        and written over the bulk result.
        """
        g = self.geometry
        xy, ny = g.nx * g.ny, g.ny
        links = g.links
        link_node = links.target % xy
        outlet_node = ((g.nx - 1) * ny + np.arange(ny))[~g.solid[-1]]
        nodes = np.union1d(link_node, outlet_node)
        pos = np.searchsorted(nodes, link_node)
        nb = nodes.size
        i, j = nodes // ny, nodes % ny
        src = np.empty((9, nb), dtype=np.int64)
        for d, (cx, cy) in enumerate(VELOCITIES):  # upstream node; wraps only where a link or the outlet overrides
            src[d] = d * xy + ((i - cx) % g.nx) * ny + (j - cy) % ny
        self._bsrc = as_t(src.reshape(-1), torch.long)
        self._bdest = as_t((np.arange(9)[:, None] * xy + nodes[None]).reshape(-1), torch.long)
        self._link_slot = as_t((links.target // xy) * nb + pos, torch.long)
        out_pos = np.searchsorted(nodes, outlet_node)
        self._outlet_nodes = as_t(outlet_node, torch.long)
        self._outlet_slot = [as_t(d * nb + out_pos, torch.long) for d in (3, 6, 7)]
        self._outlet_dest = [as_t(d * xy + outlet_node, torch.long) for d in (3, 6, 7)]
        self._b_omega_plus = as_t(omega_plus[i]).view(1, 1, nb)
        self._b_omega_minus = as_t(omega_minus[i]).view(1, 1, nb)
        solid_nodes = np.flatnonzero(g.solid.reshape(-1))
        self._solid_nodes = as_t(solid_nodes, torch.long)
        self._solid_dest = as_t((np.arange(9)[:, None] * xy + solid_nodes[None]).reshape(-1), torch.long)
        self._solid_value = as_t(np.repeat(np.asarray(WEIGHTS), solid_nodes.size))
        self._pad = ny + 1

    def _try_native(self, explicit: bool):
        """The native stepper, or ``None`` (with a warning if asked for explicitly) where it cannot run."""
        from . import native

        if self.device.type != "cpu":
            if explicit:
                raise ValueError(f"CylinderFlow.compile='native' runs on the CPU only (device {self.device}); "
                                 "use compile=True or 'inductor'")
            return None
        shapes = (self._jet_shapes * self._jet_masks.T).sum(0)  # each link belongs to at most one jet
        tables = dict(
            nx=self.nx, ny=self.ny, omega_plus=self._omega_plus.reshape(-1), omega_minus=self._omega_minus.reshape(-1),
            source1=self._source1, source2=self._source2, source3=self._source3,
            weight1=self._weight1, weight2=self._weight2, weight3=self._weight3, wall_term=self._wall_term,
            jet_term=self._jet_term, jet_id=torch.as_tensor(self.geometry.links.jet_id), jet_shape=shapes,
            jet_correct=int(self._jet_correct), link_slot=self._link_slot, cylinder=self._cyl, cylinder_c=self._cyl_c,
            cylinder_uj=self._cyl_uj, bsrc=self._bsrc, bdest=self._bdest,
            b_omega_plus=self._b_omega_plus.reshape(-1), b_omega_minus=self._b_omega_minus.reshape(-1),
            outlet_node=self._outlet_nodes, outlet_slot=torch.cat(self._outlet_slot), solid_node=self._solid_nodes)
        try:
            return native.NativeStepper(self, tables)
        except native.NativeUnavailable as exc:
            import warnings

            warnings.warn(f"native kernel unavailable ({exc}); using torch.compile", RuntimeWarning, stacklevel=3)
            return None

    # ------------------------------------------------------------------ physics
    def _collide(self, f: torch.Tensor, omega_plus, omega_minus) -> torch.Tensor:
        """TRT collision of pre-collision populations ``f (B, 9, ...)``."""
        rho, ux, uy = moments(f)
        neq = f - equilibrium(rho, ux, uy)
        neq_opp = neq[:, self._opp]
        return f - omega_plus * (0.5 * (neq + neq_opp)) - omega_minus * (0.5 * (neq - neq_opp))

    def _link_values(self, flat: torch.Tensor, q1: torch.Tensor):
        """Wall-ward populations ``g1`` and new incoming populations of every link, each ``(B, L)``."""
        g1 = flat[:, self._source1]
        jet = self._jet_term * q1[:, None]
        value = (self._weight1 * g1 + self._weight2 * flat[:, self._source2]
                 + self._weight3 * flat[:, self._source3] + self._wall_term + jet)
        if self._jet_correct:
            leak = (value - g1 - jet) @ self._jet_masks  # (B, 2) excess mass per jet
            value = value - leak @ self._jet_shapes
        return g1, value

    def jet_mass_flux(self, state: FlowState) -> torch.Tensor:
        """Mass ``(B, 2)`` that the upper and lower jet inject into the fluid in the next step, U_b D units.

        Counted link by link from the populations (incoming minus outgoing), so it includes whatever
        the interpolated bounce-back leaks; compare with ``state.jet_strength`` (upper) and its negative.
        """
        b = state.batch_size
        g1, value = self._link_values(state.populations.reshape(b, -1), state.jet_strength)
        return ((value - g1) @ self._jet_masks) / (self.config.lattice_velocity * self.geometry.n)

    def _pull(self, f: torch.Tensor) -> torch.Tensor:
        """Every population pulled from its upstream node (wrapping where a boundary overrides it)."""
        b, _, nx, ny = f.shape
        xy, pad = nx * ny, self._pad
        padded = torch.nn.functional.pad(f.reshape(b, 9, xy), (pad, pad))
        return torch.stack([padded[:, d, pad - (cx * ny + cy): pad - (cx * ny + cy) + xy]
                            for d, (cx, cy) in enumerate(VELOCITIES)], dim=1).reshape(b, 9, nx, ny)

    def _outlet_values(self, f: torch.Tensor) -> list[torch.Tensor]:
        """Incoming populations 3, 6, 7 of the outlet column: anti-bounce-back at rho = 1, each ``(B, ny_fluid)``."""
        last = f.reshape(f.shape[0], 9, -1)[:, :, self._outlet_nodes]
        _, uxo, uyo = moments(last)
        usq = 1.5 * (uxo * uxo + uyo * uyo)
        out = []
        for d in (3, 6, 7):
            cx, cy = VELOCITIES[d]
            cu = cx * uxo + cy * uyo
            out.append(-last[:, OPPOSITE[d]] + 2.0 * WEIGHTS[d] * (1.0 + 4.5 * cu * cu - usq))
        return out

    def _force(self, g1: torch.Tensor, value: torch.Tensor, q1: torch.Tensor) -> torch.Tensor:
        """Momentum exchange on the cylinder links with the moving-wall correction, ``(B, 2)`` lattice units."""
        gc, vc = g1[:, self._cyl], value[:, self._cyl]
        return -(gc + vc) @ self._cyl_c - (q1[:, None] * (gc - vc)) @ self._cyl_uj

    def _step(self, f: torch.Tensor, q1: torch.Tensor):
        """One stream-boundary-collide step of post-collision populations ``f (B, 9, X, Y)`` (compiled form).

        ``q1 (B,)`` is the applied jet strength. Returns the new post-collision
        populations and the force ``(B, 2)`` on the cylinder (lattice units).
        Compiled, the bulk pull and collision fuse into one pass over memory; the
        boundary nodes are then rebuilt and collided again as a small problem.
        """
        b = f.shape[0]
        flat = f.reshape(b, -1)
        new = self._collide(self._pull(f), self._omega_plus, self._omega_minus)
        local = flat[:, self._bsrc]
        g1, value = self._link_values(flat, q1)
        for slot, incoming in zip(self._outlet_slot, self._outlet_values(f)):
            local = local.index_copy(1, slot, incoming)
        local = local.index_copy(1, self._link_slot, value)  # links last: they win at the outlet corners
        local = self._collide(local.reshape(b, 9, -1), self._b_omega_plus, self._b_omega_minus)
        new_flat = new.reshape(b, -1)
        new_flat[:, self._bdest] = local.reshape(b, -1)
        new_flat[:, self._solid_dest] = self._solid_value  # solid nodes stay at rest
        return new, self._force(g1, value, q1)

    def _step_eager(self, f: torch.Tensor, q1: torch.Tensor):
        """The same step for eager mode: boundary values written into the pulled populations, one collision.

        Eagerly every intermediate is materialised anyway, and this form issues far fewer
        small operations (at 10 cells/D the rebuilt-node form was 1.5x slower per step).
        """
        b = f.shape[0]
        flat = f.reshape(b, -1)
        pulled = self._pull(f)
        into = pulled.reshape(b, -1)
        g1, value = self._link_values(flat, q1)
        for dest, incoming in zip(self._outlet_dest, self._outlet_values(f)):
            into[:, dest] = incoming
        into[:, self._target] = value  # links last: they win at the outlet corners
        new = self._collide(pulled, self._omega_plus, self._omega_minus)
        new.reshape(b, -1)[:, self._solid_dest] = self._solid_value
        return new, self._force(g1, value, q1)

    def applied_strength(self, strength: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        """The jet strength one solver step applies: ``strength`` relaxed toward ``command`` (time constant in t*)."""
        return strength + self._blend * (command - strength)

    def advance(self, state: FlowState, command: torch.Tensor, n_steps: int, check: bool = True):
        """Advance every flow ``n_steps`` solver steps with jet command ``command`` (B,) (Q_1, U_b D units).

        The applied jet strength relaxes toward the command each step with the
        configured time constant. Returns the new state and a :class:`StepRecord`.
        Raises :class:`SimulationDiverged` when a flow leaves the physical range.
        """
        f, q = state.populations, state.jet_strength
        command = torch.as_tensor(command, dtype=self.dtype, device=self.device).reshape(-1).expand(f.shape[0])
        n_steps = int(n_steps)
        if self._native is not None and n_steps > 0:
            f, q, forces, strength = self._native.advance(f, q, command, n_steps, self._blend)
        else:
            # Preallocated records: keeping one small tensor per step alive between the freed
            # population buffers fragments the heap (RSS grew by about a population array per
            # 4 steps in long compiled calls).
            forces = f.new_empty(f.shape[0], n_steps, 2)
            strength = f.new_empty(f.shape[0], n_steps)
            for k in range(n_steps):
                q = self.applied_strength(q, command)
                f, force = self._step_fn(f, q)
                forces[:, k] = force
                strength[:, k] = q
        forces *= self._force_scale
        if self.config.symmetric:
            # The half cylinder's y-force carries the lattice pressure rho c_s^2 on its flat side
            # (C ~ 1.3 / U^2: 1088 at U = 0.035); it is no lift, and the check must not see it.
            forces[..., 1] = 0.0
        new = FlowState(f, q, state.step + n_steps)
        if check:
            self.check(new, forces)
        return new, StepRecord(forces[..., 0], forces[..., 1], strength)

    def check(self, state: FlowState, forces: torch.Tensor | None = None) -> None:
        """Raise :class:`SimulationDiverged` if any flow is non-finite or out of range."""
        rho, ux, uy = moments(state.populations)
        speed = torch.sqrt(ux * ux + uy * uy)
        per_flow = {
            "density": (torch.amin(rho, dim=(1, 2)), torch.amax(rho, dim=(1, 2)), DENSITY_RANGE),
            "velocity": (None, torch.amax(speed, dim=(1, 2)) / self.config.lattice_velocity,
                         (0.0, MAX_LATTICE_SPEED / self.config.lattice_velocity)),
        }
        if forces is not None and forces.numel():
            fmax = forces.abs().amax(dim=(1, 2))
            per_flow["force"] = (None, fmax, (0.0, 1e3))
        for name, (lo, hi, (amin, amax)) in per_flow.items():
            bad = ~torch.isfinite(hi) | (hi > amax)
            if lo is not None:
                bad |= ~torch.isfinite(lo) | (lo < amin)
            if bool(bad.any()):
                i = int(torch.nonzero(bad)[0])
                value = float(hi[i]) if lo is None or not (lo[i] < amin) else float(lo[i])
                raise SimulationDiverged(i, self.time(state)[i].item(), name, value, f"[{amin:g}, {amax:g}]")

    # ------------------------------------------------------------------ states
    def initial_state(self, batch: int = 1, perturb: bool | None = None) -> FlowState:
        """Poiseuille flow at rho = 1, plus (unless symmetric) a small vortex behind the cylinder.

        The vortex (peak speed ``config.perturbation * U_b``, radius 0.25 D, 1 D
        behind the cylinder centre, above the wake axis) breaks the up-down
        symmetry so that shedding saturates within about 30 t*.
        """
        g = self.geometry
        x = torch.arange(g.nx, dtype=torch.float64) + 0.5
        y = torch.arange(g.ny, dtype=torch.float64) + 0.5
        yy = y.expand(g.nx, g.ny)
        xx = x[:, None].expand(g.nx, g.ny)
        ux = torch.as_tensor(g.inflow_velocity(yy.numpy()))
        uy = torch.zeros_like(ux)
        perturb = (not self.config.symmetric) if perturb is None else perturb
        if perturb and self.config.perturbation > 0:
            x0, y0 = g.cylinder_centre[0] + g.n, g.cylinder_centre[1] + 0.25 * g.n
            r0 = 0.25 * g.n
            dx, dy = (xx - x0) / r0, (yy - y0) / r0
            bump = self.config.perturbation * self.config.lattice_velocity * torch.exp(0.5 - 0.5 * (dx * dx + dy * dy))
            ux, uy = ux - dy * bump, uy + dx * bump
        solid = torch.as_tensor(g.solid)
        ux, uy = ux.masked_fill(solid, 0.0), uy.masked_fill(solid, 0.0)
        f = equilibrium(torch.ones_like(ux)[None], ux[None], uy[None]).to(self.device, self.dtype)
        f = f.expand(batch, -1, -1, -1).contiguous()
        zeros = torch.zeros(batch, dtype=self.dtype, device=self.device)
        return FlowState(f, zeros, torch.zeros(batch, dtype=torch.long, device=self.device))

    def time(self, state: FlowState) -> torch.Tensor:
        """Simulated time of each flow (t*, float64, ``(B,)``)."""
        return state.step.to(torch.float64) * self.config.dt

    def mirror(self, state: FlowState) -> FlowState:
        """Reflect every flow about the channel centreline (jet strengths change sign).

        Only defined when the lattice geometry is itself mirror-symmetric
        (``cylinder_offset = 0``, full channel).
        """
        if not self.geometry.mirror_symmetric:
            raise ValueError("CylinderFlow.mirror: the geometry is not mirror-symmetric about the centreline; "
                             "use cylinder_offset = 0 and symmetric = false")
        f = state.populations[:, list(MIRROR_Y)].flip(-1)
        return replace(state, populations=f.contiguous(), jet_strength=-state.jet_strength)

    def macroscopic(self, state: FlowState):
        """Pressure ``p = c_s^2 (rho - 1)`` in ``rho U_b^2`` units and velocity in ``U_b`` units, each ``(B, X, Y)``."""
        rho, ux, uy = moments(state.populations)
        u = self.config.lattice_velocity
        p = CS2 * (rho - 1.0) / u**2
        fluid = ~self._solid
        return p * fluid, ux / u * fluid, uy / u * fluid

    def probe_stencil(self, points) -> "ProbeStencil":
        """Bilinear interpolation stencil for physical points ``(P, 2)`` (x from the inlet, y from the bottom wall)."""
        return ProbeStencil.build(self, points)

    def probe_pressure(self, state: FlowState, stencil: "ProbeStencil") -> torch.Tensor:
        """Pressure at the stencil's probes, ``(B, P)`` in ``rho U_b^2`` units."""
        f = state.populations
        rho = f.sum(1).reshape(f.shape[0], -1)
        u = self.config.lattice_velocity
        return CS2 * ((rho[:, stencil.index] * stencil.weight).sum(-1) - 1.0) / u**2


@dataclass(frozen=True)
class ProbeStencil:
    """Four nodes and weights per probe; weights on solid nodes are dropped and renormalised.

    Shapes: ``index (P, 4)`` flat node indices, ``weight (P, 4)``.
    """

    index: torch.Tensor
    weight: torch.Tensor

    @classmethod
    def build(cls, flow: CylinderFlow, points) -> "ProbeStencil":
        g = flow.geometry
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        height = g.ny / g.n
        lx, ly = pts[:, 0] * g.n - 0.5, pts[:, 1] * g.n - 0.5
        bad = (pts[:, 0] <= 0) | (pts[:, 0] >= g.nx / g.n) | (pts[:, 1] <= 0) | (pts[:, 1] >= height)
        xc, yc = g.cylinder_centre
        bad |= (pts[:, 0] * g.n - xc) ** 2 + (pts[:, 1] * g.n - yc) ** 2 <= g.radius**2
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(f"probe {k} at {tuple(pts[k])} lies outside the fluid "
                             f"(allowed: 0 < x < {g.nx / g.n:g}, 0 < y < {height:g}, outside the cylinder)")
        i0 = np.clip(np.floor(lx).astype(int), 0, g.nx - 2)
        j0 = np.clip(np.floor(ly).astype(int), 0, g.ny - 2)
        tx, ty = np.clip(lx - i0, 0, 1), np.clip(ly - j0, 0, 1)
        ii = np.stack([i0, i0 + 1, i0, i0 + 1], 1)
        jj = np.stack([j0, j0, j0 + 1, j0 + 1], 1)
        w = np.stack([(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty], 1)
        w = w * ~g.solid[ii, jj]
        w = w / w.sum(1, keepdims=True)
        as_t = lambda a, dt: torch.as_tensor(a, dtype=dt, device=flow.device)  # noqa: E731
        return cls(as_t(ii * g.ny + jj, torch.long), as_t(w, flow.dtype))


def _try_compile(fn, eager):
    """``torch.compile(fn)``, falling back to ``eager`` (same results) when compilation is unavailable or fails."""
    import warnings

    try:
        compiled = torch.compile(fn, dynamic=False)
    except Exception as exc:  # pragma: no cover - depends on the toolchain
        warnings.warn(f"torch.compile unavailable ({exc}); using eager mode", RuntimeWarning, stacklevel=3)
        return eager

    state = {"fn": compiled}

    def run(f, q):
        try:
            return state["fn"](f, q)
        except Exception as exc:  # pragma: no cover - depends on the toolchain
            warnings.warn(f"torch.compile failed ({type(exc).__name__}: {exc}); using eager mode",
                          RuntimeWarning, stacklevel=3)
            state["fn"] = eager
            return eager(f, q)

    return run
