"""The evaluation report's flow figures: vorticity, and the animation of both wakes."""

import numpy as np
import torch
from PIL import Image

import afc_graph
from agents import figures
from agents.evaluate import FRAME_DT, rollout
from agents.figures import vorticity

from ..conftest import FAST, TEST_BANK


def test_vorticity_of_a_solid_rotation_and_a_shear_flow():
    n = 8  # cells per diameter
    x, y = np.meshgrid((np.arange(40) + 0.5) / n, (np.arange(24) + 0.5) / n, indexing="ij")
    rotation = np.stack([-0.7 * y, 0.7 * x])  # rigid rotation at rate 0.7: vorticity 1.4 everywhere
    np.testing.assert_allclose(vorticity(rotation, n), 1.4, atol=1e-12)
    shear = np.stack([np.sin(y), np.zeros_like(y)])  # u_x(y): vorticity -du_x/dy
    interior = (slice(1, -1), slice(1, -1))
    np.testing.assert_allclose(vorticity(shear, n)[interior], -np.cos(y)[interior], atol=4e-3)  # second order: h²/6
    batch = np.stack([rotation, shear])  # leading axes are batch axes
    np.testing.assert_array_equal(vorticity(batch, n)[0], vorticity(rotation, n))


def test_the_animation_shows_both_wakes_frame_by_frame(tmp_path):
    env = afc_graph.make_env("cylinder11", num_envs=2, flow=FAST, bank=TEST_BANK)
    blowing = lambda obs, edge_index: torch.full((obs.shape[0],), 2.0)  # noqa: E731  a constant jet command
    res = rollout(env, blowing, 3.0, frames=True)
    assert res["frames"].shape[:3] == (round(3.0 / FRAME_DT), 2, 2)  # frames, flows, (u_x, u_y)
    np.testing.assert_allclose(np.diff(res["frame_t"]), FRAME_DT, atol=1e-9)
    assert abs(res["frame_t"][-1] - 3.0) < 1e-9  # the last frame is the end of the run
    # flow 0 is controlled, flow 1 is not: their wakes differ once the jets act, and the last frame is the end state
    assert not np.allclose(res["frames"][-1, 0], res["frames"][-1, 1])
    np.testing.assert_allclose(res["frames"][-1, 0], res["u_now"], rtol=1e-6, atol=1e-6)
    figures.wake_animation(env, res, tmp_path / "wake.gif", "blowing")
    with Image.open(tmp_path / "wake.gif") as gif:
        assert gif.n_frames == len(res["frame_t"])
    figures.flow_field(env, res, tmp_path / "flowfield.png")
    assert (tmp_path / "flowfield.png").stat().st_size > 5000
