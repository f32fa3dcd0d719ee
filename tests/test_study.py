"""The study script's smoke mode end to end, and its plateau criterion."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from .conftest import benchmark

ROOT = Path(__file__).resolve().parents[1]


def _saturating(rng, n: int, tau: float) -> list[float]:
    """A learning curve that saturates at 20 with time constant ``tau`` iterations, with noise."""
    return list(20 - 30 * np.exp(-np.arange(n) / tau) + rng.normal(0, 0.5, n))


def test_the_plateau_criterion():
    plateau = benchmark("study_summary").plateau
    rng = np.random.default_rng(0)
    rising = np.linspace(-10, 20, 200) + rng.normal(0, 0.5, 200)
    saturating = _saturating(rng, 200, 20)
    assert not plateau(rising)["plateaued"]  # still gaining: about 20% of its gain in the last 20%
    assert plateau(saturating)["plateaued"] and abs(plateau(saturating)["late_gain_share"]) < 0.02
    assert not plateau(saturating[:40])["plateaued"]  # too short to call
    assert plateau([1.0])["late_gain_share"] is None


def test_a_collapse_is_not_taken_for_a_plateau():
    plateau = benchmark("study_summary").plateau
    rng = np.random.default_rng(3)
    saturating = _saturating(rng, 600, 60)
    collapsed = saturating + [10.0, -5.0]  # two iterations fall by a third and a half of the total gain
    assert plateau(saturating)["plateaued"]
    found = plateau(collapsed)
    assert found["late_gain_share"] < 0.02  # a fall is no late gain: the smoothed return alone cannot tell
    assert found["recent_offset_share"] < -0.02 and not found["plateaued"]
    level = float(np.mean(saturating[-60:]))
    assert not plateau(collapsed + [level] * 10)["plateaued"]  # back at its level, the fall still in the smoothing
    assert plateau(collapsed + [level] * 80)["plateaued"]  # and a plateau again once the fall has left it


def test_a_run_that_loses_ground_is_falling_not_flat():
    plateau = benchmark("study_summary").plateau
    rng = np.random.default_rng(4)
    saturating = _saturating(rng, 600, 60)
    sinking = saturating + list(19.5 - np.arange(150) * 0.006 + rng.normal(0, 0.5, 150))  # a slow, steady loss
    found = plateau(sinking)
    assert found["late_gain_share"] < -0.02 and abs(found["recent_offset_share"]) <= 0.02
    assert not found["plateaued"]
    # collapsed to about 12 and flat there long enough for the smoothing to catch up: the fall is still
    # inside the last 20% of the iterations, so the run is not flat over them
    lower = saturating + list(12 + rng.normal(0, 0.5, 110))
    found = plateau(lower)
    assert abs(found["recent_offset_share"]) <= 0.02 and found["late_gain_share"] < -0.02
    assert not found["plateaued"]


def test_the_flat_projection_is_the_fewest_flat_iterations_that_meet_the_criterion():
    module = benchmark("study_summary")
    rng = np.random.default_rng(1)
    saturating = _saturating(rng, 200, 20)
    assert module.plateau(saturating)["plateaued"] and module.iterations_to_plateau(saturating) == 0
    rising = list(np.linspace(-10, 20, 120))
    k = module.iterations_to_plateau(rising)
    flat = float(np.mean(rising[-10:]))
    assert k > 0
    assert module.plateau(rising + [flat] * k)["plateaued"]
    assert not module.plateau(rising + [flat] * (k - 1))["plateaued"]
    assert module.iterations_to_plateau(rising, limit=k - 1) is None  # bounded work


def test_plateau_meetings_list_every_stretch_after_which_the_criterion_held():
    module = benchmark("study_summary")
    rng = np.random.default_rng(2)
    first = 20 - 30 * np.exp(-np.arange(150) / 15) + rng.normal(0, 0.3, 150)  # saturates...
    returns = list(first) + list(first[-1] + np.linspace(0, 30, 100))  # ...then climbs again
    meetings = module.plateau_meetings(returns)
    met = [n for n in range(1, len(returns) + 1) if module.plateau(returns[:n])["plateaued"]]
    assert meetings and [n for a, b in meetings for n in range(a, b + 1)] == met
    assert all(b < c - 1 for (_, b), (c, _) in zip(meetings, meetings[1:]))  # stretches are maximal
    assert meetings[-1][1] < 150 + 20 and not module.plateau(returns)["plateaued"]  # met, then climbed again
    assert module.plateau_meetings(list(np.linspace(0, 10, 120))) == []


def test_block_means_cover_the_completed_blocks_by_iteration_number():
    history = [{"iteration": i, "charts/episodic_return": float(i)} for i in range(1, 46)]
    blocks = benchmark("study_summary").block_means(history)
    assert blocks == [{"first": 1, "last": 19, "return": 10.0}, {"first": 20, "last": 39, "return": 29.5}]


def test_the_study_script_runs_every_step_in_smoke_mode(tmp_path):
    env = {**os.environ, "AFC": f"{sys.executable} -m agents.cli", "PYTHON": sys.executable, "STUDY": str(tmp_path),
           "JOBS": "2"}  # the runs two at a time, as on this machine's two cores
    earlier = "a log line of an earlier session of this run\n"
    (tmp_path / "gcn_s0.log").write_text(earlier)  # a resumed run appends to its log
    done = subprocess.run(["bash", str(ROOT / "benchmarks" / "paper_study.sh"), "--smoke"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    log = (tmp_path / "gcn_s0.log").read_text()
    assert log.startswith(earlier) and '"iteration": 1' in log[len(earlier):]
    result = json.loads((tmp_path / "summary.json").read_text())
    summary = result["policies"]
    assert {k: v["seeds"] for k, v in summary.items()} == {"gcn": [0, 1, 2], "mlp": [0, 1], "egcn": [0]}
    assert all(v["iterations"] == [1] * len(v["seeds"]) for v in summary.values())
    # every invariance experiment summarised, by policy, over the training seeds and start phases
    assert set(result["invariance"]) == {"permute", "reflect", "rotate", "layout_wake9", "layout_ring",
                                         "layout_random11"}
    permuted = result["invariance"]["permute"]
    assert len(permuted["gcn"]["checkpoints"]) == 3 and permuted["gcn"]["passed"] == permuted["gcn"]["checks"]
    assert set(result["invariance"]["reflect"]) == {"gcn", "egcn", "mlp"}
    assert result["invariance"]["reflect"]["egcn"]["passed"] == 1
    assert "| zero-shot transfer to |" in (tmp_path / "summary.md").read_text()
    wake9 = result["invariance"]["layout_wake9"]["gcn"]["by_checkpoint"]
    assert sorted(c["run"] for c in wake9) == ["gcn_s0", "gcn_s1", "gcn_s2"]  # each checkpoint over its phases
    assert "| zero-shot transfer to | run | iteration |" in (tmp_path / "summary.md").read_text()
    chattering = result["chatter"]
    # one impulse response per geometry (the equivariant GCN's is centred), a closed loop per checkpoint
    assert [(r["scenario"], r["bulk_viscosity_ratio"]) for r in chattering["impulse"]] == [
        ("cylinder11", 10.0), ("cylinder11_centred", 10.0)]
    runs = sorted(Path(r["checkpoint"]).parent.name for r in chattering["closed_loop"])
    assert runs == ["egcn_s0", "gcn_s0", "gcn_s1", "gcn_s2"]
    assert all(0 <= w["q_fast_share"] <= 1 for r in chattering["closed_loop"] for w in r["windows"])
    assert "| run | iteration | bulk viscosity ζ / ν | other settings |" in (tmp_path / "summary.md").read_text()
    for name in ("permute", "reflect", "rotate", "layout_wake9", "layout_ring", "layout_random11"):
        assert (tmp_path / name / "invariance.json").exists(), name
    assert (tmp_path / "learning_curves.png").stat().st_size > 5000
    for kl in ("0.025", "0.1"):
        runs = {tmp_path / "kl_target" / f"kl{kl}": "tanh", tmp_path / "critic" / f"linear_kl{kl}": "linear"}
        for run, head in runs.items():
            ppo = json.loads((run / "config.json").read_text())["ppo"]
            assert ppo["target_kl"] == float(kl) and ppo["critic_head"] == head
            assert (run / "eval" / "evaluation.json").exists()
    reward = json.loads((tmp_path / "reward" / "lift_period" / "config.json").read_text())["scenario"]["reward"]
    assert reward["lift_ema_time"] == 3.3 and (tmp_path / "reward" / "lift_period" / "eval").is_dir()
    slow_lr = json.loads((tmp_path / "actor_lr" / "gcn_lr5e-5_s2" / "config.json").read_text())["ppo"]
    assert (slow_lr["policy"], slow_lr["actor_lr"], slow_lr["actor_lr_final"]) == ("gcn", 5e-5, 2.5e-5)
    reference = json.loads((tmp_path / "actor_lr" / "mlp_lr2e-4_s1" / "config.json").read_text())["ppo"]
    assert (reference["policy"], reference["seed"], reference["actor_lr"]) == ("mlp", 1, 2e-4)
    assert (tmp_path / "actor_lr" / "mlp_lr2e-4_s1" / "eval" / "evaluation.json").exists()
    compared = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "compare_runs.py"), f"a={tmp_path / 'gcn_s0'}",
                               f"b={tmp_path / 'critic' / 'linear_kl0.1'}", "--out", str(tmp_path / "c.png")],
                              capture_output=True, text=True, timeout=120)
    rows = [json.loads(line) for line in compared.stdout.splitlines()]
    assert [(r["run"], r["iterations"]) for r in rows] == [("a", 1), ("b", 1)], compared.stderr[-2000:]
    assert (tmp_path / "c.png").stat().st_size > 5000
    lr = tmp_path / "actor_lr"
    grouped = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "compare_runs.py"),
                              *(f"gcn={lr / f'gcn_lr2e-4_s{seed}'}" for seed in range(3)),
                              f"mlp={lr / 'mlp_lr2e-4_s0'}"],
                             capture_output=True, text=True, timeout=120)
    gcn, mlp = (json.loads(line) for line in grouped.stdout.splitlines())
    assert (gcn["run"], gcn["seeds"], mlp["seeds"]) == ("gcn", 3, 1), grouped.stderr[-2000:]
    assert gcn["return_last5"]["min"] <= gcn["return_last5"]["mean"] <= gcn["return_last5"]["max"]
    for run in ("gcn_s0", "mlp_s0", "egcn_s0"):
        assert json.loads((tmp_path / run / "config.json").read_text())["ppo"]["critic_head"] == "linear"
    assert "| gcn_s2 | 1 |" in (tmp_path / "summary.md").read_text()
    assert "| linear |" in (tmp_path / "summary.md").read_text()


def _fake_run(study: Path, name: str, returns, evaluated_at=None):
    run = study / name
    run.mkdir()
    rows = ["charts/episodic_return,charts/mean_drag"] + [f"{r},3.1" for r in returns]
    (run / "progress.csv").write_text("\n".join(rows) + "\n")
    if evaluated_at is not None:
        side = {"mean_cd": 3.1, "amp_cl": 0.5, "mean_q": 0.0, "amp_q": 0.01}
        window = {"drag_reduction_percent": 3.0, "r_D": -0.5, "r_F": -0.5, "controlled": side, "uncontrolled": side}
        report = {"iterations": evaluated_at, "windows": {"t10-20": window, "t50-100": window}}
        (run / "eval").mkdir()
        (run / "eval" / "evaluation.json").write_text(json.dumps(report))


def test_seeds_at_different_iterations_are_compared_where_all_have_reached(tmp_path):
    module = benchmark("study_summary")
    _fake_run(tmp_path, "gcn_s0", np.arange(30.0), evaluated_at=25)  # trained on after its evaluation
    _fake_run(tmp_path, "gcn_s1", np.arange(12.0) * 2, evaluated_at=12)
    runs = module.collect(tmp_path)
    summary = module.summarise(runs)["gcn"]
    assert summary["matched_iteration"] == 12 and summary["evaluated_at"] == [25, 12]
    # the last 10 of the first 12 iterations: returns 2..11 and 4..22
    assert summary["return_at_matched"]["min"] == np.mean(np.arange(2.0, 12.0))
    assert summary["return_at_matched"]["max"] == np.mean(np.arange(2.0, 12.0) * 2)
    text = module.markdown(module.summarise(runs), runs)
    assert "| 25 (stale) |" in text and "| 12 |" in text
    assert "2 seeds evaluated, at iterations 25, 12" in text


def test_runs_under_one_label_are_compared_as_seeds_with_their_evaluations(tmp_path):
    for seed, returns in enumerate((np.arange(10.0), np.arange(12.0) * 2)):
        _fake_run(tmp_path, f"gcn_s{seed}", returns, evaluated_at=len(returns))
        report = tmp_path / f"gcn_s{seed}" / "eval" / "evaluation.json"
        evaluated = json.loads(report.read_text())
        evaluated["windows"]["t10-20"]["drag_reduction_percent"] = 2.0 + seed
        report.write_text(json.dumps(evaluated))
    _fake_run(tmp_path, "mlp_s0", np.arange(20.0))  # not evaluated
    runs = [f"gcn={tmp_path / 'gcn_s0'}", f"gcn={tmp_path / 'gcn_s1'}", f"mlp={tmp_path / 'mlp_s0'}"]
    compared = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "compare_runs.py"), *runs],
                              capture_output=True, text=True, timeout=120)
    gcn, mlp = (json.loads(line) for line in compared.stdout.splitlines())
    assert (gcn["seeds"], gcn["iterations"], gcn["of"], mlp["seeds"]) == (2, 10, [10, 12], 1), compared.stderr
    # the last 5 of the first 10 iterations: returns 5..9 and 10..18
    assert gcn["return_last5"] == {"mean": 10.5, "min": 7.0, "max": 14.0} and mlp["return_last5"] == 7.0
    assert gcn["t10-20"]["drag_reduction_percent"] == {"mean": 2.5, "min": 2.0, "max": 3.0}
    assert gcn["t50-100"]["r_D"] == {"mean": -0.5, "min": -0.5, "max": -0.5} and "t10-20" not in mlp


def test_the_bias_steadiness_spans_the_running_and_the_10_t_means(tmp_path):
    module = benchmark("study_summary")
    t = np.arange(1, 33201) * 0.003  # an evaluation's sampling over t* in (0, 99.6]
    q = np.where(t < 70.0, 0.02, 0.05)  # a bias that steps up once, at t* = 70
    (tmp_path / "eval").mkdir()
    np.savez(tmp_path / "eval" / "series.npz", t=t, cd=np.zeros((2, len(t))), cl=np.zeros((2, len(t))),
             q=np.stack([q, np.zeros_like(q)]))
    b = module.bias_steadiness(tmp_path)
    # the 10 t* means: 0.02 over 50-60 and 60-70, 0.05 from 70 on; the 2 t* running mean passes between them
    assert np.allclose([b["span_min"], b["span_max"], b["running_min"], b["running_max"]], [0.02, 0.05, 0.02, 0.05],
                       rtol=0, atol=1e-12)
    np.savez(tmp_path / "eval" / "series.npz", t=t[t < 20], cd=np.zeros((2, 0)), cl=np.zeros((2, 0)),
             q=np.zeros((2, int((t < 20).sum()))))
    assert module.bias_steadiness(tmp_path) is None  # a 20 t* evaluation does not cover [50, 100]


def test_the_actuation_spectrum_finds_a_peak_between_its_bins(tmp_path):
    module = benchmark("study_summary")
    t = np.arange(1, 33201) * 0.003  # an evaluation's sampling over t* in (0, 99.6]
    # Q: the wake's frequency plus a chatter at the control rate that holds most of its power
    q = np.stack([0.01 * np.sin(2 * np.pi * 0.307 * t) + 0.015 * np.sin(2 * np.pi * 2.0 * t), np.zeros_like(t)])
    cl = np.stack([np.sin(2 * np.pi * 0.29 * t), np.sin(2 * np.pi * 0.3013 * t) + 0.1 * np.sin(2 * np.pi * 0.9 * t)])
    (tmp_path / "eval").mkdir()
    np.savez(tmp_path / "eval" / "series.npz", t=t, cd=np.zeros_like(q), cl=cl, q=q)
    peaks = module.actuation_peak(tmp_path)
    # bins of 0.02 over [50, 100]: 0.307 and 0.3013 both lie between bins
    assert abs(peaks["q_peak_st"] - 0.307) < 0.002 and abs(peaks["cl_uncontrolled_peak_st"] - 0.3013) < 0.002
    assert abs(peaks["cl_peak_st"] - 0.29) < 0.002 and abs(peaks["q_fast_share"] - 0.9 / 1.3) < 0.01
    runs = [{"run": ".", "actuation": peaks}]
    assert module.actuation_spectra(tmp_path, runs, tmp_path / "spectra.png")
    assert (tmp_path / "spectra.png").stat().st_size > 5000
