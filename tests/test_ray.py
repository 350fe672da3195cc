"""Batches on a real local Ray cluster (2 workers): the same results file as one process, a
worker killed mid-batch, resume across the two modes, and clear refusals."""

import os
import signal

import h5py
import numpy as np
import pytest

from taichinav import config
from taichinav.navigation.results import read_results
from taichinav.navigation.run_loop import RunError, run_experiment
from taichinav.wake import analytic
from taichinav.wake.file import write_wake
from taichinav.wake.resolve import wake_file

ray = pytest.importorskip("ray")
from taichinav.navigation.cluster import RayPool  # noqa: E402

# attributes that may differ between two runs of the same results: the wall time
TIMING = {"wall_seconds"}


@pytest.fixture(scope="module")
def pool():
    # one CPU more than the 2 workers take, for the worker that fails to start
    ray.init(num_cpus=3, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    p = RayPool("local", workers=2, threads=1, arch="cpu", progress=False)
    yield p
    p.close()
    ray.shutdown()


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    wake = tmp_path_factory.mktemp("wake") / "karman.h5"
    write_wake(wake, analytic.karman(spacing=0.1))
    # 24 swimmers in batches of 3 (8 batches: every worker holds several at any time)
    return config.ExperimentConfig(
        name="ray", wake=config.WakeConfig(source="file", path=str(wake)),
        swimmer=config.SwimmerConfig(max_time=20.0),
        scenarios=config.ScenarioConfig(count=12, phases=2),
        run=config.RunConfig(seed=3, batch_size=3)).validate()


@pytest.fixture(scope="module")
def reference(cfg, tmp_path_factory):
    """The run in this one process."""
    path = tmp_path_factory.mktemp("ref") / "single.h5"
    run_experiment(cfg, path, progress=False, wake=wake_file(cfg.wake))
    res = read_results(path)
    assert 0 < (res.status == 1).sum() < res.n  # some reach, some do not: a real comparison
    return path


def assert_same_file(a, b):
    """Every dataset bit for bit, every attribute but the wall time."""
    with h5py.File(a) as fa, h5py.File(b) as fb:
        assert set(fa) == set(fb)
        for k in fa:
            np.testing.assert_array_equal(fa[k][()], fb[k][()], err_msg=k)
        keys = (set(fa.attrs) | set(fb.attrs)) - TIMING
        for k in keys:
            assert fa.attrs.get(k) == fb.attrs.get(k), k


def test_cluster_file_is_the_single_process_file(pool, cfg, reference, tmp_path):
    out = tmp_path / "ray.h5"
    run_experiment(cfg, out, progress=False, pool=pool, wake=wake_file(cfg.wake))
    assert_same_file(reference, out)
    assert pool.restarts == 0 and pool.alive == 2


class _KillOnce:
    """A run-loop observer that SIGKILLs one busy worker after the first finished batch."""

    def __init__(self, pool):
        self.pool, self.killed = pool, None

    def batch_done(self, res, rows):
        if self.killed is None:
            self.killed = self.pool.workers[0]["pid"]
            os.kill(self.killed, signal.SIGKILL)


def test_killed_worker_loses_nothing(pool, cfg, reference, tmp_path):
    out = tmp_path / "killed.h5"
    before = pool.restarts
    obs = _KillOnce(pool)
    run_experiment(cfg, out, progress=False, pool=pool, logger=obs,
                   wake=wake_file(cfg.wake))
    assert obs.killed is not None
    assert pool.restarts == before + 1  # the dead worker was replaced, its batches re-run
    assert pool.alive == 2 and obs.killed not in {w["pid"] for w in pool.workers}
    assert_same_file(reference, out)


class _Interrupt(Exception):
    pass


class _StopAfter:
    """Stop the driver after n finished batches, as a kill would (the file holds them)."""

    def __init__(self, n):
        self.n = n

    def batch_done(self, res, rows):
        self.n -= 1
        if self.n == 0:
            raise _Interrupt


@pytest.mark.parametrize("first,second", [("single", "ray"), ("ray", "single")])
def test_resume_across_modes(pool, cfg, reference, tmp_path, first, second):
    out = tmp_path / "resumed.h5"
    with pytest.raises(_Interrupt):
        run_experiment(cfg, out, progress=False, logger=_StopAfter(2),
                       pool=pool if first == "ray" else None, wake=wake_file(cfg.wake))
    part = read_results(out)
    assert 0 < (part.status == 0).sum() < part.n  # interrupted with work left and work kept
    run_experiment(cfg, out, resume=True, progress=False,
                   pool=pool if second == "ray" else None, wake=wake_file(cfg.wake))
    assert_same_file(reference, out)


def test_no_gpu_is_one_sentence_not_a_hang(pool):
    if ray.cluster_resources().get("GPU", 0) >= 1:
        pytest.skip("this machine has a GPU")
    with pytest.raises(RunError, match="GPU"):
        RayPool("local", arch="cuda", progress=False)


def test_worker_that_cannot_start_says_why(pool):
    with pytest.raises(RunError, match="could not start.*unknown arch"):
        RayPool("local", workers=1, arch="metal", progress=False)


def test_cli_refuses_ray_flags_alone_and_live_rerun(cfg, tmp_path, capsys):
    from taichinav.cli.main import main

    path = tmp_path / "c.toml"
    path.write_text(cfg.to_toml())
    assert main(["run", str(path), "--out", str(tmp_path / "a.h5"), "--workers", "2"]) == 2
    assert "--workers and --ship-wake go with --ray" in capsys.readouterr().err
    assert main(["run", str(path), "--out", str(tmp_path / "a.h5"), "--ray-timeout", "5"]) == 2
    assert "--ray-timeout goes with --ray" in capsys.readouterr().err
    assert main(["run", str(path), "--out", str(tmp_path / "b.h5"), "--ray",
                 "--rerun", str(tmp_path / "x.rrd")]) == 2
    assert "taichinav view" in capsys.readouterr().err
    assert not (tmp_path / "a.h5").exists() and not (tmp_path / "b.h5").exists()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("listening", [False, True], ids=["nothing-listens", "not-ray"])
def test_an_address_without_a_cluster_is_one_sentence_within_the_timeout(cfg, tmp_path,
                                                                         listening):
    """A typo in the address (nothing listens there), or a port that accepts but is no Ray
    cluster: a line saying it connects, then one sentence and exit 2 within --ray-timeout,
    no file written (ray.init alone would retry for ever)."""
    import socket
    import subprocess
    import sys
    import time

    path = tmp_path / "c.toml"
    path.write_text(cfg.to_toml())
    port, sock = _free_port(), None
    if listening:  # the kernel accepts connections on the backlog; nothing ever answers
        sock = socket.socket()
        sock.bind(("127.0.0.1", 0))
        sock.listen(8)
        port = sock.getsockname()[1]
    address = f"127.0.0.1:{port}"
    t0 = time.monotonic()
    try:
        p = subprocess.run([sys.executable, "-m", "taichinav", "run", str(path), "--out",
                            str(tmp_path / "new.h5"), "--ray", address, "--ray-timeout", "3"],
                           capture_output=True, text=True, timeout=120)
    finally:
        if sock is not None:
            sock.close()
    assert p.returncode == 2, p.stderr
    assert time.monotonic() - t0 < 60  # the timeout plus importing Ray, not a hang
    lines = p.stderr.strip().splitlines()
    assert lines[0] == f"ray: connecting to the cluster at {address} (up to 3 s, --ray-timeout)"
    assert lines[1].startswith(f"taichinav: error: no Ray cluster answers at {address} "
                               "within 3 s (")
    assert "ray start --head" in lines[1] and "--ray auto" in lines[1] and len(lines) == 2
    assert "Traceback" not in p.stderr and not (tmp_path / "new.h5").exists()


def test_the_connect_timeout_and_the_address(monkeypatch):
    from taichinav.navigation.cluster_connect import (
        CONNECT_TIMEOUT_S,
        _host_port,
        connect_timeout_s,
    )

    monkeypatch.delenv("TAICHINAV_RAY_TIMEOUT", raising=False)
    assert connect_timeout_s() == CONNECT_TIMEOUT_S == 30.0
    assert connect_timeout_s(5) == 5.0
    monkeypatch.setenv("TAICHINAV_RAY_TIMEOUT", "12.5")
    assert connect_timeout_s() == 12.5 and connect_timeout_s(2) == 2.0
    monkeypatch.setenv("TAICHINAV_RAY_TIMEOUT", "soon")
    with pytest.raises(RunError, match="TAICHINAV_RAY_TIMEOUT must be a number of seconds"):
        connect_timeout_s()
    with pytest.raises(RunError, match="--ray-timeout must be a positive number"):
        connect_timeout_s(0)
    assert _host_port("10.0.0.1:6379") == ("10.0.0.1", 6379)
    assert _host_port("ray://head") == ("head", 10001)
    assert _host_port("ray://head:1234") == ("head", 1234)
    assert _host_port("[::1]:6379") == ("::1", 6379)
    assert _host_port("head") is None and _host_port("head:port") is None
