"""The ``afc-graph`` command: ``validate``, ``bank`` (solver), ``train``, ``evaluate`` (agents).

``afc-graph COMMAND --help`` documents every flag.
"""

from __future__ import annotations

import argparse
import json
import sys

from afc_graph.cli import add_solver_commands, common_flags, parse_override
from afc_graph.cli import main as _main


def scenario_overrides(items, fast_grid: dict | None = None) -> dict:
    """Section tables for ``PPOConfig.overrides`` from ``--set SECTION.FIELD=VALUE`` items (and ``--fast-grid``'s
    ``[flow]``, which a ``--set flow.FIELD`` refines). The scenario checks the sections and fields."""
    out = {"flow": dict(fast_grid)} if fast_grid else {}
    for key, value in items:
        section, dot, name = key.partition(".")
        if not dot or not section or not name:
            raise SystemExit(f"train --set: got {key}={value!r}; allowed: SECTION.FIELD=VALUE, e.g. "
                             "reward.lift_ema_time=3.3 (the sections of a scenario file)")
        out.setdefault(section, {})[name] = value
    return out


def _cmd_train(args) -> int:
    from afc_graph.scenario import FAST_GRID

    from .ppo import PPOConfig, Trainer

    cfg = PPOConfig(scenario=args.scenario, policy=args.policy, iterations=args.iterations, num_envs=args.envs,
                    seed=args.seed, t_end=args.t_end, cells_per_diameter=args.resolution, device=args.device,
                    compile=args.compile, actor_lr=args.actor_lr, actor_lr_final=args.actor_lr_final,
                    target_kl=args.target_kl,
                    critic_head=args.critic_head, workers=args.workers, ray_address=args.ray_address,
                    worker_timeout=args.worker_timeout,
                    overrides=scenario_overrides(args.set, FAST_GRID if args.fast_grid else None))
    trainer = Trainer(cfg, args.out, resume=args.resume, progress=not args.quiet, cache_dir=args.cache_dir,
                      overwrite=args.overwrite)
    history = trainer.run()
    last = history[-1] if history else {}
    print(json.dumps({"out": args.out, "iterations": trainer.iteration,
                      "episodic_return": last.get("charts/episodic_return"),
                      "mean_drag": last.get("charts/mean_drag")}))
    if args.evaluate:
        from .evaluate import evaluate

        summary = evaluate(trainer.ckpt_path, args.out, t_end=args.eval_t_end, device=args.device,
                           cache_dir=args.cache_dir, compile=args.compile, animation=args.animation)
        print(json.dumps({"evaluation": summary["windows"]}))
    return 0


def _animation_flag(parser) -> None:
    parser.add_argument("--no-animation", dest="animation", action="store_false",
                        help="leave out wake.gif, the animation of both wakes (it takes a few seconds)")


def _cmd_evaluate(args) -> int:
    from .evaluate import evaluate

    summary = evaluate(args.checkpoint, args.out, t_end=args.t_end, phase=args.phase, device=args.device,
                       cache_dir=args.cache_dir, compile=args.compile, animation=args.animation)
    print(json.dumps(summary))
    return 0


