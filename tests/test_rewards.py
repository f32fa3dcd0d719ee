import math

import pytest
import torch

from afc_graph.rewards import DragLiftReward


def test_closed_form_ema_equals_step_by_step():
    r = DragLiftReward("relative_drag", 0.2, 0.25, 0.01, 3.2, 2.9, batch=2, dtype=torch.float64)
    drag = 3.0 + torch.rand(2, 37, dtype=torch.float64)
    lift = torch.randn(2, 37, dtype=torch.float64)
    r.update(drag, lift)
    d = math.exp(-0.01 / 0.25)
    ema_d, ema_l = torch.full((2,), 3.2, dtype=torch.float64), torch.zeros(2, dtype=torch.float64)
    for k in range(37):
        ema_d = d * ema_d + (1 - d) * drag[:, k]
        ema_l = d * ema_l + (1 - d) * lift[:, k]
    torch.testing.assert_close(r.mean_drag, ema_d)
    torch.testing.assert_close(r.mean_lift, ema_l)


def test_relative_drag_is_0_uncontrolled_and_1_at_the_floor():
    r = DragLiftReward("relative_drag", 0.2, 0.01, 0.01, 3.2, 2.9, batch=1, dtype=torch.float64)
    zero_lift = torch.zeros(1, 500, dtype=torch.float64)
    assert float(r.update(torch.full((1, 500), 3.2, dtype=torch.float64), zero_lift)) == pytest.approx(0)
    assert float(r.update(torch.full((1, 500), 2.9, dtype=torch.float64), zero_lift)) == pytest.approx(1)
    value = r.update(torch.full((1, 500), 2.9, dtype=torch.float64), torch.full((1, 500), -0.5, dtype=torch.float64))
    assert float(value) == pytest.approx(1 - 0.2 * 0.5)


def test_rabault_reward():
    r = DragLiftReward("rabault", 0.2, 0.01, 0.01, 3.2, 2.9, batch=1, dtype=torch.float64)
    value = r.update(torch.full((1, 500), 3.0, dtype=torch.float64), torch.full((1, 500), 0.5, dtype=torch.float64))
    assert float(value) == pytest.approx(-3.0 - 0.1)
    with pytest.raises(ValueError, match="allowed: 'relative_drag', 'rabault'"):
        DragLiftReward("drag", 0.2, 0.1, 0.01, 3.2, 2.9, batch=1)


def _mean_lift_penalty(lift_ema_time, lift: torch.Tensor, dt: float) -> float:
    """Mean lift penalty over the second half of ``lift (n,)``, one update per 25 solver steps (an action)."""
    r = DragLiftReward("relative_drag", 0.2, 0.25, dt, 3.2, 2.9, batch=1, dtype=torch.float64,
                       lift_ema_time=lift_ema_time)
    drag = torch.full((1, 25), 3.2, dtype=torch.float64)
    penalties = [float(-r.update(drag, chunk[None])) for chunk in lift.split(25)]
    return sum(penalties[len(penalties) // 2:]) / (len(penalties) - len(penalties) // 2)


def test_a_lift_average_over_a_shedding_period_penalises_a_steady_lift_and_not_the_shedding():
    """With the default average (0.25 t*) the penalty follows |C_L(t)|: the shedding's lift (amplitude 1) costs
    about as much as a steady lift of 0.5 with a third of the oscillation, which is what the trained policies
    settle on. Averaged over one shedding period the oscillation drops out and the steady lift is what pays."""
    dt = 0.01
    t = torch.arange(0, 60, dt, dtype=torch.float64)
    shedding = torch.sin(2 * math.pi * 0.3 * t)
    biased = 0.5 + 0.3 * shedding
    short = [_mean_lift_penalty(None, s, dt) for s in (shedding, biased)]
    period = [_mean_lift_penalty(1 / 0.3, s, dt) for s in (shedding, biased)]
    assert short[0] == pytest.approx(0.2 * 0.905 * 2 / math.pi, rel=0.03)  # the EMA keeps 90% of |C_L|
    assert short[1] == pytest.approx(0.2 * 0.5, rel=0.03) and short[1] < short[0]
    assert period[0] < 0.04 and period[1] == pytest.approx(0.2 * 0.5, rel=0.03)
    # the default (None) is the drag's time constant, exactly as before the option
    a, b = (DragLiftReward("rabault", 0.2, 0.25, dt, 3.2, 2.9, batch=1, lift_ema_time=v) for v in (None, 0.25))
    x = torch.randn(1, 40)
    assert torch.equal(a.update(x, x), b.update(x, x))
