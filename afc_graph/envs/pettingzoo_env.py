"""PettingZoo ParallelEnv: every pressure probe is an agent; the jets act on the mean of their actions.

Why the mean: a GCN policy ends in ``Dense(mean_i h_i)``; with a linear last layer this equals
``mean_i Dense(h_i)``, so letting each probe agent emit its own contribution ``Dense(h_i)`` and
averaging them in the environment reproduces the GCN's pooled output exactly.

Example::

    >>> import afc_graph
    >>> env = afc_graph.parallel_env("cylinder11", t_end=1.0)   # doctest: +SKIP
    >>> obs, infos = env.reset(seed=0)                           # doctest: +SKIP
    >>> actions = {a: env.action_space(a).sample() for a in env.agents}  # doctest: +SKIP
    >>> obs, rewards, terms, truncs, infos = env.step(actions)  # doctest: +SKIP
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .tensor_env import CylinderEnv

PRESSURE_BOUND = 1e3
POSITION_BOUND = 30.0


class CylinderParallelEnv(ParallelEnv):
    """One flow of a scenario as a PettingZoo parallel environment.

    Args:
        scenario: scenario name, path or :class:`~afc_graph.scenario.Scenario`.
        render_mode: ``None`` or ``"rgb_array"``.
        device, compile, cache_dir, layout, graph: as for :class:`CylinderEnv`.
        **overrides: scenario overrides.
    """

    metadata = {"name": "afc_graph/Cylinder-v0", "render_modes": ["rgb_array"], "render_fps": 4,
                "is_parallelizable": True}

    def __init__(self, scenario="cylinder11", render_mode: str | None = None, device="cpu", compile: bool | str = True,
                 cache_dir=None, layout=None, graph=None, **overrides):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"CylinderParallelEnv.render_mode: got {render_mode!r}; allowed: None, 'rgb_array'")
        self.render_mode = render_mode
        self.core = CylinderEnv(scenario, 1, device=device, compile=compile, cache_dir=cache_dir, layout=layout,
                                graph=graph, **overrides)
        n, f = self.core.num_nodes, self.core.num_features
        self.possible_agents = [f"probe_{i}" for i in range(n)]
        self.agents: list[str] = []
        bounds = np.concatenate([np.full(1, PRESSURE_BOUND) if name == "pressure" else np.full(2, POSITION_BOUND)
                                 for name in self.core.scenario.observation.features]).astype(np.float32)
        self._obs_space = spaces.Box(-bounds, bounds, dtype=np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.state_space = spaces.Box(np.tile(-bounds, (n, 1)), np.tile(bounds, (n, 1)), dtype=np.float32)
        self._last_obs = np.zeros((n, f), dtype=np.float32)

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    def reset(self, seed=None, options=None):
        phase = (options or {}).get("phase")
        if seed is not None:
            self.core.phase_generator.manual_seed(int(seed))
        self.core.reset_at([0], None if phase is None else [int(phase)])
        self.agents = list(self.possible_agents)
        obs = self._split(self.core.observe())
        info = {"phase": int(self.core.phase[0]), "time": 0.0}
        return obs, {a: dict(info) for a in self.agents}

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("CylinderParallelEnv.step called after the episode ended; call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"CylinderParallelEnv.step: no action for {missing[:3]}{'...' if len(missing) > 3 else ''}"
                             "; every probe agent acts each step")
        contributions = np.empty(len(self.agents), dtype=np.float32)
        for i, agent in enumerate(self.agents):
            value = np.asarray(actions[agent], dtype=np.float32)
            if value.size != 1:
                raise ValueError(f"CylinderParallelEnv.step: the action of {agent} has shape {value.shape}; allowed: "
                                 f"one number, shape (1,) or () (action space {self.action_space(agent)})")
            contributions[i] = value.reshape(())
        obs_t, reward, terminated, truncated, info = self.core.step(torch.as_tensor(contributions)[None])
        obs = self._split(obs_t)
        r = float(reward[0])
        term, trunc = bool(terminated[0]), bool(truncated[0])
        shared = {"drag": float(info["drag_mean"][0]), "lift": float(info["lift_mean"][0]),
                  "jet_strength": float(info["jet_strength"][0]), "time": float(info["time"][0])}
        agents = self.agents
        rewards = {a: r for a in agents}
        terminations = {a: term for a in agents}
        truncations = {a: trunc for a in agents}
        infos = {a: dict(shared) for a in agents}
        if term or trunc:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def _split(self, obs_t: torch.Tensor) -> dict:
        arr = obs_t[0].detach().cpu().numpy().astype(np.float32)
        self._last_obs = np.clip(arr, self.state_space.low, self.state_space.high)
        return {a: self._last_obs[i].copy() for i, a in enumerate(self.possible_agents)}

    def state(self) -> np.ndarray:
        """All node features ``(N, F)`` (for centralised critics)."""
        return self._last_obs.copy()

    def graph(self):
        """The current step as a ``torch_geometric.data.Data`` (x, edge_index, pos)."""
        from torch_geometric.data import Data

        return Data(x=self.core.observe()[0], edge_index=self.core.edge_index, pos=self.core.node_positions)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_flow

        return render_flow(self.core, 0)

    def close(self):
        pass


def parallel_env(scenario="cylinder11", **kwargs) -> CylinderParallelEnv:
    """The PettingZoo parallel environment for ``scenario`` (see :class:`CylinderParallelEnv`)."""
    return CylinderParallelEnv(scenario, **kwargs)
