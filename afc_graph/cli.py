"""Command-line interface: ``afc-graph validate``, ``afc-graph bank``. ``--help`` documents every flag."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .solver import DEFAULT_CELLS_PER_DIAMETER, DEFAULT_LATTICE_VELOCITY


def _progress(stage: str, t: float, total: float) -> None:
    if abs(t - round(t)) < 1e-9 and (round(t) % 5 == 0 or t >= total - 1e-9):
        print(f"[{stage}] t* = {t:6.1f} / {total:.1f}", file=sys.stderr, flush=True)


def parse_override(item: str) -> tuple[str, object]:
    """``FIELD=VALUE`` of a ``--set`` flag, VALUE read as JSON where it parses (numbers, true/false), else a string."""
    field, sep, value = item.partition("=")
    if not sep or not field:
        raise argparse.ArgumentTypeError(f"expected FIELD=VALUE, got {item!r}")
    try:
        return field, json.loads(value)
    except json.JSONDecodeError:
        return field, value


def _cmd_validate(args) -> int:
    from . import validation
    from .solver import bank as bank_mod

    result, bank = validation.validate(args.resolution, t_end=args.t_end, window=args.window, device=args.device,
                                       compile=args.compile, lattice_velocity=args.lattice_velocity,
                                       progress=None if args.quiet else _progress,
                                       symmetric_time=args.symmetric_time, jets=args.jets,
                                       overrides=dict(args.set))
    if args.cache:
        path = bank_mod.save(bank, bank_mod.bank_path(bank.config, bank.settings, args.cache_dir))
        result["bank_path"] = str(path)
    text = json.dumps(result)
    print(text, flush=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(text + "\n")
    if args.out:
        from .plots import plot_validation

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "validation.json").write_text(text + "\n")
        figure = plot_validation(bank, out / "forces.png", args.reference)
        print(f"wrote {out / 'validation.json'} and {figure}", file=sys.stderr)
    return 0


def _cmd_bank(args) -> int:
    # The bank an env of the scenario uses: its solver configuration and bank settings, one source for both.
    from .scenario import FAST_GRID, load_scenario
    from .solver import bank as bank_mod

    flow = dict(FAST_GRID) if args.fast_grid else {}
    if args.resolution is not None:
        flow["cells_per_diameter"] = args.resolution
    scenario = load_scenario(args.scenario, flow=flow)
    config, settings = scenario.solver_config(), scenario.bank.settings()
    path = bank_mod.bank_path(config, settings, cache_dir=args.cache_dir)
    bank = bank_mod.load_or_generate(config, settings, cache_dir=args.cache_dir, device=args.device,
                                     progress=None if args.quiet else _progress, compile=args.compile)
    print(json.dumps({"path": str(path), "scenario": scenario.name, "cells_per_diameter": config.cells_per_diameter,
                      "lattice_velocity": config.lattice_velocity, "n_phases": bank.n_phases,
                      "symmetric_cd": bank.symmetric_cd, **bank.uncontrolled}))
    return 0


def add_solver_commands(sub) -> None:
    """The solver's subcommands (``validate``, ``bank``) on an argparse subparsers object."""
    v = sub.add_parser("validate", help="run the uncontrolled, symmetric and jet-flux validation cases",
                       description="Run the uncontrolled case (statistics over the last --window t* of --t-end), "
                                   "the symmetric steady case and a jet-flux measurement; print one JSON object.")
    v.add_argument("--resolution", type=int, default=DEFAULT_CELLS_PER_DIAMETER, help="cells per diameter "
                   f"(default {DEFAULT_CELLS_PER_DIAMETER})")
    v.add_argument("--t-end", type=float, default=70.0, help="simulated t* of the uncontrolled run (default 70)")
    v.add_argument("--window", type=float, default=20.0, help="statistics window at the end of the run (default 20)")
    v.add_argument("--lattice-velocity", type=float, default=None, help="mean inflow in lattice units (default "
                   f"{DEFAULT_LATTICE_VELOCITY})")
    v.add_argument("--symmetric-time", type=float, default=60.0,
                   help="t* of the symmetric run, drag averaged over its last 10%% (default 60)")
    v.add_argument("--jets", type=float, default=None, metavar="Q",
                   help="add the jet-response case: from bank phase 0, jets commanded to Q_1 = Q (U_b D units) at "
                   "t = 0, statistics over t* in [11.86, 18.31] against the uncontrolled flow of the same window")
    v.add_argument("--set", nargs="+", type=parse_override, default=[], metavar="FIELD=VALUE",
                   help="further SolverConfig fields, e.g. bulk_viscosity_ratio=1 cylinder_interpolation=quadratic")
    v.add_argument("--json", help="also write the JSON object to this file")
    v.add_argument("--out", help="directory for validation.json and the C_D/C_L figure")
    v.add_argument("--reference", default=None, help="reference CSV (t, cd, cl) drawn in the figure")
    v.add_argument("--cache", action="store_true", help="store the start-state bank made on the way in the cache")
    common_flags(v)
    v.set_defaults(func=_cmd_validate)

    b = sub.add_parser("bank", help="generate (or load) the cached start-state bank of a scenario",
                       description="Generate (or load) the start-state bank that an env of --scenario uses (its "
                                   "solver configuration and [bank] settings); print its path and statistics.")
    b.add_argument("--scenario", default="cylinder11", help="scenario name or .toml path (default cylinder11)")
    b.add_argument("--resolution", type=int, default=None, help="cells per diameter instead of the scenario's")
    b.add_argument("--fast-grid", action="store_true", help="the fast 10 cells/D grid (scenario.FAST_GRID) instead "
                   "of the scenario's")
    common_flags(b)
    b.set_defaults(func=_cmd_bank)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="afc-graph", description="Jet-controlled cylinder flow control with graphs.")
    add_solver_commands(p.add_subparsers(dest="command", required=True))
    return p


def common_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--compile", action=argparse.BooleanOptionalAction, default=True,
                   help="compiled solver step (default on: the native C kernel on the CPU, "
                   "torch.compile elsewhere; eager fallback if neither is available)")
    p.add_argument("--cache-dir", default=None, help="bank cache directory (default $AFC_GRAPH_CACHE or the user "
                   "cache dir)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def main(argv=None, parser: argparse.ArgumentParser | None = None) -> int:
    args = (parser or build_parser()).parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, RuntimeError) as exc:
        print(f"afc-graph {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
