"""Scenario points against the wake they run in: starts and targets of list and wake-crossing
configs outside the wake's box or inside the body are refused in one sentence naming the first
offending row, before anything runs; reach grids keep their nodes in the body; every config
of experiments/ passes in the default wakes."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from taichinav import config
from taichinav.config import ConfigError
from taichinav.navigation import scenarios as scen
from taichinav.wake.file import Wake
from taichinav.wake.lbm_config import default_config
from taichinav.wake.lbm_run import _Run

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def default_box(dim: int) -> Wake:
    """A wake on the default LBM wake's output grid with its solid mask, no velocity: what
    the check reads (axes, span, solid), from the code that writes the default wakes."""
    gen = default_config(dim)
    axes = gen.output_axes()
    solid = _Run.solid_on_output(SimpleNamespace(axes=axes, cfg=gen))
    return Wake(x=axes[0], y=axes[1], z=axes[2] if dim == 3 else None, t=np.zeros(1),
                velocity=np.zeros((1,) * (dim + 2)), span_periodic=dim == 3, solid=solid)


def check(scenarios: dict, wake: Wake):
    cfg = config.from_dict({"scenarios": scenarios}).scenarios
    starts, targets = scen.pairs(cfg, wake.dim)
    scen.check_in_wake(cfg, starts, targets, wake)
    return starts, targets


def test_the_default_box_is_the_documented_one():
    w = default_box(2)
    assert w.bounds() == [(-2.0, 12.0), (-4.0, 4.0)]
    assert scen.in_body(np.array([[0.0, 0.0], [0.45, 0.0], [0.6, 0.0]]), w).tolist() == [
        True, True, False]


@pytest.mark.parametrize("scenarios,sentence", [
    ({"kind": "list", "starts": [[2, -2], [1e9, 0.0]], "targets": [[2, 2], [3, 1]]},
     "scenarios.starts[1] = [1e+09, 0] lies outside the wake's box (x in [-2, 12], "
     "y in [-4, 4]); every start and target must lie in the flow"),
    ({"kind": "list", "starts": [[2, -2]], "targets": [[0.1, 0.2]]},
     "scenarios.targets[0] = [0.1, 0.2] lies inside the body; "
     "every start and target must lie in the flow"),
    ({"kind": "list", "starts": [[2, -2], [3, -4.5]], "targets": [[2, 2], [2, 2]]},
     "scenarios.starts[1] = [3, -4.5] lies outside the wake's box"),
    ({"x_range": [1.0, 20.0]}, "scenarios.x_range and scenarios.start_y put the start of "
     "pair 1 at [19.0588, -2.68298], outside the wake's box (x in [-2, 12], y in [-4, 4]); "
     "keep the ranges inside the flow"),
    ({"target_y": [0.3, 5.0]}, "scenarios.x_range and scenarios.target_y put the target of "
     "pair "),
    ({"x_range": [-0.4, 0.4], "start_y": [-0.4, -0.3], "count": 5},
     "scenarios.x_range and scenarios.start_y put the start of pair 0 at [0.0094573, "
     "-0.357667], inside the body"),
    ({"kind": "reach_grid", "anchor": [0.0, 0.1]}, "scenarios.anchor = [0, 0.1] lies inside "
     "the body; move it into the flow"),
    ({"kind": "reach_grid", "mode": "from_start", "anchor": [13.0, 0.0]},
     "scenarios.anchor = [13, 0] lies outside the wake's box"),
])
def test_points_outside_the_flow_are_refused_naming_the_first_row(scenarios, sentence):
    with pytest.raises(ConfigError) as e:
        check(scenarios, default_box(2))
    assert str(e.value).startswith(sentence), str(e.value)
    assert "\n" not in str(e.value)


def test_the_span_is_checked_only_where_it_is_not_periodic():
    w3 = default_box(3)
    starts, _ = check({"kind": "list", "starts": [[2, -2, 9.0]], "targets": [[2, 2, -3.0]]},
                      w3)  # z wraps
    assert starts.shape == (1, 3)
    closed = Wake(x=w3.x, y=w3.y, z=w3.z, t=w3.t, velocity=w3.velocity, solid=w3.solid)
    with pytest.raises(ConfigError, match=r"scenarios.starts\[0\] = \[2, -2, 9\] lies outside "
                       r"the wake's box \(x in \[-2, 12\], y in \[-4, 4\], z in \[0, 3.9\]\)"):
        check({"kind": "list", "starts": [[2, -2, 9.0]], "targets": [[2, 2, 1.0]]}, closed)
    with pytest.raises(ConfigError, match="inside the body"):  # the cylinder spans z
        check({"kind": "list", "starts": [[0.2, 0.0, 3.0]], "targets": [[2, 2, 1.0]]}, w3)
    check({"kind": "list", "starts": [[1.0, -2.0]], "targets": [[2.0, 2.0]]}, w3)  # z = 0


@pytest.mark.parametrize("mode", ["to_target", "from_start"])
def test_reach_grids_keep_their_nodes_in_the_body(mode):
    """A grid over the body is no mistake: its nodes in the body run (to_target: they hit the
    body at release) and the map shows the body over them."""
    w = default_box(2)
    starts, targets = check({"kind": "reach_grid", "grid_shape": [21, 11], "grid_x": [-1, 1],
                             "grid_y": [-1, 1], "mode": mode}, w)
    nodes = starts if mode == "to_target" else targets
    body = scen.in_body(nodes, w)
    r = np.hypot(nodes[:, 0], nodes[:, 1])
    assert body.sum() > 10 and body[r < 0.45].all() and not body[r > 0.55].any()


def _study_points(cfg) -> list[dict]:
    """The scenarios a config's study runs beyond its own: the case study's pair, the
    robustness study's reach maps anchored at it."""
    s = cfg.study
    out = []
    if s.kind in ("case", "spanwise_bound", "robustness"):
        out.append({"kind": "list", "starts": [list(s.case_start)],
                    "targets": [list(s.case_target)], "phases": 1})
    if s.kind == "robustness" and s.reachability:
        for mode, anchor in (("to_target", s.case_target), ("from_start", s.case_start)):
            out.append({"kind": "reach_grid", "mode": mode, "anchor": list(anchor)})
    return out


