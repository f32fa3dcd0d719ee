"""D2Q9 lattice constants, equilibrium and moments.

Populations are stored as ``(B, 9, X, Y)``: flows, directions, streamwise
nodes, wall-normal nodes. Direction order::

    6 2 5
    3 0 1
    7 4 8
"""

from __future__ import annotations

import torch

#: Lattice velocities ``(9, 2)`` in the order of the module docstring.
VELOCITIES = ((0, 0), (1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1), (-1, -1), (1, -1))
WEIGHTS = (4 / 9, 1 / 9, 1 / 9, 1 / 9, 1 / 9, 1 / 36, 1 / 36, 1 / 36, 1 / 36)
#: ``OPPOSITE[i]`` is the direction with ``c = -c_i``.
OPPOSITE = (0, 3, 4, 1, 2, 7, 8, 5, 6)
#: ``MIRROR_Y[i]`` is the direction with ``c_y`` negated (reflection about a horizontal line).
MIRROR_Y = (0, 1, 4, 3, 2, 8, 7, 6, 5)
CS2 = 1.0 / 3.0


def equilibrium(rho: torch.Tensor, ux: torch.Tensor, uy: torch.Tensor, incompressible: bool = False) -> torch.Tensor:
    r"""Second-order equilibrium: the standard (compressible) one, or He & Luo's incompressible one.

    .. math:: f_i^{eq} = w_i \rho \left(1 + 3\,c_i\cdot u + \tfrac92 (c_i\cdot u)^2 - \tfrac32 u^2\right)
    .. math:: f_i^{eq,inc} = w_i \left(\rho + 3\,c_i\cdot u + \tfrac92 (c_i\cdot u)^2 - \tfrac32 u^2\right)

    In the incompressible one ``u`` is the momentum density (the reference density is 1, see
    :func:`moments`), so only the mass moment depends on ``rho``.

    Shapes:
        rho, ux, uy: ``(B, X, Y)`` (any common shape ``S``) -> ``(B, 9, X, Y)`` (``S`` with 9 inserted at dim 1).
    """
    usq = 1.5 * (ux * ux + uy * uy)
    out = []
    for (cx, cy), w in zip(VELOCITIES, WEIGHTS):
        if cx == 0 and cy == 0:
            out.append(w * (rho - usq) if incompressible else w * rho * (1.0 - usq))
            continue
        cu = cx * ux + cy * uy if cx and cy else (cx * ux if cx else cy * uy)
        if incompressible:
            out.append(w * (rho + (4.5 * cu * cu - usq)) + w * 3.0 * cu)
        else:
            out.append(w * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - usq))
    return torch.stack(out, dim=1)


def momentum(f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Momentum density ``jx, jy`` (each ``(B, X, Y)``) of populations ``f`` of shape ``(B, 9, X, Y)``."""
    _, f1, f2, f3, f4, f5, f6, f7, f8 = f.unbind(1)
    return (f1 + f5 + f8) - (f3 + f6 + f7), (f2 + f5 + f6) - (f4 + f7 + f8)


def moments(f: torch.Tensor, incompressible: bool = False) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Density and velocity of populations ``f`` of shape ``(B, 9, X, Y)``.

    The velocity is the momentum density over the density, or over the reference density 1 with the
    incompressible equilibrium (``incompressible=True``, see :func:`equilibrium`).

    Returns ``rho, ux, uy`` each ``(B, X, Y)``.
    """
    f0, f1, f2, f3, f4, f5, f6, f7, f8 = f.unbind(1)
    rho = f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8  # this summation order is the one all results used
    jx, jy = momentum(f)
    if incompressible:
        return rho, jx, jy
    return rho, jx / rho, jy / rho
