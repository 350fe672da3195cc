"""Host copies of the in-place solver's state (a mixin of :class:`.inplace.InPlaceSolver`):
its populations in the standard layout, its velocity, its health, and loading a checkpoint.

Whatever the phase, and whatever the layout (whole, split, in lanes with the swapped phase's
skew), a host copy is in the standard layout of post-collision populations, as the two-buffer
solver's, so a checkpoint resumes in either solver.
"""

import numpy as np
import taichi as ti

from .geometry import EDGE, INLET, SOLID


@ti.data_oriented
class InPlaceCopies:
    """Needs the solver's fields (pop, flag, side, vel, stats), its operators and its
    addressing (``_shift``, ``_sid``)."""

    def velocity(self) -> np.ndarray:
        """(nx, ny[, nz], d) float32 velocity, zero inside the body, lattice units."""
        self._macro()
        return self.vel.to_numpy()

    def _macro(self, src=None) -> None:
        """The velocity field of the current state into ``vel`` (src: ignored, one copy)."""
        self._macro_k(self.phase)

    def populations(self) -> np.ndarray:
        """(nx, ny[, nz], q) float32 post-collision populations in the standard layout."""
        out = np.empty((*self.shape, self.q), np.float32)
        for g, dirs in enumerate(self.pop.groups):
            part = np.empty((*self.shape, len(dirs)), np.float32)
            self._transfer(part, self.phase, g, False)
            out[..., dirs[0]:dirs[-1] + 1] = part
        return out

    def load_populations(self, f: np.ndarray, steps_done: int = 0) -> None:
        f = np.ascontiguousarray(f, dtype=np.float32)
        if f.shape != (*self.shape, self.q):
            raise ValueError(f"populations have shape {f.shape}, expected {(*self.shape, self.q)}")
        for g, dirs in enumerate(self.pop.groups):
            self._transfer(np.ascontiguousarray(f[..., dirs[0]:dirs[-1] + 1]), 0, g, True)
        self._fill_side()
        self.phase = 0
        self.steps_done = int(steps_done)

    def health(self) -> tuple[int, float, float]:
        """(number of non-finite or negative-density cells, max |u|, total mass)."""
        self._health(self.phase)
        s = self.stats.to_numpy()
        return int(s[0]), float(s[1]), float(s[2])

    @ti.func
    def _post(self, I, k: ti.template(), ph):
        """f*_k(I), post-collision at a non-boundary (or any non-solid) cell, in phase ph: in
        phase 1 it waits at I + c_k, reversed. Not for the step (races): for host copies."""
        val = 0.0
        if ph == 0:
            val = self.pop.get(I, k)
        else:
            val = self.pop.get_sw(self._shift(I, self._c[k]), self._opp[k])
        return val

    @ti.func
    def _post_any(self, I, k: ti.template(), ph):
        """f*_k(I) at any non-solid cell: boundary cells from the side copy."""
        val = 0.0
        if self.flag[I] == EDGE or self.flag[I] == INLET:
            val = self.side[ph, self._sid(I)][k]
        else:
            val = self._post(I, k, ph)
        return val

    @ti.kernel
    def _transfer(self, a: ti.types.ndarray(), ph: ti.i32, g: ti.template(), up: ti.template()):
        """Host copy of the directions of group g in the standard layout (up: into A, which
        must then be in phase 0)."""
        for I in ti.grouped(self.flag):
            for j in ti.static(range(len(self.pop.groups[g]))):
                k = ti.static(self.pop.groups[g][j])
                if ti.static(up):
                    self.pop.put(I, k, self._elem(a, I, j))
                else:
                    val = 0.0
                    if self.flag[I] == SOLID:
                        val = self.pop.get(I, k)  # never written: its initial populations
                    else:
                        val = self._post_any(I, k, ph)
                    if ti.static(self.d == 3):
                        a[I[0], I[1], I[2], j] = val
                    else:
                        a[I[0], I[1], j] = val

    @ti.func
    def _elem(self, a: ti.template(), I, j: ti.template()):
        val = 0.0
        if ti.static(self.d == 3):
            val = a[I[0], I[1], I[2], j]
        else:
            val = a[I[0], I[1], j]
        return val

    @ti.func
    def _load_post(self, I, ph):
        f = ti.Vector.zero(ti.f32, self.q)
        for k in ti.static(range(self.q)):
            f[k] = self._post_any(I, k, ph)
        return f

    @ti.kernel
    def _macro_k(self, ph: ti.i32):
        for I in ti.grouped(self.flag):
            u = ti.Vector.zero(ti.f32, self.d)
            if self.flag[I] != SOLID:
                u = self._velocity(self._load_post(I, ph))
            self.vel[I] = u

    @ti.kernel
    def _health(self, ph: ti.i32):
        self.stats[0] = 0.0
        self.stats[1] = 0.0
        self.stats[2] = 0.0
        for I in ti.grouped(self.flag):
            if self.flag[I] != SOLID:
                f = self._load_post(I, ph)
                rho = f.sum()
                bad = not (rho > 0.0 and rho < 1e6)  # catches NaN too
                umax = 0.0
                if not bad:
                    _, u, _ = self._moments(f)
                    umax = u.norm()
                    bad = not (umax < 1e3)
                if bad:
                    self.stats[0] += 1.0
                else:
                    ti.atomic_max(self.stats[1], umax)
                    self.stats[2] += rho
