"""The built-in default wake of the main job: the project's own LBM cylinder wake.

Generated on first use (4 to 5 minutes in 2D on a 2-core CPU) and cached under
data/wakes/ (or $TAICHINAV_DATA/wakes/), so later runs start at once.
"""

from __future__ import annotations

from pathlib import Path


def default_wake(dim: int = 2, reynolds: float = 300.0, progress: bool = True) -> Path:
    """Path of the default wake of `dim` at `reynolds`, generated and cached on first use."""
    from . import generate as wakegen

    return wakegen.ensure_default_wake(dim=dim, re=reynolds, progress=progress)
