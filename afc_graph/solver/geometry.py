"""Lattice geometry of the channel, cylinder, jets and boundary links.

Everything here is computed once per configuration, in float64 NumPy, and then
moved to the solver's device. Index space: node ``(i, j)`` sits at lattice
coordinates ``(i + 1/2, j + 1/2)``; the channel walls and the inlet lie on the
cell faces ``y = 0``, ``y = ny``, ``x = 0`` (half-way bounce-back) and the
outlet on ``x = nx``. Physical coordinates are lattice coordinates divided by
``cells_per_diameter``.

Boundary links
--------------
Every population that streams into a fluid node from outside the fluid (walls,
inlet, cylinder, symmetry plane) is a *link* ``(d, node)``. Its new value is

.. math:: f_d(n) = a_1 f^*_{s_1} + a_2 f^*_{s_2} + a_3 f^*_{s_3} + b + k\\,Q_1

with post-collision populations ``f*`` gathered at three flat indices, a fixed
moving-wall term ``b`` (the inlet profile) and a jet term ``k`` per unit jet
flux ``Q_1``. Half-way bounce-back is ``a_1 = 1, a_2 = a_3 = 0``; the cylinder
uses an interpolation rule (``SolverConfig.cylinder_interpolation``: Bouzidi's
linear, ``a_3 = 0``, or quadratic; the central linear rule of Ginzburg &
d'Humieres; the unified rule of Yu, Mei & Shyy) with the exact link-circle
intersection ``q``. Where a rule's stencil would leave the fluid, the link falls
back to Bouzidi's linear rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import SolverConfig
from .lattice import MIRROR_Y, OPPOSITE, VELOCITIES, WEIGHTS

C = np.array(VELOCITIES, dtype=np.int64)
W = np.array(WEIGHTS)
OPP = np.array(OPPOSITE)


@dataclass(frozen=True)
class Links:
    """Boundary links, one row per link (see module docstring). Shapes ``(L,)``."""

    target: np.ndarray  # flat index d * nx * ny + i * ny + j
    source1: np.ndarray
    weight1: np.ndarray
    source2: np.ndarray
    weight2: np.ndarray
    source3: np.ndarray  # third point of the quadratic interpolation (weight 0 elsewhere)
    weight3: np.ndarray
    wall_term: np.ndarray  # moving-wall term of the inlet
    jet_term: np.ndarray  # moving-wall term per unit jet flux Q_1 (U_b D units)
    on_cylinder: np.ndarray  # bool: counts in the momentum exchange
    jet_id: np.ndarray  # 0 none, 1 upper jet, 2 lower jet
    jet_velocity: np.ndarray  # (L, 2) wall velocity per unit Q_1, lattice units


@dataclass(frozen=True)
class Block:
    """One block of a refined grid (see ``SolverConfig.refinement_ends`` and ``refinement_box``).

    Attributes:
        start, end: streamwise extent of the block's own cells, D from the inlet.
        n: its cells per diameter.
        rows: the channel's rows at its resolution (twice those of the next coarser block).
        ghost_left, ghost_right: whether the block has a ghost column beyond that side, filled from
            the neighbouring block before each step (:mod:`~afc_graph.solver.interface`) instead of
            an inlet or outlet condition.
        cylinder: whether the block holds the cylinder (the finest block).
        bottom, top: wall-normal extent of a box-shaped block's own cells (D); ``top = None``: the block
            spans the channel between its walls. A box has a ghost row beyond its bottom and top and a
            ghost column on either side (:mod:`~afc_graph.solver.box`).
        hole: ``(x_start, x_end, y_bottom, y_top)`` of the box inside this block (``()``: none). Its cells
            next to the box's edge are the ghost cells the box fills; the cells further in are idle (reset
            to rest every step).
    """

    start: float
    end: float
    n: int
    rows: int
    ghost_left: bool
    ghost_right: bool
    cylinder: bool
    bottom: float = 0.0
    top: float | None = None
    hole: tuple = ()

    @property
    def is_box(self) -> bool:
        return self.top is not None

    @property
    def shape(self) -> tuple[int, int]:
        """Nodes ``(X, Y)`` of the block, ghost columns and rows included."""
        nx = round((self.end - self.start) * self.n) + int(self.ghost_left) + int(self.ghost_right)
        ny = round((self.top - self.bottom) * self.n) + 2 if self.is_box else self.rows
        return nx, ny


@dataclass(frozen=True)
class Geometry:
    """Discretised problem for one :class:`SolverConfig`.

    Attributes:
        nx, ny: nodes streamwise and wall-normal.
        n: cells per diameter.
        cylinder_centre: ``(xc, yc)`` in lattice coordinates (snapped to a lattice
            mirror line, so that the cylinder is exactly up-down symmetric on the grid).
        radius: cylinder radius in lattice units.
        channel_height: effective channel height in D (``ny / n``, doubled in the symmetric case).
        solid: ``(nx, ny)`` bool, nodes inside the cylinder.
        links: the boundary links.
        q_ref: reference mass flux through the cylinder diameter from the inflow profile.
        sponge: ``(nx,)`` ramp in [0, 1] of the outlet sponge.
        jet_width_deg: the jets' effective angular width: ``config.jet_width_deg``, widened in 1 degree
            steps where fewer than two cylinder links fall inside a jet (a 10 degree jet spans less than
            one cell of arc below about 12 cells/D and could otherwise miss every link).
        block: the block of a refined grid this geometry discretises (``None``: the whole channel).
        x_offset: physical x of the left face of node column 0 (negative by one cell where a
            block has a left ghost column).
        y_offset: physical y of the bottom face of node row 0 (0, or a box's bottom less one cell).
        idle: ``(nx, ny)`` bool, the nodes under a finer box that are reset to rest every step
            (``None``: none).
    """

    config: SolverConfig
    nx: int
    ny: int
    n: int
    cylinder_centre: tuple[float, float]
    radius: float
    channel_height: float
    solid: np.ndarray
    links: Links
    q_ref: float
    sponge: np.ndarray
    jet_width_deg: float = 0.0
    block: Block | None = None
    x_offset: float = 0.0
    y_offset: float = 0.0
    idle: np.ndarray | None = None

    @property
    def mirror_symmetric(self) -> bool:
        """Whether reflecting about the channel centreline maps the lattice geometry onto itself."""
        return (not self.config.symmetric) and bool(np.array_equal(self.solid, self.solid[:, ::-1]))

    @property
    def cylinder_position(self) -> tuple[float, float]:
        """The cylinder centre in physical coordinates (D from the inlet and from the lower wall); unlike
        ``cylinder_centre``, the same on every block of a refined grid."""
        xc, yc = self.cylinder_centre
        return self.x_offset + xc / self.n, self.y_offset + yc / self.n

    def to_physical(self, i, j):
        """Physical coordinates of node indices."""
        return self.x_offset + (np.asarray(i) + 0.5) / self.n, self.y_offset + (np.asarray(j) + 0.5) / self.n

    def inflow_velocity(self, y_lattice: np.ndarray) -> np.ndarray:
        """Parabolic inflow ``6 U y (H - y) / H^2`` in lattice units at lattice heights ``y``."""
        h = self.channel_height * self.n
        u = self.config.lattice_velocity
        return 6.0 * u * y_lattice * (h - y_lattice) / h**2


def build_geometry(config: SolverConfig, block: Block | None = None) -> Geometry:
    """The lattice geometry of ``config`` on a uniform grid, or of one ``block`` of a refined grid."""
    n = block.n if block else config.cells_per_diameter
    if block:
        nx, ny = block.shape
        x_offset = block.start - int(block.ghost_left) / n
        y_offset = block.bottom - 1.0 / n if block.is_box else 0.0
        rows = block.rows
    else:
        nx, x_offset, y_offset = round(config.length * n), 0.0, 0.0
        rows = ny = round(config.height * n / 2) if config.symmetric else round(config.height * n)
    if config.symmetric:
        yc = float(ny)  # the symmetry plane y = ny cuts the cylinder in half
        height = 2 * ny / n
    else:
        yc = _snap_half(rows / 2 - config.cylinder_offset * n) - y_offset * n
        height = rows / n
    xc = _snap_half(config.cylinder_x * n) - x_offset * n
    radius = 0.5 * n

    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    solid = (ii + 0.5 - xc) ** 2 + (jj + 0.5 - yc) ** 2 < radius**2
    has_cylinder = config.cylinder and (block is None or block.cylinder)
    if not has_cylinder:
        solid[:] = False
    idle = None
    if block and block.hole:  # the nodes more than one cell inside the box
        x0, x1, y0, y1 = block.hole
        px, py = x_offset + (ii + 0.5) / n, y_offset + (jj + 0.5) / n
        idle = (px > x0 + 1.0 / n) & (px < x1 - 1.0 / n) & (py > y0 + 1.0 / n) & (py < y1 - 1.0 / n)

    xs = config.length - config.sponge_length
    xphys = x_offset + (np.arange(nx) + 0.5) / n
    if config.sponge_length:
        sponge = np.clip((xphys - xs) / config.sponge_length, 0.0, 1.0) ** 2
    else:
        sponge = np.zeros(nx)

    geo = Geometry(config, nx, ny, n, (xc, yc), radius, height, solid, None, 0.0, sponge,  # type: ignore[arg-type]
                   block=block, x_offset=x_offset, y_offset=y_offset, idle=idle)
    q_ref = _reference_flux(geo)
    width = config.jet_width_deg
    links = _build_links(geo, width)
    jets_in_domain = () if not has_cylinder else ((2,) if config.symmetric else (1, 2))
    while any((links.jet_id == j).sum() < 2 for j in jets_in_domain):
        if width >= 90.0:  # pragma: no cover - cannot happen for a resolved cylinder
            raise ValueError(f"no cylinder links for the jets at {n} cells/D")
        width += 1.0
        links = _build_links(geo, width)
    return Geometry(config, nx, ny, n, (xc, yc), radius, height, solid, links, q_ref, sponge, width, block, x_offset,
                    y_offset, idle)


def blocks(config: SolverConfig) -> list[Block]:
    """The blocks of a refined grid, finest first; one block without ghosts on a uniform grid.

    Full-height strips, finer upstream; with ``config.box``, the finest block is that box inside the
    next block, which starts at the inlet.
    """
    ends = tuple(config.block_ends)
    k = len(ends)
    coarse = config.coarsest_cells_per_diameter
    rows = round(config.height * coarse / 2) if config.symmetric else round(config.height * coarse)
    box = config.box
    if not box:
        edges = (0.0, *ends, config.length)
        return [Block(edges[lv], edges[lv + 1], coarse * 2 ** (k - lv), rows * 2 ** (k - lv), lv > 0, lv < k, lv == 0)
                for lv in range(k + 1)]
    x0, x1, y0, y1 = box
    edges = (0.0, *ends[1:], config.length)
    out = [Block(x0, x1, coarse * 2**k, rows * 2**k, True, True, True, bottom=y0, top=y1)]
    for lv in range(1, k + 1):
        out.append(Block(edges[lv - 1], edges[lv], coarse * 2 ** (k - lv), rows * 2 ** (k - lv), lv > 1, lv < k, False,
                         hole=box if lv == 1 else ()))
    return out


def population_shape(config: SolverConfig) -> tuple[int, ...]:
    """Shape of one flow's populations: ``(9, X, Y)`` on a uniform grid, ``(S,)`` on a refined one (all blocks)."""
    if not config.block_ends:
        n = config.cells_per_diameter
        return (9, round(config.length * n), round(config.height * n / 2) if config.symmetric
                else round(config.height * n))
    return (9 * sum(b.shape[0] * b.shape[1] for b in blocks(config)),)


def _snap_half(v: float) -> float:
    return round(2.0 * v) / 2.0


def _reference_flux(geo: Geometry) -> float:
    """Mass flux of the inflow profile across the cylinder's diameter, U_b D units."""
    h = geo.channel_height
    yc = geo.cylinder_position[1]
    lo, hi = yc - 0.5, yc + 0.5
    prim = lambda y: 6.0 * (h * y**2 / 2 - y**3 / 3) / h**2  # noqa: E731
    return prim(hi) - prim(lo)


def _circle_fraction(px, py, cx, cy, xc, yc, r):
    """Fraction q of the link from (px, py) towards (px - cx, py - cy) where it meets the circle."""
    dx, dy = px - xc, py - yc
    cc = cx * cx + cy * cy
    b = dx * cx + dy * cy
    disc = b * b - cc * (dx * dx + dy * dy - r * r)
    return (b - math.sqrt(max(disc, 0.0))) / cc


def _build_links(geo: Geometry, jet_width_deg: float) -> Links:
    cfg, nx, ny = geo.config, geo.nx, geo.ny
    xc, yc = geo.cylinder_centre
    r = geo.radius
    half_width = math.radians(jet_width_deg) / 2
    # Jet amplitude per unit flux: Q = A R (2 omega / pi) for u_n = A cos(pi theta / omega).
    amp_per_q = math.pi / (2 * (2 * half_width) * 0.5) * cfg.lattice_velocity
    solid = geo.solid
    rows = {k: [] for k in _ROW_KEYS}

    def fluid(i, j):
        return 0 <= i < nx and 0 <= j < ny and not solid[i, j]
    xy = nx * ny

    def flat(d, i, j):
        return d * xy + i * ny + j

    has_cylinder = cfg.cylinder and (geo.block is None or geo.block.cylinder)
    inlet = geo.block is None or not geo.block.ghost_left
    walls = geo.block is None or not geo.block.is_box  # a box has ghost rows instead

    def inside_cylinder(px, py):
        return has_cylinder and (px - xc) ** 2 + (py - yc) ** 2 < r * r

    # Only nodes next to the domain's edge or to the cylinder can have links.
    near = np.zeros((nx + 2, ny + 2), dtype=bool)
    near[0, :] = near[-1, :] = near[:, 0] = near[:, -1] = True
    near[1:-1, 1:-1] |= solid
    grown = near.copy()
    for cx, cy in C[1:]:
        grown[1:-1, 1:-1] |= near[1 - cx:nx + 1 - cx, 1 - cy:ny + 1 - cy]
    candidates = np.argwhere(grown[1:-1, 1:-1] & ~solid)
    for i, j in candidates.tolist():
        px, py = i + 0.5, j + 0.5
        for d in range(1, 9):
            cx, cy = C[d]
            si, sj = i - cx, j - cy
            in_domain = 0 <= si < nx and 0 <= sj < ny
            if in_domain and not solid[si, sj]:
                continue
            if inside_cylinder(si + 0.5, sj + 0.5):
                q = _circle_fraction(px, py, cx, cy, xc, yc, r)
                w1, (s2, w2), (s3, w3), scale = _interpolation(q, d, i, j, fluid, flat, cfg.cylinder_interpolation)
                wx, wy = px - q * cx, py - q * cy
                theta = math.atan2(wy - yc, wx - xc)
                jet, uj = 0, (0.0, 0.0)
                for jet_index, (centre, sign) in enumerate(((math.pi / 2, 1.0), (-math.pi / 2, -1.0)), start=1):
                    dtheta = theta - centre
                    if abs(dtheta) < half_width:
                        un = sign * amp_per_q * math.cos(math.pi * dtheta / (2 * half_width))
                        jet, uj = jet_index, (un * math.cos(theta), un * math.sin(theta))
                k = scale * 2 * W[d] * 3 * (cx * uj[0] + cy * uj[1])
                _append(rows, flat(d, i, j), flat(OPP[d], i, j), w1, s2, w2, s3, w3, 0.0, k, True, jet, uj)
            elif not walls and not 0 <= sj < ny:
                pass  # a box's ghost row: filled from the block around the box
            elif sj < 0 or (sj >= ny and not cfg.symmetric):
                _append(rows, flat(d, i, j), flat(OPP[d], i, j), 1.0, 0, 0.0, 0, 0.0, 0.0, 0.0, False, 0, (0, 0))
            elif sj >= ny:  # symmetry plane: specular reflection
                mi = si if 0 <= si < nx else i
                _append(rows, flat(d, i, j), flat(MIRROR_Y[d], mi, j), 1.0, 0, 0.0, 0, 0.0, 0.0, 0.0, False, 0, (0, 0))
            elif si < 0 and inlet:  # inlet: moving wall with the parabolic profile at the crossing point
                u_in = float(geo.inflow_velocity(np.array(py - cy / 2)))
                b = 2 * W[d] * 3 * cx * u_in
                _append(rows, flat(d, i, j), flat(OPP[d], i, j), 1.0, 0, 0.0, 0, 0.0, b, 0.0, False, 0, (0, 0))
            # si >= nx: outlet, handled by the pressure boundary; si < 0 in a block with a left ghost
            # column: the column nodes are never pulled from beyond the array (their own values are
            # overwritten by the interface)
    links = Links(
        target=np.array(rows["t"], dtype=np.int64),
        source1=np.array(rows["s1"], dtype=np.int64),
        weight1=np.array(rows["w1"]),
        source2=np.array(rows["s2"], dtype=np.int64),
        weight2=np.array(rows["w2"]),
        source3=np.array(rows["s3"], dtype=np.int64),
        weight3=np.array(rows["w3"]),
        wall_term=np.array(rows["b"]),
        jet_term=np.array(rows["k"]),
        on_cylinder=np.array(rows["cyl"], dtype=bool),
        jet_id=np.array(rows["jet"], dtype=np.int64),
        jet_velocity=np.stack([np.array(rows["ujx"]), np.array(rows["ujy"])], axis=1),
    )
    return _calibrate_jets(links, geo)


_ROW_KEYS = ("t", "s1", "w1", "s2", "w2", "s3", "w3", "b", "k", "cyl", "jet", "ujx", "ujy")


def _append(rows, t, s1, w1, s2, w2, s3, w3, b, k, cyl, jet, uj):
    for key, v in zip(_ROW_KEYS, (t, s1, w1, s2, w2, s3, w3, b, k, cyl, jet, uj[0], uj[1])):
        rows[key].append(v)


def _interpolation(q, d, i, j, fluid, flat, rule):
    """Interpolation weights of the cylinder link ``(d, i, j)`` with wall fraction ``q``.

    Returns ``w1`` (for the wall-ward population ``f*_{-d}`` at the node itself),
    ``(s2, w2)``, ``(s3, w3)`` and the moving-wall scale. With ``d`` pointing away
    from the wall, ``n1 = (i, j) + c_d`` and ``n2 = (i, j) + 2 c_d`` are the next
    nodes into the fluid. The moving-wall scale keeps a uniform equilibrium flow
    at the wall velocity exact (Lallemand & Luo 2003).
    """
    cx, cy = C[d]
    n1, n2 = (i + cx, j + cy), (i + 2 * cx, j + 2 * cy)
    zero = (flat(d, i, j), 0.0)
    if rule == "central" and fluid(*n1):  # Ginzburg & d'Humieres 2003, linear, one rule for every q
        k = (1 - 2 * q) / (1 + 2 * q)
        return 1.0, (flat(OPP[d], *n1), k), (flat(d, i, j), -k), 1 + k
    if rule == "unified" and fluid(*n1):  # Yu, Mei & Shyy 2003
        a = 1 / (1 + q)
        return q * a, (flat(OPP[d], *n1), (1 - q) * a), (flat(d, i, j), q * a), a
    if rule == "quadratic" and fluid(*n1) and fluid(*n2):
        if q < 0.5:
            return (q * (1 + 2 * q), (flat(OPP[d], *n1), 1 - 4 * q * q),
                    (flat(OPP[d], *n2), -q * (1 - 2 * q)), 1.0)
        a = 1 / (q * (2 * q + 1))
        return a, (flat(d, i, j), (2 * q - 1) / q), (flat(d, *n1), (1 - 2 * q) / (1 + 2 * q)), a
    if q < 0.5 and fluid(*n1):
        return 2 * q, (flat(OPP[d], *n1), 1 - 2 * q), zero, 1.0
    if q >= 0.5:
        return 1 / (2 * q), (flat(d, i, j), 1 - 1 / (2 * q)), zero, 1 / (2 * q)
    return 1.0, zero, zero, 1.0  # thin gap: plain half-way bounce-back


def _calibrate_jets(links: Links, geo: Geometry) -> Links:
    """Scale each jet so that its discrete moving-wall mass flux equals the command exactly.

    The mass a link injects per step is its moving-wall term; summed over a jet it
    must equal ``Q_j * U_b * D`` in lattice units (``Q_1 = -Q_2``: zero net flux).
    """
    scale = np.ones_like(links.jet_term)
    unit = geo.config.lattice_velocity * geo.n
    for jet_index, sign in ((1, 1.0), (2, -1.0)):
        sel = links.jet_id == jet_index
        nominal = links.jet_term[sel].sum() / unit
        if sel.any():
            scale[sel] = sign / nominal
    return Links(**{**links.__dict__, "jet_term": links.jet_term * scale,
                    "jet_velocity": links.jet_velocity * scale[:, None]})
