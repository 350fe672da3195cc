"""Experiment configs: paper defaults, round trip, one-sentence errors."""

import pytest

from taichinav import config, config_toml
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
    ("[limit]\nforward = 'rays'\n", "limit.forward = 'rays' is not one of"),
    ("[study]\nforecasts = ['exact', 'perfect']\n", "study.forecasts = 'perfect'"),
    ("[controller]\nbounds = [1, 2]\n", "needs 3 values"),
    ("[swimmer]\ndt = -1\n", "swimmer.dt must be positive"),
    ("[wake]\nsource = 'file'\n", "wake.path must name"),
    ("[scenarios]\nx_range = [5, 1]\n", "scenarios.x_range"),
    ("[controller]\nq = ['a', 1, 1]\n", "controller.q[0] must be a number, got 'a'"),
    ("[scenarios]\ngrid_shape = [200.5, 100]\n",
     "scenarios.grid_shape[0] must be an integer, got 200.5"),
    ("[study]\nforecast_horizons = [5.5]\n",
     "study.forecast_horizons[0] must be an integer, got 5.5"),
    ("[study]\nforecast_horizons = [0]\n", "study.forecast_horizons must be positive"),
    ("[scenarios]\nkind = 'list'\nstarts = [[1, 0]]\ntargets = [['a', 1]]\n",
     "scenarios.targets[0][0] must be a number, got 'a'"),
    ("[scenarios]\nstarts = [[1, 0], 3]\n",
     "scenarios.starts[1] must be a point [x, y] or [x, y, z], got 3"),
    ("[scenarios]\nstarts = [[1, 0, 0, 0]]\n", "scenarios.starts[0] must be a point"),
    ("[scenarios]\nstarts = [[1, 0], [1, 0, 1]]\n",
     "scenarios.starts[1] has 3 components but scenarios.starts[0] has 2"),
    ("[swimmer]\nmax_time = inf\n", "swimmer.max_time must be a finite number, got inf"),
    ("[scenarios]\nx_range = [nan, 1]\n", "scenarios.x_range[0] must be a finite number"),
    ("[study]\nfine_wakes = [1]\n", "study.fine_wakes[0] must be a string, got 1"),
    ("[study]\nseeds = [true]\n", "study.seeds[0] must be an integer, got True"),
    ("name = 3\n", "name must be a string, got 3"),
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
    # the [limit] section reaches no MPPI swimmer: a changed default (forward was
    # "level_set") or a finer map keeps the file
    old_limit = stored.replace('forward = "auto"', 'forward = "level_set"')
    assert old_limit != stored and same_results_config(old_limit, base)
    assert same_results_config(stored, base.replace(limit={"refine": 2}))
    # anything that reaches the swimmers does not, the time to go's accuracy included
    for other in (base.replace(run={"seed": 1}), base.replace(controller={"horizon": 11}),
                  base.replace(scenarios={"count": 61}), base.replace(wake={"path": "v.h5"})):
        assert not same_results_config(stored, other)
    ttg = base.replace(controller={"terminal": "time_to_go"})
    assert not same_results_config(ttg.to_toml(), ttg.replace(limit={"refine": 2}))
    assert same_results_config(ttg.to_toml(), ttg.replace(limit={"forward": "level_set"}))
    # with "{dim}" in the path the dimension picks the file, so it is part of the identity
    per_dim = base.replace(wake={"path": "w{dim}.h5"})
    assert not same_results_config(per_dim.to_toml(), per_dim.replace(wake={"dim": 3}))
    assert not same_results_config(None, base) and not same_results_config("[[", base)


# ---- every key, a value of the wrong type: one sentence naming the key, never a traceback --

from dataclasses import fields  # noqa: E402

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

KEYS = [(sec, f.name, f.default) for sec, cls in config._SECTIONS.items()
        for f in fields(cls)]

_text = st.text(max_size=5)
_float = st.floats(allow_nan=True, allow_infinity=True)
_int = st.integers(-10**6, 10**6)
_dict = st.dictionaries(st.text(min_size=1, max_size=3), _int, min_size=1, max_size=2)
# what a TOML value of the wrong kind can be, per expected kind
WRONG = {
    "integer": st.one_of(_text, _float, st.booleans(), st.lists(_int, max_size=2), _dict),
    "number": st.one_of(_text, st.booleans(), st.lists(_float, max_size=2), _dict),
    "string": st.one_of(_int, _float, st.booleans(), st.lists(_text, max_size=2), _dict),
    "bool": st.one_of(_int, _float, _text, st.lists(st.booleans(), max_size=2), _dict),
}
RIGHT = {"integer": st.integers(0, 50), "number": st.floats(-5, 5), "string": _text,
         "point": st.lists(st.floats(-5, 5), min_size=2, max_size=2)}
