"""Scenario files: one TOML file describes a whole experiment.

Sections: ``[flow]``, ``[jets]``, ``[episode]``, ``[probes]`` (with ``[[probes.groups]]``),
``[graph]``, ``[observation]``, ``[reward]``, ``[bank]``; top-level ``name`` and
``description``. Every section and field has a default, so a file only states what
differs. Loading validates everything and raises :class:`ScenarioError` naming the
file, the field and what is allowed. See ``docs/scenarios.md``.

Example::

    >>> from afc_graph import load_scenario
    >>> sc = load_scenario("cylinder11", t_end=2.0)
    >>> sc.layout().num_probes, sc.episode.t_end
    (11, 2.0)
"""

from __future__ import annotations

import dataclasses
import math
import sys
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from . import layouts
from .graphs import CONNECTIVITIES, ProbeGraph, build_graph
from .solver import ConfigError, SolverConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: The shipped scenario files: the top-level ``scenarios/`` folder, packaged as ``afc_graph.scenarios``.
SCENARIO_DIR = Path(str(resources.files("afc_graph.scenarios")))
PROBE_KINDS = {
    "points": {"coords": list},
    "grid": {"x": list, "y": list},
    "ring": {"radius": float, "count": int, "start_deg": float},
    "random": {"count": int, "seed": int, "x_range": list, "y_range": list, "min_radius": float,
               "min_spacing": float},
    "rabault151": {},
}


#: Bounds that keep the work of loading and running a scenario bounded (no hang, no giant allocation).
LIMITS = {
    "file_bytes": 256 * 1024,  # a scenario file; the shipped ones are below 2 KiB
    "name_chars": 100,
    "description_chars": 2000,
    "probes": 1000,  # in all groups together (rabault151 has 151)
    "t_end": 10000.0,  # t* of an episode
    "time_constant": 10.0,  # t* of the jet smoothing
    "pressure_scale": (1e-6, 1e6),
    "random_attempts": 200_000,  # candidate points drawn by a random probe group
}


#: The fast grid preset: ``[flow]`` values of the RL scenarios before they moved to the refined grid
#: (10 cells/D uniform at lattice velocity 0.05 with the standard equilibrium: about 25 times cheaper, and
#: 8-11% off in drag; the env warns). Apply it with ``load_scenario(name, flow=FAST_GRID)``,
#: ``make_env(..., flow=FAST_GRID)`` or the ``--fast-grid`` flag of ``afc-graph train`` and ``afc-graph bank``.
FAST_GRID = {"cells_per_diameter": 10, "lattice_velocity": 0.05, "refinement_ends": [], "refinement_box": [],
             "equilibrium": "compressible", "bulk_viscosity_ratio": 10.0}


def grid_of(config) -> dict:
    """The discretisation of a ``SolverConfig`` as ``[flow]`` overrides (the fields :data:`FAST_GRID` sets,
    the equilibrium among them).

    Applied to another scenario, it puts that scenario's geometry on the same grid: what a policy trained
    on one scenario meets when it is moved to another (layout transfer, reflection on the centred case).
    """
    return {name: list(value) if isinstance(value, tuple) else value
            for name, value in ((k, getattr(config, k)) for k in FAST_GRID)}

#: Largest ``jets.max_strength`` (fraction of Q_ref) that ran stably, per (cells per diameter, lattice
#: velocity; a refined grid counts as its finest block, 40:0.03:5,10 measured the same 0.15 with either
#: equilibrium): constant and bang-bang jets from a developed flow for 20 t*
#: (``benchmarks/jet_stability.py``; docs/reliability.md). The next strength tried diverged within 1.7 t*.
MAX_STABLE_JET_STRENGTH = {(10, 0.05): 0.25, (20, 0.03): 0.2, (40, 0.03): 0.15}


def stable_jet_limit(config: SolverConfig) -> float:
    """The largest stable jet strength measured for ``config``'s grid; the smallest measured one elsewhere."""
    key = (config.cells_per_diameter, config.lattice_velocity)
    return MAX_STABLE_JET_STRENGTH.get(key, min(MAX_STABLE_JET_STRENGTH.values()))


class ScenarioError(ValueError):
    """A scenario file or override is invalid; the message names the file and the field."""


_SOLVER_DEFAULTS = SolverConfig()


