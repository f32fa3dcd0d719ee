"""The ``afc-graph`` command: ``validate``, ``bank`` (solver), ``train``, ``evaluate`` (agents).

``afc-graph COMMAND --help`` documents every flag.
"""

from __future__ import annotations

import argparse
import json
import sys

from afc_graph.cli import add_solver_commands, common_flags
from afc_graph.cli import main as _main


def _cmd_train(args) -> int:
    from .ppo import PPOConfig, Trainer

    cfg = PPOConfig(scenario=args.scenario, policy=args.policy, iterations=args.iterations, num_envs=args.envs,
                    seed=args.seed, t_end=args.t_end, cells_per_diameter=args.resolution, device=args.device,
                    compile=args.compile, actor_lr=args.actor_lr)
    trainer = Trainer(cfg, args.out, resume=args.resume, progress=not args.quiet, cache_dir=args.cache_dir)
    history = trainer.run()
    last = history[-1] if history else {}
    print(json.dumps({"out": args.out, "iterations": trainer.iteration,
                      "episodic_return": last.get("charts/episodic_return"),
                      "mean_drag": last.get("charts/mean_drag")}))
    if args.evaluate:
        from .evaluate import evaluate

        summary = evaluate(trainer.ckpt_path, args.out, t_end=args.eval_t_end, device=args.device,
                           cache_dir=args.cache_dir, compile=args.compile)
        print(json.dumps({"evaluation": summary["windows"]}))
    return 0


def _cmd_evaluate(args) -> int:
    from .evaluate import evaluate

    summary = evaluate(args.checkpoint, args.out, t_end=args.t_end, phase=args.phase, device=args.device,
                       cache_dir=args.cache_dir, compile=args.compile)
    print(json.dumps(summary))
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
    t.add_argument("--actor-lr", type=float, default=2e-4, help="initial actor learning rate (default 2e-4)")
    t.add_argument("--out", required=True, help="run directory")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    t.add_argument("--evaluate", action="store_true", help="evaluate the final policy and write the report")
    t.add_argument("--eval-t-end", type=float, default=100.0, help="evaluation length with --evaluate (t*)")
    common_flags(t)
    t.set_defaults(func=_cmd_train, compile=False)

    e = sub.add_parser("evaluate", help="greedy rollout of a checkpoint against the baselines; tables and figures")
    e.add_argument("--checkpoint", required=True)
    e.add_argument("--t-end", type=float, default=100.0, help="simulated t* (default 100)")
    e.add_argument("--phase", type=int, default=0, help="bank phase to start from (default 0)")
    e.add_argument("--out", required=True)
    common_flags(e)
    e.set_defaults(func=_cmd_evaluate, compile=False)
    return p


def main(argv=None) -> int:
    return _main(argv, build_parser())


if __name__ == "__main__":
    sys.exit(main())
