"""Where generated data (wakes, checkpoints) is cached."""

from __future__ import annotations

import os
from pathlib import Path

DATA_ENV = "TAICHINAV_DATA"


def data_dir() -> Path:
    """$TAICHINAV_DATA, else <checkout>/data in a source checkout (ignored by git), else
    ~/.cache/taichinav for an installed package."""
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env)
    root = Path(__file__).resolve().parent.parent
    if (root / "pyproject.toml").exists() and (root / "kernels").is_dir():
        return root / "data"
    return Path.home() / ".cache" / "taichinav"