@dataclass(frozen=True)
class JetSpec:
    """Jets: angular width, maximum |Q| as a fraction of Q_ref, smoothing time constant in t*.

    ``width_deg`` and ``time_constant`` are the solver's ``jet_width_deg`` and ``jet_time_constant``
    (their defaults are the solver's).
    """

    width_deg: float = _SOLVER_DEFAULTS.jet_width_deg
    max_strength: float = 0.067
    time_constant: float = _SOLVER_DEFAULTS.jet_time_constant


@dataclass(frozen=True)
class EpisodeSpec:
    """Control interval and episode length in t*; bank phases episodes may start from."""

    control_interval: float = 0.25
    t_end: float = 20.0
    start_phases: tuple = (0, 1, 2, 3, 4, 5, 6, 7)


@dataclass(frozen=True)
class ProbeSpec:
    """Probe groups (concatenated in order), the frame they are stated in, duplicate policy."""

    groups: tuple = ()
    frame_angle_deg: float = 0.0
    allow_duplicates: bool = False


@dataclass(frozen=True)
class GraphSpec:
    """Connectivity: ``edges`` (explicit list), ``knn`` (k), ``radius`` (radius) or ``delaunay``."""

    connectivity: str = "knn"
    k: int = 4
    radius: float = 1.0
    edges: tuple = ()


@dataclass(frozen=True)
class ObservationSpec:
    """Node features and the pressure normalisation ``(p - p_ref) / pressure_scale``.

    ``pressure_reference``: ``"outlet"`` (p_ref = 0, the outlet pressure) or
    ``"uncontrolled_mean"`` (p_ref = the probe's mean pressure over the bank's states).
    """

    features: tuple = ("pressure", "position")
    pressure_reference: str = "outlet"
    pressure_scale: float = 1.0

    def columns(self) -> dict:
        """The node-feature columns of each feature, ``{name: slice}``, in the order of ``features``."""
        return feature_columns(self.features)

    @property
    def num_features(self) -> int:
        """Node-feature columns in all."""
        return sum(FEATURE_WIDTHS[name] for name in self.features)


#: Columns each node feature takes: the pressure Δp, the flow-aligned position (x*, y*).
FEATURE_WIDTHS = {"pressure": 1, "position": 2}


def feature_columns(features) -> dict:
    """``{name: slice}`` of the node-feature columns for ``features`` listed in this order."""
    out, start = {}, 0
    for name in features:
        out[name] = slice(start, start + FEATURE_WIDTHS[name])
        start += FEATURE_WIDTHS[name]
    return out


@dataclass(frozen=True)
class RewardSpec:
    """``relative_drag`` (the paper's) or ``rabault`` (``-<C_D> - alpha |<C_L>|``).

    ``cd_uncontrolled`` and ``cd_min`` are numbers or ``"bank"`` (the bank's uncontrolled
    mean drag and symmetric-case drag at the scenario's resolution).
    """

    kind: str = "relative_drag"
    alpha: float = 0.2
    ema_time: float = 0.25
    #: time constant of the lift's average in t*; 0: ``ema_time``. The short default follows the shedding's
    #: lift almost instantly, so |<C_L>| costs a steady lift no more than the oscillation it replaces; one
    #: shedding period (about 3.3 t*) averages the oscillation out and penalises a steady lift
    lift_ema_time: float = 0.0
    cd_uncontrolled: typing.Union[float, str] = "bank"
    cd_min: typing.Union[float, str] = "bank"


@dataclass(frozen=True)
class BankSpec:
    """Start-state bank generation (see :class:`afc_graph.solver.bank.BankSettings`)."""

    warmup: float = 50.0
    stats_window: float = 20.0
    symmetric_time: float = 40.0
    n_phases: int = 8

    def settings(self):
        """The :class:`~afc_graph.solver.bank.BankSettings` these fields describe."""
        from .solver.bank import BankSettings

        return BankSettings(warmup=self.warmup, stats_window=self.stats_window, symmetric_time=self.symmetric_time,
                            n_phases=self.n_phases)


