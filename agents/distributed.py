"""Rollouts on Ray actors: each worker owns a batched env with its share of the flows; the learner stays here.

Per iteration the learner draws every flow's start phase and action noise (exactly as a single-process
run does), puts the policy and critic weights in Ray's object store once, and each worker runs
:func:`agents.ppo.collect` on its flows and returns the trajectories as tensors. With the native kernel
on the CPU a run with workers therefore equals the single-process run with the same total number of flows,
bit for bit (``tests/agents/test_distributed.py``).

Faults: a worker that dies (its process killed, its node lost) or does not answer within
``PPOConfig.worker_timeout`` seconds is replaced and its share re-run from the same start phases and
noise, so the iteration completes with the result it would have had; a worker whose flow diverges
fails the iteration with that :class:`~afc_graph.solver.SimulationDiverged`.
"""

from __future__ import annotations

import os
import time

import torch

#: Attempts per worker share and iteration before the iteration fails.
MAX_ATTEMPTS = 3
#: Seconds a new or replacement worker may take to start (import, build its env) before its work is timed:
#: the worker timeout counts the rollout only, so a slow start on a loaded node is not taken for a hang.
STARTUP_TIMEOUT = 300.0


def _ray():
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - the extra is missing
        raise ImportError("rollout workers need Ray: pip install 'afc-graph[ray]'") from exc
    return ray


class RolloutWorker:
    """One Ray actor: a :class:`~afc_graph.envs.CylinderEnv` of ``num_envs`` flows and copies of the networks."""

    def __init__(self, scenario: dict, num_envs: int, policy: str, critic_head: str, device: str, compile, bank,
                 threads: int):
        torch.set_num_threads(threads)
        import afc_graph
        from afc_graph.scenario import scenario_from_dict

        from .policies import Critic, make_policy

        sc = scenario_from_dict(scenario, source="<learner>")
        self.env = afc_graph.make_env(sc, num_envs=num_envs, device=device, compile=compile, start_bank=bank)
        n, f = self.env.num_nodes, self.env.num_features
        self.actor = make_policy(policy, n, f, sc.observation.features).to(self.env.device)
        self.critic = Critic(n, f, features=sc.observation.features, head=critic_head).to(self.env.device)

    def pid(self) -> int:
        """The worker's process id (health checks, tests)."""
        return os.getpid()

    def ping(self, delay: float = 0.0) -> float:
        """Answer after ``delay`` seconds (a health check; a delay stands in for a busy or stuck worker)."""
        time.sleep(delay)
        return delay

    def collect(self, weights: dict, phases: torch.Tensor, noise: torch.Tensor) -> dict:
        from .ppo import collect

        start = time.perf_counter()
        self.actor.load_state_dict(weights["actor"])
        self.critic.load_state_dict(weights["critic"])
        out = {k: v.cpu() for k, v in collect(self.env, self.actor, self.critic, phases, noise).items()}
        out["seconds"] = torch.tensor([time.perf_counter() - start], dtype=torch.float64)  # the worker's own time
        return out


class WorkerPool:
    """``cfg.workers`` rollout workers on a local Ray cluster or the one at ``cfg.ray_address``."""

    def __init__(self, scenario, cfg, bank):
        ray = _ray()
        if not ray.is_initialized():
            if cfg.ray_address:
                ray.init(address=cfg.ray_address, ignore_reinit_error=True, log_to_driver=False)
            else:
                ray.init(num_cpus=max(cfg.workers, os.cpu_count() or 1), ignore_reinit_error=True,
                         log_to_driver=False, include_dashboard=False)
        self.cfg = cfg
        b, k = cfg.num_envs, cfg.workers
        self.bounds = [round(i * b / k) for i in range(k + 1)]
        threads = max(1, (os.cpu_count() or 1) // k)
        # the learner's bank, once through the object store: every worker starts from the same states
        self._spec = (scenario.to_dict(), cfg.policy, cfg.critic_head, cfg.device, cfg.compile, ray.put(bank), threads)
        self._actor_class = ray.remote(num_cpus=1, max_restarts=0)(RolloutWorker)
        self.workers = [self._start(i) for i in range(k)]
        self.restarts = 0
        self._wait_started(list(range(k)))

    def _wait_started(self, indices) -> None:
        ray = _ray()
        limit = max(STARTUP_TIMEOUT, self.cfg.worker_timeout)
        try:
            ray.get([self.workers[i].ping.remote() for i in indices], timeout=limit)
        except ray.exceptions.GetTimeoutError:
            raise RuntimeError(f"rollout workers {indices}: not started within {limit:g} s") from None

    def _start(self, i: int):
        scenario, policy, critic_head, device, compile, bank, threads = self._spec
        return self._actor_class.remote(scenario, self.bounds[i + 1] - self.bounds[i], policy, critic_head, device,
                                        compile, bank, threads)

    def _restart(self, i: int) -> None:
        ray = _ray()
        try:
            ray.kill(self.workers[i], no_restart=True)
        except Exception:  # noqa: BLE001 - it may be gone already
            pass
        self.workers[i] = self._start(i)
        self.restarts += 1
        self._wait_started([i])

    def collect(self, actor, critic, phases: torch.Tensor, noise: torch.Tensor) -> dict:
        """Every worker's share of one iteration, joined along the flow axis (see :func:`agents.ppo.collect`)."""
        ray = _ray()
        from afc_graph.solver import SimulationDiverged

        weights = ray.put({"actor": {k: v.cpu() for k, v in actor.state_dict().items()},
                           "critic": {k: v.cpu() for k, v in critic.state_dict().items()}})
        shares = [(phases[a:b], noise[:, a:b].contiguous()) for a, b in zip(self.bounds, self.bounds[1:])]
        pending = {i: self.workers[i].collect.remote(weights, *shares[i]) for i in range(len(shares))}
        results, attempts = {}, dict.fromkeys(pending, 1)
        deadline = {i: time.monotonic() + self.cfg.worker_timeout for i in pending}
        while pending:
            ready, _ = ray.wait(list(pending.values()), num_returns=1,
                                timeout=max(0.0, min(deadline.values()) - time.monotonic()))
            now = time.monotonic()
            for i in list(pending):
                ref = pending[i]
                failure = None
                if ref in ready:
                    try:
                        results[i] = ray.get(ref)
                        del pending[i], deadline[i]
                        continue
                    except ray.exceptions.RayTaskError as exc:
                        cause = exc.as_instanceof_cause()
                        if isinstance(cause, SimulationDiverged):
                            raise SimulationDiverged(cause.flow_index + self.bounds[i], cause.time, cause.quantity,
                                                     cause.value, cause.allowed, cause.step, "rollout") from None
                        raise cause from None
                    except ray.exceptions.RayActorError as exc:
                        failure = f"died ({type(exc).__name__})"
                elif now >= deadline[i]:
                    failure = f"did not answer within {self.cfg.worker_timeout:g} s"
                if failure is None:
                    continue
                if attempts[i] >= MAX_ATTEMPTS:
                    raise RuntimeError(f"rollout worker {i} {failure}, {attempts[i]} times in this iteration")
                self._restart(i)
                attempts[i] += 1
                pending[i] = self.workers[i].collect.remote(weights, *shares[i])
                deadline[i] = time.monotonic() + self.cfg.worker_timeout
        flat = ("last_value", "seconds")  # (B,) and one per worker; the rest are (T, B, ...)
        return {k: torch.cat([results[i][k] for i in range(len(shares))], dim=0 if k in flat else 1)
                for k in results[0]}

    def shutdown(self) -> None:
        ray = _ray()
        for w in self.workers:
            ray.kill(w, no_restart=True)
