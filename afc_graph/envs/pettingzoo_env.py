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

import warnings

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec

from .tensor_env import CylinderEnv

#: Allowed ``state_format`` values: the centralised state flat ``(N * F,)`` or by node ``(N, F)``.
STATE_FORMATS = ("flat", "nodes")
#: The keys of every info dict, at reset and at each step: the start phase, t*, C_D and C_L (means over the
#: last control interval; at reset, before any step, the uncontrolled flow's means from the bank) and Q / Q_ref.
INFO_KEYS = ("phase", "time", "drag", "lift", "jet_strength")


class CylinderParallelEnv(ParallelEnv):
    """One flow of a scenario as a PettingZoo parallel environment.

    Args:
        scenario: scenario name, path or :class:`~afc_graph.scenario.Scenario`.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (accepted for the tools that ask for it; there
            is no window, so it warns once and :meth:`render` returns ``None``).
        device, compile, cache_dir, layout, graph: as for :class:`CylinderEnv` (``compile=True``: the native
            kernel on the CPU).
        state_format: ``"flat"`` (default): :meth:`state` is ``(N * F,)``; ``"nodes"``: ``(N, F)``.
        max_cycles: episode length in control steps, PettingZoo's name for ``episode.t_end /
            episode.control_interval`` (it overrides ``t_end``).
        **overrides: scenario overrides.

    Seeding: ``reset(seed=s)`` seeds the start-phase generator with ``s`` (the phase is drawn uniformly from
    ``episode.start_phases`` by ``torch.Generator().manual_seed(s)``; ``options={"phase": k}`` picks phase
    ``k``) and the action spaces with ``s``; without a seed, a new env draws its generator's seed from the
    operating system, so copies of an env do not start in lockstep. With 8 phases, different seeds share a
    start phase one time in eight.

    Observations are not clipped: the observation space holds every value a flow in the solver's physical
    range can give (pressure from the density bounds of the divergence check, positions from the layout);
    a flow outside it raises :class:`~afc_graph.solver.SimulationDiverged` instead.
    """

    metadata = {"name": "afc_graph/Cylinder-v0", "render_modes": ["rgb_array"], "render_fps": 4,
                "is_parallelizable": True}

    def __init__(self, scenario="cylinder11", render_mode: str | None = None, device="cpu", compile: bool | str = True,
                 cache_dir=None, layout=None, graph=None, state_format: str = "flat", max_cycles: int | None = None,
                 **overrides):
        if render_mode not in (None, "rgb_array", "human"):
            raise ValueError(f"CylinderParallelEnv.render_mode: got {render_mode!r}; allowed: None, 'rgb_array', "
                             "'human'")
        if render_mode == "human":
            warnings.warn("CylinderParallelEnv: render_mode='human' has no window to draw in; render() returns None "
                          "(use render_mode='rgb_array' for frames)", UserWarning, stacklevel=2)
        if state_format not in STATE_FORMATS:
            raise ValueError(f"CylinderParallelEnv.state_format: got {state_format!r}; allowed: {STATE_FORMATS}")
        if max_cycles is not None:
            if not isinstance(max_cycles, int) or isinstance(max_cycles, bool) or max_cycles < 1:
                raise ValueError(f"CylinderParallelEnv.max_cycles: got {max_cycles!r}; allowed: an integer >= 1")
            overrides = dict(overrides)
            episode = dict(overrides.pop("episode", {}))
            interval = _control_interval(scenario, episode)
            episode["t_end"] = max_cycles * interval
            overrides["episode"] = episode
        self.render_mode = render_mode
        self.state_format = state_format
        self._init_args = (scenario, render_mode, device, compile, cache_dir, layout, graph, state_format,
                           max_cycles, overrides)
        self.core = CylinderEnv(scenario, 1, device=device, compile=compile, cache_dir=cache_dir, layout=layout,
                                graph=graph, **overrides)
        self.core.phase_generator.manual_seed(int(np.random.SeedSequence().entropy % 2**63))
        n, f = self.core.num_nodes, self.core.num_features
        self.possible_agents = [f"probe_{i}" for i in range(n)]
        self.agents: list[str] = []
        low, high = (b.astype(np.float32) for b in self.core.observation_bounds())
        self._obs_space = spaces.Box(low.min(0), high.max(0), dtype=np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        if state_format == "flat":
            self.state_space = spaces.Box(low.reshape(-1), high.reshape(-1), dtype=np.float32)
        else:
            self.state_space = spaces.Box(low, high, dtype=np.float32)
        self._last_obs = np.zeros((n, f), dtype=np.float32)

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    @property
    def max_cycles(self) -> int:
        """Control steps per episode (settable, as PettingZoo's tests do; takes effect at once)."""
        return self.core.max_actions

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ValueError(f"CylinderParallelEnv.max_cycles: got {value!r}; allowed: an integer >= 1")
        self.core.max_actions = value

    def reset(self, seed=None, options=None):
        phase = (options or {}).get("phase")
        if seed is not None:
            self.core.phase_generator.manual_seed(int(seed))
            self._act_space.seed(int(seed))
        self.core.reset_at([0], None if phase is None else [int(phase)])
        self.agents = list(self.possible_agents)
        obs = self._split(self.core.observe())
        info = self.core.summary(0)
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
        shared = self.core.summary(0, info)
        agents = self.agents
        rewards = {a: r for a in agents}
        terminations = {a: term for a in agents}
        truncations = {a: trunc for a in agents}
        infos = {a: dict(shared) for a in agents}
        if term or trunc:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def _split(self, obs_t: torch.Tensor) -> dict:
        self._last_obs = obs_t[0].detach().cpu().numpy().astype(np.float32)
        return {a: self._last_obs[i].copy() for i, a in enumerate(self.possible_agents)}

    def state(self) -> np.ndarray:
        """All node features, for centralised critics: ``(N * F,)`` (``state_format="flat"``) or ``(N, F)``."""
        return self._last_obs.reshape(-1).copy() if self.state_format == "flat" else self._last_obs.copy()

    def graph(self):
        """The current step as a ``torch_geometric.data.Data`` (x, edge_index, pos)."""
        from torch_geometric.data import Data

        return Data(x=self.core.observe()[0], edge_index=self.core.edge_index, pos=self.core.node_positions)

    def render(self, *args, **kwargs):
        """An RGB frame ``(H, W, 3)`` uint8 in ``rgb_array`` mode, else ``None`` (extra arguments, such as the
        ``mode`` some tools still pass, are ignored)."""
        if self.render_mode != "rgb_array":
            return None
        from .render import render_flow

        return render_flow(self.core, 0)

    def close(self):
        pass


    def __getstate__(self):
        """Pickled as its arguments and its run state: the solver (native kernel included) is rebuilt on load."""
        return {"args": self._init_args, "agents": list(self.agents), "last_obs": self._last_obs,
                "run": self.core.run_state(), "act_space": self._act_space}

    def __setstate__(self, data):
        scenario, render_mode, device, compile, cache_dir, layout, graph, state_format, max_cycles, overrides = \
            data["args"]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # warned when first built
            self.__init__(scenario, render_mode, device, compile, cache_dir, layout, graph, state_format, max_cycles,
                          **overrides)
        self.agents, self._last_obs = data["agents"], data["last_obs"]
        self.core.load_run_state(data["run"])
        self._act_space = data["act_space"]


def _control_interval(scenario, episode: dict) -> float:
    from ..scenario import load_scenario

    sc = load_scenario(scenario) if not hasattr(scenario, "episode") else scenario
    return float(episode.get("control_interval", sc.episode.control_interval))


def parallel_env(scenario="cylinder11", **kwargs) -> CylinderParallelEnv:
    """The PettingZoo parallel environment for ``scenario`` (see :class:`CylinderParallelEnv`)."""
    return CylinderParallelEnv(scenario, **kwargs)


def raw_env(scenario="cylinder11", **kwargs):
    """The same environment as a PettingZoo AEC env (agents act in turn; the jets move after the last)."""
    return parallel_to_aec(parallel_env(scenario, **kwargs))


def env(scenario="cylinder11", **kwargs):
    """:func:`raw_env` with PettingZoo's order-enforcing wrapper (the usual ``env()`` of a PettingZoo module)."""
    return wrappers.OrderEnforcingWrapper(raw_env(scenario, **kwargs))
