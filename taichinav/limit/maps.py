"""What a solve of the time-optimal limit gives: the forward arrival map and the backward
time to go, and the grid searches that read T* off them (the least arrival within a success
disk, multilinear interpolation in space and departure time)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ArrivalMap:
    """Forward solve from one start: first arrival times of the reached set at the nodes.

    arrival : (nx, ny[, nz]) float32, D/U after release; inf where never reached
    origin, spacing : the grid (D); start : (dim,) D; release : wake time of release, D/U
    radius : success radius (D) and start_radius : the start disk's (D)
    periodic_span : span (D) when z wraps, else 0
    """

    arrival: np.ndarray
    origin: tuple
    spacing: tuple
    start: np.ndarray
    release: float
    radius: float
    start_radius: float
    periodic_span: float
    max_time: float
    wall_seconds: float = 0.0
    steps: int = 0
    history: np.ndarray | None = None
    history_times: np.ndarray | None = None

    def at(self, targets: np.ndarray) -> np.ndarray:
        """T*(p) (D/U) for (n, dim) targets p: the earliest arrival anywhere within the
        success radius of p; inf where none arrives by max_time; 0 where the start itself
        lies within the success radius of p.

        The solve starts from the box the swimmer reaches in a short time (Limit._start_box:
        exact in a uniform current). An earlier start disk with the success radius shrunk by
        its radius was exact in a uniform current too, but in the wake it skipped passes
        within the full radius: 21.4 D/U where a flown path arrives in 2.6."""
        targets = np.asarray(targets, float)
        t = disk_min(self.arrival, self.origin, self.spacing, targets, self.radius,
                     self.periodic_span)
        return np.where(self.start_inside(targets), 0.0, t)

    def start_inside(self, targets: np.ndarray) -> np.ndarray:
        """(n,) bool: the start lies within the success radius of each target (T* = 0)."""
        return separation(np.asarray(targets, float), self.start,
                          self.periodic_span) <= self.radius

    def arrival_node(self, targets: np.ndarray) -> np.ndarray:
        """(n, dim) D: the node within the success radius of each target where the
        earliest arrival T*(p) is taken; NaN where none is reached."""
        return disk_argmin(self.arrival, self.origin, self.spacing,
                           np.asarray(targets, float), self.radius, self.periodic_span)


@dataclass
class TimeToGoMap:
    """Backward solve to one target: tau(x, s) at saved departure times.

    tau : (n_s, nx, ny[, nz]) float32, D/U; equal to `cap` where the target cannot be
        reached within the time allowed
    s : (n_s,) departure wake times, D/U (uniform)
    """

    tau: np.ndarray
    s: np.ndarray
    origin: tuple
    spacing: tuple
    target: np.ndarray
    radius: float
    cap: float
    periodic_span: float
    wall_seconds: float = 0.0
    steps: int = 0

    def at(self, starts: np.ndarray, s) -> np.ndarray:
        """Time to go (D/U) from (n, dim) starts leaving at wake times s (scalar or (n,));
        inf where it is not below the cap (unreachable within the time allowed)."""
        starts = np.asarray(starts, float)
        s = np.broadcast_to(np.asarray(s, float), (len(starts),))
        if np.any(s < self.s[0] - 1e-6) or np.any(s > self.s[-1] + 1e-6):
            raise ValueError(f"departure times must lie in the solved window "
                             f"[{self.s[0]:.3f}, {self.s[-1]:.3f}] D/U")
        val = interpolate(self.tau, self.s[0], self.s[1] - self.s[0] if len(self.s) > 1
                          else 1.0, self.origin, self.spacing, starts, s, self.periodic_span)
        val = np.where(separation(starts, self.target, self.periodic_span) <= self.radius,
                       0.0, val)  # a start inside the target's disk has arrived
        return np.where(val < self.cap - 1e-3, val, np.inf)


def separation(points, anchor, span=0.0) -> np.ndarray:
    """(n,) distance from (n, dim) points to one (dim,) anchor, D (minimum image along a
    periodic span)."""
    points = np.atleast_2d(np.asarray(points, float))
    anchor = np.asarray(anchor, float)
    dim = min(points.shape[1], len(anchor))
    e = points[:, :dim] - anchor[:dim]
    if dim == 3 and span > 0:
        e[:, 2] -= np.round(e[:, 2] / span) * span
    return np.sqrt((e * e).sum(1))


def disk_min(arrival, origin, spacing, points, radius, span=0.0) -> np.ndarray:
    """min of `arrival` over the grid nodes within `radius` of each point (inf if none)."""
    return _disk_search(arrival, origin, spacing, points, radius, span)[0]


def disk_argmin(arrival, origin, spacing, points, radius, span=0.0) -> np.ndarray:
    """(n, dim) position (D) of the node within `radius` of each point where `arrival` is
    least; NaN where every node there is inf."""
    best, node = _disk_search(arrival, origin, spacing, points, radius, span)
    pos = np.asarray(origin, float) + node * np.asarray(spacing, float)
    pos[~np.isfinite(best)] = np.nan
    return pos


def _disk_search(arrival, origin, spacing, points, radius, span=0.0):
    arrival = np.asarray(arrival)
    dim = arrival.ndim
    h = np.asarray(spacing, float)
    o = np.asarray(origin, float)
    shape = np.asarray(arrival.shape)
    rel = (points[:, :dim] - o) / h
    base = np.floor(rel).astype(np.int64)
    reach = np.ceil(radius / h).astype(int) + 1
    best = np.full(len(points), np.inf)
    node = np.zeros((len(points), dim), np.int64)
    offs = np.stack(np.meshgrid(*[np.arange(-r, r + 2) for r in reach], indexing="ij"),
                    -1).reshape(-1, dim)
    for off in offs:
        idx = base + off
        d = (idx - rel) * h
        ok = np.ones(len(points), bool)
        for a in range(dim):
            if a == 2 and span > 0:
                idx[:, a] %= shape[a]
                d[:, a] -= np.round(d[:, a] / span) * span
            else:
                ok &= (idx[:, a] >= 0) & (idx[:, a] < shape[a])
        ok &= (d ** 2).sum(1) <= radius ** 2 + 1e-12
        if not ok.any():
            continue
        val = arrival[tuple(idx[ok].T)]
        better = np.zeros(len(points), bool)
        better[ok] = val < best[ok]
        best[better] = arrival[tuple(idx[better].T)]
        node[better] = idx[better]
    return best, node


def interpolate(tau, s0, ds, origin, spacing, points, s, span=0.0) -> np.ndarray:
    """Multilinear interpolation of (n_s, *grid) tau at (n, dim) points and (n,) times."""
    dim = tau.ndim - 1
    shape = np.asarray(tau.shape[1:])
    rel = (np.asarray(points)[:, :dim] - np.asarray(origin)) / np.asarray(spacing)
    srel = np.clip((np.asarray(s) - s0) / ds, 0, tau.shape[0] - 1)
    coords = np.concatenate([srel[:, None], rel], 1)
    full = np.concatenate([[tau.shape[0]], shape])
    base = np.floor(coords).astype(np.int64)
    frac = coords - base
    periodic = [False] + [a == 2 and span > 0 for a in range(dim)]
    for a in range(dim + 1):
        if periodic[a]:
            base[:, a] %= full[a]
        else:
            base[:, a] = np.clip(base[:, a], 0, full[a] - 2 if full[a] > 1 else 0)
            frac[:, a] = np.clip(coords[:, a] - base[:, a], 0.0, 1.0)
    out = np.zeros(len(points))
    for corner in range(1 << (dim + 1)):
        idx = []
        w = np.ones(len(points))
        for a in range(dim + 1):
            bit = (corner >> a) & 1
            i = base[:, a] + bit
            if periodic[a]:
                i %= full[a]
            else:
                i = np.minimum(i, full[a] - 1)
            idx.append(i)
            w *= frac[:, a] if bit else 1.0 - frac[:, a]
        out += w * tau[tuple(idx)]
    return out
