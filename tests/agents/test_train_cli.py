import json
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
import torch

from agents.ppo import PPOConfig, Trainer, load_checkpoint

from ..conftest import FAST, TEST_BANK

TINY = dict(num_envs=2, t_end=1.0, overrides={"bank": TEST_BANK, "flow": FAST})


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "agents.cli", *args], capture_output=True, text=True, **kw)


def test_checkpoint_is_self_contained_and_loads_weights_only(tmp_path):
    trainer = Trainer(PPOConfig(iterations=1, **TINY), tmp_path, progress=False)
    trainer.run()
    ckpt = load_checkpoint(tmp_path / "checkpoint.pt")
    assert ckpt["iteration"] == 1 and ckpt["format_version"] == 2 and ckpt["package_version"]
    assert {"actor", "critic", "actor_opt", "critic_opt", "rng", "scenario", "ppo_config", "history"} <= set(ckpt)
    assert "normaliser.pressure_std" in ckpt["actor"]  # normalisation saved with the weights
    assert (tmp_path / "progress.csv").read_text().splitlines()[0].startswith("iteration,charts/episodic_return")
    assert json.loads((tmp_path / "config.json").read_text())["ppo"]["num_envs"] == 2


def test_each_iteration_logs_where_its_time_went_and_older_logs_resume(tmp_path):
    """The per-phase timings are new columns: resuming a run whose older rows lack them must keep its log
    (the CSV writer took its columns from the first row and refused the later ones)."""
    trainer = Trainer(PPOConfig(iterations=1, **TINY), tmp_path, progress=False)
    trainer.run()
    row = trainer.history[-1]
    phases = ("rollout", "actor", "critic")
    assert all(row[f"time/{p}_s"] > 0 and row[f"time/{p}_cpu_s"] >= 0 for p in phases)
    assert row["time/iteration_s"] == pytest.approx(sum(row[f"time/{p}_s"] for p in phases))
    trainer.history[0] = {k: v for k, v in row.items() if not k.startswith("time/")}  # as an older version logged
    trainer.cfg = PPOConfig(iterations=2, **TINY)
    trainer.run()
    lines = (tmp_path / "progress.csv").read_text().splitlines()
    assert len(lines) == 3 and "time/rollout_s" in lines[0]


def test_a_checkpoint_that_was_corrupted_or_edited_fails_its_checksum(tmp_path):
    Trainer(PPOConfig(iterations=1, **TINY), tmp_path, progress=False).run()
    path = tmp_path / "checkpoint.pt"
    ckpt = torch.load(path, weights_only=True)
    assert len(ckpt["checksum"]) == 64
    for edit in (lambda c: c["actor"]["head.weight"].view(-1)[0].add_(1e-6),
                 lambda c: c["history"][-1].update({"charts/episodic_return": 0.0}),
                 lambda c: c["ppo_config"].update(seed=1)):
        edited = torch.load(path, weights_only=True)
        edit(edited)
        torch.save(edited, tmp_path / "edited.pt")
        with pytest.raises(ValueError, match="failed its checksum"):
            load_checkpoint(tmp_path / "edited.pt")
    torch.save(ckpt, tmp_path / "same.pt")  # saved again unchanged: still verifies
    assert load_checkpoint(tmp_path / "same.pt")["iteration"] == 1


