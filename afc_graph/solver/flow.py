"""Batched D2Q9 lattice-Boltzmann solver of the jet-controlled cylinder (TRT collision with its own bulk relaxation).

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

import contextlib
import math
from dataclasses import dataclass, replace

import numpy as np
import torch

from . import backends, step
from .config import SolverConfig
from .geometry import Geometry, build_geometry
from .lattice import CS2, MIRROR_Y, equilibrium, moments
from .tables import StepTables, build_tables

#: Density and lattice-velocity bounds outside which a flow counts as diverged.
DENSITY_RANGE = (0.7, 1.3)
MAX_LATTICE_SPEED = 0.45
#: Allowed values of ``CylinderFlow(compile=...)``.
COMPILE_MODES = (False, True, "inductor", "native")


class SimulationDiverged(RuntimeError):
    """A flow of the batch left the physical range (non-finite or out-of-range state).

    Attributes:
        flow_index: index of the first offending flow in the batch.
        time: its simulated time (t*) at the first solver step whose state is out of range.
        step: that solver step (counted like ``FlowState.step``).
        quantity: what was out of range (``"density"``, ``"velocity"``, ``"force"``).
        value: the offending value.
        stage: what was running (``"solver"``; callers name theirs: ``"bank generation"``, ``"rollout"``,
            ``"validation"``, see :func:`diverged_stage`).
    """

    def __init__(self, flow_index: int, time: float, quantity: str, value: float, allowed: str,
                 step: int | None = None, stage: str = "solver"):
        self.flow_index, self.time, self.quantity, self.value = flow_index, time, quantity, value
        self.allowed, self.step, self.stage = allowed, step, stage
        at = f" (solver step {step})" if step is not None else ""
        super().__init__(f"{stage}: flow {flow_index} diverged at t* = {time:.4f}{at}: {quantity} = {value:.6g} "
                         f"(allowed {allowed})")

    def __reduce__(self):  # picklable across processes, with every attribute
        return (SimulationDiverged, (self.flow_index, self.time, self.quantity, self.value, self.allowed, self.step,
                                     self.stage))

    def in_stage(self, stage: str) -> "SimulationDiverged":
        """The same divergence, reported as happening during ``stage``."""
        return SimulationDiverged(self.flow_index, self.time, self.quantity, self.value, self.allowed, self.step,
                                  stage)


@contextlib.contextmanager
def diverged_stage(stage: str):
    """Report any :class:`SimulationDiverged` raised inside the block as happening during ``stage``."""
    try:
        yield
    except SimulationDiverged as exc:
        if exc.stage != "solver":
            raise
        raise exc.in_stage(stage) from None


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
            :mod:`~afc_graph.solver.backends.native` (CPU only; one pass per step, ``n_steps`` steps
            per call); ``"inductor"``: :func:`torch.compile` of the step; ``True``: native on
            the CPU, inductor elsewhere. Falls back, with a warning, to inductor and then
            eager mode when a compiler is unavailable. ``backend`` says which one runs.

    Shapes:
        state populations ``(B, 9, X, Y)``; commands and jet strengths ``(B,)``;
        probe pressures ``(B, P)``.
    """

    def __new__(cls, config: SolverConfig | None = None, *args, **kwargs):
        if cls is CylinderFlow and config is not None and config.block_ends:
            from .refined import RefinedFlow  # a refined grid: the same interface over several blocks

            return super().__new__(RefinedFlow)
        return super().__new__(cls)

    def __init__(self, config: SolverConfig | None = None, device="cpu", dtype=torch.float32,
                 compile: bool | str = False):
        _check_compile(compile)
        self.config = config or SolverConfig()
        self.device = torch.device(device)
        self.dtype = dtype
        self.geometry: Geometry = build_geometry(self.config)
        g, cfg = self.geometry, self.config
        self.nx, self.ny = g.nx, g.ny
        #: The step's index and weight tables, shared by every backend.
        self.tables: StepTables = build_tables(g, self.device, dtype)
        self._solid = torch.as_tensor(g.solid, dtype=torch.bool, device=self.device)
        # Force scale: C = F / (rho U^2 D / 2); the half domain carries half the drag.
        self._force_scale = (2.0 if cfg.symmetric else 1.0) / (0.5 * cfg.lattice_velocity**2 * g.n)
        tau_s = cfg.jet_time_constant
        self._blend = 1.0 if tau_s == 0 else 1.0 - math.exp(-cfg.dt / tau_s)
        #: The backend that advances the populations (:mod:`afc_graph.solver.backends`).
        self.stepper: backends.Backend = backends.create(compile, self.tables, self.device, dtype)
        self.backend: str = self.stepper.name

    @property
    def incompressible(self) -> bool:
        """Whether the collision uses the incompressible equilibrium (velocity = momentum density; the
        step tables' flag, which ``build_tables`` sets from ``config.equilibrium``)."""
        return bool(self.tables.incompressible)

    @property
    def population_shape(self) -> tuple[int, ...]:
        """Shape of one flow's populations: ``(9, X, Y)`` (``(S,)`` on a refined grid, see :mod:`.refined`)."""
        return (9, self.nx, self.ny)

    @property
    def cell_updates_per_step(self) -> int:
        """Node updates of one flow in one solver step (on a refined grid, every block's, its sub-steps counted)."""
        return self.nx * self.ny

    @property
    def substeps(self) -> int:
        """Steps of the finest grid (block) per solver step: 1 (``2^k`` on a grid with ``k`` refinement levels)."""
        return 2 ** len(self.config.block_ends)

    def finest(self, state: FlowState) -> torch.Tensor:
        """The populations ``(B, 9, X, Y)`` of the grid (block) that holds the cylinder: ``self.geometry``'s."""
        return state.populations

    def jet_mass_flux(self, state: FlowState) -> torch.Tensor:
        """Mass ``(B, 2)`` that the upper and lower jet inject into the fluid in the next step, U_b D units.

        Counted link by link from the populations (incoming minus outgoing), so it includes whatever
        the interpolated bounce-back leaks; compare with ``state.jet_strength`` (upper) and its negative.
        """
        b = state.batch_size
        g1, value = step.link_values(self.tables, self.finest(state).reshape(b, -1), state.jet_strength)
        return ((value - g1) @ self.tables.jet_masks) / (self.config.lattice_velocity * self.geometry.n)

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
        if n_steps > 0:
            f, q, forces, strength = self.stepper.advance(f, q, command, n_steps, self._blend)
            self._after_steps(f)
        else:
            forces, strength = f.new_empty(f.shape[0], 0, 2), f.new_empty(f.shape[0], 0)
        forces *= self._force_scale
        if self.config.symmetric:
            # The half cylinder's y-force carries the lattice pressure rho c_s^2 on its flat side
            # (C ~ 1.3 / U^2: 1088 at U = 0.035); it is no lift, and the check must not see it.
            forces[..., 1] = 0.0
        new = FlowState(f, q, state.step + n_steps)
        if check:
            try:
                self.check(new, forces)
            except SimulationDiverged as exc:
                raise self._first_bad_step(state, command, n_steps, exc) from None
        return new, StepRecord(forces[..., 0], forces[..., 1], strength)

    def _after_steps(self, populations: torch.Tensor) -> None:
        """Hook on the new populations of an ``advance`` call, before they are checked (a refined grid's ghosts)."""

    def _first_bad_step(self, state: FlowState, command, n_steps: int, found: SimulationDiverged):
        """The divergence located to the first solver step whose state is out of range.

        The state is checked only at the end of a call (a check costs about one step); on failure the
        call is replayed from its start one step at a time (the step is deterministic), checking each,
        which costs about twice the call once. An out-of-range density can come back into range, so
        nothing cheaper (a bisection) finds the first step reliably.
        """
        for _ in range(n_steps):
            state, rec = self.advance(state, command, 1, check=False)
            try:
                self.check(state, torch.stack([rec.drag, rec.lift], dim=-1))
            except SimulationDiverged as exc:
                step = int(state.step[exc.flow_index])
                return SimulationDiverged(exc.flow_index, step * self.config.dt, exc.quantity, exc.value,
                                          exc.allowed, step)
        return found  # pragma: no cover - the replay is deterministic

    def check(self, state: FlowState, forces: torch.Tensor | None = None) -> None:
        """Raise :class:`SimulationDiverged` if any flow is non-finite or out of range."""
        b = state.batch_size
        rho, ux, uy = (m.reshape(b, -1) for m in moments(state.populations, self.incompressible))
        speed = torch.sqrt(ux * ux + uy * uy)
        per_flow = {
            "density": (torch.amin(rho, dim=1), torch.amax(rho, dim=1), DENSITY_RANGE),
            "velocity": (None, torch.amax(speed, dim=1) / self.config.lattice_velocity,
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
        perturb = (not self.config.symmetric) if perturb is None else perturb
        f = initial_populations(self.geometry, perturb).to(self.device, self.dtype)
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
        rho, ux, uy = moments(state.populations, self.incompressible)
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


def _check_compile(compile) -> None:
    if not any(compile is mode or (isinstance(mode, str) and compile == mode) for mode in COMPILE_MODES):
        raise ValueError(f"CylinderFlow.compile: got {compile!r}, allowed: False, True, 'inductor', 'native'")


def initial_populations(g: Geometry, perturb: bool) -> torch.Tensor:
    """Equilibrium populations ``(1, 9, X, Y)`` (float64, CPU) of the start flow on ``g`` (see ``initial_state``).

    A block's cylinder centre is in its own lattice coordinates, so the blocks of a refined grid start
    from the same physical flow.
    """
    config = g.config
    x = torch.arange(g.nx, dtype=torch.float64) + 0.5
    y = torch.arange(g.ny, dtype=torch.float64) + 0.5
    yy = y.expand(g.nx, g.ny)
    xx = x[:, None].expand(g.nx, g.ny)
    ux = torch.as_tensor(g.inflow_velocity(yy.numpy() + g.y_offset * g.n))  # heights above the wall
    uy = torch.zeros_like(ux)
    if perturb and config.perturbation > 0:
        x0, y0 = g.cylinder_centre[0] + g.n, g.cylinder_centre[1] + 0.25 * g.n  # lattice coordinates of g
        r0 = 0.25 * g.n
        dx, dy = (xx - x0) / r0, (yy - y0) / r0
        bump = config.perturbation * config.lattice_velocity * torch.exp(0.5 - 0.5 * (dx * dx + dy * dy))
        ux, uy = ux - dy * bump, uy + dx * bump
    solid = torch.as_tensor(g.solid)
    ux, uy = ux.masked_fill(solid, 0.0), uy.masked_fill(solid, 0.0)
    return equilibrium(torch.ones_like(ux)[None], ux[None], uy[None])


@dataclass(frozen=True)
class ProbeStencil:
    """Four nodes and weights per probe; weights on solid nodes are dropped and renormalised.

    Shapes: ``index (P, 4)`` flat node indices, ``weight (P, 4)``.
    """

    index: torch.Tensor
    weight: torch.Tensor

    @classmethod
    def build(cls, flow: CylinderFlow, points) -> "ProbeStencil":
        index, weight = cls.build_on(flow.geometry, points, (0.0, flow.geometry.nx / flow.geometry.n))
        as_t = lambda a, dt: torch.as_tensor(a, dtype=dt, device=flow.device)  # noqa: E731
        return cls(as_t(index, torch.long), as_t(weight, flow.dtype))

    @staticmethod
    def build_on(g: Geometry, points, x_range) -> tuple[np.ndarray, np.ndarray]:
        """Flat node indices and weights ``(P, 4)`` on ``g`` for physical points inside ``x_range``."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        bottom, top = g.y_offset, g.y_offset + g.ny / g.n
        lx, ly = (pts[:, 0] - g.x_offset) * g.n - 0.5, (pts[:, 1] - g.y_offset) * g.n - 0.5
        bad = (pts[:, 0] <= x_range[0]) | (pts[:, 0] >= x_range[1]) | (pts[:, 1] <= bottom) | (pts[:, 1] >= top)
        xc, yc = g.cylinder_centre
        bad |= ((lx + 0.5 - xc) ** 2 + (ly + 0.5 - yc) ** 2 <= g.radius**2) & bool(g.solid.any())
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(f"probe {k} at {tuple(pts[k])} lies outside the fluid "
                             f"(allowed: {x_range[0]:g} < x < {x_range[1]:g}, {bottom:g} < y < {top:g}, "
                             "outside the cylinder)")
        i0 = np.clip(np.floor(lx).astype(int), 0, g.nx - 2)
        j0 = np.clip(np.floor(ly).astype(int), 0, g.ny - 2)
        tx, ty = np.clip(lx - i0, 0, 1), np.clip(ly - j0, 0, 1)
        ii = np.stack([i0, i0 + 1, i0, i0 + 1], 1)
        jj = np.stack([j0, j0, j0 + 1, j0 + 1], 1)
        w = np.stack([(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty], 1)
        w = w * ~g.solid[ii, jj]
        w = w / w.sum(1, keepdims=True)
        return ii * g.ny + jj, w
