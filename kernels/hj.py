"""Hamilton-Jacobi level sets of the time-optimal swimmer, on the field the swimmers sample.

Swimmer x' = v(x, t) + u with |u_i| <= eta_i. Two problems, one scheme:

* forward, from a start: a level set phi of the set reached at time t,
      phi_t + sum_i h_i(d_i phi) = 0,   h_i(p) = v_i p + eta_i |p|,
  and the first time each node's phi drops to 0 is its arrival time;
* backward, to a target: the time to go tau(x, s) = W(x, s) - s of a swimmer leaving x at
  time s, marched in sigma = s_end - s,
      tau_sigma + sum_i h_i(d_i tau) - 1 = 0,   h_i(p) = -v_i p + eta_i |p|,
  with tau = 0 on the target disk and tau capped at the time allowed (a cap that is itself a
  value function: min(arrival time, T_max)).

Both Hamiltonians are separable and convex in each p_i, so the exact Godunov flux of each term
is a closed form (no tuned Lax-Friedrichs dissipation); d_i^-/d_i^+ come from fifth-order
HJ-WENO (Jiang & Peng 2000) or first-order differences, time from TVD Runge-Kutta 3.

Ghost layers outside the field and the body's nodes hold a constant "never reached" value:
a path through the body or out of the field does not count, as for the swimmers (who stop
there). A periodic span wraps.
"""

import taichi as ti

from .chunked import Chunked
from .hj_flux import godunov, weno5
from .hj_tiles import HALO, TILE, ActiveTiles, offsets
from .hj_upkeep import ForwardUpkeep

GHOST = 3  # ghost layers for the 7-point WENO stencil

WENO5 = 0
UPWIND1 = 1
SCHEMES = {"weno5": WENO5, "upwind1": UPWIND1}


