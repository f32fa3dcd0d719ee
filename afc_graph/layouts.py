"""Probe layouts: positions relative to the cylinder centre, in D units.

A :class:`ProbeLayout` stores the probe positions in the *stated frame* of the
layout together with that frame's angle to the flow-aligned frame (x
streamwise, y wall-normal, origin at the cylinder centre). Observations always
use the flow-aligned coordinates (:meth:`ProbeLayout.flow_aligned`), so a layout
described in a rotated global frame yields the same observations.

Example::

    >>> from afc_graph.layouts import grid, points, combine
    >>> layout = combine(grid([0.75, 1.5, 3.5], [-1, 0, 1]), points([[0.0, 0.75], [0.0, -0.75]]))
    >>> layout.num_probes
    11
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ProbeLayout:
    """Probe positions ``(P, 2)`` in a frame rotated by ``frame_angle_deg`` from the flow-aligned frame.

    ``positions`` are coordinates *in the stated frame*; the flow-aligned
    coordinates are ``R(frame_angle) @ positions``.
    """

    positions: np.ndarray
    frame_angle_deg: float = 0.0
    labels: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        pos = np.asarray(self.positions, dtype=float).reshape(-1, 2)
        object.__setattr__(self, "positions", pos)
        if not self.labels:
            object.__setattr__(self, "labels", tuple(f"probe_{i}" for i in range(len(pos))))
        if len(self.labels) != len(pos):
            raise ValueError(f"ProbeLayout.labels: {len(self.labels)} labels for {len(pos)} probes")

    @property
    def num_probes(self) -> int:
        return self.positions.shape[0]

    def flow_aligned(self) -> np.ndarray:
        """``(P, 2)`` cylinder-centred, flow-aligned coordinates (x streamwise, y wall-normal)."""
        a = math.radians(self.frame_angle_deg)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        return self.positions @ rot.T

    # ------------------------------------------------------------ transforms
    def permuted(self, order) -> "ProbeLayout":
        """Probes reordered: new probe ``k`` is old probe ``order[k]``."""
        order = np.asarray(order)
        return ProbeLayout(self.positions[order], self.frame_angle_deg, tuple(self.labels[i] for i in order))

    def reflected(self) -> "ProbeLayout":
        """Mirror image about the wake axis (flow-aligned y -> -y)."""
        mirrored = self.flow_aligned() * np.array([1.0, -1.0])
        return ProbeLayout(mirrored, 0.0, self.labels).rotated_frame(self.frame_angle_deg)

    def rotated_frame(self, angle_deg: float) -> "ProbeLayout":
        """The same physical probes described in a frame rotated by a further ``angle_deg``."""
        a = math.radians(-angle_deg)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        return ProbeLayout(self.positions @ rot.T, self.frame_angle_deg + angle_deg, self.labels)


def points(coords) -> ProbeLayout:
    """Explicit positions ``[[x, y], ...]``."""
    return ProbeLayout(np.asarray(coords, dtype=float).reshape(-1, 2))


def grid(xs, ys) -> ProbeLayout:
    """Tensor grid, x varying slowest."""
    xx, yy = np.meshgrid(np.asarray(xs, float), np.asarray(ys, float), indexing="ij")
    return ProbeLayout(np.stack([xx.ravel(), yy.ravel()], axis=1))


def ring(radius: float, count: int, start_deg: float = 0.0) -> ProbeLayout:
    """``count`` probes equally spaced on a circle of ``radius`` around the cylinder centre."""
    angles = np.radians(start_deg + 360.0 * np.arange(count) / count)
    return ProbeLayout(radius * np.stack([np.cos(angles), np.sin(angles)], axis=1))


#: Candidate points a random layout draws at most before it gives up.
MAX_RANDOM_ATTEMPTS = 200_000


def random_layout(count: int, seed: int, x_range=(0.6, 4.0), y_range=(-1.5, 1.5), min_radius=0.6,
                  min_spacing=0.15) -> ProbeLayout:
    """``count`` probes drawn uniformly in a box, outside ``min_radius`` and ``min_spacing`` apart (reproducible).

    Gives up with a ``ValueError`` after ``min(10000 count, MAX_RANDOM_ATTEMPTS)`` candidates.
    """
    rng = np.random.default_rng(seed)
    chosen = np.empty((count, 2))
    n = 0
    for _ in range(min(10000 * max(count, 1), MAX_RANDOM_ATTEMPTS)):
        if n == count:
            break
        p = np.array([rng.uniform(*x_range), rng.uniform(*y_range)])
        if np.hypot(*p) < min_radius or (n and np.min(np.hypot(*(chosen[:n] - p).T)) < min_spacing):
            continue
        chosen[n] = p
        n += 1
    if n < count:
        raise ValueError(f"random layout: could not place {count} probes {min_spacing} apart in the region "
                         f"(placed {n})")
    return ProbeLayout(chosen)


def rabault151() -> ProbeLayout:
    """Rabault et al. (2019)'s 151 probes: wake grid (63), side grid (16), rings at r = 0.7 and 1.0 (2 x 36).

    Three positions occur twice ((1, 0) and (0, +-1) are on both a grid and the r = 1 ring), as in the layout
    as published.
    """
    return combine(
        grid([0.75, 1, 1.5, 2, 2.5, 3, 3.5, 4, 4.5], [-1.5, -1, -0.5, 0, 0.5, 1, 1.5]),
        grid([-0.25, 0, 0.25, 0.5], [-1.5, -1, 1, 1.5]),
        ring(0.7, 36),
        ring(1.0, 36),
    )


def combine(*layouts: ProbeLayout) -> ProbeLayout:
    """Concatenate layouts given in the same (flow-aligned) frame."""
    return ProbeLayout(np.concatenate([lay.flow_aligned() for lay in layouts], axis=0))
