"""The eager backend: the torch step, one operation at a time (any device; the reference for the others)."""

from __future__ import annotations

from .. import step
from . import TorchLoop, register


@register
class Eager(TorchLoop):
    name = "eager"
    description = "eager mode"

    def step(self, f, q1):
        return step.step_eager(self.tables, f, q1)
