"""The active tiles of a level set (kernels.hj.LevelSet inherits these): the grid cut into
tiles of TILE nodes a side, and the list of those a step must visit. A tile whose nodes and
whose neighbours within HALO nodes all hold the same plateau (+cap or -cap) cannot change in
one TVD-RK3 step, so the stages skip it: the plateaus are most of the grid. They read the
LevelSet's grid (shape, tile, tiles, phi, tile_state, active, active_list, n_active)."""

import taichi as ti

TILE = 8  # nodes per tile edge of the activity mask
HALO = 9  # nodes one TVD-RK3 step can carry a change: 3 stages x the stencil's reach of 3


@ti.data_oriented
class ActiveTiles:
    @ti.func
    def active_node(self, k, m):
        """Node m (row-major within the tile) of the k-th active tile, and 1 if it lies in
        the grid (an edge tile overhangs it)."""
        T = self.active_list[k]
        I = T
        inside = 1
        r = m
        for d in ti.static(range(self.dim - 1, -1, -1)):
            I[d] = T[d] * self.tile[d] + r % self.tile[d]
            r = r // self.tile[d]
            if I[d] >= self.shape[d]:
                inside = 0
        return I, inside

    @ti.kernel
    def mark_active(self, cap: ti.f32):
        """The tiles a step must visit, from phi at the step's start (see tile_state), and
        their list (in no set order: each node's update is its own)."""
        self.n_active[None] = 0
        for T in ti.grouped(self.tile_state):
            n = 0
            n_plus = 0
            n_minus = 0
            for L in ti.grouped(ti.ndrange(*self.tile)):
                I = T * ti.Vector(self.tile) + L
                inside = 1
                for d in ti.static(range(self.dim)):
                    if I[d] >= self.shape[d]:
                        inside = 0
                if inside:
                    v = self.phi[self.padded(I)]
                    n += 1
                    if v == cap:
                        n_plus += 1
                    elif v == -cap:
                        n_minus += 1
            state = 0
            if n_plus == n:
                state = 1
            elif n_minus == n:
                state = 2
            self.tile_state[T] = ti.cast(state, ti.u8)
        for T in ti.grouped(self.active):
            s0 = self.tile_state[T]
            act = 0
            if s0 == 0:
                act = 1
            for o in ti.static(self.ring_offsets):
                U = T + ti.Vector(o)
                s = ti.cast(1, ti.u8)  # outside the grid: the ghosts, at +cap
                inside = 1
                for d in ti.static(range(self.dim)):
                    if U[d] < 0 or U[d] >= self.tiles[d]:
                        inside = 0
                if inside:
                    s = self.tile_state[U]
                if s != s0:
                    act = 1
            self.active[T] = ti.cast(act, ti.u8)
            if act:
                self.active_list[ti.atomic_add(self.n_active[None], 1)] = T


def offsets(ring) -> list:
    """Every integer offset within +-ring[d] on each axis (the tile neighbourhood)."""
    out = [()]
    for r in ring:
        out = [o + (k,) for o in out for k in range(-r, r + 1)]
    return out
