"""The in-place (AA) step of the interior fluid, L cells along z per thread (3D, CPU).

On a CPU the 3D step is bound by the collision's arithmetic, not by memory: one cell per
thread leaves the SIMD units idle. Here a thread takes a block of L cells along z (the span,
periodic, where every cell kind is z-invariant: the body is a z-extruded cylinder), and the
populations are stored in lanes (:class:`.storage.Store` with ``lanes=L``): a direction's L
values side by side. The block's L collisions are the same computation on neighbouring
memory, which the compiler packs into SIMD instructions, provided they stay in one
branch-free block and their results are stored as whole rows of L lanes.

A population moving along z lands one lane over. So that every write is still a whole row,
the swapped phase keeps population j of cell z at z + c_z(j) (``Store.get_sw``): the
neighbour step's write of cell x's population k, which in the AA pattern goes to slot
(x + c_k, opp k), then lies at z(x) + c_z(k) - c_z(k) = z(x), the lanes of x's own block in
the neighbouring column; the local step reads the swapped phase one lane over and writes the
standard phase in place. Only reads cross a block's edge, which costs little (a write
split across two blocks is not vectorised). But a cell now reads a place that its neighbour
along z writes, so one thread takes a whole column, its blocks in order, and keeps the two
lanes that its own writes would overwrite before it reads them (``carry``, ``saved``); no
other column touches the column's populations along these directions, as in the AA pattern.

Only FLUID columns take this path; the boundary cells (EDGE, INLET) keep the one-cell step
of :mod:`.inplace` (with the same skew), run as a second kernel, and a third writes their
deferred results (``_write_side``: every boundary cell reads before any writes). Splitting
one AA step into kernels is exact: in either phase every slot a cell writes is one that only
that cell reads in the same step, so the order in which cells are updated does not matter.
"""

import taichi as ti

from .geometry import FLUID, wrapped


@ti.data_oriented
class LanesStep:
    """Mixin of :class:`.inplace.InPlaceSolver`: the lanes kernels. Needs its fields (pop in
    lanes, flag, params, rho_in), its operators and its addressing."""

    @ti.func
    def _col(self, x, y, dx: ti.template(), dy: ti.template()):
        """(x + dx, y + dy), wrapped on the periodic lateral axes."""
        s = ti.Vector([x + dx, y + dy], dt=ti.i32)
        for a in ti.static(range(2)):
            if ti.static(self._per[a]):
                s[a] = wrapped(s[a], self.shape[a], ti.static((dx, dy)[a]))
        return s

    @ti.func
    def _collide_block(self, x, y, b, F, nw: ti.template()):
        """Post-collision populations (q, L) of block b in column (x, y) from the incoming F;
        writes the inlet's density column (slot nw) where the block borders the inlet."""
        L, q = ti.static(self.lanes, self.q)
        I0 = ti.Vector([x, y, b * L], dt=ti.i32)
        om = self._omega(I0, self.params)
        # the L collisions in one branch-free block, so that they pack into SIMD; the
        # layers' rates are the same along the block (z-invariant)
        G = ti.Matrix.zero(ti.f32, q, L)
        dG = ti.Matrix.zero(ti.f32, q, L)  # the body force's part, added after the layers
        for m in ti.static(range(L)):
            f = ti.Vector([F[k, m] for k in ti.static(range(q))])
            fpost, rho, u = self._collide(f, om)
            dF = ti.Vector.zero(ti.f32, q)
            if ti.static(self._has_force):
                gv = ti.Vector(ti.static(list(self.cfg.body_force)), dt=ti.f32)
                dF = self._equilibrium(rho, u + gv / rho) - self._equilibrium(rho, u)
            for k in ti.static(range(q)):
                G[k, m] = fpost[k]
                dG[k, m] = dF[k]
        if ti.static(self._absorb):
            sig = self._absorb_rate(I0)
            if sig > 0.0:
                u_ff = ti.Vector.zero(ti.f32, self.d)
                u_ff[0] = self.params[2]
                f_ff = self._equilibrium(1.0, u_ff)
                for k in ti.static(range(q)):
                    for m in ti.static(range(L)):
                        G[k, m] += sig * (f_ff[k] - G[k, m])
        if ti.static(self._has_force):
            G += dG
        if ti.static(self._inflow):
            if x == 1:
                for m in ti.static(range(L)):
                    rho_m = 0.0
                    for k in ti.static(range(q)):
                        rho_m += G[k, m]
                    self.rho_in[nw, y, b * L + m] = rho_m
        return G

    @ti.kernel
    def _step_lanes(self, ph: ti.template()):
        L, q = ti.static(self.lanes, self.q)
        c, opp = ti.static(self._c, self._opp)
        nb = ti.static(self.nz // L)
        for x, y in ti.ndrange(self.shape[0], self.shape[1]):
            if self.flag[x, y, 0] == FLUID:
                # the lane each block reads across its lower edge (rewritten by the block
                # before) and block 0's bottom lane (rewritten before the last block reads it)
                carry = ti.Vector.zero(ti.f32, q)
                saved = ti.Vector.zero(ti.f32, q)
                for b in range(nb):
                    F = ti.Matrix.zero(ti.f32, q, L)
                    for k in ti.static(range(q)):
                        # ph 0: f*_k(x - c_k), standard; ph 1: slot (x, opp k), swapped;
                        # either way stored at z - c_z(k), in column s
                        j = ti.static(k if ph == 0 else opp[k])
                        s = self._col(x, y, -c[k][0] if ph == 0 else 0,
                                      -c[k][1] if ph == 0 else 0)
                        row = self.pop.get_block((s[0], s[1], b), j)
                        if ti.static(c[k][2] == 0):
                            for m in ti.static(range(L)):
                                F[k, m] = row[m]
                        elif ti.static(c[k][2] > 0):  # from z - 1
                            last = self.pop.get_lane((s[0], s[1], nb - 1), j, L - 1)
                            F[k, 0] = ti.select(b == 0, last, carry[k])
                            for m in ti.static(range(1, L)):
                                F[k, m] = row[m - 1]
                            carry[k] = row[L - 1]
                        else:  # from z + 1
                            bp = ti.min(b + 1, nb - 1)
                            nxt = self.pop.get_lane((s[0], s[1], bp), j, 0)
                            for m in ti.static(range(L - 1)):
                                F[k, m] = row[m + 1]
                            F[k, L - 1] = ti.select(b == nb - 1, saved[k], nxt)
                            saved[k] = ti.select(b == 0, row[0], saved[k])
                    G = self._collide_block(x, y, b, F, 1 - ph)
                    for k in ti.static(range(q)):
                        if ti.static(ph == 0):  # slot (x + c_k, opp k), swapped: x's own lanes
                            s = self._col(x, y, c[k][0], c[k][1])
                            for m in ti.static(range(L)):
                                self.pop.put_lane((s[0], s[1], b), opp[k], m, G[k, m])
                        else:  # slot (x, k), standard: in place
                            for m in ti.static(range(L)):
                                self.pop.put_lane((x, y, b), k, m, G[k, m])
