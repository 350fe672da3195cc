"""Shared fixtures: Taichi is initialised once for the whole test session."""

import pytest


@pytest.fixture(scope="session", autouse=True)
def taichi_arch():
    """Initialise Taichi once (CPU: tests must pass on machines without a GPU)."""
    from taichinav import runtime

    return runtime.init(arch="cpu")