#: The ``[flow]`` table is the solver configuration itself: any :class:`SolverConfig` field but the jets'
#: two (stated in ``[jets]``), with the solver's defaults (the accurate grid, docs/validation.md).
SECTIONS = {"flow": SolverConfig, "jets": JetSpec, "episode": EpisodeSpec, "probes": ProbeSpec, "graph": GraphSpec,
            "observation": ObservationSpec, "reward": RewardSpec, "bank": BankSpec}


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str = ""
    flow: SolverConfig = field(default_factory=SolverConfig)
    jets: JetSpec = field(default_factory=JetSpec)
    episode: EpisodeSpec = field(default_factory=EpisodeSpec)
    probes: ProbeSpec = field(default_factory=ProbeSpec)
    graph: GraphSpec = field(default_factory=GraphSpec)
    observation: ObservationSpec = field(default_factory=ObservationSpec)
    reward: RewardSpec = field(default_factory=RewardSpec)
    bank: BankSpec = field(default_factory=BankSpec)
    source: str = "<inline>"

    def solver_config(self) -> SolverConfig:
        """The ``[flow]`` table with the jets' width and time constant from ``[jets]``."""
        return dataclasses.replace(self.flow, jet_width_deg=self.jets.width_deg,
                                   jet_time_constant=self.jets.time_constant)

    def layout(self) -> layouts.ProbeLayout:
        """The probe layout in its stated frame."""
        parts = [_probe_group(g) for g in self.probes.groups]
        combined = layouts.combine(*parts)
        return layouts.ProbeLayout(combined.positions, self.probes.frame_angle_deg)

    def probe_graph(self, layout: layouts.ProbeLayout | None = None) -> ProbeGraph:
        layout = layout or self.layout()
        g = self.graph
        return build_graph(layout.flow_aligned(), g.connectivity, edges=g.edges, k=g.k, radius=g.radius)

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out.pop("source")
        for name in _JET_FIELDS:  # stated in [jets]
            out["flow"].pop(name)
        return out


def _probe_group(group: dict) -> layouts.ProbeLayout:
    kind = group["kind"]
    args = {k: v for k, v in group.items() if k != "kind"}
    if kind == "points":
        return layouts.points(args["coords"])
    if kind == "grid":
        return layouts.grid(args["x"], args["y"])
    if kind == "ring":
        return layouts.ring(args["radius"], args["count"], args.get("start_deg", 0.0))
    if kind == "random":
        return layouts.random_layout(**args)
    return layouts.rabault151()


# ---------------------------------------------------------------------- loading
def available_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(name_or_path="cylinder11", **overrides) -> Scenario:
    """Load a shipped scenario by name, or a TOML file by path, then apply ``overrides``.

    Overrides are ``section={field: value}`` tables or bare field names that occur in
    exactly one section (``t_end=2.0``, ``cells_per_diameter=12``).
    """
    path = Path(name_or_path)
    if path.suffix != ".toml" and not path.exists():
        path = SCENARIO_DIR / f"{name_or_path}.toml"
    if not path.exists():
        raise ScenarioError(f"scenario {name_or_path!r} not found; shipped scenarios: "
                            f"{', '.join(available_scenarios())}, or give a path to a .toml file")
    size = path.stat().st_size
    if size > LIMITS["file_bytes"]:
        raise ScenarioError(f"{path}: {size} bytes; allowed: a scenario file of at most {LIMITS['file_bytes']} bytes")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start}); allowed: a TOML file "
                            "in UTF-8") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from exc
    return scenario_from_dict(data, source=str(path), overrides=overrides)


def scenario_from_dict(data: dict, source: str = "<inline>", overrides: dict | None = None) -> Scenario:
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for key, value in (overrides or {}).items():
        if key in SECTIONS:
            if not isinstance(value, dict):
                raise ScenarioError(f"{source}: override {key}=...: a table of fields is expected")
            data.setdefault(key, {}).update(value)
            continue
        owners = [s for s, cls in SECTIONS.items() if key in {f.name for f in dataclasses.fields(cls)}]
        if len(owners) != 1:
            raise ScenarioError(f"{source}: override {key!r} is {'ambiguous' if owners else 'unknown'}; use "
                                f"section={{field: value}} with a section of {sorted(SECTIONS)}")
        data.setdefault(owners[0], {})[key] = value
    top = {"name", "description", *SECTIONS}
    unknown = sorted(set(data) - top)
    if unknown:
        raise ScenarioError(f"{source}: unknown top-level key(s) {unknown}; allowed: {sorted(top)}")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not 0 < len(name) <= LIMITS["name_chars"]:
        raise ScenarioError(f"{source}: name: got {_short(name)}; allowed: a non-empty string of at most "
                            f"{LIMITS['name_chars']} characters")
    description = data.get("description", "")
    if not isinstance(description, str) or len(description) > LIMITS["description_chars"]:
        raise ScenarioError(f"{source}: description: got {_short(description)}; allowed: a string of at most "
                            f"{LIMITS['description_chars']} characters")
    sections = {}
    for sec, cls in SECTIONS.items():
        table = data.get(sec, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"{source}: [{sec}] must be a table, got {type(table).__name__}")
        sections[sec] = _build(cls, table, f"{source}: [{sec}]")
    scenario = Scenario(name=name, description=description, source=source, **sections)
    _validate(scenario)
    return scenario


