"""Bank of developed-shedding start states, cached on disk.

A bank holds ``n_phases`` states (default 8) taken at equally spaced phases of
one shedding period of the uncontrolled flow, phase 0 being an upward zero
crossing of ``C_L - <C_L>``. It also stores the uncontrolled statistics and the
symmetric-case drag at the same resolution, which rewards normalise with.

Files are written atomically (temporary file + ``os.replace``), carry
``FORMAT_VERSION``, the solver configuration and a SHA-256 over all of their content
(states, statistics, series, settings), and load with ``torch.load(..., weights_only=True)``.

Example::

    >>> from afc_graph.solver import SolverConfig
    >>> from afc_graph.solver.bank import load_or_generate
    >>> bank = load_or_generate(SolverConfig(cells_per_diameter=10))  # doctest: +SKIP
    >>> bank.states.shape  # doctest: +SKIP
    torch.Size([8, 9, 220, 41])
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from .. import __version__
from ..statistics import summarize
from .atomic import atomic_torch_save
from .cache import CACHE_ENV, default_cache_dir  # noqa: F401  (CACHE_ENV: part of this module's API)
from .config import SolverConfig
from .flow import CylinderFlow, FlowState, diverged_stage
from .geometry import population_shape

FORMAT_VERSION = 3  # 2: states hold post-collision populations; 3: the checksum covers every field


class BankError(ValueError):
    """A bank file is missing, corrupted, of another format version or made for another configuration."""


@dataclass(frozen=True)
class BankSettings:
    """How a bank is generated (part of its cache key).

    Args:
        warmup: t* of uncontrolled flow from the perturbed Poiseuille start before statistics (default 50).
        stats_window: t* over which the uncontrolled statistics are taken (default 20).
        symmetric_time: t* of the symmetric (steady) run; its drag is averaged over the last 10% (default 40).
        n_phases: number of start states over one shedding period (default 8).
    """

    warmup: float = 50.0
    stats_window: float = 20.0
    symmetric_time: float = 40.0
    n_phases: int = 8

    def __post_init__(self) -> None:
        for name in ("warmup", "stats_window", "symmetric_time"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or v <= 0:
                raise ValueError(f"BankSettings.{name}: got {v!r}, allowed: a positive number of t*")
        if not isinstance(self.n_phases, int) or not 1 <= self.n_phases <= 64:
            raise ValueError(f"BankSettings.n_phases: got {self.n_phases!r}, allowed: an integer in [1, 64]")


@dataclass(frozen=True)
class StartBank:
    """Start states and reference statistics for one solver configuration.

    Attributes:
        config: the solver configuration the states belong to.
        settings: how the bank was generated.
        states: ``(n_phases, 9, X, Y)`` populations (float32 on CPU).
        jet_strength: ``(n_phases,)`` applied jet strength of each state (0: uncontrolled).
        phases: ``(n_phases,)`` phase of each state in [0, 1).
        uncontrolled: statistics of the uncontrolled flow (``mean_cd``, ``cl_amplitude``, ``strouhal``, ...).
        symmetric_cd: steady drag of the symmetric case at the same resolution.
        series: ``(2, T)`` uncontrolled C_D, C_L over the statistics window, one value per solver step.
        backend: the solver backend that generated it (``CylinderFlow.backend``; provenance only, not part
            of the cache key: backends agree to round-off; ``"unknown"`` in files written before it was recorded).
    """

    config: SolverConfig
    settings: BankSettings
    states: torch.Tensor
    jet_strength: torch.Tensor
    phases: torch.Tensor
    uncontrolled: dict
    symmetric_cd: float
    series: torch.Tensor
    backend: str = "unknown"

    @property
    def n_phases(self) -> int:
        return self.states.shape[0]

    def reset_at(self, flow: CylinderFlow, state: FlowState, indices, phases) -> FlowState:
        """Replace the flows ``indices`` of ``state`` by bank states ``phases`` (time and jets reset to 0).

        Shapes: ``indices (K,)`` and ``phases (K,)`` integer tensors or sequences.
        """
        if flow.config != self.config:
            raise BankError("StartBank.reset_at: the flow's SolverConfig differs from the bank's")
        idx = torch.as_tensor(indices, dtype=torch.long, device=flow.device).reshape(-1)
        ph = torch.as_tensor(phases, dtype=torch.long).reshape(-1)
        if idx.numel() != ph.numel():
            raise ValueError(f"reset_at: {idx.numel()} indices but {ph.numel()} phases")
        if ph.numel() and (ph.min() < 0 or ph.max() >= self.n_phases):
            raise ValueError(f"reset_at: phases must lie in [0, {self.n_phases - 1}], got {ph.tolist()}")
        f = state.populations.clone()
        f[idx] = self.states[ph].to(f.device, f.dtype)
        q = state.jet_strength.clone()
        q[idx] = 0.0
        step = state.step.clone()
        step[idx] = 0
        return FlowState(f, q, step)

    def initial_state(self, flow: CylinderFlow, phases) -> FlowState:
        """A new batch, one flow per entry of ``phases``."""
        ph = torch.as_tensor(phases, dtype=torch.long).reshape(-1)
        empty = FlowState(torch.empty((ph.numel(), *flow.population_shape), dtype=flow.dtype, device=flow.device),
                          torch.zeros(ph.numel(), dtype=flow.dtype, device=flow.device),
                          torch.zeros(ph.numel(), dtype=torch.long, device=flow.device))
        return self.reset_at(flow, empty, torch.arange(ph.numel()), ph)


# ---------------------------------------------------------------------- generation
def generate(config: SolverConfig, settings: BankSettings | None = None, device="cpu",
             progress: Callable[[str, float, float], None] | None = None, compile: bool = False) -> StartBank:
    """Run the uncontrolled and symmetric cases and collect the start states.

    ``progress(stage, t, t_total)`` is called after every simulated t*.
    """
    settings = settings or BankSettings()
    if not config.cylinder:
        raise ValueError("bank generation needs a cylinder: SolverConfig.cylinder must be true")
    with diverged_stage("bank generation"):
        return _generate(config, settings, device, progress, compile)


def _generate(config: SolverConfig, settings: BankSettings, device, progress, compile) -> StartBank:
    if config.symmetric:
        return _steady_bank(config, settings, device, progress, compile)
    flow = CylinderFlow(config, device=device, compile=compile)
    state = flow.initial_state(1)
    zero = torch.zeros(1, device=flow.device)
    per_unit = config.steps_for(1.0)
    total = settings.warmup + settings.stats_window
    t = 0.0
    drag, lift = [], []
    while t < total - 1e-9:
        chunk = min(1.0, total - t)
        state, rec = flow.advance(state, zero, config.steps_for(chunk))
        t += chunk
        if t > settings.warmup + 1e-9:
            drag.append(rec.drag[0].cpu())
            lift.append(rec.lift[0].cpu())
        if progress:
            progress("uncontrolled", t, total)
    drag_s, lift_s = torch.cat(drag).double().numpy(), torch.cat(lift).double().numpy()
    times = np.arange(1, drag_s.size + 1) * config.dt
    stats = summarize(times, drag_s, lift_s)
    if not np.isfinite(stats["strouhal"]):
        raise RuntimeError("bank generation: no shedding detected in the statistics window; "
                           "increase BankSettings.warmup or SolverConfig.perturbation")

    # Phase 0: next upward zero crossing of C_L - <C_L>, found one step at a time.
    mean_cl = stats["mean_cl"]
    previous = float(lift_s[-1]) - mean_cl
    for _ in range(4 * per_unit * 10):
        state, rec = flow.advance(state, zero, 1, check=False)
        current = float(rec.lift[0, 0]) - mean_cl
        if previous < 0 <= current:
            break
        previous = current
    else:  # pragma: no cover - shedding was detected above
        raise RuntimeError("bank generation: no upward lift zero crossing found")
    period_steps = 1.0 / (stats["strouhal"] * config.dt)
    states, phases = [], []
    done = 0
    for k in range(settings.n_phases):
        target = round(k * period_steps / settings.n_phases)
        if target > done:
            state, _ = flow.advance(state, zero, target - done)
            done = target
        states.append(state.populations[0].float().cpu())
        phases.append(k / settings.n_phases)

    symmetric_cd = symmetric_drag(config, settings.symmetric_time, device=device, progress=progress, compile=compile)
    return StartBank(
        config=config, settings=settings, states=torch.stack(states),
        jet_strength=torch.zeros(settings.n_phases), phases=torch.tensor(phases),
        uncontrolled=stats, symmetric_cd=symmetric_cd,
        series=torch.tensor(np.stack([drag_s, lift_s]), dtype=torch.float32), backend=flow.backend,
    )


def _steady_bank(config: SolverConfig, settings: BankSettings, device, progress, compile=False) -> StartBank:
    """The symmetric case has no shedding: every phase holds the same steady state."""
    flow = CylinderFlow(config, device=device, compile=compile)
    state, drag = _run_steady(flow, settings.symmetric_time, progress)
    n = settings.n_phases
    stats = {"mean_cd": drag, "cd_max": drag, "cd_amplitude": 0.0, "cl_max": 0.0, "cl_amplitude": 0.0,
             "mean_cl": 0.0, "strouhal": float("nan")}
    one = state.populations[0].float().cpu()
    states = one.expand(n, *one.shape).contiguous()
    return StartBank(config, settings, states, torch.zeros(n), torch.arange(n) / n, stats, drag,
                     torch.tensor([[drag], [0.0]], dtype=torch.float32), backend=flow.backend)


def _run_steady(flow: CylinderFlow, duration: float, progress=None):
    state = flow.initial_state(1)
    zero = torch.zeros(1, device=flow.device)
    t, tail = 0.0, []
    while t < duration - 1e-9:
        chunk = min(1.0, duration - t)
        state, rec = flow.advance(state, zero, flow.config.steps_for(chunk))
        t += chunk
        if t >= 0.9 * duration:
            tail.append(rec.drag[0].cpu())
        if progress:
            progress("symmetric", t, duration)
    return state, float(torch.cat(tail).double().mean())


def symmetric_drag(config: SolverConfig, duration: float, device="cpu", progress=None, compile=False) -> float:
    """Steady drag of the symmetric half-domain case at ``config``'s resolution (mean of the last 10%).

    The impulsive start leaves sound ringing in the channel for about 45 t*: at 30 cells/D the
    1 t* means still swing by +-0.003 around 40 t* and settle to 1e-4 from 50 t* on.
    """
    sym = CylinderFlow(dataclasses.replace(config, symmetric=True), device=device, compile=compile)
    return _run_steady(sym, duration, progress)[1]


# ---------------------------------------------------------------------- storage
def cache_key(config: SolverConfig, settings: BankSettings) -> str:
    blob = json.dumps({"format": FORMAT_VERSION, "config": config.to_dict(),
                       "settings": dataclasses.asdict(settings)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def bank_path(config: SolverConfig, settings: BankSettings | None = None, cache_dir=None) -> Path:
    settings = settings or BankSettings()
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return root / f"bank-n{config.cells_per_diameter}-{cache_key(config, settings)}.pt"


#: The fields of a bank file its checksum covers: everything but the checksum itself.
_TENSORS = ("states", "jet_strength", "phases", "series")
_SCALARS = ("format_version", "package_version", "config", "settings", "uncontrolled", "symmetric_cd", "backend")


def _checksum(payload: dict) -> str:
    """SHA-256 over every field of a bank file: the tensors' dtypes, shapes and bytes, then the rest as JSON."""
    h = hashlib.sha256()
    for name in _TENSORS:
        t = payload[name].contiguous()
        h.update(f"{name}:{t.dtype}:{tuple(t.shape)}:".encode())
        h.update(t.numpy().tobytes())
    h.update(json.dumps({k: payload[k] for k in _SCALARS}, sort_keys=True, allow_nan=True).encode())
    return h.hexdigest()


