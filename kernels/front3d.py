"""The reached set's front in 3D as a surface of Pontryagin extremals, and its first arrivals
at the targets (taichinav.limit.front3d keeps the surface resolved).

As in 2D (kernels.front), every point of the front's surface carries its outward normal as
the costate p and obeys x' = v(x, t) + eta * sgn(p), p' = -(dv/dx)^T p (RK4, sgn smoothed
over a share delta of |p|): every control lies inside the bounds, so every point is a place
a swimmer can be. A step that would end in the body is taken again sliding on the wall: the
control that goes furthest along p while holding the swimmer on the wall (n . (v + u) = 0),
the best vertex of the polygon the wall's plane cuts from the box of controls. The host
keeps the surface a triangle mesh with edges at most `spacing` long; `sweep` visits each
step's triangles against the targets in their cubic bins (CSR lists): a target is reached
when a triangle first comes within the success radius of it, the time interpolated in the
step from the distances at its two ends.
"""

import taichi as ti

INF = 1e30
MAX_BINS = 1 << 22


@ti.func
def control(p, eta, delta: ti.f32):
    """eta * sgn(p), smoothed where |p_i| < delta |p|."""
    norm = ti.sqrt(p.dot(p)) + 1e-20
    u = ti.Vector([0.0, 0.0, 0.0], ti.f32)
    for d in ti.static(range(3)):
        u[d] = eta[d] * ti.min(ti.max(p[d] / (delta * norm), -1.0), 1.0)
    return u


@ti.func
def slide_control(p, eta, n, v):
    """The control inside the box |u_i| <= eta_i that maximises p . u while holding the
    swimmer on a wall of outward normal n (n . (v + u) = 0): the best of the vertices of
    the polygon that plane cuts from the box (each on one of the box's 12 edges). Where no
    control holds it there, the one that pushes off the wall hardest."""
    c = -n.dot(v)
    best = ti.Vector([0.0, 0.0, 0.0], ti.f32)
    for d in ti.static(range(3)):
        best[d] = ti.select(n[d] >= 0.0, eta[d], -eta[d])
    best_val = -1e30
    for a in ti.static(range(3)):  # the edge's free axis
        o1, o2 = (a + 1) % 3, (a + 2) % 3
        if ti.abs(n[a]) > 1e-6:
            for corner in ti.static(range(4)):
                q = ti.Vector([0.0, 0.0, 0.0], ti.f32)
                q[o1] = eta[o1] * (1.0 if corner & 1 else -1.0)
                q[o2] = eta[o2] * (1.0 if corner & 2 else -1.0)
                q[a] = (c - n[o1] * q[o1] - n[o2] * q[o2]) / n[a]
                if ti.abs(q[a]) <= eta[a] * 1.0001 and p.dot(q) > best_val:
                    best_val = p.dot(q)
                    best = q
    return best


