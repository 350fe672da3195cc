"""How fast a swimmer can crawl along a wall without leaving it: the speed along the wall's
tangent that some control in the box bounds gives while its velocity does not point off the
wall (experiments/crawl_resolution.py, docs/reachability.md)."""

from __future__ import annotations

import numpy as np


def speed_along_wall(v, tangent, normal, bounds=(0.9, 0.2)) -> np.ndarray:
    """(m,) max (v + u).t over the controls u with |u_i| <= bounds_i and (v + u).n <= 0, in
    streams v at (m, 2) points of a wall with unit tangent t and outward normal n: the
    largest speed along the wall a swimmer makes without drifting off it; -inf where every
    control lets the stream carry it off. A linear programme in the plane, solved at its
    vertices: the box's corners and where the line (v + u).n = 0 crosses the box's sides."""
    v, t, n = (np.asarray(a, float) for a in (v, tangent, normal))
    m = len(v)
    b = -(v * n).sum(1)  # u.n <= b
    ex, ey = (float(x) for x in bounds[:2])
    cands = [np.tile([sx * ex, sy * ey], (m, 1)) for sx in (-1, 1) for sy in (-1, 1)]
    with np.errstate(divide="ignore", invalid="ignore"):
        for sx in (-1, 1):
            ux = np.full(m, sx * ex)
            cands.append(np.c_[ux, (b - n[:, 0] * ux) / n[:, 1]])
        for sy in (-1, 1):
            uy = np.full(m, sy * ey)
            cands.append(np.c_[(b - n[:, 1] * uy) / n[:, 0], uy])
    best = np.full(m, -np.inf)
    for u in cands:
        ok = ((np.abs(u[:, 0]) <= ex + 1e-6) & (np.abs(u[:, 1]) <= ey + 1e-6)
              & ((u * n).sum(1) <= b + 1e-6))
        speed = ((v + u) * t).sum(1)
        best = np.where(ok & (speed > best), speed, best)
    return best
