"""Controllers on the limit: the time-optimal feedback and MPPI with the time to go."""

import numpy as np
import pytest

from taichinav import config
from taichinav.config import ConfigError
from taichinav.limit.hj import Limit
from taichinav.limit.settings import LimitSettings
from taichinav.navigation.field import to_device
from taichinav.navigation.results import read_results
from taichinav.navigation.run_loop import load_wake_cached, run_experiment
from taichinav.wake import analytic
from taichinav.wake.file import write_wake

TARGET = [5.0, 0.5, 1.0]


@pytest.fixture(scope="module")
def wake_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("wake") / "karman.h5"
    # the default 2D wake's spacing: at 0.1 D the reachable sets of this street get thinner
    # than the scheme resolves (docs/reachability.md)
    write_wake(p, analytic.karman(extent=((-2, 9), (-3.5, 3.5)), spacing=0.05))
    return p


def cfg_for(wake, **controller):
    starts = [[x, y, 1.0] for x in (2.0, 3.5, 5.0, 6.5, 8.0) for y in (-2.5, -1.2)]
    return config.from_dict({
        "name": "t", "wake": {"source": "file", "path": str(wake)},
        "swimmer": {"max_time": 14.0},
        "controller": {"samples": 64, **controller},
        "scenarios": {"kind": "list", "starts": starts, "targets": [TARGET] * len(starts),
                      "phases": 2},
    })


def run(tmp_path, wake, name, **controller):
    out = tmp_path / f"{name}.h5"
    cfg = cfg_for(wake, **controller)
    run_experiment(cfg, out, progress=False, wake=wake)
    return read_results(out)


def test_time_optimal_feedback_attains_the_limit(tmp_path, wake_file):
    res = run(tmp_path, wake_file, "to", kind="time_optimal")
    wake, _ = load_wake_cached(wake_file, no_slip=True)  # the field runs fly ([wake] no_slip)
    lim = Limit(to_device(wake, "float32"), (0.9, 0.2))
    rel = res.release_time
    t_star = lim.to_target(np.array(TARGET[:2]), rel.min(), rel.max(), 14.0,
                           1 / 3).at(res.start, rel)
    # the run stores the limit of each row, from the same solve its controller descended
    np.testing.assert_allclose(res.t_star, t_star, rtol=1e-6)
    reached = res.status == 1
    easy = t_star < 0.8 * 14.0
    assert easy.sum() >= 6
    assert reached[easy].all()  # the feedback finds every clearly reachable target
    ok = reached & np.isfinite(t_star)
    # it never beats the limit, and it is the limit up to the solver's error
    assert np.all(res.nav_time[ok] >= t_star[ok] - lim.margin_at(t_star[ok]))
    assert np.all(res.nav_time[ok] <= t_star[ok] + lim.margin_at(t_star[ok]))
    assert np.median(res.nav_time[ok] / t_star[ok]) < 1.03
    # bang-bang: every applied control component sits on its bound
    ctrl = res.control[ok][..., :2]
    ctrl = ctrl[np.isfinite(ctrl).all(-1)]
    assert np.allclose(np.abs(ctrl), [0.9, 0.2], atol=1e-6)


def test_the_controllers_time_to_go_on_a_finer_grid(tmp_path):
    """[limit] refine puts the time to go the controllers descend on a finer grid than the
    wake's: the feedback then flies on that solve, and each row stores its T*."""
    wake_path = tmp_path / "coarse.h5"  # small and coarse: the refined solve stays cheap
    write_wake(wake_path, analytic.karman(extent=((1, 8), (-2.5, 2)), spacing=0.1))
    starts = [[x, y] for x in (3.0, 4.0, 6.5) for y in (-1.5, -0.5)]
    cfg = config.from_dict({
        "name": "t", "wake": {"source": "file", "path": str(wake_path)},
        "swimmer": {"max_time": 8.0}, "controller": {"kind": "time_optimal"},
        "scenarios": {"kind": "list", "starts": starts, "targets": [TARGET[:2]] * len(starts),
                      "phases": 1},
        "limit": {"refine": 2},
    })
    run_experiment(cfg, tmp_path / "to2.h5", progress=False, wake=wake_path)
    res = read_results(tmp_path / "to2.h5")
    wake, _ = load_wake_cached(wake_path, no_slip=True)
    lim = Limit(to_device(wake, "float32"), (0.9, 0.2), LimitSettings(refine=2))
    assert lim.shape == (141, 91)  # twice the wake's 71 x 46 nodes a side
    rel = res.release_time
    t_star = lim.to_target(np.array(TARGET[:2]), rel.min(), rel.max(), 8.0,
                           1 / 3).at(res.start, rel)
    np.testing.assert_allclose(res.t_star, t_star, rtol=1e-6)
    ok = (res.status == 1) & np.isfinite(t_star)
    assert ok.sum() >= 4
    assert np.all(res.nav_time[ok] >= t_star[ok] - lim.margin_at(t_star[ok]))
    assert np.median(res.nav_time[ok] / t_star[ok]) < 1.03


def test_mppi_with_the_time_to_go_beats_myopic_mppi(tmp_path, wake_file):
    plain = run(tmp_path, wake_file, "plain")
    term = run(tmp_path, wake_file, "term", terminal="time_to_go")
    both = (plain.status == 1) & (term.status == 1)
    assert (term.status == 1).sum() >= (plain.status == 1).sum()
    assert (term.status == 1).sum() > 0
    if both.any():
        assert np.median(term.nav_time[both]) <= np.median(plain.nav_time[both])


def test_gradient_mpc_with_the_time_to_go(tmp_path, wake_file):
    """The paper's controller with the same cost-to-go (autodiff through the time to go)."""
    plain = run(tmp_path, wake_file, "gplain", kind="gradient", iterations=10)
    term = run(tmp_path, wake_file, "gterm", kind="gradient", iterations=10,
               terminal="time_to_go")
    assert (term.status == 1).sum() >= (plain.status == 1).sum()
    assert (term.status == 1).sum() > 0
    both = (plain.status == 1) & (term.status == 1)
    if both.any():
        assert np.median(term.nav_time[both]) <= np.median(plain.nav_time[both])


def test_terminal_is_an_mpc_option():
    with pytest.raises(ConfigError, match="MPC option"):
        config.from_dict({"controller": {"kind": "time_optimal", "terminal": "time_to_go"}})
    with pytest.raises(ConfigError, match="terminal"):
        config.from_dict({"controller": {"terminal": "cost_to_come"}})