@pytest.mark.parametrize("path", sorted(EXPERIMENTS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_experiment_lies_in_the_default_wakes(path):
    cfg = config.load(path)
    dims = sorted({cfg.wake.dim, *cfg.study.dims}) if cfg.wake.source == "default" else []
    if not dims:
        pytest.skip(f"{path.name} runs in its own wake")
    sc = {k: v for k, v in config.dataclasses.asdict(cfg.scenarios).items()}
    for dim in dims:
        w = default_box(dim)
        for scenarios in [sc, *_study_points(cfg)]:
            check(scenarios, w)
        starts, targets = check(sc, w)
        assert len(starts) == len(targets) > 0


def test_the_cli_refuses_a_start_far_outside_before_writing(tmp_path, capsys):
    """The issue's start at x = 1e9 in an analytic wake of the default box: exit 2, one
    sentence, no results file."""
    from taichinav.cli.main import main
    from taichinav.wake import analytic
    from taichinav.wake.file import write_wake

    wake = write_wake(tmp_path / "u.h5", analytic.uniform(spacing=1.0))
    path = tmp_path / "mine.toml"
    path.write_text(f'[wake]\nsource = "file"\npath = "{wake}"\n[scenarios]\nkind = "list"\n'
                    'starts = [[1e9, 0.0]]\ntargets = [[3.0, 1.0]]\nphases = 1\n')
    out = tmp_path / "new.h5"
    assert main(["run", str(path), "--out", str(out), "--arch", "cpu", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == ("taichinav: error: scenarios.starts[0] = [1e+09, 0] lies outside the "
                   "wake's box (x in [-2, 12], y in [-4, 4]); every start and target must "
                   "lie in the flow")
    assert not out.exists()
