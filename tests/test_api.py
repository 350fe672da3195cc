"""The public API end to end: import taichinav, a wake, an experiment, a run, its results as
xarray, the time-optimal limit; the command line is a thin layer over it."""

import subprocess
import sys

import numpy as np
import pytest

import taichinav as tn
from taichinav.cli.main import main
from taichinav.config import ConfigError
from taichinav.navigation.run_loop import RunError, run_experiment
from taichinav.wake import analytic

ROWS = ("status", "nav_time", "energy", "path_length", "final_position", "trajectory", "control")


def test_import_is_cheap_and_names_the_public_api():
    code = ("import sys, taichinav as tn; names = [getattr(tn, n) for n in tn.__all__]; "
            "print('taichi' in sys.modules, 'xarray' in sys.modules)")
    lazy = subprocess.run([sys.executable, "-c", "import sys, taichinav; "
                           "print(sorted(m for m in ('taichi', 'h5py', 'numpy') "
                           "if m in sys.modules))"], capture_output=True, text=True, check=True)
    assert lazy.stdout.strip() == "[]"  # nothing heavy before a name is used
    used = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert used.stdout.split() == ["False", "False"]  # Taichi starts on first use only
    assert set(tn.__all__) <= set(dir(tn))
    with pytest.raises(AttributeError):
        tn.no_such_name  # noqa: B018


EXPERIMENT = {
    "name": "api",
    "swimmer": {"max_time": 4.0},
    "controller": {"samples": 32, "horizon": 5},
    "scenarios": {"count": 6, "phases": 2, "x_range": [1.0, 6.0]},
    "run": {"batch_size": 8},
}


@pytest.fixture(scope="module")
def street():
    return analytic.karman(spacing=0.1)


def test_experiment_from_toml_dict_and_python(tmp_path):
    text = "name = 'mine'\n[controller]\nsamples = 64\n"
    (tmp_path / "mine.toml").write_text(text)
    a = tn.Experiment.from_toml(tmp_path / "mine.toml")
    b = tn.Experiment.from_toml(text)
    c = tn.Experiment(name="mine").replace(controller={"samples": 64})
    d = tn.Experiment.from_dict({"name": "mine", "controller": {"samples": 64}})
    assert a.to_toml() == b.to_toml() == c.to_toml() == d.to_toml()
    assert all(isinstance(e, tn.Experiment) for e in (a, b, c, d))
    assert tn.Experiment.default().run.output == "results/default.h5"
    with pytest.raises(ConfigError, match="unknown key 'controller.horizn'"):
        tn.Experiment.from_toml("[controller]\nhorizn = 3\n")


def test_run_end_to_end_from_an_in_memory_wake(tmp_path, monkeypatch, street):
    monkeypatch.setenv("TAICHINAV_DATA", str(tmp_path / "data"))
    exp = tn.Experiment.from_dict(EXPERIMENT)
    res = tn.run(exp, street, out=tmp_path / "api.h5", progress=False)
    assert isinstance(res, tn.Results) and res.n == 12 and np.all(res.status > 0)
    # the wake was saved once, under the data folder, and the results name it
    saved = list((tmp_path / "data" / "wakes").glob("memory_*.h5"))
    assert len(saved) == 1 and res.attrs["wake_path"] == str(saved[0])
    assert street.path == saved[0]
    text = res.summary()
    assert text.startswith(str(tmp_path / "api.h5")) and "12 swimmers, 12 finished" in text
    assert res.stats()["all"]["n"] == 12
    ds = res.to_xarray()
    assert ds.trajectory.dims == ("swimmer", "time", "axis") and ds.sizes["swimmer"] == 12
    np.testing.assert_array_equal(ds.nav_time.values, res.nav_time)
    # an existing file is refused, resumed with resume=True (nothing left to run)
    with pytest.raises(RunError, match="already exists"):
        tn.run(exp, street, out=tmp_path / "api.h5", progress=False)
    again = tn.run(exp, street, out=tmp_path / "api.h5", resume=True, progress=False)
    for k in ROWS:
        np.testing.assert_array_equal(getattr(again, k), getattr(res, k))
    # the API adds nothing to the run loop: the same rows from the wake file directly
    cfg = exp.replace(wake={"source": "file", "path": str(saved[0])})
    path = run_experiment(cfg, tmp_path / "loop.h5", progress=False, wake=saved[0])
    loop = tn.Results.open(path)
    for k in ROWS:
        np.testing.assert_array_equal(getattr(loop, k), getattr(res, k), err_msg=k)
    # the run loop refuses a wake that exists only in memory
    with pytest.raises(RunError, match="only in memory"):
        run_experiment(cfg, tmp_path / "x.h5", progress=False,
                       wake=analytic.uniform(spacing=0.5))


def test_the_cli_run_prints_the_api_summary(tmp_path, capsys, street):
    wake = tmp_path / "street.h5"
    street.save(wake)
    cfg = tmp_path / "c.toml"
    cfg.write_text(tn.Experiment.from_dict(EXPERIMENT).replace(
        wake={"source": "file", "path": str(wake)}).to_toml())
    out = tmp_path / "cli.h5"
    assert main(["run", str(cfg), "--out", str(out), "--quiet", "--arch", "cpu"]) == 0
    printed = capsys.readouterr().out
    assert printed == tn.Results.open(out).summary(title=f"api: {out}") + "\n"
    assert main(["summary", str(out)]) == 0
    assert capsys.readouterr().out == tn.Results.open(out).summary() + "\n"