#: Solver fields that a scenario states in ``[jets]`` instead of ``[flow]``.
_JET_FIELDS = {"jet_width_deg": "jets.width_deg", "jet_time_constant": "jets.time_constant"}


def _build(cls, table: dict, where: str):
    fields = {f.name: f for f in dataclasses.fields(cls) if not (cls is SolverConfig and f.name in _JET_FIELDS)}
    hints = typing.get_type_hints(cls)
    moved = sorted(set(table) & set(_JET_FIELDS)) if cls is SolverConfig else []
    if moved:
        raise ScenarioError(f"{where}: {moved} belong in [jets]; allowed there: {[_JET_FIELDS[k] for k in moved]}")
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ScenarioError(f"{where}: unknown field(s) {unknown}; allowed: {sorted(fields)}")
    values = {}
    for key, value in table.items():
        values[key] = _coerce(value, hints[key], f"{where}.{key}")
    if cls is not SolverConfig:
        return cls(**values)
    try:
        return cls(**values)
    except ConfigError as exc:
        raise ScenarioError(f"{where} {exc}") from exc


def _coerce(value, hint, where):
    def fail(allowed):
        raise ScenarioError(f"{where}: got {value!r} ({type(value).__name__}); allowed: {allowed}")

    if hint is bool:
        return value if isinstance(value, bool) else fail("true or false")
    if hint is int:
        return value if isinstance(value, int) and not isinstance(value, bool) else fail("an integer")
    if hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            return float(value)
        fail("a finite number")
    if hint is str:
        return value if isinstance(value, str) else fail("a string")
    if hint is tuple:
        if isinstance(value, (list, tuple)):
            return tuple(tuple(v) if isinstance(v, list) else v for v in value)
        fail("an array")
    if typing.get_origin(hint) is typing.Union:
        if isinstance(value, str):
            return value
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        fail('a number or "bank"')
    return value  # pragma: no cover


def _short(value, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a 1 MB string must not become a 1 MB message)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _err(sc: Scenario, field_name: str, got, allowed: str):
    raise ScenarioError(f"{sc.source}: {field_name}: got {_short(got)}; allowed: {allowed}")


