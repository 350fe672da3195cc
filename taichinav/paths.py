"""Where generated data (wakes, checkpoints) is cached."""

from __future__ import annotations

import os
from contextlib import contextmanager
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


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def new_part(path: str | os.PathLike) -> str:
    """A fresh temporary file beside `path` (same folder, so publish() is a rename)."""
    import tempfile

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".part", dir=path.parent)
    os.close(fd)
    return tmp


def publish(tmp: str, path: str | os.PathLike) -> None:
    """Move a finished temporary file onto `path` atomically, with umask permissions
    (mkstemp makes 0600)."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)


@contextmanager
def atomic_output(path: str | os.PathLike):
    """Yield a temporary path to write; on success it replaces `path`, on any error it is
    removed, so `path` is never left half-written."""
    tmp = new_part(path)
    try:
        yield tmp
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
