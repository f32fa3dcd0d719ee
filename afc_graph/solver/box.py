"""The coupling of a box-shaped fine block to the coarser block around it, across all four sides.

With ``SolverConfig.refinement_box`` the finest block is a box around the cylinder and the near
wake, inside the next block (``Block.hole``). The box has one ghost node beyond each of its sides
(a ring of ghost columns and rows); the coarse block keeps its cells under the box, of which the
ring next to the box's edge are the coarse ghost cells and the rest are idle (reset to rest every
step, never read). Each coarse step the box takes two sub-steps (acoustic scaling), as across the
strips' vertical interfaces (:mod:`~afc_graph.solver.interface`), and the transfer is the same
volumetric one (Rohde et al. 2006): a coarse cell is the union of 2 x 2 fine cells and a
population is a density, so over one coarse step what leaves one block is what enters the other.

The tables follow every population for the two fine sub-steps of a coarse step, in the channel's
fine cell coordinates (a coarse cell ``(I, J)`` is fine cells ``2I, 2I + 1`` by ``2J, 2J + 1``):

* **coarse to fine**: the fine ghost population ``(g, d)`` that an interior node pulls in sub-step
  ``s`` is the part of the coarse cell outside the box that sat at ``g - s c_d`` when the coarse step
  began: that cell's population ``d`` reconstructed at that fine cell, linearly along the box's side
  (the centred slope of its two neighbours along the side; constant in the cells diagonal to a
  corner), so that each 2 x 2 group averages to its coarse value;
* **fine to coarse**: the coarse ghost population ``(G, d)`` that a coarse node outside pulls is
  the mean of the four fine populations ``d`` that leave the box's interior from ``G``'s four fine
  cells during the two sub-steps (a population that leaves in sub-step ``s`` from ``p`` sat at
  ``p - s c_d`` when the coarse step began).

The box keeps at least two coarse cells from the walls (``SolverConfig`` checks it), so no
population meets a wall on its way across. The balance is exact except for two diagonal
populations at each corner of the box: one of the four fine parts of a coarse population that
passes the corner outside the box (in the coarse lattice) cuts through the box's corner node in the
fine lattice, entering in the first sub-step and leaving in the second. The coarse block delivers
the whole population, so what leaves the corner node then is dropped; the box's mass changes by that
population's change in one collision, at eight populations of the whole box (``passing``).
"""

from __future__ import annotations

import numpy as np
import torch

from .geometry import Geometry
from .lattice import VELOCITIES

C = np.array(VELOCITIES, dtype=np.int64)


