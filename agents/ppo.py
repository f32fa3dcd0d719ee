"""PPO for the jet-controlled cylinder, readable top to bottom (in the manner of CleanRL's ppo_continuous_action).

One iteration = one full episode in each of ``num_envs`` batched flows (32 by default), then
GAE, then the actor (clipped objective, up to 40 epochs, KL early stopping at 0.025) and the
critic (lr 5e-4, up to 100 epochs, early stopping with patience 5 on a held-out fifth).
The actor learning rate decays linearly to 1e-4 at iteration 100 and stays there.

A checkpoint is written atomically after every iteration (weights, optimisers, iteration,
RNG states, config, package version, metric history); ``resume=True`` continues from it, and
a resumed run equals an uninterrupted one with the same seed on CPU.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import os
import shutil
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import torch

import afc_graph
from afc_graph.scenario import Scenario, load_scenario, scenario_from_dict
from afc_graph.solver.atomic import atomic_torch_save, content_checksum

from .policies import CRITIC_HEADS, Critic, action_distribution, make_policy, to_env_action

#: 2: a checksum over all of the content. Version 1 (no checksum) is still read.
CHECKPOINT_FORMAT = 2
READABLE_FORMATS = (1, 2)
#: Iterations in a row with the critic's explained variance below 0.01 before the trainer warns.
STUCK_CRITIC_ITERATIONS = 3
#: The critic of runs made before ``PPOConfig.critic_head`` existed.
LEGACY_CRITIC_HEAD = "tanh"


@dataclass(frozen=True)
class PPOConfig:
    """Hyperparameters (defaults: the paper's table where it gives one)."""

    scenario: str = "cylinder11"
    """scenario name or path"""
    policy: str = "gcn"
    """actor: "gcn", "egcn" (reflection-equivariant GCN) or "mlp\""""
    iterations: int = 100
    """PPO iterations (one episode per flow each)"""
    num_envs: int = 32
    """flows per iteration (episodes per iteration)"""
    seed: int = 0
    """seed of weights, start phases and action noise"""
    gamma: float = 0.99
    """discount factor per action"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_coef: float = 0.2
    """PPO clipping of the probability ratio"""
    actor_lr: float = 2e-4
    """initial actor learning rate (the fixed std 0.02 makes the policy ratio sensitive: 1e-3 overshot the KL
    target within one minibatch step)"""
    actor_lr_final: float = 1e-4
    """actor learning rate from ``actor_lr_decay_iterations`` on"""
    actor_lr_decay_iterations: int = 100
    """iterations of linear decay of the actor learning rate"""
    actor_epochs: int = 40
    """maximum actor epochs per iteration"""
    target_kl: float = 0.025
    """stop the actor epochs when the approximate KL exceeds this"""
    critic_lr: float = 5e-4
    """critic learning rate"""
    critic_epochs: int = 100
    """maximum critic epochs per iteration"""
    critic_patience: int = 5
    """critic early stopping: epochs without improvement of the held-out loss"""
    critic_head: str = "linear"
    """critic output: "linear", or "tanh" (the published critic: tanh times a learnable scale, which saturates
    once the returns leave its range; checkpoints made before this field existed used it)"""
    minibatches: int = 4
    """minibatches per epoch"""
    t_end: float | None = None
    """override of the scenario's episode length (t*)"""
    cells_per_diameter: int | None = None
    """override of the scenario's resolution"""
    device: str = "cpu"
    """torch device"""
    compile: bool = False
    """torch.compile the solver step"""
    overrides: dict = field(default_factory=dict)
    """further scenario overrides (section tables)"""
    workers: int = 0
    """Ray rollout workers (0: every flow in this process); each owns an equal share of the flows"""
    ray_address: str | None = None
    """Ray cluster to join (None: start a local one)"""
    worker_timeout: float = 1800.0
    """seconds a worker's rollout may take before the worker counts as hung and is restarted"""

    def __post_init__(self):
        checks = {"iterations": self.iterations >= 1, "num_envs": self.num_envs >= 1,
                  "minibatches": self.minibatches >= 1, "actor_epochs": self.actor_epochs >= 1,
                  "critic_epochs": self.critic_epochs >= 1, "gamma": 0 < self.gamma <= 1,
                  "gae_lambda": 0 <= self.gae_lambda <= 1, "clip_coef": self.clip_coef > 0,
                  "policy": self.policy in ("gcn", "egcn", "mlp"), "critic_head": self.critic_head in CRITIC_HEADS,
                  "workers": isinstance(self.workers, int) and 0 <= self.workers <= self.num_envs,
                  "worker_timeout": self.worker_timeout > 0}
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"PPOConfig.{bad[0]}: got {getattr(self, bad[0])!r}; see the field's docstring "
                             "for the allowed values (policy: gcn, egcn, mlp; critic_head: linear, tanh; counts >= 1; "
                             "0 < gamma <= 1; 0 <= workers <= num_envs)")

    def scenario_overrides(self) -> dict:
        out = {k: dict(v) for k, v in self.overrides.items()}
        if self.t_end is not None:
            out.setdefault("episode", {})["t_end"] = self.t_end
        if self.cells_per_diameter is not None:
            out.setdefault("flow", {})["cells_per_diameter"] = self.cells_per_diameter
        return out


