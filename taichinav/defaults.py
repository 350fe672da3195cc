"""The built-in default wake of the main job (cached under data/wakes/)."""

from __future__ import annotations

from pathlib import Path


def default_wake(dim: int = 2, reynolds: float = 300.0, progress: bool = True) -> Path:
    """Path of the default wake of `dim`, written on first use and cached."""
    from . import analytic
    from .navigate import data_dir
    from .wakefile import write_wake

    name = "karman" if dim == 2 else "karman3d"
    p = data_dir() / "wakes" / f"analytic_{name}.h5"
    if not p.exists():
        write_wake(p, analytic.build(name))
    return p
