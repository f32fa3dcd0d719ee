"""TorchRL environment over the batched tensor env: B flows, one agent group ``"probe"`` of N agents.

Keys (TorchRL's multi-agent convention): ``("probe", "observation")`` ``(B, N, F)``, ``("probe", "action")``
``(B, N, 1)`` in [-1, 1] (each probe's contribution; the jets take their mean), ``("probe", "reward")``
``(B, N, 1)`` (the shared reward, repeated per agent), and ``done``, ``terminated``, ``truncated`` ``(B, 1)``
(every agent's episode ends together). A reset with ``"_reset"`` ``(B, 1)`` restarts only the flows it
marks (TorchRL's partial resets); the flows stay on the env's device.

    >>> from afc_graph.envs.torchrl_env import CylinderTorchRLEnv   # doctest: +SKIP
    >>> env = CylinderTorchRLEnv("cylinder11", num_envs=4, t_end=2.0)  # doctest: +SKIP
    >>> rollout = env.rollout(8)                                     # doctest: +SKIP

Needs the ``torchrl`` extra (``pip install afc-graph[torchrl]``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .tensor_env import CylinderEnv

GROUP = "probe"


class CylinderTorchRLEnv(EnvBase):
    """A :class:`CylinderEnv` of ``num_envs`` flows as a TorchRL ``EnvBase`` (see the module docstring).

    Args:
        scenario, num_envs, device, cache_dir, **overrides: as for :class:`CylinderEnv`.
        solver_backend: the solver backend, ``CylinderEnv(compile=...)`` (default True: the native kernel on
            the CPU). It is not called ``compile``: TorchRL's ``EnvBase`` takes that argument for itself.
    """

    def __init__(self, scenario="cylinder11", num_envs: int = 1, device="cpu", solver_backend: bool | str = True,
                 cache_dir=None, **overrides):
        core = CylinderEnv(scenario, num_envs, device=device, compile=solver_backend, cache_dir=cache_dir,
                           **overrides)
        super().__init__(device=core.device, batch_size=torch.Size([num_envs]))
        self.core = core
        b, n, f = num_envs, core.num_nodes, core.num_features
        low, high = (torch.as_tensor(v, dtype=core.dtype, device=core.device) for v in core.observation_bounds())
        self.observation_spec = Composite(
            {GROUP: Composite({"observation": Bounded(low.expand(b, n, f), high.expand(b, n, f), shape=(b, n, f),
                                                      dtype=core.dtype, device=core.device)},
                              shape=(b, n), device=core.device)},
            shape=(b,), device=core.device)
        self.action_spec = Composite(
            {GROUP: Composite({"action": Bounded(-1.0, 1.0, shape=(b, n, 1), dtype=core.dtype, device=core.device)},
                              shape=(b, n), device=core.device)},
            shape=(b,), device=core.device)
        self.reward_spec = Composite(
            {GROUP: Composite({"reward": Unbounded(shape=(b, n, 1), dtype=core.dtype, device=core.device)},
                              shape=(b, n), device=core.device)},
            shape=(b,), device=core.device)
        flag = Categorical(2, shape=(b, 1), dtype=torch.bool, device=core.device)
        self.done_spec = Composite({"done": flag.clone(), "terminated": flag.clone(), "truncated": flag.clone()},
                                   shape=(b,), device=core.device)

    @property
    def group_map(self) -> dict:
        """Agent groups and their agents (as TorchRL's multi-agent wrappers report them)."""
        return {GROUP: [f"{GROUP}_{i}" for i in range(self.core.num_nodes)]}

    def _flags(self, truncated: torch.Tensor) -> dict:
        t = truncated.reshape(-1, 1).to(torch.bool)
        return {"done": t.clone(), "terminated": torch.zeros_like(t), "truncated": t}

    def _reset(self, tensordict: TensorDict | None = None, **kwargs) -> TensorDict:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None:
            self.core.reset_at(torch.arange(self.core.num_envs))
        else:
            idx = torch.nonzero(mask.reshape(-1).cpu(), as_tuple=False).reshape(-1)
            if idx.numel():
                self.core.reset_at(idx)
        b = self.core.num_envs
        return TensorDict({GROUP: TensorDict({"observation": self.core.observe()}, batch_size=(b, self.core.num_nodes)),
                           **self._flags(torch.zeros(b, dtype=torch.bool, device=self.device))},
                          batch_size=(b,), device=self.device)

    def _step(self, tensordict: TensorDict) -> TensorDict:
        action = tensordict.get((GROUP, "action"))
        obs, reward, terminated, truncated, _ = self.core.step(action)
        b, n = self.core.num_envs, self.core.num_nodes
        agent = TensorDict({"observation": obs, "reward": reward.reshape(b, 1, 1).expand(b, n, 1).clone()},
                           batch_size=(b, n))
        return TensorDict({GROUP: agent, **self._flags(truncated | terminated)}, batch_size=(b,), device=self.device)

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self.core.phase_generator.manual_seed(int(seed))