def save(bank: StartBank, path) -> Path:
    """Write ``bank`` to ``path`` atomically."""
    payload = {
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        "config": bank.config.to_dict(),
        "settings": dataclasses.asdict(bank.settings),
        "states": bank.states.contiguous(),
        "jet_strength": bank.jet_strength,
        "phases": bank.phases,
        "uncontrolled": dict(bank.uncontrolled),
        "symmetric_cd": float(bank.symmetric_cd),
        "series": bank.series,
        "backend": bank.backend,
    }
    payload["checksum"] = _checksum(payload)
    return atomic_torch_save(payload, path)


def load(path, config: SolverConfig | None = None) -> StartBank:
    """Load and verify a bank file; ``config``, when given, must match the file's."""
    path = Path(path)
    if not path.exists():
        raise BankError(f"bank file {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise BankError(f"bank file {path} is unreadable or corrupted ({type(exc).__name__}: {exc}); "
                        "delete it to regenerate") from exc
    if not isinstance(data, dict) or "format_version" not in data:
        raise BankError(f"bank file {path} is not an afc-graph start-state bank")
    if data["format_version"] != FORMAT_VERSION:
        raise BankError(f"bank file {path} has format version {data['format_version']}, "
                        f"this afc-graph reads version {FORMAT_VERSION}; delete it to regenerate")
    try:
        file_config = SolverConfig.from_dict(data["config"])
        settings = BankSettings(**data["settings"])
        states = data["states"]
        ok = _checksum(data) == data["checksum"]
    except Exception as exc:
        raise BankError(f"bank file {path} is malformed ({type(exc).__name__}: {exc}); delete it to regenerate") \
            from exc
    if not ok:
        raise BankError(f"bank file {path} failed its checksum (corrupted); delete it to regenerate")
    if config is not None and file_config != config:
        diff = {k: (v, getattr(config, k)) for k, v in file_config.to_dict().items() if getattr(config, k) != v}
        raise BankError(f"bank file {path} was made for another solver configuration: (file, expected) = {diff}")
    shape = population_shape(file_config)
    if tuple(states.shape[1:]) != shape or not bool(torch.isfinite(states).all()):
        raise BankError(f"bank file {path}: states of shape {tuple(states.shape)} do not fit the configuration "
                        f"(expected (n, {', '.join(map(str, shape))}), finite)")
    return StartBank(file_config, settings, states, data["jet_strength"], data["phases"],
                     dict(data["uncontrolled"]), float(data["symmetric_cd"]), data["series"],
                     str(data.get("backend", "unknown")))


def load_or_generate(config: SolverConfig, settings: BankSettings | None = None, cache_dir=None, device="cpu",
                     progress=None, compile: bool = False) -> StartBank:
    """The cached bank for ``config``, generated and cached first if missing.

    A cached file that fails verification raises :class:`BankError` (it is not silently replaced).
    """
    settings = settings or BankSettings()
    path = bank_path(config, settings, cache_dir)
    if path.exists():
        return load(path, config)
    bank = generate(config, settings, device=device, progress=progress, compile=compile)
    try:
        save(bank, path)
    except OSError as exc:  # a read-only or full cache: the bank just made is still good for this run
        import warnings

        warnings.warn(f"could not cache the start-state bank at {path} ({exc.strerror or exc}); using it "
                      f"uncached (set ${CACHE_ENV} to a writable directory to keep it)", RuntimeWarning, stacklevel=2)
    return bank
