import torch

from afc_graph import invariance
from agents.policies import GCNPolicy, MLPPolicy, ReflectionEquivariantGCN, to_env_action

from .conftest import FAST, TEST_BANK

KW = {"t_end": 2.0, "bank": TEST_BANK, "flow": FAST}


def greedy(actor):
    def policy(obs, edge_index):
        # amplify to a strong actuation so that a non-invariant policy changes the flow visibly
        return to_env_action(torch.sigmoid(4 * actor(obs, edge_index)))
    return policy


def test_harness_passes_an_invariant_policy_and_flags_a_non_invariant_one():
    torch.manual_seed(0)
    gcn, mlp = greedy(GCNPolicy()), greedy(MLPPolicy(11))
    ok = invariance.check_permutation(gcn, _sc("cylinder11"), t_end=2.0)
    assert ok.passed and ok.max_action_difference <= invariance.DEFAULT_TOLERANCE
    # The GCN's sums run in another order on the permuted graph: actions agree to float32 round-off, and
    # that round-off, fed back through the flow, leaves the observations equal to ~1e-4 after 2 t*.
    assert ok.max_observation_difference < 1e-3
    bad = invariance.check_permutation(mlp, _sc("cylinder11"), t_end=2.0)
    assert not bad.passed and bad.max_action_difference > 1e-3


def test_reflection_flags_plain_gcn_and_passes_equivariant_gcn():
    torch.manual_seed(1)
    egcn = invariance.check_reflection(greedy(ReflectionEquivariantGCN()), _sc("cylinder11_centred"), t_end=2.0)
    assert egcn.passed, egcn.summary()
    plain = invariance.check_reflection(greedy(GCNPolicy()), _sc("cylinder11_centred"), t_end=2.0)
    assert not plain.passed


def test_rotation_leaves_observations_and_actions_unchanged():
    torch.manual_seed(2)
    rep = invariance.check_rotation(greedy(GCNPolicy()), _sc("random11"), angle_deg=63.0, t_end=2.0)
    assert rep.passed and rep.max_observation_difference <= 1e-5


def test_layout_transfer_reports_drag_numbers():
    torch.manual_seed(3)
    rep = invariance.layout_transfer(greedy(GCNPolicy()), _sc("cylinder11"), _sc("wake9"), t_end=2.0)
    assert rep.passed is None and rep.details["target_probes"] == 9
    assert {"drag_reduction_own_percent", "drag_reduction_target_percent", "reduction_kept"} <= set(rep.details)


def _sc(name):
    from afc_graph import load_scenario

    return load_scenario(name, **KW)
