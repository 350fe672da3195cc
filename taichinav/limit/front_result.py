"""What a front solve returns (taichinav.limit.front): T* per target and radius, where the
front touched each disk, and, kept on request, the front's history, from which the optimal
path to each target is rebuilt for its certificate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DELTA = 0.01  # sgn(p_i) is smoothed where |p_i| < DELTA |p| (kernels.front.control)


class History:
    """The front kept every `every` D/U of a solve (names, positions, normals) and, per
    radius and target, the name of the extremal that first touched its disk."""

    def __init__(self, every):
        self.every = float(every) if every else 0.0
        self.times, self.ids, self.x, self.p = [], [], [], []
        self.ray = None

    def keep(self, t, ids, x, p):
        if self.every and t >= len(self.times) * self.every - 1e-9:
            self.times.append(t)
            self.ids.append(ids.copy())
            self.x.append(x.copy())
            self.p.append(p.copy())

    def touched(self, tgt, x, sa, sb, ids):
        """After tgt.sweep (kernels.front_targets): name each newly touched target's
        extremal (the nearer end of the segment that touched it)."""
        if not self.every:
            return
        seg = tgt.hit_seg.to_numpy()[:, : tgt.n_real]
        if self.ray is None:
            self.ray = np.full(seg.shape, -1, np.int64)
        new = (seg >= 0) & (self.ray < 0)
        if not new.any():
            return
        s = seg[new]
        hx = tgt.hit_x.to_numpy()[:, : tgt.n_real][new]
        a, b = sa[s], sb[s]
        near_a = ((x[a] - hx) ** 2).sum(1) <= ((x[b] - hx) ** 2).sum(1)
        self.ray[new] = np.where(near_a, ids[a], ids[b])


@dataclass
class FrontArrivals:
    """A forward front solve from one start.

    t_star : (n_layers, n) D/U after release, the first arrival within each radius (radius 0
        is the success radius; inf: none by max_time); hit_x, hit_p : (n_layers, n, 2) where
        the front touched each disk and its outward normal there
    radii : the radii (D); start (2,) D; release wake time (D/U)
    steps, max_points, wall_seconds : the solve's cost
    """

    t_star: np.ndarray
    hit_x: np.ndarray
    hit_p: np.ndarray
    radii: tuple
    start: np.ndarray
    release: float
    max_time: float
    dt: float
    spacing: float
    steps: int
    max_points: int
    wall_seconds: float
    history: History | None = None
    parent: np.ndarray = None

    def paths(self, layer: int, dt: float, eta):
        """The optimal path to each target from the kept front: the extremal that touched
        the disk, back through the points it was inserted beside to the start, at every plant
        step dt (D/U). Returns (controls (n, n_steps_max, 2) float32, eta sgn(p) held over
        each step; n_steps (n,); path (n, n_steps_max + 1, 2) D, positions at the steps'
        starts and the touch point last), zero where T* is inf or 0."""
        if self.history is None:
            raise ValueError("paths need a solve with keep_every (the front's history)")
        h = self.history
        t_star = self.t_star[layer]
        ok = np.isfinite(t_star) & (t_star > 0) & (h.ray[layer] >= 0)
        n = len(t_star)
        n_steps = np.where(ok, np.ceil(np.where(ok, t_star, 0.0) / dt - 1e-6), 0).astype(int)
        n_max = max(int(n_steps.max()) if n else 0, 1)
        controls = np.zeros((n, n_max, 2), np.float32)
        path = np.zeros((n, n_max + 1, 2))
        rows = np.arange(n)
        path[rows[ok], n_steps[ok]] = self.hit_x[layer][ok]
        ray = np.where(ok, h.ray[layer], -1)
        eta = np.asarray(eta, float)[:2]
        for k in range(n_max - 1, -1, -1):
            act = ok & (k < n_steps)
            if not act.any():
                continue
            j = min(int(round(k * dt / h.every)), len(h.times) - 1)
            ids, x, p = h.ids[j], h.x[j], h.p[j]
            order = np.argsort(ids)
            sid = ids[order]
            want = ray.copy()
            found = np.zeros(n, bool)
            for _ in range(64):  # walk back through the parents to the one alive then
                pos = np.clip(np.searchsorted(sid, want), 0, len(sid) - 1)
                hit = act & ~found & (sid[pos] == want)
                found |= hit
                idx = order[pos]
                path[hit, k] = x[idx[hit]]
                q = p[idx[hit]].astype(float)
                norm = np.sqrt((q * q).sum(1, keepdims=True)) + 1e-20
                controls[hit, k] = eta * np.clip(q / (DELTA * norm), -1.0, 1.0)
                miss = act & ~found
                if not miss.any():
                    break
                want[miss] = self.parent[np.maximum(want[miss], 0)]
            ray = np.where(act & found, want, ray)
        return controls, n_steps, path
