"""Invariance harness: closed-loop checks of any policy under probe permutation, reflection, rotation and
layout change (in the manner of ``pettingzoo.test``).

A *policy* is any callable ``policy(obs, edge_index) -> action`` with ``obs (B, N, F)`` and actions ``(B,)``
in [-1, 1] (the environment's jet command). Each check runs the original and the transformed set-up side by
side, each in its own closed loop, and returns an :class:`InvarianceReport`.

Example::

    >>> from afc_graph import invariance
    >>> report = invariance.check_permutation(my_policy, "cylinder11", t_end=5.0)   # doctest: +SKIP
    >>> report.passed, report.max_action_difference                                 # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from .envs.tensor_env import CylinderEnv
from .scenario import Scenario, load_scenario

#: Action agreement counted as exact (float32 round-off of a GCN forward pass).
DEFAULT_TOLERANCE = 1e-5


@dataclass
class InvarianceReport:
    """Outcome of one check.

    Attributes:
        transform: ``"permute"``, ``"reflect"``, ``"rotate"`` or ``"layout=NAME"``.
        passed: whether the expected relation held within ``tolerance`` along the whole rollout
            (for ``layout``: always ``None``; it is a measurement, not a symmetry).
        max_action_difference: max over the rollout of |policy(T obs) - expected(policy(obs))| on the
            original flow's own states (``details["closed_loop_action_difference"]``: the same between the
            two free-running closed loops, which drifts apart by fed-back round-off).
        max_observation_difference: max |T obs_original - obs_transformed| between the two closed loops.
        series: per-control-step arrays ``t, action, action_transformed, drag, drag_transformed, lift,
            lift_transformed`` for the figure.
        details: extra numbers (drag means, seeds, ...).
    """

    transform: str
    passed: bool | None
    max_action_difference: float
    max_observation_difference: float
    tolerance: float
    series: dict = field(default_factory=dict)
    details: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {"transform": self.transform, "passed": self.passed,
                "max_action_difference": self.max_action_difference,
                "max_observation_difference": self.max_observation_difference, "tolerance": self.tolerance,
                **self.details}


def _scenario(scenario) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def _closed_loop(env_a, env_b, policy, steps, relation, obs_relation=None, policy_b=None):
    """Run both envs (B = 1 each) in their own closed loops; ``relation(a) -> expected b``.

    Two differences are tracked at every step:

    - *same state*: the policy on ``obs_relation(obs_a)`` (the transformed observation of flow A's own
      state, with env B's graph) against ``relation(a_A)``. This isolates the policy's symmetry from the
      flow's sensitivity, and decides ``passed``.
    - *closed loop*: env B's own action against ``relation(a_A)``. Round-off differences feed back through
      the flow and grow slowly, so this drifts even for an exactly invariant policy.

    ``policy_b`` (default ``policy``) drives ``env_b``.
    """
    policy_b = policy_b or policy
    rows = {k: [] for k in ("t", "action", "action_transformed", "drag", "drag_transformed", "lift",
                            "lift_transformed", "q", "q_transformed")}
    same, loop, max_do = 0.0, 0.0, 0.0
    for _ in range(steps):
        oa, ob = env_a.observe(), env_b.observe()
        with torch.no_grad():
            aa = torch.as_tensor(policy(oa, env_a.edge_index), dtype=env_a.dtype).reshape(-1)
            ab = torch.as_tensor(policy_b(ob, env_b.edge_index), dtype=env_b.dtype).reshape(-1)
            if obs_relation is not None:
                mapped = obs_relation(oa)
                max_do = max(max_do, float((mapped - ob).abs().max()))
                a_same = torch.as_tensor(policy_b(mapped, env_b.edge_index), dtype=env_b.dtype).reshape(-1)
                same = max(same, float((relation(aa) - a_same).abs().max()))
        loop = max(loop, float((relation(aa) - ab).abs().max()))
        _, _, _, _, ia = env_a.step(aa)
        _, _, _, _, ib = env_b.step(ab)
        rows["t"].append(float(ia["time"][0]))
        for key, a, b in (("action", aa, ab), ("drag", ia["drag_mean"], ib["drag_mean"]),
                          ("lift", ia["lift_mean"], ib["lift_mean"]), ("q", ia["jet_strength"], ib["jet_strength"])):
            rows[key].append(float(a[0]))
            rows[key + "_transformed"].append(float(b[0]))
    return {k: np.array(v) for k, v in rows.items()}, same, loop, max_do


def check_permutation(policy, scenario="cylinder11", t_end: float = 20.0, seed: int = 0, phase: int = 0,
                      tolerance: float = DEFAULT_TOLERANCE, cache_dir=None, **env_kwargs) -> InvarianceReport:
    """Probes relabelled by a random permutation (seeded): actions must be identical."""
    sc = _scenario(scenario)
    env = CylinderEnv(sc, 1, cache_dir=cache_dir, **env_kwargs)
    order = np.random.default_rng(seed).permutation(env.num_nodes)
    other = env.with_layout(env.layout.permuted(order), env.probe_graph.permuted(order))
    for e in (env, other):
        e.reset_at([0], [phase])
    idx = torch.as_tensor(order)
    series, same, loop, do = _closed_loop(env, other, policy, _steps(sc, t_end), lambda a: a, lambda o: o[:, idx])
    return InvarianceReport("permute", same <= tolerance, same, do, tolerance, series,
                            {"seed": seed, "phase": phase, "closed_loop_action_difference": loop,
                             "permutation": order.tolist(), **_drag_means(series)})


def check_reflection(policy, scenario="cylinder11_centred", t_end: float = 20.0, phase: int = 0,
                     tolerance: float = DEFAULT_TOLERANCE, cache_dir=None, **env_kwargs) -> InvarianceReport:
    """Mirrored flow and mirrored layout (centred geometry): the action must change sign (equivariance)."""
    sc = _scenario(scenario)
    env = CylinderEnv(sc, 1, cache_dir=cache_dir, **env_kwargs)
    if not env.flow.geometry.mirror_symmetric:
        raise ValueError(f"check_reflection: scenario {sc.name!r} is not mirror-symmetric; use a centred scenario "
                         "(flow.cylinder_offset = 0), e.g. cylinder11_centred")
    other = env.with_layout(env.layout.reflected(), env.probe_graph)
    env.reset_at([0], [phase])
    other.state = env.flow.mirror(env.state)
    other.action_count[:] = 0
    flip = None
    if "position" in sc.observation.features:  # reflection negates y*, the second position column
        flip = torch.ones(env.num_features, dtype=env.dtype)
        flip[env.feature_index("position").start + 1] = -1.0

    def obs_relation(o):
        return o * flip if flip is not None else o

    series, same, loop, do = _closed_loop(env, other, policy, _steps(sc, t_end), lambda a: -a, obs_relation)
    return InvarianceReport("reflect", same <= tolerance, same, do, tolerance, series,
                            {"phase": phase, "closed_loop_action_difference": loop, **_drag_means(series)})


def check_rotation(policy, scenario="cylinder11", angle_deg: float = 30.0, t_end: float = 20.0, phase: int = 0,
                   tolerance: float = DEFAULT_TOLERANCE, cache_dir=None, **env_kwargs) -> InvarianceReport:
    """The layout stated in a global frame rotated by ``angle_deg``: observations and actions unchanged."""
    sc = _scenario(scenario)
    env = CylinderEnv(sc, 1, cache_dir=cache_dir, **env_kwargs)
    other = env.with_layout(env.layout.rotated_frame(angle_deg), env.probe_graph)
    for e in (env, other):
        e.reset_at([0], [phase])
    series, same, loop, do = _closed_loop(env, other, policy, _steps(sc, t_end), lambda a: a, lambda o: o)
    return InvarianceReport("rotate", same <= tolerance and do <= tolerance, same, do, tolerance, series,
                            {"angle_deg": angle_deg, "phase": phase, "closed_loop_action_difference": loop,
                             **_drag_means(series)})


def layout_transfer(policy, scenario="cylinder11", target="wake9", t_end: float = 20.0, phase: int = 0,
                    cache_dir=None, **env_kwargs) -> InvarianceReport:
    """Evaluate ``policy`` on ``target``'s probe layout and graph (same flow) against the uncontrolled flow.

    ``series``: the policy on the target layout (``*_transformed``) and the uncontrolled flow (no suffix).
    ``details``: mean drag of both over the second half of the rollout and the drag reduction.
    """
    sc = _scenario(scenario)
    tgt = _scenario(target)
    if tgt.solver_config() != sc.solver_config():
        raise ValueError(f"layout_transfer: {tgt.name!r} has another flow set-up than {sc.name!r}; only the probe "
                         "layout and graph may differ")
    env = CylinderEnv(sc, 1, cache_dir=cache_dir, **env_kwargs)
    layout = tgt.layout()
    transferred = env.with_layout(layout, tgt.probe_graph(layout))
    uncontrolled = env.with_layout(env.layout, env.probe_graph)
    for e in (env, transferred, uncontrolled):  # all start from the same bank state
        e.reset_at([0], [phase])
    steps = _steps(sc, t_end)
    series, _, _, _ = _closed_loop(env, transferred, policy, steps, lambda a: a)
    # Uncontrolled reference over the same window, from the same phase.
    drags = []
    for _ in range(steps):
        drags.append(float(uncontrolled.step(torch.zeros(1))[4]["drag_mean"][0]))
    series["drag_uncontrolled"] = np.array(drags)
    half = steps // 2
    cd_unc = float(np.mean(drags[half:]))
    own = float(series["drag"][half:].mean())
    moved = float(series["drag_transformed"][half:].mean())
    red_own, red_moved = (cd_unc - own) / cd_unc, (cd_unc - moved) / cd_unc
    details = {"target_probes": layout.num_probes, "mean_drag_uncontrolled": cd_unc, "mean_drag_own_layout": own,
               "mean_drag_target_layout": moved, "drag_reduction_own_percent": 100 * red_own,
               "drag_reduction_target_percent": 100 * red_moved,
               "reduction_kept": red_moved / red_own if red_own != 0 else float("nan")}
    return InvarianceReport(f"layout={tgt.name}", None, float("nan"), float("nan"), 0.0, series, details)


def _steps(sc: Scenario, t_end: float) -> int:
    return max(1, round(t_end / sc.episode.control_interval))


def _drag_means(series) -> dict:
    half = len(series["t"]) // 2
    a, b = float(series["drag"][half:].mean()), float(series["drag_transformed"][half:].mean())
    return {"mean_drag_original": a, "mean_drag_transformed": b,
            "drag_change_percent": 100 * (b - a) / a}
