"""Solver backends: the code that advances the populations, one module each.

Every backend computes the same step from the same :class:`~afc_graph.solver.tables.StepTables`
and differs only in how: ``eager`` (plain torch, any device), ``inductor``
(:func:`torch.compile` of the fused step) and ``native`` (a C kernel for the CPU). A new
backend, e.g. a CUDA or Triton kernel, is one new module here with a :class:`Backend`
subclass decorated with :func:`register`, and one entry in :data:`PREFERENCE`.

Example::

    >>> from afc_graph.solver.backends import available
    >>> sorted(available())
    ['eager', 'inductor', 'native']
"""

from __future__ import annotations

import importlib
import warnings

import torch

from ..tables import StepTables

#: Modules that define the shipped backends (imported on first use).
_MODULES = ("eager", "inductor", "native")
_REGISTRY: dict[str, type["Backend"]] = {}
#: The backends ``CylinderFlow(compile=...)`` tries, in order, per device type ("*": any other).
PREFERENCE = {
    False: {"*": ("eager",)},
    "inductor": {"*": ("inductor", "eager")},
    "native": {"cpu": ("native", "inductor", "eager")},
    True: {"cpu": ("native", "inductor", "eager"), "*": ("inductor", "eager")},
}


class BackendUnavailable(RuntimeError):
    """A backend cannot run here (no compiler, unsupported dtype or device)."""


class Backend:
    """Advances a batch of flows; one instance per flow and device.

    Subclasses set ``name`` (the registry key, reported as ``CylinderFlow.backend``) and
    ``description`` (used in fallback warnings), raise :class:`BackendUnavailable` from
    ``__init__`` where they cannot run, and implement :meth:`advance`.
    """

    name = ""
    description = ""

    def __init__(self, tables: StepTables, device: torch.device, dtype: torch.dtype):
        self.tables, self.device, self.dtype = tables, device, dtype

    def advance(self, populations: torch.Tensor, strength: torch.Tensor, command: torch.Tensor, n_steps: int,
                blend: float, out: torch.Tensor | None = None):
        """``n_steps`` (>= 1) steps of every flow, the jet strength relaxed toward ``command`` each step.

        ``populations (B, 9, X, Y)``, ``strength (B,)``, ``command (B,)``; the inputs are not modified.
        ``out``: a buffer like ``populations`` that a backend may fill with the result of a one-step call
        instead of allocating one (it may also ignore it).
        Returns the new populations, the final strengths ``(B,)``, the forces ``(B, n_steps, 2)`` in
        lattice units and the applied strengths ``(B, n_steps)``.
        """
        raise NotImplementedError


def register(cls: type[Backend]) -> type[Backend]:
    """Class decorator: make ``cls`` available under ``cls.name``."""
    if not cls.name:
        raise ValueError(f"backend {cls.__qualname__} has no name")
    _REGISTRY[cls.name] = cls
    return cls


def available() -> dict[str, type[Backend]]:
    """The registered backends by name."""
    for module in _MODULES:
        importlib.import_module(f"{__name__}.{module}")
    return dict(_REGISTRY)


def create(compile, tables: StepTables, device: torch.device, dtype: torch.dtype) -> Backend:
    """The first backend of ``PREFERENCE[compile]`` for ``device`` that runs; a warning for each fallback."""
    chain = PREFERENCE[compile].get(device.type, PREFERENCE[compile].get("*"))
    if chain is None:
        raise ValueError(f"CylinderFlow.compile={compile!r} runs on the CPU only (device {device}); "
                         "use compile=True or 'inductor'")
    backends = available()
    for k, name in enumerate(chain):
        try:
            return backends[name](tables, device, dtype)
        except BackendUnavailable as exc:
            if k + 1 == len(chain):
                raise
            warnings.warn(f"{backends[name].description} unavailable ({exc}); using "
                          f"{backends[chain[k + 1]].description}", RuntimeWarning, stacklevel=3)
    raise AssertionError("unreachable")  # pragma: no cover


class TorchLoop(Backend):
    """A backend that runs a torch step function ``step(tables, f, q1) -> (f, force)`` once per solver step."""

    def step(self, f: torch.Tensor, q1: torch.Tensor):
        raise NotImplementedError

    def advance(self, populations, strength, command, n_steps, blend, out=None):
        f, q = populations, strength
        # Preallocated records: keeping one small tensor per step alive between the freed
        # population buffers fragments the heap (RSS grew by about a population array per
        # 4 steps in long compiled calls).
        forces = f.new_empty(f.shape[0], n_steps, 2)
        strengths = f.new_empty(f.shape[0], n_steps)
        for k in range(n_steps):
            q = q + blend * (command - q)
            f, force = self.step(f, q)
            forces[:, k] = force
            strengths[:, k] = q
        return f, q, forces, strengths
