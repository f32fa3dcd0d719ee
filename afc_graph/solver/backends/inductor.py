"""The inductor backend: :func:`torch.compile` of the fused step (any device torch.compile supports).

Compilation is lazy: the first step compiles (about 20 s on the CPU). Where compilation fails at
that point, the backend warns and runs the eager step from then on (same results).
"""

from __future__ import annotations

import warnings
from functools import partial

import torch

from .. import step
from . import BackendUnavailable, TorchLoop, register


@register
class Inductor(TorchLoop):
    name = "inductor"
    description = "torch.compile"

    def __init__(self, tables, device, dtype):
        super().__init__(tables, device, dtype)
        try:
            self._fn = torch.compile(partial(step.step_rebuilt, tables), dynamic=False)
        except Exception as exc:  # pragma: no cover - depends on the toolchain
            raise BackendUnavailable(str(exc)) from exc

    def step(self, f, q1):
        try:
            return self._fn(f, q1)
        except Exception as exc:  # pragma: no cover - depends on the toolchain
            warnings.warn(f"torch.compile failed ({type(exc).__name__}: {exc}); using eager mode",
                          RuntimeWarning, stacklevel=3)
            self._fn = partial(step.step_eager, self.tables)
            return self._fn(f, q1)