def _validate(sc: Scenario) -> None:
    try:
        config = sc.solver_config()
    except ConfigError as exc:
        field_name = str(exc).split(":")[0].replace("SolverConfig.", "")
        section = "jets" if field_name.startswith("jet_") else "flow"
        raise ScenarioError(f"{sc.source}: [{section}] {exc}") from exc
    j, e, r, o, g = sc.jets, sc.episode, sc.reward, sc.observation, sc.graph
    if not j.time_constant <= LIMITS["time_constant"]:
        _err(sc, "jets.time_constant", j.time_constant, f"a number of t* in [0, {LIMITS['time_constant']:g}]")
    limit = stable_jet_limit(config)
    if not 0.0 <= j.max_strength <= limit:
        measured = (config.cells_per_diameter, config.lattice_velocity) in MAX_STABLE_JET_STRENGTH
        _err(sc, "jets.max_strength", j.max_strength, f"a fraction of Q_ref in [0, {limit:g}], the largest that ran "
             f"stably {'on this grid' if measured else 'on any measured grid'} (benchmarks/jet_stability.py; "
             "paper: 0.067)")
    if sc.flow.symmetric and j.max_strength != 0.0:
        _err(sc, "jets.max_strength", j.max_strength, "0 when flow.symmetric = true (the half domain holds one jet)")
    if e.control_interval <= 0 or e.control_interval < config.dt:
        _err(sc, "episode.control_interval", e.control_interval, f"a number >= the solver step {config.dt:g}")
    if not e.control_interval <= e.t_end <= LIMITS["t_end"]:
        _err(sc, "episode.t_end", e.t_end, f"a number in [control_interval ({e.control_interval:g}), "
             f"{LIMITS['t_end']:g}] t*")
    n_phases = sc.bank.n_phases
    if not 1 <= n_phases <= 64:
        _err(sc, "bank.n_phases", n_phases, "an integer in [1, 64]")
    phases = e.start_phases
    if not phases or any(not isinstance(p, int) or isinstance(p, bool) or not 0 <= p < n_phases for p in phases):
        _err(sc, "episode.start_phases", list(phases), f"a non-empty list of bank phases, integers in "
             f"0..{n_phases - 1} (bank.n_phases = {n_phases})")
    for key, v in (("bank.warmup", sc.bank.warmup), ("bank.stats_window", sc.bank.stats_window),
                   ("bank.symmetric_time", sc.bank.symmetric_time), ("reward.ema_time", r.ema_time)):
        if not 0 < v <= LIMITS["t_end"]:
            _err(sc, key, v, f"a positive number of t*, at most {LIMITS['t_end']:g}")
    if not 0 <= r.lift_ema_time <= LIMITS["t_end"]:
        _err(sc, "reward.lift_ema_time", r.lift_ema_time, f"0 (the same as reward.ema_time) or a positive number "
             f"of t*, at most {LIMITS['t_end']:g}")
    lo, hi = LIMITS["pressure_scale"]
    if not lo <= o.pressure_scale <= hi:
        _err(sc, "observation.pressure_scale", o.pressure_scale, f"a number in [{lo:g}, {hi:g}]")
    if r.kind not in ("relative_drag", "rabault"):
        _err(sc, "reward.kind", r.kind, '"relative_drag" or "rabault"')
    if not 0 <= r.alpha <= 10:
        _err(sc, "reward.alpha", r.alpha, "a number in [0, 10]")
    for key in ("cd_uncontrolled", "cd_min"):
        v = getattr(r, key)
        if isinstance(v, str) and v != "bank" or isinstance(v, float) and not 0 < v < 20:
            _err(sc, f"reward.{key}", v, '"bank" or a drag coefficient in (0, 20)')
    if isinstance(r.cd_uncontrolled, float) and isinstance(r.cd_min, float) and r.cd_min >= r.cd_uncontrolled:
        _err(sc, "reward.cd_min", r.cd_min, f"a value below reward.cd_uncontrolled ({r.cd_uncontrolled})")
    allowed_features = tuple(FEATURE_WIDTHS)
    if not o.features or any(f not in allowed_features for f in o.features) or len(set(o.features)) != len(o.features):
        _err(sc, "observation.features", list(o.features), f"a list of distinct names from {list(allowed_features)}")
    if o.pressure_reference not in ("outlet", "uncontrolled_mean"):
        _err(sc, "observation.pressure_reference", o.pressure_reference, '"outlet" or "uncontrolled_mean"')
    if g.connectivity not in CONNECTIVITIES:
        _err(sc, "graph.connectivity", g.connectivity, ", ".join(map(repr, CONNECTIVITIES)))
    _validate_probes(sc, config)


