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
