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


def __getattr__(name):
    """``afc_graph.envs`` (and the rest of the subpackages) on first use, without importing them up front."""
    if name in ("envs", "solver", "invariance", "validation"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'afc_graph' has no attribute {name!r}")


def _register_gymnasium() -> None:
    """``gymnasium.make("afc_graph/CylinderSingle-v0")`` after ``import afc_graph`` (the module loads on use)."""
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - gymnasium comes with pettingzoo
        return
    if "afc_graph/CylinderSingle-v0" not in gymnasium.registry:
        gymnasium.register(id="afc_graph/CylinderSingle-v0",
                           entry_point="afc_graph.envs.gymnasium_env:CylinderGymEnv")


_register_gymnasium()

__all__ = ["Scenario", "ScenarioError", "available_scenarios", "load_scenario", "make_env", "parallel_env"]