@contextlib.contextmanager
def _one_thread():
    """Run the block on one intra-op thread, then restore the process's thread count.

    A matrix product rounds differently when the BLAS library splits it over another number of threads
    (the GCN's first GCNConv on 11 nodes does, with 1 and 2 threads on an AVX2 CPU). Rollout workers run
    with fewer threads than the learner, so the networks' evaluation must not depend on the count.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def collect(env, actor, critic, phases: torch.Tensor, noise: torch.Tensor) -> dict:
    """One episode of every flow of ``env`` from bank ``phases (B,)``, actions ``mean + std * noise (T, B)``.

    The networks see one flow at a time, on one thread, so a flow's actions and values depend neither on
    which flows share its batch (batched matrix products round differently for other batch sizes) nor on
    the process's thread count: a run split over rollout workers repeats the single-process run bit for
    bit. Returns ``obs (T, B, N, F)``, ``actions``, ``logp``, ``rewards``, ``values``, ``drag`` (each
    ``(T, B)``) and ``last_value (B,)``.
    """
    T, B = noise.shape
    obs_buf = torch.zeros(T, B, env.num_nodes, env.num_features, device=env.device)
    act_buf, logp_buf, rew_buf, val_buf, drag_buf = (torch.zeros(T, B, device=env.device) for _ in range(5))
    env.reset_at(torch.arange(B), phases)
    obs = env.observe()
    noise = noise.to(env.device)
    with torch.no_grad():
        for t in range(T):
            obs_buf[t] = obs
            with _one_thread():
                out = torch.cat([actor(obs[b:b + 1], env.edge_index) for b in range(B)])
                dist = action_distribution(out)
                action = dist.mean + dist.stddev * noise[t]
                act_buf[t], logp_buf[t] = action, dist.log_prob(action)
                val_buf[t] = torch.cat([critic(obs[b:b + 1]) for b in range(B)])
            obs, reward, _, _, info = env.step(to_env_action(action))
            rew_buf[t], drag_buf[t] = reward, info["drag_mean"]
        with _one_thread():  # episodes end by truncation: bootstrap
            last_value = torch.cat([critic(obs[b:b + 1]) for b in range(B)])
    return {"obs": obs_buf, "actions": act_buf, "logp": logp_buf, "rewards": rew_buf, "values": val_buf,
            "drag": drag_buf, "last_value": last_value}


class _Clock:
    """Wall and CPU seconds (all threads of the process) of each phase of an iteration."""

    def __init__(self):
        self.wall, self.cpu = {}, {}

    def __call__(self, name, fn, *args):
        wall, cpu = time.perf_counter(), time.process_time()
        out = fn(*args)
        self.wall[name], self.cpu[name] = time.perf_counter() - wall, time.process_time() - cpu
        return out

    @property
    def total_wall(self) -> float:
        return sum(self.wall.values())

    def row(self) -> dict:
        return {**{f"time/{k}_s": v for k, v in self.wall.items()},
                **{f"time/{k}_cpu_s": v for k, v in self.cpu.items()}}


def actor_lr(cfg: PPOConfig, iteration: int) -> float:
    frac = min(iteration / max(cfg.actor_lr_decay_iterations, 1), 1.0)
    return cfg.actor_lr + frac * (cfg.actor_lr_final - cfg.actor_lr)


class Trainer:
    """State of one training run in ``out_dir``; ``run()`` trains to ``config.iterations``."""

    def __init__(self, cfg: PPOConfig, out_dir, resume: bool = False, progress: bool = True, cache_dir=None,
                 overwrite: bool = False):
        self.cfg, self.out = cfg, Path(out_dir)
        self.ckpt_path = self.out / "checkpoint.pt"
        _check_run_directory(self.out, resume, overwrite)
        self.out.mkdir(parents=True, exist_ok=True)
        if resume and self.ckpt_path.exists():
            ckpt = load_checkpoint(self.ckpt_path)
            saved = PPOConfig(**ckpt["ppo_config"])
            differing = _differing_fields(saved, cfg, ckpt["scenario"])
            if differing:
                listed = ", ".join(f"{k}: {a!r} in the checkpoint, {b!r} now" for k, (a, b) in differing.items())
                raise ValueError(f"--resume: {self.ckpt_path} was made with another configuration ({listed}); "
                                 "use the same flags or a new --out")
            self.scenario = scenario_from_dict(ckpt["scenario"], source=str(self.ckpt_path))
        else:
            ckpt = None
            self.scenario = load_scenario(cfg.scenario, **cfg.scenario_overrides())
        torch.manual_seed(cfg.seed)
        self.env = afc_graph.make_env(self.scenario, num_envs=cfg.num_envs, device=cfg.device, compile=cfg.compile,
                                      cache_dir=cache_dir)
        n, f = self.env.num_nodes, self.env.num_features
        features = self.scenario.observation.features
        self.actor = make_policy(cfg.policy, n, f, features).to(self.env.device)
        self.critic = Critic(n, f, features=features, head=cfg.critic_head).to(self.env.device)
        mean, std = self._pressure_statistics()
        for net in (self.actor, self.critic):
            net.normaliser.set(mean, std)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr)
        self.noise = torch.Generator().manual_seed(cfg.seed + 1)
        self.env.phase_generator.manual_seed(cfg.seed + 2)
        self.iteration, self.history = 0, []
        self._warned_stuck = False
        if ckpt is not None:
            self._restore(ckpt)
        self.workers = None
        if cfg.workers:
            from .distributed import WorkerPool

            self.workers = WorkerPool(self.scenario, cfg, self.env.bank)
        self.progress = progress
        (self.out / "config.json").write_text(json.dumps(
            {"ppo": dataclasses.asdict(cfg), "scenario": self.scenario.to_dict(), "version": afc_graph.__version__},
            indent=2, default=str))

    def _pressure_statistics(self):
        """Mean and std of Δp over all probes and bank phases (the input normalisation)."""
        env = self.env
        states = env.bank.initial_state(env.flow, range(env.bank.n_phases))
        p = env.flow.probe_pressure(states, env.stencil) - env.pressure_reference
        p = p / env.scenario.observation.pressure_scale
        return float(p.mean()), float(p.std())

    # ------------------------------------------------------------------ one iteration
    def rollout(self):
        env, cfg = self.env, self.cfg
        T, B = env.max_actions, env.num_envs
        phases = env.draw_phases(B)
        noise = torch.stack([torch.randn(B, generator=self.noise) for _ in range(T)])  # (T, B)
        if self.workers is not None:
            data = self.workers.collect(self.actor, self.critic, phases, noise)
        else:
            data = collect(env, self.actor, self.critic, phases, noise)
        obs_buf, act_buf, logp_buf, rew_buf, val_buf, drag_buf, last_value = (
            data[k] for k in ("obs", "actions", "logp", "rewards", "values", "drag", "last_value"))
        advantages = torch.zeros_like(rew_buf)
        gae = torch.zeros(B, device=env.device)
        for t in reversed(range(T)):
            next_value = last_value if t == T - 1 else val_buf[t + 1]
            delta = rew_buf[t] + cfg.gamma * next_value - val_buf[t]
            gae = delta + cfg.gamma * cfg.gae_lambda * gae
            advantages[t] = gae
        returns = advantages + val_buf
        return {"obs": obs_buf.flatten(0, 1), "actions": act_buf.flatten(), "logp": logp_buf.flatten(),
                "advantages": advantages.flatten(), "returns": returns.flatten(), "values": val_buf.flatten(),
                "episodic_return": float(rew_buf.sum(0).mean()), "mean_drag": float(drag_buf.mean()),
                "final_drag": float(drag_buf[-max(1, T // 4):].mean())}

    def update_actor(self, data):
        cfg, env = self.cfg, self.env
        for group in self.actor_opt.param_groups:
            group["lr"] = actor_lr(cfg, self.iteration)
        n = data["actions"].numel()
        adv = (data["advantages"] - data["advantages"].mean()) / (data["advantages"].std() + 1e-8)
        stats = {"approx_kl": 0.0, "clipfrac": 0.0, "policy_loss": 0.0, "actor_epochs": 0}
        order_gen = torch.Generator().manual_seed(cfg.seed * 1000 + self.iteration)
        for epoch in range(cfg.actor_epochs):
            perm = torch.randperm(n, generator=order_gen)
            kls, clips, losses = [], [], []
            for idx in perm.chunk(cfg.minibatches):
                idx = idx.to(env.device)
                dist = action_distribution(self.actor(data["obs"][idx], env.edge_index))
                logratio = dist.log_prob(data["actions"][idx]) - data["logp"][idx]
                ratio = logratio.exp()
                loss = torch.max(-adv[idx] * ratio,
                                 -adv[idx] * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef)).mean()
                self.actor_opt.zero_grad()
                loss.backward()
                self.actor_opt.step()
                with torch.no_grad():
                    kls.append(float(((ratio - 1) - logratio).mean()))
                    clips.append(float(((ratio - 1).abs() > cfg.clip_coef).float().mean()))
                    losses.append(float(loss))
                if kls[-1] > cfg.target_kl:
                    break
            stats.update(approx_kl=kls[-1], clipfrac=sum(clips) / len(clips),
                         policy_loss=sum(losses) / len(losses), actor_epochs=epoch + 1)
            if stats["approx_kl"] > cfg.target_kl:
                break
        return stats

    def update_critic(self, data):
        cfg, env = self.cfg, self.env
        n = data["returns"].numel()
        split = torch.randperm(n, generator=torch.Generator().manual_seed(cfg.seed * 7919 + self.iteration))
        held, fit = split[: max(1, n // 5)].to(env.device), split[max(1, n // 5):].to(env.device)
        best, best_state, waited, epochs = float("inf"), None, 0, 0
        for epoch in range(cfg.critic_epochs):
            for idx in fit[torch.randperm(len(fit), generator=torch.Generator().manual_seed(epoch)).to(env.device)]\
                    .chunk(cfg.minibatches):
                loss = ((self.critic(data["obs"][idx]) - data["returns"][idx]) ** 2).mean()
                self.critic_opt.zero_grad()
                loss.backward()
                self.critic_opt.step()
            with torch.no_grad():
                held_loss = float(((self.critic(data["obs"][held]) - data["returns"][held]) ** 2).mean())
            epochs = epoch + 1
            if held_loss < best - 1e-9:
                best, waited = held_loss, 0
                best_state = {k: v.clone() for k, v in self.critic.state_dict().items()}
            else:
                waited += 1
                if waited >= cfg.critic_patience:
                    break
        if best_state is not None:
            self.critic.load_state_dict(best_state)
        with torch.no_grad():
            values = self.critic(data["obs"])
        var = float(data["returns"].var())
        explained = float("nan") if var == 0 else 1 - float((data["returns"] - values).var()) / var
        return {"value_loss": best, "critic_epochs": epochs, "explained_variance": explained}

    def run(self):
        from tqdm import tqdm

        cfg = self.cfg
        bar = tqdm(total=cfg.iterations, initial=self.iteration, disable=not self.progress, unit="it",
                   dynamic_ncols=True)
        # Steps are logged at iterations 1, 2, ...: a resumed run drops whatever a killed run logged after
        # its last checkpoint (steps above self.iteration) and keeps the rest.
        writer = _tensorboard(self.out, purge_step=self.iteration + 1 if self.iteration else None)
        while self.iteration < cfg.iterations:
            clock = _Clock()
            data = clock("rollout", self.rollout)
            actor_stats = clock("actor", self.update_actor, data)
            critic_stats = clock("critic", self.update_critic, data)
            elapsed = clock.total_wall
            self.iteration += 1
            row = {
                "iteration": self.iteration,
                "charts/episodic_return": data["episodic_return"],
                "charts/mean_drag": data["mean_drag"],
                "charts/final_drag": data["final_drag"],
                "charts/SPS": self.env.num_envs * self.env.max_actions / elapsed,
                "charts/actor_lr": actor_lr(cfg, self.iteration - 1),
                "losses/policy_loss": actor_stats["policy_loss"],
                "losses/approx_kl": actor_stats["approx_kl"],
                "losses/clipfrac": actor_stats["clipfrac"],
                "losses/value_loss": critic_stats["value_loss"],
                "losses/explained_variance": critic_stats["explained_variance"],
                "losses/actor_epochs": actor_stats["actor_epochs"],
                "losses/critic_epochs": critic_stats["critic_epochs"],
                "time/iteration_s": elapsed,
                **clock.row(),
            }
            self.history.append(row)
            self._warn_if_the_critic_is_stuck()
            save_checkpoint(self.ckpt_path, self._payload())
            _write_csv(self.out / "progress.csv", self.history)
            if writer is not None:
                for k, v in row.items():
                    if k != "iteration":
                        writer.add_scalar(k, v, self.iteration)
                writer.flush()
            bar.set_postfix(ret=f"{row['charts/episodic_return']:.3f}", cd=f"{row['charts/mean_drag']:.3f}",
                            sps=f"{row['charts/SPS']:.1f}")
            bar.update(1)
            if not self.progress:
                print(json.dumps({k: round(v, 5) if isinstance(v, float) else v for k, v in row.items()}),
                      flush=True)
        bar.close()
        if writer is not None:
            writer.close()
        return self.history

    def _warn_if_the_critic_is_stuck(self) -> None:
        """Warn once per trainer (a resumed run may warn again) when the critic has explained almost none of
        the returns' variance for ``STUCK_CRITIC_ITERATIONS`` iterations in a row: it predicts one constant."""
        recent = [h.get("losses/explained_variance", float("nan")) for h in self.history[-STUCK_CRITIC_ITERATIONS:]]
        if self._warned_stuck or len(recent) < STUCK_CRITIC_ITERATIONS or not all(abs(v) < 0.01 for v in recent):
            return
        self._warned_stuck = True
        hint = (" The tanh critic saturates once the returns leave its range (docs/training.md); the linear one "
                "(--critic-head linear) does not." if self.cfg.critic_head == "tanh" else "")
        warnings.warn(f"iteration {self.iteration}: the critic's explained variance has been below 0.01 for "
                      f"{STUCK_CRITIC_ITERATIONS} iterations ({recent[-1]:.1e} now): it predicts a constant, so the "
                      f"advantages credit only the next few rewards.{hint}", RuntimeWarning, stacklevel=3)

    # ------------------------------------------------------------------ checkpoints
    def _payload(self) -> dict:
        payload = {
            "format_version": CHECKPOINT_FORMAT,
            "package_version": afc_graph.__version__,
            "ppo_config": dataclasses.asdict(self.cfg),
            "scenario": self.scenario.to_dict(),
            "iteration": self.iteration,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "rng": {"torch": torch.get_rng_state(), "noise": self.noise.get_state(),
                    "phases": self.env.phase_generator.get_state()},
            "history": self.history,
        }
        payload["checksum"] = content_checksum(payload)
        return payload

    def _restore(self, ckpt: dict) -> None:
        self.actor.load_state_dict(ckpt["actor"])
        self.critic.load_state_dict(ckpt["critic"])
        self.actor_opt.load_state_dict(ckpt["actor_opt"])
        self.critic_opt.load_state_dict(ckpt["critic_opt"])
        torch.set_rng_state(ckpt["rng"]["torch"])
        self.noise.set_state(ckpt["rng"]["noise"])
        self.env.phase_generator.set_state(ckpt["rng"]["phases"])
        self.iteration = int(ckpt["iteration"])
        self.history = list(ckpt["history"])


