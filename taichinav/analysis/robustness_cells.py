"""The cells of the robustness table: a verdict (holds, weakens, flips) on a signed claim from
its value and interval, or from its value at each controller seed. Shared by the table's
navigation rows (robustness) and its reachability rows (robustness_reach)."""

from __future__ import annotations

import numpy as np

CHECKS = ("interval", "seeds", "finer 3D wake", "finer 2D wake")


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
NOT_RUN = {"verdict": "not run", "why": "no finer wake of this dimension in study.fine_wakes yet"}
