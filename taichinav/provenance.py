"""What made a file: the code version recorded in results, wakes and study summaries."""

from __future__ import annotations

import platform
import subprocess
from functools import lru_cache
from pathlib import Path

from . import __version__


@lru_cache(maxsize=1)
def code_version() -> str:
    """taichinav version plus the git commit of the source tree, when there is one
    (e.g. 0.1.0+gee57731, with -dirty if tracked files differ from the commit)."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here,
                             capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=here, capture_output=True, text=True, timeout=5)
        top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=here,
                             capture_output=True, text=True, timeout=5)
        # only our own checkout: an installed copy inside someone else's repository (a venv
        # in their project) must not record their commit
        if rev.returncode == 0 and Path(top.stdout.strip()).resolve() == here.parent:
            return f"{__version__}+g{rev.stdout.strip()}" + ("-dirty" if dirty.stdout else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return __version__


def cpu_model() -> str:
    """The CPU's model name (benchmarks name the machine by what it is)."""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
