"""Backend choice: --arch auto never runs on a software Vulkan device (lavapipe, SwiftShader)."""

import os
import subprocess
import sys

import pytest

from taichinav.backend import device

SOFT = device.VulkanDevice(index=0, name="llvmpipe (LLVM 15.0.6, 256 bits)", type=4,
                           api_version=(1, 3, 230), max_storage_buffer_range=1 << 27,
                           max_storage_buffers=32, device_memory=1 << 31)
GPU = device.VulkanDevice(index=1, name="Some GPU", type=2, api_version=(1, 2, 0),
                          max_storage_buffer_range=1 << 32 - 1, max_storage_buffers=1 << 20,
                          device_memory=1 << 34)


@pytest.fixture
def fake_devices(monkeypatch):
    def use(devices):
        monkeypatch.setitem(device._CACHE, "devices", list(devices))
        monkeypatch.delenv("TI_VISIBLE_DEVICE", raising=False)
    return use


def test_auto_never_picks_a_software_device(fake_devices):
    fake_devices([SOFT])
    assert device.pick_vulkan(allow_software=False) is None
    assert device.pick_vulkan(allow_software=True) == SOFT  # --arch vulkan forces it


def test_a_gpu_is_preferred_over_a_software_device_whatever_the_order(fake_devices):
    fake_devices([SOFT, GPU])
    assert device.pick_vulkan(allow_software=False) == GPU
    assert device.pick_vulkan(allow_software=True) == GPU


def test_ti_visible_device_is_respected_but_not_for_auto_on_software(fake_devices, monkeypatch):
    fake_devices([SOFT, GPU])
    monkeypatch.setenv("TI_VISIBLE_DEVICE", "0")
    assert device.pick_vulkan(allow_software=True) == SOFT
    assert device.pick_vulkan(allow_software=False) is None


def test_the_loader_query_never_raises():
    for d in device.vulkan_devices():  # [] without libvulkan or a driver
        assert d.max_storage_buffer_range > 0 and d.name


def _init_in_subprocess(arch):
    code = (f"from taichinav.backend import runtime, device; a = runtime.init({arch!r}); "
            "d = device.selected(); print('arch', a, d.software if d else None)")
    env = {k: v for k, v in os.environ.items() if k != "TI_VISIBLE_DEVICE"}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=120)


@pytest.mark.skipif(not any(d.software for d in device.vulkan_devices())
                    or any(not d.software for d in device.vulkan_devices()),
                    reason="needs a software Vulkan driver (lavapipe) and no Vulkan GPU")
def test_auto_with_lavapipe_installed_runs_on_the_cpu():
    r = _init_in_subprocess("auto")
    assert r.returncode == 0, r.stderr
    if "CUDA found" in r.stderr:
        pytest.skip("a CUDA GPU is present")
    assert r.stdout.split("arch ", 1)[1].split() == ["cpu", "None"]
    line = [x for x in r.stderr.splitlines() if x.startswith("taichinav:")]
    assert len(line) == 1 and "software Vulkan device" in line[0] and "never chosen" in line[0]


@pytest.fixture
def tiny_device(monkeypatch):
    """Pretend Taichi runs on a Vulkan device with the given limits."""
    def use(**kw):
        lim = dict(device="the Vulkan device 'tiny'", max_buffer=1 << 27, max_buffers=32,
                   max_loop=65535 * 128, memory=None)
        lim.update(kw)
        monkeypatch.setattr(device, "limits", lambda: device.Limits(**lim))
    return use


def _tiny_run(tmp_path):
    from taichinav import config
    from taichinav.wake import analytic
    from taichinav.wake.file import write_wake

    write_wake(tmp_path / "k.h5", analytic.karman(spacing=0.1))
    return config.loads(f"""
name = "t"
[wake]
source = "file"
path = "{tmp_path / 'k.h5'}"
[swimmer]
max_time = 2.0
[scenarios]
count = 2
phases = 1
""")


@pytest.mark.parametrize("limit, words", [
    (dict(max_buffer=50_000), "one snapshot of this wake takes"),
    (dict(max_buffer=200_000, max_buffers=8), "maxPerStageDescriptorStorageBuffers"),
    (dict(memory=4_000_000), "more than the 4 MiB of"),
    (dict(max_loop=5_000), "the wake's grid nodes"),
])
def test_a_job_past_the_device_limits_is_one_sentence_before_any_file(tmp_path, tiny_device,
                                                                       limit, words):
    from taichinav.navigation.run_loop import run_experiment
    from taichinav.wake.resolve import wake_file

    cfg = _tiny_run(tmp_path)
    tiny_device(**limit)
    with pytest.raises(device.DeviceLimitError, match=words) as e:
        run_experiment(cfg, tmp_path / "r.h5", progress=False, wake=wake_file(cfg.wake))
    assert "\n" not in str(e.value) and "--arch cpu" in str(e.value)
    assert not (tmp_path / "r.h5").exists()


def test_the_3d_lbm_lattice_is_split_on_lavapipe_and_past_the_limits_refused(tmp_path,
                                                                            tiny_device):
    from taichinav.wake import generate as wakegen

    cfg = wakegen.default_config(3)  # 3.76 M cells, 572 MB of populations
    tiny_device(max_buffer=1 << 27)  # lavapipe's 128 MiB: split by direction, no refusal
    device.check_lbm(cfg)
    for limit, words in [(dict(max_buffer=1 << 24), "its velocity field"),
                         (dict(max_buffers=8), "maxPerStageDescriptorStorageBuffers"),
                         (dict(max_loop=1 << 20), "more than one loop may cover")]:
        tiny_device(**limit)
        with pytest.raises(device.DeviceLimitError, match=words) as e:
            wakegen.generate(cfg, tmp_path / "w.h5")
        assert "\n" not in str(e.value) and "--arch cpu" in str(e.value)
        assert list(tmp_path.iterdir()) == []
