"""What the backend modules share without importing each other: the process's Taichi arch and
the error a backend that cannot start raises (runtime sets the arch; device reads it)."""

from __future__ import annotations

_STATE: dict = {"arch": None, "threads": None}


class BackendError(RuntimeError):
    """Taichi could not be initialised as asked."""


def current_arch() -> str | None:
    """The arch Taichi runs on, or None before :func:`taichinav.backend.runtime.init`."""
    return _STATE["arch"]
