"""The planner's model of the flow (controller.forecast): exact, frozen, still water."""

import numpy as np
import pytest
from taichinav.kernels import swarm as ksw

from taichinav.navigation.run_loop import Navigator
from taichinav.wake import analytic

from .helpers import paper_config, scenarios

# a cross-stream crossing in a uniform current of 0.5 U along +x: 1.67 D across at the
# transverse bound 0.2 U takes 8.3 D/U, in which the current would carry a swimmer 4 D
# downstream. R_yy = 1 (not the paper's 10) so that the planner does cross at the bound.
CURRENT = (0.5, 0.0)
START, TARGET = [0.0, 0.0], [0.0, 2.0]


def _run(forecast, wake, kind="mppi"):
    cfg = paper_config(swimmer={"max_time": 14.0, "save_every": 5},
                       controller={"forecast": forecast, "r": (0.1, 1.0, 0.1), "kind": kind})
    nav = Navigator(cfg, wake, batch_size=2)
    return nav.run_batch(np.arange(2), scenarios([START, [1.0, -1.0]], [TARGET, [1.0, 1.0]]))


@pytest.fixture(scope="module")
def current():
    return analytic.uniform(velocity=CURRENT, extent=((-4, 12), (-4, 4)), spacing=0.5)


def test_frozen_forecast_is_exact_in_a_steady_flow(current):
    # nothing changes in time, so holding the current instant changes nothing, bit for bit
    exact, frozen = _run("exact", current), _run("frozen", current)
    assert np.all(exact["status"] == ksw.REACHED)
    np.testing.assert_array_equal(exact["trajectory"], frozen["trajectory"])
    np.testing.assert_array_equal(exact["nav_time"], frozen["nav_time"])


def drift(out):
    """Furthest downstream of the start, D."""
    return np.nanmax(out["trajectory"][:, :, 0] - out["trajectory"][:, :1, 0], axis=1)


def test_a_still_water_planner_is_carried_downstream_and_arrives_later(current):
    exact, still = _run("exact", current), _run("still", current)
    assert np.all(exact["status"] == ksw.REACHED) and np.all(still["status"] == ksw.REACHED)

    # the exact planner holds its line against the current (u_x = -0.5 is inside the bound
    # 0.9); the still-water planner answers the current only once it has been carried off
    assert np.all(drift(exact) < 0.12), drift(exact)
    assert np.all(drift(still) > drift(exact) + 0.1), (drift(still), drift(exact))
    assert np.all(still["nav_time"] > exact["nav_time"])
    # and the exact planner is within a few steps of the bang-bang time (2 - 1/3) / 0.2
    assert np.all(exact["nav_time"] <= (2 - 1 / 3) / 0.2 + 0.5), exact["nav_time"]


def test_gradient_mpc_plans_in_still_water_too(current):
    # the same crossing with the paper's own controller: the still-water plan drifts off the
    # line the exact MPPI planner holds (< 0.12 D, above), and still arrives
    out = _run("still", current, kind="gradient")
    assert np.all(out["status"] == ksw.REACHED)
    assert np.all(drift(out) > 0.15), drift(out)


def test_frozen_forecast_differs_in_an_unsteady_wake():
    wake = analytic.karman(extent=((-2, 12), (-4, 4)), spacing=0.1)
    cfg = lambda f: paper_config(swimmer={"max_time": 3.0},  # noqa: E731
                                 controller={"forecast": f})
    sc = scenarios([[3, -1.5], [5, -2.0]], [[3.5, 1.0], [4, 1.5]])
    a = Navigator(cfg("exact"), wake, batch_size=2).run_batch(np.arange(2), sc)
    b = Navigator(cfg("frozen"), wake, batch_size=2).run_batch(np.arange(2), sc)
    assert not np.array_equal(a["trajectory"], b["trajectory"])
