import dataclasses

import pytest
import torch

from afc_graph.solver import CylinderFlow, SolverConfig
from afc_graph.solver import bank as bank_mod
from afc_graph.solver.bank import BankError, BankSettings, StartBank


def _small_bank(config: SolverConfig, n_phases: int = 3) -> StartBank:
    flow = CylinderFlow(config)
    states = flow.initial_state(n_phases).populations.clone()
    states += 1e-4 * torch.arange(n_phases, dtype=states.dtype).view(-1, 1, 1, 1)  # distinguishable
    return StartBank(config, BankSettings(n_phases=n_phases), states, torch.zeros(n_phases),
                     torch.arange(n_phases) / n_phases, {"mean_cd": 3.3, "cl_amplitude": 1.0, "strouhal": 0.3},
                     2.9, torch.zeros(2, 10))


def test_round_trip_and_reset_at(tmp_path):
    cfg = SolverConfig(cells_per_diameter=6)
    bank = _small_bank(cfg)
    path = bank_mod.save(bank, tmp_path / "b.pt")
    loaded = bank_mod.load(path, cfg)
    torch.testing.assert_close(loaded.states, bank.states, rtol=0, atol=0)
    assert loaded.uncontrolled == bank.uncontrolled and loaded.symmetric_cd == 2.9
    assert not list(tmp_path.glob("*.tmp"))  # atomic write leaves no temporary behind
    native_path = bank_mod.save(dataclasses.replace(bank, backend="native"), tmp_path / "n.pt")
    assert bank_mod.load(native_path, cfg).backend == "native"  # provenance, not part of the cache key

    flow = CylinderFlow(cfg)
    state = flow.initial_state(4)
    state = dataclasses.replace(state, jet_strength=torch.ones(4), step=torch.full((4,), 7))
    new = loaded.reset_at(flow, state, [1, 3], [2, 0])
    torch.testing.assert_close(new.populations[1], bank.states[2])
    torch.testing.assert_close(new.populations[3], bank.states[0])
    torch.testing.assert_close(new.populations[0], state.populations[0])
    assert new.jet_strength.tolist() == [1, 0, 1, 0] and new.step.tolist() == [7, 0, 7, 0]
    with pytest.raises(ValueError, match=r"phases must lie in \[0, 2\]"):
        loaded.reset_at(flow, state, [0], [3])


def test_corrupted_file_is_rejected(tmp_path):
    cfg = SolverConfig(cells_per_diameter=6)
    path = bank_mod.save(_small_bank(cfg), tmp_path / "b.pt")
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2: len(raw) // 2 + 64] = b"\x00" * 64
    path.write_bytes(bytes(raw))
    with pytest.raises(BankError, match="corrupted"):
        bank_mod.load(path, cfg)
    path.write_bytes(b"not a torch file")
    with pytest.raises(BankError, match="unreadable or corrupted"):
        bank_mod.load(path, cfg)


@pytest.mark.parametrize("tamper", [
    lambda d: d["uncontrolled"].update(mean_cd=3.621),  # shifts every reward of a relative-drag scenario
    lambda d: d.update(symmetric_cd=2.5),
    lambda d: d["series"].__setitem__((0, 3), 9.0),
    lambda d: d["settings"].update(warmup=10.0),
    lambda d: d.update(backend="native"),
])
def test_the_checksum_covers_every_field_not_only_the_states(tmp_path, tamper):
    cfg = SolverConfig(cells_per_diameter=6)
    path = bank_mod.save(_small_bank(cfg), tmp_path / "b.pt")
    data = torch.load(path, weights_only=True)
    tamper(data)
    torch.save(data, path)
    with pytest.raises(BankError, match="failed its checksum"):
        bank_mod.load(path, cfg)


def test_mismatched_config_and_format_version_are_rejected(tmp_path, monkeypatch):
    cfg = SolverConfig(cells_per_diameter=6)
    path = bank_mod.save(_small_bank(cfg), tmp_path / "b.pt")
    with pytest.raises(BankError, match="another solver configuration.*cylinder_offset"):
        bank_mod.load(path, dataclasses.replace(cfg, cylinder_offset=0.0))
    written = bank_mod.FORMAT_VERSION
    monkeypatch.setattr(bank_mod, "FORMAT_VERSION", written + 1)
    with pytest.raises(BankError, match=f"format version {written}, this afc-graph reads version {written + 1}"):
        bank_mod.load(path, cfg)