def _cmd_invariance(args) -> int:
    from pathlib import Path

    import torch

    from afc_graph import invariance, load_scenario
    from afc_graph.scenario import grid_of

    from . import figures
    from .policies import to_env_action
    from .ppo import load_checkpoint, policy_from_checkpoint

    if args.transform not in ("permute", "reflect", "rotate") and not args.transform.startswith("layout="):
        raise ValueError(f"invariance --transform: got {args.transform!r}; allowed: permute, reflect, rotate, "
                         "layout=SCENARIO")
    reports = []
    iterations = {}  # the iteration each checkpoint was written at, in its rows
    for checkpoint in args.checkpoint:
        ckpt = load_checkpoint(checkpoint)
        iterations[checkpoint] = int(ckpt["iteration"])
        actor, scenario, cfg = policy_from_checkpoint(ckpt, device=args.device)

        def policy(obs, edge_index, actor=actor):
            return to_env_action(torch.sigmoid(actor(obs, edge_index)))

        kw = {"t_end": args.t_end, "cache_dir": args.cache_dir, "device": args.device}
        phases = scenario.bank.n_phases  # seeds cycle through the bank's start phases
        for seed in range(args.seeds):
            if args.transform == "permute":
                rep = invariance.check_permutation(policy, scenario, seed=seed, phase=seed % phases, **kw)
            elif args.transform == "reflect":
                centred = load_scenario(args.reflect_scenario, flow=grid_of(scenario.flow))
                rep = invariance.check_reflection(policy, centred, phase=seed % phases, **kw)
            elif args.transform == "rotate":
                rep = invariance.check_rotation(policy, scenario, angle_deg=args.angle, phase=seed % phases, **kw)
            else:
                if cfg.policy == "mlp":
                    raise ValueError("invariance --transform layout=...: an MLP cannot take another probe layout "
                                     "(its input size is fixed); use a GCN checkpoint")
                target = load_scenario(args.transform.split("=", 1)[1], flow=grid_of(scenario.flow))
                rep = invariance.layout_transfer(policy, scenario, target, phase=seed % phases, **kw)
            reports.append((f"{cfg.policy.upper()}, training seed {cfg.seed}", rep, checkpoint))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [{"policy": label, "checkpoint": str(ck), "iteration": iterations[ck], **rep.summary()}
            for label, rep, ck in reports]
    (out / "invariance.json").write_text(json.dumps(rows, indent=2))
    keys = [k for k in rows[0] if k not in ("permutation", "checkpoint", "iteration")]
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        lines.append("| " + " | ".join(f"{r[k]:.4g}" if isinstance(r[k], float) else str(r[k]) for k in keys) + " |")
    (out / "invariance.md").write_text("\n".join(lines) + "\n")
    firsts = {}
    for label, rep, ck in reports:
        firsts.setdefault(ck, (label, rep))  # each checkpoint's first start phase or permutation
    figures.invariance_comparison(list(firsts.values()), out / "invariance.png")
    print(json.dumps(rows))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="afc-graph", description="Jet-controlled cylinder flow control with graphs.")
    sub = p.add_subparsers(dest="command", required=True)
    add_solver_commands(sub)

    t = sub.add_parser("train", help="train a GCN or MLP policy with PPO",
                       description="PPO training. Writes checkpoint.pt (every iteration, atomic), progress.csv, "
                                   "tb/ (TensorBoard, if installed) and config.json into --out.")
    t.add_argument("--scenario", default="cylinder11", help="scenario name or .toml path (default cylinder11)")
    t.add_argument("--policy", choices=["gcn", "egcn", "mlp"], default="gcn")
    t.add_argument("--iterations", type=int, default=100)
    t.add_argument("--envs", type=int, default=32, help="flows (episodes) per iteration (default 32)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--t-end", type=float, default=None, help="episode length override (t*)")
    t.add_argument("--resolution", type=int, default=None, help="cells per diameter override")
    t.add_argument("--workers", type=int, default=0, help="Ray rollout workers, each with an equal share of the "
                   "--envs flows (default 0: all in this process; docs/scaling.md)")
    t.add_argument("--ray-address", default=None, help="Ray cluster to join (default: start a local one)")
    t.add_argument("--worker-timeout", type=float, default=1800.0, help="seconds before a silent worker is "
                   "restarted and its share re-run (default 1800)")
    t.add_argument("--fast-grid", action="store_true", help="train on the fast 10 cells/D grid (scenario.FAST_GRID) "
                   "instead of the scenario's accurate one")
    t.add_argument("--actor-lr", type=float, default=2e-4, help="initial actor learning rate (default 2e-4)")
    t.add_argument("--actor-lr-final", type=float, default=1e-4, help="actor learning rate after the linear "
                   "decay from --actor-lr over the first 100 iterations (default 1e-4)")
    t.add_argument("--target-kl", type=float, default=0.025,
                   help="stop the actor's epochs when a minibatch's approximate KL exceeds this (default 0.025)")
    t.add_argument("--set", nargs="+", type=parse_override, default=[], metavar="SECTION.FIELD=VALUE",
                   help="override scenario fields, e.g. reward.lift_ema_time=3.3 episode.t_end=10")
    t.add_argument("--critic-head", choices=["linear", "tanh"], default="linear",
                   help="critic output: linear (default) or tanh, the published critic's tanh times a learnable scale "
                   "(it saturates once the returns leave its range; docs/training.md)")
    t.add_argument("--out", required=True, help="run directory")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt (a fresh start if OUT "
                   "holds no run yet)")
    t.add_argument("--overwrite", action="store_true", help="replace the run in OUT (without it, an existing run "
                   "is never overwritten)")
    t.add_argument("--evaluate", action="store_true", help="evaluate the final policy and write the report")
    t.add_argument("--eval-t-end", type=float, default=100.0, help="evaluation length with --evaluate (t*)")
    _animation_flag(t)
    common_flags(t)
    t.set_defaults(func=_cmd_train)

    e = sub.add_parser("evaluate", help="greedy rollout of a checkpoint against the baselines; tables and figures")
    e.add_argument("--checkpoint", required=True)
    e.add_argument("--t-end", type=float, default=100.0, help="simulated t* (default 100)")
    e.add_argument("--phase", type=int, default=0, help="bank phase to start from (default 0)")
    e.add_argument("--out", required=True)
    _animation_flag(e)
    common_flags(e)
    e.set_defaults(func=_cmd_evaluate)

    i = sub.add_parser("invariance", help="closed-loop invariance experiments of one or more checkpoints",
                       description="Run original and transformed set-ups side by side in closed loop and write "
                                   "invariance.json, invariance.md and invariance.png (C_D, C_L, Q over time).")
    i.add_argument("--checkpoint", required=True, nargs="+", help="one or more checkpoints (side by side)")
    i.add_argument("--transform", required=True,
                   help="permute | reflect | rotate | layout=SCENARIO (zero-shot transfer, GCN only)")
    i.add_argument("--seeds", type=int, default=1, help="permutations / start phases to try (default 1)")
    i.add_argument("--t-end", type=float, default=20.0)
    i.add_argument("--angle", type=float, default=30.0, help="frame rotation for --transform rotate (degrees)")
    i.add_argument("--reflect-scenario", default="cylinder11_centred",
                   help="mirror-symmetric scenario for --transform reflect")
    i.add_argument("--out", required=True)
    common_flags(i)
    i.set_defaults(func=_cmd_invariance, compile=False)
    return p


def main(argv=None) -> int:
    return _main(argv, build_parser())


if __name__ == "__main__":
    sys.exit(main())
