"""The reached set's front as a curve of Pontryagin extremals (2D), on the swimmers' field.

For x' = v(x, t) + u with |u_i| <= eta_i, every boundary point of the set reached at time t is
the end of an extremal: the state and its costate p (the front's outward normal) obey

    x' = v(x, t) + eta * sgn(p),    p' = -(dv/dx)^T p,

integrated here by RK4 with the control evaluated at every stage. sgn is smoothed over a
share `delta` of |p| (an axis whose normal component is that small is the flat side of the
box of controls: a singular arc, where any control along it is optimal); every control stays
inside the bounds, so a point of the front is always a place a swimmer can be.

The host (taichinav.limit.front) orders the points along the curve, inserts and drops them;
these kernels advance them; kernels.front_targets sweeps each segment's motion over a step
past the targets.
"""

import taichi as ti

from .front_births import FrontBirths

WALL_OFFSET = 0.0  # D: the front's wall by default, the plant's own (wall distance 0)


@ti.func
def control(p, eta, delta: ti.f32):
    """eta * sgn(p), smoothed where |p_i| < delta |p|."""
    norm = ti.sqrt(p.dot(p)) + 1e-20
    u = ti.Vector([0.0, 0.0], ti.f32)
    for d in ti.static(range(2)):
        u[d] = eta[d] * ti.min(ti.max(p[d] / (delta * norm), -1.0), 1.0)
    return u


@ti.func
def slide_control(eta, n, side: ti.f32, v):
    """The control that slides fastest along a wall of outward normal n, the way side * t
    (t = n turned a quarter) points, without moving off or into it (n . (v + u) = 0), within
    the box |u_i| <= eta_i: an end of the box's chord on that line. Where no control holds
    the swimmer on the wall, the one that keeps it off it best (it then leaves the wall, or
    dies against it)."""
    tang = side * ti.Vector([-n[1], n[0]], ti.f32)
    c = -n.dot(v)  # n . u = c
    best = eta * ti.Vector([ti.select(n[0] >= 0.0, 1.0, -1.0),
                            ti.select(n[1] >= 0.0, 1.0, -1.0)], ti.f32)
    best_val = -1e30
    for d in ti.static(range(2)):
        o = 1 - d
        for sgn in ti.static((-1.0, 1.0)):
            if ti.abs(n[o]) > 1e-6:
                q = ti.Vector([0.0, 0.0], ti.f32)
                q[d] = sgn * eta[d]
                q[o] = (c - n[d] * q[d]) / n[o]
                if ti.abs(q[o]) <= eta[o] * 1.0001 and tang.dot(q) > best_val:
                    best_val = tang.dot(q)
                    best = q
    return best


@ti.func
def wall_held(eta, n, v) -> ti.i32:
    """1 where some control inside the bounds cancels the flow's component along the wall
    normal n (the swimmer can stay on the wall), 0 where the flow carries it off or in."""
    return ti.select(ti.abs(n.dot(v)) <= eta[0] * ti.abs(n[0]) + eta[1] * ti.abs(n[1]),
                     1, 0)


