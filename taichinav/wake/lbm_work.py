"""A generation run's files and process plumbing: its work folder and checkpoint path, atomic
saves, the lock that keeps two processes off one checkpoint, and SIGTERM as Ctrl-C.

The run loop (``lbm_run``) decides when to save; this module only says where and how.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from pathlib import Path

import numpy as np


@contextlib.contextmanager
def sigterm_as_interrupt():
    """SIGTERM (kill, a scheduler's stop) ends the run as Ctrl-C does: with a checkpoint.
    A job started in the background has SIGINT ignored, so SIGTERM is how it is stopped."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)



def _atomic_savez(path: Path, **arrays) -> None:
    tmp = path.with_name(path.name + ".tmp.npz")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def work_dir(out: Path) -> Path:
    """Where a run keeps its checkpoint and the partial record: ``<out>.work/``."""
    return out.with_name(out.name + ".work")


def checkpoint_path(out: Path) -> Path:
    """The resumable state of an unfinished run of ``out``."""
    return work_dir(out) / "checkpoint.npz"


def _lock_output(out: Path):
    """An exclusive lock on <out>.lock: two processes never share one checkpoint."""
    import fcntl

    out.parent.mkdir(parents=True, exist_ok=True)
    f = open(out.with_name(out.name + ".lock"), "w")  # noqa: SIM115 - held until done
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise ValueError(f"another process is generating {out}; wait for it to finish "
                         "(it writes the file atomically)") from None
    return f
