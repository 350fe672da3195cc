"""The GPU code path on Taichi's Vulkan backend (in CI: Mesa's software driver, lavapipe).

Run with ``TAICHINAV_TEST_ARCH=vulkan pytest -m vulkan`` (CI's second pytest process: Taichi
runs one backend per process). In the CPU session these tests skip. Arrays are split into
several device buffers here on purpose (a tiny buffer limit), so the chunked layouts of the
wake and of the time to go are checked on wakes small enough for a software device.
"""

import subprocess
import sys

import numpy as np
import pytest

from taichinav import config
from taichinav.navigation.results import read_results
from taichinav.wake import analytic
from taichinav.wake.file import write_wake

pytestmark = pytest.mark.vulkan


@pytest.fixture(autouse=True)
def on_vulkan(taichi_arch):
    if taichi_arch != "vulkan":
        pytest.skip("needs the Vulkan session (TAICHINAV_TEST_ARCH=vulkan)")


@pytest.fixture
def small_buffers(monkeypatch):
    """Split device arrays into chunks of at most `n` bytes while the fixture lasts."""
    from taichinav.kernels import chunked

    def use(n):
        monkeypatch.setitem(chunked._POLICY, "max_bytes", int(n))
    return use


def _probe(f, pts, times):
    out = np.zeros((len(pts), f.dim), np.float32)
    flags = np.zeros(len(pts), np.int32)
    f.probe(pts, times, out, flags)
    return out, flags


def test_a_wake_split_into_buffers_samples_as_one(small_buffers):
    from taichinav.navigation.field import to_device

    wake = analytic.karman(spacing=0.1)
    whole = to_device(wake)
    small_buffers(wake.velocity.nbytes // 4)
    split = to_device(wake)
    assert whole.store.n_chunks == 1 and split.store.n_chunks >= 4
    rng = np.random.default_rng(1)
    pts = np.stack([rng.uniform(-1, 11, 2000), rng.uniform(-3, 3, 2000)], 1).astype(np.float32)
    times = rng.uniform(0, 20, 2000).astype(np.float32)  # across every chunk and the wrap
    a, fa = _probe(whole, pts, times)
    b, fb = _probe(split, pts, times)
    # the same weights and values, summed in another order
    np.testing.assert_allclose(a, b, rtol=0, atol=4e-7 * np.abs(wake.velocity).max())
    np.testing.assert_array_equal(fa, fb)
    np.testing.assert_array_equal(split.store.to_numpy(), wake.velocity)
    np.testing.assert_array_equal(split.max_speed(),
                                  np.abs(wake.velocity).reshape(-1, 2).max(0))


def test_the_time_to_go_split_into_buffers_reads_as_one(small_buffers):
    from taichinav.kernels.timetogo import TimeToGo

    rng = np.random.default_rng(2)
    shape, n = (31, 17), 40
    tau = rng.uniform(0, 5, (n, *shape)).astype(np.float32)
    args = (2, shape, (0.0, 0.0), (0.1, 0.1), n)
    whole = TimeToGo(*args)
    small_buffers(tau[0].nbytes * 7)
    split = TimeToGo(*args)
    assert split.tau.n_chunks == 6
    pts = np.stack([rng.uniform(-0.1, 3.1, 500), rng.uniform(-0.1, 1.7, 500)], 1)
    s = rng.uniform(-1, 5, 500).astype(np.float32)
    out = []
    for t in (whole, split):
        t.load(tau, 0.0, 0.1, 99.0)
        o = np.zeros(500, np.float32)
        t.probe(pts.astype(np.float32), s, o)
        out.append(o)
    np.testing.assert_array_equal(out[0], out[1])


def _config(path, wake, controller="mppi", extra=""):
    path.write_text(f"""
name = "vk"
[wake]
source = "file"
path = "{wake}"
[swimmer]
max_time = 3.0
[scenarios]
count = 4
phases = 2
[controller]
kind = "{controller}"
samples = 64
{extra}
[run]
batch_size = 8
""")
    return path


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "taichinav", *map(str, args)],
                          capture_output=True, text=True, timeout=600)


def test_a_short_run_equals_the_cpus_within_float32_rounding(tmp_path, small_buffers):
    """The same outcomes as the CPU backend; positions to float32 rounding (the main job's
    300 scenarios differ by at most 5e-5 D, docs/benchmarks.md)."""
    from taichinav.navigation.run_loop import run_experiment
    from taichinav.wake.resolve import wake_file

    wake = tmp_path / "karman.h5"
    write_wake(wake, analytic.karman(spacing=0.1))
    cfg_path = _config(tmp_path / "c.toml", wake)
    r = _cli("run", cfg_path, "--out", tmp_path / "cpu.h5", "--quiet", "--arch", "cpu")
    assert r.returncode == 0, r.stderr
    small_buffers(3 * 2**20)  # the 8.6 MB wake in three buffers
    cfg = config.load(cfg_path)
    run_experiment(cfg, tmp_path / "vk.h5", progress=False, wake=wake_file(cfg.wake))
    a, b = read_results(tmp_path / "vk.h5"), read_results(tmp_path / "cpu.h5")
    assert a.attrs["arch"] == "vulkan" and b.attrs["arch"] == "cpu"
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.nav_time, b.nav_time)
    np.testing.assert_allclose(a.final_position, b.final_position, atol=1e-4, rtol=0)
    np.testing.assert_allclose(a.energy, b.energy, rtol=1e-4)
    np.testing.assert_array_equal(np.isnan(a.trajectory), np.isnan(b.trajectory))


def test_the_time_to_go_controller_runs_on_split_buffers(tmp_path, small_buffers):
    from taichinav.navigation.run_loop import run_experiment
    from taichinav.wake.resolve import wake_file

    wake = tmp_path / "karman.h5"
    write_wake(wake, analytic.karman(spacing=0.25))
    cfg_path = _config(tmp_path / "t.toml", wake, "time_optimal")
    small_buffers(2**18)  # the wake and W(x, s) in several buffers each
    cfg = config.load(cfg_path)
    out = run_experiment(cfg, tmp_path / "t.h5", progress=False, wake=wake_file(cfg.wake))
    r = read_results(out)
    assert r.n == 8 and np.all(r.status > 0)
    from taichinav.navigation import navigator

    assert max(t.tau.n_chunks for t in navigator._TIME_TO_GO_FIELDS.values()) > 1


def test_gradient_mpc_is_refused_in_one_sentence_before_any_file(tmp_path):
    wake = tmp_path / "karman.h5"
    write_wake(wake, analytic.karman(spacing=0.1))
    cfg_path = _config(tmp_path / "g.toml", wake, "gradient")
    r = _cli("run", cfg_path, "--out", tmp_path / "g.h5", "--quiet", "--arch", "vulkan")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    err = [x for x in r.stderr.splitlines() if x.startswith("taichinav: error:")]
    assert len(err) == 1 and "adstack" in err[0] and "--arch cpu" in err[0]
    assert not (tmp_path / "g.h5").exists()
