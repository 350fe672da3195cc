"""A float16 wake on a Vulkan device without half precision: float32 for wake.dtype = "auto",
one sentence and exit 2 for "float16", before any file (the device's features pretended)."""

import dataclasses

import numpy as np
import pytest

from taichinav import config
from taichinav.backend import device
from taichinav.navigation.field import device_dtype
from taichinav.wake import analytic
from taichinav.wake.file import write_wake

LAVAPIPE = device.VulkanDevice(index=0, name="llvmpipe (LLVM 15.0.6, 256 bits)", type=4,
                               api_version=(1, 3, 230), max_storage_buffer_range=1 << 27,
                               max_storage_buffers=32, device_memory=1 << 31, float16=True)
NO_HALF = dataclasses.replace(LAVAPIPE, name="no-half GPU", type=2, float16=False)


@pytest.fixture
def pretend(monkeypatch):
    """Taichi pretends to run on the Vulkan device d (its limits, its features)."""
    def use(d, memory=None):
        monkeypatch.setitem(device._CACHE, "selected", d)
        monkeypatch.setattr(device, "limits", lambda: device.Limits(
            f"the Vulkan device '{d.name}'", d.max_storage_buffer_range, d.max_storage_buffers,
            d.max_groups * device.BLOCK_DIM, memory))
    return use


def _wake16():
    w = analytic.karman(spacing=0.1)
    return dataclasses.replace(w, velocity=w.velocity.astype(np.float16))


def test_the_loader_says_whether_each_device_has_half_precision():
    for d in device.vulkan_devices():  # [] without libvulkan or a driver
        assert isinstance(d.float16, bool)
    if any("llvmpipe" in d.name for d in device.vulkan_devices()):
        assert [d.float16 for d in device.vulkan_devices() if "llvmpipe" in d.name][0]


def test_device_storage_follows_the_devices_half_precision(pretend):
    w16 = _wake16()
    pretend(LAVAPIPE)
    assert device_dtype(w16, "auto", "vulkan") == "float16"
    assert device_dtype(w16, "float16", "vulkan") == "float16"
    pretend(NO_HALF)
    assert device_dtype(w16, "auto", "vulkan") == "float32"  # the exact upcast
    assert device_dtype(w16, "float32", "vulkan") == "float32"
    assert device_dtype(w16, "auto", "cuda") == "float16"  # other backends: as before
    with pytest.raises(device.DeviceLimitError, match="no-half GPU") as e:
        device_dtype(w16, "float16", "vulkan")
    assert "\n" not in str(e.value) and "storageBuffer16BitAccess" in str(e.value)


def _cfg(tmp_path, dtype):
    """(config, its TOML file) of a short run in a float16 wake."""
    write_wake(tmp_path / "k16.h5", _wake16())
    path = tmp_path / "h.toml"
    path.write_text(f"""
name = "h"
[wake]
source = "file"
path = "{tmp_path / 'k16.h5'}"
dtype = "{dtype}"
[swimmer]
max_time = 2.0
[scenarios]
count = 2
phases = 1
""")
    return config.load(path), path


def test_float16_asked_of_a_device_without_it_is_one_sentence_before_any_file(tmp_path,
                                                                              pretend):
    from taichinav.navigation.run_loop import run_experiment
    from taichinav.wake.resolve import wake_file

    cfg, _ = _cfg(tmp_path, "float16")
    pretend(NO_HALF)
    with pytest.raises(device.DeviceLimitError, match="shaderFloat16") as e:
        run_experiment(cfg, tmp_path / "r.h5", progress=False, wake=wake_file(cfg.wake))
    assert "\n" not in str(e.value) and "--arch cpu" in str(e.value)
    assert not (tmp_path / "r.h5").exists()
    with pytest.raises(device.DeviceLimitError, match="shaderFloat16"):
        device.check_config(cfg)  # what a study checks before its first run
    pretend(LAVAPIPE)
    device.check_config(cfg)


def test_the_command_line_says_it_in_one_sentence_and_exits_2(tmp_path, pretend, capsys):
    from taichinav.cli import main as cli

    _, path = _cfg(tmp_path, "float16")
    pretend(NO_HALF)
    assert cli.main(["run", str(path), "--out", str(tmp_path / "r.h5"), "--quiet"]) == 2
    err = [x for x in capsys.readouterr().err.splitlines() if x.startswith("taichinav: error")]
    assert len(err) == 1 and "shaderFloat16" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "r.h5").exists()


def test_auto_on_a_device_without_half_precision_checks_the_float32_upload(tmp_path, pretend):
    from taichinav.navigation.run_loop import run_experiment
    from taichinav.wake.resolve import wake_file

    cfg, _ = _cfg(tmp_path, "auto")
    wake = _wake16()
    f16_bytes = wake.velocity.nbytes
    # room for the float16 wake, not for its float32 upcast
    pretend(LAVAPIPE, memory=int(1.5 * f16_bytes))
    device.check_experiment(cfg, wake)
    pretend(NO_HALF, memory=int(1.5 * f16_bytes))
    with pytest.raises(device.DeviceLimitError, match="as float32 .*has no half precision"):
        run_experiment(cfg, tmp_path / "r.h5", progress=False, wake=wake_file(cfg.wake))
    assert not (tmp_path / "r.h5").exists()
    pretend(NO_HALF, memory=8 * f16_bytes)
    device.check_experiment(cfg, wake)  # float32 fits: uploaded as float32


@pytest.mark.vulkan
def test_on_vulkan_a_float16_wake_goes_up_as_float32_without_half_precision(taichi_arch,
                                                                            monkeypatch):
    """On the real device (lavapipe has half precision), its feature pretended away."""
    if taichi_arch != "vulkan":
        pytest.skip("needs the Vulkan session (TAICHINAV_TEST_ARCH=vulkan)")
    import taichi as ti

    from taichinav.navigation.field import to_device

    real = device.selected()
    assert real is not None and real.float16
    w16 = _wake16()
    half = to_device(w16)
    monkeypatch.setitem(device._CACHE, "selected", dataclasses.replace(real, float16=False))
    full = to_device(w16)
    assert half.store.dtype == ti.f16 and full.store.dtype == ti.f32
    with pytest.raises(device.DeviceLimitError, match="shaderFloat16"):
        to_device(w16, "float16")
    rng = np.random.default_rng(4)
    pts = np.stack([rng.uniform(-1, 11, 500), rng.uniform(-3, 3, 500)], 1).astype(np.float32)
    times = rng.uniform(0, 20, 500).astype(np.float32)
    out = []
    for f in (half, full):
        o = np.zeros((500, 2), np.float32)
        f.probe(pts, times, o, np.zeros(500, np.int32))
        out.append(o)
    np.testing.assert_array_equal(out[0], out[1])  # the upcast is exact
