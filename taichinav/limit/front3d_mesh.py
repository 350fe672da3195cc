"""The 3D front's triangle mesh (taichinav.limit.front3d): the initial sphere of costate
directions and where they point, the mesh's edges, and its edges split at their middles."""

from __future__ import annotations

import math

import numpy as np

from .front_result import DELTA


def icosphere(level: int):
    """(vertices (n, 3) on the unit sphere, triangles (m, 3)): an icosahedron's faces split
    `level` times."""
    g = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array([[-1, g, 0], [1, g, 0], [-1, -g, 0], [1, -g, 0], [0, -1, g], [0, 1, g],
                  [0, -1, -g], [0, 1, -g], [g, 0, -1], [g, 0, 1], [-g, 0, -1], [-g, 0, 1]],
                 float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(level):
        v, f = _split(v, f, np.ones(0, bool), all_edges=True)
        v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v, f


def box_costates(dirs):
    """Initial costates that spread the vertices evenly over the box of controls: each
    direction projected onto the cube's surface (c, max |c_i| = 1) becomes the costate whose
    smoothed sign is c, p_i = sgn(c_i) on the saturated axis and c_i * DELTA on the others.
    Unit directions as costates would put almost every vertex at the box's 8 corners (a
    whole octant of costates holds the same corner control) and its faces would be filled by
    interpolation alone."""
    c = dirs / np.abs(dirs).max(1, keepdims=True)
    p = np.where(np.abs(c) >= 1.0 - 1e-9, np.sign(c), c * DELTA)
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def _edges(tris, n):
    """The mesh's unique edges (e, 2) and each triangle's three edges' indices (m, 3), edge
    j of a triangle joining its vertices j and j + 1."""
    a = tris
    b = np.roll(tris, -1, axis=1)
    lo, hi = np.minimum(a, b).astype(np.int64), np.maximum(a, b).astype(np.int64)
    key = lo * n + hi
    uniq, inv = np.unique(key.ravel(), return_inverse=True)
    return np.stack([uniq // n, uniq % n], 1), inv.reshape(tris.shape)


def _split(x, tris, split_edge, all_edges=False, mids=None):
    """Split the marked edges of triangles `tris` over vertices x at their middles (mids:
    the new vertices' rows, else the midpoints of x), each triangle into 2, 3 or 4 by how
    many of its edges split. Returns (vertices, triangles); with all_edges every edge
    splits (the icosphere's subdivision)."""
    n = len(x)
    edges, tri_edge = _edges(tris, n)
    if all_edges:
        split_edge = np.ones(len(edges), bool)
    if mids is None:
        mids = 0.5 * (x[edges[split_edge, 0]] + x[edges[split_edge, 1]])
    new_index = np.full(len(edges), -1, np.int64)
    new_index[split_edge] = n + np.arange(int(split_edge.sum()))
    m = new_index[tri_edge]  # (t, 3): the middle of each edge, -1 unsplit
    s = m >= 0
    out = [tris[~s.any(1)]]
    for r in range(3):  # rotate so that the case's edges come first
        v = np.roll(tris, -r, axis=1)
        mm = np.roll(m, -r, axis=1)
        ss = np.roll(s, -r, axis=1)
        one = ss[:, 0] & ~ss[:, 1] & ~ss[:, 2]
        two = ss[:, 0] & ss[:, 1] & ~ss[:, 2]
        out += [np.stack([v[one, 0], mm[one, 0], v[one, 2]], 1),
                np.stack([mm[one, 0], v[one, 1], v[one, 2]], 1),
                np.stack([mm[two, 0], v[two, 1], mm[two, 1]], 1),
                np.stack([v[two, 0], mm[two, 0], mm[two, 1]], 1),
                np.stack([v[two, 0], mm[two, 1], v[two, 2]], 1)]
    three = s.all(1)
    v, mm = tris[three], m[three]
    out += [np.stack([v[:, 0], mm[:, 0], mm[:, 2]], 1), np.stack([mm[:, 0], v[:, 1], mm[:, 1]], 1),
            np.stack([mm[:, 2], mm[:, 1], v[:, 2]], 1), np.stack([mm[:, 0], mm[:, 1], mm[:, 2]], 1)]
    return np.concatenate([x, mids]), np.concatenate(out).astype(tris.dtype)
