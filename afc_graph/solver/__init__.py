"""Batched lattice-Boltzmann flow solver (torch, with a native C kernel for the CPU step; no RL imports)."""

from .config import DEFAULT_CELLS_PER_DIAMETER, DEFAULT_LATTICE_VELOCITY, ConfigError, SolverConfig
from .flow import CylinderFlow, FlowState, ProbeStencil, SimulationDiverged, StepRecord
from .geometry import Geometry, build_geometry

__all__ = [
    "DEFAULT_CELLS_PER_DIAMETER", "DEFAULT_LATTICE_VELOCITY", "ConfigError", "CylinderFlow", "FlowState", "Geometry",
    "ProbeStencil", "SimulationDiverged", "SolverConfig", "StepRecord", "build_geometry",
]
