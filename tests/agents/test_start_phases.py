"""The start-phase evaluation: the greedy closed loop of `afc-graph evaluate`, from each phase of the bank."""

import pytest

from agents.evaluate import evaluate
from agents.ppo import PPOConfig, Trainer

from ..conftest import BENCHMARKS, FAST, TEST_BANK, benchmark


@pytest.fixture(scope="module")
def start_phases():
    return benchmark("start_phases")


def test_each_phase_runs_the_evaluation_of_that_phase(start_phases, tmp_path):
    Trainer(PPOConfig(iterations=1, num_envs=2, t_end=1.0, overrides={"bank": TEST_BANK, "flow": FAST}), tmp_path,
            progress=False).run()
    checkpoint = tmp_path / "checkpoint.pt"
    found = start_phases.start_phases(checkpoint, t_end=12.0, phases=[0, 3])
    # the same kernel as the benchmark's (the native one on the CPU), so that the figures agree to the bit
    one = evaluate(checkpoint, tmp_path / "eval", t_end=12.0, phase=3, compile=True, animation=False)
    one = one["windows"]["t10-20"]
    zero, three = found["phases"]
    assert (zero["phase"], three["phase"], found["iterations"]) == (0, 3, 1)
    assert three["windows"]["t10-20"]["drag_reduction_percent"] == one["drag_reduction_percent"]
    assert three["windows"]["t10-20"]["r_D"] == one["r_D"]
    # another phase is another flow, and the spread over the phases spans both
    assert zero["mean_cd_uncontrolled"] != three["mean_cd_uncontrolled"]
    over = found["over_phases"]["t10-20"]["drag_reduction_percent"]
    values = sorted(r["windows"]["t10-20"]["drag_reduction_percent"] for r in found["phases"])
    assert (over["min"], over["max"]) == (values[0], values[1])
    with pytest.raises(ValueError, match=r"phases: \[8\] outside the bank's phases 0\.\.7"):
        start_phases.start_phases(checkpoint, t_end=1.0, phases=[8])


def test_bad_arguments_are_refused(start_phases, capsys):
    some_file = str(BENCHMARKS / "start_phases.py")  # a file that exists, so that only the argument under test is wrong
    for argv, named in ((["x.pt"], "no such file"), ([some_file, "--t-end", "0"], "--t-end"),
                        ([some_file, "--t-end", "nan"], "--t-end"), ([some_file, "--t-end", "1e9"], "--t-end")):
        with pytest.raises(SystemExit):
            start_phases.main(argv)
        assert named in capsys.readouterr().err