def save_checkpoint(path, payload: dict) -> None:
    """Atomic write (temporary file in the same directory, fsync, rename)."""
    atomic_torch_save(payload, path)


def load_checkpoint(path) -> dict:
    """Load with ``weights_only=True``, check the format version and (from version 2 on) the checksum."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ValueError(f"checkpoint {path} is unreadable ({type(exc).__name__}: {exc})") from exc
    if not isinstance(ckpt, dict) or ckpt.get("format_version") not in READABLE_FORMATS:
        found = ckpt.get("format_version") if isinstance(ckpt, dict) else None
        raise ValueError(f"checkpoint {path}: format version {found}, this afc-graph reads "
                         f"{', '.join(map(str, READABLE_FORMATS))}")
    if ckpt["format_version"] >= 2:
        content = {k: v for k, v in ckpt.items() if k != "checksum"}
        if ckpt.get("checksum") != content_checksum(content):
            raise ValueError(f"checkpoint {path} failed its checksum: it was corrupted or edited")
    if isinstance(ckpt.get("ppo_config"), dict):
        ckpt["ppo_config"].setdefault("critic_head", LEGACY_CRITIC_HEAD)  # written before the field existed
    return ckpt


def policy_from_checkpoint(ckpt: dict, num_nodes: int | None = None, device="cpu"):
    """The actor of a checkpoint (``num_nodes`` only matters for the MLP)."""
    cfg = PPOConfig(**ckpt["ppo_config"])
    scenario: Scenario = scenario_from_dict(ckpt["scenario"])
    n = num_nodes or scenario.layout().num_probes
    actor = make_policy(cfg.policy, n, scenario.observation.num_features, scenario.observation.features)
    actor.load_state_dict(ckpt["actor"])
    return actor.to(device).eval(), scenario, cfg


def _write_csv(path: Path, rows: list[dict]) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w", newline="") as fh:
        fields = list(dict.fromkeys(k for row in rows for k in row))  # a resumed run's older rows may lack some
        w = csv.DictWriter(fh, fieldnames=fields, restval="")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


#: Files of a training run in its directory; ``--overwrite`` removes them before a fresh start.
RUN_FILES = ("checkpoint.pt", "progress.csv", "config.json")
#: Settings a resumed run may change: the iteration budget, and the solver backend and device, which
#: change the results only at round-off level.
RESUMABLE_CHANGES = ("iterations", "compile", "device", "workers", "ray_address", "worker_timeout")


def _check_run_directory(out: Path, resume: bool, overwrite: bool) -> None:
    """Refuse to start over an existing run unless asked to, and to resume a run whose checkpoint is gone."""
    if resume and overwrite:
        raise ValueError("--resume and --overwrite exclude each other")
    existing = [name for name in RUN_FILES if (out / name).exists()]
    if resume:
        if existing and "checkpoint.pt" not in existing:
            raise ValueError(f"--resume: {out} holds {', '.join(existing)} but no checkpoint.pt to continue from; "
                             "restore the checkpoint, or start over with --overwrite")
        return
    if existing and not overwrite:
        raise ValueError(f"{out} already holds a training run ({', '.join(existing)}); pass --resume to continue "
                         "it or --overwrite to replace it")
    if overwrite:
        for name in existing:
            (out / name).unlink()
        shutil.rmtree(out / "tb", ignore_errors=True)


def _differing_fields(saved: PPOConfig, given: PPOConfig, stored_scenario: dict | None = None) -> dict:
    """``{field: (saved, given)}`` for the fields a resumed run may not change.

    A scenario given as a path counts as the same when both spellings name the same file (``./s.toml``, ``s.toml``).
    Overrides spelled differently count as the same when the scenario and overrides given now make exactly the
    scenario stored in the checkpoint (``stored_scenario``), e.g. a preset that gained a field stating its
    default.
    """
    out = {}
    for f in dataclasses.fields(PPOConfig):
        a, b = getattr(saved, f.name), getattr(given, f.name)
        if f.name in RESUMABLE_CHANGES or a == b:
            continue
        if f.name == "scenario" and Path(a).is_file() and Path(b).is_file() and Path(a).resolve() == Path(b).resolve():
            continue
        if f.name == "overrides" and stored_scenario is not None and _makes(given, stored_scenario):
            continue
        out[f.name] = (a, b)
    return out


def _makes(cfg: PPOConfig, stored_scenario: dict) -> bool:
    """Whether ``cfg``'s scenario and overrides load to ``stored_scenario`` (a checkpoint's scenario)."""
    try:
        made = load_scenario(cfg.scenario, **cfg.scenario_overrides())
    except (ValueError, OSError):
        return False
    return made.to_dict() == scenario_from_dict(stored_scenario).to_dict()


def _tensorboard(out: Path, purge_step: int):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception:  # tensorboard is an optional extra
        return None
    return SummaryWriter(str(out / "tb"), purge_step=purge_step)