def _validate_probes(sc: Scenario, config: SolverConfig) -> None:
    if not sc.probes.groups:
        _err(sc, "probes.groups", [], "at least one [[probes.groups]] table")
    for i, group in enumerate(sc.probes.groups):
        where = f"probes.groups[{i}]"
        if not isinstance(group, dict):
            _err(sc, where, group, "a table with a 'kind'")
        kind = group.get("kind")
        if kind not in PROBE_KINDS:
            _err(sc, f"{where}.kind", kind, ", ".join(map(repr, PROBE_KINDS)))
        spec = PROBE_KINDS[kind]
        required = {k for k in spec if k not in ("start_deg", "x_range", "y_range", "min_radius", "min_spacing")}
        extra = sorted(set(group) - set(spec) - {"kind"})
        missing = sorted(required - set(group))
        if extra or missing:
            _err(sc, where, sorted(group), f"kind {kind!r} takes {sorted(spec) or 'no fields'}"
                 + (f"; missing {missing}" if missing else "") + (f"; unknown {extra}" if extra else ""))
        for key, typ in spec.items():
            if key in group:
                v = group[key]
                ok = isinstance(v, list) if typ is list else (
                    _finite(v) if typ is float else isinstance(v, int) and not isinstance(v, bool))
                if not ok:
                    _err(sc, f"{where}.{key}", v, {list: "an array", float: "a finite number", int: "an integer"}[typ])
        _check_group_size(sc, where, kind, group)
        try:
            part = _probe_group(group)
        except (ValueError, TypeError) as exc:
            raise ScenarioError(f"{sc.source}: {where}: {exc}") from exc
        if part.num_probes == 0:
            _err(sc, where, group, "a group with at least one probe")
    layout = sc.layout()
    if layout.num_probes > LIMITS["probes"]:
        _err(sc, "probes.groups", f"{layout.num_probes} probes", f"at most {LIMITS['probes']} probes in all")
    pos = layout.flow_aligned()
    # Absolute positions: cylinder centre 2 D from the inlet, cylinder_offset below the centreline.
    h = config.height / 2 if config.symmetric else config.height
    yc = config.height / 2 if config.symmetric else config.height / 2 - config.cylinder_offset
    xa, ya = config.cylinder_x + pos[:, 0], yc + pos[:, 1]
    margin = 1.0 / config.cells_per_diameter
    for k in range(len(pos)):
        if np.hypot(*pos[k]) <= 0.5 + margin:
            _err(sc, f"probes (probe {k} at {_xy(pos[k])})", round(float(np.hypot(*pos[k])), 4),
                 f"probes outside the cylinder: distance from its centre > 0.5 + one cell ({0.5 + margin:g})")
        if not (margin <= xa[k] <= config.length - config.sponge_length and margin <= ya[k] <= h - margin):
            _err(sc, f"probes (probe {k} at {_xy(pos[k])})", _xy((xa[k], ya[k])),
                 f"inside the channel and upstream of the outlet sponge: x in [{margin:g}, "
                 f"{config.length - config.sponge_length:g}], y in [{margin:g}, {h - margin:g}] from the "
                 "inlet / bottom wall")
    if not sc.probes.allow_duplicates:
        d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        if (d < 1e-9).any():
            a, b = np.argwhere(d < 1e-9)[0]
            _err(sc, "probes", f"probes {a} and {b} both at {_xy(pos[a])}",
                 "distinct positions (or probes.allow_duplicates = true)")
    try:
        graph = sc.probe_graph(layout)
    except ValueError as exc:
        raise ScenarioError(f"{sc.source}: graph: {exc}") from exc
    if len(graph.edges) == 0:
        _err(sc, "graph", "no edges", "a graph with at least one edge")
    if not graph.is_connected():
        _err(sc, "graph", "a disconnected graph", "a connected graph (raise graph.k or graph.radius, add edges)")


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_group_size(sc: Scenario, where: str, kind: str, group: dict) -> None:
    """Shapes and sizes of a probe group, checked before the group is built (bounded work)."""
    cap = LIMITS["probes"]

    def numbers(key, v, length=None):
        if not all(_finite(x) for x in v) or (length is not None and len(v) != length):
            _err(sc, f"{where}.{key}", v, f"an array of {length or 'finite'} finite numbers" if length
                 else "an array of finite numbers")

    if kind == "points":
        coords = group["coords"]
        if len(coords) > cap:
            _err(sc, f"{where}.coords", f"{len(coords)} points", f"at most {cap} points")
        for k, c in enumerate(coords):
            if not isinstance(c, list) or len(c) != 2 or not all(_finite(x) for x in c):
                _err(sc, f"{where}.coords[{k}]", c, "a pair [x, y] of finite numbers (D, relative to the cylinder)")
    elif kind == "grid":
        numbers("x", group["x"])
        numbers("y", group["y"])
        if len(group["x"]) * len(group["y"]) > cap:
            _err(sc, where, f"{len(group['x'])} x {len(group['y'])} probes", f"at most {cap} probes")
    elif kind in ("ring", "random"):
        if not 1 <= group["count"] <= cap:
            _err(sc, f"{where}.count", group["count"], f"an integer in [1, {cap}]")
        if kind == "ring" and not group["radius"] > 0:
            _err(sc, f"{where}.radius", group["radius"], "a positive number (D)")
    if kind == "random":
        for key in ("x_range", "y_range"):
            if key in group:
                numbers(key, group[key], 2)
                if not group[key][0] < group[key][1]:
                    _err(sc, f"{where}.{key}", group[key], "[low, high] with low < high")
        for key in ("min_radius", "min_spacing"):
            if key in group and not group[key] >= 0:
                _err(sc, f"{where}.{key}", group[key], "a number >= 0 (D)")
        (x0, x1), (y0, y1) = group.get("x_range", (0.6, 4.0)), group.get("y_range", (-1.5, 1.5))
        spacing = group.get("min_spacing", 0.15)
        # disks of diameter min_spacing around the probes cannot cover more than the box grown by min_spacing
        if group["count"] * math.pi * spacing**2 / 4 > (x1 - x0 + spacing) * (y1 - y0 + spacing):
            _err(sc, where, f"{group['count']} probes {spacing:g} apart in a {x1 - x0:g} x {y1 - y0:g} box",
                 "a count whose probes fit the box at that spacing")


def _xy(p) -> str:
    return f"({float(p[0]):g}, {float(p[1]):g})"
