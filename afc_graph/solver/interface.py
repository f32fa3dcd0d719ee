"""The coupling of two neighbouring blocks of a refined grid across a vertical interface.

A refined grid (``SolverConfig.refinement_ends``) is a row of full-height blocks; the finer one of
each pair lies upstream (left). Both keep their own lattice: the fine block has twice the
resolution and takes two steps per coarse step (acoustic scaling: the lattice velocity is the
same, the lattice viscosity doubles). Each block has one ghost column beyond the interface,
filled before each of its steps with what the other block sends across:

* **coarse to fine**: the populations 3, 6, 7 (moving left) that the coarse block's first column
  sends during one coarse step enter the fine block's last column during its two sub-steps;
* **fine to coarse**: the populations 1, 5, 8 that the fine block's last column sends during its
  two sub-steps enter the coarse block's first column in the coarse step that follows.

The transfer is *volumetric*, after Rohde et al. (2006, "A generic, mass conservative local grid
refinement technique for lattice-Boltzmann schemes"): a coarse cell is the union of 2 x 2 fine cells,
and a population is a density, so over one coarse step the mass (and momentum) that crosses the
interface out of one block is exactly what enters the other, to round-off.

* Coarse cell ``J`` of the coarse block's first column covers fine rows ``2J, 2J + 1`` of the two fine
  columns right of the interface. In the first fine sub-step the half next to the interface (the fine
  ghost column) crosses; in the second the other half, which has meanwhile moved ``c_y`` rows. So the
  fine ghost row ``r`` takes, at sub-step ``s``, the value of fine row ``r - s c_y`` of a conservative
  linear reconstruction of the coarse column in y (slope from the neighbouring rows, one-sided at the
  walls; each pair of fine rows averages to its coarse row exactly).
* The other way, the coarse ghost cell ``G`` (fine rows ``2G, 2G + 1`` of the two fine columns left of
  the interface) takes the mean of the four fine populations that leave through it: rows ``2G, 2G + 1``
  of the fine block's last column at the first sub-step and the same rows shifted by ``c_y`` at the second.
* At a wall, one diagonal population per corner and sub-step crosses in the fine lattice where the
  coarse lattice bounces it back; it is exchanged within the fine block (the ghost's entering diagonal
  takes the value of the fine column's leaving one at the same sub-step), which keeps the balance exact.

The populations are passed as they are, without rescaling their non-equilibrium part to the other
lattice (Dupuis & Chopard 2003): with the shear viscosity's relaxation time close to 1/2, the rescaled
transfer (factor about 0.48 coarse to fine, 2.06 fine to coarse) made an empty refined channel diverge
within half a time unit, while the plain transfer is stable; its stress jump at the interface is
measured in docs/refinement.md.
"""

from __future__ import annotations

import numpy as np
import torch

from .geometry import Geometry
from .lattice import VELOCITIES

#: Directions that cross into the fine block (moving left) and into the coarse block (moving right).
INTO_FINE = (3, 6, 7)
INTO_COARSE = (1, 5, 8)
#: ``MIRROR_X[d]``: ``d`` with ``c_x`` negated.
MIRROR_X = (0, 3, 2, 1, 4, 6, 5, 8, 7)
class InterfaceError(ValueError):
    """Two blocks cannot be coupled (rows that do not pair up, a relaxation time too close to 1)."""


