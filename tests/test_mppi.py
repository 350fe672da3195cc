"""MPPI contracts: bang-bang reach times, bounds, determinism across thread counts."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from taichinav.kernels import swarm as ksw

from taichinav.navigation.run_loop import Navigator
from taichinav.wake import analytic

from .helpers import paper_config, scenarios

DT = 0.05
RADIUS = 1.0 / 3.0


@pytest.fixture(scope="module")
def still_nav():
    """MPPI in still water, compiled once for the module."""
    wake = analytic.uniform(velocity=(0.0, 0.0), extent=((-8, 8), (-8, 8)), spacing=1.0)
    return Navigator(paper_config(swimmer={"max_time": 12.0}), wake, batch_size=16)


@pytest.mark.vulkan
def test_reaches_in_bang_bang_time_without_flow(still_nav):
    # target 5 D away along x: at the bound 0.9 the first arrival at |e| <= 1/3 is at
    # (5 - 1/3) / 0.9 = 5.185 D/U; allow two steps, never faster (the bound is hard)
    out = still_nav.run_batch(np.arange(4), scenarios(
        [[0, 0], [-2, 3], [1, -1], [4, 0]], [[5, 0], [3, 3], [6, -1], [-1, 0]]))
    ideal = (5 - RADIUS) / 0.9
    assert np.all(out["status"] == ksw.REACHED)
    assert np.all(out["nav_time"] >= ideal - 1e-6)
    assert np.all(out["nav_time"] <= ideal + 2 * DT + 1e-6), out["nav_time"]
    # the transverse control stays small: R_yy = 10 penalises it and nothing calls for it
    u = out["control"]
    assert np.nanmax(np.abs(u[..., 1])) < 0.05


def test_reach_time_against_a_uniform_headwind():
    wake = analytic.uniform(velocity=(-0.3, 0.0), extent=((-2, 10), (-4, 4)), spacing=1.0)
    nav = Navigator(paper_config(swimmer={"max_time": 12.0}), wake, batch_size=2)
    out = nav.run_batch(np.arange(2), scenarios([[0, 0], [1, 1]], [[5, 0], [6, 1]]))
    ideal = (5 - RADIUS) / (0.9 - 0.3)
    assert np.all(out["status"] == ksw.REACHED)
    assert np.all(out["nav_time"] >= ideal - 1e-6)
    assert np.all(out["nav_time"] <= ideal + 2 * DT + 1e-6), out["nav_time"]


@pytest.mark.vulkan
@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(bx=st.floats(0.05, 1.5), by=st.floats(0.05, 1.5),
       tx=st.floats(-6, 6), ty=st.floats(-6, 6), seed=st.integers(0, 2**31 - 1),
       rho=st.floats(0.0, 0.95), scale=st.floats(0.1, 2.0))
def test_controls_never_exceed_bounds(still_nav, bx, by, tx, ty, seed, rho, scale):
    sw = still_nav.swarm
    sw.set_params((1, 1), (0.1, 10), (bx, by), (scale * bx, scale * by), 0.1, RADIUS, 1000.0,
                  rho)
    n = 16
    rng = np.random.default_rng(seed)
    starts = rng.uniform(-3, 3, (n, 2))
    targets = starts + np.array([tx, ty]) + rng.normal(0, 1, (n, 2))
    sc = scenarios(starts, targets)
    ids = np.arange(n, dtype=np.int32)
    sw.reset(sc.start, sc.target, np.zeros(n, np.float32), ids, n)
    for step in range(25):
        sw.control_step(step, 10**6, seed & 0xFFFFFFFF)
        u = sw.applied.to_numpy()
        assert np.all(np.abs(u[:, 0]) <= bx * (1 + 1e-6))
        assert np.all(np.abs(u[:, 1]) <= by * (1 + 1e-6))
    # no sampled bound, noise scale or correlation makes the plan blow up (NaN weights);
    # bang-bang use of the bound is checked by test_reaches_in_bang_bang_time_without_flow
    pos = sw.position.to_numpy()
    assert np.all(np.isfinite(pos))
    sw.set_params((1, 1), (0.1, 10), (0.9, 0.2), (0.45, 0.1), 0.1, RADIUS, 1000.0, 0.8)


def test_same_seed_same_result_and_different_seed_differs():
    wake = analytic.karman(extent=((-2, 12), (-4, 4)), spacing=0.1)
    cfg = paper_config(swimmer={"max_time": 3.0})
    starts = [[3, -1.5], [5, -2.0], [2.5, -1.0]]
    targets = [[3.5, 1.0], [4, 1.5], [3, 0.5]]
    nav = Navigator(cfg, wake, batch_size=3)
    a = nav.run_batch(np.arange(3), scenarios(starts, targets))
    b = nav.run_batch(np.arange(3), scenarios(starts, targets))
    np.testing.assert_array_equal(a["trajectory"], b["trajectory"])
    nav2 = Navigator(cfg.replace(run={"seed": 7}), wake, batch_size=3)
    c = nav2.run_batch(np.arange(3), scenarios(starts, targets))
    assert not np.array_equal(a["trajectory"], c["trajectory"])
