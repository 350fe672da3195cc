"""What keeps the forward level set sound between its steps (kernels.hj.LevelSet inherits
these): reinitialisation back to a distance to its front, and the narrow band whose far
side is flattened to a plateau the active tiles skip. They read the LevelSet's grid (shape,
periodic, inv_spacing, blocked, phi, the stages, near, the active tiles)."""

import taichi as ti


@ti.data_oriented
class ForwardUpkeep:
    # ---- reinitialisation (forward) --------------------------------------------------
    @ti.func
    def neighbour(self, f: ti.template(), I, d: ti.template(), k: ti.template()):
        """f at I + k e_d, or f at I where that node is the body or beyond the field's edge
        (a mirror: the body and the ghosts hold the cap, not a distance)."""
        K = I
        K[d] = I[d] + k
        own = 0
        if ti.static(self.periodic[d]):
            K[d] = (K[d] + self.shape[d]) % self.shape[d]
        elif K[d] < 0 or K[d] >= self.shape[d]:
            own = 1
        val = f[self.padded(I)]
        if own == 0:
            if self.blocked[K] == 0:
                val = f[self.padded(K)]
        return val

    @ti.kernel
    def reinit_step(self, src: ti.template(), dst: ti.template(), phi0: ti.template(),
                    dtau: ti.f32, cap: ti.f32):
        """One pseudo-time step of phi_tau + S(phi0) (|grad phi| - 1) = 0 on the active
        tiles: Godunov's upwind |grad phi|, and at the nodes beside the front the subcell fix
        of Russo & Smereka (JCP 163, 2000), which holds the front where phi0 puts it. The
        level set stays a distance to the front, so that the strain of the wake does not
        steepen or flatten it (|grad phi| spread from 0.1 to 2.8 without, and the front's
        position with it)."""
        for k, m in ti.ndrange(self.n_active[None], self.tile_volume):
            I, inside = self.active_node(k, m)
            if not inside:
                continue
            J = self.padded(I)
            p0 = phi0[J]
            val = src[J]
            if self.blocked[I] == 0 and ti.abs(p0) < cap:
                beside = 0
                g0 = 0.0
                g = 0.0
                for d in ti.static(range(self.dim)):
                    ih = self.inv_spacing[d]
                    m0 = self.neighbour(phi0, I, d, -1)
                    q0 = self.neighbour(phi0, I, d, 1)
                    if m0 * p0 < 0.0 or q0 * p0 < 0.0:
                        beside = 1
                    s0 = ti.max(ti.max(ti.abs(q0 - m0) * 0.5, ti.abs(q0 - p0)),
                                ti.abs(p0 - m0)) * ih
                    g0 += s0 * s0
                    a = (val - self.neighbour(src, I, d, -1)) * ih
                    b = (self.neighbour(src, I, d, 1) - val) * ih
                    if p0 > 0.0:
                        g += ti.max(ti.max(a, 0.0) ** 2, ti.min(b, 0.0) ** 2)
                    else:
                        g += ti.max(ti.min(a, 0.0) ** 2, ti.max(b, 0.0) ** 2)
                sgn = 1.0 if p0 > 0.0 else -1.0
                if beside:
                    dist = p0 / ti.max(ti.sqrt(g0), 1e-6)  # the front's distance from phi0
                    val = val - dtau * self.inv_spacing[0] * (sgn * ti.abs(val) - dist)
                else:
                    val = val - dtau * sgn * (ti.sqrt(g) - 1.0)
                val = ti.min(ti.max(val, -cap), cap)
            dst[J] = val

    # ---- narrow band (forward) -------------------------------------------------------
    @ti.kernel
    def mark_front(self):
        """near = 1 at the nodes where phi changes sign to an axis neighbour (the front)."""
        for I in ti.grouped(self.near):
            inside = ti.cast(self.phi[self.padded(I)] <= 0.0, ti.i32)
            hit = 0
            for d in ti.static(range(self.dim)):
                e = ti.Vector.unit(self.dim, d, ti.i32)
                for k in ti.static((-1, 1)):
                    K = I + k * e
                    if ti.static(self.periodic[d]) or (K[d] >= 0 and K[d] < self.shape[d]):
                        if ti.cast(self.phi[self.padded(K)] <= 0.0, ti.i32) != inside:
                            hit = 1
            self.near[I] = ti.cast(hit, ti.u8)

    @ti.kernel
    def dilate(self, src: ti.template(), dst: ti.template(), d: ti.template(),
               reach: ti.template()):
        """dst = max of src over +-reach nodes along axis d (a periodic span wraps)."""
        for I in ti.grouped(src):
            m = 0
            for k in ti.static(range(-reach, reach + 1)):
                K = I
                K[d] = I[d] + k
                if ti.static(self.periodic[d]):
                    K[d] = (K[d] + self.shape[d]) % self.shape[d]
                if K[d] >= 0 and K[d] < self.shape[d]:
                    m = ti.max(m, ti.cast(src[K], ti.i32))
            dst[I] = ti.cast(m, ti.u8)

    @ti.kernel
    def flatten_far(self, cap: ti.f32):
        """Inside the reached set and beyond the band, phi (and both stages) -> -cap.

        The zero level set moves by a geometric law (H is homogeneous of degree 1 in
        grad phi), so values far from it do not change where it goes; flat they are a
        plateau the tiles skip. Left alone they are not: inside a set the flow stretches,
        phi flattens to about -0.1 D and every node of it would be updated every step.
        Outside the set phi is kept: a positive dip there is a filament thinner than the
        grid that may still widen into a reached set (flattening it made T* late by up to
        4 D/U on 5% of the default 2D wake's nodes)."""
        for I in ti.grouped(self.near):
            J = self.padded(I)
            if self.near[I] == 0 and self.phi[J] <= 0.0:
                self.phi[J] = -cap
                self.stage_a[J] = -cap
                self.stage_b[J] = -cap