class Interface:
    """Coupling of ``fine`` (a block with a right ghost column) and ``coarse`` (the next block, left ghost).

    Shapes: fine block ``(B, 9, Xf, Yf)``, coarse block ``(B, 9, Xc, Yc)`` with ``Yf = 2 Yc``; the fine
    ghost column is ``Xf - 1``, the coarse one ``0``. All tables are flat indices into one ``(9, Y)``
    column: ``d * Y + row``.
    """

    def __init__(self, fine: Geometry, coarse: Geometry, device, dtype):
        yf, yc = fine.ny, coarse.ny
        if yf != 2 * yc or fine.n != 2 * coarse.n:
            raise InterfaceError(f"blocks of {fine.n} and {coarse.n} cells/D with {yf} and {yc} rows do not pair up "
                                 "(need twice the resolution and twice the rows)")
        self.yf, self.yc = yf, yc
        self._shapes = (fine.nx, coarse.nx)
        as_t = lambda a, dt=torch.long: torch.as_tensor(np.asarray(a), dtype=dt, device=device)  # noqa: E731
        self._prolong = as_t(_reconstruction(yc), dtype)  # (Yf, Yc)
        self._restrict_rows = as_t(_restriction(yc), dtype)  # (Yc, Yf)
        into_fine = ([], [])  # per sub-step: (ghost index, reconstruction index)
        into_coarse = ([], [])  # per sub-step: (fine column index, coarse ghost index)
        corners = (set(), set())  # per sub-step: (d, r) crossing in the fine lattice only
        corners_out = (set(), set())
        for sub in (0, 1):
            for d in INTO_FINE:
                cy = VELOCITIES[d][1]
                for r in range(yf):
                    if not 0 <= r + cy < yf:
                        continue  # lands beyond the wall: nobody pulls it
                    source = r - sub * cy
                    if 0 <= source < yf and 0 <= source // 2 + cy < yc:
                        into_fine[sub].append((d * yf + r, d * yf + source))
                    else:
                        corners[sub].add((d, r))
            for d in INTO_COARSE:
                cy = VELOCITIES[d][1]
                for r in range(yf):
                    if not 0 <= r + cy < yf:
                        continue  # hits the wall inside the fine block
                    source = r - sub * cy
                    if 0 <= source < yf and 0 <= source // 2 + cy < yc:
                        into_coarse[sub].append((d * yf + r, d * yc + source // 2))
                    else:
                        corners_out[sub].add((MIRROR_X[d], r))
        if corners != corners_out:  # pragma: no cover - a property of the construction
            raise AssertionError(f"interface corners do not pair up: {corners} vs {corners_out}")
        if fine.config.symmetric:
            # At the symmetry plane the mirror links of the fine block's last column and of the coarse
            # block's first column read the ghost's populations 6 and 5 of the top row: those get the
            # reconstruction and the mean of the fine populations there (the balance is not exact at
            # this one corner).
            for sub in (0, 1):
                into_fine[sub].append((6 * yf + yf - 1, 6 * yf + yf - 1))
                into_coarse[sub].extend([(5 * yf + yf - 2, 5 * yc + yc - 1), (5 * yf + yf - 1, 5 * yc + yc - 1)])
        self._into_fine = [(as_t([a for a, _ in e]), as_t([b for _, b in e])) for e in into_fine]
        self._into_coarse = [(as_t([a for a, _ in e]), as_t([b for _, b in e])) for e in into_coarse]
        self._coarse_slots = torch.unique(torch.cat([b for _, b in self._into_coarse]))
        self._corners = [(as_t([d * yf + r for d, r in sorted(c)]), as_t([MIRROR_X[d] * yf + r for d, r in sorted(c)]))
                         for c in corners]

    def native_tables(self) -> dict[str, np.ndarray]:
        """The coupling as the native kernel's ``Coupling`` arrays: flat indices into the blocks' ``(9, X, Y)``."""
        xf, xc = self._shapes
        yf, yc = self.yf, self.yc
        fine_col = lambda i, col: (i // yf) * xf * yf + col * yf + i % yf  # noqa: E731  column-flat -> block-flat
        coarse_col = lambda i, col: (i // yc) * xc * yc + col * yc + i % yc  # noqa: E731
        prolong = self._prolong.cpu().double().numpy()
        out = {"n_into0": len(self._into_fine[0][0]), "n_corner0": len(self._corners[0][0]),
               "n_gather0": len(self._into_coarse[0][0])}
        to, taps, weights = [], [], []
        for dest, source in self._into_fine:
            for t, src in zip(dest.tolist(), source.tolist()):
                d, rho = divmod(src, yf)
                cols = np.flatnonzero(prolong[rho])
                assert cols.size <= 3
                to.append(fine_col(t, xf - 1))
                taps.append([coarse_col(d * yc + j, 1) for j in cols] + [0] * (3 - cols.size))
                weights.append(list(prolong[rho, cols]) + [0.0] * (3 - cols.size))
        out.update(into_to=np.array(to, dtype=np.int64), into_tap=np.array(taps, dtype=np.int64).reshape(-1),
                   into_w=np.array(weights).reshape(-1))
        out["corner_to"] = np.array([fine_col(t, xf - 1) for dest, _ in self._corners for t in dest.tolist()],
                                    dtype=np.int64)
        out["corner_src"] = np.array([fine_col(t, xf - 2) for _, src in self._corners for t in src.tolist()],
                                     dtype=np.int64)
        out["gather_src"] = np.array([fine_col(t, xf - 2) for src, _ in self._into_coarse for t in src.tolist()],
                                     dtype=np.int64)
        out["gather_to"] = np.array([coarse_col(t, 0) for _, dest in self._into_coarse for t in dest.tolist()],
                                    dtype=np.int64)
        out["slots"] = np.array([coarse_col(t, 0) for t in self._coarse_slots.tolist()], dtype=np.int64)
        return out

    # ------------------------------------------------------------------ coarse to fine
    def to_fine(self, coarse: torch.Tensor) -> list[torch.Tensor]:
        """The fine ghost columns ``(B, 9, Yf)`` of the two sub-steps of the coarse step that ``coarse`` starts.

        Their entering populations 3, 6, 7 together carry exactly what the coarse block's first column
        sends in that step (times the area ratio 4); the other directions hold the reconstruction, so
        that the ghost column is a plausible state without affecting the step.
        """
        b = coarse.shape[0]
        recon = torch.matmul(coarse[:, :, 1, :], self._prolong.T)  # (B, 9, Yf)
        ghosts = []
        for to, source in self._into_fine:
            ghost = recon.clone()
            ghost.reshape(b, -1)[:, to] = recon.reshape(b, -1)[:, source]
            ghosts.append(ghost)
        return ghosts

    def fill_fine(self, fine: torch.Tensor, ghost: torch.Tensor, sub: int) -> None:
        """Write sub-step ``sub``'s ``ghost`` into the fine block's ghost column (in place), with the corners."""
        b = fine.shape[0]
        column = ghost.clone()
        to, source = self._corners[sub]
        column.reshape(b, -1)[:, to] = fine[:, :, -2, :].reshape(b, -1)[:, source]
        fine[:, :, -1, :] = column

    # ------------------------------------------------------------------ fine to coarse
    def leaving_fine(self, fine: torch.Tensor, sub: int = 0) -> torch.Tensor:
        """What the fine block's last column sends in its next sub-step (either): that column ``(B, 9, Yf)``."""
        return fine[:, :, -2, :].clone()

    def fill_coarse(self, coarse: torch.Tensor, sent: list[torch.Tensor]) -> None:
        """Write the coarse ghost column (in place) from the fine columns ``sent`` at the two sub-steps."""
        b = coarse.shape[0]
        ghost = self._restrict(0.5 * (sent[0] + sent[1]))
        flat = ghost.reshape(b, -1)
        total = flat.new_zeros(b, 9 * self.yc)
        for column, (source, to) in zip(sent, self._into_coarse):
            total.index_add_(1, to, column.reshape(b, -1)[:, source])
        flat[:, self._coarse_slots] = 0.25 * total[:, self._coarse_slots]
        coarse[:, :, 0, :] = ghost

    def _restrict(self, column: torch.Tensor) -> torch.Tensor:
        """A coarse column ``(B, 9, Yc)`` from a fine one: the rows averaged in pairs."""
        return torch.matmul(column, self._restrict_rows.T)

    def refresh(self, fine: torch.Tensor, coarse: torch.Tensor) -> None:
        """Both ghost columns set to plausible full states (for probes and plots between calls), in place.

        The step reads only what :meth:`fill_fine` and :meth:`fill_coarse` write first, so results do
        not depend on this.
        """
        fine[:, :, -1, :] = torch.matmul(coarse[:, :, 1, :], self._prolong.T)
        coarse[:, :, 0, :] = self._restrict(0.5 * (fine[:, :, -3, :] + fine[:, :, -2, :]))


def _reconstruction(yc: int) -> np.ndarray:
    """``(2 Yc, Yc)``: fine rows from coarse rows, linear with the centred slope (one-sided at the ends).

    Each pair of fine rows averages to its coarse row exactly (conservative).
    """
    p = np.zeros((2 * yc, yc))
    for j in range(yc):
        lo, hi = max(j - 1, 0), min(j + 1, yc - 1)
        for r, sign in ((2 * j, -0.25), (2 * j + 1, 0.25)):
            p[r, j] += 1.0
            if hi > lo:
                p[r, hi] += sign / (hi - lo)
                p[r, lo] -= sign / (hi - lo)
    return p


def _restriction(yc: int) -> np.ndarray:
    """``(Yc, 2 Yc)``: the mean of each pair of fine rows."""
    r = np.zeros((yc, 2 * yc))
    for j in range(yc):
        r[j, 2 * j] = r[j, 2 * j + 1] = 0.5
    return r
