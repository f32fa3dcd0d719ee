"""afc-graph: the jet-controlled cylinder as a multi-agent RL environment with graph observations.

Layers, one direction: ``afc_graph.solver`` (batched torch physics) -> scenarios, layouts, graphs,
rewards -> ``afc_graph.envs`` (PettingZoo and tensor adapters).
"""

__version__ = "0.1.0"

from .scenario import Scenario, ScenarioError, available_scenarios, load_scenario  # noqa: E402


def parallel_env(scenario="cylinder11", **kwargs):
    """PettingZoo ``ParallelEnv`` of ``scenario`` (see :class:`afc_graph.envs.CylinderParallelEnv`)."""
    from .envs import parallel_env as make

    return make(scenario, **kwargs)


def make_env(scenario="cylinder11", num_envs: int = 1, device="cpu", **kwargs):
    """Batched tensor environment of ``scenario`` (see :class:`afc_graph.envs.CylinderEnv`)."""
    from .envs import CylinderEnv

    return CylinderEnv(scenario, num_envs=num_envs, device=device, **kwargs)


__all__ = ["Scenario", "ScenarioError", "available_scenarios", "load_scenario", "make_env", "parallel_env"]
