"""Single-agent Gymnasium environment: the centralised view of Rabault et al.'s original set-up.

One agent sees every probe (observation ``(N * F,)``, the node features of all probes, flattened) and
commands the jets (action ``(1,)`` in [-1, 1], times ``jets.max_strength`` Q_ref). Registered as
``afc_graph/CylinderSingle-v0`` (:data:`ENV_ID`) when :mod:`afc_graph` is imported::

    >>> import gymnasium, afc_graph                                     # doctest: +SKIP
    >>> env = gymnasium.make("afc_graph/CylinderSingle-v0", t_end=2.0)   # doctest: +SKIP

Rewards, seeding, the observation bounds and the info keys are those of the PettingZoo env
(:class:`~afc_graph.envs.pettingzoo_env.CylinderParallelEnv`); ``terminated`` is never set (the flow has no
terminal state), ``truncated`` at ``episode.t_end``.
"""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import torch
from gymnasium import spaces

from .tensor_env import CylinderEnv

ENV_ID = "afc_graph/CylinderSingle-v0"


class CylinderGymEnv(gymnasium.Env):
    """One flow of a scenario, one agent (see the module docstring).

    Args:
        scenario: scenario name, path or :class:`~afc_graph.scenario.Scenario`.
        render_mode: ``None`` or ``"rgb_array"``.
        device, compile, cache_dir: as for :class:`CylinderEnv` (``compile=True``: the native kernel on the CPU).
        **overrides: scenario overrides.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, scenario="cylinder11", render_mode: str | None = None, device="cpu", compile: bool | str = True,
                 cache_dir=None, **overrides):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"CylinderGymEnv.render_mode: got {render_mode!r}; allowed: None, 'rgb_array'")
        self.render_mode = render_mode
        self._init_args = (scenario, render_mode, device, compile, cache_dir, overrides)
        self.core = CylinderEnv(scenario, 1, device=device, compile=compile, cache_dir=cache_dir, **overrides)
        self.core.phase_generator.manual_seed(int(np.random.SeedSequence().entropy % 2**63))
        low, high = (b.astype(np.float32).reshape(-1) for b in self.core.observation_bounds())
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.core.phase_generator.manual_seed(int(seed))
            self.action_space.seed(int(seed))
        phase = (options or {}).get("phase")
        self.core.reset_at([0], None if phase is None else [int(phase)])
        return self._observation(), self.core.summary(0)

    def step(self, action):
        a = np.asarray(action, dtype=np.float32)
        if a.size != 1:
            raise ValueError(f"CylinderGymEnv.step: the action has shape {a.shape}; allowed: one number, shape (1,)")
        obs, reward, terminated, truncated, info = self.core.step(torch.as_tensor(a.reshape(1)))
        return (self._observation(obs), float(reward[0]), bool(terminated[0]), bool(truncated[0]),
                self.core.summary(0, info))

    def _observation(self, obs: torch.Tensor | None = None) -> np.ndarray:
        obs = self.core.observe() if obs is None else obs
        return obs[0].detach().cpu().numpy().astype(np.float32).reshape(-1)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_flow

        return render_flow(self.core, 0)

    def __getstate__(self):
        """Pickled as its arguments and its run state; the solver (native kernel included) is rebuilt on load."""
        return {"args": self._init_args, "run": self.core.run_state()}

    def __setstate__(self, data):
        scenario, render_mode, device, compile, cache_dir, overrides = data["args"]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # warned when first built
            self.__init__(scenario, render_mode, device, compile, cache_dir, **overrides)
        self.core.load_run_state(data["run"])
