"""The Vulkan loader asked through ctypes (``libvulkan.so.1``): each physical device's type,
name, the limits that matter here and whether it has half precision.

vkCreateInstance (Vulkan 1.1), vkEnumeratePhysicalDevices, vkGetPhysicalDeviceProperties,
vkGetPhysicalDeviceMemoryProperties and vkGetPhysicalDeviceFeatures2 (with
VkPhysicalDeviceShaderFloat16Int8Features and VkPhysicalDevice16BitStorageFeatures chained).
No import of Taichi here: it is asked before ``ti.init``. :mod:`taichinav.backend.device` caches the
answer and decides with it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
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
_OFF_MAX_GROUPS_X = _OFF_LIMITS + 220  # maxComputeWorkGroupCount[0]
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
    max_groups: int = 65535  # maxComputeWorkGroupCount[0]
    # half precision in storage buffers (storageBuffer16BitAccess) and in arithmetic
    # (shaderFloat16), both of which Taichi needs for an f16 field
    float16: bool = True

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


class _ApplicationInfo(ctypes.Structure):
    _fields_ = [("sType", ctypes.c_int32), ("pNext", ctypes.c_void_p),
                ("pApplicationName", ctypes.c_char_p), ("applicationVersion", ctypes.c_uint32),
                ("pEngineName", ctypes.c_char_p), ("engineVersion", ctypes.c_uint32),
                ("apiVersion", ctypes.c_uint32)]


class _Float16Int8Features(ctypes.Structure):  # VkPhysicalDeviceShaderFloat16Int8Features
    _fields_ = [("sType", ctypes.c_int32), ("pNext", ctypes.c_void_p),
                ("shaderFloat16", ctypes.c_uint32), ("shaderInt8", ctypes.c_uint32)]


class _Storage16Features(ctypes.Structure):  # VkPhysicalDevice16BitStorageFeatures
    _fields_ = [("sType", ctypes.c_int32), ("pNext", ctypes.c_void_p),
                ("storageBuffer16BitAccess", ctypes.c_uint32),
                ("uniformAndStorageBuffer16BitAccess", ctypes.c_uint32),
                ("storagePushConstant16", ctypes.c_uint32),
                ("storageInputOutput16", ctypes.c_uint32)]


class _Features2(ctypes.Structure):  # VkPhysicalDeviceFeatures2
    _fields_ = [("sType", ctypes.c_int32), ("pNext", ctypes.c_void_p),
                ("features", ctypes.c_uint32 * 55)]  # VkPhysicalDeviceFeatures: 55 VkBool32


_STYPE_FEATURES_2 = 1000059000
_STYPE_FLOAT16_INT8 = 1000082000
_STYPE_16BIT_STORAGE = 1000083000


def _has_float16(vk, instance, handle, api: int) -> bool:
    """shaderFloat16 and storageBuffer16BitAccess, through vkGetPhysicalDeviceFeatures2
    (Vulkan 1.1); False where the device or the loader cannot say."""
    if api < ((1 << 22) | (1 << 12)):
        return False
    vk.vkGetInstanceProcAddr.restype = ctypes.c_void_p
    vk.vkGetInstanceProcAddr.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
    addr = vk.vkGetInstanceProcAddr(instance, b"vkGetPhysicalDeviceFeatures2")
    if not addr:
        return False
    get = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(addr)
    storage = _Storage16Features(sType=_STYPE_16BIT_STORAGE)
    half = _Float16Int8Features(sType=_STYPE_FLOAT16_INT8,
                                pNext=ctypes.cast(ctypes.pointer(storage), ctypes.c_void_p))
    feats = _Features2(sType=_STYPE_FEATURES_2,
                       pNext=ctypes.cast(ctypes.pointer(half), ctypes.c_void_p))
    get(handle, ctypes.byref(feats))
    return bool(half.shaderFloat16) and bool(storage.storageBuffer16BitAccess)


class _InstanceCreateInfo(ctypes.Structure):
    _fields_ = [("sType", ctypes.c_int32), ("pNext", ctypes.c_void_p),
                ("flags", ctypes.c_uint32), ("pApplicationInfo", ctypes.c_void_p),
                ("enabledLayerCount", ctypes.c_uint32),
                ("ppEnabledLayerNames", ctypes.c_void_p),
                ("enabledExtensionCount", ctypes.c_uint32),
                ("ppEnabledExtensionNames", ctypes.c_void_p)]


def query_devices() -> list[VulkanDevice]:
    """Every device the loader reports (raises on a broken loader or driver)."""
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
    app = _ApplicationInfo(sType=0, apiVersion=(1 << 22) | (1 << 12))  # Vulkan 1.1
    info = _InstanceCreateInfo(sType=1,  # VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO
                               pApplicationInfo=ctypes.cast(ctypes.pointer(app),
                                                            ctypes.c_void_p))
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
                device_memory=max(local), max_groups=u32(raw, _OFF_MAX_GROUPS_X),
                float16=_has_float16(vk, instance, handles[i], api)))
        return out
    finally:
        vk.vkDestroyInstance(instance, None)


