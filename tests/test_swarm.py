"""The plant and statuses: RK4 drifters, leaving the field, hitting the body."""

import numpy as np
import pytest
from taichinav.kernels import swarm as ksw

from taichinav.navigation.run_loop import Navigator
from taichinav.wake import analytic
from taichinav.wake.file import Wake

from .helpers import paper_config, scenarios

pytestmark = pytest.mark.vulkan  # also in the Vulkan subset (tests/test_vulkan.py)


def test_rk4_drifters_return_after_one_turn():
    # omega chosen so one turn is exactly 126 steps of dt = 0.05
    steps = 126
    omega = 2 * np.pi / (steps * 0.05)
    wake = analytic.rotation(omega=omega, half_width=2.0, spacing=0.1)
    cfg = paper_config(controller={"kind": "none"},
                       swimmer={"max_time": steps * 0.05, "save_every": 1})
    nav = Navigator(cfg, wake, batch_size=8)
    rng = np.random.default_rng(3)
    r = rng.uniform(0.3, 1.5, 8)
    a = rng.uniform(0, 2 * np.pi, 8)
    starts = np.stack([r * np.cos(a), r * np.sin(a)], 1)
    out = nav.run_batch(np.arange(8), scenarios(starts, starts + 100.0))
    assert np.all(out["status"] == ksw.TIMED_OUT)
    traj = out["trajectory"][:, : steps + 1]
    radii = np.linalg.norm(traj, axis=2)
    assert np.max(np.abs(radii - r[:, None])) < 1e-4  # stays on its circle
    np.testing.assert_allclose(out["final_position"], starts, atol=1e-4)  # back after a turn
    # and half a turn puts it opposite (a real rotation, not a frozen drifter)
    np.testing.assert_allclose(traj[:, steps // 2], -starts, atol=2e-2)


def test_drifter_leaving_the_field_is_flagged():
    wake = analytic.uniform(velocity=(1.0, 0.0), extent=((0, 4), (-1, 1)), spacing=0.5)
    cfg = paper_config(controller={"kind": "none"}, swimmer={"max_time": 10.0})
    nav = Navigator(cfg, wake, batch_size=2)
    out = nav.run_batch(np.arange(2), scenarios([[0.5, 0.0], [3.0, 0.5]], [[9, 9], [9, 9]]))
    assert np.all(out["status"] == ksw.LEFT_FIELD)
    # it stops at its last position inside the field, never clamped to a wrong velocity
    assert np.all(out["final_position"][:, 0] <= 4.0)
    assert np.all(out["final_position"][:, 0] > 3.9)


def test_drifter_hits_the_body():
    x = np.linspace(-2, 4, 61)
    y = np.linspace(-1, 1, 21)
    vel = np.zeros((1, 61, 21, 2), np.float32)
    vel[..., 0] = 1.0
    X, Y = np.meshgrid(x, y, indexing="ij")
    solid = ((X**2 + Y**2) < 0.25).astype(np.uint8)
    wake = Wake(x=x, y=y, t=np.zeros(1), velocity=vel, solid=solid)
    cfg = paper_config(controller={"kind": "none"}, swimmer={"max_time": 8.0})
    nav = Navigator(cfg, wake, batch_size=2)
    out = nav.run_batch(np.arange(2), scenarios([[-1.5, 0.0], [-1.5, 0.9]], [[9, 9], [9, 9]]))
    assert out["status"][0] == ksw.HIT_BODY
    assert abs(out["final_position"][0, 0] + 0.5) < 0.1
    assert out["status"][1] == ksw.LEFT_FIELD  # passes above the body and leaves downstream