class BoxInterface:
    """Coupling of the box ``fine`` (ghost ring) and the block ``coarse`` that holds it (``coarse.block.hole``).

    The methods match :class:`~afc_graph.solver.interface.Interface`'s, on ``(B, 9, X, Y)`` blocks. All
    tables are flat indices into one flow's ``(9, X, Y)`` block they address.
    """

    def __init__(self, fine: Geometry, coarse: Geometry, device, dtype):
        if fine.n != 2 * coarse.n or not coarse.block.hole:  # pragma: no cover - built by RefinedFlow
            raise ValueError("a box needs twice the resolution of the block that holds it")
        n = coarse.n
        x0, x1, y0, y1 = (round(v * n) for v in coarse.block.hole)  # the hole in coarse cells
        self._hole = (x0, x1, y0, y1)
        self._fine_shape, self._coarse_shape = (fine.nx, fine.ny), (coarse.nx, coarse.ny)
        origin = (2 * x0 - 1, 2 * y0 - 1)  # the box's node (0, 0) in the channel's fine cells
        if (fine.nx, fine.ny) != (2 * (x1 - x0) + 2, 2 * (y1 - y0) + 2):  # pragma: no cover
            raise AssertionError("the box's nodes do not cover its hole")

        def inside(fx, fy):  # a fine cell of the box's interior
            return 2 * x0 <= fx < 2 * x1 and 2 * y0 <= fy < 2 * y1

        def in_hole(cx, cy):
            return x0 <= cx < x1 and y0 <= cy < y1

        fine_flat = lambda d, fx, fy: d * fine.nx * fine.ny + (fx - origin[0]) * fine.ny + fy - origin[1]  # noqa: E731
        coarse_flat = lambda d, cx, cy: d * coarse.nx * coarse.ny + cx * coarse.ny + cy  # noqa: E731

        def taps(d, fx, fy):
            """The reconstruction of coarse population ``d`` at fine cell ``(fx, fy)``: flat taps and weights."""
            cx, cy = fx // 2, fy // 2
            if in_hole(cx, cy) or not 0 <= cy < coarse.ny:  # pragma: no cover - a property of the construction
                raise AssertionError(f"a population enters the box from coarse cell {(cx, cy)}")
            sign = 0.25 if (fx - 2 * cx if x0 <= cx < x1 else fy - 2 * cy) else -0.25
            slope = [1.0, sign / 2, -sign / 2]  # the centre and the centred slope of its neighbours along the side
            if x0 <= cx < x1:  # above or below the box: linear along x
                return [coarse_flat(d, cx, cy), coarse_flat(d, cx + 1, cy), coarse_flat(d, cx - 1, cy)], slope
            if y0 <= cy < y1:  # beside the box: linear along y
                return [coarse_flat(d, cx, cy), coarse_flat(d, cx, cy + 1), coarse_flat(d, cx, cy - 1)], slope
            return [coarse_flat(d, cx, cy)] * 3, [1.0, 0.0, 0.0]  # diagonal to a corner

        ring = [(fx, fy) for fx in range(origin[0], origin[0] + fine.nx) for fy in range(origin[1], origin[1] + fine.ny)
                if not inside(fx, fy)]
        # the interior cells next to the ring: the only ones that pull from it or send into it
        edge = [(fx, fy) for fx in range(2 * x0, 2 * x1) for fy in range(2 * y0, 2 * y1)
                if fx in (2 * x0, 2 * x1 - 1) or fy in (2 * y0, 2 * y1 - 1)]
        pulled = sorted({(d, fx - C[d][0], fy - C[d][1]) for fx, fy in edge for d in range(1, 9)
                         if not inside(fx - C[d][0], fy - C[d][1])})  # ghost populations the interior reads
        self._into = []  # per sub-step: (fine flat index, 3 taps, 3 weights)
        for sub in (0, 1):
            entries = [(fine_flat(d, fx, fy), *taps(d, fx - sub * C[d][0], fy - sub * C[d][1])) for d, fx, fy in pulled]
            self._into.append(entries)
        # the coarse ghost populations read from outside the hole, and the fine populations that fill them
        slots = sorted({coarse_flat(d, cx, cy) for cx in range(x0, x1) for cy in range(y0, y1) for d in range(1, 9)
                        if not in_hole(cx + C[d][0], cy + C[d][1])})
        slot_of = {s: k for k, s in enumerate(slots)}
        self._gather = ([], [])  # per sub-step: (fine flat index, slot)
        #: ``(d, (i, j))``: the populations that cross a corner of the box within one coarse step (module
        #: docstring), by the box node they leave from in sub-step 1 (they are not gathered)
        self.passing: list[tuple[int, tuple[int, int]]] = []
        count = np.zeros(len(slots), dtype=int)
        for fx, fy in edge:
            for d in range(1, 9):
                if inside(fx + C[d][0], fy + C[d][1]):
                    continue  # stays in the box
                for sub in (0, 1):
                    sx, sy = fx - sub * C[d][0], fy - sub * C[d][1]  # where it was when the coarse step began
                    if not inside(sx, sy):  # it entered in sub-step 0: a diagonal that cuts a corner
                        self.passing.append((d, (fx - origin[0], fy - origin[1])))
                        continue
                    k = slot_of[coarse_flat(d, sx // 2, sy // 2)]
                    self._gather[sub].append((fine_flat(d, fx, fy), k))
                    count[k] += 1
        if not (count == 4).all():  # pragma: no cover - a property of the construction
            raise AssertionError("a coarse ghost population does not gather four fine ones")
        # refresh: every ring population from the reconstruction, every coarse ghost cell from its 2 x 2 fine cells
        self._ring = [(fine_flat(d, fx, fy), *taps(d, fx, fy)) for fx, fy in ring for d in range(9)]
        cells = sorted({(cx, cy) for cx in range(x0, x1) for cy in range(y0, y1)
                        if any(not in_hole(cx + C[d][0], cy + C[d][1]) for d in range(1, 9))})
        self._restrict = [(coarse_flat(d, cx, cy), [fine_flat(d, 2 * cx + a, 2 * cy + b)
                                                    for a in (0, 1) for b in (0, 1)])
                          for cx, cy in cells for d in range(9)]
        self._slots = slots

        as_t = lambda a, dt=torch.long: torch.as_tensor(np.asarray(a), dtype=dt, device=device)  # noqa: E731
        self._into_t = [(as_t([e[0] for e in es]), as_t([e[1] for e in es]), as_t([e[2] for e in es], dtype))
                        for es in self._into]
        self._gather_t = [(as_t([a for a, _ in g]), as_t([k for _, k in g])) for g in self._gather]
        self._slots_t = as_t(slots)
        self._ring_t = (as_t([e[0] for e in self._ring]), as_t([e[1] for e in self._ring]),
                        as_t([e[2] for e in self._ring], dtype))
        self._restrict_t = (as_t([a for a, _ in self._restrict]), as_t([b for _, b in self._restrict]))

    def native_tables(self) -> dict[str, np.ndarray]:
        """The coupling as the native kernel's ``Coupling`` arrays (no corner exchanges: none are needed)."""
        into = self._into[0] + self._into[1]
        gather = self._gather[0] + self._gather[1]
        return {"n_into0": len(self._into[0]), "n_corner0": 0, "n_gather0": len(self._gather[0]),
                "into_to": np.array([e[0] for e in into], dtype=np.int64),
                "into_tap": np.array([e[1] for e in into], dtype=np.int64).reshape(-1),
                "into_w": np.array([e[2] for e in into], dtype=float).reshape(-1),
                "corner_to": np.zeros(0, dtype=np.int64), "corner_src": np.zeros(0, dtype=np.int64),
                "gather_src": np.array([a for a, _ in gather], dtype=np.int64),
                "gather_to": np.array([self._slots[k] for _, k in gather], dtype=np.int64),
                "slots": np.array(self._slots, dtype=np.int64)}

    # ------------------------------------------------------------------ coarse to fine
    def to_fine(self, coarse: torch.Tensor) -> list[torch.Tensor]:
        """The ghost populations ``(B, E_s)`` the box reads in the two sub-steps of the coarse step that ``coarse``
        starts."""
        flat = coarse.reshape(coarse.shape[0], -1)
        return [(flat[:, tap] * w).sum(-1) for _, tap, w in self._into_t]

    def fill_fine(self, fine: torch.Tensor, ghost: torch.Tensor, sub: int) -> None:
        """Write sub-step ``sub``'s ghost populations into the box (in place)."""
        fine.view(fine.shape[0], -1)[:, self._into_t[sub][0]] = ghost

    # ------------------------------------------------------------------ fine to coarse
    def leaving_fine(self, fine: torch.Tensor, sub: int) -> torch.Tensor:
        """The box's populations ``(B, G_s)`` that leave its interior in sub-step ``sub``."""
        return fine.reshape(fine.shape[0], -1)[:, self._gather_t[sub][0]]

    def fill_coarse(self, coarse: torch.Tensor, sent: list[torch.Tensor]) -> None:
        """Write the coarse ghost populations (in place) from what left the box in the two sub-steps."""
        b = coarse.shape[0]
        total = coarse.new_zeros(b, len(self._slots))
        for values, (_, slot) in zip(sent, self._gather_t):
            total.index_add_(1, slot, values)
        coarse.view(b, -1)[:, self._slots_t] = 0.25 * total

    def refresh(self, fine: torch.Tensor, coarse: torch.Tensor) -> None:
        """The box's ghost ring and the coarse ghost cells set to plausible full states, in place (as
        :meth:`Interface.refresh <afc_graph.solver.interface.Interface.refresh>`: the step does not read them)."""
        b = fine.shape[0]
        ff, cf = fine.view(b, -1), coarse.view(b, -1)
        to, tap, w = self._ring_t
        ff[:, to] = (cf[:, tap] * w).sum(-1)
        to, sub_cells = self._restrict_t
        cf[:, to] = ff[:, sub_cells].mean(-1)
