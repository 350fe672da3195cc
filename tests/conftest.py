"""Shared fixtures: Taichi is initialised once for the whole test session.

On the CPU by default (tests must pass on machines without a GPU). TAICHINAV_TEST_ARCH=vulkan
runs the session on Taichi's Vulkan backend instead (Taichi allows one backend per process):
``TAICHINAV_TEST_ARCH=vulkan pytest -m vulkan`` is the Vulkan subset CI runs on Mesa's
software driver (lavapipe).
"""

import os

import pytest

TEST_ARCH = os.environ.get("TAICHINAV_TEST_ARCH", "cpu")


@pytest.fixture(scope="session", autouse=True)
def taichi_arch():
    """Initialise Taichi once, on TAICHINAV_TEST_ARCH (default cpu)."""
    from taichinav.backend import runtime

    return runtime.init(arch=TEST_ARCH)