@ti.data_oriented
class LevelSet(ActiveTiles, ForwardUpkeep):
    """One HJ grid on a GridField: the value arrays and the kernels of both problems.

    Compile-time: the grid (shape, origin, spacing, periodic span), the scheme, the bounds
    and the direction (forward or backward). The start, the target, times and the cap are
    kernel arguments, so one LevelSet serves every start or target on its grid.

    Fields
    ------
    phi, stage_a, stage_b : padded (n_i + 2 GHOST per non-periodic axis) f32: the value (the
        forward level set, D, or the backward time to go, D/U) and two Runge-Kutta stages
    blocked : (shape) u8, 1 on the body's nodes (the swimmers' own body test)
    arrival : (shape) f32, forward: first time phi <= 0 (D/U after release; inf: never)
    slices : (n_slices, shape) f32 (a kernels.chunked.Chunked), backward: saved tau at the
        saved departure times
    tile_state, active : per tile of TILE nodes a side (a periodic axis is one tile): 1 if
        every node is at +cap, 2 at -cap, 0 else; active 0 where the tile and every tile
        within HALO nodes are uniform at the same value, so a whole step leaves it as it is
        (the plateaus, which are most of the grid, are then not even read)
    """

    def __init__(self, field, shape, origin, spacing, bounds, backward=False,
                 scheme="weno5", n_slices=1, on_field_nodes=True):
        self.field = field
        # on the field's own nodes the velocity is read there; a finer grid samples it as the
        # swimmers do (bi/trilinear in space)
        self.on_field_nodes = bool(on_field_nodes)
        self.dim = len(shape)
        assert self.dim == field.dim
        self.shape = tuple(int(n) for n in shape)
        self.origin = tuple(float(o) for o in origin)
        self.spacing = tuple(float(h) for h in spacing)
        self.inv_spacing = tuple(1.0 / h for h in self.spacing)
        self.bounds = tuple(float(b) for b in bounds[: self.dim])
        self.backward = bool(backward)
        self.scheme = SCHEMES[scheme]
        self.periodic = tuple(d == 2 and field.span_periodic for d in range(self.dim))
        self.pad = tuple(0 if self.periodic[d] else GHOST for d in range(self.dim))
        padded = tuple(n + 2 * p for n, p in zip(self.shape, self.pad))
        self.phi = ti.field(ti.f32, padded)
        self.stage_a = ti.field(ti.f32, padded)
        self.stage_b = ti.field(ti.f32, padded)
        self.blocked = ti.field(ti.u8, self.shape)
        self.walls = ti.field(ti.u8, self.shape)  # mark_walls
        self.arrival = ti.field(ti.f32, self.shape)
        self.n_slices = max(int(n_slices), 1)
        self.slices = (Chunked(self.n_slices, self.shape, ti.f32, name="time to go W(x, s)")
                       if backward else None)
        self.tile = tuple(n if self.periodic[d] else TILE for d, n in enumerate(self.shape))
        self.tiles = tuple(-(-n // t) for n, t in zip(self.shape, self.tile))
        ring = tuple(0 if self.periodic[d] else -(-HALO // TILE) for d in range(self.dim))
        self.ring_offsets = offsets(ring)
        self.tile_state = ti.field(ti.u8, self.tiles)
        self.active = ti.field(ti.u8, self.tiles)
        n_tiles = 1
        for n in self.tiles:
            n_tiles *= n
        self.tile_volume = 1
        for n in self.tile:
            self.tile_volume *= n
        self.active_list = ti.Vector.field(self.dim, ti.i32, n_tiles)  # the active tiles
        self.n_active = ti.field(ti.i32, ())
        self.near = ti.field(ti.u8, self.shape)  # 1 within the band around the front
        self.near_tmp = ti.field(ti.u8, self.shape)

    # ---- geometry -------------------------------------------------------------------
    @ti.func
    def node(self, I):
        p = ti.Vector([0.0] * self.dim, ti.f32)
        for d in ti.static(range(self.dim)):
            p[d] = self.origin[d] + I[d] * self.spacing[d]
        return p

    @ti.func
    def padded(self, I):
        J = I
        for d in ti.static(range(self.dim)):
            if ti.static(self.periodic[d]):
                J[d] = (I[d] + self.shape[d]) % self.shape[d]
            else:
                J[d] = I[d] + self.pad[d]
        return J

    @ti.func
    def slopes(self, f: ti.template(), I, d: ti.template()):
        """(d^- f, d^+ f) along axis d at node I (the scheme's one-sided derivatives)."""
        pm = 0.0
        pp = 0.0
        if ti.static(self.scheme == UPWIND1):
            pm, pp = self.slopes_upwind1(f, I, d)
        elif ti.static(self.backward):
            # beside the body and the field's edges, which hold the cap (the time allowed, a
            # jump of up to 40 D/U), WENO's one-sided slopes overshoot and the Godunov flux
            # then drives tau to 0 there: spurious targets (found in the 3D wake, where 0.4%
            # of the nodes came out below any path's time). The monotone first-order slopes
            # cannot overshoot.
            if (ti.cast(self.walls[I], ti.i32) >> d) & 1:
                pm, pp = self.slopes_upwind1(f, I, d)
            else:
                pm, pp = self.slopes_weno5(f, I, d)
        else:
            pm, pp = self.slopes_weno5(f, I, d)
        return pm, pp

    @ti.func
    def slopes_upwind1(self, f: ti.template(), I, d: ti.template()):
        e = ti.Vector.unit(self.dim, d, ti.i32)
        f0 = f[self.padded(I)]
        return ((f0 - f[self.padded(I - e)]) * self.inv_spacing[d],
                (f[self.padded(I + e)] - f0) * self.inv_spacing[d])

    @ti.func
    def slopes_weno5(self, f: ti.template(), I, d: ti.template()):
        e = ti.Vector.unit(self.dim, d, ti.i32)
        ih = self.inv_spacing[d]
        g = ti.Vector([0.0] * 7, ti.f32)  # f at I - 3e .. I + 3e
        for k in ti.static(range(7)):
            g[k] = f[self.padded(I + (k - 3) * e)]
        dd = ti.Vector([0.0] * 6, ti.f32)  # dd[k] = (g[k+1] - g[k]) / h
        for k in ti.static(range(6)):
            dd[k] = (g[k + 1] - g[k]) * ih
        return (weno5(dd[0], dd[1], dd[2], dd[3], dd[4]),
                weno5(dd[5], dd[4], dd[3], dd[2], dd[1]))

    @ti.func
    def node_velocity(self, I, i0, i1, w):
        """The field's velocity at its own node I between snapshots i0 and i1 (weight w of
        i1): what field.sample returns there (its spatial weights are 0 or 1 at a node),
        without the cell search."""
        v = self.field.node(i0, I)
        if ti.static(self.field.nt > 1):
            v = v * (1.0 - w) + self.field.node(i1, I) * w
        return v

    @ti.func
    def flat(self, f: ti.template(), I, c: ti.f32) -> ti.i32:
        """1 if the whole stencil of node I holds the value c (every slope is then 0)."""
        same = 1
        reach = ti.static(1 if self.scheme == UPWIND1 else 3)
        for d in ti.static(range(self.dim)):
            e = ti.Vector.unit(self.dim, d, ti.i32)
            for k in ti.static(range(1, reach + 1)):
                if f[self.padded(I + k * e)] != c or f[self.padded(I - k * e)] != c:
                    same = 0
        return same

    @ti.func
    def rate(self, f: ti.template(), I, t: ti.f32, i0, i1, w) -> ti.f32:
        """d(value)/d(marching time) at node I, flow sampled at wake time t (snapshots i0, i1
        and weight w of i1 at t, computed once per stage)."""
        v = ti.Vector([0.0] * self.dim, ti.f32)
        if ti.static(self.on_field_nodes):
            v = self.node_velocity(I, i0, i1, w)
        else:
            v, flag = self.field.sample(self.node(I), t)
        ham = 0.0
        for d in ti.static(range(self.dim)):
            pm, pp = self.slopes(f, I, d)
            a = v[d]
            if ti.static(self.backward):
                a = -v[d]
            ham += godunov(a, self.bounds[d], pm, pp)
        r = -ham
        if ti.static(self.backward):
            r += 1.0
        return r

    # ---- set-up ---------------------------------------------------------------------
    @ti.kernel
    def mark_body(self):
        for I in ti.grouped(self.blocked):
            self.blocked[I] = ti.cast(self.field.in_body(self.node(I)), ti.u8)

    @ti.kernel
    def mark_walls(self):
        """walls: bit d set where node I's WENO stencil along axis d (3 nodes either side)
        reaches a body node or a ghost layer (the field's edge)."""
        for I in ti.grouped(self.blocked):
            bits = 0
            for d in ti.static(range(self.dim)):
                hit = 0
                for k in ti.static(range(-3, 4)):
                    K = I
                    K[d] = I[d] + k
                    if ti.static(self.periodic[d]):
                        K[d] = (K[d] + self.shape[d]) % self.shape[d]
                    if K[d] < 0 or K[d] >= self.shape[d]:
                        hit = 1
                    elif self.blocked[K] != 0:
                        hit = 1
                bits |= hit << d
            self.walls[I] = ti.cast(bits, ti.u8)

    @ti.kernel
    def init_value(self, values: ti.types.ndarray(), cap: ti.f32):
        """Forward level set from given node values (clamped to +-cap; ghosts at +cap)."""
        for I in ti.grouped(self.phi):
            self.phi[I] = cap
            self.stage_a[I] = cap
            self.stage_b[I] = cap
        for I in ti.grouped(self.blocked):
            val = ti.min(ti.max(values[I], -cap), cap)
            if self.blocked[I] != 0:
                val = cap
            self.phi[self.padded(I)] = val
            self.arrival[I] = ti.math.inf
            if val <= 0.0:
                self.arrival[I] = 0.0

    @ti.kernel
    def init_backward(self, target: ti.types.ndarray(), radius: ti.f32, cap: ti.f32):
        """tau = cap (never reached) everywhere but the target disk, where it is 0."""
        for I in ti.grouped(self.phi):
            self.phi[I] = cap
            self.stage_a[I] = cap
            self.stage_b[I] = cap
        xt = ti.Vector([0.0] * self.dim, ti.f32)
        for d in ti.static(range(self.dim)):
            xt[d] = target[d]
        for I in ti.grouped(self.blocked):
            if (self.blocked[I] == 0
                    and self.field.separation(self.node(I), xt).norm() <= radius):
                self.phi[self.padded(I)] = 0.0
                self.arrival[I] = 0.0  # marks the target's nodes
            else:
                self.arrival[I] = ti.math.inf

    @ti.kernel
    def _max_rate(self, out: ti.types.ndarray()):
        """out[0] = max over the wake's snapshots and nodes of sum_i (|v_i| + eta_i) / h_i:
        the largest |dH/dp_i| / h_i sum the scheme meets (interpolated velocities are convex
        combinations of node values, so the max over nodes bounds them too)."""
        for J in ti.grouped(ti.ndrange(self.field.nt, *self.field.grid_shape)):
            I = ti.Vector([0] * self.dim, ti.i32)
            for d in ti.static(range(self.dim)):
                I[d] = J[d + 1]
            v = self.field.node(J[0], I)
            r = 0.0
            for d in ti.static(range(self.dim)):
                r += (ti.abs(v[d]) + self.bounds[d]) * self.inv_spacing[d]
            ti.atomic_max(out[0], r)

    def max_rate(self) -> float:
        import numpy as np

        out = np.zeros(1, np.float32)
        self._max_rate(out)
        return float(out[0])

    # ---- marching -------------------------------------------------------------------
    @ti.kernel
    def stage(self, src: ti.template(), dst: ti.template(), t: ti.f32, dt: ti.f32,
              a: ti.f32, b: ti.f32, cap: ti.f32):
        """dst = a phi + b (src + dt rate(src, t)) on the active tiles' interior; body nodes
        stay at +cap, the target's nodes at 0 (backward); values are clamped to [-cap, cap]
        forward and [0, cap] backward. A tile left out holds the same plateau in phi, the
        stages and dst (commit keeps them equal), which is what this would compute there."""
        i0, i1, w, flag = self.field.time_weights(t)
        for k, m in ti.ndrange(self.n_active[None], self.tile_volume):
            I, inside = self.active_node(k, m)
            if not inside:
                continue
            J = self.padded(I)
            c = src[J]
            moves = 1
            if ti.abs(c) == cap:
                if self.flat(src, I, c):
                    moves = 0  # a plateau does not move
            step = 0.0
            if moves:
                step = dt * self.rate(src, I, t, i0, i1, w)
            val = a * self.phi[J] + b * (c + step)
            lo = -cap
            if ti.static(self.backward):
                lo = 0.0
            val = ti.min(ti.max(val, lo), cap)
            if self.blocked[I] != 0:
                val = cap
            if ti.static(self.backward):
                if self.arrival[I] == 0.0:
                    val = 0.0
            dst[J] = val

    @ti.kernel
    def commit(self, new: ti.template(), t_new: ti.f32, dt: ti.f32):
        """phi <- new (and the other stage, so that a tile going quiet holds one value in
        all three); forward: record each node's first crossing of 0 (linear in time)."""
        for k, m in ti.ndrange(self.n_active[None], self.tile_volume):
            I, inside = self.active_node(k, m)
            if not inside:
                continue
            J = self.padded(I)
            old = self.phi[J]
            cur = new[J]
            if ti.static(not self.backward):
                if cur <= 0.0 and self.arrival[I] == ti.math.inf:
                    frac = 1.0
                    if old > 0.0:
                        frac = old / (old - cur)
                    self.arrival[I] = t_new - dt + frac * dt
            self.phi[J] = cur
            self.stage_b[J] = cur

    @ti.kernel
    def copy_padded(self, src: ti.template(), dst: ti.template()):
        for I in ti.grouped(src):
            dst[I] = src[I]

    @ti.kernel
    def save_slice(self, k: ti.i32):
        for I in ti.grouped(self.blocked):
            self.slices.set(k, I, self.phi[self.padded(I)])

    @ti.kernel
    def copy_value(self, out: ti.types.ndarray()):
        for I in ti.grouped(self.blocked):
            out[I] = self.phi[self.padded(I)]

    @ti.kernel
    def count_unreached(self) -> ti.i32:
        c = 0
        for I in ti.grouped(self.blocked):
            if self.arrival[I] == ti.math.inf and self.blocked[I] == 0:
                c += 1
        return c