WRONG["point"] = st.one_of(_int, _float, _text, st.booleans(), _dict)


def _kind(default) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "integer"
    if isinstance(default, float):
        return "number"
    return "string"


def _sentence(err: ConfigError, *needles: str) -> None:
    text = str(err)
    assert "\n" not in text and text.strip() == text, text
    for n in needles:
        assert n in text, (n, text)


@st.composite
def wrong_value(draw):
    """(section, key, value, the name the sentence must give) with one wrong-typed value: a
    scalar of another kind, a list where one is expected (or the other way round), or a list
    with one element (or one point's component) of the wrong kind."""
    sec, key, default = draw(st.sampled_from(KEYS))
    name = f"{sec}.{key}"
    if not isinstance(default, tuple):
        return sec, key, draw(WRONG[_kind(default)]), name
    kind = config_toml._element_kind(name, default)
    if kind is None or draw(st.booleans()):  # not a list at all
        return sec, key, draw(st.one_of(_int, _float, _text, st.booleans(), _dict)), name
    good = draw(st.lists(RIGHT[kind], max_size=3))
    i = draw(st.integers(0, len(good)))
    if kind == "point" and draw(st.booleans()):  # a point with one bad component
        j = draw(st.integers(0, 1))
        bad = [0.0, 0.0]
        bad[j] = draw(WRONG["number"])
        return sec, key, good[:i] + [bad] + good[i:], f"{name}[{i}][{j}]"
    return sec, key, good[:i] + [draw(WRONG[kind])] + good[i:], f"{name}[{i}]"


@settings(max_examples=400, deadline=None)
@given(wrong_value())
def test_every_key_refuses_a_wrong_type_naming_it(case):
    sec, key, value, name = case
    with pytest.raises(ConfigError) as e:
        config.from_dict({sec: {key: value}})
    _sentence(e.value, name)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(KEYS), st.data())
def test_a_value_of_the_right_type_is_taken_or_refused_in_one_sentence(key, data):
    """No value of the right type ends in anything but a config or a ConfigError naming
    its key (a value may still be out of range)."""
    sec, key, default = key
    if isinstance(default, tuple):
        kind = config_toml._element_kind(f"{sec}.{key}", default)
        value = data.draw(st.lists(RIGHT[kind], max_size=4)) if kind else []
    elif isinstance(default, bool):
        value = data.draw(st.booleans())
    else:
        value = data.draw(RIGHT[_kind(default)])
    try:
        config.from_dict({sec: {key: value}})
    except ConfigError as e:
        _sentence(e)
        assert sec in str(e), str(e)


def test_a_wrong_type_in_a_file_names_the_file_and_the_element(tmp_path, capsys):
    from taichinav.cli.main import main

    path = tmp_path / "mine.toml"
    path.write_text('[scenarios]\nkind = "list"\nstarts = [[1.0, -2.0]]\ntargets = [["a", 1]]\n')
    with pytest.raises(ConfigError) as e:
        config.load(path)
    assert str(e.value) == f"{path}: scenarios.targets[0][0] must be a number, got 'a'"
    assert main(["run", str(path), "--out", str(tmp_path / "new.h5")]) == 2
    err = capsys.readouterr().err
    assert err == f"taichinav: error: {path}: scenarios.targets[0][0] must be a number, " \
                  "got 'a'\n"
    assert not (tmp_path / "new.h5").exists()


def test_limit_forward_reaches_the_solver_settings():
    """By default a 2D map from a start is a front at refine 3, a 2D map to a target a level
    set at refine 2, 3D maps and the controllers' time to go level sets at refine 1; a choice
    of forward solver never reaches a solve that cannot use it."""
    lim = config.ExperimentConfig().limit
    s = lim.settings(2)
    assert (s.forward, s.refine) == ("front", 3)
    s = lim.settings(2, mode="to_target")
    assert (s.forward, s.refine) == ("level_set", 2)
    for s in (lim.settings(3), lim.settings(3, mode="to_target"), lim.settings(2, maps=False),
              lim.settings(3, maps=False)):
        assert (s.forward, s.refine) == ("level_set", 1)
    c = config.loads("[limit]\nforward = 'level_set'\n")
    assert (c.limit.settings(2).forward, c.limit.settings(2).refine) == ("level_set", 2)
    c = config.loads("[limit]\nforward = 'front'\nrefine = 4\n")
    assert (c.limit.settings(2).forward, c.limit.settings(2).refine) == ("front", 4)
    assert c.limit.settings(2, mode="to_target").forward == "level_set"