@ti.data_oriented
class FrontKernels(FrontBirths):
    """The front's kernels on a 2D GridField: its points advanced and slid along the wall;
    the points born between them (emitted from the wall, bisected at the field's edge) in
    front_births; the targets in front_targets."""

    def __init__(self, field):
        assert field.dim == 2, "the front solver is 2D"
        self.field = field
        # the wall distance the front's wall lies at (data, not compiled in: the wall check
        # and bench/hj.py --wall move it out or in)
        self.wall_offset = ti.field(ti.f32, shape=())
        self.wall_offset[None] = WALL_OFFSET

    @ti.func
    def _rhs(self, x, p, t: ti.f32, eta, delta: ti.f32, wall, side: ti.f32):
        """(x', p', flag) of the extremal ODE; dv/dx that of the field's own bilinear
        interpolant (one cell's nodes: sample_gradient). With a wall normal (wall != 0, out
        of the body), the control is the best one that does not swim into the wall
        (wall_control): the swimmer slides along it."""
        v, dvx, dvy, flag = self.field.sample_gradient(x, t)
        dp = -ti.Vector([dvx.dot(p), dvy.dot(p)], ti.f32)
        u = control(p, eta, delta)
        if side != 0.0:
            u = slide_control(eta, wall, side, v)
        return v + u, dp, flag

    @ti.func
    def distance(self, x) -> ti.f32:
        """How far x lies outside the front's wall (D): the body's interpolated wall
        distance less wall_offset (the swimmers' plant ends a swimmer where the distance
        itself is negative)."""
        return self.field.wall_distance(x) - self.wall_offset[None]

    @ti.func
    def in_body(self, x) -> ti.i32:
        """1 inside the front's wall, which at offset 0 is the plant's (GridField.in_body):
        a smooth wall, along which a point can slide."""
        hit = 0
        if ti.static(self.field.has_body):
            if self.in_body_box(x) != 0 and self.distance(x) < 0.0:
                hit = 1
        return hit

    @ti.func
    def onto_wall(self, x, fallback):
        """x moved along the wall normal onto the wall (a thousandth of a grid step outside
        it, by bisection within two grid steps either side, where wall_normal sees the
        wall); x itself where no wall lies that near."""
        n = self.wall_normal(x)
        if n.dot(n) == 0.0:
            n = fallback
        step = 2.0 * self.field.spacing[0]
        lo, hi = -step, step  # inside at lo, outside at hi
        out = x
        if self.distance(x + lo * n) < 0.0 and self.distance(x + hi * n) >= 0.0:
            for _ in range(16):
                mid = 0.5 * (lo + hi)
                if self.distance(x + mid * n) < 0.0:
                    lo = mid
                else:
                    hi = mid
            # a thousandth of a step outside: on the contour itself a GPU's rounding can
            # test the point as inside (lavapipe did) and push it an eighth of a step off
            out = x + (hi + 1e-3 * self.field.spacing[0]) * n
        return out

    @ti.func
    def wall_normal(self, x):
        """Unit normal out of the body at x (up the wall distance's gradient) within two
        grid steps of the wall; 0 farther off (a sliding point carried there is free)."""
        n = ti.Vector([0.0, 0.0], ti.f32)
        if ti.static(self.field.has_body):
            if self.in_body_box(x) != 0 and ti.abs(self.distance(x)) <= 2.0 * self.field.spacing[0]:
                for d in ti.static(range(2)):
                    e = ti.Vector([0.0, 0.0], ti.f32)
                    e[d] = self.field.spacing[d]
                    n[d] = self.distance(x + e) - self.distance(x - e)
                norm = ti.sqrt(n.dot(n))
                if norm > 1e-6:
                    n = n / norm
                else:
                    n = ti.Vector([0.0, 0.0], ti.f32)
        return n

    @ti.func
    def in_body_box(self, x) -> ti.i32:
        """1 within two grid steps of the body's x-y box."""
        inside = 1
        for d in ti.static(range(2)):
            if (x[d] < self.field.body_box[d][0] - 2.0 * self.field.spacing[d]
                    or x[d] > self.field.body_box[d][1] + 2.0 * self.field.spacing[d]):
                inside = 0
        return inside

    @ti.func
    def _rk4(self, x0, p0, t: ti.f32, dt: ti.f32, eta, delta: ti.f32, wall, side: ti.f32):
        """One classical RK4 step of the extremal ODE; the stages are one loop (compiled
        once)."""
        kx = ti.Vector([0.0, 0.0], ti.f32)
        kp = ti.Vector([0.0, 0.0], ti.f32)
        sx = ti.Vector([0.0, 0.0], ti.f32)
        sp = ti.Vector([0.0, 0.0], ti.f32)
        flag = 0
        for stage in range(4):
            c = ti.select(stage == 0, 0.0, ti.select(stage == 3, 1.0, 0.5))
            kx, kp, f = self._rhs(x0 + c * dt * kx, p0 + c * dt * kp, t + c * dt, eta, delta,
                                  wall, side)
            w = ti.select(stage == 0 or stage == 3, 1.0, 2.0)
            sx += w * kx
            sp += w * kp
            flag = ti.max(flag, f)
        x1 = x0 + (dt / 6.0) * sx
        p1 = p0 + (dt / 6.0) * sp
        p1 = p1 / (ti.sqrt(p1.dot(p1)) + 1e-20)  # only its direction matters
        _, _, fs = self.field.cell(x1)
        return x1, p1, ti.max(flag, fs)

    @ti.func
    def _step(self, x0, p0, side: ti.f32, t: ti.f32, dt: ti.f32, eta, delta: ti.f32):
        """One step of a point at (x0, p0) sliding on `side` (0 free): (x1, p1, side, dies).
        A free point follows its extremal; one whose step would end in the body attaches to
        the wall instead (side +-1, the way along the wall it was heading) and from then on
        slides along it at the best speed the bounds allow (slide_control): the front's
        corner on a wall, from which the refinement emits the free extremals that leave it
        (departure). A point that leaves the field, or ends in the body all the same, dies
        (dies = 1) and keeps its state."""
        zero = ti.Vector([0.0, 0.0], ti.f32)
        was = side
        v0, flag0 = self.field.sample(x0, t)
        x1, p1, flag = x0, p0, flag0 * 0
        # at most two tries, one RK4 in the code (compiled once): a free step that would end
        # in the body is taken again, sliding
        again = 1
        for attempt in range(2):
            if again != 0:
                again = 0
                wall = zero
                if side != 0.0:
                    wall = self.wall_normal(x0)
                    if wall.dot(wall) == 0.0:  # carried off the wall: free again
                        side = 0.0
                x1, p1, flag = self._rk4(x0, p0, t, dt, eta, delta, wall, side)
                if side == 0.0:
                    if attempt == 0 and flag == 0 and self.in_body(x1) != 0:
                        wall = self.wall_normal(x0)
                        if wall.dot(wall) > 0.0:  # attach, the way it was heading
                            tang = ti.Vector([-wall[1], wall[0]], ti.f32)
                            side = ti.select(tang.dot(v0 + control(p0, eta, delta)) >= 0.0,
                                             1.0, -1.0)
                            again = 1
                else:
                    if was != 0.0 and wall_held(eta, wall, v0) != 0:
                        # sliding since the step's start, and the bounds hold it on the
                        # wall: a step along the wall's tangent leaves a curved wall (or
                        # cuts into it) by its sagitta, so put it back on the wall, where
                        # it sees the wall's own (slowest) flow at every resolution
                        # instead of drifting out into faster flow
                        x1 = self.onto_wall(x1, wall)
                    for _push in range(8):  # the wall curves away under a chord: back out
                        if self.in_body(x1) != 0:
                            x1 = x1 + 0.125 * self.field.spacing[0] * wall
        dies = 0
        if flag != 0 or self.in_body(x1) != 0:
            dies = 1
            x1, p1 = x0, p0
        return x1, p1, side, dies

    @ti.func
    def _departure(self, x, side: ti.f32, t: ti.f32, eta, delta: ti.f32):
        """The costate of the free extremal that leaves the wall at x, sliding on `side`:
        the one whose control is the sliding control (the costate is continuous where a
        path leaves a wall: its component along the box's unsaturated axis is 0, to within
        the smoothing). 0 where no wall is near."""
        c = ti.Vector([0.0, 0.0], ti.f32)
        wall = self.wall_normal(x)
        if wall.dot(wall) > 0.0:
            v, _ = self.field.sample(x, t)
            u = slide_control(eta, wall, side, v)
            for d in ti.static(range(2)):
                c[d] = ti.select(ti.abs(u[d]) >= eta[d] * 0.9999,
                                 ti.select(u[d] > 0.0, 1.0, -1.0), delta * u[d] / eta[d])
            c = c / (ti.sqrt(c.dot(c)) + 1e-20)
        return c

    @ti.kernel
    def in_body_at(self, q: ti.types.ndarray(), out: ti.types.ndarray(), n: ti.i32):
        """out[i] = in_body(q[i]): the wall the front slides on, for the host's pruning."""
        for i in range(n):
            out[i] = self.in_body(ti.Vector([q[i, 0], q[i, 1]], ti.f32))

    @ti.kernel
    def advance(self, x: ti.types.ndarray(), p: ti.types.ndarray(),
                alive: ti.types.ndarray(), slide: ti.types.ndarray(),
                sides: ti.types.ndarray(), q: ti.types.ndarray(), n: ti.i32, m: ti.i32,
                t: ti.f32, dt: ti.f32, eta0: ti.f32, eta1: ti.f32, delta: ti.f32):
        """m RK4 steps (dt < 0: backward) of points 0..n-1 from wake time t, kept along the
        way: x, p (n, m + 1, 2) hold each point's state at the steps' starts and the end,
        [:, 0] given; sides (n, m + 1) the wall each slides on then (slide: at the end). A
        point whose step leaves the field or ends in the body dies (alive = 0) and keeps
        its last state to the end. q (n, 2): at the end, the costate of the extremal
        leaving the wall at each point sliding on it (departure), 0 elsewhere."""
        eta = ti.Vector([eta0, eta1], ti.f32)
        for i in range(n):
            xi = ti.Vector([x[i, 0, 0], x[i, 0, 1]], ti.f32)
            pi = ti.Vector([p[i, 0, 0], p[i, 0, 1]], ti.f32)
            side = ti.cast(slide[i], ti.f32)
            sides[i, 0] = slide[i]
            live = 1
            for k in range(m):
                if live != 0:
                    x1, p1, side1, dies = self._step(xi, pi, side, t + k * dt, dt, eta,
                                                     delta)
                    side = side1
                    if dies != 0:
                        live = 0
                    else:
                        xi, pi = x1, p1
                for d in ti.static(range(2)):
                    x[i, k + 1, d] = xi[d]
                    p[i, k + 1, d] = pi[d]
                sides[i, k + 1] = ti.select(live != 0, ti.cast(side, ti.i32), 0)
            alive[i] = live
            slide[i] = ti.cast(side, ti.i32)
            c = ti.Vector([0.0, 0.0], ti.f32)
            if live != 0 and side != 0.0:
                c = self._departure(xi, side, t + m * dt, eta, delta)
            q[i, 0] = c[0]
            q[i, 1] = c[1]