def test_a_critic_that_predicts_a_constant_is_reported(tmp_path, monkeypatch):
    """The published tanh critic got stuck at a constant in every study run, silently; now the trainer says so."""
    explained = iter([0.5, 1e-6, 1e-6, 1e-6, 1e-6])
    update = Trainer.update_critic

    def stuck(self, data):
        return {**update(self, data), "explained_variance": next(explained)}

    monkeypatch.setattr(Trainer, "update_critic", stuck)
    trainer = Trainer(PPOConfig(iterations=3, critic_head="tanh", **TINY), tmp_path, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        trainer.run()  # 0.5, then two low ones: not yet
    trainer.cfg = PPOConfig(iterations=5, critic_head="tanh", **TINY)
    with pytest.warns(RuntimeWarning, match=r"iteration 4: the critic's explained variance has been below 0\.01 "
                      r"for 3 iterations.*--critic-head linear") as caught:
        trainer.run()
    assert sum("explained variance" in str(w.message) for w in caught) == 1  # once per trainer


def test_checkpoints_from_before_the_critic_head_resume_with_the_tanh_critic_they_were_made_with(tmp_path):
    Trainer(PPOConfig(iterations=1, critic_head="tanh", **TINY), tmp_path, progress=False).run()
    path = tmp_path / "checkpoint.pt"
    old = torch.load(path, weights_only=True)
    del old["ppo_config"]["critic_head"], old["checksum"]  # as checkpoints were written before both existed
    old["format_version"] = 1
    torch.save(old, path)
    assert load_checkpoint(path)["ppo_config"]["critic_head"] == "tanh"
    with pytest.raises(ValueError, match="critic_head: 'tanh' in the checkpoint, 'linear' now"):
        Trainer(PPOConfig(iterations=2, **TINY), tmp_path, resume=True, progress=False)
    resumed = Trainer(PPOConfig(iterations=2, critic_head="tanh", **TINY), tmp_path, resume=True, progress=False)
    assert resumed.iteration == 1 and "scale" in dict(resumed.critic.named_parameters())
    resumed.run()
    with pytest.raises(ValueError, match="critic_head"):
        PPOConfig(critic_head="relu")


def test_resumed_run_equals_uninterrupted_run(tmp_path):
    full = Trainer(PPOConfig(iterations=3, **TINY), tmp_path / "full", progress=False)
    full.run()
    part = Trainer(PPOConfig(iterations=1, **TINY), tmp_path / "part", progress=False)
    part.run()
    resumed = Trainer(PPOConfig(iterations=3, **TINY), tmp_path / "part", resume=True, progress=False)
    assert resumed.iteration == 1
    resumed.run()
    for k, v in full.actor.state_dict().items():
        torch.testing.assert_close(resumed.actor.state_dict()[k], v, rtol=0, atol=0)
    assert [r["charts/episodic_return"] for r in resumed.history] == \
        [r["charts/episodic_return"] for r in full.history]
    with pytest.raises(ValueError, match="another configuration"):
        Trainer(PPOConfig(iterations=3, seed=5, **TINY), tmp_path / "part", resume=True, progress=False)


@pytest.mark.slow
def test_train_kill_resume_and_evaluate_cli(tmp_path):
    out = tmp_path / "run"
    args = ["train", "--policy", "gcn", "--iterations", "6", "--envs", "2", "--t-end", "1", "--out", str(out),
            "--quiet", "--no-compile", "--fast-grid", "--target-kl", "0.05", "--actor-lr-final", "5e-5"]
    # bank settings of the tests: pass them through a scenario file
    scenario = tmp_path / "s.toml"
    from afc_graph.scenario import SCENARIO_DIR

    scenario.write_text((SCENARIO_DIR / "cylinder11.toml").read_text()
                        + "\n[bank]\nwarmup = 30.0\nstats_window = 10.0\nsymmetric_time = 20.0\n")
    args += ["--scenario", str(scenario)]
    proc = subprocess.Popen([sys.executable, "-m", "agents.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 300
    while time.time() < deadline:
        if (out / "checkpoint.pt").exists() and load_checkpoint(out / "checkpoint.pt")["iteration"] >= 2:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = load_checkpoint(out / "checkpoint.pt")["iteration"]
    assert 2 <= killed_at < 6
    done = _cli(*args, "--resume", timeout=600)
    assert done.returncode == 0, done.stderr
    assert load_checkpoint(out / "checkpoint.pt")["iteration"] == 6
    saved = load_checkpoint(out / "checkpoint.pt")["ppo_config"]
    assert saved["target_kl"] == 0.05 and saved["actor_lr_final"] == 5e-5
    assert len((out / "progress.csv").read_text().splitlines()) == 7  # header + 6 iterations, none lost
    ev = _cli("evaluate", "--checkpoint", str(out / "checkpoint.pt"), "--t-end", "12", "--out", str(tmp_path / "ev"),
              "--no-compile", timeout=600)
    assert ev.returncode == 0, ev.stderr
    summary = json.loads(ev.stdout.strip().splitlines()[-1])
    row = summary["windows"]["t10-20"]
    assert set(row) >= {"controlled", "uncontrolled", "symmetric", "r_D", "r_F"}
    assert "r_D =" in (tmp_path / "ev" / "evaluation.md").read_text()
    for name in ("timeseries.png", "flowfield.png", "training.png", "wake.gif"):
        assert (tmp_path / "ev" / name).stat().st_size > 5000


def test_invariance_cli_writes_table_and_figure(tmp_path):
    Trainer(PPOConfig(iterations=1, **TINY), tmp_path / "run", progress=False).run()
    out = _cli("invariance", "--checkpoint", str(tmp_path / "run" / "checkpoint.pt"), "--transform", "permute",
               "--t-end", "1", "--out", str(tmp_path / "inv"), "--no-compile", timeout=600)
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout.strip().splitlines()[-1])
    assert rows[0]["passed"] is True and rows[0]["transform"] == "permute"
    # rows name the policy by its training seed; the permutation's seed is a field of its own
    assert rows[0]["policy"] == "GCN, training seed 0" and rows[0]["seed"] == 0 and rows[0]["iteration"] == 1
    assert (tmp_path / "inv" / "invariance.png").stat().st_size > 5000
    assert "max_action_difference" in (tmp_path / "inv" / "invariance.md").read_text()
    # a policy trained on another grid than the scenarios' default takes that grid to the target scenario
    # (only cells/D was passed on, so a fast-grid policy met 10 cells/D with two refinement levels: refused)
    for transform in ("layout=wake9", "reflect"):
        moved = _cli("invariance", "--checkpoint", str(tmp_path / "run" / "checkpoint.pt"), "--transform", transform,
                     "--t-end", "0.5", "--out", str(tmp_path / transform.replace("=", "_")), timeout=600)
        assert moved.returncode == 0, moved.stderr[-2000:]
        assert json.loads(moved.stdout.strip().splitlines()[-1])[0]["transform"].startswith(transform.split("=")[0])
    bad = _cli("invariance", "--checkpoint", str(tmp_path / "run" / "checkpoint.pt"), "--transform", "shear",
               "--out", str(tmp_path / "inv2"), timeout=600)
    assert bad.returncode == 2 and "allowed: permute, reflect, rotate, layout=SCENARIO" in bad.stderr


def test_an_existing_run_is_never_overwritten_without_being_asked(tmp_path):
    Trainer(PPOConfig(iterations=2, **TINY), tmp_path, progress=False).run()
    before = (tmp_path / "progress.csv").read_text()
    with pytest.raises(ValueError, match="already holds a training run .*--resume .*--overwrite"):
        Trainer(PPOConfig(iterations=1, **TINY), tmp_path, progress=False)
    assert (tmp_path / "progress.csv").read_text() == before and load_checkpoint(tmp_path / "checkpoint.pt")[
        "iteration"] == 2
    Trainer(PPOConfig(iterations=1, **TINY), tmp_path, progress=False, overwrite=True).run()
    assert len((tmp_path / "progress.csv").read_text().splitlines()) == 2  # header + the new run's iteration
    (tmp_path / "checkpoint.pt").unlink()
    with pytest.raises(ValueError, match="no checkpoint.pt to continue from"):
        Trainer(PPOConfig(iterations=2, **TINY), tmp_path, resume=True, progress=False)
    fresh = Trainer(PPOConfig(iterations=1, **TINY), tmp_path / "new", resume=True, progress=False)
    assert fresh.iteration == 0  # --resume on an empty directory starts the run


def test_resume_names_the_differing_fields_and_accepts_another_backend(tmp_path, monkeypatch):
    Trainer(PPOConfig(iterations=1, **TINY), tmp_path, progress=False).run()
    with pytest.raises(ValueError, match=r"seed: 0 in the checkpoint, 5 now\)"):
        Trainer(PPOConfig(iterations=2, seed=5, **TINY), tmp_path, resume=True, progress=False)
    purged = []
    monkeypatch.setattr("agents.ppo._tensorboard", lambda out, purge_step: purged.append(purge_step))
    resumed = Trainer(PPOConfig(iterations=2, compile=True, **TINY), tmp_path, resume=True, progress=False)
    assert resumed.iteration == 1
    resumed.run()
    assert purged == [2]  # the step of iteration 1 is kept; anything logged after the checkpoint is dropped


def test_resume_accepts_another_spelling_of_the_same_scenario_file(tmp_path, monkeypatch):
    from afc_graph.scenario import SCENARIO_DIR

    (tmp_path / "s.toml").write_text((SCENARIO_DIR / "cylinder11.toml").read_text())
    monkeypatch.chdir(tmp_path)
    cfg = dict(TINY, scenario="s.toml")
    Trainer(PPOConfig(iterations=1, **cfg), tmp_path / "run", progress=False).run()
    again = Trainer(PPOConfig(iterations=2, **dict(cfg, scenario="./s.toml")), tmp_path / "run", resume=True,
                    progress=False)
    assert again.iteration == 1


def test_evaluation_json_is_strict_and_short_runs_average_their_second_half(tmp_path):
    """evaluation.json held NaN (no strict parser reads it), and a run shorter than 50 t* showed a snapshot
    as its time-averaged field."""
    from agents.evaluate import evaluate, strict_json

    assert strict_json({"a": [1.0, float("nan")], "b": {"c": float("inf")}}) == {"a": [1.0, None], "b": {"c": None}}
    Trainer(PPOConfig(iterations=1, **TINY), tmp_path, progress=False).run()
    evaluate(tmp_path / "checkpoint.pt", tmp_path / "eval", t_end=12.0, cache_dir=None, compile=True)

    def refuse(name):
        raise ValueError(f"non-strict JSON constant {name}")

    data = json.loads((tmp_path / "eval" / "evaluation.json").read_text(), parse_constant=refuse)
    assert "t10-20" in data["windows"]
    import afc_graph
    import agents.evaluate as ev

    env = afc_graph.make_env(load_checkpoint(tmp_path / "checkpoint.pt")["scenario"]["name"], num_envs=2,
                             flow=FAST, bank=TEST_BANK)
    res = ev.rollout(env, None, 4.0)
    assert res["u_window"] == (2.0, 4.0) and not np.array_equal(res["u_mean"], res["u_now"])


def test_train_set_overrides_scenario_fields_and_refines_the_fast_grid(tmp_path):
    from afc_graph.scenario import FAST_GRID
    from agents.cli import scenario_overrides

    got = scenario_overrides([("reward.lift_ema_time", 3.3), ("flow.lattice_velocity", 0.04)], FAST_GRID)
    assert got == {"flow": {**FAST_GRID, "lattice_velocity": 0.04}, "reward": {"lift_ema_time": 3.3}}
    with pytest.raises(SystemExit, match="SECTION.FIELD=VALUE"):
        scenario_overrides([("lift_ema_time", 3.3)])
    overrides = {**TINY["overrides"], "reward": {"lift_ema_time": 3.3}}
    trainer = Trainer(PPOConfig(iterations=1, **{**TINY, "overrides": overrides}), tmp_path, progress=False)
    dt = trainer.env.flow.config.dt
    assert trainer.env.reward_fn.lift_decay == pytest.approx(np.exp(-dt / 3.3))
    assert trainer.env.reward_fn.decay == pytest.approx(np.exp(-dt / 0.25))
    done = _cli("train", "--set", "reward.lift_ema_tim=3", "--out", str(tmp_path / "x"), "--iterations", "1")
    assert done.returncode != 0 and "lift_ema_tim" in done.stderr and "allowed" in done.stderr


def test_a_run_resumes_when_its_preset_gained_a_field_that_states_what_it_made():
    """A checkpoint made with ``--fast-grid`` before the preset stated its equilibrium resumes with today's
    ``--fast-grid`` (the same scenario), and a real change of the overrides is still refused."""
    from afc_graph import load_scenario
    from afc_graph.scenario import FAST_GRID
    from agents.cli import scenario_overrides
    from agents.ppo import PPOConfig, _differing_fields

    earlier = {"flow": {"cells_per_diameter": 10, "lattice_velocity": 0.05, "refinement_ends": []}}
    saved = PPOConfig(scenario="cylinder11", overrides=earlier)
    # what it made: the scenario file then had neither the box nor its bulk viscosity
    made_then = {**earlier["flow"], "equilibrium": "compressible", "refinement_box": [], "bulk_viscosity_ratio": 10.0}
    stored = load_scenario("cylinder11", flow=made_then).to_dict()
    now = PPOConfig(scenario="cylinder11", overrides=scenario_overrides([], FAST_GRID))
    assert "overrides" in _differing_fields(saved, now)  # spelled differently
    assert _differing_fields(saved, now, stored) == {}  # but the same scenario
    changed = PPOConfig(scenario="cylinder11",
                        overrides=scenario_overrides([("flow.lattice_velocity", 0.04)], FAST_GRID))
    assert set(_differing_fields(saved, changed, stored)) == {"overrides"}
