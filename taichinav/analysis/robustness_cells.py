"""The cells of the robustness table: a verdict (holds, weakens, flips) on a signed claim from
its value and interval, or from its value at each controller seed. Shared by the table's
navigation rows (robustness) and its reachability rows (robustness_reach)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# the checks every table has; each finer wake adds its own column (FineWake.check), and two
# or more finer wakes of one dimension a column for the trend across resolutions (TREND)
BASE_CHECKS = ("interval", "seeds")
TREND = "{dim}D resolution: converging?"


@dataclass(frozen=True)
class FineWake:
    """A finer wake of study.fine_wakes: its dimension, resolution (cells/D, None when it
    does not say), the table's column for it and the suffix of its runs' names."""

    dim: int | None
    resolution: int | None
    path: Path
    check: str
    tag: str

    @property
    def exists(self) -> bool:
        return self.path.exists()


_NAME = re.compile(r"(\d)d_re[\d.]+(?:_n(\d+))?")


def fine_wakes(paths) -> list[FineWake]:
    """The study's finer wakes, in order of resolution within each dimension (3D first). A
    file not made yet keeps its column, "not run", named from its file name where that
    follows `wake generate`'s (cylinder3d_re300_n16.h5: 3D at 16 cells/D)."""
    import h5py

    found = []
    for p in paths:
        p = Path(p)
        dim = res = None
        if p.exists():
            with h5py.File(p, "r") as f:
                dim = int(f.attrs["dim"]) if "dim" in f.attrs else None
                res = int(f.attrs["resolution"]) if "resolution" in f.attrs else None
        else:
            m = _NAME.search(p.stem)
            if m:
                dim, res = int(m.group(1)), (int(m.group(2)) if m.group(2) else None)
        found.append((dim, res, p))
    found.sort(key=lambda w: (-(w[0] or 0), w[1] or 0))
    out, used = [], set()
    for dim, res, p in found:
        check = (f"{dim}D wake at {res} cells/D" if res is not None else
                 f"finer {dim}D wake" if dim is not None else f"finer wake {p.stem}")
        tag = f"_n{res}" if res is not None else "_fine"
        while tag in used or check in {w.check for w in out}:
            tag, check = tag + "b", check + " (b)"
        used.add(tag)
        out.append(FineWake(dim, res, p, check, tag))
    return out


def checks(fine: list[FineWake]) -> tuple:
    """The table's columns: the base checks, each finer wake, and the resolution trend of
    each dimension with two or more finer wakes."""
    trend = tuple(TREND.format(dim=d) for d in (3, 2)
                  if sum(w.dim == d for w in fine) >= 2)
    return BASE_CHECKS + tuple(w.check for w in fine) + trend


def trend_cell(sign: int, values, scale: float = 100) -> dict:
    """Converging: the last refinement moves the value less than the one before did (values
    from the coarsest wake to the finest, in the claim's units), "converging, oscillating"
    where the two moves have opposite signs; the verdict of the finest wake's sign rides
    along."""
    v = [None if x is None or not np.isfinite(x) else float(x) for x in values]
    shown = [None if x is None else scale * x for x in v]
    if len(v) < 3 or any(x is None for x in v[-3:]):
        return {"verdict": "undecided", "values": shown, "trend": True}
    a, b, c = v[-3:]
    moves = abs(c - b) < abs(b - a)
    word = ("not converging" if not moves else
            "converging, oscillating" if (c - b) * (b - a) < 0 else "converging")
    return {"verdict": word, "values": shown,
            "trend": True, "sign_at_finest": verdict(sign, c)}


def verdict(sign: int, value, ci=None) -> str:
    """holds / weakens / flips for a signed claim, from a value and its interval."""
    if value is None or not np.isfinite(value):
        return "undecided"
    if np.sign(value) != sign:
        return "flips"
    if ci is not None and (ci[0] is None or np.sign(ci[0]) != sign or np.sign(ci[1]) != sign):
        return "weakens"
    return "holds"


def seeds_verdict(sign: int, values) -> str:
    v = [x for x in values if x is not None and np.isfinite(x)]
    if not v:
        return "undecided"
    agree = sum(np.sign(x) == sign for x in v)
    if agree == len(v):
        return "holds"
    return "weakens" if agree > len(v) / 2 else "flips"


def cell(sign: int, value, ci=None, scale: float = 100, verdict_: str | None = None) -> dict:
    """A table cell from a signed value and its interval (in the value's units, shown times
    scale); verdict_ overrides the verdict."""
    return {"verdict": verdict_ or verdict(sign, value, ci),
            "value": None if value is None else scale * value,
            "ci": None if ci is None else [scale * c for c in ci]}


def seeds_cell(sign: int, values, scale: float = 100) -> dict:
    """The seeds column's cell: the verdict over every seed's value and the values."""
    return {"verdict": seeds_verdict(sign, values),
            "values": [None if v is None else scale * v for v in values]}


# a check without its finer wake
NOT_RUN = {"verdict": "not run", "why": "its wake file is not made yet (study.fine_wakes)"}
