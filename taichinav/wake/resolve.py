"""The wake file a config's [wake] section names: a file, an analytic wake (written once to
the data folder) or the default LBM wake (generated and cached on first use).

Resolved before the run loop, by the library (taichinav.api) and the command line: the run
loop takes a wake file, so navigation never imports wake generation.
"""

from __future__ import annotations

from pathlib import Path

from ..paths import data_dir
from .file import WakeFormatError, write_wake


def wake_file(w, progress: bool = True) -> Path:
    """The path of the wake that WakeConfig `w` names, making and caching it when needed
    (an analytic wake under data/wakes/analytic_<name>.h5, the default wake under
    data/wakes/cylinder<dim>d_re<re>.h5). A wake.path may hold "{dim}"."""
    if w.source == "file":
        # "{dim}" in the path lets one study config name its 2D and its 3D wake
        p = Path(w.path.replace("{dim}", str(w.dim)))
        if not p.exists():
            raise WakeFormatError(f"wake file {p} does not exist")
        return p
    if w.source == "analytic":
        from . import analytic

        name = w.analytic
        if w.dim == 3 and name == "karman":
            name = "karman3d"
        p = data_dir() / "wakes" / f"analytic_{name}.h5"
        if not p.exists():
            write_wake(p, analytic.build(name))
        return p
    # the project's own default wake
    from . import defaults

    return defaults.default_wake(w.dim, w.reynolds, progress=progress)
