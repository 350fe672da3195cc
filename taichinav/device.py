"""What the Vulkan loader says about this machine's devices, and whether a job fits them.

Taichi's Vulkan backend runs on any Vulkan driver, software ones included (Mesa's lavapipe,
SwiftShader): those are CPU devices, tens of times slower than Taichi's own CPU backend on the
same cores, so ``--arch auto`` must never pick them. :func:`vulkan_devices` asks the loader
itself (``libvulkan.so.1`` through ctypes: vkCreateInstance, vkEnumeratePhysicalDevices,
vkGetPhysicalDeviceProperties, vkGetPhysicalDeviceMemoryProperties) for each device's type,
name and the limits that matter here:

- ``maxStorageBufferRange``: the largest array one kernel can address in one buffer (a Taichi
  field tree or an ndarray is one buffer): 128 MiB on lavapipe, 2-4 GiB on most GPUs;
- ``maxPerStageDescriptorStorageBuffers``: how many buffers one kernel may bind;
- the device-local memory heap: everything on the device together.

No import of Taichi here: it is asked before ``ti.init``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from dataclasses import dataclass

# VkPhysicalDeviceType
TYPE_NAMES = {0: "other", 1: "integrated GPU", 2: "discrete GPU", 3: "virtual GPU", 4: "CPU"}
TYPE_CPU = 4

_PROPS_SIZE = 4096  # sizeof(VkPhysicalDeviceProperties) is 824; room to spare
_OFF_TYPE = 16
_OFF_NAME = 20
_OFF_LIMITS = 296  # 20 + 256 (name) + 16 (UUID), aligned to 8
_OFF_MAX_STORAGE_RANGE = _OFF_LIMITS + 7 * 4
_OFF_MAX_STORAGE_BUFFERS = _OFF_LIMITS + 76  # after two VkDeviceSize and five uint32
_MEM_SIZE = 1024  # sizeof(VkPhysicalDeviceMemoryProperties) is 520
_OFF_HEAP_COUNT = 4 + 32 * 8
_OFF_HEAPS = 264
_HEAP_DEVICE_LOCAL = 1


@dataclass(frozen=True)
class VulkanDevice:
    """One Vulkan physical device, in the loader's order (Taichi's TI_VISIBLE_DEVICE index)."""

    index: int
    name: str
    type: int
    api_version: tuple[int, int, int]
    max_storage_buffer_range: int  # bytes
    max_storage_buffers: int  # per shader stage
    device_memory: int  # bytes, the largest device-local heap

    @property
    def software(self) -> bool:
        """A CPU device: lavapipe/llvmpipe, SwiftShader."""
        return self.type == TYPE_CPU

    @property
    def type_name(self) -> str:
        return TYPE_NAMES.get(self.type, "other")

    def describe(self) -> str:
        return (f"'{self.name}' ({'software, ' if self.software else ''}{self.type_name}, "
                f"Vulkan {'.'.join(map(str, self.api_version))})")


_CACHE: dict = {}


def vulkan_devices() -> list[VulkanDevice]:
    """Every Vulkan physical device the loader reports; [] without a loader or a driver."""
    if "devices" not in _CACHE:
        try:
            _CACHE["devices"] = _query()
        except Exception:  # noqa: BLE001 - no loader, a broken driver: no Vulkan device
            _CACHE["devices"] = []
    return _CACHE["devices"]


def _load_loader():
    for name in ("libvulkan.so.1", ctypes.util.find_library("vulkan"), "libvulkan.1.dylib",
                 "vulkan-1.dll"):
        if not name:
            continue
        try:
            return ctypes.CDLL(name)
        except OSError:
            continue
    return None


class _InstanceCreateInfo(ctypes.Structure):
    _fields_ = [("sType", ctypes.c_int32), ("pNext", ctypes.c_void_p),
                ("flags", ctypes.c_uint32), ("pApplicationInfo", ctypes.c_void_p),
                ("enabledLayerCount", ctypes.c_uint32),
                ("ppEnabledLayerNames", ctypes.c_void_p),
                ("enabledExtensionCount", ctypes.c_uint32),
                ("ppEnabledExtensionNames", ctypes.c_void_p)]


def _query() -> list[VulkanDevice]:
    vk = _load_loader()
    if vk is None:
        return []
    vk.vkCreateInstance.restype = ctypes.c_int32
    vk.vkCreateInstance.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    vk.vkEnumeratePhysicalDevices.restype = ctypes.c_int32
    vk.vkEnumeratePhysicalDevices.argtypes = [ctypes.c_void_p, ctypes.c_void_p,
                                              ctypes.c_void_p]
    vk.vkGetPhysicalDeviceProperties.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    vk.vkGetPhysicalDeviceMemoryProperties.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    vk.vkDestroyInstance.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    info = _InstanceCreateInfo(sType=1)  # VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO
    instance = ctypes.c_void_p()
    if vk.vkCreateInstance(ctypes.byref(info), None, ctypes.byref(instance)) != 0:
        return []
    try:
        count = ctypes.c_uint32(0)
        if vk.vkEnumeratePhysicalDevices(instance, ctypes.byref(count), None) != 0:
            return []
        handles = (ctypes.c_void_p * count.value)()
        if vk.vkEnumeratePhysicalDevices(instance, ctypes.byref(count), handles) not in (0, 5):
            return []
        out = []
        for i in range(count.value):
            props = ctypes.create_string_buffer(_PROPS_SIZE)
            vk.vkGetPhysicalDeviceProperties(handles[i], props)
            mem = ctypes.create_string_buffer(_MEM_SIZE)
            vk.vkGetPhysicalDeviceMemoryProperties(handles[i], mem)
            raw, m = props.raw, mem.raw
            u32 = lambda b, o: int.from_bytes(b[o:o + 4], "little")  # noqa: E731
            api = u32(raw, 0)
            name = raw[_OFF_NAME:_OFF_NAME + 256].split(b"\0", 1)[0].decode("utf-8", "replace")
            heaps = [(int.from_bytes(m[_OFF_HEAPS + 16 * h:_OFF_HEAPS + 16 * h + 8], "little"),
                      u32(m, _OFF_HEAPS + 16 * h + 8))
                     for h in range(min(u32(m, _OFF_HEAP_COUNT), 16))]
            local = [s for s, flags in heaps if flags & _HEAP_DEVICE_LOCAL] or [0]
            out.append(VulkanDevice(
                index=i, name=name, type=u32(raw, _OFF_TYPE),
                api_version=((api >> 22) & 0x7F, (api >> 12) & 0x3FF, api & 0xFFF),
                max_storage_buffer_range=u32(raw, _OFF_MAX_STORAGE_RANGE),
                max_storage_buffers=u32(raw, _OFF_MAX_STORAGE_BUFFERS),
                device_memory=max(local)))
        return out
    finally:
        vk.vkDestroyInstance(instance, None)


def _rank(d: VulkanDevice) -> tuple:
    """Taichi's own preference (discrete over integrated, newer Vulkan), hardware first."""
    return (not d.software, d.type == 2, d.type == 1, d.api_version[1])


def pick_vulkan(allow_software: bool) -> VulkanDevice | None:
    """The device Taichi's Vulkan backend is to use: TI_VISIBLE_DEVICE when set, else the
    best hardware device, else (allow_software) the best software one, else None."""
    devices = vulkan_devices()
    chosen = os.environ.get("TI_VISIBLE_DEVICE", "").strip()
    if chosen.isdigit() and int(chosen) < len(devices):
        d = devices[int(chosen)]
        return d if (allow_software or not d.software) else None
    ranked = sorted(devices, key=_rank, reverse=True)
    if not ranked or (ranked[0].software and not allow_software):
        return None
    return ranked[0]


def selected() -> VulkanDevice | None:
    """The Vulkan device :func:`taichinav.runtime.init` started Taichi on (None otherwise)."""
    return _CACHE.get("selected")


def _set_selected(d: VulkanDevice | None) -> None:
    _CACHE["selected"] = d