def test_cache_key_depends_on_config_and_settings():
    a = bank_mod.bank_path(SolverConfig(cells_per_diameter=10))
    assert a != bank_mod.bank_path(SolverConfig(cells_per_diameter=10, cylinder_offset=0.0))
    assert a != bank_mod.bank_path(SolverConfig(cells_per_diameter=10), BankSettings(warmup=10.0))
    assert a.parent.name.startswith("bank-cache")  # AFC_GRAPH_CACHE from conftest


@pytest.mark.slow
def test_generate_cache_and_reload(tmp_path):
    cfg = SolverConfig(cells_per_diameter=10)
    settings = BankSettings(warmup=30.0, stats_window=10.0, symmetric_time=20.0)
    bank = bank_mod.load_or_generate(cfg, settings, cache_dir=tmp_path)
    assert bank.states.shape == (8, 9, 220, 41)
    # Coarse grid (10 cells/D): drag ~10% above the converged 3.205, Strouhal within 5% of 0.30.
    assert 3.0 < bank.uncontrolled["mean_cd"] < 3.8
    assert bank.uncontrolled["strouhal"] == pytest.approx(0.30, rel=0.05)
    assert 2.8 < bank.symmetric_cd < bank.uncontrolled["mean_cd"]
    assert bank.backend == "eager"
    again = bank_mod.load_or_generate(cfg, settings, cache_dir=tmp_path)
    torch.testing.assert_close(again.states, bank.states, rtol=0, atol=0)
    # The 8 phases are distinct states of one cycle: lift at phases 1/4 and 3/4 has opposite signs.
    flow = CylinderFlow(cfg)
    _, rec = flow.advance(bank.initial_state(flow, [2, 6]), torch.zeros(2), 1)
    mean_cl = bank.uncontrolled["mean_cl"]
    assert (rec.lift[0, 0] - mean_cl) * (rec.lift[1, 0] - mean_cl) < 0


def test_a_read_only_cache_keeps_the_generated_bank_and_says_so(tmp_path, monkeypatch):
    cfg = SolverConfig(cells_per_diameter=6)
    monkeypatch.setattr(bank_mod, "generate", lambda *a, **k: _small_bank(cfg))

    def read_only(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(bank_mod, "atomic_torch_save", read_only)
    with pytest.warns(RuntimeWarning, match="could not cache the start-state bank .*Permission denied"):
        bank = bank_mod.load_or_generate(cfg, cache_dir=tmp_path)
    assert bank.states.shape[0] == 3


def test_temporaries_left_by_a_killed_writer_are_removed(tmp_path):
    import os

    from afc_graph.solver import atomic

    target = tmp_path / "b.pt"
    stale, fresh = tmp_path / "b.ptabc123.tmp", tmp_path / "b.ptdef456.tmp"
    for f in (stale, fresh):
        f.write_bytes(b"half a file")
    old = os.path.getmtime(stale) - 2 * atomic.STALE_AFTER_S
    os.utime(stale, (old, old))
    bank_mod.save(_small_bank(SolverConfig(cells_per_diameter=6)), target)
    assert not stale.exists() and fresh.exists()  # a fresh one may belong to a writer still running


def test_a_blow_up_during_bank_generation_is_reported_as_such(monkeypatch):
    from afc_graph.solver import SimulationDiverged

    def blow_up(self, state, command, n_steps, check=True):
        raise SimulationDiverged(0, 12.5, "density", float("nan"), "[0.7, 1.3]", step=4167)

    monkeypatch.setattr(CylinderFlow, "advance", blow_up)
    with pytest.raises(SimulationDiverged, match=r"^bank generation: flow 0 diverged at t\* = 12.5000 \(solver step "
                                                 r"4167\): density = nan") as info:
        bank_mod.generate(SolverConfig(cells_per_diameter=6))
    assert info.value.stage == "bank generation" and info.value.step == 4167