def test_the_limit_in_a_uniform_stream_matches_the_closed_form():
    """Downstream in a uniform stream U = 1 with |u_x| <= 0.5: T* = (d - r) / 1.5, by the
    level set (LimitSettings' own default) forward and backward."""
    wake = tn.Wake.analytic("uniform", spacing=0.1, extent=((-1.0, 7.0), (-2.0, 2.0)))
    bounds, d, r = (0.5, 0.5), 4.0, 1.0 / 3.0
    exact = (d - r) / 1.5
    level_set = tn.LimitSettings()
    fwd = tn.solve_limit(wake, start=(1.0, 0.0), bounds=bounds, max_time=5.0, radius=r,
                         settings=level_set)
    assert fwd.t_star.shape == (len(wake.x), len(wake.y))
    tol = 2 * 0.1 / 0.5 + 0.1 * exact  # the stated error (settings.error_margin)
    t = fwd.at([(1.0 + d, 0.0)])[0]
    assert abs(t - exact) <= tol
    i, j = np.argmin(np.abs(fwd.x - 5.0)), np.argmin(np.abs(fwd.y))
    # the measured error (the solve at half the resolution) is small here, and honest
    assert fwd.error[i, j] <= fwd.settings.tolerance and fwd.converged()[i, j]
    assert abs(fwd.t_star[i, j] - (5.0 - 1.0 - r) / 1.5) <= fwd.error[i, j] + 0.05
    # the flown optimal path arrives, no earlier than T* minus its error
    c = fwd.certify([(1.0 + d, 0.0)])
    assert np.isfinite(c.nav_time[0]) and c.nav_time[0] >= t - 0.05 - 1e-6
    assert np.isinf(fwd.at([(0.2, 1.9)])[0])  # upstream and aside: out of reach in 5 D/U
    ds = fwd.to_xarray()
    assert ds.t_star.dims == ("x", "y") and ds.attrs["mode"] == "from_start"
    back = tn.solve_limit(wake, target=(1.0 + d, 0.0), bounds=bounds, max_time=5.0, radius=r,
                          settings=level_set)
    assert back.t_star.shape == fwd.t_star.shape
    assert abs(back.at([(1.0, 0.0)])[0] - exact) <= tol
    # to a target, the time-optimal feedback flown from the start: within a plant step of T*
    c = back.certify([(1.0, 0.0)])
    assert exact - 1e-6 <= c.nav_time[0] <= exact + 0.05 + 1e-6
    window = tn.solve_limit(wake, target=(1.0 + d, 0.0), release=(0.0, 0.3), bounds=bounds,
                            max_time=5.0, radius=r, settings=level_set)
    assert len(window.release) == 4 and window.t_star.shape[0] == 4  # 0, 0.1, 0.2, 0.3
    with pytest.raises(ValueError, match="one of start"):
        tn.solve_limit(wake)


def test_the_front_limit_through_the_library():
    """The same stream with solve_limit's defaults, a config's: a 2D map from a start is a
    front at refine 3; T* within 0.02 D/U of the closed form, a small measured error, a flown
    certificate no earlier than T* less a plant step."""
    wake = tn.Wake.analytic("uniform", spacing=0.1, extent=((-1.0, 7.0), (-2.0, 2.0)))
    bounds, d, r = (0.5, 0.5), 4.0, 1.0 / 3.0
    exact = (d - r) / 1.5
    fwd = tn.solve_limit(wake, start=(1.0, 0.0), bounds=bounds, max_time=5.0, radius=r)
    assert (fwd.settings.forward, fwd.settings.refine) == ("front", 3)
    assert fwd.t_star.shape == (len(wake.x), len(wake.y))
    t = fwd.at([(1.0 + d, 0.0)])[0]
    assert abs(t - exact) <= 0.02
    i, j = np.argmin(np.abs(fwd.x - 5.0)), np.argmin(np.abs(fwd.y))
    assert fwd.error[i, j] <= 0.05 and fwd.converged()[i, j]
    c = fwd.certify([(1.0 + d, 0.0)])
    assert np.isfinite(c.nav_time[0]) and c.nav_time[0] >= t - 0.05


def test_wake_generate_on_a_tiny_lattice(tmp_path):
    tiny = {"resolution": 6, "x_min": -3.0, "x_max": 14.0, "y_half": 5.0, "sponge": 1.5,
            "spinup": 1.0, "record": 1.0, "out_spacing": 0.25}
    out = tmp_path / "tiny.h5"
    wake = tn.Wake.generate(dim=2, reynolds=60.0, out=out, progress=False, **tiny)
    assert wake.path == out and wake.reynolds == 60.0 and wake.velocity.shape[-1] == 2
    assert isinstance(wake.fidelity(), dict)
    with pytest.raises(ValueError, match="already exists"):
        tn.Wake.generate(dim=2, reynolds=60.0, out=out, progress=False, **tiny)
    again = tn.Wake.generate(dim=2, reynolds=60.0, out=out, resume=True, **tiny)
    np.testing.assert_array_equal(again.velocity, wake.velocity)
    assert wake.to_xarray().velocity.dims == ("t", "x", "y", "axis")
