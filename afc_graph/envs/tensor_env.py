"""Batched tensor environment over B flows (VMAS-like): observations ``(B, N, F)``, rewards ``(B,)``.

No hidden auto-reset: a truncated flow keeps running until ``reset_at`` restarts it.

Example::

    >>> import torch
    >>> from afc_graph.envs import CylinderEnv
    >>> env = CylinderEnv("cylinder11", num_envs=4, t_end=1.0)  # doctest: +SKIP
    >>> obs = env.reset(seed=0)                                  # doctest: +SKIP
    >>> obs, reward, terminated, truncated, info = env.step(torch.zeros(4))  # doctest: +SKIP
"""

from __future__ import annotations

import numpy as np
import torch

from ..accuracy import warn_if_inaccurate
from ..graphs import ProbeGraph
from ..layouts import ProbeLayout
from ..rewards import DragLiftReward
from ..scenario import Scenario, load_scenario
from ..solver import CylinderFlow
from ..solver.bank import load_or_generate
from ..solver.flow import DENSITY_RANGE, diverged_stage
from ..solver.lattice import CS2


class CylinderEnv:
    """Batched environment of one scenario.

    Args:
        scenario: a :class:`Scenario` or a scenario name / path (``overrides`` apply then).
        num_envs: number of flows B.
        device, dtype: placement of the solver and all returned tensors.
        compile: solver backend, as ``CylinderFlow(compile=...)``: True (default: the native kernel on the CPU,
            ``torch.compile`` elsewhere, each falling back with a warning), False (eager torch),
            ``"native"``, ``"inductor"``.
        cache_dir: start-state bank cache (default: the user's cache directory).
        layout, graph: replace the scenario's probe layout and graph (invariance experiments).
        start_bank: a :class:`~afc_graph.solver.bank.StartBank` to start from instead of the cached one (it
            must belong to the scenario's solver configuration; rollout workers get the learner's this way).
            (``bank=...`` stays the scenario override of the ``[bank]`` settings.)
        **overrides: scenario overrides (``t_end=2.0``, ``cells_per_diameter=12``, ...).

    Shapes:
        observations ``(B, N, F)``; actions ``(B,)`` (jet command in [-1, 1]) or ``(B, N)`` / ``(B, N, 1)``
        (per-probe contributions, averaged); rewards, terminated, truncated ``(B,)``.
    """

    def __init__(self, scenario: Scenario | str = "cylinder11", num_envs: int = 1, device="cpu",
                 dtype=torch.float32, compile: bool | str = True, cache_dir=None, layout: ProbeLayout | None = None,
                 graph: ProbeGraph | None = None, start_bank=None, **overrides):
        self.scenario = load_scenario(scenario, **overrides) if isinstance(scenario, (str, bytes)) or \
            hasattr(scenario, "__fspath__") else scenario
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"CylinderEnv.num_envs: got {num_envs!r}; allowed: an integer >= 1")
        sc = self.scenario
        config = sc.solver_config()
        warn_if_inaccurate(config)
        self.num_envs = num_envs
        self.cache_dir = cache_dir
        self.flow = CylinderFlow(config, device=device, dtype=dtype, compile=compile)
        self.device, self.dtype = self.flow.device, dtype
        if start_bank is not None and start_bank.config != config:
            raise ValueError("CylinderEnv.start_bank: the bank belongs to another solver configuration than the "
                             "scenario's")
        self.bank = start_bank if start_bank is not None else load_or_generate(
            config, sc.bank.settings(), cache_dir=cache_dir, compile=compile)
        self.layout = layout if layout is not None else sc.layout()
        self.probe_graph = graph if graph is not None else sc.probe_graph(self.layout)
        if self.probe_graph.num_nodes != self.layout.num_probes:
            raise ValueError(f"CylinderEnv: graph has {self.probe_graph.num_nodes} nodes for "
                             f"{self.layout.num_probes} probes")
        geo = self.flow.geometry
        centre = np.array(geo.cylinder_position)
        aligned = self.layout.flow_aligned()
        self.node_positions = torch.as_tensor(aligned, dtype=dtype, device=self.device)  # (N, 2)
        self.stencil = self.flow.probe_stencil(aligned + centre)
        self.edge_index = self.probe_graph.edge_index(self.device)
        self.steps_per_action = config.steps_for(sc.episode.control_interval)
        self.max_actions = max(1, round(sc.episode.t_end / sc.episode.control_interval))
        self.max_strength = sc.jets.max_strength * geo.q_ref  # Q at action +1, U_b D units
        r = sc.reward
        cd_nc = self.bank.uncontrolled["mean_cd"] if r.cd_uncontrolled == "bank" else r.cd_uncontrolled
        cd_min = self.bank.symmetric_cd if r.cd_min == "bank" else r.cd_min
        if r.kind == "relative_drag" and not cd_nc > cd_min:
            raise ValueError(
                f"{sc.source}: reward.cd_uncontrolled ({cd_nc:.4f}) must exceed reward.cd_min ({cd_min:.4f}) for "
                "the relative_drag reward; at this resolution the bank's values do not; set them explicitly "
                "in [reward] or use kind = \"rabault\"")
        self.reward_fn = DragLiftReward(r.kind, r.alpha, r.ema_time, config.dt, cd_nc, cd_min, num_envs,
                                        self.device, dtype, lift_ema_time=r.lift_ema_time or None)
        self._phases_allowed = torch.tensor(sc.episode.start_phases, dtype=torch.long)
        #: draws the start phases; its state is part of a training checkpoint
        self.phase_generator = torch.Generator().manual_seed(0)
        self.pressure_reference = torch.zeros(self.layout.num_probes, dtype=dtype, device=self.device)
        if sc.observation.pressure_reference == "uncontrolled_mean":
            states = self.bank.initial_state(self.flow, range(self.bank.n_phases))
            self.pressure_reference = self.flow.probe_pressure(states, self.stencil).mean(0)
        self.state = self.bank.initial_state(self.flow, torch.zeros(num_envs, dtype=torch.long))
        self.action_count = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.phase = torch.zeros(num_envs, dtype=torch.long)

    # ------------------------------------------------------------------ API
    @property
    def num_nodes(self) -> int:
        return self.layout.num_probes

    @property
    def num_features(self) -> int:
        return self.scenario.observation.num_features

    def feature_index(self, name: str) -> slice:
        """The columns of node feature ``name`` (``"pressure"``: Δp, ``"position"``: x*, y*) in the observations."""
        columns = self.scenario.observation.columns()
        if name not in columns:
            raise ValueError(f"CylinderEnv.feature_index: {name!r} is not an observed feature; this scenario's "
                             f"observation.features: {list(columns)}")
        return columns[name]

    def summary(self, index: int, info: dict | None = None) -> dict:
        """Flow ``index`` as plain numbers: its start phase, t*, C_D and C_L (means over the last control
        interval, from a :meth:`step`'s ``info``; without one, before any step, the uncontrolled means from
        the bank) and Q / Q_ref. The adapters' info dicts, the same keys at reset and at every step."""
        if info is None:
            stats = self.bank.uncontrolled
            return {"phase": int(self.phase[index]), "time": 0.0, "drag": float(stats["mean_cd"]),
                    "lift": float(stats["mean_cl"]), "jet_strength": 0.0}
        return {"phase": int(self.phase[index]), "time": float(info["time"][index]),
                "drag": float(info["drag_mean"][index]), "lift": float(info["lift_mean"][index]),
                "jet_strength": float(info["jet_strength"][index])}

    def run_state(self) -> dict:
        """What changes while the env runs (flows, step counts, phases, the phase generator, the reward's
        averages): with the scenario it rebuilds an equal env (the adapters pickle this way)."""
        return {"state": self.state, "action_count": self.action_count, "phase": self.phase,
                "generator": self.phase_generator.get_state(),
                "reward": (self.reward_fn.mean_drag, self.reward_fn.mean_lift)}

    def load_run_state(self, data: dict) -> None:
        self.state, self.action_count, self.phase = data["state"], data["action_count"], data["phase"]
        self.phase_generator.set_state(data["generator"])
        self.reward_fn.mean_drag, self.reward_fn.mean_lift = data["reward"]

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds ``(N, F)`` (low, high) of every observation a flow in the solver's physical range can give.

        Pressure: the density stays in ``DENSITY_RANGE`` or the step raises
        :class:`~afc_graph.solver.SimulationDiverged`, so ``|p| <= c_s^2 max|rho - 1| / U^2``, less the node's
        reference, over ``observation.pressure_scale``; positions: the node's own.
        """
        obs = self.scenario.observation
        u = self.flow.config.lattice_velocity
        p_max = CS2 * max(abs(r - 1.0) for r in DENSITY_RANGE) / u**2
        ref = self.pressure_reference.double().cpu().numpy()
        pos = self.node_positions.double().cpu().numpy()
        lows, highs = [], []
        for feature in obs.features:
            if feature == "pressure":
                lows.append(((-p_max - ref) / obs.pressure_scale)[:, None])
                highs.append(((p_max - ref) / obs.pressure_scale)[:, None])
            else:
                lows.append(pos)
                highs.append(pos)
        return np.concatenate(lows, axis=1), np.concatenate(highs, axis=1)

    def reset(self, seed: int | None = None) -> torch.Tensor:
        """Restart every flow at a bank phase drawn from ``episode.start_phases`` (seeded if ``seed`` given)."""
        if seed is not None:
            self.phase_generator.manual_seed(int(seed))
        self.reset_at(torch.arange(self.num_envs))
        return self.observe()

    def draw_phases(self, count: int) -> torch.Tensor:
        """``count`` start phases drawn from ``episode.start_phases`` with :attr:`phase_generator` (as a reset does)."""
        pick = torch.randint(len(self._phases_allowed), (count,), generator=self.phase_generator)
        return self._phases_allowed[pick]

    def reset_at(self, indices, phases=None) -> None:
        """Restart the flows ``indices`` at bank ``phases`` (default: drawn from the allowed phases)."""
        idx = torch.as_tensor(indices, dtype=torch.long).reshape(-1)
        if phases is None:
            phases = self.draw_phases(idx.numel())
        phases = torch.as_tensor(phases, dtype=torch.long).reshape(-1)
        self.state = self.bank.reset_at(self.flow, self.state, idx.to(self.device), phases)
        self.phase[idx] = phases
        self.action_count[idx.to(self.device)] = 0
        self.reward_fn.reset(idx.to(self.device))

    def step(self, actions: torch.Tensor):
        """Apply one control interval. Returns ``obs, reward, terminated, truncated, info``."""
        command = self.jet_command(actions)
        with diverged_stage("rollout"):
            self.state, record = self.flow.advance(self.state, command, self.steps_per_action)
        reward = self.reward_fn.update(record.drag, record.lift)
        self.action_count += 1
        truncated = self.action_count >= self.max_actions
        terminated = torch.zeros_like(truncated)
        info = {
            "drag": record.drag[:, -1], "lift": record.lift[:, -1],
            "drag_mean": record.drag.mean(1), "lift_mean": record.lift.mean(1),
            "jet_strength": record.jet_strength[:, -1] / self.flow.geometry.q_ref,  # Q / Q_ref
            "time": self.flow.time(self.state),
            "record": record,
        }
        return self.observe(), reward, terminated, truncated, info

    def jet_command(self, actions) -> torch.Tensor:
        """Jet mass flux Q_1 ``(B,)`` for actions in [-1, 1]: ``(B,)``, ``(B, 1)``, ``(B, N)`` or ``(B, N, 1)``.

        Each action is clipped to [-1, 1] first, so that per-probe contributions are bounded one by one
        before they are averaged (one agent at +21 cannot outvote ten at -1).
        """
        a = torch.as_tensor(actions, dtype=self.dtype, device=self.device)
        if not bool(torch.isfinite(a).all()):
            raise ValueError("CylinderEnv.step: actions contain non-finite values")
        a = a.clamp(-1.0, 1.0)
        if a.dim() == 3 and a.shape[-1] == 1:
            a = a[..., 0]
        if a.dim() == 2 and a.shape[1] == self.num_nodes and self.num_nodes > 1:
            a = a.mean(1)  # mean of the probe agents' contributions (see docs/environment.md)
        elif a.dim() == 2 and a.shape[1] == 1:
            a = a[:, 0]
        if a.shape != (self.num_envs,):
            raise ValueError(f"CylinderEnv.step: actions of shape {tuple(a.shape)}; allowed: ({self.num_envs},), "
                             f"({self.num_envs}, 1), ({self.num_envs}, {self.num_nodes}) or "
                             f"({self.num_envs}, {self.num_nodes}, 1)")
        return a * self.max_strength

    def observe(self) -> torch.Tensor:
        """Node features ``(B, N, F)`` in the order of ``observation.features``."""
        obs = self.scenario.observation
        parts = []
        for feature in obs.features:
            if feature == "pressure":
                p = self.flow.probe_pressure(self.state, self.stencil)
                parts.append(((p - self.pressure_reference) / obs.pressure_scale)[..., None])
            else:
                parts.append(self.node_positions.expand(self.num_envs, -1, -1))
        return torch.cat(parts, dim=-1)

    def graph(self):
        """Batched graph form: ``(x (B, N, F), edge_index (2, 2E))``."""
        return self.observe(), self.edge_index

    def with_layout(self, layout: ProbeLayout, graph: ProbeGraph | None = None) -> "CylinderEnv":
        """A new environment on the same scenario and bank with another probe layout (and graph)."""
        return CylinderEnv(self.scenario, self.num_envs, self.device, self.dtype, layout=layout, graph=graph,
                           cache_dir=self.cache_dir)
