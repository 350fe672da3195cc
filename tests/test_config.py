"""Experiment configs: paper defaults, round trip, one-sentence errors."""

import pytest

from taichinav import config
from taichinav.config import ConfigError


def test_paper_defaults():
    c = config.ExperimentConfig().validate()
    assert c.controller.q == (1.0, 1.0, 1.0)
    assert c.controller.r == (0.1, 10.0, 0.1)
    assert c.controller.bounds == (0.9, 0.2, 0.5)
    assert c.controller.horizon == 10 and c.swimmer.dt == 0.05
    assert abs(c.swimmer.success_radius - 1 / 3) < 1e-12


def test_toml_round_trip():
    c = config.ExperimentConfig().replace(controller={"horizon": 20}, scenarios={"count": 7})
    assert config.loads(c.to_toml()) == c


@pytest.mark.parametrize("text,needle", [
    ("[controler]\n", "unknown section [controler]"),
    ("[controller]\nhorizon = 1.5\n", "controller.horizon must be an integer"),
    ("[controller]\nkind = 'pid'\n", "controller.kind = 'pid'"),
    ("[controller]\nforecast = 'oracle'\n", "controller.forecast = 'oracle' is not one of"),
    ("[study]\nforecasts = ['exact', 'perfect']\n", "study.forecasts = 'perfect'"),
    ("[controller]\nbounds = [1, 2]\n", "needs 3 values"),
    ("[swimmer]\ndt = -1\n", "swimmer.dt must be positive"),
    ("[wake]\nsource = 'file'\n", "wake.path must name"),
    ("[scenarios]\nx_range = [5, 1]\n", "scenarios.x_range"),
    ("[controller]\nq = ['a', 1, 1]\n", "controller.q must be a list of numbers"),
    ("[scenarios]\ngrid_shape = [200.5, 100]\n", "grid_shape must be a list of integers"),
    ("[study]\nforecast_horizons = [5.5]\n", "study.forecast_horizons must be positive"),
    ("[study]\nkind = 'controllers'\ncontrollers = ['mppi']\n", "at least two controllers"),
    ("[study]\ncontrollers = ['mppi', 'grad']\n", "study.controllers = 'grad'"),
])
def test_errors_name_the_key(text, needle):
    with pytest.raises(ConfigError, match=None) as e:
        config.loads(text)
    assert needle in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        config.load(tmp_path / "nope.toml")


def test_results_identity_ignores_only_what_cannot_change_a_result():
    from taichinav.navigation.run_loop import same_results_config

    base = config.ExperimentConfig(
        name="a", wake=config.WakeConfig(source="file", path="w.h5")).validate()
    stored = base.to_toml()
    # batch size, output, name, the study section: a resumed file stays the same file
    for same in (base.replace(run={"batch_size": 7, "output": "elsewhere.h5"}),
                 base.replace(name="b", study={"kind": "horizon", "horizons": (1, 3)}),
                 base.replace(wake={"dim": 3})):  # one named file fixes its own dimension
        assert same_results_config(stored, same)
    # anything that reaches the swimmers does not
    for other in (base.replace(run={"seed": 1}), base.replace(controller={"horizon": 11}),
                  base.replace(scenarios={"count": 61}), base.replace(wake={"path": "v.h5"})):
        assert not same_results_config(stored, other)
    # with "{dim}" in the path the dimension picks the file, so it is part of the identity
    per_dim = base.replace(wake={"path": "w{dim}.h5"})
    assert not same_results_config(per_dim.to_toml(), per_dim.replace(wake={"dim": 3}))
    assert not same_results_config(None, base) and not same_results_config("[[", base)
