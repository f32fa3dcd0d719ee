"""Rewards from exponential moving averages of C_D and C_L over solver steps (batched).

``relative_drag`` (the paper's eq. reward_mod)::

    r = (<C_D>_nc - <C_D>) / (<C_D>_nc - C_D,min) - alpha |<C_L>|

``rabault`` (Rabault et al. 2019)::

    r = -<C_D> - alpha |<C_L>|
"""

from __future__ import annotations

import math

import torch


class DragLiftReward:
    """Per-flow EMA state and reward.

    Args:
        kind: ``"relative_drag"`` or ``"rabault"``.
        alpha: lift penalty weight.
        ema_time: EMA time constant in t*.
        lift_ema_time: the lift's EMA time constant in t* (default ``None``: ``ema_time``).
        dt: solver step in t*.
        cd_uncontrolled, cd_min: normalisation of ``relative_drag``.
        batch, device, dtype: shape and placement of the ``(B,)`` EMA state.
    """

    def __init__(self, kind: str, alpha: float, ema_time: float, dt: float, cd_uncontrolled: float, cd_min: float,
                 batch: int, device="cpu", dtype=torch.float32, lift_ema_time: float | None = None):
        if kind not in ("relative_drag", "rabault"):
            raise ValueError(f"DragLiftReward.kind: got {kind!r}; allowed: 'relative_drag', 'rabault'")
        if kind == "relative_drag" and not cd_uncontrolled > cd_min:
            raise ValueError(f"DragLiftReward: need cd_uncontrolled ({cd_uncontrolled}) > cd_min ({cd_min})")
        self.kind, self.alpha = kind, alpha
        self.cd_uncontrolled, self.cd_min = float(cd_uncontrolled), float(cd_min)
        self.decay = math.exp(-dt / ema_time)
        self.lift_decay = math.exp(-dt / (lift_ema_time or ema_time))
        self.mean_drag = torch.full((batch,), self.cd_uncontrolled, device=device, dtype=dtype)
        self.mean_lift = torch.zeros(batch, device=device, dtype=dtype)

    def reset(self, indices, drag: float | None = None, lift: float = 0.0) -> None:
        """Restart the averages of flows ``indices`` at ``drag`` (default: the uncontrolled mean) and ``lift``."""
        self.mean_drag[indices] = self.cd_uncontrolled if drag is None else drag
        self.mean_lift[indices] = lift

    def update(self, drag: torch.Tensor, lift: torch.Tensor) -> torch.Tensor:
        """Fold in ``(B, n)`` per-step C_D, C_L and return the ``(B,)`` reward."""
        self.mean_drag = _ema(self.mean_drag, drag, self.decay)
        self.mean_lift = _ema(self.mean_lift, lift, self.lift_decay)
        return self.value()

    def value(self) -> torch.Tensor:
        penalty = self.alpha * self.mean_lift.abs()
        if self.kind == "relative_drag":
            gain = (self.cd_uncontrolled - self.mean_drag) / (self.cd_uncontrolled - self.cd_min)
            return gain - penalty
        return -self.mean_drag - penalty


def _ema(mean: torch.Tensor, series: torch.Tensor, decay: float) -> torch.Tensor:
    """``mean (B,)`` after folding in ``series (B, n)`` one step at a time with ``decay`` per step."""
    n = series.shape[1]
    k = torch.arange(n - 1, -1, -1, device=series.device, dtype=series.dtype)
    weights = (1.0 - decay) * decay**k  # weight of step j is (1 - d) d^(n-1-j)
    # a product and a sum per row, not a matrix-vector product: a flow's reward must not depend on how many
    # flows share its batch (rollout workers split a batch and repeat the single-process run exactly)
    return decay**n * mean + (series * weights).sum(1)
