"""The points a front gains inside a round (kernels.front): the extremals that leave the
wall beside a wall point, and the point nearest the field's edge on a segment whose end
leaves it. A mixin of FrontKernels: these kernels call its step (_step, _rk4, _departure,
in_body), compiled into each of them."""

import taichi as ti


class FrontBirths:
    """emit and bisect_edge, on FrontKernels' field and step."""

    @ti.kernel
    def emit(self, x: ti.types.ndarray(), p: ti.types.ndarray(),
             sides: ti.types.ndarray(), src: ti.types.ndarray(), nbr: ti.types.ndarray(),
             ex: ti.types.ndarray(), ep: ti.types.ndarray(), eside: ti.types.ndarray(),
             eq: ti.types.ndarray(), ealive: ti.types.ndarray(), n_src: ti.i32, m: ti.i32,
             t: ti.f32, dt: ti.f32, eta0: ti.f32, eta1: ti.f32, delta: ti.f32,
             spacing: ti.f32):
        """The extremals leaving the wall inside a round, as the refinement emits them at
        the rounds' ends: for each wall point src[s] of an advanced front (x, p (n, m + 1,
        2), sides (n, m + 1)) beside its free neighbour nbr[s], at each step j = 1..m-1
        that it slides through more than `spacing` from the last extremal emitted beside it
        (the neighbour at first), the free extremal that leaves the wall there (departure),
        flown with the others to the round's end. ex, ep (n_src, m - 1, m + 1, 2): the
        emitted states in order (the wall point's before j); eside the wall each slides on
        at the end and eq its departure there (as advance's q); ealive 1 for the emitted
        that survive (the host zeroes it). Paths that hug the body leave it all along, not
        once a round."""
        eta = ti.Vector([eta0, eta1], ti.f32)
        for s in range(n_src):
            i, nb = src[s], nbr[s]
            ne = 0
            for k in range(m):
                xw = ti.Vector([x[i, k, 0], x[i, k, 1]], ti.f32)
                if k >= 1 and sides[i, k] != 0 and ne < m - 1:
                    last = ti.Vector([x[nb, k, 0], x[nb, k, 1]], ti.f32)
                    if ne > 0:
                        last = ti.Vector([ex[s, ne - 1, k, 0], ex[s, ne - 1, k, 1]], ti.f32)
                    if (xw - last).norm() > spacing:
                        c = self._departure(xw, ti.cast(sides[i, k], ti.f32), t + k * dt, eta,
                                            delta)
                        if c.dot(c) > 0.0:
                            for j in range(k):
                                for d in ti.static(range(2)):
                                    ex[s, ne, j, d] = x[i, j, d]
                                    ep[s, ne, j, d] = p[i, j, d]
                            for d in ti.static(range(2)):
                                ex[s, ne, k, d] = xw[d]
                                ep[s, ne, k, d] = c[d]
                            ealive[s, ne] = 1
                            eside[s, ne] = 0
                            ne += 1
                for e in range(ne):  # every emitted extremal one step on
                    xe = ti.Vector([ex[s, e, k, 0], ex[s, e, k, 1]], ti.f32)
                    pe = ti.Vector([ep[s, e, k, 0], ep[s, e, k, 1]], ti.f32)
                    if ealive[s, e] != 0:
                        x1, p1, side1, dies = self._step(
                            xe, pe, ti.cast(eside[s, e], ti.f32), t + k * dt, dt, eta, delta)
                        eside[s, e] = ti.cast(side1, ti.i32)
                        if dies != 0:
                            ealive[s, e] = 0
                        else:
                            xe, pe = x1, p1
                    for d in ti.static(range(2)):
                        ex[s, e, k + 1, d] = xe[d]
                        ep[s, e, k + 1, d] = pe[d]
            for e in range(ne):
                c = ti.Vector([0.0, 0.0], ti.f32)
                if ealive[s, e] != 0 and eside[s, e] != 0:
                    xe = ti.Vector([ex[s, e, m, 0], ex[s, e, m, 1]], ti.f32)
                    c = self._departure(xe, ti.cast(eside[s, e], ti.f32), t + m * dt, eta,
                                        delta)
                eq[s, e, 0] = c[0]
                eq[s, e, 1] = c[1]

    @ti.func
    def _free_flight(self, x, p, t: ti.f32, dt: ti.f32, m: ti.i32, eta, delta: ti.f32,
                     out_x: ti.template(), out_p: ti.template(), row: ti.i32, write: ti.i32):
        """m free RK4 steps from (x, p) at t: 1 if every step stays in the field and out of
        the body. write != 0 keeps the states in out_x, out_p[row] (m + 1, 2)."""
        zero = ti.Vector([0.0, 0.0], ti.f32)
        ok = 1
        for k in range(m + 1):
            if write != 0:
                for d in ti.static(range(2)):
                    out_x[row, k, d] = x[d]
                    out_p[row, k, d] = p[d]
            if k < m and ok != 0:
                x1, p1, flag = self._rk4(x, p, t + k * dt, dt, eta, delta, zero, 0.0)
                if flag != 0 or self.in_body(x1) != 0:
                    ok = 0
                else:
                    x, p = x1, p1
        return ok

    @ti.kernel
    def bisect_edge(self, x: ti.types.ndarray(), p: ti.types.ndarray(),
                    live: ti.types.ndarray(), dead: ti.types.ndarray(),
                    xm: ti.types.ndarray(), pm: ti.types.ndarray(),
                    found: ti.types.ndarray(), n_pairs: ti.i32, m: ti.i32, t: ti.f32,
                    dt: ti.f32, eta0: ti.f32, eta1: ti.f32, delta: ti.f32, rounds: ti.i32):
        """For each of the pairs (live[s], dead[s]) whose second point dies within these m
        steps (x, p (n, m + 1, 2): their states, [:, 0] at the start, time t): bisect
        their chord at the start `rounds` times for the point nearest the dying one whose m
        free steps survive; its states (xm, pm (n_pairs, m + 1, 2)), found[s] = 1 (0 where
        none survives). The last round flies the survivor again to keep its states (one
        flight in the code: compiled once)."""
        eta = ti.Vector([eta0, eta1], ti.f32)
        for s in range(n_pairs):
            a, b = live[s], dead[s]
            xa = ti.Vector([x[a, 0, 0], x[a, 0, 1]], ti.f32)
            xb = ti.Vector([x[b, 0, 0], x[b, 0, 1]], ti.f32)
            pa = ti.Vector([p[a, 0, 0], p[a, 0, 1]], ti.f32)
            pb = ti.Vector([p[b, 0, 0], p[b, 0, 1]], ti.f32)
            lo, hi = 0.0, 1.0  # the chord's share at which the steps survive, die
            hit = 0
            for r in range(rounds + 1):
                keep = ti.select(r == rounds, hit, 0)
                if r < rounds or hit != 0:
                    f = ti.select(r == rounds, lo, 0.5 * (lo + hi))
                    xs, ps = self._chord(xa, xb, pa, pb, f)
                    ok = self._free_flight(xs, ps, t, dt, m, eta, delta, xm, pm, s, keep)
                    if r < rounds:
                        if ok != 0:
                            lo = f
                            hit = 1
                        else:
                            hi = f
            found[s] = hit

    @ti.func
    def _chord(self, xa, xb, pa, pb, f: ti.f32):
        """The point a share f along the chord from a to b, its normal interpolated."""
        xs = xa + f * (xb - xa)
        ps = pa + f * (pb - pa)
        norm = ti.sqrt(ps.dot(ps))
        ps = ti.select(norm > 1e-6, ps / ti.max(norm, 1e-12), pa)
        return xs, ps
