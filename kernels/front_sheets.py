"""Which points of the front lie just behind another sheet of it (taichinav.limit.front).

Where the wake compresses the reached set, the front folds into an accordion: layers of the
same curve a small share of a gap apart, all facing the same way, joined by cusps. Only the
outermost layer is the boundary; the raster test of the sides (front_upkeep._behind) cannot
tell the layers apart once they lie closer than its cells. The test here is exact at any
separation: a point whose outward normal ray crosses a segment of the front within `reach`,
that segment facing the same way, has the reached set ahead of it as well as behind (the
region just inside a boundary sheet is reached), so it is not on the boundary. A sheet
facing the other way across a gap is the far side of an unreached channel, and the test
passes it over.
"""

import taichi as ti


@ti.func
def _cross(a, b) -> ti.f32:
    return a[0] * b[1] - a[1] * b[0]


@ti.kernel
def sheet_ahead(x: ti.types.ndarray(), p: ti.types.ndarray(), link: ti.types.ndarray(),
                skip: ti.types.ndarray(), order: ti.types.ndarray(),
                starts: ti.types.ndarray(), n: ti.i32, nbx: ti.i32, nby: ti.i32, ox: ti.f32,
                oy: ti.f32, bin_size: ti.f32, reach: ti.f32, cap: ti.f32, least: ti.f32,
                query: ti.types.ndarray(), n_query: ti.i32, out: ti.types.ndarray()):
    """out[q] = 1 where, for the point i = query[q] of the n on the closed curve, the ray
    x_i + s p_i, least < s <= reach, crosses a joined segment (j, j + 1) that faces the same
    way ((p_j + p_j+1) . p_i > 0) and touches neither x_i nor a segment marked skip (every
    other one is at most cap long).
    Segments are binned by their first point in square bins of bin_size (CSR: order, starts;
    nbx x nby bins from (ox, oy))."""
    for q in range(n_query):
        i = query[q]
        xi = ti.Vector([x[i, 0], x[i, 1]], ti.f32)
        pi = ti.Vector([p[i, 0], p[i, 1]], ti.f32)
        pi = pi / (ti.sqrt(pi.dot(pi)) + 1e-20)
        # a segment the ray crosses starts within `cap` of the ray: in the bins of the ray's
        # box widened by cap (2 x 2 of them mostly, 3 x 3 at most)
        lo = ti.min(xi, xi + reach * pi) - cap
        hi = ti.max(xi, xi + reach * pi) + cap
        bx0 = ti.max(ti.cast(ti.floor((lo[0] - ox) / bin_size), ti.i32), 0)
        by0 = ti.max(ti.cast(ti.floor((lo[1] - oy) / bin_size), ti.i32), 0)
        bx1 = ti.min(ti.cast(ti.floor((hi[0] - ox) / bin_size), ti.i32), nbx - 1)
        by1 = ti.min(ti.cast(ti.floor((hi[1] - oy) / bin_size), ti.i32), nby - 1)
        found = 0
        for b in range((bx1 - bx0 + 1) * (by1 - by0 + 1)):
            cx, cy = bx0 + b // (by1 - by0 + 1), by0 + b % (by1 - by0 + 1)
            if found == 0:
                c = cx * nby + cy
                for k in range(starts[c], starts[c + 1]):
                    j = order[k]
                    jn = (j + 1) % n
                    if link[j] != 0 and skip[j] == 0 and j != i and jn != i:
                        a = ti.Vector([x[j, 0], x[j, 1]], ti.f32)
                        e = ti.Vector([x[jn, 0], x[jn, 1]], ti.f32) - a
                        den = _cross(pi, e)
                        if ti.abs(den) > 1e-12:
                            w = a - xi
                            s = _cross(w, e) / den
                            u = _cross(w, pi) / den
                            pj = ti.Vector([p[j, 0] + p[jn, 0], p[j, 1] + p[jn, 1]],
                                           ti.f32)
                            if 0.0 <= u <= 1.0 and least < s <= reach and pj.dot(pi) > 0.0:
                                found = 1
                    if found != 0:
                        break
        out[q] = found
