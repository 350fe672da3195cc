"""The run loop end to end through the CLI: results file, resume after SIGKILL, threads."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from taichinav.navigation.results import read_results
from taichinav.wake import analytic
from taichinav.wake.file import write_wake


@pytest.fixture(scope="module")
def wake_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("wake") / "karman.h5"
    write_wake(p, analytic.karman(spacing=0.1))
    return p


def write_config(path, wake, count, phases, max_time, batch, seed=0):
    path.write_text(f"""
name = "test"
[wake]
source = "file"
path = "{wake}"
[swimmer]
max_time = {max_time}
[scenarios]
count = {count}
phases = {phases}
[run]
seed = {seed}
batch_size = {batch}
""")
    return path


def taichinav(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "taichinav", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def run_ok(*args):
    p = taichinav(*args)
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    return out


ROWS = ("status", "nav_time", "energy", "path_length", "final_position", "trajectory", "control")


def assert_same(a, b):
    for k in ROWS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


def test_results_file_records_provenance(tmp_path, wake_file):
    cfg = write_config(tmp_path / "c.toml", wake_file, count=3, phases=2, max_time=2.0, batch=8)
    out = run_ok("run", cfg, "--out", tmp_path / "r.h5", "--quiet", "--arch", "cpu")
    assert "6 swimmers" in out
    r = read_results(tmp_path / "r.h5")
    assert r.n == 6 and set(np.unique(r.group)) == {0, 1}
    assert np.all(r.status > 0)
    # the file names the config, the wake (by content) and the code that made it
    from taichinav import config
    from taichinav.provenance import code_version
    from taichinav.wake.file import file_sha256

    assert config.loads(r.attrs["config"]).to_toml() == config.load(cfg).to_toml()
    assert r.attrs["wake_sha256"] == file_sha256(wake_file)
    assert r.attrs["wake_path"] == str(wake_file) and r.attrs["arch"] == "cpu"
    assert r.attrs["taichinav_version"] == code_version() and int(r.attrs["seed"]) == 0
    # every swimmer's stop time: N_T when it reached, max_time when it timed out; the
    # swimmer-steps reported are exactly the steps taken
    done = r.status == 1
    np.testing.assert_allclose(r.end_time[done], r.nav_time[done], atol=1e-9)
    assert np.all(r.end_time[r.status == 2] == pytest.approx(2.0))
    assert np.all((r.end_time >= 0) & (r.end_time <= 2.0 + 1e-9))
    assert r.attrs["swimmer_steps"] == round(r.end_time.sum() / 0.05)
    # the two phases are released half a shedding period apart
    rel = np.unique(r.release_time)
    assert abs((rel[1] - rel[0]) - 0.5 / 0.212) < 1e-6
    # summary reads it back
    s = run_ok("summary", tmp_path / "r.h5")
    assert "group" in s and "success" in s


@pytest.mark.parametrize("controller", ["mppi", "gradient"])
def test_same_seed_same_results_at_one_and_two_threads(tmp_path, wake_file, controller):
    cfg = write_config(tmp_path / "c.toml", wake_file, count=4, phases=1, max_time=2.5, batch=3)
    if controller != "mppi":  # gradient MPC's autodiff reductions must not depend on it either
        cfg.write_text(cfg.read_text() + f"[controller]\nkind = '{controller}'\n")
    run_ok("run", cfg, "--out", tmp_path / "t1.h5", "--quiet", "--arch", "cpu", "--threads", 1)
    run_ok("run", cfg, "--out", tmp_path / "t2.h5", "--quiet", "--arch", "cpu", "--threads", 2)
    assert_same(read_results(tmp_path / "t1.h5"), read_results(tmp_path / "t2.h5"))


def test_resume_after_sigkill_matches_uninterrupted_run(tmp_path, wake_file):
    cfg = write_config(tmp_path / "c.toml", wake_file, count=24, phases=2, max_time=20.0,
                       batch=16)
    ref = tmp_path / "ref.h5"
    run_ok("run", cfg, "--out", ref, "--quiet", "--arch", "cpu")
    out = tmp_path / "killed.h5"
    p = taichinav("run", cfg, "--out", out, "--quiet", "--arch", "cpu",
                  start_new_session=True)
    deadline = time.time() + 300
    done = 0
    while time.time() < deadline and p.poll() is None:
        if out.exists():
            done = int(np.sum(read_results(out).status > 0))  # replaced atomically
            if done > 0:
                break
        time.sleep(0.01)
    os.killpg(p.pid, signal.SIGKILL)
    p.communicate()
    killed = read_results(out)
    assert 0 < int(np.sum(killed.status > 0)) < killed.n, "the run must be killed mid-run"
    # without --resume an existing file is refused
    q = taichinav("run", cfg, "--out", out, "--quiet", "--arch", "cpu")
    _, err = q.communicate(timeout=120)
    assert q.returncode == 2 and "--resume" in err
    # a config that changes a result is refused; the batch size cannot change one
    q = taichinav("run", cfg, "--out", out, "--quiet", "--arch", "cpu", "--resume",
                  "--seed", "3")
    _, err = q.communicate(timeout=120)
    assert q.returncode == 2 and "different config" in err
    # finished by other code, in other batches: the rows still match the uninterrupted
    # run, and the file says who finished it
    import h5py

    with h5py.File(out, "r+") as f:
        f.attrs["taichinav_version"] = "0.0.1+gold"
    run_ok("run", cfg, "--out", out, "--quiet", "--arch", "cpu", "--resume",
           "--batch-size", "5")
    done = read_results(out)
    assert_same(done, read_results(ref))
    assert done.attrs["taichinav_version"] == "0.0.1+gold"
    assert done.attrs["resumed_with"].endswith(" on cpu")


def test_bad_config_exits_2_with_one_sentence(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller]\nhorizn = 10\n")
    p = taichinav("run", bad)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2 and "Traceback" not in err
    assert "unknown key 'controller.horizn'" in err and err.strip().count("\n") == 0
    bad.write_text("[controller]\nbounds = [0.9, -0.2, 0.5]\n")
    p = taichinav("run", bad)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2 and "controller.bounds" in err
    # a re-run without --resume is refused before its recording could clobber the old one
    good = tmp_path / "good.toml"
    good.write_text("name = 'x'\n")
    (tmp_path / "r.h5").write_bytes(b"old results")
    (tmp_path / "r.rrd").write_bytes(b"old recording")
    p = taichinav("run", good, "--out", tmp_path / "r.h5", "--rerun", tmp_path / "r.rrd")
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2 and "--resume" in err
    assert (tmp_path / "r.rrd").read_bytes() == b"old recording"
    assert sorted(f.name for f in tmp_path.iterdir()) == ["bad.toml", "good.toml", "r.h5",
                                                          "r.rrd"]
    # an unwritable output is one sentence too, not a traceback
    p = taichinav("wake", "analytic", "uniform", "--out", "/proc/no/such/dir/u.h5")
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2 and "Traceback" not in err and err.startswith("taichinav: error")


def test_reach_phases_flag(tmp_path):
    from taichinav.config import ConfigError, load
    from taichinav.studies_api import _with_phases  # what reach --phases (tn.reach(phases=)) does

    cfg = load(Path(__file__).parents[1] / "experiments" / "reach_start.toml")
    one = _with_phases(cfg, 1)
    # its own results folder, so it never collides with the config's 3-phase run
    assert one.scenarios.phases == 1 and one.name == f"{cfg.name}-1phases"
    assert _with_phases(cfg, cfg.scenarios.phases) is cfg
    with pytest.raises(ConfigError, match="--phases"):
        _with_phases(cfg, 0)


def test_time_window_counts_the_exact_forecasts_horizon():
    """Scenarios whose exact-forecast rollouts would look past the record are refused."""
    from taichinav import config
    from taichinav.navigation.run_loop import RunError, check_time_window
    from taichinav.navigation.scenarios import Scenarios

    k = analytic.karman(extent=((-2, 4), (-2, 2)), spacing=0.2)
    rec = k.__class__(**{**k.__dict__, "t": np.arange(201) * 0.05, "time_periodic": False,
                         "period": None,
                         "velocity": np.repeat(k.velocity[:1], 201, axis=0)})
    sc = Scenarios(start=np.zeros((1, 2)), target=np.ones((1, 2)), release_time=np.zeros(1),
                   group=np.zeros(1, np.int32), pair=np.zeros(1, np.int32))
    cfg = config.from_dict({"swimmer": {"max_time": 9.6, "dt": 0.05},
                            "controller": {"horizon": 10}})
    with pytest.raises(RunError, match="planning horizon"):
        check_time_window(rec, sc, cfg, "w")  # 9.6 + 10 x 0.05 > 10 D/U
    check_time_window(rec, sc, cfg.replace(controller={"forecast": "frozen"}), "w")
    check_time_window(rec, sc, cfg.replace(controller={"horizon": 8}), "w")
    with pytest.raises(RunError, match="max_time"):
        check_time_window(rec, sc, cfg.replace(swimmer={"max_time": 10.5},
                                               controller={"forecast": "frozen"}), "w")
