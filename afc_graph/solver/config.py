"""Solver configuration: the physical set-up (docs/solver.md) and its discretisation."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

#: Resolution and lattice velocity of the default configuration: the one docs/validation.md
#: checks against the accuracy bar (the symmetric drag needs both: +1.7% at 30 cells/D and
#: U = 0.05, +0.92% at 40 cells/D and U = 0.04, +0.78% at 40 cells/D and U = 0.03).
DEFAULT_CELLS_PER_DIAMETER = 40
DEFAULT_LATTICE_VELOCITY = 0.03
#: Bulk viscosity relative to the shear viscosity. TRT alone has 1, and sound then rings in the channel
#: (a transverse standing wave at c_s / H: rms 0.0064 of C_D above three shedding frequencies at 40
#: cells/D); 10 damps it to 0.0008 and moves <C_D>, St and the symmetric drag by less than 0.05%
#: (docs/validation.md, "Sound").
DEFAULT_BULK_VISCOSITY_RATIO = 10.0
#: Most refinement levels a configuration may have, and the least length of the finest block behind
#: the cylinder centre (D).
MAX_REFINEMENT_LEVELS = 3
MIN_FINE_WAKE = 1.5
#: Interpolated bounce-back schemes for the cylinder.
INTERPOLATIONS = ("linear", "quadratic", "central", "unified")
#: Equilibria of the collision (docs/solver.md, "Equilibrium").
EQUILIBRIA = ("compressible", "incompressible")


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


def _check(cond: bool, field: str, allowed: str, value) -> None:
    if not cond:
        raise ConfigError(f"SolverConfig.{field}: got {value!r}, allowed: {allowed}")


@dataclass(frozen=True)
class SolverConfig:
    """Jet-controlled cylinder in a channel, nondimensional (D = 1, U_b = 1, rho = 1).

    Args:
        cells_per_diameter: lattice cells across the cylinder diameter (default
            ``DEFAULT_CELLS_PER_DIAMETER``; 10-20 for fast work).
        reynolds: ``Re = U_b D / nu`` (default 100).
        lattice_velocity: mean inflow velocity in lattice units; sets the Mach
            number ``Ma = lattice_velocity * sqrt(3)`` and the time step
            ``dt = lattice_velocity / cells_per_diameter`` (default
            ``DEFAULT_LATTICE_VELOCITY``; the scenarios' coarse grids use 0.05: at 10
            cells/D, 0.1 was seen to go unstable while 0.05 ran).
        length: channel length (default 22).
        height: channel height (default 4.1).
        cylinder_x: cylinder centre distance from the inlet (default 2).
        cylinder_offset: distance of the cylinder centre *below* the channel
            centreline (default 0.05, which triggers shedding; 0 gives an exactly
            mirror-symmetric problem).
        symmetric: the no-shedding reference case: cylinder on the centreline,
            lower half of the channel with a symmetry plane (``cylinder_offset``
            is ignored).
        jet_width_deg: angular width of each jet (default 10).
        jet_mass_correction: make the mass each jet injects per step exactly its command: the
            interpolated bounce-back leaks mass where populations vary along a link (+2.0% of Q through
            each jet at 30 cells/D, +1.6% at 20), so each jet's residual is spread back over its links
            in proportion to the jet profile (default True; False reproduces the plain scheme).
        jet_time_constant: time constant, in t* units, of the exponential
            smoothing of the applied jet strength toward the command (default 0.05).
        sponge_length: length of the absorbing zone in front of the outlet (default 2).
        sponge_viscosity_factor: viscosity at the outlet relative to the physical one
            (default 8, ramped quadratically over the sponge).
        trt_magic: TRT magic parameter Lambda (default 3/16, walls exactly half-way).
        trt_max_tau_minus: upper bound on the odd-moment relaxation time; where
            ``trt_magic`` would exceed it (tau close to 1/2), Lambda is lowered to
            meet it (default 2: at 10 cells/D, Lambda = 3/16 went unstable at the inlet).
        bulk_viscosity_ratio: bulk viscosity relative to the shear viscosity, set by relaxing the
            energy moment at its own rate (TRT alone has ratio 1). It acts only where the flow is
            compressed, so it damps sound (the acoustic modes of the channel that make the forces
            ring) and leaves the nearly incompressible flow alone (default
            ``DEFAULT_BULK_VISCOSITY_RATIO``; 1 reproduces plain TRT to the bit).
        cylinder_interpolation: interpolated bounce-back on the cylinder: ``"linear"`` or
            ``"quadratic"`` (Bouzidi, Firdaouss & Lallemand 2001), ``"central"`` (the central linear
            interpolation of Ginzburg & d'Humieres 2003) or ``"unified"`` (Yu, Mei & Shyy 2003); default
            ``"linear"`` (docs/refinement.md compares them).
        equilibrium: ``"compressible"`` (default): the standard equilibrium, ``rho`` times a polynomial in
            the velocity ``u = j / rho``; ``"incompressible"``: He & Luo's (1997) equilibrium, linear in
            ``rho`` with ``u = j`` (the reference density is 1), which removes the density's part in the
            momentum flux, so that a steady flow no longer depends on the Mach number (docs/solver.md).
        cylinder: False gives an empty channel (Poiseuille verification; no jets).
        refinement_ends: static grid refinement (docs/refinement.md): the streamwise end, in D from the
            inlet, of each refined level, finest first (default ``()``: one uniform grid). With ``k`` ends
            the channel is ``k + 1`` full-height blocks: ``[0, e_1]`` at ``cells_per_diameter`` (it holds
            the cylinder and the jets), ``[e_1, e_2]`` at half that, ..., ``[e_k, length]`` at
            ``cells_per_diameter / 2^k``; each coarser block takes one step per two steps of its finer
            neighbour (acoustic scaling), and ``dt`` is the coarsest block's step. Levels whose block would
            not have whole rows across the channel are dropped (``block_ends``).
        refinement_box: the finest block as a box instead of a full-height strip (docs/refinement.md):
            ``[x_start, half_height]`` (D): it covers ``x_start <= x <= refinement_ends[0]`` and the band
            within ``half_height`` of the channel centreline, inside the next block, which then starts at the
            inlet and is coupled to the box across all four sides (default ``()``: the strip). The symmetric
            half channel keeps the strip (its box would have to end on the symmetry plane).
        perturbation: amplitude, relative to ``U_b``, of the vortex-pair perturbation
            added to the initial Poiseuille flow behind the cylinder to trigger
            shedding quickly (default 0.1; 0 disables it).
    """

    cells_per_diameter: int = DEFAULT_CELLS_PER_DIAMETER
    reynolds: float = 100.0
    lattice_velocity: float = DEFAULT_LATTICE_VELOCITY
    length: float = 22.0
    height: float = 4.1
    cylinder_x: float = 2.0
    cylinder_offset: float = 0.05
    symmetric: bool = False
    cylinder: bool = True
    jet_width_deg: float = 10.0
    jet_time_constant: float = 0.05
    jet_mass_correction: bool = True
    sponge_length: float = 2.0
    sponge_viscosity_factor: float = 8.0
    trt_magic: float = 3.0 / 16.0
    trt_max_tau_minus: float = 2.0
    bulk_viscosity_ratio: float = DEFAULT_BULK_VISCOSITY_RATIO
    cylinder_interpolation: str = "linear"
    equilibrium: str = "compressible"
    perturbation: float = 0.1
    refinement_ends: tuple = ()
    refinement_box: tuple = ()

    def __post_init__(self) -> None:
        n = self.cells_per_diameter
        _check(isinstance(n, int) and not isinstance(n, bool) and 4 <= n <= 400,
               "cells_per_diameter", "an integer in [4, 400]", n)
        _check(_real(self.reynolds) and 1.0 <= self.reynolds <= 1000.0, "reynolds", "a number in [1, 1000]",
               self.reynolds)
        _check(_real(self.lattice_velocity) and 0.0 < self.lattice_velocity <= 0.15,
               "lattice_velocity", "a number in (0, 0.15] (Mach number below 0.26)", self.lattice_velocity)
        _check(_real(self.height) and self.height > 1.5, "height", "a number > 1.5", self.height)
        _check(_real(self.cylinder_x) and self.cylinder_x >= 1.0, "cylinder_x", "a number >= 1", self.cylinder_x)
        _check(_real(self.cylinder_offset) and abs(self.cylinder_offset) <= self.height / 2 - 0.75,
               "cylinder_offset", f"a number with |offset| <= {self.height / 2 - 0.75:.3f}", self.cylinder_offset)
        _check(isinstance(self.symmetric, bool), "symmetric", "true or false", self.symmetric)
        _check(isinstance(self.cylinder, bool), "cylinder", "true or false", self.cylinder)
        _check(isinstance(self.jet_mass_correction, bool), "jet_mass_correction", "true or false",
               self.jet_mass_correction)
        _check(_real(self.jet_width_deg) and 1.0 <= self.jet_width_deg <= 60.0,
               "jet_width_deg", "a number in [1, 60]", self.jet_width_deg)
        _check(_real(self.jet_time_constant) and self.jet_time_constant >= 0.0,
               "jet_time_constant", "a number >= 0 (0: no smoothing)", self.jet_time_constant)
        _check(_real(self.sponge_length) and self.sponge_length >= 0.0, "sponge_length", "a number >= 0",
               self.sponge_length)
        _check(_real(self.length) and self.length >= self.cylinder_x + 4.0 + self.sponge_length,
               "length", "a number >= cylinder_x + 4 + sponge_length", self.length)
        _check(_real(self.sponge_viscosity_factor) and self.sponge_viscosity_factor >= 1.0,
               "sponge_viscosity_factor", "a number >= 1", self.sponge_viscosity_factor)
        _check(_real(self.trt_magic) and 0.0 < self.trt_magic <= 1.0, "trt_magic", "a number in (0, 1]", self.trt_magic)
        _check(_real(self.trt_max_tau_minus) and self.trt_max_tau_minus > 0.5, "trt_max_tau_minus", "a number > 0.5",
               self.trt_max_tau_minus)
        _check(_real(self.bulk_viscosity_ratio) and 0.1 <= self.bulk_viscosity_ratio <= 1000.0,
               "bulk_viscosity_ratio", "a number in [0.1, 1000]", self.bulk_viscosity_ratio)
        _check(self.cylinder_interpolation in INTERPOLATIONS, "cylinder_interpolation",
               " or ".join(repr(k) for k in INTERPOLATIONS), self.cylinder_interpolation)
        _check(self.equilibrium in EQUILIBRIA, "equilibrium", " or ".join(repr(k) for k in EQUILIBRIA),
               self.equilibrium)
        _check(_real(self.perturbation) and 0.0 <= self.perturbation <= 0.5, "perturbation", "a number in [0, 0.5]",
               self.perturbation)
        self._check_refinement()
        self._check_box()
        tau = 3.0 * self.viscosity_lattice + 0.5
        _check(tau > 0.5005, "lattice_velocity",
               f"a value giving relaxation time tau > 0.5005 (got tau = {tau:.5f}; raise it or the resolution)",
               self.lattice_velocity)

    def _as_tuple(self, name: str):
        """Field ``name``, stored as a tuple where it was given as a list (TOML and JSON give lists)."""
        value = getattr(self, name)
        if isinstance(value, list):
            object.__setattr__(self, name, value := tuple(value))
        return value

    def _check_refinement(self) -> None:
        ends = self._as_tuple("refinement_ends")
        allowed = (f"a list of at most {MAX_REFINEMENT_LEVELS} increasing positions (D from the inlet), the first "
                   f">= cylinder_x + {MIN_FINE_WAKE:g}, the last <= length - sponge_length - 1, each on a cell face of "
                   "the coarser block")
        _check(isinstance(ends, tuple) and len(ends) <= MAX_REFINEMENT_LEVELS and all(_real(e) for e in ends),
               "refinement_ends", allowed, ends)
        if not ends:
            return
        k = len(ends)
        _check(self.cells_per_diameter % 2**k == 0 and self.cells_per_diameter // 2**k >= 4,
               "cells_per_diameter", f"a multiple of 2^{k} = {2**k} giving at least 4 cells/D on the coarsest block "
               f"(refinement_ends has {k} levels)", self.cells_per_diameter)
        ok = ends[0] >= self.cylinder_x + MIN_FINE_WAKE and ends[-1] <= self.length - self.sponge_length - 1.0
        ok &= all(b > a for a, b in zip(ends, ends[1:]))
        for level, end in enumerate(ends):  # the end of block `level` is a face of block `level + 1`
            cells = end * self.cells_per_diameter / 2 ** (level + 1)
            ok &= abs(cells - round(cells)) < 1e-9
        _check(ok, "refinement_ends", allowed, ends)

    def _check_box(self) -> None:
        box = self._as_tuple("refinement_box")
        if box == ():
            return
        n1 = self.cells_per_diameter // 2  # the box's faces are faces of the next block's cells
        margin = 2.0 / n1
        allowed = (f"[] or [x_start, half_height] with {margin:g} <= x_start <= cylinder_x - 1, "
                   f"half_height >= |cylinder_offset| + 1 and <= height / 2 - {margin:g}, both on cell faces of the "
                   f"{n1} cells/D block (refinement_ends must be set)")
        ok = (isinstance(box, tuple) and len(box) == 2 and all(_real(v) for v in box)
              and bool(self.refinement_ends))
        if ok:
            x0, h = box
            ok = margin <= x0 <= self.cylinder_x - 1.0 and abs(self.cylinder_offset) + 1.0 <= h
            ok &= h <= self.height / 2 - margin
            for v in (x0, self.height / 2 - h):
                ok &= abs(v * n1 - round(v * n1)) < 1e-9
        _check(ok, "refinement_box", allowed, box)

    @property
    def block_ends(self) -> tuple:
        """The refinement levels the grid uses: ``refinement_ends``, less the coarsest levels whose blocks would
        not have whole rows across the channel (``height * n`` cells; ``height * n / 2`` in the symmetric half
        channel). Such a block would change the channel height; the level above it then reaches the outlet.
        Example: 40 cells/D with ends ``[3.5, 7]`` has blocks of 40, 20 and 10 cells/D (41 rows), but its
        symmetric twin only 40 and 20 (2.05 * 10 = 20.5 rows would not do)."""
        ends = self.refinement_ends
        h = self.height / 2 if self.symmetric else self.height
        for k in range(len(ends), -1, -1):
            rows = h * self.cells_per_diameter / 2**k
            if abs(rows - round(rows)) < 1e-9:
                return ends[:k]
        return ends  # no level has whole rows: the coarsest rounds them, as a uniform grid does

    @property
    def box(self) -> tuple:
        """The finest block's box ``(x_start, x_end, y_bottom, y_top)`` in D, or ``()`` where it is a strip
        (no ``refinement_box``, a uniform grid, or the symmetric half channel)."""
        if not self.refinement_box or not self.block_ends or self.symmetric:
            return ()
        x0, h = self.refinement_box
        return (x0, self.block_ends[0], self.height / 2 - h, self.height / 2 + h)

    @property
    def levels(self) -> int:
        """Number of grid blocks (1 + the number of refinement levels in use, see ``block_ends``)."""
        return 1 + len(self.block_ends)

    @property
    def coarsest_cells_per_diameter(self) -> int:
        """Resolution of the coarsest block (``cells_per_diameter`` on a uniform grid)."""
        return self.cells_per_diameter // 2 ** len(self.block_ends)

    @property
    def viscosity_lattice(self) -> float:
        """Kinematic viscosity in lattice units of the coarsest block (the smallest of all blocks)."""
        return self.lattice_velocity * self.coarsest_cells_per_diameter / self.reynolds

    @property
    def dt(self) -> float:
        """Solver time step in t* units (the coarsest block's step on a refined grid)."""
        return self.lattice_velocity / self.coarsest_cells_per_diameter

    def steps_for(self, duration: float) -> int:
        """Number of solver steps covering ``duration`` t* (at least one)."""
        return max(1, round(duration / self.dt))

    def to_dict(self) -> dict:
        """The fields as plain data (``refinement_ends`` as a list, left out on a uniform grid,
        ``refinement_box`` left out when empty and ``equilibrium`` left out when compressible, so that the
        keys of the configurations that existed before those fields, and the caches named by them, stay as
        they were)."""
        out = dataclasses.asdict(self)
        for name in ("refinement_ends", "refinement_box"):
            out[name] = list(out[name])
            if not out[name]:
                del out[name]
        if self.equilibrium == "compressible":
            del out["equilibrium"]
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "SolverConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"SolverConfig: unknown field(s) {unknown}; allowed: {sorted(known)}")
        return cls(**data)


def _real(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