@ti.func
def tri_distance(q, a, b, c) -> ti.f32:
    """The distance from q to the triangle (a, b, c): its closest point by the triangle's
    Voronoi regions (vertices, edges, face; Ericson, Real-Time Collision Detection, 5.1.5)."""
    ab, ac, ap = b - a, c - a, q - a
    d1, d2 = ab.dot(ap), ac.dot(ap)
    bp = q - b
    d3, d4 = ab.dot(bp), ac.dot(bp)
    cp = q - c
    d5, d6 = ab.dot(cp), ac.dot(cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    near = a
    if d1 <= 0.0 and d2 <= 0.0:
        near = a
    elif d3 >= 0.0 and d4 <= d3:
        near = b
    elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        near = a + (d1 / ti.max(d1 - d3, 1e-30)) * ab
    elif d6 >= 0.0 and d5 <= d6:
        near = c
    elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        near = a + (d2 / ti.max(d2 - d6, 1e-30)) * ac
    elif va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        near = b + ((d4 - d3) / ti.max((d4 - d3) + (d5 - d6), 1e-30)) * (c - b)
    else:
        den = 1.0 / ti.max(va + vb + vc, 1e-30)
        near = a + ab * (vb * den) + ac * (vc * den)
    e = q - near
    return ti.sqrt(e.dot(e))


@ti.data_oriented
class Front3DKernels:
    """The 3D front's kernels on one 3D GridField, for up to `capacity` targets (data: one
    compile serves every target set up to it)."""

    def __init__(self, field, capacity: int):
        assert field.dim == 3, "the 3D front needs a 3D field"
        self.field = field
        self.capacity = max(int(capacity), 1)
        self.target = ti.Vector.field(3, ti.f32, self.capacity)
        self.arrival = ti.field(ti.f32, self.capacity)  # D/U after release; INF: not yet
        self.hit = ti.field(ti.i32, self.capacity)  # the triangle that reached it first
        self.counted = ti.field(ti.i32, self.capacity)  # 1 once its arrival is in n_new
        self.n_new = ti.field(ti.i32, ())
        self.bin_origin = ti.Vector.field(3, ti.f32, ())
        self.bin_size = ti.field(ti.f32, ())
        self.bins = ti.Vector.field(3, ti.i32, ())
        self.bin_start = ti.field(ti.i32, MAX_BINS + 1)
        self.bin_items = ti.field(ti.i32, self.capacity)

    # ---- the extremals --------------------------------------------------------------
    @ti.func
    def _rhs(self, x, p, t: ti.f32, eta, delta: ti.f32, wall):
        """(x', p', flag); with a wall normal (wall != 0) the sliding control."""
        v, gx, gy, gz, flag = self.field.sample_gradient3(self.field.wrap(x), t)
        dp = -ti.Vector([gx.dot(p), gy.dot(p), gz.dot(p)], ti.f32)
        u = control(p, eta, delta)
        if wall.dot(wall) > 0.0:
            u = slide_control(p, eta, wall, v)
        return v + u, dp, flag

    @ti.func
    def _rk4(self, x0, p0, t: ti.f32, dt: ti.f32, eta, delta: ti.f32, wall):
        kx = ti.Vector([0.0, 0.0, 0.0], ti.f32)
        kp = ti.Vector([0.0, 0.0, 0.0], ti.f32)
        sx = ti.Vector([0.0, 0.0, 0.0], ti.f32)
        sp = ti.Vector([0.0, 0.0, 0.0], ti.f32)
        flag = 0
        for stage in range(4):  # one loop: the stages compile once
            c = ti.select(stage == 0, 0.0, ti.select(stage == 3, 1.0, 0.5))
            kx, kp, f = self._rhs(x0 + c * dt * kx, p0 + c * dt * kp, t + c * dt, eta, delta,
                                  wall)
            w = ti.select(stage == 0 or stage == 3, 1.0, 2.0)
            sx += w * kx
            sp += w * kp
            flag = ti.max(flag, f)
        x1 = x0 + (dt / 6.0) * sx
        p1 = p0 + (dt / 6.0) * sp
        p1 = p1 / (ti.sqrt(p1.dot(p1)) + 1e-20)  # only its direction matters
        _base, _frac, out = self.field.cell(self.field.wrap(x1))
        return x1, p1, ti.max(flag, out)

    @ti.func
    def _in_body(self, x) -> ti.i32:
        return self.field.in_body(self.field.wrap(x))

    @ti.func
    def _wall_normal(self, x):
        """Unit normal out of the body at x (the wall distance's gradient); 0 where flat."""
        n = ti.Vector([0.0, 0.0, 0.0], ti.f32)
        for d in ti.static(range(3)):
            e = ti.Vector([0.0, 0.0, 0.0], ti.f32)
            e[d] = self.field.spacing[d]
            n[d] = (self.field.wall_distance(self.field.wrap(x + e))
                    - self.field.wall_distance(self.field.wrap(x - e)))
        norm = ti.sqrt(n.dot(n))
        out = ti.Vector([0.0, 0.0, 0.0], ti.f32)
        if norm > 1e-6:
            out = n / norm
        return out

    @ti.func
    def _step(self, x0, p0, t: ti.f32, dt: ti.f32, eta, delta: ti.f32):
        """One step: (x1, p1, dies). A free step that would end in the body is taken again
        sliding on the wall, and a slid step that cuts into the curved wall is pushed back
        out along its normal; a point that leaves the field, or ends in the body all the
        same, dies (dies = 1) and keeps its state."""
        zero = ti.Vector([0.0, 0.0, 0.0], ti.f32)
        x1, p1, flag = self._rk4(x0, p0, t, dt, eta, delta, zero)
        if ti.static(self.field.has_body):
            if flag == 0 and self._in_body(x1) != 0:
                wall = self._wall_normal(x0)
                if wall.dot(wall) > 0.0:
                    x1, p1, flag = self._rk4(x0, p0, t, dt, eta, delta, wall)
                    for _push in range(8):  # the wall curves away under a chord: back out
                        if self._in_body(x1) != 0:
                            x1 = x1 + 0.125 * self.field.spacing[0] * wall
        dies = 0
        if flag != 0 or self._in_body(x1) != 0:
            dies = 1
            x1, p1 = x0, p0
        return x1, p1, dies

    # ---- the targets ----------------------------------------------------------------
    @ti.kernel
    def advance(self, x: ti.types.ndarray(), p: ti.types.ndarray(),
                alive: ti.types.ndarray(), n: ti.i32, m: ti.i32, t: ti.f32, dt: ti.f32,
                eta0: ti.f32, eta1: ti.f32, eta2: ti.f32, delta: ti.f32):
        """m RK4 steps of the live vertices 0..n-1 from wake time t, kept along the way: x
        (n, m + 1, 3) holds each one's position at the steps' starts and the end, [:, 0]
        given; p (n, 3) its costate, in place. alive (n,): m + 1 for a vertex alive at the
        end, else the step count it survived (a vertex whose step leaves the field or ends
        in the body dies and keeps its last state); 0 on entry: dead already."""
        eta = ti.Vector([eta0, eta1, eta2], ti.f32)
        for i in range(n):
            xi = ti.Vector([x[i, 0, 0], x[i, 0, 1], x[i, 0, 2]], ti.f32)
            pi = ti.Vector([p[i, 0], p[i, 1], p[i, 2]], ti.f32)
            live = ti.select(alive[i] != 0, 1, 0)
            survived = 0
            for k in range(m):
                if live != 0:
                    x1, p1, dies = self._step(xi, pi, t + k * dt, dt, eta, delta)
                    if dies != 0:
                        live = 0
                    else:
                        xi, pi = x1, p1
                        survived = k + 1
                for d in ti.static(range(3)):
                    x[i, k + 1, d] = xi[d]
            for d in ti.static(range(3)):
                p[i, d] = pi[d]
            alive[i] = ti.select(live != 0, m + 1, survived)

    @ti.kernel
    def sweep(self, x: ti.types.ndarray(), tris: ti.types.ndarray(),
              alive: ti.types.ndarray(), n_tris: ti.i32, m: ti.i32, t0: ti.f32, dt: ti.f32,
              radius: ti.f32):
        """Sweep each triangle (n_tris, 3) of the vertices' steps x (n, m + 1, 3) past the
        targets: a target is reached in step k when the triangle at its end first comes
        within `radius` of it (the time interpolated in the step from the distances at its
        two ends; t0: the round's start after release). A triangle counts in a step only
        while its three vertices live (alive: advance's counts)."""
        for f in range(n_tris):
            va, vb, vc = tris[f, 0], tris[f, 1], tris[f, 2]
            steps = ti.min(ti.min(alive[va], alive[vb]), alive[vc])
            steps = ti.min(steps, m)
            if steps > 0:
                lo = ti.Vector([1e30, 1e30, 1e30], ti.f32)
                hi = -lo
                for k in range(steps + 1):
                    for c in ti.static(range(3)):
                        q = ti.Vector([x[tris[f, c], k, 0], x[tris[f, c], k, 1],
                                       x[tris[f, c], k, 2]], ti.f32)
                        lo = ti.min(lo, q)
                        hi = ti.max(hi, q)
                images = 1
                if ti.static(self.field.span_periodic):
                    images = 3
                for im in range(images):
                    shift = ti.Vector([0.0, 0.0, 0.0], ti.f32)
                    if ti.static(self.field.span_periodic):
                        z0, span = self.field.origin[2], self.field.span
                        shift[2] = -ti.floor((lo[2] - z0) / span) * span + (im - 1) * span
                    self._visit(x, tris, f, steps, lo + shift, hi + shift, shift, t0, dt,
                                radius)

    @ti.func
    def _visit(self, x: ti.template(), tris: ti.template(), f: ti.i32, steps: ti.i32, lo, hi,
               shift, t0: ti.f32, dt: ti.f32, radius: ti.f32):
        """The targets in the bins that triangle f's box over the round (lo, hi, shifted)
        meets, each against its steps."""
        i_lo = ti.Vector([0, 0, 0], ti.i32)
        i_hi = ti.Vector([0, 0, 0], ti.i32)
        empty = 0
        for d in ti.static(range(3)):
            s_lo = (lo[d] - radius - self.bin_origin[None][d]) / self.bin_size[None]
            s_hi = (hi[d] + radius - self.bin_origin[None][d]) / self.bin_size[None]
            i_lo[d] = ti.max(ti.cast(ti.floor(s_lo), ti.i32), 0)
            i_hi[d] = ti.min(ti.cast(ti.floor(s_hi), ti.i32), self.bins[None][d] - 1)
            if s_hi < 0.0 or i_lo[d] > i_hi[d]:
                empty = 1
        if empty == 0:
            for bi in range(i_lo[0], i_hi[0] + 1):
                for bj in range(i_lo[1], i_hi[1] + 1):
                    for bk in range(i_lo[2], i_hi[2] + 1):
                        cell = (bi * self.bins[None][1] + bj) * self.bins[None][2] + bk
                        for s in range(self.bin_start[cell], self.bin_start[cell + 1]):
                            item = self.bin_items[s]
                            if self.arrival[item] >= t0:
                                self._steps(x, tris, f, steps, shift, item, t0, dt, radius)

    @ti.func
    def _corners(self, x: ti.template(), tris: ti.template(), f: ti.i32, k: ti.i32, shift):
        a = ti.Vector([x[tris[f, 0], k, 0], x[tris[f, 0], k, 1], x[tris[f, 0], k, 2]],
                      ti.f32)
        b = ti.Vector([x[tris[f, 1], k, 0], x[tris[f, 1], k, 1], x[tris[f, 1], k, 2]],
                      ti.f32)
        c = ti.Vector([x[tris[f, 2], k, 0], x[tris[f, 2], k, 1], x[tris[f, 2], k, 2]],
                      ti.f32)
        return a + shift, b + shift, c + shift

    @ti.func
    def _steps(self, x: ti.template(), tris: ti.template(), f: ti.i32, steps: ti.i32, shift,
               item: ti.i32, t0: ti.f32, dt: ti.f32, radius: ti.f32):
        q = self.target[item]
        a0, b0, c0 = self._corners(x, tris, f, 0, shift)
        d0 = tri_distance(q, a0, b0, c0)
        for k in range(steps):
            a1, b1, c1 = self._corners(x, tris, f, k + 1, shift)
            d1 = tri_distance(q, a1, b1, c1)
            tk = t0 + k * dt
            if d1 <= radius and self.arrival[item] >= tk:
                frac = 0.0
                if d0 > radius:
                    frac = (d0 - radius) / ti.max(d0 - d1, 1e-12)
                frac = ti.min(ti.max(frac, 0.0), 1.0)
                tc = tk + frac * dt
                if tc < self.arrival[item]:
                    # atomic_min's returned value is not used (Vulkan loses float updates
                    # with it); the triangle is a hint, racy
                    ti.atomic_min(self.arrival[item], tc)
                    self.hit[item] = f
                    if self.counted[item] == 0:
                        self.counted[item] = 1
                        ti.atomic_add(self.n_new[None], 1)
            d0 = d1

    @ti.kernel
    def clear(self, n: ti.i32):
        for i in range(n):
            self.arrival[i] = INF
            self.hit[i] = -1
            self.counted[i] = 0
        self.n_new[None] = 0
